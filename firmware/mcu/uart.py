"""UART: the STR73x asynchronous serial block (UART0..UART3), 8N1 as the firmware uses it.

Registers (73x_map.h UART_TypeDef, 16-bit, 4-byte stride): BR, TxBUFR, RxBUFR, CR, IER, SR,
TOR, TxRSTR, RxRSTR. Flags (73x_uart.h): SR bit 0 RxBufNotEmpty, 1 TxEmpty, 2 TxHalfEmpty,
3 ParityError, 4 FrameError, 5 OverrunError, 6 TimeOutNotEmpty, 7 TimeOutIdle, 8 RxHalfFull,
9 TxFull. CR: Mode 2:0 (0b001 = 8 data bits), StopBits 4:3, ParityOdd 5, LoopBack 6, Run 7,
RxEnable 8, FifoEnable 10. UART_Init (73x_uart.c) writes BR (MCLK x 10 / (16 x baud), rounded at
the tenth), then CR field by field; UART_Cmd sets Run; UART_ITConfig sets IER bits.

The bits act (write hooks and the byte paths read them):
- CR.Run clear: the UART neither receives (bytes on the line are dropped, counted in
  `rx_dropped`) nor may be written (a TxBUFR write is a McuFault); CR.RxEnable clear: received
  bytes are dropped (`rx_dropped`);
- CR.LoopBack: transmitted bytes come back to the UART's own receiver, not to the device;
- CR.Mode and CR.StopBits set the frame: 1 start bit, 7/8/9 data bits, the parity or wake-up bit
  of modes 0b011 / 0b101 / 0b111, 0.5/1/1.5/2 stop bits: the MCU's byte time is 16 BR cycles a
  bit. A receiver whose data and parity bits differ from the sender's frame (`device.frame`,
  "8N1" if the device does not say) takes every byte as a FrameError (the stop bits may differ:
  a receiver checks the first one only);
- IER: RxBufFull gates the RX ISR (masked: the bytes wait in the FIFO, a 17th is an overrun);
  FrameError / ParityError request an ISR for a damaged byte; TxHalfEmpty gates the TX refill
  ISR (masked: the firmware's own loop feeds the FIFO, no ISR time); TxEmpty requests an ISR
  when the last byte of the TX FIFO has left the shift register (SR.TxEmpty rises), or at once
  when it is enabled while the transmitter is already empty (the flag is a level: ST's UART
  interrupts while TxEmpty & IER.TxEmpty; the ISR writes more bytes or clears the enable), and
  `tx_empty_handler(t, entry, exit)` runs the firmware's part (a vectored EIC, a CPU's, keeps
  the request pending in IPRn for the CPU instead, as it does every request). The receive-timeout, RxHalfFull
  and TxFull interrupts are not modelled: setting them is a McuFault.

Timing:
- The baud generator divides the block clock by 16 x BR (STR7 UART: baud = f_clk / (16 BR));
  the block clock is MCLK here. A byte is 10 bit times at 8N1, so the MCU's own TX byte time is
  160 x BR cycles. At MCLK 32 MHz and 115200 baud BR = 17, the real rate is 117647 baud (+2.1 %)
  and a TX byte takes 2720 cycles = 85.0 us.
- RX bytes complete at the instants the sending device gives (bus.UartDevice.next_tx_time): the
  sender's pacing, e.g. 86.8 us a byte for an MTi-G at 115200. The receiver tolerates the
  sender/receiver rate mismatch up to 4.5 % (half a bit over the 10 bits of a frame, less the
  sampling uncertainty); beyond that every byte is a FrameError and is dropped.
- RX FIFO of 16 bytes (FifoEnable): the RX ISR drains it at its entry instant (EIC latency,
  nesting). A byte that arrives while 16 are still waiting sets OverrunError and is lost, and
  is counted.

Speed: incoming bytes are processed in a batch up to the scheduler's horizon (the next other
event), each with its exact timestamp, so no heap event is spent per byte; the firmware's RX
handler returns True when it has posted an event (e.g. a frame completed), which ends the batch.
The batch's bytes and times go into the UartLog when the batch ends (one extend each).
"""

from __future__ import annotations

from array import array
from collections import deque
from typing import Any, Callable, Final

from mypy_extensions import mypyc_attr

import numpy as np

from firmware.mcu.eic import Eic
from firmware.mcu.addresses import BASE
from firmware.mcu.registers import Field, McuFault, Register, RegisterFile, check_table, slot
from firmware.scheduler import Callback, Scheduler
from firmware.trace import Trace
from peripherals.bus import UartDevice
from quadbase.ports import ByteSource

# Final, one per line: compiled code then uses the value itself (a plain module global is a
# dict look-up at every use; six of them per one-byte TxBUFR write)
SR_RXNE: Final = 0x001
SR_TXE: Final = 0x002
SR_TXHE: Final = 0x004
SR_PE: Final = 0x008
SR_FE: Final = 0x010
SR_OE: Final = 0x020
SR_TONE: Final = 0x040
SR_TOI: Final = 0x080
SR_RXHF: Final = 0x100
SR_TXF: Final = 0x200

IER_MODELLED: Final = SR_RXNE | SR_TXE | SR_TXHE | SR_PE | SR_FE | SR_OE
CR_RUN: Final = 0x0080
CR_RXEN: Final = 0x0100
CR_LOOPBACK: Final = 0x0040
CR_FIFO: Final = 0x0400
MODE_8D, MODE_7D_P, MODE_9D, MODE_8D_W, MODE_8D_P = 0b001, 0b011, 0b100, 0b101, 0b111
# CR.Mode -> (data bits, extra bit: parity or wake-up, frame name for the sender/receiver check)
MODES: dict[int, tuple[int, int, str]] = {MODE_8D: (8, 0, "8N"), MODE_7D_P: (7, 1, "7P"), MODE_9D: (9, 0, "9N"),
                                          MODE_8D_W: (8, 1, "8W"), MODE_8D_P: (8, 1, "8P")}
STOP_SIXTEENTHS = (8, 16, 24, 32)   # CR.StopBits 0..3: 0.5, 1, 1.5, 2 stop bits, in 1/16 bit

REGISTERS: tuple[Register, ...] = check_table("UART", (
    Register("BR", 0x00, 16, 1, "rw", doc="baud rate divisor: baud = f_clk / (16 BR)"),
    Register("TxBUFR", 0x04, 16, 0, "w", doc="transmit buffer (TX FIFO input)"),
    Register("RxBUFR", 0x08, 16, 0, "r", doc="receive buffer (RX FIFO output)"),
    Register("CR", 0x0C, 16, 0, "rw", (
        Field("Mode", 0, 3), Field("StopBits", 3, 2), Field("ParityOdd", 5), Field("LoopBack", 6),
        Field("Run", 7), Field("RxEnable", 8), Field("FifoEnable", 10))),
    Register("IER", 0x10, 16, 0, "rw", doc="interrupt enables, same bit layout as SR"),
    Register("SR", 0x14, 16, SR_TXE | SR_TXHE, "r", doc="status flags (live)"),
    Register("TOR", 0x18, 16, 0, "rw", modelled=False, doc="receive timeout (not modelled)"),
    Register("TxRSTR", 0x1C, 16, 0, "w", doc="any write empties the TX FIFO"),
    Register("RxRSTR", 0x20, 16, 0, "w", doc="any write empties the RX FIFO"),
), 0x24)

# the registers' places in `slots` (a TxBUFR write reads CR and IER), resolved once from the table
_CR: Final = slot(REGISTERS, "CR")
_IER: Final = slot(REGISTERS, "IER")
# the CR.Mode values of MODES as a bit mask: a TxBUFR write checks its mode without a dict
_MODES_OK: Final = (1 << MODE_8D) | (1 << MODE_7D_P) | (1 << MODE_9D) | (1 << MODE_8D_W) | (1 << MODE_8D_P)

RX_TOLERANCE: Final = 0.045        # relative baud mismatch an 8N1 receiver survives (see docstring)
FIFO_DEPTH: Final = 16


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class _Loopback(ByteSource):
    """CR.LoopBack's internal line: what the UART sends, with its completion times, as the source
    its own receiver reads (a bus.UartDevice's rx / next_tx_time / pop_tx)."""

    __slots__ = ("times", "data")

    def __init__(self) -> None:
        self.times: deque[int] = deque()
        self.data: deque[int] = deque()

    def rx(self, t: int, byte: int) -> None:
        self.times.append(t)
        self.data.append(byte)

    def next_tx_time(self) -> int | None:
        return self.times[0] if self.times else None

    def next_tx_at(self) -> int:
        return self.times[0] if self.times else -1

    def pop_tx(self, t: int) -> int:
        self.times.popleft()
        return self.data.popleft()


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class _DeviceSource(ByteSource):
    """A bus.UartDevice that is no ByteSource, as one (its receiver calls the ByteSource)."""

    __slots__ = ("device",)

    def __init__(self, device: Any) -> None:
        self.device: Any = device

    def next_tx_at(self) -> int:
        t = self.device.next_tx_time()
        return -1 if t is None else t

    def pop_tx(self, t: int) -> int:
        b: int = self.device.pop_tx(t)
        return b


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class UartLog:
    """Every byte of one UART with its completion time: rx (into the MCU) and tx (out of it)."""

    __slots__ = ("name", "rx_t", "rx_bytes", "_tx_t", "_tx_bytes", "_tx_t_new", "_tx_b_new")

    def __init__(self, name: str) -> None:
        self.name: str = name
        self.rx_t: array[int] = array("q")
        self.rx_bytes: bytearray = bytearray()
        self._tx_t: array[int] = array("q")
        self._tx_bytes: bytearray = bytearray()
        # the bytes of one-byte writes (add_tx) not yet in tx_t and tx_bytes, which take them
        # in when read: a list append is native in compiled code, an array's or a bytearray's
        # is a method look-up and call, twice for each TxBUFR write of a binary
        self._tx_t_new: list[int] = []
        self._tx_b_new: list[int] = []

    def add_tx(self, t: int, b: int) -> None:
        """One byte sent, completing at t."""
        self._tx_t_new.append(t)
        self._tx_b_new.append(b)

    @property
    def tx_t(self) -> array[int]:
        """The completion times of the bytes sent."""
        self._take_new()
        return self._tx_t

    @property
    def tx_bytes(self) -> bytearray:
        """The bytes sent."""
        self._take_new()
        return self._tx_bytes

    def _take_new(self) -> None:
        if self._tx_t_new:
            self._tx_t.fromlist(self._tx_t_new)
            self._tx_bytes.extend(self._tx_b_new)
            self._tx_t_new = []
            self._tx_b_new = []


RxHandler = Callable[[int, int, int, int], bool]   # (t_byte, isr_entry, isr_exit, byte) -> posted?
RxQuiet = Callable[[], int]                         # see Uart.rx_quiet
RxBulk = Callable[[list[int], list[int]], None]     # see Uart.rx_bulk
ByteTap = Callable[[int, str, str, int], Any]       # (t, uart name, "rx"|"tx", byte)
ChunkTap = Callable[[list[int], str, str, bytes], Any]   # (times, uart name, "rx"|"tx", data)
TxEmptyHandler = Callable[[int, int, int], Any]          # (t_empty, isr_entry, isr_exit)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class RxParser:
    """A firmware's RX ISR body as a compiled class (Uart.rx_parser): rx_handler, rx_quiet and
    rx_bulk as methods, which the UART calls natively."""

    def rx(self, t: int, entry: int, exit_: int, b: int) -> bool:
        """rx_handler: one byte; True when it posted an event."""
        raise NotImplementedError

    def quiet(self) -> int:
        """rx_quiet: how many next bytes rx would only store (0: none)."""
        return 0

    def bulk(self, times: list[int], data: list[int]) -> None:
        """rx_bulk: those bytes at once."""


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class _CallableParser(RxParser):
    """rx_handler, rx_quiet and rx_bulk as an RxParser."""

    __slots__ = ("handler", "quiet_fn", "bulk_fn")

    def __init__(self, handler: RxHandler, quiet_fn: RxQuiet | None, bulk_fn: RxBulk | None) -> None:
        self.handler: RxHandler = handler
        self.quiet_fn: RxQuiet | None = quiet_fn
        self.bulk_fn: RxBulk | None = bulk_fn

    def rx(self, t: int, entry: int, exit_: int, b: int) -> bool:
        return self.handler(t, entry, exit_, b)

    def quiet(self) -> int:
        q = self.quiet_fn
        return q() if q is not None and self.bulk_fn is not None else 0

    def bulk(self, times: list[int], data: list[int]) -> None:
        f = self.bulk_fn
        if f is not None:
            f(times, data)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Uart:
    __slots__ = ("name", "index", "sched", "eic", "irq_channel", "mclk_hz", "regs", "log",
                 "device", "rx_handler", "rx_isr_cycles", "tx_isr_cycles", "taps", "trace",
                 "_rx_pending", "_armed_at", "tx_busy_until", "overruns", "frame_errors",
                 "rx_count", "tx_count", "_mismatch", "_last_rx", "nominal_baud", "chunk_taps",
                 "rx_quiet", "rx_bulk", "rx_parser", "_cb_parser", "keep_log", "_rx_cb", "_src", "rx_dropped", "_byte_cycles",
                 "_rx_format_ok", "_loop", "_polled", "tx_empty_handler", "tx_empty_irqs", "_txe_gen",
                 "_txe_cb")

    def __init__(self, name: str, index: int, sched: Scheduler, eic: Eic, irq_channel: int, mclk_hz: int,
                 trace: Trace | None = None, rx_isr_cycles: int = 60, tx_isr_cycles: int = 120) -> None:
        self.name: str = name
        self.index: int = index
        self.sched: Scheduler = sched
        self.eic: Eic = eic
        self.irq_channel: int = irq_channel
        self.mclk_hz: int = mclk_hz
        self.regs = RegisterFile(name, BASE[name], REGISTERS)
        self.regs.on_read["SR"] = self._read_sr
        self.regs.on_read["RxBUFR"] = self._read_rxbufr
        self.regs.on_write["TxBUFR"] = self._write_txbufr
        self.regs.on_write["RxRSTR"] = self._rx_reset
        self.regs.on_write["BR"] = self._write_br
        self.regs.on_write["CR"] = self._write_cr
        self.regs.on_write["IER"] = self._write_ier
        self.log: UartLog = UartLog(name)
        # False: the bytes and times not kept in `log` (a run that writes no capture); the
        # counters, the timing and the taps are the same
        self.keep_log: bool = True
        self.device: UartDevice | None = None
        # what the receiver reads, bound at attach: the device itself when it is a ByteSource
        # (called natively), else the device wrapped as one
        self._src: ByteSource | None = None
        self.rx_handler: RxHandler | None = None
        # optional, with rx_handler: rx_quiet() -> how many next bytes the handler would take with
        # no effect but storing them (e.g. the data of a message); rx_bulk(times, data) takes them
        self.rx_quiet: RxQuiet | None = None
        self.rx_bulk: RxBulk | None = None
        # or, taking the place of the three: the handler as a compiled class, called natively
        self.rx_parser: RxParser | None = None
        self._cb_parser: _CallableParser | None = None     # the three callables as one, see _parser
        self.rx_isr_cycles: int = rx_isr_cycles   # RX ISR body: read RxBUFR, feed the parser
        self.tx_isr_cycles: int = tx_isr_cycles   # TX half-empty ISR: refill 8 bytes
        self.taps: list[ByteTap] = []
        self.chunk_taps: list[ChunkTap] = []     # once per RX batch / TX write
        self.trace: Trace | None = trace
        self._rx_pending: deque[int] = deque()    # ISR entry instants of bytes still in the RX FIFO
        self._armed_at: int = -1                  # time of the armed RX event, -1: none
        self.tx_busy_until: int = 0
        self.overruns: int = 0
        self.frame_errors: int = 0
        self.rx_count: int = 0
        self.tx_count: int = 0
        self._mismatch: float = 0.0
        self._last_rx: int = 0
        self.nominal_baud: int = 115_200
        self.rx_dropped: int = 0                  # bytes on the line while Run or RxEnable is clear
        self._byte_cycles: int = 0                # the frame time, from BR and CR (_frame)
        self._rx_format_ok: bool = True           # the sender's data and parity bits are ours
        self._loop: _Loopback = _Loopback()       # CR.LoopBack: our TX bytes, back to our RX
        self._polled: deque[int] = deque()        # bytes in the RX FIFO that no ISR took (IER masked)
        self.tx_empty_handler: TxEmptyHandler | None = None
        self.tx_empty_irqs: int = 0               # TxEmpty interrupts requested
        self._txe_gen: int = 0                    # the TxEmpty event still valid (a later write supersedes)
        self._rx_cb: Callback = self._rx_event   # bound once (a deep copy rebinds it)
        self._txe_cb: Callback = self._tx_empty_event
        self._frame()

    # --- configuration: the firmware's driver, in ST's order ---
    def configure(self, baud: int, mode: int = MODE_8D, stop_bits: int = 1) -> None:
        """UART_Init for `baud` (BR as 73x_uart.c rounds it), the frame (default 8 data bits, no
        parity, 1 stop bit), receiver and FIFO on; UART_Cmd(ENABLE); UART_ITConfig for the RX,
        error and TX half-empty interrupts."""
        self.nominal_baud = baud
        regs = self.regs
        regs.write("BR", 1)                                   # UART_BR_MASK
        regs.write("CR", regs.values["CR"] & 0xFA80)          # UART_CR_MASK
        tenths = self.mclk_hz * 10 // (16 * baud)
        regs.write("BR", max(1, tenths // 10 + (1 if tenths % 10 >= 5 else 0)))
        regs.write("CR", (regs.values["CR"] & 0xFFF8) | mode)
        regs.write("CR", (regs.values["CR"] & 0xFFE7) | ({0.5: 0, 1: 1, 1.5: 2, 2: 3}[stop_bits] << 3))
        regs.write("CR", regs.values["CR"] | CR_RXEN)
        regs.write("CR", regs.values["CR"] | CR_FIFO)
        regs.write("CR", regs.values["CR"] | CR_RUN)          # UART_Cmd(ENABLE)
        regs.write("IER", regs.values["IER"] | SR_RXNE | SR_OE | SR_FE | SR_TXHE)

    def _write_br(self, v: int) -> int:
        if v == 0:
            raise McuFault(f"{self.name}.BR = 0: no baud rate (baud = f_clk / (16 BR))")
        self.regs.values["BR"] = v
        self._frame()
        return v

    def _write_cr(self, v: int) -> int:
        old = self.regs.values["CR"]
        self.regs.values["CR"] = v
        self._frame()
        if (old ^ v) & CR_LOOPBACK:
            self._bind_source()
        return v

    def _write_ier(self, v: int) -> int:
        if v & ~IER_MODELLED:
            raise McuFault(f"{self.name}.IER = 0x{v:03X}: the RxHalfFull, TxFull and timeout "
                           "interrupts are not modelled")
        if v & SR_TXE and not self.regs.values["IER"] & SR_TXE:
            self._arm_tx_empty(max(self.sched.now, self.tx_busy_until))   # a level already high: now
        return v

    def _arm_tx_empty(self, t: int) -> None:
        self._txe_gen += 1
        self.sched.at(t, self._txe_cb, self._txe_gen)

    def _tx_empty_event(self, t: int, gen: Any) -> None:
        if gen != self._txe_gen or not self.regs.values["IER"] & SR_TXE or t < self.tx_busy_until:
            return                      # superseded by a later write, or the enable cleared since
        self.tx_empty_irqs += 1
        slot = self.eic.irq(t, self.irq_channel, self.tx_isr_cycles)
        handler = self.tx_empty_handler
        if slot is not None and handler is not None:
            handler(t, slot[0], slot[1])

    def _frame(self) -> None:
        cr = self.regs.values["CR"]
        data, extra, fmt = MODES.get(cr & 0x7, (8, 0, "8N"))
        self._byte_cycles = self.regs.values["BR"] * (16 * (1 + data + extra) + STOP_SIXTEENTHS[(cr >> 3) & 3])
        sender = str(getattr(self.device, "frame", "8N1"))       # e.g. "8N1", "8E1", "7O1"
        sender_fmt = sender[:1] + ("N" if sender[1:2] == "N" else ("W" if sender[1:2] == "W" else "P"))
        self._rx_format_ok = sender_fmt == fmt and (cr & 0x7) in MODES
        self._check_mismatch()

    @property
    def baud(self) -> float:
        """The real baud rate from the divisor."""
        return self.mclk_hz / (16 * self.regs.values["BR"])

    @property
    def byte_cycles(self) -> int:
        """The MCU's own byte time: the frame's bits x 16 x BR cycles (160 BR at 8N1)."""
        return self._byte_cycles

    @property
    def line_byte_cycles(self) -> int:
        """10 bit times at the nominal line rate (what the sender paces: 86.8 us at 115200):
        the receiver dates a byte's start bit this long before its completion."""
        return round(10 * self.mclk_hz / self.nominal_baud)

    def attach(self, device: UartDevice | None) -> None:
        """Connect a bus.UartDevice (a model, a real link wrapped as one, a replayed capture)."""
        self.device = device
        self._frame()
        self._bind_source()

    def _bind_source(self) -> None:
        """The receiver listens to the device, or to our own TX in loop-back mode."""
        src: Any = self._loop if self.regs.values["CR"] & CR_LOOPBACK else self.device
        self._src = None if src is None else (src if isinstance(src, ByteSource) else _DeviceSource(src))
        self._armed_at = -1
        self.poll()

    def _check_mismatch(self) -> None:
        dev_baud = getattr(self.device, "baud", None)
        if self.regs.values["CR"] & CR_LOOPBACK:
            dev_baud = None
        self._mismatch = abs(dev_baud / self.baud - 1.0) if dev_baud else 0.0

    # --- receive ---
    def poll(self) -> None:
        """(Re)arm the RX event at the device's next byte. Call after an external source got
        new bytes (a live link)."""
        src = self._src
        if src is None:
            return
        nt = src.next_tx_at()
        if nt < 0:
            return
        if nt < self.sched.now:
            nt = self.sched.now        # a live source may report a time already past
        if self._armed_at >= 0 and self._armed_at <= nt:
            return
        self._armed_at = nt
        self.sched.at(nt, self._rx_cb)

    def _rx_event(self, t: int, _arg: Any = None) -> None:
        if self._armed_at != t:
            return                      # superseded by an earlier arm
        self._armed_at = -1
        src = self._src
        if src is None:
            return
        sched = self.sched
        horizon = sched.horizon()
        pending = self._rx_pending
        eic = self.eic
        ch = self.irq_channel
        cost = self.rx_isr_cycles
        handler = self._parser()
        tr = self.trace
        trace = tr if (tr is not None and tr.bytes) else None
        bad = self._mismatch > RX_TOLERANCE
        # the batch's bytes and times, into the log when the batch ends (one extend each: an
        # array append per byte is a method call); nothing reads the log during a batch
        ts: list[int] = []
        bs: list[int] = []
        taps = self.taps
        lat = eic.latency_cycles
        cr = self.regs.values["CR"]
        ier = self.regs.values["IER"]
        listening = (cr & (CR_RUN | CR_RXEN)) == (CR_RUN | CR_RXEN)
        rx_irq = bool(ier & SR_RXNE)
        err_irq = bool(ier & (SR_FE | SR_PE))
        bad = bad or not (self._rx_format_ok or cr & CR_LOOPBACK)
        quiet = not taps and trace is None      # a run of data bytes may go in one rx_bulk
        n = 0
        while True:
            b = src.pop_tx(t)
            ts.append(t)
            bs.append(b)
            n += 1
            if taps:
                for tap in taps:
                    tap(t, self.name, "rx", b)
            if trace is not None:
                trace.add(t, "uart_rx", -1, (self.index << 8) | b)
            posted = False
            if not listening:
                self.rx_dropped += 1
            elif bad:
                self.frame_errors += 1
                if err_irq:
                    eic.irq(t, ch, cost)
            elif rx_irq and not pending and eic.idle_at(t, ch):
                # fast path: the CPU is at thread level and the FIFO empty: the ISR enters after
                # the EIC latency, no nesting, no overrun possible
                exit_ = eic.book_idle(t, ch, cost)
                entry = exit_ - cost
                self._last_rx = b
                if handler is not None:
                    posted = handler.rx(t, entry, exit_, b)
                    if quiet and not posted:
                        q = handler.quiet()
                        if q:
                            # a run of bytes the handler only stores: same timing, same ISR
                            # bookings, one call (the data of an MTData frame)
                            k0 = len(ts)
                            while q:
                                nq = src.next_tx_at()
                                if nq < 0 or nq >= horizon or nq < exit_:
                                    break
                                t = nq
                                b = src.pop_tx(t)
                                ts.append(t)
                                bs.append(b)
                                n += 1
                                exit_ = t + lat + cost
                                q -= 1
                            if len(ts) > k0:
                                qt = ts[k0:]
                                eic.book_idle_run(qt, ch, cost)
                                self._last_rx = b
                                handler.bulk(qt, bs[k0:])
            else:
                while pending and pending[0] <= t:
                    pending.popleft()
                if len(pending) >= FIFO_DEPTH:
                    self.overruns += 1
                else:
                    slot = eic.irq(t, ch, cost) if rx_irq else None
                    if slot is None:
                        pending.append(1 << 62)       # masked: stays in the FIFO until read
                        self._polled.append(b)
                    else:
                        if slot[0] > t:
                            pending.append(slot[0])
                        self._last_rx = b
                        if handler is not None:
                            posted = handler.rx(t, slot[0], slot[1], b)
            nt = src.next_tx_at()
            if nt < 0:
                self.rx_count += n
                self._rx_batch_end(ts, bs)
                return
            if posted:
                horizon = sched.horizon()
            if nt >= horizon or nt < t:
                break
            t = nt
        self.rx_count += n
        self._rx_batch_end(ts, bs)
        if nt < sched.now:
            nt = sched.now
        self._armed_at = nt
        sched.at(nt, self._rx_cb)

    def _parser(self) -> RxParser | None:
        """The RX handler: rx_parser, or rx_handler with rx_quiet and rx_bulk as one (made again
        only when one of them was replaced)."""
        p = self.rx_parser
        if p is not None:
            return p
        h = self.rx_handler
        if h is None:
            return None
        cp = self._cb_parser
        if cp is None or cp.handler is not h or cp.quiet_fn is not self.rx_quiet or cp.bulk_fn is not self.rx_bulk:
            cp = _CallableParser(h, self.rx_quiet, self.rx_bulk)
            self._cb_parser = cp
        return cp

    def _read_rxbufr(self, _v: int) -> int:
        """A read of RxBUFR: the oldest byte no ISR has taken (a polling firmware), else the last."""
        if self._polled:
            self._rx_pending.remove(1 << 62)
            self._last_rx = self._polled.popleft()
        return self._last_rx

    def _rx_batch_end(self, ts: list[int], bs: list[int]) -> None:
        """A batch's bytes and times into the log (unless not kept) and to the chunk taps."""
        if self.keep_log:
            log = self.log
            log.rx_t.fromlist(ts)
            log.rx_bytes.extend(bs)
        if self.chunk_taps:
            data = bytes(bs)
            for tap in self.chunk_taps:
                tap(list(ts), self.name, "rx", data)

    def _read_sr(self, _stored: int) -> int:
        now = self.sched.now
        sr = 0
        waiting = sum(1 for e in self._rx_pending if e > now)
        if waiting:
            sr |= SR_RXNE
        if waiting >= FIFO_DEPTH // 2:
            sr |= SR_RXHF
        if self.overruns:
            sr |= SR_OE
        if self.frame_errors:
            sr |= SR_FE
        return sr | self.tx_flags(now)

    def tx_flags(self, now: int) -> int:
        """SR's transmit flags at `now` (TxEmpty, TxHalfEmpty, TxFull), from the byte times."""
        left = self.tx_busy_until - now
        if left <= 0:
            return SR_TXE | SR_TXHE
        sr = SR_TXHE if left <= 8 * self._byte_cycles else 0
        if left > FIFO_DEPTH * self._byte_cycles:
            sr |= SR_TXF
        return sr

    def _rx_reset(self, v: int) -> int:
        self._rx_pending.clear()
        self._polled.clear()
        return v

    # --- transmit ---
    def _write_txbufr(self, v: int) -> int:
        self.write_byte(self.sched.now, v & 0xFF)
        return v

    def _tx_cr(self) -> int:
        """CR, checked for a transmission (Run set, a mode of 73x_uart.h)."""
        cr = self.regs.slots[_CR]
        if not cr & CR_RUN:
            raise McuFault(f"{self.name}: TxBUFR written while CR.Run is clear (UART_Cmd(ENABLE) first)")
        if not _MODES_OK >> (cr & 0x7) & 1:
            raise McuFault(f"{self.name}: TxBUFR written with CR.Mode = 0b{cr & 0x7:03b}, not a mode of 73x_uart.h")
        return cr

    def write_byte(self, t: int, b: int) -> int:
        """write() of the one byte `b` (a CPU's TxBUFR write: 15k a simulated second in the
        binary mode), without a bytes object or the loops over it."""
        cr = self._tx_cr()
        bc = self._byte_cycles
        tk = (t if t > self.tx_busy_until else self.tx_busy_until) + bc
        log = self.log
        dev: Any = self._loop if cr & CR_LOOPBACK else self.device
        if self.chunk_taps:
            for ctap in self.chunk_taps:
                ctap([tk], self.name, "tx", bytes([b]))
        if dev is not None:
            dev.rx(tk, b)
        for tap in self.taps:
            tap(tk, self.name, "tx", b)
        tr = self.trace
        if tr is not None and tr.bytes:
            tr.add(tk, "uart_tx", -1, (self.index << 8) | b)
        if self.keep_log:
            log.add_tx(tk, b)
        self._queued(1, tk, dev is not None)
        return tk

    def _queued(self, n: int, tk: int, attached: bool) -> None:
        """The end of a write of n bytes whose last completes at tk: the count, the line busy
        until then, the TX-empty ISR armed if enabled, and the device's reply looked for."""
        self.tx_count += n
        self.tx_busy_until = tk
        if self.regs.slots[_IER] & SR_TXE:
            self._arm_tx_empty(tk)
        if attached:
            self.poll()

    def tx_observed(self) -> bool:
        """Whether what this UART sends can be seen: kept in its log, received by a device (or
        its own receiver, CR.LoopBack), tapped, or traced byte by byte. When not, only the
        number of bytes written matters (the line time, the TX ISRs)."""
        if self.keep_log or self.device is not None or self.taps or self.chunk_taps:
            return True
        tr = self.trace
        return bool(self.regs.values["CR"] & CR_LOOPBACK) or (tr is not None and tr.bytes)

    def write(self, t: int, data: bytes) -> int:
        """Queue `data` for transmission from t (the TX ISR keeps the 16-byte FIFO fed, one ISR
        per 8 bytes). Bytes leave back to back at the MCU's byte time. Returns the completion
        time of the last byte. Each byte reaches the attached device (bus.UartDevice.rx) with
        its own completion time, which may lie up to a frame ahead of now."""
        if not data:
            return max(t, self.tx_busy_until)
        if len(data) == 1:
            return self.write_byte(t, data[0])
        cr = self._tx_cr()
        bc = self._byte_cycles
        start = t if t > self.tx_busy_until else self.tx_busy_until
        log = self.log
        dev: Any = self.device
        if cr & CR_LOOPBACK:
            dev = self._loop          # the line goes back to our receiver, not to the device
        taps = self.taps
        tr = self.trace
        trace = tr if (tr is not None and tr.bytes) else None
        n = len(data)
        tk = start + n * bc
        # the n completion times start + bc, ..., tk as int64 in one call (array.extend(range)
        # converts item by item)
        if self.keep_log:
            log.tx_t.frombytes(np.arange(start + bc, tk + 1, bc, dtype=np.int64).tobytes())
        if self.chunk_taps:
            times = list(range(start + bc, tk + 1, bc))
            for ctap in self.chunk_taps:
                ctap(times, self.name, "tx", bytes(data))
        # the TX half-empty ISR refills the FIFO every 8 bytes: CPU time taken from the thread
        if n > 8 and self.regs.values["IER"] & SR_TXHE:
            # at the completion of bytes 8, 16, ... (not the last): one train entry
            self.eic.account_train(start + 8 * bc, 8 * bc, (n - 1) // 8, self.tx_isr_cycles)
        if dev is not None or taps or trace is not None:
            for k, b in enumerate(data):
                tb = start + (k + 1) * bc
                if dev is not None:
                    dev.rx(tb, b)
                for tap in taps:
                    tap(tb, self.name, "tx", b)
                if trace is not None:
                    trace.add(tb, "uart_tx", -1, (self.index << 8) | b)
        if self.keep_log:
            log.tx_bytes.extend(data)
        self._queued(n, tk, dev is not None)
        return tk
