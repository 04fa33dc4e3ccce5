"""Small scripted devices for the MCU-model tests (test helpers, not product code)."""

from __future__ import annotations

from collections import deque

from peripherals.bus import VehicleTruth
from peripherals.xsens_protocol import build_mtdata_codes


class ScriptedUart:
    """A bus.UartDevice that sends given bytes at given completion times and records what it gets."""

    def __init__(self, items=(), baud: float | None = None):
        self.q = deque(sorted(items))
        self.got: list[tuple[int, int]] = []
        if baud is not None:
            self.baud = baud

    def add(self, t: int, data: bytes, spacing: int) -> None:
        for i, b in enumerate(data):
            self.q.append((t + i * spacing, b))

    def next_tx_time(self):
        return self.q[0][0] if self.q else None

    def pop_tx(self, t):
        tt, b = self.q.popleft()
        assert tt == t
        return b

    def rx(self, t, b):
        self.got.append((t, b))


def mtdata_schedule(starts, t_byte: int, span: int, angles=(0, 0, 0), corrupt: set[int] = frozenset()):
    """(time, byte) items of MTData frames whose preamble start bits are at `starts`, the 17
    bytes spread as the MTi-G does (last byte complete at start + span)."""
    items = []
    for n, s in enumerate(starts):
        frame = bytearray(build_mtdata_codes(*angles))
        if n in corrupt:
            frame[-1] ^= 0x55
        for j, b in enumerate(frame):
            items.append((s + round(j * (span - t_byte) / 16) + t_byte, b))
    return items


class ConstTruth:
    def __init__(self, z=0.5, roll=0.0, pitch=0.0, yaw=0.0):
        self.v = (z, roll, pitch, yaw)

    def at(self, t):
        z, r, p, y = self.v
        return VehicleTruth(t, 0.0, 0.0, z, r, p, y, 0.0, 0.0, 0.0, (200.0, 200.0, 200.0, 200.0))


class Pulses:
    """A bus.PinSource: a pulse of `width` cycles every `period` cycles from `start` (until `stop`)."""

    def __init__(self, start: int, period: int, width: int, stop: int | None = None):
        self.start, self.period, self.width, self.stop = start, period, width, stop

    def _edges_from(self, k):
        while True:
            r = self.start + k * self.period
            if self.stop is not None and r >= self.stop:
                return
            yield (r, 1)
            yield (r + self.width, 0)
            k += 1

    def next_edge(self, after):
        k = max(0, (after - self.start) // self.period - 1)
        for e in self._edges_from(k):
            if e[0] > after:
                return e
        return None

    def level(self, t):
        if t < self.start or (self.stop is not None and t >= self.stop):
            return 0
        return 1 if (t - self.start) % self.period < self.width else 0


class Volts:
    def __init__(self, v):
        self.v = v
        self.asked: list[int] = []

    def voltage(self, t):
        self.asked.append(t)
        return self.v
