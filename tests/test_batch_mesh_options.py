"""kbem batch --units and --repair: mesh files read as kbem added-mass reads them, recorded in the store.

Each batch test starts one small local cluster (one worker, a few seconds); meshes have ~300 panels.
"""

import argparse
import sqlite3
import warnings

import numpy as np
import pytest
import trimesh

from bem import added_mass
from hulls.generators import generate
from hulls.mesh import load_hull
from kirchhoff.errors import InputError
from pipelines.batch import batch_subparser, run_batch
from pipelines.export import results_csv
from pipelines.store import ResultsStore, RunIdentity
from pipelines.variants import SolverSettings, Variant

pytestmark = pytest.mark.filterwarnings("ignore::hulls.mesh.MeshRepairWarning")

SOLVER = SolverSettings(method="direct", rho=1000.0, point="centroid")
SEMI_AXES = ((1.0, 0.25), (1.25, 0.3))  # two spheroids (a, b), m


def _cli(argv) -> int:
    parser = argparse.ArgumentParser(prog="kbem")
    batch_subparser(parser.add_subparsers())
    args = parser.parse_args(["batch", *map(str, argv), "--no-progress", "--workers", "1"])
    return args.func(args)


def _variants_file(folder, glob):
    toml = folder / "sweep.toml"
    toml.write_text(f'rho = 1000.0\npoint = "centroid"\n[solver]\nmethod = "direct"\n[meshes]\nglob = "{glob}"\n')
    return toml


def _direct(path):
    """The tensor of the metre mesh file, solved in this process as the batch task solves it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hull = load_hull(path)
    return added_mass(hull, rho=SOLVER.rho, point="centroid", method="direct", symmetry="auto").tensor.matrix


def test_batch_of_millimetre_files_with_units_mm_equals_the_metre_meshes(tmp_path, capsys):
    (tmp_path / "m").mkdir()
    (tmp_path / "mm").mkdir()
    for i, (a, b) in enumerate(SEMI_AXES):
        hull = generate("spheroid", a=a, b=b, panels=300)
        hull.export(tmp_path / "m" / f"h{i}.stl")
        trimesh.Trimesh(hull.vertices * 1000.0, hull.faces, process=False).export(tmp_path / "mm" / f"h{i}.stl")
    store_path = tmp_path / "mm.sqlite"
    assert _cli([_variants_file(tmp_path, "mm/*.stl"), "--store", store_path, "--units", "mm"]) == 0
    assert "2 variants: 2 computed, 0 failed" in capsys.readouterr().out
    with ResultsStore(store_path, mode="r") as store:
        rows = store.results()
    assert [r.variant_id for r in rows] == ["mm/h0.stl", "mm/h1.stl"]
    for i, row in enumerate(rows):
        reference = _direct(tmp_path / "m" / f"h{i}.stl")
        # STL stores float32: the mm and m files differ by that rounding (6e-8 relative per coordinate)
        np.testing.assert_allclose(row.tensor, reference, rtol=0, atol=1e-6 * np.abs(reference).max())
        assert row.tensor[3, 3] < row.tensor[4, 4]  # a spheroid long along x: less added mass in surge
        assert row.mesh == {"units": "--units mm", "unit_factor": 0.001, "repair": False, "up_axis": None,
                            "coarsen": None, "changes": [c for c in row.mesh["changes"] if c.startswith("merged")]}
    csv_text = results_csv(rows)
    header, first = csv_text.splitlines()[:2]
    cells = dict(zip(header.split(","), first.split(",")))
    assert cells["mesh_units"] == "--units mm" and float(cells["mesh_unit_factor"]) == 0.001


def test_repair_in_a_batch_fixes_a_duplicated_face_and_without_it_only_that_item_fails(tmp_path, capsys):
    (tmp_path / "hulls").mkdir()
    (tmp_path / "ref").mkdir()
    generate("spheroid", a=1.25, b=0.3, panels=300).export(tmp_path / "hulls" / "clean.stl")
    body = generate("spheroid", a=1.0, b=0.25, panels=300)
    body.export(tmp_path / "ref" / "body.stl")
    faces = np.vstack([body.faces, body.faces[:1]])  # face 0 stored twice
    trimesh.Trimesh(body.vertices, faces, process=False).export(tmp_path / "hulls" / "twice.stl")
    toml, store_path = _variants_file(tmp_path, "hulls/*.stl"), tmp_path / "s.sqlite"

    assert _cli([toml, "--store", store_path]) == 1  # the defect: that item fails, the other is computed
    assert "2 variants: 1 computed, 1 failed" in capsys.readouterr().out
    with ResultsStore(store_path, mode="r") as store:
        rows = {r.variant_id: r for r in store.results()}
    assert rows["hulls/clean.stl"].status == "done"
    failed = rows["hulls/twice.stl"]
    assert failed.status == "failed" and failed.tensor is None
    assert failed.error.startswith("MeshError: ")
    assert "1 duplicated face" in failed.error and "[--repair fixes this]" in failed.error
    assert failed.mesh == {"units": None, "repair": False, "up_axis": None, "coarsen": None}

    assert _cli([toml, "--store", store_path, "--repair"]) == 0
    # clean.stl: the same mesh as before (nothing to repair), the same key: not computed again
    assert "2 variants: 1 computed, 0 failed, 1 already done" in capsys.readouterr().out
    with ResultsStore(store_path, mode="r") as store:
        rows = {r.variant_id: r for r in store.results()}
        assert store.counts() == {"done": 2, "failed": 0, "running": 0}  # the old failure superseded
    repaired = rows["hulls/twice.stl"]
    assert repaired.status == "done" and repaired.mesh["repair"] is True
    assert any(c.startswith("removed 1 duplicated face") for c in repaired.mesh["changes"])
    # one copy kept: the body without the defect, so its tensor to round-off
    reference = _direct(tmp_path / "ref" / "body.stl")
    np.testing.assert_allclose(repaired.tensor, reference, rtol=0, atol=1e-9 * np.abs(reference).max())


def test_units_and_repair_refused_for_generated_hulls_before_anything_runs(tmp_path):
    spheroids = [Variant(id="s0", generator="spheroid", params={"a": 1.0, "b": 0.25, "panels": 300}, solver=SOLVER)]
    store_path = tmp_path / "s.sqlite"
    with pytest.raises(InputError, match=r"--units applies to a mesh file; a generated hull takes its sizes in m"):
        run_batch(spheroids, store_path, workers=1, progress=False, units="mm")
    with pytest.raises(InputError, match=r"--repair applies to a mesh file; a generated hull is closed and valid"):
        run_batch(spheroids, store_path, workers=1, progress=False, repair=True)
    with pytest.raises(InputError, match=r"--up-axis applies to a mesh file; a generated hull is built in kbem's z-up"):
        run_batch(spheroids, store_path, workers=1, progress=False, up_axis="y")
    assert not store_path.exists()
    with pytest.raises(InputError, match=r"up axis must be x, y or z .*got 'w'"):
        Variant(id="x", mesh_path=str(tmp_path / "x.stl"), up_axis="w")
    with pytest.raises(InputError, match=r"unknown length unit 'furlong'; expected one of m, cm, mm, in, ft"):
        Variant(id="x", mesh_path=str(tmp_path / "x.stl"), units="furlong")


def test_a_store_written_before_the_mesh_column_is_read_and_gets_it(tmp_path):
    store_path = tmp_path / "old.sqlite"
    variant = Variant(id="a.stl", mesh_path=str(tmp_path / "a.stl"), solver=SOLVER)
    with ResultsStore(store_path) as store:
        store.record("k1", variant, {"status": "failed", "error": "MeshError: old"}, RunIdentity.new())
    db = sqlite3.connect(store_path)
    db.execute("ALTER TABLE results DROP COLUMN mesh")  # as the store was before this column
    db.commit()
    db.close()
    with ResultsStore(store_path, mode="r") as store:
        assert store.get("k1").mesh is None
    with ResultsStore(store_path) as store:  # a writing run adds the column
        store.record("k2", variant, {"status": "failed", "error": "MeshError: new", "mesh": {"units": "--units mm"}})
        assert store.get("k2").mesh == {"units": "--units mm"} and store.get("k1").mesh is None


def test_batch_coarsen_decimates_every_mesh_file_and_records_it(tmp_path, capsys):
    from hulls.decimate import COARSEN_NOTE, coarsen

    (tmp_path / "m").mkdir()
    for i, (a, b) in enumerate(SEMI_AXES):
        generate("spheroid", a=a, b=b, panels=1200).export(tmp_path / "m" / f"h{i}.stl")
    store_path = tmp_path / "coarse.sqlite"
    assert _cli([_variants_file(tmp_path, "m/*.stl"), "--store", store_path, "--coarsen", "300"]) == 0
    assert "2 variants: 2 computed, 0 failed" in capsys.readouterr().out
    with ResultsStore(store_path, mode="r") as store:
        rows = store.results()
    for i, row in enumerate(rows):
        assert row.mesh["coarsen"] == 300 and row.mesh["changes"][-1].startswith(COARSEN_NOTE)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            hull = coarsen(load_hull(tmp_path / "m" / f"h{i}.stl"), 300).hull  # the decimation is deterministic
        reference = added_mass(hull, rho=SOLVER.rho, point="centroid", method="direct", symmetry="auto").tensor.matrix
        np.testing.assert_allclose(row.tensor, reference, rtol=0, atol=1e-9 * np.abs(reference).max())
    from pipelines.batch import BatchError

    with pytest.raises(BatchError, match="--coarsen decimates mesh files"):
        run_batch([Variant(id="g", generator="sphere", params={"panels": 200}, solver=SOLVER)],
                  tmp_path / "g.sqlite", coarsen=300)
