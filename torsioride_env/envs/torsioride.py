"""``TorsioRide-v0``: semi-active torsional damping of a forestry skidder's axle suspension."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from torsioride_env.envs.render import RideRenderer

from ..checks import short
from ._blas import blas_limited
from ._common import RideFace, get_core, info_arrays, info_row, make_spaces, post_info_row
from .core import DEFAULT_CT_RANGE, RideConfig
from .objectives import ObjectiveLog, objective_info
from .sensing import preview_line, sensor_line


def check_spec_steps(spec, cfg: RideConfig, max_episode_steps=None):
    """A time limit given to gym.make (not needed: the environment truncates itself at
    ``episode_s``) must be the episode length in control steps, unless the episode is unbounded."""
    mes = max_episode_steps if max_episode_steps is not None else (None if spec is None else spec.max_episode_steps)
    if mes is not None and cfg.episode_steps is not None and int(mes) != cfg.episode_steps:
        raise ValueError(
            f"max_episode_steps={mes} does not match episode_s / control_period = {cfg.episode_s} / "
            f"{cfg.control_period} = {cfg.episode_steps}; the environment truncates itself at episode_s: "
            f"leave max_episode_steps out (or pass {cfg.episode_steps})")


def as_action(action, rows: int, n_links: int) -> np.ndarray:
    """``action`` as a float32 array of ``rows`` x ``n_links`` (vehicles x suspended links) after the
    checks of every step: real numbers (``TypeError`` for booleans, complex numbers, strings,
    objects), ``rows * n_links`` of them (``ValueError`` naming the shapes; a single env takes
    ``(n_links,)``, a vector env ``(num_envs, n_links)``), all finite (:func:`check_action`)."""
    a = np.asarray(action)
    if a.dtype.kind not in "fiu":  # b: bool, c: complex, U/S: strings, O: objects
        raise TypeError(f"the action must be real numbers in [-1, 1], got an array of dtype {a.dtype}")
    if a.size != rows * n_links:
        want = (n_links,) if rows == 1 else (rows, n_links)
        raise ValueError(f"the action must have shape {want} (one value per suspended link"
                         f"{'' if rows == 1 else ' and vehicle'}), got shape {a.shape}")
    a = a.astype(np.float32, copy=False).reshape(rows, n_links)
    check_action(a)
    return a


def check_action(a: np.ndarray) -> None:
    """Actions are finite numbers: values outside [-1, 1] are clipped, NaN and infinities are
    refused before any vehicle moves (so the environment stays usable)."""
    s = a.sum()
    if not np.isfinite(s) and not np.isfinite(a).all():  # (one reduction in the usual, finite case)
        bad = np.nonzero(~np.isfinite(a).reshape(a.shape[0], -1).all(axis=1))[0].tolist()
        what = " and ".join(w for w, has in (("NaN", np.isnan(a).any()), ("an infinity", np.isinf(a).any())) if has)
        raise ValueError(f"the action contains {what} (vehicle rows {bad}); actions must be finite numbers in [-1, 1]")


def check_options(options, allowed: tuple = ()) -> dict:
    """``reset(options=...)``: None or a mapping whose keys are among ``allowed``; else ValueError."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"reset options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(map(str, set(options) - set(allowed)))
    if unknown:
        raise ValueError(f"unknown reset option(s) {short(unknown)}; "
                         f"{'allowed: ' + ', '.join(allowed) if allowed else 'this environment takes none'}")
    return options


class TorsioRideEnv(RideFace, gym.Env):
    r"""
    ## Description
    A 3-D linear ride model of an articulated forestry skidder (sprung mass, two axles, four
    suspension links with chassis-side and axle-side torsio-elastic bars; Chai, Rakheja &
    Shangguan) drives at constant speed over a random two-track forestry terrain.  The agent
    commands the torsional damping coefficient Ct of each suspension link of the suspended
    axle(s) - a semi-active device that can only dissipate - to reduce the ISO 2631-1 weighted
    whole-body vibration at the operator seat.

    The physics is that of :mod:`torsioride_env.simulate` (exact zero-order-hold discretisation,
    ISO 2631-1 filters folded into the state, implicit damper torque, tire lift-off); all vehicles
    share one set of matrices built with Ct_min, the commanded damping above Ct_min enters
    implicitly (see :mod:`torsioride_env.envs.core`).  The physics runs at the internal step
    ``dt`` (default 5 ms), the agent acts every ``control_period`` (default 10 ms).

    The public face (``env.unwrapped``; also on :class:`TorsioRideVectorEnv`): ``config``
    (:class:`RideConfig`), ``model`` (the :class:`torsioride_env.model.RideModel`), ``links``,
    ``ct_nominal``, ``ct_bounds``, ``action_to_ct``, ``ct_to_action``, ``passive_action``,
    ``obs_names``, ``obs_scale``, ``sensor_rms``, and for the single env ``vehicle_state()``.

    ## Action Space
    ``Box(-1, 1, (n,), float32)``, one entry per suspension link of the suspended axle(s): links
    1, 2 (front left, front right) for ``axle="front"``, links 3, 4 (rear left, rear right) for
    ``"rear"``, links 1-4 for ``"both"``.  An entry maps affinely to that link's torsional damping,
    ``Ct = Ct_nom + (a - a_passive) (Ct_max - Ct_min) / 2`` (clipped to ``[Ct_min, Ct_max]``; -1 is
    Ct_min, +1 is Ct_max up to float32 rounding), applied to both torsion bars of the link.
    ``a_passive = env.unwrapped.passive_action()`` gives exactly the nominal passive Ct.  With an
    actuator lag ``T_a > 0`` the applied damping follows the command as a first-order system: over
    a control step the physics uses the exact average of the step response,
    ``c = c_cmd + (c_prev - c_cmd) T_a / T_c (1 - exp(-T_c / T_a))``, and the lag state becomes
    ``c_cmd + (c_prev - c_cmd) exp(-T_c / T_a)`` (observed as "applied damping").

    ## Observation Space
    ``Box(float32)``; ``env.unwrapped.obs_names`` names every entry and ``env.unwrapped.obs_scale``
    gives its scale (SI value = observation x scale).  Every measured entry is the SI value divided
    by its fixed scale and clipped to ``[-10, 10]`` (the bound of the space; the clip acts only in
    extreme events such as repeated lift-off); the ``damping_link{i}`` entries are the applied damping
    mapped like the action, in ``[-1, 1]`` (scale NaN: use ``env.unwrapped.ct_from_unit``).

    ``obs_mode="sensors"`` (default, the realistic track: what a skidder can carry, with sensor
    noise, a per-episode bias and a one-control-step delay, :mod:`torsioride_env.envs.sensing`):

    | entries | name | SI unit | scale | noise rms | bias rms |
    |---|---|---|---|---|---|
    | 3 | ``acc_x, acc_y, acc_z``: cab-floor (seat base) accelerometer, raw | m/s^2 | 5 | 0.02 | 0.05 |
    | 2 | ``gyro_roll_rate, gyro_pitch_rate``: chassis angular rates | rad/s | 0.5 | 0.002 | 0.005 |
    | n | ``axle_acc_link{i}``: vertical acceleration of the axle above wheel i | m/s^2 | 20 | 0.05 | 0.1 |
    | n | ``bar_rot_link{i}``: relative rotation of link i's chassis-side bar (encoder) | rad | 0.05 | 4.4e-4 | 1e-3 |
    | n | ``bar_rate_link{i}``: its rotation rate | rad/s | 0.5 | 0.003 | 0.007 |
    | n | ``damping_link{i}``: applied damping, normalised like the action (exact, undelayed) | - | - | - | - |

    ``sensor_noise`` and ``sensor_bias`` multiply the noise and bias columns (0: none),
    ``sensor_delay`` is the delay in control steps (default 1); ``env.unwrapped.sensor_rms`` gives
    the values in use.  The noise and the bias come from the vehicle's seeded Generator (after the
    terrain).

    ``obs_mode="state"`` (the *oracle* track, for research and full-state baselines; exact and
    undelayed, the sensor settings do not apply): ``q_<coord>`` (23) and ``qd_<coord>`` (23),
    the displacements and rates of all 23 full coordinates (``torsioride_env.model.COORDS``; scales
    0.05 m, 0.05 rad, 0.5 m/s, 0.5 rad/s), ``iso_w_<axis>`` and ``iso_u_<axis>`` (10), the outputs of
    the streaming ISO weighting (Wd, Wd, Wk, We, We) and band-limiting filters at the seat (scale
    5 m/s^2 or rad/s^2), then ``damping_link{i}`` (n).  The filters' internal states are not exposed.

    ## Rewards
    ``r = reward_comfort + reward_rot + reward_travel + reward_rate`` with (each term in ``info``)

    - ``reward_comfort = -((1.4 a_wx)^2 + (1.4 a_wy)^2 + a_wz^2) / a_ref^2``: instantaneous
      ISO 2631-1 weighted seat accelerations (Wd, Wd, Wk) at the control instant;
    - ``reward_rot = -w_rot (a_wroll^2 + a_wpitch^2) / a_ref^2`` (We-weighted, rad/s^2);
    - ``reward_travel = -w_travel mean_i (bar_rot_link_i / 0.05 rad)^2``;
    - ``reward_rate = -w_rate mean_i (a_i(t) - a_i(t - T_c))^2``.

    ``info`` also carries the episode so far (control instants since the episode start):
    ``rms_weighted`` and ``rms_unweighted`` (dicts x, y, z, roll, pitch; m/s^2, rad/s^2),
    ``a_v`` and ``A8`` (4 h exposure; :mod:`torsioride_env.iso2631`), ``mean_damper_power`` (W,
    torsional dampers of the suspended links), ``travel_rms`` (rad, chassis-side bars) and ``travel``
    (``rms_rad`` = ``travel_rms``, ``peak_rad`` the largest |rotation| of those bars at the control
    instants, rad, and ``stop_hits`` the end-stop contacts of all suspended bars, an int: a bar's
    stop engaged in a control step and not in the one before; per link in ``stop_hits_link``), and
    of this step ``damper_power`` (W), ``bar_rot`` (rad, per link), ``ct_applied`` (N m s/rad, per
    link), ``seat_acc`` (raw cabin-floor accelerations x, y, z, roll, pitch; m/s^2, rad/s^2),
    ``seat_weighted`` and ``seat_unweighted`` (the ISO 2631-1 weighted and band-limited signals of
    the five axes at this instant, whose mean squares over the episode are ``rms_weighted`` and
    ``rms_unweighted`` squared), ``lift_off`` (a tire left the ground) and ``episode_time`` (s).

    At the episode's end (the step that returns ``truncated=True``; any time:
    ``episode_objectives()``) ``info`` also holds the objectives besides comfort
    (:mod:`torsioride_env.metrics`, ``envs/objectives.py``): ``road_holding`` (``dlc_rms``,
    ``dlc_peak``: the dynamic load coefficient F/F0 - 1 of the worst wheel, transmitted force;
    ``lift_off_share``: share of the instants the worst wheel is off the ground), ``roll``
    (``angle_rms_rad``, ``angle_peak_rad``: sprung-mass roll angle; ``ltr_rms``, ``ltr_peak``:
    lateral load transfer ratio of the worst axle) and ``energy`` (``damper_power_mean_W``,
    ``damper_energy_J``: the controlled dampers' dissipation).

    ## Constrained task
    ``cost="tire_load" | "travel" | "roll"`` with ``cost_limit=L`` adds ``info["cost"]`` at every
    step, ``max(s - L, 0)`` (Safety-Gymnasium's convention: the amount by which the limit is
    exceeded) of the instant's |DLC| of the worst wheel (``tire_load``, 1), |bar rotation| of the
    worst link (``travel``, rad) or |LTR| of the worst axle (``roll``, 1), and
    ``info["episode_cost"]``, its sum over the episode so far.  The reward is unchanged.

    ## Starting State
    Static equilibrium on the terrain (``simulate.quasi_static_state``: the static deflection under
    the tire elevations, filter states zero) at the start of a fresh terrain record drawn from
    ``self.np_random``, then a pre-roll of ``preroll_s`` (default 5 s) at the
    passive damping, which removes the start-up transient; the episode (and its metrics) starts
    after the pre-roll.  The pre-roll integrates the passive linear model exactly (its last
    control step, and any vehicle whose tire would leave the ground, take the ordinary step).

    ## Episode End
    ``terminated`` is always False (no failure event is modelled).  The environment truncates the
    episode itself after ``episode_s / control_period`` steps (3000 = 30 s by default; no
    ``max_episode_steps`` is needed: one given to ``gym.make`` adds Gymnasium's ``TimeLimit``);
    ``episode_s=None`` means an unbounded episode.  The terrain of records longer than 40 s is
    synthesised in 40 s blocks as the episode goes (:class:`torsioride_env.terrain_stream.TerrainStream`),
    so the memory does not grow with the episode length.  A non-finite state raises
    ``FloatingPointError`` naming the configuration and the seed; a NaN action raises
    ``ValueError`` before the vehicle moves.  The environment can be copied (``copy.deepcopy``) and
    pickled at any time; the copy continues exactly like the original.

    ## Arguments
    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | ``axle`` | str | ``"both"`` | suspended axle(s): ``"front"``, ``"rear"``, ``"both"`` |
    | ``load`` | str | ``"unloaded"`` | ``"unloaded"`` or ``"loaded"`` parameter set |
    | ``speed_kmh`` | float | 5.0 | forward speed, [1, 30] km/h |
    | ``roughness`` | float or TerrainSpec | 1.0 | multiplier of the identified terrain PSD level, or a full ``TerrainSpec`` |
    | ``control_period`` | float | 0.01 | s, [0.001, 0.1], 1 to 20 times ``dt`` |
    | ``dt`` | float | 0.005 | internal physics step, s, (0, 0.02]; control_period must be 1 to 20 times dt |
    | ``episode_s`` | float or None | 30.0 | episode length, s (a multiple of ``control_period``); None: unbounded |
    | ``preroll_s`` | float | 5.0 | passive pre-roll before the episode, s |
    | ``ct_range`` | (float, float) | (0.1, 10.0) | (Ct_min, Ct_max) as multiples of the nominal Ct, lo <= 1 <= hi |
    | ``actuator_lag`` | float | 0.015 | first-order time constant of the damper, s (0 = none) |
    | ``obs_mode`` | str | ``"sensors"`` | ``"sensors"`` (realistic) or ``"state"`` (oracle) |
    | ``sensor_noise``, ``sensor_bias`` | float | 1.0 | multiples of the datasheet noise / bias rms (sensors track), [0, 100] |
    | ``sensor_delay`` | int | 1 | measurement delay of the sensors track, control steps, 0-10 |
    | ``preview`` | bool | False | append the front axle's measured history (``preview_...`` entries, envs/sensing.py): what the rear axle meets wheelbase/v later; axle ``both``, sensors track |
    | ``preview_points`` | int | 8 | preview samples per front signal, spread evenly over the last wheelbase/v, 1-64 |
    | ``a_ref`` | float | 1.0 | reference acceleration of the reward, m/s^2 |
    | ``w_rot``, ``w_travel``, ``w_rate`` | float | 0.0 | weights of the optional reward terms |
    | ``end_stops`` | bool | True | elastic end stops on the torsion bars (``data/end_stops.toml``; docs/model.md "End stops") |
    | ``stop_clearance`` | float or None | None | rad: the stops' clearance for every bar; None: the data file's (0.15 rad) |
    | ``params_seed`` | int | None | seed of a perturbed vehicle: every identified mass, inertia, stiffness and damping (not Ct) times U(1 - spread, 1 + spread) (``params.perturbed_params``); None: the identified vehicle |
    | ``params_spread`` | float | 0.15 | relative half-width of that perturbation |
    | ``render_mode`` | str | None | ``"rgb_array"``: ``render()`` returns (360, 640, 3) uint8 frames (envs/render.py) |
    | ``kernel`` | bool | None | True: compiled kernel, False: numpy path; None: ``TORSIORIDE_KERNEL`` (0/1), else the kernel if built |
    | ``cost`` | str | None | constrained task: ``"tire_load"``, ``"travel"`` or ``"roll"`` (above); None: no cost |
    | ``cost_limit`` | float | None | the cost's limit (>= 0; 1 for tire_load and roll, rad for travel) |

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, axle="both", load="unloaded", speed_kmh=5.0, roughness=1.0, control_period=0.01,
                 dt=0.005, episode_s=30.0, preroll_s=5.0, ct_range=DEFAULT_CT_RANGE, actuator_lag=0.015,
                 obs_mode="sensors", a_ref=1.0, w_rot=0.0, w_travel=0.0, w_rate=0.0, render_mode=None,
                 kernel=None, end_stops=True, stop_clearance=None, params_seed=None, params_spread=0.15,
                 sensor_noise=1.0, sensor_bias=1.0, sensor_delay=1, preview=False, preview_points=8,
                 cost=None, cost_limit=None):
        self.config = RideConfig(axle=axle, load=load, speed_kmh=speed_kmh, roughness=roughness,
                                 control_period=control_period, dt=dt, episode_s=episode_s, preroll_s=preroll_s,
                                 ct_range=tuple(ct_range) if np.ndim(ct_range) == 1 else ct_range,
                                 actuator_lag=actuator_lag, obs_mode=obs_mode, a_ref=a_ref, w_rot=w_rot,
                                 w_travel=w_travel, w_rate=w_rate, end_stops=end_stops,
                                 stop_clearance=stop_clearance, params_seed=params_seed,
                                 params_spread=params_spread,
                                 sensor_noise=sensor_noise, sensor_bias=sensor_bias, sensor_delay=sensor_delay,
                                 preview=preview, preview_points=preview_points)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=1.0 / self.config.control_period)
        self.core = get_core(self.config, kernel)
        self.action_space, self.observation_space = make_spaces(self.core)
        self._n_steps = self.config.episode_steps  # the episode length, control steps (None: unbounded)
        self._st = None
        self._last = None  # outputs of the last step (vehicle_state)
        self._a2 = np.zeros((2, self.core.nl), dtype=np.float32)  # the action of the vehicle and its dummy row
        self._renderer = None  # render.RideRenderer (rgb_array mode), made at the first reset
        self._sensors = sensor_line(self.core, 1)  # noise, bias, delay of the "sensors" track (envs.sensing)
        self._preview = preview_line(self.core, 1)  # the front-axle history (preview=True; envs.sensing)
        self._obj = ObjectiveLog(self.core, 1, cost, cost_limit)  # road holding, roll, energy, cost (envs.objectives)

    # ------------------------------------------------------------------ public helpers
    def passive_action(self) -> np.ndarray:
        """The action that applies exactly the nominal passive damping on every link."""
        return self.core.a_passive.copy()

    def ct_from_action(self, action) -> np.ndarray:
        """Commanded damping (N m s/rad per link) of an action."""
        return self.core.action_to_ct(np.asarray(action, dtype=np.float64)[None])[0]

    def vehicle_state(self) -> dict:
        """The vehicle after the last reset/step: ``q`` generalised coordinates (dict over
        ``model.COORDS``, m and rad), ``ct_applied`` applied damping per link (N m s/rad),
        ``seat_acc`` raw seat accelerations x, y, z, roll, pitch (m/s^2, rad/s^2), ``episode_time`` (s)."""
        if self._st is None:
            raise gym.error.ResetNeeded("call reset() first")
        c, st = self.core, self._st
        return {"q": c.coords(st.x[0]), "ct_applied": st.c_app[0].copy(),
                "seat_acc": np.array([self._last[i] for i in c.i_acc]),
                "episode_time": int(st.ep[0]) * self.config.control_period}

    def simulation_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """For analysis tools that replay an episode on the model (e.g. ``agents.evaluation.bound``):
        (terrain samples of the episode's record, (T, 8) at the internal step ``dt``, the
        ``simulate.terrain_inputs`` layout; the simulation state now, ``DiscreteRide`` state
        ``(ns,)``: right after ``reset`` the state at the episode start).  Copies.  Only for
        records synthesised in one piece (``preroll_s + episode_s`` up to 40 s)."""
        if self._st is None:
            raise gym.error.ResetNeeded("call reset() first")
        st = self._st
        if st.streams[0] is not None:
            raise ValueError("simulation_inputs() needs a terrain record in one piece (preroll_s + episode_s <= 40 s)")
        return np.array(st.W[0]), np.array(st.x[0])

    def road_profile(self, behind_s: float, ahead_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Terrain under the front wheels around now (for drawing): (t (n,) s relative to now,
        from -behind_s to +ahead_s at the internal step ``dt``; elevations (n, 2) of the left and
        right tracks, m).  The rear wheels follow the same tracks ``wheelbase / speed`` later.
        Clipped to the terrain block in memory (streamed records: 40 s blocks)."""
        if self._st is None:
            raise gym.error.ResetNeeded("call reset() first")
        c, st, dt = self.core, self._st, self.config.dt
        j = int(st.k[0] - (st.kend[0] - c.n_control)) * c.n_sub  # sample of now in the block
        lo, hi = max(0, j - int(round(behind_s / dt))), min(c.n_record, j + int(round(ahead_s / dt)) + 1)
        return (np.arange(lo, hi) - j) * dt, np.array(st.W[0, lo:hi, :2])

    def episode_objectives(self) -> dict:
        """Road holding, roll and energy of the episode so far (what ``info`` carries at its end;
        :mod:`torsioride_env.metrics`), with ``episode_cost`` when a cost is set."""
        if self._st is None:
            raise gym.error.ResetNeeded("call reset() first")
        return objective_info(self._obj.summary(self._st), 0)

    def ct_from_unit(self, u) -> np.ndarray:
        """Damping (N m s/rad) of ``damping_link`` observation entries."""
        c = self.core
        return c.ct_min + (np.asarray(u, dtype=np.float64) + 1.0) * 0.5 * (c.ct_max - c.ct_min)

    # ------------------------------------------------------------------ gym API
    @blas_limited
    def reset(self, *, seed=None, options=None):
        check_options(options)
        super().reset(seed=seed)
        check_spec_steps(self.spec, self.config)
        core = self.core
        if self._st is None:
            self._st = core.new_state(1)
        out = core.reset_rows(self._st, np.array([0]), [self.np_random], [seed])
        self._obj.reset([0])
        met = core.metrics(out, self._st)
        self._last = out[0].copy()
        obs = core.observe(out[:1], self._st.c_app[:1])
        self._sensors.reset([0], [self.np_random], obs)
        if self._preview is not None:
            obs = np.hstack([obs, self._preview.reset([0], obs)])
        if self.render_mode is not None:  # the seat trace starts with the episode
            if self._renderer is None:

                self._renderer = RideRenderer(self)
            self._renderer.reset()
        info = info_row(info_arrays(core, None, met), 0)
        if self._obj.cost is not None:
            info["cost"], info["episode_cost"] = 0.0, 0.0
        return obs[0], info

    def step(self, action):
        st = self._st
        if st is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        core, a = self.core, self._a2
        a1 = as_action(action, 1, core.nl)
        a[:] = a1  # the same batch path as the vector env, on the vehicle and its dummy row
        if core.post_ok:  # compiled observation, reward, metrics and peak travel
            out, si = core.advance(st, a, check=False, peak=False)
            obs, met = core.post(out, st, si)
            info = post_info_row(core, out, st, si, met)
            reward = info["reward_comfort"]
        else:
            out, si = core.advance(st, a)
            reward, terms = core.reward_and_metrics(out, st, si)
            info = info_row(info_arrays(core, terms, core.metrics(out, st, si)), 0)
            obs = core.observe(out[:1], st.c_app[:1])
            reward = float(reward[0])
        obs = obs[:1]
        self._sensors.step(None, obs)
        if self._preview is not None:
            obs = np.hstack([obs, self._preview.step([0], obs)])
        self._last = out[0].copy()
        if self._renderer is not None:
            self._renderer.record(info["episode_time"], info["seat_acc"])
        obj = self._obj
        obj.record(out, st)
        if obj.cost is not None:
            info["cost"] = float(obj.step_cost(out, st)[0])
            info["episode_cost"] = float(obj.ep_cost[0])
        n = self._n_steps
        truncated = n is not None and int(st.ep[0]) >= n
        if truncated:
            info.update(objective_info(obj.summary(self._st), 0))
        return obs[0], reward, False, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; use render_mode='rgb_array'")
            return None
        if self._renderer is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        return self._renderer.frame(self)
