"""When the data cannot show a cause, the diagnosis says so instead of guessing."""

from __future__ import annotations

from quadhil.diagnose.cli import run
from quadhil.diagnose.report import to_json
from tests.quadhil.hidden_cases import fly_flight_cases


def test_ground_effect_without_a_low_height_segment_is_reported_as_not_identifiable(tmp_path):
    # ground effect hidden, but the flight never goes below 0.5 m: the effect is ~1 % there
    cases = fly_flight_cases([(1, "ground_effect"), (2, "ground_effect")], tmp_path, 20.0, low_segments=False)
    for case in cases:
        doc = to_json(run(case.path), None)
        assert doc["cause"] == "none"
        assert any("no low-height segment" in n and "ground_effect" in n for n in doc["identifiability"])
