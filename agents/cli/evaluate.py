"""Evaluate controllers on TorsioRide-v0 against the passive suspension.

    torsioride-evaluate --axle both --all                       # (or python evaluate.py) every built-in controller
    torsioride-evaluate --axle both --policy pretrained --all   # ... and the shipped agent
    torsioride-evaluate --axle rear --controller skyhook --json out.json --plot psd.png
    torsioride-evaluate --axle both --all --csv runs.csv --export-signals sig.mat --plot psd.pdf
    torsioride-evaluate --paper [--json PATH] [--plot PATH.pdf] # the paper's tables and Fig. 2

Every controller runs on the same fixed evaluation terrains (seeds 10 000 + SEED + k,
k < EPISODES; training never uses seeds >= 10 000), so the same command always prints the
same numbers.  Built-in controllers: passive, best_constant, skyhook_onoff, skyhook,
groundhook, add, mixed, clipped_lqr (docs/agents.md); passive is always included as the reference.
A policy folder is loaded without running anything from it (weights only, JSON statistics,
SHA-256 manifest of the shipped agents); pickled files are refused unless --trust-pickle.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from agents.benchmark.aggregate import main_aggregate
from agents.benchmark.grid import main_grid
from agents.benchmark.pareto import sweep as pareto_sweep
from agents.benchmark.pareto import write_pareto
from agents.benchmark.suites import POLICY_ENV_KEYS, controller_results, policy_env_overrides, run_controllers  # noqa: F401 (POLICY_ENV_KEYS re-exported)
from agents.benchmark.yardsticks import add_bound, track_label, yardstick_report
from agents.evaluation.episodes import cost_summary, format_objectives, format_table, policy_label, relabel
from agents.evaluation.outputs import check_paths, write_npz, write_requested
from agents.evaluation.spec import EvaluationSpec
from agents.learning.policies import load_policy
from agents.runs.errors import AgentError
from agents.runs.files import RunFileError
from agents.runs.provenance import command_line, result_meta
from torsioride_env import paper
from torsioride_env.checks import number_option, one_line, short
from torsioride_env.control.registry import BUILTIN
from torsioride_env.envs.config import AXLES  # the environment's own lists
from torsioride_env.metrics import COSTS
from torsioride_env.params import LOADS
from torsioride_env.sb3 import EVAL_SEED_BASE

MAX_EPISODES = 10_000  #: evaluation terrains at most (every controller's per-terrain records are kept)


def parse_args(argv, prog: str = "torsioride-evaluate"):
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--paper", action="store_true", help="the paper's frequency-domain results (torsioride_env.paper)")
    p.add_argument("--axle", default="both", help="front, rear or both (default both)")
    p.add_argument("--load", default="unloaded", help="unloaded (default) or loaded")
    p.add_argument("--speed-kmh", type=float, default=None, help="forward speed, km/h (default: the env's, 5)")
    p.add_argument("--policy", default=None, metavar="PATH|pretrained[:VARIANT]",
                   help="SB3 run folder or model .zip, or 'pretrained' (agents/pretrained/AXLE_LOAD), "
                        "'pretrained:VARIANT' (agents/pretrained/AXLE_LOAD_VARIANT, e.g. oracle)")
    p.add_argument("--controller", action="append", default=None, metavar="NAME",
                   help="built-in controller (repeatable, or comma-separated)")
    p.add_argument("--all", action="store_true", help="every built-in controller (and --policy if given)")
    p.add_argument("--obs", default="sensors", choices=("sensors", "state"),
                   help="evaluation track: sensors (realistic, default) or state (oracle); clipped_lqr always "
                        "runs on state, lqg on sensors")
    p.add_argument("--bound-iterations", type=int, default=None,
                   help="L-BFGS-B iteration cap per start and terrain of the 'bound' controller (default 1000; "
                        "it also stops on its convergence test)")
    p.add_argument("--seed", type=int, default=0, help="offset of the evaluation terrain seeds (10000 + seed + k)")
    p.add_argument("--episodes", type=int, default=16,
                   help=f"number of evaluation terrains (default 16, at most {MAX_EPISODES})")
    p.add_argument("--episode-s", type=float, default=None, help="episode length in s (default: the env's)")
    p.add_argument("--json", default=None, metavar="PATH", help="write the results as JSON")
    p.add_argument("--plot", default=None, metavar="PATH.{pdf,svg,png}",
                   help="print figures (7 in wide): PSDs of the band-limited seat accelerations in PATH, of the "
                        "ISO-weighted ones in STEM_weighted.EXT, weighted 1/3-octave band rms in STEM_third_octave.EXT")
    p.add_argument("--csv", default=None, metavar="PATH", help="metrics per controller and terrain as CSV (agents/evaluation/outputs.py)")
    p.add_argument("--export-signals", default=None, metavar="PATH.{npz,mat,csv}",
                   help="seat time histories (raw, weighted, band-limited) and damping of every controller, every terrain")
    p.add_argument("--design", default="nominal", metavar="nominal|matched|KEY=VALUE,...",
                   help="model the model-based controllers are designed on (agents/evaluation/design.py): the nominal "
                        "vehicle (default), the evaluated one ('matched'), or nominal values overridden")
    p.add_argument("--jobs", type=int, default=1, help="processes running groups of controllers (default 1)")
    p.add_argument("--grid", nargs="?", const="default", default=None, metavar="FILE",
                   help="generalisation grid: the default cells (agents/benchmark/grid.py) or a YAML/JSON list of cells")
    p.add_argument("--runs", action="append", default=None, metavar="[NAME=]GLOB",
                   help="training run folders (repeatable: one group of seeds each) for --aggregate")
    p.add_argument("--aggregate", action="store_true", help="rliable aggregate of the --runs groups over seeds")
    p.add_argument("--baseline", default=None, metavar="NAME",
                   help="--aggregate: probability of improvement over this group or built-in controller")
    p.add_argument("--pareto", default=None, metavar="PATH.{pdf,svg,png}",
                   help="the trade-off: constant damping 0.1x-10x nominal (15 levels) and every evaluated controller, "
                        "A(8) against road_holding.dlc_rms and travel.rms_rad; the numbers in STEM.csv")
    p.add_argument("--cost", default=None, choices=tuple(COSTS),
                   help="constrained task: the environment's cost signal (with --cost-limit); the JSON reports each "
                        "controller's episode cost and whether it keeps the limit")
    p.add_argument("--cost-limit", type=float, default=None, metavar="L",
                   help="the cost's limit: DLC (1) for tire_load, rad for travel, LTR (1) for roll")
    p.add_argument("--label", default=None, metavar="NAME",
                   help="name of the --policy agent in the tables and files (default: pretrained:FOLDER or the "
                        "run folder's name)")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow a policy folder's pickled files (old format: they can run arbitrary code)")
    return p.parse_args(argv)


def _check_args(args) -> str | None:
    if args.axle not in AXLES:
        return f"unknown axle {args.axle!r}; choose from {', '.join(AXLES)}"
    if args.load not in LOADS:
        return f"unknown load {args.load!r}; choose from {', '.join(LOADS)}"
    if not 1 <= args.episodes <= MAX_EPISODES:
        return f"--episodes must be in [1, {MAX_EPISODES}] (terrains; the results grow with them), got {args.episodes}"
    if not (0 <= EVAL_SEED_BASE + args.seed and EVAL_SEED_BASE + args.seed + args.episodes <= 2**32):
        return (f"--seed must be >= {-EVAL_SEED_BASE} (terrain seeds {EVAL_SEED_BASE} + SEED + k are "
                f"non-negative 32-bit integers), got {args.seed}")
    if args.jobs < 1:
        return f"--jobs must be >= 1, got {args.jobs}"
    if args.aggregate != bool(args.runs):
        return "--aggregate needs --runs GLOB and --runs needs --aggregate"
    if args.baseline is not None and not args.aggregate:
        return "--baseline applies to --aggregate only"
    if (args.cost is None) != (args.cost_limit is None):
        return "--cost and --cost-limit go together"
    err = number_option(args.cost_limit, "--cost-limit", 0)
    if err:
        return err
    if args.label is not None and args.policy is None:
        return "--label names the --policy agent: give --policy"
    for name, v in (("--speed-kmh", args.speed_kmh), ("--episode-s", args.episode_s)):
        err = number_option(v, name, 0, low_open=True)
        if err:
            return err
    if args.bound_iterations is not None and args.bound_iterations < 1:
        return f"--bound-iterations must be >= 1, got {args.bound_iterations}"
    return None


def main(argv=None, prog: str = "torsioride-evaluate") -> int:
    """The command line; returns the exit status (errors: one line on stderr, status 2)."""
    argv = sys.argv[1:] if argv is None else list(argv)

    def fail(msg: str, code: int = 2) -> int:
        print(f"{prog}: error: {one_line(msg)}", file=sys.stderr)
        return code

    if "--paper" in argv:
        return int(paper.main(argv) or 0)
    args = parse_args(argv, prog)
    args.meta = result_meta(command_line(prog, argv))  # the JSON files' ``meta``: commit and date at the start
    err = _check_args(args)
    if err:
        return fail(err)
    known = BUILTIN + ("bound",)  # (the non-causal yardstick: agents.benchmark.yardsticks)
    names: list[str] = []
    for c in args.controller or []:
        given = [s.strip() for s in c.split(",") if s.strip()]
        if not given:
            return fail(f"--controller {short(c)} names no controller; choose from {', '.join(known)}")
        names += given
    for n in names:
        if n not in known:
            return fail(f"unknown controller {short(n)}; choose from {', '.join(known)} (or --policy PATH)")
    if args.all or (not names and args.policy is None):
        slow = ("mpc", "bound", "nmpc", "nmpc_preview")
        names = [n for n in known if n not in slow] + [n for n in names if n in slow]
    if "passive" not in names:
        names.insert(0, "passive")
    names = list(dict.fromkeys(names))
    try:
        spec = EvaluationSpec.from_args(args)  # built once, passed down
    except ValueError as e:
        return fail(str(e))
    err = check_paths(spec)  # every output path, before any episode runs
    if err:
        return fail(err)
    if spec.aggregate and not (args.controller or args.all):
        names = ["passive"]  # (the seed groups against the reference only)
    try:
        import torch
        from threadpoolctl import threadpool_limits

        torch.set_num_threads(1)  # tiny networks: more threads only add overhead
        with threadpool_limits(limits=1, user_api="blas"):  # the env's small products: 1 BLAS thread
            return evaluate(spec, names, prog)
    except KeyboardInterrupt:
        return fail("interrupted", 130)
    except Exception as e:  # noqa: BLE001 - user-facing: one line, no traceback
        if isinstance(e, (AgentError, RunFileError, ValueError, OSError)):
            return fail(str(e).splitlines()[0] if str(e) else type(e).__name__)
        raise


def evaluate(spec: EvaluationSpec, names, prog: str = "torsioride-evaluate") -> int:
    """Run the evaluation ``spec`` describes on the controllers ``names``; the exit status."""
    t0 = time.perf_counter()
    base, seeds, design = spec.env_kwargs, spec.seeds, spec.design
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731 - progress on stderr
    if spec.aggregate:
        return main_aggregate(spec, names, log)
    if spec.grid is not None:
        return main_grid(spec, names, log)
    policy = load_policy(spec.policy, spec.axle, spec.load, trust_pickle=spec.trust_pickle) if spec.policy else None
    if policy is not None and policy_env_overrides(policy):
        print(f"{prog}: note: the policy runs with its training settings {policy_env_overrides(policy)}", file=sys.stderr)
    want_bound = "bound" in names
    record = spec.plot is not None or spec.export_signals is not None
    run = run_controllers([n for n in names if n != "bound"], base, seeds, policy, design, record_seat=record,
                          jobs=spec.jobs, log=log, track=spec.track, record_schedules=want_bound)
    bound_record = add_bound(run, base, spec.track, seeds, spec.bound_iterations, log) if want_bound else None
    label = policy_label(spec, names) if policy is not None else None
    if label is not None:
        relabel(run, "policy", label)
    results = controller_results(run)
    bound_arrays = None
    if bound_record is not None:
        bound_arrays = {"actions": bound_record.pop("actions"), "cmd": bound_record.pop("cmd")}
        results["bound"]["bound"] = bound_record
    if spec.cost is not None:
        for n, r in results.items():
            r["cost"] = cost_summary(run["episodes"][n], spec.cost, spec.cost_limit)
    tracks = dict(run.get("obs_modes", {}))
    config = spec.to_record(run["config"], envs=run["envs"], statistics=STATISTICS_NOTE, policy_label=label)
    print(f"TorsioRide-v0 axle={spec.axle} load={spec.load}, {spec.episodes} evaluation terrains "
          f"(seeds {seeds[0]}..{seeds[-1]}), track {track_label(spec.track)}")
    print(yardstick_report(results, tracks, config, spec.track, format_table))
    print(format_objectives(results))
    if spec.pareto:
        c = run["config"]
        title = f"axle={spec.axle}, {spec.load}, {c.speed_kmh:g} km/h, {spec.episodes} terrains"
        log("constant-damping sweep (--pareto) ...")
        for path in write_pareto(spec.pareto, pareto_sweep(base, seeds, log=log), results, title):
            print(f"wrote {path}")
    if spec.json is not None and bound_arrays is not None:  # the bound's commanded schedules, to replay them
        npz = Path(spec.json).with_name(Path(spec.json).stem + "_bound.npz")
        write_npz(npz, seeds=np.array(seeds), cmd=bound_arrays["cmd"], actions=bound_arrays["actions"])
        results["bound"]["bound"]["schedule_file"] = npz.name
        results["bound"]["bound"]["schedule_note"] = (
            "cmd: commanded damping (terrain, control step, link), N m s/rad; actions: the same as env actions "
            "in [-1, 1]; replay: step a fresh env reset with the terrain seed with actions[i]")
    meta = dict(spec.meta or {}, wall_s=round(time.perf_counter() - t0, 1))
    errors = write_requested(spec, {"episodes": run["episodes"], "meta": run["meta"], "signals": run["signals"]},
                             config, prog, doc={"controllers": results, "config": config, "meta": meta})
    return 1 if errors else 0


#: what the statistics of the JSON are (written into its config)
STATISTICS_NOTE = ("A8: rms over the terrains (A(8) of the concatenated record); A8_ci: 95 % BCa bootstrap over "
                   "terrains; change_vs_passive: 100 (A8 / A8_passive - 1), terrains resampled in pairs; gap_closed: "
                   "(A8_passive - A8) / (A8_passive - A8_bound), null without bound; seeded (agents.benchmark.suites.STATS_SEED)")
