"""EIC: the STR73x Enhanced Interrupt Controller (64 IRQ channels, 16 priority levels).

Registers and channel numbers as ST's 73x_map.h / 73x_eic.h lay them out (ICR, CICR, CIPR, IVR,
IER0/1, IPR0/1, SIR0..SIR63: the SIRn holds the channel's 4-bit priority SIPL in bits 3:0).

Behaviour modelled (STR73x reference manual, EIC chapter):
- a channel interrupts only if ICR.IRQ_EN and its IER bit are set and its priority is > 0;
- nesting: a request preempts the running ISR only if its priority is strictly higher than
  CIPR (the current priority); equal or lower priority waits until the running ISR returns;
- entry latency: from the request to the first ISR instruction, `latency_cycles` (default 42:
  the ARM7TDMI's worst-case IRQ latency of 29 cycles (ARM7TDMI Technical Reference Manual;
  27 is the ARM7TDMI-S figure), plus 13 cycles for the IVR read through the EIC and the ISR
  prologue from the wait-stated flash: that part is a choice, `Board(eic_latency_cycles=)`).

ST's vector scheme, at register level (73x_eic.c EIC_Init, Keil's STR73x STARTUP.S): the firmware
writes IVR[31:16] and each SIRn[31:16] (SIV); a request sets the channel's IPRn bit; while
ICR.IRQ_EN is set, an enabled pending channel whose SIPL is above CIPR drives the CPU's IRQ line
(`irq_line()`). The CPU's IRQ vector reads IVR: the read returns IVR[31:16] : SIV of the highest
pending channel and acknowledges it: the EIC stacks the current CIPR and CICR and loads the
channel's priority and number. The ISR ends by writing 1 to its IPRn bit (the end-of-interrupt
rule): that clears the request and pops the stack, restoring the preempted level. CIPR may be
written only while ICR.IRQ_EN is clear (EIC_CurrentPriorityLevelConfig clears it around the
write); anything else is a McuFault. A CPU emulator sets `vectored = True`: requests then set
IPRn and wait for the CPU instead of being booked as fixed-cost ISRs.

ISRs are modelled as fixed-cost blocks of CPU time. `irq(t, channel, cost)` books one: it returns
(entry, exit) in cycles, and stretches the ISRs it preempts by its own latency + cost;
`irq_handle` + `at_exit` run the ISR's consequence at its real return, stretched or not.
Thread-level code (the control law) asks `busy_between(a, b)` for the ISR time stolen from it.
"""

from __future__ import annotations

from functools import partial
from typing import Any, Final

from mypy_extensions import mypyc_attr

from firmware.mcu.addresses import BASE
from firmware.mcu.registers import Field, McuFault, Register, RegisterFile, check_table, slot
from firmware.scheduler import Callback, Scheduler

# IRQ channel numbers of the STR73x (73x_eic.h). TIM0 exists only as an FIQ source.
IRQ_CHANNELS: dict[str, int] = {
    "PRCCUCMU": 0, "TIM1": 17, "TIM2": 18, "TIM3": 19, "TIM4": 20,
    "TB0": 21, "TB1": 22, "TB2": 23,
    "TIM5": 24, "TIM6": 25, "TIM7": 26, "TIM8": 27, "TIM9": 28,
    "UART2": 31, "UART3": 32, "PWM0": 34, "PWM1": 35, "PWM2": 36, "PWM3": 37,
    "BSPI0": 42, "BSPI1": 43, "BSPI2": 44,
    "UART0": 45, "UART1": 46, "I2C0ITERR": 47, "I2C1ITERR": 48,
    "I2C0ITDDC": 51, "I2C1ITDDC": 52, "DMA0": 58, "ADC": 62, "RTC": 63,
}
for _n in range(1, 16):
    IRQ_CHANNELS[f"EXTIT{_n:02d}"] = _n

REGISTERS: tuple[Register, ...] = check_table("EIC", (
    Register("ICR", 0x00, 32, 0, "rw", (Field("IRQ_EN", 0), Field("FIQ_EN", 1)), doc="interrupt control"),
    Register("CICR", 0x04, 32, 0, "r", (Field("CIC", 0, 6),), doc="current interrupt channel"),
    Register("CIPR", 0x08, 32, 0, "rw", (Field("CIP", 0, 4),), doc="current interrupt priority"),
    Register("FIER", 0x10, 32, 0, "rw", modelled=False, doc="fast interrupt enable (FIQ not used)"),
    Register("FIPR", 0x14, 32, 0, "rw", modelled=False, doc="fast interrupt pending (FIQ not used)"),
    Register("IVR", 0x18, 32, 0, "rw", doc="interrupt vector (jump address base)"),
    Register("FIR", 0x1C, 32, 0, "rw", modelled=False, doc="fast interrupt register"),
    Register("IER0", 0x20, 32, 0, "rw", doc="enable, channels 0..31"),
    Register("IER1", 0x24, 32, 0, "rw", doc="enable, channels 32..63"),
    Register("IPR0", 0x40, 32, 0, "w1c", doc="pending, channels 0..31 (write 1 to clear)"),
    Register("IPR1", 0x44, 32, 0, "w1c", doc="pending, channels 32..63 (write 1 to clear)"),
) + tuple(
    Register(f"SIR{n}", 0x60 + 4 * n, 32, 0, "rw", (Field("SIPL", 0, 4), Field("SIV", 16, 16)),
             doc=f"source interrupt register, channel {n}")
    for n in range(64)
), 0x160)

EIC_BASE = BASE["EIC"]
# the registers' places in `slots`, resolved once from the table (each IRQ reads them several times)
_ICR: Final = slot(REGISTERS, "ICR")
_CICR: Final = slot(REGISTERS, "CICR")
_CIPR: Final = slot(REGISTERS, "CIPR")
_IPR0: Final = slot(REGISTERS, "IPR0")
_IPR1: Final = slot(REGISTERS, "IPR1")
_SIR0: Final = slot(REGISTERS, "SIR0")     # SIRn is slots[_SIR0 + n]
ARM7TDMI_IRQ_LATENCY = 29      # worst-case cycles to the IRQ vector (ARM7TDMI TRM)
IVR_AND_PROLOGUE = 13          # the IVR read through the EIC and the ISR prologue: a choice
DEFAULT_LATENCY = ARM7TDMI_IRQ_LATENCY + IVR_AND_PROLOGUE


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Isr:
    """One booked ISR: its priority, the instant it was requested or could start (start), its
    first instruction (entry) and its return (exit_, moved later when a higher-priority ISR
    preempts it); fn(t, arg) runs at the return if at_exit asked for it."""

    __slots__ = ("prio", "start", "entry", "exit_", "fn", "arg")

    def __init__(self, prio: int, start: int, entry: int, exit_: int) -> None:
        self.prio: int = prio
        self.start: int = start
        self.entry: int = entry
        self.exit_: int = exit_
        self.fn: Callback | None = None
        self.arg: Any = None


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Span:
    """One CPU interval [start, end) spent in an ISR (latency included)."""

    __slots__ = ("start", "end")

    def __init__(self, start: int, end: int) -> None:
        self.start: int = start
        self.end: int = end


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Eic:
    """Interrupt arbitration, nesting and latency; books ISR CPU time."""

    __slots__ = ("regs", "latency_cycles", "_active", "_busy", "_n_busy", "requests", "preemptions",
                 "max_nesting", "_prio", "free_at", "_en", "_isr_fixed", "_periodic", "_sched_of_exit",
                 "_exit_cb", "vectored", "_stack", "changes", "_idle", "_idle_active")

    def __init__(self, latency_cycles: int = DEFAULT_LATENCY) -> None:
        self.regs = RegisterFile("EIC", EIC_BASE, REGISTERS)
        self.latency_cycles: int = latency_cycles
        self._active: list[Isr] = []            # booked ISRs (those returned may linger)
        # the CPU intervals in ISRs, see window_start: _busy[:_n_busy] (the spans past it are
        # spare, reused: no objects made or freed per ISR)
        self._busy: list[Span] = []
        self._n_busy: int = 0
        self._prio: list[int] = [0] * 64
        self._en: list[bool] = [False] * 64     # enabled(channel), cached
        self.free_at: int = 0                   # every booked ISR has returned by then
        self._isr_fixed: int = 0                # CPU cycles of booked ISRs already forgotten (see window_start)
        self._periodic: list[tuple[int, int, int, int]] = []   # (t_first, spacing, count, cycles) ISR trains
        self._sched_of_exit: Scheduler | None = None
        self._exit_cb: Callback = self._exit_check     # bound once (a deep copy rebinds it)
        self.requests: int = 0
        self.preemptions: int = 0
        self.max_nesting: int = 0
        self.vectored: bool = False             # True: a CPU emulator services the IRQs (see above)
        self._stack: list[tuple[int, int]] = []  # (CIPR, CICR) of the levels an IVR read preempted
        # counts the changes to what irq_line() depends on that come from outside a register
        # access (a request, an enable refreshed): a CPU need not re-ask it when this stands still
        self.changes: int = 0
        # the booking of book_idle / book_idle_run, reused: such an ISR is never handed out, and
        # when the next one is booked every booked ISR has returned (no list or Isr per RX byte)
        self._idle: Isr = Isr(0, 0, 0, 0)
        self._idle_active: list[Isr] = [self._idle]
        # partials of a bound method, not closures: a deep copy (Emulation.snapshot) rebinds them
        self.regs.on_write.update({f"SIR{n}": partial(self._write_sir, n) for n in range(64)})
        self.regs.on_write.update({n: partial(self._write_enables, n) for n in ("ICR", "IER0", "IER1")})
        self.regs.on_write.update({"CIPR": self._write_cipr,
                                   "IPR0": self._write_ipr0, "IPR1": self._write_ipr1})
        self.regs.on_read["IVR"] = self._read_ivr

    def _write_sir(self, n: int, value: int) -> int:
        self._prio[n] = value & 0xF
        self.regs.values[f"SIR{n}"] = value
        self._refresh()
        return value

    def _write_enables(self, name: str, value: int) -> int:
        self.regs.values[name] = value
        self._refresh()
        return value

    def _write_cipr(self, value: int) -> int:
        if self.regs.values["ICR"] & 1:
            raise McuFault("EIC.CIPR written while ICR.IRQ_EN is set (EIC_CurrentPriorityLevelConfig clears it first)")
        return value & 0xF

    def _write_ipr0(self, value: int) -> int:
        return self._end_of_interrupt(0, value)

    def _write_ipr1(self, value: int) -> int:
        return self._end_of_interrupt(32, value)

    def _end_of_interrupt(self, first: int, remaining: int) -> int:
        """IPRn after a write of 1s (the register file has applied write-1-to-clear): if the
        channel being serviced was cleared, its level ends and the preempted one comes back."""
        v = self.regs.slots
        cur = v[_CICR]
        if self._stack and first <= cur < first + 32 and not remaining >> (cur - first) & 1:
            cipr, cicr = self._stack.pop()
            v[_CIPR] = cipr
            v[_CICR] = cicr
        return remaining

    # --- ST's vector scheme (register level, for a CPU emulator) ---
    def request(self, channel: int) -> None:
        """A block raises its interrupt line: the channel's IPRn bit is set."""
        self.regs.slots[_IPR0 if channel < 32 else _IPR1] |= 1 << (channel & 31)
        self.changes += 1

    def _best_pending(self) -> int:
        """The enabled pending channel of the highest priority (ties: the lowest number), -1 if none."""
        v = self.regs.slots
        pend = v[_IPR0] | (v[_IPR1] << 32)
        best, best_p = -1, 0
        while pend:                      # the set bits only, lowest channel first
            low = pend & -pend
            ch = low.bit_length() - 1
            if self._en[ch] and self._prio[ch] > best_p:
                best, best_p = ch, self._prio[ch]
            pend ^= low
        return best

    def irq_line(self) -> bool:
        """The EIC's IRQ output to the CPU: an enabled pending channel above the current priority."""
        v = self.regs.slots
        if not v[_ICR] & 1:
            return False
        ch = self._best_pending()
        return ch >= 0 and self._prio[ch] > v[_CIPR]

    def _read_ivr(self, stored: int) -> int:
        ch = self._best_pending()
        v = self.regs.slots
        if ch < 0 or not v[_ICR] & 1 or self._prio[ch] <= v[_CIPR]:
            return stored & 0xFFFF0000
        self._stack.append((v[_CIPR], v[_CICR]))
        v[_CIPR] = self._prio[ch]
        v[_CICR] = ch
        return (stored & 0xFFFF0000) | (v[_SIR0 + ch] >> 16)

    # --- configuration, as the firmware's init does it (EIC_IRQChannelConfig & co.) ---
    def configure(self, channel: int, priority: int, enable: bool = True) -> None:
        if not 0 <= channel < 64 or not 0 <= priority <= 15:
            raise ValueError(f"EIC channel {channel} priority {priority} out of range")
        # EIC_IRQChannelPriorityConfig, then EIC_IRQChannelConfig
        self.regs.write(f"SIR{channel}", (self.regs.values[f"SIR{channel}"] & 0xFFFF0000) | priority)
        reg = "IER0" if channel < 32 else "IER1"
        bit = 1 << (channel & 31)
        v = self.regs.values[reg]
        self.regs.write(reg, (v | bit) if enable else (v & ~bit))

    def enable_irq(self) -> None:
        self.regs.write("ICR", self.regs.values["ICR"] | 1)

    def _refresh(self) -> None:
        self._en = [self.enabled(ch) for ch in range(64)]
        self.changes += 1

    def enabled(self, channel: int) -> bool:
        if not self.regs.values["ICR"] & 1:
            return False
        reg = "IER0" if channel < 32 else "IER1"
        return bool(self.regs.values[reg] >> (channel & 31) & 1) and self._prio[channel] > 0

    def priority(self, channel: int) -> int:
        return self._prio[channel]

    # --- the model ---
    def irq(self, t: int, channel: int, cost: int) -> tuple[int, int] | None:
        """A request on `channel` at t, its ISR taking `cost` cycles. Returns (entry, exit) or
        None if the channel is masked (the request stays pending in IPR, never serviced)."""
        h = self.irq_handle(t, channel, cost)
        return None if h is None else (h.entry, h.exit_)

    def at_exit(self, sched: Scheduler, handle: Isr, fn: Callback, arg: Any = None) -> None:
        """Run fn(t, arg) when the ISR booked as `handle` returns, even if a higher-priority
        request booked later stretches it (the event is re-posted to the new exit)."""
        self._sched_of_exit = sched
        handle.fn = fn
        handle.arg = arg
        sched.at(handle.exit_, self._exit_cb, handle)

    def _exit_check(self, t: int, handle: Isr) -> None:
        if handle.exit_ > t:
            sched = self._sched_of_exit
            assert sched is not None
            sched.at(handle.exit_, self._exit_cb, handle)
            return
        fn = handle.fn
        assert fn is not None
        fn(t, handle.arg)

    def irq_handle(self, t: int, channel: int, cost: int) -> Isr | None:
        """As irq(), returning the booking (its exit_ moves later if a higher-priority ISR
        preempts this one), or None if masked."""
        en = self._en[channel]
        if self.vectored:
            self.request(channel)
            return None
        if en and t >= self.free_at:
            # fast path: the CPU is at thread level at t, nothing to nest with
            self.requests += 1
            entry = t + self.latency_cycles
            exit_ = entry + cost
            h = Isr(self._prio[channel], t, entry, exit_)
            self._active = [h]
            self._add_busy(t, exit_)
            self.free_at = exit_
            if self.max_nesting == 0:
                self.max_nesting = 1
            return h
        if not en:
            reg = "IPR0" if channel < 32 else "IPR1"
            self.regs.values[reg] |= 1 << (channel & 31)
            self.changes += 1
            return None
        self.requests += 1
        p = self._prio[channel]
        active = [a for a in self._active if a.exit_ > t]
        start = t
        for a in active:
            if a.prio >= p and a.exit_ > start:     # same or higher priority runs to its end first
                start = a.exit_
        lat = self.latency_cycles
        entry = start + lat
        exit_ = entry + cost
        preempted = 0
        for a in active:
            if a.prio < p and a.exit_ > start:      # strictly lower priority: stretched by our time
                a.exit_ += lat + cost
                preempted += 1
        if preempted:
            self.preemptions += 1
        h = Isr(p, start, entry, exit_)
        active.append(h)
        self._active = active
        free = exit_
        for a in active:
            if a.exit_ > free:
                free = a.exit_
        self.free_at = free
        depth = 1 + preempted
        if depth > self.max_nesting:
            self.max_nesting = depth
        self._add_busy(start, exit_)
        return h

    def idle_at(self, t: int, channel: int) -> bool:
        """True if a request on `channel` at t would enter at once: the channel is enabled, the
        CPU is at thread level (every booked ISR has returned) and no CPU emulator services it."""
        return t >= self.free_at and self._en[channel] and not self.vectored

    def book_idle(self, t: int, channel: int, cost: int) -> int:
        """Book the ISR of a request at t that idle_at(t, channel) admits (no nesting to resolve):
        it enters after the latency and returns `cost` cycles later. Returns its exit."""
        entry = t + self.latency_cycles
        exit_ = entry + cost
        self._book_idle_isr(self._prio[channel], t, entry, exit_)
        self._add_busy(t, exit_)
        self.free_at = exit_
        self.requests += 1
        if self.max_nesting == 0:
            self.max_nesting = 1
        return exit_

    def book_idle_run(self, times: list[int], channel: int, cost: int) -> None:
        """book_idle for each of `times` (ascending, each at or after the previous ISR's exit):
        a run of requests that each find the CPU idle, in one call."""
        if not times:
            return
        lat = self.latency_cycles
        exit_ = 0
        for t in times:
            exit_ = t + lat + cost
            self._add_busy(t, exit_)
        self.free_at = exit_
        self.requests += len(times)
        last = times[-1]
        self._book_idle_isr(self._prio[channel], last, last + lat, exit_)
        if self.max_nesting == 0:
            self.max_nesting = 1

    def _book_idle_isr(self, prio: int, start: int, entry: int, exit_: int) -> None:
        """The only active ISR is now this idle booking (what `Isr(...)` in a new list would be)."""
        h = self._idle
        h.prio = prio
        h.start = start
        h.entry = entry
        h.exit_ = exit_
        self._active = self._idle_active

    def account_train(self, t_first: int, spacing: int, count: int, cycles: int) -> None:
        """`count` ISRs of `cycles` (+ latency) at t_first + k * spacing, accounted as account()
        does each (the UART TX refill every 8 bytes of a frame), in one entry."""
        if count > 0:
            self._periodic.append((t_first, spacing, count, cycles + self.latency_cycles))

    def account(self, t: int, cycles: int) -> None:
        """CPU time of a short low-priority ISR booked for thread-time accounting only (the
        UART TX refill), without entering the nesting model: it may lie in the future."""
        self._add_busy(t, t + self.latency_cycles + cycles)

    def _add_busy(self, start: int, end: int) -> None:
        busy = self._busy
        n = self._n_busy
        if n < len(busy):
            sp = busy[n]
            sp.start = start
            sp.end = end
        else:
            busy.append(Span(start, end))
        self._n_busy = n + 1

    def window_start(self, t0: int) -> None:
        """A thread-level task starts at t0: forget the ISR intervals that ended before it
        (busy_between is only asked about windows starting at or after t0 from now on)."""
        busy = self._busy
        gone = 0
        kept = 0
        for i in range(self._n_busy):
            iv = busy[i]
            if iv.end > t0:
                if i != kept:              # keep the order; the forgotten span becomes spare
                    busy[i] = busy[kept]
                    busy[kept] = iv
                kept += 1
            else:
                gone += iv.end - iv.start
        self._isr_fixed += gone
        self._n_busy = kept
        if self._periodic:
            trains: list[tuple[int, int, int, int]] = []
            for tr in self._periodic:
                t1, sp, n, d = tr
                if t1 + (n - 1) * sp + d <= t0:
                    self._isr_fixed += n * d
                else:
                    trains.append(tr)
            self._periodic = trains

    @property
    def isr_cycles_total(self) -> int:
        """CPU cycles booked in ISRs so far (latency included; ISRs booked ahead of now counted)."""
        busy = self._busy
        return (self._isr_fixed + sum(busy[i].end - busy[i].start for i in range(self._n_busy))
                + sum(n * d for _, _, n, d in self._periodic))

    def busy_between(self, a: int, b: int) -> int:
        """CPU cycles spent in ISRs (latency included) within [a, b), a >= the last window_start."""
        total = 0
        for t1, sp, n, d in self._periodic:
            # ISR k busy over [t1 + k sp, t1 + k sp + d): only those overlapping [a, b) count
            k0 = max(0, -(-(a - t1 - d + 1) // sp))
            k1 = min(n - 1, (b - 1 - t1) // sp)
            for k in range(k0, k1 + 1):
                s0 = t1 + k * sp
                total += min(s0 + d, b) - max(s0, a)
        busy = self._busy
        for i in range(self._n_busy):
            iv = busy[i]
            s = iv.start
            e = iv.end
            if e <= a or s >= b:
                continue
            total += (e if e < b else b) - (s if s > a else a)
        return total

    def current(self, t: int) -> tuple[int, int]:
        """(channel-less) current priority at t: the highest active priority, 0 if thread level."""
        p = 0
        for a in self._active:
            if a.entry <= t < a.exit_ and a.prio > p:
                p = a.prio
        return p, len([a for a in self._active if a.start <= t < a.exit_])
