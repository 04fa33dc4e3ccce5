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
# Two candidates "cannot be told apart by the data" (an undecided group, docs/diagnose.md) when
# both are significant, their held-out errors differ by less than T_SEPARATE standard errors of
# the paired difference over blocks, and the changes they make to the held-out prediction are
# nearly collinear: cosine >= COLLINEAR_MIN (they explain the same structure, not two different
# ones that happen to be worth the same).
COLLINEAR_MIN = 0.9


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


def prediction_cosine(r_cur: np.ndarray, ra: np.ndarray, rb: np.ndarray, sigma: np.ndarray) -> float:
    """Cosine between the changes two models make to the held-out prediction of the current one
    (r_cur - r_a and r_cur - r_b, each channel divided by its noise sigma, over the finite rows)."""
    da, db = (r_cur - ra) / sigma, (r_cur - rb) / sigma
    ok = np.isfinite(da) & np.isfinite(db)
    na, nb = float(np.sqrt(np.sum(da[ok] ** 2))), float(np.sqrt(np.sum(db[ok] ** 2)))
    if na == 0 or nb == 0:
        return 0.0
    return float(np.sum(da[ok] * db[ok]) / (na * nb))


def indistinguishable(r_cur: np.ndarray, ra: np.ndarray, rb: np.ndarray, sigma: np.ndarray,
                      group: np.ndarray) -> tuple[bool, float, float]:
    """(cannot be told apart, |paired t| of their held-out difference, prediction cosine)."""
    t = abs(paired_t(ra, rb, sigma, group))
    cos = prediction_cosine(r_cur, ra, rb, sigma)
    return bool(t < T_SEPARATE and cos >= COLLINEAR_MIN), t, cos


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


# ---- honest verdicts: is the base residual noise? -------------------------------------------
# The base model's held-out residual is "within its noise" when on every channel its RMS is at
# most NOISE_RATIO_MAX noise sigmas plus the sampling spread of an RMS over n_eff independent
# samples (one-sided 99 %: 2.33 / sqrt(2 n_eff)). The noise floors are estimates (measured on the
# clean hidden flights: base RMS / sigma 0.97..1.22 per channel with the generator's turbulence),
# so NOISE_RATIO_MAX leaves room for them; a residual above it has a part of at least 0.9 sigma
# that is not noise.
NOISE_RATIO_MAX = 1.35


def noise_ratio_bound(n_eff: float) -> float:
    return NOISE_RATIO_MAX + 2.33 / float(np.sqrt(2.0 * max(n_eff, 1.0)))


def beyond_noise(rms: np.ndarray, sigma: np.ndarray, n_eff: np.ndarray) -> np.ndarray:
    """(ch,) bool: the channel's held-out RMS exceeds its noise bound (NaN channels: False)."""
    ratio = rms / sigma
    bound = np.array([noise_ratio_bound(n) for n in n_eff])
    return np.isfinite(ratio) & (ratio > bound)


def regime_of(resid: np.ndarray, regimes: dict[str, np.ndarray], step: int = 1) -> tuple[str, float, str]:
    """Against which regime variable the residual trends most: (name, |correlation| of the residual
    with a quadratic in it, 'rises'/'falls'/'bends'). The residual is decimated by `step` first."""
    best = ("", 0.0, "")
    r = resid[::step]
    for name, x in regimes.items():
        x = np.asarray(x, float)[::step]
        ok = np.isfinite(r) & np.isfinite(x)
        if ok.sum() < 8 or np.ptp(x[ok]) <= 0:
            continue
        xs = (x[ok] - x[ok].mean()) / np.std(x[ok])
        A = np.column_stack([np.ones_like(xs), xs, xs * xs])
        coef = np.linalg.lstsq(A, r[ok], rcond=None)[0]
        fit = A @ coef
        ss = float(np.sum((r[ok] - r[ok].mean()) ** 2))
        if ss <= 0:
            continue
        corr = float(np.sqrt(max(0.0, 1.0 - np.sum((r[ok] - fit) ** 2) / ss)))
        if corr > best[1]:
            shape = "bends" if abs(coef[2]) > abs(coef[1]) else ("rises" if coef[1] > 0 else "falls")
            best = (name, corr, shape)
    return best


# ---- several causes at once: forward selection on held-out error ------------------------------
MAX_CAUSES = 3
LIBRARY_MARGIN = 0.05   # how much lower a library term's held-out error must be to displace a catalogued cause


@dataclass
class Trial:
    """One model (a set of components) fitted on training folds and scored on held-out folds."""

    components: tuple[str, ...]
    residual: np.ndarray                       # (n, ch) held-out residual
    parameters: dict[str, dict[str, float]]    # component -> its parameters (full-data fit)
    uncertainty: dict[str, dict[str, float]]   # component -> jackknife SE
    rejected: dict[str, str] = field(default_factory=dict)   # component -> why (physical domain)
    score: float = 0.0


@dataclass
class Step:
    """One selected component: its parameters and its own marginal held-out gain."""

    cause: str
    parameters: dict[str, float]
    uncertainty: dict[str, float]
    gain: float          # marginal: 1 - E_with / E_without
    t_stat: float
    score: float         # E of the model up to and including this step (a member of an undecided
                         # group on a bench table of several causes: of the final model with it in
                         # the group's place, thrust_stand._groups_in_context; gain and t likewise)
    # the other members of an undecided group (scoring.indistinguishable from this one), each
    # with its own fit and marginal gain; empty when the data decides
    undecided: list["Step"] = field(default_factory=list)
    separation: list[tuple[str, float, float]] = field(default_factory=list)  # (member, |t|, cosine)


def forward_select(catalogue: Sequence[str], library: Sequence[str],
                   frame: Callable[[Trial | None], Callable[[str], Trial]], base_residual: np.ndarray,
                   sigma: np.ndarray, group: np.ndarray, structured: Callable[[np.ndarray], bool],
                   compatible: Callable[[tuple[str, ...], str], bool] | None = None,
                   max_k: int = MAX_CAUSES) -> tuple[list[Step], Trial | None]:
    """Add, one at a time, the component that lowers the held-out error most, while the addition
    is significant (marginal gain >= GAIN_MIN and paired t >= T_MIN over the groups) and its
    parameters are physical. frame(current trial) gives the function that fits the current model
    plus one more component (Trial.components = current + that one). Library components
    (discovered terms) are tried only while the current residual is still structured beyond
    noise, and chosen over the best catalogue component only when the data clearly prefers
    them. Returns (steps, the final trial or None)."""
    def score(r):
        return normalised_error(channel_mse(r), sigma)

    steps: list[Step] = []
    current: tuple[str, ...] = ()
    r_cur, e_cur = base_residual, score(base_residual)
    final: Trial | None = None
    for _ in range(max_k):
        chosen = None
        add = frame(final)
        best: dict[str, tuple] = {}
        for name, pool in (("catalogue", catalogue), ("library", library)):
            if name == "library" and not structured(r_cur):
                break
            trials = []
            for c in pool:
                if c in current or (compatible is not None and not compatible(current, c)):
                    continue
                tr = add(c)
                if tr.rejected:
                    continue
                tr.score = score(tr.residual)
                gain = 1.0 - tr.score / e_cur if e_cur > 0 else 0.0
                t = paired_t(r_cur, tr.residual, sigma, group)
                if gain >= GAIN_MIN and t >= T_MIN:
                    trials.append((tr, gain, t, c))
            if trials:
                trials.sort(key=lambda x: x[0].score)
                tr, gain, t, c = trials[0]
                ties = []
                for o in trials[1:]:
                    same, t_ab, cos = indistinguishable(r_cur, o[0].residual, tr.residual, sigma, group)
                    if same:
                        ties.append((o, t_ab, cos))
                best[name] = (tr, gain, t, c, ties)
        # a catalogued cause is preferred; a library term only replaces it when the data clearly
        # prefers the term: held-out error lower by LIBRARY_MARGIN and paired t >= T_SEPARATE (a
        # yaw-only drag that damping on all three axes would otherwise take; in a hover a thrust
        # term in w^3 fits a thrust factor 0.4 % better, which is not a reason)
        chosen = best.get("catalogue")
        lib = best.get("library")
        if lib is not None and (chosen is None or (
                lib[0].score < chosen[0].score * (1.0 - LIBRARY_MARGIN)
                and paired_t(chosen[0].residual, lib[0].residual, sigma, group) >= T_SEPARATE)):
            chosen = lib
        if chosen is None:
            break
        tr, gain, t, c, ties = chosen
        step = Step(c, tr.parameters[c], tr.uncertainty.get(c, {}), gain, t, tr.score)
        for (otr, ogain, ot, oc), t_ab, cos in ties:
            # the selection goes on from the member with the lowest held-out error; the verdict
            # names the group, not that member
            step.undecided.append(Step(oc, otr.parameters[oc], otr.uncertainty.get(oc, {}), ogain, ot, otr.score))
            step.separation.append((oc, t_ab, cos))
        steps.append(step)
        current, r_cur, e_cur, final = tr.components, tr.residual, tr.score, tr
    if final is not None:
        # the parameters of earlier steps as refitted together with the later ones
        for s in steps:
            s.parameters = final.parameters[s.cause]
            s.uncertainty = final.uncertainty.get(s.cause, {})
    return steps, final
