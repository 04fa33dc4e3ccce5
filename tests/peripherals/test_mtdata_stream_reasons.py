"""Each discard reason of the MTData decoders, on hand-made streams."""

from __future__ import annotations

import pytest

from peripherals.mtdata_stream import MTDataStreamDecoder, decode_buffer
from peripherals.xsens_protocol import build_message, build_mtdata

A = build_mtdata(1.0, 2.0, 3.0)
B = build_mtdata(-10.0, 5.5, -179.0)


def _both(data: bytes):
    dec = MTDataStreamDecoder()
    frames = []
    for b in data:                          # one byte at a time: the hardest chunking
        frames += dec.feed(bytes([b]))
    frames += dec.finish()
    vec = decode_buffer(data)
    assert vec.frames() == frames
    assert vec.stats["discarded"] == dec.stats["discarded"]
    assert vec.stats["first_error_offset"] == dec.stats["first_error_offset"]
    return frames, dec.stats


def test_clean_stream_has_no_discards():
    frames, st = _both(A + B + A)
    assert [f.offset for f in frames] == [0, 17, 34]
    assert (frames[1].roll_deg, frames[1].pitch_deg, frames[1].yaw_deg) == (-10.0, 5.5, -179.0)
    assert sum(st["discarded"].values()) == 0 and st["first_error_offset"] is None


def test_leading_junk_is_junk():
    frames, st = _both(b"\x00\x12\xfa\x00" + A)
    assert [f.offset for f in frames] == [4]
    assert st["discarded"]["junk"] == 4 and st["first_error_offset"] == 0


def test_bad_checksum_counts_the_whole_frame():
    bad = bytearray(A)
    bad[7] ^= 0x40
    frames, st = _both(A + bytes(bad) + B)
    assert [f.offset for f in frames] == [0, 34]
    assert st["discarded"]["bad_checksum"] == 17 and st["first_error_offset"] == 17


def test_wrong_length_and_unknown_mid():
    frames, st = _both(bytes([0xFA, 0xFF, 0x32, 0x02, 0, 0, 0xCC]) + A)
    assert st["discarded"]["bad_length"] == 7 and [f.offset for f in frames] == [7]
    frames, st = _both(bytes([0xFA, 0xFF, 0x77, 0x01, 0x00, 0x88]) + A)
    assert st["discarded"]["unknown_mid"] == 6 and [f.offset for f in frames] == [6]


def test_trailing_partial_frame_is_truncated():
    frames, st = _both(A + B[:10])
    assert len(frames) == 1 and st["discarded"]["truncated"] == 10


def test_acks_are_other_messages_not_errors():
    ack = build_message(0x31)
    frames, st = _both(A + ack + B)
    assert [f.offset for f in frames] == [0, 17 + len(ack)]
    assert st["discarded"]["other_message"] == len(ack)
    assert st["other_messages"] == {"0x31": 1} and st["first_error_offset"] is None


def test_false_preamble_inside_data_costs_no_frame():
    # a lone 0xFA just before a frame, and a frame whose data holds 0xFA 0xFF
    f = build_mtdata(-80.00390625, 0.0, 0.0)       # roll code 0xFAFFF000: bytes FA FF in the data
    assert f[4:6] == b"\xfa\xff"
    frames, st = _both(b"\xfa" + f + b"\xfa\xff" + A)
    assert [fr.offset for fr in frames] == [1, 20]


def test_lost_byte_that_checksums_with_next_preamble_does_not_cost_the_next_frame():
    # a frame loses a data byte worth 0xFA: its first 16 bytes plus the next preamble then
    # checksum right (the lost byte and the borrowed 0xFA are worth the same in the sum)
    whole = build_mtdata(0x00FA0000 / 2**20, 0.0, 0.0)        # roll = 15.625 deg
    assert whole[5] == 0xFA
    damaged = whole[:5] + whole[6:]
    assert (sum(damaged[1:]) + 0xFA) % 256 == 0
    frames, st = _both(damaged + B + b"\x00")
    assert [f.offset for f in frames] == [16]
    assert st["discarded"]["overlap"] == 16


def test_feed_after_finish_is_an_error():
    dec = MTDataStreamDecoder()
    dec.finish()
    with pytest.raises(RuntimeError):
        dec.feed(b"x")


def test_an_absurd_extended_length_is_decided_at_once():
    dec = MTDataStreamDecoder()
    got = dec.feed(bytes([0xFA, 0xFF, 0x31, 0xFF, 0xF0, 0x00]) + A)   # claims 61440 data bytes
    assert [f.offset for f in got] == [6]
    assert dec.stats["discarded"]["bad_length"] == 6
    frames, st = _both(bytes([0xFA, 0xFF, 0x31, 0xFF, 0x00, 0x02, 0x01, 0x02, 0xCC]) + A)
    assert st["discarded"]["other_message"] == 9 and [f.offset for f in frames] == [9]
