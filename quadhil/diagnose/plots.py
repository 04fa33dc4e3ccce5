"""PNG plots of a diagnosis (matplotlib, Agg): the residuals a control engineer looks at.

Flight: held-out residuals over time (base and extended model); the base residual against the
regimes that tell the causes apart (height, total thrust, body rates, codes); time lags (the
imu_delay profile, input-residual cross-correlation); whiteness (autocorrelation); the ranking.
Bench: residuals against voltage and speed, the ranking.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadhil.diagnose import whiteness  # noqa: E402
from quadhil.diagnose.report import UNITS  # noqa: E402


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return str(path)


def _ranking(result: dict, path: Path) -> str:
    r = result["ranking"]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    names = [c.cause for c in r]
    gains = [max(c.gain, 0) for c in r]
    colors = ["tab:green" if c.cause == result["cause"] else ("tab:blue" if c.significant else "tab:gray") for c in r]
    ax.barh(names[::-1], gains[::-1], color=colors[::-1])
    from quadhil.diagnose.scoring import GAIN_MIN
    ax.axvline(GAIN_MIN, color="k", ls="--", lw=0.8, label=f"gain threshold {GAIN_MIN}")
    ax.set_xlabel("held-out gain = 1 - E_ext / E_base")
    ax.set_title(f"candidates (named: {result['cause']})")
    ax.legend(loc="lower right", fontsize=7)
    return _save(fig, path)


def flight_plots(result: dict, out: Path) -> list[str]:
    prep = result["prep"]
    t = result["t"]
    held = result["heldout"]
    chans = result["channels"]
    used = result["channels_used"]
    base, ext = held["none"], held[result["cause"]]
    files = []
    # 1. residuals over time
    fig, axs = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    for i, ax in enumerate(axs):
        ax.plot(t, base[:, i], lw=0.5, color="tab:red", label="base model")
        if result["cause"] != "none":
            ax.plot(t, ext[:, i], lw=0.5, color="tab:blue", label=f"with {result['cause']}")
        ax.axhspan(-result["sigma"][i], result["sigma"][i], color="0.85", label="noise floor +-1 sigma")
        ax.set_ylabel(f"{chans[i]}\n[{UNITS[chans[i]]}]", fontsize=7)
        if not used[i]:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center")
    axs[0].legend(fontsize=7, ncol=3, loc="upper right")
    axs[0].set_title("held-out acceleration residual (measured - model) over time")
    axs[-1].set_xlabel("t [s]")
    files.append(_save(fig, out / "residuals_time.png"))
    # 2. against the regimes
    m = prep.meas0
    W = prep.rotor_speeds
    from plant.params import load_params
    P = result.get("params") or load_params()
    u1 = P.b * np.sum(W**2, axis=1)
    codes = result["codes"]
    panels = [
        (m.z, 3, "height z [m]"), (u1, 3, "total thrust b sum(w^2) [N]"),
        (m.body[:, 0], 0, "body rate p [rad/s]"), (m.body[:, 1], 1, "body rate q [rad/s]"),
        (m.body[:, 2], 2, "body rate r [rad/s]"), (codes.mean(axis=1), 3, "collective code"),
        (codes[:, 3] - codes[:, 1], 0, "code_4 - code_2 (roll)"), (codes[:, 2] - codes[:, 0], 1, "code_3 - code_1 (pitch)"),
        (-codes[:, 0] + codes[:, 1] - codes[:, 2] + codes[:, 3], 2, "yaw code difference"),
    ]
    fig, axs = plt.subplots(3, 3, figsize=(11, 8))
    for ax, (x, ch, label) in zip(axs.flat, panels):
        ok = np.isfinite(x) & np.isfinite(base[:, ch])
        ax.plot(x[ok], base[ok, ch], ".", ms=1, color="tab:red", alpha=0.4, label="base")
        if result["cause"] != "none":
            ax.plot(x[ok], ext[ok, ch], ".", ms=1, color="tab:blue", alpha=0.4, label="extended")
        ax.set_xlabel(label, fontsize=8)
        ax.set_ylabel(f"{chans[ch]}", fontsize=7)
    axs[0, 0].legend(fontsize=7, markerscale=8)
    fig.suptitle("base-model residual against the regimes that separate the causes")
    files.append(_save(fig, out / "residuals_regimes.png"))
    # 3. lags: the imu_delay profile and input cross-correlation
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.5))
    from quadhil.diagnose import candidates as cd
    L = [float(np.nansum(((r[:, used] / result["sigma"][used]) ** 2))) for r in prep.residuals["imu_delay"]]
    axs[0].plot(cd.GRID["imu_delay"] * 10, np.array(L) / L[0], "o-")
    axs[0].set_xlabel("assumed IMU delay [ms]")
    axs[0].set_ylabel("loss / loss at 0 delay")
    axs[0].set_title("time-lag profile (imu_delay lanes)")
    from quadhil.diagnose import flight as fl
    step = 2 * fl.LAG_ANGLE + 1
    for i, name, u in ((0, "roll vs roll code diff", codes[:, 3] - codes[:, 1]),
                       (1, "pitch vs pitch code diff", codes[:, 2] - codes[:, 0]),
                       (3, "vertical vs collective", codes.mean(axis=1))):
        cc = whiteness.cross_correlation(base[:, i], u, step if i < 3 else 2 * fl.LAG_HEIGHT + 1)
        lags = np.arange(-5, 6) * (step if i < 3 else 2 * fl.LAG_HEIGHT + 1) * 10
        axs[1].plot(lags, [np.nan if c is None else c for c in cc["curve"]], "o-", ms=3, label=name)
    axs[1].axhline(0, color="k", lw=0.5)
    axs[1].set_xlabel("lag [ms] (input leads residual when > 0)")
    axs[1].set_ylabel("correlation")
    axs[1].set_title("input-residual cross-correlation (base model)")
    axs[1].legend(fontsize=7)
    files.append(_save(fig, out / "lags_crosscorr.png"))
    # 4. whiteness
    fig, axs = plt.subplots(1, 4, figsize=(12, 3))
    for i, ax in enumerate(axs):
        stp = 2 * (fl.LAG_ANGLE if i < 3 else fl.LAG_HEIGHT) + 1
        for r, lab, col in ((base, "base", "tab:red"), (ext, "extended", "tab:blue")):
            rho, n = whiteness.autocorr(r[:, i], stp)
            ax.plot(np.arange(1, rho.size + 1), rho, "o-", ms=3, color=col, label=lab)
            if n:
                ax.axhspan(-2.58 / np.sqrt(n), 2.58 / np.sqrt(n), color="0.9")
        ax.set_title(chans[i], fontsize=8)
        ax.set_xlabel(f"lag [x {stp * 10} ms]", fontsize=7)
    axs[0].legend(fontsize=7)
    fig.suptitle("residual autocorrelation (decimated by the filter span; band = 1 % white-noise bound)")
    files.append(_save(fig, out / "whiteness.png"))
    files.append(_ranking(result, out / "ranking.png"))
    return files


def bench_plots(result: dict, out: Path) -> list[str]:
    held = result["heldout"]
    chans = result["channels"]
    v = result["volts"]
    base, ext = held["none"], held[result["cause"]]
    files = []
    fig, axs = plt.subplots(len(chans), 2, figsize=(10, 2.6 * len(chans)), squeeze=False)
    for i, ch in enumerate(chans):
        for j, (x, lab) in enumerate(((v, "motor voltage vdd * duty [V]"), (result["speed"], "propeller speed [rad/s]"))):
            ax = axs[i, j]
            ax.plot(x, base[:, i], "o", ms=3, color="tab:red", label="base")
            if result["cause"] != "none":
                ax.plot(x, ext[:, i], "o", ms=3, color="tab:blue", label=f"with {result['cause']}")
            ax.axhspan(-result["sigma"][i], result["sigma"][i], color="0.9")
            ax.set_xlabel(lab, fontsize=8)
            ax.set_ylabel(f"{ch} residual [{UNITS[ch]}]", fontsize=7)
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("held-out residual (measured - model) of the bench table")
    files.append(_save(fig, out / "bench_residuals.png"))
    files.append(_ranking(result, out / "ranking.png"))
    return files
