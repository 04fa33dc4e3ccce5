"""The parameter set reproduces the figures the thesis derives from it (facts.md)."""

from __future__ import annotations

import math

import pytest


@pytest.mark.parametrize(
    "key, thesis, rel",
    [
        ("A_P", -22.5, 0.02),  # eq. 3.50, s^-1
        ("B_P", 509.0, 0.02),  # eq. 3.51, rad s^-2 V^-1
        ("C_P", 489.0, 0.03),  # eq. 3.52, rad s^-2 (thesis rounds; 479 with d = 1.1e-6)
        ("inflow_velocity_m_s", 3.68, 0.02),  # eq. C.8
        ("inflow_ratio", 0.11, 0.05),  # eq. C.9
        ("omega_hover_rad_s", 212.7, 0.002),
        ("hover_voltage_v", 8.45, 0.005),
        ("hover_code", 196.0, 0.005),
        ("hover_current_a", 1.57, 0.01),
    ],
)
def test_derived_figure_matches_thesis(D, key, thesis, rel):
    assert D[key] == pytest.approx(thesis, rel=rel)


def test_hover_thrust_balances_weight(P, D):
    assert 4 * P.b * D["omega_hover_rad_s"] ** 2 == pytest.approx(P.m * P.g, rel=1e-12)


def test_hover_voltage_is_the_steady_state_of_the_motor_equation(P, D):
    w, v = D["omega_hover_rad_s"], D["hover_voltage_v"]
    # eq. 3.47 at steady state
    torque = -(P.K_E * P.K_M * P.eta * P.N**2 / P.R) * w - P.d * w * w + (P.K_M * P.eta * P.N / P.R) * v
    assert abs(torque) < 1e-12
    assert D["hover_code"] == pytest.approx(v / P.VDD * 255, rel=1e-12)
    assert D["motor_speed_hover_rad_s"] == pytest.approx(P.N * w)
    assert math.isclose(D["hover_current_a"], (v - P.K_E * P.N * w) / P.R)


def test_total_rotational_inertia_is_consistent_with_eq_3_48(P):
    # J_TP = J_P + eta N^2 J_M (eq. 3.48): 72.2e-6 + 0.9 * 5.6^2 * 1.1e-6 = 103.3e-6 ~ 104e-6
    assert P.J_P + P.eta * P.N**2 * P.J_M == pytest.approx(P.J_TP, rel=0.01)
