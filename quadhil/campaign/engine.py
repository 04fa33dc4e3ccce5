"""The Dask execution of a campaign's tasks, the same code path on a laptop and on a cluster.

- Embedded: a distributed.LocalCluster of single-threaded worker processes (one per core, or
  --workers N) on 127.0.0.1, started for the campaign and shut down after it.
- --scheduler tcp://HOST:PORT: an existing cluster (`dask scheduler`, `dask worker ...`); its
  workers need only quadhil installed: every task carries its whole specification.
Each task is `func(payload) -> record`; records reach this process as they complete and are
written to the store at once (store.py: atomically, one file per task index). A worker that
dies has its tasks rescheduled by the Dask scheduler on another; a task whose workers died
`distributed.scheduler.allowed-failures` times (default 3) is recorded as a failed row.

Only the progress line reads the wall clock; no task sees it.
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys
import time
from typing import Any, Callable, Mapping, Sequence, TextIO

from quadbase.errors import InputError

CONNECT_TIMEOUT_S = 10
# The embedded cluster's housekeeping, slower than Dask's defaults: CPU the flights need. The
# workers' statistical profiler samples every thread each 10 ms (the dashboard's profile page is
# all it feeds); each server checks its event loop for blocking every 20 ms (the tick), samples
# its process for the system page every 0.5 s, and a worker its memory every 0.1 s (a campaign
# flight holds a few MB). Idle, a 1-worker cluster took 35-43 ms of CPU per second in the client
# process (client and scheduler) and 20-22 ms in the worker with Dask's defaults; 8 and 3.7 ms
# with these (docs/campaigns.md, "Speed").
LOCAL_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}


class ArgParser(argparse.ArgumentParser):
    """The campaign commands' parser: a bad argument is one line, exit 2, as every bad input."""

    def error(self, message):
        raise InputError(message)


def _workers(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= 1")
    return int(text)


def add_cluster_args(ap: argparse.ArgumentParser) -> None:
    """--workers N | --scheduler ADDRESS, and --quiet."""
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_workers, metavar="N",
                   help="size of the embedded local cluster (default: one worker process per core)")
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster instead")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")


class CampaignProgress:
    """One line: tasks done of total, failures, rate, ETA; on a terminal it updates in place,
    otherwise a line every 10 % (and at the end)."""

    def __init__(self, label: str, total: int, already: int, *, stream: TextIO | None = None,
                 enabled: bool = True, every_s: float = 0.5):
        self.label = label
        self.total = total
        self.done = already
        self.already = already
        self.failed = 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = enabled
        self.every_s = every_s
        self.t0 = time.monotonic()
        self._last = 0.0
        self._decile = -1

    def say(self, text: str) -> None:
        if self.enabled:
            self.stream.write(("\r\033[K" if self.tty else "") + text + "\n")
            self.stream.flush()

    def line(self) -> str:
        wall = time.monotonic() - self.t0
        new = self.done - self.already
        frac = self.done / self.total if self.total else 1.0
        if new > 0 and wall > 0:
            rate = new / wall
            left = (self.total - self.done) / rate
            eta = f", {rate * 60:.1f}/min, ETA {int(left // 3600)}:{int(left % 3600 // 60):02d}:{int(left % 60):02d}"
        else:
            eta = ", ETA --:--:--"
        bar_n = 20
        fill = int(frac * bar_n)
        return (f"{self.label} [{'#' * fill}{'.' * (bar_n - fill)}] {self.done}/{self.total} done "
                f"({100 * frac:.0f} %), {self.failed} failed{eta}")

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            if now - self._last < self.every_s and self.done < self.total:
                return
            self.stream.write("\r" + self.line() + "\033[K")
        else:
            dec = int(10 * self.done / self.total) if self.total else 10
            if dec == self._decile and self.done < self.total:
                return
            self._decile = dec
            self.stream.write(self.line() + "\n")
        self.stream.flush()
        self._last = now

    def finish(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def dashboard_support() -> bool:
    """Whether this process can serve the Dask dashboard: distributed serves its pages only with
    bokeh (a dependency of quadhil, pyproject.toml), else the scheduler's HTTP server has none."""
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


class Cluster:
    """A connected distributed.Client: embedded LocalCluster or an existing scheduler."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        from distributed import Client

        self.cluster = None
        if scheduler is not None:
            if not re.fullmatch(r"(tcp|tls|ws|wss|inproc|ucx)://[^/\s]+", scheduler):
                raise InputError(f"--scheduler {scheduler!r}: expected an address like tcp://HOST:8786")
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                raise InputError(f"--scheduler {scheduler}: unreachable ({' '.join(str(exc).split())[:160]})") from None
        else:
            import dask
            from distributed import LocalCluster

            n = workers if workers is not None else (os.cpu_count() or 1)
            with dask.config.set(LOCAL_CONFIG):
                self.cluster = LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
                    dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            from quadhil.campaign.pinning import PinToCore, usable_cores

            cores = usable_cores()
            if cores:
                self.client.register_plugin(PinToCore(cores))

    @property
    def dashboard(self) -> str | None:
        """The dashboard's address: an external scheduler's as it reports it; the embedded one's
        when bokeh is installed (dashboard_support)."""
        services = self.client.scheduler_info().get("services", {})
        if "dashboard" not in services or (self.cluster is not None and not dashboard_support()):
            return None
        return self.client.dashboard_link

    def n_workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    def worker_cpu(self) -> dict[str, float]:
        """CPU seconds each worker process has used so far, all its threads, by worker address
        ({} if unknown)."""
        try:
            return {str(k): float(v) for k, v in self.client.run(time.process_time).items()}
        except Exception:  # a worker gone meanwhile: the figure is for the benchmark only
            return {}

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def execute(
    tasks: Sequence[tuple[int, str]],
    func: Callable[[str], Mapping[str, Any]],
    write: Callable[[Mapping[str, Any]], None],
    failed: Callable[[int, str], Mapping[str, Any]],
    *,
    label: str,
    key_prefix: str,
    already: int,
    total: int,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    """Run func on every (index, payload) and write each record as it completes.

    Returns {"workers": n, "dashboard": link or None, "wall_s": s (cluster start to shut-down),
    "run_s": s (first task submitted to last record written), "failed": n, "worker_cpu_s": the
    workers' CPU seconds at the end (start-up included; for an external cluster, their lifetime's),
    "worker_run_cpu_s": {worker: CPU seconds from the first task submitted to the end},
    "client_run_cpu_s": this process's CPU over the same span (the client and, embedded, the scheduler)}."""
    prog = CampaignProgress(label, total, already, enabled=not quiet)
    if not tasks:
        return {"workers": 0, "dashboard": None, "wall_s": 0.0, "run_s": 0.0, "failed": 0, "worker_cpu_s": 0.0,
                "worker_run_cpu_s": {}, "client_run_cpu_s": 0.0}
    t0 = time.monotonic()
    cl = Cluster(workers, scheduler)
    try:
        from distributed import as_completed

        n_workers = cl.n_workers()
        dash = cl.dashboard
        where = scheduler or "local cluster"
        if dash:
            about = f"; dashboard {dash}"
        elif scheduler is None:
            about = "; no dashboard (bokeh is not installed: pip install 'bokeh>=3.1')"
        else:
            about = "; the scheduler serves no dashboard"
        prog.say(f"{label}: {len(tasks)} to run ({already} of {total} done before) on {n_workers} worker(s), "
                 f"{where}{about}")
        cpu0 = cl.worker_cpu()
        t_run, own0 = time.monotonic(), time.process_time()
        futures = cl.client.map(func, [p for _, p in tasks], key=[f"{key_prefix}-{i}" for i, _ in tasks],
                                pure=False)
        index_of = {f.key: i for f, (i, _) in zip(futures, tasks)}
        for fut in as_completed(futures):
            i = index_of[fut.key]
            try:
                rec = fut.result()
            except Exception as exc:  # KilledWorker and the like: the task itself never raises
                rec = failed(i, f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}")
            write(rec)
            prog.update(rec.get("error") is not None)
            fut.release()
        run_s, own_cpu = time.monotonic() - t_run, time.process_time() - own0
        prog.finish()
        cpu1 = cl.worker_cpu()
        return {"workers": n_workers, "dashboard": dash, "wall_s": time.monotonic() - t0, "run_s": run_s,
                "failed": prog.failed, "worker_cpu_s": sum(cpu1.values()),
                "worker_run_cpu_s": {w: c - cpu0.get(w, 0.0) for w, c in sorted(cpu1.items())},
                "client_run_cpu_s": own_cpu}
    finally:
        cl.close()
