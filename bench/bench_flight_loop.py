"""CPU per campaign flight in a plain loop, no Dask: trees side by side.

    python bench/bench_flight_loop.py --tree LABEL=DIR [--tree LABEL=DIR ...] [--flights 10]
                                      [--duration 20] [--rounds 3] [--scenario hover] [--json OUT]

Each round starts one fresh Python process per tree (the trees interleaved, so that a change in
the machine's load hits them alike); the process flies one warm-up flight, then `--flights`
flights of the scenario as a campaign task does (quadhil.run.fly with record_devices=False and
keep_trace=False and keep_uart_log=False, the cyclic GC off, a young-generation pass after each: quadhil/campaign/flight.py),
each with its own seed, and reports the CPU time of each flight (time.process_time around
fly: the emulation, the columns and the counters; not the figures). Printed per tree: the
median and best CPU per flight, simulated seconds per CPU second of the median, and the load
average at each round (2 shared cores: read the CPU column).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r"""
import gc, json, sys, time
sys.path.insert(0, sys.argv[1])
from quadhil.run import fly
from quadhil.scenario import load_scenario
import quadhil.compiled as compiled

sc = load_scenario(sys.argv[2])
duration, n = float(sys.argv[3]), int(sys.argv[4])
kw = dict(record_devices=False, keep_trace=False, keep_uart_log=False)
try:
    fly(sc, duration_s=1.0, seed=999, **kw)
except TypeError:                  # a tree from before keep_uart_log: it keeps its logs
    del kw["keep_uart_log"]
    fly(sc, duration_s=1.0, seed=999, **kw)
gc.disable()
cpu = []
for i in range(n):
    t0 = time.process_time()
    f = fly(sc, duration_s=duration, seed=i, **kw)
    cpu.append(time.process_time() - t0)
    del f
    gc.collect(0)
print(json.dumps({"cpu": cpu, "compiled": compiled.summary()}))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", required=True, metavar="LABEL=DIR")
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--scenario", default="hover")
    ap.add_argument("--json", default=None, metavar="OUT")
    args = ap.parse_args(argv)
    trees = [t.split("=", 1) for t in args.tree]
    cpu: dict[str, list[float]] = {label: [] for label, _ in trees}
    kinds: dict[str, str] = {}
    loads: list[float] = []
    for r in range(args.rounds):
        for label, path in trees:
            loads.append(os.getloadavg()[0])
            out = subprocess.run([sys.executable, "-c", CHILD, os.path.abspath(path), args.scenario,
                                  str(args.duration), str(args.flights)],
                                 capture_output=True, text=True, check=True, cwd=path)
            got = json.loads(out.stdout.strip().splitlines()[-1])
            cpu[label].extend(got["cpu"])
            kinds[label] = got["compiled"]
            med = statistics.median(got["cpu"])
            print(f"round {r + 1} {label:>12}: median {med * 1000:6.1f} ms CPU per {args.duration:g} s flight "
                  f"({args.duration / med:5.1f} sim s per CPU s), load {loads[-1]:.2f}", flush=True)
    print(f"\n{args.flights} flights x {args.rounds} rounds of {args.scenario}, {args.duration:g} s each; "
          f"load {min(loads):.2f}-{max(loads):.2f}")
    rows = {}
    for label, _ in trees:
        c = cpu[label]
        med, best = statistics.median(c), min(c)
        rows[label] = {"median_s": med, "best_s": best, "sim_s_per_cpu_s": args.duration / med,
                       "compiled": kinds[label], "cpu_s": c}
        print(f"{label:>12} ({kinds[label]} compiled): median {med * 1000:6.1f} ms, best {best * 1000:6.1f} ms "
              f"CPU per flight; {args.duration / med:5.1f} sim s per CPU s (median), {args.duration / best:5.1f} (best)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "loads": loads, "args": vars(args)}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
