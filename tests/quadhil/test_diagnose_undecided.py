"""When two candidates cannot be told apart by the data, the diagnosis says so instead of choosing:
an undecided group (docs/diagnose.md "Undecided groups"). A bench table of the test generator with
a hidden friction torque, measured only at high duty (codes 170..255), cannot separate a Coulomb +
viscous load from an idle draw or a drag factor that varies with speed: the constant and the
linear current term are nearly collinear with w^2 over a narrow speed range."""

from __future__ import annotations

import json

from quadhil.cli import main
from quadhil.diagnose.cli import run
from quadhil.diagnose.report import effects_text, to_json
from quadhil.diagnose import scoring
from tests.quadhil import hidden_cases as H


def _narrow(tmp_path, seed, cause):
    case = H.bench_case(seed, cause, tmp_path, rows=120)
    lines = case.path.read_text().splitlines()
    k = lines[0].split(",").index("code")
    keep = [lines[0]] + [ln for ln in lines[1:] if 170 <= float(ln.split(",")[k]) <= 255]
    path = tmp_path / f"narrow_{seed}.csv"
    path.write_text("\n".join(keep) + "\n")
    return case, path


def test_a_table_that_cannot_separate_friction_from_an_idle_draw_reports_one_undecided_group(tmp_path):
    case, path = _narrow(tmp_path, 1, "friction_torque")
    rep = tmp_path / "rep"
    assert main(["diagnose", str(path), "--json", str(tmp_path / "d.json"), "--report", str(rep), "--quiet"]) == 0
    doc = json.loads((tmp_path / "d.json").read_text())
    # the verdict does not choose: the first entry is the group, with every member's own fit
    assert doc["cause"] == "undecided" and doc["parameters"] == {}
    (group,) = [c for c in doc["causes"] if c["cause"] == "undecided"]
    names = [m["cause"] for m in group["members"]]
    assert "friction_torque" in names and "idle_current" in names
    for m in group["members"]:
        assert m["parameters"] and m["gain"] >= scoring.GAIN_MIN
        assert set(m["not_separated_from"]) == set(names) - {m["cause"]}
    for s in group["separation"]:
        assert s["paired_t"] < scoring.T_SEPARATE and s["prediction_cosine"] >= scoring.COLLINEAR_MIN
    assert doc["gain"] >= 0.3 and group["gain"] == min(m["gain"] for m in group["members"])
    assert set(doc["not_separated_from"]) == set(names)
    # report.md's first paragraph says the data cannot tell them apart and which sweep would
    first = (rep / "report.md").read_text().split("\n\n")[1]
    assert "**Cause: undecided.**" in first and "cannot tell" in first
    assert "lowest speeds" in first and "zero duty" in first
    # the sweep's rule: an undecided group is never right, and it is counted as holding the truth
    s = H.summarise([case], [doc])
    assert s["right"] == 0 and s["undecided_groups"] == 1 and s["undecided_with_truth_inside"] == 1


def test_the_same_motor_over_its_whole_range_is_decided(tmp_path):
    case = H.bench_case(1, "friction_torque", tmp_path, rows=120)
    doc = to_json(run(case.path), None)
    assert doc["cause"] == "friction_torque" and not doc["not_separated_from"]
    assert H.right_causes(case, doc) and H.parameter_ok(case, doc)


def test_a_group_beside_another_cause_scores_every_member_in_the_final_model(tmp_path):
    """A narrow table with an idle draw and a thrust factor that varies with speed: the idle draw
    comes in a group (a constant current term, friction, the idle draw) beside the thrust cause.
    The member kept is scored as the final model (its held-out error is the extended error),
    each alternative as that model with it in the kept one's place: all within the noise of each
    other, and the effects file gives those errors and says which is lowest."""
    _, path = _narrow(tmp_path, 502, ("thrust_speed_dependence", "idle_current"))
    result = run(path)
    [group] = [c for c in result["causes"] if c["cause"] == "undecided"]
    assert len(result["causes"]) == 2
    kept, others = group["members"][0], group["members"][1:]
    assert kept["score"] == result["extended_error"]
    assert all(abs(m["score"] - kept["score"]) < 0.05 * kept["score"] for m in others), group["members"]
    line = next(ln for ln in effects_text(result).splitlines() if ln.startswith("# undecided:"))
    assert f"{kept.get('term', kept['cause'])} {kept['score']:.4g}" in line
    assert ("the lowest held-out error" in line) == all(kept["score"] <= m["score"] for m in others)
