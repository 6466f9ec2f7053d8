"""The results store never modifies another program's SQLite file, and a full disk or a damaged store is one
``kbem: error:`` line with the fix, never a traceback, with every result committed before kept.

A full disk is SQLite's own SQLITE_FULL ("database or disk is full"), reached through ``PRAGMA
max_page_count`` on the store's connections: the same error code and code path as a full file system.
"""

import os
import re
import sqlite3

import numpy as np
import pytest

import pipelines.store as store_module
from pipelines.cli import main
from pipelines.store import ResultsStore, RunIdentity, StoreError, StoreIOError, check_store
from pipelines.variants import Variant

pytestmark = pytest.mark.filterwarnings("ignore::hulls.mesh.MeshRepairWarning")


def _variant(i):
    return Variant(id=f"v{i}", mesh_path=f"/hulls/v{i}.stl")


def _done(rng):
    a = rng.normal(size=(6, 6))
    return {"status": "done", "tensor": (a + a.T).tolist(), "raw_matrix": a.tolist(), "point": [0.0, 0.0, 0.0],
            "rho": 1025.0, "panels": 300, "asymmetry": 1e-4, "min_eigenvalue": 1.0, "method": "dense"}


def _files(folder):
    return sorted(p.name for p in folder.iterdir())


def _foreign(path, statements):
    db = sqlite3.connect(path)
    for sql in statements:
        db.execute(sql)
    db.commit()
    db.close()
    return path.read_bytes()


@pytest.mark.parametrize("statements, words", [
    # a meta table with a schema_version, as ours has, but another program's
    (["CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT)", "INSERT INTO meta VALUES ('schema_version', '1')",
      "CREATE TABLE orders (id INTEGER)"], "another program (tables meta, orders), left untouched"),
    # an SQLite file with no table at all (only its header, an application id and a user version)
    (["PRAGMA application_id = 1234", "PRAGMA user_version = 7", "VACUUM"], "has no schema version"),
])
def test_another_programs_sqlite_file_is_refused_byte_for_byte_untouched(statements, words, tmp_path, capsys):
    path = tmp_path / "app.sqlite"
    before = _foreign(path, statements)
    assert len(before) > 0 and before[18:20] == b"\x01\x01"  # rollback journal, not WAL
    for mode in ("w", "r"):
        with pytest.raises(StoreError, match=re.escape(words)):
            ResultsStore(path, mode=mode)
    with pytest.raises(StoreError, match=re.escape(words)):
        check_store(path)
    (tmp_path / "v.toml").write_text('[generator]\nname = "sphere"\n[generator.params]\npanels = 200\n')
    for argv in (["results", path], ["batch", tmp_path / "v.toml", "--store", path, "--no-progress"]):
        assert main([str(a) for a in argv]) == 2
        err = capsys.readouterr().err
        assert err.startswith("kbem: error: store") and words in err and "Traceback" not in err
    assert path.read_bytes() == before  # no tables added, not switched to WAL
    assert _files(tmp_path) == ["app.sqlite", "v.toml"]


def test_a_schema_version_that_is_not_a_number(tmp_path):
    path = tmp_path / "s.sqlite"
    ResultsStore(path).close()
    db = sqlite3.connect(path)
    db.execute("UPDATE meta SET value = 'one' WHERE name = 'schema_version'")
    db.commit()
    db.close()
    for mode in ("w", "r"):
        with pytest.raises(StoreError, match="has schema_version 'one', not a schema number"):
            ResultsStore(path, mode=mode)


@pytest.fixture
def page_limit(monkeypatch):
    """Set ``limit[0]`` to cap the pages of every store connection (SQLITE_FULL beyond it); None: no cap."""
    limit = [None]
    connect = sqlite3.connect

    def limited(*args, **kwargs):
        db = connect(*args, **kwargs)
        if limit[0] is not None:
            db.execute(f"PRAGMA max_page_count = {limit[0]}")
        return db

    monkeypatch.setattr(store_module.sqlite3, "connect", limited)
    return limit


def test_a_full_disk_when_creating_a_store_leaves_nothing(tmp_path, page_limit):
    page_limit[0] = 1
    path = tmp_path / "s.sqlite"
    with pytest.raises(StoreIOError, match=r"cannot create store .*s.sqlite: the disk is full .*nothing was "
                                           r"created. Free some space"):
        ResultsStore(path)
    assert _files(tmp_path) == []  # no 0-byte store, no temporary file
    page_limit[0] = None
    ResultsStore(path).close()  # once there is space, the store is created
    assert path.stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_full_disk_while_recording_keeps_every_committed_result(tmp_path, page_limit, rng):
    path = tmp_path / "s.sqlite"
    page_limit[0] = 8
    run = RunIdentity.new()
    stored = []
    with pytest.raises(StoreIOError) as info:
        with ResultsStore(path) as store:
            for i in range(100):
                result = _done(rng)
                store.record(f"k{i}", _variant(i), result, run)
                stored.append(result)
    assert "the disk holding store" in str(info.value) and "is full" in str(info.value)
    assert "Every result committed before is kept" in str(info.value)
    assert info.value.__cause__ is None and info.value.__suppress_context__  # one error, not a chain of four
    assert 0 < len(stored) < 100
    page_limit[0] = None
    with ResultsStore(path, mode="r") as store:
        rows = {r.key: r for r in store.results()}
    assert len(rows) == len(stored)
    for i, result in enumerate(stored):
        assert np.array_equal(rows[f"k{i}"].tensor, np.array(result["tensor"]))


def test_a_full_disk_during_a_batch_is_one_error_line(tmp_path, page_limit, capsys):
    variants = tmp_path / "v.toml"
    variants.write_text('[generator]\nname = "spheroid"\n[generator.params]\na = [1.0, 1.25, 1.5, 1.75]\n'
                        'b = 0.25\npanels = 200\n')
    store = tmp_path / "v.sqlite"
    page_limit[0] = 7  # the new store takes 6 pages: room for a claim or two, not for four results
    code = main(["batch", str(variants), "--store", str(store), "--workers", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"kbem: error: the disk holding store {store} is full")
    page_limit[0] = None
    with ResultsStore(store, mode="r") as s:  # consistent: readable, and what is done is whole
        for row in s.results(status="done"):
            assert row.tensor.shape == (6, 6)


def _damage(path):
    """Overwrite the cells of every page after the schema's (the rows, their index) with garbage."""
    size = path.stat().st_size
    with open(path, "r+b") as f:
        for page in range(3, size // 4096):
            f.seek(4096 * page + 8)
            f.write(b"\xff" * 200)


def test_a_damaged_store_is_one_error_line_with_the_recovery(tmp_path, rng, capsys):
    path = tmp_path / "s.sqlite"
    run = RunIdentity.new()
    with ResultsStore(path) as store:
        for i in range(40):
            store.record(f"k{i}", _variant(i), _done(rng), run)
    _damage(path)
    (tmp_path / "v.toml").write_text('[generator]\nname = "sphere"\n[generator.params]\npanels = 200\n')
    for argv in (["results", path], ["batch", tmp_path / "v.toml", "--store", path, "--no-progress"]):
        code = main([str(a) for a in argv])
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err, err
        assert err.startswith(f"kbem: error: store {path} is damaged (database disk image is malformed)")
        assert f"sqlite3 {path} .recover" in err


def test_two_runs_creating_one_store_at_once_share_it(tmp_path):
    import threading

    path = tmp_path / "s.sqlite"
    barrier = threading.Barrier(4)
    errors = []

    def create(i):
        barrier.wait()
        try:
            with ResultsStore(path) as store:
                store.record(f"k{i}", _variant(i), {"status": "failed", "error": f"E{i}"})
        except Exception as exc:  # noqa: BLE001  collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=create, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    with ResultsStore(path, mode="r") as store:
        assert store.counts()["failed"] == 4
    assert not [name for name in _files(tmp_path) if name.endswith(".new")]
