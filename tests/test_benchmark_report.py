"""The README benchmark table / figure tool (agents/benchmark_report.py) on a synthetic evaluate.py JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents import benchmark_report as R
from agents.benchmark import controller_results


def _episode(seed, a8):
    ax = {a: 0.1 for a in ("x", "y", "z", "roll", "pitch")}
    return {"seed": seed, "A8": a8, "a_v": a8 * np.sqrt(2), "weighted": ax, "unweighted": ax, "steps": 10,
            "terminated": False, "damper_power_rms": 1.0, "damper_power_mean": 1.0, "travel_rms": 0.01,
            "travel_max": 0.02}


def _synthetic_json(tmp_path, with_bound=True):
    rng = np.random.default_rng(0)
    seeds = list(range(10000, 10016))
    p = 1.0 * np.exp(rng.normal(0, 0.08, 16))
    per = {"passive": p, "good": p * 0.9 * np.exp(rng.normal(0, 0.003, 16)),  # -10 % everywhere
           "noisy": np.roll(p, 1),  # the same A(8) values on other terrains: no change (rms), wide CI: a tie
           "bad": p * 1.05}
    if with_bound:
        per["bound"] = p * 0.7
    run = {"episodes": {n: [_episode(s, float(v)) for s, v in zip(seeds, a)] for n, a in per.items()},
           "described": {n: {"name": n} for n in per}, "obs_modes": {n: "state" for n in per}}
    d = {"controllers": controller_results(run), "config": {"axle": "both", "load": "unloaded", "speed_kmh": 5.0,
                                                            "seeds": seeds, "terrain_seeds": seeds}}
    f = tmp_path / f"synthetic_{with_bound}.json"
    f.write_text(json.dumps(d))
    return f, per


def test_table_verdicts_gap_and_figure(tmp_path):
    f, per = _synthetic_json(tmp_path)
    d = R.load(f)
    rows = {r["name"]: r for r in R.rows(d, versus="noisy")}
    assert rows["good"]["verdict"] == "beats" and rows["bad"]["verdict"] == "worse"
    assert rows["noisy"]["verdict"] == "tie"
    assert rows["good"]["change"]["mean"] == pytest.approx(-10.0, abs=0.3)
    want_gap = (np.sqrt(np.mean(per["passive"] ** 2)) - np.sqrt(np.mean(per["good"] ** 2))) / (
        np.sqrt(np.mean(per["passive"] ** 2)) - np.sqrt(np.mean(per["bound"] ** 2)))
    assert rows["good"]["gap"]["mean"] == pytest.approx(want_gap, rel=1e-12) and rows["bound"]["gap"]["mean"] == 1.0
    assert rows["good"]["versus"]["verdict"] == "beats"
    for n, r in d["controllers"].items():  # the intervals belong to the printed numbers (rms over terrains)
        assert r["change_vs_passive"]["mean"] == pytest.approx(r["A8_change_pct"], abs=1e-9)
        assert r["A8"] == pytest.approx(np.sqrt(np.mean(np.square(per[n]))), rel=1e-12)
        assert r["A8_ci"][0] <= r["A8"] <= r["A8_ci"][1] and r["per_terrain"] == pytest.approx(list(per[n]))
    md = R.markdown([d], versus="noisy")
    line = next(ln for ln in md.splitlines() if ln.startswith("| `good`"))
    assert "beats" in line and "state (oracle)" in line and "[" in line
    assert "| `noisy` |" in md and " tie " in next(ln for ln in md.splitlines() if ln.startswith("| `noisy`"))
    png = tmp_path / "fig" / "b.png"
    assert R.main([str(f), "--markdown", "--out", str(tmp_path / "t.md"), "--figure", str(png)]) == 0
    assert png.stat().st_size > 5000 and (tmp_path / "t.md").read_text() == R.markdown([d])


def test_without_bound_gap_is_na_and_bad_input(tmp_path, capsys):
    f, _ = _synthetic_json(tmp_path, with_bound=False)
    d = R.load(f)
    assert d["controllers"]["good"]["gap_closed"] is None and "not evaluated" in d["controllers"]["good"]["gap_closed_reason"]
    assert "| n/a |" in R.markdown([d])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"controllers": {"x": {}}}))
    assert R.main([str(bad)]) == 2
    assert "not an evaluate.py" in capsys.readouterr().err
