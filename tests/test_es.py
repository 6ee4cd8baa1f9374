"""The from-scratch linear policy and its evolution-strategies training (agents/learning/es.py)."""

import json

import numpy as np
import pytest
from scipy import signal

from agents.learning.es import (
    LinearPolicy,
    LinearPolicyController,
    clipped_action,
    features,
    measured_inputs,
    rate_entries,
    settings,
    train,
)
from agents.runs.errors import AgentError
from torsioride_env.envs.vector import TorsioRideVectorEnv


def _policy(env, W=None, b=None, taus=(0.05, 0.3)):
    inputs = measured_inputs(env.obs_names)
    d = len(inputs)
    F = d * (1 + len(taus))
    nl = env.single_action_space.shape[0]
    rng = np.random.default_rng(1)
    return LinearPolicy(tuple(env.obs_names), inputs, taus, env.config.control_period, tuple(env.config.ct_range),
                        rng.normal(size=F), rng.uniform(1, 2, F),
                        np.zeros((nl, F)) if W is None else W, np.zeros(nl) if b is None else b,
                        rate_entries(env.obs_names, env.links), np.full(nl, 0.3))


def test_zero_parameters_are_the_passive_suspension():
    env = TorsioRideVectorEnv(num_envs=2, axle="both")
    ctl = LinearPolicyController(_policy(env), env)
    obs, _ = env.reset(seed=0)
    a = ctl(obs)
    np.testing.assert_allclose(env.action_to_ct(a), env.action_to_ct(env.passive_action()), rtol=1e-6)


def test_bias_is_the_log_damping_ratio():
    env = TorsioRideVectorEnv(num_envs=1, axle="rear")
    lo, hi = env.config.ct_range
    ctl = LinearPolicyController(_policy(env, b=np.array([0.5, -0.5])), env)
    obs, _ = env.reset(seed=0)
    ratio = env.action_to_ct(ctl(obs)) / env.ct_nominal
    np.testing.assert_allclose(ratio[0], [hi ** 0.5, lo ** 0.5], rtol=1e-6)


def test_the_damper_realises_the_requested_torque_where_it_can():
    """Ct r = requested torque when the request is dissipative and within range (up to eps in the
    feedback part); a request against the motion gives Ct_min, a large one Ct_max."""
    ct_range, kappa = (0.1, 10.0), np.array([0.3])
    r = np.array([[0.6]])
    u = np.array([[-0.5]])  # asks for more torque along the motion: harder damping
    a = clipped_action(u, np.zeros(1), r, kappa, ct_range)
    ratio = 0.1 + (a + 1) / 2 * (10 - 0.1)
    want = 1.0 - kappa * u * 0.6 / (0.6 ** 2 + (0.1 * kappa) ** 2)
    torque = (1.0 * 0.6 - kappa * u)  # requested, units Ct_nom x rate: realised within 0.3 %
    np.testing.assert_allclose(ratio * 0.6, torque, rtol=3e-3)
    np.testing.assert_allclose(ratio, want, rtol=1e-6)
    assert clipped_action(np.array([[100.0]]), np.zeros(1), r, kappa, ct_range)[0, 0] == -1.0
    assert clipped_action(np.array([[-100.0]]), np.zeros(1), r, kappa, ct_range)[0, 0] == pytest.approx(1.0)


def test_filters_are_first_order_low_passes():
    """The feature filters against scipy.signal.lfilter of the same sequence (initial state y_0 = o_0)."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 3))
    alphas = np.array([0.2, 0.03])
    filt, rows = None, []
    for t in range(len(x)):
        f, filt = features(x[t:t + 1], filt, alphas)
        rows.append(f[0])
    rows = np.array(rows)
    np.testing.assert_array_equal(rows[:, :3], x)
    for k, a in enumerate(alphas):
        # y_t = (1 - a) y_{t-1} + a x_t from y_0 = x_0: transposed direct form state z = (1 - a) y_0
        ref = np.stack([signal.lfilter([a], [1, -(1 - a)], x[1:, j], zi=[(1 - a) * x[0, j]])[0]
                        for j in range(3)], axis=1)
        np.testing.assert_allclose(rows[1:, 3 * (k + 1):3 * (k + 2)], ref, rtol=1e-12, atol=1e-12)


def test_single_and_batch_agree_and_reset_restarts_the_filters():
    env = TorsioRideVectorEnv(num_envs=3, axle="front")
    p = _policy(env, W=np.random.default_rng(2).normal(size=(2, 3 * len(measured_inputs(env.obs_names)))))
    batch, one = LinearPolicyController(p, env), LinearPolicyController(p, env)
    obs, _ = env.reset(seed=4)
    outs = []
    for _ in range(5):
        a = batch(obs)
        np.testing.assert_allclose(a[1], one(obs[1]), rtol=1e-6)
        outs.append(a)
        obs, *_ = env.step(a)
    batch.reset()
    obs0, _ = env.reset(seed=4)
    np.testing.assert_allclose(batch(obs0), outs[0], rtol=1e-6)


def test_json_round_trip_and_corrupt_files(tmp_path):
    env = TorsioRideVectorEnv(num_envs=1, axle="both")
    p = _policy(env, b=np.array([0.1, 0.2, 0.3, 0.4]))
    q = LinearPolicy.from_dict(json.loads(json.dumps(p.to_dict())))
    np.testing.assert_array_equal(q.theta(), p.theta())
    np.testing.assert_array_equal(q.scale, p.scale)
    bad = p.to_dict()
    bad["W"] = [[0.0]]
    with pytest.raises(AgentError):
        LinearPolicy.from_dict(bad)
    with pytest.raises(AgentError):
        LinearPolicy.from_dict({"format": "something else"})
    with pytest.raises(AgentError):  # trained on both axles, run on the front one
        LinearPolicyController(p, TorsioRideVectorEnv(num_envs=1, axle="front"))


def test_bad_settings_are_refused():
    with pytest.raises(AgentError):
        settings({"population": 0})
    with pytest.raises(AgentError):
        settings({"popsize": 8})


def test_es_learns_from_passive_and_the_folder_evaluates(tmp_path, capsys):
    """A short run on the rear axle (where softer damping pays): validation below passive, and the
    folder is a --policy of evaluate.py."""
    hp = {"population": 8, "sigma": 0.05, "w_scale": 0.3, "learning_rate": 0.02, "episode_s": 3.0,
          "taus": [0.3], "eval_every": 5, "norm_episodes": 4}
    out = tmp_path / "es"
    s = train("rear", "unloaded", 0, out, hp, timesteps=16 * 300 * 20, n_eval_episodes=4, progress=lambda m: None)
    assert s["env_steps"] == 16 * 300 * 20
    log = np.genfromtxt(out / "eval_log.csv", delimiter=",", names=True)
    assert len(log) == 4 and s["best_valid_change_pct"] == pytest.approx(log["valid_change_pct"].min(), abs=1e-4)
    assert s["best_valid_change_pct"] < -1.0
    from agents.cli.evaluate import main

    rc = main(["--axle", "rear", "--policy", str(out), "--controller", "passive", "--episodes", "4",
               "--json", str(tmp_path / "e.json")])
    assert rc == 0
    res = json.loads((tmp_path / "e.json").read_text())
    assert res["config"]["policy_label"] == "es"  # the run folder's name
    pol = res["controllers"]["es"]
    assert pol["change_vs_passive"]["mean"] < 0
