"""The MTData decoders on damaged streams: never raise, lose no untouched frame, count every byte.

A stream is built from valid frames, other Xbus messages and junk, then damaged (bit flips,
inserted bytes, deleted bytes, truncated frames). Every byte remembers which frame it came from
and whether it was damaged, so the test knows exactly which frames survived intact and where.
"""

from __future__ import annotations

import struct

from hypothesis import HealthCheck, given, settings, strategies as st

from peripherals.mtdata_stream import MTDataStreamDecoder, decode_buffer
from peripherals.xsens_protocol import build_message, build_mtdata_codes

INT32 = st.integers(min_value=-(2**31), max_value=2**31 - 1)
# small attitudes like a flying vehicle's, and the whole int32 range
CODE = st.one_of(st.integers(-(200 << 20), 200 << 20), INT32)

SEGMENT = st.one_of(
    st.tuples(st.just("frame"), CODE, CODE, CODE),
    st.tuples(st.just("frame"), CODE, CODE, CODE),
    st.tuples(st.just("junk"), st.binary(max_size=40)),
    st.tuples(st.just("fa"), st.integers(0, 255)),           # lone false preambles
    st.tuples(st.just("msg"), st.sampled_from([0x31, 0x11, 0xD1, 0x42, 0x3E, 0x99]), st.binary(max_size=6)),
)
DAMAGE = st.tuples(
    st.sampled_from(["flip", "insert", "delete", "truncate"]),
    st.floats(0, 1, exclude_max=True),
    st.integers(0, 255),
)


def _build(segments, damages):
    """bytes, and {frame id: offset} of the frames no damage touched."""
    cells: list[list] = []        # [byte, frame id or None, damaged]
    fid = 0
    for seg in segments:
        if seg[0] == "frame":
            cells += [[b, fid, False] for b in build_mtdata_codes(*seg[1:])]
            fid += 1
        elif seg[0] == "junk":
            cells += [[b, None, False] for b in seg[1]]
        elif seg[0] == "fa":
            cells += [[0xFA, None, False], [seg[1], None, False]]
        else:
            cells += [[b, None, False] for b in build_message(seg[1], seg[2])]
    for kind, where, value in damages:
        if not cells:
            break
        i = int(where * len(cells))
        if kind == "flip":
            cells[i][0] ^= 1 << (value % 8)
            cells[i][2] = True
        elif kind == "insert":
            cells.insert(i, [value, None, False])
            # a byte inside a frame breaks it (the frame's bytes are no longer contiguous)
            if 0 < i < len(cells) - 1 and cells[i - 1][1] is not None and cells[i - 1][1] == cells[i + 1][1]:
                cells[i - 1][2] = True
        elif kind == "delete":
            if cells[i][1] is not None:
                for c in cells:
                    if c[1] == cells[i][1]:
                        c[2] = True
            del cells[i]
        else:  # truncate the frame around i: drop its tail from i on
            f = cells[i][1]
            if f is not None:
                for c in cells:
                    if c[1] == f:
                        c[2] = True
                j = i
                while j < len(cells) and cells[j][1] == f:
                    j += 1
                del cells[i:j]
    data = bytes(c[0] for c in cells)
    touched = {c[1] for c in cells if c[1] is not None and c[2]}
    intact: dict[int, int] = {}
    count: dict[int, int] = {}
    for off, c in enumerate(cells):
        if c[1] is not None:
            count[c[1]] = count.get(c[1], 0) + 1
            intact.setdefault(c[1], off)
    intact = {f: off for f, off in intact.items() if f not in touched and count[f] == 17}
    return data, intact


class _Scalar(MTDataStreamDecoder):
    fast_threshold = 10**12          # never the vector pass


class _Vector(MTDataStreamDecoder):
    fast_threshold = 0               # always the vector pass


def _stream(data: bytes, cuts: list[float], cls=MTDataStreamDecoder):
    dec = cls()
    frames = []
    points = sorted({int(c * len(data)) for c in cuts})
    last = 0
    for p in points + [len(data)]:
        frames += dec.feed(data[last:p])
        last = p
    frames += dec.finish()
    return frames, dec.stats


@settings(max_examples=int(__import__("os").environ.get("QH_EXAMPLES", 300)), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(SEGMENT, max_size=25),
    st.lists(DAMAGE, max_size=6),
    st.lists(st.floats(0, 1), max_size=8),
)
def test_damaged_stream_keeps_every_intact_frame_and_accounts_for_every_byte(segments, damages, cuts):
    data, intact = _build(segments, damages)
    frames, stats = _stream(data, cuts, _Scalar)
    # the streaming decoder's vector pass takes the same decisions, whatever the chunking
    assert _stream(data, cuts, _Vector) == (frames, stats)

    found = {f.offset: f for f in frames}
    for off in intact.values():
        assert off in found, f"intact frame at offset {off} lost"
        r, p, y = struct.unpack_from(">iii", data, off + 4)
        assert (found[off].roll_deg, found[off].pitch_deg, found[off].yaw_deg) == (r / 2**20, p / 2**20, y / 2**20)
    # every frame returned is a valid frame at its offset
    for f in frames:
        chunk = data[f.offset:f.offset + 17]
        assert chunk[:4] == bytes([0xFA, 0xFF, 0x32, 0x0C]) and sum(chunk[1:]) % 256 == 0
    assert stats["bytes"] == len(data)
    assert stats["frames"] == len(frames)
    assert 17 * stats["frames"] + sum(stats["discarded"].values()) == len(data)
    assert stats["pending"] == 0

    # the vectorised decoder gives the same frames and the same counts
    vec = decode_buffer(data)
    assert vec.frames() == frames
    assert {k: v for k, v in vec.stats.items() if k != "pending"} == {k: v for k, v in stats.items() if k != "pending"}


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=300), st.lists(st.floats(0, 1), max_size=5))
def test_random_bytes_never_raise_and_agree(data, cuts):
    frames, stats = _stream(data, cuts, _Scalar)
    assert _stream(data, cuts, _Vector) == (frames, stats)
    assert 17 * stats["frames"] + sum(stats["discarded"].values()) == len(data)
    assert decode_buffer(data).frames() == frames
