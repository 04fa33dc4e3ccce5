"""Signs and units through the loops and the output chain (eq. 3.21, motor 1 front .. 4 left)."""

from __future__ import annotations

import pytest

from firmware.control.output import code_of, omega2, volts_mv
from firmware.control import consts as K
from firmware import tunables
from firmware.controller import FLY, Controller, ControllerInputs
from tests.firmware._inputs import inputs

Q20 = 1 << 20


def armed(**kw) -> tuple[Controller, ControllerInputs]:
    c = Controller()
    inp = inputs(**kw)
    out = c.step(inp)
    assert out.mode == FLY
    return c, inp


def test_hover_thrust_gives_the_hover_code_on_all_motors():
    w2 = omega2(K.M_Q16 * K.G_Q16 >> 16, 0, 0, 0, 11000)
    assert all(abs(w - K.W2_HOVER) <= 2 for w in w2)
    codes = [code_of(volts_mv(w, 11000), 11000) for w in w2]
    assert codes == [196] * 4                    # facts.md: code ~196 at 11 V


def test_positive_u2_speeds_up_motor_4_and_slows_motor_2():
    w1, w2, w3, w4 = omega2(10 << 16, 1 << 22, 0, 0, 11000)      # U2 = 0.25 N m
    assert w4 > w1 == w3 > w2
    # U2 = l b (w4^2 - w2^2) recovered to 1 %
    assert 0.235 * 54.2e-6 * (w4 - w2) == pytest.approx(0.25, rel=0.01)


def test_positive_u3_speeds_up_motor_3_and_u4_the_clockwise_pair():
    w1, w2, w3, w4 = omega2(10 << 16, 0, 1 << 22, 0, 11000)
    assert w3 > w2 == w4 > w1
    w1, w2, w3, w4 = omega2(10 << 16, 0, 0, 1 << 20, 11000)      # U4 = 1/16 N m
    assert w2 == w4 > w1 == w3
    assert 1.1e-6 * (w2 + w4 - w1 - w3) == pytest.approx(1 / 16, rel=0.01)


def test_roll_below_reference_commands_positive_roll_torque():
    c, inp = armed(roll_q20=-5 * Q20)
    out = c.step(inp)
    assert out.p_roll > 0 and out.u2_q24 > 0 and out.code4 > out.code2
    assert out.p_roll == pytest.approx(14.0 * 5 * 65536, rel=1e-3)  # KP [s^-2] x 5 deg, Q16 deg/s^2


def test_pitch_and_yaw_errors_have_the_thesis_signs():
    c, inp = armed(pitch_q20=-5 * Q20)
    out = c.step(inp)
    assert out.u3_q24 > 0 and out.code3 > out.code1
    c, inp = armed(yaw_q20=0)
    inp.yaw_q20 = -10 * Q20                   # measured yaw falls below the reference (0)
    out = c.step(inp)
    assert out.u4_q24 > 0 and out.code2 + out.code4 > out.code1 + out.code3


def test_height_below_reference_raises_thrust_and_tilt_compensates_it():
    c, inp = armed(sonar_cm=5, ir_code=600)    # 5 cm (SONAR: IR folded back), reference 10 cm
    out = c.step(inp)
    assert out.p_z > 0 and out.u1_q16 > K.M_Q16 * K.G_Q16 >> 16
    c1, inp1 = armed(sonar_cm=10, ir_code=501, rc3_us=1100)
    level = c1.step(inp1).u1_q16
    c2, inp2 = armed(sonar_cm=10, ir_code=501, rc3_us=1100, roll_q20=30 * Q20, pitch_q20=0)
    # same slant reading, rolled 30 deg: U1 divided by cos 30 (and the height read shorter)
    tilted = c2.step(inp2)
    assert tilted.cc_q30 / (1 << 30) == pytest.approx(0.8660, abs=1e-4)
    assert tilted.z_q16 / 65536 == pytest.approx(0.10 * 0.8660, abs=1e-3)
    assert tilted.u1_q16 > level / 0.8660 * 0.99


def test_supply_voltage_scales_the_codes():
    c, inp = armed(vdd_mv=11000)
    a = c.step(inp).codes
    c, inp = armed(vdd_mv=10500)
    b = c.step(inp).codes
    assert all(y > x for x, y in zip(a, b))
    c, inp = armed(vdd_mv=0)                   # not measured: nominal 11 V
    assert c.step(inp).codes == a


def test_pwm_dither_makes_the_codes_average_to_the_exact_ratio():
    from firmware.control.output import code_dithered

    v, vdd = 8445, 11000                     # 195.78 codes
    resid, codes = vdd // 2, []
    for _ in range(1000):
        c, resid = code_dithered(v, vdd, resid)
        codes.append(c)
    assert set(codes) == {195, 196}
    assert abs(sum(codes) / len(codes) - v * 255 / vdd) < 1e-3
    assert code_dithered(vdd, vdd, 7000) == (255, 0)          # saturated: nothing carried


def test_with_dither_a_fraction_of_a_code_of_torque_is_delivered_on_average():
    def run(dither: int, err_deg: float) -> float:
        c, inp = armed(roll_q20=-round(err_deg * (1 << 20)))   # 1 deg ~ 8 deg/s^2 ~ 1/4 code
        inp.rc3_us = 1300                     # height reference = the 30 cm measured: U1 steady
        # ZOBS_ON 0: the height loop on the reading held, so U1 stays steady in this open loop
        # (the observer would predict the vehicle moving under the commanded thrust)
        for name, value in (("PWM_DITHER", dither), ("KI_ROLL", 0), ("KI_Z", 0), ("ZOBS_ON", 0)):
            c.set_param(tunables.BY_NAME[name].id, value)
        got = want = 0.0
        for _ in range(200):
            o = c.step(inp)
            w = omega2(o.u1_q16, o.u2_q24, o.u3_q24, o.u4_q24, 11000)
            want += (volts_mv(w[3], 11000) - volts_mv(w[1], 11000)) * 255 / 11000
            got += o.code4 - o.code2
        return abs(got - want) / 200
    sweep = [0.1 * k for k in range(1, 16)]
    with_dither = max(run(1, e) for e in sweep)
    without = max(run(0, e) for e in sweep)
    assert with_dither < 0.03                 # codes of motor 4 - motor 2, averaged
    assert without > 0.3                      # rounding: up to a code lost or added
