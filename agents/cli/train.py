"""Train an SB3 agent on TorsioRide-v0 (default: SAC, both axles suspended).

    torsioride-train --axle both                      # (or python train.py) default agent and budget
    torsioride-train --axle front --algo td3 --timesteps 200000 --out runs/td3_front
    torsioride-train --resume runs/sac_both_unloaded_s0                  # continue an interrupted run
    torsioride-train --resume runs/sac_both_unloaded_s0 --timesteps 100000  # train a finished one further
    torsioride-train --algo ppo --seeds 0-4 --jobs 2              # runs/ppo_both_unloaded_s0 ... _s4
    torsioride-train --axle both --randomize --out runs/rand      # domain-randomised training vehicles
    torsioride-train --storage runs/tune/x.log --study-name x --trial-id best --seeds 0-4  # a tuned trial

Ctrl-C (SIGINT) or SIGTERM stops after the current step and saves the run (atomically), exit
status 130 / 143; ``--resume DIR`` then continues it.  A non-empty run folder is refused unless
``--resume`` or ``--overwrite``; a lock stops two trainings writing one folder.  The run folder
(agents/learning/experiment.py) holds model.zip + vecnormalize.json (final), best_model.zip +
best_vecnormalize.json (best on the validation terrains), config.json, progress.json,
evaluations.npz / eval_log.csv, final_eval.json, tb/ (TensorBoard) and, with
--save-replay-buffer, replay_buffer.npz.  Training terrains use seeds < 10 000, the periodic
evaluation 20 000 + k, the final table 10 000 + k (the evaluate terrains).  See docs/agents.md.
"""

from __future__ import annotations

import argparse
import sys

from agents.learning.launch import check_numbers, check_writable, pinned, run_one, train_options
from agents.learning.multirun import run_many
from agents.runs.errors import AgentError, missing_tune_extra
from agents.runs.files import Interrupted, RunFileError
from torsioride_env.checks import one_line


def parse_args(argv, prog: str = "torsioride-train"):
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0], allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("--axle", default=None, help="suspended axle(s): front, rear or both (default both)")
    p.add_argument("--algo", default=None, help="sac (default), td3, ppo, or es (evolution strategies over a linear "
                                                "policy from scratch, agents/learning/es.py)")
    p.add_argument("--load", default=None, help="unloaded (default) or loaded")
    p.add_argument("--speed-kmh", type=float, default=None, help="forward speed in km/h (default: the env's, 5)")
    p.add_argument("--timesteps", type=float, default=None,
                   help="environment steps (all vehicles counted); default: n_timesteps of the hyperparameter file "
                        "(with --resume: the steps the run still has to do, or this many more)")
    p.add_argument("--seed", type=int, default=0, help="run seed (network init, exploration, training terrains)")
    p.add_argument("--n-envs", type=int, default=None, help="vehicles stepped together (default: hyperparameter file)")
    p.add_argument("--out", default=None, help="run folder (default runs/ALGO_AXLE_LOAD_sSEED)")
    p.add_argument("--hyperparams", default=None, help="zoo-style YAML file (default agents/hyperparams/ALGO.yml)")
    p.add_argument("--resume", default=None, metavar="DIR", help="continue the run in this folder")
    p.add_argument("--overwrite", action="store_true", help="replace the run files of an existing --out folder")
    p.add_argument("--save-replay-buffer", action="store_true",
                   help="SAC/TD3: save the replay buffer (replay_buffer.npz, large) so --resume continues with it")
    p.add_argument("--drop-replay-buffer", action="store_true",
                   help="with --resume: continue with an empty replay buffer and delete the saved one (default: a "
                        "saved buffer is loaded and kept up to date)")
    p.add_argument("--trust-pickle", action="store_true",
                   help="--resume an old-format (pickle) run folder: convert it first (agents.learning.convert)")
    p.add_argument("--episode-s", type=float, default=None, help="episode length in s (default: the env's)")
    p.add_argument("--eval-freq", type=int, default=None, help="env steps between periodic evaluations")
    p.add_argument("--eval-episodes", type=int, default=None, help="validation terrains per periodic evaluation")
    p.add_argument("--final-episodes", type=int, default=4, help="evaluation terrains of the final table")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1: the networks are small, one thread is the fastest on few cores); BLAS: 1")
    p.add_argument("--randomize", action="store_true",
                   help="domain randomisation of the training vehicles: per reset speed U[3, 12] km/h, load, roughness "
                        "x[0.5, 2], +-15 %% parameters, damper lag 5-30 ms (torsioride_env.randomize); validation "
                        "stays on the nominal vehicle")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--seeds", default=None, help="several run seeds (0-4, 0,3,7): one run folder each, OUT_sSEED")
    p.add_argument("--jobs", type=int, default=1, help="with --seeds: this many runs at once, in processes (default 1)")
    p.add_argument("--storage", default=None, help="with --trial-id: the tuning storage (journal file or RDB URL)")
    p.add_argument("--study-name", default=None, help="with --trial-id: the Optuna study")
    p.add_argument("--trial-id", default=None, help="train with this trial's hyperparameters (a number, or best)")
    return p.parse_args(argv)


def main(argv=None, prog: str = "torsioride-train") -> int:
    """The command line; returns the exit status (errors: one line on stderr, status 2)."""
    argv = sys.argv[1:] if argv is None else list(argv)

    def fail(msg: str, code: int = 2) -> int:
        print(f"{prog}: error: {one_line(msg)}", file=sys.stderr)
        return code

    args = parse_args(argv, prog)
    err = check_numbers(args)
    if err:
        return fail(err)

    try:
        many = args.seeds is not None or args.trial_id is not None or bool(args.storage or args.study_name)
        if (args.trial_id is not None or args.storage) and missing_tune_extra():
            return fail(missing_tune_extra())
        if not many:  # (several seeds, a tuning trial: agents.learning.multirun)
            opts, err = train_options(args, argv)
            if err:
                return fail(err)
            err = check_writable(opts.out)
            if err:
                return fail(err)
        if many:

            return run_many(args, argv, prog, lambda fn: pinned(fn, args.threads))
        return pinned(lambda: run_one(opts, prog), args.threads)

    except (AgentError, RunFileError) as e:
        return fail(str(e))
    except ValueError as e:  # bad environment kwargs (the env raises ValueError with the allowed values)
        return fail(str(e).splitlines()[0] if str(e) else "ValueError")
    except OSError as e:
        return fail(f"{e.strerror or e}{': ' + str(e.filename) if e.filename else ''}")
    except (KeyboardInterrupt, Interrupted):
        return fail("interrupted (not saved)", 130)


if __name__ == "__main__":
    sys.exit(main())
