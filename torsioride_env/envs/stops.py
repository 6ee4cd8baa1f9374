"""End stops of the torsion bars: a stiff elastic bump stop on every suspended bar (a mixin of
:class:`.core.RideCore`; the time-domain environment's only nonlinearity besides tire lift-off).

The linear physics layers (model, spectral, simulate) have no travel limit; the environment adds,
on the relative rotation ``theta_b`` of each suspended torsion bar b (``DiscreteRide.bar_rot``: rad
from static equilibrium), a piecewise-linear elastic stop torque (docs/model.md, "End stops")

    tau_stop,b = k_b (theta_b - c_b)   if theta_b >  c_b
                 k_b (theta_b + c_b)   if theta_b < -c_b
                 0                     otherwise

with clearance c_b (rad) and stiffness k_b (N m/rad) of the bar's axle from
``data/end_stops.toml`` (:func:`torsioride_env.params.load_end_stops`; ``RideConfig.stop_clearance``
overrides c_b, ``end_stops=False`` removes the stops).  The torque acts like the damper torque, in
the sense of ``tau`` of ``simulate.DiscreteRide.step`` (positive against a positive rotation),
through the bars' input map: it is held over each internal step, evaluated at its start at the
predicted mid-step rotation ``theta + (h / 2) theta_dot`` (a second-order explicit rule: for a lone
spring it conserves energy exactly, det = 1, and is stable for omega h < 2), and the damper solve of
the step sees it (s = (I - G dC)^-1 (r + G tau_stop), tau = dC s + tau_stop).  Units SI."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import load_end_stops


@dataclass(frozen=True, eq=False)
class StopSet:
    """The stops of one configuration, per suspended bar (the core's ``bars`` order)."""

    clearance: np.ndarray  # (nb,) rad
    stiffness: np.ndarray  # (nb,) N m/rad
    Ps: np.ndarray  # (nb, ns): state -> predicted mid-step rotation theta + (h / 2) theta_dot


class EndStops:
    """Builds ``stops`` (None without end stops) and applies them on the numpy path."""

    def _build_stops(self):
        cfg = self.cfg
        self.stops = None
        self.n_stop = 0
        if not cfg.end_stops:
            return
        es = load_end_stops()
        axle = ["f" if b < 4 else "r" for b in self.bars]  # bars 0-3: links 1, 2 (front)
        clear = np.array([getattr(es, f"clearance_{j}") for j in axle])
        if cfg.stop_clearance is not None:
            clear[:] = cfg.stop_clearance
        d = self.d
        Ps = d.bar_rot[self.bars] + (0.5 * cfg.dt) * d.bar_rate[self.bars]
        self.stops = StopSet(clear, np.array([getattr(es, f"stiffness_{j}") for j in axle]), np.ascontiguousarray(Ps))
        self.n_stop = self.n_sub * self.nb
        self.stop_K = np.concatenate([clear, self.stops.stiffness])  # the kernel's constants
        rho = self.stop_spectral_radius()
        if rho >= 1.0:
            raise ValueError(f"the end stops ({self.stops.stiffness.max():.4g} N m/rad, data/end_stops.toml) are "
                             f"numerically unstable with dt={cfg.dt} s (spectral radius {rho:.6f} with every stop "
                             f"engaged): use a smaller dt or a softer stop")

    def stop_spectral_radius(self) -> float:
        """Largest |eigenvalue| of the internal step with every stop engaged (clearance 0: the step
        is then linear), over the extreme dampings dC = 0 and Ct_max - Ct_min: < 1 means the explicit
        stop rule is stable with this ``dt`` (checked when the core is built)."""
        d, st, h = self.d, self.stops, self.cfg.dt
        bro, Gt, G = d.bar_rot[self.bars], d.Gt[:, self.bars], self.sub.G
        Kp = st.stiffness[:, None] * st.Ps
        rho = 0.0
        for dC in (np.zeros(self.nb), np.repeat(self.ct_max - self.ct_min, 2)):
            s = np.linalg.solve(np.eye(self.nb) - G * dC, (bro @ d.Phi - bro) / h + G @ Kp)  # mean bar rates
            rho = max(rho, float(np.abs(np.linalg.eigvals(d.Phi + Gt @ (dC[:, None] * s + Kp))).max()))
        return rho

    def _fused_stop(self, q: dict):
        """Corrections of the stop coordinates S_j = Ps x_j (start of internal step j): HS[j][i]
        maps the bar torque tau_i to S_j, LS[j][i] the lift-off force fl_i (i < j)."""
        P, U, Gl, Ps = q["P"], q["U"], q["Gl"], self.stops.Ps
        HS = [[(Ps @ P[j - 1 - i] @ U).T for i in range(j)] for j in range(self.n_sub)]
        LS = [[(Ps @ P[j - 1 - i] @ Gl).T for i in range(j)] for j in range(self.n_sub)]
        return HS, LS

    def stop_torque(self, S: np.ndarray) -> np.ndarray:
        """Stop torques (R, nb), N m, at stop coordinates S (R, nb), rad."""
        c = self.stops.clearance
        return (S - np.clip(S, -c, c)) * self.stops.stiffness

    def _stop_np(self, S: np.ndarray, eng: np.ndarray):
        """The stop torque of one internal step from its stop coordinates (numpy path); marks the
        engaged bars in ``eng`` (R, nb); None when no stop is engaged."""
        ts = self.stop_torque(S)
        on = ts != 0.0
        if not on.any():
            return None
        eng |= on
        return ts

    def _stop_step(self, Y, taus, j: int, r, eng):
        """Internal step j of the fused numpy path: (stop torques or None, the damper right-hand
        side r with their share G tau_stop); nothing without end stops (``eng`` None)."""
        if eng is None:
            return None, r
        nb, fz = self.nb, self.fused
        S = Y[:, fz.s0 + nb * j:fz.s0 + nb * (j + 1)]
        ts = self._stop_np(S + taus[:, :nb * j] @ fz.HSc[j] if j else S, eng)
        return ts, (r if ts is None else r + ts @ self.sub.G.T)

    def stop_hits_link(self, st, n: int) -> np.ndarray:
        """(n, nl) int64: the episode's end-stop hits of the two bars of each suspended link."""
        return st.stop_hits[:n].reshape(n, self.nl, 2).sum(axis=2).astype(np.int64)

    def count_hits(self, st, eng) -> None:
        """Episode stop hits: a bar's stop engaged in this control step and not in the previous one
        (numpy path, ``eng`` (R, nb) bool or None without end stops; the kernel counts in its solve,
        in the same way)."""
        if eng is None:
            return
        st.stop_hits += eng & (st.stop_on == 0.0)
        st.stop_on[:] = eng
