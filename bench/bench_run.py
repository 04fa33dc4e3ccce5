"""Real-time factor of the whole emulation (MCU model, devices, plant) and where the time goes.

    python bench/bench_run.py [SCENARIO] [--repeat N] [--top K]

Flies SCENARIO (default: the default scenario, 60 s) N times with quadhil.run.fly, which is the
Emulation alone (no files, no plots), and reports simulated seconds per wall second (target:
>= 100, issue 5), then one more run under cProfile with the top K functions by own time and by
cumulative time. All figures are measured in this one run on this machine.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadhil.run import fly  # noqa: E402
from quadhil.scenario import load_scenario  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="default")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--duration", type=float, default=None)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    dur = args.duration or sc.duration_s

    rtf = []
    for k in range(args.repeat):
        t0 = time.perf_counter()
        f = fly(sc, duration_s=dur, seed=k)
        wall = time.perf_counter() - t0
        rtf.append(dur / wall)
        print(f"run {k}: {dur:g} s simulated in {wall:.3f} s wall -> {dur / wall:.1f}x real time "
              f"({len(f.columns['t_s'])} cycles, {f.wall_s:.3f} s inside Emulation.run)")
    print(f"real-time factor: median {statistics.median(rtf):.1f}x, best {max(rtf):.1f}x "
          f"(target >= 100x: {'met' if statistics.median(rtf) >= 100 else 'NOT met'})")

    # the whole command as a user runs it: emulation + flight.csv, capture, trace, summary, plots
    import contextlib
    import io as _io
    import json
    import os
    import tempfile

    from quadhil.cli import main as cli_main

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(_io.StringIO()):
            cli_main(["run", args.scenario, "--duration", str(dur), "--out", f"{d}/run", "--quiet"])
        whole = time.perf_counter() - t0
        with open(f"{d}/run/summary.json") as fh:
            emu_wall = json.load(fh)["run"]["wall_s"]
    print(f"`quadhil run {args.scenario}` with every file and plot: {whole:.2f} s wall "
          f"({dur / whole:.1f}x real time), of which the emulation {emu_wall:.2f} s")
    if hasattr(os, "getloadavg"):
        print(f"load average during the bench (2 cores shared): {os.getloadavg()[0]:.2f}")

    prof = cProfile.Profile()
    prof.enable()
    fly(sc, duration_s=dur, seed=0)
    prof.disable()
    for key, title in (("tottime", "own time"), ("cumulative", "cumulative time")):
        buf = io.StringIO()
        st = pstats.Stats(prof, stream=buf).strip_dirs().sort_stats(key)
        st.print_stats(args.top)
        text = buf.getvalue()
        start = text.find("   ncalls")
        print(f"\n--- top {args.top} by {title} (under cProfile, which slows Python calls ~2x) ---")
        print(text[start:].rstrip())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
