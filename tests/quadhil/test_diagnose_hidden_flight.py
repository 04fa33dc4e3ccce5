"""Issue 7's acceptance over hidden flight cases: the diagnosis sees only the CSV.

54 cases in three chunks (each chunk: every flight effect twice and clean data twice, flown at
once with plant.batch by the test's own controller, with sensor noise and turbulence; see
tests/quadhil/hidden_cases.py and docs/diagnose.md "Hidden cases"). Every chunk must meet the
issue's thresholds on its own: right cause >= 90 %, `none` on every clean case, every fitted
parameter within 25 % (imu_delay within one row, weak_motor the right motor), gain >= 0.3
wherever an effect was hidden.
"""

from __future__ import annotations

import json

import pytest

from quadhil.diagnose.cli import run
from quadhil.diagnose.report import to_json
from tests.quadhil import hidden_cases as H


@pytest.mark.slow
@pytest.mark.parametrize("chunk", [0, 1, 2])
def test_hidden_flight_effects_are_found_with_their_parameters_and_gain(chunk, tmp_path):
    specs = H.flight_specs(2, seed0=500 + 18 * chunk)
    assert {c for _, c in specs} == set(H.FLIGHT_CAUSES)
    cases = H.fly_flight_cases(specs, tmp_path, seconds=30.0)
    docs = [to_json(run(c.path), None) for c in cases]
    s = H.summarise(cases, docs)
    print(json.dumps(s, indent=1, default=str))
    assert s["accuracy"] >= 0.9, s["wrong"]
    assert s["clean_none"] == s["clean_cases"] == 2
    assert s["parameters_within"] == s["parameters_checked"], s["worst_parameter_error"]
    assert s["gains_below_0_3"] == 0, s["min_gain_hidden"]
    for c, d in zip(cases, docs):
        if c.cause == "none":
            assert d["gain"] == 0.0 and d["parameters"] == {}
