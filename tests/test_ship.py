"""agents.runs.ship: the median-validation seed of a set of runs goes to agents/pretrained, with its manifest."""

import json

import numpy as np
import pytest

from agents.runs.errors import AgentError
from agents.runs.files import read_manifest
from agents.runs.ship import median_run, ship


def _es_run(folder, change):
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"algo": "es", "result": {"best_valid_change_pct": change},
                                                    "hyperparams_file": "/x/y/agents/hyperparams/es/es.yml",
                                                    "cwd": "/x/y"}))
    (folder / "best_policy.json").write_text(json.dumps({"change": change}))
    (folder / "eval_log.csv").write_text("iteration\n")
    return folder


def _sb3_run(folder, returns):
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"algo": "sac"}))
    np.savez(folder / "evaluations.npz", results=np.array(returns, float))
    for f in ("best_model.zip", "best_vecnormalize.json", "eval_log.csv"):
        (folder / f).write_text(f)
    return folder


def test_median_of_es_and_sb3_runs(tmp_path):
    es = [_es_run(tmp_path / f"es{i}", c) for i, c in enumerate([-3.0, -5.0, -1.0, -4.0, -2.0])]
    assert median_run(es)[0] == es[0]  # -3 % is the median of the five
    sb = [_sb3_run(tmp_path / f"sb{i}", r) for i, r in enumerate([[[-10, -12], [-9, -9]], [[-8, -8]], [[-20, -20]]])]
    # best mean validation return: -9, -8, -20: the median is the first run
    assert median_run(sb)[0] == sb[0]
    assert median_run(sb[:2])[0] == sb[0]  # an even count: the lower middle


def test_ship_copies_the_policy_and_rewrites_the_manifest(tmp_path):
    runs = [_es_run(tmp_path / f"es{i}", c) for i, c in enumerate([-3.0, -5.0, -1.0])]
    root = tmp_path / "pretrained"
    dest = ship("rear_unloaded_scratch", runs, root)
    assert sorted(p.name for p in dest.iterdir()) == ["best_policy.json", "config.json", "eval_log.csv"]
    cfg = json.loads((dest / "config.json").read_text())
    assert cfg["hyperparams_file"] == "agents/hyperparams/es/es.yml" and "cwd" not in cfg
    assert cfg["shipped"]["run"] == "es0" and len(cfg["shipped"]["validation_score"]) == 3
    assert set(read_manifest(root)) == {f"rear_unloaded_scratch/{n}" for n in
                                        ("best_policy.json", "config.json", "eval_log.csv")}
    with pytest.raises(AgentError):
        ship("x", [tmp_path / "nothing"], root)
