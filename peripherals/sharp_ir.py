"""Sharp GP2D12 infrared distance sensor on an ADC pin (bus.AnalogDevice), the thesis's IR.

Datasheet facts (Sharp GP2D12; facts.md "Sharp IR distance sensor"):
- output voltage against distance, 10..80 cm, the CURVE_MV_CM points of facts.md;
- below the 10 cm minimum the output folds back: it FALLS again as the target gets nearer, so
  a near target reads like a far one (the reason the firmware fuses it with the SONAR);
- one measurement every 38.3 ms +/- 9.6 ms; the output holds between measurements;
- the output is unstable for the first measurement after power-on.

Our modelling choices (docs/peripherals.md):
- distance along the body's down axis: z / (cos phi cos theta) (peripherals/ground.py);
- fold-back below 10 cm: FOLDBACK_MV_CM, our reading of the datasheet's "analog output voltage
  vs distance" figure (peak 2.45 V at 10 cm, about 1.6 V at 4 cm, 0.4 V touching the target);
- beyond 80 cm: V = 420 mV * 80 cm / d (the curve's own V*d ~ const tail, 450*75 ~ 420*80);
  never below 0.25 V (the floor it shows with no target in range, reached at 134 cm);
- this unit's period is drawn once, uniformly in 38.3 +/- 9.6 ms, from the Generator given;
  updates at first_update + k * period; before the first update the output is 0 V;
- each update adds N(0, NOISE_MV) to the voltage; the truth is sampled at the update instant
  when the scheduler ticks the device there (bus.TimedDevice), else at the first call after it.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from mypy_extensions import mypyc_attr

from peripherals.bus import TruthSource
from peripherals.ground import axis_range_m
from peripherals.truth import TruthBase, native_truth
from quadbase.ports import AnalogSource
from quadbase.timebase import DEFAULT_TIMEBASE, TimeBase

# (mV, cm), facts.md: the GP2D12 characteristic the firmware's 34-point table is built from
CURVE_MV_CM: tuple[tuple[int, int], ...] = (
    (2450, 10), (2125, 12), (1860, 14), (1660, 16), (1520, 18), (1380, 20), (975, 30),
    (850, 35), (760, 40), (680, 45), (620, 50), (580, 55), (540, 60), (510, 65), (480, 70),
    (450, 75), (420, 80),
)
# (cm, mV) below the minimum range: the fold-back (our reading of the datasheet figure)
FOLDBACK_CM_MV: tuple[tuple[float, float], ...] = ((0.0, 400.0), (2.0, 1000.0), (4.0, 1600.0),
                                                   (6.0, 2000.0), (8.0, 2300.0), (10.0, 2450.0))
MIN_RANGE_CM: Final = 10.0
MAX_RANGE_CM: Final = 80.0
NO_TARGET_MV: Final = 250.0
PERIOD_MEAN_S: Final = 0.0383
PERIOD_SPREAD_S: Final = 0.0096
NOISE_MV: Final = 10.0                     # our choice: 10 mV standard deviation per measurement
NOISE_BLOCK: Final = 256                   # noise samples drawn per numpy call

_CM = np.array([c for _, c in CURVE_MV_CM], dtype=np.float64)       # increasing
_MV = np.array([m for m, _ in CURVE_MV_CM], dtype=np.float64)       # decreasing


def curve_mv_cm() -> tuple[tuple[int, int], ...]:
    """The datasheet points (mV, cm), for the firmware's linearisation table."""
    return CURVE_MV_CM


# the same tables as Python floats, for interp()
_CURVE_CM: tuple[float, ...] = tuple(float(c) for _, c in CURVE_MV_CM)
_CURVE_MV: tuple[float, ...] = tuple(float(m) for m, _ in CURVE_MV_CM)
_FOLD_CM: tuple[float, ...] = tuple(c for c, _ in FOLDBACK_CM_MV)
_FOLD_MV: tuple[float, ...] = tuple(m for _, m in FOLDBACK_CM_MV)


def interp(x: float, xp: tuple[float, ...], fp: tuple[float, ...]) -> float:
    """np.interp(x, xp, fp) for one non-NaN x and strictly increasing xp: numpy's own steps
    (numpy/_core/src/multiarray/compiled_base.c, arr_interp) in the same order, so the same
    double (tests/peripherals/test_sharp_ir_device.py holds the two equal); a scalar np.interp
    call costs ~20 us of argument conversion, this ~1 us (less compiled)."""
    n = len(xp)
    if x < xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    j = 0
    while xp[j + 1] <= x:             # xp[j] <= x < xp[j + 1]
        j += 1
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (x - xp[j]) + fp[j]


def voltage_for_distance_mv(d_cm: float) -> float:
    """Noise-free output (mV) for a target d_cm away along the beam (the whole characteristic,
    fold-back included)."""
    if d_cm != d_cm or d_cm == float("inf"):
        return NO_TARGET_MV
    if d_cm < MIN_RANGE_CM:
        return interp(max(d_cm, 0.0), _FOLD_CM, _FOLD_MV)
    if d_cm <= MAX_RANGE_CM:
        return interp(d_cm, _CURVE_CM, _CURVE_MV)
    return max(_CURVE_MV[-1] * MAX_RANGE_CM / d_cm, NO_TARGET_MV)


def distance_for_voltage_cm(mv: float) -> float:
    """Inverse of the datasheet curve on 10..80 cm (what a linearising firmware computes);
    voltages outside the curve clamp to its ends."""
    return float(np.interp(mv, _MV[::-1], _CM[::-1]))


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class SharpGP2D12(AnalogSource):
    """The IR sensor's output pin: bus.AnalogDevice plus bus.TimedDevice update events."""

    def __init__(
        self,
        truth: TruthSource,
        rng: np.random.Generator,
        *,
        timebase: TimeBase = DEFAULT_TIMEBASE,
        period_s: float | None = None,
        first_update_s: float | None = None,
        noise_mv: float = NOISE_MV,
    ) -> None:
        self.truth = truth
        self._truth: TruthBase = native_truth(truth)     # called natively when it is the plant
        self.rng = rng
        self.tb = timebase
        if period_s is None:
            period_s = float(rng.uniform(PERIOD_MEAN_S - PERIOD_SPREAD_S, PERIOD_MEAN_S + PERIOD_SPREAD_S))
        self.period_s = period_s
        self.period = timebase.cycles(period_s)
        self.first = timebase.cycles(period_s if first_update_s is None else first_update_s)
        self.noise_mv = noise_mv
        self._noise_block: list[float] = []
        self._noise_i = 0
        self._k = -1                     # index of the update the output shows
        self._v = 0.0                    # volts on the pin
        self.last_distance_cm: float | None = None

    def update_time(self, k: int) -> int:
        return self.first + k * self.period

    # --- bus.TimedDevice ---
    def next_event_time(self) -> int | None:
        return self.update_time(self._k + 1)

    def tick(self, t: int) -> None:
        self._catch_up(t)

    # --- bus.AnalogDevice ---
    def voltage(self, t: int) -> float:
        self._catch_up(t)
        return self._v

    def _noise(self) -> float:
        """The next N(0, noise_mv) sample, mV. Drawn NOISE_BLOCK at a time: the Generator gives
        the same numbers as one scalar draw per update (the device owns its generator)."""
        if self._noise_i >= len(self._noise_block):
            self._noise_block = self.rng.normal(0.0, self.noise_mv, NOISE_BLOCK).tolist()
            self._noise_i = 0
        self._noise_i += 1
        return self._noise_block[self._noise_i - 1]

    def _catch_up(self, t: int) -> None:
        if t < self.first:
            return
        k = (t - self.first) // self.period
        if k == self._k:
            return
        # updates missed between calls are not observable: only the latest one is computed
        self._k = k
        d_cm = axis_range_m(self._truth.at(t)) * 100.0
        self.last_distance_cm = d_cm
        mv = voltage_for_distance_mv(d_cm) + self._noise()
        self._v = max(mv, 0.0) / 1000.0
