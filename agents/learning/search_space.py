"""Search spaces of ``tune.py`` (agents/hyperparams/search/ALGO.yml) and their use on a trial.

A search-space file is a YAML mapping, one entry per tuned hyperparameter of the zoo-style file
(agents/hyperparams/ALGO.yml, read through :func:`agents.learning.recipes.load_hyperparams`)::

    learning_rate: {type: float, low: 1.0e-5, high: 1.0e-3, log: true}
    gamma:         {type: float, low: 0.9, high: 0.999, step: 0.001}
    n_steps:       {type: int, low: 64, high: 512, step: 64}
    batch_size:    {type: categorical, choices: [64, 128, 256]}
    policy_kwargs.net_arch: {type: categorical, choices: {small: [64, 64], medium: [256, 256]}}

* ``float`` / ``int``: ``low`` <= value <= ``high``; ``log: true`` samples the logarithm
  uniformly; ``step`` (not with ``log``) restricts to ``low + k step``.  Optuna's
  ``suggest_float`` / ``suggest_int``.
* ``categorical``: ``choices`` a list of scalars (numbers, strings, booleans, null), or a mapping
  ``name: value`` when the values are lists or mappings (Optuna stores the name, the
  hyperparameter gets the value).  ``suggest_categorical``.
* a dotted name ``KEY.SUB`` sets ``SUB`` inside the kwargs entry ``KEY`` (``policy_kwargs`` in
  the zoo's string form ``"dict(...)"`` or as a mapping); the other entries of ``KEY`` stay.
* ``env_kwargs`` is refused: tuning the environment changes the task, not the agent.

``--sampler grid`` needs every entry finite: ``categorical``, or ``int`` / ``float`` with ``step``
(and not ``log``).  Units: as the hyperparameter (SB3's; time steps, control periods).
"""

from __future__ import annotations

from pathlib import Path

from agents.learning.recipes import allowed_keys, parse_kwargs_string, parse_recipe
from agents.runs.errors import AgentError
from agents.runs.files import MAX_JSON_BYTES, RunFileError
from agents.runs.yamlfile import load_yaml
from torsioride_env.checks import short, short_text

TYPES = ("float", "int", "categorical")
_FIELDS = {"float": {"type", "low", "high", "log", "step"}, "int": {"type", "low", "high", "log", "step"},
           "categorical": {"type", "choices"}}
_SCALARS = (bool, int, float, str, type(None))


def _check_entry(name: str, spec, where: str) -> dict:
    if not isinstance(spec, dict) or spec.get("type") not in TYPES:
        raise AgentError(f"{where}: entry {name!r} needs 'type' (one of {', '.join(TYPES)}), got {spec!r}")
    kind = spec["type"]
    extra = sorted(set(spec) - _FIELDS[kind])
    if extra:
        raise AgentError(f"{where}: entry {name!r} ({kind}) has unknown field(s) {', '.join(extra)}; "
                         f"allowed: {', '.join(sorted(_FIELDS[kind]))}")
    if kind == "categorical":
        ch = spec.get("choices")
        ok = (isinstance(ch, list) and ch and all(isinstance(c, _SCALARS) for c in ch)) or \
             (isinstance(ch, dict) and ch and all(isinstance(k, str) for k in ch))
        if not ok:
            raise AgentError(f"{where}: entry {name!r}: 'choices' must be a non-empty list of scalars or a mapping "
                             f"name: value, got {ch!r}")
        return dict(spec)
    num = int if kind == "int" else (int, float)
    lo, hi, step = spec.get("low"), spec.get("high"), spec.get("step")
    if not (isinstance(lo, num) and isinstance(hi, num)) or isinstance(lo, bool) or isinstance(hi, bool) or not lo < hi:
        raise AgentError(f"{where}: entry {name!r} ({kind}) needs numbers low < high, got low={lo!r}, high={hi!r}")
    if spec.get("log") and (step is not None or lo <= 0):
        raise AgentError(f"{where}: entry {name!r}: 'log' needs low > 0 and no 'step'")
    if step is not None and not (isinstance(step, num) and not isinstance(step, bool) and step > 0):
        raise AgentError(f"{where}: entry {name!r}: 'step' must be a number > 0, got {step!r}")
    return dict(spec)


def load_search_space(path, algo: str) -> dict[str, dict]:
    """The checked entries of a search-space file (AgentError with one line if anything is wrong)."""
    try:
        data = load_yaml(Path(path), MAX_JSON_BYTES, "search space")
    except RunFileError as e:
        raise AgentError(f"cannot read search space {path}: {e}" if not Path(path).is_file() else str(e)) from None
    if not isinstance(data, dict) or not data:
        raise AgentError(f"{path}: a search space is a non-empty mapping name: {{type: ..., ...}}")
    keys = allowed_keys(algo)
    space = {}
    for name, spec in data.items():
        top = str(name).split(".", 1)[0]
        if top == "env_kwargs":
            raise AgentError(f"{path}: {name!r}: env_kwargs are the task, not a hyperparameter; not tunable")
        if top not in keys:
            raise AgentError(f"{path}: {name!r} is not a hyperparameter of {algo} (allowed: {', '.join(sorted(keys))})")
        space[str(name)] = _check_entry(str(name), spec, str(path))
    return space


def candidates(spec: dict) -> list:
    """The values of an entry a check tries: its bounds, or every choice."""
    if spec["type"] == "categorical":
        ch = spec["choices"]
        return list(ch.values()) if isinstance(ch, dict) else list(ch)
    return [spec["low"], spec["high"]]


def check_against(space: dict[str, dict], hyperparams: dict, algo: str, where: str = "search space") -> None:
    """Refuse (one line) a search space whose values do not make a valid entry of the recipe
    ``hyperparameters``: each entry's bounds and choices are set one at a time and the result is
    parsed as a training would parse it, before any trial runs."""
    for name, spec in space.items():
        for v in candidates(spec):
            try:
                parse_recipe(apply(hyperparams, {name: v}), algo)
            except (AgentError, ValueError, TypeError) as e:
                raise AgentError(f"{where}: entry {short(name)} = {short(v)} does not fit the recipe: "
                                 f"{short_text(e)}") from None


def suggest(trial, space: dict[str, dict]) -> dict:
    """Sample every entry on an Optuna trial; returns {name: hyperparameter value}."""
    out = {}
    for name, s in space.items():
        if s["type"] == "categorical":
            ch = s["choices"]
            pick = trial.suggest_categorical(name, list(ch))
            out[name] = ch[pick] if isinstance(ch, dict) else pick
        elif s["type"] == "int":
            out[name] = trial.suggest_int(name, s["low"], s["high"], step=s.get("step") or 1, log=bool(s.get("log")))
        else:
            out[name] = trial.suggest_float(name, float(s["low"]), float(s["high"]), step=s.get("step"),
                                            log=bool(s.get("log")))
    return out


def values_of(params: dict, space: dict[str, dict]) -> dict:
    """Optuna's stored ``trial.params`` -> hyperparameter values (categorical names resolved)."""
    out = {}
    for name, v in params.items():
        ch = space.get(name, {}).get("choices")
        out[name] = ch[v] if isinstance(ch, dict) else v
    return out


def grid(space: dict[str, dict], where: str = "search space") -> dict[str, list]:
    """The grid of ``--sampler grid`` (Optuna's GridSampler search_space)."""
    out = {}
    for name, s in space.items():
        if s["type"] == "categorical":
            out[name] = list(s["choices"])
            continue
        if s.get("log") or (s["type"] == "float" and s.get("step") is None):
            raise AgentError(f"{where}: --sampler grid needs finite entries; {name!r} is a continuous {s['type']} "
                             "(give it a 'step', or make it categorical)")
        step = s.get("step") or 1
        n = int((s["high"] - s["low"]) / step + 1e-9) + 1
        vals = [s["low"] + k * step for k in range(n)]
        out[name] = [int(v) for v in vals] if s["type"] == "int" else [round(float(v), 12) for v in vals]
    return out


def _kwargs_string(d: dict) -> str:
    """A kwargs mapping in the zoo's ``"dict(k=v, ...)"`` form (classes of torch.nn as ``nn.Name``)."""
    import inspect

    def rep(v):
        return f"nn.{v.__name__}" if inspect.isclass(v) else repr(v)

    return "dict(" + ", ".join(f"{k}={rep(v)}" for k, v in d.items()) + ")"


def apply(hyperparams: dict, values: dict) -> dict:
    """A copy of a zoo-style hyperparameter entry with the sampled ``values`` set (dotted names inside
    their kwargs entry, which keeps its form: string stays string, mapping stays mapping)."""
    hp = dict(hyperparams)
    for name, v in values.items():
        if name == "action_param":  # a choice of action wrapper: affine, log_ratio or residual:<law>
            hp.pop("env_wrapper", None)
            wrappers = _action_wrapper_entry(v)
            if wrappers:
                hp["env_wrapper"] = wrappers
            continue
        if "." not in name:
            hp[name] = v
            continue
        top, sub = name.split(".", 1)
        raw = hp.get(top)
        if isinstance(raw, dict):
            hp[top] = {**raw, sub: v}
        else:
            hp[top] = _kwargs_string({**parse_kwargs_string(raw), sub: v})
    return hp


def _action_wrapper_entry(action_param: str) -> list:
    """The ``env_wrapper`` entry (rl-zoo3 format) of a sampled ``action_param``: ``affine`` (no
    wrapper), ``log_ratio`` or ``residual:<controller>`` (agents.learning.recipes.action_of_wrappers inverts it)."""
    if action_param in (None, "", "affine"):
        return []
    if action_param == "log_ratio":
        return ["torsioride_env.wrappers.LogRatioAction"]
    if str(action_param).startswith("residual:"):
        return [{"torsioride_env.wrappers.ResidualAction": {"base": action_param.split(":", 1)[1]}}]
    raise ValueError(f"action_param must be affine, log_ratio or residual:<controller>, got {action_param!r}")

