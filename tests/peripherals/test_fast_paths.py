"""The devices' speed paths give what their specifications give: the SRF08 register image
packed by struct equals the construct declaration; the MTi-G's block-drawn noise is the very
stream one draw per frame gives (frame after frame, across block boundaries)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, strategies as st

from peripherals.srf08 import SOFTWARE_REVISION, SRF08ReadRegisters, register_image
from peripherals.xsens_mtig import BIAS_SIGMA_DEG, NOISE_BLOCK, NOISE_SIGMA_DEG, MTiG, wrap_deg
from peripherals.xsens_protocol import encode_1220
from tests.peripherals.helpers import TB, ScriptedTruth, read_line


@given(st.integers(0, 255), st.integers(0, 0xFFFF))
def test_srf08_struct_image_equals_the_construct_declaration(light, echo):
    spec = SRF08ReadRegisters.build(dict(software_revision=SOFTWARE_REVISION, light_sensor=light,
                                         echo=[echo] + [0] * 16))
    assert register_image(light, echo) == spec
    assert len(spec) == 36 and spec[2] == echo >> 8 and spec[3] == echo & 0xFF


def test_mtig_noise_stream_is_one_draw_per_frame_across_blocks():
    truth = ScriptedTruth()
    n = NOISE_BLOCK + 40                   # crosses a block boundary
    dev = MTiG(truth, np.random.default_rng(7), phase_s=0.0, keep_log=True)
    read_line(dev, TB.cycles(0.01 * n))
    ref = np.random.default_rng(7)
    bias = [float(b) for b in ref.normal(0.0, BIAS_SIGMA_DEG)]
    assert list(dev.bias_deg) == bias
    got = dev.log[:n]
    assert len(got) == n
    for k, t, t_truth, roll, pitch, yaw in got:
        tr = truth.at(t_truth)
        noise = ref.normal(0.0, 1.0, 3) * np.asarray(NOISE_SIGMA_DEG)
        want = (encode_1220(wrap_deg(math.degrees(tr.roll_rad) + bias[0] + noise[0])),
                encode_1220(math.degrees(tr.pitch_rad) + bias[1] + noise[1]),
                encode_1220(wrap_deg(math.degrees(tr.yaw_rad) + bias[2] + noise[2])))
        assert (roll, pitch, yaw) == tuple(c / 2**20 for c in want), f"frame {k}"


# --- the compiled-friendly forms (quadhil/compiled.py) equal the Python they replace ----------

FINITE = st.floats(allow_nan=False, allow_infinity=False)


@given(FINITE)
def test_round_half_even_is_pythons_round(x):
    from quadbase.rounding import round_half_even

    assert round_half_even(x) == round(x)


@given(st.sampled_from([0.5, 1.5, 2.5, -0.5, -2.5, 0.49999999999999994, -0.49999999999999994,
                        2.0**51 + 0.5, -(2.0**51 + 0.5), 2.0**52, 1e300, -5e-324]))
def test_round_half_even_at_the_ties_and_the_ends(x):
    from quadbase.rounding import round_half_even

    assert round_half_even(x) == round(x)


@given(st.floats(-1e6, 1e6))
def test_mtig_degrees_are_math_degrees(rad):
    from peripherals.xsens_mtig import RAD_TO_DEG

    assert rad * RAD_TO_DEG == math.degrees(rad)


INT32 = st.integers(-(2**31), 2**31 - 1)


@given(INT32, INT32, INT32)
def test_mtdata_frame_from_codes_is_the_construct_message(r, p, y):
    import struct

    from peripherals.xsens_protocol import MID_MTDATA, build_message, build_mtdata_codes

    assert build_mtdata_codes(r, p, y) == build_message(MID_MTDATA, struct.pack(">iii", r, p, y))


def test_mtig_with_imu_delay_and_attitude_gives_the_definition():
    """The frame path (truth sample, delay history, degrees, bias, noise, wrap, 12.20) against
    the module docstring's formula, with a moving attitude and a 20 ms delay."""
    truth = ScriptedTruth(lambda s: dict(roll_rad=3.0 * math.sin(7 * s), pitch_rad=1.2 * math.cos(5 * s),
                                          yaw_rad=40.0 * s - 3.0))
    dev = MTiG(truth, np.random.default_rng(3), phase_s=0.0005, imu_delay_s=0.02, keep_log=True)
    read_line(dev, TB.cycles(0.6))
    ref = np.random.default_rng(3)
    bias = [float(b) for b in ref.normal(0.0, BIAS_SIGMA_DEG)]
    assert len(dev.log) == 60
    sampled = []
    for k, t, t_truth, roll, pitch, yaw in dev.log:
        sampled.append(truth.at(t_truth))
        tr = sampled[max(0, len(sampled) - 3)]          # 2 frames earlier, the oldest at first
        noise = ref.normal(0.0, 1.0, 3) * np.asarray(NOISE_SIGMA_DEG)
        want = (encode_1220(wrap_deg(math.degrees(tr.roll_rad) + bias[0] + noise[0])),
                encode_1220(math.degrees(tr.pitch_rad) + bias[1] + noise[1]),
                encode_1220(wrap_deg(math.degrees(tr.yaw_rad) + bias[2] + noise[2])))
        assert (roll, pitch, yaw) == tuple(c / 2**20 for c in want), f"frame {k}"


def test_vehicle_truth_is_a_value():
    import copy
    import pickle

    from peripherals.bus import VehicleTruth

    args = (5, 0.1, -0.2, 1.5, 0.01, -0.02, 3.0, 0.1, 0.2, 0.3, (210.0, 211.0, 212.0, 213.0))
    v = VehicleTruth(*args)
    assert v == VehicleTruth(*args) and hash(v) == hash(VehicleTruth(*args))
    assert v != VehicleTruth(6, *args[1:]) and v != args
    assert copy.deepcopy(v) == v and copy.copy(v) == v
    assert pickle.loads(pickle.dumps(v)) == v
    assert [v.omega(i) for i in range(4)] == list(v.omega_rad_s)
    assert repr(v).startswith("VehicleTruth(t=5, x_m=0.1, ") and repr(v).endswith("omega_rad_s=(210.0, 211.0, 212.0, 213.0))")
    import pytest

    with pytest.raises(IndexError):
        v.omega(4)


def test_pwm_code_takes_ints_and_numpy_ints_and_refuses_the_rest():
    import pytest

    from peripherals.power_board import pwm_code

    assert [pwm_code(c) for c in (0, 7, 255, np.int64(100), np.uint8(200))] == [0, 7, 255, 100, 200]
    for bad in (256, -1, 12.5, np.float64(3.0), True, "3", None):
        with pytest.raises(ValueError):
            pwm_code(bad)
