#!/usr/bin/env python
"""Train an SB3 agent on TorsioRide-v0 (default: SAC, both axles suspended).

    python train.py --axle both                      # default agent and budget (< 30 min, 2 cores)
    python train.py --axle front --algo td3 --timesteps 200000 --out runs/td3_front
    python train.py --resume runs/sac_both_unloaded_s0 --timesteps 100000

The run folder holds model.zip + vecnormalize.pkl (final), best_model.zip +
best_vecnormalize.pkl (best on the validation terrains), config.json (exact configuration and
command), evaluations.npz / eval_log.csv (EvalCallback log), final_eval.json and tb/
(TensorBoard).  Training terrains use seeds < 10 000, the periodic evaluation 20 000 + k, the
final table 10 000 + k (the evaluate.py terrains).  See docs/agents.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

from torsioride_env.envs.config import AXLES  # the environment's own lists
from torsioride_env.params import LOADS


def fail(msg: str, code: int = 2) -> int:
    print(f"train.py: error: {msg}", file=sys.stderr)
    return code


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--axle", default=None, help="suspended axle(s): front, rear or both (default both)")
    p.add_argument("--algo", default=None, help="sac (default), td3 or ppo")
    p.add_argument("--load", default=None, help="unloaded (default) or loaded")
    p.add_argument("--speed-kmh", type=float, default=None, help="forward speed in km/h (default: the env's, 5)")
    p.add_argument("--timesteps", type=float, default=None,
                   help="environment steps (all vehicles counted); default: n_timesteps of the hyperparameter file")
    p.add_argument("--seed", type=int, default=0, help="run seed (network init, exploration, training terrains)")
    p.add_argument("--n-envs", type=int, default=None, help="vehicles stepped together (default: hyperparameter file)")
    p.add_argument("--out", default=None, help="run folder (default runs/ALGO_AXLE_LOAD_sSEED)")
    p.add_argument("--hyperparams", default=None, help="zoo-style YAML file (default agents/hyperparams/ALGO.yml)")
    p.add_argument("--resume", default=None, metavar="PATH", help="continue the run in this folder")
    p.add_argument("--episode-s", type=float, default=None, help="episode length in s (default: the env's)")
    p.add_argument("--eval-freq", type=int, default=None, help="env steps between periodic evaluations")
    p.add_argument("--eval-episodes", type=int, default=None, help="validation terrains per periodic evaluation")
    p.add_argument("--final-episodes", type=int, default=4, help="evaluation terrains of the final table")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1: on 2 shared cores 1 thread is ~4x faster than 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def check_writable(out: Path) -> str | None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        return f"cannot write to --out {str(out)!r}: {e.strerror or e}"
    return None


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)

    resume_cfg = None
    if args.resume:
        rp = Path(args.resume)
        cfg_file = rp / "config.json"
        if not cfg_file.exists() or not (rp / "model.zip").exists():
            return fail(f"--resume {args.resume!r}: not a run folder (needs config.json and model.zip)")
        try:
            resume_cfg = json.loads(cfg_file.read_text())
        except ValueError as e:
            return fail(f"--resume: corrupt {cfg_file}: {e}")
        for k, v in (("axle", args.axle), ("algo", args.algo), ("load", args.load)):
            if v is not None and v != resume_cfg.get(k):
                return fail(f"--resume: the run was trained with {k}={resume_cfg.get(k)!r}, not {v!r}")
    axle = args.axle or (resume_cfg or {}).get("axle", "both")
    algo = (args.algo or (resume_cfg or {}).get("algo", "sac")).lower()
    load = args.load or (resume_cfg or {}).get("load", "unloaded")
    if axle not in AXLES:
        return fail(f"unknown axle {axle!r}; choose from {', '.join(AXLES)}")
    if load not in LOADS:
        return fail(f"unknown load {load!r}; choose from {', '.join(LOADS)}")

    from agents.sb3 import ALGOS, AgentError
    if algo not in ALGOS:
        return fail(f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS)}")
    for name, v in (("--n-envs", args.n_envs), ("--eval-episodes", args.eval_episodes),
                    ("--final-episodes", args.final_episodes), ("--eval-freq", args.eval_freq)):
        if v is not None and v < 1:
            return fail(f"{name} must be >= 1, got {v}")
    if args.timesteps is not None and not args.timesteps >= 1:
        return fail(f"--timesteps must be >= 1, got {args.timesteps}")

    out = Path(args.out) if args.out else (Path(args.resume) if args.resume else
                                           Path("runs") / f"{algo}_{axle}_{load}_s{args.seed}")
    err = check_writable(out)
    if err:
        return fail(err)
    try:
        return train(args, argv, axle, algo, load, out, resume_cfg)
    except AgentError as e:
        return fail(str(e))
    except ValueError as e:  # bad environment kwargs (the env raises ValueError with the allowed values)
        return fail(str(e).splitlines()[0])
    except KeyboardInterrupt:
        return fail("interrupted", 130)


def train(args, argv, axle, algo, load, out: Path, resume_cfg) -> int:
    import numpy as np
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.controllers import passive
    from agents.evaluation import add_changes, eval_seeds, format_table, run_episodes, summarise
    from agents.sb3 import (algo_class, init_actor_output, load_hyperparams, make_action_noise, make_sb3_vec_env,
                            PolicyController, split_hyperparams)
    from agents.vec import VALID_SEED_BASE

    if resume_cfg is not None:
        hp_raw = resume_cfg["hyperparams"]
        hp_file = resume_cfg.get("hyperparams_file")
    else:
        hp_file = args.hyperparams or str(Path(__file__).parent / "agents" / "hyperparams" / f"{algo}.yml")
        hp_raw = load_hyperparams(algo, hp_file)
    algo_kw, run = split_hyperparams(hp_raw)
    n_envs = args.n_envs or int(run.get("n_envs", 1))
    timesteps = int(args.timesteps if args.timesteps is not None else float(run.get("n_timesteps", 1e5)))
    if resume_cfg is not None:
        env_kwargs = dict(resume_cfg["env_kwargs"])
    else:
        env_kwargs = {"axle": axle, "load": load, **run.get("env_kwargs", {})}
        if args.speed_kmh is not None:
            env_kwargs["speed_kmh"] = args.speed_kmh
        if args.episode_s is not None:
            env_kwargs["episode_s"] = args.episode_s
    eval_freq = args.eval_freq or int(run.get("eval_freq", 50_000))
    n_eval = args.eval_episodes or int(run.get("n_eval_episodes", 4))
    norm_kw = run.get("normalize") or {}
    seed = args.seed

    import torch

    torch.set_num_threads(max(1, args.threads))
    set_random_seed(seed)
    action_param = run.get("action_param", "affine") or "affine"
    residual_span = run.get("residual_span")  # None: agents.sb3.RESIDUAL_SPAN
    if residual_span is not None:
        residual_span = float(residual_span)
    train_env = make_sb3_vec_env(env_kwargs, n_envs, "train", seed=seed, action_param=action_param,
                                 residual_span=residual_span)
    eval_env = make_sb3_vec_env(env_kwargs, n_eval, "fixed", seed_base=VALID_SEED_BASE, action_param=action_param,
                                residual_span=residual_span)
    gamma = float(algo_kw.get("gamma", 0.99))
    src = Path(args.resume) if resume_cfg is not None else out
    if resume_cfg is not None and (src / "vecnormalize.pkl").exists() and norm_kw:
        train_env = VecNormalize.load(str(src / "vecnormalize.pkl"), train_env)
        train_env.training = True
    elif norm_kw:
        train_env = VecNormalize(train_env, gamma=gamma, **norm_kw)
    if isinstance(train_env, VecNormalize):
        eval_env = VecNormalize(eval_env, training=False, norm_obs=train_env.norm_obs, norm_reward=False,
                                clip_obs=train_env.clip_obs, gamma=gamma)
    frame_stack = int(run.get("frame_stack", 1) or 1)
    if frame_stack > 1:
        from stable_baselines3.common.vec_env import VecFrameStack

        train_env = VecFrameStack(train_env, frame_stack)
        eval_env = VecFrameStack(eval_env, frame_stack)

    cls = algo_class(algo)
    tb = str(out / "tb")
    if resume_cfg is not None:
        model = cls.load(str(src / "model.zip"), env=train_env, device="cpu", tensorboard_log=tb)
        rb = src / "replay_buffer.pkl"
        if hasattr(model, "load_replay_buffer") and rb.exists():
            model.load_replay_buffer(str(rb))
    else:
        kw = make_action_noise(algo_kw, int(np.prod(train_env.action_space.shape)))
        policy = kw.pop("policy", "MlpPolicy")
        model = cls(policy, train_env, seed=seed, verbose=0, device="cpu", tensorboard_log=tb, **kw)
        if run.get("zero_mean_init") or run.get("init_log_std") is not None:
            init_actor_output(model, zero_mean=bool(run.get("zero_mean_init")),
                              log_std=None if run.get("init_log_std") is None else float(run["init_log_std"]))

    cmd = " ".join(shlex.quote(a) for a in [sys.executable, "train.py", *argv])
    import gymnasium
    import stable_baselines3

    config = {
        "algo": algo, "axle": axle, "load": load, "env_id": "TorsioRide-v0", "env_kwargs": env_kwargs,
        "hyperparams": hp_raw, "hyperparams_file": hp_file, "n_envs": n_envs, "seed": seed,
        "timesteps": timesteps, "eval_freq": eval_freq, "frame_stack": frame_stack, "n_eval_episodes": n_eval,
        "action_param": action_param, **({} if residual_span is None else {"residual_span": residual_span}),
        "seeds": {"train": "< 10000 (drawn from the run seed)", "validation": f"{VALID_SEED_BASE} + k",
                  "evaluation": "10000 + k"},
        "command": cmd, "cwd": os.getcwd(),
        "versions": {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
                     "gymnasium": gymnasium.__version__, "torch": torch.__version__, "numpy": np.__version__},
        "history": list((resume_cfg or {}).get("history", [])),
    }

    class SaveVecNormalize(BaseCallback):
        def __init__(self, path):
            super().__init__()
            self.path = path

        def _on_step(self) -> bool:
            venv = self.model.get_vec_normalize_env()
            if venv is not None:
                venv.save(self.path)
            return True

    class EvalLog(BaseCallback):
        """Append one line per periodic evaluation to eval_log.csv."""

        def __init__(self, path):
            super().__init__()
            self.path = path

        def _on_step(self) -> bool:
            p = self.parent
            new = not self.path.exists()
            with open(self.path, "a") as fh:
                if new:
                    fh.write("timesteps,mean_return,std_return,best_mean_return,wall_s\n")
                fh.write(f"{self.num_timesteps},{p.last_mean_reward:.6g},{np.std(p.evaluations_results[-1]):.6g},"
                         f"{p.best_mean_reward:.6g},{time.time() - t0:.1f}\n")
            return True

    # at least one periodic evaluation (at the end) even for a short run
    eval_every = max(min(eval_freq, timesteps) // n_envs, 1)
    eval_cb = EvalCallback(eval_env, n_eval_episodes=n_eval, eval_freq=eval_every,
                           best_model_save_path=str(out), log_path=str(out), deterministic=True, verbose=0,
                           callback_on_new_best=SaveVecNormalize(str(out / "best_vecnormalize.pkl")),
                           callback_after_eval=EvalLog(out / "eval_log.csv"))
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    t0 = time.time()
    steps0 = model.num_timesteps
    model.learn(total_timesteps=timesteps, callback=CallbackList([eval_cb]), progress_bar=not args.no_progress,
                tb_log_name=f"{algo}", reset_num_timesteps=resume_cfg is None)
    wall = time.time() - t0
    done_steps = model.num_timesteps - steps0
    model.save(str(out / "model.zip"))
    vn_env = model.get_vec_normalize_env()
    if vn_env is not None:
        vn_env.save(str(out / "vecnormalize.pkl"))
    if not (out / "best_model.zip").exists():  # no periodic evaluation happened: the final model is the best
        model.save(str(out / "best_model.zip"))
        if vn_env is not None:
            vn_env.save(str(out / "best_vecnormalize.pkl"))
    if hasattr(model, "save_replay_buffer"):  # off-policy: --resume continues with the same buffer
        model.save_replay_buffer(str(out / "replay_buffer.pkl"))
    config["history"].append({"timesteps": done_steps, "wall_s": round(wall, 1),
                              "steps_per_s": round(done_steps / max(wall, 1e-9), 1),
                              "total_timesteps": model.num_timesteps, "command": cmd})
    config["total_timesteps"] = model.num_timesteps
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    train_env.close()
    eval_env.close()

    # final table: best model and passive on the evaluation terrains (evaluate.py's seeds)
    best = out / "best_model.zip"
    vn = out / "best_vecnormalize.pkl"
    pol = PolicyController(best, vn if vn.exists() else None, config)
    seeds = eval_seeds(args.final_episodes, 0)
    results = {"passive": None, "policy": None}
    from agents.evaluation import make_vec_env
    venv = make_vec_env(len(seeds), **env_kwargs)
    pol.check_env(venv)
    try:
        results["passive"] = summarise(run_episodes(passive(venv), env_kwargs, seeds, venv=venv)["episodes"])
        results["policy"] = summarise(run_episodes(pol, env_kwargs, seeds, venv=venv)["episodes"])
    finally:
        venv.close()
    add_changes(results)
    (out / "final_eval.json").write_text(json.dumps({"controllers": results, "config": {
        "env_kwargs": env_kwargs, "seeds": seeds, "model": str(best)}}, indent=2))
    print(f"\ntrained {algo.upper()} for {done_steps} steps in {wall:.0f} s ({done_steps / max(wall, 1e-9):.0f} steps/s); "
          f"run folder {out}")
    print(f"evaluation terrains (seeds {seeds[0]}..{seeds[-1]}), {env_kwargs}:")
    print(format_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
