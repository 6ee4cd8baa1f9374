"""What one evaluation is: :class:`EvaluationSpec`, built once from the command line
(:func:`EvaluationSpec.from_args`) and passed to the evaluation, the grid, the seed aggregation
and the output files; :meth:`EvaluationSpec.to_record` is the ``config`` block of their JSON.

Units: ``speed_kmh`` km/h, ``episode_s`` s, ``bound_iterations`` a count; terrain seeds are
``EVAL_SEED_BASE + seed + k`` for k < ``episodes`` (:func:`agents.evaluation.episodes.eval_seeds`).
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.evaluation.design import parse_design
from agents.evaluation.episodes import eval_seeds

#: the output files of an evaluation, by option name
OUTPUTS = ("json", "csv", "plot", "export_signals", "pareto")


@dataclass(frozen=True)
class EvaluationSpec:
    """One evaluation: the set-up, the terrains, the controllers' design model, the policy, the
    mode (single, ``grid``, ``aggregate`` over ``runs``) and the output paths (None: not written)."""

    axle: str = "both"
    load: str = "unloaded"
    speed_kmh: float | None = None
    episode_s: float | None = None
    episodes: int = 16
    seed: int = 0
    track: str = "sensors"  #: the observation track: sensors (realistic) or state (oracle)
    design: object = "nominal"  #: parsed ``--design`` (agents.evaluation.design.parse_design)
    policy: str | None = None
    trust_pickle: bool = False
    jobs: int = 1
    bound_iterations: int | None = None  #: the bound's iteration cap per start (None: its default)
    grid: str | None = None
    runs: tuple = ()
    aggregate: bool = False
    baseline: str | None = None
    json: str | None = None
    csv: str | None = None
    plot: str | None = None
    export_signals: str | None = None
    pareto: str | None = None  #: the constant-damping trade-off figure (and its .csv)
    cost: str | None = None  #: the constrained task's cost (torsioride_env.metrics.COSTS)
    cost_limit: float | None = None
    label: str | None = None  #: the name of the --policy agent in the tables
    meta: dict | None = None  #: provenance of the result files (command, commit, date, hardware)

    @classmethod
    def from_args(cls, args) -> "EvaluationSpec":
        """The spec of a parsed ``evaluate`` command line (``--design`` parsed here: ValueError)."""
        return cls(axle=args.axle, load=args.load, speed_kmh=args.speed_kmh, episode_s=args.episode_s,
                   episodes=int(args.episodes), seed=int(args.seed), track=args.obs, design=parse_design(args.design),
                   policy=args.policy, trust_pickle=bool(args.trust_pickle), jobs=int(args.jobs),
                   bound_iterations=args.bound_iterations, grid=args.grid, runs=tuple(args.runs or ()),
                   aggregate=bool(args.aggregate), baseline=args.baseline, json=args.json, csv=args.csv,
                   plot=args.plot, export_signals=args.export_signals, pareto=args.pareto, cost=args.cost,
                   cost_limit=args.cost_limit, label=args.label,
                   meta=getattr(args, "meta", None))

    @property
    def env_kwargs(self) -> dict:
        """The evaluation environment's arguments (the env's defaults for what is not given)."""
        kw = {"axle": self.axle, "load": self.load}
        if self.speed_kmh is not None:
            kw["speed_kmh"] = self.speed_kmh
        if self.episode_s is not None:
            kw["episode_s"] = self.episode_s
        if self.cost is not None:
            kw.update(cost=self.cost, cost_limit=self.cost_limit)
        return kw

    @property
    def seeds(self) -> list[int]:
        """The evaluation terrain seeds."""
        return eval_seeds(self.episodes, self.seed)

    def outputs(self) -> dict[str, str]:
        """{option name: path} of the output files asked for."""
        return {k: getattr(self, k) for k in OUTPUTS if getattr(self, k) is not None}

    def to_record(self, env_config=None, **extra) -> dict:
        """The JSON ``config`` block: set-up, terrains, observation track, design, policy; with
        ``env_config`` (the environment's validated RideConfig) its speed, episode length, control
        period, actuator lag and damping range; then ``extra`` (what the mode adds)."""
        seeds = self.seeds
        rec = {"axle": self.axle, "load": self.load, "episodes": self.episodes, "seeds": seeds,
               "terrain_seeds": seeds, "env_kwargs": self.env_kwargs, "observation": self.track,
               "policy": self.policy, "design": self.design}
        if env_config is not None:
            c = env_config
            rec.update(speed_kmh=c.speed_kmh, episode_s=c.episode_s, control_period=c.control_period,
                       actuator_lag=c.actuator_lag, ct_range=c.ct_range)
        rec.update(extra)
        return rec
