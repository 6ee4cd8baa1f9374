"""Which implementation of the per-vehicle step a core uses: the compiled kernel or numpy.

``kernel`` arguments (``RideCore``, ``TorsioRideEnv``, ``TorsioRideVectorEnv``): True requires the
compiled kernel (``_damper.c``), False forces the numpy path, None reads the environment variable
``TORSIORIDE_KERNEL`` when the env is made: ``0`` numpy, ``1`` kernel (required), unset / empty /
``auto`` the kernel when it is built.  Both run the same scheme and agree to rounding
(docs/environment.md, "Exactness")."""

from __future__ import annotations

import numpy as np

import os

#: environment variable read when ``kernel=None``
KERNEL_ENV = "TORSIORIDE_KERNEL"


def resolve_kernel(kernel: bool | None, built: bool) -> bool:
    """True for the compiled kernel, False for the numpy path (``built``: the kernel is built)."""
    if kernel is None:
        v = os.environ.get(KERNEL_ENV, "").strip().lower()
        if v not in ("", "auto", "0", "1"):
            raise ValueError(f"{KERNEL_ENV} must be 0 (numpy path), 1 (compiled kernel) or auto, got {v!r}")
        if v in ("", "auto"):
            return built
        kernel = v == "1"
    if kernel and not built:
        raise RuntimeError("the compiled damper kernel is not built (pip install -e . with a C compiler; "
                           f"{KERNEL_ENV}=0 or kernel=False selects the numpy path)")
    return bool(kernel)


def pack_consts(layout: str, sizes: dict, **values) -> np.ndarray:
    """The constant vector of a kernel function from named values: ``layout`` is the kernel's
    ``"name:length ..."`` (``_damper.ACT_LAYOUT`` / ``POST_LAYOUT``; a length is a key of ``sizes``
    or a number).  Every name must be given once, with its length (ValueError otherwise)."""
    parts, names = [], []
    for item in layout.split():
        name, n = item.split(":")
        n = sizes[n] if n in sizes else int(n)
        if name not in values:
            raise ValueError(f"kernel constant {name!r} missing")
        v = np.atleast_1d(np.asarray(values[name], dtype=np.float64))
        if v.shape != (n,):
            raise ValueError(f"kernel constant {name!r}: expected {n} values, got shape {v.shape}")
        parts.append(v)
        names.append(name)
    extra = set(values) - set(names)
    if extra:
        raise ValueError(f"not kernel constants of this layout: {sorted(extra)}")
    return np.concatenate(parts)
