"""The default gains have the margins docs/controller.md claims, by the loop model of gains.py."""

from __future__ import annotations

import math

import pytest

import numpy as np

from firmware import tunables
from firmware.control.gains import MOTOR_POLE, loop_margins, margins, observer_loop


def test_margin_tool_on_a_loop_with_a_known_answer():
    # L = KD s / s^2 = 1/s: crossover 1 rad/s, 90 deg; a delay T takes T rad off at 1 rad/s
    m = margins(0.0, 0.0, 1.0, 0.0, delay_s=0.0, a=1e9)
    assert m["crossover_rad_s"] == pytest.approx(1.0, rel=1e-3)
    assert m["phase_margin_deg"] == pytest.approx(90.0, abs=0.1)
    m = margins(0.0, 0.0, 1.0, 0.0, delay_s=0.2, a=1e9)
    assert m["phase_margin_deg"] == pytest.approx(90.0 - math.degrees(0.2), abs=0.1)
    # the phase reaches -180 deg at w = (pi/2)/T: gain 1/w there
    assert m["gain_margin_db"] == pytest.approx(20 * math.log10(math.pi / 2 / 0.2), abs=0.05)


def test_default_gains_have_45_deg_and_10_db_in_every_loop():
    for loop, m in loop_margins().items():
        assert m["phase_margin_deg"] > 45, loop
        assert m["gain_margin_db"] > 10, loop
    assert loop_margins()["roll"]["crossover_rad_s"] == pytest.approx(8.5, rel=0.02)
    assert loop_margins()["yaw"]["crossover_rad_s"] == pytest.approx(5.0, rel=0.02)
    assert loop_margins()["z"]["crossover_rad_s"] == pytest.approx(3.9, rel=0.03)


def test_observer_loop_with_a_perfect_model_is_the_loop_without_sensor_delay():
    # the motor model fed with the plant's own delay: zhat = z, and the SONAR's lag drops out
    w = np.logspace(-1, 2, 400)
    gz = (5.2, 2.0, 3.9, 0.02)
    L = observer_loop(*gz, 0.4, 2.0, 1.0, 0.07, 0.07, delay_s=0.01, w=w)
    s = 1j * w
    direct = (5.2 + 2.0 / s + 3.9 * s / (1 + s * 0.02)) * MOTOR_POLE / (s + MOTOR_POLE) * np.exp(-s * 0.01) / s ** 2
    assert np.allclose(L, direct, rtol=1e-9)


def test_observer_takes_the_sonar_lag_out_of_the_height_loop():
    # the same height gains flown on the reading held (100 ms more delay) lose their margin
    p = tunables.defaults()
    held = list(p)
    held[tunables.BY_NAME["ZOBS_ON"].id] = 0
    assert loop_margins(p)["z"]["phase_margin_deg"] > 45
    assert loop_margins(held)["z"]["phase_margin_deg"] < 35
