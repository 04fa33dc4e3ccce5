"""Devantech SRF08 ultrasonic range finder on I2C (bus.I2cDevice), the thesis's SONAR.

Datasheet facts (Devantech "SRF08 Ultra sonic range finder: technical specification";
facts.md "Devantech SRF08"):
- default address 0xE0 (8-bit write form); 0xE0..0xFE can be set with the 0xA0, 0xAA, 0xA5,
  <new address> sequence written to the command register in four separate transactions;
- write registers: 0 command, 1 max gain (0..31, default 31), 2 range (default 255);
- read registers: 0 software revision, 1 light sensor, 2..35 echoes 1..17 (high byte first,
  0 = no echo);
- commands 0x50 result in inches, 0x51 in centimetres, 0x52 in microseconds;
- a ranging takes 65 ms with the default range register; max range = range * 43 mm + 43 mm;
- "whilst ranging it will not respond to I2C activity": we model this as a NACK of its address
  (the master then reads the pulled-up bus as 0xFF, which is what the datasheet tells you to
  poll for); any byte read while ranging is 0xFF;
- beam about 55 degrees wide (thesis ch. 3), 3 cm minimum range.

Our modelling choices (docs/peripherals.md):
- ranging time law: round-trip time of flight of the max range plus a fixed processing time,
  t = 2 (range + 1) 0.043 m / 343 m/s + 0.81 ms, which gives the datasheet's 65 ms at 255
  and shortens with a smaller range register as the datasheet says;
- range: the nearest ground point inside the 55-degree cone (peripherals/ground.py), sampled at
  the instant the command is written, plus N(0, NOISE_CM) noise, then quantised to the unit
  asked for (1 cm for 0x51); nearer than 3 cm reads as 3 cm (the transducer ringing hides
  anything closer); beyond the max range, or beyond what the gain can hear, no echo (0);
- gain: detection range = 11 m * analog_gain / 1025 (the analog gain of the datasheet's gain
  table, 94 at register 0 to 1025 at 31, linearly interpolated here);
- only the first echo is modelled (the later echo registers read 0); ANN commands are
  refused (ignored, no ranging);
- the light sensor reads LIGHT_LEVEL (a constant, a parameter), latched at each ranging.
"""

from __future__ import annotations

import math
import struct
from typing import Final

import numpy as np
from construct import Array, Int8ub, Int16ub, Struct
from mypy_extensions import mypyc_attr

from peripherals.bus import TruthSource
from peripherals.ground import beam_range_m
from peripherals.truth import TruthBase, native_truth
from quadbase.timebase import DEFAULT_TIMEBASE, TimeBase

# --- register map, declared once (datasheet "Registers") ---
SRF08ReadRegisters = Struct(
    "software_revision" / Int8ub,   # read 0
    "light_sensor" / Int8ub,        # read 1
    "echo" / Array(17, Int16ub),    # read 2..35: echoes 1..17, high byte first, 0 = none
)
READ_REGISTERS_LEN: Final = 36
# the same layout as SRF08ReadRegisters, precompiled: built at every ranging (tests hold the two
# equal: tests/peripherals/test_srf08_image.py)
_READ_REGISTERS = struct.Struct(">BB17H")
assert _READ_REGISTERS.size == READ_REGISTERS_LEN


def register_image(light: int, echo: int) -> bytearray:
    """Read registers 0..35 after a ranging: revision, light, first echo, echoes 2..17 = 0."""
    return bytearray(_READ_REGISTERS.pack(SOFTWARE_REVISION, light, echo, *_NO_ECHOES))


_NO_ECHOES = (0,) * 16
WRITE_REGISTERS = {0: "command", 1: "max_gain", 2: "range"}

DEFAULT_ADDRESS: Final = 0xE0
COMMAND_UNITS = {0x50: "inch", 0x51: "cm", 0x52: "us"}
ADDRESS_SEQUENCE = (0xA0, 0xAA, 0xA5)
VALID_ADDRESSES = tuple(range(0xE0, 0x100, 2))
SOFTWARE_REVISION: Final = 10
DEFAULT_GAIN: Final = 31
DEFAULT_RANGE: Final = 255

RANGE_STEP_M: Final = 0.043               # max range = (range + 1) * 43 mm
SPEED_OF_SOUND_M_S: Final = 343.0         # dry air, 20 C
PROCESSING_S: Final = 0.065 - 2 * 256 * RANGE_STEP_M / SPEED_OF_SOUND_M_S   # 0.81 ms: 65 ms at 255
BEAM_WIDTH_DEG: Final = 55.0              # thesis ch. 3
MIN_RANGE_M: Final = 0.03                 # datasheet: 3 cm
MAX_HEARING_M: Final = 11.0               # our choice: detection range at full gain
ANALOG_GAIN_MIN: Final = 94
ANALOG_GAIN_MAX: Final = 1025   # datasheet gain table, registers 0 and 31
NOISE_CM: Final = 0.3                     # our choice: echo-timing jitter of ~17 us (3 mm); the 1 cm
                                   # resolution dominates, as the thesis's fig. 10.9 height trace
                                   # (steps of 1 cm around the 10 cm task) shows
LIGHT_LEVEL: Final = 128                  # our choice: indoor light


def ranging_time_s(range_register: int) -> float:
    """Duration of a ranging for a given range register (our law, see the module docstring)."""
    return 2 * (range_register + 1) * RANGE_STEP_M / SPEED_OF_SOUND_M_S + PROCESSING_S


def max_range_m(range_register: int) -> float:
    return (range_register + 1) * RANGE_STEP_M


def hearing_range_m(gain_register: int) -> float:
    g = min(max(gain_register, 0), 31)
    analog = ANALOG_GAIN_MIN + (ANALOG_GAIN_MAX - ANALOG_GAIN_MIN) * g / 31
    return MAX_HEARING_M * analog / ANALOG_GAIN_MAX


# subclassed by hil/hil_devices.py FedSrf08, which is given the ranges from outside
@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class SRF08:
    """The SRF08 as an I2C slave (bus.I2cDevice) with bus.TimedDevice end-of-ranging events."""

    def __init__(
        self,
        truth: TruthSource,
        rng: np.random.Generator,
        *,
        address: int = DEFAULT_ADDRESS,
        timebase: TimeBase = DEFAULT_TIMEBASE,
        noise_cm: float = NOISE_CM,
        light_level: int = LIGHT_LEVEL,
    ) -> None:
        self.truth = truth
        self._truth: TruthBase = native_truth(truth)     # called natively when it is the plant
        self.rng = rng
        self.address = address
        self.tb = timebase
        self.noise_cm = noise_cm
        self.light_level = light_level
        self.gain = DEFAULT_GAIN
        self.range_register = DEFAULT_RANGE
        self.busy_until = 0              # ranging ends at this MCLK time
        self._now = 0                    # latest time seen on any call
        self.last_distance_m: float | None = None   # the true beam range of the last ranging
        self._image = bytearray(SRF08ReadRegisters.build(
            dict(software_revision=SOFTWARE_REVISION, light_sensor=0, echo=[0] * 17)))
        self._state = "idle"             # idle | address | write_reg | write_data | read | ignored
        self._ptr = 0
        self._addr_seq: list[int] = []

    # --- bus.TimedDevice ---
    def next_event_time(self) -> int | None:
        """End of the ranging in progress (when reads stop giving 0xFF), or None."""
        return self.busy_until if self.busy_until > self._now else None

    def tick(self, t: int) -> None:
        self._now = max(self._now, t)     # the result itself was latched at the command instant

    def ranging(self, t: int) -> bool:
        self._now = max(self._now, t)
        return t < self.busy_until

    # --- bus.I2cDevice ---
    def i2c_start(self, t: int) -> None:
        self._now = max(self._now, t)
        self._state = "address"

    def i2c_address(self, t: int, addr8: int) -> bool:
        if self._state != "address" or (addr8 & 0xFE) != self.address or self.ranging(t):
            self._state = "ignored"
            return False
        self._state = "read" if addr8 & 1 else "write_reg"
        return True

    def i2c_write(self, t: int, byte: int) -> bool:
        if self._state == "write_reg":
            self._ptr = byte
            self._state = "write_data"
            return True
        if self._state == "write_data":
            self._write_register(t, self._ptr, byte & 0xFF)
            self._ptr += 1
            return True
        return False

    def i2c_read(self, t: int, ack: bool) -> int:
        if self._state != "read" or self.ranging(t):
            return 0xFF                   # nobody drives SDA: the pull-ups read as 1s
        p = self._ptr
        self._ptr += 1
        return self._image[p] if p < READ_REGISTERS_LEN else 0x00

    def i2c_stop(self, t: int) -> None:
        self._state = "idle"

    # --- registers ---
    def _write_register(self, t: int, reg: int, value: int) -> None:
        if reg == 0:
            self._command(t, value)
        elif reg == 1:
            self.gain = value & 0x1F if value <= 31 else 31
        elif reg == 2:
            self.range_register = value
        # registers above 2 are not writable: the device ignores the byte (still ACKs it)

    def _command(self, t: int, value: int) -> None:
        if self._addr_seq == list(ADDRESS_SEQUENCE) and value in VALID_ADDRESSES:
            self.address = value
            self._addr_seq = []
            return
        if value in ADDRESS_SEQUENCE and len(self._addr_seq) < 3 and ADDRESS_SEQUENCE[len(self._addr_seq)] == value:
            self._addr_seq.append(value)
            return
        self._addr_seq = []
        unit = COMMAND_UNITS.get(value)
        if unit is None:
            return                        # ANN modes and unknown commands: not modelled
        self._range(t, unit)

    def _range(self, t: int, unit: str) -> None:
        tr = self._truth.at(t)
        d = beam_range_m(tr, math.radians(BEAM_WIDTH_DEG / 2))
        self.last_distance_m = d
        reach = min(max_range_m(self.range_register), hearing_range_m(self.gain))
        echo = 0
        if d <= reach:
            d_m = max(d + self.rng.normal(0.0, self.noise_cm / 100.0), MIN_RANGE_M)
            if unit == "cm":
                echo = int(round(d_m * 100))
            elif unit == "inch":
                echo = int(round(d_m / 0.0254))
            else:
                echo = int(round(2 * d_m / SPEED_OF_SOUND_M_S * 1e6))
            echo = max(1, min(echo, 0xFFFF))
        self._image = register_image(self.light_level & 0xFF, echo)
        self.busy_until = t + self.tb.cycles(ranging_time_s(self.range_register))
