"""Yardsticks and statistics: agents/evaluation/stats.py, agents/evaluation/bound.py, torsioride_env/control/mpc.py."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest

import torsioride_env  # noqa: F401  (registers TorsioRide-v0)
from agents.evaluation import bound as B
from agents.evaluation import stats
from agents.evaluation.episodes import run_episodes
from torsioride_env.control.registry import make_controller


def _env(axle="front", episode_s=1.0, **kw):
    return gym.make("TorsioRide-v0", axle=axle, obs_mode="state", episode_s=episode_s,
                    max_episode_steps=int(round(episode_s / 0.01)), **kw)


# ---------------------------------------------------------------------------------- statistics
def test_mean_ci_coverage_on_a_known_distribution():
    """95 % bootstrap interval of the mean of 16 normal values covers the true mean ~95 % of the time
    (percentile/BCa bootstraps of n = 16 under-cover slightly: 0.88..0.99 over 300 draws)."""
    rng = np.random.default_rng(1)
    hits = 0
    n_rep = 300
    for _ in range(n_rep):
        v = rng.normal(1.2, 0.1, 16)
        lo, hi = stats.mean_ci(v, rng, n_resamples=999)["ci"]
        hits += lo <= 1.2 <= hi
    assert 0.88 <= hits / n_rep <= 0.99, hits / n_rep


def test_paired_change_shifted_copy_excludes_zero_permuted_does_not():
    rng = np.random.default_rng(2)
    base = 1.2 * np.exp(rng.normal(0.0, 0.08, 16))  # per-terrain spread of +-8 %, as measured
    better = base * 0.99 * np.exp(rng.normal(0.0, 0.002, 16))  # 1 % better on every terrain
    ch = stats.paired_change(better, base, rng)
    assert stats.excludes_zero(ch["ci"]) and ch["ci"][0] < -1.0 < ch["ci"][1]
    assert abs(ch["mean"] + 1.0) < 0.2
    # the same 1 % is invisible without pairing: the interval of the means overlap
    a, b = stats.mean_ci(better, rng)["ci"], stats.mean_ci(base, rng)["ci"]
    assert a[1] > b[0]
    perm = stats.paired_change(rng.permutation(base), base, rng)
    assert not stats.excludes_zero(perm["ci"])


def test_gap_closed_known_answers():
    rng = np.random.default_rng(3)
    p = 1.2 * np.exp(rng.normal(0.0, 0.08, 16))
    b = p * rng.uniform(0.6, 0.8, 16)
    c = p - 0.3 * (p - b)
    g = stats.gap_closed(c, p, b, rng)
    assert g["mean"] == pytest.approx(0.3, rel=1e-12)
    assert g["ci"][0] <= 0.3 <= g["ci"][1] and g["ci"][1] - g["ci"][0] < 1e-9
    assert stats.gap_closed(p, p, b, rng)["mean"] == 0.0
    assert stats.gap_closed(b, p, b, rng)["mean"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="below passive"):
        stats.gap_closed(c, p, p, rng)


def test_terrain_summary_keys_and_validation():
    rng = np.random.default_rng(4)
    p = [1.0, 1.1, 1.2, 1.3]
    s = stats.terrain_summary({"passive": p, "x": [0.9, 1.0, 1.1, 1.2], "bound": [0.5, 0.6, 0.7, 0.8]}, rng)
    assert set(s["x"]) == {"per_terrain", "A8", "A8_ci", "change_vs_passive", "gap_closed"}
    assert s["x"]["per_terrain"] == [0.9, 1.0, 1.1, 1.2]
    assert s["x"]["gap_closed"]["mean"] == pytest.approx(0.4 / 2.0)
    with pytest.raises(ValueError, match="same terrains"):
        stats.paired_change([1.0, 2.0], [1.0], rng)
    with pytest.raises(ValueError, match="finite"):
        stats.mean_ci([np.nan], rng)
    assert stats.mean_ci([1.0], rng)["ci"] is None


def test_aggregate_runs_rliable():
    rng = np.random.default_rng(5)
    sc = {"A": rng.normal(0.20, 0.01, (5, 16)), "B": rng.normal(0.10, 0.01, (5, 16)),
          "C": rng.normal(0.10, 0.01, (5, 16))}
    out = stats.aggregate_runs(sc, np.random.default_rng(6), baseline="B", reps=500)
    lo, hi = out["iqm"]["A"]["ci"]
    assert lo <= out["iqm"]["A"]["value"] <= hi and abs(out["iqm"]["A"]["value"] - 0.2) < 0.01
    assert out["probability_of_improvement"]["A"]["ci"][0] > 0.95  # A beats B on every terrain
    lo, hi = out["probability_of_improvement"]["C"]["ci"]
    assert lo < 0.5 < hi  # same distribution: a tie
    again = stats.aggregate_runs(sc, np.random.default_rng(6), baseline="B", reps=500)
    assert again == out  # seeded
    with pytest.raises(ValueError, match="baseline"):
        stats.aggregate_runs(sc, rng, baseline="Z", reps=100)
    assert np.allclose(stats.improvement_score([[0.9, 1.8]], [1.0, 2.0]), [[0.1, 0.1]])
    metrics = pytest.importorskip("rliable.metrics", reason="rliable comes with the dev install")

    ties = np.round(sc["C"], 2)  # (with ties)
    for x, y in ((sc["A"], sc["B"]), (sc["C"], sc["B"]), (ties, np.round(sc["B"], 2))):
        assert stats._poi(x, y)[0] == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
    for k in sc:  # the point estimates computed without rliable equal rliable's
        assert out["iqm"][k]["value"] == pytest.approx(metrics.aggregate_iqm(sc[k]), abs=1e-12)
        assert out["mean"][k]["value"] == pytest.approx(metrics.aggregate_mean(sc[k]), abs=1e-12)


# ---------------------------------------------------------------------------------- bound
@pytest.fixture(scope="module")
def front_problem():
    env = _env("front", 1.0)
    P, face = B.problem_from_env(env, 10000)
    return env, P, face


def test_bound_gradient_matches_finite_differences(front_problem):
    _, P, _ = front_problem
    rng = np.random.default_rng(0)
    ct = P.ct_min + rng.uniform(0.0, 1.0, (P.K, P.nl)) * (P.ct_max - P.ct_min)
    fw = B.forward(P, ct, keep=True)
    g = B.gradient(P, fw)
    for k, l in [(0, 0), (7, 1), (50, 0), (P.K - 1, 1), (P.K - 2, 0)]:
        h = 1e-5 * (P.ct_max[l] - P.ct_min[l])
        cp, cm = ct.copy(), ct.copy()
        cp[k, l] += h
        cm[k, l] -= h
        fd = (B.forward(P, cp)["J"] - B.forward(P, cm)["J"]) / (2 * h)
        assert g[k, l] == pytest.approx(fd, rel=2e-5, abs=1e-6 * np.abs(g).max())


def test_bound_gradient_with_tire_lift_off():
    """On a rough terrain tires leave the ground; the adjoint through the lift-off force still
    gives the directional derivative (central differences along a random direction)."""
    env = _env("front", 1.0, roughness=6.0)
    P, _ = B.problem_from_env(env, 10003)
    ct = np.tile(P.ct_min, (P.K, 1))
    fw = B.forward(P, ct, keep=True)
    assert fw["lift_steps"] > 0
    g = B.gradient(P, fw)
    d = np.random.default_rng(1).uniform(0.0, 1.0, ct.shape) * (P.ct_max - P.ct_min)
    h = 1e-7
    fd = (B.forward(P, ct + h * d)["J"] - B.forward(P, ct)["J"]) / h  # (Ct_min: one-sided)
    assert np.sum(g * d) == pytest.approx(fd, rel=1e-3)


def test_model_replays_the_environment(front_problem):
    """A controller's applied damping, run through the bound's model, gives the env's A(8)."""
    env, P, _ = front_problem
    for name in ("passive", "clipped_lqr"):
        sched, a8_env = B.applied_damping(env, make_controller(name, env), 10000)
        assert B.forward(P, sched)["A8"] == pytest.approx(a8_env, rel=1e-9)


def test_bound_below_causal_laws_and_replays_in_the_env(front_problem):
    env, P, face = front_problem
    starts = {n: B.applied_damping(env, make_controller(n, env), 10000)[0] for n in ("passive", "clipped_lqr")}
    res = B.solve_bound(P, starts=starts, default_starts=False, maxiter=40, time_limit=20.0)
    law_a8 = {n: run_episodes(make_controller(n, env), dict(axle="front", obs_mode="state", episode_s=1.0,
                                                            max_episode_steps=100), [10000])["episodes"][0]["A8"]
              for n in ("passive", "skyhook", "add", "mixed", "clipped_lqr")}
    assert all(res.A8 < v for v in law_a8.values()), (res.A8, law_a8)
    assert res.starts["passive"]["A8"] < res.starts["passive"]["A8_start"]
    # replayed without actuator lag the schedule gives the optimised A(8) (float32 actions)
    ct_nom = face.model.ct_bar[P.bars[::2]]
    act, applied = B.lagged_actions(res.ct, P.ct_min, P.ct_max, ct_nom, 0.0, 0.0)
    kw0 = dict(axle="front", obs_mode="state", episode_s=1.0, max_episode_steps=100, actuator_lag=0.0)
    a8 = run_episodes(B.ScheduleController(act[None]), kw0, [10000])["episodes"][0]["A8"]
    assert a8 == pytest.approx(res.A8, rel=1e-5)
    assert np.allclose(applied, res.ct)


def test_lagged_actions_follow_an_achievable_schedule():
    lo, hi = np.array([1.0, 1.0]), np.array([10.0, 10.0])
    lm, le = 0.73, 0.51
    tgt = np.tile([4.0, 6.0], (20, 1))  # reachable from 5 in one step
    act, applied = B.lagged_actions(tgt, lo, hi, np.array([5.0, 5.0]), lm, le)
    assert np.allclose(applied, tgt) and np.all(np.abs(act) <= 1)
    _, applied = B.lagged_actions(np.tile([10.0, 1.0], (3, 1)), lo, hi, np.array([5.0, 5.0]), lm, le)
    assert applied[0, 0] < 10.0 and applied[0, 1] > 1.0  # not reachable through the lag: clipped


def test_make_problem_validates_inputs(front_problem):
    _, P, face = front_problem
    w = np.zeros((2 * 10 + 1, 8))
    with pytest.raises(ValueError, match="multiple of dt"):
        B.make_problem(face.model, tuple(face.links), face.ct_bounds, w, 0.005, 0.012, P.x0)
    with pytest.raises(ValueError, match="x0"):
        B.make_problem(face.model, tuple(face.links), face.ct_bounds, w, 0.005, 0.01, P.x0[:5])
    with pytest.raises(ValueError, match="ct_base"):
        B.make_problem(P.d.__class__.build(face.model, 0.005), tuple(face.links), face.ct_bounds,
                       w, 0.005, 0.01, P.x0)
    with pytest.raises(ValueError, match="terrain samples"):
        B.make_problem(face.model, tuple(face.links), face.ct_bounds, w[:-1], 0.005, 0.01, P.x0)


@pytest.mark.slow
def test_bound_30s_episode_within_60s_one_start():
    env = gym.make("TorsioRide-v0", axle="front", obs_mode="state")
    P, _ = B.problem_from_env(env, 10000)
    passive = B.applied_damping(env, make_controller("passive", env), 10000)
    t0 = time.perf_counter()
    res = B.solve_bound(P, starts={"passive": passive[0]}, default_starts=False, time_limit=55.0, maxiter=10000)
    assert time.perf_counter() - t0 < 65.0
    assert res.A8 < 0.9 * passive[1]


# ---------------------------------------------------------------------------------- MPC
def test_mpc_horizon_one_is_clipped_lqr():
    from torsioride_env.control.mpc import SemiActiveMPC

    env = _env("both", 1.0)
    lqr = make_controller("clipped_lqr", env)
    mpc = SemiActiveMPC(env, horizon=1, lag=False)
    obs, _ = env.reset(seed=10001)
    for _ in range(100):
        a_l, a_m = lqr(obs), mpc(obs)
        assert np.max(np.abs(a_l - a_m)) < 2e-5
        obs, *_ = env.step(a_l)


def test_mpc_horizon_one_is_lqg_on_sensors():
    """On the sensors track the MPC and lqg share the Kalman filter and the design: N = 1 is lqg."""
    from torsioride_env.control.mpc import SemiActiveMPC

    env = gym.make("TorsioRide-v0", axle="front", episode_s=1.0)
    lqg = make_controller("lqg", env)
    mpc = SemiActiveMPC(env, horizon=1, lag=False)
    obs, _ = env.reset(seed=10001)
    diff = []
    for _ in range(100):
        a_l, a_m = lqg(obs), mpc(obs)
        diff.append(np.max(np.abs(a_l - a_m)))
        obs, *_ = env.step(a_l)
    assert max(diff) < 2e-5


def test_mpc_runs_a_batch_on_both_tracks():
    from torsioride_env.control.mpc import SemiActiveMPC

    env = _env("front", 0.5)
    kw = dict(axle="front", obs_mode="state", episode_s=0.5, max_episode_steps=50)
    mpc = SemiActiveMPC(env, horizon=4, lag=False)
    both = run_episodes(mpc, kw, [10000, 10001])["episodes"]
    one = run_episodes(SemiActiveMPC(env, horizon=4, lag=False), kw, [10001])["episodes"]
    assert both[1]["A8"] == pytest.approx(one[0]["A8"], rel=1e-6)  # vehicles are independent
    assert mpc.time_per_step() > 0
    kws = dict(kw, obs_mode="sensors")
    ms = SemiActiveMPC(gym.make("TorsioRide-v0", **kws), horizon=3)
    both_s = run_episodes(ms, kws, [10000, 10001])["episodes"]
    one_s = run_episodes(SemiActiveMPC(gym.make("TorsioRide-v0", **kws), horizon=3), kws, [10001])["episodes"]
    assert both_s[1]["A8"] == pytest.approx(one_s[0]["A8"], rel=1e-6)  # the observer too
    with pytest.raises(ValueError, match="horizon"):
        SemiActiveMPC(env, horizon=0)


# ---------------------------------------------------------------------------------- bound over commands (evaluate.py)
def test_lag_adjoint_is_the_transpose_of_the_lag():
    rng = np.random.default_rng(3)
    lm, le = 0.55, 0.51
    x, y = rng.normal(size=(40, 2)), rng.normal(size=(40, 2))
    c0 = np.zeros(2)  # (the map is affine in c0: its linear part)
    assert np.sum(B.lag_apply(x, c0, lm, le) * y) == pytest.approx(np.sum(x * B.lag_adjoint(y, lm, le)), rel=1e-12)
    assert np.allclose(B.lag_apply(x, c0, 0.0, 0.0), x)


def test_command_bound_improves_its_start_and_replays_exactly_in_the_lagged_env(front_problem):
    """Through the default 15 ms actuator lag: the commands found are never worse than the start
    (a causal controller's realised commands) and the env, replaying them, gives the model's A(8)."""
    env, P, _ = front_problem
    u = env.unwrapped
    kw = dict(axle="front", obs_mode="state", episode_s=1.0, max_episode_steps=100)
    from agents.benchmark.yardsticks import Recorder

    rec = Recorder(make_controller("clipped_lqr", env))
    a8_lqr = run_episodes(rec, kw, [10000])["episodes"][0]["A8"]
    cmd0 = u.action_to_ct(rec.schedule()[0])
    res = B.solve_commands(P, {"clipped_lqr": cmd0}, u.ct_nominal, u.config.lag_weights, maxiter=200)
    assert res["starts"]["clipped_lqr"]["A8_start"] == pytest.approx(a8_lqr, rel=1e-6)
    assert res["A8"] < a8_lqr
    replay = run_episodes(B.ScheduleController(u.ct_to_action(res["cmd"])[None]), kw, [10000])["episodes"][0]["A8"]
    assert replay == pytest.approx(res["A8"], rel=1e-5)
    assert replay < a8_lqr
