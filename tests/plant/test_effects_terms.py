"""Each flight effect changes exactly the term its definition in docs/effects.md names, and
nothing when its parameter is neutral."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant.effects import Effects
from plant.model import IDX, Plant, make_derivative

W = np.array([205.0, 215.0, 222.0, 209.0])  # unequal rotors: every term is non-zero
VOLTS = [8.1, 8.6, 8.9, 8.3]
VDD = 11.0


def _state(z=0.3):
    s = hover_state_plain(z)
    s[IDX["phi"]], s[IDX["theta"]], s[IDX["psi"]] = 0.1, -0.05, 0.7
    s[9:12] = (0.4, -0.3, 0.2)
    s[3:6] = (0.2, -0.1, 0.05)
    s[12:16] = W
    return s


def hover_state_plain(z):
    s = np.zeros(16)
    s[2] = z
    return s


def _f(P, fx, s=None, volts=VOLTS, vdd=VDD):
    s = _state() if s is None else s
    return np.array(make_derivative(P, fx)([float(x) for x in s], None, 0.0, *volts, vdd, 0, 0, 0, 0, 0, 0))


def _only(changed, base, new, idx):
    """Entries outside idx are bit-identical."""
    other = [i for i in range(16) if i not in idx]
    assert np.array_equal(base[other], new[other]), [i for i in other if base[i] != new[i]]
    assert np.all(base[idx] != new[idx]) if changed else True


ROT = [IDX["p"], IDX["q"], IDX["r"]]
LIN = [IDX["vx"], IDX["vy"], IDX["vz"]]
MOT = [12, 13, 14, 15]


def _thrust_terms(P, T, s):
    """vx', vy', vz', p', q' from rotor thrusts T (N) at state s (eq. 3.21, 3.30); r' from the base."""
    ph, th, ps = s[6:9]
    u1 = float(np.sum(T))
    a = u1 / P.m
    ax = (math.sin(ps) * math.sin(ph) + math.cos(ps) * math.sin(th) * math.cos(ph)) * a
    ay = (-math.cos(ps) * math.sin(ph) + math.sin(ps) * math.sin(th) * math.cos(ph)) * a
    az = -P.g + math.cos(th) * math.cos(ph) * a
    return u1, ax, ay, az, P.l * (T[3] - T[1]), P.l * (T[2] - T[0])


def test_ground_effect_multiplies_every_thrust_by_the_cheeseman_bennett_factor(P):
    R = 0.3
    for z in (0.01, 0.1, 0.3, 2.0):  # 0.01 is below the 0.02 m floor and hits the 0.2 floor
        s = _state(z)
        base, new = _f(P, Effects(), s), _f(P, Effects.parse([f"ground_effect:rotor_radius_m={R}"]), s)
        zz = max(z, 0.02)
        k = 1.0 / max(1.0 - (R / (4 * zz)) ** 2, 0.2)
        T = k * P.b * W**2
        u1, ax, ay, az, u2, u3 = _thrust_terms(P, T, s)
        assert new[IDX["vx"]] == pytest.approx(ax, rel=1e-12)
        assert new[IDX["vy"]] == pytest.approx(ay, rel=1e-12)
        assert new[IDX["vz"]] == pytest.approx(az, rel=1e-12)
        # drag torque unchanged: the r' and motor terms are the base ones
        assert new[IDX["r"]] == base[IDX["r"]]
        _only(True, base, new, LIN + [IDX["p"], IDX["q"]])
        if z == 2.0:
            assert k < 1.002
        if z == 0.01:
            assert k == 5.0
        if z == 0.1:
            assert k == pytest.approx(1 / (1 - 0.75**2))


def test_ground_effect_vanishes_far_from_the_ground(P):
    s = _state(1000.0)
    base, new = _f(P, Effects(), s), _f(P, Effects.parse(["ground_effect:rotor_radius_m=0.155"]), s)
    assert np.allclose(base, new, rtol=0, atol=1e-7)  # factor - 1 = (R / 4z)^2 = 1.5e-9


def test_battery_sag_lowers_the_motor_voltages_by_the_exact_formula(P):
    r_int = 0.3
    base = _f(P, Effects())
    new = _f(P, Effects.parse([f"battery_sag:internal_resistance_ohm={r_int}"]))
    a = np.array(VOLTS) / VDD
    ken = P.K_E * P.N
    veff = (VDD + (r_int / P.R) * np.sum(a * ken * W)) / (1 + (r_int / P.R) * np.sum(a * a))
    # the defining relation: VDD_eff = vdd - R_int sum a_k i_k, i_k = (a_k VDD_eff - K_E N Omega_k) / R
    i = (a * veff - ken * W) / P.R
    assert veff == pytest.approx(VDD - r_int * np.sum(a * i), rel=1e-12)
    expect = _f(P, Effects(), volts=list(a * veff))
    assert np.allclose(new[MOT], expect[MOT], rtol=1e-12, atol=1e-9)
    _only(True, base, new, MOT)


def test_com_offset_adds_the_thrust_torque(P):
    dx, dy = 0.01, -0.02
    base = _f(P, Effects())
    new = _f(P, Effects.parse([f"com_offset:dx_m={dx},dy_m={dy}"]))
    u1 = P.b * float(np.sum(W**2))
    assert new[IDX["p"]] - base[IDX["p"]] == pytest.approx(-dy * u1 / P.Ixx, rel=1e-9)
    assert new[IDX["q"]] - base[IDX["q"]] == pytest.approx(dx * u1 / P.Iyy, rel=1e-9)
    _only(True, base, new, [IDX["p"], IDX["q"]])


@pytest.mark.parametrize("motor", [1, 2, 3, 4])
def test_weak_motor_scales_that_rotors_thrust_and_drag(P, motor):
    loss = 0.25
    s = _state(5.0)
    base = _f(P, Effects(), s)
    new = _f(P, Effects.parse([f"weak_motor:motor={motor},loss={loss}"]), s)
    T = P.b * W**2
    T[motor - 1] *= 1 - loss
    u1, ax, ay, az, u2, u3 = _thrust_terms(P, T, s)
    assert new[IDX["vz"]] == pytest.approx(az, rel=1e-12)
    Qd = P.d * W**2
    Qd[motor - 1] *= 1 - loss
    u4 = -Qd[0] + Qd[1] - Qd[2] + Qd[3]
    p, q, r = s[9:12]
    om = -W[0] + W[1] - W[2] + W[3]
    assert new[IDX["p"]] == pytest.approx((P.Iyy - P.Izz) / P.Ixx * q * r - P.J_TP / P.Ixx * q * om + u2 / P.Ixx, rel=1e-12)
    assert new[IDX["q"]] == pytest.approx((P.Izz - P.Ixx) / P.Iyy * p * r + P.J_TP / P.Iyy * p * om + u3 / P.Iyy, rel=1e-12)
    assert new[IDX["r"]] == pytest.approx((P.Ixx - P.Iyy) / P.Izz * p * q + u4 / P.Izz, rel=1e-12)
    # its motor equation: the drag term d Omega^2 / J_TP shrinks by (1 - loss): it speeds up
    k = 11 + motor
    assert new[k] - base[k] == pytest.approx(loss * P.d * W[motor - 1] ** 2 / P.J_TP, rel=1e-9)
    others = [12 + i for i in range(4) if i != motor - 1]
    assert np.array_equal(new[others], base[others])
    assert np.array_equal(new[:3], base[:3]) and np.array_equal(new[6:9], base[6:9])


def test_thrust_scale_scales_thrust_only(P):
    base = _f(P, Effects())
    new = _f(P, Effects.parse(["thrust_scale:scale=0.8"]))
    u1, ax, ay, az, u2, u3 = _thrust_terms(P, 0.8 * P.b * W**2, _state())
    assert new[IDX["vz"]] == pytest.approx(az, rel=1e-12)
    assert new[IDX["r"]] == base[IDX["r"]]  # drag factor unchanged
    _only(True, base, new, LIN + [IDX["p"], IDX["q"]])


def test_rotational_damping_adds_minus_k_times_rates(P):
    k = 0.02
    base = _f(P, Effects())
    new = _f(P, Effects.parse([f"rotational_damping:k_rot_nms={k}"]))
    p, q, r = _state()[9:12]
    assert new[IDX["p"]] - base[IDX["p"]] == pytest.approx(-k * p / P.Ixx, rel=1e-9)
    assert new[IDX["q"]] - base[IDX["q"]] == pytest.approx(-k * q / P.Iyy, rel=1e-9)
    assert new[IDX["r"]] - base[IDX["r"]] == pytest.approx(-k * r / P.Izz, rel=1e-9)
    _only(True, base, new, ROT)


def test_motor_deadzone_subtracts_from_every_motor_voltage(P):
    dz = 8.4  # above some of the voltages: those motors see 0 V
    base = _f(P, Effects())
    new = _f(P, Effects.parse([f"motor_deadzone:deadzone_v={dz}"]))
    expect = _f(P, Effects(), volts=[max(v - dz, 0.0) for v in VOLTS])
    assert np.array_equal(new, expect)
    _only(True, base, new, MOT)


def test_imu_delay_does_not_touch_the_plant(P):
    fx = Effects.parse(["imu_delay:delay_s=0.03"])
    assert fx.imu_delay_s == 0.03
    assert np.array_equal(_f(P, Effects()), _f(P, fx))


NEUTRAL = [
    "battery_sag:internal_resistance_ohm=0",
    "com_offset:dx_m=0,dy_m=0",
    "weak_motor:motor=3,loss=0",
    "thrust_scale:scale=1",
    "rotational_damping:k_rot_nms=0",
    "motor_deadzone:deadzone_v=0",
    "imu_delay:delay_s=0",
    "none",
]


@pytest.mark.parametrize("text", NEUTRAL)
def test_neutral_parameter_changes_nothing_over_a_flight(P, D, text):
    fx = Effects.parse([text])
    runs = []
    for effects in (Effects(), fx):
        plant = Plant(P, effects)
        plant.reset(_state(1.0))
        plant.advance(VOLTS, 0.5)
        runs.append(plant.state)
    assert np.array_equal(runs[0], runs[1])


def test_effects_compose(P):
    """Terms on different parts add: com_offset + rotational_damping torques add, and
    thrust_scale with weak_motor multiply that rotor's thrust."""
    base = _f(P, Effects())
    a = _f(P, Effects.parse(["com_offset:dx_m=0.01,dy_m=0.02"]))
    b = _f(P, Effects.parse(["rotational_damping:k_rot_nms=0.03"]))
    ab = _f(P, Effects.parse(["com_offset:dx_m=0.01,dy_m=0.02", "rotational_damping:k_rot_nms=0.03"]))
    assert np.allclose(ab - base, (a - base) + (b - base), rtol=1e-9, atol=1e-12)
    s = _state(5.0)
    both = _f(P, Effects.parse(["thrust_scale:scale=1.2", "weak_motor:motor=1,loss=0.5"]), s)
    T = 1.2 * P.b * W**2
    T[0] *= 0.5
    assert both[IDX["vz"]] == pytest.approx(_thrust_terms(P, T, s)[3], rel=1e-12)
