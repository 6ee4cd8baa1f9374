"""Physics tests of the ride model, the frequency-domain analysis and the time-domain simulator."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torsioride_env import simulate, spectral, terrain
from torsioride_env.model import COORDS, SUSPENSIONS, assemble
from torsioride_env.paper.vehicle import LOAD_CHANGED
from torsioride_env.params import PARAM_NAMES, load_params, param_entries

ROOT = Path(__file__).resolve().parents[1]
V5 = terrain.kmh_to_ms(5.0)
SPRUNG = [COORDS.index(c) for c in ("x_s", "y_s", "z_s", "phi_s", "theta_s")]


@pytest.fixture(scope="module", params=["unloaded", "loaded"])
def p(request):
    return load_params(request.param)


@pytest.mark.parametrize("s", SUSPENSIONS)
def test_matrices_symmetric_definite(p, s):
    m = assemble(p, s)
    for A in (m.M, m.C, m.K):
        assert np.allclose(A, A.T, rtol=0, atol=1e-9 * np.abs(A).max())
    assert np.linalg.eigvalsh(m.M).min() > 0
    assert np.linalg.eigvalsh(m.K).min() > 0  # tires hold every coordinate
    assert np.linalg.eigvalsh(m.C).min() > -1e-9 * np.abs(m.C).max()
    assert m.n == {"both": 23, "front": 14, "rear": 14, "none": 5}[s]


@pytest.mark.parametrize("s", SUSPENSIONS)
def test_static_equilibrium(p, s):
    m = assemble(p, s)
    loads = m.static_tire_loads
    assert np.all(loads > 0)
    assert loads.sum() == pytest.approx(p.total_mass * p.g, rel=1e-9)
    # left/right symmetric vehicle: equal left and right loads; moment balance about the CG
    assert loads[0] == pytest.approx(loads[1], rel=1e-9) and loads[2] == pytest.approx(loads[3], rel=1e-9)
    assert np.allclose(m.K @ m.static_deflection, m.gravity_force)


def test_zero_terrain_gives_zero_response(p):
    m = assemble(p, "both")
    rec = terrain.synthesize(spectral.terrain_spec(p), V5, 5.0, 0.002, p.wheelbase, np.random.default_rng(0))
    zero = type("R", (), {"t": rec.t, "z": np.zeros_like(rec.z), "zdot": np.zeros_like(rec.zdot)})
    r = simulate.simulate(m, zero)
    assert np.all(r.seat == 0) and np.all(r.weighted == 0)
    assert np.allclose(r.tire_force.sum(1), p.total_mass * p.g)


@pytest.mark.parametrize("s", SUSPENSIONS)
def test_symmetric_and_antisymmetric_inputs(s):
    p = load_params("unloaded")
    m = assemble(p, s)
    f = np.geomspace(0.1, 30, 200)
    X = np.einsum("ij,fjk->fik", m.T, spectral.displacement_frf(m, f))[:, SPRUNG]  # full sprung coords
    sym = X @ np.array([1, 1, 0, 0.0]) + X @ np.array([0, 0, 1, 1.0]) * 0.7
    anti = X @ np.array([1, -1, 0, 0.0]) + X @ np.array([0, 0, 1, -1.0]) * 0.7
    scale = np.abs(X).max()
    assert np.abs(sym[:, [1, 3]]).max() < 1e-10 * scale  # no lateral / roll from a symmetric input
    assert np.abs(anti[:, [0, 2, 4]]).max() < 1e-10 * scale  # no x / heave / pitch from antisymmetric
    assert np.abs(sym[:, 2]).max() > 1e-3 * scale and np.abs(anti[:, 3]).max() > 1e-3 * scale


def _energy(m, q, qd):
    return 0.5 * np.einsum("ni,ij,nj->n", qd, m.M, qd) + 0.5 * np.einsum("ni,ij,nj->n", q, m.K, q)


def test_dissipation_never_negative():
    """Free vibration from random states with random semi-active damping: the mechanical energy
    never increases, and every commanded damper torque does negative work on its bar (it opposes
    the bar's rotation over the step)."""
    p = load_params("unloaded")
    m = assemble(p, "both")
    d = simulate.DiscreteRide.build(m, 0.002, 0.1 * m.ct_bar, filters=False)
    rng = np.random.default_rng(3)
    n = m.n
    x = np.hstack([rng.normal(0, 0.01, (16, n)), rng.normal(0, 0.05, (16, n))])
    E = _energy(m, x[:, :n], x[:, n:])
    for k in range(300):
        dC = rng.uniform(0, 10 * m.ct_bar[0], (16, 8))
        x_old = x
        x, tau, _ = d.step(x, np.zeros((16, 8)), dC)
        work = tau * ((x - x_old) @ d.bar_rot.T)  # work of each commanded damper torque over the step
        assert np.all(work >= -1e-12)
        E2 = _energy(m, x[:, :n], x[:, n:])
        assert np.all(E2 <= E * (1 + 1e-9))
        E = E2
    # every passive element has non-negative damping
    assert all(e.c >= 0 for e in m.damper_elements)


@pytest.mark.parametrize("s,rigid", [("front", "r"), ("rear", "f")])
def test_stiff_springs_converge_to_constraint(s, rigid):
    p = load_params("unloaded")
    ref = spectral.ride_metrics(assemble(p, s), V5)
    errs = []
    for k in (1e9, 1e12):
        stiff = p.replace(**{f"Ky_{rigid}": k, f"Kz_{rigid}": k, f"Kt_{rigid}": k})
        r = spectral.ride_metrics(assemble(stiff, "both"), V5)
        errs.append(max(abs(r.weighted[a] / ref.weighted[a] - 1) for a in ref.weighted))
    assert errs[1] < 1e-4
    assert errs[1] < errs[0]


def test_frequency_grid_converged():
    p = load_params("unloaded")
    m = assemble(p, "both")
    a = spectral.ride_metrics(m, V5)
    f = np.geomspace(0.02, 300, 8000)
    b = spectral.metrics_from_psd(*spectral.seat_psd(m, V5, f))
    for k in a.weighted:
        assert a.weighted[k] == pytest.approx(b.weighted[k], rel=2e-3)
        assert a.unweighted[k] == pytest.approx(b.unweighted[k], rel=2e-3)


def _td_rms(m, rec, skip_s=10.0):
    r = simulate.simulate(m, rec)
    k0 = int(round(skip_s / (rec.t[1] - rec.t[0])))
    return np.mean(r.weighted[k0:] ** 2, 0), r


def test_time_domain_agrees_with_frequency_domain():
    """Three 1200 s records (dt = 2 ms): mean-square weighted seat accelerations per axis within
    3 % in rms of the exact frequency-domain values."""
    p = load_params("unloaded")
    m = assemble(p, "both")
    fd = spectral.ride_metrics(m, V5)
    ms = []
    for seed in (11, 12, 13):
        rec = terrain.synthesize(spectral.terrain_spec(p), V5, 1200.0, 0.002, p.wheelbase, np.random.default_rng(seed))
        w, r = _td_rms(m, rec)
        ms.append(w)
    td = np.sqrt(np.mean(ms, 0))
    ref = np.array([fd.weighted[a] for a in ("x", "y", "z", "roll", "pitch")])
    assert np.all(np.abs(td / ref - 1) < 0.03), td / ref


def test_time_step_convergence():
    p = load_params("unloaded")
    m = assemble(p, "rear")
    rec1 = terrain.synthesize(spectral.terrain_spec(p), V5, 300.0, 0.001, p.wheelbase, np.random.default_rng(5))
    sub = slice(None, None, 2)
    rec2 = type("R", (), {"t": rec1.t[sub], "z": rec1.z[sub], "zdot": rec1.zdot[sub]})
    a, _ = _td_rms(m, rec1)
    b, _ = _td_rms(m, rec2)
    assert np.all(np.abs(np.sqrt(b / a) - 1) < 0.01)


def test_lift_off_tire_force_never_tensile_and_converged():
    """Unsuspended vehicle at 10 km/h: tires leave the ground now and then; the contact force is
    never tensile, and the lift-off handling converges with the time step (1 ms vs 2 ms)."""
    p = load_params("unloaded")
    m = assemble(p, "none")
    rec = terrain.synthesize(spectral.terrain_spec(p), terrain.kmh_to_ms(10), 60.0, 0.001, p.wheelbase,
                             np.random.default_rng(2))
    r1 = simulate.simulate(m, rec)
    assert 0.01 < r1.lift_fraction < 0.5
    assert r1.tire_force.min() == 0.0 and np.all(np.isfinite(r1.seat))
    sub = slice(None, None, 2)
    r2 = simulate.simulate(m, type("R", (), {"t": rec.t[sub], "z": rec.z[sub], "zdot": rec.zdot[sub]}))
    w1 = np.sqrt(np.mean(r1.weighted[5000:] ** 2, 0))
    w2 = np.sqrt(np.mean(r2.weighted[2500:] ** 2, 0))
    assert np.all(np.abs(w2 / w1 - 1) < 0.01), w2 / w1
    # the linear model (always in contact) differs: lift-off matters on this terrain
    lin = spectral.ride_metrics(m, terrain.kmh_to_ms(10))
    assert abs(w1[2] / lin.weighted["z"] - 1) > 0.03


def test_parameter_files_complete_and_load_changes_only_load_values():
    u, l = param_entries("unloaded"), param_entries("loaded")
    assert set(u) == set(l) == set(PARAM_NAMES)
    for k in PARAM_NAMES:
        assert u[k].unit == l[k].unit and u[k].source
        if k not in LOAD_CHANGED:
            assert u[k].value == l[k].value, k
    pu, pl = load_params("unloaded"), load_params("loaded")
    assert pl.m_s > pu.m_s
    assert pl.cg_x < pu.cg_x  # the payload sits behind the rear axle: CG moves back


def test_bad_inputs():
    p = load_params("unloaded")
    with pytest.raises(ValueError, match="suspension"):
        assemble(p, "middle")
    with pytest.raises(ValueError, match="load"):
        load_params("half")
    with pytest.raises(ValueError):
        p.replace(m_s=-1.0)


def test_paper_json(tmp_path):
    out = tmp_path / "out.json"
    r = subprocess.run([sys.executable, str(ROOT / "evaluate.py"), "--paper", "--json", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    for load in ("unloaded", "loaded"):
        for s in ("front", "rear", "both", "none"):
            c = doc["table2"][load][s]
            assert set(c) == {"unweighted", "weighted", "a_v", "A8"}
            assert set(c["weighted"]) == {"x", "y", "z", "roll", "pitch"}
        for s in ("front", "rear", "both", "none"):
            for md in doc["modes"][load][s]:
                assert {"f_hz", "zeta", "dominant", "energy"} <= set(md)
                assert set(md["energy"]) == {"x", "y", "z", "roll", "pitch", "axle", "link"}
                assert sum(md["energy"].values()) == pytest.approx(1.0, abs=1e-9)
                assert md["dominant"] == max(md["energy"], key=md["energy"].get)
    assert set(doc["table1"]) == {"unweighted", "weighted", "a_v", "A8"}


@pytest.mark.parametrize("s", SUSPENSIONS)
def test_modal_frf_equals_direct_solve(s):
    # modal superposition of the state-space model (the calibration's fast path) = per-frequency solve
    m = assemble(load_params("loaded"), s)
    f = np.geomspace(0.1, 80.0, 60)
    H1, H2 = spectral.seat_frf(m, f), spectral.seat_frf_modal(m, f)
    assert np.max(np.abs(H1 - H2)) < 1e-8 * np.max(np.abs(H1))


def test_mode_energy_split_is_physical():
    # kinetic-energy fractions sum to 1; a rigid vehicle ("none") has no axle/link modes of its own
    for s in SUSPENSIONS:
        for md in spectral.modes(assemble(load_params("unloaded"), s), 12.0):
            assert sum(md.energy.values()) == pytest.approx(1.0)
            assert all(v >= 0 for v in md.energy.values())
    # the energy split is mass-weighted: doubling the sprung mass of a pure-heave vector changes nothing
    m = assemble(load_params("unloaded"), "none")
    v = np.zeros((m.n, 1))
    v[2] = 1.0
    e = spectral._energy_split(m, m.T @ v)
    total = m.params.m_s + m.params.m_uf + m.params.m_ur + 2 * m.params.m_lf + 2 * m.params.m_lr
    assert e[2, 0] == pytest.approx(m.params.m_s / total)
