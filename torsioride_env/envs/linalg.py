"""Batched linear algebra of the damper step, and the self-tested use of two library internals.

* :func:`inv`: the gufunc behind ``numpy.linalg.inv`` without its per-call checks (a stacked
  inverse of small matrices costs about half), used only if it returns exactly what
  ``numpy.linalg.inv`` returns on a test stack at import; otherwise ``numpy.linalg.inv``.
* :func:`dgemm_capsule`: SciPy's BLAS ``dgemm`` (``scipy.linalg.cython_blas.__pyx_capi__``) for the
  compiled kernel's in-place accumulation ``Y += T C`` (``_damper.gemm_acc``), used only if an
  accumulation on a strided block at import equals numpy's product; otherwise None (the caller
  then uses numpy products).
* :class:`BatchLU` and :func:`solve`: the implicit damper solve ``s = (I - G diag(dC))^-1 r`` of a
  batch (see ``RideCore._implicit_inverse``).
"""

from __future__ import annotations

import numpy as np


def _checked_inv():
    try:
        from numpy.linalg import _umath_linalg as ul

        def fast(a):
            return ul.inv(a, signature="d->d")

        t = np.random.default_rng(0).standard_normal((3, 8, 8)) + 4.0 * np.eye(8)
        if np.array_equal(fast(t), np.linalg.inv(t)):
            return fast
    except Exception:  # noqa: BLE001 - any failure of a private API: the public one
        pass
    return np.linalg.inv


#: stacked matrix inverse (see the module docstring)
inv = _checked_inv()


def dgemm_capsule(kernel):
    """SciPy's dgemm capsule if ``kernel._damper.gemm_acc`` accumulates correctly with it, else None."""
    if kernel is None:
        return None
    try:
        from scipy.linalg.cython_blas import __pyx_capi__ as capi

        cap = capi["dgemm"]
        rng = np.random.default_rng(1)
        T, C, Y = rng.standard_normal((5, 7)), rng.standard_normal((7, 3)), rng.standard_normal((5, 9))
        ref = Y.copy()
        ref[:, 2:5] += T @ C
        kernel.gemm_acc(cap, T, C, Y[:, 2:5])
        if np.allclose(Y, ref, rtol=1e-12, atol=1e-12):
            return cap
    except Exception:  # noqa: BLE001 - any failure of a private API: numpy products
        pass
    return None


class BatchLU:
    """LU factors (unit lower L below the diagonal, U on and above it) of I - G diag(dC) for a
    large batch, batch last (nb, nb, R), from RideCore._implicit_inverse."""

    __slots__ = ("A", "ipiv", "G_neg", "dC")

    def __init__(self, A, ipiv, G_neg, dC):
        self.A, self.ipiv, self.G_neg, self.dC = A, ipiv, G_neg, dC

    def solve(self, r: np.ndarray) -> np.ndarray:
        A, ipiv = self.A, self.ipiv
        nb = A.shape[0]
        x = np.ascontiguousarray(r.T)  # (nb, R)
        for k in range(nb - 1):  # forward: L y = r
            x[k + 1:] -= A[k + 1:, k] * x[k]
        for k in range(nb - 1, -1, -1):  # backward: U s = y
            x[k] *= ipiv[k]
            if k:
                x[:k] -= A[:k, k] * x[k]
        return x.T

    def inverse_rows(self, rows) -> np.ndarray:
        """(len(rows), nb, nb) inverses for a few rows (LAPACK), e.g. those redone step by step."""
        dC = self.dC[rows]
        return inv(np.eye(self.A.shape[0]) + self.G_neg[None] * dC[:, None, :])


def solve(Winv, r: np.ndarray) -> np.ndarray:
    """s = Winv r for every row of r (R, nb): Winv from RideCore._implicit_inverse, an array
    (R, nb, nb) or (1, nb, nb) (numpy's stacked matmul, one BLAS call per matrix: small batches
    only, so that a multi-threaded BLAS is not dispatched a thousand 8 x 8 products) or a BatchLU."""
    if isinstance(Winv, BatchLU):
        return Winv.solve(r)
    return np.matmul(Winv, r[:, :, None])[:, :, 0]
