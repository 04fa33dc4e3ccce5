"""The thesis's error figures for one flight: per axis, per segment, static and tracking.

Definitions (docs/run-output.md, the contract for summary.json):
- error = task - sensor, as the thesis defines e (eq. 4.6) and plots it (figs. 10.6-10.9):
  roll, pitch: the reference minus the IMU's reported angle; yaw: the yaw task (the integral of
  the yaw-rate reference the firmware keeps, ch. 4.2) minus the IMU yaw, wrapped to +-180 deg;
  height: the height reference minus the firmware's height estimate from SONAR and IR (the
  "height sensors" of fig. 10.9). The same figures against the simulator's truth are reported
  beside them ("truth"), since a user of an emulator can see what the thesis could not.
- the windows come from the scenario (quadhil.scenario.windows): static = the task held,
  tracking = the task moving, both starting settle_s after a reference step.
- a window's figure is max |error| over its samples ("always lower than one degree", ch. 10),
  with mean, RMS and the 95th percentile of |error| beside it.
The thesis limits: roll and pitch static < 1 deg, yaw static < 2 deg, yaw tracking < 4 deg,
height static holding <= 0.2 m: about 2 cm ("lower than two centimeters", ch. 10).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from quadbase.timebase import CONTROL_PERIOD_S
from quadhil.scenario import Scenario, Window, windows

AXES = ("roll", "pitch", "yaw", "height")
UNITS = {"roll": "deg", "pitch": "deg", "yaw": "deg", "height": "m"}
LOW_HOVER_MAX_M = 0.20  # thesis ch. 10: "in most of the tests the height was kept lower than 20 cm"

# (figure name, axis, kind, limit, how the thesis words it)
THESIS_FIGURES = (
    ("roll_static_deg", "roll", "static", 1.0, "roll error in static hover always lower than 1 deg (fig. 10.6)"),
    ("pitch_static_deg", "pitch", "static", 1.0, "pitch error in static hover always lower than 1 deg (fig. 10.7)"),
    ("yaw_static_deg", "yaw", "static", 2.0, "yaw error in static conditions always lower than 2 deg (fig. 10.8)"),
    ("yaw_tracking_deg", "yaw", "tracking", 4.0, "yaw error in dynamic tracking kept under 4 deg (fig. 10.8)"),
    ("height_low_static_m", "height", "static", 0.02,
     "height error in static conditions lower than 2 cm, holding about 10 cm (fig. 10.9)"),
)


def wrap_deg(a: np.ndarray) -> np.ndarray:
    """Wrap to [-180, 180): the FOLDER of thesis ch. 4.2."""
    return (np.asarray(a, dtype=np.float64) + 180.0) % 360.0 - 180.0


def yaw_task_deg(flight: Mapping[str, np.ndarray]) -> np.ndarray:
    """The yaw task: the firmware's own (column ref_yaw_deg) when the flight has it (a row
    without it is left out of the statistics), else the
    yaw-rate reference integrated as the firmware does (psi_d += rate * dt each cycle, ch. 4.2),
    starting from the first IMU yaw."""
    if "ref_yaw_deg" in flight and np.any(np.isfinite(flight["ref_yaw_deg"])):
        return np.asarray(flight["ref_yaw_deg"], dtype=np.float64)  # NaN rows: not counted
    t = np.asarray(flight["t_s"], dtype=np.float64)
    if not len(t):                  # a flight with no cycle (a firmware that faulted at once)
        return t.copy()
    rate = np.asarray(flight["ref_yaw_rate_dps"], dtype=np.float64)
    dt = np.diff(t, prepend=t[0])
    return wrap_deg(flight["yaw_deg"][0] + np.cumsum(rate * dt))


def sensor_height_m(flight: Mapping[str, np.ndarray]) -> np.ndarray:
    """The height the firmware flew on: its estimate (height_est_m) when recorded, else the
    SONAR and IR samples made vertical (x cos(phi) cos(theta), facts.md), averaged where both
    sampled and held between samples."""
    if "height_est_m" in flight and np.any(np.isfinite(flight["height_est_m"])):
        return np.asarray(flight["height_est_m"], dtype=np.float64)
    tilt = np.cos(np.radians(flight["roll_deg"])) * np.cos(np.radians(flight["pitch_deg"]))
    samples = np.vstack([flight["height_sonar_m"], flight["height_ir_m"]]) * tilt
    with np.errstate(invalid="ignore"):
        counts = np.sum(np.isfinite(samples), axis=0)
        h = np.where(counts > 0, np.nansum(samples, axis=0) / np.maximum(counts, 1), np.nan)
    return _hold_last(h)


def _hold_last(x: np.ndarray) -> np.ndarray:
    idx = np.where(np.isfinite(x), np.arange(len(x)), 0)
    np.maximum.accumulate(idx, out=idx)
    out = x[idx]
    return out


def errors(flight: Mapping[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    """Per-row error of every axis: {"sensor": {axis: e}, "truth": {axis: e}} (task - measured).

    Truth errors are present only for the axes whose truth columns the flight carries."""
    task = {
        "roll": np.asarray(flight["ref_roll_deg"], dtype=np.float64),
        "pitch": np.asarray(flight["ref_pitch_deg"], dtype=np.float64),
        "yaw": yaw_task_deg(flight),
        "height": np.asarray(flight["ref_height_m"], dtype=np.float64),
    }
    sensor = {
        "roll": task["roll"] - flight["roll_deg"],
        "pitch": task["pitch"] - flight["pitch_deg"],
        "yaw": wrap_deg(task["yaw"] - flight["yaw_deg"]),
        "height": task["height"] - sensor_height_m(flight),
    }
    truth: dict[str, np.ndarray] = {}
    if "roll_true_deg" in flight:
        truth["roll"] = task["roll"] - flight["roll_true_deg"]
    if "pitch_true_deg" in flight:
        truth["pitch"] = task["pitch"] - flight["pitch_true_deg"]
    if "yaw_true_deg" in flight:
        truth["yaw"] = wrap_deg(task["yaw"] - flight["yaw_true_deg"])
    if "z_m" in flight:
        truth["height"] = task["height"] - flight["z_m"]
    return {"task": task, "sensor": sensor, "truth": truth}


def stats(e: np.ndarray) -> dict[str, float | int]:
    """mean, RMS, max |e|, 95th percentile of |e| of the finite samples."""
    e = e[np.isfinite(e)]
    if e.size == 0:
        return {"n": 0, "mean": None, "rms": None, "max_abs": None, "p95_abs": None}
    a = np.abs(e)
    return {
        "n": int(e.size),
        "mean": float(np.mean(e)),
        "rms": float(math.sqrt(float(np.mean(e * e)))),
        "max_abs": float(np.max(a)),
        "p95_abs": float(np.percentile(a, 95)),
    }


def _mask(t: np.ndarray, w: Window) -> np.ndarray:
    return (t >= w.t0_s - 1e-9) & (t < w.t1_s - 1e-9)


def window_figures(flight: Mapping[str, np.ndarray], wins: list[Window]) -> list[dict[str, Any]]:
    """One entry per window: where it is, what it asked, and its sensor and truth statistics."""
    t = np.asarray(flight["t_s"], dtype=np.float64)
    errs = errors(flight)
    out = []
    for w in wins:
        m = _mask(t, w)
        entry: dict[str, Any] = {
            "segment": w.segment, "label": w.label, "axis": w.axis, "kind": w.kind,
            "t0_s": round(w.t0_s, 6), "t1_s": round(w.t1_s, 6), "unit": UNITS[w.axis],
            ("ref_rate_dps" if w.axis == "yaw" else "ref"): w.ref,
            "sensor": stats(errs["sensor"][w.axis][m]),
        }
        if w.axis in errs["truth"]:
            entry["truth"] = stats(errs["truth"][w.axis][m])
        out.append(entry)
    return out


def _worst(entries: list[dict], source: str) -> tuple[float | None, dict | None]:
    best = None
    best_e = None
    for e in entries:
        v = e.get(source, {}).get("max_abs")
        if v is not None and (best is None or v > best):
            best, best_e = v, e
    return best, best_e


def thesis_figures(entries: list[dict]) -> dict[str, Any]:
    """The five figures of thesis ch. 10, each the worst window's max |error|, with its limit."""
    out: dict[str, Any] = {}
    for name, axis, kind, limit, text in THESIS_FIGURES:
        sel = [e for e in entries if e["axis"] == axis and e["kind"] == kind]
        if axis == "height":
            sel = [e for e in sel if e["ref"] <= LOW_HOVER_MAX_M]
        v, where = _worst(sel, "sensor")
        vt, _ = _worst(sel, "truth")
        out[name] = {
            "value": v,
            "limit": limit,
            "pass": None if v is None else bool(v < limit),
            "truth_value": vt,
            "windows": len(sel),
            "worst_window": None if where is None else f"{where['label']} [{where['t0_s']:g}, {where['t1_s']:g}) s",
            "thesis": text,
        }
    return out


def windows_from_references(flight: Mapping[str, np.ndarray], settle_s: float = 1.5,
                            min_s: float = 0.5) -> list[Window]:
    """Windows for a flight whose references are only known as recorded (a stick scenario, or
    a flight CSV from elsewhere): every stretch where an axis's reference column holds one value
    is static (for yaw: the rate 0) or tracking (yaw: a constant non-zero rate), counted from
    settle_s after the value changed; stretches shorter than min_s after settling are dropped.
    A reference that changes every row (a stick being moved) gives no window."""
    t = np.asarray(flight["t_s"], dtype=np.float64)
    out: list[Window] = []
    for axis, col in (("roll", "ref_roll_deg"), ("pitch", "ref_pitch_deg"),
                      ("yaw", "ref_yaw_rate_dps"), ("height", "ref_height_m")):
        r = np.asarray(flight[col], dtype=np.float64)
        if r.size == 0:
            continue
        change = np.flatnonzero(np.diff(r) != 0) + 1
        bounds = [0, *change.tolist(), r.size]
        for a, b in zip(bounds[:-1], bounds[1:]):
            t0 = t[a] + settle_s  # every stretch starts with a change (or the start of the flight)
            t1 = t[b - 1] + (t[1] - t[0] if t.size > 1 else CONTROL_PERIOD_S)
            if t1 - t0 < min_s:
                continue
            v = float(r[a])
            kind = "tracking" if (axis == "yaw" and v != 0.0) else "static"
            out.append(Window(-1, f"{t[a]:g}-{t1:g} s", axis, kind, float(t0), float(t1), v))
    return out


def measured_windows(flight: Mapping[str, np.ndarray], scenario: Scenario | None) -> list[Window]:
    """The windows the figures are taken over (docs/run-output.md): the scenario's segments
    (for a stick scenario, classified by its sticks, with the references the firmware decoded);
    without a scenario (a flight CSV from elsewhere), the stretches of held recorded references."""
    t = np.asarray(flight["t_s"], dtype=np.float64)
    if scenario is None:
        return windows_from_references(flight)
    wins = windows(scenario, duration_s=float(t[-1]) + CONTROL_PERIOD_S if t.size else 0.0)
    if scenario.input == "sticks":
        # the window's reference is what the firmware decoded from the held stick
        cols = {"roll": "ref_roll_deg", "pitch": "ref_pitch_deg", "yaw": "ref_yaw_rate_dps", "height": "ref_height_m"}
        out = []
        for w in wins:
            m = _mask(t, w)
            ref = float(np.mean(flight[cols[w.axis]][m])) if m.any() else w.ref
            out.append(Window(w.segment, w.label, w.axis, w.kind, w.t0_s, w.t1_s, ref))
        wins = out
    return wins


CRASH_TILT_DEG = 90.0      # past this the vehicle is upside down: no flight controller recovers it
GROUNDED_Z_M = 0.03        # truth height at which the vehicle sits on the ground (its legs)
AIRBORNE_REF_M = 0.10      # a reference at or above this asks it to fly
GROUNDED_FOR_S = 2.0       # that long on the ground while asked to fly is a fall, not a take-off


def outcome(flight: Mapping[str, np.ndarray], diverged: Any = None) -> dict[str, Any]:
    """Whether the flight was flown, or crashed or diverged, and when (docs/run-output.md).

    diverged: plant.model.Diverged when the plant left the model's domain (the flight stopped
    there). Crashed: the true attitude past 90 deg of roll or pitch, or the truth on the ground
    for GROUNDED_FOR_S while the scenario's height reference asks for flight. Needs the truth
    columns (a simulated flight); without them the outcome is "unknown"."""
    if diverged is not None:
        return {"outcome": "diverged", "t_s": round(float(diverged.t_s), 3), "detail": str(diverged)}
    if "roll_true_deg" not in flight or "z_m" not in flight:
        return {"outcome": "unknown", "t_s": None, "detail": "no truth columns"}
    t = np.asarray(flight["t_s"], dtype=np.float64)
    tilt = np.maximum(np.abs(flight["roll_true_deg"]), np.abs(flight["pitch_true_deg"]))
    bad = np.flatnonzero(~(tilt <= CRASH_TILT_DEG))
    if bad.size:
        k = int(bad[0])
        return {"outcome": "crashed", "t_s": round(float(t[k]), 3),
                "detail": f"tilted {float(tilt[k]):.0f} deg at t = {t[k]:.2f} s: upside down"}
    if "ref_height_m" in flight and t.size:
        asked = np.nan_to_num(np.asarray(flight["ref_height_m"], dtype=np.float64)) >= AIRBORNE_REF_M
        down = (np.asarray(flight["z_m"], dtype=np.float64) <= GROUNDED_Z_M) & asked
        n = max(1, int(round(GROUNDED_FOR_S / max(float(np.median(np.diff(t))) if t.size > 1 else 0.01, 1e-6))))
        run = 0
        for k in range(t.size):
            run = run + 1 if down[k] else 0
            if run >= n:
                k0 = k - n + 1
                return {"outcome": "crashed", "t_s": round(float(t[k0]), 3),
                        "detail": f"on the ground from t = {t[k0]:.2f} s for {GROUNDED_FOR_S:g} s while the "
                                  f"height reference was {float(flight['ref_height_m'][k0]):.2f} m"}
    return {"outcome": "flown", "t_s": None, "detail": ""}


def summarize(
    flight: Mapping[str, np.ndarray],
    scenario: Scenario | None,
    *,
    counters: Mapping[str, Any] | None = None,
    timing: Mapping[str, Any] | None = None,
    run: Mapping[str, Any] | None = None,
    diverged: Any = None,
) -> dict[str, Any]:
    """The summary.json of a run (docs/run-output.md)."""
    t = np.asarray(flight["t_s"], dtype=np.float64)
    wins = measured_windows(flight, scenario)
    entries = window_figures(flight, wins)
    per_axis: dict[str, Any] = {}
    errs = errors(flight)
    for axis in AXES:
        per_axis[axis] = {"unit": UNITS[axis]}
        for kind in ("static", "tracking"):
            sel = [w for w in wins if w.axis == axis and w.kind == kind]
            if not sel:
                continue
            m = np.zeros(t.shape, dtype=bool)
            for w in sel:
                m |= _mask(t, w)
            per_axis[axis][kind] = {"sensor": stats(errs["sensor"][axis][m])}
            if axis in errs["truth"]:
                per_axis[axis][kind]["truth"] = stats(errs["truth"][axis][m])
    dt = np.diff(t)
    rows = {
        "rows": int(t.size),
        "duration_s": float(t[-1] - t[0] + (dt[-1] if dt.size else 0.0)) if t.size else 0.0,
        "row_period_ms": stats(dt * 1e3) if dt.size else None,
    }
    segments = scenario.segments if scenario is not None else ()
    end = outcome(flight, diverged)
    figures = thesis_figures(entries)
    if end["outcome"] in ("crashed", "diverged"):
        for f in figures.values():       # a flight that did not fly passes nothing
            f["pass"] = False
    out: dict[str, Any] = {
        "scenario": scenario.name if scenario is not None else None,
        "outcome": end,
        "thesis_figures": figures,
        "scoring": scoring(t, scenario, wins, figures, None if run is None else run.get("duration_s")),
        "axes": per_axis,
        "windows": entries,
        "segments": [
            {"index": k, "label": s.label, "t0_s": s.t0_s, "t1_s": s.t1_s,
             "kind": "transient" if s.transient else "flight", "settle_s": s.settle_s}
            for k, s in enumerate(segments)
        ],
        "flight": rows,
    }
    if timing is not None:
        out["timing"] = dict(timing)
    if counters is not None:
        out["counters"] = dict(counters)
    if run is not None:
        out["run"] = dict(run)
    return out


def scoring(t: np.ndarray, scenario: Scenario | None, wins: list[Window],
            figures: Mapping[str, Any], flown_s: float | None = None) -> dict[str, Any]:
    """What the flown duration did to the scoring: the windows come from the scenario's
    segments, so a run longer than the scenario is scored only over the scenario (past its end
    the last segment's references hold, a stretch no segment describes), and a shorter run cuts
    the windows it ends in and drops those it never reaches."""
    if flown_s is None:   # a flight CSV without its run: its rows' span
        flown_s = float(t[-1]) + (float(t[1] - t[0]) if t.size > 1 else 0.0) if t.size else 0.0
    out: dict[str, Any] = {"flown_s": round(flown_s, 6)}
    if scenario is None:
        return out
    full = windows(scenario)
    got = {(w.segment, w.axis, w.kind): w for w in wins}
    # cut short: the flight ended before the window's end (not the rows: the last cycle of a
    # full-length flight is still running at its end, so the rows stop up to a cycle early)
    cut = [w for w in full if (w.segment, w.axis, w.kind) in got and flown_s < w.t1_s - 1e-9]
    missed = [w for w in full if (w.segment, w.axis, w.kind) not in got]
    out["scenario_s"] = scenario.duration_s
    out["unscored_s"] = round(max(0.0, flown_s - scenario.duration_s), 6)
    out["windows_cut_short"] = len(cut)
    out["windows_not_reached"] = len(missed)
    not_reached: dict[str, float] = {}
    for name, axis, kind, _, _ in THESIS_FIGURES:
        if figures[name]["value"] is not None:
            continue
        later = [w.t0_s for w in missed if w.axis == axis and w.kind == kind and
                 (axis != "height" or w.ref <= LOW_HOVER_MAX_M)]
        if later:
            not_reached[name] = min(later)
    out["figures_not_reached"] = not_reached   # figure -> where its first window starts [s]
    return out


def scoring_lines(summary: Mapping[str, Any]) -> list[str]:
    """What was scored, when the flown duration is not the scenario's."""
    sc = summary.get("scoring") or {}
    if "scenario_s" not in sc:
        return []
    lines = []
    if sc["unscored_s"] > 0:
        lines.append(f"  scored: the scenario's {sc['scenario_s']:g} s; the last {sc['unscored_s']:g} s flown (its last "
                     "references held) are not scored: the windows come from the scenario's segments")
    if sc["windows_cut_short"] or sc["windows_not_reached"]:
        lines.append(f"  scored: the first {sc['flown_s']:g} s of the scenario's {sc['scenario_s']:g} s: "
                     f"{sc['windows_cut_short']} window(s) cut short, {sc['windows_not_reached']} not reached")
    return lines


def figure_lines(summary: Mapping[str, Any]) -> list[str]:
    """The thesis figures as short lines for the terminal."""
    lines = []
    not_reached = (summary.get("scoring") or {}).get("figures_not_reached", {})
    end = summary.get("outcome", {})
    if end.get("outcome") in ("crashed", "diverged"):
        lines.append(f"  {end['outcome'].upper()}: {end['detail']}")
    for name, f in summary["thesis_figures"].items():
        unit = "m" if name.endswith("_m") else "deg"
        if f["value"] is None:
            if name in not_reached:
                lines.append(f"  {name:<22} not reached: the run ends before its first window "
                             f"({not_reached[name]:g} s)")
            else:
                lines.append(f"  {name:<22} no window in this scenario")
            continue
        mark = "ok  " if f["pass"] else "MISS"
        truth = "" if f["truth_value"] is None else f"  (truth {f['truth_value']:.4g} {unit})"
        lines.append(f"  {mark} {name:<22} {f['value']:.4g} {unit} < {f['limit']:g}{truth}")
    return lines + scoring_lines(summary)


def _ms_stats(x_cycles: list[int], mclk_hz: int) -> dict[str, float | int] | None:
    if not x_cycles:
        return None
    a = np.asarray(x_cycles, dtype=np.float64) * 1e3 / mclk_hz
    s = stats(a)
    s["min"] = float(np.min(a))
    return s


def timing_from_trace(records, mclk_hz: int) -> dict[str, Any]:
    """The cycle pipeline measured on the firmware's event trace (firmware/trace.py records
    (t_cycles, event, cycle, value)): cycle period, IMU frame start -> PWM codes written,
    -> last telemetry byte, in ms; overrun events counted per phase (thesis ch. 9.3)."""
    from firmware.trace import PHASES

    first: dict[str, dict[int, int]] = {"imu_frame_start": {}, "pwm_write": {}, "pc_end": {}}
    starts: list[int] = []
    overruns = {p: 0 for p in PHASES}
    for t, ev, cyc, val in records:
        if ev in first and cyc not in first[ev]:
            first[ev][cyc] = t
            if ev == "imu_frame_start":
                starts.append(t)
        elif ev == "overrun":
            name = PHASES[val] if 0 <= val < len(PHASES) else str(val)
            overruns[name] = overruns.get(name, 0) + 1
    fs = first["imu_frame_start"]
    to_pwm = [first["pwm_write"][c] - t for c, t in fs.items() if c in first["pwm_write"]]
    to_pc = [first["pc_end"][c] - t for c, t in fs.items() if c in first["pc_end"]]
    return {
        "cycles": len(fs),
        "cycle_period_ms": _ms_stats(list(np.diff(starts)), mclk_hz),
        "frame_to_pwm_ms": _ms_stats(to_pwm, mclk_hz),
        "frame_to_telemetry_ms": _ms_stats(to_pc, mclk_hz),
        "overruns": overruns,
        "thesis_ms": {"cycle_period": 10, "frame_to_pwm": 12, "frame_to_telemetry": 17},
    }
