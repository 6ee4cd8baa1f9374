"""Stable-Baselines3 agents: hyperparameters (rl-baselines3-zoo style), training environments
and loaded policies wrapped as ordinary obs -> action controllers.

Run folder (written by ``train.py``)::

    config.json             exact configuration, hyperparameters, command line, versions
    model.zip               final model              vecnormalize.pkl       its VecNormalize stats
    best_model.zip          best on validation seeds best_vecnormalize.pkl  stats saved with it
    evaluations.npz         EvalCallback log (timesteps, per-episode returns / lengths)
    eval_log.csv            the same plus the validation A(8) at each evaluation
    final_eval.json         agent vs passive on the evaluation terrains (the printed table)
    tb/                     TensorBoard logs
"""

from __future__ import annotations

import ast
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import yaml

from torsioride_env.envs.config import DEFAULT_CT_RANGE

from .controllers import Controller, env_action_dim, env_config

ALGOS = ("sac", "td3", "ppo")
ENV_ID = "TorsioRide-v0"
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
PRETRAINED_DIR = Path(__file__).parent / "pretrained"


class AgentError(Exception):
    """A user-facing error (bad file, mismatching policy...): printed as one line."""


def algo_class(algo: str):
    from stable_baselines3 import PPO, TD3

    try:
        return {"sac": sac_class(), "td3": TD3, "ppo": PPO}[algo]
    except KeyError:
        raise AgentError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS)}") from None


_SAC = None


def sac_class():
    """SB3's SAC with two optional knobs on the actor's learning rate (defaults: plain SAC).

    * ``actor_lr_scale``: the actor (and entropy-coefficient) learning rate is this times the
      critic's (``learning_rate``);
    * ``actor_delay``: no actor or entropy-coefficient step during the first ``actor_delay``
      gradient steps (critic warm-up on the data of the initial policy).

    The algorithm is SAC (same losses, same updates); only the step sizes differ.  Models saved
    by plain SAC load with the defaults (1.0, 0)."""
    global _SAC
    if _SAC is None:
        from stable_baselines3 import SAC

        class SAC_(SAC):
            actor_lr_scale = 1.0
            actor_delay = 0

            def __init__(self, *args, actor_lr_scale: float = 1.0, actor_delay: int = 0, **kwargs):
                self.actor_lr_scale = float(actor_lr_scale)
                self.actor_delay = int(actor_delay)
                super().__init__(*args, **kwargs)

            def _update_learning_rate(self, optimizers):
                super()._update_learning_rate(optimizers)
                if self.actor_lr_scale == 1.0 and self.actor_delay == 0:
                    return
                scale = 0.0 if self._n_updates < self.actor_delay else self.actor_lr_scale
                actor_side = [self.actor.optimizer]
                if getattr(self, "ent_coef_optimizer", None) is not None:
                    actor_side.append(self.ent_coef_optimizer)
                for opt in optimizers:
                    if any(opt is o for o in actor_side):
                        for g in opt.param_groups:
                            g["lr"] *= scale

        _SAC = SAC_
    return _SAC


def init_actor_output(model, zero_mean: bool = False, log_std: float | None = None) -> None:
    """Initialise a SAC/TD3 actor's output layer(s) of a new model.

    ``zero_mean``: weights and bias of the mean (SAC) / action (TD3) layer set to 0, so that the
    initial deterministic output is u = 0 (for a residual agent: its base law exactly).
    ``log_std`` (SAC without gSDE): the log-std layer's weights set to 0 and its bias to this
    value, i.e. a state-independent initial exploration std exp(log_std) before the tanh (SB3
    applies ``policy_kwargs: log_std_init`` only with gSDE; without it the initial log std is
    whatever the default layer initialisation gives, around 0)."""
    import torch

    actor = model.actor
    with torch.no_grad():
        if zero_mean:
            layer = actor.mu if hasattr(actor, "mu") else actor.mu[-2]  # TD3: Sequential(..., Linear, Tanh)
            if not isinstance(layer, torch.nn.Linear):
                raise AgentError("zero_mean_init: cannot find the actor's output layer")
            layer.weight.zero_()
            layer.bias.zero_()
            if hasattr(model, "actor_target"):
                model.actor_target.load_state_dict(actor.state_dict())
        if log_std is not None:
            ls = getattr(actor, "log_std", None)
            if not isinstance(ls, torch.nn.Linear):
                raise AgentError("init_log_std needs a SAC actor without gSDE")
            ls.weight.zero_()
            ls.bias.fill_(float(log_std))


# ----------------------------------------------------------------------------- hyperparameters
def load_hyperparams(algo: str, path: str | os.PathLike | None = None, env_id: str = ENV_ID) -> dict:
    """The hyperparameters of ``env_id`` in a zoo-style YAML file (default agents/hyperparams/ALGO.yml)."""
    path = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    try:
        with open(path) as fh:
            data = yaml.safe_load(fh)
    except FileNotFoundError:
        raise AgentError(f"hyperparameter file not found: {path}") from None
    except (yaml.YAMLError, OSError) as e:
        raise AgentError(f"cannot read hyperparameter file {path}: {str(e).splitlines()[0]}") from None
    if not isinstance(data, dict) or env_id not in data or not isinstance(data[env_id], dict):
        raise AgentError(f"{path}: no entry for {env_id!r} (rl-zoo style: top-level key = env id)")
    return dict(data[env_id])


_ACTIVATIONS = {"nn.ReLU": "ReLU", "nn.Tanh": "Tanh", "nn.ELU": "ELU", "nn.GELU": "GELU", "nn.LeakyReLU": "LeakyReLU"}


def parse_kwargs_string(s) -> dict:
    """Zoo-style ``"dict(net_arch=[256, 256], activation_fn=nn.ReLU)"`` or ``"{'a': 1}"``, without eval."""
    if s is None:
        return {}
    if isinstance(s, dict):
        return dict(s)
    for k, v in _ACTIVATIONS.items():
        s = s.replace(k, repr(v))
    def conv(node):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "dict" and not node.args:
            return {kw.arg: conv(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Dict):
            return {conv(k): conv(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, (ast.List, ast.Tuple)):
            vals = [conv(v) for v in node.elts]
            return vals if isinstance(node, ast.List) else tuple(vals)
        return ast.literal_eval(node)

    try:
        out = conv(ast.parse(s.strip(), mode="eval").body)
    except (ValueError, SyntaxError) as e:
        raise AgentError(f"cannot parse hyperparameter value {s!r}: {e}") from None
    if not isinstance(out, dict):
        raise AgentError(f"hyperparameter value {s!r} must be a dict")
    if "activation_fn" in out:
        import torch.nn as nn

        out["activation_fn"] = getattr(nn, out["activation_fn"])
    return out


def split_hyperparams(hp: dict) -> tuple[dict, dict]:
    """(algorithm kwargs, run settings: n_timesteps, n_envs, normalize, env_kwargs, eval_*)."""
    hp = dict(hp)
    run = {}
    for k in ("n_timesteps", "n_envs", "normalize", "env_kwargs", "eval_freq", "n_eval_episodes",
              "eval_episode_s", "frame_stack", "action_param", "residual_span", "zero_mean_init", "init_log_std"):
        if k in hp:
            run[k] = hp.pop(k)
    if "policy_kwargs" in hp:
        hp["policy_kwargs"] = parse_kwargs_string(hp["policy_kwargs"])
    for k in ("learning_rate", "buffer_size", "learning_starts", "batch_size", "n_steps", "gradient_steps"):
        if k in hp and isinstance(hp[k], str) and not hp[k].startswith("lin_"):
            hp[k] = float(hp[k]) if k == "learning_rate" else int(float(hp[k]))
    if isinstance(hp.get("learning_rate"), str) and hp["learning_rate"].startswith("lin_"):
        lr0 = float(hp["learning_rate"][4:])
        hp["learning_rate"] = lambda f, lr0=lr0: f * lr0
    if "train_freq" in hp and isinstance(hp["train_freq"], list):
        hp["train_freq"] = tuple(hp["train_freq"])
    for k in ("action_noise",):
        hp.pop(k, None) if hp.get(k) is None else None
    run["env_kwargs"] = parse_kwargs_string(run.get("env_kwargs"))
    run["normalize"] = parse_kwargs_string(run["normalize"]) if isinstance(run.get("normalize"), str) else run.get("normalize", False)
    return hp, run


def make_action_noise(hp: dict, n_actions: int) -> dict:
    """Zoo-style ``noise_type: normal`` / ``ornstein-uhlenbeck`` with ``noise_std``."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    hp = dict(hp)
    kind = hp.pop("noise_type", None)
    std = float(hp.pop("noise_std", 0.1))
    if kind == "normal":
        hp["action_noise"] = NormalActionNoise(np.zeros(n_actions), std * np.ones(n_actions))
    elif kind == "ornstein-uhlenbeck":
        hp["action_noise"] = OrnsteinUhlenbeckActionNoise(np.zeros(n_actions), std * np.ones(n_actions))
    elif kind is not None:
        raise AgentError(f"unknown noise_type {kind!r}")
    return hp


# ----------------------------------------------------------------------------- action parametrisation
ACTION_PARAMS = ("affine", "log_ratio", "residual:<controller>")
RESIDUAL_SPAN = 0.5  #: residual agents (default): u = +-1 multiplies the base damping by ct_range[1] ** +-0.5


def _ratio_to_action(r, lo, hi):
    return np.clip(-1.0 + 2.0 * (r - lo) / (hi - lo), -1.0, 1.0).astype(np.float32)


def agent_to_env_action(u, action_param: str = "affine", ct_range=DEFAULT_CT_RANGE, base_action=None,
                        residual_span: float = RESIDUAL_SPAN):
    """The environment action of an agent output ``u`` in [-1, 1].

    * ``affine``: the environment's own action (u itself).
    * ``log_ratio``: u is the logarithm of the damping ratio Ct/Ct_nominal, scaled so that
      u = -1, 0, 1 give ct_range[0], the nominal (passive) damping and ct_range[1].  A fresh
      policy (u ~ 0) thus starts at the passive suspension.
    * ``residual:<controller>`` (residual policy learning): u scales, in log space, the damping a
      classic controller commands (``base_action``, an environment action):
      Ct = Ct_base * ct_range[1] ** (residual_span u), clipped to ct_range; u = 0 is the
      classic law itself (``residual_span``: hyperparameter key of that name, default
      RESIDUAL_SPAN = 0.5).
    An agent-side choice: the environment is unchanged."""
    u = np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0)
    if action_param == "affine":
        return u.astype(np.float32)
    lo, hi = (float(v) for v in ct_range)
    if action_param == "log_ratio":
        return _ratio_to_action(np.where(u >= 0, hi ** u, lo ** (-u)), lo, hi)
    if action_param.startswith("residual:"):
        if base_action is None:
            raise AgentError("a residual policy needs the base controller's action")
        r_base = lo + (np.asarray(base_action, np.float64) + 1.0) * 0.5 * (hi - lo)
        return _ratio_to_action(np.clip(r_base * hi ** (float(residual_span) * u), lo, hi), lo, hi)
    raise AgentError(f"unknown action_param {action_param!r}; allowed: {ACTION_PARAMS}")


class ActionMap:
    """Agent output -> environment action for one environment (binds the residual's base law)."""

    def __init__(self, action_param: str, env, ct_range=DEFAULT_CT_RANGE, residual_span: float | None = None):
        self.action_param = action_param or "affine"
        self.ct_range = tuple(ct_range)
        self.residual_span = RESIDUAL_SPAN if residual_span is None else float(residual_span)
        if not self.residual_span > 0:
            raise AgentError(f"residual_span must be > 0, got {residual_span!r}")
        self.base = None
        if self.action_param.startswith("residual:"):
            from .controllers import make_controller

            self.base = make_controller(self.action_param.split(":", 1)[1], env)
        elif self.action_param not in ("affine", "log_ratio"):
            raise AgentError(f"unknown action_param {action_param!r}; allowed: {ACTION_PARAMS}")

    def reset(self):
        if self.base is not None:
            self.base.reset()

    def __call__(self, u, raw_obs):
        base = None if self.base is None else self.base(raw_obs)
        return agent_to_env_action(u, self.action_param, self.ct_range, base, self.residual_span)


# ----------------------------------------------------------------------------- environments
def make_sb3_vec_env(env_kwargs: dict, n_envs: int, seed_mode: str, seed: int = 0, seed_base: int = 0,
                     monitor: bool = True, action_param: str = "affine", residual_span: float | None = None):
    """Native vector env -> SB3 VecEnv (:class:`agents.vec.GymVectorToSB3`) -> VecMonitor."""
    from stable_baselines3.common.vec_env import VecMonitor

    from .evaluation import make_vec_env
    from .vec import GymVectorToSB3

    venv = make_vec_env(n_envs, **env_kwargs)
    amap = None if action_param == "affine" else ActionMap(action_param, venv, env_kwargs.get("ct_range", DEFAULT_CT_RANGE),
                                                           residual_span)
    v = GymVectorToSB3(venv, seed_mode=seed_mode, seed=seed, seed_base=seed_base, action_map=amap)
    return VecMonitor(v) if monitor else v


# ----------------------------------------------------------------------------- loaded policies
def resolve_policy_path(path: str, axle: str, load: str) -> tuple[Path, Path | None, Path | None]:
    """(model.zip, vecnormalize.pkl or None, config.json or None) of ``--policy PATH|pretrained``."""
    if path == "pretrained":
        p = PRETRAINED_DIR / f"{axle}_{load}"
        if not p.exists():
            raise AgentError(f"no pretrained agent for axle={axle!r}, load={load!r} (expected {p})")
    else:
        p = Path(path)
    if p.is_dir():
        for stem in ("best_model", "model"):
            if (p / f"{stem}.zip").exists():
                zp = p / f"{stem}.zip"
                break
        else:
            raise AgentError(f"policy folder {p} has no model.zip or best_model.zip")
    else:
        zp = p if p.suffix == ".zip" or p.exists() else p.with_suffix(".zip")
        if not zp.exists():
            raise AgentError(f"policy file not found: {path}")
    vn = zp.parent / ("best_vecnormalize.pkl" if zp.stem == "best_model" else "vecnormalize.pkl")
    if not vn.exists():
        vn = zp.parent / "vecnormalize.pkl"
    cfg = zp.parent / "config.json"
    return zp, (vn if vn.exists() else None), (cfg if cfg.exists() else None)


def read_policy_config(cfg_path: Path | None) -> dict:
    if cfg_path is None:
        return {}
    try:
        return json.loads(cfg_path.read_text())
    except (OSError, ValueError) as e:
        raise AgentError(f"corrupt policy configuration {cfg_path}: {e}") from None


class PolicyController(Controller):
    """An SB3 model as an obs -> action controller (deterministic, VecNormalize stats applied)."""

    name = "policy"

    def __init__(self, model_path: Path, vecnorm_path: Path | None = None, config: dict | None = None):
        self.model_path = Path(model_path)
        self.config = config or {}
        algo = self.config.get("algo")
        if not zipfile.is_zipfile(self.model_path):
            raise AgentError(f"corrupt policy file (not an SB3 zip archive): {self.model_path}")
        import torch

        torch.set_num_threads(1)  # tiny networks: threads only add overhead on shared cores
        classes = [algo] if algo in ALGOS else list(ALGOS)
        err = None
        for a in classes:
            try:
                self.model = algo_class(a).load(str(self.model_path), device="cpu")
                self.algo = a
                break
            except Exception as e:  # noqa: BLE001 - SB3 raises many kinds for a bad archive
                err = e
        else:
            raise AgentError(f"cannot load policy {self.model_path}: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}")
        self.obs_rms = None
        if vecnorm_path is not None:
            import pickle

            try:
                with open(vecnorm_path, "rb") as fh:
                    vn = pickle.load(fh)
                self.obs_rms = vn.obs_rms if getattr(vn, "norm_obs", False) else None
                self.clip_obs = float(vn.clip_obs)
                self.epsilon = float(vn.epsilon)
            except Exception as e:  # noqa: BLE001
                raise AgentError(f"corrupt normalisation file {vecnorm_path}: {type(e).__name__}") from None
        env_cfg = self.config.get("env_kwargs", {})
        self.obs_mode = env_cfg.get("obs_mode", None)
        self.frame_stack = int(self.config.get("frame_stack", 1) or 1)
        self._stack = None
        self.action_param = self.config.get("action_param", "affine") or "affine"
        self.residual_span = self.config.get("residual_span")  # None (older runs): RESIDUAL_SPAN
        self._amap = None

    def check_env(self, env) -> None:
        """Raise AgentError if the policy's observation/action shapes do not match ``env``."""
        osp = getattr(env, "single_observation_space", None) or env.observation_space
        a_dim = env_action_dim(env)
        mo, ma = self.model.observation_space.shape, self.model.action_space.shape
        if self.frame_stack > 1:
            mo = (mo[0] // self.frame_stack,)
        u = env_config(env)
        if ma != (a_dim,) or mo != osp.shape:
            trained = self.config.get("env_kwargs", {})
            raise AgentError(
                f"policy {self.model_path} does not fit this set-up: it was trained with observation {mo} and action "
                f"{ma} (axle={trained.get('axle', '?')}, obs_mode={trained.get('obs_mode', '?')}), the environment "
                f"(axle={u.config.axle}) has observation {osp.shape} and action ({a_dim},)")
        self._amap = ActionMap(self.action_param, env, self.config.get("env_kwargs", {}).get("ct_range", DEFAULT_CT_RANGE),
                               self.residual_span)

    def describe(self):
        return {"name": "policy", "path": str(self.model_path), "algo": self.algo,
                "trained_env_kwargs": self.config.get("env_kwargs")}

    def reset(self):
        self._stack = None
        if self._amap is not None:
            self._amap.reset()

    def __call__(self, obs):
        obs = np.asarray(obs, dtype=np.float32)
        raw = obs
        if self.obs_rms is not None:
            obs = np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                          -self.clip_obs, self.clip_obs).astype(np.float32)
        if self.frame_stack > 1:  # as VecFrameStack: zeros before the first observation, newest last
            if self._stack is None or self._stack.shape[:-1] != obs.shape[:-1]:
                self._stack = np.zeros(obs.shape[:-1] + (obs.shape[-1] * self.frame_stack,), np.float32)
            d = obs.shape[-1]
            self._stack = np.concatenate([self._stack[..., d:], obs], axis=-1)
            obs = self._stack
        act, _ = self.model.predict(obs, deterministic=True)
        if self._amap is None:
            if self.action_param.startswith("residual:"):
                raise AgentError("call check_env(env) before using a residual policy (it binds the base law)")
            return agent_to_env_action(act, self.action_param, self.config.get("env_kwargs", {}).get("ct_range", DEFAULT_CT_RANGE))
        return self._amap(act, raw)


def load_policy(path: str, axle: str, load: str) -> PolicyController:
    zp, vn, cfg = resolve_policy_path(path, axle, load)
    return PolicyController(zp, vn, read_policy_config(cfg))
