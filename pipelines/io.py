"""Writing results: atomically, so that a failed or killed run leaves nothing half-written.

Every command checks its outputs with :func:`check_output_paths` before it does any work: each
output folder exists and is writable, no output is given twice, and no output is one of the
command's inputs (a mesh, a result file, a scenario and the files it reads, a results store and
its -wal/-shm/-journal files), which writing would destroy; and :func:`check_output_suffix`, that each name ends
in its format's suffix. Files are written to a temporary file
in the target's folder and moved onto the target with ``os.replace``; a new file gets the usual
mode 0666 minus the umask (0644 with the common umask 022), a replaced file keeps its mode.
"""

from __future__ import annotations

import errno
import json
import os
import stat
import tempfile
from pathlib import Path

import numpy as np

from kirchhoff.errors import KbemError

__all__ = ["write_atomic", "write_json_atomic", "save_npz_atomic", "write_via_temp", "same_file",
           "check_output_path", "check_output_paths", "check_output_suffix", "sqlite_family", "file_mode",
           "OutputError", "STORE_SUFFIXES"]

#: The file name endings of a results store (SQLite), as `kbem export` and `kbem results` recognise one.
STORE_SUFFIXES = (".sqlite", ".sqlite3", ".db")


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


def check_output_paths(*paths, inputs=()) -> list[Path]:
    """:func:`check_output_path` for each given path (None skipped), no path given twice, and none of them
    one of ``inputs`` (the files the command reads; None skipped), which writing it would destroy.

    Raises :class:`OutputError` naming the output and the fix. Returns the checked output paths.
    """
    checked = [check_output_path(p) for p in paths if p is not None]
    resolved = [p.resolve() for p in checked]
    for i, p in enumerate(resolved):
        if p in resolved[:i]:
            raise OutputError(f"The same output file {checked[i]} is given for two outputs; give each its own file.")
    for out in checked:
        for src in inputs:
            if src is not None and same_file(out, src):
                raise OutputError(f"Cannot write {out}: it is an input of this run ({src}), which would be "
                                  "lost. Give the output another file name.")
    return checked


def check_output_suffix(path, suffixes, option: str, what: str) -> None:
    """Refuse an output whose name does not end in one of ``suffixes`` (case-insensitive), before any work.

    ``option`` is how the user gave the path (``--json``, ``[output].plot``), ``what`` what is written there ("the
    result as JSON"). A file named ``result.txt`` holding JSON, or ``run.rrd`` holding a PNG, would be opened by the
    wrong program or overwrite a file of another kind: the message names the suffix to use. None is skipped.
    """
    if path is None:
        return
    suffixes = (suffixes,) if isinstance(suffixes, str) else tuple(suffixes)
    path = Path(path)
    if path.suffix.lower() in suffixes:
        return
    expected = " or ".join(suffixes)
    found = f"ends in {path.suffix!r}" if path.suffix else "has no suffix"
    example = path.with_suffix(suffixes[0]).name if path.name not in ("", ".", "..") else f"FILE{suffixes[0]}"
    raise OutputError(f"{option} {path}: {what} is written as a {expected} file, and this name {found}; give it the "
                      f"suffix {expected} (e.g. {example}). Nothing was written.")


def sqlite_family(path) -> list[Path]:
    """A SQLite database file and the files SQLite keeps beside it (-wal, -shm, -journal): all inputs."""
    path = Path(path)
    return [path] + [path.with_name(path.name + suffix) for suffix in ("-wal", "-shm", "-journal")]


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
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError as exc:
        raise _write_error(path, exc) from None
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, file_mode(path))  # mkstemp makes 0600; a result file is as readable as any other
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno in _DISK_ERRORS:
            raise _write_error(path, exc) from None
        raise
    return path


#: errno of a write that failed because of the disk, not of the program: full, over quota, read-only, denied.
_DISK_ERRORS = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC), errno.EROFS, errno.EACCES, errno.EPERM,
                errno.EFBIG}


def _write_error(path: Path, exc: OSError) -> OutputError:
    """The one-line error of a write to ``path`` the disk refused: what happened and the fix."""
    if exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC), errno.EFBIG):
        why, fix = "the disk is full (or over quota)", "Free some space or write to another disk"
    elif exc.errno == errno.EROFS:
        why, fix = "the file system is read-only", "Write to another folder"
    else:
        why, fix = "permission denied", "Choose a folder you can write to"
    return OutputError(f"Cannot write {path}: {why}. {fix}; nothing was written ({path} is as it was).")


def _umask() -> int:
    """The process's umask, read without changing it where Linux tells it (else set and restored at once)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode(path) -> int:
    """The mode of the file written at ``path``: the existing file's, or 0666 minus the umask for a new one."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return 0o666 & ~_umask()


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
    """JSON with floats written in full precision (repr), atomically.

    A float that is not finite (an estimate that could not be made) is written as ``null``: JSON has no
    NaN or Infinity, and strict readers (jq, JavaScript, serde) refuse Python's ``NaN`` tokens.
    """
    return write_atomic(path, json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def json_safe(obj):
    """``obj`` with numpy arrays and scalars as Python lists and numbers, non-finite floats as None."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    return _json_default(obj)


def save_npz_atomic(path, **arrays) -> Path:
    """``numpy.savez_compressed`` into a temporary file, then ``os.replace``."""
    return write_via_temp(_check_target(path), lambda tmp: np.savez_compressed(tmp, **arrays), ".npz")


def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(f"cannot write {type(x).__name__} to JSON")
