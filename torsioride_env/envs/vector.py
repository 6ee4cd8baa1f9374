"""Native batched ``TorsioRide-v0``: all vehicles stepped together with shared matrices."""

from __future__ import annotations

import os

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._blas import blas_limited
from .core import RideConfig
from ._common import RideFace, get_core, info_arrays, make_spaces, post_info, row_seeds, with_masks
from .objectives import ObjectiveLog
from .sensing import preview_line, sensor_line
from .torsioride import as_action, check_options, check_spec_steps

#: memory one vehicle of the vector env needs, bytes (state, terrain blocks, filters; about 0.8 MB
#: measured with the default settings, rounded up)
VEHICLE_BYTES = 1_000_000


def machine_memory() -> int | None:
    """The machine's physical memory in bytes (the cgroup limit if lower), None if unknown."""
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            limit = fh.read().strip()
        if limit.isdigit():
            total = min(total, int(limit))
    except OSError:
        pass
    return total


def check_memory(num_envs: int, memory: int | None = None) -> None:
    """Refuse (ValueError, one line) a ``num_envs`` whose estimated memory, ``num_envs`` x
    :data:`VEHICLE_BYTES`, exceeds the machine's (``memory``: bytes, default :func:`machine_memory`)."""
    memory = machine_memory() if memory is None else memory
    need = num_envs * VEHICLE_BYTES
    if memory is not None and need > memory:
        raise ValueError(f"num_envs={num_envs} needs about {need / 2**30:.1f} GiB ({VEHICLE_BYTES / 1e6:.0f} MB per "
                         f"vehicle), more than this machine's {memory / 2**30:.1f} GiB; use fewer vehicles")


class TorsioRideVectorEnv(RideFace, VectorEnv):
    """``num_envs`` vehicles of :class:`TorsioRideEnv` in one batch (numpy).

    Same keyword arguments as :class:`TorsioRideEnv` (``kernel`` included) plus ``num_envs`` and
    ``max_episode_steps`` (default ``episode_s / control_period``; must equal it).  Next-step
    autoreset (Gymnasium 1.x): the step after a vehicle's episode ended resets it (its action is
    ignored, reward 0, terminated/truncated False, info of the reset).  ``reset(seed=s)`` seeds
    vehicle i with s + i, later autoresets continue each vehicle's generator, so vehicle i
    reproduces a single environment reset with seed s + i (``SyncVectorEnv`` semantics): the same
    terrain bit for bit, the same trajectory to rounding (bit for bit for ``num_envs=1``; a batch's
    BLAS products may round differently from two rows', docs/environment.md "Exactness").
    ``info`` holds every key of the single environment's info as an array over vehicles, with
    Gymnasium's ``_key`` masks.  The public face of :class:`TorsioRideEnv` (``config``, ``model``,
    ``links``, ``ct_nominal``, ``ct_bounds``, ``action_to_ct``, ``ct_to_action``) is here too.
    """

    metadata = {"render_modes": [], "render_fps": 100, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None, render_mode=None, kernel=None,
                 **kwargs):
        if render_mode is not None:
            raise ValueError("TorsioRideVectorEnv does not render; use TorsioRideEnv(render_mode='rgb_array')")
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if "ct_range" in kwargs and np.ndim(kwargs["ct_range"]) == 1:
            kwargs["ct_range"] = tuple(kwargs["ct_range"])
        cost, cost_limit = kwargs.pop("cost", None), kwargs.pop("cost_limit", None)
        unknown = set(kwargs) - set(RideConfig.__dataclass_fields__)
        if unknown:
            raise TypeError(f"unexpected keyword arguments {sorted(unknown)}")
        self.config = RideConfig(**kwargs)
        check_spec_steps(None, self.config, max_episode_steps)
        # the episode length in control steps (None: unbounded; a time limit may then be given)
        self.max_episode_steps = self.config.episode_steps
        if self.max_episode_steps is None and max_episode_steps is not None:
            self.max_episode_steps = int(max_episode_steps)
        self.num_envs = int(num_envs)
        check_memory(self.num_envs)
        self.render_mode = None
        self.metadata = dict(self.metadata, render_fps=1.0 / self.config.control_period)
        self.core = get_core(self.config, kernel)
        self.single_action_space, self.single_observation_space = make_spaces(self.core)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._st = self.core.new_state(self.num_envs)
        self._rngs = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._ones = np.ones(self.num_envs, dtype=bool)
        self._all_rows = np.arange(self.num_envs)
        self._started = False
        self._out_last = np.zeros((self._st.x.shape[0], self.core.O.shape[1]))
        self._sensors = sensor_line(self.core, self.num_envs)  # noise, bias, delay of the "sensors" track
        self._preview = preview_line(self.core, self.num_envs)  # the front-axle history (preview=True)
        self._obs_last = None  # the last observation returned (kept for rows a masked reset leaves alone)
        self._obj = ObjectiveLog(self.core, self.num_envs, cost, cost_limit)  # objectives and cost (envs.objectives)

    def passive_action(self) -> np.ndarray:
        return np.tile(self.core.a_passive, (self.num_envs, 1))

    # ------------------------------------------------------------------
    def _reset_rows(self, rows, seeds):
        rngs = []
        for r, s in zip(rows, seeds):
            if s is not None or self._rngs[r] is None:
                self._rngs[r], _ = seeding.np_random(s)
            rngs.append(self._rngs[r])
        return self.core.reset_rows(self._st, np.asarray(rows), rngs, list(seeds))

    @blas_limited
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        N = self.num_envs
        seeds = row_seeds(seed, N)
        mask = check_options(options, ("reset_mask",)).get("reset_mask")
        if mask is None:
            rows = np.arange(N)
        else:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (N,) or not mask.any():
                raise ValueError("options['reset_mask'] must be a bool array of shape (num_envs,) with a True")
            rows = np.nonzero(mask)[0]
        self._out_last[rows] = self._reset_rows(rows, [seeds[r] for r in rows])
        self._obj.reset(rows)
        if N == 1:
            self._out_last[1:] = self._out_last[:1]
        self._autoreset[rows] = False
        self._started = True
        self._si = None
        obs, info = self._result_obs_info(self._out_last, None)
        obs = self._sensed(obs, rows, None)
        if self._obj.cost is not None:
            info.update(cost=np.zeros(N), _cost=self._ones, episode_cost=self._obj.ep_cost.copy(),
                        _episode_cost=self._ones)
        return obs, info

    def _sensed(self, obs, reset_rows, step_rows) -> np.ndarray:
        """Sensor noise, bias and delay (envs.sensing) on the clean observation ``obs`` (in place),
        and the preview entries appended (``preview=True``): rows ``reset_rows`` start an episode,
        rows ``step_rows`` stepped; the other rows keep the observation they had.  Returns the
        observation."""
        sl, pv = self._sensors, self._preview
        n0 = obs.shape[1]
        ext = None if pv is None else np.empty((obs.shape[0], n0 + pv.n), np.float32)
        for rows, is_reset in ((reset_rows, True), (step_rows, False)):
            if rows is None or not len(rows):
                continue
            rows = np.asarray(rows)
            if len(rows) == self.num_envs:
                sub = obs
            else:
                sub = obs[rows]
            if is_reset:
                sl.reset(rows, [self._rngs[r] for r in rows], sub)
            else:
                sl.step(rows, sub)
            if sub is not obs:
                obs[rows] = sub
            if pv is not None:
                ext[rows, :n0] = sub
                ext[rows, n0:] = pv.reset(rows, sub) if is_reset else pv.step(rows, sub)
        if ext is not None:
            obs = ext
        if self._obs_last is not None:
            keep = np.ones(self.num_envs, bool)
            for rows in (reset_rows, step_rows):
                if rows is not None:
                    keep[np.asarray(rows, dtype=int)] = False
            obs[keep] = self._obs_last[keep]
        self._obs_last = obs.copy()
        return obs

    def _result_obs_info(self, out_step, terms, reset_rows=None):
        core, st = self.core, self._st
        N = self.num_envs
        out = out_step
        met = core.metrics(out, st, self._si)
        info = info_arrays(core, terms, met)
        if reset_rows is not None and terms is not None:
            for k in ("reward_comfort", "reward_rot", "reward_travel", "reward_rate"):
                info[k][reset_rows] = 0.0
        obs = core.observe(out[:N], st.c_app[:N])
        info = {k: (({a: x[:N] for a, x in v.items()}) if isinstance(v, dict) else v[:N]) for k, v in info.items()}
        return obs, with_masks(info, self._ones)

    @blas_limited
    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        core, st = self.core, self._st
        N = self.num_envs
        actions = np.ascontiguousarray(as_action(actions, N, core.nl))
        if core.post_ok and not self._autoreset.any():  # the usual step: every vehicle, compiled bookkeeping
            return self._step_all(actions)
        reset_rows = np.nonzero(self._autoreset)[0]
        step_rows = np.nonzero(~self._autoreset)[0]
        reward = np.zeros(N)
        out_full = self._out_last
        power = np.zeros(st.x.shape[0])
        lift = np.zeros(st.x.shape[0], dtype=bool)
        terms = {k: np.zeros(st.x.shape[0]) for k in ("reward_comfort", "reward_rot", "reward_travel",
                                                      "reward_rate")}
        if len(step_rows) == N:
            act = actions if N > 1 else np.vstack([actions, actions])
            out, si = core.advance(st, act)
            r, t = core.reward_and_metrics(out, st, si)
            out_full[:], power[:], lift[:] = out, si["power"], si["lift"]
            reward[:] = r[:N]
            for k in terms:
                terms[k][:] = t[k]
        elif len(step_rows):
            sub = core.gather(st, step_rows)
            act = actions[step_rows] if len(step_rows) > 1 else np.vstack([actions[step_rows]] * 2)
            out, si = core.advance(sub, act)
            r, t = core.reward_and_metrics(out, sub, si)
            core.scatter(st, sub, step_rows)
            n = len(step_rows)
            out_full[step_rows], power[step_rows], lift[step_rows] = out[:n], si["power"][:n], si["lift"][:n]
            reward[step_rows] = r[:n]
            for k in terms:
                terms[k][step_rows] = t[k][:n]
        obj = self._obj
        if len(step_rows) == N:
            obj.record(out_full, st)
        elif len(step_rows):
            obj.record_rows(out_full, st, step_rows)
        cost = obj.step_cost(out_full, st, step_rows) if obj.cost is not None else None
        if len(reset_rows):
            obj.reset(reset_rows)
            out = self._reset_rows(reset_rows, [None] * len(reset_rows))
            out_full[reset_rows] = out
            power[reset_rows] = 0.0
            lift[reset_rows] = False
        if N == 1:
            out_full[1:] = out_full[:1]
        self._si = {"power": power, "lift": lift}
        obs, info = self._result_obs_info(out_full, terms, reset_rows)
        obs = self._sensed(obs, reset_rows, step_rows)
        terminated = np.zeros(N, dtype=bool)
        truncated = self._truncated()
        truncated[reset_rows] = False
        self._autoreset = terminated | truncated
        self._objective_info(info, cost, truncated)
        return obs, reward, terminated, truncated, info

    def episode_objectives(self) -> dict:
        """Road holding, roll and energy of every vehicle's episode so far (arrays over vehicles;
        what ``info`` carries at an episode's end, :mod:`torsioride_env.metrics`), with
        ``episode_cost`` when a cost is set."""
        return self._obj.summary(self._st)

    def _objective_info(self, info: dict, cost, ended: np.ndarray) -> None:
        """Add this step's cost (all vehicles) and, for the vehicles whose episode ``ended``, the
        episode's objectives (with Gymnasium's masks) to ``info``."""
        obj = self._obj
        if cost is not None:
            info.update(cost=cost, _cost=self._ones, episode_cost=obj.ep_cost.copy(), _episode_cost=self._ones)
        if ended.any():
            for k, v in obj.summary(self._st).items():
                if k != "episode_cost":
                    info[k] = with_masks(v, ended)
                    info["_" + k] = ended

    def _step_all(self, actions):
        """Every vehicle steps (no autoreset due): the core's compiled ``post`` computes the
        observation, reward and metrics in one pass (the same arithmetic as the general path)."""
        core, st = self.core, self._st
        N = self.num_envs
        out, si = core.advance(st, actions if N > 1 else np.vstack([actions, actions]), check=False, peak=False)
        obs, met = core.post(out, st, si)
        obj = self._obj
        obj.record(out, st)
        cost = obj.step_cost(out, st) if obj.cost is not None else None
        obs = obs[:N]
        if self._preview is None:  # (every row steps: the sensors on the whole batch, in place)
            self._sensors.step(None, obs)
            self._obs_last = obs.copy()
        else:
            obs = self._sensed(obs, None, self._all_rows)
        info = post_info(core, out, st, si, met, N)
        self._si = None
        terminated = np.zeros(N, dtype=bool)
        truncated = self._truncated()
        self._autoreset = terminated | truncated
        info = with_masks(info, self._ones)
        self._objective_info(info, cost, truncated)
        return obs, info["reward_comfort"].copy(), terminated, truncated, info

    _si = None

    def _truncated(self) -> np.ndarray:
        if self.max_episode_steps is None:
            return np.zeros(self.num_envs, dtype=bool)
        return self._st.ep[:self.num_envs] >= self.max_episode_steps
