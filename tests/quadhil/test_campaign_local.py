"""A campaign on the embedded LocalCluster: the same spec gives the same results.parquet bytes
on 1 and 2 workers, a failing flight is a row with its error, every row carries the
specification `quadhil run --row` flies again exactly, and a campaign killed with kill -9 and
started again flies only what was not recorded and ends with one row per flight."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from quadhil.cli import main
from tests.quadhil import campaign_cases as cc

pq = cc.campaign_extra("pyarrow.parquet")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("campaign-small")
    spec = cc.write(tmp, "small", cc.SMALL)
    outs = {}
    for n in (1, 2):
        outs[n] = tmp / f"w{n}"
        assert main(["campaign", str(spec), "--out", str(outs[n]), "--workers", str(n), "--quiet"]) == 0
    return spec, outs


def test_one_and_two_workers_give_byte_identical_results(small):
    _, outs = small
    a = (outs[1] / "results.parquet").read_bytes()
    assert a == (outs[2] / "results.parquet").read_bytes()
    assert (outs[1] / "summary.csv").read_bytes() == (outs[2] / "summary.csv").read_bytes()


def test_one_row_per_flight_sorted_with_the_inputs_that_varied_and_every_figure(small):
    _, outs = small
    t = pq.read_table(outs[2] / "results.parquet")
    rows = t.to_pylist()
    assert [r["index"] for r in rows] == list(range(16))
    assert [r["seed"] for r in rows] == [int(np.random.SeedSequence([5, i]).generate_state(1)[0]) for i in range(16)]
    varied = ["param_scale.m", "param_scale.Izz", "tunable.KP_ROLL", "sensor.imu_noise_deg",
              "effect.battery_sag.internal_resistance_ohm"]
    names = t.schema.names
    assert names[:4] == ["index", "seed", "replicate", "error"] and names[4:9] == varied
    for f in ("roll_static_deg", "thesis_pass", "overruns", "imu_missed_frames", "crashed", "max_tilt_deg",
              "energy_j", "failsafe_events", "ground_contact_s", "spec"):
        assert f in names
    ok = [r for r in rows if r["param_scale.Izz"] == 1.0]
    assert all(r["error"] is None for r in ok) and len(ok) == 8
    # a 2 s hover at 0.95..1.05 of the mass: the attitude holds, the motors draw real power
    assert all(r["roll_static_deg"] < 1.0 and not r["crashed"] for r in ok)
    hover_w = [r["energy_j"] / 2.0 for r in ok]
    # thesis motor at hover: 4 x ~8.9 V x ~1.7 A (eq. 3.47 with the plant's hover speed, ~225 rad/s)
    assert all(45.0 < w < 80.0 for w in hover_w), hover_w
    # heavier, on the same draws (common random numbers: flight i and i + 8): more energy
    for i in range(4):
        light, heavy = rows[i], rows[i + 8]
        assert (light["param_scale.m"], heavy["param_scale.m"]) == (0.95, 1.05)
        assert light["effect.battery_sag.internal_resistance_ohm"] == heavy["effect.battery_sag.internal_resistance_ohm"]
        assert heavy["energy_j"] > light["energy_j"]


def test_a_failing_flight_is_a_row_with_its_error_not_a_lost_campaign(small):
    _, outs = small
    rows = pq.read_table(outs[1] / "results.parquet").to_pylist()
    bad = [r for r in rows if r["param_scale.Izz"] == 3.0]
    assert len(bad) == 8
    assert all(r["error"].startswith("bad input:") and "triangle inequality" in r["error"] for r in bad), bad[0]["error"]
    assert all(r["roll_static_deg"] is None and r["spec"] for r in bad)
    report = (outs[1] / "report.md").read_text()
    assert "8 error rows" in report and "## Error rows" in report


def test_every_row_is_flown_again_exactly_by_quadhil_run_row(small, tmp_path, capsys):
    _, outs = small
    rows = pq.read_table(outs[1] / "results.parquet").to_pylist()
    row = rows[3]
    d = tmp_path / "again"
    assert main(["run", "--row", f"{outs[1] / 'results.parquet'}:3", "--out", str(d), "--no-plots", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "the same flight (digest equal)" in out
    summary = json.loads((d / "summary.json").read_text())
    for name in ("roll_static_deg", "pitch_static_deg", "yaw_static_deg"):
        assert summary["thesis_figures"][name]["value"] == row[name]
    assert json.loads((d / "flight-spec.json").read_text()) == json.loads(row["spec"])
    # the row's inputs were applied: the same scenario and seed with nothing varied is another flight
    plain = tmp_path / "plain"
    assert main(["run", "hover", "--duration", "2", "--seed", str(row["seed"]), "--out", str(plain),
                 "--no-plots", "--quiet"]) == 0
    assert json.loads((plain / "summary.json").read_text())["thesis_figures"]["roll_static_deg"]["value"] \
        != row["roll_static_deg"]


def test_a_row_reference_that_is_not_there_is_exit_2(small, tmp_path, capsys):
    _, outs = small
    assert main(["run", "--row", f"{outs[1] / 'results.parquet'}:99", "--out", str(tmp_path / "x")]) == 2
    assert "no row with index 99" in capsys.readouterr().err
    rows = pq.read_table(outs[1] / "results.parquet").to_pylist()
    bad = next(r["index"] for r in rows if r["error"])
    assert main(["run", "--row", f"{outs[1] / 'results.parquet'}:{bad}", "--out", str(tmp_path / "y")]) == 2


def test_a_finished_campaign_started_again_flies_nothing_and_keeps_its_bytes(small, capsys):
    spec, outs = small
    before = (outs[1] / "results.parquet").read_bytes()
    assert main(["campaign", str(spec), "--out", str(outs[1]), "--workers", "1"]) == 0
    assert "16 flights (0 flown now" in capsys.readouterr().out
    assert (outs[1] / "results.parquet").read_bytes() == before


def test_another_spec_into_the_same_directory_is_refused(small, tmp_path, capsys):
    _, outs = small
    other = cc.write(tmp_path, "other", cc.SMALL.replace("seed = 5", "seed = 6"))
    assert main(["campaign", str(other), "--out", str(outs[1]), "--quiet"]) == 2
    assert "holds another campaign" in capsys.readouterr().err


@pytest.mark.slow
def test_kill_9_then_restart_flies_only_the_rest_and_ends_with_one_row_per_flight(tmp_path):
    spec = cc.write(tmp_path, "slow", cc.SLOW)
    out = tmp_path / "killed"
    proc = subprocess.Popen(cc.campaign_cmd(spec, out, "--workers", "2", "--quiet"), env=cc.env(), cwd=tmp_path,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        cc.wait_for(lambda: len(cc.records(out)) >= 3, 240, "3 flights recorded")
    finally:
        cc.kill_group(proc)               # kill -9 of the campaign and its local cluster
    done = {p.name: p.stat().st_mtime_ns for p in cc.records(out)}
    assert 3 <= len(done) < 8, f"{len(done)} recorded at the kill: the campaign was not cut in the middle"
    assert not (out / "results.parquet").exists()
    again = subprocess.run(cc.campaign_cmd(spec, out, "--workers", "2"), env=cc.env(), cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{8 - len(done)} to run ({len(done)} of 8 done before)" in again.stderr
    # the progress line (stderr not a terminal: a line every 10 %): done, failures, rate and ETA
    assert "campaign slow [####################] 8/8 done (100 %), 0 failed, " in again.stderr
    assert "/min, ETA 0:00:00" in again.stderr
    # what was recorded before the kill was not flown again
    assert {p.name: p.stat().st_mtime_ns for p in cc.records(out) if p.name in done} == done
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["index"] for r in rows] == list(range(8)) and all(r["error"] is None for r in rows)
    # and the bytes are those of a campaign never interrupted
    clean = tmp_path / "clean"
    assert main(["campaign", str(spec), "--out", str(clean), "--workers", "2", "--quiet"]) == 0
    assert (clean / "results.parquet").read_bytes() == (out / "results.parquet").read_bytes()
