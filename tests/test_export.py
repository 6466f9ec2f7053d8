"""Exports of a results store: CSV, JSON and NetCDF read back equal the store; tables; plots."""

import argparse
import csv
import io
import json

import numpy as np
import pytest

from pipelines.batch import results_subparser
from pipelines.export import (ENTRY_UNITS, ExportError, export_results, results_csv, short_reason, sweep_plot,
                              term_index)
from pipelines.store import ResultsStore, RunIdentity, SchemaMismatchError
from pipelines.variants import SolverSettings, Variant

LABELS = ("p", "q", "r", "u", "v", "w")


@pytest.fixture
def store_path(tmp_path, rng):
    """A store with 6 done myring-like variants (2 x 3 grid), one failure and one running claim."""
    path = tmp_path / "s.sqlite"
    run = RunIdentity.new()
    solver = SolverSettings(rho=1025.0, point="centroid")
    with ResultsStore(path) as store:
        k = 0
        for d in (0.17, 0.19, 0.21):
            for theta in (20, 25):
                a = rng.normal(size=(6, 6))
                v = Variant(id=f"myring-{k:03d}", generator="ellipsoid",
                            params={"axes": [1.0, d, d], "diameter": d, "theta_deg": theta, "panels": 300},
                            solver=solver)
                store.record(f"key{k}", v, {
                    "status": "done", "tensor": (a + a.T).tolist(), "raw_matrix": a.tolist(),
                    "point": rng.normal(size=3).tolist(), "rho": 1025.0, "panels": 296 + k,
                    "asymmetry": float(rng.uniform()), "min_eigenvalue": float(rng.normal()),
                    "method": "direct", "iterations": 0, "time_assembly_s": float(rng.uniform()),
                    "time_solve_s": float(rng.uniform()), "time_total_s": 1.0 / 3.0, "worker": "w",
                    "code_version": "0.1.0"}, run)
                k += 1
        bad = Variant(id="broken.stl", mesh_path="/data/broken.stl", solver=solver)
        store.record("keybad", bad, {"status": "failed", "error": "MeshError: hull file 'broken.stl' is empty, \"quoted\", comma"}, run)
        store.claim("keyrun", Variant(id="pending.stl", mesh_path="/data/pending.stl", solver=solver), run)
        rows = store.results()
    return path, rows


def _num(text):
    return None if text == "" else float(text)


def test_term_names():
    assert term_index("M11") == (3, 3, 1.0)
    assert term_index("J23") == (1, 2, 1.0)
    assert term_index("D12") == (0, 4, 1.0)
    assert term_index("X_udot") == (3, 3, -1.0)
    assert term_index("K_pdot") == (0, 0, -1.0)
    assert term_index("N_vdot") == (2, 4, -1.0)
    with pytest.raises(ExportError, match="unknown term 'M44'.*J11..J33"):
        term_index("M44")
    assert ENTRY_UNITS[0, 0] == "kg m^2" and ENTRY_UNITS[0, 3] == "kg m" and ENTRY_UNITS[3, 0] == "kg m"
    assert ENTRY_UNITS[5, 5] == "kg"


def test_csv_round_trips_bit_exact(store_path, tmp_path):
    path, rows = store_path
    out = tmp_path / "r.csv"
    assert export_results(path, "csv", out) is None
    text = out.read_text()
    assert text == results_csv(rows)
    read = list(csv.DictReader(io.StringIO(text)))
    assert [r["key"] for r in read] == [r.key for r in rows]
    for r, c in zip(rows, read):
        assert c["status"] == r.status and c["variant_id"] == r.variant_id and c["source"] == r.source
        assert c["error"] == (r.error or "")
        if r.tensor is None:
            assert all(c[f"JJ_{a}{b}"] == "" for a in LABELS for b in LABELS)
            assert c["rho"] == "" and c["point_x"] == ""
            continue
        got = np.array([[float(c[f"JJ_{a}{b}"]) for b in LABELS] for a in LABELS])
        raw = np.array([[float(c[f"raw_{a}{b}"]) for b in LABELS] for a in LABELS])
        assert np.array_equal(got, r.tensor) and np.array_equal(raw, r.raw_matrix)
        assert np.array_equal([float(c[f"point_{x}"]) for x in "xyz"], r.point)
        assert (float(c["rho"]), int(c["panels"]), float(c["asymmetry"]), float(c["min_eigenvalue"])) == \
            (r.rho, r.panels, r.asymmetry, r.min_eigenvalue)
        assert (float(c["time_total_s"]), c["method"], int(c["iterations"])) == (r.time_total_s, r.method, r.iterations)
        assert float(c["param_diameter"]) == r.params["diameter"] and int(c["param_theta_deg"]) == r.params["theta_deg"]
        assert json.loads(c["param_axes"]) == r.params["axes"]
    by_id = {c["variant_id"]: c for c in read}
    assert by_id["broken.stl"]["param_diameter"] == ""  # a mesh-file variant has no parameters
    assert by_id["pending.stl"]["status"] == "running" and by_id["pending.stl"]["JJ_uu"] == ""
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".r.csv")]  # no temp file left


def test_json_round_trips_bit_exact(store_path, tmp_path):
    path, rows = store_path
    out = tmp_path / "r.json"
    export_results(path, "json", out)
    data = json.loads(out.read_text())
    assert data["schema_version"] == 1 and data["order"].startswith("seed (omega, v)")
    assert data["units"]["M"] == "kg" and data["units"]["J"] == "kg m^2" and data["units"]["D"] == "kg m"
    assert data["entry_units"] == ENTRY_UNITS.tolist()
    assert len(data["results"]) == len(rows) == 8
    for r, d in zip(rows, data["results"]):
        assert (d["key"], d["status"], d["error"], d["params"], d["solver"]) == (r.key, r.status, r.error, r.params, r.solver)
        if r.tensor is not None:
            assert np.array_equal(d["tensor"], r.tensor) and np.array_equal(d["raw_matrix"], r.raw_matrix)
            assert np.array_equal(d["point"], r.point) and d["rho"] == r.rho and d["panels"] == r.panels
        else:
            assert d["tensor"] is None and d["point"] is None


def test_netcdf_round_trips_with_units(store_path, tmp_path):
    import xarray as xr

    path, rows = store_path
    out = tmp_path / "r.nc"
    with pytest.raises(ExportError, match="give --out FILE.nc"):
        export_results(path, "netcdf")
    export_results(path, "netcdf", out)
    with xr.open_dataset(out, engine="netcdf4") as ds:
        ds.load()
    assert ds.tensor.dims == ("variant", "i", "j") and ds.sizes == {"variant": 8, "i": 6, "j": 6, "xyz": 3}
    assert list(ds.variant.values) == [r.key for r in rows]
    assert list(ds.i.values) == list(LABELS)
    assert ds.entry_units.values.tolist() == ENTRY_UNITS.tolist()
    assert "kg m^2" in ds.tensor.attrs["units"] and ds.rho.attrs["units"] == "kg/m^3" and ds.point.attrs["units"] == "m"
    assert ds.attrs["order"].startswith("seed (omega, v)")
    for n, r in enumerate(rows):
        assert ds.status.values[n] == r.status and ds.variant_id.values[n] == r.variant_id
        if r.tensor is not None:
            assert np.array_equal(ds.tensor.values[n], r.tensor)
            assert np.array_equal(ds.raw_matrix.values[n], r.raw_matrix)
            assert np.array_equal(ds.point.values[n], r.point)
            assert ds.rho.values[n] == r.rho and ds.panels.values[n] == r.panels
            assert ds.param_diameter.values[n] == r.params["diameter"]
            assert ds.param_axes.values[n] == json.dumps(r.params["axes"])
        else:
            assert np.isnan(ds.tensor.values[n]).all() and np.isnan(ds.param_diameter.values[n])
            assert ds.error.values[n] == (r.error or "")
    n_bad = [r.variant_id for r in rows].index("broken.stl")
    assert ds.error.values[n_bad].startswith("MeshError: ") and ds.panels.values[n_bad] == -1
    # The sweep as a 2-D array: M11 against the parameters.
    done = ds.where(ds.status == "done", drop=True)
    assert done.tensor.sel(i="u", j="u").shape == (6,)


def test_table_is_labelled_and_lists_failures(store_path):
    path, rows = store_path
    text = export_results(path, "table", full=True)
    assert "8 variants, 6 done, 1 failed, 1 running" in text
    assert "thesis order (omega, v) = p q r u v w" in text and "rho kg/m^3" in text and "point m" in text
    assert "M11 kg" in text and "J11 kg m^2" in text
    assert "  broken.stl: MeshError: hull file 'broken.stl' is empty" in text
    first = next(r for r in rows if r.status == "done")
    line = next(x for x in text.splitlines() if x.startswith(first.variant_id + " "))
    assert f"{first.tensor[3, 3]:.6g}" in line and f"{first.tensor[0, 0]:.6g}" in line
    assert text.count("rho 1025 kg/m^3:") == 6  # --full: each 6x6 with its point and rho


def test_sweep_plot_and_cli(store_path, tmp_path):
    path, rows = store_path
    png = tmp_path / "sweep.png"
    sweep_plot([r for r in rows if r.status == "done"], ["M11", "X_udot", "J22"], "diameter", png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    with pytest.raises(ExportError, match="no done variant has parameter 'length'; parameters in this store: axes, diameter"):
        sweep_plot(rows, ["M11"], "length", png)
    with pytest.raises(ExportError, match="not a number"):
        sweep_plot(rows, ["M11"], "axes", png)

    parser = argparse.ArgumentParser(prog="kbem")
    results_subparser(parser.add_subparsers())
    out = io.StringIO()
    args = parser.parse_args(["results", str(path), "--format", "csv", "--status", "failed"])
    assert args.func(args, stream=out) == 0
    assert len(list(csv.DictReader(io.StringIO(out.getvalue())))) == 1
    png2 = tmp_path / "cli.png"
    args = parser.parse_args(["results", str(path), "--out", str(tmp_path / "t.txt"), "--plot", str(png2),
                              "--term", "M22", "--param", "theta_deg"])
    assert args.func(args) == 0 and png2.exists() and "Failed:" in (tmp_path / "t.txt").read_text()
    with pytest.raises(ExportError, match="--plot needs --term"):
        parser.parse_args(["results", str(path), "--plot", str(png2)]).func(parser.parse_args(["results", str(path), "--plot", str(png2)]))
    with pytest.raises(ExportError, match="folder .* does not exist"):
        export_results(path, "csv", tmp_path / "nope" / "r.csv")


def test_export_refuses_another_schema(store_path):
    import sqlite3

    path, _ = store_path
    db = sqlite3.connect(path)
    db.execute("UPDATE meta SET value = '7' WHERE name = 'schema_version'")
    db.commit()
    db.close()
    with pytest.raises(SchemaMismatchError, match="written by schema 7, this kbem reads 1; export it with that version"):
        export_results(path, "csv")


def test_kbem_command_line_wiring(store_path, tmp_path, capsys):
    from pipelines.cli import main

    path, _ = store_path
    assert main(["results", str(path), "--status", "done"]) == 0
    assert "6 variants, 6 done, 0 failed, 0 running" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text('[generator]\nname = "sphere"\n[generator.params]\nradius = 1.0\nwidth = 2.0\n')
    assert main(["batch", str(bad), "--store", str(tmp_path / "x.sqlite"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"kbem: error: {bad}:5: field 'generator.params.width': generator 'sphere' takes no parameter 'width'" in err
    assert not (tmp_path / "x.sqlite").exists()  # nothing written for bad input
    assert main(["results", str(tmp_path / "missing.sqlite")]) == 2
    assert "not found. Run `kbem batch` first" in capsys.readouterr().err


def test_failed_rows_show_a_short_reason_in_the_default_table(store_path, tmp_path):
    path, _ = store_path
    long = "KilledWorker: the worker process died 2 times while computing this variant (last worker tcp://10.0.0.7:4242); it likely exhausts memory"
    with ResultsStore(path) as store:
        store.record("keylong", Variant(id="huge.stl", mesh_path="/data/huge.stl"),
                     {"status": "failed", "error": long + "\n  and a second line"}, RunIdentity.new())
    text = export_results(path, "table")  # no --full
    header = text.splitlines()[2]
    assert header.endswith("reason")
    broken = next(x for x in text.splitlines() if x.startswith("broken.stl "))
    assert broken.endswith("MeshError: hull file 'broken.stl' is empty, \"quoted\", comma")
    huge = next(x for x in text.splitlines() if x.startswith("huge.stl "))
    reason = huge.split("failed", 1)[1].strip()
    assert reason.startswith("KilledWorker: the worker process died 2 times") and reason.endswith("...")
    assert len(reason) <= 60 and "\n" not in reason
    assert f"  huge.stl: {long}\n  and a second line" in text  # the whole message stays below the table
    pending = next(x for x in text.splitlines() if x.startswith("pending.stl "))
    assert pending.split() == ["pending.stl", "running"]  # no reason for a row that has not failed
    assert short_reason("A: short") == "A: short"
    assert short_reason("X: " + "word " * 30) == "X: " + " ".join(["word"] * 10) + "..."
    assert len(short_reason("Y: " + "z" * 200)) == 60


def test_results_never_overwrite_the_store(store_path, tmp_path, capsys):
    from pipelines.cli import main

    path, _ = store_path
    before = path.read_bytes()
    for fmt in ("csv", "json", "table", "netcdf"):
        assert main(["results", str(path), "--format", fmt, "--out", str(path)]) == 2
        err = capsys.readouterr().err
        assert f"kbem: error: cannot write {path}: it is the results store {path}, which would be lost" in err
    assert main(["results", str(path), "--plot", str(path), "--term", "M11", "--param", "diameter"]) == 2
    assert "it is the results store" in capsys.readouterr().err
    assert main(["results", str(path), "--out", str(path) + "-wal"]) == 2
    assert "part of the results store" in capsys.readouterr().err
    assert path.read_bytes() == before
    with ResultsStore(path, mode="r") as store:
        assert store.counts() == {"done": 6, "failed": 1, "running": 1}


def test_results_outputs_are_checked_before_anything_is_written(store_path, tmp_path, capsys):
    from pipelines.cli import main

    path, _ = store_path
    out, png = tmp_path / "r.csv", tmp_path / "r.png"
    cases = [
        (["--out", out, "--plot", png, "--term", "M11", "--param", "length"],
         "no done variant has parameter 'length'; parameters in this store: axes, diameter"),
        (["--out", out, "--plot", png, "--term", "M44", "--param", "diameter"], "unknown term 'M44'"),
        (["--out", out, "--plot", tmp_path / "nope" / "r.png", "--term", "M11", "--param", "diameter"],
         "folder " + str(tmp_path / "nope") + " does not exist. Create it first"),
        (["--out", png, "--plot", png, "--term", "M11", "--param", "diameter"],
         "The same output file"),
        (["--out", tmp_path], "it is a folder. Give a file name"),
    ]
    for extra, words in cases:
        assert main(["results", str(path), "--format", "csv", *map(str, extra)]) == 2
        captured = capsys.readouterr()
        assert words in captured.err and captured.out == ""
        assert not out.exists() and not png.exists()
    # without --out the table is not printed either when the plot cannot be written
    assert main(["results", str(path), "--plot", str(tmp_path / "nope" / "r.png"), "--term", "M11",
                 "--param", "diameter"]) == 2
    assert capsys.readouterr().out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.sqlite"]


def test_table_shows_the_swept_parameters_with_units(store_path):
    from pipelines.export import param_unit, swept_params

    path, rows = store_path
    swept, fixed = swept_params(rows)
    assert swept == ["axes", "diameter", "theta_deg"] and fixed == {"panels": 300}
    assert (param_unit("diameter"), param_unit("theta_deg"), param_unit("panels"), param_unit("k")) == ("m", "deg", "", "")
    text = export_results(path, "table")
    header = next(x for x in text.splitlines() if x.startswith("variant "))
    assert "axes (m)" in header and "diameter (m)" in header and "theta_deg (deg)" in header
    assert "Same in every variant (generator parameters): panels = 300" in text
    for r in rows:
        if r.status == "done":
            line = next(x for x in text.splitlines() if x.startswith(r.variant_id + " "))
            cells = line.split()
            assert f"{r.params['diameter']:.6g}" in cells and str(r.params["theta_deg"]) in cells


def test_table_of_a_done_row_without_diagnostics(store_path):
    """A done row stored without its solver diagnostics (a hand-made or partly written row) still prints."""
    import dataclasses

    from pipelines.export import results_table

    path, rows = store_path
    first = next(r for r in rows if r.status == "done")
    bare = dataclasses.replace(first, asymmetry=None, min_eigenvalue=None, iterations=None, method=None)
    line = next(x for x in results_table([bare]).splitlines() if x.startswith(first.variant_id + " "))
    assert f"{first.tensor[3, 3]:.6g}" in line
