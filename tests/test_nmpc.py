"""The horizon sweep (torsioride_env.control.horizon) and the causal MPC (torsioride_env.control.nmpc)."""

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import torsioride_env  # noqa: F401
from agents.evaluation import bound as B
from torsioride_env.control.registry import make_controller
from agents.evaluation.episodes import make_vec_env, run_episodes
from torsioride_env.control import horizon as hz
from torsioride_env.control.nmpc import NMPC

kernel_only = pytest.mark.skipif(not hz.HAVE_KERNEL, reason="the compiled horizon kernel is not built")


@pytest.fixture(scope="module")
def both():
    """A 1 s both-axle episode of terrain 20000: the bound's problem and its horizon model."""
    env = gym.make("TorsioRide-v0", axle="both", obs_mode="state", episode_s=1.0, max_episode_steps=100)
    P, _ = B.problem_from_env(env, 20000)
    m, inp, x0 = B.horizon_problem(P)
    return env, P, m, inp, x0


def _cmd(P, seed):
    rng = np.random.default_rng(seed)
    return P.ct_min + rng.uniform(0.0, 1.0, (P.K, P.nl)) * (P.ct_max - P.ct_min)


def _lifted(inp, P, steps):
    """The terrain inputs with the static tire loads removed at ``steps``: the tires lift off there."""
    gw, rw, Fw = inp
    Fw = Fw.copy()
    Fw[steps] -= 1.5 * P.d.F0
    return gw, rw, Fw


def test_reduced_state_is_exact(both):
    """The horizon's reduced state (mechanics + the ISO filters of a_wx, a_wy, a_wz) gives the bound's
    cost of the full model (the same recursion), to rounding."""
    env, P, m, inp, x0 = both
    assert m.ns < P.d.ns
    cmd = _cmd(P, 0)
    lag = env.unwrapped.config.lag_weights
    c0 = env.unwrapped.ct_nominal
    J_full = B.forward(P, B.lag_apply(cmd, c0, *lag))["J"]
    J, _, _ = hz.cost_grad(m, inp, x0, cmd, c0, P.ct_min, lag, P.n_sub, kernel=False)
    assert J == pytest.approx(J_full, rel=1e-12)


@pytest.mark.parametrize("kernel", [False, pytest.param(True, marks=kernel_only)])
@pytest.mark.parametrize("lift", [False, True])
def test_gradient_matches_finite_differences(both, kernel, lift):
    """dJ/dcmd of the adjoint against central differences, with the travel penalty active and
    (``lift``) tires off the ground on some steps."""
    env, P, m, inp, x0 = both
    u = env.unwrapped
    if lift:
        inp = _lifted(inp, P, [30, 31, 32, 90])
    cmd = _cmd(P, 1)
    travel = (1e4, 0.004)
    args = (x0,)
    kw = dict(n_sub=P.n_sub, travel=travel, kernel=kernel)
    J, g, nlift = hz.cost_grad(m, inp, *args, cmd, u.ct_nominal, P.ct_min, u.config.lag_weights, **kw)
    assert (nlift > 0) == lift
    pen = hz.cost_grad(m, inp, x0, cmd, u.ct_nominal, P.ct_min, u.config.lag_weights, P.n_sub, (0.0, 0.0),
                       kernel=kernel)[0]
    assert J > pen  # the penalty is active
    rng = np.random.default_rng(2)
    for k, link in zip(rng.integers(0, P.K, 6), rng.integers(0, P.nl, 6)):
        h = 1e-6 * (P.ct_max[link] - P.ct_min[link])
        e = np.zeros_like(cmd)
        e[k, link] = h
        Jp = hz.cost_grad(m, inp, x0, cmd + e, u.ct_nominal, P.ct_min, u.config.lag_weights, grad=False, **kw)[0]
        Jm = hz.cost_grad(m, inp, x0, cmd - e, u.ct_nominal, P.ct_min, u.config.lag_weights, grad=False, **kw)[0]
        fd = (Jp - Jm) / (2 * h)
        assert g[k, link] == pytest.approx(fd, rel=2e-4, abs=1e-6 * np.abs(g).max())


@kernel_only
@pytest.mark.parametrize("lift", [False, True])
def test_kernel_agrees_with_numpy(both, lift):
    env, P, m, inp, x0 = both
    u = env.unwrapped
    if lift:
        inp = _lifted(inp, P, [10, 11, 50])
    cmd = _cmd(P, 3)
    out = [hz.cost_grad(m, inp, x0, cmd, u.ct_nominal, P.ct_min, u.config.lag_weights, P.n_sub, (1e4, 0.004),
                        kernel=k) for k in (True, False)]
    assert out[0][0] == pytest.approx(out[1][0], rel=1e-12)
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=0, atol=1e-11 * np.abs(out[1][1]).max())
    assert out[0][2] == out[1][2]


def test_environment_variable_forces_numpy(both, monkeypatch):
    """``TORSIORIDE_KERNEL=0`` runs the numpy recursion even when the kernel is built."""
    env, P, m, inp, x0 = both
    u = env.unwrapped

    class Refuse:
        def cost_grad(self, *a):
            raise AssertionError("the compiled kernel ran")

    monkeypatch.setattr(hz, "_horizon", Refuse())
    monkeypatch.setenv("TORSIORIDE_KERNEL", "0")
    J, g, _ = hz.cost_grad(m, inp, x0, _cmd(P, 4), u.ct_nominal, P.ct_min, u.config.lag_weights, P.n_sub)
    assert np.isfinite(J) and np.all(np.isfinite(g))


def test_advance_is_the_horizon_step(both):
    """One control step of :func:`horizon.advance` (batch) is the state the horizon sweep reaches."""
    env, P, m, inp, x0 = both
    u = env.unwrapped
    W, _ = u.simulation_inputs()
    cfg = u.config
    g = cfg.steps_per_control
    w = W[cfg.preroll_steps * g:][:g + 1]
    cmd = _cmd(P, 5)[:1]
    lm, le = cfg.lag_weights
    c = cmd + (u.ct_nominal - cmd) * lm
    x1 = hz.advance(m, x0[None], w[None], c - P.ct_min)[0]
    a_w = x1 @ m.Cw.T
    J, _, _ = hz.cost_grad(m, m.inputs(w), x0, cmd, u.ct_nominal, P.ct_min, (lm, le), g, grad=False)
    assert J == pytest.approx(float(a_w ** 2 @ m.wts), rel=1e-12)


FACE = ("config", "model", "links", "ct_nominal", "ct_bounds", "action_to_ct", "ct_to_action", "passive_action",
        "obs_names", "obs_scale", "sensor_rms", "action_space", "observation_space")


@pytest.mark.parametrize("mode", ["sensors", "state"])
def test_nmpc_is_causal_and_built_from_the_public_face(mode):
    """Built from the public face only (no terrain record to read), its action at step k depends on
    the observations up to k only: two observation sequences equal up to k give equal actions up to k."""
    env = gym.make("TorsioRide-v0", axle="front", obs_mode=mode, episode_s=1.0, max_episode_steps=100)
    face = SimpleNamespace(**{k: getattr(env.unwrapped, k) for k in FACE})
    c = NMPC(face, horizon=20, iterations=4, preview=True)
    obs, _ = env.reset(seed=20001)
    seq = [obs]
    for _ in range(12):
        obs, *_ = env.step(c(seq[-1]))
        seq.append(obs)
    other = [o.copy() for o in seq]
    for o in other[8:]:
        o += 0.3
    acts = []
    for s in (seq, other):
        c.reset()
        acts.append(np.array([c(o) for o in s]))
    np.testing.assert_array_equal(acts[0][:8], acts[1][:8])
    assert not np.array_equal(acts[0][8:], acts[1][8:])


def test_nmpc_batch_equals_single():
    """A batch of vehicles gives each vehicle the ride it gets alone (oracle track: the plan of each
    vehicle is computed row by row; on the sensors track the Kalman filter's batched algebra may
    round differently, which an optimiser stopped after a few iterations can amplify)."""
    kw = dict(axle="rear", obs_mode="state", episode_s=0.3, max_episode_steps=30)
    venv = make_vec_env(2, **kw)
    c = NMPC(venv, horizon=20, iterations=4)
    res = run_episodes(c, kw, [20000, 20001], venv=venv)["episodes"]
    single = run_episodes(NMPC(venv, horizon=20, iterations=4), kw, [20001])["episodes"][0]
    assert single["A8"] == res[1]["A8"]


def test_nmpc_plan_lowers_the_horizon_cost():
    """Each solve ends at a plan whose model cost is below that of its warm start."""
    env = gym.make("TorsioRide-v0", axle="both", obs_mode="state", episode_s=1.0, max_episode_steps=100)
    c = NMPC(env, horizon=30, iterations=6)
    obs, _ = env.reset(seed=20002)
    costs = []
    solve = c._solve

    def spy(x0, w, a0, u0):
        plan = solve(x0, w, a0, u0)
        inp = c.hm.inputs(w)
        J = [hz.cost_grad(c.hm, inp, x0, c.lo + u * c.span, a0, c.lo, c.lag, c.n_sub, c.travel, grad=False)[0]
             for u in (u0, plan)]
        costs.append(J)
        return plan

    c._solve = spy
    for _ in range(15):
        obs, *_ = env.step(c(obs))
    J = np.array(costs)
    assert len(J) == 15 and np.all(J[:, 1] <= J[:, 0]) and np.any(J[:, 1] < 0.99 * J[:, 0])


@pytest.mark.slow
def test_nmpc_below_lqg_on_a_tuning_terrain():
    """On 10 s of a tuning terrain (both axles, sensors track) the planned damping rides better than lqg."""
    from threadpoolctl import threadpool_limits

    kw = dict(axle="both", obs_mode="sensors", episode_s=10.0, max_episode_steps=1000)
    with threadpool_limits(limits=1, user_api="blas"):
        venv = make_vec_env(1, **kw)
        a_lqg = run_episodes(make_controller("lqg", venv), kw, [20000], venv=venv)["episodes"][0]["A8"]
        a_n = run_episodes(make_controller("nmpc", venv), kw, [20000], venv=venv)["episodes"][0]["A8"]
    assert a_n < 0.95 * a_lqg
