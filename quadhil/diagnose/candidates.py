"""The flight candidates of docs/effects.md, fitted and scored in acceleration space.

For every candidate parameter value (a "lane") the model's accelerations are evaluated at the
measured states with plant.batch.derivatives_batch (so the equations and the effect terms are
exactly the plant's), triangle-filtered like the measured second differences (flight.py), and
subtracted from the measurements. Each candidate is then one of three kinds:
  linear     thrust_scale, com_offset, rotational_damping: the accelerations are linear in the
             parameters at given rotor speeds, so two lanes give the exact residual for any
             value and the fit is weighted linear least squares;
  grid       ground_effect, battery_sag, motor_deadzone, weak_motor (per motor): lanes on a
             grid, the training loss minimised by a parabola through the best three grid
             values, the residual there interpolated quadratically between them;
  discrete   imu_delay: whole rows of delay, the best training loss.
Every fit only sees its training folds (scoring.heldout); docs/diagnose.md has the method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from plant.batch import derivatives_batch
from plant.params import Params
from quadhil.diagnose import flight as fl
from quadhil.diagnose import rotors, scoring

CAUSES = ("none", "ground_effect", "imu_delay", "battery_sag", "com_offset", "weak_motor",
          "thrust_scale", "rotational_damping", "motor_deadzone")
GRID = {
    "ground_effect": np.array([0, 0.04, 0.07, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20, 0.22, 0.25, 0.28,
                               0.32, 0.36, 0.40, 0.45, 0.50]),                # rotor_radius_m
    "battery_sag": np.round(np.arange(0, 0.601, 0.05), 3),                      # ohm
    "motor_deadzone": np.round(np.arange(0, 2.001, 0.1), 3),                    # V
    "weak_motor": np.round(np.arange(0, 0.501, 0.05), 3),                       # loss
    "imu_delay": np.arange(0, 9),                                               # rows
}
UNIT_STEP = {"thrust_scale": ("scale", 1.0, 0.1), "rotational_damping": ("k_rot_nms", 0.0, 0.01),
             "com_offset_x": ("dx_m", 0.0, 0.01), "com_offset_y": ("dy_m", 0.0, 0.01)}


@dataclass
class Prepared:
    """Everything the fits need: residuals of every lane, the rows they may use, the noise."""

    residuals: dict[str, list[np.ndarray]]   # cause -> one (n, 4) residual per lane
    valid: np.ndarray                        # (n,) rows usable by every lane
    sigma: np.ndarray                        # (4,) noise floor per channel
    channels_used: np.ndarray                # (4,) bool: channel has data
    block: np.ndarray                        # (n,) block index, -1 outside valid
    fold: np.ndarray
    meas0: fl.Measured
    rotor_speeds: np.ndarray                 # (n, 4) base-model rotor speeds, rad/s
    library: tuple[str, ...] = ()            # discovered-term lanes (polynomial_terms keys)


def model_acc(meas: fl.Measured, W: np.ndarray, volts: np.ndarray, vdd: np.ndarray, P: Params,
              effects, raw: bool = False) -> np.ndarray:
    """Model accelerations (Euler roll, pitch, yaw; vertical) at the measured states,
    triangle-filtered as the measured second differences are."""
    n = W.shape[0]
    X = np.zeros((n, 16))
    X[:, 2] = np.where(np.isfinite(meas.z), meas.z, 1.0)
    if meas.vz is not None:
        X[:, 5] = np.nan_to_num(meas.vz)   # read only by discovered terms in vz
    X[:, 6:9] = np.nan_to_num(meas.ang)
    X[:, 9:12] = np.nan_to_num(meas.body)
    X[:, 12:16] = W
    K = derivatives_batch(X, volts, P, effects, vdd_v=vdd, contact=False)
    drift = meas.__dict__.get("_drift")   # lane-independent: computed once per measurement
    if drift is None:
        drift = meas.__dict__["_drift"] = fl.euler_drift(X[:, 6:9], np.nan_to_num(meas.rates_e), X[:, 9:12])
    eul = fl.body_to_euler_acc(X[:, 6:9], np.nan_to_num(meas.rates_e), X[:, 9:12], K[:, 9:12], drift)
    out = np.empty((n, 4))
    if raw:
        out[:, :3], out[:, 3] = eul, K[:, 5]
        return out
    out[:, :3] = fl.triangle(eul, fl.LAG_ANGLE)
    out[:, 3] = fl.triangle(K[:, 5], fl.LAG_HEIGHT)
    return out


HF_LAG = 6  # rows: the short lag at which the height residual is mostly sensor noise


def noise_floor(flt: fl.Flight, meas: fl.Measured, raw_model_vert: np.ndarray) -> np.ndarray:
    """Per-channel noise sigma of the measured accelerations, from the data alone.

    Angles: the 4th difference of white noise has variance 70 sigma^2, and the attitude moves too
    smoothly for it at 100 Hz; a lag-m second difference multiplies sigma by sqrt(6) / (m dt)^2.
    Height: the samples are sparse and the motion is fast on their scale, so a per-sample noise
    estimate is biased high. Instead the base-model residual at the short lag HF_LAG (where noise
    is (LAG_HEIGHT / HF_LAG)^2 ~ 17x larger and any model error is the same) gives the noise at
    that lag, and a fixed-seed Monte-Carlo of the same interpolation carries it to LAG_HEIGHT."""
    raw = flt.angles_raw
    d4 = np.diff(raw, 4, axis=0)
    s_ang = 1.4826 * np.median(np.abs(d4 - np.median(d4, axis=0)), axis=0) / math.sqrt(70)
    s_ang = np.maximum(s_ang, math.radians(2.0**-20))   # the 12.20 quantum, never below
    sig = np.empty(4)
    sig[:3] = s_ang * math.sqrt(6) / (fl.LAG_ANGLE * fl.ROW_S) ** 2
    hz = fl.heights(flt, np.nan_to_num(meas.ang))
    ok_long = np.isfinite(meas.acc[:, 3])
    if hz.sample_t.size > 20 and ok_long.sum() > 50:
        short = fl.second_difference(meas.z, HF_LAG) - fl.triangle(raw_model_vert, HF_LAG)
        ok = ok_long & np.isfinite(short)
        rms_short = 1.4826 * float(np.median(np.abs(short[ok] - np.median(short[ok]))))
        rng = np.random.default_rng(12345)
        a_s, a_l = [], []
        for _ in range(3):
            zn = np.interp(flt.t, hz.sample_t, rng.normal(0, 1, hz.sample_t.size) * hz.sample_sigma)
            a_s.append(fl.second_difference(zn, HF_LAG)[ok])
            a_l.append(fl.second_difference(zn, fl.LAG_HEIGHT)[ok])
        ratio = float(np.sqrt(np.mean(np.concatenate(a_l) ** 2) / np.mean(np.concatenate(a_s) ** 2)))
        sig[3] = rms_short * ratio
    else:
        sig[3] = 1.0
    return sig


MOTOR_SIDE = ("weak_motor", "motor_deadzone", "battery_sag")   # act through the rotor speeds
NOT_IN_PLANT = ("imu_delay", "motor_deadzone", "battery_sag")   # nothing in the accelerations at given speeds


@dataclass
class Context:
    """What every set of lanes is computed from: the flight, its measurements at every imu_delay
    shift, the motor voltages."""

    flt: fl.Flight
    P: Params
    volts: np.ndarray
    meas: dict[int, fl.Measured]


def _merge(current: dict[str, dict[str, float]], name: str, params: dict[str, float]) -> dict:
    """The plant effects of `current` plus one lane's (name, params); discovered terms (keys
    CHANNEL:MONOMIAL) go into one polynomial_terms effect."""
    fx: dict[str, dict[str, float]] = {}
    for k, v in current.items():
        if ":" in k:
            fx.setdefault("polynomial_terms", {}).update(v)
        elif k not in NOT_IN_PLANT:
            fx[k] = dict(v)
    if name == "polynomial_terms":
        fx.setdefault("polynomial_terms", {}).update(params)
    elif name and name not in NOT_IN_PLANT:
        fx[name] = dict(params)
    return fx


def lanes(ctx: Context, current: dict[str, dict[str, float]], say=lambda s: None) -> tuple[dict, np.ndarray]:
    """The residual of every candidate lane with the effects `current` (name -> parameters) on,
    and the current model's rotor speeds. current = {} is the base model."""
    flt, P, volts = ctx.flt, ctx.P, ctx.volts
    d_cur = int(round(current["imu_delay"]["delay_s"] / fl.ROW_S)) if "imu_delay" in current else 0
    mm = ctx.meas[d_cur]
    loss_cur = np.zeros(4)
    if "weak_motor" in current:
        loss_cur[int(current["weak_motor"]["motor"]) - 1] = current["weak_motor"]["loss"]
    dz_cur = current.get("motor_deadzone", {}).get("deadzone_v", 0.0)
    ri_cur = current.get("battery_sag", {}).get("internal_resistance_ohm", 0.0)
    say("rotor speeds from the codes (eq. 3.47), every motor-side lane")
    gw, gd, gs = GRID["weak_motor"][1:], GRID["motor_deadzone"][1:], GRID["battery_sag"][1:]
    G = 1 + 4 * gw.size + gd.size + gs.size
    loss = np.tile(loss_cur, (G, 1))
    for m in range(4):
        loss[1 + m * gw.size: 1 + (m + 1) * gw.size, m] = gw
    dz = np.full(G, dz_cur)
    dz[1 + 4 * gw.size: 1 + 4 * gw.size + gd.size] = gd
    ri = np.full(G, ri_cur)
    ri[1 + 4 * gw.size + gd.size:] = gs
    skip_w = "weak_motor" in current
    Wl = rotors.reconstruct(flt.t, flt.codes, flt.vdd, P, loss=loss, deadzone_v=dz, r_int_ohm=ri)
    W0 = Wl[0].copy()   # a view would keep every lane's speeds (G x n x 4) alive with the Prepared
    say("model accelerations for every candidate lane")

    def resid(W, fx, m=mm):
        return m.acc - model_acc(m, W, volts, flt.vdd, P, fx or None)

    base_fx = _merge(current, "", {})
    res: dict[str, list[np.ndarray]] = {"none": [resid(W0, base_fx)]}
    r0 = res["none"][0]
    for key, (pk, neutral, step) in UNIT_STEP.items():
        name = "com_offset" if key.startswith("com_offset") else key
        cur = current.get(name)
        if name == "com_offset":
            pv = dict(cur) if cur else {"dx_m": 0.0, "dy_m": 0.0}
            pv[pk] += step
        else:
            pv = {pk: (cur[pk] if cur else neutral) + step}
        res[key] = [resid(W0, _merge(current, name, pv))]
    res["ground_effect"] = [r0] + [resid(W0, _merge(current, "ground_effect", {"rotor_radius_m": r}))
                                   for r in GRID["ground_effect"][1:]]
    for m in range(4):
        res[f"weak_motor_{m + 1}"] = [r0] + [
            r0 if skip_w else resid(Wl[1 + m * gw.size + j], _merge(current, "weak_motor", {"motor": m + 1, "loss": float(l)}))
            for j, l in enumerate(gw)]
    off = 1 + 4 * gw.size
    res["motor_deadzone"] = [r0] + [resid(Wl[off + j], base_fx) for j in range(gd.size)]
    res["battery_sag"] = [r0] + [resid(Wl[off + gd.size + j], base_fx) for j in range(gs.size)]
    del Wl
    say("term library lanes (polynomial_terms at unit coefficient)")
    for term in LIBRARY_WORDS:
        res[term] = [resid(W0, _merge(current, "polynomial_terms", {term: 1.0}))]
    say("imu_delay lanes: the angles read 1..8 rows later")
    res["imu_delay"] = [r0] + [resid(W0, base_fx, ctx.meas[int(d)]) for d in GRID["imu_delay"][1:]]
    return res, W0


def usable_rows(flt: fl.Flight, meas: fl.Measured, residuals: Iterable[np.ndarray], t_start: float) -> np.ndarray:
    """(n,) the rows of flt every residual in `residuals` (each (n, 4)) can use: SETTLE_S after
    t_start, the flight's first instant (the rotor reconstruction starts at steady state), clear
    of the cuts between excerpts, finite angle accelerations, off the ground, motors not idle,
    and no gap in time within a row's windows."""
    valid = flt.t - t_start >= fl.SETTLE_S
    valid &= fl.clear_of_joins(flt)
    valid &= np.all(np.isfinite(meas.acc[:, :3]), axis=1)
    for r in residuals:
        valid &= np.all(np.isfinite(r[:, :3]), axis=1)
    # rows near the ground may be resting on it (contact is not in the acceleration model)
    # (a row with no height sample near it may be resting too: a SONAR is blind below its minimum
    # range, so a long gap is read as "cannot rule out contact" when the table has heights at all)
    if np.isfinite(meas.z).any():
        hz = fl.heights(flt, np.nan_to_num(meas.ang))
        airborne = (np.nan_to_num(meas.z, nan=0.0) >= fl.GROUND_Z_M) & hz.ok
        valid &= fl.window_all(airborne, max(fl.LAG_HEIGHT, fl.LAG_ANGLE))
    idle = np.mean(flt.codes, axis=1) < 20       # motors idle: on the ground, whatever heights say
    valid &= fl.window_all(~idle, fl.LAG_ANGLE)
    # gaps in time (a dropped row breaks the second differences)
    gap = np.concatenate([[False], np.diff(flt.t) > 1.5 * fl.ROW_S])
    valid &= fl.window_all(~gap, max(fl.LAG_HEIGHT, fl.LAG_ANGLE) + 1)
    return valid


def prepare(flt: fl.Flight, P: Params, progress: Callable[[str], None] | None = None) -> Prepared:
    say = progress or (lambda s: None)
    volts = flt.codes * flt.vdd[:, None] / 255
    ctx = Context(flt, P, volts, {int(d): fl.measure(flt, int(d)) for d in GRID["imu_delay"]})
    res, W0 = lanes(ctx, {}, say)
    m0 = ctx.meas[0]
    valid = usable_rows(flt, m0, [r for lanes_ in res.values() for r in lanes_], float(flt.t[0]))
    for lanes_ in res.values():
        for r in lanes_:
            r[~valid] = np.nan
    sigma = noise_floor(flt, m0, model_acc(m0, W0, volts, flt.vdd, P, None, raw=True)[:, 3])
    used = np.array([np.isfinite(res["none"][0][:, c]).sum() > 50 for c in range(4)])
    block = np.where(valid, ((flt.t - flt.t[0]) // fl.BLOCK_S).astype(np.int64), -1)
    fold = scoring.interleaved_folds(block)
    prep = Prepared(res, valid, sigma, used, block, fold, m0, W0, tuple(LIBRARY_WORDS))
    prep.ctx = ctx  # type: ignore[attr-defined]
    return prep


def relinearize(prep: Prepared, current: dict[str, dict[str, float]]) -> Prepared:
    """The same Prepared with every lane recomputed around the model `current` (its effects on):
    the next cause is then fitted against the exact residual of the causes found so far, and its
    interaction with them (a thrust factor scaling a COM torque, ...) is in its lanes."""
    res, W0 = lanes(prep.ctx, current)  # type: ignore[attr-defined]
    for lanes_ in res.values():
        for r in lanes_:
            r[~prep.valid] = np.nan
    out = Prepared(res, prep.valid, prep.sigma, prep.channels_used, prep.block, prep.fold, prep.meas0, W0, prep.library)
    out.ctx = prep.ctx  # type: ignore[attr-defined]
    return out


# ---- fitting ------------------------------------------------------------------------------
# Every model gives the change its effect makes to the base residual, delta(p) (n, 4), and fits
# its parameters on training rows given the residual of everything else (`base`): the residual
# of a set of effects is taken as r0 + sum of their deltas (first order in the effects; the
# deltas of different effects are computed at the base model, docs/diagnose.md "Several causes").

def _weighted(r: np.ndarray, sigma: np.ndarray, used: np.ndarray) -> np.ndarray:
    """(n,) per-row sum of squared normalised residuals over the used channels (NaN -> 0)."""
    z = r[:, used] / sigma[used]
    return np.nansum(z * z, axis=1)


class Linear:
    """Residual linear in the parameters: delta(theta) = sum_j S_j (theta_j - neutral_j)."""

    def __init__(self, r0, lanes, keys, neutral, steps, sigma, used):
        self.S = [np.nan_to_num((r - r0) / s) for r, s in zip(lanes, steps)]
        self.keys, self.neutral = keys, neutral
        self.sigma, self.used = sigma, used

    def fit(self, rows: np.ndarray, base: np.ndarray) -> dict[str, float]:
        w = 1.0 / self.sigma[self.used] ** 2
        y = np.nan_to_num(base[rows][:, self.used])
        cols = [S[rows][:, self.used] for S in self.S]
        A = np.array([[np.sum(ci * cj * w) for cj in cols] for ci in cols])
        b = np.array([-np.sum(ci * y * w) for ci in cols])
        x = np.linalg.lstsq(A, b, rcond=None)[0]
        return {k: float(n0 + xi) for k, n0, xi in zip(self.keys, self.neutral, x)}

    def delta(self, p: dict[str, float]) -> np.ndarray:
        out = np.zeros_like(self.S[0])
        for S, k, n0 in zip(self.S, self.keys, self.neutral):
            out += S * (p[k] - n0)
        return out


class Grid:
    """A 1-D parameter on a grid of lanes; parabolic refinement between the best three."""

    def __init__(self, key, values, lanes, r0, sigma, used, lo=0.0):
        self.key, self.values = key, np.asarray(values, float)
        self.D = [np.nan_to_num(r - r0) for r in lanes]
        self.sigma, self.used = sigma, used
        self.lo = lo

    def _bracket(self, x: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(self.values, x) - 1, 0, len(self.values) - 3))
        j = np.arange(i, i + 3)
        if abs(self.values[j[0]] - x) > abs(self.values[min(j[2] + 1, len(self.values) - 1)] - x) and j[2] + 1 < len(self.values):
            j = j + 1
        return j

    def loss(self, rows: np.ndarray, base: np.ndarray) -> tuple[float, float]:
        """(best parameter, its training loss)."""
        b = base[rows]
        Lg = np.array([float(np.sum(_weighted(b + D[rows], self.sigma, self.used))) for D in self.D])
        g = int(np.argmin(Lg))
        j = np.clip(np.array([g - 1, g, g + 1]) - (g == len(self.values) - 1) + (g == 0), 0, len(self.values) - 1)
        x, y = self.values[j], Lg[j]
        # the parabola through the three points (exact, no fit): y = a u^2 + b u + c, u = x - x1
        u0, u2 = x[0] - x[1], x[2] - x[1]
        s0, s2 = (y[0] - y[1]) / u0, (y[2] - y[1]) / u2
        a = (s2 - s0) / (u2 - u0)
        bb = s0 - a * u0
        if a > 0:
            us = float(np.clip(-bb / (2 * a), u0, u2))
            xs, ls = x[1] + us, float(y[1] + bb * us + a * us * us)
        else:
            xs, ls = float(self.values[g]), float(Lg[g])
        if xs < self.lo:
            xs, ls = self.lo, float(Lg[0])
        return float(xs), ls

    def fit(self, rows, base):
        return {self.key: self.loss(rows, base)[0]}

    def delta(self, p):
        x = p[self.key]
        j = self._bracket(x)
        xs = self.values[j]
        out = 0.0
        for a in range(3):   # quadratic Lagrange interpolation between the three lanes
            la = 1.0
            for b_ in range(3):
                if b_ != a:
                    la *= (x - xs[b_]) / (xs[a] - xs[b_])
            out = out + la * self.D[j[a]]
        return out


class Discrete:
    """imu_delay: whole rows; the best training loss."""

    def __init__(self, values, lanes, r0, sigma, used):
        self.values = values
        self.D = [np.nan_to_num(r - r0) for r in lanes]
        self.sigma, self.used = sigma, used
        self.L0 = np.stack([_weighted(r, sigma, used) for r in lanes])

    def fit(self, rows, base):
        b = base[rows]
        L = [float(np.sum(_weighted(b + D[rows], self.sigma, self.used))) for D in self.D]
        return {"delay_s": float(self.values[int(np.argmin(L))]) * fl.ROW_S}

    def delta(self, p):
        return self.D[int(round(p["delay_s"] / fl.ROW_S))]

    def profile(self) -> np.ndarray:
        return self.L0.sum(axis=1)


class WeakMotor:
    """Four grids, one per motor; the motor with the least training loss wins."""

    def __init__(self, grids: list[Grid]):
        self.grids = grids

    def fit(self, rows, base):
        fits = [g.loss(rows, base) for g in self.grids]
        best = min(range(4), key=lambda m: fits[m][1])
        return {"motor": float(best + 1), "loss": fits[best][0]}

    def delta(self, p):
        return self.grids[int(p["motor"]) - 1].delta({"loss": p["loss"]})


def models(prep: Prepared) -> dict[str, object]:
    R, s, u = prep.residuals, prep.sigma, prep.channels_used
    r0 = R["none"][0]
    out: dict[str, object] = {
        "ground_effect": Grid("rotor_radius_m", GRID["ground_effect"], R["ground_effect"], r0, s, u),
        "imu_delay": Discrete(GRID["imu_delay"], R["imu_delay"], r0, s, u),
        "battery_sag": Grid("internal_resistance_ohm", GRID["battery_sag"], R["battery_sag"], r0, s, u),
        "com_offset": Linear(r0, [R["com_offset_x"][0], R["com_offset_y"][0]], ("dx_m", "dy_m"), (0.0, 0.0),
                             (UNIT_STEP["com_offset_x"][2], UNIT_STEP["com_offset_y"][2]), s, u),
        "weak_motor": WeakMotor([Grid("loss", GRID["weak_motor"], R[f"weak_motor_{m}"], r0, s, u) for m in (1, 2, 3, 4)]),
        "thrust_scale": Linear(r0, [R["thrust_scale"][0]], ("scale",), (1.0,), (UNIT_STEP["thrust_scale"][2],), s, u),
        "rotational_damping": Linear(r0, [R["rotational_damping"][0]], ("k_rot_nms",), (0.0,),
                                     (UNIT_STEP["rotational_damping"][2],), s, u),
        "motor_deadzone": Grid("deadzone_v", GRID["motor_deadzone"], R["motor_deadzone"], r0, s, u),
    }
    for term in prep.library:
        out[term] = Linear(r0, [R[term][0]], (term,), (0.0,), (1.0,), s, u)
    return out


def fit_set(mods: dict[str, object], comps: tuple[str, ...], r0: np.ndarray, rows: np.ndarray,
            passes: int = 3) -> dict[str, dict[str, float]]:
    """Backfitting: each component fitted on `rows` given the deltas of the others."""
    params: dict[str, dict[str, float]] = {}
    deltas: dict[str, np.ndarray] = {}
    for _ in range(passes if len(comps) > 1 else 1):
        for c in comps:
            base = r0 + sum((d for k, d in deltas.items() if k != c), np.zeros_like(r0))
            params[c] = mods[c].fit(rows, base)  # type: ignore[attr-defined]
            deltas[c] = mods[c].delta(params[c])  # type: ignore[attr-defined]
    return params


def residual_of(mods: dict[str, object], params: dict[str, dict[str, float]], r0: np.ndarray) -> np.ndarray:
    out = r0.copy()
    for c, p in params.items():
        out = out + mods[c].delta(p)  # type: ignore[attr-defined]
    return out


# ---- causes beyond the catalogue: the term library ------------------------------------------
# Each term is one key of the plant's polynomial_terms effect (plant/residual_terms.py): its
# lane is the model evaluated with that term at unit coefficient, so a discovered term is
# exactly the extension `quadhil simulate` and `quadhil run` then fly.
LIBRARY_WORDS: dict[str, str] = {
    "tx:1": "a constant roll torque (a tilted rotor, an asymmetric frame)",
    "ty:1": "a constant pitch torque (a tilted rotor, an asymmetric frame)",
    "tz:1": "a constant yaw torque (a tilted rotor, mismatched propeller drag)",
    "tx:p": "a roll torque proportional to the roll rate (damping on one axis)",
    "ty:q": "a pitch torque proportional to the pitch rate (damping on one axis)",
    "tz:r": "a yaw torque proportional to the yaw rate (yaw damping)",
    "tx:p*abs(p)": "a roll torque quadratic in the roll rate (aerodynamic drag of the frame)",
    "ty:q*abs(q)": "a pitch torque quadratic in the pitch rate (aerodynamic drag of the frame)",
    "tz:r*abs(r)": "a yaw torque quadratic in the yaw rate (aerodynamic drag of the frame)",
    "tz:sgn(r)": "a yaw torque of constant size against the yaw rate (Coulomb friction, a tether)",
    "fz:1": "a constant force along the thrust axis (a mass or weight error)",
    "fz:vz": "a vertical force proportional to the climb rate (inflow, vertical drag)",
    "fz:vz*abs(vz)": "a vertical force quadratic in the climb rate (vertical drag of the frame)",
    "thrust:w": "a rotor thrust term linear in rotor speed",
    "thrust:w^3": "a rotor thrust term rising faster than w^2",
}


def describe_term(term: str, value: float) -> tuple[str, str, str]:
    """(channel, equation, words) of a discovered flight term."""
    channel, _, mono = term.partition(":")
    unit = {"tx": "N m", "ty": "N m", "tz": "N m", "fz": "N", "thrust": "N", "drag": "N m", "motor": "N m"}[channel]
    eq = f"{channel} += {value:.4g}" + ("" if mono == "1" else f" * {mono}") + f" [{unit}]"
    return channel, eq, LIBRARY_WORDS.get(term, "")
