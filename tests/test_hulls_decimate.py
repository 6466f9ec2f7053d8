"""--coarsen: a mesh too fine for the --tol ladder decimated by the quadric error metric (hulls.decimate).

What is tested: a finely split box stays exactly the box (flat faces stay flat, sharp edges sharp: the
volume and area unchanged to round-off), a fine sphere loses volume as an inscribed polyhedron of fewer
facets does (and says how much), bad panel counts are refused naming the fix, and the command line
reports the coarsening, solves the coarse mesh and refuses --coarsen where it does not apply.
"""

import json
import math
import warnings

import numpy as np
import pytest
import trimesh

import hulls
from hulls.decimate import COARSEN_NOTE, MIN_COARSE_PANELS, coarsen
from hulls.refine import refine_flat
from pipelines.cli import main


def _fine_box():
    b = trimesh.creation.box((1.0, 0.6, 0.4))
    return refine_flat(hulls.validate_hull(b.vertices, b.faces, name="box"), 3)  # 768 panels


def test_a_finely_split_box_stays_the_box():
    fine = _fine_box()
    c = coarsen(fine, 120)
    assert c.panels_before == 768 and MIN_COARSE_PANELS <= c.panels_after <= 120
    assert abs(c.volume_change) < 1e-12 and abs(c.area_change) < 1e-12
    assert c.hull.volume == pytest.approx(0.24, rel=1e-12)
    np.testing.assert_allclose(c.hull.vertices.min(axis=0), [-0.5, -0.3, -0.2], atol=1e-12)
    np.testing.assert_allclose(c.hull.vertices.max(axis=0), [0.5, 0.3, 0.2], atol=1e-12)


def test_a_fine_sphere_loses_the_volume_of_a_coarser_inscribed_polyhedron():
    s = hulls.sphere(1.0, 3000)
    fine = hulls.validate_hull(s.vertices, s.faces, name="sphere_file")
    c = coarsen(fine, 400)
    assert c.hull.n_panels <= 400 and c.hull.name == "sphere_file_coarse400"
    # fewer, larger facets cut more off the sphere: the volume falls, by about the 1/N of an inscribed polyhedron
    v_sphere = 4.0 / 3.0 * math.pi
    assert c.hull.volume < fine.volume < v_sphere
    assert -0.03 < c.volume_change < -0.002
    note = c.hull.warnings[-1]
    assert note.startswith(COARSEN_NOTE) and f"{100 * c.volume_change:+.3g} %" in note and "2992 to" in note


def test_bad_panel_counts_are_refused_with_the_fix():
    fine = _fine_box()
    with pytest.raises(hulls.MeshError, match="has 768 panels already; give fewer"):
        coarsen(fine, 768)
    with pytest.raises(hulls.MeshError, match=f"at least {MIN_COARSE_PANELS} panels"):
        coarsen(fine, 50)
    with pytest.raises(hulls.MeshError, match="panel count"):
        coarsen(fine, 200.5)


def test_cli_coarsens_reports_and_solves_the_coarse_mesh(tmp_path, capsys):
    path = tmp_path / "box.stl"
    fine = _fine_box()
    trimesh.Trimesh(fine.vertices, fine.faces).export(path)
    out = tmp_path / "box.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["added-mass", str(path), "--coarsen", "120", "--tol", "none", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "coarsened   coarsened from 768 to" in text
    data = json.loads(out.read_text())
    assert data["panels"] <= 120 and any(w.startswith(COARSEN_NOTE) for w in data["hull"]["warnings"])
    assert data["coarsened"]["panels_before"] == 768 and data["coarsened"]["panels_after"] == data["panels"]
    assert abs(data["coarsened"]["volume_change"]) < 1e-12
    # the box is unchanged, so its tensor is the box's: the same as the fine mesh's to the discretisation error
    assert main(["added-mass", str(path), "--tol", "none", "--json", str(tmp_path / "fine.json")]) == 0
    m_fine = np.diag(np.array(json.loads((tmp_path / "fine.json").read_text())["matrix"]))[3:]
    m_coarse = np.diag(np.array(data["matrix"]))[3:]
    np.testing.assert_allclose(m_coarse, m_fine, rtol=0.1)


@pytest.mark.parametrize("extra, message", [
    (["--hull", "sphere"], "a generated hull takes its panel count from --panels"),
    (["MESH", "--thin-sheet"], "--coarsen does not apply to --thin-sheet"),
    (["MESH", "--coarsen", "5000"], "has 768 panels already"),
    (["MESH", "--bodies", "separate"], "--coarsen decimates one rigid vehicle's mesh file"),
])
def test_cli_refuses_coarsen_where_it_does_not_apply(tmp_path, capsys, extra, message):
    path = tmp_path / "box.stl"
    fine = _fine_box()
    trimesh.Trimesh(fine.vertices, fine.faces).export(path)
    args = ["added-mass", *[str(path) if a == "MESH" else a for a in extra]]
    if "--coarsen" not in args:
        args += ["--coarsen", "120"]
    assert main(args) == 2
    captured = capsys.readouterr()
    assert message in captured.err and not list(tmp_path.glob("*.json"))
