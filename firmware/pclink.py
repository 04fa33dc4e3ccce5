"""The PC link: the thesis's Matlab interface (ch. 9.3) between the board and a PC tool.

Every frame (docs/wire-formats.md "PC link", docs/controller.md):

    0xA5 0x5A  TYPE u8  LEN u8  PAYLOAD[LEN]  CRC u16
    CRC = CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over TYPE, LEN and PAYLOAD,
    little-endian, as is every multi-byte field (the ARM7's byte order).

| type | name      | dir      | LEN | payload |
|------|-----------|----------|-----|---------|
| 0x01 | TELEMETRY | board->PC| 150 | one control cycle: see TELEMETRY_FIELDS |
| 0x10 | PARAM_SET | PC->board| 6   | seq u8, id u8, value i32 (raw, the tunable's Q format) |
| 0x11 | PARAM_GET | PC->board| 2   | seq u8, id u8 |
| 0x20 | ACK       | board->PC| 10  | seq u8, id u8, value i32 (now in force), cycle u32 (first cycle using it) |
| 0x21 | NACK      | board->PC| 7   | seq u8, id u8, reason u8, value i32 (as received) |

Byte budget: a telemetry frame is 156 bytes. At 115200 baud 8N1 (86.8 us a byte) that is 13.5 ms,
far beyond the 5 ms PC-communication phase (which holds ~57 bytes). The PC UART therefore runs at
333333 baud: 30 us a byte, 4.68 ms a frame, so the PC phase (frame build + line time) lasts the
4.8 ms of the thesis's "5 ms" and a telemetry frame is complete ~17 ms after its IMU frame began
(8 + 4 + 5, thesis ch. 9.3). On the STR730 it is the exact divisor BR = 6 at 32 MHz
(baud = f / (16 BR)), and FTDI adapters make it exactly (3 MHz / 9).

Commands are parsed as bytes arrive (`PcLink.submit`), and applied at the next cycle boundary
(`PcLink.apply_pending`, called before the control law runs); every command is answered by one
ACK or NACK, sent after that cycle's telemetry. A malformed command (bad CRC, wrong length,
unknown type), an unknown id or an out-of-range value is refused with a NACK and counted, never
applied. Replies are bounded, so that no flood of bad bytes can delay the telemetry: the first
OWN_NACKS damaged or excess (queue full) frames since the last boundary get their own NACK; the
rest are counted (cmd_refused, `refused`) and answered together by one NACK with reason
NACK_MORE_REFUSED, seq = id = 0xFF and value = how many, so a cycle sends at most QUEUE_DEPTH
answers to commands plus OWN_NACKS + 1 NACKs (8 x 16 + 3 x 13 = 167 bytes, 5.0 ms at 333333 baud:
telemetry and replies fit in the 10 ms cycle).

Two codecs, tested equal: `construct` declarations (FRAME, the reference) and precompiled
`struct` (encode_* / PcLinkStreamDecoder, the hot path).
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field
from typing import Any

from construct import (Checksum, Const, FixedSized, GreedyBytes, Int8ul, Int16ul, Int32sl, Int32ul,
                       RawCopy, Struct, Switch, this)

from firmware import pins, tunables
from firmware.cycle_record import CycleRecord
from firmware.telemetry_pack import TelemetryPacker

SYNC = b"\xA5\x5A"
T_TELEMETRY, T_PARAM_SET, T_PARAM_GET, T_ACK, T_NACK = 0x01, 0x10, 0x11, 0x20, 0x21
TYPE_NAMES = {T_TELEMETRY: "TELEMETRY", T_PARAM_SET: "PARAM_SET", T_PARAM_GET: "PARAM_GET",
              T_ACK: "ACK", T_NACK: "NACK"}
PC_BAUD = pins.PC_BAUD         # see the byte budget above (BR = 6 at 32 MHz)
HEADER_LEN, CRC_LEN = 4, 2

# NACK reasons
NACK_UNKNOWN_ID, NACK_OUT_OF_RANGE, NACK_BAD_LENGTH, NACK_BAD_CRC, NACK_UNKNOWN_TYPE, NACK_QUEUE_FULL = 1, 2, 3, 4, 5, 6
NACK_MORE_REFUSED = 7           # value = frames refused since the last boundary without a NACK of their own
OWN_NACKS = 2                   # damaged or excess frames answered one by one per cycle
NACK_NAMES = {1: "unknown_id", 2: "out_of_range", 3: "bad_length", 4: "bad_crc", 5: "unknown_type",
              6: "queue_full"}
QUEUE_DEPTH = 8                # commands pending for one cycle boundary; more are refused


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor."""
    return binascii.crc_hqx(data, 0xFFFF)


# ---------------------------------------------------------------- the telemetry record
# (name, struct code, construct type, meaning). Sensor values are the controller's inputs of
# the cycle; the rest are ControllerOutput fields (docs/controller.md) and the MCU's record.
_I32, _U32, _U16, _U8 = ("i", Int32sl), ("I", Int32ul), ("H", Int16ul), ("B", Int8ul)
TELEMETRY_FIELDS: tuple[tuple[str, str, Any, str], ...] = (
    ("cycle", *_U32, "control cycles since reset"),
    ("mode", *_U8, "0 OFF, 1 FLY, 2 DESCENT, 3 RAMPDOWN"),
    ("z_src", *_U8, "height source: 0 held, 1 IR, 2 SONAR"),
    ("flags", *_U16, "failsafe flags (firmware.controller F_*)"),
    ("roll_q20", *_I32, "IMU roll, deg 12.20"),
    ("pitch_q20", *_I32, "IMU pitch, deg 12.20"),
    ("yaw_q20", *_I32, "IMU yaw, deg 12.20"),
    ("sonar_cm", *_U16, "SRF08 reading of the cycle, cm"),
    ("ir_code", *_U16, "IR ADC code of the cycle"),
    ("rc1_us", *_U16, "RC roll stick, us"),
    ("rc2_us", *_U16, "RC pitch stick, us"),
    ("rc3_us", *_U16, "RC throttle, us"),
    ("rc4_us", *_U16, "RC yaw-rate stick, us"),
    ("rc5_us", *_U16, "RC mode switch, us"),
    ("status", *_U8, "input status: imu bits 0-1, sonar 2-3, ir 4-5, rc 6-7 (0 none, 1 new, 2 error)"),
    ("oc_alarm", *_U8, "over-current alarms, bit i-1 = motor i"),
    ("ref_roll_q20", *_I32, "roll reference, deg Q20"),
    ("ref_pitch_q20", *_I32, "pitch reference, deg Q20"),
    ("ref_yaw_q20", *_I32, "yaw reference, deg Q20"),
    ("ref_yawrate_q16", *_I32, "yaw-rate reference, deg/s Q16"),
    ("ref_z_q16", *_I32, "height reference, m Q16"),
    ("p_roll", *_I32, "roll P term, deg/s^2 Q16"), ("i_roll", *_I32, ""), ("d_roll", *_I32, ""),
    ("p_pitch", *_I32, "pitch terms, deg/s^2 Q16"), ("i_pitch", *_I32, ""), ("d_pitch", *_I32, ""),
    ("p_yaw", *_I32, "yaw terms, deg/s^2 Q16"), ("i_yaw", *_I32, ""), ("d_yaw", *_I32, ""),
    ("p_z", *_I32, "height terms, m/s^2 Q16"), ("i_z", *_I32, ""), ("d_z", *_I32, ""),
    ("u1_q16", *_I32, "U1 thrust, N Q16"),
    ("u2_q24", *_I32, "U2 roll torque, N m Q24"),
    ("u3_q24", *_I32, "U3 pitch torque, N m Q24"),
    ("u4_q24", *_I32, "U4 yaw torque, N m Q24"),
    ("z_q16", *_I32, "estimated height, m Q16"),
    ("code1", *_U8, "PWM code motor 1 (front)"), ("code2", *_U8, "motor 2 (right)"),
    ("code3", *_U8, "motor 3 (rear)"), ("code4", *_U8, "motor 4 (left)"),
    ("t_acq_us", *_U16, "this cycle's acquisition phase, us (MCU)"),
    ("t_ctrl_us", *_U16, "this cycle's control phase, us (MCU)"),
    ("t_pc_us", *_U16, "the previous cycle's PC phase, us (MCU)"),
    ("imu_errors", *_U16, "IMU frames with a bad checksum (controller)"),
    ("sonar_errors", *_U16, "SRF08 NACKs / timeouts (controller)"),
    ("ir_errors", *_U16, "IR conversions failed (controller)"),
    ("rc_errors", *_U16, "RC frames with a bad pulse (controller)"),
    ("overruns", *_U16, "phase overruns, all phases (MCU)"),
    ("imu_missed", *_U16, "IMU frames missed (MCU)"),
    ("cmd_ok", *_U16, "parameter commands acknowledged"),
    ("cmd_refused", *_U16, "parameter commands refused (NACK)"),
)
TELEMETRY_NAMES = tuple(f[0] for f in TELEMETRY_FIELDS)
_TELEM = struct.Struct("<" + "".join(f[1] for f in TELEMETRY_FIELDS))
TELEMETRY_LEN = _TELEM.size
TELEMETRY_FRAME_LEN = HEADER_LEN + TELEMETRY_LEN + CRC_LEN
_RANGE = {"i": (-(1 << 31), (1 << 31) - 1), "I": (0, (1 << 32) - 1), "H": (0, 0xFFFF), "B": (0, 0xFF)}
_LIMITS = tuple(_RANGE[f[1]] for f in TELEMETRY_FIELDS)

# ---------------------------------------------------------------- construct declarations
TelemetryPayload = Struct(*[name / ctype for name, _, ctype, _ in TELEMETRY_FIELDS])
ParamSetPayload = Struct("seq" / Int8ul, "id" / Int8ul, "value" / Int32sl)
ParamGetPayload = Struct("seq" / Int8ul, "id" / Int8ul)
AckPayload = Struct("seq" / Int8ul, "id" / Int8ul, "value" / Int32sl, "cycle" / Int32ul)
NackPayload = Struct("seq" / Int8ul, "id" / Int8ul, "reason" / Int8ul, "value" / Int32sl)
PAYLOADS = {T_TELEMETRY: TelemetryPayload, T_PARAM_SET: ParamSetPayload, T_PARAM_GET: ParamGetPayload,
            T_ACK: AckPayload, T_NACK: NackPayload}
PAYLOAD_LEN = {t: p.sizeof() for t, p in PAYLOADS.items()}
FRAME = Struct(
    "sync" / Const(SYNC),
    "body" / RawCopy(Struct(
        "type" / Int8ul,
        "length" / Int8ul,
        "payload" / FixedSized(this.length, Switch(this.type, PAYLOADS, default=GreedyBytes)),
    )),
    "crc" / Checksum(Int16ul, crc16, this.body.data),
)

# ---------------------------------------------------------------- struct fast path
_SET = struct.Struct("<BBi")
_GET = struct.Struct("<BB")
_ACK = struct.Struct("<BBiI")
_NACK = struct.Struct("<BBBi")
_FAST = {T_TELEMETRY: _TELEM, T_PARAM_SET: _SET, T_PARAM_GET: _GET, T_ACK: _ACK, T_NACK: _NACK}
_FIELDS = {T_TELEMETRY: TELEMETRY_NAMES, T_PARAM_SET: ("seq", "id", "value"), T_PARAM_GET: ("seq", "id"),
           T_ACK: ("seq", "id", "value", "cycle"), T_NACK: ("seq", "id", "reason", "value")}
assert all(_FAST[t].size == PAYLOAD_LEN[t] for t in PAYLOADS)


def _frame(type_: int, payload: bytes) -> bytes:
    body = bytes((type_, len(payload))) + payload
    return SYNC + body + crc16(body).to_bytes(2, "little")


def encode_telemetry(record: dict[str, int]) -> bytes:
    """A TELEMETRY frame from a dict holding every TELEMETRY_NAMES key. Each value is saturated
    to its field's type (a raw sensor input beyond uint16, say, is sent as 65535), never wrapped."""
    vals = []
    for name, (lo, hi) in zip(TELEMETRY_NAMES, _LIMITS):
        v = int(record[name])
        vals.append(lo if v < lo else hi if v > hi else v)
    return _frame(T_TELEMETRY, _TELEM.pack(*vals))


def encode_param_set(seq: int, id_: int, value: int) -> bytes:
    return _frame(T_PARAM_SET, _SET.pack(seq & 0xFF, id_, value))


def encode_param_get(seq: int, id_: int) -> bytes:
    return _frame(T_PARAM_GET, _GET.pack(seq & 0xFF, id_))


def encode_ack(seq: int, id_: int, value: int, cycle: int) -> bytes:
    return _frame(T_ACK, _ACK.pack(seq, id_, value, cycle & 0xFFFFFFFF))


def encode_nack(seq: int, id_: int, reason: int, value: int) -> bytes:
    return _frame(T_NACK, _NACK.pack(seq, id_, reason, value))


# ---------------------------------------------------------------- the streaming decoder
REASONS = ("junk", "bad_checksum", "bad_length", "unknown_type", "truncated")


@dataclass(frozen=True, slots=True)
class PcFrame:
    """One valid PC-link frame; offset = absolute byte offset of its first sync byte."""

    offset: int
    type: int
    fields: dict = field(repr=False)

    @property
    def name(self) -> str:
        return TYPE_NAMES[self.type]

    def __getattr__(self, key: str):
        try:
            return self.fields[key]
        except KeyError:
            raise AttributeError(key) from None


class PcLinkStreamDecoder:
    """Streaming PC-link decoder with the interface of peripherals.mtdata_stream.MTDataStreamDecoder.

    feed(chunk) -> frames completed so far; finish() at the end of the stream; `stats` is a dict
    with frames, bytes, discarded {reason: count}, first_error_offset, by_type {name: count} and
    pending. Rules, at each byte position: not a sync pair -> `junk`; a header with an unknown
    TYPE (`unknown_type`) or a LEN that is not that type's (`bad_length`), or a complete frame
    whose CRC fails (`bad_checksum`), or at finish() an incomplete frame (`truncated`): that one
    byte is discarded under the reason and the scan resumes at the next byte, so a false sync
    never costs a real frame. Every byte is accounted for:
    sum(frame lengths) + sum(discarded) == bytes after finish().
    """

    name = "pc"

    def __init__(self, keep_rejects: bool = False) -> None:
        self.keep_rejects = keep_rejects
        self.rejects: list[tuple[int, str, bytes]] = []   # (offset, reason, bytes it claimed), if kept
        self._buf = bytearray()
        self._base = 0
        self._bytes = 0
        self._frames = 0
        self._by_type = {n: 0 for n in TYPE_NAMES.values()}
        self.discarded = {r: 0 for r in REASONS}
        self.first_error_offset: int | None = None
        self._done = False

    def _drop(self, offset: int, reason: str, claimed: bytes = b"") -> None:
        self.discarded[reason] += 1
        if reason != "junk" and self.first_error_offset is None:
            self.first_error_offset = offset
        if self.keep_rejects:
            self.rejects.append((offset, reason, claimed))

    def feed(self, chunk: bytes) -> list[PcFrame]:
        if self._done:
            raise RuntimeError("PcLinkStreamDecoder.feed after finish()")
        self._buf += chunk
        self._bytes += len(chunk)
        return self._run(False)

    def finish(self) -> list[PcFrame]:
        if self._done:
            return []
        out = self._run(True)
        self._done = True
        return out

    def _run(self, final: bool) -> list[PcFrame]:
        buf, out = self._buf, []
        n, i = len(buf), 0
        while i < n:
            j = buf.find(SYNC, i)
            if j < 0:
                # keep a trailing 0xA5: it may be the first half of a sync split across chunks
                stop = n - 1 if (not final and buf[n - 1] == 0xA5) else n
                self.discarded["junk"] += stop - i
                i = stop
                break
            self.discarded["junk"] += j - i
            i = j
            if n - i < HEADER_LEN:
                if not final:
                    break
                self._drop(self._base + i, "truncated")
                i += 1
                continue
            t, ln = buf[i + 2], buf[i + 3]
            want = PAYLOAD_LEN.get(t)
            if want is None or ln != want:
                self._drop(self._base + i, "unknown_type" if want is None else "bad_length",
                           bytes(buf[i:i + HEADER_LEN]))
                i += 1
                continue
            end = i + HEADER_LEN + ln + CRC_LEN
            if end > n:
                if not final:
                    break
                self._drop(self._base + i, "truncated")   # rescan: a whole frame may lie inside
                i += 1
                continue
            body = bytes(buf[i + 2:end - 2])
            if crc16(body) != buf[end - 2] | buf[end - 1] << 8:
                self._drop(self._base + i, "bad_checksum", bytes(buf[i:end]))
                i += 1
                continue
            vals = _FAST[t].unpack_from(body, 2)
            out.append(PcFrame(self._base + i, t, dict(zip(_FIELDS[t], vals))))
            self._by_type[TYPE_NAMES[t]] += 1
            i = end
        del buf[:i]
        self._base += i
        self._frames += len(out)
        return out

    @property
    def stats(self) -> dict:
        return {"frames": self._frames, "bytes": self._bytes, "discarded": dict(self.discarded),
                "first_error_offset": self.first_error_offset, "by_type": dict(self._by_type),
                "pending": len(self._buf)}


def parse_frame(data: bytes) -> dict:
    """One whole frame by the construct declaration (the reference path): {"type", "fields"}.
    Raises construct errors on a bad sync, length or CRC."""
    c = FRAME.parse(data)
    payload = c.body.value.payload
    if isinstance(payload, (bytes, bytearray)):
        return {"type": c.body.value.type, "fields": bytes(payload)}
    return {"type": c.body.value.type,
            "fields": {k: v for k, v in payload.items() if not k.startswith("_")}}


def build_frame(type_: int, fields: dict) -> bytes:
    """One whole frame by the construct declaration."""
    return FRAME.build({"body": {"value": {"type": type_, "length": PAYLOAD_LEN[type_],
                                           "payload": fields}}})


# ---------------------------------------------------------------- the board side
@dataclass(slots=True)
class McuTelemetry:
    """What the MCU model adds to a telemetry frame (firmware/tasks.py fills it)."""

    t_acq_us: int = 0       # this cycle's acquisition phase (IMU preamble to acquisition end)
    t_ctrl_us: int = 0      # this cycle's control phase
    t_pc_us: int = 0        # the previous cycle's PC-communication phase
    overruns: int = 0       # phase overruns so far, every phase
    imu_missed: int = 0     # IMU frames missed so far


def telemetry_record(values: list[int], inputs: dict[str, int], mcu: McuTelemetry,
                     cmd_ok: int, cmd_refused: int) -> dict[str, int]:
    """The TELEMETRY fields from a ControllerOutput.values list, the cycle's controller inputs
    (ControllerInputs fields) and the MCU's record."""
    from firmware.controller import OUTPUT_FIELDS

    out = dict(zip(OUTPUT_FIELDS, values))      # a cycle without control output: zeros
    rec = {name: out.get(name, 0) for name in TELEMETRY_NAMES if name in OUTPUT_FIELDS}
    for name in ("roll_q20", "pitch_q20", "yaw_q20", "sonar_cm", "ir_code", "rc1_us", "rc2_us",
                 "rc3_us", "rc4_us", "rc5_us", "oc_alarm"):
        rec[name] = inputs[name]
    rec["status"] = sum((inputs[k] & 3) << s for k, s in
                        (("imu_status", 0), ("sonar_status", 2), ("ir_status", 4), ("rc_status", 6)))
    rec["oc_alarm"] = inputs["oc_alarm"] & 0xFF
    rec.update(t_acq_us=mcu.t_acq_us, t_ctrl_us=mcu.t_ctrl_us, t_pc_us=mcu.t_pc_us,
               overruns=mcu.overruns, imu_missed=mcu.imu_missed, cmd_ok=cmd_ok, cmd_refused=cmd_refused)
    return rec


class PcLink:
    """The board's end of the PC link: commands in (any time), telemetry and replies out.

    The task pipeline (firmware/tasks.py) calls submit(bytes) from the PC UART's RX interrupt,
    apply_pending(controller) at the cycle boundary (returns (reply bytes, number applied)), and
    telemetry(rec, firmware) in the PC-communication phase.
    """

    def __init__(self, depth: int = QUEUE_DEPTH) -> None:
        self._dec = PcLinkStreamDecoder(keep_rejects=True)
        self.depth = depth
        self.pending: list[tuple[int, int, int, int]] = []   # (type, seq, id, value)
        self.replies = bytearray()          # NACKs of malformed frames, sent at the next boundary
        self.cmd_ok = 0
        self.cmd_refused = 0
        self.refused = {name: 0 for name in NACK_NAMES.values()}
        self._own = 0                       # damaged/excess frames NACKed one by one since the boundary
        self._more = 0                      # the ones after those, answered by one NACK_MORE_REFUSED

    def _refuse_frame(self, seq: int, id_: int, reason: int, value: int) -> None:
        """A damaged or excess frame: its own NACK for the first OWN_NACKS of a cycle, then counted."""
        if self._own < OWN_NACKS:
            self._own += 1
            self.replies += self._refuse(seq, id_, reason, value)
        else:
            self.cmd_refused += 1
            self.refused[NACK_NAMES[reason]] += 1
            self._more += 1

    def _refuse(self, seq: int, id_: int, reason: int, value: int) -> bytes:
        self.cmd_refused += 1
        self.refused[NACK_NAMES[reason]] += 1
        return encode_nack(seq, id_, reason, value)

    def submit(self, data: bytes) -> None:
        """Bytes received from the PC, in any chunking."""
        frames = self._dec.feed(data)
        self._nack_damaged()
        for f in frames:
            if f.type in (T_PARAM_SET, T_PARAM_GET):
                if len(self.pending) >= self.depth:
                    self._refuse_frame(f.seq, f.id, NACK_QUEUE_FULL, f.fields.get("value", 0))
                else:
                    self.pending.append((f.type, f.seq, f.id, f.fields.get("value", 0)))
            # frames of the board's own types coming back (an echo) are ignored

    def _nack_damaged(self) -> None:
        """A damaged command frame (bad CRC, wrong LEN, unknown TYPE) is answered by a NACK. For a
        bad CRC on a command of the right length, seq, id and value are echoed as received (they
        may be the damaged bytes); otherwise seq = id = 0xFF."""
        codes = {"bad_checksum": NACK_BAD_CRC, "bad_length": NACK_BAD_LENGTH, "unknown_type": NACK_UNKNOWN_TYPE}
        for _, reason, claimed in self._dec.rejects:
            code = codes.get(reason)
            if code is None:
                continue
            seq = id_ = 0xFF
            value = 0
            if reason == "bad_checksum" and claimed[2] in (T_PARAM_SET, T_PARAM_GET):
                seq, id_ = claimed[4], claimed[5]
                if claimed[2] == T_PARAM_SET:
                    value = int.from_bytes(claimed[6:10], "little", signed=True)
            self._refuse_frame(seq, id_, code, value)
        self._dec.rejects.clear()

    def apply_pending(self, controller: Any) -> tuple[bytes, int]:
        """At the cycle boundary, before the control law: apply or refuse every pending command.
        Returns (ACK/NACK bytes to send after this cycle's telemetry, number applied)."""
        if not self.pending and not self.replies:
            return b"", 0                   # the common cycle: nothing to apply, nothing to answer
        out = bytes(self.replies)
        self.replies.clear()
        if self._more:
            out += encode_nack(0xFF, 0xFF, NACK_MORE_REFUSED, min(self._more, 0x7FFFFFFF))
        self._own = self._more = 0
        applied = 0
        first_cycle = (controller.cycle + 1) & 0xFFFFFFFF
        for type_, seq, id_, value in self.pending:
            if type_ == T_PARAM_GET:
                if id_ in tunables.BY_ID:
                    self.cmd_ok += 1
                    out += encode_ack(seq, id_, controller.params[id_], first_cycle)
                else:
                    out += self._refuse(seq, id_, NACK_UNKNOWN_ID, 0)
                continue
            why = controller.set_param(id_, value)
            if why is None:
                applied += 1
                self.cmd_ok += 1
                out += encode_ack(seq, id_, value, first_cycle)
            else:
                out += self._refuse(seq, id_, NACK_UNKNOWN_ID if why == "unknown id" else NACK_OUT_OF_RANGE, value)
        self.pending.clear()
        return out, applied

    def telemetry(self, rec: Any, firmware: Any = None) -> bytes:
        """The TELEMETRY frame of one cycle from the task pipeline's CycleRecord (and, for the
        phase times and counters, the FlightFirmware: mclk_hz, last_pc_cycles, overruns,
        missed_frames); any objects with those attributes will do."""
        if firmware is None or len(rec.telemetry) != _N_OUT or len(rec.rc_us) != 5:
            return self.telemetry_reference(rec, firmware)
        if not isinstance(rec, CycleRecord):
            rec = CycleRecord(**{name: getattr(rec, name) for name in _TELEMETRY_RECORD_FIELDS})
        return self.telemetry_of(rec, firmware.mclk_hz, firmware.last_pc_cycles, sum(firmware.overruns),
                                 firmware.missed_frames)

    def telemetry_of(self, rec: CycleRecord, mclk: int, last_pc_cycles: int, overruns: int,
                     missed_frames: int) -> bytes:
        """telemetry() as the task pipeline calls it: its own CycleRecord, and the MCU's figures
        as ints.

        Speed: built by the compiled firmware/telemetry_pack.py as one flat list in the wire
        order (_TELEM_PLAN) and packed by the precompiled struct; telemetry_reference() is the
        same frame through the named record (tests/firmware/test_pclink_fast.py holds the two
        equal). A value out of its field's range makes struct refuse: that frame goes the
        reference way, which saturates."""
        frame = TELEMETRY_PACKER.frame(rec, mclk, last_pc_cycles, overruns, missed_frames, self.cmd_ok, self.cmd_refused)
        if frame is not None:
            return frame
        return self.telemetry_reference(rec, McuFigures(mclk, last_pc_cycles, overruns, missed_frames))

    def telemetry_reference(self, rec: Any, firmware: Any = None) -> bytes:
        """telemetry() through the named record (telemetry_record + encode_telemetry): the
        definition the fast path is checked against."""
        from firmware.controller import INPUT_FIELDS

        inputs = {name: 0 for name in INPUT_FIELDS}
        for name in ("imu_status", "roll_q20", "pitch_q20", "yaw_q20", "sonar_status", "sonar_cm",
                     "ir_status", "ir_code", "rc_status", "oc_alarm"):
            inputs[name] = getattr(rec, name, 0)
        rc = tuple(getattr(rec, "rc_us", ()) or (0, 0, 0, 0, 0))
        if len(rc) == 5:
            # the receiver's channel order is throttle, roll, pitch, yaw, mode (firmware/tasks.py)
            inputs.update(rc1_us=rc[1], rc2_us=rc[2], rc3_us=rc[0], rc4_us=rc[3], rc5_us=rc[4])
        return encode_telemetry(telemetry_record(list(rec.telemetry), inputs, mcu_telemetry(rec, firmware),
                                                 self.cmd_ok, self.cmd_refused))


def _telemetry_plan() -> tuple[tuple[int, ...], int]:
    """For each TELEMETRY field in wire order, its index in the flat source list of
    PcLink.telemetry: the ControllerOutput values, then _TELEM_EXTRA."""
    from firmware.controller import OUTPUT_FIELDS

    n = len(OUTPUT_FIELDS)
    where = {name: i for i, name in enumerate(OUTPUT_FIELDS)}
    where.update({name: n + j for j, name in enumerate(_TELEM_EXTRA)})
    missing = [name for name in TELEMETRY_NAMES if name not in where]
    assert not missing, f"TELEMETRY fields with no source: {missing}"
    return tuple(where[name] for name in TELEMETRY_NAMES), n


# the fields telemetry_record takes from the inputs and the MCU (they override OUTPUT_FIELDS)
_TELEM_EXTRA = ("roll_q20", "pitch_q20", "yaw_q20", "sonar_cm", "ir_code", "rc1_us", "rc2_us", "rc3_us",
                "rc4_us", "rc5_us", "status", "oc_alarm", "t_acq_us", "t_ctrl_us", "t_pc_us", "overruns",
                "imu_missed", "cmd_ok", "cmd_refused")
_TELEM_PLAN, _N_OUT = _telemetry_plan()


_TELEM_BODY0 = bytes((T_TELEMETRY, TELEMETRY_LEN))
# the one packer of TELEMETRY frames (telemetry_of; the compiled main cycle calls it directly)
TELEMETRY_PACKER = TelemetryPacker(_TELEM, _TELEM_PLAN, _N_OUT, SYNC + _TELEM_BODY0, _TELEM_BODY0)


class McuFigures:
    """The FlightFirmware figures a telemetry frame reports, as telemetry_of is given them."""

    def __init__(self, mclk_hz: int, last_pc_cycles: int, overruns: int, missed_frames: int) -> None:
        self.mclk_hz = mclk_hz
        self.last_pc_cycles = last_pc_cycles
        self.overruns = (overruns,)
        self.missed_frames = missed_frames


# what telemetry() reads of a record that is not a CycleRecord
_TELEMETRY_RECORD_FIELDS = ("telemetry", "rc_us", "t_frame_start", "t_acq_end", "t_ctrl_start", "t_ctrl_end",
                            "roll_q20", "pitch_q20", "yaw_q20", "sonar_cm", "ir_code", "imu_status",
                            "sonar_status", "ir_status", "rc_status", "oc_alarm")


def mcu_telemetry(rec: Any, firmware: Any) -> McuTelemetry:
    """Phase times (us) and counters from a CycleRecord and its FlightFirmware (times in MCLK
    cycles there); missing pieces read 0."""
    if firmware is None:
        return McuTelemetry()
    mclk = firmware.mclk_hz

    def us(a: int, b: int) -> int:
        return (b - a) * 1_000_000 // mclk if a >= 0 and b >= a else 0

    return McuTelemetry(
        t_acq_us=us(rec.t_frame_start, rec.t_acq_end),
        t_ctrl_us=us(rec.t_ctrl_start, rec.t_ctrl_end),
        t_pc_us=getattr(firmware, "last_pc_cycles", 0) * 1_000_000 // mclk,
        overruns=sum(getattr(firmware, "overruns", ())),
        imu_missed=getattr(firmware, "missed_frames", 0),
    )
