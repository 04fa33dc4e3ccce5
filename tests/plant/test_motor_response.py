"""Motor eq. 3.47: a small code step gives the first-order response with pole A_P (eq. 3.50)
and gain B_P (eq. 3.51); rotor speeds never go negative."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant.model import Plant, ground_state, hover_state, volts


def test_single_motor_code_step_has_pole_a_p(P, D):
    plant = Plant(P, dt=1e-3)
    plant.reset(hover_state(P, 50.0))
    vh = D["hover_voltage_v"]
    dv = float(volts(1, P.VDD))  # one code
    wh = D["omega_hover_rad_s"]
    t, dw = [], []
    for k in range(200):  # 0.2 s = 4.5 time constants
        plant.step([vh, vh, vh + dv, vh])
        t.append(plant.t_s)
        dw.append(plant.state[14] - wh)
    t, dw = np.array(t), np.array(dw)
    final = -D["B_P"] * dv / D["A_P"]  # linear steady state of eq. 3.49
    # fit log(1 - dw/final) = A_P t over the first 3 time constants
    sel = t < 3.0 / -D["A_P"]
    pole = float(np.polyfit(t[sel], np.log(1.0 - dw[sel] / final), 1)[0])
    assert pole == pytest.approx(D["A_P"], rel=5e-3)
    assert pole == pytest.approx(-22.5, rel=0.02)
    assert dw[-1] == pytest.approx(final * (1 - math.exp(D["A_P"] * t[-1])), rel=5e-3)
    # the other rotors did not move
    assert np.all(np.abs(plant.state[[12, 13, 15]] - wh) < 1e-9)


def test_rotors_spin_down_to_zero_and_never_reverse(P, D):
    plant = Plant(P, dt=1e-3)
    plant.reset(hover_state(P, 100.0))
    low = np.inf
    for _ in range(60):  # 3 s with no voltage, then a negative voltage (a braking driver)
        plant.advance([0.0, 0.0, 0.0, -5.0], 0.05)
        low = min(low, float(plant.state[12:16].min()))
    assert low >= 0.0
    assert plant.state[15] == 0.0  # the braked rotor stopped and stays stopped
    assert 0.0 < plant.state[12] < 1.0  # the coasting rotors decay toward zero


def test_stopped_rotor_starts_with_gain_b_p(P, D):
    plant = Plant(P, dt=1e-4)
    plant.reset(ground_state(P))
    plant.step([1.0, 0.0, 0.0, 0.0])
    # w' = B_P v at w = 0 (eq. 3.47)
    assert plant.state[12] / 1e-4 == pytest.approx(D["B_P"] * 1.0, rel=2e-3)
    assert np.all(plant.state[13:16] == 0.0)
