"""Choose ``torsioride_env.control.lqr.CLIPPED_LQR_RHO``: the clipped-optimal LQR law over an rho grid.

    python benchmarks/tune_clipped_rho.py [--axle front,rear,both] [--load unloaded]
        [--rho 1e-9 3e-9 1e-8 3e-8 1e-7] [--episodes 3] [--seed0 20000] [--json PATH]

Runs ``torsioride_env.control.lqr.ClippedLQR(env, rho)`` (the shipped controller, "state" observation)
and the passive suspension in the native vector env on the TUNING terrains ``seed0 .. seed0 +
episodes - 1`` (default 20000-20002; the evaluation terrains of evaluate.py are 10000 + k, never
used here) and prints A(8) (m/s^2, rms over the episodes) and its change against passive for
every rho (1/(N m)^2 per bar torque).  The best rho per set-up is the one with the lowest A(8).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from agents.evaluation.episodes import make_vec_env, run_episodes, summarise
from torsioride_env.control.laws import passive
from torsioride_env.control.lqr import CLIPPED_LQR_RHO, ClippedLQR


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--axle", default="front,rear,both")
    ap.add_argument("--load", default="unloaded")
    ap.add_argument("--rho", type=float, nargs="+", default=[1e-9, 3e-9, 1e-8, 3e-8, 1e-7])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed0", type=int, default=20000, help="first tuning terrain seed (evaluation uses 10000+)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    if a.episodes < 1 or any(r <= 0 for r in a.rho):
        ap.error("need --episodes >= 1 and every --rho > 0")
    if a.seed0 <= 10000 + 1000:
        ap.error("--seed0 must stay clear of the evaluation terrains (10000 + k)")
    seeds = list(range(a.seed0, a.seed0 + a.episodes))
    out = {}
    for axle in a.axle.split(","):
        t0 = time.time()
        venv = make_vec_env(len(seeds), axle=axle, load=a.load, obs_mode="state")
        try:
            ref = summarise(run_episodes(passive(venv), {}, seeds, venv=venv)["episodes"])["A8"]
            rows = {}
            for rho in a.rho:
                rows[rho] = summarise(run_episodes(ClippedLQR(venv, rho), {}, seeds, venv=venv)["episodes"])["A8"]
        finally:
            venv.close()
        best = min(rows, key=rows.get)
        print(f"{axle} ({a.load}, seeds {seeds[0]}-{seeds[-1]}): passive A8 {ref:.4f}; shipped rho "
              f"{CLIPPED_LQR_RHO[axle]:.0e}; best rho {best:.0e} ({time.time() - t0:.0f} s)")
        for rho, v in rows.items():
            print(f"  rho {rho:.0e}  A8 {v:.4f}  ({100 * (v / ref - 1):+.2f} %)" + ("  <- best" if rho == best else ""))
        out[axle] = {"passive_A8": ref, "A8": {f"{r:.0e}": v for r, v in rows.items()}, "best_rho": best}
        sys.stdout.flush()
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
