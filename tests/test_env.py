"""Acceptance tests of TorsioRide-v0 (issue 3)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import gymnasium as gym

import torsioride_env  # noqa: F401
from torsioride_env import iso2631, model as rm, params, simulate, spectral, terrain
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


# ---------------------------------------------------------------- 2. determinism
def test_seed_determinism():
    env = gym.make("TorsioRide-v0", preroll_s=0.5)
    acts = np.random.default_rng(3).uniform(-1, 1, (200, 4)).astype(np.float32)

    def roll(seed):
        o, _ = env.reset(seed=seed)
        obs, rew = [o], []
        for a in acts:
            o, r, *_ = env.step(a)
            obs.append(o), rew.append(r)
        return np.array(obs), np.array(rew), env.unwrapped._st.W[0].copy()

    o1, r1, w1 = roll(7)
    o2, r2, w2 = roll(7)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    o3, r3, w3 = roll(8)
    assert not np.allclose(w1, w3) and not np.allclose(o1, o3)


# ---------------------------------------------------------------- 3. passive vs frequency domain
def test_passive_matches_spectral():
    """40 episodes x 30 s = 1200 s with the passive action, vs spectral.ride_metrics (5 %).

    Run with the vector env (bit-identical to single envs, test_vector_matches_single)."""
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


# ---------------------------------------------------------------- 5. vector == single
@pytest.mark.parametrize("N", (1, 3))
def test_vector_matches_single(N):
    kw = dict(axle="rear", episode_s=0.5, preroll_s=0.3, speed_kmh=8.0)
    venv = gym.make_vec("TorsioRide-v0", num_envs=N, vectorization_mode="vector_entry_point",
                        max_episode_steps=50, **kw)
    envs = [gym.make("TorsioRide-v0", max_episode_steps=50, **kw) for _ in range(N)]
    seed = 11
    vo, _ = venv.reset(seed=seed)
    so = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    np.testing.assert_array_equal(vo, np.array(so))
    rng = np.random.default_rng(0)
    need_reset = np.zeros(N, dtype=bool)
    n_auto = 0
    for t in range(130):  # > 2 episodes: crosses two autoresets
        acts = rng.uniform(-1, 1, (N, 2)).astype(np.float32)
        vo, vr, vte, vtr, vinfo = venv.step(acts)
        for i, e in enumerate(envs):
            if need_reset[i]:
                o, info = e.reset()
                r, te, tr = 0.0, False, False
                n_auto += 1
            else:
                o, r, te, tr, info = e.step(acts[i])
            np.testing.assert_array_equal(vo[i], o)
            assert vr[i] == r and vte[i] == te and vtr[i] == tr
            assert vinfo["rms_weighted"]["z"][i] == info["rms_weighted"]["z"]
            need_reset[i] = te or tr
    assert n_auto >= 2 * N


@pytest.mark.parametrize("weights,obs_mode", [(dict(w_rot=0.3, w_travel=0.2, w_rate=0.1), "state"),
                                              ({}, "state"), ({}, "sensors")])
def test_single_matches_vector_all_info(weights, obs_mode):
    """Every info entry, with and without the optional reward terms, the actuator lag on (the single
    environment computes them on Python floats, the vector environment in numpy or, with the
    default weights, in the compiled ``post`` kernel)."""
    kw = dict(axle="both", episode_s=0.3, preroll_s=0.1, actuator_lag=0.02, obs_mode=obs_mode, **weights)
    venv = TorsioRideVectorEnv(num_envs=3, **kw)
    envs = [gym.make("TorsioRide-v0", max_episode_steps=30, **kw) for _ in range(3)]
    venv.reset(seed=4)
    for i, e in enumerate(envs):
        e.reset(seed=4 + i)
    rng = np.random.default_rng(1)
    for _ in range(25):
        acts = rng.uniform(-1.2, 1.2, (3, 4)).astype(np.float32)  # also outside the bounds (clipped)
        vo, vr, _, _, vi = venv.step(acts)
        for i, e in enumerate(envs):
            o, r, _, _, info = e.step(acts[i])
            np.testing.assert_array_equal(vo[i], o)
            assert vr[i] == r
            for k, v in info.items():
                if isinstance(v, dict):
                    for a, x in v.items():
                        assert vi[k][a][i] == x, (k, a)
                else:
                    np.testing.assert_array_equal(vi[k][i], v, err_msg=k)


def test_large_batch_matches_single():
    """A batch of 70 vehicles (over GJ_MIN_ROWS; BLAS runs matrix-matrix kernels on all of them)
    against single environments, tire lift-off included: with the compiled kernel bit for bit, as
    for small batches (every row goes through the same per-row arithmetic); without it (numpy
    path: an LU vectorised over the batch for the damper solve) to rounding."""
    from torsioride_env.envs import core as C

    N = C.GJ_MIN_ROWS + 6
    kw = dict(axle="front", episode_s=0.4, preroll_s=0.1, roughness=25.0, speed_kmh=12.0)
    venv = gym.make_vec("TorsioRide-v0", num_envs=N, vectorization_mode="vector_entry_point",
                        max_episode_steps=40, **kw)
    venv.reset(seed=100)
    check = (0, 1, N // 2, N - 1)
    envs = {i: gym.make("TorsioRide-v0", max_episode_steps=40, **kw) for i in check}
    for i, e in envs.items():
        e.reset(seed=100 + i)
    exact = venv.unwrapped.core.kernel
    rng = np.random.default_rng(2)
    n_lift = 0
    for _ in range(35):
        acts = rng.uniform(-1, 1, (N, 2)).astype(np.float32)
        vo, vr, _, _, vi = venv.step(acts)
        n_lift += int(np.sum(vi["lift_off"]))
        for i, e in envs.items():
            o, r, _, _, info = e.step(acts[i])
            if exact:
                np.testing.assert_array_equal(vo[i], o)
                assert vr[i] == r and vi["rms_weighted"]["y"][i] == info["rms_weighted"]["y"]
                assert vi["mean_damper_power"][i] == info["mean_damper_power"]
            else:
                np.testing.assert_allclose(vo[i], o, rtol=1e-5, atol=1e-6)
                assert abs(vr[i] - r) <= 1e-9 * max(1.0, abs(r))
                assert abs(vi["rms_weighted"]["y"][i] - info["rms_weighted"]["y"]) <= 1e-9 * info["rms_weighted"]["y"]
    assert n_lift > 0  # lift-off inside the large batch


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


@pytest.mark.parametrize("N", (1, 70))
def test_kernel_env_matches_numpy_path(N):
    """The whole environment, compiled kernel vs the numpy implementation of the same scheme
    (LAPACK inverses for a single vehicle, the vectorised LU for 70): same trajectories to
    rounding, with tire lift-off."""
    C = _need_kernel()
    kw = dict(axle="both", episode_s=0.4, preroll_s=0.1, roughness=25.0, speed_kmh=12.0)
    envs = {}
    for kern in (True, False):
        e = TorsioRideVectorEnv(num_envs=N, **kw)
        e.core = C.RideCore(e.config, kernel=kern)
        e.reset(seed=7)
        envs[kern] = e
    rng = np.random.default_rng(3)
    n_lift = 0
    for _ in range(35):
        acts = rng.uniform(-1, 1, (N, 4)).astype(np.float32)
        ok, rk, _, _, ik = envs[True].step(acts)
        on, rn, _, _, inn = envs[False].step(acts)
        n_lift += int(np.sum(ik["lift_off"]))
        np.testing.assert_allclose(ok, on, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(rk, rn, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ik["mean_damper_power"], inn["mean_damper_power"], rtol=1e-9)
        np.testing.assert_allclose(ik["rms_weighted"]["y"], inn["rms_weighted"]["y"], rtol=1e-9)
    assert n_lift > 0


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


def test_vector_reset_mask_and_sync_equivalence():
    kw = dict(axle="front", episode_s=0.3, preroll_s=0.1)
    venv = TorsioRideVectorEnv(num_envs=3, **kw)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("TorsioRide-v0", max_episode_steps=30, **kw)] * 3)
    a, _ = venv.reset(seed=5)
    b, _ = sync.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    for _ in range(70):
        act = sync.action_space.sample()
        ra = venv.step(act)
        rb = sync.step(act)
        for x, y in zip(ra[:4], rb[:4]):
            np.testing.assert_array_equal(x, y)
    venv.reset(seed=[1, 2, 3], options={"reset_mask": np.array([True, False, True])})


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
