"""rgb_array rendering of TorsioRideEnv (matplotlib Agg, no pyplot): a side view of the vehicle on
the terrain, a rear view (roll plane, front axle) and the trace of the seat accelerations.

Frames are (360, 640, 3) uint8 arrays.  One figure per environment, drawn once; each frame
restores the static background (axes, ticks, labels) and redraws only the moving artists
(blitting), then copies the canvas buffer: a few ms per frame instead of a new figure
(``python benchmarks/render.py`` measures it).

Drawing conventions: x forward, z up; the side view is true to scale horizontally (m from the
front axle) and exaggerated :data:`EXAG` times vertically (terrain and vehicle alike); the
rear view exaggerates rotations and displacements :data:`EXAG` times.  The trace shows the raw
seat accelerations x, y, z (m/s^2) of the last :data:`TRACE_S` s, recorded at every control
step since the last reset (the environment pushes each step's ``seat_acc``).
"""

from __future__ import annotations

import numpy as np

from ..terrain import kmh_to_ms

EXAG = 5.0  # vertical exaggeration of the drawings
TRACE_S = 5.0  # s of seat-acceleration trace
AHEAD_M = 6.0  # m of terrain drawn ahead of the front axle
BEHIND_M = 2.0  # m of terrain drawn behind the rear axle
SIZE_IN, DPI = (6.4, 3.6), 100  # -> 640 x 360 pixels
_RIDE_H = 1.0  # m, drawn chassis height above the axles (static)
_WHEEL_R = 0.35  # m, drawn wheel radius (true scale horizontally; circles only as glyphs)
_TRACE_LIM = 3.0  # m/s^2, initial half range of the trace axis (widened when exceeded)


class _TextStamp:
    """Monospace text pasted into a frame from glyph images rendered once (FreeType renders a
    glyph in a fraction of a ms, so per-frame matplotlib text would cost more than the rest of
    the frame): printable ASCII, black on the frame's colours."""

    CHARS = "".join(chr(c) for c in range(32, 127))

    def __init__(self, size_pt: float = 6.5, dpi: int = DPI):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.w = max(1, int(round(0.61 * size_pt / 72.0 * dpi)))  # DejaVu Sans Mono advance: 0.6 em
        self.h = int(round(1.35 * size_pt / 72.0 * dpi))
        n = len(self.CHARS)
        fig = Figure(figsize=(n * self.w / dpi, self.h / dpi), dpi=dpi, facecolor="white")
        canvas = FigureCanvasAgg(fig)
        for i, ch in enumerate(self.CHARS):
            fig.text((i + 0.5) / n, 0.5, ch, ha="center", va="center", family="DejaVu Sans Mono", fontsize=size_pt)
        canvas.draw()
        rgb = np.asarray(canvas.buffer_rgba())[..., :3].astype(np.float32)
        ink = 1.0 - rgb.mean(axis=2) / 255.0  # (h, n w), 0 background .. 1 full ink
        self.atlas = ink.reshape(self.h, n, self.w).transpose(1, 0, 2).copy()  # (n, h, w)

    def paste(self, img: np.ndarray, row: int, col: int, text: str) -> None:
        """Write ``text`` into ``img`` (H, W, 3) uint8 in place, top-left corner at (row, col)."""
        idx = np.array([max(0, ord(c) - 32) if 32 <= ord(c) < 127 else 0 for c in text], dtype=np.intp)
        a = self.atlas[idx].transpose(1, 0, 2).reshape(self.h, -1)  # (h, len w)
        H, W = img.shape[:2]
        a = a[:max(0, H - row), :max(0, W - col)]
        dst = img[row:row + a.shape[0], col:col + a.shape[1]]
        dst[:] = (dst * (1.0 - a[..., None])).astype(np.uint8)


class RideRenderer:
    """The figure of one environment and its seat trace; :meth:`frame` renders the env's state
    through its public face (``vehicle_state``, ``road_profile``, ``config``, ``model``)."""

    def __init__(self, env):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle

        p = env.model.params
        self.xf, self.xr = 0.0, -p.wheelbase  # axle positions, m from the front axle
        self.cgx = p.cg_x  # CG, m from the front axle (< 0)
        self.speed = kmh_to_ms(env.config.speed_kmh)  # m/s
        n = max(2, int(round(TRACE_S / env.config.control_period)))
        self.t, self.acc, self.k = np.full(n, np.nan), np.full((n, 3), np.nan), 0
        fig = self.fig = Figure(figsize=SIZE_IN, dpi=DPI)
        self.canvas = FigureCanvasAgg(fig)
        gs = fig.add_gridspec(2, 3, height_ratios=(1.25, 1.0), left=0.07, right=0.99, bottom=0.1, top=0.93,
                              wspace=0.25, hspace=0.45)
        side, rear, tr = fig.add_subplot(gs[0, :2]), fig.add_subplot(gs[0, 2]), fig.add_subplot(gs[1, :])
        self.axes = (side, rear, tr)
        side.set_xlim(self.xr - BEHIND_M, AHEAD_M); side.set_ylim(-1.0, 2.2)
        side.set_title(f"side view (vertical x{EXAG:g}), m from the front axle", fontsize=7)
        rear.set_xlim(-2.0, 2.0); rear.set_ylim(-0.4, 2.2); rear.set_aspect("equal")
        rear.set_title(f"roll plane, front axle (x{EXAG:g})", fontsize=7)
        tr.set_xlim(-TRACE_S, 0.0); tr.set_ylim(-_TRACE_LIM, _TRACE_LIM)
        tr.set_xlabel("time before now (s)", fontsize=7, labelpad=1); tr.set_ylabel("seat acc. (m/s²)", fontsize=7)
        for a in self.axes:
            a.tick_params(labelsize=6, pad=1)
        tr.grid(alpha=0.3)
        kw = dict(animated=True)
        self.road = side.plot([], [], color="saddlebrown", lw=1.2, **kw)[0]
        self.body = side.plot([], [], lw=5, color="tab:blue", solid_capstyle="butt", **kw)[0]
        self.struts = side.plot([], [], color="gray", lw=1, **kw)[0]
        self.wheels = [side.add_patch(Circle((x, 0.0), _WHEEL_R, fill=False, lw=1.5, **kw)) for x in (self.xf, self.xr)]
        self.rbody = rear.plot([], [], lw=5, color="tab:blue", **kw)[0]
        self.raxle = rear.plot([], [], lw=2.5, color="k", **kw)[0]
        self.traces = [tr.plot([], [], lw=0.9, label=a, **kw)[0] for a in ("x", "y", "z")]
        tr.legend(loc="upper left", fontsize=6, ncols=3, frameon=False, borderaxespad=0.1)
        self.stamp, self.text = _TextStamp(), ""
        self.dynamic = [self.road, self.struts, self.body, *self.wheels, self.rbody, self.raxle, *self.traces]
        self._bg = None

    # ------------------------------------------------------------------ trace
    def reset(self) -> None:
        """A new episode: empty trace, the trace axis back to its initial range."""
        if self.axes[2].get_ylim() != (-_TRACE_LIM, _TRACE_LIM):
            self.axes[2].set_ylim(-_TRACE_LIM, _TRACE_LIM)
            self._bg = None
        self.t[:] = np.nan
        self.acc[:] = np.nan
        self.k = 0

    def record(self, t: float, seat_acc) -> None:
        """Push one control step: episode time t (s), raw seat accelerations (x, y, z first)."""
        i = self.k % len(self.t)
        self.t[i] = t
        self.acc[i] = np.asarray(seat_acc, float)[:3]
        self.k += 1

    # ------------------------------------------------------------------ drawing
    def _background(self) -> None:
        self.canvas.draw()  # static artists only (the dynamic ones are animated)
        self._bg = self.canvas.copy_from_bbox(self.fig.bbox)
        x0, _, _, y1 = self.axes[0].get_window_extent().extents  # display pixels, origin bottom left
        self._text_at = (int(self.fig.bbox.height - y1) + 3, int(x0) + 4)

    def _update(self, env) -> None:
        vs = env.vehicle_state()
        q, now = vs["q"], vs["episode_time"]
        # side view: road under the left wheels (the rear axle follows the front tracks)
        t_rel, z = env.road_profile((BEHIND_M - self.xr) / self.speed, AHEAD_M / self.speed)
        s = max(1, len(t_rel) // 250)  # ~250 points are enough for 640 pixels
        self.road.set_data(self.speed * t_rel[::s], EXAG * z[::s, 0])
        zs, th = EXAG * q["z_s"], EXAG * q["theta_s"]  # heave up, pitch positive nose down
        zc = _RIDE_H + zs
        xb = np.array([self.xr - 0.6, self.xf + 0.6])
        self.body.set_data(xb, zc - th * (xb - self.cgx))
        zu = {self.xf: EXAG * q["z_uf"] + _WHEEL_R, self.xr: EXAG * q["z_ur"] + _WHEEL_R}
        sx, sz = [], []
        for w, x0 in zip(self.wheels, (self.xf, self.xr)):
            w.center = (x0, zu[x0])
            sx += [x0, x0, np.nan]
            sz += [zu[x0], zc - th * (x0 - self.cgx), np.nan]
        self.struts.set_data(sx, sz)
        ct = "  ".join(f"{c / 1e3:5.1f}" for c in vs["ct_applied"])
        self.text = f"t = {now:6.2f} s   Ct (kN m s/rad): {ct}"
        # rear view (front axle)
        ys = np.array([-1.2, 1.2])
        self.rbody.set_data(ys, zc + EXAG * q["phi_s"] * ys)
        self.raxle.set_data(0.9 * ys, 0.4 + EXAG * q["z_uf"] + EXAG * q["phi_uf"] * 0.9 * ys)
        # trace
        order = np.argsort(np.where(np.isnan(self.t), -np.inf, self.t))
        order = order[::-1][::max(1, len(order) // 250)][::-1]  # ~250 points per trace, the newest kept
        t, acc = self.t[order] - now, self.acc[order]
        for k, line in enumerate(self.traces):
            line.set_data(t, acc[:, k])
        lim = self.axes[2].get_ylim()[1]
        peak = float(np.nanmax(np.abs(acc))) if np.isfinite(acc).any() else 0.0
        if peak > lim:  # widen the trace axis (a full redraw of the background, rarely)
            self.axes[2].set_ylim(-1.5 * peak, 1.5 * peak)
            self._bg = None

    def frame(self, env) -> np.ndarray:
        """The (360, 640, 3) uint8 frame of the env's current state."""
        self._update(env)
        if self._bg is None:
            self._background()
        self.canvas.restore_region(self._bg)
        for a in self.dynamic:
            a.axes.draw_artist(a)
        from PIL import Image  # (matplotlib's own dependency) RGBA -> RGB in C, 10x a numpy slice copy

        w, h = self.canvas.get_width_height()
        img = np.array(Image.frombuffer("RGBA", (w, h), self.canvas.buffer_rgba(), "raw", "RGBA", 0, 1).convert("RGB"))
        self.stamp.paste(img, *self._text_at, self.text)
        return img
