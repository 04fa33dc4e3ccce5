"""Loop margins of the tunable gains: the check behind the defaults (docs/controller.md "Gains").

    python -m firmware.control.gains        # margins of the default tunables

Each loop is modelled as the thesis's simplified plant (ch. 4.1: the angular and vertical
accelerations are the commanded ones, x Ixx or m, near hover) behind the motor pole of eq. 3.50
and a pure delay:

    L(s) = C(s) * a / (s + a) * exp(-s T) / s^2,   C(s) = KP + KI / s + KD s / (1 + s Tf)

a = -A_P = 22.5 1/s (the linearised motor, eq. 3.50); T = 12 ms (IMU frame start to new PWM,
thesis ch. 9.3) + 5 ms (half the 10 ms sample-and-hold). The height loop adds ~100 ms for the
SONAR it flies on near the ground: an echo describes the instant of its ping, ~70 ms before
the reading arrives (the SRF08 needs 65 ms to range, read every 7th cycle), and a reading is
then used for ~70 ms, on average half of that. The
derivative on the measurement changes the response to the reference, not the loop gain, so the
margins are those of C(s) as written.
"""

from __future__ import annotations

import math

import numpy as np

from firmware import tunables

MOTOR_POLE = 22.45          # -A_P, 1/s (eq. 3.50 with the thesis parameter set)
DELAY_S = 0.012 + 0.005     # pipeline + half a sample
HEIGHT_SENSOR_DELAY_S = 0.100   # the reading held, without the observer (ZOBS_ON = 0)
SONAR_EVERY = 7             # cycles between SRF08 readings (firmware/tasks.py TaskConfig.sonar_every)


_W = np.logspace(-2, 3, 200_000)


def margins(kp: float, ki: float, kd: float, tf_s: float, delay_s: float = DELAY_S,
            a: float = MOTOR_POLE) -> dict[str, float]:
    """Crossover (rad/s), phase margin (deg) and gain margin (dB) of the loop above."""
    s = 1j * _W
    L = (kp + ki / s + kd * s / (1 + s * tf_s)) * a / (s + a) * np.exp(-s * delay_s) / s ** 2
    return _margins_of(L)


def observer_loop(kp: float, ki: float, kd: float, tf_s: float, l1: float, l2: float, l3: float,
                  period_s: float, lag_s: float, delay_s: float = DELAY_S, a: float = MOTOR_POLE,
                  w: np.ndarray = _W) -> np.ndarray:
    """L(jw) of the height loop flown on the height observer (control/zobs.py), broken at the
    commanded acceleration u.

    The observer's corrections, L1, L2, L3 once per reading every period_s, are taken as
    continuous ones of L/period_s (an average: the hold between readings is neglected); the
    reading y describes z lag_s before, and is compared with the estimate of then:

        zhat = (am / s^2 + H D z) / (1 + H D),  H = (l1 s^2 + l2 s + l3) / (period s^3),  D = e^{-s lag}
        vhat = s zhat - (l1 / period) D (z - zhat)

    with am = a / (s + a) e^{-s dt} u (the observer's motor model, fed last cycle's command) and
    z = a / (s + a) e^{-s T} / s^2 u (the plant). The PID acts on them: u = -(KP + KI / s) zhat -
    KD / (1 + s Tf) vhat. With a perfect model (am / s^2 = z) zhat = z whatever the gains, and L
    is that of margins() with no sensor delay: the observer takes the SONAR's 70 ms out of the
    loop; what is left is the model's error (here its 10 ms input delay against the 17 ms).
    """
    s = 1j * w
    m = a / (s + a)
    z = m * np.exp(-s * delay_s) / s ** 2
    am = m * np.exp(-s / 100.0)
    H = (l1 * s ** 2 + l2 * s + l3) / (period_s * s ** 3)
    D = np.exp(-s * lag_s)
    zhat = (am / s ** 2 + H * D * z) / (1 + H * D)
    vhat = s * zhat - (l1 / period_s) * D * (z - zhat)
    return (kp + ki / s) * zhat + kd / (1 + s * tf_s) * vhat


def _margins_of(L: np.ndarray, w: np.ndarray = _W) -> dict[str, float]:
    mag = np.abs(L)
    phase = np.unwrap(np.angle(L))
    ic = int(np.argmax(mag < 1.0))                  # first crossing of |L| = 1 going up in w
    pm = math.degrees(phase[ic]) + 180.0
    pm = (pm + 180.0) % 360.0 - 180.0
    # phase crossover: where the phase passes -180 deg (mod 360) above the gain crossover
    k = (phase[ic:] + np.pi) / (2 * np.pi)
    cross = np.nonzero(np.diff(np.floor(k)) != 0)[0]
    gm = -20 * math.log10(mag[ic + cross[0]]) if cross.size else math.inf
    return {"crossover_rad_s": float(w[ic]), "phase_margin_deg": pm, "gain_margin_db": gm}


def loop_margins(params: list[int] | None = None) -> dict[str, dict[str, float]]:
    """Margins of the four loops for a raw parameter array (default: the tunables' defaults)."""
    p = params if params is not None else tunables.defaults()
    by = tunables.BY_NAME

    def v(name: str) -> float:
        return by[name].to_value(p[by[name].id])

    out = {}
    for loop in ("ROLL", "PITCH", "YAW"):
        out[loop.lower()] = margins(v(f"KP_{loop}"), v(f"KI_{loop}"), v(f"KD_{loop}"),
                                    v(f"TF_{loop}") / 1000)
    gz = (v("KP_Z"), v("KI_Z"), v("KD_Z"), v("TF_Z") / 1000)
    if v("ZOBS_ON"):
        # on the SRF08 near the ground: a reading every SONAR_EVERY cycles, of SONAR_LAG cycles before
        out["z"] = _margins_of(observer_loop(*gz, v("ZOBS_L1"), v("ZOBS_L2"), v("ZOBS_L3"),
                                             SONAR_EVERY / 100.0, v("SONAR_LAG") / 100.0))
    else:
        out["z"] = margins(*gz, DELAY_S + HEIGHT_SENSOR_DELAY_S)
    return out


if __name__ == "__main__":
    for loop, m in loop_margins().items():
        print(f"{loop:<6} crossover {m['crossover_rad_s']:.2f} rad/s  phase margin "
              f"{m['phase_margin_deg']:.1f} deg  gain margin {m['gain_margin_db']:.1f} dB")
