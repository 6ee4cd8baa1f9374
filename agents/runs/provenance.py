"""Where a result came from: the package version, the git revision of the code that made it, the
command, the date and the hardware.

Recorded in every run's ``config.json`` (``versions``), as a user attribute of every Optuna trial
(:mod:`agents.learning.tuning`) and as the ``meta`` block of the evaluation JSON files
(:func:`result_meta`).  No units, except ``wall_s`` (s).
"""

from __future__ import annotations

import os
import platform
import shlex
import subprocess
from datetime import datetime, timezone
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
    files differ from it (the result files of ``results/`` excepted: outputs, not code); None outside
    a git checkout (an installed wheel) or without git."""
    rev = _git("rev-parse", "HEAD")
    if not rev:
        return None
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results")
    return rev + ("+dirty" if dirty else "")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`), "unknown
    CPU" when neither names it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware")) and ":" in line:
                name = line.split(":", 1)[1].strip()
                if name:
                    return " ".join(name.split())
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def hardware_line() -> str:
    """One line naming the machine: cores and CPU model, e.g. "2-core AMD EPYC"."""
    return f"{os.cpu_count() or 1}-core {cpu_model()}"


def command_line(prog: str, argv) -> str:
    """The command as a user types it: ``python evaluate.py ...`` for a script, ``prog ...`` else."""
    head = ["python", prog] if prog.endswith(".py") else [prog]
    return shlex.join(head + [str(a) for a in argv])


def result_meta(command: str | None, wall_s: float | None = None) -> dict:
    """The ``meta`` block of a result file: ``command``, ``commit`` (:func:`git_revision`),
    ``version``, ``date`` (UTC, ISO 8601), ``hardware`` (:func:`hardware_line`), ``python`` and
    ``wall_s`` (s, when given)."""
    meta = {"command": command, "commit": git_revision(), "version": package_version(),
            "date": datetime.now(timezone.utc).replace(microsecond=0).isoformat(),
            "hardware": hardware_line(), "python": platform.python_version()}
    if wall_s is not None:
        meta["wall_s"] = round(float(wall_s), 1)
    return meta
