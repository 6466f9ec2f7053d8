"""Leftovers of QA round 4 (QA round 5): each test reproduces one problem.

- `kbem export STORE --to mss` (or uuv-simulator, pvs, modelica: targets whose default point is the volume
  centroid) of a `kbem batch` store, or of its `kbem results --format json` export, stopped with "does not give
  the hull's volume centroid; pass the point as --point X,Y,Z", even for a variant solved about its centroid;
  the `kbem added-mass --json` path takes the hull's centroid. The store now gives it: the stored point of a
  variant solved about "centroid", else the centroid of the hull rebuilt from the row (its generator or mesh
  file), used only when the rebuilt mesh has the row's variant key; when it cannot, the error says why and names
  --point X,Y,Z and --point as-computed.
"""

import warnings

import numpy as np
import trimesh

import hulls
from pipelines.cli import main


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


# ------------------------------------------------------------------ 1. store exports to centroid targets
def _store_row(store, variant):
    """Compute ``variant`` as a batch worker does (pipelines.batch.solve_task, without the cluster) and record it."""
    from pipelines.batch import solve_task
    from pipelines.store import ResultsStore, RunIdentity
    from pipelines.variants import variant_key

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hull, mesh = variant.read()
    result = solve_task(variant.id, hull.vertices, hull.faces, variant.solver.rho, variant.solver.point,
                        variant.solver.method)
    assert result["status"] == "done", result.get("error")
    result["mesh"] = mesh
    with ResultsStore(store) as s:
        s.record(variant_key(hull.vertices, hull.faces, variant.solver), variant, result, RunIdentity.new())
    return hull


def _offset_ellipsoid_file(tmp_path):
    """An ellipsoid mesh file whose volume centroid is well away from its origin."""
    h = hulls.ellipsoid((2.0, 1.0, 1.0), 200)
    path = tmp_path / "offset.stl"
    trimesh.Trimesh(h.vertices + np.array([0.4, -0.1, 0.2]), h.faces, process=False).export(path)
    return path


def _mat(path):
    from scipy.io import loadmat

    return loadmat(path)["MA"]


def test_store_export_to_a_centroid_target_takes_the_stored_hulls_centroid(tmp_path, capsys):
    from pipelines.variants import SolverSettings, Variant

    mesh = _offset_ellipsoid_file(tmp_path)
    store = tmp_path / "s.sqlite"
    hull = _store_row(store, Variant(id="offset", mesh_path=str(mesh), solver=SolverSettings()))  # about (0, 0, 0)
    centroid = hull.volume_centroid
    assert np.linalg.norm(centroid) > 0.4   # the default point makes a difference
    explicit = tmp_path / "explicit.mat"
    code, out, _ = run(["export", store, "--to", "mss", "--point", ",".join(repr(float(x)) for x in centroid),
                        "--out", explicit], capsys)
    assert code == 0
    for source in (store, "json"):
        if source == "json":   # `kbem results --format json`: the same row, read from its JSON export
            source = tmp_path / "s.json"
            assert run(["results", store, "--format", "json", "--out", source], capsys)[0] == 0
        out_file = tmp_path / f"default-{source.suffix[1:]}.mat"
        code, out, err = run(["export", source, "--to", "mss", "--out", out_file], capsys)
        assert code == 0, err
        assert "point       the volume centroid (centre of buoyancy)" in out
        np.testing.assert_array_equal(_mat(out_file), _mat(explicit))
    # the other centroid targets too (their default point is the same)
    for target, suffix in (("uuv-simulator", ".xacro"), ("pvs", ".py"), ("modelica", ".mo")):
        assert run(["export", store, "--to", target, "--out", tmp_path / f"t{suffix}"], capsys)[0] == 0


def test_store_export_of_a_variant_solved_about_its_centroid_needs_no_hull(tmp_path, capsys):
    """Solved about "centroid": the stored point is the centroid; the mesh file is not read again (it may be gone)."""
    from pipelines.variants import SolverSettings, Variant

    mesh = _offset_ellipsoid_file(tmp_path)
    store = tmp_path / "c.sqlite"
    hull = _store_row(store, Variant(id="offset", mesh_path=str(mesh), solver=SolverSettings(point="centroid")))
    mesh.unlink()
    code, out, err = run(["export", store, "--to", "pvs", "--out", tmp_path / "ma.py"], capsys)
    assert code == 0, err
    from pipelines.simulators import format_point

    assert f"the volume centroid (centre of buoyancy): {format_point(hull.volume_centroid)} m" in out


def test_store_export_whose_hull_cannot_be_rebuilt_names_the_option_to_pass(tmp_path, capsys):
    from pipelines.variants import SolverSettings, Variant

    mesh = _offset_ellipsoid_file(tmp_path)
    store = tmp_path / "s.sqlite"
    _store_row(store, Variant(id="offset", mesh_path=str(mesh), solver=SolverSettings()))
    out_file = tmp_path / "m.m"
    # the file changed since the batch: its centroid is not the solved hull's
    other = hulls.ellipsoid((2.0, 1.0, 0.5), 200)
    trimesh.Trimesh(other.vertices, other.faces, process=False).export(mesh)
    code, out, err = run(["export", store, "--to", "mss", "--out", out_file], capsys)
    assert code == 2 and not out_file.exists()
    assert "is not the mesh that was solved" in err
    assert "pass the point as --point X,Y,Z" in err and "or --point as-computed" in err
    mesh.unlink()
    code, out, err = run(["export", store, "--to", "mss", "--out", out_file], capsys)
    assert code == 2 and not out_file.exists()
    assert f"its mesh file {mesh} is not there" in err and "--point X,Y,Z" in err
    # the way out the message names works
    assert run(["export", store, "--to", "mss", "--point", "as-computed", "--out", out_file], capsys)[0] == 0
