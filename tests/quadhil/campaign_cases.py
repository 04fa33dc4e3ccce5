"""Small campaigns for the campaign tests (short flights: the default test run stays short)."""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from quadhil.campaign import extra_missing

ROOT = Path(__file__).resolve().parents[2]

NO_EXTRA = "the campaign extra is not installed: pip install '.[test,campaign]' runs these tests"
# a test that flies a campaign (or reaches a Dask scheduler) in a module that mostly needs no extra
needs_extra = pytest.mark.skipif(bool(extra_missing()), reason=NO_EXTRA)


def campaign_extra(module: str | None = None) -> Any:
    """Skip the calling test module when the campaign extra (pyproject.toml: dask, distributed,
    pyarrow) is not installed, as after the README's `pip install '.[test]'`; else `module`
    imported (e.g. "pyarrow.parquet")."""
    if extra_missing():
        pytest.skip(NO_EXTRA, allow_module_level=True)
    return importlib.import_module(module) if module else None


# 16 flights of 2 s: a grid, seeded draws of a tunable, the IMU noise and an effect, and an Izz
# three times the thesis's, more than Ixx + Iyy: no rigid body has it, so those 8 flights must
# be rows with their error, not a lost campaign
SMALL = """\
name = "small"
seed = 5
scenario = "hover"
duration_s = 2.0
[grid]
"param_scale.m" = [0.95, 1.05]
"param_scale.Izz" = [1.0, 3.0]
[random]
draws = 4
"tunable.KP_ROLL" = { uniform = [12.0, 16.0] }
"sensor.imu_noise_deg" = { uniform = [0.01, 0.1] }
"effect.battery_sag.internal_resistance_ohm" = { uniform = [0.0, 0.2] }
"""

# 8 flights of 6 s: long enough to kill something in the middle
SLOW = """\
name = "slow"
seed = 9
scenario = "hover"
duration_s = 6.0
[grid]
"param.VDD" = [10.6, 10.8, 11.0, 11.2]
[random]
draws = 2
"sensor.sonar_noise_cm" = { uniform = [0.5, 2.0] }
"""


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(text, encoding="utf-8")
    return p


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    return e


def campaign_cmd(spec: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "quadhil", "campaign", str(spec), "--out", str(out), *extra]


def records(out: Path) -> list[Path]:
    return sorted((out / "flights").glob("[0-9]*.json"))


def wait_for(cond, timeout_s: float, what: str, poll_s: float = 0.05):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


def kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL a process started with start_new_session=True and everything in its group."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        pass
