"""Residual tests a control engineer runs after an identification (Ljung 1999, ch. 16.6):
whiteness of the residual (Ljung-Box portmanteau) and cross-correlation between the residual and
the inputs. A model that left physics out shows a coloured residual that correlates with the
input that drives the missing term.

Flight residuals are filtered (a lag-m second difference spans 2m+1 rows), so they are
decimated by the filter support first: under white sensor noise the decimated samples are
independent, and the tests' nominal levels hold.
"""

from __future__ import annotations

import math

import numpy as np

N_LAGS = 10


def chi2_sf(q: float, k: int) -> float:
    """P(chi2_k > q) by the Wilson-Hilferty cube-root approximation (good to ~1e-3 for k >= 5)."""
    if k <= 0:
        return 1.0
    z = ((q / k) ** (1 / 3) - (1 - 2 / (9 * k))) / math.sqrt(2 / (9 * k))
    return 0.5 * math.erfc(z / math.sqrt(2))


def z_two_sided(p: float) -> float:
    """z with P(|N(0,1)| > z) = p (bisection on erfc)."""
    lo, hi = 0.0, 10.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if math.erfc(mid / math.sqrt(2)) > p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _runs(x: np.ndarray) -> list[np.ndarray]:
    """Finite runs of x (gaps split the series)."""
    ok = np.isfinite(x)
    idx = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    return [x[a:b] for a, b in zip(idx[::2], idx[1::2])]


def autocorr(x: np.ndarray, step: int, n_lags: int = N_LAGS) -> tuple[np.ndarray, int]:
    """Autocorrelation at lags 1..n_lags of x decimated by step (gap-aware); and the sample count."""
    runs = [r[::step] for r in _runs(x)]
    runs = [r - np.mean(r) for r in runs if r.size > n_lags + 1]
    if not runs:
        return np.full(n_lags, np.nan), 0
    var = sum(float(np.sum(r * r)) for r in runs)
    n = sum(r.size for r in runs)
    rho = np.array([sum(float(np.sum(r[k:] * r[:-k])) for r in runs) / var for k in range(1, n_lags + 1)])
    return rho, n


def ljung_box(x: np.ndarray, step: int, n_lags: int = N_LAGS) -> dict:
    rho, n = autocorr(x, step, n_lags)
    if n < 3 * n_lags:
        return {"q": None, "dof": n_lags, "p_value": None, "white": None, "samples": n}
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, n_lags + 1))))
    p = chi2_sf(q, n_lags)
    return {"q": round(q, 2), "dof": n_lags, "p_value": round(p, 4), "white": bool(p > 0.01), "samples": n,
            "acf": [round(float(r), 4) for r in rho]}


def cross_correlation(r: np.ndarray, u: np.ndarray, step: int, max_lag: int = 5) -> dict:
    """Largest |correlation| between residual r and input u over lags -max_lag..max_lag
    (decimated samples; a positive lag means u leads r). Bound z/sqrt(N) with z for 1 % over
    all the lags tried together (Bonferroni), so white noise passes 99 % of the time."""
    ok = np.isfinite(r) & np.isfinite(u)
    rr, uu = np.where(ok, r, np.nan)[::step], np.where(ok, u, np.nan)[::step]
    best, best_lag, n_best = 0.0, 0, 0
    curve = []
    for lag in range(-max_lag, max_lag + 1):
        if lag >= 0:
            a, b = rr[lag:], uu[: uu.size - lag]
        else:
            a, b = rr[: rr.size + lag], uu[-lag:]
        m = np.isfinite(a) & np.isfinite(b)
        if m.sum() < 20:
            curve.append(float("nan"))
            continue
        aa, bb = a[m] - a[m].mean(), b[m] - b[m].mean()
        den = math.sqrt(float(np.sum(aa * aa) * np.sum(bb * bb)))
        c = float(np.sum(aa * bb) / den) if den > 0 else 0.0
        curve.append(c)
        if abs(c) > abs(best):
            best, best_lag, n_best = c, lag, int(m.sum())
    bound = z_two_sided(0.01 / (2 * max_lag + 1)) / math.sqrt(max(n_best, 1))
    return {"max_abs": round(abs(best), 4), "at_lag": best_lag * step, "bound": round(bound, 4),
            "correlated": bool(abs(best) > bound), "curve": [None if math.isnan(c) else round(c, 4) for c in curve]}
