"""`quadhil decode` on timestamped captures and on raw dumps with rebuilt timing."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from hil.capture import CLOCK_HOST_NS, CaptureWriter, read_capture
from peripherals.xsens_protocol import build_mtdata
from quadhil.cli import main


@pytest.fixture(scope="module")
def run_capture(tmp_path_factory):
    from quadhil.run import make_emulation, write_capture
    from quadhil.scenario import load_scenario

    p = tmp_path_factory.mktemp("dec") / "run.qcap"
    emu = make_emulation(load_scenario("default"), seed=1)
    emu.run(2.0)
    write_capture(emu, p)
    return p, emu


def test_every_stream_of_an_emulator_capture_decodes_with_times(run_capture, tmp_path, capsys):
    p, emu = run_capture
    out = tmp_path / "frames.csv"
    assert main(["decode", str(p), "--csv", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["clock"] == "mclk" and s["damage"]["ok"]
    imu, pc = s["streams"]["imu/to_board"], s["streams"]["pc/from_board"]
    assert imu["frames"] == 200 and sum(imu["discarded"].values()) == 0
    assert pc["by_type"]["TELEMETRY"] == emu.summary_counters()["cycles"]
    rows = list(csv.DictReader(out.open()))
    imu_rows = [r for r in rows if r["stream"] == "imu"]
    t = np.array([float(r["t_s"]) for r in imu_rows])
    assert np.allclose(np.diff(t), 0.010, atol=1e-9)                 # the MTi-G's 100 Hz
    assert t[0] == pytest.approx(0.001 + 10 / 115200, abs=1e-7)        # 1 ms phase + the preamble
    # the decoded angles are the ones the firmware used, row for row
    rec = emu.columns()
    n = min(len(imu_rows), len(rec["roll_deg"]))
    assert [float(r["roll_deg"]) for r in imu_rows[:n]] == pytest.approx(list(rec["roll_deg"][:n]), abs=1e-12)
    tel = [r for r in rows if r["stream"] == "pc" and r["type"] == "TELEMETRY"]
    assert [int(r["cycle"]) for r in tel] == sorted(int(r["cycle"]) for r in tel)


def test_link_events_and_damage_are_reported(tmp_path, capsys):
    p = tmp_path / "real.qcap"
    with CaptureWriter(p, CLOCK_HOST_NS) as w:
        w.declare_stream("imu", baud=115200)
        for k in range(10):
            w.write(1_000_000_000 + k * 10_000_000, "imu", "to_board", build_mtdata(k, 0, 0))
        w.event(1_100_000_000, "link_lost", "imu", detail="EIO")
        w.event(1_300_000_000, "link_restored", "imu", detail="/dev/ttyUSB0")
        for k in range(10, 20):
            w.write(1_300_000_000 + k * 10_000_000, "imu", "to_board", build_mtdata(k, 0, 0))
    blob = bytearray(p.read_bytes())
    recs = read_capture(p).records
    blob[recs[3].offset + 20] ^= 1                                     # one record damaged
    p.write_bytes(bytes(blob))
    assert main(["decode", str(p)]) == 0
    text = capsys.readouterr().out
    assert "damaged" in text and "19 frames" in text
    assert "link_lost" in text and "link_restored" in text
    assert "1.100000 s" in text


def test_raw_dump_with_rebuilt_timing(tmp_path, capsys):
    p = tmp_path / "dump.bin"
    p.write_bytes(b"\x00\x01" + b"".join(build_mtdata(0.5 * k, 0, 0) for k in range(30)))
    out = tmp_path / "t.csv"
    assert main(["decode", str(p), "--timed", "--csv", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 30
    assert [float(r["t_s"]) for r in rows] == pytest.approx([0.01 * k for k in range(30)])
    assert [float(r["roll_deg"]) for r in rows] == [0.5 * k for k in range(30)]


def test_frames_listing_is_time_ordered_across_streams(run_capture, capsys):
    p, emu = run_capture
    assert main(["decode", str(p), "--frames"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln[:1].isdigit()]
    t = [float(ln.split()[0]) for ln in lines]
    assert t == sorted(t)
    assert sum(" MTDATA {" in ln for ln in lines) == 200
    assert sum(" TELEMETRY {" in ln for ln in lines) == emu.summary_counters()["cycles"]
    assert "cycle : 1," in next(ln for ln in lines if "TELEMETRY" in ln)
