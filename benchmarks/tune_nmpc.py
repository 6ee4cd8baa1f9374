"""Tuning of ``nmpc`` (torsioride_env.control.nmpc) on the tuning terrains (seeds 20000+, never evaluated).

    python benchmarks/tune_nmpc.py --axle both --horizon 60 --iterations 15 [--preview] [--w-terminal 1.0]
        [--obs sensors] [--episode-s 10] [--seeds 20000,20001,20002,20003]

Prints the A(8) of the reference law (``lqg`` on sensors, ``clipped_lqr`` on state) and of the MPC
per terrain, the paired change (%), the MPC's time per vehicle and control step (ms, wall) and its
end-stop contacts and peak bar travel (rad).  One process, one BLAS thread.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--axle", default="both")
    ap.add_argument("--obs", default="sensors", choices=("sensors", "state"))
    ap.add_argument("--episode-s", type=float, default=10.0)
    ap.add_argument("--horizon", type=int, default=None, help="control steps (default: the shipped setting)")
    ap.add_argument("--iterations", type=int, default=None, help="L-BFGS-B iterations per control step")
    ap.add_argument("--w-terminal", type=float, default=None, help="weight of the LQR terminal cost")
    ap.add_argument("--preview", action="store_true", help="nmpc_preview")
    ap.add_argument("--seeds", default="20000,20001,20002,20003")
    a = ap.parse_args(argv)
    from torsioride_env.control.registry import make_controller
    from agents.evaluation.episodes import make_vec_env, run_episodes
    from torsioride_env.control.nmpc import NMPC

    seeds = [int(s) for s in a.seeds.split(",")]
    if min(seeds) < 20000:
        ap.error("tuning terrains are seeds >= 20000 (10000-10015 are the evaluation's)")
    kw = dict(axle=a.axle, obs_mode=a.obs, episode_s=a.episode_s)
    ref = "lqg" if a.obs == "sensors" else "clipped_lqr"
    with threadpool_limits(limits=1, user_api="blas"):
        venv = make_vec_env(len(seeds), **kw)
        r0 = run_episodes(make_controller(ref, venv), kw, seeds, venv=venv)["episodes"]
        c = NMPC(venv, horizon=a.horizon, iterations=a.iterations, preview=a.preview, w_terminal=a.w_terminal)
        t = time.perf_counter()
        r = run_episodes(c, kw, seeds, venv=venv)["episodes"]
        el = time.perf_counter() - t
    x, y = np.array([e["A8"] for e in r0]), np.array([e["A8"] for e in r])
    ch = 100 * (y / x - 1)
    d = c.describe()
    print(f"{a.axle} {a.obs} {d['name']} H={d['horizon_steps']} iterations={d['iterations']} "
          f"w_terminal={d['w_terminal']}: {ref} {np.round(x, 4).tolist()} nmpc {np.round(y, 4).tolist()} "
          f"change % {np.round(ch, 2).tolist()} mean {ch.mean():+.2f} %; "
          f"{1e3 * el / len(seeds) / r[0]['steps']:.2f} ms per vehicle-step; "
          f"stop hits {[e['stop_hits'] for e in r]}, peak travel {[round(e['travel_max'], 3) for e in r]} rad")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
