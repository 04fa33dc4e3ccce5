"""The screening of a long flight (quadhil/diagnose/screen.py) counts a window's residual over
the rows the diagnosis itself would fit (candidates.prepare's mask): rows still settling after
the start, near the ground or at idle, and rows whose windows reach across a gap in time are
left out by both alike."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from plant.params import load_params
from quadhil.diagnose import candidates as cd
from quadhil.diagnose import flight as fl
from quadhil.diagnose import screen
from tests.quadhil import hidden_cases as H

P = load_params()


def test_the_screening_uses_the_rows_the_diagnosis_fits(tmp_path):
    [case] = H.fly_flight_cases([(4242, "none")], tmp_path, seconds=20.0)
    whole = fl.load(case.path)
    # a stretch of 0.5 s lost from the table (a gap in t) and 1 s with the motors idle
    keep = np.ones(whole.n, bool)
    keep[900:950] = False
    codes = whole.codes.copy()
    codes[1400:1500] = 5.0
    flt = replace(whole, t=whole.t[keep], angles_raw=whole.angles_raw[keep], codes=codes[keep],
                  vdd=whole.vdd[keep], sonar=whole.sonar[keep], ir=whole.ir[keep], lines=whole.lines[keep])
    prep = cd.prepare(flt, P)
    _, _, _, ok = screen._chunk(flt, P, 0, flt.n, {}, 2 * P.R_P)
    # the diagnosis also needs every lane finite: the imu_delay lanes read up to 8 rows ahead
    tail = int(cd.GRID["imu_delay"][-1])
    assert not ok[:int(fl.SETTLE_S / fl.ROW_S)].any()
    gap, idle = 900, 1350
    lag = max(fl.LAG_HEIGHT, fl.LAG_ANGLE)
    assert not ok[gap - lag: gap + lag].any() and not ok[idle + fl.LAG_ANGLE: idle + 100 - fl.LAG_ANGLE].any()
    assert ok.sum() > flt.n // 2
    assert np.array_equal(ok[:-tail - fl.JOIN_REACH], prep.valid[:-tail - fl.JOIN_REACH])
    assert not (prep.valid & ~ok).any()
