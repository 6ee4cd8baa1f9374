"""``preview_lqg``: the ``lqg`` law with the wheelbase preview of the rear axle's terrain.

Units: SI (m, rad, s, N m, N m s/rad).  Sign conventions of :mod:`torsioride_env.control.registry` (a bar's
damper torque is +Ct x its rotation rate; the LQR's input is the extra bar torque beyond the
nominal damper's).

The rear wheels run in the front wheels' tracks: ``z_r(t) = z_f(t - tau)``, ``tau = wheelbase / v``
(:mod:`torsioride_env.terrain`).  At time t the front terrain of the last ``tau`` seconds is
therefore the rear terrain of the next ``tau`` seconds.  The Kalman filter of ``lqg``
(:class:`torsioride_env.control.observer.KalmanState`) estimates the elevation under every tire; this controller
keeps the history of its front estimates ``zf_hat`` (one per control step) and adds to ``lqg``'s
state feedback the optimal feedforward of a disturbance known in advance (preview control,
Bender 1968; Tomizuka 1976):

    augmented model (the LQR of ``lqg``): s = [x, z],  s' = A s + B u + G eta,  z' = -a_c z + eta,
        G = [B_zdot; I] (eta, the white terrain-rate part, enters the tires' damping and z)
    cost  int s' Q s + rho |u|^2,  P from the CARE,  K = B' P / rho,  A_c = A - B K
    u(t) = -K s(t) - (1/rho) B' int_0^Tp exp(A_c' sigma) P G_r eta_r(t + sigma) d sigma

with ``eta_r = z_r' + a_c z_r`` of the rear tracks known over the preview ``Tp`` (beyond it eta is
white with zero mean: the truncation is exact for the model).  The previewed ``z_r`` is piecewise
linear between the control instants, ``z_r(t + j h) = zf_hat(t + j h - tau)`` (h the control
period; linear interpolation in the history for a fractional ``tau / h``), j = 0 .. J,
``J = floor(tau / h)``; the integral over each interval is exact:

    int_{jh}^{(j+1)h} e^{A_c' s} eta_r = e^{A_c' j h} [G1 (z_{j+1} - z_j) / h + a_c (E0 z_j + E1 z_{j+1})]
    G1 = int_0^h e^{A_c' s} ds,  E1 = int_0^h e^{A_c' s} s / h ds,  E0 = G1 - E1

so the feedforward is ``u_ff = sum_j F_j z_j`` with gains F_j (nb x 2) computed once
(:func:`preview_gains`).  The damper then realises T = Ct_nom w - K s + u_ff by the clipped
least-squares damping of ``lqg``.  At an episode's start the history holds the first estimate
only (the pre-roll is not observed), so the preview acts after ``tau`` seconds.

The information is causal: the controller uses only the sensors' past (the front axle's), the
same observation as ``lqg``; it needs no ``preview=True`` observation (that option is for
memoryless policies).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from torsioride_env.control.face import env_config
from torsioride_env.control.lqr import ClippedLQR, comfort_lqr_terrain
from torsioride_env.params import load_params
from torsioride_env.simulate import ContinuousRide
from torsioride_env.terrain import kmh_to_ms


def preview_gains(cr, bars, rho: float, a_c: float, h: float, J: int) -> tuple[np.ndarray, np.ndarray]:
    """(K, F): the LQR gain on [x, z] (nb x (ns + 4)) and the preview gains F (J + 1, nb, 2) of
    the rear tracks' elevations ``z_r(t + j h)``, j = 0 .. J (module docstring)."""
    A, Bu, G, P, K = comfort_lqr_terrain(cr, bars, rho, a_c)
    Ac_t = (A - Bu @ K).T
    n = Ac_t.shape[0]
    M = np.zeros((3 * n, 3 * n))  # e^M holds G1 and G2 (blocks 1-2 and 1-3)
    M[:n, :n], M[:n, n:2 * n], M[n:2 * n, 2 * n:] = Ac_t * h, np.eye(n) * h, np.eye(n) * h
    E = expm(M)
    Phi, G1, G2 = E[:n, :n], E[:n, n:2 * n], E[:n, 2 * n:]  # G2 = int_0^h e^{A' s} (h - s) ds
    E1 = G1 - G2 / h  # int e^{A' s} s / h ds
    E0 = G1 - E1
    PG = P @ G[:, 2:4]  # the rear tracks (RL, RR)
    left = (-G1 / h + a_c * E0) @ PG  # acts on z_j
    right = (G1 / h + a_c * E1) @ PG  # acts on z_{j+1}
    BtR = -Bu.T / rho
    F = np.zeros((J + 1, len(bars), 2))
    Pw = np.eye(n)
    for j in range(J):
        R = BtR @ Pw
        F[j] += R @ left
        F[j + 1] += R @ right
        Pw = Pw @ Phi
    return K, F


class PreviewLQG(ClippedLQR):
    """``lqg`` plus the wheelbase preview of the rear terrain (module docstring); ``sensors`` track."""

    name = "preview_lqg"

    def __init__(self, env, rho: float | None = None):

        super().__init__(env, rho=rho, estimator=True)
        self.name = "preview_lqg"
        cfg, m = env_config(env).config, self.model
        h = float(cfg.control_period)
        # the nominal geometry (params.perturbed_params changes masses, stiffnesses, damping, not lengths)
        self.tau = float(load_params(cfg.load).wheelbase) / kmh_to_ms(cfg.speed_kmh)
        self.J = int(np.floor(self.tau / h + 1e-9))
        bars = np.array([2 * i + s for i in m.suspended_links for s in (0, 1)])
        K, self.F = preview_gains(ContinuousRide.build(m), bars, self.rho, self.src.a_c, h, self.J)
        n = m.n
        assert np.allclose(np.hstack([K[:, :2 * n], K[:, -4:]]), self.K)  # the same LQR as lqg's
        # z_r(t + j h) = zf_hat(t - (lag - j) h), linear between the history's samples: fold the
        # interpolation into gains on the history itself, H (D, nb, 2), oldest first
        lag = self.tau / h
        self.D = D = int(np.ceil(lag)) + 1
        back = lag - np.arange(self.J + 1)  # steps back from the newest sample
        i0 = np.floor(back).astype(int)
        w = back - i0
        self.H = np.zeros((D, len(bars), 2))
        np.add.at(self.H, D - 1 - i0, (1 - w)[:, None, None] * self.F)
        np.add.at(self.H, np.maximum(D - 2 - i0, 0), w[:, None, None] * self.F)
        self.hist = None

    def describe(self):
        return {"name": self.name, "obs_mode": self.obs_mode, "rho": self.rho, "preview_s": self.tau}

    def reset(self):
        super().reset()
        self.hist = None

    def __call__(self, obs):
        s = self.src(obs)  # (..., 2n + 4): [q, qd, z]
        rows = s.reshape(-1, s.shape[-1])
        zf = rows[:, -4:-2]
        if self.hist is None or self.hist.shape[1] != rows.shape[0]:
            self.hist = np.repeat(zf[None], self.D, axis=0)  # (D, N, 2), newest last
        else:
            self.hist = np.concatenate([self.hist[1:], zf[None]])
        ff = np.einsum("dbk,dnk->nb", self.H, self.hist)
        ct = self.law(rows, ff)
        self.src.commanded(ct)
        return self.to_action(ct).reshape(s.shape[:-1] + (-1,))
