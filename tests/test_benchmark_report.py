"""The benchmark report (agents/benchmark/report.py): verdicts, intervals, the merge of result files
by set-up and controller, and README.md's table and docs/benchmark.md equal to what the committed
result files give."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.benchmark import report as R
from agents.benchmark.suites import controller_results

ROOT = Path(__file__).resolve().parents[1]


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


def _synthetic_agg(tmp_path, per, runs):
    seeds = list(range(10000, 10016))
    groups = {n: {"runs": [f"runs/{n}_s{k}" for k in range(len(a))], "per_terrain": np.asarray(a).tolist()}
              for n, a in runs.items()}
    groups["passive"] = {"runs": ["passive"], "per_terrain": [list(per["passive"])]}
    agg = {"groups": groups, "aggregate": {}, "config": {"axle": "both", "env_kwargs": {"axle": "both",
                                                                                       "load": "unloaded"},
                                                          "terrain_seeds": seeds}}
    f = tmp_path / "agg.json"
    f.write_text(json.dumps(agg))
    return f


def test_agent_rows_over_seeds_and_terrains(tmp_path):
    """Groups of training seeds as rows: A(8) the mean over seeds of each seed's rms over the
    terrains, two-level intervals (wider with spread over seeds), gap closed and the paired change
    against a law; a group equal to the law on every terrain ties with it exactly."""
    f, per = _synthetic_json(tmp_path)
    rng = np.random.default_rng(1)
    runs = {"sac": per["good"][None] * np.exp(rng.normal(0, 0.01, (5, 1))),  # -10 %, seeds +-1 %
            "spread": per["good"][None] * np.exp(rng.normal(0, 0.3, (5, 1))),  # seeds far apart
            "same": np.tile(per["good"], (5, 1))}
    d = R.load(f)
    R.attach_agents([d], [R._load_agg(_synthetic_agg(tmp_path, per, runs))], versus="good")
    rows = {r["name"]: r for r in d["agent_rows"]}
    assert set(rows) == {"sac (5 seeds)", "spread (5 seeds)", "same (5 seeds)"}
    sac = rows["sac (5 seeds)"]
    want = np.mean(np.sqrt(np.mean(runs["sac"] ** 2, axis=1)))
    assert sac["A8"] == pytest.approx(want, rel=1e-12) and sac["A8_ci"][0] <= sac["A8"] <= sac["A8_ci"][1]
    assert sac["verdict"] == "beats" and sac["change"]["mean"] == pytest.approx(100 * (want / np.sqrt(np.mean(
        per["passive"] ** 2)) - 1), rel=1e-12)
    pb = [np.sqrt(np.mean(per[k] ** 2)) for k in ("passive", "bound")]
    assert sac["gap"]["mean"] == pytest.approx((pb[0] - want) / (pb[0] - pb[1]), rel=1e-12)
    w = lambda r: r["change"]["ci"][1] - r["change"]["ci"][0]  # noqa: E731
    assert w(rows["spread (5 seeds)"]) > 5 * w(sac)
    same = rows["same (5 seeds)"]["versus"]
    assert same["mean"] == pytest.approx(0.0, abs=1e-12) and same["ci"] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert same["verdict"] == "tie"
    md = R.markdown([d], versus="good")
    assert "| `sac (5 seeds)` | sensors |" in md and "training seeds" in md
    bad = {"x": np.ones((2, 8))}
    with pytest.raises(ValueError, match="terrains"):
        R.attach_agents([R.load(f)], [R._load_agg(_synthetic_agg(tmp_path, per, bad))])
    assert R.main([str(f), "--agents", str(tmp_path / "missing.json")]) == 2


def _file(path, per: dict, seeds=tuple(range(10000, 10016)), axle="both"):
    run = {"episodes": {n: [_episode(s, float(v)) for s, v in zip(seeds, a)] for n, a in per.items()},
           "described": {n: {"name": n} for n in per}, "obs_modes": {n: "sensors" for n in per}}
    d = {"controllers": controller_results(run),
         "config": {"axle": axle, "load": "unloaded", "speed_kmh": 5.0, "obs": "sensors", "seeds": list(seeds),
                    "terrain_seeds": list(seeds)},
         "meta": {"command": f"python evaluate.py --axle {axle}", "commit": "0123456789abcdef", "date": "2026-12-22",
                  "hardware": "2-core AMD EPYC", "wall_s": 12.0}}
    path.write_text(json.dumps(d))
    return path


def test_files_of_a_setup_merge_by_controller_name(tmp_path):
    """A second file of the same set-up (its own passive, the bound and a new controller) joins the
    first: the gap closed of the first file's controllers is computed against the second's bound,
    the README table gains the new row, and a file whose passive differs is refused."""
    rng = np.random.default_rng(3)
    p = np.exp(rng.normal(0, 0.08, 16))
    good, bound, nmpc = p * 0.9, p * 0.6, p * 0.85
    _file(tmp_path / "both_sensors.json", {"passive": p, "good": good})
    _file(tmp_path / "both_frontier.json", {"passive": p, "bound": bound, "nmpc": nmpc})
    _file(tmp_path / "front_sensors.json", {"passive": p * 1.2, "good": p * 1.1}, axle="front")
    setups = R.collect(sorted(tmp_path.glob("*.json")))
    assert [s["key"][0] for s in setups] == ["both", "front"]
    assert set(setups[0]["records"]) == {"passive", "good", "bound", "nmpc"} and len(setups[0]["files"]) == 2
    rows = {r["name"]: r for r in R.setup_rows(setups[0])}
    rms = lambda x: np.sqrt(np.mean(np.square(x)))  # noqa: E731
    want = (rms(p) - rms(good)) / (rms(p) - rms(bound))
    assert rows["good"]["gap"]["mean"] == pytest.approx(want, rel=1e-12)
    assert [r["name"] for r in R.setup_rows(setups[0])] == ["passive", "nmpc", "good", "bound"]
    assert list(rows)[-1] == "bound" and rows["good"]["change"]["mean"] == pytest.approx(-10.0, abs=1e-9)
    table = R.readme_table(setups)
    bound_line = next(ln for ln in table.splitlines() if ln.startswith("| `bound`"))
    assert "-40.0" in bound_line.split("|")[2] and "not evaluated" in bound_line.split("|")[3]
    assert any(ln.startswith("| `nmpc`") for ln in table.splitlines())
    page = R.benchmark_page(setups)
    assert "both_frontier.json" in page and "2-core AMD EPYC" in page and "`0123456789ab`" in page
    assert "compute ms" not in page  # no file records compute_ms
    d = json.loads((tmp_path / "both_frontier.json").read_text())
    d["controllers"]["nmpc"]["compute_ms"] = {"mean": 1.234, "p99": 5.678, "calls": 10}
    (tmp_path / "both_frontier.json").write_text(json.dumps(d))
    page = R.benchmark_page(R.collect(sorted(tmp_path.glob("*.json"))))
    assert "compute ms per step" in page and "| 1.23 (p99 5.68) |" in page
    _file(tmp_path / "both_zz.json", {"passive": p * 1.01})
    with pytest.raises(ValueError, match="differs"):
        R.collect(sorted(tmp_path.glob("*.json")))


def test_pages_written_then_checked(tmp_path, monkeypatch):
    """write_pages replaces only the marked block of the README and reports stale files with check."""
    res = tmp_path / "results"
    res.mkdir()
    _file(res / "both_sensors.json", {"passive": np.linspace(1, 1.3, 16), "lqg": np.linspace(0.8, 1.0, 16)})
    readme, page = tmp_path / "README.md", tmp_path / "docs" / "benchmark.md"
    readme.write_text(f"# title\n{R.FIG_BEGIN}\nold figure\n{R.FIG_END}\n\n{R.BEGIN}\nold\n{R.END}\n\nrest\n")
    assert R.write_pages(res, readme, page, None, check=True) == [str(readme), str(page)]
    R.write_pages(res, readme, page, None)
    assert R.write_pages(res, readme, page, None, check=True) == []
    text = readme.read_text()
    assert text.startswith("# title\n") and text.endswith("rest\n") and "| `lqg` |" in text and "old" not in text
    assert "docs/figures/benchmark.png" in text and "2-core AMD EPYC" in text
    readme.write_text("no markers\n")
    with pytest.raises(ValueError, match="markers"):
        R.write_pages(res, readme, page, None)


def test_readme_table_and_benchmark_page_are_generated_from_results():
    """README.md's benchmark table and docs/benchmark.md are exactly what `python -m
    agents.benchmark.report` writes from the committed result files in results/, each of which
    records its command, commit, date and hardware."""
    setups, table, page = R.generate(ROOT / "results")
    readme = (ROOT / "README.md").read_text()
    assert R.readme_with(readme, setups, table) == readme, "README.md differs: run python -m agents.benchmark.report"
    assert (ROOT / "docs" / "benchmark.md").read_text() == page, "docs/benchmark.md differs: run python -m agents.benchmark.report"
    assert {s["key"][0] for s in setups} >= {"both", "front", "rear"}
    for s in setups:
        for f in s["files"]:
            assert all(f["meta"].get(k) for k in ("command", "commit", "date", "hardware")), f["path"]


def test_second_table_of_road_holding_roll_travel_energy(tmp_path):
    f, _ = _synthetic_json(tmp_path)
    d = R.load(f)
    assert R.objectives_markdown([d]) == ""  # files without the objectives: the tables as before
    obj = {"road_holding": {"dlc_rms": 0.15, "dlc_peak": 0.6, "lift_off_share": 0.0},
           "roll": {"angle_rms_rad": 0.007, "angle_peak_rad": 0.02, "ltr_rms": 0.09, "ltr_peak": 0.39},
           "energy": {"damper_power_mean_W": 980.0, "damper_energy_J": 29400.0}}
    d["controllers"]["good"].update(obj)
    d["controllers"]["good"]["travel"] = {"rms_rad": 0.018, "peak_rad": 0.08, "stop_hits": 0}
    md = R.markdown([d])
    assert "road holding, roll, travel, energy" in md
    line = next(ln for ln in md.splitlines() if ln.startswith("| `good` | 0.15 |"))
    assert "| 0.39 |" in line and "| 0.018 |" in line and "| 29400 |" in line
    assert "| `bad` | 0.15" not in md  # only the controllers that carry the objectives
