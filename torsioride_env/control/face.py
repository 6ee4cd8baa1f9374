"""The public face of a TorsioRide environment as the controllers see it (one helper, :func:`env_config`),
and the few quantities read from it: passive action, damping bounds, action size, reduced coordinates.

Units: damping in N m s/rad; actions in the environment's [-1, 1] per link."""

from __future__ import annotations

import numpy as np

from torsioride_env import model as rm


# ---------------------------------------------------------------- the environment's public face
def env_config(env):
    """The public face of a TorsioRide environment (single or native vector, wrapped or not):
    ``config``, ``model``, ``links``, ``ct_nominal``, ``ct_bounds``, ``action_to_ct``,
    ``ct_to_action``, ``passive_action``, ``obs_names``, ``obs_scale``
    (:class:`torsioride_env.envs._common.RideFace`); the controllers use nothing else."""
    u = getattr(env, "unwrapped", env)
    if hasattr(u, "envs"):  # SyncVectorEnv fallback
        u = u.envs[0].unwrapped
    return u

def passive_action(env) -> np.ndarray:
    """The passive action of one vehicle, (n_links,) (a vector env returns one row per vehicle)."""
    a = np.asarray(env_config(env).passive_action(), dtype=np.float32)
    return a.reshape(-1, a.shape[-1])[0].copy()

def ct_bounds(env) -> tuple[np.ndarray, np.ndarray]:
    """(Ct_min, Ct_max) per commanded link (N m s/rad)."""
    lo, hi = env_config(env).ct_bounds
    return np.array(lo, dtype=float), np.array(hi, dtype=float)

def env_action_dim(env) -> int:
    sp = getattr(env, "single_action_space", None) or env.action_space
    return int(sp.shape[-1])

def _needs_state(u, name: str) -> None:
    mode = u.config.obs_mode
    if mode != "state":
        raise ValueError(f"controller {name!r} needs obs_mode='state', the environment has {mode!r}")

def reduced_coords(model: rm.RideModel) -> list[str]:
    """Names of the reduced coordinates (columns of ``model.T``): the first full coordinate
    whose row of T is the unit vector of that column."""
    out = []
    for c in range(model.n):
        e = np.zeros(model.n)
        e[c] = 1.0
        k = next(k for k in range(rm.N_FULL) if np.array_equal(model.T[k], e))
        out.append(rm.COORDS[k])
    return out
