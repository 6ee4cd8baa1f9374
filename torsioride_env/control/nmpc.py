"""``nmpc`` and ``nmpc_preview``: causal long-horizon semi-active MPC on the environment's bilinear discrete model.

Units: SI (s, m, rad, N m, N m s/rad); accelerations m/s^2.  Sign conventions of
:mod:`torsioride_env.simulate` (a bar's damper torque is +Ct x its rotation rate).

Every control step t, for every vehicle:

1. **State.**  ``sensors`` track: the Kalman filter of ``lqg`` (:class:`torsioride_env.control.observer.KalmanState`,
   told the applied damping) gives the mechanical state ``[q, qd]`` and the terrain elevation
   under each tire ``z``.  ``state`` track (the oracle): ``[q, qd]`` from the observation, and
   the terrain elevation under each tire reconstructed from the last control step: the
   observed state against the model's prediction from the previous state with the terrain at
   zero, least squares over the 4 tire elevations held over the step (rate 0) (over a 10 ms
   step the elevation and the rate act on the axle through the same tire force: only their
   combination is observable, and the elevation held at that combination reproduces it).  The
   ISO filter states, which neither source gives, are advanced on the model (previous state,
   the applied damping, the terrain predicted then) and the mechanical part replaced by the new
   estimate.
2. **Road ahead** (causal): the elevation under each tire held over the horizon, rate 0.
   ``nmpc_preview``: the rear tires run in the front tracks, ``z_r(t + s) =
   z_f(t + s - tau)``, ``tau = wheelbase / v``; over the first ``tau`` of the horizon the rear
   elevations are the rear estimate now plus the change of the front estimate since the front
   tire was where the rear one is, ``z_r(t) + zf_hat(t + s - tau) - zf_hat(t - tau)`` (the
   filter's history, linear interpolation, rate the slope; the increment, since absolute
   elevations are not observable and each tire's estimate carries its own offset), held beyond.
3. **Plan.**  Minimise over the commanded damping ``cmd_k`` (k = 0 .. H-1) of every link in
   ``[Ct_min, Ct_max]`` the horizon cost of :mod:`torsioride_env.control.horizon` on the
   environment's exact discrete model (``DiscreteRide`` with Ct_min inside, ``n_sub`` internal
   steps per control period, the implicit mean-rate damper, tire lift-off, the first-order
   actuator lag from the applied damping now):

       J = (1/H) sum_k [ sum_a wts_a a_w,a(t + k + 1)^2 + w_travel sum_b max(0, |theta_b| - r_travel)^2 ]
           + (w_terminal / (H h)) [x_H; z]' P [x_H; z]

   (the last term only where :data:`W_TERMINAL` > 0: the value of ``lqg``'s LQR, P from the CARE
   on the model with the terrain shaping filter, of the state at the horizon's end with the
   elevations held, per second, divided by the control period h to the units of the stage sum;
   the constant z' P_zz z is dropped), ``theta_b`` the bar rotations (the model has no end stops; the penalty keeps the plan
   inside ``r_travel`` = :data:`TRAVEL_SHARE` of the end-stop clearance).  L-BFGS-B (scipy) with
   the box, at most ``iterations`` iterations, in the scaled variables u = (cmd - Ct_min) /
   (Ct_max - Ct_min), warm-started from the previous plan shifted by one step (its last command
   repeated); the first plan starts from the applied damping.
4. **Act.**  The first command of the plan is sent; the Kalman filter is told it.

Horizon and iterations per set-up: :data:`SETTINGS` (tuned on the terrains 20000+, docs).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from torsioride_env.control.base import Controller
from torsioride_env.control.face import ct_bounds, env_config
from torsioride_env.params import load_end_stops, load_params
from torsioride_env import terrain
from torsioride_env.control.lqr import CLIPPED_LQR_RHO, comfort_lqr_terrain
from torsioride_env.control.observer import KalmanState, OracleState
from torsioride_env.simulate import ContinuousRide, DiscreteRide
from torsioride_env.terrain import kmh_to_ms

from . import horizon as hz

#: (horizon in control steps, L-BFGS-B iterations per control step) by suspended axle(s)
SETTINGS = {"front": (60, 15), "rear": (60, 15), "both": (60, 15)}
#: weight of the travel penalty ((m/s^2)^2 per rad^2 beyond r_travel)
W_TRAVEL = 1e4
#: r_travel as a share of the end-stop clearance
TRAVEL_SHARE = 0.85


#: weight of the terminal cost: the LQR value of the state at the horizon's end (0: none)
W_TERMINAL = {"front": 1.0, "rear": 0.3, "both": 0.0}


def _shaping_rate(cfg) -> float:
    """The terrain shaping filter's rate a = 2 pi v n_min (1/s) of torsioride_env.control.observer."""
    rough = cfg.roughness
    spec = rough if isinstance(rough, terrain.TerrainSpec) else terrain.TerrainSpec.of(load_params(cfg.load), rough)
    return 2 * np.pi * terrain.kmh_to_ms(cfg.speed_kmh) * spec.n_min


class NMPC(Controller):
    """Causal semi-active MPC on the exact discrete model (module docstring)."""

    obs_mode = None  # any: the Kalman filter on "sensors", the observation on "state"

    def __init__(self, env, horizon: int | None = None, iterations: int | None = None, preview: bool = False,
                 w_travel: float = W_TRAVEL, travel_share: float = TRAVEL_SHARE, kernel: bool | None = None,
                 w_terminal: float | None = None):
        u = env_config(env)
        cfg, m = u.config, u.model
        self.name = "nmpc_preview" if preview else "nmpc"
        H0, it0 = SETTINGS[cfg.axle]
        self.H = int(horizon or H0)
        self.iterations = int(iterations or it0)
        self.preview = bool(preview)
        self.track = cfg.obs_mode
        self.obs_mode = None
        self.kernel = kernel
        links = tuple(u.links)
        self.bars = np.array([2 * i + s for i in links for s in (0, 1)])
        self.nl = len(links)
        self.lo, self.hi = ct_bounds(env)
        self.span = self.hi - self.lo
        self.to_action, self.to_ct = u.ct_to_action, u.action_to_ct
        self.lag = tuple(float(v) for v in cfg.lag_weights)
        self.n_sub = int(cfg.steps_per_control)
        self.h = float(cfg.control_period)
        ct_base = m.ct_bar.copy()
        ct_base[self.bars] = np.repeat(self.lo, 2)
        d = DiscreteRide.build(m, cfg.dt, ct_base)
        self.hm = hz.HorizonModel.build(d, self.bars)
        self.nm = self.hm.nm
        self.n = m.n
        if cfg.end_stops:
            es = load_end_stops()
            clear = np.array([getattr(es, f"clearance_{'f' if b < 4 else 'r'}") for b in self.bars], float)
            if cfg.stop_clearance is not None:
                clear[:] = cfg.stop_clearance
            self.travel = (float(w_travel), float(travel_share * clear.min()))
        else:
            self.travel = (0.0, 0.0)
        self.c_idx = np.array([list(u.obs_names).index(f"damping_link{i + 1}") for i in links])
        if self.track == "sensors":
            self.src = KalmanState(env)
            self.src.full = True
        else:
            self.src = OracleState(env)
            # tire elevations held over a control step -> state: columns of the step's affine map
            self._zmap = None
        self.w_terminal = float(W_TERMINAL[cfg.axle] if w_terminal is None else w_terminal)
        self.terminal = None
        if self.w_terminal > 0:
            cr = ContinuousRide.build(m)
            P = comfort_lqr_terrain(cr, self.bars, CLIPPED_LQR_RHO[cfg.axle], _shaping_rate(cfg))[3]
            nx = cr.A.shape[0]
            idx = self.hm.idx
            sc = self.w_terminal / self.h  # the LQR value (per s) in units of the stage cost (per control step)
            self.terminal = (np.ascontiguousarray(sc * P[np.ix_(idx, idx)]), 2.0 * sc * P[idx, nx:nx + 4])
        if preview:
            self.tau = float(load_params(cfg.load).wheelbase) / kmh_to_ms(cfg.speed_kmh)
            self.D = int(np.ceil(self.tau / self.h)) + 2  # history length (control steps)
        self.reset()

    def describe(self):
        d = {"name": self.name, "obs_mode": self.track, "horizon_steps": self.H, "horizon_s": self.H * self.h,
             "iterations": self.iterations, "w_travel": self.travel[0], "r_travel_rad": self.travel[1],
             "w_terminal": self.w_terminal, "kernel": hz.resolve_kernel(self.kernel, hz.HAVE_KERNEL)}
        if self.preview:
            d["preview_s"] = self.tau
        return d

    def reset(self):
        self.src.reset()
        self.x = None  # model state (N, ns) at the last control instant
        self.plan = None  # (N, H, nl) commanded damping
        self.a = None  # applied damping (lag state) (N, nl)
        self.c_prev = None  # mean applied damping of the last step (N, nl)
        self.z_prev = None  # terrain elevations assumed over the last step (N, 4)
        self.zhist = None  # (D, N, 2) front elevation estimates, newest last

    # ------------------------------------------------------------------ pieces
    def _terrain_state_track(self, xm):
        """Tire elevations (N, 4) held over the last step that best explain the observed
        mechanical state ``xm`` (N, nm) (module docstring, 1)."""
        N = xm.shape[0]
        hm = self.hm
        w = np.zeros((5, self.n_sub + 1, 8))
        for t in range(4):
            w[1 + t, :, t] = 1.0
        out = np.empty((N, 4))
        for i in range(N):  # (row by row: a vehicle's result does not depend on the batch)
            x = np.zeros((5, hm.ns))
            x[0] = self.x[i]
            y = hz.advance(hm, x, w, np.tile(self.c_prev[i] - self.lo, (5, 1)))[:, :self.nm]
            out[i] = np.linalg.lstsq((y[1:]).T, xm[i] - y[0], rcond=None)[0]
        return out

    def _road(self, z, i):
        """Terrain samples (T + 1, 8) over the horizon of vehicle i (held; preview on the rear)."""
        T = self.H * self.n_sub
        w = np.zeros((T + 1, 8))
        w[:, :4] = z[i]
        if self.preview:
            dt = self.h / self.n_sub
            ts = np.arange(T + 1) * dt - self.tau  # times of the rear samples in the front history (s, 0 = now)
            hist = self.zhist[:, i, :]  # (D, 2), newest (time 0) last
            th = (np.arange(self.D) - (self.D - 1)) * self.h
            for j in range(2):  # the rear's estimate now plus the front track's change since it was there
                zf = np.interp(np.minimum(ts, 0.0), th, hist[:, j])
                zr = z[i, 2 + j] + (zf - zf[0])
                w[:, 2 + j] = zr
                rate = np.gradient(zr, dt)
                rate[ts >= 0.0] = 0.0
                w[:, 6 + j] = rate
        return w

    def _solve(self, x0, w, a0, u0):
        hm = self.hm
        inp = hm.inputs(w)
        span, lo = self.span, self.lo
        H, nl = self.H, self.nl

        term = None if self.terminal is None else (self.terminal[0], self.terminal[1] @ w[-1, :4])

        def fun(uv):
            cmd = lo + uv.reshape(H, nl) * span
            J, g, _ = hz.cost_grad(hm, inp, x0, cmd, a0, lo, self.lag, self.n_sub, self.travel, kernel=self.kernel,
                                   terminal=term)
            return J, (g * span).ravel()

        r = minimize(fun, u0.ravel(), jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * u0.size,
                     options=dict(maxiter=self.iterations, maxfun=2 * self.iterations + 5, ftol=1e-12, gtol=1e-12,
                                  maxcor=10))
        return np.clip(r.x, 0.0, 1.0).reshape(H, nl)

    # ------------------------------------------------------------------ the law
    def __call__(self, obs):
        obs = np.asarray(obs, float)
        rows = obs.reshape(-1, obs.shape[-1])
        N = rows.shape[0]
        est = np.asarray(self.src(rows), float).reshape(N, -1)
        xm = est[:, :self.nm]
        first = self.x is None or self.x.shape[0] != N
        if self.track == "sensors":
            z = est[:, self.nm:self.nm + 4]
        else:  # the elevations of the last step, held
            z = np.zeros((N, 4)) if first else self._terrain_state_track(xm)
        if first:
            self.a = self.lo + (rows[:, self.c_idx] + 1.0) * 0.5 * self.span
            x = np.zeros((N, self.hm.ns))
        else:  # the filter states advanced on the model over the last step
            wp = np.zeros((N, self.n_sub + 1, 8))
            wp[:, :, :4] = (self.z_prev if self.track == "sensors" else z)[:, None, :]
            x = np.concatenate([hz.advance(self.hm, self.x[i:i + 1], wp[i:i + 1], self.c_prev[i:i + 1] - self.lo)
                                for i in range(N)])
        x[:, :self.nm] = xm
        if self.preview:
            zf = z[:, :2]
            self.zhist = (np.repeat(zf[None], self.D, axis=0) if first or self.zhist is None
                          else np.concatenate([self.zhist[1:], zf[None]]))
        if first or self.plan is None:
            u0 = np.tile(((self.a - self.lo) / self.span)[:, None, :], (1, self.H, 1))
        else:
            u0 = np.concatenate([self.plan[:, 1:], self.plan[:, -1:]], axis=1)
        u0 = np.clip(u0, 0.0, 1.0)
        plan = np.empty_like(u0)
        xr = np.ascontiguousarray(x)
        for i in range(N):
            plan[i] = self._solve(xr[i], self._road(z, i), self.a[i], u0[i])
        self.plan = plan
        cmd = self.lo + plan[:, 0] * self.span
        lm, le = self.lag
        self.c_prev = cmd + (self.a - cmd) * lm
        self.a = cmd + (self.a - cmd) * le
        self.x, self.z_prev = x, z
        self.src.commanded(cmd)
        act = self.to_action(cmd)
        return act.reshape(obs.shape[:-1] + (-1,))
