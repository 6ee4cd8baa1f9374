"""The yardsticks: passive / classic laws / clipped_lqr / mpc / non-causal bound, per terrain.

    python benchmarks/yardsticks.py [--axle front,both] [--episodes 4] [--seed0 10000]
        [--horizon 3] [--bound-seconds 60] [--episode-s 30] [--json PATH]

Units: A(8) in m/s^2 (4 h exposure), changes in %, gap closed as a fraction, times in s.

For each axle set-up (unloaded, 5 km/h, the "state" (oracle) track, default actuator lag):

* ``passive``, ``skyhook``, ``add``, ``mixed``, ``clipped_lqr`` and ``mpc`` (:mod:`torsioride_env.control.mpc`,
  horizon ``--horizon``) are run with ``agents.evaluation.episodes.run_episodes`` on the terrain seeds
  ``seed0 + k``;
* ``bound`` (:mod:`agents.evaluation.bound`): the best non-causal applied-damping schedule found on each
  terrain (L-BFGS-B from the passive and from clipped_lqr's applied schedule, ``--bound-seconds``
  per start), on the environment's exact discrete model with the actuator lag relaxed (a lower
  estimate for every causal controller on that model, see agents/evaluation/bound.py);
  ``bound_replay_lag0`` is that schedule replayed in the environment without lag (it must equal
  ``bound``), ``bound_replay`` its lag-inverted actions in the default environment;
* statistics (:mod:`agents.evaluation.stats`): mean A(8) with its 95 % bootstrap interval over the terrains,
  the paired change against passive and the fraction of the passive -> bound gap closed.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import sys
import time

import numpy as np

LAWS = ("passive", "skyhook", "add", "mixed", "clipped_lqr")


def _a8(res) -> list:
    return [e["A8"] for e in res["episodes"]]


def run_axle(axle: str, seeds: list, horizon: int | None, bound_seconds: float, episode_s: float, log=print) -> dict:
    import gymnasium as gym

    import torsioride_env  # noqa: F401
    from agents.evaluation import bound as B
    from agents.evaluation.episodes import run_episodes, with_time_limit
    from torsioride_env.control.mpc import SemiActiveMPC
    from torsioride_env.control.registry import make_controller

    horizon = None if horizon is None else int(horizon)
    kw = with_time_limit(dict(axle=axle, obs_mode="state", episode_s=episode_s))
    env = gym.make("TorsioRide-v0", **kw)
    per, secs = {}, {}
    for name in LAWS:
        t0 = time.perf_counter()
        per[name] = _a8(run_episodes(make_controller(name, env), kw, seeds))
        secs[name] = time.perf_counter() - t0
        log(f"  {name:<18} A8 {np.round(per[name], 4).tolist()}  ({secs[name]:.1f} s)")
    t0 = time.perf_counter()
    mpc = SemiActiveMPC(env, horizon=horizon, lag=False)
    per["mpc"] = _a8(run_episodes(mpc, kw, seeds))
    secs["mpc"] = time.perf_counter() - t0
    log(f"  {'mpc N=%d' % mpc.horizon:<18} A8 {np.round(per['mpc'], 4).tolist()}  ({secs['mpc']:.1f} s, "
        f"{1e3 * mpc.time_per_step():.2f} ms per vehicle step)")
    bounds, acts, acts0, rec = [], [], [], []
    t0 = time.perf_counter()
    lm, le = B.lag_constants(env.unwrapped.config)
    for s in seeds:
        P, face = B.problem_from_env(env, s)
        starts = {name: B.applied_damping(env, make_controller(name, env), s)[0] for name in ("passive", "clipped_lqr")}
        res = B.solve_bound(P, starts=starts, default_starts=False, time_limit=bound_seconds, maxiter=10000,
                            progress=log)
        bounds.append(res.A8)
        rec.append(res.as_dict())
        ct_nom = face.model.ct_bar[P.bars[::2]]
        acts.append(B.lagged_actions(res.ct, P.ct_min, P.ct_max, ct_nom, lm, le)[0])
        acts0.append(B.lagged_actions(res.ct, P.ct_min, P.ct_max, ct_nom, 0.0, 0.0)[0])
        log(f"  bound seed {s}: A8 {res.A8:.4f} (start {res.start}, {res.seconds:.0f} s, {res.lift_steps} lift-off steps)")
    secs["bound"] = time.perf_counter() - t0
    per["bound"] = bounds
    per["bound_replay_lag0"] = _a8(run_episodes(B.ScheduleController(np.array(acts0)), dict(kw, actuator_lag=0.0), seeds))
    per["bound_replay"] = _a8(run_episodes(B.ScheduleController(np.array(acts)), kw, seeds))
    return {"per_terrain": per, "seconds": secs, "bound_runs": rec, "mpc": mpc.describe()}


def report(axle: str, out: dict, rng) -> dict:
    from agents.evaluation import stats

    per = out["per_terrain"]
    summ = stats.terrain_summary(per, rng, passive="passive", bound="bound")
    head = f"{'controller':<18}{'A(8) mean [95 % CI]':>30}{'change vs passive % [CI]':>30}{'gap closed [CI]':>26}"
    print(f"\n=== {axle}: {len(per['passive'])} terrains (state track, oracle) ===")
    print(head)
    print("-" * len(head))

    def ci(v, f):
        return "n/a" if v is None else f"[{v[0]:{f}}, {v[1]:{f}}]"

    for name, r in summ.items():
        ch, gc = r.get("change_vs_passive"), r.get("gap_closed")
        print(f"{name:<18}{r['A8']:>10.4f} {ci(r['A8_ci'], '.4f'):>19}"
              f"{ch['mean']:>+10.2f} {ci(ch['ci'], '+.2f'):>19}{gc['mean']:>8.3f} {ci(gc['ci'], '.3f'):>17}")
    worst = max(np.array(per["bound"]) - np.minimum.reduce([np.array(per[n]) for n in LAWS + ("mpc",)]))
    print(f"bound - best causal controller, worst terrain: {worst:+.4f} m/s^2 (<= 0: bound below all)")
    print("times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in out["seconds"].items()))
    return summ


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--axle", default="front,both")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--seed0", type=int, default=10000)
    ap.add_argument("--horizon", type=int, default=None, help="MPC horizon (default torsioride_env.control.mpc.HORIZONS of the set-up)")
    ap.add_argument("--bound-seconds", type=float, default=60.0, help="L-BFGS-B time per start and terrain")
    ap.add_argument("--episode-s", type=float, default=30.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    seeds = [args.seed0 + k for k in range(args.episodes)]
    rng = np.random.default_rng(12)
    result = {}
    for axle in args.axle.split(","):
        t0 = time.perf_counter()
        print(f"--- {axle}: terrains {seeds}", flush=True)
        out = run_axle(axle, seeds, args.horizon, args.bound_seconds, args.episode_s,
                       log=lambda s: print(s, flush=True))
        out["summary"] = report(axle, out, rng)
        out["wall_s"] = time.perf_counter() - t0
        print(f"wall time {axle}: {out['wall_s']:.0f} s", flush=True)
        result[axle] = out
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=1, default=float)
    return result


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    main()
