"""`Emulation`: the emulated board with its firmware (firmware/flight_board.py), the devices
(peripherals/) and the plant (plant/) on one integer time base, the plant stepped lazily as the
devices' TruthSource.

    emu = Emulation(seed=0, initial="ground", references=schedule)   # or sticks=script
    rows = emu.run(60.0)            # one FlightRow per 10 ms cycle
    emu.trace, emu.uart_log, emu.summary_counters()

How the plant is stepped (docs/mcu.md, "The plant inside the emulation"): the motor voltages
change only when a new PWM compare takes effect (`pwm_applied`, about 8.4 ms after each IMU
frame start: the frame's 8 ms and the control phase; 12 ms with the thesis's 4 ms of control). Between changes the plant advances by fixed RK4 steps of `plant_dt_s` (default
10 ms: the plant's step-size study gives 1.6e-5 deg of attitude error at 10 ms with codes held
10 ms, docs/plant.md); a step never crosses a voltage change (the step before it is shortened
to land on it), so about 2 RK4 steps run per 10 ms cycle. A device asking for the truth at t
between two grid points gets a cubic Hermite interpolation of the grid states on both sides
(plant/interpolate.py, or its C copy; the step ahead is computed with the voltages in force, which cannot change before
`now`). Measured against a 0.1 ms reference (tests/quadhil/test_emulation_plant.py, docs/mcu.md):
position 3e-6 m, attitude 5e-5 deg, rotor speed 6e-4 rad/s at 10 ms.

Randomness: one numpy SeedSequence(seed) spawns a child per device (IMU, SONAR, IR, RC, power
boards), so the same seed gives bit-identical bytes and rows.

The motors: the firmware's OCAR writes take effect at the next PWM period of TIM6..9, which
drive the power boards (peripherals/power_board.py), whose mean voltage (VDD code / 255, 0 V
while the TD310 has tripped) is the plant's input (LazyPlant.set_motor_volts, a bus.MotorLoad).

References: either a stick script through the RC receiver's pulses and the TIM PWM-input
captures (`sticks=`, an object with at(t_s) -> (throttle, roll, pitch, yaw, mode) in -1..1), or
references fed to the control law through the machine's one input that is no device
(`references=`, at(t_s) -> (roll_deg, pitch_deg, yaw_rate_dps, height_m), a bus.ReferenceFeed;
firmware/rc_input.py).
"""

from __future__ import annotations

import gc
import math
from collections import deque
from typing import Any, Callable, Final, Sequence

import numpy as np
from mypy_extensions import mypyc_attr

from firmware.control.height_sensors import ir_code_to_mm
from firmware.controller import OUT_INDEX, ST_NEW, Controller
from firmware.cycle_record import CycleRecord
from firmware.flight_board import load_flight_firmware
from firmware.str730_board import Board
from firmware.tasks import FlightFirmware, TaskConfig
from peripherals.bus import ReferenceFeed, VehicleTruth
from peripherals.power_board import PowerBoard
from peripherals.truth import TruthBase
from plant.interpolate import Motor, interpolate, motor_constants
from plant.model import DIVERGED_POSITION_M, DIVERGED_RATE_RAD_S, DIVERGED_ROTOR_RAD_S, Diverged, diverged
from quadbase.errors import InputError
from quadbase.timebase import CONTROL_PERIOD_S

DEG: Final = 180.0 / math.pi
DEFAULT_PLANT_DT_S = CONTROL_PERIOD_S   # the plant's step: one control period (docs/plant.md's step-size study)
DEFAULT_IMU_PHASE_S = 0.001       # first MTData frame starts 1 ms after power-on

Stepper = Callable[..., list[float]]        # plant.model.make_stepper's step, or its C copy
Interpolator = Callable[..., list[float]]   # plant.interpolate.interpolate's signature, or its C copy
Push3 = Callable[[float], Sequence[float]]   # wind force / disturbance torque at t_s: 3 floats
_NAN: Final = math.nan
HISTORY: Final = 64               # grid points LazyPlant keeps for instants already passed
PWM_HISTORY: Final = 16           # PWM updates the rows look back over (Emulation._codes_at)
# young-generation GC threshold during Emulation.run (CPython's default 700): a cycle leaves few
# objects alive (rows, trace records) but allocates many short-lived containers (docs/speed.md)
RUN_GC_GEN0: Final = 50_000
_NEW: Final[int] = ST_NEW
# plant.model's bounds as this module's constants (compiled: a C constant, not a look-up in
# another module's globals at each grid point)
_DIV_RATE: Final[float] = DIVERGED_RATE_RAD_S
_DIV_ROTOR: Final[float] = DIVERGED_ROTOR_RAD_S
_DIV_POS: Final[float] = DIVERGED_POSITION_M


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class LazyPlant(TruthBase):
    """The plant as a bus.TruthSource (a TruthBase: the devices call it natively): advanced on
    demand, voltages piecewise constant."""

    def __init__(self, stepper: Stepper, state: Sequence[float] | np.ndarray, dt_cycles: int, mclk_hz: int, vdd: float,
                 sched: Any, wind: Push3 | None = None, disturbance: Push3 | None = None,
                 motor: Motor | None = None, interp: Interpolator | None = None) -> None:
        self.step: Stepper = stepper
        self.interp: Interpolator = interp if interp is not None else interpolate   # or plant.native's C
        self.s: list[float] = [float(x) for x in state]
        self.t_c = 0
        self.dt = dt_cycles
        self.hz = mclk_hz
        self.v: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        self.vdd = vdd
        # (t_apply, volts) not yet reached, in time order
        self.changes: list[tuple[int, tuple[float, ...]]] = []
        # the step ahead: the state at grid point ahead_t (-1: none computed)
        self.ahead_t = -1
        self.ahead_s: list[float] = self.s
        # (t, state, volts of the step ending there)
        # the last HISTORY grid points, oldest first
        self.history: list[tuple[int, list[float], tuple[float, ...]]] = []
        self.history.append((0, self.s, self.v))
        self.wind = wind
        self.disturbance = disturbance
        self.steps = 0
        # until this time the vehicle is held at its initial state (an in-air start: Emulation)
        self.hold_until: int = 0
        self.held: list[float] = list(self.s)
        self._sched = sched
        self.motor = motor        # for interpolation
        # several devices sample the same instant (4 boards at a PWM update); the flight rows reuse the IMU's
        self._last: VehicleTruth | None = None
        self._last_t = -1
        self._recent: dict[int, VehicleTruth] = {}

    def set_volts(self, t: int, volts: tuple[float, ...]) -> None:
        """From t on (t >= now) the motors see `volts`."""
        if self.ahead_t > t:
            self.ahead_t = -1                 # the step ahead would cross the change: redo it
        self.changes.append((t, volts))

    def set_motor_volts(self, t: int, motor: int, volts: float) -> None:
        """bus.MotorLoad: from t on (t = now) motor `motor` (1..4) sees `volts`; the four power
        boards of one PWM update make one change."""
        changes = self.changes
        n = len(changes)
        base = changes[n - 1][1] if n else self.v
        v1, v2, v3, v4 = base[0], base[1], base[2], base[3]
        if motor == 1:
            v1 = volts
        elif motor == 2:
            v2 = volts
        elif motor == 3:
            v3 = volts
        else:
            v4 = volts
        if n and changes[n - 1][0] == t:
            changes[n - 1] = (t, (v1, v2, v3, v4))
        else:
            self.set_volts(t, (v1, v2, v3, v4))

    def _step_to(self, t_next: int) -> list[float]:
        t_c = self.t_c
        h = (t_next - t_c) / self.hz
        t_s = t_c / self.hz
        wind = self.wind
        dist = self.disturbance
        if wind is not None:
            f = wind(t_s)
            fx, fy, fz = f[0], f[1], f[2]
        else:
            fx = fy = fz = 0.0
        if dist is not None:
            m = dist(t_s)
            mx, my, mz = m[0], m[1], m[2]
        else:
            mx = my = mz = 0.0
        v = self.v
        self.steps += 1
        s = self.step(self.s, h, v[0], v[1], v[2], v[3], self.vdd, fx, fy, fz, mx, my, mz)
        if t_next <= self.hold_until:
            # held in place: position and velocity stay; attitude, body rates and rotors move
            s = self.held[:6] + s[6:]
        return s

    def _target(self) -> int:
        """The next grid point: dt ahead, or the next voltage change if sooner."""
        t_next = self.t_c + self.dt
        changes = self.changes
        if changes:
            tc = changes[0][0]
            if tc < t_next:
                return tc
        return t_next

    def _commit(self) -> None:
        t_next = self._target()
        s = self.ahead_s if self.ahead_t == t_next else self._step_to(t_next)
        self.ahead_t = -1
        if not (abs(s[9]) < _DIV_RATE and abs(s[12]) < _DIV_ROTOR and abs(s[2]) < _DIV_POS):
            why = diverged(s) or "non-finite state"
            raise Diverged(t_next / self.hz, why)
        self.s = s
        self.t_c = t_next
        hist = self.history
        if len(hist) >= 2 * HISTORY:
            del hist[:HISTORY]        # in blocks: _past reads the last HISTORY only
        hist.append((t_next, s, self.v))
        changes = self.changes
        while changes and changes[0][0] <= t_next:
            self.v = changes.pop(0)[1]

    def state_at(self, t: int) -> list[float]:
        if t < self.t_c:
            return self._past(t)
        changes = self.changes
        while True:
            while changes and changes[0][0] <= self.t_c:
                self.v = changes.pop(0)[1]
            t_next = self._target()
            if t < t_next:
                break
            self._commit()
        t_c = self.t_c
        if t == t_c:
            return self.s
        if self.ahead_t != t_next:
            self.ahead_s = self._step_to(t_next)
            self.ahead_t = t_next
        return self.interp(self.s, self.ahead_s, (t - t_c) / (t_next - t_c), (t_next - t_c) / self.hz,
                           self.v, self.motor)

    def _past(self, t: int) -> list[float]:
        hist = self.history
        first = len(hist) - HISTORY if len(hist) > HISTORY else 0     # the last HISTORY grid points
        prev = hist[first]
        if t <= prev[0]:
            return list(prev[1])
        for j in range(first, len(hist)):
            item = hist[j]
            if item[0] >= t:
                t0, s0 = prev[0], prev[1]
                t1, s1, v = item
                if t1 <= t0:
                    return list(s1)
                return self.interp(s0, s1, (t - t0) / (t1 - t0), (t1 - t0) / self.hz, v, self.motor)
            prev = item
        return list(self.s)

    def at(self, t: int) -> VehicleTruth:
        last = self._last
        if last is not None and self._last_t == t:
            return last      # the state at an instant does not change once asked (changes apply at >= now)
        rec = self._recent
        v = rec.get(t)
        if v is not None:
            return v
        s = self.state_at(t)
        v = VehicleTruth(t, s[0], s[1], s[2], s[6], s[7], s[8], s[9], s[10], s[11],
                         (s[12], s[13], s[14], s[15]))
        self._last = v
        self._last_t = t
        if len(rec) > 64:
            rec.clear()
        rec[t] = v
        return v


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class FlightRow:
    """One 10 ms cycle, in the flight-CSV convention (docs/flight-csv.md): every value stamped
    with the instant it describes. t_s is the IMU sampling instant of the cycle's frame (the
    preamble's completion; for a cycle the watchdog ran, the watchdog instant). The angles are
    the MTi-G's as reported (held from the last frame when none arrived: imu_new = 0); the
    codes are those in force over the larger part of [t_s, t_s + 10 ms) (the ones in force at
    its midpoint: the previous cycle's output, applied about 1.6 ms before t_s, or 2 ms after it
    with the thesis's 4 ms of control); the heights are
    samples taken in this row's interval (NaN when none: the SONAR's reading is placed at its
    ping instant, the IR at its ADC sampling instant); the truth is the plant at t_s.

    The firmware view of the cycle: mode, flags, z_est_m; out_code_1..4, what this cycle's
    control law produced, and t_pwm_applied_s, when it reached the motors; latency_pwm_ms,
    frame start -> new codes in force; latency_pc_ms, frame start -> last telemetry byte on the
    line; telemetry: ControllerOutput.values (OUTPUT_FIELDS order). A plain class (one per
    cycle: docs/design.md, "Compiled Python")."""

    def __init__(self, t_s: float, k: int, roll_deg: float, pitch_deg: float, yaw_deg: float, imu_new: int,
                 height_sonar_m: float, height_ir_m: float, code_1: int, code_2: int, code_3: int, code_4: int,
                 vdd_v: float, ref_roll_deg: float, ref_pitch_deg: float, ref_yaw_rate_dps: float,
                 ref_height_m: float, x_m: float, y_m: float, z_m: float, roll_true_deg: float,
                 pitch_true_deg: float, yaw_true_deg: float, omega_1_rad_s: float, omega_2_rad_s: float,
                 omega_3_rad_s: float, omega_4_rad_s: float, mode: int, flags: int, z_est_m: float,
                 out_code_1: int, out_code_2: int, out_code_3: int, out_code_4: int, t_pwm_applied_s: float,
                 latency_pwm_ms: float, latency_pc_ms: float, rc_valid: int, imu_status: int, sonar_status: int,
                 ir_status: int, telemetry: list | None = None) -> None:
        self.t_s = t_s
        self.k = k
        self.roll_deg = roll_deg
        self.pitch_deg = pitch_deg
        self.yaw_deg = yaw_deg
        self.imu_new = imu_new
        self.height_sonar_m = height_sonar_m
        self.height_ir_m = height_ir_m
        self.code_1 = code_1
        self.code_2 = code_2
        self.code_3 = code_3
        self.code_4 = code_4
        self.vdd_v = vdd_v
        self.ref_roll_deg = ref_roll_deg
        self.ref_pitch_deg = ref_pitch_deg
        self.ref_yaw_rate_dps = ref_yaw_rate_dps
        self.ref_height_m = ref_height_m
        self.x_m = x_m
        self.y_m = y_m
        self.z_m = z_m
        self.roll_true_deg = roll_true_deg
        self.pitch_true_deg = pitch_true_deg
        self.yaw_true_deg = yaw_true_deg
        self.omega_1_rad_s = omega_1_rad_s
        self.omega_2_rad_s = omega_2_rad_s
        self.omega_3_rad_s = omega_3_rad_s
        self.omega_4_rad_s = omega_4_rad_s
        self.mode = mode
        self.flags = flags
        self.z_est_m = z_est_m
        self.out_code_1 = out_code_1
        self.out_code_2 = out_code_2
        self.out_code_3 = out_code_3
        self.out_code_4 = out_code_4
        self.t_pwm_applied_s = t_pwm_applied_s
        self.latency_pwm_ms = latency_pwm_ms
        self.latency_pc_ms = latency_pc_ms
        self.rc_valid = rc_valid
        self.imu_status = imu_status
        self.sonar_status = sonar_status
        self.ir_status = ir_status
        self.telemetry: list = telemetry if telemetry is not None else []

    def __repr__(self) -> str:
        return "FlightRow(" + ", ".join(f"{name}={getattr(self, name)!r}" for name in ROW_FIELDS) + ")"


# the columns of a row, in the constructor's order (the flight CSV's and columns()'s order)
ROW_FIELDS: tuple[str, ...] = (
    "t_s", "k", "roll_deg", "pitch_deg", "yaw_deg", "imu_new", "height_sonar_m", "height_ir_m",
    "code_1", "code_2", "code_3", "code_4", "vdd_v", "ref_roll_deg", "ref_pitch_deg", "ref_yaw_rate_dps",
    "ref_height_m", "x_m", "y_m", "z_m", "roll_true_deg", "pitch_true_deg", "yaw_true_deg",
    "omega_1_rad_s", "omega_2_rad_s", "omega_3_rad_s", "omega_4_rad_s", "mode", "flags", "z_est_m",
    "out_code_1", "out_code_2", "out_code_3", "out_code_4", "t_pwm_applied_s", "latency_pwm_ms",
    "latency_pc_ms", "rc_valid", "imu_status", "sonar_status", "ir_status",
)

# the int fields of a row (FlightRow's annotations); the rest are floats
ROW_INT_FIELDS: frozenset[str] = frozenset((
    "k", "imu_new", "code_1", "code_2", "code_3", "code_4", "mode", "flags", "out_code_1", "out_code_2",
    "out_code_3", "out_code_4", "rc_valid", "imu_status", "sonar_status", "ir_status"))

# telemetry positions (firmware.controller.OUTPUT_FIELDS) the rows read
_T_REF_ROLL: Final[int] = OUT_INDEX["ref_roll_q20"]
_T_REF_PITCH: Final[int] = OUT_INDEX["ref_pitch_q20"]
_T_REF_RATE: Final[int] = OUT_INDEX["ref_yawrate_q16"]
_T_REF_Z: Final[int] = OUT_INDEX["ref_z_q16"]
_T_MODE: Final[int] = OUT_INDEX["mode"]
_T_FLAGS: Final[int] = OUT_INDEX["flags"]
_T_Z: Final[int] = OUT_INDEX["z_q16"]


HOT_START_HOLD_S: Final[float] = 1.0   # an in-air start holds the vehicle this long (Emulation)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Emulation:
    def __init__(self, params=None, effects=None, seed: int = 0, mclk_hz: int = 32_000_000,
                 initial: str = "ground", initial_height_m: float = 0.0, sticks=None, references=None,
                 wind=None, disturbance=None, *, plant_dt_s: float = DEFAULT_PLANT_DT_S,
                 imu_phase_s: float = DEFAULT_IMU_PHASE_S, config: TaskConfig | None = None,
                 controller: Controller | None = None, trace_bytes: bool = False,
                 pc_baud: int | None = None, imu_device=None, pc_device=None, rc_device=None,
                 rc_loss: Sequence[tuple[float, float]] = (), fast_plant: bool = True,
                 start_firmware: bool = True, record_devices: bool = False, keep_trace: bool = True,
                 keep_uart_log: bool = True) -> None:
        from plant.effects import Effects
        from plant.model import initial_state
        from plant.params import load_params

        if initial not in ("ground", "hover"):
            raise InputError(f"initial must be 'ground' or 'hover', got {initial!r}")
        if sticks is not None and references is not None:
            raise InputError("give sticks or references, not both")
        self.params = P = params if params is not None else load_params()
        self.effects = fx = effects if effects is not None else Effects()
        self.seed = seed
        # keep_trace=False: the firmware's event trace not recorded; keep_uart_log=False: no UART
        # byte kept in uart_log (a campaign flight reads neither; the flight is the same)
        if pc_baud is None:
            b = Board(mclk_hz, trace_bytes=trace_bytes, keep_trace=keep_trace, keep_uart_log=keep_uart_log)
        else:
            b = Board(mclk_hz, trace_bytes=trace_bytes, pc_baud=pc_baud, keep_trace=keep_trace,
                      keep_uart_log=keep_uart_log)
        self.board = b
        # start_firmware=False: the board without the flight firmware (a binary runs on its
        # blocks: quadhil/arm_emulation.py)
        self.firmware: FlightFirmware | None = load_flight_firmware(b, controller, config) if start_firmware else None
        fw = self.firmware
        tb = b.tb
        self.tb = tb
        self.plant = make_plant(P, fx, initial_state(P, initial, initial_height_m), tb, b.sched,
                                _callable(wind, "force_n"), _callable(disturbance, "torque_nm"),
                                plant_dt_s=plant_dt_s, fast_plant=fast_plant)
        if initial == "hover":
            # An in-air start is a hot start: the vehicle is held in place (position and velocity;
            # as on a test stand that leaves it free to turn) for HOT_START_HOLD_S while the
            # firmware powers up, gets its first height readings, arms, and its height estimate,
            # references and integrators settle on the hover; then it flies free. Without it the
            # firmware would arm in mid-air with no height yet, and the flight would begin with
            # its start-up transient.
            self.plant.hold_until = tb.cycles(HOT_START_HOLD_S)
        rng = device_rngs(seed)
        imu, self.sonar, self.ir = make_sensors(self.plant, rng, tb, fx, imu_phase_s)
        self.imu: Any = imu_device if imu_device is not None else imu
        # record_devices: every answer of the non-UART devices kept for the capture, so that a
        # replay places each input where it was taken (hil/device_log.py)
        self.devices: Any = None
        if record_devices:
            from hil.device_log import DeviceRecorder

            self.devices = DeviceRecorder()
        wrap = _Wrap(self.devices)
        b.attach_imu(self.imu)
        b.attach_sonar(wrap.i2c("sonar", self.sonar))
        b.attach_ir(wrap.analog("ir", self.ir))
        if pc_device is not None:
            b.attach_pc(pc_device)
        self.rc: Any = None
        if sticks is not None or rc_device is not None:
            self.rc = rc_device if rc_device is not None else _make_rc(sticks, rng[3], tb, rc_loss)
            for i in range(5):
                b.attach_rc(i + 1, wrap.pin(f"rc{i + 1}", self.rc.channel(i + 1) if hasattr(self.rc, "channel")
                                            else self.rc[i]))
        self.power_boards: list[PowerBoard] = _attach_power_boards(b, P, self.plant, rng[4:8], tb, wrap)
        if fw is not None:
            if references is not None:
                fw.attach_feed(ReferenceFeed(_callable(references, "at")))
            fw.attach_probe(self._on_cycle)
        # (t_apply, codes) of the last PWM updates, from the cycles' records: the rows' codes
        # (a list read natively; its last PWM_HISTORY entries count, trimmed in blocks)
        self._pwm_hist: list[tuple[int, tuple[int, ...]]] = [(0, (0, 0, 0, 0))]
        self._ir_mm: dict[int, int] = {}       # ir_code_to_mm (interpreted) of the codes seen
        self._rows: list[FlightRow] = []
        self.diverged: Diverged | None = None   # set when the plant left the model's domain
        # the MTi-G's angles of the last frame that arrived (held in the rows of cycles without one)
        self._roll = 0.0
        self._pitch = 0.0
        self._yaw = 0.0
        self._sonar_samples: deque[tuple[int, float]] = deque()
        self.vdd_v = float(P.VDD)
        self.sample_offset: int = b.uart["UART0"].line_byte_cycles
        self._hz: int = tb.mclk_hz
        # the row's codes are those in force at its midpoint, t_row + half a period
        self._half: int = (fw.period if fw is not None else tb.cycles(CONTROL_PERIOD_S)) // 2

    # ------------------------------------------------------------------ the firmware's probe
    def _on_cycle(self, rec: CycleRecord) -> None:
        if rec.t_pwm_applied >= 0:
            hist = self._pwm_hist
            if len(hist) >= 2 * PWM_HISTORY:
                del hist[:len(hist) - PWM_HISTORY]
            hist.append((rec.t_pwm_applied, rec.codes))
        if rec.sonar_status == _NEW and rec.t_sonar_ping >= 0:
            self._sonar_samples.append((rec.t_sonar_ping, rec.sonar_cm / 100.0))
        # the row's codes are those in force at its midpoint, t_row + 5 ms: the previous
        # cycle's (applied within 2 ms of t_row), long known when this cycle's telemetry ends
        rows = self._rows
        rows.append(self._row(rec, self._row_time(rec), self._half))
        if self._sonar_samples:
            self._place_sonar(rows)

    def _row_time(self, r: CycleRecord) -> int:
        return r.t_frame_start + self.sample_offset if r.imu_status == _NEW else r.t_frame_start

    def _codes_at(self, t: int) -> tuple[int, ...]:
        hist = self._pwm_hist
        first = len(hist) - PWM_HISTORY if len(hist) > PWM_HISTORY else 0
        codes = hist[first][1]
        for i in range(first, len(hist)):
            item = hist[i]
            if item[0] <= t:
                codes = item[1]
            else:
                break
        return codes

    def _row(self, r: CycleRecord, t_row: int, half: int) -> FlightRow:
        hz = self._hz
        tel: list[int] = r.telemetry
        imu_new = r.imu_status == _NEW
        if imu_new:
            self._roll = r.roll_q20 / 1048576.0
            self._pitch = r.pitch_q20 / 1048576.0
            self._yaw = r.yaw_q20 / 1048576.0
        tr = self.plant.at(t_row)        # the instant the MTi-G sampled: usually already asked
        codes = self._codes_at(t_row + half)
        ir_m = _NAN
        if r.ir_status == _NEW:
            code = r.ir_code
            known = self._ir_mm.get(code)
            if known is None:
                mm = ir_code_to_mm(code)
                self._ir_mm[code] = mm
            else:
                mm = known
            ir_m = mm / 1000.0 if mm > 0 else _NAN
        if tel:
            ref_roll = tel[_T_REF_ROLL] / 1048576.0
            ref_pitch = tel[_T_REF_PITCH] / 1048576.0
            ref_rate = tel[_T_REF_RATE] / 65536.0
            ref_z = tel[_T_REF_Z] / 65536.0
            mode = tel[_T_MODE]
            flags = tel[_T_FLAGS]
            z_est = tel[_T_Z] / 65536.0
        else:
            ref_roll = ref_pitch = ref_rate = ref_z = z_est = 0.0
            mode = flags = 0
        omega = tr.omega_rad_s
        out = r.codes
        t_fs = r.t_frame_start
        t_pwm = r.t_pwm_applied
        return FlightRow(
            t_row / hz, r.k, self._roll, self._pitch, self._yaw, 1 if imu_new else 0,
            _NAN, ir_m, codes[0], codes[1], codes[2], codes[3], self.vdd_v,
            ref_roll, ref_pitch, ref_rate, ref_z,
            tr.x_m, tr.y_m, tr.z_m, tr.roll_rad * DEG, tr.pitch_rad * DEG, tr.yaw_rad * DEG,
            omega[0], omega[1], omega[2], omega[3],
            mode, flags, z_est, out[0], out[1], out[2], out[3],
            t_pwm / hz, (t_pwm - t_fs) * 1000.0 / hz, (r.t_pc_end - t_fs) * 1000.0 / hz,
            1 if r.rc_status == _NEW else 0, r.imu_status, r.sonar_status, r.ir_status, tel)

    def _place_sonar(self, rows: list[FlightRow]) -> None:
        """Put each SONAR reading in the row whose interval holds its ping instant (the reading
        arrives ~70 ms after the ping: search back from the newest row)."""
        if not rows:
            return
        hz = self._hz
        horizon = rows[-1].t_s + CONTROL_PERIOD_S + 0.0001     # the newest row's interval, and 0.1 ms
        samples = self._sonar_samples
        while samples:
            t_ping, d = samples[0]
            ts = t_ping / hz
            if ts > horizon:
                break
            samples.popleft()
            i = len(rows) - 1
            while i > 0 and rows[i].t_s > ts:
                i -= 1
            if rows[i].t_s <= ts:
                rows[i].height_sonar_m = d if d > 0 else _NAN

    # ------------------------------------------------------------------ running
    def run(self, duration_s: float, progress=None) -> list[FlightRow]:
        """Advance the whole machine by duration_s; returns the rows of every cycle completed so
        far (all of them, from the start). progress(t_done_s, t_total_s) is called every 1 s."""
        if not (duration_s >= 0 and math.isfinite(duration_s)):
            raise InputError(f"duration must be a non-negative number of seconds, got {duration_s!r}")
        b = self.board
        t_end = b.now + self.tb.cycles(duration_s)
        hz = self._hz
        chunk = hz
        t = b.now
        old = gc.get_threshold()
        raised = old[0] < RUN_GC_GEN0
        if raised:
            gc.set_threshold(RUN_GC_GEN0, old[1], old[2])
        try:
            while t < t_end:
                t = min(t + chunk, t_end)
                b.run_until(t)
                if progress is not None:
                    progress((t / hz), t_end / hz)
        except Diverged as exc:
            # the flight ends here: the rows so far are the record of it (summary: "diverged")
            self.diverged = exc
        finally:
            # put back what was there, unless someone else changed it meanwhile (another run)
            if raised and gc.get_threshold()[0] == RUN_GC_GEN0:
                gc.set_threshold(*old)
        return self._rows

    @property
    def rows(self) -> list[FlightRow]:
        return self._rows

    @property
    def trace(self) -> Any:
        return self.board.trace

    @property
    def uart_log(self) -> Any:
        return self.board.uart_log

    def summary_counters(self) -> dict[str, int]:
        c = self.board.counters()
        c["plant_steps"] = self.plant.steps
        c["rows"] = len(self._rows)
        # which implementation ran (docs/speed.md): the C fast paths give the same bytes, but a
        # user comparing real-time factors wants to know
        from firmware.fastpath import CController

        fw = self.firmware
        c["native_controller"] = int(fw is not None and isinstance(fw.ctrl, CController))
        c["native_plant"] = int(self.plant.interp is not interpolate)
        return c

    def snapshot(self) -> "Emulation":
        """An independent copy of the whole machine at this instant (MCU, firmware, devices with
        their random generators, plant, rows, trace, logs): running the copy gives exactly what
        running this one would. For what-if runs and replays from a point. The parameter set and
        the effects are immutable and shared. A live link (a real serial port) cannot be copied."""
        from firmware.scheduler import deepcopy_machine

        memo: dict[int, Any] = {id(self.params): self.params, id(self.effects): self.effects}
        # the C plant's functions (plant.native: builtins bound to a capsule of constants and a memo
        # keyed by content) hold no state of this machine: shared, as a Python closure would be
        for fn in (self.plant.step, self.plant.interp):
            memo[id(fn)] = fn
        try:
            return deepcopy_machine(self, memo)
        except TypeError as exc:
            raise RuntimeError(f"snapshot: part of this machine cannot be copied ({exc}); "
                               "a live link or an open file attached?") from exc

    def columns(self, rows: list[FlightRow] | None = None) -> dict[str, np.ndarray]:
        """The rows as flight-CSV columns (docs/flight-csv.md names, plus the extras)."""
        rows = self._rows if rows is None else rows
        if not rows:
            return {name: np.array([]) for name in ROW_FIELDS}
        # one list per column of native attribute reads (compiled: a generic getattr per value
        # through operator.attrgetter cost ~1.5x as much, docs/speed.md), each made an array of
        # its field's type (ROW_INT_FIELDS int64, the rest float64: what np.array would find in
        # the values, without looking)
        cols: dict[str, list] = {
            "t_s": [r.t_s for r in rows],
            "k": [r.k for r in rows],
            "roll_deg": [r.roll_deg for r in rows],
            "pitch_deg": [r.pitch_deg for r in rows],
            "yaw_deg": [r.yaw_deg for r in rows],
            "imu_new": [r.imu_new for r in rows],
            "height_sonar_m": [r.height_sonar_m for r in rows],
            "height_ir_m": [r.height_ir_m for r in rows],
            "code_1": [r.code_1 for r in rows],
            "code_2": [r.code_2 for r in rows],
            "code_3": [r.code_3 for r in rows],
            "code_4": [r.code_4 for r in rows],
            "vdd_v": [r.vdd_v for r in rows],
            "ref_roll_deg": [r.ref_roll_deg for r in rows],
            "ref_pitch_deg": [r.ref_pitch_deg for r in rows],
            "ref_yaw_rate_dps": [r.ref_yaw_rate_dps for r in rows],
            "ref_height_m": [r.ref_height_m for r in rows],
            "x_m": [r.x_m for r in rows],
            "y_m": [r.y_m for r in rows],
            "z_m": [r.z_m for r in rows],
            "roll_true_deg": [r.roll_true_deg for r in rows],
            "pitch_true_deg": [r.pitch_true_deg for r in rows],
            "yaw_true_deg": [r.yaw_true_deg for r in rows],
            "omega_1_rad_s": [r.omega_1_rad_s for r in rows],
            "omega_2_rad_s": [r.omega_2_rad_s for r in rows],
            "omega_3_rad_s": [r.omega_3_rad_s for r in rows],
            "omega_4_rad_s": [r.omega_4_rad_s for r in rows],
            "mode": [r.mode for r in rows],
            "flags": [r.flags for r in rows],
            "z_est_m": [r.z_est_m for r in rows],
            "out_code_1": [r.out_code_1 for r in rows],
            "out_code_2": [r.out_code_2 for r in rows],
            "out_code_3": [r.out_code_3 for r in rows],
            "out_code_4": [r.out_code_4 for r in rows],
            "t_pwm_applied_s": [r.t_pwm_applied_s for r in rows],
            "latency_pwm_ms": [r.latency_pwm_ms for r in rows],
            "latency_pc_ms": [r.latency_pc_ms for r in rows],
            "rc_valid": [r.rc_valid for r in rows],
            "imu_status": [r.imu_status for r in rows],
            "sonar_status": [r.sonar_status for r in rows],
            "ir_status": [r.ir_status for r in rows],
        }
        return {name: np.array(cols[name], dtype=np.int64 if name in ROW_INT_FIELDS else np.float64)
                for name in ROW_FIELDS}

    def telemetry_columns(self, rows: list[FlightRow] | None = None) -> dict[str, np.ndarray]:
        """Every telemetry field of the controller (firmware.controller.OUTPUT_FIELDS, raw ints in
        their documented Q formats), one value per row."""
        from firmware.controller import OUTPUT_FIELDS

        rows = self._rows if rows is None else rows
        arr = np.array([r.telemetry if r.telemetry else [0] * len(OUTPUT_FIELDS) for r in rows], dtype=np.int64)
        if arr.size == 0:
            return {name: np.zeros(0, dtype=np.int64) for name in OUTPUT_FIELDS}
        return {name: arr[:, i] for i, name in enumerate(OUTPUT_FIELDS)}


# ---------------------------------------------------------------------- helpers
def make_plant(P: Any, fx: Any, state: Sequence[float] | np.ndarray, tb: Any, sched: Any = None,
               wind: Push3 | None = None, disturbance: Push3 | None = None, *,
               plant_dt_s: float = DEFAULT_PLANT_DT_S, fast_plant: bool = True) -> LazyPlant:
    """The plant as the devices' TruthSource, on time base tb: the C twins of the RK4 step and of
    the interpolation when they build and check out bit-identical (plant/native.py), else the
    Python; fast_plant=False forces the Python."""
    from plant.model import make_stepper

    dt_cycles = tb.cycles(plant_dt_s)
    if dt_cycles <= 0:
        raise InputError(f"plant_dt_s must be > 0, got {plant_dt_s!r}")
    stepper = interp = None
    if fast_plant:
        from plant import native

        stepper, interp = native.make_stepper(P, fx), native.make_interpolator()
    motor: Motor = motor_constants(P, fx)
    return LazyPlant(stepper or make_stepper(P, fx), state, dt_cycles, tb.mclk_hz, float(P.VDD), sched,
                     wind, disturbance, motor, interp)


def device_rngs(seed: int) -> list[np.random.Generator]:
    """One generator per device, spawned from SeedSequence(seed) in a fixed order: IMU, SONAR,
    IR, RC receiver, the four power boards."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(8)]


def _callable(obj: Any, method: str) -> Any:
    if obj is None:
        return None
    if hasattr(obj, method):
        return getattr(obj, method)
    if callable(obj):
        return obj
    raise InputError(f"{type(obj).__name__} is neither callable nor has .{method}()")


def make_sensors(plant: Any, rng: list[np.random.Generator], tb: Any, fx: Any,
                 imu_phase_s: float = DEFAULT_IMU_PHASE_S) -> tuple[Any, Any, Any]:
    """The MTi-G, the SRF08 and the Sharp IR looking at the plant, on device_rngs' streams (the
    Emulation's and bench HIL's sensors)."""
    from peripherals.sharp_ir import SharpGP2D12
    from peripherals.srf08 import SRF08
    from peripherals.xsens_mtig import MTiG

    return (MTiG(plant, rng[0], timebase=tb, phase_s=imu_phase_s, effects=fx),
            SRF08(plant, rng[1], timebase=tb), SharpGP2D12(plant, rng[2], timebase=tb))


def _make_rc(sticks, rng, tb, loss):
    from peripherals.rc_receiver import RcReceiver

    return RcReceiver(sticks, rng, timebase=tb, loss=list(loss))


class _Wrap:
    """The devices as attached: themselves, or their recording proxies (hil/device_log.py)."""

    def __init__(self, recorder: Any) -> None:
        self.rec = recorder

    def analog(self, name: str, device: Any) -> Any:
        return device if self.rec is None else self.rec.analog(name, device)

    def i2c(self, name: str, device: Any) -> Any:
        return device if self.rec is None else self.rec.i2c(name, device)

    def pin(self, name: str, source: Any) -> Any:
        return source if self.rec is None else self.rec.pin(name, source)


def _attach_power_boards(board: Board, P: Any, plant: LazyPlant, rngs: Any, tb: Any,
                         wrap: _Wrap | None = None) -> list[PowerBoard]:
    """The four motor power boards: PWM sinks on TIM6..9 driving the plant's motors, current
    sense on ADC 1..4, the TD310 alarms on the OC pins. (They take no randomness; rngs are
    reserved for them.)"""
    wrap = wrap or _Wrap(None)
    boards = []
    for i in range(1, 5):
        pb = PowerBoard(plant, i, P, timebase=tb, load=plant)
        board.attach_motor(i, pb)
        board.attach_current_sense(i, wrap.analog(f"isense{i}", pb.current_sense))
        board.attach_oc_alarm(i, wrap.pin(f"oc{i}", pb.alarm))          # bus.PinSource on its pins.OC_PINS pin
        boards.append(pb)
    return boards
