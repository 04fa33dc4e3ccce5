"""Xsens MT low-level communication protocol (Xbus messages), as the MTi-G speaks it.

Source: Xsens "MT Low-Level Communication Protocol Documentation" (MT0101P) and facts.md
"Xsens MTi-G (IMU) frames". A message is

    PREAMBLE 0xFA | BID 0xFF | MID | LEN | [EXT_LEN hi, lo if LEN == 0xFF] | DATA[LEN] | CHECKSUM

valid when the low byte of the sum of every byte after the preamble, checksum included, is 0.
Data is big-endian. MTData (MID 0x32) with Euler angles in fixed-point 12.20 and no sample
counter has LEN 0x0C: roll, pitch, yaw as signed 32-bit integers, degrees * 2^20 (thesis ch. 7.3,
fig. 7.9: a 17-byte frame).

The formats are declared ONCE here with construct (`XbusMessage`, `MTDataEuler`, the OutputMode /
OutputSettings words); the hot paths (`build_mtdata`, `parse_mtdata`, the decoders in
peripherals/mtdata_stream.py) use precompiled struct/numpy beside it, and the tests prove the
two agree on random input.

The 12.20 codec at the ends of its range: the representable values are k / 2^20 for every
int32 k, i.e. -2048 .. 2048 - 2^-20 degrees. `encode_1220` rounds to the nearest code (ties to
even) and REFUSES (ValueError) a value whose code would fall outside int32, i.e. deg < -2048 or
deg >= 2048 - 2^-21, and NaN/inf; with saturate=True it clamps to the end codes instead
(NaN is still refused). The device model never comes near the ends (roll, yaw within +/-180,
pitch within +/-90), so refusing is the honest default: a silent clamp would hide a bug.
"""

from __future__ import annotations

import math
import struct
from typing import Final

import numpy as np
from construct import (
    Bytes,
    BitsInteger,
    BitStruct,
    Checksum,
    Const,
    ExprAdapter,
    Flag,
    If,
    Int8ub,
    Int16ub,
    Int32sb,
    Padding,
    RawCopy,
    Struct,
    this,
)

# --- message identifiers (MT0101P, "message reference"); acknowledgement = request MID + 1 ---
PREAMBLE: Final = 0xFA
BID_MASTER: Final = 0xFF          # bus identifier of the master device (a single MT on a UART)
EXT_LEN: Final = 0xFF             # LEN value that announces a 2-byte extended length

MID = {
    "ReqDID": 0x00,             # -> DeviceID 0x01 (4-byte device serial number)
    "DeviceID": 0x01,
    "SetPeriod": 0x04,          # sample period in 1/115200 s ticks (2 bytes)
    "SetPeriodAck": 0x05,
    "GoToMeasurement": 0x10,
    "GoToMeasurementAck": 0x11,
    "ReqFWRev": 0x12,
    "FirmwareRev": 0x13,
    "SetBaudrate": 0x18,
    "SetBaudrateAck": 0x19,
    "GoToConfig": 0x30,
    "GoToConfigAck": 0x31,
    "MTData": 0x32,
    "ReqData": 0x34,            # polled MTData (answered with MTData)
    "WakeUp": 0x3E,             # sent by the device at power-up
    "WakeUpAck": 0x3F,
    "Reset": 0x40,
    "ResetAck": 0x41,
    "Error": 0x42,
    "SetOutputMode": 0xD0,      # 2 data bytes = set; 0 data bytes = request (reply 0xD1 with data)
    "SetOutputModeAck": 0xD1,
    "SetOutputSettings": 0xD2,  # 4 data bytes = set; 0 = request
    "SetOutputSettingsAck": 0xD3,
}
MID_NAME = {v: k for k, v in MID.items()}
KNOWN_MIDS = frozenset(MID.values())
MID_MTDATA: Final = MID["MTData"]
MID_ERROR: Final = MID["Error"]

# Error message data byte (MT0101P, "Error codes")
ERROR_CODE = {
    "period_invalid": 0x03,
    "message_invalid": 0x04,
    "timer_overflow": 0x1E,
    "baudrate_invalid": 0x20,
    "parameter_invalid": 0x21,
}

# --- the formats, declared once ---------------------------------------------------------------
_XbusBody = Struct(
    "bid" / Int8ub,
    "mid" / Int8ub,
    "len" / Int8ub,
    "ext_len" / If(this.len == EXT_LEN, Int16ub),
    "data" / Bytes(lambda ctx: ctx.ext_len if ctx.len == EXT_LEN else ctx.len),
)

XbusMessage = Struct(
    "preamble" / Const(bytes([PREAMBLE])),
    "body" / RawCopy(_XbusBody),
    # sum of BID..CHECKSUM == 0 mod 256, so the checksum is minus the sum of BID..DATA
    "checksum" / Checksum(Int8ub, lambda raw: (-sum(raw)) & 0xFF, this.body.data),
)

SCALE_1220: Final = 1 << 20           # 20 fraction bits
MIN_1220_DEG: Final = -2048.0
MAX_1220_DEG: Final = 2048.0 - 1.0 / SCALE_1220

# degrees <-> signed 12.20, the construct view (exact: an int32 over 2^20 is exact in float64)
Fixed1220 = ExprAdapter(
    Int32sb,
    decoder=lambda obj, ctx: obj / SCALE_1220,
    encoder=lambda obj, ctx: encode_1220(obj),
)

MTDataEuler = Struct("roll" / Fixed1220, "pitch" / Fixed1220, "yaw" / Fixed1220)
MTDATA_LEN: Final = 12
MTDATA_FRAME_LEN: Final = 4 + MTDATA_LEN + 1   # 17 bytes

# OutputMode (2 bytes, MT0101P "SetOutputMode"): which data MTData carries.
# note: BitStruct lists bits from the MSB; Padding(1) first is bit 15.
OutputMode = BitStruct(
    Padding(1),              # bit 15
    "raw" / Flag,            # bit 14
    Padding(2),              # bits 13..12
    "status" / Flag,         # bit 11
    Padding(5),              # bits 10..6
    "velocity" / Flag,       # bit 5
    "position" / Flag,       # bit 4
    Padding(1),              # bit 3
    "orientation" / Flag,    # bit 2
    "calibrated" / Flag,     # bit 1
    "temperature" / Flag,    # bit 0
)

# OutputSettings (4 bytes, MT0101P "SetOutputSettings").
OutputSettings = BitStruct(
    "coordinates_ned" / Flag,        # bit 31: 0 = X north Z up (ENU-like), 1 = NED
    Padding(21),                     # bits 30..10 (aux and other selections: not modelled)
    "output_format" / BitsInteger(2),  # bits 9..8: 0 = float32, 1 = fixed 12.20, 2 = fixed 16.32
    Padding(4),                      # bits 7..4: calibrated data mode (not modelled)
    "orientation_mode" / BitsInteger(2),  # bits 3..2: 0 = quaternion, 1 = Euler, 2 = matrix
    Padding(1),                      # bit 1
    "sample_counter" / Flag,         # bit 0: 16-bit sample counter appended
)
# Bits the model does not declare are read as padding; the device refuses a word that sets them.

OUTPUT_MODE_ORIENTATION: Final = 0x0004
OUTPUT_SETTINGS_EULER_1220: Final = 0x00000104   # Euler, fixed 12.20, no sample counter


# --- the 12.20 codec ---------------------------------------------------------------------------
def encode_1220(deg: float, *, saturate: bool = False) -> int:
    """Degrees -> signed 12.20 code (an int in int32 range), nearest code, ties to even.

    Out of range (see the module docstring): ValueError, or the end code if saturate=True.
    """
    x = float(deg)
    if math.isnan(x):
        raise ValueError("12.20: NaN has no code")
    if math.isinf(x):
        if saturate:
            return 0x7FFFFFFF if x > 0 else -0x80000000
        raise ValueError(f"12.20: {x} degrees is outside -2048 .. 2048-2^-20")
    k = round_half_even(x * SCALE_1220)   # exact scaling (power of two)
    if k > 0x7FFFFFFF or k < -0x80000000:
        if saturate:
            return 0x7FFFFFFF if k > 0 else -0x80000000
        raise ValueError(f"12.20: {x!r} degrees is outside -2048 .. 2048-2^-20")
    return int(k)


def round_half_even(x: float) -> int:
    """round(x) for a finite float: the nearest int, ties to even (the same int; written out
    because compiled, math.floor and the comparisons are C where round() is a Python call).
    x - floor(x) is exact for every finite double, so the tie test is exact."""
    f = math.floor(x)
    d = x - f
    if d > 0.5 or (d == 0.5 and f & 1):
        return f + 1
    return f


def decode_1220(code: int) -> float:
    """Signed 12.20 code -> degrees (exact)."""
    return code / SCALE_1220


def encode_1220_array(deg: np.ndarray, *, saturate: bool = False) -> np.ndarray:
    """Vectorised encode_1220: float degrees -> int32 codes (same rounding and range rule)."""
    x = np.asarray(deg, dtype=np.float64)
    if np.isnan(x).any():
        raise ValueError("12.20: NaN has no code")
    k = np.rint(x * SCALE_1220)      # rint = ties to even, like round()
    over = (k > 0x7FFFFFFF) | (k < -0x80000000)
    if over.any():
        if not saturate:
            bad = x[over][0]
            raise ValueError(f"12.20: {bad!r} degrees is outside -2048 .. 2048-2^-20")
        k = np.clip(k, -0x80000000, 0x7FFFFFFF)
    return k.astype(np.int32)


# --- message building (construct spec) and the fast MTData path --------------------------------
def checksum(body: bytes) -> int:
    """Checksum byte for BID..DATA: makes the sum of BID..CHECKSUM zero mod 256."""
    return (-sum(body)) & 0xFF


def build_message(mid: int, data: bytes = b"", bid: int = BID_MASTER) -> bytes:
    """One Xbus message, built from the construct declaration (slow path, any MID/length)."""
    n = len(data)
    if n >= EXT_LEN:
        body = dict(bid=bid, mid=mid, len=EXT_LEN, ext_len=n, data=data)
    else:
        body = dict(bid=bid, mid=mid, len=n, ext_len=None, data=data)
    return XbusMessage.build(dict(body=dict(value=body)))


def parse_message(raw: bytes) -> dict:
    """Parse one whole Xbus message (construct spec); raises construct errors on bad input."""
    msg = XbusMessage.parse(raw)
    b = msg.body.value
    return {"bid": b.bid, "mid": b.mid, "data": bytes(b.data)}


_MTDATA = struct.Struct(">BBBBiiiB")
_MTDATA_HEADER_SUM: Final = BID_MASTER + MID_MTDATA + MTDATA_LEN


def _byte_sum_32(code: int) -> int:
    """Sum of the four bytes of `code` as a 32-bit two's complement word."""
    u = code & 0xFFFFFFFF
    return (u >> 24) + ((u >> 16) & 0xFF) + ((u >> 8) & 0xFF) + (u & 0xFF)


def build_mtdata_codes(roll: int, pitch: int, yaw: int) -> bytes:
    """17-byte MTData frame from three 12.20 codes (fast struct path: one pack, the checksum
    from the codes' bytes; a code outside int32 is refused by the pack, struct.error)."""
    ck = (-(_MTDATA_HEADER_SUM + _byte_sum_32(roll) + _byte_sum_32(pitch) + _byte_sum_32(yaw))) & 0xFF
    return _MTDATA.pack(PREAMBLE, BID_MASTER, MID_MTDATA, MTDATA_LEN, roll, pitch, yaw, ck)


def build_mtdata(roll_deg: float, pitch_deg: float, yaw_deg: float) -> bytes:
    """17-byte MTData frame from degrees (fast struct path; refuses out-of-range angles)."""
    return build_mtdata_codes(encode_1220(roll_deg), encode_1220(pitch_deg), encode_1220(yaw_deg))


def build_mtdata_construct(roll_deg: float, pitch_deg: float, yaw_deg: float) -> bytes:
    """The same frame built from the construct declaration (the specification)."""
    data = MTDataEuler.build(dict(roll=roll_deg, pitch=pitch_deg, yaw=yaw_deg))
    return build_message(MID_MTDATA, data)


def parse_mtdata(frame: bytes) -> tuple[float, float, float] | None:
    """Fast path: (roll, pitch, yaw) degrees from a 17-byte frame, or None if it is not a valid
    MTData Euler 12.20 frame (header, length or checksum wrong)."""
    if len(frame) != MTDATA_FRAME_LEN:
        return None
    pre, bid, mid, n, r, p, y, _ = _MTDATA.unpack(frame)
    if pre != PREAMBLE or bid != BID_MASTER or mid != MID_MTDATA or n != MTDATA_LEN:
        return None
    if sum(frame[1:]) & 0xFF:
        return None
    return r / SCALE_1220, p / SCALE_1220, y / SCALE_1220


def parse_mtdata_construct(frame: bytes) -> tuple[float, float, float] | None:
    """Slow path through the construct declaration; same contract as parse_mtdata."""
    try:
        msg = XbusMessage.parse(frame)
    except Exception:
        return None
    b = msg.body.value
    if b.bid != BID_MASTER or b.mid != MID_MTDATA or b.len != MTDATA_LEN or len(frame) != MTDATA_FRAME_LEN:
        return None
    e = MTDataEuler.parse(b.data)
    return e.roll, e.pitch, e.yaw
