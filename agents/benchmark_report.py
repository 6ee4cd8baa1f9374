"""The README benchmark table and figure from ``evaluate.py --json`` files (one per axle set-up and track).

    python -m agents.benchmark_report out_both.json out_front.json out_rear.json --markdown \\
        [--versus clipped_lqr] [--out table.md] [--figure docs/figures/benchmark.png]

For every file (a set-up: axle, load, speed, terrains) and every controller in it: A(8) (m/s^2,
rms over the terrains) with its 95 % bootstrap interval, the change against passive (%) with the
paired 95 % interval, a verdict and the share of the passive -> bound gap closed (when ``bound``
was evaluated).  The verdict is "beats" only where the paired interval excludes 0 (below it),
"worse" where it lies above 0, otherwise "tie": no ranking is claimed inside the noise.
``--versus NAME`` adds the paired change against that controller (from the files' per-terrain
A(8), :func:`agents.stats.paired_change` with ``agg="rms"``, seeded).  The track of a row is the
observation its controller ran on: ``sensors`` or ``state`` (oracle).

The figure: one panel per file, a bar per controller (change against passive, %) with its paired
95 % interval as error bar; bars whose interval excludes 0 are filled, ties hatched.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import stats
from .benchmark import STATS_SEED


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
    return {"state": "state (oracle)", "sensors": "sensors", None: "any"}.get(mode, str(mode))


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
        for r in rows(d, versus):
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
            "Gap closed: share of the passive -> bound gap (n/a: bound not evaluated).")
    return "\n\n".join(parts) + "\n\n" + note + "\n"


def figure(docs: list[dict], path) -> None:
    """Bars of the change against passive with paired 95 % intervals, one panel per file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, len(docs), figsize=(4.2 * len(docs), 3.8), squeeze=False)
    for ax, d in zip(axs[0], docs):
        rs = [r for r in rows(d) if r["name"] != "passive"]
        x = np.arange(len(rs))
        m = np.array([r["change"]["mean"] for r in rs])
        ci = [r["change"]["ci"] or [r["change"]["mean"]] * 2 for r in rs]
        err = np.array([[mi - c[0] for mi, c in zip(m, ci)], [c[1] - mi for mi, c in zip(m, ci)]])
        colors = ["tab:green" if r["verdict"] == "beats" else "tab:red" if r["verdict"] == "worse" else "0.7"
                  for r in rs]
        bars = ax.bar(x, m, yerr=err, capsize=3, color=colors, edgecolor="k", lw=0.6)
        for b, r in zip(bars, rs):
            if r["verdict"] == "tie":
                b.set_hatch("//")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xticks(x, [r["name"] for r in rs], rotation=60, ha="right", fontsize=8)
        ax.set_ylabel("A(8) change vs passive, %")
        ax.set_title(title(d), fontsize=7)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("TorsioRide benchmark: change of A(8) against passive, paired 95 % CI "
                 "(green: beats, red: worse, hatched: tie)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.benchmark_report", description=__doc__.split("\n\n")[0])
    p.add_argument("json", nargs="+", help="evaluate.py --json files (one per axle set-up / track)")
    p.add_argument("--markdown", action="store_true", help="print the Markdown tables")
    p.add_argument("--versus", default=None, metavar="NAME", help="add the paired change against this controller")
    p.add_argument("--out", default=None, metavar="FILE.md", help="write the Markdown tables to this file")
    p.add_argument("--figure", default=None, metavar="PNG", help="bars with 95 %% intervals")
    args = p.parse_args(argv)
    try:
        docs = [load(f) for f in args.json]
        text = markdown(docs, args.versus)
        if args.markdown or not (args.out or args.figure):
            print(text)
        if args.out:
            Path(args.out).write_text(text)
            print(f"wrote {args.out}", file=sys.stderr)
        if args.figure:
            Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
            figure(docs, args.figure)
            print(f"wrote {args.figure}", file=sys.stderr)
    except ValueError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
