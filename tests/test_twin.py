"""The passive-twin reward (torsioride_env.twin): action-independent offset, same optimal policy,
lower return variance, the same on the single and the native vector env."""

import numpy as np
import pytest

from torsioride_env.envs.torsioride import TorsioRideEnv
from torsioride_env.envs.vector import TorsioRideVectorEnv
from torsioride_env.twin import PassiveTwinReward, PassiveTwinRewardVector

KW = dict(axle="both", episode_s=2.0, preroll_s=1.0)


def _episode(env, seed, policy):
    obs, _ = env.reset(seed=seed)
    rs, twins, raws = [], [], []
    done = False
    k = 0
    while not done:
        obs, r, term, trunc, info = env.step(policy(k))
        rs.append(r)
        twins.append(info.get("reward_twin", np.nan))
        raws.append(info.get("reward_env", r))
        done = term or trunc
        k += 1
    return np.array(rs), np.array(twins), np.array(raws)


def _policies(n):
    g = np.random.default_rng(3)
    seq = g.uniform(-1, 1, (400, n)).astype(np.float32)
    return {"soft": lambda k: -np.ones(n, np.float32), "random": lambda k: seq[k]}


def test_twin_offset_is_action_independent_and_keeps_policy_ranking():
    env = PassiveTwinReward(TorsioRideEnv(**KW))
    pol = _policies(env.action_space.shape[0])
    r1, t1, e1 = _episode(env, 11, pol["soft"])
    r2, t2, e2 = _episode(env, 11, pol["random"])
    # the twin's reward does not depend on the agent's actions (same process, same operations)
    np.testing.assert_array_equal(t1, t2)
    assert not np.array_equal(e1, e2)  # while the agent's own rewards differ
    np.testing.assert_allclose(r1, e1 - t1, rtol=0, atol=0)
    # the difference between two policies' returns is the same under both rewards:
    # the optimal policy is unchanged
    d_twin, d_env = r1.sum() - r2.sum(), e1.sum() - e2.sum()
    assert abs(d_twin - d_env) <= 1e-9 * max(1.0, abs(d_env))


def test_twin_reward_is_that_of_an_independent_passive_vehicle():
    env = PassiveTwinReward(TorsioRideEnv(**KW))
    pas = TorsioRideEnv(**KW)
    a0 = pas.passive_action()
    _, t, _ = _episode(env, 5, _policies(env.action_space.shape[0])["random"])
    ref, _, _ = _episode(pas, 5, lambda k: a0)
    np.testing.assert_allclose(t, ref, rtol=1e-12, atol=1e-15)
    # the passive vehicle's own difference reward is zero at every step
    r, _, _ = _episode(env, 5, lambda k: a0)
    assert np.max(np.abs(r)) <= 1e-12 * np.max(np.abs(ref))


def test_twin_cuts_return_variance_across_terrains():
    env = PassiveTwinReward(TorsioRideEnv(**KW))
    # a policy near passive, as at the start of learning: the terrain-driven part of the return,
    # which the twin cancels, dominates its variance
    a0 = env.unwrapped.passive_action()
    jit = np.random.default_rng(1).uniform(-0.2, 0.2, (400, a0.size)).astype(np.float32)
    near = lambda k: np.clip(a0 + jit[k], -1, 1)  # noqa: E731
    R, E = [], []
    for s in range(6):
        r, _, e = _episode(env, 100 + s, near)
        R.append(r.sum())
        E.append(e.sum())
    assert np.std(R) < 0.1 * np.std(E), (np.std(R), np.std(E))


def test_vector_twin_matches_single_through_autoreset():
    n = 3
    venv = PassiveTwinRewardVector(TorsioRideVectorEnv(num_envs=n, **KW))
    nl = venv.single_action_space.shape[0]
    g = np.random.default_rng(0)
    steps = 200 + 1 + 50  # an episode, the autoreset step, part of the next
    acts = g.uniform(-1, 1, (steps, n, nl)).astype(np.float32)
    venv.reset(seed=7)
    R = np.empty((steps, n))
    for k in range(steps):
        _, R[k], term, trunc, info = venv.step(acts[k])
        assert not term.any()
    for i in range(n):
        env = PassiveTwinReward(TorsioRideEnv(**KW))
        env.reset(seed=7 + i)
        for k in range(200):
            _, r, _, trunc, _ = env.step(acts[k, i])
            assert r == pytest.approx(R[k, i], rel=1e-9, abs=1e-12)
        assert trunc
        assert R[200, i] == 0.0  # the autoreset step
        env.reset()  # the next episode continues the generator, as the vector env's autoreset does
        for k in range(201, steps):
            _, r, _, _, _ = env.step(acts[k, i])
            assert r == pytest.approx(R[k, i], rel=1e-9, abs=1e-12)


def test_twin_refuses_unbounded_episode():
    with pytest.raises(ValueError, match="bounded episode"):
        PassiveTwinReward(TorsioRideEnv(axle="both", episode_s=None))


def test_twin_as_a_recipe_option():
    """The passive-twin reward as the first ``env_wrapper`` entry of a recipe: train.py reads it
    (``twin_reward``), applies its vector mirror to the training vehicles, and a vehicle at the
    passive action then earns exactly 0; misplaced or with arguments it is refused."""
    import numpy as np

    from agents.learning.recipes import RecipeError, split_hyperparams, twin_of_wrappers
    from agents.learning.sb3 import make_sb3_vec_env
    from agents.runs.errors import AgentError
    from torsioride_env.twin import PassiveTwinReward, PassiveTwinRewardVector
    from torsioride_env.wrappers import vector_mirror

    assert vector_mirror(PassiveTwinReward) is PassiveTwinRewardVector
    wr = ["torsioride_env.twin.PassiveTwinReward", "torsioride_env.wrappers.LogRatioAction"]
    _, run = split_hyperparams({"env_wrapper": wr}, "ppo")
    assert run["twin_reward"] is True and run["action_param"] == "log_ratio"
    assert split_hyperparams({"env_wrapper": wr[1:]}, "ppo")[1]["twin_reward"] is False
    for bad in (wr[::-1], [{wr[0]: {"x": 1}}, wr[1]]):
        with pytest.raises(RecipeError, match="comes first"):
            twin_of_wrappers(bad)
    with pytest.raises(AgentError, match="comes first"):
        split_hyperparams({"env_wrapper": wr[::-1]}, "ppo")
    v = make_sb3_vec_env({"axle": "front", "preroll_s": 0.2}, 3, "train", seed=0, twin=True, action_param="log_ratio")
    v.reset()
    for _ in range(5):
        _, r, _, _ = v.step(np.zeros((3, 2), np.float32))
        np.testing.assert_array_equal(r, 0.0)
    _, r, _, _ = v.step(np.ones((3, 2), np.float32))
    assert np.all(r != 0.0)
    v.close()
