"""Generalisation grid: perturbed parameters, nominal design, grid cells and JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.benchmark import grid as G
from agents.benchmark.suites import run_controllers
from agents.evaluation import design as D
from torsioride_env.params import PARAM_NAMES, load_params, perturbable_names, perturbed_params

SHORT = {"axle": "front", "episode_s": 0.2, "preroll_s": 0.0}


def test_perturbed_params_seeded_bounded_and_only_identified():
    p = load_params("unloaded")
    a = perturbed_params(p, np.random.default_rng(7))
    b = perturbed_params(p, np.random.default_rng(7))
    c = perturbed_params(p, np.random.default_rng(8))
    assert a == b and a != c
    names = perturbable_names("unloaded")
    assert "m_s" in names and "KTz_f" in names and "Ct_f" not in names and "L_f" not in names
    ratio = np.array([getattr(a, n) / getattr(p, n) for n in names])
    assert np.all(np.abs(ratio - 1) <= 0.15) and np.std(ratio) > 0.03  # spread, within +-15 %
    for n in set(PARAM_NAMES) - set(names):  # geometry, Ct, terrain, estimates: untouched
        assert getattr(a, n) == getattr(p, n), n
    with pytest.raises(ValueError, match="spread"):
        perturbed_params(p, np.random.default_rng(0), 1.5)


def test_env_params_seed_goes_through_the_params_layer():
    import gymnasium as gym

    import torsioride_env  # noqa: F401

    e0 = gym.make("TorsioRide-v0", axle="front")
    e1 = gym.make("TorsioRide-v0", axle="front", params_seed=3)
    want = perturbed_params(load_params("unloaded"), np.random.default_rng(3))
    assert e1.unwrapped.model.params == want and e0.unwrapped.model.params == load_params("unloaded")
    with pytest.raises(ValueError, match="params_seed"):
        gym.make("TorsioRide-v0", params_seed=-1)


@pytest.mark.parametrize("cell", [{"load": "loaded"}, {"params_seed": 2, "actuator_lag": 0.03}])
def test_model_based_baseline_gains_do_not_change_with_the_cell(cell):
    seeds = [10000]
    nominal = run_controllers(["clipped_lqr", "mixed"], dict(SHORT, obs_mode="state"), seeds)["controllers"]
    kw = dict(SHORT, obs_mode="state", **cell)
    ran = run_controllers(["clipped_lqr", "mixed"], kw, seeds)["controllers"]
    assert np.array_equal(ran["clipped_lqr"].K, nominal["clipped_lqr"].K)
    assert ran["mixed"].alpha == nominal["mixed"].alpha
    matched = run_controllers(["clipped_lqr"], kw, seeds, design="matched")["controllers"]["clipped_lqr"]
    assert not np.allclose(matched.K, nominal["clipped_lqr"].K, rtol=1e-3)  # the true cell's plant differs


def test_residual_base_law_designed_on_the_design_env():
    import gymnasium as gym

    import torsioride_env  # noqa: F401
    from agents.learning.policies import ActionMap
    from torsioride_env.control.lqr import ClippedLQR

    nom = gym.make("TorsioRide-v0", axle="front", obs_mode="state")
    loaded = gym.make("TorsioRide-v0", axle="front", obs_mode="state", load="loaded")
    amap = ActionMap("residual:clipped_lqr", loaded, design_env=nom)
    assert np.array_equal(amap.base.K, ClippedLQR(nom).K)
    assert not np.allclose(ActionMap("residual:clipped_lqr", loaded).base.K, amap.base.K, rtol=1e-3)


def test_design_kwargs_and_parse():
    kw = {"axle": "rear", "load": "loaded", "speed_kmh": 12.0, "actuator_lag": 0.03, "obs_mode": "state"}
    d = D.design_kwargs(kw)
    assert d["load"] == "unloaded" and d["speed_kmh"] == 5.0 and d["actuator_lag"] == 0.015
    assert d["axle"] == "rear" and d["obs_mode"] == "state" and d["params_seed"] is None
    assert D.design_kwargs(kw, "matched") == kw
    assert D.design_kwargs(kw, nominal={"load": "loaded"})["load"] == "loaded"  # a policy's training set-up
    assert D.parse_design("load=loaded,speed_kmh=8") == {"load": "loaded", "speed_kmh": 8.0}
    with pytest.raises(ValueError, match="KEY=VALUE"):
        D.parse_design("mass=3")


def test_grid_cells_default_file_and_errors(tmp_path):
    cells = G.read_cells("default")
    assert len(cells) >= 12 and len({json.dumps(c, sort_keys=True) for c in cells}) == len(cells)
    for key, values in (("speed_kmh", {3.0, 5.0, 8.0, 12.0}), ("load", {"unloaded", "loaded"}),
                        ("roughness", {0.5, 1.0, 2.0}), ("actuator_lag", {0.005, 0.015, 0.03})):
        assert {c[key] for c in cells} == values, key  # every level of every factor appears
    assert len(G.read_cells("full")) == 144
    f = tmp_path / "cells.yaml"
    f.write_text("- {speed_kmh: 8, lag_ms: 30}\n- {load: loaded}\n")
    assert G.read_cells(str(f)) == [{"speed_kmh": 8, "actuator_lag": 0.03}, {"load": "loaded"}]
    f.write_text("- {speed: 8}\n")
    with pytest.raises(ValueError, match="unknown keys"):
        G.read_cells(str(f))
    f.write_text("- {speed_kmh: 99}\n")
    with pytest.raises(ValueError, match="speed_kmh"):
        G.read_cells(str(f))


def test_grid_json_end_to_end(tmp_path):
    from agents.cli.evaluate import main

    f = tmp_path / "cells.json"
    f.write_text(json.dumps([{"load": "loaded"}, {"params_seed": 1, "lag_ms": 5}]))
    out = tmp_path / "g.json"
    assert main(["--axle", "front", "--controller", "skyhook", "--episodes", "2", "--episode-s", "0.5",
                 "--grid", str(f), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [g["cell"] for g in d["grid"]] == [{"load": "loaded"}, {"params_seed": 1, "actuator_lag": 0.005}]
    for g in d["grid"]:
        assert set(g["controllers"]) == {"passive", "skyhook"}
        r = g["controllers"]["skyhook"]
        assert len(r["per_terrain"]) == 2 and r["A8_ci"][0] <= r["A8"] <= r["A8_ci"][1]
        assert {"mean", "ci"} <= set(r["change_vs_passive"]) and r["gap_closed"] is None
    a, b = (g["controllers"]["passive"]["per_terrain"] for g in d["grid"])
    assert a != b  # the cells differ


def test_jobs_split_gives_the_same_numbers():
    from agents.benchmark.suites import _groups

    assert sorted(sum(_groups(["passive", "best_constant", "add", "mixed"], 2), [])) == [
        "add", "best_constant", "mixed", "passive"]
    assert _groups(["bound", "a", "b"], 2)[0] == ["bound"]  # the costly one alone
    kw = dict(SHORT, obs_mode="state")
    one = run_controllers(["passive", "add", "skyhook"], kw, [10000, 10001])
    two = run_controllers(["passive", "add", "skyhook"], kw, [10000, 10001], jobs=2)
    assert list(two["episodes"]) == ["passive", "add", "skyhook"]
    assert two["episodes"] == one["episodes"]


def test_grid_runs_a_policy_in_every_cell_against_lqg(tmp_path, capsys, monkeypatch):
    """--grid --policy: a policy at its passive start (an ES run whose best is the start) rides like
    passive in every cell, and its paired change against lqg is reported per cell."""
    from agents.cli.evaluate import main
    from agents.learning.es import train

    pol = tmp_path / "es"
    train("front", "unloaded", 0, pol, {"population": 2, "episode_s": 0.2, "taus": [0.3], "eval_every": 1,
                                         "norm_episodes": 2, "sigma": 1e-6, "learning_rate": 1e-9}, timesteps=80,
          n_eval_episodes=2,
          progress=lambda m: None)
    f = tmp_path / "cells.json"
    f.write_text(json.dumps([{"speed_kmh": 8.0}, {"lag_ms": 30, "load": "loaded"}]))
    out = tmp_path / "g.json"
    # as a shipped agent: a cell that changes the load runs the evaluation's agent (front_unloaded_x)
    from agents.runs import paths as policy_paths

    pre = tmp_path / "pre"
    (pre / "front_unloaded_x").mkdir(parents=True)
    for name in ("best_policy.json", "config.json"):
        (pre / "front_unloaded_x" / name).write_bytes((pol / name).read_bytes())
    from agents.runs.files import write_manifest

    write_manifest(pre)
    monkeypatch.setattr(policy_paths, "PRETRAINED_DIR", pre)
    assert main(["--axle", "front", "--controller", "passive,lqg", "--policy", "pretrained:x", "--episodes", "2",
                 "--episode-s", "0.5", "--grid", str(f), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "policy against lqg, paired per cell" in text and "of 2 cells" in text
    d = json.loads(out.read_text())
    assert d["config"]["policy"] == "pretrained:x"
    for g in d["grid"]:
        c = g["controllers"]
        assert set(c) == {"passive", "lqg", "policy"}
        np.testing.assert_allclose(c["policy"]["per_terrain"], c["passive"]["per_terrain"], rtol=1e-6)
        v = g["policy_vs"]
        assert v["reference"] == "lqg" and v["verdict"] in ("beats", "tie", "worse")
        want = 100 * (np.array(c["policy"]["per_terrain"]) / np.array(c["lqg"]["per_terrain"]) - 1)
        assert v["mean"] == pytest.approx(want.mean())
