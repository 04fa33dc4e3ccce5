"""ADC: the STR73x 16-channel 10-bit analog-to-digital converter, one-shot scan with EOC interrupt.

Registers (73x_map.h ADC_TypeDef, 16-bit, 4-byte stride): CLR0..CLR4 (control: channels,
prescalers, mode, start), TRA0..3 / TRB0..3 (analog-watchdog thresholds: declared, not modelled),
DMAR, DMAE (DMA: not modelled), PBR (pending bits: ECH 0x1, EOC 0x2, JECH 0x4, JEOC 0x8),
IMR (interrupt mask, same bits), D0..D15 (results, 10 bits).

Behaviour: a scan converts channels first..first+n-1 one after the other; each channel's pin is
sampled at the start of its conversion (bus.AnalogDevice.voltage(t)); every conversion takes
`conv_cycles` (default 3 us, the STR730's minimum conversion time, facts.md; configurable). At
the end of the scan PBR.EOC is set and, if IMR.EOC, the ADC IRQ (EIC channel 62) is requested.
Result = floor(V / VREF_V x 1024) clamped to 0..1023 (a 10-bit converter: 1 LSB = VREF/1024).
VREF_V = 5.0 V: the STR730 runs from 5 V and its ADC reference is the analog supply (our choice
for the board, documented in docs/mcu.md, the same constant the firmware's IR table uses).
"""

from __future__ import annotations

from typing import Callable

from mypy_extensions import mypyc_attr

from firmware.mcu.eic import Eic
from firmware.mcu.registers import Register, RegisterFile
from firmware.scheduler import Callback, Scheduler
from firmware.trace import Trace
from peripherals.bus import AnalogDevice

VREF_V = 5.0
FULL_SCALE = 1023
PBR_ECH, PBR_EOC = 0x1, 0x2

REGISTERS: tuple[Register, ...] = (
    Register("CLR0", 0x00, 16, 0, "rw", doc="control 0 (calibration)"),
    Register("CLR1", 0x04, 16, 0, "rw", doc="control 1 (sampling / conversion prescalers)"),
    Register("CLR2", 0x08, 16, 0, "rw", doc="control 2 (injected channels)"),
    Register("CLR3", 0x0C, 16, 0, "rw", doc="control 3 (first channel, number of channels)"),
    Register("CLR4", 0x10, 16, 0, "rw", doc="control 4 (enable, scan/one-shot, start bit 0)"),
) + tuple(Register(f"TRA{i}", 0x14 + 4 * i, 16, 0, "rw", modelled=False, doc="analog watchdog low threshold") for i in range(4)) \
  + tuple(Register(f"TRB{i}", 0x24 + 4 * i, 16, 0, "rw", modelled=False, doc="analog watchdog high threshold") for i in range(4)) \
  + (
    Register("DMAR", 0x34, 16, 0, "rw", modelled=False, doc="DMA channel enables"),
    Register("DMAE", 0x44, 16, 0, "rw", modelled=False, doc="DMA enable"),
    Register("PBR", 0x48, 16, 0, "rc", doc="pending bits ECH, EOC, JECH, JEOC"),
    Register("IMR", 0x4C, 16, 0, "rw", doc="interrupt mask, bits as PBR"),
) + tuple(Register(f"D{i}", 0x50 + 4 * i, 16, 0, "r", doc=f"channel {i} result") for i in range(16))

ADC_BASE = 0xFFFFD000

Done = Callable[[int, list[int]], None]   # (t, codes of the scanned channels)


def _no_cycle() -> int:
    return -1


def volts_to_code(v: float) -> int:
    """10-bit result of a pin voltage: floor(V / VREF x 1024), clamped to 0..1023."""
    c = int(v * (1024.0 / VREF_V))
    return 0 if c < 0 else (FULL_SCALE if c > FULL_SCALE else c)


_D_NAMES = tuple(f"D{i}" for i in range(16))


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class AdcJob:
    """One scan under way: channels first..first+n-1, the next one i, the codes so far."""

    __slots__ = ("first", "n", "i", "codes", "done")

    def __init__(self, first: int, n: int, done: Done) -> None:
        self.first: int = first
        self.n: int = n
        self.i: int = 0
        self.codes: list[int] = []
        self.done: Done = done


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Adc:
    __slots__ = ("sched", "eic", "irq_channel", "regs", "trace", "pins", "conv_cycles",
                 "isr_cycles", "busy", "scans", "cycle_of", "_convert_cb", "_eoc_cb", "_after_isr_cb")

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
        # bound once (a deep copy rebinds them)
        self._convert_cb: Callback = self._convert
        self._eoc_cb: Callback = self._eoc
        self._after_isr_cb: Callback = self._done_after_isr
        self.regs.write("IMR", PBR_EOC)

    def attach(self, channel: int, device: AnalogDevice) -> None:
        if not 0 <= channel < 16:
            raise ValueError(f"ADC channel {channel} out of 0..15")
        self.pins[channel] = device

    def scan(self, t: int, first: int, n: int, done: Done) -> int:
        """Start a one-shot scan of channels first..first+n-1 at t. Returns the EOC instant.
        Channel i is sampled when its conversion starts, t + i x conv_cycles, by an event at
        that instant (so a device is never asked about the future)."""
        if self.busy:
            raise RuntimeError("ADC scan started while a scan is running")
        if not (0 <= first and n >= 1 and first + n <= 16):
            raise ValueError(f"ADC scan of channels {first}..{first + n - 1}: out of 0..15")
        self.busy = True
        self.scans += 1
        self.regs.values["CLR3"] = (first & 0xF) | ((n - 1) & 0xF) << 4
        tr = self.trace
        if tr is not None:
            tr.add(t, "adc_start", self.cycle_of(), first)
        self._convert(t, AdcJob(first, n, done))
        return t + n * self.conv_cycles

    def _convert(self, t: int, job: AdcJob) -> None:
        i = job.i
        ch = job.first + i
        dev = self.pins.get(ch)
        code = volts_to_code(dev.voltage(t)) if dev is not None else 0
        self.regs.values[_D_NAMES[ch]] = code
        job.codes.append(code)
        job.i = i + 1
        if i + 1 < job.n:
            self.sched.at(t + self.conv_cycles, self._convert_cb, job)
        else:
            self.sched.at(t + self.conv_cycles, self._eoc_cb, job)

    def _eoc(self, t: int, job: AdcJob) -> None:
        codes = job.codes
        self.busy = False
        self.regs.values["PBR"] |= PBR_EOC
        tr = self.trace
        if tr is not None:
            tr.add(t, "adc_eoc", self.cycle_of(), len(codes))
        h = self.eic.irq_handle(t, self.irq_channel, self.isr_cycles) if self.regs.values["IMR"] & PBR_EOC else None
        if h is None:
            job.done(t, codes)
        else:
            self.eic.at_exit(self.sched, h, self._after_isr_cb, job)

    def _done_after_isr(self, t: int, job: AdcJob) -> None:
        job.done(t, job.codes)
