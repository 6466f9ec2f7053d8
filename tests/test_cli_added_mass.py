"""`kbem added-mass` end to end: the table, the JSON, and every bad input.

Each bad input must give exit code 2, a message naming the problem and the fix,
and no output file.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

import hulls
from kirchhoff.lamb import lamb_ellipsoid
from pipelines.cli import main

RHO = 1025.0


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def write_mesh(path, vertices, faces):
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    return path


@pytest.fixture(scope="module")
def sphere_mesh():
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_generated_ellipsoid_table_and_json(tmp_path, capsys):
    out_json = tmp_path / "e.json"
    code, out, err = run(["added-mass", "--hull", "ellipsoid", "--axes", "3,1,0.5", "--panels", "1200",
                          "--json", out_json], capsys)
    assert code == 0, err
    for words in ("rho = 1025 kg/m^3", "point       (0, 0, 0) m", "seed (p, q, r, u, v, w)", "D2h",
                  "units: J kg m^2, D kg m, M kg", "raw asymmetry", "smallest eigenvalue"):
        assert words in out
    data = json.loads(out_json.read_text())
    for key in ("rho", "point", "order", "matrix", "J", "D", "M", "panels", "symmetry", "raw_matrix"):
        assert key in data
    assert data["order"] == "seed" and data["rho"] == RHO and data["point"] == [0.0, 0.0, 0.0]
    m = np.array(data["matrix"])
    exact = np.diag(lamb_ellipsoid((3, 1, 0.5), RHO).matrix)
    # The error of flat constant panels falls as 1/N: M_33 is 0.41 % low at 5k panels (benchmark), so about
    # 1.7 % at 1.2k; 2.5 % bounds all three translational terms here.
    np.testing.assert_allclose(np.diag(m)[3:], exact[3:], rtol=2.5e-2)
    # Three mirror planes: D = 0 and J, M diagonal after the projection, to round-off.
    assert np.abs(m - np.diag(np.diag(m))).max() < 1e-13 * np.abs(m).max()
    np.testing.assert_array_equal(np.array(data["M"]), m[3:, 3:])


def test_marine_order_table_and_seed_json(tmp_path, capsys):
    out_json = tmp_path / "s.json"
    code, out, err = run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "500", "--order", "marine",
                          "--point", "0.1,0,0", "--json", out_json], capsys)
    assert code == 0, err
    assert "marine (u, v, w, p, q, r)" in out
    data = json.loads(out_json.read_text())
    m = np.array(data["matrix"])
    # About A = (0.1, 0, 0) m: D_A = -(r_A x) M (eq. 2.17, D_O = 0 by symmetry), so D_qw = +0.1 M_ww and
    # D_rv = -0.1 M_vv; the JSON stays in seed order whatever the table's order.
    assert data["order"] == "seed"
    np.testing.assert_allclose(m[1, 5], 0.1 * m[5, 5], rtol=1e-9)
    np.testing.assert_allclose(m[2, 4], -0.1 * m[4, 4], rtol=1e-9)


def test_mesh_file_and_centroid_point(tmp_path, capsys, sphere_mesh):
    v, f = sphere_mesh
    path = write_mesh(tmp_path / "ball.obj", v + np.array([1.0, 2.0, 3.0]), f)
    out_json = tmp_path / "ball.json"
    code, out, err = run(["added-mass", path, "--point", "centroid", "--json", out_json], capsys)
    assert code == 0, err
    data = json.loads(out_json.read_text())
    np.testing.assert_allclose(data["point"], [1.0, 2.0, 3.0], atol=1e-3)
    m = np.array(data["matrix"])
    # Icosphere of 1280 panels, radius 0.5: M within 1 % of rho V / 2 with V = 4/3 pi a^3.
    np.testing.assert_allclose(np.diag(m)[3:], RHO * (4 / 3 * np.pi * 0.5**3) / 2, rtol=1e-2)


BAD_MESHES = {
    "open": ("not watertight: 1 small planar hole", "Run again with --repair"),
    "inconsistent": ("inconsistent winding", "Run again with --repair"),
    "degenerate": ("1 degenerate face", "Run again with --repair"),
    "nan": ("non-finite vertex coordinates", "Re-export"),
    "flat": ("1 duplicated face", "cannot be capped safely"),
}


def _bad_mesh(kind, v, f):
    v, f = v.copy(), f.copy()
    if kind == "open":
        f = f[1:]
    elif kind == "inconsistent":
        f[0] = f[0, ::-1]
    elif kind == "degenerate":
        f[0, 2] = f[0, 1]
    elif kind == "nan":
        v[3, 1] = np.nan
    elif kind == "two_bodies":
        v, f = np.vstack([v, v + 3.0]), np.vstack([f, f + len(v)])
    elif kind == "flat":
        v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
        f = np.array([[0, 1, 2], [0, 2, 1]])
    return v, f


@pytest.mark.parametrize("kind", sorted(BAD_MESHES))
def test_bad_mesh_is_refused_and_nothing_written(kind, tmp_path, capsys, sphere_mesh):
    v, f = _bad_mesh(kind, *sphere_mesh)
    path = tmp_path / f"{kind}.obj"
    # OBJ written by hand: exporters may drop NaN vertices or repair faces.
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")
    out_json = tmp_path / "out.json"
    code, out, err = run(["added-mass", path, "--json", out_json], capsys)
    assert code == 2
    problem, fix = BAD_MESHES[kind]
    assert err.startswith("kbem: error: ")
    assert problem in err and fix in err
    assert not out_json.exists()


def test_inward_mesh_is_flipped_with_a_warning(tmp_path, capsys, sphere_mesh):
    v, f = sphere_mesh
    path = write_mesh(tmp_path / "inward.ply", v, f[:, ::-1])
    with pytest.warns(hulls.MeshRepairWarning, match="inward"):
        code, out, err = run(["added-mass", path, "--symmetry", "none", "--tol", "none"], capsys)
    assert code == 0
    assert "flipped" in out


@pytest.mark.parametrize(
    "content, words",
    [(b"", "is empty (0 bytes)"), (b"this is not a mesh\n", "not a valid STL file"), (None, "hull file not found")],
)
def test_unreadable_files(content, words, tmp_path, capsys):
    path = tmp_path / "hull.stl"
    if content is not None:
        path.write_bytes(content)
    code, out, err = run(["added-mass", path, "--json", tmp_path / "o.json"], capsys)
    assert code == 2 and words in err
    assert not (tmp_path / "o.json").exists()


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--hull", "sphere", "--rho", "-3"], "--rho must be a positive density"),
        (["--hull", "sphere", "--point", "1,2"], "--point must be 'centroid' or three finite numbers"),
        (["--hull", "teapot"], "unknown"),
        (["--hull", "ellipsoid", "--axes", "3,1"], "--axes must be three semi-axes"),
        ([], "No hull given"),
        (["--hull", "sphere", "--param", "radius"], "--param must look like KEY=VALUE"),
        (["--hull", "sphere", "--symmetry", "c3:q"], "symmetry"),
    ],
)
def test_bad_arguments(argv, words, tmp_path, capsys):
    code, out, err = run(["added-mass", *argv, "--json", tmp_path / "o.json"], capsys)
    assert code == 2
    assert words.lower() in err.lower()
    assert not (tmp_path / "o.json").exists()


def test_json_into_missing_folder_is_refused_before_solving(tmp_path, capsys):
    code, out, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--json", tmp_path / "no" / "o.json"], capsys)
    assert code == 2 and "does not exist" in err


def test_console_script_help_lists_units():
    done = subprocess.run([sys.executable, "-m", "pipelines.cli", "added-mass", "--help"], capture_output=True, text=True)
    assert done.returncode == 0
    for words in ("kg/m^3", "in m", "seed", "marine"):
        assert words in done.stdout


def test_declared_symmetry_the_hull_lacks_is_refused(tmp_path, capsys):
    # A 3-fold axis on a (3, 1, 0.5) ellipsoid would force M_vv = M_ww although they differ by a factor ~4.
    code, out, err = run(["added-mass", "--hull", "ellipsoid", "--panels", "400", "--symmetry", "c3:x",
                          "--json", tmp_path / "o.json"], capsys)
    # refused before the solve, by the vertex map (a mesh whose vertices have the group but whose tensor does not
    # follow it is refused after the solve: tests/test_mesh_symmetry.py, the box)
    assert code == 2 and "--symmetry c3:x declares the group C3" in err and "which the mesh does not have" in err
    assert "Nothing was solved" in err and not (tmp_path / "o.json").exists()


def test_panel_count_has_an_upper_bound(capsys):
    code, out, err = run(["added-mass", "--hull", "sphere", "--panels", "100000000"], capsys)
    assert code == 2 and "must be at most 1,000,000" in err


@pytest.mark.parametrize("second", ["/proc/x.rrd", "same"])
def test_every_output_is_checked_before_anything_is_written(second, tmp_path, capsys):
    first = tmp_path / "same.json"
    other = tmp_path / "same.json" if second == "same" else second
    code, out, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--json", first, "--rrd", other], capsys)
    assert code == 2
    assert ("Cannot write /proc/x.rrd" in err) if second != "same" else ("given for two outputs" in err)
    assert not first.exists()


def test_a_mesh_in_millimetres_is_flagged_and_scale_fixes_it(tmp_path, capsys, sphere_mesh):
    v, f = sphere_mesh
    path = write_mesh(tmp_path / "ball_mm.ply", 1000.0 * v, f)
    with pytest.warns(UserWarning, match="millimetres"):
        code, out, err = run(["added-mass", path, "--symmetry", "none", "--tol", "none", "--json", tmp_path / "mm.json"],
                             capsys)  # the plain solve: the units are the point, not the ladder
    assert code == 0
    code, out, err = run(["added-mass", path, "--scale", "0.001", "--symmetry", "none", "--tol", "none",
                          "--json", tmp_path / "m.json"], capsys)
    assert code == 0
    m_mm = np.array(json.loads((tmp_path / "mm.json").read_text())["M"])
    m_m = np.array(json.loads((tmp_path / "m.json").read_text())["M"])
    # Added mass scales with length^3: a factor 1e9 between the two readings of the same file.
    np.testing.assert_allclose(m_mm, 1e9 * m_m, rtol=1e-9, atol=1e-6 * np.abs(m_mm).max())
