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


def test_a_plain_hover_never_gives_a_confident_wrong_cause(tmp_path):
    """In a hover at one height with no manoeuvres, thrust_scale, battery_sag and
    motor_deadzone look alike and damping / delay barely show: the diagnosis must name the hidden
    cause, or list it as not separated from the one it names, or say `none` with a note that
    this flight cannot identify it."""
    causes = ["motor_deadzone", "thrust_scale", "battery_sag", "rotational_damping", "imu_delay"]
    cases = fly_flight_cases([(1 + i, c) for i, c in enumerate(causes)], tmp_path, 20.0, manoeuvres=False)
    for case in cases:
        doc = to_json(run(case.path), None)
        notes = " ".join(doc["identifiability"])
        ok = (doc["cause"] == case.cause or case.cause in doc["not_separated_from"]
              or (doc["cause"] == "none" and case.cause in notes and "not identifiable" in notes))
        assert ok, (case.cause, doc["cause"], doc["not_separated_from"], doc["identifiability"])
        if doc["cause"] != case.cause and doc["cause"] != "none":
            assert doc["not_separated_from"], doc
