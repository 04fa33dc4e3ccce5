"""One campaign flight: its specification in, its row of figures out. This is what a Dask
worker runs; it never raises (a bad draw or a firmware fault is a row with its error).

The figures (docs/campaigns.md, "Figures"):
- the five thesis figures of summary.json (quadhil/summary.py: max |task - sensor| over the
  worst window, NaN-free or None when the scenario has no such window), and `thesis_pass`;
- `height_static_m`: the worst static height window at any height (the thesis bounds only the
  low hover's, but a heavy vehicle that cannot hold 0.5 m should show);
- `overruns` (every phase's overrun counter, thesis ch. 9.3), `imu_missed_frames` (cycles the
  firmware ran without a fresh MTData frame), `sonar_errors` (SRF08 NACKs and timeouts);
- `max_tilt_deg` (true tilt, acos(cos phi cos theta)), `max_drift_m` (horizontal distance from
  the start), `ground_contact_s` (time on the ground while a flying segment asks for height),
  `outcome` and `crashed` (quadhil.summary.outcome: past 90 deg of tilt, 2 s on the ground while
  asked to fly, or the plant diverged and the flight stopped there);
- `energy_j`: the electrical energy into the four motors, sum of v_k i_k dt with the thesis motor
  (eq. 3.47: i = (v - K_E N Omega) / R, v = VDD code / 255, current only into the motor; with
  battery_sag, VDD is the sagged supply of docs/effects.md);
- `failsafe_events` (rising edges of any failsafe flag of firmware/controller.py) and
  `failsafes` (the names of those raised);
- `flight_sha256`: a digest of the flight's columns, so a re-flown row can be held to the bytes.
"""

from __future__ import annotations

import gc
import json
import math
import os
import socket
import time
from typing import Any

import numpy as np

from quadbase.errors import InputError

GROUND_Z_M = 0.005          # truth height at or below this: on the ground
FAILSAFE_NAMES = ("IMU_SILENT", "HEIGHT_LOST", "RC_LOST", "OC1", "OC2", "OC3", "OC4", "LATCHED", "BLIND_DESCENT")

THESIS = ("roll_static_deg", "pitch_static_deg", "yaw_static_deg", "yaw_tracking_deg", "height_low_static_m")
# name -> (parquet type, unit, what); the row's columns in this order after the inputs
FIGURES: dict[str, tuple[str, str, str]] = {
    "roll_static_deg": ("float64", "deg", "thesis: roll error in static hover (< 1 deg)"),
    "pitch_static_deg": ("float64", "deg", "thesis: pitch error in static hover (< 1 deg)"),
    "yaw_static_deg": ("float64", "deg", "thesis: yaw error in static conditions (< 2 deg)"),
    "yaw_tracking_deg": ("float64", "deg", "thesis: yaw error in tracking (< 4 deg)"),
    "height_low_static_m": ("float64", "m", "thesis: height error holding <= 0.2 m (< 0.02 m)"),
    "thesis_pass": ("bool", "-", "every thesis figure the scenario measures is within its bound"),
    "height_static_m": ("float64", "m", "worst static height error at any height (no thesis bound)"),
    "overruns": ("int64", "-", "phase overruns of the 10 ms cycle (thesis ch. 9.3)"),
    "imu_missed_frames": ("int64", "-", "control cycles without a fresh MTData frame"),
    "sonar_errors": ("int64", "-", "SRF08 transfers the firmware saw fail (NACK or timeout)"),
    "max_tilt_deg": ("float64", "deg", "largest true tilt"),
    "max_drift_m": ("float64", "m", "largest horizontal distance from the start"),
    "ground_contact_s": ("float64", "s", "time on the ground while a flying segment asks for height"),
    "outcome": ("string", "-", "flown, crashed or diverged (quadhil.summary.outcome, docs/run-output.md)"),
    "crashed": ("bool", "-", "the outcome is crashed or diverged"),
    "energy_j": ("float64", "J", "electrical energy into the four motors"),
    "failsafe_events": ("int64", "-", "failsafe flags raised (rising edges)"),
    "failsafes": ("string", "-", "the failsafe flags raised, by name"),
    "flight_sha256": ("string", "-", "digest of the flight's columns"),
}


def thesis_limits() -> dict[str, float]:
    from quadhil.summary import THESIS_FIGURES

    return {name: limit for name, _, _, limit, _ in THESIS_FIGURES}


def fly_setup(st: Any, progress=None) -> Any:
    """Fly a resolved inputs.Setup: a quadhil.run.Flight (no files written)."""
    from quadhil.run import fly

    # no capture is written, so the device side is not recorded (it costs ~16 % of a compiled
    # flight) nor the UARTs' bytes, and no trace.csv: the firmware's event trace is not kept
    # (docs/speed.md)
    kw = {"record_devices": False, "keep_trace": False, "keep_uart_log": False, **st.emulation_kwargs()}
    return fly(st.scenario, duration_s=st.duration_s, seed=st.seed, params=st.params, effects=st.effects,
               progress=progress, configure=st.configure, **kw)


def figures(flight: Any, st: Any) -> dict[str, Any]:
    """The FIGURES of one flown flight."""
    from firmware.controller import FLAG_NAMES
    from quadhil.campaign.inputs import columns_digest
    from quadhil.summary import measured_windows, outcome, thesis_figures, window_figures

    cols = flight.columns
    c = flight.counters
    entries = window_figures(cols, measured_windows(cols, st.scenario))
    th = thesis_figures(entries)
    out: dict[str, Any] = {name: _num(th[name]["value"]) for name in THESIS}
    passes = [th[name]["pass"] for name in THESIS if th[name]["pass"] is not None]
    out["thesis_pass"] = bool(all(passes)) if passes else None
    hs = [e["sensor"]["max_abs"] for e in entries if e["axis"] == "height" and e["kind"] == "static"
          and e["sensor"]["max_abs"] is not None]
    out["height_static_m"] = _num(max(hs)) if hs else None
    out["overruns"] = int(sum(v for k, v in c.items() if k.startswith("overrun_")))
    out["imu_missed_frames"] = int(c.get("imu_missed_frames", 0))
    out["sonar_errors"] = int(c.get("sonar_nacks", 0)) + int(c.get("sonar_timeouts", 0))

    t = np.asarray(cols["t_s"], dtype=np.float64)
    x, y, z = (np.asarray(cols[k], dtype=np.float64) for k in ("x_m", "y_m", "z_m"))
    phi, theta = np.radians(cols["roll_true_deg"]), np.radians(cols["pitch_true_deg"])
    finite = bool(np.all(np.isfinite(z)) and np.all(np.isfinite(phi)) and np.all(np.isfinite(theta)))
    tilt = np.degrees(np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0)))
    out["max_tilt_deg"] = _num(float(np.nanmax(tilt))) if t.size else None
    out["max_drift_m"] = _num(float(np.nanmax(np.hypot(x - x[0], y - y[0])))) if t.size else None
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.01
    flying = np.zeros(t.shape, dtype=bool)
    seg = np.asarray(cols["segment"], dtype=np.int64)
    for k, s in enumerate(st.scenario.segments):
        if not s.transient:
            flying |= seg == k
    flying &= np.asarray(cols["ref_height_m"], dtype=np.float64) > 0.02
    on_ground = z <= GROUND_Z_M
    out["ground_contact_s"] = round(float(np.count_nonzero(on_ground & flying)) * dt, 6)
    end = outcome(cols, getattr(flight.emulation, "diverged", None))
    out["outcome"] = end["outcome"]
    out["crashed"] = bool(end["outcome"] in ("crashed", "diverged") or not finite)
    if out["crashed"]:
        out["thesis_pass"] = False        # a flight that did not fly passes nothing (as summary.json)

    P = st.params
    duty = [np.asarray(cols[f"code_{k}"], dtype=np.float64) / P.code_max for k in range(1, 5)]
    emf = [P.ke_prop * np.asarray(cols[f"omega_{k}_rad_s"], dtype=np.float64) for k in range(1, 5)]
    vdd = np.asarray(cols["vdd_v"], dtype=np.float64)
    r_int = st.effects.internal_resistance_ohm
    if r_int > 0:   # battery_sag (docs/effects.md): the supply the motors really see, solved exactly
        k_r = r_int / P.R
        vdd = (vdd + k_r * sum(a * e for a, e in zip(duty, emf))) / (1.0 + k_r * sum(a * a for a in duty))
    energy = 0.0
    for a, e in zip(duty, emf):
        v = a * vdd
        energy += float(np.sum(v * np.maximum((v - e) / P.R, 0.0))) * dt
    out["energy_j"] = _num(energy)

    flags = np.asarray(cols["flags"], dtype=np.int64)
    mask = 0
    for name in FAILSAFE_NAMES:
        mask |= 1 << FLAG_NAMES.index(name)
    fs = flags & mask
    rising = fs & ~np.concatenate(([0], fs[:-1]))
    out["failsafe_events"] = int(sum(bin(int(r)).count("1") for r in rising[rising != 0]))
    seen = int(np.bitwise_or.reduce(fs)) if fs.size else 0
    out["failsafes"] = ",".join(n for n in FAILSAFE_NAMES if seen & (1 << FLAG_NAMES.index(n)))
    out["flight_sha256"] = columns_digest(cols)
    return out


def release(flight: Any) -> None:
    """Drop a flown flight's bulk (its rows, its trace, its columns) by reference count: the
    emulation is a web of reference cycles (the firmware's probe holds the emulation), which
    only the cyclic GC frees, and a collection traverses every object the web still holds."""
    emu = flight.emulation
    if emu is not None:
        emu.rows.clear()
        emu.trace.records.clear()
    flight.columns.clear()


def _num(v: Any) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def fly_one(spec_json: str) -> dict[str, Any]:
    """The worker's task: a flight specification (canonical JSON) -> its result record.

    {"index", "seed", "error" (None or one line), "figures" {...}, "meta" {worker, wall_s, cpu_s
    (the whole task), fly_wall_s, fly_cpu_s (the emulation alone), sim_s, compiled, t0_s and t1_s
    (the task's start and end, Unix time: the benchmark's per-worker busy spans)}}. meta is for
    the benchmark; it never reaches results.parquet, whose bytes must not depend on where,
    when or how fast a flight ran."""
    from quadhil.campaign.inputs import setup
    from quadhil.compiled import summary as compiled_summary

    t0 = time.time()
    w0, c0 = time.perf_counter(), time.thread_time()   # this thread's CPU: a Dask worker has others
    spec = json.loads(spec_json)
    error: str | None = None
    figs: dict[str, Any] = {}
    sim_s = fly_wall = fly_cpu = 0.0
    # No cyclic GC while the flight runs: its objects (a row, a telemetry list and ~12 trace
    # tuples a cycle) all live until the figures are taken, so every collection would only
    # traverse them, several times over as they age. Freed at the end by release(), then one
    # young-generation pass for the machine's own cycles (docs/speed.md, "Campaign flights").
    gc_on = gc.isenabled()
    gc.disable()
    try:
        st = setup(spec)
        f0, g0 = time.perf_counter(), time.thread_time()
        flight = fly_setup(st)
        fly_wall, fly_cpu = time.perf_counter() - f0, time.thread_time() - g0
        sim_s = st.duration_s
        figs = figures(flight, st)
        release(flight)
        del flight
    except InputError as exc:
        error = f"bad input: {exc}"
    except Exception as exc:  # a firmware fault or a model blow-up: the row says so, the campaign goes on
        error = f"{type(exc).__name__}: {exc}"
    finally:
        if gc_on:
            gc.enable()
            gc.collect(0)
    if error is not None:
        error = " ".join(error.split())[:500]
    return {
        "index": int(spec["index"]), "seed": int(spec["seed"]), "error": error, "figures": figs,
        "meta": {"worker": f"{socket.gethostname()}:{os.getpid()}", "wall_s": time.perf_counter() - w0,
                 "cpu_s": time.thread_time() - c0, "fly_wall_s": fly_wall, "fly_cpu_s": fly_cpu, "sim_s": sim_s,
                 "compiled": compiled_summary(), "t0_s": t0, "t1_s": time.time()},
    }
