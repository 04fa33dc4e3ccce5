"""The HIL_SENSOR frame codec: exact round trip, resync, pass-through of the other PC-link bytes."""

from __future__ import annotations

from hypothesis import given, settings, strategies as st

from hil.hil_sensor import FRAME_LEN, HilSensor, HilSensorDecoder, crc16_ccitt, encode

msgs = st.builds(
    HilSensor,
    seq=st.integers(0, 0xFFFF),
    t_us=st.integers(0, 0xFFFFFFFF),
    sonar_cm=st.one_of(st.none(), st.integers(0, 0xFFFF)),
    ir_mv=st.one_of(st.none(), st.integers(0, 0xFFFF)),
)


def test_crc16_ccitt_false_check_value():
    assert crc16_ccitt(b"123456789") == 0x29B1      # the catalogue's check value


def test_layout_of_one_frame():
    f = encode(HilSensor(seq=0x0102, t_us=0x0A0B0C0D, sonar_cm=52, ir_mv=1380))
    assert len(f) == FRAME_LEN
    assert f[:4] == b"HS\x01\x03"                    # sync, version 1, both readings new
    assert f[4:6] == b"\x02\x01" and f[6:10] == b"\x0d\x0c\x0b\x0a"   # little-endian
    assert f[10:12] == (52).to_bytes(2, "little") and f[12:14] == (1380).to_bytes(2, "little")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(msgs, st.binary(max_size=12).filter(lambda b: b"HS" not in b and not b.endswith(b"H"))),
                max_size=20),
       st.lists(st.integers(1, 40), min_size=1, max_size=10))
def test_frames_survive_any_chunking_and_other_bytes_pass_through_in_order(items, cuts):
    stream = b"".join(junk + encode(m) for m, junk in items)
    dec = HilSensorDecoder()
    got, other = [], bytearray()
    i = k = 0
    while i < len(stream):
        n = cuts[k % len(cuts)]
        frames, rest = dec.feed(stream[i:i + n])
        got += frames
        other += rest
        i += n
        k += 1
    frames, rest = dec.feed(b"")
    got += frames
    other += rest
    assert got == [m for m, _ in items]
    assert bytes(other) == b"".join(j for _, j in items)


def test_a_corrupted_frame_is_dropped_and_the_next_one_kept():
    a, b = encode(HilSensor(1, 10, 50, None)), encode(HilSensor(2, 20, None, 900))
    bad = bytearray(a)
    bad[11] ^= 0x01
    dec = HilSensorDecoder()
    frames, other = dec.feed(bytes(bad) + b)
    assert frames == [HilSensor(2, 20, None, 900)]
    assert other == bytes(bad)                     # handed on as non-HIL bytes
    assert dec.stats()["bad_crc"] == 1
