"""One complete report of a mesh's defects, and the safe repairs of --repair (hulls.repair)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh

import hulls
from hulls import MeshError, MeshRepairWarning, validate_hull
from pipelines.cli import main


def _ico(subdivisions=2, radius=1.0):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRepairWarning)
        return fn(*args, **kwargs)


def _many_defects():
    """An icosphere with a zero-area face, a duplicated face, a hole and one face wound backwards."""
    v, f = _ico(2)
    tri_area = 0.5 * np.linalg.norm(np.cross(v[f[0, 1]] - v[f[0, 0]], v[f[0, 2]] - v[f[0, 0]]))
    holed = f[1:].copy()  # face 0 removed: a planar triangular hole
    holed[20] = holed[20, ::-1]  # one face wound against its neighbours
    faces = np.vstack([holed, holed[[40]], [[holed[50, 0], holed[50, 0], holed[50, 1]]]])
    return v, faces, tri_area


def test_every_problem_is_reported_in_one_message():
    v, f, _ = _many_defects()
    with pytest.raises(MeshError) as info:
        validate_hull(v, f, name="defects")
    text = str(info.value)
    assert text.startswith("mesh 'defects' cannot be used as it is: 4 problems found")
    for what in ("1 degenerate face", "1 duplicated face", "inconsistent winding", "1 small planar hole (3 edges)"):
        assert what in text
    assert text.count("[--repair fixes this]") == 4
    assert "Run again with --repair" in text


def test_repair_fixes_them_and_says_what_changed():
    v, f, tri_area = _many_defects()
    with pytest.warns(MeshRepairWarning) as record:
        hull = validate_hull(v, f, name="defects", repair=True)
    clean = validate_hull(*_ico(2))
    # the cap is the removed flat triangle, so the repaired surface is the clean one exactly
    assert hull.n_panels == clean.n_panels
    assert hull.volume == pytest.approx(clean.volume, rel=1e-12)
    assert hull.area == pytest.approx(clean.area, rel=1e-12)
    said = " | ".join(str(w.message) for w in record)
    assert "removed 1 degenerate face" in said and "removed 1 duplicated face" in said
    assert "re-wound 1 face" in said
    assert f"area added {tri_area:.4g} m^2" in said


def test_collinear_face_leaves_a_sliver_that_repair_closes():
    cube = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    v, f = np.asarray(cube.vertices), np.asarray(cube.faces)
    # split the edge (a, b) of two faces at its midpoint m on one side only, as a CAD T-junction:
    # face (a, b, c) becomes (a, m, c), (m, b, c) plus the zero-area face (a, b, m) is not there
    a, b, c = f[0]
    m_index = len(v)
    v = np.vstack([v, 0.5 * (v[a] + v[b])])
    f = np.vstack([f[1:], [[a, m_index, c], [m_index, b, c]]])
    with pytest.raises(MeshError, match=r"1 open sliver .*\[--repair fixes this\]"):
        validate_hull(v, f)
    hull = _quiet(validate_hull, v, f, repair=True)
    assert hull.volume == pytest.approx(1.0, rel=1e-14) and hull.area == pytest.approx(6.0, rel=1e-14)
    assert any("closed 1 open sliver" in w for w in hull.warnings)


def test_unrepairable_problems_name_the_reason_and_the_tool():
    v, f = _ico(2)
    f_bad = np.vstack([f, [[f[0, 0], f[0, 1], len(v)]]])  # a fin on an edge: non-manifold
    v_bad = np.vstack([v, [[0.0, 0.0, 0.0]]])
    with pytest.raises(MeshError, match=r"not manifold: 1 edge shared by more than 2 faces.*cannot be repaired "
                                        r"safely.*MeshLab"):
        validate_hull(v_bad, f_bad, repair=True)
    # a large hole (half the sphere gone) is not capped
    centroids = v[f].mean(axis=1)
    with pytest.raises(MeshError, match=r"hole that cannot be capped safely \(largest [\d.]+ m across, not planar"):
        validate_hull(v, f[centroids[:, 2] > 0], repair=True)


def test_refusal_via_cli_exits_2_and_writes_nothing_then_repair_solves(tmp_path, capsys):
    v, f, _ = _many_defects()
    path = tmp_path / "defects.obj"
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out.json"
    assert main(["added-mass", str(path), "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert "4 problems found" in err and "--repair" in err
    assert not out.exists()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["added-mass", str(path), "--repair", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "repaired    removed 1 duplicated face" in text
    assert out.exists()


def test_obj_quads_and_polygons_are_triangulated(tmp_path):
    # a hexagonal prism: two hexagon caps (polygons) and six quads, outward
    n, r, h = 6, 1.0, 2.0
    ang = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    lines = [f"v {x:.17g} {y:.17g} 0" for x, y in ring] + [f"v {x:.17g} {y:.17g} {h}" for x, y in ring]
    lines.append("f " + " ".join(str(i + 1) for i in reversed(range(n))))  # bottom, seen from below
    lines.append("f " + " ".join(str(n + i + 1) for i in range(n)))  # top
    for i in range(n):
        j = (i + 1) % n
        lines.append(f"f {i + 1} {j + 1} {n + j + 1} {n + i + 1}")
    path = tmp_path / "prism.obj"
    path.write_text("\n".join(lines) + "\n")
    hull = _quiet(hulls.load_hull, path)
    area_hexagon = 1.5 * np.sqrt(3.0) * r**2
    assert hull.n_panels == 2 * (n - 2) + 2 * n
    assert hull.volume == pytest.approx(area_hexagon * h, rel=1e-12)
    assert hull.area == pytest.approx(2 * area_hexagon + n * r * h, rel=1e-12)
