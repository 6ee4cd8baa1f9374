"""The compiled kernel's task arithmetic (``act``: action map and actuator lag; ``post``:
observation, comfort reward, episode metrics) against the numpy reference of RideCore
(``_a2ct`` and the lag, ``observe``, ``reward_and_metrics``, ``metrics``), column by named column
(``MET_COLUMNS``), at rtol 1e-12."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from torsioride_env.envs import core as C
from torsioride_env.envs._common import MET, MET_COLUMNS
from torsioride_env.model import SEAT_OUTPUTS

RTOL = 1e-12


def _kernel():
    if not C.HAVE_KERNEL:
        pytest.skip("compiled kernel not built")


@pytest.mark.parametrize("lag", [0.0, 0.015])
def test_kernel_act_matches_numpy(lag):
    _kernel()
    core = C.RideCore(C.RideConfig(axle="both", actuator_lag=lag, ct_range=(0.2, 8.0)))
    R = 9
    rng = np.random.default_rng(0)
    action = rng.uniform(-1.3, 1.3, (R, core.nl)).astype(np.float32)  # some outside [-1, 1]
    action[0] = core.a_passive
    c_app = core.ct_nom * rng.uniform(0.2, 8.0, (R, core.nl))
    a, c_end = np.empty((R, core.nl)), np.empty((R, core.nl))
    c_bars, dC = np.empty((R, core.nb)), np.empty((R, core.nb))
    C._damper.act(action, c_app, core.act_K, a, c_end, c_bars, dC, core.nl)
    a_ref = np.clip(action.astype(np.float64), -1.0, 1.0)
    c_cmd = core._a2ct(a_ref.copy())
    if lag:
        c_phys = (c_app - c_cmd) * core.lag_mean + c_cmd
        c_end_ref = (c_app - c_cmd) * core.lag_end + c_cmd
    else:
        c_phys = c_end_ref = c_cmd
    np.testing.assert_array_equal(a, a_ref)
    np.testing.assert_allclose(c_end, c_end_ref, rtol=RTOL)
    np.testing.assert_allclose(c_bars, np.repeat(c_phys, 2, axis=1), rtol=RTOL)
    np.testing.assert_allclose(dC, np.repeat(c_phys, 2, axis=1) - core.ct_min_bars, rtol=RTOL, atol=1e-9)
    np.testing.assert_array_equal(c_cmd[0], core.ct_nom)  # exact at the passive action


@pytest.mark.parametrize("obs_mode", ["sensors", "state"])
@pytest.mark.parametrize("axle", ["front", "both"])
def test_kernel_post_matches_numpy(axle, obs_mode):
    _kernel()
    core = C.RideCore(C.RideConfig(axle=axle, obs_mode=obs_mode, episode_s=1.0, preroll_s=0.2, roughness=4.0))
    R = 6
    st = core.new_state(R)
    core.reset_rows(st, np.arange(R), [np.random.default_rng(i) for i in range(R)], list(range(R)))
    rng = np.random.default_rng(1)
    for _ in range(15):  # episode sums over several steps
        act = rng.uniform(-1, 1, (R, core.nl)).astype(np.float32)
        out, si = core.advance(st, act)
        ref = copy.deepcopy(st)  # the numpy reference on a copy of the state before the sums
        out_ref = out.copy()
        obs_k, met = core.post(out, st, si)
        r_ref, terms = core.reward_and_metrics(out_ref.copy(), ref, si)
        m_ref = core.metrics(out_ref, ref, si)
        obs_ref = core.observe(out_ref, ref.c_app)
        np.testing.assert_allclose(met[:, MET["reward_comfort"]], terms["reward_comfort"], rtol=RTOL)
        np.testing.assert_allclose(met[:, MET["reward_comfort"]], r_ref, rtol=RTOL)
        for i, a in enumerate(SEAT_OUTPUTS):
            np.testing.assert_allclose(met[:, MET[f"rms_w_{a}"]], m_ref["rms"][:, i], rtol=RTOL)
            np.testing.assert_allclose(met[:, MET[f"rms_u_{a}"]], m_ref["rms"][:, 5 + i], rtol=RTOL)
        for k in ("a_v", "A8", "travel_rms", "mean_damper_power"):
            np.testing.assert_allclose(met[:, MET[k]], m_ref[k], rtol=RTOL, err_msg=k)
        np.testing.assert_allclose(st.acc_w, ref.acc_w, rtol=RTOL)
        np.testing.assert_allclose(st.acc_travel, ref.acc_travel, rtol=RTOL)
        # float32 observations: equal up to one float32 rounding of the same float64 value
        np.testing.assert_allclose(obs_k, obs_ref, rtol=2e-7, atol=1e-30)
    assert len(MET_COLUMNS) == met.shape[1]


def test_kernel_constants_packed_by_name():
    """act/post receive their constants by name: the kernel's layouts (ACT_LAYOUT / POST_LAYOUT,
    written once in _damper.c) name every value; packing checks names and lengths."""
    from torsioride_env.envs._kernel import pack_consts

    _kernel()
    core = C.RideCore(C.RideConfig(axle="front", actuator_lag=0.02))
    np.testing.assert_array_equal(core.act_K, np.concatenate(
        [core.a_passive, core.a_slope, core.ct_nom, core.ct_min, [core.lag_mean, core.lag_end]]))
    names = [it.split(":")[0] for it in C._damper.POST_LAYOUT.split()]
    assert names == ["inv_scale", "ct_min", "unit_slope", "w_comfort", "inv_nl", "a8_factor", "obs_clip"]
    assert core.post_K[-1] == C.OBS_CLIP and len(core.post_K) == len(core.inv_scale) + 2 * core.nl + 6
    sizes = {"nl": 2}
    with pytest.raises(ValueError, match="missing"):
        pack_consts("a:nl b:1", sizes, a=[1.0, 2.0])
    with pytest.raises(ValueError, match="expected 2"):
        pack_consts("a:nl b:1", sizes, a=[1.0], b=3.0)
    with pytest.raises(ValueError, match="not kernel constants"):
        pack_consts("a:nl b:1", sizes, a=[1.0, 2.0], b=3.0, c=1.0)
    np.testing.assert_array_equal(pack_consts("a:nl b:1", sizes, b=3.0, a=[1.0, 2.0]), [1.0, 2.0, 3.0])
