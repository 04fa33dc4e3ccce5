"""The embedded cluster's workers each held to one core (quadhil.campaign.engine.Cluster).

A Dask worker is two busy threads: the task's and the event loop's (heartbeats, the results'
transfer). They take turns on the GIL, and where the kernel puts them on different cores each
hand-over is a cross-core wake-up with the GIL's cache lines moving between the cores. One worker
alone on this 2-core machine spent 168 ms of CPU per 20 s flight that way, against 111 ms with
its threads held to one core (docs/campaigns.md, "Speed"). Linux only (os.sched_setaffinity);
elsewhere nothing is pinned and the flights are the same, only slower.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

from distributed.diagnostics.plugin import WorkerPlugin


def usable_cores() -> list[int]:
    """The CPUs this process may run on, in order ([] where the system cannot say or pin)."""
    if not hasattr(os, "sched_getaffinity") or not hasattr(os, "sched_setaffinity"):
        return []
    try:
        return sorted(os.sched_getaffinity(0))
    except OSError:
        return []


def pin_process(core: int) -> bool:
    """Hold every thread of this process to one CPU (threads started later inherit it); False
    where it could not."""
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setaffinity(int(tid), {core})
    except (OSError, ValueError):
        return False
    return True


class PinToCore(WorkerPlugin):
    """The embedded cluster's worker plugin: worker k (LocalCluster names them 0, 1, ...) on
    usable core k mod n, so that each single-threaded worker keeps its threads on one core and
    two workers do not share one. A restarted worker keeps its name, so its core. Only the
    embedded cluster is pinned: an external cluster's placement is its operator's."""

    name = "quadhil-pin-to-core"

    def __init__(self, cores: Sequence[int]):
        self.cores = list(cores)

    def setup(self, worker: Any) -> None:
        try:
            k = int(worker.name)
        except (TypeError, ValueError):
            return
        if self.cores:
            pin_process(self.cores[k % len(self.cores)])
