"""The Sharp GP2D12 against its datasheet: the curve, the fold-back, the ~38 ms hold, the tilt."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from peripherals.sharp_ir import (
    CURVE_MV_CM,
    SharpGP2D12,
    distance_for_voltage_cm,
    voltage_for_distance_mv,
)
from tests.peripherals.helpers import TB, ScriptedTruth


def test_curve_points_are_reproduced_and_monotonic_over_10_to_80_cm():
    for mv, cm in CURVE_MV_CM:
        assert voltage_for_distance_mv(cm) == mv
        assert distance_for_voltage_cm(mv) == cm
    v = [voltage_for_distance_mv(d) for d in np.linspace(10, 130, 300)]
    assert all(a > b for a, b in zip(v, v[1:]))
    assert voltage_for_distance_mv(500) == voltage_for_distance_mv(math.inf) == 250.0   # the floor


def test_fold_back_below_10cm_reads_like_a_farther_target():
    peak = voltage_for_distance_mv(10)
    near = [voltage_for_distance_mv(d) for d in (8, 6, 4, 2, 0)]
    assert all(v < peak for v in near) and all(a > b for a, b in zip(near, near[1:]))
    # a target at 4 cm gives the voltage of one at ~16 cm: a firmware table is fooled
    assert distance_for_voltage_cm(voltage_for_distance_mv(4)) == pytest.approx(16.0, abs=1.0)


def ir(height_fn, noise_mv=0.0, period_s=0.0383, **kw):
    truth = ScriptedTruth(lambda s: height_fn(s))
    return SharpGP2D12(truth, np.random.default_rng(5), noise_mv=noise_mv, period_s=period_s, **kw)


def test_output_holds_between_updates_every_period():
    dev = ir(lambda s: dict(z_m=0.2 + s))                      # climbing 1 m/s
    assert dev.voltage(TB.cycles(0.01)) == 0.0                 # before the first measurement
    v1 = dev.voltage(TB.cycles(0.0383))
    assert v1 == pytest.approx(voltage_for_distance_mv(100 * (0.2 + 0.0383)) / 1000, abs=1e-6)
    assert dev.voltage(TB.cycles(0.0383 * 2) - 1) == v1         # held
    v2 = dev.voltage(TB.cycles(0.0383 * 2))
    assert v2 < v1                                              # farther: lower voltage
    assert dev.next_event_time() == 3 * TB.cycles(0.0383)     # the third measurement


def test_period_is_drawn_per_unit_within_38ms_plus_minus_10():
    periods = [SharpGP2D12(ScriptedTruth(), np.random.default_rng(s)).period_s for s in range(200)]
    assert min(periods) >= 0.0287 and max(periods) <= 0.0479
    assert abs(np.mean(periods) - 0.0383) < 0.002 and np.std(periods) > 0.004


def test_distance_is_along_the_tilted_down_axis():
    dev = ir(lambda s: dict(z_m=0.3, roll_rad=math.radians(30), pitch_rad=math.radians(20)))
    v = dev.voltage(TB.cycles(0.04))
    slant = 30 / (math.cos(math.radians(30)) * math.cos(math.radians(20)))
    assert dev.last_distance_cm == pytest.approx(slant)
    assert v == pytest.approx(voltage_for_distance_mv(slant) / 1000)


def test_noise_is_seeded_and_about_10mv():
    a = ir(lambda s: dict(z_m=0.3), noise_mv=10.0)
    b = ir(lambda s: dict(z_m=0.3), noise_mv=10.0)
    va = [a.voltage(TB.cycles(0.0383 * k)) for k in range(1, 400)]
    vb = [b.voltage(TB.cycles(0.0383 * k)) for k in range(1, 400)]
    assert va == vb
    assert np.std(va) * 1000 == pytest.approx(10.0, rel=0.2)


@given(st.floats(-5.0, 200.0) | st.sampled_from([0.0, -0.0, 2.0, 9.999999999999998, 10.0, 80.0, 80.00000000000001]))
def test_the_characteristic_is_np_interp_on_the_curve_bit_for_bit(d_cm):
    """voltage_for_distance_mv's own interpolation gives np.interp's double (the definition)."""
    import struct

    from peripherals.sharp_ir import _CM, _MV, FOLDBACK_CM_MV, MAX_RANGE_CM, NO_TARGET_MV

    if d_cm < 10.0:
        want = float(np.interp(max(d_cm, 0.0), [c for c, _ in FOLDBACK_CM_MV], [m for _, m in FOLDBACK_CM_MV]))
    elif d_cm <= MAX_RANGE_CM:
        want = float(np.interp(d_cm, _CM, _MV))
    else:
        want = max(float(_MV[-1]) * MAX_RANGE_CM / d_cm, NO_TARGET_MV)
    assert struct.pack("<d", voltage_for_distance_mv(d_cm)) == struct.pack("<d", want)
