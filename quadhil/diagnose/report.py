"""What `quadhil diagnose` hands back: the JSON (keys of issue 7 and docs/diagnose.md), the
effects specification (flight: plant.effects TOML for `quadhil simulate/run --effects-file`;
bench: the fitted motor constants), and a short markdown report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from plant.effects import Effects
from quadhil.diagnose import scoring, whiteness

UNITS = {
    "roll_acc_rad_s2": "rad/s^2", "pitch_acc_rad_s2": "rad/s^2", "yaw_acc_rad_s2": "rad/s^2",
    "vert_acc_m_s2": "m/s^2", "speed_rad_s": "rad/s", "current_a": "A", "thrust_n": "N",
}
METHOD = {
    "flight": ("acceleration space: at every row the model is evaluated at the measured state (angles, "
               "rates, height, rotor speeds rebuilt from the codes by eq. 3.47) and its Euler-angle and "
               "vertical accelerations, triangle-filtered, are compared with lag-m second differences of "
               "the measured angles (m = 12 rows) and heights (m = 25 rows)"),
    "bench": ("steady-state motor model run from the command (v = vdd * duty) to predict speed, current "
              "and thrust; constants R, K_E, b, d fitted from the table first (thesis ch. 6.5)"),
}


def _r(x, nd=6):
    if x is None:
        return None
    if isinstance(x, (np.integer, int)):
        return int(x)
    x = float(x)
    return None if not math.isfinite(x) else float(f"{x:.{nd}g}")


def _params(c: scoring.Candidate) -> dict:
    out = {}
    for k, v in c.parameters.items():
        out[k] = int(v) if k == "motor" else _r(v)
    return out


def flight_effects(result: dict) -> Effects:
    """The extended model as plant.effects.Effects (empty for 'none')."""
    cause = result["cause"]
    if cause == "none":
        return Effects()
    p = dict(result["candidates"][cause].parameters)
    if cause == "imu_delay":
        p["delay_s"] = round(p["delay_s"], 2)
    if cause == "weak_motor":
        p["motor"] = int(p["motor"])
        p["loss"] = float(min(max(p["loss"], 0.0), 1.0))
    for k in ("rotor_radius_m", "internal_resistance_ohm", "deadzone_v", "k_rot_nms"):
        if k in p:
            p[k] = max(float(p[k]), 1e-9 if k == "rotor_radius_m" else 0.0)
    return Effects.from_dict({cause: p})


def effects_text(result: dict) -> str:
    """The effects file: a flight effects TOML (plant.effects) or the bench's fitted motor."""
    cause = result["cause"]
    top = result["candidates"][cause]
    head = [f"# written by quadhil diagnose from {result['path']}",
            f"# cause: {cause}; held-out gain {max(top.gain, 0):.3f} "
            f"(base error {result['baseline_error']:.4g} -> {result['extended_error']:.4g}, 1 = noise floor)"]
    for k, v in top.parameters.items():
        head.append(f"# {k} = {v:.6g} +- {top.uncertainty.get(k, float('nan')):.2g} (1 sigma, fold jackknife)")
    if result["family"] == "flight":
        return "\n".join(head) + "\n" + flight_effects(result).dumps()
    lines = head + ["# bench motor model (docs/effects.md 'Bench effects'), constants fitted with the cause",
                    "[motor]"]
    for k, v in top.constants.items():  # type: ignore[attr-defined]
        lines.append(f"{k} = {float(v)!r}")
    lines.append(f"[{cause}]")
    for k, v in top.parameters.items():
        lines.append(f"{k} = {float(v)!r}")
    return "\n".join(lines) + "\n"


def residual_tests(result: dict) -> dict:
    """Whiteness and input cross-correlation of the base and the extended held-out residual."""
    fam = result["family"]
    held = result["heldout"]
    chans = result["channels"]
    used = result["channels_used"]
    out = {}
    if fam == "flight":
        from quadhil.diagnose import flight as fl
        prep = result["prep"]
        steps = [2 * fl.LAG_ANGLE + 1] * 3 + [2 * fl.LAG_HEIGHT + 1]
        codes = result["codes"]
        inputs = {
            "collective_code": codes.mean(axis=1), "roll_code_diff": codes[:, 3] - codes[:, 1],
            "pitch_code_diff": codes[:, 2] - codes[:, 0],
            "yaw_code_diff": -codes[:, 0] + codes[:, 1] - codes[:, 2] + codes[:, 3],
            "height_m": prep.meas0.z, "p_rad_s": prep.meas0.body[:, 0], "q_rad_s": prep.meas0.body[:, 1],
            "r_rad_s": prep.meas0.body[:, 2],
        }
    else:
        steps = [1] * len(chans)
        order = result["order"]
        inputs = {"voltage_v": result["volts"][order], "duty": result["duty"][order]}
    for label, cause in (("baseline", "none"), ("extended", result["cause"])):
        r = held[cause]
        if fam == "bench":
            r = r[result["order"]]
        per = {}
        for i, ch in enumerate(chans):
            if not used[i]:
                continue
            per[ch] = {"whiteness": whiteness.ljung_box(r[:, i], steps[i]),
                       "cross_correlation": {name: whiteness.cross_correlation(r[:, i], u, steps[i])
                                             for name, u in inputs.items()}}
        out[label] = per
    return out


def to_json(result: dict, effects_path: str | None) -> dict:
    cands = result["candidates"]
    cause = result["cause"]
    base, top = cands["none"], cands[cause]
    chans = result["channels"]
    used = result["channels_used"]
    per = {}
    for i, ch in enumerate(chans):
        if not used[i]:
            per[ch] = {"unit": UNITS[ch], "used": False}
            continue
        b, e = math.sqrt(base.heldout_mse[i]), math.sqrt(top.heldout_mse[i])
        per[ch] = {"unit": UNITS[ch], "used": True, "baseline_rms": _r(b), "extended_rms": _r(e),
                   "gain": _r(max(1 - e / b, 0.0) if b > 0 else 0.0, 4), "noise_sigma": _r(result["sigma"][i])}
    gain = max(top.gain, 0.0) if cause != "none" else 0.0
    ranking = []
    for c in result["ranking"]:
        ranking.append({"cause": c.cause, "parameters": _params(c),
                        "uncertainty": {k: _r(v, 3) for k, v in c.uncertainty.items()},
                        "gain": _r(max(c.gain, 0.0), 4), "raw_gain": _r(c.gain, 4), "score": _r(c.score, 5),
                        "t_stat": _r(c.t_stat, 3), "significant": c.significant,
                        "gain_per_channel": {k: _r(v, 4) for k, v in c.gain_per_channel.items()},
                        "notes": list(c.notes)})
    doc = {
        "family": result["family"],
        "data": result["path"],
        "cause": cause,
        "not_separated_from": list(result.get("not_separated_from", [])),
        "parameters": _params(top),
        "uncertainty": {k: _r(v, 3) for k, v in top.uncertainty.items()},
        "gain": _r(gain, 4),
        "baseline_error": _r(result["baseline_error"], 6),
        "extended_error": _r(result["extended_error"], 6),
        "error_unit": "held-out RMS residual over the channels, each divided by its noise floor (1 = noise)",
        "per_channel": per,
        "ranking": ranking,
        "identifiability": list(result["notes"]),
        "significance_rule": (f"named only if held-out gain >= {scoring.GAIN_MIN} and paired t over blocks >= "
                              f"{scoring.T_MIN}; runners-up within paired t < {scoring.T_SEPARATE} of the top are "
                              "reported as not separated"),
        "method": METHOD[result["family"]],
        "cross_validation": f"{scoring.K_FOLDS} folds, interleaved contiguous blocks"
                            + (" of 1 s" if result["family"] == "flight" else " (rows in voltage order)"),
        "rows": int(result["rows"]),
        "effects_file": effects_path,
        "residual_tests": result.get("residual_tests"),
    }
    if result["family"] == "bench":
        doc["constants"] = {k: _r(v) for k, v in top.constants.items()}  # type: ignore[attr-defined]
        doc["baseline_constants"] = {k: _r(v) for k, v in base.constants.items()}  # type: ignore[attr-defined]
        doc["excluded_rows"] = int(result.get("excluded_rows", 0))
    else:
        doc["usable_s"] = _r(result["usable_s"], 4)
    return doc


def markdown(doc: dict, plots: list[str]) -> str:
    fam, cause = doc["family"], doc["cause"]
    L = [f"# Diagnosis of {doc['data']}", "",
         f"Family: **{fam}**. Method: {doc['method']}. Scored by {doc['cross_validation']}.", ""]
    if cause == "none":
        L.append("**Cause: none.** No candidate improves the held-out error significantly: the base "
                 "thesis model explains this data down to its noise.")
    else:
        ps = ", ".join(f"{k} = {v:g} ± {doc['uncertainty'].get(k) or 0:.2g}" for k, v in doc["parameters"].items())
        L.append(f"**Cause: {cause}** ({ps}). Held-out error {doc['baseline_error']:.3g} -> "
                 f"{doc['extended_error']:.3g} (1 = noise floor): **gain {doc['gain']:.2f}**.")
        if doc["not_separated_from"]:
            L.append(f"**Not separated from: {', '.join(doc['not_separated_from'])}**: they explain this data "
                     "about as well; a flight with more excitation (see below) is needed to tell them apart.")
    L += ["", "## Where the base model is wrong (held-out, per channel)", "",
          "| channel | unit | noise sigma | base RMS | extended RMS | gain |", "|---|---|---|---|---|---|"]
    for ch, v in doc["per_channel"].items():
        if not v.get("used"):
            L.append(f"| {ch} | {v['unit']} | - | no data | | |")
            continue
        L.append(f"| {ch} | {v['unit']} | {v['noise_sigma']:.3g} | {v['baseline_rms']:.3g} | {v['extended_rms']:.3g} | {v['gain']:.2f} |")
    L += ["", "## Ranking (every candidate fitted on training folds, scored on held-out folds)", "",
          "| cause | parameters | gain | score | t | significant |", "|---|---|---|---|---|---|"]
    for c in doc["ranking"]:
        ps = ", ".join(f"{k}={v:g}" for k, v in c["parameters"].items()) or "-"
        L.append(f"| {c['cause']} | {ps} | {c['gain']:.3f} | {c['score']:.3f} | {c['t_stat']:.1f} | {'yes' if c['significant'] else 'no'} |")
    L += ["", f"Rule: {doc['significance_rule']}.", ""]
    if doc["identifiability"]:
        L += ["## What this data cannot tell", ""] + [f"- {n}" for n in doc["identifiability"]] + [""]
    rt = doc.get("residual_tests") or {}
    if rt:
        L += ["## Residual tests (Ljung-Box whiteness, p > 0.01 = white; input cross-correlation at 1 %)", "",
              "| channel | base white (p) | extended white (p) | inputs correlated with the base residual |",
              "|---|---|---|---|"]
        for ch in rt.get("baseline", {}):
            b, e = rt["baseline"][ch], rt["extended"].get(ch, {})
            corr = [n for n, v in b["cross_correlation"].items() if v["correlated"]]
            pb, pe = b["whiteness"]["p_value"], e.get("whiteness", {}).get("p_value")
            L.append(f"| {ch} | {pb} | {pe} | {', '.join(corr) or '-'} |")
        L.append("")
    if doc.get("effects_file"):
        L += [f"Extended model: `{doc['effects_file']}`"
              + (" (`quadhil simulate --effects-file` / `quadhil run --effects-file`)." if fam == "flight" else "."), ""]
    if plots:
        L += ["## Plots", ""] + [f"![{Path(p).stem}]({Path(p).name})" for p in plots] + [""]
    return "\n".join(L)


def _clean(x):
    """Strict JSON: NaN and infinities become null, numpy scalars plain numbers."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def write_json(doc: dict, path: str | Path) -> None:
    Path(path).write_text(json.dumps(_clean(doc), indent=2, allow_nan=False) + "\n", encoding="utf-8")
