"""The shipped parameter files against the paper.

Computed here from the parameter files with the full frequency grid (spectral.F_GRID) and the
reference frequency-domain path (one linear solve per frequency), independently of the
calibration's fast objective, which is tested against it separately.  Bounds exactly as the calibration
states them; docs/parameters.md names the exception cells and the parameters on a bound.
"""

from pathlib import Path

import numpy as np
import pytest

from torsioride_env import spectral
from torsioride_env.model import SEAT_OUTPUTS, assemble
from torsioride_env.paper import objective, vehicle
from torsioride_env.paper.tables import PAPER_LOAD_RATIO, PAPER_TABLE1, PAPER_TABLE2, table_dict
from torsioride_env.params import load_params, param_entries
from torsioride_env.terrain import kmh_to_ms

V = kmh_to_ms(5.0)
CASES = [(load, s) for load in ("unloaded", "loaded") for s in ("front", "rear", "both")]
DOCS = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"


@pytest.fixture(scope="module")
def results():
    out = {}
    for load in ("unloaded", "loaded"):
        p = load_params(load)
        for s in ("front", "rear", "both"):
            m = assemble(p, s)
            out[load, s] = (spectral.ride_metrics(m, V), spectral.modes(m, 5.0))
    return out


def _dev(a, b):
    return a / b - 1.0


def test_table2_A8_av_and_mean_A8(results):
    for load in ("unloaded", "loaded"):
        devs = []
        for s in ("front", "rear", "both"):
            met, _ = results[load, s]
            ref = PAPER_TABLE2[load][s]
            devs.append(_dev(met.A8, ref["A8"]))
            assert abs(devs[-1]) <= 0.12, (load, s, met.A8, ref["A8"])
            assert abs(_dev(met.a_v, ref["a_v"])) <= 0.12, (load, s, met.a_v, ref["a_v"])
        assert abs(np.mean(devs)) <= 0.07, (load, devs)


def test_A8_ordering_both_front_rear(results):
    for load in ("unloaded", "loaded"):
        a = {s: results[load, s][0].A8 for s in ("front", "rear", "both")}
        assert a["both"] < a["front"] < a["rear"], (load, a)


def test_table2_cells_at_most_4_named_exceptions_and_median(results):
    over, wdev = [], []
    for load, s in CASES:
        met, _ = results[load, s]
        ref = table_dict(PAPER_TABLE2[load][s])
        for kind, strict, loose in (("weighted", 0.15, 0.35), ("unweighted", 0.25, 0.45)):
            for ax in SEAT_OUTPUTS:
                d = _dev(getattr(met, kind)[ax], ref[kind][ax])
                if kind == "weighted":
                    wdev.append(abs(d))
                if abs(d) > strict:
                    assert abs(d) <= loose, (load, s, kind, ax, d)
                    over.append(f"{load} {s} {kind} {ax}")
    assert len(over) <= 4, over
    text = DOCS.read_text()
    for cell in over:  # every exception is named in docs/parameters.md with the paper's own ratios
        assert f"**{cell}**" in text, cell
    assert np.median(wdev) <= 0.07, np.median(wdev)


def test_load_effect_ratio(results):
    for s in ("front", "rear", "both"):
        r = results["loaded", s][0].A8 / results["unloaded", s][0].A8
        assert abs(_dev(r, PAPER_LOAD_RATIO[s])) <= 0.05, (s, r, PAPER_LOAD_RATIO[s])


def test_table1_model_column(results):
    met, _ = results["loaded", "rear"]
    ref = table_dict(PAPER_TABLE1["model"])
    assert abs(_dev(met.A8, ref["A8"])) <= 0.07 and abs(_dev(met.a_v, ref["a_v"])) <= 0.07
    for ax in SEAT_OUTPUTS:
        assert abs(_dev(met.weighted[ax], ref["weighted"][ax])) <= 0.20, ax
        assert abs(_dev(met.unweighted[ax], ref["unweighted"][ax])) <= 0.30, ax


def test_modes(results):
    target = {"front": (2.1, 0.45), "rear": (2.1, 0.45), "both": (1.8, 0.25)}
    for load, s in CASES:
        _, modes = results[load, s]
        mz = max(modes, key=lambda m: m.energy["z"])  # the bounce mode
        f0, tol = target[s]
        assert mz.dominant == "z" and abs(mz.f_hz - f0) <= tol, (load, s, mz)
        window = [m for m in modes if 0.8 <= m.f_hz <= 1.1]
        assert any(m.energy["roll"] >= 0.10 for m in window), (load, s, window)
        assert any(m.energy["pitch"] >= 0.05 for m in window), (load, s, window)


def test_plausibility_bounds_and_parameters_on_a_bound():
    pu, pl = load_params("unloaded"), load_params("loaded")
    free = vehicle.recover_free(pu, pl)
    assert 8000 <= pu.m_s <= 11500
    assert 0.8 <= np.sqrt(pu.I_x / pu.m_s) <= 1.2
    for j in ("f", "r"):
        assert 1.15 <= pu.T_(j) <= 1.4
    assert 1.05 <= pu.cg_z <= 1.6
    assert 1.5 <= pu.seat_z <= 2.4
    assert 1.5 <= pu.terrain_beta <= 3.5
    assert pl.m_s - pu.m_s >= 1500.0  # payload carried by the sprung mass
    assert pu.terrain_contact_length == 0.0  # point-contact tires
    at = objective.at_bound(vehicle.to_unit(free))
    text = DOCS.read_text()
    for n in at:  # every parameter on a bound is named in docs/parameters.md with its reason
        assert f"- `{n}`: " in text and "no physical reason recorded" not in text, n


def test_at_most_3_parameters_on_a_bound():
    # bound 5: at most 3 identified parameters within 1 % of their search range of a bound
    free = vehicle.recover_free(load_params("unloaded"), load_params("loaded"))
    at = objective.at_bound(vehicle.to_unit(free))
    assert len(at) <= 3, at


def test_fixed_front_bar_damping_is_not_identifiable():
    # Cz_f is an estimate because the data cannot identify it (docs/parameters.md): anywhere in the
    # old search range 1-30 kN s/m it changes no calibration target and the least-squares term < 0.1 %
    assert "Cz_f" not in vehicle.NAMES and "not identifiable" in param_entries("unloaded")["Cz_f"].source
    free = vehicle.recover_free(load_params("unloaded"), load_params("loaded"))
    base = vehicle.params_pair(free)
    ok0 = [c.ok for c in objective.checks(objective.evaluate(*base))]
    l0 = objective.lsq(objective.evaluate(*base))
    for cz in (1.0e3, 3.0e4):
        pu, pl = (p.replace(Cz_f=cz) for p in base)
        res = objective.evaluate(pu, pl)
        assert [c.ok for c in objective.checks(res)] == ok0, cz
        assert abs(objective.lsq(res) / l0 - 1.0) < 1e-3, cz


def test_front_and_rear_untied():
    p = load_params("unloaded")
    untied = [b for b in ("KTz", "KTy", "KTx", "Kt", "Ct", "Ky", "Kz") if p.get(b, "f") != p.get(b, "r")]
    assert len(untied) >= 5, untied


def test_fast_objective_matches_reference(results):
    # the calibration's 320-point modal evaluation agrees with the full-grid reference
    res = objective.evaluate(load_params("unloaded"), load_params("loaded"))
    for key, (met, modes) in results.items():
        r = res[key]
        assert r.A8 == pytest.approx(met.A8, rel=5e-3), key
        for ax in SEAT_OUTPUTS:
            assert r.w[ax] == pytest.approx(met.weighted[ax], rel=5e-3), (key, ax)
            assert r.u[ax] == pytest.approx(met.unweighted[ax], rel=5e-3), (key, ax)
        assert [m.f_hz for m in r.modes] == pytest.approx([m.f_hz for m in modes], rel=1e-9)
