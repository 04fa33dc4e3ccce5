"""Same scenario and seed give the same bytes; another seed gives other bytes."""

from __future__ import annotations

import hashlib

from quadhil.cli import main


def _run(tmp_path, name, *args):
    out = tmp_path / name
    assert main(["run", "takeoff-landing", "--duration", "4", "--out", str(out), "--quiet", "--no-plots", *args]) == 0
    return {f: hashlib.sha256((out / f).read_bytes()).hexdigest() for f in ("capture.qcap", "flight.csv", "trace.csv")}


def test_the_same_seed_gives_the_same_capture_flight_and_trace(tmp_path):
    a = _run(tmp_path, "a", "--seed", "7")
    b = _run(tmp_path, "b", "--seed", "7")
    assert a == b


def test_another_seed_gives_another_capture(tmp_path):
    a = _run(tmp_path, "a", "--seed", "7")
    c = _run(tmp_path, "c", "--seed", "8")
    assert a["capture.qcap"] != c["capture.qcap"]
    assert a["flight.csv"] != c["flight.csv"]


def test_the_capture_holds_the_imu_and_pc_link_streams(tmp_path):
    from hil.capture import read_capture

    out = tmp_path / "d"
    assert main(["run", "hover", "--duration", "1", "--out", str(out), "--quiet", "--no-plots"]) == 0
    cap = read_capture(out / "capture.qcap")
    assert cap.damage.ok
    imu, times = cap.stream_bytes("imu")
    assert len(imu) == 17 * 100 or abs(len(imu) - 17 * 100) <= 17     # one 17-byte MTData a cycle
    assert imu[:2] == b"\xfa\xff"
    assert all(b >= a for a, b in zip(times, times[1:]))
    pc, _ = cap.stream_bytes("pc")
    assert len(pc) > 0


def test_another_process_with_another_hash_seed_writes_the_same_bytes(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = _run(tmp_path, "a", "--seed", "7")
    out = tmp_path / "p"
    env = dict(os.environ, PYTHONHASHSEED="12345")
    subprocess.run(
        [sys.executable, "-m", "quadhil", "run", "takeoff-landing", "--duration", "4", "--seed", "7",
         "--out", str(out), "--quiet", "--no-plots"],
        cwd=Path(__file__).resolve().parents[2], env=env, check=True, capture_output=True)
    there = {f: hashlib.sha256((out / f).read_bytes()).hexdigest() for f in here}
    assert here == there
