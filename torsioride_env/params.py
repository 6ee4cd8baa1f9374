"""Vehicle, suspension, tire, seat and terrain parameters of the skidder ride model.

Units: SI throughout (kg, m, s, N, rad). Angles in rad, stiffness in N/m or N m/rad,
damping in N s/m or N m s/rad, inertias in kg m^2.

Geometry frame (vehicle-fixed, used only to *specify* positions): origin on the ground
under the front-axle centre, x forward, y to the left, z up.  The rear axle lies at
x = -wheelbase.  The model itself works with positions relative to the sprung-mass
centre of gravity (CG); :func:`derived_geometry` converts.

Every value lives in a TOML file in ``torsioride_env/data`` (``unloaded.toml``,
``loaded.toml``), each entry a table ``{value, unit, source, bounds?}``.  The paper the
project implements (Chai, Rakheja, Shangguan) prints no numeric parameters, so most
values are *identified* by ``python -m torsioride_env.paper.calibrate``; ``source`` says which.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from .files import atomic_write

AXLES = ("front", "rear")
LOADS = ("unloaded", "loaded")

#: unit of every scalar field of :class:`VehicleParams` (checked against the data files)
UNITS: dict[str, str] = {
    # sprung mass (both frame units together, without axles and links)
    "m_s": "kg", "I_x": "kg m^2", "I_y": "kg m^2",
    "cg_x": "m", "cg_z": "m",  # CG position in the geometry frame (cg_x < 0: behind front axle)
    "wheelbase": "m",
    # axles (unsprung masses incl. wheels), per axle j in (f, r)
    "m_uf": "kg", "m_ur": "kg", "I_uf": "kg m^2", "I_ur": "kg m^2",
    "T_f": "m", "T_r": "m",  # half track (tire contact to axle centre line)
    "R_wf": "m", "R_wr": "m",  # axle-centre height above ground (loaded tire radius)
    # suspension links (torsio-elastic), per axle
    "m_lf": "kg", "m_lr": "kg", "I_lf": "kg m^2", "I_lr": "kg m^2",
    "L_f": "m", "L_r": "m",  # lateral position of the chassis-side torsion bar
    "l0_f": "m", "l0_r": "m",  # link length (chassis bar to axle bar)
    "h1_f": "m", "h1_r": "m",  # height of the link above the axle centre
    # torsion bars (same at both ends of a link), per axle
    "Ky_f": "N/m", "Ky_r": "N/m", "Cy_f": "N s/m", "Cy_r": "N s/m",
    "Kz_f": "N/m", "Kz_r": "N/m", "Cz_f": "N s/m", "Cz_r": "N s/m",
    "Kt_f": "N m/rad", "Kt_r": "N m/rad", "Ct_f": "N m s/rad", "Ct_r": "N m s/rad",
    # tires (per wheel), per axle
    "KTx_f": "N/m", "KTx_r": "N/m", "CTx_f": "N s/m", "CTx_r": "N s/m",
    "KTy_f": "N/m", "KTy_r": "N/m", "CTy_f": "N s/m", "CTy_r": "N s/m",
    "KTz_f": "N/m", "KTz_r": "N/m", "CTz_f": "N s/m", "CTz_r": "N s/m",
    # cabin floor point beneath the seat, geometry frame
    "seat_x": "m", "seat_y": "m", "seat_z": "m",
    # terrain (forestry track; G(n) = alpha n^-beta)
    "terrain_alpha": "m^3 (m^2/(cycle/m)) at n = 1 cycle/m",
    "terrain_beta": "1",
    "terrain_contact_length": "m",
    "terrain_coherence_cutoff_n": "cycle/m",
    "terrain_coherence_exponent": "1",  # gamma(n) = 1 / (1 + (n / n_c)^p)
    "g": "m/s^2",
}


@dataclass(frozen=True)
class VehicleParams:
    """All parameters of one load case.  See :data:`UNITS` for units."""

    name: str
    m_s: float
    I_x: float
    I_y: float
    cg_x: float
    cg_z: float
    wheelbase: float
    m_uf: float
    m_ur: float
    I_uf: float
    I_ur: float
    T_f: float
    T_r: float
    R_wf: float
    R_wr: float
    m_lf: float
    m_lr: float
    I_lf: float
    I_lr: float
    L_f: float
    L_r: float
    l0_f: float
    l0_r: float
    h1_f: float
    h1_r: float
    Ky_f: float
    Ky_r: float
    Cy_f: float
    Cy_r: float
    Kz_f: float
    Kz_r: float
    Cz_f: float
    Cz_r: float
    Kt_f: float
    Kt_r: float
    Ct_f: float
    Ct_r: float
    KTx_f: float
    KTx_r: float
    CTx_f: float
    CTx_r: float
    KTy_f: float
    KTy_r: float
    CTy_f: float
    CTy_r: float
    KTz_f: float
    KTz_r: float
    CTz_f: float
    CTz_r: float
    seat_x: float
    seat_y: float
    seat_z: float
    terrain_alpha: float
    terrain_beta: float
    terrain_contact_length: float
    terrain_coherence_cutoff_n: float
    terrain_coherence_exponent: float = 2.0
    g: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "name":
                continue
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or v != v:
                raise ValueError(f"parameter {f.name} must be a finite number, got {v!r}")
        positive = [n for n in UNITS if n not in ("cg_x", "seat_x", "seat_y", "seat_z", "terrain_contact_length")]
        for n in positive:
            if getattr(self, n) <= 0:
                raise ValueError(f"parameter {n} must be > 0 ({UNITS[n]}), got {getattr(self, n)}")
        if self.terrain_contact_length < 0:
            raise ValueError("terrain_contact_length must be >= 0")
        if not -self.wheelbase < self.cg_x < 0:
            raise ValueError(f"cg_x must lie between the axles (-wheelbase < cg_x < 0), got {self.cg_x}")
        for j in ("f", "r"):
            if self.L_(j) + self.l0_(j) > self.T_(j) + 1e-12:
                raise ValueError(f"link outer end (L_{j}+l0_{j}) must lie inside the half track T_{j}")
            if self.cg_z - self.R_(j) - self.h1_(j) <= 0:
                raise ValueError(f"the links of axle {j} must lie below the sprung CG (cg_z > R_w{j} + h1_{j})")

    # small accessors by axle letter
    def L_(self, j: str) -> float:
        return getattr(self, f"L_{j}")

    def l0_(self, j: str) -> float:
        return getattr(self, f"l0_{j}")

    def T_(self, j: str) -> float:
        return getattr(self, f"T_{j}")

    def R_(self, j: str) -> float:
        return getattr(self, f"R_w{j}")

    def h1_(self, j: str) -> float:
        return getattr(self, f"h1_{j}")

    def get(self, base: str, j: str) -> float:
        """``get("Kt", "f")`` -> ``Kt_f``; ``get("m_u", "f")`` -> ``m_uf``."""
        name = f"{base}{j}" if base.endswith("_u") or base.endswith("_l") else f"{base}_{j}"
        return getattr(self, name)

    def replace(self, **changes: float) -> "VehicleParams":
        return dataclasses.replace(self, **changes)

    @property
    def total_mass(self) -> float:
        return self.m_s + self.m_uf + self.m_ur + 2 * self.m_lf + 2 * self.m_lr


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(VehicleParams) if f.name != "name")
#: parameters with a default value: a parameter file may omit them
_DEFAULTS: dict[str, float] = {f.name: f.default for f in fields(VehicleParams)
                               if f.name != "name" and f.default is not dataclasses.MISSING}


@dataclass(frozen=True)
class ParamEntry:
    value: float
    unit: str
    source: str
    bounds: tuple[float, float] | None = None


def _data_dir() -> Path:
    return Path(str(resources.files("torsioride_env") / "data"))


def read_param_file(path: str | Path) -> dict[str, ParamEntry]:
    """Read a parameter TOML file into ``{name: ParamEntry}`` and check units."""
    with open(path, "rb") as fh:
        raw = tomllib.load(fh)
    table = raw.get("parameters", {})
    out: dict[str, ParamEntry] = {}
    for name, e in table.items():
        if name not in UNITS:
            raise ValueError(f"{path}: unknown parameter {name!r}")
        if not isinstance(e, Mapping) or "value" not in e or "unit" not in e or "source" not in e:
            raise ValueError(f"{path}: parameter {name!r} needs value, unit and source")
        if e["unit"] != UNITS[name]:
            raise ValueError(f"{path}: parameter {name!r} has unit {e['unit']!r}, expected {UNITS[name]!r}")
        b = e.get("bounds")
        out[name] = ParamEntry(float(e["value"]), e["unit"], e["source"], tuple(b) if b else None)
    missing = set(PARAM_NAMES) - set(out) - set(_DEFAULTS)
    if missing:
        raise ValueError(f"{path}: missing parameters {sorted(missing)}")
    return out


def load_params(load: str = "unloaded", path: str | Path | None = None) -> VehicleParams:
    """The parameter set of a load case (``"unloaded"`` or ``"loaded"``)."""
    if path is None:
        if load not in LOADS:
            raise ValueError(f"load must be one of {LOADS}, got {load!r}")
        path = _data_dir() / f"{load}.toml"
    entries = read_param_file(path)
    return VehicleParams(name=load, **{k: v.value for k, v in entries.items()})


def param_entries(load: str = "unloaded") -> dict[str, ParamEntry]:
    if load not in LOADS:
        raise ValueError(f"load must be one of {LOADS}, got {load!r}")
    return read_param_file(_data_dir() / f"{load}.toml")


def _fmt(v: float) -> str:
    return repr(float(v))


def write_param_file(path: str | Path, values: Mapping[str, float], sources: Mapping[str, str],
                     bounds: Mapping[str, tuple[float, float]] | None = None, header: str = "") -> None:
    """Write a parameter TOML file (used by :mod:`torsioride_env.paper.calibrate`)."""
    bounds = bounds or {}
    lines = [f"# {h}" for h in header.splitlines()] + ["", "[parameters]"]
    for name in PARAM_NAMES:
        src = sources[name].replace('"', "'")
        item = f'{name} = {{ value = {_fmt(values[name])}, unit = "{UNITS[name]}", source = "{src}"'
        if name in bounds:
            lo, hi = bounds[name]
            item += f", bounds = [{_fmt(lo)}, {_fmt(hi)}]"
        lines.append(item + " }")
    atomic_write(path, "\n".join(lines) + "\n")  # complete or absent (torsioride_env.files)


def as_dict(p: VehicleParams) -> dict[str, Any]:
    return {n: getattr(p, n) for n in PARAM_NAMES}


#: units of the end-stop entries of ``data/end_stops.toml`` (table ``[end_stops]``)
END_STOP_UNITS: dict[str, str] = {"clearance_f": "rad", "clearance_r": "rad",
                                  "stiffness_f": "N m/rad", "stiffness_r": "N m/rad"}


@dataclass(frozen=True)
class EndStopParams:
    """End stops of the torsion bars, per axle (``f``, ``r``): free rotation either way from the
    static position before the stop engages (``clearance``, rad) and the stop's rate beyond it
    (``stiffness``, N m/rad).  A nonlinearity of the time-domain environment only (not part of the
    linear model); read from ``data/end_stops.toml``, which the calibration never rewrites."""

    clearance_f: float
    clearance_r: float
    stiffness_f: float
    stiffness_r: float

    def __post_init__(self) -> None:
        for n in END_STOP_UNITS:
            v = getattr(self, n)
            if not isinstance(v, (int, float)) or not v == v or not 0 < v < float("inf"):
                raise ValueError(f"end-stop parameter {n} must be a finite number > 0 ({END_STOP_UNITS[n]}), got {v!r}")


def load_end_stops(path: str | Path | None = None) -> EndStopParams:
    """The end-stop parameters (``data/end_stops.toml`` unless ``path``); units checked."""
    path = _data_dir() / "end_stops.toml" if path is None else Path(path)
    with open(path, "rb") as fh:
        table = tomllib.load(fh).get("end_stops", {})
    vals = {}
    for name, unit in END_STOP_UNITS.items():
        e = table.get(name)
        if not isinstance(e, Mapping) or "value" not in e or "source" not in e or e.get("unit") != unit:
            raise ValueError(f"{path}: end-stop entry {name!r} needs value, source and unit {unit!r}")
        vals[name] = float(e["value"])
    extra = set(table) - set(END_STOP_UNITS)
    if extra:
        raise ValueError(f"{path}: unknown end-stop entries {sorted(extra)}")
    return EndStopParams(**vals)


#: units of the parameters :func:`perturbed_params` may scale: masses, inertias, stiffnesses, dampings
_PERTURBABLE_UNITS = ("kg", "kg m^2", "N/m", "N s/m", "N m/rad", "N m s/rad")
#: never perturbed: the nominal damping of the torsion bars is the semi-active damper's setting (the
#: passive reference and the unit of the action), not an uncertain plant parameter
_NOT_PERTURBED = ("Ct_f", "Ct_r")


def perturbable_names(load: str = "unloaded") -> tuple[str, ...]:
    """The *identified* (``source`` "identified ...") masses, inertias, stiffnesses and dampings of
    a load case, in :data:`PARAM_NAMES` order, without the bars' nominal damping Ct.  Geometry is
    left out: a +-15 % change of a track or a link position is another vehicle and can break the
    layout constraints of :class:`VehicleParams`; terrain parameters belong to the road."""
    e = param_entries(load)
    return tuple(n for n in PARAM_NAMES if n in e and e[n].source.startswith("identified")
                 and UNITS[n] in _PERTURBABLE_UNITS and n not in _NOT_PERTURBED)


def perturbed_params(p: VehicleParams, rng, spread: float = 0.15,
                     names: tuple[str, ...] | None = None) -> VehicleParams:
    """A copy of ``p`` with every parameter in ``names`` (default :func:`perturbable_names` of
    ``p.name``) multiplied by an independent factor uniform in ``[1 - spread, 1 + spread]`` drawn
    from the ``numpy.random.Generator`` ``rng`` (in ``names`` order: the same seed gives the same
    vehicle).  Model-uncertainty cells of the generalisation grid (``evaluate.py --grid``)."""
    if not (isinstance(spread, (int, float)) and 0.0 <= spread < 1.0):
        raise ValueError(f"spread must be a fraction in [0, 1), got {spread!r}")
    names = perturbable_names(p.name if p.name in LOADS else "unloaded") if names is None else tuple(names)
    unknown = [n for n in names if n not in PARAM_NAMES]
    if unknown:
        raise ValueError(f"unknown parameters {unknown}")
    f = rng.uniform(1.0 - spread, 1.0 + spread, len(names))
    return p.replace(**{n: getattr(p, n) * float(k) for n, k in zip(names, f)})
