"""Clipped-optimal semi-active control from an LQR on the linear model: ``clipped_lqr`` (oracle
state) and ``lqg`` (the same law on the Kalman filter of the sensors track).

Units: SI; the damper torque of a bar is +Ct x its rotation rate; LQR effort weight in 1/(N m)^2.

* ``clipped_lqr`` (clipped-optimal control, Tseng & Hedrick 1994): an LQR designed on the
  linear model with the suspended bars' torques as active inputs, state cost the instantaneous
  ISO-weighted comfort 1.96 a_wx^2 + 1.96 a_wy^2 + a_wz^2 (the env's reward) and effort weight
  ``rho``; per link the damper is set to the least-squares damping of the requested total bar
  torques T = Ct_nom w - K x over its two bars, Ct = clip(T.w / w.w, Ct_min, Ct_max) (a
  non-dissipative request gives Ct_min).  It feeds back the model positions and velocities of
  the "state" observation only (not the ISO filter states, which the observation does not
  hold).  ``rho`` per set-up: :data:`CLIPPED_LQR_RHO`.  ``clipped_lqr`` is the *oracle* law
  (``obs_mode="state"`` only).
* ``lqg``: the same law fed by the Kalman filter of :mod:`torsioride_env.control.observer` on the ``sensors``
  observation (``obs_mode="sensors"`` only): linear-quadratic-Gaussian control, clipped.
"""

from __future__ import annotations

import numpy as np

from torsioride_env import iso2631
from torsioride_env.control.base import Controller
from torsioride_env.control.face import (
    _needs_state,
    ct_bounds,
    env_config,
)
from torsioride_env.control.observer import KalmanState, OracleState
from torsioride_env.simulate import ContinuousRide

#: LQR effort weight of ``clipped_lqr`` (1/(N m)^2 per bar torque), by suspended axle(s): the best
#: of 1e-9 .. 1e-7 (half decades) on terrain seeds 20000-20002, which no evaluation uses, on the
#: vehicle of docs/parameters.md (re-tuned after the bound-5 re-identification; before: 3e-8, 3e-8,
#: 1e-9) (``python benchmarks/tune_clipped_rho.py``)
CLIPPED_LQR_RHO = {"front": 1e-8, "rear": 1e-8, "both": 3e-8}

def comfort_q(cr) -> np.ndarray:
    """State weight of the env's reward on a ContinuousRide state: 1.96 a_wx^2 + 1.96 a_wy^2 + a_wz^2
    (:data:`torsioride_env.iso2631.COMFORT_WEIGHTS`) with the ISO-weighted seat signals
    ``cr.filter_out[:3]`` (functions of the state)."""
    Cw = cr.filter_out[:3]
    return Cw.T @ np.diag(iso2631.COMFORT_WEIGHTS) @ Cw

def comfort_lqr_gain(cr, bars, rho: float) -> np.ndarray:
    """LQR gain K (len(bars) x ns), u = -K x, for extra torques on ``bars`` of the ContinuousRide
    ``cr`` (the damper torque of a bar is +Ct x its rate), cost comfort_q + rho |u|^2."""
    from scipy.linalg import solve_continuous_are

    Bu = cr.B[:, 8 + np.asarray(bars)]
    P = solve_continuous_are(cr.A, Bu, comfort_q(cr), rho * np.eye(len(bars)))
    return (Bu.T @ P) / rho

def comfort_lqr_terrain(cr, bars, rho: float, a_c: float):
    """(A, Bu, G, P, K) of the LQR of :func:`comfort_lqr_gain` on the model augmented with the
    terrain elevations under the tires as states, z' = -a_c z + eta (the shaping filter of
    torsioride_env.control.observer; G: where the white eta enters, [B_zdot; I]); P the CARE solution, K the gain
    (len(bars) x (ns + 4)), u = -K [x, z]."""
    from scipy.linalg import solve_continuous_are

    ns = cr.A.shape[0]
    A = np.zeros((ns + 4, ns + 4))
    A[:ns, :ns] = cr.A
    A[:ns, ns:] = cr.B[:, :4] - a_c * cr.B[:, 4:8]
    A[ns:, ns:] = -a_c * np.eye(4)
    Bu = np.vstack([cr.B[:, 8 + np.asarray(bars)], np.zeros((4, len(bars)))])
    G = np.vstack([cr.B[:, 4:8], np.eye(4)])
    Q = np.zeros((ns + 4, ns + 4))
    Q[:ns, :ns] = comfort_q(cr)
    P = solve_continuous_are(A, Bu, Q, rho * np.eye(len(bars)))
    return A, Bu, G, P, (Bu.T @ P) / rho

def comfort_lqr_gain_terrain(cr, bars, rho: float, a_c: float) -> np.ndarray:
    """LQR gain (len(bars) x (ns + 4)) of :func:`comfort_lqr_gain` on the model augmented with
    the terrain elevations under the tires as states (:func:`comfort_lqr_terrain`): the law's
    feedback on [x, z]."""
    return comfort_lqr_terrain(cr, bars, rho, a_c)[4]

class ClippedLQR(Controller):
    """Clipped-optimal semi-active law from an LQR on the model (see module docstring):
    ``clipped_lqr`` on the oracle state, ``lqg`` (``estimator=True``) on the Kalman filter."""

    obs_mode = "state"
    name = "clipped_lqr"

    def __init__(self, env, rho: float | None = None, estimator: bool = False):


        u = env_config(env)
        if estimator:
            self.name, self.obs_mode = "lqg", "sensors"
            if u.config.obs_mode != "sensors":
                raise ValueError(f"controller 'lqg' needs obs_mode='sensors' (its oracle form is 'clipped_lqr'), "
                                 f"the environment has {u.config.obs_mode!r}")
        else:
            _needs_state(u, "clipped_lqr")
        self.src = KalmanState(env) if estimator else OracleState(env)
        axle = u.config.axle
        self.model = m = u.model
        self.rho = float(CLIPPED_LQR_RHO[axle] if rho is None else rho)
        if not self.rho > 0:
            raise ValueError(f"rho must be > 0, got {rho!r}")
        cr = ContinuousRide.build(m)  # nominal (passive) Ct inside the matrices
        bars = np.array([2 * i + s for i in m.suspended_links for s in (0, 1)])
        n = m.n
        if estimator:  # the LQR of the model with the estimator's terrain shaping filter: gains on [q, qd, z]
            K = comfort_lqr_gain_terrain(cr, bars, self.rho, self.src.a_c)
            self.K = np.hstack([K[:, :2 * n], K[:, -4:]])
            self.src.full = True
        else:
            K = comfort_lqr_gain(cr, bars, self.rho)
            self.K = K[:, :2 * n]  # on [q, qd]: the observation holds no ISO filter states
        self.Jt = m.Jt[bars]  # (nb, n): bar rates from qd
        self.ct_nom = m.ct_bar[bars]
        self.lo, self.hi = ct_bounds(env)
        self.to_action, self.to_ct = u.ct_to_action, u.action_to_ct

    def describe(self):
        return {"name": self.name, "obs_mode": self.obs_mode, "rho": self.rho}

    def reset(self):
        self.src.reset()

    def __call__(self, obs):
        ct = self.law(self.src(obs))
        self.src.commanded(ct)
        return self.to_action(ct)

    def law(self, x, ff=0.0):
        """Clipped damping per link (N m s/rad) of the state x = [q, qd] (..., 2n) (with the
        estimator: [q, qd, z]); ``ff``: extra requested bar torques (torsioride_env.control.preview's feedforward)."""
        n = self.model.n
        w = x[..., n:2 * n] @ self.Jt.T  # bar rates (..., nb)
        T = self.ct_nom * w - x @ self.K.T + ff  # requested bar torques
        sh = w.shape[:-1] + (-1, 2)
        num = (T * w).reshape(sh).sum(-1)
        den = (w * w).reshape(sh).sum(-1) + 1e-30
        return np.clip(num / den, self.lo, self.hi)
