"""The sensors track (envs/sensing.py): noise, bias, delay, seeding; the Kalman filter and lqg (torsioride_env/control/observer.py)."""

import numpy as np
import pytest

from torsioride_env.envs import TorsioRideEnv, TorsioRideVectorEnv
from torsioride_env.envs.sensing import sensor_rms


def _run(steps=200, seed=3, **kw):
    e = TorsioRideEnv(axle="front", episode_s=5.0, **kw)
    obs = [e.reset(seed=seed)[0]]
    for _ in range(steps):
        obs.append(e.step(e.passive_action())[0])
    return e, np.array(obs, float)


def test_noise_bias_and_delay_have_their_documented_sizes():
    e, clean = _run(sensor_noise=0, sensor_bias=0, sensor_delay=0)
    nm = len(e.unwrapped.obs_names) - len(e.unwrapped.links)
    scale = e.unwrapped.obs_scale[:nm]
    noise_rms, bias_rms = sensor_rms(e.unwrapped.obs_names[:nm])
    assert np.all(noise_rms > 0) and np.all(bias_rms > 0)
    _, noisy = _run(sensor_bias=0, sensor_delay=0)
    d = (noisy - clean)[:, :nm] * scale
    assert np.allclose(d.std(axis=0), noise_rms, rtol=0.2)  # 201 samples: +-10 % (1 sigma)
    assert np.abs(d.mean(axis=0)).max() < 0.3 * noise_rms.max()
    # bias: constant over the episode, a new draw per seed, of the documented size over the entries
    _, biased = _run(sensor_noise=0, sensor_delay=0)
    assert np.ptp((biased - clean)[:, :nm], axis=0).max() < 1e-5  # (float32 rounding of the observation)
    b = (biased - clean)[:, :nm] * scale
    assert 0.3 < np.sqrt(np.mean((b[0] / bias_rms) ** 2)) < 3.0
    _, other = _run(seed=4, sensor_noise=0, sensor_delay=0)
    _, clean4 = _run(seed=4, sensor_noise=0, sensor_bias=0, sensor_delay=0)
    assert not np.allclose((other - clean4)[0, :nm], (biased - clean)[0, :nm])
    # delay: the measured entries one control step late; the applied damping is not delayed
    _, late = _run(sensor_noise=0, sensor_bias=0)
    assert np.array_equal(late[1:, :nm], clean[:-1, :nm]) and np.array_equal(late[0, :nm], clean[0, :nm])
    assert np.array_equal(late[:, nm:], clean[:, nm:])
    # the oracle track is exact whatever the sensor settings
    _, s0 = _run(obs_mode="state")
    _, s1 = _run(obs_mode="state", sensor_noise=0, sensor_bias=0, sensor_delay=0)
    assert np.array_equal(s0, s1)


def test_noise_is_seeded_and_the_vector_env_matches_single_envs():
    _, a = _run(seed=7)
    _, b = _run(seed=7)
    assert np.array_equal(a, b)
    v = TorsioRideVectorEnv(num_envs=3, axle="front", episode_s=5.0)
    rows = [v.reset(seed=[5, 7, 9])[0]]
    for _ in range(200):
        rows.append(v.step(v.passive_action())[0])
    rows = np.array(rows, float)
    assert np.abs(rows[:, 1] - a).max() < 1e-5 * np.abs(a).max()


def test_sensor_arguments_are_validated():
    for kw in (dict(sensor_noise=-1), dict(sensor_bias=float("nan")), dict(sensor_delay=1.5), dict(sensor_delay=11)):
        with pytest.raises(ValueError, match="sensor_"):
            TorsioRideEnv(**kw)


def test_kalman_filter_estimates_what_the_sensors_do_not_measure():
    """On a noisy, delayed sensor set with random damping commands, the chassis roll and pitch
    rates (gyros: noisy, biased, late) are estimated to < 30 % of their rms, the unmeasured chassis
    heave rate and front-axle heave and roll rates to < 75 % (measured 13, 11, 56, 42, 48 %)."""
    from torsioride_env.control.face import reduced_coords
    from torsioride_env.control.observer import KalmanState, OracleState

    es = TorsioRideEnv(axle="front", episode_s=5.0)
    eo = TorsioRideEnv(axle="front", obs_mode="state", episode_s=5.0)
    kf, orc = KalmanState(es), OracleState(eo)
    o_s, _ = es.reset(seed=20001)
    o_o, _ = eo.reset(seed=20001)
    rng = np.random.default_rng(0)
    X, Xh = [], []
    for _ in range(300):
        Xh.append(kf(o_s))
        X.append(orc(o_o))
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        kf.commanded(es.ct_from_action(a)[None])
        o_s, *_ = es.step(a)
        o_o, *_ = eo.step(a)
    X, Xh = np.array(X)[50:], np.array(Xh)[50:]
    names = reduced_coords(es.model)
    n = len(names)
    for c, tol in (("phi_s", 0.3), ("theta_s", 0.3), ("z_s", 0.75), ("z_uf", 0.75), ("phi_uf", 0.75)):
        i = n + names.index(c)
        rel = np.sqrt(np.mean((X[:, i] - Xh[:, i]) ** 2)) / X[:, i].std()
        assert rel < tol, (c, rel)


def test_lqg_beats_passive_on_sensors():
    import gymnasium as gym

    import torsioride_env  # noqa: F401
    from agents.evaluation.episodes import run_episodes
    from torsioride_env.control.registry import make_controller

    kw = dict(axle="front", episode_s=5.0, max_episode_steps=500)
    env = gym.make("TorsioRide-v0", **kw)
    p = run_episodes(make_controller("passive", env), kw, [20002])["episodes"][0]["A8"]
    q = run_episodes(make_controller("lqg", env), kw, [20002])["episodes"][0]["A8"]
    assert q < 0.97 * p
