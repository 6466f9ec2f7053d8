"""Writing results: atomically, so that a failed or killed run leaves nothing half-written."""

from __future__ import annotations

from kirchhoff.errors import KbemError
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["write_atomic", "write_json_atomic", "save_npz_atomic", "write_via_temp", "same_file",
           "check_output_path", "check_output_paths", "OutputError"]


class OutputError(KbemError, ValueError):
    """An output file cannot be written where the user asked."""


def check_output_path(path) -> Path:
    """Refuse an output path that cannot be written, before any work is done.

    Checks the folder exists, the path is not a folder, and a file can really be
    created in that folder (a temporary probe file, removed at once): permissions,
    read-only file systems and pseudo file systems such as /proc all fail here.
    """
    path = _check_target(path)
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=path.parent)
    except OSError as exc:
        raise OutputError(f"Cannot write {path}: {exc.strerror.lower() if exc.strerror else exc} in folder "
                          f"{path.parent}. Choose a folder you can write to.") from None
    os.close(fd)
    os.unlink(probe)
    return path


def check_output_paths(*paths) -> list[Path]:
    """:func:`check_output_path` for each given path (None skipped), and no path given twice."""
    checked = [check_output_path(p) for p in paths if p is not None]
    resolved = [p.resolve() for p in checked]
    for i, p in enumerate(resolved):
        if p in resolved[:i]:
            raise OutputError(f"The same output file {checked[i]} is given for two outputs; give each its own file.")
    return checked


def _check_target(path: Path) -> Path:
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"Cannot write {path}: folder {parent} does not exist. Create it first or choose another path.")
    if path.is_dir():
        raise OutputError(f"Cannot write {path}: it is a folder. Give a file name.")
    return path


def write_via_temp(path, write, suffix: str = ".tmp") -> Path:
    """Call ``write(tmp)`` with the name of a new temporary file in ``path``'s folder, then ``os.replace``
    it onto ``path``. On any failure the temporary file is removed and ``path`` is left as it was."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def same_file(a, b) -> bool:
    """True if ``a`` and ``b`` name one file: the same resolved path, or (both existing) one file through a link."""
    a, b = Path(a), Path(b)
    return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))


def write_atomic(path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` via a temporary file in the same folder and ``os.replace``."""
    payload = data.encode() if isinstance(data, str) else data

    def write(tmp):
        with open(tmp, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())

    return write_via_temp(_check_target(path), write)


def write_json_atomic(path, obj) -> Path:
    """JSON with floats written in full precision (repr), atomically."""
    return write_atomic(path, json.dumps(obj, indent=2, default=_json_default) + "\n")


def save_npz_atomic(path, **arrays) -> Path:
    """``numpy.savez_compressed`` into a temporary file, then ``os.replace``."""
    return write_via_temp(_check_target(path), lambda tmp: np.savez_compressed(tmp, **arrays), ".npz")


def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(f"cannot write {type(x).__name__} to JSON")
