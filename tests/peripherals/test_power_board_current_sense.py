"""The motor power board: eq. 6.56, the thesis motor current, the 100 Hz Butterworth current
sense (against the analytic step response), the 5.1 V clamp and the TD310 over-current trip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from peripherals.power_board import CurrentSenseFilter, PowerBoard
from plant.params import load_params
from tests.peripherals.helpers import TB, ScriptedTruth

P = load_params()


def board(omega=lambda s: 0.0, motor=2, **kw):
    truth = ScriptedTruth(lambda s: dict(omega_rad_s=tuple(omega(s) if m == motor else 0.0 for m in (1, 2, 3, 4))))
    return PowerBoard(truth, motor, P, **kw)


def test_mean_voltage_is_vdd_code_over_255():
    b = board(omega=lambda s: 300.0)                         # spinning: a small current
    for code in (0, 1, 128, 196, 255):
        b.set_duty(TB.cycles(0.001 * code), code)
        assert b.mean_voltage(TB.cycles(0.001 * code)) == pytest.approx(P.VDD * code / 255)
    with pytest.raises(ValueError):
        b.set_duty(TB.cycles(1), 256)
    with pytest.raises(ValueError):
        b.set_duty(TB.cycles(1), 12.5)
    b.set_duty(TB.cycles(1), np.int64(100))                   # a numpy code from a register
    assert b.mean_voltage(TB.cycles(1)) == pytest.approx(P.VDD * 100 / 255)


def test_mean_voltage_can_take_the_plants_own_speed():
    b = board(omega=lambda s: 0.0)                            # truth says stalled...
    b.set_duty(0, 255)
    for k in range(1, 100):                                   # ...but the plant says spinning
        assert b.mean_voltage(TB.cycles(0.001 * k), omega_rad_s=290.0) == pytest.approx(P.VDD)
    assert not b.tripped


def test_hover_current_matches_the_thesis_motor():
    b = board(omega=lambda s: 212.7)
    b.set_duty(0, 196)
    i = b.motor_current_a(TB.cycles(0.01))
    assert i == pytest.approx((P.VDD * 196 / 255 - P.K_E * P.N * 212.7) / P.R)
    assert i == pytest.approx(1.57, abs=0.05)                # facts.md: about 1.57 A per motor
    b2 = board(omega=lambda s: 400.0)                        # back-EMF above the supply
    b2.set_duty(0, 100)
    assert b2.motor_current_a(TB.cycles(0.01)) == 0.0        # no reverse current


def test_current_sense_step_is_the_analytic_butterworth_step_whatever_the_call_times():
    omega = 150.0
    b = board(omega=lambda s: omega)
    t0 = TB.cycles(0.002)
    b.set_duty(t0, 128)
    a = 128 / 255
    i = (P.VDD * a - P.K_E * P.N * omega) / P.R
    final = a * i                                            # 10 x 0.1 ohm x mean shunt current
    ref = CurrentSenseFilter()
    rng = np.random.default_rng(0)
    t = t0
    worst = 0.0
    for _ in range(300):
        t += int(rng.integers(1, TB.cycles(0.0003)))          # irregular ADC sampling
        v = b.current_sense.voltage(t)
        expect = final * ref.step_response(TB.seconds(t - t0)) / 10.0
        worst = max(worst, abs(v - expect))
    assert worst < 1e-9
    # the Butterworth signature: 4.3 % overshoot at t = pi / wd
    wd = 2 * math.pi * 100 * math.sqrt(0.5)
    peak = ref.step_response(math.pi / wd) / 10
    assert peak == pytest.approx(1 + math.exp(-math.pi), rel=1e-12)
    b3 = board(omega=lambda s: omega)
    b3.set_duty(0, 128)
    assert b3.current_sense.voltage(TB.cycles(math.pi / wd)) == pytest.approx(final * (1 + math.exp(-math.pi)), rel=1e-6)
    assert b3.current_sense.voltage(TB.cycles(0.1)) == pytest.approx(final, rel=1e-9)


def test_filter_attenuates_3db_at_100hz():
    f = CurrentSenseFilter(gain=1.0)
    dt = 1e-5
    out = []
    for k in range(int(0.2 / dt)):
        f.advance(dt, math.sin(2 * math.pi * 100 * k * dt))
        out.append(f.y)
    amp = max(out[len(out) // 2:])
    assert amp == pytest.approx(1 / math.sqrt(2), rel=0.01)


def test_zener_clamps_the_adc_pin_at_5_1_volts():
    b = board(omega=lambda s: 0.0, trip_a=math.inf)          # stalled, trip disabled
    b.set_duty(0, 255)                                        # 11 V / 0.6 ohm = 18 A -> 18 V
    assert b.current_sense.voltage(TB.cycles(0.2)) == 5.1
    assert b.filter.y > 15


def test_a_stalled_motor_trips_after_the_blanking_and_rearms_on_zero():
    b = board(omega=lambda s: 0.0)
    b.set_duty(0, 255)
    t = 0
    while not b.tripped and t < TB.cycles(0.2):
        t += TB.cycles(0.001)
        b.mean_voltage(t)
    assert b.tripped and b.tripped_at == TB.cycles(0.050)
    assert b.mean_voltage(t) == 0.0 and b.motor_current_a(t) == 0.0
    assert b.alarm.level(t) == 1 and b.alarm.level(t - 1) == 0
    assert b.alarm.next_edge(0) == (TB.cycles(0.050), 1)
    b.set_duty(t + TB.cycles(0.01), 200)                      # non-zero: still latched
    assert b.tripped and b.mean_voltage(t + TB.cycles(0.01)) == 0.0
    b.set_duty(t + TB.cycles(0.02), 0)
    assert not b.tripped and b.alarm.level(t + TB.cycles(0.02)) == 0


def test_a_healthy_spin_up_does_not_trip():
    # the thesis motor spinning up from rest with its ~45 ms mechanical time constant
    tau = 1 / 22.5
    for code in (196, 255):
        v = P.VDD * code / 255
        # steady speed: v = R i + K_E N w with K_M eta N i = d w^2
        c2 = P.R * P.d / (P.K_M * P.eta * P.N)
        c1 = P.K_E * P.N
        w_ss = (-c1 + math.sqrt(c1 * c1 + 4 * c2 * v)) / (2 * c2)
        b = board(omega=lambda s: w_ss * (1 - math.exp(-s / tau)))
        b.set_duty(0, code)
        peak = 0.0
        for k in range(1, 300):
            peak = max(peak, b.motor_current_a(TB.cycles(0.001 * k)))
        assert peak > 12.0 and not b.tripped                  # over 12 A briefly, not for 50 ms


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(1, TB.cycles(0.004)), min_size=1, max_size=40), st.floats(-5, 5), st.floats(-1e3, 1e3))
def test_filter_integration_does_not_depend_on_how_time_is_cut(cuts, y0, dy0):
    """Exact discretisation: many short steps with the input held equal one long step."""
    a, b = CurrentSenseFilter(), CurrentSenseFilter()
    a.y = b.y = y0
    a.dy = b.dy = dy0
    for h in cuts:
        a.advance(TB.seconds(h), 0.3)
    b.advance(TB.seconds(sum(cuts)), 0.3)
    assert a.y == pytest.approx(b.y, abs=1e-9, rel=1e-9)
    assert a.dy == pytest.approx(b.dy, abs=1e-6, rel=1e-9)
