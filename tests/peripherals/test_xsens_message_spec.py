"""The construct declaration of the Xsens messages and the fast struct path agree."""

from __future__ import annotations

from hypothesis import given, strategies as st

from peripherals.xsens_protocol import (
    MID,
    OUTPUT_MODE_ORIENTATION,
    OUTPUT_SETTINGS_EULER_1220,
    OutputMode,
    OutputSettings,
    build_message,
    build_mtdata,
    build_mtdata_codes,
    build_mtdata_construct,
    parse_message,
    parse_mtdata,
    parse_mtdata_construct,
)

ANGLE = st.floats(min_value=-2048.0, max_value=2047.99, allow_nan=False)
INT32 = st.integers(min_value=-(2**31), max_value=2**31 - 1)


def test_thesis_frame_layout():
    # thesis fig. 7.9: FA FF 32 0C, roll, pitch, yaw big-endian 12.20, checksum
    f = build_mtdata(1.0, -1.0, 0.5)
    assert f[:4] == bytes([0xFA, 0xFF, 0x32, 0x0C])
    assert f[4:8] == bytes([0x00, 0x10, 0x00, 0x00])
    assert f[8:12] == bytes([0xFF, 0xF0, 0x00, 0x00])
    assert f[12:16] == bytes([0x00, 0x08, 0x00, 0x00])
    assert sum(f[1:]) % 256 == 0 and len(f) == 17


def test_known_config_messages():
    assert build_message(MID["GoToConfig"]) == bytes.fromhex("FAFF3000D1")
    assert build_message(MID["GoToMeasurement"]) == bytes.fromhex("FAFF1000F1")
    assert parse_message(bytes.fromhex("FAFF3100D0")) == {"bid": 0xFF, "mid": 0x31, "data": b""}


def test_extended_length_message_round_trips():
    data = bytes(range(256)) * 2
    raw = build_message(0x32, data)
    assert raw[3] == 0xFF and int.from_bytes(raw[4:6], "big") == 512
    assert parse_message(raw)["data"] == data


@given(ANGLE, ANGLE, ANGLE)
def test_struct_and_construct_build_the_same_frame(r, p, y):
    assert build_mtdata(r, p, y) == build_mtdata_construct(r, p, y)


@given(INT32, INT32, INT32)
def test_struct_and_construct_parse_valid_frames_alike(r, p, y):
    f = build_mtdata_codes(r, p, y)
    assert parse_mtdata(f) == parse_mtdata_construct(f) == (r / 2**20, p / 2**20, y / 2**20)


@given(st.binary(min_size=17, max_size=17))
def test_struct_and_construct_agree_on_random_bytes(raw):
    assert parse_mtdata(raw) == parse_mtdata_construct(raw)


@given(INT32, INT32, INT32, st.integers(0, 16), st.integers(1, 255))
def test_any_single_byte_change_is_rejected(r, p, y, at, delta):
    f = bytearray(build_mtdata_codes(r, p, y))
    f[at] = (f[at] + delta) % 256
    assert parse_mtdata(bytes(f)) is None
    assert parse_mtdata_construct(bytes(f)) is None


def test_output_mode_and_settings_words():
    assert OutputMode.parse(OUTPUT_MODE_ORIENTATION.to_bytes(2, "big")).orientation
    s = OutputSettings.parse(OUTPUT_SETTINGS_EULER_1220.to_bytes(4, "big"))
    assert (s.orientation_mode, s.output_format, s.sample_counter) == (1, 1, False)
    assert OutputSettings.build(s) == OUTPUT_SETTINGS_EULER_1220.to_bytes(4, "big")
