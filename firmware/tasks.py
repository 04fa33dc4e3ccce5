"""The firmware's main cycle (thesis ch. 9.3, fig. 9.4), as tasks on the STR730 model.

The IMU is the master: the RX ISR of its UART parses the MTData frame byte by byte, and the
frame's first byte (the preamble) opens cycle k's acquisition:

  acquisition (~8 ms)  the IMU frame (the MTi-G spreads its 17 bytes over ~8 ms), the SONAR
                       over I2C (every `sonar_every` cycles: read the last ranging, start the
                       next one; the SRF08 needs 65 ms) and the IR + current-sense channels
                       over the ADC (every `ir_every` cycles), all launched at the preamble;
  control              at thread level when the acquisition is complete: reads the RC captures
                       (TIM1..5 PWM-input registers) and the TD310 alarms, runs the control law
                       (firmware/controller.py), costs `ctrl_cost_cycles` of CPU (the shipped
                       binary's measured 392 us; the thesis's board took "more or less 4 ms")
                       plus every cycle the ISRs steal meanwhile, then writes the four motor OCARs;
  PC communication     right after the PWM setting: the telemetry frame (and the ACK/NACK of
  (~5 ms)              parameter commands) is queued on the PC UART and ends when its last
                       byte is on the line.

17 ms > 10 ms, so the phases are pipelined: cycle k's control and telemetry run while cycle
k+1's acquisition is under way. Every boundary goes in the trace (firmware/trace.py).

Overruns are counted, never hidden: a phase longer than its budget; a cycle whose acquisition
ended while the previous control was still running (it waits, counted as a "cycle" overrun; if
a newer one arrives meanwhile the waiting one is dropped and counted as a missed frame); an IMU
frame that did not arrive when expected (gap > 1.5 periods); a frame with a bad checksum. If no
frame has begun 15 ms after the last preamble, a time-base watchdog (TB0) runs the cycle without
new attitude every 10 ms, so the controller's IMU-silent failsafe can act.

Parameter commands received on the PC UART are applied at the cycle boundary (control start).

The parts live beside it: the IMU receiver (firmware/imu_receiver.py) and set-up
(firmware/imu_setup.py), the acquisition phase (firmware/acquisition.py) with its SONAR and ADC
jobs (firmware/sonar_acquisition.py, firmware/adc_acquisition.py), the RC input
(firmware/rc_input.py), the cycle's record (firmware/cycle_record.py), the PC link
(firmware/pclink.py). The board's blocks come from firmware/str730_board.py; firmware/flight_board.py
loads this program onto a board.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Final

from mypy_extensions import mypyc_attr

from firmware import pins
from firmware.acquisition import Acquisition
from firmware.adc_acquisition import AdcAcquisition
from firmware.controller import INPUT_FIELDS, Controller, ControllerInputs
from firmware.cycle_record import ST_ERROR, ST_NEW, ST_NONE, CycleRecord
from firmware.fastpath import make_controller
from firmware.imu_receiver import Frame, ImuReceiver
from firmware.imu_setup import ImuSetup
from firmware.mcu.eic import Eic
from firmware.mcu.gpio import Gpio
from firmware.mcu.tb import MR_ECM, Tb
from firmware.mcu.tim import Tim, pwm_write_codes
from firmware.mcu.uart import Uart
from firmware.pclink import TELEMETRY_PACKER, PcLink
from firmware.rc_input import RcInput
from firmware.scheduler import Scheduler
from firmware.sonar_acquisition import SonarAcquisition
from firmware.str730_board import Board
from firmware.trace import Trace
from peripherals.bus import InputFeed
from quadbase.errors import InputError
from quadbase.timebase import CONTROL_PERIOD_MS

PHASE_ACQ: Final = 0
PHASE_CTRL: Final = 1
PHASE_PC: Final = 2
PHASE_CYCLE: Final = 3


@dataclass
class TaskConfig:
    """Timing of the main cycle. Costs are model inputs; budgets are what overruns are judged by."""

    period_ms: float = CONTROL_PERIOD_MS   # IMU frame period (thesis: triggered every 10 ms)
    # CPU time of the control law in MCLK cycles: the shipped binary's mean over the 60 s default
    # flight, measured by `python bench/bench_arm.py --calibrate --seconds 60` (docs/arm.md); the
    # thesis's board took "more or less 4 ms" (ctrl_cost_ms=4.0 flies that)
    ctrl_cost_cycles: int | None = 12559
    ctrl_cost_ms: float | None = None     # the same in ms, wins over ctrl_cost_cycles when set
    # a load model: every slow_ctrl_every-th control law (cycle k with k % N == N - 1) costs
    # slow_ctrl_cost_ms instead (a flash write, a logging burst); above the period it is
    # overtaken by the next frame and that cycle is dropped. 0: off
    slow_ctrl_every: int = 0
    slow_ctrl_cost_ms: float = 0.0
    # building the telemetry frame before its first byte goes out, in MCLK cycles: the shipped
    # binary's mean (bench/bench_arm.py --calibrate, as ctrl_cost_cycles)
    pc_prep_cycles: int = 5655
    acq_budget_ms: float = 9.0       # thesis 8 ms + 1 ms margin
    ctrl_budget_ms: float = 5.0      # thesis 4 ms + 1 ms
    pc_budget_ms: float = 6.0        # thesis 5 ms + 1 ms
    imu_watchdog_ms: float = 15.0    # no preamble this long after the last one: run the cycle anyway
    sonar_every: int = 7             # cycles between SRF08 readings (thesis simulator: 70 ms)
    ir_every: int = 4                # cycles between IR conversions (thesis simulator: 40 ms)
    sonar_address: int = 0xE0        # SRF08 default, 8-bit form
    sonar_command: int = 0x51        # start ranging, result in cm
    rc_tick_hz: int = 1_000_000      # PWM-input timer tick: 1 us
    imu_setup: bool = False          # configure the MTi-G at power-on (GoToConfig ... GoToMeasurement)
    imu_setup_timeout_ms: float = 100.0   # no ack this long: resend (3 tries per message)


# FlightFirmware._inputs builds the controller's input list by position: this order
assert INPUT_FIELDS == ("imu_status", "roll_q20", "pitch_q20", "yaw_q20", "sonar_status", "sonar_cm", "ir_status",
                        "ir_code", "rc_status", "rc1_us", "rc2_us", "rc3_us", "rc4_us", "rc5_us", "oc_alarm",
                        "vdd_mv"), "ControllerInputs changed: update FlightFirmware._inputs"


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class FlightFirmware:
    """The ch. 9.3 main cycle on a Board's blocks (firmware/flight_board.py loads it)."""

    def __init__(self, board: Board, controller: Any = None, config: TaskConfig | None = None,
                 pc_link: PcLink | None = None) -> None:
        self.board: Board = board
        self.cfg: TaskConfig = config or TaskConfig()
        # a Controller (step_list), or any object with step(ControllerInputs), params and mode
        self.ctrl: Any = controller if controller is not None else make_controller()
        self.pc_link: PcLink | None = pc_link   # submit(bytes), apply_pending(ctrl), telemetry_of(...)
        tb = board.tb
        c = self.cfg
        self.mclk_hz: int = tb.mclk_hz
        self.period: int = tb.cycles_ms(c.period_ms)
        cost = tb.cycles_ms(c.ctrl_cost_ms) if c.ctrl_cost_ms is not None else c.ctrl_cost_cycles
        if cost is None or cost <= 0:
            raise InputError(f"control-law cost must be > 0 cycles, got {cost}")
        self.ctrl_cost: int = cost
        if c.slow_ctrl_every < 0 or (c.slow_ctrl_every and c.slow_ctrl_cost_ms <= 0):
            raise InputError(f"slow control law: every {c.slow_ctrl_every} cycles at {c.slow_ctrl_cost_ms:g} ms: "
                             "expected a count >= 1 and a cost > 0 (or 0 to switch it off)")
        self.slow_every: int = c.slow_ctrl_every
        self.slow_cost: int = tb.cycles_ms(c.slow_ctrl_cost_ms) if c.slow_ctrl_every else 0
        self._cost: int = self.ctrl_cost      # this cycle's control-law cost
        if c.pc_prep_cycles < 0:
            raise InputError(f"telemetry preparation must be >= 0 cycles, got {c.pc_prep_cycles}")
        self.pc_prep: int = c.pc_prep_cycles
        self.budget: tuple[int, int, int] = (tb.cycles_ms(c.acq_budget_ms), tb.cycles_ms(c.ctrl_budget_ms),
                                             tb.cycles_ms(c.pc_budget_ms))
        self.wdg_window: int = tb.cycles_ms(c.imu_watchdog_ms)
        self.wdg_tb: Tb = board.tb_timers[pins.BY_SIGNAL["CYCLE_WDG"].block]    # TB0
        # the blocks this firmware drives, typed (the hot path calls them directly)
        self.sched: Scheduler = board.sched
        self.trace: Trace = board.trace
        self.eic: Eic = board.eic
        self.imu_uart: Uart = board.uart[pins.IMU_UART]
        self.pc_uart: Uart = board.uart[pins.PC_UART]
        self._motor_tims: list[Tim] = [board.tim[name] for name in pins.MOTOR_TIMERS]
        # the TD310 alarms: each GPIO port read once per cycle, in pin-table order
        ports: list[str] = []
        for port, _ in pins.OC_PINS:
            if port not in ports:
                ports.append(port)
        self._oc_ports: list[Gpio] = [board.gpio[port] for port in ports]
        self._oc_where: list[tuple[int, int]] = [(ports.index(port), pin) for port, pin in pins.OC_PINS]
        # the IMU line's byte time (Uart.line_byte_cycles), for the baud rate it was computed at
        self._lb_baud = -1
        self._lb_cycles = 0
        # the parts of the cycle
        self.acq: Acquisition = Acquisition(self._acq_end)
        self.sonar: SonarAcquisition = SonarAcquisition(board.i2c, self.acq, c.sonar_address, c.sonar_command)
        self.adc: AdcAcquisition = AdcAcquisition(board.adc, self.acq)
        self.imu_setup: ImuSetup = ImuSetup(self.sched, self.trace, self.imu_uart, tb.cycles_ms(c.imu_setup_timeout_ms))
        self.imu: ImuReceiver = ImuReceiver(self.sched, self._preamble, self._frame_done, self.imu_setup)
        self.rc: RcInput = RcInput([board.tim[name] for name in pins.RC_TIMERS], c.rc_tick_hz, tb.mclk_hz)
        # counters (counters())
        self.overruns: list[int] = [0, 0, 0, 0]
        self.missed_frames = 0
        self.imu_frames = 0
        self.imu_timeouts = 0
        self.cycles_run = 0
        self.params_applied = 0
        self.ctrl_cycles_total = 0
        self.last_pc_cycles = 0       # the last PC phase's length (the telemetry reports it)
        # the cycle
        self.k_next = 0
        self._ctrl_busy = False
        self._queued: CycleRecord | None = None
        self._ctrl_t0 = 0
        self._last_pre: int | None = None
        self._pc_replies = b""
        self._probes: list[Callable[[CycleRecord], None]] = []
        # the per-cycle scheduler callbacks, bound once (docs/design.md, "Compiled Python")
        self._ctrl_check_cb: Callable[[int, CycleRecord], None] = self._ctrl_check
        self._pc_end_cb: Callable[[int, CycleRecord], None] = self._pc_end

    # ------------------------------------------------------------------ the machine's ports
    def attach_feed(self, feed: InputFeed | None) -> None:
        """The machine's one input that is no device (peripherals/bus.py InputFeed): references
        or recorded RC pulses in place of the RC captures (firmware/rc_input.py)."""
        self.rc.attach_feed(feed)

    def attach_probe(self, probe: Callable[[CycleRecord], None]) -> None:
        """The debugger's view of the run: probe(rec) for each cycle when its last telemetry
        byte is on the line (the emulation's flight rows, the MAVLink bridge, the tests); the
        probes are called in the order attached."""
        self._probes.append(probe)

    # ------------------------------------------------------------------ start
    def start(self, t: int) -> None:
        """Power-on: the ISRs installed, the IMU watchdog armed, the MTi-G set-up if configured."""
        u = self.imu_uart
        imu = self.imu
        u.rx_parser = imu
        self.pc_uart.rx_handler = self._pc_rx
        wdg = self.wdg_tb
        wdg.on_end_of_count = self._wdg
        wdg.regs.write("MR", wdg.regs.values["MR"] | MR_ECM)     # TB_ITConfig(TB0, ENABLE)
        self._arm_wdg(t)
        if self.cfg.imu_setup:
            self.imu_setup.start(t)

    def current_cycle(self) -> int:
        """The cycle whose acquisition opened last (-1 before the first)."""
        return self.k_next - 1

    def thread_cycles(self) -> int:
        """CPU cycles spent at thread level (the control law); ISR time is the EIC's."""
        return self.ctrl_cycles_total

    # ------------------------------------------------------------------ frame timing
    def _arm_wdg(self, t_from: int) -> None:
        """The IMU watchdog: TB0 restarted for an end of count `wdg_window` after t_from."""
        self.wdg_tb.restart(t_from, self.wdg_window)

    def _preamble(self, t: int, exit_: int) -> bool:
        """A preamble on the IMU line: open the cycle's acquisition (SONAR, IR launched now)."""
        if self.acq.waiting_for_imu():
            return False            # a frame started before the last one completed: keep its acquisition
        t_start = t - self._imu_byte_cycles()
        last = self._last_pre
        if last is not None:
            gap = t_start - last
            missed = (2 * gap + self.period) // (2 * self.period) - 1    # round(gap / period) - 1
            if missed > 0:
                self.missed_frames += missed
                self.trace.add(t_start, "imu_missed", self.k_next, missed)
        self._last_pre = t_start
        self._arm_wdg(t)
        self._open_acq(t_start, exit_)
        return True

    def _imu_byte_cycles(self) -> int:
        """The IMU line's byte time, recomputed only when its baud rate changed (a float round)."""
        u = self.imu_uart
        if u.nominal_baud != self._lb_baud:
            self._lb_cycles = u.line_byte_cycles
            self._lb_baud = u.nominal_baud
        return self._lb_cycles

    def _wdg(self, t: int) -> None:
        """TB0's end-of-count ISR (at its return): no preamble for a window: run the cycle."""
        self.imu_timeouts += 1
        self.trace.add(t, "imu_timeout", self.k_next, self.imu_timeouts)
        acq = self.acq
        if acq.waiting_for_imu():
            self.imu.abandon()                 # an unfinished frame: give it up
            self._imu_part_done(t, ST_ERROR, 0, 0, 0)
        elif acq.rec is None:
            self._open_acq(t, t)
            self._imu_part_done(t, ST_NONE, 0, 0, 0)
        self.wdg_tb.restart(t, self.period)         # and again each period while the IMU is silent

    # ------------------------------------------------------------------ acquisition
    def _open_acq(self, t_start: int, t: int) -> None:
        k = self.k_next
        self.k_next += 1
        self.board.cycle = k
        rec = CycleRecord(k, t_frame_start=t_start)
        self.acq.open(rec)
        tr = self.trace
        tr.add(t_start, "imu_frame_start", k, k)
        tr.add(t_start, "acq_start", k, 0)
        c = self.cfg
        sonar = self.sonar
        if c.sonar_every and k % c.sonar_every == 0 and sonar.ready():
            sonar.launch(t)
        adc = self.adc
        if c.ir_every and k % c.ir_every == 0 and adc.ready():
            adc.launch(t)

    def _frame_done(self, t: int, arg: Frame) -> None:
        st, roll, pitch, yaw, t_pre = arg
        acq = self.acq.rec
        if acq is None or self.acq.imu_done:
            # the cycle's IMU part was already closed (watchdog, or an earlier damaged frame whose
            # bytes held this one, found by the rescan): a valid frame still counts
            if st != ST_NEW:
                return
            if acq is not None:
                if acq.imu_status != ST_NEW:       # still acquiring: the valid attitude replaces the error
                    acq.imu_status = ST_NEW
                    acq.roll_q20 = roll
                    acq.pitch_q20 = pitch
                    acq.yaw_q20 = yaw
                    self.imu_frames += 1
                return
            self._open_acq(t_pre - self._imu_byte_cycles(), t)
        self._imu_part_done(t, st, roll, pitch, yaw)

    def _imu_part_done(self, t: int, st: int, roll: int, pitch: int, yaw: int) -> None:
        rec = self.acq.rec
        assert rec is not None
        rec.imu_status = st
        rec.roll_q20 = roll
        rec.pitch_q20 = pitch
        rec.yaw_q20 = yaw
        rec.t_frame_end = t
        if st == ST_NEW:
            self.imu_frames += 1
        self.trace.add(t, "imu_frame_end", rec.k, 1 if st == ST_NEW else 0)
        self.acq.imu_part_done(t)

    def _acq_end(self, t: int) -> None:
        rec = self.acq.close()
        rec.t_acq_end = t
        dur = t - rec.t_frame_start
        self.trace.add(t, "acq_end", rec.k, dur)
        if dur > self.budget[PHASE_ACQ]:
            self._overrun(t, rec.k, PHASE_ACQ)
        if self._ctrl_busy:
            self._overrun(t, rec.k, PHASE_CYCLE)
            q = self._queued
            if q is not None:
                self.missed_frames += 1
                self.trace.add(t, "imu_missed", q.k, 1)
            rec.late = True
            self._queued = rec
        else:
            self._ctrl_start(t, rec)

    def _overrun(self, t: int, k: int, phase: int) -> None:
        self.overruns[phase] += 1
        self.trace.add(t, "overrun", k, phase)

    # ------------------------------------------------------------------ control (thread level)
    def _ctrl_start(self, t: int, rec: CycleRecord) -> None:
        self._ctrl_busy = True
        self._ctrl_t0 = t
        self.eic.window_start(t)
        rec.t_ctrl_start = t
        self.trace.add(t, "ctrl_start", rec.k, 0)
        replies = b""
        link = self.pc_link
        if link is not None and (link.pending or link.replies):    # (else apply_pending: b"", 0)
            replies, n = link.apply_pending(self.ctrl)
            if n:
                self.params_applied += n
                self.trace.add(t, "param_applied", rec.k, n)
        self._pc_replies = replies
        x = self._inputs(t, rec)
        ctrl = self.ctrl
        if isinstance(ctrl, Controller):
            values: list[int] = ctrl.step_list(x)          # the list form: no ControllerInputs per cycle
            rec.codes = (values[3], values[4], values[5], values[6])
            rec.telemetry = values
        else:                                   # any object with step(ControllerInputs)
            out = ctrl.step(ControllerInputs(*x))
            rec.codes = out.codes
            rec.telemetry = out.values
        every = self.slow_every
        self._cost = self.slow_cost if every and rec.k % every == every - 1 else self.ctrl_cost
        self.sched.at(t + self._cost, self._ctrl_check_cb, rec)

    def _inputs(self, t: int, rec: CycleRecord) -> list[int]:
        rc = self.rc.read(t, rec, self.ctrl)
        oc = 0
        pd = [port.read_pd(t) for port in self._oc_ports]   # the TD310 alarms (pins.OC_PINS), active high
        for i, (j, pin) in enumerate(self._oc_where):
            if pd[j] >> pin & 1:
                oc |= 1 << i
        rec.oc_alarm = oc
        # thesis ch. 4 / controller: the channel order of ControllerInputs is roll, pitch,
        # throttle, yaw rate, mode; the RC receiver's is throttle, roll, pitch, yaw, mode.
        # as a list in INPUT_FIELDS order (checked at import above)
        return [rec.imu_status, rec.roll_q20, rec.pitch_q20, rec.yaw_q20, rec.sonar_status, rec.sonar_cm,
                rec.ir_status, rec.ir_code, rec.rc_status, rc[1], rc[2], rc[0], rc[3], rc[4], oc, 0]

    def _ctrl_check(self, t: int, rec: CycleRecord) -> None:
        t0 = self._ctrl_t0
        end = t0 + self._cost + self.eic.busy_between(t0, t)
        if end > t:
            self.sched.at(end, self._ctrl_check_cb, rec)    # the ISRs took CPU time meanwhile
            return
        rec.t_ctrl_end = t
        dur = t - t0
        self.ctrl_cycles_total += self._cost          # the thread's own time (ISR time is the EIC's)
        self.trace.add(t, "ctrl_end", rec.k, dur)
        if dur > self.budget[PHASE_CTRL]:
            self._overrun(t, rec.k, PHASE_CTRL)
        # PWM setting: the four OCARs; the TIMs drive the power boards from the next PWM period
        codes = rec.codes
        packed = codes[0] | codes[1] << 8 | codes[2] << 16 | codes[3] << 24
        self.trace.add(t, "pwm_write", rec.k, packed)
        t_apply = pwm_write_codes(self._motor_tims, codes, t)
        rec.t_pwm_applied = t_apply
        self.trace.add(t_apply, "pwm_applied", rec.k, packed)
        # PC communication
        t_pc = t + self.pc_prep
        data = b""
        link = self.pc_link
        if link is not None and not self.pc_uart.tx_observed():
            # nobody can see the bytes (a run that keeps no log of them): only their number
            # counts (the line time, the TX ISRs), and a TELEMETRY frame's length is fixed
            data = bytes(TELEMETRY_PACKER.frame_len + len(self._pc_replies))
        elif link is not None:
            ov = self.overruns
            n_ov = ov[0] + ov[1] + ov[2] + ov[3]
            # PcLink.telemetry_of's fast path, called from here (compiled) rather than through it
            frame = TELEMETRY_PACKER.frame(rec, self.mclk_hz, self.last_pc_cycles, n_ov, self.missed_frames,
                                           link.cmd_ok, link.cmd_refused)
            if frame is None:
                frame = link.telemetry_of(rec, self.mclk_hz, self.last_pc_cycles, n_ov, self.missed_frames)
            data = frame + self._pc_replies
        rec.t_pc_start = t_pc
        rec.pc_bytes = len(data)
        self.trace.add(t_pc, "pc_start", rec.k, len(data))
        t_end = self.pc_uart.write(t_pc, data)
        self.sched.at(t_end if t_end > t_pc else t_pc, self._pc_end_cb, rec)
        # the thread is free: a waiting cycle runs now
        self._ctrl_busy = False
        self.cycles_run += 1
        q = self._queued
        if q is not None:
            self._queued = None
            self._ctrl_start(t, q)

    def _pc_end(self, t: int, rec: CycleRecord) -> None:
        rec.t_pc_end = t
        self.trace.add(t, "pc_end", rec.k, rec.pc_bytes)
        self.last_pc_cycles = t - rec.t_pc_start
        if t - rec.t_ctrl_end > self.budget[PHASE_PC]:
            self._overrun(t, rec.k, PHASE_PC)
        for probe in self._probes:
            probe(rec)

    # ------------------------------------------------------------------ PC RX ISR
    def _pc_rx(self, t: int, entry: int, exit_: int, b: int) -> bool:
        link = self.pc_link
        if link is not None:
            link.submit(bytes([b]))
        return False

    def counters(self) -> dict[str, int]:
        imu, setup, sonar = self.imu, self.imu_setup, self.sonar
        return {
            "cycles": self.cycles_run, "imu_frames": self.imu_frames, "imu_bad_frames": imu.bad,
            "imu_missed_frames": self.missed_frames, "imu_timeouts": self.imu_timeouts,
            "imu_other_messages": imu.other, "imu_junk_bytes": imu.junk,
            "overrun_acq": self.overruns[0], "overrun_ctrl": self.overruns[1],
            "overrun_pc": self.overruns[2], "overrun_cycle": self.overruns[3],
            "sonar_nacks": sonar.nacks, "sonar_timeouts": sonar.timeouts,
            "params_applied": self.params_applied,
            "imu_setup_errors": setup.errors, "imu_setup_failed": int(setup.failed),
        }
