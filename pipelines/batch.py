"""Batch runs of hull variants on Dask, every result stored as soon as it arrives.

The driver (the process that calls :func:`run_batch`):

1. reads the variants, builds each hull (generator or mesh file, read in the unit of
   ``units`` and with the safe repairs if ``repair``, validated) and computes its key
   (``pipelines.variants.variant_key``): the workers receive the mesh in metres as
   built, so the mesh options act once, here, for local and remote workers alike, and
   each row of the store records how its file was read (``StoredResult.mesh``). A mesh that cannot be
   built is stored as failed at once, with its message; a variant whose key an
   earlier one of the batch already has is a duplicate and computed once;
2. skips keys the store already holds as done, and drops the old failure of a
   variant whose mesh now builds (a fixed file has a new key);
3. claims each remaining key in the store just before submitting it (so that
   two runs pointed at one store share the work instead of doubling it) and
   submits one Dask task per key, pinned to a worker that has a free thread;
4. takes results with ``as_completed`` and commits each one to the store in its
   own transaction at once.

A task never raises: a failure comes back as ``{"status": "failed", "error":
"<Type>: message"}``. A task whose worker process dies is resubmitted on
another worker; when it has killed ``max_worker_deaths`` workers it is stored
as failed with ``KilledWorker: ...``, and the batch goes on. Because each task
is pinned to a worker with a free thread and the default cluster's scheduler
has ``allowed-failures = 0``, a worker's death is charged to exactly the task
it was running, never to an innocent one queued behind it.

A killed run loses nothing it had received; a rerun skips done rows, takes
over the dead run's claims (its process is gone, or its lease expired) and
computes the rest.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import argparse
import importlib
import logging
import math
import os
import sys
import threading
import time
import warnings
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipelines.store import ResultsStore, RunIdentity, StoreError, StoreIOError, check_store, code_version
from pipelines.variants import Variant, load_variants, unloadable_key, variant_key

__all__ = [
    "BatchError",
    "BatchSummary",
    "batch_subparser",
    "check_scheduler",
    "results_subparser",
    "run_batch",
    "solve_task",
    "worker_memory_share",
]

log = logging.getLogger(__name__)


class BatchError(KbemError, ValueError):
    """A batch cannot run as asked (bad arguments, no scheduler, lost scheduler)."""


@dataclass(frozen=True)
class BatchSummary:
    """What one :func:`run_batch` call did.

    Attributes:
        total: variants in the batch.
        done: results computed by this run and stored as done.
        failed: variants stored as failed by this run (bad mesh, solver error, KilledWorker).
        skipped: variants already done in the store (before or, by another run, during this run).
        duplicates: variants with the same key (mesh + settings) as an earlier one of this batch.
        elapsed_s: wall-clock time of the call, s, including starting and stopping the cluster.
        store: path of the store.
    """

    total: int
    done: int
    failed: int
    skipped: int
    duplicates: int
    elapsed_s: float
    store: str

    def text(self) -> str:
        """One line for people."""
        rate = self.done / self.elapsed_s * 60.0 if self.elapsed_s > 0 else 0.0
        return (f"{self.total} variants: {self.done} computed, {self.failed} failed, {self.skipped} already done, "
                f"{self.duplicates} duplicates; {self.elapsed_s:.1f} s ({rate:.1f} computed/min); store {self.store}")


# ------------------------------------------------------------------ the task
def _call_hook(hook: str, variant_id: str) -> None:
    module_name, _, func_name = hook.partition(":")
    if not module_name or not func_name:
        raise BatchError(f"task_hook must be 'module:function', got {hook!r}.")
    getattr(importlib.import_module(module_name), func_name)(variant_id)


def _use_numba_threads(threads: int | None) -> None:
    """Run this task's numba loops on ``threads`` threads (capped by what numba launched)."""
    if threads is None:
        return
    import numba

    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))


def solve_task(variant_id: str, vertices: np.ndarray, faces: np.ndarray, rho: float, point, method: str,
               hook: str | None = None, numba_threads: int | None = None, max_memory: int | None = None) -> dict:
    """Compute one variant on a worker; returns a plain dict of numbers and strings, never raises.

    ``vertices`` (n, 3) m and ``faces`` (m, 3) are the validated mesh the driver
    built; ``rho`` kg/m^3; ``point`` ``"centroid"`` or (x, y, z) m; ``method`` of
    ``bem.added_mass``. ``hook``, if given, is ``"module:function"`` called
    with the variant id before the solve (fault injection in tests, or
    instrumentation). ``numba_threads``: threads for the numba loops of this task (the driver
    gives each local worker cores / workers). ``max_memory``: the memory budget of this solve, bytes (the
    driver gives each local worker its share of the machine), honoured by ``method="auto"``. See
    ``ResultsStore.record`` for the keys of the dict.
    """
    start = time.perf_counter()
    out: dict = {"code_version": code_version()}
    try:
        from distributed import get_worker

        out["worker"] = get_worker().address
    except (ImportError, ValueError):
        out["worker"] = f"pid {os.getpid()}"
    try:
        if hook:
            _call_hook(hook, variant_id)
        from bem import added_mass
        from hulls.mesh import Hull

        _use_numba_threads(numba_threads)
        # Symmetrised on the detected group, as `kbem added-mass` does; the raw tensor is stored beside it.
        result = added_mass(Hull(vertices, faces, name=variant_id), rho=rho, point=point, method=method,
                            symmetry="auto", max_memory=max_memory)
        out.update(
            status="done",
            tensor=result.tensor.matrix.tolist(),
            raw_matrix=np.asarray(result.raw_matrix, dtype=float).tolist(),
            point=np.asarray(result.point, dtype=float).tolist(),
            rho=float(result.rho),
            panels=int(result.panels),
            asymmetry=float(result.asymmetry),
            min_eigenvalue=float(result.min_eigenvalue),
            method=str(result.method),
            iterations=None if result.iterations is None else int(result.iterations),
            time_assembly_s=float(result.time_assembly_s),
            time_solve_s=float(result.time_solve_s),
        )
    except Exception as exc:  # a task never raises: the failure is its result
        out.update(status="failed", error=f"{type(exc).__name__}: {exc}", panels=int(len(faces)))
    out["time_total_s"] = time.perf_counter() - start
    return out


# ------------------------------------------------------------------ preparing
@dataclass(frozen=True)
class _Job:
    key: str
    variant: Variant
    vertices: np.ndarray
    faces: np.ndarray
    mesh: dict | None = None  # how the mesh file was read (Variant.read), stored with the result


def _prepare(variants: list[Variant]):
    """Build every hull in the driver; returns (jobs, build failures, duplicates: (key, variant) of each variant
    whose mesh and settings an earlier one has)."""
    from hulls.errors import MeshRepairWarning

    jobs: dict[str, _Job] = {}
    failures: list[tuple[str, Variant, dict]] = []
    duplicates: list[tuple[str, Variant]] = []
    for v in variants:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                hull, mesh = v.read()
            for w in caught:
                log.info("%s: %s", v.id, w.message)
            # the repairs are in the mesh's changes; anything else (a size implausible for its unit: a file in
            # mm read as metres) is said now and kept with the result, as kbem added-mass says it
            alerts = [w for w in caught if not issubclass(w.category, MeshRepairWarning)]
            if alerts and mesh is not None:
                mesh = {**mesh, "warnings": [str(w.message) for w in alerts]}
        except Exception as exc:  # MeshError and anything a generator raises
            failures.append((unloadable_key(v), v, {"status": "failed", "error": f"{type(exc).__name__}: {exc}",
                                                     "code_version": code_version(), "worker": "driver",
                                                     "mesh": v.mesh_options()}))
            continue
        for w in alerts:
            warnings.warn(f"variant {v.id}: {w.message}", w.category, stacklevel=2)
        key = variant_key(hull.vertices, hull.faces, v.solver)
        if key in jobs:
            duplicates.append((key, v))
            log.info("%s has the same mesh and settings as %s; computed once", v.id, jobs[key].variant.id)
            continue
        jobs[key] = _Job(key, v, np.asarray(hull.vertices), np.asarray(hull.faces), mesh)
    return list(jobs.values()), failures, duplicates


# ------------------------------------------------------------------ cluster
#: How often the driver looks for a finished task, and for workers that left the cluster, s.
_RESULT_POLL_S, _WORKER_CHECK_S = 0.05, 1.0

#: How long :func:`check_scheduler` waits for a scheduler to answer, s.
SCHEDULER_TIMEOUT_S = 5.0

_START_A_SCHEDULER = ("Check the address, or start a scheduler (`dask scheduler`, it prints its address, e.g. "
                      "tcp://HOST:8786) and workers (`dask worker tcp://HOST:8786`), or leave --scheduler out "
                      "to compute on a local cluster.")


async def _scheduler_identity(address: str, timeout_s: float) -> dict:
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout_s)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _run_coroutine(coro):
    """``asyncio.run``, on a thread of its own when this thread already runs an event loop (Jupyter)."""
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return asyncio.run(coro)
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coro).result()


def check_scheduler(address, timeout_s: float | None = None) -> None:
    """Refuse a scheduler address that is malformed, unreachable or not a Dask scheduler, within ``timeout_s`` s.

    Called by :func:`run_batch` before the store is opened, so that a wrong
    address leaves nothing behind. Raises :class:`BatchError` naming the
    address, what went wrong and how to start a scheduler.
    """
    import asyncio
    import socket

    timeout_s = SCHEDULER_TIMEOUT_S if timeout_s is None else float(timeout_s)
    if not isinstance(address, str) or not address.strip():
        raise BatchError(f"scheduler must be an address such as tcp://127.0.0.1:8786, got {address!r}. "
                         + _START_A_SCHEDULER)
    from distributed.comm import parse_address, registry
    from distributed.comm.addressing import parse_host_port

    try:
        scheme, loc = parse_address(address)
        registry.get_backend(scheme)  # an unknown scheme (a typo of tcp://) is a ValueError
        host = port = None
        if scheme in ("tcp", "tls"):
            host, port = parse_host_port(loc)
    except ValueError as exc:
        raise BatchError(f"the scheduler address {address!r} is not valid ({exc}); give it as "
                         f"tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786. " + _START_A_SCHEDULER) from None
    if host is not None:  # fail fast on a refused port or an unknown host, before dask's retry loop
        try:
            socket.create_connection((host, port), timeout=timeout_s).close()
        except socket.gaierror as exc:
            raise BatchError(f"the Dask scheduler at {address} is unreachable: host {host!r} is unknown "
                             f"({exc.strerror or exc}). " + _START_A_SCHEDULER) from None
        except (socket.timeout, TimeoutError):
            raise BatchError(f"the Dask scheduler at {address} is unreachable: no answer within {timeout_s:g} s. "
                             + _START_A_SCHEDULER) from None
        except OSError as exc:
            why = (exc.strerror or str(exc)).lower()
            raise BatchError(f"the Dask scheduler at {address} is unreachable: {why} (no scheduler listens "
                             f"there). " + _START_A_SCHEDULER) from None
    try:
        identity = _run_coroutine(asyncio.wait_for(_scheduler_identity(address, timeout_s), timeout_s))
    except (asyncio.TimeoutError, TimeoutError):
        raise BatchError(f"{address} accepts connections but did not answer as a Dask scheduler within "
                         f"{timeout_s:g} s; it is likely another program. " + _START_A_SCHEDULER) from None
    except OSError as exc:  # CommClosedError too: refused, reset, closed during the handshake
        raise BatchError(f"the Dask scheduler at {address} is unreachable ({exc}). " + _START_A_SCHEDULER) from None
    except ValueError as exc:  # an address its scheme cannot parse (inproc://garbage)
        raise BatchError(f"the scheduler address {address!r} is not valid ({exc}); give it as tcp://HOST:PORT, "
                         "e.g. tcp://127.0.0.1:8786. " + _START_A_SCHEDULER) from None
    except Exception:  # a reply that is not Dask's protocol (another program behind the port)
        raise BatchError(f"{address} answers, but not as a Dask scheduler (its reply is not Dask's protocol; "
                         "another program?). " + _START_A_SCHEDULER) from None
    kind = identity.get("type") if isinstance(identity, dict) else None
    if kind != "Scheduler":
        raise BatchError(f"{address} answers, but as a Dask {kind or 'peer of unknown type'}, not a scheduler "
                         "(a worker's address?). Give the scheduler's address. " + _START_A_SCHEDULER)


def _local_cluster(workers: int, allowed_failures: int):
    """A local Dask cluster on 127.0.0.1 whose scheduler and workers talk TLS with a temporary self-signed
    certificate held in memory by this process (``Security.temporary()``): another local user can reach the
    ports but cannot connect, so cannot run code as the user of the batch."""
    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    # One Dask thread per worker (dask sets OMP/MKL/OPENBLAS_NUM_THREADS=1 in the workers); each task
    # gives its numba row loops an equal share of the cores (solve_task). NUMBA_NUM_THREADS is not put
    # in the spawn environment: the nanny sets it in this process's os.environ too, and numba refuses a
    # changed NUMBA_NUM_THREADS once its own threads run here.
    with dask.config.set({
        "distributed.scheduler.allowed-failures": allowed_failures,
        "distributed.scheduler.work-stealing": False,
    }):
        return LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None, silence_logs=logging.ERROR, security=Security.temporary(),
            # No dashboard; the scheduler's small HTTP endpoint (health, metrics) on a free localhost port.
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        )


def worker_memory_share(max_memory: int | None, workers: int) -> int | None:
    """Bytes each of ``workers`` local workers may plan a solve in: an equal share of ``max_memory``, or of
    the memory free now (None where that is unknown)."""
    from bem.method import available_memory_bytes

    total = max_memory if max_memory is not None else available_memory_bytes()
    return None if total is None else max(1, int(total) // int(workers))


class _Heartbeat(threading.Thread):
    """Renews the run's leases every lease/3 s, on its own store connection."""

    def __init__(self, store_path, run: RunIdentity, lease_s: float):
        super().__init__(name="kbem-lease", daemon=True)
        self.store_path, self.identity, self.lease_s = store_path, run, lease_s
        self.stop = threading.Event()

    def run(self) -> None:
        with ResultsStore(self.store_path, lease_s=self.lease_s) as store:
            while not self.stop.wait(self.lease_s / 3.0):
                try:
                    store.renew(self.identity)
                except Exception as exc:  # a missed renewal only risks duplicate work, never a loss
                    log.warning("could not renew leases: %s", exc)


def run_batch(variants, store_path, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, lease_s: float = 300.0, poll_s: float = 0.5, max_worker_deaths: int = 2,
              task_hook: str | None = None, stream=None, worker_timeout_s: float = 120.0,
              max_memory: int | None = None, units: str | None = None, repair: bool = False,
              up_axis: str | None = None, coarsen: int | None = None) -> BatchSummary:
    """Compute every variant not yet done in the store, on Dask.

    Args:
        variants: a variants TOML path, or a list of :class:`pipelines.variants.Variant`.
        store_path: the SQLite results store (created if missing).
        workers: worker processes of the local cluster (default 2), one thread each.
            Not allowed together with ``scheduler``.
        scheduler: address of a running Dask scheduler (``tcp://host:8786``) to use
            instead of a local cluster.
        progress: show a tqdm bar (done / failed / remaining, ETA) on ``stream``.
        lease_s: claim lease, s; a run renews it every lease_s/3 s. Another run
            takes over claims whose lease expired (or whose process is gone).
        poll_s: how often to look again at variants another live run is computing, s.
        max_worker_deaths: a variant that killed this many worker processes is
            stored as failed (``KilledWorker``) instead of being tried again.
        task_hook: ``"module:function"`` called on the worker with the variant id
            before each solve (fault injection, instrumentation); the module must
            be importable on the workers.
        stream: where the progress bar goes (default stderr).
        max_memory: bytes. On the local cluster, the memory all its workers may use together (default:
            the memory free when the batch starts); each solve plans within its worker's equal share, so
            that workers starting together do not each plan on the whole. With ``scheduler``, the budget
            of each solve (default: none beyond each solve's own free-memory rule).
        worker_timeout_s: stop (BatchError, results so far kept) when variants are left and no worker
            has been available for this long, s: none joined, or every worker died and none replaced it.
        units: the length unit of every mesh file's coordinates (``m, cm, mm, in, ft``; kbem batch
            ``--units``), or None: each file's declared unit, else m. As ``kbem added-mass --units``.
        repair: apply the safe repairs to every mesh file (``--repair``); a mesh that needs them fails
            without it, with its defects named, and the batch goes on.
        up_axis: ``"x"``, ``"y"`` or ``"z"``, the up axis of every mesh file's coordinates (``--up-axis``), or
            None (a COLLADA file's ``<up_axis>``, else z).
        coarsen: decimate every mesh file to about this many panels after reading it (``--coarsen``,
            `hulls.decimate.coarsen`), or None. All four are refused for generated hulls, and recorded in each
            row (``StoredResult.mesh``).

    Returns:
        :class:`BatchSummary`. Raises :class:`BatchError`, ``VariantsError`` or
        ``StoreError`` for bad input, before anything is computed.
    """
    t0 = time.perf_counter()
    if workers is not None and scheduler is not None:
        raise BatchError("give either workers (a local cluster) or scheduler (an existing cluster), not both.")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise BatchError(f"workers must be a positive integer number of processes, got {workers!r}.")
    if isinstance(lease_s, bool) or not isinstance(lease_s, (int, float)) or not (0 < lease_s < math.inf):
        raise BatchError(f"lease must be a positive, finite number of seconds (default 300), got {lease_s!r}.")
    if isinstance(poll_s, bool) or not isinstance(poll_s, (int, float)) or not (0 < poll_s < math.inf):
        raise BatchError(f"poll_s must be a positive, finite number of seconds, got {poll_s!r}.")
    if isinstance(worker_timeout_s, bool) or not isinstance(worker_timeout_s, (int, float)) or not (
            0 < worker_timeout_s < math.inf):
        raise BatchError(f"worker timeout must be a positive, finite number of seconds (default 120), got "
                         f"{worker_timeout_s!r}.")
    if max_memory is not None:
        from bem.method import memory_bytes

        max_memory = memory_bytes(max_memory, BatchError)
    if isinstance(max_worker_deaths, bool) or not isinstance(max_worker_deaths, int) or max_worker_deaths < 1:
        raise BatchError(f"max_worker_deaths must be an integer >= 1, got {max_worker_deaths!r}.")
    if task_hook is not None and (not isinstance(task_hook, str) or task_hook.count(":") != 1
                                  or not all(task_hook.split(":"))):
        raise BatchError(f"task_hook must be 'module:function', got {task_hook!r}.")
    inputs = []
    if isinstance(variants, (str, os.PathLike)):
        inputs.append(variants)
        variants = load_variants(variants)
    variants = list(variants)
    if not all(isinstance(v, Variant) for v in variants):
        raise BatchError("variants must be a variants TOML path or a list of pipelines.variants.Variant.")
    variants = _with_mesh_options(variants, units, repair, up_axis, coarsen)
    _refuse_store_on_inputs(store_path, inputs + [v.mesh_path for v in variants if v.mesh_path is not None])
    check_store(store_path)  # before the meshes are built: a wrong store path fails at once, untouched
    if scheduler is not None:
        check_scheduler(scheduler)  # before the store is opened: a wrong address leaves nothing behind

    jobs, build_failures, duplicates = _prepare(variants)
    run = RunIdentity.new()
    done = failed = skipped = 0
    with ResultsStore(store_path, lease_s=lease_s) as store:
        for key, v, result in build_failures:
            if store.record(key, v, result, run):
                failed += 1
        for key, variant in [(job.key, job.variant) for job in jobs] + duplicates:
            # (a duplicate too: a file that failed and now builds, e.g. with --repair, into another's mesh)
            store.drop_superseded_failures(key, variant)
        status = store.statuses(j.key for j in jobs)
        todo = deque(j for j in jobs if status.get(j.key) != "done")
        skipped = len(jobs) - len(todo)
        if todo:
            opts = _Options(workers, scheduler, progress, lease_s, poll_s, max_worker_deaths, task_hook, stream,
                            float(worker_timeout_s), max_memory)
            d, f, s = _compute(todo, store, run, store_path, opts, len(build_failures))
            done, failed, skipped = done + d, failed + f, skipped + s
    return BatchSummary(len(variants), done, failed, skipped, len(duplicates), time.perf_counter() - t0,
                        str(store_path))


def _with_mesh_options(variants: list[Variant], units: str | None, repair: bool,
                       up_axis: str | None = None, coarsen: int | None = None) -> list[Variant]:
    """The variants, each mesh file read in ``units``, with ``repair``, ``up_axis`` up and decimated to ``coarsen``
    panels (as kbem added-mass)."""
    from dataclasses import replace

    from pipelines.options import mesh_file_option_error

    if not isinstance(repair, bool):
        raise BatchError(f"repair must be True or False, got {repair!r}.")
    if units is None and not repair and up_axis is None and coarsen is None:
        return variants
    generated = [v.id for v in variants if v.generator is not None]
    if generated:
        if coarsen is not None and units is None and not repair and up_axis is None:
            raise BatchError(f"--coarsen decimates mesh files; the variant {generated[0]!r} is a generated hull (its "
                             "panel count is one of its parameters).")
        raise mesh_file_option_error("units" if units is not None else "repair" if repair else "up-axis")
    return [replace(v, units=units if units is not None else v.units, repair=repair or v.repair,
                    up_axis=up_axis if up_axis is not None else v.up_axis,
                    coarsen=coarsen if coarsen is not None else v.coarsen) for v in variants]


def _refuse_store_on_inputs(store_path, inputs) -> None:
    """The store (or one of its -wal/-shm/-journal files) must not be the variants file or a mesh it reads."""
    from pipelines.io import same_file, sqlite_family

    for part in sqlite_family(store_path):
        for src in inputs:
            if same_file(part, src):
                raise BatchError(f"the store {store_path} would overwrite {src}, an input of this batch; give the "
                                 "store another file name (--store RESULTS.sqlite).")


@dataclass(frozen=True)
class _Options:
    """The run_batch arguments the compute loop needs."""

    workers: int | None
    scheduler: str | None
    progress: bool
    lease_s: float
    poll_s: float
    max_worker_deaths: int
    task_hook: str | None
    stream: object
    worker_timeout_s: float = 120.0
    max_memory: int | None = None


def _compute(todo, store, run, store_path, opts: _Options, already_failed: int):
    # distributed logs its INFO chatter (scheduler/nanny start and stop) through the root logger; keep
    # only its errors while the batch runs: what matters (failures, KilledWorker) is in the store.
    import distributed  # noqa: F401  first import sets the "distributed" logger to INFO: do it before quieting it

    dlog = logging.getLogger("distributed")
    old_level = dlog.level
    dlog.setLevel(max(logging.ERROR, old_level))
    try:
        return _compute_quietly(todo, store, run, store_path, opts, already_failed)
    finally:
        dlog.setLevel(old_level)


def _compute_quietly(todo, store, run, store_path, opts: _Options, already_failed: int):
    from distributed import Client, as_completed
    from tqdm import tqdm

    workers, scheduler, lease_s, poll_s = opts.workers, opts.scheduler, opts.lease_s, opts.poll_s
    max_worker_deaths, task_hook, worker_timeout_s = opts.max_worker_deaths, opts.task_hook, opts.worker_timeout_s

    cluster = None
    if scheduler is None:
        threads_per_task = max(1, (os.cpu_count() or 1) // (workers or 2))  # local workers share the cores
        memory_per_task = worker_memory_share(opts.max_memory, workers or 2)  # ... and the memory
        cluster = _local_cluster(workers or 2, allowed_failures=0)
        try:
            client = Client(cluster, set_as_default=False, security=cluster.security)
        except BaseException:
            cluster.close()
            raise
    else:
        threads_per_task = None  # a remote worker uses its own cores
        memory_per_task = opts.max_memory
        try:
            client = Client(scheduler, set_as_default=False, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}. "
                             "Check the address, or leave --scheduler out to start a local cluster.") from None

    heartbeat = _Heartbeat(store_path, run, lease_s)
    heartbeat.start()
    bar = tqdm(total=len(todo) + already_failed, initial=already_failed, desc="kbem batch", unit="variant",
               disable=not opts.progress, file=opts.stream or sys.stderr, dynamic_ncols=True)
    done = failed = skipped = 0
    deaths: dict[str, int] = {}
    inflight: dict = {}  # future -> (job, worker address)
    waiting: list = []  # jobs another live run holds
    ac = as_completed(loop=client.loop)

    def show():
        bar.set_postfix(done=done, failed=failed + already_failed, remaining=len(todo) + len(waiting) + len(inflight),
                        refresh=False)

    def live_workers() -> dict:
        """Worker address -> threads, as the scheduler knows them."""
        try:
            return client.nthreads()
        except OSError as exc:  # CommClosedError too: the scheduler is gone
            raise BatchError(f"lost the connection to the Dask scheduler ({exc}); results received so far are "
                             "stored, rerun to finish.") from None

    def free_workers():
        threads = live_workers()
        used: dict[str, int] = {}
        for _, addr in inflight.values():
            used[addr] = used.get(addr, 0) + 1
        slots = []
        for addr, n in sorted(threads.items()):
            slots += [addr] * max(0, n - used.get(addr, 0))
        return slots

    def fill():
        nonlocal skipped
        slots = free_workers() if todo else []
        while todo and slots:
            job = todo.popleft()
            outcome = store.claim(job.key, job.variant, run)
            if outcome == "done":
                skipped += 1
                bar.update(1)
                continue
            if outcome == "busy":
                waiting.append(job)
                continue
            addr = slots.pop(0)
            future = client.submit(
                solve_task, job.variant.id, job.vertices, job.faces, job.variant.solver.rho,
                job.variant.solver.point, job.variant.solver.method, task_hook, threads_per_task, memory_per_task,
                key=f"kbem-solve-{job.key[:24]}-{run.run_id[:8]}-{deaths.get(job.key, 0)}",
                workers=[addr], allow_other_workers=True, pure=False,
            )
            inflight[future] = (job, addr)
            ac.add(future)
        show()

    def worker_died(job, addr):
        """The worker running ``job`` died: try it again, or its result is a KilledWorker failure (None)."""
        deaths[job.key] = deaths.get(job.key, 0) + 1
        if deaths[job.key] < max_worker_deaths:
            log.warning("%s: worker %s died while computing it; trying again", job.variant.id, addr)
            todo.appendleft(job)
            return None
        return {"status": "failed", "worker": addr, "error": (
            f"KilledWorker: the worker process died {deaths[job.key]} times while computing this "
            f"variant (last worker {addr}); it likely exhausts memory or crashes the interpreter.")}

    def next_result():
        """The next (future, job, addr, result) of a finished task, or None if a task's worker left the cluster.

        A task whose worker died can wait in the scheduler forever (a scheduler with allowed-failures > 0
        keeps it in the no-worker state, pinned to the dead worker, even after a new worker joins): it is
        cancelled, charged one worker death and submitted again to a live worker by `fill`.
        """
        checked = 0.0
        while not ac.has_ready():
            if time.monotonic() - checked >= _WORKER_CHECK_S:
                checked = time.monotonic()
                alive = set(live_workers())
                lost = [f for f, (_, addr) in inflight.items() if addr not in alive and f.status == "pending"]
                if lost:
                    for f in lost:
                        job, addr = inflight.pop(f)
                        f.cancel()
                        result = worker_died(job, addr)
                        if result is not None:
                            return f, job, addr, result
                    return None
            time.sleep(_RESULT_POLL_S)
        future = next(ac)
        if future not in inflight:  # a task given up above, finished or erred after all
            return None
        job, addr = inflight.pop(future)
        if future.status == "finished":
            return future, job, addr, future.result()
        if future.status == "error":
            exc = future.exception()
            if type(exc).__name__ == "KilledWorker":
                result = worker_died(job, addr)
                if result is None:
                    future.release()
                    return None
                return future, job, addr, result
            return future, job, addr, {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "worker": addr}
        raise BatchError(f"the Dask task of {job.variant.id} was {future.status} (lost the scheduler?); "
                         "results received so far are stored, rerun to finish.")

    no_workers_since = None
    try:
        fill()
        while inflight or todo or waiting:
            if not inflight:
                if todo and not waiting:  # no worker (starting, restarting after a death, or all gone)
                    no_workers_since = no_workers_since or time.monotonic()
                    if time.monotonic() - no_workers_since > worker_timeout_s:
                        raise BatchError(
                            f"no Dask worker was available for {worker_timeout_s:g} s ({len(todo)} variants "
                            "left; a worker that died is not replaced by a scheduler started with `dask "
                            "scheduler`): start workers (dask worker ADDRESS) and rerun, or leave --scheduler "
                            "out for a local cluster. Results received so far are stored; a rerun computes "
                            "only the rest."
                        )
                    time.sleep(min(poll_s, 0.2))
                else:
                    time.sleep(poll_s)
                    todo.extend(waiting)
                    waiting.clear()
                fill()
                continue
            no_workers_since = None
            got = next_result()
            if got is None:
                fill()
                continue
            future, job, addr, result = got
            future.release()
            result = {**result, "mesh": job.mesh}
            try:
                written = store.record(job.key, job.variant, result, run)
            except StoreIOError:
                raise  # a full disk, a damaged store: stop, with every result committed before kept
            except StoreError as exc:  # a result the store refuses (a non-finite tensor): stored as a failure
                written = store.record(job.key, job.variant, {"status": "failed", "error": f"StoreError: {exc}",
                                                              "worker": result.get("worker"), "mesh": job.mesh}, run)
                result = {"status": "failed"}
            if not written:
                skipped += 1
            elif result["status"] == "done":
                done += 1
            else:
                failed += 1
            show()
            bar.update(1)
            fill()
    finally:
        heartbeat.stop.set()
        bar.close()
        for future in inflight:
            future.cancel()
        try:
            store.release(run)
        except StoreIOError as exc:  # the claims left expire with the lease, or with this process
            log.info("could not release this run's claims: %s", exc)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
            heartbeat.join(timeout=5)
    return done, failed, skipped


# ------------------------------------------------------------------ command line
def batch_subparser(subparsers) -> argparse.ArgumentParser:
    """Add ``kbem batch VARIANTS.toml --store STORE`` to an argparse subparsers object."""
    from pipelines.options import add_mesh_file_arguments

    p = subparsers.add_parser(
        "batch",
        help="compute the added mass of many hull variants on Dask into a results store",
        description=(
            "Compute the 6x6 added-mass tensor of every hull variant of a variants TOML file "
            "(a generator with swept parameters, or mesh files) on a Dask cluster, and store each "
            "result in a SQLite store as soon as it arrives. A rerun skips variants already done "
            "and computes only what is missing (after a killed run, or a killed worker). Exit code 0 "
            "if every variant is done, 1 if some failed (their messages are in the store: "
            "`kbem results STORE`), 2 for bad input."
        ),
    )
    p.add_argument("variants", type=Path, help="variants TOML file ([generator] or [meshes], [solver], rho in kg/m^3, point in m)")
    p.add_argument("--store", type=Path, default=None,
                   help="SQLite results store (.sqlite, .sqlite3 or .db), created if missing (default: <variants "
                        "file>.sqlite next to it)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local Dask cluster, one thread each (default 2)")
    p.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786, instead of a local cluster")
    p.add_argument("--lease", type=float, default=300.0,
                   help="claim lease in s: another run takes over a variant whose claim is older (default 300)")
    p.add_argument("--max-worker-deaths", type=int, default=2,
                   help="a variant that killed this many worker processes is stored as failed (default 2)")
    p.add_argument("--max-memory", metavar="SIZE",
                   help="memory the batch may use, e.g. 16G (k, M, G, T: powers of 1000; KiB ... TiB: of 1024). "
                        "Local cluster: all its workers together, each solve planning within its worker's "
                        "equal share (default: the memory free at the start, shared). With --scheduler: the "
                        "budget of each solve")
    p.add_argument("--worker-timeout", type=float, default=120.0, metavar="S",
                   help="stop, keeping every result so far, when variants are left and no Dask worker has been "
                        "available for S seconds (none joined, or all died; default 120)")
    add_mesh_file_arguments(p, files="every mesh file's")
    p.add_argument("--coarsen", type=int, default=None, metavar="N",
                   help="decimate every mesh file to about N panels first (as kbem added-mass --coarsen: for meshes "
                        "too fine for the --tol ladder; recorded per result)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_batch)
    return p


def cmd_batch(args) -> int:
    """Run ``kbem batch``; prints the summary line; exit code 0 all done, 1 some failed."""
    from pipelines.cmd_added_mass import parse_memory

    if args.workers is not None and args.scheduler is not None:
        raise BatchError("--workers sets the size of a local cluster and --scheduler uses a running one: give one "
                         "of them, not both (the workers of a running cluster are started with `dask worker`).")
    if args.workers is not None and args.workers < 1:
        raise BatchError(f"--workers must be a positive number of worker processes, got {args.workers}.")
    if not (0 < args.lease < math.inf):
        raise BatchError(f"--lease must be a positive, finite number of seconds (default 300), got {args.lease:g}.")
    if args.max_worker_deaths < 1:
        raise BatchError(f"--max-worker-deaths must be 1 or more (1: a variant that kills its worker once is "
                         f"stored as failed), got {args.max_worker_deaths}.")
    store = args.store if args.store is not None else args.variants.with_suffix(".sqlite")
    if not store.exists():  # a new store; one that exists (a kbem store under any name) is checked by its contents
        from pipelines.io import STORE_SUFFIXES, check_output_suffix

        check_output_suffix(store, STORE_SUFFIXES, "--store", "the results store (SQLite)")
    summary = run_batch(args.variants, store, workers=args.workers, scheduler=args.scheduler,
                        progress=not args.no_progress, lease_s=args.lease, max_worker_deaths=args.max_worker_deaths,
                        worker_timeout_s=args.worker_timeout, max_memory=parse_memory(args.max_memory),
                        units=args.units, repair=args.repair, up_axis=args.up_axis, coarsen=args.coarsen)
    print(summary.text())
    return 1 if summary.failed else 0


def results_subparser(subparsers) -> argparse.ArgumentParser:
    """Add ``kbem results STORE`` (tables, CSV, JSON, NetCDF, sweep plots); see ``pipelines.export``."""
    from pipelines.export import results_subparser as add

    return add(subparsers)
