"""Launching training runs from a parsed command line: the run's options, the checks before
anything is written, thread pinning, and one run (SB3 experiment or ES)."""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path

from agents.learning.es import main_train
from agents.learning.experiment import TrainOptions, run
from agents.learning.recipes import ALGOS
from agents.runs.files import read_json
from torsioride_env.checks import number_option
from torsioride_env.envs.config import AXLES
from torsioride_env.params import LOADS


def check_numbers(args) -> str | None:
    """The first error among the numeric options of the command line, or None."""
    checks = [number_option(v, name, 1) for name, v in (
        ("--n-envs", args.n_envs), ("--eval-episodes", args.eval_episodes), ("--final-episodes", args.final_episodes),
        ("--eval-freq", args.eval_freq), ("--threads", args.threads), ("--jobs", args.jobs))]
    checks.append(number_option(args.timesteps, "--timesteps", 1, 2**53))
    checks += [number_option(v, name, 0, low_open=True) for name, v in (("--speed-kmh", args.speed_kmh),
                                                                        ("--episode-s", args.episode_s))]
    return next((c for c in checks if c), None)


def train_options(args, argv):
    """(TrainOptions, None) or (None, error message) from the parsed command line ``args``."""
    resume_cfg = {}
    if args.resume:
        rp = Path(args.resume)
        if not (rp / "config.json").is_file():
            return None, f"--resume {args.resume!r}: not a run folder (no config.json)"
        if args.out is not None and Path(args.out).resolve() != rp.resolve():
            return None, "--resume continues the run in its own folder: do not give --out"
        resume_cfg = read_json(rp / "config.json", "run configuration")
        if not isinstance(resume_cfg, dict):
            return None, f"--resume: corrupt {rp / 'config.json'} (not a JSON object)"
        for k, v in (("axle", args.axle), ("algo", args.algo), ("load", args.load)):
            if v is not None and v != resume_cfg.get(k):
                return None, f"--resume: the run was trained with {k}={resume_cfg.get(k)!r}, not {v!r}"
        given = [n for n, v in (("--hyperparams", args.hyperparams), ("--overwrite", args.overwrite or None),
                                ("--randomize", args.randomize or None),
                                ("--speed-kmh", args.speed_kmh), ("--episode-s", args.episode_s)) if v is not None]
        if given:
            return None, f"--resume keeps the run's hyperparameters, environment and files: no {', '.join(given)}"
    if getattr(args, "drop_replay_buffer", False) and not args.resume:
        return None, "--drop-replay-buffer applies to --resume only"
    axle = args.axle or resume_cfg.get("axle", "both")
    algo = (args.algo or resume_cfg.get("algo", "sac")).lower()
    load = args.load or resume_cfg.get("load", "unloaded")
    if axle not in AXLES:
        return None, f"unknown axle {axle!r}; choose from {', '.join(AXLES)}"
    if load not in LOADS:
        return None, f"unknown load {load!r}; choose from {', '.join(LOADS)}"

    if algo not in ALGOS + ("es",):
        return None, f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS + ('es',))}"
    out = Path(args.resume or args.out or Path("runs") / f"{algo}_{axle}_{load}_s{args.seed}")
    cmd = " ".join(shlex.quote(a) for a in [sys.executable, sys.argv[0], *argv])
    return TrainOptions(axle=axle, algo=algo, load=load, out=out, resume=bool(args.resume), overwrite=args.overwrite,
                        hyperparams=args.hyperparams, seed=args.seed, n_envs=args.n_envs,
                        timesteps=None if args.timesteps is None else int(args.timesteps),
                        speed_kmh=args.speed_kmh, episode_s=args.episode_s, eval_freq=args.eval_freq,
                        eval_episodes=args.eval_episodes, final_episodes=args.final_episodes,
                        progress_bar=not args.no_progress, save_replay_buffer=args.save_replay_buffer,
                        drop_replay_buffer=bool(getattr(args, "drop_replay_buffer", False)),
                        trust_pickle=args.trust_pickle, command=cmd, resume_cfg=resume_cfg,
                        randomize=args.randomize), None


def check_writable(out: Path) -> str | None:
    """An error message if the run folder cannot be created or written, else None."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not os.access(out, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied")
    except OSError as e:
        return f"cannot write to the run folder {str(out)!r}: {e.strerror or e}"
    return None


def pinned(fn, threads: int):
    """``fn()`` with ``threads`` torch threads and one BLAS thread (the env's small products)."""
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(threads)  # the networks are small: one thread
    with threadpool_limits(limits=1, user_api="blas"):
        return fn()


def run_one(opts, prog: str) -> int:
    """One training run of ``opts`` (the SB3 experiment, or ``--algo es``)."""
    if opts.algo == "es":
        return main_train(opts, prog)
    return run(opts, prog)

