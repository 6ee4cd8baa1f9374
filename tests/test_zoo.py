"""The shipped hyperparameter files load in rl-zoo3 unchanged, with the meaning train.py gives them."""

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import torsioride_env
from agents.learning.recipes import HYPERPARAMS_DIR, load_hyperparams, split_hyperparams

FILES = sorted(HYPERPARAMS_DIR.glob("*.yml"))
ROOT = Path(__file__).resolve().parents[1]


def _algo(path: Path) -> str:
    return path.stem.split("_")[0]


def _zoo_params(algo: str) -> list[str]:
    """Command-line overrides (-params) that shorten a run: fewer vehicles, learning after 100 steps."""
    if algo == "ppo":
        return ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1"]
    return ["n_envs:2", "learning_starts:100", "buffer_size:1000", "batch_size:64"]


def test_files_are_zoo_format():
    """rl-zoo3's keys only in the env id's entry: env_kwargs a mapping, the action wrapper as
    env_wrapper, callbacks as callback; train.py's extra settings in the 'train.py' section."""
    from rl_zoo3.utils import get_callback_list, get_wrapper_class

    assert len(FILES) >= 7
    for f in FILES:
        data = yaml.safe_load(f.read_text())
        assert set(data) == {"TorsioRide-v0", "train.py", *torsioride_env.TASKS}, f
        assert all(data[t] == data["TorsioRide-v0"] for t in torsioride_env.TASKS), f  # one recipe, every task id
        entry = data["TorsioRide-v0"]
        assert isinstance(entry["env_kwargs"], dict), f
        assert not {"action_param", "residual_span", "eval_freq", "n_eval_episodes", "actor_delay"} & set(entry), f
        assert get_wrapper_class(entry) is not None, f  # every shipped recipe has an action wrapper
        assert len(get_callback_list(entry)) == len(entry.get("callback", [])), f


def test_zoo_and_train_py_read_the_same_action():
    """The zoo's wrapper (from env_wrapper, on one env) and train.py's action map (from the same
    file) give the same environment action for the same agent output and observation."""
    import gymnasium as gym
    from rl_zoo3.utils import get_wrapper_class

    from agents.learning.policies import ActionMap

    rng = np.random.default_rng(0)
    for f in FILES:
        entry = yaml.safe_load(f.read_text())["TorsioRide-v0"]
        _, run = split_hyperparams(load_hyperparams(_algo(f), f), _algo(f))
        assert run["env_kwargs"] == entry["env_kwargs"], f
        env = get_wrapper_class(entry)(gym.make("TorsioRide-v0", **entry["env_kwargs"]))
        obs, _ = env.reset(seed=1)
        amap = ActionMap(run["action_param"], env.unwrapped, residual_span=run["residual_span"])
        for _ in range(3):
            u = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            np.testing.assert_allclose(env.action(u), amap(u, obs), atol=1e-6, err_msg=str(f))
            obs, *_ = env.step(u)


RUNNER = textwrap.dedent("""
    import sys, time
    from rl_zoo3.train import train
    for algo, conf, params in CASES:
        for extra in ([], ["-params", *params]):
            t0 = time.time()
            # the documented command as written (`-n 2000`; logs/ in the working directory), then a short
            # run whose settings let the algorithm take gradient steps within a few hundred steps
            sys.argv = ["rl_zoo3.train", "--algo", algo, "--env", "TorsioRide-v0", "--gym-packages", "torsioride_env",
                        "-conf", conf, "-n", "2000" if not extra else "400", *extra]
            train()
            print(f"ZOO-OK {conf} {'as written' if not extra else 'short'} {time.time() - t0:.1f} s", flush=True)
""")


@pytest.mark.ecosystem
def test_rl_zoo3_trains_every_shipped_file(tmp_path):
    """``python -m rl_zoo3.train --algo ALGO --env TorsioRide-v0 --gym-packages torsioride_env -conf
    FILE -n 2000`` exits 0 for every shipped file, as written: no --eval-env-kwargs, since every
    shipped recipe is on TorsioRide-v0's default track (sensors), the one rl-zoo3 2.9.2 gives
    its evaluation env.  rl-zoo3's own train() runs in one subprocess (the imports are paid
    once), each file twice: the command as written, and a run of 400 steps with shortened
    settings in which the algorithm takes gradient steps (2000 steps are below the recipes'
    learning_starts); each run saves its model and records the action wrapper it used."""
    pytest.importorskip("rl_zoo3")
    cases = [(_algo(f), str(f), _zoo_params(_algo(f))) for f in FILES]
    code = f"CASES = {cases!r}\n" + RUNNER
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=1200)
    wall = time.time() - t0
    ok = [ln for ln in proc.stdout.splitlines() if ln.startswith("ZOO-OK")]
    assert proc.returncode == 0, (proc.stderr[-3000:], ok)
    assert len(ok) == 2 * len(FILES), ok
    for algo, conf, *_ in cases:
        runs = sorted((tmp_path / "logs" / algo).glob("TorsioRide-v0_*"))
        assert runs, conf
        saved = [(r / "TorsioRide-v0" / "config.yml").read_text() for r in runs]  # an OrderedDict dump
        assert all("env_wrapper" in s and "torsioride_env.wrappers." in s for s in saved), conf
        assert all((r / "TorsioRide-v0.zip").is_file() for r in runs), conf
    print(f"rl-zoo3 on {len(FILES)} files: {wall:.0f} s;", "; ".join(ok))


def test_shipped_recipes_are_on_the_default_track():
    """rl-zoo3 builds its evaluation env without the file's env_kwargs (above): a shipped recipe
    must run on TorsioRide-v0's default observation (sensors); the oracle-state recipes live in
    oracle/ (docs/agents.md)."""
    import gymnasium as gym

    default = gym.spec("TorsioRide-v0").kwargs.get("obs_mode", "sensors")
    for f in FILES:
        kw = yaml.safe_load(f.read_text())["TorsioRide-v0"].get("env_kwargs") or {}
        assert kw.get("obs_mode", default) == default == "sensors", f
    oracle = sorted((HYPERPARAMS_DIR / "oracle").glob("*.yml"))
    assert oracle and all(yaml.safe_load(f.read_text())["TorsioRide-v0"]["env_kwargs"]["obs_mode"] == "state"
                          for f in oracle)


def test_old_and_misplaced_keys_refused_in_files(tmp_path):
    """A file must load in rl-zoo3 too: the old keys, eval settings inside the entry and string
    env_kwargs are refused with one line giving the spelling that does; the config.json of an
    older run (the shipped agents') is still read, to the same wrappers and callbacks."""
    import json

    from agents.runs.errors import AgentError
    from agents.runs.paths import PRETRAINED_DIR

    base = (HYPERPARAMS_DIR / "oracle" / "sac_clipped_start.yml").read_text()
    for extra, msg in (("  action_param: log_ratio\n", "env_wrapper"), ("  actor_delay: 5\n", "ActorStepSize"),
                       ("  eval_freq: 5\n", "'train.py' section"), ("  env_kwargs: \"{'a': 1}\"\n", "mapping")):
        text = base.replace("TorsioRide-v0: &recipe\n", "TorsioRide-v0: &recipe\n" + extra)
        if "env_kwargs" in extra:
            text = text.replace("  env_kwargs: {obs_mode: state}\n", "")
        f = tmp_path / "x.yml"
        f.write_text(text)
        with pytest.raises(AgentError, match=msg):
            load_hyperparams("sac", f)
    cfg = json.loads((PRETRAINED_DIR / "both_loaded_oracle" / "config.json").read_text())
    assert "actor_delay" in cfg["hyperparams"]  # an old record
    _, run = split_hyperparams(cfg["hyperparams"], "sac")
    new = split_hyperparams(load_hyperparams("sac", HYPERPARAMS_DIR / "oracle" / "sac_clipped_start.yml"), "sac")[1]
    assert (run["action_param"], run["residual_span"], run["callback"]) == \
        (new["action_param"], new["residual_span"], new["callback"])


@pytest.mark.ecosystem
def test_rl_zoo3_enjoy_and_record_video_run_a_model_of_a_shipped_recipe(tmp_path):
    """rl-zoo3's other verbs on a model trained from agents/hyperparams/sac.yml: ``python -m
    rl_zoo3.enjoy ... --gym-packages torsioride_env -n 10 --no-render`` exits 0, and
    ``python -m torsioride_env.zoo record_video`` (record_video has no --gym-packages) writes an MP4."""
    pytest.importorskip("rl_zoo3")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    common = ["--algo", "sac", "--env", "TorsioRide-v0", "-f", "logs"]

    def run(*argv):
        p = subprocess.run([sys.executable, "-m", *argv], cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=900)
        assert p.returncode == 0, (argv[0], p.stdout[-2000:], p.stderr[-3000:])
        return p

    run("rl_zoo3.train", *common, "--gym-packages", "torsioride_env", "-conf", str(HYPERPARAMS_DIR / "sac.yml"),
        "-n", "300")
    p = run("rl_zoo3.enjoy", *common, "--gym-packages", "torsioride_env", "-n", "10", "--no-render")
    assert "TorsioRide-v0.zip" in p.stdout
    pytest.importorskip("moviepy")
    run("torsioride_env.zoo", "record_video", *common, "-n", "20", "-o", "videos")
    (video,) = (tmp_path / "videos").glob("*.mp4")
    assert video.stat().st_size > 1000
    assert subprocess.run([sys.executable, "-m", "torsioride_env.zoo", "nonsense"], env=env, cwd=tmp_path,
                          capture_output=True).returncode == 2
