"""The bound of evaluate.py stops on counts and tests, never on time: it is reproducible and replayable."""

import gymnasium as gym
import numpy as np
import pytest

import torsioride_env  # noqa: F401
from agents.evaluation import bound as B
from torsioride_env.control.registry import make_controller
from agents.evaluation.episodes import run_episodes
from agents.benchmark.yardsticks import Recorder, run_bound
from torsioride_env.control import horizon as hz

KW = dict(axle="front", obs_mode="state", episode_s=1.0, max_episode_steps=100)


@pytest.fixture(scope="module")
def front():
    env = gym.make("TorsioRide-v0", **KW)
    P, _ = B.problem_from_env(env, 10000)
    rec = Recorder(make_controller("clipped_lqr", env))
    run_episodes(rec, KW, [10000])
    return env, P, env.unwrapped.action_to_ct(rec.schedule()[0])


def _solve(front, **kw):
    env, P, cmd0 = front
    u = env.unwrapped
    return B.solve_commands(P, {"clipped_lqr": cmd0}, u.ct_nominal, u.config.lag_weights, **kw)


def _record(res):
    return {k: v for k, v in res["starts"]["clipped_lqr"].items() if k != "seconds"}


def test_bound_is_deterministic(front):
    a, b = _solve(front, maxiter=60), _solve(front, maxiter=60)
    np.testing.assert_array_equal(a["cmd"], b["cmd"])
    assert a["A8"] == b["A8"]
    assert _record(a) == _record(b)


def test_bound_stops_on_its_convergence_test(front):
    res = _solve(front, maxiter=500, rtol=1e-2)
    r = res["starts"]["clipped_lqr"]
    assert r["stop"] == "last10" and 10 < r["iterations"] < 500
    assert r["last10_rel"] <= 1e-2
    assert r["converged"] == (r["last10_rel"] <= B.CONVERGED_RTOL)
    assert r["A8"] < r["A8_start"] and r["pg_norm"] >= r["pg_max"] >= 0.0
    capped = _solve(front, maxiter=5, rtol=0.0)["starts"]["clipped_lqr"]
    assert capped["stop"] == "maxiter" and capped["iterations"] == 5


@pytest.mark.skipif(not hz.HAVE_KERNEL, reason="the compiled horizon kernel is not built")
def test_bound_kernel_and_numpy_agree(front):
    a, b = _solve(front, maxiter=3, kernel=True), _solve(front, maxiter=3, kernel=False)
    assert a["A8"] == pytest.approx(b["A8"], rel=1e-9)


def test_bound_schedule_replays_in_a_fresh_env(front):
    """The commanded schedule, stepped through a fresh environment with the default lag, gives the
    model's A(8)."""
    env, P, _ = front
    res = _solve(front, maxiter=40)
    acts = env.unwrapped.ct_to_action(res["cmd"])
    fresh = gym.make("TorsioRide-v0", **KW)
    fresh.reset(seed=10000)
    for a in acts:
        _, _, term, trunc, info = fresh.step(a)
    assert term or trunc
    assert info["A8"] == pytest.approx(res["A8"], rel=1e-5)


def test_run_bound_records_convergence_and_schedules():
    kw = dict(KW)
    seeds = [10000, 10001]
    rec = Recorder(make_controller("clipped_lqr", gym.make("TorsioRide-v0", **kw)))
    eps = run_episodes(rec, kw, seeds)["episodes"]
    out = run_bound(kw, seeds, {"clipped_lqr": [e["A8"] for e in eps]}, {"clipped_lqr": rec.schedule()},
                    maxiter=15, workers=1, log=lambda m: None)
    assert out["actions"].shape == out["cmd"].shape == (2, 100, 2)
    assert [c["seed"] for c in out["convergence"]] == seeds
    for c in out["convergence"]:
        assert c["iterations"] <= 15 and c["start"] in ("clipped_lqr", "best_constant")
    for s in seeds:
        assert set(out["runs"][str(s)]["starts"]) == {"clipped_lqr", "best_constant"}
    assert out["per_terrain"] == pytest.approx(out["replay_A8"])
    assert np.all(np.array(out["per_terrain"]) < np.array([e["A8"] for e in eps]))
