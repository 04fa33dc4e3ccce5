"""Scenarios: what the pilot (or the scenario script) asks of the quadrotor over time.

A scenario is a TOML file (docs/scenarios.md): a list of segments, each with a label, a
duration and the references the thesis's controller takes (ch. 4: roll and pitch angles, the
yaw *rate* it integrates into a yaw task, the height), or stick positions for the RC receiver,
plus optional wind forces and disturbance torques. Every reference is either held over a
segment (a number) or ramped linearly across it (a pair [from, to]); a reference a segment does
not name continues from where the previous segment left it.

Errors in a scenario name the file, the line and the field: tomllib reports syntax errors with
a line; for a bad value we search the text for the key inside its table (the n-th
[[segment]] for a segment field), which is how a user finds it in an editor.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from mypy_extensions import mypyc_attr

from quadbase.errors import InputError
from quadbase.timebase import CONTROL_PERIOD_S
from quadhil.ramps import REF_AXES, STICK_CHANNELS, Ramps, ReferenceSchedule, StickScript  # noqa: F401 (re-exported)

# REF_AXES: the four references of the thesis controller (ch. 4.2); STICK_CHANNELS: the RC
# receiver's sticks. The per-cycle look-ups (Ramps, ReferenceSchedule, StickScript) are compiled
# in quadhil/ramps.py.

# Sanity limits, so a typo (degrees for radians, cm for m) is an error, not a crash landing.
REF_LIMITS = {
    "roll_deg": (-30.0, 30.0),
    "pitch_deg": (-30.0, 30.0),
    "yaw_rate_dps": (-360.0, 360.0),
    "height_m": (0.0, 5.0),
}
# wind and disturbance pushes (force in N, torque in N m), also the campaigns' limits
PUSH_MAX = 20.0
GUST_MIN_PERIOD_S = 1e-3

TOP_KEYS = {
    "name", "description", "initial", "initial_height_m", "input", "settle_s", "effects",
    "segment", "wind", "disturbance",
}
SEGMENT_KEYS = {"label", "duration_s", "kind", "settle_s", *REF_AXES, *STICK_CHANNELS}
WIND_KEYS = {"start_s", "end_s", "force_n", "gust_n", "gust_period_s"}
DISTURBANCE_KEYS = {"start_s", "end_s", "torque_nm", "gust_nm", "gust_period_s"}

DEFAULT_SETTLE_S = 1.5


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
@dataclass(frozen=True)
class Segment:
    """One labelled stretch of the flight: [t0_s, t1_s), each reference a linear ramp a -> b."""

    label: str
    t0_s: float
    t1_s: float
    transient: bool                       # kind = "transient": take-off, landing: no error figures
    settle_s: float                       # seconds excluded after a reference step (docs/run-output.md)
    refs: dict[str, tuple[float, float]]  # axis -> (value at t0, value at t1)
    sticks: dict[str, tuple[float, float]]

    @property
    def duration_s(self) -> float:
        return self.t1_s - self.t0_s


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
@dataclass(frozen=True)
class Push:
    """A wind force (earth frame, N) or disturbance torque (body frame, N m) over [start, end).

    value + gust * (1 - cos(2 pi (t - start) / period)) / 2: the "1-cosine" gust shape of
    aviation gust standards, deterministic so the same scenario gives the same flight.
    """

    start_s: float
    end_s: float
    value: tuple[float, float, float]
    gust: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_period_s: float = 1.0

    def at(self, t_s: float) -> tuple[float, float, float]:
        if not (self.start_s <= t_s < self.end_s):
            return (0.0, 0.0, 0.0)
        s = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t_s - self.start_s) / self.gust_period_s))
        return (self.value[0] + self.gust[0] * s, self.value[1] + self.gust[1] * s,
                self.value[2] + self.gust[2] * s)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class PushSchedule:
    """The sum of several Pushes: `force_n(t_s)` / `torque_nm(t_s)` / `at(t_s)` -> 3 floats."""

    def __init__(self, pushes: list[Push]) -> None:
        self.pushes: tuple[Push, ...] = tuple(pushes)

    def __bool__(self) -> bool:
        return bool(self.pushes)

    def at(self, t_s: float) -> tuple[float, float, float]:
        x = y = z = 0.0
        for p in self.pushes:
            a, b, c = p.at(t_s)
            x += a
            y += b
            z += c
        return (x, y, z)

    # the same sum under the names the plant hooks look up (written out, not `force_n = at`:
    # a method alias in the class body does not survive mypyc)
    def __call__(self, t_s: float) -> tuple[float, float, float]:
        return self.at(t_s)

    def force_n(self, t_s: float) -> tuple[float, float, float]:
        return self.at(t_s)

    def torque_nm(self, t_s: float) -> tuple[float, float, float]:
        return self.at(t_s)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    path: str
    initial: str                  # "ground" | "hover"
    initial_height_m: float
    input: str                    # "references" | "sticks"
    segments: tuple[Segment, ...]
    wind: PushSchedule
    disturbance: PushSchedule
    effects: tuple[str, ...] = ()
    _starts: np.ndarray = field(default=None, repr=False, compare=False)  # type: ignore
    _refs: Ramps | None = field(default=None, init=False, repr=False, compare=False)
    _sticks: Ramps | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_starts", np.array([s.t0_s for s in self.segments]))
        object.__setattr__(self, "_refs", Ramps(self.segments, "refs", REF_AXES))
        object.__setattr__(self, "_sticks", Ramps(self.segments, "sticks", STICK_CHANNELS))

    @property
    def duration_s(self) -> float:
        return self.segments[-1].t1_s

    def segment_index(self, t_s: float) -> int:
        """Index of the segment holding t_s; past the end, the last (its end values hold)."""
        r = self._refs
        assert r is not None
        return r.index(t_s)

    def reference_at(self, t_s: float) -> tuple[float, float, float, float]:
        """(roll_deg, pitch_deg, yaw_rate_dps, height_m) the scenario asks for at t_s."""
        r = self._refs
        assert r is not None
        return r.four(t_s)

    def sticks_at(self, t_s: float) -> tuple[float, float, float, float, float]:
        """(throttle, roll, pitch, yaw, mode) stick positions in -1..1 at t_s."""
        r = self._sticks
        assert r is not None
        return r.five(t_s)

    def references(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """The references sampled at the instants t_s (vectorised: for the CSV and summary)."""
        t_s = np.asarray(t_s, dtype=np.float64)
        idx = np.clip(np.searchsorted(self._starts, t_s, side="right") - 1, 0, len(self.segments) - 1)
        out = {}
        for axis in REF_AXES:
            a = np.array([s.refs[axis][0] for s in self.segments])[idx]
            b = np.array([s.refs[axis][1] for s in self.segments])[idx]
            t0 = self._starts[idx]
            dur = np.array([s.duration_s for s in self.segments])[idx]
            frac = np.clip((t_s - t0) / dur, 0.0, 1.0)
            out[axis] = a + (b - a) * frac
        return out

    def segment_of(self, t_s: np.ndarray) -> np.ndarray:
        """Segment index of every instant (an int array)."""
        idx = np.searchsorted(self._starts, np.asarray(t_s, dtype=np.float64), side="right") - 1
        return np.clip(idx, 0, len(self.segments) - 1)


# ---------------------------------------------------------------- loading


def shipped() -> list[str]:
    """Names of the scenarios that ship with quadhil (quadhil/scenarios/*.toml)."""
    d = resources.files("quadhil") / "scenarios"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def resolve(name_or_path: str) -> tuple[str, str]:
    """(text, where) of a shipped scenario name or a file path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in name_or_path or "\\" in name_or_path:
        try:
            return p.read_text(encoding="utf-8"), str(p)
        except FileNotFoundError:
            raise InputError("no such scenario file", where=str(p)) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"cannot read scenario: {exc}", where=str(p)) from None
    res = resources.files("quadhil") / "scenarios" / f"{name_or_path}.toml"
    if not res.is_file():
        raise InputError(
            f"unknown scenario {name_or_path!r}: shipped ones are {', '.join(shipped())}; "
            "or give a path to a .toml file"
        )
    return res.read_text(encoding="utf-8"), f"scenario {name_or_path}"


def load_scenario(name_or_path: str = "default") -> Scenario:
    text, where = resolve(name_or_path)
    return parse_scenario(text, where)


class _Locator:
    """Finds the line of a key in the TOML text: top level, or inside the n-th [[array]] table."""

    _header = re.compile(r"^\s*\[")

    def __init__(self, text: str):
        self.lines = text.splitlines()

    def _table_span(self, table: str | None, index: int) -> tuple[int, int]:
        if table is None:
            start = 0
        else:
            pat = re.compile(r"^\s*\[\[\s*" + re.escape(table) + r"\s*\]\]")
            hits = [i for i, ln in enumerate(self.lines) if pat.match(ln)]
            if index >= len(hits):
                return (0, len(self.lines))
            start = hits[index]
        end = len(self.lines)
        for i in range(start + 1, len(self.lines)):
            if self._header.match(self.lines[i]):
                end = i
                break
        return start, end

    def line(self, table: str | None, index: int, key: str | None) -> int:
        start, end = self._table_span(table, index)
        if key is not None:
            pat = re.compile(r"(^|[\s{,])" + re.escape(key) + r"\s*=")
            for i in range(start, end):
                if pat.search(self.lines[i].split("#", 1)[0]):
                    return i + 1
        return start + 1


def parse_scenario(text: str, where: str = "<scenario>") -> Scenario:
    """Parse and check a scenario TOML text; every error names `where`, the line and the field."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            msg = msg[: m.start()].strip()
            raise InputError(f"TOML syntax: {msg}", where=f"{where} line {m.group(1)} column {m.group(2)}") from None
        raise InputError(f"TOML syntax: {msg}", where=where) from None
    loc = _Locator(text)

    def fail(table: str | None, index: int, key: str | None, msg: str) -> InputError:
        line = loc.line(table, index, key)
        fieldname = key if table is None else f"{table}[{index + 1}].{key}" if key else f"{table}[{index + 1}]"
        return InputError(f"field {fieldname}: {msg}", where=f"{where} line {line}")

    def number(tab, i, key, v, lo=-math.inf, hi=math.inf) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise fail(tab, i, key, f"expected a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v) or not (lo <= v <= hi):
            raise fail(tab, i, key, f"{v:g} outside {lo:g}..{hi:g}")
        return v

    def ramp(tab, i, key, v, lo, hi) -> tuple[float, float] | float:
        if isinstance(v, list):
            if len(v) != 2:
                raise fail(tab, i, key, f"a ramp is [from, to], got {len(v)} values")
            return (number(tab, i, key, v[0], lo, hi), number(tab, i, key, v[1], lo, hi))
        return number(tab, i, key, v, lo, hi)

    def vec3(tab, i, key, v) -> tuple[float, float, float]:
        if not isinstance(v, list) or len(v) != 3:
            raise fail(tab, i, key, f"expected [x, y, z], got {v!r}")
        return tuple(number(tab, i, key, c) for c in v)  # type: ignore[return-value]

    for key in doc:
        if key not in TOP_KEYS:
            raise fail(None, 0, key, f"unknown field (known: {', '.join(sorted(TOP_KEYS))})")

    name = doc.get("name", Path(where).stem if where.endswith(".toml") else where.split()[-1])
    if not isinstance(name, str) or not name:
        raise fail(None, 0, "name", "expected a non-empty string")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise fail(None, 0, "description", "expected a string")
    initial = doc.get("initial", "ground")
    if initial not in ("ground", "hover"):
        raise fail(None, 0, "initial", f"expected \"ground\" or \"hover\", got {initial!r}")
    initial_height_m = number(None, 0, "initial_height_m", doc.get("initial_height_m", 0.0), 0.0, 5.0)
    if initial == "ground" and initial_height_m != 0.0:
        raise fail(None, 0, "initial_height_m", "a ground start has height 0 (use initial = \"hover\")")
    if initial == "hover" and initial_height_m <= 0.0:
        raise fail(None, 0, "initial_height_m", "a hover start needs a height above 0 m")
    inp = doc.get("input", "references")
    if inp not in ("references", "sticks"):
        raise fail(None, 0, "input", f"expected \"references\" or \"sticks\", got {inp!r}")
    settle_default = number(None, 0, "settle_s", doc.get("settle_s", DEFAULT_SETTLE_S), 0.0, 60.0)
    effects = doc.get("effects", [])
    if not isinstance(effects, list) or not all(isinstance(e, str) for e in effects):
        raise fail(None, 0, "effects", "expected a list of \"NAME:key=value,...\" strings")
    if effects:
        from plant.effects import Effects

        try:
            Effects.parse(effects, where="effects")
        except InputError as exc:
            raise fail(None, 0, "effects", str(exc)) from None

    raw_segments = doc.get("segment")
    if raw_segments is None or raw_segments == []:
        raise fail(None, 0, None, "no [[segment]] tables: a scenario needs at least one segment")
    if not isinstance(raw_segments, list) or not all(isinstance(s, dict) for s in raw_segments):
        raise fail(None, 0, "segment", "expected [[segment]] tables")

    # Where each reference starts: the vehicle's initial condition.
    current = {"roll_deg": 0.0, "pitch_deg": 0.0, "yaw_rate_dps": 0.0, "height_m": initial_height_m}
    # Sticks centred, throttle low, mode switch off until a segment says otherwise.
    current_sticks = {c: 0.0 for c in STICK_CHANNELS}
    current_sticks["stick_throttle"] = -1.0
    current_sticks["stick_mode"] = -1.0
    segments: list[Segment] = []
    t = 0.0
    for i, seg in enumerate(raw_segments):
        for key in seg:
            if key not in SEGMENT_KEYS:
                raise fail("segment", i, key, f"unknown field (known: {', '.join(sorted(SEGMENT_KEYS))})")
        label = seg.get("label", f"segment {i + 1}")
        if not isinstance(label, str) or not label:
            raise fail("segment", i, "label", "expected a non-empty string")
        if "duration_s" not in seg:
            raise fail("segment", i, None, "missing field duration_s")
        dur = number("segment", i, "duration_s", seg["duration_s"], 0.0, 3600.0)
        if dur < CONTROL_PERIOD_S:
            # shorter than a control cycle, no cycle flies it (and its rates divide by it)
            raise fail("segment", i, "duration_s", f"must be at least one control period ({CONTROL_PERIOD_S:g} s)")
        kind = seg.get("kind", "flight")
        if kind not in ("flight", "transient"):
            raise fail("segment", i, "kind", f"expected \"flight\" or \"transient\", got {kind!r}")
        settle = number("segment", i, "settle_s", seg.get("settle_s", settle_default), 0.0, 60.0)
        refs: dict[str, tuple[float, float]] = {}
        for axis in REF_AXES:
            if axis in seg:
                if inp == "sticks":
                    raise fail("segment", i, axis, "a stick scenario (input = \"sticks\") gives stick_* fields, not references")
                v = ramp("segment", i, axis, seg[axis], *REF_LIMITS[axis])
                refs[axis] = v if isinstance(v, tuple) else (v, v)
            else:
                refs[axis] = (current[axis], current[axis])
            current[axis] = refs[axis][1]
        sticks: dict[str, tuple[float, float]] = {}
        for ch in STICK_CHANNELS:
            if ch in seg:
                if inp != "sticks":
                    raise fail("segment", i, ch, "stick fields need input = \"sticks\" at the top of the scenario")
                v = ramp("segment", i, ch, seg[ch], -1.0, 1.0)
                sticks[ch] = v if isinstance(v, tuple) else (v, v)
            else:
                sticks[ch] = (current_sticks[ch], current_sticks[ch])
            current_sticks[ch] = sticks[ch][1]
        segments.append(Segment(label, t, t + dur, kind == "transient", settle, refs, sticks))
        t += dur

    def pushes(table: str, keys: set[str], vkey: str, gkey: str) -> list[Push]:
        raw = doc.get(table, [])
        if not isinstance(raw, list) or not all(isinstance(w, dict) for w in raw):
            raise fail(None, 0, table, f"expected [[{table}]] tables")
        out = []
        for i, w in enumerate(raw):
            for key in w:
                if key not in keys:
                    raise fail(table, i, key, f"unknown field (known: {', '.join(sorted(keys))})")
            for key in ("start_s", "end_s", vkey):
                if key not in w:
                    raise fail(table, i, None, f"missing field {key}")
            start = number(table, i, "start_s", w["start_s"], 0.0)
            end = number(table, i, "end_s", w["end_s"], 0.0)
            if end <= start:
                raise fail(table, i, "end_s", f"end_s {end:g} is not after start_s {start:g}")
            value = vec3(table, i, vkey, w[vkey])
            gust = vec3(table, i, gkey, w[gkey]) if gkey in w else (0.0, 0.0, 0.0)
            period = number(table, i, "gust_period_s", w.get("gust_period_s", 1.0), GUST_MIN_PERIOD_S)
            for c in (*value, *gust):
                if abs(c) > PUSH_MAX:
                    raise fail(table, i, vkey if abs(c) in map(abs, value) else gkey,
                               f"{c:g} is more than {PUSH_MAX:g} (N or N m): far beyond what this 1 kg vehicle "
                               "can fight")
            out.append(Push(start, end, value, gust, period))
        return out

    wind = PushSchedule(pushes("wind", WIND_KEYS, "force_n", "gust_n"))
    disturbance = PushSchedule(pushes("disturbance", DISTURBANCE_KEYS, "torque_nm", "gust_nm"))
    return Scenario(name, description, where, initial, initial_height_m, inp, tuple(segments),
                    wind, disturbance, tuple(effects))


# ---------------------------------------------------------------- metric windows


@dataclass(frozen=True)
class Window:
    """A stretch of one axis over which an error figure is taken (docs/run-output.md)."""

    segment: int
    label: str
    axis: str          # "roll" | "pitch" | "yaw" | "height"
    kind: str          # "static" | "tracking"
    t0_s: float        # first instant counted (after the settle time)
    t1_s: float        # end (exclusive)
    ref: float         # the held reference (static), or the rate / mean of the ramp (tracking)


AXIS_REF = {"roll": "roll_deg", "pitch": "pitch_deg", "yaw": "yaw_rate_dps", "height": "height_m"}
AXIS_STICK = {"roll": "stick_roll", "pitch": "stick_pitch", "yaw": "stick_yaw", "height": "stick_throttle"}


def windows(scenario: Scenario, duration_s: float | None = None) -> list[Window]:
    """Static and tracking windows of every axis in every non-transient segment.

    An axis is *static* in a segment when its task is constant there (roll, pitch, height held;
    yaw rate 0, so the yaw task is held), *tracking* when its task moves (a ramp; for yaw a
    non-zero rate). The window starts settle_s after the segment start when that axis's task or
    its rate of change stepped there (a reference step or the start of a ramp), or when the
    segment is the first one or follows a transient (take-off), else at the segment start; it ends at the segment end (or at duration_s when the run is cut short).
    Stick scenarios are classified the same way from their sticks (the roll stick for roll, the
    yaw stick for yaw, the throttle for height): the firmware maps each stick linearly onto its
    reference, so a held stick is a held reference. Their `ref` is then the stick position;
    summary.py replaces it with the reference the firmware decoded.
    """
    sticks = scenario.input == "sticks"
    end_all = scenario.duration_s if duration_s is None else duration_s
    out: list[Window] = []
    prev: Segment | None = None
    for k, seg in enumerate(scenario.segments):
        for axis, key in AXIS_REF.items():
            table = seg.sticks if sticks else seg.refs
            key = AXIS_STICK[axis] if sticks else key
            a, b = table[key]
            if axis == "yaw":
                tracking = not (a == 0.0 and b == 0.0)
            else:
                tracking = a != b
            if prev is None or prev.transient:
                stepped = True  # the start of the flight, or just off the ground: all settling
            else:
                pa, pb = (prev.sticks if sticks else prev.refs)[key]
                prev_rate = (pb - pa) / prev.duration_s
                rate = (b - a) / seg.duration_s
                stepped = a != pb or not math.isclose(rate, prev_rate, abs_tol=1e-12)
            t0 = seg.t0_s + (seg.settle_s if stepped else 0.0)
            t1 = min(seg.t1_s, end_all)
            if seg.transient or t1 - t0 <= 0.0:
                continue
            ref = (a + b) / 2.0 if tracking else a
            out.append(Window(k, seg.label, axis, "tracking" if tracking else "static", t0, t1, ref))
        prev = seg
    return out
