"""The benchmark's tables and figure, generated from ``evaluate.py --json`` result files.

    python -m agents.benchmark.report                 # results/*.json -> README.md table, docs/benchmark.md, figure
    python -m agents.benchmark.report --check         # exit 1 where README.md or docs/benchmark.md differ
    python -m agents.benchmark.report out_both.json out_front.json out_rear.json --markdown \\
        [--versus clipped_lqr] [--agents agg_both.json ...] [--out table.md] [--figure docs/figures/benchmark.png]

Without file arguments it reads every result file of ``results/`` and merges them by set-up (axle,
load, speed, track and terrain seeds: files of one set-up must share their terrains) and by
controller name, so that a controller evaluated in another file (the ``bound``, a new controller)
joins the table of its set-up; every file carries ``passive``, which must be the same in every file
of a set-up.  The statistics are recomputed from the merged per-terrain A(8) (seeded): A(8) with
its 95 % interval, the paired change against passive and against ``lqg``, the gap closed against
the ``bound`` where one was evaluated, and ``compute_ms`` where the file records it.  It rewrites
the table between the marker comments of README.md (the change against passive on each set-up
for :data:`README_ROWS` and the shipped agents), the whole of docs/benchmark.md and
docs/figures/benchmark.png.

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
from torsioride_env.checks import one_line
from torsioride_env.files import atomic_write

from agents.benchmark.bars import figure_panels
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


# ---- the generated pages: results/ -> README.md table, docs/benchmark.md, the figure ----------------

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
README = ROOT / "README.md"
PAGE = ROOT / "docs" / "benchmark.md"
FIGURE = ROOT / "docs" / "figures" / "benchmark.png"
COMMAND = "python -m agents.benchmark.report"
#: the markers around the README's generated table
BEGIN, END = "<!-- benchmark table: generated by `python -m agents.benchmark.report`, do not edit -->", \
    "<!-- end of the benchmark table -->"
FIG_BEGIN, FIG_END = "<!-- benchmark figure: generated by `python -m agents.benchmark.report`, do not edit -->", \
    "<!-- end of the benchmark figure -->"
#: the order of the rows (other controllers follow in alphabetical order, the bound last)
ORDER = ("passive", "best_constant", "skyhook_onoff", "skyhook", "groundhook", "add", "mixed", "clipped_lqr", "lqg",
         "preview_lqg", "mpc", "nmpc", "nmpc_preview")
#: the README's rows (with the shipped agents, the rows named ``pretrained...``, before the bound)
README_ROWS = ("passive", "best_constant", "mixed", "lqg", "preview_lqg", "mpc", "nmpc", "nmpc_preview")
AXLE_ORDER = ("both", "front", "rear")
#: the law each track's table compares against (paired): the best classic law of the track
VERSUS = {"sensors": "lqg", "state": "clipped_lqr"}


def row_name(name: str, d: dict) -> str:
    """A controller's name in the tables: a ``--policy`` row is named by its policy (``pretrained``)."""
    return str((d.get("config") or {}).get("policy") or name) if name == "policy" else name


def setup_key(d: dict) -> tuple:
    """(axle, load, speed km/h, track, terrain seeds) of an evaluate.py JSON."""
    c = d.get("config", {})
    seeds = c.get("terrain_seeds") or c.get("seeds") or []
    return (c.get("axle"), c.get("load", "unloaded"), float(c.get("speed_kmh", 5.0)), c.get("obs") or "sensors",
            tuple(int(x) for x in seeds))


def setup_title(key: tuple) -> str:
    axle, load, speed, track, seeds = key
    return (f"axle {axle}, {load}, {speed:g} km/h, {track} track, {len(seeds)} terrains"
            + (f" (seeds {seeds[0]}..{seeds[-1]})" if seeds else ""))


def _order(name: str) -> tuple:
    if name == "bound":
        return (3, name)
    if name in ORDER:
        return (0, f"{ORDER.index(name):03d}")
    return (2 if name.startswith("pretrained") else 1, name)


def collect(paths) -> list[dict]:
    """The set-ups of the result files ``paths``, merged: ``[{"key", "files", "records"}]``, the
    sensors track first, then by load, speed and :data:`AXLE_ORDER`; ``files`` the source of each file (path, meta, its controllers),
    ``records`` {name: the JSON block of the controller}.  Aggregate files (``groups``) are skipped.
    ValueError when two files of a set-up disagree on a controller's per-terrain A(8)."""
    setups: dict[tuple, dict] = {}
    for path in sorted(Path(x) for x in paths):
        raw = json.loads(path.read_text()) if path.suffix == ".json" else None
        if not isinstance(raw, dict) or "controllers" not in raw:
            continue
        d = load(path)
        key = setup_key(d)
        s = setups.setdefault(key, {"key": key, "files": [], "records": {}})
        names = [row_name(n, d) for n in d["controllers"]]
        try:
            shown = path.resolve().relative_to(ROOT).as_posix()
        except ValueError:
            shown = path.name
        s["files"].append({"path": shown, "meta": d.get("meta") or {}, "controllers": names})
        for n, r in d["controllers"].items():
            name = row_name(n, d)
            old = s["records"].get(name)
            if old is None:
                s["records"][name] = r
            elif not np.allclose(old["per_terrain"], r["per_terrain"], rtol=1e-9, atol=0):
                raise ValueError(f"{path}: {name!r} of {setup_title(key)} differs from an earlier file's")
    return sorted(setups.values(), key=lambda s: (s["key"][3] != "sensors", s["key"][3], s["key"][1], s["key"][2],
                                                  AXLE_ORDER.index(s["key"][0]) if s["key"][0] in AXLE_ORDER
                                                  else len(AXLE_ORDER), s["key"][4]))


def setup_rows(s: dict, versus: str = "lqg") -> list[dict]:
    """The rows of a merged set-up: the statistics recomputed from the per-terrain A(8) (seeded)."""
    recs = s["records"]
    names = sorted(recs, key=_order)
    per = {n: recs[n]["per_terrain"] for n in names}
    st = stats.terrain_summary(per, np.random.default_rng(STATS_SEED), agg="rms")
    rng = np.random.default_rng(STATS_SEED + 1)
    out = []
    for n in names:
        r, t = recs[n], st[n]
        ch = t.get("change_vs_passive")
        row = {"name": n, "track": track_of(r), "A8": t["A8"], "A8_ci": t["A8_ci"], "change": ch,
               "verdict": verdict(ch["ci"]) if ch and n != "passive" else "", "gap": t.get("gap_closed"),
               "compute_ms": r.get("compute_ms"), "versus": None}
        if versus in recs and n not in (versus, "passive"):
            v = stats.paired_change(r["per_terrain"], recs[versus]["per_terrain"], rng, agg="rms")
            row["versus"] = {"mean": v["mean"], "ci": v["ci"], "verdict": verdict(v["ci"])}
        out.append(row)
    return out


def _ms(t) -> str:
    """``compute_ms`` of a result file: a number, or ``{mean, p99, ...}`` (ms per vehicle and control step)."""
    if t is None:
        return ""
    if isinstance(t, dict):
        return f"{t['mean']:.3g}" + (f" (p99 {t['p99']:.3g})" if t.get("p99") is not None else "")
    return f"{float(t):.3g}"


def _pct(ch) -> str:
    return "" if ch is None else f"{ch['mean']:+.1f}{_ci(ch['ci'], '+.1f')}"


def readme_table(setups: list[dict]) -> str:
    """The README's table (between :data:`BEGIN` and :data:`END`): the change of A(8) against passive on
    each sensors-track set-up, rows :data:`README_ROWS`, the shipped agents and the bound."""
    cols = [s for s in setups if s["key"][3] == "sensors"]
    rows_of = [{r["name"]: r for r in setup_rows(s)} for s in cols]
    agents = sorted({n for rs in rows_of for n in rs if n.startswith("pretrained")})
    names = [n for n in README_ROWS if n != "nmpc" or any(n in rs for rs in rows_of)] + agents + ["bound"]
    head = ["controller"] + [f"{s['key'][0]}" for s in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for n in names:
        cells = []
        for rs in rows_of:
            r = rs.get(n)
            if r is None:
                cells.append("not evaluated")
            elif n == "passive":
                cells.append(f"A(8) {r['A8']:.3f} m/s²")
            else:
                cells.append(_pct(r["change"]) + ("" if r["verdict"] == "beats" else f" ({r['verdict']})"))
        lines.append(f"| `{n}` | " + " | ".join(cells) + " |")
    terr = sorted({len(s["key"][4]) for s in cols})
    note = (f"Change of A(8) against passive, %, with its paired 95 % interval over {'/'.join(map(str, terr))} "
            "held-out terrains (unloaded, 5 km/h, sensors track); \"tie\" where the interval contains 0. "
            "Full tables with intervals: [docs/benchmark.md](docs/benchmark.md).")
    return "\n".join([BEGIN, *lines, "", note, END])


def _source_line(f: dict) -> str:
    m = f["meta"]
    if not m:
        return f"- `{f['path']}`: no provenance recorded ({', '.join(f['controllers'])})"
    commit = (m.get("commit") or "unknown")[:12] + (" (uncommitted changes)" if "+dirty" in (m.get("commit") or "") else "")
    wall = f", {m['wall_s']:.0f} s" if m.get("wall_s") is not None else ""
    return (f"- `{f['path']}` ({', '.join(f['controllers'])}): `{m.get('command')}`; commit `{commit}`, "
            f"{(m.get('date') or '')[:10]}, {m.get('hardware', 'hardware not recorded')}{wall}")


PAGE_HEAD = """# Benchmark

<!-- generated by `python -m agents.benchmark.report` from the result files in results/: do not edit -->

Every controller runs on the same held-out terrains (seeds 10000 + k, never used in training or
tuning); the result files are `evaluate.py --json` files under `results/` (their commands below),
merged by set-up and controller name, and this page is written from them by
`python -m agents.benchmark.report` (a test fails when it differs).  A(8): 4 h daily exposure
(m/s²), the rms over the terrains, with its 95 % bootstrap interval; changes in % with the paired
95 % interval (terrains resampled in pairs); a controller **beats** another only where that
interval excludes 0 ("worse" above 0, else "tie"); the last comparison is against the best classic
law of the track (`lqg` on sensors, the oracle `clipped_lqr` on state).  Gap closed: the share of the passive -> bound
gap, (A(8)_passive - A(8)) / (A(8)_passive - A(8)_bound) (n/a where the bound was not evaluated).
How each number is computed: [Evaluation](evaluation.md).

![benchmark](figures/benchmark.png)

{figure_note}
"""


def figure_note(setups: list[dict]) -> str:
    """The figure's provenance line: its command, the commits and the hardware of its result files."""
    metas = [f["meta"] for s in setups for f in s["files"]]
    commits = sorted({(m.get("commit") or "unknown")[:12] for m in metas})
    hw = sorted({m.get("hardware") or "hardware not recorded" for m in metas})
    return (f"`{COMMAND}` from the result files of results/ (commit {', '.join(f'`{c}`' for c in commits) or 'unknown'}; "
            f"{'; '.join(hw) or 'hardware not recorded'}).")


def benchmark_page(setups: list[dict]) -> str:
    """docs/benchmark.md: per set-up the full table and the sources."""
    parts = [PAGE_HEAD.format(figure_note=figure_note(setups))]
    for s in setups:
        versus = VERSUS.get(s["key"][3], "lqg")
        rs = setup_rows(s, versus)
        timed = any(r["compute_ms"] is not None for r in rs)
        head = ["controller", "track", "A(8) m/s² [95 % CI]", "vs passive % [paired 95 % CI]", "verdict",
                f"vs {versus} % [paired 95 % CI]", "gap closed [95 % CI]"] + (["compute ms per step"] if timed else [])
        lines = [f"## {setup_title(s['key'])}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        names = {r["name"] for r in rs}
        for r in rs:
            g, v = r["gap"], r["versus"]
            cells = [f"`{r['name']}`", r["track"], f"{r['A8']:.3f}{_ci(r['A8_ci'], '.3f')}",
                     "reference" if r["name"] == "passive" else _pct(r["change"]), r["verdict"],
                     "" if v is None else f"{v['mean']:+.2f}{_ci(v['ci'], '+.2f')} {v['verdict']}",
                     "n/a" if g is None else f"{g['mean']:.2f}{_ci(g['ci'], '.2f')}"]
            if timed:
                cells.append(_ms(r["compute_ms"]))
            lines.append("| " + " | ".join(cells) + " |")
        if "bound" not in names:
            lines.append("| `bound` | non-causal | not evaluated |  |  |  |  |" + (" |" if timed else ""))
        lines += ["", "Result files:", "", *[_source_line(f) for f in s["files"]], ""]
        parts.append("\n".join(lines))
    return "\n".join(parts).rstrip() + "\n"


def generate(results=RESULTS) -> tuple[list[dict], str, str]:
    """(set-ups, README table, docs/benchmark.md) from the result files of the folder ``results``."""
    paths = sorted(Path(results).glob("*.json"))
    setups = collect(paths)
    if not setups:
        raise ValueError(f"no evaluate.py --json file in {results}")
    return setups, readme_table(setups), benchmark_page(setups)


def replace_block(text: str, block: str, begin: str = BEGIN, end: str = END) -> str:
    """``text`` with the part from ``begin`` to ``end`` (the markers included) replaced by ``block``."""
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"README.md has no benchmark markers ({begin!r} ... {end!r})")
    return text[:i] + block + text[j + len(end):]


def readme_figure(setups: list[dict]) -> str:
    """The README's figure with its provenance line (between :data:`FIG_BEGIN` and :data:`FIG_END`)."""
    return "\n".join([FIG_BEGIN, "![Change of A(8) against passive of every controller on each set-up, paired 95 % "
                       "intervals](docs/figures/benchmark.png)", "", figure_note(setups), FIG_END])


def readme_with(text: str, setups: list[dict], table: str) -> str:
    """README.md's text with the generated figure caption and table in place."""
    return replace_block(replace_block(text, table), readme_figure(setups), FIG_BEGIN, FIG_END)


def write_pages(results=RESULTS, readme=README, page=PAGE, fig=FIGURE, check: bool = False) -> list[str]:
    """Write (or with ``check`` compare) the README table, docs/benchmark.md and the figure; the
    files that differ(ed)."""
    setups, table, text = generate(results)
    readme, page = Path(readme), Path(page)
    want = {readme: readme_with(readme.read_text(), setups, table), page: text}
    stale = [str(p) for p, t in want.items() if not p.exists() or p.read_text() != t]
    if not check:
        for p, t in want.items():
            p.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(p, t)
        if fig is not None:
            Path(fig).parent.mkdir(parents=True, exist_ok=True)
            panels = [(f"axle {s['key'][0]}, {s['key'][1]}, {s['key'][3]} track, {len(s['key'][4])} terrains",
                       setup_rows(s)) for s in setups]
            figure_panels(panels, fig, figure_note(setups).replace("`", ""))
    return stale


def figure(docs: list[dict], path, versus: str | None = "lqg") -> None:
    """Bars of the change against passive with paired 95 % intervals, one panel per file, and below
    each the changes against ``versus``."""
    panels = []
    for d in docs:
        c = d.get("config", {})
        panels.append((f"axle {c.get('axle', '?')}, {c.get('load', '?')}, track {c.get('obs') or c.get('obs_mode') or '?'}, "
                       f"{len(c.get('terrain_seeds') or c.get('seeds') or [])} terrains",
                       rows(d, versus) + d.get("agent_rows", [])))
    figure_panels(panels, path, versus=versus)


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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog=COMMAND, description=__doc__.split("\n\n")[0])
    p.add_argument("json", nargs="*", help="evaluate.py --json files (one per axle set-up / track); none: the "
                                           "pages from results/")
    p.add_argument("--check", action="store_true", help="no files: exit 1 where README.md or docs/benchmark.md "
                                                        "differ from results/")
    p.add_argument("--results", default=str(RESULTS), metavar="DIR", help="folder of the result files (default results/)")
    p.add_argument("--markdown", action="store_true", help="print the Markdown tables")
    p.add_argument("--versus", default=None, metavar="NAME", help="add the paired change against this controller")
    p.add_argument("--agents", action="append", default=[], metavar="AGG.json",
                   help="evaluate.py --runs ... --aggregate --json files: their groups as rows (repeatable)")
    p.add_argument("--out", default=None, metavar="FILE.md", help="write the Markdown tables to this file")
    p.add_argument("--figure", default=None, metavar="PNG", help="bars with 95 %% intervals")
    args = p.parse_args(argv)
    try:
        if not args.json:
            stale = write_pages(args.results, check=args.check)
            if args.check:
                for f in stale:
                    print(f"{p.prog}: {f} differs from the result files of {args.results}", file=sys.stderr)
                return 1 if stale else 0
            print(f"wrote {README.name}'s table, {PAGE.relative_to(ROOT)}, {FIGURE.relative_to(ROOT)}", file=sys.stderr)
            return 0
        docs = [load(f) for f in args.json]
        attach_agents(docs, [_load_agg(f) for f in args.agents], args.versus)
        text = markdown(docs, args.versus)
        if args.markdown or not (args.out or args.figure):
            print(text)
        if args.out:
            atomic_write(args.out, text)
            print(f"wrote {args.out}", file=sys.stderr)
        if args.figure:
            Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
            versus = args.versus or "lqg"
            if versus != args.versus:  # the figure's lower panels: the agents' changes against lqg as well
                docs = [{k: v for k, v in d.items() if k != "agent_rows"} for d in docs]
                attach_agents(docs, [_load_agg(f) for f in args.agents], versus)
            figure(docs, args.figure, versus)
            print(f"wrote {args.figure}", file=sys.stderr)
    except (ValueError, OSError) as e:
        print(f"{p.prog}: error: {one_line(e)}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
