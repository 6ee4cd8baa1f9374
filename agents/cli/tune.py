"""Tune an SB3 agent's hyperparameters with Optuna on a shared storage (journal file or RDB URL).

    torsioride-tune --algo ppo --axle both --search agents/hyperparams/search/ppo.yml \\
        --storage runs/tune/ppo_both.log --study-name ppo_both --n-trials 32 --timesteps 200000
    torsioride-tune --storage postgresql://user@host/db --study-name ppo_both ...   # a cluster
    torsioride-tune --storage runs/tune/ppo_both.log --study-name ppo_both --report trials.csv
    torsioride-train --storage runs/tune/ppo_both.log --study-name ppo_both --trial-id best --seeds 0-4

Every worker (any number, on any machines sharing the storage) runs the same command and takes
trials until the study holds --n-trials complete, pruned or running ones.  The objective is the
validation A(8) (m/s^2, terrain seeds 20000 + k), reported at each periodic evaluation to the
pruner.  Trial run folders: --runs-dir/trial_NNNN.  SIGTERM/SIGINT saves the running trial,
queues it again and exits 143/130.  See docs/tuning.md.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path

from agents.learning import tuning as T
from agents.learning.recipes import HYPERPARAMS_DIR, load_hyperparams, split_hyperparams
from agents.learning.search_space import check_against, grid, load_search_space
from agents.learning.tuning import PRUNERS, SAMPLERS, TuneSettings, load_study, write_report
from agents.runs.errors import AgentError, missing_tune_extra
from agents.runs.files import Interrupted, RunFileError
from torsioride_env.checks import number_option, one_line
from torsioride_env.envs.config import AXLES
from torsioride_env.params import LOADS


def parse_args(argv, prog: str):
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    a = p.add_argument
    a("--storage", required=True, help="journal file path (no server) or RDB URL, e.g. postgresql://user@host/db")
    a("--study-name", default=None, help="study name (default ALGO_AXLE_LOAD)")
    a("--report", default=None, metavar="CSV", help="write the study's trials table to this CSV file and exit")
    a("--algo", default="sac", help="sac (default), td3 or ppo")
    a("--axle", default="both", help="suspended axle(s): front, rear or both (default both)")
    a("--load", default="unloaded", help="unloaded (default) or loaded")
    a("--hyperparams", default=None, help="base zoo-style YAML file (default agents/hyperparams/ALGO.yml)")
    a("--search", default=None, help="search-space YAML (default agents/hyperparams/search/ALGO.yml)")
    a("--n-trials", type=int, default=8, help="trials of the study in all, over every worker (default 8)")
    a("--timesteps", type=float, default=None, help="environment steps per trial (default: the file's n_timesteps)")
    a("--sampler", default="tpe", help=f"{' | '.join(SAMPLERS)} (default tpe)")
    a("--pruner", default="median", help=f"{' | '.join(PRUNERS)} (default median)")
    a("--n-startup-trials", type=int, default=5,
      help="TPE: random trials first; median pruner: complete trials before it prunes (default 5)")
    a("--pruner-warmup", type=float, default=None, help="median pruner: no pruning before this many env steps "
      "of a trial (default a third of --timesteps)")
    a("--seed", type=int, default=0, help="run seed of every trial, and the samplers' seed (default 0)")
    a("--n-envs", type=int, default=None, help="vehicles stepped together (default: hyperparameter file)")
    a("--eval-freq", type=int, default=None, help="env steps between periodic evaluations (reports)")
    a("--eval-episodes", type=int, default=None, help="validation terrains per periodic evaluation")
    a("--episode-s", type=float, default=None, help="episode length in s (default: the env's)")
    a("--speed-kmh", type=float, default=None, help="forward speed in km/h (default: the env's, 5)")
    a("--runs-dir", default=None, help="trial run folders (default runs/tune/STUDY)")
    a("--max-retry", type=int, default=2, help="times a pre-empted or stale trial is queued again (default 2)")
    a("--heartbeat", type=int, default=60, help="RDB storage: heartbeat interval in s (stale after 2x; default 60)")
    a("--max-failures", type=int, default=T.MAX_FAILURES,
      help=f"a worker stops after this many failed trials in a row (default {T.MAX_FAILURES})")
    a("--fail-stale", type=float, default=None, metavar="SECONDS",
      help="at start, mark trials RUNNING for longer than SECONDS failed and queue them again (their workers "
           "are gone; a journal file has no heartbeat)")
    a("--threads", type=int, default=1, help="torch threads (default 1); BLAS: 1")
    return p.parse_args(argv)


def _check(args) -> str | None:
    checks = [number_option(v, name, 1) for name, v in (
        ("--n-trials", args.n_trials), ("--n-envs", args.n_envs), ("--eval-freq", args.eval_freq),
        ("--eval-episodes", args.eval_episodes), ("--threads", args.threads), ("--heartbeat", args.heartbeat),
        ("--max-failures", args.max_failures))]
    checks += [number_option(v, name, 0) for name, v in (
        ("--n-startup-trials", args.n_startup_trials), ("--max-retry", args.max_retry),
        ("--pruner-warmup", args.pruner_warmup), ("--fail-stale", args.fail_stale))]
    checks += [number_option(args.timesteps, "--timesteps", 1, 2**53)]
    checks += [number_option(v, name, 0, low_open=True) for name, v in (("--speed-kmh", args.speed_kmh),
                                                                        ("--episode-s", args.episode_s))]
    err = next((c for c in checks if c), None)
    if err:
        return err
    args.algo = args.algo.lower()
    for name, v, allowed in (("--algo", args.algo, ("sac", "td3", "ppo")), ("--axle", args.axle, AXLES),
                             ("--load", args.load, LOADS), ("--sampler", args.sampler, SAMPLERS),
                             ("--pruner", args.pruner, PRUNERS)):
        if v not in allowed:
            return f"unknown {name} {v!r}; choose from {', '.join(allowed)}"
    return None


def _settings(args):

    hp_file = args.hyperparams or str(HYPERPARAMS_DIR / f"{args.algo}.yml")
    hp = load_hyperparams(args.algo, hp_file)  # the project's loader: its format is the only one
    _, run = split_hyperparams(hp, args.algo)  # unknown keys: one line
    search = args.search or HYPERPARAMS_DIR / "search" / f"{args.algo}.yml"
    space = load_search_space(search, args.algo)
    check_against(space, hp, args.algo, str(search))  # before the first trial: every bound and choice parses
    timesteps = int(args.timesteps if args.timesteps is not None else float(run.get("n_timesteps", 1e5)))
    return TuneSettings(algo=args.algo, axle=args.axle, load=args.load, hyperparams=hp, hyperparams_file=hp_file,
                        space=space, timesteps=timesteps, seed=args.seed, sampler=args.sampler, pruner=args.pruner,
                        n_envs=args.n_envs, eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
                        episode_s=args.episode_s, speed_kmh=args.speed_kmh)


def _tune(args, argv, prog) -> int:
    import optuna


    s = _settings(args)
    name = args.study_name or f"{s.algo}_{s.axle}_{s.load}"
    g = grid(s.space, "--search") if s.sampler == "grid" else None
    n_trials = args.n_trials if g is None else min(args.n_trials, math.prod(len(v) for v in g.values()))
    sampler = T.trial_seeded_sampler(s.sampler, s.seed, g, args.n_startup_trials)
    warmup = int(args.pruner_warmup if args.pruner_warmup is not None else s.timesteps // 3)
    storage = T.open_storage(args.storage, args.heartbeat, args.max_retry)
    study = optuna.create_study(storage=storage, study_name=name, direction="minimize", sampler=sampler,
                                pruner=T.make_pruner(s.pruner, args.n_startup_trials, warmup), load_if_exists=True)
    T.check_study_settings(study, s)
    T.fail_stale(study, args.fail_stale, args.max_retry)
    runs = Path(args.runs_dir or Path("runs") / "tune" / name)
    cmd = " ".join(shlex.quote(a) for a in [sys.executable, sys.argv[0], *argv])
    obj = T.Objective(s, runs, sampler.seeds, cmd)
    print(f"{prog}: study {name!r} on {T._safe_url(args.storage)}: {s.algo} {s.axle}/{s.load}, {len(s.space)} "
          f"hyperparameters ({', '.join(s.space)}), {s.sampler} sampler, {s.pruner} pruner, {n_trials} trials of "
          f"{s.timesteps} steps; run folders in {runs}", flush=True)
    rc = T.work(study, obj, n_trials, args.max_retry, max_failures=args.max_failures)
    print(T.write_report(study, str(runs / "trials.csv")))
    return rc


def main(argv=None, prog: str = "torsioride-tune") -> int:
    """The command line; returns the exit status (errors: one line on stderr, status 2)."""
    argv = sys.argv[1:] if argv is None else list(argv)

    def fail(msg: str, code: int = 2) -> int:
        print(f"{prog}: error: {one_line(msg)}", file=sys.stderr)
        return code

    args = parse_args(argv, prog)
    err = _check(args) or missing_tune_extra()
    if err:
        return fail(err)

    try:
        if args.report:

            name = args.study_name or f"{args.algo}_{args.axle}_{args.load}"
            print(write_report(load_study(args.storage, name), args.report))
            return 0
        import torch
        from threadpoolctl import threadpool_limits

        torch.set_num_threads(args.threads)
        with threadpool_limits(limits=1, user_api="blas"):
            return _tune(args, argv, prog)
    except (AgentError, RunFileError) as e:
        return fail(str(e))
    except OSError as e:
        return fail(f"{e.strerror or e}{': ' + str(e.filename) if e.filename else ''}")
    except (KeyboardInterrupt, Interrupted):
        return fail("interrupted", 130)


if __name__ == "__main__":
    sys.exit(main())
