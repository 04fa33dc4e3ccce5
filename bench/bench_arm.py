"""The real firmware against the task model, in one run on this machine:

    python bench/bench_arm.py [--seconds 10] [--profile]      # real-time factors, both modes
    python bench/bench_arm.py --calibrate                     # the task model's costs, measured on the binary
    python bench/bench_arm.py --compare [--seconds 60]        # phase instants and the thesis figures, both ways

Speed: simulated seconds per wall second, and per second of this process's CPU time
(time.process_time: on a shared machine the wall clock also counts the neighbours), of the
whole emulation (plant, devices, blocks) with the task model (quadhil.emulation.Emulation) and
with the binary (quadhil.arm_emulation), the same scenario and seed, one after the other, with
the load average before and after, which build runs (`quadhil.compiled.summary()`: run the
bench inside a compiled copy, tools/build_inplace.py, to measure the compiled block models) and
whether the CPU's clock is the C hook (firmware/mcu/c/cpu_clock.c) or its Python fallback.
--profile flies the binary again in a child process under `perf record` (bench/perf_profile.py:
the flight alone, after imports and a 0.5 s warm-up), its own time by group (unicorn's translator
and loop, the translated ARM code itself, the CPU's C hooks, the compiled block models and
machine by module and function, the CPython runtime by kind, the C twins), the top functions and
runtime symbols; where perf cannot run, cProfile in this process (which sees the compiled code
only as the interpreted call that enters it).

--calibrate: what the binary measured, as the task model's parameters, beside the values the
task model uses (its defaults are these measurements, of a 60 s default flight): the control
phase (TaskConfig.ctrl_cost_cycles), the telemetry frame's preparation (TaskConfig.pc_prep_cycles),
each ISR's time and the interrupt latency (firmware/str730_board.py UART0_RX_ISR_CYCLES,
UART1_TX_ISR_CYCLES, I2C_ISR_CYCLES, ADC_ISR_CYCLES, EIC_LATENCY_CYCLES), as quadhil/arm_calibration.py
measures them (tests/firmware/test_arm_flight.py holds the defaults to a short flight's).

--compare: per phase boundary (acq_end, ctrl_start, ctrl_end, pwm_write, pc_start, pc_end) of
each cycle k, the difference of the two flights' instants (the binary's measured costs against
the task model's calibrated ones), mean and max in us; with the scenario's whole duration, the
thesis figures side by side: the task model as `quadhil run` flies it (references fed at each
control start), the task model with its references through the RC receiver as the binary gets
them (quadhil/reference_sticks.py), and the binary.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import perf_profile  # noqa: E402  (bench/perf_profile.py: the perf record and its report)

from quadhil.arm_calibration import in_use, measured  # noqa: E402
from quadhil.arm_emulation import ArmEmulation  # noqa: E402
from quadhil.emulation import Emulation  # noqa: E402
from quadhil.run import ReferenceSchedule, StickScript  # noqa: E402
from quadhil.scenario import load_scenario  # noqa: E402

PHASES = ("acq_end", "ctrl_start", "ctrl_end", "pwm_write", "pc_start", "pc_end")
MCLK = 32_000_000


def _kw(sc):
    kw = dict(initial=sc.initial, initial_height_m=sc.initial_height_m, seed=0,
              wind=sc.wind or None, disturbance=sc.disturbance or None)
    if sc.input == "sticks":
        kw["sticks"] = StickScript(sc)
    else:
        kw["references"] = ReferenceSchedule(sc)
    return kw


def fly(cls, sc, seconds, profile=False, **extra):
    emu = cls(**_kw(sc), **extra)
    pr = cProfile.Profile() if profile else None
    t0 = time.perf_counter()
    c0 = time.process_time()
    if pr:
        pr.enable()
    rows = emu.run(seconds)
    if pr:
        pr.disable()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return emu, rows, wall, cpu, pr


# where a profiled function's own time goes: the first matching part of its file's path
PARTS = (("unicorn (emulated code, C clock, callbacks)", "unicorn"), ("CPU core (arm7tdmi.py)", "firmware/mcu/arm7tdmi"),
         ("ARM ports and machine", "firmware/arm_"), ("block models (firmware/mcu/)", "firmware/mcu/"),
         ("scheduler", "firmware/scheduler"), ("devices (peripherals/)", "peripherals/"), ("plant", "plant/"),
         ("emulation and rows (quadhil/)", "quadhil/"))


def by_part(pr: cProfile.Profile) -> list[tuple[str, float]]:
    """The profile's own time summed by part of the machine (PARTS), largest first."""
    st = pstats.Stats(pr)
    out: dict[str, float] = {}
    for (path, _line, _fn), (_cc, _nc, tt, _ct, _callers) in st.stats.items():   # type: ignore[attr-defined]
        p = path.replace(os.sep, "/")
        name = next((n for n, key in PARTS if key in p), "other (Python built-ins, ctypes, numpy)")
        out[name] = out.get(name, 0.0) + tt
    return sorted(out.items(), key=lambda kv: -kv[1])


def perf_child(sc, seconds: float) -> int:
    """bench/perf_profile.py's child: the binary set up and warmed up, READY, then the flight."""
    import json

    emu = ArmEmulation(**_kw(sc))
    emu.run(0.5)
    print("READY", flush=True)
    sys.stdin.readline()
    c0 = time.process_time()
    emu.run(seconds)
    print(json.dumps({"cpu": time.process_time() - c0}), flush=True)
    sys.stdin.readline()
    return 0


def phase_diff(a_trace, b_trace) -> dict[str, tuple[float, float, int]]:
    out = {}
    for ph in PHASES:
        a, b = a_trace.by_cycle(ph), b_trace.by_cycle(ph)
        d = [abs(a[k] - b[k]) * 1e6 / MCLK for k in a if k in b and k > 0]
        out[ph] = (sum(d) / len(d) if d else float("nan"), max(d) if d else float("nan"), len(d))
    return out


def _load() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--compare", action="store_true")
    ap.add_argument("--perf-child", action="store_true", help=argparse.SUPPRESS)   # perf_profile's protocol
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    if args.perf_child:
        return perf_child(sc, args.seconds)
    from firmware.mcu.arm7tdmi import CLOCK
    from quadhil.compiled import summary

    print(f"load average before: {_load()}")
    task, task_rows, tw, tc, _ = fly(Emulation, sc, args.seconds)
    arm, arm_rows, aw, ac, _ = fly(ArmEmulation, sc, args.seconds)
    print(f"load average after:  {_load()}")
    clock = "C (cpu_clock.c)" if arm.machine.cpu.clock_lib is not None else f"Python ({CLOCK.why_not})"
    print(f"scenario {sc.name}, {args.seconds:g} s simulated, seed 0; compiled modules: {summary()}; CPU clock: {clock}")
    print(f"  task model : {tw:7.2f} s wall {args.seconds / tw:7.2f}x real time, {tc:7.2f} s CPU {args.seconds / tc:7.2f}x")
    print(f"  ARM binary : {aw:7.2f} s wall {args.seconds / aw:7.2f}x real time, {ac:7.2f} s CPU {args.seconds / ac:7.2f}x")
    c = arm.machine.counters()
    print(f"  binary: {c['cpu_cycles']} cycles, {c['cpu_blocks']} blocks, {c['cpu_slices']} slices, "
          f"{c['irqs_taken']} IRQs, {c['wfi']} WFI, {c['mmio_accesses']} MMIO accesses")
    if args.profile and perf_profile.perf_why_not() is None:
        with tempfile.TemporaryDirectory() as tmp:
            argv = [sys.executable, str(Path(__file__).resolve()), "--perf-child", "--seconds", str(args.seconds),
                    "--scenario", args.scenario]
            r = perf_profile.record(argv, os.getcwd(), Path(tmp) / "perf.data")
            if isinstance(r, str):
                print(f"no perf profile: {r}")
            else:
                perf_profile.report(Path(tmp) / "perf.data", f"profile of the binary: perf record -F 4000 of "
                                    f"{args.seconds:g} s simulated ({r['cpu']:.2f} s CPU, {args.seconds / r['cpu']:.2f}x)", 15)
    elif args.profile:
        print(f"no perf profile ({perf_profile.perf_why_not()}): cProfile instead")
        _, _, pw, _, pr = fly(ArmEmulation, sc, args.seconds, profile=True)
        print(f"profile of the binary ({pw:.2f} s wall under cProfile), own time by part:")
        total = sum(v for _, v in by_part(pr))
        for name, v in by_part(pr):
            print(f"  {name:48s} {v:7.2f} s {100 * v / total:5.1f} %")
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(15)
        print(s.getvalue())
    cal = measured(arm)
    if args.calibrate or args.compare:
        used = in_use(task)
        print("the task model's costs: measured on the binary now, and in use (MCLK cycles at 32 MHz):")
        for k, v in cal.items():
            u = used.get(k)
            print(f"  {k:24s} {v:10.1f}  ({v / 32:6.1f} us)   in use {'-' if u is None else u}")
    if args.compare:
        print("phase instants, binary vs the task model's calibrated costs (|difference|, us):")
        for ph, (mean, mx, n) in phase_diff(arm.board.trace, task.board.trace).items():
            print(f"  {ph:10s} mean {mean:9.1f}  max {mx:9.1f}  ({n} cycles)")
        if args.seconds >= sc.duration_s:
            from quadhil.reference_sticks import through_receiver
            from quadhil.run import flight_columns
            from quadhil.summary import summarize

            # the task model once more, its references through the RC receiver as the binary's are
            flights = [("task model", task, task_rows), ("ARM binary", arm, arm_rows)]
            if sc.input != "sticks":
                kw = _kw(sc)
                rc_emu = through_receiver(kw.pop("references"), **kw)
                flights.insert(1, ("task via RC", rc_emu, rc_emu.run(args.seconds)))
            figs = {name: summarize(flight_columns(emu, rows, sc, args.seconds), sc)["thesis_figures"]
                    for name, emu, rows in flights}
            names = [n for n, _, _ in flights]
            print("thesis figures (binary / task: the relative difference):")
            print(f"  {'figure':22s}" + "".join(f"{n:>13s}" for n in names)
                  + "".join(f"{'bin/' + n.split()[0] + (' RC' if 'RC' in n else ''):>13s}" for n in names[:-1]))
            for key in figs["task model"]:
                vals = [figs[n][key]["value"] for n in names]
                vb = vals[-1]
                cells = "".join(f"{v:13.5g}" if v is not None else f"{'-':>13s}" for v in vals)
                rel = "".join(f"{100 * (vb / v - 1):+12.1f}%" if v and vb is not None else f"{'-':>13s}"
                              for v in vals[:-1])
                print(f"  {key:22s}{cells}{rel}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
