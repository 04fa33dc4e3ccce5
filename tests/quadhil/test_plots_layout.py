"""The run's PNG plots, read on the figure objects: what each panel holds and where the legends sit."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from quadhil.plots import axis_figure, clipped_peaks, motors_figure, unwrap_deg
from quadhil.scenario import load_scenario
from quadhil.summary import measured_windows, wrap_deg
from tests.quadhil.test_summary_figures import synthetic_flight


def _legends_off_the_data(fig):
    """Every legend's box lies to the right of every data panel (no overlap with any axes)."""
    r = FigureCanvasAgg(fig).get_renderer()
    fig.draw(r)
    panels = [ax.get_window_extent(r) for ax in fig.axes]
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert legends
    for leg in legends:
        box = leg.get_window_extent(r)
        for p in panels:
            assert box.x0 >= p.x1 - 1e-6 or not box.overlaps(p), (box, p)


def _flight(name, **kw):
    sc = load_scenario(name)
    return sc, synthetic_flight(sc, **kw)


def test_motors_figure_shows_each_motor_as_its_deviation_from_the_mean_on_its_own_panel():
    sc, f = _flight("steps")
    n = f["t_s"].size
    # a roll command: motor 4 (left) 6 codes above motor 2 (right); a yaw trim of 2 codes on 1 and 3
    f["code_1"] = np.full(n, 198.0)
    f["code_2"] = np.full(n, 193.0)
    f["code_3"] = np.full(n, 198.0)
    f["code_4"] = np.full(n, 199.0)
    fig = motors_figure(f)
    mean = (198 + 193 + 198 + 199) / 4
    panels = [ax for ax in fig.axes if ax.get_ylabel().startswith("code ") and "mean" in ax.get_ylabel()]
    assert [ax.get_ylabel().split()[1] for ax in panels] == ["1", "2", "3", "4"]
    for k, ax in enumerate(panels, start=1):
        y = ax.get_lines()[0].get_ydata()
        assert np.allclose(y, f[f"code_{k}"] - mean)
        lo, hi = ax.get_ylim()
        assert hi - lo < 20          # a few-code scale, not 0..255
        assert lo < float(np.min(y)) and float(np.max(y)) < hi
    assert len({ax.get_ylim() for ax in panels}) == 1   # one shared scale: the panels compare
    top = fig.axes[0]
    assert np.allclose(top.get_lines()[0].get_ydata(), mean)
    _legends_off_the_data(fig)


def test_yaw_plot_is_continuous_through_a_full_turn_and_agrees_with_its_error_panel():
    sc, f = _flight("yaw-tracking", noise_deg=0.2)
    # the truth unwrapped past +360 deg while the IMU and task wrap at +-180, as the emulation records them
    f["yaw_true_deg"] = np.cumsum(f["ref_yaw_rate_dps"] * 0.01) + 0.3
    assert np.max(f["yaw_true_deg"]) > 180
    fig = axis_figure(f, "yaw", sc)
    top = fig.axes[0]
    lines = {ln.get_label(): np.asarray(ln.get_ydata(), dtype=float) for ln in top.get_lines()}
    task, sensor, truth = lines["yaw task (red)"], lines["yaw sensor (blue)"], lines["yaw truth"]
    for y in (task, sensor, truth):
        assert np.nanmax(np.abs(np.diff(y))) < 5.0      # no 360 deg jump
    assert np.nanmax(np.abs(truth - task)) < 1.0          # the truth is 0.3 deg off the task, not 360
    assert np.nanmax(task) > 180
    assert "unwrapped" in top.get_ylabel()


def test_unwrap_keeps_nan_rows_without_breaking_the_turn():
    a = wrap_deg(np.arange(0, 400, 10.0))
    a[5] = np.nan
    u = unwrap_deg(a)
    assert np.isnan(u[5])
    assert np.allclose(np.delete(u, 5), np.delete(np.arange(0, 400, 10.0), 5))


def test_height_plot_keeps_its_legend_off_the_samples_and_explains_slant_and_fold_back():
    sc, f = _flight("takeoff-landing")
    fig = axis_figure(f, "height", sc)
    _legends_off_the_data(fig)
    notes = " ".join(t.get_text() for t in fig.texts)
    assert "slant" in notes and "folds back" in notes and "10 cm" in notes


def test_error_panel_marks_the_transients_it_clips():
    sc, f = _flight("steps", noise_deg=0.1)
    wins = [w for w in measured_windows(f, sc) if w.axis == "roll"]
    t_spike = next(t for t in np.arange(1.0, sc.duration_s, 0.1)
                   if all(not (w.t0_s - 0.3 <= t < w.t1_s + 0.3) for w in wins))
    i = int(np.searchsorted(f["t_s"], t_spike))  # a 6 deg spike outside every measured window
    f["roll_deg"][i:i + 20] -= 6.0
    fig = axis_figure(f, "roll", sc)
    err = fig.axes[1]
    lo, hi = err.get_ylim()
    assert hi < 6.0                                          # the spike is off the scale ...
    marks = [ln for ln in err.get_lines() if ln.get_label().startswith("off scale")]
    assert len(marks) == 1                                   # ... and marked, at its peak's time
    assert marks[0].get_xdata()[0] == pytest.approx(f["t_s"][i], abs=0.2)
    assert np.all(marks[0].get_ydata() > 0.9 * hi)
    assert "+6" in marks[0].get_label()


def test_clipped_peaks_finds_one_peak_per_excursion():
    t = np.arange(10.0)
    e = np.array([0, 2, 3, 0, 0, -4, -5, -1, 0, 9.0])
    pt, pv = clipped_peaks(t, e, 1.5)
    assert list(pt) == [2.0, 6.0, 9.0]
    assert list(pv) == [3.0, -5.0, 9.0]


@pytest.mark.parametrize("frames_for", ["the flight", "another flight", None])
def test_plots_drawn_in_the_workers_are_the_plots_drawn_inline(tmp_path, frames_for):
    """The workers draw into frames made while the flight runs (for the columns they were told
    of: a flight without rotor speeds has its motors frame made afresh), or without: the same
    pixels as the plots drawn at once in this process."""
    from PIL import Image

    from quadhil.plot_workers import PLOT_NAMES, PlotWorkers
    from quadhil.plots import write_plots

    sc, f = _flight("takeoff-landing", noise_deg=0.1)
    columns = list(f)
    if frames_for == "another flight":
        f = {k: v for k, v in f.items() if not k.startswith("omega_")}
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    w = PlotWorkers(workers=2, scenario=sc, columns=columns if frames_for else ())
    try:
        w.submit(f, sc, tmp_path / "a")
        paths = w.wait()
    finally:
        w.close()
    assert [p.name for p in paths] == [f"{n}.png" for n in PLOT_NAMES]
    write_plots(f, sc, tmp_path / "b", PLOT_NAMES)
    for name in PLOT_NAMES:
        a = np.asarray(Image.open(tmp_path / "a" / f"{name}.png"))
        b = np.asarray(Image.open(tmp_path / "b" / f"{name}.png"))
        assert a.shape == b.shape and np.array_equal(a, b), name


def test_workers_told_of_a_flight_that_never_comes_exit_cleanly():
    from quadhil.plot_workers import PlotWorkers

    sc, f = _flight("hover")
    w = PlotWorkers(workers=2, scenario=sc, columns=list(f))
    proc = w.proc
    w.close()
    assert proc is None or proc.exitcode == 0


@pytest.mark.parametrize("name", ["yaw", "motors"])
def test_a_plot_file_holds_what_savefig_writes_pixel_for_pixel_with_its_metadata(tmp_path, name):
    """write_plot encodes the PNG itself (quadhil.plots.save_png): the pixels, the mode and the
    metadata (matplotlib's Software text, the dpi) of fig.savefig(path, dpi=100)."""
    from PIL import Image

    from quadhil.plots import PNG_DPI, plot_figure, write_plot

    sc, f = _flight("yaw-tracking" if name == "yaw" else "steps", noise_deg=0.1)
    mine = Image.open(write_plot(f, sc, name, tmp_path))
    plot_figure(f, sc, name).savefig(tmp_path / "savefig.png", dpi=PNG_DPI)
    theirs = Image.open(tmp_path / "savefig.png")
    assert mine.mode == theirs.mode == "RGBA" and mine.info == theirs.info
    assert np.array_equal(np.asarray(mine), np.asarray(theirs))


def test_a_drawer_that_fails_is_said_by_wait(tmp_path):
    from quadhil.plot_workers import SHARES, PlotWorkers

    sc, f = _flight("hover")
    assert "pitch" in SHARES[1] and "pitch" not in SHARES[0]
    (tmp_path / "pitch.png").mkdir()                  # the second drawer cannot write its first plot
    w = PlotWorkers(workers=2)
    try:
        if w.proc is None:
            pytest.skip("no second core or no fork: the plots are drawn inline")
        w.submit(f, sc, tmp_path)
        with pytest.raises(RuntimeError, match="the second plot drawer failed"):
            w.wait()
    finally:
        w.close()
    assert (tmp_path / "motors.png").is_file() and (tmp_path / "roll.png").is_file()
