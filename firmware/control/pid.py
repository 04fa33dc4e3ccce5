"""The enhanced PID of thesis ch. 4.2, in fixed point (C: qc_pid in firmware/c/controller.c).

u = KP e + KI integral(e) - KD * lowpass(d y/dt)

- The derivative acts on the measurement y, not on the error (ch. 4.2: a reference step would
  otherwise kick the actuators); for yaw, on the measured rate minus the yaw-rate reference
  (ref_rate), through the filter pole of eq. 4.8, 1 / (1 + s Tf), discretised
  by backward Euler at the 10 ms cycle: rate_f <- a rate_f + (1 - a) rate, a = Tf / (Tf + dt).
- It is updated only when a new measurement arrived, with the rate taken over the cycles since
  the previous one (the SONAR gives a sample every ~7 cycles; a held value is not a zero rate).
- Anti-windup: the integrator is clamped to +/- ILIM, and it does not integrate while the output
  is saturated in the direction of the error (conditional integration), nor while |e| > IERR
  (integrator separation: a large step is the P and D terms' business; integrating through it
  is what makes the slow overshoot of a PID on a double integrator), nor on a cycle without a
  new measurement.

Formats: the error e and the integrator are in the loop's measurement Q (deg Q20, or m Q16); the
rate is per second in Q16; the three terms and u are accelerations in Q16 (deg/s^2 or m/s^2).
"""

from __future__ import annotations

from firmware.fixed import asr, div_trunc, sat, sat32
from firmware.control.consts import DT_HZ


class PidState:
    """One loop's memory; every field is an int32 of the C struct qc_pid_t."""

    __slots__ = ("integ", "rate_f", "p", "i", "d", "u")

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.integ = 0    # integral of the error, measurement Q times seconds
        self.rate_f = 0   # filtered measurement rate, Q16 per second
        self.p = 0        # last P term, Q16 acceleration (telemetry)
        self.i = 0        # last I term
        self.d = 0        # last D term
        self.u = 0        # last clamped output


def pid_step(st: PidState, e: int, delta: int, ncyc: int, new: int, qe: int,
             kp: int, ki: int, kd: int, tf_ms: int, ilim: int, ulim: int, ierr: int,
             ref_rate: int = 0, rate_in: int | None = None, sep_tau_ms: int = 0) -> int:
    """One cycle of a loop; returns the clamped output u (Q16).

    e: error (int32, Q qe); delta: change of the measurement since its previous sample (int32,
    Q qe); ncyc: cycles since that sample (>= 1); new: 1 if a new measurement arrived this cycle;
    kp, ki, kd: Q16 gains; tf_ms: filter time constant; ilim: integrator clamp (Q qe s);
    ulim: output clamp (Q16); ierr: no integration while |e| > ierr (Q qe); ref_rate: the reference's own rate (Q16 per second), subtracted
    from the measured rate in the D term. 0 for roll, pitch and height (their references step,
    so their D sees the measurement only); the yaw-rate reference for yaw, whose reference is a
    ramp: without it the D term would fight every commanded turn. rate_in: the measurement's
    rate (Q16 per second) when an estimator gives it (the height observer), in place of delta / ncyc.
    sep_tau_ms: 0 (yaw, height): the separation holds the integrator whenever |e| > ierr. > 0 (roll,
    pitch): only while the error is closing fast, within sep_tau_ms at its present rate
    (de/dt = ref_rate - rate_f against e: |de/dt| tau > |e|, the sign opposite): a reference
    step is then the P and D terms' business, but a large error they are not removing, held by
    a steady disturbance torque (a COM offset, a weak motor), is integrated, as is one closing
    slowly only because the integrator has not yet reached the torque.
    """
    if new:
        if rate_in is None:
            rate = sat32(asr(div_trunc(delta * DT_HZ, ncyc), qe - 16))
        else:
            rate = rate_in
        alpha = div_trunc(tf_ms * 65536, tf_ms + 1000 // DT_HZ)      # Q16, Tf / (Tf + dt)
        st.rate_f = sat32(asr(alpha * st.rate_f + (65536 - alpha) * rate, 16))
    p = sat32(asr(kp * e, qe))
    i = sat32(asr(ki * st.integ, qe))
    d = sat32(asr(-(kd * (st.rate_f - ref_rate)), 16))
    u_raw = p + i + d
    u = sat(u_raw, -ulim, ulim)
    if sep_tau_ms and (e > ierr or e < -ierr):
        de = ref_rate - st.rate_f                  # the error's own rate, Q16 per second
        # closing within tau: |de| tau > |e|, both in Q qe: |de| [Q16/s] x tau [ms] x 2^(qe-16) / 1000
        separated = (de < 0) == (e > 0) and de != 0 and abs(de) * sep_tau_ms * (1 << (qe - 16)) > abs(e) * 1000
    else:
        separated = not -ierr <= e <= ierr
    if new and not separated and not ((u_raw > ulim and e > 0) or (u_raw < -ulim and e < 0)):
        st.integ = sat(st.integ + div_trunc(e, DT_HZ), -ilim, ilim)
    st.p, st.i, st.d, st.u = p, i, d, u
    return u
