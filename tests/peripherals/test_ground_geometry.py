"""Where the height sensors' beams meet the ground: axis range, cone range, edge cases."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, strategies as st

from peripherals.bus import VehicleTruth
from peripherals.ground import axis_range_m, beam_range_m

HALF = math.radians(27.5)


def pose(z, roll_deg=0.0, pitch_deg=0.0):
    return VehicleTruth(0, 0.0, 0.0, z, math.radians(roll_deg), math.radians(pitch_deg), 0.0,
                        0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0))


def test_axis_range_is_the_slant_along_the_down_axis():
    assert axis_range_m(pose(1.0)) == 1.0
    assert axis_range_m(pose(1.0, 60.0)) == pytest.approx(2.0)
    assert axis_range_m(pose(1.0, -60.0)) == pytest.approx(2.0)          # symmetric in sign
    assert axis_range_m(pose(1.0, 30.0, 30.0)) == pytest.approx(1 / 0.75)
    assert axis_range_m(pose(1.0, 90.0)) == math.inf
    assert axis_range_m(pose(1.0, 180.0)) == math.inf                      # upside down
    assert axis_range_m(pose(0.0)) == axis_range_m(pose(-0.1)) == 0.0


def test_cone_sees_straight_down_until_the_tilt_leaves_the_half_angle():
    assert beam_range_m(pose(2.0, 27.0), HALF) == 2.0
    assert beam_range_m(pose(2.0, 37.5), HALF) == pytest.approx(2.0 / math.cos(math.radians(10.0)))
    assert beam_range_m(pose(2.0, 117.5), HALF) == math.inf                # whole cone above horizon
    assert beam_range_m(pose(2.0, 117.4), HALF) > 100.0                    # grazing the ground


@given(st.floats(0.05, 5.0), st.floats(-80, 80), st.floats(-80, 80))
def test_cone_range_is_never_more_than_the_axis_range_and_never_less_than_height(z, r, p):
    t = pose(z, r, p)
    assert z <= beam_range_m(t, HALF) <= axis_range_m(t) * (1 + 1e-12)
