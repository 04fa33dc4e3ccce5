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
    Int32ub,
    Padding,
    RawCopy,
    Struct,
    this,
)

from quadbase.rounding import round_half_even

# --- message identifiers (MT0101P, "message reference"); acknowledgement = request MID + 1 ---
PREAMBLE: Final = 0xFA
BID_MASTER: Final = 0xFF          # bus identifier of the master device (a single MT on a UART)
EXT_LEN: Final = 0xFF             # LEN value that announces a 2-byte extended length

MID = {
    "ReqDID": 0x00,             # -> DeviceID 0x01 (4-byte device serial number)
    "DeviceID": 0x01,
    "SetPeriod": 0x04,          # sample period in 1/115200 s ticks (2 bytes); 0 bytes = request
    "SetPeriodAck": 0x05,
    "ReqDataLength": 0x0A,      # -> DataLength 0x0B: MTData's data length now, 2 bytes
    "DataLength": 0x0B,
    "ReqConfiguration": 0x0C,   # -> Configuration 0x0D, 118 bytes (CONFIGURATION below)
    "Configuration": 0x0D,
    "RestoreFactoryDef": 0x0E,
    "RestoreFactoryDefAck": 0x0F,
    "GoToMeasurement": 0x10,
    "GoToMeasurementAck": 0x11,
    "ReqFWRev": 0x12,           # -> FirmwareRev 0x13: major, minor, revision
    "FirmwareRev": 0x13,
    "SetBaudrate": 0x18,        # 1 byte = set; 0 bytes = request (reply 0x19 with the code)
    "SetBaudrateAck": 0x19,
    "ReqProductCode": 0x1C,     # -> ProductCode 0x1D: ASCII, 20 bytes
    "ProductCode": 0x1D,
    "ReqHardwareVersion": 0x1E,  # -> HardwareVersion 0x1F: major, minor
    "HardwareVersion": 0x1F,
    "GoToConfig": 0x30,
    "GoToConfigAck": 0x31,
    "MTData": 0x32,
    "ReqData": 0x34,            # polled MTData (answered with MTData)
    "WakeUp": 0x3E,             # sent by the device at power-up and after a reset
    "WakeUpAck": 0x3F,
    "Reset": 0x40,
    "ResetAck": 0x41,
    "Error": 0x42,
    "SetLocationID": 0x84,      # 2 bytes = set; 0 = request
    "SetLocationIDAck": 0x85,
    "SetOutputMode": 0xD0,      # 2 data bytes = set; 0 data bytes = request (reply 0xD1 with data)
    "SetOutputModeAck": 0xD1,
    "SetOutputSettings": 0xD2,  # 4 data bytes = set; 0 = request
    "SetOutputSettingsAck": 0xD3,
    "SetOutputSkipFactor": 0xD4,  # 2 bytes = set (0xFFFF: MTData only on ReqData); 0 = request
    "SetOutputSkipFactorAck": 0xD5,
    "SetErrorMode": 0xDA,       # 2 bytes = set (0..3); 0 = request
    "SetErrorModeAck": 0xDB,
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
# MT0101P: the device resets into WakeUp; the same 500 ms window as at power-up follows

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

# OutputMode (2 bytes, MT0101P "SetOutputMode"): which data MTData carries, in this order
# in the message: raw, raw GPS, temperature, calibrated, orientation, auxiliary, position,
# velocity, status (then the sample counter, an OutputSettings bit).
# note: BitStruct lists bits from the MSB; Padding(1) first is bit 15.
OutputMode = BitStruct(
    Padding(1),              # bit 15
    "raw" / Flag,            # bit 14: raw sensor ADC codes (with raw GPS only)
    Padding(1),              # bit 13
    "rawgps" / Flag,         # bit 12: raw GPS and pressure (MTi-G)
    "status" / Flag,         # bit 11
    Padding(5),              # bits 10..6
    "velocity" / Flag,       # bit 5 (MTi-G)
    "position" / Flag,       # bit 4 (MTi-G)
    "auxiliary" / Flag,      # bit 3: the two analog inputs
    "orientation" / Flag,    # bit 2
    "calibrated" / Flag,     # bit 1
    "temperature" / Flag,    # bit 0
)

# OutputSettings (4 bytes, MT0101P "SetOutputSettings").
OutputSettings = BitStruct(
    "coordinates_ned" / Flag,        # bit 31: 0 = X north Z up, 1 = NED (not modelled: refused)
    Padding(19),                     # bits 30..12
    "aux_no_ain2" / Flag,            # bit 11: auxiliary without analog input 2
    "aux_no_ain1" / Flag,            # bit 10: auxiliary without analog input 1
    "output_format" / BitsInteger(2),  # bits 9..8: 0 = float32, 1 = fixed 12.20, 2 = fixed 16.32
    Padding(1),                      # bit 7
    "calibrated_mode" / BitsInteger(3),  # bits 6..4: bit 4 no acc, bit 5 no gyr, bit 6 no mag
    "orientation_mode" / BitsInteger(2),  # bits 3..2: 0 = quaternion, 1 = Euler, 2 = matrix
    Padding(1),                      # bit 1
    "sample_counter" / Flag,         # bit 0: 16-bit sample counter appended
)

OUTPUT_MODE_ORIENTATION: Final = 0x0004
OUTPUT_SETTINGS_EULER_1220: Final = 0x00000104   # Euler, fixed 12.20, no sample counter
MODE_TEMP, MODE_CALIB, MODE_ORIENT, MODE_AUX = 0x0001, 0x0002, 0x0004, 0x0008
MODE_POSITION, MODE_VELOCITY, MODE_STATUS, MODE_RAWGPS, MODE_RAW = 0x0010, 0x0020, 0x0800, 0x1000, 0x4000
OUTPUT_MODE_BITS: Final = 0x583F
OUTPUT_SETTINGS_BITS: Final = 0x00000F7D      # every bit the model declares except NED (bit 31)
SETTINGS_NED: Final = 0x80000000
FORMAT_FLOAT, FORMAT_1220, FORMAT_1632 = 0, 1, 2
ORIENT_QUATERNION, ORIENT_EULER, ORIENT_MATRIX = 0, 1, 2
RAWGPS_LEN: Final = 44
RAW_LEN: Final = 20


def output_config_error(mode: int, settings: int) -> str | None:
    """Why an OutputMode / OutputSettings pair is not one the MTi-G produces, or None.
    MT0101P: raw mode goes with raw GPS only; 16.32 is the widest fixed format; orientation
    mode 3 does not exist."""
    if mode & ~OUTPUT_MODE_BITS:
        return "undeclared output mode bit"
    if mode & MODE_RAW and mode & ~(MODE_RAW | MODE_RAWGPS):
        return "raw mode goes with raw GPS only"
    if settings & ~(OUTPUT_SETTINGS_BITS | SETTINGS_NED):
        return "undeclared output settings bit"
    if settings & SETTINGS_NED:
        return "NED coordinates are not modelled"
    if (settings >> 2) & 3 == 3:
        return "orientation mode 3"
    if (settings >> 4) & 7 == 7:
        return "calibrated data with nothing in it"
    if (settings >> 8) & 3 == 3:
        return "output format 3 (double) is not the MTi-G's"
    return None


def _value_width(settings: int) -> int:
    return 6 if (settings >> 8) & 3 == FORMAT_1632 else 4


def mtdata_length(mode: int, settings: int) -> int:
    """MTData's data length (bytes) for a valid output configuration (DataLength's answer)."""
    w = _value_width(settings)
    n = 0
    if mode & MODE_RAW:
        n += RAW_LEN
    if mode & MODE_RAWGPS:
        n += RAWGPS_LEN
    if mode & MODE_TEMP:
        n += w
    if mode & MODE_CALIB:
        n += 3 * w * sum(1 for b in (0x10, 0x20, 0x40) if not settings & b)
    if mode & MODE_ORIENT:
        n += {ORIENT_QUATERNION: 4, ORIENT_EULER: 3, ORIENT_MATRIX: 9}[(settings >> 2) & 3] * w
    if mode & MODE_AUX:
        n += 2 * sum(1 for b in (0x400, 0x800) if not settings & b)
    if mode & MODE_POSITION:
        n += 3 * w
    if mode & MODE_VELOCITY:
        n += 3 * w
    if mode & MODE_STATUS:
        n += 1
    if settings & 1:
        n += 2
    return n


class MtSample:
    """What one MTData message reports, in physical units (MT0101P "MTData"): temperature degC;
    acceleration m/s^2, rate of turn rad/s, magnetic field (normalised to the local field);
    Euler angles deg (roll, pitch, yaw); the two analog inputs (16-bit codes); position (lat,
    lon deg, alt m); velocity m/s (X north, Y west, Z up); status byte; sample counter; the
    ten raw ADC codes; the raw GPS record (RAWGPS_FIELDS)."""

    def __init__(self, *, temp_c: float = 0.0, acc: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 gyr: tuple[float, float, float] = (0.0, 0.0, 0.0), mag: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0), ain: tuple[int, int] = (0, 0),
                 lla: tuple[float, float, float] = (0.0, 0.0, 0.0), vel: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 status: int = 0, counter: int = 0, raw: tuple[int, ...] = (0,) * 10,
                 rawgps: tuple[int, ...] = (0,) * 13) -> None:
        self.temp_c = temp_c
        self.acc = acc
        self.gyr = gyr
        self.mag = mag
        self.euler_deg = euler_deg
        self.ain = ain
        self.lla = lla
        self.vel = vel
        self.status = status
        self.counter = counter
        self.raw = raw
        self.rawgps = rawgps


# the raw GPS record of MTData (44 bytes, big-endian), as MT0101P lays it out for the MTi-G
RAWGPS_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("press", "H", "static pressure, 2 Pa per LSB"),
    ("bprs", "B", "pressure age (samples since the reading)"),
    ("itow", "I", "GPS time of week, ms"),
    ("lat", "i", "latitude, 1e-7 deg"),
    ("lon", "i", "longitude, 1e-7 deg"),
    ("alt", "i", "height above the ellipsoid, mm"),
    ("vel_n", "i", "velocity north, cm/s"),
    ("vel_e", "i", "velocity east, cm/s"),
    ("vel_d", "i", "velocity down, cm/s"),
    ("hacc", "I", "horizontal accuracy, mm"),
    ("vacc", "I", "vertical accuracy, mm"),
    ("sacc", "I", "speed accuracy, cm/s"),
    ("bgps", "B", "GPS age (samples since the fix)"),
)
_RAWGPS = struct.Struct(">" + "".join(f[1] for f in RAWGPS_FIELDS))
_RAW = struct.Struct(">10H")
assert _RAWGPS.size == RAWGPS_LEN and _RAW.size == RAW_LEN


def _encode_value(x: float, fmt: int) -> bytes:
    if fmt == FORMAT_FLOAT:
        return struct.pack(">f", x)
    if fmt == FORMAT_1220:
        return struct.pack(">i", encode_1220(x, saturate=True))
    k = max(-(1 << 47), min(round_half_even(float(x) * 4294967296.0), (1 << 47) - 1))   # 16.32
    return (k & 0xFFFFFFFFFFFF).to_bytes(6, "big")


def _decode_value(b: bytes, fmt: int) -> float:
    if fmt == FORMAT_FLOAT:
        return float(struct.unpack(">f", b)[0])
    if fmt == FORMAT_1220:
        return int.from_bytes(b, "big", signed=True) / SCALE_1220
    return int.from_bytes(b, "big", signed=True) / 4294967296.0


def euler_to_quaternion(roll_deg: float, pitch_deg: float, yaw_deg: float) -> tuple[float, float, float, float]:
    """q0..q3 (scalar first) of the Z-Y-X rotation body -> earth (MT0101P orientation output)."""
    r, p, y = math.radians(roll_deg) / 2, math.radians(pitch_deg) / 2, math.radians(yaw_deg) / 2
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def euler_to_matrix(roll_deg: float, pitch_deg: float, yaw_deg: float) -> tuple[float, ...]:
    """The 3x3 rotation body -> earth, Rz(yaw) Ry(pitch) Rx(roll), row by row (a..i)."""
    r, p, y = math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


def build_mtdata_payload(mode: int, settings: int, s: MtSample) -> bytes:
    """MTData's data for any valid output configuration, in MT0101P's order (see OutputMode)."""
    fmt = (settings >> 8) & 3
    out = bytearray()
    if mode & MODE_RAW:
        out += _RAW.pack(*[max(0, min(int(c), 0xFFFF)) for c in s.raw])
    if mode & MODE_RAWGPS:
        out += _RAWGPS.pack(*s.rawgps)
    if mode & MODE_TEMP:
        _values(out, (s.temp_c,), fmt)
    if mode & MODE_CALIB:
        for bit, v in ((0x10, s.acc), (0x20, s.gyr), (0x40, s.mag)):
            if not settings & bit:
                _values(out, v, fmt)
    if mode & MODE_ORIENT:
        om = (settings >> 2) & 3
        r, p, y = s.euler_deg
        if om == ORIENT_EULER:
            _values(out, s.euler_deg, fmt)
        elif om == ORIENT_MATRIX:
            _values(out, euler_to_matrix(r, p, y), fmt)
        else:
            _values(out, euler_to_quaternion(r, p, y), fmt)
    if mode & MODE_AUX:
        for bit, a in ((0x400, s.ain[0]), (0x800, s.ain[1])):
            if not settings & bit:
                out += struct.pack(">H", a & 0xFFFF)
    if mode & MODE_POSITION:
        _values(out, s.lla, fmt)
    if mode & MODE_VELOCITY:
        _values(out, s.vel, fmt)
    if mode & MODE_STATUS:
        out.append(s.status & 0xFF)
    if settings & 1:
        out += struct.pack(">H", s.counter & 0xFFFF)
    return bytes(out)


def _values(out: bytearray, xs: tuple[float, ...], fmt: int) -> None:
    for x in xs:
        out += _encode_value(x, fmt)


def parse_mtdata_payload(mode: int, settings: int, data: bytes) -> dict:
    """The inverse of build_mtdata_payload, field by field (ValueError on a wrong length)."""
    if len(data) != mtdata_length(mode, settings):
        raise ValueError(f"MTData of {len(data)} bytes; this configuration gives {mtdata_length(mode, settings)}")
    fmt = (settings >> 8) & 3
    w = _value_width(settings)
    rd = _Reader(data)
    out: dict = {}
    if mode & MODE_RAW:
        out["raw"] = _RAW.unpack(rd.take(RAW_LEN))
    if mode & MODE_RAWGPS:
        out["rawgps"] = dict(zip([f[0] for f in RAWGPS_FIELDS], _RAWGPS.unpack(rd.take(RAWGPS_LEN))))
    if mode & MODE_TEMP:
        out["temp"] = rd.values(1, w, fmt)[0]
    if mode & MODE_CALIB:
        for bit, name in ((0x10, "acc"), (0x20, "gyr"), (0x40, "mag")):
            if not settings & bit:
                out[name] = rd.values(3, w, fmt)
    if mode & MODE_ORIENT:
        om = (settings >> 2) & 3
        name, n = {ORIENT_EULER: ("euler", 3), ORIENT_MATRIX: ("matrix", 9), ORIENT_QUATERNION: ("quaternion", 4)}[om]
        out[name] = rd.values(n, w, fmt)
    if mode & MODE_AUX:
        for bit, name in ((0x400, "ain1"), (0x800, "ain2")):
            if not settings & bit:
                out[name] = struct.unpack(">H", rd.take(2))[0]
    if mode & MODE_POSITION:
        out["lla"] = rd.values(3, w, fmt)
    if mode & MODE_VELOCITY:
        out["vel"] = rd.values(3, w, fmt)
    if mode & MODE_STATUS:
        out["status"] = rd.take(1)[0]
    if settings & 1:
        out["counter"] = struct.unpack(">H", rd.take(2))[0]
    return out


class _Reader:
    """Consecutive fields of an MTData payload."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def take(self, n: int) -> bytes:
        b = self.data[self.pos:self.pos + n]
        self.pos += n
        return b

    def values(self, n: int, w: int, fmt: int) -> tuple[float, ...]:
        return tuple([_decode_value(self.take(w), fmt) for _ in range(n)])


# Configuration (MID 0x0D, 118 bytes for one device: MT0101P "ReqConfiguration"): the master
# part, then one 20-byte block per device on the bus (the MTi-G is alone: one block)
Configuration = Struct(
    "master_did" / Int32ub,
    "sampling_period" / Int16ub,      # 1/115200 s ticks
    "output_skip_factor" / Int16ub,
    "syncin_mode" / Int16ub,
    "syncin_skip_factor" / Int16ub,
    "syncin_offset" / Int32ub,
    "date" / Bytes(8),                # ASCII YYYYMMDD of the configuration
    "time" / Bytes(8),                # ASCII HHMMSSss
    "reserved_host" / Bytes(32),
    "reserved_client" / Bytes(32),
    "num_devices" / Int16ub,
    "device_id" / Int32ub,
    "data_length" / Int16ub,
    "output_mode" / Int16ub,
    "output_settings" / Int32ub,
    "reserved_device" / Bytes(8),
)
CONFIGURATION_LEN: Final = 118
assert Configuration.sizeof() == CONFIGURATION_LEN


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
