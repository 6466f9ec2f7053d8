"""`kbem batch --scheduler` when the only worker dies in the middle of a task.

A real ``dask scheduler`` and ``dask worker`` on 127.0.0.1, started and stopped by each test. A scheduler
started this way retries a task whose worker died (allowed-failures 3) and kept it in the no-worker state
pinned to the dead worker, even after a new worker joined: the batch waited forever. Now the driver sees
the worker leave, charges the task one death and submits it again to a live worker; with no worker at all
it stops after --worker-timeout with every result so far stored.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pipelines.batch import BatchError, run_batch
from pipelines.store import ResultsStore
from pipelines.variants import SolverSettings, Variant

pytestmark = pytest.mark.filterwarnings("ignore::hulls.mesh.MeshRepairWarning")

REPO = Path(__file__).resolve().parents[1]


def _spheroids(n):
    return [Variant(id=f"s{i}", generator="spheroid", params={"a": 1.0 + 0.125 * i, "b": 0.25, "panels": 200},
                    solver=SolverSettings(point="centroid")) for i in range(n)]


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    """Start a scheduler; ``start_worker(nanny)`` starts a one-thread worker. All stopped at the end."""
    hooks = tmp_path / "hooks"
    hooks.mkdir()
    marker = tmp_path / "killed"
    (hooks / "kbem_die_once.py").write_text(textwrap.dedent(f"""
        import os, signal, pathlib
        MARK = pathlib.Path({str(marker)!r})
        def hook(variant_id):
            if variant_id == "s1" and not MARK.exists():
                MARK.write_text(str(os.getpid()))
                os.kill(os.getpid(), signal.SIGKILL)
    """))
    (hooks / "kbem_kill_scheduler.py").write_text(textwrap.dedent(f"""
        import os, signal, time, pathlib
        PID = pathlib.Path({str(tmp_path / "scheduler.pid")!r})
        def hook(variant_id):
            if variant_id == "s1":
                os.kill(int(PID.read_text()), signal.SIGKILL)
                time.sleep(30)
    """))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(hooks), str(REPO), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.syspath_prepend(str(hooks))
    procs = []

    def start(*args):
        proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_" + args[0], *args[1:]], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        procs.append(proc)
        return proc

    scheduler_file = tmp_path / "scheduler.json"
    scheduler = start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                      str(scheduler_file))
    (tmp_path / "scheduler.pid").write_text(str(scheduler.pid))
    deadline = time.monotonic() + 60
    while not scheduler_file.exists() or not scheduler_file.read_text().strip():
        assert time.monotonic() < deadline, "dask scheduler did not start"
        time.sleep(0.1)
    address = json.loads(scheduler_file.read_text())["address"]

    def start_worker(nanny: bool):
        return start("worker", address, "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1",
                     "--nanny" if nanny else "--no-nanny")

    yield address, start_worker, marker
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


def _batch(*args, **kwargs):
    """run_batch on a thread: a hang fails the test after 120 s instead of blocking the suite."""
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(1)
    try:
        return pool.submit(run_batch, *args, **kwargs).result(timeout=120)
    finally:
        pool.shutdown(wait=False)


def _rows(store):
    with ResultsStore(store, mode="r") as s:
        return {r.variant_id: r for r in s.results()}


def test_a_worker_restarted_by_its_nanny_takes_over_the_task_of_the_dead_one(cluster, tmp_path):
    address, start_worker, marker = cluster
    start_worker(nanny=True)
    store = tmp_path / "s.sqlite"
    summary = _batch(_spheroids(3), store, scheduler=address, progress=False, task_hook="kbem_die_once:hook",
                        worker_timeout_s=60.0)
    assert marker.exists()  # the worker really died in the middle of s1
    assert (summary.done, summary.failed) == (3, 0)
    rows = _rows(store)
    assert {k: r.status for k, r in rows.items()} == {"s0": "done", "s1": "done", "s2": "done"}
    assert rows["s1"].attempts == 2  # the try its worker died in, and the retry


def test_the_only_worker_dies_and_none_joins_the_batch_stops_keeping_what_was_done(cluster, tmp_path):
    address, start_worker, marker = cluster
    start_worker(nanny=False)
    store = tmp_path / "s.sqlite"
    t0 = time.monotonic()
    with pytest.raises(BatchError, match=r"no Dask worker was available for 2 s .*Results received so far are "
                                         r"stored; a rerun computes only the rest"):
        _batch(_spheroids(3), store, scheduler=address, progress=False, task_hook="kbem_die_once:hook",
               worker_timeout_s=2.0)
    assert marker.exists()
    assert time.monotonic() - t0 < 60  # it stopped, it did not hang
    rows = _rows(store)
    assert rows["s0"].status == "done"  # computed before the death, kept
    assert "s1" not in rows and "s2" not in rows  # their claims were released

    start_worker(nanny=False)  # a rerun with a worker computes only the rest
    summary = _batch(_spheroids(3), store, scheduler=address, progress=False, worker_timeout_s=60.0)
    assert (summary.done, summary.skipped, summary.failed) == (2, 1, 0)


def test_a_dead_scheduler_stops_the_batch_with_what_was_done_kept(cluster, tmp_path):
    address, start_worker, _ = cluster
    start_worker(nanny=False)
    store = tmp_path / "s.sqlite"
    with pytest.raises(BatchError, match=r"(lost the connection to the Dask scheduler|lost the scheduler).*"
                                         r"results received so far are stored, rerun to finish"):
        _batch(_spheroids(3), store, scheduler=address, progress=False, task_hook="kbem_kill_scheduler:hook",
               worker_timeout_s=60.0)
    rows = _rows(store)
    assert rows["s0"].status == "done" and "s1" not in rows and "s2" not in rows
