"""Outputs are whole or absent and checked first; run folders keep what they saved; resources are
bounded; the environment refuses malformed input.

* every output file is written atomically (a full disk leaves the previous file intact), its path
  is checked before any episode runs, and one failing output does not stop the others;
* ``--resume`` keeps a saved replay buffer; a folder killed during its first save is cleaned by
  ``--overwrite``;
* ``--episodes`` has an upper limit, ``num_envs`` a memory estimate, and a policy's configured
  layers are checked against its weights before the network is built;
* the environment refuses NaN, infinities, complex, boolean and string actions, wrong shapes,
  unknown reset options and a speed that is not a real number.
"""

from __future__ import annotations

import errno
import json
import shutil
import tempfile

import gymnasium as gym
import numpy as np
import pytest

import torsioride_env  # noqa: F401 (registers the ids)
from torsioride_env import files as outfiles

FAST = ["--controller", "passive", "--episodes", "1", "--episode-s", "1"]


def cli_lines(capsys):
    return [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.strip()]


def evaluate(args, capsys):
    from agents.cli.evaluate import main

    rc = main([str(a) for a in args], prog="evaluate.py")
    return rc, cli_lines(capsys)


def full_disk_for(monkeypatch, name: str):
    """Make the temporary file of output ``name`` fail as on a full disk (ENOSPC)."""
    real = tempfile.mkstemp

    def mkstemp(*a, prefix="", **kw):
        if prefix.startswith(f".{name}.") and not kw.get("suffix", "").endswith(".probe"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*a, prefix=prefix, **kw)

    monkeypatch.setattr(outfiles.tempfile, "mkstemp", mkstemp)


def test_full_disk_keeps_the_old_results_and_writes_the_others(tmp_path, monkeypatch, capsys):
    """--json on a full disk: the earlier valid file stays as it was, the error names the path, and
    the --csv of the same run is written."""
    out, csv = tmp_path / "out.json", tmp_path / "out.csv"
    out.write_text('{"earlier": true}')
    full_disk_for(monkeypatch, "out.json")
    rc, lines = evaluate([*FAST, "--json", out, "--csv", csv], capsys)
    assert rc != 0
    assert json.loads(out.read_text()) == {"earlier": True}
    errors = [ln for ln in lines if "error" in ln]
    assert len(errors) == 1 and str(out) in errors[0] and "disk is full" in errors[0], lines
    assert csv.read_text().startswith("controller,")
    assert not list(tmp_path.glob(".*.tmp"))


def test_unwritable_outputs_refused_before_any_episode(tmp_path, monkeypatch, capsys):
    """A --csv/--plot/--export-signals/--json path that cannot be written is refused before the
    evaluation starts (one line naming it)."""
    from agents.benchmark import suites

    def no_episodes(*a, **k):
        raise AssertionError("an episode ran")

    monkeypatch.setattr(suites, "run_controllers", no_episodes)
    (tmp_path / "file").write_text("")
    real = tempfile.mkstemp

    def read_only(*a, dir=None, **kw):
        if str(dir).endswith("ro"):
            raise OSError(errno.EROFS, "Read-only file system")
        return real(*a, dir=dir, **kw)

    (tmp_path / "ro").mkdir()
    monkeypatch.setattr(outfiles.tempfile, "mkstemp", read_only)
    for opt, path in (("--json", tmp_path / "ro" / "a.json"), ("--csv", tmp_path / "file" / "a.csv"),
                      ("--plot", tmp_path / "ro" / "a.png"), ("--export-signals", tmp_path / "ro" / "a.mat"),
                      ("--json", tmp_path)):
        rc, lines = evaluate([*FAST, opt, path], capsys)
        assert rc == 2 and len(lines) == 1 and str(path) in lines[0] and opt in lines[0], lines


def test_signal_files_complete_or_absent(tmp_path, monkeypatch, capsys):
    """--export-signals x.mat on a full disk leaves no file (not a 0-byte one)."""
    full_disk_for(monkeypatch, "sig.mat")
    rc, lines = evaluate([*FAST, "--export-signals", tmp_path / "sig.mat"], capsys)
    assert rc != 0 and not (tmp_path / "sig.mat").exists()
    assert any(str(tmp_path / "sig.mat") in ln for ln in lines)


def test_export_checks_its_paths_and_writes_whole_files(tmp_path, monkeypatch, capsys):
    """export --mat into a missing folder: one line naming it; a full disk: no partial file, the
    --npz still written."""
    from torsioride_env import export

    with pytest.raises(SystemExit):
        export.main(["--mat", str(tmp_path / "missing" / "m.mat")])
    err = capsys.readouterr().err
    assert str(tmp_path / "missing") in err and "Reader needs" not in err
    full_disk_for(monkeypatch, "m.mat")
    assert export.main(["--mat", str(tmp_path / "m.mat"), "--npz", str(tmp_path / "m.npz")]) == 2
    assert not (tmp_path / "m.mat").exists() and np.load(tmp_path / "m.npz")["A"].ndim == 2
    assert "disk is full" in capsys.readouterr().err


def test_atomic_write_flushes_and_replaces(tmp_path, monkeypatch):
    """atomic_write: the file is fsynced before the rename and the folder after it."""
    synced = []
    real = outfiles.os.fsync
    monkeypatch.setattr(outfiles.os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    outfiles.atomic_write(tmp_path / "a.txt", "x")
    assert (tmp_path / "a.txt").read_text() == "x" and len(synced) == 2


# ------------------------------------------------------------------------- run folders
TINY = """TorsioRide-v0:
  n_timesteps: 200
  policy: MlpPolicy
  n_envs: 2
  normalize: false
  env_kwargs: {obs_mode: state, episode_s: 1.0}
  learning_rate: 0.001
  buffer_size: 2000
  batch_size: 16
  learning_starts: 50
  policy_kwargs: "dict(net_arch=[8])"
train.py:
  eval_freq: 100
  n_eval_episodes: 1
"""
RUN = ["--final-episodes", "1", "--no-progress"]


def train(args, capsys=None):
    from agents.cli.train import main

    rc = main([str(a) for a in args], prog="train.py")
    return (rc, cli_lines(capsys)) if capsys is not None else rc


def test_resume_keeps_the_saved_replay_buffer(tmp_path, capsys):
    """A run saved with its replay buffer, resumed without --save-replay-buffer: the buffer is kept
    (and saved again, larger); --drop-replay-buffer deletes it."""
    yml = tmp_path / "t.yml"
    yml.write_text(TINY)
    run = tmp_path / "run"
    assert train(["--hyperparams", yml, "--out", run, "--save-replay-buffer", "--episode-s", 1, *RUN]) == 0
    size0 = json.loads((run / "progress.json").read_text())["replay_buffer"]["size"]
    assert train(["--resume", run, "--timesteps", 40, *RUN]) == 0
    rec = json.loads((run / "progress.json").read_text()).get("replay_buffer")
    assert rec is not None and rec["size"] > size0 and (run / "replay_buffer.npz").is_file()
    assert train(["--resume", run, "--timesteps", 20, "--drop-replay-buffer", *RUN]) == 0
    assert "replay_buffer" not in json.loads((run / "progress.json").read_text())
    assert not (run / "replay_buffer.npz").exists()


def test_folder_killed_in_its_first_save(tmp_path, capsys):
    """config.json and model.zip without progress.json, a stale temporary: --resume says to use
    --overwrite in one line; --overwrite trains into a clean folder (no temporary left)."""
    yml = tmp_path / "t.yml"
    yml.write_text(TINY)
    run = tmp_path / "run"
    assert train(["--hyperparams", yml, "--out", run, "--episode-s", 1, "--timesteps", 60, *RUN]) == 0
    (run / "progress.json").unlink()
    (run / ".progress.json.abc123.tmp").write_text("{")
    (run / ".replay_buffer.npz.xyz.tmp").write_bytes(b"\0" * 10)
    rc, lines = train(["--resume", run, "--timesteps", 20, *RUN], capsys)
    assert rc == 2 and len(lines) == 1 and "--overwrite" in lines[0] and "progress.json" in lines[0], lines
    rc, lines = train(["--hyperparams", yml, "--out", run, "--episode-s", 1, "--timesteps", 60, *RUN], capsys)
    assert rc == 2 and "--overwrite" in lines[-1]
    assert train(["--hyperparams", yml, "--out", run, "--episode-s", 1, "--timesteps", 60, "--overwrite", *RUN]) == 0
    assert not list(run.glob(".*.tmp")) and (run / "progress.json").is_file()


# ------------------------------------------------------------------------- resource limits
def test_episodes_upper_limit(capsys):
    from agents.cli.evaluate import MAX_EPISODES

    rc, lines = evaluate(["--controller", "passive", "--episodes", 10**9], capsys)
    assert rc == 2 and len(lines) == 1 and str(MAX_EPISODES) in lines[0]


def test_num_envs_checked_against_memory(monkeypatch):
    """num_envs beyond the machine's memory (estimated per vehicle) is refused before allocating."""
    from torsioride_env.envs import vector

    monkeypatch.setattr(vector, "machine_memory", lambda: 50 * vector.VEHICLE_BYTES)
    with pytest.raises(ValueError, match="num_envs=1000 needs about"):
        gym.make_vec("TorsioRide-v0", num_envs=1000, vectorization_mode="vector_entry_point")
    gym.make_vec("TorsioRide-v0", num_envs=4, vectorization_mode="vector_entry_point").close()


def test_policy_layers_checked_against_weights(tmp_path, monkeypatch, capsys):
    """A policy config.json asking for a 6000x6000 network: refused before the network is built."""
    from agents.learning import policies, sb3
    from agents.runs.paths import PRETRAINED_DIR

    pol = shutil.copytree(PRETRAINED_DIR / "both_unloaded", tmp_path / "pol")
    cfg = json.loads((pol / "config.json").read_text())
    cfg["hyperparams"]["policy_kwargs"] = "dict(net_arch=[6000, 6000])"
    (pol / "config.json").write_text(json.dumps(cfg))

    def no_build(*a, **k):
        raise AssertionError("the network was built")

    monkeypatch.setattr(policies, "build_model", no_build)
    monkeypatch.setattr(sb3, "build_model", no_build)
    rc, lines = evaluate([*FAST, "--policy", pol], capsys)
    assert rc == 2 and len(lines) == 1 and "policy.pth" in lines[0] and "6000" in lines[0], lines


# ------------------------------------------------------------------------- the environment's input
@pytest.fixture(params=["single", "vector"])
def stepped(request):
    if request.param == "single":
        env = gym.make("TorsioRide-v0", episode_s=1.0).unwrapped
        shape = (4,)
    else:
        env = gym.make_vec("TorsioRide-v0", num_envs=2, vectorization_mode="vector_entry_point", episode_s=1.0)
        shape = (2, 4)
    env.reset(seed=0)
    yield env, shape
    env.close()


@pytest.mark.parametrize("bad, kind", [(np.nan, ValueError), (np.inf, ValueError), (-np.inf, ValueError),
                                       (1j, TypeError), (True, TypeError), ("0.5", TypeError)])
def test_actions_refused(stepped, bad, kind):
    """Non-finite values are refused (not clipped), complex, boolean and string actions raise
    TypeError; the environment stays usable."""
    env, shape = stepped
    with pytest.raises(kind):
        env.step(np.full(shape, bad))
    env.step(np.zeros(shape, np.float32))


def test_action_shape_named(stepped):
    env, shape = stepped
    with pytest.raises(ValueError) as e:
        env.step(np.zeros(int(np.prod(shape)) + 1, np.float32))
    assert str(shape) in str(e.value) and str((int(np.prod(shape)) + 1,)) in str(e.value)


def test_reset_options_checked(stepped):
    env, _ = stepped
    with pytest.raises(ValueError, match="junk"):
        env.reset(options={"junk": 1})
    env.reset(options=None)


@pytest.mark.parametrize("speed", [True, "5", 5 + 0j, float("nan")])
def test_speed_must_be_a_real_number(speed):
    with pytest.raises(ValueError, match="speed_kmh"):
        gym.make("TorsioRide-v0", speed_kmh=speed)
