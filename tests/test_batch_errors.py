"""`kbem batch` bad input: a wrong scheduler, bad options, a bad store path.

Each must give exit code 2, one `kbem: error:` paragraph naming the problem and
the fix, no traceback, and leave the store as it was (not created when it did
not exist, byte for byte the same when it did). None of these tests starts a
cluster except the last one, which checks that a normal run's stderr is clean.
"""

import socket
import sqlite3
import subprocess
import sys
import threading

import pytest

import pipelines.batch as batch
from pipelines.batch import BatchError, check_scheduler, run_batch
from pipelines.cli import main
from pipelines.store import ResultsStore, RunIdentity
from pipelines.variants import SolverSettings, Variant

VARIANTS = ('rho = 1025.0\npoint = "centroid"\n[generator]\nname = "spheroid"\n'
            '[generator.params]\na = [1.0, 1.25]\nb = 0.25\npanels = 300\n')


@pytest.fixture
def toml(tmp_path):
    path = tmp_path / "v.toml"
    path.write_text(VARIANTS)
    return path


@pytest.fixture
def no_work(monkeypatch):
    """Fails the test if the batch gets as far as building meshes."""
    def boom(*_):
        raise AssertionError("the batch started building meshes before refusing its input")
    monkeypatch.setattr(batch, "_prepare", boom)


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _existing_store(path):
    v = Variant(id="kept", mesh_path="/hulls/kept.stl", solver=SolverSettings(point="centroid"))
    with ResultsStore(path) as store:
        store.record("k", v, {"status": "failed", "error": "MeshError: kept"}, RunIdentity.new())
    return path.read_bytes()


def _store_files(folder):
    return sorted(p.name for p in folder.iterdir() if ".sqlite" in p.name)


def test_unreachable_scheduler_fails_at_once_and_creates_no_store(toml, tmp_path, capsys, no_work):
    address = f"tcp://127.0.0.1:{_closed_port()}"
    store = tmp_path / "s.sqlite"
    code, out, err = run(["batch", toml, "--store", store, "--scheduler", address, "--no-progress"], capsys)
    assert code == 2 and out == ""
    assert err.startswith(f"kbem: error: the Dask scheduler at {address} is unreachable: connection refused")
    for words in ("dask scheduler", "dask worker", "leave --scheduler out", "local cluster"):
        assert words in err
    assert err.count("\n") == 1 and "Traceback" not in err  # one paragraph
    assert _store_files(tmp_path) == []


def test_unreachable_scheduler_leaves_an_existing_store_untouched(toml, tmp_path, capsys, no_work):
    store = tmp_path / "s.sqlite"
    before = _existing_store(store)
    code, _, err = run(["batch", toml, "--store", store, "--scheduler", f"tcp://127.0.0.1:{_closed_port()}",
                        "--no-progress"], capsys)
    assert code == 2 and "is unreachable" in err
    assert store.read_bytes() == before
    assert _store_files(tmp_path) == ["s.sqlite"]  # no -wal / -shm left either


def test_a_port_that_accepts_but_never_answers_times_out(toml, tmp_path, capsys, monkeypatch, no_work):
    """Another program behind the port (it accepts, never speaks): refused after the short timeout, not hung."""
    monkeypatch.setattr(batch, "SCHEDULER_TIMEOUT_S", 0.5)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    held = []
    threading.Thread(target=lambda: held.append(server.accept()), daemon=True).start()
    try:
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
        code, _, err = run(["batch", toml, "--store", tmp_path / "s.sqlite", "--scheduler", address,
                            "--no-progress"], capsys)
    finally:
        server.close()
    assert code == 2
    assert f"{address} accepts connections but did not answer as a Dask scheduler within 0.5 s" in err
    assert _store_files(tmp_path) == []


@pytest.mark.parametrize("address, words", [
    ("localhost", "the scheduler address 'localhost' is not valid (missing port number"),
    ("tpc://127.0.0.1:8786", "the scheduler address 'tpc://127.0.0.1:8786' is not valid (unknown address scheme 'tpc'"),
    ("tcp://no-such-host.invalid:8786", "host 'no-such-host.invalid' is unknown"),
    ("", "scheduler must be an address such as tcp://127.0.0.1:8786, got ''"),
])
def test_malformed_scheduler_addresses(toml, tmp_path, capsys, no_work, address, words):
    code, _, err = run(["batch", toml, "--store", tmp_path / "s.sqlite", "--scheduler", address, "--no-progress"],
                       capsys)
    assert code == 2 and words in err and "tcp://HOST:8786" in err
    assert _store_files(tmp_path) == []


def test_a_worker_address_is_not_a_scheduler():
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        check_scheduler(cluster.scheduler_address)  # the scheduler passes
        worker = next(iter(cluster.scheduler.workers))
        with pytest.raises(BatchError, match="answers, but as a Dask Worker, not a scheduler"):
            check_scheduler(worker)


@pytest.mark.parametrize("options, words", [
    (["--lease", "inf"], "--lease must be a positive, finite number of seconds (default 300), got inf"),
    (["--lease", "0"], "--lease must be a positive, finite number of seconds (default 300), got 0"),
    (["--lease", "nan"], "--lease must be a positive, finite number of seconds"),
    (["--workers", "0"], "--workers must be a positive number of worker processes, got 0"),
    (["--max-worker-deaths", "0"], "--max-worker-deaths must be 1 or more"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "give one of them, not both"),
])
def test_bad_options_name_the_option(toml, tmp_path, capsys, no_work, options, words):
    code, _, err = run(["batch", toml, "--store", tmp_path / "s.sqlite", "--no-progress", *options], capsys)
    assert code == 2 and err.startswith("kbem: error: ") and words in err
    assert _store_files(tmp_path) == []


def test_run_batch_refuses_an_infinite_lease(tmp_path):
    """An infinite lease used to crash the lease heartbeat thread (Event.wait(inf)) mid-run."""
    vs = [Variant(id="s", generator="sphere", params={"radius": 1.0, "panels": 200})]
    with pytest.raises(BatchError, match="lease must be a positive, finite number of seconds"):
        run_batch(vs, tmp_path / "s.sqlite", lease_s=float("inf"))
    with pytest.raises(BatchError, match="poll_s must be a positive, finite number"):
        run_batch(vs, tmp_path / "s.sqlite", poll_s=0)
    assert _store_files(tmp_path) == []


def test_bad_store_paths_are_refused_before_any_mesh_is_built(toml, tmp_path, capsys, no_work):
    folder = tmp_path / "afolder"
    folder.mkdir()
    code, _, err = run(["batch", toml, "--store", folder, "--no-progress"], capsys)
    assert code == 2 and f"store {folder} is a folder; give the store's file name" in err
    code, _, err = run(["batch", toml, "--store", tmp_path / "nope" / "s.sqlite", "--no-progress"], capsys)
    assert code == 2 and "folder" in err and "does not exist. Create it first" in err
    assert not (tmp_path / "nope").exists()

    # another program's SQLite database: refused, and not a byte of it changed (no tables, no WAL mode)
    other = tmp_path / "other.sqlite"
    db = sqlite3.connect(other)
    db.execute("CREATE TABLE t (x)")
    db.execute("INSERT INTO t VALUES (1)")
    db.commit()
    db.close()
    before = other.read_bytes()
    code, _, err = run(["batch", toml, "--store", other, "--no-progress"], capsys)
    assert code == 2 and "has no schema version: it was not written by `kbem batch`" in err
    assert other.read_bytes() == before

    junk = tmp_path / "junk.sqlite"
    junk.write_text("not a database\n" * 50)
    code, _, err = run(["batch", toml, "--store", junk, "--no-progress"], capsys)
    assert code == 2 and "is not a readable SQLite results store" in err
    assert junk.read_text() == "not a database\n" * 50
    assert _store_files(tmp_path) == ["junk.sqlite", "other.sqlite"]


def test_a_normal_run_prints_only_its_summary(toml, tmp_path):
    """In a fresh process (where `distributed` is first imported by the batch), no Dask log lines on stderr."""
    store = tmp_path / "s.sqlite"
    done = subprocess.run([sys.executable, "-c", "import sys; from pipelines.cli import main; sys.exit(main())",
                           "batch", str(toml), "--store", str(store), "--no-progress", "--workers", "1"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "2 variants: 2 computed, 0 failed" in done.stdout
    assert done.stderr == ""
