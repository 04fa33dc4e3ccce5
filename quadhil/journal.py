"""A run's files written as the flight goes, and SIGINT/SIGTERM as an orderly stop.

`RunJournal` appends to flight.csv, capture.qcap and trace.csv after every step of the flight
(each progress call: 1 s of virtual time flown at full speed, one 20 ms step when paced or
published). Each append is one os.write of whole lines or whole records, straight to the OS, so
a kill -9 leaves files that end at the last step: `quadhil decode`, `replay` and `diagnose` read
them as a shorter flight. When the flight ends (or is stopped) `quadhil run` completes them,
each to a temporary name renamed over the journal's, so the bytes of a finished run are those
of a run without a journal and a kill -9 during that writing leaves the journal's file or the
finished one, never half of either: flight.csv from the lines the steps wrote, with the rows
that changed since made again (finish_flight_csv); the capture encoded anew, all at once (its
records in time order across the UARTs and the device streams after them, which appending as
the flight goes cannot give: the journal's has each step's records, device items included, so
that a kill -9 keeps them); trace.csv kept when it is the final one (trace_final).

`StopOnSignal` turns the first SIGINT or SIGTERM into a flag that the journal's step raises as
`Interrupted` between two steps (the flight stops at a cycle boundary, its rows whole); a second
signal raises at once."""

from __future__ import annotations

import csv
import io
import os
import signal
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hil.capture import (CLOCK_MCLK, FIRMWARE_BINARY, FIRMWARE_TASK_MODEL, UART_STREAMS, CaptureWriter,
                         DeviceStreamWriter, UartLogRecorder)
from quadbase.tables import table_lines

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal; exit code 128 + its number (130 SIGINT, 143 SIGTERM)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.exit_code = 128 + signum


class StopOnSignal:
    """While entered, SIGINT and SIGTERM set `signum`; check() raises Interrupted once set."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:       # asked twice: the user means now
            raise Interrupted(signum)
        self.signum = signum

    def check(self) -> None:
        if self.signum is not None:
            raise Interrupted(self.signum)

    def __enter__(self) -> "StopOnSignal":
        for s in SIGNALS:
            self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, old in self._old.items():
            signal.signal(s, old)


def capture_meta(emu: Any) -> dict:
    """What a replay must know of the session that no stream carries: which firmware ran (the
    task model, or a binary on the emulated CPU) and the task model's timing (a load model that
    drops cycles must drop the same ones in the replay)."""
    import dataclasses

    cfg = getattr(getattr(emu, "firmware", None), "cfg", None)
    if cfg is None:
        return {"firmware": FIRMWARE_BINARY}
    return {"firmware": FIRMWARE_TASK_MODEL, "task_config": dataclasses.asdict(cfg)}



# trace.csv's line as csv.writer writes the record (t_cycles, event, cycle, value): ints and an
# event name that needs no quoting (firmware/trace.py Trace.write_csv writes the same bytes)
_TRACE_HEAD = "t_cycles,t_s,event,cycle,value\r\n"
_TRACE_LINE = "%s,%.9f,%s,%s,%s\r\n"
_NEEDS_QUOTES = frozenset(',"\r\n')


def trace_text(records: list, hz: int) -> str:
    """The trace.csv lines of records (sorted by time), as Trace.write_csv writes them."""
    if any(_NEEDS_QUOTES.intersection(e) for e in {r[1] for r in records}):
        buf = io.StringIO()
        csv.writer(buf).writerows([t, f"{t / hz:.9f}", e, c, v] for t, e, c, v in records)
        return buf.getvalue()
    return "".join([_TRACE_LINE % (t, t / hz, e, c, v) for t, e, c, v in records])


class RunJournal:
    """flight.csv, capture.qcap and trace.csv of `emu` in `out`, appended by step().

    columns(rows) turns emulation rows into flight-CSV columns (quadhil.run.flight_columns).
    The flight.csv lines and the columns they were made of are kept: at the end of the flight
    finish_flight_csv writes them again, only the rows that changed since made anew."""

    def __init__(self, out: Path, emu: Any, columns: Callable[[list], dict], mclk_hz: int,
                 stop: StopOnSignal | None = None) -> None:
        self.emu, self.columns, self.stop, self.hz = emu, columns, stop, mclk_hz
        streams = {u: UART_STREAMS.get(u, u.lower()) for u in sorted(emu.uart_log)}
        self.capture = CaptureWriter(out / "capture.qcap", CLOCK_MCLK, mclk_hz=mclk_hz, durable=True,
                                     meta=capture_meta(emu))
        self.uarts = UartLogRecorder(self.capture, emu, streams, getattr(emu, "uart_bauds", {}) or {})
        if getattr(emu, "devices", None) is not None:       # the device side (hil/device_log.py)
            self.uarts.also(DeviceStreamWriter(self.capture, emu.devices))
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
        self._csv = os.open(out / "flight.csv", flags, 0o644)
        self._trace = os.open(out / "trace.csv", flags, 0o644)
        self._rows = self._records = 0
        self._names: list[str] | None = None      # flight.csv's header, once written
        self._lines: list[str] = []               # its rows as written
        self._written: list[dict] = []            # the columns of each step's rows
        self._in_order, self._t_last = True, 0     # every step's records after the last step's
        os.write(self._trace, _TRACE_HEAD.encode())
        self.t_s = 0.0

    def step(self, t_s: float) -> None:
        """Append what the flight made up to virtual time t_s, then stop if a signal came."""
        self.t_s = t_s
        self.uarts.drain(int(round(t_s * self.hz)))
        rows = self.emu.rows[self._rows:]
        if rows:
            cols = self.columns(rows)
            lines = list(table_lines(list(cols.values())))
            head = ""
            if self._names is None:
                self._names = list(cols)
                head = ",".join(cols) + "\n"
            os.write(self._csv, (head + "".join(lines)).encode())
            self._lines += lines
            self._written.append(cols)
            self._rows += len(rows)
        records = self.emu.trace.records[self._records:]
        if records:
            records = sorted(records, key=lambda r: r[0])
            self._in_order = self._in_order and records[0][0] >= self._t_last
            self._t_last = records[-1][0]
            os.write(self._trace, trace_text(records, self.hz).encode())
            self._records += len(records)
        if self.stop is not None:
            self.stop.check()

    def trace_final(self) -> bool:
        """Whether trace.csv already holds the bytes Trace.write_csv would write: every record,
        and each step's records (sorted by time, as write_csv sorts them all) at or after the
        previous step's, so that the steps' sorts make the whole one (a stable sort: ties keep
        their order either way). Then the run need not write it again."""
        return self._in_order and self._records == len(self.emu.trace.records)

    def finish_flight_csv(self, columns: dict, path: Path) -> None:
        """flight.csv of the whole flight (`columns`, cut to what was flown) to path.tmp, renamed
        over path: the lines the steps wrote, but each row whose values changed since its step
        (the emulation puts a SONAR reading into the row of its ping, ~70 ms back) made again.
        Columns other than the steps' (a caller's own) are written afresh."""
        names = list(columns)
        n = len(columns[names[0]]) if names else 0
        arrays = [np.asarray(columns[k], dtype=np.float64) for k in names]
        if names != self._names or n > len(self._lines):
            lines = list(table_lines(arrays))
        else:
            lines = self._lines[:n]
            changed = np.zeros(n, dtype=bool)
            for k, a in zip(names, arrays):
                was = np.concatenate([np.asarray(c[k], dtype=np.float64) for c in self._written])[:n]
                changed |= a.view(np.int64) != was.view(np.int64)   # bit for bit: -0.0 is not 0.0
            idx = np.flatnonzero(changed)
            for i, line in zip(idx.tolist(), table_lines([a[idx] for a in arrays])):
                lines[i] = line
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            fh.write(",".join(names) + "\n")
            fh.writelines(lines)
        os.replace(tmp, path)

    def close(self) -> None:
        if self._csv >= 0:
            self.capture.close()
            os.close(self._csv)
            os.close(self._trace)
            self._csv = self._trace = -1
