"""A campaign on an external Dask cluster (`dask scheduler` and two `dask worker` processes on
127.0.0.1, started and shut down here): the same results.parquet bytes as on the embedded
cluster, and a worker killed with kill -9 in the middle has its flights finished by the other."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from quadhil.cli import main
from tests.quadhil import campaign_cases as cc

pq = cc.campaign_extra("pyarrow.parquet")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dask-cluster")
    sched_file = tmp / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    procs: list[subprocess.Popen] = []

    def start(args: list[str], name: str) -> subprocess.Popen:
        log = open(tmp / f"{name}.log", "w")
        p = subprocess.Popen(dask + args, env=cc.env(), cwd=tmp, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
        procs.append(p)
        return p

    try:
        start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
               "--scheduler-file", str(sched_file)], "scheduler")
        cc.wait_for(lambda: sched_file.exists() and sched_file.stat().st_size > 0, 120, "the scheduler", 0.2)
        address = json.loads(sched_file.read_text())["address"]
        workers = [start(["worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                          "--death-timeout", "60", "--name", f"w{i}"], f"worker{i}") for i in range(2)]
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address, workers, tmp
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                cc.kill_group(p)


def test_an_external_cluster_gives_the_bytes_of_the_embedded_one(cluster, tmp_path):
    address, _, _ = cluster
    spec = cc.write(tmp_path, "small", cc.SMALL)
    ext, local = tmp_path / "ext", tmp_path / "local"
    assert main(["campaign", str(spec), "--out", str(ext), "--scheduler", address, "--quiet"]) == 0
    assert main(["campaign", str(spec), "--out", str(local), "--workers", "1", "--quiet"]) == 0
    assert (ext / "results.parquet").read_bytes() == (local / "results.parquet").read_bytes()
    pids = {json.loads(p.read_text())["meta"]["worker"].rpartition(":")[2] for p in cc.records(ext)}
    assert len(pids) == 2          # both external workers flew (none of this process's)


@pytest.mark.slow
def test_a_worker_killed_mid_campaign_has_its_flights_retried_on_the_other(cluster, tmp_path):
    address, workers, _ = cluster
    spec = cc.write(tmp_path, "slow", cc.SLOW)
    out = tmp_path / "out"
    from distributed import Client

    proc = subprocess.Popen(cc.campaign_cmd(spec, out, "--scheduler", address, "--quiet"), env=cc.env(),
                            cwd=tmp_path, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        with Client(address, timeout=60) as client:
            info = client.scheduler_info()["workers"]
            addr = next(a for a, w in info.items() if w.get("name") == "w0")   # workers[0]'s --name
            victim = workers[0]

            def busy():
                on_victim = client.processing().get(addr, ())
                return list(on_victim) if on_victim and cc.records(out) else None

            lost = cc.wait_for(busy, 240, "a flight running on the worker to kill", 0.02)
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait(timeout=30)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            cc.kill_group(proc)
    assert proc.returncode == 0, stderr
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["index"] for r in rows] == list(range(8)) and all(r["error"] is None for r in rows)
    survivor = str(workers[1].pid)
    for key in lost:
        i = int(str(key).rpartition("-")[2])
        rec = json.loads((out / "flights" / f"{i:06d}.json").read_text())
        assert rec["meta"]["worker"].rpartition(":")[2] == survivor, (key, rec["meta"])
