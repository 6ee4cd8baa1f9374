"""Numerical equivalence of batch sizes and implementations (docs/environment.md, "Exactness").

Bit for bit only where one code path provably runs the same operations in the same order:

* the same configuration, seed and batch size twice (determinism);
* a vector env of one vehicle against a single env: both step the same two rows (a vehicle and
  its mirrored dummy) through the same calls with the same shapes;
* the terrain records (the same generator draws and FFTs per vehicle) and what depends on the
  actions and the step count alone (applied damping, episode time, terminated / truncated);
* the per-vehicle bookkeeping (observation, reward, episode metrics) from the same step outputs:
  the single env's Python floats, the numpy path and the compiled ``post`` are the same
  elementwise IEEE operations in the same order;
* the compiled kernel's per-vehicle damper solve, whatever batch the vehicle is in.

Everything that passes through a BLAS product whose shape depends on the batch size (a batch of
N >= 2 vehicles against single environments: OpenBLAS picks blocking and edge kernels by shape
and CPU, e.g. Haswell / Zen kernels round differently from SkylakeX ones) or through another
algorithm (compiled kernel against the numpy path) is compared within ``RTOL`` per control step
(relative, plus ``RTOL`` x the quantity's fixed scale where it is signed or instantaneous and may
pass through zero), the float32 observation within one float32 ulp of that, and the A(8) of a
whole 30 s episode within ``A8_RTOL``.  Run these under another OpenBLAS kernel with e.g.
``OPENBLAS_CORETYPE=Haswell`` and without the kernel with ``TORSIORIDE_KERNEL=0`` (.ci/run does).
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

import torsioride_env  # noqa: F401
from torsioride_env.envs import TorsioRideEnv, TorsioRideVectorEnv
from torsioride_env.envs import core as C

#: per control step, a batch of N >= 2 against single environments (the same scheme, BLAS rounding)
RTOL = 1e-12
#: per control step, the compiled kernel against the numpy path (other operation orders: LAPACK or
#: a batched LU against the kernel's LU, lift-off rows redone step by step against the fused step)
RTOL_PATHS = 1e-11
#: the A(8) (and a_v, rms) of a whole 30 s episode
A8_RTOL = 1e-9
#: float32 observations: one float32 ulp (<= 2^-23 relative) on top of RTOL
F32_RTOL = 1.2e-7
#: info entries computed from the actions and the step count alone (and the lift-off flag: a
#: flip needs a tire force within rounding of zero; the force enters continuously, max(0, -F))
EXACT_KEYS = ("ct_applied", "episode_time", "lift_off")


def _need_kernel():
    if not C.HAVE_KERNEL:
        if os.environ.get("TORSIORIDE_REQUIRE_KERNEL"):
            pytest.fail("the compiled damper kernel is not built (TORSIORIDE_REQUIRE_KERNEL is set)")
        pytest.skip("the compiled damper kernel is not built (no C compiler at install)")


def _scales(core) -> dict:
    """Fixed scale of each step result (SI): the absolute part of its tolerance, rtol x scale, for
    values that may pass through zero.  A signal's rounding error is relative to the size of the
    terms it sums, not to its value; an rms (a_v, A8) inherits its signal's absolute error, the
    reward (quadratic in the weighted accelerations) the square of their scale."""
    acc = C.SCALE_ACC  # m/s^2 (the rotational signals: C.SCALE_ROT_ACC, the same value)
    power = 2 * float(core.ct_nom.sum()) * C.SCALE_RATE ** 2  # W: every bar at nominal Ct, 0.5 rad/s
    rew = acc ** 2 / core.cfg.a_ref ** 2
    return dict(reward=rew, reward_comfort=rew, reward_rot=rew, reward_travel=rew, reward_rate=rew,
                rms_weighted=acc, rms_unweighted=acc, a_v=acc, A8=acc, travel_rms=C.SCALE_BAR_ROT,
                mean_damper_power=power, damper_power=power, bar_rot=C.SCALE_BAR_ROT, seat_acc=acc,
                travel=C.SCALE_BAR_ROT, stop_hits_link=0.0,  # (stop hits: counts, equal)
                seat_weighted=acc, seat_unweighted=acc,
                # the episode-end objectives (envs/objectives.py): load coefficients and load transfer
                # ratios are fractions of the static load (scale 1), roll angles rad like bar rotations
                road_holding=1.0, roll=C.SCALE_BAR_ROT, energy=power)


def _close(a, b, scale, rtol=RTOL, what=""):
    """|a - b| <= rtol (|b| + scale), elementwise."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    err = np.abs(a - b)
    lim = rtol * (np.abs(b) + scale)
    assert np.all(err <= lim), f"{what}: |diff| {err.max():.3g}, {np.max(err / lim):.3g} x the tolerance"


def _obs_close(a, b, rtol=RTOL):
    np.testing.assert_allclose(a, b, rtol=F32_RTOL + rtol, atol=rtol, err_msg="observation")


def _compare(i, vo, vr, vinfo, o, r, info, scales, exact, rtol=RTOL):
    """Row i of a vector env's step against a single env's step: bit for bit or within tolerance."""
    if exact:
        np.testing.assert_array_equal(vo[i], o)
        assert vr[i] == r
    else:
        _obs_close(vo[i], o, rtol)
        _close(vr[i], r, scales["reward"], rtol, what="reward")
    for k, v in info.items():
        if isinstance(v, dict):
            for a, x in v.items():
                if exact:
                    assert vinfo[k][a][i] == x, (k, a)
                else:
                    _close(vinfo[k][a][i], x, scales[k], rtol, what=f"{k}[{a}]")
        elif exact or k in EXACT_KEYS:
            np.testing.assert_array_equal(vinfo[k][i], v, err_msg=k)
        else:
            _close(vinfo[k][i], v, scales[k], rtol, what=k)


# ---------------------------------------------------------------- bit for bit: the same path twice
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


# ---------------------------------------------------------------- vector env against single envs
@pytest.mark.parametrize("N", (1, 3))
def test_vector_matches_single(N):
    """Vehicle i of a vector env reset with seed s is a single env reset with seed s + i, across
    two autoresets: the same terrain record bit for bit; the trajectory bit for bit for N = 1 (the
    same two-row calls), within RTOL per step for N = 3 (other BLAS shapes)."""
    kw = dict(axle="rear", episode_s=0.5, preroll_s=0.3, speed_kmh=8.0)
    venv = gym.make_vec("TorsioRide-v0", num_envs=N, vectorization_mode="vector_entry_point",
                        max_episode_steps=50, **kw)
    envs = [gym.make("TorsioRide-v0", max_episode_steps=50, **kw) for _ in range(N)]
    scales = _scales(venv.unwrapped.core)
    exact = N == 1
    seed = 11
    vo, vinfo = venv.reset(seed=seed)
    for i, e in enumerate(envs):
        o, info = e.reset(seed=seed + i)
        np.testing.assert_array_equal(venv.unwrapped._st.W[i], e.unwrapped._st.W[0])
        _compare(i, vo, np.zeros(N), vinfo, o, 0.0, info, scales, exact)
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
                np.testing.assert_array_equal(venv.unwrapped._st.W[i], e.unwrapped._st.W[0])
            else:
                o, r, te, tr, info = e.step(acts[i])
            _compare(i, vo, vr, vinfo, o, r, info, scales, exact)
            assert vte[i] == te and vtr[i] == tr
            need_reset[i] = te or tr
    assert n_auto >= 2 * N


@pytest.mark.parametrize("weights,obs_mode", [(dict(w_rot=0.3, w_travel=0.2, w_rate=0.1), "state"),
                                              ({}, "state"), ({}, "sensors")])
def test_single_matches_vector_all_info(weights, obs_mode):
    """Every info entry, with and without the optional reward terms, the actuator lag on (the single
    environment computes them on Python floats, the vector environment in numpy or, with the
    default weights, in the compiled ``post`` kernel): within RTOL per step; the applied damping
    (action map and lag, Python floats against numpy or the kernel's ``act``) bit for bit."""
    kw = dict(axle="both", episode_s=0.3, preroll_s=0.1, actuator_lag=0.02, obs_mode=obs_mode, **weights)
    venv = TorsioRideVectorEnv(num_envs=3, **kw)
    envs = [gym.make("TorsioRide-v0", max_episode_steps=30, **kw) for _ in range(3)]
    scales = _scales(venv.core)
    venv.reset(seed=4)
    for i, e in enumerate(envs):
        e.reset(seed=4 + i)
    rng = np.random.default_rng(1)
    for _ in range(25):
        acts = rng.uniform(-1.2, 1.2, (3, 4)).astype(np.float32)  # also outside the bounds (clipped)
        vo, vr, _, _, vi = venv.step(acts)
        for i, e in enumerate(envs):
            o, r, _, _, info = e.step(acts[i])
            _compare(i, vo, vr, vi, o, r, info, scales, exact=False)


def test_large_batch_matches_single():
    """A batch of 70 vehicles (over GJ_MIN_ROWS: the kernel accumulates the damper torques by an
    in-place dgemm, the numpy path factors by an LU vectorised over the batch) against single
    environments, with tire lift-off: within RTOL per step, both paths."""
    N = C.GJ_MIN_ROWS + 6
    kw = dict(axle="front", episode_s=0.4, preroll_s=0.1, roughness=25.0, speed_kmh=12.0)
    venv = gym.make_vec("TorsioRide-v0", num_envs=N, vectorization_mode="vector_entry_point",
                        max_episode_steps=40, **kw)
    venv.reset(seed=100)
    scales = _scales(venv.unwrapped.core)
    check = (0, 1, N // 2, N - 1)
    envs = {i: gym.make("TorsioRide-v0", max_episode_steps=40, **kw) for i in check}
    for i, e in envs.items():
        e.reset(seed=100 + i)
    rng = np.random.default_rng(2)
    n_lift = 0
    for _ in range(35):
        acts = rng.uniform(-1, 1, (N, 2)).astype(np.float32)
        vo, vr, _, _, vi = venv.step(acts)
        n_lift += int(np.sum(vi["lift_off"]))
        for i, e in envs.items():
            o, r, _, _, info = e.step(acts[i])
            _compare(i, vo, vr, vi, o, r, info, scales, exact=False)
    assert n_lift > 0  # lift-off inside the large batch


def test_vector_reset_mask_and_sync_equivalence():
    """The native vector env against gymnasium's SyncVectorEnv of single envs (same seeds, same
    autoreset): observations and rewards within tolerance, terminated / truncated equal."""
    kw = dict(axle="front", episode_s=0.3, preroll_s=0.1)
    venv = TorsioRideVectorEnv(num_envs=3, **kw)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("TorsioRide-v0", max_episode_steps=30, **kw)] * 3)
    a, _ = venv.reset(seed=5)
    b, _ = sync.reset(seed=5)
    _obs_close(a, b)
    sync.action_space.seed(0)
    for _ in range(70):
        act = sync.action_space.sample()
        oa, ra, tea, tra, _ = venv.step(act)
        ob, rb, teb, trb, _ = sync.step(act)
        _obs_close(oa, ob)
        _close(ra, rb, _scales(venv.core)["reward"], what="reward")
        np.testing.assert_array_equal(tea, teb)
        np.testing.assert_array_equal(tra, trb)
    o, _ = venv.reset(seed=[1, 2, 3], options={"reset_mask": np.array([True, False, True])})
    e = TorsioRideEnv(**kw)
    _obs_close(o[2], e.reset(seed=3)[0])


@pytest.mark.parametrize("N", (3, C.GJ_MIN_ROWS + 6))
def test_episode_a8_batch_vs_single(N):
    """The benchmark's number does not depend on the batch: a whole 30 s episode (the default
    configuration, random damping commands) of vehicles 0 and N - 1 of a batch against single
    environments: A(8), a_v, the rms and the mean damper power within A8_RTOL (rounding
    differences may grow over 3000 steps; measured about 1e-14)."""
    kw = dict(preroll_s=0.5)
    venv = TorsioRideVectorEnv(num_envs=N, **kw)
    check = (0, N - 1)
    envs = {i: TorsioRideEnv(**kw) for i in check}
    venv.reset(seed=30)
    for i, e in envs.items():
        e.reset(seed=30 + i)
    rng = np.random.default_rng(4)
    nl = venv.core.nl
    final = {}
    for t in range(venv.max_episode_steps):
        acts = rng.uniform(-1, 1, (N, nl)).astype(np.float32)
        vo, vr, _, vtr, vi = venv.step(acts)
        for i, e in envs.items():
            final[i] = e.step(acts[i])[4]
    assert vtr.all() and vi["episode_time"][0] == pytest.approx(30.0)
    for i, info in final.items():
        assert info["A8"] > 0.1  # (a real ride, m/s^2)
        for k in ("A8", "a_v", "mean_damper_power", "travel_rms"):
            _close(vi[k][i], info[k], 0.0, rtol=A8_RTOL, what=k)
        for k in ("rms_weighted", "rms_unweighted"):
            for a, x in info[k].items():
                _close(vi[k][a][i], x, 0.0, rtol=A8_RTOL, what=f"{k}[{a}]")


# ---------------------------------------------------------------- compiled kernel against the numpy path
def _row(info: dict, i: int) -> dict:
    """Row i of a vector env's info (without the ``_key`` masks), as a single env's info."""
    return {k: ({a: x[i] for a, x in v.items() if not a.startswith("_")} if isinstance(v, dict) else v[i])
            for k, v in info.items() if not k.startswith("_")}


@pytest.mark.parametrize("N", (1, 70))
def test_kernel_env_matches_numpy_path(N):
    """The whole environment, compiled kernel vs the numpy implementation of the same scheme
    (LAPACK inverses for a single vehicle, the vectorised LU for 70; other operation orders):
    every step result within RTOL_PATHS, with tire lift-off (the numpy path redoes those rows step by
    step, the kernel applies the lift-off forces in the fused step)."""
    _need_kernel()
    kw = dict(axle="both", episode_s=0.4, preroll_s=0.1, roughness=25.0, speed_kmh=12.0)
    envs = {kern: TorsioRideVectorEnv(num_envs=N, kernel=kern, **kw) for kern in (True, False)}
    assert envs[True].core.kernel and not envs[False].core.kernel
    for e in envs.values():
        e.reset(seed=7)
    scales = _scales(envs[True].core)
    rng = np.random.default_rng(3)
    n_lift = 0
    for _ in range(35):
        acts = rng.uniform(-1, 1, (N, 4)).astype(np.float32)
        ok, rk, _, _, ik = envs[True].step(acts)
        on, rn, _, _, inn = envs[False].step(acts)
        n_lift += int(np.sum(ik["lift_off"]))
        for i in range(N):
            _compare(i, ok, rk, ik, on[i], rn[i], _row(inn, i), scales, exact=False, rtol=RTOL_PATHS)
    assert n_lift > 0


# ---------------------------------------------------------------- bit for bit: per-vehicle arithmetic
def test_kernel_rows_independent_of_batch():
    """The compiled per-vehicle step (action map and lag, damper solve with tire lift-off) works
    row by row: a vehicle's results are the same bit for bit alone (two rows) and anywhere in a
    batch of 70 (blocks of 4 rows, the last one padded)."""
    _need_kernel()
    core = C.RideCore(C.RideConfig(axle="both", roughness=25.0), kernel=True)
    g, nb, ns, nl = core.n_sub, core.nb, core.ns, core.nl
    fz = core.fused
    f0 = ns + g * nb
    R = 70
    rng = np.random.default_rng(8)
    act = rng.uniform(-1.2, 1.2, (R, nl)).astype(np.float32)
    c_app = rng.uniform(core.ct_min, core.ct_max, (R, nl))
    Y0 = rng.normal(size=(R, fz.A.shape[1]))
    Y0[:, f0:f0 + 4 * g] = rng.uniform(-0.3, 1.0, (R, 4 * g)) * 1e4  # lift-off in some rows

    def run(rows):
        n = len(rows)
        a, c_end, cb, dC = (np.empty((n, m)) for m in (nl, nl, nb, nb))
        C._damper.act(act[rows], c_app[rows], core.act_K, a, c_end, cb, dC, nl)
        Y = Y0[rows].copy()
        taus, fls, power, lf = np.empty((n, g * nb)), np.empty((n, 4 * g)), np.empty(n), np.empty(n)
        C._damper.solve(Y, ns, f0, *fz.kern, core.G_neg, dC, cb, taus, fls, power, lf, g)
        return [a, c_end, dC, Y, taus, fls, power, lf]

    full = run(np.arange(R))
    assert 0 < (full[7] > 0).sum() < R  # rows with and without lift-off
    for i in (0, 3, 4, 37, 69):
        for rows, pos in (([i, i], 0), ([(i + 1) % R, (i + 2) % R, i, (i + 3) % R, (i + 4) % R], 2)):
            for whole, part in zip(full, run(np.array(rows))):
                np.testing.assert_array_equal(whole[i], part[pos])


# ---------------------------------------------------------------- the switch and the BLAS threads
def test_kernel_switch(monkeypatch):
    """TORSIORIDE_KERNEL=0 / kernel=False force the numpy path, kernel=True / TORSIORIDE_KERNEL=1
    require the compiled kernel, anything else is refused with one clear line."""
    monkeypatch.setenv("TORSIORIDE_KERNEL", "0")
    assert not gym.make("TorsioRide-v0").unwrapped.core.kernel
    venv = gym.make_vec("TorsioRide-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert not venv.unwrapped.core.kernel
    if C.HAVE_KERNEL:  # the argument wins over the variable
        assert TorsioRideEnv(kernel=True).core.kernel and TorsioRideVectorEnv(2, kernel=True).core.kernel
    monkeypatch.setenv("TORSIORIDE_KERNEL", "maybe")
    with pytest.raises(ValueError, match="TORSIORIDE_KERNEL must be 0"):
        TorsioRideEnv()
    monkeypatch.delenv("TORSIORIDE_KERNEL")
    assert TorsioRideEnv().core.kernel == C.HAVE_KERNEL
    assert not gym.make("TorsioRide-v0", kernel=False).unwrapped.core.kernel
    monkeypatch.setattr(C, "HAVE_KERNEL", False)  # a build without a C compiler
    assert not TorsioRideEnv().core.kernel
    with pytest.raises(RuntimeError, match="kernel=False"):
        TorsioRideEnv(kernel=True)
    monkeypatch.setenv("TORSIORIDE_KERNEL", "1")
    with pytest.raises(RuntimeError, match="not built"):
        TorsioRideVectorEnv(2)
    with pytest.raises(RuntimeError, match="not built"):
        C.RideCore(C.RideConfig(), kernel=None)


def _blas_threads():
    from threadpoolctl import threadpool_info

    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_blas_single_threaded_inside_the_env_only():
    """The vector env's reset and step run their BLAS calls single-threaded (threads of
    two OpenBLAS pools fought over small products) and give the process its own thread counts
    back afterwards, also when the step raises."""
    from threadpoolctl import threadpool_limits

    venv = TorsioRideVectorEnv(num_envs=4, episode_s=0.1, preroll_s=0.1)
    core = venv.core
    seen = []
    adv = core.advance
    core.advance = lambda *a, **k: seen.append(_blas_threads()) or adv(*a, **k)
    try:
        with threadpool_limits(limits=2, user_api="blas"):
            before = _blas_threads()
            venv.reset(seed=0)
            venv.step(venv.passive_action())
            assert _blas_threads() == before
            with pytest.raises(ValueError):
                venv.step(np.zeros((3, 7), dtype=np.float32))
            assert _blas_threads() == before
    finally:
        del core.advance
    assert len(before) >= 2  # numpy's and SciPy's BLAS
    assert max(before) == 2  # (so that the limit inside is a change)
    assert len(seen) >= 2 and all(n == [1] * len(before) for n in seen), seen
