"""The output chain of thesis ch. 4.1: U1..U4 -> Omega^2 -> volts -> PWM code (C: qc_output).

1. Omega_i^2 from U1..U4 by inverting eq. 3.21 (motor 1 front, 2 right, 3 rear, 4 left):
     Omega_1^2 = U1/(4b) - U3/(2lb) - U4/(4d)     Omega_2^2 = U1/(4b) - U2/(2lb) + U4/(4d)
     Omega_3^2 = U1/(4b) + U3/(2lb) - U4/(4d)     Omega_4^2 = U1/(4b) + U2/(2lb) + U4/(4d)
   with saturation priority to the attitude: the U1 part gives way so that every motor stays
   within [0, the Omega^2 whose voltage is VDD] with the U2..U4 parts whole; then each is
   clamped to [0, W2_MAX].
2. Omega^2 -> volts by the DC gain the thesis chose instead of the first-order motor model:
   the tangent of the steady state of eq. 3.47 at hover, v = v_H + KDC (Omega^2 - Omega_H^2),
   clamped to [0, VDD].
3. volts -> code = v * 255 / VDD (eq. 6.56 inverted), which saturates at 255 = VDD: rounded to
   nearest, or (PWM_DITHER, the default) with first-order error feedback: the remainder of the
   division is carried to the next cycle, so that the codes average to the exact ratio. One code
   is 43 mV, ~37 deg/s^2 of roll acceleration: without it, commands below half a code are lost
   and the attitude wanders in a +/-2 deg dead band. The motor pole (45 ms) averages the
   10 ms alternation.
"""

from __future__ import annotations

from firmware.fixed import asr, div_trunc, sat
from firmware.control.consts import (CODE_MAX, INV_2LB_Q8, INV_4B_Q8, INV_4D_Q8, KDC_MV_Q16,
                                     V_HOVER_MV, W2_HOVER, W2_MAX)


def w2_top(vdd_mv: int) -> int:
    """The largest Omega^2 the output chain can deliver: the one whose DC-gain voltage is VDD."""
    return sat(W2_HOVER + div_trunc((vdd_mv - V_HOVER_MV) * 65536, KDC_MV_Q16), 0, W2_MAX)


def omega2(u1_q16: int, u2_q24: int, u3_q24: int, u4_q24: int, vdd_mv: int) -> tuple[int, int, int, int]:
    """Commanded Omega_i^2 (rad^2 s^-2) of the four motors, attitude before thrust.

    The torque parts d_i of eq. 3.21 inverted are kept whole and the thrust part t1 gives way:
    it is clamped to [-min d_i, w2_top - max d_i], so that no motor is asked beyond 0 or the
    speed VDD gives and the differences between motors (the torques) are delivered as
    commanded. Clamping each motor alone would cut the torque of every saturated one: with
    the tilt compensation asking up to 2 m g, all four motors at VDD give no torque at all and
    a tilt that needs torque to recover cannot (a 10 mm COM offset flipped the vehicle). If the
    torques alone span more than [0, w2_top], t1 centres them and both ends clip.
    """
    t1 = asr(u1_q16 * INV_4B_Q8, 24)
    t2 = asr(u2_q24 * INV_2LB_Q8, 32)
    t3 = asr(u3_q24 * INV_2LB_Q8, 32)
    t4 = asr(u4_q24 * INV_4D_Q8, 32)
    d = (-t3 - t4, -t2 + t4, t3 - t4, t2 + t4)
    hi, lo, top = max(d), min(d), w2_top(vdd_mv)
    if hi - lo <= top:
        t1 = sat(t1, -lo, top - hi)
    else:
        t1 = asr(top - hi - lo, 1)
    return (sat(t1 + d[0], 0, W2_MAX), sat(t1 + d[1], 0, W2_MAX),
            sat(t1 + d[2], 0, W2_MAX), sat(t1 + d[3], 0, W2_MAX))


def volts_mv(w2: int, vdd_mv: int) -> int:
    """Motor voltage (mV) for a commanded Omega^2 by the hover DC gain, within [0, VDD]."""
    return sat(V_HOVER_MV + asr(KDC_MV_Q16 * (w2 - W2_HOVER), 16), 0, vdd_mv)


def code_dithered(v_mv: int, vdd_mv: int, resid: int) -> tuple[int, int]:
    """(code, remainder to carry) for v in [0, VDD] and a carried remainder in [0, VDD)."""
    num = v_mv * CODE_MAX + resid
    code = div_trunc(num, vdd_mv)
    if code >= CODE_MAX:
        return CODE_MAX, 0                 # saturated: nothing carried (no windup)
    return code, num - code * vdd_mv


def code_of(v_mv: int, vdd_mv: int) -> int:
    """PWM code 0..255 of a voltage, rounded to nearest."""
    return sat(div_trunc(v_mv * CODE_MAX + (vdd_mv >> 1), vdd_mv), 0, CODE_MAX)
