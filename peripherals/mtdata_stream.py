"""MTData stream decoders: a streaming one (arbitrary chunks) and a vectorised one (whole buffers).

Both give the same frames and the same byte accounting for the same bytes, however the stream
is chunked (tests/peripherals/test_mtdata_stream_*.py). The rules, one byte position `i` at a
time (docs/wire-formats.md "Xsens MT messages"):

* not 0xFA, or 0xFA not followed by BID 0xFF: the byte is discarded (reason `junk`, or the reason
  of the blame region it lies in, see below); advance one byte.
* 0xFA 0xFF 0x32 0x0C and the checksum of the 17 bytes is good: an MTData frame; advance 17.
* a well-formed other message (known MID, checksum good) is skipped whole, its bytes counted as
  `other_message` (acks, errors, DeviceID...), unless a valid MTData frame starts inside it, in
  which case its preamble is taken as false (one junk byte): so a false 0xFA never costs a frame.
* anything else is a bad candidate: MTData with a bad checksum (`bad_checksum`), MID 0x32 with a
  LEN other than 12 (`bad_length`), an unknown MID (`unknown_mid`), a known MID with a bad
  checksum (`bad_checksum`), or, at the end of the stream, a candidate whose bytes are not all
  there (`truncated`), or a valid frame that yields to an overlapping one
  (`overlap`, see _rival). A bad candidate consumes ONE byte (advance one byte past a false preamble
  and rescan: facts.md) and opens a blame region over the bytes it claimed; the discarded bytes
  inside that region are counted under its reason rather than as junk. A region is not replaced
  by a later bad candidate inside it, and an accepted frame closes it.

Every byte is accounted for: 17 * frames + sum(discarded.values()) == bytes (after finish()).
`first_error_offset` is the absolute offset of the first discarded byte of any reason except
`other_message` (None if there is none).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import numpy as np

from peripherals.xsens_protocol import (
    BID_MASTER,
    EXT_LEN,
    KNOWN_MIDS,
    MID_MTDATA,
    MTDATA_FRAME_LEN,
    MTDATA_LEN,
    PREAMBLE,
    SCALE_1220,
)

REASONS = ("junk", "bad_checksum", "bad_length", "unknown_mid", "truncated", "overlap", "other_message")
_EULER = struct.Struct(">iii")
MAX_EXT_DATA_LEN = 2048     # MT0101P: an extended-length message carries at most 2048 data bytes
_F = MTDATA_FRAME_LEN


class Frame(NamedTuple):
    """One valid MTData frame: offset = absolute byte offset of its preamble in the stream.
    (A NamedTuple: a decoder makes up to a million of these a second.)"""

    offset: int
    roll_deg: float
    pitch_deg: float
    yaw_deg: float


_make_frame = partial(tuple.__new__, Frame)   # Frame from a 4-tuple, without Python-level checks


class _Scanner:
    """The byte-by-byte rules of the module docstring, shared by both decoders."""

    def __init__(self) -> None:
        self.discarded = {r: 0 for r in REASONS}
        self.first_error_offset: int | None = None
        self.blame_reason = "junk"
        self.blame_end = 0          # absolute offset: bytes before it are blamed on blame_reason
        self.other_messages: dict[int, int] = {}

    def _first_error(self, a: int) -> None:
        if self.first_error_offset is None:
            self.first_error_offset = a

    def bad(self, at: int, reason: str, span: int) -> None:
        """A bad candidate at absolute offset `at`: open a region unless inside one; drop 1 byte."""
        if at >= self.blame_end:
            self.blame_reason = reason
            self.blame_end = at + span
        self._first_error(at)
        self.discarded[self.blame_reason] += 1

    def junk(self, a: int, b: int) -> None:
        if b <= a:
            return
        self._first_error(a)
        if a < self.blame_end:
            k = min(b, self.blame_end) - a
            self.discarded[self.blame_reason] += k
            a += k
        if b > a:
            self.discarded["junk"] += b - a

    def scan(self, buf, base: int, pos: int, stop: int, final: bool, out: list, valid_at) -> int:
        """Apply the rules from buf index `pos` while pos < stop; return the new pos.

        buf[j] is absolute byte base + j; len(buf) bytes are known (more may follow unless
        final). `out` receives (index, roll, pitch, yaw codes) of accepted MTData frames;
        valid_at(j) says whether a valid MTData frame starts at index j (j + 17 <= len(buf)).
        Stops early (returning pos) when a decision needs bytes not yet fed.
        """
        n = len(buf)
        while pos < stop:
            if buf[pos] != PREAMBLE:
                j = buf.find(PREAMBLE, pos, stop)
                if j < 0:
                    j = stop
                self.junk(base + pos, base + j)
                pos = j
                continue
            if pos + 2 > n:
                if not final:
                    return pos
                self.bad(base + pos, "truncated", n - pos)
                pos += 1
                continue
            if buf[pos + 1] != BID_MASTER:
                self.junk(base + pos, base + pos + 1)
                pos += 1
                continue
            hdr = 4
            if pos + 4 > n:
                if not final:
                    return pos
                self.bad(base + pos, "truncated", n - pos)
                pos += 1
                continue
            mid = buf[pos + 2]
            ln = buf[pos + 3]
            if ln == EXT_LEN:
                hdr = 6
                if pos + 6 > n:
                    if not final:
                        return pos
                    self.bad(base + pos, "truncated", n - pos)
                    pos += 1
                    continue
                dlen = (buf[pos + 4] << 8) | buf[pos + 5]
                if dlen > MAX_EXT_DATA_LEN and mid != MID_MTDATA and mid in KNOWN_MIDS:
                    # no MT message is that long: decide now rather than wait for 64 kB
                    self.bad(base + pos, "bad_length", hdr + 1)
                    pos += 1
                    continue
            else:
                dlen = ln
            total = hdr + dlen + 1
            if mid == MID_MTDATA and ln == MTDATA_LEN:
                if pos + _F > n:
                    if not final:
                        return pos
                    self.bad(base + pos, "truncated", n - pos)
                    pos += 1
                    continue
                if valid_at(pos):
                    if buf.find(PREAMBLE, pos + 1, pos + _F) >= 0:
                        # another valid frame may start inside this one: decide which is real
                        if pos + _LOOKAHEAD > n and not final:
                            return pos
                        rival = _rival(pos, n, final, valid_at)
                        if rival is not None:
                            self.bad(base + pos, "overlap", rival - pos)
                            pos += 1
                            continue
                    r, p, y = _EULER.unpack_from(buf, pos + 4)
                    out.append((base + pos, r, p, y))
                    self.blame_end = 0
                    pos += _F
                    continue
                self.bad(base + pos, "bad_checksum", _F)
                pos += 1
                continue
            if mid == MID_MTDATA:
                self.bad(base + pos, "bad_length", total)
                pos += 1
                continue
            if mid not in KNOWN_MIDS:
                self.bad(base + pos, "unknown_mid", total)
                pos += 1
                continue
            if pos + total > n:
                if not final:
                    return pos
                self.bad(base + pos, "truncated", n - pos)
                pos += 1
                continue
            if sum(buf[pos + 1:pos + total]) & 0xFF:
                self.bad(base + pos, "bad_checksum", total)
                pos += 1
                continue
            # a well-formed other message: skip it whole unless it hides a valid MTData start
            if pos + total + _F - 1 > n and not final:
                return pos
            hidden = any(valid_at(j) for j in range(pos + 1, min(pos + total, n - _F + 1)))
            if hidden:
                self.junk(base + pos, base + pos + 1)
                pos += 1
                continue
            self.discarded["other_message"] += total
            self.other_messages[mid] = self.other_messages.get(mid, 0) + 1
            self.blame_end = 0
            pos += total
        return pos


_LOOKAHEAD = 2 * _F   # bytes from a start needed to settle an overlap (see _rival)


def _rival(i: int, n: int, final: bool, valid_at) -> int | None:
    """The overlap rule: a valid frame at i that is not chained yields to the first valid start j
    inside it (i < j < i+17); chained(i) = a valid frame starts at i+17, or i+17 is the end of the
    stream. Two real frames never overlap, so one of the pair is spurious, and the likely one is
    the earlier: a frame that lost bytes on the line (or was cut short) whose 17 bytes happen,
    1 time in 256, to checksum with the next frame's bytes. Without the rule that damaged frame
    would cost the good one after it. A spurious start inside a real frame needs the bytes
    FA FF 32 0C inside its angles plus a matching checksum, which real attitudes (and random
    data) essentially never give. Returns that j, or None."""
    if valid_at(i + _F) or (final and i + _F == n):
        return None
    for j in range(i + 1, i + _F):
        if valid_at(j):
            return j
    return None


def _valid_scalar(buf):
    def valid_at(j: int) -> bool:
        return (
            j + _F <= len(buf)
            and buf[j] == PREAMBLE
            and buf[j + 1] == BID_MASTER
            and buf[j + 2] == MID_MTDATA
            and buf[j + 3] == MTDATA_LEN
            and (sum(buf[j + 1:j + _F]) & 0xFF) == 0
        )

    return valid_at


def _stats(sc: _Scanner, frames: int, nbytes: int, pending: int = 0) -> dict:
    return {
        "frames": frames,
        "bytes": nbytes,
        "discarded": dict(sc.discarded),
        "first_error_offset": sc.first_error_offset,
        "other_messages": {f"0x{m:02X}": c for m, c in sorted(sc.other_messages.items())},
        "pending": pending,
    }


class MTDataStreamDecoder:
    """Streaming MTData decoder: feed(chunk) -> frames completed so far; finish() at the end.

    Frames are Frame(offset, roll_deg, pitch_deg, yaw_deg); `stats` is a dict with frames,
    bytes (fed so far), discarded {reason: count}, first_error_offset, other_messages and
    pending (bytes held back waiting for more; 0 after finish()).
    """

    name = "mtdata"
    csv_columns = ("offset", "roll_deg", "pitch_deg", "yaw_deg")

    def __init__(self) -> None:
        self._buf = bytearray()
        self._base = 0            # absolute offset of _buf[0]
        self._sc = _Scanner()
        self._frames = 0
        self._bytes = 0
        self._done = False

    def feed(self, chunk: bytes) -> list[Frame]:
        if self._done:
            raise RuntimeError("MTDataStreamDecoder.feed after finish()")
        self._buf += chunk
        self._bytes += len(chunk)
        return self._run(final=False)

    def finish(self) -> list[Frame]:
        if self._done:
            return []
        frames = self._run(final=True)
        self._done = True
        return frames

    # buffers at least this long go through the vectorised pass (same decisions, see _run_fast)
    fast_threshold = 1024

    def _run(self, final: bool) -> list[Frame]:
        buf = self._buf
        if len(buf) >= self.fast_threshold:
            return self._run_fast(final)
        out: list = []
        pos = self._sc.scan(buf, self._base, 0, len(buf), final, out, _valid_scalar(buf))
        del buf[:pos]
        self._base += pos
        self._frames += len(out)
        s = SCALE_1220
        return [Frame(o, r / s, p / s, y / s) for o, r, p, y in out]

    def _run_fast(self, final: bool) -> list[Frame]:
        """The scalar rules, with the frames found by the vector pass. Frames starting within
        _LOOKAHEAD + 30 bytes of the end are left to a later call (unless final), so that
        every overlap decision taken here has the bytes it needs, exactly like the scalar."""
        raw = self._buf                          # no copy: the view `a` is dropped before the buffer shrinks
        a = np.frombuffer(raw, dtype=np.uint8)
        n = a.size
        valid = _valid_positions(a)
        acc = _greedy(valid, n, final)
        if not final:
            acc = acc[acc < n - (_LOOKAHEAD + 30)]
        valid_at = _valid_scalar(raw)           # the scalar asks rarely: exact and cheap

        sc = self._sc
        out: list = []
        pos = 0
        stopped = False
        if acc.size:
            prev_end = np.concatenate(([0], acc[:-1] + _F))
            for k in np.flatnonzero(acc > prev_end).tolist():   # only the gaps need the scalar
                if k > 0:
                    sc.blame_end = 0                 # an accepted frame precedes this gap
                start = int(acc[k])
                pos = sc.scan(raw, self._base, int(prev_end[k]), start, final, out, valid_at)
                if pos < start:                      # the scalar needs more bytes: stop here
                    acc = acc[:k]
                    stopped = True
                    break
            if not stopped:
                pos = int(acc[-1]) + _F
                sc.blame_end = 0
        if out:
            raise AssertionError(f"scalar pass accepted frames the vector pass did not: {out[:3]}")
        if not stopped and pos < n:
            pos = sc.scan(raw, self._base, pos, n, final, out, valid_at)
        frames: list = []
        if acc.size:
            codes = _euler_codes(a, acc) / SCALE_1220
            frames = list(map(_make_frame, zip((acc + self._base).tolist(), *codes.T.tolist())))
        frames += [Frame(o, r / SCALE_1220, p / SCALE_1220, y / SCALE_1220) for o, r, p, y in out]
        del a, valid_at
        del self._buf[:pos]
        self._base += pos
        self._frames += len(frames)
        return frames

    @property
    def stats(self) -> dict:
        return _stats(self._sc, self._frames, self._bytes, len(self._buf))


@dataclass
class DecodedBuffer:
    """Result of decode_buffer: offsets[n] int64, codes[n, 3] int32 (roll, pitch, yaw 12.20)."""

    offsets: np.ndarray
    codes: np.ndarray
    stats: dict

    @property
    def degrees(self) -> np.ndarray:
        return self.codes.astype(np.float64) / SCALE_1220

    def frames(self) -> list[Frame]:
        return list(map(_make_frame, zip(self.offsets.tolist(), *self.degrees.T.tolist()))) if self.offsets.size else []


def _valid_positions(a: np.ndarray) -> np.ndarray:
    """Indices where a valid MTData frame starts (header bytes and checksum), sorted."""
    n = a.size
    if n < _F:
        return np.empty(0, dtype=np.int64)
    idx = np.flatnonzero(a[: n - _F + 1] == PREAMBLE)
    if idx.size == 0:
        return idx.astype(np.int64)
    idx = idx[(a[idx + 1] == BID_MASTER) & (a[idx + 2] == MID_MTDATA) & (a[idx + 3] == MTDATA_LEN)]
    if idx.size == 0:
        return idx.astype(np.int64)
    # checksum: bytes 1..16 of each candidate gathered as two uint64 words, their bytes summed
    # lane-wise (pairs, then 16-bit lanes, then halves; no lane can overflow: 16 x 255 < 2^16)
    w = np.lib.stride_tricks.sliding_window_view(a, 16)[idx + 1].view(np.uint64)   # (n, 2)
    m8 = np.uint64(0x00FF00FF00FF00FF)
    x = (w & m8) + ((w >> np.uint64(8)) & m8)
    x = x[:, 0] + x[:, 1]
    x = x + (x >> np.uint64(16))
    x = x + (x >> np.uint64(32))
    ok = (x & np.uint64(0xFF)) == 0
    return idx[ok].astype(np.int64)


def _euler_codes(a: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """int32 (roll, pitch, yaw) codes of the frames starting at `starts` (big-endian words)."""
    w = np.lib.stride_tricks.sliding_window_view(a, 12)[starts + 4]     # (n, 12) uint8 gather
    return w.view(">i4").reshape(-1, 3)


def _greedy(v: np.ndarray, n: int, final: bool = True) -> np.ndarray:
    """Accept valid starts left to right, skipping any inside an accepted frame and applying
    the overlap rule (_rival) exactly as the scalar scanner does; n = stream length."""
    if v.size < 2:
        return v
    d = np.diff(v)
    if (d >= _F).all():
        return v
    vset = set(v.tolist())

    def valid_at(j: int) -> bool:
        return j in vset

    keep = np.ones(v.size, dtype=bool)
    close = np.flatnonzero(d < _F)           # v[k+1] overlaps v[k]: a cluster starts at k
    k = 0
    while k < close.size:
        i0 = int(close[k])
        i1 = i0 + 1
        while i1 + 1 < v.size and v[i1 + 1] - v[i1] < _F:
            i1 += 1
        end = -1
        for m in range(i0, i1 + 1):          # isolated starts outside clusters are all accepted
            x = int(v[m])
            if x < end or _rival(x, n, final, valid_at) is not None:
                keep[m] = False
                continue
            end = x + _F
        while k < close.size and close[k] <= i1:
            k += 1
    return v[keep]


def decode_buffer(data: bytes | bytearray | memoryview) -> DecodedBuffer:
    """Vectorised decoder for a whole buffer: the same frames and counts as the streaming one."""
    raw = bytes(data)
    a = np.frombuffer(raw, dtype=np.uint8)
    n = a.size
    valid = _valid_positions(a)
    acc = _greedy(valid, n)
    sc = _Scanner()
    # bytes between accepted frames go through the scalar rules (no valid MTData start there)
    starts = acc
    ends = acc + _F
    gap_a = np.concatenate(([0], ends))
    gap_b = np.concatenate((starts, [n]))
    gaps = np.flatnonzero(gap_b > gap_a)
    extra: list = []
    if gaps.size:
        valid_at = _valid_scalar(raw)        # asked rarely (bad candidates, other messages)
        for g in gaps:
            ga, gb = int(gap_a[g]), int(gap_b[g])
            sc.blame_end = 0                 # an accepted frame (or the start) precedes the gap
            pos = sc.scan(raw, 0, ga, gb, True, extra, valid_at)
            assert pos == gb, (pos, gb)
        if extra:                            # cannot happen (see _Scanner notes), kept honest
            raise AssertionError(f"scalar pass accepted frames the vector pass did not: {extra[:3]}")
    if acc.size:
        codes = _euler_codes(a, acc).astype(np.int32)
    else:
        codes = np.empty((0, 3), dtype=np.int32)
    return DecodedBuffer(acc, codes, _stats(sc, int(acc.size), n))
