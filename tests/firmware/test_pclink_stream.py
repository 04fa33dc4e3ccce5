"""PcLinkStreamDecoder: same frames and byte accounting however the stream is chunked; damage
costs only the damaged frame."""

from __future__ import annotations

from hypothesis import given, strategies as st

from firmware.pclink import (PcLinkStreamDecoder, TELEMETRY_FIELDS, encode_ack, encode_nack,
                             encode_param_set, encode_telemetry)


def _telem(k: int) -> bytes:
    rec = {name: 0 for name, *_ in TELEMETRY_FIELDS}
    rec.update(cycle=k, u1_q16=9 * 65536 + k, code1=k & 0xFF)
    return encode_telemetry(rec)


piece = st.one_of(
    st.integers(0, 1000).map(_telem),
    st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(-1000, 1000)).map(
        lambda a: encode_param_set(*a)),
    st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(0, 9)).map(
        lambda a: encode_ack(a[0], a[1], a[2], 5)),
    st.binary(max_size=20),                                      # line noise
    st.just(b"\xA5\x5A"), st.just(b"\xA5"), st.just(b"\xA5\x5A\x01\x96"),   # false syncs
)


def decode(data: bytes, cuts: list[int]):
    d = PcLinkStreamDecoder()
    frames, last = [], 0
    for c in sorted(set(min(c, len(data)) for c in cuts)) + [len(data)]:
        frames += d.feed(data[last:c])
        last = c
    frames += d.finish()
    return frames, d.stats


@given(st.lists(piece, max_size=12), st.lists(st.integers(0, 2000), max_size=8))
def test_chunking_does_not_change_frames_or_accounting(pieces, cuts):
    data = b"".join(pieces)
    whole, s1 = decode(data, [])
    chunked, s2 = decode(data, cuts)
    assert [(f.offset, f.type, f.fields) for f in whole] == [(f.offset, f.type, f.fields) for f in chunked]
    assert s1 == s2
    framed = sum(len(_reencode(f)) for f in whole)
    assert framed + sum(s1["discarded"].values()) == s1["bytes"] == len(data)
    assert s1["pending"] == 0


def _reencode(f) -> bytes:
    if f.name == "TELEMETRY":
        return encode_telemetry(f.fields)
    if f.name == "PARAM_SET":
        return encode_param_set(f.seq, f.id, f.value)
    if f.name == "ACK":
        return encode_ack(f.seq, f.id, f.value, f.cycle)
    return encode_nack(f.seq, f.id, f.reason, f.value)


@given(st.lists(st.integers(0, 1000), min_size=3, max_size=6), st.data())
def test_every_intact_frame_survives_a_flipped_byte_in_another(ks, data):
    frames = [_telem(k) for k in ks]
    victim = data.draw(st.integers(0, len(frames) - 1))
    pos = data.draw(st.integers(2, len(frames[victim]) - 1))
    bad = bytearray(frames[victim])
    bad[pos] ^= data.draw(st.integers(1, 255))
    stream = b"".join(bytes(bad) if i == victim else f for i, f in enumerate(frames))
    got, stats = decode(stream, [])
    assert [f.cycle for f in got] == [k for i, k in enumerate(ks) if i != victim]
    assert stats["first_error_offset"] == sum(len(f) for f in frames[:victim])
    assert sum(stats["discarded"][r] for r in ("bad_checksum", "bad_length", "unknown_type")) >= 1


def test_a_false_sync_in_noise_does_not_cost_the_following_frame():
    stream = b"\x00\xA5\x5A\x01" + _telem(3) + b"\xA5\x5A\x10\x06\x01"
    frames, stats = decode(stream, [5, 77])
    assert [f.cycle for f in frames] == [3]
    assert frames[0].offset == 4
    # the false sync reads TYPE 0x01 with LEN 0xA5 (the real sync): one byte, bad_length
    assert stats["discarded"]["bad_length"] == 1 and stats["discarded"]["truncated"] >= 1
    assert sum(stats["discarded"].values()) + len(_telem(3)) == len(stream)
