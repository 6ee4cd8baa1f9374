"""Batched stepping core shared by :class:`TorsioRideEnv` (N = 1) and :class:`TorsioRideVectorEnv`.

Everything physical comes from the physics layer: the model (:func:`torsioride_env.model.assemble`),
the exact ZOH matrices with the ISO filters folded into the state
(:class:`torsioride_env.simulate.DiscreteRide`), the terrain (:func:`torsioride_env.terrain.synthesize`)
and the ISO helpers (:mod:`torsioride_env.iso2631`).  This module only re-arranges the algebra of
``DiscreteRide.step`` for speed: a whole control period (its internal steps) is one matrix product
on ``[terrain samples of the step, 1, x]`` giving the end state, the outputs, the bar rates and the
tire forces of every internal step without the damper torques and lift-off forces, which then
enter through small per-vehicle corrections (:meth:`RideCore._build_fused`); a test checks that it
equals ``DiscreteRide.step`` to rounding.  The per-vehicle part runs in the optional compiled
kernel (``_damper.c``) or, without it, in numpy (the same scheme, to rounding).

Damping.  All vehicles share matrices built with ``ct_base = Ct_min`` on every suspended torsion
bar; the commanded damping above it, ``dC = Ct - Ct_min >= 0``, is applied implicitly with the
mean-rate rule of ``simulate.DiscreteRide.step`` (damper torque = dC x the bar's rotation
increment over the internal step / step length), which is unconditionally stable and exactly
dissipative.  The damping changes only at control instants.  With the default internal step of
5 ms (two per 10 ms control period) the scheme agrees with the reference integration that
rediscretises with the actual damping to well under 1 % in weighted rms, even when the command
jumps between Ct_min and Ct_max every control step (tests).
The terrain input over each internal step is the mean of the terrain samples at its ends (the
same hold rule as ``simulate.held_inputs``).

Exactness.  The core always steps at least two rows (a single environment carries one dummy
row; numpy would use a matrix-vector kernel for one), so a single env and a vector env of one
vehicle run the same calls, bit for bit.  Other batch sizes run BLAS products of other shapes,
which may round differently by CPU and BLAS kernel: equal to rounding (docs/environment.md,
"Exactness").  The numpy path switches to an LU vectorised over the batch from GJ_MIN_ROWS rows.
"""

from __future__ import annotations


import math

import numpy as np

from .. import iso2631, terrain
from ..model import assemble
from ..params import load_params, perturbed_params
from ..simulate import DiscreteRide, quasi_static_state
from ..terrain_stream import TerrainStream
from ..spectral import EXPOSURE_HOURS
from .config import AXLES, DEFAULT_CT_RANGE, N_SUB_MAX, OBS_MODES, RideConfig  # noqa: F401 (re-exported)
from .fused import FusedSteps, _Sub
from .state import BatchRows, BatchState  # noqa: F401 (BatchState re-exported)
from .stops import EndStops
from .linalg import BatchLU, dgemm_capsule, inv as _inv, solve as _solve
from .task import (OBS_CLIP, SCALE_ACC, SCALE_ANG, SCALE_BAR_ROT, SCALE_POS, SCALE_RATE,  # noqa: F401 (re-exported)
                   SCALE_ROT_ACC, SCALE_VEL, RideTask, _da)
from ._kernel import pack_consts, resolve_kernel

try:  # the optional compiled damper kernel (setup.py; C source: _damper.c)
    from . import _damper

    if not all(hasattr(_damper, f) for f in ("solve", "post", "act", "gemm_acc", "sense", "ACT_LAYOUT",
                                             "POST_LAYOUT", "END_STOPS", "POST_EXTRA")):
        _damper = None  # pragma: no cover - a stale build of an older source: rebuild (pip install -e .)
except ImportError:  # pragma: no cover - installed without a C compiler
    _damper = None
#: SciPy's BLAS dgemm for the kernel's in-place accumulation (_damper.gemm_acc), None if its
#: self-test fails (then numpy products: linalg.dgemm_capsule)
_DGEMM = dgemm_capsule(_damper)
#: True when the compiled damper kernel is built; RideCore(kernel=...) chooses per core
HAVE_KERNEL = _damper is not None

#: batches from this many rows factor the implicit damper matrices by an LU vectorised over the batch
GJ_MIN_ROWS = 64
#: terrain buffer per vehicle, s: a record (pre-roll + episode) up to this long is synthesised in
#: one piece at reset; longer or unbounded episodes stream blocks of this length
#: (terrain_stream.TerrainStream), so the memory per vehicle does not grow with the episode length
TERRAIN_BLOCK_S = 40.0
#: cross-fade between consecutive terrain blocks, s (terrain_stream.TerrainStream)
TERRAIN_CROSSFADE_S = 30.0



class RideCore(BatchRows, FusedSteps, RideTask, EndStops):
    """Shared matrices and the batched step of one configuration.

    ``kernel``: do the per-vehicle implicit damper solve with the compiled kernel
    (:mod:`._damper`) or with numpy (same scheme, to rounding); None: see :mod:`._kernel`."""

    def __init__(self, cfg: RideConfig, kernel: bool | None = None):
        self.cfg = cfg
        self.kernel = resolve_kernel(kernel, HAVE_KERNEL)
        p = load_params(cfg.load)
        if cfg.params_seed is not None:  # a seeded +-params_spread vehicle (params.perturbed_params)
            p = perturbed_params(p, np.random.default_rng(cfg.params_seed), cfg.params_spread)
        self.params = p
        self.model = assemble(p, cfg.axle)
        rough = cfg.roughness
        self.spec = rough if isinstance(rough, terrain.TerrainSpec) else terrain.TerrainSpec.of(p, rough)
        self.speed = terrain.kmh_to_ms(cfg.speed_kmh)
        self._build_damping()
        self._build_step()
        self._build_stops()
        # output matrix at a control instant: [x, w_held, tau (nb), f_lift (4)] -> outputs
        self._build_outputs()
        self._build_fused()
        self._build_preroll()
        self._build_constants()
        self._build_terrain_layout()
        self._post_ok = self.kernel and not (cfg.w_rot or cfg.w_travel or cfg.w_rate)

    def _build_damping(self):
        """Commanded links and bars, nominal damping and its range, the matrices' damping."""
        m = self.model
        self.links = tuple(m.suspended_links)
        self.nl = len(self.links)
        self.bars = np.array([2 * i + s for i in self.links for s in (0, 1)])  # bar indices, link-major
        self.nb = len(self.bars)
        self.ct_nom = m.ct_bar[self.bars[::2]].copy()  # nominal Ct per link
        lo, hi = self.cfg.ct_range
        self.ct_min = lo * self.ct_nom
        self.ct_max = hi * self.ct_nom
        ct_base = m.ct_bar.copy()
        ct_base[self.bars] = np.repeat(self.ct_min, 2)
        self.ct_base = ct_base
        self.ct_min_bars = np.repeat(self.ct_min, 2)
        self.eye_nb = np.eye(self.nb)

    def _build_step(self):
        """The internal step (dt, n_sub per control period): its matrices and the hold rule."""
        cfg = self.cfg
        n_sub = self.n_sub = cfg.steps_per_control
        # held input of internal step j = mean of samples j and j + 1; start-of-step input = sample j
        Lh = 0.5 * (np.eye(n_sub, n_sub + 1) + np.eye(n_sub, n_sub + 1, k=1))
        self.L = np.vstack([Lh, np.eye(n_sub, n_sub + 1)])  # (2 n_sub, n_sub + 1)
        d = self.d = DiscreteRide.build(self.model, cfg.dt, self.ct_base)
        ns = self.ns = d.ns
        h = cfg.dt
        bro = d.bar_rot[self.bars]  # (nb, ns)
        M = np.zeros((ns + 16, ns + 4 + self.nb))
        M[:ns, :ns] = d.Phi.T
        M[ns:ns + 8, :ns] = d.Gw.T
        M[:ns, ns:ns + 4] = d.tire_force_x.T
        M[ns + 8:, ns:ns + 4] = d.tire_force_w.T
        M[:ns, ns + 4:] = ((bro @ d.Phi - bro) / h).T  # mean bar rate over the step (no tau)
        M[ns:ns + 8, ns + 4:] = (bro @ d.Gw / h).T
        Gt = d.Gt[:, self.bars]
        self.sub = _Sub(h, np.ascontiguousarray(M), bro @ Gt / h, np.ascontiguousarray(Gt.T),
                        np.ascontiguousarray(d.Gl.T), np.ascontiguousarray((bro @ d.Gl / h).T))
        self.G_neg = -self.sub.G
        self.F0 = d.F0.copy()
        # the terrain inputs of a control step are its n_sub + 1 samples (8 channels each,
        # sample-major); the held and start-of-step inputs of the internal steps are L @ samples,
        # folded into the matrices (_fold)
        self.nu = 8 * (n_sub + 1)
        self.zc_x = self.nu + 1  # first column of the state in the work array Z (see _work)

    def _build_constants(self):
        """Actuator lag, the affine action map and the kernel's constant vectors."""
        cfg = self.cfg
        self.lag_mean, self.lag_end = cfg.lag_weights  # previous value's weight: step mean, step end
        # affine action map, exact at the nominal value (float32 passive action)
        self.a_passive = (2 * (self.ct_nom - self.ct_min) / (self.ct_max - self.ct_min) - 1).astype(np.float32)
        self.a_slope = 0.5 * (self.ct_max - self.ct_min)
        self.unit_slope = 2.0 / (self.ct_max - self.ct_min)
        self.w_comfort = -np.array(iso2631.COMFORT_WEIGHTS) / cfg.a_ref ** 2  # (1.4^2, 1.4^2, 1) / a_ref^2
        self.a8_factor = float(iso2631.a8(1.0, EXPOSURE_HOURS))
        self.inv_nl = 1.0 / self.nl
        if _damper is not None:  # the kernel's constants, packed by name in its own order
            sizes = {"nl": self.nl, "nm": len(self.inv_scale)}
            self.act_K = pack_consts(_damper.ACT_LAYOUT, sizes, a_passive=self.a_passive, a_slope=self.a_slope,
                                     ct_nom=self.ct_nom, ct_min=self.ct_min, lag_mean=self.lag_mean,
                                     lag_end=self.lag_end)
            self.post_K = pack_consts(_damper.POST_LAYOUT, sizes, inv_scale=self.inv_scale, ct_min=self.ct_min,
                                      unit_slope=self.unit_slope, w_comfort=self.w_comfort, inv_nl=self.inv_nl,
                                      a8_factor=self.a8_factor, obs_clip=OBS_CLIP)

    def _build_terrain_layout(self):
        """The terrain block of a vehicle: the whole record in one piece when it fits in
        TERRAIN_BLOCK_S, else a stream of blocks of that length."""
        cfg = self.cfg
        total = None if cfg.episode_steps is None else cfg.preroll_steps + cfg.episode_steps
        block = max(int(round(TERRAIN_BLOCK_S / cfg.control_period)), 1)
        self.one_piece = total is not None and total <= block
        self.n_control = total if self.one_piece else block  # control steps of a terrain block
        self.n_record = self.n_control * self.n_sub + 1
        self.n_crossfade = max(1, min(int(round(TERRAIN_CROSSFADE_S / cfg.dt)), self.n_record // 2))

    # a core is immutable once built: copies share it, pickles rebuild it from its configuration
    def __deepcopy__(self, memo):
        return self

    def __reduce__(self):
        return (RideCore, (self.cfg, self.kernel))

    # ------------------------------------------------------------------ batch construction

    def _a2ct(self, a: np.ndarray) -> np.ndarray:
        """Commanded Ct of an already clipped float64 action (the step's map; the kernel's ``act``
        does the same arithmetic).  Never below Ct_min, so that
        dC >= 0 (dissipative); a in [-1, 1] cannot exceed Ct_max beyond rounding."""
        ct = a - self.a_passive  # (float32 -> float64: exact)
        ct *= self.a_slope
        ct += self.ct_nom
        np.maximum(ct, self.ct_min, out=ct)
        return ct

    def action_to_ct(self, a: np.ndarray) -> np.ndarray:
        """(rows, nl) action in [-1, 1] -> commanded Ct (N m s/rad), exact at the passive action."""
        ct = self._a2ct(np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0))
        return np.minimum(ct, self.ct_max, out=ct)

    def ct_to_unit(self, ct: np.ndarray) -> np.ndarray:
        return np.clip(2.0 * (ct - self.ct_min) / (self.ct_max - self.ct_min) - 1.0, -1.0, 1.0)

    # ------------------------------------------------------------------ reset
    def reset_rows(self, st: BatchState, rows: np.ndarray, rngs: list, seeds: list) -> np.ndarray:
        """Fresh terrain, static equilibrium, pre-roll at passive damping for ``rows``; returns the
        output rows (len(rows), n_out) at the episode start."""
        cfg = self.cfg
        dur = (cfg.preroll_steps + cfg.episode_steps) * cfg.control_period if self.one_piece else None
        for r, rng, sd in zip(rows, rngs, seeds):
            if self.one_piece:
                rec = terrain.synthesize(self.spec, self.speed, dur, cfg.dt, self.params.wheelbase, rng)
                st.streams[r] = None
                self._load_block(st, r, rec.z, rec.zdot)
            else:
                st.streams[r] = TerrainStream(self.spec, self.speed, cfg.dt, self.params.wheelbase, rng,
                                                      self.n_record - 1, self.n_crossfade)
                self._load_block(st, r, *st.streams[r].next_block())
            st.seed[r] = sd
        for r in rows:  # static equilibrium on the terrain under the vehicle
            st.x[r] = quasi_static_state(self.d, st.W[r, 0])
        st.k[rows] = 0
        st.kend[rows] = self.n_control
        st.ep[rows] = 0
        st.c_app[rows] = self.ct_nom
        st.a_prev[rows] = self.a_passive
        sub = self.gather(st, rows)
        R = sub.x.shape[0]
        act = np.tile(self.a_passive, (R, 1))
        out = None
        n_pre = cfg.preroll_steps
        if 1 < n_pre <= self.n_control and self.pre is not None:  # (within the first terrain block)
            # all but the last pre-roll step: the linear passive model, PREROLL_BLOCK control steps
            # per product; rows where a tire would lift off take the general path from the start
            x0 = sub.x.copy()
            lift = self._fast_preroll(sub, n_pre - 1)
            if lift.any():
                rows_l = np.nonzero(lift)[0]
                slow = self.gather(sub, rows_l)
                slow.x[:] = x0[rows_l if len(rows_l) > 1 else np.repeat(rows_l, 2)]
                slow.k[:] = 0
                for _ in range(n_pre - 1):
                    self.advance(slow, act[:slow.x.shape[0]])
                self.scatter(sub, slow, rows_l)
            n_pre = 1
        for _ in range(n_pre):
            out, _ = self.advance(sub, act)
        if out is None:
            out = self._outputs(sub.x, np.zeros((R, 8)), np.zeros((R, self.nb)), np.zeros((R, 4)), sub)
        sub.ep[:] = 0
        sub.acc_w[:] = 0.0
        sub.acc_travel[:] = 0.0
        sub.acc_power[:] = 0.0
        sub.trav_peak[:] = sub.stop_hits[:] = 0.0  # (stop_on carries the pre-roll's last contact state)
        self.scatter(st, sub, rows)
        return out[:len(rows)]

    # ------------------------------------------------------------------ step
    def advance(self, st: BatchState, action: np.ndarray, check: bool = True, peak: bool = True):
        """One control step of every row of ``st``; returns (outputs (R, n_out), step arrays).
        ``peak=False`` leaves the episode's peak travel to :meth:`post`, which updates it.

        Written for few numpy calls (a single environment steps two rows, so the cost of a call,
        not its arithmetic, sets its speed); every row goes through the same operations, so a
        vehicle's numbers do not depend on the other rows (to rounding: see the module docstring)."""
        single = st.n == 1  # one vehicle and its mirrored dummy row
        R = action.shape[0]
        wk = st.work.get(-1 if single else R) or self._work(st, -1 if single else R)
        c_bars, dC = wk["c_bars"], wk["dC"]
        if self.kernel and action.dtype == np.float32:  # compiled: the same arithmetic, one pass
            a, c_end = np.empty((R, self.nl)), np.empty((R, self.nl))
            _damper.act(action, st.c_app, self.act_K, a, c_end, c_bars, dC, self.nl)
        else:
            a = np.maximum(action, -1.0, dtype=np.float64)
            np.minimum(a, 1.0, out=a)
            c_cmd = self._a2ct(a)
            if self.lag_end:  # first-order actuator: mean over the step and value at its end
                dlt = st.c_app - c_cmd
                c_phys = dlt * self.lag_mean
                c_phys += c_cmd
                dlt *= self.lag_end
                dlt += c_cmd
                c_end = dlt
            else:
                c_phys = c_end = c_cmd
            c_bars.reshape(R, self.nl, 2)[:] = c_phys[:, :, None]  # (R, nb): both bars of a link
            np.subtract(c_bars, self.ct_min_bars, out=dC)  # commanded damping above the matrices' Ct_min
        if (st.k[0] >= st.kend[0]) if single else (st.k >= st.kend).any():  # (a dummy row mirrors row 0)
            self._refill(st)
        # two work arrays W0, W1 = [terrain samples | 1 | x_g (ns) | the step's other results]: a
        # step reads Z = [inputs | 1 | x] of one and writes its results into the other, whose x_g
        # columns are the next step's state (no copy of the state; see _work)
        xv = wk["xv"]
        if st.x is xv[1]:
            cur = 1
        else:
            cur = 0
            if st.x is not xv[0]:  # a state from elsewhere (reset, gather): into W0
                np.copyto(xv[0], st.x)
                st.x = xv[0]
        Z, nxt = wk["Z"][cur], 1 - cur
        # terrain inputs of this control step: held, then start-of-step values of each internal step
        nu = self.nu
        K = self.n_control
        if single:
            Z[:, :nu] = st.U[st.k[0] % K, st.wrow[0]]
        else:
            k0 = st.k[0]
            if st.wid and (st.k == k0).all():  # the usual case: one contiguous block
                Z[:, :nu] = st.U[k0 % K]
            else:
                Z[:, :nu] = st.U[st.k % K, st.wrow]
        if self.kernel:
            x, out, power, lift = self._physics_kernel(wk, nxt, st)
        else:
            x, out, power, lift = self._physics(Z, dC, c_bars, wk, nxt, st)
        if peak:  # (the episode's peak travel: a run of columns, see task._build_observation)
            i0 = self.i_rotc[0]
            np.maximum(st.trav_peak, np.abs(out[:, i0:i0 + self.nl]).max(axis=1), out=st.trav_peak)
        xn = xv[nxt]
        if x is not xn:  # (the step-by-step path, or the numpy path's lift-off redo, made a new array)
            np.copyto(xn, x)
        st.x = xn
        st.k += 1
        st.ep += 1
        st.c_app = c_end
        a_prev = st.a_prev
        st.a_prev = a
        if check and not math.isfinite(out.sum()):  # (check=False: the caller checks)
            self._non_finite(out, st)
        return out, dict(power=power, lift=lift, a=a, a_prev=a_prev)  # action change: see _da

    def _load_block(self, st: BatchState, r: int, z: np.ndarray, zdot: np.ndarray) -> None:
        """Terrain samples (n_record, 4) of a block into terrain row r: W and the inputs of every
        control step (U)."""
        st.W[r, :, :4] = z
        st.W[r, :, 4:] = zdot
        win = np.lib.stride_tricks.sliding_window_view(st.W[r], self.n_sub + 1, axis=0)[::self.n_sub]  # (K, 8, n_sub+1)
        st.U[:, r] = np.swapaxes(win, 1, 2).reshape(len(win), -1)

    def _refill(self, st: BatchState) -> None:
        """The next terrain block of every row whose block is used up (a streamed record), or the
        end of a one-piece record (the episode is over: reset)."""
        due = np.nonzero(st.k >= st.kend)[0]
        for tr in sorted({int(st.wrow[i]) for i in due}):
            stream = st.streams[tr]
            if stream is None:
                cfg = self.cfg
                raise RuntimeError(f"the episode is over (episode_s={cfg.episode_s} s = {cfg.episode_steps} "
                                   f"control steps, truncated=True was returned): call reset()")
            self._load_block(st, tr, *stream.next_block())
        st.kend[due] += self.n_control

    def _physics_kernel(self, wk, nxt, st):
        """:meth:`_physics` with the compiled kernel, for few Python operations: the calls of
        :meth:`_advance_fused` in the same order on the same arrays (the results of the work
        array ``cur`` go into ``nxt``)."""
        fz = self.fused
        cur = 1 - nxt
        Y = wk["Y"][nxt]
        if _DGEMM is not None:  # the dense product, then the filters' column blocks
            np.matmul(wk["Zd"][cur], fz.Ad, out=Y)
            Zf = wk["Zf"][cur]
            for (c0, c1, Af), Yf in zip(fz.filt, wk["Yf"][nxt]):
                _damper.gemm_acc(_DGEMM, Zf, Af, Yf)
        else:
            np.matmul(wk["Z"][cur], fz.A, out=Y)
        power, lf, taus = wk["power"], wk["lf"], wk["taus"]
        stop = () if self.stops is None else (fz.s0, fz.HS, fz.LS, self.stop_K, st.stop_on, st.stop_hits)
        ns = self.ns
        lifted = _damper.solve(Y, ns, ns + self.n_sub * self.nb, *fz.kern, self.G_neg, wk["dC"], wk["c_bars"], taus,
                               wk["fls"], power, lf, self.n_sub, *stop)
        if Y.shape[0] >= GJ_MIN_ROWS and _DGEMM is not None:  # the damper torques' share (see _advance_fused)
            _damper.gemm_acc(_DGEMM, taus, fz.C, Y)
        else:
            tC = wk["tC"]
            np.matmul(taus, fz.C, out=tC)
            Y += tC
        return wk["xv"][nxt], wk["out"][nxt], power.copy(), (lf > 0.0) if lifted else wk["no_lift"]

    def _physics(self, Z, dC, c_bars, wk, nxt, st):
        """The internal steps of one control period for the rows of Z = [inputs, 1, x] (the fused
        path writes its results into work array ``nxt``; the end-stop hits into ``st``)."""
        x0 = Z[:, self.zc_x:]
        # (I - G dC)^-1 per vehicle: this control step's damper solve (in the kernel: per row, in C)
        Winv = None if self.kernel else self._implicit_inverse(dC, wk)
        eng = None if (self.kernel or self.stops is None) else np.zeros(dC.shape, dtype=bool)
        x, out, power, lift = self._advance_fused(Z, dC, c_bars, Winv, wk, nxt, st, eng)
        if lift is None:
            self.count_hits(st, eng)
            return x, out, power, wk["no_lift"]
        if Winv is not None and lift.any():  # numpy path: vehicles with lift-off take the internal steps one by one
            rows = np.nonzero(lift)[0]
            rr = rows if len(rows) > 1 else np.repeat(rows, 2)  # >= 2 rows: same BLAS kernel
            if isinstance(Winv, BatchLU):
                Wr = Winv.inverse_rows(rr)
            else:  # (R, nb, nb) or one (1, nb, nb) matrix (broadcast)
                Wr = Winv[rr] if Winv.shape[0] > 1 else Winv
            xs, outs, ps, ls, es = self._advance_steps(x0[rr], self._held(Z[rr, :self.nu]), dC[rr], Wr)
            n = len(rows)
            x[rows], out[rows], power[rows], lift[rows] = xs[:n], outs[:n], ps[:n], ls[:n]
            if eng is not None:
                eng[rows] = es[:n]
        self.count_hits(st, eng)
        return x, out, power, lift

    def _work(self, st: BatchState, key: int) -> dict:
        """Work arrays of a batch of ``key`` rows (-1: a single vehicle's two rows), kept with the
        batch state (a 1 MB temporary per step costs more in page faults than its arithmetic)."""
        wk = st.work.get(key)
        R = 2 if key == -1 else key
        if wk is None:
            fz = self.fused
            ncol = fz.A.shape[1]
            nb = self.nb
            no_lift = np.zeros(R, dtype=bool)
            no_lift.flags.writeable = False
            # two work arrays [terrain samples (8 (n_sub + 1)) | 1 | x_g (ns) | r_j, F_j, outputs]: a step
            # reads Z = [samples | 1 | x] of one and writes Y = [x_g | ...] into the other (advance)
            zx, ns = self.zc_x, self.ns
            W = [np.zeros((R, zx + max(ncol, ns))) for _ in (0, 1)]
            for w in W:
                w[:, zx - 1] = 1.0  # the constant input of the fused product (static tire loads)
            o0 = ns + self.n_sub * nb + 4 * self.n_sub
            Y = [w[:, zx:zx + ncol] for w in W]
            wk = dict(Z=[w[:, :zx + ns] for w in W], Y=Y,
                      xv=[w[:, zx:zx + ns] for w in W], taus=np.zeros((R, self.n_sub * nb)), no_lift=no_lift,
                      power=np.zeros(R), c_bars=np.zeros((R, nb)), dC=np.zeros((R, nb)), lf=np.zeros(R),
                      fls=np.zeros((R, 4 * self.n_sub)), tC=np.zeros((R, ncol)),
                      # views read by every step: the dense and the filter-state part of Z, the
                      # filters' column runs of Y, the outputs
                      Zd=[w[:, :fz.n_dense] for w in W], Zf=[w[:, fz.n_dense:zx + ns] for w in W],
                      Yf=[[y[:, c0:c1] for c0, c1, _ in fz.filt] for y in Y],
                      out=[y[:, o0:o0 + fz.n_out] for y in Y])
            if R >= GJ_MIN_ROWS and not self.kernel:
                wk.update(M=np.zeros((nb, nb, R)), T=np.zeros((nb, nb, R)))
            wk["single"] = key == -1
            st.work[key] = wk
        return wk

    def _implicit_inverse(self, dC: np.ndarray, wk: dict):
        """The implicit damper solve of this control step, s = (I - G diag(dC))^-1 r, for every row
        of dC (R, nb): an array of inverses (R, nb, nb) (or one (1, nb, nb) for a single vehicle),
        or for large batches a :class:`BatchLU`.  Use it through :func:`_solve`.

        Up to GJ_MIN_ROWS rows: LAPACK (numpy.linalg.inv), one call per matrix.  For larger
        batches an LU factorisation vectorised over the batch (two solves per control step cost
        about half of the inverses), without pivoting, which is safe here: I - G D = I + B D with
        B = -G symmetric positive semi-definite and D >= 0 has leading principal minors
        det(I + B_k D_k) >= 1, so every pivot is positive, and it is similar to I + D^1/2 B D^1/2 >= I
        (condition number at most 1 + max(dC) lambda_max(B), about 11 with the default range).
        The two methods agree to rounding (1e-15 relative, test)."""
        R = dC.shape[0]
        if R < GJ_MIN_ROWS:
            Aw = self.G_neg * (dC[:1, None, :] if wk.get("single") else dC[:, None, :])
            Aw += self.eye_nb
            return _inv(Aw)  # (1, nb, nb) for a single vehicle: broadcast over its two rows
        nb = self.nb
        A, tmp = wk["M"], wk["T"]  # (nb, nb, R): batch last
        np.multiply(self.G_neg[:, :, None], np.ascontiguousarray(dC.T)[None], out=A)
        A.reshape(nb * nb, R)[::nb + 1] += 1.0
        for k in range(nb - 1):
            m = nb - k - 1
            lk = A[k + 1:, k] / A[k, k]  # multipliers (m, R)
            t = tmp[:m, :m]
            np.multiply(lk[:, None, :], A[k, k + 1:][None, :, :], out=t)
            A[k + 1:, k + 1:] -= t
            A[k + 1:, k] = lk
        return BatchLU(A, 1.0 / A.reshape(nb * nb, R)[::nb + 1], self.G_neg, dC)

    def _advance_fused(self, Z, dC, c_bars, Winv, wk, nxt, st, eng):
        fz = self.fused
        n_sub, ns, nb = self.n_sub, self.ns, self.nb
        R = Z.shape[0]
        Y = wk["Y"][nxt]  # (into the other work array: see advance)
        # [x_g (ns) | r_j (n_sub nb) | F_j (4 n_sub) | out (n_out)]: the tau-free parts
        if self.kernel and _DGEMM is not None:  # a dense product over the inputs and the vehicle states,
            cur = 1 - nxt  # the filters' column blocks (views of the work arrays, made once: _work)
            np.matmul(wk["Zd"][cur], fz.Ad, out=Y)
            Zf = wk["Zf"][cur]
            for (c0, c1, Af), Yf in zip(fz.filt, wk["Yf"][nxt]):
                _damper.gemm_acc(_DGEMM, Zf, Af, Yf)
        else:
            np.matmul(Z, fz.A, out=Y)
        taus = wk["taus"]
        f0 = ns + n_sub * nb
        o0 = f0 + 4 * n_sub
        lift = None
        if Winv is None:  # compiled kernel: torques, lift-off, mean dissipated power of every row
            power, lf = wk["power"], wk["lf"]
            stop = () if self.stops is None else (fz.s0, fz.HS, fz.LS, self.stop_K, st.stop_on, st.stop_hits)
            if _damper.solve(Y, ns, f0, *fz.kern, self.G_neg, dC, c_bars, taus, wk["fls"], power, lf, n_sub, *stop):
                lift = lf > 0.0
            power = power.copy()
        else:
            Hc = fz.Hc
            ss = None
            for j in range(n_sub):
                r = Y[:, ns + nb * j:ns + nb * (j + 1)]
                if j:
                    r = r + taus[:, :nb * j] @ Hc[j]
                ts, r = self._stop_step(Y, taus, j, r, eng)  # end stops (envs/stops.py; None: none engaged)
                s_ = _solve(Winv, r)  # mean bar rates of internal step j
                np.multiply(dC, s_, out=taus[:, nb * j:nb * (j + 1)])
                if ts is not None:
                    taus[:, nb * j:nb * (j + 1)] += ts
                s_ *= s_
                if ss is None:
                    ss = s_
                else:
                    ss += s_
            # mean dissipated power: sum over bars of Ct s^2, averaged over the internal steps
            if R < GJ_MIN_ROWS:
                power = np.matmul(ss[:, None, :], c_bars[:, :, None])[:, 0, 0]
            else:  # (no stacked BLAS calls in large batches: see _solve)
                power = np.einsum("ij,ij->i", ss, c_bars)
            power *= 1.0 / n_sub
        # the damper torques' share (C is zero on the r_j columns, already used)
        if R >= GJ_MIN_ROWS and self.kernel and _DGEMM is not None:  # into Y by BLAS dgemm (beta = 1), in place
            _damper.gemm_acc(_DGEMM, taus, fz.C, Y)
        else:  # (the product into a work array, then added: the same rounding as Y += taus @ C)
            tC = wk["tC"]
            np.matmul(taus, fz.C, out=tC)
            Y += tC
        if Winv is not None:  # numpy: rows with lift-off are redone step by step (_physics)
            Fv = Y[:, f0:o0]  # total vertical tire forces at the start of each internal step
            lift = (Fv < 0.0).any(axis=1) if Fv.min() < 0.0 else None
        return wk["xv"][nxt], wk["out"][nxt], power, lift  # (x_g: the view advance expects)

    def _non_finite(self, out, st):
        bad = [int(i) for i in np.nonzero(~np.isfinite(out).all(axis=1))[0]]
        raise FloatingPointError(
            f"TorsioRide: non-finite state (vehicles {bad}, seeds {[st.seed[i] for i in bad]}) "
            f"with configuration {self.cfg.describe()}")

    def _outputs(self, x, wh, tau, fl, st):
        ns = self.ns
        Z = np.empty((x.shape[0], self.O.shape[0]))
        Z[:, :ns] = x
        Z[:, ns:ns + 8] = wh
        Z[:, ns + 8:ns + 8 + self.nb] = tau
        Z[:, ns + 8 + self.nb:] = fl
        out = Z @ self.O
        if st is not None and not np.isfinite(out).all():
            self._non_finite(out, st)
        return out

    def post(self, out, st: BatchState, si: dict):
        """Observation (R, n_obs) and metrics (R, 18) of every row after :meth:`advance` (with the
        default reward weights only; the compiled kernel, see ``post`` in _damper.c): updates the
        episode sums as :meth:`reward_and_metrics` does and the episode's peak travel as
        :meth:`advance` does.  ``met`` columns (``_common.MET_COLUMNS``): comfort reward, rms
        (weighted x y z roll pitch, unweighted x y z roll pitch), a_v, A8, travel rms, mean damper
        power, this step's mean-square travel, the episode's peak travel (rad) and end-stop hits
        (all bars).  Raises on a non-finite output."""
        R = out.shape[0]
        obs = np.empty((R, self.n_obs), dtype=np.float32)
        met = np.empty((R, 18))
        if _damper.post(out, obs, met, st.c_app, si["power"], st.ep, st.acc_w, st.acc_travel, st.acc_power,
                        self.post_K, self.n_meas, self.nl, self.i_iso0, self.i_rotc[0], st.trav_peak,
                        st.stop_hits):
            self._non_finite(out, st)
        return obs, met

    @property
    def post_ok(self) -> bool:
        """:meth:`post` applies (compiled kernel, default reward weights)."""
        return self._post_ok
