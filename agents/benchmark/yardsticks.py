"""The yardsticks inside ``evaluate.py``: tracks, the non-causal bound per terrain,
the passive -> bound gap closed, the paired comparisons of the MPC.

Units: A(8) in m/s^2 (4 h exposure), changes in %, gap closed as a fraction, times in s.

* Tracks: ``sensors`` (realistic: the sensor set with noise, bias and delay, default) and
  ``state`` (the *oracle*: every model coordinate, exact).  Every controller runs on the
  evaluation track except ``clipped_lqr`` (always the oracle state) and ``lqg`` (always sensors);
  tables label each row with its track.
* ``bound``: on each terrain, the best *commanded* damping schedule found by L-BFGS-B on the env's
  exact discrete model with its actuator lag (:func:`agents.evaluation.bound.solve_commands`), started from
  the realised commands of the best causal controller of this evaluation on that terrain and from
  the constant command of ``best_constant`` (the constant damping with the lowest
  frequency-domain A(8); it reaches far deeper optima than the nominal, passive, command); each
  start stops on an iteration count or a convergence test (never on time), so the bound does
  not depend on how fast the machine runs;
  terrains are solved in parallel processes (``workers``).  The reported A(8) is the schedule
  replayed through the environment.  The descent is monotone on the model, which is the env's to
  rounding, so the bound is below every causal controller on every terrain; should the replay of
  the optimised schedule not be (the env has physics the model lacks), the best start's own A(8) is
  kept (a schedule that was found) and counted in ``bound_fallbacks``.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import torsioride_env  # noqa: F401  (registers the TorsioRide ids)
from agents.evaluation import bound as B
from agents.evaluation import stats
from agents.evaluation.bound import COMMAND_MAXITER, COMMAND_RTOL, CONVERGED_RTOL, ScheduleController
from agents.evaluation.episodes import run_episodes, with_time_limit
from torsioride_env.control.registry import make_controller

#: causal controllers whose realised schedules start the bound, per terrain (best first)
BOUND_STARTS = 1


def track_label(mode: str | None) -> str:
    return {"state": "state (oracle)", "bound": "non-causal"}.get(mode, "sensors")


class Recorder:
    """Wraps a controller and records its actions (the realised command schedule, (N, K, nl))."""

    def __init__(self, ctrl):
        self.ctrl = ctrl
        self.name = getattr(ctrl, "name", "controller")
        self.obs_mode = getattr(ctrl, "obs_mode", None)
        self.actions = []

    def reset(self):
        if hasattr(self.ctrl, "reset"):
            self.ctrl.reset()
        self.actions = []

    def __call__(self, obs):
        a = self.ctrl(obs)
        self.actions.append(np.array(a, dtype=np.float32, copy=True))
        return a

    def describe(self):
        return self.ctrl.describe()

    def schedule(self) -> np.ndarray:
        return np.stack(self.actions, axis=-2)  # (N, K, nl)


def _bound_one(job):
    """One terrain (a worker process): (seed, A8 of the model, commands as actions (K, nl), report,
    commanded damping (K, nl))."""
    import gymnasium as gym
    from threadpoolctl import threadpool_limits

    env_kw, seed, starts, maxiter, const = job
    with threadpool_limits(limits=1, user_api="blas"):
        env = gym.make("TorsioRide-v0", **dict(env_kw, obs_mode="state"))
        u = env.unwrapped
        P, _ = B.problem_from_env(env, seed)
        cmds = {name: u.action_to_ct(a) for name, a in starts.items()}
        cmds["best_constant"] = np.tile(u.action_to_ct(const), (P.K, 1))
        res = B.solve_commands(P, cmds, u.ct_nominal, u.config.lag_weights, maxiter=maxiter)
        env.close()
    return seed, res["A8"], u.ct_to_action(res["cmd"]), {"start": res["start"], "starts": res["starts"]}, res["cmd"]


def best_constant_action(env_kw: dict, schedules: dict) -> np.ndarray:
    """The constant action of ``best_constant`` (n_links,): from its recorded schedule if it was
    evaluated, else built for the set-up (torsioride_env.control.best_constant.best_constant)."""
    if "best_constant" in schedules:
        return np.asarray(schedules["best_constant"], np.float32)[0, 0].copy()
    import gymnasium as gym

    env = gym.make("TorsioRide-v0", **dict(env_kw, obs_mode="state"))
    try:
        return np.asarray(make_controller("best_constant", env).action, np.float32).copy()
    finally:
        env.close()


def run_bound(env_kw: dict, seeds: list, per_terrain: dict, schedules: dict, maxiter: int | None = None,
              workers: int | None = None, log=print) -> dict:
    """The bound on every terrain (module docstring).  ``per_terrain``: {controller: A8 per seed};
    ``schedules``: {controller: actions (N, K, nl)} of the causal controllers; ``maxiter``: the
    iteration cap per start (default :data:`agents.evaluation.bound.COMMAND_MAXITER`).  Returns
    ``{"per_terrain", "model_A8", "runs", "convergence", "fallbacks", "seconds", "replay_A8",
    "actions", "cmd"}`` (``actions`` / ``cmd``: the commanded schedules (N, K, nl), env actions and
    N m s/rad; ``convergence``: per terrain the record of its best start)."""

    t0 = time.perf_counter()
    names = [n for n in schedules if n in per_terrain]
    A = np.array([per_terrain[n] for n in names])  # (controllers, terrains)
    const = best_constant_action(env_kw, schedules)
    jobs = []
    for j, s in enumerate(seeds):
        order = np.argsort(A[:, j], kind="stable")[:BOUND_STARTS]
        jobs.append((env_kw, int(s), {names[i]: schedules[names[i]][j] for i in order},
                     int(maxiter or COMMAND_MAXITER), const))
    workers = workers or min(len(jobs), max(1, min(2, os.cpu_count() or 1)))
    log(f"bound: {len(jobs)} terrains, {workers} processes, starts from the best causal schedule of each terrain "
        f"and from best_constant's constant one; each stops at {int(maxiter or COMMAND_MAXITER)} iterations or a "
        f"relative change <= {COMMAND_RTOL:g} over 10 iterations")
    out = {}
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            for r in ex.map(_bound_one, jobs):
                out[r[0]] = r
                log(f"  bound terrain {r[0]}: model A8 {r[1]:.4f} (start {r[3]['start']})")
    else:
        for job in jobs:
            r = _bound_one(job)
            out[r[0]] = r
            log(f"  bound terrain {r[0]}: model A8 {r[1]:.4f} (start {r[3]['start']})")
    acts = np.array([out[int(s)][2] for s in seeds])
    replay_eps = run_episodes(ScheduleController(acts), env_kw, seeds)["episodes"]
    replay = [e["A8"] for e in replay_eps]
    best_causal = A.min(axis=0)
    final, fallbacks = [], 0
    for j, s in enumerate(seeds):
        if replay[j] <= best_causal[j]:
            final.append(float(replay[j]))
        else:
            final.append(float(best_causal[j]))
            fallbacks += 1
    conv = []
    for s in seeds:
        rec = out[int(s)][3]
        b = rec["starts"][rec["start"]]
        conv.append({"seed": int(s), "start": rec["start"], "iterations": b["iterations"], "pg_norm": b["pg_norm"],
                     "last10_rel": b["last10_rel"], "converged": b["converged"]})
    return {"per_terrain": final, "replay_A8": [float(v) for v in replay], "model_A8": [out[int(s)][1] for s in seeds],
            "replay_episodes": replay_eps, "best_causal": [names[i] for i in A.argmin(axis=0)],
            "runs": {str(s): out[int(s)][3] for s in seeds}, "convergence": conv,
            "converged_rtol": CONVERGED_RTOL, "all_converged": all(c["converged"] for c in conv),
            "fallbacks": fallbacks, "seconds": time.perf_counter() - t0, "actions": acts,
            "cmd": np.array([out[int(s)][4] for s in seeds])}


def yardstick_table(results: dict, tracks: dict, rng) -> tuple[str, dict]:
    """Table (text) and JSON block of every controller: mean A(8) [95 % CI], paired change against
    passive [CI], gap closed [CI] (with a bound), and the paired changes of ``mpc``, ``nmpc`` and
    ``nmpc_preview`` against ``lqg`` and ``clipped_lqr`` (and of ``nmpc_preview`` against ``nmpc``)."""

    per = {n: r.get("per_terrain", r.get("A8_per_episode")) for n, r in results.items()}
    has_bound = "bound" in per
    summ = stats.terrain_summary(per, rng, passive="passive", bound="bound" if has_bound else None, agg="rms")
    cmp_ = {}
    for name in ("mpc", "nmpc", "nmpc_preview"):
        if name not in per:
            continue
        for ref in ("lqg", "clipped_lqr") + (("nmpc",) if name == "nmpc_preview" else ()):
            if ref in per:
                ch = stats.paired_change(per[name], per[ref], rng)
                cmp_[f"{name}_vs_{ref}"] = {"mean": ch["mean"], "ci": ch["ci"]}

    def ci(v, f):
        return "n/a" if v is None else f"[{v[0]:{f}}, {v[1]:{f}}]"

    head = f"{'controller':<28}{'A(8) mean [95 % CI]':>28}{'vs passive % [CI]':>26}{'gap closed [CI]':>24}"
    lines = [head, "-" * len(head)]
    for n, r in summ.items():
        ch, gc = r.get("change_vs_passive"), r.get("gap_closed")
        label = f"{n} [{track_label(tracks.get(n))}]"
        lines.append(f"{label:<28}{r['A8']:>9.4f} {ci(r['A8_ci'], '.4f'):>18}"
                     + (f"{ch['mean']:>+8.2f} {ci(ch['ci'], '+.2f'):>17}" if ch else f"{'':>26}")
                     + (f"{gc['mean']:>7.3f} {ci(gc['ci'], '.3f'):>16}" if gc else f"{'':>24}"))
    for k, v in cmp_.items():
        lines.append(f"{k}: paired change {v['mean']:+.2f} % {ci(v['ci'], '+.2f')}")
    lines.append("95 % bootstrap intervals over the terrains (paired for the changes); gap closed: passive = 0, "
                 "bound = 1" if has_bound else "95 % bootstrap intervals over the terrains (paired for the changes)")
    return "\n".join(lines), {"summary": summ, "comparisons": cmp_}


def add_bound(run: dict, base: dict, obs: str, seeds: list, maxiter: int | None, log) -> dict:
    """Run the bound (:func:`run_bound`) on the terrains of ``run`` (:func:`agents.benchmark.suites.run_controllers`
    with ``record_schedules``) and add it as the controller ``bound``: its episodes are the replays
    of its schedules through the environment (on a terrain where the search found nothing better
    than the best causal schedule, that controller's episode: the best schedule found is then that
    one).  Returns the bound's search record (for the JSON)."""

    per = {n: [e["A8"] for e in eps] for n, eps in run["episodes"].items()}
    b = run_bound(with_time_limit(dict(base, obs_mode=obs)), seeds, per, run["schedules"], maxiter=maxiter, log=log)
    eps = []
    for j, e in enumerate(b.pop("replay_episodes")):
        if b["replay_A8"][j] <= b["per_terrain"][j]:
            eps.append(e)
        else:  # (fallback: the best causal controller's episode on that terrain)
            eps.append(run["episodes"][b["best_causal"][j]][j])
    run["episodes"]["bound"] = eps
    run["described"]["bound"] = {"name": "bound", "obs_mode": None, "non_causal": True}
    run.setdefault("obs_modes", {})["bound"] = "bound"
    if run.get("meta"):  # (the files of agents/evaluation/outputs.py: the bound ran on the evaluation's set-up)
        run["meta"]["bound"] = dict(run["meta"].get("passive") or next(iter(run["meta"].values())))
    return b


def yardstick_report(results: dict, tracks: dict, config: dict, obs: str, format_table) -> str:
    """The evaluation's tables (rows labelled with their track) and its JSON additions: per
    controller ``track`` and ``gap_closed``, in ``config`` the track ``obs`` and the MPC's paired
    ``comparisons``."""
    txt = format_table({f"{n} [{track_label(tracks.get(n))}]": r for n, r in results.items() if n != "bound"})
    ytab, yjson = yardstick_table(results, tracks, np.random.default_rng(12))
    for n, r in results.items():  # (gap_closed: agents.benchmark.suites.controller_results, the same statistic)
        r["track"] = tracks.get(n)
    config["obs"] = obs
    config["comparisons"] = yjson["comparisons"]
    return txt + "\n" + ytab
