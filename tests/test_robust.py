"""The environment as a Python object: copies and pickles continue like
the original, bad actions are refused before anything moves, every documented dt / control_period
works, episodes of any length run in flat memory and truncate themselves."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import torsioride_env  # noqa: F401
from torsioride_env.envs import TorsioRideEnv, TorsioRideVectorEnv
from torsioride_env.envs.core import N_SUB_MAX, TERRAIN_BLOCK_S

KW = dict(axle="both", preroll_s=0.1, episode_s=2.0)


def _actions(n, nl, seed=0, rows=None):
    rng = np.random.default_rng(seed)
    shape = (n, nl) if rows is None else (n, rows, nl)
    return rng.uniform(-1, 1, shape).astype(np.float32)


def _roll(env, acts):
    out = []
    for a in acts:
        o, r, te, tr, info = env.step(a)
        out.append((np.array(o, copy=True), np.array(r, copy=True), info["A8"]))
    return out


def _same(ra, rb, rtol=0.0):
    for (oa, ra_, aa), (ob, rb_, ab) in zip(ra, rb):
        np.testing.assert_allclose(oa, ob, rtol=rtol, atol=0)
        np.testing.assert_allclose(ra_, rb_, rtol=rtol, atol=0)
        np.testing.assert_allclose(aa, ab, rtol=rtol, atol=0)


# ---------------------------------------------------------------- copies
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("episode_s", [2.0, None])  # one terrain piece / a streamed terrain
def test_single_copy_continues_like_original(how, episode_s):
    kw = dict(KW, episode_s=episode_s)
    acts = _actions(60, 4)
    ref = gym.make("TorsioRide-v0", **kw)
    ref.reset(seed=3)
    ref_out = _roll(ref, acts)
    env = gym.make("TorsioRide-v0", **kw)
    env.reset(seed=3)
    _roll(env, acts[:20])
    cp = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    # the copy first runs other actions: if it shared memory with the original, the original would change
    _roll(cp, _actions(40, 4, seed=9))
    _same(_roll(env, acts[20:]), ref_out[20:])
    cp2 = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    more = _actions(30, 4, seed=5)
    # a pickle rebuilds the shared matrices: the same arithmetic, compared at a tolerance
    _same(_roll(cp2, more), _roll(env, more), rtol=0.0 if how == "deepcopy" else 1e-12)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("n", [1, 5])
def test_vector_copy_continues_like_original(how, n):
    acts = _actions(50, 4, rows=n)
    ref = TorsioRideVectorEnv(num_envs=n, **KW)
    ref.reset(seed=11)
    ref_out = _roll(ref, acts)
    env = TorsioRideVectorEnv(num_envs=n, **KW)
    env.reset(seed=11)
    _roll(env, acts[:10])
    cp = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    _roll(cp, _actions(20, 4, seed=2, rows=n))
    _same(_roll(env, acts[10:]), ref_out[10:])
    cp2 = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    more = _actions(30, 4, seed=4, rows=n)
    _same(_roll(cp2, more), _roll(env, more), rtol=0.0 if how == "deepcopy" else 1e-12)


# ---------------------------------------------------------------- bad actions
def test_nan_action_refused_before_anything_moves_single():
    acts = _actions(30, 4)
    ref = TorsioRideEnv(**KW)
    ref.reset(seed=1)
    ref_out = _roll(ref, acts)
    env = TorsioRideEnv(**KW)
    env.reset(seed=1)
    _roll(env, acts[:10])
    bad = acts[10].copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)
    _same(_roll(env, acts[10:]), ref_out[10:])  # as if the bad call never happened


def test_nan_action_refused_before_anything_moves_vector():
    acts = _actions(30, 4, rows=6)
    ref = TorsioRideVectorEnv(num_envs=6, **KW)
    ref.reset(seed=1)
    ref_out = _roll(ref, acts)
    env = TorsioRideVectorEnv(num_envs=6, **KW)
    env.reset(seed=1)
    _roll(env, acts[:10])
    bad = acts[10].copy()
    bad[4, 1] = np.nan  # one vehicle of the batch: the healthy ones must not advance either
    with pytest.raises(ValueError, match=r"NaN \(vehicle rows \[4\]\)"):
        env.step(bad)
    _same(_roll(env, acts[10:]), ref_out[10:])


def test_non_contiguous_actions_accepted():
    acts = _actions(20, 4, rows=5)
    a = TorsioRideVectorEnv(num_envs=5, **KW)
    b = TorsioRideVectorEnv(num_envs=5, **KW)
    a.reset(seed=0)
    b.reset(seed=0)
    for x in acts:
        xt = np.ascontiguousarray(x.T).T  # Fortran order: x.T of a (nl, N) array
        assert not xt.flags.c_contiguous
        ra, rb = a.step(x), b.step(xt)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[1], rb[1])
    s1, s2 = TorsioRideEnv(**KW), TorsioRideEnv(**KW)
    s1.reset(seed=0)
    s2.reset(seed=0)
    for x in acts[:, 0]:
        wide = np.repeat(x, 2)[::2]  # a strided view
        assert not wide.flags.c_contiguous
        np.testing.assert_array_equal(s1.step(x)[0], s2.step(wide)[0])


# ---------------------------------------------------------------- dt / control_period
CORNERS = [(0.001, 0.001), (0.001, 0.001 / N_SUB_MAX), (0.1, 0.1 / N_SUB_MAX), (0.1, 0.02), (0.02, 0.02),
           (0.01, 0.005)]


@pytest.mark.parametrize("cp,dt", CORNERS)
def test_every_documented_step_works(cp, dt):
    """Corners of the documented ranges: the episode runs to its truncation, the physics stays finite
    and the passive ride has the A(8) of the default configuration to within the sampling of the
    terrain (the records differ with dt) and the input hold."""
    env = gym.make("TorsioRide-v0", control_period=cp, dt=dt, episode_s=round(3.0 / cp) * cp, preroll_s=cp * 100)
    a8 = []
    for seed in (0, 1):
        env.reset(seed=seed)
        a = env.unwrapped.passive_action()
        for k in range(10**6):
            o, r, te, tr, info = env.step(a)
            assert np.isfinite(o).all() and np.isfinite(r)
            if tr:
                break
        assert k + 1 == round(3.0 / cp)
        a8.append(info["A8"])
    ref = gym.make("TorsioRide-v0", episode_s=3.0, preroll_s=1.0)
    a8_ref = []
    for seed in (0, 1):
        ref.reset(seed=seed)
        for _ in range(300):
            *_, info = ref.step(ref.unwrapped.passive_action())
        a8_ref.append(info["A8"])
    assert 0.5 < np.mean(a8) / np.mean(a8_ref) < 2.0, (a8, a8_ref)


def test_step_range_outside_is_refused_with_one_line():
    with pytest.raises(ValueError, match=f"between 1 and {N_SUB_MAX} times dt"):
        gym.make("TorsioRide-v0", control_period=0.1, dt=0.1 / (N_SUB_MAX + 1))
    with pytest.raises(ValueError, match="integer multiple"):
        gym.make("TorsioRide-v0", control_period=0.01, dt=0.003)


# ---------------------------------------------------------------- episode length
def test_env_truncates_itself_at_episode_s():
    env = gym.make("TorsioRide-v0", episode_s=1.5, preroll_s=0.1)  # no max_episode_steps
    assert env.spec.max_episode_steps is None
    env.reset(seed=0)
    for k in range(150):
        *_, te, tr, _ = env.step(env.action_space.sample())
        assert not te and tr == (k == 149)
    with pytest.raises(RuntimeError, match="call reset"):  # stepping on ignores truncated=True
        env.step(env.action_space.sample())
    env = gym.make("TorsioRide-v0", episode_s=1.5, preroll_s=0.1, max_episode_steps=100)  # a shorter TimeLimit
    env.reset(seed=0)
    for k in range(100):
        *_, tr, _ = env.step(env.action_space.sample())
    assert tr
    with pytest.raises(ValueError, match="leave max_episode_steps out"):
        TorsioRideVectorEnv(num_envs=2, episode_s=1.5, max_episode_steps=100)


def test_memory_per_vehicle_does_not_grow_with_episode_length():
    def nbytes(episode_s):
        v = TorsioRideVectorEnv(num_envs=2, episode_s=episode_s, preroll_s=1.0)
        st = v.core.new_state(2)
        return st.W.nbytes + st.U.nbytes

    block = nbytes(TERRAIN_BLOCK_S - 1.0)
    assert nbytes(60.0) == nbytes(600.0) == nbytes(3600.0 * 10) == nbytes(None)
    assert nbytes(600.0) <= 1.1 * block  # a block of terrain, whatever the episode length


def test_unbounded_episode_streams_terrain():
    env = gym.make("TorsioRide-v0", episode_s=None, preroll_s=0.1)
    env.reset(seed=2)
    a = env.unwrapped.passive_action()
    n = int(1.2 * TERRAIN_BLOCK_S / env.unwrapped.config.control_period)  # across a block boundary
    for _ in range(n):
        o, r, te, tr, info = env.step(a)
        assert not (te or tr)
    assert info["episode_time"] == pytest.approx(n * 0.01)
    assert 0.1 < info["A8"] < 10.0


def test_vector_streamed_episode_matches_single():
    """Vehicle i of the vector env reproduces a single env with seed s + i, across terrain blocks
    and the autoreset at the end of a streamed episode."""
    kw = dict(axle="both", preroll_s=0.1, episode_s=TERRAIN_BLOCK_S + 5.0)
    n_steps = int(round(kw["episode_s"] / 0.01)) + 30  # into the next episode
    venv = TorsioRideVectorEnv(num_envs=2, **kw)
    venv.reset(seed=40)
    envs = [TorsioRideEnv(**kw) for _ in range(2)]
    for i, e in enumerate(envs):
        e.reset(seed=40 + i)
    acts = _actions(n_steps, 4, seed=1, rows=2)
    for k, a in enumerate(acts):
        ov, rv, _, trv, _ = venv.step(a)
        for i, e in enumerate(envs):
            if k == n_steps - 30:  # the vector env's autoreset step: the single env resets
                o, _ = e.reset()
                np.testing.assert_allclose(ov[i], o, rtol=1e-9, atol=1e-9)
                continue
            o, r, _, tr, _ = e.step(a[i])
            assert tr == trv[i]
            np.testing.assert_allclose(ov[i], o, rtol=1e-6, atol=1e-6)  # float32 observations
            np.testing.assert_allclose(rv[i], r, rtol=1e-9, atol=1e-12)


def _rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


@pytest.mark.slow
def test_600_s_episode_flat_memory():
    env = gym.make("TorsioRide-v0", episode_s=600.0)
    env.reset(seed=0)
    a = env.unwrapped.passive_action()
    r0 = None
    for k in range(70_000):
        *_, te, tr, _ = env.step(a)
        if k == 100:
            r0 = _rss_mb()
        if tr:
            break
    assert k + 1 == 60_000
    assert _rss_mb() - r0 < 100.0
