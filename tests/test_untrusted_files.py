"""Values read from files name only registered things, and bad files give one short line.

A run folder's config.json, a recipe, an Optuna trial's attributes and a grid file may name a
residual's base law only from the controller registry and callbacks only from
``agents.learning.callbacks``; a module named by such a value is never imported (the probe
module below writes a marker file when it is).  YAML input is size-limited, its aliases capped,
and every error line shows a bounded part of the input.
"""

from __future__ import annotations

import json
import sys
import textwrap

import pytest
import yaml

from torsioride_env.checks import ECHO_CHARS, MAX_LINE

TINY = {"n_timesteps": 64, "policy": "MlpPolicy", "n_envs": 1, "normalize": False,
        "env_kwargs": {"obs_mode": "state", "episode_s": 1.0}, "learning_rate": 0.001, "buffer_size": 500,
        "batch_size": 16, "learning_starts": 1000, "policy_kwargs": "dict(net_arch=[8])"}


@pytest.fixture
def probe(tmp_path, monkeypatch):
    """A module ``torsioride_probe`` on sys.path whose import writes ``marker`` (returned)."""
    marker = tmp_path / "imported"
    (tmp_path / "torsioride_probe.py").write_text(textwrap.dedent(f"""
        open({str(marker)!r}, "w").write("imported")
        def factory(env):
            open({str(marker)!r}, "w").write("called")
            return lambda obs: obs[..., :4] * 0
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "torsioride_probe", raising=False)
    return marker


def cli(main, args, capsys, prog):
    rc = main([str(a) for a in args], prog=prog)
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    return rc, lines


def train(args, capsys):
    from agents.cli.train import main

    return cli(main, args, capsys, "train.py")


def evaluate(args, capsys):
    from agents.cli.evaluate import main

    return cli(main, args, capsys, "evaluate.py")


def fake_run(folder, action_param="affine", hyperparams=None):
    """A run folder that --resume accepts up to building its environments (config.json format 2,
    a model.zip placeholder, progress.json)."""
    folder.mkdir()
    cfg = {"algo": "sac", "axle": "both", "load": "unloaded", "env_id": "TorsioRide-v0", "format": 2,
           "env_kwargs": {"axle": "both", "load": "unloaded", "obs_mode": "state", "episode_s": 1.0},
           "hyperparams": hyperparams or dict(TINY), "seed": 0, "history": [], "n_envs": 1, "timesteps": 64,
           "eval_freq": 64, "n_eval_episodes": 1, "frame_stack": 1, "action_param": action_param, "spaces": {}}
    (folder / "config.json").write_text(json.dumps(cfg))
    (folder / "model.zip").write_bytes(b"placeholder")
    (folder / "progress.json").write_text(json.dumps({"num_timesteps": 0, "target_timesteps": 64,
                                                      "best_mean_reward": 0.0, "complete": False}))
    return folder


def test_config_json_residual_base_imports_nothing(tmp_path, probe, capsys):
    """config.json ``action_param: residual:MODULE:factory``: refused in one line naming the registry's
    controllers; the module is not imported."""
    run = fake_run(tmp_path / "run", "residual:torsioride_probe:factory")
    rc, lines = train(["--resume", run, "--timesteps", 8, "--no-progress"], capsys)
    assert rc == 2 and len(lines) == 1, lines
    assert "torsioride_probe" in lines[0] and "lqg" in lines[0] and "registry" in lines[0]
    assert not probe.exists()
    run = fake_run(tmp_path / "run2", "residual:builtins:print")
    rc, lines = train(["--resume", run, "--timesteps", 8, "--no-progress"], capsys)
    assert rc == 2 and len(lines) == 1 and "builtins:print" in lines[0]


def test_recipe_residual_base_imports_nothing(tmp_path, probe, capsys):
    """A recipe's ``ResidualAction: {base: 'module:factory'}`` is refused before anything is built."""
    rec = dict(TINY, env_wrapper=[{"torsioride_env.wrappers.ResidualAction": {"base": "torsioride_probe:factory"}}])
    f = tmp_path / "r.yml"
    f.write_text(yaml.safe_dump({"TorsioRide-v0": rec}))
    rc, lines = train(["--hyperparams", f, "--out", tmp_path / "out", "--no-progress"], capsys)
    assert rc == 2 and len(lines) == 1 and "not a controller of the registry" in lines[0], lines
    assert not probe.exists() and not (tmp_path / "out" / "config.json").exists()


def test_resume_config_callback_imports_nothing(tmp_path, probe, capsys):
    """A run folder's recipe naming a callback outside agents.learning.callbacks is refused."""
    hp = dict(TINY, callback=[{"torsioride_probe.Anything": {}}])
    run = fake_run(tmp_path / "run", hyperparams=hp)
    rc, lines = train(["--resume", run, "--timesteps", 8, "--no-progress"], capsys)
    assert rc == 2 and len(lines) == 1 and "agents.learning.callbacks.InitActorOutput" in lines[0], lines
    assert not probe.exists()


def test_recipe_callback_writes_nothing_elsewhere(tmp_path, capsys):
    """SB3's CheckpointCallback with a path outside the run folder: refused, nothing written there."""
    elsewhere = tmp_path / "elsewhere"
    rec = dict(TINY, callback=[{"stable_baselines3.common.callbacks.CheckpointCallback":
                                {"save_freq": 1, "save_path": str(elsewhere)}}])
    f = tmp_path / "r.yml"
    f.write_text(yaml.safe_dump({"TorsioRide-v0": rec}))
    rc, lines = train(["--hyperparams", f, "--out", tmp_path / "out", "--timesteps", 16, "--final-episodes", 1,
                       "--no-progress"], capsys)
    assert rc == 2 and len(lines) == 1 and "CheckpointCallback" in lines[0] and "allowed" in lines[0], lines
    assert not elsewhere.exists()


def test_trial_attributes_import_nothing(tmp_path, probe, capsys):
    """``train.py --trial-id`` from a shared storage: the trial's recorded hyperparameters go through
    the same checks (a base law outside the registry is refused, the module is not imported)."""
    optuna = pytest.importorskip("optuna")
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    journal = tmp_path / "j.log"
    study = optuna.create_study(storage=JournalStorage(JournalFileBackend(str(journal))), study_name="s")
    trial = study.ask()
    hp = dict(TINY, env_wrapper=[{"torsioride_env.wrappers.ResidualAction": {"base": "torsioride_probe:factory"}}])
    for k, v in {"hyperparams": hp, "algo": "sac", "env": {"axle": "both", "load": "unloaded", "speed_kmh": None,
                                                           "episode_s": 1.0}}.items():
        trial.set_user_attr(k, v)
    study.tell(trial, 1.0)
    rc, lines = train(["--storage", journal, "--study-name", "s", "--trial-id", 0, "--out", tmp_path / "t",
                       "--no-progress"], capsys)
    assert rc != 0 and any("not a controller of the registry" in ln for ln in lines), lines
    assert not probe.exists()


def test_python_callers_keep_module_factory(probe):
    """The Python API still resolves ``module:factory`` (documented as the callers' own choice)."""
    import gymnasium as gym

    from torsioride_env.wrappers import ResidualAction

    env = ResidualAction(gym.make("TorsioRide-v0", obs_mode="state"), base="torsioride_probe:factory")
    assert probe.read_text() == "called"
    env.close()


# ------------------------------------------------------------------------- bounded YAML, one line
BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n" for p, c in zip("abcdefgh", "bcdefghi"))


def test_alias_bomb_grid_one_short_line(tmp_path, capsys):
    """A 10-line alias YAML (9**9 values once expanded) given to --grid: one short error line."""
    f = tmp_path / "bomb.yml"
    f.write_text(BOMB + "cells: *i\n")
    rc, lines = evaluate(["--grid", f, "--controller", "passive", "--episodes", 1], capsys)
    assert rc == 2 and len(lines) == 1 and len(lines[0]) < 400 and "expands" in lines[0], lines


def test_alias_bomb_recipe_one_short_line(tmp_path, capsys):
    """A small --hyperparams file whose aliases expand enormously: one short error line."""
    f = tmp_path / "bomb.yml"
    f.write_text(BOMB + "TorsioRide-v0: {n_timesteps: 64, env_kwargs: *i}\n")
    assert f.stat().st_size < 500
    rc, lines = train(["--hyperparams", f, "--out", tmp_path / "out", "--no-progress"], capsys)
    assert rc == 2 and len(lines) == 1 and len(lines[0]) < 400, lines


@pytest.mark.parametrize("name, text", [
    ("syntax.yml", "cells: [ {speed_kmh: 5\n"),
    ("tag.yml", "- !!python/object/apply:os.system ['echo hi']\n"),
    ("deep.json", "[" * 100_000 + "]" * 100_000),
    ("kind.yml", "- {speed_kmh: [1, 2]}\n"),
])
def test_malformed_grid_files_one_line(tmp_path, capsys, name, text):
    """--grid: YAML syntax errors, python tags, deep nesting and values of the wrong kind: one line."""
    f = tmp_path / name
    f.write_text(text)
    rc, lines = evaluate(["--grid", f, "--controller", "passive", "--episodes", 1], capsys)
    assert rc == 2 and len(lines) == 1 and "Traceback" not in lines[0], lines
    assert str(f) in lines[0] or name in lines[0]


def test_long_input_echo_bounded(tmp_path, capsys):
    """A long value in a recipe is echoed with at most about ECHO_CHARS characters."""
    f = tmp_path / "long.yml"
    f.write_text(yaml.safe_dump({"TorsioRide-v0": dict(TINY, env_kwargs="x" * 100_000)}))
    rc, lines = train(["--hyperparams", f, "--out", tmp_path / "out", "--no-progress"], capsys)
    assert rc == 2 and len(lines) == 1 and len(lines[0]) < 2 * ECHO_CHARS + 300 < MAX_LINE, lines
