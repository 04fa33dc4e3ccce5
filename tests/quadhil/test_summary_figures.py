"""summary.py measures the thesis's figures over the right windows, with the thesis's sign.

The flights here are synthetic: the scenario's references plus error signals we put in, so the
expected figure is known exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadhil.scenario import load_scenario, parse_scenario, windows
from quadhil.summary import errors, summarize, wrap_deg, yaw_task_deg


def synthetic_flight(scenario, *, dt=0.01, seed=0, noise_deg=0.0, noise_m=0.0):
    """A flight CSV's columns that follow the scenario's references exactly (plus noise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, scenario.duration_s - 1e-9, dt)
    refs = scenario.references(t)
    n = t.size
    f = {
        "t_s": t,
        "ref_roll_deg": refs["roll_deg"], "ref_pitch_deg": refs["pitch_deg"],
        "ref_yaw_rate_dps": refs["yaw_rate_dps"], "ref_height_m": refs["height_m"],
    }
    yaw_task = wrap_deg(np.cumsum(refs["yaw_rate_dps"] * np.diff(t, prepend=t[0])))
    f["roll_deg"] = refs["roll_deg"] + noise_deg * rng.standard_normal(n)
    f["pitch_deg"] = refs["pitch_deg"] + noise_deg * rng.standard_normal(n)
    f["yaw_deg"] = wrap_deg(yaw_task + noise_deg * rng.standard_normal(n))
    f["height_est_m"] = refs["height_m"] + noise_m * rng.standard_normal(n)
    sonar = np.full(n, np.nan)
    sonar[::7] = refs["height_m"][::7]
    ir = np.full(n, np.nan)
    ir[::4] = refs["height_m"][::4]
    f["height_sonar_m"], f["height_ir_m"] = sonar, ir
    for k in range(1, 5):
        f[f"code_{k}"] = np.full(n, 196.0)
    f["vdd_v"] = np.full(n, 11.0)
    f["x_m"] = np.zeros(n)
    f["y_m"] = np.zeros(n)
    f["z_m"] = refs["height_m"].copy()
    f["roll_true_deg"] = refs["roll_deg"].copy()
    f["pitch_true_deg"] = refs["pitch_deg"].copy()
    f["yaw_true_deg"] = yaw_task.copy()
    for k in range(1, 5):
        f[f"omega_{k}_rad_s"] = np.full(n, 212.7)
    return f


def test_a_perfect_flight_has_zero_error_on_every_figure():
    sc = load_scenario("default")
    s = summarize(synthetic_flight(sc), sc)
    for name, fig in s["thesis_figures"].items():
        assert fig["windows"] > 0, name
        assert fig["value"] == pytest.approx(0.0, abs=1e-9), name
        assert fig["pass"] is True


def test_roll_error_is_task_minus_sensor_and_only_static_windows_count():
    sc = load_scenario("default")
    f = synthetic_flight(sc)
    t = f["t_s"]
    # The vehicle reads 0.6 deg less roll than asked everywhere: error = task - sensor = +0.6.
    f["roll_deg"] = f["roll_deg"] - 0.6
    # A 9 deg excursion during take-off (transient) and 0.5 s after the roll +2 step (settling):
    f["roll_deg"][(t > 2.0) & (t < 3.0)] += 9.0
    f["roll_deg"][(t >= 9.0) & (t < 9.5)] -= 9.0
    s = summarize(f, sc)
    fig = s["thesis_figures"]["roll_static_deg"]
    assert fig["value"] == pytest.approx(0.6, abs=1e-9)
    assert s["axes"]["roll"]["static"]["sensor"]["mean"] == pytest.approx(0.6, abs=1e-9)
    # An excursion 1.6 s after the step is inside the window (settle_s = 1.5 s ends at 10.5).
    f["roll_deg"][(t >= 10.6) & (t < 10.7)] -= 0.7
    s = summarize(f, sc)
    assert s["thesis_figures"]["roll_static_deg"]["value"] == pytest.approx(1.3, abs=1e-9)
    assert s["thesis_figures"]["roll_static_deg"]["pass"] is False
    assert "roll +2 deg" in s["thesis_figures"]["roll_static_deg"]["worst_window"]


def test_yaw_error_wraps_across_plus_minus_180():
    sc = load_scenario("yaw-tracking")  # its full turn takes the task through +-180
    f = synthetic_flight(sc)
    task = yaw_task_deg(f)
    assert task.max() > 170 and task.min() < -170
    f["ref_yaw_deg"] = task              # the firmware's own yaw task, as a run records it
    f["yaw_deg"] = wrap_deg(task - 1.5)  # sensor lags the task by 1.5 deg, wrapped
    e = errors(f)["sensor"]["yaw"]
    assert np.allclose(e, 1.5)
    s = summarize(f, sc)
    assert s["thesis_figures"]["yaw_tracking_deg"]["value"] == pytest.approx(1.5, abs=1e-9)


def test_yaw_task_is_the_integral_of_the_rate_reference():
    sc = load_scenario("default")
    f = synthetic_flight(sc)
    f.pop("ref_yaw_deg", None)
    task = yaw_task_deg(f)
    t = f["t_s"]
    # default: +15 deg/s for 4 s from t = 33, hold, -15 deg/s for 4 s from t = 39.5
    assert task[np.searchsorted(t, 38.0)] == pytest.approx(60.0, abs=0.2)
    assert task[np.searchsorted(t, 45.0)] == pytest.approx(0.0, abs=0.2)


def test_height_figure_only_counts_low_static_hover():
    sc = load_scenario("default")
    f = synthetic_flight(sc)
    t = f["t_s"]
    # 3 cm error at the 0.5 m hover: not the thesis's low-hover figure
    f["height_est_m"][(t >= 6.5) & (t < 13.0)] -= 0.03
    s = summarize(f, sc)
    assert s["thesis_figures"]["height_low_static_m"]["value"] == pytest.approx(0.0, abs=1e-9)
    assert s["axes"]["height"]["static"]["sensor"]["max_abs"] == pytest.approx(0.03, abs=1e-9)
    # sensor reading 1.5 cm high while holding 0.10 m: error -1.5 cm, figure 1.5 cm
    f["height_est_m"][(t >= 51.0) & (t < 52.0)] += 0.015
    s = summarize(f, sc)
    fig = s["thesis_figures"]["height_low_static_m"]
    assert fig["value"] == pytest.approx(0.015, abs=1e-9)
    low = [w for w in s["windows"] if w["axis"] == "height" and w["label"] == "low hover 0.10 m"][0]
    assert low["sensor"]["mean"] < 0


def test_truth_figures_are_reported_beside_the_sensor_ones():
    sc = load_scenario("hover")
    f = synthetic_flight(sc)
    f["roll_true_deg"] = f["roll_true_deg"] + 0.25
    s = summarize(f, sc)
    assert s["thesis_figures"]["roll_static_deg"]["value"] == pytest.approx(0.0, abs=1e-9)
    assert s["thesis_figures"]["roll_static_deg"]["truth_value"] == pytest.approx(0.25, abs=1e-9)


def test_sensor_height_without_an_estimate_is_the_tilt_compensated_samples():
    sc = load_scenario("hover")
    f = synthetic_flight(sc)
    del f["height_est_m"]
    f["roll_deg"] = np.full_like(f["t_s"], 10.0)
    f["ref_roll_deg"] = f["roll_deg"].copy()
    slant = 0.5 / np.cos(np.radians(10.0))
    f["height_sonar_m"] = np.where(np.isfinite(f["height_sonar_m"]), slant, np.nan)
    f["height_ir_m"] = np.where(np.isfinite(f["height_ir_m"]), slant, np.nan)
    s = summarize(f, sc)
    assert s["axes"]["height"]["static"]["sensor"]["max_abs"] == pytest.approx(0.0, abs=1e-9)


def test_windows_skip_settle_time_after_a_step_and_transients():
    sc = parse_scenario(
        """
        settle_s = 1.0
        [[segment]]
        kind = "transient"
        duration_s = 2.0
        height_m = [0.0, 0.5]
        [[segment]]
        duration_s = 4.0
        [[segment]]
        duration_s = 3.0
        roll_deg = 3.0
        """,
        "t.toml",
    )
    w = {(x.segment, x.axis): x for x in windows(sc)}
    assert not any(seg == 0 for seg, _ in w)              # transient: no windows
    assert w[(1, "roll")].t0_s == 3.0                      # after take-off every axis settles
    assert w[(2, "roll")].t0_s == 7.0 and w[(2, "roll")].ref == 3.0   # the roll step settles
    assert w[(2, "pitch")].t0_s == 6.0                     # pitch did not step: counted at once
    assert all(x.kind == "static" for x in w.values())


def test_stick_flights_take_their_windows_from_the_recorded_references():
    from quadhil.summary import windows_from_references

    t = np.arange(0.0, 10.0, 0.01)
    f = {
        "t_s": t,
        "ref_roll_deg": np.where(t < 4.0, 0.0, 3.0),
        "ref_pitch_deg": np.zeros_like(t),
        "ref_yaw_rate_dps": np.where((t >= 6.0) & (t < 9.0), 10.0, 0.0),
        "ref_height_m": np.linspace(0.0, 1.0, t.size),   # a moving throttle: no height window
    }
    w = windows_from_references(f, settle_s=1.0)
    roll = [x for x in w if x.axis == "roll"]
    assert [(x.t0_s, round(x.t1_s, 6), x.ref) for x in roll] == [(1.0, 4.0, 0.0), (5.0, 10.0, 3.0)]
    yaw = [x for x in w if x.axis == "yaw"]
    assert [(x.kind, x.t0_s) for x in yaw] == [("static", 1.0), ("tracking", 7.0)]
    # the last yaw stretch (9.0 .. 10.0) is shorter than the settle time: dropped
    assert not [x for x in w if x.axis == "height"]


def test_a_flight_without_a_scenario_is_measured_on_its_recorded_references():
    sc = load_scenario("steps")
    f = synthetic_flight(sc)
    f["roll_deg"] = f["roll_deg"] + 0.3
    s = summarize(f, None)
    assert s["scenario"] is None and s["segments"] == []
    assert s["thesis_figures"]["roll_static_deg"]["value"] == pytest.approx(0.3, abs=1e-9)
