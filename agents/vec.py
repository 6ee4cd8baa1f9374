"""Adapters between the environment and Stable-Baselines3.

:class:`GymVectorToSB3` wraps a Gymnasium :class:`~gymnasium.vector.VectorEnv` (the native
batched ``TorsioRideVectorEnv`` from ``gym.make_vec(..., vectorization_mode="vector_entry_point")``,
or a ``SyncVectorEnv``) as an SB3 :class:`~stable_baselines3.common.vec_env.VecEnv`:

* SB3 expects *same-step* autoreset: the observation returned with ``done=True`` is already
  the first observation of the next episode, the last one is in
  ``infos[i]["terminal_observation"]``.  Gymnasium's default is next-step autoreset; the
  adapter handles every :class:`~gymnasium.vector.AutoresetMode`: in NEXT_STEP/DISABLED mode
  it resets the finished sub-environments itself (``options={"reset_mask": done}``, or a
  full reset when all are done, which is the usual case since every episode has the same
  length), so no transition is lost or invented.
* terrain seeds: every reset of a sub-environment passes an explicit seed.  In training mode
  (``seed_mode="train"``) they are drawn from a generator seeded with the run seed, in
  ``[0, TRAIN_SEED_LIMIT)`` as a block of consecutive seeds (vehicle i gets s0 + i, Gymnasium's
  convention for ``reset(seed=int)``; a partial reset passes a list, or continues the vehicles'
  generators if the environment refuses lists); in ``seed_mode="fixed"`` the k-th episode started by the
  adapter uses ``seed_base + k`` (held-out validation/evaluation terrains), restarting at
  ``seed_base`` on every :meth:`reset` so that every periodic evaluation sees the same
  terrains.
* ``infos`` are per-environment dicts holding ``terminal_observation``,
  ``TimeLimit.truncated`` and, at the end of an episode, the episode's ride metrics
  (``A8``, ``a_v``, ``rms_weighted``, ``rms_unweighted``, ``mean_damper_power``, ``travel_rms``
  and ``travel`` if the environment gives it) copied from the environment's info.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import error as gym_error
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

TRAIN_SEED_LIMIT = 10_000  #: training terrains use seeds < 10 000
EVAL_SEED_BASE = 10_000  #: evaluate.py / final table: seeds 10 000 + k
VALID_SEED_BASE = 20_000  #: EvalCallback (model selection) terrains: 20 000 + k

_EPISODE_KEYS = ("A8", "a_v", "rms_weighted", "rms_unweighted", "mean_damper_power", "travel_rms", "travel")


def _index_info(infos: dict, i: int, keys=_EPISODE_KEYS) -> dict:
    out = {}
    for k in keys:
        if k not in infos:
            continue
        mask = infos.get("_" + k)
        if mask is not None and not np.asarray(mask)[i]:
            continue
        v = infos[k]
        if isinstance(v, dict):
            out[k] = {kk: float(np.asarray(vv)[i]) for kk, vv in v.items() if not kk.startswith("_")}
        else:
            row = np.asarray(v)[i]
            out[k] = float(row) if row.ndim == 0 else row.astype(float).tolist()
    return out


class GymVectorToSB3(VecEnv):
    """SB3 VecEnv over a Gymnasium vector env (see module docstring)."""

    def __init__(self, venv, seed_mode: str = "train", seed: int = 0, seed_base: int = EVAL_SEED_BASE,
                 action_map=None):
        if seed_mode not in ("train", "fixed"):
            raise ValueError("seed_mode must be 'train' or 'fixed'")
        self.venv = venv
        self.action_map = action_map  # agent output, raw obs -> environment action (None: identity)
        self._last_obs = None
        self.seed_mode = seed_mode
        self.seed_base = int(seed_base)
        self._rng = np.random.default_rng(seed)
        self._next_fixed = self.seed_base
        mode = venv.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self.autoreset_mode = AutoresetMode(mode) if not isinstance(mode, AutoresetMode) else mode
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self.render_mode = getattr(venv, "render_mode", None)

    # -- seeds
    def _draw_seeds(self, k: int) -> list[int]:
        if self.seed_mode == "train":  # a block of consecutive seeds below TRAIN_SEED_LIMIT
            s0 = int(self._rng.integers(0, TRAIN_SEED_LIMIT - k + 1))
            return list(range(s0, s0 + k))
        out = list(range(self._next_fixed, self._next_fixed + k))
        self._next_fixed += k
        return out

    def seed(self, seed: int | None = None):  # SB3 API
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        return [None] * self.num_envs

    # -- VecEnv API
    def reset(self):
        self._next_fixed = self.seed_base
        obs, _ = self.venv.reset(seed=self._draw_seeds(self.num_envs)[0])
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._last_obs = np.asarray(obs, dtype=np.float32)
        if self.action_map is not None:
            self.action_map.reset()
        return self._last_obs

    def step_async(self, actions):
        a = np.asarray(actions, dtype=np.float32).reshape((self.num_envs,) + self.action_space.shape)
        self._actions = a if self.action_map is None else self.action_map(a, self._last_obs)

    def step_wait(self):
        obs, rew, term, trunc, infos = self.venv.step(self._actions)
        obs = np.asarray(obs, dtype=np.float32)
        term = np.asarray(term, dtype=bool)
        trunc = np.asarray(trunc, dtype=bool)
        done = term | trunc
        out_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            idx = np.flatnonzero(done)
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                final = infos.get("final_obs")
                final_info = infos.get("final_info", {})
                for i in idx:
                    d = out_infos[i]
                    d["terminal_observation"] = np.asarray(final[i], dtype=np.float32)
                    d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                    d.update(_index_info(final_info, i) if isinstance(final_info, dict) else {})
            else:
                for i in idx:
                    d = out_infos[i]
                    d["terminal_observation"] = obs[i].copy()
                    d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                    d.update(_index_info(infos, i))
                seeds = self._draw_seeds(len(idx))
                if len(idx) == self.num_envs:
                    new_obs, _ = self.venv.reset(seed=seeds[0])  # consecutive: vehicle i gets seeds[0] + i
                    obs = np.asarray(new_obs, dtype=np.float32)
                else:
                    full = [0] * self.num_envs
                    for i, s in zip(idx, seeds):
                        full[i] = s
                    try:
                        new_obs, _ = self.venv.reset(seed=full, options={"reset_mask": done.copy()})
                    except (TypeError, ValueError, gym_error.Error):  # env refuses a seed list
                        new_obs, _ = self.venv.reset(options={"reset_mask": done.copy()})
                    obs = obs.copy()
                    obs[done] = np.asarray(new_obs, dtype=np.float32)[done]
                if self.action_map is not None and len(idx) == self.num_envs:
                    self.action_map.reset()  # the base law's memory (ADD) starts afresh with the episodes
        self._last_obs = obs  # raw observation the next actions respond to (residual base law)
        return obs, np.asarray(rew, dtype=np.float32), done, out_infos

    def close(self):
        self.venv.close()

    def get_attr(self, attr_name, indices=None):
        n = len(self._idx(indices))
        if hasattr(self.venv, attr_name):
            return [getattr(self.venv, attr_name)] * n
        return [None] * n

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self.venv, method_name)(*args, **kwargs) for _ in self._idx(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._idx(indices))

    def get_images(self):
        return [self.venv.render()]

    def _idx(self, indices):
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
