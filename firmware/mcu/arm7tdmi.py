"""The STR730's CPU: an ARM7TDMI in ARM state, executed by unicorn, timed by cycle classes.

unicorn (QEMU's TCG as a library) runs the instructions; this module adds what the board needs
around it:

- memory as ST's STR73x map lays it out: the flash at 0x80000000 and its boot alias at 0 (one
  host buffer mapped twice, read-only: a write to flash is a fault), the 16 KB SRAM at
  0xA0000000, and MMIO windows whose reads and writes go to Python callbacks (the on-chip
  blocks);
- time: unicorn counts no cycles, so each basic block is costed once, the first time it starts,
  from its instruction words with the ARM7TDMI's cycle classes (`cost_of`, docs/mcu.md "The
  CPU"), and a block hook adds that cost as the block starts. A run is given a limit in cycles
  (the instant of the next scheduled event, PyBoy's "cycles to the next event"); blocks start
  while the CPU's time is before it, so a run may overshoot the limit by less than one block.
  The hook is C (firmware/mcu/c/cpu_clock.c, registered with libunicorn's uc_hook_add: no Python
  per block), built at first use and used after it costs a corpus of words as `cost_of` does;
  without a compiler (or QUADHIL_FASTPATH=0) the same hook runs as Python (`_on_block_py`), on
  the same state (`ClockState`), to the same cycle;
- interrupts: `enter_irq()` does what the ARM7TDMI does on IRQ (SPSR_irq = CPSR, IRQ mode with
  its banked SP and LR, I set, LR = return address + 4, PC = 0x18); with `irq_due` set and
  `clock.irq_enter` the block hook does the same at the first block boundary with CPSR.I clear
  (else the run ends there with "irq");
- idle: a branch to itself (`b .`) ends the run with reason "idle", so the machine can jump to
  the next event instead of spinning; the PRCCU's wait-for-interrupt is the machine's (a write
  to PRCCU_SMR calls `request_stop("wfi")`);
- faults: an unmapped access (data abort), a fetch from nowhere (prefetch abort), an undefined
  instruction, a write to flash, or a block callback that refused an access end the run with a
  `CpuFault` naming the instruction address and its ELF symbol.

No Python runs per instruction, nor per basic block when the C clock is there: Python runs per
MMIO access (from the C callbacks of firmware/mcu/c/mmio.c, else from ctypes callbacks given
straight to libunicorn) and per run (a slice, whose calls into libunicorn go through the C
extension of firmware/mcu/c/core_module.c, else the same in ctypes: `_PyCore`). With the C clock
the CPU runs in unicorn's virtual-TLB mode, its fill hook in cpu_clock.c: every page maps to
itself, and the SRAM's data pages are not executable in the TLB, which keeps their stores on
unicorn's fast path (docs/mcu.md "Memory").
"""

from __future__ import annotations

import ctypes
import os
import random
import struct
import sys
from bisect import bisect_right
from pathlib import Path
from typing import Any, Callable, Final

from unicorn import (UC_ARCH_ARM, UC_ERR_FETCH_PROT, UC_ERR_FETCH_UNMAPPED, UC_ERR_INSN_INVALID,
                     UC_ERR_READ_UNMAPPED, UC_ERR_WRITE_PROT, UC_ERR_WRITE_UNMAPPED, UC_HOOK_BLOCK,
                     UC_HOOK_CODE, UC_HOOK_MEM_INVALID, UC_HOOK_TLB_FILL, UC_MEM_FETCH, UC_MEM_READ, UC_MEM_WRITE,
                     UC_MODE_ARM, UC_PROT_ALL, UC_PROT_EXEC, UC_PROT_READ, UC_PROT_WRITE, UC_TLB_VIRTUAL, Uc, UcError)
from unicorn import arm_const as A
from unicorn.unicorn_py3.unicorn import uclib

from quadbase import cbuild

FLASH_BASE = 0x8000_0000
FLASH_SIZE = 256 * 1024          # STR730FZ2
RAM_BASE: Final = 0xA000_0000
RAM_SIZE: Final = 16 * 1024

MODE_USR, MODE_FIQ, MODE_IRQ, MODE_SVC, MODE_ABT, MODE_UND, MODE_SYS = 0x10, 0x11, 0x12, 0x13, 0x17, 0x1B, 0x1F
I_BIT: Final = 0x80              # CPSR's IRQ and FIQ masks (Final: the compiled machine inlines them)
F_BIT: Final = 0x40
B_SELF = 0xEAFFFFFE              # b . (always)

REG_NAMES = ("r0", "r1", "r2", "r3", "r4", "r5", "r6", "r7", "r8", "r9", "r10", "r11", "r12", "sp", "lr", "pc")
_UC_REGS = (A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2, A.UC_ARM_REG_R3, A.UC_ARM_REG_R4,
            A.UC_ARM_REG_R5, A.UC_ARM_REG_R6, A.UC_ARM_REG_R7, A.UC_ARM_REG_R8, A.UC_ARM_REG_R9,
            A.UC_ARM_REG_R10, A.UC_ARM_REG_R11, A.UC_ARM_REG_R12, A.UC_ARM_REG_SP, A.UC_ARM_REG_LR,
            A.UC_ARM_REG_PC)


class CpuFault(Exception):
    """A fault of the firmware (never of the emulator): kind, instruction address, symbol."""

    def __init__(self, kind: str, pc: int, symbol: str, detail: str) -> None:
        self.kind = kind
        self.pc = pc
        self.symbol = symbol
        self.detail = detail
        super().__init__(f"{kind} at 0x{pc:08X} ({symbol}): {detail}")


# ---------------------------------------------------------------- the cycle cost model
# ARM7TDMI Technical Reference Manual (ARM DDI 0210C), chapter 6 "Instruction Cycle Timings":
# S = sequential, N = non-sequential, I = internal cycle. With the STR730's flash at 0 wait
# states at 32 MHz every S and N cycle is one MCLK cycle (`wait_states` adds to each S and N
# instruction fetch); APB data accesses add the bridge's wait states in the MMIO callback.
def cost_of(word: int, mul_m: int = 4) -> int:
    """MCLK cycles of one executed ARM instruction (its condition passed), at 0 wait states.

    mul_m: the multiplier's early-termination cycles m (1..4, from the operand's value, which
    a static cost cannot see): 4, the worst case, is used."""
    op = (word >> 25) & 7
    rd_pc = ((word >> 12) & 0xF) == 15
    if word & 0x0FFFFFF0 == 0x012FFF10:              # BX: 2S + 1N
        return 3
    if op == 0 or op == 1:
        if op == 0 and word & 0x0F0000F0 == 0x00000090:      # multiplies
            if word & 0x00800000:                            # MULL / MLAL: 1S + (m+1)I (+1I accumulate)
                return 1 + mul_m + 1 + (1 if word & 0x00200000 else 0)
            return 1 + mul_m + (1 if word & 0x00200000 else 0)   # MUL / MLA
        if op == 0 and word & 0x0FB00FF0 == 0x01000090:      # SWP: 1S + 2N + 1I
            return 4
        if op == 0 and word & 0x0E000090 == 0x00000090:      # LDRH/STRH/LDRSB/LDRSH
            return 3 if word & 0x00100000 else 2
        if word & 0x0FBF0FFF == 0x010F0000 or word & 0x0DB0F000 == 0x0120F000:   # MRS / MSR: 1S
            return 1
        c = 1                                                # data processing: 1S
        if op == 0 and word & 0x10:                          # shift by a register: +1I
            c += 1
        if rd_pc:                                            # PC written: +1S + 1N
            c += 2
        return c
    if op == 2 or op == 3:                                   # LDR / STR
        if word & 0x00100000:                                # LDR: 1S + 1N + 1I (PC: +1S + 1N)
            return 5 if rd_pc else 3
        return 2                                             # STR: 2N
    if op == 4:                                              # LDM / STM
        n = bin(word & 0xFFFF).count("1")
        if word & 0x00100000:                                # LDM: nS + 1N + 1I (PC: +1S + 1N)
            return n + 2 + (2 if word & 0x8000 else 0)
        return max(n - 1, 0) + 2                             # STM: (n-1)S + 2N
    if op == 5:                                              # B / BL: 2S + 1N
        return 3
    if op == 7 and word & 0x01000000:                        # SWI: 2S + 1N
        return 3
    return 1                                                 # coprocessor: none on the STR730 (undefined)


def _block_cost(words: list[int], wait_states: int) -> tuple[int, int]:
    """(cost of the block if every instruction executes, refund if its last instruction is a
    conditional branch not taken: a B costs 3 taken, 1 not taken)."""
    total = 0
    for w in words:
        total += cost_of(w) + wait_states
    last = words[-1] if words else 0
    refund = 2 if ((last >> 25) & 7) == 5 and (last >> 28) != 0xE else 0
    return total, refund


# ---------------------------------------------------------------- the C clock (cpu_clock.c)
C_SOURCE = Path(__file__).resolve().parent / "c" / "cpu_clock.c"
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")
STOP_NAMES = ["", "irq", "idle", "unreadable block"]     # cpu_clock.c's codes; Python's reasons follow
_CHECK_WORDS = 20000


class ClockState(ctypes.Structure):
    """cpu_clock.c's clock_state: the CPU's time and its run's limit and stop, shared by the C
    hook and Python (every field 8 bytes, in the C's order)."""

    _fields_ = [("t", ctypes.c_int64), ("limit", ctypes.c_int64), ("prev_end", ctypes.c_int64),
                ("prev_refund", ctypes.c_int64), ("blocks", ctypes.c_int64), ("stop", ctypes.c_int64),
                ("irq_due", ctypes.c_int64), ("wait_states", ctypes.c_int64), ("cpsr_reg", ctypes.c_int64),
                ("flash_base", ctypes.c_int64), ("flash_size", ctypes.c_int64), ("ram_base", ctypes.c_int64),
                ("ram_size", ctypes.c_int64), ("cache", ctypes.c_void_p), ("emu_stop", ctypes.c_void_p),
                ("reg_read", ctypes.c_void_p), ("mem_read", ctypes.c_void_p), ("irq_enter", ctypes.c_int64),
                ("irqs", ctypes.c_int64), ("unmasked_at", ctypes.c_int64), ("spsr_reg", ctypes.c_int64),
                ("lr_reg", ctypes.c_int64), ("pc_reg", ctypes.c_int64), ("reg_write", ctypes.c_void_p),
                ("ram_exec", ctypes.c_int64), ("block_pc", ctypes.c_int64)]


def tlb_perms(vaddr: int, access: int, ram_exec: bool) -> int:
    """cpu_clock.c's qclk_tlb_perms: the unicorn permissions of the virtual-TLB entry an access
    (UC_MEM_READ, UC_MEM_WRITE, UC_MEM_FETCH) of the page at vaddr fills; the page maps to itself."""
    if access != UC_MEM_FETCH and not ram_exec and RAM_BASE <= vaddr < RAM_BASE + RAM_SIZE:
        return UC_PROT_READ | UC_PROT_WRITE
    return UC_PROT_ALL


def _block_code(words: list[int], wait_states: int) -> int:
    """cpu_clock.c's slot code of a block: ((total << 2) | kind) + 1, kind 0 no refund, 1 a
    refund of 2, 2 an idle loop."""
    if len(words) == 1 and words[0] == B_SELF:
        return 2 + 1
    total, refund = _block_cost(words, wait_states)
    return (total << 2 | (1 if refund else 0)) + 1


def _check_clock(lib: ctypes.CDLL) -> str | None:
    """None when the C costs every word of a corpus (each instruction class with random fields,
    blocks ending in conditional branches, the idle loop) as `cost_of`/`_block_cost` do."""
    rng = random.Random(7)
    words = [rng.getrandbits(32) for _ in range(_CHECK_WORDS)]
    words += [B_SELF, 0xE12FFF1E, 0xE1A0F00E, 0xE8BD8000, 0xE92D4000, 0xE0810392, 0xE0000291, 0xE1000091]
    arr = (ctypes.c_uint32 * 8)()
    for i, w in enumerate(words):
        if lib.qclk_cost_of(w) != cost_of(w):
            return f"cost_of(0x{w:08X}): C {lib.qclk_cost_of(w)}, Python {cost_of(w)}"
        block = [words[(i + k) % len(words)] for k in range(1 + i % 8)]
        if i % 3 == 0:
            block[-1] = (block[-1] & 0x0FFFFFFF) | (rng.randrange(15) << 28)   # any condition but AL
        if i % 5 == 0:
            block[-1] = (block[-1] & 0xF1FFFFFF) | (5 << 25)                   # a branch
        for k, x in enumerate(block):
            arr[k] = x
        for ws in (0, 1, 3):
            c, py = lib.qclk_block_code(arr, len(block), ws), _block_code(block, ws)
            if c != py:
                return f"block {[hex(x) for x in block]} at {ws} wait states: C code {c}, Python {py}"
    arr[0] = B_SELF
    if lib.qclk_block_code(arr, 1, 0) != _block_code([B_SELF], 0):
        return "the idle loop's code differs"
    st = ClockState()
    st.ram_base, st.ram_size = RAM_BASE, RAM_SIZE
    for ram_exec in (False, True):
        st.ram_exec = int(ram_exec)
        for a in (0, 0x400, FLASH_BASE, RAM_BASE - 1024, RAM_BASE, RAM_BASE + RAM_SIZE - 1024, RAM_BASE + RAM_SIZE,
                  0xFFFF8000, 0xFFFFFC00):
            for access in (UC_MEM_READ, UC_MEM_WRITE, UC_MEM_FETCH):
                c = lib.qclk_tlb_perms(ctypes.byref(st), a, access)
                if c != tlb_perms(a, access, ram_exec):
                    return f"TLB permissions of 0x{a:08X} ({access}, ram_exec {ram_exec}): C {c}, Python {tlb_perms(a, access, ram_exec)}"
    return None


def _open_clock(path: str | Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    lib.qclk_cost_of.argtypes = [ctypes.c_uint32]
    lib.qclk_cost_of.restype = ctypes.c_int
    lib.qclk_block_code.argtypes = [ctypes.POINTER(ctypes.c_uint32), ctypes.c_int64, ctypes.c_int64]
    lib.qclk_block_code.restype = ctypes.c_int64
    lib.qclk_tlb_perms.argtypes = [ctypes.c_void_p, ctypes.c_uint64, ctypes.c_int]
    lib.qclk_tlb_perms.restype = ctypes.c_int
    return lib


def _build_clock() -> ctypes.CDLL:
    def check(p: str) -> str | None:
        why = _check_clock(_open_clock(p))
        return None if why is None else f"C clock differs from the Python: {why}"

    hashed = [C_SOURCE, Path(__file__).resolve()]
    return _open_clock(cbuild.build_verified("libqclock", [C_SOURCE], hashed, CFLAGS, check,
                                             salt=f"check {_CHECK_WORDS}"))


CLOCK = cbuild.Loader("C clock", _build_clock)


# ---------------------------------------------------------------- the C MMIO callbacks (mmio.c)
MMIO_SOURCE = Path(__file__).resolve().parent / "c" / "mmio.c"
HAND_OVER_HEADER = MMIO_SOURCE.with_name("hand_over.h")     # included by mmio.c and core_module.c


class _MmioWindow(ctypes.Structure):
    """mmio.c's qmmio_window: the window's access and failed callables (references held by
    this structure), its base address, the address of the CPU's time and the wait states."""

    _fields_ = [("access", ctypes.py_object), ("failed", ctypes.py_object), ("base", ctypes.c_uint64),
                ("t", ctypes.c_void_p), ("wait_states", ctypes.c_int64)]


def _check_mmio(lib: ctypes.PyDLL) -> str | None:
    """None when qmmio_read/qmmio_write add the wait states to the time and call a window's
    access with (base + offset, size, value or None, time), return its value and hand an
    exception to failed."""
    seen: list[Any] = []

    def access(addr: int, size: int, value: int | None, t: int) -> int:
        seen.append((addr, size, value, t))
        if value == 0xBAD:
            raise ValueError("refused")
        return addr * 3 + size

    t = ctypes.c_int64(1 << 40)
    w = _MmioWindow(access, seen.append, 0x40000000, ctypes.addressof(t), 2)
    got = lib.qmmio_read(None, 0x14, 2, ctypes.byref(w))
    lib.qmmio_write(None, 0x20, 4, 0xFFFFFFFF, ctypes.byref(w))
    lib.qmmio_write(None, 0x24, 1, 0xBAD, ctypes.byref(w))
    want = [(0x40000014, 2, None, (1 << 40) + 2), (0x40000020, 4, 0xFFFFFFFF, (1 << 40) + 4),
            (0x40000024, 1, 0xBAD, (1 << 40) + 6)]
    if got != 0x40000014 * 3 + 2 or seen[:3] != want or len(seen) != 4 or not isinstance(seen[3], ValueError):
        return f"read gave {got:#x}, the calls {seen}"
    return None


def _open_mmio(path: str | Path) -> ctypes.PyDLL:
    lib = ctypes.PyDLL(str(path))       # the check calls it from Python: with the GIL held
    lib.qmmio_read.argtypes = [ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint, ctypes.c_void_p]
    lib.qmmio_read.restype = ctypes.c_uint64
    lib.qmmio_write.argtypes = [ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint, ctypes.c_uint64, ctypes.c_void_p]
    lib.qmmio_write.restype = None
    return lib


def _build_mmio() -> ctypes.PyDLL:
    def check(p: str) -> str | None:
        why = _check_mmio(_open_mmio(p))
        return None if why is None else f"C MMIO callbacks differ from the Python: {why}"

    flags = CFLAGS + cbuild.extension_flags()
    hashed = [MMIO_SOURCE, HAND_OVER_HEADER, Path(__file__).resolve()]
    return _open_mmio(cbuild.build_verified("libqmmio", [MMIO_SOURCE], hashed, flags, check,
                                            salt=f"python {sys.version_info[:2]}"))


MMIO = cbuild.Loader("C MMIO callbacks", _build_mmio)


# ---------------------------------------------------------------- the slice's C calls (core_module.c)
CORE_SOURCE = Path(__file__).resolve().parent / "c" / "core_module.c"
CLOCK_HEADER = C_SOURCE.with_suffix(".h")
HOOK_RAISED = -(1 << 16)          # core_module.c's run(): a hook registered through the binding raised
_EMU_START_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint64, ctypes.c_uint64,
                                 ctypes.c_size_t)
_REG_READ_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p)


def _check_core(mod: Any) -> str | None:
    """None when a Core over a stand-in engine (Python functions in place of uc_emu_start and
    uc_reg_read) runs as _PyCore does: the limit set and the stop cleared, uc_emu_start from the
    given PC or the PC register, its error as -err, the stop code, HOOK_RAISED for a binding
    hook's exception; CPSR read; request_stop keeping a stop already set; the fields."""
    st = ClockState()
    st.pc_reg, st.cpsr_reg = A.UC_ARM_REG_PC, A.UC_ARM_REG_CPSR
    calls: list[tuple[int, int]] = []
    plan = {"err": 0, "stop": 5}

    class Owner:
        _hook_exception: Any = None

    def emu_start(_uc: int, begin: int, until: int, _timeout: int, _count: int) -> int:
        calls.append((begin, until))
        st.stop = plan["stop"]
        return plan["err"]

    def reg_read(_uc: int, regid: int, out: int) -> int:
        ctypes.c_uint32.from_address(out).value = 0x8000_0100 if regid == A.UC_ARM_REG_PC else 0x6000_00D3
        return 0

    fs, fr = _EMU_START_FN(emu_start), _REG_READ_FN(reg_read)
    st.reg_read = ctypes.cast(fr, ctypes.c_void_p).value
    owner = Owner()
    core = mod.Core(1, ctypes.addressof(st), ctypes.cast(fs, ctypes.c_void_p).value, owner)
    st.stop = 9
    got = [core.run(1000, -1), st.limit, core.run(1 << 40, 0x44), st.limit]
    plan["err"] = 7
    got.append(core.run(5, -1))
    plan["err"] = 0
    owner._hook_exception = ValueError("raised in a hook")
    got.append(core.run(6, -1))
    got.append(core.cpsr())
    st.stop = 0
    core.request_stop(4)
    core.request_stop(8)
    got.append(st.stop)
    core.t, core.limit, core.irq_due, core.unmasked_at = 11, 12, 1, 14
    got += [st.t, st.limit, st.irq_due, st.unmasked_at, core.t, core.stop]
    want = [5, 1000, 5, 1 << 40, -7, HOOK_RAISED, 0x6000_00D3, 4, 11, 12, 1, 14, 11, 4]
    want_calls = [(0x8000_0100, 0xFFFFFFFF), (0x44, 0xFFFFFFFF), (0x8000_0100, 0xFFFFFFFF), (0x8000_0100, 0xFFFFFFFF)]
    if got != want or calls != want_calls:
        return f"gave {got}, called {calls}"
    seen: list[Any] = []

    def fn(a: int, b: int, c: int) -> None:
        seen.append((a, b, c))
        if len(seen) == 2:
            raise ValueError("refused")

    hook = _CODE_HOOK(core.set_call(fn, seen.append, A.UC_ARM_REG_PC, A.UC_ARM_REG_CPSR, A.UC_ARM_REG_PC))
    hook(None, 0x80, 4, id(core))
    hook(None, 0x80, 4, id(core))
    want_seen = [(0x8000_0100, 0x6000_00D3, 0x8000_0100)] * 2
    if seen[:2] != want_seen or len(seen) != 3 or not isinstance(seen[2], ValueError):
        return f"the call hook gave {seen}"
    return None


def _build_core() -> Any:
    if os.environ.get("QUADHIL_FASTPATH") == "ctypes":
        raise OSError("not tried: QUADHIL_FASTPATH=ctypes")

    def check(p: str) -> str | None:
        why = _check_core(cbuild.load_extension("_qcore", p))
        return None if why is None else f"C slice calls differ from the Python: {why}"

    flags = CFLAGS + cbuild.extension_flags()
    hashed = [CORE_SOURCE, CLOCK_HEADER, HAND_OVER_HEADER, Path(__file__).resolve()]
    path = cbuild.build_verified("_qcore", [CORE_SOURCE], hashed, flags, check, salt=f"python {sys.version}",
                                 suffix=cbuild.extension_suffix())
    return cbuild.load_extension("_qcore", path)


CORE = cbuild.Loader("C slice calls", _build_core)


def _clock_field(name: str, doc: str) -> Any:
    """An Arm7tdmi attribute that is the field `name` of its ClockState."""
    return property(lambda self: getattr(self.clock, name), lambda self, v: setattr(self.clock, name, int(v)), doc=doc)


# libunicorn's functions as a PyDLL: called with the GIL held (the binding's CDLL calls drop it,
# and every MMIO callback and hook of a run then takes it back, which cost more than the
# register's model) and without the binding's argtypes (a from_param call per argument, ~1k
# instructions a call): each argument is passed as a ctypes object or a small int
_UC = ctypes.PyDLL(uclib._name, handle=uclib._handle)
_UNTIL = ctypes.c_uint64(0xFFFFFFFF)
_NO_TIMEOUT = ctypes.c_uint64(0)
_NO_COUNT = ctypes.c_size_t(0)
_CODE_HOOK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint32, ctypes.c_void_p)
_MMIO_READ = ctypes.CFUNCTYPE(ctypes.c_uint64, ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint, ctypes.c_void_p)
_MMIO_WRITE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint, ctypes.c_uint64, ctypes.c_void_p)


class _PyCore:
    """core_module.c's Core in Python (ctypes), for an install without the extension: the same
    run(limit, pc) -> stop code (-err, HOOK_RAISED), cpsr(), request_stop(code) and fields."""

    def __init__(self, uc: Uc, clock: ClockState) -> None:
        self._uc = uc
        self._uch = uc._uch
        self.clock = clock
        self._buf = ctypes.c_uint64()
        self._ref = ctypes.byref(self._buf)

    def _reg(self, regid: int) -> int:
        self._buf.value = 0
        _UC.uc_reg_read(self._uch, regid, self._ref)
        return self._buf.value & 0xFFFFFFFF

    def run(self, limit: int, pc: int) -> int:
        st = self.clock
        st.limit = limit
        st.stop = 0
        if pc < 0:
            pc = self._reg(A.UC_ARM_REG_PC)
        err = _UC.uc_emu_start(self._uch, ctypes.c_uint64(pc), _UNTIL, _NO_TIMEOUT, _NO_COUNT)
        if err:
            return -err
        return HOOK_RAISED if self._uc._hook_exception is not None else st.stop

    def cpsr(self) -> int:
        return self._reg(A.UC_ARM_REG_CPSR)

    def request_stop(self, code: int) -> None:
        if not self.clock.stop:
            self.clock.stop = code

    t = _clock_field("t", "ClockState.t")
    limit = _clock_field("limit", "ClockState.limit")
    irq_due = _clock_field("irq_due", "ClockState.irq_due")
    stop = _clock_field("stop", "ClockState.stop")
    unmasked_at = _clock_field("unmasked_at", "ClockState.unmasked_at")


class Elf:
    """The loadable segments and symbols of an ELF32 little-endian ARM executable."""

    def __init__(self, data: bytes, name: str = "firmware") -> None:
        from quadbase.errors import InputError

        if data[:4] != b"\x7fELF" or len(data) < 52 or data[4] != 1 or data[5] != 1:
            raise InputError(f"{name}: not an ELF32 little-endian file")
        if struct.unpack_from("<H", data, 0x12)[0] != 40:
            raise InputError(f"{name}: not an ARM executable (e_machine != EM_ARM)")
        self.name = name
        self.entry: int = struct.unpack_from("<I", data, 0x18)[0]
        phoff, shoff = struct.unpack_from("<II", data, 0x1C)
        phentsize, phnum, shentsize, shnum, shstrndx = struct.unpack_from("<HHHHH", data, 0x2A)
        self.segments: list[tuple[int, bytes]] = []
        self.ram_code = False            # a segment that executes from the SRAM (PF_X at a RAM address)
        for i in range(phnum):
            p_type, off, vaddr, paddr, filesz, _memsz, flags, _align = struct.unpack_from(
                "<IIIIIIII", data, phoff + i * phentsize)
            if p_type == 1 and flags & 1 and RAM_BASE <= vaddr < RAM_BASE + RAM_SIZE:
                self.ram_code = True
            if p_type == 1 and filesz:
                if off + filesz > len(data):
                    raise InputError(f"{name}: segment {i} runs past the end of the file (byte {off + filesz})")
                self.segments.append((paddr, data[off:off + filesz]))
        self.symbols: dict[str, int] = {}
        funcs: list[tuple[int, str]] = []
        heads = [struct.unpack_from("<IIIIIIIIII", data, shoff + i * shentsize) for i in range(shnum)] if shoff else []
        for h in heads:
            if h[1] == 2:                                    # SHT_SYMTAB
                strtab = heads[h[6]]
                for k in range(h[5] // 16):
                    st_name, value, _size, info, _other, shndx = struct.unpack_from("<IIIBBH", data, h[4] + 16 * k)
                    nm = data[strtab[4] + st_name:].split(b"\0", 1)[0].decode(errors="replace")
                    if not nm or nm.startswith("$") or info & 0xF == 4:   # mapping symbols, FILE
                        continue
                    self.symbols.setdefault(nm, value)
                    if info & 0xF in (1, 2) and shndx:               # OBJECT, FUNC
                        funcs.append((value & ~1, nm))
        funcs.sort()
        self._addrs = [a for a, _ in funcs]
        self._names = [n for _, n in funcs]

    def symbol_at(self, addr: int) -> str:
        """'name+0xoff' of the symbol at or below addr (the alias at 0 maps onto the flash)."""
        if addr < FLASH_SIZE:
            addr += FLASH_BASE
        i = bisect_right(self._addrs, addr) - 1
        if i < 0:
            return "?"
        off = addr - self._addrs[i]
        return self._names[i] if off == 0 else f"{self._names[i]}+0x{off:X}"


MmioAccess = Callable[[int, int, int | None, int], int]   # (address, size in bytes, value or None: a read, t) -> read value


class Arm7tdmi:
    """The core, its memories and MMIO windows. `t` is the CPU's own time in MCLK cycles."""

    def __init__(self, wait_states: int = 0) -> None:
        self.uc = Uc(UC_ARCH_ARM, UC_MODE_ARM)
        self.uc.ctl_set_cpu_model(A.UC_CPU_ARM_926)   # the closest ARMv4T-compatible core unicorn offers
        self.wait_states = wait_states
        self._flash = ctypes.create_string_buffer(FLASH_SIZE)
        # the flash and its boot alias at 0: one buffer, read and execute only
        self.uc.mem_map_ptr(0, FLASH_SIZE, UC_PROT_READ | UC_PROT_EXEC, ctypes.addressof(self._flash))
        self.uc.mem_map_ptr(FLASH_BASE, FLASH_SIZE, UC_PROT_READ | UC_PROT_EXEC, ctypes.addressof(self._flash))
        # the SRAM in a buffer of ours too: the machine reads the firmware's variables (its
        # controller outputs and tunables, several per RC frame) without a call into unicorn
        self._ram = ctypes.create_string_buffer(RAM_SIZE)
        self._ram_addr = ctypes.addressof(self._ram)
        self.ram = memoryview(self._ram).cast("B")     # the SRAM's bytes from RAM_BASE, as unicorn sees them
        # not executable unless the ELF puts code there (load): unicorn keeps every store to a
        # page that may hold code on its slow path (2.1's cputlb.c notdirty_write: a memory
        # region look-up per store), the stack's and the data's too if they were executable
        self.uc.mem_map_ptr(RAM_BASE, RAM_SIZE, UC_PROT_READ | UC_PROT_WRITE, self._ram_addr)
        # the clock: time, limit and stop live in one C struct, the block hook's (C or Python)
        self.clock = st = ClockState()
        st.prev_end = -1
        st.wait_states = wait_states
        st.cpsr_reg = A.UC_ARM_REG_CPSR
        st.flash_base, st.flash_size, st.ram_base, st.ram_size = FLASH_BASE, FLASH_SIZE, RAM_BASE, RAM_SIZE
        self._cache = (ctypes.c_int32 * (2 * FLASH_SIZE // 4 + RAM_SIZE // 4))()
        st.cache = ctypes.addressof(self._cache)
        st.emu_stop = ctypes.cast(uclib.uc_emu_stop, ctypes.c_void_p).value
        st.reg_read = ctypes.cast(uclib.uc_reg_read, ctypes.c_void_p).value
        st.mem_read = ctypes.cast(uclib.uc_mem_read, ctypes.c_void_p).value
        st.reg_write = ctypes.cast(uclib.uc_reg_write, ctypes.c_void_p).value
        st.spsr_reg, st.lr_reg, st.pc_reg = A.UC_ARM_REG_SPSR, A.UC_ARM_REG_LR, A.UC_ARM_REG_PC
        self._reasons = list(STOP_NAMES)
        self._costs: dict[int, int] = {}          # the Python hook's cache: address -> slot code
        self.fault: CpuFault | None = None
        self._hook_exc: BaseException | None = None   # raised in an MMIO callback: re-raised by run()
        self.elf: Elf | None = None
        self.symbol: Callable[[int], str] = lambda a: "?"
        self._mmio_keep: list[Any] = []
        # registers straight through libunicorn (the binding's reg_read picks a class per call)
        self._uch = self.uc._uch
        self._rbuf = ctypes.c_uint64()
        self._rref = ctypes.byref(self._rbuf)
        self._args_ids = (ctypes.c_int * 3)(A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2)
        self._args_buf = (ctypes.c_uint64 * 3)()
        self._args_ptrs = (ctypes.c_void_p * 3)(*(ctypes.addressof(self._args_buf) + 8 * i for i in range(3)))
        self.clock_lib = CLOCK.get()
        if self.clock_lib is not None:
            h = ctypes.c_size_t()
            fn = ctypes.cast(self.clock_lib.qclk_on_block, ctypes.c_void_p)
            err = uclib.uc_hook_add(self.uc._uch, ctypes.byref(h), UC_HOOK_BLOCK, fn,
                                    ctypes.c_void_p(ctypes.addressof(st)), ctypes.c_uint64(1), ctypes.c_uint64(0))
            if err:
                raise UcError(err)
            # the virtual TLB (cpu_clock.c qclk_tlb_fill): the SRAM's stores on unicorn's fast path
            self.uc.ctl_set_tlb_mode(UC_TLB_VIRTUAL)
            fn = ctypes.cast(self.clock_lib.qclk_tlb_fill, ctypes.c_void_p)
            err = uclib.uc_hook_add(self.uc._uch, ctypes.byref(h), UC_HOOK_TLB_FILL, fn,
                                    ctypes.c_void_p(ctypes.addressof(st)), ctypes.c_uint64(1), ctypes.c_uint64(0))
            if err:
                raise UcError(err)
        else:
            self.uc.hook_add(UC_HOOK_BLOCK, self._on_block_py)
        # a slice's calls into libunicorn: the C extension (core_module.c), else the same in ctypes
        core = CORE.get()
        self.core: Any = (core.Core(self._uch.value, ctypes.addressof(st), ctypes.cast(uclib.uc_emu_start, ctypes.c_void_p).value,
                                    self.uc) if core is not None else _PyCore(self.uc, st))
        self._fault_stop = self.stop_code("fault")      # a refused access (fail) or a callback's exception
        self._calls = 0                  # add_call's hooks through the C core (it holds one)
        self.bad_address: int = -1       # the address of the last invalid access (for the fault report)
        # an invalid access anywhere but the SRAM, which is all mapped (a write to the flash is
        # one): a memory hook over the SRAM would keep its stores on unicorn's slow path too
        self.uc.hook_add(UC_HOOK_MEM_INVALID, self._on_invalid, None, 0, RAM_BASE - 1)
        self.uc.hook_add(UC_HOOK_MEM_INVALID, self._on_invalid, None, RAM_BASE + RAM_SIZE, 0xFFFFFFFF)
        self._breaks: dict[int, int] = {}       # address -> hook handle
        self._resume_at: int = -1

    # the clock's state, shared with the block hook
    t = _clock_field("t", "The CPU's own time, MCLK cycles.")
    limit = _clock_field("limit", "Blocks start while t is below it (the next scheduled event).")
    irq_due = _clock_field("irq_due", "An interrupt is waiting: taken (or the run ends) at the first block with CPSR.I clear.")

    @property
    def instr_blocks(self) -> int:
        return self.clock.blocks

    # ---------------------------------------------------------------- set-up
    def load(self, elf: Elf) -> None:
        self.elf = elf
        self.symbol = elf.symbol_at
        if elf.ram_code:
            self.uc.mem_protect(RAM_BASE, RAM_SIZE, UC_PROT_ALL)    # functions run from the SRAM
            self.clock.ram_exec = 1
        for addr, data in elf.segments:
            if FLASH_BASE <= addr and addr + len(data) <= FLASH_BASE + FLASH_SIZE:
                ctypes.memmove(ctypes.addressof(self._flash) + addr - FLASH_BASE, data, len(data))
            elif RAM_BASE <= addr and addr + len(data) <= RAM_BASE + RAM_SIZE:
                self.uc.mem_write(addr, data)
            else:
                from quadbase.errors import InputError

                raise InputError(f"{elf.name}: a segment at 0x{addr:08X} ({len(data)} bytes) lies outside "
                                 f"the STR730's flash (0x{FLASH_BASE:08X}, {FLASH_SIZE // 1024} KB) and RAM "
                                 f"(0x{RAM_BASE:08X}, {RAM_SIZE // 1024} KB)")

    def patch_flash(self, addr: int, data: bytes) -> None:
        """Change the flash image (a configuration word) before power-on."""
        ctypes.memmove(ctypes.addressof(self._flash) + addr - FLASH_BASE, data, len(data))

    def add_mmio(self, base: int, size: int, access: MmioAccess, wait_states: int = 0) -> None:
        """Reads and writes of [base, base + size) add `wait_states` cycles to the CPU's time t
        (the bus's) and call access(address, size, value or None for a read, t), from mmio.c's
        C callbacks (through the C API, the GIL held); without them (no
        compiler or Python headers, QUADHIL_FASTPATH=0) from ctypes callbacks given straight to
        libunicorn (the binding's wrappers cost about as much as the block's own model). An
        exception ends the run and is raised by run(), as the binding does."""
        lib = MMIO.get()
        if lib is not None:
            w = _MmioWindow(access, self.hook_failed, base, ctypes.addressof(self.clock), wait_states)
            self._mmio_keep.append(w)            # libunicorn holds a bare pointer to it
            ud = ctypes.c_void_p(ctypes.addressof(w))
            rd: Any = ctypes.cast(lib.qmmio_read, ctypes.c_void_p)
            wr: Any = ctypes.cast(lib.qmmio_write, ctypes.c_void_p)
        else:
            clock = self.clock

            def read(_h: int, off: int, sz: int, _ud: int) -> int:
                try:
                    clock.t += wait_states
                    return access(base + off, sz, None, clock.t)
                except BaseException as e:       # noqa: BLE001 (re-raised by run())
                    self.hook_failed(e)
                    return 0

            def write(_h: int, off: int, sz: int, value: int, _ud: int) -> None:
                try:
                    clock.t += wait_states
                    access(base + off, sz, value, clock.t)
                except BaseException as e:       # noqa: BLE001
                    self.hook_failed(e)

            cr, cw = _MMIO_READ(read), _MMIO_WRITE(write)
            self._mmio_keep += [cr, cw]          # libunicorn holds bare pointers: keep them alive
            ud, rd, wr = None, ctypes.cast(cr, ctypes.c_void_p), ctypes.cast(cw, ctypes.c_void_p)
        err = uclib.uc_mmio_map(self.uc._uch, base, size, rd, ud, wr, ud)
        if err:
            raise UcError(err)

    def hook_failed(self, e: BaseException) -> None:
        """An exception inside a callback from libunicorn: stop the run; run() raises it (the
        stop code says so whatever stop was asked before, so a slice's quick look at it sees)."""
        if self._hook_exc is None:
            self._hook_exc = e
        self.clock.stop = self._fault_stop
        self.uc.emu_stop()

    def reset(self) -> None:
        """Power-on: SVC mode, IRQ and FIQ masked, PC at the reset vector (the flash alias)."""
        self.uc.reg_write(A.UC_ARM_REG_CPSR, MODE_SVC | I_BIT | F_BIT)
        self.uc.reg_write(A.UC_ARM_REG_PC, 0)

    # ---------------------------------------------------------------- registers
    def _rd(self, regid: int) -> int:
        self._rbuf.value = 0
        _UC.uc_reg_read(self._uch, regid, self._rref)
        return self._rbuf.value & 0xFFFFFFFF

    def _wr(self, regid: int, v: int) -> None:
        self._rbuf.value = v & 0xFFFFFFFF
        _UC.uc_reg_write(self._uch, regid, self._rref)

    @property
    def pc(self) -> int:
        return self._rd(A.UC_ARM_REG_PC)

    @property
    def cpsr(self) -> int:
        return self._rd(A.UC_ARM_REG_CPSR)

    def reg(self, i: int) -> int:
        return self._rd(_UC_REGS[i])

    def set_reg(self, i: int, v: int) -> None:
        self._wr(_UC_REGS[i], v)

    def regs(self) -> list[int]:
        return [self._rd(r) for r in _UC_REGS] + [self.cpsr]

    def read_mem(self, addr: int, n: int) -> bytes:
        if RAM_BASE <= addr and addr + n <= RAM_BASE + RAM_SIZE:
            return ctypes.string_at(self._ram_addr + addr - RAM_BASE, n)
        return bytes(self.uc.mem_read(addr, n))

    def write_mem(self, addr: int, data: bytes) -> None:
        self.uc.mem_write(addr, data)

    @property
    def irq_masked(self) -> bool:
        return bool(self.cpsr & I_BIT)

    def enter_irq(self, ret: int = -1) -> None:
        """Take an IRQ as the ARM7TDMI does between two instructions (ret: the address of the
        next one, else PC)."""
        cpsr = self.cpsr
        if ret < 0:
            ret = self.pc
        self._wr(A.UC_ARM_REG_CPSR, (cpsr & ~0x3F) | MODE_IRQ | I_BIT)   # ARM state, IRQ mode
        self._wr(A.UC_ARM_REG_SPSR, cpsr)
        self._wr(A.UC_ARM_REG_LR, ret + 4)
        self._wr(A.UC_ARM_REG_PC, 0x18)
        self.clock.t += 3          # the exception entry: 2S + 1N (TRM 6.18)
        self.clock.prev_end = -1

    # ---------------------------------------------------------------- breakpoints (debugger, marks)
    def add_break(self, addr: int, fn: Callable[[int], None]) -> None:
        """fn(addr) before the instruction at addr runs (a code hook on that one address)."""
        def hook(_uc: Uc, a: int, _size: int, _ud: object) -> None:
            fn(a)

        self._breaks[addr] = self.uc.hook_add(UC_HOOK_CODE, hook, None, addr, addr)
        self.uc.ctl_remove_cache(addr, addr + 4)     # a block translated before sees no new hook

    def add_break_raw(self, addr: int, fn: Callable[[Any, int, int, Any], None]) -> None:
        """add_break with libunicorn's own callback arguments (handle, address, size, user
        data), no guard (fn catches every exception itself and hands it to hook_failed), for
        good: remove_break does not see it."""
        cb = _CODE_HOOK(fn)
        self._mmio_keep.append(cb)
        h = ctypes.c_size_t()
        err = uclib.uc_hook_add(self._uch, ctypes.byref(h), UC_HOOK_CODE, ctypes.cast(cb, ctypes.c_void_p), None,
                                ctypes.c_uint64(addr), ctypes.c_uint64(addr))
        if err:
            raise UcError(err)
        self.uc.ctl_remove_cache(addr, addr + 4)      # (kept for the run: not in remove_break's table)

    def add_call(self, addr: int, fn: Callable[[int, int, int], None]) -> None:
        """fn(r0, r1, r2) before the instruction at addr runs (a called function's first three
        arguments), for good: an exception ends the run (hook_failed). With the C core its code
        hook calls fn directly (one such address per CPU), else a ctypes callback does."""
        if isinstance(self.core, _PyCore) or self._calls:
            def hook(_h: Any, _a: int, _size: int, _ud: Any) -> None:
                try:
                    fn(*self.args3())
                except BaseException as e:       # noqa: BLE001 (run() raises it)
                    self.hook_failed(e)

            self.add_break_raw(addr, hook)
            return
        self._calls += 1
        cb = self.core.set_call(fn, self.hook_failed, A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2)
        h = ctypes.c_size_t()
        err = uclib.uc_hook_add(self._uch, ctypes.byref(h), UC_HOOK_CODE, ctypes.c_void_p(cb),
                                ctypes.c_void_p(id(self.core)), ctypes.c_uint64(addr), ctypes.c_uint64(addr))
        if err:
            raise UcError(err)
        self.uc.ctl_remove_cache(addr, addr + 4)      # a block translated before sees no new hook

    def args3(self) -> tuple[int, int, int]:
        """r0, r1, r2 in one call into libunicorn (a called function's first three arguments)."""
        _UC.uc_reg_read_batch(self._uch, self._args_ids, self._args_ptrs, 3)
        b = self._args_buf
        return b[0] & 0xFFFFFFFF, b[1] & 0xFFFFFFFF, b[2] & 0xFFFFFFFF

    def add_halt(self, addr: int) -> None:
        """A breakpoint: the run stops before the instruction at addr ("break"), except when
        that instruction is the first one of the run (resuming from the breakpoint itself)."""
        def hook(uc: Uc, a: int, _size: int, _ud: object) -> None:
            if a == self._resume_at:
                self._resume_at = -1
                return
            self._force_stop("break")
            uc.emu_stop()

        self._breaks[addr] = self.uc.hook_add(UC_HOOK_CODE, hook, None, addr, addr)
        self.uc.ctl_remove_cache(addr, addr + 4)

    def remove_break(self, addr: int) -> None:
        h = self._breaks.pop(addr, None)
        if h is not None:
            self.uc.hook_del(h)
            self.uc.ctl_remove_cache(addr, addr + 4)

    def skip_break_once(self) -> None:
        """Resuming from a breakpoint: let the instruction at PC run once past it."""
        self._resume_at = self.pc

    def request_stop(self, reason: str) -> None:
        """End the run before the next block (a callback cannot stop unicorn mid-instruction
        without the instruction being executed again on resume)."""
        if not self.clock.stop:
            self._force_stop(reason)

    def stop_code(self, reason: str) -> int:
        """The clock's stop code of `reason` (a caller that stops often sets clock.stop itself)."""
        if reason not in self._reasons:
            self._reasons.append(reason)
        return self._reasons.index(reason)

    def _force_stop(self, reason: str) -> None:
        self.clock.stop = self.stop_code(reason)

    # ---------------------------------------------------------------- running
    def _on_block_py(self, uc: Uc, addr: int, size: int, _ud: object) -> None:
        """cpu_clock.c's qclk_on_block, for an install without a C compiler (the same state)."""
        st = self.clock
        if st.stop or st.t >= st.limit:
            uc.emu_stop()
            return
        if st.irq_due and not self._rd(A.UC_ARM_REG_CPSR) & I_BIT:
            if not st.irq_enter:
                st.stop = 1                      # "irq"
                uc.emu_stop()
                return
            self.enter_irq(addr)                 # the block does not run: unicorn resumes at the vector
            st.irqs += 1
            st.unmasked_at = st.t
            return
        if addr == st.prev_end:
            st.t -= st.prev_refund               # the last block's conditional branch was not taken
        code = self._costs.get(addr)
        if code is None:
            raw = bytes(uc.mem_read(addr, size))
            code = _block_code(list(struct.unpack(f"<{size // 4}I", raw)), self.wait_states)
            self._costs[addr] = code
        code -= 1
        if code & 3 == 2:
            st.stop = 2                          # "idle"
            uc.emu_stop()
            return
        st.t += code >> 2
        st.block_pc = addr
        st.prev_end = addr + size
        st.prev_refund = 2 if code & 3 else 0
        st.blocks += 1

    def _on_invalid(self, _uc: Uc, _access: int, address: int, _size: int, _value: int, _ud: object) -> bool:
        self.bad_address = address
        return False                     # not handled: unicorn stops with the error

    def run(self, limit: int, pc: int = -1) -> str:
        """Run from `pc` (else the PC) until the CPU's time reaches `limit` ("limit"), a branch
        to itself ("idle"), or a request_stop(reason) (reason). A fault raises CpuFault."""
        return self.finish(self.core.run(limit, pc))

    def finish(self, code: int) -> str:
        """The reason a run ended with `code` (core.run's), or its fault or exception raised. A
        run that stopped at its limit (0) or at a plain request_stop raised nothing: a fault or a
        callback's exception sets the "fault" code (fail, hook_failed)."""
        st = self.clock
        uc = self.uc
        if code < 0 and code != HOOK_RAISED:
            st.prev_end = -1
            uc._hook_exception = None
            raise self._fault_of(UcError(-code)) from None
        if uc._hook_exception is not None:   # what the binding's hook wrappers (add_break) catch
            e, uc._hook_exception = uc._hook_exception, None
            raise e
        if self._hook_exc is not None:
            e, self._hook_exc = self._hook_exc, None
            raise e
        if self.fault is not None:
            f, self.fault = self.fault, None
            raise f
        if code == 3:
            st.prev_end = -1
            pc = self.pc
            raise CpuFault("prefetch abort", pc, self.symbol(pc), f"a block at 0x{pc:08X} could not be read")
        return self._reasons[code] if code else "limit"

    def step(self) -> None:
        """Execute one instruction (a debugger's single step): its own cycles, not its block's."""
        pc = self.pc
        word = struct.unpack("<I", self.read_mem(pc, 4))[0] if self.readable(pc) else 0
        t0 = self.t
        self.limit = 1 << 62
        self.clock.stop = 0
        self.irq_due = False
        self._resume_at = pc
        seen = [0]

        def one(uc: Uc, _a: int, _size: int, _ud: object) -> None:
            seen[0] += 1
            if seen[0] > 1:              # the second instruction: stop before it
                uc.emu_stop()

        h = self.uc.hook_add(UC_HOOK_CODE, one, None, 1, 0)   # every address
        self.uc.ctl_remove_cache(0, 0xFFFFFFFF)               # retranslate with the hook in
        try:
            self.uc.emu_start(pc, 0xFFFFFFFF)
        except UcError as e:
            raise self._fault_of(e) from None
        finally:
            self.uc.hook_del(h)
            self.uc.ctl_remove_cache(0, 0xFFFFFFFF)
        self.t = t0 + cost_of(word) + self.wait_states
        self.clock.prev_end = -1
        if self.fault is not None:
            f, self.fault = self.fault, None
            raise f

    def _fault_of(self, e: UcError) -> CpuFault:
        if self.fault is not None:
            f, self.fault = self.fault, None
            return f
        pc = self.pc
        sym = self.symbol(pc)
        sp = self.reg(13)
        if e.errno in (UC_ERR_READ_UNMAPPED, UC_ERR_WRITE_UNMAPPED):
            if RAM_BASE - 4096 <= sp <= RAM_BASE or sp > RAM_BASE + RAM_SIZE:
                return CpuFault("stack out of RAM", pc, sym, f"sp = 0x{sp:08X}, outside the 16 KB SRAM at 0x{RAM_BASE:08X}")
            what = "read" if e.errno == UC_ERR_READ_UNMAPPED else "write"
            return CpuFault("data abort", pc, sym, f"{what} of 0x{self.bad_address:08X}: nothing is mapped there ({self._regs_line()})")
        if e.errno == UC_ERR_WRITE_PROT:
            return CpuFault("data abort", pc, sym, f"write to the flash at 0x{self.bad_address:08X} ({self._regs_line()})")
        if e.errno in (UC_ERR_FETCH_UNMAPPED, UC_ERR_FETCH_PROT):
            return CpuFault("prefetch abort", pc, sym, f"instruction fetch from 0x{pc:08X} ({self._regs_line()})")
        if e.errno == UC_ERR_INSN_INVALID:
            word = struct.unpack("<I", self.read_mem(pc, 4))[0] if self.readable(pc) else 0
            return CpuFault("undefined instruction", pc, sym, f"word 0x{word:08X}")
        return CpuFault("CPU exception", pc, sym, str(e))

    def readable(self, addr: int) -> bool:
        """addr lies in the flash, its alias at 0 or the RAM (memory, not MMIO)."""
        return addr < FLASH_SIZE or FLASH_BASE <= addr < FLASH_BASE + FLASH_SIZE or RAM_BASE <= addr < RAM_BASE + RAM_SIZE

    def _regs_line(self) -> str:
        r = self.regs()
        return " ".join(f"{REG_NAMES[i]}=0x{r[i]:08X}" for i in (0, 1, 2, 3, 13, 14)) + f" cpsr=0x{r[16]:08X}"

    def fail(self, kind: str, detail: str) -> None:
        """A block refused an access: the run ends with this fault before the next block. It
        names the basic block holding the access (the clock hook's block_pc): unicorn's PC inside a
        run is that block's start, or whichever instruction the last TLB fill synced it to."""
        if self.fault is None:
            pc = self.clock.block_pc
            self.fault = CpuFault(kind, pc, self.symbol(pc), detail)
        self.clock.stop = self._fault_stop          # whatever stop was asked before (hook_failed)
