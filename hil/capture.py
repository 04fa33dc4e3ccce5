"""Captures: timestamped serial bytes, append-only and crash-safe (docs/capture-format.md).

A capture is what a logic analyser on each UART would have seen: one record per chunk of bytes,
stamped with the stream (a named UART, e.g. "imu" or "pc"), the direction seen from the board
(into it or out of it) and the time. The emulator stamps with MCLK cycles (quadbase/timebase.py,
so a replay is exact); a capture of real links stamps with the host's monotonic clock in ns.

Layout (all little-endian):

    file    = MAGIC record*
    MAGIC   = 89 'Q' 'C' 'A' 'P' 0D 0A 1A       (PNG-style: catches text-mode mangling)
    record  = SYNC(2) kind(u8) flags(u8) length(u32) payload[length] crc32(u32)

The CRC32 (zlib) covers kind, flags, length and payload. A reader that meets a bad CRC or a bad
length skips forward to the next SYNC and reports the skipped bytes; a torn last record (the
writer killed mid-write) is reported as a truncated tail, never raised. So after kill -9 a
capture reads back up to its last complete record.

Kinds: 1 header (JSON), 2 stream declaration (JSON), 3 data, 4 event (link lost/restored...).
Data payload: t(i64) stream_id(u8) direction(u8) [n(u32) offsets u32 x n if flags & 1] bytes;
t is the time the first byte completed; offsets give each byte's time after t (flag bit 0),
otherwise all bytes are stamped t (a host read: the instant read() returned them). Format
version 1 had no n: the count was implied by the length (n = len / 5); version 2 states it, and
the reader reads both.

A file that does not start with MAGIC is a raw dump (`cat /dev/ttyUSB0 > f.bin`): read as one
"imu" stream whose timing is rebuilt from the MTi-G's 100 Hz output (one MTData frame per 10 ms).
"""

from __future__ import annotations

import bisect
import json
import os
import struct
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from firmware import pins
from peripherals.mtdata_stream import decode_buffer
from peripherals.xsens_protocol import MTDATA_FRAME_LEN
from quadbase.errors import InputError
from quadbase.timebase import DEFAULT_MCLK_HZ

MAGIC = b"\x89QCAP\r\n\x1a"
SYNC = b"\xa5\x5a"
FORMAT_VERSION = 2   # 2: a data record with byte times states their count; device streams
#                      (hil/device_log.py) and the firmware's task timing in the header's meta
READ_VERSIONS = (1, 2)
# the header's meta.firmware: what ran the session (replay feeds a binary's session from its telemetry)
FIRMWARE_TASK_MODEL = "task model"
FIRMWARE_BINARY = "binary"
MAGIC_BITS_TOLERATED = 4     # a damaged magic followed by valid records is still a capture

KIND_HEADER = 1
KIND_STREAM = 2
KIND_DATA = 3
KIND_EVENT = 4
KINDS = {KIND_HEADER: "header", KIND_STREAM: "stream", KIND_DATA: "data", KIND_EVENT: "event"}

FLAG_BYTE_TIMES = 0x01

# direction as seen from the board (the MCU): bytes a device sends it / bytes it sends
TO_BOARD = 0
FROM_BOARD = 1
DIRECTIONS = {TO_BOARD: "to_board", FROM_BOARD: "from_board"}
DIRECTION_CODES = {v: k for k, v in DIRECTIONS.items()}

CLOCK_MCLK = "mclk"                      # t in MCLK cycles (emulator), header carries mclk_hz
CLOCK_HOST_NS = "host_monotonic_ns"      # t in ns of time.monotonic_ns() (real links)
CLOCK_REBUILT = "rebuilt_100hz_ns"       # raw dump: t in ns rebuilt from the IMU's 10 ms cadence

_PRE = struct.Struct("<2sBBI")           # sync, kind, flags, length
_CRC = struct.Struct("<I")
_DATA = struct.Struct("<qBB")            # t, stream id, direction
_EVENT = struct.Struct("<qB")            # t, stream id (255 = the whole capture)
_COUNT = struct.Struct("<I")             # version 2: the number of byte offsets (= data bytes)
MAX_PAYLOAD = 1 << 24                    # a length above 16 MiB is corruption, not data
NO_STREAM = 255

# Default stream names and where their bytes go (a capture of a real link reads only one side).
KNOWN_STREAMS = {"imu": TO_BOARD, "rc": TO_BOARD, "pc": FROM_BOARD, "pc_cmd": TO_BOARD}


def _frame(kind: int, flags: int, payload: bytes) -> bytes:
    pre = _PRE.pack(SYNC, kind, flags, len(payload))
    crc = zlib.crc32(payload, zlib.crc32(pre[2:]))
    return pre + payload + _CRC.pack(crc)


# A data record's kind, flags and length with its payload's head (t, stream id, direction), in
# one pack: what _frame and _DATA make in two, for the writers that encode many records at once.
_DATA_PRE = struct.Struct("<BBIqBB")
_TIMED_PRE = struct.Struct("<BBIqBBI")   # ... then the count of byte times (flags bit 0)


def data_record(t: int, sid: int, direction: int, data: bytes) -> bytes:
    """One whole data record without byte times: the bytes CaptureWriter.write writes for it."""
    body = _DATA_PRE.pack(KIND_DATA, 0, _DATA.size + len(data), t, sid, direction) + data
    return SYNC + body + _CRC.pack(zlib.crc32(body))


def timed_records(sid: int, direction: int, t: np.ndarray, data: bytes,
                  starts: np.ndarray, ends: np.ndarray) -> list[bytes]:
    """The whole data records, with byte times, of the chunks [starts[i], ends[i]) of one stream's
    bytes `data` completed at times `t` (non-decreasing): the bytes CaptureWriter.write writes
    for each, the offsets of all of them converted at once."""
    if not starts.size:
        return []
    lens = ends - starts
    offs = t[starts[0]:ends[-1]] - np.repeat(t[starts], lens)
    if offs.min() < 0 or offs.max() > 0xFFFFFFFF:
        raise ValueError("byte times must be >= the first and within 2^32 clock units of it")
    ob = offs.astype("<u4").tobytes()
    base = int(starts[0])
    out = []
    for a, n, t0 in zip(starts.tolist(), lens.tolist(), t[starts].tolist()):
        k = a - base
        body = (_TIMED_PRE.pack(KIND_DATA, FLAG_BYTE_TIMES, _DATA.size + _COUNT.size + 5 * n, t0, sid, direction, n)
                + ob[4 * k:4 * (k + n)] + data[a:a + n])
        out.append(SYNC + body + _CRC.pack(zlib.crc32(body)))
    return out


class CaptureWriter:
    """Append records to a capture file.

    clock       CLOCK_MCLK (emulator; give mclk_hz) or CLOCK_HOST_NS (real links)
    durable     True: every record goes to the OS at once (os.write, no user-space buffer), so a
                kill -9 loses nothing already written; use it for real links. False: buffered,
                flushed every `flush_bytes` and at close (the emulator, where speed matters).
    """

    def __init__(
        self,
        path: str | Path,
        clock: str = CLOCK_MCLK,
        *,
        mclk_hz: int | None = None,
        durable: bool | None = None,
        flush_bytes: int = 1 << 16,
        meta: dict | None = None,
    ):
        if clock not in (CLOCK_MCLK, CLOCK_HOST_NS, CLOCK_REBUILT):
            raise ValueError(f"unknown capture clock {clock!r}")
        if clock == CLOCK_MCLK and not mclk_hz:
            mclk_hz = DEFAULT_MCLK_HZ
        self.path = Path(path)
        self.clock = clock
        self.durable = (clock == CLOCK_HOST_NS) if durable is None else durable
        self._flush_bytes = flush_bytes
        self._buf = bytearray()
        self._ids: dict[str, int] = {}
        self._streams: dict[str, dict] = {}
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as exc:
            raise InputError(f"cannot create capture: {exc.strerror}", where=str(path)) from None
        header = {"format": "quadhil-capture", "version": FORMAT_VERSION, "clock": clock}
        if clock == CLOCK_MCLK:
            header["mclk_hz"] = int(mclk_hz)
        if meta:
            header["meta"] = meta
        self._emit(MAGIC + _frame(KIND_HEADER, 0, json.dumps(header, sort_keys=True).encode()))
        self._sync_out()

    # -- streams ------------------------------------------------------------------------------
    def declare_stream(self, name: str, *, baud: int | None = None, **info) -> int:
        """Name a stream (its id is assigned here); baud and free-form info go into the record."""
        if name in self._ids:
            return self._ids[name]
        if len(self._ids) >= NO_STREAM:
            raise ValueError("a capture holds at most 255 streams")
        sid = len(self._ids)
        rec = {"id": sid, "name": name}
        if baud:
            rec["baud"] = int(baud)
        rec.update(info)
        self._ids[name] = sid
        self._streams[name] = rec
        self._emit(_frame(KIND_STREAM, 0, json.dumps(rec, sort_keys=True).encode()))
        return sid

    # -- records ------------------------------------------------------------------------------
    def write(
        self,
        t: int,
        stream: str,
        direction: int | str,
        data: bytes | bytearray | memoryview,
        times: Sequence[int] | None = None,
    ) -> None:
        """One chunk of bytes of `stream` going `direction` (TO_BOARD/FROM_BOARD or its name).

        t       time the first byte completed (clock units); without `times`, every byte's time
        times   optional absolute time of each byte (non-decreasing, >= t, len == len(data))
        """
        if not data:
            return
        sid = self._ids.get(stream)
        if sid is None:
            sid = self.declare_stream(stream)
        d = DIRECTION_CODES[direction] if isinstance(direction, str) else int(direction)
        data = bytes(data)
        if times is not None:
            if len(times) != len(data):
                raise ValueError(f"{len(times)} byte times for {len(data)} bytes")
            ts = np.asarray(times, dtype=np.int64)
            self._emit(timed_records(sid, d, ts, data, np.zeros(1, dtype=np.int64),
                                     np.full(1, ts.size, dtype=np.int64))[0])
        else:
            self._emit(data_record(int(t), sid, d, data))
        self._sync_out()

    def stream_id(self, name: str) -> int:
        """The id of a stream (declared here, without baud or info, if it was not)."""
        sid = self._ids.get(name)
        return self.declare_stream(name) if sid is None else sid

    def write_encoded(self, records: Sequence[bytes]) -> None:
        """Whole records made by data_record or timed_records for this writer's stream ids, in
        file order: many records encoded at once cost a fraction of a write() each."""
        if records:
            self._emit(b"".join(records))
            self._sync_out()

    def event(self, t: int, event: str, stream: str | None = None, **detail) -> None:
        """A link event (e.g. "link_lost", "link_restored", "overrun") at time t."""
        sid = NO_STREAM if stream is None else self._ids.get(stream)
        if sid is None:
            sid = self.declare_stream(stream)  # type: ignore[arg-type]
        body = {"event": event}
        body.update(detail)
        self._emit(_frame(KIND_EVENT, 0, _EVENT.pack(int(t), sid) + json.dumps(body, sort_keys=True).encode()))
        self._sync_out()

    # -- output -------------------------------------------------------------------------------
    def _emit(self, blob: bytes) -> None:
        self._buf += blob

    def _sync_out(self) -> None:
        if self.durable or len(self._buf) >= self._flush_bytes:
            self.flush()

    def flush(self) -> None:
        """Hand everything written so far to the OS (survives a kill -9 of this process)."""
        data = bytes(self._buf)
        self._buf.clear()
        while data:
            n = os.write(self._fd, data)
            data = data[n:]

    def close(self) -> None:
        if self._fd >= 0:
            self.flush()
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> "CaptureWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------
# reading


@dataclass(frozen=True, slots=True)
class Record:
    t: int                                   # time of the first byte (clock units of the header)
    stream: str
    direction: str                           # "to_board" or "from_board"
    data: bytes
    offset: int                              # byte offset of the record in the file
    times: tuple[int, ...] | None = None     # per-byte times when the writer gave them

    def byte_times(self) -> list[int]:
        return list(self.times) if self.times is not None else [self.t] * len(self.data)


@dataclass(frozen=True, slots=True)
class Event:
    t: int
    stream: str | None
    event: str
    detail: dict
    offset: int


@dataclass
class Damage:
    """What the reader could not read: skipped regions (offset, length, reason) and a torn tail."""

    skipped: list[tuple[int, int, str]] = field(default_factory=list)
    truncated_tail: tuple[int, int] | None = None      # (offset, length) of an incomplete record
    bad_records: int = 0
    # what the reader had to assume to go on (a damaged magic, header or stream record): each
    # is said in words, so nothing is reinterpreted silently
    assumed: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.skipped and self.truncated_tail is None and not self.assumed

    @property
    def bytes_lost(self) -> int:
        return sum(n for _, n, _ in self.skipped) + (self.truncated_tail[1] if self.truncated_tail else 0)

    def summary(self) -> dict:
        return {
            "ok": self.ok,
            "bad_records": self.bad_records,
            "bytes_lost": self.bytes_lost,
            "skipped": [{"offset": o, "length": n, "reason": r} for o, n, r in self.skipped],
            "truncated_tail": None if self.truncated_tail is None
            else {"offset": self.truncated_tail[0], "length": self.truncated_tail[1]},
            "assumed": list(self.assumed),
        }

    def describe(self) -> str:
        if self.ok:
            return "capture intact"
        parts = []
        if self.skipped:
            o, n, r = self.skipped[0]
            parts.append(f"{len(self.skipped)} damaged region(s), {sum(x[1] for x in self.skipped)} bytes "
                         f"skipped (first at byte offset {o}: {r})")
        if self.truncated_tail:
            parts.append(f"truncated tail: {self.truncated_tail[1]} bytes at byte offset {self.truncated_tail[0]} "
                         "(an incomplete last record)")
        parts += [f"assumed: {a}" for a in self.assumed]
        return "; ".join(parts)


@dataclass
class Capture:
    path: str
    header: dict
    streams: dict[str, dict]                 # name -> stream record (id, name, baud, ...)
    records: list[Record]
    events: list[Event]
    damage: Damage
    raw: bool = False                        # True for a raw dump with rebuilt timing

    @property
    def clock(self) -> str:
        return self.header.get("clock", "")

    def seconds(self, t: int) -> float:
        """Clock units -> seconds."""
        if self.clock == CLOCK_MCLK:
            return t / self.header["mclk_hz"]
        return t / 1e9

    def stream_records(self, stream: str, direction: str | None = None) -> list[Record]:
        return [r for r in self.records if r.stream == stream and (direction is None or r.direction == direction)]

    def stream_bytes(self, stream: str, direction: str | None = None) -> tuple[bytes, list[int]]:
        """All bytes of one stream (and direction) in file order, and the time of each byte."""
        data = bytearray()
        times: list[int] = []
        for r in self.stream_records(stream, direction):
            data += r.data
            times += r.byte_times()
        return bytes(data), times


def read_capture(path: str | Path) -> Capture:
    """Read a capture (or a raw dump). Never raises on damage: see Capture.damage.

    Raises InputError only when the file cannot be opened.
    """
    p = Path(path)
    try:
        blob = p.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot open capture: {exc.strerror}", where=str(path)) from None
    if not blob.startswith(MAGIC):
        if MAGIC.startswith(blob) and blob:
            # a file killed before its header was written out completely
            dmg = Damage(truncated_tail=(0, len(blob)))
            return Capture(str(p), {"clock": CLOCK_HOST_NS}, {}, [], [], dmg)
        flipped = sum(bin(a ^ b).count("1") for a, b in zip(blob[:len(MAGIC)], MAGIC))
        if len(blob) > len(MAGIC) and (flipped <= MAGIC_BITS_TOLERATED or _any_valid_record(blob, len(MAGIC))) \
                and _any_valid_record(blob, len(MAGIC)):
            # a capture whose first bytes were hit: its records say what it is
            cap = parse_capture(blob, str(p))
            cap.damage.assumed.insert(0, f"the magic number at byte offset 0 is damaged ({flipped} bit(s) differ): "
                                         "read as a capture, since valid capture records follow it")
            return cap
        return _read_raw(str(p), blob)
    return parse_capture(blob, str(p))


def parse_capture(blob: bytes, path: str = "<bytes>") -> Capture:
    """Parse the bytes of a capture file (starting with MAGIC)."""
    damage = Damage()
    header: dict = {}
    by_id: dict[int, dict] = {}
    records: list[Record] = []
    events: list[Event] = []
    pos = len(MAGIC)
    end = len(blob)
    pre_size, crc_size = _PRE.size, _CRC.size
    skip_from: int | None = None
    skip_reason = ""
    layouts_guessed: set[int] = set()

    def resync(at: int, reason: str) -> int:
        nonlocal skip_from, skip_reason
        if skip_from is None:
            skip_from, skip_reason = at, reason
        damage.bad_records += 1
        nxt = blob.find(SYNC, at + 1)
        return end if nxt < 0 else nxt

    while pos < end:
        if end - pos < pre_size:
            if blob[pos:pos + 2] == SYNC[: end - pos] or blob[pos:pos + 2] == SYNC:
                damage.truncated_tail = (pos, end - pos)
                break
            pos = resync(pos, "no record sync")
            continue
        sync, kind, flags, length = _PRE.unpack_from(blob, pos)
        if sync != SYNC:
            pos = resync(pos, "no record sync")
            continue
        if kind not in KINDS or length > MAX_PAYLOAD:
            pos = resync(pos, f"bad record kind {kind} or length {length}")
            continue
        stop = pos + pre_size + length + crc_size
        if stop > end:
            # a record that runs past the end: torn by a crash if nothing valid follows it
            nxt = blob.find(SYNC, pos + 1)
            if nxt < 0 or not _any_valid_record(blob, nxt):
                damage.truncated_tail = (pos, end - pos)
                break
            pos = resync(pos, "record runs past a later valid record")
            continue
        payload = blob[pos + pre_size: pos + pre_size + length]
        (crc,) = _CRC.unpack_from(blob, stop - crc_size)
        if zlib.crc32(payload, zlib.crc32(blob[pos + 2: pos + pre_size])) != crc:
            pos = resync(pos, "CRC mismatch")
            continue
        if skip_from is not None:
            damage.skipped.append((skip_from, pos - skip_from, skip_reason))
            skip_from = None
        try:
            if kind == KIND_DATA:
                t, sid, d = _DATA.unpack_from(payload)
                body = payload[_DATA.size:]
                times = None
                if flags & FLAG_BYTE_TIMES:
                    version = header.get("version")
                    if version is None:
                        # no header read (yet, or lost): the layout that fits this record, the
                        # current writer's first
                        version = 2 if len(body) >= 4 and len(body) - 4 == 5 * _COUNT.unpack_from(body)[0] else 1
                        layouts_guessed.add(version)
                    if version >= 2:
                        (n,) = _COUNT.unpack_from(body)
                        body = body[_COUNT.size:]
                    else:                       # version 1: the count implied by the length
                        n = len(body) // 5
                    if len(body) != 5 * n:
                        raise ValueError(f"{n} byte times and {len(body) - 4 * n} data bytes")
                    offs = struct.unpack_from(f"<{n}I", body)
                    body = body[4 * n:]
                    times = tuple(t + o for o in offs)
                name = by_id.get(sid, {}).get("name", f"stream{sid}")
                records.append(Record(t, name, DIRECTIONS.get(d, str(d)), bytes(body), pos, times))
            elif kind == KIND_STREAM:
                rec = _stream_record(json.loads(payload))
                by_id[rec["id"]] = rec
            elif kind == KIND_HEADER:
                doc = json.loads(payload)
                if isinstance(doc, dict) and doc.get("version", 1) not in READ_VERSIONS:
                    raise InputError(f"capture format version {doc.get('version')!r}: this reader reads "
                                     f"versions {', '.join(map(str, READ_VERSIONS))}", where=path)
                header = _header_record(doc)
            elif kind == KIND_EVENT:
                t, sid = _EVENT.unpack_from(payload)
                body = json.loads(payload[_EVENT.size:])
                if not isinstance(body, dict):
                    raise ValueError("an event is a JSON object")
                name = None if sid == NO_STREAM else by_id.get(sid, {}).get("name", f"stream{sid}")
                events.append(Event(t, name, str(body.pop("event", "?")), body, pos))
        except (ValueError, KeyError, struct.error):
            # CRC good but content not understood: a writer bug or a newer version; skip it
            damage.skipped.append((pos, stop - pos, f"unreadable {KINDS[kind]} record"))
            damage.bad_records += 1
        pos = stop
    if skip_from is not None:
        damage.skipped.append((skip_from, (damage.truncated_tail[0] if damage.truncated_tail else end) - skip_from,
                               skip_reason))
    if layouts_guessed and not header:
        damage.assumed.append("the format version is unknown: each data record read in the layout that fits it "
                              f"(version {' or '.join(map(str, sorted(layouts_guessed)))})")
    _name_lost_streams(records, by_id, damage)
    streams = {rec["name"]: rec for rec in by_id.values()}
    if not header:
        header = _assume_header(by_id, records, damage)
    return Capture(path, header, streams, records, events, damage)


def _whole(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _header_record(doc) -> dict:
    """The header as the format page defines it, or ValueError: a record that passes its CRC
    but says nothing a writer writes (the reader then goes on as for a lost header, and says so)."""
    if not isinstance(doc, dict) or doc.get("clock") not in (CLOCK_MCLK, CLOCK_HOST_NS):
        raise ValueError("a header names its clock")
    if doc["clock"] == CLOCK_MCLK and not (_whole(doc.get("mclk_hz")) and 0 < doc["mclk_hz"] < 1 << 40):
        raise ValueError("an MCLK header gives mclk_hz, a positive whole number of Hz")
    if not isinstance(doc.get("meta", {}), dict):
        raise ValueError("a header's meta is a JSON object")
    return doc


def _stream_record(doc) -> dict:
    """A stream record: a JSON object with a whole id 0..254 and a name; else ValueError."""
    if not (isinstance(doc, dict) and _whole(doc.get("id")) and 0 <= doc["id"] < NO_STREAM
            and isinstance(doc.get("name"), str) and doc["name"]):
        raise ValueError("a stream record has a whole id 0..254 and a name")
    return doc


def _assume_header(by_id: dict[int, dict], records: list[Record], damage: Damage) -> dict:
    """The header record is lost: the clock from what wrote the streams (the emulator names
    each stream's UART block, `quadhil capture` its link), said in damage.assumed."""
    infos = list(by_id.values())
    if any("uart" in r for r in infos) or (not infos and any(r.times for r in records)):
        damage.assumed.append(f"the header record is lost: clock assumed {CLOCK_MCLK!r} at "
                              f"{DEFAULT_MCLK_HZ} Hz (the streams were written by the emulator); its meta "
                              "(the task timing) is lost with it")
        return {"clock": CLOCK_MCLK, "mclk_hz": DEFAULT_MCLK_HZ, "missing_header": True}
    damage.assumed.append(f"the header record is lost: clock assumed {CLOCK_HOST_NS!r} "
                          "(the streams were recorded from links)" if infos else
                          f"the header record is lost: clock assumed {CLOCK_HOST_NS!r}; nothing says which")
    return {"clock": CLOCK_HOST_NS, "missing_header": True}


def _name_lost_streams(records: list[Record], by_id: dict[int, dict], damage: Damage) -> None:
    """Data of a stream whose stream record is lost: named from its content when the content
    says it (MTData frames: imu; PC-link frames: pc), else kept as streamN; said either way."""
    lost: dict[str, list[int]] = {}
    for i, r in enumerate(records):
        if r.stream.startswith("stream") and r.stream[6:].isdigit() and int(r.stream[6:]) not in by_id:
            lost.setdefault(r.stream, []).append(i)
    taken = {rec["name"] for rec in by_id.values()}
    for name, idx in sorted(lost.items()):
        sid = int(name[6:])
        recs = [records[i] for i in idx]
        blob = b"".join(r.data for r in recs)
        guess = _guess_stream(blob)
        if guess is not None and guess not in taken:
            for i in idx:
                records[i] = replace(records[i], stream=guess)
            by_id[sid] = {"id": sid, "name": guess, "assumed": True}
            taken.add(guess)
            damage.assumed.append(f"the stream record of id {sid} is lost: its {len(recs)} data records named "
                                  f"{guess!r} from their content")
        else:
            by_id[sid] = {"id": sid, "name": name, "assumed": True}
            damage.assumed.append(f"the stream record of id {sid} is lost: its {len(recs)} data records kept as "
                                  f"{name!r} (their content names no stream)")


def _guess_stream(blob: bytes) -> str | None:
    from firmware.pclink import PcLinkStreamDecoder

    if decode_buffer(blob).offsets.size:
        return "imu"
    dec = PcLinkStreamDecoder()
    if dec.feed(blob) + dec.finish():
        return "pc"
    return None


def _any_valid_record(blob: bytes, pos: int) -> bool:
    """True if a record with a good CRC starts at pos."""
    if len(blob) - pos < _PRE.size + _CRC.size:
        return False
    sync, kind, flags, length = _PRE.unpack_from(blob, pos)
    if sync != SYNC or kind not in KINDS or length > MAX_PAYLOAD:
        return False
    stop = pos + _PRE.size + length + _CRC.size
    if stop > len(blob):
        return False
    (crc,) = _CRC.unpack_from(blob, stop - _CRC.size)
    return zlib.crc32(blob[pos + _PRE.size: stop - _CRC.size], zlib.crc32(blob[pos + 2: pos + _PRE.size])) == crc


# ---------------------------------------------------------------------------------------------
# raw dumps: no timestamps, timing rebuilt from the MTi-G's 100 Hz MTData cadence

IMU_PERIOD_NS = 10_000_000                 # 100 Hz output (facts.md, "Xsens MTi-G")


def mtdata_frame_starts(blob: bytes) -> list[int]:
    """Byte offsets of the valid MTData frames in a raw stream: the frames the MTData decoder
    (peripherals/mtdata_stream.py, docs/wire-formats.md) accepts, false preambles included."""
    return decode_buffer(blob).offsets.tolist()


def _read_raw(path: str, blob: bytes) -> Capture:
    """A raw dump: one record per MTData frame (and one per run of junk), frame k at k x 10 ms.

    Junk bytes before a frame are stamped with the time of the frame they precede; bytes after
    the last frame, with the next slot. The time of frame k is k x 10 ms from the first frame,
    the IMU's own cadence (the host's read timing is gone).
    """
    starts = mtdata_frame_starts(blob)
    recs: list[Record] = []
    pos = 0
    for k, s in enumerate(starts):
        t = k * IMU_PERIOD_NS
        if s > pos:
            recs.append(Record(t, "imu", "to_board", blob[pos:s], pos))
        recs.append(Record(t, "imu", "to_board", blob[s:s + MTDATA_FRAME_LEN], s))
        pos = s + MTDATA_FRAME_LEN
    if pos < len(blob):
        recs.append(Record(len(starts) * IMU_PERIOD_NS, "imu", "to_board", blob[pos:], pos))
    header = {"format": "raw", "clock": CLOCK_REBUILT, "frames": len(starts),
              "note": "raw dump without timestamps; time rebuilt as one MTData frame per 10 ms"}
    streams = {"imu": {"id": 0, "name": "imu", "baud": 115200}}
    return Capture(path, header, streams, recs, [], Damage(), raw=True)


# ---------------------------------------------------------------------------------------------
# an emulated board's UART logs (firmware/mcu/uart.py UartLog: every byte with its MCLK time)

CHUNK_GAP_S = 0.002  # a gap longer than this between two bytes starts a new capture record
# UART block name -> capture stream name (firmware/pins.py)
UART_STREAMS: dict[str, str] = {pins.IMU_UART: "imu", pins.PC_UART: "pc"}


def _log_sides(log) -> tuple:
    """(direction, byte times, bytes) of a UartLog: what the UART received, then what it sent."""
    return (TO_BOARD, log.rx_t, log.rx_bytes), (FROM_BOARD, log.tx_t, log.tx_bytes)


def _times(ts, a: int = 0, b: int | None = None) -> np.ndarray:
    """Byte times a..b of a log (an array('q') without a copy, or any sequence of ints)."""
    if not len(ts):
        return np.zeros(0, dtype=np.int64)
    t = np.frombuffer(ts, dtype=np.int64) if hasattr(ts, "buffer_info") else np.asarray(ts, dtype=np.int64)
    return t[a:b]


def _bursts(t: np.ndarray, gap: int) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends): the [a, b) index ranges of the bursts of byte times t, bytes closer than
    `gap` together."""
    cuts = np.flatnonzero(np.diff(t) > gap) + 1
    return np.concatenate(([0], cuts)).astype(np.int64), np.concatenate((cuts, [t.size])).astype(np.int64)


def _declare(w: CaptureWriter, stream: str, uart: str, baud: int | None) -> None:
    if baud:
        w.declare_stream(stream, baud=baud, uart=uart)
    else:
        w.declare_stream(stream, uart=uart)


def write_uart_logs(path: str | Path, uart_log: dict, mclk_hz: int, streams: dict[str, str],
                    bauds: dict[str, int] | None = None, *, meta: dict | None = None, devices=None) -> None:
    """Every byte of every UART log into a capture (MCLK clock, a time for every byte); a UART
    not in `streams` (UART block name -> stream name) is named for itself.

    One record per burst (CHUNK_GAP_S): an MTData frame, spread over ~8 ms by the MTi-G, is one
    record; so is a cycle's telemetry frame. Records are written in time order across streams so
    that the file reads like a logic-analyser capture (ties: the UARTs by name, what each
    received before what it sent)."""
    gap = int(CHUNK_GAP_S * mclk_hz)
    bauds = bauds or {}
    with CaptureWriter(path, CLOCK_MCLK, mclk_hz=mclk_hz, meta=meta) as w:
        for uart in sorted(uart_log):
            _declare(w, streams.get(uart, uart.lower()), uart, bauds.get(uart))
        records: list[bytes] = []
        firsts: list[np.ndarray] = []
        ranks: list[np.ndarray] = []
        for order, (uart, log) in enumerate(sorted(uart_log.items())):
            sid = w.stream_id(streams.get(uart, uart.lower()))
            for direction, ts, data in _log_sides(log):
                t = _times(ts)
                if t.size == 0:
                    continue
                starts, ends = _bursts(t, gap)
                records += timed_records(sid, direction, t, bytes(data), starts, ends)
                firsts.append(t[starts])
                ranks.append(np.full(starts.size, order * 2 + direction))
        if records:
            order_of = np.lexsort((np.concatenate(ranks), np.concatenate(firsts)))
            w.write_encoded([records[i] for i in order_of.tolist()])
        if devices is not None:
            # the device side (hil/device_log.py): what replay needs to place every input
            DeviceStreamWriter(w, devices).drain()


class UartLogRecorder:
    """Appends a live Board's UART traffic to a capture as it happens (MCLK clock, a time for
    every byte), so a session killed mid-run leaves its capture readable up to the last drain.

    `streams` maps UART block names to capture stream names (e.g. {"UART0": "imu", "UART1":
    "pc"}). `drain(t_upto)` writes every byte completed by t_upto not written yet: one record per
    stream and direction per call (bytes the MCU has queued for later instants wait)."""

    def __init__(self, writer: CaptureWriter, board, streams: dict[str, str], bauds: dict[str, int] | None = None):
        self.w = writer
        self.board = board
        self.streams = streams
        self._done: dict[tuple[str, int], int] = {}
        self._also: list = []
        for uart, name in streams.items():
            _declare(writer, name, uart, (bauds or {}).get(uart))

    def also(self, other) -> None:
        """Drain `other` (anything with drain(t_upto), e.g. hil/device_log.py's writer) too."""
        self._also.append(other)

    def drain(self, t_upto: int) -> int:
        n = 0
        logs = self.board.uart_log
        for uart, name in self.streams.items():
            for direction, ts, data in _log_sides(logs[uart]):
                key = (uart, direction)
                a = self._done.get(key, 0)
                b = bisect.bisect_right(ts, t_upto, lo=a)
                if b > a:
                    times = _times(ts, a, b)
                    self.w.write(int(times[0]), name, direction, bytes(data[a:b]), times=times)
                    self._done[key] = b
                    n += b - a
        for other in self._also:
            n += other.drain(t_upto)
        return n


class DeviceStreamWriter:
    """Appends a recorder's items to a capture as the session goes (hil/capture.py writer):
    `drain(t_upto)` writes every item up to t_upto not yet written, one data record each."""

    def __init__(self, writer: "CaptureWriter", recorder) -> None:
        self.w = writer
        self.rec = recorder
        self._done: dict[str, int] = {}
        self._declared: set[str] = set()

    def _declare(self) -> None:
        for name, s in self.rec.streams.items():
            if name not in self._declared:
                self.w.declare_stream(name, kind=s.kind, device=True)
                self._declared.add(name)

    def drain(self, t_upto: int | None = None) -> int:
        self._declare()
        n = 0
        records: list[bytes] = []
        for name, s in self.rec.streams.items():
            items = s.items
            a = self._done.get(name, 0)
            b = len(items)
            if t_upto is not None:
                b = a
                while b < len(items) and items[b][0] <= t_upto:
                    b += 1
            if b > a:
                sid, enc = self.w.stream_id(name), s.encode
                records += [data_record(t, sid, TO_BOARD, enc(v)) for t, v in items[a:b]]
            self._done[name] = b
            n += b - a
        self.w.write_encoded(records)
        return n
