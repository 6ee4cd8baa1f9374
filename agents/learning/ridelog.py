"""The ride metrics of the periodic evaluation in SB3's logger.

:class:`RideEval` is SB3's ``EvalCallback`` that also collects, from the ``info`` of every
validation episode's last step (:class:`torsioride_env.sb3.GymVectorToSB3` copies the environment's
episode metrics there), the quantities the benchmark is about, and records their mean over the
episodes with ``logger.record_mean`` before the callback's own ``dump``: TensorBoard and the CSV
log (``tb/ALGO_N/progress.csv``, :func:`ride_logger`) then hold, at the evaluation's step, the
metrics :data:`torsioride_env.metrics.TRAINING_METRICS` under the tags
:func:`torsioride_env.metrics.tag` (``eval/A8``, ``eval/weighted.z``, ``eval/road_holding.dlc_rms``,
``eval/roll.ltr_peak``, ``eval/travel.rms_rad``, ``eval/energy.damper_power_mean_W``, ...; names,
units and definitions in :mod:`torsioride_env.metrics`).  The evolution-strategies trainer
(:mod:`agents.learning.es`) logs the same tags and columns through :func:`log_validation`.

The means are also kept in :attr:`RideEval.ride_metrics` (by metric name) for the callbacks that
run after the evaluation (``eval_log.csv``, the Optuna reports of :mod:`agents.learning.tuning`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback

from torsioride_env import metrics

#: the metrics eval_log.csv gets after its own columns (headers :func:`torsioride_env.metrics.csv_column`)
CSV_KEYS = metrics.TRAINING_METRICS
#: their eval_log.csv headers
CSV_HEADERS = tuple(metrics.csv_column(k) for k in CSV_KEYS)


def _num(v) -> float | None:
    """``v`` as a float (NaN kept: a diverged episode must reach the pruner), None if not a number."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def episode_metrics(info: dict, i: int | None = None) -> dict[str, float]:
    """The training metrics (:data:`CSV_KEYS`, by name) in one episode-end ``info`` (row ``i`` of a
    vector env's info)."""
    out: dict[str, float] = {}
    for k, v in metrics.flatten(metrics.from_info(info, i), CSV_KEYS).items():
        if _num(v) is not None:
            out[k] = _num(v)
    return out


def log_validation(logger, episodes: list[dict[str, float]], step: int) -> dict[str, float]:
    """Record the mean over ``episodes`` (:func:`episode_metrics` each) of every metric under its
    tag and dump at ``step``; returns the means by name."""
    keys = [k for k in CSV_KEYS if any(k in e for e in episodes)]
    means = {k: float(np.mean([e[k] for e in episodes if k in e])) for k in keys}
    for k, v in means.items():
        logger.record(metrics.tag(k), v)
    logger.dump(step)
    return means


class RideEval(EvalCallback):
    """``EvalCallback`` that logs the ride metrics of the validation episodes (module docstring)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._episodes: list[dict[str, float]] = []
        self.ride_metrics: dict[str, float] = {}

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self._episodes = []  # this call evaluates: collect its episodes afresh
            self.ride_metrics = {}
        return super()._on_step()

    def _log_success_callback(self, locals_: dict, globals_: dict) -> None:
        super()._log_success_callback(locals_, globals_)
        if not locals_.get("done"):
            return
        m = episode_metrics(locals_.get("info") or {})
        self._episodes.append(m)
        for k, v in m.items():
            self.logger.record_mean(metrics.tag(k), v)
        keys = {k for e in self._episodes for k in e}
        self.ride_metrics = {k: float(np.mean([e[k] for e in self._episodes if k in e])) for k in sorted(keys)}


def ride_logger(tensorboard_log: str, tb_log_name: str, reset_num_timesteps: bool):
    """SB3's logger of ``learn`` (the same ``tb/<name>_<n>`` folder ``configure_logger`` picks) with
    a CSV output (``progress.csv``) beside the TensorBoard events: every ``logger.record`` key,
    ``eval/A8`` included, in both.  A resumed run's earlier ``progress.csv`` is kept as
    ``progress.K.csv``.  Pass to ``model.set_logger`` before ``learn``."""
    from stable_baselines3.common.logger import make_output_format
    from stable_baselines3.common.utils import configure_logger

    logger = configure_logger(0, tensorboard_log, tb_log_name, reset_num_timesteps)
    csv = Path(logger.dir) / "progress.csv"
    if csv.exists():  # a resumed run continues in the same folder; SB3's CSV output starts its file anew
        k = next(k for k in range(1, 10**6) if not (csv.parent / f"progress.{k}.csv").exists())
        csv.rename(csv.parent / f"progress.{k}.csv")
    logger.output_formats.append(make_output_format("csv", logger.dir))
    return logger
