"""The SQLite results store: exact round trip, claims, leases, schema versions."""

import json
import sqlite3
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pipelines.store import ResultsStore, RunIdentity, SchemaMismatchError, StoreError, check_store
from pipelines.variants import SCHEMA_VERSION, SolverSettings, Variant


def _variant(i=0, rho=1025.0):
    return Variant(id=f"v{i}", mesh_path=f"/hulls/v{i}.stl", solver=SolverSettings(rho=rho, point="centroid"))


def _done(rng, **extra):
    a = rng.normal(size=(6, 6))
    out = {
        "status": "done",
        "tensor": (a + a.T).tolist(),
        "raw_matrix": a.tolist(),
        "point": rng.normal(size=3).tolist(),
        "rho": 1025.0,
        "panels": 320,
        "asymmetry": 1.25e-4,
        "min_eigenvalue": -3.5e-3,
        "method": "dense",
        "iterations": None,
        "time_assembly_s": 0.125,
        "time_solve_s": 0.0625,
        "time_total_s": 0.25,
        "worker": "tcp://127.0.0.1:1",
        "code_version": "9.9.9",
    }
    out.update(extra)
    return out


def test_done_result_round_trips_bit_exact(tmp_path, rng):
    run = RunIdentity.new()
    v = _variant()
    result = _done(rng, iterations=7)
    with ResultsStore(tmp_path / "s.sqlite") as store:
        assert store.claim("k0", v, run) == "claimed"
        assert store.get("k0").status == "running"
        assert store.record("k0", v, result, run) is True
    with ResultsStore(tmp_path / "s.sqlite", mode="r") as store:
        row = store.get("k0")
    assert row.status == "done" and row.error is None
    assert np.array_equal(row.tensor, np.array(result["tensor"]))
    assert np.array_equal(row.raw_matrix, np.array(result["raw_matrix"]))
    assert np.array_equal(row.point, np.array(result["point"]))
    assert (row.rho, row.panels, row.asymmetry, row.min_eigenvalue) == (1025.0, 320, 1.25e-4, -3.5e-3)
    assert (row.method, row.iterations, row.code_version, row.worker) == ("dense", 7, "9.9.9", "tcp://127.0.0.1:1")
    assert (row.time_assembly_s, row.time_solve_s, row.time_total_s) == (0.125, 0.0625, 0.25)
    assert row.variant_id == "v0" and row.source == "/hulls/v0.stl" and row.params == {}
    assert row.solver == {"method": "auto", "rho": 1025.0, "point": "centroid"}
    assert row.run_id == run.run_id and row.attempts == 1 and row.finished_at is not None


def test_failed_row_holds_its_message_and_a_done_row_is_never_overwritten(tmp_path, rng):
    run = RunIdentity.new()
    with ResultsStore(tmp_path / "s.sqlite") as store:
        store.record("bad", _variant(1), {"status": "failed", "error": "MeshError: hull file 'x.stl' is empty"}, run)
        first = _done(rng)
        store.record("good", _variant(2), first, run)
        assert store.record("good", _variant(2), _done(rng), run) is False
        assert store.record("good", _variant(2), {"status": "failed", "error": "late"}, run) is False
        bad, good = store.get("bad"), store.get("good")
        assert store.counts() == {"done": 1, "failed": 1, "running": 0}
    assert bad.status == "failed" and bad.error == "MeshError: hull file 'x.stl' is empty" and bad.tensor is None
    assert np.array_equal(good.tensor, np.array(first["tensor"]))


def test_invalid_results_are_refused(tmp_path, rng):
    with ResultsStore(tmp_path / "s.sqlite") as store:
        with pytest.raises(StoreError, match=r"'tensor' must have shape \(6, 6\), got \(5, 6\)"):
            store.record("k", _variant(), _done(rng, tensor=np.zeros((5, 6)).tolist()))
        bad = np.zeros((6, 6))
        bad[1, 2] = np.nan
        with pytest.raises(StoreError, match="NaN or inf"):
            store.record("k", _variant(), _done(rng, raw_matrix=bad.tolist()))
        with pytest.raises(StoreError, match="must carry its error message"):
            store.record("k", _variant(), {"status": "failed"})
        assert store.statuses() == {}


def test_claims_live_stale_and_dead(tmp_path):
    me, other = RunIdentity.new(), RunIdentity.new()
    with ResultsStore(tmp_path / "s.sqlite", lease_s=60.0) as store:
        assert store.claim("k", _variant(), me) == "claimed"
        # Another run in a live process (this one) with an unexpired lease: busy.
        assert store.claim("k", _variant(), other) == "busy"
        assert store.claim("k", _variant(), me) == "claimed"  # own claim: taken again
        # Expired lease: reclaimable.
        store._db.execute("UPDATE results SET lease_until = 0 WHERE key = 'k'")
        assert store.claim("k", _variant(), other) == "claimed"
        assert store.get("k").run_id == other.run_id and store.get("k").attempts == 3
        # A claim of a process that no longer exists (same host): reclaimable at once.
        proc = subprocess.Popen([sys.executable, "-c", "pass"])
        proc.wait()
        dead = RunIdentity("dead-run", me.host, proc.pid)
        assert store.claim("k2", _variant(2), dead) == "claimed"
        assert store.claim("k2", _variant(2), me) == "claimed"
        store.record("k2", _variant(2), {"status": "failed", "error": "X: y"}, me)
        # A failed row is claimed again by a rerun; done rows are not.
        assert store.claim("k2", _variant(2), other) == "claimed"
        assert store.get("k2").error == "X: y"
        store.record("k3", _variant(3), {"status": "failed", "error": "Z"}, me)
        store._db.execute("UPDATE results SET status = 'done' WHERE key = 'k3'")
        assert store.claim("k3", _variant(3), other) == "done"


def test_renew_and_release(tmp_path):
    me = RunIdentity.new()
    with ResultsStore(tmp_path / "s.sqlite", lease_s=30.0) as store:
        store.claim("fresh", _variant(1), me)
        store.record("was_failed", _variant(2), {"status": "failed", "error": "KilledWorker: boom"}, me)
        store.claim("was_failed", _variant(2), me)
        store._db.execute("UPDATE results SET lease_until = 1")
        assert store.renew(me) == 2
        leases = [r[0] for r in store._db.execute("SELECT lease_until FROM results").fetchall()]
        assert all(x > 1e9 for x in leases)
        assert store.release(me) == 2
        assert store.statuses() == {"was_failed": "failed"}
        assert store.get("was_failed").error == "KilledWorker: boom"


def test_wal_mode_and_meta(tmp_path):
    with ResultsStore(tmp_path / "s.sqlite") as store:
        assert store._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        meta = store.meta()
    assert meta["schema_version"] == str(SCHEMA_VERSION)
    assert meta["created_by"].startswith("kirchhoff-bem ")


def test_store_of_another_schema_is_refused_with_the_fix(tmp_path):
    path = tmp_path / "old.sqlite"
    ResultsStore(path).close()
    db = sqlite3.connect(path)
    db.execute("UPDATE meta SET value = '99' WHERE name = 'schema_version'")
    db.commit()
    db.close()
    expected = (f"store {path} was written by schema 99, this kbem reads {SCHEMA_VERSION}; "
                "export it with that version or start a new store.")
    with pytest.raises(SchemaMismatchError) as info:
        ResultsStore(path, mode="r")
    assert str(info.value) == expected
    with pytest.raises(SchemaMismatchError, match="written by schema 99, this kbem writes 1;"):
        ResultsStore(path, mode="w")


def test_not_a_store_and_missing_store(tmp_path):
    junk = tmp_path / "junk.sqlite"
    junk.write_text("this is not sqlite\n" * 100)
    with pytest.raises(StoreError, match="is not a readable SQLite results store"):
        ResultsStore(junk)
    with pytest.raises(StoreError, match="not found. Run `kbem batch` first"):
        ResultsStore(tmp_path / "missing.sqlite", mode="r")
    other = tmp_path / "other.sqlite"
    db = sqlite3.connect(other)
    db.execute("CREATE TABLE t (x)")
    db.commit()
    db.close()
    with pytest.raises(StoreError, match="has no schema version"):
        ResultsStore(other, mode="r")
    with pytest.raises(StoreError, match="read-only"):
        with ResultsStore(tmp_path / "s.sqlite"):
            pass
        ResultsStore(tmp_path / "s.sqlite", mode="r").claim("k", _variant(), RunIdentity.new())


def test_concurrent_claims_from_two_processes_never_overlap(tmp_path):
    """Two processes race to claim the same 200 keys: each key goes to exactly one of them."""
    path = tmp_path / "race.sqlite"
    ResultsStore(path).close()
    go = tmp_path / "go"
    # Each process claims, prints, then stays alive until its stdin closes, so
    # that its claims are live for the other one (a dead process's are not).
    script = textwrap.dedent(f"""
        import json, os, sys, time
        from pipelines.store import ResultsStore, RunIdentity
        from pipelines.variants import Variant
        run = RunIdentity.new()
        got = []
        with ResultsStore({str(path)!r}) as store:
            while not os.path.exists({str(go)!r}):
                time.sleep(0.005)
            for i in range(200):
                v = Variant(id=f"v{{i}}", mesh_path="/m.stl")
                if store.claim(f"k{{i}}", v, run) == "claimed":
                    got.append(i)
            print(json.dumps(got), flush=True)
            sys.stdin.read()
    """)
    procs = [subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    go.write_text("")
    outs = [json.loads(p.stdout.readline()) for p in procs]
    for p in procs:
        p.communicate(timeout=60)
    assert all(p.returncode == 0 for p in procs)
    a, b = set(outs[0]), set(outs[1])
    assert not (a & b)
    assert a | b == set(range(200))
    with ResultsStore(path, mode="r") as store:
        assert store.counts() == {"done": 0, "failed": 0, "running": 200}


def test_a_fixed_variant_drops_its_old_failure_only(tmp_path, rng):
    run = RunIdentity.new()
    v, other = _variant(1), _variant(2)
    with ResultsStore(tmp_path / "s.sqlite") as store:
        store.record("old-bytes", v, {"status": "failed", "error": "MeshError: not a mesh"}, run)
        store.record("other", other, {"status": "failed", "error": "MeshError: empty"}, run)
        store.record("same-source-other-rho", _variant(1, rho=1000.0), {"status": "failed", "error": "E: x"}, run)
        assert store.drop_superseded_failures("new-mesh", v) == 1
        assert store.drop_superseded_failures("new-mesh", v) == 0
        assert sorted(store.statuses()) == ["other", "same-source-other-rho"]


def test_another_programs_database_is_refused_untouched(tmp_path):
    """Opening for writing used to add our tables (and WAL mode) to any SQLite file and then use it."""
    other = tmp_path / "app.sqlite"
    db = sqlite3.connect(other)
    db.execute("CREATE TABLE t (x)")
    db.execute("INSERT INTO t VALUES (1)")
    db.commit()
    db.close()
    before = other.read_bytes()
    for mode in ("w", "r"):
        with pytest.raises(StoreError, match="has no schema version: it was not written by `kbem batch`"):
            ResultsStore(other, mode=mode)
        with pytest.raises(StoreError, match="has no schema version"):
            check_store(other)
    assert other.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["app.sqlite"]


def test_check_store_refuses_what_writing_would_refuse_and_writes_nothing(tmp_path):
    check_store(tmp_path / "new.sqlite")  # a new file is fine, and is not created
    assert not (tmp_path / "new.sqlite").exists()
    with pytest.raises(StoreError, match="is a folder; give the store's file name"):
        check_store(tmp_path)
    with pytest.raises(StoreError, match="is a folder"):
        ResultsStore(tmp_path, mode="r")
    with pytest.raises(StoreError, match="folder .*missing does not exist. Create it first"):
        check_store(tmp_path / "missing" / "s.sqlite")
    old = tmp_path / "old.sqlite"
    ResultsStore(old).close()
    db = sqlite3.connect(old)
    db.execute("UPDATE meta SET value = '99' WHERE name = 'schema_version'")
    db.commit()
    db.close()
    with pytest.raises(SchemaMismatchError, match="written by schema 99, this kbem writes 1"):
        check_store(old)
    check_store(tmp_path / "fresh.sqlite")
    ResultsStore(tmp_path / "fresh.sqlite").close()
    check_store(tmp_path / "fresh.sqlite")  # an existing store of this schema passes
