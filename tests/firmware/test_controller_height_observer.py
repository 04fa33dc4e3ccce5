"""The height observer (firmware/control/zobs.py): it predicts the climb from the commanded
acceleration, takes the SRF08's ping lag out of the height, learns the acceleration the model
misses, and the ground holds it; and in closed loop it is what holds 10 cm after a descent."""

from __future__ import annotations

from hypothesis import given, settings, strategies as st

from firmware import tunables
from firmware.control.consts import G_Q16, ZOBS_FLOOR_Q24
from firmware.control.zobs import ZObsState, zobs_correct, zobs_predict, zobs_store, zobs_v_q16, zobs_z_q16

P = tunables.defaults()
L1, L2, L3 = (P[tunables.BY_NAME[n].id] for n in ("ZOBS_L1", "ZOBS_L2", "ZOBS_L3"))
LAG = P[tunables.BY_NAME["SONAR_LAG"].id]
Q16 = 65536


def run(z_true, a_cmd, n: int, every: int = 7, lag: int = LAG, z0: float | None = None) -> ZObsState:
    """n cycles; z_true(k) in m, a_cmd(k) in m/s^2; a reading every `every` cycles of the height
    `lag` cycles before, in whole centimetres as the SRF08 gives them."""
    o = ZObsState()
    o.reset(round((z_true(0) if z0 is None else z0) * Q16))
    for k in range(1, n):
        zobs_predict(o, round(a_cmd(k - 1) * Q16))
        if k % every == 0:
            y_cm = round(z_true(k - lag) * 100)
            zobs_correct(o, y_cm * 10 * Q16 // 1000, lag, L1, L2, L3)
        zobs_store(o)
    return o


def test_a_constant_climb_is_estimated_now_not_at_the_ping():
    # 0.13 m/s, the default scenario's descent speed, the other way: the raw reading is 7 cycles
    # (9 mm) behind and steps by 1 cm; the estimate is of the present
    o = run(lambda k: 0.10 + 0.13 * k / 100, lambda k: 0.0, 400)
    z_now = 0.10 + 0.13 * 399 / 100
    assert abs(zobs_z_q16(o) / Q16 - z_now) < 0.004
    assert abs(zobs_v_q16(o) / Q16 - 0.13) < 0.02


def test_the_commanded_acceleration_is_predicted_between_readings():
    # no reading at all: +1 m/s^2 for 0.5 s through the motor pole (tau 44 ms): v = a (t - tau)
    o = run(lambda k: 0.5, lambda k: 1.0, 51, every=10**6)
    t, tau = 0.5, 0.044
    assert abs(zobs_v_q16(o) / Q16 - (t - tau)) < 0.01
    assert abs(zobs_z_q16(o) / Q16 - (0.5 + 0.5 * (t - tau) ** 2)) < 0.005
    o = run(lambda k: 0.5, lambda k: -1.0, 51, every=10**6)
    assert zobs_z_q16(o) / Q16 < 0.5 - 0.09                     # and down for a negative command


def test_the_acceleration_the_model_misses_is_learnt():
    # the vehicle hovers (z constant) although the command asks +0.3 m/s^2 (a hover trim error):
    # b converges to 0.3 and the estimate stays on the height
    o = run(lambda k: 0.30, lambda k: 0.3, 3000)
    assert abs(o.b / Q16 - 0.3) < 0.02
    assert abs(zobs_z_q16(o) / Q16 - 0.30) < 0.006
    assert abs(zobs_v_q16(o) / Q16) < 0.01


def test_the_ground_holds_the_model_with_the_motors_stopped():
    o = ZObsState()
    o.reset(ZOBS_FLOOR_Q24 >> 8, -G_Q16)                  # on the ground, no thrust
    z0 = o.z
    assert z0 <= ZOBS_FLOOR_Q24
    for _ in range(200):
        zobs_predict(o, -G_Q16)
        zobs_store(o)
    assert o.z == z0 and o.v == 0
    above = ZObsState()
    above.reset((ZOBS_FLOOR_Q24 >> 8) + Q16 // 10, -G_Q16)  # 10 cm up with no thrust: it falls
    for _ in range(10):
        zobs_predict(above, -G_Q16)
    assert zobs_v_q16(above) < -Q16 // 4


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(-4 * Q16, 4 * Q16), min_size=1, max_size=60),
       st.integers(0, 6 * Q16), st.integers(-(1 << 31), (1 << 31) - 1))
def test_fixed_point_follows_the_float_model_and_stays_in_int32(cmds, z0, y):
    o = ZObsState()
    o.reset(z0 + 2 * Q16, 0)          # 2 m up: the ground not reached in 0.6 s at <= 4 m/s^2
    am = v = 0.0
    z = (z0 + 2 * Q16) / Q16
    for a in cmds:
        zobs_predict(o, a)
        am += (a / Q16 - am) * 12136 / 65536
        v += am / 100
        z += v / 100
        zobs_store(o)
    # truncation loses at most one LSB a cycle in each integration
    assert abs(zobs_v_q16(o) / Q16 - v) < 1e-4 * len(cmds) + 1e-4
    assert abs(zobs_z_q16(o) / Q16 - z) < 1e-5 * len(cmds) ** 2 + 1e-4
    zobs_correct(o, y, LAG, L1, L2, L3)     # any int32 reading: saturates, never wraps
    assert all(-(1 << 31) <= x < (1 << 31) for x in (o.z, o.v, o.b, o.am))
    r = ZObsState()
    r.reset(Q16 // 2)
    zobs_correct(r, Q16 // 2, LAG, L1, L2, L3)   # no residual: no correction
    assert (r.z, r.v, r.b) == (Q16 // 2 * 256, 0, 0)


def _descent_then_hold(zobs_on: int):
    import tests.firmware.test_controller_closed_loop as cl
    from firmware.controller import Controller

    class Ctl(Controller):
        def __init__(self) -> None:
            super().__init__()
            self.set_param(tunables.BY_NAME["ZOBS_ON"].id, zobs_on)
            if not zobs_on:           # the gains that were designed for the reading held
                for name, v in (("KP_Z", 1.0), ("KI_Z", 0.15), ("KD_Z", 1.6), ("TF_Z", 50)):
                    t = tunables.BY_NAME[name]
                    self.set_param(t.id, t.to_raw(v))

    def ref(t: float) -> float:      # the default scenario's 0.5 -> 0.1 m at 13 cm/s, then 10 cm
        return 0.5 if t < 1.0 else max(0.10, 0.5 - 0.4 * (t - 1.0) / 3.0)

    saved, cl.Controller = cl.Controller, Ctl
    try:
        log = cl.fly(9.0, lambda t: cl.rc_for(ref(t)), z0=0.5)
    finally:
        cl.Controller = saved
    hold = [r for r in log if r[0] >= 4.0 + 1.5]          # 1.5 s settle, as the summary does
    return max(abs(r[4] - 0.10) for r in hold), max(abs(r[5].z_q16 / Q16 - 0.10) for r in hold)


def test_after_the_descent_to_10cm_the_height_holds_within_2cm():
    true_err, est_err = _descent_then_hold(1)
    assert true_err < 0.02 and est_err < 0.02, (true_err, est_err)
    held_true, _ = _descent_then_hold(0)    # the same flight on the reading held: the dip
    assert held_true > true_err + 0.005, (held_true, true_err)
