"""The height observer (C: qc_zobs_* in firmware/c/controller.c; docs/controller.md, "Height
observer").

Why: near the ground the height comes from the SRF08, one whole-centimetre reading every 7
cycles that describes the instant of its ping, 70 ms before the reading arrives. Used raw (the
MIXER's reading held between samples), the height loop sees the height ~100 ms late, a climb
rate differenced from centimetre steps 70 ms apart (one step = 14 cm/s), and steps of 1 cm in
its error. The observer instead predicts the height every cycle from what the controller itself
commanded, and corrects the prediction with each reading against the estimate of the instant the
reading describes:

    predict (every cycle):  am <- am + (a_cmd - am) * dt / (tau + dt)   the motor pole, eq. 3.50
                            v  <- v + (am - b) dt                      (a_cmd: last cycle's loop output,
                            z  <- z + v dt                              the vertical acceleration
                                                                        U1 = m (g + a) / cc asks for)
    correct (a new reading y, lag L cycles):
                            r  = y - zhist[L cycles ago]
                            z += L1 r,  v += L2 r,  b -= L3 r

b is the acceleration the model misses (the hover trim: the DC-gain linearisation of the motors,
a supply off nominal, a payload); L1 (-), L2 (1/s), L3 (1/s^2) are per correction. The history
holds the estimate as stored at the end of each cycle, so a reading compares with the estimate
of the cycle its ping was issued in.

Formats: z and v are kept in Q24 (m, m/s) so that the per-cycle increments (v dt, a dt) do not
lose their fraction; b and am in m/s^2 Q16; the history and the interface in m Q16.
"""

from __future__ import annotations

from firmware.fixed import asr, div_trunc, sat32
from firmware.control.consts import DT_HZ, ZOBS_AM_ALPHA_Q16, ZOBS_FLOOR_Q24, ZOBS_HIST


class ZObsState:
    """The observer's memory; every field is an int32 of the C struct qc_zobs_t."""

    __slots__ = ("z", "v", "b", "am", "hist", "head")

    def __init__(self) -> None:
        self.reset(0)

    def reset(self, z_q16: int, am_q16: int = 0) -> None:
        """At the height z (m Q16), not climbing, b 0, the applied acceleration am (m/s^2 Q16:
        0 = the hover thrust, -g = motors stopped)."""
        self.z = sat32(z_q16 * 256)        # m Q24
        self.v = 0                         # m/s Q24
        self.b = 0                         # m/s^2 Q16, the acceleration the model misses
        self.am = am_q16                   # m/s^2 Q16, the commanded acceleration after the motor pole
        self.hist = [z_q16] * ZOBS_HIST    # m Q16, the estimate stored at the end of each cycle
        self.head = 0                      # next slot to write


def zobs_predict(st: ZObsState, a_cmd: int) -> None:
    """One 10 ms cycle of the model, with last cycle's commanded vertical acceleration (m/s^2 Q16).

    At or below ZOBS_FLOOR (the height the SRF08 reads on the ground) the ground holds the
    vehicle: no downward acceleration or speed. Without it a take-off, whose motors start from
    rest (am = -g) and lift the vehicle only once the thrust passes its weight, would be
    predicted sinking into the floor and then climbing early."""
    st.am = sat32(st.am + asr((a_cmd - st.am) * ZOBS_AM_ALPHA_Q16, 16))
    acc = st.am - st.b
    grounded = st.z <= ZOBS_FLOOR_Q24
    if grounded and acc < 0:
        acc = 0
    st.v = sat32(st.v + div_trunc(acc * 256, DT_HZ))
    if grounded and st.v < 0:
        st.v = 0
    st.z = sat32(st.z + div_trunc(st.v, DT_HZ))


def zobs_correct(st: ZObsState, y_q16: int, lag: int, l1: int, l2: int, l3: int) -> None:
    """A new height reading y (m Q16) describing the instant `lag` cycles ago (1..ZOBS_HIST-1)."""
    r = sat32(y_q16 - st.hist[(st.head - lag) & (ZOBS_HIST - 1)])
    st.z = sat32(st.z + asr(l1 * r, 8))
    st.v = sat32(st.v + asr(l2 * r, 8))
    st.b = sat32(st.b - asr(l3 * r, 16))


def zobs_store(st: ZObsState) -> None:
    """End of the cycle: the estimate into the history."""
    st.hist[st.head] = asr(st.z, 8)
    st.head = (st.head + 1) & (ZOBS_HIST - 1)


def zobs_z_q16(st: ZObsState) -> int:
    return asr(st.z, 8)


def zobs_v_q16(st: ZObsState) -> int:
    return asr(st.v, 8)
