"""Bar travel and end-stop hits per controller, and what the end stops change in A(8).

    python benchmarks/end_stops.py [--axle both,front,rear] [--controller passive,clipped_lqr]
        [--episodes 16] [--seed 0] [--json PATH]

Every controller runs with ``agents.evaluation.episodes.run_episodes`` on the evaluation terrains
(seeds 10 000 + seed + k, as ``evaluate.py``) twice: with the end stops (the default,
``data/end_stops.toml``) and without (``end_stops=False``), on the same terrains.  Units: rotation
in rad (the chassis-side bar of each suspended link), A(8) in m/s^2 (4 h exposure), changes in %.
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


def run(axle: str, names: list[str], seeds: list[int]) -> dict:
    from agents.evaluation.episodes import make_vec_env, run_episodes, summarise
    from torsioride_env.control.registry import controller_obs_mode, make_controller

    out = {}
    for name in names:
        out[name] = {}
        for stops in (True, False):
            kw = {"axle": axle, "end_stops": stops}
            mode = controller_obs_mode(name)
            if mode is not None:
                kw["obs_mode"] = mode
            venv = make_vec_env(len(seeds), **kw)
            try:
                s = summarise(run_episodes(make_controller(name, venv), kw, seeds, venv=venv)["episodes"])
            finally:
                venv.close()
            out[name]["stops" if stops else "no_stops"] = {"A8": s["A8"], "A8_per_episode": s["A8_per_episode"],
                                                           "travel": s["travel"]}
        a, b = np.array(out[name]["stops"]["A8_per_episode"]), np.array(out[name]["no_stops"]["A8_per_episode"])
        out[name]["A8_change_by_stops_pct"] = {"mean": float(100 * (a.mean() / b.mean() - 1)),
                                               "per_terrain_min": float(100 * (a / b - 1).min()),
                                               "per_terrain_max": float(100 * (a / b - 1).max())}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--axle", default="both,front,rear")
    p.add_argument("--controller", default="passive,clipped_lqr")
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    from agents.evaluation.episodes import eval_seeds

    seeds = eval_seeds(a.episodes, a.seed)
    res = {}
    for axle in a.axle.split(","):
        t0 = time.time()
        res[axle] = run(axle, a.controller.split(","), seeds)
        print(f"axle={axle}: {a.episodes} terrains, {time.time() - t0:.0f} s", file=sys.stderr)
        for name, r in res[axle].items():
            for key in ("stops", "no_stops"):
                t = r[key]["travel"]
                per = "  ".join(f"{ax} rms {v['rms_rad']:.4f} peak {v['peak_rad']:.4f} hits {v['stop_hits']}"
                                for ax, v in t["per_axle"].items())
                print(f"{axle:5} {name:12} {key:8} A8 {r[key]['A8']:.4f}  rms {t['rms_rad']:.4f} peak "
                      f"{t['peak_rad']:.4f} hits {t['stop_hits']}  |  {per}")
            c = r["A8_change_by_stops_pct"]
            print(f"{axle:5} {name:12} A8 change by the stops: {c['mean']:+.3f} % (per terrain "
                  f"{c['per_terrain_min']:+.3f} .. {c['per_terrain_max']:+.3f} %)")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"results": res, "seeds": seeds}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
