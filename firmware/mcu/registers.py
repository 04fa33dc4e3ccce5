"""Registers declared as data, the way ST's STR73x reference manual and 73x_map.h lay them out.

A block declares a tuple of `Register`s (name, byte offset from the block base, width, reset
value, access, bit fields, whether the model implements it). `RegisterFile` holds the values
and routes firmware reads and writes through the block's hooks:

- a read-only register refuses writes, a write-only one refuses reads (McuFault);
- a register that is declared but not modelled (e.g. the UART's TOR timeout register or the
  ADC's analog-watchdog thresholds) raises UnmodelledRegister on any access, so a firmware
  that relies on it fails loudly instead of silently reading 0 (the Renode habit);
- a hook may compute a read (a status register made of live flags) or act on a write (BR sets
  the baud, CR1.EN starts a timer);
- "w1c" registers clear the bits written as 1 (ADC PBR, EIC IPRn: "write 1 to clear" in
  73x_adc.c ADC_FlagClear and the EIC end-of-interrupt rule), "rc" registers clear the bits
  written as 0 (TIM SR, TB SR: 73x_tim.c TIM_FlagClear writes SR &= ~flag).

Every table is checked when it is built (`check_table`, called where each block declares its
REGISTERS): widths 8/16/32 at aligned offsets, registers that do not overlap, reset values and
fields that fit their register, fields that do not overlap each other. A table that breaks a rule
does not import.

`RegisterFile.read_at / write_at` take a byte offset and an access size (1, 2 or 4 bytes), as a
CPU's load or store does: ST's structures pad each 8- or 16-bit register to a 32-bit slot
(73x_map.h `u16 EMPTYn`), so a 32-bit access to a 16-bit register reads its value with the padding
as 0 and writes its low half; a narrower access reads or merges the bytes it covers.

The hot paths (a UART byte, a PWM update) never go through this machinery: blocks keep their
state in plain attributes and the register file reads it on demand. The stored values are a list
in table order (`RegisterFile.slots`); a block's per-cycle code reads and writes them through
indices resolved from its declared table once at import (`slot(REGISTERS, "CR")`), not by name:
the name's dict look-up was ~200 a cycle. `RegisterFile.values` is the same storage by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Final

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
    access: str = "rw"       # "rw", "r" (read-only), "w" (write-only), "rc" (cleared by writing 0), "w1c"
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


ACCESS = ("rw", "r", "w", "rc", "w1c")
# a register's access as RegisterFile keeps it per slot (UNMODELLED: declared, not modelled)
_RW: Final = 0
_R: Final = 1
_W: Final = 2
_RC: Final = 3
_W1C: Final = 4
_UNMODELLED: Final = -1


class TableError(ValueError):
    """A register table breaks a layout rule (see check_table)."""


def check_table(block: str, table: tuple[Register, ...], span: int = 0) -> tuple[Register, ...]:
    """Check a block's declared registers (the rules in the module docstring) and return them.
    span > 0: every register must also lie inside the block's `span` bytes."""
    names: set[str] = set()
    used: list[tuple[int, int, str]] = []
    for r in table:
        where = f"{block}.{r.name}"
        if r.name in names:
            raise TableError(f"{where}: declared twice")
        names.add(r.name)
        if r.width not in (8, 16, 32):
            raise TableError(f"{where}: width {r.width} is not 8, 16 or 32 bits")
        if r.offset < 0 or r.offset % (r.width // 8):
            raise TableError(f"{where}: offset 0x{r.offset:X} is not aligned to its {r.width} bits")
        if span and r.offset + r.width // 8 > span:
            raise TableError(f"{where}: offset 0x{r.offset:X} lies outside the block's 0x{span:X} bytes")
        if r.access not in ACCESS:
            raise TableError(f"{where}: access {r.access!r} is not one of {', '.join(ACCESS)}")
        if r.reset < 0 or r.reset >> r.width:
            raise TableError(f"{where}: reset 0x{r.reset:X} does not fit {r.width} bits")
        taken = 0
        for f in r.fields:
            if f.width < 1 or f.lsb < 0 or f.lsb + f.width > r.width:
                raise TableError(f"{where}.{f.name}: bits {f.lsb + f.width - 1}:{f.lsb} outside the {r.width}-bit register")
            if taken & f.mask:
                raise TableError(f"{where}.{f.name}: bits {f.lsb + f.width - 1}:{f.lsb} overlap another field")
            taken |= f.mask
        lo, hi = r.offset, r.offset + r.width // 8
        for a, b, other in used:
            if lo < b and a < hi:
                raise TableError(f"{where}: bytes 0x{lo:X}..0x{hi - 1:X} overlap {block}.{other}")
        used.append((lo, hi, r.name))
    return table


def slot(table: tuple[Register, ...], name: str) -> int:
    """The index of register `name` in `table`: its value in a RegisterFile built from the table
    (or from `unmodelled(table)`, the same layout) is `slots[index]`."""
    for i, r in enumerate(table):
        if r.name == name:
            return i
    raise KeyError(f"no register {name} in the table of {', '.join(r.name for r in table)}")


def unmodelled(table: tuple[Register, ...]) -> tuple[Register, ...]:
    """The same layout with every register declared but not modelled (a block the board does not
    use: its registers are where ST put them, and any access fails loudly)."""
    return tuple(Register(r.name, r.offset, r.width, r.reset, r.access, r.fields, False, r.doc) for r in table)


@mypyc_attr(serializable=True)   # Emulation.snapshot deep-copies it
class RegisterValues:
    """A register file's stored values by register name (the same list as its `slots`): what
    the blocks' setup code, the ports and the tests read and write."""

    def __init__(self, index: dict[str, int], slots: list[int]) -> None:
        self._index = index
        self._slots = slots

    def __getitem__(self, name: str) -> int:
        return self._slots[self._index[name]]

    def __setitem__(self, name: str, value: int) -> None:
        self._slots[self._index[name]] = value

    def __contains__(self, name: object) -> bool:
        return name in self._index


Hook = Callable[[int], int]


@mypyc_attr(serializable=True)   # Emulation.snapshot deep-copies it
class Hooks:
    """A register file's read or write hooks by register name (`on_read`, `on_write`), kept by
    slot as well (`by_slot`): an access finds its register's hook by index, not by name."""

    def __init__(self, index: dict[str, int]) -> None:
        self._index = index
        self._by_name: dict[str, Hook] = {}
        self.by_slot: list[Hook | None] = [None] * len(index)

    def __setitem__(self, name: str, fn: Hook) -> None:
        self._by_name[name] = fn
        i = self._index.get(name)
        if i is not None:
            self.by_slot[i] = fn

    def __getitem__(self, name: str) -> Hook:
        return self._by_name[name]

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def get(self, name: str) -> Hook | None:
        return self._by_name.get(name)

    def update(self, hooks: dict[str, Hook]) -> None:
        for name, fn in hooks.items():
            self[name] = fn


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
@dataclass
class RegisterFile:
    """Values of one block instance's registers, with read/write hooks.

    on_read[name](stored) -> value returned; on_write[name](value) -> value stored.
    slots[i] is the stored value of table[i] (`slot`); values[name] the same by name.
    """

    block: str
    base: int
    table: tuple[Register, ...]

    def __post_init__(self) -> None:
        self._by_name: dict[str, Register] = {r.name: r for r in self.table}
        self._by_offset: dict[int, Register] = {r.offset: r for r in self.table}
        if len(self._by_name) != len(self.table) or len(self._by_offset) != len(self.table):
            raise ValueError(f"{self.block}: duplicate register name or offset")
        self._index: dict[str, int] = {r.name: i for i, r in enumerate(self.table)}
        self.slots: list[int] = [r.reset for r in self.table]
        self.values = RegisterValues(self._index, self.slots)
        self.on_read = Hooks(self._index)
        self.on_write = Hooks(self._index)
        # the access path's view of the table, by slot: access kind, width mask, offset; and the
        # slot each byte offset of the block falls in (-1: none), so that read_at / write_at
        # find a register, its rules and its hook by index
        self._kind: list[int] = [ACCESS.index(r.access) if r.modelled else _UNMODELLED for r in self.table]
        self._width: list[int] = [r.width for r in self.table]
        self._mask: list[int] = [(1 << r.width) - 1 for r in self.table]
        self._offset: list[int] = [r.offset for r in self.table]
        self._at_byte: list[int] = [-1] * self.span
        for i, r in enumerate(self.table):
            for b in range(r.offset, r.offset + r.width // 8):
                self._at_byte[b] = i

    def reg(self, key: str | int) -> Register:
        r = self._by_name.get(key) if isinstance(key, str) else self._by_offset.get(key)
        if r is None:
            where = key if isinstance(key, str) else f"offset 0x{key:02X}"
            raise McuFault(f"{self.block}: no register {where}")
        return r

    def read(self, key: str | int) -> int:
        return self._read(self.reg(key))

    def _read(self, r: Register) -> int:
        if not r.modelled:
            raise UnmodelledRegister(f"{self.block}.{r.name} (offset 0x{r.offset:02X}) is declared but not modelled: read refused")
        if r.access == "w":
            raise McuFault(f"{self.block}.{r.name} is write-only")
        v = self.slots[self._index[r.name]]
        hook = self.on_read.by_slot[self._index[r.name]]
        if hook is not None:
            v = hook(v)
        return v & ((1 << r.width) - 1)

    def write(self, key: str | int, value: int) -> None:
        self._write(self.reg(key), value)

    def _write(self, r: Register, value: int) -> None:
        if not r.modelled:
            raise UnmodelledRegister(f"{self.block}.{r.name} (offset 0x{r.offset:02X}) is declared but not modelled: write of 0x{value:X} refused")
        if r.access == "r":
            raise McuFault(f"{self.block}.{r.name} is read-only")
        if value < 0 or value >> r.width:
            raise McuFault(f"{self.block}.{r.name}: 0x{value:X} does not fit {r.width} bits")
        i = self._index[r.name]
        if r.access == "w1c":
            value = self.slots[i] & ~value
        elif r.access == "rc":
            value = self.slots[i] & value
        hook = self.on_write.by_slot[i]
        if hook is not None:
            value = hook(value)
        self.slots[i] = value

    def _at(self, offset: int, size: int) -> tuple[Register, int]:
        """The register an access of `size` bytes at `offset` falls in, and the byte shift of the
        access inside it. A 32-bit access to an 8/16-bit register hits it with its padding."""
        if size not in (1, 2, 4) or offset % size:
            raise McuFault(f"{self.block}: {8 * size}-bit access at offset 0x{offset:02X} is not aligned")
        r = self._by_offset.get(offset)
        if r is not None:
            return r, 0
        for r in self.table:
            if r.offset < offset < r.offset + r.width // 8:
                return r, offset - r.offset
        raise McuFault(f"{self.block}: no register at offset 0x{offset:02X}")

    def _slot_at(self, offset: int, size: int) -> int:
        """The slot of the register an access of `size` bytes at `offset` falls in (as _at; the
        faults are _at's)."""
        at = self._at_byte
        i = at[offset] if 0 <= offset < len(at) else -1
        if i < 0 or (size != 1 and size != 2 and size != 4) or offset & (size - 1):
            self._at(offset, size)          # raises the fault
            raise McuFault(f"{self.block}: no register at offset 0x{offset:02X}")
        return i

    def read_at(self, offset: int, size: int = 4) -> int:
        """A CPU load of `size` bytes at byte `offset` of the block (little-endian): `_read` of
        the register, by slot."""
        i = self._slot_at(offset, size)
        kind = self._kind[i]
        shift = offset - self._offset[i]
        if kind == _W or kind == _UNMODELLED:     # refused: _read says why
            return (self._read(self.table[i]) >> (8 * shift)) & ((1 << (8 * size)) - 1)
        v = self.slots[i]
        hook = self.on_read.by_slot[i]
        if hook is not None:
            v = hook(v)
        v &= self._mask[i]
        return (v >> (8 * shift)) & ((1 << (8 * size)) - 1) if shift or size < 4 else v

    def write_at(self, offset: int, value: int, size: int = 4) -> None:
        """A CPU store of `size` bytes at byte `offset`: the register's covered bytes take the
        value, its other bytes keep their stored value; padding bytes are ignored. `_write` of
        the register, by slot."""
        i = self._slot_at(offset, size)
        value &= (1 << (8 * size)) - 1
        shift = offset - self._offset[i]
        width = self._width[i]
        if shift == 0 and 8 * size >= width:
            value &= self._mask[i]
        else:
            covered = ((1 << (8 * size)) - 1) << (8 * shift)
            value = (self.slots[i] & ~covered) | (value << (8 * shift))
        kind = self._kind[i]
        if kind == _R or kind == _UNMODELLED or value >> width:     # refused: _write says why
            self._write(self.table[i], value)
            return
        if kind == _W1C:
            value = self.slots[i] & ~value
        elif kind == _RC:
            value = self.slots[i] & value
        hook = self.on_write.by_slot[i]
        if hook is not None:
            value = hook(value)
        self.slots[i] = value

    @property
    def span(self) -> int:
        """Bytes from the base to the end of the last declared register."""
        return max((r.offset + r.width // 8 for r in self.table), default=0)

    def get_field(self, reg: str, fld: str) -> int:
        f = self.reg(reg).field(fld)
        return (self.read(reg) & f.mask) >> f.lsb

    def set_field(self, reg: str, fld: str, value: int) -> None:
        f = self.reg(reg).field(fld)
        cur = self.values[reg]
        self.write(reg, (cur & ~f.mask) | ((value << f.lsb) & f.mask))

    def address(self, name: str) -> int:
        return self.base + self.reg(name).offset
