"""End stops of the torsion bars (envs/stops.py, docs/model.md "End stops"): they
engage and bound the rotation, store and return energy like a spring, never act on small motion,
run the same on the numpy path and in the compiled kernel, and report travel in info and JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from torsioride_env.envs import TorsioRideEnv, TorsioRideVectorEnv
from torsioride_env.envs import core as C
from torsioride_env.envs._common import get_core
from torsioride_env.envs.config import RideConfig
from torsioride_env.model import COORDS
from torsioride_env.params import load_end_stops


def _run(n_steps=500, action=-1.0, seed=3, **kw):
    """A single env at a constant action; its last info and the peak chassis-side bar rotation."""
    env = TorsioRideEnv(episode_s=n_steps * 0.01, preroll_s=1.0, **kw)
    env.reset(seed=seed)
    a = np.full(env.action_space.shape, action, dtype=np.float32)
    infos = [env.step(a)[4] for _ in range(n_steps)]
    return infos, max(float(np.abs(i["bar_rot"]).max()) for i in infos)


def test_stop_engages_and_bounds_the_rotation():
    """The softest damper (action -1) on the nominal terrain drives the bars far past a 0.05 rad
    clearance without stops; with them the rotation stays near the clearance and the stops hit."""
    c = 0.05
    free, peak_free = _run(end_stops=False)
    stop, peak_stop = _run(stop_clearance=c)
    assert free[-1]["travel"]["stop_hits"] == 0
    assert peak_free > 2.5 * c  # (0.16 rad)
    hits = stop[-1]["travel"]["stop_hits"]
    assert hits > 10
    assert abs(stop[-1]["travel"]["peak_rad"] - peak_stop) < 1e-15  # info's peak: the same samples
    assert peak_stop - c < 0.4 * (peak_free - c)  # overshoot past the clearance: under 40 % of the free one
    # the hits are counted per contact: non-decreasing, at most one per bar and control step
    h = np.array([i["travel"]["stop_hits"] for i in stop])
    assert np.all(np.diff(h) >= 0) and np.all(np.diff(h) <= 8)


def test_stop_torque_restores_and_returns_the_energy():
    """Physics: the vehicle rocks in roll from an initial roll rate, no terrain, the damping at its
    base value; the env's scheme (the stop torque held over each internal step, from the predicted
    mid-step rotation, through the bars' input map).  The torque opposes the penetration, and the
    work the bars do on the stops over each whole contact (stored, then given back) is ~0 against
    the peak energy stored in the stop: an elastic stop dissipates nothing (the discrete rule loses a
    few per cent at entry and exit, and never gains)."""
    core = get_core(RideConfig(stop_clearance=0.01), kernel=False)
    d, st = core.d, core.stops
    n = core.model.n
    x = np.zeros(d.ns)
    x[n + COORDS.index("phi_s")] = 0.5  # rad/s chassis roll rate
    Gt = d.Gt[:, core.bars]
    bro = d.bar_rot[core.bars]
    th = bro @ x
    work = np.zeros(core.nb)  # work of the bars on the stops in the current contact, J
    stored = np.zeros(core.nb)  # peak stop energy of that contact, k e^2 / 2, J
    contacts = []
    for _ in range(400):  # 2 s at 5 ms
        S = st.Ps @ x
        ts = core.stop_torque(S[None])[0]
        e = S - np.clip(S, -st.clearance, st.clearance)
        assert np.all(ts * e >= 0.0)  # restoring: against the penetration
        x = d.Phi @ x + Gt @ ts
        th1 = bro @ x
        work += ts * (th1 - th)
        stored = np.maximum(stored, 0.5 * st.stiffness * e ** 2)
        for b in np.nonzero((ts == 0.0) & (stored > 0.0))[0]:  # contact over: energy balance
            contacts.append((work[b], stored[b]))
            work[b] = stored[b] = 0.0
        th = th1
    W, E = np.array(contacts).T
    big = E > 0.5  # J: contacts deeper than grazing
    assert big.sum() >= 8
    # at least 90 % of the stored energy comes back (measured 1-8 %: the held torque at entry and exit),
    # and a contact never gives back more than it took (the scheme does not inject energy)
    assert np.all(W[big] < 0.10 * E[big]) and np.all(W[big] > -1e-3 * E[big])


def test_no_engagement_on_small_input_equals_the_stopless_env():
    """Small terrain: the stops never engage and the env equals the env without them to 1e-12
    (the stop coordinates only add columns to the fused product)."""
    kw = dict(roughness=0.25, episode_s=1.0, preroll_s=0.5)
    env_s, env_f = TorsioRideEnv(**kw), TorsioRideEnv(end_stops=False, **kw)
    assert env_s.unwrapped.core.stops is not None and env_f.unwrapped.core.stops is None
    o1, _ = env_s.reset(seed=5)
    o2, _ = env_f.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(100):
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        o1, r1, _, _, i1 = env_s.step(a)
        o2, r2, _, _, i2 = env_f.step(a)
        np.testing.assert_allclose(o1, o2, rtol=1.2e-7, atol=1e-12)
        assert abs(r1 - r2) <= 1e-12 * (abs(r2) + 1.0)
        np.testing.assert_allclose(i1["bar_rot"], i2["bar_rot"], rtol=1e-12, atol=1e-14)
        assert abs(i1["A8"] - i2["A8"]) <= 1e-12 * i2["A8"]
    assert i1["travel"]["stop_hits"] == 0 and i1["travel"]["peak_rad"] < 0.5 * load_end_stops().clearance_f


@pytest.mark.parametrize("axle", ("both", "rear"))
def test_kernel_and_numpy_paths_agree_with_stops_engaged(axle):
    if not C.HAVE_KERNEL:
        pytest.skip("the compiled damper kernel is not built")
    kw = dict(axle=axle, episode_s=0.5, preroll_s=0.1, roughness=25.0, speed_kmh=12.0, stop_clearance=0.05)
    envs = {k: TorsioRideVectorEnv(num_envs=3, kernel=k, **kw) for k in (True, False)}
    for e in envs.values():
        e.reset(seed=7)
    rng = np.random.default_rng(3)
    n_lift = 0
    for _ in range(50):
        a = rng.uniform(-1, 1, (3, envs[True].core.nl)).astype(np.float32)
        ok, rk, _, _, ik = envs[True].step(a)
        on, rn, _, _, inn = envs[False].step(a)
        np.testing.assert_allclose(ik["bar_rot"], inn["bar_rot"], rtol=1e-11, atol=1e-11 * C.SCALE_BAR_ROT)
        np.testing.assert_allclose(rk, rn, rtol=1e-11, atol=1e-11 * C.SCALE_ACC ** 2)
        np.testing.assert_array_equal(ik["travel"]["stop_hits"], inn["travel"]["stop_hits"])
        np.testing.assert_allclose(ik["travel"]["peak_rad"], inn["travel"]["peak_rad"], rtol=1e-11)
        n_lift += int(ik["lift_off"].sum())
    assert ik["travel"]["stop_hits"].sum() > 0 and n_lift > 0  # (the numpy path redoes lift-off rows step by step)


def test_travel_in_info_single_and_vector():
    env = TorsioRideEnv(episode_s=0.2, preroll_s=0.1)
    _, info = env.reset(seed=1)
    assert info["travel"] == {"rms_rad": 0.0, "peak_rad": 0.0, "stop_hits": 0}
    info = env.step(env.passive_action())[4]
    assert set(info["travel"]) == {"rms_rad", "peak_rad", "stop_hits"}
    assert info["travel"]["rms_rad"] == info["travel_rms"] and isinstance(info["travel"]["stop_hits"], int)
    assert info["travel"]["peak_rad"] == float(np.abs(info["bar_rot"]).max())
    venv = TorsioRideVectorEnv(num_envs=2, episode_s=0.2, preroll_s=0.1)
    venv.reset(seed=1)
    vi = venv.step(venv.passive_action())[4]
    assert vi["travel"]["stop_hits"].dtype == np.int64 and vi["_travel"].all()
    assert vi["travel"]["peak_rad"][0] == info["travel"]["peak_rad"]  # vehicle 0 = the single env, seed 1
    assert vi["stop_hits_link"].shape == (2, 4) and info["stop_hits_link"].tolist() == [0, 0, 0, 0]


def test_travel_in_evaluation_json(tmp_path):
    from agents.cli.evaluate import main

    out = tmp_path / "e.json"
    assert main(["--axle", "rear", "--controller", "passive", "--episodes", "1", "--episode-s", "0.5",
                 "--json", str(out)]) == 0
    t = json.loads(out.read_text())["controllers"]["passive"]["travel"]
    assert set(t) == {"rms_rad", "peak_rad", "stop_hits", "per_axle"} and t["stop_hits"] == 0
    assert 0 < t["rms_rad"] < t["peak_rad"] and list(t["per_axle"]) == ["rear"]  # (rear suspended only)
    assert t["per_axle"]["rear"] == {"rms_rad": pytest.approx(t["rms_rad"], rel=1e-12), "peak_rad": t["peak_rad"],
                                     "stop_hits": 0}


def test_config_checks():
    with pytest.raises(ValueError, match="end_stops"):
        RideConfig(end_stops="yes")
    with pytest.raises(ValueError, match="needs end_stops=True"):
        RideConfig(end_stops=False, stop_clearance=0.1)
    with pytest.raises(ValueError, match="stop_clearance"):
        RideConfig(stop_clearance=-0.1)
    assert RideConfig(stop_clearance=0.1) != RideConfig()  # (a different core)


@pytest.mark.parametrize("dt", (0.005, 0.01))
def test_stops_stable_and_unstable_ones_refused(dt, monkeypatch):
    """With every stop engaged the internal step is linear: its spectral radius is < 1 for the data
    file's stops (every set-up and load: measured 0.9991 at dt = 5 ms), and a core whose stops
    would be unstable (10 x stiffer) is refused when built."""
    from torsioride_env.envs import stops as S
    from torsioride_env.envs.core import RideCore

    for axle in ("front", "rear", "both"):
        for load in ("unloaded", "loaded"):
            core = get_core(RideConfig(axle=axle, load=load, dt=dt), kernel=False)
            assert 0.99 < core.stop_spectral_radius() < 1.0
    es = load_end_stops()
    monkeypatch.setattr(S, "load_end_stops", lambda: es.__class__(es.clearance_f, es.clearance_r,
                                                                  10 * es.stiffness_f, 10 * es.stiffness_r))
    with pytest.raises(ValueError, match="numerically unstable"):
        RideCore(RideConfig(axle="rear", dt=dt), kernel=False)


def test_preroll_vehicle_reaching_a_stop_takes_the_general_path():
    """The fast passive pre-roll is linear: a vehicle whose bar reaches a stop during it is redone by
    the general path, so the episode starts where the step-by-step pre-roll (every step with the
    stops) ends, not where the stop-less one does."""
    from torsioride_env.envs.core import RideCore

    cfg = RideConfig(stop_clearance=0.02, preroll_s=2.0, episode_s=1.0)
    starts = {}
    for name, c, fast in (("fast", cfg, True), ("general", cfg, False),
                          ("no_stops", RideConfig(end_stops=False, preroll_s=2.0, episode_s=1.0), True)):
        core = RideCore(c, kernel=False)
        if not fast:
            core.pre = None  # every pre-roll step by the general path
        st = core.new_state(1)
        core.reset_rows(st, np.array([0]), [np.random.default_rng(11)], [11])
        starts[name] = st.x[0].copy()
    n = RideCore(cfg, kernel=False).model.n
    q = {k: v[:n] for k, v in starts.items()}
    scale = np.abs(q["general"]).max()
    assert np.abs(q["fast"] - q["general"]).max() < 1e-9 * scale
    assert np.abs(q["no_stops"] - q["general"]).max() > 1e-3 * scale  # (the stops did act in the pre-roll)
