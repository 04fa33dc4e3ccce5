"""`quadhil run` as the user sees it: the whole process, from the command to the last plot, wall.

    python bench/bench_cli_run.py [--repeat N] [--tree DIR ...] [--python EXE ...] [--args "..."]

Each configuration runs `python -m quadhil run` (default scenario, every file and plot) in a
fresh process, once untimed (its bytecode written, as an installed package has it: the bench
does not pass PYTHONDONTWRITEBYTECODE on), then N times, interleaved so a change in the
machine's load hits them alike, into a fresh temporary directory; it checks that the run wrote
every file and plot. Reported per
configuration: the median and best wall time of the whole process, the user+system CPU time of
it and its children (the plot workers), the flight's own wall time (summary.json run.wall_s),
and the real-time factor the user sees (60 s / wall), with the load average before and after.
--tree DIR runs DIR's source (e.g. a compiled copy from tools/build_inplace.py); --python EXE
runs the package installed for that interpreter (e.g. a venv's bin/python after `pip install .`);
the default is this checkout (pure Python). The target (docs/speed.md): at most 1.5 s wall, compiled.

--phases then runs each configuration once more, in a fresh process, with timers (wall and CPU)
on where a run's time goes: the bare interpreter, the imports, setting up and flying (of which
the journal's appends), the writing of the files (of which the capture and flight.csv), the wait
for the plot drawers; then, in that process, what the two drawers share between them: the
matplotlib import and the warm-up figure, the five plots' frames (both made while the flight
runs) and each plot drawn into its frame and saved (a tree from before the frames: each
plot whole). --view N then times `quadhil view` of a
default run's directory N times (the whole process and its frame drawers, wall and CPU; the
target: at most 6 s wall).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILES = ("flight.csv", "capture.qcap", "trace.csv", "summary.json", "scenario.toml", "effects.toml",
         "roll.png", "pitch.png", "yaw.png", "height.png", "motors.png")


def _interpreter(conf: tuple[str, str]) -> tuple[str, dict[str, str]]:
    """The interpreter and environment that run a configuration's quadhil."""
    kind, where = conf
    env = dict(os.environ)
    env.pop("QUADHIL_PURE", None)
    env.pop("PYTHONPATH", None)
    # an installed quadhil has its bytecode (pip compiles it): without it every run compiles
    # the package's sources again (~0.1 s of the imports and ~0.1 s of the set-up here)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if kind == "tree":
        env["PYTHONPATH"] = where
    return (where if kind == "python" else sys.executable), env


def _adopt_orphans() -> None:
    """Make this process the reaper of its descendants' orphans (Linux PR_SET_CHILD_SUBREAPER): a
    run's main process ends without waiting for its plot drawers' exit, so they are reparented
    here, and _reap() waits for them, which puts their CPU time into RUSAGE_CHILDREN."""
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0)      # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        pass


def _reap() -> None:
    """Wait for every descendant left (the drawers of a run whose main process has ended)."""
    while True:
        try:
            os.waitpid(-1, 0)
        except ChildProcessError:
            return


def _measured(argv: list[str], cwd: str, env: dict, what: str) -> tuple[subprocess.CompletedProcess, float, float]:
    """Run argv to its end and every process it leaves behind (_reap): the result, the wall time
    to the main process's exit (what the user waits for), and the CPU of all of them. Exits with
    a line naming `what` if the command fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    _reap()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"bench_cli_run: {what} failed: {r.stderr.strip()[-300:]}")
    return r, wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def one(conf: tuple[str, str], args: list[str]) -> dict:
    where = conf[1]
    exe, env = _interpreter(conf)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        _, wall, cpu = _measured([exe, "-m", "quadhil", "run", *args, "--quiet", "--out", str(out)], tmp, env,
                                 f"quadhil run ({where})")
        missing = [f for f in FILES if not (out / f).is_file()]
        if missing:
            raise SystemExit(f"bench_cli_run: {where}: the run did not write {missing}")
        summary = json.loads((out / "summary.json").read_text())
        return {"wall": wall, "cpu": cpu, "flight_wall": summary["run"]["wall_s"],
                "compiled": summary["run"]["compiled"], "duration": summary["run"]["duration_s"]}


PLOTS = ("roll", "pitch", "yaw", "height", "motors")


def _child_phases(out: str) -> None:
    """In a fresh process (the tree on PYTHONPATH): one `quadhil run` with timers, then each plot
    alone; prints one JSON line {phase: [wall_s, cpu_s]}."""
    def now() -> tuple[float, float]:
        return time.perf_counter(), time.process_time()

    res: dict[str, list[float]] = {}

    def add(label: str, t0: tuple[float, float]) -> None:
        w, c = now()
        prev = res.get(label, [0.0, 0.0])
        res[label] = [prev[0] + w - t0[0], prev[1] + c - t0[1]]

    def timed(owner, name: str, label: str) -> None:
        f = getattr(owner, name, None)
        if f is None:              # a tree from before that function: not timed
            return

        def wrapper(*a, **k):
            t0 = now()
            try:
                return f(*a, **k)
            finally:
                add(label, t0)
        setattr(owner, name, wrapper)

    t0 = now()
    import quadhil.cli
    import quadhil.run as run
    from quadhil.journal import RunJournal
    from quadhil.plot_workers import PlotWorkers
    import quadbase.tables as tables
    add("imports (quadhil.cli, quadhil.run)", t0)
    timed(run, "fly", "setting up and flying")
    timed(RunJournal, "step", "  of which the journal's appends")
    timed(run, "write_run", "writing the files (with the plots' wait)")
    timed(run, "write_capture", "  of which capture.qcap")
    timed(RunJournal, "finish_flight_csv", "  of which flight.csv")
    timed(PlotWorkers, "wait", "  of which waiting for the plot drawers")
    t0 = now()
    rc = quadhil.cli.main(["run", "--quiet", "--out", out])
    add("quadhil run in all (from cli.main)", t0)
    if rc != 0:
        raise SystemExit(f"bench_cli_run: quadhil run exited {rc}")
    import numpy as np
    t0 = now()
    import matplotlib

    matplotlib.use("Agg")
    import quadhil.plots as plots
    add("plots alone: importing matplotlib", t0)
    from quadhil.scenario import load_scenario

    tab = tables.read_flight_csv(Path(out) / "flight.csv")
    cols = {k: np.asarray(v) for k, v in tab.items()}
    sc = load_scenario("default")
    t0 = now()
    plots.warm_up()
    add("plots alone: the warm-up figure", t0)
    for name in PLOTS:
        if hasattr(plots, "plot_frame"):
            t0 = now()
            frame = plots.plot_frame(name, sc, cols)
            plots.ready_ticks(frame)
            add("plots alone: the five frames (made while the flight runs)", t0)
            t0 = now()
            plots.write_plot(cols, sc, name, out, frame)
        else:                      # a tree from before the frames: each plot whole
            t0 = now()
            plots.write_plot(cols, sc, name, out)
        add(f"plots alone: {name}.png", t0)
    print(json.dumps(res))


def _child_timeline(log: str, t_launch: float) -> None:
    """In a fresh process started at monotonic time t_launch: `quadhil run` as `python -m
    quadhil run` makes it, with a stamp (monotonic time, this process's CPU) at each event of
    the main process and of the two drawers it forks, appended as JSON lines to `log`."""
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def stamp(event: str) -> None:
        os.write(fd, (json.dumps([os.getpid(), time.monotonic() - t_launch, time.process_time(), event])
                      + "\n").encode())

    import atexit

    stamp("interpreter up (this script's first line)")
    atexit.register(stamp, "last atexit handler done (interpreter teardown next)")   # runs last
    import quadhil.cli
    import quadhil.run as run
    import quadhil.plot_workers as pw
    from quadhil.journal import RunJournal

    stamp("imported quadhil.cli, quadhil.run")

    def around(owner, name: str, before: str | None, after: str | None) -> None:
        f = getattr(owner, name, None)
        if f is None:
            return

        def wrapper(*a, **k):
            if before:
                stamp(before)
            try:
                return f(*a, **k)
            finally:
                if after:
                    stamp(after)
        setattr(owner, name, wrapper)

    def serve(*a, **k):
        stamp("drawer server forked")
        import quadhil.plots as plots

        stamp("drawer server: matplotlib and quadhil.plots imported")
        around(plots, "warm_up", None, "drawer server: warm-up figure done")
        return serve0(*a, **k)

    def second(*a, **k):
        stamp("second drawer forked")
        return second0(*a, **k)

    def frames(names, prepare):
        out = frames0(names, prepare)
        stamp(f"frames made: {', '.join(names)}")
        return out

    def draw(columns, scenario, names, out_dir, frames=None):
        stamp(f"columns received, drawing {', '.join(names)}")
        sys.modules["quadhil.plots"].write_plot = _named_plot_stamp(stamp)
        return draw0(columns, scenario, names, out_dir, frames)

    serve0, second0, frames0, draw0 = pw._serve, pw._second_drawer, pw._frames, pw._draw
    pw._serve, pw._second_drawer, pw._frames, pw._draw = serve, second, frames, draw
    exit0 = os._exit

    def os_exit(code):
        stamp("os._exit")
        exit0(code)
    os._exit = os_exit
    around(pw.PlotWorkers, "__init__", "starting the drawer server", "drawer server started")
    around(run, "make_emulation", "making the emulation", "emulation made")
    around(RunJournal, "__init__", None, "journal open; the flight starts")
    around(run, "collect_flight", "flight done; collecting it", "flight collected")
    around(run, "write_run", None, "write_run done (plots waited for)")
    around(pw.PlotWorkers, "submit", "columns to the drawers", "columns sent")
    around(RunJournal, "finish_flight_csv", None, "flight.csv written")
    around(run, "write_capture", None, "capture.qcap written")
    around(pw.PlotWorkers, "wait", "files written; waiting for the drawers", "the drawers are done")
    around(pw.PlotWorkers, "close", None, "drawers closed")
    sys.argv = ["quadhil", "run", "--quiet", "--out", str(Path(log).with_suffix(".run"))]
    around(quadhil.cli, "main", None, "cli.main returned")
    if hasattr(quadhil.cli, "entry"):          # as python -m quadhil ends
        quadhil.cli.entry()
    sys.exit(quadhil.cli.main())


def _named_plot_stamp(stamp):
    import quadhil.plots as plots

    write = getattr(plots, "_timeline_write_plot", plots.write_plot)
    plots._timeline_write_plot = write

    def wrapper(flight, scenario, name, out_dir, frame=None):
        try:
            return write(flight, scenario, name, out_dir, frame)
        finally:
            stamp(f"{name}.png written")
    return wrapper


def timeline(conf: tuple[str, str]) -> None:
    """One run with the events of each process on one clock (from the launch): where the
    critical path goes."""
    where = conf[1]
    exe, env = _interpreter(conf)
    with tempfile.TemporaryDirectory() as tmp:
        log = str(Path(tmp) / "timeline.jsonl")
        t0 = time.monotonic()            # the child's stamps are from here (its end: _measured's wall, us later)
        _, end, all_cpu = _measured([exe, str(Path(__file__).resolve()), "--child-timeline", log, repr(t0)], tmp, env,
                                    f"the timeline run ({where})")
        events = [json.loads(line) for line in Path(log).read_text().splitlines()]
    names: dict[int, str] = {}
    for pid, _, _, ev in events:
        if pid not in names:
            names[pid] = ("main" if not names else "drawer 1" if ev.startswith("drawer server")
                          else "drawer 2")
    print(f"{where}: one run's timeline (s from the launch; CPU s of that process; load "
          f"{os.getloadavg()[0]:.2f})")
    for pid, t, cpu, ev in sorted(events, key=lambda e: e[1]):
        print(f"  {t:7.3f}  {names[pid]:<9} {cpu:6.3f} CPU  {ev}")
    print(f"  {end:7.3f}  main                  the process has exited (seen by its parent)")
    last = {pid: c for pid, _, c, _ in events}
    print(f"  CPU of the three processes {all_cpu:.3f} s, of which before their first stamp or after their "
          f"last (start-up, the exits) {all_cpu - sum(last.values()):.3f} s")


def phases(conf: tuple[str, str]) -> None:
    where = conf[1]
    exe, env = _interpreter(conf)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([exe, "-c", "pass"], env=env, check=True)
    bare = [time.perf_counter() - t0]
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    bare.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run([exe, str(Path(__file__).resolve()), "--child-phases", str(Path(tmp) / "run")],
                           cwd=tmp, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"bench_cli_run: the phases run failed ({where}): {r.stderr.strip()[-300:]}")
    child = json.loads(r.stdout.strip().splitlines()[-1])
    print(f"{where}: where the time goes (wall s, CPU s of the main process; load {os.getloadavg()[0]:.2f})")
    print(f"  {'the bare interpreter (python -c pass, its own process)':<58} {bare[0]:7.3f} wall {bare[1]:7.3f} CPU")
    order = ["imports (quadhil.cli, quadhil.run)", "setting up and flying", "  of which the journal's appends",
             "writing the files (with the plots' wait)", "  of which capture.qcap", "  of which flight.csv",
             "  of which waiting for the plot drawers", "quadhil run in all (from cli.main)",
             "plots alone: importing matplotlib", "plots alone: the warm-up figure",
             "plots alone: the five frames (made while the flight runs)"] + [
                 f"plots alone: {n}.png" for n in PLOTS]
    for label in order + [k for k in child if k not in order]:
        if label in child:
            w, c = child[label]
            print(f"  {label:<58} {w:7.3f} wall {c:7.3f} CPU")


def view_bench(conf: tuple[str, str], repeat: int) -> None:
    """`quadhil view` of the default run's directory, `repeat` times: wall and CPU (the process
    and its frame drawers) of each, the GIF's frame count and the progress line (on stderr, a
    pipe here: a line every 10 %, after the first second) checked."""
    where = conf[1]
    exe, env = _interpreter(conf)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        subprocess.run([exe, "-m", "quadhil", "run", "--quiet", "--no-plots", "--out", str(out)],
                       cwd=tmp, env=env, check=True, capture_output=True)
        walls, cpus, load0 = [], [], os.getloadavg()[0]
        for _ in range(repeat):
            (out / "view.gif").unlink(missing_ok=True)
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            r = subprocess.run([exe, "-m", "quadhil", "view", str(out)], cwd=tmp, env=env,
                               capture_output=True, text=True)
            walls.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
            if r.returncode != 0 or not (out / "view.png").is_file():
                raise SystemExit(f"bench_cli_run: quadhil view failed ({where}): {r.stderr.strip()[-300:]}")
            progress = [ln for ln in r.stderr.splitlines() if ln.startswith("view: ")]
            if walls[-1] > 2.0 and not (progress and "(100 %" in progress[-1]):
                raise SystemExit(f"bench_cli_run: quadhil view showed no progress line ({where})")
        from PIL import Image

        frames = Image.open(out / "view.gif").n_frames
    med = statistics.median(walls)
    print(f"{where}: quadhil view ({frames} frames), {repeat} runs, load {load0:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after: median {med:.2f} s wall, best {min(walls):.2f} s; CPU median "
          f"{statistics.median(cpus):.2f} s; {'within' if med <= 6.0 else 'over'} the 6 s target")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--tree", action="append", default=[], help="a source tree to run (repeatable)")
    ap.add_argument("--python", action="append", default=[], help="an interpreter whose installed quadhil to run")
    ap.add_argument("--args", default="", help="more arguments for quadhil run")
    ap.add_argument("--phases", action="store_true", help="then where the time goes, per configuration")
    ap.add_argument("--view", type=int, default=0, metavar="N",
                    help="then `quadhil view` of a default run N times, per configuration")
    ap.add_argument("--timeline", action="store_true",
                    help="then one run per configuration with every process's events on one clock")
    ap.add_argument("--child-phases", help=argparse.SUPPRESS)
    ap.add_argument("--child-timeline", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child_phases:
        _child_phases(a.child_phases)
        return 0
    if a.child_timeline:
        _child_timeline(a.child_timeline[0], float(a.child_timeline[1]))
        return 0
    _adopt_orphans()
    trees = [("tree", str(Path(t).resolve())) for t in a.tree] + [("python", p) for p in a.python]
    trees = trees or [("tree", str(ROOT))]
    extra = a.args.split()
    load0 = os.getloadavg()
    res: dict[tuple[str, str], list[dict]] = {t: [] for t in trees}
    for t in trees:            # untimed: each tree's bytecode written, the page cache warm
        one(t, extra)
    for _ in range(a.repeat):
        for t in trees:
            res[t].append(one(t, extra))
    load1 = os.getloadavg()
    print(f"load average {load0[0]:.2f} before, {load1[0]:.2f} after; {a.repeat} runs each, interleaved")
    for t, rs in res.items() if a.repeat else ():
        walls = [r["wall"] for r in rs]
        dur = rs[0]["duration"]
        med = statistics.median(walls)
        print(f"{t[1]} ({rs[0]['compiled']} compiled): whole process median {med:.3f} s wall "
              f"({dur / med:.0f}x real time), best {min(walls):.3f} s; CPU median "
              f"{statistics.median(r['cpu'] for r in rs):.3f} s; the flight median "
              f"{statistics.median(r['flight_wall'] for r in rs):.3f} s; "
              f"{'within' if med <= 1.5 else 'over'} the 1.5 s target")
    if a.phases:
        for t in trees:
            phases(t)
    for t in trees if a.timeline else ():
        timeline(t)
    for t in trees if a.view else ():
        view_bench(t, a.view)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
