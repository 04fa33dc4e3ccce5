"""TB: the STR73x time-base timers TB0..TB2 (a 16-bit down-counter with an 8-bit prescaler).

Registers as 73x_map.h lays them out (TB_TypeDef, 16-bit, 4-byte stride): CR, PR, VR, CNT, SR, MR.
Bits from 73x_tb.h: CR.SC (bit 1, TB_COUNTER_Start) runs the counter, CR.ECKEN (bit 2,
TB_CLK_EXTERNAL) selects an external clock (not modelled: refused); SR.EC (bit 0) is the end of
count flag, cleared by writing 0 (TB_FlagClear: SR &= ~1); MR.ECM (bit 0, TB_ECIT_Enable) enables
its interrupt. TB_Init writes CR, then PR (the prescaler), then VR (the preload).

Behaviour: started at t0, the counter loads VR and counts down once every PR + 1 MCLK cycles; it
reaches its end of count every (VR + 1) x (PR + 1) cycles, sets SR.EC and, if MR.ECM, requests its
EIC channel (TB0 = 21, 73x_eic.h). The ISR is booked in the EIC like every other one
(`isr_cycles`), and `on_end_of_count(t)` runs at the ISR's return: that is the firmware's handler.
CNT and SR.EC are computed from the time when read; one scheduler event per end of count, only
while the interrupt is enabled (MR.ECM).
"""

from __future__ import annotations

from typing import Any, Callable, Final

from mypy_extensions import mypyc_attr

from firmware.mcu.addresses import BASE
from firmware.mcu.eic import Eic
from firmware.mcu.registers import Field, McuFault, Register, RegisterFile, check_table, slot
from firmware.scheduler import Callback, Scheduler

CR_SC: Final = 0x0002
CR_ECKEN: Final = 0x0004
SR_EC: Final = 0x0001
MR_ECM: Final = 0x0001

REGISTERS: tuple[Register, ...] = check_table("TB", (
    Register("CR", 0x00, 16, 0, "rw", (Field("SC", 1), Field("ECKEN", 2)), doc="control: SC runs the counter"),
    Register("PR", 0x04, 16, 0, "rw", (Field("PR", 0, 8),), doc="prescaler: one count every PR + 1 cycles"),
    Register("VR", 0x08, 16, 0xFFFF, "rw", doc="preload: the count starts at VR"),
    Register("CNT", 0x0C, 16, 0xFFFF, "r", doc="counter (computed from the time)"),
    Register("SR", 0x10, 16, 0, "rc", (Field("EC", 0),), doc="end of count flag, cleared by writing 0"),
    Register("MR", 0x14, 16, 0, "rw", (Field("ECM", 0),), doc="end of count interrupt enable"),
), 0x18)
# the registers' places in `slots`, resolved once from the table (the per-cycle accesses)
_CNT: Final = slot(REGISTERS, "CNT")
_CR: Final = slot(REGISTERS, "CR")
_MR: Final = slot(REGISTERS, "MR")
_PR: Final = slot(REGISTERS, "PR")
_VR: Final = slot(REGISTERS, "VR")


def _nothing(t: int) -> None:
    return None


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Tb:
    __slots__ = ("name", "sched", "eic", "irq_channel", "regs", "isr_cycles", "on_end_of_count", "t_start",
                 "_gen", "ends", "_ec_cleared", "_eoc_cb", "_after_isr_cb", "_pr_vr")

    def __init__(self, name: str, sched: Scheduler, eic: Eic | None = None, irq_channel: int = -1,
                 isr_cycles: int = 100) -> None:
        self.name: str = name
        self.sched: Scheduler = sched
        self.eic: Eic | None = eic
        self.irq_channel: int = irq_channel
        self.regs = RegisterFile(name, BASE[name], REGISTERS)
        self.isr_cycles: int = isr_cycles
        self.on_end_of_count: Callable[[int], None] = _nothing
        self.t_start: int = 0
        self._gen: int = 0               # bumps on every (re)start or stop: older events are stale
        self.ends: int = 0               # interrupts requested
        self._ec_cleared: int = -1       # when SR.EC was last cleared
        self._pr_vr: dict[int, tuple[int, int]] = {}   # restart's (PR, VR) per window
        self.regs.on_write["CR"] = self._write_cr
        self.regs.on_write["SR"] = self._write_sr
        self.regs.on_read["SR"] = self._read_sr
        self.regs.on_write["MR"] = self._write_mr
        self.regs.on_read["CNT"] = self._read_cnt
        self._eoc_cb: Callback = self._end_of_count      # bound once (a deep copy rebinds them)
        self._after_isr_cb: Callback = self._after_isr

    @property
    def period_cycles(self) -> int:
        return (self.regs.slots[_VR] + 1) * ((self.regs.slots[_PR] & 0xFF) + 1)

    def _write_cr(self, v: int) -> int:
        if v & CR_ECKEN:
            raise McuFault(f"{self.name}: the external clock (CR.ECKEN) is not modelled")
        was = self.regs.slots[_CR] & CR_SC
        now = self.sched.now
        if v & CR_SC and not was:
            self.t_start = now
            self._gen += 1
            if self.regs.slots[_MR] & MR_ECM:
                self._arm(self.t_start + self.period_cycles)
        elif was and not v & CR_SC:
            self.regs.slots[_CNT] = self._count(now)
            self._gen += 1
        return v

    def _write_mr(self, v: int) -> int:
        if v & MR_ECM and not self.regs.slots[_MR] & MR_ECM and self.regs.slots[_CR] & CR_SC:
            p = self.period_cycles
            k = (self.sched.now - self.t_start) // p + 1
            self._gen += 1
            self._arm(self.t_start + k * p)
        return v

    def restart(self, t: int, cycles: int) -> None:
        """The firmware's driver: TB_Cmd(DISABLE), TB_Init with the prescaler and preload that
        make an end of count `cycles` after t (exactly when some PR + 1 <= 256 divides it with
        VR + 1 <= 65536, else the nearest), TB_Cmd(ENABLE). t may lie ahead of the scheduler's
        now (the firmware's ISR instant). The watchdog restarts every frame: PR and VR are
        written only when they change, and the stop/start pair does what the CR hook does."""
        regs = self.regs
        pr_vr = self._pr_vr.get(cycles)
        if pr_vr is None:
            best = (cycles, 255, 0xFFFF)
            for div in range(256, 0, -1):
                n = -(-cycles // div)
                if n > 0x10000:
                    break
                err = abs(n * div - cycles)
                if err < best[0]:
                    best = (err, div - 1, n - 1)
                if err == 0:
                    break
            pr_vr = (best[1], best[2])
            self._pr_vr[cycles] = pr_vr
        v = regs.slots
        if v[_CR] & CR_SC:                           # TB_Cmd(DISABLE)
            v[_CR] &= ~CR_SC
        if v[_PR] != pr_vr[0] or v[_VR] != pr_vr[1]:
            regs.write("CR", v[_CR] & 0xFFFB)        # TB_Init
            regs.write("PR", pr_vr[0])
            regs.write("VR", pr_vr[1])
        v[_CR] |= CR_SC                              # TB_Cmd(ENABLE): the count starts at t
        self.t_start = t
        self._gen += 1
        if v[_MR] & MR_ECM:
            self._arm(t + self.period_cycles)

    def _write_sr(self, v: int) -> int:
        if not v & SR_EC:
            self._ec_cleared = self.sched.now
        return v

    def _read_sr(self, v: int) -> int:
        now = self.sched.now
        if self.regs.slots[_CR] & CR_SC:
            p = self.period_cycles
            last = self.t_start + ((now - self.t_start) // p) * p     # the last end of count
            if last > self.t_start and last > self._ec_cleared:
                return v | SR_EC
        return v

    def _arm(self, t: int) -> None:
        self.sched.at(t, self._eoc_cb, self._gen)

    def _count(self, t: int) -> int:
        if not self.regs.slots[_CR] & CR_SC:
            return self.regs.slots[_CNT]
        div = (self.regs.slots[_PR] & 0xFF) + 1
        vr = self.regs.slots[_VR]
        return vr - ((t - self.t_start) // div) % (vr + 1)

    def _read_cnt(self, _v: int) -> int:
        return self._count(self.sched.now)

    def _end_of_count(self, t: int, gen: int) -> None:
        if gen != self._gen:
            return
        if not self.regs.slots[_MR] & MR_ECM:
            return
        self.ends += 1
        self._arm(t + self.period_cycles)
        eic = self.eic
        h = eic.irq_handle(t, self.irq_channel, self.isr_cycles) if eic is not None else None
        if h is None or eic is None:
            self.on_end_of_count(t)
        else:
            eic.at_exit(self.sched, h, self._after_isr_cb)

    def _after_isr(self, t: int, _arg: Any = None) -> None:
        self.on_end_of_count(t)
