"""Tuning on shared storage, several seeds, ride metrics in the logs.

Trials take seconds: PPO on the native vector env, 4 vehicles, 1-s episodes, 256 steps, an
evaluation every 64 steps on 2 validation terrains.  The search space is chosen so that the
median pruner must prune: ``action_param`` affine (agent output 0 = mid-range damping) against
log_ratio (0 = the passive damping), whose validation A(8) at the first evaluation (before any
update: the same seed gives the same initial network) differ by ~10 %; the sampler seed is
picked so that trials 0 and 1 draw log_ratio and trial 2 affine.  Trial 2 starts when a worker
is done with trial 0 or 1: then a complete log_ratio trial (or a pruned one) exists.
"""

from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from agents.learning.recipes import action_of_wrappers

ROOT = Path(__file__).resolve().parents[1]
BASE = """TorsioRide-v0:
  n_timesteps: 256
  policy: MlpPolicy
  n_envs: 4
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {obs_mode: sensors, episode_s: 1.0}
  n_steps: 32
  batch_size: 64
  n_epochs: 2
  learning_rate: 0.001
  gamma: 0.9
  policy_kwargs: "dict(net_arch=[16, 16])"
train.py:
  eval_freq: 64
  n_eval_episodes: 2
"""
SEARCH = """action_param: {type: categorical, choices: [affine, log_ratio]}
learning_rate: {type: float, low: 1.0e-4, high: 1.0e-2, log: true}
"""
N_TRIALS = 4


def sampler_seed() -> int:
    """A --seed whose trials 0 and 1 draw log_ratio and trial 2 affine (tuning.trial_seed: trial k's
    random draw depends on (seed, k) only, whichever worker takes it)."""
    import optuna

    from agents.learning.tuning import trial_seed

    optuna.logging.set_verbosity(optuna.logging.WARNING)

    def draw(seed, k):
        st = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=trial_seed(seed, k)))
        return st.ask().suggest_categorical("action_param", ["affine", "log_ratio"])

    for s in range(200):
        if [draw(s, k) for k in range(3)] == ["log_ratio", "log_ratio", "affine"]:
            return s
    raise AssertionError("no seed found")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune")
    (d / "base.yml").write_text(BASE)
    (d / "search.yml").write_text(SEARCH)
    return d


def tune_cmd(files, storage, name, seed, runs):
    return [sys.executable, str(ROOT / "tune.py"), "--algo", "ppo", "--hyperparams", str(files / "base.yml"),
            "--search", str(files / "search.yml"), "--storage", storage, "--study-name", name,
            "--n-trials", str(N_TRIALS), "--sampler", "random", "--pruner", "median", "--n-startup-trials", "1",
            "--pruner-warmup", "0", "--seed", str(seed), "--runs-dir", str(runs)]


def two_workers(files, storage, name, tmp):
    """Two concurrent tune.py processes on one storage; both must exit 0."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    seed = sampler_seed()
    cmd = tune_cmd(files, storage, name, seed, tmp / "runs")
    procs = [subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    for p, out in zip(procs, outs):
        assert p.returncode == 0, out[-4000:]
    return seed, outs


def check_study(storage_spec, name, seed, tmp):
    """4 trials in all (5 when both workers found 3 finished at the same moment: the
    budget check and the trial's creation are two storage operations, as in Optuna's own
    MaxTrialsCallback, so concurrent workers may overshoot by at most workers - 1; seen once in CI
    on PostgreSQL), distinct parameters, >= 1 pruned, both workers took trials, the reports are the
    runs' validation A(8), the attributes are recorded."""
    import optuna
    from optuna.trial import TrialState

    from agents.learning.tuning import open_storage, trial_seed

    study = optuna.load_study(study_name=name, storage=open_storage(storage_spec))
    trials = study.get_trials()
    states = [t.state for t in trials]
    assert N_TRIALS <= len(trials) <= N_TRIALS + 1, states  # 2 workers: an overshoot of 1 at most
    assert all(s in (TrialState.COMPLETE, TrialState.PRUNED) for s in states), states
    params = {tuple(sorted(t.params.items())) for t in trials}
    assert len(params) == len(trials)  # distinct parameters
    assert [t.params["action_param"] for t in trials[:3]] == ["log_ratio", "log_ratio", "affine"]
    pruned = [t for t in trials if t.state == TrialState.PRUNED]
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    assert pruned and done
    assert len({t.user_attrs["worker"] for t in trials}) == 2  # both workers took trials
    for t in trials:
        ua = t.user_attrs
        assert ua["seeds"] == {"run": seed, "sampler": trial_seed(seed, t.number)}
        assert ua["git"] and ua["algo"] == "ppo" and action_of_wrappers(ua["hyperparams"].get("env_wrapper"))[0] == t.params["action_param"]
        run = Path(ua["run_dir"])
        import pandas as pd

        log = pd.read_csv(run / "eval_log.csv")
        a8 = log["A8 [m/s^2]"].to_numpy()  # (the metric vocabulary's column, torsioride_env.metrics.csv_column)
        # every report is the run's validation A(8) at that step (eval_log.csv: 6 significant digits)
        assert sorted(t.intermediate_values) == [int(s) for s in log["timesteps"]]
        np.testing.assert_allclose([t.intermediate_values[int(s)] for s in log["timesteps"]], a8, rtol=1e-5)
        assert np.all((a8 > 0.1) & (a8 < 10))  # m/s^2, a ride on rough ground
        cfg = json.loads((run / "config.json").read_text())
        assert cfg["origin"] == {"study": name, "trial": t.number} and cfg["seed"] == seed
        assert cfg["hyperparams"]["learning_rate"] == t.params["learning_rate"]
    full = max(len(t.intermediate_values) for t in done)
    assert full == 4  # 256 steps, every 64
    for t in pruned:  # stopped early, and rightly: worse than the median of the complete ones there
        step = max(t.intermediate_values)
        assert len(t.intermediate_values) < full
        ref = [d.intermediate_values[step] for d in done if step in d.intermediate_values
               and d.datetime_complete < t.datetime_complete]
        assert ref and min(t.intermediate_values.values()) > np.median(ref)
    return study


def check_report_and_retrain(storage_spec, name, study, tmp, capsys):
    import pandas as pd

    from agents.cli.train import main as train
    from agents.cli.tune import main as tune

    rep = tmp / "trials.csv"
    assert tune(["--storage", storage_spec, "--study-name", name, "--report", str(rep)], prog="tune.py") == 0
    df = pd.read_csv(rep)
    assert list(df["number"]) == list(range(len(study.trials)))
    for col in ("value_A8", "state", "params_action_param", "params_learning_rate", "user_attrs_run_dir",
                "user_attrs_git", "user_attrs_seeds"):
        assert col in df.columns, df.columns
    assert sorted(df["state"]) == sorted(t.state.name for t in study.trials)
    best = study.best_trial
    np.testing.assert_allclose(df.loc[df["number"] == best.number, "value_A8"], best.value, rtol=1e-12)
    assert f"best: trial {best.number}" in capsys.readouterr().out
    out = tmp / "retrained"
    rc = train(["--storage", storage_spec, "--study-name", name, "--trial-id", "best", "--timesteps", "64",
                "--final-episodes", "1", "--no-progress", "--out", str(out)], prog="train.py")
    assert rc == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["hyperparams"] == best.user_attrs["hyperparams"] and cfg["algo"] == "ppo"
    assert cfg["origin"] == {"study": name, "trial": best.number}
    assert (out / "best_model.zip").is_file() and (out / "final_eval.json").is_file()


@pytest.mark.ecosystem
def test_two_workers_journal_file(files, tmp_path, capsys):
    storage = str(tmp_path / "study.log")
    t0 = time.time()
    seed, outs = two_workers(files, storage, "ppo_tiny", tmp_path)
    print(f"two journal workers: {time.time() - t0:.1f} s")
    study = check_study(storage, "ppo_tiny", seed, tmp_path)
    check_report_and_retrain(storage, "ppo_tiny", study, tmp_path, capsys)


# --------------------------------------------------------------------------------------- PostgreSQL
def _pg_bin(name: str) -> str | None:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"), key=lambda p: int(p.split("/")[4]))
    return found[-1] if found else shutil.which(name)


def _free_port() -> int:
    with contextlib.closing(socket.socket()) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def postgres():
    """A PostgreSQL server of its own (temporary data dir and unix socket, a free port on
    127.0.0.1, trust authentication), run as an unprivileged user if the tests run as root
    (initdb refuses root); stopped and removed at teardown."""
    try:
        import sqlalchemy

        sqlalchemy.create_engine("postgresql://u@127.0.0.1:1/db")  # imports the URL's default driver, no connection
    except ImportError as e:
        pytest.skip(f"PostgreSQL test skipped: no driver for postgresql:// URLs ({e}); pip install -e '.[dev]' "
                    "installs psycopg 3")
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    if not (initdb and pg_ctl):
        pytest.skip("PostgreSQL test skipped: no server binaries (initdb, pg_ctl); Debian: apt-get install postgresql "
                    "(.ci/run does)")
    prefix: list[str] = []
    d = Path(tempfile.mkdtemp(prefix="torsioride_pg_"))
    if os.geteuid() == 0:
        import pwd

        user = next((u for u in ("postgres", "nobody") if _has_user(pwd, u)), None)
        if user is None or not shutil.which("runuser"):
            pytest.skip("PostgreSQL test skipped: running as root without a 'postgres'/'nobody' user or runuser")
        prefix = ["runuser", "-u", user, "--"]
        os.chown(d, pwd.getpwnam(user).pw_uid, pwd.getpwnam(user).pw_gid)
    port = _free_port()
    data, log = d / "data", d / "server.log"
    try:
        r = subprocess.run([*prefix, initdb, "-D", str(data), "-A", "trust", "-U", "tune", "--no-sync", "-E", "UTF8"],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            pytest.skip(f"PostgreSQL test skipped: initdb failed: {(r.stderr or r.stdout).strip().splitlines()[-1:]}")
        opts = f"-p {port} -k {d} -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=40"
        r = subprocess.run([*prefix, pg_ctl, "-D", str(data), "-o", opts, "-l", str(log), "-w", "-t", "60", "start"],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            tail = log.read_text()[-500:] if log.exists() else r.stderr
            pytest.skip(f"PostgreSQL test skipped: the server did not start: {tail.strip()}")
        yield f"postgresql://tune@127.0.0.1:{port}/postgres"
    finally:
        if (data / "postmaster.pid").exists():
            subprocess.run([*prefix, pg_ctl, "-D", str(data), "-m", "immediate", "-w", "stop"], capture_output=True,
                           timeout=120)
        shutil.rmtree(d, ignore_errors=True)


def _has_user(pwd, name: str) -> bool:
    try:
        pwd.getpwnam(name)
        return True
    except KeyError:
        return False


@pytest.mark.ecosystem
def test_two_workers_postgresql(postgres, files, tmp_path, capsys):
    t0 = time.time()
    seed, outs = two_workers(files, postgres, "ppo_tiny_pg", tmp_path)
    print(f"two PostgreSQL workers: {time.time() - t0:.1f} s")
    study = check_study(postgres, "ppo_tiny_pg", seed, tmp_path)
    check_report_and_retrain(postgres, "ppo_tiny_pg", study, tmp_path, capsys)


# --------------------------------------------------------------------------------------- seeds, logs
def test_seeds_in_sequence_and_tensorboard_holds_a8(files, tmp_path, capsys):
    """train.py --seeds 0-1: one run folder per seed (globbed by OUT_s*); the run's
    TensorBoard events hold eval/A8 (and its CSV log), values that obey ISO 2631's relations."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from agents.cli.train import main as train
    from torsioride_env.iso2631 import a8, vector_sum

    out = tmp_path / "ppo"
    rc = train(["--algo", "ppo", "--hyperparams", str(files / "base.yml"), "--seeds", "0-1", "--timesteps", "128",
                "--eval-freq", "64", "--eval-episodes", "1", "--final-episodes", "1", "--no-progress", "--out", str(out)],
               prog="train.py")
    assert rc == 0, capsys.readouterr().err
    runs = sorted(glob.glob(f"{out}_s*"))
    assert runs == [f"{out}_s0", f"{out}_s1"]
    assert [json.loads((Path(r) / "config.json").read_text())["seed"] for r in runs] == [0, 1]
    cfg = json.loads((Path(runs[0]) / "config.json").read_text())
    assert cfg["versions"]["torsioride"] and cfg["versions"]["git"]
    tb = glob.glob(f"{runs[0]}/tb/ppo_1/events.out.tfevents.*")
    assert len(tb) == 1
    ea = EventAccumulator(tb[0])
    ea.Reload()
    tags = set(ea.Tags()["scalars"])
    assert {"eval/A8", "eval/a_v", "eval/weighted.x", "eval/weighted.z", "eval/energy.damper_power_mean_W",
            "eval/travel.rms_rad", "eval/road_holding.dlc_rms", "eval/roll.ltr_peak"} <= tags
    get = {t: {e.step: e.value for e in ea.Scalars(t)} for t in tags if t.startswith("eval/")}
    assert sorted(get["eval/A8"]) == [64, 128]
    for s in (64, 128):  # one validation episode: A(8) = a_v sqrt(T / 8 h), a_v = the weighted vector sum
        np.testing.assert_allclose(get["eval/A8"][s], a8(get["eval/a_v"][s]), rtol=1e-5)
        np.testing.assert_allclose(get["eval/a_v"][s], vector_sum(get["eval/weighted.x"][s], get["eval/weighted.y"][s],
                                                                 get["eval/weighted.z"][s]), rtol=1e-5)
        assert get["eval/energy.damper_power_mean_W"][s] > 0 and get["eval/travel.rms_rad"][s] > 0
    import pandas as pd

    log = pd.read_csv(Path(runs[0]) / "eval_log.csv")
    np.testing.assert_allclose(log["A8 [m/s^2]"], [get["eval/A8"][s] for s in (64, 128)], rtol=1e-5)
    prog = pd.read_csv(Path(runs[0]) / "tb" / "ppo_1" / "progress.csv")
    np.testing.assert_allclose(prog["eval/A8"].dropna(), log["A8 [m/s^2]"], rtol=1e-5)
    # a resumed run logs on in the same TensorBoard folder; the first CSV log is kept
    assert train(["--resume", runs[0], "--timesteps", "128", "--final-episodes", "1", "--no-progress"],
                 prog="train.py") == 0
    again = pd.read_csv(Path(runs[0]) / "tb" / "ppo_1" / "progress.csv")
    assert list(again["eval/A8"].dropna().index) and again["time/total_timesteps"].max() == 256
    assert pd.read_csv(Path(runs[0]) / "tb" / "ppo_1" / "progress.1.csv").equals(prog)


@pytest.mark.slow
def test_seeds_in_parallel_processes(files, tmp_path):
    """--jobs 2: two train.py processes, one folder per seed, the same result as in sequence."""
    p = subprocess.run([sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "--hyperparams", str(files / "base.yml"),
                        "--seeds", "3,5", "--jobs", "2", "--timesteps", "128", "--final-episodes", "1",
                        "--out", str(tmp_path / "x")], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "[s3]" in p.stdout and "[s5]" in p.stdout and "2 of 2 runs done" in p.stdout
    assert [json.loads((tmp_path / f"x_s{s}" / "config.json").read_text())["seed"] for s in (3, 5)] == [3, 5]


def test_seed_lists_and_child_command_lines():
    from agents.learning.multirun import _drop, parse_seeds
    from agents.runs.errors import AgentError

    assert parse_seeds("0-4") == [0, 1, 2, 3, 4] and parse_seeds("0,3,7") == [0, 3, 7]
    assert parse_seeds("0-2,7") == [0, 1, 2, 7] and parse_seeds("5") == [5]
    for bad in ("4-0", "-1", "a", "1,1", "0-2,2", ""):
        with pytest.raises(AgentError, match="--seeds"):
            parse_seeds(bad)
    argv = ["--algo", "ppo", "--seeds", "0-4", "--jobs=2", "--out", "runs/x", "--timesteps", "10"]
    assert _drop(argv, ("--seeds", "--jobs", "--out", "--seed")) == ["--algo", "ppo", "--timesteps", "10"]


# --------------------------------------------------------------------------------------- search spaces, errors
def test_shipped_search_spaces_and_the_format(tmp_path):
    from agents.learning.recipes import load_hyperparams, split_hyperparams
    from agents.learning.search_space import apply, grid, load_search_space
    from agents.runs.errors import AgentError

    for algo in ("sac", "ppo", "td3"):
        space = load_search_space(ROOT / "agents" / "hyperparams" / "search" / f"{algo}.yml", algo)
        assert "learning_rate" in space
    hp = load_hyperparams("ppo", None)
    new = apply(hp, {"policy_kwargs.log_std_init": -3.0, "gamma": 0.9})
    kw, _ = split_hyperparams(new, "ppo")  # still a valid entry, the other policy_kwargs kept
    old, _ = split_hyperparams(hp, "ppo")
    assert kw["policy_kwargs"] == {**old["policy_kwargs"], "log_std_init": -3.0} and kw["gamma"] == 0.9
    assert apply({"policy_kwargs": {"net_arch": [8]}}, {"policy_kwargs.ortho_init": False}) == \
        {"policy_kwargs": {"net_arch": [8], "ortho_init": False}}
    f = tmp_path / "s.yml"
    f.write_text("n_steps: {type: int, low: 32, high: 128, step: 32}\n"
                 "policy_kwargs.net_arch: {type: categorical, choices: {small: [8], big: [64, 64]}}\n")
    assert grid(load_search_space(f, "ppo")) == {"n_steps": [32, 64, 96, 128], "policy_kwargs.net_arch": ["small", "big"]}
    for text, msg in (("learning_rate: {type: float, low: 1, high: 0.1}", "low < high"),
                      ("learning_rate: {type: float, low: 0.1, high: 1, spread: 2}", "unknown field"),
                      ("warp: {type: float, low: 0.1, high: 1}", "not a hyperparameter of ppo"),
                      ("env_kwargs.speed_kmh: {type: float, low: 1, high: 9}", "not tunable"),
                      ("gamma: {type: categorical, choices: []}", "choices"),
                      ("gamma: {low: 0.9, high: 0.99}", "needs 'type'")):
        f.write_text(text + "\n")
        with pytest.raises(AgentError, match=msg):
            load_search_space(f, "ppo")
    f.write_text("learning_rate: {type: float, low: 1.0e-4, high: 1.0e-2, log: true}\n")
    with pytest.raises(AgentError, match="--sampler grid needs finite"):
        grid(load_search_space(f, "ppo"))


def test_tune_errors_are_one_line(files, tmp_path, capsys):
    from agents.cli.tune import main as tune

    def err(*args):
        assert tune([str(a) for a in args], prog="tune.py") == 2
        lines = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("tune.py: error:"), lines
        return lines[0]

    j = tmp_path / "s.log"
    assert "sampler" in err("--storage", j, "--sampler", "bayes")
    assert "--n-trials" in err("--storage", j, "--n-trials", 0)
    assert "no journal file" in err("--storage", tmp_path / "none.log", "--study-name", "x", "--report", tmp_path / "r.csv")
    assert "cannot read search space" in err("--storage", j, "--algo", "ppo", "--search", tmp_path / "missing.yml")
    assert "cannot open storage" in err("--storage", "postgresql://nobody@127.0.0.1:1/db", "--algo", "ppo",
                                        "--hyperparams", files / "base.yml", "--search", files / "search.yml")


def test_a_worker_with_other_settings_is_refused(files):
    import optuna

    from agents.learning.recipes import load_hyperparams
    from agents.learning.search_space import load_search_space
    from agents.learning.tuning import TuneError, TuneSettings, check_study_settings

    hp, space = load_hyperparams("ppo", files / "base.yml"), load_search_space(files / "search.yml", "ppo")
    s = TuneSettings(algo="ppo", axle="both", load="unloaded", hyperparams=hp, hyperparams_file="a", space=space,
                     timesteps=256)
    study = optuna.create_study(study_name="x")
    check_study_settings(study, s)
    check_study_settings(study, TuneSettings(**{**s.__dict__, "hyperparams_file": "elsewhere/b.yml"}))  # a path
    with pytest.raises(TuneError, match="timesteps=256"):
        check_study_settings(study, TuneSettings(**{**s.__dict__, "timesteps": 512}))


@pytest.mark.ecosystem
def test_preempted_trial_is_saved_queued_again_and_finished(files, tmp_path, monkeypatch, capsys):
    """SIGTERM during a trial (a pre-empted job): the run is saved, the worker exits 143, the trial
    is failed and queued again with the same parameters; the next worker finishes it."""
    import signal as sig

    import optuna
    from optuna.trial import TrialState

    from agents.cli.tune import main as tune
    from agents.learning import tuning

    real = tuning.TrialReporter.__call__
    calls = {"n": 0}

    def term_once(self, eval_cb):
        calls["n"] += 1
        if calls["n"] == 1:
            os.kill(os.getpid(), sig.SIGTERM)  # the handler of ExperimentManager.learn: stop and save
        return real(self, eval_cb)

    monkeypatch.setattr(tuning.TrialReporter, "__call__", term_once)
    storage = str(tmp_path / "s.log")
    args = tune_cmd(files, storage, "pre", 0, tmp_path / "runs")[2:]
    args[args.index("--n-trials") + 1] = "1"
    assert tune(args, prog="tune.py") == 128 + sig.SIGTERM
    study = optuna.load_study(study_name="pre", storage=tuning.open_storage(storage))
    first, queued = study.get_trials()
    assert first.state == TrialState.FAIL and first.user_attrs["interrupted"] == "SIGTERM"
    assert queued.state == TrialState.WAITING and queued.params == first.params
    assert (Path(first.user_attrs["run_dir"]) / "model.zip").is_file()  # saved when stopped
    assert "queued again" in capsys.readouterr().out
    assert tune(args, prog="tune.py") == 0  # the next worker takes the queued trial
    t = optuna.load_study(study_name="pre", storage=tuning.open_storage(storage)).get_trials()[1]
    assert t.state == TrialState.COMPLETE and t.params == first.params and t.user_attrs["interrupted"] is None
    assert t.system_attrs["failed_trial"] == first.number
