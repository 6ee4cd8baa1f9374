"""Action parametrisations of TorsioRide as Gymnasium wrappers (single and native vector env).

The environment's own action ``a`` in [-1, 1] per suspended link is affine in the link's
torsional damping: ``Ct = Ct_nom r`` with the damping ratio ``r = lo + (a + 1)(hi - lo)/2``,
``(lo, hi) = ct_range`` (default (0.1, 10): multiples of the link's nominal, passive, damping
``Ct_nom`` in N m s/rad).  The wrappers below give an agent a different action ``u`` in [-1, 1]
(same shape, float32) and translate it to ``a``; the environment, its reward and its
observation are unchanged.  Wrapped and unwrapped runs are the same physics.

* :class:`LogRatioAction` / :class:`VectorLogRatioAction`: ``u`` is the logarithm of the
  damping ratio, scaled to the range: ``r = hi ** u`` for u >= 0, ``lo ** (-u)`` for u < 0, so
  u = -1, 0, 1 give ``lo``, the passive damping (r = 1) and ``hi``.  A fresh policy (u ~ 0)
  starts at the passive suspension, and equal steps in u are equal factors in damping.
* :class:`ResidualAction` / :class:`VectorResidualAction` (residual policy learning): ``u``
  scales, in log space, the damping a *base law* commands at the same instant:
  ``r = clip(r_base hi ** (span u), lo, hi)``, ``r_base`` the ratio of the base law's action on
  the current observation (computed once per observation, when it arrives: ``base_action``;
  ``action()`` may be called any number of times; the wrapper then tells the law the action really sent,
  ``law.applied(action)`` if it has one, so that an estimator-fed law predicts with the damping
  actually applied).  u = 0 is the base law itself; ``span`` (default
  :data:`RESIDUAL_SPAN` = 0.5) sets the authority: u = +-1 multiplies or divides the base
  damping by ``hi ** span`` (10 ** 0.5 ~ 3.16 with the default range).  ``observe_base=True``
  appends the base action (the environment action the law commands for this observation,
  [-1, 1] per link) to the observation the agent sees: a residual policy then knows what it is
  correcting, which the law's internal state (e.g. the Kalman filter of ``lqg``) hides from it.

The base law of a residual
--------------------------
``base`` is either

* a **callable law** ``law(obs) -> action``: an environment action (the unwrapped env's space,
  shape ``(n_links,)``, or ``(N, n_links)`` for a batch of observations in the vector env) for
  the raw observation; an optional ``law.reset()`` is called whenever the wrapped env resets
  (laws with memory, e.g. ADD's acceleration estimate); or
* a **string**, resolved when the wrapper is built:

  - a built-in controller name of :mod:`torsioride_env.control.registry` (``"add"``, ``"mixed"``,
    ``"clipped_lqr"``, ``"skyhook"``...): ``torsioride_env.control.registry.make_controller(name, env)``;
  - a dotted name ``"package.module:factory"`` (or ``"package.module.factory"``): the factory is
    imported and called with the unwrapped environment, ``factory(env) -> law``.  This form is
    for Python callers only: a value read from a file (a recipe, a run folder's config.json, a
    tuning trial) may name a registry controller only (``agents.learning.recipes.check_base``).

  A string keeps a wrapper specification plain data (YAML ``env_wrapper`` entries of rl-zoo3,
  run folders' config.json).  ``clipped_lqr`` needs ``obs_mode="state"`` and ``lqg`` the
  ``sensors`` track (the same law fed by the Kalman filter); skyhook, ADD, mixed and ``mpc`` run on
  either (the Kalman filter's estimate on ``sensors``).

In the vector env the base law gets the whole batch, and a reset of any vehicle resets the law
(all vehicles end their episodes together in TorsioRide, equal lengths; with unequal lengths a
law with memory restarts its estimate for all vehicles at that step).

:class:`ActionMap` is the map itself (agent output -> environment action, the residual's base
action once per observation): every wrapper below holds one, and the evaluation of a trained
policy uses the same class (``agents.learning.policies.ActionMap``).

Each single-env wrapper names its vector mirror (``vector_wrapper``); :func:`vector_mirror`
maps one to the other (``torsioride_env.sb3.make_vec_env`` applies it).
"""

from __future__ import annotations

import importlib

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorActionWrapper

from torsioride_env.control.registry import make_controller

from .envs._blas import blas_limited

RESIDUAL_SPAN = 0.5  #: default authority of a residual: u = +-1 scales the base damping by hi ** +-0.5


# ---------------------------------------------------------------- the maps (pure functions)
def _ct_range(env) -> tuple[float, float]:
    cfg = getattr(getattr(env, "unwrapped", env), "config", None)
    if cfg is None or not hasattr(cfg, "ct_range"):
        raise TypeError(f"{type(env).__name__} is not a TorsioRide environment (no config.ct_range)")
    return tuple(float(v) for v in cfg.ct_range)


def ratio_to_action(r, ct_range) -> np.ndarray:
    """The environment action of damping ratio(s) ``r`` (multiples of Ct_nom), clipped to [-1, 1]."""
    lo, hi = (float(v) for v in ct_range)
    return np.clip(-1.0 + 2.0 * (np.asarray(r, np.float64) - lo) / (hi - lo), -1.0, 1.0).astype(np.float32)


def action_to_ratio(a, ct_range) -> np.ndarray:
    """The damping ratio(s) Ct / Ct_nom of environment action(s) ``a`` in [-1, 1]."""
    lo, hi = (float(v) for v in ct_range)
    return lo + (np.asarray(a, np.float64) + 1.0) * 0.5 * (hi - lo)


def log_ratio_action(u, ct_range) -> np.ndarray:
    """Environment action of the log-ratio agent output ``u`` (clipped to [-1, 1])."""
    lo, hi = (float(v) for v in ct_range)
    u = np.clip(np.asarray(u, np.float64), -1.0, 1.0)
    return ratio_to_action(np.where(u >= 0, hi ** u, lo ** (-u)), ct_range)


def residual_action(u, base_action, ct_range, span: float = RESIDUAL_SPAN) -> np.ndarray:
    """Environment action of the residual agent output ``u`` over the base law's action."""
    lo, hi = (float(v) for v in ct_range)
    u = np.clip(np.asarray(u, np.float64), -1.0, 1.0)
    r_base = action_to_ratio(base_action, ct_range)
    return ratio_to_action(np.clip(r_base * hi ** (float(span) * u), lo, hi), ct_range)


def _check_span(span) -> float:
    try:
        s = float(span)
    except (TypeError, ValueError):
        s = float("nan")
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"span must be a finite number > 0, got {span!r}")
    return s


@blas_limited
def resolve_base(base, env):
    """The base law of a residual (see the module docstring): a callable is returned as it is,
    a string is resolved now (built-in controller name, or ``module:factory`` called with ``env``).
    Single-threaded BLAS inside, as in the env's own calls (the Riccati equations of the model-based
    laws solve about ten times faster single-threaded on a 2-core machine)."""
    if callable(base):
        return base
    if not isinstance(base, str) or not base:
        raise TypeError(f"base must be a callable law or a string, got {base!r}")
    if ":" not in base and "." not in base:
        return make_controller(base, getattr(env, "unwrapped", env))
    mod, _, attr = base.partition(":") if ":" in base else base.rpartition(".")
    try:
        factory = getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"cannot resolve base={base!r}: {e}") from None
    return factory(getattr(env, "unwrapped", env))


def _tell_law(law, action) -> None:
    """Tell a base law the action actually sent (``law.applied``, optional): a law whose state
    estimate predicts with its own command (the Kalman filter of the sensors track) follows the
    damping the residual really applied."""
    applied = getattr(law, "applied", None)
    if callable(applied):
        applied(action)


def with_base_action_space(obs_space, action_space) -> gym.spaces.Box:
    """The observation space of a residual that shows its base law's action: the observation, then
    the base action (environment action units, [-1, 1] per link), float32."""
    lo = np.concatenate([np.asarray(obs_space.low, np.float32).ravel(), np.asarray(action_space.low, np.float32).ravel()])
    hi = np.concatenate([np.asarray(obs_space.high, np.float32).ravel(), np.asarray(action_space.high, np.float32).ravel()])
    return gym.spaces.Box(lo, hi, dtype=np.float32)


def _reset_law(law) -> None:
    reset = getattr(law, "reset", None)
    if callable(reset):
        reset()


# ---------------------------------------------------------------- the map object
ACTION_KINDS = ("affine", "log_ratio", "residual")


class ActionMap:
    """Agent output ``u`` in [-1, 1] -> environment action, one object for training (the wrappers
    below hold one) and for evaluating a trained policy (``agents.learning.policies``).

    ``kind``: ``"affine"`` (u is the environment's action, clipped), ``"log_ratio"``
    (:func:`log_ratio_action`) or ``"residual"`` (:func:`residual_action` over ``base``, a law
    ``obs -> env action`` already resolved, e.g. by :func:`resolve_base`; authority ``span``);
    ``ct_range``: the environment's damping-ratio range.  For a residual, :meth:`observe` computes
    the base action once per observation (when it arrives); :meth:`action` maps ``u`` over it and
    tells the law the action really sent (``law.applied``, optional), any number of times."""

    def __init__(self, kind: str, ct_range, base=None, span: float = RESIDUAL_SPAN):
        if kind not in ACTION_KINDS:
            raise ValueError(f"unknown action map {kind!r}; choose from {', '.join(ACTION_KINDS)}")
        if (kind == "residual") != (base is not None) or (base is not None and not callable(base)):
            raise TypeError("a residual map needs a callable base law, the other maps none")
        self.kind = kind
        self.ct_range = tuple(float(v) for v in ct_range)
        self.span = _check_span(span)
        self.base = base
        self.base_action = None  # the law's action(s) on the latest observation(s)

    def reset(self) -> None:
        """The base law's ``reset()`` (laws with memory) at an episode start."""
        if self.base is not None:
            _reset_law(self.base)

    def observe(self, obs):
        """The base law's action on this observation (kept for :meth:`action`); None without a law."""
        if self.base is None:
            return None
        self.base_action = np.asarray(self.base(obs), np.float32)
        return self.base_action

    def action(self, u):
        """The environment action of agent output ``u`` (float32, clipped to [-1, 1])."""
        if self.kind == "affine":
            return np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0).astype(np.float32)
        if self.kind == "log_ratio":
            return log_ratio_action(u, self.ct_range)
        if self.base_action is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = residual_action(u, self.base_action, self.ct_range, self.span)
        _tell_law(self.base, a)  # idempotent: the law's last command is replaced, not appended
        return a


# ---------------------------------------------------------------- single environment
class _Residual:
    """What :class:`ResidualAction` and :class:`VectorResidualAction` share: the base law, the
    authority, and the base action computed once per observation (appended with ``observe_base``),
    all in one :class:`ActionMap` (``self.map``)."""

    def _setup(self, env, base, span, observe_base) -> None:
        self.ct_range = _ct_range(env)
        self.span = _check_span(span)
        self.base_spec = base if isinstance(base, str) else getattr(base, "name", repr(base))
        self.base = resolve_base(base, env)
        self.map = ActionMap("residual", self.ct_range, self.base, self.span)
        self.observe_base = bool(observe_base)

    @property
    def base_action(self):
        """The law's action(s) on the latest observation(s) (None before the first reset)."""
        return self.map.base_action

    @blas_limited
    def _observe(self, obs):
        base_action = self.map.observe(obs)
        return np.concatenate([obs, base_action], axis=-1).astype(np.float32) if self.observe_base else obs

    def _residual(self, u):
        return self.map.action(u)


class LogRatioAction(gym.ActionWrapper):
    """Agent action u in [-1, 1]: log of the damping ratio (see the module docstring)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.ct_range = _ct_range(env)
        self.map = ActionMap("log_ratio", self.ct_range)

    def action(self, action):
        return self.map.action(action)


class ResidualAction(_Residual, gym.ActionWrapper):
    """Agent action u in [-1, 1]: log-space correction of a base law's damping (module docstring).

    ``base``: a callable law ``obs -> env action`` or a string (built-in controller name or
    ``"module:factory"``); ``span`` > 0: the authority (u = +-1 scales the base damping by
    ``ct_range[1] ** +-span``); ``observe_base``: append the base action to the observation."""

    def __init__(self, env: gym.Env, base="clipped_lqr", span: float = RESIDUAL_SPAN, observe_base: bool = False):
        super().__init__(env)
        self._setup(env, base, span, observe_base)
        if self.observe_base:
            self.observation_space = with_base_action_space(env.observation_space, env.action_space)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        _reset_law(self.base)
        return self._observe(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return self._observe(obs), reward, terminated, truncated, info

    def action(self, action):
        return self._residual(action)


# ---------------------------------------------------------------- native vector environment
class VectorLogRatioAction(VectorActionWrapper):
    """:class:`LogRatioAction` for a vector env (every row of the batch)."""

    def __init__(self, env):
        super().__init__(env)
        self.ct_range = _ct_range(env)
        self.map = ActionMap("log_ratio", self.ct_range)

    def actions(self, actions):
        return self.map.action(actions)


class VectorResidualAction(_Residual, VectorActionWrapper):
    """:class:`ResidualAction` for a vector env: the base law acts on the batch of observations;
    any reset (explicit, or a vehicle's autoreset) resets the law (module docstring)."""

    def __init__(self, env, base="clipped_lqr", span: float = RESIDUAL_SPAN, observe_base: bool = False):
        super().__init__(env)
        self._setup(env, base, span, observe_base)
        if self.observe_base:
            self.single_observation_space = with_base_action_space(env.single_observation_space,
                                                                   env.single_action_space)
            self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, env.num_envs)
        self._ended = np.zeros(env.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        _reset_law(self.base)
        self._ended[:] = False
        return self._observe(obs), info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(self.actions(actions))
        if self._ended.any():  # next-step autoreset: those vehicles started new episodes in this step
            _reset_law(self.base)
        self._ended = np.asarray(terminated, bool) | np.asarray(truncated, bool)
        return self._observe(obs), reward, terminated, truncated, info

    def actions(self, actions):
        return self._residual(actions)


LogRatioAction.vector_wrapper = VectorLogRatioAction
ResidualAction.vector_wrapper = VectorResidualAction
ACTION_WRAPPERS = {"log_ratio": LogRatioAction, "residual": ResidualAction}


def vector_mirror(wrapper_class):
    """The vector-env class of a single-env wrapper of this module (a vector wrapper: itself)."""
    if isinstance(wrapper_class, type) and issubclass(wrapper_class, gym.vector.VectorWrapper):
        return wrapper_class
    mirror = getattr(wrapper_class, "vector_wrapper", None)
    if mirror is None:
        raise TypeError(f"{getattr(wrapper_class, '__name__', wrapper_class)!r} has no vector-env mirror "
                        f"(torsioride_env.wrappers: {', '.join(c.__name__ for c in ACTION_WRAPPERS.values())})")
    return mirror
