"""Road holding, roll and energy of an episode, and the constrained task's cost.

Definitions: :mod:`torsioride_env.metrics`.  Sources: the step's output columns
``task.OBJECTIVE_OUTPUTS`` (dynamic vertical tire forces F_dyn,i from
``simulate.DiscreteRide.tire_force_x`` / ``tire_force_w``, N, upward on the axle; the sprung-mass
roll angle phi_s, rad, positive left side up), the static tire loads F0 (``DiscreteRide.F0``, N),
the bar rotations and the damper power the step already reports.  Wheels 0-3: front left, front
right, rear left, rear right.

Cost per step: the step copies the five columns of every vehicle into a block of
:data:`BLOCK` instants; the statistics are reduced from a full block in a few vectorised
operations (and at the end of an episode), so the step itself adds one copy.  With a cost
(``cost="tire_load" | "travel" | "roll"``) the step also evaluates its instantaneous cost signal
(|DLC| of the worst wheel, |bar rotation| of the worst link, |LTR| of the worst axle) and the
cost ``max(signal - cost_limit, 0)`` (Safety-Gymnasium's convention: the amount by which the
limit is exceeded, 0 within it); the episode cost is its sum over the episode's instants.
"""

from __future__ import annotations

import numpy as np

from ..metrics import COSTS
from .task import OBJECTIVE_OUTPUTS

#: instants per reduction block
BLOCK = 64
_AXLES = ((0, 1), (2, 3))  # (left, right) wheels of the front and the rear axle


def check_cost(cost, cost_limit) -> tuple[str | None, float | None]:
    """Validated (cost, cost_limit): both None, or a known cost with a finite limit >= 0."""
    if cost is None:
        if cost_limit is not None:
            raise ValueError("cost_limit needs cost= one of " + ", ".join(COSTS))
        return None, None
    if cost not in COSTS:
        raise ValueError(f"unknown cost {cost!r}; choose from {', '.join(COSTS)}")
    if cost_limit is None or not np.isfinite(float(cost_limit)) or float(cost_limit) < 0:
        raise ValueError(f"cost={cost!r} needs a finite cost_limit >= 0, got {cost_limit!r}")
    return cost, float(cost_limit)


def transmitted(f_dyn: np.ndarray, F0: np.ndarray) -> np.ndarray:
    """Dynamic load coefficients (..., 4) of dynamic tire forces (..., 4): max(F0 + F_dyn, 0) / F0 - 1."""
    dlc = f_dyn / F0
    return np.maximum(dlc, -1.0, out=dlc)


def load_transfer(dlc: np.ndarray, F0: np.ndarray) -> np.ndarray:
    """Lateral load transfer ratio (..., 2) of the front and the rear axle from the load
    coefficients (..., 4); an axle with both tires off the ground counts as 1."""
    F = F0 * (1.0 + dlc)
    out = []
    for left, right in _AXLES:
        s = F[..., left] + F[..., right]
        d = F[..., left] - F[..., right]
        out.append(np.divide(d, s, out=np.ones_like(s), where=s > 0.0))
    return np.stack(out, axis=-1)


class ObjectiveLog:
    """Episode sums of the objectives for the rows of a batch (module docstring)."""

    def __init__(self, core, rows: int, cost: str | None = None, cost_limit: float | None = None):
        oi = core.out_index
        self.c0 = oi[OBJECTIVE_OUTPUTS[0]]
        assert [oi[k] for k in OBJECTIVE_OUTPUTS] == list(range(self.c0, self.c0 + len(OBJECTIVE_OUTPUTS)))
        self.i_rot = list(core.i_rotc)
        self.F0 = np.asarray(core.F0, dtype=float)
        self.inv_F0 = 1.0 / self.F0
        self.dt = core.cfg.control_period
        self.cost, self.cost_limit = check_cost(cost, cost_limit)
        self.buf = np.zeros((BLOCK, rows, len(OBJECTIVE_OUTPUTS)))
        # the outputs see the terrain input held over the last internal step, (w_(n-1) + w_n) / 2;
        # the tire force at the instant takes w_n: + tire_force_w (w_n - w_(n-1)) / 2, from the
        # step's last two terrain samples (kept per instant)
        ns = core.n_sub
        self.w_last, self.w_prev = slice(8 * ns, 8 * (ns + 1)), slice(8 * (ns - 1), 8 * ns)
        self.wbuf = np.zeros((BLOCK, rows, 8))  # w_n - w_(n-1) of each instant
        tfw = np.asarray(core.d.tire_force_w)  # [diag(k_Tz), diag(c_Tz)]: elevation and rate of each tire
        self.k_half, self.c_half = 0.5 * np.diag(tfw[:, :4]), 0.5 * np.diag(tfw[:, 4:])
        assert np.array_equal(tfw, np.hstack([np.diag(2 * self.k_half), np.diag(2 * self.c_half)]))
        self.K = core.n_control
        self.m = 0
        self.rows = rows
        self.n = np.zeros(rows)
        self.sq = np.zeros((rows, 7))  # sums of squares: DLC (4), roll angle, LTR front, rear
        self.peak = np.zeros((rows, 7))  # largest magnitudes of the same
        self.lift = np.zeros((rows, 4))  # instants with the tire off the ground
        self.ep_cost = np.zeros(rows)

    # ------------------------------------------------------------------ per step
    def record(self, out: np.ndarray, st) -> None:
        """One instant of every row right after the step: ``out`` (>= rows, n_out) its outputs,
        ``st`` the batch state (the step's terrain samples)."""
        m, R = self.m, self.rows
        self.buf[m] = out[:R, self.c0:self.c0 + len(OBJECTIVE_OUTPUTS)]
        k = st.k
        if R == 1:
            u = st.U[(int(k[0]) - 1) % self.K, int(st.wrow[0])]
            np.subtract(u[self.w_last], u[self.w_prev], out=self.wbuf[m, 0])
        elif st.wid and (k[:R] == k[0]).all():  # the usual batch: one contiguous block of the terrain inputs
            u = st.U[(int(k[0]) - 1) % self.K, :R]
            np.subtract(u[:, self.w_last], u[:, self.w_prev], out=self.wbuf[m])
        else:
            self.wbuf[m] = self._dw(st, k[:R], st.wrow[:R])
        self.m = m + 1
        if self.m == BLOCK:
            self.flush()

    def record_rows(self, out: np.ndarray, st, rows) -> None:
        """One instant of ``rows`` only (``out`` over all rows, ``st`` the state they stepped in)."""
        self.flush()
        rows = np.asarray(rows, dtype=int)
        w = self._dw(st, st.k[rows], st.wrow[rows])
        self._reduce(out[rows, self.c0:self.c0 + len(OBJECTIVE_OUTPUTS)][None], w[None], rows)

    def _dw(self, st, k, wrow) -> np.ndarray:
        """w_n - w_(n-1) (rows, 8) of the control steps just taken (step k - 1 of each row's block)."""
        u = st.U[(k - 1) % self.K, wrow]
        return u[:, self.w_last] - u[:, self.w_prev]

    def _f_dyn(self, out4: np.ndarray, dw: np.ndarray) -> np.ndarray:
        """Dynamic tire forces (..., 4) at the instant: the output columns plus tire_force_w (w_n - w_(n-1)) / 2."""
        f = dw[..., :4] * self.k_half
        f += dw[..., 4:] * self.c_half
        f += out4
        return f

    def _tire(self, out5: np.ndarray, dw: np.ndarray) -> np.ndarray:
        """Load coefficients (..., 4) at the instant from the output columns and the terrain increment."""
        return transmitted(self._f_dyn(out5[..., :4], dw), self.F0)

    def step_cost(self, out: np.ndarray, st, rows=None) -> np.ndarray:
        """This instant's cost of every row (``rows``: only those accumulate), 0 without a cost."""
        R = self.rows
        if self.cost is None:
            return np.zeros(R)
        o = out[:R]
        if self.cost == "travel":
            s = np.abs(o[:, self.i_rot]).max(axis=1)
        else:
            dlc = self._tire(o[:, self.c0:self.c0 + 4], self._dw(st, st.k[:R], st.wrow[:R]))
            s = np.abs(dlc if self.cost == "tire_load" else load_transfer(dlc, self.F0)).max(axis=1)
        c = np.maximum(s - self.cost_limit, 0.0)
        if rows is None:
            self.ep_cost += c
        else:
            c[np.setdiff1d(np.arange(R), rows)] = 0.0
            self.ep_cost += c
        return c

    # ------------------------------------------------------------------ reductions
    def flush(self) -> None:
        if self.m:
            self._reduce(self.buf[:self.m], self.wbuf[:self.m], slice(None))
            self.m = 0

    def _reduce(self, blk: np.ndarray, w: np.ndarray, rows) -> None:
        """Accumulate a block (m instants, rows, 5 columns; terrain increments (m, rows, 8)) into the
        sums of ``rows`` (written for few passes over the block: no stacked temporaries)."""
        m, r = blk.shape[0], blk.shape[1]
        f = self._f_dyn(blk[..., :4], w)
        f *= self.inv_F0
        if f.min() <= -1.0:  # a tire off the ground in the block: DLC = -1 there
            self.lift[rows] += (f <= -1.0).sum(axis=0)
            np.maximum(f, -1.0, out=f)
        phi = blk[..., 4]
        ltr = np.empty((m, r, 2))
        for j, (left, right) in enumerate(_AXLES):
            fl = (f[..., left] + 1.0) * self.F0[left]
            fr = (f[..., right] + 1.0) * self.F0[right]
            s_ = fl + fr
            np.divide(fl - fr, s_, out=ltr[..., j], where=s_ > 0.0)
            ltr[..., j][~(s_ > 0.0)] = 1.0
        sq, pk = self.sq, self.peak
        for c0, x in ((0, f), (5, ltr)):
            k = x.shape[-1]
            sq[rows, c0:c0 + k] += np.einsum("mrk,mrk->rk", x, x)
            pk[rows, c0:c0 + k] = np.maximum(pk[rows, c0:c0 + k], np.maximum(x.max(axis=0), -x.min(axis=0)))
        sq[rows, 4] += np.einsum("mr,mr->r", phi, phi)
        pk[rows, 4] = np.maximum(pk[rows, 4], np.maximum(phi.max(axis=0), -phi.min(axis=0)))
        self.n[rows] += m

    def reset(self, rows) -> None:
        """Rows ``rows`` start an episode."""
        self.flush()
        for a in (self.n, self.sq, self.peak, self.lift, self.ep_cost):
            a[rows] = 0.0

    def summary(self, st) -> dict:
        """The objectives of every row's episode so far: ``road_holding``, ``roll``, ``energy``
        (dicts of arrays over rows, :mod:`torsioride_env.metrics` names) and ``episode_cost``;
        ``st`` the batch state (its damper-power sum, W, over the control steps)."""
        self.flush()
        n = np.maximum(self.n, 1.0)
        p_sum = st.acc_power[:self.rows]
        rms = np.sqrt(self.sq / n[:, None])
        out = {
            "road_holding": {"dlc_rms": rms[:, :4].max(axis=1), "dlc_peak": self.peak[:, :4].max(axis=1),
                             "lift_off_share": self.lift.max(axis=1) / n},
            "roll": {"angle_rms_rad": rms[:, 4], "angle_peak_rad": self.peak[:, 4].copy(),
                     "ltr_peak": self.peak[:, 5:].max(axis=1), "ltr_rms": rms[:, 5:].max(axis=1)},
            "energy": {"damper_power_mean_W": p_sum / n, "damper_energy_J": p_sum * self.dt},
        }
        if self.cost is not None:
            out["episode_cost"] = self.ep_cost.copy()
        return out


def objective_info(summary: dict, i: int) -> dict:
    """Row ``i`` of :meth:`ObjectiveLog.summary` as Python floats (the single environment's info)."""
    return {k: ({f: float(x[i]) for f, x in v.items()} if isinstance(v, dict) else float(v[i]))
            for k, v in summary.items()}
