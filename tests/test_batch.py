"""Batch runs on a local Dask cluster: exact results, killed workers, killed runs, concurrent runs.

Each test starts its own small cluster (a few seconds); meshes have ~300 panels.
Fault injection goes through ``run_batch(task_hook="module:function")``: the
hook modules are written to a temporary folder put on ``sys.path`` before the
cluster starts, so the spawned worker processes import them too.
"""

import argparse
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections import Counter

import numpy as np
import pytest

from pipelines.batch import BatchError, _Heartbeat, batch_subparser, run_batch
from pipelines.store import ResultsStore, RunIdentity
from pipelines.variants import SolverSettings, Variant, variant_key

pytestmark = pytest.mark.filterwarnings("ignore::hulls.mesh.MeshRepairWarning")


def _spheroids(n, solver=SolverSettings(point="centroid"), prefix="s"):
    return [Variant(id=f"{prefix}{i}", generator="spheroid", params={"a": 1.0 + 0.125 * i, "b": 0.25, "panels": 300},
                    solver=solver) for i in range(n)]


def _hook_module(tmp_path, monkeypatch, name, body):
    folder = tmp_path / "hooks"
    folder.mkdir(exist_ok=True)
    (folder / f"{name}.py").write_text(textwrap.dedent(body))
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")]))
    return f"{name}:hook"


_DIRECT = textwrap.dedent("""
    import json, sys, warnings
    warnings.simplefilter("ignore")
    from bem import added_mass
    from pipelines.variants import SolverSettings, Variant
    out = []
    for spec in json.loads(sys.stdin.read()):
        solver = SolverSettings(**spec.pop("solver"))
        r = added_mass(Variant(solver=solver, **spec).build(), rho=solver.rho, point=solver.point, method=solver.method,
                       symmetry="auto")
        out.append({"tensor": r.tensor.matrix.tolist(), "raw": r.raw_matrix.tolist(), "point": r.point.tolist(),
                    "rho": r.rho, "panels": r.panels, "method": r.method, "asymmetry": r.asymmetry,
                    "min_eigenvalue": r.min_eigenvalue})
    print(json.dumps(out))
""")


def _direct_calls(variants):
    """bem.added_mass of each variant, called directly, in a process with the BLAS thread settings of a
    Dask worker (dask sets OMP/MKL/OPENBLAS_NUM_THREADS=1 before spawning workers): LU results differ in
    the last bits between one and two BLAS threads, and are bit-reproducible for a given setting."""
    import dask
    import json

    env = dict(os.environ)
    env.update({k: str(v) for k, v in dask.config.get("distributed.nanny.pre-spawn-environ").items()})
    specs = [{"id": v.id, "generator": v.generator, "params": v.params, "mesh_path": v.mesh_path,
              "solver": {"method": v.solver.method, "rho": v.solver.rho, "point": v.solver.point}} for v in variants]
    done = subprocess.run([sys.executable, "-c", _DIRECT], input=json.dumps(specs), capture_output=True, text=True,
                          env=env, timeout=120, check=True)
    return json.loads(done.stdout)


def _assert_equals_direct(row, direct):
    assert np.array_equal(row.tensor, np.array(direct["tensor"]))
    assert np.array_equal(row.raw_matrix, np.array(direct["raw"]))
    assert np.array_equal(row.point, np.array(direct["point"]))
    assert (row.rho, row.panels, row.method) == (direct["rho"], direct["panels"], direct["method"])
    assert (row.asymmetry, row.min_eigenvalue) == (direct["asymmetry"], direct["min_eigenvalue"])


def test_cli_batch_of_mesh_files_equals_direct_calls_and_records_the_broken_one(tmp_path, capsys):
    from hulls.generators import generate
    from hulls.mesh import load_hull

    hulls_dir = tmp_path / "hulls"
    hulls_dir.mkdir()
    for i, a in enumerate((1.0, 1.25, 1.5, 1.75)):
        generate("spheroid", a=a, b=0.25, panels=300).export(hulls_dir / f"h{i}.stl")
    (hulls_dir / "h4_copy.stl").write_bytes((hulls_dir / "h2.stl").read_bytes())  # same mesh: computed once
    (hulls_dir / "h5_broken.stl").write_text("solid broken\n  facet normal 0 0 1\n    outer loop\nend\n")
    toml = tmp_path / "sweep.toml"
    toml.write_text('rho = 1000.0\npoint = [0.1, 0.0, 0.0]\n[solver]\nmethod = "direct"\n[meshes]\nglob = "hulls/*.stl"\n')
    store_path = tmp_path / "sweep.sqlite"

    parser = argparse.ArgumentParser(prog="kbem")
    batch_subparser(parser.add_subparsers())
    args = parser.parse_args(["batch", str(toml), "--store", str(store_path), "--no-progress", "--workers", "2"])
    assert args.func(args) == 1  # one variant failed
    out = capsys.readouterr().out
    assert "6 variants: 4 computed, 1 failed, 0 already done, 1 duplicates" in out

    solver = SolverSettings(method="direct", rho=1000.0, point=(0.1, 0.0, 0.0))
    with ResultsStore(store_path, mode="r") as store:
        rows = store.results()
        assert store.counts() == {"done": 4, "failed": 1, "running": 0}
    assert [r.variant_id for r in rows] == ["hulls/h0.stl", "hulls/h1.stl", "hulls/h2.stl", "hulls/h3.stl", "hulls/h5_broken.stl"]
    direct = _direct_calls([Variant(id=r.variant_id, mesh_path=str(tmp_path / r.variant_id), solver=solver) for r in rows[:4]])
    for row, ref in zip(rows[:4], direct):
        hull = load_hull(tmp_path / row.variant_id)
        assert row.key == variant_key(hull.vertices, hull.faces, solver)
        assert row.status == "done" and row.error is None and row.attempts == 1
        _assert_equals_direct(row, ref)
    broken = rows[4]
    assert broken.status == "failed" and broken.tensor is None
    assert broken.error.startswith("MeshError: ") and "h5_broken.stl" in broken.error

    # A rerun computes nothing new, and tries the broken file again.
    args = parser.parse_args(["batch", str(toml), "--store", str(store_path), "--no-progress"])
    assert args.func(args) == 1
    assert "6 variants: 0 computed, 1 failed, 4 already done, 1 duplicates" in capsys.readouterr().out
    with ResultsStore(store_path, mode="r") as store:
        assert store.counts() == {"done": 4, "failed": 1, "running": 0}

    # The broken file fixed: computed, and its old failure gone.
    generate("spheroid", a=2.0, b=0.25, panels=300).export(hulls_dir / "h5_broken.stl")
    assert args.func(args) == 0
    assert "6 variants: 1 computed, 0 failed, 4 already done, 1 duplicates" in capsys.readouterr().out
    with ResultsStore(store_path, mode="r") as store:
        assert store.counts() == {"done": 5, "failed": 0, "running": 0}
        assert [r.variant_id for r in store.results()][-1] == "hulls/h5_broken.stl"


def test_killed_workers_retry_once_then_record_killedworker(tmp_path, monkeypatch):
    hook = _hook_module(tmp_path, monkeypatch, "kbem_kill_hook", f"""
        import os
        MARKER = {str(tmp_path / "once.marker")!r}

        def hook(variant_id):
            if variant_id == "always":
                os._exit(13)  # kills its worker process every time
            if variant_id == "once":
                try:
                    fd = os.open(MARKER, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    return  # second attempt: compute normally
                os.close(fd)
                os._exit(13)
    """)
    solver = SolverSettings(point="centroid")
    vs = _spheroids(2, solver)
    vs += [Variant(id="once", generator="spheroid", params={"a": 2.0, "b": 0.25, "panels": 300}, solver=solver),
           Variant(id="always", generator="spheroid", params={"a": 2.25, "b": 0.25, "panels": 300}, solver=solver)]
    summary = run_batch(vs, tmp_path / "s.sqlite", workers=2, progress=False, task_hook=hook, max_worker_deaths=2)
    assert (summary.total, summary.done, summary.failed, summary.skipped) == (4, 3, 1, 0)
    with ResultsStore(tmp_path / "s.sqlite", mode="r") as store:
        rows = {r.variant_id: r for r in store.results()}
    assert sorted(rows) == ["always", "once", "s0", "s1"]
    assert rows["always"].status == "failed"
    assert rows["always"].error.startswith("KilledWorker: the worker process died 2 times while computing this variant")
    for vid in ("once", "s0", "s1"):
        assert rows[vid].status == "done"
    direct = _direct_calls(vs[:3])
    for v, ref in zip(vs[:3], direct):
        _assert_equals_direct(rows[v.id], ref)


def test_killed_run_loses_nothing_and_a_rerun_finishes(tmp_path, monkeypatch):
    hook = _hook_module(tmp_path, monkeypatch, "kbem_slow_hook", """
        import time

        def hook(variant_id):
            time.sleep(0.6)
    """)
    store_path = tmp_path / "s.sqlite"
    script = textwrap.dedent(f"""
        from pipelines.batch import run_batch
        from pipelines.variants import SolverSettings, Variant
        if __name__ == "__main__":
            vs = [Variant(id=f"s{{i}}", generator="spheroid", params={{"a": 1.0 + 0.125 * i, "b": 0.25, "panels": 300}},
                          solver=SolverSettings(point="centroid")) for i in range(6)]
            run_batch(vs, {str(store_path)!r}, workers=2, progress=False, task_hook={hook!r})
    """)
    (tmp_path / "driver.py").write_text(script)
    proc = subprocess.Popen([sys.executable, str(tmp_path / "driver.py")], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        first = 0
        while time.monotonic() < deadline and proc.poll() is None:
            if store_path.exists():
                try:
                    with ResultsStore(store_path, mode="r") as store:
                        first = store.counts()["done"]
                except Exception:
                    first = 0  # the driver is still creating the store
            if first:
                break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker processes
        proc.wait()
    with ResultsStore(store_path, mode="r") as store:
        before = {r.key: r for r in store.results()}
    n_done = sum(r.status == "done" for r in before.values())
    assert 1 <= n_done < 6, "the run must be killed mid-batch"
    assert any(r.status == "running" for r in before.values())  # claims of the killed run

    summary = run_batch(_spheroids(6), store_path, workers=2, progress=False)
    assert (summary.done, summary.failed, summary.skipped) == (6 - n_done, 0, n_done)
    with ResultsStore(store_path, mode="r") as store:
        rows = store.results()
    assert sorted(r.variant_id for r in rows) == [f"s{i}" for i in range(6)]  # each exactly once
    assert all(r.status == "done" for r in rows)
    for r in rows:  # results stored before the kill are untouched
        if r.key in before and before[r.key].status == "done":
            assert r.finished_at == before[r.key].finished_at
            assert np.array_equal(r.tensor, before[r.key].tensor)


def test_two_concurrent_runs_on_one_store_compute_each_variant_once(tmp_path, monkeypatch):
    from distributed import LocalCluster

    log = tmp_path / "calls.log"
    hook = _hook_module(tmp_path, monkeypatch, "kbem_log_hook", f"""
        import os, time

        def hook(variant_id):
            fd = os.open({str(log)!r}, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
            os.write(fd, (variant_id + "\\n").encode())
            os.close(fd)
            time.sleep(0.2)
    """)
    vs = _spheroids(8)
    store_path = tmp_path / "s.sqlite"
    summaries = {}
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster:
        def go(name):
            summaries[name] = run_batch(vs, store_path, scheduler=cluster.scheduler_address, progress=False,
                                        task_hook=hook, poll_s=0.1)

        threads = [threading.Thread(target=go, args=(n,)) for n in ("a", "b")]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
    a, b = summaries["a"], summaries["b"]
    assert a.done + b.done == 8 and a.skipped + b.skipped == 8 and a.failed + b.failed == 0
    assert Counter(log.read_text().split()) == Counter({v.id: 1 for v in vs})
    with ResultsStore(store_path, mode="r") as store:
        assert store.counts() == {"done": 8, "failed": 0, "running": 0}
        assert sorted(r.variant_id for r in store.results()) == sorted(v.id for v in vs)


def test_bad_arguments_are_refused_before_anything_runs(tmp_path):
    vs = _spheroids(1)
    store = tmp_path / "s.sqlite"
    with pytest.raises(BatchError, match="either workers .* or scheduler"):
        run_batch(vs, store, workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(BatchError, match="workers must be a positive integer number of processes, got 0"):
        run_batch(vs, store, workers=0)
    with pytest.raises(BatchError, match="task_hook must be 'module:function', got 'nohook'"):
        run_batch(vs, store, task_hook="nohook")
    with pytest.raises(BatchError, match="list of pipelines.variants.Variant"):
        run_batch(["a.stl"], store)
    assert not store.exists()


def test_heartbeat_renews_the_leases_of_its_run(tmp_path):
    run = RunIdentity.new()
    with ResultsStore(tmp_path / "s.sqlite", lease_s=0.3) as store:
        store.claim("k", Variant(id="x", mesh_path="/x.stl"), run)
        first = store._db.execute("SELECT lease_until FROM results").fetchone()[0]
        beat = _Heartbeat(tmp_path / "s.sqlite", run, 0.3)
        beat.start()
        time.sleep(0.45)
        beat.stop.set()
        beat.join(timeout=5)
        renewed = store._db.execute("SELECT lease_until FROM results").fetchone()[0]
    assert renewed > first + 0.05
