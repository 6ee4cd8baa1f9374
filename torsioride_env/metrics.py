"""The metric vocabulary: every episode metric's name, unit and definition, in one place.

A metric's ``name`` is its path in the nested JSON of ``evaluate.py --json`` (``group.field``,
e.g. ``road_holding.dlc_rms``); the other outputs derive their labels from it:

* environment ``info`` at the end of an episode: ``info[group][field]`` (the objective groups);
* JSON: ``controllers[NAME][group][field]``;
* CSV (``evaluate.py --csv``, the trainers' ``eval_log.csv``): column :func:`csv_column`,
  ``name [unit]``;
* TensorBoard and SB3's ``progress.csv``: tag :func:`tag`, ``eval/name``;
* console tables: :attr:`Metric.short` with the unit.

Units SI, angles in rad; a unit ``1`` is a dimensionless ratio.

Definitions (control instants of an episode, after the pre-roll; wheel i = 1..4 front left,
front right, rear left, rear right; axle j = front, rear):

* dynamic load coefficient of wheel i, ``DLC_i = F_i / F0_i - 1``, with F_i the transmitted
  vertical tire force (``max(F0_i + F_dyn,i, 0)``, 0 while the tire is off the ground) and F0_i
  its static load; ``dlc_rms`` and ``dlc_peak`` are the rms and the largest |DLC_i| of the worst
  wheel, ``lift_off_share`` the share of instants the worst wheel is off the ground;
* roll angle: the sprung mass's roll phi_s (rad, positive left side up);
* lateral load transfer ratio of axle j, ``LTR_j = (F_left - F_right) / (F_left + F_right)``
  (0: even, +-1: one side carries the axle), ``ltr_rms``/``ltr_peak`` of the worst axle;
* energy: the mean power dissipated by the controlled dampers and its integral over the episode.
"""

from __future__ import annotations

from dataclasses import dataclass

from .model import SEAT_OUTPUTS

#: JSON groups of the objectives besides comfort, in report order
OBJECTIVE_GROUPS = ("road_holding", "roll", "travel", "energy")


@dataclass(frozen=True)
class Metric:
    """One metric: ``name`` (JSON path ``group.field`` or a top-level key), ``unit`` (SI; ``1``:
    dimensionless), ``definition`` and a short console label."""

    name: str
    unit: str
    definition: str
    short: str

    @property
    def group(self) -> str | None:
        return self.name.split(".")[0] if "." in self.name else None

    @property
    def field(self) -> str:
        return self.name.split(".")[-1]


def _seat(kind: str, label: str) -> tuple:
    return tuple(Metric(f"{kind}.{a}", "rad/s^2" if a in ("roll", "pitch") else "m/s^2",
                        f"{label} rms of the seat acceleration, axis {a}", f"{kind[0]}_{a}") for a in SEAT_OUTPUTS)


#: every metric of an evaluated episode (or of a summary over episodes)
METRICS: tuple[Metric, ...] = (
    Metric("A8", "m/s^2", "ISO 2631-1 daily vibration exposure A(8) of a_v (4 h exposure)", "A(8)"),
    Metric("a_v", "m/s^2", "ISO 2631-1 vector sum of the weighted rms (1.4 x, 1.4 y, z)", "a_v"),
    *_seat("weighted", "ISO 2631-1 weighted (Wd, Wd, Wk, We, We)"),
    *_seat("unweighted", "band-limited (0.4-100 Hz, the ISO 2631-1 band limiting alone; 'unweighted')"),
    Metric("road_holding.dlc_rms", "1", "rms dynamic load coefficient F/F0 - 1 of the worst wheel", "DLC rms"),
    Metric("road_holding.dlc_peak", "1", "largest |F/F0 - 1| of the worst wheel", "DLC pk"),
    Metric("road_holding.lift_off_share", "1", "share of the instants the worst wheel is off the ground", "lift"),
    Metric("roll.angle_rms_rad", "rad", "rms roll angle of the sprung mass", "roll rms"),
    Metric("roll.angle_peak_rad", "rad", "largest |roll angle| of the sprung mass", "roll pk"),
    Metric("roll.ltr_rms", "1", "rms lateral load transfer ratio of the worst axle", "LTR rms"),
    Metric("roll.ltr_peak", "1", "largest |lateral load transfer ratio| of the worst axle", "LTR pk"),
    Metric("travel.rms_rad", "rad", "rms rotation of the chassis-side torsion bars of the suspended links", "trav rms"),
    Metric("travel.peak_rad", "rad", "largest |rotation| of those bars", "trav pk"),
    Metric("travel.stop_hits", "1", "end-stop contacts of all suspended bars (count)", "stops"),
    Metric("energy.damper_power_mean_W", "W", "mean power dissipated by the controlled dampers", "P mean"),
    Metric("energy.damper_energy_J", "J", "energy dissipated by the controlled dampers over the episode", "E"),
    Metric("energy.damper_power_rms_W", "W", "rms of the dampers' dissipated power over the instants", "P rms"),
)
BY_NAME = {m.name: m for m in METRICS}

#: the metrics every trainer logs at each validation (TensorBoard, progress.csv, eval_log.csv)
TRAINING_METRICS = ("A8", "a_v", *(f"weighted.{a}" for a in SEAT_OUTPUTS), "road_holding.dlc_rms",
                    "road_holding.dlc_peak", "road_holding.lift_off_share", "roll.angle_rms_rad",
                    "roll.angle_peak_rad", "roll.ltr_rms", "roll.ltr_peak", "travel.rms_rad", "travel.peak_rad",
                    "energy.damper_power_mean_W", "energy.damper_energy_J")

#: the constrained task's cost signals: ``gym.make(..., cost=KEY, cost_limit=L)`` (envs.objectives)
COSTS = {"tire_load": "road_holding.dlc_peak", "travel": "travel.peak_rad", "roll": "roll.ltr_peak"}


def tag(name: str) -> str:
    """TensorBoard / SB3 logger tag of a metric: ``eval/<name>``."""
    return f"eval/{BY_NAME[name].name}"


def csv_column(name: str) -> str:
    """CSV header of a metric: ``<name> [<unit>]``."""
    m = BY_NAME[name]
    return f"{m.name} [{m.unit}]"


def lookup(d: dict, name: str):
    """The value of metric ``name`` in a nested dict (``d[group][field]`` or ``d[name]``), None if absent."""
    m = BY_NAME[name]
    if m.group is None:
        return d.get(m.name)
    g = d.get(m.group)
    return g.get(m.field) if isinstance(g, dict) else None


def flatten(d: dict, names=None) -> dict:
    """``{name: value}`` of the metrics ``names`` (default all) present in the nested dict ``d``."""
    out = {}
    for n in names or BY_NAME:
        v = lookup(d, n)
        if v is not None:
            out[n] = v
    return out


def from_info(info: dict, i: int | None = None) -> dict:
    """The nested metric layout of an environment's episode-end ``info`` (row ``i`` of a vector
    env's arrays; None: a single env's scalars): comfort from ``A8``, ``a_v``, ``rms_weighted``,
    ``rms_unweighted``; ``travel``; the objective groups as the environment reports them."""
    def val(v):
        if isinstance(v, dict):
            return {k: val(x) for k, x in v.items() if not str(k).startswith("_")}
        return float(v if i is None else v[i]) if v is not None else None

    src = {"A8": "A8", "a_v": "a_v", "weighted": "rms_weighted", "unweighted": "rms_unweighted", "travel": "travel",
           "road_holding": "road_holding", "roll": "roll", "energy": "energy"}
    return {k: val(info[s]) for k, s in src.items() if s in info and info[s] is not None}
