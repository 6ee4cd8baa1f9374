"""rgb_array rendering of TorsioRideEnv (matplotlib Agg): pitch plane, roll plane, seat traces."""

from __future__ import annotations

import numpy as np

_EXAG = 10.0  # rotations and deflections drawn 10x


def render_frame(env) -> np.ndarray:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    vs = env.vehicle_state()  # the public face only
    p = env.model.params
    q = vs["q"]  # m, rad
    fig = Figure(figsize=(6.4, 3.6), dpi=100)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    # pitch plane (side view): chassis as a bar between the axles, x forward to the right
    xf, xr = -p.cg_x, -p.wheelbase - p.cg_x
    th = _EXAG * q["theta_s"]  # positive: nose down
    zc = 1.0 + _EXAG * q["z_s"]
    xs = np.array([xr - 0.5, xf + 0.5])
    ax1.plot(xs, zc - th * xs, lw=6, color="tab:blue")
    for x0, zk in ((xf, "z_uf"), (xr, "z_ur")):
        zu = 0.4 + _EXAG * q[zk]
        ax1.add_patch(matplotlib.patches.Circle((x0, zu), 0.35, fill=False, lw=2))
        ax1.plot([x0, x0], [zu, zc - th * x0], color="gray", lw=1)
    ax1.set_xlim(xr - 1.2, xf + 1.2); ax1.set_ylim(-0.2, 2.0); ax1.set_aspect("equal")
    ax1.set_title(f"pitch plane (x{_EXAG:g})  t={vs['episode_time']:.2f} s", fontsize=8)
    # roll plane (rear view), front axle
    ph = _EXAG * q["phi_s"]
    ys = np.array([-1.2, 1.2])
    ax2.plot(ys, zc + ph * ys, lw=6, color="tab:blue")
    pu = _EXAG * q["phi_uf"]
    ax2.plot(ys * 0.9, 0.4 + _EXAG * q["z_uf"] + pu * ys * 0.9, lw=3, color="k")
    txt = "\n".join(f"Ct link{i + 1}: {c:8.0f} N m s/rad" for i, c in zip(env.links, vs["ct_applied"]))
    acc = vs["seat_acc"]
    txt += f"\nseat acc x,y,z: {acc[0]:+.2f} {acc[1]:+.2f} {acc[2]:+.2f} m/s2"
    ax2.text(-1.9, 1.95, txt, fontsize=6, va="top", family="monospace")
    ax2.set_xlim(-2.0, 2.0); ax2.set_ylim(-0.2, 2.0); ax2.set_aspect("equal")
    ax2.set_title("roll plane, front axle", fontsize=8)
    for a in (ax1, ax2):
        a.tick_params(labelsize=6)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    return img
