"""Inputs of a demanding new user (QA round 2): each test reproduces what went wrong on a mesh made here.

- `kbem added-mass MESH --json J --export TARGET` with a bad export option (or `--export fmu`, which a
  hull alone cannot give) solved the whole ladder, wrote J, and only then refused with exit code 2.
- `kbem batch` over a folder holding one file in millimetres: kbem added-mass warns that the mesh is
  1000 m across and names --units mm; the batch said nothing (the warning went to an INFO log) and stored
  a 1000 m vehicle's tensor with no trace of the warning.
- `--crease-angle -5` (or 500) was taken without a word by the default flat ladder.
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
