"""GPIO: the STR73x general-purpose I/O ports GPIO0..GPIO6 (PC0, PC1, PC2, PD).

Registers (73x_map.h GPIO_TypeDef, 16-bit, 4-byte stride): PC0, PC1, PC2 (the three
port-configuration registers: each pin's mode is the bit triple PC2.PC1.PC0, e.g. input
TTL/CMOS, push-pull output, alternate function) and PD (the port data: a read gives the input
levels, a write sets the output latches).

Modelled: PD reads the levels of the pins that have a source attached (any object with
level(t) -> 0/1, bus.PinSource; or a callable t -> bool), output latches hold what the firmware
writes. The configuration registers are stored, not interpreted (pins are what the pin table
says they are). The flight firmware reads the TD310 over-current alarms on GPIO4.0..3 at the
start of the control law (firmware/pins.py).
"""

from __future__ import annotations

from typing import Callable, Final, Union, cast

from mypy_extensions import mypyc_attr

from firmware.mcu.addresses import BASE
from firmware.mcu.registers import Register, RegisterFile, check_table, slot
from firmware.scheduler import Scheduler
from peripherals.bus import PinSource

LevelSource = Union[PinSource, Callable[[int], object]]   # level(t) -> 0/1, or fn(t) -> truthy

REGISTERS: tuple[Register, ...] = check_table("GPIO", (
    Register("PC0", 0x00, 16, 0xFFFF, "rw", doc="port configuration bit 0 of each pin"),
    Register("PC1", 0x04, 16, 0x0000, "rw", doc="port configuration bit 1 of each pin"),
    Register("PC2", 0x08, 16, 0x0000, "rw", doc="port configuration bit 2 of each pin"),
    Register("PD", 0x0C, 16, 0x0000, "rw", doc="port data: input levels on read, output latches on write"),
), 0x10)
# the registers' places in `slots`, resolved once from the table (the per-cycle accesses)
_PD: Final = slot(REGISTERS, "PD")



@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Gpio:
    __slots__ = ("name", "sched", "regs", "sources", "_levels")

    def __init__(self, name: str, sched: Scheduler) -> None:
        self.name: str = name
        self.sched: Scheduler = sched
        self.regs = RegisterFile(name, BASE[name], REGISTERS)
        self.regs.on_read["PD"] = self._read_pd_hook
        self.sources: dict[int, LevelSource] = {}       # pin number 0..15 -> level source
        self._levels: dict[int, Callable[[int], object]] = {}   # the same, as t -> level

    def attach(self, pin: int, source: LevelSource | None) -> None:
        if not 0 <= pin < 16:
            raise ValueError(f"{self.name}: pin {pin} out of 0..15")
        if source is None:
            self.sources.pop(pin, None)
            self._levels.pop(pin, None)
        else:
            self.sources[pin] = source
            level = getattr(source, "level", None)
            self._levels[pin] = cast(Callable[[int], object], level if level is not None else source)

    def _read_pd_hook(self, latches: int) -> int:
        return self.read_pd(self.sched.now, latches)

    def read_pd(self, t: int, latches: int | None = None) -> int:
        """PD as read at t: attached inputs give their level, other pins read their latch."""
        v = self.regs.slots[_PD] if latches is None else latches
        for pin, level_at in self._levels.items():
            v = (v | (1 << pin)) if level_at(t) else (v & ~(1 << pin))
        return v & 0xFFFF
