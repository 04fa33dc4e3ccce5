"""Physics that would catch a sign or frame error: hover holds, each motor pair turns the
vehicle the way eq. 3.21 / 3.30 says, angular accelerations equal U / I, gyroscopic sign."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant.effects import Effects
from plant.model import IDX, Plant, hover_state, make_derivative


def _deriv(P, s, v, fx=Effects()):
    return np.array(make_derivative(P, fx)([float(x) for x in s], None, 0.0, *v, P.VDD, 0, 0, 0, 0, 0, 0))


@pytest.mark.parametrize("mass_kg, yaw_rad", [(1.0, 0.0), (1.3, 1.0)])
def test_hover_holds_for_ten_seconds(P, mass_kg, yaw_rad):
    from plant.params import derived

    P = P.replace(m=mass_kg)
    vh = derived(P)["hover_voltage_v"]
    plant = Plant(P)
    s0 = hover_state(P, 1.0)
    s0[IDX["psi"]] = yaw_rad
    plant.reset(s0)
    worst_pos, worst_att = 0.0, 0.0
    for _ in range(100):  # 10 s in 0.1 s pieces, checking all along
        plant.advance([vh] * 4, 0.1)
        s = plant.state
        worst_pos = max(worst_pos, float(np.max(np.abs(s[0:3] - [0, 0, 1.0]))))
        worst_att = max(worst_att, float(np.max(np.abs(np.degrees(s[6:9] - [0, 0, yaw_rad])))))
    assert plant.t_s == pytest.approx(10.0)
    assert worst_pos < 1e-3  # m
    assert worst_att < 0.01  # degree


def _speeds(D, dw):
    """Propeller speeds Omega_H + dw (per motor), the rest at Omega_H."""
    w = np.full(4, D["omega_hover_rad_s"])
    return w + np.asarray(dw, dtype=float)


def _hover_with(P, D, dw):
    s = hover_state(P, 1.0)
    s[12:16] = _speeds(D, dw)
    return s


@pytest.mark.parametrize("dw, axis, name", [
    ((0, 0, 0, +5), IDX["p"], "motor 4 above 2 rolls positive"),
    ((0, -5, 0, 0), IDX["p"], "motor 2 below 4 rolls positive"),
    ((0, 0, +5, 0), IDX["q"], "motor 3 above 1 pitches positive"),
    ((-5, 0, 0, 0), IDX["q"], "motor 1 below 3 pitches positive"),
    ((0, +5, 0, +5), IDX["r"], "pair 2+4 above 1+3 yaws positive"),
])
def test_motor_differences_turn_the_right_way(P, D, dw, axis, name):
    s = _hover_with(P, D, dw)
    k = _deriv(P, s, [D["hover_voltage_v"]] * 4)
    assert k[axis] > 0, name
    others = [i for i in (IDX["p"], IDX["q"], IDX["r"]) if i != axis]
    if axis != IDX["r"]:
        # a roll or pitch pair also changes U4 and Omega, but at zero rates only its own axis moves
        assert all(k[i] == 0 or i == IDX["r"] for i in others)


def test_angular_accelerations_equal_u_over_i(P, D):
    w = _speeds(D, (3.0, -2.0, 7.0, 11.0))
    s = hover_state(P, 1.0)
    s[12:16] = w
    k = _deriv(P, s, [D["hover_voltage_v"]] * 4)
    w1, w2, w3, w4 = w
    u2 = P.l * P.b * (w4**2 - w2**2)  # eq. 3.21
    u3 = P.l * P.b * (w3**2 - w1**2)
    u4 = P.d * (-(w1**2) + w2**2 - w3**2 + w4**2)
    assert k[IDX["p"]] == pytest.approx(u2 / P.Ixx, rel=1e-6)
    assert k[IDX["q"]] == pytest.approx(u3 / P.Iyy, rel=1e-6)
    assert k[IDX["r"]] == pytest.approx(u4 / P.Izz, rel=1e-6)
    u1 = P.b * float(np.sum(w**2))
    assert k[IDX["vz"]] == pytest.approx(-P.g + u1 / P.m, rel=1e-9)


def test_pitch_positive_accelerates_forward_and_roll_positive_accelerates_right(P, D):
    # eq. 3.30: X'' = (s psi s phi + c psi s theta c phi) U1/m, Y'' = (-c psi s phi + s psi s theta c phi) U1/m
    s = hover_state(P, 1.0)
    s[IDX["theta"]] = math.radians(10)
    k = _deriv(P, s, [D["hover_voltage_v"]] * 4)
    assert k[IDX["vx"]] == pytest.approx(math.sin(math.radians(10)) * P.g, rel=1e-9)
    s = hover_state(P, 1.0)
    s[IDX["phi"]] = math.radians(10)
    k = _deriv(P, s, [D["hover_voltage_v"]] * 4)
    assert k[IDX["vy"]] == pytest.approx(-math.sin(math.radians(10)) * P.g, rel=1e-9)  # toward -y (right)


def test_euler_rates_follow_t_theta(P, D):
    # eq. A.16 at phi = 20 deg, theta = 30 deg
    s = hover_state(P, 1.0)
    ph, th = math.radians(20), math.radians(30)
    s[IDX["phi"]], s[IDX["theta"]] = ph, th
    s[9:12] = (0.1, 0.2, 0.3)
    k = _deriv(P, s, [D["hover_voltage_v"]] * 4)
    T = np.array([
        [1, math.sin(ph) * math.tan(th), math.cos(ph) * math.tan(th)],
        [0, math.cos(ph), -math.sin(ph)],
        [0, math.sin(ph) / math.cos(th), math.cos(ph) / math.cos(th)],
    ])
    assert np.allclose(k[6:9], T @ [0.1, 0.2, 0.3], rtol=1e-12, atol=0)


def test_gyroscopic_term_has_the_sign_of_eq_3_30(P, D):
    # Omega = -w1 + w2 - w3 + w4 > 0 (pair 2+4 faster) with equal U2, U3: a pitch rate q > 0
    # gives p' = -J_TP q Omega / Ixx < 0, a roll rate p > 0 gives q' = +J_TP p Omega / Iyy > 0.
    w = np.array([200.0, 220.0, 200.0, 220.0])
    om = -w[0] + w[1] - w[2] + w[3]
    s = hover_state(P, 1.0)
    s[12:16] = w
    s[IDX["q"]] = 0.5
    k = _deriv(P, s, [8.0] * 4)
    assert k[IDX["p"]] == pytest.approx(-P.J_TP * 0.5 * om / P.Ixx, rel=1e-12)
    s[IDX["q"]] = 0.0
    s[IDX["p"]] = 0.5
    k = _deriv(P, s, [8.0] * 4)
    assert k[IDX["q"]] == pytest.approx(+P.J_TP * 0.5 * om / P.Iyy, rel=1e-12)
