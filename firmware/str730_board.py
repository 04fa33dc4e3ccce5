"""`Board`: the STR730 and its pin table, the hardware only, with attachment points for devices.

The Board owns the one scheduler (integer MCLK cycles), the event trace, the on-chip blocks
(firmware/mcu/), wired as the pin table says (firmware/pins.py). A program in its flash
(firmware/flight_board.py loads the flight firmware, firmware/tasks.py) starts at power-on.
Devices attach to it through the bus interfaces (peripherals/bus.py):

    board = flight_board()                   # firmware/flight_board.py: a Board with the firmware loaded
    board.attach_uart("UART0", imu)          # any bus.UartDevice: a model, a real link, a replay
    board.attach_pc(pc_tool)                 # the PC link's far end (optional)
    board.attach_sonar(srf08)                # bus.I2cDevice on I2C0
    board.attach_ir(sharp)                   # bus.AnalogDevice on ADC channel 0
    board.attach_current_sense(i, dev)       # bus.AnalogDevice on ADC channel i (motor i = 1..4)
    board.attach_rc(i, pin)                  # bus.PinSource on TIM1..TIM5 (receiver channel i = 1..5)
    board.attach_motor(i, sink)              # bus.PwmSink on TIM6..TIM9 (motor i = 1..4)
    board.attach_oc_alarm(i, fn)             # fn(t) -> bool, the TD310 alarm pin of board i
    board.on_uart_byte(cb)                   # tap: cb(t, uart_name, "rx"|"tx", byte) for every byte
    board.on_uart_chunk(cb)                  # tap: cb(times, uart_name, "rx"|"tx", data), per burst
    board.run_until(t)                       # advance the machine to cycle t

Every UART's bytes are also kept with their times in `board.uart_log` (name -> UartLog). Any
UART device can be replaced by an external byte stream: wrap it as a bus.UartDevice; a live one
whose next byte was not known calls `board.poll_uart(name)` when bytes arrive.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol

from mypy_extensions import mypyc_attr

from firmware import pins
from firmware.mcu.adc import Adc
from firmware.mcu.eic import IRQ_CHANNELS, Eic
from firmware.mcu.gpio import Gpio
from firmware.mcu.i2c import I2c
from firmware.mcu.prccu import Prccu
from firmware.mcu.tb import Tb
from firmware.mcu.tim import Tim
from firmware.mcu.uart import Uart, UartLog
from firmware.scheduler import Scheduler
from firmware.trace import Trace
from quadbase.errors import InputError
from quadbase.timebase import DEFAULT_MCLK_HZ, TimeBase

# EIC priorities (15 = highest): the IMU line must never overrun, the I2C sequencer holds the bus
# while it waits, the ADC and the PC link can wait.
PRIORITIES = {"UART0": 10, "I2C0ITDDC": 8, "I2C0ITERR": 8, "ADC": 6, "UART1": 4, "TB0": 12}
MOTOR_PWM_CC = 7            # TIM6..9 prescaler: 32 MHz / 8 = 4 MHz
MOTOR_PWM_PERIOD = 255      # ticks (OCBR = 251, 73x_tim.c): duty = code / 255 (thesis eq. 6.56)
# The firmware's ISR bodies (MCLK cycles from the IVR read to the end of interrupt) and the
# interrupt latency (the line high to the IVR read), as the shipped binary measured them on the
# 60 s default flight: `python bench/bench_arm.py --calibrate --seconds 60` (docs/arm.md). That
# flight sends the board no command, so the UART1 figure is its TX refill (8 bytes) and the UART1
# RX ISR keeps the block's own cost, as TB0's watchdog ISR (it runs only in an IMU silence) does.
UART0_RX_ISR_CYCLES = 133
UART1_TX_ISR_CYCLES = 287
I2C_ISR_CYCLES = 100
ADC_ISR_CYCLES = 112
EIC_LATENCY_CYCLES = 28


class Program(Protocol):
    """What runs from the board's flash (the flight firmware, firmware/tasks.py)."""

    def start(self, t: int) -> None:
        """Power-on at t: install the ISRs, configure what the program needs."""
        ...

    def counters(self) -> dict[str, int]: ...

    def thread_cycles(self) -> int:
        """CPU cycles spent at thread level so far (ISR time is the EIC's)."""
        ...


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class UnkeptTrace(Trace):
    """A trace that records nothing: the model never reads its trace, so a run whose trace
    nobody reads flies the same bytes without its ~12 records a cycle."""

    def add(self, t: int, event: str, cycle: int = -1, value: int = 0) -> None:
        pass


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class Board:
    def __init__(self, mclk_hz: int = DEFAULT_MCLK_HZ, *, imu_baud: int = pins.IMU_BAUD,
                 pc_baud: int = pins.PC_BAUD, eic_latency_cycles: int = EIC_LATENCY_CYCLES, trace_bytes: bool = False,
                 i2c_hz: int = 100_000, priorities: dict[str, int] | None = None, keep_trace: bool = True,
                 keep_uart_log: bool = True) -> None:
        if not isinstance(mclk_hz, int) or mclk_hz <= 0:
            raise InputError(f"MCLK {mclk_hz!r}: expected a positive whole number of Hz")
        # before any block is clocked from it: a UART divisor of an absurd clock does not fit its register
        rc_cc = mclk_hz // 1_000_000 - 1
        if (rc_cc + 1) * 1_000_000 != mclk_hz or not 1 <= rc_cc + 1 <= 256:
            raise InputError(f"MCLK {mclk_hz} Hz: expected a whole number of MHz from 1 to 256 "
                             "(the RC timers need a 1 us tick from the 8-bit prescaler)")
        self.tb: TimeBase = TimeBase(mclk_hz)
        self.sched: Scheduler = Scheduler()
        # keep_trace=False: a run nobody reads the trace of (a campaign flight): nothing recorded
        self.trace: Trace = Trace(mclk_hz, bytes=trace_bytes) if keep_trace else UnkeptTrace(mclk_hz)
        self.eic: Eic = Eic(eic_latency_cycles)
        self.eic.enable_irq()
        prios = dict(PRIORITIES)
        for name, prio in (priorities or {}).items():
            if name not in IRQ_CHANNELS or not 0 <= prio <= 15:
                raise InputError(f"EIC priority {name}={prio}: expected a channel of {sorted(PRIORITIES)} and 0..15")
            prios[name] = prio
        for name, prio in prios.items():
            self.eic.configure(IRQ_CHANNELS[name], prio)
        self.uart: dict[str, Uart] = {}
        for name, baud in ((pins.IMU_UART, imu_baud), (pins.PC_UART, pc_baud)):
            u = Uart(name, int(name[-1]), self.sched, self.eic, IRQ_CHANNELS[name], mclk_hz, self.trace)
            if name == pins.IMU_UART:
                u.rx_isr_cycles = UART0_RX_ISR_CYCLES
            else:
                u.tx_isr_cycles = UART1_TX_ISR_CYCLES
            u.configure(baud)
            # keep_uart_log=False: no UART's bytes kept in uart_log (a run that writes no capture)
            u.keep_log = keep_uart_log
            self.uart[name] = u
        self.i2c: I2c = I2c(pins.SONAR_I2C, self.sched, self.eic, IRQ_CHANNELS["I2C0ITDDC"], mclk_hz, self.trace,
                            isr_cycles=I2C_ISR_CYCLES, err_channel=IRQ_CHANNELS["I2C0ITERR"])
        self.i2c.configure(i2c_hz)
        self.adc: Adc = Adc(self.sched, self.eic, IRQ_CHANNELS["ADC"], mclk_hz, self.trace, isr_cycles=ADC_ISR_CYCLES)
        self.tim: dict[str, Tim] = {f"TIM{n}": Tim(f"TIM{n}", self.sched) for n in range(10)}
        self._rc_cc = rc_cc
        for name in pins.MOTOR_TIMERS:
            self.tim[name].setup_pwm(MOTOR_PWM_CC, MOTOR_PWM_PERIOD)
        self.gpio: dict[str, Gpio] = {f"GPIO{n}": Gpio(f"GPIO{n}", self.sched) for n in range(7)}
        self.tb_timers: dict[str, Tb] = {f"TB{n}": Tb(f"TB{n}", self.sched, self.eic, IRQ_CHANNELS[f"TB{n}"])
                                         for n in range(3)}
        # the clock tree's registers as the firmware's start-up leaves them (CMU_Init, PRCCU_Init
        # from the 8 MHz quartz); the scheduler counts cycles of this clock
        self.prccu: Prccu = Prccu()
        self.prccu.set_clock(mclk_hz)
        # the cycle the program says it is in, for the blocks' trace records (-1: none yet)
        self.cycle = -1
        self.i2c.cycle_of = self.current_cycle
        self.adc.cycle_of = self.current_cycle
        # the program in flash (None: the blocks alone, for a test or a tool driving them
        # directly); it starts at power-on, the first run_until, once the devices are attached
        # (its start-up may talk to them)
        self.firmware: Program | None = None
        self._powered = False

    def load(self, program: Program) -> None:
        """Put a program in the flash (before power-on)."""
        if self._powered:
            raise RuntimeError("Board.load: the board is already running")
        self.firmware = program

    def current_cycle(self) -> int:
        """The program's current cycle (the number it last set in `cycle`)."""
        return self.cycle

    # ---------------------------------------------------------------- attachment
    def attach_uart(self, name: str, device: Any) -> None:
        self.uart[name].attach(device)

    def attach_imu(self, device: Any) -> None:
        self.attach_uart(pins.IMU_UART, device)

    def attach_pc(self, device: Any) -> None:
        self.attach_uart(pins.PC_UART, device)

    def poll_uart(self, name: str) -> None:
        self.uart[name].poll()

    def attach_sonar(self, device: Any) -> None:
        self.i2c.attach(device)

    def attach_ir(self, device: Any) -> None:
        self.adc.attach(pins.IR_ADC_CHANNEL, device)

    def attach_current_sense(self, motor: int, device: Any) -> None:
        self.adc.attach(pins.ISENSE_ADC_CHANNELS[motor - 1], device)

    def attach_rc(self, channel: int, pin: Any) -> None:
        self.tim[pins.RC_TIMERS[channel - 1]].setup_pwm_input(self._rc_cc, pin)

    def attach_motor(self, motor: int, sink: Any) -> None:
        self.tim[pins.MOTOR_TIMERS[motor - 1]].sink = sink

    def attach_oc_alarm(self, motor: int, source: Any) -> None:
        """The TD310 alarm of board `motor` on its GPIO pin (pins.OC_PINS): a bus.PinSource
        (level(t)) or a callable t -> bool; None detaches it."""
        port, pin = pins.OC_PINS[motor - 1]
        self.gpio[port].attach(pin, source)

    def on_uart_byte(self, callback: Callable[[int, str, str, int], Any]) -> None:
        """callback(t, uart_name, direction "rx"|"tx", byte) for every byte of every UART.
        (Per-byte Python calls cost time: the UartLog holds the same bytes for free.)"""
        for u in self.uart.values():
            u.taps.append(callback)

    def on_uart_chunk(self, callback: Callable[[list[int], str, str, bytes], Any]) -> None:
        """callback(times, uart_name, "rx"|"tx", data): every UART's bytes in chunks (one per RX
        batch, one per TX write) with each byte's completion time: the cheap tap for captures."""
        for u in self.uart.values():
            u.chunk_taps.append(callback)

    @property
    def uart_log(self) -> dict[str, UartLog]:
        return {name: u.log for name, u in self.uart.items()}

    # ---------------------------------------------------------------- running
    def run_until(self, t: int) -> None:
        if not self._powered:
            self._powered = True
            fw = self.firmware
            if fw is not None:
                fw.start(self.sched.now)
        self.sched.run_until(t)

    @property
    def now(self) -> int:
        return self.sched.now

    def pwm_period_cycles(self, motor: int = 1) -> int:
        return self.tim[pins.MOTOR_TIMERS[motor - 1]].period_cycles

    def counters(self) -> dict[str, Any]:
        """The run's counters: ints, but cpu_load_pct (a float, 2 decimals)."""
        fw = self.firmware
        c: dict[str, Any] = dict(fw.counters()) if fw is not None else {}
        c["i2c_nacks"] = self.i2c.nacks
        c["i2c_timeouts"] = self.i2c.timeouts
        for name, u in self.uart.items():
            c[f"{name.lower()}_overruns"] = u.overruns
            c[f"{name.lower()}_frame_errors"] = u.frame_errors
        c["eic_max_nesting"] = self.eic.max_nesting
        c["eic_requests"] = self.eic.requests
        # CPU load: thread-level control time plus every ISR (latency included), over the run
        now = max(self.sched.now, 1)
        thread = fw.thread_cycles() if fw is not None else 0
        c["cpu_load_pct"] = round(100.0 * (thread + self.eic.isr_cycles_total) / now, 2)
        c["eic_preemptions"] = self.eic.preemptions
        c["events"] = self.sched.events_run
        return c
