"""Which model a model-based controller is designed on: the nominal one, not the truth.

A controller that uses the vehicle model (``clipped_lqr``'s LQR gain, ``mixed``'s cross-over
frequency, ``best_constant``'s frequency-domain search, the observers and MPC of the sensors track,
the base law of a residual agent) is built from a *design environment*: the evaluation
environment's settings with the plant/operating keys :data:`DESIGN_KEYS` (load, speed, roughness,
actuator lag, parameter perturbation) replaced by their **nominal** values.  It is then run in the
evaluation environment, which may be another load, speed, road, lag or a perturbed vehicle (a
grid cell): the controller never sees the true cell's parameters.  What the controller reads from
the evaluation environment is only its interface: the observation layout and the action mapping,
which must be identical (checked: :func:`check_compatible`).

Nominal values: the defaults of :class:`torsioride_env.envs.config.RideConfig` (unloaded, 5 km/h,
roughness 1, 15 ms lag, the identified vehicle), or for a trained agent the settings it was
trained with.  Overridable: ``design="matched"`` designs on the evaluation environment itself (the
old behaviour: an oracle of the plant), or a dict of :data:`DESIGN_KEYS` values
(``evaluate.py --design load=loaded``).  Units: those of the environment's arguments (km/h, s).
"""

from __future__ import annotations

import numpy as np

import torsioride_env  # noqa: F401  (registers the TorsioRide ids)
from agents.evaluation.episodes import with_time_limit
from torsioride_env.control.face import env_config
from torsioride_env.control.registry import make_controller
from torsioride_env.envs.config import RideConfig

#: environment keys that describe the plant and the operating point (the design uses nominal values)
DESIGN_KEYS = ("load", "speed_kmh", "roughness", "actuator_lag", "params_seed", "params_spread")
NOMINAL = {k: RideConfig.__dataclass_fields__[k].default for k in DESIGN_KEYS}


def parse_design(text: str | None):
    """``--design`` value: "nominal" (default), "matched" or "KEY=VALUE,..." (keys of DESIGN_KEYS)."""
    if text is None or text == "nominal":
        return "nominal"
    if text == "matched":
        return "matched"
    out = {}
    for item in text.split(","):
        k, sep, v = item.partition("=")
        k = k.strip()
        if not sep or k not in DESIGN_KEYS:
            raise ValueError(f"--design must be 'nominal', 'matched' or KEY=VALUE,... with KEY one of "
                             f"{', '.join(DESIGN_KEYS)}; got {item!r}")
        v = v.strip()
        if k == "load":
            out[k] = v
        elif k == "params_seed":
            out[k] = None if v.lower() == "none" else int(v)
        else:
            out[k] = float(v)
    return out


def design_kwargs(env_kwargs: dict, design="nominal", nominal: dict | None = None) -> dict:
    """The design environment's keyword arguments for an evaluation environment's ``env_kwargs``.

    ``nominal``: the nominal values of DESIGN_KEYS (default :data:`NOMINAL`; for a trained agent its
    training settings); ``design``: "nominal", "matched" or a dict overriding the nominal values."""
    if design == "matched":
        return dict(env_kwargs)
    nom = dict(NOMINAL)
    nom.update({k: v for k, v in (nominal or {}).items() if k in DESIGN_KEYS})
    if isinstance(design, dict):
        bad = set(design) - set(DESIGN_KEYS)
        if bad:
            raise ValueError(f"design keys must be among {DESIGN_KEYS}, got {sorted(bad)}")
        nom.update(design)
    elif design != "nominal":
        raise ValueError(f"design must be 'nominal', 'matched' or a dict, got {design!r}")
    kw = {k: v for k, v in env_kwargs.items() if k not in DESIGN_KEYS}
    kw.update(nom)
    return kw


def design_env(kwargs: dict):
    """A single TorsioRide-v0 environment to design controllers on (close it after use)."""
    import gymnasium as gym

    return gym.make("TorsioRide-v0", **with_time_limit(kwargs))


def check_compatible(design, env) -> None:
    """Raise ValueError unless ``design`` and ``env`` have the same interface (observation names and
    scales, commanded links, damping bounds, control period): a controller built on one then
    reads the other's observations and commands its dampers correctly."""

    d, e = env_config(design), env_config(env)
    checks = (("observation names", list(d.obs_names), list(e.obs_names)),
              ("observation scales", d.obs_scale, e.obs_scale),
              ("links", list(d.links), list(e.links)),
              ("damping bounds", np.asarray(d.ct_bounds), np.asarray(e.ct_bounds)),
              ("control period", d.config.control_period, e.config.control_period))
    for what, a, b in checks:
        if isinstance(a, list) or np.isscalar(a):
            same = a == b
        else:
            same = np.shape(a) == np.shape(b) and np.array_equal(a, b, equal_nan=True)
        if not same:
            raise ValueError(f"the design environment's {what} differ from the evaluation environment's: "
                             f"a controller designed on one cannot run on the other")


def make_designed(name: str, env, kwargs: dict):
    """``make_controller(name, ...)`` designed on the environment of ``kwargs`` (see
    :func:`design_kwargs`), checked to run on ``env``."""

    d = design_env(kwargs)
    try:
        check_compatible(d, env)
        return make_controller(name, d)
    finally:
        d.close()
