"""Safe files of a run folder: nothing read from a policy or run folder can execute code.

* **Reading**: every file is checked to be a regular file of bounded size *before* it is opened
  (:func:`check_regular`: ``/dev/zero`` or a named pipe is refused, not read), JSON is parsed
  with :mod:`json`, arrays with ``numpy.load(allow_pickle=False)``, model archives with SB3's
  ``load_from_zip_file(..., load_data=False)`` (``torch.load(weights_only=True)`` for the
  ``.pth`` entries; the archive's pickled ``data`` entry is never read) after the archive's
  total uncompressed size is checked (:data:`MAX_ARCHIVE_BYTES`).
* **Writing**: :func:`atomic_write` writes a temporary file in the same folder, flushes it to
  disk and renames it over the target (``os.replace``), so an interrupted save leaves either
  the old file or the new one, never half of one; an ``OSError`` (full disk, read-only folder)
  becomes one :class:`RunFileError` line.
* **Normalisation statistics** (VecNormalize) as JSON (:func:`save_vecnormalize` /
  :func:`vecnormalize_state`), **replay buffers** as ``.npz`` (:func:`save_replay_buffer`) with
  their size and SHA-256 in ``progress.json`` so a truncated copy is detected on resume.
* **Manifest**: a ``SHA256SUMS`` file (``sha256sum`` format, paths relative to its folder) that
  :func:`verify_manifest` checks; ``agents/pretrained/SHA256SUMS`` covers the shipped agents.
* **Lock**: :class:`RunLock`, an exclusive lock (filelock) on ``DIR/train.lock`` (released by the
  kernel if the process dies), so two trainings cannot write one folder.

Units: sizes in bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import stat
import zipfile
from pathlib import Path

import numpy as np
from filelock import FileLock, Timeout

from torsioride_env.files import atomic_write as _atomic_write

MAX_JSON_BYTES = 16 * 2**20  #: config.json, progress.json, vecnormalize.json
MAX_ARCHIVE_BYTES = 512 * 2**20  #: a model .zip (compressed and total uncompressed size)
MAX_ARCHIVE_ENTRIES = 64
MAX_BUFFER_BYTES = 8 * 2**30  #: replay_buffer.npz
MANIFEST = "SHA256SUMS"
VECNORM_FORMAT = "torsioride-vecnormalize-1"
BUFFER_FORMAT = "torsioride-replay-buffer-1"
PICKLE_SUFFIXES = (".pkl", ".pickle")


class RunFileError(Exception):
    """A user-facing error about a run/policy file: printed as one line."""


class Interrupted(Exception):
    """A second SIGINT/SIGTERM during training: abort without saving."""


# ----------------------------------------------------------------------------- reading
def check_regular(path, max_bytes: int, what: str = "file") -> int:
    """Size in bytes of ``path`` if it is a regular file of at most ``max_bytes``; else RunFileError.

    Uses ``os.stat`` only (nothing is opened), so a device or a FIFO is refused without blocking."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise RunFileError(f"{what} not found: {path}") from None
    except OSError as e:
        raise RunFileError(f"cannot read {what} {path}: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise RunFileError(f"{what} {path} is not a regular file (a device, pipe or folder); refused")
    if st.st_size > max_bytes:
        raise RunFileError(f"{what} {path} is {st.st_size} bytes, more than the {max_bytes} allowed; refused")
    return st.st_size


def read_bytes(path, max_bytes: int, what: str = "file") -> bytes:
    check_regular(path, max_bytes, what)
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as e:
        raise RunFileError(f"cannot read {what} {path}: {e.strerror or e}") from None
    if len(data) > max_bytes:  # grew after the check
        raise RunFileError(f"{what} {path} is larger than the {max_bytes} bytes allowed; refused")
    return data


def read_json(path, what: str = "file", max_bytes: int = MAX_JSON_BYTES):
    data = read_bytes(path, max_bytes, what)
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise RunFileError(f"corrupt {what} {path}: {str(e).splitlines()[0]}") from None


def check_archive(path, max_bytes: int = MAX_ARCHIVE_BYTES) -> None:
    """A model archive: regular, a zip, with at most MAX_ARCHIVE_ENTRIES entries whose total
    uncompressed size is at most ``max_bytes`` (no zip bomb)."""
    check_regular(path, max_bytes, "policy file")
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError):
        raise RunFileError(f"corrupt policy file (not an SB3 zip archive): {path}") from None
    if len(infos) > MAX_ARCHIVE_ENTRIES or sum(i.file_size for i in infos) > max_bytes:
        raise RunFileError(f"policy file {path}: archive too large once uncompressed "
                           f"(> {max_bytes} bytes or > {MAX_ARCHIVE_ENTRIES} entries); refused")
    names = {i.filename for i in infos}
    if "policy.pth" not in names:
        raise RunFileError(f"policy file {path} holds no policy.pth (not an SB3 model archive)")


def load_weights(path) -> tuple[dict, dict | None]:
    """(state dicts by name, pytorch variables) of an SB3 archive, weights only (no pickle)."""
    from stable_baselines3.common.save_util import load_from_zip_file

    check_archive(path)
    try:
        _, params, pt_vars = load_from_zip_file(str(path), load_data=False, device="cpu")
    except Exception as e:  # noqa: BLE001 - torch raises UnpicklingError/RuntimeError for bad entries
        raise RunFileError(f"cannot load the weights of {path}: {type(e).__name__}: "
                           f"{(str(e).splitlines() or [''])[0][:200]}") from None
    return params, pt_vars


def refuse_pickle(path, trust_pickle: bool, reason: str = "is a pickle file") -> None:
    """RunFileError (one line, how to convert) unless the user trusts pickled content."""
    if not trust_pickle:
        raise RunFileError(f"{path} {reason}, which can run arbitrary code when loaded; refused "
                           f"(convert the folder with 'python -m agents.learning.convert DIR --trust-pickle', "
                           f"or pass --trust-pickle if you trust its origin)")


def sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(2**20), b""):
            h.update(block)
    return h.hexdigest()


# ----------------------------------------------------------------------------- writing
def atomic_write(path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` atomically (:func:`torsioride_env.files.atomic_write`: temporary
    file in the same folder, fsync, ``os.replace``, the folder fsynced); RunFileError on failure."""
    try:
        _atomic_write(path, data)
    except OSError as e:
        raise RunFileError(str(e).replace("cannot write", "cannot save", 1)) from None


def atomic_write_json(path, obj) -> None:
    atomic_write(path, json.dumps(obj, indent=2, default=str) + "\n")


def save_model(model, path) -> None:
    """``model.save`` into memory, then :func:`atomic_write`."""
    buf = io.BytesIO()
    model.save(buf)
    atomic_write(path, buf.getvalue())


# ----------------------------------------------------------------------------- spaces as JSON
def spaces_record(model) -> dict:
    """The observation and action spaces the policy sees (after frame stacking), for config.json."""
    def box(sp):
        return {"shape": list(sp.shape), "dtype": str(sp.dtype),
                "low": np.asarray(sp.low, np.float64).ravel().tolist(),
                "high": np.asarray(sp.high, np.float64).ravel().tolist()}

    return {"observation_space": box(model.observation_space), "action_space": box(model.action_space)}


def spaces_from_record(rec: dict):
    from gymnasium import spaces

    try:
        out = []
        for k in ("observation_space", "action_space"):
            r = rec[k]
            shape = tuple(int(n) for n in r["shape"])
            dtype = np.dtype(r["dtype"])
            low = np.asarray(r["low"], np.float64).astype(dtype).reshape(shape)
            high = np.asarray(r["high"], np.float64).astype(dtype).reshape(shape)
            out.append(spaces.Box(low, high, shape, dtype=dtype))
    except (KeyError, TypeError, ValueError) as e:
        raise RunFileError(f"corrupt 'spaces' entry in the run's config.json: {e}") from None
    return tuple(out)


# ----------------------------------------------------------------------------- VecNormalize as JSON
def _rms_state(rms) -> dict:
    return {"mean": np.asarray(rms.mean, np.float64).tolist(), "var": np.asarray(rms.var, np.float64).tolist(),
            "count": float(rms.count)}


def vecnormalize_state(vn) -> dict:
    """The statistics and settings of a VecNormalize (or of an unpickled one) as plain JSON data."""
    if isinstance(vn.obs_rms, dict):
        raise RunFileError("dict observation spaces are not supported by the normalisation file format")
    return {"format": VECNORM_FORMAT, "norm_obs": bool(vn.norm_obs), "norm_reward": bool(vn.norm_reward),
            "clip_obs": float(vn.clip_obs), "clip_reward": float(vn.clip_reward), "gamma": float(vn.gamma),
            "epsilon": float(vn.epsilon), "obs_rms": _rms_state(vn.obs_rms), "ret_rms": _rms_state(vn.ret_rms)}


def save_vecnormalize(vn, path) -> None:
    atomic_write_json(path, vecnormalize_state(vn))


def read_vecnormalize(path) -> dict:
    """The checked contents of a normalisation JSON file (arrays as float64 numpy arrays)."""
    d = read_json(path, "normalisation file")
    try:
        if d.get("format") != VECNORM_FORMAT:
            raise ValueError(f"format {d.get('format')!r}, expected {VECNORM_FORMAT!r}")
        out = {k: bool(d[k]) for k in ("norm_obs", "norm_reward")}
        out.update({k: float(d[k]) for k in ("clip_obs", "clip_reward", "gamma", "epsilon")})
        for k in ("obs_rms", "ret_rms"):
            r = d[k]
            mean, var = np.asarray(r["mean"], np.float64), np.asarray(r["var"], np.float64)
            if mean.shape != var.shape or not (np.all(np.isfinite(mean)) and np.all(var >= 0)):
                raise ValueError(f"{k}: bad mean/var")
            out[k] = {"mean": mean, "var": var, "count": float(r["count"])}
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise RunFileError(f"corrupt normalisation file {path}: {e}") from None
    return out


def apply_vecnormalize(vn, state: dict) -> None:
    """Set a VecNormalize's statistics from :func:`read_vecnormalize` data (shapes checked)."""
    if state["obs_rms"]["mean"].shape != np.shape(vn.obs_rms.mean):
        raise RunFileError(f"normalisation statistics of shape {state['obs_rms']['mean'].shape} do not fit "
                           f"observations of shape {np.shape(vn.obs_rms.mean)}")
    for k in ("obs_rms", "ret_rms"):
        rms = getattr(vn, k)
        rms.mean = state[k]["mean"].copy()
        rms.var = state[k]["var"].copy()
        rms.count = state[k]["count"]


# ----------------------------------------------------------------------------- replay buffer as npz
_BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def save_replay_buffer(buffer, path) -> dict:
    """Save the filled part of an SB3 ReplayBuffer as ``.npz`` (atomic); return its record
    (``{"file", "bytes", "sha256", "size"}``) for ``progress.json``."""
    n = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {"format": np.array(BUFFER_FORMAT), "pos": np.array(buffer.pos), "full": np.array(buffer.full),
              "buffer_size": np.array(buffer.buffer_size)}
    for k in _BUFFER_FIELDS:
        a = getattr(buffer, k, None)
        if a is not None:
            arrays[k] = a[:n]
    bio = io.BytesIO()
    np.savez(bio, **arrays)
    data = bio.getvalue()
    atomic_write(path, data)
    return {"file": Path(path).name, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(), "size": int(n)}


def load_replay_buffer(buffer, path, record: dict) -> None:
    """Fill an SB3 ReplayBuffer from :func:`save_replay_buffer`'s file, checked against its record."""
    path = Path(path)
    if not path.exists():
        raise RunFileError(f"replay buffer {path} is missing (progress.json records one); delete "
                           f"'replay_buffer' from progress.json to resume without it")
    size = check_regular(path, MAX_BUFFER_BYTES, "replay buffer")
    if size != record.get("bytes") or sha256(path) != record.get("sha256"):
        raise RunFileError(f"replay buffer {path} is truncated or corrupt ({size} bytes, "
                           f"{record.get('bytes')} expected, or its SHA-256 differs); delete it to resume without it")
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) != BUFFER_FORMAT or int(z["buffer_size"]) != buffer.buffer_size:
                raise ValueError("format or buffer_size differs from the model's")
            n = int(record["size"])
            for k in _BUFFER_FIELDS:
                dst = getattr(buffer, k, None)
                if dst is not None and k in z:
                    src = z[k]
                    if src.shape[1:] != dst.shape[1:] or src.shape[0] != n:
                        raise ValueError(f"{k} has shape {src.shape}, expected ({n}, *{dst.shape[1:]})")
                    dst[:n] = src
            buffer.pos = int(z["pos"])
            buffer.full = bool(z["full"])
    except (KeyError, ValueError, OSError, zipfile.BadZipFile) as e:
        raise RunFileError(f"replay buffer {path} does not fit this run: {e}") from None


# ----------------------------------------------------------------------------- manifest
def write_manifest(folder) -> Path:
    """``folder/SHA256SUMS`` over every regular file below ``folder`` (sorted, relative paths)."""
    folder = Path(folder)
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST
                   and not p.name.startswith("."))
    text = "".join(f"{sha256(p)}  {p.relative_to(folder).as_posix()}\n" for p in files)
    atomic_write(folder / MANIFEST, text)
    return folder / MANIFEST


def read_manifest(folder) -> dict[str, str]:
    path = Path(folder) / MANIFEST
    text = read_bytes(path, MAX_JSON_BYTES, "manifest").decode("utf-8", "replace")
    out = {}
    for line in text.splitlines():
        parts = line.strip().split(None, 1)
        if len(parts) != 2 or len(parts[0]) != 64:
            raise RunFileError(f"corrupt manifest {path}: {line[:80]!r}")
        out[parts[1].lstrip("*")] = parts[0].lower()
    return out


def verify_manifest(folder, files) -> None:
    """Every path in ``files`` (below ``folder``) is listed in ``folder/SHA256SUMS`` with its SHA-256."""
    folder = Path(folder)
    sums = read_manifest(folder)
    for f in files:
        f = Path(f)
        rel = f.resolve().relative_to(folder.resolve()).as_posix()
        if rel not in sums:
            raise RunFileError(f"{f} is not listed in {folder / MANIFEST}; refused")
        if sha256(f) != sums[rel]:
            raise RunFileError(f"{f} does not match its SHA-256 in {folder / MANIFEST} (altered file); refused")


# ----------------------------------------------------------------------------- lock
class RunLock:
    """Exclusive lock on ``folder/train.lock`` (:class:`filelock.FileLock`: ``fcntl`` on POSIX,
    ``msvcrt`` on Windows; released when the process ends, even by a kill).  The owner's pid is
    written to ``folder/train.lock.pid`` for the refusal message."""

    def __init__(self, folder):
        self.path = Path(folder) / "train.lock"
        self.pid_path = Path(folder) / "train.lock.pid"
        self.lock = None

    def acquire(self) -> "RunLock":
        lock = FileLock(str(self.path), timeout=0)
        try:
            lock.acquire()
        except Timeout:
            try:
                owner = self.pid_path.read_text().strip() or "?"
            except OSError:
                owner = "?"
            raise RunFileError(f"run folder {self.path.parent} is in use by another training (pid {owner}); "
                               f"refused") from None
        except OSError as e:
            raise RunFileError(f"cannot create the lock file {self.path}: {e.strerror or e}") from None
        self.lock = lock
        try:
            self.pid_path.write_text(str(os.getpid()))
        except OSError:
            pass
        return self

    def release(self) -> None:
        if self.lock is not None:
            self.lock.release()
            self.lock = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
