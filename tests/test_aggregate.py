"""Aggregate over training seeds: evaluate.py --runs ... --aggregate (agents/benchmark/aggregate.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.benchmark import aggregate as A

ROOT = Path(__file__).resolve().parents[1]


def _synthetic(seed=0, T=16, R=5):
    rng = np.random.default_rng(seed)
    passive = 1.2 * np.exp(rng.normal(0.0, 0.08, T))  # per-terrain spread of +-8 %
    base = passive * 0.96
    noise = lambda: np.exp(rng.normal(0.0, 0.004, (R, T)))  # noqa: E731 - seed-to-seed spread
    return {"passive": passive[None], "base": base[None], "good": base * 0.98 * noise(),
            "same": base * noise()}


def test_aggregate_statistics_on_synthetic_runs():
    per = _synthetic()
    res = A.aggregate(per, {}, baseline="base", reps=2000)
    g = res["groups"]
    for n, want in (("base", -4.0), ("good", -100 * (1 - 0.96 * 0.98)), ("same", -4.0)):
        ch = g[n]["change_vs_passive_pct"]
        assert ch["ci"][0] <= ch["mean"] <= ch["ci"][1] and abs(ch["mean"] - want) < 0.3, (n, ch)
    assert g["good"]["change_vs_baseline_pct"]["ci"][1] < 0  # 2 % better on every terrain: beats
    lo, hi = g["same"]["change_vs_baseline_pct"]["ci"]
    assert lo < 0 < hi  # same distribution: a tie
    poi = res["aggregate"]["probability_of_improvement"]
    assert poi["good"]["value"] > 0.95 and poi["good"]["baseline"] == "base"
    assert 0.2 < poi["same"]["value"] < 0.8
    iqm = res["aggregate"]["iqm"]["good"]
    assert iqm["ci"][0] <= iqm["value"] <= iqm["ci"][1] and iqm["runs"] == 5
    assert A.aggregate(per, {}, baseline="base", reps=2000) == res  # seeded
    with pytest.raises(ValueError, match="baseline"):
        A.aggregate(per, {}, baseline="nope", reps=100)


def test_group_names_and_globs(tmp_path):
    assert A.group_name("runs/sac_both_s*") == ("sac_both", "runs/sac_both_s*")
    assert A.group_name("td3=runs/x_*") == ("td3", "runs/x_*")
    with pytest.raises(ValueError, match="matches no run folder"):
        A.expand_runs([str(tmp_path / "none_*")])
    (tmp_path / "a_s0").mkdir()
    (tmp_path / "a_s0" / "config.json").write_text("{}")
    (tmp_path / "a_s1").mkdir()  # no config.json: not a run
    assert A.expand_runs([str(tmp_path / "a_s*")]) == {"a": [tmp_path / "a_s0"]}


def test_aggregate_cli_real_runs_and_evaluation_jsons(tmp_path):
    """The real path, cheaply: the shipped front agent as a run folder, and the JSON that
    evaluate.py --policy writes for it, aggregated with a built-in baseline."""
    from agents.cli.evaluate import main

    short = ["--axle", "front", "--episodes", "2", "--episode-s", "0.5"]
    pre = ROOT / "agents" / "pretrained" / "front_unloaded"
    ev = tmp_path / "evals"
    ev.mkdir()
    assert main(short + ["--policy", str(pre), "--json", str(ev / "s0.json")]) == 0
    out = tmp_path / "agg.json"
    assert main(short + ["--runs", f"pre={pre}", "--runs", f"js={ev}/*.json", "--controller", "skyhook",
                         "--aggregate", "--baseline", "skyhook", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    g = d["groups"]
    assert set(g) == {"passive", "skyhook", "pre", "js"}
    assert np.allclose(g["pre"]["per_terrain"], g["js"]["per_terrain"], rtol=1e-9)  # same policy, same terrains
    assert len(g["pre"]["per_terrain"][0]) == 2 and d["config"]["terrain_seeds"] == [10000, 10001]
    assert {"iqm", "mean", "probability_of_improvement"} <= set(d["aggregate"])
    assert g["pre"]["change_vs_baseline_pct"]["baseline"] == "skyhook"
    # evaluated elsewhere on other terrains: refused with one line
    assert main(["--axle", "front", "--episodes", "3", "--episode-s", "0.5", "--runs", f"{ev}/*.json",
                 "--aggregate"]) == 2


def test_vectorised_stratified_bootstrap_matches_rliable():
    """agents.evaluation.stats.aggregate_runs' intervals = rliable's get_interval_estimates (Monte Carlo tolerance)."""
    import warnings

    from rliable import library as rly
    from rliable import metrics

    from agents.evaluation import stats

    rng = np.random.default_rng(9)
    x, y = rng.normal(0.1, 0.05, (4, 6)), rng.normal(0.08, 0.05, (4, 6))
    ours = stats.aggregate_runs({"x": x, "y": y}, np.random.default_rng(1), baseline="y", reps=4000)
    np.random.seed(3)  # rliable 1.2 draws its indices from numpy's global generator
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pt, ci = rly.get_interval_estimates({"x": x}, lambda a: np.array([metrics.aggregate_iqm(a)]), reps=2000,
                                            random_state=np.random.RandomState(3))
        ppt, pci = rly.get_interval_estimates({"xy": (x, y)}, metrics.probability_of_improvement, reps=500,
                                              random_state=np.random.RandomState(3))
    assert ours["iqm"]["x"]["value"] == pytest.approx(pt["x"][0], abs=1e-12)
    assert np.allclose(ours["iqm"]["x"]["ci"], ci["x"][:, 0], atol=0.006)  # spread of x / sqrt(runs) ~ 0.025
    poi = ours["probability_of_improvement"]["x"]
    assert poi["value"] == pytest.approx(float(np.ravel(ppt["xy"])[0]), abs=1e-12)
    assert np.allclose(poi["ci"], np.ravel(pci["xy"]), atol=0.05)
