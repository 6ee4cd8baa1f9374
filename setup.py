"""Build script for the optional compiled damper kernel (everything else is in pyproject.toml).

``torsioride_env.envs._damper`` is a small C extension (no dependency beyond the Python headers)
that speeds up the batched environment; ``optional=True``: without a C compiler the install
still succeeds and the environment uses its numpy implementation of the same arithmetic
(``torsioride_env.envs.core.HAVE_KERNEL`` tells which one runs)."""

from setuptools import Extension, setup

setup(ext_modules=[Extension("torsioride_env.envs._damper", ["torsioride_env/envs/_damper.c"], optional=True)])
