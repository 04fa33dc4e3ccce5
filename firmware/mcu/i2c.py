"""I2C: the STR73x I2C master (I2C0/I2C1), standard mode 100 kHz, interrupt driven.

Registers (73x_map.h I2C_TypeDef, 8-bit, 4-byte stride): CR, SR1, SR2, CCR, OAR1, OAR2, DR, ECCR.
CR: PE(5) ENGC(4) START(3) ACK(2) STOP(1) ITE(0). SR1: EVF(7) ADD10(6) TRA(5) BUSY(4) BTF(3)
ADSL(2) M/SL(1) SB(0). SR2: ENDAD(5) AF(4) STOPF(3) ARLO(2) BERR(1) GCAL(0) (73x_i2c.h flags).
Standard-mode clock: f_SCL = f_clk / (2 (CC + 7)), CC the 12-bit value in CCR[6:0] + ECCR
(the STR7 I2C formula); at MCLK 32 MHz, CC = 153 gives exactly 100 kHz (10 us per SCL period).

Bus timing, in SCL periods T (the master holds SCL low between pieces until its ISR has
handled the event, as the ST I2C cell does; that ISR time is added between pieces):
- START (or repeated START): 1 T (set-up + hold of the start condition, 4.7 + 4.0 us at 100 kHz);
- a byte: 9 T (8 data bits and the ACK bit);
- STOP: 1 T.
A register read of the SRF08 (write the register number, repeated START, read two bytes, STOP)
is therefore 1 + 9 + 9 + 1 + 9 + 9 + 9 + 1 = 48 T = 480 us plus six ISR gaps.

NACK: an address or data byte not acknowledged sets SR2.AF; the driver sends STOP and reports
"nack". Timeout: the driver gives a transaction `timeout_cycles` (default 2 ms); a bus held
(`hold_until`, e.g. a slave stretching SCL or a short on the bus) past it aborts with "timeout".
Both are counted.
"""

from __future__ import annotations

from typing import Any, Callable

from firmware.mcu.registers import Field, Register, RegisterFile

REGISTERS: tuple[Register, ...] = (
    Register("CR", 0x00, 8, 0, "rw", (Field("ITE", 0), Field("STOP", 1), Field("ACK", 2),
                                      Field("START", 3), Field("ENGC", 4), Field("PE", 5))),
    Register("SR1", 0x04, 8, 0, "r", (Field("SB", 0), Field("M_SL", 1), Field("ADSL", 2), Field("BTF", 3),
                                      Field("BUSY", 4), Field("TRA", 5), Field("ADD10", 6), Field("EVF", 7))),
    Register("SR2", 0x08, 8, 0, "r", (Field("GCAL", 0), Field("BERR", 1), Field("ARLO", 2), Field("STOPF", 3),
                                      Field("AF", 4), Field("ENDAD", 5))),
    Register("CCR", 0x0C, 8, 0, "rw", (Field("CC", 0, 7), Field("FM_SM", 7))),
    Register("OAR1", 0x10, 8, 0, "rw", modelled=False, doc="own address (slave mode: not used)"),
    Register("OAR2", 0x14, 8, 0, "rw", modelled=False, doc="own address high / clock (slave mode: not used)"),
    Register("DR", 0x18, 8, 0, "rw", doc="data"),
    Register("ECCR", 0x1C, 8, 0, "rw", (Field("CC_HI", 0, 5),), doc="extended clock control, CC[11:7]"),
)

I2C_BASES = {"I2C0": 0xFFFFC000, "I2C1": 0xFFFFC400}

Done = Callable[[int, bool, str, bytes], None]   # (t_stop_done, ok, reason, bytes read)


def _no_cycle() -> int:
    return -1


class I2c:
    __slots__ = ("name", "sched", "eic", "irq_channel", "mclk_hz", "regs", "trace", "devices",
                 "isr_cycles", "timeout_cycles", "hold_until", "busy", "nacks", "timeouts",
                 "transactions", "_job", "cycle_of")

    def __init__(self, name: str, sched, eic, irq_channel: int, mclk_hz: int, trace=None,
                 isr_cycles: int = 150, timeout_cycles: int | None = None) -> None:
        self.name = name
        self.sched = sched
        self.eic = eic
        self.irq_channel = irq_channel
        self.mclk_hz = mclk_hz
        self.regs = RegisterFile(name, I2C_BASES[name], REGISTERS)
        self.trace = trace
        self.devices: dict[int, object] = {}      # 7-bit address -> bus.I2cDevice
        self.isr_cycles = isr_cycles              # I2C event ISR (EV5/EV6/EV8/EV7 handling)
        self.timeout_cycles = timeout_cycles if timeout_cycles is not None else mclk_hz // 500
        self.hold_until = 0
        self.busy = False
        self.nacks = 0
        self.timeouts = 0
        self.transactions = 0
        self._job: Any = None
        self.cycle_of: Callable[[], int] = _no_cycle

    def configure(self, scl_hz: int = 100_000) -> None:
        cc = max(0, round(self.mclk_hz / (2 * scl_hz)) - 7)
        self.regs.write("CCR", cc & 0x7F)
        self.regs.write("ECCR", (cc >> 7) & 0x1F)
        self.regs.write("CR", 0x20 | 0x04 | 0x01)     # PE, ACK, ITE

    @property
    def scl_period(self) -> int:
        cc = (self.regs.values["CCR"] & 0x7F) | ((self.regs.values["ECCR"] & 0x1F) << 7)
        return 2 * (cc + 7)

    def attach(self, device) -> None:
        self.devices[(device.address >> 1) & 0x7F] = device

    # --- transactions ---
    def transaction(self, t: int, segments: list[tuple], done: Done) -> None:
        """segments: ("w", addr8, bytes) or ("r", addr8, n), joined by repeated STARTs, ended
        by STOP. `done(t, ok, reason, data)` runs when the STOP is complete."""
        if self.busy:
            raise RuntimeError(f"{self.name}: transaction started while the bus is busy")
        self.busy = True
        self.transactions += 1
        pieces: list[tuple] = []
        for seg in segments:
            pieces.append(("start",))
            if seg[0] == "w":
                pieces.append(("addr", seg[1] & 0xFE))
                pieces.extend(("write", b) for b in seg[2])
            else:
                pieces.append(("addr", seg[1] | 1))
                pieces.extend(("read", i == seg[2] - 1) for i in range(seg[2]))
        pieces.append(("stop",))
        addr0 = segments[0][1]
        if self.trace is not None:
            self.trace.add(t, "i2c_start", self.cycle_of(), addr0)
        self._job = {"pieces": pieces, "i": 0, "dev": self.devices.get((addr0 >> 1) & 0x7F),  # type: ignore
                     "data": bytearray(), "done": done, "deadline": t + self.timeout_cycles,
                     "t0": t, "fail": ""}
        self._next_piece(t)

    def _next_piece(self, t: int) -> None:
        job = self._job
        piece = job["pieces"][job["i"]]  # type: ignore
        T = self.scl_period
        dur = T if piece[0] in ("start", "stop") else 9 * T
        begin = t if t >= self.hold_until else self.hold_until
        tc = begin + dur
        if tc > job["deadline"] and piece[0] != "stop":  # type: ignore
            self.sched.at(job["deadline"], self._abort, "timeout")  # type: ignore
            return
        self.sched.at(tc, self._piece_done, piece)

    def _piece_done(self, t: int, piece: tuple) -> None:
        job = self._job
        dev = job["dev"]  # type: ignore
        kind = piece[0]
        ok = True
        if kind == "start":
            if dev is not None:
                dev.i2c_start(t)
        elif kind == "addr":
            ok = dev is not None and bool(dev.i2c_address(t, piece[1]))
        elif kind == "write":
            ok = bool(dev.i2c_write(t, piece[1]))
        elif kind == "read":
            last = piece[1]
            job["data"].append(dev.i2c_read(t, not last) & 0xFF)  # type: ignore
        else:  # stop
            if dev is not None:
                dev.i2c_stop(t)
            self._finish(t, not job["fail"], job["fail"] or "ok")  # type: ignore
            return
        if not ok:
            self.nacks += 1
            job["fail"] = "nack"  # type: ignore
            job["i"] = len(job["pieces"]) - 1      # straight to STOP  # type: ignore
        else:
            job["i"] += 1  # type: ignore
        h = self.eic.irq_handle(t, self.irq_channel, self.isr_cycles)
        if h is None:
            self._next_piece(t)          # interrupt masked: a polling driver goes on at once
        else:
            self.eic.at_exit(self.sched, h, self._after_isr)

    def _after_isr(self, t: int, _arg=None) -> None:
        self._next_piece(t)

    def _abort(self, t: int, reason: str) -> None:
        self.timeouts += 1
        job = self._job
        if job["dev"] is not None:  # type: ignore
            job["dev"].i2c_stop(t)  # type: ignore
        self._finish(t, False, reason)

    def _finish(self, t: int, ok: bool, reason: str) -> None:
        job = self._job
        self._job = None
        self.busy = False
        if self.trace is not None:
            self.trace.add(t, "i2c_end", self.cycle_of(), 1 if ok else (2 if reason == "timeout" else 0))
        job["done"](t, ok, reason, bytes(job["data"]))  # type: ignore
