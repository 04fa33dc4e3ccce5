"""A scenario's references and stick positions as the emulation asks for them, once a cycle:
compiled with the hot path (quadhil/compiled.py); quadhil/scenario.py, which parses and checks
the scenarios, stays Python and builds these from its segments.

Each segment holds a channel or ramps it linearly from `from` to `to` across the segment; past
a segment's end its end values hold (docs/scenarios.md).
"""

from __future__ import annotations

from bisect import bisect_right
from typing import Any, ClassVar, Sequence

from mypy_extensions import mypyc_attr

# The four references of the thesis controller (ch. 4.2) and their units.
REF_AXES = ("roll_deg", "pitch_deg", "yaw_rate_dps", "height_m")
# Stick channels of the RC receiver (peripherals/rc_receiver.py): positions in -1..1.
STICK_CHANNELS = ("stick_throttle", "stick_roll", "stick_pitch", "stick_yaw", "stick_mode")


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class Ramps:
    """One table (a segment's refs or sticks) as plain floats for the per-cycle look-ups:
    segment_index by bisect on the start times (np.searchsorted side="right" on the same floats
    gives the same index), each channel's (from, to) pair and the segment's t0, t1, duration."""

    def __init__(self, segments: Sequence[Any], table: str, names: tuple[str, ...]) -> None:
        self.t0: list[float] = [float(s.t0_s) for s in segments]
        self.t1: list[float] = [float(s.t1_s) for s in segments]
        self.dur: list[float] = [float(s.duration_s) for s in segments]
        self.ab: list[list[float]] = [[float(x) for name in names for x in getattr(s, table)[name]]
                                      for s in segments]
        self.last: int = len(segments) - 1

    def index(self, t_s: float) -> int:
        i = bisect_right(self.t0, t_s) - 1
        return min(max(i, 0), self.last)

    def value(self, i: int, j: int, t_s: float) -> float:
        """Channel j of segment i at t_s: its ramp, held at the end values from t1 on."""
        ab = self.ab[i]
        a = ab[2 * j]
        b = ab[2 * j + 1]
        t1 = self.t1[i]
        if a == b or t_s >= t1:
            return b if t_s >= t1 else a
        return a + (b - a) * (t_s - self.t0[i]) / self.dur[i]

    def four(self, t_s: float) -> tuple[float, float, float, float]:
        i = self.index(t_s)
        return (self.value(i, 0, t_s), self.value(i, 1, t_s), self.value(i, 2, t_s), self.value(i, 3, t_s))

    def five(self, t_s: float) -> tuple[float, float, float, float, float]:
        i = self.index(t_s)
        return (self.value(i, 0, t_s), self.value(i, 1, t_s), self.value(i, 2, t_s), self.value(i, 3, t_s),
                self.value(i, 4, t_s))


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class ReferenceSchedule:
    """The scenario's references as the firmware takes them in place of the RC decode.

    `at(t_s)` (also callable) -> (roll_deg, pitch_deg, yaw_rate_dps, height_m).
    """

    def __init__(self, scenario: Any) -> None:
        self.scenario = scenario
        self.ramps = Ramps(scenario.segments, "refs", REF_AXES)

    def at(self, t_s: float) -> tuple[float, float, float, float]:
        return self.ramps.four(t_s)

    def __call__(self, t_s: float) -> tuple[float, float, float, float]:
        return self.ramps.four(t_s)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class StickScript:
    """The scenario's stick positions (-1..1) for the RC receiver: `at(t_s)` -> 5 floats."""

    channels: ClassVar[tuple[str, ...]] = STICK_CHANNELS

    def __init__(self, scenario: Any) -> None:
        self.scenario = scenario
        self.ramps = Ramps(scenario.segments, "sticks", STICK_CHANNELS)

    def at(self, t_s: float) -> tuple[float, float, float, float, float]:
        return self.ramps.five(t_s)

    def __call__(self, t_s: float) -> tuple[float, float, float, float, float]:
        return self.ramps.five(t_s)
