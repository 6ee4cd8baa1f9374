"""Evaluate controllers on TorsioRide-v0 against the passive suspension.

    torsioride-evaluate --axle both --all                       # (or python evaluate.py) every built-in controller
    torsioride-evaluate --axle both --policy pretrained --all   # ... and the shipped agent
    torsioride-evaluate --axle rear --controller skyhook --json out.json --plot psd.png
    torsioride-evaluate --paper [--json PATH] [--plot PATH.png] # the paper's figures (physics issue)

Every controller runs on the same fixed evaluation terrains (seeds 10 000 + SEED + k,
k < EPISODES; training never uses seeds >= 10 000), so the same command always prints the
same numbers.  Built-in controllers: passive, best_constant, skyhook_onoff, skyhook,
groundhook, add, mixed, clipped_lqr (docs/agents.md); passive is always included as the reference.
A policy folder is loaded without running anything from it (weights only, JSON statistics,
SHA-256 manifest of the shipped agents); pickled files are refused unless --trust-pickle.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from torsioride_env.envs.config import AXLES  # the environment's own lists
from torsioride_env.params import LOADS

from .vec import EVAL_SEED_BASE
#: environment settings that change what an action or an observation means: a policy is run with its own
POLICY_ENV_KEYS = ("ct_range", "control_period", "dt", "actuator_lag")


def parse_args(argv, prog: str = "torsioride-evaluate"):
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--paper", action="store_true", help="the paper's frequency-domain results (torsioride_env.paper)")
    p.add_argument("--axle", default="both", help="front, rear or both (default both)")
    p.add_argument("--load", default="unloaded", help="unloaded (default) or loaded")
    p.add_argument("--speed-kmh", type=float, default=None, help="forward speed, km/h (default: the env's, 5)")
    p.add_argument("--policy", default=None, metavar="PATH|pretrained",
                   help="SB3 run folder or model .zip, or 'pretrained' (agents/pretrained/AXLE_LOAD)")
    p.add_argument("--controller", action="append", default=None, metavar="NAME",
                   help="built-in controller (repeatable, or comma-separated)")
    p.add_argument("--all", action="store_true", help="every built-in controller (and --policy if given)")
    p.add_argument("--obs", default="sensors", choices=("sensors", "state"),
                   help="evaluation track: sensors (realistic, default) or state (oracle); clipped_lqr always "
                        "runs on state, lqg on sensors")
    p.add_argument("--bound-seconds", type=float, default=None,
                   help="L-BFGS-B seconds per terrain of the 'bound' controller (default 40)")
    p.add_argument("--seed", type=int, default=0, help="offset of the evaluation terrain seeds (10000 + seed + k)")
    p.add_argument("--episodes", type=int, default=4, help="number of evaluation terrains (default 4)")
    p.add_argument("--episode-s", type=float, default=None, help="episode length in s (default: the env's)")
    p.add_argument("--json", default=None, metavar="PATH", help="write the results as JSON")
    p.add_argument("--plot", default=None, metavar="PATH.png", help="seat-acceleration PSDs, passive vs controllers")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow a policy folder's pickled files (old format: they can run arbitrary code)")
    return p.parse_args(argv)


def _check_args(args) -> str | None:
    if args.axle not in AXLES:
        return f"unknown axle {args.axle!r}; choose from {', '.join(AXLES)}"
    if args.load not in LOADS:
        return f"unknown load {args.load!r}; choose from {', '.join(LOADS)}"
    if args.episodes < 1:
        return f"--episodes must be >= 1, got {args.episodes}"
    if not (0 <= EVAL_SEED_BASE + args.seed and EVAL_SEED_BASE + args.seed + args.episodes <= 2**32):
        return (f"--seed must be >= {-EVAL_SEED_BASE} (terrain seeds {EVAL_SEED_BASE} + SEED + k are "
                f"non-negative 32-bit integers), got {args.seed}")
    for name, v in (("--speed-kmh", args.speed_kmh), ("--episode-s", args.episode_s)):
        if v is not None and not (math.isfinite(v) and v > 0):
            return f"{name} must be a finite number > 0, got {v}"
    return None


def main(argv=None, prog: str = "torsioride-evaluate") -> int:
    """The command line; returns the exit status (errors: one line on stderr, status 2)."""
    argv = sys.argv[1:] if argv is None else list(argv)

    def fail(msg: str, code: int = 2) -> int:
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return code

    if "--paper" in argv:
        try:
            from torsioride_env import paper
        except ImportError as e:
            return fail(f"--paper needs torsioride_env.paper ({e})")
        return int(paper.main(argv) or 0)
    args = parse_args(argv, prog)
    err = _check_args(args)
    if err:
        return fail(err)
    from .controllers import BUILTIN
    BUILTIN = BUILTIN + ("bound",)  # noqa: N806 (the non-causal yardstick: agents.yardstick_eval)
    names: list[str] = []
    for c in args.controller or []:
        names += [s.strip() for s in c.split(",") if s.strip()]
    for n in names:
        if n not in BUILTIN:
            return fail(f"unknown controller {n!r}; choose from {', '.join(BUILTIN)} (or --policy PATH)")
    if args.all or (not names and args.policy is None):
        names = [n for n in BUILTIN if n not in ("mpc", "bound")] + [n for n in names if n in ("mpc", "bound")]
    if "passive" not in names:
        names.insert(0, "passive")
    names = list(dict.fromkeys(names))
    for path in (args.json, args.plot):
        if path is not None:
            parent = Path(path).resolve().parent
            if not parent.is_dir():
                return fail(f"cannot write {path!r}: folder {str(parent)!r} does not exist")
    try:
        import torch
        from threadpoolctl import threadpool_limits

        torch.set_num_threads(1)  # tiny networks: threads only add overhead on shared cores
        with threadpool_limits(limits=1, user_api="blas"):  # the env's small products: 1 BLAS thread
            return evaluate(args, names, prog)
    except KeyboardInterrupt:
        return fail("interrupted", 130)
    except Exception as e:  # noqa: BLE001 - user-facing: one line, no traceback
        from .runfiles import RunFileError
        from .sb3 import AgentError
        if isinstance(e, (AgentError, RunFileError, ValueError, OSError)):
            return fail(str(e).splitlines()[0] if str(e) else type(e).__name__)
        raise


def evaluate(args, names, prog: str = "torsioride-evaluate") -> int:
    from .controllers import controller_obs_mode, make_controller
    from .evaluation import add_changes, eval_seeds, format_table, make_vec_env, run_episodes, summarise
    from .sb3 import load_policy

    base = {"axle": args.axle, "load": args.load}
    if args.speed_kmh is not None:
        base["speed_kmh"] = args.speed_kmh
    if args.episode_s is not None:
        base["episode_s"] = args.episode_s
    seeds = eval_seeds(args.episodes, args.seed)
    policy = load_policy(args.policy, args.axle, args.load, trust_pickle=args.trust_pickle) if args.policy else None

    from .yardstick_eval import Recorder, add_bound, track_label, yardstick_report
    want_bound = "bound" in names
    runs = [(n, controller_obs_mode(n, args.obs)) for n in names if n != "bound"]
    runs += [("policy", policy.obs_mode)] if policy is not None else []
    results, described, seat, schedules, tracks = {}, {}, {}, {}, {}
    venvs: dict = {}
    record = args.plot is not None
    try:
        for name, mode in runs:
            kw = dict(base)
            if mode is not None:
                kw["obs_mode"] = mode
            if name == "policy":  # keep the action/observation semantics the policy was trained with
                trained = policy.config.get("env_kwargs", {})
                same = {k: trained[k] for k in POLICY_ENV_KEYS if k in trained}
                if same:
                    print(f"{prog}: note: the policy runs with its training settings {same}", file=sys.stderr)
                    kw.update(same)
            key = json.dumps(kw, sort_keys=True, default=str)
            if key not in venvs:
                venvs[key] = make_vec_env(len(seeds), **kw)
            venv = venvs[key]
            if name == "policy":
                policy.check_env(venv)
                ctrl = policy
            else:
                ctrl = make_controller(name, venv)
            ctrl = Recorder(ctrl) if want_bound else ctrl  # (the bound starts from the realised schedules)
            tracks[name] = kw.get("obs_mode", "sensors")
            print(f"{prog}: {name} on {track_label(tracks[name])} ...", file=sys.stderr, flush=True)
            res = run_episodes(ctrl, kw, seeds, record_seat=record, venv=venv)
            if want_bound:
                schedules[name] = ctrl.schedule()
            results[name] = summarise(res["episodes"])
            described[name] = ctrl.describe()
            if record and "seat" in res:
                seat[name] = res["seat"]
            cfg_env = venv
    finally:
        for v in venvs.values():
            v.close()
    if want_bound:
        add_bound(results, described, tracks, base, args.obs, seeds, schedules, args.bound_seconds,
                  lambda m: print(f"{prog}: {m}", file=sys.stderr, flush=True))
    add_changes(results)
    for n, d in described.items():
        results[n]["controller"] = d
    from .controllers import env_config
    c = env_config(cfg_env).config  # the environment's public face
    config = {"axle": args.axle, "load": args.load, "speed_kmh": c.speed_kmh,
              "episodes": args.episodes, "seeds": seeds, "env_kwargs": base, "episode_s": c.episode_s,
              "control_period": c.control_period, "actuator_lag": c.actuator_lag,
              "ct_range": c.ct_range, "envs": [json.loads(k) for k in sorted(venvs)],
              "policy": args.policy}
    print(f"TorsioRide-v0 axle={args.axle} load={args.load}, {args.episodes} evaluation terrains "
          f"(seeds {seeds[0]}..{seeds[-1]}), track {track_label(args.obs)}")
    print(yardstick_report(results, tracks, config, args.obs, format_table))
    if args.json:
        Path(args.json).write_text(json.dumps({"controllers": results, "config": config}, indent=2, default=float))
        print(f"wrote {args.json}")
    if args.plot:
        if not seat:
            print(f"{prog}: warning: the environment reports no seat acceleration signal; no plot", file=sys.stderr)
        else:
            plot_psd(seat, float(config["control_period"] or 0.01), args.plot, config)
            print(f"wrote {args.plot}")
    return 0


def plot_psd(seat: dict, dt: float, path: str, config: dict) -> None:
    """Seat-acceleration PSDs (Welch, all episodes averaged), passive vs each controller (Fig. 2 style)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.signal import welch

    axes = ("x", "y", "z", "roll", "pitch")
    units = ("(m/s²)²/Hz",) * 3 + ("(rad/s²)²/Hz",) * 2
    fs = 1.0 / dt
    n_ax = next(iter(seat.values())).shape[2]
    fig, axs = plt.subplots(1, n_ax, figsize=(3.6 * n_ax, 3.4), squeeze=False)
    for name, s in seat.items():  # s: (episodes, T, n_ax)
        nper = min(s.shape[1], int(round(20 * fs)))  # 20 s segments (0.05 Hz resolution)
        f, P = welch(s, fs=fs, nperseg=nper, axis=1)
        P = P.mean(axis=0)
        for k in range(n_ax):
            axs[0, k].loglog(f[1:], P[1:, k], lw=1.6 if name == "passive" else 1.0,
                             color="k" if name == "passive" else None, label=name)
    for k in range(n_ax):
        a = axs[0, k]
        a.set_xlim(0.3, min(fs / 2, 50))
        a.set_xlabel("frequency (Hz)")
        a.set_title(f"seat {axes[k]}")
        a.set_ylabel(f"PSD {units[k]}")
        a.grid(True, which="both", alpha=0.3)
    axs[0, 0].legend(fontsize=7)
    fig.suptitle(f"Seat acceleration PSDs, axle={config['axle']}, load={config['load']}, "
                 f"{config['speed_kmh']} km/h", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
