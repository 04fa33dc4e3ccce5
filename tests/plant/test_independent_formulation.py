"""The Euler-angle model (eq. 3.30 + T_Theta of A.16) against an independent formulation of the
same physics: rotation matrix R' = R [w]x, Euler's equations with the rotors' momentum
(0, 0, J_TP Omega) in the body, earth-frame thrust R e3 U1. A frame, sign or kinematics error in
either would separate the two trajectories."""

from __future__ import annotations

import math

import numpy as np

from plant.model import Plant, hover_state


def _hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _independent(P, volts, seconds, h, z0):
    I = np.diag([P.Ixx, P.Iyy, P.Izz])
    Iinv = np.linalg.inv(I)
    am = P.K_E * P.K_M * P.eta * P.N**2 / (P.R * P.J_TP)
    bm = P.K_M * P.eta * P.N / (P.R * P.J_TP)
    arm = {0: np.array([P.l, 0, 0]), 1: np.array([0, -P.l, 0]), 2: np.array([-P.l, 0, 0]), 3: np.array([0, P.l, 0])}
    spin = np.array([+1, -1, +1, -1])  # rotor angular velocity along body z: 1, 3 counter-clockwise seen from above

    def f(y):
        v, R, w, om = y[3:6], y[6:15].reshape(3, 3), y[15:18], y[18:22]
        thrust = P.b * om**2
        force_e = R @ np.array([0, 0, thrust.sum()]) - np.array([0, 0, P.m * P.g])
        # torques: r x F of each rotor, and the drag reaction opposite to each rotor's spin
        tau = sum(np.cross(arm[k], [0, 0, thrust[k]]) for k in range(4))
        tau = tau + np.array([0, 0, -np.sum(spin * P.d * om**2)])
        h_rot = np.array([0, 0, P.J_TP * np.sum(-spin * om)])  # Omega = -w1 + w2 - w3 + w4 (eq. 3.21)
        wdot = Iinv @ (tau - np.cross(w, I @ w) - np.cross(w, h_rot))
        omdot = -am * om - P.d / P.J_TP * om**2 + bm * np.asarray(volts)
        return np.concatenate([v, force_e / P.m, (R @ _hat(w)).ravel(), wdot, omdot])

    y = np.zeros(22)
    y[2] = z0
    y[6:15] = np.eye(3).ravel()
    y[18:22] = math.sqrt(P.m * P.g / (4 * P.b))
    for _ in range(int(round(seconds / h))):
        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        k4 = f(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    R = y[6:15].reshape(3, 3)
    euler = (math.atan2(R[2, 1], R[2, 2]), -math.asin(R[2, 0]), math.atan2(R[1, 0], R[0, 0]))
    return y[0:3], np.array(euler), y[18:22]


def test_euler_model_matches_rotation_matrix_model(P, D):
    vh = D["hover_voltage_v"]
    volts = [vh - 0.05, vh + 0.08, vh + 0.03, vh + 0.12]  # unequal: it rolls, pitches, yaws and climbs
    plant = Plant(P, dt=1e-3)
    plant.reset(hover_state(P, 100.0))
    plant.advance(volts, 1.5)
    s = plant.state
    pos, euler, om = _independent(P, volts, 1.5, 1e-3, 100.0)
    assert np.max(np.abs(np.degrees(euler))) > 10  # a real manoeuvre, not hover
    assert np.max(np.abs(s[0:3] - [0, 0, 100])) > 0.3
    assert np.allclose(s[0:3], pos, rtol=0, atol=1e-9)  # measured ~1e-13
    wrapped = (s[6:9] + math.pi) % (2 * math.pi) - math.pi
    assert np.allclose(wrapped, euler, rtol=0, atol=1e-9)
    assert np.allclose(s[12:16], om, rtol=0, atol=1e-9)
