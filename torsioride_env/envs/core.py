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

Bit-exactness.  numpy computes ``x @ M`` with a matrix-vector kernel for a single row and a
matrix-matrix kernel otherwise, which round differently; the core therefore always steps at
least two rows (a single environment carries one dummy row), so that a vehicle's trajectory does
not depend on the batch it is stepped in.  With the compiled kernel every other operation is per
row, so a vehicle's numbers are the same in any batch (tested up to 70 vehicles); the numpy path
switches to an LU vectorised over the batch from GJ_MIN_ROWS rows (equal to rounding).
"""

from __future__ import annotations

import dataclasses

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.cython_blas import __pyx_capi__ as _blas_capi

from .. import iso2631, terrain
from ..model import COORDS, SEAT_OUTPUTS, assemble
from ..params import LOADS, load_params
from ..simulate import DiscreteRide, quasi_static_state
from ..spectral import EXPOSURE_HOURS, terrain_spec

try:  # the gufunc behind numpy.linalg.inv, without its per-call checks (the matrices are ours)
    from numpy.linalg import _umath_linalg as _ul

    def _inv(a):
        return _ul.inv(a, signature="d->d")
except (ImportError, AttributeError):  # pragma: no cover - other numpy layouts
    _inv = np.linalg.inv

try:  # the optional compiled damper kernel (setup.py; C source: _damper.c)
    from . import _damper

    if not all(hasattr(_damper, f) for f in ("solve", "post", "act", "gemm_acc")):
        _damper = None  # pragma: no cover - a stale build of an older source: rebuild (pip install -e .)
except ImportError:  # pragma: no cover - installed without a C compiler
    _damper = None
#: SciPy's BLAS dgemm (a PyCapsule) for the kernel's in-place accumulation (_damper.gemm_acc)
_DGEMM = _blas_capi["dgemm"]
#: True when the compiled damper kernel is built; RideCore(kernel=...) chooses per core
HAVE_KERNEL = _damper is not None

AXLES = ("front", "rear", "both")
OBS_MODES = ("sensors", "state")
#: batches from this many rows factor the implicit damper matrices by an LU vectorised over the batch
GJ_MIN_ROWS = 64
#: control steps per product of the passive pre-roll
PREROLL_BLOCK = 10
OBS_CLIP = 10.0  # every scaled observation entry lies in [-OBS_CLIP, OBS_CLIP]

# fixed observation scales (SI unit per 1.0 of observation)
SCALE_ACC = 5.0  # m/s^2 (seat accelerometer and ISO filter outputs)
SCALE_ROT_ACC = 5.0  # rad/s^2 (ISO filter outputs of roll and pitch)
SCALE_RATE = 0.5  # rad/s (gyro, bar rates, angular velocities)
SCALE_BAR_ROT = 0.05  # rad (torsion bar relative rotation)
SCALE_POS = 0.05  # m (translations in "state" mode)
SCALE_ANG = 0.05  # rad (rotations in "state" mode)
SCALE_VEL = 0.5  # m/s (translational velocities in "state" mode)
_ROT_COORDS = {"phi", "theta"}


def _is_rot(coord: str) -> bool:
    return coord.split("_")[0] in _ROT_COORDS


def _num(name, value, lo=None, hi=None, lo_open=False, allowed=""):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number{allowed}, got {value!r}") from None
    ok = math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        lo_s = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
        hi_s = "" if hi is None else f"<= {hi}"
        raise ValueError(f"{name} must be finite {lo_s} {hi_s}{allowed}, got {value!r}".replace("  ", " "))
    return v


@dataclass(frozen=True)
class RideConfig:
    """Validated configuration (see the Arguments table of :class:`TorsioRideEnv`)."""

    axle: str = "both"
    load: str = "unloaded"
    speed_kmh: float = 5.0
    roughness: float | terrain.TerrainSpec = 1.0
    control_period: float = 0.01
    dt: float = 0.005
    episode_s: float = 30.0
    preroll_s: float = 5.0
    ct_range: tuple[float, float] = (0.1, 10.0)
    actuator_lag: float = 0.015
    obs_mode: str = "sensors"
    a_ref: float = 1.0
    w_rot: float = 0.0
    w_travel: float = 0.0
    w_rate: float = 0.0

    def __post_init__(self):
        if self.axle not in AXLES:
            raise ValueError(f"axle must be one of {AXLES}, got {self.axle!r}")
        if self.load not in LOADS:
            raise ValueError(f"load must be one of {tuple(LOADS)}, got {self.load!r}")
        if self.obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {self.obs_mode!r}")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("speed_kmh", _num("speed_kmh", self.speed_kmh, terrain.SPEED_MIN_KMH, terrain.SPEED_MAX_KMH,
                               allowed=f" in [{terrain.SPEED_MIN_KMH}, {terrain.SPEED_MAX_KMH}] km/h"))
        if not isinstance(self.roughness, terrain.TerrainSpec):
            set_("roughness", _num("roughness", self.roughness, 0.0, 100.0, lo_open=True,
                                   allowed=" (multiplier of the identified terrain PSD level alpha, in (0, 100])"
                                           " or a torsioride_env.terrain.TerrainSpec"))
        set_("control_period", _num("control_period", self.control_period, 0.001, 0.1,
                                    allowed=" in [0.001, 0.1] s"))
        set_("dt", _num("dt", self.dt, 0.0, 0.02, lo_open=True, allowed=" in (0, 0.02] s"))
        ratio = self.control_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ValueError(f"control_period ({self.control_period}) must be a positive integer multiple of dt "
                             f"({self.dt})")
        set_("episode_s", _num("episode_s", self.episode_s, self.control_period, 3600.0,
                               allowed=" in [control_period, 3600] s"))
        steps = self.episode_s / self.control_period
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise ValueError(f"episode_s ({self.episode_s}) must be an integer multiple of control_period "
                             f"({self.control_period})")
        set_("preroll_s", _num("preroll_s", self.preroll_s, 0.0, 600.0, allowed=" in [0, 600] s"))
        pr = self.preroll_s / self.control_period
        if abs(pr - round(pr)) > 1e-9 * max(pr, 1):
            raise ValueError("preroll_s must be an integer multiple of control_period")
        try:
            lo, hi = (float(v) for v in self.ct_range)
        except (TypeError, ValueError):
            raise ValueError(f"ct_range must be a pair (lo, hi) of multiples of the nominal Ct with "
                             f"0 < lo <= 1 <= hi <= 100, got {self.ct_range!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= 1.0 <= hi <= 100.0 and lo < hi):
            raise ValueError(f"ct_range must be a pair (lo, hi) of multiples of the nominal Ct with "
                             f"0 < lo <= 1 <= hi <= 100 and lo < hi, got {self.ct_range!r}")
        set_("ct_range", (lo, hi))
        set_("actuator_lag", _num("actuator_lag", self.actuator_lag, 0.0, 1.0, allowed=" in [0, 1] s"))
        set_("a_ref", _num("a_ref", self.a_ref, 0.0, None, lo_open=True, allowed=" (> 0, m/s^2)"))
        for k in ("w_rot", "w_travel", "w_rate"):
            set_(k, _num(k, getattr(self, k), 0.0, None, allowed=" (>= 0)"))

    @property
    def steps_per_control(self) -> int:
        return int(round(self.control_period / self.dt))

    @property
    def episode_steps(self) -> int:
        return int(round(self.episode_s / self.control_period))

    @property
    def preroll_steps(self) -> int:
        return int(round(self.preroll_s / self.control_period))

    def describe(self) -> str:
        return ", ".join(f"{k}={getattr(self, k)!r}" for k in self.__dataclass_fields__)


@dataclass(eq=False)
class _Sub:
    """Matrices of one internal step length (shared by every vehicle)."""

    h: float
    M: np.ndarray  # (ns + 16, ns + 4 + nb): [x, w_held, w_now] -> [y, F_dyn, bar rates]
    G: np.ndarray  # (nb, nb) bar-rate response to bar torque
    GtT: np.ndarray  # (nb, ns)
    GlT: np.ndarray  # (4, ns)
    GlrT: np.ndarray  # (4, nb)


@dataclass(eq=False)
class BatchState:
    """Per-vehicle arrays (rows = vehicles)."""

    x: np.ndarray
    W: np.ndarray  # terrain samples (rows, T, 8)
    U: np.ndarray  # per control step: its g + 1 terrain samples (K, rows, 8 (g + 1)), time-major, so
    # that a step of a batch reads one contiguous block
    k: np.ndarray  # control steps since the start of the record (pre-roll included)
    ep: np.ndarray  # control steps since the episode start
    c_app: np.ndarray  # applied damping per link (N m s/rad), lag state
    a_prev: np.ndarray  # previous action (float64)
    acc_w: np.ndarray  # sums of squares of weighted (5), unweighted (5) signals
    acc_travel: np.ndarray
    acc_power: np.ndarray
    seed: list = field(default_factory=list)
    wrow: np.ndarray | None = None  # terrain row of each state row
    wid: bool = False  # wrow is 0, 1, .. rows - 1
    n: int = 0  # real rows (a single vehicle carries one mirrored dummy row)
    work: dict = field(default_factory=dict)  # work arrays by row count (RideCore._work)


class RideCore:
    """Shared matrices and the batched step of one configuration.

    ``kernel``: do the per-vehicle implicit damper solve with the compiled kernel
    (:mod:`._damper`; default: when it is built) or with numpy (same arithmetic, to rounding)."""

    def __init__(self, cfg: RideConfig, kernel: bool | None = None):
        self.cfg = cfg
        if kernel and not HAVE_KERNEL:
            raise RuntimeError("the compiled damper kernel is not built (pip install -e . with a C compiler)")
        self.kernel = HAVE_KERNEL if kernel is None else bool(kernel)
        p = load_params(cfg.load)
        self.params = p
        self.model = m = assemble(p, cfg.axle)
        self.links = tuple(m.suspended_links)
        self.nl = len(self.links)
        self.bars = np.array([2 * i + s for i in self.links for s in (0, 1)])  # bar indices, link-major
        self.nb = len(self.bars)
        self.ct_nom = m.ct_bar[self.bars[::2]].copy()  # nominal Ct per link
        lo, hi = cfg.ct_range
        self.ct_min = lo * self.ct_nom
        self.ct_max = hi * self.ct_nom
        ct_base = m.ct_bar.copy()
        ct_base[self.bars] = np.repeat(self.ct_min, 2)
        self.ct_base = ct_base
        # terrain
        if isinstance(cfg.roughness, terrain.TerrainSpec):
            self.spec = cfg.roughness
        else:
            s0 = terrain_spec(p)
            self.spec = dataclasses.replace(s0, alpha=s0.alpha * cfg.roughness)
        self.speed = terrain.kmh_to_ms(cfg.speed_kmh)
        # internal step schedule of one control period (in units of dt, starting offsets)
        g = cfg.steps_per_control
        fr = [1.0] * g  # internal steps of a control period, in units of dt
        self.g = g
        self.sched = fr
        starts = np.concatenate([[0.0], np.cumsum(fr)[:-1]])
        S = len(fr)
        Lh = np.zeros((S, g + 1))
        Ln = np.zeros((S, g + 1))
        for j, (t0, f) in enumerate(zip(starts, fr)):
            for t, L, wt in ((t0, Ln, 1.0), (t0, Lh, 0.5), (t0 + f, Lh, 0.5)):
                i = min(int(math.floor(t + 1e-12)), g - 1)
                c = t - i
                L[j, i] += wt * (1 - c)
                L[j, i + 1] += wt * c
        self.L = np.vstack([Lh, Ln])  # (2S, g + 1)
        self.S = S
        self.hfrac = np.array(fr) / g  # fraction of the control period
        ds = {f: DiscreteRide.build(m, f * cfg.dt, ct_base) for f in sorted(set(fr))}
        self.d = ds[1.0]
        d = self.d
        ns = self.ns = d.ns
        bro = d.bar_rot[self.bars]  # (nb, ns)
        self.subs = {}
        for f, dd in ds.items():
            h = f * cfg.dt
            M = np.zeros((ns + 16, ns + 4 + self.nb))
            M[:ns, :ns] = dd.Phi.T
            M[ns:ns + 8, :ns] = dd.Gw.T
            M[:ns, ns:ns + 4] = d.tire_force_x.T
            M[ns + 8:, ns:ns + 4] = d.tire_force_w.T
            M[:ns, ns + 4:] = ((bro @ dd.Phi - bro) / h).T  # mean bar rate over the step (no tau)
            M[ns:ns + 8, ns + 4:] = (bro @ dd.Gw / h).T
            Gt = dd.Gt[:, self.bars]
            self.subs[f] = _Sub(h, np.ascontiguousarray(M), bro @ Gt / h, np.ascontiguousarray(Gt.T),
                                np.ascontiguousarray(dd.Gl.T), np.ascontiguousarray((bro @ dd.Gl / h).T))
        self.sub_list = [self.subs[f] for f in fr]
        self.F0 = d.F0.copy()
        # the terrain inputs of a control step are its g + 1 samples (8 channels each, sample-major);
        # the held and start-of-step inputs of the internal steps are L @ samples, folded into the
        # matrices (_fold)
        self.nu = 8 * (g + 1)
        self.zc_x = self.nu + 1  # first column of the state in the work array Z (see _work)
        # output matrix at a control instant: [x, w_held, tau (nb), f_lift (4)] -> outputs
        self._build_outputs()
        self._build_fused()
        self._build_preroll()
        lag = cfg.actuator_lag
        Tc = cfg.control_period
        self.lag_end = math.exp(-Tc / lag) if lag > 0 else 0.0  # weight of the previous value at the end
        self.lag_mean = (lag / Tc) * (1 - self.lag_end) if lag > 0 else 0.0  # ... averaged over the step
        # affine action map, exact at the nominal value (float32 passive action)
        self.a_passive = (2 * (self.ct_nom - self.ct_min) / (self.ct_max - self.ct_min) - 1).astype(np.float32)
        self.a_slope = 0.5 * (self.ct_max - self.ct_min)
        self.a_passive64 = self.a_passive.astype(np.float64)
        self.unit_slope = 2.0 / (self.ct_max - self.ct_min)
        self.w_comfort = -np.array([1.96, 1.96, 1.0]) / cfg.a_ref ** 2  # (1.4^2, 1.4^2, 1) / a_ref^2
        self.n_record = (cfg.preroll_steps + cfg.episode_steps) * g + 1
        self.n_control = cfg.preroll_steps + cfg.episode_steps
        self.ct_min_bars = np.repeat(self.ct_min, 2)
        self.eye_nb = np.eye(self.nb)
        # python-float copies for single_result
        self.w_comfort_f = self.w_comfort.tolist()
        self.a8_factor = float(iso2631.a8(1.0, EXPOSURE_HOURS))
        self.inv_nl = 1.0 / self.nl
        self.a_passive_l = self.a_passive64.tolist()
        self.a_slope_l = self.a_slope.tolist()
        self.ct_nom_l = self.ct_nom.tolist()
        self.ct_min_bars_l = self.ct_min_bars.tolist()
        self.ct_min_l = self.ct_min.tolist()
        self.unit_slope_l = self.unit_slope.tolist()
        self.G_neg = -self.sub_list[0].G
        self.act_K = np.concatenate([self.a_passive64, self.a_slope, self.ct_nom, self.ct_min,
                                     [self.lag_mean, self.lag_end]])
        self.post_K = np.concatenate([self.inv_scale, self.ct_min, self.unit_slope, self.w_comfort,
                                      [self.inv_nl, self.a8_factor, OBS_CLIP]])

    # ------------------------------------------------------------------ fused control step
    def _build_fused(self):
        """Matrices that advance a whole control period (g internal steps) in one product.

        The internal-step recursion is linear in (x0, inputs) apart from the damper torques tau_j
        and the tire lift-off forces fl_j of the steps, which enter through the shared matrices
        U (= Gt of the suspended bars) and Gl:

            x_j = Phi^j x0 + sum_{i<j} Phi^(j-1-i) (Gw w_i + U tau_i + Gl fl_i)

        so every quantity the step needs (end state, outputs, the implicit damper right-hand
        sides r_j, the tire forces at the start of each internal step) is a "base" part, one
        product of [terrain samples, 1, x0] with a fixed matrix, plus small corrections in the
        tau_i (nb-dimensional) and fl_i (4).  This is the same arithmetic as the step-by-step loop
        (:meth:`_advance_steps`; the numpy path redoes vehicles with lift-off with it, the
        compiled kernel applies fl_i in the fused step) up to rounding."""
        g, ns, nb = self.g, self.ns, self.nb
        sb = self.sub_list[0]
        if any(x is not sb for x in self.sub_list):  # non-uniform schedule: no fused form
            self.fused = None
            return
        d = self.d
        h = sb.h
        Phi = sb.M[:ns, :ns].T
        Gw = sb.M[ns:ns + 8, :ns].T
        U = sb.GtT.T  # (ns, nb)
        bro = d.bar_rot[self.bars]
        Ct, Dt = d.tire_force_x, d.tire_force_w
        P = [np.eye(ns)]
        for _ in range(g):
            P.append(Phi @ P[-1])
        n_in = ns + 16 * g
        O = self.O
        Ox, Ow, Otau = O[:ns], O[ns:ns + 8], O[ns + 8:ns + 8 + nb]
        # base: columns [x_g (ns) | r_j (g nb) | F_j (g 4) | out (n_out)]
        n_out = O.shape[1]
        A = np.zeros((n_in, ns + g * nb + 4 * g + n_out))

        def xj_rows(j):  # (n_in, ns): x_j base as a row-vector map
            B = np.zeros((n_in, ns))
            B[:ns] = P[j].T
            for i in range(j):
                B[ns + 8 * i:ns + 8 * i + 8] = (P[j - 1 - i] @ Gw).T
            return B

        Xg = xj_rows(g)
        A[:, :ns] = Xg
        c = ns
        for j in range(g):
            Xj = xj_rows(j)
            R = Xj @ ((Phi - np.eye(ns)).T @ bro.T) / h
            R[ns + 8 * j:ns + 8 * j + 8] += (bro @ Gw).T / h
            A[:, c + nb * j:c + nb * (j + 1)] = R
        c += g * nb
        for j in range(g):
            Xj = xj_rows(j)
            F = Xj @ Ct.T
            F[ns + 8 * g + 8 * j:ns + 8 * g + 8 * j + 8] += Dt.T
            A[:, c + 4 * j:c + 4 * (j + 1)] = F
        c += 4 * g
        OB = Xg @ Ox
        OB[ns + 8 * (g - 1):ns + 8 * g] += Ow
        A[:, c:] = OB
        # corrections: H[j][i] maps tau_i to r_j, CU[j][i] tau_i to F_j (i < j)
        H = [[((bro @ (Phi - np.eye(ns)) @ P[j - 1 - i] @ U) / h).T for i in range(j)] for j in range(g)]
        CU = [[(Ct @ P[j - 1 - i] @ U).T for i in range(j)] for j in range(g)]
        # final: [tau_0 .. tau_{g-1}] -> corrections in the column layout of A (zero on the r_j)
        C = np.zeros((g * nb, A.shape[1]))
        f0, o0 = ns + g * nb, ns + g * nb + 4 * g
        for i in range(g):
            Xc = (P[g - 1 - i] @ U).T  # (nb, ns)
            C[nb * i:nb * (i + 1), :ns] = Xc
            C[nb * i:nb * (i + 1), o0:] = Xc @ Ox
            for j in range(i + 1, g):
                C[nb * i:nb * (i + 1), f0 + 4 * j:f0 + 4 * (j + 1)] = CU[j][i]
        C[nb * (g - 1):, o0:] += Otau
        # Hc[j]: [tau_0 .. tau_{j-1}] -> r_j correction (one product per internal step)
        Hc = [None] + [np.ascontiguousarray(np.vstack(H[j])) for j in range(1, g)]
        # a last input row for a constant 1 (a column of the work array that is never overwritten):
        # the static tire loads, so that the F_j columns are the total vertical tire forces
        bias = np.zeros((1, A.shape[1]))
        bias[0, ns + g * nb:ns + g * nb + 4 * g] = np.tile(self.F0, g)
        A = np.vstack([A, bias])
        # rows in the order of the work array Z = [terrain samples | 1 | x (ns)] (see _work)
        A = np.vstack([self._fold(A[ns:n_in]), A[n_in:], A[:ns]])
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
        # the compiled kernel also applies the tire lift-off inside the fused step: the lift-off
        # force fl_i (4, at the start of internal step i, eq. 19) enters like the damper torques,
        # through Gl: HL[j][i] maps fl_i to r_j (i <= j: the same step's force acts over the step),
        # CL[j][i] fl_i to F_j (i < j), CLx fl_i to x_g and the outputs (the last one's f_lift input)
        Gl = sb.GlT.T  # (ns, 4)
        HL = [[((bro @ (Phi - np.eye(ns)) @ P[j - 1 - i] @ Gl) / h).T for i in range(j)] + [(bro @ Gl / h).T]
              for j in range(g)]
        CL = [[(Ct @ P[j - 1 - i] @ Gl).T for i in range(j)] for j in range(g)]
        CLx = np.zeros((4 * g, A.shape[1]))
        for i in range(g):
            Xl = (P[g - 1 - i] @ Gl).T  # (4, ns)
            CLx[4 * i:4 * (i + 1), :ns] = Xl
            CLx[4 * i:4 * (i + 1), o0:] = Xl @ Ox
        CLx[4 * (g - 1):, o0:] += O[ns + 8 + nb:]  # f_lift input of the outputs
        stack = lambda blocks, w: np.ascontiguousarray(np.vstack(blocks) if blocks else np.zeros((0, w)))  # noqa: E731
        # zero columns up to a multiple of 8: BLAS runs ~12 % faster on 128 than on 127 columns
        # (measured, N = 1024); the padding columns of the work array stay 0 and are never read
        pad = lambda M: np.pad(M, ((0, 0), (0, -M.shape[1] % 8)))  # noqa: E731
        A, C, CLx = pad(A), pad(C), pad(CLx)
        self.fused = dict(A=np.ascontiguousarray(A), Ad=np.ascontiguousarray(A[:nd]), n_dense=nd,
                          filt=filt,
                          Hc=Hc, C=np.ascontiguousarray(C), n_in=n_in, n_out=n_out,
                          kern=(stack([m for j in range(1, g) for m in H[j]], nb),
                                stack([m for j in range(g) for m in HL[j]], nb),
                                stack([m for j in range(1, g) for m in CU[j]], 4),
                                stack([m for j in range(1, g) for m in CL[j]], 4), np.ascontiguousarray(CLx)))

    # ------------------------------------------------------------------ outputs
    def _build_outputs(self):
        m, d, ns = self.model, self.d, self.ns
        c = d.cont
        n = m.n
        rows_x, rows_u, names = [], [], []  # output = x @ Ox + [w, tau_all8, fl] @ Ou
        # raw seat accelerations (5) first
        Ca, Da = c.Ca, c.Da  # Da columns: w (8), tau (8), f_lift (4)
        for k, a in enumerate(SEAT_OUTPUTS):
            rows_x.append(Ca[k]); rows_u.append(Da[k]); names.append(f"acc_{a}")
        z = np.zeros(20)
        Tm = m.T
        for k, cname in enumerate(COORDS):  # q_full, qd_full
            r = np.zeros(ns); r[:n] = Tm[k]
            rows_x.append(r); rows_u.append(z); names.append(f"q_{cname}")
        for k, cname in enumerate(COORDS):
            r = np.zeros(ns); r[n:2 * n] = Tm[k]
            rows_x.append(r); rows_u.append(z); names.append(f"qd_{cname}")
        fo = d.filter_out
        for k in range(10):
            rows_x.append(fo[k]); rows_u.append(z)
            names.append(("iso_w_" if k < 5 else "iso_u_") + SEAT_OUTPUTS[k % 5])
        for b in self.bars:
            rows_x.append(d.bar_rot[b]); rows_u.append(z); names.append(f"rot_bar{b}")
        for b in self.bars:
            rows_x.append(d.bar_rate[b]); rows_u.append(z); names.append(f"rate_bar{b}")
        # keep only what the step needs (every output column costs a column of the fused product):
        # seat accelerations, the ISO filter outputs, the chassis-side bar rotation and rate of each
        # link, the gyro rates, and in "state" mode all of q, qd (the renderer reads the state: coords)
        keep = set([f"acc_{a}" for a in SEAT_OUTPUTS]
                   + ["qd_phi_s", "qd_theta_s"] + [nm for nm in names if nm.startswith("iso_")]
                   + [f"rot_bar{b}" for b in self.bars[::2]] + [f"rate_bar{b}" for b in self.bars[::2]])
        if self.cfg.obs_mode == "state":
            keep |= {nm for nm in names if nm.startswith(("q_", "qd_"))}
        # column order: the observation's sources first (in observation order), then the ISO
        # signals, then the rest, so that a single vehicle's result reads contiguous runs
        rotc = [f"rot_bar{b}" for b in self.bars[::2]]
        ratec = [f"rate_bar{b}" for b in self.bars[::2]]
        iso = [f"iso_w_{a}" for a in SEAT_OUTPUTS] + [f"iso_u_{a}" for a in SEAT_OUTPUTS]
        if self.cfg.obs_mode == "sensors":
            first = ["acc_x", "acc_y", "acc_z", "qd_phi_s", "qd_theta_s"] + rotc + ratec + iso
        else:
            first = [f"q_{c}" for c in COORDS] + [f"qd_{c}" for c in COORDS] + iso
        order = first + [nm for nm in names if nm in keep and nm not in first]
        pos = {nm: i for i, nm in enumerate(names)}
        sel = [pos[nm] for nm in order]
        names = order
        Ox = np.array(rows_x).T[:, sel]  # (ns, n_out)
        Ou = np.array(rows_u).T[:, sel]  # (20, n_out)
        # input vector at the instant: [w (8), tau of the suspended bars (nb), f_lift (4)]
        Ou_red = np.vstack([Ou[:8], Ou[8:16][self.bars], Ou[16:20]])
        self.O = np.ascontiguousarray(np.vstack([Ox, Ou_red]))  # (ns + 8 + nb + 4, n_out)
        self.out_index = {nm: i for i, nm in enumerate(names)}
        oi = self.out_index
        self.i_acc = [oi[f"acc_{a}"] for a in SEAT_OUTPUTS]
        self.i_wu = [oi[f"iso_w_{a}"] for a in SEAT_OUTPUTS] + [oi[f"iso_u_{a}"] for a in SEAT_OUTPUTS]
        self.i_rotc = [oi[f"rot_bar{b}"] for b in self.bars[::2]]  # chassis-side bar of each link
        self.i_ratec = [oi[f"rate_bar{b}"] for b in self.bars[::2]]
        # observation layout
        L = [i + 1 for i in self.links]
        if self.cfg.obs_mode == "sensors":
            names = (["acc_x", "acc_y", "acc_z", "gyro_roll_rate", "gyro_pitch_rate"]
                     + [f"bar_rot_link{i}" for i in L] + [f"bar_rate_link{i}" for i in L])
            src = (self.i_acc[:3] + [oi["qd_phi_s"], oi["qd_theta_s"]] + self.i_rotc + self.i_ratec)
            scale = [SCALE_ACC] * 3 + [SCALE_RATE] * 2 + [SCALE_BAR_ROT] * self.nl + [SCALE_RATE] * self.nl
        else:
            names, src, scale = [], [], []
            for cname in COORDS:
                names.append(f"q_{cname}"); src.append(oi[f"q_{cname}"])
                scale.append(SCALE_ANG if _is_rot(cname) else SCALE_POS)
            for cname in COORDS:
                names.append(f"qd_{cname}"); src.append(oi[f"qd_{cname}"])
                scale.append(SCALE_RATE if _is_rot(cname) else SCALE_VEL)
            for k in range(10):
                a = SEAT_OUTPUTS[k % 5]
                names.append(("iso_w_" if k < 5 else "iso_u_") + a); src.append(self.i_wu[k])
                scale.append(SCALE_ROT_ACC if a in ("roll", "pitch") else SCALE_ACC)
        names += [f"damping_link{i}" for i in L]
        self.obs_names = names
        self.obs_src = np.array(src, dtype=int)
        self.n_meas = len(src)
        self.obs_scale = np.array(scale + [np.nan] * self.nl)  # damping entries: see ct_from_obs
        self.inv_scale = 1.0 / np.array(scale)
        assert self.obs_src.tolist() == list(range(self.n_meas))  # sources first (single_result relies on it)
        self.i_iso0 = self.i_wu[0]
        assert self.i_wu == list(range(self.i_iso0, self.i_iso0 + 10))
        self.inv_scale_l = self.inv_scale.tolist()
        assert self.i_rotc == list(range(self.i_rotc[0], self.i_rotc[0] + self.nl))  # (post reads a run)
        self.obs_hi32 = np.array([OBS_CLIP] * self.n_meas + [1.0] * self.nl, dtype=np.float32)
        self.obs_lo32 = -self.obs_hi32
        self.n_obs = len(names)

    def coords(self, x: np.ndarray) -> dict:
        """Generalised coordinates (model.COORDS, m and rad) of one state vector x (ns,)."""
        n = self.model.n
        q = self.model.T @ x[:n]
        return dict(zip(COORDS, q.tolist()))

    # ------------------------------------------------------------------ batch construction
    def new_state(self, rows: int) -> BatchState:
        R = max(rows, 2)
        return BatchState(
            x=np.zeros((R, self.ns)), W=np.zeros((R, self.n_record, 8)),
            U=np.zeros((self.n_control, R, self.nu)), k=np.zeros(R, dtype=np.int64),
            ep=np.zeros(R, dtype=np.int64), c_app=np.tile(self.ct_nom, (R, 1)),
            a_prev=np.tile(self.a_passive.astype(np.float64), (R, 1)), acc_w=np.zeros((R, 10)),
            acc_travel=np.zeros(R), acc_power=np.zeros(R), seed=[None] * R,
            wrow=np.arange(R) if rows > 1 else np.zeros(R, dtype=np.int64), wid=rows > 1, n=rows)

    _ARRAYS = ("x", "k", "ep", "c_app", "a_prev", "acc_w", "acc_travel", "acc_power")

    def gather(self, st: BatchState, rows) -> BatchState:
        rr = np.asarray(rows)
        if len(rr) == 1:
            rr = np.array([rr[0], rr[0]])
        return BatchState(W=st.W, U=st.U, wrow=st.wrow[rr], seed=[st.seed[r] for r in rr], n=len(rows), wid=False,
                          work=st.work, **{a: getattr(st, a)[rr] for a in self._ARRAYS})

    def scatter(self, st: BatchState, sub: BatchState, rows) -> None:
        n = len(rows)
        for a in self._ARRAYS:
            getattr(st, a)[rows] = getattr(sub, a)[:n]
        self.mirror(st)

    def mirror(self, st: BatchState) -> None:
        if st.x.shape[0] > st.n:  # keep the dummy row of a single vehicle identical to it
            for a in self._ARRAYS:
                getattr(st, a)[st.n:] = getattr(st, a)[:1]

    def _a2ct(self, a: np.ndarray) -> np.ndarray:
        """Commanded Ct of an already clipped float64 action (the step's map; single_result's
        Python-float loop in ``advance`` does the same arithmetic).  Never below Ct_min, so that
        dC >= 0 (dissipative); a in [-1, 1] cannot exceed Ct_max beyond rounding."""
        ct = a - self.a_passive64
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
        dur = (cfg.preroll_steps + cfg.episode_steps) * cfg.control_period
        for r, rng, sd in zip(rows, rngs, seeds):
            rec = terrain.synthesize(self.spec, self.speed, dur, cfg.dt, self.params.wheelbase, rng)
            st.W[r, :, :4] = rec.z
            st.W[r, :, 4:] = rec.zdot
            st.seed[r] = sd
            # inputs of every internal step of every control step, computed once per episode
            win = np.lib.stride_tricks.sliding_window_view(st.W[r], self.g + 1, axis=0)[::self.g]  # (K, 8, g+1)
            st.U[:, r] = np.swapaxes(win, 1, 2).reshape(len(win), -1)
        for r in rows:  # static equilibrium on the terrain under the vehicle
            st.x[r] = quasi_static_state(self.d, st.W[r, 0])
        st.k[rows] = 0
        st.ep[rows] = 0
        st.c_app[rows] = self.ct_nom
        st.a_prev[rows] = self.a_passive
        sub = self.gather(st, rows)
        R = sub.x.shape[0]
        act = np.tile(self.a_passive, (R, 1))
        out = None
        n_pre = cfg.preroll_steps
        if n_pre > 1 and self.pre is not None:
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
        self.scatter(st, sub, rows)
        return out[:len(rows)]

    def _build_preroll(self):
        """Matrices that advance the passive vehicle (nominal Ct on every bar, exact ZOH) over B
        control steps in one product: [x0, U_k .. U_k+B-1] -> [x_B | tire forces F_i at the start
        of each internal step].  The pre-roll only has to reach a stationary state, so it may use
        this integrator (exact for the passive linear model) instead of the damper scheme."""
        self.pre = None
        if self.fused is None or self.cfg.preroll_steps < 2:
            return
        g, S, ns = self.g, self.S, self.ns
        dn = DiscreteRide.build(self.model, self.cfg.dt, self.model.ct_bar)
        Phi, Gw, Ct, Dt = dn.Phi, dn.Gw, dn.tire_force_x, dn.tire_force_w
        mats = {}
        for B in sorted({1, PREROLL_BLOCK}):
            n_int = g * B
            P = [np.eye(ns)]
            for _ in range(n_int):
                P.append(Phi @ P[-1])
            A = np.zeros((ns + 16 * S * B, ns + 4 * n_int))
            A[:ns, :ns] = P[n_int].T
            for i in range(n_int):
                k, j = divmod(i, g)
                rh = ns + 16 * S * k + 8 * j  # held input of internal step i
                rn = ns + 16 * S * k + 8 * (S + j)  # start-of-step input of internal step i
                A[rh:rh + 8, :ns] = (P[n_int - 1 - i] @ Gw).T
                c = ns + 4 * i
                A[:ns, c:c + 4] = (Ct @ P[i]).T
                A[rn:rn + 8, c:c + 4] = Dt.T
                for m in range(i + 1, n_int):
                    A[rh:rh + 8, ns + 4 * m:ns + 4 * m + 4] = (Ct @ P[m - 1 - i] @ Gw).T
            mats[B] = np.ascontiguousarray(np.vstack([A[:ns]] + [self._fold(A[ns + 16 * S * k:ns + 16 * S * (k + 1)])
                                                                 for k in range(B)]))
        self.pre = mats
        self.negF0_pre = {B: -np.tile(self.F0, g * B) for B in mats}

    def _fast_preroll(self, sub: BatchState, n: int) -> np.ndarray:
        """Advance sub by n passive control steps (linear model); True for rows where a tire would
        have lifted off (their state is then not valid)."""
        R = sub.x.shape[0]
        ns, S = self.ns, self.S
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
            lift |= (Y[:, ns:] < self.negF0_pre[B]).any(axis=1)
            k += B
        sub.x = np.ascontiguousarray(x)
        sub.k += n
        return lift

    # ------------------------------------------------------------------ step
    def advance(self, st: BatchState, action: np.ndarray, check: bool = True):
        """One control step of every row of ``st``; returns (outputs (R, n_out), step arrays).

        Written for few numpy calls (a single environment steps two rows, so the cost of a call,
        not its arithmetic, sets its speed); every row goes through the same operations, so a
        vehicle's numbers do not depend on the other rows (see the module docstring)."""
        single = st.n == 1  # one vehicle and its mirrored dummy row
        if single:  # the same arithmetic on Python floats (4 links: a numpy call costs more)
            c_app = st.c_app[0].tolist()
            al, lm, le = [], self.lag_mean, self.lag_end
            cp, ce = [], []
            for v, ap, sl, cn, cm, c0 in zip(action[0].tolist(), self.a_passive_l, self.a_slope_l,
                                             self.ct_nom_l, self.ct_min_l, c_app):
                v = float(v)
                v = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
                al.append(v)
                c = (v - ap) * sl + cn
                if c < cm:
                    c = cm
                if le:
                    d = c0 - c
                    cp.append(d * lm + c)
                    ce.append(d * le + c)
                else:
                    cp.append(c)
                    ce.append(c)
            cb = [c for c in cp for _ in (0, 1)]
            db = [c - m for c, m in zip(cb, self.ct_min_bars_l)]
            row = cb + db + al + ce
            arr = np.array((row, row))  # one array, four views: [c_bars | dC | a | c_end]
            nb, nl = self.nb, self.nl
            c_bars, dC = arr[:, :nb], arr[:, nb:2 * nb]
            a, c_end = arr[:, 2 * nb:2 * nb + nl], arr[:, 2 * nb + nl:]
            if int(st.k[0]) >= self.n_control:
                self._overrun()
        elif self.kernel and action.dtype == np.float32:  # compiled: the same arithmetic, one pass
            R = action.shape[0]
            wk = self._work(st, R)
            a, c_end = np.empty((R, self.nl)), np.empty((R, self.nl))
            c_bars, dC = wk["c_bars"], wk["dC"]
            _damper.act(action, st.c_app, self.act_K, a, c_end, c_bars, dC, self.nl)
            if st.k.max() >= self.n_control:
                self._overrun()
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
            R = a.shape[0]
            wk = self._work(st, R)
            c_bars, dC = wk["c_bars"], wk["dC"]
            c_bars.reshape(R, self.nl, 2)[:] = c_phys[:, :, None]  # (R, nb): both bars of a link
            np.subtract(c_bars, self.ct_min_bars, out=dC)  # commanded damping above the matrices' Ct_min
            if st.k.max() >= self.n_control:
                self._overrun()
        if single:
            wk = self._work(st, -1)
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
        ns = self.ns
        # terrain inputs of this control step: held, then start-of-step values of each internal step
        nu = self.nu
        if single:
            Z[:, :nu] = st.U[st.k[0], st.wrow[0]]
        else:
            k0 = st.k[0]
            if st.wid and (st.k == k0).all():  # the usual case: one contiguous block
                Z[:, :nu] = st.U[k0]
            else:
                Z[:, :nu] = st.U[st.k, st.wrow]
        x, out, power, lift = self._physics(Z, dC, c_bars, wk, nxt)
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

    def _overrun(self):
        cfg = self.cfg
        raise RuntimeError(
            f"the episode ran past its terrain record (episode_s={cfg.episode_s} s = {cfg.episode_steps} "
            f"control steps); pass max_episode_steps={cfg.episode_steps} to gym.make / gym.make_vec "
            f"when changing episode_s or control_period, or call reset()")

    def _physics(self, Z, dC, c_bars, wk, nxt):
        """The internal steps of one control period for the rows of Z = [inputs, 1, x] (pure; the
        fused path writes its results into work array ``nxt``)."""
        x0 = Z[:, self.zc_x:]
        if self.fused is None:
            return self._advance_steps(x0, self._held(Z[:, :self.nu]), dC, self._implicit_inverse(dC, wk))
        # (I - G dC)^-1 per vehicle: this control step's damper solve (in the kernel: per row, in C)
        Winv = None if self.kernel else self._implicit_inverse(dC, wk)
        x, out, power, lift = self._advance_fused(Z, dC, c_bars, Winv, wk, nxt)
        if lift is None:
            return x, out, power, wk["no_lift"]
        if Winv is not None and lift.any():  # numpy path: vehicles with lift-off take the internal steps one by one
            rows = np.nonzero(lift)[0]
            rr = rows if len(rows) > 1 else np.repeat(rows, 2)  # >= 2 rows: same BLAS kernel
            if isinstance(Winv, _BatchLU):
                Wr = Winv.inverse_rows(rr)
            else:  # (R, nb, nb) or one (1, nb, nb) matrix (broadcast)
                Wr = Winv[rr] if Winv.shape[0] > 1 else Winv
            xs, outs, ps, ls = self._advance_steps(x0[rr], self._held(Z[rr, :self.nu]), dC[rr], Wr)
            n = len(rows)
            x[rows], out[rows], power[rows], lift[rows] = xs[:n], outs[:n], ps[:n], ls[:n]
        return x, out, power, lift

    def _fold(self, A_in: np.ndarray) -> np.ndarray:
        """Rows of a matrix acting on the held and start-of-step inputs of the internal steps of one
        control step ((2S 8, ncol), input-major) -> rows acting on its g + 1 terrain samples
        ((g + 1) 8, ncol): the inputs are L @ samples per channel."""
        A3 = A_in.reshape(2 * self.S, 8, -1)
        return np.einsum("ms,mcn->scn", self.L, A3).reshape(8 * (self.g + 1), -1)

    def _held(self, samples: np.ndarray) -> np.ndarray:
        """(R, 8 (g + 1)) terrain samples of a control step -> (R, 2S, 8) held and start-of-step
        inputs of its internal steps (the step-by-step path)."""
        return np.matmul(self.L, samples.reshape(-1, self.g + 1, 8))

    def _work(self, st: BatchState, key: int) -> dict:
        """Work arrays of a batch of ``key`` rows (-1: a single vehicle's two rows), kept with the
        batch state (a 1 MB temporary per step costs more in page faults than its arithmetic)."""
        wk = st.work.get(key)
        R = 2 if key == -1 else key
        if wk is None:
            fz = self.fused
            ncol = fz["A"].shape[1] if fz is not None else 1
            nb = self.nb
            no_lift = np.zeros(R, dtype=bool)
            no_lift.flags.writeable = False
            # two work arrays [terrain samples (8 (g + 1)) | 1 | x_g (ns) | r_j, F_j, outputs]: a step
            # reads Z = [samples | 1 | x] of one and writes Y = [x_g | ...] into the other (advance)
            zx, ns = self.zc_x, self.ns
            W = [np.zeros((R, zx + max(ncol, ns))) for _ in (0, 1)]
            for w in W:
                w[:, zx - 1] = 1.0  # the constant input of the fused product (static tire loads)
            wk = dict(Z=[w[:, :zx + ns] for w in W], Y=[w[:, zx:zx + ncol] for w in W],
                      xv=[w[:, zx:zx + ns] for w in W], taus=np.zeros((R, self.g * nb)), no_lift=no_lift,
                      power=np.zeros(R), c_bars=np.zeros((R, nb)), dC=np.zeros((R, nb)), lf=np.zeros(R),
                      fls=np.zeros((R, 4 * self.g)))
            if R >= GJ_MIN_ROWS and not self.kernel:
                wk.update(M=np.zeros((nb, nb, R)), T=np.zeros((nb, nb, R)))
            wk["single"] = key == -1
            st.work[key] = wk
        return wk

    def _implicit_inverse(self, dC: np.ndarray, wk: dict):
        """The implicit damper solve of this control step, s = (I - G diag(dC))^-1 r, for every row
        of dC (R, nb): an array of inverses (R, nb, nb) (or one (1, nb, nb) for a single vehicle),
        or for large batches a :class:`_BatchLU`.  Use it through :func:`_solve`.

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
        return _BatchLU(A, 1.0 / A.reshape(nb * nb, R)[::nb + 1], self.G_neg, dC)

    def _advance_fused(self, Z, dC, c_bars, Winv, wk, nxt):
        fz = self.fused
        g, ns, nb = self.g, self.ns, self.nb
        R = Z.shape[0]
        Y = wk["Y"][nxt]  # (into the other work array: see advance)
        # [x_g (ns) | r_j (g nb) | F_j (4 g) | out (n_out)]: the tau-free parts
        if self.kernel:  # a dense product over the inputs and the vehicle states, the filters' column blocks
            nd = fz["n_dense"]
            np.matmul(Z[:, :nd], fz["Ad"], out=Y)
            Zf = Z[:, nd:]
            for c0, c1, Af in fz["filt"]:
                _damper.gemm_acc(_DGEMM, Zf, Af, Y[:, c0:c1])
        else:
            np.matmul(Z, fz["A"], out=Y)
        taus = wk["taus"]
        f0 = ns + g * nb
        o0 = f0 + 4 * g
        lift = None
        if Winv is None:  # compiled kernel: torques, lift-off, mean dissipated power of every row
            power, lf = wk["power"], wk["lf"]
            if _damper.solve(Y, ns, f0, *fz["kern"], self.G_neg, dC, c_bars, taus, wk["fls"], power, lf, g):
                lift = lf > 0.0
            power = power.copy()
        else:
            Hc = fz["Hc"]
            ss = None
            for j in range(g):
                r = Y[:, ns + nb * j:ns + nb * (j + 1)]
                if j:
                    r = r + taus[:, :nb * j] @ Hc[j]
                s_ = _solve(Winv, r)  # mean bar rates of internal step j
                np.multiply(dC, s_, out=taus[:, nb * j:nb * (j + 1)])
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
            power *= 1.0 / g
        # the damper torques' share (C is zero on the r_j columns, already used)
        if R >= GJ_MIN_ROWS and self.kernel:  # accumulated into Y by BLAS dgemm (beta = 1), in place
            _damper.gemm_acc(_DGEMM, taus, fz["C"], Y)
        else:
            Y += taus @ fz["C"]
        if Winv is not None:  # numpy: rows with lift-off are redone step by step (_physics)
            Fv = Y[:, f0:o0]  # total vertical tire forces at the start of each internal step
            lift = (Fv < 0.0).any(axis=1) if Fv.min() < 0.0 else None
        return wk["xv"][nxt], Y[:, o0:o0 + fz["n_out"]], power, lift  # (x_g: the view advance expects)

    def _advance_steps(self, x, WW, dC, Winv):
        R = x.shape[0]
        S = self.S
        ns = self.ns
        Z = np.empty((R, ns + 16))
        power = np.zeros(R)
        lift = np.zeros(R, dtype=bool)
        tau = fl = wh = None
        c_tot = dC + self.ct_min_bars
        for j, sb in enumerate(self.sub_list):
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
            s_ = _solve(Winv, r)
            tau = dC * s_
            y += tau @ sb.GtT
            power += self.hfrac[j] * (c_tot * s_ * s_).sum(axis=1)
            x = y
        out = self._outputs(x, wh, tau, np.zeros((R, 4)) if fl is None else fl, None)
        return x, out, power, lift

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

    def observe(self, out: np.ndarray, c_app: np.ndarray) -> np.ndarray:
        o = np.empty((out.shape[0], self.n_obs), dtype=np.float32)
        nm = self.n_meas
        meas = o[:, :nm]  # the sources are out[:, :n_meas]; clipped after the (monotonic) cast
        np.multiply(out[:, :nm], self.inv_scale, out=meas, casting="same_kind")
        np.minimum(meas, np.float32(OBS_CLIP), out=meas)
        np.maximum(meas, np.float32(-OBS_CLIP), out=meas)
        u = (c_app - self.ct_min) * self.unit_slope
        u -= 1.0
        np.minimum(u, 1.0, out=u)
        np.maximum(u, -1.0, out=u)
        o[:, self.n_meas:] = u
        return o

    def reward_and_metrics(self, out, st, step_info):
        """Reward terms of this control step (arrays over rows); accumulates the episode sums."""
        cfg = self.cfg
        aw = out[:, self.i_wu]
        aw *= aw  # squares of the weighted (5) and unweighted (5) signals
        st.acc_w += aw
        rot = out[:, self.i_rotc]
        rot *= rot
        trav2 = rot[:, 0].copy()  # mean square over the links, summed in link order (see single_result)
        for i in range(1, self.nl):
            trav2 += rot[:, i]
        trav2 *= self.inv_nl
        st.acc_travel += trav2
        st.acc_power += step_info["power"]
        wc = self.w_comfort  # elementwise (a matrix-vector product would round by batch size)
        comfort = aw[:, 0] * wc[0] + aw[:, 1] * wc[1] + aw[:, 2] * wc[2]
        zero = self._zeros(out.shape[0])
        r_rot = aw[:, 3:5].sum(axis=1) * (-cfg.w_rot / cfg.a_ref ** 2) if cfg.w_rot else zero
        r_trav = trav2 * (-cfg.w_travel / SCALE_BAR_ROT ** 2) if cfg.w_travel else zero
        r_rate = (_da(step_info) ** 2).mean(axis=1) * -cfg.w_rate if cfg.w_rate else zero
        reward = comfort + r_rot + r_trav + r_rate if (cfg.w_rot or cfg.w_travel or cfg.w_rate) else comfort
        return reward, dict(reward_comfort=comfort, reward_rot=r_rot, reward_travel=r_trav, reward_rate=r_rate)

    def single_result(self, o: list, st: BatchState, si: dict, acc: list):
        """Observation, reward and info of a single vehicle (row 0) after :meth:`advance`.

        The same arithmetic as :meth:`observe`, :meth:`reward_and_metrics` and :meth:`metrics`, in
        the same order, on Python floats (``o = out[0].tolist()``): for one vehicle a numpy call
        costs more than its arithmetic.  ``acc`` holds the episode sums [10 squares, travel,
        power] and is updated in place.  A test checks equality with the batched path."""
        cfg = self.cfg
        i0 = self.i_iso0
        aw = [v * v for v in o[i0:i0 + 10]]
        for i in range(10):
            acc[i] += aw[i]
        rot = [o[i] for i in self.i_rotc]
        trav2 = rot[0] * rot[0]
        for v in rot[1:]:
            trav2 += v * v
        trav2 *= self.inv_nl
        acc[10] += trav2
        power = float(si["power"][0])
        acc[11] += power
        wc0, wc1, wc2 = self.w_comfort_f
        comfort = aw[0] * wc0 + aw[1] * wc1 + aw[2] * wc2
        if cfg.w_rot or cfg.w_travel or cfg.w_rate:
            r_rot = (aw[3] + aw[4]) * (-cfg.w_rot / cfg.a_ref ** 2) if cfg.w_rot else 0.0
            r_trav = trav2 * (-cfg.w_travel / SCALE_BAR_ROT ** 2) if cfg.w_travel else 0.0
            if cfg.w_rate:
                d = _da(si)[0].tolist()
                sq = d[0] * d[0]
                for v in d[1:]:
                    sq += v * v
                r_rate = sq / self.nl * -cfg.w_rate
            else:
                r_rate = 0.0
            reward = comfort + r_rot + r_trav + r_rate
        else:
            r_rot = r_trav = r_rate = 0.0
            reward = comfort
        ep = int(st.ep[0])
        n = ep if ep > 1 else 1
        sq = math.sqrt
        rms = [sq(v / n) for v in acc[:10]]
        x, y = 1.4 * rms[0], 1.4 * rms[1]
        av = sq(x * x + y * y + rms[2] * rms[2])
        c_app = st.c_app[0]
        obs = [v * s for v, s in zip(o, self.inv_scale_l)]  # the sources are out[:n_meas]
        obs += [(c - m) * u - 1.0 for c, m, u in zip(c_app.tolist(), self.ct_min_l, self.unit_slope_l)]
        obs = np.array(obs, dtype=np.float32)  # clipping after the (monotonic) cast: same as observe()
        np.minimum(obs, self.obs_hi32, out=obs)
        np.maximum(obs, self.obs_lo32, out=obs)
        info = {"reward_comfort": comfort, "reward_rot": r_rot, "reward_travel": r_trav, "reward_rate": r_rate,
                "rms_weighted": {"x": rms[0], "y": rms[1], "z": rms[2], "roll": rms[3], "pitch": rms[4]},
                "rms_unweighted": {"x": rms[5], "y": rms[6], "z": rms[7], "roll": rms[8], "pitch": rms[9]},
                "a_v": av, "A8": av * self.a8_factor, "damper_power": power, "mean_damper_power": acc[11] / n,
                "travel_rms": sq(acc[10] / n), "lift_off": bool(si["lift"][0]),
                "episode_time": ep * cfg.control_period, "bar_rot": np.array(rot), "ct_applied": c_app.copy(),
                "seat_acc": np.array([o[i] for i in self.i_acc])}
        return obs, reward, info

    def post(self, out, st: BatchState, si: dict):
        """Observation (R, n_obs) and metrics (R, 16) of every row after :meth:`advance` (with the
        default reward weights only; the compiled kernel, see ``post`` in _damper.c): updates the
        episode sums as :meth:`reward_and_metrics` does.  ``met`` columns: comfort reward, rms
        (weighted x y z roll pitch, unweighted x y z roll pitch), a_v, A8, travel rms, mean damper
        power, this step's mean-square travel.  Raises on a non-finite output."""
        R = out.shape[0]
        obs = np.empty((R, self.n_obs), dtype=np.float32)
        met = np.empty((R, 16))
        if _damper.post(out, obs, met, st.c_app, si["power"], st.ep, st.acc_w, st.acc_travel, st.acc_power,
                        self.post_K, self.n_meas, self.nl, self.i_iso0, self.i_rotc[0]):
            self._non_finite(out, st)
        return obs, met

    @property
    def post_ok(self) -> bool:
        """:meth:`post` applies (compiled kernel, default reward weights)."""
        cfg = self.cfg
        return self.kernel and not (cfg.w_rot or cfg.w_travel or cfg.w_rate)

    def _zeros(self, R):
        z = np.zeros(R)
        z.flags.writeable = False
        return z

    def metrics(self, out, st, step_info=None):
        n = np.maximum(st.ep, 1)[:, None]
        rms = np.sqrt(st.acc_w / n)
        av = iso2631.vector_sum(rms[:, 0], rms[:, 1], rms[:, 2])
        R = out.shape[0]
        return dict(
            rms=rms, a_v=av, A8=iso2631.a8(av, EXPOSURE_HOURS),
            travel_rms=np.sqrt(st.acc_travel / n[:, 0]),
            mean_damper_power=st.acc_power / n[:, 0],
            damper_power=np.zeros(R) if step_info is None else step_info["power"],
            lift_off=np.zeros(R, dtype=bool) if step_info is None else step_info["lift"],
            bar_rot=out[:, self.i_rotc], ct_applied=st.c_app.copy(), seat_acc=out[:, self.i_acc],
            episode_time=st.ep * self.cfg.control_period)


class _BatchLU:
    """LU factors (unit lower L below the diagonal, U on and above it) of I - G diag(dC) for a
    large batch, batch last (nb, nb, R), from RideCore._implicit_inverse."""

    __slots__ = ("A", "ipiv", "G_neg", "dC")

    def __init__(self, A, ipiv, G_neg, dC):
        self.A, self.ipiv, self.G_neg, self.dC = A, ipiv, G_neg, dC

    def solve(self, r: np.ndarray) -> np.ndarray:
        A, ipiv = self.A, self.ipiv
        nb = A.shape[0]
        x = np.ascontiguousarray(r.T)  # (nb, R)
        for k in range(nb - 1):  # forward: L y = r
            x[k + 1:] -= A[k + 1:, k] * x[k]
        for k in range(nb - 1, -1, -1):  # backward: U s = y
            x[k] *= ipiv[k]
            if k:
                x[:k] -= A[:k, k] * x[k]
        return x.T

    def inverse_rows(self, rows) -> np.ndarray:
        """(len(rows), nb, nb) inverses for a few rows (LAPACK), e.g. those redone step by step."""
        dC = self.dC[rows]
        return _inv(np.eye(self.A.shape[0]) + self.G_neg[None] * dC[:, None, :])


def _solve(Winv, r: np.ndarray) -> np.ndarray:
    """s = Winv r for every row of r (R, nb): Winv from RideCore._implicit_inverse, an array
    (R, nb, nb) or (1, nb, nb) (numpy's stacked matmul, one BLAS call per matrix: small batches
    only, so that a multi-threaded BLAS is not dispatched a thousand 8 x 8 products) or a _BatchLU."""
    if isinstance(Winv, _BatchLU):
        return Winv.solve(r)
    return np.matmul(Winv, r[:, :, None])[:, :, 0]


def _da(step_info: dict) -> np.ndarray:
    """Change of the (clipped) action over the control step (the control-rate penalty's input)."""
    return step_info["a"] - step_info["a_prev"]


