"""Ground contact at Z = 0: rests, takes off when thrust exceeds weight, never falls through,
never gains energy."""

from __future__ import annotations

import numpy as np
import pytest

from plant.model import IDX, Plant, ground_state, hover_state


def test_ground_state_rests_with_motors_below_hover(P, D):
    plant = Plant(P)
    plant.reset(ground_state(P))
    v = 0.95 * D["hover_voltage_v"]
    plant.advance([v, 1.05 * v, v, 0.9 * v], 2.0)  # unequal: the ground holds the torques too
    s = plant.state
    assert np.all(s[0:12] == 0.0)
    assert plant.resting
    assert np.all(s[12:16] > 150.0)  # the rotors spun up


def test_takes_off_once_thrust_exceeds_weight(P, D):
    plant = Plant(P)
    plant.reset(ground_state(P))
    v = 1.05 * D["hover_voltage_v"]
    lift_t = None
    for _ in range(2000):
        s = plant.state
        thrust = P.b * float(np.sum(s[12:16] ** 2))
        plant.step([v] * 4)
        if lift_t is None and plant.state[IDX["z"]] > 0:
            lift_t = plant.t_s
            # it left the ground on the step where thrust had passed weight, not before
            assert thrust > P.m * P.g or P.b * float(np.sum(plant.state[12:16] ** 2)) > P.m * P.g
        if lift_t is None:
            assert thrust <= P.m * P.g * 1.0001
    assert lift_t is not None and plant.state[IDX["z"]] > 0.1


def test_hover_state_on_the_ground_rests(P, D):
    plant = Plant(P)
    plant.reset(hover_state(P, 0.0))
    plant.advance([D["hover_voltage_v"] * 0.999] * 4, 1.0)
    assert plant.state[IDX["z"]] == 0.0 and plant.resting


def test_drop_never_falls_through_and_never_gains_energy(P):
    plant = Plant(P)
    s = np.zeros(16)
    s[IDX["z"]] = 1.0
    s[IDX["vx"]] = 0.5
    s[IDX["p"]] = 0.3
    plant.reset(s)

    def energy(st):
        trans = 0.5 * P.m * float(np.sum(st[3:6] ** 2)) + P.m * P.g * st[2]
        rot = 0.5 * (P.Ixx * st[9] ** 2 + P.Iyy * st[10] ** 2 + P.Izz * st[11] ** 2)
        return trans + rot

    e_prev = energy(plant.state)
    touched = False
    for _ in range(1500):
        plant.step([0.0] * 4)
        st = plant.state
        assert st[IDX["z"]] >= 0.0
        e = energy(st)
        assert e <= e_prev + 1e-9  # free fall conserves it (to RK4 error); contact only removes it
        e_prev = e
        touched = touched or st[IDX["z"]] == 0.0
    assert touched and plant.resting
    assert energy(plant.state) == pytest.approx(0.0, abs=1e-12)
    assert plant.state[IDX["x"]] > 0.2  # it moved forward while falling, then stopped


def test_upward_wind_gust_lifts_a_resting_vehicle(P, D):
    plant = Plant(P)
    plant.reset(ground_state(P))
    plant.advance([0.0] * 4, 0.1, ext_force_n=(0.0, 0.0, 2.0 * P.m * P.g))
    assert plant.state[IDX["z"]] > 0.0
