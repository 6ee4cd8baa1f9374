"""Ship a trained agent as agents/pretrained/NAME: the median-validation seed of a set of runs.

    python -m agents.runs.ship both_unloaded runs/s8/sac_both_s0 runs/s8/sac_both_s1 ...   # picks the median seed
    python -m agents.runs.ship both_unloaded_scratch runs/s8/es_both_s*

Every run is ranked by its best validation result (the runs' own periodic evaluation on the
validation terrains 20 000 + k, never the evaluation terrains): SB3 runs by the best mean validation
reward of ``evaluations.npz``, ES runs (agents/learning/es.py) by ``best_valid_change_pct`` of their
config.json.  The run with the median rank (the lower middle for an even count) is copied:
its best policy (SB3: ``best_model.zip``, ``best_vecnormalize.json``; ES: ``best_policy.json``),
``config.json`` (with ``shipped``: the runs it was chosen from and their validation values) and
``eval_log.csv``.  Then agents/pretrained/SHA256SUMS is rewritten over every shipped file.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from agents.runs.errors import AgentError
from agents.runs.paths import PRETRAINED_DIR
from agents.runs.files import write_manifest


def validation_score(run: Path) -> float:
    """Higher is better: an SB3 run's best mean validation reward, an ES run's -best change %."""
    cfg = json.loads((run / "config.json").read_text())
    if cfg.get("algo") == "es":
        return -float(cfg["result"]["best_valid_change_pct"])
    ev = np.load(run / "evaluations.npz")
    return float(np.max(ev["results"].mean(axis=1)))


def median_run(runs: list[Path]) -> tuple[Path, list[tuple[str, float]]]:
    scores = [(r, validation_score(r)) for r in runs]
    ranked = sorted(scores, key=lambda x: x[1])
    return ranked[(len(ranked) - 1) // 2][0], [(str(r), s) for r, s in scores]


def _relative_recipe(cfg: dict) -> None:
    hp = cfg.get("hyperparams_file")
    if hp and "agents/hyperparams/" in hp:
        cfg["hyperparams_file"] = "agents/hyperparams/" + hp.split("agents/hyperparams/", 1)[1]
    cfg.pop("cwd", None)


def ship(name: str, runs: list[Path], dest_root: Path = PRETRAINED_DIR) -> Path:

    if not runs:
        raise AgentError("no run folders given")
    for r in runs:
        if not (r / "config.json").is_file():
            raise AgentError(f"{r} is not a run folder (no config.json)")
    best, scores = median_run(runs)
    cfg = json.loads((best / "config.json").read_text())
    files = ["best_policy.json"] if cfg.get("algo") == "es" else ["best_model.zip", "best_vecnormalize.json"]
    dest = dest_root / name
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for f in files + ["eval_log.csv"]:
        if not (best / f).is_file():
            raise AgentError(f"{best / f} is missing")
        shutil.copy2(best / f, dest / f)
    _relative_recipe(cfg)
    cfg["shipped"] = {"run": Path(best).name, "chosen": "median validation result of the runs below",
                      "validation_score": dict(scores),
                      "score": "SB3: best mean validation reward; ES: minus the best validation A(8) change %"}
    (dest / "config.json").write_text(json.dumps(cfg, indent=1, sort_keys=True) + "\n")
    write_manifest(dest_root)
    return dest


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.runs.ship", description=__doc__.split("\n\n")[0])
    p.add_argument("name", help="folder name under agents/pretrained (AXLE_LOAD[_VARIANT])")
    p.add_argument("runs", nargs="+", help="run folders (the seeds of one recipe)")
    a = p.parse_args(argv)
    try:
        dest = ship(a.name, [Path(r) for r in a.runs])
    except (AgentError, OSError, KeyError, ValueError) as e:
        print(f"agents.runs.ship: error: {e}", file=sys.stderr)
        return 2
    cfg = json.loads((dest / "config.json").read_text())
    print(f"shipped {cfg['shipped']['run']} as {dest}")
    for r, s in cfg["shipped"]["validation_score"].items():
        print(f"  {r}: {s:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
