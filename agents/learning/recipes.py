"""The hyperparameter files (agents/hyperparams/*.yml) in rl-zoo3's format, as train.py reads them.

One format for both programs: ``python -m rl_zoo3.train --algo sac --env TorsioRide-v0
--gym-packages torsioride_env -conf agents/hyperparams/sac.yml`` and ``python train.py
--hyperparams agents/hyperparams/sac.yml`` read the same entry with the same meaning:

* top-level key = environment id (``TorsioRide-v0``, the entry train.py reads, and the task ids
  ``TorsioRide-{Both,Front,Rear}-v0`` as YAML aliases of it, for rl-zoo3's ``--env``); its entry holds rl-zoo3's keys
  (``n_timesteps``, ``policy``, ``n_envs``, ``normalize``, ``env_kwargs`` a mapping,
  ``frame_stack``, ``noise_type``/``noise_std``, ``policy_kwargs``, ``env_wrapper``,
  ``callback``) and the algorithm's constructor arguments;
* ``env_wrapper``: the action parametrisation, one of the Gymnasium wrappers of
  :mod:`torsioride_env.wrappers` (rl-zoo3 wraps each single env; train.py applies the vector
  mirror to the native vector env)::

      env_wrapper:
        - torsioride_env.wrappers.ResidualAction: {base: clipped_lqr, span: 0.25}

* ``callback``: SB3 callbacks by dotted name with keyword arguments (:mod:`agents.learning.callbacks`:
  actor initialisation, actor step size); train.py builds them as rl-zoo3 does, but only those
  of :data:`CALLBACKS` (:func:`check_callback`), and a residual's ``base`` only from the
  controller registry (:func:`check_base`): nothing a file names is imported or called;
* the top-level section ``train.py`` (not an environment id, so rl-zoo3 never reads it) holds
  the settings of train.py's periodic validation that rl-zoo3 takes from its command line
  (``--eval-freq``, ``--eval-episodes``): ``eval_freq`` (env steps, all vehicles counted) and
  ``n_eval_episodes`` (validation terrains); :func:`read_entry` merges it into the entry.

Run folders written before this format (config.json ``hyperparams`` with ``action_param``,
``residual_span``, ``zero_mean_init``, ``init_log_std``, ``actor_lr_scale``, ``actor_delay``,
string ``env_kwargs``) are still read (:data:`LEGACY_KEYS`, translated to the same wrappers and
callbacks); a hyperparameter *file* with those keys is refused with the new spelling.
"""

from __future__ import annotations

import ast
import os
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from agents.runs.errors import AgentError
from agents.runs.files import MAX_JSON_BYTES, RunFileError
from agents.runs.yamlfile import load_yaml
from torsioride_env import wrappers as w
from torsioride_env.checks import finite_number, short, short_text
from torsioride_env.control.registry import BUILTIN
from torsioride_env.twin import PassiveTwinReward

SIDE_SECTION = "train.py"
SIDE_KEYS = ("eval_freq", "n_eval_episodes", "eval_episode_s")
LEGACY_KEYS = ("action_param", "residual_span", "zero_mean_init", "init_log_std", "actor_lr_scale", "actor_delay")
#: the callbacks a hyperparameter entry (a recipe file, a run folder's config.json, a tuning trial)
#: may name: the project's own (:mod:`agents.learning.callbacks`); rl-zoo3 imports any, train.py
#: builds these only, so nothing a file names is imported or called
CALLBACKS = ("agents.learning.callbacks.InitActorOutput", "agents.learning.callbacks.ActorStepSize")
WRAPPER_MODULE = "torsioride_env.wrappers"
_NEW_SPELLING = {
    "action_param": "env_wrapper: [torsioride_env.wrappers.ResidualAction: {base: LAW}] "
                    "(or torsioride_env.wrappers.LogRatioAction)",
    "residual_span": "the ResidualAction wrapper's 'span' argument",
    "zero_mean_init": "callback: [agents.learning.callbacks.InitActorOutput: {zero_mean: true}]",
    "init_log_std": "callback: [agents.learning.callbacks.InitActorOutput: {log_std: X}]",
    "actor_lr_scale": "callback: [agents.learning.callbacks.ActorStepSize: {scale: X}]",
    "actor_delay": "callback: [agents.learning.callbacks.ActorStepSize: {delay: N}]",
}


class RecipeError(ValueError):
    """A malformed entry (one line)."""


def read_entry(data, env_id: str, path) -> dict:
    """The entry of ``env_id`` in a parsed YAML file, merged with its ``train.py`` section."""
    if not isinstance(data, dict) or env_id not in data or not isinstance(data[env_id], dict):
        raise RecipeError(f"{path}: no entry for {env_id!r} (rl-zoo style: top-level key = env id)")
    entry = dict(data[env_id])
    old = [k for k in LEGACY_KEYS if k in entry]
    if old:
        raise RecipeError(f"{path}: {short(old[0])} is the old format; write {_NEW_SPELLING[old[0]]} (rl-zoo3 loads that)")
    misplaced = [k for k in SIDE_KEYS if k in entry]
    if misplaced:
        raise RecipeError(f"{path}: {short(misplaced[0])} belongs in the file's {SIDE_SECTION!r} section (rl-zoo3 would "
                          f"pass it to the algorithm): write '{SIDE_SECTION}:' then '  {misplaced[0]}: ...' at top level")
    if "env_kwargs" in entry and not isinstance(entry["env_kwargs"], dict):
        raise RecipeError(f"{path}: env_kwargs must be a mapping (rl-zoo3 passes it to gym.make), "
                          f"e.g. env_kwargs: {{obs_mode: state}}; got {short(entry['env_kwargs'])}")
    side = data.get(SIDE_SECTION) or {}
    if not isinstance(side, dict) or set(side) - set(SIDE_KEYS):
        raise RecipeError(f"{path}: the {SIDE_SECTION!r} section may hold {', '.join(SIDE_KEYS)} only")
    clash = sorted(set(side) & set(entry))
    if clash:
        raise RecipeError(f"{path}: {short(clash[0])} both in {env_id!r} and in {SIDE_SECTION!r}")
    return {**entry, **side}


def entries(value, key: str) -> list[tuple[str, dict]]:
    """rl-zoo3's ``env_wrapper`` / ``callback`` value as [(dotted name, kwargs)]: a name, a
    ``{name: kwargs}`` mapping, or a list of either."""
    if value is None:
        return []
    out = []
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1 and isinstance(next(iter(item)), str):
            name, kw = next(iter(item.items()))
            if kw is not None and not isinstance(kw, dict):
                raise RecipeError(f"{key}: the arguments of {short(name)} must be a mapping, got {short(kw)}")
            out.append((name, dict(kw or {})))
        else:
            raise RecipeError(f"{key}: each item is a dotted name or {{name: {{kwargs}}}}, got {short(item)}")
    return out


#: the reward wrappers an ``env_wrapper`` list may hold before its action wrapper (training only)
TWIN_WRAPPER = "torsioride_env.twin.PassiveTwinReward"


def twin_of_wrappers(value) -> bool:
    """Whether an ``env_wrapper`` value holds the passive-twin reward (:mod:`torsioride_env.twin`)."""
    items = entries(value, "env_wrapper")
    twins = [i for i, (name, _) in enumerate(items) if name == TWIN_WRAPPER]
    if twins and (twins != [0] or items[0][1]):
        raise RecipeError(f"env_wrapper: {TWIN_WRAPPER} comes first, once, without arguments")
    return bool(twins)


def action_of_wrappers(value) -> tuple[str, float | None]:
    """(action_param, residual_span) of an ``env_wrapper`` value: ``affine`` (none),
    ``log_ratio`` or ``residual:<base>`` (the run record's names, :func:`agents.learning.sb3.agent_to_env_action`);
    a leading passive-twin reward wrapper is read by :func:`twin_of_wrappers`."""
    items = [it for it in entries(value, "env_wrapper") if it[0] != TWIN_WRAPPER]
    if len(items) > 1:
        raise RecipeError(f"env_wrapper: one action wrapper at most, got {len(items)}")
    if not items:
        return "affine", None
    name, kw = items[0]
    cls = name.rpartition(".")[2]
    if name.rpartition(".")[0] != WRAPPER_MODULE or cls not in ("LogRatioAction", "ResidualAction"):
        raise RecipeError(f"env_wrapper: {short(name)} is not an action wrapper of {WRAPPER_MODULE} "
                          f"(LogRatioAction, ResidualAction) nor the reward wrapper {TWIN_WRAPPER}")
    if cls == "LogRatioAction":
        if kw:
            raise RecipeError(f"env_wrapper: LogRatioAction takes no arguments, got {short(sorted(kw))}")
        return "log_ratio", None
    unknown = sorted(set(kw) - {"base", "span", "observe_base"})
    if unknown or not isinstance(kw.get("base", "clipped_lqr"), str) or not isinstance(kw.get("observe_base", False), bool):
        raise RecipeError(f"env_wrapper: ResidualAction takes 'base' (a controller name), 'span' and 'observe_base' "
                          f"(true/false), got {short(kw)}")
    base = check_base(kw.get("base", "clipped_lqr"), "env_wrapper: ResidualAction 'base'")
    return f"residual:{base}", (None if kw.get("span") is None else finite_number(kw["span"], "ResidualAction 'span'"))


def check_base(name, where: str = "residual base") -> str:
    """A residual's base law named by a file: a controller name of the registry
    (:data:`torsioride_env.control.registry.BUILTIN`), never an importable ``module:factory``
    (that form is for Python callers of :class:`torsioride_env.wrappers.ResidualAction` only)."""
    if not isinstance(name, str) or name not in BUILTIN:
        raise RecipeError(f"{where} {short(name)} is not a controller of the registry; allowed: {', '.join(BUILTIN)}")
    return name


#: the same callbacks under the module path of earlier run records (agents.callbacks)
CALLBACK_ALIASES = {f"agents.callbacks.{n.rpartition('.')[2]}": n for n in CALLBACKS}


def check_callback(name) -> str:
    """A callback named by a file: one of :data:`CALLBACKS` (or its earlier name, :data:`CALLBACK_ALIASES`)."""
    name = CALLBACK_ALIASES.get(name, name) if isinstance(name, str) else name
    if name not in CALLBACKS:
        raise RecipeError(f"callback {short(name)} is not allowed; allowed: {', '.join(CALLBACKS)}")
    return name


def observe_base_of_wrappers(value) -> bool:
    """Whether the ``env_wrapper`` value's residual shows its base action in the observation."""
    items = [it for it in entries(value, "env_wrapper") if it[0].rpartition(".")[2] == "ResidualAction"]
    return bool(items and items[0][1].get("observe_base", False))


def action_wrappers(action_param: str, residual_span: float | None = None, twin: bool = False,
                    observe_base: bool = False) -> list:
    """[(wrapper class, kwargs)] of a run's ``action_param`` (for torsioride_env.sb3.make_vec_env),
    after the passive-twin reward with ``twin``; a residual shows its base action with ``observe_base``."""

    if twin:

        return [(PassiveTwinReward, {})] + action_wrappers(action_param, residual_span, observe_base=observe_base)
    if observe_base and not str(action_param).startswith("residual:"):
        raise RecipeError("observe_base needs a residual action (ResidualAction)")

    if action_param in (None, "", "affine"):
        return []
    if action_param == "log_ratio":
        return [(w.LogRatioAction, {})]
    if isinstance(action_param, str) and action_param.startswith("residual:"):
        kw = {"base": check_base(action_param.split(":", 1)[1], "action_param 'residual:<base>': base")}
        if residual_span is not None:
            kw["span"] = float(residual_span)
        if observe_base:
            kw["observe_base"] = True
        return [(w.ResidualAction, kw)]
    raise RecipeError(f"unknown action_param {short(action_param)}; allowed: affine, log_ratio, residual:<controller>")


def legacy_callbacks(hp: dict) -> list[tuple[str, dict]]:
    """The callback entries of an old run record's ``zero_mean_init`` ... ``actor_delay`` keys."""
    out = []
    init = {k2: hp[k1] for k1, k2 in (("zero_mean_init", "zero_mean"), ("init_log_std", "log_std"))
            if hp.get(k1) not in (None, False)}
    if init:
        out.append(("agents.learning.callbacks.InitActorOutput", init))
    step = {k2: hp[k1] for k1, k2 in (("actor_lr_scale", "scale"), ("actor_delay", "delay")) if hp.get(k1) is not None}
    if step:
        out.append(("agents.learning.callbacks.ActorStepSize", step))
    return out


def make_callbacks(items: list[tuple[str, dict]], classes: dict) -> list:
    """SB3 callback instances of [(dotted name, kwargs)]: ``classes`` maps each name of
    :data:`CALLBACKS` to its class (:data:`agents.learning.callbacks.REGISTRY`); nothing is imported."""
    out = []
    for name, kw in items:
        klass = classes.get(check_callback(name))
        if klass is None:
            raise RecipeError(f"callback {short(name)}: no class given for it")
        try:
            out.append(klass(**kw))
        except (TypeError, ValueError) as e:
            raise RecipeError(f"callback {short(name)}: {short_text(e)}") from None
    return out


# ---------------------------------------------------------------- loading and splitting a recipe
ALGOS = ("sac", "td3", "ppo")

ENV_ID = "TorsioRide-v0"

HYPERPARAMS_DIR = Path(__file__).resolve().parents[1] / "hyperparams"

# ----------------------------------------------------------------------------- hyperparameters
def load_hyperparams(algo: str, path: str | os.PathLike | None = None, env_id: str = ENV_ID) -> dict:
    """The hyperparameters of ``env_id`` in an rl-zoo3 YAML file (default agents/hyperparams/ALGO.yml):
    the entry of ``env_id`` merged with the file's ``train.py`` section (:mod:`agents.learning.recipes`)."""
    path = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.exists():  # a shipped file by name (sac_clipped_start[.yml], agents/hyperparams/X.yml)
        shipped = HYPERPARAMS_DIR / (path.name if path.suffix in (".yml", ".yaml") else f"{path.name}.yml")
        if shipped.is_file():
            path = shipped

    try:
        data = load_yaml(path, MAX_JSON_BYTES, "hyperparameter file")
    except RunFileError as e:
        raise AgentError(str(e)) from None

    try:  # rl-zoo3's format, plus the file's "train.py" section (agents/learning/recipes.py)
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
        raise AgentError(f"cannot parse hyperparameter value {short(s)}: {short_text(e)}") from None
    if not isinstance(out, dict):
        raise AgentError(f"hyperparameter value {short(s)} must be a dict")
    if "activation_fn" in out:
        import torch.nn as nn

        out["activation_fn"] = getattr(nn, out["activation_fn"])
    return out

RUN_KEYS = ("n_timesteps", "n_envs", "normalize", "env_kwargs", "eval_freq", "n_eval_episodes", "eval_episode_s",
            "frame_stack", "env_wrapper", "callback")

ZOO_KEYS = ("policy", "noise_type", "noise_std")

def algo_class(algo: str):
    from stable_baselines3 import PPO, SAC, TD3

    try:
        return {"sac": SAC, "td3": TD3, "ppo": PPO}[algo]
    except KeyError:
        raise AgentError(f"unknown algorithm {short(algo)}; choose from {', '.join(ALGOS)}") from None


def allowed_keys(algo: str) -> set[str]:
    """Every key a hyperparameter entry of ``algo`` may hold: run settings, zoo keys, the
    algorithm constructor's parameters and the old run records' keys (agents.learning.recipes.LEGACY_KEYS)."""
    import inspect

    cls = algo_class(algo)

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
    (agents.learning.recipes.LEGACY_KEYS) give the same run settings."""
    hp = dict(hp)
    if algo is not None:
        unknown = sorted(set(hp) - allowed_keys(algo), key=str)
        if unknown:
            names = ", ".join(short(k) for k in unknown[:8]) + (f" (and {len(unknown) - 8} more)" if len(unknown) > 8 else "")
            raise AgentError(f"unknown hyperparameter key(s) {names} for {algo}; allowed: "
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

@dataclass(frozen=True)
class Recipe:
    """A hyperparameter entry parsed once (:func:`parse_recipe`): the algorithm's constructor
    arguments and the run settings, read-only, passed to everything one training start needs
    (environments, model, callbacks, the run's description) instead of re-parsing the entry."""

    algo: str | None
    algo_kwargs: MappingProxyType  #: constructor arguments of the SB3 algorithm
    run: MappingProxyType  #: n_timesteps, n_envs, normalize, env_kwargs, eval_*, action_param, ...

    @property
    def action_param(self) -> str:
        return self.run.get("action_param") or "affine"

    @property
    def residual_span(self) -> float | None:
        return self.run.get("residual_span")

    @property
    def twin_reward(self) -> bool:
        return bool(self.run.get("twin_reward"))

    @property
    def observe_base(self) -> bool:
        return bool(self.run.get("observe_base"))

    @property
    def callbacks(self) -> list[tuple[str, dict]]:
        return list(self.run.get("callback") or [])

    @property
    def normalize(self):
        """VecNormalize's keyword arguments ({} or False: no normalisation)."""
        return self.run.get("normalize") or {}


def parse_recipe(hp: dict, algo: str | None = None) -> Recipe:
    """The :class:`Recipe` of a hyperparameter entry (:func:`split_hyperparams`' checks)."""
    kw, run = split_hyperparams(hp, algo)
    return Recipe(algo, MappingProxyType(kw), MappingProxyType(run))


def _recipe_settings(hp: dict, run: dict) -> None:
    """run["action_param"], run["residual_span"], run["callback"] of ``env_wrapper`` / ``callback``
    (or of an old record's keys, popped from ``hp``)."""

    legacy = {k: hp.pop(k) for k in LEGACY_KEYS if k in hp}
    try:
        if legacy and ("env_wrapper" in run or "callback" in run):
            raise RecipeError(f"{short(sorted(legacy)[0])} (old format) next to env_wrapper/callback")
        if legacy:
            run["action_param"] = legacy.get("action_param") or "affine"
            run["residual_span"] = legacy.get("residual_span")
            run["callback"] = legacy_callbacks(legacy)
        else:
            wr = run.pop("env_wrapper", None)
            run["action_param"], run["residual_span"] = action_of_wrappers(wr)
            run["twin_reward"] = twin_of_wrappers(wr)
            run["observe_base"] = observe_base_of_wrappers(wr)
            run["callback"] = [(check_callback(n), kw) for n, kw in entries(run.get("callback"), "callback")]
    except RecipeError as e:
        raise AgentError(str(e)) from None
