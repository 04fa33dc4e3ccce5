"""The firmware's IMU receiver: the RX interrupt of the IMU UART, parsing MT messages byte by byte.

    PREAMBLE BID MID LEN DATA[LEN] CHECKSUM            (firmware/mt_protocol.py)

One state per field (HUNT for the preamble, then BID, MID, LEN, DATA, CHECKSUM). A preamble
tells the main cycle (firmware/tasks.py) that a frame begins: the cycle's acquisition opens
there. A complete MTData message posts the frame's attitude to the main cycle; any other valid
message goes to the IMU set-up while it runs (firmware/imu_setup.py). A false preamble or a
damaged message does not lose the bytes behind it: the receiver rescans from the byte after
the preamble (facts.md: a robust reader never drops a whole frame's worth because of a stray
0xFA); a damaged MTData message is an IMU error of its cycle.

The PC-side decoder of the same stream is peripherals/mtdata_stream.py, another program.
"""

from __future__ import annotations

from typing import Callable, Final

from mypy_extensions import mypyc_attr

from firmware.cycle_record import ST_ERROR, ST_NEW
from firmware.imu_setup import ImuSetup
from firmware.mcu.uart import RxParser
from firmware.mt_protocol import BID, MAX_LEN, MID_MTDATA, MTDATA_LEN, PREAMBLE
from firmware.scheduler import Scheduler

# parser states: the field the next byte belongs to
HUNT: Final = 0                  # looking for a preamble
AT_BID: Final = 1
AT_MID: Final = 2
AT_LEN: Final = 3
AT_DATA: Final = 4
AT_CHECKSUM: Final = 5

# what a frame posts to the main cycle: (status, roll, pitch, yaw in Q20 deg, preamble time)
Frame = tuple[int, int, int, int, int]


def _s32(d: list[int], i: int) -> int:
    """The big-endian int32 at d[i:i + 4] (int.from_bytes(..., "big", signed=True))."""
    v = d[i] << 24 | d[i + 1] << 16 | d[i + 2] << 8 | d[i + 3]
    return v - (1 << 32) if v >= 1 << 31 else v


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class ImuReceiver(RxParser):
    """The parser (the IMU UART's rx_parser). `on_preamble(t, isr_exit) -> posted` is the main cycle's frame start; `on_frame`
    is posted with a Frame when a message ends (at the ISR's exit)."""

    def __init__(self, sched: Scheduler, on_preamble: Callable[[int, int], bool],
                 on_frame: Callable[[int, Frame], None], setup: ImuSetup | None = None) -> None:
        self.sched: Scheduler = sched
        self.on_preamble: Callable[[int, int], bool] = on_preamble
        self.on_frame: Callable[[int, Frame], None] = on_frame
        self.setup: ImuSetup | None = setup
        self.state = HUNT
        self.length = 0              # LEN of the message being parsed
        self.mid = 0
        self.sum = 0                 # of BID.. so far
        # the bytes of the message being parsed from its preamble (the data are raw[4:]), with
        # their times, for a rescan
        self.raw: list[int] = []
        self.raw_t: list[int] = []
        self.t_preamble = 0
        # counters
        self.bad = 0                 # damaged messages (checksum) and frames given up
        self.other = 0               # valid messages that are not the MTData the cycle takes
        self.junk = 0                # bytes outside any message

    def rx(self, t: int, entry: int, exit_: int, b: int) -> bool:
        """The RX ISR for one byte. Returns True when it posted an event (the UART then ends its
        batch)."""
        s = self.state
        if s == AT_DATA:                 # the common case first (12 of 17 bytes)
            self.sum += b
            raw = self.raw
            raw.append(b)
            self.raw_t.append(t)
            if len(raw) - 4 >= self.length:
                self.state = AT_CHECKSUM
            return False
        if s == HUNT:
            if b == PREAMBLE:
                self.state = AT_BID
                self.t_preamble = t
                self.raw = [b]
                self.raw_t = [t]
                return self.on_preamble(t, exit_)
            self.junk += 1
            return False
        self.raw.append(b)
        self.raw_t.append(t)
        if s == AT_BID:
            if b == BID:
                self.state = AT_MID
                self.sum = b
                return False
            return self._resync(exit_, False)
        self.sum += b
        if s == AT_MID:
            self.mid = b
            self.state = AT_LEN
            return False
        if s == AT_LEN:
            if b > MAX_LEN:              # not a message this firmware takes (0xFF: extended length)
                return self._resync(exit_, False)
            self.length = b
            self.state = AT_DATA if b else AT_CHECKSUM
            return False
        # AT_CHECKSUM: the low byte of the sum of BID..checksum must be 0
        self.state = HUNT
        if (self.sum & 0xFF) != 0:
            return self._resync(exit_, True)
        if self.mid != MID_MTDATA or self.length != MTDATA_LEN:
            self.other += 1
            setup = self.setup
            if setup is not None and setup.step is not None:
                return setup.reply(exit_, self.mid, bytes(self.raw[4:4 + self.length]))
            return False
        d = self.raw
        now = self.sched.now
        self.sched.at(exit_ if exit_ > now else now, self.on_frame,
                      (ST_NEW, _s32(d, 4), _s32(d, 8), _s32(d, 12), self.t_preamble))
        return True

    def quiet(self) -> int:
        """Bytes the parser will only store: the rest of a message's data but its last byte (the
        last one moves the parser to the checksum: it goes through rx)."""
        if self.state == AT_DATA:
            return self.length - (len(self.raw) - 4) - 1
        return 0

    def bulk(self, times: list[int], data: list[int]) -> None:
        """What rx does for each of these data bytes (AT_DATA, not the last), at once."""
        self.sum += sum(data)
        self.raw.extend(data)
        self.raw_t.extend(times)

    def abandon(self) -> None:
        """Give up the message under way (the main cycle's IMU watchdog): it counts as damaged."""
        self.state = HUNT
        self.bad += 1

    def _resync(self, exit_: int, bad_frame: bool) -> bool:
        """A false preamble or a damaged message: rescan from the byte after the preamble."""
        raw, times = self.raw, self.raw_t
        self.state = HUNT
        posted = False
        if bad_frame:
            self.bad += 1
            if self.mid == MID_MTDATA:
                now = self.sched.now
                self.sched.at(exit_ if exit_ > now else now, self.on_frame, (ST_ERROR, 0, 0, 0, self.t_preamble))
                posted = True
        j = -1
        for i in range(1, len(raw)):
            if raw[i] == PREAMBLE:
                j = i
                break
        self.junk += j if j > 0 else len(raw)
        if j < 0:
            return posted
        for i in range(j, len(raw)):
            posted = self.rx(times[i], exit_, exit_, raw[i]) or posted
        return posted
