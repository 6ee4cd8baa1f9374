"""Passive-twin (difference) reward: a training option that cuts the return's variance.

The reward of a TorsioRide vehicle is dominated by the terrain it drives over: across terrains the
return of one 30 s episode varies by far more than any damping policy can change it.  This
wrapper runs, beside the agent's vehicle, a *passive twin*: the same configuration, the same
terrain record (the same seeds, so the same generator stream), the nominal passive damping at
every step.  The reward the agent receives becomes

    r'(t) = r(t) - r_twin(t)

where ``r`` is the environment's reward (dimensionless, see the env's Rewards section) and
``r_twin`` the twin's reward at the same control step.  ``r_twin`` depends on the terrain and
never on the agent's actions, so for every policy the expected return changes by the same
constant (given the terrain): the optimal policy is unchanged, while the terrain-driven part of
the return cancels (a difference reward / control variate).  The observation is untouched: the
policy still sees only its own sensors; the twin is a training device, never a sensor.

``info["reward_env"]`` carries the environment's own reward, ``info["reward_twin"]`` the twin's.
Evaluation uses the plain environment (A(8) is in ``info`` either way).

Use: ``PassiveTwinReward(gym.make("TorsioRide-v0", ...))`` on a single env,
``PassiveTwinRewardVector(TorsioRideVectorEnv(n, ...))`` on the native vector env (the vector
mirror of the single-env wrapper, ``torsioride_env.wrappers.vector_mirror``).  In a recipe
(agents/hyperparams/*.yml, rl-zoo3's format) it is an ``env_wrapper`` entry before the action
wrapper::

    env_wrapper:
      - torsioride_env.twin.PassiveTwinReward
      - torsioride_env.wrappers.LogRatioAction

train.py applies it to the training vehicles only (its validation and evaluation use the plain
reward; model selection is unchanged: on fixed terrains the twin's return is a constant).  Terminations
never happen and episodes have a fixed length, so the twin stays aligned with the agent's
vehicle through every (auto)reset.  Costs one more simulated vehicle per vehicle.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorWrapper

__all__ = ["PassiveTwinReward", "PassiveTwinRewardVector", "twin_of"]


def _config_kwargs(base) -> dict:
    cfg = base.config
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}


def twin_of(base, **extra):
    """A new environment of the same class and configuration as ``base`` (an unwrapped
    TorsioRide env or vector env), on the same numerical path (compiled kernel or numpy)."""
    kw = _config_kwargs(base)
    kw.update(extra)
    return type(base)(kernel=base.core.kernel, **kw)


def _check_unbounded(base):
    if base.config.episode_s is None:
        raise ValueError("the passive twin needs a bounded episode (episode_s not None): "
                         "with an outside time limit the twin could not follow the agent's resets")


def _fresh_seed() -> int:
    """A seed for both vehicles when the caller gives none (as Gymnasium does for seed=None)."""
    return int(np.random.SeedSequence().generate_state(1)[0])


def _reset_pair(w, seed, options):
    """Reset the agent's env and its twin with the same seed (a fresh one if the first reset has
    none: both generators must start from the same state); returns the agent's (obs, info)."""
    if seed is None and not w._seeded:
        seed = _fresh_seed()
    w._seeded = w._seeded or seed is not None
    obs, info = w.env.reset(seed=seed, options=options)
    w.twin.reset(seed=seed, options=options)
    return obs, info


class PassiveTwinReward(gym.Wrapper):
    """Single env: reward minus that of a passive twin on the same terrain (module docstring)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        base = env.unwrapped
        _check_unbounded(base)
        self.twin = twin_of(base)
        self._a_twin = self.twin.passive_action()
        self._seeded = False

    def reset(self, *, seed=None, options=None):
        return _reset_pair(self, seed, options)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        _, r_twin, t_term, t_trunc, _ = self.twin.step(self._a_twin)
        if (t_term, t_trunc) != (term, trunc):
            raise RuntimeError("the passive twin lost step with the agent's vehicle (episode ends differ)")
        info = dict(info, reward_env=r, reward_twin=r_twin)
        return obs, float(r) - float(r_twin), term, trunc, info


class PassiveTwinRewardVector(VectorWrapper):
    """Native vector env: per vehicle, reward minus that of its passive twin (module docstring).

    The twins form a second vector env of the same size; ``reset(seed=s)`` seeds vehicle i and
    its twin with s + i, autoresets continue both generators in step."""

    def __init__(self, env):
        super().__init__(env)
        base = env.unwrapped
        _check_unbounded(base)
        self.twin = twin_of(base, num_envs=base.num_envs)
        self._a_twin = self.twin.passive_action()
        self._seeded = False

    def reset(self, *, seed=None, options=None):
        return _reset_pair(self, seed, options)

    def step(self, actions):
        obs, r, term, trunc, info = self.env.step(actions)
        _, r_twin, t_term, t_trunc, _ = self.twin.step(self._a_twin)
        if not (np.array_equal(term, t_term) and np.array_equal(trunc, t_trunc)):
            raise RuntimeError("the passive twins lost step with the agents' vehicles (episode ends differ)")
        info = dict(info, reward_env=np.asarray(r).copy(), reward_twin=np.asarray(r_twin).copy())
        return obs, np.asarray(r) - np.asarray(r_twin), term, trunc, info


PassiveTwinReward.vector_wrapper = PassiveTwinRewardVector
