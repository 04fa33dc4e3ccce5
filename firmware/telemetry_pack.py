"""The PC link's TELEMETRY frame of one cycle, the task pipeline's way: compiled with the main
cycle (quadhil/compiled.py), since it runs every 10 ms cycle.

firmware/pclink.py holds the wire format (TELEMETRY_FIELDS, its struct, the frame's head and the
plan that puts the sources in wire order) and builds the one TelemetryPacker from it; its
telemetry_reference() builds the same frame through the named record, the definition this is
held to (tests/firmware/test_pclink_fast.py).
"""

from __future__ import annotations

import binascii
import struct
from typing import Any, Callable

from mypy_extensions import mypyc_attr

from firmware.cycle_record import CycleRecord


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class TelemetryPacker:
    """frame(rec, ...) -> the TELEMETRY frame, or None when the record has no control output or
    a value does not fit its field (struct refuses it; pclink's reference path saturates)."""

    def __init__(self, payload: Any, plan: tuple[int, ...], n_out: int, head: bytes, body0: bytes) -> None:
        self.payload: Any = payload          # struct.Struct of the TELEMETRY payload
        self.plan: list[int] = list(plan)    # wire field i comes from source index plan[i]
        # bound once (an attribute of an Any, or of a module, is looked up at each use)
        self._pack: Callable[..., bytes] = payload.pack
        self._crc: Callable[[bytes, int], int] = binascii.crc_hqx
        self.n_out = n_out                   # ControllerOutput values at the head of the sources
        self.head = head                     # SYNC, TYPE, LEN
        self.frame_len: int = len(head) + payload.size + 2     # every frame's length (with its CRC)
        self.body0 = body0                   # TYPE, LEN: the CRC's start

    def frame(self, rec: CycleRecord, mclk: int, last_pc_cycles: int, overruns: int, missed_frames: int,
              cmd_ok: int, cmd_refused: int) -> bytes | None:
        tel = rec.telemetry
        rc = rec.rc_us
        if len(tel) != self.n_out or len(rc) != 5:
            return None
        a = rec.t_frame_start
        b = rec.t_acq_end
        t_acq = (b - a) * 1_000_000 // mclk if a >= 0 and b >= a else 0
        a = rec.t_ctrl_start
        b = rec.t_ctrl_end
        t_ctrl = (b - a) * 1_000_000 // mclk if a >= 0 and b >= a else 0
        # the sources: the ControllerOutput values, then pclink's _TELEM_EXTRA in its order; as
        # objects (list[Any]: a reference copy each, docs/design.md "Compiled Python")
        src: list[Any] = list(tel)
        src.extend((rec.roll_q20, rec.pitch_q20, rec.yaw_q20, rec.sonar_cm, rec.ir_code,
                    rc[1], rc[2], rc[0], rc[3], rc[4],
                    (rec.imu_status & 3) | (rec.sonar_status & 3) << 2 | (rec.ir_status & 3) << 4
                    | (rec.rc_status & 3) << 6,
                    rec.oc_alarm & 0xFF, t_acq, t_ctrl,
                    last_pc_cycles * 1_000_000 // mclk, overruns, missed_frames, cmd_ok, cmd_refused))
        vals: list[Any] = [src[i] for i in self.plan]
        try:
            payload: bytes = self._pack(*vals)
        except struct.error:
            return None
        crc = self._crc(self.body0 + payload, 0xFFFF)   # CRC-16/CCITT-FALSE (pclink.crc16)
        return self.head + payload + crc.to_bytes(2, "little")
