"""Control steps per second of TorsioRide-v0 (single and batched) against CartPole-v1, same run.

    python benchmarks/throughput.py [--json PATH] [--seconds S] [--repeat K] [--axle both]
                                    [--sizes 1024] [--pinned] [--numpy]

Four configurations of ``TorsioRide-v0``: the default (``obs_mode="sensors"``, end stops on),
``obs_mode="state"``, ``obs_mode="state", end_stops=False`` and ``end_stops=False``; each as a
single environment (``gym.make``) and as the native vector env of every ``--sizes`` vehicles
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``), stepped with the passive action.

Single environments are created with ``gym.make`` (order enforcing and passive checker wrappers,
like CartPole-v1, which also has a TimeLimit).  Only ``step`` calls are timed, in chunks of up to
100 steps that end with the episode; resets are done outside the timed chunks, for CartPole (every
~10 steps with a fixed action) as for TorsioRide (every 3000 steps).  The batched figures count the
control steps of all vehicles together; a window never crosses an episode end (the vector env is
reset, untimed, when fewer steps are left than a window needs).

Threads: the process runs with the caller's thread settings (no ``*_NUM_THREADS`` is set here;
the environment limits its own BLAS calls to one thread, torsioride_env/envs/_blas.py).
``--pinned`` also measures every TorsioRide figure inside
``threadpoolctl.threadpool_limits(1, user_api="blas")`` (what ``OMP_NUM_THREADS=1`` does to BLAS),
back to back with the default-threads window, so that the environment's speed can be seen not to
depend on the user's environment variables.

The figures are measured in ``--repeat`` rounds; each round times one window of ``--seconds``
of every environment in turn (CartPole, then each configuration's single env and vector envs),
and each figure is the best of its windows.  Interleaving makes the ratios robust to a (virtual)
machine whose speed drifts during the run: every figure sees the same spells of slowness."""

import os
import argparse
import json
import platform
import time

import gymnasium as gym

import torsioride_env  # noqa: F401  (registers TorsioRide-v0)
from agents.runs.provenance import cpu_model

#: the configurations measured: (label, keyword arguments of TorsioRide-v0)
CONFIGS = (
    ("default (sensors, end stops)", {}),
    ('obs_mode="state"', {"obs_mode": "state"}),
    ('obs_mode="state", end_stops=False', {"obs_mode": "state", "end_stops": False}),
    ("end_stops=False", {"end_stops": False}),
)


def hardware() -> str:
    """One line: CPU model, logical CPUs, OS and Python."""
    return f"{os.cpu_count()}-core {cpu_model()} ({platform.system()} {platform.machine()}, Python {platform.python_version()})"


def _time_single(env, seconds, action, n_min=200):
    """Steps per second of one (already reset) environment over ``seconds`` of step calls."""
    n, total = 0, 0.0
    while total < seconds or n < n_min:
        done = False
        t0 = time.perf_counter()
        for _ in range(100):
            _, _, te, tr, _ = env.step(action)
            n += 1
            if te or tr:
                done = True
                break
        total += time.perf_counter() - t0
        if done:
            env.reset()
    return n / total


def _time_vector(venv, seconds, max_steps, action):
    """Vehicle-steps per second of a (reset) vector env: one window of at most max_steps steps."""
    n, t0 = 0, time.perf_counter()
    while True:
        venv.step(action)
        n += 1
        dt = time.perf_counter() - t0
        if (dt >= seconds and n >= 5) or n >= max_steps:
            return n * venv.num_envs / dt, n


def _thread_env() -> str:
    v = [f"{k}={os.environ[k]}" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
         if k in os.environ]
    return ", ".join(v) if v else "none set"


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


class _Vec:
    """A vector env with the bookkeeping of its timing windows."""

    def __init__(self, venv):
        self.venv = venv
        self.steps = venv.unwrapped.max_episode_steps
        self.action = venv.unwrapped.passive_action()
        venv.reset(seed=0)
        _, used = _time_vector(venv, 0.0, 5, self.action)  # warm-up (not counted), sizes the first window
        self.left = self.steps - 1 - used
        self.per_step = None

    def window(self, seconds, rnd):
        n = self.venv.num_envs
        t_step = self.per_step if self.per_step is not None else 1e-3
        want = min(int(seconds / t_step) + 1, self.steps - 1)
        if self.left < max(5, want):  # not enough of the episode left: reset (untimed)
            self.venv.reset(seed=1000 * (rnd + 1))
            self.left = self.steps - 1
        sps, used = _time_vector(self.venv, seconds, min(self.left, want), self.action)
        self.per_step = n / sps
        self.left -= used
        return sps


def _round(rnd, args, cart, envs, venvs, runs):
    """One window of every environment; with --pinned each TorsioRide env with default threads and
    pinned back to back, the order alternating between rounds (a drifting load hits both alike)."""
    from threadpoolctl import threadpool_limits

    runs["cart"].append(_time_single(cart, args.seconds, 0))
    tags = (("", "p") if rnd % 2 == 0 else ("p", "")) if args.pinned else ("",)
    for c in range(len(CONFIGS)):
        for tag in tags:
            env = envs[c]
            with threadpool_limits(limits=1, user_api="blas") if tag else _Null():
                runs[f"{c}/single{tag}"].append(_time_single(env, args.seconds, env.unwrapped.passive_action()))
        for n, v in venvs[c].items():
            for tag in tags:
                with threadpool_limits(limits=1, user_api="blas") if tag else _Null():
                    runs[f"{c}/{n}{tag}"].append(v.window(args.seconds, rnd))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    ap.add_argument("--seconds", type=float, default=2.0, help="timing duration of one window (s)")
    ap.add_argument("--repeat", type=int, default=5, help="rounds (windows per figure); the best is reported")
    ap.add_argument("--axle", default="both")
    ap.add_argument("--sizes", default="1024", help="comma-separated vector env sizes (default 1024)")
    ap.add_argument("--pinned", action="store_true",
                    help="also measure every TorsioRide figure with BLAS pinned to one thread")
    ap.add_argument("--numpy", action="store_true",
                    help="run the numpy implementation instead of the compiled kernel (for comparison)")
    args = ap.parse_args(argv)
    try:
        sizes = tuple(int(s) for s in args.sizes.split(","))
    except ValueError:
        ap.error("--sizes must be comma-separated integers")
    if args.repeat < 1 or args.seconds <= 0 or min(sizes) < 1:
        ap.error("--repeat must be >= 1, --seconds > 0 and every size >= 1")
    from threadpoolctl import threadpool_info
    from torsioride_env.envs.core import HAVE_KERNEL

    kernel = HAVE_KERNEL and not args.numpy
    print(f"hardware: {hardware()}")
    print(f"compiled kernel (torsioride_env/envs/_damper.c): {'built' if HAVE_KERNEL else 'NOT built'}; "
          f"running the {'kernel' if kernel else 'numpy'} path")
    blas = [f"{os.path.basename(i['filepath'])} {i['num_threads']} threads ({i.get('architecture')})"
            for i in threadpool_info() if i["user_api"] == "blas"]
    print(f"thread variables: {_thread_env()}; BLAS: {'; '.join(blas) or 'none found'}")
    cart = gym.make("CartPole-v1")
    cart.reset(seed=0)
    envs, venvs, t_reset = [], [], {}
    for c, (label, kw) in enumerate(CONFIGS):
        env = gym.make("TorsioRide-v0", axle=args.axle, kernel=kernel, **kw)
        env.reset(seed=0)
        envs.append(env)
        venvs.append({})
        for n in sizes:
            t0 = time.perf_counter()
            venvs[c][n] = _Vec(gym.make_vec("TorsioRide-v0", num_envs=n, vectorization_mode="vector_entry_point",
                                            axle=args.axle, kernel=kernel, **kw))
            t_reset[(c, n)] = time.perf_counter() - t0
    print("make + first reset of the vector envs: "
          + ", ".join(f"{CONFIGS[c][0]} N={n} {t:.1f} s" for (c, n), t in t_reset.items()))
    tags = ("", "p") if args.pinned else ("",)
    runs = {"cart": []}
    for c in range(len(CONFIGS)):
        for tag in tags:
            runs[f"{c}/single{tag}"] = []
            for n in sizes:
                runs[f"{c}/{n}{tag}"] = []
    for rnd in range(args.repeat):
        _round(rnd, args, cart, envs, venvs, runs)
        print(f"round {rnd + 1}/{args.repeat}: CartPole {runs['cart'][-1]:.0f}; "
              + "; ".join(f"[{c}] single {runs[f'{c}/single'][-1]:.0f}, "
                          + ", ".join(f"N={n} {runs[f'{c}/{n}'][-1]:.0f}" for n in sizes)
                          for c in range(len(CONFIGS))) + " steps/s", flush=True)
    cart.close()
    for c in range(len(CONFIGS)):
        envs[c].close()
        for v in venvs[c].values():
            v.venv.close()
    best = {k: max(v) for k, v in runs.items()}
    cart_sps = best["cart"]
    print(f"\nbest of {args.repeat} windows of {args.seconds:g} s; steps/s (vehicle-steps/s for N > 1 vehicles) "
          f"and x CartPole-v1 ({cart_sps:.0f} steps/s, same run)")
    head = f"{'configuration':36s} {'single':>10s} {'x Cart':>7s}"
    for n in sizes:
        head += f" {f'N={n}':>11s} {'x Cart':>7s}"
    print(head)
    res = {"hardware": hardware(), "kernel": kernel, "thread_variables": _thread_env(), "cartpole_sps": cart_sps,
           "configs": {}, "windows": runs}
    for tag in tags:
        for c, (label, kw) in enumerate(CONFIGS):
            s = best[f"{c}/single{tag}"]
            line = f"{label + (' [pinned]' if tag else ''):36s} {s:10.0f} {s / cart_sps:7.3f}"
            entry = {"kwargs": kw, "single_sps": s, "single_x_cartpole": s / cart_sps, "batched_sps": {},
                     "batched_x_cartpole": {}}
            for n in sizes:
                b = best[f"{c}/{n}{tag}"]
                line += f" {b:11.0f} {b / cart_sps:7.2f}"
                entry["batched_sps"][str(n)] = b
                entry["batched_x_cartpole"][str(n)] = b / cart_sps
            print(line)
            res["configs"][label + (" [pinned]" if tag else "")] = entry
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return res


if __name__ == "__main__":
    main()
