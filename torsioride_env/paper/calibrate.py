"""Identify the vehicle parameters the paper does not print (``python -m torsioride_env.paper.calibrate``).

The paper (Chai, Rakheja, Shangguan) takes its parameters from Pazooki et al. (2012), which
prints tables we could not obtain.  This module fits the free parameters of
:mod:`torsioride_env.paper.vehicle` (plausibility bounds built into their ranges; front and
rear untied; payload model) to the calibration targets -- Table 2 (both loads,
front/rear/both), the load effect, Table 1's model column and the modes the paper names --
with the cheap objective of :mod:`torsioride_env.paper.objective` (lexicographic: broken bounds of
items 1-4 first, then parameters on a bound beyond the 3 of item 5, then hinges, a barrier on the
distance to the bounds and a small least-squares tie-breaker).

Search: global, seeded and resumable -- :func:`scipy.optimize.differential_evolution` run in
segments of ``--segment`` generations from the previous segment's population (saved after each
segment in ``--state``, so an interrupted run continues with ``--resume``), parallel over
``--workers`` processes, then a bounded local polish (Powell) of the best member in the time
left of ``--budget-s``.  The initial population is a Latin hypercube (seeded) plus the start
point :data:`X0`, with ``--warm`` the current parameter files and with ``--warm-json`` saved best
points; ``--warm-spread S`` replaces the hypercube by normal perturbations (s.d. S) of the first
warm point (a search around a known good set).

Output: ``unloaded.toml`` and ``loaded.toml`` in ``--out-dir`` (default ``runs/calibration``),
the report ``calibration_report.json`` and ``parameters.md`` beside it (``--report``); the
package's own parameter files (the shipped vehicle), ``docs/calibration_report.json`` and
``docs/parameters.md`` only with ``--install``.  Every file is written atomically.  Units: SI.
"""

from __future__ import annotations

import argparse
import io
import json
import multiprocessing
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution, least_squares, minimize
from scipy.stats import qmc

from torsioride_env.checks import number_option
from torsioride_env.files import atomic_write, check_writable
from torsioride_env.paper import report
from torsioride_env.params import _data_dir, load_params

from . import objective, vehicle

#: a plausible start (a 10 t skidder on a moderately rough forest track)
X0: dict[str, float] = {
    "m_s": 9500.0, "r_x": 1.0, "r_y": 1.9, "cg_x": -1.4, "cg_z": 1.3, "seat_x": -1.0, "seat_z": 1.9,
    "alpha": 4.0e-5, "beta": 2.2, "p_coh": 2.0, "m_p": 2500.0, "x_p": -4.2, "z_p": 1.8, "e_k": 0.5,
}
for _j in "fr":
    X0.update({f"m_u{_j}": 1300.0, f"I_u{_j}": 1200.0, f"T_{_j}": 1.25, f"KTz_{_j}": 6e5, f"CTz_{_j}": 5e3,
               f"KTy_{_j}": 3e5, f"CTy_{_j}": 3e3, f"KTx_{_j}": 3e5, f"CTx_{_j}": 3e3, f"Ky_{_j}": 3e6,
               f"Kz_{_j}": 5e6, f"Cz_{_j}": 5e3, f"Kt_{_j}": 5e4, f"Ct_{_j}": 2e3, f"L_{_j}": 0.45})


def _init_worker() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)  # tiny matrices: one BLAS thread per worker process


def initial_population(n_pop: int, seed: int, extra: list[np.ndarray], spread: float = 0.0) -> np.ndarray:
    """Latin hypercube (seeded) with the ``extra`` points first; with ``spread`` > 0 the rest is
    the first extra point plus normal perturbations of that standard deviation (unit cube) instead."""
    rng = np.random.default_rng(seed)
    pop = qmc.LatinHypercube(d=len(vehicle.NAMES), seed=rng).random(n_pop)
    if spread > 0 and extra:
        pop = np.clip(extra[0] + spread * rng.standard_normal((n_pop, len(vehicle.NAMES))), 0.0, 1.0)
    for k, x in enumerate(extra[:n_pop]):
        pop[k] = np.clip(x, 0.0, 1.0)
    return pop


def _read_free(path: Path) -> dict[str, float]:
    """The free parameters of a saved best point (JSON with a "free" table; fixed names ignored)."""
    try:
        free = json.loads(Path(path).read_text())["free"]
    except (OSError, ValueError, KeyError) as e:
        raise SystemExit(f"error: cannot read a best point from {path}: {e}")
    missing = [n for n in vehicle.NAMES if n not in free]
    if missing:
        raise SystemExit(f"error: {path} lacks free parameters {', '.join(missing)}")
    return {n: float(free[n]) for n in vehicle.NAMES}


def _save_state(path: Path, pop, energies, gen: int, elapsed: float, seed: int, nfev: int) -> None:
    buf = io.BytesIO()
    np.savez(buf, population=pop, energies=energies, generation=gen, elapsed=elapsed, seed=seed, nfev=nfev,
             names=np.array(vehicle.NAMES))
    atomic_write(path, buf.getvalue())


def _load_state(path: Path) -> dict:
    with np.load(path) as z:
        if tuple(z["names"]) != vehicle.NAMES:
            raise SystemExit(f"error: {path} was written for other free parameters; start without --resume")
        return {k: z[k] for k in z.files}


def search(a, pool, log) -> tuple[np.ndarray, float, dict]:
    """Segmented differential evolution (resumable) and a local polish; returns (u, f, info)."""
    n = len(vehicle.NAMES)
    state_path = a.state
    t_start = time.time()
    if a.resume and state_path.exists():
        st = _load_state(state_path)
        pop, gen, spent, nfev = st["population"], int(st["generation"]), float(st["elapsed"]), int(st["nfev"])
        log(f"resumed {state_path}: generation {gen}, {spent:.0f} s spent, best {float(np.min(st['energies'])):.4f}")
        want = a.popsize * n
        if len(pop) != want:  # another --popsize: keep the best members, fill up with new ones
            best = pop[np.argsort(st["energies"])[:want]]
            pop = initial_population(want, a.seed + gen, list(best))
            log(f"population resized to {want} (the best {len(best)} kept)")
    else:
        extra = [vehicle.to_unit(X0)]
        if a.warm:

            extra.append(vehicle.to_unit(vehicle.recover_free(load_params("unloaded"), load_params("loaded"))))
        for path in a.warm_json:
            extra.insert(0, vehicle.to_unit(_read_free(path)))
        pop, gen, spent, nfev = initial_population(a.popsize * n, a.seed, extra, a.warm_spread), 0, 0.0, 0
    polish_s = a.polish_share * a.budget_s
    mapper = pool.map if pool is not None else map
    best_u, best_f = pop[0], np.inf
    while spent + (time.time() - t_start) < a.budget_s - polish_s and gen < a.generations:
        seg_t0 = time.time()
        gens = [0]

        def progress(intermediate_result):
            gens[0] += 1
            el = spent + time.time() - t_start
            log(f"  generation {gen + gens[0]:4d}  best {intermediate_result.fun:9.4f}  ({el:6.0f} s of {a.budget_s:.0f})")
            return el > a.budget_s - polish_s or gen + gens[0] >= a.generations

        r = differential_evolution(objective.objective, [(0.0, 1.0)] * n, init=pop, maxiter=min(a.segment, a.generations - gen),
                                   seed=np.random.default_rng([a.seed, gen]), workers=mapper,
                                   updating="deferred", polish=False, tol=0.0, atol=0.0,
                                   mutation=(0.5, 1.0), recombination=0.9, callback=progress)
        pop, gen, nfev = r.population, gen + gens[0], nfev + r.nfev
        if r.fun < best_f:
            best_u, best_f = r.x, float(r.fun)
        _save_state(state_path, pop, r.population_energies, gen, spent + time.time() - t_start, a.seed, nfev)
        log(f"segment done in {time.time() - seg_t0:.0f} s: generation {gen}, best {best_f:.4f}, saved {state_path}")
    left = max(0.0, min(polish_s, a.budget_s - (spent + time.time() - t_start)))
    best_u, best_f, k = polish(best_u, best_f, left, log)
    nfev += k
    wall = spent + time.time() - t_start
    log(f"done: objective {best_f:.4f} after {gen} generations, {nfev} evaluations, {wall:.0f} s")
    return best_u, best_f, {"generations": gen, "evaluations": nfev, "wall_s": wall, "seed": a.seed,
                            "popsize": a.popsize, "workers": a.workers, "budget_s": a.budget_s}


def polish(u: np.ndarray, f: float, seconds: float, log, t_eval: float = 0.08) -> tuple[np.ndarray, float, int]:
    """Local polish in ``seconds``: bounded least squares on the hinge residuals
    (:func:`objective.residual_vector`, half the time), then Powell on the objective itself."""
    n = len(u)
    k = max(2 * (n + 1), int(0.5 * seconds / t_eval))
    log(f"polishing: least squares (<= {k} evaluations) from {f:.4f} ...")
    t0 = time.time()
    ls = least_squares(objective.residual_vector, u, bounds=(0.0, 1.0), diff_step=1e-3, max_nfev=max(2, k // (n + 1)))
    nfev = ls.nfev * (n + 1)
    f_ls = objective.objective(ls.x)
    if f_ls < f:
        u, f = ls.x, f_ls
    left = seconds - (time.time() - t0)
    k = max(50, int(left / t_eval))
    log(f"polishing: Powell (<= {k} evaluations) from {f:.4f} ...")
    pr = minimize(objective.objective, u, method="Powell", bounds=[(0.0, 1.0)] * n,
                  options={"maxfev": k, "xtol": 1e-4, "ftol": 1e-6})
    if pr.fun < f:
        u, f = pr.x, float(pr.fun)
    return u, f, nfev + pr.nfev


DEFAULT_OUT = Path("runs/calibration")  #: where a search writes its parameter files unless --install
INSTALLED_REPORT = Path("docs/calibration_report.json")  #: the report of the shipped parameters


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="python -m torsioride_env.paper.calibrate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--budget-s", type=float, default=3600.0, help="wall-time budget of the search, s (default 3600)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel processes (default: all cores)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the initial population and the search (default 0)")
    ap.add_argument("--popsize", type=int, default=6, help="population = popsize x number of free parameters (default 6)")
    ap.add_argument("--generations", type=int, default=10**9, help="stop after this many generations in all (default: budget only)")
    ap.add_argument("--segment", type=int, default=10, help="generations between two saved states (default 10)")
    ap.add_argument("--polish-share", type=float, default=0.15, help="share of the budget for the local polish (default 0.15)")
    ap.add_argument("--state", type=Path, default=Path("runs/calibration_state.npz"), help="resumable search state")
    ap.add_argument("--resume", action="store_true", help="continue the search saved in --state")
    ap.add_argument("--warm", action="store_true", help="include the current parameter files in the initial population")
    ap.add_argument("--warm-json", type=Path, action="append", default=[], metavar="JSON",
                    help="include a saved best point (see --state) in the initial population (repeatable)")
    ap.add_argument("--warm-spread", type=float, default=0.0, metavar="S",
                    help="initial population around the first warm point (normal, s.d. S in the unit cube) "
                         "instead of a Latin hypercube (default 0: hypercube)")
    ap.add_argument("--out-dir", type=Path, default=None,
                    help=f"folder for unloaded.toml / loaded.toml (default {DEFAULT_OUT}; never the package's own)")
    ap.add_argument("--install", action="store_true",
                    help="write the package's own parameter files (the shipped vehicle) and "
                         f"{INSTALLED_REPORT} with docs/parameters.md")
    ap.add_argument("--report", type=Path, default=None,
                    help="report JSON, parameters.md beside it (default OUT_DIR/calibration_report.json; "
                         f"with --install {INSTALLED_REPORT})")
    ap.add_argument("--report-only", action="store_true", help="no search: rewrite the report of the current parameter files")
    ap.add_argument("--from-best", type=Path, default=None, metavar="JSON",
                    help="no search: write the parameter files and the report from a saved best point (see --state)")
    ap.add_argument("--polish-s", type=float, default=0.0,
                    help="with --from-best: polish that point locally for this many seconds first")
    a = ap.parse_args(argv)
    checks = [number_option(a.budget_s, "--budget-s", 0, low_open=True), number_option(a.workers, "--workers", 1),
              number_option(a.popsize, "--popsize", 2), number_option(a.segment, "--segment", 1),
              number_option(a.generations, "--generations", 1), number_option(a.polish_share, "--polish-share", 0, 0.999),
              number_option(a.warm_spread, "--warm-spread", 0, 1), number_option(a.polish_s, "--polish-s", 0)]
    err = next((c for c in checks if c), None)
    if err:
        ap.error(err)
    shipped = _data_dir()
    if a.install and a.out_dir is not None:
        ap.error("--install writes the package's own parameter files: do not give --out-dir")
    if a.out_dir is not None and a.out_dir.resolve() == shipped.resolve():
        ap.error(f"--out-dir {a.out_dir} is the package's data folder: pass --install to overwrite the shipped parameters")
    a.out_dir = shipped if a.install else (a.out_dir or DEFAULT_OUT)
    if a.report is None:
        a.report = INSTALLED_REPORT if a.install else a.out_dir / "calibration_report.json"
    a.out_dir.mkdir(parents=True, exist_ok=True)
    for p, what in ((a.report, "--report"), (a.report.parent / "parameters.md", "parameters.md"),
                    (a.out_dir / "unloaded.toml", "--out-dir"), (a.state, "--state")):
        err = check_writable(p, what)
        if err:
            ap.error(err)
    return a


def main(argv=None) -> int:

    a = parse_args(argv)
    data_dir = a.out_dir
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    best_path = a.state.with_name(a.state.stem + "_best.json")
    if a.report_only or a.from_best:
        if a.from_best:
            doc = json.loads(a.from_best.read_text())
            free, info = doc["free"], doc["search"]
            if a.polish_s > 0:
                t0 = time.time()
                u0 = vehicle.to_unit(free)
                u, f, k = polish(u0, objective.objective(u0), a.polish_s, log)
                free = vehicle.from_unit(u)
                info = {**info, "evaluations": info.get("evaluations", 0) + k,
                        "wall_s": info.get("wall_s", 0.0) + time.time() - t0, "extra_polish_s": time.time() - t0}
                atomic_write(best_path, json.dumps({"free": free, "objective": f, "search": info}, indent=1))
        else:
            free = vehicle.recover_free(load_params("unloaded"), load_params("loaded"))
            info = json.loads(a.report.read_text()).get("search", {}) if a.report.exists() else {}
        f = objective.objective(vehicle.to_unit(free))
    else:
        log(f"fitting {len(vehicle.NAMES)} free parameters, population {a.popsize * len(vehicle.NAMES)}, "
            f"{a.workers} worker(s), budget {a.budget_s:.0f} s, seed {a.seed}")
        pool = multiprocessing.get_context("fork").Pool(a.workers, _init_worker) if a.workers > 1 else None
        try:
            u, f, info = search(a, pool, log)
        finally:
            if pool is not None:
                pool.close()
                pool.join()
        free = vehicle.from_unit(u)
        atomic_write(best_path, json.dumps({"free": free, "objective": f, "search": info}, indent=1))
        log(f"best point saved in {best_path}")
    data_dir.mkdir(parents=True, exist_ok=True)
    rep = report.write_outputs(free, data_dir, a.report, f, info, write_files=not a.report_only)
    log(f"objective {f:.4f}; wrote {a.report} and {a.report.parent / 'parameters.md'}" + ("" if a.report_only else f", {data_dir}/*.toml"))
    for c in rep["checks"]:
        if not c["ok"]:
            log(f"  bound not met: {c['name']}: {c['detail']}")
    log(f"  {sum(c['ok'] for c in rep['checks'])} of {len(rep['checks'])} checks met; "
        f"at a bound: {', '.join(rep['at_bound']) or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
