"""The signed 12.20 fixed-point codec of MTData (facts.md: degrees * 2^20 in an int32)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from peripherals.xsens_protocol import (
    MAX_1220_DEG,
    MIN_1220_DEG,
    decode_1220,
    encode_1220,
    encode_1220_array,
)

INT32 = st.integers(min_value=-(2**31), max_value=2**31 - 1)


@given(INT32)
def test_every_representable_value_round_trips_exactly(code):
    assert encode_1220(decode_1220(code)) == code
    assert decode_1220(code) == code / 2**20


@given(st.floats(min_value=MIN_1220_DEG, max_value=MAX_1220_DEG, allow_nan=False))
def test_in_range_degrees_encode_to_nearest_code(deg):
    code = encode_1220(deg)
    assert abs(decode_1220(code) - deg) <= 2.0**-21


def test_known_codes_have_the_right_sign_and_scale():
    assert encode_1220(1.0) == 0x0010_0000
    assert encode_1220(-1.0) == -0x0010_0000
    assert encode_1220(-180.0) == -180 * 2**20
    assert encode_1220(2.0**-20) == 1
    assert encode_1220(2.0**-21) == 0          # tie goes to even
    assert encode_1220(3 * 2.0**-21) == 2


def test_range_ends_are_exact_and_beyond_them_is_refused():
    assert encode_1220(-2048.0) == -(2**31)
    assert encode_1220(MAX_1220_DEG) == 2**31 - 1
    assert decode_1220(2**31 - 1) == 2048.0 - 2.0**-20
    for bad in (2048.0, 2048.0 - 2.0**-22, -2048.0 - 2.0**-19, 1e6, math.inf, -math.inf):
        with pytest.raises(ValueError):
            encode_1220(bad)
    with pytest.raises(ValueError):
        encode_1220(math.nan)


def test_saturate_clamps_to_the_end_codes():
    assert encode_1220(2048.0, saturate=True) == 2**31 - 1
    assert encode_1220(5000.0, saturate=True) == 2**31 - 1
    assert encode_1220(-5000.0, saturate=True) == -(2**31)
    assert encode_1220(math.inf, saturate=True) == 2**31 - 1
    with pytest.raises(ValueError):
        encode_1220(math.nan, saturate=True)


@given(st.lists(st.floats(min_value=MIN_1220_DEG, max_value=MAX_1220_DEG, allow_nan=False), max_size=50))
def test_array_codec_agrees_with_scalar(values):
    codes = encode_1220_array(np.array(values, dtype=np.float64))
    assert codes.tolist() == [encode_1220(v) for v in values]


def test_array_codec_refuses_or_saturates_like_scalar():
    with pytest.raises(ValueError):
        encode_1220_array(np.array([0.0, 2048.0]))
    assert encode_1220_array(np.array([0.0, 2048.0, -3000.0]), saturate=True).tolist() == [0, 2**31 - 1, -(2**31)]
