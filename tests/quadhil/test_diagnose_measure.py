"""The measured side of the acceleration-space comparison (quadhil/diagnose/flight.py)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from quadhil.diagnose import flight as fl
from quadhil.diagnose import whiteness


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=4, max_size=4), st.integers(1, 20))
def test_second_difference_is_the_triangle_filter_of_the_acceleration(coef, lag):
    """For any cubic x(t), (x[k+m] - 2x[k] + x[k-m]) / (m dt)^2 equals the triangle filter of
    x''(t) sampled on the rows: the two sides of the comparison see the same band."""
    t = np.arange(200) * fl.ROW_S
    c0, c1, c2, c3 = coef
    x = c0 + c1 * t + c2 * t**2 + c3 * t**3
    acc = 2 * c2 + 6 * c3 * t
    lhs = fl.second_difference(x, lag)
    rhs = fl.triangle(acc, lag)
    ok = np.isfinite(lhs)
    assert ok.sum() == 200 - 2 * lag
    assert np.allclose(lhs[ok], rhs[ok], rtol=1e-6, atol=1e-6 * (1 + abs(c2) + abs(c3)))


def test_triangle_weights_sum_to_one_and_a_constant_passes():
    a = np.full((100, 2), 3.5)
    out = fl.triangle(a, 7)
    assert np.allclose(out[7:-7], 3.5)
    assert np.all(np.isnan(out[:7]))


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-3, 3), st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2))
def test_body_rates_invert_T_theta(phi, theta, psi, p, q, r):
    """euler_to_body is the inverse of eq. A.16 (Euler rates = T_Theta (p, q, r))."""
    sph, cph, tth, cth = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    rates = np.array([[p + sph * tth * q + cph * tth * r, cph * q - sph * r, (sph * q + cph * r) / cth]])
    body = fl.euler_to_body(np.array([[phi, theta, psi]]), rates)
    assert np.allclose(body, [[p, q, r]], atol=1e-9)


def test_smoother_recovers_value_and_slope_of_a_quadratic():
    t = np.arange(100) * fl.ROW_S
    x = 0.3 + 2.0 * t - 1.5 * t**2
    val, der = fl.smooth_quadratic(x, 4)
    assert np.allclose(val[4:-4], x[4:-4], atol=1e-12)
    assert np.allclose(der[4:-4], 2.0 - 3.0 * t[4:-4], atol=1e-9)


def test_window_all_needs_the_whole_window():
    ok = np.ones(50, bool)
    ok[20] = False
    w = fl.window_all(ok, 3)
    assert not w[17:24].any() and w[16] and w[24]
    assert not w[:3].any() and not w[-3:].any()


def test_ljung_box_tells_white_noise_from_a_coloured_residual():
    rng = np.random.default_rng(3)
    white = rng.normal(0, 1, 4000)
    ar = np.zeros(4000)
    for k in range(1, 4000):
        ar[k] = 0.6 * ar[k - 1] + rng.normal()
    assert whiteness.ljung_box(white, 1)["white"] is True
    assert whiteness.ljung_box(ar, 1)["white"] is False


def test_chi2_tail_matches_known_quantiles():
    assert abs(whiteness.chi2_sf(18.307, 10) - 0.05) < 0.003      # chi2_10, 95 %
    assert abs(whiteness.chi2_sf(23.209, 10) - 0.01) < 0.001      # chi2_10, 99 %


def test_cross_correlation_finds_the_lag_of_a_delayed_input():
    rng = np.random.default_rng(4)
    u = rng.normal(0, 1, 3000)
    r = np.concatenate([np.zeros(3), u[:-3]]) + 0.3 * rng.normal(0, 1, 3000)
    cc = whiteness.cross_correlation(r, u, 1)
    assert cc["correlated"] and cc["at_lag"] == 3
    # independent series: flagged about 1 % of the time (the bound is Bonferroni over the lags)
    flagged = sum(whiteness.cross_correlation(rng.normal(0, 1, 1000), rng.normal(0, 1, 1000), 1)["correlated"]
                  for _ in range(200))
    assert flagged <= 6
