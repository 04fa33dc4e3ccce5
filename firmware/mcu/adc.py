"""ADC: the STR73x 16-channel 10-bit analog-to-digital converter, driven through its registers.

Registers (73x_map.h ADC_TypeDef, 16-bit, 4-byte stride): CLR0..CLR4, TRA0..3 / TRB0..3 (analog
watchdog thresholds: declared, not modelled), DMAR, DMAE (DMA: not modelled), PBR, IMR, D0..D15.
Bits as ST's 73x_adc.c / 73x_adc.h set them:
- CLR0: START (bit 0, ADC_ConversionCmd), CAL (bit 1, ADC_CalibrationStart);
- CLR1: sampling prescaler (bits 2:0), conversion prescaler (bits 7:5), SPEN (bit 15): stored;
- CLR2: first channel FCH (bits 3:0), number of channels - 1 NCH (bits 9:6), SCAN (bit 15,
  ADC_ConversionMode_Scan: the chain restarts at its end; one-shot when clear);
- CLR3: the injected chain, first (3:0) and number - 1 (9:6), JSTART (bit 15): declared, a
  start refused (McuFault: injected conversions are not modelled);
- CLR4: calibration average off (bit 5), auto clock off (bit 14), power down PD (bit 15, ADC_Cmd);
- PBR: ECH (0x1, end of chain), EOC (0x2, end of each channel), JECH, JEOC, the watchdog flags;
  a flag is cleared by writing 1 (ADC_FlagClear writes PBR = flag);
- IMR: the same bits, the interrupt enables (ADC_ITConfig).

Behaviour: writing CLR0.START (with CLR4.PD clear) converts channels FCH..FCH+NCH one after the
other; each channel's pin is sampled at the start of its conversion (bus.AnalogDevice.voltage(t)),
by an event at that instant; every conversion takes `conv_cycles` (3 us, the STR730's minimum
conversion time, facts.md; the prescalers are stored, not interpreted). Each channel's end sets
PBR.EOC and its D register, the chain's end sets PBR.ECH; a flag whose IMR bit is set requests
the ADC IRQ (EIC channel 62). In one-shot mode START clears itself at the end of the chain. A
calibration (CLR0.CAL) completes at once: a choice, its duration is not modelled.
Result = floor(V / VREF_V x 1024) clamped to 0..1023 (a 10-bit converter: 1 LSB = VREF/1024).
VREF_V = 5.0 V: the STR730 runs from 5 V and its ADC reference is the analog supply (our choice
for the board, documented in docs/mcu.md, the same constant the firmware's IR table uses).

`scan()` is the firmware's driver: it writes the registers in ST's order (ADC_ChannelsSelect into
CLR2, ADC_FlagClear, ADC_ConversionCmd), and its ISR reads the D registers at the ECH interrupt.
"""

from __future__ import annotations

from typing import Callable, Final

from mypy_extensions import mypyc_attr

from firmware.mcu.addresses import BASE
from firmware.mcu.eic import Eic
from firmware.mcu.registers import Field, McuFault, Register, RegisterFile, check_table, slot
from firmware.scheduler import Callback, Scheduler
from firmware.trace import Trace
from peripherals.bus import AnalogDevice
from quadbase.ports import AnalogSource

VREF_V: Final = 5.0
FULL_SCALE: Final = 1023
PBR_ECH: Final = 0x1
PBR_EOC: Final = 0x2
PBR_JECH: Final = 0x4
PBR_JEOC: Final = 0x8
CLR0_START: Final = 0x0001
CLR0_CAL: Final = 0x0002
CLR2_SCAN: Final = 0x8000
CLR3_JSTART: Final = 0x8000
CLR4_PD: Final = 0x8000

_CHAIN = (Field("FCH", 0, 4, "first channel"), Field("NCH", 6, 4, "number of channels - 1"))

REGISTERS: tuple[Register, ...] = check_table("ADC", (
    Register("CLR0", 0x00, 16, 0, "rw", (Field("START", 0), Field("CAL", 1)), doc="control 0: start, calibration"),
    Register("CLR1", 0x04, 16, 0, "rw", (Field("SPS", 0, 3, "sampling prescaler"), Field("CPS", 5, 3, "conversion prescaler"),
                                         Field("SPEN", 15, 1, "sampling prescaler enable")), doc="control 1: prescalers"),
    Register("CLR2", 0x08, 16, 0, "rw", _CHAIN + (Field("SCAN", 15),), doc="control 2: the chain, scan mode"),
    Register("CLR3", 0x0C, 16, 0, "rw", _CHAIN + (Field("JSTART", 15),), doc="control 3: the injected chain"),
    Register("CLR4", 0x10, 16, 0, "rw", (Field("CALAVG_OFF", 5), Field("AUTO_CLOCK_OFF", 14), Field("PD", 15)),
             doc="control 4: calibration average, auto clock off, power down"),
) + tuple(Register(f"TRA{i}", 0x14 + 4 * i, 16, 0, "rw", modelled=False, doc="analog watchdog high threshold, channel") for i in range(4))
  + tuple(Register(f"TRB{i}", 0x24 + 4 * i, 16, 0, "rw", modelled=False, doc="analog watchdog low threshold, enable") for i in range(4))
  + (
    Register("DMAR", 0x34, 16, 0, "rw", modelled=False, doc="DMA channel enables"),
    Register("DMAE", 0x44, 16, 0, "rw", modelled=False, doc="DMA enable"),
    Register("PBR", 0x48, 16, 0, "w1c", (Field("ECH", 0), Field("EOC", 1), Field("JECH", 2), Field("JEOC", 3),
                                          Field("AWD", 4, 8, "analog watchdog low/high flags")),
             doc="pending bits, cleared by writing 1"),
    Register("IMR", 0x4C, 16, 0, "rw", (Field("ECH", 0), Field("EOC", 1), Field("JECH", 2), Field("JEOC", 3),
                                         Field("AWD", 4, 8)), doc="interrupt mask, bits as PBR"),
) + tuple(Register(f"D{i}", 0x50 + 4 * i, 16, 0, "r", doc=f"channel {i} result") for i in range(16)), 0x90)
# the registers' places in `slots`, resolved once from the table (the per-cycle accesses)
_CLR0: Final = slot(REGISTERS, "CLR0")
_CLR2: Final = slot(REGISTERS, "CLR2")
_CLR4: Final = slot(REGISTERS, "CLR4")
_IMR: Final = slot(REGISTERS, "IMR")
_PBR: Final = slot(REGISTERS, "PBR")
_D: Final = tuple(slot(REGISTERS, f"D{i}") for i in range(16))      # channel i's result

ADC_BASE: Final = BASE["ADC"]

Done = Callable[[int, list[int]], None]   # (t, codes of the scanned channels)


def _no_cycle() -> int:
    return -1


def volts_to_code(v: float) -> int:
    """10-bit result of a pin voltage: floor(V / VREF x 1024), clamped to 0..1023."""
    c = int(v * (1024.0 / VREF_V))
    return 0 if c < 0 else (FULL_SCALE if c > FULL_SCALE else c)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class AdcJob:
    """One chain under way: channels first..first+n-1, the next one i."""

    __slots__ = ("first", "n", "i")

    def __init__(self, first: int, n: int) -> None:
        self.first: int = first
        self.n: int = n
        self.i: int = 0


def _no_done(t: int, codes: list[int]) -> None:
    return None


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Adc:
    __slots__ = ("sched", "eic", "irq_channel", "regs", "trace", "pins", "conv_cycles",
                 "isr_cycles", "busy", "scans", "cycle_of", "_convert_cb", "_after_isr_cb", "_done",
                 "_job", "_gen", "_t_cmd")

    def __init__(self, sched: Scheduler, eic: Eic, irq_channel: int, mclk_hz: int, trace: Trace | None = None,
                 conv_us: float = 3.0, isr_cycles: int = 200) -> None:
        self.sched: Scheduler = sched
        self.eic: Eic = eic
        self.irq_channel: int = irq_channel
        self.regs = RegisterFile("ADC", ADC_BASE, REGISTERS)
        self.trace: Trace | None = trace
        self.pins: dict[int, AnalogDevice] = {}      # channel -> bus.AnalogDevice
        self.conv_cycles: int = int(round(conv_us * mclk_hz / 1e6))
        self.isr_cycles: int = isr_cycles
        self.busy: bool = False
        self.scans: int = 0
        self.cycle_of: Callable[[], int] = _no_cycle
        self._done: Done = _no_done                  # the driver's ISR consequence (scan)
        self._job: AdcJob | None = None
        self._gen: int = 0                           # bumps when a chain is stopped
        self._t_cmd: int = -1                        # the instant of the driver's register writes
        # bound once (a deep copy rebinds them)
        self._convert_cb: Callback = self._convert
        self._after_isr_cb: Callback = self._done_after_isr
        self.regs.on_write["CLR0"] = self._write_clr0
        self.regs.on_write["CLR3"] = self._write_clr3
        self.regs.write("IMR", PBR_ECH)              # the firmware's ADC_ITConfig(ADC_IT_ECH, ENABLE)

    def attach(self, channel: int, device: AnalogDevice) -> None:
        if not 0 <= channel < 16:
            raise ValueError(f"ADC channel {channel} out of 0..15")
        self.pins[channel] = device

    # --- the block, driven by its registers ---
    def _write_clr0(self, v: int) -> int:
        v &= ~CLR0_CAL                               # calibration: done at once (a choice)
        running = self._job is not None
        if v & CLR0_START and not running:
            if self.regs.slots[_CLR4] & CLR4_PD:
                raise McuFault("ADC: conversion started while powered down (CLR4.PD set: ADC_Cmd(ENABLE) first)")
            clr2 = self.regs.slots[_CLR2]
            first = clr2 & 0xF
            n = ((clr2 >> 6) & 0xF) + 1
            if first + n > 16:
                raise McuFault(f"ADC: CLR2 selects channels {first}..{first + n - 1}, past channel 15")
            self.busy = True
            self._job = AdcJob(first, n)
            self._gen += 1
            self._convert(self._t_cmd if self._t_cmd >= 0 else self.sched.now, self._gen)
        elif running and not v & CLR0_START:
            self._job = None                         # ADC_ConversionCmd(ADC_ConversionStop)
            self._gen += 1
            self.busy = False
        return v

    def _write_clr3(self, v: int) -> int:
        if v & CLR3_JSTART:
            raise McuFault("ADC: injected conversions (CLR3.JSTART) are not modelled")
        return v

    def _convert(self, t: int, gen: int) -> None:
        job = self._job
        if job is None or gen != self._gen:
            return
        i = job.i
        if i > 0:                                    # the end of the previous channel
            self._channel_end(t, job.first + i - 1)
            if job.i >= job.n:
                self._chain_end(t, job)
                return
        ch = job.first + i
        dev = self.pins.get(ch)
        if isinstance(dev, AnalogSource):
            code = volts_to_code(dev.voltage(t))     # a compiled device (the IR, the current sense): a C call
        else:
            code = volts_to_code(dev.voltage(t)) if dev is not None else 0
        self.regs.slots[_D[ch]] = code      # written at the channel's end: held until then
        job.i = i + 1
        self.sched.at(t + self.conv_cycles, self._convert_cb, gen)

    def _channel_end(self, t: int, ch: int) -> None:
        self.regs.slots[_PBR] |= PBR_EOC
        if self.regs.slots[_IMR] & PBR_EOC:
            self._request(t)

    def _chain_end(self, t: int, job: AdcJob) -> None:
        self.regs.slots[_PBR] |= PBR_ECH
        tr = self.trace
        if tr is not None:
            tr.add(t, "adc_eoc", self.cycle_of(), job.n)
        if self.regs.slots[_CLR2] & CLR2_SCAN:
            job.i = 0                                # scan mode: the chain starts again
            self._convert(t, self._gen)
        else:
            self.regs.slots[_CLR0] &= ~CLR0_START
            self._job = None
            self.busy = False
        if self.regs.slots[_IMR] & PBR_ECH:
            self._request(t)

    def _request(self, t: int) -> None:
        h = self.eic.irq_handle(t, self.irq_channel, self.isr_cycles)
        if h is not None:
            self.eic.at_exit(self.sched, h, self._after_isr_cb)

    # --- the firmware's driver and ISR ---
    def scan(self, t: int, first: int, n: int, done: Done) -> int:
        """Start a one-shot conversion of channels first..first+n-1 at t, as the firmware does
        (ADC_ChannelsSelect, ADC_FlagClear(ECH | EOC), ADC_ConversionCmd(start)); done(t, codes)
        runs at the return of the ECH interrupt. Returns the instant of the end of the chain."""
        if self.busy:
            raise RuntimeError("ADC scan started while a scan is running")
        if not (0 <= first and n >= 1 and first + n <= 16):
            raise ValueError(f"ADC scan of channels {first}..{first + n - 1}: out of 0..15")
        self.scans += 1
        self._done = done
        regs = self.regs
        regs.write("CLR2", (regs.slots[_CLR2] & 0xFFF0) | first)
        regs.write("CLR2", (regs.slots[_CLR2] & 0xFC3F) | ((n - 1) << 6))
        regs.write("PBR", PBR_ECH | PBR_EOC)
        tr = self.trace
        if tr is not None:
            tr.add(t, "adc_start", self.cycle_of(), first)
        # the driver runs at t, its ISR's instant, which may lie ahead of the scheduler's now
        self._t_cmd = t
        regs.write("CLR0", regs.slots[_CLR0] | CLR0_START)
        self._t_cmd = -1
        return t + n * self.conv_cycles

    def _done_after_isr(self, t: int, _arg: object = None) -> None:
        if not self.regs.slots[_PBR] & PBR_ECH:
            return                                   # an EOC interrupt: the driver waits for ECH
        self.regs.write("PBR", PBR_ECH | PBR_EOC)
        clr2 = self.regs.slots[_CLR2]
        first = clr2 & 0xF
        n = ((clr2 >> 6) & 0xF) + 1
        self._done(t, [self.regs.slots[_D[ch]] for ch in range(first, first + n)])
