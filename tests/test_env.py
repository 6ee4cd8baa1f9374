"""TorsioRide-v0: spaces, seeding, rewards, termination and the Gymnasium checker."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import torsioride_env  # noqa: F401
from torsioride_env import iso2631, simulate, spectral, terrain
from torsioride_env import model as rm
from torsioride_env.envs import TorsioRideEnv, TorsioRideVectorEnv

AXLES = ("front", "rear", "both")


def _no_warnings(fn):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        fn()
    msgs = [str(w.message) for w in rec]
    assert not msgs, msgs


# ---------------------------------------------------------------- 1. env checkers
@pytest.mark.parametrize("axle", AXLES)
@pytest.mark.parametrize("obs_mode", ("sensors", "state"))
def test_env_checkers(axle, obs_mode):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("TorsioRide-v0", axle=axle, obs_mode=obs_mode, preroll_s=0.5)
    _no_warnings(lambda: gym_check(env.unwrapped, skip_render_check=True))
    env2 = TorsioRideEnv(axle=axle, obs_mode=obs_mode, preroll_s=0.5)
    _no_warnings(lambda: sb3_check(env2, warn=True))
    assert len(env.unwrapped.obs_names) == env.observation_space.shape[0]


def test_make_variants_and_render():
    env = gym.make("torsioride_env:TorsioRide-v0", axle="front", load="loaded", speed_kmh=5.0,
                   render_mode="rgb_array", preroll_s=0.2)
    assert env.action_space.shape == (2,)
    assert env.metadata["render_fps"] == pytest.approx(100.0)
    env.reset(seed=1)
    env.step(env.action_space.sample())
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.std() > 0
    names = env.unwrapped.obs_names
    assert "gyro_roll_rate" in names and "bar_rate_link1" in names and "damping_link2" in names


def test_passive_action_exact():
    for axle in AXLES:
        env = TorsioRideEnv(axle=axle)
        a = env.passive_action()
        assert a.dtype == np.float32 and env.action_space.contains(a)
        np.testing.assert_array_equal(env.ct_from_action(a), env.core.ct_nom)
        np.testing.assert_allclose(env.ct_from_action(-np.ones_like(a)), env.core.ct_min, rtol=1e-6)
        np.testing.assert_allclose(env.ct_from_action(np.ones_like(a)), env.core.ct_max, rtol=1e-6)


# ---------------------------------------------------------------- 2. determinism: tests/test_exactness.py


# ---------------------------------------------------------------- 3. passive vs frequency domain
def test_passive_matches_spectral():
    """40 episodes x 30 s = 1200 s with the passive action, vs spectral.ride_metrics (5 %).

    Run with the vector env (equal to single envs to rounding: tests/test_exactness.py)."""
    N = 40
    venv = TorsioRideVectorEnv(num_envs=N, axle="both", speed_kmh=5.0)
    venv.reset(seed=100)
    a = venv.passive_action()
    acc = np.zeros((N, 10))
    for _ in range(venv.max_episode_steps):
        _, _, _, trunc, info = venv.step(a)
    # rms over all episodes (equal lengths): pool the mean squares
    rms_w = {k: float(np.sqrt(np.mean(info["rms_weighted"][k] ** 2))) for k in rm.SEAT_OUTPUTS}
    assert trunc.all()
    ref = spectral.ride_metrics(venv.core.model, terrain.kmh_to_ms(5.0))
    for k in rm.SEAT_OUTPUTS:
        assert rms_w[k] == pytest.approx(ref.weighted[k], rel=0.05), (k, rms_w[k], ref.weighted[k])
    av = float(iso2631.vector_sum(rms_w["x"], rms_w["y"], rms_w["z"]))
    assert float(iso2631.a8(av, 4.0)) == pytest.approx(ref.A8, rel=0.05)
    del acc


# ---------------------------------------------------------------- 4. random actions, bad kwargs
@pytest.mark.parametrize("obs_mode", ("sensors", "state"))
def test_random_actions_in_bounds(obs_mode):
    venv = TorsioRideVectorEnv(num_envs=8, axle="both", obs_mode=obs_mode, episode_s=5.0, max_episode_steps=500,
                               preroll_s=0.5, speed_kmh=12.0)
    space = venv.single_observation_space
    obs, _ = venv.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3 * 501):  # 3 episodes each, across autoresets
        obs, r, te, tr, info = venv.step(rng.uniform(-1, 1, (8, 4)).astype(np.float32))
        assert np.isfinite(obs).all() and np.isfinite(r).all()
        assert all(space.contains(o) for o in obs)


@pytest.mark.parametrize("kw", [dict(axle="middle"), dict(load="heavy"), dict(speed_kmh=0.5), dict(speed_kmh=31),
                                dict(obs_mode="pixels"), dict(ct_range=(2.0, 10.0)), dict(ct_range=(0.1, 0.5)),
                                dict(actuator_lag=-0.1), dict(control_period=0.01, dt=0.003),
                                dict(roughness=-1.0), dict(a_ref=0.0), dict(w_rot=-1.0),
                                dict(episode_s=10.005), dict(render_mode="human")])
def test_bad_kwargs(kw):
    with pytest.raises(ValueError):
        TorsioRideEnv(**kw)


def test_bad_kwargs_name_allowed_values():
    with pytest.raises(ValueError, match="front"):
        TorsioRideEnv(axle="middle")
    with pytest.raises(ValueError, match=r"\[1.0, 30.0\]"):
        TorsioRideEnv(speed_kmh=50)


def test_episode_length_consistency():
    # the environment truncates itself at episode_s; stepping on past it asks for a reset
    env = gym.make("TorsioRide-v0", episode_s=1.0, preroll_s=0.1)
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="call reset"):
        for _ in range(101):
            env.step(env.action_space.sample())
    env = gym.make("TorsioRide-v0", episode_s=1.0, max_episode_steps=100, preroll_s=0.1)
    env.reset(seed=0)
    for k in range(100):
        _, _, te, tr, _ = env.step(env.action_space.sample())
    assert tr and not te
    with pytest.raises(ValueError):
        gym.make_vec("TorsioRide-v0", num_envs=2, vectorization_mode="vector_entry_point", episode_s=10.0,
                     max_episode_steps=50)


# ---------------------------------------------------------------- 5. vector == single: tests/test_exactness.py
def test_batched_lu_matches_lapack():
    """The numpy path for large batches (used when the compiled kernel is not built)."""
    from torsioride_env.envs import core as C

    env = TorsioRideEnv(axle="both")
    core = C.RideCore(env.config, kernel=False)
    R = C.GJ_MIN_ROWS + 30
    rng = np.random.default_rng(0)
    dC = np.repeat(rng.uniform(0, 1, (R, core.nl)) * (core.ct_max - core.ct_min), 2, axis=1)
    dC[:5] = 0.0  # Ct_min on every bar
    dC[5:9] = np.repeat(core.ct_max - core.ct_min, 2)  # Ct_max on every bar
    st = core.new_state(R)
    lu = core._implicit_inverse(dC, core._work(st, R))
    assert isinstance(lu, C.BatchLU)
    r = rng.normal(size=(R, core.nb))
    W = np.linalg.inv(np.eye(core.nb) - core.sub.G[None] * dC[:, None, :])
    ref = np.einsum("rij,rj->ri", W, r)
    assert np.max(np.abs(C._solve(lu, r) - ref)) < 1e-13 * np.max(np.abs(ref))
    np.testing.assert_allclose(lu.inverse_rows([3, 7]), W[[3, 7]], rtol=0, atol=1e-13 * np.abs(W).max())


def _need_kernel():
    import os

    from torsioride_env.envs import core as C

    if not C.HAVE_KERNEL:
        if os.environ.get("TORSIORIDE_REQUIRE_KERNEL"):
            pytest.fail("the compiled damper kernel is not built (TORSIORIDE_REQUIRE_KERNEL is set)")
        pytest.skip("the compiled damper kernel is not built (no C compiler at install)")
    return C


def test_gemm_acc_accumulates_into_a_strided_view():
    """The kernel's Y += T @ C (SciPy's dgemm through its capsule) on a column block of a wider
    array: in place, equal to numpy, the other columns untouched; bad shapes are refused."""
    C = _need_kernel()
    rng = np.random.default_rng(3)
    for R in (1, 2, 70, 257):
        W = rng.normal(size=(R, 40))
        T = rng.normal(size=(R, 16))
        M = rng.normal(size=(16, 13))
        W0 = W.copy()
        C._damper.gemm_acc(C._DGEMM, T, M, W[:, 5:18])
        np.testing.assert_allclose(W[:, 5:18], W0[:, 5:18] + T @ M, rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(W[:, :5], W0[:, :5])
        np.testing.assert_array_equal(W[:, 18:], W0[:, 18:])
    with pytest.raises(ValueError):
        C._damper.gemm_acc(C._DGEMM, T, M, W[:, 5:17])
    with pytest.raises(TypeError):
        C._damper.gemm_acc(None, T, M, W[:, 5:18])


@pytest.mark.parametrize("axle,dt", [("both", 0.005), ("front", 0.005), ("both", 0.0025), ("rear", 0.01)])
def test_damper_kernel_matches_lapack(axle, dt):
    """The compiled per-vehicle step (damper solve and tire lift-off) against LAPACK inverses and
    the recursion written out in numpy: torques, lift-off forces, power and the corrected outputs
    to rounding, for nb = 4 / 8 and g = 1, 2, 4, odd row counts (the last block of rows is padded),
    extreme damping, rows with and without lift-off."""
    C = _need_kernel()
    core = C.RideCore(C.RideConfig(axle=axle, dt=dt), kernel=True)
    g, nb, ns = core.n_sub, core.nb, core.ns
    fz = core.fused
    Ht, Hl, Ft, Fl, CL = fz.kern
    f0 = ns + g * nb
    rng = np.random.default_rng(1)
    for R in (2, 5, 70):
        dC = np.repeat(rng.uniform(0, 1, (R, core.nl)) * (core.ct_max - core.ct_min), 2, axis=1)
        dC[0] = 0.0
        dC[-1] = np.repeat(core.ct_max - core.ct_min, 2)
        cb = dC + core.ct_min_bars
        Y = rng.normal(size=(R, fz.A.shape[1]))
        Y[:, f0:f0 + 4 * g] = rng.uniform(-0.3, 1.0, (R, 4 * g)) * 1e4  # some tires pull: lift-off
        Y[:R // 2, f0:f0 + 4 * g] = np.abs(Y[:R // 2, f0:f0 + 4 * g])  # ... and some rows without
        Y[R // 2:, f0 + 1] = -500.0  # (at least one tire per remaining row)
        Y0 = Y.copy()
        taus, fls = np.full((R, g * nb), np.nan), np.full((R, 4 * g), np.nan)
        power, lf = np.full(R, np.nan), np.full(R, np.nan)
        n_lift = C._damper.solve(Y, ns, f0, Ht, Hl, Ft, Fl, CL, core.G_neg, dC, cb, taus, fls, power, lf, g)
        W = np.linalg.inv(np.eye(nb) + core.G_neg[None] * dC[:, None, :])
        t_ref, l_ref, p_ref = np.zeros((R, g * nb)), np.zeros((R, 4 * g)), np.zeros(R)
        for j in range(g):
            F = Y0[:, f0 + 4 * j:f0 + 4 * j + 4].copy()
            r = Y0[:, ns + nb * j:ns + nb * (j + 1)].copy()
            for i in range(j):
                F += t_ref[:, nb * i:nb * (i + 1)] @ Ft[nb * (j * (j - 1) // 2 + i):][:nb]
                F += l_ref[:, 4 * i:4 * (i + 1)] @ Fl[4 * (j * (j - 1) // 2 + i):][:4]
                r += t_ref[:, nb * i:nb * (i + 1)] @ Ht[nb * (j * (j - 1) // 2 + i):][:nb]
            l_ref[:, 4 * j:4 * j + 4] = np.where(F < 0, -F, 0.0)
            for i in range(j + 1):
                r += l_ref[:, 4 * i:4 * (i + 1)] @ Hl[4 * (j * (j + 1) // 2 + i):][:4]
            s = np.einsum("rij,rj->ri", W, r)
            t_ref[:, nb * j:nb * (j + 1)] = dC * s
            p_ref += (cb * s * s).sum(axis=1) / g
        lifted = (l_ref > 0).any(axis=1)
        assert 0 < lifted.sum() < R and n_lift == lifted.sum()
        np.testing.assert_array_equal(lf > 0, lifted)
        np.testing.assert_allclose(taus, t_ref, rtol=0, atol=1e-11 * np.abs(t_ref).max())
        np.testing.assert_allclose(fls, l_ref, rtol=0, atol=1e-11 * np.abs(l_ref).max())
        np.testing.assert_allclose(power, p_ref, rtol=1e-11)
        Y_ref = Y0 + np.where(lifted[:, None], l_ref @ CL, 0.0)
        np.testing.assert_allclose(Y, Y_ref, rtol=0, atol=1e-11 * np.abs(Y_ref).max())
    args = [Y, ns, f0, Ht, Hl, Ft, Fl, CL, core.G_neg, dC, cb, taus, fls, power, lf, g]
    with pytest.raises(TypeError):  # float32
        C._damper.solve(*args[:9], dC.astype(np.float32), *args[10:])
    with pytest.raises(ValueError):  # a row count that does not match
        C._damper.solve(*args[:11], taus[:-1], *args[12:])
    with pytest.raises(ValueError):  # a column range outside Y
        C._damper.solve(Y, Y.shape[1], *args[2:])


def test_fast_preroll():
    """The pre-roll integrates the passive linear model exactly, 10 control steps per product; it
    ends near the state the damper scheme reaches (two integrators of the same model), and rows
    where a tire would lift off are redone by the general (lift-off) path."""
    env = TorsioRideEnv(axle="rear", preroll_s=3.0)
    env.reset(seed=8)
    x_fast = env._st.x[0].copy()
    core = env.core
    pre, core.pre = core.pre, None
    try:
        env.reset(seed=8)
        x_ref = env._st.x[0].copy()
    finally:
        core.pre = pre
    assert np.max(np.abs(x_fast - x_ref)) < 0.01 * np.max(np.abs(x_ref))
    rough = TorsioRideEnv(axle="rear", preroll_s=3.0, roughness=60.0, speed_kmh=20.0)
    calls = []
    adv = rough.core.advance
    rough.core.advance = lambda *a, **k: calls.append(1) or adv(*a, **k)
    try:
        obs, _ = rough.reset(seed=3)
    finally:
        del rough.core.advance
    assert np.all(np.isfinite(obs))
    assert len(calls) > 1  # lift-off in the pre-roll: the general path took those steps


# ---------------------------------------------------------------- 6. integration accuracy while switching
def _bang_bang_rms(dt, seed=0, seconds=20.0, axle="both"):
    env = TorsioRideEnv(axle=axle, dt=dt, actuator_lag=0.0, episode_s=seconds, preroll_s=0.0, speed_kmh=5.0)
    env.reset(seed=seed)
    n = env.core.nl
    hi, lo = np.ones(n, np.float32), -np.ones(n, np.float32)
    for k in range(env.config.episode_steps):
        _, _, _, _, info = env.step(hi if k % 2 == 0 else lo)
    return env, np.array([info["rms_weighted"][a] for a in rm.SEAT_OUTPUTS])


def test_halving_internal_step_bang_bang():
    _, r2 = _bang_bang_rms(0.005)
    _, r1 = _bang_bang_rms(0.0025)
    rel = np.abs(r1 / r2 - 1)
    assert rel.max() < 0.01, rel


def test_shared_matrix_scheme_matches_reference():
    """Implicit shared-matrix scheme vs rediscretising with the actual damping every control step."""
    dt = 0.005
    env, r_env = _bang_bang_rms(dt)
    core = env.core
    W = env.unwrapped._st.W[0]
    g = core.n_sub
    mats = {}
    for hi in (True, False):
        ct = core.ct_base.copy()
        ct[core.bars] = np.repeat(core.ct_max if hi else core.ct_min, 2)
        mats[hi] = simulate.DiscreteRide.build(core.model, dt, ct)
    wh = simulate.held_inputs(W)
    x = simulate.quasi_static_state(mats[True], W[0])[None]
    acc = np.zeros(5)
    K = env.config.episode_steps
    for k in range(K):
        d = mats[k % 2 == 0]
        for j in range(g):
            i = k * g + j
            x, _, _ = d.step(x, wh[i][None], None, None, W[i][None])
        acc += (d.filter_out[:5] @ x[0]) ** 2
    r_ref = np.sqrt(acc / K)
    rel = np.abs(r_env / r_ref - 1)
    assert rel.max() < 0.01, (rel, r_env, r_ref)
