"""`python -m quadhil run` ends its process at once after the run (quadhil.cli.entry: os._exit once
its output is flushed): what it printed, its files and plots and its exit code are all there."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
FILES = ("flight.csv", "capture.qcap", "trace.csv", "summary.json", "scenario.toml", "effects.toml",
         "roll.png", "pitch.png", "yaw.png", "height.png", "motors.png")


def test_a_run_through_a_pipe_prints_everything_and_writes_every_file(tmp_path):
    out = tmp_path / "r"
    r = subprocess.run([sys.executable, "-m", "quadhil", "run", "hover", "--duration", "0.5", "--quiet",
                        "--out", str(out)], env=ENV, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == str(out) and "0.5 s flown" in lines[1]
    assert lines[-1].startswith("  (figures: max |task - sensor|")      # the last line, flushed
    assert all((out / f).is_file() for f in FILES)
    assert json.loads((out / "summary.json").read_text())["run"]["duration_s"] == 0.5


def test_other_commands_and_bad_input_exit_as_before(tmp_path):
    r = subprocess.run([sys.executable, "-m", "quadhil", "run", "--seed", "-1"], env=ENV,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and "error" in r.stderr
    r = subprocess.run([sys.executable, "-m", "quadhil", "help"], env=ENV, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0 and "commands:" in r.stdout
