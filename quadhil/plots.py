"""PNG plots of a flight, laid out like the thesis's figs. 10.6-10.9.

For each axis (roll, pitch, yaw, height) one figure with two panels, as the thesis drew them:
the sensor (blue) and the task (red) over time, then the error (task - sensor). Here the truth
is drawn too (thin grey), and the windows the summary measures are shaded (static green,
tracking orange) so a reader sees which stretch each figure comes from. A fifth figure holds
the motor codes and the rotor speeds. matplotlib with the Agg backend: no display needed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadhil.scenario import Scenario  # noqa: E402
from quadhil.summary import errors, measured_windows, sensor_height_m  # noqa: E402

AXIS_LABEL = {"roll": "roll [deg]", "pitch": "pitch [deg]", "yaw": "yaw [deg]", "height": "height [m]"}
SHADE = {"static": "#d8f0d8", "tracking": "#fbe3c8"}
MOTOR_NAMES = ("1 front", "2 right", "3 rear", "4 left")


def _shade(ax, scenario: Scenario | None, axis: str, wins, t_end: float) -> None:
    if scenario is None:
        return
    for w in wins:
        if w.axis == axis:
            ax.axvspan(w.t0_s, w.t1_s, color=SHADE[w.kind], lw=0, zorder=0)
    for s in scenario.segments:
        if s.transient and s.t0_s < t_end:
            ax.axvspan(s.t0_s, min(s.t1_s, t_end), color="#eeeeee", lw=0, zorder=0)


def axis_figure(flight: Mapping[str, np.ndarray], axis: str, scenario: Scenario | None, path: Path) -> Path:
    t = np.asarray(flight["t_s"])
    errs = errors(flight)
    task = errs["task"][axis]
    if axis == "height":
        sensor = sensor_height_m(flight)
        truth = flight.get("z_m")
    else:
        sensor = np.asarray(flight[f"{axis}_deg"])
        truth = flight.get(f"{axis}_true_deg")
    # fixed margins, not constrained_layout: that draws every figure twice (measured ~30 % slower)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    fig.subplots_adjust(left=0.09, right=0.98, top=0.93, bottom=0.08, hspace=0.12)
    wins = measured_windows(flight, scenario) if scenario is not None else []
    t_end = float(t[-1])
    _shade(a1, scenario, axis, wins, t_end)
    _shade(a2, scenario, axis, wins, t_end)
    if axis == "height":
        for col, style, lab in (("height_sonar_m", "^", "SONAR sample (slant)"), ("height_ir_m", "v", "IR sample (slant)")):
            if col in flight:
                m = np.isfinite(flight[col])
                a1.plot(t[m], np.asarray(flight[col])[m], style, ms=2, alpha=0.4, label=lab)
    if truth is not None:
        a1.plot(t, truth, color="0.5", lw=0.8, label=f"{axis} truth")
    a1.plot(t, sensor, color="tab:blue", lw=1.0, label=f"{axis} sensor (blue)")
    a1.plot(t, task, color="tab:red", lw=1.0, label=f"{axis} task (red)")
    a1.set_ylabel(AXIS_LABEL[axis])
    a1.legend(loc="upper right", fontsize=8)
    a1.grid(True, lw=0.3)
    a2.plot(t, errs["sensor"][axis], color="tab:blue", lw=0.8, label="task - sensor")
    if axis in errs["truth"]:
        a2.plot(t, errs["truth"][axis], color="0.5", lw=0.6, label="task - truth")
    a2.set_ylabel(f"{axis} error [{AXIS_LABEL[axis].split('[')[1]}")
    a2.set_xlabel("time [s]")
    a2.legend(loc="upper right", fontsize=8)
    a2.grid(True, lw=0.3)
    # The error panel is zoomed to the measured windows: a take-off transient would flatten it.
    e = errs["sensor"][axis]
    if scenario is not None:
        m = np.zeros(t.shape, dtype=bool)
        for w in wins:
            if w.axis == axis:
                m |= (t >= w.t0_s) & (t < w.t1_s)
        finite = e[m & np.isfinite(e)]
        if finite.size:
            lim = max(float(np.max(np.abs(finite))) * 1.3, 1e-3)
            a2.set_ylim(-lim, lim)
    title = f"{axis}" + (f": {scenario.name}" if scenario is not None else "")
    fig.suptitle(title + "  (shaded: static green, tracking orange, transient grey)", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def motors_figure(flight: Mapping[str, np.ndarray], path: Path) -> Path:
    t = np.asarray(flight["t_s"])
    have_w = all(f"omega_{k}_rad_s" in flight for k in range(1, 5))
    fig, axes = plt.subplots(2 if have_w else 1, 1, sharex=True, figsize=(9, 6 if have_w else 3.5), squeeze=False)
    fig.subplots_adjust(left=0.09, right=0.98, top=0.97, bottom=0.09, hspace=0.12)
    a1 = axes[0][0]
    for k in range(1, 5):
        a1.step(t, flight[f"code_{k}"], where="post", lw=0.8, label=f"motor {MOTOR_NAMES[k - 1]}")
    a1.set_ylabel("PWM code [0..255]")
    a1.legend(loc="upper right", fontsize=8, ncol=4)
    a1.grid(True, lw=0.3)
    if have_w:
        a2 = axes[1][0]
        for k in range(1, 5):
            a2.plot(t, flight[f"omega_{k}_rad_s"], lw=0.8, label=f"rotor {MOTOR_NAMES[k - 1]}")
        a2.set_ylabel("propeller speed [rad/s]")
        a2.legend(loc="upper right", fontsize=8, ncol=4)
        a2.grid(True, lw=0.3)
    axes[-1][0].set_xlabel("time [s]")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_plots(flight: Mapping[str, np.ndarray], scenario: Scenario | None, out_dir: str | Path) -> list[Path]:
    """roll.png, pitch.png, yaw.png, height.png, motors.png into out_dir; returns the paths."""
    out_dir = Path(out_dir)
    paths = [axis_figure(flight, axis, scenario, out_dir / f"{axis}.png") for axis in ("roll", "pitch", "yaw", "height")]
    paths.append(motors_figure(flight, out_dir / "motors.png"))
    return paths
