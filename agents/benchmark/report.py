"""The README benchmark table and figure from ``evaluate.py --json`` files (one per axle set-up and track).

    python -m agents.benchmark.report out_both.json out_front.json out_rear.json --markdown \\
        [--versus clipped_lqr] [--agents agg_both.json ...] [--out table.md] [--figure docs/figures/benchmark.png]

For every file (a set-up: axle, load, speed, terrains) and every controller in it: A(8) (m/s^2,
rms over the terrains) with its 95 % bootstrap interval, the change against passive (%) with the
paired 95 % interval, a verdict and the share of the passive -> bound gap closed (when ``bound``
was evaluated).  The verdict is "beats" only where the paired interval excludes 0 (below it),
"worse" where it lies above 0, otherwise "tie": no ranking is claimed inside the noise.
``--versus NAME`` adds the paired change against that controller (from the files' per-terrain
A(8), :func:`agents.evaluation.stats.paired_change` with ``agg="rms"``, seeded).  The track of a row is the
observation its controller ran on: ``sensors`` or ``state`` (oracle).  Files whose controllers
carry the objectives (road holding, roll, travel, energy) get a second table of them.

``--agents FILE`` (repeatable): ``evaluate.py --runs ... --aggregate --json`` files (several
training seeds per group); each group becomes a row of the table whose set-up and terrains it
shares (axle, load, track of its runs, terrain seeds), named ``NAME (R seeds)``: A(8) is the mean
over the runs of each run's rms over the terrains, and every interval is a two-level bootstrap
(terrains drawn once per resample for all rows: paired; runs drawn within the group), so it
covers the spread over training seeds as well as over terrains.

The figure: one panel per file (three per row), a bar per controller (change against passive, %) with its paired
95 % interval as error bar, and below it a panel of the changes against ``--versus`` (default ``lqg``) on
its own scale; bars whose interval excludes 0 are filled (Okabe-Ito colours), ties hatched; 300 dpi.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from agents.benchmark.suites import STATS_SEED
from agents.evaluation import stats
from torsioride_env import metrics


def load(path) -> dict:
    """An evaluate.py JSON (``controllers`` with the statistics keys); ValueError with one line otherwise."""
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read {path}: {e}") from None
    ctrl = d.get("controllers") if isinstance(d, dict) else None
    if not isinstance(ctrl, dict) or "passive" not in ctrl:
        raise ValueError(f"{path}: not an evaluate.py --json file (no controllers.passive)")
    for n, r in ctrl.items():
        if "per_terrain" not in r or "change_vs_passive" not in r:
            raise ValueError(f"{path}: controller {n!r} has no per_terrain / change_vs_passive: re-run evaluate.py")
    return d


def _load_agg(path) -> dict:
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read {path}: {e}") from None
    if not isinstance(d, dict) or not isinstance(d.get("groups"), dict) or "config" not in d:
        raise ValueError(f"{path}: not an evaluate.py --runs ... --aggregate --json file (no groups / config)")
    return d


def verdict(ci) -> str:
    """"beats" (interval below 0), "worse" (above 0) or "tie"."""
    if ci is None:
        return "tie"
    return "beats" if ci[1] < 0 else ("worse" if ci[0] > 0 else "tie")


def track_of(rec: dict) -> str:
    """The track a controller ran on; "any" for a constant action (it reads no observation)."""
    desc = rec.get("controller") or {}
    if "action" in desc:
        return "any"
    mode = rec.get("obs_mode") or desc.get("obs_mode")
    return {"state": "state (oracle)", "sensors": "sensors", "bound": "non-causal", None: "any"}.get(mode, str(mode))


def title(d: dict) -> str:
    c = d.get("config", {})
    n = len(c.get("terrain_seeds") or c.get("seeds") or [])
    s = c.get("terrain_seeds") or c.get("seeds") or [0]
    obs = c.get("obs") or c.get("obs_mode")
    return (f"axle {c.get('axle', '?')}, {c.get('load', '?')}, {c.get('speed_kmh', '?')} km/h"
            + (f", track {obs}" if obs else "") + f", {n} terrains (seeds {s[0]}..{s[-1]})")


def rows(d: dict, versus: str | None = None) -> list[dict]:
    """One row per controller of a file (the numbers of the table)."""
    ctrl = d["controllers"]
    rng = np.random.default_rng(STATS_SEED)
    out = []
    for n, r in ctrl.items():
        row = {"name": n, "track": track_of(r), "A8": r["A8"], "A8_ci": r.get("A8_ci"),
               "change": r["change_vs_passive"], "verdict": verdict(r["change_vs_passive"]["ci"]) if n != "passive" else "",
               "gap": r.get("gap_closed")}
        if versus is not None and versus in ctrl and n not in (versus, "passive"):
            ch = stats.paired_change(r["per_terrain"], ctrl[versus]["per_terrain"], rng, agg="rms")
            row["versus"] = {"mean": ch["mean"], "ci": ch["ci"], "verdict": verdict(ch["ci"])}
        out.append(row)
    return out


def _track_of_group(agg: dict) -> str:
    kw = (agg.get("config") or {}).get("env_kwargs") or {}
    return kw.get("obs_mode", "sensors")


def _setup_key(d: dict) -> tuple:
    c = d.get("config", {})
    kw = c.get("env_kwargs") or {}
    seeds = c.get("terrain_seeds") or c.get("seeds") or []
    return (c.get("axle") or kw.get("axle"), c.get("load") or kw.get("load", "unloaded"), tuple(int(s) for s in seeds))


def agent_rows(agg: dict, d: dict, versus: str | None = None, seed: int = STATS_SEED,
               n_resamples: int = stats.N_RESAMPLES) -> list[dict]:
    """Rows (as :func:`rows`) of the ``--runs ... --aggregate`` groups of ``agg`` on the set-up of
    ``d``: A(8) the mean over runs of each run's rms over the terrains; two-level bootstrap (module
    docstring) for its interval, the change against passive, the gap closed and ``versus``."""
    ctrl = d["controllers"]
    ref = {k: np.asarray(ctrl[k]["per_terrain"], float) for k in ("passive", "bound", versus) if k and k in ctrl}
    rng = np.random.default_rng(seed)
    out = []
    for name, g in agg["groups"].items():
        if name in ctrl or name == "passive" or len(g.get("runs", [])) < 1 or g["runs"] == [name]:
            continue  # the built-ins of the aggregate run: the file's own rows
        pt = np.asarray(g["per_terrain"], float)  # (runs, terrains)
        R, T = pt.shape
        if T != len(ref["passive"]):
            raise ValueError(f"--agents group {name!r}: {T} terrains, the file has {len(ref['passive'])}")
        t = rng.integers(T, size=(n_resamples, T))
        r = rng.integers(R, size=(n_resamples, R))
        drawn = np.take_along_axis(pt[r], t[:, None, :], axis=2)  # (B, R, T)
        boot = np.sqrt(np.mean(drawn ** 2, axis=2)).mean(axis=1)
        rb = {k: np.sqrt(np.mean(v[t] ** 2, axis=1)) for k, v in ref.items()}
        point = float(np.mean(np.sqrt(np.mean(pt ** 2, axis=1))))
        rp = {k: float(np.sqrt(np.mean(v ** 2))) for k, v in ref.items()}
        q = [(1 - stats.LEVEL) / 2 * 100, (1 + stats.LEVEL) / 2 * 100]
        ci = lambda x: [float(v) for v in np.percentile(x, q)]  # noqa: E731
        change = {"mean": 100 * (point / rp["passive"] - 1), "ci": ci(100 * (boot / rb["passive"] - 1))}
        row = {"name": f"{name} ({R} seeds)", "track": {"state": "state (oracle)"}.get(_track_of_group(agg), "sensors"),
               "A8": point, "A8_ci": ci(boot), "change": change, "verdict": verdict(change["ci"]), "gap": None}
        if "bound" in ref:
            gap = (rb["passive"] - boot) / (rb["passive"] - rb["bound"])
            row["gap"] = {"mean": (rp["passive"] - point) / (rp["passive"] - rp["bound"]), "ci": ci(gap)}
        if versus and versus in ref:
            ch = {"mean": 100 * (point / rp[versus] - 1), "ci": ci(100 * (boot / rb[versus] - 1))}
            row["versus"] = dict(ch, verdict=verdict(ch["ci"]))
        out.append(row)
    return out


def attach_agents(docs: list[dict], aggs: list[dict], versus: str | None = None) -> None:
    """Put each aggregate's groups into the file of the same set-up and terrains (``doc["agent_rows"]``)."""
    for agg in aggs:
        key = _setup_key(agg)
        track = _track_of_group(agg)
        match = [d for d in docs if _setup_key(d) == key and (d.get("config", {}).get("obs") or "sensors") == track]
        if not match:
            raise ValueError(f"--agents: no evaluate.py file for axle {key[0]}, {key[1]}, track {track} on the same "
                             f"{len(key[2])} terrains")
        match[0].setdefault("agent_rows", []).extend(agent_rows(agg, match[0], versus))


def _ci(v, f) -> str:
    return "" if v is None else f" [{v[0]:{f}}, {v[1]:{f}}]"


def markdown(docs: list[dict], versus: str | None = None) -> str:
    """The Markdown tables (one per file)."""
    parts = []
    for d in docs:
        head = ["controller", "track", "A(8) m/s² [95 % CI]", "vs passive % [paired 95 % CI]", "verdict",
                "gap closed [95 % CI]"]
        if versus:
            head += [f"vs {versus} % [paired CI]", "verdict"]
        lines = [f"**{title(d)}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows(d, versus) + d.get("agent_rows", []):
            ch, g = r["change"], r["gap"]
            cells = [f"`{r['name']}`", r["track"], f"{r['A8']:.3f}{_ci(r['A8_ci'], '.3f')}",
                     "reference" if r["name"] == "passive" else f"{ch['mean']:+.1f}{_ci(ch['ci'], '+.1f')}",
                     r["verdict"] if r["name"] != "passive" else "",
                     "n/a" if g is None else f"{g['mean']:.2f}{_ci(g['ci'], '.2f')}"]
            if versus:
                v = r.get("versus")
                cells += ["" if v is None else f"{v['mean']:+.2f}{_ci(v['ci'], '+.2f')}",
                          "" if v is None else v["verdict"]]
            lines.append("| " + " | ".join(cells) + " |")
        parts.append("\n".join(lines))
    note = ("A(8): 4 h daily exposure, rms over the terrains; intervals: 95 % bootstrap over the terrains "
            "(paired for changes); \"beats\" only where the paired interval excludes 0, else \"tie\". "
            "Gap closed: share of the passive -> bound gap (n/a: bound not evaluated). Rows \"NAME (R seeds)\": "
            "R training seeds, A(8) the mean over seeds, intervals over seeds and terrains (two-level bootstrap).")
    second = objectives_markdown(docs)
    return "\n\n".join(parts) + "\n\n" + note + "\n" + ("\n" + second if second else "")


#: the second table's metrics (torsioride_env.metrics names)
OBJECTIVE_COLUMNS = ("road_holding.dlc_rms", "road_holding.dlc_peak", "road_holding.lift_off_share",
                     "roll.angle_rms_rad", "roll.ltr_rms", "roll.ltr_peak", "travel.rms_rad", "travel.peak_rad",
                     "energy.damper_power_mean_W", "energy.damper_energy_J")


def objectives_markdown(docs: list[dict]) -> str:
    """The second table of every file whose controllers carry the objectives: road holding, roll,
    travel and energy per controller (:mod:`torsioride_env.metrics`); "" when no file does."""
    cols = [metrics.BY_NAME[m] for m in OBJECTIVE_COLUMNS]
    parts = []
    for d in docs:
        ctrl = {n: r for n, r in d["controllers"].items() if metrics.lookup(r, "road_holding.dlc_rms") is not None}
        if not ctrl:
            continue
        lines = [f"**{title(d)}: road holding, roll, travel, energy**", "",
                 "| controller | " + " | ".join(f"`{m.name}` {m.unit}" for m in cols) + " |",
                 "|---|" + "---|" * len(cols)]
        for n, r in ctrl.items():
            vals = [metrics.lookup(r, m.name) for m in cols]
            lines.append(f"| `{n}` | " + " | ".join("n/a" if v is None else (f"{v:.0f}" if m.unit in ("W", "J")
                                                                             else f"{v:.4g}")
                                                     for v, m in zip(vals, cols)) + " |")
        parts.append("\n".join(lines))
    if not parts:
        return ""
    return "\n\n".join(parts) + ("\n\nPer controller over the terrains: rms values the rms, peaks the largest, shares and "
                                  "energies the mean (definitions: torsioride_env/metrics.py).\n")


#: bar colours of the figure (Okabe-Ito: bluish green, vermillion, grey; ties also hatched)
VERDICT_COLOURS = {"beats": "#009E73", "worse": "#D55E00", "tie": "#BBBBBB"}


def _bars(ax, rs, key: str, ylabel: str) -> None:
    """Bars of ``r[key]`` ({mean, ci, verdict}) with their paired 95 % intervals."""
    x = np.arange(len(rs))
    m = np.array([r[key]["mean"] for r in rs])
    ci = [r[key]["ci"] or [r[key]["mean"]] * 2 for r in rs]
    err = np.array([[mi - c[0] for mi, c in zip(m, ci)], [c[1] - mi for mi, c in zip(m, ci)]]).reshape(2, len(rs))
    verd = [r[key].get("verdict") or r.get("verdict") or "tie" for r in rs]
    bars = ax.bar(x, m, yerr=err, capsize=3, color=[VERDICT_COLOURS.get(v, "#BBBBBB") for v in verd],
                  edgecolor="k", lw=0.6)
    for b, v in zip(bars, verd):
        if v == "tie":
            b.set_hatch("//")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, [r["name"] for r in rs], rotation=60, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)


def figure(docs: list[dict], path, versus: str | None = "lqg") -> None:
    """Bars of the change against passive with paired 95 % intervals, one panel per file, and
    below each a panel of the changes against ``versus`` (its own scale: the differences that
    matter between the better controllers).  The format is the extension (PNG at 300 dpi)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ncol = min(3, len(docs))
    nset = -(-len(docs) // ncol)
    per = 2 if versus else 1
    fig, axs = plt.subplots(nset * per, ncol, figsize=(4.2 * ncol, 3.8 * nset * per), squeeze=False)
    for ax in axs.flat:
        ax.set_visible(False)
    for k, d in enumerate(docs):
        top = axs[(k // ncol) * per, k % ncol]
        top.set_visible(True)
        all_rows = rows(d, versus) + d.get("agent_rows", [])
        _bars(top, [r for r in all_rows if r["name"] != "passive"], "change", "A(8) change vs passive, %")
        c = d.get("config", {})
        top.set_title(f"axle {c.get('axle', '?')}, {c.get('load', '?')}, track {c.get('obs') or c.get('obs_mode') or '?'}, "
                      f"{len(c.get('terrain_seeds') or c.get('seeds') or [])} terrains", fontsize=8)
        vs = [r for r in all_rows if "versus" in r]
        if versus and vs:
            low = axs[(k // ncol) * per + 1, k % ncol]
            low.set_visible(True)
            _bars(low, vs, "versus", f"A(8) change vs {versus}, %")
    fig.suptitle("TorsioRide benchmark: change of A(8), paired 95 % CI (green: beats, vermillion: worse, "
                 f"hatched: tie){'; lower panels against ' + versus if versus else ''}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=300)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.benchmark.report", description=__doc__.split("\n\n")[0])
    p.add_argument("json", nargs="+", help="evaluate.py --json files (one per axle set-up / track)")
    p.add_argument("--markdown", action="store_true", help="print the Markdown tables")
    p.add_argument("--versus", default=None, metavar="NAME", help="add the paired change against this controller")
    p.add_argument("--agents", action="append", default=[], metavar="AGG.json",
                   help="evaluate.py --runs ... --aggregate --json files: their groups as rows (repeatable)")
    p.add_argument("--out", default=None, metavar="FILE.md", help="write the Markdown tables to this file")
    p.add_argument("--figure", default=None, metavar="PNG", help="bars with 95 %% intervals")
    args = p.parse_args(argv)
    try:
        docs = [load(f) for f in args.json]
        attach_agents(docs, [_load_agg(f) for f in args.agents], args.versus)
        text = markdown(docs, args.versus)
        if args.markdown or not (args.out or args.figure):
            print(text)
        if args.out:
            Path(args.out).write_text(text)
            print(f"wrote {args.out}", file=sys.stderr)
        if args.figure:
            Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
            versus = args.versus or "lqg"
            if versus != args.versus:  # the figure's lower panels: the agents' changes against lqg as well
                docs = [{k: v for k, v in d.items() if k != "agent_rows"} for d in docs]
                attach_agents(docs, [_load_agg(f) for f in args.agents], versus)
            figure(docs, args.figure, versus)
            print(f"wrote {args.figure}", file=sys.stderr)
    except ValueError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
