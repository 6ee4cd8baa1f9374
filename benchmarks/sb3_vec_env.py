"""Vehicle-steps per second of torsioride_env.sb3.make_vec_env against SB3's own make_vec_env, same run.

    python benchmarks/sb3_vec_env.py [--n-envs 8] [--env TorsioRide-v0] [--seconds S] [--repeat K]
                                     [--wrapper none|log_ratio|residual:LAW] [--json PATH]

Both build an SB3 VecEnv of ``--n-envs`` vehicles of the same registered id with a Monitor:

* ``sb3``: ``stable_baselines3.common.env_util.make_vec_env(id, n)``: N single environments
  (``gym.make``) stepped one after the other in a ``DummyVecEnv``, each with its ``Monitor``;
* ``native``: ``torsioride_env.sb3.make_vec_env(id, n)``: the native vector env (one batch) under
  the project's adapter and a ``VecMonitor``, BLAS limited to one thread inside its calls.

``--wrapper`` adds the same action wrapper to both (the single-env class to SB3's
``wrapper_class``, its vector mirror to the native env; a residual's base law needs
``obs_mode="state"``, set automatically).  Only ``step`` calls (SB3's ``step_async`` +
``step_wait``) are timed, with one fixed random action batch, in windows of ``--seconds``;
episodes end inside the windows and are reset there by the VecEnvs, as in training (every 3000
steps).  The two are timed in alternating order in each of ``--repeat`` rounds, and each figure
is the best of its windows, so that a machine whose speed drifts (other processes) slows both
alike.  The process's threads are the caller's (nothing pinned here).  Prints steps per second
(all vehicles counted) and the ratio native / sb3.
"""

import argparse
import json
import time

import numpy as np

import torsioride_env  # noqa: F401  (registrations)
from torsioride_env import wrappers as w


def _wrapper(spec: str):
    if spec == "none":
        return None, {}
    if spec == "log_ratio":
        return w.LogRatioAction, {}
    if spec.startswith("residual:"):
        return w.ResidualAction, {"base": spec.split(":", 1)[1]}
    raise SystemExit(f"sb3_vec_env.py: error: --wrapper must be none, log_ratio or residual:LAW, got {spec!r}")


def build(kind: str, env_id: str, n: int, wrapper: str):
    cls, kw = _wrapper(wrapper)
    env_kwargs = {"obs_mode": "state"} if wrapper.startswith("residual:") else {}
    if kind == "native":
        from torsioride_env.sb3 import make_vec_env

        return make_vec_env(env_id, n, seed=0, wrapper_class=cls, wrapper_kwargs=kw, **env_kwargs)
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(env_id, n_envs=n, seed=0, env_kwargs=env_kwargs, wrapper_class=cls, wrapper_kwargs=kw or None)


def time_window(venv, actions, seconds: float) -> float:
    n, t = 0, 0.0
    while t < seconds:
        t0 = time.perf_counter()
        for _ in range(20):
            venv.step(actions)
        t += time.perf_counter() - t0
        n += 20
    return n * venv.num_envs / t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--env", default="TorsioRide-v0")
    ap.add_argument("--seconds", type=float, default=3.0, help="one timing window (s)")
    ap.add_argument("--repeat", type=int, default=5, help="rounds; each figure is the best of its windows")
    ap.add_argument("--wrapper", default="none", help="none, log_ratio or residual:LAW (e.g. residual:clipped_lqr)")
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    a = ap.parse_args(argv)
    if a.n_envs < 1 or a.seconds <= 0 or a.repeat < 1:
        ap.error("--n-envs, --seconds and --repeat must be positive")
    envs = {k: build(k, a.env, a.n_envs, a.wrapper) for k in ("sb3", "native")}
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (a.n_envs,) + envs["sb3"].action_space.shape).astype(np.float32)
    best = {k: 0.0 for k in envs}
    for v in envs.values():
        v.reset()
        time_window(v, actions, 0.2)  # warm-up
    for r in range(a.repeat):
        for k in (("sb3", "native") if r % 2 == 0 else ("native", "sb3")):
            best[k] = max(best[k], time_window(envs[k], actions, a.seconds))
        print(f"round {r + 1}/{a.repeat}: sb3 {best['sb3']:.0f}, native {best['native']:.0f} steps/s so far", flush=True)
    ratio = best["native"] / best["sb3"]
    print(f"{a.env}, N = {a.n_envs}, wrapper {a.wrapper}: SB3 make_vec_env {best['sb3']:.0f} vehicle-steps/s, "
          f"torsioride_env.sb3.make_vec_env {best['native']:.0f} vehicle-steps/s: {ratio:.2f} x")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"env": a.env, "n_envs": a.n_envs, "wrapper": a.wrapper, "steps_per_s": best, "ratio": ratio}, fh,
                      indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
