"""Domain randomisation: a new operating point and a new vehicle at every reset.

::

    from torsioride_env.randomize import DomainRandomization, RandomizationRanges
    env = DomainRandomization(TorsioRideEnv(axle="both"))           # the default ranges below
    obs, info = env.reset(seed=3)    # info["randomization"]: the sampled settings of this episode

:class:`DomainRandomization` wraps a :class:`~torsioride_env.envs.TorsioRideEnv` and, at every
``reset``, replaces the vehicle it steps with a new ``TorsioRideEnv`` whose arguments are those of
the wrapped (nominal) environment with the randomised ones drawn from :class:`RandomizationRanges`:

=================  ==============================================  =================================
argument           default distribution                              unit
=================  ==============================================  =================================
``speed_kmh``      uniform on [3, 12]                               km/h
``load``           ``unloaded`` or ``loaded``, probability 1/2      -
``roughness``      log-uniform on [0.5, 2] (x and 1/x equally       multiplier of the identified PSD
                   likely)
``params_seed``    a fresh seed: every identified mass, inertia,    - (spread: fraction)
                   stiffness and damping x U(1 - 0.15, 1 + 0.15)
                   (:func:`torsioride_env.params.perturbed_params`)
``actuator_lag``   uniform on [0.005, 0.030]                         s
=================  ==============================================  =================================

The draws come from the wrapper's own ``numpy.random.Generator``, seeded by ``reset(seed=s)``
(Gymnasium's ``seeding.np_random``) and continued by later resets; the new vehicle is reset with
the same ``seed`` (its terrain and sensor noise), or with a seed drawn from that generator in
``[0, train_seed_limit)`` when none is given (training terrains stay below the benchmark's
validation and evaluation seeds, 10 000 and up).

Spaces, action mapping and reward are those of the nominal environment (the randomised arguments
change neither the observation layout nor the nominal damping Ct_nom of a link, so the action
means the same damping in every episode).  Laws built on the wrapped environment *before* the
first reset (the base law of a residual wrapper outside this one) are designed on the nominal
vehicle: :attr:`design_env` keeps it.  ``env.unwrapped`` is the vehicle of the current episode.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from torsioride_env.envs import TorsioRideEnv

from .envs._common import RideFace, row_seeds
from .envs.config import RideConfig
from .envs.torsioride import as_action, check_options
from .params import LOADS

#: training terrains are drawn below this seed (the validation and evaluation terrains are 10 000 + k, 20 000 + k)
TRAIN_SEED_LIMIT = 10_000


@dataclass(frozen=True)
class RandomizationRanges:
    """The distributions of the randomised arguments (docstring table of the module).

    ``speed_kmh`` and ``actuator_lag`` (s): uniform on (lo, hi); ``roughness``: log-uniform on
    (lo, hi); ``loads``: uniform choice; ``params_spread``: the half-width of the parameter
    perturbation (0: the identified vehicle in every episode).  A pair with lo == hi fixes the value."""

    speed_kmh: tuple[float, float] = (3.0, 12.0)
    loads: tuple[str, ...] = ("unloaded", "loaded")
    roughness: tuple[float, float] = (0.5, 2.0)
    params_spread: float = 0.15
    actuator_lag: tuple[float, float] = (0.005, 0.030)

    def __post_init__(self):
        for name in ("speed_kmh", "roughness", "actuator_lag"):
            try:
                lo, hi = (float(v) for v in getattr(self, name))
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a pair (lo, hi), got {getattr(self, name)!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"{name} must be a finite pair with lo <= hi, got {getattr(self, name)!r}")
            if name == "roughness" and lo <= 0:
                raise ValueError(f"roughness multipliers must be > 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, (lo, hi))
        loads = tuple(self.loads) if not isinstance(self.loads, str) else (self.loads,)
        if not loads or any(v not in LOADS for v in loads):
            raise ValueError(f"loads must be a non-empty list of {tuple(LOADS)}, got {self.loads!r}")
        object.__setattr__(self, "loads", loads)
        s = float(self.params_spread)
        if not 0.0 <= s <= 0.99:
            raise ValueError(f"params_spread must be a fraction in [0, 0.99], got {self.params_spread!r}")
        object.__setattr__(self, "params_spread", s)

    def sample(self, rng: np.random.Generator) -> dict:
        """One episode's arguments of :class:`~torsioride_env.envs.TorsioRideEnv` (plain Python values)."""
        (v0, v1), (r0, r1), (l0, l1) = self.speed_kmh, self.roughness, self.actuator_lag
        out = {"speed_kmh": float(rng.uniform(v0, v1)),
               "load": str(self.loads[int(rng.integers(len(self.loads)))]),
               "roughness": float(math.exp(rng.uniform(math.log(r0), math.log(r1)))),
               "actuator_lag": float(rng.uniform(l0, l1))}
        seed = int(rng.integers(2**31))  # drawn even without a spread: the stream stays the same
        if self.params_spread > 0:
            out.update(params_seed=seed, params_spread=self.params_spread)
        else:
            out.update(params_seed=None)
        return out

    @classmethod
    def from_kwargs(cls, value) -> "RandomizationRanges":
        """From None (defaults), an instance or a mapping of the fields (a recipe's YAML)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if not isinstance(value, dict):
            raise ValueError(f"randomisation ranges must be a mapping of {list(cls.__dataclass_fields__)}, got {value!r}")
        bad = set(value) - set(cls.__dataclass_fields__)
        if bad:
            raise ValueError(f"unknown randomisation settings {sorted(bad)}; allowed: {list(cls.__dataclass_fields__)}")
        return cls(**value)


class DomainRandomization(gym.Wrapper):
    """A new vehicle at every reset (module docstring).  ``ranges``: :class:`RandomizationRanges`
    or a mapping of its fields; ``train_seed_limit``: the terrains drawn when ``reset`` gets no seed."""

    def __init__(self, env: gym.Env, ranges: RandomizationRanges | dict | None = None,
                 train_seed_limit: int = TRAIN_SEED_LIMIT):
        inner = env.unwrapped
        if not isinstance(getattr(inner, "config", None), RideConfig) or env is not inner:
            raise TypeError("DomainRandomization wraps a bare TorsioRideEnv (put other wrappers outside it)")
        if getattr(inner, "render_mode", None) is not None:
            raise ValueError("DomainRandomization builds new vehicles: use it without render_mode")
        super().__init__(env)
        self.ranges = RandomizationRanges.from_kwargs(ranges)
        self.train_seed_limit = int(train_seed_limit)
        self.design_env = env  # the nominal vehicle (laws designed before the first reset use it)
        self._kernel = bool(inner.core.kernel)  # the same implementation as the nominal vehicle
        self._base = asdict(inner.config)
        self._rng = None
        self.current = {}

    def reset(self, *, seed=None, options=None):
        if seed is not None or self._rng is None:
            self._rng, _ = seeding.np_random(seed)
        draw = self.ranges.sample(self._rng)
        if seed is None:
            seed = int(self._rng.integers(self.train_seed_limit))
        kw = dict(self._base, **draw)

        self.env = TorsioRideEnv(kernel=self._kernel, **kw)
        self.current = draw
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, dict(info, randomization=dict(draw, terrain_seed=seed))


class RandomizedVectorEnv(RideFace, VectorEnv):
    """``num_envs`` randomised vehicles (each a :class:`DomainRandomization` single env) as a
    Gymnasium vector env with the native vector env's conventions: next-step autoreset,
    ``reset(seed=s)`` seeds vehicle i with s + i (a list: one seed per vehicle),
    ``options={"reset_mask": mask}`` resets some vehicles, ``info`` arrays with ``_key`` masks.

    Its public face (``config``, ``model``, ``links``, ``ct_nominal``, ``obs_names``...) is that of
    the *nominal* vehicle (the keyword arguments), so the vector action wrappers of
    :mod:`torsioride_env.wrappers` build their base laws on the nominal design.  Used by
    ``train.py --randomize``; each vehicle is stepped on its own (different matrices), which
    costs little next to an off-policy agent's gradient steps."""

    metadata = {"render_modes": [], "render_fps": 100, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, ranges: RandomizationRanges | dict | None = None, kernel=None,
                 train_seed_limit: int = TRAIN_SEED_LIMIT, **kwargs):

        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.envs = [DomainRandomization(TorsioRideEnv(kernel=kernel, **kwargs), ranges, train_seed_limit)
                     for _ in range(self.num_envs)]
        nominal = self.envs[0].design_env
        self.config, self.core = nominal.config, nominal.core  # the face: the nominal vehicle
        self.ranges = self.envs[0].ranges
        self.max_episode_steps = self.config.episode_steps
        self.render_mode = None
        self.metadata = dict(self.metadata, render_fps=1.0 / self.config.control_period)
        self.single_observation_space = nominal.observation_space
        self.single_action_space = nominal.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._obs = None
        self._started = False

    def passive_action(self) -> np.ndarray:
        return np.tile(self.core.a_passive, (self.num_envs, 1))

    def _infos(self, items) -> dict:
        infos = {}
        for i, info in items:
            infos = self._add_info(infos, info, i)
        return infos

    def reset(self, *, seed=None, options=None):
        N = self.num_envs
        seeds = row_seeds(seed, N)
        mask = check_options(options, ("reset_mask",)).get("reset_mask")
        rows = range(N) if mask is None else np.nonzero(np.asarray(mask, dtype=bool))[0]
        if mask is not None and (np.asarray(mask).shape != (N,) or not len(rows)):
            raise ValueError("options['reset_mask'] must be a bool array of shape (num_envs,) with a True")
        if self._obs is None:
            self._obs = np.zeros((N,) + self.single_observation_space.shape, self.single_observation_space.dtype)
        items = []
        for i in rows:
            self._obs[i], info = self.envs[i].reset(seed=seeds[i])
            self._autoreset[i] = False
            items.append((i, info))
        self._started = True
        return self._obs.copy(), self._infos(items)

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        N = self.num_envs
        actions = as_action(actions, N, int(np.prod(self.single_action_space.shape)))
        reward = np.zeros(N)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.zeros(N, dtype=bool)
        items = []
        for i, env in enumerate(self.envs):
            if self._autoreset[i]:
                self._obs[i], info = env.reset()
            else:
                self._obs[i], reward[i], terminated[i], truncated[i], info = env.step(actions[i])
            items.append((i, info))
        self._autoreset = terminated | truncated
        return self._obs.copy(), reward, terminated, truncated, self._infos(items)
