"""PNG plots of a flight, laid out like the thesis's figs. 10.6-10.9.

For each axis (roll, pitch, yaw, height) one figure with two panels, as the thesis drew them:
the sensor (blue) and the task (red) over time, then the error (task - sensor). Here the truth
is drawn too (thin grey), and the windows the summary measures are shaded (static green,
tracking orange) so a reader sees which stretch each figure comes from. Legends sit to the
right of the panels, off the data. The error panel is scaled to the measured windows; an error
beyond that scale (a step's transient) is marked by a triangle on the panel's edge at the
excursion's peak, and the figure says how far it went. A fifth figure holds what a control
engineer reads off the motors: the collective code and mean rotor speed, then each motor's
code and rotor speed as its deviation from the mean of the four (the few-code differences that
roll, pitch and yaw the vehicle, invisible on a 0..255 scale).

matplotlib's object API (Figure and the Agg canvas, no pyplot state): the builders return the
Figure, so the tests read its data and limits; write_plots saves them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Collection, Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from quadhil.scenario import Scenario
from quadhil.summary import errors, measured_windows, sensor_height_m

AXIS_LABEL = {"roll": "roll [deg]", "pitch": "pitch [deg]", "yaw": "yaw [deg]", "height": "height [m]"}
SHADE = {"static": "#d8f0d8", "tracking": "#fbe3c8"}
MOTOR_NAMES = ("1 front", "2 right", "3 rear", "4 left")
# The panels' right edge: the legends sit beyond it, off the data.
PANEL_RIGHT = 0.78
LEGEND_KW = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0, frameon=False)
HEIGHT_NOTE = (
    "SONAR and IR samples are slant ranges\n"
    "along the body's down axis; the firmware\n"
    "multiplies them by cos(roll) cos(pitch).\n"
    "Below its 10 cm minimum range the Sharp\n"
    "GP2D12 folds back: on the ground it\n"
    "reads ~0.8 m, and the firmware trusts\n"
    "the SONAR there (docs/facts.md)."
)


def _shade(ax, scenario: Scenario | None, axis: str, wins, t_end: float) -> None:
    """The measured windows and the transient segments as full-height bands behind the data:
    one collection per panel (an axvspan each was ~40 artists a figure, a third of its build)."""
    if scenario is None:
        return
    spans = [(w.t0_s, w.t1_s, SHADE[w.kind]) for w in wins if w.axis == axis]
    spans += [(s.t0_s, min(s.t1_s, t_end), "#eeeeee") for s in scenario.segments if s.transient and s.t0_s < t_end]
    if spans:
        _bands(ax, spans)


def _bands(ax, spans: Sequence[tuple[float, float, str]]) -> None:
    from matplotlib.collections import PolyCollection

    bands = PolyCollection([[(a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0)] for a, b, _ in spans],
                           facecolors=[c for _, _, c in spans], edgecolors="none", linewidths=0,
                           transform=ax.get_xaxis_transform(), zorder=0)
    ax.add_collection(bands, autolim=False)
    # the bands widen the time axis as axvspan's did (x only: their height is the panel's)
    ax.update_datalim([(a, 0.0) for a, _, _ in spans] + [(b, 0.0) for _, b, _ in spans], updatey=False)


def unwrap_deg(a: np.ndarray) -> np.ndarray:
    """An angle in degrees made continuous across the +-180 deg wrap; NaN samples stay NaN and
    do not break the continuity of the others."""
    a = np.asarray(a, dtype=np.float64)
    ok = np.isfinite(a)
    out = np.full(a.shape, np.nan)
    if ok.any():
        out[ok] = np.unwrap(a[ok], period=360.0)
    return out


def _yaw_curves(flight: Mapping[str, np.ndarray], task: np.ndarray, err_sensor: np.ndarray,
                err_truth: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Task, sensor and truth yaw on one continuous scale. The IMU and the firmware's task wrap
    at +-180 deg, the simulation's truth does not: drawn as recorded, a turn past 180 deg looks
    like a 360 deg error. The task is unwrapped, and sensor and truth are drawn as task minus
    their (wrapped) error, so the top panel agrees with the error panel below it."""
    task_u = unwrap_deg(task)
    sensor_u = task_u - err_sensor
    truth_u = None if err_truth is None else task_u - err_truth
    return task_u, sensor_u, truth_u


def _error_scale(t: np.ndarray, e: np.ndarray, wins, axis: str) -> float | None:
    """Half-range of the error panel: 1.3 x the largest |error| inside the measured windows."""
    m = np.zeros(t.shape, dtype=bool)
    for w in wins:
        if w.axis == axis:
            m |= (t >= w.t0_s) & (t < w.t1_s)
    finite = e[m & np.isfinite(e)]
    if not finite.size:
        return None
    return max(float(np.max(np.abs(finite))) * 1.3, 1e-3)


def clipped_peaks(t: np.ndarray, e: np.ndarray, lim: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, values) of the peak of each excursion of e beyond +-lim (a run of consecutive
    samples on one side)."""
    side = np.where(e > lim, 1, np.where(e < -lim, -1, 0))
    side[~np.isfinite(e)] = 0
    if not side.any():
        return np.zeros(0), np.zeros(0)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], side, [0]))) != 0)
    ts, vs = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        if side[a] == 0:
            continue
        k = a + int(np.argmax(np.abs(e[a:b])))
        ts.append(t[k])
        vs.append(e[k])
    return np.asarray(ts), np.asarray(vs)


_RENDERERS: dict = {}     # (width, height, dpi) -> the Agg renderer every figure of that size draws with


def _figure(figsize: tuple[float, float]) -> Figure:
    """A Figure on an Agg canvas whose renderer is shared by the figures of its size in this
    process. Matplotlib keeps the size of every text it lays out per renderer (the axes' tick
    labels, legends, titles: a third of a plot's drawing): the four axis plots share their tick
    labels and legend texts, and measure each once. The renderer is cleared at each draw: the
    same pixels as a canvas of its own."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg

    class Canvas(FigureCanvasAgg):
        def get_renderer(self):
            key = (*self.get_width_height(physical=True), self.figure.dpi)
            renderer = _RENDERERS.get(key)
            if renderer is None:
                renderer = _RENDERERS[key] = RendererAgg(*key)
            self.renderer, self._lastKey = renderer, key
            return renderer

    fig = Figure(figsize=figsize)
    Canvas(fig)
    return fig


def axis_frame(axis: str, scenario: Scenario | None) -> Figure:
    """What an axis plot draws before its flight's data: the figure, its two panels, their labels
    and grid, the title, height's note."""
    # fixed margins, not constrained_layout: that draws every figure twice
    fig = _figure((10.5, 6))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    fig.subplots_adjust(left=0.08, right=PANEL_RIGHT, top=0.93, bottom=0.08, hspace=0.12)
    if axis == "height":
        fig.text(PANEL_RIGHT + 0.01, 0.76, HEIGHT_NOTE, fontsize=6.5, va="top")
    a1.set_ylabel(AXIS_LABEL[axis] + (" (unwrapped)" if axis == "yaw" else ""))
    a1.grid(True, lw=0.3)
    a2.set_ylabel(f"{axis} error [{AXIS_LABEL[axis].split('[')[1]}")
    a2.set_xlabel("time [s]")
    a2.grid(True, lw=0.3)
    title = f"{axis}" + (f": {scenario.name}" if scenario is not None else "")
    fig.suptitle(title + "  (shaded: static green, tracking orange, transient grey)", fontsize=10)
    return fig


def axis_figure(flight: Mapping[str, np.ndarray], axis: str, scenario: Scenario | None,
                frame: Figure | None = None) -> Figure:
    """The plot of one axis: its frame (axis_frame, or one made ahead) with the flight drawn in."""
    fig = axis_frame(axis, scenario) if frame is None else frame
    a1, a2 = fig.axes
    t = np.asarray(flight["t_s"])
    errs = errors(flight)
    task = errs["task"][axis]
    e_sensor = errs["sensor"][axis]
    e_truth = errs["truth"].get(axis)
    if axis == "height":
        sensor = sensor_height_m(flight)
        truth = flight.get("z_m")
    elif axis == "yaw":
        task, sensor, truth = _yaw_curves(flight, task, e_sensor, e_truth)
    else:
        sensor = np.asarray(flight[f"{axis}_deg"])
        truth = flight.get(f"{axis}_true_deg")
    wins = measured_windows(flight, scenario) if scenario is not None else []
    t_end = float(t[-1])
    _shade(a1, scenario, axis, wins, t_end)
    _shade(a2, scenario, axis, wins, t_end)
    if axis == "height":
        for col, style, lab in (("height_sonar_m", "^", "SONAR sample (slant)"),
                                ("height_ir_m", "v", "IR sample (slant)")):
            if col in flight:
                m = np.isfinite(flight[col])
                a1.plot(t[m], np.asarray(flight[col])[m], style, ms=2, alpha=0.4, label=lab)
    if truth is not None:
        a1.plot(t, truth, color="0.5", lw=0.8, label=f"{axis} truth")
    a1.plot(t, sensor, color="tab:blue", lw=1.0, label=f"{axis} sensor (blue)")
    a1.plot(t, task, color="tab:red", lw=1.0, label=f"{axis} task (red)")
    a1.legend(**LEGEND_KW)
    a2.plot(t, e_sensor, color="tab:blue", lw=0.8, label="task - sensor")
    if e_truth is not None:
        a2.plot(t, e_truth, color="0.5", lw=0.6, label="task - truth")
    # The error panel is zoomed to the measured windows: a take-off transient would flatten it.
    lim = _error_scale(t, e_sensor, wins, axis) if scenario is not None else None
    if lim is not None:
        a2.set_ylim(-lim, lim)
        pt, pv = clipped_peaks(t, e_sensor, lim)
        if pt.size:
            unit = AXIS_LABEL[axis].split("[")[1].rstrip("]")
            for sign, marker in ((1, "^"), (-1, "v")):
                k = np.sign(pv) == sign
                if k.any():
                    peak = float(pv[k][np.argmax(np.abs(pv[k]))])
                    a2.plot(pt[k], np.full(int(k.sum()), sign * 0.97 * lim), marker, ms=5,
                            color="tab:purple", zorder=5, label=f"off scale, peak {peak:+.3g} {unit}")
    a2.legend(**LEGEND_KW)
    return fig


def _deviation(cols: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(mean of the four, each minus that mean)."""
    stack = np.vstack([np.asarray(c, dtype=np.float64) for c in cols])
    mean = stack.mean(axis=0)
    return mean, stack - mean


def _has_rotor_speeds(columns: Collection[str]) -> bool:
    return all(f"omega_{k}_rad_s" in columns for k in range(1, 5))


MOTOR_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def motors_frame(rotor_speeds: bool = True) -> Figure:
    """What motors.png draws before the flight's data: the figure, its panels (the rotor speeds'
    with rotor_speeds), their labels and grid, the title."""
    ratios = [2.0, 1.0, 1.0, 1.0, 1.0] + ([2.0] if rotor_speeds else [])
    fig = _figure((10.5, 8.5 if rotor_speeds else 7.0))
    axes = fig.subplots(len(ratios), 1, sharex=True, gridspec_kw={"height_ratios": ratios})
    fig.subplots_adjust(left=0.08, right=PANEL_RIGHT, top=0.95, bottom=0.06, hspace=0.10)
    axes[0].set_ylabel("code / rad/s")
    for k in range(4):
        axes[1 + k].set_ylabel(f"code {k + 1}\n- mean", fontsize=8)
    if rotor_speeds:
        axes[5].set_ylabel("rotor speed - mean\n[rad/s]", fontsize=8)
    for ax in axes:
        ax.grid(True, lw=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("motors: the collective, then each motor's deviation from the mean of the four "
                 "(roll 4-2, pitch 3-1, yaw 2+4-1-3)", fontsize=9)
    return fig


def motors_figure(flight: Mapping[str, np.ndarray], frame: Figure | None = None) -> Figure:
    """The collective (mean code, mean rotor speed); each motor's code minus the mean code, one
    panel per motor on one shared scale (on one panel the four hide each other); the rotor
    speeds minus their mean. Drawn into its frame (motors_frame, or one made ahead)."""
    t = np.asarray(flight["t_s"])
    have_w = _has_rotor_speeds(flight)
    fig = motors_frame(have_w) if frame is None else frame
    axes = fig.axes
    mean_code, dev_code = _deviation([flight[f"code_{k}"] for k in range(1, 5)])
    a0 = axes[0]
    # Codes and rad/s share one axis: both run 0..~250 here (hover: code ~196, ~213 rad/s).
    # Lines, not steps: a code holds 10 ms, a tenth of a pixel at this width.
    a0.plot(t, mean_code, lw=0.9, color="k", label="collective: mean code [0..255]")
    if have_w:
        mean_w, dev_w = _deviation([flight[f"omega_{k}_rad_s"] for k in range(1, 5)])
        a0.plot(t, mean_w, lw=0.8, color="tab:olive", label="mean rotor speed [rad/s]")
    a0.set_ylim(-5, 265)
    a0.legend(**LEGEND_KW)
    span = max(float(np.nanmax(np.abs(dev_code))), 1.0) * 1.1
    for k in range(4):
        ax = axes[1 + k]
        ax.plot(t, dev_code[k], lw=0.6, color=MOTOR_COLOURS[k], label=f"motor {MOTOR_NAMES[k]}")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylim(-span, span)
        ax.legend(**LEGEND_KW)
    if have_w:
        a5 = axes[5]
        for k in range(4):
            a5.plot(t, dev_w[k], lw=0.7, color=MOTOR_COLOURS[k], label=f"rotor {MOTOR_NAMES[k]}")
        a5.axhline(0.0, color="k", lw=0.5)
        a5.legend(**LEGEND_KW)
    return fig


def frame_key(name: str, scenario: Scenario | None, columns: Collection[str]) -> tuple:
    """What the frame of plot `name` depends on: a frame made ahead for one key serves a flight
    of the same key (the plots' pictures are the same either way)."""
    if name == "motors":
        return (name, _has_rotor_speeds(columns))
    return (name, scenario.name if scenario is not None else None)


def plot_frame(name: str, scenario: Scenario | None, columns: Collection[str]) -> Figure:
    """The frame of plot `name` for a flight with these columns (axis_frame, motors_frame)."""
    return motors_frame(_has_rotor_speeds(columns)) if name == "motors" else axis_frame(name, scenario)


def ready_ticks(fig: Figure, n: int = 9) -> None:
    """Make n major ticks on every axis of fig now (matplotlib makes a tick, three lines and two
    texts, when a draw first needs it; one more than the draw needs is never drawn): a plot
    worker does it while the flight runs. 9: the plots' time axes take 9, their value axes 5-9."""
    for ax in fig.axes:
        ax.xaxis.get_major_ticks(n)
        ax.yaxis.get_major_ticks(n)


def plot_figure(flight: Mapping[str, np.ndarray], scenario: Scenario | None, name: str,
                frame: Figure | None = None) -> Figure:
    """The figure `name`, one of quadhil.plot_workers.PLOT_NAMES, drawn into `frame` when given
    (plot_frame of the same frame_key)."""
    return motors_figure(flight, frame) if name == "motors" else axis_figure(flight, name, scenario, frame)


PNG_DPI = 100


def save_png(fig: Figure, path: str | Path | None = None) -> bytes:
    """fig drawn on its Agg canvas and written (to path, and returned) as fig.savefig(path,
    dpi=PNG_DPI) writes it: the same pixels and the same metadata (8-bit RGBA, matplotlib's
    Software text, the dpi as pHYs), encoded here as zlib level 1 of the unfiltered rows, ~11 ms
    for motors.png against Pillow's ~29 ms at the same level (level 6: 46 ms; the files ~160 kB
    either way)."""
    import struct
    import zlib

    import matplotlib

    fig.set_dpi(PNG_DPI)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    h, w, _ = rgba.shape
    rows = np.zeros((h, 1 + 4 * w), dtype=np.uint8)       # each row: filter type 0 (none), its pixels
    rows[:, 1:] = rgba.reshape(h, 4 * w)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ppm = int(PNG_DPI / 0.0254 + 0.5)                     # pixels per metre, as Pillow writes a dpi
    png = b"".join((
        b"\x89PNG\r\n\x1a\n",
        chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)),
        chunk(b"tEXt", b"Software\0" + f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/".encode()),
        chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1)),
        chunk(b"IDAT", zlib.compress(rows.tobytes(), 1)),
        chunk(b"IEND", b""),
    ))
    if path is not None:
        with open(path, "wb") as fh:
            fh.write(png)
    return png


def warm_up() -> None:
    """Draw and encode a small throwaway figure with what the plots use (two shared-x panels,
    lines, markers, a shaded band, legends, grid, labels, a title): the fonts, the text-metric
    caches and the PNG encoder are loaded before the flight's columns arrive. The plot worker
    does it while the flight runs, on the core the flight leaves free; the first plot then costs
    what the others do."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(3, 2))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    fig.subplots_adjust(left=0.08, right=PANEL_RIGHT, top=0.93, bottom=0.08, hspace=0.12)
    t = np.linspace(0.0, 1.0, 50)
    a1.plot(t, t, lw=1.0, label="line [deg]")
    a1.plot(t, t, "^", ms=2, label="sample (slant)")
    a2.plot(t, -t, lw=0.8, label="task - sensor")
    _bands(a1, [(0.2, 0.4, SHADE["static"])])
    for ax in (a1, a2):
        ax.set_ylabel("roll error [deg] 0123456789")
        ax.legend(**LEGEND_KW)
        ax.grid(True, lw=0.3)
    a2.set_xlabel("time [s]")
    fig.text(PANEL_RIGHT + 0.01, 0.76, "SONAR 0.8 m", fontsize=6.5, va="top")
    fig.suptitle("warm-up: static green, tracking orange", fontsize=10)
    FigureCanvasAgg(fig)
    save_png(fig)


def write_plot(flight: Mapping[str, np.ndarray], scenario: Scenario | None, name: str, out_dir: str | Path,
               frame: Figure | None = None) -> Path:
    path = Path(out_dir) / f"{name}.png"
    save_png(plot_figure(flight, scenario, name, frame), path)
    return path


def write_plots(flight: Mapping[str, np.ndarray], scenario: Scenario | None, out_dir: str | Path,
                names: Sequence[str]) -> list[Path]:
    """<name>.png into out_dir for each of names (quadhil.plot_workers.PLOT_NAMES); the paths."""
    return [write_plot(flight, scenario, name, out_dir) for name in names]
