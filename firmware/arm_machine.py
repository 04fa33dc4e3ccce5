"""The real firmware on the emulated STR730: an ELF for the ARM7TDMI running on the Board's blocks.

    board = Board()                              # firmware/str730_board.py: the blocks, no program
    m = ArmMachine(board)                        # the shipped firmware/arm/quadfw.elf, or elf=path
    board.run_until(t)                           # the CPU is one more block on the scheduler

The CPU (firmware/mcu/arm7tdmi.py) is a block of the one scheduler: a slice runs instructions
from the CPU's time up to the next scheduled event (the scheduler's horizon), so every device
and block event happens at its own instant and the CPU never runs past one it could see. A block
access (MMIO) that posts an earlier event shortens the slice. The EIC port is asked for an
interrupt at each slice's start and after each MMIO access; the CPU takes it as the ARM7TDMI does
(firmware/mcu/arm7tdmi.py enter_irq) at the first block boundary with CPSR.I clear, inside the
slice (the clock hook does it). A firmware in the PRCCU's wait-for-interrupt mode, or in a branch-to-self loop, does
not run: the machine sleeps until an interrupt line rises, so an idle minute costs nothing.

The APB is mapped as ST's 73x_map.h lays it out (firmware/arm_ports.py ST_APB_BLOCKS), each
block's registers going to the Board's block model through its RegisterFile, with the ports of
firmware/arm_ports.py for the register semantics the task model never needed. An access to a
block or register that is not modelled, a write to a read-only register, or any CPU fault ends
the run with a FirmwareFault: the instruction address, its symbol, the register and the block.

Phase marks: the firmware calls qf_mark(event, cycle, value) at each phase boundary (main.c);
a code hook on that one address puts them in the Board's trace (firmware/trace.py names) at the
CPU's instant, so the trace of a binary has the same events as the task model's.
"""

from __future__ import annotations

import struct
from bisect import bisect_right
from pathlib import Path
from typing import Any, Callable, Final

from firmware import tunables
from firmware.controller import OUT_INDEX
from firmware.arm_ports import (APB, CFG_BASE, PRCCU_BASE, ST_APB_BLOCKS, AdcPort, CpuSide, EicPort, I2cPort,
                                PwmPort, TimeBasePort, UartPort, block_table)
from firmware.mcu.arm7tdmi import I_BIT, RAM_BASE, RAM_SIZE, Arm7tdmi, ClockState, CpuFault, Elf
from firmware.mcu.addresses import BLOCKS
from firmware.mcu.eic import IRQ_CHANNELS, Eic
from firmware.mcu.prccu import Prccu
from firmware.mcu.registers import McuFault, RegisterFile, UnmodelledRegister
from firmware.mcu.wdg import Wdg
from firmware.scheduler import Scheduler
from firmware.trace import Trace

SHIPPED_ELF = Path(__file__).resolve().parent / "arm" / "quadfw.elf"
MARKS: Final = {1: "imu_frame_start", 2: "imu_frame_end", 3: "acq_end", 4: "ctrl_start", 5: "ctrl_end",
                6: "pwm_write", 7: "pc_start", 8: "pc_end", 9: "overrun", 10: "imu_timeout", 11: "imu_missed",
                12: "param_applied", 13: "imu_setup"}
FWCONFIG_MAGIC = 0x46434651          # "QFCF": main.c fw_config_t
APB_WINDOW = 0x8000                  # the APB blocks' addresses from APB (73x_map.h)
MASKED_LIMIT_MS: Final = 50          # IRQs masked this long at a stretch: a firmware stuck with interrupts off


class FirmwareFault(Exception):
    """The firmware did something the STR730 would not survive; the message is one line."""

    def __init__(self, t: int, mclk_hz: int, message: str) -> None:
        self.t = t
        super().__init__(f"firmware fault at t = {t / mclk_hz:.6f} s: {message}")


class _Cpu(CpuSide):
    """The machine's CPU as the EIC port sees it: its instant (the CPU's time, or the scheduler's
    when the CPU is behind it) and its wake-up from the PRCCU's wait-for-interrupt."""

    def __init__(self, m: ArmMachine) -> None:
        self.m = m

    def now(self) -> int:
        t: int = self.m.clock.t
        now = self.m.sched.now
        return t if t > now else now

    def wake(self) -> None:
        self.m._wake()


class ArmMachine:
    def __init__(self, board: Any, elf: str | Path | None = None, *, imu_setup: bool = False,
                 apb_wait_states: int = 1) -> None:
        path = Path(elf) if elf is not None else SHIPPED_ELF
        from quadbase.errors import InputError

        try:
            data = path.read_bytes()
        except OSError as e:
            raise InputError(f"{path}: {e.strerror}") from None
        self.b = board
        self.sched: Scheduler = board.sched
        self.mclk_hz: int = board.tb.mclk_hz
        self.elf = Elf(data, str(path))
        self.cpu = Arm7tdmi()
        self.clock: ClockState = self.cpu.clock   # the CPU's time, limit and stop (read per MMIO access)
        self._core: Any = self.cpu.core           # the same fields and the slice's libunicorn calls, in C
        self.clock.irq_enter = 1             # a due IRQ is taken by the block hook, within the slice
        self.cpu.load(self.elf)
        self.apb_wait_states = apb_wait_states
        cfg = self.elf.symbols.get("fw_config")
        if cfg is not None:
            self.cpu.patch_flash(cfg, struct.pack("<II", FWCONFIG_MAGIC, int(imu_setup)))
        self.sleeping = False
        self.fault: FirmwareFault | None = None
        self.irqs_taken = 0
        self.slices = 0
        self.mmio_accesses = 0
        self._masked_since = 0
        self.on_mark: Callable[[int, str, int, int], None] | None = None
        # a debugger's hold (hil/gdb_server.py): the CPU halted at a breakpoint or watchpoint
        self.halted = False
        self.halt_reason = ""
        self.watch: dict[int, str] = {}           # address -> "w" | "r" | "a" (access)
        self.watch_hit: tuple[int, str] = (0, "")
        self.pwm_codes: list[tuple[int, int]] = []       # (t, packed codes) of each pwm_write
        self._ram_at: dict[str, int] = {}        # the RAM address of a controller output or "param NAME"
        # the blocks, at ST's addresses
        self.eic = EicPort(board.eic, _Cpu(self))
        self._eic_block: Eic = board.eic      # its irq_line() is the port's request() >= 0, asked per access
        self._trace: Trace = board.trace       # the phase marks' (typed: a native call per mark)
        self.uarts = {name: UartPort(u, self.sched, self.eic) for name, u in board.uart.items()}
        self.i2c = I2cPort(board.i2c, self.sched, self.eic, self.mclk_hz)
        self.adc = AdcPort(board.adc, self.eic)
        self.pwm = [PwmPort(board.tim[f"TIM{n}"]) for n in range(6, 10)]
        from firmware.mcu.tb import Tb

        tb0 = Tb("TB0", self.sched, None, IRQ_CHANNELS["TB0"])    # no EIC: its ends come to the port
        self.tb0 = TimeBasePort(tb0, self.eic)
        self.prccu: Prccu = board.prccu         # the block: its SMR and CFR tell the CPU
        self.prccu.on_wfi = self._wfi
        self._wfi_stop = self.cpu.stop_code("wfi")
        self.prccu.on_clock = self._clock
        blocks = block_table(board)
        self.wdg = Wdg(self.sched, self._watchdog_reset)
        blocks["TB0"] = tb0.regs
        blocks["WDG"] = self.wdg.regs
        self._by_base: dict[int, tuple[str, RegisterFile | None]] = {}
        for name, off in ST_APB_BLOCKS.items():
            self._by_base[APB + off] = (name, blocks.get(name))
        self._bases = sorted(self._by_base)
        self._where: dict[int, tuple[str, RegisterFile | None, int]] = {}
        # _block's answers by offset in the APB window: a list index per access, not a dict look-up
        self._apb_slots: list[tuple[str, RegisterFile | None, int] | None] = [None] * APB_WINDOW
        # what the CPU's clock was last given (_slice, _access): written again only on a change
        self._limit = 0
        self._irq_due = 0
        self._eic_changes = -1                # the EIC's `changes` when its output was last asked
        self._posted = -1                     # the scheduler's `posted` when next_time() was last asked
        self.cpu.add_mmio(APB, APB_WINDOW, self._apb, apb_wait_states)
        self.cpu.add_mmio(PRCCU_BASE, 0x1000, self._prccu_access, apb_wait_states)
        self.cpu.add_mmio(CFG_BASE, 0x1000, self._cfg_access, apb_wait_states)
        mark = self.elf.symbols.get("qf_mark")
        if mark is not None:
            self.cpu.add_call(mark, self._mark)
        self.cpu.reset()
        self._slice_posted = False
        self._post(self.sched.now)

    # ---------------------------------------------------------------- MMIO
    def _block(self, addr: int) -> tuple[str, RegisterFile | None, int]:
        """(block name, its registers or None, offset) of an APB address (memoized: a firmware
        touches a few dozen addresses); an address in no block's span names itself."""
        hit = self._where.get(addr)
        if hit is not None:
            return hit
        i = bisect_right(self._bases, addr) - 1
        hit = (f"APB 0x{addr:08X} (no block there)", None, 0)
        if i >= 0:
            base = self._bases[i]
            name, regs = self._by_base[base]
            if addr < base + BLOCKS[name][1]:
                hit = (name, regs, addr - base)
        self._where[addr] = hit
        return hit

    def _access(self, regs: RegisterFile | None, name: str, off: int, addr: int, size: int, value: int | None,
                t: int) -> int:
        """An access at the CPU's time t (its APB wait states already charged, Arm7tdmi.add_mmio)."""
        cpu = self.cpu
        self.mmio_accesses += 1
        sched = self.sched
        if t > sched.now:
            sched.now = t                   # the blocks see the CPU's instant
        if self.watch:
            kind = self.watch.get(addr)
            if kind is not None and (kind == "a" or (kind == "w") == (value is not None)):
                self.watch_hit = (addr, "w" if value is not None else "r")
                cpu.request_stop("watch")     # at the end of the block holding the access
        if regs is None:
            what = "read" if value is None else f"write of 0x{value:X}"
            cpu.fail("access to an unmodelled block", f"{what} at 0x{addr:08X}: {name} is not modelled")
            return 0
        try:
            if value is None:
                v = regs.read_at(off, size)
            else:
                regs.write_at(off, value, size)
                v = 0
        except UnmodelledRegister as missing:    # a name per except type (docs/design.md, "Compiled Python")
            cpu.fail("access to an unmodelled register", f"{missing} (address 0x{addr:08X})")
            return 0
        except McuFault as refused:
            kind = "write to a read-only register" if "read-only" in str(refused) else "register access refused"
            cpu.fail(kind, f"{refused} (address 0x{addr:08X}, {'read' if value is None else f'write of 0x{value:X}'})")
            return 0
        if sched.posted != self._posted:          # the access posted an event: the slice may end sooner
            self._posted = sched.posted
            nt = sched.next_time()
            if nt is not None and nt < self._limit:
                self._limit = nt              # an earlier event: end the slice there
                self.clock.limit = nt
        # the EIC's output after the access, if it can have moved (an EIC register, or a line
        # raised by the block's model): the block hook takes the IRQ at the first block with
        # CPSR.I clear, so this stays exact
        eic = self._eic_block
        if regs is eic.regs or eic.changes != self._eic_changes:
            self._eic_changes = eic.changes
            due = 1 if eic.irq_line() else 0
            if due != self._irq_due:
                self._irq_due = due
                self.clock.irq_due = due
        return v

    def _apb(self, addr: int, size: int, value: int | None, t: int) -> int:
        i = addr - APB
        hit = self._apb_slots[i]
        if hit is None:
            hit = self._apb_slots[i] = self._block(addr)
        name, regs, off = hit
        return self._access(regs, name, off, addr, size, value, t)

    def _prccu_access(self, addr: int, size: int, value: int | None, t: int) -> int:
        return self._access(self.prccu.regs, "PRCCU", addr - PRCCU_BASE, addr, size, value, t)

    def _cfg_access(self, addr: int, size: int, value: int | None, t: int) -> int:
        return self._access(None, "CFG (system configuration)", 0, addr, size, value, t)

    def _clock(self, hz: int) -> None:
        if hz != self.mclk_hz:
            self.cpu.fail("clock set-up", f"PRCCU gives MCLK = {hz} Hz; the board runs at {self.mclk_hz} Hz")

    def _wfi(self) -> None:
        self._core.request_stop(self._wfi_stop)

    # ---------------------------------------------------------------- phase marks
    def _mark(self, ev: int, k: int, val: int) -> None:
        """qf_mark(event, cycle, value), its arguments as unsigned words (Arm7tdmi.add_call)."""
        k = k - (1 << 32) if k >= 1 << 31 else k
        val = val - (1 << 32) if val >= 1 << 31 else val
        name = MARKS.get(ev)
        if name is None:
            return
        t: int = self._core.t
        self._trace.add(t, name, k, val)
        if name == "ctrl_start":
            self._eic_block.window_start(t)   # the task model's ISR bookkeeping: keep it bounded
        elif name == "pwm_write":
            self.pwm_codes.append((t, val & 0xFFFFFFFF))
        if self.on_mark is not None:
            self.on_mark(t, name, k, val)

    # ---------------------------------------------------------------- running
    def _post(self, t: int) -> None:
        """The CPU's next slice at t (one pending at most)."""
        if not self._slice_posted:
            self._slice_posted = True
            self.sched.at(t, self._slice)

    def _wake(self) -> None:
        if self.sleeping:
            self._post(self.sched.now)

    def _eic_due(self) -> int:
        """The EIC's IRQ output (1 high), asked again only when it can have moved since it was
        last asked (here or after an access, _access): `Eic.changes` counts every change from
        outside a register access, and an access to the EIC asks it at once."""
        eic = self._eic_block
        if eic.changes != self._eic_changes:
            self._eic_changes = eic.changes
            self._irq_due = 1 if eic.irq_line() else 0
        return self._irq_due

    def _slice(self, t: int, _arg: Any = None) -> None:
        self._slice_posted = False
        if self.fault is not None or self.halted:
            return
        cpu = self.cpu
        core = self._core
        ct: int = core.t
        if ct < t:
            core.t = ct = t                    # caught up with an idle stretch
        unmasked: int = core.unmasked_at
        if unmasked > self._masked_since:
            self._masked_since = unmasked      # the hook took an IRQ with CPSR.I clear then
        due = self._eic_due()                  # nothing below changes it before the run
        if self.sleeping:
            if not due:
                return                         # nothing the EIC would give the CPU: sleep on
            self.sleeping = False
        self.slices += 1
        sched = self.sched
        cpsr: int = core.cpsr()
        masked = bool(cpsr & I_BIT)
        if not masked:
            if due:
                cpu.enter_irq()                # IRQ mode: CPSR.I set
                masked = True
                self.irqs_taken += 1
                ct = core.t
            self._masked_since = ct
        elif ct - self._masked_since > MASKED_LIMIT_MS * self.mclk_hz // 1000:
            self._fail(CpuFault("interrupts off", cpu.pc, cpu.symbol(cpu.pc),
                                f"IRQs masked (CPSR.I set) for over {MASKED_LIMIT_MS} ms: a loop with interrupts off"))
            return
        limit = sched.horizon()
        if masked:                             # look again when the masked stretch gets too long
            limit = min(limit, self._masked_since + MASKED_LIMIT_MS * self.mclk_hz // 1000 + 1)
        core.irq_due = due                     # taken as soon as the firmware unmasks IRQs
        self._limit = limit
        code: int = core.run(limit, -1)        # from the PC
        if code == 0:
            reason = "limit"
        elif code == self._wfi_stop:
            reason = "wfi"
        else:
            try:
                reason = cpu.finish(code)      # a fault raised, an exception, or another stop
            except CpuFault as f:
                self._fail(f)
                return
        ct = core.t
        now = ct if ct > sched.now else sched.now
        if reason in ("break", "watch"):
            self.halted = True                 # held: nothing reposts the CPU until resume()
            self.halt_reason = reason
            return
        if reason in ("wfi", "idle"):
            if reason == "idle" and cpu.irq_masked:
                self._fail(CpuFault("interrupts off", cpu.pc, cpu.symbol(cpu.pc),
                                    "a branch to itself with IRQs masked (CPSR.I set): the firmware hangs"))
                return
            if self._eic_due():
                self._post(now)                # WFI with an interrupt pending returns at once
                return
            self.sleeping = True               # jump to the next event: nothing runs until a line rises
            return
        self._post(now)

    def _watchdog_reset(self, t: int) -> None:
        pc = self.cpu.pc
        w = self.wdg.regs.values
        self._fail(CpuFault("watchdog reset", pc, self.cpu.symbol(pc),
                            f"WDG not reloaded (KR 0xA55A, 0x5AA5) within (VR+1)(PR+1) = {(w['VR'] + 1) * (w['PR'] + 1)} "
                            f"cycles; the CPU was here"))

    def _fail(self, f: CpuFault) -> None:
        regs = self.cpu.regs()
        self.fault = FirmwareFault(max(self.cpu.t, self.sched.now), self.mclk_hz, f"{f} [sp=0x{regs[13]:08X} lr=0x{regs[14]:08X} "
                                   f"({self.cpu.symbol(regs[14])}) cpsr=0x{regs[16]:08X}]")

    # ---------------------------------------------------------------- debugger
    def resume(self) -> None:
        """Let a halted CPU run on from where it stopped (past its breakpoint)."""
        if self.halted:
            self.halted = False
            self.cpu.skip_break_once()
            self._post(self.sched.now)

    def step(self) -> None:
        """One instruction of a halted CPU (its time advances by that instruction's cycles)."""
        self._limit, self._irq_due = 1 << 62, 0     # as the step sets the clock
        self._eic_changes = -1                        # its first access asks the EIC
        self._posted = -1                             # and the scheduler
        try:
            self.cpu.step()
        except CpuFault as f:
            self._fail(f)

    def peek(self, addr: int) -> int:
        """A block register's stored value at addr, without the read's side effects (-1: none)."""
        if addr >= APB:
            _name, regs, off = self._block(addr)
        elif PRCCU_BASE <= addr < PRCCU_BASE + 0x1000:
            regs, off = self.prccu.regs, addr - PRCCU_BASE
        else:
            return -1
        if regs is None:
            return -1
        try:
            return regs.values[regs.reg(off).name]
        except McuFault:
            return -1

    def controller_out(self, name: str) -> int:
        """The binary's last controller output `name` (firmware.controller.OUTPUT_FIELDS), from RAM."""
        a = self._ram_at.get(name)
        if a is None:
            a = self._ram_at[name] = self.elf.symbols["ctl_out"] + 4 * OUT_INDEX[name]
        return self._ram_word(a)

    def param(self, name: str) -> int:
        """The binary's tunable `name` in force (qc_state_t.params[id], the first member of ctrl)."""
        key = "param " + name
        a = self._ram_at.get(key)
        if a is None:
            a = self._ram_at[key] = self.elf.symbols["ctrl"] + 4 * tunables.BY_NAME[name].id
        return self._ram_word(a)

    def _ram_word(self, a: int) -> int:
        """The signed 32-bit word at a (the SRAM's bytes straight from its buffer: the reference
        sticks read four per RC frame, and read_mem is an interpreted ctypes call)."""
        off = a - RAM_BASE
        if 0 <= off and off + 4 <= RAM_SIZE:
            ram = self.cpu.ram
            v: int = ram[off] | ram[off + 1] << 8 | ram[off + 2] << 16 | ram[off + 3] << 24   # little-endian
            return v - (1 << 32) if v >= 1 << 31 else v
        return struct.unpack("<i", self.cpu.read_mem(a, 4))[0]

    def check(self) -> None:
        """Raise the firmware's fault, if it had one (the run stops scheduling the CPU there)."""
        if self.fault is not None:
            raise self.fault

    def isr_costs(self) -> dict[str, dict[str, float]]:
        """Per interrupt channel, measured: the mean and max latency (line high to the handler's
        IVR read) and ISR time (IVR read to end of interrupt), in MCLK cycles, and the count."""
        names = {ch: name for name, ch in IRQ_CHANNELS.items()}
        out: dict[str, dict[str, float]] = {}
        for ch, times in sorted(self.eic.isr.items()):
            lat = self.eic.latency.get(ch, [0])
            out[names.get(ch, str(ch))] = {"n": len(times), "isr_mean": sum(times) / len(times), "isr_max": max(times),
                                           "latency_mean": sum(lat) / len(lat), "latency_max": max(lat)}
        return out

    def counters(self) -> dict[str, int]:
        return {"cpu_cycles": self.cpu.t, "cpu_blocks": self.cpu.instr_blocks, "cpu_slices": self.slices,
                "mmio_accesses": self.mmio_accesses,
                "irqs_taken": self.irqs_taken + self.clock.irqs, "eic_max_depth": self.eic.max_depth,
                "wfi": self.prccu.wfi_count, "tb0_ends": self.tb0.tb.ends,
                "uart0_rx_overruns": self.uarts["UART0"].overruns}
