"""evaluate.py --pareto (agents/benchmark/pareto.py), --cost and the agent's label."""

import json

import numpy as np
import pandas as pd
import pytest

from agents.benchmark.pareto import LEVELS
from agents.cli import evaluate as evaluate_cli
from agents.evaluation.episodes import policy_label
from torsioride_env import metrics


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    d = tmp_path_factory.mktemp("pareto")
    rc = evaluate_cli.main(["--axle", "rear", "--controller", "passive,skyhook", "--episodes", "2", "--episode-s", "1",
                            "--json", str(d / "j.json"), "--pareto", str(d / "p.png"), "--cost", "travel",
                            "--cost-limit", "0.0"])
    assert rc == 0
    return d


def test_pareto_writes_the_figure_and_the_numbers(swept):
    assert (swept / "p.png").stat().st_size > 10_000
    df = pd.read_csv(swept / "p.csv")
    const = df[df.kind == "constant"]
    assert len(const) == 15 and np.allclose(const["damping_factor"], LEVELS)
    assert LEVELS[0] == pytest.approx(0.1) and LEVELS[-1] == pytest.approx(10.0)
    ctrl = json.loads((swept / "j.json").read_text())["controllers"]
    assert set(df[df.kind == "controller"]["name"]) == set(ctrl)
    a8 = metrics.csv_column("A8")
    # constant damping at 1x nominal is the passive suspension: the same A(8) and tire load
    one = const[np.isclose(const["damping_factor"], 1.0)].iloc[0]
    assert one[a8] == pytest.approx(ctrl["passive"]["A8"], rel=1e-9)
    assert one[metrics.csv_column("road_holding.dlc_rms")] == pytest.approx(
        ctrl["passive"]["road_holding"]["dlc_rms"], rel=1e-9)
    # softer damping, more bar travel: the extremes of the sweep
    trav = const[metrics.csv_column("travel.rms_rad")].to_numpy()
    assert trav[0] > trav[7] > trav[-1]


def test_every_controller_has_every_metric_and_its_cost(swept):
    ctrl = json.loads((swept / "j.json").read_text())["controllers"]
    for name, r in ctrl.items():
        assert [m.name for m in metrics.METRICS if metrics.lookup(r, m.name) is None] == [], name
        c = r["cost"]  # a zero travel limit: every instant with any bar rotation costs
        assert c["name"] == "travel" and c["limit"] == 0.0 and not c["kept"] and c["episode_cost_mean"] > 0


def test_cost_options_are_checked(capsys):
    assert evaluate_cli.main(["--cost", "travel"]) == 2
    assert "--cost-limit" in capsys.readouterr().err
    assert evaluate_cli.main(["--label", "x"]) == 2
    assert "--policy" in capsys.readouterr().err


def test_agents_are_named_by_what_they_are():
    class A:
        axle, load, label = "both", "unloaded", None

    a = A()
    for spec, want in (("pretrained", "pretrained:both_unloaded"), ("pretrained:oracle", "pretrained:both_unloaded_oracle"),
                       ("runs/sac_s0", "sac_s0"), ("runs/sac_s0/best_model.zip", "sac_s0"), ("runs/lqg", "policy:lqg")):
        a.policy = spec
        assert policy_label(a, taken=("passive", "lqg")) == want
    a.label = "mine"
    assert policy_label(a) == "mine"
