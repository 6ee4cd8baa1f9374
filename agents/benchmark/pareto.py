"""The comfort / road-holding / travel trade-off (``evaluate.py --pareto FILE``).

Constant damping on every suspended link, :data:`LEVELS` times the nominal passive value (the
action space spans 0.1x-10x), on the evaluation terrains, gives the passive trade-off curve:
A(8) against the dynamic load coefficient (``road_holding.dlc_rms``) and against the bar travel
(``travel.rms_rad``); every evaluated controller is a point on the same axes.  The numbers go to
``FILE.csv`` (one row per point, :func:`torsioride_env.metrics.csv_column` headers).  Units: SI.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.evaluation.episodes import make_vec_env, run_episodes, summarise
from agents.evaluation.outputs import write_csv
from torsioride_env import metrics
from torsioride_env.control.face import env_config
from torsioride_env.plots import pareto_figure, save

#: constant damping levels, multiples of the nominal passive damping (15, log-spaced, 0.1x-10x)
LEVELS = tuple(float(x) for x in np.geomspace(0.1, 10.0, 15))
#: the metrics of a point (CSV columns after ``kind``, ``name``, ``damping_factor``)
POINT_METRICS = ("A8", "a_v", "road_holding.dlc_rms", "road_holding.dlc_peak", "road_holding.lift_off_share",
                 "roll.angle_rms_rad", "roll.ltr_peak", "travel.rms_rad", "travel.peak_rad",
                 "energy.damper_power_mean_W")


class ConstantDamping:
    """Every link at ``factor`` times its nominal damping (the environment's own action map)."""

    def __init__(self, venv, factor: float):
        face = env_config(venv)
        self.factor = float(factor)
        self.action = face.ct_to_action(face.ct_nominal * self.factor)[None]

    def __call__(self, obs):
        return np.repeat(self.action, len(obs), axis=0)

    def describe(self) -> dict:
        return {"name": "constant", "factor": self.factor}


def sweep(env_kwargs: dict, seeds: list[int], levels=LEVELS, log=None) -> list[dict]:
    """The summary (:func:`agents.evaluation.episodes.summarise`) of every constant-damping level."""
    out = []
    venv = make_vec_env(len(seeds), **env_kwargs)
    try:
        for f in levels:
            res = run_episodes(ConstantDamping(venv, f), env_kwargs, seeds, venv=venv)
            out.append({"factor": float(f), **summarise(res["episodes"])})
            if log:
                log(f"  constant {f:.3g} x nominal: A(8) {out[-1]['A8']:.4f} m/s^2")
    finally:
        venv.close()
    return out


def point_row(kind: str, name: str, summary: dict, factor=None) -> dict:
    row = {"kind": kind, "name": name, "damping_factor": factor}
    for m in POINT_METRICS:
        row[metrics.csv_column(m)] = metrics.lookup(summary, m)
    return row


def write_pareto(path, swept: list[dict], results: dict, title: str) -> tuple[Path, Path]:
    """The figure ``path`` and ``path.csv`` (the same stem) of a sweep and the controllers' summaries."""
    path = Path(path)
    rows = [point_row("constant", f"constant {s['factor']:.3g}x", s, s["factor"]) for s in swept]
    rows += [point_row("controller", n, r) for n, r in results.items() if metrics.lookup(r, "road_holding.dlc_rms") is not None]
    csv_path = path.with_suffix(".csv")
    write_csv(csv_path, rows)
    curve = {m: [metrics.lookup(s, m) for s in swept] for m in ("A8", "road_holding.dlc_rms", "travel.rms_rad")}
    points = {n: {m: metrics.lookup(r, m) for m in curve} for n, r in results.items()
              if metrics.lookup(r, "road_holding.dlc_rms") is not None}
    save(pareto_figure(curve, [s["factor"] for s in swept], points, title,
                       {m: f"{m} ({metrics.BY_NAME[m].unit})" for m in curve}), path)
    return path, csv_path
