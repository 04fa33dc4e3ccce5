"""The SRF08 SONAR against its datasheet: ranging time, 0xFF while busy, units, beam, registers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from peripherals.srf08 import SRF08, SRF08ReadRegisters, ranging_time_s
from tests.peripherals.helpers import TB, ScriptedTruth


def write(dev, t, reg, *data):
    dev.i2c_start(t)
    if not dev.i2c_address(t, dev.address):
        dev.i2c_stop(t)
        return False
    assert dev.i2c_write(t, reg)
    for b in data:
        assert dev.i2c_write(t, b)
    dev.i2c_stop(t)
    return True


def read(dev, t, reg, n):
    """Register read as the firmware does it: write the pointer, repeated start, read n."""
    dev.i2c_start(t)
    acked = dev.i2c_address(t, dev.address)
    if acked:
        dev.i2c_write(t, reg)
    dev.i2c_start(t)
    acked = dev.i2c_address(t, dev.address | 1) and acked
    out = [dev.i2c_read(t, i < n - 1) for i in range(n)]
    dev.i2c_stop(t)
    return acked, out


def sonar(height=1.0, roll_deg=0.0, pitch_deg=0.0, noise_cm=0.0, **kw):
    truth = ScriptedTruth(lambda s: dict(z_m=height, roll_rad=math.radians(roll_deg), pitch_rad=math.radians(pitch_deg)))
    return SRF08(truth, np.random.default_rng(3), noise_cm=noise_cm, **kw)


def echo_cm(dev, t):
    ok, b = read(dev, t, 2, 2)
    return ok, (b[0] << 8) | b[1]


def test_reads_ff_and_nacks_until_65ms_then_gives_the_range_in_cm():
    dev = sonar(1.0)
    t0 = TB.cycles(0.1)
    assert write(dev, t0, 0, 0x51)
    for dt in (0.0, 0.001, 0.030, 0.0649):
        ok, b = read(dev, t0 + TB.cycles(dt), 0, 4)
        assert not ok and b == [0xFF] * 4
    assert not write(dev, t0 + TB.cycles(0.03), 0, 0x51)     # busy: the address is not ACKed
    ok, b = read(dev, t0 + TB.cycles(0.0651), 0, 4)
    assert ok and b == [10, 128, 0, 100]                     # revision, light, echo 1 = 100 cm
    assert ranging_time_s(255) == pytest.approx(0.065)


def test_a_shorter_range_register_shortens_ranging():
    dev = sonar(0.5)
    assert write(dev, 0, 2, 24)                               # max range 25 * 43 mm = 1.075 m
    t0 = TB.cycles(0.01)
    assert write(dev, t0, 0, 0x51)
    t_end = ranging_time_s(24)
    assert t_end == pytest.approx(2 * 1.075 / 343 + 0.00081, abs=1e-5) and t_end < 0.0072
    assert echo_cm(dev, t0 + TB.cycles(t_end) - 1) == (False, 0xFFFF)
    assert echo_cm(dev, t0 + TB.cycles(t_end)) == (True, 50)


def test_beyond_the_max_range_there_is_no_echo():
    dev = sonar(1.0)
    write(dev, 0, 2, 10)                                      # 0.473 m
    write(dev, 0, 0, 0x51)
    assert echo_cm(dev, TB.cycles(0.1)) == (True, 0)


def test_units_inches_and_microseconds():
    dev = sonar(1.27)
    write(dev, 0, 0, 0x50)
    assert echo_cm(dev, TB.cycles(0.07))[1] == 50             # 127 cm = 50 in
    write(dev, TB.cycles(0.1), 0, 0x52)
    assert echo_cm(dev, TB.cycles(0.2))[1] == round(2 * 1.27 / 343 * 1e6)


def test_beam_sees_straight_down_inside_27_5_degrees_and_the_cone_edge_beyond():
    dev = sonar(1.0, roll_deg=20.0)
    write(dev, 0, 0, 0x51)
    assert echo_cm(dev, TB.cycles(0.07))[1] == 100
    dev = sonar(1.0, roll_deg=30.0, pitch_deg=25.0)
    write(dev, 0, 0, 0x51)
    alpha = math.degrees(math.acos(math.cos(math.radians(30)) * math.cos(math.radians(25))))
    assert echo_cm(dev, TB.cycles(0.07))[1] == round(100 / math.cos(math.radians(alpha - 27.5)))
    assert echo_cm(dev, TB.cycles(0.07))[1] > 100


def test_minimum_range_and_noise_resolution():
    dev = sonar(0.01)
    write(dev, 0, 0, 0x51)
    assert echo_cm(dev, TB.cycles(0.07))[1] == 3
    dev = sonar(1.0, noise_cm=1.0)
    vals = []
    for k in range(200):
        t = TB.cycles(0.07 * k)
        write(dev, t, 0, 0x51)
        vals.append(echo_cm(dev, t + TB.cycles(0.066))[1])
    assert 0.7 < np.std(vals) < 1.4 and abs(np.mean(vals) - 100) < 0.3
    assert all(isinstance(v, int) for v in vals)


def test_low_gain_limits_what_it_hears():
    dev = sonar(3.0)
    write(dev, 0, 1, 0)                                       # gain register 0: ~1 m
    write(dev, 0, 0, 0x51)
    assert echo_cm(dev, TB.cycles(0.07))[1] == 0
    write(dev, TB.cycles(0.1), 1, 31)
    write(dev, TB.cycles(0.1), 0, 0x51)
    assert echo_cm(dev, TB.cycles(0.2))[1] == 300


def test_address_change_sequence_and_other_addresses_ignored():
    dev = sonar(1.0)
    dev.i2c_start(0)
    assert not dev.i2c_address(0, 0xE2)
    for b in (0xA0, 0xAA, 0xA5, 0xF2):
        assert write(dev, 0, 0, b)
    assert dev.address == 0xF2
    assert read(dev, 0, 0, 1) == (True, [10])


def test_register_image_is_the_construct_layout():
    image = SRF08ReadRegisters.build(dict(software_revision=1, light_sensor=2, echo=list(range(17))))
    assert len(image) == 36 and image[2:4] == b"\x00\x00" and image[4:6] == b"\x00\x01"


def test_next_event_is_the_end_of_ranging_then_none():
    dev = sonar(1.0)
    assert dev.next_event_time() is None
    write(dev, TB.cycles(0.01), 0, 0x51)
    end = TB.cycles(0.01) + TB.cycles(0.065)
    assert dev.next_event_time() == end
    dev.tick(end)
    assert dev.next_event_time() is None
    assert echo_cm(dev, end) == (True, 100)
