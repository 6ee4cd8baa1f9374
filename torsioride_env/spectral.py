"""Frequency-domain analysis of the linear ride model (always-in-contact tires).

Units: frequency in Hz, seat accelerations in m/s^2 (x, y, z) and rad/s^2 (roll, pitch),
one-sided PSDs in (m/s^2)^2/Hz and (rad/s^2)^2/Hz.

The seat response to the four tire elevations is H(f) = seat_map (-w^2) (K - w^2 M + i w C)^-1
(Bk + i w Bc); with the terrain cross-spectral matrix S_zz (scipy.signal.csd convention,
S_ab = E[conj(Z_a) Z_b]) the output PSD matrix is H S_zz^T H^H.  rms values integrate the
PSDs, times |W(f)|^2 of an ISO 2631-1 weighting, over :data:`F_GRID` (trapezoid rule).

Definitions used everywhere in the project (docs/model.md):
* "weighted" rms: Wd (x, y), Wk (z), We (roll, pitch), each including the ISO band limiting;
* "unweighted" rms: the ISO band-limiting filter only (0.4-100 Hz, :func:`iso2631` "band");
* a_v = sqrt((1.4 a_wx)^2 + (1.4 a_wy)^2 + a_wz^2); A(8) = a_v sqrt(4 h / 8 h).
This is the linear model: tire lift-off (eq. 19) is not represented here; the time-domain
simulator (:mod:`torsioride_env.simulate`) handles it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from torsioride_env.model import _body_maps  # body kinematics

from . import iso2631, terrain
from .model import SEAT_OUTPUTS, RideModel
from .params import VehicleParams

#: frequency grid of the rms integrals (Hz): dense log spacing from 0.05 to 150 Hz
F_GRID = np.geomspace(0.05, 150.0, 1500)
WEIGHTING_OF = {"x": "Wd", "y": "Wd", "z": "Wk", "roll": "We", "pitch": "We"}
UNWEIGHTED = "band"
#: roughness band of the synthesised terrain (cycle/m): 20 m to 2 cm wavelength.  Longer waves
#: add nothing to ride vibration above 0.07 Hz at 5 km/h but metres of elevation (and of
#: track-to-track warp) to a time-domain record.
N_MIN, N_MAX = terrain.BAND_N
EXPOSURE_HOURS = 4.0


def terrain_spec(p: VehicleParams) -> terrain.TerrainSpec:
    """The terrain of a parameter set (:meth:`torsioride_env.terrain.TerrainSpec.of`)."""
    return terrain.TerrainSpec.of(p)


def displacement_frf(model: RideModel, f_hz: np.ndarray) -> np.ndarray:
    """(F, n, 4) complex: coordinates q per unit elevation of each tire input."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    Z = (model.K[None] - (w**2)[:, None, None] * model.M[None] + 1j * w[:, None, None] * model.C[None])
    B = model.Bk[None] + 1j * w[:, None, None] * model.Bc[None]
    return np.linalg.solve(Z, B)


def seat_frf(model: RideModel, f_hz: np.ndarray) -> np.ndarray:
    """(F, 5, 4) complex seat accelerations (x, y, z, roll, pitch) per unit tire elevation."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    X = displacement_frf(model, f_hz)
    return -(w**2)[:, None, None] * np.einsum("oi,fij->foj", model.seat_map, X)


def output_psd(H: np.ndarray, Szz: np.ndarray) -> np.ndarray:
    """Diagonal of H S^T H^H: (F, n_out) real one-sided PSDs."""
    return np.real(np.einsum("foa,fba,fob->fo", H, Szz, np.conj(H)))


def seat_psd(model: RideModel, speed: float, f_hz: np.ndarray | None = None,
             spec: terrain.TerrainSpec | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(f, PSD (F, 5)) of the seat accelerations at forward speed ``speed`` (m/s)."""
    f = F_GRID if f_hz is None else np.asarray(f_hz, dtype=float)
    spec = spec or terrain_spec(model.params)
    S = terrain.input_csd(spec, f, speed, model.params.wheelbase)
    return f, output_psd(seat_frf(model, f), S)


def tire_force_rms(model: RideModel, speed: float, f_hz: np.ndarray | None = None,
                   spec: terrain.TerrainSpec | None = None) -> np.ndarray:
    """rms dynamic vertical tire force (N) of each wheel [FL, FR, RL, RR] (linear model)."""
    f = F_GRID if f_hz is None else np.asarray(f_hz, dtype=float)
    spec = spec or terrain_spec(model.params)
    w = 2 * np.pi * f
    D = np.einsum("wn,fnk->fwk", model.Jz, displacement_frf(model, f)) - np.eye(4)[None]
    Ft = -(model.k_tire_z[None, :, None] + 1j * w[:, None, None] * model.c_tire_z[None, :, None]) * D
    P = output_psd(Ft, terrain.input_csd(spec, f, speed, model.params.wheelbase))
    return np.sqrt(np.trapezoid(P, f, axis=0))


@dataclass(frozen=True)
class RideMetrics:
    """rms values per seat axis, a_v and A(8) (SI)."""

    unweighted: dict
    weighted: dict
    a_v: float
    A8: float

    def as_dict(self) -> dict:
        return {"unweighted": dict(self.unweighted), "weighted": dict(self.weighted),
                "a_v": self.a_v, "A8": self.A8}


def metrics_from_psd(f: np.ndarray, psd: np.ndarray) -> RideMetrics:
    """Weighted and unweighted rms, a_v, A(8) from seat PSDs (F, 5)."""
    unw, wtd = {}, {}
    for k, ax in enumerate(SEAT_OUTPUTS):
        unw[ax] = float(iso2631.weighted_rms_from_psd(UNWEIGHTED, f, psd[:, k]))
        wtd[ax] = float(iso2631.weighted_rms_from_psd(WEIGHTING_OF[ax], f, psd[:, k]))
    av = float(iso2631.vector_sum(wtd["x"], wtd["y"], wtd["z"]))
    return RideMetrics(unw, wtd, av, float(iso2631.a8(av, EXPOSURE_HOURS)))


def ride_metrics(model: RideModel, speed: float, spec: terrain.TerrainSpec | None = None) -> RideMetrics:
    f, psd = seat_psd(model, speed, spec=spec)
    return metrics_from_psd(f, psd)


@dataclass(frozen=True)
class Mode:
    f_hz: float
    zeta: float
    dominant: str
    energy: dict  # kinetic-energy fraction per group: x, y, z, roll, pitch, axle, link (sum 1)


#: groups of the kinetic-energy split of a mode (sprung-mass coordinates, then axles, links)
ENERGY_GROUPS = ("x", "y", "z", "roll", "pitch", "axle", "link")


def state_eig(model: RideModel) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (2n,) and right eigenvectors (2n, 2n) of the state matrix
    A = [[0, I], [-M^-1 K, -M^-1 C]] of the state [q, qd]."""
    n = model.n
    MiK = np.linalg.solve(model.M, model.K)
    MiC = np.linalg.solve(model.M, model.C)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-MiK, -MiC]])
    return np.linalg.eig(A)


def _energy_split(model: RideModel, v: np.ndarray) -> np.ndarray:
    """(len(ENERGY_GROUPS), k) kinetic-energy fractions of k full-coordinate velocity vectors."""

    maps = _body_maps(model.params)
    e = np.zeros((len(ENERGY_GROUPS), v.shape[1]))
    S, m6 = maps["chassis"]
    u = np.abs(S @ v) ** 2
    e[:5] = m6[:5, None] * u[:5]
    for name, (S, m6) in maps.items():
        if name != "chassis":
            e[5 if name.startswith("axle") else 6] += m6 @ (np.abs(S @ v) ** 2)
    return e / e.sum(axis=0, keepdims=True)


def modes(model: RideModel, f_max: float = 20.0, eig: tuple | None = None) -> list[Mode]:
    """Damped modes below ``f_max`` (Hz), sorted by frequency, with the group (sprung-mass
    coordinate x, y, z, roll, pitch, or "axle"/"link") that holds most of the kinetic energy.
    ``eig``: the result of :func:`state_eig` if already computed."""
    lam, V = state_eig(model) if eig is None else eig
    wn = np.abs(lam)
    keep = np.flatnonzero((lam.imag > 1e-9) & (wn / (2 * np.pi) <= f_max))
    if keep.size == 0:
        return []
    e = _energy_split(model, model.T @ V[model.n:, keep])  # full-coordinate velocities
    out = []
    for c, k in enumerate(keep):
        en = {g: float(e[i, c]) for i, g in enumerate(ENERGY_GROUPS)}
        out.append(Mode(float(wn[k] / (2 * np.pi)), float(-lam[k].real / wn[k]), max(en, key=en.get), en))
    out.sort(key=lambda m: m.f_hz)
    return out


def output_frf_modal(model: RideModel, out_map: np.ndarray, f_hz: np.ndarray, eig: tuple | None = None) -> np.ndarray:
    """(F, k, 4) complex displacements out_map @ q per unit tire elevation, by modal
    superposition of the state-space model (fast: one eigen-decomposition instead of one linear
    solve per frequency; used by the calibration).

    With x = [q, qd], A = V diag(lam) V^-1 and the input matrices b_k = [0; M^-1 Bk],
    b_c = [0; M^-1 Bc]: X(w) = V diag(1/(i w - lam)) V^-1 (b_k + i w b_c) Z."""
    lam, V = state_eig(model) if eig is None else eig
    n = model.n
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    Vi = np.linalg.inv(V)
    bk = Vi[:, n:] @ np.linalg.solve(model.M, model.Bk)  # (2n, 4)
    bc = Vi[:, n:] @ np.linalg.solve(model.M, model.Bc)
    Cq = out_map @ V[:n]  # (k, 2n)
    R = Cq[None] / (1j * w[:, None, None] - lam[None, None, :])  # (F, k, 2n)
    return R @ bk + (1j * w)[:, None, None] * (R @ bc)


def seat_frf_modal(model: RideModel, f_hz: np.ndarray, eig: tuple | None = None) -> np.ndarray:
    """Same as :func:`seat_frf` (seat acceleration -w^2 seat_map q) by modal superposition."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    return -(w**2)[:, None, None] * output_frf_modal(model, model.seat_map, f_hz, eig)
