"""What `quadhil diagnose` hands back: the JSON (keys of docs/diagnose.md), the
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
    """The extended model as plant.effects.Effects: every selected cause (empty for none)."""
    spec: dict[str, dict] = {}
    for step in result["steps"]:
        name = step.cause
        p = dict(step.parameters)
        if ":" in name:       # a discovered term, CHANNEL:MONOMIAL
            spec.setdefault("polynomial_terms", {}).update(p)
            continue
        if name == "imu_delay":
            p["delay_s"] = round(p["delay_s"], 2)
        if name == "weak_motor":
            p["motor"] = int(p["motor"])
            p["loss"] = float(min(max(p["loss"], 0.0), 1.0))
        for k in ("rotor_radius_m", "internal_resistance_ohm", "deadzone_v", "k_rot_nms"):
            if k in p:
                p[k] = max(float(p[k]), 1e-9 if k == "rotor_radius_m" else 0.0)
        spec[name] = p
    return Effects.from_dict(spec)


def _kept_why(group: dict) -> str:
    """Why an undecided group's first member is the one carried, as measured: every member's
    held-out error is taken on one basis (the model with that member in the group's place)."""
    kept, others = group["members"][0], group["members"][1:]
    errors = ", ".join(f"{m.get('term', m['cause'])} {m['score']:.4g}" for m in group["members"])
    lowest = all(kept["score"] <= m["score"] for m in others)
    return (("the lowest held-out error" if lowest else "the member the selection kept, not the lowest held-out error")
            + f" ({errors}; 1 = noise floor)")


def effects_text(result: dict) -> str:
    """The effects file: a flight effects TOML (plant.effects) or the bench's fitted motor."""
    head = [f"# written by quadhil diagnose from {result['path']}",
            f"# cause: {result['cause']}; held-out gain {max(result['extended'].gain, 0) if result['causes'] else 0:.3f} "
            f"(base error {result['baseline_error']:.4g} -> {result['extended_error']:.4g}, 1 = noise floor)"]
    for c in result["causes"]:
        if c["cause"] == "undecided":
            head.append(f"# undecided: {' or '.join(c['names'])} explain the data equally well (docs/diagnose.md); "
                        f"this file carries {c['names'][0]} so that it can be flown, {_kept_why(c)}")
            c = c["members"][0]
        for k, v in c["parameters"].items():
            head.append(f"# {c.get('term', c['cause'])}: {k} = {v:.6g} +- {c['uncertainty'].get(k, float('nan')):.2g} "
                        "(1 sigma, fold jackknife)")
    if result["family"] == "flight":
        return "\n".join(head) + "\n" + flight_effects(result).dumps()
    lines = head + ["# bench motor model (docs/effects.md 'Bench effects'), constants fitted with the causes",
                    "[motor]"]
    for k, v in result["extended_constants"].items():
        lines.append(f"{k} = {float(v)!r}")
    terms = {}
    for c in result["causes"]:
        if c["cause"] == "undecided":
            c = c["members"][0]
        if c["cause"] == "discovered":
            terms[c["term"]] = c["parameters"][c["term"]]
            continue
        lines.append(f"[{c['cause']}]")
        for k, v in c["parameters"].items():
            lines.append(f"{k} = {float(v)!r}")
    if terms:
        lines.append("[discovered_terms]  # added to the right-hand side of that bench equation (w rad/s, i A)")
        for k, v in terms.items():
            lines.append(f'"{k}" = {float(v)!r}')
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
    for label, key in (("baseline", "none"), ("extended", "extended")):
        r = held[key]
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


def _cause_entry(c: dict) -> dict:
    out = {"cause": c["cause"], "parameters": {k: (int(v) if k == "motor" else _r(v)) for k, v in c["parameters"].items()},
           "uncertainty": {k: _r(v, 3) for k, v in c["uncertainty"].items()}, "gain": _r(max(c["gain"], 0.0), 4),
           "t_stat": _r(c["t_stat"], 3), "not_separated_from": list(c["not_separated_from"])}
    for k in ("channel", "terms", "words", "term", "tell_apart"):
        if k in c:
            out[k] = c[k]
    if c["cause"] == "undecided":
        out["members"] = [_cause_entry(m) for m in c["members"]]
        out["separation"] = [{"member": s["member"], "paired_t": _r(s["paired_t"], 3),
                              "prediction_cosine": _r(s["prediction_cosine"], 4)} for s in c["separation"]]
    return out


def _label(c: dict) -> str:
    """A cause entry in a few words: a discovered term's equation, a cause with its parameters,
    or an undecided group's members joined by 'or'."""
    if c["cause"] == "undecided":
        return "undecided: " + " or ".join(_label(m) for m in c["members"])
    if c["cause"] == "discovered":
        return c["terms"]
    ps = ", ".join(f"{k}={v:g}" for k, v in c["parameters"].items())
    return c["cause"] + (f" ({ps})" if ps else "")


def to_json(result: dict, effects_path: str | None) -> dict:
    cands = result["candidates"]
    cause = result["cause"]
    base, ext = cands["none"], result["extended"]
    causes = result["causes"]
    chans = result["channels"]
    used = result["channels_used"]
    per = {}
    for i, ch in enumerate(chans):
        if not used[i]:
            per[ch] = {"unit": UNITS[ch], "used": False}
            continue
        b = math.sqrt(base.heldout_mse[i])
        e = math.sqrt(ext.heldout_mse[i]) if causes else b
        per[ch] = {"unit": UNITS[ch], "used": True, "baseline_rms": _r(b), "extended_rms": _r(e),
                   "gain": _r(max(1 - e / b, 0.0) if b > 0 else 0.0, 4), "noise_sigma": _r(result["sigma"][i])}
    gain = max(ext.gain, 0.0) if causes else 0.0
    ranking = []
    for c in result["ranking"]:
        ranking.append({"cause": c.cause, "parameters": _params(c),
                        "uncertainty": {k: _r(v, 3) for k, v in c.uncertainty.items()},
                        "gain": _r(max(c.gain, 0.0), 4), "raw_gain": _r(c.gain, 4), "score": _r(c.score, 5),
                        "t_stat": _r(c.t_stat, 3), "significant": c.significant,
                        "gain_per_channel": {k: _r(v, 4) for k, v in c.gain_per_channel.items()},
                        "notes": list(c.notes)})
    top = _cause_entry(causes[0]) if causes else None
    v = result["verdict"]
    doc = {
        "family": result["family"],
        "data": result["path"],
        "cause": cause,
        "causes": [_cause_entry(c) for c in causes],
        "not_separated_from": ([m.get("term", m["cause"]) for m in top["members"]] if top and "members" in top
                               else top["not_separated_from"] if top else []),
        "parameters": top["parameters"] if top else {},
        "uncertainty": top["uncertainty"] if top else {},
        "gain": _r(gain, 4),
        "baseline_error": _r(result["baseline_error"], 6),
        "extended_error": _r(result["extended_error"], 6),
        "error_unit": "held-out RMS residual over the channels, each divided by its noise floor (1 = noise)",
        "verdict": {"text": v["text"], "base_within_noise": v["base_within_noise"], "test": v["test"],
                    "rms_over_sigma": {k: _r(x, 4) for k, x in v["ratio"].items()},
                    "bound": {k: _r(x, 4) for k, x in v["bound"].items()},
                    "remaining_structure": [{k: (_r(x, 4) if isinstance(x, float) else x) for k, x in s.items()}
                                            for s in v["remaining_structure"]]},
        "per_channel": per,
        "ranking": ranking,
        "rejected": [{"cause": r["cause"], "parameters": {k: _r(x) for k, x in r["parameters"].items()},
                      "reason": r["reason"]} for r in result.get("rejected", [])],
        "identifiability": list(result["notes"]),
        "significance_rule": (f"a cause is added (up to {scoring.MAX_CAUSES}, forward selection) only if its marginal "
                              f"held-out gain >= {scoring.GAIN_MIN} and paired t over blocks >= {scoring.T_MIN}, with "
                              "physical parameters; library terms only when no catalogued cause qualifies and the "
                              f"residual is beyond noise; candidates whose held-out errors differ by paired |t| < "
                              f"{scoring.T_SEPARATE:g} and whose predictions have cosine >= {scoring.COLLINEAR_MIN:g} "
                              "are one undecided group: none of them is chosen"),
        "method": METHOD[result["family"]],
        "cross_validation": f"{scoring.K_FOLDS} folds, interleaved contiguous blocks"
                            + (" of 1 s" if result["family"] == "flight" else " (rows in voltage order)"),
        "rows": int(result["rows"]),
        "effects_file": effects_path,
        "residual_tests": result.get("residual_tests"),
    }
    if result["family"] == "bench":
        doc["constants"] = {k: _r(x) for k, x in result["extended_constants"].items()}
        doc["constants_uncertainty"] = {k: _r(x, 3) for k, x in result["extended_constants_se"].items()}
        doc["baseline_constants"] = {k: _r(x) for k, x in base.constants.items()}  # type: ignore[attr-defined]
        doc["excluded_rows"] = int(result.get("excluded_rows", 0))
        drive = result.get("drive")
        doc["drive"] = None if drive is None else {
            "choice": drive["choice"], "paired_t": _r(drive["paired_t"], 3), "eta_fitted": _r(drive["eta_fitted"], 4),
            "eta_se": _r(drive["eta_se"], 3), "heldout_rms_nm": {k: _r(v, 4) for k, v in drive["heldout_rms_nm"].items()},
            "test": drive["test"]}
    else:
        doc["usable_s"] = _r(result["usable_s"], 4)
        long_flight = result.get("long_flight")
        doc["rows_in_file"] = long_flight["rows_in_file"] if long_flight else int(result["rows"])
        if long_flight:
            doc["long_flight"] = long_flight
    return doc


def _cause_words(c: dict) -> str:
    if c["cause"] == "undecided":
        return "undecided between " + " and ".join(_cause_words(m) for m in c["members"]) + " (the data cannot tell them apart)"
    ps = ", ".join(f"{k} = {v:g} ± {c['uncertainty'].get(k) or 0:.2g}" for k, v in c["parameters"].items())
    if c["cause"] == "discovered":
        return f"discovered term in the {c['channel']} equation, {c['words']}: `{c['terms']}`"
    return f"{c['cause']} ({ps})"


def summary_line(doc: dict) -> str:
    """The one line `quadhil diagnose` prints on stdout."""
    parts = [_label(c) + f" gain {c['gain']:.3f}" for c in doc["causes"]]
    what = "; ".join(parts) if parts else doc["cause"]
    return (f"{doc['family']}: cause {doc['cause']}" + (f": {what}" if parts else "")
            + f"; held-out error {doc['baseline_error']:.3g} -> {doc['extended_error']:.3g} (1 = noise), "
            f"gain {doc['gain']:.3f}" + ("" if parts or doc["cause"] == "none" else ". " + doc["verdict"]["text"]))


def markdown(doc: dict, plots: list[str]) -> str:
    fam, cause = doc["family"], doc["cause"]
    v = doc["verdict"]
    L = [f"# Diagnosis of {doc['data']}", ""]
    if cause == "none":
        first = ("**Cause: none.** No candidate improves the held-out error significantly, and " + v["text"][0].lower()
                 + v["text"][1:])
    elif cause == "unexplained":
        first = "**Cause: unexplained.** " + v["text"]
    else:
        first = (f"**Cause: {cause}.** " + "; ".join(
            f"{_cause_words(c)}, marginal gain {c['gain']:.2f}" for c in doc["causes"])
            + f". Held-out error {doc['baseline_error']:.3g} -> {doc['extended_error']:.3g} (1 = noise floor): "
            f"**gain {doc['gain']:.2f}**." + (" " + v["text"] if v["text"] else ""))
        for c in doc["causes"]:
            if c["cause"] == "undecided":
                first += " **Undecided.** " + c["tell_apart"]
    if doc["rejected"]:
        first += " Rejected as unphysical: " + "; ".join(f"{r['cause']} ({r['reason']})" for r in doc["rejected"]) + "."
    L += [first, "", f"Family: **{fam}**. Method: {doc['method']}. Scored by {doc['cross_validation']}. "
          f"Noise test: {v['test']}.", ""]
    L += ["## Where the base model is wrong (held-out, per channel)", "",
          "| channel | unit | noise sigma | base RMS | base / sigma | extended RMS | gain |", "|---|---|---|---|---|---|---|"]
    for ch, pc in doc["per_channel"].items():
        if not pc.get("used"):
            L.append(f"| {ch} | {pc['unit']} | - | no data | | | |")
            continue
        L.append(f"| {ch} | {pc['unit']} | {pc['noise_sigma']:.3g} | {pc['baseline_rms']:.3g} | "
                 f"{pc['baseline_rms'] / pc['noise_sigma']:.2f} | {pc['extended_rms']:.3g} | {pc['gain']:.2f} |")
    if doc["causes"]:
        L += ["", "## Selected (forward selection on held-out error)", "",
              "| # | cause | parameters / term | marginal gain | t |", "|---|---|---|---|---|"]
        for k, c in enumerate(doc["causes"], 1):
            for m in (c["members"] if c["cause"] == "undecided" else [c]):
                what = m["terms"] if m["cause"] == "discovered" else (
                    ", ".join(f"{kk}={vv:g}" for kk, vv in m["parameters"].items()) or "-")
                who = m["cause"] if m is c else f"undecided: {m['cause']}"
                L.append(f"| {k} | {who} | {what} | {m['gain']:.3f} | {m['t_stat']:.1f} |")
    L += ["", "## Ranking (each candidate alone, fitted on training folds, scored on held-out folds)", "",
          "| cause | parameters | gain | score | t | significant |", "|---|---|---|---|---|---|"]
    for c in doc["ranking"]:
        ps = ", ".join(f"{k}={val:g}" for k, val in c["parameters"].items()) or "-"
        L.append(f"| {c['cause']} | {ps} | {c['gain']:.3f} | {c['score']:.3f} | {c['t_stat']:.1f} | {'yes' if c['significant'] else 'no'} |")
    if doc["rejected"]:
        L += ["", "Rejected (a parameter outside its physical domain; never a cause):", ""]
        L += [f"- {r['cause']}: {r['reason']}" for r in doc["rejected"]]
    L += ["", f"Rule: {doc['significance_rule']}.", ""]
    if doc.get("long_flight"):
        from quadhil.diagnose import screen
        L += screen.markdown(doc["long_flight"])
    if doc["identifiability"]:
        L += ["## What this data cannot tell", ""] + [f"- {n}" for n in doc["identifiability"]] + [""]
    rt = doc.get("residual_tests") or {}
    if rt:
        L += ["## Residual tests (Ljung-Box whiteness, p > 0.01 = white; input cross-correlation at 1 %)", "",
              "| channel | base white (p) | extended white (p) | inputs correlated with the base residual |",
              "|---|---|---|---|"]
        for ch in rt.get("baseline", {}):
            b, e = rt["baseline"][ch], rt["extended"].get(ch, {})
            corr = [n for n, val in b["cross_correlation"].items() if val["correlated"]]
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
