"""The verdict of a diagnosis, for both families: what was selected, the overall gain, and an
honest word when nothing explains the data (docs/diagnose.md "Verdicts").

    cause = the first selected catalogued name, or `discovered` (the first selected component is
            a library term), or `undecided` (the first selected entry is an undecided group: two
            or more candidates the data cannot tell apart, scoring.indistinguishable), or `none`
            (nothing selected and the base residual is within its noise by scoring.beyond_noise),
            or `unexplained` (nothing selected, but the base residual is structured beyond noise:
            the channel, the regime it trends with and its size against noise are stated).
"""

from __future__ import annotations

import numpy as np

from quadhil.diagnose import scoring


def tell_apart(names: list[str], shows: dict[str, str], record: str, term_shows) -> str:
    """The undecided group in words: which manoeuvre (flight) or sweep (bench) would separate the
    members. shows[name]: where a catalogued cause shows most; term_shows(term): the same for a
    library term."""
    where = [f"{n} shows in {shows[n] if n in shows else term_shows(n)}" for n in names]
    return (f"This data cannot tell {' from '.join(names)}: " + "; ".join(where)
            + f". A {record} that holds these would tell them apart.")


def conclude(result: dict) -> None:
    """Fill result['cause'], ['causes'], ['extended'], ['verdict'] from the selection steps."""
    cands = result["candidates"]
    base = cands["none"]
    used = np.asarray(result["channels_used"], bool)
    chans = [ch for ch, u in zip(result["channels"], used) if u]
    sigma = result["sigma"]
    held = result["heldout"]
    r_base, r_ext = held["none"], held["extended"]
    library = result.get("library", {})
    describe = result.get("describe")
    steps = result["steps"]
    ext = scoring.Candidate("extended", {}, {}, scoring.channel_mse(r_ext))
    sub_base = scoring.Candidate("none", {}, {}, base.heldout_mse[used])
    sub_ext = scoring.Candidate("extended", {}, {}, ext.heldout_mse[used])
    scoring.score_against(sub_base, sub_ext, sigma[used], chans, r_base[:, used], r_ext[:, used], result["group"])
    ext.score, ext.gain, ext.gain_per_channel, ext.t_stat = sub_ext.score, sub_ext.gain, sub_ext.gain_per_channel, sub_ext.t_stat
    tell_how = result.get("tell_apart")     # (shows, record word, term_shows) of the family

    def entry_of(s: scoring.Step) -> dict:
        entry: dict = {"cause": "discovered" if s.cause in library else s.cause, "parameters": dict(s.parameters),
                       "uncertainty": dict(s.uncertainty), "gain": s.gain, "t_stat": s.t_stat,
                       "score": s.score, "not_separated_from": []}
        if s.cause in library and describe is not None:
            value = next(iter(s.parameters.values()))
            channel, eq, words = describe(s.cause, value)
            entry.update({"channel": channel, "terms": eq, "words": words, "term": s.cause})
        return entry

    causes = []
    for s in steps:
        if not s.undecided:
            causes.append(entry_of(s))
            continue
        # an undecided group: every member with its own fit and marginal gain, none chosen
        members = [entry_of(s)] + [entry_of(o) for o in s.undecided]
        names = [s.cause] + [o.cause for o in s.undecided]
        for m, nm in zip(members, names):
            m["not_separated_from"] = [x for x in names if x != nm]
        for o, (nm, t_ab, cos) in zip(s.undecided, s.separation):
            result["notes"].append(
                f"{s.cause} and {nm} cannot be told apart by this data (held-out errors {s.score:.3f} and {o.score:.3f}, "
                f"paired |t| = {t_ab:.1f} < {scoring.T_SEPARATE:g}; their predictions' cosine {cos:.2f} >= "
                f"{scoring.COLLINEAR_MIN:g}): reported as one undecided group")
        causes.append({
            "cause": "undecided", "members": members, "parameters": {}, "uncertainty": {},
            "gain": min(m["gain"] for m in members), "t_stat": min(m["t_stat"] for m in members),
            "not_separated_from": [], "names": names,
            "separation": [{"member": nm, "paired_t": t, "prediction_cosine": cos} for nm, t, cos in s.separation],
            "tell_apart": tell_apart(names, *tell_how) if tell_how is not None else "",
        })
    rms = np.sqrt(base.heldout_mse)
    n_eff = np.asarray(result["n_eff"], float)
    beyond = scoring.beyond_noise(rms, sigma, n_eff) & used
    verdict = {"base_within_noise": not bool(beyond.any()),
               "test": (f"within noise when every channel's held-out base RMS <= {scoring.NOISE_RATIO_MAX:g} sigma "
                        "+ 2.33 / sqrt(2 n_eff) sigma (n_eff independent samples)"),
               "ratio": {ch: float(rms[i] / sigma[i]) for i, ch in enumerate(result["channels"]) if used[i]},
               "bound": {ch: scoring.noise_ratio_bound(n_eff[i]) for i, ch in enumerate(result["channels"]) if used[i]}}
    if causes:
        cause = causes[0]["cause"]
    elif beyond.any():
        cause = "unexplained"
    else:
        cause = "none"
    # where the remaining (or the whole) residual lives: channel, regime, size against noise
    r_left = r_ext if causes else r_base
    rms_left = np.sqrt(scoring.channel_mse(r_left))
    left = scoring.beyond_noise(rms_left, sigma, n_eff) & used
    structure = []
    step = result.get("decimate", [1] * len(result["channels"]))
    for i in np.flatnonzero(left):
        name, corr, shape = scoring.regime_of(r_left[:, i], result["regimes"], int(step[i]))
        structure.append({"channel": result["channels"][i], "rms_over_sigma": float(rms_left[i] / sigma[i]),
                          "regime": name, "correlation": corr, "shape": shape})
    verdict["remaining_structure"] = structure
    if cause == "unexplained":
        parts = [f"{s['channel']} (held-out RMS {s['rms_over_sigma']:.1f}x its noise"
                 + (f", {s['shape']} with {s['regime']}, correlation {s['correlation']:.2f}" if s["regime"] else "")
                 + ")" for s in structure]
        verdict["text"] = ("The base model's residual is structured beyond its noise and no candidate explains it: "
                           + "; ".join(parts) + ".")
    elif cause == "none":
        verdict["text"] = ("The base model's held-out residual is within its noise on every channel "
                           "(" + ", ".join(f"{ch} {v:.2f}x sigma" for ch, v in verdict["ratio"].items()) + ").")
    else:
        verdict["text"] = ""
        if structure:
            verdict["text"] = ("Structure remains beyond noise after the extension: "
                               + "; ".join(f"{s['channel']} {s['rms_over_sigma']:.1f}x its noise"
                                           + (f", {s['shape']} with {s['regime']}" if s["regime"] else "")
                                           for s in structure) + ".")
    result["cause"] = cause
    result["causes"] = causes
    result["extended"] = ext
    result["verdict"] = verdict
    result["baseline_error"] = base.score
    result["extended_error"] = ext.score if causes else base.score
