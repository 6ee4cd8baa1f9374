"""The per-vehicle state of a batch of vehicles (rows) and the row operations on it: a new state,
gathering rows into a sub-batch, scattering them back, and the mirrored dummy row of a single
vehicle.  Units: those of :mod:`torsioride_env.simulate` (SI, rad); counts as float64."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(eq=False)
class BatchState:
    """Per-vehicle arrays (rows = vehicles)."""

    x: np.ndarray
    W: np.ndarray  # terrain samples of the current block (rows, T, 8)
    U: np.ndarray  # per control step of the block: its n_sub + 1 terrain samples (K, rows, 8 (n_sub + 1)),
    # time-major, so that a step of a batch reads one contiguous block; step k is U[k % K]
    k: np.ndarray  # control steps since the start of the record (pre-roll included)
    kend: np.ndarray  # control step at which the row's terrain block ends (RideCore._refill)
    ep: np.ndarray  # control steps since the episode start
    c_app: np.ndarray  # applied damping per link (N m s/rad), lag state
    a_prev: np.ndarray  # previous action (float64)
    acc_w: np.ndarray  # sums of squares of weighted (5), unweighted (5) signals
    acc_travel: np.ndarray
    acc_power: np.ndarray
    trav_peak: np.ndarray  # episode peak |rotation| of the chassis-side bars at control instants, rad
    stop_hits: np.ndarray  # (rows, nb) episode end-stop hits per bar (float64 counts; envs/stops.py)
    stop_on: np.ndarray  # (rows, nb) 1.0 where a bar's stop was engaged in the last control step
    seed: list = field(default_factory=list)
    wrow: np.ndarray | None = None  # terrain row of each state row
    wid: bool = False  # wrow is 0, 1, .. rows - 1
    n: int = 0  # real rows (a single vehicle carries one mirrored dummy row)
    work: dict = field(default_factory=dict)  # work arrays by row count (RideCore._work)
    streams: list = field(default_factory=list)  # terrain_stream.TerrainStream per terrain row (None: one piece)

    def __getstate__(self):
        """Copies (copy.deepcopy, pickle) leave out the work arrays, whose views share memory (the
        state x is one of them): the copy builds its own on its first step and continues exactly
        like the original."""
        d = dict(self.__dict__)
        d["work"] = {}
        d["x"] = np.array(self.x)
        return d


class BatchRows:
    """Row operations of :class:`BatchState` (a mixin of :class:`torsioride_env.envs.core.RideCore`,
    which provides ``ns``, ``n_record``, ``n_control``, ``nu``, ``nb``, ``ct_nom`` and ``a_passive``)."""

    def new_state(self, rows: int) -> BatchState:
        R = max(rows, 2)
        return BatchState(
            x=np.zeros((R, self.ns)), W=np.zeros((R, self.n_record, 8)),
            U=np.zeros((self.n_control, R, self.nu)), k=np.zeros(R, dtype=np.int64),
            kend=np.full(R, self.n_control, dtype=np.int64), streams=[None] * R,
            ep=np.zeros(R, dtype=np.int64), c_app=np.tile(self.ct_nom, (R, 1)),
            a_prev=np.tile(self.a_passive.astype(np.float64), (R, 1)), acc_w=np.zeros((R, 10)),
            acc_travel=np.zeros(R), acc_power=np.zeros(R), seed=[None] * R, trav_peak=np.zeros(R),
            stop_hits=np.zeros((R, self.nb)), stop_on=np.zeros((R, self.nb)),
            wrow=np.arange(R) if rows > 1 else np.zeros(R, dtype=np.int64), wid=rows > 1, n=rows)

    _ARRAYS = ("x", "k", "kend", "ep", "c_app", "a_prev", "acc_w", "acc_travel", "acc_power", "trav_peak",
               "stop_hits", "stop_on")

    def gather(self, st: BatchState, rows) -> BatchState:
        rr = np.asarray(rows)
        if len(rr) == 1:
            rr = np.array([rr[0], rr[0]])
        return BatchState(W=st.W, U=st.U, wrow=st.wrow[rr], seed=[st.seed[r] for r in rr], n=len(rows), wid=False,
                          work=st.work, streams=st.streams, **{a: getattr(st, a)[rr] for a in self._ARRAYS})

    def scatter(self, st: BatchState, sub: BatchState, rows) -> None:
        n = len(rows)
        for a in self._ARRAYS:
            getattr(st, a)[rows] = getattr(sub, a)[:n]
        self.mirror(st)

    def mirror(self, st: BatchState) -> None:
        if st.x.shape[0] > st.n:  # keep the dummy row of a single vehicle identical to it
            for a in self._ARRAYS:
                getattr(st, a)[st.n:] = getattr(st, a)[:1]
