"""Real-time pacing: virtual time locked to the wall clock, at a speed factor.

Inside the model time is integer MCLK cycles and the wall clock never appears (design.md). At the
edge, when a real link is attached, the run must not outpace the board or tool on the other end:
`Pacer.wait_until(v_s)` holds the caller until wall time reaches `anchor + v_s / speed`.

- **Drift correction.** Every target is computed from the one anchor, never from the previous
  sleep, so sleep errors do not accumulate: the long-run rate is exact.
- **Lateness and jitter.** For every deadline, lateness = wall time when the wait returned minus
  the target (>= 0 when on time up to the OS wake-up; large when the caller's own work overran).
  `stats()` reports count, mean, p50, p99, max and the standard deviation (jitter).
- **Falling behind.** If the caller is later than `max_lag_s` (the PC was busy), the anchor is
  moved ("slip"), so the run does not burst to catch up; slips are counted and reported.
- `speed` 1 = real time, 0.5 = half speed, 0 = as fast as possible (no waiting at all).

Sleeping: `time.sleep` to within `spin_s` of the target, then a short busy-wait, so deadlines
are met to tens of microseconds on an idle Linux host rather than to the ~1 ms timer slack.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Pacer:
    speed: float = 1.0
    max_lag_s: float = 0.2            # later than this: re-anchor instead of bursting
    spin_s: float = 0.0015            # busy-wait the last 1.5 ms before a deadline
    clock: object = time.perf_counter  # a monotonic clock in s (perf_counter: ns resolution)
    _anchor_wall: float | None = None
    _anchor_v: float = 0.0
    lateness_s: list[float] = field(default_factory=list)
    slips: int = 0
    slipped_s: float = 0.0

    @property
    def realtime(self) -> bool:
        return self.speed > 0

    def start(self, v_s: float = 0.0) -> None:
        """Anchor virtual time v_s at now."""
        self._anchor_wall = self.clock()
        self._anchor_v = v_s

    def target(self, v_s: float) -> float:
        """Wall time (of `clock`) at which virtual time v_s is due."""
        if self._anchor_wall is None:
            self.start(v_s)
        return self._anchor_wall + (v_s - self._anchor_v) / self.speed

    def wait_until(self, v_s: float, *, record: bool = True) -> float:
        """Block until virtual time v_s is due; return its lateness in s (0 if speed is 0)."""
        if self.speed <= 0:
            return 0.0
        tgt = self.target(v_s)
        now = self.clock()
        if tgt - now > self.spin_s:
            time.sleep(tgt - now - self.spin_s)
        while True:
            now = self.clock()
            if now >= tgt:
                break
        late = now - tgt
        if late > self.max_lag_s:
            # behind by more than we may catch up in a burst: slip the anchor, count it
            self.slips += 1
            self.slipped_s += late
            self._anchor_wall += late
        if record:
            self.lateness_s.append(late)
        return late

    def wait_io(self, v_s: float, fds: list[int]) -> bool:
        """Block until virtual time v_s is due or one of `fds` is readable, whichever is first.
        Returns True if input is ready (then the deadline may not have come yet). With speed 0
        it only polls the fds. Lateness of this deadline is not recorded (the caller decides)."""
        import select

        if self.speed <= 0:
            if not fds:
                return False
            r, _, _ = select.select(fds, [], [], 0)
            return bool(r)
        tgt = self.target(v_s)
        while True:
            left = tgt - self.clock()
            if left <= 0:
                return False
            if left > self.spin_s:
                if fds:
                    r, _, _ = select.select(fds, [], [], left - self.spin_s)
                    if r:
                        return True
                else:
                    time.sleep(left - self.spin_s)
            else:
                if fds:
                    r, _, _ = select.select(fds, [], [], 0)
                    if r:
                        return True

    def virtual_now(self) -> float:
        """The virtual time the wall clock is at now (s)."""
        if self._anchor_wall is None or self.speed <= 0:
            return self._anchor_v
        return self._anchor_v + (self.clock() - self._anchor_wall) * self.speed

    def lateness_at(self, v_s: float) -> float:
        """How late the caller is for virtual time v_s right now (no waiting)."""
        if self.speed <= 0:
            return 0.0
        return self.clock() - self.target(v_s)

    def stats(self) -> dict:
        return lateness_stats(self.lateness_s) | {"speed": self.speed, "slips": self.slips,
                                                   "slipped_s": round(self.slipped_s, 6)}


def lateness_stats(late_s) -> dict:
    """Summary of a list of lateness values in seconds, reported in ms."""
    a = np.asarray(late_s, dtype=float)
    if a.size == 0:
        return {"deadlines": 0}
    return {
        "deadlines": int(a.size),
        "lateness_mean_ms": round(float(a.mean()) * 1e3, 4),
        "lateness_p50_ms": round(float(np.percentile(a, 50)) * 1e3, 4),
        "lateness_p99_ms": round(float(np.percentile(a, 99)) * 1e3, 4),
        "lateness_max_ms": round(float(a.max()) * 1e3, 4),
        "jitter_std_ms": round(float(a.std()) * 1e3, 4),
    }


def add_speed_argument(parser, default: float | None = None) -> None:
    """The --speed option every run takes (docs/hil.md)."""
    parser.add_argument(
        "--speed", type=float, default=default,
        help="virtual seconds per wall second: 1 real time, 0.5 half speed, 0 as fast as possible "
        "(default: 1 when a real link or ground station is attached, else 0)",
    )


def raise_priority(mode: str = "nice") -> str:
    """Ask the OS to schedule this process ahead of batch work, as HIL rigs do.

    mode "rt": SCHED_FIFO priority 10 (needs root or CAP_SYS_NICE; every wait in hil/ blocks in
    select() or sleep, and the pacer re-anchors after 0.2 s behind, so it cannot hog a core for
    long); "nice": nice -10 under the normal scheduler; "none": leave it. Falls back from rt to
    nice to none and returns what it got.
    """
    import os

    if mode == "rt":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            return "rt"
        except (OSError, AttributeError):
            mode = "nice"
    if mode == "nice":
        try:
            os.nice(-10)
            return "nice"
        except OSError:
            pass
    return "none"


def add_priority_argument(parser) -> None:
    parser.add_argument("--priority", choices=("rt", "nice", "none"), default="nice",
                        help="scheduling while paced: rt = SCHED_FIFO 10, nice = nice -10 (default), none")


class gc_paused:
    """Keep Python's cyclic garbage collector out of a paced loop: a full collection can stall
    for milliseconds, which a 100 Hz link sees as a late frame. The objects made before the loop
    are frozen (never scanned again); collection resumes when the loop ends. The loops in hil/
    make few reference cycles, so memory stays flat without it for runs of hours."""

    def __enter__(self):
        import gc

        self._was = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        return self

    def __exit__(self, *exc):
        import gc

        gc.unfreeze()
        if self._was:
            gc.enable()


def wakeup_baseline(seconds: float = 2.0, period_s: float = 0.0005, priority: str = "rt") -> dict:
    """How late this host wakes a sleeping process that does nothing else: the floor under any
    paced loop's lateness (CPU steal on a VM, other real-time work). Same waits as the HIL loops:
    select()/sleep to each deadline of a fixed anchor."""
    got = raise_priority(priority)
    p = Pacer(speed=1.0, spin_s=0.0)
    p.start(0.0)
    n = max(1, int(seconds / period_s))
    with gc_paused():
        for k in range(1, n + 1):
            p.wait_io(k * period_s, [])
            p.lateness_s.append(p.clock() - p.target(k * period_s))
    return lateness_stats(p.lateness_s) | {"priority": got, "period_ms": period_s * 1e3}


if __name__ == "__main__":   # python -m hil.pacing SECONDS: print the host's wakeup baseline as JSON
    import json
    import sys

    print(json.dumps(wakeup_baseline(float(sys.argv[1]) if len(sys.argv) > 1 else 2.0)))
