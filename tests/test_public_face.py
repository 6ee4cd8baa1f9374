"""The environment's public face: controllers, agents and evaluation use only
``config``, ``model``, ``links``, ``ct_nominal``, ``ct_bounds``, ``action_to_ct``,
``ct_to_action``, ``passive_action``, ``obs_names``, ``obs_scale``, ``sensor_rms`` (and the spaces)."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from torsioride_env import model as rm
from torsioride_env import params
from torsioride_env.control.registry import BUILTIN, controller_obs_mode, make_controller
from torsioride_env.envs import TorsioRideEnv, TorsioRideVectorEnv

ROOT = Path(__file__).resolve().parents[1]
FACE = ("config", "model", "links", "ct_nominal", "ct_bounds", "action_to_ct", "ct_to_action", "passive_action",
        "obs_names", "obs_scale", "sensor_rms", "action_space", "observation_space")


def _face(env) -> SimpleNamespace:
    """An object holding the public face of ``env`` and nothing else."""
    u = env.unwrapped
    return SimpleNamespace(**{k: getattr(u, k) for k in FACE})


@pytest.mark.parametrize("axle,mode", [("front", "state"), ("rear", "state"), ("both", "state"), ("rear", "sensors")])
def test_every_controller_builds_from_the_public_face_alone(axle, mode):
    env = TorsioRideEnv(axle=axle, obs_mode=mode, episode_s=1.0, preroll_s=0.5)
    env.reset(seed=4)
    obs = [env.step(env.passive_action())[0] for _ in range(20)]
    obs = np.array(obs)
    face = _face(env)
    for name in BUILTIN:
        if controller_obs_mode(name, mode) not in (None, mode):
            continue
        a, b = make_controller(name, env), make_controller(name, face)
        assert a.describe() == b.describe()
        for o in obs:
            np.testing.assert_array_equal(a(o), b(o))
        np.testing.assert_array_equal(a(obs), b(obs))


def test_public_face_values():
    for axle in ("front", "rear", "both"):
        env = TorsioRideEnv(axle=axle, ct_range=(0.2, 5.0))
        venv = TorsioRideVectorEnv(num_envs=3, axle=axle, ct_range=(0.2, 5.0))
        m = rm.assemble(params.load_params("unloaded"), axle)
        for u in (env, venv):
            assert u.links == tuple(m.suspended_links)
            np.testing.assert_array_equal(u.model.K, m.K)  # the model the env simulates
            np.testing.assert_array_equal(u.ct_nominal, m.ct_bar[[2 * i for i in u.links]])
            lo, hi = u.ct_bounds
            np.testing.assert_allclose(lo, 0.2 * u.ct_nominal, rtol=1e-15)
            np.testing.assert_allclose(hi, 5.0 * u.ct_nominal, rtol=1e-15)
            pa = np.asarray(u.passive_action()).reshape(-1, len(u.links))[0]
            np.testing.assert_array_equal(u.action_to_ct(pa), u.ct_nominal)  # exact at the passive action
            a = np.linspace(-1, 1, 5 * len(u.links)).reshape(5, -1)
            np.testing.assert_allclose(u.ct_to_action(u.action_to_ct(a)), a, atol=1e-6)
            np.testing.assert_array_equal(u.ct_to_action(hi * 2), np.ones(len(u.links), np.float32))  # clipped
            assert u.config.axle == axle and u.config.ct_range == (0.2, 5.0)


def test_vehicle_state_is_public():
    env = TorsioRideEnv(axle="both", episode_s=1.0, preroll_s=0.5)
    env.reset(seed=1)
    for _ in range(5):
        *_, info = env.step(env.passive_action())
    vs = env.vehicle_state()
    assert set(vs["q"]) == set(rm.COORDS)
    np.testing.assert_array_equal(vs["ct_applied"], info["ct_applied"])
    np.testing.assert_array_equal(vs["seat_acc"], info["seat_acc"])
    assert vs["episode_time"] == pytest.approx(info["episode_time"])


def test_agents_and_clis_read_no_private_env_state():
    files = sorted((ROOT / "agents").glob("*.py")) + [ROOT / "train.py", ROOT / "evaluate.py",
                                                     ROOT / "torsioride_env/envs/render.py"]
    pat = re.compile(r"\.core\b|\b_attr\b|\._last\b|\._st\b")
    hits = [f"{f.name}:{i + 1}: {ln.strip()}" for f in files for i, ln in enumerate(f.read_text().splitlines())
            if pat.search(ln)]
    assert not hits, hits


def test_obs_mode_check_uses_the_config():
    env = TorsioRideEnv(axle="rear", obs_mode="sensors")
    for name in BUILTIN:
        if controller_obs_mode(name) == "state":
            with pytest.raises(ValueError, match="obs_mode='state'"):
                make_controller(name, _face(env))
