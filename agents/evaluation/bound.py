"""Non-causal yardstick: the best damping schedule found with the terrain known in advance.

Units: SI (s, m, rad, N m, N m s/rad); accelerations m/s^2.  Sign conventions are those of
:mod:`torsioride_env.simulate` (the damper torque of a bar is +Ct x its rotation rate in ``tau``).

Problem
-------
Given the whole terrain record of an episode and the state at its start, choose the applied
torsional damping ``Ct[k, l]`` of every suspended link ``l`` for every control step ``k``
(both bars of a link get the same value, as in the environment) within ``[Ct_min_l, Ct_max_l]``
to minimise the episode's ISO comfort cost, exactly the environment's::

    J = (1 / K) sum_k (1.4 a_wx,k)^2 + (1.4 a_wy,k)^2 + a_wz,k^2      (a_v^2;  A(8) = a8(1) sqrt(J))

with ``a_w,k`` the ISO-weighted seat accelerations (Wd, Wd, Wk) at the control instants ``k``
= 1 .. K of the episode (``-J K`` is the sum of the episode's comfort rewards for ``a_ref = 1``).

The dynamics are the environment's discrete model, step for step: the matrices of
:class:`torsioride_env.simulate.DiscreteRide` built with ``Ct_min`` inside on the suspended bars,
``n_sub`` internal steps of ``dt`` per control period, terrain inputs held at the mean of the
samples at each internal step's ends, the implicit mean-rate damper torque
``tau = dC (I - G dC)^-1 r`` with ``dC = Ct - Ct_min``, and the explicit tire lift-off force
``f_lift = max(-F, 0)`` from the start-of-step tire force (eq. 19 of the paper), as in
``DiscreteRide.step`` and ``torsioride_env.envs`` (its core module).  The gradient is exact (an adjoint sweep through the
same recursion; the lift-off switch is differentiated where it is smooth, i.e. almost
everywhere) and the box is handled by L-BFGS-B (scipy).

What it is, what it is not
--------------------------
* The applied damping is optimised directly, ignoring the actuator lag: any lagged command
  sequence applies damping in the same box, so this is a relaxation of the environment's task.
  Replayed in the environment with ``actuator_lag=0`` the schedule reproduces the optimised
  A(8) (test); with the default lag :func:`lagged_actions` inverts the first-order lag (clipped
  to the action range), an achievable schedule whose A(8) is reported separately.
* The problem is non-convex (the damper torque is bilinear in damping and rate), so L-BFGS-B
  finds a local optimum: the result is **the best non-causal schedule found**, an upper bound on
  the true non-causal optimum, not a proven lower bound.  :func:`solve_bound` starts from several
  schedules (passive, Ct_min, Ct_max and any given ones, e.g. a causal controller's applied
  damping); started from a controller's schedule it can only improve on that controller, and the
  spread of the local optima over the starts is reported (``BoundResult.starts``) as the evidence
  of the optimality gap.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from torsioride_env import iso2631
from torsioride_env.control.face import ct_bounds, env_config
from torsioride_env.control.horizon import HorizonModel, cost_grad, lag_apply  # noqa: F401 (the lag with its adjoint below)
from torsioride_env.model import RideModel
from torsioride_env.simulate import DiscreteRide

#: comfort weights of a_wx^2, a_wy^2, a_wz^2 (the environment's reward: 1.4^2, 1.4^2, 1)
COMFORT_WEIGHTS = iso2631.COMFORT_WEIGHTS
#: ISO 2631-1 daily exposure of the environment's A(8), h
EXPOSURE_H = 4.0
#: internal steps advanced between two checks of the tire forces (forward)
LIFT_CHUNK = 8


@dataclass(frozen=True, eq=False)
class BoundProblem:
    """One episode's data and the step matrices (pure data; see :func:`make_problem`)."""

    d: DiscreteRide
    bars: np.ndarray  # suspended bars, link-major (nb,)
    ct_min: np.ndarray  # (nl,) N m s/rad
    ct_max: np.ndarray
    n_sub: int  # internal steps per control period
    K: int  # control steps of the episode
    x0: np.ndarray  # state at the episode start (ns,)
    gw: np.ndarray  # (K n_sub, ns) held-terrain part of each internal step
    rw: np.ndarray  # (K n_sub, nb) its part of the mean bar rates
    Fw: np.ndarray  # (K n_sub, 4) static + terrain part of the start-of-step tire forces
    Ab: np.ndarray  # (ns + nb + 4, ns): x -> [Phi x, mean bar rates, tire forces]
    GtB: np.ndarray  # (ns, nb) state response to the bar torques
    GtBT: np.ndarray  # (nb, ns)
    G: np.ndarray  # (nb, nb) bar-rate response to bar torque
    Gl: np.ndarray  # (ns, 4)
    GlR: np.ndarray  # (nb, 4) bar-rate response to the lift-off force
    PR: np.ndarray  # (ns, ns + nb) = [Phi^T | R1^T] (adjoint)
    Cw: np.ndarray  # (3, ns) weighted seat accelerations x, y, z
    wts: np.ndarray  # (3,) comfort weights
    a8_factor: float = field(default=float(iso2631.a8(1.0, EXPOSURE_H)))

    @property
    def nl(self) -> int:
        return len(self.ct_min)

    @property
    def nb(self) -> int:
        return len(self.bars)


def _discrete(model_or_d, bars, ct_min, dt):
    """The env's matrices: Ct_min inside on the suspended bars (a given DiscreteRide is checked)."""
    if isinstance(model_or_d, DiscreteRide):
        d = model_or_d
        cb = d.cont.ct_base[bars]
        if not np.allclose(cb, np.repeat(ct_min, 2), rtol=1e-12, atol=0.0):
            raise ValueError("the DiscreteRide must be built with ct_base = Ct_min on the suspended bars "
                             f"(has {cb.tolist()}, Ct_min {np.repeat(ct_min, 2).tolist()})")
        if abs(d.dt - dt) > 1e-12 * dt:
            raise ValueError(f"DiscreteRide has dt={d.dt}, the problem dt={dt}")
        return d
    if not isinstance(model_or_d, RideModel):
        raise TypeError(f"expected a RideModel or DiscreteRide, got {type(model_or_d).__name__}")
    ct_base = model_or_d.ct_bar.copy()
    ct_base[bars] = np.repeat(ct_min, 2)
    return DiscreteRide.build(model_or_d, dt, ct_base)


def make_problem(model_or_d, links, ct_bounds, record, dt: float, control_period: float, x0,
                 weights=COMFORT_WEIGHTS) -> BoundProblem:
    """Pure set-up of one episode.

    ``model_or_d``: a :class:`RideModel` (the matrices are built) or a :class:`DiscreteRide` built with
    Ct_min on the suspended bars; ``links``: suspended link indices (0..3); ``ct_bounds``:
    (Ct_min, Ct_max) per link, N m s/rad; ``record``: the episode's terrain samples at ``dt``, an
    object with ``z``, ``zdot`` (T, 4) or an array (T, 8) ``[z, zdot]``, T = K n_sub + 1, the first
    sample at the episode start; ``x0``: the state (ns,) at the episode start (e.g. after the
    environment's pre-roll)."""
    links = tuple(int(i) for i in links)
    bars = np.array([2 * i + s for i in links for s in (0, 1)])
    ct_min, ct_max = (np.broadcast_to(np.asarray(c, float), (len(links),)).copy() for c in ct_bounds)
    if not (np.all(ct_min >= 0) and np.all(ct_max > ct_min)):
        raise ValueError(f"need 0 <= Ct_min < Ct_max per link, got {ct_min.tolist()}, {ct_max.tolist()}")
    ratio = control_period / dt
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * ratio:
        raise ValueError(f"control_period ({control_period}) must be a positive integer multiple of dt ({dt})")
    w = np.hstack([record.z, record.zdot]) if hasattr(record, "z") else np.asarray(record, float)
    if w.ndim != 2 or w.shape[1] != 8 or (w.shape[0] - 1) % n_sub or w.shape[0] < n_sub + 1:
        raise ValueError(f"terrain samples must be (K n_sub + 1, 8) with n_sub={n_sub}, got {w.shape}")
    d = _discrete(model_or_d, bars, ct_min, dt)
    ns = d.ns
    x0 = np.asarray(x0, float)
    if x0.shape != (ns,):
        raise ValueError(f"x0 must have shape ({ns},), got {x0.shape}")
    K = (w.shape[0] - 1) // n_sub
    wh = 0.5 * (w[1:] + w[:-1])
    bro = d.bar_rot[bars]
    GtB = d.Gt[:, bars]
    R1 = (bro @ d.Phi - bro) / dt
    Cw = d.filter_out[:3]
    return BoundProblem(
        d=d, bars=bars, ct_min=ct_min, ct_max=ct_max, n_sub=n_sub, K=K, x0=x0.copy(),
        gw=wh @ d.Gw.T, rw=wh @ (bro @ d.Gw / dt).T, Fw=d.F0 + w[:-1] @ d.tire_force_w.T,
        Ab=np.ascontiguousarray(np.vstack([d.Phi, R1, d.tire_force_x])), GtB=np.ascontiguousarray(GtB),
        GtBT=np.ascontiguousarray(GtB.T), G=bro @ GtB / dt, Gl=d.Gl, GlR=bro @ d.Gl / dt,
        PR=np.ascontiguousarray(np.hstack([d.Phi.T, R1.T])), Cw=np.ascontiguousarray(Cw),
        wts=np.asarray(weights, float))


# ---------------------------------------------------------------------------------- model sweeps
def _bar_damping(P: BoundProblem, ct: np.ndarray) -> np.ndarray:
    """(K, nl) applied damping -> (K, nb) damping above Ct_min (both bars of a link)."""
    ct = np.asarray(ct, float).reshape(P.K, P.nl)
    return np.repeat(ct - P.ct_min, 2, axis=1)


def _step_matrices(P: BoundProblem, dC: np.ndarray) -> dict:
    """Per control step k: W_k^-1, V_k = (I - G^T D_k)^-1, M1_k = W_k^-1 R1 (mechanical columns)
    and U_k = Gt D_k, so that a step without lift-off is s = M1_k x + W_k^-1 rw, x+ = Phi x + gw + U_k s."""
    eye = np.eye(P.nb)
    Winv = np.linalg.inv(eye[None] - P.G[None] * dC[:, None, :])
    Vinv = np.linalg.inv(eye[None] - P.G.T[None] * dC[:, None, :])
    nm = 2 * P.d.model.n
    R1m = P.Ab[P.d.ns:P.d.ns + P.nb, :nm]
    return dict(Winv=Winv, Vinv=Vinv, M1=np.matmul(Winv, R1m), U=P.GtB[None] * dC[:, None, :], nm=nm)


def _lift_step(P, x, i, k, mats):
    """One internal step with the tire lift-off test (the general step of DiscreteRide.step)."""
    ns, nb = P.d.ns, P.nb
    z = P.Ab @ x
    F = z[ns + nb:] + P.Fw[i]
    y = z[:ns] + P.gw[i]
    r = z[ns:ns + nb] + P.rw[i]
    neg = F < 0.0
    if neg.any():  # tire(s) off the ground: the force cancelling the tension (eq. 19)
        fl = np.where(neg, -F, 0.0)
        y += P.Gl @ fl
        r += P.GlR @ fl
    s = mats["Winv"][k] @ r
    return y + mats["U"][k] @ s, s, (neg if neg.any() else None)


def forward(P: BoundProblem, ct: np.ndarray, keep: bool = False) -> dict:
    """Run the episode under the applied damping ``ct`` (K, nl).  Returns ``J`` (a_v^2), ``A8``,
    ``a_w`` (K, 3) the weighted seat accelerations x, y, z at the control instants, ``lift_steps``;
    with ``keep`` also what :func:`gradient` needs.

    Steps without lift-off use the per-control-step matrices of :func:`_step_matrices` (the same
    algebra); the tire forces are checked afterwards over the whole run and the run is repeated
    from the first step with a tensile tire force with the general step (:func:`_lift_step`)."""
    dC = _bar_damping(P, ct)
    mats = _step_matrices(P, dC)
    ns, nb, n_sub, nm = P.d.ns, P.nb, P.n_sub, mats["nm"]
    T = P.K * n_sub
    ks = np.repeat(np.arange(P.K), n_sub)
    c = np.einsum("kab,kb->ka", mats["Winv"][ks], P.rw)  # W_k^-1 rw_i
    Xa = np.empty((T + 1, ns))
    S = np.empty((T, nb))
    Xa[0] = P.x0
    Phi, gw, M1, U = P.d.Phi, P.gw, list(mats["M1"]), list(mats["U"])
    ksl = ks.tolist()
    Ctf = P.d.tire_force_x
    lifted = {}
    i0 = 0
    while i0 < T:  # chunks of LIFT_CHUNK steps, checked for tensile tire forces after each
        i1 = min(T, i0 + LIFT_CHUNK)
        x = Xa[i0]
        for i in range(i0, i1):
            k = ksl[i]
            s = M1[k] @ x[:nm]
            s += c[i]
            S[i] = s
            x = Phi @ x
            x += gw[i]
            x += U[k] @ s
            Xa[i + 1] = x
        F = Xa[i0:i1] @ Ctf.T + P.Fw[i0:i1]
        bad = np.nonzero((F < 0.0).any(axis=1))[0]
        if not len(bad):
            i0 = i1
            continue
        i = i0 + int(bad[0])  # redo this step with the lift-off force, continue from the next
        Xa[i + 1], S[i], lifted[i] = _lift_step(P, Xa[i], i, ks[i], mats)
        i0 = i + 1
    X = Xa[n_sub::n_sub]
    if not np.all(np.isfinite(X)):
        raise FloatingPointError("bound: the schedule produced a non-finite state")
    aw = X @ P.Cw.T
    J = float(np.mean(aw * aw @ P.wts))
    out = dict(J=J, A8=float(P.a8_factor * np.sqrt(J)), a_w=aw, lift_steps=len(lifted))
    if keep:
        out.update(X=X, S=S, lifted=lifted, dC=dC, mats=mats, ks=ks)
    return out


def gradient(P: BoundProblem, fw: dict) -> np.ndarray:
    """dJ/dCt (K, nl) by the adjoint of :func:`forward` (``fw`` from ``forward(..., keep=True)``).

    Per internal step, with lam = dJ/dx+ (push-through identities, W = I - G D, D = diag dC):
    mu = Gt^T lam, nu = (I - G^T D)^-1 mu, dJ/dD += s nu, and without lift-off
    dJ/dx = Phi^T lam + M1^T U^T lam (= Phi^T lam + R1^T D nu); on a step with a tire off the
    ground also - Ctf^T diag(F < 0) (Gl^T lam + (W^-1 GlR)^T U^T lam)."""
    X, S, lifted, mats, ks = fw["X"], fw["S"], fw["lifted"], fw["mats"], fw["ks"]
    ns, nb, n_sub, K = P.d.ns, P.nb, P.n_sub, P.K
    nm = mats["nm"]
    T = K * n_sub
    gx = (2.0 / K) * ((X @ P.Cw.T) * P.wts) @ P.Cw  # dJ/dx at each control instant (K, ns)
    Lam = np.empty((T, ns))  # Lam[i] = dJ/dx_{i+1}
    PhiT, M1, U = np.ascontiguousarray(P.d.Phi.T), list(mats["M1"]), list(mats["U"])
    ksl = ks.tolist()
    lam = np.zeros(ns)
    for i in range(T - 1, -1, -1):
        if (i + 1) % n_sub == 0:
            lam = lam + gx[(i + 1) // n_sub - 1]
        Lam[i] = lam
        k = ksl[i]
        w = lam @ U[k]
        lam_new = PhiT @ lam
        lam_new[:nm] += w @ M1[k]
        neg = lifted.get(i)
        if neg is not None:
            q = P.Gl.T @ lam + (mats["Winv"][k] @ P.GlR).T @ w
            lam_new -= P.d.tire_force_x.T @ (neg * q)
        lam = lam_new
    nu = np.einsum("kab,kb->ka", mats["Vinv"][ks], Lam @ P.GtB)
    g = (S * nu).reshape(K, n_sub, nb).sum(axis=1)
    return g.reshape(K, P.nl, 2).sum(axis=2)


# ---------------------------------------------------------------------------------- optimisation
@dataclass(frozen=True)
class BoundResult:
    """The best schedule found (``ct``: applied damping (K, nl), N m s/rad) and its figures."""

    ct: np.ndarray
    A8: float
    J: float
    start: str  # name of the start that gave it
    starts: dict  # name -> {"A8_start", "A8", "iterations", "evaluations", "seconds", "message"}
    seconds: float
    lift_steps: int

    def as_dict(self) -> dict:
        return {"A8": self.A8, "a_v": float(np.sqrt(self.J)), "start": self.start, "starts": self.starts,
                "seconds": self.seconds, "lift_steps": self.lift_steps}


def _run_lbfgs(P: BoundProblem, ct0: np.ndarray, maxiter: int, time_limit: float, ftol: float):
    """One L-BFGS-B run in the scaled variables u = (Ct - Ct_min) / (Ct_max - Ct_min) in [0, 1]."""
    span = P.ct_max - P.ct_min
    u0 = np.clip((np.asarray(ct0, float).reshape(P.K, P.nl) - P.ct_min) / span, 0.0, 1.0)
    t0 = time.perf_counter()
    n_eval = [0]

    def fun(u):
        ct = P.ct_min + u.reshape(P.K, P.nl) * span
        fw = forward(P, ct, keep=True)
        n_eval[0] += 1
        return fw["J"], (gradient(P, fw) * span).ravel()

    def stop(intermediate_result):  # time budget (scipy >= 1.11: raising StopIteration ends the run)
        if time.perf_counter() - t0 > time_limit:
            raise StopIteration

    r = minimize(fun, u0.ravel(), jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * u0.size, callback=stop,
                 options=dict(maxiter=maxiter, ftol=ftol, gtol=1e-12, maxcor=20))
    ct = P.ct_min + np.clip(r.x, 0.0, 1.0).reshape(P.K, P.nl) * span
    return ct, dict(iterations=int(r.nit), evaluations=n_eval[0], seconds=time.perf_counter() - t0,
                    message=str(r.message))


def solve_bound(P: BoundProblem, starts: dict | None = None, maxiter: int = 400, time_limit: float = 60.0,
                ftol: float = 1e-10, default_starts: bool = True, progress=None) -> BoundResult:
    """Best schedule over several L-BFGS-B starts.

    ``starts``: extra named initial schedules (K, nl) of applied damping (e.g. a causal
    controller's, so that the result cannot be worse than it); ``default_starts`` adds the
    constant Ct_min, Ct_max and the nominal mid-point of each link (Ct = sqrt(Ct_min Ct_max),
    the nominal value for the default symmetric range).  ``time_limit``: seconds per start.
    ``progress``: a callable receiving one line of text per start (e.g. ``print``)."""
    t0 = time.perf_counter()
    cands = dict(starts or {})
    if default_starts:
        cands.setdefault("geometric_mid", np.tile(np.sqrt(P.ct_min * P.ct_max), (P.K, 1)))
        cands.setdefault("ct_min", np.tile(P.ct_min, (P.K, 1)))
        cands.setdefault("ct_max", np.tile(P.ct_max, (P.K, 1)))
    if not cands:
        raise ValueError("no start schedule")
    best, report = None, {}
    for name, ct0 in cands.items():
        a8_start = forward(P, np.clip(ct0, P.ct_min, P.ct_max))["A8"]
        ct, info = _run_lbfgs(P, ct0, maxiter, time_limit, ftol)
        fw = forward(P, ct)
        report[name] = {"A8_start": float(a8_start), "A8": float(fw["A8"]), **info}
        if progress is not None:
            progress(f"  bound start {name:<14} A8 {a8_start:.4f} -> {fw['A8']:.4f} m/s^2 "
                     f"({info['iterations']} it, {info['seconds']:.1f} s)")
        if best is None or fw["J"] < best[1]["J"]:
            best = (name, fw, ct)
    name, fw, ct = best
    return BoundResult(ct=ct, A8=float(fw["A8"]), J=fw["J"], start=name, starts=report,
                       seconds=time.perf_counter() - t0, lift_steps=fw["lift_steps"])


# ---------------------------------------------------------------------------------- the environment
def lag_constants(cfg) -> tuple[float, float]:
    """(weight of the previous damping in the step's mean, at the step's end) of the first-order
    actuator: the environment's own (``RideConfig.lag_weights``)."""
    return cfg.lag_weights


def problem_from_env(env, seed: int) -> tuple[BoundProblem, dict]:
    """Reset ``env`` (a single TorsioRide-v0) with ``seed`` and set up that episode's problem."""
    env.reset(seed=int(seed))
    u = env_config(env)
    lo, hi = ct_bounds(env)
    cfg = u.config
    W, x0 = env.unwrapped.simulation_inputs()
    g = cfg.steps_per_control
    k0 = cfg.preroll_steps * g
    rec = W[k0:k0 + cfg.episode_steps * g + 1]
    P = make_problem(u.model, tuple(u.links), (lo, hi), rec, cfg.dt, cfg.control_period, x0)
    return P, u


def lagged_actions(ct_target: np.ndarray, ct_min, ct_max, ct_init, lag_mean: float, lag_end: float):
    """Actions in [-1, 1] (K, nl) whose lagged applied damping follows ``ct_target`` (K, nl) as
    closely as the action range allows: the first-order lag inverted step by step, clipped.
    Returns (actions, applied damping (K, nl) they produce)."""
    ct_target = np.asarray(ct_target, float)
    c = np.asarray(ct_init, float).copy()
    cmds, applied = np.empty_like(ct_target), np.empty_like(ct_target)
    for k, tgt in enumerate(ct_target):
        cmd = (tgt - lag_mean * c) / (1.0 - lag_mean) if lag_mean else tgt
        cmd = np.clip(cmd, ct_min, ct_max)
        applied[k] = cmd + (c - cmd) * lag_mean
        c = cmd + (c - cmd) * lag_end
        cmds[k] = cmd
    act = np.clip(2.0 * (cmds - ct_min) / (ct_max - ct_min) - 1.0, -1.0, 1.0)
    return act.astype(np.float32), applied


class ScheduleController:
    """Plays a fixed action sequence (K, nl), or one per vehicle (N, K, nl) for a vector env:
    the replay of a non-causal schedule through ``agents.evaluation.episodes.run_episodes``."""

    name = "bound"
    obs_mode = None

    def __init__(self, actions: np.ndarray):
        self.actions = np.asarray(actions, np.float32)
        self.k = 0

    def reset(self):
        self.k = 0

    def __call__(self, obs):
        obs = np.asarray(obs)
        a = self.actions
        k = min(self.k, a.shape[-2] - 1)  # (the vector env's autoreset step reads one more action)
        self.k += 1
        out = a[..., k, :]
        return np.broadcast_to(out, obs.shape[:-1] + out.shape[-1:]).copy()

    def describe(self):
        return {"name": self.name, "steps": int(self.actions.shape[-2])}


def applied_damping(env, controller, seed: int) -> tuple[np.ndarray, float]:
    """Run ``controller`` for one episode of the single env ``env`` on terrain ``seed``; return
    the damping it applied, averaged over each control step as the physics uses it (K, nl), and
    the episode's A(8).  Public interface only (``ct_from_action``, ``info['ct_applied']``)."""
    u = env.unwrapped
    lm, _ = lag_constants(u.config)
    if hasattr(controller, "reset"):
        controller.reset()
    obs, info = env.reset(seed=int(seed))
    c_prev = np.asarray(info["ct_applied"], float)
    out, done = [], False
    while not done:
        a = np.asarray(controller(obs), np.float32)
        c_cmd = u.ct_from_action(a)
        out.append(c_cmd + (c_prev - c_cmd) * lm)
        obs, _, term, trunc, info = env.step(a)
        c_prev = np.asarray(info["ct_applied"], float)
        done = term or trunc
    return np.array(out), float(info["A8"])


# ---------------------------------------------------------------------------------- commands through the lag
def lag_adjoint(g: np.ndarray, lag_mean: float, lag_end: float) -> np.ndarray:
    """dJ/dcmd (K, nl) from dJ/d(applied) ``g`` (K, nl): the transpose of :func:`torsioride_env.control.horizon.lag_apply`."""
    out = np.empty_like(g)
    p = np.zeros(g.shape[1])  # dJ/d(lag state at the end of step k)
    for k in range(len(g) - 1, -1, -1):
        out[k] = (1.0 - lag_mean) * g[k] + (1.0 - lag_end) * p
        p = lag_mean * g[k] + lag_end * p
    return out


#: iteration cap of the commanded-schedule search per start (evaluate.py's bound)
COMMAND_MAXITER = 1000
#: it stops once J fell by at most this share over its last 10 iterations (the convergence test)
COMMAND_RTOL = 1e-3
#: the last-10 relative change at or below which a start is reported ``converged``
CONVERGED_RTOL = 1e-3
#: L-BFGS-B's projected-gradient tolerance (max norm, J per unit of the scaled command)
COMMAND_PGTOL = 1e-12


def horizon_problem(P: BoundProblem):
    """The episode of ``P`` as a :class:`torsioride_env.control.horizon.HorizonModel` with its
    terrain inputs and reduced start state (the same recursion; the compiled kernel when built)."""
    m = HorizonModel.build(P.d, P.bars, P.wts)
    inp = (np.ascontiguousarray(P.gw[:, m.idx]), np.ascontiguousarray(P.rw), np.ascontiguousarray(P.Fw))
    return m, inp, m.reduce_state(P.x0)


def solve_commands(P: BoundProblem, starts: dict, c0, lag, maxiter: int = COMMAND_MAXITER,
                   rtol: float = COMMAND_RTOL, pgtol: float = COMMAND_PGTOL, kernel: bool | None = None) -> dict:
    """Best *commanded* schedule (K, nl) over L-BFGS-B runs from the named command schedules
    ``starts`` (e.g. the realised commands of the best causal controllers on this terrain), with the
    env's actuator lag ``lag`` = (lag_mean, lag_end) in the model, so that the schedule is exactly
    what the env applies when replayed.

    Each run stops on counts and tests only, never on time, so the result depends on nothing but
    the inputs: at ``maxiter`` iterations, when J fell by at most ``rtol`` (relative) over its last
    10 iterations, or at L-BFGS-B's own tests (projected-gradient max norm ``pgtol``, relative
    reduction 1e-15).  L-BFGS-B descends monotonically, so the result is never worse on the model
    than its best start.  Returns ``cmd``, ``J``, ``A8`` (the model's), ``start`` and per start
    ``A8_start``, ``A8``, ``iterations``, ``evaluations``, ``seconds`` (informative), the
    projected-gradient norm at the end (``pg_norm`` (2-norm) and ``pg_max``, J per unit of the
    scaled command, 0 at a stationary point), the relative decrease of J over its last 10
    iterations (``last10_rel``), ``converged`` (``last10_rel <= CONVERGED_RTOL``), ``stop`` (which
    test ended it) and ``message``: the optimality evidence."""
    span = P.ct_max - P.ct_min
    lm, le = (float(v) for v in lag)
    m, inp, x0 = horizon_problem(P)
    c0 = np.asarray(c0, float)
    best, report = None, {}
    for name, cmd0 in starts.items():
        u0 = np.clip((np.asarray(cmd0, float).reshape(P.K, P.nl) - P.ct_min) / span, 0.0, 1.0).ravel()
        hist, t0, n_eval = [], time.perf_counter(), [0]
        why = ["lbfgsb"]

        def fun(u):
            cmd = P.ct_min + u.reshape(P.K, P.nl) * span
            J, g, _ = cost_grad(m, inp, x0, cmd, c0, P.ct_min, (lm, le), P.n_sub, kernel=kernel)
            n_eval[0] += 1
            return J, (g * span).ravel()

        def stop(intermediate_result):
            hist.append(float(intermediate_result.fun))
            if len(hist) > 10 and (hist[-11] - hist[-1]) <= rtol * hist[-1]:
                why[0] = "last10"
                raise StopIteration

        J0 = fun(u0)[0]
        r = minimize(fun, u0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * u0.size, callback=stop,
                     options=dict(maxiter=maxiter, maxfun=10 * maxiter, ftol=1e-15, gtol=pgtol, maxcor=20))
        if why[0] == "lbfgsb" and int(r.nit) >= maxiter:
            why[0] = "maxiter"
        u = np.clip(r.x, 0.0, 1.0)
        J, g = fun(u)
        pg = np.where((u <= 0.0) & (g > 0) | (u >= 1.0) & (g < 0), 0.0, g)
        last10 = (hist[-11] - hist[-1]) / hist[-1] if len(hist) > 10 else None
        cmd = P.ct_min + u.reshape(P.K, P.nl) * span
        a8 = float(P.a8_factor * np.sqrt(J))
        report[name] = {"A8_start": float(P.a8_factor * np.sqrt(J0)), "A8": a8, "iterations": len(hist),
                        "evaluations": n_eval[0], "seconds": time.perf_counter() - t0,
                        "pg_norm": float(np.linalg.norm(pg)), "pg_max": float(np.abs(pg).max()),
                        "last10_rel": last10, "converged": bool(last10 is not None and last10 <= CONVERGED_RTOL),
                        "stop": why[0], "message": str(r.message)}
        if best is None or J < best[1]:
            best = (name, J, cmd)
    name, J, cmd = best
    return {"cmd": cmd, "J": J, "A8": float(P.a8_factor * np.sqrt(J)), "start": name, "starts": report}
