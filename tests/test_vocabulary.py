"""One metric vocabulary (torsioride_env.metrics) in every output: the TensorBoard tags, the CSV
columns and the JSON keys of a short SB3 run and of a short ES run are the same names."""

from __future__ import annotations

import glob
import json

import pandas as pd
import pytest

from torsioride_env import metrics

PPO = """TorsioRide-v0:
  n_timesteps: 128
  policy: MlpPolicy
  n_envs: 2
  env_kwargs: {obs_mode: sensors, episode_s: 1.0}
  n_steps: 32
  batch_size: 32
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[8])"
train.py:
  eval_freq: 64
  n_eval_episodes: 2
"""


def _scalar_tags(folder) -> set:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (ev,) = glob.glob(f"{folder}/events.out.tfevents.*")
    ea = EventAccumulator(ev)
    ea.Reload()
    return set(ea.Tags()["scalars"])


def _evaluated(run, tmp_path, name) -> dict:
    from agents.cli.evaluate import main

    js = tmp_path / f"{name}.json"
    assert main(["--axle", "rear", "--policy", str(run), "--episodes", "1", "--episode-s", "1",
                 "--controller", "passive", "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    return d["controllers"][d["config"]["policy_label"]]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from agents.cli.train import main as train
    from agents.learning.es import train as train_es

    d = tmp_path_factory.mktemp("vocab")
    (d / "ppo.yml").write_text(PPO)
    assert train(["--algo", "ppo", "--axle", "rear", "--hyperparams", str(d / "ppo.yml"), "--final-episodes", "1",
                  "--no-progress", "--out", str(d / "ppo")], prog="train.py") == 0
    hp = {"population": 2, "episode_s": 1.0, "taus": [0.3], "eval_every": 1, "norm_episodes": 2}
    train_es("rear", "unloaded", 0, d / "es", hp, timesteps=4 * 100 * 2, n_eval_episodes=2, progress=lambda m: None)
    return d


def test_tensorboard_tags_are_the_vocabulary_in_both_trainers(runs):
    want = {metrics.tag(k) for k in metrics.TRAINING_METRICS}
    sb3 = {t for t in _scalar_tags(runs / "ppo" / "tb" / "ppo_1") if t.startswith("eval/")}
    es = {t for t in _scalar_tags(runs / "es" / "tb" / "es_1") if t.startswith("eval/")}
    assert want <= sb3 and want <= es
    # no metric under two names: every eval/ tag besides SB3's own is a vocabulary tag
    own = {"eval/mean_reward", "eval/mean_ep_length", "eval/valid_change_pct"}
    assert sb3 - own == want and es - own == want
    for run, sub in (("ppo", "ppo_1"), ("es", "es_1")):
        prog = pd.read_csv(runs / run / "tb" / sub / "progress.csv")
        assert want <= set(prog.columns), run


def test_csv_columns_are_the_vocabulary_in_both_trainers(runs):
    want = [metrics.csv_column(k) for k in metrics.TRAINING_METRICS]
    for run in ("ppo", "es"):
        cols = list(pd.read_csv(runs / run / "eval_log.csv").columns)
        assert cols[-len(want):] == want, run
        log = pd.read_csv(runs / run / "eval_log.csv")
        assert (log["road_holding.dlc_rms [1]"] > 0).all() and (log["energy.damper_energy_J [J]"] > 0).all()


def test_json_keys_are_the_vocabulary_in_both_trainers(runs, tmp_path):
    for run in ("ppo", "es"):
        r = _evaluated(runs / run, tmp_path, run)
        missing = [m.name for m in metrics.METRICS if metrics.lookup(r, m.name) is None]
        assert not missing, (run, missing)
