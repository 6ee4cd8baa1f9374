"""Forward and adjoint sweep of the environment's discrete ride model over a horizon of control steps.

Units: SI (s, m, rad, N, N m, N m s/rad); accelerations m/s^2.  Sign conventions of
:mod:`torsioride_env.simulate` (a bar's damper torque is +Ct x its rotation rate; tire forces
upward on the axle, tensile = negative).

Model (the environment's, step for step; :class:`torsioride_env.simulate.DiscreteRide` built with
``Ct_min`` inside on the suspended bars, ``n_sub`` internal steps of ``dt`` per control period):
for internal step i of control step k,

    F_i     = Ctf x_i + Fw_i                          start-of-step tire forces (static + dynamic)
    fl_i    = max(-F_i, 0)                            lift-off force (a tire cannot pull)
    r_i     = R1 x_i + rw_i + GlR fl_i                mean bar rates without the extra damping
    s_i     = (I - G D_k)^-1 r_i                      mean bar rates (implicit mean-rate damper)
    x_{i+1} = Phi x_i + gw_i + Gl fl_i + GtB D_k s_i

with ``D_k = diag(c_k - Ct_min)`` (both bars of a link, link-major bar order) and the applied
damping through the first-order actuator from the commanded ``cmd_k``:
``c_k = cmd_k + (a_k - cmd_k) lag_mean``, ``a_{k+1} = cmd_k + (a_k - cmd_k) lag_end``, ``a_0`` the
applied damping at the horizon start (``RideConfig.lag_weights``).  The terrain enters through
``gw, rw, Fw`` (:meth:`HorizonModel.inputs`: samples held at the mean of each step's ends for the
dynamics, the start-of-step sample for the tire force).  Cost at the control instants
``i = n_sub (k + 1)``, k = 0 .. H-1:

    J = (1/H) sum_k [ sum_a wts_a (Cw_a x)^2 + w_travel sum_b max(0, |Rot_b x| - r_travel)^2 ]
        + (1/H) (x_T' Pt x_T + qt' x_T)          (optional terminal cost of the state at the end)

(``wts`` = 1.4^2, 1.4^2, 1 on the ISO-weighted seat accelerations x, y, z: the first term is the
environment's a_v^2; the second an optional penalty on the bar rotations beyond ``r_travel`` rad).
The gradient dJ/dcmd is the exact adjoint of the recursion (the lift-off switch differentiated
where it is smooth).

The state is reduced to what the cost needs: the mechanical coordinates and the ISO filter states
the weighted x, y, z outputs depend on (the closure of ``Cw``'s columns under ``Phi``); the other
filter states (roll, pitch, the band-limited outputs) influence nothing here, so the reduction is
exact.  :func:`cost_grad` runs the compiled kernel ``_horizon.c`` when it is built, else the same
recursion in numpy (``kernel=False`` or ``TORSIORIDE_KERNEL=0`` forces numpy); the two agree to
rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from torsioride_env import iso2631
from torsioride_env.envs._kernel import resolve_kernel
from torsioride_env.simulate import DiscreteRide

try:  # the optional compiled kernel
    from . import _horizon
except ImportError:  # pragma: no cover - depends on the build
    _horizon = None

#: the compiled kernel is built
HAVE_KERNEL = _horizon is not None


@dataclass(frozen=True, eq=False)
class HorizonModel:
    """The step matrices on the reduced state (module docstring); ``idx``: the kept indices of the
    DiscreteRide state."""

    idx: np.ndarray
    nm: int  # mechanical states (first nm of the reduced state)
    bars: np.ndarray  # suspended bars (nb,), link-major
    dt: float
    Phi: np.ndarray
    R1: np.ndarray  # (nb, nm)
    GtB: np.ndarray  # (ns, nb)
    G: np.ndarray  # (nb, nb)
    Ctf: np.ndarray  # (4, nm)
    Gl: np.ndarray  # (ns, 4)
    GlR: np.ndarray  # (nb, 4)
    Cw: np.ndarray  # (3, ns)
    wts: np.ndarray  # (3,)
    Rot: np.ndarray  # (nb, nm) bar rotations
    Gw: np.ndarray  # (ns, 8) response to the held terrain input [z, zdot]
    RGw: np.ndarray  # (nb, 8) its share of the mean bar rates
    F0: np.ndarray  # (4,) static tire loads, N
    Ftw: np.ndarray  # (4, 8) tire forces of the terrain input

    @property
    def ns(self) -> int:
        return self.Phi.shape[0]

    @property
    def nb(self) -> int:
        return len(self.bars)

    @property
    def mats(self) -> tuple:
        return (self.Phi, self.R1, self.GtB, self.G, self.Ctf, self.Gl, self.GlR, self.Cw, self.wts, self.Rot,
                self._T["Phi"], self._T["R1"], self._T["GtB"])

    @property
    def _T(self) -> dict:
        t = self.__dict__.get("_transposes")
        if t is None:
            t = {k: _c(getattr(self, k).T) for k in ("Phi", "R1", "GtB")}
            object.__setattr__(self, "_transposes", t)
        return t

    @classmethod
    def build(cls, d: DiscreteRide, bars, weights=iso2631.COMFORT_WEIGHTS, reduce: bool = True) -> "HorizonModel":
        """From the env's DiscreteRide (Ct_min inside on ``bars``)."""
        bars = np.asarray(bars, int)
        nm = 2 * d.model.n
        ns_full = d.ns
        if np.abs(d.Phi[:nm, nm:]).max(initial=0.0) != 0.0:
            raise ValueError("the mechanical states must not depend on the filter states")
        Cw_full = d.filter_out[:3]
        if reduce:
            keep = set(range(nm)) | set(np.nonzero(np.abs(Cw_full).sum(axis=0))[0].tolist())
            grew = True
            while grew:
                new = set(np.nonzero(np.abs(d.Phi[sorted(keep)]).sum(axis=0))[0].tolist()) - keep
                grew = bool(new)
                keep |= new
            idx = np.array(sorted(keep))
        else:
            idx = np.arange(ns_full)
        bro = d.bar_rot[bars][:, idx]
        Phi = d.Phi[np.ix_(idx, idx)]
        GtB = d.Gt[idx][:, bars]
        R1 = ((bro @ Phi - bro) / d.dt)[:, :nm]
        Gw = d.Gw[idx]
        return cls(idx=idx, nm=nm, bars=bars, dt=float(d.dt), Phi=_c(Phi), R1=_c(R1), GtB=_c(GtB),
                   G=_c(bro @ GtB / d.dt), Ctf=_c(d.tire_force_x[:, idx][:, :nm]), Gl=_c(d.Gl[idx]),
                   GlR=_c(bro @ d.Gl[idx] / d.dt), Cw=_c(Cw_full[:, idx]), wts=np.asarray(weights, float).copy(),
                   Rot=_c(bro[:, :nm]), Gw=_c(Gw), RGw=_c(bro @ Gw / d.dt), F0=np.asarray(d.F0, float).copy(),
                   Ftw=_c(d.tire_force_w))

    def reduce_state(self, x_full: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(x_full, float)[..., self.idx])

    def inputs(self, w: np.ndarray) -> tuple:
        """(gw (T, ns), rw (T, nb), Fw (T, 4)) of the terrain samples ``w`` (T + 1, 8) = [z, zdot]
        at the internal steps' ends (the first at the horizon start)."""
        w = np.asarray(w, float)
        wh = 0.5 * (w[1:] + w[:-1])
        return (_c(wh @ self.Gw.T), _c(wh @ self.RGw.T), _c(self.F0 + w[:-1] @ self.Ftw.T))


def _c(a):
    return np.ascontiguousarray(a, dtype=np.float64)


def lag_apply(cmd, c0, lag_mean: float, lag_end: float) -> np.ndarray:
    """Applied damping (H, nl), the mean over each control step as the env's physics uses it, of
    the commanded damping ``cmd`` (H, nl) through the env's first-order actuator from the applied
    damping ``c0`` (``RideConfig.lag_weights``; (0, 0): no lag), N m s/rad."""
    cmd = np.asarray(cmd, float)
    out = np.empty_like(cmd)
    a = np.asarray(c0, float).copy()
    for k in range(len(cmd)):
        out[k] = cmd[k] + (a - cmd[k]) * lag_mean
        a = cmd[k] + (a - cmd[k]) * lag_end
    return out


def lag_end_state(cmd, c0, lag_end: float) -> np.ndarray:
    """Applied damping at the end of the commands ``cmd`` (H, nl) from ``c0``."""
    a = np.asarray(c0, float).copy()
    for c in np.asarray(cmd, float):
        a = c + (a - c) * lag_end
    return a


def cost_grad(m: HorizonModel, inp: tuple, x0, cmd, c0, ct_min, lag, n_sub: int, travel=(0.0, 0.0),
              grad: bool = True, kernel: bool | None = None, terminal: tuple | None = None):
    """``(J, dJ/dcmd (H, nl) or None, lift_steps)`` of the commands ``cmd`` (H, nl), N m s/rad
    (module docstring); ``inp`` from :meth:`HorizonModel.inputs` for ``H n_sub`` internal steps;
    ``x0`` the reduced state; ``lag`` = (lag_mean, lag_end); ``travel`` = (w_travel, r_travel);
    ``terminal`` = (Pt (ns, ns) symmetric, qt (ns,)): the terminal cost (x_T' Pt x_T + qt' x_T) / H
    of the state at the horizon's end, added to J."""
    cmd = _c(cmd)
    H, nl = cmd.shape
    if resolve_kernel(kernel, HAVE_KERNEL):
        prm = np.concatenate([[lag[0], lag[1], travel[0], travel[1], n_sub, 1.0 if grad else 0.0],
                              np.asarray(ct_min, float)])
        g = np.empty((H, nl))
        extra = () if terminal is None else (_c(terminal[0]), _c(terminal[1]))
        J, nlift = _horizon.cost_grad(m.mats, tuple(_c(a) for a in inp), _c(x0), cmd, _c(c0), prm, g, *extra)
        return J, (g if grad else None), int(nlift)
    return _cost_grad_numpy(m, inp, np.asarray(x0, float), cmd, np.asarray(c0, float), np.asarray(ct_min, float),
                            lag, int(n_sub), travel, grad, terminal)


def _cost_grad_numpy(m, inp, x0, cmd, c0, ct_min, lag, n_sub, travel, grad, terminal=None):
    gw, rw, Fw = inp
    H, nl = cmd.shape
    nb, ns, nm = m.nb, m.ns, m.nm
    T = H * n_sub
    lm, le = float(lag[0]), float(lag[1])
    wt, rt = float(travel[0]), float(travel[1])
    dC = np.maximum(lag_apply(cmd, c0, lm, le) - ct_min, 0.0)  # (H, nl)
    dB = np.repeat(dC, 2, axis=1)  # (H, nb)
    eye = np.eye(nb)
    Winv = np.linalg.inv(eye[None] - m.G[None] * dB[:, None, :])
    X = np.empty((T + 1, ns))
    S = np.empty((T, nb))
    X[0] = x0
    lifted = {}
    Phim, Phif = m.Phi[:nm, :nm], m.Phi[nm:]
    J = 0.0
    x = x0
    for i in range(T):
        k = i // n_sub
        xm = x[:nm]
        F = m.Ctf @ xm + Fw[i]
        y = np.concatenate([Phim @ xm, Phif @ x]) + gw[i]
        r = m.R1 @ xm + rw[i]
        if (F < 0.0).any():
            fl = np.where(F < 0.0, -F, 0.0)
            y += m.Gl @ fl
            r += m.GlR @ fl
            lifted[i] = F < 0.0
        s = Winv[k] @ r
        S[i] = s
        y += m.GtB @ (dB[k] * s)
        X[i + 1] = x = y
    Xc = X[n_sub::n_sub]
    aw = Xc @ m.Cw.T
    J = float(np.sum(aw * aw @ m.wts))
    if wt > 0.0:
        rot = Xc[:, :nm] @ m.Rot.T
        e = np.maximum(np.abs(rot) - rt, 0.0)
        J += wt * float(np.sum(e * e))
    if terminal is not None:
        Pt, qt = terminal
        xT = X[-1]
        J += float(xT @ (Pt @ xT) + qt @ xT)
    if not np.isfinite(J):
        raise FloatingPointError("horizon: non-finite state")
    J /= H
    if not grad:
        return J, None, len(lifted)
    gx = (2.0 / H) * (aw * m.wts) @ m.Cw  # (H, ns)
    if wt > 0.0:
        gx[:, :nm] += (2.0 / H) * wt * (e * np.sign(rot)) @ m.Rot
    Vinv = np.linalg.inv(eye[None] - m.G.T[None] * dB[:, None, :])
    PhiT = np.ascontiguousarray(m.Phi.T)
    gD = np.zeros((H, nb))
    lam = np.zeros(ns) if terminal is None else (2.0 * (terminal[0] @ X[-1]) + terminal[1]) / H
    for i in range(T - 1, -1, -1):
        k = i // n_sub
        if (i + 1) % n_sub == 0:
            lam = lam + gx[k]
        nu = Vinv[k] @ (lam @ m.GtB)
        gD[k] += S[i] * nu
        dn = dB[k] * nu
        ln = PhiT @ lam
        ln[:nm] += dn @ m.R1
        neg = lifted.get(i)
        if neg is not None:
            q = lam @ m.Gl + dn @ m.GlR
            ln[:nm] -= (neg * q) @ m.Ctf
        lam = ln
    g = gD.reshape(H, nl, 2).sum(axis=2)
    out = np.empty_like(g)
    p = np.zeros(nl)
    for k in range(H - 1, -1, -1):
        out[k] = (1.0 - lm) * g[k] + (1.0 - le) * p
        p = lm * g[k] + le * p
    return J, out, len(lifted)


def advance(m: HorizonModel, x: np.ndarray, w: np.ndarray, c_mean: np.ndarray) -> np.ndarray:
    """One control step of a batch: reduced states ``x`` (N, ns), terrain samples ``w`` (N, n_sub + 1, 8),
    mean applied damping ``c_mean`` minus Ct_min per link ``dC`` (N, nl).  Returns the states (N, ns)."""
    x = np.asarray(x, float)
    dB = np.repeat(np.asarray(c_mean, float), 2, axis=1)
    Winv = np.linalg.inv(np.eye(m.nb)[None] - m.G[None] * dB[:, None, :])
    nm = m.nm
    for j in range(w.shape[1] - 1):
        w0, w1 = w[:, j], w[:, j + 1]
        wh = 0.5 * (w0 + w1)
        F = x[:, :nm] @ m.Ctf.T + m.F0 + w0 @ m.Ftw.T
        y = np.concatenate([x[:, :nm] @ m.Phi[:nm, :nm].T, x @ m.Phi[nm:].T], axis=1) + wh @ m.Gw.T
        r = x[:, :nm] @ m.R1.T + wh @ m.RGw.T
        if (F < 0.0).any():
            fl = np.maximum(-F, 0.0)
            y += fl @ m.Gl.T
            r += fl @ m.GlR.T
        s = np.einsum("nab,nb->na", Winv, r)
        x = y + (dB * s) @ m.GtB.T
    return x
