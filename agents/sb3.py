"""Stable-Baselines3 agents: hyperparameters (rl-zoo3 format, agents/recipes.py), training environments
and loaded policies wrapped as ordinary obs -> action controllers.

Run folder (written by ``train.py`` / :mod:`agents.experiment`; every file atomically)::

    config.json             exact configuration, hyperparameters, spaces, command line, versions
    progress.json           steps done, best validation return, replay-buffer record
    model.zip               final model              vecnormalize.json       its VecNormalize stats
    best_model.zip          best on validation seeds best_vecnormalize.json  stats saved with it
    evaluations.npz         EvalCallback log (timesteps, per-episode returns / lengths)
    eval_log.csv            one line per periodic evaluation
    final_eval.json         agent vs passive on the evaluation terrains (the printed table)
    tb/                     TensorBoard logs

Loading never runs code from the folder: the model is rebuilt from config.json
(:func:`build_model`) and only its weights are read from the archive (:func:`restore_weights`,
``load_from_zip_file(load_data=False)``, ``torch.load(weights_only=True)``); pickled files of the
old format are refused unless ``trust_pickle`` (convert them: ``python -m agents.convert``).
"""

from __future__ import annotations

import ast
import json
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import yaml

from torsioride_env import wrappers as _wrappers
from torsioride_env.envs.config import DEFAULT_CT_RANGE

from .controllers import Controller, env_action_dim, env_config
from .runfiles import spaces_from_record, spaces_record  # noqa: F401 (config.json's "spaces")
from .errors import AgentError  # noqa: F401 (re-exported: agents.sb3.AgentError)
from .policy_paths import PRETRAINED_DIR, _find_vecnormalize, read_policy_config, resolve_policy_path  # noqa: F401

ALGOS = ("sac", "td3", "ppo")
ENV_ID = "TorsioRide-v0"
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"


def algo_class(algo: str):
    from stable_baselines3 import PPO, SAC, TD3

    try:
        return {"sac": SAC, "td3": TD3, "ppo": PPO}[algo]
    except KeyError:
        raise AgentError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS)}") from None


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
    """The hyperparameters of ``env_id`` in an rl-zoo3 YAML file (default agents/hyperparams/ALGO.yml):
    the entry of ``env_id`` merged with the file's ``train.py`` section (:mod:`agents.recipes`)."""
    path = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.exists():  # a shipped file by name (sac_clipped_start[.yml], agents/hyperparams/X.yml)
        shipped = HYPERPARAMS_DIR / (path.name if path.suffix in (".yml", ".yaml") else f"{path.name}.yml")
        if shipped.is_file():
            path = shipped
    from .runfiles import MAX_JSON_BYTES, RunFileError, read_bytes

    try:
        data = yaml.safe_load(read_bytes(path, MAX_JSON_BYTES, "hyperparameter file"))
    except RunFileError as e:
        raise AgentError(str(e)) from None
    except (yaml.YAMLError, OSError) as e:
        raise AgentError(f"cannot read hyperparameter file {path}: {str(e).splitlines()[0]}") from None
    from .recipes import RecipeError, read_entry

    try:  # rl-zoo3's format, plus the file's "train.py" section (agents/recipes.py)
        return read_entry(data, env_id, path)
    except RecipeError as e:
        raise AgentError(str(e)) from None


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


RUN_KEYS = ("n_timesteps", "n_envs", "normalize", "env_kwargs", "eval_freq", "n_eval_episodes", "eval_episode_s",
            "frame_stack", "env_wrapper", "callback")
ZOO_KEYS = ("policy", "noise_type", "noise_std")


def allowed_keys(algo: str) -> set[str]:
    """Every key a hyperparameter entry of ``algo`` may hold: run settings, zoo keys, the
    algorithm constructor's parameters and the old run records' keys (agents.recipes.LEGACY_KEYS)."""
    import inspect

    cls = algo_class(algo)
    from .recipes import LEGACY_KEYS

    keys = set(RUN_KEYS) | set(ZOO_KEYS) | set(LEGACY_KEYS)
    for c in cls.__mro__:
        if "__init__" in vars(c):
            keys |= {n for n, prm in inspect.signature(c.__init__).parameters.items()
                     if prm.kind in (prm.POSITIONAL_OR_KEYWORD, prm.KEYWORD_ONLY)}
        if c.__module__.startswith("stable_baselines3.") and "__init__" in vars(c):
            break  # the SB3 class itself; its bases take what it passes on
    return keys - {"self", "env", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model"}


def split_hyperparams(hp: dict, algo: str | None = None) -> tuple[dict, dict]:
    """(algorithm kwargs, run settings: n_timesteps, n_envs, normalize, env_kwargs, eval_*,
    action_param / residual_span (of ``env_wrapper``), callback: [(dotted name, kwargs)]).

    With ``algo``, a key that is neither a run setting nor a parameter of the algorithm raises
    AgentError (one line naming the key and the allowed ones).  The keys of old run records
    (agents.recipes.LEGACY_KEYS) give the same run settings."""
    hp = dict(hp)
    if algo is not None:
        unknown = sorted(set(hp) - allowed_keys(algo))
        if unknown:
            raise AgentError(f"unknown hyperparameter key(s) {', '.join(map(repr, unknown))} for {algo}; allowed: "
                             f"{', '.join(sorted(allowed_keys(algo)))}")
    run = {}
    for k in RUN_KEYS:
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
    _recipe_settings(hp, run)
    return hp, run


def _recipe_settings(hp: dict, run: dict) -> None:
    """run["action_param"], run["residual_span"], run["callback"] of ``env_wrapper`` / ``callback``
    (or of an old record's keys, popped from ``hp``)."""
    from .recipes import (LEGACY_KEYS, RecipeError, action_of_wrappers, entries, legacy_callbacks,
                          observe_base_of_wrappers, twin_of_wrappers)

    legacy = {k: hp.pop(k) for k in LEGACY_KEYS if k in hp}
    try:
        if legacy and ("env_wrapper" in run or "callback" in run):
            raise RecipeError(f"{sorted(legacy)[0]!r} (old format) next to env_wrapper/callback")
        if legacy:
            run["action_param"] = legacy.get("action_param") or "affine"
            run["residual_span"] = legacy.get("residual_span")
            run["callback"] = legacy_callbacks(legacy)
        else:
            wr = run.pop("env_wrapper", None)
            run["action_param"], run["residual_span"] = action_of_wrappers(wr)
            run["twin_reward"] = twin_of_wrappers(wr)
            run["observe_base"] = observe_base_of_wrappers(wr)
            run["callback"] = entries(run.get("callback"), "callback")
    except RecipeError as e:
        raise AgentError(str(e)) from None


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
RESIDUAL_SPAN = _wrappers.RESIDUAL_SPAN  #: residual agents (default): u = +-1 scales the base damping by ct_range[1] ** +-0.5


def agent_to_env_action(u, action_param: str = "affine", ct_range=DEFAULT_CT_RANGE, base_action=None,
                        residual_span: float = RESIDUAL_SPAN):
    """The environment action of an agent output ``u`` in [-1, 1], by the run record's name of
    its action wrapper (:mod:`torsioride_env.wrappers`, the formulas and units):

    * ``affine``: the environment's own action (u itself, no wrapper);
    * ``log_ratio``: :class:`~torsioride_env.wrappers.LogRatioAction`;
    * ``residual:<controller>``: :class:`~torsioride_env.wrappers.ResidualAction` over the
      classic controller's action ``base_action``, authority ``residual_span``."""
    if action_param == "affine":
        return np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0).astype(np.float32)
    if action_param == "log_ratio":
        return _wrappers.log_ratio_action(u, ct_range)
    if action_param.startswith("residual:"):
        if base_action is None:
            raise AgentError("a residual policy needs the base controller's action")
        return _wrappers.residual_action(u, base_action, ct_range, residual_span)
    raise AgentError(f"unknown action_param {action_param!r}; allowed: {ACTION_PARAMS}")


class ActionMap:
    """Agent output -> environment action for one environment (binds the residual's base law)."""

    def __init__(self, action_param: str, env, ct_range=DEFAULT_CT_RANGE, residual_span: float | None = None,
                 design_env=None):  # design_env: the residual's base law is designed on it (agents.design)
        self.action_param = action_param or "affine"
        self.ct_range = tuple(ct_range)
        self.residual_span = RESIDUAL_SPAN if residual_span is None else float(residual_span)
        if not self.residual_span > 0:
            raise AgentError(f"residual_span must be > 0, got {residual_span!r}")
        self.base = None
        if self.action_param.startswith("residual:"):
            from .controllers import make_controller

            self.base = make_controller(self.action_param.split(":", 1)[1], env if design_env is None else design_env)
        elif self.action_param not in ("affine", "log_ratio"):
            raise AgentError(f"unknown action_param {action_param!r}; allowed: {ACTION_PARAMS}")

    def reset(self):
        if self.base is not None:
            self.base.reset()

    def base_action(self, raw_obs):
        """The base law's action for this observation (None without a base law); call once per observation."""
        return None if self.base is None else np.asarray(self.base(raw_obs), np.float32)

    def apply(self, u, base):
        """The environment action of agent output ``u`` over the base action ``base`` (from :meth:`base_action`)."""
        a = agent_to_env_action(u, self.action_param, self.ct_range, base, self.residual_span)
        if self.base is not None:
            self.base.applied(a)  # the base law's estimator predicts with the damping really sent
        return a

    def __call__(self, u, raw_obs):
        return self.apply(u, self.base_action(raw_obs))


# ----------------------------------------------------------------------------- environments
def make_sb3_vec_env(env_kwargs: dict, n_envs: int, seed_mode: str, seed: int = 0, seed_base: int = 0,
                     monitor: bool = True, action_param: str = "affine", residual_span: float | None = None,
                     twin: bool = False, observe_base: bool = False, randomize: dict | None = None):
    """The run's VecEnv: the public helper :func:`torsioride_env.sb3.make_vec_env` (native vector
    env, the vector mirror of the run's action wrapper, SB3 adapter, VecMonitor); ``randomize``
    (the ranges of :class:`torsioride_env.randomize.RandomizationRanges`): randomised vehicles."""
    from torsioride_env.sb3 import make_vec_env

    from .recipes import RecipeError, action_wrappers

    try:
        wrappers = action_wrappers(action_param, residual_span, twin, observe_base)
    except RecipeError as e:
        raise AgentError(str(e)) from None
    if randomize is not None and twin:
        raise AgentError("the passive-twin reward needs the twin's vehicle: it cannot be combined with --randomize")
    return make_vec_env(ENV_ID, n_envs, seed=seed, wrapper_class=wrappers, seed_mode=seed_mode, seed_base=seed_base,
                        monitor=monitor, randomize=randomize, **env_kwargs)


# ----------------------------------------------------------------------------- models from config.json
def _spaces_env(obs_space, act_space):
    """A VecEnv with the given spaces that is never stepped: only to build a model for inference."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    class SpacesOnly(gym.Env):
        observation_space, action_space = obs_space, act_space

        def reset(self, *, seed=None, options=None):
            return self.observation_space.sample(), {}

        def step(self, action):
            raise RuntimeError("SpacesOnly is never stepped")

    return DummyVecEnv([SpacesOnly])


def build_model(config: dict, env, seed: int | None = None, tensorboard_log: str | None = None, inference=False):
    """A new SB3 model of ``config["algo"]`` with ``config["hyperparams"]`` on ``env`` (train.py's
    construction; ``inference``: tiny replay buffer, for a policy whose weights are loaded next)."""
    algo = config.get("algo")
    if algo not in ALGOS or not isinstance(config.get("hyperparams"), dict):
        raise AgentError("the run's config.json has no valid 'algo' and 'hyperparams'")
    algo_kw, _ = split_hyperparams(config["hyperparams"], algo)
    kw = make_action_noise(algo_kw, int(np.prod(env.action_space.shape)))
    policy = kw.pop("policy", "MlpPolicy")
    if inference and "buffer_size" in kw:
        kw["buffer_size"] = 1
    model = algo_class(algo)(policy, env, seed=seed, verbose=0, device="cpu", tensorboard_log=tensorboard_log, **kw)
    return model  # the recipe's callbacks (recipe_callbacks; e.g. the actor's initialisation) act in learn()


def recipe_callbacks(config: dict) -> list:
    """The SB3 callbacks of a run's hyperparameters (``callback`` entries, agents.callbacks)."""
    from .recipes import RecipeError, make_callbacks

    _, run = split_hyperparams(config["hyperparams"], config["algo"])
    try:
        return make_callbacks(run["callback"])
    except RecipeError as e:
        raise AgentError(str(e)) from None


def check_archive_data(path, model) -> None:
    """Refuse an archive whose ``data`` entry (parsed as JSON, nothing unpickled) holds a key that
    SB3 does not write for ``model`` (a crafted or foreign file)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data").decode("utf-8")) if "data" in zf.namelist() else {}
    except (zipfile.BadZipFile, OSError, ValueError, UnicodeDecodeError) as e:
        raise AgentError(f"corrupt policy file {path}: its 'data' entry is not JSON ({type(e).__name__})") from None
    # actor_lr_scale / actor_delay: written by this project's SAC subclass before the step size
    # became a callback (agents.callbacks.ActorStepSize); never read (weights only)
    extra = (sorted(set(data) - set(vars(model)) - {"actor_lr_scale", "actor_delay"}) if isinstance(data, dict)
             else ["<not an object>"])
    if extra:
        raise AgentError(f"policy file {path}: unexpected entr{'ies' if len(extra) > 1 else 'y'} "
                         f"{', '.join(map(repr, extra[:5]))} in its 'data' (not written by SB3 for this model); refused")


def restore_weights(model, path) -> None:
    """Load the weights (and torch variables such as SAC's log_ent_coef) of an SB3 archive into
    ``model``, weights only: ``load_from_zip_file(load_data=False)``, nothing unpickled."""
    from stable_baselines3.common.save_util import recursive_setattr

    from .runfiles import load_weights

    params, pt_vars = load_weights(path)
    try:
        model.set_parameters(params, exact_match=False, device="cpu")
        if "policy" not in params:
            raise ValueError("no policy weights")
        for name, v in (pt_vars or {}).items():
            if v is not None:
                recursive_setattr(model, f"{name}.data", v.data)
    except (ValueError, RuntimeError, KeyError, AttributeError) as e:
        raise AgentError(f"the weights in {path} do not fit the model of its config.json: "
                         f"{(str(e).splitlines() or [''])[0][:200]}") from None


# ----------------------------------------------------------------------------- loaded policies
class PolicyController(Controller):
    """An SB3 model as an obs -> action controller (deterministic, VecNormalize stats applied).

    Safe by default: the policy is rebuilt from ``config.json`` (algorithm, hyperparameters,
    spaces) and only its weights are read from the archive; the normalisation statistics come from
    a JSON file.  Pickled content (an old ``vecnormalize.pkl``, a folder without ``spaces`` in its
    config.json) is refused unless ``trust_pickle``."""

    name = "policy"

    def __init__(self, model_path: Path, vecnorm_path: Path | None = None, config: dict | None = None,
                 trust_pickle: bool = False):
        from .runfiles import RunFileError, check_archive, read_vecnormalize, refuse_pickle

        self.model_path = Path(model_path)
        self.config = config or {}
        try:
            check_archive(self.model_path)
            pickled_vn = vecnorm_path is not None and Path(vecnorm_path).suffix in (".pkl", ".pickle")
            if pickled_vn:
                refuse_pickle(vecnorm_path, trust_pickle)
            safe = "spaces" in self.config and self.config.get("algo") in ALGOS
            if not safe:
                refuse_pickle(self.model_path, trust_pickle, "has no config.json with 'algo' and 'spaces' (old format): "
                              "only SB3's own loader can read it, and it unpickles the archive's data")
            self.model = self._load_safe() if safe else self._load_pickled()
            self.obs_rms = None
            if pickled_vn:
                self._read_pickled_vecnormalize(vecnorm_path)
            elif vecnorm_path is not None:
                st = read_vecnormalize(vecnorm_path)
                self.obs_rms = SimpleNamespace(**st["obs_rms"]) if st["norm_obs"] else None
                self.clip_obs, self.epsilon = st["clip_obs"], st["epsilon"]
        except RunFileError as e:
            raise AgentError(str(e)) from None
        env_cfg = self.config.get("env_kwargs", {})
        self.obs_mode = env_cfg.get("obs_mode", None)
        self.frame_stack = int(self.config.get("frame_stack", 1) or 1)
        self._stack = None
        self.action_param = self.config.get("action_param", "affine") or "affine"
        self.residual_span = self.config.get("residual_span")  # None (older runs): RESIDUAL_SPAN
        hp = self.config.get("hyperparams")
        self.observe_base = bool(split_hyperparams(hp, self.config.get("algo"))[1].get("observe_base")) \
            if isinstance(hp, dict) else False  # the residual's base action is part of the observation
        self._amap = None

    def _load_safe(self):
        self.algo = self.config["algo"]
        obs_space, act_space = spaces_from_record(self.config["spaces"])
        model = build_model(self.config, _spaces_env(obs_space, act_space), inference=True)
        check_archive_data(self.model_path, model)
        restore_weights(model, self.model_path)
        return model

    def _load_pickled(self):
        algo = self.config.get("algo")
        err = None
        for a in ([algo] if algo in ALGOS else list(ALGOS)):
            try:
                model = algo_class(a).load(str(self.model_path), device="cpu")
                self.algo = a
                return model
            except Exception as e:  # noqa: BLE001 - SB3 raises many kinds for a bad archive
                err = e
        raise AgentError(f"cannot load policy {self.model_path}: {type(err).__name__}: "
                         f"{str(err).splitlines()[0] if str(err) else ''}")

    def _read_pickled_vecnormalize(self, path) -> None:
        import pickle

        try:
            with open(path, "rb") as fh:
                vn = pickle.load(fh)
            self.obs_rms = vn.obs_rms if getattr(vn, "norm_obs", False) else None
            self.clip_obs = float(vn.clip_obs)
            self.epsilon = float(vn.epsilon)
        except Exception as e:  # noqa: BLE001
            raise AgentError(f"corrupt normalisation file {path}: {type(e).__name__}") from None

    def check_env(self, env, design_env=None) -> None:
        """Raise AgentError if the policy's observation/action shapes do not match ``env``; a residual's
        base law is designed on ``design_env`` (default ``env``; see agents.design)."""
        osp = getattr(env, "single_observation_space", None) or env.observation_space
        a_dim = env_action_dim(env)
        mo, ma = self.model.observation_space.shape, self.model.action_space.shape
        if self.frame_stack > 1:
            mo = (mo[0] // self.frame_stack,)
        if self.observe_base:
            mo = (mo[0] - int(ma[0]),)
        u = env_config(env)
        if ma != (a_dim,) or mo != osp.shape:
            trained = self.config.get("env_kwargs", {})
            raise AgentError(
                f"policy {self.model_path} does not fit this set-up: it was trained with observation {mo} and action "
                f"{ma} (axle={trained.get('axle', '?')}, obs_mode={trained.get('obs_mode', '?')}), the environment "
                f"(axle={u.config.axle}) has observation {osp.shape} and action ({a_dim},)")
        self._amap = ActionMap(self.action_param, env, self.config.get("env_kwargs", {}).get("ct_range", DEFAULT_CT_RANGE),
                               self.residual_span, design_env)

    def describe(self):
        return {"name": "policy", "path": str(self.model_path), "algo": self.algo,
                "trained_env_kwargs": self.config.get("env_kwargs")}

    def reset(self):
        self._stack = None
        if self._amap is not None:
            self._amap.reset()

    def __call__(self, obs):
        raw = np.asarray(obs, dtype=np.float32)
        if self.observe_base:
            if self._amap is None:
                raise AgentError("call check_env(env) before using a residual policy (it binds the base law)")
            base = self._amap.base_action(raw)
            return self._amap.apply(self.agent_output(np.concatenate([raw, base], axis=-1)), base)
        act = self.agent_output(raw)
        if self._amap is None:
            if self.action_param.startswith("residual:"):
                raise AgentError("call check_env(env) before using a residual policy (it binds the base law)")
            return agent_to_env_action(act, self.action_param, self.config.get("env_kwargs", {}).get("ct_range", DEFAULT_CT_RANGE))
        return self._amap(act, raw)

    def agent_output(self, obs):
        """The policy's deterministic output u in [-1, 1] (before the action map) for raw observations."""
        obs = np.asarray(obs, dtype=np.float32)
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
        return act


def load_policy(path: str, axle: str, load: str, trust_pickle: bool = False) -> PolicyController:
    """``--policy PATH|pretrained`` as a controller; files listed in a ``SHA256SUMS`` of the policy's
    folder or of its parent (``agents/pretrained/SHA256SUMS``) are verified before anything is read."""
    from .policy_paths import linear_policy_file
    from .runfiles import MANIFEST, RunFileError, check_regular, verify_manifest

    lin = linear_policy_file(path, axle, load)
    if lin is not None:  # an evolution-strategies policy (agents/es.py): JSON only
        zp, vn, cfg = lin, None, (lin.parent / "config.json" if (lin.parent / "config.json").is_file() else None)
    else:
        zp, vn, cfg = resolve_policy_path(path, axle, load)
    files = [f for f in (zp, vn, cfg) if f is not None]
    try:
        for f in files:
            check_regular(f, 2**31, "policy file")
        for folder in (zp.parent, zp.parent.parent):
            if (folder / MANIFEST).exists():
                verify_manifest(folder, files)
                break
        else:
            if path == "pretrained" or path.startswith("pretrained:"):
                from . import policy_paths

                raise RunFileError(f"{policy_paths.PRETRAINED_DIR / MANIFEST} is missing: the shipped agents cannot be verified")
    except RunFileError as e:
        raise AgentError(str(e)) from None
    if lin is not None:
        from .es import LinearPolicyController, load_linear_policy

        return LinearPolicyController(load_linear_policy(lin), source=str(lin), config=read_policy_config(cfg))
    return PolicyController(zp, vn, read_policy_config(cfg), trust_pickle=trust_pickle)
