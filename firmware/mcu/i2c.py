"""I2C: the STR73x I2C master (I2C0/I2C1), standard mode, driven through its registers.

Registers (73x_map.h I2C_TypeDef, 8-bit, 4-byte stride): CR, SR1, SR2, CCR, OAR1, OAR2, DR, ECCR.
CR: PE(5) ENGC(4) START(3) ACK(2) STOP(1) ITE(0). SR1: EVF(7) ADD10(6) TRA(5) BUSY(4) BTF(3)
ADSL(2) M/SL(1) SB(0). SR2: ENDAD(5) AF(4) STOPF(3) ARLO(2) BERR(1) GCAL(0) (73x_i2c.h flags).
Clock, as 73x_i2c.c I2C_Init computes CC: standard mode (CCR.FM/SM clear) f_SCL = MCLK / (2 CC + 7),
fast mode f_SCL = MCLK / (3 CC + 9), CC the 12-bit value in CCR[6:0] + ECCR[4:0] << 7. At MCLK
32 MHz, 100 kHz: CC = (320 - 7) / 2 = 156 (CCR = 28, ECCR = 1), f_SCL = 100.3 kHz, an SCL period
of 319 cycles.
OAR1/OAR2 (own address, and OAR2's FR bits for the MCLK range that I2C_Init writes) are stored:
the slave mode is not modelled.

The master's event sequence, as 73x_i2c.c's functions and the firmware's ISR drive it (events
in the names of 73x_i2c.h, each sets SR1.EVF and, with CR.ITE, requests the I2Cn ITDDC channel):
- CR.START with CR.PE set: after the start condition (1 SCL period) EV5 = EVF BUSY M/SL SB;
  writing DR (the address, I2C_AddressSend) clears SB and sends it: 9 periods later EV6 =
  EVF BUSY M/SL + SR2.ENDAD (and TRA for a write address), or, not acknowledged, SR2.AF (an
  error: requests the I2Cn ITERR channel, 73x_eic.h I2C0ITERR = 47);
- EV6 is cleared by reading SR2 and writing CR (I2C_Cmd(ENABLE) again); as a transmitter,
  writing DR sends a byte: 9 periods later EV8 = EVF BUSY M/SL BTF TRA, or SR2.AF;
- as a receiver, clearing EV6 (and then each read of DR) clocks in the next byte: 9 periods
  later EV7 = EVF BUSY M/SL BTF; the byte is acknowledged if CR.ACK is set when it is received
  (I2C_BufferReceive clears ACK before the last byte);
- CR.START after a byte is a repeated start (EV5 again); CR.STOP sends the stop condition after
  the byte under way (1 period) and frees the bus (BUSY, M/SL clear); CR.PE clear resets the
  block's state.
A byte is 9 periods (8 bits and the acknowledge bit), START and STOP 1 period (set-up + hold,
4.7 + 4.0 us at 100 kHz); the master holds SCL low between pieces until its ISR has acted,
so each ISR's time (EIC latency + `isr_cycles`) lies between pieces. An SRF08 register read
(S, 0xE0, reg, Sr, 0xE1, two bytes, P) is 1 + 9 + 9 + 1 + 9 + 9 + 9 + 1 = 48 periods plus the
ISR gaps.

`transaction()` is the firmware's driver and ISR (`_isr`): it writes the registers as the ST
sequence above does, one step per event. NACK: the driver sends STOP and reports "nack".
Timeout: the driver gives a transaction `timeout_cycles` (default 2 ms); a bus held (`hold_until`,
a slave stretching SCL or a short) past it aborts with "timeout". Both are counted.
"""

from __future__ import annotations

from typing import Any, Callable, Final

from mypy_extensions import mypyc_attr

from firmware.mcu.eic import Eic
from firmware.mcu.addresses import BASE
from firmware.mcu.registers import Field, Register, RegisterFile, check_table, slot
from firmware.scheduler import Callback, Scheduler
from firmware.trace import Trace
from peripherals.bus import I2cDevice

REGISTERS: tuple[Register, ...] = check_table("I2C", (
    Register("CR", 0x00, 8, 0, "rw", (Field("ITE", 0), Field("STOP", 1), Field("ACK", 2),
                                      Field("START", 3), Field("ENGC", 4), Field("PE", 5))),
    Register("SR1", 0x04, 8, 0, "r", (Field("SB", 0), Field("M_SL", 1), Field("ADSL", 2), Field("BTF", 3),
                                      Field("BUSY", 4), Field("TRA", 5), Field("ADD10", 6), Field("EVF", 7))),
    Register("SR2", 0x08, 8, 0, "r", (Field("GCAL", 0), Field("BERR", 1), Field("ARLO", 2), Field("STOPF", 3),
                                      Field("AF", 4), Field("ENDAD", 5))),
    Register("CCR", 0x0C, 8, 0, "rw", (Field("CC", 0, 7), Field("FM_SM", 7))),
    Register("OAR1", 0x10, 8, 0, "rw", doc="own address (stored: the slave mode is not modelled)"),
    Register("OAR2", 0x14, 8, 0, "rw", (Field("ADD_HI", 1, 2), Field("FR", 5, 3, "MCLK range")),
             doc="own address high bits, FR: stored"),
    Register("DR", 0x18, 8, 0, "rw", doc="data"),
    Register("ECCR", 0x1C, 8, 0, "rw", (Field("CC_HI", 0, 5),), doc="extended clock control, CC[11:7]"),
), 0x20)
# the registers' places in `slots`, resolved once from the table (the per-cycle accesses)
_CCR: Final = slot(REGISTERS, "CCR")
_CR: Final = slot(REGISTERS, "CR")
_DR: Final = slot(REGISTERS, "DR")
_ECCR: Final = slot(REGISTERS, "ECCR")
_OAR2: Final = slot(REGISTERS, "OAR2")
_SR1: Final = slot(REGISTERS, "SR1")
_SR2: Final = slot(REGISTERS, "SR2")

Done = Callable[[int, bool, str, bytes], None]   # (t_stop_done, ok, reason, bytes read)

CR_ITE: Final = 0x01
CR_STOP: Final = 0x02
CR_ACK: Final = 0x04
CR_START: Final = 0x08
CR_PE: Final = 0x20
SR1_SB: Final = 0x01
SR1_MSL: Final = 0x02
SR1_BTF: Final = 0x08
SR1_BUSY: Final = 0x10
SR1_TRA: Final = 0x20
SR1_EVF: Final = 0x80
SR2_AF: Final = 0x10
SR2_ENDAD: Final = 0x20
# 73x_i2c.h events, as I2C_GetLastEvent returns them (SR2 << 8 | SR1)
EV5: Final = SR1_EVF | SR1_BUSY | SR1_MSL | SR1_SB
EV6: Final = SR1_EVF | SR1_BUSY | SR1_MSL | (SR2_ENDAD << 8)
EV7: Final = SR1_EVF | SR1_BUSY | SR1_MSL | SR1_BTF
EV8: Final = SR1_EVF | SR1_BUSY | SR1_MSL | SR1_BTF | SR1_TRA

# the bus piece under way (I2c._piece)
P_IDLE: Final = 0
P_START: Final = 1
P_ADDR: Final = 2
P_WRITE: Final = 3
P_READ: Final = 4
P_STOP: Final = 5


def _no_cycle() -> int:
    return -1


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class I2cJob:
    """The driver's transaction under way: its segments ("w", addr8, data) / ("r", addr8, n), the
    segment and byte it is at, the bytes read, the deadline."""

    __slots__ = ("segs", "seg", "pos", "data", "done", "deadline", "t0", "fail")

    def __init__(self, segs: list[tuple[str, int, bytes, int]], done: Done, deadline: int, t0: int) -> None:
        self.segs: list[tuple[str, int, bytes, int]] = segs
        self.seg: int = 0
        self.pos: int = 0
        self.data: bytearray = bytearray()
        self.done: Done = done
        self.deadline: int = deadline
        self.t0: int = t0
        self.fail: str = ""


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class I2c:
    __slots__ = ("name", "sched", "eic", "irq_channel", "err_channel", "mclk_hz", "regs", "trace", "devices",
                 "isr_cycles", "timeout_cycles", "hold_until", "busy", "nacks", "timeouts",
                 "transactions", "_job", "cycle_of", "_piece_cb", "_after_isr_cb", "_abort_cb",
                 "_piece", "_gen", "_dev", "_t_cmd", "_stop_after", "_start_after")

    def __init__(self, name: str, sched: Scheduler, eic: Eic, irq_channel: int, mclk_hz: int,
                 trace: Trace | None = None, isr_cycles: int = 150, timeout_cycles: int | None = None,
                 err_channel: int = -1) -> None:
        self.name: str = name
        self.sched: Scheduler = sched
        self.eic: Eic = eic
        self.irq_channel: int = irq_channel       # ITDDC: the data/event interrupt
        self.err_channel: int = err_channel       # ITERR: AF, ARLO, BERR (-1: same as irq_channel)
        self.mclk_hz: int = mclk_hz
        self.regs = RegisterFile(name, BASE[name], REGISTERS)
        self.trace: Trace | None = trace
        self.devices: dict[int, I2cDevice] = {}   # 7-bit address -> bus.I2cDevice
        self.isr_cycles: int = isr_cycles         # I2C event ISR (EV5/EV6/EV8/EV7 handling)
        self.timeout_cycles: int = timeout_cycles if timeout_cycles is not None else mclk_hz // 500
        self.hold_until: int = 0
        self.busy: bool = False                   # the driver's transaction under way
        self.nacks: int = 0
        self.timeouts: int = 0
        self.transactions: int = 0
        self._job: I2cJob | None = None
        self.cycle_of: Callable[[], int] = _no_cycle
        self._piece: int = P_IDLE                 # the bus piece under way
        self._gen: int = 0                        # bumps on a reset or an abort: stale piece events
        self._dev: I2cDevice | None = None        # the slave addressed
        self._t_cmd: int = -1                     # the instant of the driver's writes (ahead of now)
        self._stop_after: bool = False            # CR.STOP during a byte: stop when it ends
        self._start_after: bool = False           # CR.START during a byte: repeated start after it
        # bound once (a deep copy rebinds them)
        self._piece_cb: Callback = self._piece_done
        self._after_isr_cb: Callback = self._after_isr
        self._abort_cb: Callback = self._abort
        self.regs.on_write["CR"] = self._write_cr
        self.regs.on_write["DR"] = self._write_dr
        self.regs.on_read["DR"] = self._read_dr
        self.regs.on_read["SR2"] = self._read_sr2

    # --- configuration: I2C_Init as 73x_i2c.c writes it, then I2C_ITConfig ---
    def configure(self, scl_hz: int = 100_000) -> None:
        regs = self.regs
        regs.write("CR", regs.slots[_CR] & 0x01)                 # I2C_CR_Mask
        regs.write("CCR", 0)
        regs.write("ECCR", 0)
        regs.write("OAR1", 0)
        regs.write("OAR2", 0xE0)
        regs.read("SR1")
        regs.read("SR2")
        regs.write("DR", 0)
        regs.write("CR", regs.slots[_CR] & ~CR_PE)               # I2C_Cmd(DISABLE)
        fr = 0
        for i, top in enumerate((10_000_000, 16_670_000, 26_670_000, 40_000_000, 53_330_000, 66_000_000,
                                 80_000_000, 100_000_000)):
            if self.mclk_hz < top:
                fr = i
                break
        regs.write("OAR2", (regs.slots[_OAR2] & 0x1F) | (fr << 5))
        regs.write("CR", regs.slots[_CR] | CR_PE)                # I2C_Cmd(ENABLE): PE twice
        regs.write("CR", regs.slots[_CR] | CR_PE)
        regs.write("CR", regs.slots[_CR] | CR_ACK)
        if scl_hz <= 100_000:
            cc = (self.mclk_hz // scl_hz - 7) // 2
            regs.write("CCR", cc & 0x7F)
        else:
            cc = (self.mclk_hz // scl_hz - 9) // 3
            regs.write("CCR", (cc & 0x7F) | 0x80)
        regs.write("ECCR", (cc >> 7) & 0x1F)
        regs.write("CR", regs.slots[_CR] | CR_ITE)               # I2C_ITConfig(ENABLE)

    @property
    def scl_period(self) -> int:
        """One SCL period in MCLK cycles: 2 CC + 7 (standard mode), 3 CC + 9 (fast mode)."""
        ccr = self.regs.slots[_CCR]
        cc = (ccr & 0x7F) | ((self.regs.slots[_ECCR] & 0x1F) << 7)
        return 3 * cc + 9 if ccr & 0x80 else 2 * cc + 7

    def attach(self, device: I2cDevice) -> None:
        self.devices[(device.address >> 1) & 0x7F] = device

    # --- the block: register hooks and bus pieces ---
    def _now(self) -> int:
        return self._t_cmd if self._t_cmd >= 0 else self.sched.now

    def _write_cr(self, v: int) -> int:
        regs = self.regs
        if not v & CR_PE:
            if regs.slots[_CR] & CR_PE:       # PE clear: the block's state is reset
                self._gen += 1
                self._piece = P_IDLE
                self._stop_after = self._start_after = False
                regs.slots[_SR1] = 0
                regs.slots[_SR2] = 0
            return v & ~(CR_START | CR_STOP)
        regs.slots[_CR] = v
        if regs.slots[_SR2] & SR2_ENDAD:
            self._clear_ev6()
        sr1 = regs.slots[_SR1]
        # a byte under way, or a received byte not yet read (EV7): START and STOP wait for it
        held = self._piece != P_IDLE or (sr1 & SR1_BTF and not sr1 & SR1_TRA)
        if v & CR_START:
            if held:
                self._start_after = True
            else:
                self._begin(self._now(), P_START)
        elif v & CR_STOP:
            if held:
                self._stop_after = True
            else:
                self._begin(self._now(), P_STOP)
        return v & ~(CR_START | CR_STOP)            # both bits clear themselves

    def _clear_ev6(self) -> None:
        """EV6 cleared (SR2 read, then CR written): as a receiver the master clocks in a byte."""
        regs = self.regs
        regs.slots[_SR2] &= ~SR2_ENDAD
        sr1 = regs.slots[_SR1]
        regs.slots[_SR1] = sr1 & ~SR1_EVF
        if not sr1 & SR1_TRA:
            self._begin(self._now(), P_READ)

    def _write_dr(self, v: int) -> int:
        regs = self.regs
        sr1 = regs.slots[_SR1]
        if sr1 & SR1_SB:                        # EV5 cleared: the address byte goes out
            regs.slots[_SR1] = (sr1 & ~(SR1_SB | SR1_EVF | SR1_TRA)) | (0 if v & 1 else SR1_TRA)
            self._dev = self.devices.get((v >> 1) & 0x7F)
            self._begin(self._now(), P_ADDR, v)
        elif sr1 & SR1_TRA and sr1 & SR1_MSL and self._piece == P_IDLE:   # after EV6 or EV8: a data byte
            regs.slots[_SR1] = sr1 & ~(SR1_BTF | SR1_EVF)
            self._begin(self._now(), P_WRITE, v)
        return v

    def _read_dr(self, v: int) -> int:
        regs = self.regs
        sr1 = regs.slots[_SR1]
        if sr1 & SR1_BTF and not sr1 & SR1_TRA:  # EV7 cleared: a stop, a restart or the next byte
            regs.slots[_SR1] = sr1 & ~(SR1_BTF | SR1_EVF)
            if self._stop_after:
                self._stop_after = False
                self._begin(self._now(), P_STOP)
            elif self._start_after:
                self._start_after = False
                self._begin(self._now(), P_START)
            else:
                self._begin(self._now(), P_READ)
        return v

    def _read_sr2(self, v: int) -> int:
        self.regs.slots[_SR2] = v & SR2_ENDAD    # AF, STOPF, ARLO, BERR clear on read; ENDAD on CR write
        return v

    def _begin(self, t: int, piece: int, byte: int = 0) -> None:
        """Put a piece on the bus at t (once the bus is no longer held): START and STOP take one
        SCL period, a byte nine. The driver's deadline aborts a piece that would end past it."""
        T = self.scl_period
        dur = T if piece == P_START or piece == P_STOP else 9 * T
        begin = t if t >= self.hold_until else self.hold_until
        tc = begin + dur
        self._piece = piece
        self._gen += 1
        job = self._job
        if job is not None and tc > job.deadline and piece != P_STOP:
            self.sched.at(job.deadline, self._abort_cb, self._gen)
            return
        self.sched.at(tc, self._piece_cb, (self._gen, byte))

    def _piece_done(self, t: int, arg: tuple[int, int]) -> None:
        gen, byte = arg
        if gen != self._gen:
            return
        piece = self._piece
        self._piece = P_IDLE
        dev = self._dev
        regs = self.regs
        if piece == P_START:                    # every slave sees the start condition
            for d in self.devices.values():
                d.i2c_start(t)
            regs.slots[_SR1] = SR1_BUSY | SR1_MSL | SR1_EVF | SR1_SB
            self._event(t, False)
        elif piece == P_ADDR:
            ok = dev is not None and bool(dev.i2c_address(t, byte))
            regs.slots[_SR1] |= SR1_EVF
            regs.slots[_SR2] |= SR2_ENDAD if ok else SR2_AF
            self._event(t, not ok)
        elif piece == P_WRITE:
            ok = dev is not None and bool(dev.i2c_write(t, byte))
            regs.slots[_SR1] |= SR1_EVF | SR1_BTF
            if not ok:
                regs.slots[_SR2] |= SR2_AF
            self._event(t, not ok)
        elif piece == P_READ:
            ack = bool(regs.slots[_CR] & CR_ACK)
            regs.slots[_DR] = dev.i2c_read(t, ack) & 0xFF if dev is not None else 0xFF
            regs.slots[_SR1] |= SR1_EVF | SR1_BTF
            self._event(t, False)
        elif piece == P_STOP:                   # the bus is free, the block back in slave mode
            for d in self.devices.values():
                d.i2c_stop(t)
            self._dev = None
            regs.slots[_SR1] = 0
            self._stopped(t)

    def _event(self, t: int, error: bool) -> None:
        """An event flag is set: the interrupt, if CR.ITE, else the (polling) driver at once."""
        ch = self.err_channel if error and self.err_channel >= 0 else self.irq_channel
        h = self.eic.irq_handle(t, ch, self.isr_cycles) if self.regs.slots[_CR] & CR_ITE else None
        if h is None:
            self._isr(t)
        else:
            self.eic.at_exit(self.sched, h, self._after_isr_cb)

    def _after_isr(self, t: int, _arg: Any = None) -> None:
        self._isr(t)

    # --- the firmware's driver: a transaction, step by step from its ISR ---
    def transaction(self, t: int, segments: list[tuple[Any, ...]], done: Done) -> None:
        """segments: ("w", addr8, bytes) or ("r", addr8, n), joined by repeated STARTs, ended
        by STOP. `done(t, ok, reason, data)` runs when the STOP is complete."""
        if self.busy:
            raise RuntimeError(f"{self.name}: transaction started while the bus is busy")
        self.busy = True
        self.transactions += 1
        segs: list[tuple[str, int, bytes, int]] = []
        for seg in segments:
            if seg[0] == "w":
                segs.append(("w", int(seg[1]) & 0xFE, bytes(seg[2]), len(seg[2])))
            else:
                segs.append(("r", int(seg[1]) | 1, b"", int(seg[2])))
        addr0 = segs[0][1]
        tr = self.trace
        if tr is not None:
            tr.add(t, "i2c_start", self.cycle_of(), addr0 & 0xFE)
        self._job = I2cJob(segs, done, t + self.timeout_cycles, t)
        self._t_cmd = t
        self._cr(self.regs.slots[_CR] | CR_ACK | CR_START)     # I2C_STARTGenerate
        self._t_cmd = -1

    # the driver's own register accesses: what RegisterFile.read/write do for these registers
    # (their hooks and the store), without the table lookups, once per bus piece
    def _cr(self, v: int) -> None:
        self.regs.slots[_CR] = self._write_cr(v)

    def _dr(self, v: int) -> None:
        self.regs.slots[_DR] = self._write_dr(v)

    def _isr(self, t: int) -> None:
        """The firmware's I2C ISR: read the event (I2C_GetLastEvent) and take the next step."""
        job = self._job
        if job is None:
            return
        vals = self.regs.values
        self._t_cmd = t
        ev = vals["SR1"] | (self._read_sr2(vals["SR2"]) << 8)
        seg = job.segs[job.seg]
        if ev & (SR2_AF << 8):
            self.nacks += 1
            job.fail = "nack"
            self._cr(vals["CR"] | CR_STOP)
        elif ev == EV5:
            self._dr(seg[1])                                          # I2C_AddressSend
        elif ev & (SR2_ENDAD << 8):                                   # EV6
            if seg[0] == "r" and seg[3] == 1:
                self._cr(vals["CR"] & ~CR_ACK)                        # a single byte: NACK it
            else:
                self._cr(vals["CR"] | CR_PE)                          # clear EV6
            if seg[0] == "w":
                self._next_write(job)
        elif ev == EV8:
            self._next_write(job)
        elif ev == EV7:
            left = seg[3] - job.pos - 1                               # bytes still to come
            if left == 1:
                self._cr(vals["CR"] & ~CR_ACK)                        # the next one is the last
            elif left == 0:
                if job.seg + 1 < len(job.segs):
                    self._cr(vals["CR"] | CR_ACK | CR_START)
                else:
                    self._cr(vals["CR"] | CR_STOP)
            job.data.append(self._read_dr(vals["DR"]))
            job.pos += 1
            if left == 0:
                job.seg += 1
                job.pos = 0
        self._t_cmd = -1

    def _next_write(self, job: I2cJob) -> None:
        seg = job.segs[job.seg]
        if job.pos < seg[3]:
            b = seg[2][job.pos]
            job.pos += 1
            self._dr(b)
            return
        job.seg += 1
        job.pos = 0
        if job.seg < len(job.segs):
            self._cr(self.regs.slots[_CR] | CR_START)               # repeated start
        else:
            self._cr(self.regs.slots[_CR] | CR_STOP)

    def _stopped(self, t: int) -> None:
        job = self._job
        if job is not None:
            self._finish(t, not job.fail, job.fail or "ok")

    def _abort(self, t: int, gen: int) -> None:
        if gen != self._gen:
            return
        self.timeouts += 1
        job = self._job
        if job is not None and job.segs:
            dev0 = self.devices.get((job.segs[0][1] >> 1) & 0x7F)
            if dev0 is not None:
                dev0.i2c_stop(t)
        self._dev = None
        self._piece = P_IDLE
        self._gen += 1
        self.regs.slots[_SR1] = 0
        self.regs.slots[_SR2] = 0
        self._finish(t, False, "timeout")

    def _finish(self, t: int, ok: bool, reason: str) -> None:
        job = self._job
        assert job is not None
        self._job = None
        self.busy = False
        tr = self.trace
        if tr is not None:
            tr.add(t, "i2c_end", self.cycle_of(), 1 if ok else (2 if reason == "timeout" else 0))
        job.done(t, ok, reason, bytes(job.data))
