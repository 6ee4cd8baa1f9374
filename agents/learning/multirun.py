"""Several training runs from one ``train.py`` command: ``--seeds`` and ``--trial-id``.

    train.py --algo ppo --seeds 0-4                       # runs/ppo_both_unloaded_s0 ... _s4
    train.py --algo ppo --seeds 0-4 --jobs 2 --out runs/X # runs/X_s0 ... runs/X_s4, 2 processes
    train.py --storage S --study-name NAME --trial-id 17 --seeds 0-4   # runs/NAME_t17_s0 ...
    train.py --storage S --study-name NAME --trial-id best            # runs/NAME_tN_s0 (--seed)

``--seeds`` takes ``A-B`` (inclusive), ``A,B,C`` or a mix (``0-2,7``).  One run folder per seed,
``OUT_sSEED`` (glob ``'OUT_s*'``), trained in sequence in this process, or with ``--jobs J`` in J
parallel processes (``python -m agents.cli.train`` per seed, its output prefixed ``[sSEED]``;
SIGINT/SIGTERM are passed on to them, each saves its run).  ``--trial-id N|best`` trains with
the hyperparameters and environment that trial N (or the best complete trial) of an Optuna study
(agents.learning.tuning) recorded; the algorithm, axle and load are the trial's.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from agents.learning.launch import check_writable, run_one, train_options
from agents.learning.tuning import trial_spec
from agents.runs.errors import AgentError

MAX_SEEDS = 1000


def parse_seeds(spec: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,3,7"``; ``"0-2,7"``.  Distinct, non-negative, in order given."""
    out: list[int] = []
    try:
        for part in str(spec).split(","):
            a, sep, b = part.strip().partition("-")
            lo, hi = int(a), int(b) if sep else int(a)
            if lo < 0 or hi < lo:
                raise ValueError
            out.extend(range(lo, hi + 1))
    except ValueError:
        raise AgentError(f"--seeds must look like 0-4, 0,3,7 or 0-2,7 (non-negative, A <= B), got {spec!r}") from None
    if len(set(out)) != len(out):
        raise AgentError(f"--seeds {spec!r} names a seed twice")
    if len(out) > MAX_SEEDS:
        raise AgentError(f"--seeds {spec!r}: {len(out)} seeds (at most {MAX_SEEDS})")
    return out


def apply_trial(args) -> dict | None:
    """Load ``--trial-id`` from the study; the trial's algo/axle/load/environment onto ``args``."""
    if args.trial_id is None:
        if args.storage or args.study_name:
            raise AgentError("--storage/--study-name select a tuning trial: give --trial-id N (or best) too")
        return None
    if not (args.storage and args.study_name):
        raise AgentError("--trial-id needs --storage and --study-name (the study of tune.py)")
    if args.hyperparams is not None:
        raise AgentError("--trial-id trains with the trial's hyperparameters: no --hyperparams")

    t = trial_spec(args.storage, args.study_name, str(args.trial_id))
    env = t["env"]
    for k, v in (("algo", t["algo"]), ("axle", env.get("axle")), ("load", env.get("load"))):
        given = getattr(args, k)
        if given is not None and given.lower() != v:
            raise AgentError(f"trial {t['number']} of {args.study_name!r} was tuned with {k}={v!r}, not {given!r}")
        setattr(args, k, v)
    for k in ("speed_kmh", "episode_s"):
        if getattr(args, k) is None and env.get(k) is not None:
            setattr(args, k, env[k])
    print(f"trial {t['number']} of study {args.study_name!r} ({t['state'].lower()}, validation A8 "
          f"{'-' if t['value'] is None else format(t['value'], '.4g')} m/s^2)", flush=True)
    return t


def run_folders(args, seeds: list[int], trial: dict | None) -> list[Path]:
    if args.out is not None:
        base = Path(args.out)
        return [base] if args.seeds is None else [Path(f"{base}_s{s}") for s in seeds]
    stem = f"{trial['study']}_t{trial['number']}" if trial else f"{(args.algo or 'sac').lower()}_{args.axle or 'both'}_{args.load or 'unloaded'}"
    return [Path("runs") / f"{stem}_s{s}" for s in seeds]


def _drop(argv: list[str], names: tuple[str, ...]) -> list[str]:
    """argv without the options ``names`` and their values (``--x v`` and ``--x=v`` forms)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in names:
            skip = True
        elif not a.startswith(tuple(n + "=" for n in names)):
            out.append(a)
    return out


def run_many(args, argv: list[str], prog: str, pinned=lambda fn: fn()) -> int:
    """``train.py`` with ``--seeds`` and/or ``--trial-id``: the exit status (first failure's).
    ``pinned(fn)`` runs the in-process trainings (threads pinned: agents.learning.launch.pinned)."""

    if args.resume:
        raise AgentError("--resume continues one run folder: no --seeds/--trial-id")
    if args.seeds is not None and ("--seed" in argv or any(a.startswith("--seed=") for a in argv)):
        raise AgentError("give either --seed or --seeds")
    trial = apply_trial(args)
    seeds = parse_seeds(args.seeds) if args.seeds is not None else [args.seed]
    folders = run_folders(args, seeds, trial)
    if args.jobs > 1 and len(seeds) > 1:
        return run_parallel(argv, seeds, folders, args.jobs, prog)

    for i, (seed, out) in enumerate(zip(seeds, folders)):
        args.seed, args.out = seed, str(out)
        opts, err = train_options(args, argv)
        if err is None:
            err = check_writable(opts.out)
        if err:
            raise AgentError(err)
        if trial:
            opts = dataclasses.replace(opts, hyperparams_dict=trial["hyperparams"],
                                       hyperparams=f"trial {trial['number']} of study {trial['study']!r} in {args.storage}",
                                       origin={"study": trial["study"], "trial": trial["number"]})
        if len(seeds) > 1:
            print(f"== seed {seed} ({i + 1} of {len(seeds)}): {out}", flush=True)
        rc = pinned(lambda: run_one(opts, prog))
        if rc:
            return rc
    if len(seeds) > 1:
        print(f"{prog}: {len(seeds)} runs done: {', '.join(map(str, folders))}")
    return 0


def _pump(proc, prefix: str) -> None:
    for line in proc.stdout:
        print(f"{prefix} {line}", end="", flush=True)


def run_parallel(argv: list[str], seeds: list[int], folders: list[Path], jobs: int, prog: str) -> int:
    """One ``python -m agents.cli.train`` process per seed, at most ``jobs`` at a time."""
    base = _drop(argv, ("--seeds", "--jobs", "--out", "--seed"))
    root = str(Path(__file__).resolve().parents[2])  # the children import this copy of agents/
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    queue = list(zip(seeds, folders))
    running: list[tuple[int, subprocess.Popen, threading.Thread]] = []
    status: dict[int, int] = {}
    stop: dict = {"signal": None}

    def forward(signum, frame):
        stop["signal"] = signum
        for _, p, _ in running:
            p.send_signal(signum)

    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while queue or running:
            while queue and len(running) < jobs and stop["signal"] is None:
                seed, out = queue.pop(0)
                cmd = [sys.executable, "-m", "agents.cli.train", *base, "--seed", str(seed), "--out", str(out),
                       "--no-progress"]
                p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                                     env=env)
                t = threading.Thread(target=_pump, args=(p, f"[s{seed}]"), daemon=True)
                t.start()
                running.append((seed, p, t))
                print(f"{prog}: seed {seed} -> {out} (pid {p.pid})", flush=True)
            for item in list(running):
                seed, p, t = item
                if p.poll() is not None:
                    t.join()
                    status[seed] = p.returncode
                    running.remove(item)
            if stop["signal"] is not None and not running:
                break
            time.sleep(0.2)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    failed = {s: rc for s, rc in status.items() if rc}
    print(f"{prog}: {len(status) - len(failed)} of {len(seeds)} runs done"
          + (f"; failed: {', '.join(f's{s} (exit {rc})' for s, rc in failed.items())}" if failed else "")
          + (f"; not started: {', '.join(f's{s}' for s, _ in queue)}" if queue else ""), flush=True)
    if stop["signal"] is not None:
        return 128 + int(stop["signal"])
    return next(iter(failed.values()), 0)
