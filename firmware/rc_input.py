"""The RC input: the receiver's five pulses as the control law takes them, once per cycle.

On the board the five channels are read from the PWM-input captures of TIM1..TIM5
(firmware/pins.py): ICBR holds the last pulse width in ticks of 1 us. A new RC set is one where
every channel has captured a new pulse since the last complete set (the receiver staggers its
five pulses over up to 10 ms of each 20 ms frame, so a set often straddles two cycles).

In place of the captures the machine can be fed from outside through its one input that is no
device (peripherals/bus.py `InputFeed`, docs/peripherals.md):
- references (roll deg, pitch deg, yaw rate dps, height m), fed to the control law as the
  thesis's simulator fed them: as the pulse widths the controller's RC decode maps back onto
  them (firmware/controller.py: ref = (pulse - 1500) x max / 500 for the sticks, (pulse - 1000)
  x zmax / 1000 for the height), 1 us resolution, mode switch on (2000 us); while the controller
  is arming, throttle low;
- recorded RC pulses (5 widths in us, receiver order, and the rc status), replayed exactly where
  the captures would be (hil/replay.py).
Receiver order: throttle, roll, pitch, yaw, mode.
"""

from __future__ import annotations

from typing import Any, Callable, Final

from mypy_extensions import mypyc_attr

from firmware import tunables
from firmware.cycle_record import ST_NEW, ST_NONE, CycleRecord
from firmware.mcu.tim import Tim
from peripherals.bus import FEED_RC_PULSES, FEED_REFERENCES, InputFeed
from quadbase.rounding import round_half_even

ARMING_PULSES: tuple[int, int, int, int, int] = (1000, 1500, 1500, 1500, 2000)   # throttle low, switch on
_ATT_MAX: Final = tunables.BY_NAME["REF_ATT_MAX"].id
_YAWR_MAX: Final = tunables.BY_NAME["REF_YAWR_MAX"].id
_Z_MAX: Final = tunables.BY_NAME["REF_Z_MAX"].id


def stick_pulse(v: float, vmax: float) -> int:
    """A stick reference as the pulse width (us) the controller's RC decode maps back onto it."""
    return min(2000, max(1000, 1500 + round_half_even(500 * v / vmax))) if vmax > 0 else 1500


def height_pulse(z: float, zmax: float) -> int:
    """A height reference as the throttle pulse width (us) the controller maps back onto it."""
    return min(2000, max(1000, 1000 + round_half_even(1000 * z / zmax))) if zmax > 0 else 1000


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class RcInput:
    def __init__(self, tims: list[Tim], tick_hz: int, mclk_hz: int) -> None:
        self.tims: list[Tim] = tims
        self.tick_hz: int = tick_hz
        self.mclk_hz: int = mclk_hz
        self.counts: list[int] = [0] * len(tims)   # each timer's captures at the last complete set
        self.references: Callable[[float], Any] | None = None
        self.pulses: Callable[[float], Any] | None = None

    def attach_feed(self, feed: InputFeed | None) -> None:
        """Feed the RC input from outside (None: back to the captures)."""
        self.references = self.pulses = None
        if feed is None:
            return
        if feed.kind == FEED_REFERENCES:
            self.references = feed.at
        elif feed.kind == FEED_RC_PULSES:
            self.pulses = feed.at
        else:
            raise ValueError(f"input feed of kind {feed.kind!r}: expected {FEED_REFERENCES!r} or {FEED_RC_PULSES!r}")

    def read(self, t: int, rec: CycleRecord, ctrl: Any) -> tuple[int, ...]:
        """The RC set at control start (receiver order) into rec.rc_us and rec.rc_status."""
        rc: tuple[int, ...]
        refs = self.references
        if refs is not None:
            ref = tuple(refs(t / self.mclk_hz))
            rc = self._from_references(ref, ctrl)
            rec.references = ref
            rc_status = ST_NEW
        elif self.pulses is not None:
            pulses, rc_status = self.pulses(t / self.mclk_hz)
            rc = tuple(pulses)
        else:
            rc_list: list[int] = []
            counts: list[int] = []
            fresh = True
            tick_hz = self.tick_hz
            for i, tim in enumerate(self.tims):
                if tim.pin is None:
                    fresh = False
                    rc_list.append(0)
                    counts.append(0)
                    continue
                ticks = tim.regs.read("ICBR")
                rc_list.append(ticks * 1_000_000 // tick_hz)
                counts.append(tim.captures)
                if tim.captures <= self.counts[i]:
                    fresh = False
            if fresh:
                self.counts = counts
            rc = tuple(rc_list)
            rc_status = ST_NEW if fresh else ST_NONE
        rec.rc_us = rc
        rec.rc_status = rc_status
        return rc

    def _from_references(self, ref: tuple[Any, ...], ctrl: Any) -> tuple[int, int, int, int, int]:
        if ctrl.mode == 0:
            return ARMING_PULSES
        p = ctrl.params
        roll, pitch, yawrate, z = ref
        max_att_deg: float = p[_ATT_MAX] / (1 << 20)
        max_rate_dps: float = p[_YAWR_MAX] / (1 << 16)
        max_z_m: float = p[_Z_MAX] / (1 << 16)
        return (height_pulse(z, max_z_m), stick_pulse(roll, max_att_deg), stick_pulse(pitch, max_att_deg),
                stick_pulse(yawrate, max_rate_dps), 2000)
