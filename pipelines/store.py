"""The results store of batch runs: one SQLite file, one row per variant key.

Each row holds the variant's parameters and source (JSON), its status
(``running``, ``done`` or ``failed``), the 6x6 fluid tensor and the raw BEM
matrix (JSON lists, thesis order (omega, v): rows/columns p q r u v w), the
reference point (m), rho (kg/m^3), the solver diagnostics and timings (s), the
code version that computed it, the error message of a failure, and
timestamps (UTC, ISO 8601). Only numbers and JSON text are stored, never
pickles.

Durability: WAL journal, one transaction per result, committed as soon as the
result arrives; a killed run loses nothing it had received.

Claims: before a run computes a variant it claims the key with an atomic
``BEGIN IMMEDIATE`` transaction that inserts (or takes over) a ``running`` row
carrying the run id, host, process id and a lease deadline. Another run
skips a key whose claim is live and takes it over when the lease has expired
or when the claiming process (on the same host) no longer exists. A running
run renews its leases (:meth:`ResultsStore.renew`).
"""

from __future__ import annotations

import json
import math
import os
import socket
import sqlite3
import time
import uuid
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from kirchhoff.errors import KbemError
from pipelines.variants import SCHEMA_VERSION, Variant

__all__ = [
    "READABLE_SCHEMAS",
    "ResultsStore",
    "RunIdentity",
    "SchemaMismatchError",
    "StoreError",
    "StoreIOError",
    "StoredResult",
    "check_store",
    "code_version",
]

#: Schema versions this code can read (export). It writes only SCHEMA_VERSION.
READABLE_SCHEMAS = (1,)

_DDL = """
CREATE TABLE IF NOT EXISTS meta (
    name TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS results (
    key TEXT PRIMARY KEY,
    variant_id TEXT NOT NULL,
    source TEXT NOT NULL,
    params TEXT NOT NULL,
    solver TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('running', 'done', 'failed')),
    run_id TEXT,
    host TEXT,
    pid INTEGER,
    lease_until REAL,
    attempts INTEGER NOT NULL DEFAULT 0,
    tensor TEXT,
    raw_matrix TEXT,
    point TEXT,
    rho REAL,
    panels INTEGER,
    asymmetry REAL,
    min_eigenvalue REAL,
    method TEXT,
    iterations INTEGER,
    time_assembly_s REAL,
    time_solve_s REAL,
    time_total_s REAL,
    worker TEXT,
    code_version TEXT,
    error TEXT,
    mesh TEXT,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL,
    finished_at TEXT
);
CREATE INDEX IF NOT EXISTS results_status ON results (status);
"""

_COLUMNS = (
    "key", "variant_id", "source", "params", "solver", "status", "run_id", "host", "pid", "lease_until",
    "attempts", "tensor", "raw_matrix", "point", "rho", "panels", "asymmetry", "min_eigenvalue", "method",
    "iterations", "time_assembly_s", "time_solve_s", "time_total_s", "worker", "code_version", "error",
    "created_at", "updated_at", "finished_at", "mesh",
)


class StoreError(KbemError, ValueError):
    """The results store cannot be opened, read or written as asked."""


class SchemaMismatchError(StoreError):
    """The store was written by a schema version this code does not read or write."""


class StoreIOError(StoreError):
    """SQLite could not read or write the store: the disk is full, the file is damaged or locked."""


def _sqlite_error(path, exc: sqlite3.Error, creating: bool = False) -> StoreIOError:
    """The StoreIOError that says what ``exc`` means for the store at ``path`` and what to do."""
    text = str(exc)
    low = text.lower()
    if "full" in low:  # SQLITE_FULL: "database or disk is full"
        if creating:
            return StoreIOError(f"cannot create store {path}: the disk is full ({text}); nothing was created. "
                                "Free some space or give a store on another disk.")
        return StoreIOError(f"the disk holding store {path} is full ({text}). Every result committed before is "
                            "kept and the store is consistent; free some space and rerun, which computes only "
                            "what is missing.")
    if "malformed" in low or "not a database" in low or "corrupt" in low:
        return StoreIOError(f"store {path} is damaged ({text}). Recover what it holds with `sqlite3 {path} "
                            f".recover | sqlite3 recovered.sqlite` and use recovered.sqlite, or start a new store.")
    if "locked" in low or "busy" in low:
        return StoreIOError(f"store {path} is locked by another process ({text}); wait for it to finish, or give "
                            "another store.")
    if "readonly" in low or "read-only" in low:
        return StoreIOError(f"cannot write store {path} ({text}): make the file and its folder writable, or give "
                            "another store.")
    return StoreIOError(f"store {path}: SQLite failed ({type(exc).__name__}: {text}). Check the disk and the file, "
                        "or give another store.")


def _sql_errors(method):
    """Report every SQLite failure of a store method as a StoreIOError (disk full, damaged file, lock)."""
    import functools

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except sqlite3.Error as exc:
            raise _sqlite_error(self.path, exc) from None

    return wrapper


def _rollback(db) -> None:
    """Roll back the open transaction, if SQLite has not already done so (it does on a full disk)."""
    try:
        if db.in_transaction:
            db.execute("ROLLBACK")
    except sqlite3.Error:
        pass  # the connection is unusable; the caller reports the first error


def code_version() -> str:
    """Installed version of kirchhoff-bem, or ``"unknown"`` when not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("kirchhoff-bem")
    except PackageNotFoundError:
        return "unknown"


def _now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass(frozen=True)
class RunIdentity:
    """Who claims variants: a random run id, plus the host name and process id of the driver."""

    run_id: str
    host: str
    pid: int

    @classmethod
    def new(cls) -> "RunIdentity":
        return cls(uuid.uuid4().hex, socket.gethostname(), os.getpid())


@dataclass(frozen=True)
class StoredResult:
    """One row of the store.

    Attributes:
        key: SHA-256 variant key (see ``pipelines.variants.variant_key``).
        variant_id, source, params, solver: what was computed (params and solver as dicts).
        status: ``"done"``, ``"failed"`` or ``"running"`` (claimed, no result yet).
        tensor: ``(6, 6)`` fluid tensor, thesis order (p q r u v w), J kg m^2, D kg m,
            M kg; None unless done.
        raw_matrix: ``(6, 6)`` BEM matrix before symmetrisation, same order and units.
        point: ``(3,)`` reference point, m. rho: kg/m^3.
        panels, asymmetry, min_eigenvalue, method, iterations: solver diagnostics.
        time_assembly_s, time_solve_s, time_total_s: timings in s (total includes
            mesh handling and transfer in the worker).
        error: ``"<ExceptionType>: message"`` of a failure, else None.
        mesh: how a mesh file was read (see ``pipelines.variants.Variant.read``: ``units``, ``unit_factor``
            m per file unit, ``repair``, ``changes``, and ``warnings`` when reading it warned, e.g. of a size
            implausible for its unit; a failure to read it: the ``units`` and ``repair`` asked
            for), or None (a generated hull, or a row written before this was recorded).
    """

    key: str
    variant_id: str
    source: str
    params: dict
    solver: dict
    status: str
    error: str | None
    tensor: np.ndarray | None
    raw_matrix: np.ndarray | None
    point: np.ndarray | None
    rho: float | None
    panels: int | None
    asymmetry: float | None
    min_eigenvalue: float | None
    method: str | None
    iterations: int | None
    time_assembly_s: float | None
    time_solve_s: float | None
    time_total_s: float | None
    worker: str | None
    code_version: str | None
    run_id: str | None
    attempts: int
    created_at: str
    updated_at: str
    finished_at: str | None
    mesh: dict | None = None


def _json_matrix(x, shape, name) -> str:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise StoreError(f"result field {name!r} must have shape {shape}, got {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise StoreError(f"result field {name!r} holds NaN or inf; refusing to store a non-finite tensor.")
    return json.dumps(a.tolist(), allow_nan=False)


def _opt_float(result: dict, name: str) -> float | None:
    x = result.get(name)
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _opt_int(result: dict, name: str) -> int | None:
    x = result.get(name)
    return None if x is None else int(x)


def _check_writable(path: Path) -> None:
    """Refuse a store that cannot be written: a missing or read-only folder (SQLite's WAL files live beside the
    store), or a read-only store file. A probe file is created and removed at once; nothing else is touched."""
    import tempfile

    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise StoreError(f"cannot create store {path}: folder {parent} does not exist. Create it first or choose "
                         "another path.")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=parent)
    except OSError as exc:
        why = (exc.strerror or str(exc)).lower()
        raise StoreError(f"cannot write store {path}: {why} in folder {parent}. Choose a folder you can write "
                         "to (the store and its -wal/-shm files live there).") from None
    os.close(fd)
    os.unlink(probe)
    if path.exists() and not os.access(path, os.W_OK):
        raise StoreError(f"cannot write store {path}: the file is read-only. Make it writable or give another "
                         "file name.")


def check_store(path) -> None:
    """Refuse, before any work and without writing anything, a store that ``ResultsStore(path, "w")`` would refuse.

    A folder, a folder that is missing or read-only, a read-only file, a file that is not a results store, or
    a store of another schema version raise :class:`StoreError` with the fix. A missing file is fine (it is
    created when the first result is stored).
    """
    path = Path(path)
    if path.is_dir():
        raise StoreError(f"store {path} is a folder; give the store's file name, e.g. {path / 'results.sqlite'}.")
    _check_writable(path)
    if path.is_file() and path.stat().st_size > 0:
        try:
            with ResultsStore(path, mode="r") as store:
                version = store.schema_version
        except SchemaMismatchError as exc:
            version = exc.version
        if version != SCHEMA_VERSION:
            raise SchemaMismatchError(f"store {path} was written by schema {version}, this kbem writes "
                                      f"{SCHEMA_VERSION}; export it with that version or start a new store.")


def _create_store(path: Path) -> None:
    """Create a new, empty store at ``path``: built in a temporary file of its folder and linked into place.

    A failure (a full disk) leaves nothing behind, not even a 0-byte store; two runs creating one store at
    the same moment both use the one that was linked first. A 0-byte file at ``path`` is replaced.
    """
    import fcntl
    import tempfile

    from pipelines.io import file_mode

    parent = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".new", dir=parent)
    except OSError as exc:
        raise StoreIOError(f"cannot create store {path}: {(exc.strerror or str(exc)).lower()}; nothing was "
                           "created. Free some space or give a store in another folder.") from None
    os.close(fd)
    try:
        db = sqlite3.connect(tmp, isolation_level=None)
        try:
            db.executescript(_DDL)
            db.execute("INSERT INTO meta (name, value) VALUES ('schema_version', ?), ('created_at', ?), ('created_by', ?)",
                       (str(SCHEMA_VERSION), _now_iso(), f"kirchhoff-bem {code_version()}"))
            db.execute("PRAGMA journal_mode = WAL")  # kept in the file: every connection uses WAL
        finally:
            db.close()
        os.chmod(tmp, file_mode(path))
        lock = os.open(parent, os.O_RDONLY)
        try:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX)  # one creator at a time in this folder
            except OSError:  # a file system without locks (some network ones): os.link alone stays atomic
                pass
            if path.exists() and path.stat().st_size > 0:
                return  # another run created it meanwhile
            if path.exists():
                os.unlink(path)
            try:
                os.link(tmp, path)  # fails if another run linked its store first: that one is used
            except FileExistsError:
                return
            except OSError:  # no hard links on this file system
                os.rename(tmp, path)
        finally:
            os.close(lock)
    except sqlite3.Error as exc:
        raise _sqlite_error(path, exc, creating=True) from None
    except OSError as exc:
        raise StoreIOError(f"cannot create store {path}: {(exc.strerror or str(exc)).lower()}; nothing was "
                           "created. Free some space or give a store in another folder.") from None
    finally:
        for leftover in (tmp, tmp + "-journal", tmp + "-wal", tmp + "-shm"):
            if os.path.exists(leftover):
                os.unlink(leftover)


class ResultsStore:
    """A SQLite results store (see the module docstring).

    Args:
        path: the store file (conventionally ``*.sqlite``).
        mode: ``"w"`` to create it if missing and write results (it must have this
            code's schema version); ``"r"`` to read an existing store of any
            readable schema version.
        lease_s: how long a claim stays valid without renewal, s.
        busy_timeout_s: how long to wait for another process's write lock, s.

    Use as a context manager or call :meth:`close`. One instance per thread.
    """

    def __init__(self, path, mode: str = "w", lease_s: float = 300.0, busy_timeout_s: float = 60.0):
        if mode not in ("r", "w"):
            raise StoreError(f"mode must be 'r' or 'w', got {mode!r}.")
        if not (lease_s > 0):
            raise StoreError(f"lease_s must be a positive number of seconds, got {lease_s!r}.")
        self.path = Path(path)
        self.mode = mode
        self.lease_s = float(lease_s)
        if self.path.is_dir():
            raise StoreError(f"store {self.path} is a folder; give the store's file name, e.g. {self.path / 'results.sqlite'}.")
        if mode == "r" and not self.path.is_file():
            raise StoreError(f"store {self.path} not found. Run `kbem batch` first or check the path.")
        if mode == "w":
            _check_writable(self.path)
            if not self.path.exists() or self.path.stat().st_size == 0:
                _create_store(self.path)
        try:
            self._db = sqlite3.connect(str(self.path), timeout=busy_timeout_s, isolation_level=None)
            self._db.execute(f"PRAGMA busy_timeout = {int(busy_timeout_s * 1000)}")
            self._check_schema()
            self._columns = self._read_columns()
            if mode == "w":
                self._db.execute("PRAGMA synchronous = NORMAL")
        except sqlite3.DatabaseError as exc:
            if hasattr(self, "_db"):
                self._db.close()
            if "malformed" in str(exc).lower():
                raise _sqlite_error(self.path, exc) from None
            raise StoreError(f"store {self.path} is not a readable SQLite results store ({exc}). "
                             "Give the path of a store written by `kbem batch`, or a new file name.") from None
        except BaseException:
            if hasattr(self, "_db"):
                self._db.close()
            raise

    # ------------------------------------------------------------- schema
    def _check_schema(self) -> None:
        """Refuse, before anything is written to it, a file that is not a kbem store of a version this code
        reads (mode "r") or writes (mode "w"): another program's SQLite database is left untouched (no
        tables, index or journal mode added)."""
        db = self._db
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        meta = dict(db.execute("SELECT name, value FROM meta").fetchall()) if "meta" in tables else {}
        if "schema_version" not in meta:
            raise StoreError(f"store {self.path} has no schema version: it was not written by `kbem batch`. "
                             "Give another file name for a new store.")
        if "results" not in tables or not str(meta.get("created_by", "")).startswith("kirchhoff-bem"):
            raise StoreError(f"store {self.path} was not written by `kbem batch`: it is the SQLite database of "
                             f"another program (tables {', '.join(sorted(tables))}), left untouched. Give "
                             "another file name for a new store.")
        try:
            version = int(meta["schema_version"])
        except (TypeError, ValueError):
            raise StoreError(f"store {self.path} has schema_version {meta['schema_version']!r}, not a schema "
                             "number: it was not written by `kbem batch` or was edited. Give another file name "
                             "for a new store.") from None
        self.schema_version = version
        allowed = (SCHEMA_VERSION,) if self.mode == "w" else READABLE_SCHEMAS
        if version not in allowed:
            reads = ", ".join(str(v) for v in allowed)
            error = SchemaMismatchError(
                f"store {self.path} was written by schema {version}, this kbem "
                f"{'writes' if self.mode == 'w' else 'reads'} {reads}; export it with that version or start a new store."
            )
            error.version = version
            raise error

    def _read_columns(self) -> str:
        """The SELECT list of a row; a store written before the ``mesh`` column gets it (mode "w", a
        nullable column, readable by older code too) or reads it as NULL (mode "r")."""
        have = {r[1] for r in self._db.execute("PRAGMA table_info(results)")}
        if "mesh" not in have and self.mode == "w":
            try:
                self._db.execute("ALTER TABLE results ADD COLUMN mesh TEXT")
            except sqlite3.OperationalError as exc:  # another run added it a moment ago
                if "duplicate column" not in str(exc).lower():
                    raise
            have.add("mesh")
        return ", ".join(c if c in have else f"NULL AS {c}" for c in _COLUMNS)

    @_sql_errors
    def meta(self) -> dict[str, str]:
        """The meta table: schema_version, created_at, created_by."""
        return dict(self._db.execute("SELECT name, value FROM meta").fetchall())

    # ------------------------------------------------------------- claims
    def _is_stale(self, host, pid, lease_until, now: float) -> bool:
        if lease_until is None or lease_until < now:
            return True
        return host == socket.gethostname() and pid is not None and not _pid_alive(int(pid))

    @_sql_errors
    def claim(self, key: str, variant: Variant, run: RunIdentity) -> str:
        """Claim ``key`` for ``run``; returns ``"claimed"``, ``"done"`` (nothing to do) or ``"busy"``.

        ``"busy"``: another live run holds an unexpired claim. A failed row is
        claimed again (a rerun retries failures); its message is kept until a
        new result replaces it.
        """
        self._require_write()
        db = self._db
        now = time.time()
        stamp = _now_iso()
        db.execute("BEGIN IMMEDIATE")
        try:
            row = db.execute(
                "SELECT status, run_id, host, pid, lease_until FROM results WHERE key = ?", (key,)
            ).fetchone()
            if row is not None and row[0] == "done":
                outcome = "done"
            elif row is not None and row[0] == "running" and row[1] != run.run_id and not self._is_stale(*row[2:], now):
                outcome = "busy"
            elif row is None:
                db.execute(
                    "INSERT INTO results (key, variant_id, source, params, solver, status, run_id, host, pid,"
                    " lease_until, attempts, created_at, updated_at) VALUES (?, ?, ?, ?, ?, 'running', ?, ?, ?, ?, 1, ?, ?)",
                    (key, variant.id, variant.source, json.dumps(variant.params), json.dumps(variant.solver.as_dict()),
                     run.run_id, run.host, run.pid, now + self.lease_s, stamp, stamp),
                )
                outcome = "claimed"
            else:
                db.execute(
                    "UPDATE results SET status = 'running', run_id = ?, host = ?, pid = ?, lease_until = ?,"
                    " attempts = attempts + 1, updated_at = ? WHERE key = ?",
                    (run.run_id, run.host, run.pid, now + self.lease_s, stamp, key),
                )
                outcome = "claimed"
            db.execute("COMMIT")
        except BaseException:
            _rollback(db)
            raise
        return outcome

    @_sql_errors
    def renew(self, run: RunIdentity) -> int:
        """Extend the leases of all of ``run``'s running claims by ``lease_s``; returns how many."""
        self._require_write()
        cur = self._db.execute(
            "UPDATE results SET lease_until = ? WHERE run_id = ? AND status = 'running'",
            (time.time() + self.lease_s, run.run_id),
        )
        return cur.rowcount

    @_sql_errors
    def release(self, run: RunIdentity) -> int:
        """Give up ``run``'s claims that got no result (an interrupted run); returns how many.

        A claim on a previously failed row turns back into that failure (its
        message was kept); a fresh claim is deleted.
        """
        self._require_write()
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            n = db.execute(
                "UPDATE results SET status = 'failed', run_id = NULL, lease_until = NULL, updated_at = ?"
                " WHERE run_id = ? AND status = 'running' AND error IS NOT NULL",
                (_now_iso(), run.run_id),
            ).rowcount
            n += db.execute("DELETE FROM results WHERE run_id = ? AND status = 'running'", (run.run_id,)).rowcount
            db.execute("COMMIT")
        except BaseException:
            _rollback(db)
            raise
        return n

    # ------------------------------------------------------------- results
    @_sql_errors
    def record(self, key: str, variant: Variant, result: dict, run: RunIdentity | None = None) -> bool:
        """Store one result in its own transaction; returns False if the key was already done.

        ``result`` is the plain dict a batch task returns: ``status`` ``"done"``
        with ``tensor``, ``raw_matrix`` (6x6, thesis order), ``point`` (m), ``rho``
        (kg/m^3), ``panels``, ``asymmetry``, ``min_eigenvalue``, ``method``,
        ``iterations``, ``time_assembly_s``, ``time_solve_s``, ``time_total_s`` (s),
        ``worker``, ``code_version``; or ``status`` ``"failed"`` with ``error``; either may carry ``mesh``
        (how the mesh file was read, a JSON-ready dict; see `StoredResult`).
        A done row is never overwritten (the first result wins).
        """
        self._require_write()
        status = result.get("status")
        if status not in ("done", "failed"):
            raise StoreError(f"result status must be 'done' or 'failed', got {status!r}.")
        values = {
            "variant_id": variant.id,
            "source": variant.source,
            "params": json.dumps(variant.params),
            "solver": json.dumps(variant.solver.as_dict()),
            "status": status,
            "run_id": run.run_id if run else None,
            "host": run.host if run else None,
            "pid": run.pid if run else None,
            "lease_until": None,
            "worker": result.get("worker"),
            "code_version": result.get("code_version") or code_version(),
            "time_total_s": _opt_float(result, "time_total_s"),
            "mesh": None if result.get("mesh") is None else json.dumps(result["mesh"]),
        }
        if status == "done":
            values.update(
                tensor=_json_matrix(result["tensor"], (6, 6), "tensor"),
                raw_matrix=_json_matrix(result["raw_matrix"], (6, 6), "raw_matrix"),
                point=_json_matrix(result["point"], (3,), "point"),
                rho=float(result["rho"]),
                panels=_opt_int(result, "panels"),
                asymmetry=_opt_float(result, "asymmetry"),
                min_eigenvalue=_opt_float(result, "min_eigenvalue"),
                method=None if result.get("method") is None else str(result["method"]),
                iterations=_opt_int(result, "iterations"),
                time_assembly_s=_opt_float(result, "time_assembly_s"),
                time_solve_s=_opt_float(result, "time_solve_s"),
                error=None,
            )
        else:
            error = result.get("error")
            if not error:
                raise StoreError("a failed result must carry its error message ('error').")
            values.update(
                tensor=None, raw_matrix=None, point=None, rho=None, panels=_opt_int(result, "panels"),
                asymmetry=None, min_eigenvalue=None, method=None, iterations=None,
                time_assembly_s=None, time_solve_s=None, error=str(error),
            )
        stamp = _now_iso()
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            row = db.execute("SELECT status FROM results WHERE key = ?", (key,)).fetchone()
            if row is not None and row[0] == "done":
                db.execute("COMMIT")
                return False
            if row is None:
                values.update(key=key, attempts=1, created_at=stamp)
            values.update(updated_at=stamp, finished_at=stamp)
            names = list(values)
            if row is None:
                db.execute(
                    f"INSERT INTO results ({', '.join(names)}) VALUES ({', '.join('?' for _ in names)})",
                    [values[n] for n in names],
                )
            else:
                db.execute(
                    f"UPDATE results SET {', '.join(n + ' = ?' for n in names)} WHERE key = ?",
                    [values[n] for n in names] + [key],
                )
            db.execute("COMMIT")
        except BaseException:
            _rollback(db)
            raise
        return True

    @_sql_errors
    def drop_superseded_failures(self, key: str, variant: Variant) -> int:
        """Delete failed rows of the same variant (source, params, solver) under another key; returns how many.

        A mesh file that could not be read is stored as failed under a key of its
        bytes; once the file is fixed its mesh has a new key, and the old failure
        no longer describes anything. Called by a run that built the variant.
        """
        self._require_write()
        cur = self._db.execute(
            "DELETE FROM results WHERE status = 'failed' AND key != ? AND source = ? AND params = ? AND solver = ?",
            (key, variant.source, json.dumps(variant.params), json.dumps(variant.solver.as_dict())),
        )
        return cur.rowcount

    # ------------------------------------------------------------- reading
    @_sql_errors
    def statuses(self, keys=None) -> dict[str, str]:
        """Status of every row (or of the given keys that have a row): key -> status."""
        if keys is None:
            return dict(self._db.execute("SELECT key, status FROM results").fetchall())
        keys = list(keys)
        out = {}
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            out.update(self._db.execute(
                f"SELECT key, status FROM results WHERE key IN ({', '.join('?' for _ in chunk)})", chunk
            ).fetchall())
        return out

    @_sql_errors
    def counts(self) -> dict[str, int]:
        """Number of rows per status (every status present, zero if none)."""
        out = {"done": 0, "failed": 0, "running": 0}
        out.update(dict(self._db.execute("SELECT status, COUNT(*) FROM results GROUP BY status").fetchall()))
        return out

    @_sql_errors
    def get(self, key: str) -> StoredResult | None:
        """The row of ``key``, or None."""
        row = self._db.execute(f"SELECT {self._columns} FROM results WHERE key = ?", (key,)).fetchone()
        return None if row is None else self._to_result(row)

    @_sql_errors
    def results(self, status: str | None = None) -> list[StoredResult]:
        """All rows (or those with ``status``), ordered by variant id then key."""
        sql = f"SELECT {self._columns} FROM results"
        args: tuple = ()
        if status is not None:
            sql += " WHERE status = ?"
            args = (status,)
        sql += " ORDER BY variant_id, key"
        return [self._to_result(r) for r in self._db.execute(sql, args).fetchall()]

    @staticmethod
    def _to_result(row) -> StoredResult:
        r = dict(zip(_COLUMNS, row))

        def arr(text):
            if text is None:
                return None
            a = np.array(json.loads(text), dtype=float)
            a.setflags(write=False)
            return a

        return StoredResult(
            key=r["key"], variant_id=r["variant_id"], source=r["source"], params=json.loads(r["params"]),
            solver=json.loads(r["solver"]), status=r["status"], error=r["error"],
            tensor=arr(r["tensor"]), raw_matrix=arr(r["raw_matrix"]), point=arr(r["point"]), rho=r["rho"],
            panels=r["panels"], asymmetry=r["asymmetry"], min_eigenvalue=r["min_eigenvalue"], method=r["method"],
            iterations=r["iterations"], time_assembly_s=r["time_assembly_s"], time_solve_s=r["time_solve_s"],
            time_total_s=r["time_total_s"], worker=r["worker"], code_version=r["code_version"], run_id=r["run_id"],
            attempts=r["attempts"], created_at=r["created_at"], updated_at=r["updated_at"], finished_at=r["finished_at"],
            mesh=None if r["mesh"] is None else json.loads(r["mesh"]),
        )

    # ------------------------------------------------------------- misc
    def _require_write(self) -> None:
        if self.mode != "w":
            raise StoreError(f"store {self.path} was opened read-only (mode 'r'); open it with mode 'w' to write.")

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> "ResultsStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
