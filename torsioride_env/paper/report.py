"""Outputs of the calibration: parameter files, docs/calibration_report.json, docs/parameters.md.

All residuals here are computed on the full frequency grid (:data:`torsioride_env.spectral.F_GRID`,
1500 points), not the fit's coarse grid.  Deviations in % (model / paper - 1).
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import spectral
from ..files import atomic_write
from ..params import PARAM_NAMES, UNITS, read_param_file, write_param_file
from . import objective, vehicle
from .tables import AXES, CONFIGS, PAPER_TABLE1, PAPER_TABLE2, table_dict

#: why an identified parameter that ends on, or near, a bound stays there (docs/parameters.md)
#: (evidence: each parameter moved 3 % and 10 % of its search range inward, all others fixed, on the
#: shipped set of the bound-5 re-identification; docs/parameters.md "How the shipped set was reached")
AT_BOUND_REASONS: dict[str, str] = {
    "m_s": "the paper's levels and load effect need a heavy sprung mass: 3 % of the range lower (11.29 t) breaks the "
           "cells bound (a fifth cell: unloaded front weighted x +15.4 %), the median (7.05 %) and the "
           "both-suspended load ratio (-5.1 %); 11.5 t (the ceiling) drops the loaded rear bounce mode just below 1.65 Hz.",
    "m_p": "the paper's small load effect (A(8) ratios 0.93-0.97) pulls the carried share towards the smallest "
           "plausible value: 3 % of the range more (1.67 t) drops the loaded rear-suspended bounce mode to 1.64 Hz, "
           "10 % more (1.88 t) also breaks the both-suspended load ratio.",
    "Kz_f": "weakly identified: stiff front bars in series with the tires; 10 % of the (log) range lower (13.6 MN/m) "
            "breaks no bound and changes the least-squares term by 0.2 %, 5 MN/m breaks three bounce-mode bounds.",
}


def _sources(free: dict) -> tuple[dict, dict, dict, dict]:
    src = {k: s for k, (_, s) in vehicle.FIXED.items()}
    bounds = {}
    for f in vehicle.VEHICLE_FREE:
        for t in f.targets:
            src[t] = f"identified (calibrate.py): {f.note}"
            bounds[t] = (f.lo, f.hi)
    for I, r in (("I_x", "r_x"), ("I_y", "r_y")):
        f = next(x for x in vehicle.VEHICLE_FREE if x.name == r)
        src[I] = f"identified (calibrate.py) as m_s {r}^2, {r} = {free[r]:.4g} m: {f.note}"
        bounds[I] = (free["m_s"] * f.lo**2, free["m_s"] * f.hi**2)
    src_l = dict(src)
    for k in ("m_s", "cg_x", "cg_z", "I_x", "I_y"):
        src_l[k] = "derived: unloaded vehicle + carried payload (parallel-axis theorem)"
    for j in "fr":
        src_l[f"KTz_{j}"] = f"derived: unloaded KTz_{j} x (static axle load ratio)^e_k, e_k = {free['e_k']:.3g}"
    bounds_l = {k: v for k, v in bounds.items() if k not in vehicle.LOAD_CHANGED}
    return src, bounds, src_l, bounds_l


def write_param_files(free: dict, data_dir: Path) -> None:
    pu, pl = vehicle.params_pair(free)
    src, bounds, src_l, bounds_l = _sources(free)
    hdr = ("torsioride parameter file, written by `python -m torsioride_env.paper.calibrate`.\n"
           "Units SI; geometry frame: origin on the ground under the front axle, x forward, z up.\n"
           "The paper prints no parameters: 'identified' values are fitted to its Tables 1-2 and modes.")
    write_param_file(data_dir / "unloaded.toml", {n: getattr(pu, n) for n in PARAM_NAMES}, src, bounds,
                     header=hdr + "\nLoad case: unloaded.")
    pay = "\n".join(f"payload {f.name} = {free[f.name]:.6g} {f.unit} (bounds {f.lo:g}..{f.hi:g}): {f.note}"
                    for f in vehicle.PAYLOAD)
    write_param_file(data_dir / "loaded.toml", {n: getattr(pl, n) for n in PARAM_NAMES}, src_l, bounds_l,
                     header=hdr + "\nLoad case: loaded = unloaded + carried payload, load-dependent tire stiffness:\n"
                     + pay + f"\npayload radii of gyration (roll, pitch) {vehicle.PAYLOAD_GYRATION} m (estimate: log bunch)")


def _cells(r, ref) -> dict:
    d = {kind: {a: 100.0 * (getattr(r, k)[a] / ref[kind][a] - 1.0) for a in AXES}
         for kind, k in (("unweighted", "u"), ("weighted", "w"))}
    d["a_v"] = 100.0 * (r.a_v / ref["a_v"] - 1.0)
    d["A8"] = 100.0 * (r.A8 / ref["A8"] - 1.0)
    return d


def exception_evidence(res: dict) -> list[dict]:
    """Cells beyond the strict bound, with the paper's own ratios that pull against them."""
    out = []
    for load, s, k, a, d in objective.cell_devs(res):
        if abs(d) <= objective.B[k]:
            continue
        kind = "weighted" if k == "w" else "unweighted"
        other = "loaded" if load == "unloaded" else "unloaded"
        p = lambda L, S: table_dict(PAPER_TABLE2[L][S])[kind][a]  # noqa: E731
        m = lambda L, S: getattr(res[L, S], k)[a]  # noqa: E731
        ev = [f"paper {load}/{other} ratio {p(load, s) / p(other, s):.3f}, model {m(load, s) / m(other, s):.3f}"]
        for s2 in CONFIGS:
            if s2 != s:
                ev.append(f"paper {s}/{s2} ({load}) {p(load, s) / p(load, s2):.3f}, model {m(load, s) / m(load, s2):.3f}; "
                          f"{other}: paper {p(other, s) / p(other, s2):.3f}, model {m(other, s) / m(other, s2):.3f}")
        out.append({"cell": f"{load} {s} {kind} {a}", "deviation_percent": 100 * d, "evidence": ev})
    return out


def build_report(free: dict, f_obj: float | None, info: dict) -> tuple[dict, dict]:
    pu, pl = vehicle.params_pair(free)
    res = objective.evaluate(pu, pl, spectral.F_GRID)
    u = vehicle.to_unit(free)
    at = objective.at_bound(u)
    near = objective.at_bound(u, objective.EDGE)
    rep = {
        "search": info, "objective": f_obj,
        "free": {f.name: {"value": free[f.name], "unit": f.unit, "bounds": [f.lo, f.hi], "note": f.note,
                          "at_bound": f.name in at, "near_bound": f.name in near} for f in vehicle.ALL_FREE},
        "at_bound": at,
        "checks": [{"name": c.name, "ok": c.ok, "detail": c.detail} for c in objective.checks(res)]
        + [{"name": "B5 at most 3 identified parameters on a bound", "ok": len(at) <= 3, "detail": ", ".join(at) or "none"}],
        "deviation_percent": {"table2": {load: {s: _cells(res[load, s], table_dict(PAPER_TABLE2[load][s])) for s in CONFIGS}
                                         for load in ("unloaded", "loaded")},
                              "table1": _cells(res["loaded", "rear"], table_dict(PAPER_TABLE1["model"]))},
        "exceptions": exception_evidence(res),
        "modes": {load: {s: [{"f_hz": m.f_hz, "zeta": m.zeta, "dominant": m.dominant, "energy": m.energy}
                             for m in res[load, s].modes] for s in CONFIGS} for load in ("unloaded", "loaded")},
        "frequency_grid": "torsioride_env.spectral.F_GRID (1500 points, 0.05-150 Hz); the fit used 320 points",
    }
    return rep, res


def write_outputs(free: dict, data_dir: Path, report_path: Path, f_obj: float | None, info: dict,
                  write_files: bool = True) -> dict:
    if write_files:
        write_param_files(free, data_dir)
    info = {k: v for k, v in (info or {}).items() if k != "history"}  # (the record: docs/notes/)
    rep, _ = build_report(free, f_obj, info)
    atomic_write(report_path, json.dumps(rep, indent=1))
    write_parameters_md(report_path.parent / "parameters.md", data_dir, rep)
    return rep


def _param_table(data_dir: Path) -> list[str]:
    u = read_param_file(data_dir / "unloaded.toml")
    lo = read_param_file(data_dir / "loaded.toml")
    L = ["| parameter | unit | unloaded | loaded | bounds (fit) | provenance |", "|---|---|---|---|---|---|"]
    for name in PARAM_NAMES:
        b = u[name].bounds
        bs = f"{b[0]:.4g} .. {b[1]:.4g}" if b else "fixed"
        prov = u[name].source + ("; loaded: " + lo[name].source if name in vehicle.LOAD_CHANGED else "")
        L.append(f"| `{name}` | {UNITS[name]} | {u[name].value:.5g} | {lo[name].value:.5g} | {bs} | {prov} |")
    return L


def _residual_table(dev: dict) -> list[str]:
    hdr = "| case | A(8) | a_v | " + " | ".join(f"w {a}" for a in AXES) + " | " + " | ".join(f"u {a}" for a in AXES) + " |"
    L = [hdr, "|" + "---|" * (3 + 2 * len(AXES))]
    rows = [(f"{load} {s}", dev["table2"][load][s]) for load in ("unloaded", "loaded") for s in CONFIGS]
    rows.append(("Table 1 (loaded rear)", dev["table1"]))
    for name, d in rows:
        L.append(f"| {name} | {d['A8']:+.1f} | {d['a_v']:+.1f} | " + " | ".join(f"{d['weighted'][a]:+.1f}" for a in AXES)
                 + " | " + " | ".join(f"{d['unweighted'][a]:+.1f}" for a in AXES) + " |")
    return L


def write_parameters_md(path: Path, data_dir: Path, rep: dict) -> None:
    """docs/parameters.md: every parameter with unit, value, bounds and provenance; residuals."""
    s = rep.get("search") or {}
    L = ["# Parameters", "",
         "Written by `python -m torsioride_env.paper.calibrate` (do not edit by hand). The paper prints no",
         "numeric parameters and its source (Pazooki et al. 2012) could not be obtained, so the values",
         "below are **identified**: fitted, within the plausibility bounds shown, to the calibration targets",
         "(Table 2 of both loads, the load effect, Table 1's model column, the modes the paper",
         "names), or **estimates** (fixed, typical of a 12-15 t grapple skidder with 30.5L-32 tires).",
         "Treat them as a plausible vehicle that reproduces the paper's results, not as measured data.",
         "Model: point-contact tires, front and rear parameters untied, payload model of",
         "`torsioride_env/paper/vehicle.py` (docs/model.md).", ""]
    if s:
        L += [f"Search (the shipped set's last run): {s.get('method', 'differential evolution')}, seed {s.get('seed')}, "
              f"population {s.get('popsize')} x {s.get('n_free', len(vehicle.NAMES))}, {s.get('generations')} generations, "
              f"{s.get('evaluations')} evaluations, {s.get('workers')} worker(s), wall time {s.get('wall_s', 0):.0f} s "
              f"({s.get('wall_s', 0) / 60:.1f} min), then local polish (least squares + Powell); objective "
              f"{rep['objective']:.4f} (:func:`torsioride_env.paper.objective.objective`).", ""]
        L += ["How the shipped set was reached (the searches, their settings and wall times): "
              "[the calibration record](notes/2026-12-16-calibration.md).", ""]
    L += ["Structural choices of this model: point-contact tires (the enveloping filter off), front and",
          "rear parameters untied (15 per axle, 14 free on the front axle: Cz_f is an estimate, not identifiable),",
          "payload = carried share on the sprung mass + load-dependent tire stiffness, free coherence exponent.", ""]
    L += _param_table(data_dir)
    L += ["", "## Free parameters of the search", "", "| name | unit | value | bounds | at bound | meaning / reason of the bounds |",
          "|---|---|---|---|---|---|"]
    for n, v in rep["free"].items():
        L.append(f"| `{n}` | {v['unit']} | {v['value']:.5g} | {v['bounds'][0]:g} .. {v['bounds'][1]:g} | "
                 f"{'**yes**' if v['at_bound'] else 'no'} | {v['note']} |")
    L += ["", f"Identified parameters that end on a bound (within {100 * objective.AT_BOUND_TOL:g} % of the search range): "
          f"{', '.join(rep['at_bound']) or 'none'}."]
    for n in rep["at_bound"]:
        L.append(f"- `{n}`: {AT_BOUND_REASONS.get(n, 'no physical reason recorded: the fit pushes it there')}")
    near = [n for n, v in rep["free"].items() if v.get("near_bound") and not v["at_bound"]]
    L += ["", f"Identified parameters near a bound (within the objective's {100 * objective.EDGE:g} % barrier, not on it): "
          f"{', '.join(near) or 'none'}."]
    L += [f"- `{n}`: {AT_BOUND_REASONS.get(n, 'the barrier holds it at its edge')}" for n in near]
    L += ["", "## Calibration targets, full frequency grid", "", "| bound | met | value |", "|---|---|---|"]
    L += [f"| {c['name']} | {'yes' if c['ok'] else '**no**'} | {c['detail']} |" for c in rep["checks"]]
    L += ["", "## Residuals: model vs paper, % deviation per cell", ""] + _residual_table(rep["deviation_percent"])
    L += ["", "(w = ISO-weighted rms, u = unweighted (band-limited 0.4-100 Hz) rms.)", "",
          "## Cells beyond the strict bound (w 15 %, u 25 %) and the paper's own numbers", ""]
    if not rep["exceptions"]:
        L.append("none")
    for e in rep["exceptions"]:
        L.append(f"- **{e['cell']}** {e['deviation_percent']:+.1f} %: " + "; ".join(e["evidence"]))
    L += ["", "## Modes below 5 Hz (kinetic-energy fractions)", ""]
    for load, md in rep["modes"].items():
        for sp, ms in md.items():
            L.append(f"- {load} {sp}: " + ", ".join(
                f"{m['f_hz']:.2f} Hz ({m['dominant']}, zeta {m['zeta']:.2f}; roll {m['energy']['roll']:.2f}, "
                f"pitch {m['energy']['pitch']:.2f}, z {m['energy']['z']:.2f})" for m in ms))
    atomic_write(path, "\n".join(L) + "\n")
