"""Best constant torsional damping: the constant Ct per axle that minimises A(8).

The search is done on the frequency-domain analysis of the physics issue
(:func:`torsioride_env.spectral.ride_metrics` on :func:`torsioride_env.model.assemble` of
``VehicleParams.replace(Ct_f=.., Ct_r=..)``), i.e. the linear model with tires always in
contact, the identified forestry terrain and the requested forward speed.  It is cheap
(about 20 ms per evaluation), so it runs on demand and is cached.

Search (documented in docs/agents.md):

* the variable is ``u = log(Ct / Ct_nominal)``, bounded to the environment's damping range
  ``[Ct_min, Ct_max]`` of that axle;
* one suspended axle: a 17-point grid in ``u`` over the whole range, then a bounded
  Brent/golden-section minimisation (:func:`scipy.optimize.minimize_scalar`,
  ``method="bounded"``) on the bracket of the best grid point;
* both axles suspended: a 9 x 9 grid in ``(u_f, u_r)``, then a bounded Powell minimisation
  (:func:`scipy.optimize.minimize`) from the best grid point.

The result is expressed as the constant action of each link (affine map of the
environment), so ``best_constant`` is an ordinary obs -> action controller.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import optimize

from torsioride_env.control.base import ConstantController
from torsioride_env.control.face import ct_bounds, env_config
from torsioride_env.envs.config import DEFAULT_CT_RANGE
from torsioride_env.model import assemble
from torsioride_env.params import load_params
from torsioride_env.spectral import ride_metrics, terrain_spec
from torsioride_env.terrain import TerrainSpec

AXLE_LETTERS = {"front": ("f",), "rear": ("r",), "both": ("f", "r")}


@dataclass(frozen=True)
class BestConstant:
    axle: str
    load: str
    speed_kmh: float
    ct: dict  # {"f": Ct_f, "r": Ct_r} (N m s/rad), only the suspended axles
    ratio: dict  # Ct / Ct_nominal per axle
    A8: float  # frequency-domain A(8) at the optimum (m/s^2)
    A8_nominal: float  # frequency-domain A(8) with the nominal Ct
    n_evals: int

    def as_dict(self) -> dict:
        return {"axle": self.axle, "load": self.load, "speed_kmh": self.speed_kmh, "ct": dict(self.ct),
                "ratio": dict(self.ratio), "A8_freq": self.A8, "A8_freq_nominal": self.A8_nominal,
                "n_evals": self.n_evals}


def _spec(p, roughness):

    if isinstance(roughness, TerrainSpec):
        return roughness
    spec = terrain_spec(p)
    if roughness is None or roughness == 1.0:
        return spec
    # roughness as a multiplier of the identified terrain's alpha (same convention as the env)
    import dataclasses
    return dataclasses.replace(spec, alpha=spec.alpha * float(roughness))


@lru_cache(maxsize=64)
def best_constant_ct(axle: str, load: str = "unloaded", speed_kmh: float = 5.0,
                     ct_range: tuple[float, float] = DEFAULT_CT_RANGE, roughness: float | None = None) -> BestConstant:
    """Constant Ct per suspended axle minimising the frequency-domain A(8).

    ``ct_range``: (min, max) as multiples of each axle's nominal Ct (the environment's
    default damping range is 0.1 to 10 times nominal)."""
    if axle not in AXLE_LETTERS:
        raise ValueError(f"axle must be one of {tuple(AXLE_LETTERS)}, got {axle!r}")
    p = load_params(load)
    v = float(speed_kmh) / 3.6
    letters = AXLE_LETTERS[axle]
    nominal = {j: getattr(p, f"Ct_{j}") for j in ("f", "r")}
    lo, hi = np.log(ct_range[0]), np.log(ct_range[1])
    spec = _spec(p, roughness)
    count = [0]

    def a8(u) -> float:
        u = np.atleast_1d(u)
        ch = {f"Ct_{j}": nominal[j] * float(np.exp(np.clip(uj, lo, hi))) for j, uj in zip(letters, u)}
        count[0] += 1
        return ride_metrics(assemble(p.replace(**ch), axle), v, spec=spec).A8

    if len(letters) == 1:
        grid = np.linspace(lo, hi, 17)
        vals = [a8(u) for u in grid]
        k = int(np.argmin(vals))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        res = optimize.minimize_scalar(a8, bounds=(a, b), method="bounded", options={"xatol": 1e-3})
        cands = [(float(res.fun), np.array([res.x])), (vals[k], np.array([grid[k]]))]
    else:
        g = np.linspace(lo, hi, 9)
        best = min(((a8([uf, ur]), (uf, ur)) for uf in g for ur in g), key=lambda t: t[0])
        res = optimize.minimize(a8, x0=np.array(best[1]), method="Powell", bounds=[(lo, hi), (lo, hi)],
                                options={"xtol": 1e-2, "ftol": 1e-6})
        cands = [(float(res.fun), np.asarray(res.x)), (best[0], np.array(best[1]))]
    fbest, ubest = min(cands, key=lambda t: t[0])
    ct = {j: nominal[j] * float(np.exp(uj)) for j, uj in zip(letters, ubest)}
    return BestConstant(axle=axle, load=load, speed_kmh=float(speed_kmh), ct=ct,
                        ratio={j: ct[j] / nominal[j] for j in letters}, A8=float(fbest),
                        A8_nominal=float(ride_metrics(assemble(p, axle), v, spec=spec).A8),
                        n_evals=count[0])

# ---------------------------------------------------------------- the controller
def best_constant(env) -> ConstantController:
    """The constant Ct per axle minimising the frequency-domain A(8) (torsioride_env.control.best_constant)."""
    u = env_config(env)
    cfg = u.config
    lo, hi = ct_bounds(env)
    nom = u.ct_nominal
    rng = (float(np.min(lo / nom)), float(np.max(hi / nom)))
    rough = cfg.roughness if isinstance(cfg.roughness, TerrainSpec) else float(cfg.roughness)
    res = best_constant_ct(cfg.axle, cfg.load, float(cfg.speed_kmh), (round(rng[0], 12), round(rng[1], 12)), rough)
    ct = np.array([res.ct["f" if i < 2 else "r"] for i in u.links])
    a = u.ct_to_action(ct)
    return ConstantController(a, "best_constant", {"ct": ct.tolist(), "search": res.as_dict()})
