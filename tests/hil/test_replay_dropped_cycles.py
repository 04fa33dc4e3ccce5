"""Replay holds for a session that dropped cycles: every SONAR, IR and alarm reading is placed
by the device stream it was recorded in (capture format 2), not by telemetry order.

A dropped cycle is forced deterministically by the firmware's load model (TaskConfig
slow_ctrl_every / slow_ctrl_cost_ms, `quadhil board --slow-ctrl N:MS`): every Nth control law
takes longer than two periods, the next frame overtakes it, and that cycle sends no telemetry
while its acquisition still took an IR sample. Replayed from the telemetry alone, every later
reading would shift by one; the test shows both.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from firmware.tasks import TaskConfig
from hil.capture import CaptureWriter, read_capture
from hil.replay import replay
from quadhil.run import fly, write_capture
from quadhil.scenario import load_scenario
from tests._net import line_starting

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
LOAD = TaskConfig(slow_ctrl_every=23, slow_ctrl_cost_ms=25.0)


@pytest.fixture(scope="module")
def dropped(tmp_path_factory) -> tuple[Path, dict]:
    d = tmp_path_factory.mktemp("drops")
    f = fly(load_scenario("default"), duration_s=3.0, config=LOAD)
    write_capture(f.emulation, d / "drops.qcap")
    return d / "drops.qcap", f.counters


def _without_device_streams(src: Path, dst: Path) -> None:
    """The same capture as a format-1 writer made it: the UART streams and the header only."""
    cap = read_capture(src)
    devices = {n for n, info in cap.streams.items() if info.get("device")}
    with CaptureWriter(dst, cap.clock, mclk_hz=cap.header["mclk_hz"], meta=cap.header.get("meta")) as w:
        for name, info in cap.streams.items():
            if name not in devices:
                w.declare_stream(name, **{k: v for k, v in info.items() if k not in ("id", "name")})
        for r in cap.records:
            if r.stream not in devices:
                w.write(r.t, r.stream, r.direction, r.data, times=list(r.times) if r.times else None)


def test_a_session_that_dropped_cycles_replays_bit_identically(dropped):
    path, counters = dropped
    assert counters["imu_missed_frames"] >= 3 and counters["cycles"] < counters["imu_frames"]
    res = replay(read_capture(path))
    assert res.identical, (res.first_divergence, res.notes)
    assert res.recorded_frames == counters["cycles"]


def test_without_its_device_streams_the_same_session_diverges_and_replay_says_why(dropped, tmp_path):
    path, counters = dropped
    old = tmp_path / "format1.qcap"
    _without_device_streams(path, old)
    res = replay(read_capture(old))
    assert not res.identical and res.first_divergence is not None
    note = " ".join(res.notes)
    assert "no device streams" in note and "dropped cycle" in note and "cannot be exact" in note


def test_a_session_without_drops_and_without_device_streams_is_still_exact(tmp_path):
    """Old captures stay readable: format 1, no dropped cycle, replayed from the telemetry."""
    f = fly(load_scenario("hover"), duration_s=2.0)
    write_capture(f.emulation, tmp_path / "new.qcap")
    _without_device_streams(tmp_path / "new.qcap", tmp_path / "old.qcap")
    res = replay(read_capture(tmp_path / "old.qcap"))
    assert res.identical, (res.first_divergence, res.notes)
    assert any("none is seen here" in n for n in res.notes)


# ----------------------------------------------------------------- live, in two processes



def _session(d: Path, duration: float, *board_extra: str) -> Path:
    """`quadhil board` on two ptys and `quadhil hil` on the other side; the board's capture."""
    d.mkdir(parents=True, exist_ok=True)
    board = subprocess.Popen(
        [sys.executable, "-m", "quadhil", "board", "--imu", "pty", "--pc", "pty", "--duration", str(duration + 0.5),
         "--capture", str(d / "board.qcap"), *board_extra],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        imu = line_starting(board, "imu:", 30.0).split()[-1]
        pc = line_starting(board, "pc:", 30.0).split()[-1]
        line_starting(board, "ready", 30.0)
        hil = subprocess.run([sys.executable, "-m", "quadhil", "hil", "--imu", imu, "--pc", pc, "--duration",
                              str(duration), "--out", str(d / "hil")],
                             env=ENV, capture_output=True, text=True, timeout=duration + 90)
        assert hil.returncode == 0, hil.stderr
        board.wait(timeout=60)
        assert board.returncode == 0, board.stderr.read()
    finally:
        if board.poll() is None:
            board.kill()
    return d / "board.qcap"


@pytest.mark.realtime
def test_a_live_two_process_session_with_dropped_cycles_replays_identically(tmp_path):
    cap_path = _session(tmp_path / "s", 4.0, "--slow-ctrl", "23:25")
    cap = read_capture(cap_path)
    res = replay(cap)
    assert res.identical, (res.first_divergence, res.notes)
    assert res.counters["imu_missed_frames"] >= 3                 # the drops happened, and replayed


@pytest.mark.realtime
def test_four_live_sessions_at_once_each_replay_identically(tmp_path):
    """The load case: four board+hil pairs on a 2-core machine, each dropping what it drops."""
    caps: list[Path | BaseException] = [tmp_path] * 4

    def one(i: int) -> None:
        try:
            caps[i] = _session(tmp_path / f"s{i}", 4.0)
        except BaseException as exc:         # noqa: BLE001 - reported below, per session
            caps[i] = exc

    threads = [threading.Thread(target=one, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=300)
    for i, c in enumerate(caps):
        assert isinstance(c, Path), f"session {i}: {c!r}"
        res = replay(read_capture(c))
        assert res.identical, (i, res.first_divergence, res.notes)


def test_a_capture_recorded_with_the_preparation_in_us_replays_with_it_in_cycles():
    """Captures from before TaskConfig kept the telemetry preparation in MCLK cycles recorded
    pc_prep_us (176.72 us = the binary's 5655 cycles at 32 MHz): still this firmware's timing."""
    from firmware.tasks import TaskConfig
    from hil.replay import _task_config

    old = {k: v for k, v in dataclasses.asdict(TaskConfig()).items() if k != "pc_prep_cycles"}
    old["pc_prep_us"] = 176.72
    assert _task_config(old) == TaskConfig()
    assert _task_config({**old, "pc_prep_us": -1.0}) is None
