"""Control steps per second of TorsioRide-v0 (single and batched) and of CartPole-v1, same run.

    python benchmarks/throughput.py [--json PATH] [--seconds S] [--repeat K] [--axle both] [--numpy]

Single environments are created with ``gym.make`` (TimeLimit, order enforcing and passive checker
wrappers, like CartPole-v1) and stepped with a fixed action (seeded; the step's cost does not depend
on the action: nothing is cached).  Only ``step`` calls are timed, in chunks of up to 100 steps
that end with the episode; resets are done outside the timed chunks, for CartPole (every ~10
steps with a fixed action) as for TorsioRide (every 3000 steps).  The batched figure counts the
control steps of all vehicles together, at most 2900 steps per window (no autoreset inside).
Each figure is the best of ``--repeat`` windows of ``--seconds`` (CartPole and the single
environment alternate), which makes the comparison robust to a noisy (virtual) machine."""

import os

# BLAS threading: the products here are small (<= 1024 x 130 by 130 x 200); on a 2-core machine
# multi-threaded OpenBLAS made the N = 1024 batch ~5x slower (threads contend with the Python
# thread).  Run single-threaded unless the caller set it; must precede the numpy import.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import time

import numpy as np
import gymnasium as gym

import torsioride_env  # noqa: F401  (registers TorsioRide-v0)


def _time_single(env, seconds, n_min=200):
    """Steps per second of one (already reset) environment over ``seconds`` of step calls."""
    a = env.action_space.sample()
    n, total = 0, 0.0
    while total < seconds or n < n_min:
        done = False
        t0 = time.perf_counter()
        for _ in range(100):
            _, _, te, tr, _ = env.step(a)
            n += 1
            if te or tr:
                done = True
                break
        total += time.perf_counter() - t0
        if done:
            env.reset()
    return n / total


def _time_vector(venv, seconds, max_steps):
    """Vehicle-steps per second of a (reset) vector env: one window of at most max_steps steps."""
    a = np.asarray(venv.action_space.sample())
    n, t0 = 0, time.perf_counter()
    while True:
        venv.step(a)
        n += 1
        dt = time.perf_counter() - t0
        if (dt >= seconds and n >= 5) or n >= max_steps:
            return n * venv.num_envs / dt, n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    ap.add_argument("--seconds", type=float, default=2.0, help="timing duration of one window (s)")
    ap.add_argument("--repeat", type=int, default=3, help="windows per figure; the best is reported")
    ap.add_argument("--axle", default="both")
    ap.add_argument("--numpy", action="store_true",
                    help="run the numpy implementation instead of the compiled kernel (for comparison)")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.seconds <= 0:
        ap.error("--repeat must be >= 1 and --seconds > 0")
    from torsioride_env.envs.core import HAVE_KERNEL, RideCore

    kernel = HAVE_KERNEL and not args.numpy
    print(f"compiled kernel (torsioride_env/envs/_damper.c): {'built' if HAVE_KERNEL else 'NOT built'}; "
          f"running the {'kernel' if kernel else 'numpy'} path")
    cart = gym.make("CartPole-v1")
    env = gym.make("TorsioRide-v0", axle=args.axle)
    if not kernel:
        env.unwrapped.core = RideCore(env.unwrapped.config, kernel=False)
    cart_runs, single_runs = [], []
    for k, e in enumerate((cart, env)):
        e.reset(seed=0)
        e.action_space.seed(k)
    for _ in range(args.repeat):
        cart_runs.append(_time_single(cart, args.seconds))
        single_runs.append(_time_single(env, args.seconds))
    cart_sps, single = max(cart_runs), max(single_runs)
    print(f"CartPole-v1            : {cart_sps:12.0f} steps/s   (windows: {', '.join(f'{v:.0f}' for v in cart_runs)})")
    print(f"TorsioRide-v0 single   : {single:12.0f} steps/s  ({single / cart_sps:.3f} x CartPole; windows: "
          f"{', '.join(f'{v:.0f}' for v in single_runs)})")
    batched = {}
    for n in (1, 64, 1024):
        t0 = time.perf_counter()
        venv = gym.make_vec("TorsioRide-v0", num_envs=n, vectorization_mode="vector_entry_point", axle=args.axle)
        if not kernel:
            venv.unwrapped.core = RideCore(venv.unwrapped.config, kernel=False)
        venv.action_space.seed(0)
        venv.reset(seed=0)
        runs, left = [], 2900  # the episode is 3000 steps: no autoreset inside the timing
        for _ in range(args.repeat):
            if left < 5:
                break
            sps_k, used = _time_vector(venv, args.seconds, max_steps=min(left, max(5, 2900 // args.repeat)))
            runs.append(sps_k)
            left -= used
        sps = max(runs)
        batched[str(n)] = sps
        print(f"TorsioRide-v0 batched N={n:<5d}: {sps:12.0f} steps/s  ({sps / single:.1f} x single; "
              f"make+reset+timing {time.perf_counter() - t0:.1f} s)")
        venv.close()
        del venv
    res = {"cartpole_sps": cart_sps, "single_sps": single, "batched_sps": batched, "kernel": kernel}
    ok6 = single >= 0.1 * cart_sps and batched["1024"] >= 30 * single
    print(f"acceptance 6 (single >= 0.1 CartPole, N=1024 >= 30 single): {'PASS' if ok6 else 'FAIL'}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return res


if __name__ == "__main__":
    main()
