"""Registered task ids, the action wrappers (single and vector) and the public SB3 helper."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import torsioride_env
from torsioride_env import wrappers as w


@pytest.mark.parametrize("env_id,axle,n_links", [("TorsioRide-Both-v0", "both", 4), ("TorsioRide-Front-v0", "front", 2),
                                                  ("TorsioRide-Rear-v0", "rear", 2), ("TorsioRide-v0", "both", 4)])
def test_registered_ids(env_id, axle, n_links):
    """Each id makes, passes Gymnasium's checker and is the documented task (sensing track)."""
    env = gym.make(env_id, preroll_s=0.0)
    u = env.unwrapped
    assert env.spec.id == env_id and env.spec.version == 0
    assert (u.config.axle, u.config.load, u.config.speed_kmh, u.config.obs_mode) == (axle, "unloaded", 5.0, "sensors")
    assert env.action_space.shape == (n_links,) and len(u.links) == n_links
    assert list(u.obs_names) == list(gym.make("TorsioRide-v0", axle=axle).unwrapped.obs_names)
    check_env(u, skip_render_check=True)
    if env_id in torsioride_env.TASKS:  # a task id takes the env's kwargs on top
        assert gym.make(env_id, obs_mode="state").unwrapped.config.obs_mode == "state"
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.single_action_space.shape == (n_links,) and venv.config.axle == axle


def _run(env, actions, seed=5, steps=20):
    env.reset(seed=seed)
    out = []
    for k in range(steps):
        a = actions(k) if callable(actions) else actions
        out.append(env.step(a)[1])
    return np.array(out)


def test_log_ratio_wrapper():
    """u = 0 is the passive suspension (same rewards), u = -1 / +1 the ends of ct_range, equal
    steps in u equal factors in damping; the vector mirror maps each row the same way."""
    env = gym.make("TorsioRide-Front-v0", preroll_s=0.0)
    u = env.unwrapped
    nom = u.ct_from_action(u.passive_action())
    ct = lambda x: u.ct_from_action(w.log_ratio_action(np.full(2, x), u.config.ct_range))  # noqa: E731
    np.testing.assert_allclose(ct(0.0), nom, rtol=1e-6)
    np.testing.assert_allclose(ct(-1.0), 0.1 * nom, rtol=1e-6)
    np.testing.assert_allclose(ct(1.0), 10.0 * nom, rtol=1e-6)
    np.testing.assert_allclose(ct(0.5) / nom, np.sqrt(10.0), rtol=1e-5)
    wrapped = w.LogRatioAction(gym.make("TorsioRide-Front-v0", preroll_s=0.0))
    np.testing.assert_allclose(_run(wrapped, np.zeros(2, np.float32)), _run(env, u.passive_action()), rtol=1e-6)
    venv = w.VectorLogRatioAction(gym.make_vec("TorsioRide-Front-v0", num_envs=3, vectorization_mode="vector_entry_point"))
    batch = np.array([[0.0, 0.5], [-1.0, 1.0], [0.3, -0.7]], np.float32)
    np.testing.assert_array_equal(venv.actions(batch), np.stack([wrapped.action(r) for r in batch]))


class CountingLaw:
    """A callable base law: the passive action, counting its calls and resets."""

    def __init__(self, env):
        self.a = env.unwrapped.passive_action()
        self.calls = self.resets = 0

    def __call__(self, obs):
        self.calls += 1
        return np.broadcast_to(self.a, np.shape(obs)[:-1] + self.a.shape[-1:]).copy()

    def reset(self):
        self.resets += 1


def passive_factory(env):  # for the "module:factory" form
    return CountingLaw(env)


def test_residual_wrapper_base_forms():
    """u = 0 reproduces the base law (built-in name, callable, module:factory); u = +-1 scales its
    damping by hi ** +-span, clipped to ct_range."""
    from torsioride_env.control.registry import make_controller

    kw = {"obs_mode": "state", "preroll_s": 0.5}
    law_env = gym.make("TorsioRide-Both-v0", **kw)
    law = make_controller("add", law_env)
    obs, _ = law_env.reset(seed=5)
    ref = []
    for _ in range(20):
        obs, r, *_ = law_env.step(law(obs))
        ref.append(r)
    res = w.ResidualAction(gym.make("TorsioRide-Both-v0", **kw), base="add")
    np.testing.assert_allclose(_run(res, np.zeros(4, np.float32)), ref, rtol=1e-6)
    # the authority: +-1 multiplies / divides the base damping by 10 ** span, within ct_range
    for span in (0.5, 0.2):
        r = w.ResidualAction(gym.make("TorsioRide-Both-v0", **kw), base=CountingLaw(law_env), span=span)
        r.reset(seed=1)
        u = r.unwrapped
        up, dn = u.ct_from_action(r.action(np.ones(4))), u.ct_from_action(r.action(-np.ones(4)))
        nom = u.ct_from_action(u.passive_action())
        np.testing.assert_allclose(up / nom, 10.0 ** span, rtol=1e-5)
        np.testing.assert_allclose(dn / nom, 10.0 ** -span, rtol=1e-5)
    f = w.ResidualAction(gym.make("TorsioRide-Front-v0"), base="tests.test_wrappers:passive_factory")
    assert type(f.base).__name__ == "CountingLaw" and f.base_spec == "tests.test_wrappers:passive_factory"
    f.reset(seed=0)
    f.step(np.zeros(2, np.float32))
    assert (f.base.calls, f.base.resets) == (2, 1)  # once per observation (reset's, the step's), one reset
    f.action(np.zeros(2, np.float32))
    assert f.base.calls == 2  # action() reuses the observation's base action
    with pytest.raises(ValueError, match="span"):
        w.ResidualAction(gym.make("TorsioRide-Front-v0"), base=f.base, span=0.0)
    with pytest.raises(ValueError, match="state"):  # the oracle law needs the full state
        w.ResidualAction(gym.make("TorsioRide-Front-v0"), base="clipped_lqr")
    # the other classic laws run on the sensors track through the Kalman filter (torsioride_env.control.observer)
    assert w.ResidualAction(gym.make("TorsioRide-Front-v0"), base="add").base_spec == "add"
    with pytest.raises(gym.error.ResetNeeded):
        w.ResidualAction(gym.make("TorsioRide-Front-v0"), base=f.base).action(np.zeros(2))


def test_vector_residual_resets_the_law_with_the_episodes():
    """The vector mirror feeds the batch to the base law and resets it when the vehicles start
    new episodes (next-step autoreset) and on reset(); u = 0 is the law's action row by row."""
    venv = gym.make_vec("TorsioRide-Front-v0", num_envs=3, vectorization_mode="vector_entry_point", episode_s=0.05,
                        max_episode_steps=5, preroll_s=0.0)
    law = CountingLaw(venv)
    v = w.VectorResidualAction(venv, base=law)
    v.reset(seed=0)
    assert law.resets == 1
    np.testing.assert_allclose(v.actions(np.zeros((3, 2))), np.tile(venv.passive_action()[0], (3, 1)), atol=1e-6)
    for k in range(6):
        _, _, term, trunc, _ = v.step(np.zeros((3, 2), np.float32))
        assert law.resets == (1 if k < 5 else 2), k  # step 6 restarted the episodes
    assert law.calls == 7


def test_layering_and_vector_mirror():
    """torsioride_env imports no agents code at module level; every single-env wrapper has its mirror."""
    code = ("import sys, torsioride_env, torsioride_env.wrappers, torsioride_env.sb3; "
            "assert not [m for m in sys.modules if m == 'agents' or m.startswith('agents.')], 'agents imported'")
    subprocess.run([sys.executable, "-c", code], check=True)
    assert w.vector_mirror(w.ResidualAction) is w.VectorResidualAction
    assert w.vector_mirror(w.VectorLogRatioAction) is w.VectorLogRatioAction
    with pytest.raises(TypeError, match="mirror"):
        w.vector_mirror(gym.wrappers.ClipAction)


def test_make_vec_env_helper_pins_blas_and_reports_episodes():
    """torsioride_env.sb3.make_vec_env: n vehicles in one SB3 VecEnv, the wrapper's vector mirror
    inside, ride metrics at the episode ends, one BLAS thread inside every call (and the user's
    counts outside)."""
    from stable_baselines3.common.vec_env import VecEnv

    from torsioride_env.envs._blas import LIMITER
    from torsioride_env.sb3 import make_vec_env

    seen = []

    class Probe(CountingLaw):
        def __call__(self, obs):
            seen.append(LIMITER.current())
            return super().__call__(obs)

    env = make_vec_env("TorsioRide-Front-v0", 4, seed=3, episode_s=0.05, wrapper_class=w.ResidualAction,
                       wrapper_kwargs={"base": lambda o: probe(o)})
    probe = Probe(env.venv.venv)
    assert isinstance(env, VecEnv) and env.num_envs == 4
    assert isinstance(env.venv.venv, w.VectorResidualAction)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=2, user_api="blas"):  # the user's setting, > 1 even on one core
        outside = LIMITER.current()
        env.reset()
        for _ in range(5):
            obs, rew, done, infos = env.step(np.zeros((4, 2), np.float32))
        assert LIMITER.current() == outside and max(outside) == 2
    assert done.all() and all("A8" in i and "episode" in i for i in infos)
    assert seen and all(all(n == 1 for n in c if n is not None) for c in seen)
    with pytest.raises(ValueError, match="n_envs"):
        make_vec_env("TorsioRide-v0", 0)


def _estimate_error(tell: bool) -> float:
    """rms error of the Kalman estimate of the chassis/axle velocities of ``lqg`` under a residual
    that moves its damping (u = -1 all along: lqg's damping divided by 10 ** 0.5), against the true state of a twin on the oracle
    track (same terrain, same actions: the same vehicle)."""
    from torsioride_env.control.observer import OracleState

    kw = {"preroll_s": 0.5, "episode_s": 3.0}
    res = w.ResidualAction(gym.make("TorsioRide-Both-v0", **kw), base="lqg", span=0.5)
    twin = gym.make("TorsioRide-Both-v0", obs_mode="state", **kw)
    law, oracle = res.base, OracleState(twin)
    n = law.model.n
    seen = []
    inner = law.law
    law.law = lambda x: (seen.append(np.array(x[..., :2 * n])), inner(x))[1]
    if not tell:
        law.applied = lambda a: None  # the filter keeps predicting with lqg's own command
    obs, _ = res.reset(seed=3)
    tobs, _ = twin.reset(seed=3)
    err, u = [], np.full(4, -1.0, np.float32)
    for _ in range(150):
        a = res.action(u)
        obs, r, *_ = res.env.step(a)
        res._observe(obs)
        truth = oracle(tobs)
        tobs, tr, *_ = twin.step(a)
        assert r == pytest.approx(tr, rel=1e-9)  # the same vehicle on both tracks
        err.append((seen[-1] - truth)[n:])
    return float(np.sqrt(np.mean(np.square(err[20:]))))


def test_residual_tells_an_estimator_fed_law_the_damping_applied():
    """A residual over ``lqg`` (sensors track) tells the law the damping it really sent
    (``law.applied``): the Kalman filter then predicts with it, and its velocity estimate stays
    closer to the true state than when it predicts with the law's own (overridden) command
    (measured: rms 0.0249 told, 0.0390 not told; 0.0249 with u = 0)."""
    told, untold = _estimate_error(True), _estimate_error(False)
    print(f"velocity estimate rms error: told {told:.4g}, not told {untold:.4g}")
    assert told < 0.8 * untold


def test_pretrained_variants_resolve_to_their_folders(tmp_path, monkeypatch):
    """``pretrained`` is agents/pretrained/AXLE_LOAD, ``pretrained:VARIANT`` AXLE_LOAD_VARIANT; a
    missing one is one line naming what is shipped."""
    from agents.runs import paths as policy_paths
    from agents.runs.errors import AgentError

    for name in ("both_unloaded", "both_unloaded_oracle"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "best_model.zip").write_bytes(b"x")
        (tmp_path / name / "config.json").write_text("{}")
    monkeypatch.setattr(policy_paths, "PRETRAINED_DIR", tmp_path)
    assert policy_paths.resolve_policy_path("pretrained", "both", "unloaded")[0] == tmp_path / "both_unloaded" / "best_model.zip"
    assert policy_paths.resolve_policy_path("pretrained:oracle", "both", "unloaded")[0].parent.name == "both_unloaded_oracle"
    with pytest.raises(AgentError, match="shipped: both_unloaded, both_unloaded_oracle"):
        policy_paths.resolve_policy_path("pretrained:scratch", "both", "unloaded")
