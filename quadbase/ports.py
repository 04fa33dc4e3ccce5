"""Compiled bases of the device interfaces the MCU calls byte by byte.

peripherals/bus.py's Protocols are the contract; a call through a Protocol from compiled code is
a generic Python call (the method looked up by name, every int argument boxed). A device that
also derives from the class here is called natively instead: the block holding it (the UART's
receiver) types its reference as this class, and wraps any other bus.UartDevice in an adapter
of the same class (firmware/mcu/uart.py), or checks isinstance before the call (the TIM's PWM
sink, the ADC's pins). Here, in quadbase, because both the devices
(peripherals/) and the blocks (firmware/) may import it (tests/test_package_layering.py).
"""

from __future__ import annotations

from mypy_extensions import mypyc_attr


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class ByteSource:
    """The sending side of a bus.UartDevice, as its UART's receiver reads it."""

    def next_tx_at(self) -> int:
        """bus.UartDevice.next_tx_time, with -1 for None (an int return is not boxed)."""
        return -1

    def pop_tx(self, t: int) -> int:
        """bus.UartDevice.pop_tx: the byte completing at t (t == next_tx_at())."""
        raise NotImplementedError


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class DutySink:
    """bus.PwmSink as a compiled class: the TIM that drives one calls set_duty natively."""

    def set_duty(self, t: int, code: object) -> None:
        raise NotImplementedError


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # docs/design.md, "Compiled Python"
class AnalogSource:
    """bus.AnalogDevice as a compiled class: the ADC samples one natively."""

    def voltage(self, t: int) -> float:
        raise NotImplementedError
