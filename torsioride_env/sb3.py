"""The native vector env as a Stable-Baselines3 VecEnv: :func:`make_vec_env` (public helper).

::

    from stable_baselines3 import SAC
    from torsioride_env.sb3 import make_vec_env
    from torsioride_env.wrappers import ResidualAction

    venv = make_vec_env("TorsioRide-Both-v0", 8, seed=0, obs_mode="state",
                        wrapper_class=ResidualAction, wrapper_kwargs={"base": "clipped_lqr"})
    SAC("MlpPolicy", venv).learn(100_000)

:func:`make_vec_env` builds ``gym.make_vec(id, n, vectorization_mode="vector_entry_point")``
(all vehicles stepped together in one batch: :class:`torsioride_env.envs.TorsioRideVectorEnv`),
applies the vector mirrors of the action wrappers (:mod:`torsioride_env.wrappers`), and adapts
the result to SB3's VecEnv API (:class:`GymVectorToSB3`) with a ``VecMonitor``.  It replaces
SB3's ``make_vec_env`` (N single environments in a ``DummyVecEnv``), which steps the vehicles
one by one (speed: ``python benchmarks/sb3_vec_env.py``).

BLAS threads: every call of the VecEnv (reset, step, the action wrappers and the base laws
inside it) runs with the BLAS libraries limited to one thread, as ``train.py`` and
``evaluate.py`` run (:mod:`torsioride_env.envs._blas`; the counts are restored when the call
returns, so torch and the user's code keep theirs).  The CLIs also set
``torch.set_num_threads(1)`` (small networks: one thread is the fastest); a plain-SB3 script may do
the same.

Adapter semantics (:class:`GymVectorToSB3`):

* SB3 expects *same-step* autoreset: the observation returned with ``done=True`` is already
  the first observation of the next episode, the last one is in
  ``infos[i]["terminal_observation"]``.  Gymnasium's default is next-step autoreset; the
  adapter handles every :class:`~gymnasium.vector.AutoresetMode`: in NEXT_STEP/DISABLED mode
  it resets the finished sub-environments itself (``options={"reset_mask": done}``, or a
  full reset when all are done, which is the usual case since every episode has the same
  length), so no transition is lost or invented.
* terrain seeds: every reset of a sub-environment passes an explicit seed.  In training mode
  (``seed_mode="train"``) they are drawn from a generator seeded with ``seed``, in
  ``[0, TRAIN_SEED_LIMIT)`` as a block of consecutive seeds (vehicle i gets s0 + i, Gymnasium's
  convention for ``reset(seed=int)``; a partial reset passes a list, or continues the vehicles'
  generators if the environment refuses lists); in ``seed_mode="fixed"`` the k-th episode started by the
  adapter uses ``seed_base + k`` (held-out validation/evaluation terrains), restarting at
  ``seed_base`` on every :meth:`reset` so that every periodic evaluation sees the same
  terrains.  The benchmark's evaluation terrains (10 000 + k) and validation terrains
  (20 000 + k) are thus never trained on.
* ``infos`` are per-environment dicts holding ``terminal_observation``,
  ``TimeLimit.truncated`` and, at the end of an episode, the episode's ride metrics
  (``A8``, ``a_v``, ``rms_weighted``, ``rms_unweighted``) copied from the environment's info.
"""


from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import error as gym_error
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import torsioride_env  # noqa: F401  (registers the TorsioRide ids)
from torsioride_env.randomize import RandomizedVectorEnv
from torsioride_env.wrappers import vector_mirror

from .envs._blas import blas_limited

TRAIN_SEED_LIMIT = 10_000  #: training terrains use seeds < 10 000
EVAL_SEED_BASE = 10_000  #: evaluate.py / final table: seeds 10 000 + k
VALID_SEED_BASE = 20_000  #: EvalCallback (model selection) terrains: 20 000 + k

_EPISODE_KEYS = ("A8", "a_v", "rms_weighted", "rms_unweighted", "mean_damper_power", "travel_rms", "travel",
                 "road_holding", "roll", "energy", "episode_cost")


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
    """SB3 VecEnv over a Gymnasium vector env (see the module docstring); built by :func:`make_vec_env`."""

    def __init__(self, venv, seed_mode: str = "train", seed: int = 0, seed_base: int = EVAL_SEED_BASE):
        if seed_mode not in ("train", "fixed"):
            raise ValueError("seed_mode must be 'train' or 'fixed'")
        self.venv = venv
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

    # -- VecEnv API (BLAS limited to one thread inside, as the CLIs run: envs/_blas.py)
    @blas_limited
    def reset(self):
        self._next_fixed = self.seed_base
        obs, _ = self.venv.reset(seed=self._draw_seeds(self.num_envs)[0])
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return np.asarray(obs, dtype=np.float32)

    def step_async(self, actions):
        self._actions = np.asarray(actions, dtype=np.float32).reshape((self.num_envs,) + self.action_space.shape)

    @blas_limited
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


def _wrapper_list(wrapper_class, wrapper_kwargs) -> list:
    """[(class, kwargs)] of ``wrapper_class``: a class, or a list of classes / (class, kwargs) pairs."""
    if wrapper_class is None:
        return []
    if isinstance(wrapper_class, (list, tuple)):
        if wrapper_kwargs:
            raise TypeError("wrapper_kwargs goes with a single wrapper_class; give a list of (class, kwargs) pairs")
        return [(w, {}) if not isinstance(w, (list, tuple)) else (w[0], dict(w[1])) for w in wrapper_class]
    return [(wrapper_class, dict(wrapper_kwargs or {}))]


def make_vector_env(env_id: str = "TorsioRide-v0", n_envs: int = 1, wrapper_class=None, wrapper_kwargs=None,
                    randomize=None, **env_kwargs):
    """The native Gymnasium vector env of ``env_id`` with the vector mirrors of ``wrapper_class``
    (:func:`torsioride_env.wrappers.vector_mirror`), before the SB3 adapter; ``randomize`` (None,
    or the ranges of :class:`torsioride_env.randomize.RandomizationRanges`, ``{}``: the defaults):
    domain-randomised vehicles (:class:`torsioride_env.randomize.RandomizedVectorEnv`) instead."""
    import gymnasium as gym

    if int(n_envs) != n_envs or n_envs < 1:
        raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
    # no max_episode_steps: the environment truncates itself at episode_s
    if randomize is None:
        venv = gym.make_vec(env_id, num_envs=int(n_envs), vectorization_mode="vector_entry_point", **env_kwargs)
    else:

        venv = RandomizedVectorEnv(int(n_envs), randomize, **{**gym.spec(env_id).kwargs, **env_kwargs})
    for cls, cls_kw in _wrapper_list(wrapper_class, wrapper_kwargs):
        venv = vector_mirror(cls)(venv, **cls_kw)
    return venv


def make_vec_env(env_id: str = "TorsioRide-v0", n_envs: int = 1, *, seed: int = 0, wrapper_class=None,
                 wrapper_kwargs=None, seed_mode: str = "train", seed_base: int = EVAL_SEED_BASE,
                 monitor: bool = True, randomize=None, **env_kwargs) -> VecEnv:
    """``n_envs`` vehicles of ``env_id`` (a registered TorsioRide id) as one SB3 VecEnv.

    * ``env_kwargs``: the environment's keyword arguments (``axle``, ``obs_mode``, ``episode_s``...,
      help(torsioride_env.envs.TorsioRideEnv)), over the registered id's own.
    * ``wrapper_class`` (+ ``wrapper_kwargs``), as in SB3's ``make_vec_env``: an action wrapper of
      :mod:`torsioride_env.wrappers` (its vector mirror is applied to the batch), a Gymnasium vector
      wrapper class, or a list of classes / ``(class, kwargs)`` pairs applied in order.
    * ``seed``: the run seed of the training terrains (``seed_mode="train"``: consecutive blocks
      of seeds < TRAIN_SEED_LIMIT drawn from it); ``seed_mode="fixed"``: the k-th episode uses
      terrain ``seed_base + k``, from ``seed_base`` again at every reset (validation, evaluation).
    * ``monitor``: wrap in SB3's ``VecMonitor`` (episode returns and lengths in the infos and logs).
    * ``randomize``: domain-randomised vehicles (:func:`make_vector_env`).

    Every VecEnv call runs with single-threaded BLAS (module docstring)."""
    from stable_baselines3.common.vec_env import VecMonitor

    venv = make_vector_env(env_id, n_envs, wrapper_class, wrapper_kwargs, randomize=randomize, **env_kwargs)
    v = GymVectorToSB3(venv, seed_mode=seed_mode, seed=seed, seed_base=seed_base)
    return VecMonitor(v) if monitor else v
