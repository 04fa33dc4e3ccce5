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
HEIGHT_SENSOR_DELAY_S = 0.100


def margins(kp: float, ki: float, kd: float, tf_s: float, delay_s: float = DELAY_S,
            a: float = MOTOR_POLE) -> dict[str, float]:
    """Crossover (rad/s), phase margin (deg) and gain margin (dB) of the loop above."""
    w = np.logspace(-2, 3, 200_000)
    s = 1j * w
    L = (kp + ki / s + kd * s / (1 + s * tf_s)) * a / (s + a) * np.exp(-s * delay_s) / s ** 2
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
    for loop, extra in (("ROLL", 0.0), ("PITCH", 0.0), ("YAW", 0.0), ("Z", HEIGHT_SENSOR_DELAY_S)):
        out[loop.lower()] = margins(v(f"KP_{loop}"), v(f"KI_{loop}"), v(f"KD_{loop}"),
                                    v(f"TF_{loop}") / 1000, DELAY_S + extra)
    return out


if __name__ == "__main__":
    for loop, m in loop_margins().items():
        print(f"{loop:<6} crossover {m['crossover_rad_s']:.2f} rad/s  phase margin "
              f"{m['phase_margin_deg']:.1f} deg  gain margin {m['gain_margin_db']:.1f} dB")
