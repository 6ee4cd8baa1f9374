"""Safe policy files, crash-safe training runs and the command lines' errors.

Tiny budgets (a 16-16 SAC, 2 vehicles, 1 s episodes, a few hundred steps); the CLIs are called
in-process (``agents.cli.train.main`` / ``agents.cli.evaluate.main``: the functions behind
``train.py`` and ``torsioride-train``) except where a signal or a process exit is the point.
"""

from __future__ import annotations

import base64
import errno
import hashlib
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TINY = """TorsioRide-v0:
  n_timesteps: 400
  policy: MlpPolicy
  n_envs: 2
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_kwargs: {obs_mode: state, episode_s: 1.0}
  learning_rate: 0.001
  buffer_size: 5000
  batch_size: 32
  learning_starts: 100
  gamma: 0.9
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[16, 16])"
train.py:
  eval_freq: 200
  n_eval_episodes: 1
"""
FAST = ("--final-episodes", "1", "--episode-s", "1", "--no-progress")
RESUME_FAST = ("--final-episodes", "1", "--no-progress")  # a resumed run keeps its environment


class Payload:
    """Unpickling this writes ``path`` (what a malicious policy file would do)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (exec, (f"open({self.path!r}, 'w').write('pwned')",))


def one_error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "error" in lines[0] and "Traceback" not in err, err
    return lines[0]


def train(*args, capsys=None):
    from agents.cli.train import main

    rc = main([str(a) for a in args], prog="train.py")
    if capsys is None:
        return rc
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def evaluate(*args, capsys):
    from agents.cli.evaluate import main

    rc = main([str(a) for a in args], prog="evaluate.py")
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture(scope="module")
def tiny_yml(tmp_path_factory):
    f = tmp_path_factory.mktemp("hp") / "tiny.yml"
    f.write_text(TINY)
    return f


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, tiny_yml):
    """400 steps of a 16-16 SAC with --save-replay-buffer (about 10 s of training)."""
    out = tmp_path_factory.mktemp("tiny") / "run"
    assert train("--hyperparams", tiny_yml, "--out", out, "--save-replay-buffer", *FAST) == 0
    return out


def copy_run(src, dst):
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("train.lock", "train.lock.pid"))
    return dst


# ------------------------------------------------------------------------- policy files run no code
@pytest.fixture
def policy_copy(tmp_path):
    from agents.runs.paths import PRETRAINED_DIR

    return copy_run(PRETRAINED_DIR / "both_unloaded", tmp_path / "pol")


def _rewrite_zip(path, replace: dict):
    tmp = path.with_suffix(".new")
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(tmp, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, replace.get(info.filename, zin.read(info.filename)))
    tmp.replace(path)


def test_crafted_zip_data_entry_runs_no_code(policy_copy, tmp_path, capsys):
    """An extra serialized entry in the archive's data: SB3's own loader runs it; ours refuses."""
    from stable_baselines3.common.save_util import load_from_zip_file

    marker = tmp_path / "pwned"
    zp = policy_copy / "best_model.zip"
    data = json.loads(zipfile.ZipFile(zp).read("data"))
    data["evil"] = {":type:": "<class 'int'>", ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode()}
    _rewrite_zip(zp, {"data": json.dumps(data)})
    rc, out, err = evaluate("--axle", "both", "--policy", policy_copy, "--controller", "passive", "--episodes", 1,
                            "--episode-s", 1, capsys=capsys)
    assert rc != 0 and not marker.exists()
    assert "unexpected entry 'evil'" in one_error_line(err) and "A(8)" not in out
    load_from_zip_file(str(zp), load_data=True, device="cpu")  # the payload is real: the unsafe way runs it
    assert marker.read_text() == "pwned"


def test_crafted_weights_entry_runs_no_code(policy_copy, tmp_path, capsys):
    """policy.pth replaced by a pickle whose payload writes a file: torch.load(weights_only=True) refuses."""
    import io

    import torch

    marker = tmp_path / "pwned"
    buf = io.BytesIO()
    torch.save({"x": Payload(marker)}, buf)
    _rewrite_zip(policy_copy / "best_model.zip", {"policy.pth": buf.getvalue()})
    rc, out, err = evaluate("--axle", "both", "--policy", policy_copy, "--controller", "passive", "--episodes", 1,
                            "--episode-s", 1, capsys=capsys)
    assert rc != 0 and not marker.exists()
    assert "cannot load the weights" in one_error_line(err)
    buf.seek(0)
    torch.load(buf, weights_only=False)
    assert marker.exists()


def test_crafted_vecnormalize_pickle_refused(policy_copy, tmp_path, capsys):
    marker = tmp_path / "pwned"
    (policy_copy / "best_vecnormalize.json").unlink()
    (policy_copy / "best_vecnormalize.pkl").write_bytes(pickle.dumps(Payload(marker)))
    rc, out, err = evaluate("--axle", "both", "--policy", policy_copy, "--controller", "passive", "--episodes", 1,
                            "--episode-s", 1, capsys=capsys)
    assert rc != 0 and not marker.exists()
    line = one_error_line(err)
    assert "pickle" in line and "--trust-pickle" in line
    pickle.loads((policy_copy / "best_vecnormalize.pkl").read_bytes())
    assert marker.exists()


def test_safe_loading_gives_identical_actions():
    """The policy rebuilt from config.json + weights only == SB3's own (unpickling) loader."""
    from agents.learning.policies import load_policy
    from agents.learning.recipes import algo_class
    from agents.runs.paths import PRETRAINED_DIR

    rng = np.random.default_rng(1)
    for name in ("front_unloaded", "both_loaded_oracle"):  # the headline (sensors) and an oracle agent
        axle, load, *variant = name.split("_")
        safe = load_policy("pretrained" + (f":{variant[0]}" if variant else ""), axle, load)
        ref = algo_class("sac").load(str(PRETRAINED_DIR / name / "best_model.zip"), device="cpu")
        obs = rng.standard_normal((256, ref.observation_space.shape[0])).astype(np.float32) * 2
        a_ref, _ = ref.predict(obs, deterministic=True)
        a_safe, _ = safe.model.predict(obs, deterministic=True)
        np.testing.assert_array_equal(a_safe, a_ref)  # same torch operations on the same weights
        assert np.ptp(a_ref) > 0.1  # the check has teeth: the actions vary with the observation


def test_manifest_verified(tmp_path, monkeypatch):
    from agents.learning.policies import load_policy
    from agents.runs.errors import AgentError
    from agents.runs import paths as policy_paths
    from agents.runs.files import MANIFEST

    pre = copy_run(policy_paths.PRETRAINED_DIR, tmp_path / "pre")
    monkeypatch.setattr(policy_paths, "PRETRAINED_DIR", pre)
    load_policy("pretrained", "front", "unloaded")  # intact copy: verified and loaded
    cfg = pre / "front_unloaded" / "config.json"
    cfg.write_text(cfg.read_text() + " ")
    with pytest.raises(AgentError, match="SHA-256"):
        load_policy("pretrained", "front", "unloaded")
    with pytest.raises(AgentError, match="SHA-256"):  # the folder given by path: its parent's manifest
        load_policy(str(pre / "front_unloaded"), "front", "unloaded")
    (pre / MANIFEST).unlink()
    with pytest.raises(AgentError, match="SHA256SUMS is missing"):
        load_policy("pretrained", "front", "unloaded")


def test_shipped_manifest_matches():
    from agents.runs.files import read_manifest, sha256
    from agents.runs.paths import PRETRAINED_DIR

    sums = read_manifest(PRETRAINED_DIR)
    files = sorted(p.relative_to(PRETRAINED_DIR).as_posix() for p in PRETRAINED_DIR.rglob("*")
                   if p.is_file() and p.name != "SHA256SUMS")
    assert sorted(sums) == files
    assert all(sha256(PRETRAINED_DIR / f) == sums[f] for f in files)
    assert not list(PRETRAINED_DIR.rglob("*.pkl"))


def _in_thread(fn, timeout=60):
    box = {}

    def target():
        try:
            fn()
        except Exception as e:  # noqa: BLE001
            box["error"] = e

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(timeout)
    assert not t.is_alive(), "blocked reading a non-regular file"
    return box.get("error")


def test_non_regular_files_refused_before_reading(policy_copy, tmp_path):
    from agents.learning.policies import load_policy
    from agents.runs.errors import AgentError

    err = _in_thread(lambda: load_policy("/dev/zero", "both", "unloaded"))
    assert isinstance(err, AgentError) and "not a regular file" in str(err)
    fifo_dir = copy_run(policy_copy, tmp_path / "fifo")
    for name in ("best_model.zip", "config.json"):
        (fifo_dir / name).unlink()
        os.mkfifo(fifo_dir / name)
        err = _in_thread(lambda: load_policy(str(fifo_dir), "both", "unloaded"))
        assert isinstance(err, AgentError) and "not a regular file" in str(err), err
        (fifo_dir / name).unlink()
        shutil.copy(policy_copy / name, fifo_dir / name)


def test_archive_size_capped(tmp_path):
    from agents.runs.files import RunFileError, check_archive

    bomb = tmp_path / "bomb.zip"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("policy.pth", b"\0" * 8_000_000)
    assert bomb.stat().st_size < 100_000
    check_archive(bomb, max_bytes=10_000_000)
    with pytest.raises(RunFileError, match="too large once uncompressed"):
        check_archive(bomb, max_bytes=1_000_000)
    with pytest.raises(RunFileError, match="bytes, more than"):
        check_archive(bomb, max_bytes=1_000)


# ------------------------------------------------------------------------- conversion of the old format
def _make_old_format(run, old):
    """A run folder as train.py wrote it before the safe format (pickles, no spaces)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.learning.recipes import algo_class
    from agents.learning.sb3 import make_sb3_vec_env
    from agents.runs.files import apply_vecnormalize, read_vecnormalize

    copy_run(run, old)
    cfg = json.loads((old / "config.json").read_text())
    model = algo_class("sac").load(str(old / "model.zip"), device="cpu")
    from agents.runs.files import load_replay_buffer

    load_replay_buffer(model.replay_buffer, old / "replay_buffer.npz", json.loads((old / "progress.json").read_text())
                       ["replay_buffer"])
    model.save_replay_buffer(str(old / "replay_buffer.pkl"))
    for prefix in ("", "best_"):
        vn = VecNormalize(make_sb3_vec_env(cfg["env_kwargs"], 1, "train"), norm_reward=False)
        apply_vecnormalize(vn, read_vecnormalize(old / f"{prefix}vecnormalize.json"))
        vn.save(str(old / f"{prefix}vecnormalize.pkl"))
        (old / f"{prefix}vecnormalize.json").unlink()
    for f in ("progress.json", "replay_buffer.npz"):
        (old / f).unlink()
    cfg.pop("spaces")
    cfg.pop("format")
    (old / "config.json").write_text(json.dumps(cfg))
    return model.replay_buffer.pos


def test_convert_old_format(tiny_run, tmp_path, capsys):
    from agents.learning.convert import main as convert_main
    from agents.learning.policies import load_policy
    from agents.runs.errors import AgentError

    old = tmp_path / "old"
    pos = _make_old_format(tiny_run, old)
    with pytest.raises(AgentError, match="pickle"):
        load_policy(str(old), "both", "unloaded")
    trusted = load_policy(str(old), "both", "unloaded", trust_pickle=True)  # the explicit opt-in still works
    assert trusted.obs_rms is not None and trusted.algo == "sac"
    assert convert_main([str(old)]) == 2
    assert "--trust-pickle" in one_error_line(capsys.readouterr().err)
    assert convert_main([str(old), "--trust-pickle"]) == 0
    out = capsys.readouterr().out
    assert "same outputs on 512 observations" in out and "replay_buffer.pkl -> replay_buffer.npz" in out
    assert not list(old.glob("*.pkl"))
    prog = json.loads((old / "progress.json").read_text())
    assert prog["num_timesteps"] == 400 and prog["replay_buffer"]["size"] == pos
    new, ref = load_policy(str(old), "both", "unloaded"), load_policy(str(tiny_run), "both", "unloaded")
    obs = np.random.default_rng(0).standard_normal((64, new.model.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_array_equal(new.agent_output(obs), ref.agent_output(obs))
    np.testing.assert_array_equal(trusted.agent_output(obs), ref.agent_output(obs))
    assert convert_main([str(old), "--trust-pickle"]) == 0 and "already in the safe format" in capsys.readouterr().out


def test_resume_old_format_needs_trust(tiny_run, tmp_path, capsys):
    old = tmp_path / "old"
    _make_old_format(tiny_run, old)
    rc, out, err = train("--resume", old, "--timesteps", 50, *RESUME_FAST, capsys=capsys)
    assert rc == 2 and "agents.learning.convert" in one_error_line(err)


# ------------------------------------------------------------------------- crash-safe runs
def test_run_folder_files(tiny_run):
    prog = json.loads((tiny_run / "progress.json").read_text())
    assert prog["complete"] and prog["num_timesteps"] == prog["target_timesteps"] == 400
    assert np.isfinite(prog["best_mean_reward"])
    rec = prog["replay_buffer"]
    assert (tiny_run / rec["file"]).stat().st_size == rec["bytes"] and rec["size"] == 200  # 400 steps / 2 vehicles
    cfg = json.loads((tiny_run / "config.json").read_text())
    assert cfg["format"] == 2 and cfg["spaces"]["action_space"]["shape"] == [4]
    assert not list(tiny_run.glob("*.pkl")) and not list(tiny_run.glob(".*.tmp"))


def test_existing_folder_refused_then_overwrite(tiny_run, tiny_yml, tmp_path, capsys):
    run = copy_run(tiny_run, tmp_path / "run")
    rc, out, err = train("--hyperparams", tiny_yml, "--out", run, *FAST, capsys=capsys)
    assert rc == 2 and "--resume" in one_error_line(err) and "--overwrite" in err
    rc, out, err = train("--hyperparams", tiny_yml, "--out", run, "--overwrite", "--timesteps", 60, *FAST, capsys=capsys)
    assert rc == 0, err
    prog = json.loads((run / "progress.json").read_text())
    assert prog["num_timesteps"] == 60 and "replay_buffer" not in prog
    assert not (run / "replay_buffer.npz").exists()  # saved only with --save-replay-buffer


def test_lock_stops_a_second_training(tiny_yml, tmp_path, capsys):
    from agents.runs.files import RunLock

    run = tmp_path / "locked"
    run.mkdir()
    with RunLock(run):
        rc, out, err = train("--hyperparams", tiny_yml, "--out", run, "--timesteps", 60, *FAST, capsys=capsys)
    assert rc == 2 and "in use by another training" in one_error_line(err)
    assert not (run / "config.json").exists()


def test_resume_keeps_the_better_best_model(tiny_run, tmp_path, capsys):
    run = copy_run(tiny_run, tmp_path / "run")
    prog = json.loads((run / "progress.json").read_text())
    prog["best_mean_reward"] = 1e9  # a best no evaluation can reach
    (run / "progress.json").write_text(json.dumps(prog))
    best = hashlib.sha256((run / "best_model.zip").read_bytes()).hexdigest()
    n_eval = len((run / "eval_log.csv").read_text().splitlines())
    rc, out, err = train("--resume", run, "--timesteps", 100, *RESUME_FAST, capsys=capsys)
    assert rc == 0, err
    assert "resumed with the replay buffer (200 transitions" in out
    assert len((run / "eval_log.csv").read_text().splitlines()) > n_eval  # an evaluation happened ...
    assert hashlib.sha256((run / "best_model.zip").read_bytes()).hexdigest() == best  # ... and did not overwrite
    prog = json.loads((run / "progress.json").read_text())
    assert prog["best_mean_reward"] == 1e9 and prog["num_timesteps"] == 500
    with np.load(run / "evaluations.npz") as z:
        assert len(z["timesteps"]) == n_eval  # the evaluation log continues (header line = 1 more)


def test_truncated_replay_buffer_detected(tiny_run, tmp_path, capsys):
    run = copy_run(tiny_run, tmp_path / "run")
    rb = run / "replay_buffer.npz"
    rb.write_bytes(rb.read_bytes()[: rb.stat().st_size // 2])
    rc, out, err = train("--resume", run, "--timesteps", 50, *RESUME_FAST, capsys=capsys)
    assert rc == 2 and "truncated" in one_error_line(err)


@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)])
def test_signal_saves_and_resume_continues(sig, tiny_yml, tmp_path):
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, str(ROOT / "train.py"), "--hyperparams", str(tiny_yml), "--out", str(run),
                          "--timesteps", "100000", "--save-replay-buffer", *FAST], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().startswith("training SAC for 100000 steps")
    t0 = time.time()
    while not (run / "evaluations.npz").exists() and time.time() - t0 < 120:  # well into learn()
        time.sleep(0.2)
    p.send_signal(sig)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 128 + sig, err
    assert "Traceback" not in err and f"--resume {run}" in err.strip().splitlines()[-1]
    prog = json.loads((run / "progress.json").read_text())
    assert not prog["complete"] and 0 < prog["num_timesteps"] < 100000 and prog["target_timesteps"] == 100000
    for f in ("model.zip", "vecnormalize.json", "best_model.zip", "replay_buffer.npz"):
        assert (run / f).is_file(), f
    assert json.loads((run / "config.json").read_text())["history"][-1]["interrupted"]
    done = prog["num_timesteps"]
    # --resume continues from there (here: 100 more steps, not the remaining ~99 700)
    rc = train("--resume", run, "--timesteps", 100, *RESUME_FAST)
    assert rc == 0
    prog = json.loads((run / "progress.json").read_text())
    assert prog["num_timesteps"] == done + 100 and prog["complete"]


# ------------------------------------------------------------------------- one line, non-zero exit
def test_cli_errors_one_line(tiny_run, tiny_yml, tmp_path, capsys):
    rc, _, err = evaluate("--seed", -20000, "--controller", "passive", capsys=capsys)
    assert rc == 2 and "--seed" in one_error_line(err)
    rc, _, err = train("--timesteps", "inf", "--out", tmp_path / "x", capsys=capsys)
    assert rc == 2 and "--timesteps" in one_error_line(err)
    bad = tmp_path / "bad.yml"
    bad.write_text(TINY.replace("train.py:", "  learning_rat: 0.1\ntrain.py:"))
    rc, _, err = train("--hyperparams", bad, "--out", tmp_path / "y", *FAST, capsys=capsys)
    assert rc == 2 and "unknown hyperparameter key(s) 'learning_rat'" in one_error_line(err)
    rc, _, err = train("--resume", tiny_run, "--episode-s", 2, capsys=capsys)
    assert rc == 2 and "no --episode-s" in one_error_line(err)
    for name, content in (("model.zip", b"garbage"), ("progress.json", b"{not json"), ("config.json", b"[1, 2")):
        run = copy_run(tiny_run, tmp_path / f"corrupt_{name}")
        (run / name).write_bytes(content)
        rc, _, err = train("--resume", run, "--timesteps", 50, *RESUME_FAST, capsys=capsys)
        assert rc == 2 and "corrupt" in one_error_line(err), (name, err)


def test_full_disk_while_saving(tiny_yml, tmp_path, capsys, monkeypatch):
    """ENOSPC when model.zip is written: one line, exit 2, no temporary file left, nothing half-written."""
    import tempfile

    from torsioride_env import files as runfiles  # (agents.runs.files writes through it)

    real = tempfile.mkstemp

    def mkstemp(*a, prefix="", **kw):
        fd, name = real(*a, prefix=prefix, **kw)
        if prefix.startswith(".model.zip"):
            os.write(fd, b"partial")
            os.close(fd)
            os.unlink(name)
            raise OSError(errno.ENOSPC, "No space left on device")
        return fd, name

    monkeypatch.setattr(runfiles.tempfile, "mkstemp", mkstemp)
    run = tmp_path / "run"
    rc, out, err = train("--hyperparams", tiny_yml, "--out", run, "--timesteps", 120, *FAST, capsys=capsys)
    assert rc == 2  # (120 steps: above the recipe's learning_starts, so no warning line beside the error)
    line = one_error_line(err)
    assert "model.zip" in line and "disk is full" in line
    assert not (run / "model.zip").exists() and not list(run.glob(".*tmp"))


def test_clis_pin_blas_threads(monkeypatch, capsys):
    from threadpoolctl import threadpool_info

    from agents.cli import evaluate as evaluate_cli

    seen = {}

    def fake(args, names, prog):
        seen["blas"] = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        return 0

    monkeypatch.setattr(evaluate_cli, "evaluate", fake)
    assert evaluate("--controller", "passive", capsys=capsys)[0] == 0
    assert seen["blas"] and set(seen["blas"]) == {1}


@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_safe_loading_other_algorithms(algo, tmp_path):
    """TD3 and PPO archives load through the same weights-only path with identical actions."""
    from agents.learning.policies import PolicyController
    from agents.learning.sb3 import _spaces_env, build_model
    from agents.runs.files import save_model, spaces_from_record, spaces_record

    hp = {"policy": "MlpPolicy", "policy_kwargs": "dict(net_arch=[8, 8])", "learning_rate": 0.001}
    hp.update({"buffer_size": 100, "noise_type": "normal", "noise_std": 0.1} if algo == "td3" else {"n_steps": 16, "batch_size": 16})
    obs_sp, act_sp = spaces_from_record({
        "observation_space": {"shape": [6], "dtype": "float32", "low": [-10.0] * 6, "high": [10.0] * 6},
        "action_space": {"shape": [2], "dtype": "float32", "low": [-1.0] * 2, "high": [1.0] * 2}})
    cfg = {"algo": algo, "hyperparams": hp}
    model = build_model(cfg, _spaces_env(obs_sp, act_sp), seed=3)
    save_model(model, tmp_path / "model.zip")
    pol = PolicyController(tmp_path / "model.zip", None, {**cfg, "spaces": spaces_record(model)})
    obs = np.random.default_rng(2).standard_normal((32, 6)).astype(np.float32)
    np.testing.assert_array_equal(pol.agent_output(obs), model.predict(obs, deterministic=True)[0])
    assert np.ptp(pol.agent_output(obs)) > 0


def test_residual_that_observes_its_base_action(tmp_path, capsys):
    """``ResidualAction: {base: lqg, observe_base: true}`` (sensors track): the agent sees the
    observation then lqg's action; train.py trains with it, and the loaded policy (evaluate.py)
    rebuilds the same augmented observation: its environment actions equal those of the training
    wrapper fed the same agent outputs."""
    import gymnasium as gym

    from agents.learning.policies import load_policy
    from torsioride_env import wrappers as w

    yml = tmp_path / "ob.yml"
    yml.write_text(TINY.replace("env_kwargs: {obs_mode: state, episode_s: 1.0}", "env_kwargs: {episode_s: 1.0}")
                   .replace("train.py:", "  env_wrapper:\n    - torsioride_env.wrappers.ResidualAction: "
                            "{base: lqg, span: 0.25, observe_base: true}\ntrain.py:"))
    out = tmp_path / "run"
    rc, so, _ = train("--hyperparams", yml, "--out", out, "--axle", "front", *FAST, capsys=capsys)
    assert rc == 0 and "residual over lqg" in so
    cfg = json.loads((out / "config.json").read_text())
    env = gym.make("TorsioRide-v0", axle="front", episode_s=1.0)
    assert cfg["spaces"]["observation_space"]["shape"] == [env.observation_space.shape[0] + 2]
    pol = load_policy(str(out), "front", "unloaded")
    ref = w.ResidualAction(gym.make("TorsioRide-v0", axle="front", episode_s=1.0), base="lqg", span=0.25,
                           observe_base=True)
    pol.check_env(env)
    pol.reset()
    obs, _ = env.reset(seed=4)
    aug, _ = ref.reset(seed=4)
    assert aug.shape == (obs.shape[0] + 2,)
    np.testing.assert_array_equal(aug[:-2], obs)
    for _ in range(30):
        a = pol(obs)
        u = pol.agent_output(aug)  # the same network on the wrapper's augmented observation
        np.testing.assert_allclose(ref.action(u), a, atol=1e-6)
        obs, *_ = env.step(a)
        aug, *_ = ref.step(u)
        np.testing.assert_allclose(aug[:-2], obs, atol=1e-6)
