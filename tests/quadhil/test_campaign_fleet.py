"""`quadhil campaign diagnose LOG... --out DIR`: every log diagnosed on the campaign engine, one
row per log with what `quadhil diagnose` says of it alone, a row with its error for a log that
cannot be read, and the causes that recur across the fleet."""

from __future__ import annotations

import csv
import json

from quadhil.cli import main
from tests.quadhil import campaign_cases as cc
from tests.quadhil import hidden_cases as H

pq = cc.campaign_extra("pyarrow.parquet")


def test_a_fleet_of_bench_logs_gives_one_row_each_and_the_recurring_cause(tmp_path, capsys):
    cases = [H.bench_case(s, "supply_sag", tmp_path) for s in (0, 1, 2)]
    cases += [H.bench_case(0, "idle_current", tmp_path), H.bench_case(3, "none", tmp_path)]
    broken = tmp_path / "broken.csv"
    broken.write_text("time,colour\n1,red\n")
    logs = [str(c.path) for c in cases] + [str(broken)]
    out = tmp_path / "fleet"
    assert main(["campaign", "diagnose", *logs, "--out", str(out), "--workers", "2", "--quiet"]) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["index"] for r in rows] == list(range(6)) and [r["log"] for r in rows] == logs
    assert [r["cause"] for r in rows[:5]] == [c.cause for c in cases]
    assert rows[5]["cause"] is None and "neither a flight CSV" in rows[5]["error"] and str(broken) in rows[5]["error"]
    # the same answer as `quadhil diagnose` on that log alone
    one = tmp_path / "one.json"
    capsys.readouterr()
    assert main(["diagnose", logs[1], "--json", str(one), "--quiet"]) == 0
    alone = json.loads(one.read_text())
    assert json.loads(rows[1]["parameters"]) == alone["parameters"] and rows[1]["gain"] == alone["gain"]
    # the fitted internal resistance is the hidden one
    r_fit = json.loads(rows[0]["parameters"])["internal_resistance_ohm"]
    assert abs(r_fit - cases[0].parameters["internal_resistance_ohm"]) < 0.15 * cases[0].parameters["internal_resistance_ohm"]
    with open(out / "summary.csv", newline="") as fh:
        summary = list(csv.DictReader(fh))
    assert (summary[0]["cause"], summary[0]["logs"]) == ("supply_sag", "3")
    assert {s["cause"] for s in summary} == {"supply_sag", "idle_current", "none"}
    report = (out / "report.md").read_text()
    assert "Recurring (named in two logs or more): supply_sag (3)." in report
    assert "5 diagnosed, 1 could not be read or diagnosed" in report
