"""Domain randomisation (torsioride_env.randomize, train.py --randomize): the draws, the vehicles they
build, seeding, the vector env's conventions and the training record."""

import json
import math

import numpy as np
import pytest

from torsioride_env.envs import TorsioRideEnv
from torsioride_env.randomize import DomainRandomization, RandomizationRanges, RandomizedVectorEnv

KW = dict(axle="front", episode_s=0.3, preroll_s=0.5)


def test_draws_cover_the_documented_ranges():
    r = RandomizationRanges()
    rng = np.random.default_rng(0)
    d = [r.sample(rng) for _ in range(2000)]
    v = np.array([x["speed_kmh"] for x in d])
    lag = np.array([x["actuator_lag"] for x in d])
    rough = np.array([x["roughness"] for x in d])
    assert 3.0 <= v.min() < 3.1 and 11.9 < v.max() <= 12.0 and abs(v.mean() - 7.5) < 0.15
    assert 0.005 <= lag.min() and lag.max() <= 0.030 and abs(lag.mean() - 0.0175) < 5e-4
    assert 0.5 <= rough.min() and rough.max() <= 2.0
    assert abs(np.median(np.log(rough))) < 0.05  # log-uniform: x and 1/x equally likely
    loads = [x["load"] for x in d]
    assert 0.45 < loads.count("loaded") / len(loads) < 0.55
    assert len({x["params_seed"] for x in d}) == len(d) and all(x["params_spread"] == 0.15 for x in d)


@pytest.mark.parametrize("bad", [dict(speed_kmh=(5, 3)), dict(roughness=(0, 2)), dict(loads=("heavy",)),
                                 dict(params_spread=1.5), dict(actuator_lag="fast"), dict(mass=2)])
def test_bad_ranges_are_refused(bad):
    with pytest.raises(ValueError):
        RandomizationRanges.from_kwargs(bad)


def test_a_fixed_range_reproduces_the_plain_environment():
    """Ranges collapsed to one point build exactly the environment of those arguments."""
    r = RandomizationRanges(speed_kmh=(8.0, 8.0), loads=("loaded",), roughness=(2.0, 2.0), params_spread=0.0,
                            actuator_lag=(0.03, 0.03))
    dr = DomainRandomization(TorsioRideEnv(**KW), r)
    plain = TorsioRideEnv(speed_kmh=8.0, load="loaded", roughness=2.0, actuator_lag=0.03, **KW)
    o1, info = dr.reset(seed=5)
    o2, _ = plain.reset(seed=5)
    assert info["randomization"]["speed_kmh"] == 8.0 and info["randomization"]["terrain_seed"] == 5
    np.testing.assert_array_equal(o1, o2)
    a = plain.passive_action() + 0.3
    for _ in range(20):
        s1, s2 = dr.step(a), plain.step(a)
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s1[1] == s2[1]


def test_each_reset_is_a_new_seeded_vehicle():
    dr = DomainRandomization(TorsioRideEnv(**KW))
    nominal = dr.unwrapped
    _, i1 = dr.reset(seed=3)
    assert dr.design_env is nominal and dr.unwrapped is not nominal
    cfg = dr.unwrapped.config
    got = i1["randomization"]
    assert (cfg.speed_kmh, cfg.load, cfg.roughness, cfg.params_seed, cfg.actuator_lag) == \
        (got["speed_kmh"], got["load"], got["roughness"], got["params_seed"], got["actuator_lag"])
    _, i2 = dr.reset()  # continues the wrapper's generator: another vehicle, a training terrain
    assert i2["randomization"]["speed_kmh"] != got["speed_kmh"] and i2["randomization"]["terrain_seed"] < 10_000
    again = DomainRandomization(TorsioRideEnv(**KW))
    _, j1 = again.reset(seed=3)
    _, j2 = again.reset()
    assert j1["randomization"] == i1["randomization"] and j2["randomization"] == i2["randomization"]
    # the vehicles differ physically: the perturbed parameters change the model's mass matrix
    assert not np.allclose(dr.unwrapped.model.M, nominal.model.M)
    assert dr.observation_space == nominal.observation_space and dr.action_space == nominal.action_space


def test_only_a_bare_environment_is_wrapped():
    from torsioride_env.wrappers import LogRatioAction

    with pytest.raises(TypeError):
        DomainRandomization(LogRatioAction(TorsioRideEnv(**KW)))


def test_vector_env_rows_are_the_single_wrapper_and_autoreset_next_step():
    n = 3
    venv = RandomizedVectorEnv(n, **KW)
    obs, info = venv.reset(seed=10)
    assert venv.config.speed_kmh == 5.0 and venv.config.params_seed is None  # the face: the nominal vehicle
    singles = [DomainRandomization(TorsioRideEnv(**KW)) for _ in range(n)]
    for i, s in enumerate(singles):
        o, inf = s.reset(seed=10 + i)
        np.testing.assert_array_equal(obs[i], o)
        assert inf["randomization"]["speed_kmh"] == info["randomization"]["speed_kmh"][i]
    a = venv.passive_action()
    steps = venv.config.episode_steps
    for t in range(steps):
        obs, r, term, trunc, _ = venv.step(a)
        for i, s in enumerate(singles):
            o, ri, *_ = s.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert r[i] == ri
    assert trunc.all() and not term.any()
    obs, r, term, trunc, info = venv.step(a)  # the step after the end resets every vehicle
    assert (r == 0).all() and not trunc.any() and "randomization" in info
    with pytest.raises(ValueError):
        venv.reset(options={"reset_mask": np.zeros(n, bool)})


def test_train_randomize_records_and_validates_nominally(tmp_path, capsys):
    from agents.cli.train import main

    out = tmp_path / "run"
    rc = main(["--axle", "front", "--randomize", "--timesteps", "400", "--episode-s", "0.5", "--eval-freq", "200",
               "--eval-episodes", "1", "--final-episodes", "1", "--out", str(out), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "randomised vehicles (validation: nominal)" in text and "observing its action" in text
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["randomize"]["speed_kmh"] == [3.0, 12.0] and cfg["randomize"]["params_spread"] == 0.15
    assert cfg["env_kwargs"].get("speed_kmh") is None  # the run's nominal vehicle (validation, evaluation)
    rc = main(["--resume", str(out), "--randomize"])
    assert rc == 2
    assert "--randomize" in capsys.readouterr().err
    assert math.isfinite(json.loads((out / "progress.json").read_text())["num_timesteps"])


def test_randomize_refuses_the_twin_reward(tmp_path, capsys):
    from agents.cli.train import main

    rc = main(["--axle", "front", "--randomize", "--hyperparams", "agents/hyperparams/ppo_twin.yml", "--algo", "ppo",
               "--timesteps", "10", "--out", str(tmp_path / "r"), "--no-progress"])
    assert rc == 2 and "twin" in capsys.readouterr().err
