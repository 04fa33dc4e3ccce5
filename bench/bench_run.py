"""Real-time factor of the whole emulation (MCU model, devices, plant), pure Python against the
mypyc-compiled build, and where the time goes in each.

    python bench/bench_run.py [SCENARIO] [--repeat N] [--duration S] [--top K]
                              [--compiled-tree DIR] [--pure-tree DIR] [--tree LABEL=DIR ...]
                              [--profile-duration S] [--no-profile] [--perf-data FILE] [--json OUT]

Two trees fly SCENARIO (default: the default scenario, 60 s): quadhil.run.make_emulation, then
Emulation.run timed alone (no files, no plots), each run in a fresh Python process after a 1 s
warm-up flight with quadhil.run.fly (imports, the C libraries' checks), the trees interleaved N
times so that a change in the machine's load hits them alike:
- "pure": this checkout's source tree (it never holds compiled modules: plain Python);
- "compiled": the installed package (`pip install .`) when it is a fresh copy of this checkout
  with every module of quadhil/compiled.py compiled, else this working tree built by
  tools/build_inplace.py into a temporary folder (or --compiled-tree DIR, built already).
Reported: best and median time inside Emulation.run (target >= 100x real
time, a 60 s flight in < 0.6 s), wall and CPU time of that call, real-time factors, the
compiled/pure ratio, the 1-minute load average at each run (2 cores shared: wall ~ CPU only at
load < 2). Then where the time goes: cProfile own time for the pure tree; for the compiled tree
`perf record` of the flight alone, own time by function (mypyc's CPyDef_ names mapped back to
module.Class.method), grouped into the compiled modules, the mypyc runtime, the CPython runtime
(interpreted code, object allocation, dict and attribute lookups) and the rest. All figures are
measured in this one run on this machine.
"""

from __future__ import annotations

import argparse
import io
import json
import pstats
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import perf_profile  # noqa: E402  (bench/perf_profile.py: the perf record and its report)

CHILD = r"""
import json, os, sys, time
tree, scenario, dur, mode, out = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4], sys.argv[5]
if tree:
    sys.path.insert(0, tree)
import quadhil
from quadhil import compiled
from quadhil.run import fly, make_emulation
from quadhil.scenario import load_scenario
sc = load_scenario(scenario)
fly(sc, duration_s=min(1.0, dur), seed=0)          # imports, C library checks, caches
emu = make_emulation(sc, seed=0)                   # as quadhil.run.fly does, timing the run alone
prof = None
if mode == "perf":
    print("READY", flush=True)
    sys.stdin.readline()
elif mode == "cprofile":
    import cProfile
    prof = cProfile.Profile()
    prof.enable()
load = os.getloadavg()[0]
t0, c0 = time.perf_counter(), time.process_time()
emu.run(dur)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
if prof is not None:
    prof.disable()
    prof.dump_stats(out)
print(json.dumps({"emu": wall, "cpu": cpu, "load": max(load, os.getloadavg()[0]),
                  "compiled": compiled.summary(), "quadhil": quadhil.__file__}), flush=True)
if mode == "perf":
    sys.stdin.readline()                           # perf stops before the exit's teardown and GC
"""


class Tree:
    """How to start a Python that imports one tree: argv prefix, cwd, the path to insert."""

    def __init__(self, name: str, label: str, path: Path | None, isolated: bool) -> None:
        self.name, self.label, self.path, self.isolated = name, label, path, isolated

    def argv(self, *args: str) -> tuple[list[str], str]:
        cwd = str(self.path) if self.path else tempfile.gettempdir()
        flags = ["-I"] if self.isolated else []
        return [sys.executable, *flags, "-c", CHILD, str(self.path or ""), *args], cwd


def run_child(tree: Tree, scenario: str, duration: float, mode: str = "time", out: str = "-") -> dict[str, Any]:
    argv, cwd = tree.argv(scenario, str(duration), mode, out)
    res = subprocess.run(argv, cwd=cwd, capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"bench_run: the {tree.name} run failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def compiled_tree(args: argparse.Namespace, tmp: Path) -> Tree:
    """The installed package if it is this checkout, compiled; else a fresh in-place build."""
    if args.compiled_tree:
        d = Path(args.compiled_tree).resolve()
        return Tree("compiled", f"compiled ({d})", d, False)
    why = "cannot check the installed package"
    try:
        from tests.quadhil import test_compiled_build as tcb

        info = tcb.probe_installed()
        if "missing" in info:
            why = "quadhil is not installed"
        elif info["unimportable"]:
            why = f"the installed quadhil is older than this checkout ({next(iter(info['unimportable']))} missing)"
        elif tcb.is_source_tree(info):
            why = "the installed quadhil is this source tree (editable)"
        elif tcb.not_compiled(info) or tcb.unlisted_extensions(info):
            why = f"the installed quadhil is not compiled as quadhil/compiled.py says ({tcb.not_compiled(info)[:2]}...)"
        elif tcb.stale_files(info):
            stale = tcb.stale_files(info)
            why = f"the installed quadhil is not this checkout ({len(stale)} files differ, e.g. {stale[0]})"
        else:
            return Tree("compiled", f"compiled (installed: {Path(info['roots']['quadhil']).parent})", None, True)
    except Exception as e:                     # no pytest, a broken install: build instead
        why = f"cannot check the installed package ({type(e).__name__}: {e})"
    dest = tmp / "compiled"
    print(f"{why}: building this working tree into {dest} (tools/build_inplace.py) ...", flush=True)
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "build_inplace.py"), str(dest)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"bench_run: the build failed:\n{r.stdout[-2000:]}{r.stderr[-3000:]}")
    print("  " + r.stdout.strip().splitlines()[-1], flush=True)
    return Tree("compiled", "compiled (this working tree, built in place into a temporary folder)", dest, False)


def stats(xs: list[float]) -> tuple[float, float]:
    return min(xs), statistics.median(xs)


# ---- where the time goes: the pure tree under cProfile -----------------------------------------

def cprofile_report(tree: Tree, scenario: str, duration: float, top: int, tmp: Path) -> None:
    out = tmp / "pure.prof"
    r = run_child(tree, scenario, duration, "cprofile", str(out))
    buf = io.StringIO()
    st = pstats.Stats(str(out), stream=buf).strip_dirs().sort_stats("tottime")
    st.print_stats(top)
    text = buf.getvalue()
    print(f"\n--- pure: top {top} by own time, cProfile of a {duration:g} s Emulation.run "
          f"({r['emu']:.2f} s inside Emulation.run under the profiler, which slows Python calls ~2x) ---")
    print(text[text.find("   ncalls"):].rstrip())


# ---- where the time goes: the compiled tree under perf ------------------------------------------

def perf_report(tree: Tree, scenario: str, duration: float, top: int, tmp: Path, keep: str | None = None) -> None:
    data = Path(keep) if keep else tmp / "perf.data"
    argv, cwd = tree.argv(scenario, str(duration), "perf", "-")
    r = perf_profile.record(argv, cwd, data)
    if isinstance(r, str):
        print(f"\n--- compiled: no perf profile: {r} ---")
        return
    perf_profile.report(data, f"compiled: where the time goes, perf record -F 4000 of a {duration:g} s flight "
                              f"({r['emu']:.2f} s inside Emulation.run)", top)

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="default")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved runs per tree (default 3)")
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--compiled-tree", default=None, metavar="DIR",
                    help="a tree built by tools/build_inplace.py already (default: installed, else build)")
    ap.add_argument("--pure-tree", default=None, metavar="DIR",
                    help="a source-only tree for the pure runs (e.g. a git archive export; default: this checkout)")
    ap.add_argument("--tree", action="append", default=[], metavar="LABEL=DIR",
                    help="also fly this tree (built or not: e.g. an older revision), interleaved with the others")
    ap.add_argument("--profile-duration", type=float, default=20.0, help="simulated seconds profiled (default 20)")
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--perf-data", default=None, metavar="FILE", help="keep the compiled flight's perf.data here")
    ap.add_argument("--json", default=None, metavar="OUT", help="also write the runs and figures as JSON")
    args = ap.parse_args()

    from quadhil.scenario import load_scenario

    dur = args.duration or load_scenario(args.scenario).duration_s
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        pdir = Path(args.pure_tree).resolve() if args.pure_tree else ROOT
        pure = Tree("pure", f"pure (source tree {pdir})", pdir, False)
        comp = compiled_tree(args, tmp)
        extra = []
        for spec in args.tree:
            label, _, d = spec.partition("=")
            extra.append(Tree(label, f"{label} ({Path(d).resolve()})", Path(d).resolve(), False))
        trees = [pure, comp, *extra]
        runs: dict[str, list[dict[str, Any]]] = {t.name: [] for t in trees}
        for k in range(args.repeat):
            for tree in trees:
                r = run_child(tree, args.scenario, dur)
                runs[tree.name].append(r)
                print(f"  run {k}: {tree.name:>8}: inside Emulation.run {r['emu']:.3f} s wall ({dur / r['emu']:.1f}x), "
                      f"{r['cpu']:.3f} s CPU ({dur / r['cpu']:.1f}x), load {r['load']:.2f}, "
                      f"compiled modules: {r['compiled']}", flush=True)
        if runs["pure"][0]["compiled"] != "none":
            print(f"WARNING: the pure tree ran {runs['pure'][0]['compiled']} modules compiled (a .so in the source tree?)")
        if runs["compiled"][0]["compiled"] != "all":
            print(f"WARNING: the compiled tree ran only {runs['compiled'][0]['compiled']} modules compiled")

        loads = [r["load"] for rs in runs.values() for r in rs]
        print(f"\n{args.scenario}, {dur:g} s simulated, {args.repeat} interleaved runs per tree, each in a fresh "
              f"process; load average {min(loads):.2f}..{max(loads):.2f} (2 cores)")
        fig: dict[str, Any] = {"scenario": args.scenario, "duration_s": dur, "repeat": args.repeat,
                               "load": [min(loads), max(loads)], "trees": {}}
        for tree in trees:
            rs = runs[tree.name]
            eb, em = stats([r["emu"] for r in rs])
            cb, cm = stats([r["cpu"] for r in rs])
            fig["trees"][tree.name] = {"label": tree.label, "emu_best": eb, "emu_median": em,
                                       "cpu_best": cb, "cpu_median": cm, "runs": rs}
            print(f"  {tree.label}")
            print(f"    inside Emulation.run: wall best {eb:.3f} s ({dur / eb:.1f}x real time), median {em:.3f} s "
                  f"({dur / em:.1f}x); CPU best {cb:.3f} s ({dur / cb:.1f}x per CPU second), median {cm:.3f} s "
                  f"({dur / cm:.1f}x); compiled modules: {rs[0]['compiled']}")
        p, c = fig["trees"]["pure"], fig["trees"]["compiled"]
        print(f"  compiled/pure: {p['emu_median'] / c['emu_median']:.2f}x faster (medians), "
              f"{p['emu_best'] / c['emu_best']:.2f}x (best), {p['cpu_median'] / c['cpu_median']:.2f}x in CPU time (medians)")
        for tree in extra:
            x = fig["trees"][tree.name]
            print(f"  {tree.name} against pure: {p['emu_median'] / x['emu_median']:.2f}x faster (medians), "
                  f"{p['cpu_median'] / x['cpu_median']:.2f}x in CPU time (medians); compiled against {tree.name}: "
                  f"{x['emu_median'] / c['emu_median']:.2f}x faster (medians), "
                  f"{x['cpu_median'] / c['cpu_median']:.2f}x in CPU time (medians)")
        target = dur / 100
        met = c["emu_median"] < target
        print(f"  target >= 100x real time ({dur:g} s in < {target:.2f} s inside Emulation.run): "
              f"{'met' if met else 'NOT met'} by the compiled median wall time ({c['emu_median']:.3f} s = "
              f"{dur / c['emu_median']:.1f}x; best {dur / c['emu_best']:.1f}x)"
              + ("" if met else f", {c['emu_median'] / target:.2f}x too slow"))
        print(f"  per CPU second (what the wall time would be on idle cores): {c['cpu_median']:.3f} s median = "
              f"{dur / c['cpu_median']:.1f}x: {'met' if c['cpu_median'] < target else 'NOT met'}"
              + ("" if max(loads) < 2 else f" (the load was {max(loads):.1f}: the wall time measures the neighbours too)"))
        fig["target_met"] = met
        if args.json:
            Path(args.json).write_text(json.dumps(fig, indent=1) + "\n")

        if not args.no_profile:
            pdur = min(args.profile_duration, dur)
            cprofile_report(pure, args.scenario, pdur, args.top, tmp)
            perf_report(comp, args.scenario, pdur, args.top, tmp, args.perf_data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
