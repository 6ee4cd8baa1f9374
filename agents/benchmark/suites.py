"""Running a set of controllers on the evaluation terrains and turning the runs into the JSON blocks.

Used by ``evaluate.py`` (one set-up), ``evaluate.py --grid`` (:mod:`agents.benchmark.grid`, one call per
cell) and ``evaluate.py --runs ... --aggregate`` (:mod:`agents.benchmark.aggregate`).

Per-terrain results (the one structure every output is built from: the statistics here, the
CSV / signal exports, the tables): :func:`run_controllers` returns ``{"episodes": {name: [one
dict per terrain, in the order of the terrain seeds]}, ...}``, each dict the output of
:func:`agents.evaluation.episodes.run_episodes` for that terrain: ``seed``, ``A8``, ``a_v`` (m/s^2),
``weighted`` / ``unweighted`` ({axis: rms}, m/s^2 or rad/s^2), ``damper_power_rms`` /
``damper_power_mean`` (W), ``travel_rms`` / ``travel_max`` (rad), ``steps``, ``terminated``.

Controllers are designed on the nominal model (:mod:`agents.evaluation.design`); ``passive`` is always run
(the reference of every change).  ``jobs > 1`` runs groups of controllers in that many processes;
each controller still runs all its terrains in one native vector env, so the numbers are the
same as with ``jobs=1``.
"""

from __future__ import annotations

import json
import os

import numpy as np

from agents.benchmark.yardsticks import Recorder
from agents.evaluation import stats
from agents.evaluation.design import check_compatible, design_env, design_kwargs, make_designed
from agents.evaluation.episodes import add_changes, compute_stats, make_vec_env, run_episodes, summarise
from agents.evaluation.outputs import run_meta
from torsioride_env.control.registry import controller_obs_mode

#: seed of the bootstrap generators of the JSON statistics (the same command prints the same intervals)
STATS_SEED = 20260
#: relative cost of a controller's evaluation (to balance ``jobs`` processes); others count 1
COST = {"best_constant": 4.0, "mpc": 6.0, "lqg": 2.0, "bound": 30.0, "nmpc": 40.0, "nmpc_preview": 40.0}
#: controllers whose terrains are split over processes (their cost is the controller's own)
SPLIT_TERRAINS = ("nmpc", "nmpc_preview")
#: processes a split controller runs in (at most the cores)
SPLIT_WORKERS = 2


def _key(kw: dict) -> str:
    return json.dumps(kw, sort_keys=True, default=str)


def run_controllers(names, env_kwargs: dict, seeds: list[int], policy=None, design="nominal",
                    record_seat: bool = False, jobs: int = 1, log=None, track: str | None = None,
                    record_schedules: bool = False, split: bool = True) -> dict:
    """Run the built-in controllers ``names`` (and ``policy``, a PolicyController, as "policy")
    on the terrains ``seeds``; ``env_kwargs`` are the evaluation environment's arguments (a
    controller needing another observation mode gets it).  Returns ``{"episodes", "described",
    "seat" (if recorded), "envs" (the evaluation environments' kwargs), "config" (a RideConfig)}``.
    ``track``: the evaluation track (``sensors`` / ``state``; :func:`torsioride_env.control.registry.controller_obs_mode`);
    ``record_schedules``: also ``"schedules"`` {name: actions (terrains, steps, links)}, the starts of
    the non-causal bound (:mod:`agents.benchmark.yardsticks`)."""

    names = list(names)
    if jobs > 1 and len(names) > 1:
        return _run_parallel(names, env_kwargs, seeds, policy, design, record_seat, jobs, log, track,
                             record_schedules)


    # the policy first: a policy that does not fit the set-up fails before anything runs
    runs = ([("policy", policy.obs_mode)] if policy else []) + [(n, controller_obs_mode(n, track)) for n in names]
    out = {"episodes": {}, "described": {}, "seat": {}, "signals": {}, "meta": {}, "schedules": {},
           "controllers": {}}  # controllers: the objects (not JSON)
    venvs: dict = {}
    try:
        for name, mode in runs:
            kw = dict(env_kwargs)
            if mode is not None:
                kw["obs_mode"] = mode
            if name == "policy":
                kw.update(policy_env_overrides(policy))
            venv = venvs.get(_key(kw))
            if venv is None:
                venv = venvs[_key(kw)] = make_vec_env(len(seeds), **kw)
            if name == "policy":
                trained = policy.config.get("env_kwargs", {})
                with_design = design_kwargs(kw, design, nominal=trained)
                d = design_env(with_design) if policy.action_param.startswith("residual:") else None
                try:
                    if d is not None:
                        check_compatible(d, venv)
                    policy.check_env(venv, design_env=d)
                finally:
                    if d is not None:
                        d.close()
                ctrl = policy
            else:
                ctrl = make_designed(name, venv, design_kwargs(kw, design))
            if log:
                log(f"  {name} on the {kw.get('obs_mode', 'sensors')} track ...")
            ctrl = Recorder(ctrl) if record_schedules else ctrl  # (the bound starts from the realised schedules)
            workers = min(SPLIT_WORKERS, os.cpu_count() or 1, len(seeds))
            if split and name in SPLIT_TERRAINS and workers > 1 and not record_seat:
                res = _run_split(name, kw, seeds, design, record_schedules, workers)
                if record_schedules:
                    out["schedules"][name] = res["schedule"]
            else:
                res = run_episodes(ctrl, kw, seeds, record_seat=record_seat, venv=venv)
                if record_schedules:
                    out["schedules"][name] = ctrl.schedule()
            out.setdefault("compute", {})[name] = (res["call_ms"], res.get("call_cpu_ms"))
            out["episodes"][name] = res["episodes"]
            out["described"][name] = ctrl.describe()
            out["controllers"][name] = ctrl
            if record_seat and "seat" in res:
                out["seat"][name] = res["seat"]
            if record_seat and "signals" in res:  # (agents/evaluation/outputs.py: --export-signals, --plot)
                out["signals"][name] = res["signals"]
            out["meta"][name] = run_meta(venv, None)
            if log:
                log(f"  {name}: A(8) {stats._rms(np.array([e['A8'] for e in res['episodes']])):.4f} m/s^2")
            out["config"] = venv.unwrapped.config if hasattr(venv, "unwrapped") else venv.config
            out.setdefault("obs_modes", {})[name] = out["config"].obs_mode
    finally:
        for v in venvs.values():
            v.close()
    out["envs"] = [json.loads(k) for k in sorted(venvs)]
    if policy:  # (reported after the built-in controllers)
        for k in ("episodes", "described"):
            out[k]["policy"] = out[k].pop("policy")
    return out


def _split_worker(args):
    """One share of a split controller's terrains (a worker process): its own vector env over them."""
    name, kw, seeds, design, record_schedules = args
    import torch
    from threadpoolctl import threadpool_limits


    torch.set_num_threads(1)
    with threadpool_limits(limits=1, user_api="blas"):
        venv = make_vec_env(len(seeds), **kw)
        try:
            ctrl = make_designed(name, venv, design_kwargs(kw, design))
            ctrl = Recorder(ctrl) if record_schedules else ctrl
            res = run_episodes(ctrl, kw, seeds, venv=venv)
            if record_schedules:
                res["schedule"] = ctrl.schedule()
        finally:
            venv.close()
    return res


def _run_split(name, kw, seeds, design, record_schedules, workers) -> dict:
    """``run_episodes`` of ``name`` with its terrains in ``workers`` processes (the vector env
    reproduces single environments exactly, so the episodes are those of one run over all)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    parts = [list(p) for p in np.array_split(np.asarray(seeds), workers) if len(p)]
    with ProcessPoolExecutor(max_workers=len(parts) - 1, mp_context=mp.get_context("spawn")) as ex:
        futs = [ex.submit(_split_worker, (name, kw, [int(v) for v in p], design, record_schedules)) for p in parts[1:]]
        res = [_split_worker((name, kw, [int(v) for v in parts[0]], design, record_schedules))]
        res += [f.result() for f in futs]
    out = {"episodes": [e for r in res for e in r["episodes"]],
           "call_ms": np.concatenate([r["call_ms"] for r in res]),
           "call_cpu_ms": np.concatenate([r["call_cpu_ms"] for r in res])}
    if record_schedules:
        out["schedule"] = np.concatenate([r["schedule"] for r in res], axis=0)
    return out


#: environment settings that change what an action or an observation means: a policy is run with its own
POLICY_ENV_KEYS = ("ct_range", "control_period", "dt", "actuator_lag", "preview", "preview_points")


def policy_env_overrides(policy) -> dict:
    trained = policy.config.get("env_kwargs", {})
    return {k: trained[k] for k in POLICY_ENV_KEYS if k in trained}


def _worker(args):
    names, env_kwargs, seeds, design, record_seat, track, record_schedules = args
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    with threadpool_limits(limits=1, user_api="blas"):
        r = run_controllers(names, env_kwargs, seeds, None, design, record_seat, 1, None, track, record_schedules,
                            split=False)
    r["config"] = None  # (the parent has its own)
    r["controllers"] = {}
    return r


def _groups(names, jobs: int) -> list[list[str]]:
    """Longest-processing-time split of the controllers over ``jobs`` groups (by :data:`COST`)."""
    groups = [[] for _ in range(jobs)]
    load = [0.0] * jobs
    for n in sorted(names, key=lambda n: -COST.get(n, 1.0)):
        i = int(np.argmin(load))
        groups[i].append(n)
        load[i] += COST.get(n, 1.0)
    return [g for g in groups if g]


def _run_parallel(names, env_kwargs, seeds, policy, design, record_seat, jobs, log, track=None,
                  record_schedules=False) -> dict:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    groups = _groups(names, jobs)
    own, rest = groups[0], groups[1:]
    with ProcessPoolExecutor(max_workers=len(rest), mp_context=mp.get_context("spawn")) as ex:
        futs = [ex.submit(_worker, (g, env_kwargs, seeds, design, record_seat, track, record_schedules))
                for g in rest]
        first = run_controllers(own, env_kwargs, seeds, policy, design, record_seat, 1, log, track, record_schedules)
        parts = [first] + [f.result() for f in futs]
    out = {"episodes": {}, "described": {}, "seat": {}, "signals": {}, "meta": {}, "schedules": {},
           "config": first["config"], "controllers": first["controllers"]}
    envs = {}
    for p in parts:
        for k in ("episodes", "described", "seat", "signals", "meta", "schedules", "obs_modes", "compute"):
            out.setdefault(k, {}).update(p.get(k, {}))
        envs.update({_key(e): e for e in p["envs"]})
    order = [n for n in names] + (["policy"] if policy else [])
    for k in ("episodes", "described"):
        out[k] = {n: out[k][n] for n in order if n in out[k]}
    out["envs"] = [envs[k] for k in sorted(envs)]
    return out


def controller_results(run: dict, agg: str = "rms", seed: int = STATS_SEED) -> dict:
    """The JSON block of every controller: :func:`agents.evaluation.episodes.summarise` of its terrains,
    ``A8_change_pct`` and the statistics of :func:`agents.evaluation.stats.terrain_summary` (``per_terrain``,
    ``A8_ci``, ``change_vs_passive``, ``gap_closed``; ``agg="rms"``: the interval of the printed
    A(8), which is the rms over terrains) and its ``controller`` description."""

    results = {n: summarise(eps) for n, eps in run["episodes"].items()}
    add_changes(results)
    per = {n: [e["A8"] for e in eps] for n, eps in run["episodes"].items()}
    st = stats.terrain_summary(per, np.random.default_rng(seed), agg=agg)
    for n, r in results.items():
        s = st[n]
        r.update(per_terrain=s["per_terrain"], A8_ci=s["A8_ci"], change_vs_passive=s.get("change_vs_passive"),
                 gap_closed=s.get("gap_closed"))
        if "gap_closed_reason" in s:
            r["gap_closed_reason"] = s["gap_closed_reason"]
        r.pop("A8_per_episode", None)  # (= per_terrain)
        if n in run.get("obs_modes", {}):
            r["obs_mode"] = run["obs_modes"][n]  # the observation (track) the controller ran on
        if n in run.get("described", {}):
            r["controller"] = run["described"][n]
        if n in run.get("compute", {}):
            r["compute_ms"] = compute_stats(*run["compute"][n])
    return results
