"""Linear 3-D ride model of the articulated skidder with torsio-elastic axle suspensions.

Units: SI (m, kg, s, N); angles in rad.  Frame: x forward, y to the left, z up (right-handed);
roll phi about x (positive: left side up), pitch theta about y (positive: nose *down*),
small rotations, so the displacement of a point r of a body is u + w x r with w = (phi, theta, 0).
All coordinates are absolute displacements from static equilibrium.

Generalised coordinates of the full (both-axle-suspended) model, 23 DoF (:data:`COORDS`)::

    0 x_s  1 y_s  2 z_s  3 phi_s  4 theta_s           sprung mass (both frame units)
    5 y_uf 6 z_uf 7 phi_uf   8 y_ur 9 z_ur 10 phi_ur   front / rear axle
    11..13 link 1 (front left)  y, z, phi              suspension links
    14..16 link 2 (front right), 17..19 link 3 (rear left), 20..22 link 4 (rear right)

Axles and links follow the sprung mass in x translation and in pitch (the paper's eq. 1 uses
the total mass for x).  A link is a lateral beam: its chassis-side torsion bar sits at
y = +-L_j, its axle-side bar at y = +-(L_j + l0_j), both at height h1_j above the axle centre.
Each bar has radial stiffness/damping (Ky, Cy), (Kz, Cz) and torsional (Kt, Ct).  Tires are
point contacts at (x_j, +-T_j, ground): vertical force on the axle from its heave and roll,
lateral force on the axle from the lateral motion of the contact point (y_u + R_w phi_u),
longitudinal force from the chassis contact point (x_s - H theta_s).

An unsuspended axle ("none" of the suspension) is a kinematic constraint: its axle and link
coordinates are eliminated by q_full = T q (rigidly attached to the sprung mass), not a stiff
spring.  The assembled system is

    M qdd + C qd + K q = Bk z0 + Bc z0d + Gt tau + Gl f_lift

z0: elevations under the four tires [FL, FR, RL, RR]; tau: extra torques of the 8 torsion bars
(one chassis-side and one axle-side bar per link, order link1 chassis, link1 axle, link2 ...),
f_lift: vertical forces on the tires (used to cancel tension when a tire lifts off).
See docs/model.md for every equation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .params import VehicleParams

COORDS = (
    "x_s", "y_s", "z_s", "phi_s", "theta_s",
    "y_uf", "z_uf", "phi_uf", "y_ur", "z_ur", "phi_ur",
    "y_1", "z_1", "phi_1", "y_2", "z_2", "phi_2",
    "y_3", "z_3", "phi_3", "y_4", "z_4", "phi_4",
)
N_FULL = len(COORDS)
SUSPENSIONS = ("front", "rear", "both", "none")
WHEELS = ("FL", "FR", "RL", "RR")
SEAT_OUTPUTS = ("x", "y", "z", "roll", "pitch")
# torsion bars: (link index 0..3, "chassis"|"axle")
BARS = tuple((i, side) for i in range(4) for side in ("chassis", "axle"))

_AX = {"f": 0, "r": 1}


def _link_axle(i: int) -> str:
    return "f" if i < 2 else "r"


def _link_side(i: int) -> float:
    return 1.0 if i % 2 == 0 else -1.0  # links 1, 3 on the left (+y)


def _skew(r: np.ndarray) -> np.ndarray:
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass(frozen=True)
class Geometry:
    """Positions relative to the sprung-mass CG (m), derived from :class:`VehicleParams`."""

    x_f: float  # front axle ahead of the CG (> 0)
    x_r: float  # rear axle (< 0)
    H: float  # CG height above ground
    seat: tuple[float, float, float]

    @staticmethod
    def of(p: VehicleParams) -> "Geometry":
        return Geometry(
            x_f=-p.cg_x,
            x_r=-p.wheelbase - p.cg_x,
            H=p.cg_z,
            seat=(p.seat_x - p.cg_x, p.seat_y, p.seat_z - p.cg_z),
        )


def _body_maps(p: VehicleParams) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """For each body: (S, mass6) with S (6 x 23) mapping q to the body's CG motion
    (dx, dy, dz, rx, ry, rz) and mass6 the diagonal of its 6x6 inertia at the CG."""
    g = Geometry.of(p)
    maps: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    S = np.zeros((6, N_FULL))
    S[0, 0] = S[1, 1] = S[2, 2] = S[3, 3] = S[4, 4] = 1.0
    maps["chassis"] = (S, np.array([p.m_s, p.m_s, p.m_s, p.I_x, p.I_y, 0.0]))
    for j, (iy, xj) in {"f": (5, g.x_f), "r": (8, g.x_r)}.items():
        zrel = p.R_(j) - g.H  # axle centre relative to CG
        S = np.zeros((6, N_FULL))
        S[0, 0] = 1.0
        S[0, 4] = zrel  # dx = z * theta
        S[1, iy] = S[2, iy + 1] = S[3, iy + 2] = 1.0
        S[4, 4] = 1.0
        m, I = p.get("m_u", j), p.get("I_u", j)
        maps[f"axle_{j}"] = (S, np.array([m, m, m, I, 0.0, 0.0]))
    for i in range(4):
        j = _link_axle(i)
        zrel = p.R_(j) + p.h1_(j) - g.H
        S = np.zeros((6, N_FULL))
        S[0, 0] = 1.0
        S[0, 4] = zrel
        k = 11 + 3 * i
        S[1, k] = S[2, k + 1] = S[3, k + 2] = 1.0
        S[4, 4] = 1.0
        m, I = p.get("m_l", j), p.get("I_l", j)
        maps[f"link_{i + 1}"] = (S, np.array([m, m, m, I, 0.0, 0.0]))
    return maps


def _point(S: np.ndarray, r) -> np.ndarray:
    """3 x 23 map from q to the displacement of point r (relative to the body CG)."""
    r = np.asarray(r, dtype=float)
    return S[:3] - _skew(r) @ S[3:]  # u + w x r = u - [r]x w


def body_positions(p: VehicleParams) -> dict[str, np.ndarray]:
    """CG position of each body relative to the sprung CG (m)."""
    g = Geometry.of(p)
    out = {"chassis": np.zeros(3)}
    for j, xj in (("f", g.x_f), ("r", g.x_r)):
        out[f"axle_{j}"] = np.array([xj, 0.0, p.R_(j) - g.H])
    for i in range(4):
        j = _link_axle(i)
        xj = g.x_f if j == "f" else g.x_r
        s = _link_side(i)
        out[f"link_{i + 1}"] = np.array([xj, s * (p.L_(j) + p.l0_(j) / 2), p.R_(j) + p.h1_(j) - g.H])
    return out


@dataclass(frozen=True)
class Element:
    """A linear spring-damper acting on the scalar relative displacement d = J q (- input)."""

    name: str
    J: np.ndarray  # (23,)
    k: float
    c: float
    kind: str  # "bar_y", "bar_z", "bar_t", "tire_x", "tire_y", "tire_z"
    index: int  # bar index into BARS, or wheel index


def link_attachment_points(p: VehicleParams) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each link 1..4: the 3 x 23 maps from q to the displacement of its chassis-side
    torsion-bar point on the chassis, (x_j, s L_j, z_link), and of its axle-side bar point on
    the axle, (0, s (L_j + l0_j), h1_j) relative to the axle centre (full coordinates)."""
    maps = _body_maps(p)
    pos = body_positions(p)
    g = Geometry.of(p)
    Sc = maps["chassis"][0]
    out = []
    for i in range(4):
        j = _link_axle(i)
        s = _link_side(i)
        xj = g.x_f if j == "f" else g.x_r
        Pc = _point(Sc, [xj, s * p.L_(j), pos[f"link_{i + 1}"][2]])
        Pa = _point(maps[f"axle_{j}"][0], [0.0, s * (p.L_(j) + p.l0_(j)), p.h1_(j)])
        out.append((Pc, Pa))
    return out


def elements(p: VehicleParams) -> list[Element]:
    """All spring-damper elements of the full 23-DoF model."""
    maps = _body_maps(p)
    Sc = maps["chassis"][0]
    out: list[Element] = []
    ey, ez = np.array([0, 1.0, 0]), np.array([0, 0, 1.0])
    for i, (Pc, Pa) in enumerate(link_attachment_points(p)):
        j = _link_axle(i)
        s = _link_side(i)
        Sl = maps[f"link_{i + 1}"][0]
        Sa = maps[f"axle_{j}"][0]
        l0 = p.l0_(j)
        # chassis-side bar: chassis point Pc vs link inner end (0, -s l0/2, 0)
        Pl_in = _point(Sl, [0.0, -s * l0 / 2, 0.0])
        # axle-side bar: link outer end vs axle point Pa
        Pl_out = _point(Sl, [0.0, s * l0 / 2, 0.0])
        bc, ba = BARS.index((i, "chassis")), BARS.index((i, "axle"))
        out.append(Element(f"bar{i+1}c_y", ey @ (Pc - Pl_in), p.get("Ky", j), p.get("Cy", j), "bar_y", bc))
        out.append(Element(f"bar{i+1}c_z", ez @ (Pc - Pl_in), p.get("Kz", j), p.get("Cz", j), "bar_z", bc))
        out.append(Element(f"bar{i+1}c_t", Sc[3] - Sl[3], p.get("Kt", j), p.get("Ct", j), "bar_t", bc))
        out.append(Element(f"bar{i+1}a_y", ey @ (Pl_out - Pa), p.get("Ky", j), p.get("Cy", j), "bar_y", ba))
        out.append(Element(f"bar{i+1}a_z", ez @ (Pl_out - Pa), p.get("Kz", j), p.get("Cz", j), "bar_z", ba))
        out.append(Element(f"bar{i+1}a_t", Sl[3] - Sa[3], p.get("Kt", j), p.get("Ct", j), "bar_t", ba))
    for w in range(4):
        j = "f" if w < 2 else "r"
        s = 1.0 if w % 2 == 0 else -1.0
        Sa = maps[f"axle_{j}"][0]
        Pt = _point(Sa, [0.0, s * p.T_(j), -p.R_(j)])
        out.append(Element(f"tire{WHEELS[w]}_x", Pt[0], p.get("KTx", j), p.get("CTx", j), "tire_x", w))
        out.append(Element(f"tire{WHEELS[w]}_y", Pt[1], p.get("KTy", j), p.get("CTy", j), "tire_y", w))
        out.append(Element(f"tire{WHEELS[w]}_z", Pt[2], p.get("KTz", j), p.get("CTz", j), "tire_z", w))
    return out


def constraint_transform(p: VehicleParams, suspension: str) -> np.ndarray:
    """T (23 x n) with q_full = T q for the given suspension set-up.

    An unsuspended axle and its two links move rigidly with the sprung mass."""
    if suspension not in SUSPENSIONS:
        raise ValueError(f"suspension must be one of {SUSPENSIONS}, got {suspension!r}")
    rigid = {"front": ["r"], "rear": ["f"], "both": [], "none": ["f", "r"]}[suspension]
    keep = list(range(5))
    for j, base in (("f", 5), ("r", 8)):
        if j not in rigid:
            keep += [base, base + 1, base + 2]
    for i in range(4):
        if _link_axle(i) not in rigid:
            keep += [11 + 3 * i, 12 + 3 * i, 13 + 3 * i]
    T = np.zeros((N_FULL, len(keep)))
    for col, k in enumerate(keep):
        T[k, col] = 1.0
    pos = body_positions(p)
    Sc_red = T[:5]  # chassis coordinates (always kept, first five columns)
    for j, base in (("f", 5), ("r", 8)):
        if j in rigid:
            P = _point(np.vstack([np.eye(5, N_FULL)[:5], np.zeros((1, N_FULL))]), pos[f"axle_{j}"])  # 3x23
            P = P @ T
            T[base] = P[1]
            T[base + 1] = P[2]
            T[base + 2] = Sc_red[3]
    for i in range(4):
        j = _link_axle(i)
        if j in rigid:
            P = _point(np.vstack([np.eye(5, N_FULL)[:5], np.zeros((1, N_FULL))]), pos[f"link_{i + 1}"]) @ T
            T[11 + 3 * i] = P[1]
            T[12 + 3 * i] = P[2]
            T[13 + 3 * i] = Sc_red[3]
    return T


@dataclass(frozen=True, eq=False)
class RideModel:
    """Assembled linear model of one suspension set-up and load case.

    Matrices are in the reduced coordinates q (n = number of free DoF); ``T`` maps them to the
    23 full coordinates.  Inputs: ``Bk`` (n x 4) and ``Bc`` (n x 4) for tire elevations and
    their rates, ``Gt`` (n x 8) for extra torsion-bar torques, ``Gl`` (n x 4) for tire vertical
    forces.  ``Jt`` (8 x n) gives the relative rotation of each torsion bar (so its rate is
    ``Jt @ qd``), ``Jz`` (4 x n) the tire contact-point heave.
    """

    params: VehicleParams
    suspension: str
    T: np.ndarray
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Bk: np.ndarray
    Bc: np.ndarray
    Gt: np.ndarray
    Gl: np.ndarray
    Jt: np.ndarray
    Jz: np.ndarray
    Jx: np.ndarray  # tire contact longitudinal (4 x n)
    Jy: np.ndarray  # tire contact lateral (4 x n)
    ct_bar: np.ndarray  # nominal torsional damping of each of the 8 bars (N m s/rad)
    k_tire_z: np.ndarray
    c_tire_z: np.ndarray
    seat_map: np.ndarray  # 5 x n: seat (ax, ay, az, roll, pitch) acceleration = seat_map @ qdd
    damper_elements: tuple  # (Element, ...) all damped elements, for dissipation checks

    @property
    def n(self) -> int:
        return self.M.shape[0]

    @property
    def suspended_links(self) -> tuple[int, ...]:
        """Indices (0..3) of the links of the suspended axles."""
        return {"front": (0, 1), "rear": (2, 3), "both": (0, 1, 2, 3), "none": ()}[self.suspension]

    @cached_property
    def static_deflection(self) -> np.ndarray:
        """Static displacement q under gravity (m, rad) from the unloaded-spring state."""
        return np.linalg.solve(self.K, self.gravity_force)

    @cached_property
    def gravity_force(self) -> np.ndarray:
        p = self.params
        f = np.zeros(N_FULL)
        for name, (S, m6) in _body_maps(p).items():
            f += S.T @ np.array([0, 0, -m6[0] * p.g, 0, 0, 0])
        return self.T.T @ f

    @cached_property
    def static_tire_loads(self) -> np.ndarray:
        """Vertical static force of each tire on the ground (N, positive = compression)."""
        return -self.k_tire_z * (self.Jz @ self.static_deflection)


@dataclass(frozen=True, eq=False)
class FullModel:
    """The 23-DoF matrices of one parameter set before the constraint of unsuspended axles
    (:func:`assemble_full`); :func:`reduce_model` applies a suspension set-up."""

    params: VehicleParams
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Bk: np.ndarray
    Bc: np.ndarray
    Gt: np.ndarray
    Jt: np.ndarray
    Jz: np.ndarray
    Jx: np.ndarray
    Jy: np.ndarray
    ct_bar: np.ndarray
    k_tire_z: np.ndarray
    c_tire_z: np.ndarray
    seat_map: np.ndarray
    damper_elements: tuple


def assemble_full(p: VehicleParams) -> FullModel:
    """M, C, K and the input/output maps of the full 23-DoF model (all axles suspended)."""
    maps = _body_maps(p)
    M = np.zeros((N_FULL, N_FULL))
    for S, m6 in maps.values():
        M += S.T @ np.diag(m6) @ S
    els = elements(p)
    J = np.array([e.J for e in els])
    k = np.array([e.k for e in els])
    c = np.array([e.c for e in els])
    K = (J.T * k) @ J
    C = (J.T * c) @ J
    kind = np.array([e.kind for e in els])
    idx = np.array([e.index for e in els])

    def rows(name: str, n: int) -> np.ndarray:
        out = np.zeros((n, N_FULL))
        sel = kind == name
        out[idx[sel]] = J[sel]
        return out

    def vals(name: str, v: np.ndarray, n: int) -> np.ndarray:
        out = np.zeros(n)
        sel = kind == name
        out[idx[sel]] = v[sel]
        return out

    Jz, Jt = rows("tire_z", 4), rows("bar_t", 8)
    kz, cz = vals("tire_z", k, 4), vals("tire_z", c, 4)
    S6 = np.zeros((6, N_FULL))
    S6[:5, :5] = np.eye(5)
    P = _point(S6, np.asarray(Geometry.of(p).seat))
    # a bar torque tau (applied in the sense of the bar's restoring moment) contributes
    # -J^T tau to the generalised forces, exactly as the damper moment c * (J qd) does.
    return FullModel(
        params=p, M=M, C=C, K=K, Bk=Jz.T * kz, Bc=Jz.T * cz, Gt=-Jt.T, Jt=Jt, Jz=Jz,
        Jx=rows("tire_x", 4), Jy=rows("tire_y", 4), ct_bar=vals("bar_t", c, 8), k_tire_z=kz, c_tire_z=cz,
        seat_map=np.vstack([P, S6[3], S6[4]]), damper_elements=tuple(e for e in els if e.c > 0),
    )


def reduce_model(full: FullModel, suspension: str = "both") -> RideModel:
    """The :class:`RideModel` of a suspension set-up from the full matrices (q_full = T q)."""
    T = constraint_transform(full.params, suspension)
    Tt = T.T
    return RideModel(
        params=full.params, suspension=suspension, T=T,
        M=Tt @ full.M @ T, C=Tt @ full.C @ T, K=Tt @ full.K @ T,
        Bk=Tt @ full.Bk, Bc=Tt @ full.Bc, Gt=Tt @ full.Gt, Gl=Tt @ full.Jz.T,  # Gl: a vertical force f
        Jt=full.Jt @ T, Jz=full.Jz @ T, Jx=full.Jx @ T, Jy=full.Jy @ T,  # on tire w does work f dz
        ct_bar=full.ct_bar.copy(), k_tire_z=full.k_tire_z.copy(), c_tire_z=full.c_tire_z.copy(),
        seat_map=full.seat_map @ T, damper_elements=full.damper_elements,
    )


def assemble(p: VehicleParams, suspension: str = "both") -> RideModel:
    """Assemble M, C, K and the input/output maps for a suspension set-up."""
    if suspension not in SUSPENSIONS:
        raise ValueError(f"suspension must be one of {SUSPENSIONS}, got {suspension!r}")
    return reduce_model(assemble_full(p), suspension)
