"""Controllers for TorsioRide-v0 (issue 4): one interface, ``action = controller(obs)`` (+ ``reset()``).

* :mod:`agents.controllers` - ``passive``, ``best_constant`` and the classic semi-active laws
  (``skyhook_onoff``, ``skyhook``, ``groundhook``, ``add``, ``mixed``); :func:`make_controller`.
* :mod:`agents.best_constant` - the frequency-domain search of the best constant damping.
* :mod:`agents.sb3` - SAC (default), TD3, PPO: rl-zoo3-format hyperparameters (``agents/hyperparams``, :mod:`agents.recipes`),
  loaded policies as controllers (:func:`load_policy`, VecNormalize statistics applied).
* :mod:`agents.vec` - terrain-seed conventions; the SB3 adapter is torsioride_env.sb3 (public helper make_vec_env).
* :mod:`agents.evaluation` - fixed evaluation terrains, metrics, the comparison table.
* :mod:`agents.experiment` - one training run (rl-zoo3 ExperimentManager shape), crash-safe.
* :mod:`agents.runfiles` - safe run-folder files (atomic writes, JSON statistics, manifest, lock).
* :mod:`agents.convert` - old (pickle) run folders to the safe format.
* :mod:`agents.train_cli`, :mod:`agents.evaluate_cli` - ``torsioride-train`` / ``torsioride-evaluate``
  (``train.py`` / ``evaluate.py`` call them).
* :mod:`agents.tuning`, :mod:`agents.search_space`, :mod:`agents.tune_cli` - Optuna tuning
  (``tune.py`` / ``torsioride-tune``); :mod:`agents.multirun` - ``train.py --seeds/--trial-id``;
  :mod:`agents.ridelog` - the ride metrics in TensorBoard/CSV; :mod:`agents.provenance`.

See docs/agents.md.
"""

from .controllers import BUILTIN, CLASSIC, Controller, ConstantController, make_controller  # noqa: F401

__all__ = ["BUILTIN", "CLASSIC", "Controller", "ConstantController", "make_controller", "load_policy"]


def load_policy(path: str, axle: str, load: str = "unloaded", trust_pickle: bool = False):
    """An SB3 run folder / model .zip / ``"pretrained"`` as a controller (lazy: imports SB3).
    Weights only, nothing from the folder is executed; pickled files need ``trust_pickle``."""
    from .sb3 import load_policy as _lp

    return _lp(path, axle, load, trust_pickle=trust_pickle)
