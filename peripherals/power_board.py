"""Motor power board (thesis ch. 8): TD310 driver + RFP25N05 MOSFET, shunt, current sense.

One board per motor. It is fed by a PWM output (bus.PwmSink), drives the motor with the mean
voltage v = VDD * code / 255 (thesis eq. 6.56): its output is a bus.MotorLoad (the plant's
voltage input), told each new voltage as it takes effect, at each PWM update and at a trip;
`mean_voltage(t)` gives the same figure to a caller that asks. It gives the MCU two signals:
the filtered current on an ADC pin (bus.AnalogDevice, `board.current_sense`) and the TD310's
alarm on a digital pin (bus.PinSource, `board.alarm`).

Facts (facts.md "Motor power boards"): 0.1 ohm shunt; Sallen-Key low pass, gain 10, 100 Hz,
Butterworth; 5.1 V zener before the ADC; the TD310 trips on over-current and raises an alarm.

Our modelling choices (docs/peripherals.md):
- motor current from the thesis motor (eq. 3.33 at the mean voltage, inductance neglected as
  the thesis does): i = (v - K_E N omega_P) / R, omega_P the propeller speed of the truth, and
  never negative (the low-side MOSFET with its freewheel diode cannot drive current back);
- the shunt sits in the MOSFET's source: it carries the motor current only during the on-time,
  so its mean current is a * i (a = code / 255, as in the battery_sag effect of effects.md); the
  100 Hz filter removes the PWM ripple, so the filter input is 10 * 0.1 ohm * a * i (1 V per A);
- the filter, H(s) = K w0^2 / (s^2 + 2 zeta w0 s + w0^2), zeta = 1/sqrt(2), is integrated
  EXACTLY between calls on the integer time base (closed-form matrix exponential of its 2x2
  state matrix, input held since the previous call: a zero-order hold on the call instants);
- the zener clamps the pin to [-0.6 V, 5.1 V] (forward drop below, zener voltage above);
- over-current trip (TD310 current-limit comparator): when the on-time current exceeds
  TRIP_A = 12 A without a break for TRIP_BLANK_S = 50 ms, the driver latches off (v = 0) and
  the alarm pin goes high. 12 A is above a healthy motor's spin-up current once it has turned
  for ~10-25 ms (the thesis motor starts at v / R = 18 A and falls as it spins up, mechanical
  time constant ~45 ms), and below the 18 A of a stalled motor at full code; the 50 ms blanking
  lets a normal start through and catches a stall. Reset: the latch and the alarm clear at the
  first set_duty(t, 0) after the trip (the firmware commands zero to re-arm it).
"""

from __future__ import annotations

import math
import operator
from typing import Any, Final

from mypy_extensions import mypyc_attr

from peripherals.bus import MotorLoad, TruthSource
from peripherals.truth import TruthBase, native_truth
from quadbase.ports import AnalogSource, DutySink
from quadbase.timebase import DEFAULT_TIMEBASE, TimeBase

SHUNT_OHM: Final = 0.1             # thesis ch. 8
AMP_GAIN: Final = 10.0             # Sallen-Key gain, thesis ch. 8
FILTER_FC_HZ: Final = 100.0        # thesis ch. 8
FILTER_ZETA: Final = 1 / math.sqrt(2)   # Butterworth
ZENER_V: Final = 5.1               # thesis ch. 8
ZENER_FORWARD_V: Final = -0.6      # silicon forward drop when the signal goes negative
TRIP_A: Final = 12.0               # our choice (see the module docstring)
TRIP_BLANK_S: Final = 0.050        # our choice
CODE_MAX: Final = 255              # thesis eq. 6.56


def pwm_code(code: object) -> int:
    """A PWM compare value as set_duty takes it: an int 0..255 or a numpy integer (a register
    value); a float, a bool or anything out of range is a ValueError."""
    if type(code) is int and 0 <= code <= CODE_MAX:     # the common case: a plain int in range
        return code
    try:
        c = operator.index(code)  # type: ignore[arg-type]   # int or numpy integer; not a float or bool
    except TypeError:
        raise ValueError(f"PWM code must be an int 0..255, got {code!r}") from None
    if isinstance(code, bool) or not 0 <= c <= CODE_MAX:
        raise ValueError(f"PWM code must be an int 0..255, got {code!r}")
    return c


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class _Coef:
    """e^(A h)'s scalar terms for one interval h (s): e^(s h), cos(wd h), sin(wd h) / wd."""

    def __init__(self, h: float, es: float, c: float, sn: float) -> None:
        self.h = h
        self.es = es
        self.c = c
        self.sn = sn


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class CurrentSenseFilter:
    """The x10 Sallen-Key 2nd-order Butterworth low pass, exact between calls.

    State x = (y, dy/dt); dx/dt = A x + B u with A = [[0, 1], [-w0^2, -2 zeta w0]]; for an input
    u held over h seconds x(h) = x_ss + e^(A h) (x(0) - x_ss), x_ss = (K u, 0), with
    e^(A h) = e^(s h) [cos(wd h) I + sin(wd h) / wd (A - s I)], s = -zeta w0, wd = w0 sqrt(1-zeta^2)
    (Cayley-Hamilton for a 2x2 matrix with complex eigenvalues s +/- j wd)."""

    def __init__(self, gain: float = AMP_GAIN, fc_hz: float = FILTER_FC_HZ, zeta: float = FILTER_ZETA) -> None:
        self.k = float(gain)
        self.w0 = 2 * math.pi * fc_hz
        self.zeta = float(zeta)
        self.s = -zeta * self.w0
        self.wd = self.w0 * math.sqrt(1 - zeta * zeta)
        self.y = 0.0
        self.dy = 0.0
        self._coef: dict[float, _Coef] = {}   # h (s) -> e^(s h), cos(wd h), sin(wd h) / wd
        self._last = _Coef(0.0, 1.0, 1.0, 0.0)   # the latest h's (h = 0 never asked: advance returns)
        # A - s I, whose terms depend on the filter only (the same expressions, evaluated once)
        self._a10 = -self.w0 ** 2
        self._a11 = -2 * self.zeta * self.w0 - self.s

    def advance(self, h_s: float, u: float) -> None:
        if h_s <= 0:
            return
        yss = self.k * u
        e0, e1 = self.y - yss, self.dy
        # e^(A h) depends on h only, and the board is asked at a few recurring intervals (the
        # 10 ms PWM updates, the ADC scan spacing): the same floats, computed once per h
        coef = self._last
        if coef.h != h_s:
            got = self._coef.get(h_s)
            if got is None:
                if len(self._coef) > 64:
                    self._coef.clear()
                got = self._coef[h_s] = _Coef(h_s, math.exp(self.s * h_s), math.cos(self.wd * h_s),
                                              math.sin(self.wd * h_s) / self.wd)
            coef = self._last = got
        es, c, sn = coef.es, coef.c, coef.sn
        a00, a01 = -self.s, 1.0                           # A - s I
        a10, a11 = self._a10, self._a11
        self.y = yss + es * (c * e0 + sn * (a00 * e0 + a01 * e1))
        self.dy = es * (c * e1 + sn * (a10 * e0 + a11 * e1))

    def step_response(self, t_s: float) -> float:
        """Analytic unit-step response of K w0^2/(s^2+2 zeta w0 s+w0^2) (for the tests)."""
        z = self.zeta
        return self.k * (1 - math.exp(self.s * t_s) * (math.cos(self.wd * t_s) + z / math.sqrt(1 - z * z) * math.sin(self.wd * t_s)))


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class PowerBoard(DutySink):
    """One motor's power board: bus.PwmSink (a DutySink: its TIM calls it natively), with
    `current_sense` and `alarm` pins."""

    def __init__(
        self,
        truth: TruthSource,
        motor: int,
        params: object = None,
        *,
        timebase: TimeBase = DEFAULT_TIMEBASE,
        vdd_v: float | None = None,
        trip_a: float = TRIP_A,
        trip_blank_s: float = TRIP_BLANK_S,
        load: MotorLoad | None = None,
    ) -> None:
        if motor not in (1, 2, 3, 4):
            raise ValueError(f"motor must be 1..4 (thesis numbering), got {motor!r}")
        if params is None:
            from plant.params import load_params

            params = load_params()
        self.truth = truth
        self._truth: TruthBase = native_truth(truth)     # called natively when it is the plant
        self.motor = motor
        self._mi = motor - 1                  # index into VehicleTruth.omega_rad_s
        self.tb = timebase
        self._hz: int = timebase.mclk_hz
        P: Any = params
        self.ke_prop, self.R = float(P.ke_prop), float(P.R)
        self.vdd_v = float(P.VDD if vdd_v is None else vdd_v)
        self.trip_a = float(trip_a)
        self.trip_blank: int = timebase.cycles(trip_blank_s)
        self.code = 0
        self.tripped_at: int | None = None    # latch set time
        self.alarm_edges: list[tuple[int, int]] = []   # (time, level) history of the alarm pin
        self.filter = CurrentSenseFilter()
        self._t = 0
        self._u = 0.0                          # filter input held since self._t (V)
        self._i = 0.0                          # motor current at self._t (A)
        self._over_since: int | None = None
        self.current_sense = _CurrentSensePin(self)
        self.alarm = _AlarmPin(self)
        self.load: MotorLoad | None = load     # the motor terminals (the plant), if driven

    # --- bus.PwmSink ---
    def set_duty(self, t: int, code: object) -> None:
        code = pwm_code(code)
        self._advance(t)
        self.code = code
        if code == 0 and self.tripped_at is not None:
            self.tripped_at = None                 # the re-arm rule
            self._over_since = None
            self.alarm_edges.append((t, 0))
        if self.load is not None:                  # before the sample: the motor sees it from t on
            self._drive(t, 0.0 if self.tripped_at is not None else self.vdd_v * code / CODE_MAX)
        self._sample(t)

    def _drive(self, t: int, volts: float) -> None:
        load = self.load
        if isinstance(load, TruthBase):
            load.set_motor_volts(t, self.motor, volts)      # the emulation's plant: a C call
        elif load is not None:
            load.set_motor_volts(t, self.motor, volts)

    # --- for the plant integration ---
    def mean_voltage(self, t: int, omega_rad_s: float | None = None) -> float:
        """Mean motor voltage (V) from t on: VDD * code / 255 (eq. 6.56), 0 while tripped.

        A plant integration that calls this from inside its own step passes its propeller
        speed, so that the board does not ask the TruthSource (the plant) for it."""
        self._advance(t)
        self._sample(t, omega_rad_s)
        return 0.0 if self.tripped_at is not None else self.vdd_v * self.code / CODE_MAX

    def motor_current_a(self, t: int) -> float:
        self._advance(t)
        self._sample(t)
        return self._i

    @property
    def tripped(self) -> bool:
        return self.tripped_at is not None

    # --- bus.TimedDevice: the trip instant ---
    def next_event_time(self) -> int | None:
        if self._over_since is not None and self.tripped_at is None:
            return self._over_since + self.trip_blank
        return None

    def tick(self, t: int) -> None:
        self._advance(t)
        self._sample(t)

    # --- inside ---
    def _advance(self, t: int) -> None:
        if t < self._t:
            raise ValueError(f"PowerBoard: time went back from {self._t} to {t}")
        self.filter.advance((t - self._t) / self._hz, self._u)        # TimeBase.seconds, inlined
        self._t = t

    def _sample(self, t: int, omega: float | None = None) -> None:
        """Motor and shunt currents at t, held until the next call; the trip comparator."""
        v = 0.0 if self.tripped_at is not None else self.vdd_v * self.code / CODE_MAX
        if omega is None:
            omega = self._truth.at(t).omega(self._mi)
        i = max(0.0, (v - self.ke_prop * omega) / self.R)
        self._i = i
        duty = self.code / CODE_MAX if self.tripped_at is None else 0.0
        self._u = SHUNT_OHM * duty * i            # mean shunt voltage; the filter adds x10
        if self.tripped_at is None and duty > 0 and i > self.trip_a:
            if self._over_since is None:
                self._over_since = t
            elif t - self._over_since >= self.trip_blank:
                self.tripped_at = t
                self.alarm_edges.append((t, 1))
                self._i = 0.0
                self._u = 0.0
                if self.load is not None:          # the driver latches off: the motor sees 0 V
                    self._drive(t, 0.0)
        else:
            self._over_since = None


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class _CurrentSensePin(AnalogSource):
    """The ADC pin of the current sense (bus.AnalogDevice, an AnalogSource): filter output
    through the zener."""

    def __init__(self, board: PowerBoard) -> None:
        self.board = board

    def voltage(self, t: int) -> float:
        b = self.board
        b._advance(t)
        b._sample(t)
        return min(max(b.filter.y, ZENER_FORWARD_V), ZENER_V)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class _AlarmPin:
    """The TD310 alarm output (bus.PinSource): 1 while the over-current latch is set."""

    def __init__(self, board: PowerBoard) -> None:
        self.board = board

    def level(self, t: int) -> int:
        lvl = 0
        for when, l in self.board.alarm_edges:
            if when <= t:
                lvl = l
        return lvl

    def next_edge(self, after: int) -> tuple[int, int] | None:
        for when, l in self.board.alarm_edges:
            if when > after:
                return when, l
        return None                            # a future trip is not known until it happens
