"""How devices meet the MCU: the four kinds of interface, on integer time.

This file is the contract between peripherals/ (the devices) and firmware/ (the STR730 blocks
that drive them). Every `t` is an int count of MCLK cycles (quadbase/timebase.py). The MCU side
calls these methods in non-decreasing `t`; a device may catch up lazily to `t` on each call and
must never look at the wall clock. Randomness (sensor noise) comes from a numpy Generator the
device is given at construction, so the same seed gives the same bytes.

Extending this file is fine; changing a signature breaks both sides, so don't.
"""

from __future__ import annotations

from typing import Any, Callable, Final, Protocol, Sequence, runtime_checkable

from peripherals.truth import VehicleTruth

__all__ = ["VehicleTruth", "TruthSource", "UartDevice", "I2cDevice", "AnalogDevice", "PinSource",
           "PwmSink", "MotorLoad", "TimedDevice", "InputFeed", "ReferenceFeed", "RcPulseFeed"]


@runtime_checkable
class TruthSource(Protocol):
    """Gives the plant's true state at time t (the integration layer advances the plant). One
    that derives from peripherals.truth.TruthBase too is called natively by the devices."""

    def at(self, t: int) -> VehicleTruth: ...


@runtime_checkable
class UartDevice(Protocol):
    """A device on a UART line (e.g. the MTi-G).

    Byte times are the instant the byte is complete on the line (end of its stop bit), which is
    when the MCU's receiver would raise RX-not-empty. The device paces its own bytes at its own
    baud rate (10 bit times per byte at 8N1) and its own output schedule. One that derives from
    quadbase.ports.ByteSource too is read natively by its UART (next_tx_at, pop_tx).
    """

    def next_tx_time(self) -> int | None:
        """Time the device's next byte completes, or None if it has nothing scheduled.
        (peripherals/ devices treat a time they have returned as a commitment: a later rx()
        never withdraws or moves that byte, so the MCU may schedule its pop right away.)"""
        ...

    def pop_tx(self, t: int) -> int:
        """The byte completing at t (t == next_tx_time()); advances the device's output."""
        ...

    def rx(self, t: int, byte: int) -> None:
        """A byte from the MCU's TX pin, complete at t."""
        ...


@runtime_checkable
class I2cDevice(Protocol):
    """A slave on the I2C bus (e.g. the SRF08). The MCU's I2C master does the bit timing and
    calls these at the instant each piece completes on the bus."""

    address: int  # 8-bit write form (SRF08 default 0xE0)

    def i2c_start(self, t: int) -> None: ...

    def i2c_address(self, t: int, addr8: int) -> bool:
        """The address byte (R/W in bit 0). True = the device ACKs."""
        ...

    def i2c_write(self, t: int, byte: int) -> bool:
        """A data byte written by the master. True = ACK."""
        ...

    def i2c_read(self, t: int, ack: bool) -> int:
        """The device's next byte; `ack` is what the master answers after it."""
        ...

    def i2c_stop(self, t: int) -> None: ...


@runtime_checkable
class AnalogDevice(Protocol):
    """A voltage on an ADC pin (e.g. the Sharp IR, a current-sense channel)."""

    def voltage(self, t: int) -> float:
        """Volts on the pin at t (the ADC samples it at the start of a conversion)."""
        ...


@runtime_checkable
class PinSource(Protocol):
    """A digital input pin driven by a device (e.g. one RC receiver channel)."""

    def next_edge(self, after: int) -> tuple[int, int] | None:
        """(time, new level 0/1) of the first edge strictly after `after`, or None."""
        ...

    def level(self, t: int) -> int:
        """The pin level at t."""
        ...


@runtime_checkable
class PwmSink(Protocol):
    """A device fed by a PWM output (e.g. a motor power board)."""

    def set_duty(self, t: int, code: int) -> None:
        """From t on, the PWM compare value is `code` of 255 (thesis eq. 6.56)."""
        ...


@runtime_checkable
class MotorLoad(Protocol):
    """What a power board's output drives: the four motors' terminals (the plant's voltage input)."""

    def set_motor_volts(self, t: int, motor: int, volts: float) -> None:
        """From t on (t = now), motor `motor` (1..4) sees the mean voltage `volts`."""
        ...


@runtime_checkable
class TimedDevice(Protocol):
    """Optional (added by peripherals/): a device with internal events of its own (an IR sensor
    update, the end of a SONAR ranging, an over-current trip). A scheduler that wants the truth
    sampled exactly at those instants calls tick(t) at next_event_time(); a scheduler that does
    not is still correct, the device then samples at the next call it receives."""

    def next_event_time(self) -> int | None:
        """Time of the device's next internal event, or None."""
        ...

    def tick(self, t: int) -> None:
        """Catch up to t (t non-decreasing, like every other call)."""
        ...


# The machine's one input that is no device (docs/peripherals.md, "What the firmware is fed"):
# what a harness feeds the control law in place of the RC receiver's decoded pulses.
FEED_REFERENCES: Final = "references"
FEED_RC_PULSES: Final = "rc_pulses"


@runtime_checkable
class InputFeed(Protocol):
    """Asked once per control cycle at its start, t_s in seconds since power-on. kind
    FEED_REFERENCES: at(t_s) -> (roll deg, pitch deg, yaw rate deg/s, height m), the thesis
    simulator's reference vector; FEED_RC_PULSES: at(t_s) -> ((5 pulse widths in us, receiver
    order throttle, roll, pitch, yaw, mode), rc status), recorded pulses replayed exactly."""

    kind: str

    def at(self, t_s: float) -> Any: ...


class ReferenceFeed:
    """An InputFeed of references from any t_s -> (roll, pitch, yaw rate, height) callable."""

    kind = FEED_REFERENCES

    def __init__(self, at: Callable[[float], Sequence[float]]) -> None:
        self.at = at


class RcPulseFeed:
    """An InputFeed of recorded RC pulses from any t_s -> (pulses, status) callable."""

    kind = FEED_RC_PULSES

    def __init__(self, at: Callable[[float], tuple[Sequence[int], int]]) -> None:
        self.at = at
