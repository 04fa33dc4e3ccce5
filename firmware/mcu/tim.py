"""TIM: the STR73x 16-bit timers TIM0..TIM9 (ICAR, ICBR, OCAR, OCBR, CNTR, CR1, CR2, SR).

Register layout and bits from ST's 73x_map.h / 73x_tim.h: CR1 EN(15) PWMI(14) OLVLB(9) OLVLA(8)
OCBE(7) OCAE(6) OPM(5) PWM(4) IEDGB(3) IEDGA(2) EXEDG(1) ECKEN(0); CR2 ICAIE(15) OCAIE(14)
TOIE(13) ICBIE(12) OCBIE(11) and the prescaler CC in bits 7:0; SR ICFA(15) OCFA(14) TOF(13)
ICFB(12) OCFB(11). The counter clock is MCLK / (CC + 1).

Two modes are modelled, the two the flight firmware uses:

- PWM mode (motor outputs), as ST's 73x_tim.c TIM_Init programs it for TIM_PWM: CR1.OLVLB is
  the level during the pulse, CR1.OLVLA the level after it, CR1.OCAE and CR1.PWM set, then
  OCAR = pulse - 4 and OCBR = period - 4 (a pulse under 5 ticks is written as 4, OCAR = 0): the
  counter restarts from 0xFFFC, so the period is OCBR + 4 ticks and the pulse OCAR + 4 ticks.
  Code 0 therefore does not give zero duty: the shortest pulse is 4 ticks. OCAR + 4 >= the
  period gives a pulse over the whole period; CR1.OCAE clear leaves the pin at its idle level
  (OLVLA): no pulse. A new OCAR takes effect at the next period start (a compare value written
  mid-period would otherwise cut one pulse short or long); `pwm_write` returns that instant and
  the attached bus.PwmSink is told the pulse then, in 255ths of the period (thesis eq. 6.56: the
  motor driver's code; OCBR = 251 makes the period 255 ticks and the pulse exactly the code).
- PWM-input mode (RC receiver channels). The rising edge captures the counter into ICAR and
  resets it, the falling edge captures into ICBR: ICAR = period, ICBR = pulse width, in ticks.
  Captures are computed lazily from the pin's edges (bus.PinSource.next_edge) when the firmware
  reads the registers, which is what the thesis firmware does ("reads the last data memorized
  in the PWM inputs"): no event per edge. Ticks are counted on the prescaled clock: an edge at
  MCLK cycle t falls in tick t // (CC + 1). A period longer than 65536 ticks sets TOF.
  A pin that can bound its next edge (`quiet_until(after)`: no edge after `after` comes before
  that instant, whatever its source does later; peripherals/rc_receiver.py RcChannelPin) is
  not asked again until then: a read between two edges costs nothing, where asking for the
  next edge means computing a receiver frame that has not started.
"""

from __future__ import annotations

from typing import Final, Sequence

from mypy_extensions import mypyc_attr

from firmware.mcu.addresses import BASE
from firmware.mcu.registers import Field, Register, RegisterFile, check_table, slot
from firmware.scheduler import Callback, Scheduler
from peripherals.bus import PinSource, PwmSink
from quadbase.ports import DutySink

CR1_EN: Final = 0x8000
CR1_PWMI: Final = 0x4000
CR1_PWM: Final = 0x0010
CR1_OCAE: Final = 0x0040
CR1_OLVLA: Final = 0x0100
CR1_OLVLB: Final = 0x0200
CR1_IEDGA: Final = 0x0004
CR1_IEDGB: Final = 0x0008
PWM_OFFSET: Final = 4           # 73x_tim.c: OCAR = pulse - 4, OCBR = period - 4
SR_ICFA: Final = 0x8000
SR_OCFA: Final = 0x4000
SR_TOF: Final = 0x2000
SR_ICFB: Final = 0x1000
SR_OCFB: Final = 0x0800

REGISTERS: tuple[Register, ...] = check_table("TIM", (
    Register("ICAR", 0x00, 16, 0, "r", doc="input capture A (PWM-input: the period)"),
    Register("ICBR", 0x04, 16, 0, "r", doc="input capture B (PWM-input: the pulse width)"),
    Register("OCAR", 0x08, 16, 0x8000, "rw", doc="output compare A (PWM: the pulse - 4)"),
    Register("OCBR", 0x0C, 16, 0x8000, "rw", doc="output compare B (PWM: the period - 4)"),
    Register("CNTR", 0x10, 16, 0xFFFC, "rw", doc="counter (read computed from the time)"),
    Register("CR1", 0x14, 16, 0, "rw", (
        Field("ECKEN", 0), Field("EXEDG", 1), Field("IEDGA", 2), Field("IEDGB", 3), Field("PWM", 4),
        Field("OPM", 5), Field("OCAE", 6), Field("OCBE", 7), Field("OLVLA", 8), Field("OLVLB", 9),
        Field("FOLVA", 10), Field("FOLVB", 11), Field("DMAS", 12, 2, "DMA source (73x_tim.c TIM_DMAConfig)"),
        Field("PWMI", 14), Field("EN", 15))),
    Register("CR2", 0x18, 16, 0, "rw", (
        Field("CC", 0, 8, "prescaler: f_cnt = MCLK / (CC + 1)"), Field("DMAE", 10, 1, "DMA enable"),
        Field("OCBIE", 11), Field("ICBIE", 12), Field("TOIE", 13), Field("OCAIE", 14), Field("ICAIE", 15))),
    Register("SR", 0x1C, 16, 0, "rc", (
        Field("OCFB", 11), Field("ICFB", 12), Field("TOF", 13), Field("OCFA", 14), Field("ICFA", 15))),
), 0x20)
# the registers' places in `slots`, resolved once from the table (the per-cycle accesses)
_CNTR: Final = slot(REGISTERS, "CNTR")
_CR1: Final = slot(REGISTERS, "CR1")
_CR2: Final = slot(REGISTERS, "CR2")
_ICAR: Final = slot(REGISTERS, "ICAR")
_ICBR: Final = slot(REGISTERS, "ICBR")
_OCAR: Final = slot(REGISTERS, "OCAR")
_OCBR: Final = slot(REGISTERS, "OCBR")
_SR: Final = slot(REGISTERS, "SR")



@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Tim:
    __slots__ = ("name", "sched", "regs", "t_start", "pin", "sink", "_edge_t", "_edge_level",
                 "_last_rise", "_period_ticks", "_pulse_ticks", "capture_t", "captures",
                 "_pending_code", "applied_code", "_apply_cb", "_quiet", "_quiet_after")

    def __init__(self, name: str, sched: Scheduler) -> None:
        self.name: str = name
        self.sched: Scheduler = sched
        self.regs = RegisterFile(name, BASE[name], REGISTERS)
        self.regs.on_read["ICAR"] = self._read_icar
        self.regs.on_read["ICBR"] = self._read_icbr
        self.regs.on_read["CNTR"] = self._read_cntr
        self.regs.on_read["SR"] = self._read_sr
        self.regs.on_write["CR1"] = self._write_cr1
        self.t_start: int = 0
        self.pin: PinSource | None = None     # PWM-input
        self.sink: PwmSink | None = None      # PWM output
        self._edge_t: int = -1         # time of the last edge consumed
        self._edge_level: int = 0
        self._last_rise: int | None = None
        self._period_ticks: int = 0
        self._pulse_ticks: int = 0
        self.capture_t: int = -1       # time of the last complete (period, pulse) capture
        self.captures: int = 0
        self.applied_code: int = 0
        self._apply_cb: Callback = self._apply     # bound once (a deep copy rebinds it)
        self._quiet: int = -1          # no edge after _quiet_after comes before this instant
        self._quiet_after: int = -2

    def _read_icar(self, _v: int) -> int:
        return self._capture()[0]

    def _read_icbr(self, _v: int) -> int:
        return self._capture()[1]

    def _read_cntr(self, _v: int) -> int:
        return self.counter(self.sched.now)

    @property
    def div(self) -> int:
        return (self.regs.slots[_CR2] & 0xFF) + 1

    def _write_cr1(self, v: int) -> int:
        if v & CR1_EN and not self.regs.slots[_CR1] & CR1_EN:
            self.t_start = self.sched.now
            self._edge_t = self.sched.now
        return v

    def counter(self, t: int) -> int:
        if not self.regs.slots[_CR1] & CR1_EN:
            return self.regs.slots[_CNTR]
        ticks = (t - self.t_start) // self.div
        cr1 = self.regs.slots[_CR1]
        if cr1 & CR1_PWM:
            return ticks % (self.regs.slots[_OCBR] + PWM_OFFSET)
        if cr1 & CR1_PWMI and self._last_rise is not None:
            return (t // self.div - self._last_rise // self.div) & 0xFFFF
        return ticks & 0xFFFF

    def _read_sr(self, stored: int) -> int:
        self._capture()
        return self.regs.slots[_SR]

    # --- PWM output ---
    def setup_pwm(self, prescaler_cc: int, period_ticks: int, sink: PwmSink | None = None, pulse_ticks: int = 0) -> None:
        """The firmware's driver: TIM_Init for TIM_PWM as 73x_tim.c writes it (prescaler in CR2,
        pulse level high on OLVLB, low after it on OLVLA, OCAE, PWM, OCAR = pulse - 4, OCBR =
        period - 4), then TIM_CounterCmd(TIM_START)."""
        regs = self.regs
        regs.write("CR2", (regs.slots[_CR2] & 0xFF00) | (prescaler_cc & 0xFF))
        regs.write("CR1", regs.slots[_CR1] | CR1_OLVLB)
        regs.write("CR1", regs.slots[_CR1] & ~CR1_OLVLA)
        regs.write("CR1", regs.slots[_CR1] | CR1_OCAE)
        regs.write("CR1", regs.slots[_CR1] | CR1_PWM)
        regs.write("OCAR", max(pulse_ticks, PWM_OFFSET) - PWM_OFFSET)
        regs.write("OCBR", period_ticks - PWM_OFFSET)
        self.sink = sink
        regs.write("CR1", regs.slots[_CR1] | CR1_EN)

    @property
    def period_ticks(self) -> int:
        return self.regs.slots[_OCBR] + PWM_OFFSET

    @property
    def period_cycles(self) -> int:
        """PWM period in MCLK cycles: (OCBR + 4) ticks of MCLK / (CC + 1)."""
        return (self.regs.slots[_OCBR] + PWM_OFFSET) * self.div

    def pulse_code(self, ocar: int) -> int:
        """The pulse that OCAR gives, in 255ths of the period (what a bus.PwmSink is told):
        0 with the output compare off (CR1.OCAE clear), else OCAR + 4 ticks, at most the period."""
        if not self.regs.slots[_CR1] & CR1_OCAE:
            return 0
        period = self.regs.slots[_OCBR] + PWM_OFFSET
        pulse = ocar + PWM_OFFSET
        if pulse >= period:
            return 255
        return pulse if period == 255 else (pulse * 255 + period // 2) // period

    def pwm_write(self, t: int, ocar: int) -> int:
        """Firmware writes OCAR at t; returns the instant it takes effect (next period start)."""
        if not 0 <= ocar <= 0xFFFF:
            raise ValueError(f"{self.name}.OCAR: {ocar} does not fit 16 bits")
        self.regs.slots[_OCAR] = ocar          # hot path: no hook on OCAR
        p = self.period_cycles
        k = -(-(t - self.t_start) // p)
        t_apply = self.t_start + k * p
        if self.sink is not None:
            self.sched.at(t_apply, self._apply_cb, ocar)
        else:
            self.applied_code = self.pulse_code(ocar)
        return t_apply

    def _apply(self, t: int, ocar: int) -> None:
        code = self.pulse_code(ocar)
        self.applied_code = code
        sink = self.sink
        if sink is not None:
            sink.set_duty(t, code)

    def duty(self) -> float:
        """The fraction of the period at the pulse level, from OCAR, OCBR and CR1.OCAE."""
        if not self.regs.slots[_CR1] & CR1_OCAE:
            return 0.0
        period = self.regs.slots[_OCBR] + PWM_OFFSET
        return min(self.regs.slots[_OCAR] + PWM_OFFSET, period) / period

    # --- PWM input ---
    def setup_pwm_input(self, prescaler_cc: int, pin: PinSource | None) -> None:
        """The firmware's driver: TIM_Init for TIM_PWMI as 73x_tim.c writes it (prescaler in CR2,
        PWMI, IEDGA for a rising first edge, IEDGB clear), then TIM_CounterCmd(TIM_START)."""
        regs = self.regs
        regs.write("CR2", (regs.slots[_CR2] & 0xFF00) | (prescaler_cc & 0xFF))
        regs.write("CR1", regs.slots[_CR1] | CR1_PWMI)
        regs.write("CR1", regs.slots[_CR1] | CR1_IEDGA)
        regs.write("CR1", regs.slots[_CR1] & ~CR1_IEDGB)
        self.pin = pin
        regs.write("CR1", regs.slots[_CR1] | CR1_EN)

    def _capture(self) -> tuple[int, int]:
        """Consume the pin's edges up to now; update ICAR/ICBR/flags as the hardware would have."""
        pin = self.pin
        if pin is None:
            return self.regs.slots[_ICAR], self.regs.slots[_ICBR]
        now = self.sched.now
        div = self.div
        sr = self.regs.slots[_SR]
        if self._quiet_after != self._edge_t or now >= self._quiet:
            while True:
                e = pin.next_edge(self._edge_t)
                if e is None or e[0] > now:
                    break
                te, level = e
                self._edge_t = te
                if level == 1:
                    if self._last_rise is not None:
                        period = te // div - self._last_rise // div
                        if period > 0xFFFF:
                            sr |= SR_TOF
                        self._period_ticks = period & 0xFFFF
                        self.regs.slots[_ICAR] = self._period_ticks
                        sr |= SR_ICFA
                    self._last_rise = te
                elif self._last_rise is not None:
                    pulse = te // div - self._last_rise // div
                    self._pulse_ticks = pulse & 0xFFFF
                    self.regs.slots[_ICBR] = self._pulse_ticks
                    sr |= SR_ICFB
                    self.capture_t = te
                    self.captures += 1
            quiet = getattr(pin, "quiet_until", None)
            if quiet is not None:
                self._quiet = quiet(self._edge_t)
                self._quiet_after = self._edge_t
        ref = self._last_rise if self._last_rise is not None else self.t_start
        if (now // div - ref // div) > 0xFFFF:
            sr |= SR_TOF                   # the counter wrapped with no rising edge to reset it
        self.regs.slots[_SR] = sr
        return self.regs.slots[_ICAR], self.regs.slots[_ICBR]

    def clear_flags(self, mask: int) -> None:
        self.regs.slots[_SR] &= ~mask & 0xFFFF


def ocar_of_code(code: int) -> int:
    """OCAR for a pulse of `code` ticks, as 73x_tim.c TIM_Init writes it: pulse - 4, a pulse
    under 5 ticks written as 4 (OCAR = 0)."""
    return code - PWM_OFFSET if code >= 5 else 0


def pwm_write_codes(timers: list[Tim], codes: Sequence[int], t: int) -> int:
    """The firmware's motor driver: each code of 255 (thesis eq. 6.56; the period is 255 ticks)
    goes into OCAR as ocar_of_code does; code 0 clears CR1.OCAE (the pin idles at OLVLA: no
    pulse, where OCAR = 0 would still give 4 ticks) and a code > 0 sets it again. Returns the
    instant the new values take effect (pwm_write_group)."""
    cs = tuple(codes)                  # indexed natively (a Sequence is indexed generically)
    n = min(len(timers), len(cs))
    ocars: list[int] = []
    for i in range(n):
        tm = timers[i]
        c: int = cs[i]
        cr1 = tm.regs.slots[_CR1]
        if (c > 0) != bool(cr1 & CR1_OCAE):
            tm.regs.write("CR1", cr1 ^ CR1_OCAE)
        ocars.append(ocar_of_code(c))
    return pwm_write_group(timers, ocars, t)


def pwm_write_group(timers: list[Tim], values: Sequence[int], t: int) -> int:
    """Write the OCAR of several PWM timers at t (the four motors): as Tim.pwm_write each, with
    one scheduler event for the group when they share their period grid (the same start and
    period: the motor timers are set up together). Returns the instant the values take effect."""
    vs = tuple(values)
    n = min(len(timers), len(vs))
    t0 = timers[0].t_start
    p = timers[0].period_cycles
    shared = True
    for tm in timers:
        if tm.t_start != t0 or tm.period_cycles != p:
            shared = False
            break
    if not shared:
        t_apply = t
        for i in range(n):
            t_apply = timers[i].pwm_write(t, vs[i])
        return t_apply
    for i in range(n):
        v: int = vs[i]
        tm = timers[i]
        if not 0 <= v <= 0xFFFF:
            raise ValueError(f"{tm.name}.OCAR: {v} does not fit 16 bits")
        tm.regs.slots[_OCAR] = v
    t_apply = t0 - (-(t - t0) // p) * p
    with_sink: list[tuple[Tim, int]] = []
    for i in range(n):
        tm = timers[i]
        if tm.sink is not None:
            with_sink.append((tm, vs[i]))
        else:
            tm.applied_code = tm.pulse_code(vs[i])
    if with_sink:
        timers[0].sched.at(t_apply, _apply_group, with_sink)
    return t_apply


def _apply_group(t: int, items: list[tuple[Tim, int]]) -> None:
    for tm, v in items:
        code = tm.pulse_code(v)
        tm.applied_code = code
        sink = tm.sink
        if isinstance(sink, DutySink):
            sink.set_duty(t, code)             # a compiled sink (the power boards): a C call
        elif sink is not None:
            sink.set_duty(t, code)
