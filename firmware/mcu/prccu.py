"""PRCCU (power, reset and clock control unit) and CMU (clock monitor unit): MCLK from registers.

Registers as ST's 73x_map.h lays them out (PRCCU_TypeDef: CCR 0x00, VRCTR 0x04, CFR 0x08, PLLCR
0x18, SMR 0x20, RTCPR 0x28; CMU_TypeDef: 16-bit registers RCCTL..WE), reset values as
73x_prccu.c PRCCU_DeInit writes them. Bits from 73x_prccu.h and 73x_cmu.h:
- CMU CTRL.CKSEL0 (bit 0): CLOCK1 = the main oscillator (8 MHz quartz, 73x_conf.h
  Main_Oscillator) when set, the internal RC oscillator (2.34 MHz, RC_oscillator) when clear;
- CFR.DIV2 (bit 15): CLOCK2 = CLOCK1 / 2; CFR.CK2_16 (bit 3) clear: MCLK = CLOCK2 / 16;
  CFR.CSU_CKSEL (bit 0): MCLK from the PLL;
- PLLCR.MX (bits 5:4): multiplier 20, 12, 28, 16 for 0..3; PLLCR.DX (bits 2:0): divider DX + 1
  (DX = 7 switches the PLL off); MCLK = CLOCK2 x MX / (DX + 1), as PRCCU_GetFrequencyValue reads it.

ST's examples reach 32 MHz from the 8 MHz quartz with DIV2 on, PLLMUL_16, PLLDIV 2:
8 / 2 x 16 / 2 = 32 MHz. The model's clock is fixed when the board is built (the scheduler counts
MCLK cycles); `mclk_hz()` says what the registers select, and `Board` checks it against the
clock it runs at. The PLL locks at once (CFR.LOCK reads 1 while the PLL runs): a choice, no lock
time is modelled. A write of CFR that selects the PLL (CSU_CKSEL) tells `on_clock(hz)` the MCLK
the registers now give (a CPU emulator checks it against the clock it runs at).

SMR (73x_prccu.h): clearing WFI (bit 0) enters the wait-for-interrupt mode: `on_wfi()` (the CPU
stops until an interrupt) and SMR reads back in run mode once woken; the HALT mode (bit 1) is
not modelled (a McuFault). The other low-power modes, the voltage regulator and the CMU's
frequency meter and reset are declared, not modelled.
"""

from __future__ import annotations

from typing import Callable, Final

from mypy_extensions import mypyc_attr

from firmware.mcu.addresses import BASE
from firmware.mcu.registers import Field, McuFault, Register, RegisterFile, check_table

MAIN_OSCILLATOR_HZ = 8_000_000      # 73x_conf.h Main_Oscillator: the quartz of ST's boards
RC_OSCILLATOR_HZ = 2_340_000        # 73x_conf.h RC_oscillator: typical reset value
PLL_MUL = (20, 12, 28, 16)          # PLLCR.MX -> multiplier (73x_prccu.c PRCCU_GetFrequencyValue)

# Final, one per line: compiled code then uses the value itself, not a module dict look-up
# (an SMR write, one per WFI of a binary, read three of them)
CFR_CSU_CKSEL: Final = 0x0001
CFR_LOCK: Final = 0x0002
CFR_CK2_16: Final = 0x0008
CFR_DIV2: Final = 0x8000
SMR_WFI: Final = 0x0001
SMR_HALT: Final = 0x0002

PRCCU_REGISTERS: tuple[Register, ...] = check_table("PRCCU", (
    Register("CCR", 0x00, 32, 0x0, "rw", modelled=False, doc="clock control (low-power modes)"),
    Register("VRCTR", 0x04, 32, 0x14, "rw", modelled=False, doc="voltage regulator control"),
    Register("CFR", 0x08, 32, 0x8008, "rw", (
        Field("CSU_CKSEL", 0), Field("LOCK", 1), Field("CK2_16", 3), Field("SOFTRES", 5), Field("WDGRES", 6),
        Field("LVD_INT", 8), Field("LOCK_I", 11), Field("CK2_16_I", 13), Field("STOP_I", 14), Field("DIV2", 15)),
        doc="clock flags: PLL select, /16 select, DIV2"),
    Register("PLLCR", 0x18, 32, 0x07, "rw", (Field("DX", 0, 3), Field("MX", 4, 2), Field("FREF_RANGE", 6),
                                             Field("FREEN", 7)), doc="PLL: MCLK = CLOCK2 x MX / (DX + 1)"),
    Register("SMR", 0x20, 32, 0x01, "rw", (Field("WFI", 0), Field("HALT", 1)),
             doc="system mode: WFI cleared = wait for interrupt"),
    Register("RTCPR", 0x28, 32, 0x0F, "rw", modelled=False, doc="real-time clock prescaler"),
), 0x2C)

CMU_REGISTERS: tuple[Register, ...] = check_table("CMU", (
    Register("RCCTL", 0x00, 16, 0, "rw", modelled=False, doc="RC oscillator control"),
    Register("FDISP", 0x04, 16, 0, "r", modelled=False, doc="frequency display"),
    Register("FRH", 0x08, 16, 0, "rw", modelled=False, doc="frequency reference high"),
    Register("FRL", 0x0C, 16, 0, "rw", modelled=False, doc="frequency reference low"),
    Register("CTRL", 0x10, 16, 0, "rw", (Field("CKSEL0", 0), Field("CKSEL1", 1), Field("CKSEL2", 2)),
             doc="clock selection: CKSEL0 = main oscillator (set) or RC oscillator (clear)"),
    Register("STAT", 0x14, 16, 0, "rw", modelled=False, doc="status"),
    Register("IS", 0x18, 16, 0, "rw", modelled=False, doc="interrupt status"),
    Register("IM", 0x1C, 16, 0, "rw", modelled=False, doc="interrupt mask"),
    Register("EOCV", 0x20, 16, 0, "rw", modelled=False, doc="end of count value"),
    Register("WE", 0x24, 16, 0, "rw", modelled=False, doc="write enable (key sequence)"),
), 0x28)


def _nothing() -> None:
    return None


def _ignore(hz: int) -> None:
    return None


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Prccu:
    """The clock tree's registers (PRCCU + CMU) and the MCLK they select."""

    __slots__ = ("regs", "cmu", "on_wfi", "on_clock", "wfi_count")

    def __init__(self) -> None:
        self.regs = RegisterFile("PRCCU", BASE["PRCCU"], PRCCU_REGISTERS)
        self.cmu = RegisterFile("CMU", BASE["CMU"], CMU_REGISTERS)
        self.regs.on_read["CFR"] = self._read_cfr
        self.regs.on_write["CFR"] = self._write_cfr
        self.regs.on_write["SMR"] = self._write_smr
        self.on_wfi: Callable[[], None] = _nothing
        self.on_clock: Callable[[int], None] = _ignore
        self.wfi_count = 0

    def _write_cfr(self, v: int) -> int:
        self.regs.values["CFR"] = v
        if v & CFR_CSU_CKSEL and self.on_clock is not _ignore:
            self.on_clock(self.mclk_hz())      # (a bare block reports a PLL left off when asked)
        return v

    def _write_smr(self, v: int) -> int:
        if v & SMR_HALT:
            raise McuFault(f"PRCCU.SMR = 0x{v:X}: the HALT mode is not modelled")
        if not v & SMR_WFI:
            self.wfi_count += 1
            self.on_wfi()
        return SMR_WFI            # back in run mode once woken

    def _read_cfr(self, v: int) -> int:
        pll_on = (self.regs.values["PLLCR"] & 0x7) != 0x7
        return (v | CFR_LOCK) if pll_on else (v & ~CFR_LOCK)

    def mclk_hz(self) -> int:
        """MCLK as the registers select it (73x_prccu.c PRCCU_GetFrequencyValue)."""
        clock1 = MAIN_OSCILLATOR_HZ if self.cmu.values["CTRL"] & 1 else RC_OSCILLATOR_HZ
        cfr = self.regs.values["CFR"]
        clock2 = clock1 // 2 if cfr & CFR_DIV2 else clock1
        if not cfr & CFR_CK2_16:
            return clock2 // 16
        if not cfr & CFR_CSU_CKSEL:
            return clock2
        pllcr = self.regs.values["PLLCR"]
        if pllcr & 0x7 == 0x7:
            raise McuFault("PRCCU: MCLK selects the PLL (CFR.CSU_CKSEL) but the PLL is off (PLLCR.DX = 7)")
        return clock2 * PLL_MUL[(pllcr >> 4) & 3] // ((pllcr & 0x7) + 1)

    def set_clock(self, mclk_hz: int) -> bool:
        """Write the registers as ST's examples do for `mclk_hz` from the 8 MHz quartz (CMU_Init
        with CKSEL0, then PRCCU_Init: DIV2 on when it can, the PLL's MX and DX). Returns False,
        leaving the registers at reset, when no setting makes that clock."""
        for div2 in (True, False):
            clock2 = MAIN_OSCILLATOR_HZ // 2 if div2 else MAIN_OSCILLATOR_HZ
            cfr = (CFR_DIV2 if div2 else 0) | CFR_CK2_16
            if clock2 == mclk_hz:
                self.cmu.write("CTRL", self.cmu.values["CTRL"] | 1)
                self.regs.write("CFR", cfr)
                return True
            for dx in range(7):
                for mx, mul in enumerate(PLL_MUL):
                    if clock2 * mul == mclk_hz * (dx + 1):
                        self.cmu.write("CTRL", self.cmu.values["CTRL"] | 1)
                        self.regs.write("CFR", cfr)
                        self.regs.write("PLLCR", (mx << 4) | dx)
                        self.regs.write("CFR", cfr | CFR_CSU_CKSEL)
                        return True
        return False
