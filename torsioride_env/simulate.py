"""Time-domain simulation of the ride model: exact discretisation, semi-active dampers, lift-off.

Units: SI (s, m, rad, N, N m); accelerations m/s^2 and rad/s^2.

State (per vehicle) ``x = [q, qd, xf]``: the model coordinates (reduced, see
:class:`torsioride_env.model.RideModel`), their rates, and the states of the ISO 2631-1
filters (Wd, Wd, Wk, We, We on seat x, y, z, roll, pitch), which are part of the same linear
system so that the weighted signals are exact.  Each weighting is a cascade whose first stage is
the band-limiting filter Hh Hl; its output is the "unweighted" (0.4-100 Hz) signal, read from
the same states (``filter_out`` rows 5-9).  Inputs: ``w = [z0 (4), z0d (4)]`` tire elevations and rates (held over a step at the
mean of its end values), ``tau`` (8) torsion-bar torques in addition to the damping that
is built into the matrices, ``f_lift`` (4) vertical tire forces that cancel tension when a
tire leaves the ground (eq. 19 of the paper).

One step of length ``dt`` (zero-order-hold discretisation, matrix exponential, so the stiff
bushing modes are integrated exactly and unconditionally stable)::

    y      = Phi x + Gw w + Gl f_lift
    tau    = dC * (Jt q(x+) - Jt q(x)) / dt   (implicit: damper moment from the step's mean rate)
    x+     = y + Gt tau

``dC >= 0`` is the commanded torsional damping above ``ct_base`` (the damping inside Phi),
per torsion bar.  The held torque gives the damper exactly the impulse dC * (rotation increment)
over the step, and tau * rotation increment >= 0 (dissipative) for any dC.  This "mean-rate"
form is far more accurate than the end-of-step rate when the damping jumps (the light links
then settle within microseconds): with damping switching between 0.1 and 10 times nominal
every 10 ms, two 5 ms steps per control period agree with the rediscretised reference to
0.3 % in weighted rms.  Solving the implicit relation needs only the 8x8 matrix ``I - G dC``
(G = Jt q-rows of Gt / dt), so all vehicles share Phi, Gw, Gt and a batch step is a matrix
product.
The reference integration (``DiscreteRide.build(model, dt, ct_actual)`` with ``dC = 0``) instead
rediscretises the model with the actual damping; tests show the two agree.

f_lift is explicit: computed from the start-of-step state, it equals ``-F`` for every tire
whose total vertical force ``F = F0 + F_dyn`` would be tensile, so that tire transmits no
force while it is out of contact.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.linalg import block_diag
from scipy.signal import cont2discrete

from . import iso2631
from .model import SEAT_OUTPUTS, RideModel
from .spectral import UNWEIGHTED, WEIGHTING_OF

#: one ISO weighting filter per seat channel; its band-limiting stage (Hh Hl, the first 4 of its
#: states) is the "unweighted" (UNWEIGHTED = "band", 0.4-100 Hz) signal of that channel, read from
#: the same states (iso2631.analog_ss_band_tap), so no separate band filters are integrated
FILTER_CHANNELS = tuple((f"w_{a}", WEIGHTING_OF[a], k) for k, a in enumerate(SEAT_OUTPUTS))
assert UNWEIGHTED == "band"  # the tap is the "band" filter (checked per weighting in analog_ss_band_tap)


@dataclass(frozen=True, eq=False)
class ContinuousRide:
    """Continuous-time augmented system xdot = A x + B u, u = [w (8), tau (8), f_lift (4)]."""

    model: RideModel
    ct_base: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Ca: np.ndarray  # seat accelerations = Ca x + Da u
    Da: np.ndarray
    nf: int  # number of filter states

    @staticmethod
    def build(model: RideModel, ct_base: np.ndarray | None = None, filters: bool = True) -> "ContinuousRide":
        n = model.n
        ct_base = model.ct_bar.copy() if ct_base is None else np.asarray(ct_base, dtype=float)
        if ct_base.shape != (8,) or np.any(ct_base < 0):
            raise ValueError("ct_base must be 8 non-negative torsional damping values (N m s/rad)")
        C = model.C + model.Jt.T @ np.diag(ct_base - model.ct_bar) @ model.Jt
        Minv = np.linalg.inv(model.M)
        Am = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ model.K, -Minv @ C]])
        Bu = np.hstack([model.Bk, model.Bc, model.Gt, model.Gl])  # n x 20
        Bm = np.vstack([np.zeros((n, Bu.shape[1])), Minv @ Bu])
        Ca = model.seat_map @ Am[n:]
        Da = model.seat_map @ Bm[n:]
        if not filters:
            return ContinuousRide(model, ct_base, Am, Bm, Ca, Da, 0)
        Afs, Bfs, Cfs = [], [], []
        for _, wname, k in FILTER_CHANNELS:
            Af, Bf, Cf, Df, _ = iso2631.analog_ss_band_tap(wname)
            if np.any(np.asarray(Df) != 0):
                raise ValueError(f"weighting {wname} has a feed-through term; not supported")
            Afs.append(np.asarray(Af, float))
            Bfs.append(np.asarray(Bf, float).reshape(-1, 1) @ np.eye(1, 5, k))  # driven by seat channel k
            Cfs.append(np.asarray(Cf, float).reshape(1, -1))
        Af = block_diag(*Afs)
        Bf = np.vstack(Bfs)  # nf x 5
        nf = Af.shape[0]
        A = np.block([[Am, np.zeros((2 * n, nf))], [Bf @ Ca, Af]])
        B = np.vstack([Bm, Bf @ Da])
        return ContinuousRide(model, ct_base, A, B, np.hstack([Ca, np.zeros((5, nf))]), Da, nf)

    @cached_property
    def filter_out(self) -> np.ndarray:
        """(10 x ns): weighted (5) then band-limited unweighted (5) seat signals from the state."""
        w, u = [], []
        for _, wname, _ in FILTER_CHANNELS:
            _, _, Cf, _, Cb = iso2631.analog_ss_band_tap(wname)
            w.append(np.asarray(Cf, float).reshape(1, -1))
            u.append(np.asarray(Cb, float).reshape(1, -1))
        n2 = 2 * self.model.n
        return np.hstack([np.zeros((2 * len(w), n2)), np.vstack([block_diag(*w), block_diag(*u)])])


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (Phi, Gamma) of x' = A x + B u over dt (s)."""
    ns, nu = B.shape
    Phi, Gam, *_ = cont2discrete((A, B, np.zeros((0, ns)), np.zeros((0, nu))), dt, method="zoh")
    return Phi, Gam


@dataclass(frozen=True, eq=False)
class DiscreteRide:
    """Shared discrete-time matrices of one configuration (see module docstring)."""

    cont: ContinuousRide
    dt: float
    Phi: np.ndarray
    Gw: np.ndarray
    Gt: np.ndarray
    Gl: np.ndarray
    G: np.ndarray = field(repr=False)  # bar-rotation rows of Gt, / dt (8 x 8)

    @staticmethod
    def build(model: RideModel, dt: float, ct_base=None, filters: bool = True) -> "DiscreteRide":
        if not (np.isfinite(dt) and 0 < dt <= 0.02):
            raise ValueError(f"internal time step must be in (0, 0.02] s, got {dt}")
        cont = ContinuousRide.build(model, ct_base, filters)
        Phi, Gam = zoh(cont.A, cont.B, dt)
        n = model.n
        # Structural zeros: Phi = expm(A dt) is exactly zero where state j cannot reach state i in
        # the graph of A (e.g. the ISO filters never act on the vehicle, and the filters of
        # different axes are uncoupled); expm leaves ~1e-17 of rounding there: clear it (the
        # batched step relies on that sparsity, see envs.core._build_fused)
        reach = (np.abs(cont.A) > 0) | np.eye(len(cont.A), dtype=bool)
        for _ in range(int(np.ceil(np.log2(len(reach)))) + 1):
            reach = (reach.astype(np.int64) @ reach.astype(np.int64)) > 0
        assert np.abs(Phi[~reach]).max(initial=0.0) < 1e-12 * np.abs(Phi).max()
        Phi[~reach] = 0.0
        Gw, Gt, Gl = Gam[:, :8], Gam[:, 8:16], Gam[:, 16:20]
        G = model.Jt @ Gt[:n] / dt
        return DiscreteRide(cont, dt, Phi, Gw, Gt, Gl, G)

    # ------------------------------------------------------------------ geometry of the state
    @property
    def model(self) -> RideModel:
        return self.cont.model

    @property
    def ns(self) -> int:
        return self.Phi.shape[0]

    @cached_property
    def bar_rate(self) -> np.ndarray:
        """(8 x ns): relative rotation rate of each torsion bar."""
        n = self.model.n
        out = np.zeros((8, self.ns))
        out[:, n:2 * n] = self.model.Jt
        return out

    @cached_property
    def bar_rot(self) -> np.ndarray:
        n = self.model.n
        out = np.zeros((8, self.ns))
        out[:, :n] = self.model.Jt
        return out

    @cached_property
    def tire_force_x(self) -> np.ndarray:
        """Dynamic vertical tire force (N, upward on the axle) = tire_force_x @ x + tire_force_w @ w."""
        m = self.model
        n = m.n
        out = np.zeros((4, self.ns))
        out[:, :n] = -m.k_tire_z[:, None] * m.Jz
        out[:, n:2 * n] = -m.c_tire_z[:, None] * m.Jz
        return out

    @cached_property
    def tire_force_w(self) -> np.ndarray:
        m = self.model
        return np.hstack([np.diag(m.k_tire_z), np.diag(m.c_tire_z)])

    @cached_property
    def F0(self) -> np.ndarray:
        return self.model.static_tire_loads

    @cached_property
    def filter_out(self) -> np.ndarray:
        return self.cont.filter_out

    # ------------------------------------------------------------------ stepping
    def damper_solver(self, dC: np.ndarray) -> np.ndarray:
        """(N, 8, 8) inverse of I - G diag(dC) for extra damping dC (N, 8) >= 0."""
        dC = np.atleast_2d(dC)
        if np.any(dC < 0):
            raise ValueError("extra damping dC must be >= 0 (semi-active: dissipative only)")
        return np.linalg.inv(np.eye(8)[None] - self.G[None] * dC[:, None, :])

    def step(self, x: np.ndarray, w: np.ndarray, dC: np.ndarray | None = None, Winv: np.ndarray | None = None,
             w_now: np.ndarray | None = None):
        """Advance a batch ``x`` (N, ns) by one step.

        w: (N, 8) inputs held over the step; w_now: (N, 8) inputs at the start of the step
        (for the lift-off test; default ``w``); dC: (N, 8) extra damping.  Returns
        ``(x_next, tau, f_lift)``; ``tau / dC`` is the bar's mean rotation rate over the step."""
        F = self.F0 + x @ self.tire_force_x.T + (w if w_now is None else w_now) @ self.tire_force_w.T
        y = x @ self.Phi.T + w @ self.Gw.T
        f_lift = None
        if np.any(F < 0):
            f_lift = np.where(F < 0, -F, 0.0)
            y += f_lift @ self.Gl.T
        tau = None
        if dC is not None:
            if Winv is None:
                Winv = self.damper_solver(dC)
            r = (y - x) @ self.bar_rot.T / self.dt  # mean bar rate over the step (without tau)
            s = np.einsum("nij,nj->ni", Winv, r)
            tau = dC * s
            y += tau @ self.Gt.T
        return y, tau, f_lift


def quasi_static_state(d: DiscreteRide, w0: np.ndarray) -> np.ndarray:
    """State (ns,) of the vehicle resting on the terrain at the start of a record: the static
    deflection under the tire elevations w0[:4] and its rate under w0[4:] (filters at rest).
    Starting there instead of at x = 0 avoids a start-up transient of the size of the terrain."""
    m = d.model
    n = m.n
    x = np.zeros(d.ns)
    x[:n] = np.linalg.solve(m.K, m.Bk @ w0[:4])
    x[n:2 * n] = np.linalg.solve(m.K, m.Bk @ w0[4:8])
    return x


def terrain_inputs(record) -> np.ndarray:
    """(T, 8) input samples [z0, z0d] of a terrain record (wheel order FL, FR, RL, RR)."""
    return np.hstack([record.z, record.zdot])


def held_inputs(w: np.ndarray) -> np.ndarray:
    """Inputs held over each step: the mean of the samples at both ends (T-1, 8)."""
    return 0.5 * (w[1:] + w[:-1])


@dataclass(frozen=True)
class SimResult:
    t: np.ndarray  # (T,)
    seat: np.ndarray  # raw seat accelerations (T, 5)
    weighted: np.ndarray  # ISO-weighted (T, 5)
    unweighted: np.ndarray  # band-limited (T, 5)
    tire_force: np.ndarray  # total vertical contact force (T, 4), N (0 while lifted off)
    bar_rate: np.ndarray  # (T, 8) rad/s
    tau: np.ndarray  # (T, 8) extra damper torque, N m
    lift_fraction: float  # fraction of steps with any tire off the ground


def simulate(model: RideModel, record, ct: np.ndarray | float | None = None, chunk: int = 20000,
             x0: np.ndarray | None = None) -> SimResult:
    """Simulate one vehicle on a terrain record with constant torsional damping.

    ``ct``: torsional damping of each of the 8 bars (N m s/rad; scalar = all bars; None =
    nominal).  Starts from :func:`quasi_static_state` unless ``x0`` is given.  The matrices are built with that damping, so the run is the exact ZOH solution
    of the linear model apart from lift-off.  Time step = the record's ``dt``."""
    dt = float(record.t[1] - record.t[0])
    ct_arr = model.ct_bar.copy() if ct is None else np.broadcast_to(np.asarray(ct, float), (8,)).copy()
    ct_arr[model.ct_bar == 0] = 0.0  # bars of rigid axles do not exist
    d = DiscreteRide.build(model, dt, ct_arr)
    return run(d, terrain_inputs(record), record.t, chunk=chunk, x0=x0)


def run(d: DiscreteRide, w: np.ndarray, t: np.ndarray, dC: np.ndarray | None = None, chunk: int = 20000,
        x0: np.ndarray | None = None) -> SimResult:
    """Run a single vehicle over input samples ``w`` (T, 8) with constant extra damping dC."""
    T = w.shape[0]
    ns = d.ns
    x = quasi_static_state(d, w[0]) if x0 is None else np.asarray(x0, float).copy()
    wh = held_inputs(w)
    X = np.empty((T, ns))
    TAU = np.zeros((T, 8))
    FL = np.zeros((T, 4))
    X[0] = x
    Winv = d.damper_solver(dC[None]) if dC is not None else None
    Gw_T = d.Gw.T
    tfx, tfw = d.tire_force_x, d.tire_force_w
    n_lift = 0
    for c0 in range(0, T - 1, chunk):
        c1 = min(T - 1, c0 + chunk)
        G = wh[c0:c1] @ Gw_T
        Fw = d.F0 + w[c0:c1] @ tfw.T
        for k in range(c0, c1):
            F = Fw[k - c0] + tfx @ x
            if dC is None and F.min() >= 0.0:
                x = d.Phi @ x + G[k - c0]
            else:
                xb, tau, fl = d.step(x[None], wh[k][None], None if dC is None else dC[None], Winv, w[k][None])
                x = xb[0]
                if tau is not None:
                    TAU[k + 1] = tau[0]
                if fl is not None:
                    FL[k + 1] = fl[0]
                    n_lift += 1
            X[k + 1] = x
    if not np.all(np.isfinite(X)):
        raise FloatingPointError("simulation produced non-finite state")
    u = np.hstack([w, TAU, FL])
    seat = X @ d.cont.Ca.T + u @ d.cont.Da.T
    filt = X @ d.filter_out.T if d.cont.nf else np.full((T, 10), np.nan)
    tire = np.maximum(d.F0 + X @ tfx.T + w @ tfw.T, 0.0)  # transmitted (contact) force
    return SimResult(t=t, seat=seat, weighted=filt[:, :5], unweighted=filt[:, 5:], tire_force=tire,
                     bar_rate=X @ d.bar_rate.T, tau=TAU, lift_fraction=n_lift / max(T - 1, 1))
