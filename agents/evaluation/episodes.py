"""Running controllers on the fixed evaluation terrains and summarising the ride metrics.

Evaluation terrains: episode k uses terrain seed ``seed_base + k`` (default 10 000 + k,
:data:`torsioride_env.sb3.EVAL_SEED_BASE`); training only ever uses seeds below 10 000 and the
periodic EvalCallback of ``train.py`` uses 20 000 + k.  All episodes are stepped together in
the environment's native vector implementation (which reproduces single environments
exactly), one vehicle per terrain, so a run is deterministic.

Aggregation over episodes of equal length: rms values are combined as
``sqrt(mean(rms_k^2))`` (the rms over the concatenated record), a_v and A(8) likewise.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import torsioride_env  # noqa: F401  (registers the TorsioRide ids)
from torsioride_env import metrics
from torsioride_env.control.face import env_config
from torsioride_env.sb3 import EVAL_SEED_BASE

AXES = ("x", "y", "z", "roll", "pitch")
ENV_ID = "TorsioRide-v0"



def make_vec_env(num_envs: int, **env_kwargs):
    """The native vector environment (``vectorization_mode="vector_entry_point"``)."""
    import gymnasium as gym

    env_kwargs = with_time_limit(env_kwargs)
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **env_kwargs)


def with_time_limit(env_kwargs: dict) -> dict:
    """Add the matching ``max_episode_steps`` when ``episode_s`` / ``control_period`` are given
    (the registered limit, 3000, is that of the default 30 s / 10 ms)."""
    kw = dict(env_kwargs)
    if ("episode_s" in kw or "control_period" in kw) and "max_episode_steps" not in kw:
        kw["max_episode_steps"] = int(round(float(kw.get("episode_s", 30.0)) / float(kw.get("control_period", 0.01))))
    return kw


def _row(v, i):
    """Entry i of a vector-env info value (array, or dict of arrays)."""
    if isinstance(v, dict):
        return {k: float(np.asarray(x)[i]) for k, x in v.items() if not k.startswith("_")}
    return np.asarray(v)[i]


#: the per-step signals ``run_episodes(record_seat=True)`` keeps (info keys; (n, 5) each, ``ct_applied`` (n, links))
SIGNAL_KEYS = ("seat_acc", "seat_weighted", "seat_unweighted", "ct_applied")


def step_signals(infos: dict, n: int) -> dict:
    """The :data:`SIGNAL_KEYS` of this control instant that the environment reports, (n, k) copies."""
    return {k: np.asarray(infos[k], float).reshape(n, -1).copy() for k in SIGNAL_KEYS if k in infos}


def reset_with_seeds(venv, seeds):
    """``venv.reset`` giving vehicle i the terrain seed ``seeds[i]``: an int when the seeds are
    consecutive (Gymnasium's convention, vehicle i gets seed + i), else the list."""
    seeds = [int(s) for s in seeds]
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return venv.reset(seed=seeds[0])
    return venv.reset(seed=seeds)


def run_episodes(controller, env_kwargs: dict, seeds: list[int], record_seat: bool = False,
                 venv=None) -> dict:
    """Run ``controller`` for one episode on each terrain seed; return per-episode metrics."""
    n = len(seeds)
    own = venv is None
    if own:
        venv = make_vec_env(n, **env_kwargs)
    try:
        if hasattr(controller, "reset"):
            controller.reset()
        obs, _ = reset_with_seeds(venv, seeds)
        done = np.zeros(n, bool)
        final: list[dict | None] = [None] * n
        power_sq = np.zeros(n)
        power_sum = np.zeros(n)
        travel_sq = np.zeros(n)
        travel_max = np.zeros(n)
        links = env_config(venv).links  # (0-1 front, 2-3 rear)
        link_sq, link_max = np.zeros((n, len(links))), np.zeros((n, len(links)))
        steps = np.zeros(n)
        seat = [] if record_seat else None
        call_ms, call_cpu = [], []  # per call: wall (CPU) time of the controller / vehicles acted for, ms
        while not done.all():
            t0, c0 = time.perf_counter(), time.thread_time()
            act = controller(obs)
            call_cpu.append((time.thread_time() - c0) * 1e3 / n)
            call_ms.append((time.perf_counter() - t0) * 1e3 / n)
            obs, rew, term, trunc, infos = venv.step(act)
            live = ~done
            p = np.asarray(infos["damper_power"], float).reshape(n)  # W, all suspended links
            power_sq[live] += p[live] ** 2
            power_sum[live] += p[live]
            tr = np.abs(np.asarray(infos["bar_rot"], float).reshape(n, -1))  # rad, chassis-side bars
            travel_sq[live] += np.mean(tr ** 2, axis=1)[live]
            travel_max[live] = np.maximum(travel_max[live], tr.max(axis=1)[live])
            link_sq[live] += tr[live] ** 2
            link_max[live] = np.maximum(link_max[live], tr[live])
            steps[live] += 1
            if record_seat:
                seat.append(step_signals(infos, n))
            ended = (np.asarray(term) | np.asarray(trunc)) & live
            for i in np.flatnonzero(ended):
                final[i] = {"A8": float(_row(infos["A8"], i)), "a_v": float(_row(infos["a_v"], i)),
                            "weighted": _row(infos["rms_weighted"], i),
                            "unweighted": _row(infos["rms_unweighted"], i),
                            "terminated": bool(np.asarray(term)[i]),
                            "stop_hits": int(_row(infos["travel"], i)["stop_hits"]) if "travel" in infos else None,
                            "stop_hits_link": (np.asarray(infos["stop_hits_link"])[i].tolist()
                                               if "stop_hits_link" in infos else None)}
                final[i].update(_objectives(infos, i))
            done |= ended
    finally:
        if own:
            venv.close()
    st = np.maximum(steps, 1)
    for i in range(n):
        final[i]["seed"] = int(seeds[i])
        final[i]["steps"] = int(steps[i])
        final[i]["damper_power_rms"] = float(np.sqrt(power_sq[i] / st[i]))
        final[i]["damper_power_mean"] = float(power_sum[i] / st[i])
        final[i]["travel_rms"] = float(np.sqrt(travel_sq[i] / st[i]))
        final[i]["travel_max"] = float(travel_max[i])
        final[i]["travel_axle"] = _per_axle(links, link_sq[i] / st[i], link_max[i], final[i].pop("stop_hits_link"))
        if "energy" in final[i]:
            final[i]["energy"]["damper_power_rms_W"] = final[i]["damper_power_rms"]
    out = {"episodes": final, "call_ms": np.asarray(call_ms), "call_cpu_ms": np.asarray(call_cpu)}
    if record_seat and seat:
        # (n, T, k) per signal; equal-length episodes (the evaluation's); "seat" = the raw seat_acc
        out["signals"] = {k: np.stack([s[k] for s in seat], axis=1) for k in seat[0]}
        out["seat"] = out["signals"]["seat_acc"]
    return out


def compute_stats(call_ms, call_cpu_ms=None) -> dict | None:
    """``compute_ms`` of a controller: the wall time of one call divided by the vehicles it acted
    for (ms per vehicle and control step, one process, one thread), mean and 99th percentile over
    the calls; ``cpu_mean`` / ``cpu_p99``: the same with the thread's CPU time (what the call cost
    the core it ran on, less sensitive to other processes sharing the cores)."""
    c = np.asarray(call_ms, float)
    if not c.size:
        return None
    out = {"mean": float(c.mean()), "p99": float(np.percentile(c, 99)), "calls": int(c.size)}
    if call_cpu_ms is not None and len(call_cpu_ms):
        u = np.asarray(call_cpu_ms, float)
        out.update(cpu_mean=float(u.mean()), cpu_p99=float(np.percentile(u, 99)))
    return out


#: the objective groups of the environment's episode-end info (torsioride_env.metrics)
OBJECTIVE_INFO = ("road_holding", "roll", "energy")


def _objectives(infos: dict, i: int) -> dict:
    """Vehicle i's episode-end objectives (road holding, roll, energy; the episode cost when the
    environment has a cost: ``cost`` {"name", "limit", "episode_cost"})."""
    out = {g: _row(infos[g], i) for g in OBJECTIVE_INFO if g in infos}
    if "episode_cost" in infos:
        out["episode_cost"] = float(np.asarray(infos["episode_cost"])[i])
    return out


def _objective_summary(episodes: list[dict]) -> dict:
    """The objectives over the episodes: rms values as the rms over the episodes, peaks as the
    largest, shares and means as the mean (:mod:`torsioride_env.metrics` names); None without data."""
    def q(vals):
        return float(np.sqrt(np.mean(np.square(vals))))

    if any(g not in e for e in episodes for g in OBJECTIVE_INFO):
        return {"road_holding": None, "roll": None, "energy": None}
    rh = [e["road_holding"] for e in episodes]
    ro = [e["roll"] for e in episodes]
    en = [e["energy"] for e in episodes]
    out = {"road_holding": {"dlc_rms": q([r["dlc_rms"] for r in rh]), "dlc_peak": max(r["dlc_peak"] for r in rh),
                            "lift_off_share": float(np.mean([r["lift_off_share"] for r in rh]))},
           "roll": {"angle_rms_rad": q([r["angle_rms_rad"] for r in ro]),
                    "angle_peak_rad": max(r["angle_peak_rad"] for r in ro),
                    "ltr_peak": max(r["ltr_peak"] for r in ro), "ltr_rms": q([r["ltr_rms"] for r in ro])},
           "energy": {"damper_power_mean_W": float(np.mean([r["damper_power_mean_W"] for r in en])),
                      "damper_energy_J": float(np.mean([r["damper_energy_J"] for r in en]))}}
    if all(r.get("damper_power_rms_W") is not None for r in en):
        out["energy"]["damper_power_rms_W"] = q([r["damper_power_rms_W"] for r in en])
    return out


def cost_summary(episodes: list[dict], cost: str, limit: float) -> dict | None:
    """Episode costs of a constrained evaluation: mean and largest over the episodes and whether
    every episode kept the limit (cost 0); None when the episodes carry no cost."""
    c = [e.get("episode_cost") for e in episodes]
    if any(v is None for v in c):
        return None
    return {"name": cost, "limit": float(limit), "episode_cost_mean": float(np.mean(c)),
            "episode_cost_max": float(max(c)), "kept": bool(max(c) == 0.0), "episodes_kept": int(sum(v == 0.0 for v in c))}


def _per_axle(links, ms, peak, hits) -> dict:
    """Travel of one episode per suspended axle: mean square, peak (rad, chassis-side bars) and
    end-stop hits (both bars of each link; None if the env does not report them)."""
    out = {}
    for axle, lk in (("front", (0, 1)), ("rear", (2, 3))):
        idx = [k for k, link in enumerate(links) if link in lk]
        if idx:
            out[axle] = {"ms": float(np.mean(ms[idx])), "peak_rad": float(np.max(peak[idx])),
                         "stop_hits": None if hits is None else int(sum(hits[k] for k in idx))}
    return out


def _travel(episodes: list[dict]) -> dict:
    """``travel`` of a summary: rms (over the episodes, as the other rms values) and peak bar rotation
    (rad, the chassis-side bar of each suspended link) and the end-stop hits (all suspended bars,
    summed over the episodes), in total and per axle; None for episodes without travel data."""
    def hits(vals):
        return None if any(v is None for v in vals) else int(sum(vals))

    if any(e.get("travel_rms") is None or "travel_axle" not in e for e in episodes):
        return None  # (episodes not from run_episodes, e.g. benchmarks/semi_active_bound.py)

    out = {"rms_rad": float(np.sqrt(np.mean([e["travel_rms"] ** 2 for e in episodes]))),
           "peak_rad": max(e["travel_max"] for e in episodes), "stop_hits": hits([e["stop_hits"] for e in episodes])}
    out["per_axle"] = {ax: {"rms_rad": float(np.sqrt(np.mean([e["travel_axle"][ax]["ms"] for e in episodes]))),
                            "peak_rad": max(e["travel_axle"][ax]["peak_rad"] for e in episodes),
                            "stop_hits": hits([e["travel_axle"][ax]["stop_hits"] for e in episodes])}
                       for ax in episodes[0]["travel_axle"]}
    return out


def summarise(episodes: list[dict]) -> dict:
    """Combine per-episode metrics (equal-length episodes) into one set of numbers."""
    def q(vals):
        vals = [v for v in vals if v is not None]
        return float(np.sqrt(np.mean(np.square(vals)))) if vals else None

    out = {
        "A8": q([e["A8"] for e in episodes]),
        "a_v": q([e["a_v"] for e in episodes]),
        "weighted": {a: q([e["weighted"][a] for e in episodes]) for a in AXES},
        "unweighted": {a: q([e["unweighted"][a] for e in episodes]) for a in AXES},
        "damper_power_rms": q([e["damper_power_rms"] for e in episodes]),
        "damper_power_mean": (float(np.mean([e["damper_power_mean"] for e in episodes]))
                              if episodes[0]["damper_power_mean"] is not None else None),
        "travel_rms": q([e["travel_rms"] for e in episodes]),
        "travel_max": (float(max(e["travel_max"] for e in episodes))
                       if episodes[0]["travel_max"] is not None else None),
        # bar travel (chassis-side bar of each suspended link, rad) and end-stop hits (all bars, summed)
        "travel": _travel(episodes),
        **_objective_summary(episodes),
        "A8_per_episode": [e["A8"] for e in episodes],
        "seeds": [e["seed"] for e in episodes],
    }
    return out


def eval_seeds(episodes: int, seed: int = 0) -> list[int]:
    """Evaluation terrain seeds: EVAL_SEED_BASE + seed + k, k < episodes."""
    return [EVAL_SEED_BASE + int(seed) + k for k in range(int(episodes))]


def add_changes(results: dict) -> None:
    """Add ``A8_change_pct`` (against passive) to every controller's summary."""
    ref = results.get("passive", {}).get("A8")
    for r in results.values():
        r["A8_change_pct"] = None if not ref else 100.0 * (r["A8"] - ref) / ref


def format_table(results: dict) -> str:
    """Plain-text table of the summaries (one row per controller)."""
    w = max([15] + [len(n) + 1 for n in results])  # (names may carry their track)
    head = (f"{'controller':<{w}}" + "".join(f"{'aw_' + a:>9}" for a in AXES) + f"{'a_v':>8}{'A(8)':>8}{'dA8 %':>8}"
            + f"{'P rms W':>10}{'trav rms':>10}{'ms/step':>9}{'p99 ms':>8}")
    lines = [head, "-" * len(head)]
    for name, r in results.items():
        ch = r.get("A8_change_pct")
        p = r.get("damper_power_rms")
        t = r.get("travel_rms")
        lines.append(f"{name:<{w}}" + "".join(f"{r['weighted'][a]:9.4f}" for a in AXES) + f"{r['a_v']:8.4f}{r['A8']:8.4f}"
                     + (f"{ch:+8.1f}" if ch is not None else f"{'':>8}")
                     + (f"{p:10.1f}" if p is not None else f"{'n/a':>10}")
                     + (f"{t:10.4f}" if t is not None else f"{'n/a':>10}")
                     + (f"{cm['mean']:9.3f}{cm['p99']:8.2f}" if (cm := r.get("compute_ms")) else f"{'':>17}"))
    lines.append("weighted rms: m/s^2 (x, y, z; Wd, Wd, Wk), rad/s^2 (roll, pitch; We); a_v, A(8) in m/s^2; "
                 "dA8 against passive; P rms: energy.damper_power_rms_W, trav rms: travel.rms_rad (rad); "
                 "ms/step: controller time per vehicle and control step (mean, 99th percentile over the calls)")
    return "\n".join(lines)


#: the columns of :func:`format_objectives` (torsioride_env.metrics names)
OBJECTIVE_COLUMNS = ("road_holding.dlc_rms", "road_holding.dlc_peak", "road_holding.lift_off_share",
                     "roll.angle_rms_rad", "roll.ltr_rms", "roll.ltr_peak", "travel.rms_rad", "travel.peak_rad",
                     "energy.damper_power_mean_W", "energy.damper_energy_J")


def format_objectives(results: dict) -> str:
    """Plain-text table of road holding, roll, travel and energy per controller (the
    :mod:`torsioride_env.metrics` labels and units; episode cost and limit when evaluated with one)."""
    w = max([15] + [len(n) + 1 for n in results])
    cols = [metrics.BY_NAME[m] for m in OBJECTIVE_COLUMNS]
    head = f"{'controller':<{w}}" + "".join(f"{m.short:>10}" for m in cols)
    units = f"{'':<{w}}" + "".join(f"{'[' + m.unit + ']':>10}" for m in cols)
    cost = any(r.get("cost") for r in results.values())
    if cost:
        head += f"{'cost':>10}{'kept':>6}"
    lines = [head, units, "-" * len(head)]
    for name, r in results.items():
        line = f"{name:<{w}}"
        for m in cols:
            v = metrics.lookup(r, m.name)
            line += f"{'n/a':>10}" if v is None else (f"{v:10.0f}" if m.unit in ("W", "J") else f"{v:10.4f}")
        c = r.get("cost")
        if cost:
            line += f"{'n/a':>10}{'':>6}" if not c else f"{c['episode_cost_mean']:10.4g}{'yes' if c['kept'] else 'no':>6}"
        lines.append(line)
    if cost:
        c = next(r["cost"] for r in results.values() if r.get("cost"))
        lines.append(f"cost {c['name']} over the limit {c['limit']:g}: mean episode cost (sum of the per-step "
                     "excess); kept: every episode's cost is 0")
    return "\n".join(lines)


def policy_label(args, taken=()) -> str:
    """The name of an evaluated agent: ``--label``, else what it is: ``pretrained:FOLDER`` for a
    shipped agent (``pretrained[:VARIANT]`` -> ``pretrained:AXLE_LOAD[_VARIANT]``), else the run
    folder's name (of a ``.zip``: its folder's); prefixed ``policy:`` if a built-in has that name."""
    if args.label:
        return args.label
    spec = str(args.policy)
    if spec == "pretrained" or spec.startswith("pretrained:"):
        variant = spec.partition(":")[2]
        label = f"pretrained:{args.axle}_{args.load}" + (f"_{variant}" if variant else "")
    else:
        p = Path(spec)
        label = (p.parent.name if p.suffix == ".zip" else p.name) or spec
    return f"policy:{label}" if label in taken else label


def relabel(run: dict, old: str, new: str) -> None:
    """Rename controller ``old`` to ``new`` in every per-controller block of a run, in place (order kept)."""
    for k, v in run.items():
        if isinstance(v, dict) and old in v:
            run[k] = {(new if n == old else n): x for n, x in v.items()}
