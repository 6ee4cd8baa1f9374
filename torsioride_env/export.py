"""Export of the linear ride model for MATLAB/Simulink, ``python-control`` or any other tool.

    python -m torsioride_env.export --axle both --load unloaded --mat model.mat
    python -m torsioride_env.export --axle front --npz model.npz

Units: SI (m, kg, s, N); angles in rad; sign conventions of :mod:`torsioride_env.model`
(x forward, y left, z up; roll positive left side up, pitch positive nose down).

What is written (one file, every array named as below; ``.mat`` through
:func:`scipy.io.savemat`, ``.npz`` through :func:`numpy.savez`):

* the second-order model in its reduced coordinates q (``coords``: names of the full
  coordinates, ``T``: full = T @ q):  ``M qdd + C qd + K q = Bk z0 + Bc z0d + Gt tau + Gl f``
  with ``M, C, K, Bk, Bc, Gt, Gl`` (nominal passive damping in ``C``), the bar-rotation map
  ``Jt`` (8 bars) and the seat map ``seat_map`` (seat accelerations = seat_map @ qdd);
* the first-order state space  ``xdot = A x + B u,  y = Cy x + D u``  with x = [q; qd],
  u = [z0 (4), z0d (4), tau (8), f_lift (4)] (``input_names``) and y the five cab-floor
  accelerations beneath the seat (``output_names``: x, y, z in m/s^2, roll, pitch in rad/s^2).
  ``A, B, Cy, D`` are those of :class:`torsioride_env.simulate.ContinuousRide` without the ISO
  filters, i.e. the same matrices the simulator and the environment discretise.  (``Cy`` is
  named so because ``C`` is the damping matrix; in MATLAB: ``sys = ss(A, B, Cy, D)``.)

The tire elevations and their rates enter separately; the transfer function from the elevations
alone is ``H(s) = (Cy (sI - A)^-1 B_z + D_z)`` with ``B_z = B[:, 0:4] + s B[:, 4:8]`` (and the
same for D), which :func:`frequency_response` evaluates and which equals
:func:`torsioride_env.spectral.seat_frf` (test).
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

from .files import atomic_write, check_writable, write_all
from .model import COORDS, SEAT_OUTPUTS, WHEELS, RideModel, assemble
from .params import LOADS, load_params
from .simulate import ContinuousRide

AXLES = ("front", "rear", "both")
INPUT_NAMES = ([f"z0_{w}" for w in WHEELS] + [f"z0dot_{w}" for w in WHEELS]
               + [f"tau_bar{i}" for i in range(8)] + [f"f_lift_{w}" for w in WHEELS])


def linear_model(model: RideModel) -> dict[str, np.ndarray]:
    """Every exported array of one assembled model (see the module docstring)."""
    cr = ContinuousRide.build(model, filters=False)
    return {
        "M": model.M, "C": model.C, "K": model.K, "Bk": model.Bk, "Bc": model.Bc,
        "Gt": model.Gt, "Gl": model.Gl, "Jt": model.Jt, "T": model.T, "seat_map": model.seat_map,
        "A": cr.A, "B": cr.B, "Cy": cr.Ca, "D": cr.Da,
        "coords": np.array(COORDS, dtype=object), "input_names": np.array(INPUT_NAMES, dtype=object),
        "output_names": np.array(SEAT_OUTPUTS, dtype=object),
    }


def frequency_response(arrays: dict[str, np.ndarray], f_hz) -> np.ndarray:
    """(F, 5, 4) complex seat accelerations per unit tire elevation, from the state space alone."""
    A, B, Cy, D = arrays["A"], arrays["B"], arrays["Cy"], arrays["D"]
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    Bz = B[None, :, 0:4] + s[:, None, None] * B[None, :, 4:8]
    Dz = D[None, :, 0:4] + s[:, None, None] * D[None, :, 4:8]
    X = np.linalg.solve(s[:, None, None] * np.eye(A.shape[0])[None] - A[None], Bz)
    return np.einsum("oi,fij->foj", Cy, X) + Dz


def write(arrays: dict[str, np.ndarray], path: str | Path, meta: dict[str, str]) -> Path:
    """Write ``arrays`` (and the strings of ``meta``) to ``path`` (.mat or .npz by its suffix),
    atomically (:func:`torsioride_env.files.atomic_write`: the file is complete or absent)."""
    path = Path(path)
    out = dict(arrays, **{k: np.array(v, dtype=object) for k, v in meta.items()})
    buf = io.BytesIO()
    if path.suffix == ".mat":
        from scipy.io import savemat

        savemat(buf, out, do_compression=True, oned_as="column")
    elif path.suffix == ".npz":
        np.savez(buf, **{k: (v.astype(str) if v.dtype == object else v) for k, v in out.items()})
    else:
        raise ValueError(f"unknown file type {path.suffix!r} for {path} (use .mat or .npz)")
    atomic_write(path, buf.getvalue())
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m torsioride_env.export", description=__doc__.split("\n\n")[0])
    ap.add_argument("--axle", default="both", choices=AXLES, help="suspended axle(s) (default both)")
    ap.add_argument("--load", default="unloaded", choices=LOADS, help="load case (default unloaded)")
    ap.add_argument("--mat", help="write a MATLAB .mat file")
    ap.add_argument("--npz", help="write a numpy .npz file")
    args = ap.parse_args(argv)
    if not (args.mat or args.npz):
        ap.error("give --mat FILE.mat and/or --npz FILE.npz")
    for p, suffix in ((args.mat, ".mat"), (args.npz, ".npz")):
        if p and Path(p).suffix != suffix:
            ap.error(f"the file given for --{suffix[1:]} must end in {suffix}, got {p!r}")
    for p in (args.mat, args.npz):
        err = p and check_writable(p, f"--{Path(p).suffix[1:]}")
        if err:
            ap.error(err)
    arrays = linear_model(assemble(load_params(args.load), args.axle))
    meta = {"axle": args.axle, "load": args.load, "units": "SI; angles rad; see torsioride_env.export"}
    n = arrays["A"].shape[0]

    def one(p):
        write(arrays, p, meta)
        print(f"wrote {p}: {n} states, {len(INPUT_NAMES)} inputs, {len(SEAT_OUTPUTS)} outputs "
              f"({args.axle} axle(s) suspended, {args.load})")

    errors = write_all([(p, lambda p=p: one(p)) for p in (args.mat, args.npz) if p],
                       log=lambda m: print(f"error: {m}", file=sys.stderr))
    return 2 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
