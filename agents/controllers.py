"""Controllers sharing one interface: ``action = controller(obs)`` plus ``controller.reset()``.

``obs`` may be one observation ``(obs_dim,)`` or a batch ``(N, obs_dim)`` (one row per vehicle
of the vector environment); the action has the matching shape ``(n_links,)`` / ``(N, n_links)``
in the environment's action space [-1, 1] (affine to each link's torsional damping
``[Ct_min, Ct_max]``).  Every controller is built from an environment (single or vector) by
``make_controller(name, env)`` and may declare the observation mode it needs
(``Controller.obs_mode``: ``None`` = any, ``"state"`` = the full-state observation).

Classic semi-active laws, adapted to the torsional damper
---------------------------------------------------------
Each suspension link i (a lateral arm, chassis-side torsion bar at y = s L, axle-side bar at
y = s (L + l0), s = +1 left / -1 right) carries two torsion bars, both commanded to the same
Ct.  With ``qd`` the model velocities decoded from the "state" observation:

* relative rates (what the damper dissipates): the bar rotation rates
  ``w_c = phi_s' - phi_l'`` (chassis-side bar) and ``w_a = phi_l' - phi_u'`` (axle-side bar),
  i.e. ``RideModel.Jt @ qd`` for the two bars of the link;
* absolute motion of the sprung side ("sky"): the part of (w_c, w_a) produced by the chassis
  alone with the axle held still and the (light, stiffly bushed) link following
  kinematically: ``w_c^s = phi_s' + s v_c / l0``, ``w_a^s = -s v_c / l0``, where ``phi_s'`` is
  the chassis roll rate and ``v_c`` the vertical velocity of the chassis at the link's
  chassis-side attachment (heave, roll and pitch of the chassis, :func:`_link_rows`);
* absolute motion of the unsprung side ("ground"): the part produced by the axle alone:
  ``w_c^u = -s v_a / l0``, ``w_a^u = s v_a / l0 - phi_u'``, ``v_a`` the vertical velocity of
  the axle at the link's axle-side bar, ``phi_u'`` the axle roll rate.

For a single linear damper these reduce to the textbook quantities (v_s, v_u, v_rel = v_s - v_u).
The products generalising ``v_s * v_rel`` etc. are the (negative) powers of the link's
dampers on the sprung / unsprung motion::

    S = w_c w_c^s + w_a w_a^s        (sky)       G = -(w_c w_c^u + w_a w_a^u)   (ground)
    R = w_c^2 + w_a^2                (relative)  Sa = w_c a_c^s + w_a a_a^s     (acceleration)

with ``a^s`` the time derivative of ``w^s`` (backward difference over one control period: the
state observation holds velocities, not accelerations).

* ``skyhook_onoff`` (Karnopp two-state): Ct = Ct_max if S > 0 else Ct_min;
* ``skyhook`` (continuous, clipped optimal): Ct = clip(c_sky S / R, Ct_min, Ct_max) if S > 0
  else Ct_min, with c_sky = Ct_max;
* ``groundhook`` (two-state, Valasek): Ct = Ct_max if G < 0, i.e. w_c w_c^u + w_a w_a^u > 0, else Ct_min;
* ``add`` (acceleration-driven damper, Savaresi 2005): Ct = Ct_max if Sa > 0 else Ct_min;
* ``mixed`` (mixed SH-ADD, Savaresi & Spelta 2007): per link, with |a^s|^2 and |w^s|^2 the
  squared norms, use the ADD rule where |a^s|^2 > alpha^2 |w^s|^2 and the skyhook rule
  elsewhere; alpha = 2 pi f_cross, f_cross the geometric mean of the lowest chassis-dominated
  and the lowest axle/link-dominated mode frequency (:func:`torsioride_env.spectral.modes`).

On the oracle ``state`` track the five read the velocities from the observation; on the
realistic ``sensors`` track (which measures accelerations, angular rates, bar rotations and rates,
not the vertical velocities nor the axle motion) they read them from the Kalman filter of
:mod:`agents.observer` (the same estimator as ``lqg``).

* ``clipped_lqr`` (clipped-optimal control, Tseng & Hedrick 1994): an LQR designed on the
  linear model with the suspended bars' torques as active inputs, state cost the instantaneous
  ISO-weighted comfort 1.96 a_wx^2 + 1.96 a_wy^2 + a_wz^2 (the env's reward) and effort weight
  ``rho``; per link the damper is set to the least-squares damping of the requested total bar
  torques T = Ct_nom w - K x over its two bars, Ct = clip(T.w / w.w, Ct_min, Ct_max) (a
  non-dissipative request gives Ct_min).  It feeds back the model positions and velocities of
  the "state" observation only (not the ISO filter states, which the observation does not
  hold).  ``rho`` per set-up: :data:`CLIPPED_LQR_RHO`.  ``clipped_lqr`` is the *oracle* law
  (``obs_mode="state"`` only).
* ``lqg``: the same law fed by the Kalman filter of :mod:`agents.observer` on the ``sensors``
  observation (``obs_mode="sensors"`` only): linear-quadratic-Gaussian control, clipped.
"""

from __future__ import annotations

import numpy as np

from torsioride_env import iso2631, model as rm
from torsioride_env.terrain import TerrainSpec

from .best_constant import best_constant_ct

CLASSIC = ("skyhook_onoff", "skyhook", "groundhook", "add", "mixed", "clipped_lqr", "lqg")
#: the laws on the velocity estimate (any track: the observation on "state", the Kalman filter on "sensors")
LAWS = ("skyhook_onoff", "skyhook", "groundhook", "add", "mixed")
#: LQR effort weight of ``clipped_lqr`` (1/(N m)^2 per bar torque), by suspended axle(s): the best
#: of 1e-9 .. 1e-7 (half decades) on terrain seeds 20000-20002, which no evaluation uses, on the
#: vehicle of docs/parameters.md (re-tuned after the bound-5 re-identification; before: 3e-8, 3e-8,
#: 1e-9) (``python benchmarks/tune_clipped_rho.py``)
CLIPPED_LQR_RHO = {"front": 1e-8, "rear": 1e-8, "both": 3e-8}
#: baselines with the wheelbase preview of the rear terrain (agents.preview; issue 13)
PREVIEW = ("preview_lqg",)
#: causal long-horizon MPC on the exact discrete model (torsioride_env.control.nmpc)
NMPC = ("nmpc", "nmpc_preview")
BUILTIN = ("passive", "best_constant") + CLASSIC + ("mpc",) + PREVIEW + NMPC
#: the evaluation tracks: the realistic sensor set (default) and the oracle full state
TRACKS = ("sensors", "state")


# ---------------------------------------------------------------- the environment's public face
def env_config(env):
    """The public face of a TorsioRide environment (single or native vector, wrapped or not):
    ``config``, ``model``, ``links``, ``ct_nominal``, ``ct_bounds``, ``action_to_ct``,
    ``ct_to_action``, ``passive_action``, ``obs_names``, ``obs_scale``
    (:class:`torsioride_env.envs._common.RideFace`); the controllers use nothing else."""
    u = getattr(env, "unwrapped", env)
    if hasattr(u, "envs"):  # SyncVectorEnv fallback
        u = u.envs[0].unwrapped
    return u


def passive_action(env) -> np.ndarray:
    """The passive action of one vehicle, (n_links,) (a vector env returns one row per vehicle)."""
    a = np.asarray(env_config(env).passive_action(), dtype=np.float32)
    return a.reshape(-1, a.shape[-1])[0].copy()


def ct_bounds(env) -> tuple[np.ndarray, np.ndarray]:
    """(Ct_min, Ct_max) per commanded link (N m s/rad)."""
    lo, hi = env_config(env).ct_bounds
    return np.array(lo, dtype=float), np.array(hi, dtype=float)


def env_action_dim(env) -> int:
    sp = getattr(env, "single_action_space", None) or env.action_space
    return int(sp.shape[-1])


def _needs_state(u, name: str) -> None:
    mode = u.config.obs_mode
    if mode != "state":
        raise ValueError(f"controller {name!r} needs obs_mode='state', the environment has {mode!r}")


# ---------------------------------------------------------------- controllers
class Controller:
    """Base class: a callable obs -> action with an optional reset()."""

    name = "controller"
    obs_mode: str | None = None  # None: any observation mode

    def reset(self) -> None:  # noqa: D401 - nothing to reset by default
        pass

    def __call__(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> dict:
        return {"name": self.name}

    def applied(self, action) -> None:
        """The environment action actually sent after this controller's last command, when a
        wrapper changed it (a residual policy): a controller whose state source predicts with the
        commanded damping (the Kalman filter of the ``sensors`` track) replaces its last command
        with this one, so that its estimate follows the vehicle that is really driven.  ``action``
        has the shape of the controller's last output."""
        src = getattr(self, "src", None)
        if src is not None:
            src.replace_last(np.asarray(self.to_ct(action), float))


class ConstantController(Controller):
    """Always the same action (e.g. the passive one)."""

    def __init__(self, action, name: str = "constant", extra: dict | None = None):
        self.action = np.asarray(action, dtype=np.float32)
        self.name = name
        self.extra = extra or {}

    def __call__(self, obs):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + self.action.shape).copy()

    def describe(self):
        return {"name": self.name, "action": self.action.tolist(), **self.extra}


def passive(env) -> ConstantController:
    """The nominal Ct of the paper's model: ``env.unwrapped.passive_action()``."""
    return ConstantController(passive_action(env), "passive")


def best_constant(env) -> ConstantController:
    """The constant Ct per axle minimising the frequency-domain A(8) (agents.best_constant)."""
    u = env_config(env)
    cfg = u.config
    lo, hi = ct_bounds(env)
    nom = u.ct_nominal
    rng = (float(np.min(lo / nom)), float(np.max(hi / nom)))
    rough = cfg.roughness if isinstance(cfg.roughness, TerrainSpec) else float(cfg.roughness)
    res = best_constant_ct(cfg.axle, cfg.load, float(cfg.speed_kmh), (round(rng[0], 12), round(rng[1], 12)), rough)
    ct = np.array([res.ct["f" if i < 2 else "r"] for i in u.links])
    a = u.ct_to_action(ct)
    return ConstantController(a, "best_constant", {"ct": ct.tolist(), "search": res.as_dict()})


def _state_index(names: list[str], coord: str, kind: str) -> int:
    """Index of the position (kind="q": ``q_<coord>``) or velocity (kind="qd": ``qd_<coord>``) of
    ``coord`` in obs_names (the "state" observation's names)."""
    name = f"{kind}_{coord}"
    if name in names:
        return names.index(name)
    raise KeyError(f"observation has no {kind} entry for coordinate {coord!r} (obs_names: {names})")


def _link_rows(model: rm.RideModel) -> dict[str, np.ndarray]:
    """Rows over the reduced velocities qd for each suspended link (see module docstring)."""
    p = model.params
    T = model.T
    pts = rm.link_attachment_points(p)  # the model's own bar attachment points
    links = model.suspended_links
    rows = {k: [] for k in ("wc", "wa", "wcs", "was", "wcu", "wau")}
    for i in links:
        j = "f" if i < 2 else "r"
        s = 1.0 if i % 2 == 0 else -1.0
        l0 = p.l0_(j)
        v_c = pts[i][0][2] @ T  # vertical velocity of the chassis at the chassis-side bar
        v_a = pts[i][1][2] @ T  # ... of the axle at the axle-side bar
        phis = T[3]
        phiu = T[7] if j == "f" else T[10]
        rows["wc"].append(model.Jt[2 * i])
        rows["wa"].append(model.Jt[2 * i + 1])
        rows["wcs"].append(phis + s * v_c / l0)
        rows["was"].append(-s * v_c / l0)
        rows["wcu"].append(-s * v_a / l0)
        rows["wau"].append(s * v_a / l0 - phiu)
    return {k: np.array(v) for k, v in rows.items()}


def crossover_frequency(model: rm.RideModel) -> float:
    from torsioride_env.spectral import modes

    ms = modes(model, f_max=40.0)
    body = [m.f_hz for m in ms if m.dominant in ("x", "y", "z", "roll", "pitch")]
    wheel = [m.f_hz for m in ms if m.dominant in ("axle", "link")]
    if not body or not wheel:
        return 2.0
    return float(np.sqrt(min(body) * min(wheel)))


class SemiActiveLaw(Controller):
    """Classic semi-active law on the full-state observation (see module docstring)."""

    obs_mode = None  # any: the state source follows the track (agents.observer.state_source)

    def __init__(self, env, law: str):
        from .observer import state_source

        if law not in LAWS:
            raise ValueError(f"unknown law {law!r}; one of {LAWS}")
        u = env_config(env)
        self.name = law
        self.model = u.model
        self.src = state_source(env)
        self.track = self.src.track
        self.rows = _link_rows(self.model)
        self.lo, self.hi = ct_bounds(env)
        self.to_action, self.to_ct = u.ct_to_action, u.action_to_ct
        self.dt = float(u.config.control_period)
        self.alpha = 2 * np.pi * crossover_frequency(self.model)
        self.c_sky = self.hi.copy()
        self._prev = None

    def describe(self):
        d = {"name": self.name, "obs_mode": self.track}
        if self.name == "skyhook":
            d["c_sky"] = self.c_sky.tolist()
        if self.name == "mixed":
            d["f_cross_hz"] = self.alpha / (2 * np.pi)
        return d

    def reset(self):
        self._prev = None
        self.src.reset()

    def __call__(self, obs):
        ct = self._law(self.src(obs)[..., self.model.n:])
        self.src.commanded(ct)
        return self.to_action(ct)

    def _law(self, qd):
        r = {k: qd @ v.T for k, v in self.rows.items()}  # (..., n_links)
        wc, wa = r["wc"], r["wa"]
        S = wc * r["wcs"] + wa * r["was"]
        lo, hi = self.lo, self.hi
        law = self.name
        if law == "skyhook_onoff":
            ct = np.where(S > 0, hi, lo)
        elif law == "skyhook":
            R = wc ** 2 + wa ** 2 + 1e-12
            ct = np.where(S > 0, np.clip(self.c_sky * S / R, lo, hi), lo)
        elif law == "groundhook":
            Gp = wc * r["wcu"] + wa * r["wau"]
            ct = np.where(Gp > 0, hi, lo)
        else:
            ws = np.stack([r["wcs"], r["was"]])
            if self._prev is None or self._prev.shape != ws.shape:
                acc = np.zeros_like(ws)
            else:
                acc = (ws - self._prev) / self.dt
            self._prev = ws
            Sa = wc * acc[0] + wa * acc[1]
            if law == "add":
                ct = np.where(Sa > 0, hi, lo)
            else:  # mixed SH-ADD
                A2 = acc[0] ** 2 + acc[1] ** 2
                V2 = ws[0] ** 2 + ws[1] ** 2
                use_add = A2 > self.alpha ** 2 * V2
                ct = np.where(np.where(use_add, Sa > 0, S > 0), hi, lo)
        return ct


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
    agents.observer; G: where the white eta enters, [B_zdot; I]); P the CARE solution, K the gain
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
        from torsioride_env.simulate import ContinuousRide

        from .observer import KalmanState, OracleState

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
        estimator: [q, qd, z]); ``ff``: extra requested bar torques (agents.preview's feedforward)."""
        n = self.model.n
        w = x[..., n:2 * n] @ self.Jt.T  # bar rates (..., nb)
        T = self.ct_nom * w - x @ self.K.T + ff  # requested bar torques
        sh = w.shape[:-1] + (-1, 2)
        num = (T * w).reshape(sh).sum(-1)
        den = (w * w).reshape(sh).sum(-1) + 1e-30
        return np.clip(num / den, self.lo, self.hi)


def reduced_coords(model: rm.RideModel) -> list[str]:
    """Names of the reduced coordinates (columns of ``model.T``): the first full coordinate
    whose row of T is the unit vector of that column."""
    out = []
    for c in range(model.n):
        e = np.zeros(model.n)
        e[c] = 1.0
        k = next(k for k in range(rm.N_FULL) if np.array_equal(model.T[k], e))
        out.append(rm.COORDS[k])
    return out


def make_controller(name: str, env) -> Controller:
    """A built-in controller for an environment (see :data:`BUILTIN`)."""
    if name == "passive":
        return passive(env)
    if name == "best_constant":
        return best_constant(env)
    if name == "clipped_lqr":
        return ClippedLQR(env)
    if name == "lqg":
        return ClippedLQR(env, estimator=True)
    if name == "preview_lqg":
        from .preview import PreviewLQG

        return PreviewLQG(env)
    if name == "mpc":
        from .mpc import SemiActiveMPC

        return SemiActiveMPC(env)
    if name in NMPC:
        from torsioride_env.control.nmpc import NMPC as _NMPC

        return _NMPC(env, preview=name == "nmpc_preview")
    if name in CLASSIC:
        return SemiActiveLaw(env, name)
    raise ValueError(f"unknown controller {name!r}; choose from {', '.join(BUILTIN)} (or --policy)")


def controller_obs_mode(name: str, track: str | None = None) -> str | None:
    """The observation mode ``name`` runs on when the evaluation track is ``track``: the oracle
    ``state`` for ``clipped_lqr``, ``sensors`` for ``lqg``, otherwise the track (None: the
    controller's own choice, the environment's default)."""
    if name == "clipped_lqr":
        return "state"
    if name in ("lqg", "preview_lqg"):
        return "sensors"
    return track
