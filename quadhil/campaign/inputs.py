"""What a campaign flight may vary, how each input is checked, and how a flight specification
becomes the emulation's inputs (docs/campaigns.md, "Inputs").

Input names are dotted: a namespace, then what it sets.

| name | value | what it sets |
|---|---|---|
| `scenario` | a shipped scenario's name or a .toml path | the flight (its text travels with the task) |
| `duration_s` | s, 0 < x <= 3600 | the simulated duration (default: the scenario's) |
| `param.NAME` | the constant's unit | a constant of the parameter set (plant/params.py), absolute |
| `param_scale.NAME` | factor > 0 | the same constant, times the base set's value |
| `effect.NAME.KEY` | the key's unit | a parameter of an effect of docs/effects.md (switches it on) |
| `tunable.NAME` | the tunable's unit | a controller tunable (firmware/tunables.py) |
| `sensor.imu_noise_deg` | deg, >= 0 | the MTi-G's angle noise sigma, all three axes |
| `sensor.sonar_noise_cm` | cm, >= 0 | the SRF08's range noise sigma |
| `sensor.ir_noise_mv` | mV, >= 0 | the GP2D12's output noise sigma |
| `sensor.sonar_dropout_start_s`, `sensor.sonar_dropout_s` | s, >= 0 | the SRF08 stops answering on I2C (NACK) |
| `sensor.imu_dropout_start_s` (>= 0.01), `sensor.imu_dropout_s` | s | the MTi-G's bytes stop reaching the MCU |
| `sensor.ir_dropout_start_s`, `sensor.ir_dropout_s` | s, >= 0 | the GP2D12's line cut: the ADC pin reads 0 V |
| `rc_loss.start_s`, `rc_loss.duration_s` | s, >= 0 | an RC signal loss window (stick scenarios) |
| `wind.force_n`, `wind.gust_n` | N, 0..20 | a steady horizontal wind force and a 1-cosine gust on top |
| `wind.direction_deg`, `wind.gust_period_s`, `wind.start_s`, `wind.end_s` | deg; s | where it pushes (from +x towards +y), the gust's period, when |
| `disturbance.roll_nm`, `.pitch_nm`, `.yaw_nm`, `.gust_roll_nm`, `.gust_pitch_nm`, `.gust_yaw_nm` | N m, -20..20 | a body torque and a 1-cosine gust on top |
| `disturbance.gust_period_s`, `disturbance.start_s`, `disturbance.end_s` | s | the gust's period, when |

Wind and disturbance add one push to the scenario's own (quadhil/scenario.py Push: value + gust
(1 - cos(2 pi (t - start) / period)) / 2 over [start, end); by default the whole flight).

A perturbed parameter set is the plant's only: the firmware keeps its own constants (the
thesis's mass and inertias in its gains, firmware/control/consts.py), as a real board does
when the vehicle gets heavier or the battery runs down. VDD is the battery voltage the motors
see and the board measures; a campaign may take it outside the thesis's measured
VDD_min..VDD_max, which is the point of a battery study.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Mapping

from quadbase.errors import InputError
from quadhil.scenario import GUST_MIN_PERIOD_S, PUSH_MAX

NAMESPACES = ("scenario", "duration_s", "param", "param_scale", "effect", "tunable", "sensor", "rc_loss",
              "wind", "disturbance")
SENSOR_KEYS = {"imu_noise_deg": "deg", "sonar_noise_cm": "cm", "ir_noise_mv": "mV",
               "sonar_dropout_start_s": "s", "sonar_dropout_s": "s", "imu_dropout_start_s": "s", "imu_dropout_s": "s",
               "ir_dropout_start_s": "s", "ir_dropout_s": "s"}
IMU_DROPOUT_MIN_START_S = 0.01   # after the MTi-G's first byte (1 ms + a byte), already armed at set-up
# an SRF08 address the firmware never calls (the SRF08 takes 0xE0..0xFE): during a dropout the
# device answers to it, so the firmware's pings find nothing on the bus (NACK), as with a loose
# connector or a dead sensor
SILENT_ADDRESS = 0xFE
RC_LOSS_KEYS = ("start_s", "duration_s")
PUSH_TIMING = ("gust_period_s", "start_s", "end_s")
WIND_KEYS = ("force_n", "gust_n", "direction_deg", *PUSH_TIMING)
DISTURBANCE_AXES = ("roll", "pitch", "yaw")      # the body axes x, y, z (thesis fig. 3.1)
DISTURBANCE_KEYS = (*(f"{a}_nm" for a in DISTURBANCE_AXES), *(f"gust_{a}_nm" for a in DISTURBANCE_AXES), *PUSH_TIMING)
MAX_DURATION_S = 3600.0


class FlightInputError(InputError):
    """One flight's combination of inputs is not a physical vehicle (a draw broke the rigid
    body's triangle inequality): that flight is a row with its error, the campaign goes on."""


def check_name(name: str, where: str) -> None:
    """An input name a flight understands, or InputError naming it."""
    from firmware.tunables import BY_NAME
    from plant.effects import FLIGHT_EFFECTS
    from plant.params import NAMES

    head, _, rest = name.partition(".")
    if name in ("scenario", "duration_s"):
        return
    if head in ("param", "param_scale"):
        if rest not in NAMES:
            raise InputError(f"unknown constant {rest!r} in {name!r} (known: {', '.join(NAMES)})", where=where)
        return
    if head == "effect":
        eff, _, key = rest.partition(".")
        spec = FLIGHT_EFFECTS.get(eff)
        if spec is None or eff == "none":
            raise InputError(f"unknown effect {eff!r} in {name!r} (known: {', '.join(list(FLIGHT_EFFECTS)[1:])})",
                             where=where)
        if key not in spec.keys:
            raise InputError(f"effect {eff!r} has no parameter {key!r} (its parameters: {', '.join(spec.keys)})",
                             where=where)
        return
    if head == "tunable":
        if rest not in BY_NAME:
            raise InputError(f"unknown tunable {rest!r} in {name!r} (firmware/tunables.py)", where=where)
        return
    if head == "sensor":
        if rest not in SENSOR_KEYS:
            raise InputError(f"unknown sensor setting {rest!r} (known: {', '.join(SENSOR_KEYS)})", where=where)
        return
    if head == "rc_loss":
        if rest not in RC_LOSS_KEYS:
            raise InputError(f"unknown rc_loss setting {rest!r} (known: {', '.join(RC_LOSS_KEYS)})", where=where)
        return
    if head in ("wind", "disturbance"):
        keys = WIND_KEYS if head == "wind" else DISTURBANCE_KEYS
        if rest not in keys:
            raise InputError(f"unknown {head} setting {rest!r} (known: {', '.join(keys)})", where=where)
        return
    raise InputError(f"unknown input {name!r} (namespaces: {', '.join(NAMESPACES)}; docs/campaigns.md)",
                     where=where)


def is_text(name: str) -> bool:
    return name == "scenario"


def check_value(name: str, value: Any, where: str) -> Any:
    """One value of an input, checked on its own (its type and the range it must lie in)."""
    from firmware.tunables import BY_NAME
    from plant.params import CONSTRAINTS

    if is_text(name):
        if not isinstance(value, str) or not value:
            raise InputError(f"{name} = {value!r}: expected a scenario name or path", where=where)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{name} = {value!r}: expected a number", where=where)
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{name} = {value!r}: not finite", where=where)
    head, _, rest = name.partition(".")

    def need(ok: bool, what: str) -> None:
        if not ok:
            raise InputError(f"{name} = {v:g}: must be {what}", where=where)

    if name == "duration_s":
        need(0.0 < v <= MAX_DURATION_S, f"> 0 and <= {MAX_DURATION_S:g} s")
    elif head == "param":
        rule = CONSTRAINTS[rest]
        need(v > 0 if rule == "pos" else v >= 0 if rule == "nonneg" else 0 < v <= 1,
             {"pos": "> 0", "nonneg": ">= 0", "unit_interval": "> 0 and <= 1"}[rule])
    elif head == "param_scale":
        need(v > 0, "> 0 (a factor on the base value)")
        if CONSTRAINTS[rest] == "unit_interval":
            need(v <= 1, "<= 1 (the constant is an efficiency <= 1)")
    elif head == "tunable":
        t = BY_NAME[rest]
        lo, hi = t.to_value(t.min), t.to_value(t.max)
        need(lo <= v <= hi, f"within {lo:g}..{hi:g} {t.unit} (firmware/tunables.py)")
    elif name == "sensor.imu_dropout_start_s":
        need(v >= IMU_DROPOUT_MIN_START_S, f">= {IMU_DROPOUT_MIN_START_S:g} s (after the MTi-G's first byte)")
    elif head in ("sensor", "rc_loss"):
        need(v >= 0, ">= 0")
    elif head in ("wind", "disturbance"):
        if rest == "gust_period_s":
            need(v >= GUST_MIN_PERIOD_S, f">= {GUST_MIN_PERIOD_S:g} s")
        elif rest in ("start_s", "end_s"):
            need(v >= 0, ">= 0")
        elif rest in ("force_n", "gust_n"):
            need(0 <= v <= PUSH_MAX, f"within 0..{PUSH_MAX:g} N (direction_deg says where it pushes)")
        elif head == "disturbance":
            need(abs(v) <= PUSH_MAX, f"within -{PUSH_MAX:g}..{PUSH_MAX:g} N m")
    elif head == "effect":
        from plant.effects import FLIGHT_EFFECTS

        eff, _, key = rest.partition(".")
        spec = next(p for p in FLIGHT_EFFECTS[eff].params if p.key == key)
        return spec.check(v, f"{where} ({name})")
    return v


# ---------------------------------------------------------------------- a flight's inputs


@dataclass
class Setup:
    """Everything one flight needs, resolved from its specification."""

    scenario: Any                  # quadhil.scenario.Scenario
    scenario_text: str
    seed: int
    duration_s: float
    params: Any                    # plant.params.Params (perturbed)
    effects: Any                   # plant.effects.Effects
    tunables: dict[str, float] = field(default_factory=dict)
    sensors: dict[str, float] = field(default_factory=dict)
    rc_loss: tuple[tuple[float, float], ...] = ()
    wind: Any = None                 # quadhil.scenario.PushSchedule: the scenario's and the varied push
    disturbance: Any = None

    def emulation_kwargs(self) -> dict[str, Any]:
        """The extra Emulation arguments (a controller with the tunables, the RC loss window,
        the wind and disturbance with the varied push)."""
        kw: dict[str, Any] = {}
        if self.wind is not None:
            kw["wind"] = self.wind
        if self.disturbance is not None:
            kw["disturbance"] = self.disturbance
        if self.tunables:
            from firmware.fastpath import make_controller
            from firmware.tunables import BY_NAME

            ctrl = make_controller()
            for name, value in self.tunables.items():
                t = BY_NAME[name]
                why = ctrl.set_param(t.id, t.to_raw(value))
                if why is not None:
                    raise InputError(f"tunable.{name} = {value:g}: {why}")
            kw["controller"] = ctrl
        if self.rc_loss:
            kw["rc_loss"] = self.rc_loss
        return kw

    def configure(self, emu: Any) -> None:
        """Set the sensors' noise on a freshly built emulation (before its first cycle: each
        device draws its noise blocks lazily, so the new sigma applies from the first sample),
        and put the dropouts in place: the SONAR's on the machine's scheduler, the IMU's as a cut in
        its line."""
        s = self.sensors
        if s.get("imu_dropout_s", 0.0) > 0:
            t0 = emu.tb.cycles(s.get("imu_dropout_start_s", IMU_DROPOUT_MIN_START_S))
            emu.board.attach_imu(LineCut(emu.imu, t0, t0 + emu.tb.cycles(s["imu_dropout_s"])))
        if s.get("ir_dropout_s", 0.0) > 0:
            t0 = emu.tb.cycles(s.get("ir_dropout_start_s", 0.0))
            cut = AnalogCut(emu.ir, t0, t0 + emu.tb.cycles(s["ir_dropout_s"]))
            # a recorded run (quadhil run --row) records what the ADC saw: the cut pin
            emu.board.attach_ir(emu.devices.analog("ir", cut, replace=True) if emu.devices is not None else cut)
        if s.get("sonar_dropout_s", 0.0) > 0:
            t0 = emu.tb.cycles(s.get("sonar_dropout_start_s", 0.0))
            sched = emu.board.sched
            sched.at(t0, _set_address, (emu.sonar, SILENT_ADDRESS))
            sched.at(t0 + emu.tb.cycles(s["sonar_dropout_s"]), _set_address, (emu.sonar, emu.sonar.address))
        if "imu_noise_deg" in s:
            sigma = float(s["imu_noise_deg"])
            emu.imu.noise_deg = (sigma, sigma, sigma)
        if "sonar_noise_cm" in s:
            emu.sonar.noise_cm = float(s["sonar_noise_cm"])
        if "ir_noise_mv" in s:
            emu.ir.noise_mv = float(s["ir_noise_mv"])


def _set_address(t: int, arg: tuple[Any, int]) -> None:
    arg[0].address = arg[1]


class Cut:
    """A device (peripherals/bus.py) whose line to the MCU is cut in [t0, t1), as with a loose
    connector. The device itself keeps running on its own clock: it is asked as before, so its
    samples and noise draws stay where they would be. What it does not override is the device's."""

    def __init__(self, inner: Any, t0: int, t1: int) -> None:
        self.inner = inner
        self.t0 = t0
        self.t1 = t1

    def cut(self, t: int) -> bool:
        return self.t0 <= t < self.t1

    def __getattr__(self, name: str) -> Any:      # baud, the noise and the rest: the device's own
        return getattr(self.inner, name)


class LineCut(Cut):
    """A UART device (UartDevice) whose bytes completing in the cut never reach the MCU: a frame
    cut in the middle arrives as a bad checksum."""

    def __init__(self, inner: Any, t0: int, t1: int) -> None:
        super().__init__(inner, t0, t1)
        self.lost = 0

    def next_tx_time(self) -> int | None:
        t = self.inner.next_tx_time()
        while t is not None and self.cut(t):
            self.inner.pop_tx(t)
            self.lost += 1
            t = self.inner.next_tx_time()
        return t

    def pop_tx(self, t: int) -> int:
        return int(self.inner.pop_tx(t))

    def rx(self, t: int, byte: int) -> None:
        self.inner.rx(t, byte)


class AnalogCut(Cut):
    """An analog device (AnalogDevice) whose ADC pin reads 0 V in the cut (our choice for the
    open input: code 0, which the firmware's IR table reads as no target,
    firmware/control/height_sensors.py)."""

    def voltage(self, t: int) -> float:
        v = float(self.inner.voltage(t))
        return 0.0 if self.cut(t) else v


def _push(kind: str, values: Mapping[str, float], base: Any, where: str) -> Any:
    """The scenario's wind or disturbance with the campaign's push added (None: no push varied)."""
    from quadhil.scenario import Push, PushSchedule

    if not values:
        return None
    start, end = values.get("start_s", 0.0), values.get("end_s", math.inf)
    if end <= start:
        raise InputError(f"{kind}.end_s = {end:g} is not after {kind}.start_s = {start:g}", where=where)
    if kind == "wind":       # a horizontal force in the earth frame, towards direction_deg
        a = math.radians(values.get("direction_deg", 0.0))
        f, g = values.get("force_n", 0.0), values.get("gust_n", 0.0)
        value, gust = (f * math.cos(a), f * math.sin(a), 0.0), (g * math.cos(a), g * math.sin(a), 0.0)
    else:                    # a body torque about x, y, z
        r, p, y = (values.get(f"{ax}_nm", 0.0) for ax in DISTURBANCE_AXES)
        gr, gp, gy = (values.get(f"gust_{ax}_nm", 0.0) for ax in DISTURBANCE_AXES)
        value, gust = (r, p, y), (gr, gp, gy)
    push = Push(start, end, value, gust, values.get("gust_period_s", 1.0))
    return PushSchedule([*base.pushes, push])


@lru_cache(maxsize=32)
def _scenario(text: str, where: str) -> Any:
    from quadhil.scenario import parse_scenario

    return parse_scenario(text, where=where)


@lru_cache(maxsize=8)
def _base_params(text: str | None, name: str) -> Any:
    """The base parameter set from its text (it travels with the task: no shared file system)."""
    from plant.params import load_params

    if text is None:
        return load_params()
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
    path = os.path.join(tempfile.gettempdir(), f"quadhil-campaign-params-{digest}.toml")
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, path)
    try:
        return load_params(path)
    except InputError as exc:
        raise InputError(str(exc).replace(path, name)) from None


def setup(spec: Mapping[str, Any], where: str = "flight") -> Setup:
    """A flight specification (draw.py's dict) resolved into a Setup; InputError naming the input
    when a combination is impossible (a partial effect, an RC loss on a reference scenario)."""
    from plant.effects import Effects

    where = f"{where} {spec['index']}"
    sc_ref = spec["scenario"]
    scenario = _scenario(sc_ref["text"], sc_ref["name"])
    inputs: Mapping[str, Any] = spec["inputs"]
    base_p = _base_params(spec["params"]["text"], spec["params"]["name"])
    values = base_p.as_dict()
    scaled: dict[str, float] = {}
    fx_dict = Effects.parse(list(scenario.effects), where=f"{scenario.path} effects").to_dict()
    for name, kv in Effects.parse(list(spec["effects"]), where=f"{where} effects").to_dict().items():
        if name in fx_dict:
            raise InputError(f"effect {name!r} is in the scenario already", where=f"{where} effects")
        fx_dict[name] = kv
    tunables: dict[str, float] = {}
    sensors: dict[str, float] = {}
    rc: dict[str, float] = {}
    pushes: dict[str, dict[str, float]] = {"wind": {}, "disturbance": {}}
    duration = scenario.duration_s
    for name, value in inputs.items():
        head, _, rest = name.partition(".")
        if name == "duration_s":
            duration = float(value)
        elif head == "param":
            values[rest] = float(value)
        elif head == "param_scale":
            scaled[rest] = float(value)
        elif head == "effect":
            eff, _, key = rest.partition(".")
            fx_dict.setdefault(eff, {})[key] = value
        elif head == "tunable":
            tunables[rest] = float(value)
        elif head == "sensor":
            sensors[rest] = float(value)
        elif head == "rc_loss":
            rc[rest] = float(value)
        elif head in pushes:
            pushes[head][rest] = float(value)
    for name, factor in scaled.items():
        values[name] = values[name] * factor
    if values["eta"] > 1:
        raise InputError(f"param eta = {values['eta']:g}: an efficiency must be <= 1", where=where)
    # principal moments of inertia obey the triangle inequality (as plant/params.py checks a file)
    for a, b, c in (("Ixx", "Iyy", "Izz"), ("Iyy", "Izz", "Ixx"), ("Izz", "Ixx", "Iyy")):
        if values[a] + values[b] < values[c] * (1 - 1e-9):
            raise FlightInputError(f"{a} + {b} = {values[a] + values[b]:.4g} < {c} = {values[c]:.4g}: not a rigid "
                                   "body (its principal moments satisfy the triangle inequality)", where=where)
    params = base_p.replace(**values)
    effects = Effects.from_dict(fx_dict, where=f"{where} effects")
    rc_loss: tuple[tuple[float, float], ...] = ()
    if rc:
        if scenario.input != "sticks":
            raise InputError(f"rc_loss needs a stick scenario (input = \"sticks\"); {scenario.name!r} "
                             "gives references directly", where=where)
        start = rc.get("start_s", 0.0)
        rc_loss = ((start, start + rc.get("duration_s", math.inf)),) if rc.get("duration_s", 1.0) > 0 else ()
    return Setup(scenario, sc_ref["text"], int(spec["seed"]), float(duration), params, effects,
                 tunables, sensors, rc_loss, _push("wind", pushes["wind"], scenario.wind, where),
                 _push("disturbance", pushes["disturbance"], scenario.disturbance, where))


def columns_digest(cols: Mapping[str, Any]) -> str:
    """sha256 over a flight's columns (name, then float64 bytes, in column order): a re-flown
    row is held to the row's flight by it."""
    import numpy as np

    h = hashlib.sha256()
    for name, v in cols.items():
        h.update(name.encode("ascii") + b"\0")
        h.update(np.ascontiguousarray(v, dtype=np.float64).tobytes())
    return h.hexdigest()


def row_setup(ref: str) -> tuple[Setup, dict[str, Any], str]:
    """`RESULTS.parquet:INDEX` -> (the row's Setup, the row, a label for its run directory)."""
    import json

    from quadhil.campaign import require_extra
    from quadhil.campaign.store import read_parquet

    path, sep, idx = ref.rpartition(":")
    if not sep or not idx.isdigit():
        raise InputError(f"--row {ref!r}: expected RESULTS.parquet:INDEX")
    require_extra("--row")
    rows = [r for r in read_parquet(path) if r.get("index") == int(idx)]
    if not rows:
        raise InputError(f"no row with index {idx}", where=path)
    row = rows[0]
    if not row.get("spec") or not row.get("flight_sha256"):
        raise InputError(f"row {idx} carries no specification or no flight digest (an error row?)", where=path)
    spec = json.loads(row["spec"])
    return setup(spec, where=f"{path} row"), row, f"{spec['campaign']}-row{idx}"
