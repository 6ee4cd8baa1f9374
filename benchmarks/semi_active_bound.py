"""How far can ANY controller acting through the torsion bars reduce A(8)?

    python benchmarks/semi_active_bound.py [--axle front,rear,both] [--load unloaded]
        [--speed-kmh 5] [--rho-decades -14 -4] [--clipped [--clipped-rho R ...] [--clipped-mech]]
        [--episodes 4] [--seed0 10000] [--json PATH]

Units: SI.  Seat accelerations m/s^2, A(8) m/s^2, torques N m, damping N m s/rad.

Method
------
1. Fully active full-state LQR, evaluated exactly in the frequency domain.
   Plant: :class:`torsioride_env.simulate.ContinuousRide` of ``assemble(params, axle)`` with the
   nominal (passive) Ct inside the matrices, state x = [q, qd, ISO filter states]; the extra
   torques u_a of the torsion bars of the suspended links (bars 2 i, 2 i + 1) are free inputs.
   Cost  J = E[1.96 a_wx^2 + 1.96 a_wy^2 + a_wz^2] + rho |u_a|^2  (a_w = filter_out rows 0-2:
   strictly proper, a function of the state), u_a = -K x from ``solve_continuous_are``.
   Closed-loop seat accelerations a(f) = [(Ca - Da K)(j w I - A + Ba K)^-1 Bw + Dw] E(f) z(f),
   E = [I; j w I] (elevations and their rates), with the terrain CSD of ``terrain.input_csd``;
   the rms/a_v/A(8) integrals are those of ``spectral.metrics_from_psd``, so K = 0 reproduces
   ``spectral.ride_metrics`` (checked).  rho is swept over decades.  Limits: the LQR is H2-optimal
   for WHITE inputs, the terrain is coloured (alpha n^-beta, rear = front delayed by wheelbase/v):
   a controller knowing the terrain model could do better than this LQR, hence (2a).
   Linear model: no tire lift-off, no torque or stroke limit, no actuator lag, no sensor noise.
2a. Terrain-aware LQR (causal, full information, no preview): the terrain is modelled per axle
   by a common and a difference mode of the two tracks, PSDs S (1 + gamma) / 2 and
   S (1 - gamma) / 2 (S the one-track temporal PSD incl. the optional enveloping sinc^2, gamma the
   left/right coherency), each the output of a fitted stable minimum-phase L(s) (5 poles,
   3 zeros, log-PSD fit on a 1/3-octave running mean) driven by white noise; front and rear
   independent (the wheelbase delay, i.e. preview of the rear input, is not used).  LQR on
   [x, shaping states]; evaluated exactly with the TRUE terrain CSD, the shaping states being
   reconstructed from the actual inputs, x_w(f) = Phi(f) z(f).  The fit error only makes this
   controller sub-optimal, the evaluation stays exact.
   For every LQR the script also reports, per bar and for the Gaussian closed loop, the
   fraction of time the requested total bar torque T = ct_nom r + u_a is non-dissipative
   (arccos(corr(T, r)) / pi) and the fraction it is realisable by the damper (T / r in
   [0.1, 10] ct_nom; T / r is a shifted, scaled Cauchy variable).
2b. Absolute bound (non-causal, preview, any information, optional effort penalty): at every
   frequency separately, u(f) = -G(f) z(f) minimising the weighted comfort integrand
   z^H (Hw - Hu G)^H Q(f) (Hw - Hu G) z + rho |G z|^2, Q(f) = diag(1.96 |Wd|^2, 1.96 |Wd|^2, |Wk|^2),
   Hw the open-loop seat FRF, Hu the seat FRF per unit bar torque (incl. its direct term).
   Minimising the integrand at every frequency minimises the integral, so with rho -> 0 this
   is a lower bound on a_v for any linear controller (causal or not, with or without preview)
   acting through these torques; for a Gaussian input and quadratic cost no nonlinear controller
   does better either.  With a given rho it bounds the LQR family with the same effort weight.
Results (unloaded, 5 km/h; frequency-domain A(8) change vs passive; env figures 4 x 30 s)
------------------------------------------------------------------------------------------
front: white LQR best -21.9 % (rho 1e-9, 30 kN m rms torque); terrain-model LQR -29.7 % at
3.1 kN m (rho 1e-8), -56.6 % at rho 1e-14; non-causal bound -65.1 %; requests at rho <= 1e-8
are non-dissipative ~45-50 % of the time; clipped semi-active best -5.7 % (env).
rear: -27.8 % / -33.4 % / -59.4 % / -64.1 %; clipped -5.6 %.
both: white LQR -74.3 % at 4.7 kN m (rho 1e-9), -93 % at rho 1e-14; non-causal -100 %;
clipped semi-active -22.4 % (rho 1e-9), -22.8 % (3e-9); q, qd feedback only -22.3 %.
The passive damper torque is ~1.1 kN m rms per bar (Ct_nom x bar rate).

3. Clipped-optimal semi-active version in the env (time domain, lift-off, actuator lag,
   Ct in [Ct_min, Ct_max]): per link, with bar rates r (2 bars) and the LQR's desired total bar
   torque T = ct_nom r + u_a (Gt convention: the damper torque of a bar is +Ct * rate in ``tau``,
   see simulate.py), Ct = clip((T . r) / (r . r), Ct_min, Ct_max) (least-squares fit over the
   link's two bars; a non-dissipative request gives Ct_min).  Evaluated with
   ``agents.evaluation.episodes.run_episodes`` on seeds 10000 + k, default 30 s episodes.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import sys
import time

import numpy as np
from scipy import signal
from scipy.linalg import block_diag, solve_continuous_are
from scipy.optimize import least_squares

from torsioride_env import iso2631, spectral, terrain
from torsioride_env.control.lqr import comfort_lqr_gain, comfort_q
from torsioride_env.envs.config import DEFAULT_CT_RANGE
from torsioride_env.model import assemble
from torsioride_env.params import load_params
from torsioride_env.simulate import ContinuousRide

AXES = ("x", "y", "z", "roll", "pitch")
KW = np.array(iso2631.COMFORT_WEIGHTS)  # a_v^2 weights of x, y, z


def fit_shaping(f, target, n_poles=5, trials=20):
    """Minimum-phase, stable L(s) = g prod(s + z) / prod(s + p) (real z, p > 0, relative degree 2)
    with |L(j 2 pi f)|^2 ~ target (log least squares on a 1/3-octave running mean).
    Returns (A, B, C) of L (D = 0, C B = 0) and the rms log error of the fit."""
    ts = np.array([target[(f > fi * 2 ** -0.5) & (f < fi * 2 ** 0.5)].mean() for fi in f])
    nz = n_poles - 2
    s = 2j * np.pi * f

    def mag2(th):
        z, p = np.exp(th[1:1 + nz]), np.exp(th[1 + nz:])
        L = np.exp(th[0]) * np.prod(s[:, None] + z[None], 1) / np.prod(s[:, None] + p[None], 1)
        return np.abs(L) ** 2

    best = None
    for trial in range(trials):
        rng = np.random.default_rng(trial)
        th0 = np.concatenate([[0.0], np.log(2 * np.pi * np.sort(10 ** rng.uniform(-1.5, 1.8, nz))),
                              np.log(2 * np.pi * np.sort(10 ** rng.uniform(-1.5, 1.8, n_poles)))])
        k = len(f) // 2
        th0[0] = 0.5 * np.log(ts[k] / mag2(th0)[k])
        r = least_squares(lambda th: np.log(mag2(th)) - np.log(ts), th0)
        if best is None or r.cost < best.cost:
            best = r
    th = best.x
    A, B, C, D = signal.zpk2ss(-np.exp(th[1:1 + nz]), -np.exp(th[1 + nz:]), np.exp(th[0]))
    err = float(np.sqrt(np.mean((np.log(mag2(th)) - np.log(ts)) ** 2)))
    return np.asarray(A, float), np.asarray(B, float).reshape(-1, 1), np.asarray(C, float).reshape(1, -1), err


class Plant:
    """Continuous augmented plant with the suspended bars' torques as control inputs."""

    def __init__(self, model, speed):
        self.model = model
        self.speed = speed
        cr = ContinuousRide.build(model)
        self.cr = cr
        self.bars = np.array([2 * i + s for i in model.suspended_links for s in (0, 1)])
        self.A = cr.A
        self.Bw = cr.B[:, :8]
        self.Ba = cr.B[:, 8 + self.bars]
        self.Ca = cr.Ca
        self.Dw = cr.Da[:, :8]
        self.Da = cr.Da[:, 8 + self.bars]
        self.Cw = cr.filter_out[:3]  # weighted x, y, z
        self.ns = self.A.shape[0]
        self.na = len(self.bars)
        self.f = spectral.F_GRID
        self.S = terrain.input_csd(spectral.terrain_spec(model.params), self.f, speed, model.params.wheelbase)
        w = 2 * np.pi * self.f
        self.E = np.concatenate([np.broadcast_to(np.eye(4), (len(w), 4, 4)),
                                 1j * w[:, None, None] * np.eye(4)[None]], axis=1)  # (F, 8, 4)
        self.jw = 1j * w
        self._ol = None

    def lqr(self, rho):
        return comfort_lqr_gain(self.cr, self.bars, rho)  # the clipped_lqr controller's design

    # ---------------------------------------------------------------- coloured-input (terrain-aware) LQR
    def shaping(self):
        """Rational model of the terrain inputs (module docstring, 2b): per axle a common (c) and a
        difference (d) mode of the two tracks, PSDs S (1 +- gamma) / 2, each the output of a fitted
        L(s) driven by its own white noise; front and rear modelled as independent (no preview)."""
        if getattr(self, "_sh", None) is None:
            spec = spectral.terrain_spec(self.model.params)
            ff = np.geomspace(0.07, 60.0, 400)
            S = terrain.temporal_psd(spec, ff, self.speed)
            g = terrain.temporal_coherency(spec, ff, self.speed)
            fc = fit_shaping(ff, S * (1 + g) / 2)
            fd = fit_shaping(ff, S * (1 - g) / 2)
            filt = [fc, fd, fc, fd]  # modes [c_f, d_f, c_r, d_r]
            Aw = block_diag(*[F[0] for F in filt])
            Bw = block_diag(*[F[1] for F in filt])
            Cm = block_diag(*[F[2] for F in filt])  # modes = Cm xw
            Cmd = block_diag(*[F[2] @ F[0] for F in filt])  # mode rates (C B = 0)
            Tinv = np.array([[1, 1, 0, 0], [1, -1, 0, 0], [0, 0, 1, 1], [0, 0, 1, -1]], float)  # z = Tinv m
            Czw = np.vstack([Tinv @ Cm, Tinv @ Cmd])  # (8, nw): w = [z, zdot] from the shaping states
            # Phi(f): shaping states reconstructed from the actual inputs, xw = Phi z
            Tm = np.linalg.inv(Tinv)
            nw = Aw.shape[0]
            Phi = np.zeros((len(self.f), nw, 4), complex)
            i0 = 0
            for k, F in enumerate(filt):
                n_i = F[0].shape[0]
                R = np.linalg.solve(self.jw[:, None, None] * np.eye(n_i)[None] - F[0][None],
                                    np.broadcast_to(F[1], (len(self.f), n_i, 1)))  # (F, n_i, 1)
                L = np.einsum("ij,fjk->fik", F[2], R)[:, 0, 0]
                Phi[:, i0:i0 + n_i, :] = (R[:, :, 0] / L[:, None])[:, :, None] * Tm[k][None, None, :]
                i0 += n_i
            self._sh = dict(Aw=Aw, Bw=Bw, Czw=Czw, Phi=Phi, fit_err=(fc[3], fd[3]), nw=nw)
        return self._sh

    def lqr_coloured(self, rho):
        sh = self.shaping()
        ns, nw = self.ns, sh["nw"]
        Aa = np.block([[self.A, self.Bw @ sh["Czw"]], [np.zeros((nw, ns)), sh["Aw"]]])
        Ba = np.vstack([self.Ba, np.zeros((nw, self.na))])
        Q = np.zeros((ns + nw, ns + nw))
        Q[:ns, :ns] = comfort_q(self.cr)
        R = rho * np.eye(self.na)
        P = solve_continuous_are(Aa, Ba, Q, R)
        K = np.linalg.solve(R, Ba.T @ P)
        return K[:, :ns], K[:, ns:]

    def closed_loop_coloured(self, Kx, Kw):
        """u = -Kx x - Kw xw, xw = Phi z: (seat FRF, torque FRF, closed-loop A)."""
        Phi = self.shaping()["Phi"]
        Acl = self.A - self.Ba @ Kx
        Z = self.jw[:, None, None] * np.eye(self.ns)[None] - Acl[None]
        KP = np.einsum("ai,fik->fak", Kw, Phi)  # (F, na, 4)
        rhs = np.einsum("ij,fjk->fik", self.Bw, self.E) - np.einsum("ia,fak->fik", self.Ba, KP)
        X = np.linalg.solve(Z, rhs)
        H = (np.einsum("oi,fik->fok", self.Ca - self.Da @ Kx, X) + np.einsum("oj,fjk->fok", self.Dw, self.E)
             - np.einsum("oa,fak->fok", self.Da, KP))
        U = -np.einsum("ai,fik->fak", Kx, X) - KP
        n = self.model.n
        R = np.einsum("bi,fik->fbk", self.model.Jt[self.bars], X[:, n:2 * n])
        return H, U, R, Acl

    def realisable(self, U, R, ct_range=DEFAULT_CT_RANGE):
        """Per bar, for the Gaussian closed loop: the fraction of time the requested total bar
        torque T = ct_nom r + u_a is non-dissipative (T r < 0), and the fraction it is exactly
        realisable by a damper with Ct in ct_range x ct_nom (T / r in [Ct_min, Ct_max]; T / r of
        zero-mean jointly Gaussian T, r is a shifted, scaled Cauchy variable)."""
        ct = self.model.ct_bar[self.bars]
        T = ct[None, :, None] * R + U

        def cov(a, b):
            return np.trapezoid(np.real(np.einsum("fa,fba,fb->f", a, self.S, np.conj(b))), self.f)

        nd, ok = [], []
        for i in range(self.na):
            vT, vr, c = cov(T[:, i], T[:, i]), cov(R[:, i], R[:, i]), cov(T[:, i], R[:, i])
            rho = np.clip(c / np.sqrt(vT * vr), -1, 1)
            nd.append(np.arccos(rho) / np.pi)
            m = c / vr
            sc = np.sqrt(max(vT * vr - c * c, 1e-300)) / vr
            lo, hi = ct_range[0] * ct[i], ct_range[1] * ct[i]
            ok.append((np.arctan((hi - m) / sc) - np.arctan((lo - m) / sc)) / np.pi)
        return np.array(nd), np.array(ok)

    def closed_loop(self, K):
        """(seat FRF (F, 5, 4), torque FRF (F, na, 4), bar-rate FRF (F, na, 4)) under u = -K x."""
        Acl = self.A - self.Ba @ K
        Z = self.jw[:, None, None] * np.eye(self.ns)[None] - Acl[None]
        X = np.linalg.solve(Z, np.einsum("ij,fjk->fik", self.Bw, self.E))  # (F, ns, 4)
        H = np.einsum("oi,fik->fok", self.Ca - self.Da @ K, X) + np.einsum("oj,fjk->fok", self.Dw, self.E)
        U = -np.einsum("ai,fik->fak", K, X)
        n = self.model.n
        R = np.einsum("bi,fik->fbk", self.model.Jt[self.bars], X[:, n:2 * n])
        return H, U, R, Acl

    def metrics(self, H):
        return spectral.metrics_from_psd(self.f, spectral.output_psd(H, self.S))

    def rms(self, H):
        P = spectral.output_psd(H, self.S)
        return np.sqrt(np.trapezoid(P, self.f, axis=0))

    def open_loop_frf(self):
        """Hw (F, 5, 4) per unit tire elevation, Hu (F, 5, na) per unit bar torque (mechanical part)."""
        if self._ol is None:
            n2 = 2 * self.model.n
            Am = self.A[:n2, :n2]
            Z = self.jw[:, None, None] * np.eye(n2)[None] - Am[None]
            Bw = np.einsum("ij,fjk->fik", self.cr.B[:n2, :8], self.E)
            Xw = np.linalg.solve(Z, Bw)
            Xu = np.linalg.solve(Z, np.broadcast_to(self.Ba[:n2], (len(self.f),) + self.Ba[:n2].shape))
            Ca = self.Ca[:, :n2]
            Hw = np.einsum("oi,fik->fok", Ca, Xw) + np.einsum("oj,fjk->fok", self.Dw, self.E)
            Hu = np.einsum("oi,fik->fok", Ca, Xu) + self.Da[None]
            self._ol = (Hw, Hu)
        return self._ol

    def noncausal(self, rho):
        """Per-frequency optimum (see module docstring, 2): closed-loop seat FRF (F, 5, 4), torque FRF."""
        Hw, Hu = self.open_loop_frf()
        wts = np.stack([np.abs(iso2631.frequency_response(spectral.WEIGHTING_OF[a], self.f)) ** 2 for a in AXES[:3]], 1)
        Q = wts * KW[None]  # (F, 3)
        Hu3, Hw3 = Hu[:, :3], Hw[:, :3]
        Mtx = np.einsum("foa,fo,fob->fab", np.conj(Hu3), Q, Hu3) + rho * np.eye(self.na)[None]
        rhs = np.einsum("foa,fo,fok->fak", np.conj(Hu3), Q, Hw3)
        # u = -G z; G independent of the input spectrum (it minimises for every z)
        G = np.stack([np.linalg.lstsq(Mtx[k], rhs[k], rcond=1e-13)[0] for k in range(len(self.f))])
        H = Hw - np.einsum("foa,fak->fok", Hu, G)
        return H, -G


def fmt_m(m):
    return " ".join(f"{m.weighted[a]:8.4f}" for a in AXES)


def clipped_eval(axle, load, speed_kmh, gains, plant, episodes, seed0=10000):
    """Clipped-optimal semi-active laws from LQR gains, run in TorsioRide-v0 (module doc, 3).

    ``gains``: {name: K (na x ns)}; the passive action is run as well.  Returns
    {name: agents.evaluation.episodes.summarise(...)}."""
    import gymnasium as gym

    import torsioride_env  # noqa: F401
    from agents.evaluation.episodes import summarise
    from torsioride_env.control.laws import passive

    res = {}
    for name, K_full in [("passive", None)] + list(gains.items()):
        eps = []
        for k in range(episodes):
            env = gym.make("TorsioRide-v0", axle=axle, load=load, speed_kmh=speed_kmh, obs_mode="state")
            u = env.unwrapped
            core = u.core
            assert core.ns == plant.ns and np.array_equal(core.bars, plant.bars)
            Jr = core.d.bar_rate[core.bars]  # (nb, ns)
            ct_nom_b = np.repeat(core.ct_nom, 2)
            a_pass = passive(env).action
            obs, info = env.reset(seed=seed0 + k)
            done = False
            while not done:
                if K_full is None:
                    a = a_pass
                else:
                    x = u._st.x[0]
                    r = Jr @ x
                    T = ct_nom_b * r - K_full @ x  # requested total bar torque (damper: +Ct r)
                    num = (T * r).reshape(-1, 2).sum(1)
                    den = (r * r).reshape(-1, 2).sum(1) + 1e-30
                    ct = np.clip(num / den, core.ct_min, core.ct_max)
                    a = core.ct_to_unit(ct).astype(np.float32)
                obs, rew, term, trunc, info = env.step(a)
                done = term or trunc
            eps.append({"A8": float(info["A8"]), "a_v": float(info["a_v"]),
                        "weighted": {a: float(v) for a, v in info["rms_weighted"].items() if not a.startswith("_")},
                        "unweighted": {a: float(v) for a, v in info["rms_unweighted"].items() if not a.startswith("_")},
                        "damper_power_rms": None, "damper_power_mean": None, "travel_rms": None,
                        "travel_max": None, "seed": seed0 + k})
            env.close()
        res[name] = summarise(eps)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--axle", default="front,rear,both")
    ap.add_argument("--load", default="unloaded")
    ap.add_argument("--speed-kmh", type=float, default=5.0)
    ap.add_argument("--rho-decades", type=int, nargs=2, default=(-14, -4))
    ap.add_argument("--clipped", action="store_true", help="also run the clipped semi-active law in the env")
    ap.add_argument("--clipped-rho", type=float, nargs="*", default=None,
                    help="rho values for the clipped law (default: the best active rho and 3 larger ones)")
    ap.add_argument("--clipped-mech", action="store_true",
                    help="also the clipped law with the gain's ISO-filter-state columns zeroed (q, qd feedback only)")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--seed0", type=int, default=10000, help="first evaluation terrain seed")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    speed = args.speed_kmh / 3.6
    p = load_params(args.load)
    rhos = [10.0 ** e for e in range(args.rho_decades[0], args.rho_decades[1] + 1)]
    out = {}
    for axle in args.axle.split(","):
        t0 = time.time()
        model = assemble(p, axle)
        pl = Plant(model, speed)
        ref = spectral.ride_metrics(model, speed)
        H0, _, R0, _ = pl.closed_loop(np.zeros((pl.na, pl.ns)))
        m0 = pl.metrics(H0)
        err = abs(m0.A8 - ref.A8)
        print(f"\n=== {axle} suspended, {args.load}, {args.speed_kmh:g} km/h: ns = {pl.ns}, {pl.na} bar torques")
        print(f"sanity: K = 0 A8 = {m0.A8:.8f}, spectral.ride_metrics A8 = {ref.A8:.8f}, |diff| = {err:.1e}")
        if err > 1e-6:
            raise SystemExit("sanity check failed")
        rate0 = pl.rms(R0)
        print(f"passive bar-rate rms (rad/s): {np.array2string(rate0, precision=4)}; "
              f"damper torque rms at Ct_max=10 Ct_nom ~ {10 * model.ct_bar[pl.bars[0]] * rate0.max():.0f} N m")
        hdr = f"{'controller':<26}{'rho':>9}" + "".join(f"{'aw_' + a:>9}" for a in AXES) + \
            f"{'a_v':>9}{'A(8)':>9}{'dA8 %':>8}{'tau_rms Nm':>12}"
        print(hdr)
        print("-" * len(hdr))

        def row(name, rho, m, tau=None):
            ch = 100 * (m.A8 - m0.A8) / m0.A8
            print(f"{name:<26}{'' if rho is None else f'{rho:9.0e}':>9}" + "".join(f"{m.weighted[a]:9.4f}" for a in AXES)
                  + f"{m.a_v:9.4f}{m.A8:9.4f}{ch:+8.1f}" + ("" if tau is None else f"{tau:12.1f}"))
            return ch

        row("passive (open loop)", None, m0)
        recs = {"passive": {**m0.as_dict(), "bar_rate_rms": rate0.tolist()}, "lqr": [], "noncausal": []}
        best = None
        def assess(label, rho, H, U, R, Acl):
            """Print one closed loop's row; None if it is unstable, else (metrics, torque rms, record)."""
            stab = float(np.max(np.linalg.eigvals(Acl).real))
            m = pl.metrics(H)
            tau = float(np.sqrt(np.sum(pl.rms(U) ** 2) / pl.na))
            ch = row(label, rho, m, tau)
            nd, ok = pl.realisable(U, R)
            print(f"{'':<35}request non-dissipative {np.mean(nd):.2f} of the time, damper-realisable {np.mean(ok):.2f}"
                  " (mean over bars)")
            if stab >= 0:
                print(f"   (closed loop unstable: max Re = {stab:.3g})")
                return None
            return m, tau, {"rho": rho, **m.as_dict(), "A8_change_pct": ch, "tau_rms": tau, "max_real_eig": stab,
                            "nondissipative_frac": nd.tolist(), "realisable_frac": ok.tolist()}

        for rho in rhos:
            try:
                K = pl.lqr(rho)
            except Exception as e:  # noqa: BLE001
                print(f"LQR rho={rho:.0e}: {e}")
                continue
            got = assess("active LQR (white-input)", rho, *pl.closed_loop(K))
            if got is None:
                continue
            m, tau, rec = got
            recs["lqr"].append(rec)
            if best is None or m.A8 < best[1].A8:
                best = (rho, m, K, tau)
        sh = pl.shaping()
        print(f"   terrain shaping fit (rms log-PSD error, common / difference mode): "
              f"{sh['fit_err'][0]:.2f} / {sh['fit_err'][1]:.2f}")
        recs["coloured"] = []
        best_c = None
        for rho in rhos:
            try:
                Kx, Kwt = pl.lqr_coloured(rho)
            except Exception as e:  # noqa: BLE001
                print(f"coloured LQR rho={rho:.0e}: {e}")
                continue
            got = assess("active LQR (terrain model)", rho, *pl.closed_loop_coloured(Kx, Kwt))
            if got is None:
                continue
            m, tau, rec = got
            recs["coloured"].append(rec)
            if best_c is None or m.A8 < best_c[1].A8:
                best_c = (rho, m, tau)
        for rho in [0.0] + rhos:
            H, G = pl.noncausal(rho)
            m = pl.metrics(H)
            Pu = spectral.output_psd(G, pl.S)
            tau = float(np.sqrt(np.sum(np.trapezoid(Pu, pl.f, axis=0)) / pl.na))
            ch = row("non-causal per-f optimum", rho if rho else None, m, tau)
            recs["noncausal"].append({"rho": rho, **m.as_dict(), "A8_change_pct": ch, "tau_rms": tau})
        rho_b, m_b, K_b, tau_b = best
        ch_b = 100 * (m_b.A8 - m0.A8) / m0.A8
        print(f"best active LQR: rho = {rho_b:.0e}, A8 {m0.A8:.4f} -> {m_b.A8:.4f} m/s^2 ({ch_b:+.1f} %), "
              f"tau rms {tau_b:.0f} N m")
        if best_c is not None:
            ch_c = 100 * (best_c[1].A8 - m0.A8) / m0.A8
            print(f"best terrain-model LQR: rho = {best_c[0]:.0e}, A8 -> {best_c[1].A8:.4f} m/s^2 ({ch_c:+.1f} %), "
                  f"tau rms {best_c[2]:.0f} N m")
            recs["best_coloured"] = {"rho": best_c[0], **best_c[1].as_dict(), "A8_change_pct": ch_c, "tau_rms": best_c[2]}
        # which axis limits a_v: share of a_v^2
        nc0 = pl.metrics(pl.noncausal(0.0)[0])
        for lab, m in (("passive", m0), ("best LQR", m_b)) + ((("terr. LQR", best_c[1]),) if best_c else ()) \
                + (("noncausal", nc0),):
            s = KW * np.array([m.weighted["x"] ** 2, m.weighted["y"] ** 2, m.weighted["z"] ** 2])
            if m.a_v < 1e-6:
                print(f"a_v^2 shares {lab:>9}: a_v = {m.a_v:.1e} (numerically zero)")
                continue
            print(f"a_v^2 shares {lab:>9}: x {s[0] / s.sum():.3f}  y {s[1] / s.sum():.3f}  z {s[2] / s.sum():.3f}")
        recs["best_lqr"] = {"rho": rho_b, **m_b.as_dict(), "A8_change_pct": ch_b, "tau_rms": tau_b}
        if args.clipped:
            crhos = args.clipped_rho or [rho_b * 10.0 ** k for k in range(0, 4)]
            recs["clipped"] = []
            gains = {}
            n2 = 2 * model.n
            for rho in crhos:
                K = pl.lqr(rho)
                gains[f"clipped_lqr_{rho:.0e}"] = K
                if args.clipped_mech:  # only q, qd (which the "state" observation holds), no ISO filter states
                    Km = K.copy()
                    Km[:, n2:] = 0.0
                    gains[f"clipped_lqr_{rho:.0e}_qqd"] = Km
            r = clipped_eval(axle, args.load, args.speed_kmh, gains, pl, args.episodes, args.seed0)
            ref_env = r["passive"]["A8"]
            print(f"clipped semi-active in TorsioRide-v0 ({args.episodes} x 30 s, seeds {args.seed0}..): "
                  f"passive A8 {ref_env:.4f}")
            for name in gains:
                ch = 100 * (r[name]["A8"] - ref_env) / ref_env
                w = r[name]["weighted"]
                print(f"  {name:<26} A8 {r[name]['A8']:.4f} ({ch:+.1f} %); aw x {w['x']:.4f} y {w['y']:.4f} "
                      f"z {w['z']:.4f} roll {w['roll']:.4f} pitch {w['pitch']:.4f}")
                recs["clipped"].append({"name": name, "clipped": r[name], "A8_change_pct": ch})
            recs["clipped_passive"] = r["passive"]
        print(f"({time.time() - t0:.0f} s)")
        out[axle] = recs
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1, default=float)
    return out


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    main()
