"""``TorsioRide-v0``: semi-active torsional damping of a forestry skidder's axle suspension."""

from __future__ import annotations

import math

import numpy as np
import gymnasium as gym

from ._blas import blas_limited
from .core import RideConfig
from ._common import get_core, info_arrays, info_row, make_spaces


def check_spec_steps(spec, cfg: RideConfig, max_episode_steps=None):
    """The registered time limit must be the episode length in control steps."""
    mes = max_episode_steps if max_episode_steps is not None else (None if spec is None else spec.max_episode_steps)
    if mes is not None and int(mes) != cfg.episode_steps:
        raise ValueError(
            f"max_episode_steps={mes} does not match episode_s / control_period = {cfg.episode_s} / "
            f"{cfg.control_period} = {cfg.episode_steps}; pass max_episode_steps={cfg.episode_steps} to "
            f"gym.make / gym.make_vec together with episode_s / control_period")


class TorsioRideEnv(gym.Env):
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
    ``dt`` (default 2 ms; the first internal step after each control instant is split into
    ``dt * (1/4, 1/4, 1/2)`` to resolve the damping jump), the agent acts every
    ``control_period`` (default 10 ms).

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

    ``obs_mode="sensors"`` (default; what a controller on the machine can measure):

    | entries | name | SI unit | scale |
    |---|---|---|---|
    | 3 | ``acc_x, acc_y, acc_z``: cabin-floor (seat) accelerometer, raw | m/s^2 | 5 |
    | 2 | ``gyro_roll_rate, gyro_pitch_rate``: chassis angular rates | rad/s | 0.5 |
    | n | ``bar_rot_link{i}``: relative rotation of link i's chassis-side bar | rad | 0.05 |
    | n | ``bar_rate_link{i}``: its rotation rate | rad/s | 0.5 |
    | n | ``damping_link{i}``: applied damping, normalised like the action | - | - |

    ``obs_mode="state"`` (research, full-state baselines): ``q_<coord>`` (23) and ``qd_<coord>`` (23),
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
    torsional dampers of the suspended links) and ``travel_rms`` (rad, chassis-side bars), and
    of this step ``damper_power`` (W), ``bar_rot`` (rad, per link), ``ct_applied`` (N m s/rad, per
    link), ``seat_acc`` (raw cabin-floor accelerations x, y, z, roll, pitch; m/s^2, rad/s^2),
    ``lift_off`` (a tire left the ground) and ``episode_time`` (s).

    ## Starting State
    Static equilibrium on the terrain (``simulate.quasi_static_state``: the static deflection under
    the tire elevations, filter states zero) at the start of a fresh terrain record drawn from
    ``self.np_random``, then a pre-roll of ``preroll_s`` (default 5 s) at the
    passive damping, which removes the start-up transient; the episode (and its metrics) starts
    after the pre-roll.  The pre-roll integrates the passive linear model exactly (its last
    control step, and any vehicle whose tire would leave the ground, take the ordinary step).

    ## Episode End
    ``terminated`` is always False (no failure event is modelled).  The episode is truncated by the
    registered ``TimeLimit`` after ``max_episode_steps = episode_s / control_period`` steps
    (3000 = 30 s by default).  If you change ``episode_s`` or ``control_period``, pass the matching
    ``max_episode_steps`` to ``gym.make``; ``reset`` raises ``ValueError`` otherwise.  A non-finite
    state raises ``FloatingPointError`` naming the configuration and the seed.

    ## Arguments
    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | ``axle`` | str | ``"both"`` | suspended axle(s): ``"front"``, ``"rear"``, ``"both"`` |
    | ``load`` | str | ``"unloaded"`` | ``"unloaded"`` or ``"loaded"`` parameter set |
    | ``speed_kmh`` | float | 5.0 | forward speed, [1, 30] km/h |
    | ``roughness`` | float or TerrainSpec | 1.0 | multiplier of the identified terrain PSD level, or a full ``TerrainSpec`` |
    | ``control_period`` | float | 0.01 | s, [0.001, 0.1], a multiple of ``dt`` |
    | ``dt`` | float | 0.005 | internal physics step, s, (0, 0.02]; control_period must be a multiple |
    | ``episode_s`` | float | 30.0 | episode length, s (a multiple of ``control_period``) |
    | ``preroll_s`` | float | 5.0 | passive pre-roll before the episode, s |
    | ``ct_range`` | (float, float) | (0.1, 10.0) | (Ct_min, Ct_max) as multiples of the nominal Ct, lo <= 1 <= hi |
    | ``actuator_lag`` | float | 0.015 | first-order time constant of the damper, s (0 = none) |
    | ``obs_mode`` | str | ``"sensors"`` | ``"sensors"`` or ``"state"`` |
    | ``a_ref`` | float | 1.0 | reference acceleration of the reward, m/s^2 |
    | ``w_rot``, ``w_travel``, ``w_rate`` | float | 0.0 | weights of the optional reward terms |
    | ``render_mode`` | str | None | ``"rgb_array"`` |
    | ``kernel`` | bool | None | True: compiled kernel, False: numpy path; None: ``TORSIORIDE_KERNEL`` (0/1), else the kernel if built |

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, axle="both", load="unloaded", speed_kmh=5.0, roughness=1.0, control_period=0.01,
                 dt=0.005, episode_s=30.0, preroll_s=5.0, ct_range=(0.1, 10.0), actuator_lag=0.015,
                 obs_mode="sensors", a_ref=1.0, w_rot=0.0, w_travel=0.0, w_rate=0.0, render_mode=None,
                 kernel=None):
        self.config = RideConfig(axle=axle, load=load, speed_kmh=speed_kmh, roughness=roughness,
                                 control_period=control_period, dt=dt, episode_s=episode_s, preroll_s=preroll_s,
                                 ct_range=tuple(ct_range) if np.ndim(ct_range) == 1 else ct_range,
                                 actuator_lag=actuator_lag, obs_mode=obs_mode, a_ref=a_ref, w_rot=w_rot,
                                 w_travel=w_travel, w_rate=w_rate)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=1.0 / self.config.control_period)
        self.core = get_core(self.config, kernel)
        self.action_space, self.observation_space = make_spaces(self.core)
        self._st = None
        self._rows2 = None
        self._last = None
        self._acc = None

    # ------------------------------------------------------------------ public helpers
    @property
    def obs_names(self) -> list[str]:
        return list(self.core.obs_names)

    @property
    def obs_scale(self) -> np.ndarray:
        return self.core.obs_scale.copy()

    def passive_action(self) -> np.ndarray:
        """The action that applies exactly the nominal passive damping on every link."""
        return self.core.a_passive.copy()

    def ct_from_action(self, action) -> np.ndarray:
        """Commanded damping (N m s/rad per link) of an action."""
        return self.core.action_to_ct(np.asarray(action, dtype=np.float64)[None])[0]

    def ct_from_unit(self, u) -> np.ndarray:
        """Damping (N m s/rad) of ``damping_link`` observation entries."""
        c = self.core
        return c.ct_min + (np.asarray(u, dtype=np.float64) + 1.0) * 0.5 * (c.ct_max - c.ct_min)

    # ------------------------------------------------------------------ gym API
    @blas_limited
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        check_spec_steps(self.spec, self.config)
        core = self.core
        if self._st is None:
            self._st = core.new_state(1)
        out = core.reset_rows(self._st, np.array([0]), [self.np_random], [seed])
        self._acc = [0.0] * 12  # episode sums: 10 squared ISO signals, travel, damper power
        met = core.metrics(out, self._st)
        self._last = out[0].tolist()
        obs = core.observe(out[:1], self._st.c_app[:1])[0]
        return obs, info_row(info_arrays(core, None, met), 0)

    def step(self, action):
        if self._st is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        core = self.core
        a = np.asarray(action, dtype=np.float32).reshape(1, core.nl)
        st = self._st
        out, si = core.advance(st, a, check=False)  # steps two rows: see core's "Exactness"
        o = out[0].tolist()
        if not math.isfinite(sum(o)):
            core._non_finite(out, st)
        self._last = o  # outputs of this step, for render()
        obs, reward, info = core.single_result(o, st, si, self._acc)
        return obs, reward, False, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; use render_mode='rgb_array'")
            return None
        from .render import render_frame

        return render_frame(self)
