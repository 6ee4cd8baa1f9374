"""Stable-Baselines3 agents: the algorithm classes, the training vector environment of a recipe, model
building (the same constructor for training and for loading weights) and weight restoring.
"""

from __future__ import annotations

import json

import numpy as np

from agents.learning.recipes import (
    ALGOS,
    ENV_ID,
    Recipe,
    RecipeError,
    action_wrappers,
    algo_class,
    parse_recipe,
)
from agents.runs.errors import AgentError
from agents.runs.files import load_weights
from torsioride_env.sb3 import make_vec_env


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

# ----------------------------------------------------------------------------- environments
def make_sb3_vec_env(env_kwargs: dict, n_envs: int, seed_mode: str, seed: int = 0, seed_base: int = 0,
                     monitor: bool = True, action_param: str = "affine", residual_span: float | None = None,
                     twin: bool = False, observe_base: bool = False, randomize: dict | None = None):
    """The run's VecEnv: the public helper :func:`torsioride_env.sb3.make_vec_env` (native vector
    env, the vector mirror of the run's action wrapper, SB3 adapter, VecMonitor); ``randomize``
    (the ranges of :class:`torsioride_env.randomize.RandomizationRanges`): randomised vehicles."""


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

def build_model(config: dict, env, seed: int | None = None, tensorboard_log: str | None = None, inference=False,
                recipe: Recipe | None = None):
    """A new SB3 model of ``config["algo"]`` with ``config["hyperparams"]`` on ``env`` (train.py's
    construction; ``inference``: tiny replay buffer, for a policy whose weights are loaded next);
    ``recipe``: the hyperparameters already parsed (:func:`agents.learning.recipes.parse_recipe`)."""
    algo = config.get("algo")
    if algo not in ALGOS or not isinstance(config.get("hyperparams"), dict):
        raise AgentError("the run's config.json has no valid 'algo' and 'hyperparams'")
    recipe = recipe if recipe is not None else parse_recipe(config["hyperparams"], algo)
    kw = make_action_noise(dict(recipe.algo_kwargs), int(np.prod(env.action_space.shape)))
    policy = kw.pop("policy", "MlpPolicy")
    if inference and "buffer_size" in kw:
        kw["buffer_size"] = 1
    model = algo_class(algo)(policy, env, seed=seed, verbose=0, device="cpu", tensorboard_log=tensorboard_log, **kw)
    return model  # the recipe's callbacks (e.g. the actor's initialisation) act in learn()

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
    # became a callback (agents.learning.callbacks.ActorStepSize); never read (weights only)
    extra = (sorted(set(data) - set(vars(model)) - {"actor_lr_scale", "actor_delay"}) if isinstance(data, dict)
             else ["<not an object>"])
    if extra:
        raise AgentError(f"policy file {path}: unexpected entr{'ies' if len(extra) > 1 else 'y'} "
                         f"{', '.join(map(repr, extra[:5]))} in its 'data' (not written by SB3 for this model); refused")

def restore_weights(model, path) -> None:
    """Load the weights (and torch variables such as SAC's log_ent_coef) of an SB3 archive into
    ``model``, weights only: ``load_from_zip_file(load_data=False)``, nothing unpickled."""
    from stable_baselines3.common.save_util import recursive_setattr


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
