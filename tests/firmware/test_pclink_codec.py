"""PC-link frames: the construct declaration and the struct fast path agree, byte for byte."""

from __future__ import annotations

import pytest
from construct import ChecksumError
from hypothesis import given, strategies as st

from firmware.pclink import (PAYLOAD_LEN, PC_BAUD, T_ACK, T_NACK, T_PARAM_GET, T_PARAM_SET,
                             T_TELEMETRY, TELEMETRY_FIELDS, TELEMETRY_FRAME_LEN, build_frame, crc16,
                             encode_ack, encode_nack, encode_param_get, encode_param_set,
                             encode_telemetry, parse_frame)

_RANGES = {"i": (-(1 << 31), (1 << 31) - 1), "I": (0, (1 << 32) - 1), "H": (0, 0xFFFF), "B": (0, 0xFF)}
telemetry_st = st.fixed_dictionaries({name: st.integers(*_RANGES[code]) for name, code, _, _ in TELEMETRY_FIELDS})
u8 = st.integers(0, 255)
i32 = st.integers(-(1 << 31), (1 << 31) - 1)


def test_crc_is_ccitt_false():
    assert crc16(b"123456789") == 0x29B1          # the CRC-16/CCITT-FALSE check value


@given(telemetry_st)
def test_telemetry_struct_and_construct_build_the_same_bytes_and_parse_back(rec):
    fast = encode_telemetry(rec)
    assert fast == build_frame(T_TELEMETRY, rec)
    assert len(fast) == TELEMETRY_FRAME_LEN
    assert parse_frame(fast) == {"type": T_TELEMETRY, "fields": rec}


@given(u8, u8, i32, st.integers(0, (1 << 32) - 1), st.integers(1, 6))
def test_command_and_reply_frames_agree_with_the_declaration(seq, id_, value, cycle, reason):
    assert encode_param_set(seq, id_, value) == build_frame(T_PARAM_SET, dict(seq=seq, id=id_, value=value))
    assert encode_param_get(seq, id_) == build_frame(T_PARAM_GET, dict(seq=seq, id=id_))
    assert encode_ack(seq, id_, value, cycle) == build_frame(T_ACK, dict(seq=seq, id=id_, value=value, cycle=cycle))
    assert encode_nack(seq, id_, reason, value) == build_frame(
        T_NACK, dict(seq=seq, id=id_, reason=reason, value=value))


def test_layout_is_little_endian_with_sync_type_len_header():
    f = encode_param_set(7, 1, 0x01020304)
    assert f[:6] == bytes([0xA5, 0x5A, T_PARAM_SET, 6, 7, 1])
    assert f[6:10] == bytes([4, 3, 2, 1])
    assert int.from_bytes(f[-2:], "little") == crc16(f[2:-2])
    assert PAYLOAD_LEN == {T_TELEMETRY: 150, T_PARAM_SET: 6, T_PARAM_GET: 2, T_ACK: 10, T_NACK: 7}


def test_a_damaged_frame_fails_the_construct_checksum():
    f = bytearray(encode_param_set(1, 2, 3))
    f[6] ^= 0x10
    with pytest.raises(ChecksumError):
        parse_frame(bytes(f))


def test_out_of_type_values_saturate_rather_than_wrap():
    rec = {name: 0 for name, *_ in TELEMETRY_FIELDS}
    rec.update(sonar_cm=70000, ir_code=-5, roll_q20=1 << 40)
    back = parse_frame(encode_telemetry(rec))["fields"]
    assert back["sonar_cm"] == 0xFFFF and back["ir_code"] == 0 and back["roll_q20"] == (1 << 31) - 1


def test_telemetry_fits_the_5ms_pc_phase_at_the_chosen_baud_and_not_at_115200():
    byte_s = lambda baud: 10 / baud                   # 8N1
    assert TELEMETRY_FRAME_LEN * byte_s(PC_BAUD) < 5e-3
    assert TELEMETRY_FRAME_LEN * byte_s(115_200) > 5e-3   # why the PC UART is not at 115200
    assert PC_BAUD == 32_000_000 // (16 * 6)               # STR730 divisor BR = 6 at 32 MHz
    assert TELEMETRY_FRAME_LEN * byte_s(PC_BAUD) > 4.5e-3  # fills the thesis's ~5 ms PC phase
