"""Hobby RC receiver: five PWM channels into the STR730's timer input captures (bus.PinSource).

Facts (facts.md "RC receiver"): one pulse per channel every ~20 ms, 1.0 .. 2.0 ms wide, 1.5 ms
centre. Channel order (ours, docs/peripherals.md): 1 height/throttle, 2 roll, 3 pitch,
4 yaw rate, 5 mode switch.

Our modelling choices:
- frames start at phase + f * 20 ms; the pulses are staggered as a receiver decoding a PPM
  stream puts them out: channel 1 rises at the frame start and each next channel rises when the
  previous one falls (so the five pulses end at most 10 ms into the 20 ms frame);
- width = 1500 us + 500 us * stick, stick in -1 .. 1 (throttle -1 = 1.0 ms = idle; mode
  switch -1 / +1 = 1.0 / 2.0 ms), rounded to the nearest MCLK cycle; a frame's widths are the
  sticks at the frame start;
- with a numpy Generator, each pulse width gets N(0, 1 us) jitter (a hobby receiver's);
  without one the widths are exact;
- signal loss: every frame whose pulses could touch a loss window [t0, t1) (frame start s with
  [s, s + 10 ms) meeting it) is not sent: the pins stay low, no edge falls in the window
  (what the firmware does about it is the firmware's business).

Stick sources: `StickScript` (a CSV: t_s plus one column per channel, named throttle, roll,
pitch, yaw_rate, mode in -1..1, or throttle_us, ... in microseconds 1000..2000; missing
channels are neutral: throttle and mode -1, the others 0; sticks are linearly interpolated
between rows, the mode switch holds the last row; before the first row the first row applies,
after the last the last) or `LiveSticks` (set_sticks(t_s, roll=...) from a live program; a
change is seen from the first frame that has not started yet).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from mypy_extensions import mypyc_attr

from quadbase.errors import InputError
from quadbase.tables import read_table
from quadbase.timebase import DEFAULT_TIMEBASE, TimeBase

CHANNELS = ("throttle", "roll", "pitch", "yaw_rate", "mode")
NEUTRAL = {"throttle": -1.0, "roll": 0.0, "pitch": 0.0, "yaw_rate": 0.0, "mode": -1.0}
FRAME_PERIOD_S = 0.020
CENTRE_US = 1500.0
HALF_RANGE_US = 500.0
JITTER_US = 1.0             # our choice: pulse-width jitter (1 sigma) when a Generator is given


def stick_to_us(stick: float) -> float:
    """Pulse width in microseconds for a stick position (clamped to -1 .. 1)."""
    return CENTRE_US + HALF_RANGE_US * min(1.0, max(-1.0, stick))


class StickSource(Protocol):
    def sticks_at(self, t_s: float) -> Sequence[float]: ...


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class LiveSticks:
    """Sticks set by a live program: each set_sticks(t_s, ...) holds from t_s on."""

    def __init__(self, **initial: float) -> None:
        self._t: list[float] = [-math.inf]
        self._v: list[tuple[float, ...]] = [tuple(initial.get(c, NEUTRAL[c]) for c in CHANNELS)]

    def set_sticks(self, t_s: float, **sticks: float) -> None:
        unknown = set(sticks) - set(CHANNELS)
        if unknown:
            raise ValueError(f"unknown channel(s) {sorted(unknown)}; channels are {CHANNELS}")
        if t_s < self._t[-1]:
            raise ValueError(f"set_sticks at {t_s} s is before the last change at {self._t[-1]} s")
        last = dict(zip(CHANNELS, self._v[-1]))
        for name, v in sticks.items():
            if not -1.0 <= v <= 1.0:
                raise ValueError(f"stick {name} = {v} outside -1 .. 1")
            last[name] = float(v)
        self._t.append(float(t_s))
        self._v.append(tuple(last[c] for c in CHANNELS))

    def sticks_at(self, t_s: float) -> tuple[float, ...]:
        return self._v[bisect.bisect_right(self._t, t_s) - 1]


def _header(path: str | Path) -> list[str]:
    import csv

    try:
        with Path(path).open(newline="", encoding="utf-8") as fh:
            row = next(csv.reader(fh), [])
    except (OSError, UnicodeDecodeError, csv.Error):
        return []                          # read_table reports the problem properly
    return [h.strip() for h in row]


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class StickScript:
    """Sticks over time from a CSV (see the module docstring for the columns)."""

    def __init__(self, t_s: np.ndarray, values: dict[str, np.ndarray]) -> None:
        self.t_s = np.asarray(t_s, dtype=np.float64)
        self.values = {c: np.asarray(values[c], dtype=np.float64) for c in CHANNELS}

    @classmethod
    def load(cls, path: str | Path) -> "StickScript":
        present = [h for h in _header(path) if h in CHANNELS or h in {f"{c}_us" for c in CHANNELS}]
        # every channel column present is required numeric (a text cell is an error, not a
        # silently neutral channel)
        table = read_table(path, ["t_s", *present])
        values = {}
        for c in CHANNELS:
            us = f"{c}_us"
            if c in table and us in table:
                raise InputError(f"both {c!r} and {us!r} given: use one", where=str(path))
            if c in table:
                v = table[c]
                lo, hi, col = -1.0, 1.0, c
            elif us in table:
                v = (table[us] - CENTRE_US) / HALF_RANGE_US
                lo, hi, col = 1000.0, 2000.0, us
            else:
                values[c] = np.full(table.n, NEUTRAL[c])
                continue
            raw = table[col]
            bad = np.flatnonzero(~((raw >= lo) & (raw <= hi)))
            if bad.size:
                i = int(bad[0])
                raise InputError(
                    f"{raw[i]:g} outside {lo:g} .. {hi:g}", where=f"{path} line {int(table.lines[i])} column {col}"
                )
            values[c] = v
        return cls(table["t_s"], values)

    def sticks_at(self, t_s: float) -> tuple[float, ...]:
        out = []
        for c in CHANNELS:
            v = self.values[c]
            if c == "mode":                # a switch: hold the last row
                i = max(bisect.bisect_right(self.t_s, t_s) - 1, 0)
                out.append(float(v[i]))
            else:
                out.append(float(np.interp(t_s, self.t_s, v)))
        return tuple(out)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class RcReceiver:
    """Five channels of PWM; `pins[i]` (or `channel(name)`) is the bus.PinSource of channel i+1."""

    def __init__(
        self,
        sticks: StickSource | object,
        rng: np.random.Generator | None = None,
        *,
        timebase: TimeBase = DEFAULT_TIMEBASE,
        phase_s: float = 0.0,
        loss: Sequence[tuple[float, float]] = (),
        jitter_us: float = JITTER_US,
    ) -> None:
        # any object with sticks_at(t_s) or at(t_s), or a plain callable of t_s
        sticks_at = getattr(sticks, "sticks_at", None) or getattr(sticks, "at", None) or sticks
        if not callable(sticks_at):
            raise TypeError("sticks must have sticks_at(t_s) or at(t_s), or be callable")
        self._sticks_at: Callable[[float], Sequence[float]] = sticks_at
        self.sticks = sticks
        self.rng = rng
        self.jitter_us = jitter_us if rng is not None else 0.0
        self.tb = timebase
        self.period = timebase.cycles(FRAME_PERIOD_S)
        self.phase = timebase.cycles(phase_s)
        self.span = timebase.cycles_us(len(CHANNELS) * (CENTRE_US + HALF_RANGE_US) + 10 * self.jitter_us)
        self.loss: list[tuple[int, int | None]] = [
            (timebase.cycles(a), timebase.cycles(b) if math.isfinite(b) else None) for a, b in loss]
        for a, b in loss:
            if not b > a:
                raise ValueError(f"signal loss window ({a}, {b}): the end must be after the start")
        self._frames: dict[int, tuple[int, ...] | None] = {}
        self._jitter_draws: dict[int, list[float]] = {}
        self._seed_value: int | None = None
        self.pins = tuple(RcChannelPin(self, i) for i in range(len(CHANNELS)))

    def channel(self, which: str | int) -> "RcChannelPin":
        """A channel's pin by name (CHANNELS) or by number 1..5."""
        if isinstance(which, int):
            if not 1 <= which <= len(CHANNELS):
                raise ValueError(f"RC channel number must be 1..5, got {which}")
            return self.pins[which - 1]
        return self.pins[CHANNELS.index(which)]

    def frame_start(self, f: int) -> int:
        return self.phase + f * self.period

    def lost(self, f: int) -> bool:
        """A frame is lost when its pulses could touch a loss window: [s, s + 10 ms) (five
        pulses of at most 2 ms) meets [t0, t1). So no edge ever falls inside a window."""
        s = self.frame_start(f)
        return any(s + self.span > a and (b is None or s < b) for a, b in self.loss)

    def edges(self, f: int, now: int) -> tuple[int, ...] | None:
        """Rise times of channels 1..5 and the fall of channel 5 in frame f (6 values), or None
        if the frame is lost. A frame is frozen once `now` reaches its start; asked about
        earlier (a scheduler looking ahead) it is computed from the sticks known so far and not
        kept, so a live change still reaches it."""
        if f < 0:
            return None
        if f in self._frames:
            return self._frames[f]
        e: tuple[int, ...] | None = None
        if not self.lost(f):
            s = self.frame_start(f)
            us = [stick_to_us(v) for v in self._sticks_at(self.tb.seconds(s))]
            if self.jitter_us > 0:
                us = list(self._jitter(f, us))
            widths = [self.tb.cycles_us(w) for w in us]
            rises = [s]
            for w in widths:
                rises.append(rises[-1] + w)
            e = tuple(rises)
        if now < self.frame_start(f):
            return e
        self._frames[f] = e
        if len(self._frames) > 8:          # only the frames around "now" are ever asked again
            del self._frames[min(self._frames)]
        return e

    def _jitter(self, f: int, us: list[float]) -> list[float]:
        # one draw per frame, seeded by the frame index so a lookahead and the final
        # computation of a frame agree (no dependence on how often a frame is asked about)
        return [w + d for w, d in zip(us, self._draws(f, len(us)))]

    def _draws(self, f: int, n: int) -> list[float]:
        """Frame f's n jitter draws (us): a Generator seeded by (seed, f), one normal per
        channel in order. They depend on f alone, so they are kept for the frames around now:
        a frame is asked about ~12 times (the timers' lookahead), and a seeded Generator costs
        ~50 us to make."""
        got = self._jitter_draws.get(f)
        if got is None or len(got) != n:
            g = np.random.default_rng([int(self._seed), f])
            got = self._jitter_draws[f] = [g.normal(0.0, self.jitter_us) for _ in range(n)]
            if len(self._jitter_draws) > 16:
                del self._jitter_draws[min(self._jitter_draws)]
        return got

    @property
    def _seed(self) -> int:
        """The receiver's jitter seed, drawn from its Generator at the first jitter."""
        if self._seed_value is None:
            assert self.rng is not None          # jitter (the only user) needs a Generator
            self._seed_value = int(self.rng.integers(0, 2**62))
        return self._seed_value

    def frame_of(self, t: int) -> int:
        return (t - self.phase) // self.period if t >= self.phase else -1

    def next_unlost_frame(self, f: int) -> int | None:
        """First frame >= f that is not lost (None if a loss window never ends)."""
        while self.lost(f):
            s = self.frame_start(f)
            ends = [b for a, b in self.loss if s + self.span > a and (b is None or s < b)]
            finite = [b for b in ends if b is not None]
            if len(finite) < len(ends):
                return None
            f = max(f + 1, self.frame_of(max(finite) - 1) + 1)
        return f


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class RcChannelPin:
    """One channel's pin (bus.PinSource)."""

    def __init__(self, rx: RcReceiver, index: int) -> None:
        self.rx = rx
        self.index = index
        self.name = CHANNELS[index]

    def level(self, t: int) -> int:
        f = self.rx.frame_of(t)
        e = self.rx.edges(f, t)
        if e is None:
            return 0
        return 1 if e[self.index] <= t < e[self.index + 1] else 0

    def next_edge(self, after: int) -> tuple[int, int] | None:
        f = max(self.rx.frame_of(after), 0)
        for _ in range(3):
            nf = self.rx.next_unlost_frame(f)
            if nf is None:
                return None
            e = self.rx.edges(nf, after)
            if e is None:                    # not lost (next_unlost_frame): never None
                return None
            rise, fall = e[self.index], e[self.index + 1]
            if rise > after:
                return rise, 1
            if fall > after:
                return fall, 0
            f = nf + 1
        return None

    def quiet_until(self, after: int) -> int:
        """An instant before which this pin has no edge after `after`, whatever the sticks do
        from now on (a reader may skip next_edge until then: firmware/mcu/tim.py). Call with
        `after` at or before now: the frame holding it has started, so its edges are final; a
        later frame's edges, not final before it starts, all come at or after its start."""
        f = self.rx.frame_of(after)
        if f >= 0 and not self.rx.lost(f):
            e = self.rx.edges(f, after)
            if e is not None:
                rise, fall = e[self.index], e[self.index + 1]
                if rise > after:
                    return rise
                if fall > after:
                    return fall
        nf = self.rx.next_unlost_frame(f + 1)
        return self.rx.frame_start(nf) if nf is not None else 1 << 62
