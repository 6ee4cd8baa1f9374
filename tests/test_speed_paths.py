"""The fast paths of the step against the general ones they stand for, bit for bit: the sensors
track's whole-batch corruption (compiled ``sense`` and its numpy forms) against the per-row
form, its noise stream against the Generator's own draws, the compiled ``post`` bookkeeping
(peak travel, stop hits) against numpy, the compiled step against the general fused step, and the
step's info as arrays of its own (not views of work arrays a later step overwrites)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from torsioride_env.envs import TorsioRideEnv, TorsioRideVectorEnv
from torsioride_env.envs import core as C
from torsioride_env.envs import sensing
from torsioride_env.envs.sensing import NOISE_BLOCK, SensorLine


def _need_kernel():
    if not C.HAVE_KERNEL:
        pytest.skip("the compiled damper kernel is not built")


def _line(rows, delay, kernel, noise=0.3, bias=0.2, nm=7):
    scale = np.linspace(0.5, 2.0, nm)
    return SensorLine(rows, scale, np.full(nm, noise), np.full(nm, bias), delay, 10.0, kernel=kernel)


def _clean(rng, rows, nm=7, n_obs=9):
    o = (rng.standard_normal((rows, n_obs)) * 4.0).astype(np.float32)
    o[0, 1] = 40.0  # (beyond the clip)
    return o


@pytest.mark.parametrize("delay", (0, 1, 3))
@pytest.mark.parametrize("rows", (1, 5))
def test_sensor_fast_paths_match_the_per_row_path(delay, rows):
    """Whole-batch corruption (compiled, numpy single-row, numpy batch) against the per-row form
    over more than two noise blocks, with a masked reset of some rows on the way."""
    kinds = [False] + ([True] if sensing._damper is not None else [])
    lines = {k: _line(rows, delay, k) for k in kinds}
    ref = _line(rows, delay, False)
    gens = {k: [np.random.default_rng(100 + r) for r in range(rows)] for k in list(lines) + ["ref"]}
    data = np.random.default_rng(1)
    o0 = _clean(data, rows)
    outs = {}
    for k, ln in list(lines.items()) + [("ref", ref)]:
        o = o0.copy()
        ln.reset(range(rows), gens[k], o)
        outs[k] = [o]
    for t in range(2 * NOISE_BLOCK + 9):
        o_t = _clean(data, rows)
        re = t == 70 and rows > 1  # rows 1 and 3 start a new episode (their generators continue)
        for k, ln in list(lines.items()) + [("ref", ref)]:
            o = o_t.copy()
            if re:
                sub = o[[1, 3]]
                ln.reset([1, 3], [gens[k][1], gens[k][3]], sub)
                keep = np.array([0, 2, 4])
                s2 = o[keep]
                (ln._corrupt(keep, s2) if k == "ref" else ln.step(keep, s2))
                o[[1, 3]], o[keep] = sub, s2
            elif k == "ref":
                ln._corrupt(np.arange(rows), o)  # the general per-row form
            else:
                ln.step(None, o)
            outs[k].append(o)
    for k in lines:
        np.testing.assert_array_equal(np.array(outs[k]), np.array(outs["ref"]), err_msg=f"kernel={k}")
    assert np.abs(np.array(outs["ref"])[:, :, :7]).max() == np.float32(10.0)  # the clip acted


def test_noise_is_the_generators_stream_in_blocks():
    """With no bias and no delay the observed noise is float32 of the vehicle Generator's
    standard normals, NOISE_BLOCK control steps per draw of (NOISE_BLOCK, nm), the first drawn at
    the reset observation (after the terrain)."""
    kw = dict(axle="front", episode_s=3.0, preroll_s=0.2, sensor_bias=0.0, sensor_delay=0)
    clean = TorsioRideEnv(sensor_noise=0.0, **kw)
    noisy = TorsioRideEnv(**kw)
    a = clean.passive_action()
    o_c, o_n = [clean.reset(seed=9)[0]], [noisy.reset(seed=9)[0]]
    g = copy.deepcopy(noisy.np_random)  # the Generator after the reset's draws: terrain, bias, block 0
    for _ in range(2 * NOISE_BLOCK + 5):
        o_c.append(clean.step(a)[0])
        o_n.append(noisy.step(a)[0])
    sl = noisy._sensors
    nm = sl.nm
    # replay: a fresh copy of the seeded Generator, the terrain draws of the reset, then the blocks
    g0 = np.random.default_rng(9)
    TorsioRideEnv(sensor_noise=0.0, **kw).core.reset_rows(C.RideCore.new_state(clean.core, 1), np.array([0]),
                                                          [g0], [9])
    blocks = [g0.standard_normal((NOISE_BLOCK, nm)) for _ in range(3)]
    assert np.array_equal(blocks[1], g.standard_normal((NOISE_BLOCK, nm)))  # (no other draw in between)
    z = np.concatenate(blocks)[:len(o_n)]
    expect = np.clip(np.array(o_c)[:, :nm] + z.astype(np.float32) * sl.noise, -sl.clip, sl.clip)
    np.testing.assert_array_equal(np.array(o_n)[:, :nm], expect)


def test_sense_refuses_a_used_up_noise_block():
    _need_kernel()
    ln = _line(2, 1, True)
    o = np.zeros((2, 9), np.float32)
    ln.reset([0, 1], [np.random.default_rng(0), np.random.default_rng(1)], o)
    ln.pos[1] = NOISE_BLOCK
    before = ln.line.copy()
    with pytest.raises(ValueError, match="refill"):
        C._damper.sense(o, ln.nm, ln.line, ln.head, ln.delay, ln.bias, ln.buf, ln.pos, ln.noise, 10.0)
    assert np.array_equal(ln.line, before)  # (nothing written)


def test_post_peak_and_stop_hits_match_numpy():
    """The compiled post's peak travel and stop-hit columns against the numpy bookkeeping, on a
    batch whose bars reach their stops."""
    _need_kernel()
    from torsioride_env.envs._common import MET

    v = TorsioRideVectorEnv(num_envs=3, stop_clearance=0.002, roughness=3.0, preroll_s=0.2, kernel=True)
    v.reset(seed=4)
    core, st = v.core, v._st
    i0 = core.i_rotc[0]
    a = np.tile(core.a_passive, (3, 1))
    peak = st.trav_peak.copy()
    for _ in range(60):
        out, si = core.advance(st, a, check=False, peak=False)
        peak = np.maximum(peak, np.abs(out[:, i0:i0 + core.nl]).max(axis=1))
        _, met = core.post(out, st, si)
        np.testing.assert_array_equal(met[:, MET["travel_peak"]], peak)
        np.testing.assert_array_equal(st.trav_peak, peak)
        np.testing.assert_array_equal(met[:, MET["stop_hits"]], st.stop_hits.sum(axis=1))
    assert st.stop_hits.sum() > 0


@pytest.mark.parametrize("N", (1, 70))
def test_kernel_step_matches_the_general_fused_step(N):
    """RideCore._physics_kernel (the compiled step in one method) against _physics (the general
    fused step with the kernel branch), bit for bit, with end stops engaged and tire lift-off."""
    _need_kernel()
    v = TorsioRideVectorEnv(num_envs=N, stop_clearance=0.002, roughness=3.0, preroll_s=0.2, kernel=True)
    v.reset(seed=2)
    core = v.core
    acts = np.random.default_rng(0).uniform(-1, 1, (40, N, core.nl)).astype(np.float32)
    if N == 1:
        acts = np.concatenate([acts, acts], axis=1)
    st_a = v._st
    st_b = copy.deepcopy(st_a)
    general = core._physics_kernel
    lifted = 0
    try:
        for act in acts:
            out_a, si_a = core.advance(st_a, act)
            core._physics_kernel = lambda wk, nxt, st: core._physics(wk["Z"][1 - nxt], wk["dC"], wk["c_bars"],
                                                                        wk, nxt, st)
            out_b, si_b = core.advance(st_b, act)
            del core._physics_kernel
            for x, y in ((out_a, out_b), (st_a.x, st_b.x), (si_a["power"], si_b["power"]),
                         (si_a["lift"], si_b["lift"]), (st_a.stop_hits, st_b.stop_hits)):
                np.testing.assert_array_equal(x, y)
            lifted += int(si_a["lift"].sum())
    finally:
        core.__dict__.pop("_physics_kernel", None)
    assert core._physics_kernel == general
    assert st_a.stop_hits.sum() > 0 and (lifted > 0 or N == 1)


@pytest.mark.parametrize("kernel", (True, False))
def test_info_is_not_overwritten_by_later_steps(kernel):
    if kernel:
        _need_kernel()
    e = TorsioRideEnv(preroll_s=0.2, kernel=kernel)
    v = TorsioRideVectorEnv(num_envs=3, preroll_s=0.2, kernel=kernel)
    e.reset(seed=0)
    v.reset(seed=0)
    a = e.passive_action()
    info = e.step(a)[4]
    vinfo = v.step(np.tile(a, (3, 1)))[4]
    keep = copy.deepcopy(info), copy.deepcopy(vinfo)
    for _ in range(3):
        e.step(a)
        v.step(np.tile(a, (3, 1)))
    for now, then in zip((info, vinfo), keep):
        for k, x in then.items():
            if isinstance(x, dict):
                for s, y in x.items():
                    np.testing.assert_array_equal(now[k][s], y, err_msg=f"{k}[{s}]")
            else:
                np.testing.assert_array_equal(now[k], x, err_msg=k)
