"""Single-threaded BLAS inside the environment's own calls, the user's setting everywhere else.

The batched step is a few small BLAS products per control step (at N = 1024 about 1024 x 130 by
130 x 200, through numpy's OpenBLAS for ``@`` and SciPy's for the kernel's ``gemm_acc``: two
libraries, two thread pools).  With the default thread count of a plain Python process these
products go multi-threaded and the two pools' threads contend with the Python thread and with
each other: on a 2-core machine N = 256 stepped about 17 x slower than with OMP_NUM_THREADS=1.  :func:`blas_limited` runs a method with every loaded BLAS library limited to one
thread and restores each library's own count when it returns, so the process outside the
environment (e.g. torch, numpy in the user's code) keeps its threads.

Mechanism (chosen by measurement, docs/environment.md "Speed"): ``threadpoolctl`` finds the BLAS
libraries once; for OpenBLAS with its pthreads layer (numpy's and SciPy's wheels) the C functions
``openblas_get_num_threads`` / ``openblas_set_num_threads`` are called directly (about 0.5 us each;
a ``threadpoolctl.threadpool_limits`` context per step cost about 2 ms, a
``ThreadpoolController.limit`` about 80 us), other libraries (MKL, BLIS, OpenMP builds) go through
threadpoolctl's controller methods.  A library already at one thread is not touched.  The thread
count of a BLAS library is process-wide, so the limiter is too: a lock and a depth count make
nested and concurrent (several Python threads) uses restore the counts exactly once, when the
last one leaves.
"""

from __future__ import annotations

import functools
import threading

#: BLAS threads inside the environment's calls
BLAS_THREADS = 1


class _BlasLimiter:
    """Process-wide: see the module docstring (the one piece of global state, mirroring BLAS's own)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._depth = 0
        self._libs = None  # [(get_num_threads, set_num_threads)] per BLAS library
        self._saved = []  # [(set_num_threads, count before)] of the libraries changed

    @staticmethod
    def _find():
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # pragma: no cover - a dependency; without it nothing is limited
            return []
        libs = []
        for lc in ThreadpoolController().select(user_api="blas").lib_controllers:
            get = set_ = None
            sym = getattr(lc, "_get_symbol", None)  # (threadpoolctl >= 3.2: the library's own functions)
            if sym is not None and lc.internal_api == "openblas" and getattr(lc, "threading_layer", "") == "pthreads":
                get, set_ = sym("openblas_get_num_threads"), sym("openblas_set_num_threads")
            if get is None or set_ is None:
                get, set_ = lc.get_num_threads, lc.set_num_threads
            libs.append((get, set_))
        return libs

    def enter(self):
        with self._lock:
            if self._depth == 0:
                if self._libs is None:
                    self._libs = self._find()
                saved = []
                for get, set_ in self._libs:
                    n = get()
                    if n is not None and n > BLAS_THREADS:
                        set_(BLAS_THREADS)
                        saved.append((set_, n))
                self._saved = saved
            self._depth += 1

    def exit(self):
        with self._lock:
            self._depth -= 1
            if self._depth == 0:
                for set_, n in self._saved:
                    set_(n)
                self._saved = []

    def current(self) -> list:
        """Thread counts of the BLAS libraries now (tests)."""
        with self._lock:
            if self._libs is None:
                self._libs = self._find()
            return [get() for get, _ in self._libs]


LIMITER = _BlasLimiter()


def blas_limited(method):
    """Decorator: run ``method`` with single-threaded BLAS (see the module docstring)."""

    @functools.wraps(method)
    def run(*args, **kwargs):
        LIMITER.enter()
        try:
            return method(*args, **kwargs)
        finally:
            LIMITER.exit()

    return run
