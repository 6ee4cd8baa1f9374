"""Control steps per second of TorsioRide-v0 (single and batched) and of CartPole-v1, same run.

    python benchmarks/throughput.py [--json PATH] [--seconds S] [--repeat K] [--axle both] [--numpy]

Single environments are created with ``gym.make`` (TimeLimit, order enforcing and passive checker
wrappers, like CartPole-v1) and stepped with a fixed action (seeded; the step's cost does not depend
on the action: nothing is cached).  Only ``step`` calls are timed, in chunks of up to 100 steps
that end with the episode; resets are done outside the timed chunks, for CartPole (every ~10
steps with a fixed action) as for TorsioRide (every 3000 steps).  The batched figures count the
control steps of all vehicles together; a window never crosses an episode end (the vector env
is reset, untimed, when fewer steps are left than a window needs).

The figures are measured in ``--repeat`` rounds; each round times one window of ``--seconds``
of every environment in turn (CartPole, single, N = 1, 64, 1024), and each figure is the best
of its windows.  Interleaving makes the ratios robust to a (virtual) machine whose speed drifts
during the run: every figure sees the same spells of slowness."""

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
    ap.add_argument("--repeat", type=int, default=5, help="rounds (windows per figure); the best is reported")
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
    for k, e in enumerate((cart, env)):
        e.reset(seed=0)
        e.action_space.seed(k)
    sizes = (1, 64, 1024)
    venvs, left, t_reset, per_step = {}, {}, {}, {}  # per_step: seconds per vector step (window size)
    for n in sizes:
        t0 = time.perf_counter()
        venv = gym.make_vec("TorsioRide-v0", num_envs=n, vectorization_mode="vector_entry_point", axle=args.axle)
        if not kernel:
            venv.unwrapped.core = RideCore(venv.unwrapped.config, kernel=False)
        venv.action_space.seed(0)
        venv.reset(seed=0)
        t_reset[n] = time.perf_counter() - t0
        venvs[n], left[n] = venv, venv.unwrapped.max_episode_steps - 1
        # warm-up (not counted): 5 steps, which also size the first window
        sps_w, used = _time_vector(venv, 0.0, max_steps=5)
        per_step[n] = n / sps_w
        left[n] -= used
    print("make + first reset of the vector envs: " + ", ".join(f"N={n} {t:.1f} s" for n, t in t_reset.items()))
    runs = {k: [] for k in ("cart", "single", *sizes)}
    for rnd in range(args.repeat):
        runs["cart"].append(_time_single(cart, args.seconds))
        runs["single"].append(_time_single(env, args.seconds))
        for n in sizes:
            venv = venvs[n]
            want = min(int(args.seconds / per_step[n]) + 1, venv.unwrapped.max_episode_steps - 1)
            if left[n] < max(5, want):  # not enough of the episode left: reset (untimed)
                venv.reset(seed=1000 * (rnd + 1))
                left[n] = venv.unwrapped.max_episode_steps - 1
            sps_k, used = _time_vector(venv, args.seconds, max_steps=min(left[n], want))
            runs[n].append(sps_k)
            per_step[n] = n / sps_k
            left[n] -= used
        print(f"round {rnd + 1}/{args.repeat}: CartPole {runs['cart'][-1]:.0f}, single {runs['single'][-1]:.0f}, "
              + ", ".join(f"N={n} {runs[n][-1]:.0f}" for n in sizes) + " steps/s", flush=True)
    for venv in venvs.values():
        venv.close()
    cart_sps, single = max(runs["cart"]), max(runs["single"])
    batched = {str(n): max(runs[n]) for n in sizes}
    print(f"CartPole-v1                  : {cart_sps:12.0f} steps/s")
    print(f"TorsioRide-v0 single         : {single:12.0f} steps/s  ({single / cart_sps:.3f} x CartPole)")
    for n in sizes:
        sps = batched[str(n)]
        print(f"TorsioRide-v0 batched N={n:<5d}: {sps:12.0f} steps/s  ({sps / single:.1f} x single)")
    res = {"cartpole_sps": cart_sps, "single_sps": single, "batched_sps": batched, "kernel": kernel,
           "windows": {str(k): v for k, v in runs.items()}}
    ok6 = single >= 0.1 * cart_sps and batched["1024"] >= 30 * single
    print(f"acceptance 6 (single >= 0.1 CartPole, N=1024 >= 30 single): {'PASS' if ok6 else 'FAIL'}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return res


if __name__ == "__main__":
    main()
