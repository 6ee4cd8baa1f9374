"""The identified vehicle: fixed estimates, free parameters with plausible bounds, payload model.

Units SI (kg, m, s, N, rad).  Geometry frame of :mod:`torsioride_env.params` (origin on the
ground under the front axle, x forward, z up; the rear axle at x = -wheelbase).

The paper indexes axle, link, bar and tire parameters per axle j = f, r; all of them are free
per axle here (untied).  The sprung inertias are searched as radii of gyration
(I_x = m_s r_x^2, I_y = m_s r_y^2), so that their plausibility bounds are stated directly.

Payload model (the loaded vehicle, docs/model.md "Payload").  A grapple skidder carries its load
as a bunch of stems whose butt ends hang in the grapple behind the rear axle and whose tops drag
on the ground.  Only the share m_p carried by the arch/grapple loads the vehicle; it is added to
the sprung mass as a rigid body at (x_p, z_p) with the radii of gyration
:data:`PAYLOAD_GYRATION` (parallel-axis theorem).  The ground-supported share is not part of
the vehicle (it rides on the terrain, not on the tires).  The tires stiffen under load: each
axle's vertical tire stiffness scales with its static load W_j as
KTz_j,loaded = KTz_j (W_j,loaded / W_j,unloaded)^e_k, with one identified exponent e_k
(0 = load-independent).  Nothing else changes with the load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import VehicleParams
from ..terrain import kmh_to_ms

#: values not fitted: typical of a 10-15 t grapple skidder (Cat 545 / JD 848 class, 30.5L-32
#: tires); same value front and rear, but separate parameters (untied)
FIXED: dict[str, tuple[float, str]] = {
    "wheelbase": (3.4, "estimate: typical wheelbase of a 12-15 t grapple skidder (3.2-3.8 m)"),
    "R_wf": (0.85, "estimate: loaded radius of a 30.5L-32 tire (0.91 m unloaded)"),
    "R_wr": (0.85, "estimate: loaded radius of a 30.5L-32 tire (0.91 m unloaded)"),
    "m_lf": (80.0, "estimate: steel link with two torsion-bar housings"),
    "m_lr": (80.0, "estimate: steel link with two torsion-bar housings"),
    "I_lf": (5.0, "estimate: 80 kg link of 0.5 m, m l^2/12 plus housings"),
    "I_lr": (5.0, "estimate: 80 kg link of 0.5 m, m l^2/12 plus housings"),
    "l0_f": (0.5, "estimate: link length (torsio-elastic linkage of Pazooki et al.)"),
    "l0_r": (0.5, "estimate: link length (torsio-elastic linkage of Pazooki et al.)"),
    "h1_f": (0.15, "estimate: links 0.15 m above the axle centre"),
    "h1_r": (0.15, "estimate: links 0.15 m above the axle centre"),
    "Cy_f": (5.0e3, "estimate: radial damping of the bushing (loss factor ~0.1 at 10 Hz)"),
    "Cy_r": (5.0e3, "estimate: radial damping of the bushing (loss factor ~0.1 at 10 Hz)"),
    "Cz_f": (5.0e3, "estimate: not identifiable (sensitivity: anywhere in 1-30 kN s/m it changes no calibration target "
                    "and the least-squares term by < 0.03 %; in series with stiff front bars); the bushing's radial "
                    "damping Cy (loss factor ~0.1 at 10 Hz)"),
    "seat_y": (0.0, "estimate: seat on the vehicle centre line"),
    "terrain_contact_length": (0.0, "paper: point-contact tires (no enveloping filter)"),
    "terrain_coherence_cutoff_n": (1.0 / kmh_to_ms(5.0), "paper: coherence cut-off 1 Hz at 5 km/h (spatial 0.72 cycle/m)"),
    "g": (9.81, "standard gravity"),
}


@dataclass(frozen=True)
class Free:
    """A fitted parameter: name, bounds (with their reason), log-scaled search, the fields it sets."""

    name: str
    lo: float
    hi: float
    log: bool
    targets: tuple[str, ...]
    note: str
    unit: str = ""


def _axle(j: str, word: str) -> tuple[Free, ...]:
    """The untied free parameters of axle ``j`` (those in :data:`FIXED` are left out)."""
    return tuple(f for f in _axle_all(j, word) if f.name not in FIXED)


def _axle_all(j: str, word: str) -> tuple[Free, ...]:
    return (
        Free(f"m_u{j}", 900.0, 1800.0, False, (f"m_u{j}",), f"{word} axle mass incl. wheels, differential, planetary hubs", "kg"),
        Free(f"I_u{j}", 500.0, 2500.0, True, (f"I_u{j}",), f"{word} axle roll inertia incl. wheels (2 x 400 kg wheels at 1.2 m: ~1150)", "kg m^2"),
        Free(f"T_{j}", 1.15, 1.4, False, (f"T_{j}",), f"{word} half track (track 2.3-2.8 m, 30.5L-32 tires)", "m"),
        Free(f"KTz_{j}", 4.0e5, 1.2e6, True, (f"KTz_{j}",), f"{word} tire vertical stiffness (30.5L-32 at 1.5-2.5 bar)", "N/m"),
        Free(f"CTz_{j}", 2.0e3, 2.5e4, True, (f"CTz_{j}",), f"{word} tire vertical damping", "N s/m"),
        Free(f"KTy_{j}", 1.2e5, 8.0e5, True, (f"KTy_{j}",), f"{word} tire lateral stiffness", "N/m"),
        Free(f"CTy_{j}", 1.5e3, 1.0e4, True, (f"CTy_{j}",), f"{word} tire lateral damping", "N s/m"),
        Free(f"KTx_{j}", 1.2e5, 1.0e6, True, (f"KTx_{j}",), f"{word} tire longitudinal stiffness", "N/m"),
        Free(f"CTx_{j}", 1.5e3, 1.0e4, True, (f"CTx_{j}",), f"{word} tire longitudinal damping", "N s/m"),
        Free(f"Ky_{j}", 1.0e6, 1.0e7, True, (f"Ky_{j}",), f"{word} torsion bar lateral (radial) stiffness", "N/m"),
        Free(f"Kz_{j}", 1.0e6, 2.0e7, True, (f"Kz_{j}",), f"{word} torsion bar vertical (radial) stiffness", "N/m"),
        Free(f"Cz_{j}", 1.0e3, 3.0e4, True, (f"Cz_{j}",), f"{word} torsion bar vertical (radial) damping", "N s/m"),
        Free(f"Kt_{j}", 1.5e4, 2.0e5, True, (f"Kt_{j}",), f"{word} torsional stiffness of one torsion bar", "N m/rad"),
        Free(f"Ct_{j}", 3.0e2, 1.5e4, True, (f"Ct_{j}",), f"{word} torsional damping of one torsion bar (nominal, passive)", "N m s/rad"),
        Free(f"L_{j}", 0.25, 0.6, False, (f"L_{j}",), f"{word} lateral position of the chassis-side torsion bar", "m"),
    )


VEHICLE_FREE: tuple[Free, ...] = (
    Free("m_s", 8000.0, 11500.0, False, ("m_s",), "sprung mass, both frame units, cabin, engine, arch (plausible 8-11.5 t)", "kg"),
    Free("r_x", 0.8, 1.2, False, (), "sprung roll radius of gyration, I_x = m_s r_x^2 (plausible 0.8-1.2 m)", "m"),
    Free("r_y", 1.2, 2.6, False, (), "sprung pitch radius of gyration, I_y = m_s r_y^2 (7 m long vehicle)", "m"),
    Free("cg_x", -2.2, -0.9, False, ("cg_x",), "sprung CG behind the front axle (front-engined: 45-75 % of the weight on the front axle)", "m"),
    Free("cg_z", 1.05, 1.6, False, ("cg_z",), "sprung CG height above ground (plausible 1.05-1.6 m)", "m"),
    Free("seat_x", -1.7, -0.3, False, ("seat_x",), "cabin floor point behind the front axle, on the front frame, nearer the front axle", "m"),
    Free("seat_z", 1.5, 2.4, False, ("seat_z",), "cabin floor height above ground (plausible 1.5-2.4 m)", "m"),
) + _axle("f", "front") + _axle("r", "rear") + (
    Free("alpha", 1.0e-5, 2.0e-3, True, ("terrain_alpha",), "terrain roughness coefficient G(1 cycle/m)", "m^3"),
    Free("beta", 1.5, 3.5, False, ("terrain_beta",), "terrain waviness (plausible 1.5-3.5)", "1"),
    Free("p_coh", 1.0, 4.0, False, ("terrain_coherence_exponent",), "exponent p of the left/right coherency 1/(1+(n/n_c)^p)", "1"),
)
PAYLOAD: tuple[Free, ...] = (
    Free("m_p", 1500.0, 4500.0, False, (), "payload share carried by the arch/grapple (sprung), >= 1.5 t", "kg"),
    Free("x_p", -5.0, -3.5, False, (), "carried payload CG x (grapple 0.1-1.6 m behind the rear axle)", "m"),
    Free("z_p", 1.2, 2.6, False, (), "carried payload CG height above ground", "m"),
    Free("e_k", 0.0, 1.0, False, (), "exponent of the load dependence of the vertical tire stiffness", "1"),
)
ALL_FREE: tuple[Free, ...] = VEHICLE_FREE + PAYLOAD
NAMES = tuple(f.name for f in ALL_FREE)
#: payload own inertia: radii of gyration (m) of a log bunch about its CG (roll, pitch)
PAYLOAD_GYRATION = (0.6, 1.0)
#: VehicleParams fields a load changes
LOAD_CHANGED = ("m_s", "cg_x", "cg_z", "I_x", "I_y", "KTz_f", "KTz_r")


def to_unit(free: dict[str, float]) -> np.ndarray:
    """Free parameters -> the unit cube of the search (log scale where ``log``)."""
    out = []
    for f in ALL_FREE:
        v = free[f.name]
        out.append((math.log(v / f.lo) / math.log(f.hi / f.lo)) if f.log else (v - f.lo) / (f.hi - f.lo))
    return np.asarray(out)


def from_unit(u: np.ndarray) -> dict[str, float]:
    """The unit cube of the search -> free parameters (clipped into the bounds)."""
    out = {}
    for f, x in zip(ALL_FREE, np.asarray(u, dtype=float)):
        x = min(1.0, max(0.0, float(x)))
        out[f.name] = f.lo * (f.hi / f.lo) ** x if f.log else f.lo + x * (f.hi - f.lo)
    return out


def vehicle_values(free: dict[str, float]) -> dict[str, float]:
    """All VehicleParams values of the unloaded vehicle."""
    vals = {k: v for k, (v, _) in FIXED.items()}
    for f in VEHICLE_FREE:
        for t in f.targets:
            vals[t] = free[f.name]
    vals["I_x"] = free["m_s"] * free["r_x"] ** 2
    vals["I_y"] = free["m_s"] * free["r_y"] ** 2
    return vals


def axle_loads(v: dict[str, float], m_extra: float = 0.0, x_extra: float = 0.0) -> tuple[float, float]:
    """Static vertical loads (N) on the front and rear tires of a rigid two-axle vehicle:
    sprung mass (at cg_x) plus ``m_extra`` at ``x_extra`` (geometry frame), axles and links."""
    wb, g = v["wheelbase"], v["g"]
    m, x = v["m_s"] + m_extra, (v["m_s"] * v["cg_x"] + m_extra * x_extra) / (v["m_s"] + m_extra)
    rear = m * (-x) / wb
    front = m - rear
    return (front + v["m_uf"] + 2 * v["m_lf"]) * g, (rear + v["m_ur"] + 2 * v["m_lr"]) * g


def loaded_values(unloaded: dict[str, float], free: dict[str, float]) -> dict[str, float]:
    """Unloaded vehicle + carried payload (parallel-axis theorem) + load-dependent tire stiffness."""
    m0, x0, z0 = unloaded["m_s"], unloaded["cg_x"], unloaded["cg_z"]
    mp, xp, zp = free["m_p"], free["x_p"], free["z_p"]
    m = m0 + mp
    xc = (m0 * x0 + mp * xp) / m
    zc = (m0 * z0 + mp * zp) / m
    rx, ry = PAYLOAD_GYRATION
    Ix = unloaded["I_x"] + m0 * (z0 - zc) ** 2 + mp * rx**2 + mp * (zp - zc) ** 2
    Iy = unloaded["I_y"] + m0 * ((x0 - xc) ** 2 + (z0 - zc) ** 2) + mp * ry**2 + mp * ((xp - xc) ** 2 + (zp - zc) ** 2)
    w0 = axle_loads(unloaded)
    w1 = axle_loads(unloaded, mp, xp)
    out = dict(unloaded)
    out.update(m_s=m, cg_x=xc, cg_z=zc, I_x=Ix, I_y=Iy,
               KTz_f=unloaded["KTz_f"] * (w1[0] / w0[0]) ** free["e_k"],
               KTz_r=unloaded["KTz_r"] * (w1[1] / w0[1]) ** free["e_k"])
    return out


def params_pair(free: dict[str, float]) -> tuple[VehicleParams, VehicleParams]:
    """(unloaded, loaded) parameter sets of a free-parameter vector (ValueError if inconsistent)."""
    u = vehicle_values(free)
    return VehicleParams(name="unloaded", **u), VehicleParams(name="loaded", **loaded_values(u, free))


def recover_free(pu: VehicleParams, pl: VehicleParams) -> dict[str, float]:
    """The free parameters (incl. payload) of a pair of parameter sets (inverse of params_pair)."""
    free = {}
    for f in VEHICLE_FREE:
        if f.targets:
            free[f.name] = getattr(pu, f.targets[0])
    free["r_x"] = math.sqrt(pu.I_x / pu.m_s)
    free["r_y"] = math.sqrt(pu.I_y / pu.m_s)
    mp = pl.m_s - pu.m_s
    free["m_p"] = mp
    free["x_p"] = (pl.m_s * pl.cg_x - pu.m_s * pu.cg_x) / mp
    free["z_p"] = (pl.m_s * pl.cg_z - pu.m_s * pu.cg_z) / mp
    w0 = axle_loads(vehicle_values(free))
    w1 = axle_loads(vehicle_values(free), mp, free["x_p"])
    free["e_k"] = math.log(pl.KTz_r / pu.KTz_r) / math.log(w1[1] / w0[1])
    return free
