"""Hyperparameter tuning with Optuna on a shared storage; ``tune.py`` is its CLI.

Optuna is the coordinator, used as it is: a study lives in a storage that every worker opens,

* a journal file (``JournalStorage(JournalFileBackend(path))``: no server; Optuna's default
  symlink lock, safe on NFS), or
* an RDB URL (``RDBStorage``, e.g. ``postgresql://user@host/db``) with Optuna's heartbeat: a
  worker that dies (SIGKILL, node lost) leaves a trial whose heartbeat stops, the next worker to
  start a trial marks it failed and Optuna's ``RetryFailedTrialCallback`` queues it again.

Any number of workers on any number of machines join one study by starting the same command;
each takes trials until the study holds ``n_trials`` complete, pruned or running ones (counted
before each new trial: two workers asking at the same instant may both start the last one).
Pre-empted trials (SIGTERM/SIGINT: the run is saved, the worker exits 128 + signal) and trials
that fail on an OS error are queued again by the same ``RetryFailedTrialCallback`` (with the
journal file too); a trial whose training raises another error (the same parameters and seed
would fail again) is left failed.

Trial: one training run (:class:`agents.learning.experiment.ExperimentManager`, folder
``RUNS/trial_NNNN``) with the sampled hyperparameters (:mod:`agents.learning.search_space`) on the base
file's.  The objective, to minimise, is the validation A(8) in m/s^2 (terrain seeds 20 000 + k,
never the evaluation ones, 10 000 + k): at each periodic evaluation its mean over the validation
episodes is reported (``trial.report``) so that the pruner can stop the trial
(``trial.should_prune`` -> ``optuna.TrialPruned``); the trial's value is the A(8) of the
evaluation that saved ``best_model.zip`` (best validation return: the model the run delivers).
User attributes: run folder, worker (host:pid), git revision, package version, seeds (run, sampler), the full
hyperparameters and the environment settings (what ``train.py --trial-id`` retrains).

Samplers are seeded per trial: trial k draws with ``SeedSequence([seed, k])`` (a fresh
TPE/random/grid sampler over the study's history), so concurrent workers draw different
parameters and trial k's draw does not depend on which worker took it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.learning.experiment import ExperimentManager, TrainOptions
from agents.learning.search_space import apply, suggest
from agents.runs.errors import AgentError
from agents.runs.files import RunFileError, atomic_write
from agents.runs.provenance import git_revision, package_version
from torsioride_env.checks import short_text

SAMPLERS = ("tpe", "random", "grid")
PRUNERS = ("median", "halving", "none")


class TuneError(AgentError):
    """A user-facing tuning error (one line)."""


class Preempted(Exception):
    """SIGTERM/SIGINT stopped a trial's training (saved); the trial is queued again."""


# ----------------------------------------------------------------------------- storage, sampler, pruner
def retry_callback(max_retry: int):
    """Optuna's callback that queues a failed trial again with the same parameters:
    ``RetryFailedTrialCallback``, named ``RetryHeartbeatStaleTrialCallback`` since Optuna 4.9."""
    import warnings

    import optuna
    from optuna import storages

    cls = getattr(storages, "RetryHeartbeatStaleTrialCallback", None) or storages.RetryFailedTrialCallback
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return cls(max_retry=max_retry)


def open_storage(spec: str, heartbeat: int = 60, max_retry: int = 2):
    """An Optuna storage: an RDB URL (``scheme://...``, with heartbeat) or a journal file path."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    if "://" in spec:
        try:
            return _rdb(spec, heartbeat, max_retry)
        except ImportError as e:  # Optuna: "Failed to import DB access module"
            raise TuneError(f"storage {_safe_url(spec)}: no database driver for this URL ({e}); PostgreSQL: "
                            "pip install 'torsioride[postgres]' (psycopg 3), or name the driver: "
                            "postgresql+psycopg2://...") from None
        except Exception as e:  # noqa: BLE001 - SQLAlchemy's many kinds (no server, bad credentials...)
            raise TuneError(f"cannot open storage {_safe_url(spec)}: {type(e).__name__}: "
                            f"{(str(e).splitlines() or [''])[0][:200]}") from None
    path = Path(spec)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path)))
    except OSError as e:
        raise TuneError(f"cannot open journal file {spec}: {e.strerror or e}") from None


def _rdb(url: str, heartbeat: int, max_retry: int, attempts: int = 5):
    """``RDBStorage`` with heartbeat.  Workers that start together on an empty database race to
    create Optuna's tables (IntegrityError / ProgrammingError in one of them): retried after a
    pause that differs between processes, when the tables are there."""
    import time
    import warnings

    import optuna
    from sqlalchemy.exc import IntegrityError, ProgrammingError

    for k in range(attempts):
        try:
            with warnings.catch_warnings():  # the heartbeat is "experimental" since Optuna 2.9
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(url, heartbeat_interval=heartbeat, grace_period=2 * heartbeat,
                                                  heartbeat_stale_trial_callback=retry_callback(max_retry),
                                                  engine_kwargs=connect_timeout_kwargs(url))
        except (IntegrityError, ProgrammingError):
            if k == attempts - 1:
                raise
            time.sleep(0.5 + (os.getpid() % 16) / 10 + k)


CONNECT_TIMEOUT_S = 10  #: seconds a database connection may take (a server that accepts but never answers)


def connect_timeout_kwargs(url: str, seconds: int = CONNECT_TIMEOUT_S) -> dict:
    """SQLAlchemy ``engine_kwargs`` bounding the connection time of the URL's driver (PostgreSQL,
    MySQL: ``connect_timeout``; SQLite: ``timeout``, the wait for a locked file)."""
    scheme = url.split("://", 1)[0].split("+", 1)[0].lower()
    if scheme in ("postgresql", "postgres", "mysql", "mariadb"):
        return {"connect_args": {"connect_timeout": int(seconds)}}
    if scheme == "sqlite":
        return {"connect_args": {"timeout": int(seconds)}}
    return {}


def _safe_url(url: str) -> str:
    """The URL without its password (for messages)."""
    from urllib.parse import urlsplit

    try:
        u = urlsplit(url)
        if u.password:
            return url.replace(f":{u.password}@", ":***@", 1)
    except ValueError:
        pass
    return url


def trial_seed(seed: int, number: int) -> int:
    """The sampler seed of trial ``number`` of a study tuned with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(number)]).generate_state(1)[0])


def _make_sampler(kind: str, seed: int, grid: dict | None, n_startup: int):
    import optuna

    if kind == "tpe":
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=n_startup, constant_liar=True)
    if kind == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.GridSampler(grid, seed=seed)


def trial_seeded_sampler(kind: str, seed: int, grid: dict | None = None, n_startup: int = 5):
    """An Optuna sampler that delegates trial k to a fresh ``kind`` sampler seeded with
    :func:`trial_seed` (seed, k)."""
    from optuna.samplers import BaseSampler

    class TrialSeeded(BaseSampler):
        def __init__(self):
            self.inner = _make_sampler(kind, seed, grid, n_startup)
            self.seeds: dict[int, int] = {}

        def before_trial(self, study, trial):
            self.seeds[trial.number] = trial_seed(seed, trial.number)
            self.inner = _make_sampler(kind, self.seeds[trial.number], grid, n_startup)
            self.inner.before_trial(study, trial)

        def infer_relative_search_space(self, study, trial):
            return self.inner.infer_relative_search_space(study, trial)

        def sample_relative(self, study, trial, search_space):
            return self.inner.sample_relative(study, trial, search_space)

        def sample_independent(self, study, trial, param_name, param_distribution):
            return self.inner.sample_independent(study, trial, param_name, param_distribution)

        def after_trial(self, study, trial, state, values):
            self.inner.after_trial(study, trial, state, values)

        def reseed_rng(self):
            self.inner.reseed_rng()

    return TrialSeeded()


def make_pruner(kind: str, n_startup: int = 5, warmup_steps: int = 0):
    """Optuna's MedianPruner (``n_startup`` complete trials first, no pruning before ``warmup_steps``
    env steps), SuccessiveHalvingPruner, or NopPruner."""
    import optuna

    if kind == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=n_startup, n_warmup_steps=warmup_steps)
    if kind == "halving":
        return optuna.pruners.SuccessiveHalvingPruner()
    if kind == "none":
        return optuna.pruners.NopPruner()
    raise TuneError(f"unknown pruner {kind!r}; choose from {', '.join(PRUNERS)}")


# ----------------------------------------------------------------------------- the settings of a study
@dataclass
class TuneSettings:
    """What every worker of one study must agree on (checked against the study's first worker)."""

    algo: str
    axle: str
    load: str
    hyperparams: dict  #: the base entry (zoo-style, read by agents.learning.recipes.load_hyperparams)
    hyperparams_file: str
    space: dict  #: agents.learning.search_space entries
    timesteps: int
    seed: int = 0
    sampler: str = "tpe"
    pruner: str = "median"
    n_envs: int | None = None
    eval_freq: int | None = None
    eval_episodes: int | None = None
    episode_s: float | None = None
    speed_kmh: float | None = None

    def record(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("hyperparams_file")  # a path: may differ between machines
        return json.loads(json.dumps(d))


def check_study_settings(study, settings: TuneSettings) -> None:
    """Store the settings on a new study; refuse a worker whose settings differ from them."""
    rec = settings.record()
    have = study.user_attrs.get("settings")
    if have is None:
        study.set_user_attr("settings", rec)
        return
    diff = [k for k in sorted(set(rec) | set(have)) if rec.get(k) != have.get(k)]
    if diff:
        k = diff[0]
        raise TuneError(f"study {study.study_name!r} was created with other settings: {k}={have.get(k)!r}, this worker "
                        f"has {rec.get(k)!r}{f' (and {len(diff) - 1} more)' if len(diff) > 1 else ''}; "
                        "start it with the same options, or use another --study-name")


# ----------------------------------------------------------------------------- one trial
class TrialReporter:
    """Eval hook (ExperimentManager.eval_hooks): reports the validation A(8) to the trial after each
    periodic evaluation and stops the training when the pruner says so."""

    def __init__(self, trial):
        self.trial = trial
        self.pruned_at: int | None = None
        self.best: tuple[int, float] | None = None  # (step, A8) of the best-return evaluation
        self.last: tuple[int, float] | None = None

    def __call__(self, eval_cb) -> bool:
        a8 = float(eval_cb.ride_metrics.get("A8", math.nan))
        step = int(eval_cb.num_timesteps)
        self.last = (step, a8)
        if self.best is None or eval_cb.last_mean_reward >= eval_cb.best_mean_reward:
            self.best = (step, a8)
        self.trial.report(a8, step)
        if self.trial.should_prune():
            self.pruned_at = step
            return False
        return True


class Objective:
    """``objective(trial)`` of ``study.optimize``: one training run (module docstring)."""

    def __init__(self, settings: TuneSettings, runs_dir: Path, sampler_seeds: dict, command: str = ""):
        self.s, self.runs_dir, self.sampler_seeds, self.command = settings, Path(runs_dir), sampler_seeds, command

    def trial_options(self, trial, hp: dict):

        s = self.s
        out = self.runs_dir / f"trial_{trial.number:04d}"
        return TrainOptions(axle=s.axle, algo=s.algo, load=s.load, out=out, overwrite=True,
                            hyperparams=f"{s.hyperparams_file} + trial {trial.number} of study "
                                        f"{trial.study.study_name!r}",
                            hyperparams_dict=hp, seed=s.seed, timesteps=s.timesteps, speed_kmh=s.speed_kmh,
                            episode_s=s.episode_s, eval_freq=s.eval_freq, eval_episodes=s.eval_episodes,
                            progress_bar=False, command=self.command,
                            origin={"study": trial.study.study_name, "trial": trial.number})

    def record_attrs(self, trial, opts, hp: dict) -> None:

        s = self.s
        attrs = {"run_dir": str(opts.out.resolve()), "worker": f"{platform.node()}:{os.getpid()}", "git": git_revision(),
                 "version": package_version(), "algo": s.algo, "timesteps": s.timesteps,
                 "seeds": {"run": s.seed, "sampler": self.sampler_seeds.get(trial.number)},
                 "env": {"axle": s.axle, "load": s.load, "speed_kmh": s.speed_kmh, "episode_s": s.episode_s},
                 "hyperparams": hp, "interrupted": None, "os_error": None}  # (a retried trial inherits them)
        for k, v in attrs.items():
            trial.set_user_attr(k, v)

    def __call__(self, trial) -> float:
        """One trial; the error that failed it, if any, is kept in ``self.error`` (one line)."""
        import optuna

        self.interrupted = self.os_error = self.error = None
        try:
            return self._trial(trial)
        except optuna.TrialPruned:
            raise
        except Exception as e:
            self.error = short_text(f"{type(e).__name__}: {e}")
            raise

    def _trial(self, trial) -> float:
        import optuna

        hp = apply(self.s.hyperparams, suggest(trial, self.s.space))
        if self.s.n_envs is not None:
            hp["n_envs"] = int(self.s.n_envs)
        opts = self.trial_options(trial, hp)
        self.record_attrs(trial, opts, hp)
        opts.out.mkdir(parents=True, exist_ok=True)
        print(f"trial {trial.number}: {json.dumps(trial.params)} -> {opts.out}", flush=True)
        exp, rep = ExperimentManager(opts), TrialReporter(trial)
        try:
            exp.setup_experiment()
            exp.create_envs()
            exp.create_model()
            exp.create_callbacks()
            exp.eval_hooks.append(rep)
            sig = exp.learn()
        except OSError as e:  # disk full, file system gone: worth another try, elsewhere or later
            self.os_error = f"{e.strerror or e}{': ' + str(e.filename) if e.filename else ''}"
            trial.set_user_attr("os_error", self.os_error)
            raise
        finally:
            exp.close()
        if sig is not None:
            self.interrupted = sig
            trial.set_user_attr("interrupted", signal.Signals(sig).name)
            raise Preempted(signal.Signals(sig).name)
        if rep.pruned_at is not None:
            raise optuna.TrialPruned(f"validation A8 {rep.last[1]:.4g} m/s^2 at step {rep.pruned_at}")
        if rep.best is None:
            raise TuneError("no periodic evaluation ran (timesteps < eval_freq?)")
        trial.set_user_attr("best_step", rep.best[0])
        return rep.best[1]


# ----------------------------------------------------------------------------- the worker
#: errors that fail one trial and let the worker go on (bad sampled values, a diverged run...)
CATCH = (AgentError, RunFileError, ValueError, RuntimeError, FloatingPointError, Preempted, OSError)
_BUDGET_STATES = ("COMPLETE", "PRUNED", "RUNNING")


def budget_used(study) -> int:
    """Trials that count against ``n_trials``: complete, pruned or running."""
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=tuple(TrialState[s] for s in _BUDGET_STATES)))


def running_trials(study) -> list:
    """The study's RUNNING trials (a worker's, or one a killed worker left behind)."""
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))


def fail_stale(study, seconds: float | None, max_retry: int = 2, log=print) -> int:
    """Report the RUNNING trials at a worker's start; with ``seconds``, mark those started more
    than ``seconds`` ago failed (their workers are gone: a journal has no heartbeat) and queue
    them again (Optuna's retry callback).  Returns how many were failed."""
    import datetime

    from optuna.trial import TrialState

    running = running_trials(study)
    if not running:
        return 0
    now = datetime.datetime.now()
    ages = {t.number: (now - t.datetime_start).total_seconds() if t.datetime_start else 0.0 for t in running}
    if seconds is None:
        log(f"note: {len(running)} trial{'s' if len(running) != 1 else ''} of study {study.study_name!r} "
            f"RUNNING ({', '.join(f'{n}: {a:.0f} s' for n, a in ages.items())}); they count against --n-trials. If "
            f"their workers are gone, --fail-stale SECONDS marks those running longer than SECONDS failed and "
            f"queues them again")
        return 0
    retry, n = retry_callback(max_retry), 0
    for t in running:
        if ages[t.number] > seconds:
            study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
            retry(study, study._storage.get_trial(t._trial_id))
            n += 1
            log(f"trial {t.number} RUNNING for {ages[t.number]:.0f} s > {seconds:g} s: marked failed, queued again")
    return n


MAX_FAILURES = 3  #: consecutive failed trials after which a worker stops


def work(study, objective: Objective, n_trials: int, max_retry: int = 2, log=print,
         max_failures: int = MAX_FAILURES) -> int:
    """Take trials until the study holds ``n_trials`` (complete, pruned, running); exit status.
    A worker whose last ``max_failures`` trials failed stops (status 1) with the last error."""
    import warnings

    import optuna
    from optuna.trial import TrialState

    retry = retry_callback(max_retry)

    def after(study, ft):
        why = ft.user_attrs.get("interrupted") or ft.user_attrs.get("os_error")
        if ft.state == TrialState.FAIL and why:
            n = len(ft.system_attrs.get("retry_history", [])) + 1
            retry(study, ft)
            log(f"trial {ft.number} stopped ({why}): " + (f"queued again (retry {n} of {max_retry})"
                                                          if n <= max_retry else f"not retried ({max_retry} retries)"))

    done = failed = 0
    while True:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)  # RDB with heartbeat: dead workers' trials, retried
        used = budget_used(study)
        if used >= n_trials:
            running = len(running_trials(study))
            log(f"study {study.study_name!r} holds {used} of {n_trials} trials"
                f"{f' ({running} running)' if running else ''}: this worker stops "
                f"after {done} trial{'s' if done != 1 else ''}")
            return 0
        study.optimize(objective, n_trials=1, catch=CATCH, callbacks=[after], gc_after_trial=False)
        done += 1
        if objective.interrupted is not None:
            return 128 + int(objective.interrupted)
        if objective.os_error is not None:
            log(f"error: {objective.os_error}; this worker stops (the trial is queued again)")
            return 1
        failed = failed + 1 if getattr(objective, "error", None) is not None else 0
        if failed >= max_failures:
            log(f"error: {failed} trials in a row failed, the last with: {objective.error}; this worker stops "
                f"(--max-failures sets how many)")
            return 1


# ----------------------------------------------------------------------------- report, trials for train.py
def load_study(storage_spec: str, study_name: str, storage=None):
    import optuna

    if storage is None and "://" not in storage_spec and not Path(storage_spec).is_file():
        raise TuneError(f"no journal file {storage_spec} (the --storage of tune.py)")
    storage = storage or open_storage(storage_spec)
    try:
        return optuna.load_study(study_name=study_name, storage=storage)
    except KeyError:
        names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
        raise TuneError(f"no study {study_name!r} in {_safe_url(storage_spec)} (studies: {', '.join(names) or 'none'})") from None


def write_report(study, path: str) -> str:
    """One row per trial (Optuna's ``trials_dataframe``: number, value = validation A8 in m/s^2,
    times, params_*, user_attrs_* except the full hyperparameters, state) to CSV; a summary line."""
    df = study.trials_dataframe()
    if df.empty:
        raise TuneError(f"study {study.study_name!r} has no trials yet")
    df = df.drop(columns=[c for c in df.columns if c == "user_attrs_hyperparams"]).rename(columns={"value": "value_A8"})

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, df.sort_values("number").to_csv(index=False))  # workers may write it at once
    counts = df["state"].value_counts().to_dict()
    summary = ", ".join(f"{n} {s.lower()}" for s, n in sorted(counts.items()))
    done = df[df["state"] == "COMPLETE"]
    best = "" if done.empty else (f"; best: trial {int(done.loc[done['value_A8'].idxmin(), 'number'])}, "
                                  f"validation A8 {done['value_A8'].min():.4g} m/s^2")
    return f"{len(df)} trials ({summary}){best}; table written to {path}"


def trial_spec(storage_spec: str, study_name: str, trial_id: str) -> dict:
    """What ``train.py --trial-id N|best`` retrains: the trial's algo, environment, hyperparameters."""
    from optuna.trial import TrialState

    study = load_study(storage_spec, study_name)
    if trial_id == "best":
        done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if not done:
            raise TuneError(f"study {study_name!r} has no complete trial yet")
        t = min(done, key=lambda t: t.value)
    else:
        try:
            n = int(trial_id)
        except ValueError:
            raise TuneError(f"--trial-id must be a trial number or 'best', got {trial_id!r}") from None
        t = next((t for t in study.get_trials(deepcopy=False) if t.number == n), None)
        if t is None:
            raise TuneError(f"study {study_name!r} has no trial {n} (0..{len(study.trials) - 1})")
    ua = t.user_attrs
    if not isinstance(ua.get("hyperparams"), dict) or "env" not in ua:
        raise TuneError(f"trial {t.number} of {study_name!r} has no recorded hyperparameters (not made by tune.py?)")
    if t.state != TrialState.COMPLETE:
        print(f"note: trial {t.number} is {t.state.name.lower()}, not complete", file=sys.stderr)
    return {"number": t.number, "study": study_name, "algo": ua["algo"], "hyperparams": ua["hyperparams"],
            "env": ua["env"], "value": t.value, "state": t.state.name}
