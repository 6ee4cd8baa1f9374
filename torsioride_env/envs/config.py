"""RideConfig: the one list of the environment's arguments, their defaults and their ranges.

Units: SI (s; km/h for ``speed_kmh``, as users state it; ``ct_range`` in multiples of each link's
nominal damping; m/s^2 for ``a_ref``).  Used by the single and the vector environment alike; the
Arguments table of :class:`torsioride_env.envs.TorsioRideEnv` documents every field."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .. import terrain
from ..checks import short
from ..params import LOADS

AXLES = ("front", "rear", "both")
OBS_MODES = ("sensors", "state")
#: most internal steps per control period (control_period / dt): the fused step's matrices grow
#: as its square and their build as its cube (64: 34 s and 600 MB; 20: ~3 s)
N_SUB_MAX = 20
#: most preview points (``preview_points``)
PREVIEW_POINTS_MAX = 64


def _num(name, value, lo=None, hi=None, lo_open=False, allowed=""):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):  # not True, "5", 1j
        raise ValueError(f"{name} must be a real number{allowed}, got {short(value)} ({type(value).__name__})")
    v = float(value)
    ok = math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        lo_s = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
        hi_s = "" if hi is None else f"<= {hi}"
        raise ValueError(f"{name} must be finite {lo_s} {hi_s}{allowed}, got {short(value)}".replace("  ", " "))
    return v


#: default (Ct_min, Ct_max) as multiples of the nominal damping of each link
DEFAULT_CT_RANGE = (0.1, 10.0)


@dataclass(frozen=True)
class RideConfig:
    """Validated configuration (see the Arguments table of :class:`TorsioRideEnv`)."""

    axle: str = "both"
    load: str = "unloaded"
    speed_kmh: float = 5.0
    roughness: float | terrain.TerrainSpec = 1.0
    control_period: float = 0.01
    dt: float = 0.005
    episode_s: float | None = 30.0
    preroll_s: float = 5.0
    ct_range: tuple[float, float] = DEFAULT_CT_RANGE
    actuator_lag: float = 0.015
    obs_mode: str = "sensors"
    a_ref: float = 1.0
    w_rot: float = 0.0
    w_travel: float = 0.0
    w_rate: float = 0.0
    end_stops: bool = True
    stop_clearance: float | None = None
    params_seed: int | None = None
    params_spread: float = 0.15
    sensor_noise: float = 1.0
    sensor_bias: float = 1.0
    sensor_delay: int = 1
    preview: bool = False
    preview_points: int = 8

    def __post_init__(self):
        if self.axle not in AXLES:
            raise ValueError(f"axle must be one of {AXLES}, got {short(self.axle)}")
        if self.load not in LOADS:
            raise ValueError(f"load must be one of {tuple(LOADS)}, got {short(self.load)}")
        if self.obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {short(self.obs_mode)}")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("speed_kmh", _num("speed_kmh", self.speed_kmh, terrain.SPEED_MIN_KMH, terrain.SPEED_MAX_KMH,
                               allowed=f" in [{terrain.SPEED_MIN_KMH}, {terrain.SPEED_MAX_KMH}] km/h"))
        if not isinstance(self.roughness, terrain.TerrainSpec):
            set_("roughness", _num("roughness", self.roughness, 0.0, 100.0, lo_open=True,
                                   allowed=" (multiplier of the identified terrain PSD level alpha, in (0, 100])"
                                           " or a torsioride_env.terrain.TerrainSpec"))
        set_("control_period", _num("control_period", self.control_period, 0.001, 0.1,
                                    allowed=" in [0.001, 0.1] s"))
        set_("dt", _num("dt", self.dt, 0.0, 0.02, lo_open=True, allowed=" in (0, 0.02] s"))
        ratio = self.control_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or not 1 <= round(ratio) <= N_SUB_MAX:
            raise ValueError(f"control_period ({self.control_period}) must be an integer multiple of dt "
                             f"({self.dt}) between 1 and {N_SUB_MAX} times dt")
        if self.episode_s is not None:
            set_("episode_s", _num("episode_s", self.episode_s, self.control_period, None,
                                   allowed=" (>= control_period, s) or None (unbounded)"))
            steps = self.episode_s / self.control_period
            if abs(steps - round(steps)) > 1e-9 * steps:
                raise ValueError(f"episode_s ({self.episode_s}) must be an integer multiple of control_period "
                                 f"({self.control_period})")
        set_("preroll_s", _num("preroll_s", self.preroll_s, 0.0, 600.0, allowed=" in [0, 600] s"))
        pr = self.preroll_s / self.control_period
        if abs(pr - round(pr)) > 1e-9 * max(pr, 1):
            raise ValueError("preroll_s must be an integer multiple of control_period")
        try:
            lo, hi = (float(v) for v in self.ct_range)
        except (TypeError, ValueError):
            raise ValueError(f"ct_range must be a pair (lo, hi) of multiples of the nominal Ct with "
                             f"0 < lo <= 1 <= hi <= 100, got {self.ct_range!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= 1.0 <= hi <= 100.0 and lo < hi):
            raise ValueError(f"ct_range must be a pair (lo, hi) of multiples of the nominal Ct with "
                             f"0 < lo <= 1 <= hi <= 100 and lo < hi, got {self.ct_range!r}")
        set_("ct_range", (lo, hi))
        set_("actuator_lag", _num("actuator_lag", self.actuator_lag, 0.0, 1.0, allowed=" in [0, 1] s"))
        set_("a_ref", _num("a_ref", self.a_ref, 0.0, None, lo_open=True, allowed=" (> 0, m/s^2)"))
        for k in ("w_rot", "w_travel", "w_rate"):
            set_(k, _num(k, getattr(self, k), 0.0, None, allowed=" (>= 0)"))
        # end stops of the torsion bars (envs/stops.py): on/off, and a clearance (rad) for every bar
        if not isinstance(self.end_stops, (bool, np.bool_)):
            raise ValueError(f"end_stops must be True or False, got {self.end_stops!r}")
        set_("end_stops", bool(self.end_stops))
        if self.stop_clearance is not None:
            set_("stop_clearance", _num("stop_clearance", self.stop_clearance, 0.0, 10.0, lo_open=True,
                                        allowed=" (rad, in (0, 10]) or None (the values of data/end_stops.toml)"))
            if not self.end_stops:
                raise ValueError("stop_clearance is the clearance of the end stops: it needs end_stops=True")
        if self.params_seed is not None:  # model-uncertainty cells: params.perturbed_params
            if isinstance(self.params_seed, bool) or int(self.params_seed) != self.params_seed or self.params_seed < 0:
                raise ValueError(f"params_seed must be a non-negative integer or None, got {self.params_seed!r}")
            set_("params_seed", int(self.params_seed))
        set_("params_spread", _num("params_spread", self.params_spread, 0.0, 0.99, allowed=" (fraction in [0, 0.99])"))
        for k in ("sensor_noise", "sensor_bias"):  # multipliers of envs.sensing.SENSOR_SPECS
            set_(k, _num(k, getattr(self, k), 0.0, 100.0, allowed=" (multiple of the datasheet rms, in [0, 100])"))
        dl = self.sensor_delay
        if isinstance(dl, bool) or not isinstance(dl, (int, float)) or dl != int(dl) or not 0 <= dl <= 10:
            raise ValueError(f"sensor_delay must be an integer number of control steps in [0, 10], got {dl!r}")
        set_("sensor_delay", int(dl))
        # preview of the rear axle's terrain (envs.sensing.PreviewLine): the front-axle sensors' history
        if not isinstance(self.preview, (bool, np.bool_)):
            raise ValueError(f"preview must be True or False, got {self.preview!r}")
        set_("preview", bool(self.preview))
        k = self.preview_points
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= PREVIEW_POINTS_MAX:
            raise ValueError(f"preview_points must be an integer in [1, {PREVIEW_POINTS_MAX}], got {k!r}")
        set_("preview_points", int(k))
        if self.preview and (self.axle != "both" or self.obs_mode != "sensors"):
            raise ValueError("preview=True adds the front-axle sensors' history to the observation: it needs "
                             f"axle='both' and obs_mode='sensors', got axle={self.axle!r}, obs_mode={self.obs_mode!r}")

    @property
    def lag_weights(self) -> tuple[float, float]:
        """(lag_mean, lag_end) of the first-order actuator over one control period: with
        ``e = exp(-control_period / actuator_lag)`` the applied damping ``c(t)`` relaxes from its
        previous value ``c0`` to the command ``c``; its mean over the period is
        ``(c0 - c) lag_mean + c``, its end value ``(c0 - c) lag_end + c``; (0, 0) without lag."""
        lag, Tc = self.actuator_lag, self.control_period
        if lag <= 0:
            return 0.0, 0.0
        end = math.exp(-Tc / lag)
        return (lag / Tc) * (1 - end), end

    @property
    def steps_per_control(self) -> int:
        return int(round(self.control_period / self.dt))

    @property
    def episode_steps(self) -> int | None:
        """Control steps of an episode (None: unbounded)."""
        return None if self.episode_s is None else int(round(self.episode_s / self.control_period))

    @property
    def preroll_steps(self) -> int:
        return int(round(self.preroll_s / self.control_period))

    def describe(self) -> str:
        return ", ".join(f"{k}={getattr(self, k)!r}" for k in self.__dataclass_fields__)
