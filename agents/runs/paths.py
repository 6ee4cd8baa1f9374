"""Where a ``--policy`` lives: run folders, model archives and the shipped agents (agents/pretrained)."""

from __future__ import annotations

from pathlib import Path

from agents.runs.errors import AgentError
from agents.runs.files import RunFileError, read_json

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"


def _find_vecnormalize(folder: Path, stem: str) -> Path | None:
    prefix = "best_" if stem == "best_model" else ""
    for name in (f"{prefix}vecnormalize.json", "vecnormalize.json", f"{prefix}vecnormalize.pkl", "vecnormalize.pkl"):
        if (folder / name).exists():
            return folder / name
    return None


#: the files of a linear (evolution-strategies) policy folder, agents/learning/es.py: the best, then the last
LINEAR_POLICY_FILES = ("best_policy.json", "policy.json")


def linear_policy_file(path: str, axle: str, load: str) -> Path | None:
    """The policy file of ``--policy PATH|pretrained[:VARIANT]`` when it names a linear policy
    (a folder holding ``best_policy.json`` / ``policy.json`` and no SB3 archive, or such a file); else None."""
    p = _pretrained_dir(path, axle, load) if _is_pretrained(path) else Path(path)
    if p.is_file() and p.suffix == ".json":
        return p
    if p.is_dir() and not any((p / f"{stem}.zip").exists() for stem in ("best_model", "model")):
        for name in LINEAR_POLICY_FILES:
            if (p / name).is_file():
                return p / name
    return None


def _is_pretrained(path: str) -> bool:
    return path == "pretrained" or path.startswith("pretrained:")


def _pretrained_dir(path: str, axle: str, load: str) -> Path:
    variant = path.partition(":")[2]
    p = PRETRAINED_DIR / (f"{axle}_{load}" + (f"_{variant}" if variant else ""))
    if not p.exists():
        have = sorted(q.name for q in PRETRAINED_DIR.iterdir() if q.is_dir())
        raise AgentError(f"no pretrained agent {path!r} for axle={axle!r}, load={load!r} (expected {p}; "
                         f"shipped: {', '.join(have)})")
    return p


def resolve_policy_path(path: str, axle: str, load: str) -> tuple[Path, Path | None, Path | None]:
    """(model.zip, normalisation file or None, config.json or None) of ``--policy PATH|pretrained[:VARIANT]``
    (``pretrained``: agents/pretrained/AXLE_LOAD; ``pretrained:VARIANT``: AXLE_LOAD_VARIANT)."""
    if _is_pretrained(path):
        p = _pretrained_dir(path, axle, load)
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
    cfg = zp.parent / "config.json"
    return zp, _find_vecnormalize(zp.parent, zp.stem), (cfg if cfg.exists() else None)


def read_policy_config(cfg_path: Path | None) -> dict:

    if cfg_path is None:
        return {}
    try:
        cfg = read_json(cfg_path, "policy configuration")
    except RunFileError as e:
        raise AgentError(str(e)) from None
    if not isinstance(cfg, dict):
        raise AgentError(f"corrupt policy configuration {cfg_path}: not a JSON object")
    return cfg
