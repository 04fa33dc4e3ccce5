"""The natural mistakes of a first hour with `quadhil`: clean errors, no half-written run
directory, help that lists what ships, a printout that says what it measured."""

from __future__ import annotations

import numpy as np
import pytest

import quadhil.run as run_mod
from quadhil.cli import main
from quadhil.scenario import load_scenario, shipped
from quadhil.summary import figure_lines, summarize
from tests.quadhil.test_summary_figures import synthetic_flight

SHORT = ["hover", "--duration", "0.3", "--quiet", "--no-plots"]


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_out_under_a_file_is_a_one_line_error_with_exit_2(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert main(["run", *SHORT, "--out", str(tmp_path / "afile" / "run")]) == 2
    line = _one_line_error(capsys)
    assert "afile" in line and "cannot create the run directory" in line
    assert main(["view", str(tmp_path), "--out", str(tmp_path / "afile" / "v")]) == 2


def test_ctrl_c_before_the_flight_leaves_no_run_directory_behind(tmp_path, monkeypatch, capsys):
    def interrupt(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_mod, "fly", interrupt)
    monkeypatch.chdir(tmp_path)
    assert main(["run", *SHORT]) == 130
    assert not any((tmp_path / "runs").iterdir())
    assert "interrupted" in capsys.readouterr().err
    given = tmp_path / "given"
    given.mkdir()                                         # an empty --out the user made: kept, empty
    assert main(["run", *SHORT, "--out", str(given)]) == 130
    assert given.is_dir() and not any(given.iterdir())


def test_ctrl_c_while_writing_keeps_what_the_flight_wrote(tmp_path, monkeypatch, capsys):
    def interrupt(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_mod, "write_run", interrupt)
    assert main(["run", *SHORT, "--out", str(tmp_path / "r")]) == 130
    assert (tmp_path / "r" / "flight.csv").stat().st_size > 0 and (tmp_path / "r" / "capture.qcap").exists()
    assert "holds the flight" in capsys.readouterr().err


def test_run_help_names_every_shipped_scenario(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in shipped():
        assert name in text, name
    assert "sticks-hover" in text


def test_hil_help_explains_every_argument(capsys):
    with pytest.raises(SystemExit):
        main(["hil", "--help"])
    lines = capsys.readouterr().out.splitlines()
    for arg in ("scenario", "--duration S", "--seed SEED"):
        row = next(i for i, ln in enumerate(lines) if ln.strip().startswith(arg))
        text = lines[row].strip()[len(arg):].strip() or lines[row + 1].strip()
        assert len(text) > 10, (arg, text)


def test_quadhil_help_is_a_command(capsys):
    assert main(["help"]) == 0
    assert "commands:" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["help", "run"])
    assert exc.value.code == 0 and "--duration" in capsys.readouterr().out


def test_the_printout_echoes_the_effect_explains_truth_and_counts_the_writing(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", *SHORT, "--out", str(out), "--effect", "ground_effect:rotor_radius_m=0.3"]) == 0
    text = capsys.readouterr().out
    assert "effects ground_effect:rotor_radius_m=0.3" in text
    assert "truth: the same against the simulation's true state" in text
    assert "the rest writing the files" in text
    wall = float(text.split(" s flown in ")[1].split(" s wall")[0])
    flight = float(text.split("the flight ")[1].split(" s,")[0])
    assert wall > flight                                     # the wall figure includes the writing


def _cut(flight, t1):
    keep = flight["t_s"] < t1
    return {k: v[keep] for k, v in flight.items()}


def test_a_shorter_duration_says_which_figures_were_cut_off_not_that_they_do_not_exist():
    sc = load_scenario("default")
    f = _cut(synthetic_flight(sc), 10.0)
    s = summarize(f, sc, run={"duration_s": 10.0})
    assert s["scoring"]["windows_not_reached"] > 0
    assert set(s["scoring"]["figures_not_reached"]) == {"yaw_tracking_deg", "height_low_static_m"}
    text = "\n".join(figure_lines(s))
    assert "no window in this scenario" not in text
    assert "height_low_static_m    not reached" in text and "the first 10 s of the scenario's 60 s" in text
    hover = load_scenario("hover")                       # a figure the scenario never has
    s = summarize(synthetic_flight(hover), hover, run={"duration_s": hover.duration_s})
    assert "height_low_static_m    no window in this scenario" in "\n".join(figure_lines(s))


def test_a_longer_duration_says_the_tail_past_the_scenario_is_not_scored():
    sc = load_scenario("hover")
    f = synthetic_flight(sc)
    n = f["t_s"].size
    longer = {k: np.concatenate([v, v[-1:].repeat(500)]) for k, v in f.items()}
    longer["t_s"] = np.arange(n + 500) * 0.01
    s = summarize(longer, sc, run={"duration_s": sc.duration_s + 5.0})
    assert s["scoring"]["unscored_s"] == pytest.approx(5.0)
    assert "the last 5 s flown" in "\n".join(figure_lines(s))
    exact = summarize(f, sc, run={"duration_s": sc.duration_s})
    assert not [ln for ln in figure_lines(exact) if "scored:" in ln]
    # as a real run's rows are: stamped at the cycle's acquisition, the last cycle unfinished
    # when the flight ends, so the rows stop up to a cycle before the scenario's end
    real = {k: v[:-1] for k, v in f.items()}
    real["t_s"] = real["t_s"] - 0.0089132
    s = summarize(real, sc, run={"duration_s": sc.duration_s})
    assert s["scoring"]["windows_cut_short"] == 0
    assert not [ln for ln in figure_lines(s) if "scored:" in ln]
