"""`quadhil diagnose` end to end: the JSON contract, the effects file the plant reads back, the
report directory, progress on stderr, determinism."""

from __future__ import annotations

import json
import math

import pytest

from plant.effects import Effects
from quadhil.cli import main
from tests.quadhil.hidden_cases import bench_case, fly_flight_cases

KEYS = ("family", "cause", "parameters", "gain", "baseline_error", "extended_error", "ranking")


@pytest.fixture(scope="module")
def flight_case(tmp_path_factory):
    d = tmp_path_factory.mktemp("diag_cli")
    (case,) = fly_flight_cases([(7, "thrust_scale")], d, seconds=20.0)
    return case


def test_flight_json_names_the_hidden_cause_and_the_gain_is_one_minus_the_error_ratio(flight_case, tmp_path, capsys):
    out = tmp_path / "d.json"
    rep = tmp_path / "rep"
    assert main(["diagnose", str(flight_case.path), "--json", str(out), "--report", str(rep)]) == 0
    err = capsys.readouterr().err
    assert "fitting thrust_scale" in err and "done" in err      # progress on stderr
    doc = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    for k in KEYS:
        assert k in doc
    assert doc["family"] == "flight" and doc["cause"] == "thrust_scale"
    true = flight_case.parameters["scale"]
    assert abs(doc["parameters"]["scale"] - true) <= 0.25 * abs(true - 1.0)   # stricter than 25 % of scale
    assert math.isclose(doc["gain"], 1 - doc["extended_error"] / doc["baseline_error"], abs_tol=2e-4)
    assert doc["gain"] >= 0.3
    causes = [r["cause"] for r in doc["ranking"]]
    assert sorted(causes) == sorted(["none", "ground_effect", "imu_delay", "battery_sag", "com_offset", "weak_motor",
                                     "thrust_scale", "rotational_damping", "motor_deadzone"])
    assert all({"cause", "parameters", "gain", "score"} <= set(r) for r in doc["ranking"])
    # per channel: the vertical channel improves most for a thrust factor
    pc = doc["per_channel"]
    assert pc["vert_acc_m_s2"]["gain"] > 0.5
    assert pc["vert_acc_m_s2"]["extended_rms"] < pc["vert_acc_m_s2"]["baseline_rms"]
    # the extended model, read back by the plant's own loader
    fx = Effects.load(doc["effects_file"])
    assert fx.names == ("thrust_scale",) and math.isclose(fx.thrust_scale, doc["parameters"]["scale"], rel_tol=1e-5)
    # the report a control engineer reads, with its plots
    md = (rep / "report.md").read_text()
    assert "thrust_scale" in md and "Residual tests" in md
    for png in ("residuals_time.png", "residuals_regimes.png", "lags_crosscorr.png", "whiteness.png", "ranking.png"):
        assert (rep / png).stat().st_size > 5000
    assert "baseline" in doc["residual_tests"] and "extended" in doc["residual_tests"]


def test_the_effects_file_is_accepted_by_quadhil_simulate(flight_case, tmp_path):
    out = tmp_path / "d.json"
    assert main(["diagnose", str(flight_case.path), "--json", str(out), "--quiet"]) == 0
    eff = json.loads(out.read_text())["effects_file"]
    assert main(["simulate", "--inputs", str(flight_case.path), "--effects-file", eff,
                 "--out", str(tmp_path / "sim.csv")]) == 0


def test_same_input_gives_the_same_bytes(flight_case, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["diagnose", str(flight_case.path), "--json", str(a), "--quiet", "--effects-out", str(tmp_path / "e.toml")]) == 0
    assert main(["diagnose", str(flight_case.path), "--json", str(b), "--quiet", "--effects-out", str(tmp_path / "e.toml")]) == 0
    assert a.read_bytes() == b.read_bytes()


def test_bench_json_has_the_contract_keys_and_the_fitted_motor(tmp_path):
    case = bench_case(11, "idle_current", tmp_path)
    out = tmp_path / "b.json"
    assert main(["diagnose", str(case.path), "--json", str(out), "--report", str(tmp_path / "r"), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    for k in KEYS:
        assert k in doc
    assert doc["family"] == "bench" and doc["cause"] == "idle_current"
    assert abs(doc["parameters"]["idle_a"] - case.parameters["idle_a"]) <= 0.25 * case.parameters["idle_a"]
    assert abs(doc["constants"]["R_ohm"] - case.extra["R"]) < 0.1 * case.extra["R"]   # constants refitted with the cause
    assert (tmp_path / "r" / "bench_residuals.png").exists()
    assert "[idle_current]" in (tmp_path / "r" / "effects.toml").read_text()
