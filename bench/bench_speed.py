"""Real-time factor of the whole emulation with and without the native fast paths, and against
an older revision, measured in one run on this machine (docs/speed.md).

    python bench/bench_speed.py [--repeat N] [--duration S] [--scenario NAME] [--against REV ...]

Each configuration flies the scenario (quadhil.run.fly: the Emulation alone, no files) in its
own fresh Python process, N times, the configurations interleaved so that a change in the
machine's load hits them alike; reported: the best wall time and the best CPU time of the
process (CPU time is the steadier figure on a shared machine), as real-time factors.
Configurations: "fast" (this tree, C controller and C plant when they build and check out),
"python" (this tree, QUADHIL_FASTPATH=0), and each --against REV (that git revision exported to
a temporary directory, run the same way; its own defaults).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
from quadhil.run import fly
from quadhil.scenario import load_scenario
sc = load_scenario(sys.argv[2])
dur = float(sys.argv[3])
fly(sc, duration_s=min(1.0, dur), seed=0)          # imports, library checks, caches
t0, c0 = time.perf_counter(), time.process_time()
fly(sc, duration_s=dur, seed=0)
print(json.dumps({"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0}))
"""


def run_one(tree: Path, scenario: str, duration: float, env_extra: dict[str, str]) -> dict[str, float]:
    env = dict(os.environ, **env_extra)
    res = subprocess.run([sys.executable, "-c", CHILD, str(tree), scenario, str(duration)], cwd=tree, env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--against", action="append", default=[], metavar="REV",
                    help="also run this git revision (e.g. the commit before the speed work)")
    ap.add_argument("--repo", default=str(ROOT), help="git repository the --against revisions come from")
    args = ap.parse_args()
    configs: list[tuple[str, Path, dict[str, str]]] = [("fast", ROOT, {}), ("python", ROOT, {"QUADHIL_FASTPATH": "0"})]
    tmp = tempfile.TemporaryDirectory()
    for rev in args.against:
        d = Path(tmp.name) / rev
        d.mkdir()
        archive = subprocess.run(["git", "-C", args.repo, "archive", rev], capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(d)], input=archive, check=True)
        configs.append((f"rev {rev}", d, {}))
    best: dict[str, dict[str, float]] = {name: {"wall": float("inf"), "cpu": float("inf")} for name, _, _ in configs}
    for k in range(args.repeat):
        for name, tree, env in configs:
            r = run_one(tree, args.scenario, args.duration, env)
            for key in ("wall", "cpu"):
                best[name][key] = min(best[name][key], r[key])
            print(f"  repeat {k}: {name:>14}: wall {r['wall']:.3f} s, cpu {r['cpu']:.3f} s", flush=True)
    print(f"\n{args.scenario}, {args.duration:g} s simulated, best of {args.repeat}:")
    ref = best["fast"]
    for name, _, _ in configs:
        b = best[name]
        print(f"  {name:>14}: {args.duration / b['wall']:6.1f}x real time (wall {b['wall']:.3f} s), "
              f"{args.duration / b['cpu']:6.1f}x per CPU second (cpu {b['cpu']:.3f} s); "
              f"fast is {b['cpu'] / ref['cpu']:.2f}x faster in CPU time")
    target = args.duration / 100
    print(f"  target >= 100x real time: {args.duration:g} s in < {target:.2f} s wall: "
          f"{'met' if ref['wall'] < target else 'NOT met'}")
    if hasattr(os, "getloadavg"):
        print(f"  load average at the end (2 cores shared): {os.getloadavg()[0]:.2f}")
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
