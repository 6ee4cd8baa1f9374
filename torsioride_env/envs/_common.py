"""Pieces shared by the single and the vector environment (spaces, info assembly, core cache)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from gymnasium import spaces

from ..model import SEAT_OUTPUTS
from . import core as _core
from ._kernel import resolve_kernel
from .core import OBS_CLIP, RideConfig, RideCore

CONFIG_KEYS = tuple(RideConfig.__dataclass_fields__)


def get_core(cfg: RideConfig, kernel: bool | None = None) -> RideCore:
    """The shared core of a configuration; ``kernel``: see :mod:`._kernel` (None: the
    TORSIORIDE_KERNEL environment variable, read at every call)."""
    return _cached_core(cfg, resolve_kernel(kernel, _core.HAVE_KERNEL))


@lru_cache(maxsize=16)
def _cached_core(cfg: RideConfig, kernel: bool) -> RideCore:
    """Shared matrices are immutable: build them once per configuration and implementation."""
    return RideCore(cfg, kernel=kernel)


def make_spaces(core: RideCore):
    act = spaces.Box(-1.0, 1.0, (core.nl,), np.float32)
    hi = np.full(core.n_obs, OBS_CLIP, dtype=np.float32)
    hi[core.n_meas:] = 1.0
    obs = spaces.Box(-hi, hi, dtype=np.float32)
    return act, obs


def info_arrays(core: RideCore, terms: dict | None, met: dict) -> dict:
    """Info as arrays over rows (the vector env's layout without masks)."""
    R = met["a_v"].shape[0]
    rms = met["rms"]
    info = {}
    for k in ("reward_comfort", "reward_rot", "reward_travel", "reward_rate"):
        info[k] = np.zeros(R) if terms is None else terms[k]
    info["rms_weighted"] = {a: rms[:, i] for i, a in enumerate(SEAT_OUTPUTS)}
    info["rms_unweighted"] = {a: rms[:, 5 + i] for i, a in enumerate(SEAT_OUTPUTS)}
    for k in ("a_v", "A8", "damper_power", "mean_damper_power", "travel_rms", "lift_off", "episode_time",
              "bar_rot", "ct_applied", "seat_acc"):
        info[k] = met[k]
    return info


def info_row(info: dict, i: int) -> dict:
    """Row ``i`` of :func:`info_arrays` as python scalars / small arrays (single environment)."""
    out = {}
    for k, v in info.items():
        if isinstance(v, dict):
            out[k] = dict(zip(v, [float(x[i]) for x in v.values()]))
        elif v.ndim == 2:
            out[k] = v[i].copy()
        else:
            out[k] = v[i].item()
    return out


def with_masks(info: dict, mask: np.ndarray) -> dict:
    """Gymnasium's vector info layout: every key paired with a boolean mask ``_key``."""
    out = {}
    for k, v in info.items():
        out[k] = with_masks(v, mask) if isinstance(v, dict) else v
        out[f"_{k}"] = mask
    return out
