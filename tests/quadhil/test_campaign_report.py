"""report.md of a campaign: the plots it promises, the failure envelope and the margin found,
on a two-flight mass study (the thesis's 1 kg flies the low hover within the 2 cm bound;
30 % heavier, the thesis controller cannot leave the ground: the outcome is crashed). The
shipped examples parse."""

from __future__ import annotations

import csv


from quadhil.campaign import draw, spec
from quadhil.campaign.cli import examples
from quadhil.cli import main
from tests.quadhil import campaign_cases as cc

pq = cc.campaign_extra("pyarrow.parquet")

MASS = """\
name = "mass"
seed = 3
scenario = "{scenario}"
[fixed]
"param.VDD" = 11.1
[grid]
"param_scale.m" = [1.0, 1.3]
"""


def test_a_mass_study_reports_its_envelope_margin_and_plots(tmp_path, capsys):
    from importlib import resources

    flight = resources.files("quadhil.campaign") / "examples" / "robustness-flight.toml"
    sc = tmp_path / "flight.toml"
    sc.write_text(flight.read_text())
    p = cc.write(tmp_path, "mass", MASS.format(scenario="flight.toml"))
    out = tmp_path / "out"
    assert main(["campaign", str(p), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    printed = capsys.readouterr().out
    rows = pq.read_table(out / "results.parquet").to_pylist()
    light, heavy = rows
    assert light["thesis_pass"] and light["height_low_static_m"] < 0.02 and light["ground_contact_s"] == 0
    # heavy: on the ground while asked to fly, the outcome quadhil run calls crashed (docs/run-output.md)
    assert not heavy["thesis_pass"] and heavy["ground_contact_s"] > 5.0
    assert heavy["crashed"] and heavy["outcome"] == "crashed" and light["outcome"] == "flown"
    report = (out / "report.md").read_text()
    ratio = "every flight within the thesis bounds for r = 0.982..0.982"      # 1.0 x (11 / 11.1)^2
    assert ratio in report and "fails at r = 1.277 above" in report and ratio in printed
    assert "2 flights: 1 within the thesis bounds, 0 miss a bound, 1 crashed, 0 error rows" in report
    for png in ("distributions.png", "vs_param_scale_m.png", "envelope.png"):
        assert (out / "plots" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"(plots/{png})" in report
    with open(out / "summary.csv", newline="") as fh:
        s = {r["figure"]: r for r in csv.DictReader(fh)}
    assert s["height_low_static_m"]["beyond_limit"] == "1" and s["height_low_static_m"]["limit"] == "0.02"
    assert s["crashed"]["true"] == "1"


def test_the_shipped_examples_parse_into_their_grids():
    from importlib import resources

    assert "robustness" in examples() and "integrator" in examples()
    for name, n in (("robustness", 28), ("integrator", 28)):
        res = resources.files("quadhil.campaign") / "examples" / f"{name}.toml"
        with resources.as_file(res) as path:
            camp = spec.load(path)
        flights = draw.flights(camp)
        assert len(flights) == n and camp.fixed["scenario"] == "robustness-flight.toml"
        assert "low hover 0.10 m" in flights[0]["scenario"]["text"]
        draw.check_all(flights, name)
