"""Control steps per second of TorsioRide-v0 (single and batched) and of CartPole-v1, same run.

    python benchmarks/throughput.py [--json PATH] [--seconds S] [--repeat K] [--axle both] [--numpy]

Single environments are created with ``gym.make`` (TimeLimit, order enforcing and passive checker
wrappers, like CartPole-v1) and stepped with a fixed action (seeded; the step's cost does not depend
on the action: nothing is cached).  Only ``step`` calls are timed, in chunks of up to 100 steps
that end with the episode; resets are done outside the timed chunks, for CartPole (every ~10
steps with a fixed action) as for TorsioRide (every 3000 steps).  The batched figures count the
control steps of all vehicles together; a window never crosses an episode end (the vector env
is reset, untimed, when fewer steps are left than a window needs).

Threads: the process runs with the caller's thread settings (no ``*_NUM_THREADS`` is set here;
the environment limits its own BLAS calls to one thread, torsioride_env/envs/_blas.py).  Every
TorsioRide figure is measured twice, with those default threads and "pinned" (inside
``threadpoolctl.threadpool_limits(1, user_api="blas")``, what ``OMP_NUM_THREADS=1`` does to BLAS),
so that the environment's speed can be seen not to depend on the user's environment variables.

The figures are measured in ``--repeat`` rounds; each round times one window of ``--seconds``
of every environment in turn (CartPole, single, N = 1, 64, 256, 1024; each TorsioRide one with
default threads and pinned back to back, in alternating order), and each figure is the best of
its windows.  Interleaving makes the ratios robust to a (virtual)
machine whose speed drifts during the run: every figure sees the same spells of slowness."""

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np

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


def _thread_env() -> str:
    v = [f"{k}={os.environ[k]}" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
         if k in os.environ]
    return ", ".join(v) if v else "none set"


def _round(rnd, args, envs, venvs, left, per_step, runs):
    """One window of every environment; each TorsioRide env with default threads and pinned back
    to back, the order alternating between rounds (a drift of the machine's speed hits both alike)."""
    from threadpoolctl import threadpool_limits

    runs["cart"].append(_time_single(envs["cart"], args.seconds))
    order = ("", "p") if rnd % 2 == 0 else ("p", "")
    for tag in order:
        with threadpool_limits(limits=1, user_api="blas") if tag else _Null():
            runs["single" + tag].append(_time_single(envs["single" + tag], args.seconds))
    for n, venv in venvs.items():
        for tag in order:
            want = min(int(args.seconds / per_step[n]) + 1, venv.unwrapped.max_episode_steps - 1)
            if left[n] < max(5, want):  # not enough of the episode left: reset (untimed)
                venv.reset(seed=1000 * (rnd + 1))
                left[n] = venv.unwrapped.max_episode_steps - 1
            with threadpool_limits(limits=1, user_api="blas") if tag else _Null():
                sps_k, used = _time_vector(venv, args.seconds, max_steps=min(left[n], want))
            runs[f"{n}{tag}"].append(sps_k)
            per_step[n] = n / sps_k
            left[n] -= used


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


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
    from threadpoolctl import threadpool_info

    from torsioride_env.envs.core import HAVE_KERNEL

    kernel = HAVE_KERNEL and not args.numpy
    print(f"compiled kernel (torsioride_env/envs/_damper.c): {'built' if HAVE_KERNEL else 'NOT built'}; "
          f"running the {'kernel' if kernel else 'numpy'} path")
    blas = [f"{os.path.basename(i['filepath'])} {i['num_threads']} threads ({i.get('architecture')})"
            for i in threadpool_info() if i["user_api"] == "blas"]
    print(f"thread variables: {_thread_env()}; BLAS: {'; '.join(blas) or 'none found'}; {os.cpu_count()} CPUs")
    envs = {"cart": gym.make("CartPole-v1"), "single": gym.make("TorsioRide-v0", axle=args.axle, kernel=kernel),
            "singlep": gym.make("TorsioRide-v0", axle=args.axle, kernel=kernel)}
    for k, e in enumerate(envs.values()):
        e.reset(seed=0)
        e.action_space.seed(k)
    sizes = (1, 64, 256, 1024)
    venvs, left, t_reset, per_step = {}, {}, {}, {}  # per_step: seconds per vector step (window size)
    for n in sizes:
        t0 = time.perf_counter()
        venv = gym.make_vec("TorsioRide-v0", num_envs=n, vectorization_mode="vector_entry_point", axle=args.axle,
                            kernel=kernel)
        venv.action_space.seed(0)
        venv.reset(seed=0)
        t_reset[n] = time.perf_counter() - t0
        venvs[n], left[n] = venv, venv.unwrapped.max_episode_steps - 1
        # warm-up (not counted): 5 steps, which also size the first window
        sps_w, used = _time_vector(venv, 0.0, max_steps=5)
        per_step[n] = n / sps_w
        left[n] -= used
    print("make + first reset of the vector envs: " + ", ".join(f"N={n} {t:.1f} s" for n, t in t_reset.items()))
    runs = {k: [] for k in ("cart", "single", "singlep", *[f"{n}{t}" for t in ("", "p") for n in sizes])}
    for rnd in range(args.repeat):
        _round(rnd, args, envs, venvs, left, per_step, runs)
        print(f"round {rnd + 1}/{args.repeat}: CartPole {runs['cart'][-1]:.0f}, single {runs['single'][-1]:.0f} "
              f"(pinned {runs['singlep'][-1]:.0f}), "
              + ", ".join(f"N={n} {runs[str(n)][-1]:.0f} ({runs[f'{n}p'][-1]:.0f})" for n in sizes) + " steps/s",
              flush=True)
    for venv in venvs.values():
        venv.close()
    best = {str(k): max(v) for k, v in runs.items()}
    cart_sps, single, single_p = best["cart"], best["single"], best["singlep"]
    print(f"{'':30s} {'default threads':>16s} {'pinned (1 BLAS thread)':>24s} {'default/pinned':>15s}")
    print(f"{'CartPole-v1':30s} {cart_sps:16.0f}")
    print(f"{'TorsioRide-v0 single':30s} {single:16.0f} {single_p:24.0f} {single / single_p:15.2f}"
          f"   ({single / cart_sps:.3f} x CartPole)")
    for n in sizes:
        d, p = best[str(n)], best[f"{n}p"]
        print(f"{f'TorsioRide-v0 batched N={n}':30s} {d:16.0f} {p:24.0f} {d / p:15.2f}   ({d / single:.1f} x single)")
    res = {"cartpole_sps": cart_sps, "single_sps": single, "single_sps_pinned": single_p,
           "batched_sps": {str(n): best[str(n)] for n in sizes},
           "batched_sps_pinned": {str(n): best[f"{n}p"] for n in sizes}, "kernel": kernel,
           "thread_variables": _thread_env(), "windows": runs}
    ok6 = single >= 0.1 * cart_sps and best["1024"] >= 30 * single
    ok_thr = best["256"] >= 0.8 * best["256p"]
    print(f"floors (default threads: single >= 0.1 CartPole, N=1024 >= 30 single): {'PASS' if ok6 else 'FAIL'}")
    print(f"threads (N=256 default threads >= 0.8 x pinned): {'PASS' if ok_thr else 'FAIL'}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return res


if __name__ == "__main__":
    main()
