"""The bench family: one motor and propeller at steady operating points (docs/flight-csv.md).

Base model (docs/effects.md "Bench effects", thesis eq. 3.33 and ch. 6.5), propeller side:
    v = R i + K_E N w                 (armature voltage balance, v = vdd * duty)
    K_M eta N i = d w^2               (torque balance at steady speed)
    T = b w^2                         (thrust)
Its constants are first fitted from the table as the thesis does (linear regressions through
the origin: i on w^2, v on (i, w), T on w^2), in the products c = d / (K_M eta N) and
k_e = K_E N; then the model is *run* from the command (v) to predict speed, current and thrust,
and those predictions are what is scored against the measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadhil.diagnose import scoring
from quadbase.errors import InputError
from quadbase.tables import read_table

CAUSES = ("none", "thrust_speed_dependence", "idle_current", "supply_sag", "friction_torque",
          "motor_deadzone", "drag_speed_dependence")
# Discovered terms (docs/diagnose.md "Causes beyond the catalogue"): per equation, a library of
# physically named terms in the propeller speed w, the current i and the duty a. An equation's
# term adds to its right-hand side:
#   current  i = c w^2 + ...       (torque balance divided by K_M eta N: a load torque)
#   voltage  a vdd = R i + k_e w + ...
#   thrust   T = b w^2 + ...
LIBRARY = {
    "current:1": "a constant load torque (Coulomb friction, brushes)",
    "current:w": "a load torque proportional to speed (viscous friction)",
    "current:w^3": "a drag torque rising faster than w^2",
    "current:w^4": "a drag torque rising much faster than w^2",
    "voltage:1": "a constant voltage offset (a brush or driver drop when positive)",
    "voltage:i^2": "a voltage drop growing with the square of the current (heating, saturation)",
    "voltage:w^2": "a voltage drop growing with the square of the speed",
    "voltage:(1-a)*w": "back-EMF at the motor terminals during the PWM off-time (the current stops within "
                       "the period, so the mean motor voltage is above duty x vdd)",
    "thrust:1": "a thrust offset (balance tare)",
    "thrust:w": "a thrust term linear in speed (inflow, blade flexing)",
    "thrust:w^3": "a thrust term rising faster than w^2",
    "thrust:w^4": "a thrust term rising much faster than w^2",
}
# Where each bench cause shows most: the sweep that separates it from a cause the table cannot
# tell it from (an undecided group, docs/diagnose.md).
SHOWS = {
    "thrust_speed_dependence": "thrust over a wider speed range (the thrust factor changes with speed)",
    "idle_current": "a row at zero duty with the electronics powered (the idle draw stays when the motor stops)",
    "supply_sag": "rows at one duty with different supply voltages, or the voltage measured at the board",
    "friction_torque": "rows at the lowest speeds the motor turns at (the Coulomb torque stays as the speed falls)",
    "motor_deadzone": "rows at low duty near the start-up voltage (the motor stops above zero volts)",
    "drag_speed_dependence": "a shaft-torque column, or a wider speed range (the drag factor changes with speed)",
}


def term_shows(term: str) -> str:
    eq, mono = term.split(":", 1)
    return {"current": "the current", "voltage": "the voltage balance", "thrust": "the thrust"}[eq] + (
        " at every speed (a constant)" if mono == "1" else f" over a wider range of {'current' if 'i' in mono else 'speed'}")


MIN_ROWS = 10           # fewer operating points cannot both fit 3 constants and hold data out
RPM_TO_RAD_S = 2 * math.pi / 60


@dataclass
class BenchData:
    path: str
    duty: np.ndarray        # 0..1
    vdd: np.ndarray         # V, supply at the board as the table gives it
    current: np.ndarray     # A
    speed: np.ndarray       # rad/s, propeller side
    thrust: np.ndarray | None  # N
    gear_ratio: float | None   # from the table, if given
    excluded: int = 0          # rows left out (propeller stopped)
    torque: np.ndarray | None = None   # N m, the propeller's reaction torque, if measured
    row_sd: np.ndarray | None = None   # (n, ch) noise sigma of every row and channel (row_noise)

    @property
    def v(self) -> np.ndarray:
        return self.vdd * self.duty

    @property
    def channels(self) -> tuple[str, ...]:
        return ("speed_rad_s", "current_a") + (("thrust_n",) if self.thrust is not None else ())

    def measured(self) -> np.ndarray:
        cols = [self.speed, self.current] + ([self.thrust] if self.thrust is not None else [])
        return np.column_stack(cols)


MAX_CURRENT_A = 1000.0   # far above any small multirotor's motor branch: a larger value is not a reading


def is_bench(header: set[str]) -> bool:
    return "current_a" in header and ("code" in header or "duty" in header)


def load(path: str | Path) -> BenchData:
    t = read_table(
        path, ("vdd_v", "current_a"),
        one_of=(("code", "duty"), ("speed_rad_s", "motor_speed_rad_s", "rpm")),
        time_column=None,
    )
    where = str(path)
    if "code" in t:
        duty = t["code"] / 255.0
    else:
        duty = t["duty"]
        bad = np.flatnonzero(~((duty >= 0) & (duty <= 1)))
        if bad.size:
            raise InputError(f"duty {duty[bad[0]]:g} outside 0..1", where=f"{where} line {t.lines[bad[0]]} column duty")
    gear = None
    if "gear_ratio" in t:
        g = t["gear_ratio"]
        if np.any(~np.isfinite(g)) or np.ptp(g) > 0 or g[0] <= 0:
            raise InputError("gear_ratio must be one positive value for the whole table", where=f"{where} column gear_ratio")
        gear = float(g[0])
    if "speed_rad_s" in t:
        speed = t["speed_rad_s"]
    elif "motor_speed_rad_s" in t:
        if gear is None:
            raise InputError("motor_speed_rad_s needs a gear_ratio column (motor speed / propeller speed)", where=where)
        speed = t["motor_speed_rad_s"] / gear
    else:
        # rpm is the propeller's, or the motor's when the table gives a gear ratio
        speed = t["rpm"] * RPM_TO_RAD_S / (gear or 1.0)
    thrust = t["thrust_n"] if "thrust_n" in t else None
    torque = t["torque_nm"] if "torque_nm" in t else None
    cols = {"vdd_v": t["vdd_v"], "current_a": t["current_a"], "speed": speed}
    if thrust is not None:
        cols["thrust_n"] = thrust
    if torque is not None:
        cols["torque_nm"] = torque
    for name, col in cols.items():
        bad = np.flatnonzero(~np.isfinite(col))
        if bad.size:
            raise InputError("empty or non-finite cell", where=f"{where} line {t.lines[bad[0]]} column {name}")
    # what no motor branch on a bench can show: a supply of 0 V or less, a negative current or
    # speed, kiloamperes, or a table whose current was never measured
    for name, col, ok, why in (
            ("vdd_v", t["vdd_v"], t["vdd_v"] > 0, "is not a positive supply voltage"),
            ("current_a", t["current_a"], (t["current_a"] >= 0) & (t["current_a"] <= MAX_CURRENT_A),
             f"is not a motor current (0 .. {MAX_CURRENT_A:g} A)"),
            ("speed", speed, speed >= 0, "is a negative speed")):
        bad = np.flatnonzero(~ok)
        if bad.size:
            raise InputError(f"{col[bad[0]]:g} {why}", where=f"{where} line {t.lines[bad[0]]} column {name}")
    if not np.any(t["current_a"] > 0):
        raise InputError("every current is 0: the table has no current measurement to fit", where=f"{where} column current_a")
    # A stopped propeller (thesis test 7, locked rotor) has no torque balance: not a steady point
    # of the model, so it is left out and counted.
    keep = speed > 0.02 * max(float(speed.max()), 1e-9)
    if keep.sum() < MIN_ROWS:
        raise InputError(
            f"has {int(keep.sum())} operating points with the propeller turning, at least {MIN_ROWS} needed to fit and hold out data",
            where=where,
        )
    if np.ptp(duty[keep] * t["vdd_v"][keep]) <= 0:
        raise InputError("every row has the same voltage: the table does not span an operating range", where=where)
    return BenchData(where, duty[keep], t["vdd_v"][keep], t["current_a"][keep], speed[keep],
                     None if thrust is None else thrust[keep], gear, int((~keep).sum()),
                     None if torque is None else torque[keep])



# library terms that are a bench cause's own regression column
OWN_COLUMNS = (("current:1", "idle_current"), ("current:1", "friction_torque"), ("current:w", "friction_torque"),
               ("current:w^3", "drag_speed_dependence"), ("thrust:w^3", "thrust_speed_dependence"),
               ("voltage:1", "motor_deadzone"))


def describe(comp: str, value: float) -> tuple[str, str, str]:
    """(channel, equation, words) of a discovered bench term."""
    return comp.split(":", 1)[0], term_text(comp, value), LIBRARY[comp]


def _lstsq(a: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.linalg.lstsq(a, y, rcond=None)[0]


def _term(name: str, w: np.ndarray, i: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The value of library term `equation:monomial` at speed w, current i and duty a."""
    mono = name.split(":", 1)[1]
    if mono == "1":
        return np.ones_like(w)
    if mono == "(1-a)*w":
        return (1.0 - a) * w
    base, _, power = mono.partition("^")
    x = w if base == "w" else i
    return x ** (float(power) if power else 1.0)


def _solve(data: BenchData, rows: np.ndarray, design, y: np.ndarray, sd_y: np.ndarray | None,
           noisy: tuple[int, ...]) -> np.ndarray:
    """Weighted least squares of y on design(w, i) over `rows`.

    Each row is weighted by the inverse of its error sigma: the noise of y plus the noise of the
    measured regressors (speed, current: channel indices in `noisy`) carried through the fitted
    slope of the equation, from a first unweighted pass. The measurement noise grows with the
    level (a relative and an absolute part, row_noise), so unweighted regressions let the
    noisiest rows at full speed decide the small terms (the viscous friction's w beside w^2);
    Gauss-Markov: weighting by the inverse variance is the least-variance linear fit."""
    w, i = data.speed[rows], data.current[rows]
    coef = _lstsq(design(w, i), y)
    if data.row_sd is None:
        return coef
    sd = data.row_sd[rows]
    var = np.zeros_like(w) if sd_y is None else sd_y**2
    for ch in noisy:
        h = 1e-4 * max(float(np.max(np.abs(w if ch == 0 else i))), 1e-9)
        dw, di = (h, 0.0) if ch == 0 else (0.0, h)
        slope = (design(w + dw, i + di) - design(w - dw, i - di)) @ coef / (2 * h)
        var = var + (slope * sd[:, ch]) ** 2
    s = np.sqrt(np.maximum(var, (1e-6 * float(np.max(np.abs(y)))) ** 2 + 1e-300))
    return _lstsq(design(w, i) / s[:, None], y / s)


def fit(data: BenchData, comps: tuple[str, ...], rows: np.ndarray) -> dict[str, float]:
    """Constants (c, k_e, R, b) and the parameters of every component in `comps` (bench causes
    and library terms) by the thesis's linear regressions, on `rows`, each weighted by its rows'
    noise (_solve)."""
    i, v, a = data.current[rows], data.v[rows], data.duty[rows]
    sd = data.row_sd[rows] if data.row_sd is not None else None
    S = set(comps)
    p: dict[str, float] = {}
    # current: i = c w^2 [+ const (idle and/or Coulomb)] [+ viscous w] [+ c k_d w^3] [+ terms]
    names = ["c"]
    if "idle_current" in S or "friction_torque" in S:
        names.append("i0")
    if "friction_torque" in S:
        names.append("i1")
    if "drag_speed_dependence" in S:
        names.append("c3")
    lib_i = [c for c in comps if c.startswith("current:")]
    names += lib_i
    powers = {"c": 2.0, "i0": 0.0, "i1": 1.0, "c3": 3.0}

    def current_design(w, i_):
        return np.column_stack([w ** powers[k] for k in names if k in powers]
                               + [_term(c, w, i_, a) for c in lib_i])
    p.update(zip(names, map(float, _solve(data, rows, current_design, i, None if sd is None else sd[:, 1], (0,)))))
    idle_in_v = "idle_current" in S and ("friction_torque" in S or any(c == "current:1" for c in lib_i))
    idle = p["i0"] if ("idle_current" in S and not idle_in_v) else 0.0
    # voltage: a vdd = R (i - idle) + k_e w [+ R_int a i] [+ const: deadzone, or -R idle] [+ terms]
    names = ["R", "k_e"]
    if "supply_sag" in S:
        names.append("internal_resistance_ohm")
    const_v = "motor_deadzone" in S or idle_in_v
    if const_v:
        names.append("v0")
    lib_v = [c for c in comps if c.startswith("voltage:")]
    names += lib_v

    def voltage_design(w, i_):
        cols = [i_ - idle, w] + ([a * i_] if "supply_sag" in S else []) + ([np.ones_like(w)] if const_v else [])
        return np.column_stack(cols + [_term(c, w, i_, a) for c in lib_v])
    # the duty and the supply are read, not measured with noise worth weighting: only the
    # regressors' noise counts
    p.update(zip(names, map(float, _solve(data, rows, voltage_design, v, None, (0, 1)))))
    if "idle_current" in S:
        p["idle_a"] = -p["v0"] / p["R"] if idle_in_v else idle
    if "motor_deadzone" in S:
        p["deadzone_v"] = p["v0"] if not idle_in_v else float("nan")
    if data.thrust is not None:
        tt = data.thrust[rows]
        names = ["b"] + (["b3"] if "thrust_speed_dependence" in S else [])
        lib_t = [c for c in comps if c.startswith("thrust:")]
        names += lib_t

        def thrust_design(w, i_):
            return np.column_stack([w**2] + ([w**3] if "b3" in names else []) + [_term(c, w, i_, a) for c in lib_t])
        p.update(zip(names, map(float, _solve(data, rows, thrust_design, tt, None if sd is None else sd[:, 2], (0,)))))
        if "b3" in p:
            p["k_per_rad_s"] = p["b3"] / p["b"]
    if "drag_speed_dependence" in S:
        p["k_drag_per_rad_s"] = p["c3"] / p["c"]
    if "friction_torque" in S:
        # the current terms are torques / (K_M eta N) = torques / (eta k_e) with K_M = K_E
        coul_i = p["i0"] - (p.get("idle_a", 0.0) if "idle_current" in S else 0.0)
        p["coulomb_current_a"], p["viscous_current_a_s"] = coul_i, p["i1"]
    return p


def _current(p: dict[str, float], comps: tuple[str, ...], w: np.ndarray, a: np.ndarray) -> np.ndarray:
    i = p["c"] * w**2 + p.get("i0", 0.0) + p.get("i1", 0.0) * w + p.get("c3", 0.0) * w**3
    for c in comps:
        if c.startswith("current:"):
            i = i + p[c] * _term(c, w, np.zeros_like(w), a)
    return i


def simulate(data: BenchData, comps: tuple[str, ...], p: dict[str, float]) -> np.ndarray:
    """Run the model from the command: solve the voltage balance for the speed at every row
    (bisection: the balance falls monotonically with speed for physical constants), then the
    current and the thrust at that speed."""
    a, vdd = data.duty, data.vdd
    idle = p.get("idle_a", 0.0) if "idle_current" in comps else 0.0
    r_int = p.get("internal_resistance_ohm", 0.0)
    v0 = p.get("v0", 0.0)
    lib_v = [c for c in comps if c.startswith("voltage:")]

    def balance(w):
        i = _current(p, comps, w, a)
        need = p["R"] * (i - idle) + p["k_e"] * w + v0 + r_int * a * i
        for c in lib_v:
            need = need + p[c] * _term(c, w, i, a)
        return a * vdd - need

    lo = np.zeros_like(a)
    hi = np.full_like(a, 4.0 * float(np.max(data.speed)) + 1.0)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        up = balance(mid) > 0
        lo, hi = np.where(up, mid, lo), np.where(up, hi, mid)
    w = np.where(balance(np.zeros_like(a)) > 0, 0.5 * (lo + hi), 0.0)
    cols = [w, _current(p, comps, w, a)]
    if data.thrust is not None:
        T = p["b"] * w**2 + p.get("b3", 0.0) * w**3
        for c in comps:
            if c.startswith("thrust:"):
                T = T + p[c] * _term(c, w, np.zeros_like(w), a)
        cols.append(T)
    return np.column_stack(cols)


def domain_errors(data: BenchData, comps: tuple[str, ...], p: dict[str, float]) -> dict[str, str]:
    """Components (or 'constants') whose fitted parameters leave their physical domain."""
    out: dict[str, str] = {}
    bad = [f"{k} = {p[k]:.3g}" for k in ("R", "k_e", "c", "b") if k in p and not p[k] > 0]
    if bad:
        out["constants"] = "motor constants must be positive, fitted " + ", ".join(bad)
    wmax = float(np.max(data.speed))
    checks = {
        "idle_current": [("idle_a", 0.0)], "supply_sag": [("internal_resistance_ohm", 0.0)],
        "motor_deadzone": [("deadzone_v", 0.0)],
        "friction_torque": [("coulomb_current_a", 0.0), ("viscous_current_a_s", 0.0)],
    }
    for c in comps:
        for key, lo in checks.get(c, []):
            if not p.get(key, float("nan")) >= lo:
                out[c] = f"fitted {key} = {p.get(key, float('nan')):.3g} is outside its physical domain (>= {lo:g})"
        for key, what in (("k_per_rad_s", "thrust"), ("k_drag_per_rad_s", "drag")):
            if c == {"k_per_rad_s": "thrust_speed_dependence", "k_drag_per_rad_s": "drag_speed_dependence"}[key] \
                    and not 1 + p[key] * wmax > 0:
                out[c] = f"fitted {key} = {p[key]:.3g} makes the {what} factor negative within the table"
    return out


def _flexible(data: BenchData) -> tuple[np.ndarray, np.ndarray, int]:
    """(fitted, residual, degrees of freedom) of a cubic surface in (v, duty) per channel.

    Every bench model (base or with an effect) makes each channel a smooth function of the
    motor voltage v and the duty a (supply_sag separates them); a cubic surface in (v, a) with
    cross terms follows any of them to well below the measurement noise, so what it leaves is
    the noise."""
    X = _surface(data)
    y = data.measured()
    n, p = X.shape
    fitted = X @ np.linalg.lstsq(X, y, rcond=None)[0]
    return fitted, y - fitted, max(n - p, 1)


def _surface(data: BenchData) -> np.ndarray:
    """The design of a cubic surface in (v, duty) with cross terms."""
    v = data.v / max(float(np.max(data.v)), 1e-9)
    a = data.duty
    return np.column_stack([np.ones_like(v), v, v**2, v**3, a, a * v, a * v**2, a**2, a**2 * v, a**3])


def noise_floor(data: BenchData) -> np.ndarray:
    """Per-channel noise sigma, model-free: the residual of the flexible fit (_flexible) divided
    by its degrees of freedom."""
    _, res, dof = _flexible(data)
    sigma = np.sqrt(np.sum(res**2, axis=0) / dof)
    return np.maximum(sigma, _floor(data))


def _floor(data: BenchData) -> np.ndarray:
    # never below 0.01 % of the typical value: a perfect table would otherwise divide by zero
    return 1e-4 * np.median(np.abs(data.measured()), axis=0) + 1e-12


def row_noise(data: BenchData) -> np.ndarray:
    """(n, ch) noise sigma of every row: sigma^2 = s_abs^2 + (s_rel y)^2 per channel, the model of
    an instrument with an absolute and a relative error, fitted (non-negative least squares) to
    the squared residuals of the flexible fit against its fitted level y."""
    fitted, res, dof = _flexible(data)
    n = res.shape[0]
    out = np.empty_like(res)
    for k in range(res.shape[1]):
        r2 = res[:, k] ** 2 * (n / dof)
        y2 = fitted[:, k] ** 2
        coef = _lstsq(np.column_stack([np.ones(n), y2]), r2)
        if coef[0] < 0 or coef[1] < 0:
            # one part alone, the one that fits the squared residuals better
            alone = [(float(np.mean(r2)), 0.0), (0.0, float(np.sum(r2 * y2) / max(float(np.sum(y2 * y2)), 1e-300)))]
            coef = min(alone, key=lambda c: float(np.sum((r2 - c[0] - c[1] * y2) ** 2)))
        out[:, k] = np.sqrt(np.maximum(coef[0] + coef[1] * y2, 0.0))
    return np.maximum(out, _floor(data))


PARAM_KEYS = {"none": (), "thrust_speed_dependence": ("k_per_rad_s",), "idle_current": ("idle_a",),
              "supply_sag": ("internal_resistance_ohm",), "motor_deadzone": ("deadzone_v",),
              "friction_torque": ("coulomb_nm", "viscous_nms"), "drag_speed_dependence": ("k_drag_per_rad_s",)}


def param_keys(cause: str) -> tuple[str, ...]:
    return PARAM_KEYS.get(cause, (cause,))


def _component_params(p: dict[str, float], comp: str, eta_ke: float) -> dict[str, float]:
    if comp == "friction_torque":
        return {"coulomb_nm": p["coulomb_current_a"] * eta_ke, "viscous_nms": p["viscous_current_a_s"] * eta_ke}
    if comp in LIBRARY:
        return {comp: p[comp]}
    return {k: p[k] for k in param_keys(comp)}


def term_text(comp: str, value: float) -> str:
    """A library term as an equation: 'thrust_n += 1.2e-05 * w' (w propeller rad/s, i A)."""
    eq, mono = comp.split(":", 1)
    lhs = {"current": "current_a", "voltage": "voltage_v", "thrust": "thrust_n"}[eq]
    return f"{lhs} += {value:.4g}" + ("" if mono == "1" else f" * {mono}")


def diagnose(data: BenchData, params_n: float, params_eta: float, progress=None) -> dict:
    """Fit every bench candidate, score on held-out folds, select up to three causes together
    (scoring.forward_select), and say what the data cannot tell apart."""
    say = progress or (lambda s: None)
    n = data.speed.size
    order = np.argsort(data.v, kind="stable")
    group = np.empty(n, dtype=np.int64)
    group[order] = np.arange(n)                 # each row its own block, in voltage order
    fold = scoring.interleaved_folds(group)
    y = data.measured()
    sigma = noise_floor(data)
    data.row_sd = row_noise(data)
    channels = data.channels
    gear = data.gear_ratio if data.gear_ratio is not None else params_n
    eta = 1.0 if gear == 1.0 else params_eta    # a direct drive has no gearbox loss
    notes: list[str] = []
    drive = None
    if data.torque is not None and data.gear_ratio is None:
        # the table does not say: a measured torque shows the gearbox loss, or its absence
        gear, eta, drive = drive_test(data, fold, group, params_n, params_eta)
        said = {"direct": "a direct drive (gear ratio 1, no gearbox loss)",
                "gearbox": f"a gearbox (the parameter set's N = {params_n:g}, eta = {params_eta:g})",
                "undecided": f"neither (the parameter set's N = {params_n:g}, eta = {params_eta:g} is kept)"}[drive["choice"]]
        notes.append(f"no gear_ratio column; the measured torque shows {said}: fitted eta = {drive['eta_fitted']:.3f} "
                     f"+- {drive['eta_se']:.2g}, held-out paired t (direct drive over gearbox) = {drive['paired_t']:.1f}")
    if data.thrust is None:
        notes.append("no thrust_n column: thrust_speed_dependence cannot be identified from this table")
    if np.ptp(data.duty) < 0.2:
        notes.append("duty spans less than 0.2: supply_sag and idle_current are hard to tell apart")
    if data.gear_ratio is None and drive is None:
        notes.append(f"no gear_ratio column: the parameter set's N = {params_n:g} is used to split K_E N and d; "
                     "the table cannot show the gear ratio (N enters the steady model only through K_E N and "
                     "K_M eta N, so a gearbox and a direct drive predict every row alike); a direct drive table "
                     "says gear_ratio = 1")
    cache: dict[tuple[str, ...], scoring.Trial] = {}

    def evaluate(comps: tuple[str, ...]) -> scoring.Trial:
        key = tuple(sorted(comps))
        if key in cache:
            return cache[key]
        r, fits = scoring.heldout(fold, lambda rows: fit(data, comps, rows), lambda p: simulate(data, comps, p) - y)
        full = fit(data, comps, np.ones(n, bool))
        ke = full["k_e"]
        per = {c: _component_params(full, c, eta * ke) for c in comps}
        se_raw = [{f"{c}.{k}": v for c in comps for k, v in _component_params(f, c, eta * f["k_e"]).items()}
                  for f in fits]
        se = scoring.jackknife_se(se_raw) if se_raw and se_raw[0] else {}
        unc = {c: {k: se.get(f"{c}.{k}", float("nan")) for k in per[c]} for c in comps}
        tr = scoring.Trial(comps, r, per, unc, domain_errors(data, comps, full))
        tr.full = full  # type: ignore[attr-defined]
        tr.fits = fits  # type: ignore[attr-defined]
        cache[key] = tr
        return tr

    # one candidate at a time: the ranking, with the physical-domain rejections
    cands: dict[str, scoring.Candidate] = {}
    resid: dict[str, np.ndarray] = {}
    rejected: list[dict] = []
    for cause in CAUSES:
        if cause == "thrust_speed_dependence" and data.thrust is None:
            continue
        say(f"bench: fitting {cause}")
        comps = () if cause == "none" else (cause,)
        tr = evaluate(comps)
        full = tr.full  # type: ignore[attr-defined]
        params = tr.parameters.get(cause, {})
        c = scoring.Candidate(cause, params, tr.uncertainty.get(cause, {}), scoring.channel_mse(tr.residual))
        c.constants = _constants(full, gear, eta)  # type: ignore[attr-defined]
        c.constants_se = _constants_se(tr.fits, gear, eta)  # type: ignore[attr-defined]
        if tr.rejected:
            why = "; ".join(tr.rejected.values())
            if cause == "none":
                notes.append(f"the base model's own fit is unphysical: {why}")
            else:
                rejected.append({"cause": cause, "parameters": params, "reason": why})
                c.notes.append(f"rejected: {why}")
        cands[cause] = c
        resid[cause] = tr.residual
    base = cands["none"]
    for c in cands.values():
        scoring.score_against(base, c, sigma, channels, resid["none"], resid[c.cause], group)
        if c.notes and c.notes[-1].startswith("rejected"):
            c.significant = False
    ranked = [c for c in sorted(cands.values(), key=lambda c: c.score)
              if not any(r["cause"] == c.cause for r in rejected)]
    say("bench: forward selection of up to three causes, then the term library")
    n_eff = np.full(len(channels), float(n))

    def structured(r):
        return bool(scoring.beyond_noise(np.sqrt(scoring.channel_mse(r)), sigma, n_eff).any())

    def compatible(current, c):
        S = set(current) | {c}
        if "motor_deadzone" in S and "idle_current" in S and ("friction_torque" in S or "current:1" in S):
            return False     # three constant terms the regressions cannot split
        if c in LIBRARY and c.startswith("thrust:") and data.thrust is None:
            return False
        # a library term that is a catalogued component's own column would only split its value
        return not any(c == term and owner in S for term, owner in OWN_COLUMNS)

    catalogue = [c for c in CAUSES if c != "none" and c in cands]
    def frame(current):
        # a bench model is refitted whole: every component together, by the regressions
        done = current.components if current is not None else ()
        return lambda c: evaluate(done + (c,))

    steps, final = scoring.forward_select(
        catalogue, list(LIBRARY), frame, resid["none"], sigma, group, structured, compatible)
    steps, final = _pair_search(steps, final, catalogue, evaluate, sigma, group, compatible)
    if len(steps) > 1:
        steps, final = _swap_refine(steps, final, catalogue + list(LIBRARY), evaluate, resid["none"], sigma, group,
                                    compatible)
        _groups_in_context(steps, final, catalogue + list(LIBRARY), evaluate, sigma, group, compatible)
    ext = evaluate(final.components) if final is not None else evaluate(())
    return {
        "family": "bench", "channels": channels, "sigma": sigma, "candidates": cands,
        "ranking": ranked, "rejected": rejected, "steps": steps, "extended_trial": ext,
        "notes": notes, "heldout": resid | {"extended": ext.residual},
        "channels_used": np.ones(len(channels), bool), "order": order, "volts": data.v, "duty": data.duty,
        "measured": y, "speed": data.speed, "rows": n, "excluded_rows": data.excluded, "path": data.path,
        "n_eff": n_eff, "group": group, "structured": structured(resid["none"]),
        "extended_constants": _constants(ext.full, gear, eta),  # type: ignore[attr-defined]
        "extended_constants_se": _constants_se(ext.fits, gear, eta),  # type: ignore[attr-defined]
        "regimes": {"voltage_v": data.v, "speed_rad_s": data.speed, "duty": data.duty},
        "library": LIBRARY, "describe": describe, "tell_apart": (SHOWS, "bench table", term_shows), "drive": drive,
    }


def _score(tr: scoring.Trial, sigma: np.ndarray) -> float:
    return scoring.normalised_error(scoring.channel_mse(tr.residual), sigma)


def _significant(without: scoring.Trial, with_: scoring.Trial, sigma: np.ndarray, group: np.ndarray) -> bool:
    """The selection rule for one more component: marginal gain >= GAIN_MIN and paired t >= T_MIN."""
    e0, e1 = _score(without, sigma), _score(with_, sigma)
    gain = 1.0 - e1 / e0 if e0 > 0 else 0.0
    return gain >= scoring.GAIN_MIN and scoring.paired_t(without.residual, with_.residual, sigma, group) >= scoring.T_MIN


def _ordered_steps(best: tuple[str, ...], evaluate, sigma, group):
    """The steps of a set of components in greedy order (the one that lowers the held-out error
    most first), or None when one of them is rejected or not significant in that order."""
    order: tuple[str, ...] = ()
    prev = evaluate(())
    steps = []
    while len(order) < len(best):
        c = min((c for c in best if c not in order), key=lambda c: _score(evaluate(order + (c,)), sigma))
        tr = evaluate(order + (c,))
        if tr.rejected or not _significant(prev, tr, sigma, group):
            return None
        e_prev, e = _score(prev, sigma), _score(tr, sigma)
        steps.append(scoring.Step(c, {}, {}, 1.0 - e / e_prev, scoring.paired_t(prev.residual, tr.residual, sigma, group), e))
        order, prev = order + (c,), tr
    for st in steps:
        st.parameters, st.uncertainty = prev.parameters[st.cause], prev.uncertainty.get(st.cause, {})
    return steps, prev


def _pair_search(steps, final, catalogue, evaluate, sigma, group, compatible):
    """Every pair of catalogued causes against the forward selection's result: greedy selection
    misses two causes whose sum one other cause mimics better than either alone (an idle draw plus
    a drag factor falling with speed look like a Coulomb + viscous friction, which is chosen
    first, and then neither of the two adds enough to it). A pair replaces the result when both
    its members are significant added last, its held-out error is lower, and either the paired t
    of its improvement over the result is >= T_SEPARATE or the result has three components and
    is not better than the pair by that much (fewer causes, all catalogued). A bench model is
    cheap: 15 pairs."""
    cur = final if final is not None else evaluate(())
    e_cur = _score(cur, sigma)
    best, e_best = None, e_cur
    for i, a in enumerate(catalogue):
        for b in catalogue[i + 1:]:
            if {a, b} == set(cur.components) or not compatible((a,), b):
                continue
            tr = evaluate((a, b))
            if tr.rejected or _score(tr, sigma) >= e_best:
                continue
            if not (_significant(evaluate((a,)), tr, sigma, group) and _significant(evaluate((b,)), tr, sigma, group)):
                continue
            better = scoring.paired_t(cur.residual, tr.residual, sigma, group) >= scoring.T_SEPARATE
            # with fewer components and not clearly worse: the simpler model of named causes
            simpler = (len(cur.components) > 2
                       and scoring.paired_t(tr.residual, cur.residual, sigma, group) < scoring.T_SEPARATE)
            if not (better or simpler):
                continue
            best, e_best = (a, b), _score(tr, sigma)
    if best is None:
        return steps, final
    found = _ordered_steps(best, evaluate, sigma, group)
    return found if found is not None else (steps, final)


def _swap_refine(steps, final, pool, evaluate, r_base, sigma, group, compatible):
    """Stepwise refinement after forward selection: a component chosen early may stand in for
    two others together. Alternately drop a component that is not significant when added last
    (backward elimination) and replace one by another while that lowers the held-out error;
    keep the result only if, in greedy order, every component has a significant marginal
    gain."""
    def score(tr):
        return _score(tr, sigma)

    def significant(without, with_):
        return _significant(without, with_, sigma, group)

    best = tuple(final.components)
    for _ in range(4):
        changed = False
        full = evaluate(best)
        weakest = [best[:i] + best[i + 1:] for i in range(len(best))
                   if len(best) > 1 and not significant(evaluate(best[:i] + best[i + 1:]), full)]
        if weakest:
            best = min(weakest, key=lambda cs: score(evaluate(cs)))
            changed = True
        e_best, swapped = score(evaluate(best)), None
        for i in range(len(best)):
            rest = best[:i] + best[i + 1:]
            for c in pool:
                if c in best or not compatible(rest, c):
                    continue
                tr = evaluate(best[:i] + (c,) + best[i + 1:])
                if not tr.rejected and score(tr) < e_best * (1 - 1e-6):
                    swapped, e_best = best[:i] + (c,) + best[i + 1:], score(tr)
        if swapped is not None:
            best, changed = swapped, True
        if not changed:
            break
    if set(best) == set(final.components):
        return steps, final
    found = _ordered_steps(best, evaluate, sigma, group)
    return found if found is not None else (steps, final)


def _groups_in_context(steps, final, pool, evaluate, sigma, group, compatible) -> None:
    """The undecided groups of a selection of several causes, each tested with the others in:
    component c of the final model F and an alternative o form a group when o is significant in
    F - c, and F - c + o cannot be told from F (scoring.indistinguishable, with F - c as the
    model they both extend). A library term is no alternative to a catalogued cause: the
    catalogued cause is preferred unless the data clearly prefers the term (the rule of
    scoring.forward_select), and a term in w^3 or w^4 beside a cause's own w^3 column is that
    cause under another name. Every member of a group, c too, is then scored as F with it in
    c's place: its held-out error, and its gain and paired t against F - c."""
    comps = tuple(final.components)

    def score(tr):
        return _score(tr, sigma)

    for st in steps:
        st.undecided, st.separation = [], []
        rest = tuple(x for x in comps if x != st.cause)
        without = evaluate(rest)
        e0 = score(without)
        for o in pool:
            if o in comps or not compatible(rest, o) or (o in LIBRARY and st.cause not in LIBRARY):
                continue
            alt = evaluate(rest + (o,))
            if alt.rejected:
                continue
            gain = 1.0 - score(alt) / e0 if e0 > 0 else 0.0
            t = scoring.paired_t(without.residual, alt.residual, sigma, group)
            if gain < scoring.GAIN_MIN or t < scoring.T_MIN:
                continue
            same, t_ab, cos = scoring.indistinguishable(without.residual, alt.residual, final.residual, sigma, group)
            if same:
                st.undecided.append(scoring.Step(o, alt.parameters[o], alt.uncertainty.get(o, {}), gain, t, score(alt)))
                st.separation.append((o, t_ab, cos))
        if st.undecided:
            # the group's members on one basis: each added last, in c's place beside the others
            # (until here st carries its greedy step's figures: a model without the causes after it)
            st.score = score(final)
            st.gain = 1.0 - st.score / e0 if e0 > 0 else 0.0
            st.t_stat = scoring.paired_t(without.residual, final.residual, sigma, group)


# the voltage regression's columns that take up an idle draw or a deadzone (a constant) and a
# supply sag (duty x current), so that k_e is not biased by them
KE_FREE = ("supply_sag", "motor_deadzone")


def drive_test(data: BenchData, fold: np.ndarray, group: np.ndarray, params_n: float, params_eta: float
               ) -> tuple[float, float, dict]:
    """Gearbox or direct drive, from a measured propeller torque: (N, eta, the test's record).

    At steady speed the torque the propeller puts on the stand is the motor's torque through
    the gearbox less the shaft friction, Q = eta K_M N i_motor - friction, and K_M N = K_E N = k_e
    (SI units), so Q = eta k_e i - (eta k_e idle + coulomb) - viscous w: the gear ratio cancels
    but the gearbox loss does not. Two models are fitted on training folds, torque on (k_e i,
    1, w) with eta fixed at the parameter set's (a gearbox) or at 1 (a direct drive), k_e from a
    voltage regression free of the bench effects (KE_FREE), and scored on the held-out rows; the
    one better by paired t >= T_SEPARATE over the rows is accepted, otherwise the table does not
    tell and the parameter set's gearbox stands. eta itself is also fitted (the coefficient of
    k_e i)."""
    assert data.torque is not None
    q = data.torque
    X = _surface(data)
    sd = float(np.sqrt(np.sum((q - X @ _lstsq(X, q)) ** 2) / max(q.size - X.shape[1], 1)))
    sd = max(sd, 1e-4 * float(np.median(np.abs(q))) + 1e-15)
    held = {}
    etas = []
    for f in range(scoring.K_FOLDS):
        test, train = fold == f, (fold >= 0) & (fold != f)
        if not test.any():
            continue
        ke = fit(data, KE_FREE, train)["k_e"]
        x = ke * data.current
        A = np.column_stack([np.ones_like(x), data.speed])
        full = _lstsq(np.column_stack([x, A])[train], q[train])
        etas.append({"eta": float(full[0])})
        for name, eta in (("gearbox", params_eta), ("direct", 1.0)):
            coef = _lstsq(A[train], q[train] - eta * x[train])
            r = held.setdefault(name, np.full(q.size, np.nan))
            r[test] = (q - eta * x - A @ coef)[test]
    ke = fit(data, KE_FREE, np.ones(q.size, bool))["k_e"]
    x = ke * data.current
    eta_fit = float(_lstsq(np.column_stack([x, np.ones_like(x), data.speed]), q)[0])
    eta_se = scoring.jackknife_se(etas)["eta"]
    s1 = np.array([sd])
    t = scoring.paired_t(held["gearbox"][:, None], held["direct"][:, None], s1, group)   # > 0: direct better
    rms = {k: float(np.sqrt(np.nanmean(v**2))) for k, v in held.items()}
    if t >= scoring.T_SEPARATE:
        choice, n, eta = "direct", 1.0, 1.0
    elif t <= -scoring.T_SEPARATE:
        choice, n, eta = "gearbox", params_n, params_eta
    else:
        choice, n, eta = "undecided", params_n, params_eta
    rec = {"choice": choice, "paired_t": t, "eta_fitted": eta_fit, "eta_se": eta_se,
           "heldout_rms_nm": rms, "params_eta": params_eta,
           "test": (f"torque on (k_e i, 1, w) with eta = {params_eta:g} (gearbox) or 1 (direct drive), held out; "
                    f"one is accepted when better by paired t >= {scoring.T_SEPARATE:g} over the rows")}
    return n, eta, rec


def _constants(p: dict[str, float], n: float, eta: float) -> dict[str, float]:
    """The fitted products as the thesis constants: K_E = k_e / N, d = c K_M eta N with K_M = K_E."""
    ke = p["k_e"] / n
    out = {"R_ohm": p["R"], "K_E_v_s_rad": ke, "d_n_m_s2": p["c"] * ke * eta * n, "gear_ratio": n}
    if "b" in p:
        out["b_n_s2"] = p["b"]
    return out


def _constants_se(fits: list[dict[str, float]], n: float, eta: float) -> dict[str, float]:
    se = scoring.jackknife_se([_constants(f, n, eta) for f in fits])
    se.pop("gear_ratio", None)
    return se
