"""From-scratch agents by evolution strategies: a small clipped linear policy on paired terrains.

    python train.py --algo es --axle both                 # agents/hyperparams/es/es.yml, runs/es_both_unloaded_s0
    python train.py --algo es --axle rear --seeds 0-4 --jobs 2 --out runs/es_rear
    python evaluate.py --axle both --policy runs/es_both_unloaded_s0 --controller passive,best_constant

No base law, no estimator, no model: the policy sees the ``sensors`` observation of TorsioRide-v0
(dimensionless, SI value / fixed scale, ``env.unwrapped.obs_names``) and learns from the
environment's reward alone.

The policy (:class:`LinearPolicy`)
----------------------------------
Features of the measured observation ``o_t`` (its d sensor entries; not the ``damping_link``
entries, the policy's own applied damping, constant under the passive start so without a scale):
``f_t = [o_t, y_t^1, ..., y_t^K]`` with ``y^k``
first-order low-pass filters of the observation, ``y_t = y_{t-1} + alpha_k (o_t - y_{t-1})``,
``alpha_k = 1 - exp(-T_c / tau_k)`` (``tau_k`` in s, ``T_c`` the control period), started at
``y_0 = o_0``.  Above ``1 / tau`` a low-pass of an acceleration is (up to its gain) the velocity
that skyhook-type laws need, and a low-pass of a rate the displacement: the filters give a
memoryless linear map the phase it needs under partial observation.  Normalised features
``n = (f - mu) / (s sqrt(F))`` (``mu``, ``s``: mean and std of ``f`` over a passive rollout on
training terrains, fixed when training starts; F = d (K + 1)).  Per suspended link i the policy
requests a bar torque and the damper realises what it can (the clipped-optimal structure of
Tseng & Hedrick, here with learned output-feedback gains instead of a model-based LQR):

    T_i / Ct_nom,i = 10 ** b_i r_i - kappa_i (W n)_i           (requested torque, in units of Ct_nom x rate)
    Ct_i / Ct_nom,i = clip(10 ** b_i - kappa_i (W n)_i r_i / (r_i^2 + eps_i), lo, hi)

(the constant part 10 ** b_i r_i of the request is realised exactly, the feedback part
``-kappa_i (W n)_i`` by its least-squares damping ``r_i / (r_i^2 + eps_i)``; a request the damper
cannot give, against the motion or beyond its range, is clipped to Ct_min or Ct_max)
with ``r_i`` the measured rate of link i's bar (the observation's ``bar_rate_link{i}``, rad/s / 0.5),
``kappa_i`` its rms over the passive rollout, ``eps_i = (0.1 kappa_i)^2`` (the least-squares damping
of a torque request stays bounded as the rate crosses zero) and ``(lo, hi)`` the environment's
``ct_range``.  ``b`` alone is a constant damping (10 ** b times the nominal); ``W = 0, b = 0`` is the
passive suspension: training starts there.  (A policy linear in the log damping, ``z = b + W n``,
was measured first: it never got past the best constant damping, since a damping that is linear in
the signals averages out; the product ``(W n) r`` above is what a semi-active law needs.)

Training (:func:`train`): antithetic evolution strategies with common random numbers
--------------------------------------------------------------------------------------
Salimans et al. 2017 (antithetic ES), Mania et al. 2018 (ARS): each iteration draws P directions
``delta_i ~ N(0, I)`` over theta = (W, b) (the W part scaled by ``w_scale``) and P training terrains
(seeds < 10 000); the W part of the directions and of the steps is scaled by ``w_scale`` (theta
= (W / w_scale, b) is the searched vector: W has F times more entries than b).  Vehicles 2i and 2i + 1 of one native vector env drive terrain i with
``theta + sigma delta_i`` and ``theta - sigma delta_i``: the same terrain and the same sensor noise,
so the difference of their costs holds none of the terrain-to-terrain variance (the return's std
across terrains is ~60 times the effect of an action).  The cost of an episode is
``J = log(-mean_t r_t)``, the log of the mean comfort cost (the reward's ``a_v^2``); the step is
Adam (``learning_rate``) on ``g = sum_i (J_i^- - J_i^+) delta_i / (P std(J^- - J^+))``.  Every
``eval_every`` iterations theta is evaluated on the validation terrains (20 000 + k); the best is
kept (``best_policy.json``), ``policy.json`` is the last.  Env steps count every vehicle's control
steps (the passive pre-roll is not counted).

Run folder: ``config.json`` (``algo: es``, the environment, the settings, the seed),
``policy.json`` / ``best_policy.json`` (:meth:`LinearPolicy.to_dict`), ``eval_log.csv`` (iteration,
env steps, wall s, validation A(8) change against passive %, then the validation metrics with
the SB3 runs' columns, :data:`agents.learning.ridelog.CSV_HEADERS`) and ``tb/es_N/`` (TensorBoard
events and ``progress.csv`` with the SB3 runs' ``eval/<name>`` tags, :mod:`torsioride_env.metrics`,
plus ``eval/valid_change_pct``).
"""

from __future__ import annotations

import csv
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents.evaluation.episodes import reset_with_seeds
from agents.learning.recipes import load_hyperparams
from agents.learning.ridelog import CSV_HEADERS, CSV_KEYS, episode_metrics, log_validation, ride_logger
from agents.runs.errors import AgentError
from agents.runs.files import RunFileError, atomic_write_json, read_json
from torsioride_env.control.base import Controller
from torsioride_env.control.face import env_config
from torsioride_env.envs.vector import TorsioRideVectorEnv
from torsioride_env.sb3 import TRAIN_SEED_LIMIT, VALID_SEED_BASE
from torsioride_env.wrappers import ratio_to_action

#: the settings of agents/hyperparams/es/es.yml and their defaults
DEFAULTS = {"n_timesteps": 2.0e7, "population": 32, "sigma": 0.05, "w_scale": 0.3, "learning_rate": 0.01,
            "episode_s": 10.0, "taus": [0.05, 0.3, 1.0], "eval_every": 20, "n_eval_episodes": 16,
            "norm_episodes": 16}
FORMAT = "torsioride-linear-policy-1"


@dataclass(frozen=True)
class LinearPolicy:
    """theta = (W, b) with its features' definition and normalisation (module docstring)."""

    obs_names: tuple[str, ...]  # the environment's whole observation (checked against the env)
    inputs: tuple[int, ...]  # the entries of it the features use (the measured ones)
    taus: tuple[float, ...]  # s
    control_period: float  # s
    ct_range: tuple[float, float]  # multiples of Ct_nom
    mean: np.ndarray  # (F,)
    scale: np.ndarray  # (F,) = std * sqrt(F)
    W: np.ndarray  # (links, F)
    b: np.ndarray  # (links,)
    rates: tuple[int, ...] = ()  # observation entries of the links' bar rates r_i
    rate_rms: np.ndarray = field(default_factory=lambda: np.zeros(0))  # kappa_i (observation units)
    info: dict = field(default_factory=dict)

    @property
    def n_features(self) -> int:
        return len(self.inputs) * (1 + len(self.taus))

    @property
    def alphas(self) -> np.ndarray:
        return np.array([1.0 - math.exp(-self.control_period / t) for t in self.taus])

    def theta(self) -> np.ndarray:
        return np.concatenate([self.W.ravel(), self.b])

    def with_theta(self, theta, **info) -> "LinearPolicy":
        a, F = self.W.shape
        th = np.asarray(theta, float)
        return LinearPolicy(self.obs_names, self.inputs, self.taus, self.control_period, self.ct_range, self.mean,
                            self.scale, th[:a * F].reshape(a, F).copy(), th[a * F:].copy(), self.rates, self.rate_rms,
                            {**self.info, **info})

    def action(self, f: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Environment actions (N, links) of features ``f`` (N, F) and raw observations ``obs`` (N, d_obs)."""
        return clipped_action((f - self.mean) / self.scale @ self.W.T, self.b, obs[:, list(self.rates)],
                              self.rate_rms, self.ct_range)

    def to_dict(self) -> dict:
        return {"format": FORMAT, "obs_names": list(self.obs_names), "inputs": list(self.inputs),
                "taus": list(self.taus),
                "control_period": self.control_period, "ct_range": list(self.ct_range),
                "mean": self.mean.tolist(), "scale": self.scale.tolist(), "W": self.W.tolist(), "b": self.b.tolist(),
                "rates": list(self.rates), "rate_rms": self.rate_rms.tolist(), "info": self.info}

    @classmethod
    def from_dict(cls, d: dict) -> "LinearPolicy":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise AgentError(f"not a linear policy file (format {d.get('format') if isinstance(d, dict) else None!r}, "
                             f"expected {FORMAT!r})")
        try:
            p = cls(tuple(d["obs_names"]), tuple(int(i) for i in d["inputs"]), tuple(float(t) for t in d["taus"]), float(d["control_period"]),
                    tuple(float(v) for v in d["ct_range"]), np.asarray(d["mean"], float), np.asarray(d["scale"], float),
                    np.asarray(d["W"], float), np.asarray(d["b"], float), tuple(int(i) for i in d["rates"]),
                    np.asarray(d["rate_rms"], float), dict(d.get("info", {})))
        except (KeyError, TypeError, ValueError) as e:
            raise AgentError(f"corrupt linear policy: {e}") from None
        F = p.n_features
        if not p.inputs or not all(0 <= i < len(p.obs_names) for i in p.inputs):
            raise AgentError("corrupt linear policy: its inputs are not entries of its observation")
        if p.mean.shape != (F,) or p.scale.shape != (F,) or p.W.ndim != 2 or p.W.shape[1] != F \
                or p.b.shape != (p.W.shape[0],) or not all(np.isfinite(x).all() for x in (p.mean, p.scale, p.W, p.b)) \
                or not (p.scale > 0).all() or len(p.rates) != p.W.shape[0] or p.rate_rms.shape != (p.W.shape[0],) \
                or not (p.rate_rms > 0).all() or not all(0 <= i < len(p.obs_names) for i in p.rates):
            raise AgentError("corrupt linear policy: array shapes or values do not match its features")
        return p


def features(obs: np.ndarray, filt: np.ndarray | None, alphas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(features (N, F), filter state (N, K, d)) of a batch of observations ``obs`` (N, d);
    ``filt`` None starts the filters at ``obs`` (an episode's first observation)."""
    obs = np.asarray(obs, float)
    if filt is None:
        filt = np.repeat(obs[:, None, :], len(alphas), axis=1)
    else:
        filt = filt + alphas[None, :, None] * (obs[:, None, :] - filt)
    return np.concatenate([obs, filt.reshape(obs.shape[0], -1)], axis=1), filt


def clipped_action(u, b, r, kappa, ct_range) -> np.ndarray:
    """Environment actions of the torque requests ``u = W n`` (N, links), the log damping ``b``
    (links,) or (N, links), the measured bar rates ``r`` (N, links) and their scales ``kappa``:
    ``Ct / Ct_nom = clip(10 ** b - kappa u r / (r^2 + (0.1 kappa)^2), lo, hi)`` (module docstring)."""

    lo, hi = (float(v) for v in ct_range)
    r = np.asarray(r, float)
    ratio = np.clip(10.0 ** np.asarray(b, float) - kappa * u * r / (r * r + (0.1 * kappa) ** 2), lo, hi)
    return ratio_to_action(ratio, ct_range).astype(np.float32)


def rate_entries(obs_names, links) -> tuple[int, ...]:
    """The observation entries ``bar_rate_link{i}`` of the suspended links, in link order."""
    names = list(obs_names)
    try:
        return tuple(names.index(f"bar_rate_link{i + 1}") for i in links)  # (links 0-3, names 1-4)
    except ValueError:
        raise AgentError("the linear policy needs the sensors track's bar_rate_link entries") from None


class LinearPolicyController(Controller):
    """A :class:`LinearPolicy` as a controller (batch or single observation, filters reset by ``reset``)."""

    name = "policy"
    obs_mode = "sensors"
    action_param = "linear"  # (no base law: evaluate.py builds no design environment for it)

    def __init__(self, policy: LinearPolicy, env=None, source: str = "", config: dict | None = None):
        self.policy = policy
        self.source = source
        self.config = dict(config or {})  # the run's config.json (env_kwargs: the settings it was trained with)
        self._alphas = policy.alphas
        self._inputs = np.asarray(policy.inputs)
        self._filt = None
        if env is not None:
            self.check_env(env)

    def check_env(self, env, design_env=None) -> None:

        u = env_config(env)
        names = tuple(u.obs_names)
        if names != self.policy.obs_names:
            raise AgentError(f"the linear policy was trained on the observation {list(self.policy.obs_names)[:4]}..., "
                             f"this environment gives {list(names)[:4]}... (axle / obs_mode differ)")
        if abs(u.config.control_period - self.policy.control_period) > 1e-12:
            raise AgentError(f"the linear policy acts every {self.policy.control_period} s, the environment every "
                             f"{u.config.control_period} s")

    def reset(self) -> None:
        self._filt = None

    def __call__(self, obs):
        o = np.asarray(obs, float)
        single = o.ndim == 1
        o = o[None] if single else o
        f, self._filt = features(o[:, self._inputs], self._filt, self._alphas)
        a = self.policy.action(f, o)
        return a[0] if single else a

    def describe(self) -> dict:
        return {"name": self.name, "kind": "linear policy (evolution strategies)", "source": self.source,
                **{k: v for k, v in self.policy.info.items() if k in ("iteration", "env_steps", "valid_change_pct")}}


def load_linear_policy(path: Path) -> LinearPolicy:

    try:
        return LinearPolicy.from_dict(read_json(path, "linear policy"))
    except RunFileError as e:
        raise AgentError(str(e)) from None


# ----------------------------------------------------------------------------- training
def settings(hp: dict | None) -> dict:
    """The ES settings of a recipe (``hp``: the env id's section of es.yml), checked."""
    s = dict(DEFAULTS)
    hp = dict(hp or {})
    bad = set(hp) - set(DEFAULTS) - {"env_kwargs", "policy"}
    if bad:
        raise AgentError(f"unknown ES settings {sorted(bad)}; allowed: {sorted(DEFAULTS)} and env_kwargs")
    s.update({k: v for k, v in hp.items() if k in DEFAULTS})
    try:
        s["n_timesteps"] = float(s["n_timesteps"])
        for k in ("population", "eval_every", "n_eval_episodes", "norm_episodes"):
            s[k] = int(s[k])
        for k in ("sigma", "w_scale", "learning_rate", "episode_s"):
            s[k] = float(s[k])
        s["taus"] = [float(t) for t in s["taus"]]
    except (TypeError, ValueError) as e:
        raise AgentError(f"bad ES setting: {e}") from None
    if min(s["population"], s["eval_every"], s["n_eval_episodes"], s["norm_episodes"]) < 1 or s["sigma"] <= 0 \
            or s["learning_rate"] <= 0 or s["w_scale"] < 0 or s["episode_s"] <= 0 or any(t <= 0 for t in s["taus"]):
        raise AgentError(f"ES settings out of range: {s}")
    s["env_kwargs"] = dict(hp.get("env_kwargs") or {})
    return s


def measured_inputs(obs_names) -> tuple[int, ...]:
    """The observation entries a linear policy reads: all but the applied damping (``damping_link``)."""
    return tuple(i for i, n in enumerate(obs_names) if not n.startswith("damping_link"))


def rollout_costs(venv, W, b, mean, scale, alphas, ct_range, seeds, inputs, rates=None, kappa=None,
                  record=None, finals=None) -> np.ndarray:
    """One episode per vehicle of the native vector env ``venv`` (vehicle i: terrain ``seeds[i]``,
    parameters ``W[i]`` (links, F), ``b[i]``; W None: the passive suspension); the mean comfort
    cost ``-mean_t r_t`` per vehicle (the episode's a_v^2 at the control instants).  ``record``:
    a list that receives every step's features (the normalisation rollout); ``finals``: a list
    that receives the episode-end ``info`` (the episode's metrics)."""
    inputs = np.asarray(inputs)

    raw, _ = reset_with_seeds(venv, [int(s) for s in seeds])
    obs = raw[:, inputs]
    n = len(seeds)
    total = np.zeros(n)
    steps = 0
    filt = None
    passive = venv.passive_action()
    while True:
        f, filt = features(obs, filt, alphas)
        if W is None:
            act = passive
            if record is not None:
                record.append(f)
        else:
            u = np.einsum("naf,nf->na", W, (f - mean) / scale)
            act = clipped_action(u, b, raw[:, rates], kappa, ct_range)
        raw, r, term, trunc, info = venv.step(act)
        obs = raw[:, inputs]
        total += r
        steps += 1
        if np.any(term | trunc):
            if finals is not None:
                finals.append(info)
            break
    return -total / steps


def start_policy(venv, rng: np.random.Generator, s: dict) -> LinearPolicy:
    """The passive start (W = 0, b = 0) with its feature normalisation and rate scales, from a
    passive rollout of the training vehicles on training terrains (``s``: the ES settings)."""

    cfg = venv.config
    taus = tuple(s["taus"])
    alphas = np.array([1.0 - math.exp(-cfg.control_period / t) for t in taus])
    rec: list = []
    n = venv.num_envs
    seeds0 = list(rng.integers(0, TRAIN_SEED_LIMIT, n))
    inputs = measured_inputs(venv.obs_names)
    rates = list(rate_entries(venv.obs_names, venv.links))
    rollout_costs(venv, None, None, None, None, alphas, cfg.ct_range, seeds0, inputs, record=rec)
    f = np.concatenate([r[:min(s["norm_episodes"], n)] for r in rec], axis=0)
    F = f.shape[1]
    mean, scale = f.mean(axis=0), (f.std(axis=0) + 1e-9) * math.sqrt(F)
    pos = [list(inputs).index(i) for i in rates]  # the rates among the features (the unfiltered block)
    kappa = np.sqrt(np.mean(f[:, pos] ** 2, axis=0))
    nl = venv.single_action_space.shape[0]
    return LinearPolicy(tuple(venv.obs_names), inputs, taus, cfg.control_period, tuple(cfg.ct_range), mean, scale,
                        np.zeros((nl, F)), np.zeros(nl), tuple(rates), kappa)


class _Adam:
    """Adam ascent on theta (Kingma & Ba): ``step(g, it)`` returns the step for gradient ``g``."""

    def __init__(self, n: int, lr: float, b1: float = 0.9, b2: float = 0.999):
        self.m, self.v, self.lr, self.b1, self.b2 = np.zeros(n), np.zeros(n), lr, b1, b2

    def step(self, g: np.ndarray, it: int) -> np.ndarray:
        self.m = self.b1 * self.m + (1 - self.b1) * g
        self.v = self.b2 * self.v + (1 - self.b2) * g * g
        return self.lr * (self.m / (1 - self.b1 ** it)) / (np.sqrt(self.v / (1 - self.b2 ** it)) + 1e-8)


def es_iteration(venv, pol: LinearPolicy, theta, adam: _Adam, it: int, rng: np.random.Generator, s: dict):
    """One antithetic iteration on ``venv`` (2P vehicles, pair i on one training terrain): the new theta."""

    P = venv.num_envs // 2
    nl, F = pol.W.shape
    nW = nl * F
    delta = rng.standard_normal((P, theta.size))
    delta[:, :nW] *= s["w_scale"]
    th = np.empty((2 * P, theta.size))
    th[0::2] = theta + s["sigma"] * delta
    th[1::2] = theta - s["sigma"] * delta
    seeds = np.repeat(rng.integers(0, TRAIN_SEED_LIMIT, P), 2)
    j = rollout_costs(venv, th[:, :nW].reshape(2 * P, nl, F), th[:, nW:], pol.mean, pol.scale, pol.alphas,
                      pol.ct_range, seeds, pol.inputs, list(pol.rates), pol.rate_rms)
    dif = np.log(j[1::2]) - np.log(j[0::2])  # > 0: the + direction rides better
    g = (dif[:, None] * delta).sum(axis=0) / (P * (dif.std() + 1e-12))
    step = adam.step(g, it)
    step[:nW] *= s["w_scale"]  # the W part moves in the scaled coordinates
    return theta + step


def validation_costs(vval, pol: LinearPolicy, theta, seeds, episodes: list | None = None) -> np.ndarray:
    """The mean comfort cost of theta on the validation vehicles (one terrain each); ``episodes``:
    a list that receives each vehicle's metrics (:func:`agents.learning.ridelog.episode_metrics`)."""
    nl, F = pol.W.shape
    n = vval.num_envs
    W = np.broadcast_to(theta[:nl * F].reshape(nl, F), (n, nl, F))
    b = np.broadcast_to(theta[nl * F:], (n, nl))
    finals: list = []
    j = rollout_costs(vval, W, b, pol.mean, pol.scale, pol.alphas, pol.ct_range, seeds, pol.inputs,
                      list(pol.rates), pol.rate_rms, finals=finals)
    if episodes is not None and finals:
        episodes.extend(episode_metrics(finals[0], i) for i in range(n))
    return j


def train(axle: str, load: str, seed: int, out: Path, hp: dict, timesteps: int | None = None,
          n_eval_episodes: int | None = None, overwrite: bool = False, command: str = "", hp_file: str = "",
          progress=print) -> dict:
    """Train one ES run into ``out`` (module docstring); returns its summary."""


    s = settings(hp)
    budget = int(timesteps if timesteps is not None else s["n_timesteps"])
    n_val = int(n_eval_episodes or s["n_eval_episodes"])
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise AgentError(f"run folder {out} is not empty (pass --overwrite to replace it)")
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = {"axle": axle, "load": load, "obs_mode": "sensors", **s["env_kwargs"]}
    if env_kwargs.get("obs_mode") != "sensors":
        raise AgentError("the ES recipe is for the sensors track (obs_mode: sensors)")
    train_kw = dict(env_kwargs, episode_s=s["episode_s"])
    P = s["population"]
    venv = TorsioRideVectorEnv(num_envs=2 * P, **train_kw)
    vval = TorsioRideVectorEnv(num_envs=n_val, **env_kwargs)
    ep_steps = venv.config.episode_steps
    per_iter = 2 * P * ep_steps
    iters = max(1, budget // per_iter)
    rng = np.random.default_rng(seed)
    pol = start_policy(venv, rng, s)
    nl, F = pol.W.shape
    theta = pol.theta()
    adam = _Adam(theta.size, s["learning_rate"])
    val_seeds = [VALID_SEED_BASE + k for k in range(n_val)]
    j_passive = validation_costs(vval, pol, np.zeros_like(theta), val_seeds)

    def change_pct(j):  # A(8) is proportional to a_v = sqrt(cost): paired mean over the validation terrains
        return float(100.0 * (np.mean(np.sqrt(j / j_passive)) - 1.0))

    config = {"algo": "es", "axle": axle, "load": load, "env_kwargs": env_kwargs, "train_env_kwargs": train_kw,
              "hyperparams": {k: v for k, v in s.items()}, "hyperparams_file": hp_file, "seed": int(seed),
              "timesteps": iters * per_iter, "iterations": iters, "command": command, "format": "torsioride-es-run-1",
              "seeds": {"train": "< 10000 (drawn from the run seed)", "validation": "20000 + k"}}
    atomic_write_json(out / "config.json", config)
    log_f = open(out / "eval_log.csv", "w", newline="")
    log = csv.writer(log_f)
    log.writerow(["iteration", "env_steps", "wall_s", "valid_change_pct", *CSV_HEADERS])
    tb = ride_logger(str(out / "tb"), "es", True)  # TensorBoard and progress.csv, the SB3 runs' tags
    best = (0.0, 0, theta.copy())
    t0 = time.time()
    progress(f"training ES from scratch (clipped linear policy, no base law) for {iters * per_iter} env steps into "
             f"{out}: axle {axle}, {load}, track sensors, recipe {hp_file or 'default'}; {iters} iterations x "
             f"{2 * P} vehicles x {ep_steps} steps, {F} features x {nl} links; validation on {n_val} terrains")
    try:
        for it in range(1, iters + 1):
            theta = es_iteration(venv, pol, theta, adam, it, rng, s)
            if it % s["eval_every"] == 0 or it == iters:
                eps: list = []
                ch = change_pct(validation_costs(vval, pol, theta, val_seeds, eps))
                wall = time.time() - t0
                tb.record("eval/valid_change_pct", ch)
                means = log_validation(tb, eps, it * per_iter)
                log.writerow([it, it * per_iter, round(wall, 1), round(ch, 4),
                              *(f"{means.get(k, float('nan')):.6g}" for k in CSV_KEYS)])
                log_f.flush()
                if ch < best[0]:
                    best = (ch, it, theta.copy())
                    atomic_write_json(out / "best_policy.json", pol.with_theta(
                        theta, iteration=it, env_steps=it * per_iter, valid_change_pct=ch, seed=int(seed)).to_dict())
                progress(f"  iteration {it}/{iters}, {it * per_iter} env steps, {wall:.0f} s: validation A(8) "
                         f"{ch:+.2f} % vs passive (best {best[0]:+.2f} % at {best[1]})")
    finally:
        log_f.close()
        tb.close()
    wall = time.time() - t0
    atomic_write_json(out / "policy.json", pol.with_theta(theta, iteration=iters, env_steps=iters * per_iter,
                                                          seed=int(seed)).to_dict())
    if best[1] == 0:  # never better than passive on validation: the passive start is the best policy
        atomic_write_json(out / "best_policy.json", pol.with_theta(best[2], iteration=0, env_steps=0,
                                                                   valid_change_pct=0.0, seed=int(seed)).to_dict())
    summary = {"wall_s": round(wall, 1), "env_steps": iters * per_iter, "best_iteration": best[1],
               "best_valid_change_pct": best[0]}
    config["result"] = summary
    atomic_write_json(out / "config.json", config)
    return summary


#: the shipped ES recipe (not in agents/hyperparams/ itself: rl-zoo3 has no ES and runs every file there)
ES_RECIPE = Path(__file__).resolve().parents[1] / "hyperparams" / "es" / "es.yml"


def load_recipe(path: str | None) -> tuple[dict, str]:
    """(the ES settings of the recipe file, the file name); rl-zoo3's layout, section TorsioRide-v0."""

    p = str(path or ES_RECIPE)
    return load_hyperparams("es", p), p


def main_train(opts, prog: str = "torsioride-train") -> int:
    """``train.py --algo es`` (called by agents.cli.train with its TrainOptions)."""
    if opts.resume or opts.randomize:
        raise AgentError("--algo es: no --resume / --randomize (an ES run is short: run it again)")
    hp, p = load_recipe(opts.hyperparams)
    if opts.speed_kmh is not None:
        hp = dict(hp, env_kwargs={**(hp.get("env_kwargs") or {}), "speed_kmh": opts.speed_kmh})
    summary = train(opts.axle, opts.load, opts.seed, opts.out, hp, opts.timesteps, opts.eval_episodes, opts.overwrite,
                    opts.command, p, progress=lambda m: print(m, flush=True))
    print(f"trained ES for {summary['env_steps']} env steps in {summary['wall_s']:.0f} s; best validation A(8) "
          f"{summary['best_valid_change_pct']:+.2f} % vs passive (iteration {summary['best_iteration']}); "
          f"run folder {opts.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: python train.py --algo es ...")
