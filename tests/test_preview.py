"""The wheelbase preview: the ``preview=True`` observation (envs/sensing.py PreviewLine)
and the ``preview_lqg`` baseline (torsioride_env/control/preview.py)."""

import numpy as np
import pytest
from scipy.linalg import expm

from torsioride_env.envs import TorsioRideEnv, TorsioRideVectorEnv
from torsioride_env.terrain import kmh_to_ms


def _trace(env, steps, seed):
    obs = [env.reset(seed=seed)[0]]
    for _ in range(steps):
        obs.append(env.step(env.unwrapped.passive_action() if hasattr(env, "unwrapped") else env.passive_action())[0])
    return np.array(obs)


def test_preview_entries_are_the_front_signals_delayed_by_their_share_of_the_wheelbase():
    e = TorsioRideEnv(preview=True, preview_points=4, speed_kmh=10.0, episode_s=5.0)
    plain = TorsioRideEnv(speed_kmh=10.0, episode_s=5.0)
    names, scale = e.obs_names, e.obs_scale
    assert len(names) == e.observation_space.shape[0] == len(scale) == len(plain.obs_names) + 6 * 4
    assert names[:len(plain.obs_names)] == plain.obs_names  # the plain observation first, unchanged
    tau_steps = e.core.params.wheelbase / kmh_to_ms(10.0) / e.config.control_period  # 3.4 m at 2.78 m/s: 122.4
    d = e._preview.delays
    assert d.tolist() == [round(k * tau_steps / 4) for k in range(1, 5)] and d[-1] == 122
    obs = _trace(e, 300, seed=5)
    ref = _trace(plain, 300, seed=5)
    n0 = len(plain.obs_names)
    assert np.array_equal(obs[:, :n0], ref)  # the option adds entries and changes nothing else
    for src in ("axle_acc_link1", "bar_rot_link2", "bar_rate_link1"):
        i = names.index(src)
        assert scale[names.index(f"preview_{src}_1")] == scale[i]
        for k, dk in enumerate(d, start=1):
            j = names.index(f"preview_{src}_{k}")
            assert np.array_equal(obs[dk:, j], obs[:-dk, i])  # what the front sensor gave dk steps ago
            assert np.all(obs[:dk, j] == obs[0, i])  # before: the reset observation
    assert np.abs(obs[-100:, names.index("preview_bar_rot_link1_4")]).max() > 0


def test_preview_in_the_vector_env_equals_the_single_env_and_passes_the_checker():
    from gymnasium.utils.env_checker import check_env

    single = TorsioRideEnv(preview=True, episode_s=2.0)
    check_env(single)
    v = TorsioRideVectorEnv(num_envs=3, preview=True, episode_s=2.0)
    assert v.single_observation_space.shape == single.observation_space.shape
    seeds = [7, 8, 9]
    obs = [v.reset(seed=seeds)[0]]
    for _ in range(260):  # crosses an autoreset (200 steps): the new episode's history starts afresh
        obs.append(v.step(v.passive_action())[0])
    obs = np.array(obs)
    ref = _trace(single, 200, seed=8)
    np.testing.assert_allclose(obs[:201, 1], ref, rtol=0, atol=1e-5)
    first = obs[201, 1]  # the first observation of the next episode
    pv = [i for i, n in enumerate(single.obs_names) if n.startswith("preview_")]
    src = [single.obs_names.index(single.obs_names[i][len("preview_"):].rsplit("_", 1)[0]) for i in pv]
    assert np.array_equal(first[pv], first[src])


@pytest.mark.parametrize("kw, msg", [({"axle": "front"}, "axle='both'"), ({"obs_mode": "state"}, "obs_mode='sensors'"),
                                     ({"preview_points": 0}, "preview_points"), ({"preview_points": 2.5}, "preview_points"),
                                     ({"preview": "yes"}, "True or False")])
def test_preview_rejects_what_it_cannot_serve(kw, msg):
    with pytest.raises(ValueError, match=msg):
        TorsioRideEnv(**{"preview": True, **kw})


def test_preview_gains_equal_the_closed_form_integrals_for_a_constant_and_a_ramp():
    """Sum_j F_j z_r(j h) against -(1/rho) B' int_0^Tp e^{Ac' s} P G_r eta(s) ds in closed form:
    eta = a_c c for a constant elevation c, eta = c + a_c c s for a ramp c s."""
    from torsioride_env.control.lqr import comfort_lqr_terrain
    from torsioride_env.control.preview import preview_gains
    from torsioride_env.model import assemble
    from torsioride_env.params import load_params
    from torsioride_env.simulate import ContinuousRide

    m = assemble(load_params("unloaded"), "both")
    cr = ContinuousRide.build(m)
    bars = np.arange(8)
    rho, a_c, h, J = 3e-8, 0.05, 0.01, 120
    K, F = preview_gains(cr, bars, rho, a_c, h, J)
    A, Bu, G, P, K2 = comfort_lqr_terrain(cr, bars, rho, a_c)
    assert np.array_equal(K, K2)
    At = (A - Bu @ K).T
    n, T = len(At), J * h
    # int_0^T e^{At s} ds and int_0^T s e^{At s} ds from one block exponential
    Mb = np.zeros((3 * n, 3 * n))
    Mb[:n, :n], Mb[:n, n:2 * n], Mb[n:2 * n, 2 * n:] = At, np.eye(n), np.eye(n)
    E = expm(Mb * T)
    I0, I1r = E[:n, n:2 * n], E[:n, 2 * n:]  # I1r = int_0^T e^{At s} (T - s) ds
    I1 = T * I0 - I1r
    PG = P @ G[:, 2:4]
    c = np.array([0.03, -0.02])
    const_ref = -(Bu.T / rho) @ I0 @ PG @ (a_c * c)
    const = np.einsum("jbk,k->b", F, c)
    np.testing.assert_allclose(const, const_ref, rtol=1e-6, atol=1e-9 * np.abs(const_ref).max())
    s = np.arange(J + 1) * h
    ramp = np.einsum("jbk,jk->b", F, s[:, None] * c[None])
    ramp_ref = -(Bu.T / rho) @ (I0 @ PG @ c + a_c * I1 @ PG @ c)
    np.testing.assert_allclose(ramp, ramp_ref, rtol=1e-6, atol=1e-9 * np.abs(ramp_ref).max())
    assert np.abs(ramp_ref).max() > 0


def test_preview_lqg_uses_the_front_history_and_beats_lqg():
    """Same gains as lqg without history; on tuning terrains (20000+, never evaluated) the preview
    lowers A(8) on every terrain (measured -5 % over eight 30 s terrains; here 3 x 15 s)."""
    from agents.evaluation.episodes import run_episodes
    from torsioride_env.control.registry import make_controller

    kw = {"axle": "both", "episode_s": 15.0}
    seeds = [20000, 20001, 20002]
    from agents.evaluation.episodes import make_vec_env

    venv = make_vec_env(len(seeds), **kw)
    try:
        res = {}
        for name in ("lqg", "preview_lqg"):
            ctrl = make_controller(name, venv)
            res[name] = np.array([e["A8"] for e in run_episodes(ctrl, kw, seeds, venv=venv)["episodes"]])
        pv = make_controller("preview_lqg", venv)
        assert pv.describe()["preview_s"] == pytest.approx(3.4 / kmh_to_ms(5.0))
        assert pv.J == 244 and pv.F.shape == (245, 8, 2)
    finally:
        venv.close()
    assert np.all(res["preview_lqg"] < res["lqg"]), res


def test_preview_recipe_trains_and_its_policy_is_evaluated_with_the_preview(tmp_path, capsys):
    """The shipped preview recipe, shrunk: train.py trains it (residual over preview_lqg, preview
    observation), and evaluate.py runs the policy on a preview environment (its trained option)
    while the built-in controllers keep the plain one."""
    import json

    import yaml

    from agents.cli.evaluate import main as evaluate
    from agents.cli.train import main as train

    src = yaml.safe_load(open("agents/hyperparams/preview/sac_preview.yml"))
    entry = src["TorsioRide-v0"]
    assert entry["env_kwargs"]["preview"] is True
    assert entry["env_wrapper"][0]["torsioride_env.wrappers.ResidualAction"]["base"] == "preview_lqg"
    entry.update(n_timesteps=300, n_envs=2, learning_starts=100, buffer_size=2000, batch_size=32,
                 policy_kwargs="dict(net_arch=[16, 16])", callback=[{"agents.learning.callbacks.InitActorOutput": {"zero_mean": True}}])
    yml = tmp_path / "pv.yml"
    yml.write_text(yaml.safe_dump({"TorsioRide-v0": entry, "train.py": {"eval_freq": 200, "n_eval_episodes": 1}}))
    out = tmp_path / "run"
    rc = train(["--hyperparams", str(yml), "--out", str(out), "--axle", "both", "--episode-s", "1",
                "--final-episodes", "1", "--no-progress"], prog="train.py")
    so = capsys.readouterr().out
    assert rc == 0 and "with the wheelbase preview" in so and "residual over preview_lqg" in so
    cfg = json.loads((out / "config.json").read_text())
    n_plain = len(TorsioRideEnv().obs_names)
    assert cfg["spaces"]["observation_space"]["shape"] == [n_plain + 48 + 4]  # + preview + the law's action
    js = tmp_path / "ev.json"
    rc = evaluate(["--axle", "both", "--policy", str(out), "--controller", "lqg,preview_lqg", "--episodes", "1",
                   "--episode-s", "2", "--json", str(js)], prog="evaluate.py")
    assert rc == 0, capsys.readouterr()
    res = json.loads(js.read_text())
    assert {out.name, "lqg", "preview_lqg"} <= set(res["controllers"])
