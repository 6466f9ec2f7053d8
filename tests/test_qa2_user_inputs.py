"""Inputs of a demanding new user (QA round 2): each test reproduces what went wrong on a mesh made here.

- `kbem added-mass MESH --json J --export TARGET` with a bad export option (or `--export fmu`, which a
  hull alone cannot give) solved the whole ladder, wrote J, and only then refused with exit code 2.
- `kbem batch` over a folder holding one file in millimetres: kbem added-mass warns that the mesh is
  1000 m across and names --units mm; the batch said nothing (the warning went to an INFO log) and stored
  a 1000 m vehicle's tensor with no trace of the warning.
- `--crease-angle -5` (or 500) was taken without a word by the default flat ladder.
- A hull whose seam was never welded (its two sides 1e-9 to 1e-3 m apart, as exporters and float32
  rounding leave them) was refused as "2 holes that cannot be capped safely (largest 1.02 m across, 61 %
  of the surface around it)", --repair or not: the hole is a gap of micrometres. A seam a rounding wide is
  now welded by --repair (reported); a wider one is named, with its gap and how to weld it.
- A body of revolution whose vertices are off their symmetric positions by 1e-8 m (float32 rounding, a
  welded seam) stopped kbem added-mass with "The generators produce more than max_order=4096 distinct
  maps ... raise max_order" (exit 2): the detected mirrors and the exact turns did not close into a group.
"""

import warnings

import numpy as np
import pytest
import trimesh

from pipelines.cli import main


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture()
def box(tmp_path):
    path = tmp_path / "box.stl"
    trimesh.creation.box(extents=(1.0, 0.5, 0.3)).export(path)
    return path


@pytest.fixture()
def no_solve(monkeypatch):
    """Fail the test if kbem added-mass starts a solve (the refusal must come before it)."""
    import bem
    from pipelines import cmd_added_mass

    def solve(*args, **kwargs):
        raise AssertionError("the run solved the hull before refusing its options")

    monkeypatch.setattr(cmd_added_mass, "converge", solve)
    monkeypatch.setattr(bem, "added_mass", solve)


@pytest.mark.parametrize("options, named", [
    (["--export", "fmu"], "[hull.rigid]"),
    (["--export", "wamit", "--export-length", "-1"], "--export-length"),
    (["--export", "gazebo", "--export-point", "1,2"], "--export-point"),
    (["--export", "gazebo", "--export-frame", "XYZ"], "--export-frame"),
    (["--export", "gazebo", "--export-frame", "FFU"], "--export-frame"),
    (["--export", "gazebo-plugin", "--export-link-name", "my link"], "--export-link-name"),
])
def test_bad_export_options_are_refused_before_the_solve_and_nothing_is_written(
        tmp_path, box, capsys, no_solve, options, named):
    out_json = tmp_path / "box.json"
    code, out, err = run(["added-mass", box, "--json", out_json, *options], capsys)
    assert code == 2, err
    assert err.startswith("kbem: error:") and named in err
    assert not out_json.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.stl"]


def test_unknown_export_target_lists_only_the_targets_a_hull_can_give(box, capsys, no_solve):
    code, _, err = run(["added-mass", box, "--export", "nosuch"], capsys)
    assert code == 2
    assert "gazebo" in err and "capytaine-netcdf" in err and "fmu" not in err


def test_good_export_options_still_export(tmp_path, box, capsys):
    out_json, sdf = tmp_path / "box.json", tmp_path / "box.sdf"
    code, out, err = run(["added-mass", box, "--tol", "none", "--json", out_json, "--export", "gazebo-plugin",
                          "--export-out", sdf, "--export-point", "0.1,0,0", "--export-frame", "FLU",
                          "--export-link-name", "hull_link"], capsys)
    assert code == 0, err
    assert out_json.exists() and "<link_name>hull_link</link_name>" in sdf.read_text()
    assert np.isfinite(float(sdf.read_text().split("<xDotU>")[1].split("<")[0]))


def test_batch_says_and_stores_that_a_mesh_is_implausibly_large_for_its_unit(tmp_path):
    from hulls.units import UnitsWarning
    from pipelines.batch import _prepare
    from pipelines.variants import Variant

    metres, millimetres = tmp_path / "hull_m.stl", tmp_path / "hull_mm.stl"
    shape = trimesh.creation.box(extents=(1.0, 0.3, 0.2))
    shape.export(metres)
    trimesh.Trimesh(shape.vertices * 1000.0, shape.faces).export(millimetres)
    variants = [Variant(id="hull_m.stl", mesh_path=str(metres)), Variant(id="hull_mm.stl", mesh_path=str(millimetres))]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        jobs, failures, _ = _prepare(variants)
    assert not failures and len(jobs) == 2
    said = [str(w.message) for w in caught if issubclass(w.category, UnitsWarning)]
    assert len(said) == 1 and said[0].startswith("variant hull_mm.stl:") and "--units mm" in said[0]
    mesh = {job.variant.id: job.mesh for job in jobs}
    assert "warnings" not in mesh["hull_m.stl"]
    assert len(mesh["hull_mm.stl"]["warnings"]) == 1 and "--units mm" in mesh["hull_mm.stl"]["warnings"][0]


@pytest.mark.parametrize("angle", ["-5", "0", "180", "500", "nan"])
@pytest.mark.parametrize("geometry", ["flat", "smooth"])
def test_crease_angle_out_of_range_is_refused_by_its_option_name(box, capsys, no_solve, angle, geometry):
    # the default (flat) ladder took -5 or 500 degrees without a word; smooth named the library argument
    code, _, err = run(["added-mass", box, "--geometry", geometry, "--crease-angle", angle], capsys)
    assert code == 2
    assert err.startswith("kbem: error: --crease-angle must be an angle in degrees strictly between 0 and 180")


def _capsule(count=12):
    hull = trimesh.creation.capsule(height=0.8, radius=0.1, count=[count, count])
    hull.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # axis along x
    return hull


def _unwelded_capsule(gap):
    """The capsule with its seam y = 0 open: the faces on the y > 0 side get their own copies of the seam's
    vertices, ``gap`` m away (the surface is two open halves)."""
    hull = _capsule()
    vertices, faces = hull.vertices.copy(), hull.faces.copy()
    copies = {}
    for f in np.flatnonzero(hull.triangles_center[:, 1] > 0):
        for k in range(3):
            v = faces[f, k]
            if abs(vertices[v, 1]) < 1e-12:
                if v not in copies:
                    copies[v] = len(vertices) + len(copies)
                faces[f, k] = copies[v]
    extra = vertices[list(copies)] + np.array([0.6, 0.8, 0.0]) * gap
    return trimesh.Trimesh(np.vstack([vertices, extra]), faces, process=False)


@pytest.mark.parametrize("gap", [1e-9, 1e-5])
def test_an_unwelded_seam_is_named_and_welded_by_repair(tmp_path, gap):
    import bem
    from hulls import MeshError, load_hull

    path = tmp_path / "seam.stl"
    _unwelded_capsule(gap).export(path)
    with pytest.raises(MeshError) as refused, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_hull(path)
    text = str(refused.value)
    assert "open seam" in text and "[--repair fixes this]" in text and "holes that cannot be capped" not in text
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        welded = load_hull(path, repair=True)
    assert any("welded an open seam" in w for w in welded.warnings)
    closed = _capsule()
    assert len(welded.faces) == len(closed.faces)
    assert welded.volume == pytest.approx(closed.volume, rel=1e-4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = bem.added_mass(welded, method="direct", symmetry=None).tensor.matrix
        want = bem.added_mass(load_hull(_export(closed, tmp_path / "closed.stl")), method="direct",
                              symmetry=None).tensor.matrix
    assert np.abs(got - want).max() <= 1e-3 * np.abs(want).max()


def _export(mesh, path):
    mesh.export(path)
    return path


def test_a_seam_too_wide_to_weld_safely_is_named_with_its_gap_and_the_tool(tmp_path, capsys):
    path = tmp_path / "seam.stl"
    _unwelded_capsule(1e-3).export(path)  # 1 mm on a 1 m hull: not welded by kbem
    for repair in ([], ["--repair"]):
        code, _, err = run(["added-mass", path, "--tol", "none", *repair], capsys)
        assert code == 2
        assert "open seam" in err and "0.001 m apart" in err and "Merge Close Vertices" in err


def test_a_real_hole_is_not_taken_for_a_seam(tmp_path, capsys):
    hull = _capsule()
    path = tmp_path / "hole.stl"
    trimesh.Trimesh(hull.vertices, np.delete(hull.faces, [40, 41], axis=0), process=False).export(path)
    code, _, err = run(["added-mass", path, "--tol", "none", "--repair"], capsys)
    assert code == 2 and "hole" in err and "seam" not in err


@pytest.mark.parametrize("noise", [1e-8, 1e-7])
def test_a_body_of_revolution_off_its_symmetry_by_rounding_is_solved(noise):
    import bem
    from hulls import validate_hull

    hull = _capsule(16)
    rng = np.random.default_rng(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        noisy = validate_hull(hull.vertices + noise * rng.standard_normal(hull.vertices.shape), hull.faces,
                              name="capsule")
        auto = bem.added_mass(noisy)  # it raised GroupTooLargeError
        dense = bem.added_mass(noisy, method="direct", symmetry=None)
    assert auto.diagnostics.method.startswith("symmetric")
    A, B = auto.tensor.matrix, dense.tensor.matrix
    # the dense solve is not projected on the symmetry: compare the terms the projection keeps
    assert np.abs(np.diag(A) - np.diag(B)).max() <= 1e-3 * np.abs(np.diag(B)).max()
