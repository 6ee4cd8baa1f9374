"""Time of one forward + adjoint sweep of the horizon model (torsioride_env.control.horizon).

    python benchmarks/horizon_speed.py [--axle both] [--repeats 200]

For nmpc's horizon (the shipped setting of the set-up) and for the bound's whole 30 s episode,
compiled kernel and numpy path: ms per cost + gradient evaluation (median over repeats, one
process, one BLAS thread), and the largest relative difference of the two paths' gradients.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits


def _time(f, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--axle", default="both")
    ap.add_argument("--repeats", type=int, default=200)
    a = ap.parse_args(argv)
    import gymnasium as gym

    import torsioride_env  # noqa: F401
    from agents import bound as B
    from torsioride_env.control import horizon as hz
    from torsioride_env.control.nmpc import SETTINGS

    with threadpool_limits(limits=1, user_api="blas"):
        env = gym.make("TorsioRide-v0", axle=a.axle, obs_mode="state")
        u = env.unwrapped
        P, _ = B.problem_from_env(env, 20000)
        m, inp, x0 = B.horizon_problem(P)
        rng = np.random.default_rng(0)
        cmd = P.ct_min + rng.uniform(0.0, 1.0, (P.K, P.nl)) * (P.ct_max - P.ct_min)
        lag = u.config.lag_weights
        H = SETTINGS[a.axle][0]
        print(f"axle {a.axle}: reduced state {m.ns} of {P.d.ns}, {P.nb} bars, {P.n_sub} internal steps per control step")
        for label, K in ((f"nmpc horizon H = {H}", H), (f"bound episode K = {P.K}", P.K)):
            sub = tuple(x[:K * P.n_sub] for x in inp)
            c = cmd[:K]
            rep = a.repeats if K < 1000 else max(3, a.repeats // 40)
            out = {}
            for kern in ([True] if hz.HAVE_KERNEL else []) + [False]:
                f = lambda: hz.cost_grad(m, sub, x0, c, u.ct_nominal, P.ct_min, lag, P.n_sub, kernel=kern)  # noqa: E731
                out[kern] = (_time(f, rep if kern else max(3, rep // 10)), f()[1])
            line = f"  {label}: " + ", ".join(f"{'kernel' if k else 'numpy'} {v[0]:.3f} ms" for k, v in out.items())
            if True in out:
                g1, g0 = out[True][1], out[False][1]
                line += f"; gradient difference {np.abs(g1 - g0).max() / np.abs(g0).max():.1e} (relative)"
            print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
