"""The run's PNG plots drawn in worker processes, beside the main process writing the other files.

Drawing the five plots is most of a run's wall time (docs/speed.md). One worker is forked before
the flight and imports matplotlib while the main process flies (the import is ~0.4 s of CPU:
paid once, on the other core), then, while the flight still runs, draws a throwaway figure
(quadhil.plots.warm_up: fonts, text metrics, the PNG encoder loaded once for both drawers),
forks the second drawer, which shares the imported modules, and each makes the frames of its
share of the plots (quadhil.plots.plot_frame: figures, panels, labels, titles, ticks; about a
fifth of a plot's cost). After the flight both get the flight's columns (pickled once by the main
process, passed on as bytes) and draw them into their frames while the main process writes
flight.csv, the capture, the trace and the summary. A drawer collects no garbage: what it
allocates is its imports and figures, and it exits when they are written.
On a single core, or where processes cannot be forked, the plots are drawn in the main process.
The pictures are the same either way: each is quadhil.plots.write_plot of the same columns
(tests/quadhil/test_plots_layout.py compares them pixel for pixel).

This module does not import matplotlib: the main process never pays for it.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import pickle
import signal
import sys
import traceback
from pathlib import Path
from typing import Any, Collection, Mapping

PLOT_NAMES = ("roll", "pitch", "yaw", "height", "motors")   # each writes <name>.png (quadhil.plots)
# the two drawers' shares, about equal in drawing time (motors has six panels)
SHARES = (("motors", "roll"), ("pitch", "yaw", "height"))


def _draw(columns: Mapping[str, Any], scenario: Any, names, out_dir: str, frames: dict | None = None) -> None:
    from quadhil.plots import frame_key, write_plot

    for name in names:
        frame = (frames or {}).pop(frame_key(name, scenario, columns), None)
        write_plot(columns, scenario, name, out_dir, frame)


def _frames(names, prepare: tuple | None) -> dict:
    """The frames of plots `names` for prepare = (scenario, column names), by frame_key."""
    if prepare is None:
        return {}
    from quadhil.plots import frame_key, plot_frame, ready_ticks

    scenario, columns = prepare
    out = {}
    for name in names:
        fig = plot_frame(name, scenario, columns)
        ready_ticks(fig)
        out[frame_key(name, scenario, columns)] = fig
    return out


_child = 0   # in the server: the second drawer's pid while it runs


def _stop(signum, frame) -> None:
    """SIGTERM from the main process (an interrupted run): stop both drawers now."""
    if _child:
        os.kill(_child, signal.SIGKILL)
    os._exit(1)


def _second_drawer(conn, prepare: tuple | None) -> None:
    """The forked drawer: its share's frames, then the job the server passes on; says how it
    went (b"" done, else why not) before it exits, so that the server need not wait for the exit
    (the kernel's freeing a drawer's memory: tens of ms)."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    code, why = 0, b""
    try:
        frames = _frames(SHARES[1], prepare)
        job = conn.recv_bytes()
        if job:
            columns, scenario, out_dir = pickle.loads(job)
            _draw(columns, scenario, SHARES[1], out_dir, frames)
    except EOFError:                               # the server is gone: nothing to draw
        code = 1
    except BaseException:
        traceback.print_exc()
        code, why = 1, b"failed"
    try:
        conn.send_bytes(why)
    except OSError:                                # the server is gone
        pass
    _release_output()
    os._exit(code)


def _release_output() -> None:
    """A drawer that has answered lets go of the run's stdout and stderr (inherited): a reader of
    them (a pipe, a `quadhil run | tee`) sees their end when the main process ends, not when the
    kernel has also freed the drawers' memory."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)
    os.close(null)


def _serve(conn, prepare: tuple | None) -> None:
    global _child
    # no garbage collector in the drawers: what they allocate is their imports and figures, which
    # live until they exit (os._exit: no collection at the end either); the collections were a
    # tenth of the import's, the warm-up's and the frames' CPU
    gc.disable()
    # Ctrl-C goes to the whole process group: the main process cleans up and stops the drawers
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop)
    try:
        import quadhil.plots  # (matplotlib, imported while the flight runs)

        if not conn.poll():                        # the flight still runs: load fonts and caches
            quadhil.plots.warm_up()
        mine, theirs = multiprocessing.Pipe()
        pid = os.fork()
        if pid == 0:                               # the second drawer: the same imports, no cost
            mine.close()
            _second_drawer(theirs, prepare)
        theirs.close()
        _child = pid
        frames = _frames(SHARES[0], prepare)
        job = conn.recv_bytes()
        mine.send_bytes(job)                       # b"": no plots after all, the drawer exits
        if not job:
            os.waitpid(pid, 0)
            return
        columns, scenario, out_dir = pickle.loads(job)
        _draw(columns, scenario, SHARES[0], out_dir, frames)
        try:
            failed = mine.recv_bytes() != b""
        except EOFError:                           # it died before it could say
            failed = True
        conn.send("the second plot drawer failed (its traceback is above)" if failed else None)
        _release_output()
        os.waitpid(pid, 0)
        _child = 0
    except EOFError:                               # the main process is gone
        pass
    except BaseException as exc:
        conn.send(f"{type(exc).__name__}: {exc}")


class PlotWorkers:
    """Start with PlotWorkers(); submit(...) after the flight; wait() for the paths; close().

    scenario and columns (the names of the flight's columns, e.g. quadhil.run.FIRST_COLUMNS):
    what the flight will be, so the drawers make its plots' frames while it flies; a flight that
    turns out otherwise (frame_key) has its frames made after it."""

    def __init__(self, workers: int | None = None, *, scenario: Any = None, columns: Collection[str] = ()):
        n = min(os.cpu_count() or 1, 2) if workers is None else workers
        self.proc = None
        self.conn = None
        self._inline: tuple | None = None
        self._out: Path | None = None
        self._answered = False                     # the drawers said their plots are written
        if n >= 2 and "fork" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("fork")
            self.conn, child = ctx.Pipe()
            prepare = (scenario, frozenset(columns)) if columns else None
            self.proc = ctx.Process(target=_serve, args=(child, prepare), daemon=True)
            self.proc.start()

    def submit(self, columns: Mapping[str, Any], scenario: Any, out_dir: str | Path) -> None:
        self._out = Path(out_dir)
        if self.proc is None:
            self._inline = (columns, scenario, str(out_dir))
        else:
            self.conn.send_bytes(pickle.dumps((dict(columns), scenario, str(out_dir)), pickle.HIGHEST_PROTOCOL))

    def wait(self) -> list[Path]:
        if self._out is None:
            return []
        if self.proc is None:
            _draw(*self._inline[:2], PLOT_NAMES, self._inline[2])
        else:
            why = self.conn.recv()
            if why is not None:
                raise RuntimeError(f"drawing the plots: {why}")
            self._answered = True
        return [self._out / f"{name}.png" for name in PLOT_NAMES]

    def close(self, *, cancel: bool = False) -> None:
        """Stop the worker: after wait(), or with cancel=True at once (an interrupted run). After
        the drawers have answered, their exit is not waited for (multiprocessing reaps the
        server later, or at this process's exit)."""
        if self.proc is None:
            return
        if cancel:
            self.proc.terminate()
        elif self._out is None and self.proc.is_alive():
            self.conn.send_bytes(b"")              # no plots after all: the drawers return
        self.proc.join(0 if self._answered and not cancel else None)
        self.conn.close()
        self.proc = None
