"""Several closed parts solved as one rigid vehicle (hulls.assembly, validate_hull, bem on the union)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import trimesh

import bem
import hulls
from hulls import MeshError, MeshRepairWarning, validate_hull
from hulls.intersections import crossing_face_pairs, winding_numbers
from kirchhoff.se3 import so3_exp
from pipelines.cli import main


def _ico(subdivisions=2, radius=1.0, centre=(0.0, 0.0, 0.0)):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices) + centre, np.asarray(m.faces)


def _join(*meshes):
    vs, fs, n = [], [], 0
    for v, f in meshes:
        vs.append(v)
        fs.append(f + n)
        n += len(v)
    return np.vstack(vs), np.vstack(fs)


def _box(lo, hi):
    m = trimesh.creation.box(bounds=[lo, hi])
    return np.asarray(m.vertices), np.asarray(m.faces)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRepairWarning)
        return fn(*args, **kwargs)


def test_one_part_inside_out_is_flipped_on_its_own():
    a, b = _ico(2), _ico(2, centre=(3.0, 0.0, 0.0))
    v, f = _join(a, (b[0], b[1][:, ::-1]))
    with pytest.warns(MeshRepairWarning, match=r"flipped the faces of part 'part 2'"):
        hull = validate_hull(v, f, name="pair")
    single = validate_hull(*a)
    assert hull.n_parts == 2
    assert hull.volume == pytest.approx(2 * single.volume, rel=1e-12)
    for k, p in enumerate(hull.parts):
        part = hull.part(k)
        assert part.volume == pytest.approx(single.volume, rel=1e-12)
        # every normal of each part points away from that part's own centre
        outward = np.einsum("ij,ij->i", part.normals, part.centroids - part.volume_centroid)
        assert np.all(outward > 0), p.name


def test_overlapping_parts_are_joined_by_a_boolean_union():
    r, d = 1.0, 1.2
    v, f = _join(_ico(3, r), _ico(3, r, centre=(d, 0.0, 0.0)))
    with pytest.warns(MeshRepairWarning, match=r"joined parts 'part 1' and 'part 2' cross .* boolean union"):
        hull = validate_hull(v, f, name="lens")
    assert hull.n_parts == 1
    # Analytic union of two balls: 2 V - lens, lens = pi (4r + d)(2r - d)^2 / 12. The icosphere of
    # 1280 faces is inscribed, its volume 0.6 % low; the union inherits that, so 1 % bounds it.
    union = 2 * 4 / 3 * np.pi * r**3 - np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12
    assert hull.volume == pytest.approx(union, rel=1e-2)
    assert hull.volume < 2 * validate_hull(*_ico(3, r)).volume
    assert len(crossing_face_pairs(hull.vertices, hull.faces)) == 0
    assert any("m^3 before" in w and "m^3 after" in w for w in hull.warnings)


def test_touching_boxes_become_one_solid():
    # a 0.6 m box pressed against the face of a unit cube (no shared vertices): one solid
    v, f = _join(_box([0, 0, 0], [1, 1, 1]), _box([1, 0.2, 0.2], [2, 0.8, 0.8]))
    with pytest.warns(MeshRepairWarning, match=r"'part 1' and 'part 2' (touch|cross)"):
        hull = validate_hull(v, f, name="two_boxes")
    assert hull.n_parts == 1
    assert hull.volume == pytest.approx(1.0 + 0.36, rel=1e-12)
    assert hull.area == pytest.approx(6.0 + 3.12 - 2 * 0.36, rel=1e-12)  # the contact patch is gone


def test_solids_sharing_a_face_lose_the_internal_wall_with_repair():
    # two unit cubes on one 3 x 2 x 2 grid of vertices; their shared square x = 1 is stored twice,
    # once per cube, with opposite windings (as a CAD export of two touching solids does)
    grid = np.array([[x, y, z] for x in (0.0, 1.0, 2.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    at = {tuple(p): i for i, p in enumerate(grid)}

    def cube_faces(x0):
        def c(x, y, z):
            return at[(x0 + x, y, z)]

        quads = [(c(0, 0, 0), c(0, 0, 1), c(0, 1, 1), c(0, 1, 0)), (c(1, 0, 0), c(1, 1, 0), c(1, 1, 1), c(1, 0, 1)),
                 (c(0, 0, 0), c(1, 0, 0), c(1, 0, 1), c(0, 0, 1)), (c(0, 1, 0), c(0, 1, 1), c(1, 1, 1), c(1, 1, 0)),
                 (c(0, 0, 0), c(0, 1, 0), c(1, 1, 0), c(1, 0, 0)), (c(0, 0, 1), c(1, 0, 1), c(1, 1, 1), c(0, 1, 1))]
        return [t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))]

    right = [tuple(t) for t in cube_faces(1.0)]
    left = cube_faces(0.0)
    # the left cube's +x square must use the same diagonal as the right cube's -x square, reversed
    left = [t for t in left if not all(grid[i, 0] == 1.0 for i in t)]
    left += [t[::-1] for t in right if all(grid[i, 0] == 1.0 for i in t)]
    f = np.array(left + right)
    assert validate_hull(grid[:8], np.array(left)).volume == pytest.approx(1.0)
    with pytest.raises(MeshError, match=r"2 internal wall faces.*--repair fixes this"):
        validate_hull(grid, f)
    hull = _quiet(validate_hull, grid, f, repair=True)
    assert hull.volume == pytest.approx(2.0, rel=1e-12) and hull.area == pytest.approx(10.0, rel=1e-12)


def test_a_part_inside_another_is_dropped():
    v, f = _join(_ico(2, 1.0), _ico(1, 0.3, centre=(0.2, 0.1, 0.0)))
    with pytest.warns(MeshRepairWarning, match=r"dropped part 'part 2' \(volume 0\.09\d+ m\^3\): it lies wholly inside"):
        hull = validate_hull(v, f, name="nested")
    assert hull.n_parts == 1
    assert hull.volume == pytest.approx(validate_hull(*_ico(2, 1.0)).volume, rel=1e-12)


def test_self_intersecting_closed_surface_is_refused():
    # an icosphere with one vertex pushed through the far side: closed, manifold, oriented, but its
    # faces cross, so it bounds no solid
    v, f = _ico(2)
    top = int(np.argmax(v[:, 2]))
    v = v.copy()
    v[top] = [0.0, 0.0, -1.6]
    with pytest.raises(MeshError, match=r"self-intersecting: \d+ pairs of faces of one closed surface cross.*"
                                        r"cannot be repaired safely: remesh"):
        validate_hull(v, f, repair=True)


def test_self_intersecting_mesh_file_exits_2_and_writes_nothing(tmp_path, capsys):
    v, f = _ico(2)
    v = v.copy()
    v[int(np.argmax(v[:, 2]))] = [0.0, 0.0, -1.6]
    path = tmp_path / "crossed.ply"
    path.write_bytes(trimesh.Trimesh(v, f, process=False).export(file_type="ply"))
    out = tmp_path / "out.json"
    assert main(["added-mass", str(path), "--json", str(out)]) == 2
    assert "self-intersecting" in capsys.readouterr().err
    assert not out.exists()


def test_crossing_pairs_and_winding_numbers_on_known_cases():
    v, f = _join(_ico(2), _ico(2, centre=(1.5, 0.0, 0.0)))
    pairs = crossing_face_pairs(v, f)
    n1 = len(_ico(2)[1])
    assert len(pairs) > 0 and np.all((pairs[:, 0] < n1) & (pairs[:, 1] >= n1))
    assert len(crossing_face_pairs(*_ico(3))) == 0
    w = winding_numbers([[0, 0, 0], [0.9, 0, 0], [1.1, 0, 0], [5, 5, 5]], *_ico(3))
    np.testing.assert_allclose(w, [1, 1, 0, 0], atol=1e-12)


# ------------------------------------------------------------------- physics on assemblies
def _two_parts(rng):
    """An ellipsoid and a sphere apart, as one hull of two parts."""
    e = hulls.ellipsoid(axes=(0.8, 0.4, 0.3), panels=400)
    s = hulls.sphere(radius=0.35, panels=300)
    v, f = _join((e.vertices, e.faces), (s.vertices + [0.3, 1.4, 0.5], s.faces))
    return _quiet(validate_hull, v, f, name="assembly")


def test_assembly_obeys_shift_rotation_and_is_positive_definite(rng):
    hull = _two_parts(rng)
    assert hull.n_parts == 2
    O, A = np.zeros(3), np.array([0.7, -0.4, 1.1])
    res_O = bem.added_mass(hull, rho=1000.0, point=O)
    res_A = bem.added_mass(hull, rho=1000.0, point=A)
    scale = np.abs(res_O.matrix).max()
    # eq. 2.17: moving O only changes the Neumann data, linearly, so it holds to round-off
    assert np.abs(res_A.matrix - res_O.tensor.about(A).matrix).max() < 1e-10 * scale
    Q = so3_exp(rng.normal(size=3))
    res_Q = bem.added_mass(hull.rotated(Q), rho=1000.0, point=O)
    assert np.abs(res_Q.matrix - res_O.tensor.rotated(Q).matrix).max() < 1e-10 * scale
    assert np.allclose(res_O.matrix, res_O.matrix.T)
    assert res_O.min_eigenvalue > 0


@pytest.mark.parametrize("c", [4.0, 6.0])
def test_two_far_spheres_are_twice_one_plus_the_dipole_interaction(c):
    """Two spheres of radius a, centres c apart along x, moving together.

    Method of reflections, leading order: a sphere moving with U has the dipole potential
    phi = -(a^3/2) U.r/r^3, whose velocity at the other centre is +(a/c)^3 U along the line
    of centres and -(1/2)(a/c)^3 U across it. Each sphere then moves relative to a local
    stream u, its dipole strength is U - u, and T = -rho/2 sum_k int phi dphi/dn dS gives
    T = rho V U^2 (1/2 - 3/2 u.U/U^2). Hence M_pair / (2 M_one) - 1 = -3 (a/c)^3 along the
    line of centres (the interaction lowers M_par) and +3/2 (a/c)^3 across it (raises
    M_perp), with errors O((a/c)^6).
    """
    sphere = hulls.sphere(radius=1.0, panels=320)
    one = bem.added_mass(sphere, rho=1.0).M
    v, f = _join((sphere.vertices, sphere.faces), (sphere.vertices + [c, 0.0, 0.0], sphere.faces))
    pair = _quiet(validate_hull, v, f, name="pair")
    M = bem.added_mass(pair, rho=1.0, point=(c / 2, 0.0, 0.0)).M
    x = (1.0 / c) ** 3
    along = M[0, 0] / (2 * one[0, 0]) - 1
    across = np.array([M[1, 1] / (2 * one[1, 1]), M[2, 2] / (2 * one[2, 2])]) - 1
    # 320 panels per sphere: the discrete dipole and its induced stream are a few % off (measured
    # 3-5 % at c = 4 and 6); the (a/c)^6 terms add under 0.2 %. So 8 % of the leading term.
    assert along == pytest.approx(-3 * x, rel=0.08)
    np.testing.assert_allclose(across, 1.5 * x, rtol=0.08)
    assert np.abs(M - M.T).max() < 1e-12 * np.abs(M).max()


def test_assembly_through_the_cli_symmetric_solver_npz_and_batch(tmp_path, capsys):
    # two equal spheres side by side in one file, meshed symmetric panel by panel (the
    # generator's meshes are; the symmetric solver needs that): D2h or more about the pair's centre
    s = hulls.sphere(radius=0.5, panels=300)
    a, b = (s.vertices, s.faces), (s.vertices + [2.0, 0.0, 0.0], s.faces)
    v, f = _join(a, b)
    path = tmp_path / "pair.obj"  # written by hand with 17 digits: trimesh's exporters round to float32
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in v] + [f"f {i + 1} {j + 1} {k + 1}" for i, j, k in f]
    path.write_text("\n".join(lines) + "\n")
    out, npz = tmp_path / "pair.json", tmp_path / "pair.npz"
    with pytest.warns(MeshRepairWarning, match="2 separate closed parts"):
        # --tol none: the plain solve of the file (compared with bem.added_mass of it below)
        code = main(["added-mass", str(path), "--method", "symmetric", "--tol", "none", "--json", str(out),
                     "--npz", str(npz)])
    assert code == 0
    text = capsys.readouterr().out
    assert "2 separate closed parts solved as one rigid body" in text
    data = json.loads(out.read_text())
    assert data["hull"]["parts"] == ["part 1", "part 2"]
    assert data["diagnostics"]["method"].startswith("symmetric")
    m = np.array(data["matrix"])
    assert np.all(np.linalg.eigvalsh(m) > 0)
    direct = bem.added_mass(_quiet(hulls.load_hull, path), rho=1025.0, method="direct").matrix
    assert np.abs(m - direct).max() < 1e-8 * np.abs(direct).max()
    with np.load(npz) as z:
        assert z["faces"].shape[0] == 2 * len(a[1])
    # kbem batch: the driver builds the hull from the file, a worker solves the union
    from pipelines.batch import _prepare, solve_task
    from pipelines.variants import Variant

    jobs, failures, _ = _prepare([Variant(id="pair", mesh_path=str(path))])
    assert not failures
    row = solve_task("pair", jobs[0].vertices, jobs[0].faces, 1025.0, (0.0, 0.0, 0.0), "direct")
    assert row["status"] == "done", row.get("error")
    np.testing.assert_allclose(row["tensor"], direct, rtol=0, atol=1e-8 * np.abs(direct).max())


def test_assembly_extrapolates_and_records(tmp_path, capsys):
    # --extrapolate refines each part onto its own smooth surface; the recording draws the union
    pytest.importorskip("rerun")
    v, f = _join(_ico(2, 0.5), _ico(1, 0.5, centre=(2.0, 0.0, 0.0)))  # 400 panels, 1600 when refined
    path = tmp_path / "pair.obj"
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in v] + [f"f {i + 1} {j + 1} {k + 1}" for i, j, k in f]
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "pair.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["added-mass", str(path), "--extrapolate", "--json", str(out)])
    assert code == 0, capsys.readouterr().err
    data = json.loads(out.read_text())
    assert data["extrapolated"]["panels_fine"] == 4 * len(f)
    assert len(data["hull"]["parts"]) == 2
    # side by side along x: M along the line of centres below twice one sphere's rho V / 2, across above
    m = np.diag(np.array(data["matrix"]))[3:]
    one = 1025.0 * (4 / 3) * np.pi * 0.5**3 / 2
    assert m[0] < 2 * one < m[1]
    # the flow recording of the two-part hull (a small flow grid keeps it quick)
    from pipelines.viz_rerun import record_added_mass

    hull = _quiet(hulls.load_hull, path)
    rrd = record_added_mass(bem.added_mass(hull), hull, tmp_path / "pair.rrd", grid=8, n_streamlines=4, steps=50)
    assert rrd.exists() and rrd.stat().st_size > 0
