"""Trained agents as ordinary ``obs -> action`` controllers: SB3 run folders, model archives, the
shipped agents (``pretrained``) and the ES linear policies.

Run folder (written by ``train.py`` / :mod:`agents.learning.experiment`; every file atomically)::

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
old format are refused unless ``trust_pickle`` (convert them: ``python -m agents.learning.convert``).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from agents.learning.es import LinearPolicyController, load_linear_policy
from agents.learning.recipes import ALGOS, algo_class, parse_recipe
from agents.learning.sb3 import _spaces_env, build_model, check_archive_data, restore_weights
from agents.runs import paths as policy_paths
from agents.runs.errors import AgentError
from agents.runs.files import (
    MANIFEST,
    RunFileError,
    check_archive,
    check_regular,
    load_weights,
    read_vecnormalize,
    refuse_pickle,
    spaces_from_record,
    verify_manifest,
)
from agents.runs.paths import (
    linear_policy_file,
    read_policy_config,
    resolve_policy_path,
)
from torsioride_env import wrappers as _wrappers
from torsioride_env.checks import short, short_text
from torsioride_env.control.base import Controller
from torsioride_env.control.face import env_action_dim, env_config
from torsioride_env.control.registry import make_controller
from torsioride_env.envs.config import DEFAULT_CT_RANGE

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
    if action_param in ("affine", "log_ratio"):
        return _wrappers.ActionMap(action_param, ct_range).action(u)
    if isinstance(action_param, str) and action_param.startswith("residual:"):
        if base_action is None:
            raise AgentError("a residual policy needs the base controller's action")
        amap = _wrappers.ActionMap("residual", ct_range, lambda obs: base_action, residual_span)
        amap.observe(None)  # (the base action is given)
        return amap.action(u)
    raise AgentError(f"unknown action_param {short(action_param)}; allowed: {', '.join(ACTION_PARAMS)}")

class ActionMap(_wrappers.ActionMap):
    """The action map of a run record's ``action_param`` for one environment: the same object
    (:class:`torsioride_env.wrappers.ActionMap`) that training's wrappers hold, with the residual's
    base law built from the registry, designed on ``design_env`` (default ``env``; agents.evaluation.design).

    ``observe(obs)`` then ``action(u)``, or ``amap(u, obs)`` for both."""

    def __init__(self, action_param: str, env, ct_range=DEFAULT_CT_RANGE, residual_span: float | None = None,
                 design_env=None):
        self.action_param = action_param or "affine"
        kind, _, name = str(self.action_param).partition(":")
        if kind not in ("affine", "log_ratio", "residual") or (kind == "residual") != bool(name) or \
                (kind != "residual" and ":" in str(self.action_param)):
            raise AgentError(f"unknown action_param {short(action_param)}; allowed: {', '.join(ACTION_PARAMS)}")
        self.residual_span = RESIDUAL_SPAN if residual_span is None else residual_span
        try:
            base = make_controller(name, env if design_env is None else design_env) if kind == "residual" else None
            super().__init__(kind, ct_range, base, self.residual_span)
        except (TypeError, ValueError) as e:
            raise AgentError(f"{'residual_span' if 'span' in str(e) else 'action_param'}: {short_text(e)}") from None

    def __call__(self, u, raw_obs):
        self.observe(raw_obs)
        return self.action(u)

# ----------------------------------------------------------------------------- loaded policies
def _layer_lists(arch) -> list[list]:
    """The layer-width lists of an SB3 ``net_arch`` (a list, ``dict(pi=..., qf=...)``, or a list holding such a dict)."""
    if isinstance(arch, dict):
        return [v for v in arch.values() if isinstance(v, list)]
    if isinstance(arch, list):
        ints = [w for w in arch if not isinstance(w, dict)]
        return [ints] + [v for d in arch if isinstance(d, dict) for v in _layer_lists(d)]
    return []


def check_architecture(recipe, obs_space, act_space, model_path, weights: dict) -> None:
    """Refuse a policy whose configured network cannot be the one its archive holds, before the
    network is built: no weight matrix of the configured layers (``policy_kwargs.net_arch``,
    inputs and outputs included) may be larger than the largest tensor of the archive's policy
    weights ``weights`` (its state dict)."""
    arch = (recipe.algo_kwargs.get("policy_kwargs") or {}).get("net_arch") if recipe is not None else None
    if arch is None:
        return
    stored = max((int(np.prod(getattr(t, "shape", ()))) for t in weights.values()), default=0)
    n_in, n_out = int(np.prod(obs_space.shape)), int(np.prod(act_space.shape))
    for widths in _layer_lists(arch):
        if not all(isinstance(w, int) and not isinstance(w, bool) and w > 0 for w in widths):
            raise AgentError(f"policy {model_path}: net_arch {short(arch)} in its config.json holds a layer width "
                             f"that is not a positive integer")
        sizes = [n_in, *widths, n_out]
        biggest = max(a * b for a, b in zip(sizes, sizes[1:]))
        if biggest > stored:
            raise AgentError(f"policy {model_path}: its config.json asks for layers {widths} ({biggest} weights in one "
                             f"layer), more than the largest tensor of its policy.pth ({stored}); refused")


class PolicyController(Controller):
    """An SB3 model as an obs -> action controller (deterministic, VecNormalize stats applied).

    Safe by default: the policy is rebuilt from ``config.json`` (algorithm, hyperparameters,
    spaces) and only its weights are read from the archive; the normalisation statistics come from
    a JSON file.  Pickled content (an old ``vecnormalize.pkl``, a folder without ``spaces`` in its
    config.json) is refused unless ``trust_pickle``."""

    name = "policy"

    def __init__(self, model_path: Path, vecnorm_path: Path | None = None, config: dict | None = None,
                 trust_pickle: bool = False):

        self.model_path = Path(model_path)
        self.config = config or {}
        hp = self.config.get("hyperparams")
        self.recipe = parse_recipe(hp, self.config.get("algo")) if isinstance(hp, dict) else None  # parsed once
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
        # the residual's base action is part of the observation (the parsed recipe of _load_safe)
        self.observe_base = self.recipe.observe_base if self.recipe is not None else False
        self._amap = None

    def _load_safe(self):
        self.algo = self.config["algo"]
        obs_space, act_space = spaces_from_record(self.config["spaces"])
        params, _ = load_weights(self.model_path)  # weights only (torch.load(weights_only=True)), no network yet
        check_architecture(self.recipe, obs_space, act_space, self.model_path, params.get("policy") or {})
        model = build_model(self.config, _spaces_env(obs_space, act_space), inference=True, recipe=self.recipe)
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
        base law is designed on ``design_env`` (default ``env``; see agents.evaluation.design)."""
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
            base = self._amap.observe(raw)
            return self._amap.action(self.agent_output(np.concatenate([raw, base], axis=-1)))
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

    lin = linear_policy_file(path, axle, load)
    if lin is not None:  # an evolution-strategies policy (agents/learning/es.py): JSON only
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

                raise RunFileError(f"{policy_paths.PRETRAINED_DIR / MANIFEST} is missing: the shipped agents cannot be verified")
    except RunFileError as e:
        raise AgentError(str(e)) from None
    if lin is not None:

        return LinearPolicyController(load_linear_policy(lin), source=str(lin), config=read_policy_config(cfg))
    return PolicyController(zp, vn, read_policy_config(cfg), trust_pickle=trust_pickle)
