"""The embedded cluster holds each worker process, all its threads, to one core of its own (the
GIL's hand-over between a worker's task thread and its event loop costs ~50 % more CPU per
flight when the two float across cores: quadhil/campaign/pinning.py)."""

from __future__ import annotations

import os
import threading

import pytest

from tests.quadhil import campaign_cases as cc

cc.campaign_extra()

from quadhil.campaign.engine import Cluster  # noqa: E402
from quadhil.campaign.pinning import usable_cores  # noqa: E402

pytestmark = pytest.mark.skipif(not usable_cores(), reason="this system cannot pin a process to a core")


def _affinities() -> dict[str, list[int]]:
    """Every thread of the calling process, and a thread started now: its CPUs."""
    out = {tid: sorted(os.sched_getaffinity(int(tid))) for tid in os.listdir("/proc/self/task")}
    seen: list[list[int]] = []
    t = threading.Thread(target=lambda: seen.append(sorted(os.sched_getaffinity(0))))
    t.start()
    t.join()
    out["later"] = seen[0]
    return out


def test_each_embedded_worker_keeps_all_its_threads_on_one_core_of_its_own():
    cores = usable_cores()
    n = 2
    cl = Cluster(workers=n)
    try:
        by_worker = cl.client.run(_affinities)
    finally:
        cl.close()
    assert len(by_worker) == n
    held = []
    for addr, threads in by_worker.items():
        cpus = {tuple(c) for c in threads.values()}
        assert len(cpus) == 1, f"{addr}: threads on different CPU sets {cpus}"
        (only,) = cpus
        assert len(only) == 1 and only[0] in cores, f"{addr}: not held to one usable core: {only}"
        held.append(only[0])
    if len(cores) >= n:
        assert len(set(held)) == n, f"two workers share a core: {held}"


def test_the_client_process_is_left_free():
    before = sorted(os.sched_getaffinity(0))
    cl = Cluster(workers=1)
    try:
        assert cl.n_workers() == 1
    finally:
        cl.close()
    assert sorted(os.sched_getaffinity(0)) == before
