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
