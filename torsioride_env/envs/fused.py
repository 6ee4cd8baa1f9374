"""The step matrices of one configuration, built once (a mixin of :class:`.core.RideCore`).

A control period of ``n_sub`` internal steps is one matrix product on ``[terrain samples of the
step, 1, x]`` (:meth:`FusedSteps._build_fused`: end state, damper right-hand sides, tire forces
and outputs without the damper torques, plus the small correction matrices through which the
per-vehicle damper torques and lift-off forces enter); the passive pre-roll advances
``PREROLL_BLOCK`` control steps per product (:meth:`FusedSteps._build_preroll`).  Units: SI,
as :mod:`torsioride_env.simulate` (states m, rad, m/s, rad/s; torques N m; forces N; s)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from dataclasses import dataclass

import numpy as np

from ..simulate import DiscreteRide
from .linalg import solve as _solve

if TYPE_CHECKING:  # annotations only
    from .state import BatchState

#: control steps per product of the passive pre-roll
PREROLL_BLOCK = 10


@dataclass(eq=False)
class _Sub:
    """Matrices of one internal step length (shared by every vehicle)."""

    h: float
    M: np.ndarray  # (ns + 16, ns + 4 + nb): [x, w_held, w_now] -> [y, F_dyn, bar rates]
    G: np.ndarray  # (nb, nb) bar-rate response to bar torque
    GtT: np.ndarray  # (nb, ns)
    GlT: np.ndarray  # (4, ns)
    GlrT: np.ndarray  # (4, nb)


@dataclass(frozen=True, eq=False)
class Fused:
    """The fused control step of one configuration (:meth:`FusedSteps._build_fused`).  Columns of
    the product: [x_g (ns) | r_j (n_sub nb) | F_j (n_sub 4) | out (n_out) | zero padding]."""

    A: np.ndarray  # [terrain samples | 1 | x0] -> base columns
    Ad: np.ndarray  # the rows of A the filter states do not feed (first n_dense rows)
    n_dense: int
    filt: list  # (c0, c1, block): the filter states' rows on their runs of columns
    Hc: list  # Hc[j]: [tau_0 .. tau_{j-1}] -> r_j correction (numpy path)
    C: np.ndarray  # [tau_0 .. tau_{n_sub-1}] -> corrections of the base columns
    n_in: int
    n_out: int
    H: np.ndarray  # stacked H[j][i] (kernel: tau_i -> r_j)
    HL: np.ndarray  # stacked HL[j][i] (fl_i -> r_j)
    CU: np.ndarray  # stacked CU[j][i] (tau_i -> F_j)
    CL: np.ndarray  # stacked CL[j][i] (fl_i -> F_j)
    CLx: np.ndarray  # fl_i -> x_g and the outputs
    # end stops (envs/stops.py; n_stop = 0 without): the stop coordinates S_j of the internal
    # steps in columns s0 .. s0 + n_stop of the product, their tau_i and fl_i corrections
    s0: int = 0
    n_stop: int = 0
    HS: np.ndarray | None = None  # stacked HS[j][i] (kernel: tau_i -> S_j, i < j)
    LS: np.ndarray | None = None  # stacked LS[j][i] (kernel: fl_i -> S_j, i < j)
    HSc: list | None = None  # HSc[j]: [tau_0 .. tau_{j-1}] -> S_j correction (numpy path)

    @property
    def kern(self) -> tuple:
        """The kernel's correction matrices in the order ``_damper.solve`` takes them."""
        return (self.H, self.HL, self.CU, self.CL, self.CLx)


class FusedSteps:
    """Builds ``fused`` (the fused control step), ``pre`` (pre-roll products) and the input fold;
    the pre-roll and the step-by-step form of the control step."""

    def _build_fused(self):
        """Matrices that advance a whole control period (n_sub internal steps) in one product.

        The internal-step recursion is linear in (x0, inputs) apart from the damper torques tau_j
        and the tire lift-off forces fl_j of the steps, which enter through the shared matrices
        U (= Gt of the suspended bars) and Gl:

            x_j = Phi^j x0 + sum_{i<j} Phi^(j-1-i) (Gw w_i + U tau_i + Gl fl_i)

        so every quantity the step needs (end state, outputs, the implicit damper right-hand
        sides r_j, the tire forces at the start of each internal step) is a "base" part, one
        product of [terrain samples, 1, x0] with a fixed matrix (:meth:`_fused_base`), plus small
        corrections in the tau_i (nb-dimensional, :meth:`_fused_tau`) and fl_i (4,
        :meth:`_fused_lift`).  This is the same arithmetic as the step-by-step loop
        (:meth:`_advance_steps`; the numpy path redoes vehicles with lift-off with it, the
        compiled kernel applies fl_i in the fused step) up to rounding."""
        q = self._fused_parts()
        A = self._fused_base(q)
        H, CU, C, Hc = self._fused_tau(q, A.shape[1])
        HL, CL, CLx = self._fused_lift(q, A.shape[1])
        # The ISO filter states (the last nf of x) feed only the filter states and the filter
        # outputs: with the kernel the product is a dense one over the other rows plus, per run
        # of contiguous columns the filter states feed (their own columns and the filter outputs),
        # a small dense product accumulated into those columns (_damper.gemm_acc).  This skips
        # the ~60 % of the filter rows' products that are structurally zero.
        nd = self.nu + 1 + 2 * self.model.n
        Af = A[nd:]
        assert not Af[:, :2 * self.model.n].any()  # the filters never feed the vehicle
        cols = np.nonzero(Af.any(axis=0))[0]
        runs = np.split(cols, np.nonzero(np.diff(cols) > 1)[0] + 1) if len(cols) else []
        filt = [(int(r[0]), int(r[-1]) + 1, np.ascontiguousarray(Af[:, r[0]:r[-1] + 1])) for r in runs]
        n_sub, nb = self.n_sub, self.nb
        stack = lambda blocks, w: np.ascontiguousarray(np.vstack(blocks) if blocks else np.zeros((0, w)))  # noqa: E731
        # zero columns up to a multiple of 8: BLAS runs ~12 % faster on 128 than on 127 columns
        # (measured, N = 1024); the padding columns of the work array stay 0 and are never read
        pad = lambda M: np.ascontiguousarray(np.pad(M, ((0, 0), (0, -M.shape[1] % 8))))  # noqa: E731
        A = pad(A)
        st = {}
        if self.n_stop:
            HS, LS = self._fused_stop(q)
            st = dict(s0=q["s0"], n_stop=self.n_stop, HS=stack([m for j in range(1, n_sub) for m in HS[j]], nb),
                      LS=stack([m for j in range(1, n_sub) for m in LS[j]], nb),
                      HSc=[None] + [np.ascontiguousarray(np.vstack(HS[j])) for j in range(1, n_sub)])
        self.fused = Fused(A=A, Ad=np.ascontiguousarray(A[:nd]), n_dense=nd, filt=filt, Hc=Hc, C=pad(C),
                           n_in=q["n_in"], n_out=q["n_out"], **st,
                           H=stack([m for j in range(1, n_sub) for m in H[j]], nb),
                           HL=stack([m for j in range(n_sub) for m in HL[j]], nb),
                           CU=stack([m for j in range(1, n_sub) for m in CU[j]], 4),
                           CL=stack([m for j in range(1, n_sub) for m in CL[j]], 4), CLx=pad(CLx))

    def _fused_parts(self) -> dict:
        """The pieces of the fused matrices: one internal step's maps and the powers of Phi."""
        n_sub, ns, nb = self.n_sub, self.ns, self.nb
        sb, d = self.sub, self.d
        Phi = sb.M[:ns, :ns].T
        P = [np.eye(ns)]
        for _ in range(n_sub):
            P.append(Phi @ P[-1])
        O = self.O
        return dict(n_sub=n_sub, ns=ns, nb=nb, h=sb.h, Phi=Phi, Gw=sb.M[ns:ns + 8, :ns].T, U=sb.GtT.T,
                    Gl=sb.GlT.T, bro=d.bar_rot[self.bars], Ct=d.tire_force_x, Dt=d.tire_force_w, P=P, O=O,
                    Ox=O[:ns], n_in=ns + 16 * n_sub, n_out=O.shape[1],
                    f0=ns + n_sub * nb, o0=ns + n_sub * nb + 4 * n_sub,
                    s0=ns + n_sub * nb + 4 * n_sub + O.shape[1])

    def _fused_base(self, q: dict) -> np.ndarray:
        """The tau-free part: rows [terrain samples | 1 | x0] (the work array's order), columns
        [x_g (ns) | r_j (n_sub nb) | F_j (n_sub 4, total vertical tire forces) | out (n_out) | S_j
        (n_sub nb: the stop coordinates at the start of each internal step; only with end stops)]."""
        n_sub, ns, nb, h, n_in = q["n_sub"], q["ns"], q["nb"], q["h"], q["n_in"]
        Phi, Gw, P, bro, Ct, Dt, O = q["Phi"], q["Gw"], q["P"], q["bro"], q["Ct"], q["Dt"], q["O"]
        A = np.zeros((n_in, q["s0"] + self.n_stop))

        def xj_rows(j):  # (n_in, ns): x_j base as a row-vector map
            B = np.zeros((n_in, ns))
            B[:ns] = P[j].T
            for i in range(j):
                B[ns + 8 * i:ns + 8 * i + 8] = (P[j - 1 - i] @ Gw).T
            return B

        Xg = xj_rows(n_sub)
        A[:, :ns] = Xg
        c = ns
        for j in range(n_sub):
            Xj = xj_rows(j)
            R = Xj @ ((Phi - np.eye(ns)).T @ bro.T) / h
            R[ns + 8 * j:ns + 8 * j + 8] += (bro @ Gw).T / h
            A[:, c + nb * j:c + nb * (j + 1)] = R
        c += n_sub * nb
        for j in range(n_sub):
            Xj = xj_rows(j)
            F = Xj @ Ct.T
            F[ns + 8 * n_sub + 8 * j:ns + 8 * n_sub + 8 * j + 8] += Dt.T
            A[:, c + 4 * j:c + 4 * (j + 1)] = F
        c += 4 * n_sub
        OB = Xg @ q["Ox"]
        OB[ns + 8 * (n_sub - 1):ns + 8 * n_sub] += O[ns:ns + 8]
        A[:, c:q["s0"]] = OB
        for j in range(n_sub if self.n_stop else 0):
            A[:, q["s0"] + nb * j:q["s0"] + nb * (j + 1)] = xj_rows(j) @ self.stops.Ps.T
        # a last input row for a constant 1 (a column of the work array that is never overwritten):
        # the static tire loads, so that the F_j columns are the total vertical tire forces
        bias = np.zeros((1, A.shape[1]))
        bias[0, ns + n_sub * nb:ns + n_sub * nb + 4 * n_sub] = np.tile(self.F0, n_sub)
        A = np.vstack([A, bias])
        # rows in the order of the work array Z = [terrain samples | 1 | x (ns)] (see _work)
        return np.vstack([self._fold(A[ns:n_in]), A[n_in:], A[:ns]])

    def _fused_tau(self, q: dict, ncol: int):
        """Damper-torque corrections: H[j][i] maps tau_i to r_j, CU[j][i] tau_i to F_j (i < j);
        C maps [tau_0 .. tau_{n_sub-1}] to the columns of the base (zero on the r_j); Hc[j] maps
        [tau_0 .. tau_{j-1}] to the r_j correction (one product per internal step)."""
        n_sub, ns, nb, h = q["n_sub"], q["ns"], q["nb"], q["h"]
        Phi, P, U, bro, Ct, O, Ox = q["Phi"], q["P"], q["U"], q["bro"], q["Ct"], q["O"], q["Ox"]
        H = [[((bro @ (Phi - np.eye(ns)) @ P[j - 1 - i] @ U) / h).T for i in range(j)] for j in range(n_sub)]
        CU = [[(Ct @ P[j - 1 - i] @ U).T for i in range(j)] for j in range(n_sub)]
        C = np.zeros((n_sub * nb, ncol))
        f0, o0 = q["f0"], q["o0"]
        for i in range(n_sub):
            Xc = (P[n_sub - 1 - i] @ U).T  # (nb, ns)
            C[nb * i:nb * (i + 1), :ns] = Xc
            C[nb * i:nb * (i + 1), o0:q["s0"]] = Xc @ Ox
            for j in range(i + 1, n_sub):
                C[nb * i:nb * (i + 1), f0 + 4 * j:f0 + 4 * (j + 1)] = CU[j][i]
        C[nb * (n_sub - 1):, o0:q["s0"]] += O[ns + 8:ns + 8 + nb]
        Hc = [None] + [np.ascontiguousarray(np.vstack(H[j])) for j in range(1, n_sub)]
        return H, CU, C, Hc

    def _fused_lift(self, q: dict, ncol: int):
        """Tire lift-off corrections (the compiled kernel applies lift-off inside the fused step):
        the lift-off force fl_i (4, at the start of internal step i, eq. 19) enters like the
        damper torques, through Gl: HL[j][i] maps fl_i to r_j (i <= j: the same step's force acts
        over the step), CL[j][i] fl_i to F_j (i < j), CLx fl_i to x_g and the outputs (the last
        one's f_lift input)."""
        n_sub, ns, nb, h = q["n_sub"], q["ns"], q["nb"], q["h"]
        Phi, P, Gl, bro, Ct, O, Ox = q["Phi"], q["P"], q["Gl"], q["bro"], q["Ct"], q["O"], q["Ox"]
        HL = [[((bro @ (Phi - np.eye(ns)) @ P[j - 1 - i] @ Gl) / h).T for i in range(j)] + [(bro @ Gl / h).T]
              for j in range(n_sub)]
        CL = [[(Ct @ P[j - 1 - i] @ Gl).T for i in range(j)] for j in range(n_sub)]
        CLx = np.zeros((4 * n_sub, ncol))
        o0 = q["o0"]
        for i in range(n_sub):
            Xl = (P[n_sub - 1 - i] @ Gl).T  # (4, ns)
            CLx[4 * i:4 * (i + 1), :ns] = Xl
            CLx[4 * i:4 * (i + 1), o0:q["s0"]] = Xl @ Ox
        CLx[4 * (n_sub - 1):, o0:q["s0"]] += O[ns + 8 + nb:]  # f_lift input of the outputs
        return HL, CL, CLx

    def _build_preroll(self):
        """Matrices that advance the passive vehicle (nominal Ct on every bar, exact ZOH) over B
        control steps in one product: [x0, U_k .. U_k+B-1] -> [x_B | tire forces F_i at the start
        of each internal step].  The pre-roll only has to reach a stationary state, so it may use
        this integrator (exact for the passive linear model) instead of the damper scheme.  With end
        stops the product also gives the stop coordinates S_i of every internal step: a row that
        reaches a stop takes the general path, like a row with tire lift-off."""
        self.pre = None
        if self.cfg.preroll_steps < 2:
            return
        n_sub, ns = self.n_sub, self.ns
        S = n_sub
        dn = DiscreteRide.build(self.model, self.cfg.dt, self.model.ct_bar)
        Phi, Gw, Ct, Dt = dn.Phi, dn.Gw, dn.tire_force_x, dn.tire_force_w
        mats = {}
        Ps = None if self.stops is None else self.stops.Ps
        nb = 0 if Ps is None else self.nb
        for B in sorted({1, PREROLL_BLOCK}):
            n_int = n_sub * B
            s0 = ns + 4 * n_int  # stop coordinates S_i: columns s0 + nb i
            P = [np.eye(ns)]
            for _ in range(n_int):
                P.append(Phi @ P[-1])
            A = np.zeros((ns + 16 * S * B, s0 + nb * n_int))
            A[:ns, :ns] = P[n_int].T
            for i in range(n_int):
                k, j = divmod(i, n_sub)
                rh = ns + 16 * S * k + 8 * j  # held input of internal step i
                rn = ns + 16 * S * k + 8 * (S + j)  # start-of-step input of internal step i
                A[rh:rh + 8, :ns] = (P[n_int - 1 - i] @ Gw).T
                c = ns + 4 * i
                A[:ns, c:c + 4] = (Ct @ P[i]).T
                A[rn:rn + 8, c:c + 4] = Dt.T
                for m in range(i + 1, n_int):
                    A[rh:rh + 8, ns + 4 * m:ns + 4 * m + 4] = (Ct @ P[m - 1 - i] @ Gw).T
                if nb:
                    A[:ns, s0 + nb * i:s0 + nb * (i + 1)] = (Ps @ P[i]).T
                    for m in range(i + 1, n_int):
                        A[rh:rh + 8, s0 + nb * m:s0 + nb * (m + 1)] = (Ps @ P[m - 1 - i] @ Gw).T
            mats[B] = np.ascontiguousarray(np.vstack([A[:ns]] + [self._fold(A[ns + 16 * S * k:ns + 16 * S * (k + 1)])
                                                                 for k in range(B)]))
        self.pre = mats
        self.negF0_pre = {B: -np.tile(self.F0, n_sub * B) for B in mats}
        self.clear_pre = {B: np.tile(self.stops.clearance, n_sub * B) for B in mats} if nb else None

    def _fold(self, A_in: np.ndarray) -> np.ndarray:
        """Rows of a matrix acting on the held and start-of-step inputs of the internal steps of one
        control step ((2S 8, ncol), input-major) -> rows acting on its n_sub + 1 terrain samples
        ((n_sub + 1) 8, ncol): the inputs are L @ samples per channel."""
        A3 = A_in.reshape(2 * self.n_sub, 8, -1)
        return np.einsum("ms,mcn->scn", self.L, A3).reshape(8 * (self.n_sub + 1), -1)

    def _held(self, samples: np.ndarray) -> np.ndarray:
        """(R, 8 (n_sub + 1)) terrain samples of a control step -> (R, 2S, 8) held and start-of-step
        inputs of its internal steps (the step-by-step path)."""
        return np.matmul(self.L, samples.reshape(-1, self.n_sub + 1, 8))

    def _fast_preroll(self, sub: BatchState, n: int) -> np.ndarray:
        """Advance sub by n passive control steps (linear model); True for rows where a tire would
        have lifted off or a bar reached its end stop (their state is then not valid)."""
        R = sub.x.shape[0]
        ns, S = self.ns, self.n_sub
        assert (sub.k == sub.k[0]).all()  # (a fresh batch: every row at the same step)
        k0 = int(sub.k[0])
        x = sub.x
        lift = np.zeros(R, dtype=bool)
        k = 0
        while k < n:
            B = PREROLL_BLOCK if n - k >= PREROLL_BLOCK else 1
            A = self.pre[B]
            Z = np.empty((R, A.shape[0]))
            Z[:, :ns] = x
            Z[:, ns:] = sub.U[k0 + k:k0 + k + B][:, sub.wrow].transpose(1, 0, 2).reshape(R, -1)
            Y = Z @ A
            x = Y[:, :ns]
            nF = 4 * S * B
            lift |= (Y[:, ns:ns + nF] < self.negF0_pre[B]).any(axis=1)
            if self.clear_pre is not None:  # a row reaching an end stop: the general path too
                lift |= (np.abs(Y[:, ns + nF:]) > self.clear_pre[B]).any(axis=1)
            k += B
        sub.x = np.ascontiguousarray(x)
        sub.k += n
        return lift

    def _advance_steps(self, x, WW, dC, Winv):
        """The internal steps one by one (the reference form of the fused step; the numpy path
        redoes vehicles with tire lift-off with it): state x (R, ns), held and start-of-step
        inputs WW (R, 2 n_sub, 8), damping above Ct_min dC (R, nb), damper solve Winv.  Returns
        (x, out, power, lift, engaged end stops (R, nb) bool)."""
        R = x.shape[0]
        S = self.n_sub
        ns = self.ns
        Z = np.empty((R, ns + 16))
        power = np.zeros(R)
        lift = np.zeros(R, dtype=bool)
        tau = fl = wh = None
        c_tot = dC + self.ct_min_bars
        sb = self.sub
        frac = 1.0 / S  # (each internal step: this fraction of the control period)
        eng = np.zeros(dC.shape, dtype=bool)
        for j in range(S):
            ts = None if self.stops is None else self._stop_np(x @ self.stops.Ps.T, eng)
            Z[:, :ns] = x
            wh = WW[:, j]
            Z[:, ns:ns + 8] = wh
            Z[:, ns + 8:] = WW[:, S + j]
            Y = Z @ sb.M
            y = Y[:, :ns]
            F = Y[:, ns:ns + 4]
            F += self.F0
            r = Y[:, ns + 4:]
            neg = F < 0
            if neg.any():
                fl = np.where(neg, -F, 0.0)
                y += fl @ sb.GlT
                r = r + fl @ sb.GlrT
                lift |= neg.any(axis=1)
            else:
                fl = None
            if ts is not None:  # the end-stop torques, seen by the damper solve (envs/stops.py)
                r = r + ts @ sb.G.T
            s_ = _solve(Winv, r)
            tau = dC * s_
            if ts is not None:
                tau += ts
            y += tau @ sb.GtT
            power += frac * (c_tot * s_ * s_).sum(axis=1)
            x = y
        out = self._outputs(x, wh, tau, np.zeros((R, 4)) if fl is None else fl, None)
        return x, out, power, lift, eng
