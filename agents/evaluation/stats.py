"""Statistics of the benchmark: intervals over terrains and over training seeds.

Units: A(8) values in m/s^2; relative changes in % (negative = better than the baseline);
``gap_closed`` is a fraction (1 = the controller reaches the bound, 0 = passive).

* Over evaluation terrains (one A(8) per terrain, the terrains in the same order for every
  controller, so that comparisons are paired):

  - :func:`mean_ci` - the mean with its 95 % bootstrap interval (``scipy.stats.bootstrap``,
    BCa, resampling terrains);
  - :func:`paired_change` - the per-terrain relative change ``100 (A8_ctrl / A8_base - 1)``, its mean
    and the bootstrap interval of that mean (terrains resampled with their pair);
  - :func:`gap_closed` - ``(sum A8_passive - sum A8_ctrl) / (sum A8_passive - sum A8_bound)``
    (a ratio of means over the terrains, which stays finite where one terrain's gap is
    small), with the bootstrap interval of the triplets resampled together;
  - :func:`terrain_summary` - the JSON block of every controller (``per_terrain``, ``A8``,
    ``A8_ci``, ``change_vs_passive``, ``gap_closed``; ``gap_closed`` is None with a
    ``gap_closed_reason`` when the bound was not evaluated or is not below passive everywhere).

  Each of them takes ``agg``: the statistic over terrains, ``"mean"`` (arithmetic; the default)
  or ``"rms"`` (``sqrt(mean(A8_k^2))``, the A(8) of the concatenated record, which is what
  ``evaluate.py`` prints as a controller's A(8)).  With ``agg="rms"`` the paired change is
  ``100 (rms(ctrl) / rms(base) - 1)`` and the gap closed ``(rms p - rms c) / (rms p - rms b)``, so the
  interval brackets exactly the number printed beside it; with ``"mean"`` the change is the mean of
  the per-terrain changes and the gap the ratio of sums.

* Over training seeds (runs x terrains, rliable's convention of runs x tasks):
  :func:`aggregate_runs` - the interquartile mean (IQM) with rliable's stratified bootstrap
  interval and the probability of improvement over a named baseline.  The score is "higher is
  better": :func:`improvement_score` turns A(8) into ``1 - A8 / A8_passive`` per terrain.

All randomness comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import stats

LEVEL = 0.95
N_RESAMPLES = 10000


def _vec(values, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a non-empty 1-D sequence of finite numbers, got shape {v.shape}")
    return v


def _interval(data: tuple, statistic, rng: np.random.Generator, paired: bool, level: float, n_resamples: int):
    """[lo, hi] bootstrap interval (BCa; percentile where BCa is undefined), None for one terrain."""
    if data[0].size < 2:
        return None
    if np.all([np.ptp(d) == 0 for d in data]):  # no spread: the interval is the point
        v = float(statistic(*[d[None] for d in data], axis=-1)[0])
        return [v, v]
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (BCa's degenerate-sample warning: fall back)
            r = stats.bootstrap(data, statistic, paired=paired, vectorized=True, confidence_level=level,
                                n_resamples=n_resamples, method=method, random_state=rng)
        lo, hi = float(r.confidence_interval.low), float(r.confidence_interval.high)
        if np.isfinite(lo) and np.isfinite(hi):
            return [lo, hi]
    return None


def _mean(x, axis=-1):
    return np.mean(x, axis=axis)


def _rms(x, axis=-1):
    return np.sqrt(np.mean(np.square(x), axis=axis))


#: statistics over terrains (``agg``)
AGGREGATES = {"mean": _mean, "rms": _rms}


def _agg(agg: str):
    if agg not in AGGREGATES:
        raise ValueError(f"agg must be one of {tuple(AGGREGATES)}, got {agg!r}")
    return AGGREGATES[agg]


def mean_ci(values, rng: np.random.Generator, level: float = LEVEL, n_resamples: int = N_RESAMPLES,
            agg: str = "mean") -> dict:
    """``{"mean", "ci": [lo, hi] or None (one value), "n"}`` of the values (e.g. A(8) per terrain);
    ``mean`` is the statistic ``agg`` (the arithmetic mean, or the rms with ``agg="rms"``)."""
    v = _vec(values, "values")
    f = _agg(agg)
    return {"mean": float(f(v)), "ci": _interval((v,), f, rng, False, level, n_resamples), "n": int(v.size)}


def paired_change(ctrl, base, rng: np.random.Generator, level: float = LEVEL,
                  n_resamples: int = N_RESAMPLES, agg: str = "mean") -> dict:
    """Relative change of ``ctrl`` against ``base`` on the same terrains, in %:
    ``{"mean", "ci", "per_terrain"}`` with per_terrain ``100 (ctrl / base - 1)``; ``mean`` their
    mean (``agg="mean"``) or ``100 (rms(ctrl) / rms(base) - 1)`` (``agg="rms"``, terrains resampled
    in pairs)."""
    c, b = _vec(ctrl, "ctrl"), _vec(base, "base")
    if c.shape != b.shape:
        raise ValueError(f"ctrl and base must be on the same terrains, got {c.size} and {b.size} values")
    if np.any(b <= 0):
        raise ValueError("base values must be > 0 (A(8), m/s^2)")
    d = 100.0 * (c / b - 1.0)
    if _agg(agg) is _mean:
        return {"mean": float(d.mean()), "ci": _interval((d,), _mean, rng, False, level, n_resamples),
                "per_terrain": d.tolist()}
    return {"mean": float(_rms_change(c, b)), "ci": _interval((c, b), _rms_change, rng, True, level, n_resamples),
            "per_terrain": d.tolist()}


def _rms_change(c, b, axis=-1):
    return 100.0 * (_rms(c, axis) / _rms(b, axis) - 1.0)


def _gap(p, c, b, axis=-1):
    return (p - c).sum(axis=axis) / (p - b).sum(axis=axis)


def _gap_rms(p, c, b, axis=-1):
    rp = _rms(p, axis)
    return (rp - _rms(c, axis)) / (rp - _rms(b, axis))


def gap_closed(ctrl, passive, bound, rng: np.random.Generator, level: float = LEVEL,
               n_resamples: int = N_RESAMPLES, agg: str = "mean") -> dict:
    """Fraction of the passive -> bound gap closed: ``{"mean", "ci", "per_terrain"}``, ``mean`` =
    (sum passive - sum ctrl) / (sum passive - sum bound) over the terrains (paired bootstrap of the
    terrain triplets); ``per_terrain`` the same ratio on each terrain."""
    c, p, b = _vec(ctrl, "ctrl"), _vec(passive, "passive"), _vec(bound, "bound")
    if not (c.shape == p.shape == b.shape):
        raise ValueError("ctrl, passive and bound must be on the same terrains")
    if not np.all(p - b > 0):
        raise ValueError("the bound must be below passive on every terrain (gap > 0)")
    g = _gap if _agg(agg) is _mean else _gap_rms
    return {"mean": float(g(p, c, b)), "ci": _interval((p, c, b), g, rng, True, level, n_resamples),
            "per_terrain": ((p - c) / (p - b)).tolist()}


def terrain_summary(per_terrain: dict, rng: np.random.Generator, passive: str = "passive",
                    bound: str | None = "bound", level: float = LEVEL, n_resamples: int = N_RESAMPLES,
                    agg: str = "mean") -> dict:
    """The statistics block of every controller from ``{name: A8 per terrain}`` (same terrain order).

    Keys per controller: ``per_terrain``, ``A8`` (the statistic ``agg`` over terrains), ``A8_ci``,
    and when passive is present ``change_vs_passive`` ({mean, ci}, %) and ``gap_closed`` ({mean,
    ci}, or None with ``gap_closed_reason`` when the bound is missing or not below passive on every
    terrain)."""
    out = {}
    p = per_terrain.get(passive)
    b = per_terrain.get(bound) if bound else None
    reason = None
    if b is None:
        reason = f"{bound or 'the bound'!s} was not evaluated (add it to the controllers)"
    elif p is not None and not np.all(_vec(p, passive) - _vec(b, bound) > 0):
        reason = f"{bound} is not below {passive} on every terrain"
    for name, vals in per_terrain.items():
        v = _vec(vals, name)
        m = mean_ci(v, rng, level, n_resamples, agg)
        rec = {"per_terrain": v.tolist(), "A8": m["mean"], "A8_ci": m["ci"]}
        if p is not None:
            ch = paired_change(v, p, rng, level, n_resamples, agg)
            rec["change_vs_passive"] = {"mean": ch["mean"], "ci": ch["ci"]}
            if reason is None:
                gc = gap_closed(v, p, b, rng, level, n_resamples, agg)
                rec["gap_closed"] = {"mean": gc["mean"], "ci": gc["ci"]}
            else:
                rec["gap_closed"] = None
                rec["gap_closed_reason"] = reason
        out[name] = rec
    return out


def excludes_zero(ci) -> bool:
    """A paired interval excluding 0: the only case where "beats" may be written (else a tie)."""
    return ci is not None and (ci[0] > 0 or ci[1] < 0)


# ---------------------------------------------------------------------------------- training seeds
def improvement_score(a8, a8_passive) -> np.ndarray:
    """Higher-is-better score of rliable from A(8) (runs x terrains): ``1 - A8 / A8_passive``,
    ``A8_passive`` per terrain (broadcast over runs)."""
    a = np.asarray(a8, float)
    p = np.asarray(a8_passive, float)
    return 1.0 - a / p


def _poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """rliable's ``metrics.probability_of_improvement`` (mean over terrains of the Mann-Whitney U
    statistic / (runs_x runs_y), i.e. P(x > y) + P(x = y) / 2), vectorised: rliable calls
    ``scipy.stats.mannwhitneyu`` once per terrain and bootstrap sample (~10 ms each); the test
    checks the two agree."""
    gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    eq = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return np.array([np.mean(gt + 0.5 * eq)])


def _stratified(a: np.ndarray, rng: np.random.Generator, reps: int) -> np.ndarray:
    """rliable's stratified bootstrap resamples (``rliable.library.StratifiedBootstrap``): within
    every terrain (column) the runs are drawn with replacement; (reps, runs, terrains)."""
    R, T = a.shape
    idx = rng.integers(R, size=(reps, R, T))
    return np.take_along_axis(np.broadcast_to(a, (reps, R, T)), idx, axis=1)


def _iqm(x: np.ndarray) -> np.ndarray:
    """rliable's ``metrics.aggregate_iqm`` (25 % trimmed mean over runs x terrains) per resample."""
    return stats.trim_mean(x.reshape(x.shape[0], -1), proportiontocut=0.25, axis=1)


def _poi_batch(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`_poi` per resample: x (B, Rx, T), y (B, Ry, T) -> (B,)."""
    gt = (x[:, :, None, :] > y[:, None, :, :]).mean(axis=(1, 2))
    eq = (x[:, :, None, :] == y[:, None, :, :]).mean(axis=(1, 2))
    return np.mean(gt + 0.5 * eq, axis=1)


def aggregate_runs(scores: dict, rng: np.random.Generator, baseline: str | None = None, reps: int = 20000,
                   level: float = LEVEL) -> dict:
    """rliable aggregate over training seeds.

    ``scores``: {name: array (runs, terrains)}, higher is better (e.g. :func:`improvement_score`),
    every entry over the same terrains.  Returns ``{"iqm": {name: {"value", "ci"}}, "mean": (the same
    for the mean score), and with a ``baseline`` (a key of scores) "probability_of_improvement":
    {name: {"value", "ci"}}}``: the point estimates are rliable's (``metrics.aggregate_iqm``,
    ``aggregate_mean``, ``probability_of_improvement``); the intervals are rliable's stratified
    bootstrap (runs resampled within each terrain, percentile interval), vectorised in numpy:
    ``rliable.library.get_interval_estimates`` takes ~10 ms per resample and entry here (20 000
    resamples of 7 entries: minutes).  The point estimates are computed here too (IQM: the 25 %
    trimmed mean over runs x terrains, scipy.stats.trim_mean; mean: numpy), so rliable is not needed
    at run time; a test (dev install) checks both against rliable."""
    S = {}
    for k, v in scores.items():
        a = np.asarray(v, float)
        if a.ndim != 2 or a.shape[0] < 1 or not np.all(np.isfinite(a)):
            raise ValueError(f"scores[{k!r}] must be a finite (runs, terrains) array, got shape {a.shape}")
        S[k] = a
    tasks = {a.shape[1] for a in S.values()}
    if len(tasks) != 1:
        raise ValueError(f"every entry must be on the same terrains, got {sorted(tasks)} terrains")
    if baseline is not None and baseline not in S:
        raise ValueError(f"baseline {baseline!r} not in scores ({', '.join(S)})")
    q = [(1 - level) / 2 * 100, (1 + level) / 2 * 100]
    ci = lambda b: [float(v) for v in np.percentile(b, q)]  # noqa: E731
    boot = {k: _stratified(a, rng, reps) for k, a in S.items()}
    out = {"iqm": {}, "mean": {}}
    for k, a in S.items():
        out["iqm"][k] = {"value": float(_iqm(a[None])[0]), "ci": ci(_iqm(boot[k])), "runs": int(a.shape[0])}
        out["mean"][k] = {"value": float(np.mean(a)), "ci": ci(boot[k].mean(axis=(1, 2))),
                          "runs": int(a.shape[0])}
    if baseline is not None:
        out["probability_of_improvement"] = {
            k: {"value": float(_poi(S[k], S[baseline])[0]), "ci": ci(_poi_batch(boot[k], boot[baseline])),
                "baseline": baseline} for k in S if k != baseline}
        if not out["probability_of_improvement"]:
            del out["probability_of_improvement"]
    return out


def runs_terrains_mean(scores: dict, rng: np.random.Generator, baseline: str | None = None, level: float = LEVEL,
                       n_resamples: int = N_RESAMPLES) -> dict:
    """Mean score over runs x terrains with a two-level percentile bootstrap: each resample draws the
    terrains (the same draw for every entry: paired) and, within every entry, its runs.  Unlike
    rliable's stratified bootstrap (runs only, terrains fixed) the interval covers both sources of
    spread.  ``scores``: {name: (runs, terrains)}.  Returns ``{name: {"mean", "ci"}}`` and, with a
    ``baseline``, ``{name: {..., "minus_baseline": {"mean", "ci"}}}`` (the paired difference of the
    means, same terrain draws)."""
    S = {k: np.asarray(v, float) for k, v in scores.items()}
    T = {a.shape[1] for a in S.values()}
    if len(T) != 1:
        raise ValueError("every entry must be on the same terrains")
    T = T.pop()
    t_idx = rng.integers(T, size=(n_resamples, T))
    boot = {}
    for k, a in S.items():
        r_idx = rng.integers(a.shape[0], size=(n_resamples, a.shape[0]))
        # mean over the drawn runs of each resample, then over the drawn terrains
        per_terrain = a[r_idx].mean(axis=1)  # (B, T): runs resampled
        boot[k] = np.take_along_axis(per_terrain, t_idx, axis=1).mean(axis=1)
    q = [(1 - level) / 2 * 100, (1 + level) / 2 * 100]
    out = {}
    for k, a in S.items():
        out[k] = {"mean": float(a.mean()), "ci": [float(v) for v in np.percentile(boot[k], q)]}
        if baseline is not None and k != baseline:
            d = boot[k] - boot[baseline]
            out[k]["minus_baseline"] = {"mean": float(a.mean() - S[baseline].mean()),
                                        "ci": [float(v) for v in np.percentile(d, q)], "baseline": baseline}
    return out
