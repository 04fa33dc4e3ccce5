"""Torque-free rotation conserves angular momentum (earth frame): a check of eq. 3.30's
inertial terms, of T_Theta (A.16) and of the RK4 integrator at dt = 1 ms."""

from __future__ import annotations

import math

import numpy as np

from plant.model import IDX, Plant, make_stepper


def _rot(phi, theta, psi):
    """R_Theta of eq. A.6 (body -> earth), Z-Y-X."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def _momentum(P, s, rotor_momentum=0.0):
    I = np.diag([P.Ixx, P.Iyy, P.Izz])
    h_body = I @ s[9:12] + np.array([0.0, 0.0, rotor_momentum])
    return _rot(*s[6:9]) @ h_body


def test_torque_free_spin_conserves_angular_momentum(P):
    plant = Plant(P, dt=1e-3)
    s = np.zeros(16)
    s[IDX["z"]] = 1000.0  # far from the ground: it falls freely, rotors stopped
    s[9:12] = (0.3, -0.2, 5.0)  # rad/s: a nutating spin that keeps theta away from 90 deg
    plant.reset(s)
    L0 = _momentum(P, s)
    e0 = 0.5 * (P.Ixx * 0.3**2 + P.Iyy * 0.2**2 + P.Izz * 25.0)
    worst = 0.0
    for _ in range(100):
        plant.advance([0.0] * 4, 0.1)
        st = plant.state
        worst = max(worst, float(np.linalg.norm(_momentum(P, st) - L0) / np.linalg.norm(L0)))
    assert plant.t_s == np.float64(10.0) or abs(plant.t_s - 10.0) < 1e-9
    assert worst < 1e-6
    w = plant.state[9:12]
    e = 0.5 * (P.Ixx * w[0] ** 2 + P.Iyy * w[1] ** 2 + P.Izz * w[2] ** 2)
    assert abs(e - e0) / e0 < 1e-6
    assert np.all(plant.state[12:16] == 0.0)


def test_spinning_rotors_conserve_total_momentum_only_with_the_gyroscopic_sign_of_eq_3_30(P):
    """With thrust and drag switched off (b = d = 0, a study, not the vehicle) and the rotors
    held at constant speeds with Omega != 0, eq. 3.30's J_TP term is exactly the rotors'
    momentum J_TP Omega along body z being carried round: body + rotors is conserved."""
    Q = P.replace(b=0.0, d=0.0)
    w = (100.0, 300.0, 100.0, 300.0)  # Omega = 400 rad/s
    # volts that hold each rotor at its speed (eq. 3.47 with d = 0)
    am = Q.K_E * Q.K_M * Q.eta * Q.N**2 / Q.R
    bm = Q.K_M * Q.eta * Q.N / Q.R
    v = [am * wk / bm for wk in w]
    step = make_stepper(Q)
    s = [0.0] * 16
    s[2] = 1000.0
    s[9], s[10], s[11] = 0.4, 0.1, 0.2
    s[12:16] = w
    om = -w[0] + w[1] - w[2] + w[3]
    h = Q.J_TP * om
    L0 = _momentum(Q, np.array(s), h)
    worst = 0.0
    for _ in range(5000):
        s = step(s, 1e-3, *v, Q.VDD)
    L = _momentum(Q, np.array(s), h)
    worst = float(np.linalg.norm(L - L0) / np.linalg.norm(L0))
    assert abs(s[12] - 100.0) < 1e-9 and abs(s[13] - 300.0) < 1e-9
    assert worst < 1e-6
    # the same run with the rotor momentum counted the other way round is far from conserved
    L_wrong = _momentum(Q, np.array(s), -h)
    L0_wrong = _momentum(Q, np.array([0.0] * 9 + [0.4, 0.1, 0.2] + list(w)), -h)
    assert np.linalg.norm(L_wrong - L0_wrong) / np.linalg.norm(L0_wrong) > 1e-2
