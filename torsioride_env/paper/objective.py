"""Cheap evaluation of the six set-ups and the calibration targets (the fit's objective).

Units: rms in m/s^2 and rad/s^2, frequencies in Hz, deviations as fractions (model/paper - 1).

:func:`evaluate` computes, for both loads and the front-, rear- and both-suspended set-ups, the
seat rms values (weighted, unweighted), a_v, A(8), the modes and the peak ratio of the dynamic
tire force to the static load, on the coarse grid :data:`F_FIT` with modal superposition
(:func:`torsioride_env.spectral.output_frf_modal`) and weightings evaluated once.
:func:`checks` turns that into the calibration targets (items 1-4; item 5's "at most 3
parameters on a bound" is added by :func:`objective`), each with a pass flag and a continuous
hinge (0 well inside the bound) used by the search; :func:`objective` weighs them lexicographically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np

from .. import iso2631, spectral, terrain
from ..model import assemble_full, reduce_model
from ..params import VehicleParams
from . import vehicle
from .tables import AXES, CONFIGS, PAPER_LOAD_RATIO, PAPER_TABLE1, PAPER_TABLE2, table_dict

SPEED = terrain.kmh_to_ms(5.0)
#: frequency grid of the fit (Hz); docs/parameters.md reports the full-grid (1500 point) residuals
F_FIT = np.geomspace(0.05, 150.0, 320)
#: the dynamic tire-force rms stays below this share of the static load (rare lift-off at 5 km/h)
TIRE_MAX = 0.35
#: hinges start at this share of each bound (aim a little inside it)
MARGIN = 0.93
#: calibration targets
B = {"mean_A8": 0.07, "A8": 0.12, "a_v": 0.12, "w": 0.15, "u": 0.25, "w_exc": 0.35, "u_exc": 0.45, "n_exc": 4,
     "median_w": 0.07, "ratio": 0.05, "t1_avA8": 0.07, "t1_w": 0.20, "t1_u": 0.30,
     "z_tol": {"front": 0.45, "rear": 0.45, "both": 0.25}, "z_f": {"front": 2.1, "rear": 2.1, "both": 1.8},
     "window": (0.8, 1.1), "roll_share": 0.10, "pitch_share": 0.05, "max_at_bound": 3}


@cache
def _weights(f_key: tuple) -> dict[str, np.ndarray]:
    """Trapezoid quadrature weights times |W(f)|^2 of each weighting on a grid."""
    f = np.asarray(f_key)
    dw = np.zeros_like(f)
    dw[1:] += np.diff(f) / 2
    dw[:-1] += np.diff(f) / 2
    names = set(spectral.WEIGHTING_OF.values()) | {spectral.UNWEIGHTED}
    out = {n: dw * np.abs(iso2631.frequency_response(n, f)) ** 2 for n in names}
    out["trapezoid"] = dw
    return out


@dataclass(frozen=True)
class ConfigResult:
    w: dict
    u: dict
    a_v: float
    A8: float
    modes: tuple
    tire: float  # max over wheels of rms dynamic tire force / static load


def eval_config(p: VehicleParams, full, suspension: str, f: np.ndarray = F_FIT) -> ConfigResult:
    m = reduce_model(full, suspension)
    eig = spectral.state_eig(m)
    S = terrain.input_csd(spectral.terrain_spec(p), f, SPEED, p.wheelbase)
    w = 2 * np.pi * f
    X = spectral.output_frf_modal(m, np.vstack([m.seat_map, m.Jz]), f, eig)
    Y = np.empty_like(X)
    Y[:, :5] = -(w**2)[:, None, None] * X[:, :5]  # seat accelerations
    kc = m.k_tire_z[None, :, None] + 1j * w[:, None, None] * m.c_tire_z[None, :, None]
    Y[:, 5:] = -kc * (X[:, 5:] - np.eye(4)[None])  # dynamic tire forces (N)
    P = np.real(np.sum((Y @ np.swapaxes(S, 1, 2)) * np.conj(Y), axis=-1))  # diag of Y S^T Y^H
    psd = P[:, :5]
    W = _weights(tuple(f))
    unw = {a: math.sqrt(max(float(W[spectral.UNWEIGHTED] @ psd[:, k]), 0.0)) for k, a in enumerate(AXES)}
    wtd = {a: math.sqrt(max(float(W[spectral.WEIGHTING_OF[a]] @ psd[:, k]), 0.0)) for k, a in enumerate(AXES)}
    av = float(iso2631.vector_sum(wtd["x"], wtd["y"], wtd["z"]))
    frms = np.sqrt(np.maximum(W["trapezoid"] @ P[:, 5:], 0.0))
    tire = float(np.max(frms / m.static_tire_loads))
    md = tuple(x for x in spectral.modes(m, 5.0, eig=eig))
    return ConfigResult(wtd, unw, av, float(iso2631.a8(av, spectral.EXPOSURE_HOURS)), md, tire)


def evaluate(pu: VehicleParams, pl: VehicleParams, f: np.ndarray = F_FIT) -> dict:
    """{(load, suspension): ConfigResult} for both loads and the three suspended set-ups."""
    out = {}
    for load, p in (("unloaded", pu), ("loaded", pl)):
        full = assemble_full(p)
        for s in CONFIGS:
            out[load, s] = eval_config(p, full, s, f)
    return out


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    hinge: float  # 0 inside MARGIN x bound, grows with the violation
    detail: str


def _hinge(v: float, lim: float) -> float:
    return max(0.0, v / lim - MARGIN)


def _dev(a: float, b: float) -> float:
    return a / b - 1.0


def bounce_mode(modes) -> spectral.Mode | None:
    """The mode (< 5 Hz) with the largest vertical (z) kinetic-energy share."""
    return max(modes, key=lambda m: m.energy["z"]) if modes else None


def window_mode(modes, group: str, lo: float = 0.8, hi: float = 1.1):
    """The mode in [lo, hi] Hz with the largest kinetic-energy share of ``group`` (None if none)."""
    c = [m for m in modes if lo <= m.f_hz <= hi]
    return max(c, key=lambda m: m.energy[group]) if c else None


def cell_devs(res: dict) -> list[tuple[str, str, str, str, float]]:
    """(load, suspension, kind w|u, axis, deviation) of the 60 Table-2 per-axis cells."""
    out = []
    for (load, s), r in res.items():
        ref = table_dict(PAPER_TABLE2[load][s])
        for a in AXES:
            out.append((load, s, "w", a, _dev(r.w[a], ref["weighted"][a])))
            out.append((load, s, "u", a, _dev(r.u[a], ref["unweighted"][a])))
    return out


def _cell_checks(res: dict) -> list[Check]:
    cells = cell_devs(res)
    strict = [abs(d) / B[k] for (_, _, k, _, d) in cells]
    order = np.argsort(strict)[::-1]
    exc = [i for i in order[: B["n_exc"]] if strict[i] > MARGIN]
    out = []
    h = 0.0
    for i, (load, s, k, a, d) in enumerate(cells):
        lim = B[k + "_exc"] if i in exc else B[k]
        h += _hinge(abs(d), lim)
    n_over = sum(1 for x in strict if x > 1.0)
    worst_exc = max([abs(cells[i][4]) / B[cells[i][2] + "_exc"] for i in order[: B["n_exc"]]] + [0.0])
    ok = n_over <= B["n_exc"] and worst_exc <= 1.0
    names = ", ".join(f"{cells[i][0]} {cells[i][1]} {cells[i][2]} {cells[i][3]} {100 * cells[i][4]:+.1f}%"
                      for i in order[:n_over])
    out.append(Check("B1 cells (w 15 %, u 25 %, <= 4 exceptions 35/45 %)", ok, h, f"{n_over} cells beyond: {names}"))
    wd = [abs(d) for (_, _, k, _, d) in cells if k == "w"]
    med = float(np.median(wd))
    out.append(Check("B1 median |weighted dev| <= 7 %", med <= B["median_w"], 3 * _hinge(med, B["median_w"]), f"{100 * med:.2f} %"))
    return out


def _table2_checks(res: dict) -> list[Check]:
    out = []
    for load in ("unloaded", "loaded"):
        devs = [_dev(res[load, s].A8, PAPER_TABLE2[load][s]["A8"]) for s in CONFIGS]
        mean = float(np.mean(devs))
        out.append(Check(f"B1 mean A8 dev {load}", abs(mean) <= B["mean_A8"], 2 * _hinge(abs(mean), B["mean_A8"]), f"{100 * mean:+.1f} %"))
        for s, d in zip(CONFIGS, devs):
            dv = _dev(res[load, s].a_v, PAPER_TABLE2[load][s]["a_v"])
            out.append(Check(f"B1 A8 {load} {s}", abs(d) <= B["A8"], _hinge(abs(d), B["A8"]), f"{100 * d:+.1f} %"))
            out.append(Check(f"B1 a_v {load} {s}", abs(dv) <= B["a_v"], _hinge(abs(dv), B["a_v"]), f"{100 * dv:+.1f} %"))
        a = {s: res[load, s].A8 for s in CONFIGS}
        h = max(0.0, a["both"] / a["front"] - 0.97) + max(0.0, a["front"] / a["rear"] - 0.97)
        out.append(Check(f"B1 ordering {load}", a["both"] < a["front"] < a["rear"], 10 * h,
                         f"both {a['both']:.3f} front {a['front']:.3f} rear {a['rear']:.3f}"))
    out += _cell_checks(res)
    for s in CONFIGS:
        r = res["loaded", s].A8 / res["unloaded", s].A8
        d = _dev(r, PAPER_LOAD_RATIO[s])
        out.append(Check(f"B2 load ratio {s}", abs(d) <= B["ratio"], 2 * _hinge(abs(d), B["ratio"]),
                         f"{r:.3f} vs {PAPER_LOAD_RATIO[s]:.3f} ({100 * d:+.1f} %)"))
    r, ref = res["loaded", "rear"], table_dict(PAPER_TABLE1["model"])
    for key, v, lim in (("a_v", r.a_v, B["t1_avA8"]), ("A8", r.A8, B["t1_avA8"])):
        d = _dev(v, ref[key])
        out.append(Check(f"B3 Table 1 {key}", abs(d) <= lim, _hinge(abs(d), lim), f"{100 * d:+.1f} %"))
    for kind, k, lim in (("weighted", "w", B["t1_w"]), ("unweighted", "u", B["t1_u"])):
        ds = [_dev(getattr(r, k)[a], ref[kind][a]) for a in AXES]
        worst = max(abs(x) for x in ds)
        out.append(Check(f"B3 Table 1 {kind} cells", worst <= lim, sum(_hinge(abs(x), lim) for x in ds),
                         " ".join(f"{100 * x:+.1f}" for x in ds)))
    return out


def _mode_checks(res: dict) -> list[Check]:
    out = []
    lo, hi = B["window"]
    for (load, s), r in res.items():
        mz = bounce_mode(r.modes)
        tol, f0 = B["z_tol"][s], B["z_f"][s]
        if mz is None:
            out.append(Check(f"B4 bounce {load} {s}", False, 10.0, "no mode below 5 Hz"))
        else:
            other = max(v for g, v in mz.energy.items() if g != "z")
            h = _hinge(abs(mz.f_hz - f0), tol) + 5 * max(0.0, other - mz.energy["z"] + 0.02)
            out.append(Check(f"B4 bounce {load} {s}", mz.dominant == "z" and abs(mz.f_hz - f0) <= tol, h,
                             f"{mz.f_hz:.2f} Hz ({mz.dominant}, z {mz.energy['z']:.2f})"))
        for g, share in (("roll", B["roll_share"]), ("pitch", B["pitch_share"])):
            best = 10.0
            for m in r.modes:
                if m.f_hz > 3.0:
                    continue
                c = max(0.0, lo * 1.02 - m.f_hz, m.f_hz - hi * 0.98) / 0.1 + max(0.0, share * 1.1 - m.energy[g]) / share
                if c < best:
                    best = c
            wm = window_mode(r.modes, g, lo, hi)
            ok = wm is not None and wm.energy[g] >= share
            det = f"{wm.f_hz:.2f} Hz, {g} {wm.energy[g]:.2f}" if wm else "no mode in window"
            out.append(Check(f"B4 {g} mode {load} {s}", ok, best, det))
    return out


def checks(res: dict) -> list[Check]:
    """Calibration targets 1-4 and the tire-lift-off plausibility check."""
    out = _table2_checks(res) + _mode_checks(res)
    t = max(r.tire for r in res.values())
    out.append(Check("P tire force rms <= 0.35 static", t <= TIRE_MAX, 10 * max(0.0, t - TIRE_MAX * 0.95), f"{t:.3f}"))
    return out


def lsq(res: dict) -> float:
    """Mean squared log deviation of all Table-2 cells, A(8) and a_v (a tie-breaker)."""
    x = [math.log1p(d) for (*_, d) in cell_devs(res)]
    for (load, s), r in res.items():
        x += [math.log(r.A8 / PAPER_TABLE2[load][s]["A8"])] * 3
    return float(np.mean(np.square(x)))


#: a free parameter within this share of its (search-scale) range of a bound counts as "on a bound"
AT_BOUND_TOL = 0.01


def at_bound(u: np.ndarray, tol: float = AT_BOUND_TOL) -> list[str]:
    """Names of free parameters within ``tol`` (share of their range) of a bound."""
    return [n for n, x in zip(vehicle.NAMES, u) if min(x, 1 - x) < tol]


#: lexicographic weights of :func:`objective`: one broken calibration target (items 1-4) outweighs
#: any realistic hinge sum, and one parameter on a bound beyond the 3 of item 5 outweighs the
#: hinges and the tie-breaker, so the search moves parameters off their bounds where that breaks
#: no bound of items 1-4
W_BROKEN, W_AT_BOUND = 10.0, 2.0
#: barrier: a parameter closer than EDGE (share of its search range) to a bound pays
#: W_EDGE x (EDGE - distance) / EDGE, so that it leaves the bound where that costs (almost) nothing
EDGE, W_EDGE = 0.03, 0.05


def edge_terms(u: np.ndarray) -> tuple[int, float]:
    """(number of free parameters on a bound, barrier sum) of a unit-cube point."""
    d = np.minimum(np.asarray(u), 1 - np.asarray(u))
    return int(np.sum(d < AT_BOUND_TOL)), float(np.sum(np.maximum(0.0, EDGE - d) / EDGE))


def objective(u: np.ndarray) -> float:
    """Lexicographic (lower is better): W_BROKEN x broken bounds of items 1-4, + their hinges,
    + W_AT_BOUND x parameters on a bound beyond 3 (item 5), + the barrier, + 3 x lsq; 1e3 if infeasible."""
    try:
        pu, pl = vehicle.params_pair(vehicle.from_unit(u))
        res = evaluate(pu, pl)
    except (ValueError, np.linalg.LinAlgError):
        return 1.0e3
    cs = checks(res)
    nb, edge = edge_terms(u)
    pen = (W_BROKEN * sum(not c.ok for c in cs) + sum(c.hinge for c in cs)
           + W_AT_BOUND * max(0, nb - B["max_at_bound"]) + W_EDGE * edge)
    val = pen + 3.0 * lsq(res)
    return float(val) if math.isfinite(val) else 1.0e3


def residual_vector(u: np.ndarray) -> np.ndarray:
    """Smooth(ish) residuals for a least-squares polish: the hinges of every bound (as
    sqrt-weights of :func:`objective`'s terms) and the log deviations of :func:`lsq`."""
    n = len(_RES_LEN) and _RES_LEN[0]
    try:
        pu, pl = vehicle.params_pair(vehicle.from_unit(u))
        res = evaluate(pu, pl)
    except (ValueError, np.linalg.LinAlgError):
        return np.full(n or 1, 10.0)
    r = [c.hinge for c in checks(res)]
    d = np.minimum(np.asarray(u), 1 - np.asarray(u))
    r += list(math.sqrt(W_EDGE) * np.maximum(0.0, EDGE - d) / EDGE)
    r += [math.sqrt(3.0 / 90) * math.log1p(d) for (*_, d) in cell_devs(res)]
    for (load, s), x in res.items():
        r += [math.sqrt(9.0 / 90) * math.log(x.A8 / PAPER_TABLE2[load][s]["A8"])]
    out = np.asarray(r)
    if not _RES_LEN:
        _RES_LEN.append(out.size)
    return out


_RES_LEN: list[int] = []
