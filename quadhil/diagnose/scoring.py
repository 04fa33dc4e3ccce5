"""Held-out scoring shared by both families: folds, normalised error, gain, significance, rank.

The error of a model is measured only on data it was not fitted on (K-fold cross-validation
over contiguous blocks, docs/diagnose.md "Scoring"). Channels with different units are
combined after dividing each by its noise floor sigma_ch, so that 1.0 means "explained down to
the noise": E = sqrt(mean_ch(MSE_ch / sigma_ch^2)). gain = 1 - E_ext / E_base, the gain of
docs/effects.md "What a diagnosis reports".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

K_FOLDS = 5
# Significance rule (docs/diagnose.md): an effect is named only when its held-out gain is at
# least GAIN_MIN and the paired held-out improvement over the blocks is at least T_MIN standard
# errors. Chosen from the clean hidden cases (largest clean gain measured there, see the doc).
GAIN_MIN = 0.10
T_MIN = 2.5
# A significant runner-up whose held-out residual the top cause does not beat by at least
# T_SEPARATE standard errors (paired over blocks) is reported as "not separated".
T_SEPARATE = 2.0


@dataclass
class Candidate:
    """One candidate cause after fitting and held-out scoring."""

    cause: str
    parameters: dict[str, float]
    uncertainty: dict[str, float]
    heldout_mse: np.ndarray            # per channel, in channel units squared
    score: float = 0.0                 # held-out normalised error E (lower is better)
    gain: float = 0.0                  # overall 1 - E / E_base (can be < 0 before clipping)
    gain_per_channel: dict[str, float] = field(default_factory=dict)
    t_stat: float = 0.0
    significant: bool = False
    notes: list[str] = field(default_factory=list)


def interleaved_folds(block_of_row: np.ndarray, k: int = K_FOLDS) -> np.ndarray:
    """Fold index of each row: block b goes to fold b % k (every fold spans the whole record)."""
    return np.where(block_of_row >= 0, block_of_row % k, -1)


def normalised_error(mse: np.ndarray, sigma: np.ndarray) -> float:
    """E = sqrt(mean_ch(MSE_ch / sigma_ch^2)); 1.0 = residual at the noise floor."""
    return float(np.sqrt(np.mean(mse / sigma**2)))


def heldout(
    fold: np.ndarray,
    fit: Callable[[np.ndarray], dict[str, float]],
    residual: Callable[[dict[str, float]], np.ndarray],
    k: int = K_FOLDS,
) -> tuple[np.ndarray, list[dict[str, float]]]:
    """Residuals [n, ch] where each row's value comes from a fit that did not see its fold."""
    out = None
    fits = []
    for f in range(k):
        test = fold == f
        if not test.any():
            continue
        theta = fit((fold >= 0) & ~test)
        fits.append(theta)
        r = residual(theta)
        if out is None:
            out = np.full_like(r, np.nan)
        out[test] = r[test]
    assert out is not None
    return out, fits


def jackknife_se(fits: Sequence[dict[str, float]]) -> dict[str, float]:
    """Delete-one-fold jackknife standard error of each parameter over the K fold fits."""
    k = len(fits)
    out = {}
    for key in fits[0]:
        v = np.array([f[key] for f in fits], dtype=float)
        out[key] = float(np.sqrt((k - 1) / k * np.sum((v - v.mean()) ** 2)))
    return out


def channel_mse(r: np.ndarray) -> np.ndarray:
    """Mean square per channel over the finite entries (NaN for a channel without data)."""
    ok = np.isfinite(r)
    n = ok.sum(axis=0)
    s = np.where(ok, r, 0.0)
    return np.where(n > 0, np.sum(s * s, axis=0) / np.maximum(n, 1), np.nan)


def paired_t(r_base: np.ndarray, r_ext: np.ndarray, sigma: np.ndarray, group: np.ndarray) -> float:
    """t statistic of the held-out improvement, paired over groups (blocks or rows)."""
    d = np.nansum((r_base**2 - r_ext**2) / sigma**2, axis=1)
    ok = np.isfinite(d) & (group >= 0)
    g = group[ok]
    if g.size == 0:
        return 0.0
    sums = np.bincount(g, weights=d[ok])
    sums = sums[np.bincount(g) > 0]
    if sums.size < 3:
        return 0.0
    sd = sums.std(ddof=1)
    if sd == 0:
        return float("inf") if sums.mean() > 0 else 0.0
    return float(sums.mean() / (sd / np.sqrt(sums.size)))


def score_against(base: Candidate, cand: Candidate, sigma: np.ndarray, channels: Sequence[str],
                  r_base: np.ndarray, r_ext: np.ndarray, group: np.ndarray) -> None:
    """Fill score, gain (overall and per channel), t and significance of cand against base."""
    cand.score = normalised_error(cand.heldout_mse, sigma)
    base_score = normalised_error(base.heldout_mse, sigma)
    cand.gain = 1.0 - cand.score / base_score if base_score > 0 else 0.0
    cand.gain_per_channel = {
        ch: float(1.0 - np.sqrt(cand.heldout_mse[i] / base.heldout_mse[i])) if base.heldout_mse[i] > 0 else 0.0
        for i, ch in enumerate(channels)
    }
    cand.t_stat = paired_t(r_base, r_ext, sigma, group)
    cand.significant = bool(cand.gain >= GAIN_MIN and cand.t_stat >= T_MIN)


def rank(cands: list[Candidate], separation: Callable[[Candidate, Candidate], float] | None = None
         ) -> tuple[str, list[Candidate], list[str], list[str]]:
    """Order by held-out score; name the best significant cause or 'none'; say which significant
    runners-up the data does not tell apart from it (separation(top, other) = paired t of the
    top's held-out improvement over the other). Returns (cause, ranking, notes, the causes not
    separated from the named one)."""
    ordered = sorted(cands, key=lambda c: c.score)
    sig = [c for c in ordered if c.significant and c.cause != "none"]
    notes: list[str] = []
    ties: list[str] = []
    if not sig:
        return "none", ordered, notes, ties
    top = max(sig, key=lambda c: c.gain)
    for c in sig:
        if c is top or separation is None:
            continue
        t = separation(top, c)
        if t < T_SEPARATE:
            ties.append(c.cause)
            notes.append(
                f"{top.cause} and {c.cause} explain the data almost equally well (held-out gains "
                f"{top.gain:.3f} and {c.gain:.3f}, paired t = {t:.1f} < {T_SEPARATE:g}): this data does not "
                "separate them"
            )
    return top.cause, ordered, notes, ties
