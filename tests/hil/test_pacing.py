"""Pacing: virtual time locked to the wall clock, without drift, at any speed."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hil.pacing import Pacer

# paced against the wall clock: .ci/run runs these apart from the parallel workers
pytestmark = pytest.mark.realtime


@pytest.mark.parametrize("speed", [1.0, 0.5, 2.0])
def test_virtual_time_runs_at_the_speed_factor_without_drift(speed):
    p = Pacer(speed=speed)
    p.start(0.0)
    anchor = p.target(0.0)
    back = []
    for k in range(1, 41):                      # 40 IMU periods of 10 ms
        time.sleep(0.002)                       # the caller's own work between deadlines
        p.wait_until(k * 0.010)
        back.append(time.perf_counter())
    # virtual k x 10 ms is due at anchor + k x 10 ms / speed: never earlier, and on time
    # (a host stall only makes a few late)
    excess = np.array([r - (anchor + (k + 1) * 0.010 / speed) for k, r in enumerate(back)])
    assert excess.min() >= 0
    assert np.median(excess) < 0.001
    s = p.stats()
    assert s["deadlines"] == 40 and s["slips"] == 0
    assert s["lateness_p50_ms"] < 1.0           # measured ~0.01 ms; the tail is the host's (docs/hil.md)


def test_sleep_errors_do_not_accumulate():
    # deadlines every 1 ms: each sleep wakes ~50 us late; from a fixed anchor that never adds up,
    # where chained sleeps would drift by 300 x 50 us = 15 ms
    p = Pacer(speed=1.0)
    p.start(0.0)
    for k in range(1, 301):
        p.wait_until(k * 0.001)
    late = np.asarray(p.lateness_s)
    # the least lateness of a window is what drift would raise (a host stall only adds outliers)
    assert abs(late[-100:].min() - late[:100].min()) < 0.0005


def test_a_stall_slips_the_anchor_instead_of_bursting():
    p = Pacer(speed=1.0, max_lag_s=0.05)
    p.start(0.0)
    p.wait_until(0.01)
    time.sleep(0.15)                            # the PC was busy for 150 ms
    late = p.wait_until(0.02)
    assert late > 0.1 and p.slips == 1
    # afterwards the deadlines are paced again, not all due at once
    t = time.perf_counter()
    p.wait_until(0.05)
    back = time.perf_counter()
    assert p.target(0.05) - p.target(0.02) == pytest.approx(0.03)
    assert back >= p.target(0.05) and back - t >= 0.029


def test_speed_zero_never_waits():
    p = Pacer(speed=0.0)
    t = time.perf_counter()
    for k in range(1000):
        p.wait_until(k * 1.0)
    assert time.perf_counter() - t < 0.05
