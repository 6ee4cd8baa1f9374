"""Output files written whole or not at all, and checked before the work that fills them.

:func:`atomic_write` writes a temporary file in the target's folder, flushes it to disk
(``fsync``), renames it over the target (``os.replace``) and flushes the folder, so that a full
disk, a kill or a power cut leaves the old file or the new one, never part of one; an
``OSError`` becomes one :class:`OutputError` line naming the path.  :func:`check_writable` tells,
before an evaluation or a search runs, whether a path can be written (its folder exists and is
writable, the path is not a folder).  :func:`write_all` writes several outputs and reports
every failure, so one failing output does not stop the others.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path


class OutputError(OSError):
    """An output file that cannot be written (one line naming the path)."""


def _file_mode() -> int:
    """0o666 minus the process umask: what ``open(path, "w")`` would give (mkstemp gives 0o600)."""
    old = os.umask(0o022)
    os.umask(old)
    return 0o666 & ~old


_MODE = _file_mode()


def _reason(e: OSError) -> str:
    return "the disk is full" if e.errno == errno.ENOSPC else (e.strerror or str(e))


def fsync_dir(folder) -> None:
    """Flush a folder's entries (a rename in it) to disk, where the system allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename, folder fsync)."""
    path = Path(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), _MODE)
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = None
        fsync_dir(path.parent)
    except OSError as e:
        raise OutputError(f"cannot write {path}: {_reason(e)}") from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def check_writable(path, what: str = "output") -> str | None:
    """The one-line reason why ``path`` cannot be written, or None.  The folder is probed with a
    temporary file (removed at once), so a read-only file system is seen as well as permissions."""
    p = Path(path)
    parent = p.resolve().parent
    if p.is_dir():
        return f"cannot write {what} {str(path)!r}: it is a folder"
    if not parent.is_dir():
        return f"cannot write {what} {str(path)!r}: folder {str(parent)!r} does not exist"
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".probe", dir=parent)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        return f"cannot write {what} {str(path)!r}: {_reason(e)}"
    return None


def write_all(jobs, log=print) -> list[str]:
    """Run every ``(name, writer)`` of ``jobs`` (``writer()`` writes one output); returns the one-line
    errors of those that failed (each also logged), after trying all of them."""
    errors = []
    for name, writer in jobs:
        try:
            writer()
        except (OSError, ValueError) as e:
            msg = str(e) if isinstance(e, OutputError) else f"cannot write {name}: {_reason(e) if isinstance(e, OSError) else e}"
            errors.append(msg.splitlines()[0] if msg else name)
            log(errors[-1])
    return errors
