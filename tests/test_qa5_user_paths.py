"""Leftovers of QA round 4 (QA round 5): each test reproduces one problem.

- `kbem export STORE --to mss` (or uuv-simulator, pvs, modelica: targets whose default point is the volume
  centroid) of a `kbem batch` store, or of its `kbem results --format json` export, stopped with "does not give
  the hull's volume centroid; pass the point as --point X,Y,Z", even for a variant solved about its centroid;
  the `kbem added-mass --json` path takes the hull's centroid. The store now gives it: the stored point of a
  variant solved about "centroid", else the centroid of the hull rebuilt from the row (its generator or mesh
  file), used only when the rebuilt mesh has the row's variant key; when it cannot, the error says why and names
  --point X,Y,Z and --point as-computed.
- The Capytaine NetCDF of a result beside a seabed only (no free surface) held the seabed in its provenance
  text alone: water_depth = inf, free_surface = inf. Capytaine defines water_depth = free_surface - sea_bottom
  (inf without a surface) and refuses a finite depth without a free surface, so water_depth stays inf; the
  seabed's height is now in `sea_bottom`, Capytaine's own name for it, in the target's (FLU) axes (the heights
  were taken in the mesh's axes, wrong with --frame FRD).
- `kbem added-mass MESH --symmetry c4:x` on a mesh without that symmetry solved the mesh, then refused the tensor.
  It is now refused before the solve (exit 2, nothing written) when the group moves a vertex farther than the
  mesh's longest edge from every vertex (hulls.symmetry.mesh_symmetry_residual), with the group, that mismatch
  and what to do; a symmetry the body has but its mesh rings do not (c3 on a spheroid) still solves.
- `kbem added-mass ONE_FILE --bodies separate` dropped the loader's "solved as one rigid vehicle" note by
  matching its words; the note is now a warning of its own category (hulls.errors.OneRigidVehicleWarning,
  a MeshRepairWarning) carrying the note as the hull keeps it.
"""

import json
import warnings

import numpy as np
import pytest
import trimesh

import hulls
from pipelines.cli import main
from user_paths import run, two_spheres_file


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


# ------------------------------------------------------------------ 2. Capytaine NetCDF beside a seabed
@pytest.fixture(scope="module")
def seabed_json(tmp_path_factory):
    path = tmp_path_factory.mktemp("seabed") / "seabed.json"
    assert main(["added-mass", "--hull", "sphere", "--panels", "80", "--tol", "none", "--boundary", "seabed:z=-1.5",
                 "--json", str(path)]) == 0
    return path


def test_capytaine_netcdf_of_a_seabed_only_result_keeps_the_seabed(seabed_json, tmp_path, capsys):
    xr = pytest.importorskip("xarray")
    cpt = pytest.importorskip("capytaine")
    from capytaine.io.xarray import merge_complex_values

    for frame, z_bottom in (("FLU", -1.5), ("FRD", 1.5)):   # FRD mesh axes: z = -1.5 is 1.5 m up
        nc = tmp_path / f"sea-{frame}.nc"
        assert run(["export", seabed_json, "--to", "capytaine-netcdf", "--frame", frame, "--out", nc], capsys)[0] == 0
        with xr.open_dataset(nc) as opened:
            ds = merge_complex_values(opened.load())
        assert float(ds["sea_bottom"]) == z_bottom and ds["sea_bottom"].attrs["units"] == "m"
        assert np.isinf(float(ds["free_surface"])) and np.isinf(float(ds["water_depth"]))
        assert f"the seabed is at z = sea_bottom = {z_bottom:g} m" in ds["water_depth"].attrs["long_name"]
        # Capytaine's own water depth of a problem with this free surface and sea bottom is the file's
        problem = cpt.RadiationProblem(free_surface=float(ds["free_surface"]), sea_bottom=float(ds["sea_bottom"]),
                                       omega=float(ds["omega"][0]))
        assert problem.water_depth == float(ds["water_depth"])
    # (Capytaine refuses a finite depth without a free surface: why water_depth is not the 1.5 m)
    with pytest.raises(NotImplementedError, match="sea bottom but no free surface"):
        cpt.RadiationProblem(free_surface=np.inf, water_depth=1.5, omega=np.inf)


def test_capytaine_netcdf_with_a_surface_and_a_seabed_is_capytaines_depth(seabed_json, tmp_path, capsys):
    xr = pytest.importorskip("xarray")
    cpt = pytest.importorskip("capytaine")

    data = json.loads(seabed_json.read_text())
    data["boundary"]["planes"].append({"name": "surface (phi = 0, high frequency)", "kind": "zero",
                                       "normal": [0.0, 0.0, -1.0], "offset": -2.0})
    both = tmp_path / "both.json"
    both.write_text(json.dumps(data))
    nc = tmp_path / "both.nc"
    assert run(["export", both, "--to", "capytaine-netcdf", "--out", nc], capsys)[0] == 0
    with xr.open_dataset(nc) as ds:
        surface, bottom, depth = float(ds["free_surface"]), float(ds["sea_bottom"]), float(ds["water_depth"])
    assert (surface, bottom) == (2.0, -1.5)
    problem = cpt.RadiationProblem(free_surface=0.0, sea_bottom=bottom - surface, omega=np.inf)
    assert depth == pytest.approx(problem.water_depth, rel=1e-15)


# ------------------------------------------------------------------ 3. a wrong declared symmetry
def test_wrong_declared_symmetry_is_refused_before_the_solve(tmp_path, capsys, monkeypatch):
    import bem
    from hulls.symmetry import declared_symmetry, mesh_symmetry_residual
    from pipelines import cmd_added_mass

    def no_solve(*args, **kwargs):
        raise AssertionError("solved")

    monkeypatch.setattr(bem, "added_mass", no_solve)
    monkeypatch.setattr(cmd_added_mass, "converge", no_solve)
    hull = hulls.ellipsoid((2.0, 1.0, 0.5), 400)
    mesh = tmp_path / "e.stl"
    trimesh.Trimesh(hull.vertices, hull.faces, process=False).export(mesh)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loaded = hulls.load_hull(mesh)
    mismatch = mesh_symmetry_residual(loaded.vertices, loaded.faces,
                                      declared_symmetry("c4:x", center=loaded.volume_centroid))
    outputs = [tmp_path / "o.json", tmp_path / "o.npz"]
    for extra in ([], ["--tol", "none"], ["--boundary", "seabed:z=-3"]):
        code, out, err = run(["added-mass", mesh, "--symmetry", "c4:x", "--json", outputs[0], "--npz", outputs[1],
                              *extra], capsys)
        assert code == 2, err
        assert "--symmetry c4:x declares the group C4: C4 about x" in err
        assert f"moves a vertex {mismatch:.4g} m from every vertex" in err
        assert f"farther than its longest edge ({loaded.edge_lengths.max():.4g} m)" in err
        assert "Use --symmetry auto" in err and "--symmetry none" in err and "Nothing was solved" in err
        assert not any(p.exists() for p in outputs)


def test_a_symmetry_the_body_has_but_its_mesh_rings_do_not_still_solves(tmp_path, capsys):
    """c3:x on a spheroid whose rings are not divisible by 3: vertices map onto the surface, between vertices."""
    from hulls.symmetry import declared_symmetry, mesh_symmetry_residual

    hull = hulls.spheroid(2.0, 1.0, 400)
    assert mesh_symmetry_residual(hull.vertices, hull.faces, declared_symmetry("c3:x", hull.volume_centroid)) > 0.05
    code, out, err = run(["added-mass", "--hull", "spheroid", "--panels", "400", "--symmetry", "c3:x", "--tol", "none",
                          "--json", tmp_path / "s.json"], capsys)
    assert code == 0, err
    assert json.loads((tmp_path / "s.json").read_text())["symmetry"].startswith("C3")


# ------------------------------------------------------------------ 4. the one-rigid-vehicle note by category
def test_one_rigid_vehicle_note_is_a_warning_of_its_own_category(tmp_path):
    from hulls.errors import MeshRepairWarning, OneRigidVehicleWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        hull = hulls.load_hull(two_spheres_file(tmp_path / "two.stl"))
    rigid = [w for w in caught if issubclass(w.category, OneRigidVehicleWarning)]
    assert len(rigid) == 1 and issubclass(OneRigidVehicleWarning, MeshRepairWarning)
    note = rigid[0].message.note
    assert note in hull.warnings and str(rigid[0].message) == f"mesh 'two': {note}"
    assert note.startswith("solved as one rigid vehicle of 2 separate closed parts")
    # the other notes (an STL's merged corners) keep their category
    others = [w for w in caught if w.category is MeshRepairWarning]
    assert others and all("one rigid vehicle" not in str(w.message) for w in others)


def test_bodies_separate_drops_only_the_one_rigid_vehicle_note(tmp_path, capsys):
    mesh = two_spheres_file(tmp_path / "two.stl")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, out, err = run(["added-mass", mesh, "--bodies", "separate", "--tol", "none",
                              "--json", tmp_path / "pair.json"], capsys)
    assert code == 0, err
    said = [str(w.message) for w in caught]
    assert not any("one rigid vehicle" in s for s in said)
    assert any("merged" in s and "duplicate vertices" in s for s in said)   # the loader's other notes are kept
    assert "one rigid vehicle" not in (tmp_path / "pair.json").read_text()
