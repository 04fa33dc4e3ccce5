"""`quadhil run --speed X` paces against the wall clock; `--mavlink` publishes and takes parameters."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadhil.cli import main
from tests._net import free_udp_port

REPO = Path(__file__).resolve().parents[2]


def test_speed_paces_the_run_to_the_wall_clock(tmp_path):
    out = tmp_path / "p"
    t0 = time.perf_counter()
    assert main(["run", "hover", "--duration", "1.0", "--speed", "2", "--out", str(out), "--quiet", "--no-plots"]) == 0
    wall = time.perf_counter() - t0
    assert wall >= 0.5                                   # 1 s simulated at 2x real time
    pacing = json.loads((out / "summary.json").read_text())["counters"]["pacing"]
    assert pacing["speed"] == 2.0 and pacing["deadlines"] == 50   # one per 20 ms step


def test_a_ground_station_sees_the_flight_and_sets_a_gain(tmp_path):
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, dialect="common")
    out = tmp_path / "m"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadhil", "run", "hover", "--duration", "4", "--speed", "2",
         "--mavlink", f"udpout:127.0.0.1:{port}", "--out", str(out), "--quiet", "--no-plots"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert hb is not None and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_GENERIC
        att = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=5)
        assert att is not None and abs(att.roll) < 0.1
        gcs.mav.param_set_send(1, 1, b"KP_ROLL", 9.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        deadline = time.monotonic() + 5
        got = None
        while time.monotonic() < deadline:
            m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
            if m is not None and m.param_id.rstrip("\x00") == "KP_ROLL":
                got = m
                break
        assert got is not None and got.param_value == pytest.approx(9.0, abs=1e-4)
    finally:
        stdout, stderr = proc.communicate(timeout=30)
        gcs.close()
    assert proc.returncode == 0, stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["counters"]["mavlink"]["param_acks"] == 1
    assert s["counters"]["params_applied"] == 1          # the firmware applied it at a cycle boundary
    from hil.capture import read_capture

    cmd, _ = read_capture(out / "capture.qcap").stream_bytes("pc", "to_board")
    assert cmd[:2] == b"\xa5\x5a" and cmd[2] == 0x10     # the PARAM_SET frame went over the PC UART
