"""Screening of a long flight before it is cut to excerpts (docs/diagnose.md "Long flights").

Every row of the file is looked at, chunk by chunk so memory stays bounded: the base model's
residual per channel (the same residual the diagnosis starts from, candidates.model_acc at the
measured state) and four excitation measures the catalogue causes need (EXCITATION: time near
the ground, roll/pitch-rate RMS, yaw-rate RMS, spread of the collective code), summarised per
window of the excerpt length. When some windows' residual stands out (CHANGE_FACTOR x the
median window's mean square on a channel), the excerpts are those windows only, worst first:
a cause fitted on rows with and without it is diluted. Otherwise half are spread evenly
(coverage, take-off and landing in) and half go where the excitation is highest. An effect that
comes and goes along the flight shows as the windows that stand out: they are named, with their
times."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from plant.params import Params
from quadhil.diagnose import candidates as cd
from quadhil.diagnose import flight as fl
from quadhil.diagnose import rotors

WINDOWS_PER_CHUNK = 10      # windows screened at once (10 x 30 s = 30,000 rows: the size diagnosed whole)
CHANGE_FACTOR = 2.0         # a window whose residual mean square is this many times the flight's median
                            # window's stands out (a 30 s window has ~120 independent second differences
                            # on the angles: the mean square of noise scatters by ~13 % between windows)
MIN_WINDOW_ROWS = int(round(fl.MIN_FLIGHT_S / fl.ROW_S))   # usable rows a window needs for its residual
                            # to count: as many as a diagnosis needs, so excerpts of the windows that
                            # stand out can always be diagnosed
EXCITATION = ("low_height_s", "roll_pitch_rate_rms_rad_s", "yaw_rate_rms_rad_s", "collective_std_code")
EXCITATION_FLOOR = np.array([1.0, 0.01, 0.01, 0.5])   # each quantity's median is taken at least this
                            # (a flight with no low hover has median 0 s: one second is then worth one median)


@dataclass
class Screening:
    starts: np.ndarray          # rows where the chosen excerpts start, ascending
    doc: dict                   # what the JSON's long_flight holds (why each excerpt was chosen, ...)


def _window_bounds(n: int, length: int) -> np.ndarray:
    """Boundaries of n // length windows that tile all n rows (each at least `length` rows)."""
    nw = max(n // length, 1)
    return np.round(np.linspace(0, n, nw + 1)).astype(np.int64)


def _sub(flt: fl.Flight, lo: int, hi: int, sensor_sigma: dict) -> fl.Flight:
    out = fl.Flight(flt.path, flt.t[lo:hi], flt.angles_raw[lo:hi], flt.codes[lo:hi], flt.vdd[lo:hi],
                    flt.sonar[lo:hi], flt.ir[lo:hi], flt.lines[lo:hi])
    # the sensors' noise is a weight for the SONAR/IR merge: one value for the whole flight
    out.__dict__["_sensor_sigma"] = dict(sensor_sigma)
    return out


def _chunk(flt: fl.Flight, P: Params, a: int, b: int, sensor_sigma: dict, R_low: float):
    """Base residual (b - a, 4) with NaN on unusable rows, the chunk's noise floor (4,), and the
    per-row excitation quantities, for rows [a, b) of flt. The chunk is read with a margin on
    both sides, so its windows and the rotor-speed reconstruction (which restarts at steady state)
    have settled by row a."""
    settle = int(round(fl.SETTLE_S / fl.ROW_S))
    lo, hi = max(a - settle - fl.JOIN_REACH, 0), min(b + fl.JOIN_REACH, flt.n)
    sub = _sub(flt, lo, hi, sensor_sigma)
    m = fl.measure(sub)
    W = rotors.reconstruct(sub.t, sub.codes, sub.vdd, P)[0]
    volts = sub.codes * sub.vdd[:, None] / 255
    raw = cd.model_acc(m, W, volts, sub.vdd, P, None, raw=True)
    model = np.empty_like(raw)
    model[:, :3] = fl.triangle(raw[:, :3], fl.LAG_ANGLE)   # as model_acc filters (the second differences' band)
    model[:, 3] = fl.triangle(raw[:, 3], fl.LAG_HEIGHT)
    r = m.acc - model
    ok = cd.usable_rows(sub, m, [r], float(flt.t[0]))   # the rows the diagnosis would use
    r[~ok] = np.nan
    sigma = cd.noise_floor(sub, m, raw[:, 3])
    k = slice(a - lo, b - lo)
    z = np.nan_to_num(m.z, nan=np.inf)
    exc = np.column_stack([(z < R_low) & ok, m.body[:, 0] ** 2 + m.body[:, 1] ** 2, m.body[:, 2] ** 2,
                           sub.codes.mean(axis=1)])
    return r[k], sigma, exc[k], ok[k]


def screen(flt: fl.Flight, P: Params, max_rows: int = fl.MAX_ROWS, length_s: float = fl.EXCERPT_S,
           progress: Callable[[str], None] | None = None) -> Screening:
    """Screen every row of flt (see the module doc) and choose max_rows // length excerpts."""
    say = progress or (lambda s: None)
    n = flt.n
    length = int(round(length_s / fl.ROW_S))
    bounds = _window_bounds(n, length)
    nw = bounds.size - 1
    first = _sub(flt, 0, min(n, max_rows), {})
    fl.heights(first, np.zeros((first.n, 3)))      # the sensors' noise, from the first max_rows rows
    sensor_sigma = first.__dict__["_sensor_sigma"]
    ms = np.full((nw, 4), np.nan)
    rows_ok = np.zeros((nw, 4), np.int64)
    exc = np.zeros((nw, len(EXCITATION)))
    sigmas = []
    for c0 in range(0, nw, WINDOWS_PER_CHUNK):
        c1 = min(c0 + WINDOWS_PER_CHUNK, nw)
        a, b = int(bounds[c0]), int(bounds[c1])
        say(f"screening rows {a}-{b} of {n} (base-model residual, every row)")
        r, sig, e, ok = _chunk(flt, P, a, b, sensor_sigma, 2 * P.R_P)
        sigmas.append(sig)
        for w in range(c0, c1):
            s = slice(int(bounds[w]) - a, int(bounds[w + 1]) - a)
            fin = np.isfinite(r[s])
            rows_ok[w] = fin.sum(axis=0)
            with np.errstate(invalid="ignore"):
                ms[w] = np.where(rows_ok[w] > 0, np.nansum(r[s] ** 2, axis=0) / np.maximum(rows_ok[w], 1), np.nan)
            ew, okw = e[s], ok[s]
            exc[w, 0] = float(ew[:, 0].sum()) * fl.ROW_S
            if okw.any():
                exc[w, 1] = float(np.sqrt(np.mean(ew[okw, 1])))
                exc[w, 2] = float(np.sqrt(np.mean(ew[okw, 2])))
                exc[w, 3] = float(np.std(ew[okw, 3]))
    sigma = np.median(np.array(sigmas), axis=0)     # the flight's noise floor: chunks that agree
    ratio = np.where(rows_ok >= MIN_WINDOW_ROWS, np.sqrt(ms) / sigma, np.nan)   # (nw, 4) base RMS / noise
    # a window's score: its mean square over the flight's median window's, worst channel
    med = np.array([np.nanmedian(ratio[:, c] ** 2) if np.isfinite(ratio[:, c]).any() else np.nan for c in range(4)])
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = ratio ** 2 / med
    score = np.array([np.nanmax(x) if np.isfinite(x).any() else np.nan for x in rel])
    stands = np.nan_to_num(score, nan=0.0) >= CHANGE_FACTOR
    k = max(min(max_rows // length, nw), 1)
    chosen: dict[int, str] = {}
    channel_names = [c.replace("_acc_rad_s2", "").replace("_acc_m_s2", "") for c in fl.CHANNELS]
    if stands.any():
        # the effect lives there: the fit gets only those windows (a cause fitted on a mix of
        # rows with and without it is diluted below significance); the rest of the flight is
        # described by the screening itself
        for w in np.argsort(-np.nan_to_num(score, nan=-1.0), kind="stable")[:k]:
            if stands[w]:
                c = int(np.nanargmax(rel[w]))
                chosen[int(w)] = (f"base residual stands out: {channel_names[c]} {ratio[w, c]:.2f} x noise, "
                                  f"{score[w]:.1f} x the flight's median window in mean square")
    else:
        for w in np.unique(np.round(np.linspace(0, nw - 1, (k + 1) // 2)).astype(np.int64)):
            chosen[int(w)] = "evenly spread (coverage)"
        # the rest: the most excited windows, each quantity against its median window
        norm = exc / np.maximum(np.median(exc, axis=0), EXCITATION_FLOOR)
        tot = np.nan_to_num(norm.sum(axis=1), nan=-1.0)
        for w in np.argsort(-tot, kind="stable"):
            if len(chosen) >= k:
                break
            if int(w) not in chosen:
                j = int(np.argmax(norm[w]))
                chosen[int(w)] = f"highest excitation ({EXCITATION[j]} {exc[w, j]:.3g}, {norm[w, j]:.1f} x the median window)"
    order = sorted(chosen)
    starts = bounds[order]
    why = [chosen[w] for w in order]
    t0 = float(flt.t[0])
    spans = []
    w = 0
    while w < nw:
        if stands[w]:
            v = w
            while v + 1 < nw and stands[v + 1]:
                v += 1
            c = int(np.nanargmax(np.nanmax(rel[w: v + 1], axis=0)))
            spans.append({"start_s": float(flt.t[bounds[w]] - t0), "end_s": float(flt.t[bounds[v + 1] - 1] - t0),
                          "channel": fl.CHANNELS[c], "max_rms_over_sigma": float(np.nanmax(ratio[w: v + 1, c])),
                          "median_rms_over_sigma": float(np.sqrt(med[c]))})
            w = v + 1
        else:
            w += 1
    doc = {
        "rows_in_file": int(n),
        "rows_fitted": int(starts.size * length),
        "fraction_fitted": float(starts.size * length / n),
        "window_s": float(length_s),
        "span_s": float(flt.t[-1] - t0),
        "noise_sigma": [float(x) for x in sigma],
        "excerpts": [{"start_s": float(flt.t[s] - t0), "end_s": float(flt.t[s + length - 1] - t0),
                      "first_line": int(flt.lines[s]), "why": y} for s, y in zip(starts, why)],
        "changes_along_flight": spans,
        "change_rule": (f"a window whose base-residual mean square is at least {CHANGE_FACTOR:g} x the median "
                        f"window's on some channel, among windows with at least {MIN_WINDOW_ROWS} usable rows"),
        "windows": [{"start_s": float(flt.t[bounds[w]] - t0),
                     "rms_over_sigma": {ch: (float(ratio[w, c]) if np.isfinite(ratio[w, c]) else None)
                                        for c, ch in enumerate(fl.CHANNELS)},
                     **{x: float(exc[w, j]) for j, x in enumerate(EXCITATION)}} for w in range(nw)],
    }
    return Screening(starts.astype(np.int64), doc)


def notes(doc: dict) -> list[str]:
    """The identifiability notes of a screened long flight: what was fitted, and where the base
    residual changes along it."""
    head = (f"a long flight ({doc['rows_in_file']} rows): every row screened with the base model, "
            f"{len(doc['excerpts'])} excerpts of {doc['window_s']:g} s diagnosed ({100 * doc['fraction_fitted']:.1f} % "
            "of the rows fitted), ")
    spans = doc["changes_along_flight"]
    if not spans:
        return [head + "half spread evenly and half where the excitation is highest; the base residual is about "
                "the same along the whole flight"]
    out = [head + "all where the base residual stands out: the causes named are those of that stretch"]
    for s in spans:
        out.append(f"the base residual changes along the flight: {s['start_s']:.0f}-{s['end_s']:.0f} s "
                   f"({s['start_s'] / 60:.1f}-{s['end_s'] / 60:.1f} min) {s['channel']} up to "
                   f"{s['max_rms_over_sigma']:.2f} x noise against {s['median_rms_over_sigma']:.2f} in the median "
                   "window: an effect that comes and goes, diagnosed there; elsewhere the base model fits as in the "
                   "median window")
    return out


def markdown(doc: dict, top: int = 12) -> list[str]:
    """The report's long-flight section."""
    L = ["## Long flight: what was screened and what was fitted", "",
         f"{doc['rows_in_file']} rows in the file, every one screened with the base model; "
         f"{doc['rows_fitted']} rows ({100 * doc['fraction_fitted']:.1f} %) fitted, in "
         f"{len(doc['excerpts'])} excerpts of {doc['window_s']:g} s:", "",
         "| excerpt | start (s) | end (s) | first line | why |", "|---|---|---|---|---|"]
    for i, e in enumerate(doc["excerpts"], 1):
        L.append(f"| {i} | {e['start_s']:.1f} | {e['end_s']:.1f} | {e['first_line']} | {e['why']} |")
    L.append("")
    if doc["changes_along_flight"]:
        L += ["**The base residual changes along the flight** (" + doc["change_rule"] + "):", ""]
        L += [f"- {s['start_s']:.0f}-{s['end_s']:.0f} s: {s['channel']} up to {s['max_rms_over_sigma']:.2f} x noise "
              f"(median window {s['median_rms_over_sigma']:.2f})" for s in doc["changes_along_flight"]]
    else:
        L.append("The base residual is about the same along the whole flight (" + doc["change_rule"] + ": none).")
    wins = doc["windows"]

    def worst(w):
        v = [x for x in w["rms_over_sigma"].values() if x is not None]
        return max(v) if v else -1.0

    shown = sorted(sorted(range(len(wins)), key=lambda i: -worst(wins[i]))[:top])
    L += ["", f"Windows with the largest base residual (RMS / noise sigma; {len(shown)} of {len(wins)}; "
          "all in the JSON's long_flight.windows):", "",
          "| start (s) | " + " | ".join(ch.split("_acc")[0] for ch in wins[0]["rms_over_sigma"]) + " |",
          "|---|" + "---|" * len(wins[0]["rms_over_sigma"])]
    for i in shown:
        L.append(f"| {wins[i]['start_s']:.0f} | " + " | ".join("-" if x is None else f"{x:.2f}"
                                                             for x in wins[i]["rms_over_sigma"].values()) + " |")
    return L + [""]
