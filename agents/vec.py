"""The terrain-seed conventions of training and evaluation, and the SB3 adapter of the native
vector env (now public: :mod:`torsioride_env.sb3`, whose docstring describes autoreset, seeds
and infos; re-exported here for the agents' code and older imports)."""

from torsioride_env.sb3 import EVAL_SEED_BASE, TRAIN_SEED_LIMIT, VALID_SEED_BASE, GymVectorToSB3

__all__ = ["EVAL_SEED_BASE", "TRAIN_SEED_LIMIT", "VALID_SEED_BASE", "GymVectorToSB3"]
