"""`quadhil view DIR`: the flight in 3D, drawn as the thesis's simulator drew it (ch. 5.3).

"The helicopter is represented with four circles (propellers rotation), each at one end of a
cross structure. The front circle is red (instead of blue) to mark the orientation. A yellow
line shows the path done by the quadrotor from its start position (0,0,0). Three segments
represent the three axes direction from the origin (x red, y black, z green). An additional
square centered in the xy plane is placed in the 3D structure."

Reads DIR/flight.csv (docs/flight-csv.md; the truth columns x_m, y_m, z_m and the true angles
when present, else the IMU angles at the origin) and writes DIR/view.gif (matplotlib's frames,
one palette, each frame the box that changed, LZW-encoded by Pillow) and DIR/view.png (the
still: the last instant with the whole path).
"""

from __future__ import annotations

import math
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np

from quadbase.args import ArgumentParser
from quadbase.errors import InputError
from quadbase.tables import read_flight_csv

ARM_M = 0.235       # propeller axis from the centre of mass, l (thesis ch. 6.2, plant/data/thesis.toml)
PROP_R_M = 0.155    # propeller radius R_P (thesis ch. 6.3): the circles the thesis drew
# Motors 1..4 sit front, right, rear, left (thesis ch. 3): body x forward, y left, z up.
ROTOR_BODY = np.array([[ARM_M, 0, 0], [0, -ARM_M, 0], [-ARM_M, 0, 0], [0, ARM_M, 0]], dtype=np.float64)


def rotation(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Body -> earth rotation for Z-Y-X Euler angles, R = Rz(psi) Ry(theta) Rx(phi) (eq. A.3-A.6)."""
    cf, sf = math.cos(roll_rad), math.sin(roll_rad)
    ct, st = math.cos(pitch_rad), math.sin(pitch_rad)
    cp, sp = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def rotor_centres(pos_m, roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """(4, 3) earth-frame centres of the rotors 1..4 (front, right, rear, left)."""
    return np.asarray(pos_m, dtype=np.float64) + ROTOR_BODY @ rotation(roll_rad, pitch_rad, yaw_rad).T


def rotor_circles(pos_m, roll_rad: float, pitch_rad: float, yaw_rad: float, n: int = 24) -> np.ndarray:
    """(4, n+1, 3) points of each propeller disc's rim, in the rotor plane."""
    R = rotation(roll_rad, pitch_rad, yaw_rad)
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    rim = np.stack([PROP_R_M * np.cos(a), PROP_R_M * np.sin(a), np.zeros_like(a)], axis=1)
    out = np.empty((4, n + 1, 3))
    for k in range(4):
        out[k] = np.asarray(pos_m) + (ROTOR_BODY[k] + rim) @ R.T
    return out


def load_track(path: Path) -> dict[str, np.ndarray]:
    """t, position (N,3) and angles (N,3 rad) of a flight CSV; truth where the CSV has it."""
    tab = read_flight_csv(path, min_rows=2)
    n = tab.n
    if all(c in tab for c in ("x_m", "y_m", "z_m")):
        pos = np.stack([tab["x_m"], tab["y_m"], tab["z_m"]], axis=1)
    else:
        pos = np.zeros((n, 3))  # no position in the data: the attitude drawn at the origin
    if all(c in tab for c in ("roll_true_deg", "pitch_true_deg", "yaw_true_deg")):
        ang = np.stack([tab["roll_true_deg"], tab["pitch_true_deg"], tab["yaw_true_deg"]], axis=1)
    else:
        ang = np.stack([tab["roll_deg"], tab["pitch_deg"], tab["yaw_deg"]], axis=1)
    bad = ~np.all(np.isfinite(pos), axis=1) | ~np.all(np.isfinite(ang), axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError("empty position or angle cell: the view needs every row", where=f"{path} line {int(tab.lines[i])}")
    return {"t": tab["t_s"], "pos": pos, "ang": np.radians(ang)}


FOLLOW_SPAN_M = 1.2   # half-width of the view that follows the vehicle when its path is long
FIXED_MAX_SPAN_M = 3.0  # a path inside +-3 m is drawn in one fixed scene, as the thesis did


def _extent(track: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, float]:
    """(low corner, high corner, largest side) of the box holding the path and the origin."""
    pos = track["pos"]
    lo = np.minimum(pos.min(axis=0), 0.0)
    hi = np.maximum(pos.max(axis=0), 0.0)
    return lo, hi, float(np.max(hi - lo))


def follows(track: dict[str, np.ndarray]) -> bool:
    """Whether the view follows the vehicle (its path leaves the fixed +-FIXED_MAX_SPAN_M scene)."""
    return _extent(track)[2] > 2 * FIXED_MAX_SPAN_M


class _Scene:
    """The artists of one frame: cross, four circles (front red), path, axes, the xy square.

    A flight that stays within a few metres is drawn in one fixed scene around the origin (the
    thesis's view). A longer one (an attitude-only flight drifts: nothing holds the position)
    is followed: the view is a cube of +-FOLLOW_SPAN_M around the vehicle (`follow=True`)."""

    def __init__(self, ax, track: dict[str, np.ndarray], follow: bool | None = None, whole_path: bool = False):
        self.ax = ax
        self.track = track
        lo, hi, extent = _extent(track)
        self.follow = (extent > 2 * FIXED_MAX_SPAN_M) if follow is None else follow
        self.whole_path = whole_path
        if self.follow:
            self.span = FOLLOW_SPAN_M
        else:
            self.span = max(extent / 2.0 + ARM_M + PROP_R_M, 0.6)
            centre = (hi + lo) / 2.0
            self._fix(centre)
        ax.set_xlabel("x [m] (forward)")
        ax.set_ylabel("y [m] (left)")
        ax.set_zlabel("z [m] (up)")
        # The three axes from the origin, x red, y black, z green, and the square in the xy plane.
        L = 0.5 if self.follow else self.span * 0.6
        self.at_origin = [ax.plot([0, L], [0, 0], [0, 0], color="red", lw=1.5)[0],
                          ax.plot([0, 0], [0, L], [0, 0], color="black", lw=1.5)[0],
                          ax.plot([0, 0], [0, 0], [0, L], color="green", lw=1.5)[0]]
        q = 0.8 * (0.5 if self.follow else self.span)
        self.at_origin += ax.plot([-q, q, q, -q, -q], [-q, -q, q, q, -q], [0] * 5, color="0.6", lw=0.8)
        self.path, = ax.plot([], [], [], color="gold", lw=1.5)
        self.arms = [ax.plot([], [], [], color="0.2", lw=2.5)[0] for _ in range(2)]
        self.circles = [ax.plot([], [], [], color=("red" if k == 0 else "blue"), lw=1.5)[0] for k in range(4)]
        # y given, matplotlib skips placing the title above the axes at each draw (a tight-bbox
        # pass over the three axes, ~10 % of a frame); it placed it at y = 1, where it is put
        # here (set_y: the 3D axes' set_title scales a given y by 0.92)
        self.title = ax.set_title("", fontsize=10, y=1.0)
        self.title.set_y(1.0)

    def _fix(self, centre) -> None:
        span = self.span
        z0 = max(centre[2] - span, 0.0)
        self.ax.set_xlim(centre[0] - span, centre[0] + span)
        self.ax.set_ylim(centre[1] - span, centre[1] + span)
        self.ax.set_zlim(z0, z0 + 2 * span)
        # the axes (0 x, 1 y, 2 z) whose limits every frame shares: all three in a fixed scene,
        # z in a followed one while the view rests on the ground
        self.static = (0, 1, 2) if not self.follow else (2,) if z0 == 0.0 else ()

    def draw(self, i: int) -> list:
        tr = self.track
        p = tr["pos"][i]
        phi, theta, psi = tr["ang"][i]
        if self.follow:
            self._fix(p)
        c = rotor_centres(p, phi, theta, psi)
        for arm, (a, b) in zip(self.arms, ((0, 2), (1, 3))):
            arm.set_data_3d([c[a, 0], c[b, 0]], [c[a, 1], c[b, 1]], [c[a, 2], c[b, 2]])
        for circ, rim in zip(self.circles, rotor_circles(p, phi, theta, psi)):
            circ.set_data_3d(rim[:, 0], rim[:, 1], rim[:, 2])
        path = tr["pos"][: i + 1]
        if self.follow and not self.whole_path:
            near = np.all(np.abs(path[:, :2] - p[:2]) <= self.span, axis=1)
            path = path[np.argmax(near):] if near.any() else path[-1:]   # the trace inside the view
        self.path.set_data_3d(path[:, 0], path[:, 1], path[:, 2])
        self.title.set_text(f"t = {tr['t'][i]:6.2f} s   x {p[0]:.2f}  y {p[1]:.2f}  z {p[2]:.2f} m   "
                            f"yaw {math.degrees(psi):6.1f} deg")
        return [self.path, *self.arms, *self.circles, self.title]


def drift_m(track: dict[str, np.ndarray]) -> float:
    """Horizontal distance from the start to the end of the flight [m]."""
    d = track["pos"][-1, :2] - track["pos"][0, :2]
    return float(math.hypot(d[0], d[1]))


DRIFT_NOTE = ("no position sensor: the controller holds attitude and height only, so an attitude\n"
              "error of a few tenths of a degree, integrated twice, carries the vehicle away")


def _whole_path(ax, track: dict[str, np.ndarray]) -> None:
    """The still's second panel for a long flight: the whole path, start and end marked, x and y
    on one scale (a square box over the larger of the two ranges)."""
    pos = track["pos"]
    ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color="gold", lw=1.5)
    ax.scatter(*pos[0], color="green", s=20, label="start")
    ax.scatter(*pos[-1], color="red", s=20, label="end")
    lo, hi = pos[:, :2].min(axis=0), pos[:, :2].max(axis=0)
    centre, half = (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0, 0.5) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_box_aspect((1.0, 1.0, 0.75))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"the whole path: {drift_m(track):.0f} m of drift in {track['t'][-1] - track['t'][0]:.0f} s",
                 fontsize=10)
    ax.legend(fontsize=8)


FIGSIZE_IN = (6, 5)
DPI = 80
_WORKER: dict = {}     # the frame drawer (figure, scene), the track, the palette; set before the drawers fork
PALETTE_SAMPLES = 6    # frames, spread over the animation, that the GIF's one palette is made from
CHUNK_FRAMES = 5      # frames a drawer draws per task: the last one ends about when the other does
EXACT_COLOURS = 160   # palette entries taken exact from the samples' commonest colours


def _glyph_cache_canvas(fig):
    """An Agg canvas for `fig` whose renderer keeps every glyph it rasterised (FreeType's bitmap
    of one glyph at one subpixel offset) and every string's layout, and draws a glyph seen
    before from its bitmap: the same pixels, as FreeType renders a glyph moved by whole pixels
    to the same bitmap moved. A frame's texts (tick labels, axis labels, the title) are half of
    its drawing, and nearly all of their glyphs recur from frame to frame. The layouts hold
    FreeType faces, which a forked process must not share with its parent (they read the font
    file through one file offset; matplotlib drops its own font cache at a fork): a process
    drops the layouts it did not make. Matplotlib before 3.11 rasterises a string at a time:
    there the stock canvas."""
    from matplotlib.backends import backend_agg
    from matplotlib.ft2font import RenderMode

    if not hasattr(backend_agg.RendererAgg, "_draw_text_glyphs_and_boxes"):
        return backend_agg.FigureCanvasAgg(fig)

    class Renderer(backend_agg.RendererAgg):
        def __init__(self, width, height, dpi):
            super().__init__(width, height, dpi)
            self.layouts: dict = {}
            self.glyphs: dict = {}
            self.pid = os.getpid()

        def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
            if ismath:
                return super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
            flags = backend_agg.get_hinting_flag()
            size = prop.get_size_in_points()
            features = mtext.get_fontfeatures() if mtext is not None else None
            language = mtext.get_language() if mtext is not None else None
            if self.pid != os.getpid():
                self.layouts.clear()
                self.pid = os.getpid()
            aa = bool(gc.get_antialiased())
            key = (prop, s, flags, features, language, angle, aa)
            items = self.layouts.get(key)
            if items is None:
                laid = self._prepare_font(prop)._layout(s, flags=flags, features=features, language=language)
                # each glyph's bitmaps, by subpixel offset (64 * x + y, in 1/64 px)
                items = [(self.glyphs.setdefault((it.ft_object.fname, it.ft_object.postscript_name, size,
                                                  it.glyph_index, angle, flags, aa), {}),
                          it.ft_object, it.glyph_index, it.x, it.y) for it in laid]
                self.layouts[(prop.copy(), *key[1:])] = items
            # as RendererAgg._draw_text_glyphs_and_boxes: each glyph placed in 1/64 pixel
            cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
            height, fheight, draw = int(self.height), self.height, self._renderer.draw_text_image
            for bitmaps, font, glyph, dx, dy in items:
                tx = round(0x40 * (x + dx * cos - dy * sin))
                ty = round(0x40 * (fheight - y + dx * sin + dy * cos))
                offset = (tx & 63) << 6 | (ty & 63)
                hit = bitmaps.get(offset)
                if hit is None:
                    font.set_size(size, self.dpi)
                    font._set_transform((0x10000 * np.array([[cos, -sin], [sin, cos]])).round().astype(int),
                                        [tx & 63, ty & 63])
                    bitmap = font._render_glyph(glyph, flags, RenderMode.NORMAL if aa else RenderMode.MONO)
                    buf = np.array(bitmap.buffer)
                    if not aa:
                        buf *= 0xff
                    # draw_text_image's y is downwards and the bitmap's bottom side
                    hit = bitmaps[offset] = (buf, bitmap.left, height - bitmap.top + buf.shape[0])
                buf, left, bottom = hit
                draw(buf, left + (tx >> 6), bottom - (ty >> 6), 0, gc)

    class Canvas(backend_agg.FigureCanvasAgg):
        def get_renderer(self):
            w, h = self.get_width_height(physical=True)
            if self._lastKey != (w, h, self.figure.dpi):
                self.renderer = Renderer(w, h, self.figure.dpi)
                self._lastKey = (w, h, self.figure.dpi)
            return self.renderer

    return Canvas(fig)


CLIP_MARGIN_PX = 4.0   # beyond a line's vertices: half its width and the antialiasing, with room


class _Frames:
    """Draws the frames of one scene, each from a background drawn once.

    Axes3D.draw draws the figure's and the axes' backgrounds, the three panes, the three axes'
    grid lines, then each axis (its edge line, ticks, tick labels and label), then the lines and
    the title. The backgrounds, the panes and the axis labels sit at the same pixels in every
    frame (the axes' limits move, the box and the view do not), and so do the tick labels of an
    axis whose limits stay (`_Scene.static`): they are drawn before anything else, into a
    background (one for each set of static axes) that each frame starts from; the frame draws
    the rest, in Axes3D.draw's order. Of the lines at the origin (the axes and the square) a
    frame draws only those that reach into the axes' box, where the lines are clipped (a
    followed vehicle soon leaves them far behind; each projected polyline lies within the box
    around its projected vertices). The first frame on each background is drawn both ways too
    and must come out the same pixels, else (another matplotlib's Axes3D.draw) every frame is
    drawn whole. A scene with collections or patches (Axes3D sorts those by depth in its draw)
    is drawn whole too."""

    def __init__(self, canvas, scene: _Scene):
        self.canvas, self.scene, self.ax = canvas, scene, scene.ax
        self.axes = (self.ax.xaxis, self.ax.yaxis, self.ax.zaxis)
        for axis in self.axes:
            _remember_ticks(axis)
        _one_coord_box(self.ax)
        self.lean = _Lean()
        self.backgrounds: dict = {}
        self.whole = bool(self.ax.collections or self.ax.patches) or not hasattr(self.ax.xaxis, "draw_grid")

    def rgb(self, i: int) -> np.ndarray:
        """The frame at flight row i, as packed 0xRRGGBB pixels (h, w) (matplotlib's PillowWriter
        grabs RGBA and drops the alpha: the same colours)."""
        self.scene.draw(int(i))
        static = self.scene.static
        if self.whole:
            self.canvas.draw()
        elif static not in self.backgrounds:
            self.canvas.draw()
            whole = pack(np.asarray(self.canvas.buffer_rgba()))
            self.backgrounds[static] = self._background(static)
            self._moving(static)
            if not np.array_equal(pack(np.asarray(self.canvas.buffer_rgba())), whole):
                self.whole = True
            return whole
        else:
            self._moving(static)
        return pack(np.asarray(self.canvas.buffer_rgba()))

    def _background(self, static: tuple[int, ...]):
        """The backgrounds, the panes, the axis labels and the static axes' tick labels (placed
        by the draw just done)."""
        renderer, ax = self.canvas.get_renderer(), self.ax
        renderer.clear()
        ax.get_figure(root=True).patch.draw(renderer)
        ax.patch.draw(renderer)
        for axis in self.axes:
            axis.draw_pane(renderer)
        for k, axis in enumerate(self.axes):
            if k in static:
                # its tick lines transparent, not hidden: the axis' draw makes each visible again
                with _for_the_draw([axis.line], "visible", False), \
                        _for_the_draw([t.tick1line for t in axis.majorTicks], "alpha", 0.0):
                    axis.draw(renderer)
            else:
                axis.label.draw(renderer)
        return self.canvas.copy_from_bbox(ax.get_figure(root=True).bbox)

    def _moving(self, static: tuple[int, ...]) -> None:
        """The frame's moving part on its background, in Axes3D.draw's order: the grids, each
        axis (edge line, ticks, tick labels), the lines and the title; each artist drawn by
        `_Lean` (the renderer calls its own draw makes, without its bookkeeping)."""
        from mpl_toolkits.mplot3d import proj3d

        renderer, ax, lean = self.canvas.get_renderer(), self.ax, self.lean
        self.canvas.restore_region(self.backgrounds[static])
        ax.apply_aspect()
        ax.M = ax.get_proj()
        ax.invM = np.linalg.inv(ax.M)
        lean.frame()
        for axis in self.axes:
            lean.grid(renderer, axis)
        for k, axis in enumerate(self.axes):
            lean.axis(renderer, axis, tick_labels=k not in static)
        box = ax.bbox
        far = set()
        for line in self.scene.at_origin:
            verts = [np.asarray(v, dtype=np.float64) for v in line.get_data_3d()]
            x, y, _ = proj3d.proj_transform(*verts, ax.M)
            xy = ax.transData.transform(np.column_stack([x, y]))
            lo, hi = xy.min(axis=0) - CLIP_MARGIN_PX, xy.max(axis=0) + CLIP_MARGIN_PX
            # written so that a NaN keeps the line (drawn, as it would be)
            if hi[0] < box.x0 or lo[0] > box.x1 or hi[1] < box.y0 or lo[1] > box.y1:
                far.add(id(line))
        # Axes.draw's artists (the axes' own and the spines are left out of a 3D axes' draw,
        # as is an animated artist), by zorder
        left_out = {id(a) for a in (ax.patch, *ax.spines.values(), *ax._axis_map.values())}
        ax._update_title_position(renderer)
        for art in sorted((a for a in ax.get_children() if id(a) not in left_out and not a.get_animated()),
                          key=lambda a: a.zorder):
            lean.draw(renderer, art, far)


class _Lean:
    """Draws the frame's moving artists with the renderer calls their own draw() makes, the
    same arguments in the same order, without the bookkeeping on the way: the artists' draw
    wrappers and cached, invalidated paths; the text layouts matplotlib works out again in
    every frame (kept here per string and style); the ticks' artists Axis3D updates twice a
    frame (their places are worked out here and drawn directly). What it does not know
    (markers, dashes with a gap colour, path effects, TeX, a text box, minor ticks, another
    scale or tick position, another artist) it leaves to matplotlib's own draw. The frame
    drawer's first frame on each background is drawn by matplotlib too and compared."""

    def __init__(self):
        from matplotlib import axis, colors, lines, path, rcParams, text, ticker, transforms
        from mpl_toolkits.mplot3d import art3d, axis3d, proj3d

        self.to_rgba, self.Path, self.Line2D, self.Text, self.Tick = (
            colors.to_rgba, path.Path, lines.Line2D, text.Text, axis.Tick)
        self.Line3D, self.project_clip = art3d.Line3D, proj3d._scale_proj_transform_clip
        self.project_points, self.move_from_centre = proj3d._proj_trans_points, axis3d._move_from_center
        self.project_vectors, self.Identity = proj3d._scale_proj_transform_vectors, transforms.IdentityTransform
        self.layouts: dict = {}
        self.affines: dict = {}
        self.gcs: dict = {}       # graphics contexts by style: the renderer only reads them
        self.kept: list = []
        self.tick_lists: dict = {}
        self.grid_styles: dict = {}
        self.NullLocator, self.contains_close = ticker.NullLocator, transforms._interval_contains_close
        self.automargin = bool(rcParams["axes3d.automargin"])

    def frame(self) -> None:
        """A new frame: the axes' limits, and so their transforms, may have moved."""
        self.affines.clear()

    def _affine(self, art):
        """The artist's transform, frozen, as its draw() passes it (worked out once a frame)."""
        t = art.get_transform()
        aff = self.affines.get(id(t))
        if aff is None:
            aff = self.affines[id(t)] = (t, t.get_affine().frozen())
        return aff[1]

    def axis(self, renderer, axis, tick_labels: bool) -> None:
        """Axis3D.draw without its label (drawn in the background), and without its tick labels
        unless `tick_labels`: its edge line, then each tick's line and label, placed as
        Axis3D._update_all_positions places them (at the axis' default position)."""
        ax = axis.axes
        if axis._tick_position != "default" or not self.own_ticks(axis) or axis.major.formatter.get_offset() != "":
            skip = {id(axis.label)} | (set() if tick_labels else {id(t.label1) for t in axis.majorTicks})
            for updated in axis._update_all_positions():
                for art in updated:
                    self.draw(renderer, art, skip)
            return
        M = ax.M
        index = axis._axinfo["i"]
        mins, maxs, _, highs = axis._get_coord_info()
        centers, deltas = axis._calc_centers_deltas(maxs, mins)
        inches = axis.get_figure(root=False).dpi_scale_trans.inverted().transform(ax.bbox.size)
        deltas_per_point = 48 / sum(72. * inches)
        minmax = np.where(highs, maxs, mins)
        maxmin = np.where(~highs, maxs, mins)
        edgep1, edgep2 = axis._get_axis_line_edge_points(minmax, maxmin)
        if axis.line.get_visible():
            pep = np.asarray(self.project_points([edgep1, edgep2], M))
            self._line(renderer, axis.line, pep[0], pep[1])
        ticks = self.ticks(axis)
        tickdir = axis._get_tickdir("default")
        tickdelta = deltas[tickdir] if highs[tickdir] else -deltas[tickdir]
        tick_info = axis._axinfo["tick"]
        out_tickdir = edgep1[tickdir] + tick_info["outward_factor"] * tickdelta
        in_tickdir = edgep1[tickdir] - tick_info["inward_factor"] * tickdelta
        points = deltas_per_point * deltas
        axmask = axis._axmask()
        to_axis = axis.get_transform()
        for loc, label, tick in ticks:
            if not tick.get_visible():
                continue
            line = tick.tick1line
            if line.get_linestyle() != "-" or line.get_marker() != "":
                line.set_linestyle("-")     # as Axis3D makes every tick's line (a 2D tick is a marker)
                line.set_marker("")
            pos = edgep1.copy()
            pos[index] = to_axis.transform([loc])[0]
            pos[tickdir] = out_tickdir
            x1, y1, _ = self.project(pos, M)
            pos[tickdir] = in_tickdir
            x2, y2, _ = self.project(pos, M)
            self._line(renderer, line, (x1, x2), (y1, y2), lw=tick_info["linewidth"][tick._major])
            labels = [t for t in (tick.label1, tick.label2) if t.get_visible()] if tick_labels else []
            if labels:
                pos[tickdir] = edgep1[tickdir]
                pos = self.move_from_centre(pos, centers, (tick.get_pad() + 8.) * points, axmask)
                lx, ly, _ = self.project(pos, M)
                for text in labels:
                    self._text(renderer, text, xy=(lx, ly), s=label)

    def own_ticks(self, axis) -> bool:
        """Whether `ticks` works the axis' ticks out itself: major ticks only, on a linear scale."""
        return (isinstance(axis.get_minor_locator(), self.NullLocator) and axis.get_scale() == "linear"
                and axis._tick_group_visible(axis._major_tick_kw)
                and not isinstance(axis.get_major_locator(), self.NullLocator))

    def ticks(self, axis) -> list:
        """Axis._update_ticks' answer, (location, label, the tick's artists) for each tick
        drawn (inside the view interval), without placing the ticks' artists (Axis3D places
        them anew before each draw); the same again while the view interval stays."""
        key = tuple(axis.get_view_interval())
        hit = self.tick_lists.get(id(axis))
        if hit is not None and hit[0] == key:
            return hit[1]
        if not self.own_ticks(axis):
            out = [(t.get_loc(), t.label1.get_text(), t) for t in axis._update_ticks()]
        else:
            locs = axis.get_majorticklocs()
            labels = axis.major.formatter.format_ticks(locs)
            if len(axis.majorTicks) < len(locs):
                axis.get_major_ticks(len(locs))       # the ticks' artists, made as matplotlib makes them
            low, high = sorted(key)
            if self.automargin:     # as Axis._update_ticks narrows a 3D axis' interval
                margin = 0.019965277777777776
                delta = high - low
                high, low = high - delta * margin, low + delta * margin
            to_axis = axis.get_transform()
            interval = to_axis.transform([low, high])
            out = [(loc, label, tick) for loc, label, tick in zip(locs, labels, axis.majorTicks)
                   if self.contains_close(interval, to_axis.transform(loc))]
        self.tick_lists[id(axis)] = (key, out)
        return out

    def grid(self, renderer, axis) -> None:
        """Axis3D.draw_grid with the ticks of `ticks`."""
        ax = axis.axes
        if not ax._draw_grid:
            return
        ticks = self.ticks(axis)
        if not ticks:
            return
        index = axis._axinfo["i"]
        _, _, _, highs = axis._get_coord_info()
        (x0, x1), (y0, y1), (z0, z1) = ax.get_xbound(), ax.get_ybound(), ax.get_zbound()
        data_mins, data_maxs = np.array([x0, y0, z0]), np.array([x1, y1, z1])
        minmax = np.where(highs, data_maxs, data_mins)
        maxmin = np.where(~highs, data_maxs, data_mins)
        xyz0 = np.tile(minmax, (len(ticks), 1))
        xyz0[:, index] = [loc for loc, _, _ in ticks]
        lines = np.stack([xyz0, xyz0, xyz0], axis=1)
        lines[:, 0, index - 2] = maxmin[index - 2]
        lines[:, 2, index - 1] = maxmin[index - 1]
        gl = axis.gridlines
        info = axis._axinfo["grid"]
        style = (info["color"], info["linewidth"], info["linestyle"])
        if self.grid_styles.get(id(axis)) != style:
            gl.set_color(info["color"])
            gl.set_linewidth(info["linewidth"])
            gl.set_linestyle(info["linestyle"])
            self.grid_styles[id(axis)] = style
        if self._plain_lines(gl):
            # Line3DCollection.do_3d_projection's paths (one segment length, no mask on linear scales)
            xyzs = self.project_vectors(lines, ax)
            self._collection(renderer, gl, [self.Path(np.asarray(seg, float)) for seg in xyzs[..., 0:2]])
        else:
            gl.set_segments(lines)
            gl.do_3d_projection()
            gl.draw(renderer)

    def _plain_lines(self, col) -> bool:
        """Whether `_collection` draws the 3D line collection as its draw() would."""
        ax = col.axes
        return (col.get_visible() and not col._axlim_clip and col._offsets is None and col._A is None
                and not col.have_units() and col._hatch is None and col._gapcolor is None
                and not col.get_path_effects() and col.get_sketch_params() is None
                and not col.get_rasterized() and col.get_agg_filter() is None
                and col.get_transform().is_affine and type(col.get_offset_transform()) is self.Identity
                and all(a.get_scale() == "linear" for a in (ax.xaxis, ax.yaxis, ax.zaxis)))

    def _collection(self, renderer, col, paths: list) -> None:
        """Collection.draw of a line collection without offsets, faces or hatch: one
        draw_path_collection of `paths` in its style."""
        gc = renderer.new_gc()
        col._set_gc_clip(gc)
        gc.set_snap(col.get_snap())
        if col._joinstyle:
            gc.set_joinstyle(col._joinstyle)
        if col._capstyle:
            gc.set_capstyle(col._capstyle)
        renderer.draw_path_collection(gc, self._affine(col), paths, col.get_transforms(), col.get_offsets(),
                                      col.get_offset_transform(), col.get_facecolor(), col.get_edgecolor(),
                                      col._linewidths, col._linestyles, col._antialiaseds, col._urls, "screen",
                                      hatchcolors=col.get_hatchcolor())
        gc.restore()

    @staticmethod
    def project(pos, M):
        """proj3d.proj_transform of one point (the same product, without its wrapping)."""
        w = np.dot(M, np.array([pos[0], pos[1], pos[2], 1.0]))
        t = w[0:3] / w[3]
        return t[0], t[1], t[2]

    def draw(self, renderer, art, skip: set) -> None:
        if id(art) in skip or not art.get_visible():
            return
        kind = type(art)
        if isinstance(art, self.Tick):
            for child in (art.gridline, art.tick1line, art.tick2line, art.label1, art.label2):
                self.draw(renderer, child, skip)
        elif kind is self.Line3D and not art._axlim_clip and self._plain_line(art):
            self._line(renderer, art, *self._projected(art))
        elif kind is self.Line2D and self._plain_line(art):
            self._line(renderer, art, art.get_xdata(orig=True), art.get_ydata(orig=True))
        elif kind is self.Text and self._plain_text(art):
            self._text(renderer, art)
        else:
            art.draw(renderer)

    def _projected(self, line) -> tuple:
        """The 3D line's vertices projected as Line3D.draw projects them (a vertex outside the
        perspective's clip volume dropped: NaN), the same products; its own projection where
        a scale is not linear or the data is masked."""
        ax = line.axes
        verts = [np.asanyarray(v) for v in line.get_data_3d()]
        linear = all(a.get_scale() == "linear" for a in (ax.xaxis, ax.yaxis, ax.zaxis))
        if not linear or any(np.ma.isMA(v) for v in verts):
            xs, ys, _, _ = self.project_clip(*verts, ax)
            return xs, ys
        xs, ys, zs = (v.ravel() for v in verts)
        w = np.dot(ax.M, np.array([xs, ys, zs, np.ones_like(xs)]))
        txs, tys, tzs = w[0:3] / w[3]
        if not np.isinf(ax._focal_length):
            inside = (-1 <= txs) & (txs <= 1) & (-1 <= tys) & (tys <= 1) & (tzs <= 0)
            txs, tys = np.where(inside, txs, np.nan), np.where(inside, tys, np.nan)
        return txs, tys

    @staticmethod
    def _plain_line(line) -> bool:
        return (not (line._marker and line._markersize > 0) and not line.get_path_effects()
                and line.get_sketch_params() is None and line._gapcolor is None
                and line._drawstyle == "default" and not line.get_rasterized()
                and line.get_agg_filter() is None and line.get_transform().is_affine)

    def _line(self, renderer, line, x, y, lw: float | None = None) -> None:
        """Line2D.draw's path for data (x, y): one draw_path with the line's style (and width
        `lw`, if given)."""
        if line._lineStyles[line._linestyle] == "_draw_nothing":
            return
        x = np.ma.asanyarray(x, float).filled(np.nan) if hasattr(x, "mask") else np.asanyarray(x, float)
        y = np.ma.asanyarray(y, float).filled(np.nan) if hasattr(y, "mask") else np.asanyarray(y, float)
        xy = np.column_stack(np.broadcast_arrays(x.ravel(), y.ravel())).astype(float)
        if not len(xy):
            return
        lw = line._linewidth if lw is None else lw
        dashed = line.is_dashed()
        style = ("line", line._clipon, id(line.clipbox), id(line._clippath), line.get_url(), line._antialiased, lw,
                 line._dashjoinstyle if dashed else line._solidjoinstyle,
                 line._dashcapstyle if dashed else line._solidcapstyle, line.get_snap(), line._color, line._alpha,
                 line._dash_pattern if lw > 0 else (0, None))
        gc = self._kept_gc(style)
        if gc is None:      # a context set up as Line2D.draw sets it, kept for the lines of this style
            gc = renderer.new_gc()
            line._set_gc_clip(gc)
            gc.set_url(style[4])
            gc.set_antialiased(line._antialiased)
            gc.set_linewidth(lw)
            gc.set_joinstyle(style[7])
            gc.set_capstyle(style[8])
            gc.set_snap(style[9])
            gc.set_foreground(self.to_rgba(line._color, line._alpha), isRGBA=True)
            gc.set_dashes(*style[12])
            self._keep_gc(style, gc, line)
        renderer.draw_path(gc, self.Path(xy, _interpolation_steps=1), self._affine(line))

    def _kept_gc(self, style: tuple):
        """The graphics context kept for this style, if any (none for a style that cannot be a
        key, e.g. a colour given as a list)."""
        try:
            return self.gcs.get(style)
        except TypeError:
            return None

    def _keep_gc(self, style: tuple, gc, art) -> None:
        try:
            self.gcs[style] = gc
        except TypeError:
            return
        self.kept.append((art.clipbox, art._clippath))     # alive while their ids are in the keys

    @staticmethod
    def _plain_text(text) -> bool:
        return (text._bbox_patch is None and not text.get_path_effects() and not text.get_usetex()
                and not text.get_transform_rotates_text() and not text.get_wrap()
                and not text.get_rasterized() and text.get_agg_filter() is None
                and text.get_transform().is_affine)

    def _text(self, renderer, text, xy=None, s: str | None = None) -> None:
        """Text.draw: its lines placed by its layout (kept per string, font, rotation and
        alignment: it is relative to the text's position), drawn at its position (or at `xy`,
        its string `s`)."""
        s = text.get_text() if s is None else s
        if s == "":
            return
        key = (s, text._fontproperties, text._rotation, text._horizontalalignment, text._verticalalignment,
               text.get_rotation_mode(), text._multialignment, text._linespacing, text.get_parse_math(),
               text.get_figure(root=True).dpi)
        info = self.layouts.get(key)
        if info is None:
            if text.get_text() != s:
                text.set_text(s)
            info = text._get_layout(renderer)[1]
            self.layouts[(s, text._fontproperties.copy(), *key[2:])] = info
        x, y = (text._x, text._y) if xy is None else xy
        if np.ma.is_masked(x):
            x = np.nan
        if np.ma.is_masked(y):
            y = np.nan
        posx, posy = self._affine(text).transform((float(text.convert_xunits(x)), float(text.convert_yunits(y))))
        if not (np.isfinite(posx) and np.isfinite(posy)):
            return
        canvash = renderer.get_canvas_width_height()[1]
        style = ("text", text.get_color(), text.get_alpha(), text._url, text._antialiased, text.get_snap(),
                 text._clipon, id(text.clipbox), id(text._clippath))
        gc = self._kept_gc(style)
        if gc is None:      # as Text.draw sets it up
            gc = renderer.new_gc()
            gc.set_foreground(self.to_rgba(text.get_color()), isRGBA=True)
            gc.set_alpha(text.get_alpha())
            gc.set_url(text._url)
            gc.set_antialiased(text._antialiased)
            gc.set_snap(text.get_snap())
            text._set_gc_clip(gc)
            self._keep_gc(style, gc, text)
        angle = text.get_rotation()
        for line, _, (dx, dy) in info:
            clean, ismath = text._preprocess_math(line)
            y = dy + posy
            if renderer.flipy():
                y = canvash - y
            renderer.draw_text(gc, dx + posx, y, clean, text._fontproperties, angle, ismath=ismath,
                               mtext=text if len(info) == 1 else None)


def _one_coord_box(ax) -> None:
    """The 3D axes' coordinate box (limits, projected cube, which panes face the viewer) worked
    out once per projection and limits: Axis3D works it out nine times a frame, the same for
    its three axes (it depends on the axes' limits and projection alone)."""
    if not hasattr(ax.xaxis, "_get_coord_info"):     # another matplotlib's Axis3D
        return
    memo: dict = {}
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        def once(compute=axis._get_coord_info):
            key = (ax.get_xbound(), ax.get_ybound(), ax.get_zbound())
            if memo.get("M") is not ax.M or memo.get("key") != key:
                memo.update(M=ax.M, key=key, value=compute())
            return memo["value"]
        axis._get_coord_info = once


def _remember_ticks(axis) -> None:
    """The axis' tick locator and label formatter (matplotlib's defaults) keep their last answer:
    Axis3D places an axis' ticks twice in each frame, for its grid and for the axis itself, at
    the same limits (in a figure of one size the locator answers from the limits alone, the
    formatter from the ticks)."""
    from matplotlib import ticker

    class LastTicks(ticker.AutoLocator):
        last: tuple = ((), None)

        def __call__(self):
            key = tuple(self.axis.get_view_interval())
            if self.last[0] != key:
                self.last = (key, super().__call__())
            return self.last[1]

    class LastLabels(ticker.ScalarFormatter):
        last: tuple = ((), None)

        def format_ticks(self, values):
            key = tuple(values)
            if self.last[0] != key:
                self.last = (key, super().format_ticks(values))
            return self.last[1]

    if type(axis.get_major_locator()) is ticker.AutoLocator:
        axis.set_major_locator(LastTicks())
    if type(axis.get_major_formatter()) is ticker.ScalarFormatter:
        axis.set_major_formatter(LastLabels())


@contextmanager
def _for_the_draw(artists: list, prop: str, value) -> Iterator[None]:
    """The artists' property `prop` (visible, alpha, animated) at `value` for the time of a draw."""
    was = [getattr(a, "get_" + prop)() for a in artists]
    for a in artists:
        getattr(a, "set_" + prop)(value)
    try:
        yield
    finally:
        for a, v in zip(artists, was):
            getattr(a, "set_" + prop)(v)


def _frame_setup(track: dict[str, np.ndarray]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI)
    canvas = _glyph_cache_canvas(fig)
    _WORKER.update(frames=_Frames(canvas, _Scene(fig.add_subplot(projection="3d"), track)), track=track)


def _frame_rgb(i: int) -> np.ndarray:
    """The frame at flight row i, drawn, as packed 0xRRGGBB pixels (h, w)."""
    return _WORKER["frames"].rgb(i)


def pack(rgba: np.ndarray) -> np.ndarray:
    """(h, w) packed 0xRRGGBB pixels of an (h, w, 4) RGBA uint8 array (its bytes read big-endian)."""
    return np.ascontiguousarray(rgba).view(">u4")[..., 0] >> 8


def unpack(packed: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 RGB of packed 0xRRGGBB pixels."""
    return np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=-1).astype(np.uint8)


class Palette:
    """One 256-colour palette for the whole GIF, from sample frames. The scene's colours
    (background, panes, grid, text, the red, blue and gold lines and their antialiased edges)
    are the same in every frame, so one palette serves all; a colour off it maps to its nearest
    entry (the first time it is seen; then from a table). Mapping a frame costs ~2 ms, where an
    adaptive palette per frame (PillowWriter's median cut) cost ~19 ms; Pillow's own mapping
    onto a given palette is approximate (white came out 252)."""

    def __init__(self, samples: list[np.ndarray]):
        colours, counts = np.unique(np.concatenate([s.ravel() for s in samples]), return_counts=True)
        order = np.lexsort((colours, -counts))
        if len(order) > 256:
            # the commonest colours exact (background, panes, line colours), the rarer ones (the
            # antialiased edges) by Pillow's median cut over their pixels
            common, rare = order[:EXACT_COLOURS], order[EXACT_COLOURS:]
            px = np.repeat(colours[rare], counts[rare]).astype(np.uint32)
            from PIL import Image

            strip = Image.frombytes("RGB", (len(px), 1), unpack(px).tobytes())
            cut = strip.quantize(256 - EXACT_COLOURS, method=Image.Quantize.MEDIANCUT).getpalette()
            cut = np.asarray(cut[:3 * (256 - EXACT_COLOURS)], dtype=np.uint32).reshape(-1, 3)
            extra = np.setdiff1d((cut[:, 0] << 16) | (cut[:, 1] << 8) | cut[:, 2], colours[common])
            self.packed = np.concatenate([colours[common], extra])[:256]
        else:
            self.packed = colours[order]
        self.rgb = unpack(self.packed).astype(np.int64)
        self.table = np.full(1 << 24, -1, dtype=np.int16)     # packed colour -> palette entry
        self.table[self.packed] = np.arange(len(self.packed))

    def indices(self, packed: np.ndarray) -> np.ndarray:
        """The frame's (h, w) uint8 palette entries."""
        idx = np.take(self.table, packed)
        new = idx < 0
        if new.any():
            c = np.unique(packed[new])
            rgb = unpack(c).astype(np.int64)
            self.table[c] = np.argmin(((rgb[:, None, :] - self.rgb[None, :, :]) ** 2).sum(axis=2), axis=1)
            idx = np.take(self.table, packed)
        return idx.astype(np.uint8)


class GifWriter:
    """A GIF89a animation of palette-index frames on one global palette, as Pillow's writer
    (optimize on) writes them, the same decoded frames: after the first, each frame holds only
    the box around the pixels that changed from the frame before, the unchanged ones in it
    transparent (an entry none of the changed ones uses); a frame the same as the one before
    adds its time to that one's. Each frame is LZW-encoded by Pillow's GIF encoder as it comes
    (Pillow's writer compares each frame with the one before through several whole-frame
    image operations, then encodes them all at the end)."""

    def __init__(self, palette_rgb: np.ndarray, duration_ms: int, loop: int = 0):
        self.palette = np.zeros((256, 3), dtype=np.uint8)
        self.palette[:len(palette_rgb)] = palette_rgb
        self.duration_ms, self.loop = duration_ms, loop
        self.frames: list[list] = []      # [duration ms, transparent entry or None, image descriptor and data]
        self.last: np.ndarray | None = None

    def add(self, idx: np.ndarray) -> None:
        from PIL import GifImagePlugin, Image

        h, w = idx.shape
        if self.last is None:
            x0, y0, box, transparent = 0, 0, idx, None
        else:
            changed = idx != self.last
            rows = np.flatnonzero(changed.any(axis=1))
            if not len(rows):
                self.frames[-1][0] += self.duration_ms
                return
            cols = np.flatnonzero(changed.any(axis=0))
            y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
            box, changed = idx[y0:y1, x0:x1], changed[y0:y1, x0:x1]
            free = np.flatnonzero(np.bincount(box[changed], minlength=256) == 0)
            transparent = int(free[0]) if len(free) else None
            if transparent is not None:
                box = np.where(changed, box, np.uint8(transparent))
        im = Image.frombytes("P", (box.shape[1], box.shape[0]), np.ascontiguousarray(box).tobytes())
        self.frames.append([self.duration_ms, transparent, b"".join(GifImagePlugin.getdata(im, (x0, y0)))])
        self.last = idx
        self.size = (w, h)

    def write(self, path: Path) -> None:
        import struct

        w, h = self.size
        out = [b"GIF89a", struct.pack("<HHBBB", w, h, 0xF7, 0, 0), self.palette.tobytes(),   # 256-entry table
               b"!\xff\x0bNETSCAPE2.0\x03\x01" + struct.pack("<H", self.loop) + b"\x00"]
        for duration, transparent, data in self.frames:
            # graphic control: no disposal, the delay in 1/100 s, the transparent entry if any
            out.append(struct.pack("<3sBHBB", b"!\xf9\x04", transparent is not None, duration // 10,
                                   transparent or 0, 0))
            out.append(data)
        out.append(b";")
        path.write_bytes(b"".join(out))


def _frames(indices: list[int]) -> list:
    """The GIF frames at these rows, drawn and mapped onto the GIF's palette in this process."""
    return [_WORKER["palette"].indices(_frame_rgb(i)) for i in indices]


def frame_rows(t: np.ndarray, fps: float, speed: float, max_frames: int) -> np.ndarray:
    """The flight row of each animation frame: one frame per speed/fps s of flight, at most max_frames."""
    instants = np.arange(t[0], t[-1] + 1e-9, speed / fps)
    if len(instants) > max_frames:
        instants = np.linspace(t[0], t[-1], max_frames)
    return np.minimum(np.searchsorted(t, instants), len(t) - 1)


def _write_still(png: Path) -> None:
    still_figure(_WORKER["track"]).savefig(png, dpi=100)


def write_gif(track: dict[str, np.ndarray], gif: Path, *, fps: float, speed: float, max_frames: int,
              workers: int | None = None, progress=None, still: Path | None = None) -> int:
    """Draw the animation's frames and write them as one GIF; returns the number of frames.

    This process sets the figure up once and draws PALETTE_SAMPLES frames spread over the
    animation (they are frames of the GIF too) for its palette; then `workers` processes
    (default: the cores, at most 4), forked with the figure, the scene and the palette already
    made, draw the rest in chunks of CHUNK_FRAMES, in order, each frame as its palette entries,
    while this process hands each frame to the GIF writer as it comes (which encodes it then).
    `still`: the PNG still is drawn too, by the first drawer free (by this process at the end
    with workers=1). The same bytes with workers=1."""
    idx = [int(i) for i in frame_rows(track["t"], fps, speed, max_frames)]
    n = len(idx)
    _frame_setup(track)
    picks = sorted({round(k * (n - 1) / max(PALETTE_SAMPLES - 1, 1)) for k in range(min(PALETTE_SAMPLES, n))})
    sampled = {k: _frame_rgb(idx[k]) for k in picks}
    pal = _WORKER["palette"] = Palette([sampled[k] for k in picks])
    ready = {k: pal.indices(im) for k, im in sampled.items()}
    rest = [k for k in range(n) if k not in ready]
    chunks = [rest[j:j + CHUNK_FRAMES] for j in range(0, len(rest), CHUNK_FRAMES)]
    if progress is not None:
        progress(len(picks), n)

    def in_order(parts) -> Iterator:
        """Frames 0..n-1: the sampled ones and the drawers' chunks (in the order of `rest`)."""
        done = len(picks)
        drawn = iter(())
        for k in range(n):
            if k in ready:
                yield ready.pop(k)
                continue
            im = next(drawn, None)
            if im is None:
                part = next(parts)
                done += len(part)
                if progress is not None:
                    progress(done, n)
                drawn = iter(part)
                im = next(drawn)
            yield im

    if workers is None:
        workers = min(os.cpu_count() or 1, 4)
    workers = max(1, min(workers, len(chunks)))
    import multiprocessing

    writer = GifWriter(pal.rgb.astype(np.uint8), duration_ms=int(1000 / fps))
    if workers == 1 or "fork" not in multiprocessing.get_all_start_methods():
        for frame in in_order(_frames([idx[k] for k in ks]) for ks in chunks):
            writer.add(frame)
        if still is not None:
            _write_still(still)
    else:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            drawn = pool.submit(_write_still, still) if still is not None else None
            for frame in in_order(pool.map(_frames, [[idx[k] for k in ks] for ks in chunks])):
                writer.add(frame)
            if drawn is not None:
                drawn.result()
    writer.write(gif)
    return n


def still_figure(track: dict[str, np.ndarray]):
    """The still: the last instant; for a flight that drifts away, a second panel with the
    whole path and what carried it there."""
    from matplotlib.figure import Figure

    if follows(track):
        fig = Figure(figsize=(11, 5.4))
        still = _Scene(fig.add_subplot(1, 2, 1, projection="3d"), track, follow=True)
        _whole_path(fig.add_subplot(1, 2, 2, projection="3d"), track)
        fig.text(0.5, 0.02, DRIFT_NOTE, ha="center", fontsize=8)
    else:
        fig = Figure(figsize=FIGSIZE_IN)
        still = _Scene(fig.add_subplot(projection="3d"), track, follow=False)
    still.draw(len(track["t"]) - 1)
    return fig


def render(track: dict[str, np.ndarray], gif: Path | None, png: Path | None, *, fps: float = 10.0,
           speed: float = 1.0, max_frames: int = 600, progress=None, workers: int | None = None) -> int:
    """Write the animation (one frame per 1/fps s of playback, `speed` x real time) and the still.
    Returns the number of animation frames written."""
    if gif is not None:
        return write_gif(track, gif, fps=fps, speed=speed, max_frames=max_frames, workers=workers,
                         progress=progress, still=png)
    if png is not None:
        still_figure(track).savefig(png, dpi=100)
    return 0


def view_main(argv: list[str]) -> int:
    ap = ArgumentParser(prog="quadhil view", description="3D animation (GIF) and still (PNG) of a flight directory")
    ap.add_argument("dir", help="a run directory (holding flight.csv) or a flight CSV file")
    ap.add_argument("--fps", type=float, default=10.0, help="animation frames per second (default 10)")
    ap.add_argument("--speed", type=float, default=2.0, help="playback speed, x real time (default 2)")
    ap.add_argument("--max-frames", type=int, default=600, help="cap on animation frames (default 600)")
    ap.add_argument("--out", help="directory for view.gif and view.png (default: DIR)")
    ap.add_argument("--still-only", action="store_true", help="write only the PNG still")
    args = ap.parse_args(argv)
    if args.fps <= 0 or args.speed <= 0 or args.max_frames < 1:
        raise InputError("--fps, --speed and --max-frames must be positive")
    src = Path(args.dir)
    csv = src / "flight.csv" if src.is_dir() else src
    if not csv.exists():
        raise InputError("no flight.csv here (give a `quadhil run` directory or a flight CSV)", where=str(src))
    out = Path(args.out) if args.out else (src if src.is_dir() else src.parent)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:   # a file in the path, no permission
        raise InputError(f"cannot create the output directory: {exc.strerror}", where=str(out)) from None
    track = load_track(csv)
    from quadhil.progress import Progress

    prog = Progress("view", unit="frames")
    n = render(track, None if args.still_only else out / "view.gif", out / "view.png", fps=args.fps,
               speed=args.speed, max_frames=args.max_frames, progress=prog.update)
    prog.done()
    if not args.still_only:
        print(f"{out / 'view.gif'} ({n} frames)")
    print(out / "view.png")
    return 0
