"""The controller flying the plant (plant.model.Plant) at 10 ms with the ~12 ms pipeline delay.

Targets (thesis ch. 10; docs/facts.md): roll and pitch error < 1 deg static, yaw < 2 deg static and
< 4 deg tracking, height error about 2 cm holding about 10 cm, with 1 cm / ADC-code sensor
resolution and IMU noise. The sensors here are simple stand-ins (the device models live in
peripherals/); the loop is what the gains were designed for (docs/controller.md, "Gains").
"""

from __future__ import annotations

import math
import random

import numpy as np

from firmware.control.consts import ADC_FULL, GP2D12_MV_CM, IR_VREF_MV
from firmware.controller import DESCENT, F_GROUND_IDLE, FLY, ControllerInputs, Controller
from plant.effects import Effects
from plant.model import IDX, Plant, ground_state, hover_state
from plant.params import load_params

DELAY_MS = 12          # IMU frame start -> new PWM codes (thesis ch. 9.3 pipeline)
_MV = np.array([mv for mv, _ in GP2D12_MV_CM][::-1], dtype=float)
_INV_D = np.array([1 / cm for _, cm in GP2D12_MV_CM][::-1])


def ir_code(slant_m: float) -> int:
    """GP2D12 stand-in: the datasheet curve (interpolated in 1/d), folded back below 10 cm."""
    cm = max(slant_m * 100, 0.5)
    mv = 2450 * cm / 10 if cm < 10 else float(np.interp(1 / cm, _INV_D, _MV))
    return max(0, min(ADC_FULL, round(mv * ADC_FULL / IR_VREF_MV)))


def rc_for(z_ref_m: float, yaw_rate_stick_us: int = 1500) -> list[int]:
    return [1500, 1500, 1000 + round(z_ref_m * 1000), yaw_rate_stick_us, 2000]


def fly(seconds: float, rc_of_t, seed: int = 1, z0: float = 0.10, imu_noise_deg: float = 0.05,
        rc_dropout: tuple[float, float] | None = None, effects: tuple[str, ...] = (),
        torque_of_t=None):
    """Returns per-cycle arrays: t, roll, pitch, yaw (deg, true), z (m, true), outputs.

    effects: plant effects (docs/effects.md, as `--effect`); torque_of_t: t -> body torque (N m)."""
    rng = random.Random(seed)
    P = load_params()
    plant = Plant(P, Effects.parse(list(effects)), dt=1e-3)
    plant.reset(hover_state(P, z0) if z0 > 0 else ground_state(P))
    ctl = Controller()
    vdd = P.VDD
    pending: list[list[int]] = [[0, 0, 0, 0], [0, 0, 0, 0]]   # codes of cycles k-2, k-1
    log = []
    slants: list[float] = []
    n = round(seconds * 100)
    for k in range(n):
        t = k / 100
        s = plant.state_list
        roll, pitch, yaw = (math.degrees(s[IDX[a]]) for a in ("phi", "theta", "psi"))
        yaw = (yaw + 180) % 360 - 180
        slant = s[IDX["z"]] / max(math.cos(s[IDX["phi"]]) * math.cos(s[IDX["theta"]]), 0.2)
        slants.append(slant)
        rc = rc_of_t(t)
        if k < 2:                      # arm with the throttle low (ARM_THR_MAX), then the stick
            rc = rc[:2] + [min(rc[2], 1100)] + rc[3:]
        rc_ok = not (rc_dropout and rc_dropout[0] <= t < rc_dropout[1])
        inp = ControllerInputs(
            imu_status=1,
            roll_q20=round((roll + rng.gauss(0, imu_noise_deg)) * (1 << 20)),
            pitch_q20=round((pitch + rng.gauss(0, imu_noise_deg)) * (1 << 20)),
            yaw_q20=round((((yaw + rng.gauss(0, imu_noise_deg)) + 180) % 360 - 180) * (1 << 20)),
            # the SRF08 reports no less than ~3 cm (its minimum range) sitting on the ground; a
            # reading, every 7th cycle, is of the ranging started 7 cycles before (its ping)
            sonar_status=1 if k % 7 == 0 else 0, sonar_cm=max(3, round(slants[max(k - 7, 0)] * 100)),
            ir_status=1 if k % 4 == 0 else 0, ir_code=ir_code(slant),
            rc_status=1 if (k % 2 == 0 and rc_ok) else 0,
            rc1_us=rc[0], rc2_us=rc[1], rc3_us=rc[2], rc4_us=rc[3], rc5_us=rc[4],
            vdd_mv=round(vdd * 1000))
        out = ctl.step(inp)
        # codes of cycle k-2 until t + 2 ms, then those of cycle k-1 (each lands 12 ms after its frame)
        old, prev = pending
        v_old = [vdd * c / 255 for c in old]
        v_prev = [vdd * c / 255 for c in prev]
        tq = torque_of_t(t) if torque_of_t else None
        plant.advance(v_old, (DELAY_MS - 10) / 1000, ext_torque_nm=tq)
        plant.advance(v_prev, (20 - DELAY_MS) / 1000, ext_torque_nm=tq)
        pending = [prev, list(out.codes)]
        log.append((t, roll, pitch, yaw, s[IDX["z"]], out))
    return log


def _err_deg(a: float, b: float) -> float:
    return (a - b + 180) % 360 - 180


def test_hover_at_10cm_meets_the_thesis_static_errors():
    log = fly(8.0, lambda t: rc_for(0.10))
    tail = [r for r in log if r[0] >= 4.0]
    assert all(r[5].mode == FLY for r in tail)
    roll = max(abs(r[1]) for r in tail)
    pitch = max(abs(r[2]) for r in tail)
    yaw0 = tail[0][5].ref_yaw_q20 / (1 << 20)
    yaw = max(abs(_err_deg(r[3], yaw0)) for r in tail)
    z_err = [r[4] - 0.10 for r in tail]
    z_rms = math.sqrt(sum(e * e for e in z_err) / len(z_err))
    assert roll < 1.0 and pitch < 1.0, (roll, pitch)
    assert yaw < 2.0, yaw
    assert z_rms < 0.02 and abs(sum(z_err) / len(z_err)) < 0.01, z_rms


def test_yaw_rate_reference_is_tracked_within_4_deg_across_the_wrap():
    # 45 deg/s for 8 s: the yaw reference wraps +/-180 twice
    log = fly(10.0, lambda t: rc_for(0.3, 1500 + (250 if t >= 1.0 else 0)), z0=0.3)
    tail = [r for r in log if r[0] >= 3.0]
    assert all(r[5].mode == FLY for r in tail)
    errs = [abs(_err_deg(r[3], r[5].ref_yaw_q20 / (1 << 20))) for r in tail]
    assert max(errs) < 4.0, max(errs)
    refs = [r[5].ref_yaw_q20 / (1 << 20) for r in tail]
    assert max(refs) > 170 and min(refs) < -170      # it really crossed the wrap


def test_rc_loss_gives_a_controlled_descent_to_the_ground():
    log = fly(8.0, lambda t: rc_for(0.5), z0=0.5, rc_dropout=(1.0, 100.0))
    modes = [r[5].mode for r in log]
    assert DESCENT in modes
    first = modes.index(DESCENT)
    # RC frames come every 2 cycles; lost means > 10 cycles (100 ms) without one
    assert 1.09 <= log[first][0] <= 1.13
    descent = [r for r in log[first:] if r[5].mode == DESCENT]
    z = [r[4] for r in descent]
    vz = np.diff(z) * 100
    assert vz.min() > -0.4            # no free fall: at most 0.4 m/s down (DESCENT_RATE 0.2)
    assert abs(np.mean(vz[50:-20]) + 0.2) < 0.05      # the descent follows 200 mm/s
    assert log[-1][4] < 0.05          # reached the ground, motors off
    assert log[-1][5].codes == (0, 0, 0, 0)


def test_armed_on_the_ground_idles_then_takes_off_to_10cm():
    # throttle down for 2 s (height reference 0), then 10 cm
    log = fly(8.0, lambda t: rc_for(0.0 if t < 2.0 else 0.10), z0=0.0)
    ground = [r for r in log if 0.1 <= r[0] < 2.0]
    assert all(r[5].mode == FLY and r[5].flags & F_GROUND_IDLE and r[5].codes == (0, 0, 0, 0)
               for r in ground)
    assert all(r[4] == 0.0 for r in ground)
    tail = [r for r in log if r[0] >= 5.0]
    assert all(not r[5].flags & F_GROUND_IDLE for r in tail)
    z_err = [r[4] - 0.10 for r in tail]
    assert max(abs(e) for e in z_err) < 0.02
    # the take-off: no overshoot beyond 5 cm above the reference
    assert max(r[4] for r in log) < 0.15
