"""Agents, train.py and evaluate.py.  Fast: the whole file runs in well under 3 minutes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
AXLES = ("front", "rear", "both")
CLASSIC = ("skyhook_onoff", "skyhook", "groundhook", "add", "mixed", "clipped_lqr", "lqg")
PREVIEW = ("preview_lqg",)  # the wheelbase-preview baseline (torsioride_env/control/preview.py): a built-in, not a classic law


def run(script, *args, timeout=300):
    return subprocess.run([sys.executable, str(ROOT / script), *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def assert_clean_error(p):
    assert p.returncode != 0, p.stdout + p.stderr
    assert "Traceback" not in p.stderr, p.stderr
    lines = [l for l in p.stderr.strip().splitlines() if l.strip()]
    assert len(lines) == 1, p.stderr
    assert "error" in lines[0]


# --------------------------------------------------------------------------------------- train.py
@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """The smoke test of training: ``python train.py --axle both --timesteps 2000 --out DIR``.
    Its cost is measured as the child's CPU time (user + system), which other processes on the machine do not
    inflate as it does the wall time; the timeout only guards against a hang."""
    import resource

    out = tmp_path_factory.mktemp("smoke") / "run"
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = run("train.py", "--axle", "both", "--timesteps", 2000, "--out", out, timeout=900)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    assert p.returncode == 0, p.stderr[-3000:]
    return out, p, cpu


def test_train_smoke_end_to_end(smoke_run):
    out, p, cpu = smoke_run
    assert cpu < 180, f"the smoke training used {cpu:.0f} s of CPU"  # (measured: 33 s)
    for f in ("model.zip", "vecnormalize.json", "best_model.zip", "best_vecnormalize.json", "config.json",
              "progress.json", "evaluations.npz", "eval_log.csv", "final_eval.json"):
        assert (out / f).is_file(), f
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["algo"] == "sac" and cfg["env_kwargs"]["axle"] == "both"
    assert "train.py" in cfg["command"] and cfg["total_timesteps"] >= 2000
    assert cfg["history"][-1]["steps_per_s"] > 0
    res = json.loads((out / "final_eval.json").read_text())["controllers"]
    assert set(res) == {"passive", "policy"}
    assert "A(8)" in p.stdout and "policy" in p.stdout and "passive" in p.stdout
    # what it trains, in one line, and the warning that 2000 steps take no gradient step
    assert "training SAC for 2000 steps (8 vehicles)" in p.stdout and "track sensors" in p.stdout
    assert "action residual over lqg" in p.stdout and "recipe " in p.stdout
    assert "below learning_starts = 10000" in p.stderr


def test_train_resume(smoke_run, tmp_path):
    import shutil

    out, _, _ = smoke_run
    run_dir = tmp_path / "resume"
    shutil.copytree(out, run_dir)
    p = run("train.py", "--resume", run_dir, "--timesteps", 400, "--final-episodes", 1, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    cfg = json.loads((run_dir / "config.json").read_text())
    assert len(cfg["history"]) == 2 and cfg["total_timesteps"] >= 2400


# --------------------------------------------------------------------------------------- evaluate.py
def _eval_all(axle, path, *extra):
    return run("evaluate.py", "--axle", axle, "--all", "--episodes", 2, "--episode-s", 1, "--json", path, *extra)


@pytest.mark.parametrize("axle", AXLES)
def test_evaluate_all_controllers_every_axle(axle, tmp_path):
    p = _eval_all(axle, tmp_path / "r.json")
    assert p.returncode == 0, p.stderr[-3000:]
    d = json.loads((tmp_path / "r.json").read_text())
    assert set(d) >= {"controllers", "config"}
    names = {"passive", "best_constant", *CLASSIC, *PREVIEW}
    assert set(d["controllers"]) == names
    for name, r in d["controllers"].items():
        for k in ("A8", "a_v", "weighted", "unweighted", "A8_change_pct", "damper_power_rms", "travel_rms"):
            assert k in r, (name, k)
        assert set(r["weighted"]) == set(r["unweighted"]) == {"x", "y", "z", "roll", "pitch"}
        assert np.isfinite(r["A8"]) and r["A8"] > 0
        assert abs(r["A8"] - r["a_v"] / np.sqrt(2)) < 1e-9
    assert d["controllers"]["passive"]["A8_change_pct"] == 0.0
    assert d["config"]["axle"] == axle and d["config"]["seeds"] == [10000, 10001]


def test_evaluate_deterministic(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for path in (a, b):
        p = run("evaluate.py", "--axle", "front", "--controller", "passive,best_constant,add", "--episodes", 2,
                "--episode-s", 1, "--json", path)
        assert p.returncode == 0, p.stderr[-2000:]
    # every result but the controllers' measured compute time (a wall-clock figure)
    ra, rb = (json.loads(f.read_text())["controllers"] for f in (a, b))
    for r in (ra, rb):
        for c in r.values():
            assert c.pop("compute_ms")["mean"] > 0
    assert ra == rb


def test_evaluate_policy_and_plot(smoke_run, tmp_path):
    out, _, _ = smoke_run
    png = tmp_path / "psd.png"
    p = run("evaluate.py", "--axle", "both", "--policy", out, "--controller", "skyhook", "--episodes", 1,
            "--episode-s", 2, "--json", tmp_path / "p.json", "--plot", png)
    assert p.returncode == 0, p.stderr[-3000:]
    d = json.loads((tmp_path / "p.json").read_text())["controllers"]
    assert set(d) == {"passive", "skyhook", Path(out).name}  # the agent is named by its run folder
    assert png.is_file() and png.stat().st_size > 10_000


# --------------------------------------------------------------------------------------- bad input
def test_bad_input_train(tmp_path):
    assert_clean_error(run("train.py", "--axle", "middle", "--timesteps", 10, "--out", tmp_path / "x"))
    assert_clean_error(run("train.py", "--axle", "both", "--algo", "dqn", "--timesteps", 10, "--out", tmp_path / "x"))
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert_clean_error(run("train.py", "--axle", "both", "--timesteps", 10, "--out", blocker / "sub"))
    assert_clean_error(run("train.py", "--resume", tmp_path / "nothing", "--timesteps", 10))


def test_bad_input_evaluate(smoke_run, tmp_path):
    out, _, _ = smoke_run
    assert_clean_error(run("evaluate.py", "--axle", "middle", "--controller", "passive"))
    assert_clean_error(run("evaluate.py", "--axle", "both", "--controller", "nonsense"))
    assert_clean_error(run("evaluate.py", "--axle", "both", "--policy", tmp_path / "missing.zip"))
    bad = tmp_path / "corrupt.zip"
    bad.write_bytes(b"not a zip file at all")
    assert_clean_error(run("evaluate.py", "--axle", "both", "--policy", bad, "--episode-s", 1, "--episodes", 1))
    # a policy trained for both axles does not fit the front-only set-up (action 4 vs 2)
    p = run("evaluate.py", "--axle", "front", "--policy", out, "--episode-s", 1, "--episodes", 1)
    assert_clean_error(p)
    assert "does not fit" in p.stderr
    assert_clean_error(run("evaluate.py", "--axle", "both", "--controller", "passive", "--episode-s", 1,
                           "--json", tmp_path / "no" / "such" / "dir.json"))


# --------------------------------------------------------------------------------------- units
def test_best_constant_search_beats_nominal():
    from torsioride_env.control.best_constant import best_constant_ct

    for axle in ("front", "rear"):
        r = best_constant_ct(axle)
        assert r.A8 <= r.A8_nominal
        assert all(0.1 - 1e-9 <= v <= 10 + 1e-9 for v in r.ratio.values())


def test_controllers_interface_batch():
    import gymnasium as gym

    import torsioride_env  # noqa: F401
    from torsioride_env.control.registry import BUILTIN, controller_obs_mode, make_controller

    for name in BUILTIN:
        mode = controller_obs_mode(name) or "sensors"
        env = gym.make("TorsioRide-v0", axle="rear", obs_mode=mode, episode_s=0.5, max_episode_steps=50)
        c = make_controller(name, env)
        c.reset()
        obs, _ = env.reset(seed=1)
        a = c(obs)
        assert a.shape == (2,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
        ab = c(np.stack([obs, obs, obs]))
        assert ab.shape == (3, 2)
        env.step(a)
    env = gym.make("TorsioRide-v0", axle="rear", obs_mode="sensors")
    with pytest.raises(ValueError, match="state"):
        make_controller("clipped_lqr", env)  # the oracle law
    with pytest.raises(ValueError, match="sensors"):
        make_controller("lqg", gym.make("TorsioRide-v0", axle="rear", obs_mode="state"))


def test_clipped_lqr_limits():
    """With a prohibitive effort weight the LQR requests no extra torque, so the clipped law sets the
    nominal damping (the passive action) whatever the state; with the tuned weight it does not."""
    import gymnasium as gym

    import torsioride_env  # noqa: F401
    from torsioride_env.control.laws import passive
    from torsioride_env.control.lqr import ClippedLQR

    env = gym.make("TorsioRide-v0", axle="both", obs_mode="state", episode_s=1.0, max_episode_steps=100)
    obs, _ = env.reset(seed=3)
    lazy, tuned = ClippedLQR(env, rho=1e6), ClippedLQR(env)
    assert np.max(np.abs(lazy.K)) < 1e-6 * np.max(np.abs(tuned.K))
    a_pass = passive(env).action
    diff = 0.0
    for _ in range(40):
        np.testing.assert_allclose(lazy(obs), a_pass, atol=1e-5)
        a = tuned(obs)
        diff = max(diff, float(np.max(np.abs(a - a_pass))))
        obs, *_ = env.step(a)
    assert diff > 0.1
    with pytest.raises(ValueError, match="state"):
        ClippedLQR(gym.make("TorsioRide-v0", axle="both"))


def test_vec_adapter_same_step_autoreset():
    from agents.evaluation.episodes import make_vec_env
    from torsioride_env.sb3 import GymVectorToSB3

    v = GymVectorToSB3(make_vec_env(3, axle="front", episode_s=0.05), seed_mode="train", seed=0)
    obs = v.reset()
    assert obs.shape == (3, v.observation_space.shape[0])
    for k in range(5):
        obs, rew, done, infos = v.step(np.zeros((3, 2), np.float32))
        if k < 4:
            assert not done.any()
    assert done.all()
    assert all("terminal_observation" in i and i["TimeLimit.truncated"] for i in infos)
    assert all("A8" in i for i in infos)
    # the returned observation is the first of the next episode, not the terminal one
    assert not np.allclose(obs, np.stack([i["terminal_observation"] for i in infos]))
    obs, rew, done, infos = v.step(np.zeros((3, 2), np.float32))
    assert not done.any() and np.all(rew != 0)


def test_hyperparam_files():
    from agents.learning.recipes import ALGOS, load_hyperparams, split_hyperparams

    for algo in ALGOS:
        kw, run_ = split_hyperparams(load_hyperparams(algo))
        assert "policy" in kw and run_["n_timesteps"] > 0 and run_["n_envs"] >= 1
    # every shipped file (the pretrained agents' recipes too) parses, and every pretrained agent
    # names a file that exists
    from agents.learning.recipes import HYPERPARAMS_DIR
    from agents.runs.paths import PRETRAINED_DIR

    files = sorted(HYPERPARAMS_DIR.glob("*.yml"))
    assert len(files) >= len(ALGOS) + 3
    for f in files:
        kw, run_ = split_hyperparams(load_hyperparams("sac", f))
        assert "policy" in kw and run_["n_timesteps"] > 0, f
    for cfg in PRETRAINED_DIR.glob("*/config.json"):
        hp = json.loads(cfg.read_text())["hyperparams_file"]
        assert (HYPERPARAMS_DIR.parent.parent / hp).is_file(), (cfg, hp)


def test_log_ratio_action_parametrisation():
    """u = 0 is the passive damping, u = -1 / +1 the ends of ct_range, equal steps equal factors."""
    import gymnasium as gym

    from agents.learning.policies import agent_to_env_action

    env = gym.make("TorsioRide-v0", axle="front", preroll_s=0.0)
    u = env.unwrapped
    ct = lambda x: u.ct_from_action(agent_to_env_action(np.full(2, x), "log_ratio"))  # noqa: E731
    nom = u.ct_from_action(u.passive_action())
    np.testing.assert_allclose(ct(0.0), nom, rtol=1e-6)
    np.testing.assert_allclose(ct(-1.0), 0.1 * nom, rtol=1e-6)
    np.testing.assert_allclose(ct(1.0), 10.0 * nom, rtol=1e-6)
    np.testing.assert_allclose(ct(0.5) / nom, np.sqrt(10.0), rtol=1e-5)
    np.testing.assert_array_equal(agent_to_env_action(np.array([0.3, -0.2]), "affine"), np.float32([0.3, -0.2]))


def test_residual_action_parametrisation():
    """residual:<law>: u = 0 reproduces the classic law, u = +-1 scales its damping by 10**+-0.5."""
    import gymnasium as gym

    from agents.learning.policies import RESIDUAL_SPAN, ActionMap
    from torsioride_env.control.registry import make_controller

    venv = gym.make_vec("TorsioRide-v0", num_envs=2, vectorization_mode="vector_entry_point", axle="both",
                        obs_mode="state", preroll_s=0.5)
    obs, _ = venv.reset(seed=3)
    amap0, amap1 = ActionMap("residual:add", venv), ActionMap("residual:add", venv)  # the law has memory:
    law = make_controller("add", venv)  # one instance per stream of calls
    core = venv.unwrapped.core
    for _ in range(5):
        base = law(obs)
        a0 = amap0(np.zeros((2, 4)), obs)
        np.testing.assert_allclose(core.action_to_ct(a0), core.action_to_ct(base), rtol=1e-5)
        up = core.action_to_ct(amap1(np.ones((2, 4)), obs)) / core.action_to_ct(base)
        expect = np.minimum(10.0 ** RESIDUAL_SPAN, core.ct_max / core.action_to_ct(base))
        np.testing.assert_allclose(up, expect, rtol=1e-5)
        obs, *_ = venv.step(base)
    with pytest.raises(Exception, match="action_param"):
        ActionMap("residual_add", venv)


def test_residual_span_option(tmp_path):
    """``residual_span``: u = +-1 scales the base law's damping by ct_range[1] ** +-span (default 0.5)."""
    import gymnasium as gym

    from agents.learning.policies import RESIDUAL_SPAN, ActionMap
    from agents.runs.errors import AgentError
    from torsioride_env.control.registry import make_controller

    venv = gym.make_vec("TorsioRide-v0", num_envs=2, vectorization_mode="vector_entry_point", axle="both",
                        obs_mode="state", preroll_s=0.5)
    obs, _ = venv.reset(seed=4)
    core = venv.unwrapped.core
    law = make_controller("clipped_lqr", venv)
    base = core.action_to_ct(law(obs))
    for span in (None, 0.2):
        amap = ActionMap("residual:clipped_lqr", venv, residual_span=span)
        s = RESIDUAL_SPAN if span is None else span
        up = core.action_to_ct(amap(np.ones((2, 4)), obs)) / base
        dn = core.action_to_ct(amap(-np.ones((2, 4)), obs)) / base
        np.testing.assert_allclose(up, np.minimum(10.0 ** s, core.ct_max / base), rtol=1e-5)
        np.testing.assert_allclose(dn, np.maximum(10.0 ** -s, core.ct_min / base), rtol=1e-5)
    with pytest.raises(AgentError, match="residual_span"):
        ActionMap("residual:clipped_lqr", venv, residual_span=0.0)
    # a run folder keeps its span; one without the key (runs trained before it existed) the default
    import shutil

    from agents.learning.policies import load_policy
    from agents.runs.paths import PRETRAINED_DIR

    pol = load_policy("pretrained:oracle", "both", "loaded")
    pol.check_env(venv)
    assert pol._amap.residual_span == 0.25  # agents/hyperparams/sac_clipped_start.yml
    old = tmp_path / "old_run"
    shutil.copytree(PRETRAINED_DIR / "both_loaded_oracle", old)
    cfg = json.loads((old / "config.json").read_text())
    cfg.pop("residual_span")
    cfg["hyperparams"].pop("residual_span")
    (old / "config.json").write_text(json.dumps(cfg))
    pol = load_policy(str(old), "both", "loaded")
    pol.check_env(venv)
    assert pol._amap.residual_span == RESIDUAL_SPAN


def test_sac_actor_init_and_actor_step_size_callbacks():
    """agents.learning.callbacks.InitActorOutput starts a new SAC exactly at u = 0 with a set exploration
    std (a resumed model is left alone); ActorStepSize scales only the actor's (and entropy
    coefficient's) optimizer steps: Adam's first step moves each weight by about its learning
    rate, so the actor moves by scale x lr, the critic by lr, and nothing during the delay."""
    import torch
    from stable_baselines3.common.logger import Logger

    from agents.learning.callbacks import ActorStepSize, InitActorOutput
    from agents.learning.recipes import algo_class
    from agents.learning.sb3 import make_sb3_vec_env

    env = make_sb3_vec_env({"axle": "both", "obs_mode": "state", "episode_s": 0.5}, 2, "train",
                           action_param="residual:clipped_lqr", residual_span=0.25)

    model = algo_class("sac")("MlpPolicy", env, policy_kwargs={"net_arch": [16, 16]}, device="cpu", seed=0)
    cb = InitActorOutput(zero_mean=True, log_std=-3.0)
    cb.init_callback(model)
    cb.on_training_start({}, {})
    obs = env.reset()
    act, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(act, np.zeros_like(act))
    with torch.no_grad():
        _, log_std, _ = model.actor.get_action_dist_params(torch.as_tensor(obs))
    np.testing.assert_allclose(log_std.numpy(), -3.0)
    resumed = algo_class("sac")("MlpPolicy", env, policy_kwargs={"net_arch": [16, 16]}, device="cpu", seed=0)
    before = [p.detach().clone() for p in resumed.actor.parameters()]
    resumed.num_timesteps = 100
    cb = InitActorOutput(zero_mean=True)
    cb.init_callback(resumed)
    cb.on_training_start({}, {})
    assert all(torch.equal(a, b) for a, b in zip(before, resumed.actor.parameters()))

    def first_step(delay, scale):
        m = algo_class("sac")("MlpPolicy", env, learning_rate=1e-3, learning_starts=0, batch_size=16,
                              policy_kwargs={"net_arch": [16, 16]}, device="cpu", seed=0)
        m.set_logger(Logger(folder=None, output_formats=[]))
        m.learn(32)  # some transitions in the buffer (and gradient steps; their Adam state is reset below)
        for opt in (m.actor.optimizer, m.critic.optimizer, m.ent_coef_optimizer):
            opt.state.clear()
        cb = ActorStepSize(scale=scale, delay=delay)
        cb.init_callback(m)
        m._n_updates = 0
        a0 = [p.detach().clone() for p in m.actor.parameters()]
        c0 = [p.detach().clone() for p in m.critic.parameters()]
        m.train(gradient_steps=1, batch_size=16)
        da = max(float((p.detach() - q).abs().max()) for p, q in zip(m.actor.parameters(), a0))
        dc = max(float((p.detach() - q).abs().max()) for p, q in zip(m.critic.parameters(), c0))
        lr_after = m.actor.optimizer.param_groups[0]["lr"]
        return da, dc, lr_after

    da, dc, lr_after = first_step(delay=0, scale=0.1)
    assert da == pytest.approx(1e-4, rel=1e-3) and dc == pytest.approx(1e-3, rel=1e-3)
    assert lr_after == pytest.approx(1e-3)  # restored after the step: SB3's schedule untouched
    da, dc, _ = first_step(delay=10, scale=0.1)
    assert da == 0.0 and dc == pytest.approx(1e-3, rel=1e-3)
    da, _, _ = first_step(delay=0, scale=1.0)
    assert da == pytest.approx(1e-3, rel=1e-3)  # scale 1: plain SAC
    with pytest.raises(ValueError, match="scale"):
        ActorStepSize(scale=-1)
    env.close()
