"""Disturbance rejection of the attitude loops, in closed loop with plant.model.Plant.

A 10 mm centre-of-mass offset is a 0.1 N m steady torque at hover thrust (694 deg/s^2 of pitch
acceleration), a 15 % weaker motor about 0.09 N m of roll: both well inside the motors'
authority, and both flipped the vehicle with the first controller (integrator authority
KI x ILIM of 40 deg/s^2, the integrator held beyond 2 deg of error, every saturated motor cut
alone). docs/controller.md, "Disturbance rejection".
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.firmware._inputs import inputs
from firmware.control import consts as K
from firmware.control.output import omega2, volts_mv, w2_top
from firmware.controller import FLY, Controller
from tests.firmware.test_controller_closed_loop import fly, rc_for

Q20 = 1 << 20


def _hold(effect: str):
    log = fly(9.0, lambda t: rc_for(0.5), z0=0.5, effects=(effect,))
    assert all(r[5].mode == FLY for r in log)
    z_min = min(r[4] for r in log)
    peak = max(max(abs(r[1]), abs(r[2])) for r in log)
    tail = [r for r in log if r[0] >= 6.0]   # the step at t = 0 settled (1 deg at ~5 s)
    hold = max(max(abs(r[1]), abs(r[2])) for r in tail)
    return log, z_min, peak, hold, tail[-1][5]


def test_com_offset_torque_is_taken_by_the_integrator_and_the_attitude_holds():
    # dx 10 mm, dy -5 mm: torque (-dy U1, dx U1) = (0.049, 0.098) N m at hover, from t = 0
    log, z_min, peak, hold, out = _hold("com_offset:dx_m=0.01,dy_m=-0.005")
    assert z_min > 0.3, z_min               # stays airborne (it hit the ground in 1 s)
    assert peak < 45, peak                  # the transient of a torque step from t = 0
    assert hold < 1.0, hold                 # then the thesis's static figure
    # the I terms carry the torques: U/I in deg/s^2, the sign opposing them
    want_pitch = -0.01 * 9.81 / 8.1e-3 * 180 / math.pi
    want_roll = -0.005 * 9.81 / 8.1e-3 * 180 / math.pi
    assert out.i_pitch / 65536 == pytest.approx(want_pitch, rel=0.15)
    assert out.i_roll / 65536 == pytest.approx(want_roll, rel=0.15)


def test_weak_motor_is_compensated_and_the_attitude_holds():
    log, z_min, peak, hold, out = _hold("weak_motor:motor=2,loss=0.15")
    assert z_min > 0.3, z_min
    assert peak < 45, peak
    assert hold < 1.0, hold
    # motor 2 (right) makes 15 % less thrust: a positive roll torque 0.15 (m g / 4) l, held by
    # a negative U2 from the integrator
    want_roll = -0.15 * 9.81 / 4 * 0.235 / 8.1e-3 * 180 / math.pi
    assert out.i_roll / 65536 == pytest.approx(want_roll, rel=0.2)


def test_roll_torque_gusts_at_the_crossover_stay_within_the_static_figure():
    # the gusty scenario's roll gust: 0.004 N m, 1-cosine, every 1.5 s (28 deg/s^2 peak, 4.2 rad/s)
    def gust(t: float):
        return (0.004 * 0.5 * (1 - math.cos(2 * math.pi * (t - 1.0) / 1.5)) if t >= 1.0 else 0.0, 0.0, 0.0)
    log = fly(8.5, lambda t: rc_for(0.5), z0=0.5, torque_of_t=gust)
    roll = max(abs(r[1]) for r in log if r[0] >= 1.0)
    # 1.24 deg here (2.4 deg with the 5 rad/s gains of the first design); the thesis's 1 deg is
    # not reached: the gust sits at the loop's crossover (docs/controller.md)
    assert roll < 1.5, roll


def test_a_steady_error_beyond_ierr_is_integrated():
    # 10 deg of roll held by a torque the P and D terms cannot remove: the integrator must act
    c = Controller()
    for _ in range(100):
        out = c.step(inputs(roll_q20=-10 * Q20))
    assert c.pid[0].integ == pytest.approx(99 * 10 * Q20 // 100, rel=0.02)   # ~1 s x 10 deg
    assert out.i_roll > 0


def test_an_error_closing_fast_beyond_ierr_is_not_integrated():
    # a reference step being flown out: 10 deg of error closing at 40 deg/s (0.25 s to go,
    # inside ISEP_TAU = 0.5 s): the P and D terms' business, the integrator holds
    c = Controller()
    c.step(inputs(roll_q20=-30 * Q20))
    for k in range(40):
        c.step(inputs(roll_q20=round((-30 + 0.4 * k) * Q20)))
    integ = c.pid[0].integ
    for k in range(40, 45):
        c.step(inputs(roll_q20=round((-30 + 0.4 * k) * Q20)))
    assert c.pid[0].integ == integ


def test_mixer_keeps_the_torque_when_the_thrust_asks_beyond_vdd():
    # tilt compensation asking 2 m g with a roll torque: thrust gives way, the torque does not
    u1 = 2 * (K.M_Q16 * K.G_Q16 >> 16)
    u2 = 1 << 22                                         # 0.25 N m
    w = omega2(u1, u2, 0, 0, 11000)
    top = w2_top(11000)
    assert max(w) <= top
    assert volts_mv(w[3], 11000) <= 11000 and volts_mv(w[3], 11000) >= 10990   # motor 4 at VDD
    assert 0.235 * 54.2e-6 * (w[3] - w[1]) == pytest.approx(0.25, rel=0.01)
    v = [volts_mv(x, 11000) for x in w]
    assert v[3] - v[1] > 2000                            # the differential voltage is there
    # without saturation the thrust part is the one asked for
    w = omega2(K.M_Q16 * K.G_Q16 >> 16, u2, 0, 0, 11000)
    assert (w[1] + w[3]) // 2 == pytest.approx(K.W2_HOVER, abs=2)


@settings(max_examples=300, deadline=None)
@given(u1=st.integers(0, K.U1_MAX_Q16), u2=st.integers(-(1 << 23), 1 << 23),
       u3=st.integers(-(1 << 23), 1 << 23), u4=st.integers(-(1 << 21), 1 << 21),
       vdd=st.integers(9000, 12600))
def test_mixer_priority_delivers_the_torques_whenever_they_fit(u1, u2, u3, u4, vdd):
    # U2, U3 up to +/-0.5 N m, U4 up to +/-0.125 N m, any thrust, supplies of 9..12.6 V
    w = omega2(u1, u2, u3, u4, vdd)
    top = w2_top(vdd)
    t2 = (u2 * K.INV_2LB_Q8) >> 32
    t3 = (u3 * K.INV_2LB_Q8) >> 32
    t4 = (u4 * K.INV_4D_Q8) >> 32
    d = (-t3 - t4, -t2 + t4, t3 - t4, t2 + t4)
    if max(d) - min(d) <= top:
        assert all(0 <= x <= top for x in w)          # no motor asked beyond 0 or VDD
        # the differences between motors (the torques) are exactly those asked for
        assert [w[i] - w[0] for i in range(4)] == [d[i] - d[0] for i in range(4)]
        # and the thrust part is the one asked for whenever it fits as it is
        t1 = (u1 * K.INV_4B_Q8) >> 24
        if -min(d) <= t1 <= top - max(d):
            assert w[0] - d[0] == t1
