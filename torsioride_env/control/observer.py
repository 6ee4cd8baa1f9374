"""State sources of the model-based controllers: the oracle decoder and the Kalman filter.

Units: SI (m, rad, m/s, rad/s, N m, N m s/rad, s).  Sign conventions of
:mod:`torsioride_env.simulate` (a bar's damper torque is +Ct x its rotation rate).

A controller asks its source for the mechanical state ``x = [q, qd]`` (the model's reduced
coordinates and rates, absolute from static equilibrium) of every vehicle, then tells it the
damping it commanded (:meth:`commanded`), which the filter needs for its prediction.

* :class:`OracleState` (``obs_mode="state"``, the *oracle* track): decodes ``q, qd`` from the
  observation, exact.
* :class:`KalmanState` (``obs_mode="sensors"``): a Kalman filter on the linear ride model,
  designed from the public model layer only (nominal parameters; :class:`simulate.ContinuousRide`)
  and the env's public face (``obs_names``, ``obs_scale``, ``sensor_rms``, ``config``):

  - state ``s = [x (2n), z (4)]``: the model state and the terrain elevation under each tire,
    a first-order shaping filter per wheel track ``z' = -a z + eta`` (eta white), which gives the
    elevation PSD ``2 q / ((2 pi f)^2 + a^2)`` (one-sided, m^2/Hz); ``q`` matches the identified
    terrain PSD ``alpha n^-beta`` (:class:`terrain.TerrainSpec`) at the speed in use at
    ``F_MATCH`` Hz, ``a = 2 pi v n_min``; the tire-rate input is ``z' = -a z + eta`` (its white part
    drives the model through the tire damping);
  - prediction over a control period ``Tc`` (exact zero-order hold of the model with ``Ct_min``
    inside, the damping above it applied with the env's implicit mean-rate rule, so the prediction
    is stable for every damping in the box): the applied damping is known (the command and the
    env's first-order actuator, ``config.lag_weights``, from the observed applied damping);
  - measurement model: every measured entry of the ``sensors`` observation (seat and axle
    accelerometers with their input feed-through, gyros, bar rotations and rates), noise
    ``sensor_rms`` (bias treated as noise), delayed by ``config.sensor_delay`` control steps: the
    measurement updates the estimate of the instant it was taken, which is then predicted forward;
  - gain: a time-varying Kalman filter, the covariance propagated per vehicle through the
    prediction's (damping-dependent) linear map and updated with the damping-dependent
    measurement rows; it starts from the steady-state prior at the nominal damping
    (``scipy.linalg.solve_discrete_are``).  (A fixed steady-state gain diverged under bang-bang
    damping.)
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov, solve_discrete_are

from torsioride_env import terrain
from torsioride_env.control.face import env_config, reduced_coords
from torsioride_env.params import load_params
from torsioride_env.simulate import ContinuousRide

#: frequency (Hz) where the shaping filter's PSD equals the identified terrain PSD
F_MATCH = 1.5


def reduced_index(names, model, kind):
    return np.array([list(names).index(f"{kind}_{c}") for c in reduced_coords(model)])


class OracleState:
    """``[q, qd]`` decoded from the oracle ``state`` observation."""

    track = "state"

    def __init__(self, env):
        u = env_config(env)
        names, scale = list(u.obs_names), np.asarray(u.obs_scale, float)
        self.q_idx = reduced_index(names, u.model, "q")
        self.qd_idx = reduced_index(names, u.model, "qd")
        self.q_scale, self.qd_scale = scale[self.q_idx], scale[self.qd_idx]

    def reset(self):
        pass

    def __call__(self, obs):
        obs = np.asarray(obs, float)
        return np.concatenate([obs[..., self.q_idx] * self.q_scale, obs[..., self.qd_idx] * self.qd_scale], axis=-1)

    def commanded(self, ct):
        pass

    def replace_last(self, ct):
        pass


def _van_loan(A, G, Qc, T):
    """(Phi, Qd) of x' = A x + G eta, E[eta eta^T] = Qc delta(t), over T, for a stable A:
    Qd = Pss - Phi Pss Phi^T with the stationary covariance A Pss + Pss A^T + G Qc G^T = 0 (exact,
    and well conditioned with the model's stiff bushing modes, unlike Van Loan's exponential)."""
    Phi = expm(A * T)
    Pss = solve_continuous_lyapunov(A, -G @ Qc @ G.T)
    Pss = 0.5 * (Pss + Pss.T)
    Qd = Pss - Phi @ Pss @ Phi.T
    return Phi, 0.5 * (Qd + Qd.T)


def _augmented(cr: ContinuousRide, bars, a_c: float):
    """Continuous (A, Bt, G) of s = [x, z]: terrain z' = -a_c z + eta."""
    A, B = cr.A, cr.B
    n2 = A.shape[0]
    Bz, Bzd = B[:, :4], B[:, 4:8]
    Aa = np.zeros((n2 + 4, n2 + 4))
    Aa[:n2, :n2] = A
    Aa[:n2, n2:] = Bz - a_c * Bzd
    Aa[n2:, n2:] = -a_c * np.eye(4)
    Bt = np.vstack([B[:, 8 + np.asarray(bars)], np.zeros((4, len(bars)))])
    G = np.vstack([Bzd, np.eye(4)])
    return Aa, Bt, G


class KalmanState:
    """Steady-state Kalman filter on the ``sensors`` observation (module docstring)."""

    track = "sensors"
    full = False  #: True: the estimate is [q, qd, z] (the terrain elevations under the tires too)

    def __init__(self, env, noise_floor: float = 1e-3):
        u = env_config(env)
        cfg, m = u.config, u.model
        if cfg.obs_mode != "sensors":
            raise ValueError(f"the Kalman filter reads obs_mode='sensors', the environment has {cfg.obs_mode!r}")
        self.n = n = m.n
        links = tuple(u.links)
        bars = np.array([2 * i + s for i in links for s in (0, 1)])
        self.nl, self.nb = len(links), len(bars)
        lo, hi = (np.asarray(c, float) for c in u.ct_bounds)
        self.lo, self.hi = lo, hi
        Tc = self.Tc = float(cfg.control_period)
        self.lag_mean = float(cfg.lag_weights[0])
        self.delay = int(cfg.sensor_delay)
        # terrain shaping filter (nominal terrain of the configuration)
        rough = cfg.roughness
        spec = rough if isinstance(rough, terrain.TerrainSpec) else terrain.TerrainSpec.of(load_params(cfg.load), rough)
        v = terrain.kmh_to_ms(cfg.speed_kmh)
        a_c = 2 * np.pi * v * spec.n_min
        G_t = spec.alpha * v ** (spec.beta - 1) * F_MATCH ** (-spec.beta)  # one-sided temporal PSD, m^2/Hz
        q_eta = 0.5 * G_t * ((2 * np.pi * F_MATCH) ** 2 + a_c ** 2)
        # prediction model: Ct_min inside on the suspended bars (the implicit damping above it)
        ct_base = m.ct_bar.copy()
        ct_base[bars] = np.repeat(lo, 2)
        self.ct_min_bars = np.repeat(lo, 2)
        cr_min = ContinuousRide.build(m, ct_base, filters=False)
        Qc = q_eta * np.eye(4)
        A_min, Bt_min, G_min = _augmented(cr_min, bars, a_c)
        Phi, _ = _van_loan(A_min, G_min, Qc, Tc)
        self.Phi = Phi
        ns = self.ns = Phi.shape[0]
        self.Gam = _zoh_b(A_min, Bt_min, Tc)  # state response to bar torques held over the period
        Jb = np.zeros((self.nb, ns))
        Jb[:, :n] = m.Jt[bars]
        self.Jb = Jb
        self.Gb = Jb @ self.Gam / Tc  # bar-rate response to the bar torques over the period
        # measurement model y = C s + Dt tau (+ noise), SI, in observation order
        names = list(u.obs_names)
        self.meas = [i for i, nm in enumerate(names) if not nm.startswith(("damping_", "preview_"))]
        self.c_idx = np.array([names.index(f"damping_link{i + 1}") for i in links])
        self.scale = np.asarray(u.obs_scale, float)[self.meas]
        C_min, Dt_min, Dz = self._meas_rows(m, cr_min, [names[i] for i in self.meas], bars, a_c, links)
        self.C, self.Dt = C_min, Dt_min
        Jr = np.zeros((self.nb, ns))
        Jr[:, n:2 * n] = m.Jt[bars]
        self.Jr = Jr  # bar rates of the state: the damper torque in the measurement is dC (Jr s)
        noise, bias = (np.asarray(a, float) for a in u.sensor_rms)
        # measurement noise: sensor noise and bias, the white terrain-rate feed-through (averaged over Tc),
        # and a floor (the model's error) of noise_floor x each entry's scale
        Rv = noise ** 2 + bias ** 2 + (Dz ** 2).sum(axis=1) * q_eta / Tc + (noise_floor * self.scale) ** 2
        # steady-state gain at the nominal damping: the predictor's own linear map there (the
        # implicit step of the Ct_min model with the nominal damping), the measurement rows with the
        # nominal damper torque, the process noise of the nominal model
        A_nom, _, G_nom = _augmented(ContinuousRide.build(m, filters=False), bars, a_c)
        _, Qd = _van_loan(A_nom, G_nom, Qc, Tc)
        c_nom = np.repeat(np.asarray(m.ct_bar[bars[::2]], float), 2)
        self.R1 = Jb @ (self.Phi - np.eye(ns)) / Tc  # bar rates over the period without extra damping
        Pe = self._advance(np.eye(ns), np.tile(c_nom, (ns, 1)))[0].T
        Cn = C_min + Dt_min @ ((c_nom - self.ct_min_bars)[:, None] * Jr)
        Qd = Qd + 1e-12 * np.eye(ns) * np.trace(Qd) / ns
        P = solve_discrete_are(Pe.T, Cn.T, Qd, np.diag(Rv))
        S = Cn @ P @ Cn.T + np.diag(Rv)
        self.L = np.linalg.solve(S, Cn @ P).T  # (ns, n_meas)
        self.P0, self.Qd, self.Rm = P, Qd, np.diag(Rv)  # start covariance (the steady prior), noises
        self.rho_err = float(np.abs(np.linalg.eigvals(Pe @ (np.eye(ns) - self.L @ Cn))).max())
        self.q_eta, self.a_c = q_eta, a_c
        self.reset()

    @staticmethod
    def _meas_rows(m, cr, names, bars, a_c, links):
        """(C, Dt, Dz): rows over s, over the bar torques, over the white terrain rate, per measured name."""
        n = m.n
        n2 = 2 * n
        A, B = cr.A, cr.B
        qdd_x, qdd_B = A[n:n2], B[n:n2]  # qdd = qdd_x x + qdd_B [w, tau, f_lift]

        def accel(row):  # row over qdd -> (over s, over tau, over eta)
            c = np.zeros(n2 + 4)
            c[:n2] = row @ qdd_x
            Bw = row @ qdd_B
            c[n2:] = Bw[:4] - a_c * Bw[4:8]
            return c, Bw[8:16][bars], Bw[4:8]

        Tm, L = m.T, [i + 1 for i in links]
        rows = []
        for nm in names:
            if nm in ("acc_x", "acc_y", "acc_z"):
                rows.append(accel(m.seat_map["xyz".index(nm[-1])]))
                continue
            if nm.startswith("axle_acc_link"):
                rows.append(accel(m.Jz[int(nm[len("axle_acc_link"):]) - 1]))
                continue
            c = np.zeros(n2 + 4)
            if nm == "gyro_roll_rate":
                c[n:n2] = Tm[3]
            elif nm == "gyro_pitch_rate":
                c[n:n2] = Tm[4]
            elif nm.startswith("bar_rot_link"):
                c[:n] = m.Jt[2 * (int(nm[len("bar_rot_link"):]) - 1)]
            elif nm.startswith("bar_rate_link"):
                c[n:n2] = m.Jt[2 * (int(nm[len("bar_rate_link"):]) - 1)]
            else:
                raise KeyError(f"no measurement model for observation entry {nm!r}")
            rows.append((c, np.zeros(len(bars)), np.zeros(4)))
        assert len(L) == len(links)
        return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))

    # ------------------------------------------------------------------ running
    def reset(self):
        self.s = None  # posterior at the last measurement's instant, (N, ns)
        self.P = None  # its covariance (N, ns, ns)
        self.dC = None  # damping above Ct_min per bar applied at that instant (N, nb)
        self.hist = []  # applied mean damping per bar of the last steps (oldest first)
        self.c_app = None

    def _advance(self, s, c_bars, P=None):
        """One period of the prediction model with the applied damping per bar ``c_bars`` (N, nb)
        (and the covariance ``P`` through the same linear map, plus the process noise)."""
        dC = c_bars - self.ct_min_bars
        W = np.eye(self.nb)[None] - self.Gb[None] * dC[:, None, :]
        DW = dC[:, :, None] * np.linalg.inv(W)  # torque = D W^-1 R1 s
        sp = s @ self.Phi.T
        r = s @ self.R1.T
        sp += np.einsum("nab,nb->na", DW, r) @ self.Gam.T
        if P is None:
            return sp, dC, None
        F = self.Phi[None] + self.Gam[None] @ DW @ self.R1[None]  # (N, ns, ns)
        Pn = F @ P @ np.swapaxes(F, 1, 2) + self.Qd[None]
        return sp, dC, Pn

    def __call__(self, obs):
        obs = np.asarray(obs, float)
        rows = obs.reshape(-1, obs.shape[-1])
        N = rows.shape[0]
        y = rows[:, self.meas] * self.scale
        self.c_app = self.lo + (rows[:, self.c_idx] + 1.0) * 0.5 * (self.hi - self.lo)
        if self.s is None or self.s.shape[0] != N:
            self.s = np.zeros((N, self.ns))
            self.P = np.tile(self.P0, (N, 1, 1))
            self.dC = np.repeat(self.c_app, 2, axis=1) - self.ct_min_bars
            self.hist = []
        elif len(self.hist) > self.delay:  # the prior at the new measurement's instant
            self.s, self.dC, self.P = self._advance(self.s, self.hist.pop(0), self.P)
        Ck = self.C[None] + self.Dt[None] @ (self.dC[:, :, None] * self.Jr[None])  # (N, nm, ns)
        innov = y - np.einsum("nms,ns->nm", Ck, self.s)
        PCt = self.P @ np.swapaxes(Ck, 1, 2)
        S = Ck @ PCt + self.Rm[None]
        K = np.swapaxes(np.linalg.solve(S, np.swapaxes(PCt, 1, 2)), 1, 2)  # (N, ns, nm)
        self.s = self.s + np.einsum("nsm,nm->ns", K, innov)
        P = self.P - K @ np.swapaxes(PCt, 1, 2)
        self.P = 0.5 * (P + np.swapaxes(P, 1, 2))
        x = self.s
        for c in self.hist:  # forward over the delay
            x = self._advance(x, c)[0]
        out = x if self.full else x[:, :2 * self.n]
        return out.reshape(obs.shape[:-1] + (out.shape[-1],))

    def commanded(self, ct):
        """The damping (N m s/rad per link, (N, nl)) just commanded: its mean applied value over
        the coming control step (the env's first-order actuator from the observed applied damping)."""
        ct = np.asarray(ct, float).reshape(-1, self.nl)
        c_mean = ct + (self.c_app - ct) * self.lag_mean
        self.hist.append(np.repeat(c_mean, 2, axis=1))

    def replace_last(self, ct):
        """The damping actually commanded in place of the last :meth:`commanded` one (a wrapper
        changed the controller's command, e.g. a residual policy)."""
        if self.hist:
            self.hist.pop()
        self.commanded(ct)


def _zoh_b(A, B, T):
    n, m_ = B.shape
    M = np.zeros((n + m_, n + m_))
    M[:n, :n], M[:n, n:] = A, B
    return expm(M * T)[:n, n:]


def state_source(env):
    """The state source of the environment's track: :class:`OracleState` on ``state``,
    :class:`KalmanState` on ``sensors``."""
    return OracleState(env) if env_config(env).config.obs_mode == "state" else KalmanState(env)
