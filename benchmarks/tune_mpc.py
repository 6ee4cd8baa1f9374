"""Choose ``torsioride_env.control.mpc.HORIZON``: the semi-active MPC over a horizon grid, against its N = 1 form.

    python benchmarks/tune_mpc.py [--axle front,rear,both] [--track sensors,state]
        [--horizon 1 2 3 5] [--episodes 4] [--seed0 20000] [--json PATH]

Runs ``torsioride_env.control.mpc.SemiActiveMPC(env, horizon=N)`` (the shipped controller) and the law it extends
(``lqg`` on the sensors track, ``clipped_lqr`` on the oracle state track; N = 1 is that law) in
the native vector env on the TUNING terrains ``seed0 .. seed0 + episodes - 1`` (default
20000-20003; the evaluation terrains of evaluate.py are 10000 + k, never used here), and prints
A(8) (m/s^2, rms over the episodes) and its change against the law for every horizon (control
steps of 10 ms).  The best horizon per set-up and track is the one with the lowest A(8); a tie
goes to the shorter horizon.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from agents.evaluation.episodes import make_vec_env, run_episodes, summarise
from torsioride_env.control.mpc import HORIZON, HORIZONS, SemiActiveMPC
from torsioride_env.control.registry import make_controller


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--axle", default="front,rear,both")
    ap.add_argument("--track", default="sensors,state")
    ap.add_argument("--load", default="unloaded")
    ap.add_argument("--horizon", type=int, nargs="+", default=[1, 2, 3, 5])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--seed0", type=int, default=20000, help="first tuning terrain seed (evaluation uses 10000+)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    if a.episodes < 1 or any(n < 1 for n in a.horizon):
        ap.error("need --episodes >= 1 and every --horizon >= 1")
    if a.seed0 <= 10000 + 1000:
        ap.error("--seed0 must stay clear of the evaluation terrains (10000 + k)")
    seeds = list(range(a.seed0, a.seed0 + a.episodes))
    out = {}
    for axle in a.axle.split(","):
        for track in a.track.split(","):
            t0 = time.time()
            law = "lqg" if track == "sensors" else "clipped_lqr"
            venv = make_vec_env(len(seeds), axle=axle, load=a.load, obs_mode=track)
            try:
                ref = summarise(run_episodes(make_controller(law, venv), {}, seeds, venv=venv)["episodes"])["A8"]
                rows = {}
                for n in a.horizon:
                    rows[n] = summarise(run_episodes(SemiActiveMPC(venv, horizon=n), {}, seeds, venv=venv)["episodes"])["A8"]
            finally:
                venv.close()
            best = min(sorted(rows), key=lambda n: (round(rows[n], 6), n))
            shipped = HORIZONS.get((axle, track), HORIZON)
            lines = [f"{axle}, {track} ({a.load}, seeds {seeds[0]}-{seeds[-1]}): {law} A8 {ref:.4f}; shipped horizon "
                     f"{shipped}; best {best} ({time.time() - t0:.0f} s)"]
            lines += [f"  N {n}  A8 {v:.4f}  ({100 * (v / ref - 1):+.3f} % vs {law})" + ("  <- best" * (n == best))
                      for n, v in rows.items()]
            print("\n".join(lines), flush=True)
            out[f"{axle}/{track}"] = {"law": law, "law_A8": ref, "A8": {str(n): v for n, v in rows.items()}, "best": best,
                                      "shipped": shipped}
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
