"""quadhil view: the cross frame is placed with the thesis's axes and signs; files are written."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from quadhil.cli import main
from quadhil.scenario import load_scenario
from quadbase.tables import write_table
from quadhil.view import ARM_M, rotation, rotor_centres
from tests.quadhil.test_summary_figures import synthetic_flight


def test_level_frame_puts_motor_1_in_front_and_4_on_the_left():
    c = rotor_centres((1.0, 2.0, 0.5), 0.0, 0.0, 0.0)
    assert c[0] == pytest.approx([1.0 + ARM_M, 2.0, 0.5])   # 1 front (+x)
    assert c[1] == pytest.approx([1.0, 2.0 - ARM_M, 0.5])   # 2 right (-y)
    assert c[2] == pytest.approx([1.0 - ARM_M, 2.0, 0.5])   # 3 rear
    assert c[3] == pytest.approx([1.0, 2.0 + ARM_M, 0.5])   # 4 left (+y)


def test_positive_roll_lifts_the_left_rotor_and_positive_pitch_lowers_the_front():
    # U2 = l b (w4^2 - w2^2) > 0 rolls positive: the left rotor (4) rises (thesis eq. 3.21)
    c = rotor_centres((0, 0, 0), math.radians(10), 0.0, 0.0)
    assert c[3][2] > 0 > c[1][2]
    # U3 = l b (w3^2 - w1^2) > 0 pitches positive: the rear rises, the front (1) drops
    c = rotor_centres((0, 0, 0), 0.0, math.radians(10), 0.0)
    assert c[0][2] < 0 < c[2][2]
    # yaw +90 deg (about z up) turns the nose to the left (+y)
    c = rotor_centres((0, 0, 0), 0.0, 0.0, math.radians(90))
    assert c[0] == pytest.approx([0.0, ARM_M, 0.0], abs=1e-12)


def test_rotation_is_zyx_and_orthonormal():
    R = rotation(0.3, -0.2, 1.1)
    assert R @ R.T == pytest.approx(np.eye(3), abs=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    def Rx(a): return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    def Ry(a): return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    def Rz(a): return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    assert R == pytest.approx(Rz(1.1) @ Ry(-0.2) @ Rx(0.3), abs=1e-12)


def _flight_dir(tmp_path, seconds=2.0):
    sc = load_scenario("takeoff-landing")
    f = synthetic_flight(sc)
    keep = f["t_s"] < seconds
    f = {k: v[keep] for k, v in f.items()}
    f["x_m"] = np.linspace(0, 0.4, keep.sum())
    write_table(tmp_path / "flight.csv", f)
    return tmp_path


def test_view_writes_an_animated_gif_and_a_still(tmp_path, capsys):
    d = _flight_dir(tmp_path)
    assert main(["view", str(d), "--fps", "5", "--speed", "1"]) == 0
    gif = Image.open(d / "view.gif")
    assert gif.n_frames == 10                      # 2 s at 5 frames per second
    still = Image.open(d / "view.png")
    assert still.size[0] > 300
    px = np.asarray(still.convert("RGB")).reshape(-1, 3).astype(int)
    red = np.sum((px[:, 0] > 200) & (px[:, 1] < 60) & (px[:, 2] < 60))
    blue = np.sum((px[:, 2] > 200) & (px[:, 0] < 60) & (px[:, 1] < 60))
    assert red > 20 and blue > 3 * 20             # one red front circle, three blue ones
    out = capsys.readouterr().out
    assert "view.gif" in out and "view.png" in out


def test_view_of_a_missing_or_bad_flight_is_a_one_line_error(tmp_path, capsys):
    assert main(["view", str(tmp_path)]) == 2
    assert "no flight.csv" in capsys.readouterr().err
    (tmp_path / "flight.csv").write_text("t_s,roll_deg\n0,1\n")
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing required column" in err[0]


def test_a_long_drift_is_followed_and_the_still_shows_the_whole_path(tmp_path):
    d = _flight_dir(tmp_path)
    from quadbase.tables import read_flight_csv

    tab = read_flight_csv(d / "flight.csv")
    cols = {k: tab[k] for k in tab}
    cols["x_m"] = np.linspace(0.0, 25.0, tab.n)           # an attitude-only flight drifting away
    write_table(d / "flight.csv", cols)
    assert main(["view", str(d), "--still-only"]) == 0
    still = Image.open(d / "view.png")
    assert still.size[0] > 1000                               # two panels: close-up and whole path
    from quadhil.view import FOLLOW_SPAN_M, _Scene, load_track
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure()
    scene = _Scene(fig.add_subplot(projection="3d"), load_track(d / "flight.csv"))
    assert scene.follow
    scene.draw(tab.n - 1)
    lo, hi = scene.ax.get_xlim()
    assert lo < 25.0 < hi and hi - lo == pytest.approx(2 * FOLLOW_SPAN_M)
    plt.close(fig)


def _drifting_track(tmp_path):
    from quadhil.view import load_track

    d = _flight_dir(tmp_path, seconds=3.0)
    from quadbase.tables import read_flight_csv

    tab = read_flight_csv(d / "flight.csv")
    cols = {k: tab[k] for k in tab}
    cols["x_m"] = np.linspace(0.0, 40.0, tab.n)          # 40 m forward, 5 m sideways: a drift
    cols["y_m"] = np.linspace(0.0, 5.0, tab.n)
    write_table(d / "flight.csv", cols)
    return load_track(d / "flight.csv")


def test_the_whole_path_panel_draws_x_and_y_on_one_scale_and_says_the_drift(tmp_path):
    from quadhil.view import still_figure

    fig = still_figure(_drifting_track(tmp_path))
    close_up, whole = fig.axes
    for ax in (close_up, whole):
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert x1 - x0 == pytest.approx(y1 - y0)            # equal spans ...
        bx, by, _ = ax.get_box_aspect()
        assert bx == pytest.approx(by)                       # ... on equal box sides
    (x0, x1), (y0, y1) = whole.get_xlim(), whole.get_ylim()
    assert x0 <= 0.0 and x1 >= 40.0 and y0 <= 0.0 and y1 >= 5.0
    assert "40 m of drift" in whole.get_title()
    assert any("no position sensor" in t.get_text() for t in fig.texts)


def test_gif_frames_drawn_in_worker_processes_are_the_frames_matplotlib_draws(tmp_path):
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401  (the canvas savefig uses)
    from matplotlib.figure import Figure

    from quadhil.view import DPI, FIGSIZE_IN, _Scene, frame_rows, write_gif

    track = _drifting_track(tmp_path)
    serial, parallel = tmp_path / "a.gif", tmp_path / "b.gif"
    n1 = write_gif(track, serial, fps=10, speed=1, max_frames=600, workers=1)
    n2 = write_gif(track, parallel, fps=10, speed=1, max_frames=600, workers=2)
    assert n1 == n2 == len(frame_rows(track["t"], 10, 1, 600)) == 30
    assert serial.read_bytes() == parallel.read_bytes()
    # frame 7 as matplotlib's PillowWriter grabs it (savefig to raw RGBA, then RGB), on a fresh
    # figure, against the GIF's frame 7: the GIF's one palette is as close to the drawn frame as
    # the frame's own adaptive palette (PillowWriter's) would be
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
    scene = _Scene(fig.add_subplot(projection="3d"), track)
    scene.draw(int(frame_rows(track["t"], 10, 1, 600)[7]))
    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=DPI)
    w, h = int(FIGSIZE_IN[0] * DPI), int(FIGSIZE_IN[1] * DPI)
    ref = Image.frombuffer("RGBA", (w, h), buf.getbuffer(), "raw", "RGBA", 0, 1).convert("RGB")
    gif = Image.open(parallel)
    gif.seek(7)
    drawn = np.asarray(ref, dtype=int)
    got = np.asarray(gif.convert("RGB"), dtype=int)
    own = np.asarray(ref.convert("P", palette=Image.Palette.ADAPTIVE).convert("RGB"), dtype=int)
    assert got.shape == drawn.shape
    assert np.mean(np.abs(got - drawn)) <= 1.5 * np.mean(np.abs(own - drawn)) + 0.05
    assert np.mean(np.any(np.abs(got - drawn) > 24, axis=2)) < 0.002   # no pixel visibly off


@pytest.mark.parametrize("drift", [False, True])
def test_every_frame_is_the_picture_matplotlibs_own_canvas_draws(tmp_path, drift):
    # the frame drawer's canvas (glyphs kept from frame to frame) against a stock Agg canvas
    # drawing the same scene, frame by frame: the fixed scene of a short flight and the
    # followed one of a drift
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from quadhil.view import DPI, FIGSIZE_IN, _Scene, _frame_rgb, _frame_setup, frame_rows, load_track, pack

    track = _drifting_track(tmp_path) if drift else load_track(_flight_dir(tmp_path) / "flight.csv")
    _frame_setup(track)
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    scene = _Scene(fig.add_subplot(projection="3d"), track)
    assert scene.follow == drift
    for i in frame_rows(track["t"], 10, 1, 600):
        got = _frame_rgb(i)
        scene.draw(int(i))
        canvas.draw()
        assert np.array_equal(got, pack(np.asarray(canvas.buffer_rgba()))), i
    from matplotlib.backends.backend_agg import RendererAgg
    from quadhil.view import _WORKER

    if hasattr(RendererAgg, "_draw_text_glyphs_and_boxes"):      # matplotlib 3.11's Agg and Axes3D
        assert not _WORKER["frames"].whole                         # drawn on the background


def test_the_progress_counts_every_frame_in_order_up_to_the_last(tmp_path):
    from quadhil.view import PALETTE_SAMPLES, write_gif

    calls = []
    n = write_gif(_drifting_track(tmp_path), tmp_path / "v.gif", fps=10, speed=1, max_frames=600, workers=2,
                  progress=lambda done, total: calls.append((done, total)))
    assert calls[0] == (PALETTE_SAMPLES, n) and calls[-1] == (n, n)
    assert all(a[0] < b[0] for a, b in zip(calls, calls[1:]))


def test_the_gif_writer_decodes_to_what_pillows_own_writer_decodes_to(tmp_path):
    # palette frames as the drawers deliver them: changes in a box, a frame the same as the one
    # before (its time goes to that one), a change that uses every entry of a full palette (no
    # transparent one left), and of a palette of fewer than 256 colours
    from quadhil.view import GifWriter

    for colours in (256, 200):
        _same_decoded_gif(tmp_path, colours, GifWriter)


def _same_decoded_gif(tmp_path, colours, GifWriter):
    rng = np.random.default_rng(colours)
    palette = rng.integers(0, 256, size=(colours, 3), dtype=np.uint8)
    frames = [rng.integers(0, colours, size=(40, 60), dtype=np.uint8)]
    for k in range(6):
        f = frames[-1].copy()
        if k == 2:
            frames.append(f)
            continue
        y, x = rng.integers(0, 30), rng.integers(0, 50)
        f[y:y + 8, x:x + 9] = rng.integers(0, colours, size=(8, 9))
        if k == 4:
            f[:5] = (np.arange(300) % colours).reshape(5, 60)[:, ::-1]
        frames.append(f)
    writer = GifWriter(palette, duration_ms=100)
    for f in frames:
        writer.add(f)
    writer.write(tmp_path / "ours.gif")
    ims = []
    for f in frames:
        im = Image.frombytes("P", (60, 40), f.tobytes())
        im.putpalette(palette.ravel().tolist())
        ims.append(im)
    ims[0].save(tmp_path / "pillow.gif", save_all=True, append_images=ims[1:], duration=100, loop=0)
    ours, pillows = Image.open(tmp_path / "ours.gif"), Image.open(tmp_path / "pillow.gif")
    assert ours.n_frames == pillows.n_frames == len(frames) - 1
    for k in range(ours.n_frames):
        ours.seek(k)
        pillows.seek(k)
        assert ours.info["duration"] == pillows.info["duration"]
        assert ours.info["loop"] == pillows.info["loop"] == 0
        assert np.array_equal(np.asarray(ours.convert("RGB")), np.asarray(pillows.convert("RGB"))), k


def test_a_drift_far_from_the_origin_rising_off_the_ground_is_drawn_as_matplotlib_draws_it():
    # x near 20 km: its tick labels carry an offset (+2e4), which the frame drawer leaves to
    # matplotlib's own axis; the view lifts off the ground on the way (z's limits move: a new
    # background)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from quadhil.view import _WORKER, DPI, FIGSIZE_IN, _Scene, _frame_rgb, _frame_setup, frame_rows, pack

    t = np.arange(300) * 0.01
    track = {"t": t, "pos": np.stack([np.linspace(2e4, 2e4 + 4, 300), np.linspace(5, 9, 300), np.linspace(0, 3, 300)],
                                     axis=1),
             "ang": np.radians(np.stack([5 * np.sin(t), 3 * np.cos(t), 40 * t], axis=1))}
    _frame_setup(track)
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    scene = _Scene(fig.add_subplot(projection="3d"), track)
    statics = set()
    for i in frame_rows(t, 10, 1, 600):
        got = _frame_rgb(i)
        scene.draw(int(i))
        canvas.draw()
        statics.add(scene.static)
        assert np.array_equal(got, pack(np.asarray(canvas.buffer_rgba()))), i
    assert statics == {(2,), ()}
    assert _WORKER["frames"].axes[0].major.formatter.get_offset() == "+2e4"
