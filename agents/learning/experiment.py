"""One training run of an SB3 agent on TorsioRide-v0, in rl-zoo3's ``ExperimentManager`` shape.

``ExperimentManager(opts)`` then ``setup_experiment()`` (configuration: new, or resumed from the
run folder), ``create_envs()``, ``create_model()``, ``create_callbacks()``, ``learn()`` (stops
cleanly on SIGINT/SIGTERM), ``save()`` (atomic) and ``final_evaluation()``; :func:`run` chains
them.  ``train.py`` / ``torsioride-train`` (:mod:`agents.cli.train`) is the command line over it.

Run folder (every file written atomically: temporary file, then rename)::

    config.json             configuration, hyperparameters, spaces, command, versions, history
    progress.json           steps done, gradient updates, best validation return, complete or not,
                            the replay buffer's size and SHA-256 (if saved)
    model.zip               final (or interrupted) model    vecnormalize.json       its normalisation
    best_model.zip          best on the validation terrains best_vecnormalize.json  its normalisation
    replay_buffer.npz       SAC/TD3 with --save-replay-buffer only
    evaluations.npz, eval_log.csv, final_eval.json          logs (eval_log.csv: returns and validation
                            ride metrics per evaluation), the final table
    tb/ALGO_N/              TensorBoard events and progress.csv (SB3's logger: train/*, rollout/*,
                            eval/A8, eval/a_v, eval/rms_w_*, eval/damper_power, ...; agents.learning.ridelog)
    train.lock              held (filelock) while a training writes the folder; train.lock.pid its owner

Terrain seeds: training < 10 000, periodic evaluation 20 000 + k, final table 10 000 + k.
"""

from __future__ import annotations

import os
import platform
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from agents.evaluation.episodes import add_changes, eval_seeds, format_table, make_vec_env, run_episodes, summarise
from agents.learning.callbacks import REGISTRY as CALLBACK_CLASSES
from agents.learning.convert import convert
from agents.learning.policies import PolicyController
from agents.learning.recipes import HYPERPARAMS_DIR, RecipeError, load_hyperparams, make_callbacks, parse_recipe
from agents.learning.ridelog import CSV_HEADERS, CSV_KEYS, RideEval, ride_logger
from agents.learning.sb3 import build_model, make_sb3_vec_env, restore_weights
from agents.runs.errors import AgentError
from agents.runs.files import (
    Interrupted,
    RunLock,
    apply_vecnormalize,
    atomic_write,
    atomic_write_json,
    load_replay_buffer,
    read_json,
    read_vecnormalize,
    save_model,
    save_replay_buffer,
    save_vecnormalize,
    spaces_record,
)
from agents.runs.provenance import git_revision, package_version
from torsioride_env.control.laws import passive
from torsioride_env.randomize import RandomizationRanges
from torsioride_env.sb3 import VALID_SEED_BASE

ENV_ID = "TorsioRide-v0"
FORMAT = 2  #: run-folder format: config.json with "spaces", JSON normalisation, progress.json
#: files a training writes (what --overwrite removes; anything else in the folder is left alone)
RUN_FILES = ("config.json", "progress.json", "model.zip", "vecnormalize.json", "best_model.zip",
             "best_vecnormalize.json", "replay_buffer.npz", "evaluations.npz", "eval_log.csv", "final_eval.json",
             "vecnormalize.pkl", "best_vecnormalize.pkl", "replay_buffer.pkl")


def remove_stale_temporaries(folder: Path) -> None:
    """Delete the temporary files a killed save left (``.NAME.*.tmp`` of the run files)."""
    for name in RUN_FILES:
        for tmp in folder.glob(f".{name}.*.tmp"):
            try:
                tmp.unlink()
            except OSError:
                pass


@dataclass
class TrainOptions:
    """What the command line gathers (None: from the hyperparameter file or the resumed run)."""

    axle: str = "both"
    algo: str = "sac"
    load: str = "unloaded"
    out: Path = Path("runs/run")
    resume: bool = False
    overwrite: bool = False
    hyperparams: str | None = None
    timesteps: int | None = None
    seed: int = 0
    n_envs: int | None = None
    speed_kmh: float | None = None
    episode_s: float | None = None
    eval_freq: int | None = None
    eval_episodes: int | None = None
    final_episodes: int = 4
    progress_bar: bool = True
    save_replay_buffer: bool = False
    #: with ``resume``: delete the replay buffer the run saved instead of keeping it up to date
    drop_replay_buffer: bool = False
    trust_pickle: bool = False
    command: str = ""
    resume_cfg: dict = field(default_factory=dict)
    #: hyperparameters as a dict (a tuning trial's, agents.learning.tuning) instead of the file ``hyperparams``
    #: (then only its label in config.json); ``origin``: where they came from (study, trial), kept
    hyperparams_dict: dict | None = None
    origin: dict | None = None
    #: domain randomisation of the training vehicles (torsioride_env.randomize, default ranges)
    randomize: bool = False


# ----------------------------------------------------------------------------- callbacks
class StopOnSignal(BaseCallback):
    """Returns False (SB3 then ends ``learn`` after the current step) once ``flag["signal"]`` is set."""

    def __init__(self, flag: dict):
        super().__init__()
        self.flag = flag

    def _on_step(self) -> bool:
        return self.flag.get("signal") is None


class SaveBest(BaseCallback):
    """``callback_on_new_best`` of the EvalCallback: best model, its normalisation and the best
    return saved atomically (the return in ``progress.json``, so a resumed run keeps it)."""

    def __init__(self, exp: "ExperimentManager"):
        super().__init__()
        self.exp = exp

    def _on_step(self) -> bool:
        out = self.exp.out
        save_model(self.model, out / "best_model.zip")
        vn = self.model.get_vec_normalize_env()
        if vn is not None:
            save_vecnormalize(vn, out / "best_vecnormalize.json")
        self.exp.progress["best_mean_reward"] = float(self.parent.best_mean_reward)
        self.exp.write_progress(complete=False)
        return True


class EvalLog(BaseCallback):
    """``callback_after_eval``: one line per periodic evaluation appended to eval_log.csv (returns,
    then the validation ride metrics, agents.learning.ridelog.CSV_KEYS; an older file keeps its columns),
    then the ``hooks`` (callables of the EvalCallback; one returning False stops the training)."""

    HEADER = ",".join(("timesteps", "mean_return", "std_return", "best_mean_return", "wall_s") + CSV_HEADERS)

    def __init__(self, path: Path, t0: float, hooks: list | None = None):
        super().__init__()
        self.path, self.t0, self.hooks = path, t0, hooks if hooks is not None else []

    def _on_step(self) -> bool:
        p = self.parent
        old = self.path.read_text() if self.path.exists() else self.HEADER + "\n"
        ride = [f"{p.ride_metrics.get(k, float('nan')):.6g}" for k in CSV_KEYS] if old.startswith(self.HEADER) else []
        line = ",".join([f"{self.num_timesteps}", f"{p.last_mean_reward:.6g}", f"{np.std(p.evaluations_results[-1]):.6g}",
                         f"{p.best_mean_reward:.6g}", f"{time.time() - self.t0:.1f}", *ride])
        atomic_write(self.path, old + line + "\n")
        return all([hook(p) is not False for hook in self.hooks])


class ResumableEval(RideEval):
    """EvalCallback (logging the ride metrics, agents.learning.ridelog) that starts from a resumed run's best
    return and evaluation log."""

    def __init__(self, *args, best_mean_reward: float = -np.inf, previous: Path | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.best_mean_reward = float(best_mean_reward)
        if previous is not None and previous.is_file():
            try:
                with np.load(previous, allow_pickle=False) as z:
                    self.evaluations_timesteps = list(z["timesteps"])
                    self.evaluations_results = [list(r) for r in z["results"]]
                    self.evaluations_length = [list(r) for r in z["ep_lengths"]]
            except (OSError, KeyError, ValueError):
                print(f"note: could not read {previous}; the evaluation log restarts", file=sys.stderr)


# ----------------------------------------------------------------------------- the run
class ExperimentManager:
    def __init__(self, opts: TrainOptions):
        self.opts = opts
        self.out = Path(opts.out)
        self.lock = RunLock(self.out)
        self.signal_flag: dict = {"signal": None}
        self.progress: dict = {}
        self.eval_hooks: list = []  #: called after each periodic evaluation (EvalLog), e.g. Optuna's reports

    # -- configuration
    def setup_experiment(self) -> None:
        """Lock the folder, refuse a used one (unless resume/overwrite), build the configuration."""
        self.lock.acquire()
        o = self.opts
        if o.resume:
            self._setup_resume()
        else:
            self._clear_or_refuse()
            self._setup_new()

    def _clear_or_refuse(self) -> None:
        used = sorted(p.name for p in self.out.iterdir() if p.name not in (self.lock.path.name, self.lock.pid_path.name))
        if not used:
            return
        if not self.opts.overwrite:
            raise AgentError(f"run folder {self.out} is not empty ({', '.join(used[:3])}{', ...' if len(used) > 3 else ''}):"
                             f" use --resume {self.out} to continue it or --overwrite to replace it")
        for name in RUN_FILES:
            if (self.out / name).is_file():
                (self.out / name).unlink()
        remove_stale_temporaries(self.out)
        if (self.out / "tb").is_dir():
            shutil.rmtree(self.out / "tb")

    def _setup_new(self) -> None:
        o = self.opts
        hp_file = o.hyperparams or str(HYPERPARAMS_DIR / f"{o.algo}.yml")
        hp_raw = dict(o.hyperparams_dict) if o.hyperparams_dict is not None else load_hyperparams(o.algo, hp_file)
        self.recipe = parse_recipe(hp_raw, o.algo)  # parsed once for the whole start
        run = self.recipe.run
        env_kwargs = {"axle": o.axle, "load": o.load, **run.get("env_kwargs", {})}
        if o.speed_kmh is not None:
            env_kwargs["speed_kmh"] = o.speed_kmh
        if o.episode_s is not None:
            env_kwargs["episode_s"] = o.episode_s
        timesteps = int(o.timesteps if o.timesteps is not None else float(run.get("n_timesteps", 1e5)))
        self.config = {"algo": o.algo, "axle": o.axle, "load": o.load, "env_id": ENV_ID, "env_kwargs": env_kwargs,
                       "hyperparams": hp_raw, "hyperparams_file": hp_file, "seed": o.seed, "format": FORMAT,
                       "history": [], **({"origin": o.origin} if o.origin else {})}
        if o.randomize:  # the ranges in force, recorded (a resumed run keeps them)
            from dataclasses import asdict


            self.config["randomize"] = asdict(RandomizationRanges())
        self._settings(run, timesteps)
        self.progress = {"num_timesteps": 0, "n_updates": 0, "episode_num": 0, "target_timesteps": timesteps,
                         "best_mean_reward": -np.inf, "complete": False}
        self.learn_steps = timesteps

    def _settings(self, run: dict, timesteps: int) -> None:
        o, c = self.opts, self.config
        residual_span = run.get("residual_span")
        c.update({"n_envs": o.n_envs or int(run.get("n_envs", 1)), "timesteps": timesteps,
                  "eval_freq": o.eval_freq or int(run.get("eval_freq", 50_000)),
                  "n_eval_episodes": o.eval_episodes or int(run.get("n_eval_episodes", 4)),
                  "frame_stack": int(run.get("frame_stack", 1) or 1),
                  "action_param": run.get("action_param", "affine") or "affine",
                  **({} if residual_span is None else {"residual_span": float(residual_span)}),
                  "seeds": {"train": "< 10000 (drawn from the run seed)", "validation": "20000 + k",
                            "evaluation": "10000 + k"}})

    def _setup_resume(self) -> None:
        o = self.opts
        cfg = o.resume_cfg or read_json(self.out / "config.json", "run configuration")
        if cfg.get("format") != FORMAT or "spaces" not in cfg:
            if not o.trust_pickle:
                raise AgentError(f"run folder {self.out} is in the old (pickle) format: convert it with "
                                 f"'python -m agents.learning.convert {self.out} --trust-pickle' (or pass --trust-pickle)")

            for line in convert(self.out):
                print(f"converted {self.out}: {line}")
            cfg = read_json(self.out / "config.json", "run configuration")
        if not (self.out / "model.zip").is_file():
            raise AgentError(f"--resume {self.out}: no model.zip (not a run folder, or nothing was saved)")
        if not (self.out / "progress.json").is_file():  # progress.json is written last: the save is complete
            raise AgentError(f"--resume {self.out}: no complete save (progress.json is missing: the run stopped "
                             f"during its first save); start it again with --overwrite")
        remove_stale_temporaries(self.out)
        self.progress = read_json(self.out / "progress.json", "run progress")
        try:
            done, target = int(self.progress["num_timesteps"]), int(self.progress["target_timesteps"])
            float(self.progress["best_mean_reward"])
        except (KeyError, TypeError, ValueError) as e:
            raise AgentError(f"corrupt run progress {self.out / 'progress.json'}: {e}") from None
        self.buffer_at_start = self.progress.get("replay_buffer")
        self.config = cfg
        if not isinstance(cfg.get("hyperparams"), dict):
            raise AgentError(f"corrupt run configuration {self.out / 'config.json'}: no 'hyperparams' mapping")
        self.recipe = parse_recipe(cfg["hyperparams"], cfg.get("algo"))
        run = self.recipe.run
        if o.n_envs is not None or o.eval_freq is not None or o.eval_episodes is not None:
            self._settings(run, int(cfg["timesteps"]))
        if o.timesteps is not None:
            self.learn_steps = int(o.timesteps)
        elif done < target:
            self.learn_steps = target - done
        else:
            raise AgentError(f"run {self.out} is complete ({done} of {target} steps): pass --timesteps N to train further")
        self.progress["target_timesteps"] = done + self.learn_steps

    # -- environments and model
    def create_envs(self) -> None:
        from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize


        c, r = self.config, self.recipe
        span = c.get("residual_span")
        kw = {"action_param": c["action_param"], "residual_span": span, "observe_base": r.observe_base}
        seed = c["seed"] + 7919 * len(c["history"])  # a resumed run draws new training terrains
        self.train_env = make_sb3_vec_env(c["env_kwargs"], c["n_envs"], "train", seed=seed,
                                          twin=r.twin_reward, randomize=c.get("randomize"),
                                          **kw)  # the twin and the randomisation: training only
        self.eval_env = make_sb3_vec_env(c["env_kwargs"], c["n_eval_episodes"], "fixed", seed_base=VALID_SEED_BASE, **kw)
        norm_kw = r.normalize
        gamma = float(c["hyperparams"].get("gamma", 0.99))
        if norm_kw:
            self.train_env = VecNormalize(self.train_env, gamma=gamma, **norm_kw)
            if self.opts.resume:  # the statistics the model was trained with (read_json: missing -> one line)
                apply_vecnormalize(self.train_env, read_vecnormalize(self.out / "vecnormalize.json"))
            self.eval_env = VecNormalize(self.eval_env, training=False, norm_obs=self.train_env.norm_obs,
                                         norm_reward=False, clip_obs=self.train_env.clip_obs, gamma=gamma)
        if c["frame_stack"] > 1:
            self.train_env = VecFrameStack(self.train_env, c["frame_stack"])
            self.eval_env = VecFrameStack(self.eval_env, c["frame_stack"])

    def create_model(self) -> None:
        c = self.config
        self.model = build_model(c, self.train_env, seed=c["seed"], tensorboard_log=str(self.out / "tb"),
                                 recipe=self.recipe)
        self.model.set_logger(ride_logger(str(self.out / "tb"), c["algo"], not self.opts.resume))  # + progress.csv
        if self.opts.resume:
            restore_weights(self.model, self.out / "model.zip")
            self.model.num_timesteps = int(self.progress["num_timesteps"])
            self.model._n_updates = int(self.progress.get("n_updates", 0))
            self.model._episode_num = int(self.progress.get("episode_num", 0))
            self._restore_replay_buffer()
        if self.opts.resume and spaces_record(self.model) != c["spaces"]:
            raise AgentError(f"--resume {self.out}: the environment's spaces differ from the run's")
        c["spaces"] = spaces_record(self.model)

    def _restore_replay_buffer(self) -> None:
        rec = self.progress.get("replay_buffer")
        if rec and self.opts.drop_replay_buffer:
            print("note: resuming with an empty replay buffer (--drop-replay-buffer: the saved one is deleted "
                  "at the next save)", file=sys.stderr)
        elif rec and hasattr(self.model, "replay_buffer"):
            load_replay_buffer(self.model.replay_buffer, self.out / rec["file"], rec)
            print(f"resumed with the replay buffer ({rec['size']} transitions per vehicle)", flush=True)
        elif hasattr(self.model, "replay_buffer"):
            print("note: resuming with an empty replay buffer (none saved; --save-replay-buffer saves it)",
                  file=sys.stderr)

    def create_callbacks(self) -> None:
        c = self.config
        self.t0 = time.time()
        every = max(min(c["eval_freq"], self.learn_steps) // c["n_envs"], 1)  # >= 1 evaluation even for a short run
        self.eval_cb = ResumableEval(self.eval_env, n_eval_episodes=c["n_eval_episodes"], eval_freq=every,
                                     best_model_save_path=None, log_path=str(self.out), deterministic=True, verbose=0,
                                     callback_on_new_best=SaveBest(self), callback_after_eval=EvalLog(
                                         self.out / "eval_log.csv", self.t0, self.eval_hooks),
                                     best_mean_reward=float(self.progress["best_mean_reward"]),
                                     previous=self.out / "evaluations.npz" if self.opts.resume else None)
        try:
            recipe_cbs = make_callbacks(self.recipe.callbacks, CALLBACK_CLASSES)
        except RecipeError as e:
            raise AgentError(str(e)) from None
        self.callbacks = CallbackList([self.eval_cb, StopOnSignal(self.signal_flag), *recipe_cbs])

    # -- learning, saving
    def _on_signal(self, signum, frame) -> None:
        if self.signal_flag["signal"] is not None and not self.saving:
            raise Interrupted(signal.Signals(signum).name)
        self.signal_flag["signal"] = signum
        if not self.saving:
            print(f"\n{signal.Signals(signum).name}: stopping after this step and saving "
                  f"(again to abort without saving)", file=sys.stderr, flush=True)

    def learn(self) -> int | None:
        """Train; returns the signal number if SIGINT/SIGTERM stopped the run (already saved), else None."""
        self.saving = False
        main_thread = threading.current_thread() is threading.main_thread()  # signals: main thread only
        handlers = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)} if main_thread else {}
        try:
            self.steps0 = self.model.num_timesteps
            self.write_config()
            print(self.describe_training(), flush=True)
            starts = self.config["hyperparams"].get("learning_starts")
            if starts is not None and self.steps0 + self.learn_steps < int(starts):
                print(f"warning: {self.steps0 + self.learn_steps} steps in all are below learning_starts = {int(starts)}: "
                      f"the agent takes no gradient step and stays at its initial policy", file=sys.stderr, flush=True)
            self.model.learn(total_timesteps=self.learn_steps, callback=self.callbacks, tb_log_name=self.config["algo"],
                             progress_bar=self.opts.progress_bar, reset_num_timesteps=not self.opts.resume)
            self.saving = True
            self.wall = time.time() - self.t0
            self.save()
        finally:
            for s, h in handlers.items():
                signal.signal(s, h)
        return self.signal_flag["signal"]

    def describe_training(self) -> str:
        """One line: algorithm, budget, task, track, action (base law) and recipe file."""
        c = self.config
        kw = c["env_kwargs"]
        track = kw.get("obs_mode", "sensors")
        ap = c.get("action_param") or "affine"
        twin, obs_base = self.recipe.twin_reward, self.recipe.observe_base
        act = (f"residual over {ap.split(':', 1)[1]} (span {c.get('residual_span') or 0.5})" if ap.startswith("residual:")
               else {"log_ratio": "log damping ratio, from scratch", "affine": "damping, from scratch"}.get(ap, ap))
        return (f"training {c['algo'].upper()} for {self.learn_steps} steps ({c['n_envs']} vehicles) into {self.out}: "
                f"axle {c['axle']}, {c['load']}, track {track}{' (oracle)' if track == 'state' else ''}"
                f"{' with the wheelbase preview' if kw.get('preview') else ''}, "
                f"action {act}{', observing its action' if obs_base else ''}{', passive-twin reward' if twin else ''}"
                f"{', randomised vehicles (validation: nominal)' if c.get('randomize') else ''}, "
                f"recipe {c.get('hyperparams_file') or 'default'}")

    def keep_buffer(self) -> bool:
        """Whether a save writes the replay buffer: asked for, or kept up to date on resuming a run
        that saved one (unless ``drop_replay_buffer``)."""
        o = self.opts
        resumed_with = o.resume and bool(getattr(self, "buffer_at_start", None))
        return o.save_replay_buffer or (resumed_with and not o.drop_replay_buffer)

    def write_progress(self, complete: bool) -> None:
        p = self.progress
        p.update(num_timesteps=int(self.model.num_timesteps), n_updates=int(getattr(self.model, "_n_updates", 0)),
                 episode_num=int(getattr(self.model, "_episode_num", 0)), complete=bool(complete))
        atomic_write_json(self.out / "progress.json", p)

    def write_config(self) -> None:
        import gymnasium
        import stable_baselines3
        import torch


        self.config.update(command=self.opts.command, cwd=os.getcwd(), versions={
            "torsioride": package_version(), "git": git_revision(),
            "python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__, "torch": torch.__version__, "numpy": np.__version__})
        atomic_write_json(self.out / "config.json", self.config)

    def save(self) -> None:
        """Model, normalisation, replay buffer (if asked), progress and config, each atomically."""
        m, out = self.model, self.out
        save_model(m, out / "model.zip")
        vn = m.get_vec_normalize_env()
        if vn is not None:
            save_vecnormalize(vn, out / "vecnormalize.json")
        if not (out / "best_model.zip").exists():  # no periodic evaluation yet: the model is the best so far
            save_model(m, out / "best_model.zip")
            if vn is not None:
                save_vecnormalize(vn, out / "best_vecnormalize.json")
        if self.keep_buffer() and hasattr(m, "replay_buffer"):
            self.progress["replay_buffer"] = save_replay_buffer(m.replay_buffer, out / "replay_buffer.npz")
        else:
            self.progress.pop("replay_buffer", None)
            if (out / "replay_buffer.npz").is_file():
                (out / "replay_buffer.npz").unlink()
        done = m.num_timesteps - self.steps0
        interrupted = self.signal_flag["signal"] is not None
        self.write_progress(complete=not interrupted and m.num_timesteps >= self.progress["target_timesteps"])
        self.config["history"].append({"timesteps": int(done), "wall_s": round(self.wall, 1),
                                       "steps_per_s": round(done / max(self.wall, 1e-9), 1),
                                       "total_timesteps": int(m.num_timesteps), "command": self.opts.command,
                                       **({"interrupted": True} if interrupted else {})})
        self.config["total_timesteps"] = int(m.num_timesteps)
        atomic_write_json(out / "config.json", self.config)
        self.done_steps = int(done)

    def close(self) -> None:
        for env in (getattr(self, "train_env", None), getattr(self, "eval_env", None)):
            if env is not None:
                env.close()
        self.lock.release()

    def final_evaluation(self) -> str:
        """Best model and passive on the evaluation terrains (evaluate.py's seeds); final_eval.json."""

        c, out = self.config, self.out
        vn = out / "best_vecnormalize.json"
        pol = PolicyController(out / "best_model.zip", vn if vn.exists() else None, c)
        seeds = eval_seeds(self.opts.final_episodes, 0)
        venv = make_vec_env(len(seeds), **c["env_kwargs"])
        try:
            pol.check_env(venv)
            results = {"passive": summarise(run_episodes(passive(venv), c["env_kwargs"], seeds, venv=venv)["episodes"]),
                       "policy": summarise(run_episodes(pol, c["env_kwargs"], seeds, venv=venv)["episodes"])}
        finally:
            venv.close()
        add_changes(results)
        atomic_write_json(out / "final_eval.json", {"controllers": results, "config": {
            "env_kwargs": c["env_kwargs"], "seeds": seeds, "model": str(out / "best_model.zip")}})
        return (f"evaluation terrains (seeds {seeds[0]}..{seeds[-1]}), {c['env_kwargs']}:\n" + format_table(results))


def run(opts: TrainOptions, prog: str = "torsioride-train") -> int:
    """The whole run; returns the process exit status (0, or 128 + signal number if interrupted)."""
    exp = ExperimentManager(opts)
    try:
        exp.setup_experiment()
        exp.create_envs()
        exp.create_model()
        exp.create_callbacks()
        sig = exp.learn()
        m = exp.model
        if sig is not None:
            print(f"{prog}: interrupted by {signal.Signals(sig).name} at {m.num_timesteps} of "
                  f"{exp.progress['target_timesteps']} steps; saved to {exp.out}; continue with --resume {exp.out}",
                  file=sys.stderr)
            return 128 + sig
        print(f"\ntrained {exp.config['algo'].upper()} for {exp.done_steps} steps in {exp.wall:.0f} s "
              f"({exp.done_steps / max(exp.wall, 1e-9):.0f} steps/s); run folder {exp.out}")
        print(exp.final_evaluation())
        return 0
    finally:
        exp.close()
