"""Build script for the optional compiled damper kernel (everything else is in pyproject.toml).

``torsioride_env.envs._damper`` is a small C extension (no dependency beyond the Python headers)
that speeds up the batched environment; ``optional=True``: without a C compiler the install
still succeeds and the environment uses its numpy implementation of the same arithmetic
(``torsioride_env.envs.core.HAVE_KERNEL`` tells which one runs)."""

import sys

from setuptools import Extension, setup

# no fused multiply-add contraction: the kernels repeat the Python-float arithmetic of a single
# environment operation by operation (bit-identical results; FMA is baseline on e.g. aarch64);
# no errno from sqrt (the correctly rounded instruction inline instead of a libm call: same values)
_flags = [] if sys.platform == "win32" else ["-ffp-contract=off", "-fno-math-errno"]

setup(ext_modules=[Extension("torsioride_env.envs._damper", ["torsioride_env/envs/_damper.c"],
                             extra_compile_args=_flags, optional=True),
                   # forward and adjoint of the ride model over a horizon (torsioride_env.control.horizon)
                   Extension("torsioride_env.control._horizon", ["torsioride_env/control/_horizon.c"],
                             extra_compile_args=_flags + ["-O3"], optional=True)])
