"""Where a result came from: the package version and the git revision of the code that made it.

Recorded in every run's ``config.json`` (``versions``) and as a user attribute of every Optuna
trial (:mod:`agents.learning.tuning`).  No units.
"""

from __future__ import annotations

import subprocess
from functools import lru_cache
from pathlib import Path

_REPO = Path(__file__).resolve().parents[2]


@lru_cache(maxsize=1)
def package_version() -> str | None:
    """The installed ``torsioride`` distribution's version (None if not installed)."""
    from importlib import metadata

    try:
        return metadata.version("torsioride")
    except metadata.PackageNotFoundError:
        return None


def _git(*args: str) -> str | None:
    try:
        r = subprocess.run(["git", "-C", str(_REPO), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


@lru_cache(maxsize=1)
def git_revision() -> str | None:
    """``git rev-parse HEAD`` of the checkout this code runs from, ``+dirty`` appended when tracked
    files differ from it; None outside a git checkout (an installed wheel) or without git."""
    rev = _git("rev-parse", "HEAD")
    if not rev:
        return None
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return rev + ("+dirty" if dirty else "")
