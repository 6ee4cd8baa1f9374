"""Classic semi-active laws on the torsional damper: skyhook (two-state and continuous), groundhook,
ADD and mixed SH-ADD, and the passive suspension.

Units: SI (rad/s for rates, N m s/rad for damping).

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
:mod:`torsioride_env.control.observer` (the same estimator as ``lqg``).
"""

from __future__ import annotations

import numpy as np

from torsioride_env import model as rm
from torsioride_env.control.base import ConstantController, Controller
from torsioride_env.control.face import (
    ct_bounds,
    env_config,
    passive_action,
)
from torsioride_env.control.observer import state_source
from torsioride_env.spectral import modes

#: the laws on the velocity estimate (any track: the observation on "state", the Kalman filter on "sensors")
LAWS = ("skyhook_onoff", "skyhook", "groundhook", "add", "mixed")

def passive(env) -> ConstantController:
    """The nominal Ct of the paper's model: ``env.unwrapped.passive_action()``."""
    return ConstantController(passive_action(env), "passive")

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

    ms = modes(model, f_max=40.0)
    body = [m.f_hz for m in ms if m.dominant in ("x", "y", "z", "roll", "pitch")]
    wheel = [m.f_hz for m in ms if m.dominant in ("axle", "link")]
    if not body or not wheel:
        return 2.0
    return float(np.sqrt(min(body) * min(wheel)))

class SemiActiveLaw(Controller):
    """Classic semi-active law on the full-state observation (see module docstring)."""

    obs_mode = None  # any: the state source follows the track (torsioride_env.control.observer.state_source)

    def __init__(self, env, law: str):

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
