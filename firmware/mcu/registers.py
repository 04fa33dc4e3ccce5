"""Registers declared as data, the way ST's STR73x reference manual and 73x_map.h lay them out.

A block declares a tuple of `Register`s (name, byte offset from the block base, width, reset
value, access, bit fields, whether the model implements it). `RegisterFile` holds the values
and routes firmware reads and writes through the block's hooks:

- a read-only register refuses writes, a write-only one refuses reads (McuFault);
- a register that is declared but not modelled (e.g. the UART's TOR timeout register or the
  ADC's analog-watchdog thresholds) raises UnmodelledRegister on any access, so a firmware
  that relies on it fails loudly instead of silently reading 0 (the Renode habit);
- a hook may compute a read (a status register made of live flags) or act on a write (BR sets
  the baud, CR1.EN starts a timer).

The hot paths (a UART byte, a PWM update) never go through this machinery: blocks keep their
state in plain attributes and the register file reads it on demand.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from mypy_extensions import mypyc_attr


class McuFault(Exception):
    """The firmware did something the hardware would not allow (a model bug or a firmware bug)."""


class UnmodelledRegister(McuFault):
    """A declared register the model does not implement was touched."""


@dataclass(frozen=True, slots=True)
class Field:
    name: str
    lsb: int
    width: int = 1
    doc: str = ""

    @property
    def mask(self) -> int:
        return ((1 << self.width) - 1) << self.lsb

    def __deepcopy__(self, memo: dict[int, Any]) -> Field:
        return self             # immutable: a copy of the machine shares the declarations


@dataclass(frozen=True, slots=True)
class Register:
    name: str
    offset: int              # bytes from the block base address
    width: int = 16          # bits
    reset: int = 0
    access: str = "rw"       # "rw", "r" (read-only), "w" (write-only), "rc" (flags cleared by writing 0)
    fields: tuple[Field, ...] = ()
    modelled: bool = True
    doc: str = ""

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"{self.name} has no field {name}")

    def __deepcopy__(self, memo: dict[int, Any]) -> Register:
        return self             # immutable: a copy of the machine shares the declarations


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
@dataclass
class RegisterFile:
    """Values of one block instance's registers, with read/write hooks.

    on_read[name](stored) -> value returned; on_write[name](value) -> value stored.
    """

    block: str
    base: int
    table: tuple[Register, ...]
    values: dict[str, int] = field(default_factory=dict)
    on_read: dict[str, Callable[[int], int]] = field(default_factory=dict)
    on_write: dict[str, Callable[[int], int]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._by_name: dict[str, Register] = {r.name: r for r in self.table}
        self._by_offset: dict[int, Register] = {r.offset: r for r in self.table}
        if len(self._by_name) != len(self.table) or len(self._by_offset) != len(self.table):
            raise ValueError(f"{self.block}: duplicate register name or offset")
        for r in self.table:
            self.values.setdefault(r.name, r.reset)

    def reg(self, key: str | int) -> Register:
        r = self._by_name.get(key) if isinstance(key, str) else self._by_offset.get(key)
        if r is None:
            where = key if isinstance(key, str) else f"offset 0x{key:02X}"
            raise McuFault(f"{self.block}: no register {where}")
        return r

    def read(self, key: str | int) -> int:
        r = self.reg(key)
        if not r.modelled:
            raise UnmodelledRegister(f"{self.block}.{r.name} (offset 0x{r.offset:02X}) is declared but not modelled: read refused")
        if r.access == "w":
            raise McuFault(f"{self.block}.{r.name} is write-only")
        v = self.values[r.name]
        hook = self.on_read.get(r.name)
        if hook is not None:
            v = hook(v)
        return v & ((1 << r.width) - 1)

    def write(self, key: str | int, value: int) -> None:
        r = self.reg(key)
        if not r.modelled:
            raise UnmodelledRegister(f"{self.block}.{r.name} (offset 0x{r.offset:02X}) is declared but not modelled: write of 0x{value:X} refused")
        if r.access == "r":
            raise McuFault(f"{self.block}.{r.name} is read-only")
        if value < 0 or value >> r.width:
            raise McuFault(f"{self.block}.{r.name}: 0x{value:X} does not fit {r.width} bits")
        hook = self.on_write.get(r.name)
        if hook is not None:
            value = hook(value)
        self.values[r.name] = value

    def get_field(self, reg: str, fld: str) -> int:
        f = self.reg(reg).field(fld)
        return (self.read(reg) & f.mask) >> f.lsb

    def set_field(self, reg: str, fld: str, value: int) -> None:
        f = self.reg(reg).field(fld)
        cur = self.values[reg]
        self.write(reg, (cur & ~f.mask) | ((value << f.lsb) & f.mask))

    def address(self, name: str) -> int:
        return self.base + self.reg(name).offset
