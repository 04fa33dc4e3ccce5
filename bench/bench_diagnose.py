"""Benchmark `quadhil diagnose` (issue 7: a 60 s flight diagnosed in under 60 s), by hand:

    python bench/bench_diagnose.py [--cases N]

Flies one 60 s hidden flight per cause with the test generator (tests/quadhil/hidden_cases.py),
times the whole diagnosis of each CSV (read, lanes, fits, residual tests; no plots) and prints
the ratio diagnosis time / flight time measured in this run. With --cases N it also diagnoses N
hidden 30 s cases per cause and prints the accuracy table of the acceptance criteria.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadhil.diagnose.cli import run  # noqa: E402
from quadhil.diagnose.report import to_json  # noqa: E402
from tests.quadhil import hidden_cases as H  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=0, help="also score N hidden 30 s cases per cause")
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        specs = [(900 + i, c) for i, c in enumerate(H.FLIGHT_CAUSES)]
        t0 = time.perf_counter()
        cases = H.fly_flight_cases(specs, Path(d), seconds=args.seconds)
        gen = time.perf_counter() - t0
        print(f"generated {len(cases)} flights of {args.seconds:g} s in {gen:.1f} s (batched plant)")
        worst = 0.0
        for c in cases:
            t0 = time.perf_counter()
            doc = to_json(run(c.path), None)
            dt = time.perf_counter() - t0
            worst = max(worst, dt)
            print(f"  {c.cause:20s} -> {doc['cause']:20s} gain {doc['gain']:.3f}  diagnosis {dt:5.2f} s  "
                  f"ratio {dt / args.seconds:.3f}")
        print(f"slowest diagnosis of a {args.seconds:g} s flight: {worst:.2f} s, ratio diagnosis/flight = "
              f"{worst / args.seconds:.3f} (requirement < 1)")
        if args.cases:
            specs = H.flight_specs(args.cases, seed0=2000)
            cases = H.fly_flight_cases(specs, Path(d), seconds=30.0)
            docs = [to_json(run(c.path), None) for c in cases]
            print(json.dumps(H.summarise(cases, docs), indent=1, default=str))
            bcases = [H.bench_case(4000 + s, cause, Path(d)) for s in range(args.cases * 2) for cause in H.BENCH_CAUSES]
            bdocs = [to_json(run(c.path), None) for c in bcases]
            print(json.dumps(H.summarise(bcases, bdocs), indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
