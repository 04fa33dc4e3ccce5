"""`quadhil run`: the emulated firmware flies the simulated quadrotor through a scenario.

    quadhil run [SCENARIO] [--duration S] [--seed N] [--effect NAME:k=v,...]... [--effects-file F]
                [--params P.toml] [--out DIR] [--mavlink URL] [--speed X]

SCENARIO is a shipped scenario's name (quadhil/scenarios/*.toml, default "default") or a path.
The run writes into a fresh directory (default runs/<scenario>-<seed>-<n>/, printed), described
in docs/run-output.md: flight.csv (docs/flight-csv.md with the reference and truth columns),
capture.qcap (every UART's bytes, docs/capture-format.md), trace.csv (the firmware's event
trace), summary.json (the thesis's figures, timing, overruns, real-time factor), the PNG plots,
and the scenario and effects it ran with.

The model itself is quadhil.emulation.Emulation (the STR730 model, the devices and the plant on
one integer time base); this module turns a scenario into its inputs and its outputs into files.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import hashlib
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from quadbase.args import ArgumentParser, nonneg_int, seconds
from quadbase.errors import InputError
from quadhil.journal import Interrupted, RunJournal, StopOnSignal, capture_meta
from quadhil.scenario import ReferenceSchedule, Scenario, StickScript, load_scenario, resolve

@dataclass
class Flight:
    """What one run produced, before it is written to disk."""

    scenario: Scenario
    seed: int
    duration_s: float
    columns: dict[str, np.ndarray]      # flight CSV columns (docs/flight-csv.md + extras)
    wall_s: float                        # wall-clock seconds the emulation took (display only)
    counters: dict[str, Any]
    emulation: Any = field(repr=False, default=None)

    @property
    def real_time_factor(self) -> float:
        return self.duration_s / self.wall_s if self.wall_s > 0 else math.inf


def _secs(s: float) -> str:
    """Three significant digits (a short flight's writing is a few ms, which two decimals hide),
    no exponent for a long one."""
    return f"{s:.3g}" if s < 100 else f"{s:.0f}"


def build_effects(scenario: Scenario, effect_args: Sequence[str] = (), effects_file: str | None = None):
    """The scenario's effects, then the --effect flags, then --effects-file, merged."""
    from plant.effects import Effects

    fx = Effects.parse(list(scenario.effects), where=f"{scenario.path} effects") if scenario.effects else Effects()
    if effect_args:
        fx = fx.merged(Effects.parse(list(effect_args)))
    if effects_file:
        fx = fx.merged(Effects.load(effects_file))
    return fx


def make_emulation(scenario: Scenario, *, params=None, effects=None, seed: int = 0, **extra):
    """An Emulation set up for the scenario: its initial condition, inputs, wind, disturbance."""
    from quadhil.emulation import Emulation

    kw: dict[str, Any] = dict(
        params=params, effects=effects, seed=seed,
        initial=scenario.initial, initial_height_m=scenario.initial_height_m,
        wind=scenario.wind if scenario.wind else None,
        disturbance=scenario.disturbance if scenario.disturbance else None,
    )
    if scenario.input == "sticks":
        kw["sticks"] = StickScript(scenario)
    else:
        kw["references"] = ReferenceSchedule(scenario)
    firmware = extra.pop("firmware", None)
    kw.update(extra)
    if firmware:             # a binary on the emulated STR730: the shipped one ("arm") or an ELF path
        from quadhil.arm_emulation import ArmEmulation

        return ArmEmulation(elf=None if firmware == "arm" else firmware, **kw)
    return Emulation(**kw)


def add_firmware_argument(ap, verb: str, more: str = "") -> None:
    """--firmware arm|F.elf, as `quadhil run`, `board` and `replay` take it (docs/arm.md)."""
    ap.add_argument("--firmware", metavar="arm|F.elf", default=None,
                    help=f"{verb} a binary on the emulated STR730: 'arm' the shipped firmware/arm/quadfw.elf, "
                         f"or your own ELF (default: the task model){more}")


# The flight CSV's own columns first (docs/flight-csv.md), then the extras of docs/run-output.md.
FIRST_COLUMNS = (
    "t_s", "roll_deg", "pitch_deg", "yaw_deg", "height_sonar_m", "height_ir_m",
    "code_1", "code_2", "code_3", "code_4", "vdd_v",
    "ref_roll_deg", "ref_pitch_deg", "ref_yaw_rate_dps", "ref_height_m",
    "x_m", "y_m", "z_m", "roll_true_deg", "pitch_true_deg", "yaw_true_deg",
    "omega_1_rad_s", "omega_2_rad_s", "omega_3_rad_s", "omega_4_rad_s",
    "ref_yaw_deg", "height_est_m", "mode", "segment",
)


def flight_columns(emu: Any, rows: Sequence[Any], scenario: Scenario,
                   duration_s: float | None = None) -> dict[str, np.ndarray]:
    """Emulation rows (quadhil.emulation.FlightRow) as flight-CSV columns (docs/run-output.md),
    cut to the rows whose instant lies inside the flown duration. ref_yaw_deg is the firmware's
    yaw task (telemetry ref_yaw_q20) of each row's cycle, NaN for a cycle without telemetry."""
    from firmware.controller import OUT_INDEX

    cols = emu.columns(list(rows))
    if "z_est_m" in cols:
        cols["height_est_m"] = cols.pop("z_est_m")
    i = OUT_INDEX["ref_yaw_q20"]
    cols["ref_yaw_deg"] = np.array([r.telemetry[i] / 1048576.0 if r.telemetry else np.nan for r in rows])  # deg Q20 -> deg
    cols["segment"] = scenario.segment_of(cols["t_s"]).astype(np.float64)
    if duration_s is not None:
        keep = cols["t_s"] < duration_s
        cols = {name: v[keep] for name, v in cols.items()}
    ordered = {name: cols[name] for name in FIRST_COLUMNS if name in cols}
    ordered.update({name: v for name, v in cols.items() if name not in ordered})
    return ordered


def fly(
    scenario: Scenario,
    *,
    duration_s: float | None = None,
    seed: int = 0,
    params=None,
    effects=None,
    progress: Callable[[float, float], None] | None = None,
    live: "LiveHooks | None" = None,
    configure: Callable[[Any], None] | None = None,
    **extra,
) -> Flight:
    """Run the scenario in the emulation and collect the flight. No files are written.

    `live` (pacing against the wall clock, a MAVLink bridge) makes the emulation run in short
    steps so the outside world sees it as it flies; without it, one call does the whole flight.
    `configure(emu)` is called on the machine before its first cycle (a campaign sets the
    sensors' noise there)."""
    duration_s = scenario.duration_s if duration_s is None else float(duration_s)
    extra.setdefault("record_devices", True)      # the capture's device streams
    emu = make_emulation(scenario, params=params, effects=effects, seed=seed, **extra)
    if configure is not None:
        configure(emu)
    t0 = time.perf_counter()
    if live is None:
        rows = emu.run(duration_s, progress=progress)
    else:
        rows = live.run(emu, duration_s, progress)
    return collect_flight(emu, rows, scenario, seed, duration_s, time.perf_counter() - t0, live)


def collect_flight(emu: Any, rows: Sequence[Any], scenario: Scenario, seed: int, duration_s: float,
                   wall_s: float, live: "LiveHooks | None" = None) -> Flight:
    """The Flight of an emulation's rows flown for duration_s (all of it, or up to a stop)."""
    cols = flight_columns(emu, rows, scenario, duration_s)
    counters = dict(emu.summary_counters())
    if live is not None:
        counters.update(live.counters())
    return Flight(scenario, seed, duration_s, cols, wall_s, counters, emu)


class LiveHooks:
    """--speed (hil/pacing.py) and --mavlink (hil/mavlink.py): the run seen from outside.

    The emulation runs in steps of `step_s` of virtual time; after each, the MAVLink link
    (hil.mavlink.EmulationMavlink) publishes the latest cycle and serves the ground station,
    whose PARAM_SET reaches the firmware as a PC-link command on its emulated PC UART, and the
    pacer holds the run until the wall clock has caught up (speed > 0)."""

    def __init__(self, speed: float | None, mavlink: str | None, step_s: float = 0.02, tlog: str | None = None):
        self.step_s = step_s
        self.mavlink = mavlink
        self.tlog = tlog
        self.link = None
        self.pacer = None
        if speed is None:
            speed = 1.0 if mavlink else 0.0   # a ground station watches in real time
        if speed > 0:
            from hil.pacing import Pacer

            self.pacer = Pacer(speed=speed)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "LiveHooks | None":
        if args.tlog and not args.mavlink:
            raise InputError("--tlog records the MAVLink traffic: give --mavlink too", where="--tlog")
        if args.mavlink is None and not args.speed:
            return None
        return cls(args.speed, args.mavlink, tlog=args.tlog)

    def run(self, emu: Any, duration_s: float, progress) -> list:
        if self.mavlink and self.link is None:
            from hil.mavlink import EmulationMavlink

            self.link = EmulationMavlink(emu, self.mavlink, tlog=self.tlog)
        n = max(1, int(math.ceil(duration_s / self.step_s - 1e-9)))
        done = 0.0
        rows: list = []
        if self.pacer is not None:
            self.pacer.start(0.0)
        for i in range(n):
            step = min(self.step_s, duration_s - done)
            rows = emu.run(step)
            done += step
            if self.link is not None:
                self.link.update()
            if self.pacer is not None:
                self.pacer.wait_until(done)
            if progress is not None:     # every step: the run's journal writes what it flew
                progress(done, duration_s)
        return rows

    def counters(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.pacer is not None:
            out["pacing"] = self.pacer.stats()
        if self.link is not None:
            out["mavlink"] = dict(self.link.bridge.stats)
        return out

    def close(self) -> None:
        if self.link is not None:
            self.link.close()


# ---------------------------------------------------------------- capture

def write_capture(emu: Any, path: str | Path) -> None:
    """Every byte of every UART of the run into a capture (hil.capture.write_uart_logs)."""
    from hil.capture import UART_STREAMS, write_uart_logs

    write_uart_logs(path, emu.uart_log, _mclk_hz(emu), UART_STREAMS, getattr(emu, "uart_bauds", {}) or {},
                    meta=capture_meta(emu), devices=getattr(emu, "devices", None))


def _mclk_hz(emu: Any) -> int:
    return int(getattr(emu, "mclk_hz", 0) or emu.tb.mclk_hz)



# ---------------------------------------------------------------- output directory


def fresh_dir(out: str | None, scenario_name: str, seed: int, root: str | Path = "runs") -> Path:
    """--out DIR (must not exist or be empty), else runs/<scenario>-<seed>-<n>/ with the first free n."""
    if out:
        d = Path(out)
        if d.exists() and (not d.is_dir() or any(d.iterdir())):
            raise InputError("exists and is not an empty directory: a run writes into a fresh one", where=str(d))
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:   # a file in the path, no permission, a read-only file system
            raise InputError(f"cannot create the run directory: {exc.strerror}", where=str(d)) from None
        if not os.access(d, os.W_OK):
            raise InputError("cannot write into the run directory: permission denied", where=str(d))
        return d
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in scenario_name)
    root = Path(root)
    n = 1
    while True:
        d = root / f"{safe}-{seed}-{n}"
        try:
            d.mkdir(parents=True, exist_ok=False)
            return d
        except FileExistsError:
            n += 1
        except OSError as exc:
            raise InputError(f"cannot create the run directory: {exc.strerror}", where=str(d)) from None


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ---------------------------------------------------------------- CLI


def _parser() -> ArgumentParser:
    ap = ArgumentParser(
        prog="quadhil run",
        description="fly a scenario: the emulated firmware, its devices and the thesis plant",
    )
    from quadhil.scenario import shipped

    ap.add_argument("scenario", nargs="?", default="default",
                    help=f"a shipped scenario ({', '.join(shipped())}; --list says what each flies) "
                         "or a scenario .toml file (docs/scenarios.md)")
    ap.add_argument("--duration", type=seconds(MIN_DURATION_S, "the first telemetry of a flight comes after 17 ms, "
                                                "and a flight is scored in whole 10 ms cycles"),
                    metavar="S", help="simulated seconds (default: the scenario's)")
    ap.add_argument("--seed", type=nonneg_int, default=0, help="seed of every random source (sensor noise); default 0")
    ap.add_argument("--effect", action="append", default=[], metavar="NAME:k=v,...",
                    help="an effect of docs/effects.md, e.g. ground_effect:rotor_radius_m=0.3 (repeatable)")
    ap.add_argument("--effects-file", metavar="F.toml", help="effects from a TOML file (as `quadhil diagnose` writes)")
    ap.add_argument("--params", metavar="P.toml", help="parameter set (default plant/data/thesis.toml)")
    ap.add_argument("--out", metavar="DIR", help="output directory (default runs/<scenario>-<seed>-<n>/)")
    ap.add_argument("--mavlink", metavar="URL", help="publish to a ground station, e.g. udpout:127.0.0.1:14550")
    ap.add_argument("--tlog", metavar="F.tlog", help="with --mavlink: write the MAVLink traffic to this .tlog")
    ap.add_argument("--speed", type=float, default=None, metavar="X",
                    help="pace against the wall clock: 1 real time, 0.5 half speed, 0 as fast as possible (default)")
    add_firmware_argument(ap, "fly")
    ap.add_argument("--gdb", metavar="HOST:PORT", help="with --firmware: serve the GDB remote protocol there, "
                    "the flight held until a debugger attaches (e.g. 127.0.0.1:3333)")
    ap.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    ap.add_argument("--row", metavar="RESULTS.parquet:INDEX",
                    help="fly one row of a campaign again, exactly, from the row's own specification")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return ap


def write_run(flight: Flight, out: Path, *, scenario_text: str, effects, params_path: str | None,
              plots: bool = True, argv: Sequence[str] = (), plotter: Any = None,
              interrupted: str | None = None, journal: RunJournal | None = None) -> dict[str, Any]:
    """Write flight.csv, capture.qcap, trace.csv, summary.json, the plots, scenario.toml and
    effects.toml into `out` (docs/run-output.md); returns the summary. With `plotter` (a
    quadhil.plot_workers.PlotWorkers started before the flight) the plots are drawn in its
    worker processes while this process writes the other files. The data files go to a
    temporary name renamed over what the run's journal wrote (quadhil/journal.py), flight.csv
    from the journal's own lines (RunJournal.finish_flight_csv); its trace.csv is kept when it
    already is the final one (RunJournal.trace_final). `interrupted` ("interrupted at t = ... s
    by SIGTERM") goes into the summary."""
    from quadhil.compiled import summary as compiled_summary
    from quadhil.plot_workers import PlotWorkers
    from quadhil.summary import summarize, timing_from_trace
    from quadbase.tables import write_table

    emu = flight.emulation
    own = None
    if plots and plotter is None:
        plotter = own = PlotWorkers(workers=1)
    if plots:
        plotter.submit(flight.columns, flight.scenario, out)
    if journal is not None:
        journal.finish_flight_csv(flight.columns, out / "flight.csv")
    else:
        _replacing(out / "flight.csv", lambda p: write_table(p, flight.columns))
    _replacing(out / "capture.qcap", lambda p: write_capture(emu, p))
    if journal is None or not journal.trace_final():
        _replacing(out / "trace.csv", emu.trace.write_csv)
    (out / "scenario.toml").write_text(scenario_text, encoding="utf-8")
    effects.dump(out / "effects.toml")
    mclk_hz = int(emu.trace.mclk_hz)
    summary = summarize(
        flight.columns, flight.scenario,
        counters=flight.counters,
        diverged=emu.diverged,
        timing=timing_from_trace(emu.trace.records, mclk_hz),
        run={
            "scenario": flight.scenario.name,
            "scenario_path": flight.scenario.path,
            "seed": flight.seed,
            "duration_s": flight.duration_s,
            "effects": effects.to_dict(),
            "params": params_path or "plant/data/thesis.toml (default)",
            "mclk_hz": mclk_hz,
            "argv": list(argv),
            "capture_sha256": sha256_file(out / "capture.qcap"),
            "flight_csv_sha256": sha256_file(out / "flight.csv"),
            "wall_s": round(flight.wall_s, 4),
            "real_time_factor": round(flight.real_time_factor, 2),
            "compiled": compiled_summary(),   # modules run compiled: "all", "none" or "k of n"
        },
    )
    if interrupted:
        summary["interrupted"] = interrupted
    with open(out / "summary.json", "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1, allow_nan=False, default=_json_default)
        fh.write("\n")
    if plots:
        plotter.wait()
        if own is not None:
            own.close()
    return summary


def _replacing(path: Path, write: Callable[[Path], None]) -> None:
    """write(tmp) then rename tmp over path: a reader (or a kill -9) sees the old file or the new."""
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (set, tuple)):
        return list(o)
    return str(o)


MIN_DURATION_S = 0.1   # 10 control cycles: the shortest flight with a telemetry frame and a scored row


def run_main(argv: list[str]) -> int:
    # The process usually ends after the run: Python's last collection at exit walks every object
    # the flight left behind (~0.1 s of CPU for the default minute, after the last plot); frozen
    # at exit, they are left to the OS. Registered once, however many runs a process makes.
    atexit.unregister(gc.freeze)
    atexit.register(gc.freeze)
    args = _parser().parse_args(argv)
    if args.list:
        from quadhil.scenario import shipped

        for name in shipped():
            sc = load_scenario(name)
            print(f"{name:<16} {sc.duration_s:5.1f} s  {sc.description}")
        return 0
    if args.row:
        return _fly_row(args, argv)
    scenario = load_scenario(args.scenario)
    scenario_text, _ = resolve(args.scenario)
    if args.duration is not None and not (0.0 < args.duration <= 3600.0):
        raise InputError(f"--duration {args.duration:g}: expected 0 < S <= 3600")
    if args.speed is not None and args.speed < 0:
        raise InputError(f"--speed {args.speed:g}: expected >= 0")
    from plant.params import load_params
    from quadhil.progress import Progress
    from quadhil.summary import figure_lines

    if args.gdb and not args.firmware:
        raise InputError("--gdb needs --firmware (arm or an ELF): the task model has no instructions to debug")
    from quadhil.plot_workers import PlotWorkers

    # the drawers start first: matplotlib imports and the plots' frames are made while this
    # process sets up and flies (quadhil/plot_workers.py)
    plotter = PlotWorkers(scenario=scenario, columns=FIRST_COLUMNS) if not args.no_plots else None
    try:
        params = load_params(args.params)
        effects = build_effects(scenario, args.effect, args.effects_file)
        existed = bool(args.out) and Path(args.out).is_dir()
        out = fresh_dir(args.out, scenario.name, args.seed)
        prog = Progress("run", unit="s sim", enabled=not args.quiet)
        live = LiveHooks.from_args(args)
        extra: dict[str, Any] = {}
        if args.firmware:
            extra["firmware"] = args.firmware
        if args.gdb:
            from hil.gdb_server import GdbSession

            live = GdbSession(args.gdb)
    except BaseException:
        if plotter is not None:
            plotter.close(cancel=True)
        raise
    t0 = time.perf_counter()
    flown = Journaled(out, scenario, scenario_text, effects, prog)
    interrupted = None
    try:
        with StopOnSignal() as stop:
            flown.stop = stop
            try:
                flight = fly(scenario, duration_s=args.duration, seed=args.seed, params=params, effects=effects,
                             progress=flown.progress, live=live, configure=flown.start, **extra)
            except Interrupted as exc:
                if flown.journal is None:
                    raise
                flight = collect_flight(flown.emu, flown.emu.rows, scenario, args.seed, flown.journal.t_s,
                                        time.perf_counter() - t0, live)
                interrupted = f"interrupted at t = {flown.journal.t_s:g} s by {exc.name}"
            finally:
                flown.close()
                prog.done()
                if live is not None:
                    live.close()
            summary = write_run(flight, out, scenario_text=scenario_text, effects=effects, params_path=args.params,
                                plots=not args.no_plots and len(flight.columns["t_s"]) > 0, argv=argv,
                                plotter=plotter, interrupted=interrupted, journal=flown.journal)
    except KeyboardInterrupt:
        if plotter is not None:
            plotter.close(cancel=True)
        if flown.journal is None:      # nothing flown yet: no directory that would pass for a flight
            _remove_run_dir(out, keep_empty=existed)
            print(f"quadhil run: interrupted; {out} {'emptied' if existed else 'removed'}", file=sys.stderr)
        else:
            print(f"quadhil run: interrupted; {out} holds the flight up to the last step written", file=sys.stderr)
        raise
    finally:
        if plotter is not None:
            plotter.close()
    total_s = time.perf_counter() - t0
    print(out)
    print(f"  {flight.duration_s:g} s flown in {_secs(total_s)} s wall ({flight.duration_s / total_s:.0f}x real time; "
          f"the flight {_secs(flight.wall_s)} s, {flight.real_time_factor:.0f}x, the rest writing the files), "
          f"seed {args.seed}, scenario {scenario.name}, effects {effects}")
    for line in figure_lines(summary):
        print(line)
    drift = drift_line(flight.columns)
    if drift:
        print(drift)
    print("  (figures: max |task - sensor| over the measured windows, docs/run-output.md; "
          "truth: the same against the simulation's true state, which the firmware cannot see)")
    if stop.signum is not None:
        print(f"quadhil run: {interrupted or 'interrupted while writing the files'}", file=sys.stderr)
        return 128 + stop.signum
    fault = flight.counters.get("firmware_fault")
    if fault:                  # the binary faulted: the files hold the flight up to that instant
        print(f"quadhil run: {fault}", file=sys.stderr)
        return 3
    end = summary["outcome"]
    if end["outcome"] in ("crashed", "diverged"):
        print(f"quadhil run: the flight {end['outcome']}: {end['detail']}", file=sys.stderr)
        return 1
    return 0


class Journaled:
    """fly()'s configure and progress hooks for `quadhil run`: the emulation's files written as
    it flies (quadhil.journal.RunJournal) and the progress line."""

    def __init__(self, out: Path, scenario: Scenario, scenario_text: str, effects: Any, prog: Any) -> None:
        self.out, self.scenario, self.scenario_text, self.effects, self.prog = out, scenario, scenario_text, effects, prog
        self.emu: Any = None
        self.journal: RunJournal | None = None
        self.stop: StopOnSignal | None = None

    def start(self, emu: Any) -> None:
        self.emu = emu
        (self.out / "scenario.toml").write_text(self.scenario_text, encoding="utf-8")
        self.effects.dump(self.out / "effects.toml")
        self.journal = RunJournal(self.out, emu, lambda rows: flight_columns(emu, rows, self.scenario),
                                  _mclk_hz(emu), self.stop)

    def progress(self, done: float, total: float) -> None:
        self.prog.update(done, total)
        if self.journal is not None:
            self.journal.step(done)

    def close(self) -> None:
        if self.journal is not None:
            self.journal.close()


DRIFT_SHOWN_M = 1.0   # below this the vehicle stayed put, as far as a reader of the printout cares


def drift_line(cols: dict[str, np.ndarray]) -> str | None:
    """The horizontal distance from start to end, and why, when the flight drifted."""
    if "x_m" not in cols or "y_m" not in cols or cols["x_m"].size < 2:
        return None
    d = math.hypot(float(cols["x_m"][-1] - cols["x_m"][0]), float(cols["y_m"][-1] - cols["y_m"][0]))
    if d < DRIFT_SHOWN_M:
        return None
    return (f"  drift: the vehicle ended {d:.0f} m from its start: the thesis's controller holds attitude and "
            "height only (no position sensor), so the IMU's attitude error, integrated twice, carries it away "
            "(quadhil view draws the path)")


def _remove_run_dir(out: Path, *, keep_empty: bool) -> None:
    """Remove what a run wrote into `out` (a directory it created or found empty)."""
    if keep_empty:
        for p in out.iterdir():
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    else:
        shutil.rmtree(out, ignore_errors=True)


def _fly_row(args: argparse.Namespace, argv: list[str]) -> int:
    """--row RESULTS.parquet:INDEX: a campaign row's flight again, from the row's specification
    (quadhil/campaign/inputs.py resolves it), written as an ordinary run directory; exit 1 when
    the flight's digest differs from the row's."""
    from quadhil.campaign.inputs import columns_digest, row_setup
    from quadhil.progress import Progress
    from quadhil.summary import figure_lines

    st, row, label = row_setup(args.row)
    out = fresh_dir(args.out, label, st.seed)
    prog = Progress("run", unit="s sim", enabled=not args.quiet)
    try:
        flight = fly(st.scenario, duration_s=st.duration_s, seed=st.seed, params=st.params, effects=st.effects,
                     progress=prog.update, configure=st.configure, **st.emulation_kwargs())
    finally:
        prog.done()
    summary = write_run(flight, out, scenario_text=st.scenario_text, effects=st.effects,
                        params_path=f"{args.row} (the row's set: flight-spec.json)", plots=not args.no_plots,
                        argv=argv)
    (out / "flight-spec.json").write_text(row["spec"] + "\n", encoding="utf-8")
    same = columns_digest(flight.columns) == row["flight_sha256"]
    print(out)
    print(f"  row {row['index']} of {args.row.rpartition(':')[0]} flown again: {flight.duration_s:g} s, seed {st.seed}, "
          f"scenario {st.scenario.name}: " + ("the same flight (digest equal)" if same else "a DIFFERENT flight (digest differs)"))
    for line in figure_lines(summary):
        print(line)
    return 0 if same else 1
