"""Generalisation grid: every chosen controller over operating and model-uncertainty cells.

    evaluate.py --axle both --controller passive,skyhook,clipped_lqr --grid [FILE] [--json PATH] [--jobs 2]
    evaluate.py --axle both --policy pretrained:randomized --controller passive,lqg --grid --episodes 8

With ``--policy`` the policy runs in every cell too (a residual's base law designed on the nominal
vehicle, like every model-based controller) and, when ``lqg`` is among the controllers, its paired
change against ``lqg`` per cell is printed and stored (``policy_vs``: mean, 95 % interval, verdict
``beats`` / ``tie`` / ``worse``) with the count of cells it beats.

A cell sets some of the environment's plant/operating arguments; the others keep the evaluation's
(``--load``, ``--speed-kmh``) or the environment's defaults.  Keys of a cell:

=================  ===========================================================  =========
key                meaning                                                       unit
=================  ===========================================================  =========
``speed_kmh``      forward speed (the factor: 3, 5, 8, 12)                       km/h
``load``           ``unloaded`` / ``loaded`` (payload parameter set)              -
``roughness``      multiplier of the identified terrain PSD level (0.5, 1, 2)    -
``params_seed``    seed of a +-``params_spread`` (default 15 %) perturbation of  -
                   the identified masses, inertias, stiffnesses and dampings
                   (:func:`torsioride_env.params.perturbed_params`); null: none
``params_spread``  relative half-width of that perturbation                      -
``actuator_lag``   first-order lag of the damper (5, 15, 30 ms); or ``lag_ms``   s
=================  ===========================================================  =========

:data:`DEFAULT_CELLS` (13 cells): the nominal cell (5 km/h, unloaded, roughness 1, the identified
vehicle, 15 ms), each factor varied alone (speed 3, 8, 12; loaded; roughness 0.5, 2; three
perturbed vehicles, seeds 1-3; lag 5, 30 ms) and the hard corner (12 km/h, loaded, roughness 2,
perturbed seed 1, 30 ms).  ``FILE`` (YAML or JSON) is a list of cells, or ``full``: the whole
factorial 4 x 2 x 3 x 2 (identified / perturbed seed 1) x 3 = 144 cells.

Every cell runs on the same terrain seeds.  Model-based controllers are designed once on the
nominal model (:mod:`agents.evaluation.design`; ``--design`` overrides) and are never re-designed with a
cell's parameters: every cell builds them from the same nominal design environment, so their gains
are the same in every cell (tests/test_grid.py checks the LQR gain).

JSON: ``{"grid": [{"cell": {...}, "controllers": {name: the per-controller block of evaluate.py}}],
"config": {...}}``.
"""

from __future__ import annotations

import itertools
import sys
import time
from pathlib import Path

from agents.benchmark.suites import controller_results, policy_env_overrides, run_controllers
from agents.evaluation import stats
from agents.evaluation.outputs import write_json
from agents.learning.policies import load_policy
from agents.runs.provenance import result_meta
from agents.runs.files import MAX_JSON_BYTES, RunFileError
from agents.runs.yamlfile import load_yaml
from torsioride_env.checks import one_line, short
from torsioride_env.envs.config import RideConfig

CELL_KEYS = ("speed_kmh", "load", "roughness", "params_seed", "params_spread", "actuator_lag")
NOMINAL_CELL = {"speed_kmh": 5.0, "load": "unloaded", "roughness": 1.0, "params_seed": None, "actuator_lag": 0.015}
SPEEDS = (3.0, 5.0, 8.0, 12.0)
LOADS = ("unloaded", "loaded")
ROUGHNESS = (0.5, 1.0, 2.0)
PARAMS_SEEDS = (None, 1)
LAGS = (0.005, 0.015, 0.030)


def _one_at_a_time() -> list[dict]:
    cells = [dict(NOMINAL_CELL)]
    for key, values in (("speed_kmh", (3.0, 8.0, 12.0)), ("load", ("loaded",)), ("roughness", (0.5, 2.0)),
                        ("params_seed", (1, 2, 3)), ("actuator_lag", (0.005, 0.030))):
        cells += [dict(NOMINAL_CELL, **{key: v}) for v in values]
    cells.append({"speed_kmh": 12.0, "load": "loaded", "roughness": 2.0, "params_seed": 1, "actuator_lag": 0.030})
    return cells


#: the documented default subset (13 cells)
DEFAULT_CELLS = tuple(_one_at_a_time())


def full_cells() -> list[dict]:
    return [dict(zip(("speed_kmh", "load", "roughness", "params_seed", "actuator_lag"), c))
            for c in itertools.product(SPEEDS, LOADS, ROUGHNESS, PARAMS_SEEDS, LAGS)]


def check_cell(cell) -> dict:
    """A validated cell (``lag_ms`` turned into ``actuator_lag`` in s); ValueError on a bad one."""
    if not isinstance(cell, dict) or not cell:
        raise ValueError(f"a grid cell must be a non-empty mapping of {', '.join(CELL_KEYS)}, got {short(cell)}")
    c = dict(cell)
    if "lag_ms" in c:
        if "actuator_lag" in c:
            raise ValueError(f"grid cell {short(cell)}: give lag_ms or actuator_lag, not both")
        c["actuator_lag"] = float(c.pop("lag_ms")) / 1000.0
    bad = set(c) - set(CELL_KEYS)
    if bad:
        raise ValueError(f"grid cell {short(cell)}: unknown keys {short(sorted(map(str, bad)))}; allowed: {', '.join(CELL_KEYS)}, lag_ms")

    RideConfig(**c)  # the environment's own validation (ranges, load names, seeds)
    return c


def read_cells(spec: str) -> list[dict]:
    """The cells of ``--grid [FILE]``: "default", "full", or a YAML/JSON file holding a list of cells."""
    if spec == "default":
        cells = [dict(c) for c in DEFAULT_CELLS]
    elif spec == "full":
        cells = full_cells()
    else:
        path = Path(spec)
        if not path.is_file():
            raise ValueError(f"grid file {short(spec)} not found (or give no FILE for the default cells, 'full' for all)")
        try:
            cells = load_yaml(path, MAX_JSON_BYTES, "grid file", json_too=True)
        except RunFileError as e:
            raise ValueError(str(e)) from None
        if isinstance(cells, dict) and "cells" in cells:
            cells = cells["cells"]
        if not isinstance(cells, list) or not cells:
            raise ValueError(f"grid file {short(spec)} must hold a non-empty list of cells")
    try:
        return [check_cell(c) for c in cells]
    except (TypeError, ValueError) as e:  # a value out of range or of the wrong kind (a list for a number...)
        raise ValueError(f"grid file {short(spec)}: {one_line(e)}") from None


def _cell_worker(args):
    names, kw, seeds, design, policy = args
    import torch
    from threadpoolctl import threadpool_limits


    torch.set_num_threads(1)
    pol = None
    if policy is not None:  # (a path: loaded in the worker process; a residual's base law is designed nominally)

        spec, axle, load = policy  # resolved with the evaluation's set-up, not the cell's load
        pol = load_policy(spec, axle, load)
        clash = sorted(set(policy_env_overrides(pol)) & set(CELL_KEYS) & set(kw))
        if clash:
            raise ValueError(f"the policy was trained with its own {clash}: the grid cell's value would be overridden")
    with threadpool_limits(limits=1, user_api="blas"):
        run = run_controllers(names, kw, seeds, pol, design)
    return controller_results(run), run["envs"]


def versus(results: dict, name: str, ref: str, seed: int = 0) -> dict:
    """Paired change of ``name`` against ``ref`` in one cell (%, 95 % bootstrap interval over terrains)."""
    import numpy as np


    ch = stats.paired_change(results[name]["per_terrain"], results[ref]["per_terrain"], np.random.default_rng(seed))
    return {"mean": ch["mean"], "ci": ch["ci"], "verdict": _verdict(ch["ci"])}


def _verdict(ci) -> str:
    return "beats" if ci and ci[1] < 0 else ("worse" if ci and ci[0] > 0 else "tie")


def run_grid(names, base: dict, cells: list[dict], seeds: list[int], design="nominal", jobs: int = 1,
             log=None, policy: tuple | None = None) -> list[dict]:
    """``[{"cell", "controllers", "seconds"}]``, one entry per cell (``base``: the evaluation's env kwargs;
    ``policy``: (``--policy`` spec, axle, load), the agent of the evaluation's set-up, run in every cell
    as "policy": a ``pretrained`` spec names the same agent in a cell that changes the load)."""
    tasks = [(list(names), {**base, **cell}, seeds, design, policy) for cell in cells]
    out = []
    t0 = time.perf_counter()
    if jobs > 1 and len(cells) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as ex:
            results = ex.map(_cell_worker, tasks)
            for i, (cell, (res, envs)) in enumerate(zip(cells, results)):
                out.append({"cell": cell, "controllers": res, "envs": envs})
                if log:
                    log(f"cell {i + 1}/{len(cells)} {cell} done ({time.perf_counter() - t0:.0f} s)")
        return out
    for i, (cell, task) in enumerate(zip(cells, tasks)):
        res, envs = _cell_worker(task)
        out.append({"cell": cell, "controllers": res, "envs": envs})
        if log:
            log(f"cell {i + 1}/{len(cells)} {cell} done ({time.perf_counter() - t0:.0f} s)")
    return out


def _label(cell: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in cell.items() if NOMINAL_CELL.get(k, "-") != v) or "nominal"


def format_grid(grid: list[dict]) -> str:
    """Change of A(8) against passive (%) per cell and controller, with the paired 95 % interval."""
    names = [n for n in grid[0]["controllers"] if n != "passive"]
    w = max(34, *(len(_label(g["cell"])) + 2 for g in grid))
    head = f"{'cell (what differs from nominal)':<{w}}{'passive A(8)':>13}" + "".join(f"{n:>24}" for n in names)
    lines = [head, "-" * len(head)]
    for g in grid:
        row = f"{_label(g['cell']):<{w}}{g['controllers']['passive']['A8']:>13.4f}"
        for n in names:
            ch = g["controllers"][n]["change_vs_passive"]
            ci = ch["ci"]
            row += (f"{ch['mean']:>+8.1f} [{ci[0]:+.1f},{ci[1]:+.1f}]" if ci else f"{ch['mean']:>+8.1f}").rjust(24)
        lines.append(row)
    lines.append("change of A(8) against passive in the same cell, %, [paired 95 % bootstrap interval over terrains]")
    return "\n".join(lines)


def main_grid(spec, names, log) -> int:
    """``evaluate.py --grid`` of an :class:`agents.evaluation.spec.EvaluationSpec`: run, print the
    table, write the JSON (atomically)."""
    base, seeds, design = spec.env_kwargs, spec.seeds, spec.design
    cells = read_cells(spec.grid)
    log(f"grid: {len(cells)} cells x {len(names) + (spec.policy is not None)} controllers x {len(seeds)} terrains, "
        f"axle={spec.axle}")
    t0 = time.perf_counter()
    policy = None if spec.policy is None else (spec.policy, spec.axle, base.get("load", "unloaded"))
    grid = run_grid(names, base, cells, seeds, design, jobs=spec.jobs, log=log, policy=policy)
    ref = getattr(spec, "versus", None) or ("lqg" if "lqg" in names else None)
    if spec.policy is not None and ref is not None:
        if ref not in names:
            raise ValueError(f"--versus {ref!r} is not among the controllers")
        for g in grid:
            g["policy_vs"] = {"reference": ref, **versus(g["controllers"], "policy", ref)}
    wall = time.perf_counter() - t0
    print(f"TorsioRide-v0 generalisation grid, axle={spec.axle}, {len(seeds)} terrains (seeds {seeds[0]}..{seeds[-1]}), "
          f"controllers designed on: {design}")
    print(format_grid(grid))
    if grid and "policy_vs" in grid[0]:
        ref = grid[0]["policy_vs"]["reference"]
        wins = sum(g["policy_vs"]["verdict"] == "beats" for g in grid)
        print(f"\npolicy against {ref}, paired per cell (%, 95 % interval):")
        for g in grid:
            v = g["policy_vs"]
            print(f"  {_label(g['cell']):<{max(34, *(len(_label(x['cell'])) + 2 for x in grid))}}"
                  f"{v['mean']:+7.2f} [{v['ci'][0]:+.2f}, {v['ci'][1]:+.2f}]  {v['verdict']}")
        print(f"policy beats {ref} in {wins} of {len(grid)} cells (interval below 0)")
    print(f"{len(cells)} cells in {wall:.0f} s")
    if spec.json:
        config = spec.to_record(cells=cells, wall_s=round(wall, 1), jobs=spec.jobs)
        meta = dict(spec.meta or result_meta(None), wall_s=round(wall, 1))
        write_json(spec.json, {"grid": grid, "config": config, "meta": meta})
        print(f"wrote {spec.json}")
    sys.stdout.flush()
    return 0
