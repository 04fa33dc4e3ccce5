"""HIL_SENSOR frame: the SONAR and IR readings sent to a board in HIL mode over its PC link.

In bench HIL (`quadhil hil`) the board's own SONAR and IR cannot see the simulated plant, so the
PC models them (peripherals' SRF08 and Sharp IR, driven by the plant) and sends each new reading
to the board on the PC link, as PX4's HIL_SENSOR message carries simulated sensor readings. A
board in HIL mode uses these instead of its I2C and ADC reads (`quadhil board` feeds them to its
SRF08 and IR models, so the firmware reads them through the same I2C and ADC code paths).

Frame, 16 bytes, little-endian like the STR730 (ARM7 little-endian) C structs:

    offset size field
    0      2    sync        0x48 0x53 ("HS"): distinct from the PC link's other frames
    2      1    version     1
    3      1    flags       bit 0: sonar_cm is a new SONAR reading; bit 1: ir_mv is a new IR reading
    4      2    seq         u16, +1 per frame (a receiver counts gaps)
    6      4    t_us        u32, the plant time of the readings in microseconds (wraps after 71 min)
    10     2    sonar_cm    u16, the SRF08's first-echo register in cm (0 = no echo), as the
                            board would read it over I2C after a 0x51 ranging command
    12     2    ir_mv       u16, the Sharp IR output voltage in mV, as its ADC pin would see it
    14     2    crc16       CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 0..13

A receiver scans for the sync, checks the CRC and drops one byte and rescans on a mismatch, so
a false sync inside other frames never costs a real one.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

SYNC = b"HS"
VERSION = 1
FLAG_SONAR = 0x01
FLAG_IR = 0x02
FRAME_LEN = 16
_BODY = struct.Struct("<2sBBHIHH")
_CRC = struct.Struct("<H")


def crc16_ccitt(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor."""
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


@dataclass(frozen=True, slots=True)
class HilSensor:
    seq: int
    t_us: int
    sonar_cm: int | None       # None: no new SONAR reading in this frame
    ir_mv: int | None          # None: no new IR reading


def encode(msg: HilSensor) -> bytes:
    flags = (FLAG_SONAR if msg.sonar_cm is not None else 0) | (FLAG_IR if msg.ir_mv is not None else 0)
    body = _BODY.pack(SYNC, VERSION, flags, msg.seq & 0xFFFF, msg.t_us & 0xFFFFFFFF,
                      _u16(msg.sonar_cm or 0), _u16(msg.ir_mv or 0))
    return body + _CRC.pack(crc16_ccitt(body))


def _u16(v: int) -> int:
    return max(0, min(int(v), 0xFFFF))


class HilSensorDecoder:
    """Streaming decoder: feed(chunk) -> frames; bytes that are not HIL_SENSOR frames are passed
    through to `other` (the rest of the PC link: parameter commands) in order."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.bad_crc = 0
        self.seq_gaps = 0
        self._last_seq: int | None = None

    def feed(self, chunk: bytes) -> tuple[list[HilSensor], bytes]:
        """Returns (frames, other bytes). Bytes that might start a frame are held back."""
        buf = self._buf
        buf += chunk
        out: list[HilSensor] = []
        other = bytearray()
        i = 0
        n = len(buf)
        while i < n:
            j = buf.find(SYNC, i)
            if j < 0:
                # keep a trailing 'H' that may be the first byte of a sync
                keep = n - 1 if buf[n - 1:n] == SYNC[:1] else n
                other += buf[i:keep]
                i = keep
                break
            other += buf[i:j]
            if n - j < FRAME_LEN:
                i = j
                break
            frame = bytes(buf[j:j + FRAME_LEN])
            (crc,) = _CRC.unpack_from(frame, 14)
            _, ver, flags, seq, t_us, sonar, ir = _BODY.unpack_from(frame)
            if crc16_ccitt(frame[:14]) != crc or ver != VERSION:
                self.bad_crc += 1
                other += buf[j:j + 1]
                i = j + 1
                continue
            if self._last_seq is not None and seq != (self._last_seq + 1) & 0xFFFF:
                self.seq_gaps += 1
            self._last_seq = seq
            self.frames += 1
            out.append(HilSensor(seq, t_us, sonar if flags & FLAG_SONAR else None, ir if flags & FLAG_IR else None))
            i = j + FRAME_LEN
        del buf[:i]
        return out, bytes(other)

    def stats(self) -> dict:
        return {"frames": self.frames, "bad_crc": self.bad_crc, "seq_gaps": self.seq_gaps}
