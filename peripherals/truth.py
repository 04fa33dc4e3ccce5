"""The plant's true state at one instant, as the devices sample it (bus.TruthSource.at).

Its own module so that it can be compiled (quadhil/compiled.py): a native class whose fields
the devices and the emulation read directly, built ~3 times per 10 ms cycle (every instant a
device samples). peripherals/bus.py, the interfaces' contract, re-exports it
(`from peripherals.bus import VehicleTruth`); the Protocols stay there, as Python (a compiled
Protocol cannot be @runtime_checkable).

A plain class with an explicit __init__, not a frozen dataclass (docs/design.md, "Compiled
Python"). The fields are Final: the type checker refuses an assignment, and compiled they are
read-only at run time too. Equality, hash and repr are the dataclass's (the fields in order).
"""

from __future__ import annotations

from typing import Any, Final

from mypy_extensions import mypyc_attr

# COPYABLE: why the compiled classes carry @mypyc_attr(serializable=True,
# allow_interpreted_subclasses=True): docs/design.md, "Compiled Python".

FIELDS: tuple[str, ...] = ("t", "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad",
                           "p_rad_s", "q_rad_s", "r_rad_s", "omega_rad_s")


class VehicleTruth:
    """The plant's true state at one instant, as the devices sample it.

    Earth frame x forward, y left, z up (thesis ch. 3); Z-Y-X Euler angles (eq. A.3-A.6).
    """

    __slots__ = FIELDS

    def __init__(self, t: int, x_m: float, y_m: float, z_m: float, roll_rad: float, pitch_rad: float,
                 yaw_rad: float, p_rad_s: float, q_rad_s: float, r_rad_s: float,
                 omega_rad_s: tuple[float, float, float, float]) -> None:
        self.t: Final = t                    # MCLK cycles
        self.x_m: Final = x_m
        self.y_m: Final = y_m
        self.z_m: Final = z_m                # height of the body origin above flat ground at z = 0
        self.roll_rad: Final = roll_rad      # phi
        self.pitch_rad: Final = pitch_rad    # theta
        self.yaw_rad: Final = yaw_rad        # psi, unwrapped (the IMU wraps it)
        self.p_rad_s: Final = p_rad_s        # body rates
        self.q_rad_s: Final = q_rad_s
        self.r_rad_s: Final = r_rad_s
        self.omega_rad_s: Final = omega_rad_s   # propeller speeds, motors 1..4

    def omega(self, i: int) -> float:
        """omega_rad_s[i] (i = motor - 1, 0..3), by constant indices (docs/design.md,
        "Compiled Python")."""
        w = self.omega_rad_s
        if i == 0:
            return w[0]
        if i == 1:
            return w[1]
        if i == 2:
            return w[2]
        if i == 3:
            return w[3]
        raise IndexError(f"motor index {i} outside 0..3")

    def _fields(self) -> tuple[object, ...]:
        return (self.t, self.x_m, self.y_m, self.z_m, self.roll_rad, self.pitch_rad, self.yaw_rad,
                self.p_rad_s, self.q_rad_s, self.r_rad_s, self.omega_rad_s)

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        assert isinstance(other, VehicleTruth)
        return self._fields() == other._fields()

    def __hash__(self) -> int:
        return hash(self._fields())

    def __repr__(self) -> str:
        return "VehicleTruth(" + ", ".join(f"{n}={v!r}" for n, v in zip(FIELDS, self._fields())) + ")"

    # An immutable value: a copy is the object itself, a pickle its fields (said explicitly:
    # Emulation.snapshot deep-copies the truth the plant holds, docs/design.md).
    def __copy__(self) -> VehicleTruth:
        return self

    def __deepcopy__(self, memo: object) -> VehicleTruth:
        return self

    def __reduce__(self) -> tuple[object, tuple[object, ...]]:
        return (VehicleTruth, self._fields())


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # COPYABLE
class TruthBase:
    """A bus.TruthSource as a compiled class: a device calls `at` on it natively (a call through
    the Protocol is a generic Python call), and `set_motor_volts` when it is the device's
    bus.MotorLoad too. The emulation's plant derives from it (quadhil/emulation.py LazyPlant);
    `native_truth` wraps any other TruthSource."""

    def at(self, t: int) -> VehicleTruth:
        raise NotImplementedError

    def set_motor_volts(self, t: int, motor: int, volts: float) -> None:
        """bus.MotorLoad, for a plant that is its motors' load as well."""
        raise NotImplementedError


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # COPYABLE
class _TruthAdapter(TruthBase):
    __slots__ = ("source",)

    def __init__(self, source: Any) -> None:
        self.source: Any = source

    def at(self, t: int) -> VehicleTruth:
        tr: VehicleTruth = self.source.at(t)
        return tr


def native_truth(source: Any) -> TruthBase:
    """`source` (a bus.TruthSource) as a TruthBase: itself, or wrapped."""
    return source if isinstance(source, TruthBase) else _TruthAdapter(source)
