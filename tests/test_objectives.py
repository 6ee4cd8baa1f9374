"""Road holding, roll, energy and the constrained task (torsioride_env/envs/objectives.py)."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import torsioride_env  # noqa: F401
from torsioride_env import metrics, spectral
from torsioride_env.envs import TorsioRideEnv
from torsioride_env.envs.vector import TorsioRideVectorEnv


def _passive_episode(env):
    env.reset(seed=10000)
    a = env.passive_action()
    infos, done = [], False
    while not done:
        _, _, term, trunc, info = env.step(a)
        infos.append(info)
        done = term or trunc
    return infos


def test_episode_end_info_has_every_objective_key():
    info = _passive_episode(TorsioRideEnv(episode_s=2.0))[-1]
    for m in metrics.METRICS:
        if m.group in ("road_holding", "roll") or m.name in ("energy.damper_power_mean_W", "energy.damper_energy_J"):
            assert np.isfinite(info[m.group][m.field]), m.name


def test_zero_excitation_gives_zero_dynamic_load_and_linear_scaling():
    # a linear vehicle (no lift-off, no stop contact): dlc_rms scales with the terrain amplitude,
    # i.e. with sqrt(roughness), and vanishes with it (the static equilibrium carries F0 exactly)
    a = _passive_episode(TorsioRideEnv(episode_s=5.0, roughness=1.0))[-1]
    b = _passive_episode(TorsioRideEnv(episode_s=5.0, roughness=1e-8))[-1]
    assert a["road_holding"]["lift_off_share"] == 0.0
    for g, k in (("road_holding", "dlc_rms"), ("road_holding", "dlc_peak"), ("roll", "angle_rms_rad"),
                 ("roll", "angle_peak_rad")):
        assert a[g][k] > 0
        assert b[g][k] == pytest.approx(a[g][k] * 1e-4, rel=1e-6), (g, k)
    # the load transfer ratio divides by the axle's load, which varies: linear only in the small
    assert 0 < b["roll"]["ltr_rms"] < 1.1e-4 * a["roll"]["ltr_rms"]


def test_symmetric_excitation_gives_no_roll_and_no_load_transfer():
    env = TorsioRideVectorEnv(num_envs=2, episode_s=5.0)
    spec = dataclasses.replace(env.core.spec, coherence_cutoff_n=1e6)  # left track = right track
    env = TorsioRideVectorEnv(num_envs=2, episode_s=5.0, roughness=spec)
    env.reset(seed=1)
    for _ in range(500):
        env.step(env.passive_action())
    s = env.episode_objectives()
    assert (s["road_holding"]["dlc_rms"] > 0.05).all()
    assert (s["roll"]["ltr_peak"] < 1e-8).all() and (s["roll"]["angle_peak_rad"] < 1e-10).all()


def test_damper_energy_is_the_integral_of_the_damper_power():
    env = TorsioRideEnv(episode_s=3.0)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    p, done = [], False
    while not done:
        _, _, _, done, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        p.append(info["damper_power"])
    tc = env.config.control_period
    assert info["energy"]["damper_energy_J"] == pytest.approx(sum(p) * tc, rel=1e-12)
    assert info["energy"]["damper_power_mean_W"] == pytest.approx(np.mean(p), rel=1e-12)


def test_time_domain_dynamic_load_agrees_with_the_frequency_domain():
    # passive, 8 independent 30 s terrains: the mean square of each wheel's DLC against the
    # linear model's exact rms (spectral.tire_force_rms / F0), within 4 standard errors of the mean
    n = 8
    env = TorsioRideVectorEnv(num_envs=n)
    env.reset(seed=100)
    a = env.passive_action()
    for _ in range(env.config.episode_steps):
        env.step(a)
    obj = env._obj
    obj.flush()
    ms = obj.sq[:, :4] / obj.n[:, None]  # per vehicle and wheel
    fd = spectral.tire_force_rms(env.model, env.core.speed, spec=env.core.spec) / env.core.F0
    se = ms.std(axis=0, ddof=1) / np.sqrt(n)
    assert (np.abs(ms.mean(axis=0) - fd ** 2) < 4 * se).all(), (np.sqrt(ms.mean(axis=0)), fd)


def test_vector_env_reproduces_single_env_objectives():
    single = _passive_episode(TorsioRideEnv(episode_s=2.0))[-1]
    venv = TorsioRideVectorEnv(num_envs=2, episode_s=2.0)
    venv.reset(seed=10000)
    for _ in range(200):
        _, _, _, trunc, info = venv.step(venv.passive_action())
    assert trunc.all()
    for g in ("road_holding", "roll", "energy"):
        for k, v in single[g].items():
            assert info[g][k][0] == pytest.approx(v, rel=1e-9, abs=1e-12), (g, k)
    # autoreset: the next episode's figures start afresh
    venv.step(venv.passive_action())
    for _ in range(200):
        _, _, _, trunc, info2 = venv.step(venv.passive_action())
    assert info2["road_holding"]["dlc_rms"][1] != info["road_holding"]["dlc_rms"][1]


def test_cost_option_passes_the_checker_and_is_zero_below_the_limit():
    env = gym.make("TorsioRide-v0", cost="tire_load", cost_limit=0.3)
    check_env(env.unwrapped)
    infos = _passive_episode(env.unwrapped)
    last = infos[-1]
    costs = np.array([i["cost"] for i in infos])
    assert last["episode_cost"] == pytest.approx(costs.sum(), rel=1e-12)
    peak = last["road_holding"]["dlc_peak"]
    assert (costs >= 0).all() and costs.max() == pytest.approx(max(peak - 0.3, 0.0), rel=1e-9, abs=1e-15)
    # a limit above the episode's peak: the cost is 0 at every step
    env2 = TorsioRideEnv(cost="tire_load", cost_limit=peak * 1.0001)
    assert all(i["cost"] == 0.0 for i in _passive_episode(env2))


@pytest.mark.parametrize("cost,key", [("travel", ("travel", "peak_rad")), ("roll", ("roll", "ltr_peak"))])
def test_vector_cost_matches_the_episode_peak(cost, key):
    venv = gym.make_vec("TorsioRide-v0", num_envs=2, vectorization_mode="vector_entry_point", cost=cost,
                        cost_limit=0.0, episode_s=1.0)
    venv.reset(seed=5)
    mx = np.zeros(2)
    for _ in range(100):
        _, _, _, trunc, info = venv.step(venv.unwrapped.passive_action())
        mx = np.maximum(mx, info["cost"])
    assert trunc.all()
    np.testing.assert_allclose(mx, info[key[0]][key[1]], rtol=1e-9)


def test_cost_arguments_are_checked():
    with pytest.raises(ValueError, match="unknown cost"):
        TorsioRideEnv(cost="comfort", cost_limit=1.0)
    with pytest.raises(ValueError, match="cost_limit"):
        TorsioRideEnv(cost="roll")
    with pytest.raises(ValueError, match="cost_limit needs"):
        TorsioRideEnv(cost_limit=1.0)
