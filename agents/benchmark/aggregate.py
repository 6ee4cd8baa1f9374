"""Aggregate over training seeds: ``evaluate.py --runs [NAME=]GLOB ... --aggregate``.

    evaluate.py --axle both --runs 'sac=runs/sac_both_unloaded_s*' --runs 'td3=runs/td3_s*' \\
        --controller clipped_lqr --aggregate --baseline clipped_lqr --json agg.json

Each ``--runs`` is one group (an algorithm, a configuration) of training seeds: the run folders
(agents/learning/experiment.py: config.json + best_model.zip or model.zip) the glob matches, or JSON files
that ``evaluate.py --policy RUN --json FILE`` wrote (their ``policy`` per-terrain A(8) is used, so
seeds may be evaluated separately and aggregated later; their terrain seeds must be these).  The
group's name is NAME, else the glob's folder name up to its first wildcard, without a trailing
``_s`` / ``_``.  Built-in controllers (``--controller``; ``passive`` always) run once each
(deterministic: one "run").

Every run is evaluated on the same terrains (``--episodes``, ``--seed``), its residual base law
designed on its own training set-up (agents/evaluation/design.py).  Statistics (rliable, via
:func:`agents.evaluation.stats.aggregate_runs`), on the score ``1 - A8 / A8_passive`` per run and terrain
(higher is better; ``-100 x`` score is the change of A(8) against passive in %):

* ``iqm``: interquartile mean of the scores over runs x terrains, stratified bootstrap 95 % CI
  (runs resampled within each terrain, terrains fixed: rliable's convention of tasks);
* ``mean``: the mean score, same interval;
* per group ``change_vs_passive_pct``: ``-100 x`` the mean score with a two-level bootstrap
  interval (terrains and runs both resampled, :func:`agents.evaluation.stats.runs_terrains_mean`), and with a
  baseline ``change_vs_baseline_pct``: the paired difference of those (same terrain draws; the
  "beats" criterion: an interval excluding 0);
* ``probability_of_improvement`` over ``--baseline NAME`` (a group or a built-in controller):
  P(score > baseline's score) on a random terrain, with its interval; above 0.5 with the interval
  excluding 0.5 is "better", else a tie.

JSON: ``{"aggregate": {"iqm", "mean", "probability_of_improvement"}, "groups": {name: {"runs":
[paths], "per_terrain": [[A8 per terrain] per run], "A8": [rms A(8) per run], "change_vs_passive_pct":
{mean, ci}, "change_vs_baseline_pct": {mean, ci, baseline}}}, "config": {...}}``.
"""

from __future__ import annotations

import glob as globmod
import re
import time
from pathlib import Path

import numpy as np

from agents.benchmark.suites import STATS_SEED, run_controllers
from agents.evaluation import stats
from agents.evaluation.outputs import write_json
from agents.learning.policies import load_policy
from agents.runs.files import read_json
from agents.runs.provenance import result_meta


def group_name(spec: str) -> tuple[str, str]:
    """(name, glob) of a ``--runs [NAME=]GLOB`` value."""
    name, sep, pattern = spec.partition("=")
    if sep and name and not any(ch in name for ch in "*?[/"):
        return name, pattern
    pattern = spec
    head = Path(pattern.split("*")[0].split("?")[0].split("[")[0]).name or Path(pattern).parent.name
    return (re.sub(r"(_s|_)$", "", head) or pattern), pattern


def expand_runs(specs: list[str]) -> dict[str, list[Path]]:
    """``{group name: [run folders or JSON files]}``; ValueError if a glob matches nothing usable."""
    groups: dict[str, list[Path]] = {}
    for spec in specs:
        name, pattern = group_name(spec)
        if name in groups:
            raise ValueError(f"two --runs groups are named {name!r}; name them: --runs NAME=GLOB")
        paths = [Path(p) for p in sorted(globmod.glob(pattern))]
        paths = [p for p in paths if (p.is_dir() and (p / "config.json").is_file()) or
                 (p.is_file() and p.suffix == ".json")]
        if not paths:
            raise ValueError(f"--runs {spec!r} matches no run folder (with config.json) or evaluate.py JSON file")
        groups[name] = paths
    return groups


def _from_json(path: Path, seeds: list[int]) -> list[float]:

    d = read_json(path, "evaluation JSON")
    try:
        rec = d["controllers"][d["config"].get("policy_label") or "policy"]
        got = rec.get("seeds") or d["config"]["seeds"]
        vals = rec.get("per_terrain") or rec["A8_per_episode"]
    except (KeyError, TypeError):
        raise ValueError(f"{path}: not an evaluate.py --policy JSON (no controllers.policy per-terrain A(8))") from None
    if list(got) != list(seeds):
        raise ValueError(f"{path}: evaluated on terrain seeds {got[0]}..{got[-1]} ({len(got)}), expected "
                         f"{seeds[0]}..{seeds[-1]} ({len(seeds)}): use the same --episodes / --seed")
    return [float(v) for v in vals]


def evaluate_groups(groups: dict, names, base: dict, seeds: list[int], design, trust_pickle=False, log=None):
    """``(per_terrain, paths)``: {name: (runs, terrains) A(8) array} for the groups and the built-ins."""

    per: dict[str, np.ndarray] = {}
    builtin = run_controllers(names, base, seeds, None, design, log=log)
    for n, eps in builtin["episodes"].items():
        per[n] = np.array([[e["A8"] for e in eps]])
    for g, paths in groups.items():
        rows = []
        for p in paths:
            if p.suffix == ".json":
                rows.append(_from_json(p, seeds))
            else:
                pol = load_policy(str(p), base["axle"], base.get("load", "unloaded"), trust_pickle=trust_pickle)
                r = run_controllers([], base, seeds, pol, design)
                rows.append([e["A8"] for e in r["episodes"]["policy"]])
            if log:
                log(f"  {g}: {p} A(8) {stats._rms(np.array(rows[-1])):.4f} m/s^2")
        if g in per:
            raise ValueError(f"group name {g!r} is also a built-in controller: name the group (--runs NAME=GLOB)")
        per[g] = np.array(rows)
    return per


def aggregate(per: dict, groups: dict, baseline: str | None, seed: int = STATS_SEED, reps: int = 20000) -> dict:
    """The JSON of the aggregate (see the module docstring) from the per-terrain A(8) arrays."""
    passive = per["passive"][0]
    scores = {n: stats.improvement_score(a, passive) for n, a in per.items() if n != "passive"}
    if baseline is not None and baseline not in scores:
        raise ValueError(f"--baseline {baseline!r} is neither a --runs group nor an evaluated built-in controller "
                         f"({', '.join(scores)})")
    rng = np.random.default_rng(seed)
    agg = stats.aggregate_runs(scores, rng, baseline=baseline, reps=reps)
    both = stats.runs_terrains_mean(scores, rng, baseline=baseline)
    pct = lambda m: {"mean": -100.0 * m["mean"], "ci": [-100.0 * m["ci"][1], -100.0 * m["ci"][0]]}  # noqa: E731
    out = {}
    for n, a in per.items():
        rec = {"runs": [str(p) for p in groups.get(n, [])] or [n], "per_terrain": a.tolist(),
               "A8": [float(stats._rms(r)) for r in a]}
        if n in both:
            rec["change_vs_passive_pct"] = pct(both[n])
            if "minus_baseline" in both[n]:
                rec["change_vs_baseline_pct"] = dict(pct(both[n]["minus_baseline"]), baseline=baseline)
        out[n] = rec
    return {"aggregate": agg, "groups": out}


def format_aggregate(res: dict) -> str:
    agg, groups = res["aggregate"], res["groups"]
    poi = agg.get("probability_of_improvement", {})
    head = f"{'group':<16}{'runs':>5}{'IQM score [95 % CI]':>28}{'change vs passive % [CI]':>30}"
    if poi:
        b = next(iter(poi.values()))['baseline']
        head += f"{'vs ' + b + ' % [CI]':>30}{'P(improve) [CI]':>26}"
    lines = [head, "-" * len(head)]
    for n, g in groups.items():
        if n == "passive":
            continue
        q = agg["iqm"][n]
        ch = g["change_vs_passive_pct"]
        row = (f"{n:<16}{len(g['per_terrain']):>5}{q['value']:>12.4f} [{q['ci'][0]:.4f}, {q['ci'][1]:.4f}]"
               f"{ch['mean']:>+12.2f} [{ch['ci'][0]:+.2f}, {ch['ci'][1]:+.2f}]")
        if n in poi:
            p, d = poi[n], g["change_vs_baseline_pct"]
            verdict = "beats" if d["ci"][1] < 0 else ("worse" if d["ci"][0] > 0 else "tie")
            row += (f"{d['mean']:>+10.2f} [{d['ci'][0]:+.2f}, {d['ci'][1]:+.2f}] {verdict:<5}"
                    f"{p['value']:>10.3f} [{p['ci'][0]:.3f}, {p['ci'][1]:.3f}]")
        lines.append(row)
    lines.append("score = 1 - A8 / A8_passive per run and terrain (higher is better); rliable stratified bootstrap")
    return "\n".join(lines)


def main_aggregate(spec, names, log) -> int:
    """``evaluate.py --runs ... --aggregate`` of an :class:`agents.evaluation.spec.EvaluationSpec`."""
    if spec.policy is not None or spec.grid is not None:
        raise ValueError("--aggregate does not combine with --policy or --grid")
    base, seeds, design = spec.env_kwargs, spec.seeds, spec.design
    groups = expand_runs(list(spec.runs))
    t0 = time.perf_counter()
    log(f"aggregate: {', '.join(f'{g} ({len(p)} runs)' for g, p in groups.items())} + {', '.join(names)}, "
        f"{len(seeds)} terrains")
    per = evaluate_groups(groups, names, base, seeds, design, spec.trust_pickle, log)
    res = aggregate(per, groups, spec.baseline)
    print(f"TorsioRide-v0 axle={spec.axle} load={base.get('load')}, {len(seeds)} evaluation terrains "
          f"(seeds {seeds[0]}..{seeds[-1]})")
    print(format_aggregate(res))
    if spec.json:
        res["config"] = spec.to_record(baseline=spec.baseline, wall_s=round(time.perf_counter() - t0, 1),
                                       score="1 - A8 / A8_passive")
        res["meta"] = dict(spec.meta or result_meta(None), wall_s=round(time.perf_counter() - t0, 1))
        write_json(spec.json, res)
        print(f"wrote {spec.json}")
    return 0
