"""Pieces shared by the single and the vector environment (spaces, info assembly, core cache)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from gymnasium import spaces

from ..model import SEAT_OUTPUTS
from . import core as _core
from ._kernel import resolve_kernel
from .sensing import core_sensor_rms, preview_layout
from .core import OBS_CLIP, RideConfig, RideCore

def get_core(cfg: RideConfig, kernel: bool | None = None) -> RideCore:
    """The shared core of a configuration; ``kernel``: see :mod:`._kernel` (None: the
    TORSIORIDE_KERNEL environment variable, read at every call)."""
    return _cached_core(cfg, resolve_kernel(kernel, _core.HAVE_KERNEL))


@lru_cache(maxsize=16)
def _cached_core(cfg: RideConfig, kernel: bool) -> RideCore:
    """Shared matrices are immutable: build them once per configuration and implementation."""
    return RideCore(cfg, kernel=kernel)


def row_seeds(seed, n: int) -> list:
    """Per-vehicle seeds of a vector env's ``reset(seed=...)``: None for all, an int s -> s + i
    (``SyncVectorEnv`` semantics), or a list of ``n`` seeds."""
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed list must have num_envs={n} entries, got {len(seeds)}")
    return seeds


class RideFace:
    """The public face of a TorsioRide environment (the single env and the native vector env):
    the names controllers, agents, evaluation and rendering use, and nothing else.  Damping in
    N m s/rad per suspended link, in the order of ``links``; actions in [-1, 1] float32."""

    config: RideConfig  #: the validated configuration (set by the environment)

    @property
    def model(self):
        """The :class:`torsioride_env.model.RideModel` the environment simulates."""
        return self.core.model

    @property
    def links(self) -> tuple[int, ...]:
        """Suspended links commanded by the action (0-3: front left, front right, rear left, rear right)."""
        return self.core.links

    @property
    def ct_nominal(self) -> np.ndarray:
        """Nominal (passive) damping per commanded link."""
        return self.core.ct_nom.copy()

    @property
    def ct_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(Ct_min, Ct_max) per commanded link: ``ct_range`` times the nominal damping."""
        return self.core.ct_min.copy(), self.core.ct_max.copy()

    @property
    def obs_names(self) -> list[str]:
        """Name of every observation entry: the measured ones, ``damping_link{i}``, then with
        ``preview=True`` the ``preview_...`` entries (envs.sensing.PreviewLine)."""
        return list(self.core.obs_names) + preview_layout(self.core)[0]

    @property
    def obs_scale(self) -> np.ndarray:
        """SI value of 1.0 in each observation entry (NaN: the ``damping_link`` entries)."""
        return np.concatenate([self.core.obs_scale, preview_layout(self.core)[2]])

    @property
    def sensor_rms(self) -> tuple[np.ndarray, np.ndarray]:
        """(noise rms, bias rms) in SI of each measured observation entry (the first
        ``len(obs_names) - len(links)`` without preview; a preview entry has its source's): the
        ``sensors`` track's datasheet values times
        ``sensor_noise`` / ``sensor_bias`` (:mod:`torsioride_env.envs.sensing`); zeros on the
        oracle ``state`` track."""
        noise, bias = core_sensor_rms(self.core)
        return noise.copy(), bias.copy()

    def action_to_ct(self, action) -> np.ndarray:
        """Commanded damping of actions (..., n_links): the environment's own map (clipped to
        [-1, 1] first; exact at the passive action)."""
        a = np.asarray(action, dtype=np.float64)
        return self.core.action_to_ct(a.reshape(-1, self.core.nl)).reshape(a.shape)

    def ct_to_action(self, ct) -> np.ndarray:
        """The action (float32, clipped to [-1, 1]) that commands damping ``ct`` (..., n_links)."""
        lo, hi = self.core.ct_min, self.core.ct_max
        a = (2.0 * (np.asarray(ct, dtype=np.float64) - lo) / (hi - lo) - 1.0).astype(np.float32)
        return np.clip(a, -1.0, 1.0)


def make_spaces(core: RideCore):
    act = spaces.Box(-1.0, 1.0, (core.nl,), np.float32)
    hi = np.full(core.n_obs, OBS_CLIP, dtype=np.float32)
    hi[core.n_meas:] = 1.0
    n_prev = len(preview_layout(core)[0])
    if n_prev:
        hi = np.concatenate([hi, np.full(n_prev, OBS_CLIP, dtype=np.float32)])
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
    info["travel"], info["stop_hits_link"] = met["travel"], met["stop_hits_link"]
    info["seat_weighted"], info["seat_unweighted"] = met["seat_iso"][:, :5], met["seat_iso"][:, 5:]
    return info


def travel_info(st, rms, n: int) -> dict:
    """``info["travel"]`` of the first ``n`` rows, the episode so far: ``rms_rad`` (= ``travel_rms``)
    and ``peak_rad`` (largest |rotation| at the control instants) of the chassis-side bar of each
    suspended link, rad; ``stop_hits``, the end-stop contacts of all suspended bars (envs/stops.py)."""
    return {"rms_rad": rms, "peak_rad": st.trav_peak[:n].copy(), "stop_hits": st.stop_hits[:n].sum(axis=1).astype(np.int64)}


#: named columns of the metrics of RideCore.post (the compiled kernel's ``met``, _damper.c ``post``)
MET_COLUMNS = ("reward_comfort",) + tuple(f"rms_w_{a}" for a in SEAT_OUTPUTS) \
    + tuple(f"rms_u_{a}" for a in SEAT_OUTPUTS) + ("a_v", "A8", "travel_rms", "mean_damper_power", "travel_sq",
                                                    "travel_peak", "stop_hits")
MET = {k: i for i, k in enumerate(MET_COLUMNS)}


def post_info(core: RideCore, out: np.ndarray, st, si: dict, met: np.ndarray, n: int) -> dict:
    """Info arrays of the first ``n`` rows after :meth:`RideCore.post` (default reward weights:
    the optional reward terms are zero), the layout of :func:`info_arrays`."""
    z = np.zeros(n)
    w0, u0 = MET["rms_w_x"], MET["rms_u_x"]
    i0, nl, s0 = core.i_rotc[0], core.nl, core.i_iso0
    h = st.stop_hits[:n]
    iso = out[:n, s0:s0 + 10].copy()  # (out is a work array: the info keeps copies)
    return {"reward_comfort": met[:n, MET["reward_comfort"]], "reward_rot": z, "reward_travel": z.copy(),
            "reward_rate": z.copy(),
            "rms_weighted": {a: met[:n, w0 + i] for i, a in enumerate(SEAT_OUTPUTS)},
            "rms_unweighted": {a: met[:n, u0 + i] for i, a in enumerate(SEAT_OUTPUTS)},
            "a_v": met[:n, MET["a_v"]], "A8": met[:n, MET["A8"]], "damper_power": si["power"][:n],
            "mean_damper_power": met[:n, MET["mean_damper_power"]], "travel_rms": met[:n, MET["travel_rms"]],
            "lift_off": si["lift"][:n].copy(), "episode_time": st.ep[:n] * core.cfg.control_period,
            "bar_rot": out[:n, i0:i0 + nl].copy(), "ct_applied": st.c_app[:n].copy(),
            "seat_acc": out[:n].take(core.i_acc_idx, axis=1),
            "travel": {"rms_rad": met[:n, MET["travel_rms"]].copy(), "peak_rad": met[:n, MET["travel_peak"]],
                       "stop_hits": met[:n, MET["stop_hits"]].astype(np.int64)},
            "stop_hits_link": (h[:, 0::2] + h[:, 1::2]).astype(np.int64),  # (bars link-major: stops.stop_hits_link)
            "seat_weighted": iso[:, :5], "seat_unweighted": iso[:, 5:]}


def post_info_row(core: RideCore, out: np.ndarray, st, si: dict, met: np.ndarray) -> dict:
    """Row 0 of :func:`post_info` as Python scalars and small arrays, what
    ``info_row(post_info(...), 0)`` gives (the single environment's info, built faster)."""
    m = met[0].tolist()
    w0, u0 = MET["rms_w_x"], MET["rms_u_x"]
    o = out[0]
    i0, nl, s0 = core.i_rotc[0], core.nl, core.i_iso0
    hits = m[MET["stop_hits"]]
    h = st.stop_hits[0].tolist() if hits else None
    iso = o[s0:s0 + 10].copy()
    tr = m[MET["travel_rms"]]
    return {"reward_comfort": m[MET["reward_comfort"]], "reward_rot": 0.0, "reward_travel": 0.0, "reward_rate": 0.0,
            "rms_weighted": dict(zip(SEAT_OUTPUTS, m[w0:w0 + 5])), "rms_unweighted": dict(zip(SEAT_OUTPUTS, m[u0:u0 + 5])),
            "a_v": m[MET["a_v"]], "A8": m[MET["A8"]], "damper_power": float(si["power"][0]),
            "mean_damper_power": m[MET["mean_damper_power"]], "travel_rms": tr,
            "lift_off": bool(si["lift"][0]), "episode_time": int(st.ep[0]) * core.cfg.control_period,
            "bar_rot": o[i0:i0 + nl].copy(), "ct_applied": st.c_app[0].copy(), "seat_acc": o.take(core.i_acc_idx),
            "travel": {"rms_rad": tr, "peak_rad": m[MET["travel_peak"]], "stop_hits": int(hits)},
            "stop_hits_link": (np.array([h[2 * i] + h[2 * i + 1] for i in range(nl)], dtype=np.int64) if hits
                               else np.zeros(nl, dtype=np.int64)),
            "seat_weighted": iso[:5], "seat_unweighted": iso[5:]}


def info_row(info: dict, i: int) -> dict:
    """Row ``i`` of :func:`info_arrays` as python scalars / small arrays (single environment)."""
    out = {}
    for k, v in info.items():
        if isinstance(v, dict):
            out[k] = dict(zip(v, [x[i].item() for x in v.values()]))  # (float64 -> float, int64 -> int)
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
