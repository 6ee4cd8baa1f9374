"""The ride metrics of the periodic evaluation in SB3's logger.

:class:`RideEval` is SB3's ``EvalCallback`` that also collects, from the ``info`` of every
validation episode's last step (:class:`torsioride_env.sb3.GymVectorToSB3` copies the environment's
episode metrics there), the quantities the benchmark is about, and records their mean over the
episodes with ``logger.record_mean`` before the callback's own ``dump``: TensorBoard and the CSV
log (``tb/ALGO_N/progress.csv``, :func:`ride_logger`) then hold, at the evaluation's step,

    eval/A8                 A(8), m/s^2 (ISO 2631-1 daily exposure, the benchmark's score)
    eval/a_v                vector sum of the weighted rms, m/s^2
    eval/rms_w_<axis>       weighted rms per seat axis: x, y, z in m/s^2, roll, pitch in rad/s^2
    eval/damper_power       mean power dissipated by the dampers over the episode, W
    eval/travel_rms         rms bar rotation (damper travel), rad
    eval/travel[_<k>]       the environment's ``travel`` info, when it gives one

The means are also kept in :attr:`RideEval.ride_metrics` for the callbacks that run after the
evaluation (``eval_log.csv``, the Optuna reports of :mod:`agents.learning.tuning`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback

from torsioride_env.model import SEAT_OUTPUTS

#: the columns eval_log.csv gets after its original five (the eval/<name> keys, without travel[_k])
CSV_KEYS = ("A8", "a_v", *(f"rms_w_{a}" for a in SEAT_OUTPUTS), "damper_power", "travel_rms")


def _num(v) -> float | None:
    """``v`` as a float (NaN kept: a diverged episode must reach the pruner), None if not a number."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def episode_metrics(info: dict) -> dict[str, float]:
    """The ride metrics in one episode-end ``info`` (names without the ``eval/`` prefix)."""
    out: dict[str, float] = {}
    for src, dst in (("A8", "A8"), ("a_v", "a_v"), ("mean_damper_power", "damper_power"), ("travel_rms", "travel_rms")):
        if src in info and _num(info[src]) is not None:
            out[dst] = _num(info[src])
    for a, v in (info.get("rms_weighted") or {}).items():
        if _num(v) is not None:
            out[f"rms_w_{a}"] = _num(v)
    travel = info.get("travel")
    if isinstance(travel, dict):
        out.update({f"travel_{k}": _num(v) for k, v in travel.items() if _num(v) is not None})
    elif travel is not None:
        arr = np.atleast_1d(np.asarray(travel, dtype=float)).ravel()
        out.update({"travel": float(arr[0])} if arr.size == 1 else {f"travel_{i}": float(x) for i, x in enumerate(arr)})
    return out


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
            self.logger.record_mean(f"eval/{k}", v)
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
