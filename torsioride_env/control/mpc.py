"""Causal semi-active MPC: a box QP per control step, solved by OSQP.

Units: SI (s, rad, N m, N m s/rad).  Sign convention of :mod:`torsioride_env.simulate`: the
damper torque of a bar is +Ct x its rotation rate ``r`` (``T = Ct r``), so a damper dissipates
when ``T r >= 0``.

Formulation
-----------
Design model: the linear ride model with the nominal damping inside (``ContinuousRide``, the
design model of ``clipped_lqr``), mechanical state ``x = [q, qd]`` (2n), extra bar torques ``u``
(relative to the nominal damper torque ``Ct_nom r``) as inputs, discretised by zero-order hold
over the control period ``Tc``: ``x+ = A x + B u``.  ``K`` (nb x 2n) is the LQR gain of
``clipped_lqr`` (comfort weight = the env's reward 1.96 a_wx^2 + 1.96 a_wy^2 + a_wz^2, effort
``rho |u|^2``, the [q, qd] columns).  By the LQR identity (completion of squares),

    int_0^tN (comfort + rho |u|^2) dt + x(tN)^T P x(tN) = x0^T P x0 + rho int_0^tN |u + K x|^2 dt,

so the comfort-and-effort cost over the horizon plus the LQR value at its end is minimised by
minimising the deviation from the LQR request, which the MPC does on the control grid::

    min_c  sum_{k<N} |u_k + K x_k|^2,   u_k = (c_k - Ct_nom) r_k  per bar,   c_k in [Ct_min, Ct_max]

with ``c_k`` the damping of each link (one value for both bars of a link, as the env applies
it).  The torque is bounded by the passivity of the current rates: ``Ct_min r <= T <= Ct_max r``
per bar, linear in the decision for the measured ``r_0``; for k >= 1 the rates ``r_k`` are those
predicted by the previous step's solution (shifted by one; at the start the free response),
so every QP is a box QP in N nl variables (always feasible).  With ``N = 1`` the problem is
separable per link and its solution is ``clip(T.r / r.r, Ct_min, Ct_max)`` with the LQR request
``T = Ct_nom r - K x``: exactly ``clipped_lqr`` (test).  The prediction for k >= 1 is an
approximation (rates frozen at the previous prediction): the MPC is a causal controller, with
no knowledge of the terrain ahead (the prediction assumes zero terrain input).

The Markov blocks ``K A^m B`` and ``K A^k`` are built once; per step only the rate-dependent
diagonal scalings change, and OSQP is updated with the new values (same sparsity) and warm
started from the shifted previous solution.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from torsioride_env.control.base import Controller
from torsioride_env.control.face import ct_bounds, env_config
from torsioride_env.control.lqr import (
    CLIPPED_LQR_RHO,
    comfort_lqr_gain,
    comfort_lqr_gain_terrain,
)
from torsioride_env.control.observer import state_source
from torsioride_env.simulate import ContinuousRide, zoh

#: default horizon (control steps) per axle set-up and track: the best of N = 1, 2, 3, 5 on the
#: tuning terrains 20000-20003 (4 x 30 s, unloaded; no evaluation terrain), a tie going to the
#: shorter one (``python benchmarks/tune_mpc.py``, docs/agents.md "Yardsticks").  N = 1 is the law
#: itself (lqg on sensors, clipped_lqr on state); the longer horizons changed A(8) by -0.31 ..
#: +0.74 % against it there, so where N = 1 won the MPC *is* that law.
HORIZONS = {("front", "sensors"): 1, ("front", "state"): 1, ("rear", "sensors"): 1, ("rear", "state"): 3,
            ("both", "sensors"): 5, ("both", "state"): 5}
#: the horizon of a set-up without an entry above
HORIZON = 3


class _Plan:
    """Matrices of one MPC design, shared by the vehicles of a batch (built once).

    Decision ``z`` (N nl): the scaled commanded damping of each link at each step of the horizon,
    ``c_cmd,k = Ct_nom + span z_k``.  With the actuator lag modelled (``lag``: (weight of the
    previous damping in a step's mean, at its end), the env's first-order actuator), the applied
    damping is ``c_k = (1 - lm) c_cmd,k + lm a_(k-1)``, ``a_k = (1 - le) c_cmd,k + le a_(k-1)``,
    ``a_(-1)`` the applied damping observed now; without it ``c_k = c_cmd,k``."""

    def __init__(self, model, links, lo, hi, Tc: float, horizon: int, rho: float, lag=(0.0, 0.0),
                 discount: float = 1.0, terrain_pole: float | None = None):
        self.model, self.N = model, int(horizon)
        bars = np.array([2 * i + s for i in links for s in (0, 1)])
        nl, nb, N = len(links), len(bars), int(horizon)
        self.nl, self.nb = nl, nb
        cr = ContinuousRide.build(model, filters=False)  # nominal damping inside (clipped_lqr's design)
        n2 = 2 * model.n
        Ac, Bc = cr.A, cr.B[:, 8 + bars]
        if terrain_pole is None:
            self.K = comfort_lqr_gain(ContinuousRide.build(model), bars, rho)[:, :n2]  # [q, qd] columns
        else:  # lqg's design: the model with the observer's terrain states z' = -a z (x = [q, qd, z])
            Kf = comfort_lqr_gain_terrain(ContinuousRide.build(model), bars, rho, terrain_pole)
            self.K = np.hstack([Kf[:, :n2], Kf[:, -4:]])
            a = float(terrain_pole)
            Ac = np.block([[cr.A, cr.B[:, :4] - a * cr.B[:, 4:8]], [np.zeros((4, n2)), -a * np.eye(4)]])
            Bc = np.vstack([Bc, np.zeros((4, len(bars)))])
            n2 += 4
        A, B = zoh(Ac, Bc, Tc)
        self.A, self.B = A, B
        self.Jr = np.zeros((len(bars), n2))
        self.Jr[:, model.n:2 * model.n] = model.Jt[bars]  # bar rates r = Jr x
        self.ct_nom = model.ct_bar[bars[::2]].copy()
        self.lo, self.hi, self.span = lo, hi, hi - lo
        AP = [np.eye(n2)]
        for _ in range(N):
            AP.append(A @ AP[-1])
        # condensed prediction over u_all = [u_0 .. u_{N-1}] (extra bar torques): deviations
        # d = u + K x = dx x0 + Gd u_all, bar rates r_k = Jr x_k = rx x0 + Gr u_all
        self.dx = np.vstack([self.K @ AP[k] for k in range(N)])
        self.rx = np.vstack([self.Jr @ AP[k] for k in range(N)])
        Gd, Gr = np.eye(N * nb), np.zeros((N * nb, N * nb))
        for k in range(N):
            for j in range(k):
                Gd[k * nb:(k + 1) * nb, j * nb:(j + 1) * nb] = self.K @ AP[k - 1 - j] @ B
                Gr[k * nb:(k + 1) * nb, j * nb:(j + 1) * nb] = self.Jr @ AP[k - 1 - j] @ B
        self.Gd, self.Gr = Gd, Gr
        # stage weights discount^k of the deviation terms (1: the cost of the module docstring)
        wk = np.repeat(float(discount) ** (0.5 * np.arange(N)), nb)
        self.Wd = wk[:, None]
        # applied damping c (N nl) = Lz z + Lc_nom (ct_nom tiled) + la (observed applied damping)
        lm, le = (float(v) for v in lag)
        Lp = np.zeros((N, N))
        for k in range(N):
            Lp[k, k] = 1.0 - lm
            for j in range(k):
                Lp[k, j] = lm * (1.0 - le) * le ** (k - 1 - j)
        lp = np.array([lm * le ** k for k in range(N)])
        self.Lz = np.kron(Lp, np.eye(nl)) * np.tile(self.span, N)[None, :]
        self.c_nom_part = np.kron(Lp, np.eye(nl)) @ np.tile(self.ct_nom, N) - np.tile(self.ct_nom, N)
        self.la = np.kron(lp[:, None], np.eye(nl))  # (N nl, nl)
        self.lagged = lm > 0
        nv = N * nl
        self.nv = nv
        rows, cols = np.triu_indices(nv)
        order = np.lexsort((rows, cols))  # CSC order of the dense upper triangle
        self.P_rows, self.P_cols = rows[order], cols[order]
        self.P_pattern = sp.csc_matrix((np.ones(len(rows)), (self.P_rows, self.P_cols)), shape=(nv, nv))
        self.Aeye = sp.eye(nv, format="csc")
        self.z_lo = np.tile((lo - self.ct_nom) / self.span, N)
        self.z_hi = np.tile((hi - self.ct_nom) / self.span, N)

    def qp(self, x0: np.ndarray, rates: np.ndarray, c_app: np.ndarray):
        """(P, q) of the scaled QP at state x0 with bar rates (N, nb) (measured now, predicted
        after), and the affine map z -> u_all = Uz z + u0."""
        N, nl, nb = self.N, self.nl, self.nb
        E = np.zeros((N * nb, N * nl))  # u_k = E_k (c_k - Ct_nom): each link's two bar rates
        li = np.repeat(np.arange(nl), 2)
        for k in range(N):
            E[k * nb + np.arange(nb), k * nl + li] = rates[k]
        dlt0 = self.c_nom_part + (self.la @ c_app if self.lagged else 0.0)
        Uz, u0 = E @ self.Lz, E @ dlt0
        G = self.Wd * (self.Gd @ Uz)
        h = self.Wd[:, 0] * (self.dx @ x0 + self.Gd @ u0)
        P = G.T @ G
        sc = 1.0 / max(np.abs(np.diag(P)).max(), 1e-300)
        return P * sc, (G.T @ h) * sc, Uz, u0


class _Vehicle:
    """The OSQP problem and the warm start / predicted rates of one vehicle."""

    def __init__(self, plan: _Plan, eps: float):
        import osqp

        self.plan = plan
        self.solver = osqp.OSQP()
        self.solver.setup(P=plan.P_pattern.copy(), q=np.zeros(plan.nv), A=plan.Aeye, l=plan.z_lo, u=plan.z_hi,
                          verbose=False, warm_starting=True, polishing=False, eps_abs=eps, eps_rel=eps,
                          max_iter=20000)  # (polishing prints to stdout even when not verbose)
        self.z = None
        self.r_pred = None
        self.iters = 0

    def step(self, x0: np.ndarray, r0: np.ndarray, c_app: np.ndarray) -> np.ndarray:
        pl = self.plan
        N, nl = pl.N, pl.nl
        if self.r_pred is None:  # free response of the design model
            future = (pl.rx @ x0).reshape(N, pl.nb)[1:]
        else:  # the previous prediction, shifted by one step
            future = np.vstack([self.r_pred[2:], self.r_pred[-1:]])[:N - 1]
        rates = np.vstack([r0[None], future])
        P, q, Uz, u0 = pl.qp(x0, rates, c_app)
        self.solver.update(Px=P[pl.P_rows, pl.P_cols], q=q)
        if self.z is not None and N > 1:
            self.solver.warm_start(x=np.concatenate([self.z[nl:], self.z[-nl:]]))
        res = self.solver.solve(raise_error=False)
        self.iters += res.info.iter
        z = res.x if res.x is not None and np.all(np.isfinite(res.x)) else np.zeros(pl.nv)
        z = np.clip(z, pl.z_lo, pl.z_hi)
        self.z = z
        self.r_pred = ((pl.rx @ x0) + pl.Gr @ (Uz @ z + u0)).reshape(N, pl.nb)
        return pl.ct_nom + z[:nl] * pl.span  # commanded damping of each link at this step


class SemiActiveMPC(Controller):
    """Causal semi-active MPC (module docstring) on either track: the oracle state decoded from
    the ``state`` observation, or on ``sensors`` the Kalman filter of :mod:`torsioride_env.control.observer`.

    ``horizon``: N control steps (default :data:`HORIZONS` of the set-up and track; N = 1 with
    ``lag=False`` is clipped_lqr, or lqg on the sensors track); ``rho``: the LQR effort
    weight (default ``CLIPPED_LQR_RHO`` of the set-up); ``eps``: OSQP's absolute and relative
    tolerance; ``lag``: model the env's first-order actuator in the prediction (measured worse,
    off by default); ``discount``: weight discount^k of the k-th deviation term (1 = the cost above).
    ``step_seconds`` accumulates the wall time per vehicle step (``time_per_step()``)."""

    obs_mode = None  # any track

    def __init__(self, env, horizon: int | None = None, rho: float | None = None, eps: float = 1e-8, lag: bool = False,
                 discount: float = 1.0):
        u = env_config(env)
        lo, hi = ct_bounds(env)
        self.src = state_source(env)
        self.track = self.src.track
        if horizon is None:
            horizon = HORIZONS.get((u.config.axle, self.track), HORIZON)
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a positive integer (control steps), got {horizon!r}")
        axle = u.config.axle
        self.rho = float(CLIPPED_LQR_RHO[axle] if rho is None else rho)
        if not self.rho > 0:
            raise ValueError(f"rho must be > 0, got {rho!r}")
        self.horizon, self.eps = int(horizon), float(eps)
        m = u.model
        cfg = u.config
        self.lag = bool(lag) and cfg.actuator_lag > 0
        lag_c = (0.0, 0.0)
        if self.lag:  # the env's first-order actuator (TorsioRideEnv, Action Space)
            le = float(np.exp(-cfg.control_period / cfg.actuator_lag))
            lag_c = (cfg.actuator_lag / cfg.control_period * (1.0 - le), le)
        tp = None
        if self.track == "sensors":  # the observer's terrain states too (lqg's design)
            tp = self.src.a_c
            self.src.full = True
        self.plan = _Plan(m, tuple(u.links), lo, hi, cfg.control_period, self.horizon, self.rho, lag_c,
                          discount, tp)
        self.name = "mpc"
        names = list(u.obs_names)
        self.c_idx = np.array([names.index(f"damping_link{i + 1}") for i in tuple(u.links)])  # applied damping
        self.lo, self.hi = lo, hi
        self.vehicles: list[_Vehicle] = []
        self.step_seconds, self.steps = 0.0, 0

    def describe(self):
        return {"name": self.name, "obs_mode": self.track, "horizon": self.horizon, "rho": self.rho, "lag": self.lag,
                "seconds_per_step": self.time_per_step()}

    def reset(self):
        self.vehicles = []
        self.src.reset()

    def to_ct(self, action) -> np.ndarray:
        """Commanded damping (N m s/rad) of environment actions (the env's affine map)."""
        return self.lo + (np.clip(np.asarray(action, float), -1.0, 1.0) + 1.0) * 0.5 * (self.hi - self.lo)

    def time_per_step(self) -> float | None:
        return self.step_seconds / self.steps if self.steps else None

    def __call__(self, obs):
        obs = np.asarray(obs, dtype=float)
        rows = obs.reshape(-1, obs.shape[-1])
        while len(self.vehicles) < len(rows):
            self.vehicles.append(_Vehicle(self.plan, self.eps))
        t0 = time.perf_counter()
        x = self.src(rows)
        c_app = self.lo + (rows[:, self.c_idx] + 1.0) * 0.5 * (self.hi - self.lo)  # (obs: like the action)
        ct = np.array([v.step(xi, self.plan.Jr @ xi, ci) for v, xi, ci in zip(self.vehicles, x, c_app)])
        self.src.commanded(ct)
        self.step_seconds += time.perf_counter() - t0
        self.steps += len(rows)
        a = np.clip(2.0 * (ct - self.lo) / (self.hi - self.lo) - 1.0, -1.0, 1.0).astype(np.float32)
        return a.reshape(obs.shape[:-1] + (self.plan.nl,))
