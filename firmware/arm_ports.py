"""What a real binary needs of the on-chip blocks beyond the task model's use of them: the
register-level behaviour the firmware in firmware/arm/ drives, as ports onto the one model of
each block (firmware/mcu/): the ports hold no second copy of a block's state where the block
has it (UART byte timing and devices, ADC conversions, PBR and results, TIM captures and PWM
output, TB0's counter, GPIO levels), and add what the CPU needs that the block does not give:

- EIC: the vectoring is the block's (IVR read, CIPR/CICR stack, IPR end of interrupt); the port
  turns the blocks' interrupt lines into its requests (a level still high at the end of its
  interrupt requests again) and measures latency and ISR time per channel;
- UART: the 16-byte RX FIFO behind RxBUFR, SR.RxBufNotEmpty, interrupt lines from SR & IER,
  including the TX half-empty and empty flags at the instants the byte times give;
- I2C: ST's master event sequence (EV5 SB, EV6 ENDAD, EV8/EV7 BTF, AF) over the bus.I2cDevice
  on the bus, with f_SCL = MCLK / (2 CC + 7) (73x_i2c.c);
- ADC: the line (PBR & the firmware's IMR) at the end of the chain the block converts;
- TIM PWM: ST's OCAR = pulse - 4, OCBR = period - 4 (73x_tim.c) onto the model's pulse/period;
- TB0: its end-of-count line (the block books no task-model ISR);
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING, Any, Callable, Final

from firmware.mcu import adc as adc_block, eic as eic_block, i2c as i2c_block, tb as tb_block, tim as tim_block
from firmware.mcu import uart as uart_block
from firmware.mcu.addresses import APB, BLOCKS
from firmware.mcu.registers import RegisterFile, slot

if TYPE_CHECKING:
    from firmware.str730_board import Board
    from firmware.mcu.adc import Adc
    from firmware.mcu.eic import Eic
    from firmware.mcu.i2c import I2c
    from firmware.mcu.tb import Tb
    from firmware.mcu.tim import Tim
    from firmware.mcu.uart import Uart
    from firmware.scheduler import Scheduler

# 73x_map.h (firmware/mcu/addresses.py): every APB block's offset from APB, PRCCU and CFG
ST_APB_BLOCKS: dict[str, int] = {name: base - APB for name, (base, _span, _t) in BLOCKS.items() if base >= APB}
PRCCU_BASE: Final = BLOCKS["PRCCU"][0]
CFG_BASE: Final = BLOCKS["CFG"][0]

# the registers' places in their blocks' `slots` (firmware/mcu/registers.py `slot`): the ports
# read them at every access and line check, an index instead of a look-up by name
_EIC_CICR: Final = slot(eic_block.REGISTERS, "CICR")
_EIC_CIPR: Final = slot(eic_block.REGISTERS, "CIPR")
_EIC_IPR0: Final = slot(eic_block.REGISTERS, "IPR0")
_EIC_IPR1: Final = slot(eic_block.REGISTERS, "IPR1")
_UART_CR: Final = slot(uart_block.REGISTERS, "CR")
_UART_IER: Final = slot(uart_block.REGISTERS, "IER")
_I2C_CCR: Final = slot(i2c_block.REGISTERS, "CCR")
_I2C_ECCR: Final = slot(i2c_block.REGISTERS, "ECCR")
_I2C_CR: Final = slot(i2c_block.REGISTERS, "CR")
_ADC_CLR2: Final = slot(adc_block.REGISTERS, "CLR2")
_ADC_PBR: Final = slot(adc_block.REGISTERS, "PBR")
_TIM_CR1: Final = slot(tim_block.REGISTERS, "CR1")
_TB_MR: Final = slot(tb_block.REGISTERS, "MR")
_TB_SR: Final = slot(tb_block.REGISTERS, "SR")


class LineSource:
    """A block's port with an interrupt line to the EIC: its level is line() (a native call from
    the EIC port, which asks a line at every update and at each end of interrupt)."""

    def line(self) -> bool:
        raise NotImplementedError


class CpuSide:
    """What the EIC port asks of the CPU it serves: the instant it dates requests and ISRs with,
    and waking it when a request comes. This one is a CPU at time 0 that needs no waking (a port
    tested alone); ArmMachine's is its CPU (a native call, as line())."""

    def now(self) -> int:
        return 0

    def wake(self) -> None:
        return None


class EicPort:
    """The CPU's side of the EIC block (firmware/mcu/eic.py, ST's vector scheme at register
    level: IVR read, CIPR/CICR stack, IPR end of interrupt). The port adds the blocks'
    interrupt *lines*: a line that is high sets its channel's IPR bit (Eic.request), and one
    still high at the end of its interrupt sets it again (a level request). It also measures,
    per channel, the latency (line high to the IVR read) and the ISR time (IVR read to its end of
    interrupt), from which the task model's assumed costs are calibrated."""

    def __init__(self, eic: Eic, cpu: CpuSide | None = None) -> None:
        self.eic = eic
        self.regs: RegisterFile = eic.regs
        self.lines: dict[int, LineSource] = {}
        # the lines again, by IPR register (channels 0..31, 32..63), in the order of `lines`:
        # their channels and their sources
        self._line_ch: list[list[int]] = [[], []]
        self._line_src: list[list[LineSource]] = [[], []]
        self.cpu: CpuSide = cpu if cpu is not None else CpuSide()
        self.entries = 0
        self.max_depth = 0
        self.raised_at: list[int] = [-1] * 64             # the instant each channel's line rose, -1: none pending
        self._entered: list[tuple[int, int]] = []           # (channel, IVR read instant) of the levels in service
        self.latency: dict[int, list[int]] = {}
        self.isr: dict[int, list[int]] = {}
        v = self.regs
        self._ivr_model = v.on_read["IVR"]
        self._ipr_model = (v.on_write["IPR0"], v.on_write["IPR1"])
        v.on_read["IVR"] = self._read_ivr
        v.on_write["IPR0"] = lambda x: self._ipr(x, 0)
        v.on_write["IPR1"] = lambda x: self._ipr(x, 32)

    def connect(self, ch: int, src: LineSource) -> None:
        """A block's interrupt line onto channel ch (one source a channel)."""
        self.lines[ch] = src
        self._line_ch = [[c for c in self.lines if c >> 5 == k] for k in (0, 1)]
        self._line_src = [[s for c, s in self.lines.items() if c >> 5 == k] for k in (0, 1)]

    @property
    def pending(self) -> int:
        v = self.regs.slots
        return v[_EIC_IPR0] | v[_EIC_IPR1] << 32

    def update(self, ch: int, src: LineSource) -> None:
        """A block's line may have risen: if it is high, it requests its channel (a request
        stays pending until the ISR ends it by writing its IPR bit). Only that line is asked:
        every change that can raise a line (a byte in the RX FIFO, a TX flag's instant, an
        IER, CR or IMR write, a conversion chain's or a count's end) calls this for its own
        line, and a line that rises while its channel is pending is asked again at the end of
        its interrupt (_ipr)."""
        if not self.regs.slots[_EIC_IPR0 if ch < 32 else _EIC_IPR1] >> (ch & 31) & 1 and src.line():
            self.eic.request(ch)
            self.raised_at[ch] = self.cpu.now()
            self.cpu.wake()

    def request(self) -> int:
        """0 when the EIC drives the CPU's IRQ line (an enabled pending channel above CIPR), -1 not."""
        return 0 if self.eic.irq_line() else -1

    def _read_ivr(self, stored: int) -> int:
        v = self.regs.slots
        cipr = v[_EIC_CIPR]
        out = self._ivr_model(stored)
        if v[_EIC_CIPR] != cipr:      # the read took a channel (CIPR rises to its priority): a level begins
            ch = v[_EIC_CICR]
            t = self.cpu.now()
            self._entered.append((ch, t))
            self.entries += 1
            self.max_depth = max(self.max_depth, len(self._entered))
            r = self.raised_at[ch]
            if r >= 0:
                self.raised_at[ch] = -1
                lat = self.latency.get(ch)
                if lat is None:
                    lat = self.latency[ch] = []
                lat.append(t - r)
        return out

    def _ipr(self, remaining: int, first: int) -> int:
        cur = self.regs.slots[_EIC_CICR]
        out = self._ipr_model[first // 32](remaining)
        if self._entered and self._entered[-1][0] == cur and first <= cur < first + 32 and not out >> (cur - first) & 1:
            _ch, t0 = self._entered.pop()
            times = self.isr.get(cur)
            if times is None:
                times = self.isr[cur] = []
            times.append(self.cpu.now() - t0)
        chs = self._line_ch[first >> 5]
        srcs = self._line_src[first >> 5]
        for k in range(len(chs)):                          # a line still high requests again
            ch = chs[k]
            if not out >> (ch - first) & 1 and srcs[k].line():
                out |= 1 << (ch - first)
                self.raised_at[ch] = self.cpu.now()
        return out


class UartPort(LineSource):
    """UART RX FIFO, status and interrupt line over firmware/mcu/uart.py's byte timing."""

    def __init__(self, uart: Uart, sched: Scheduler, eic: EicPort) -> None:
        self.u = uart
        self.sched = sched
        self.eic = eic
        self.fifo: deque[tuple[int, int]] = deque()    # (completion time, byte)
        self.last_t = -1                              # completion time of the byte read last
        self.overruns = 0
        self._sr_model = uart.regs.on_read["SR"]
        uart.regs.on_read["SR"] = self._read_sr
        uart.regs.on_read["RxBUFR"] = self._read_rx
        uart.regs.on_write["TxBUFR"] = self._tx        # the block's own write (write_byte), then the flag watch
        uart.regs.on_write["IER"] = self._ier
        uart.regs.on_write["RxRSTR"] = self._rx_reset
        uart.rx_handler = self._rx_byte
        uart.rx_quiet = None
        uart.rx_bulk = None
        self._watch_gen = 0
        self._due = -1                                # the instant the TX flag check is due
        self._posted_at = -1                          # that of the check event pending, -1: none
        self._check_cb: Callable[[int, Any], None] = self._check     # bound once
        eic.connect(uart.irq_channel, self)

    def _rx_byte(self, t: int, _entry: int, _exit: int, b: int) -> bool:
        cr = self.u.regs.slots[_UART_CR]
        if not cr & 0x100 or not cr & 0x80:       # RxEnable and Run
            return False
        if len(self.fifo) >= 16:
            self.overruns += 1
            self.u.overruns += 1
        else:
            self.fifo.append((t, b))
        self.eic.update(self.u.irq_channel, self)
        return True          # the CPU must see this byte before the next one: end the batch

    def _read_sr(self, v: int) -> int:
        sr = self._sr_model(v) & ~0x0121            # RxBufNotEmpty, RxHalfFull, OverrunError: ours
        if self.fifo:
            sr |= 0x001
        if len(self.fifo) >= 8:
            sr |= 0x100
        if self.overruns:
            sr |= 0x020
        return sr

    def _read_rx(self, _v: int) -> int:
        if not self.fifo:
            return 0
        self.last_t, b = self.fifo.popleft()
        return b

    def _rx_reset(self, v: int) -> int:
        self.fifo.clear()
        return v

    def line(self) -> bool:
        """SR & IER (the bits _read_sr gives), the FIFO's bits first: the block's own SR is
        computed only when IER enables one of its flags (the line is asked at every EIC update)."""
        ier = self.u.regs.slots[_UART_IER] & 0x3FF
        n = len(self.fifo)
        if (ier & 0x001 and n) or (ier & 0x100 and n >= 8) or (ier & 0x020 and self.overruns):
            return True
        own = ier & ~0x0121
        if not own:
            return False
        if not own & ~0x0206:                      # transmit flags only (the TX interrupts)
            return bool(self.u.tx_flags(self.sched.now) & own)
        return bool(self._sr_model(0) & own)

    def _tx(self, v: int) -> int:
        self.u.write_byte(self.sched.now, v & 0xFF)
        self._watch()
        return v

    def _ier(self, v: int) -> int:
        self.u.regs.slots[_UART_IER] = v
        self._watch()
        self.eic.update(self.u.irq_channel, self)
        return v

    def _watch(self) -> None:
        """Keep a check due at the instant a TX flag the firmware waits for (IER) comes up. One
        event stands for a whole burst of TxBUFR writes: each write only moves the due instant
        (_due) later, and the event, when it comes, posts itself again at _due if that is still
        ahead; a due instant moved earlier (an IER change) posts afresh and the older event is
        dropped."""
        ier = self.u.regs.slots[_UART_IER]
        busy = self.u.tx_busy_until
        now = self.sched.now
        t = -1
        if ier & 0x004:                               # TxHalfEmpty: 8 bytes or fewer left
            t = busy - 8 * self.u.byte_cycles
        if ier & 0x002 and (t < 0 or busy < t):       # TxEmpty
            t = busy
        if t < 0:
            return
        due = t if t > now else now
        self._due = due
        if self._posted_at < 0 or self._posted_at > due:
            self._watch_gen += 1
            self._posted_at = due
            self.sched.at(due, self._check_cb, self._watch_gen)

    def _check(self, t: int, gen: int) -> None:
        if gen != self._watch_gen:
            return
        if self._due > t:                             # the burst went on: wait for its end
            self._posted_at = self._due
            self.sched.at(self._due, self._check_cb, gen)
            return
        self._posted_at = -1
        self.eic.update(self.u.irq_channel, self)


class I2cPort(LineSource):
    """ST's I2C master events over the bus devices of firmware/mcu/i2c.py's block."""

    # SR1 (73x_i2c.h)
    SB = 0x01
    BTF = 0x08
    BUSY = 0x10
    TRA = 0x20
    EVF = 0x80
    MSL = 0x02
    # SR2
    AF = 0x10
    ENDAD = 0x20

    def __init__(self, i2c: I2c, sched: Scheduler, eic: EicPort, mclk_hz: int) -> None:
        self.i2c = i2c
        self.sched = sched
        self.eic = eic
        self.sr1 = 0
        self.sr2 = 0
        self.dr = 0
        self.dev: Any = None
        self.reading = False
        self.t_free = 0               # the bus is free (STOP done) from then
        self.stop_pending = False
        self.last_acked = False
        self.t_last_write = -1        # completion of the last data byte written (an SRF08 command)
        self.writes: list[int] = []   # those instants, one per write transaction, newest last
        r = i2c.regs
        r.on_read["SR1"] = lambda _v: self.sr1
        r.on_read["SR2"] = self._read_sr2
        r.on_write["CR"] = self._write_cr
        r.on_write["DR"] = self._write_dr
        r.on_read["DR"] = self._read_dr
        eic.connect(i2c.irq_channel, self)

    @property
    def period(self) -> int:
        r = self.i2c.regs.slots
        cc = (r[_I2C_CCR] & 0x7F) | (r[_I2C_ECCR] & 0x1F) << 7
        return 2 * cc + 7

    def line(self) -> bool:
        return bool(self.i2c.regs.slots[_I2C_CR] & 0x01) and bool(self.sr1 & self.EVF)

    def _flags(self) -> None:
        ev = self.sr1 & (self.SB | self.BTF) or self.sr2 & (self.AF | self.ENDAD)
        self.sr1 = (self.sr1 | self.EVF) if ev else (self.sr1 & ~self.EVF)
        self.eic.update(self.i2c.irq_channel, self)

    def _read_sr2(self, _v: int) -> int:
        v = self.sr2
        self.sr2 &= ~self.AF                 # AF is cleared by reading SR2
        self._flags()
        return v

    def _write_cr(self, v: int) -> int:
        if self.sr2 & self.ENDAD:                          # EV6 cleared by a CR write
            self.sr2 &= ~self.ENDAD
            if self.reading:
                self._after(9 * self.period, self._recv)
        if v & 0x0A:
            self.sr1 &= ~self.BTF                          # a STOP or a repeated START ends EV8/EV7
        if v & 0x02 and not self.stop_pending:           # STOP
            self.stop_pending = True
            self._after(self.period, self._stopped)
        if v & 0x08 and v & 0x20:                         # START (with PE)
            t0 = max(self.sched.now, self.t_free if self.stop_pending else 0)
            self.sched.at(t0 + self.period, self._started)
        self._flags()
        return v & ~0x0A                                  # START and STOP are not kept as set

    def _after(self, d: int, fn: Callable[[int, Any], None]) -> None:
        self.sched.at(self.sched.now + d, fn)

    def _started(self, t: int, _a: Any = None) -> None:
        self.reading = False
        self.sr1 = self.SB | self.BUSY | self.MSL
        self.i2c.busy = True
        for dev in self.i2c.devices.values():
            dev.i2c_start(t)
        self._flags()

    def _stopped(self, t: int, _a: Any = None) -> None:
        self.stop_pending = False
        if not self.reading and self.t_last_write >= 0:
            self.writes = self.writes[-3:] + [self.t_last_write]
            self.t_last_write = -1
        if self.dev is not None:
            self.dev.i2c_stop(t)
        self.dev = None
        self.sr1 = 0
        self.i2c.busy = False
        self.t_free = t
        self._flags()

    def _write_dr(self, v: int) -> int:
        if self.sr1 & self.SB:                             # EV5: the address byte
            self.sr1 &= ~self.SB
            self.dev = self.i2c.devices.get((v >> 1) & 0x7F)
            self.reading = bool(v & 1)
            self._after(9 * self.period, lambda t, _a: self._addressed(t, v))
        else:                                               # EV8: a data byte
            self.sr1 &= ~self.BTF
            self._after(9 * self.period, lambda t, _a: self._sent(t, v))
        self._flags()
        return v

    def _addressed(self, t: int, v: int) -> None:
        dev = self.dev
        if dev is None or not dev.i2c_address(t, v):
            self.i2c.nacks += 1
            self.sr2 |= self.AF
        else:
            self.sr2 |= self.ENDAD
            self.sr1 = (self.sr1 | self.BUSY | self.MSL) | (0 if self.reading else self.TRA)
        self._flags()

    def _sent(self, t: int, v: int) -> None:
        if self.dev is None or not self.dev.i2c_write(t, v):
            self.i2c.nacks += 1
            self.sr2 |= self.AF
        else:
            self.sr1 |= self.BTF | self.TRA
            self.t_last_write = t
        self._flags()

    def _recv(self, t: int, _a: Any = None) -> None:
        ack = bool(self.i2c.regs.slots[_I2C_CR] & 0x04)
        self.dr = self.dev.i2c_read(t, ack) & 0xFF if self.dev is not None else 0xFF
        self.last_acked = ack
        self.sr1 = (self.sr1 | self.BTF) & ~self.TRA
        self._flags()

    def _read_dr(self, _v: int) -> int:
        v = self.dr
        if self.sr1 & self.BTF:                               # EV7 cleared by reading DR
            self.sr1 &= ~self.BTF
            if self.last_acked and not self.stop_pending:
                self._after(9 * self.period, self._recv)
            self._flags()
        return v


class AdcPort(LineSource):
    """The ADC's interrupt line for the CPU: the block (firmware/mcu/adc.py) converts as CLR0,
    CLR2 and CLR4 tell it and sets PBR; the firmware's IMR is kept here and the block's own IMR
    left clear, so the block books no task-model ISR (which would clear PBR at its return);
    the line is PBR & IMR, looked at when the chain the firmware started ends."""

    def __init__(self, adc: Adc, eic: EicPort) -> None:
        self.adc = adc
        self.eic = eic
        self.imr = adc.regs.values["IMR"]
        adc.regs.values["IMR"] = 0
        r = adc.regs
        self._clr0_model = r.on_write.get("CLR0")
        r.on_write["CLR0"] = self._clr0
        r.on_write["IMR"] = self._imr
        r.on_read["IMR"] = lambda _v: self.imr
        eic.connect(adc.irq_channel, self)

    def _imr(self, v: int) -> int:
        self.imr = v
        self.eic.update(self.adc.irq_channel, self)
        return 0                          # the block's own IMR: no ISR booked by the block

    def _clr0(self, v: int) -> int:
        was = self.adc.busy
        out = self._clr0_model(v) if self._clr0_model is not None else v
        if self.adc.busy and not was:
            n = ((self.adc.regs.slots[_ADC_CLR2] >> 6) & 0xF) + 1
            sched = self.adc.sched
            sched.at(sched.now + n * self.adc.conv_cycles + 1, self._look)   # just after the chain's end
        return out

    def _look(self, _t: int, _a: Any = None) -> None:
        self.eic.update(self.adc.irq_channel, self)

    def line(self) -> bool:
        return bool(self.adc.regs.slots[_ADC_PBR] & self.imr & 0xF)


class PwmPort:
    """ST's PWM registers (OCAR = pulse - 4, OCBR = period - 4) onto the model's pulse/period;
    an output compare disabled (CR1.OCAE cleared) gives code 0."""

    def __init__(self, tim: Tim) -> None:
        self.t = tim
        r = tim.regs
        r.on_write["OCBR"] = lambda v: (v + 4 - 1) & 0xFFFF
        r.on_write["OCAR"] = self._ocar

    def _ocar(self, v: int) -> int:
        code = v + 4 if self.t.regs.slots[_TIM_CR1] & 0x0040 else 0
        self.t.pwm_write(self.t.sched.now, code)
        return code


class TimeBasePort(LineSource):
    """TB0 (firmware/mcu/tb.py) without a task-model ISR: each end of count raises the line,
    SR.EC & MR.ECM (73x_tb.h), for the CPU to take."""

    def __init__(self, tb: Tb, eic: EicPort) -> None:
        self.tb = tb
        self.eic = eic
        tb.on_end_of_count = self._end
        self._sr: Callable[[int], int] = tb.regs.on_read["SR"]     # the block's SR (EC from the count)
        self._mr_model: Callable[[int], int] = tb.regs.on_write["MR"]
        tb.regs.on_write["MR"] = self._mr
        eic.connect(tb.irq_channel, self)

    def _end(self, _t: int) -> None:
        self.eic.update(self.tb.irq_channel, self)

    def _mr(self, v: int) -> int:
        """MR through the block's own write, then the line asked: ECM set while EC is already
        up raises the request at once, as the level-sensitive EIC input sees it."""
        out = self._mr_model(v)
        self.tb.regs.slots[_TB_MR] = out
        self.eic.update(self.tb.irq_channel, self)
        return out

    def line(self) -> bool:
        v = self.tb.regs.slots
        return bool(v[_TB_MR] & 1) and bool(self._sr(v[_TB_SR]) & 1)


def block_table(board: Board) -> dict[str, RegisterFile]:
    """The board's block models that sit on the APB, by ST's names."""
    out: dict[str, RegisterFile] = {"EIC": board.eic.regs, "ADC": board.adc.regs, "I2C0": board.i2c.regs}
    for name, u in board.uart.items():
        out[name] = u.regs
    for name, tm in board.tim.items():
        out[name] = tm.regs
    for name, g in board.gpio.items():
        out[name] = g.regs
    return out
