"""The zero-thickness sheet (bem.thin_sheet, hulls.sheets): the exact disk, the kernel, invariants, errors.

The exact disk of radius a moving broadside and rotating about a diameter (Lamb, Hydrodynamics,
6th ed. 1932, section 108: the disk as the limit c -> 0 of the oblate ellipsoid, kinetic energy
(4/3) rho a^3 U^2; tabulated with the rotation in Korotkin, Added Masses of Ship Structures,
Springer 2009, the thin circular disk):

    M33 = 8/3 rho a^3,    J11 = J22 = 16/45 rho a^5,    all in-plane terms 0.
"""

import numpy as np
import pytest
import trimesh

from bem.errors import BemInputError
from bem.kernels import solid_angle
from bem.panels import Panels
from bem.thin_sheet import (
    doublet_normal_velocity_matrix,
    ring_velocity,
    thin_sheet_added_mass,
    thin_sheet_estimate,
)
from hulls import MeshError, ellipsoid, validate_hull
from hulls.adapt import ThinPartWarning
from hulls.sheets import (
    disk_sheet,
    mid_surface,
    rectangle_sheet,
    refine_sheet,
    subdivide_sheet,
    thicken,
    validate_sheet,
)
from kirchhoff.lamb import lamb_ellipsoid

RHO = 1000.0
A = 0.5


def exact_disk(a=A, rho=RHO):
    """(M33 kg, J11 kg m^2) of the disk: Lamb section 108, Korotkin (2009)."""
    return 8.0 / 3.0 * rho * a**3, 16.0 / 45.0 * rho * a**5


def test_the_disk_closed_forms_are_the_limit_of_lambs_oblate_spheroid():
    m33, j11 = exact_disk()
    for c in (1e-5, 1e-7):
        t = lamb_ellipsoid((A, A, c * A), RHO).matrix
        # the spheroid's terms differ from the disk's by O(c/a)
        assert t[5, 5] == pytest.approx(m33, rel=5 * c) and t[0, 0] == pytest.approx(j11, rel=5 * c)
        assert t[1, 1] == pytest.approx(j11, rel=5 * c)


def test_ring_velocity_is_the_gradient_of_the_doublet_potential():
    # phi = mu Omega+ / (4 pi), Omega+ = -bem.kernels.solid_angle (positive on the "+" side)
    rng = np.random.default_rng(3)
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, 0.1], [0.2, 0.9, -0.1]])
    panels = Panels.from_mesh(np.vstack([tri, tri + 5.0, tri + 9.0, tri - 7.0]), np.arange(12).reshape(4, 3))
    h = 1e-6
    for x in rng.normal(0.3, 0.6, size=(8, 3)):
        phi = [(-solid_angle(*(x + s * h * e), panels, 0) / (4 * np.pi)) for e in np.eye(3) for s in (1, -1)]
        gradient = (np.array(phi[0::2]) - np.array(phi[1::2])) / (2 * h)
        np.testing.assert_allclose(ring_velocity(*x, panels.tri, 0), gradient, rtol=1e-6, atol=1e-9)
    # the matrix kernel is n_i . velocity, row by row
    points, normals = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    out = np.empty((5, 4))
    doublet_normal_velocity_matrix(points, normals, panels.tri, out)
    expected = [[normals[i] @ np.array(ring_velocity(*points[i], panels.tri, j)) for j in range(4)] for i in range(5)]
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-14)


def test_disk_heave_and_roll_converge_at_first_order_to_the_exact_disk():
    # measured, 4 to 24 uniform rings (h = a / rings): error +0.53 h/a in M33, +0.92 h/a in J11,
    # from above; so halving h halves the error (order 1 in h, i.e. N^-1/2), and Richardson
    # 2 A(h/2) - A(h) is within 0.13 % (M33) and 0.31 % (J11) at 8/16 rings (409/1623 panels),
    # polygon rim included: asserted within 0.6 %
    m33, j11 = exact_disk()
    exact = np.array([j11, j11, m33])
    values = {}
    for rings in (8, 16):
        d = np.diag(thin_sheet_added_mass(disk_sheet(A, rings), RHO).matrix)
        values[rings] = d[[0, 1, 5]]
    e8, e16 = values[8] / exact - 1, values[16] / exact - 1
    assert np.all(e16 > 0) and np.all(e8 > e16)
    order = np.log2(e8 / e16)
    assert np.all((order > 0.85) & (order < 1.15)), order
    assert e16[2] < 0.04 and np.all(e16[:2] < 0.07)  # +3.3 % and +5.7 % measured at 1623 panels
    np.testing.assert_allclose(2 * values[16] - values[8], exact, rtol=6e-3)


def test_elliptic_plate_matches_lambs_limit_and_the_closed_form():
    # the 2 x 1 elliptic plate (semi-axes 1, 0.5): broadside M33 = (4 pi / 3) rho a b^2 / E(e),
    # E the complete elliptic integral of the second kind, e^2 = 1 - b^2/a^2 (Korotkin 2009, the
    # elliptic plate), which Lamb's ellipsoid with c = 1e-6 reproduces; J11 != J22 from that
    # limit. The sheet: the disk's rings stretched (its panels 2:1), first order as the disk;
    # Richardson of 8/16 rings measured +0.45 % (J11), +0.17 % (J22), +0.13 % (M33): within 0.8 %
    from scipy.special import ellipe

    a, b = 1.0, 0.5
    lamb = np.diag(lamb_ellipsoid((a, b, 1e-6 * a), RHO).matrix)[[0, 1, 5]]
    assert lamb[2] == pytest.approx(4.0 / 3.0 * np.pi * RHO * a * b**2 / ellipe(1.0 - (b / a) ** 2), rel=1e-5)
    values = []
    for rings in (8, 16):
        disk = disk_sheet(a, rings)
        stretched = validate_sheet(disk.vertices * np.array([1.0, b / a, 1.0]), disk.faces)
        values.append(np.diag(thin_sheet_added_mass(stretched, RHO).matrix)[[0, 1, 5]])
    np.testing.assert_allclose(2 * values[1] - values[0], lamb, rtol=8e-3)


def test_square_plate_heave_matches_the_tabulated_value():
    # DNV-RP-H103 (2011), table A-2, rectangular plate b/a = 1: C_A = 0.579 with the reference
    # added mass rho pi/4 a^2 b, i.e. 0.4547 rho a^3; the Richardson value of 8/16 cells per side
    # (measured first order as the disk) is 0.16 % above it (0.03 % from 16/32), asserted within
    # 0.5 % (the table gives three digits)
    a8, a16 = (thin_sheet_added_mass(rectangle_sheet(1.0, 1.0, n), RHO).matrix[5, 5] for n in (8, 16))
    assert 2 * a16 - a8 == pytest.approx(0.579 * np.pi / 4 * RHO, rel=5e-3)


def test_in_plane_motion_has_no_added_mass_and_the_tensor_rotates_with_the_sheet():
    sheet = rectangle_sheet(1.0, 0.6, 6)
    t = thin_sheet_added_mass(sheet, RHO).matrix
    scale = np.abs(t).max()
    for k in (2, 3, 4):  # yaw about the normal, surge and sway in the plane
        assert np.all(np.abs(t[k]) < 1e-12 * scale) and np.all(np.abs(t[:, k]) < 1e-12 * scale)
    # a tilted, moved sheet: the tensor is the rotated one; three modes still carry nothing
    rng = np.random.default_rng(7)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.linalg.det(Q)
    moved = validate_sheet(sheet.vertices @ Q.T, sheet.faces)
    result = thin_sheet_added_mass(moved, RHO)
    expected = thin_sheet_added_mass(sheet, RHO).tensor.rotated(Q).matrix
    np.testing.assert_allclose(result.matrix, expected, atol=1e-9 * scale)
    eig = np.linalg.eigvalsh(result.matrix)
    assert np.all(np.abs(eig[:3]) < 1e-9 * scale) and eig[3] > 1e-3 * scale


def test_tensor_is_symmetric_positive_semidefinite_and_obeys_the_shift_law():
    sheet = validate_sheet(*_fin())
    about_o = thin_sheet_added_mass(sheet, RHO)
    p = np.array([0.3, -0.2, 0.5])
    about_p = thin_sheet_added_mass(sheet, RHO, point=p)
    scale = np.abs(about_o.matrix).max()
    np.testing.assert_allclose(about_p.matrix, about_o.tensor.about(p).matrix, rtol=0, atol=1e-10 * scale)
    assert about_o.asymmetry < 1e-2  # raw |JJ - JJ^T| / max: discretisation error
    assert np.linalg.eigvalsh(about_o.matrix)[0] > -1e-10 * scale
    assert about_o.tensor.label == "fluid (thin sheet)" and about_o.doublets.shape == (sheet.n_panels, 6)


def _fin():
    """A curved, swept fin (a non-flat open sheet): a quarter-cylinder strip, 12 x 6 quads."""
    s, z = np.meshgrid(np.linspace(0, 0.5 * np.pi, 13), np.linspace(0.0, 0.8, 7), indexing="ij")
    vertices = np.column_stack([(np.cos(s) + 0.3 * z).ravel(), np.sin(s).ravel(), z.ravel()])
    i, j = np.meshgrid(np.arange(12), np.arange(6), indexing="ij")
    v = (i * 7 + j).ravel()
    faces = np.concatenate([np.column_stack([v, v + 7, v + 8]), np.column_stack([v, v + 8, v + 1])])
    return vertices, faces


def test_the_estimate_brackets_the_true_error_of_the_disk():
    # two nested levels (232 -> 928 panels): estimate 2 |fine - coarse|, the fine level's error
    # at first order times the safety factor 2; true error of the fine level against the exact
    # disk, measured: J11 6.7 %, M33 3.8 %, estimated 15 % and 9.2 % (2.3-2.4x)
    m33, j11 = exact_disk()
    sheet = disk_sheet(A, 6)
    est = thin_sheet_estimate(sheet, RHO, min_panels=100)
    assert est.coarse.panels == sheet.n_panels and est.fine.panels == 4 * sheet.n_panels
    d, e = np.diag(est.tensor.matrix), np.diag(est.error_estimate)
    for k, exact in ((0, j11), (1, j11), (5, m33)):
        true = abs(d[k] - exact)
        assert true < e[k] < 5 * true, (k, true, e[k])
    assert est.relative_error[[2, 3, 4]].max() == 0.0
    assert "error estimate" in est.summary()


def test_refinements_leave_the_sheet_unchanged():
    sheet = mid_surface(validate_hull(*_vf(trimesh.creation.cylinder(radius=A, height=1e-3, sections=16)))).sheet
    rim_length = np.linalg.norm(sheet.rim()[:, 1] - sheet.rim()[:, 0], axis=1).sum()
    for refined in (refine_sheet(sheet, 0.1), subdivide_sheet(sheet, 2)):
        assert refined.n_panels > sheet.n_panels
        assert refined.area == pytest.approx(sheet.area, rel=1e-12)
        rim = refined.rim()
        assert np.linalg.norm(rim[:, 1] - rim[:, 0], axis=1).sum() == pytest.approx(rim_length, rel=1e-12)
        assert np.abs(refined.vertices[:, 2]).max() < 1e-15  # still the plane z = 0
    tri = refine_sheet(sheet, 0.1).vertices[refine_sheet(sheet, 0.1).faces]
    assert np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2).max() <= 0.1
    assert subdivide_sheet(sheet, 2).n_panels == 16 * sheet.n_panels


def _vf(mesh):
    return mesh.vertices, mesh.faces


def test_mid_surface_of_a_closed_thin_plate_is_its_sheet():
    sheet = rectangle_sheet(1.0, 0.8, 4)
    plate = thicken(sheet, 0.02)
    assert plate.volume == pytest.approx(0.8 * 0.02, rel=1e-12)
    mid = mid_surface(plate)
    assert mid.thickness == pytest.approx(0.02) and mid.width == pytest.approx(0.8)
    np.testing.assert_allclose(mid.sheet.vertices, sheet.vertices, atol=1e-15)
    np.testing.assert_array_equal(mid.sheet.faces, sheet.faces)
    box = trimesh.creation.box((1.0, 1.0, 0.01))  # a CAD-like box of 12 triangles
    mid = mid_surface(validate_hull(box.vertices, box.faces))
    assert mid.sheet.n_panels == 2 and mid.sheet.area == pytest.approx(1.0)


def test_errors_name_the_fix():
    sheet = rectangle_sheet(1.0, 1.0, 2)
    v, f = np.array(sheet.vertices), np.array(sheet.faces)
    box = trimesh.creation.box((1.0, 1.0, 0.01))
    with pytest.raises(MeshError, match=r"closed surface .* solve a closed body with bem.added_mass"):
        validate_sheet(box.vertices, box.faces)
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(MeshError, match=r"not consistently oriented.*fix_winding"):
        validate_sheet(v, flipped)
    edges, count = np.unique(np.sort(np.concatenate([f[:, :2], f[:, 1:], f[:, ::-2]]), axis=1), axis=0,
                             return_counts=True)
    a, b = edges[count == 2][0]  # an interior edge gets a third face: a T-junction
    with pytest.raises(MeshError, match=r"not manifold.*separate sheets"):
        validate_sheet(np.vstack([v, [[0.0, 0.0, 1.0]]]), np.vstack([f, [[a, b, len(v)]]]))
    with pytest.raises(MeshError, match=r"degenerate \(zero-area\) faces"):
        validate_sheet(np.vstack([v, v[:1]]), np.vstack([f, [[0, 1, len(v)]]]))
    with pytest.raises(BemInputError, match=r"expects a hulls.sheets.Sheet.*mid_surface\(hull\)"):
        thin_sheet_added_mass(validate_hull(box.vertices, box.faces))
    with pytest.raises(BemInputError, match=r"rho must be a positive finite density"):
        thin_sheet_added_mass(sheet, rho=-1.0)
    with pytest.raises(MeshError, match=r"not a thin plate .* solve it as a closed body"):
        mid_surface(ellipsoid((1.0, 1.0, 0.5), 200))
    bevel = validate_hull(*_bevelled_plate())
    with pytest.raises(MeshError, match=r"not a flat plate with a square-cut rim.*mid-surface as an open sheet"):
        mid_surface(bevel)
    with pytest.raises(MeshError, match=r"is not flat .* thicken takes a flat sheet"):
        thicken(validate_sheet(*_fin()), 0.01)


def _bevelled_plate():
    """A 1 x 1 x 0.02 plate whose top face is 0.9 x 0.9 (a frustum: bevelled rim)."""
    top = np.array([[-0.45, -0.45, 0.01], [0.45, -0.45, 0.01], [0.45, 0.45, 0.01], [-0.45, 0.45, 0.01]])
    bottom = np.array([[-0.5, -0.5, -0.01], [0.5, -0.5, -0.01], [0.5, 0.5, -0.01], [-0.5, 0.5, -0.01]])
    hull = trimesh.convex.convex_hull(np.vstack([top, bottom]))
    return hull.vertices, hull.faces


# -- kbem added-mass: the warning for a closed plate thinner than its panels, and --thin-sheet


def _cli(argv, capsys):
    from pipelines.cli import main

    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_warns_for_a_plate_thinner_than_its_panels_and_names_thin_sheet(tmp_path, capsys):
    box = trimesh.creation.box((1.0, 1.0, 0.005))
    path = tmp_path / "plate.stl"
    box.export(path)
    with pytest.warns(ThinPartWarning, match=r"(?s)plate 0\.005 m thick .* panels up to 1\.41 m .* kbem added-mass "
                      r"--thin-sheet .*plate\.stl"):
        code, out, err = _cli(["added-mass", path, "--tol", "none", "--rho", RHO], capsys)
    assert code == 0
    # the --tol ladder: the panel fitting's own warning names --thin-sheet too
    with pytest.warns(ThinPartWarning, match=r"(?s)0\.005 m thick but its panels are up to.*--thin-sheet"):
        code, out, err = _cli(["added-mass", path, "--max-panels", 200, "--rho", RHO], capsys)
    assert code == 0


def re_search(pattern, text):
    import re

    return re.search(pattern, text, flags=re.S) is not None


def test_cli_thin_sheet_solves_a_closed_plate_on_its_mid_surface(tmp_path, capsys):
    import json

    box = trimesh.creation.box((1.0, 1.0, 0.005))
    path, out_json = tmp_path / "plate.stl", tmp_path / "plate.json"
    box.export(path)
    code, out, err = _cli(["added-mass", path, "--thin-sheet", "--rho", RHO, "--json", out_json, "--sheet-panels", 100],
                          capsys)
    assert code == 0, err
    assert "the mid-surface of a closed plate 0.005 m thick" in out and "error estimate" in out
    data = json.loads(out_json.read_text())
    matrix, estimate = np.array(data["matrix"]), np.array(data["error_estimate"])
    # the zero-thickness square plate: DNV-RP-H103's C_A = 0.579 (3 digits) bracketed by the estimate
    reference = 0.579 * np.pi / 4 * RHO
    assert abs(matrix[5, 5] - reference) < estimate[5, 5] + 1e-3 * reference
    assert np.array(data["extrapolated_matrix"])[5, 5] == pytest.approx(reference, rel=5e-3)
    assert data["sheet"]["mid_surface_of_thickness_m"] == pytest.approx(0.005)
    assert data["hull"]["volume_m3"] == pytest.approx(0.005)  # the closed plate's, for exports' default point
    # the same plate as an open sheet file (its mid-surface, 4 x 4 cells): the same physics
    open_path = tmp_path / "sheet.obj"
    sheet = rectangle_sheet(1.0, 1.0, 4)
    trimesh.Trimesh(sheet.vertices, sheet.faces, process=False).export(open_path)
    code, out, err = _cli(["added-mass", open_path, "--thin-sheet", "--rho", RHO, "--order", "marine",
                           "--sheet-panels", 100], capsys)
    assert code == 0, err
    assert "an open sheet" in out
    import re

    row = re.search(r"M3 \(w\)\s+(\S+)\s+(\S+)\s+\S+%\s+(\S+)\s+kg", out)
    value, estimate, extrapolated = (float(x) for x in row.groups())
    assert abs(value - reference) < estimate and extrapolated == pytest.approx(reference, rel=5e-3)


def test_cli_thin_sheet_errors_name_the_fix(tmp_path, capsys):
    thick = tmp_path / "cube.stl"
    trimesh.creation.box((1.0, 1.0, 1.0)).export(thick)
    out_json = tmp_path / "x.json"
    for argv, message in (
        (["--hull", "sphere", "--thin-sheet"], r"--thin-sheet needs a mesh file.*--hull\) is a closed body"),
        ([thick, "--thin-sheet", "--json", out_json], r"not a thin plate .* solve it as a closed body"),
        ([thick, "--thin-sheet", "--point", "centroid"], r"a sheet has no volume: give the point as X,Y,Z"),
        ([thick, "--thin-sheet", "--extrapolate"], r"--extrapolate does not apply to --thin-sheet"),
        ([thick, "--sheet-panels", 100], r"--sheet-panels applies to --thin-sheet"),
        ([thick, "--thin-sheet", "--sheet-panels", 2], r"--sheet-panels must be a panel count between 4 and"),
    ):
        code, out, err = _cli(["added-mass", *argv], capsys)
        assert code == 2 and re_search(message, err), (argv, err)
    assert not out_json.exists()


# -- a closed hull and a sheet apart from it (bem.thin_sheet.added_mass_with_sheets)


def test_source_velocity_is_the_gradient_of_the_exact_single_layer():
    from bem.kernels import single_layer_exact
    from bem.thin_sheet import source_velocity

    rng = np.random.default_rng(5)
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, 0.1], [0.2, 0.9, -0.1]])
    panels = Panels.from_mesh(np.vstack([tri, tri + 5.0, tri + 9.0, tri - 7.0]), np.arange(12).reshape(4, 3))
    h = 1e-6
    for x in rng.normal(0.3, 0.6, size=(8, 3)):
        s = [single_layer_exact(*(x + sign * h * e), panels, 0) for e in np.eye(3) for sign in (1, -1)]
        gradient = (np.array(s[0::2]) - np.array(s[1::2])) / (2 * h)
        np.testing.assert_allclose(source_velocity(*x, panels, 0), gradient, rtol=1e-6, atol=1e-9)


def _disk_at(x, radius=0.3, rings=6):
    disk = disk_sheet(radius, rings)
    return validate_sheet(disk.vertices + np.array([x, 0.0, 0.0]), disk.faces, name=f"disk_at_{x:g}")


def test_a_sphere_and_a_distant_disk_tend_to_the_sum_of_their_tensors():
    # DESIGN.md: far apart, the tensor of two bodies moving together is the sum of theirs plus a
    # dipole interaction of order (a/c)^3; measured on the heave term (disk broadside): +11.1,
    # +1.23, +0.151 kg at c = 1, 2, 4 m (ratios 9.0, 8.2)
    from bem import added_mass
    from bem.thin_sheet import added_mass_with_sheets
    from hulls import sphere

    ball = sphere(0.5, 600)
    alone = added_mass(ball, RHO, symmetry=None).matrix
    interaction = []
    for c in (2.0, 4.0):
        disk = _disk_at(c)
        both = added_mass_with_sheets(ball, disk, RHO)
        parts = alone + thin_sheet_added_mass(disk, RHO).matrix
        interaction.append(both.matrix[5, 5] - parts[5, 5])
        scale = np.abs(both.matrix).max()
        assert both.asymmetry < 1e-3 and both.min_eigenvalue > -1e-10 * scale
        # every entry against its diagonal terms: measured 3.7e-3 at c = 2, 4.6e-4 at c = 4 (ratio 8.1)
        diag = np.abs(np.diag(parts))
        assert np.all(np.abs(both.matrix - parts) <= 0.06 / c**3 * np.sqrt(np.outer(diag, diag)) + 1e-9 * scale)
    assert interaction[1] > 0 and 6.5 < interaction[0] / interaction[1] < 10.0
    # the shift law, as for one body
    p = np.array([0.2, -0.3, 0.4])
    np.testing.assert_allclose(added_mass_with_sheets(ball, disk, RHO, point=p).matrix,
                               both.tensor.about(p).matrix, atol=1e-10 * scale)


def test_the_hull_sheet_interaction_matches_the_closed_two_part_body():
    # the same sphere and disk at c = 1 m, the disk also as a closed plate 4 mm thick (a second
    # closed part, solved with the sphere by the closed-body BEM): the interaction terms
    # (both - sphere alone - disk alone) agree, measured M33 11.07 against 11.12 kg (0.5 %), J22
    # 0.1158 against 0.1169 kg m^2 (1 %); the thickness and the plate's rim panels differ
    import warnings

    from bem import added_mass
    from bem.thin_sheet import added_mass_with_sheets
    from hulls import sphere

    ball = sphere(0.5, 600)
    disk = _disk_at(1.0)
    plate = thicken(disk, 0.004)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plate's thin-part warnings
        two = validate_hull(np.vstack([ball.vertices, plate.vertices]),
                            np.vstack([ball.faces, plate.faces + ball.n_vertices]))
    alone = added_mass(ball, RHO, symmetry=None).matrix
    coupled = added_mass_with_sheets(ball, disk, RHO).matrix - alone - thin_sheet_added_mass(disk, RHO).matrix
    closed = added_mass(two, RHO, symmetry=None).matrix - alone - added_mass(plate, RHO, symmetry=None).matrix
    assert two.n_parts == 2 and coupled[5, 5] > 10.0
    assert coupled[5, 5] == pytest.approx(closed[5, 5], rel=0.02)
    assert coupled[1, 1] == pytest.approx(closed[1, 1], rel=0.03)


def test_a_sheet_touching_the_hull_is_refused_with_the_fix():
    from bem.thin_sheet import added_mass_with_sheets
    from hulls import sphere

    ball = sphere(0.5, 200)
    for disk in (_disk_at(0.8), _disk_at(0.0, radius=0.2)):  # its rim on the sphere; inside it
        with pytest.raises(BemInputError, match=r"touches or enters the hull.*attached to a hull is not supported"):
            added_mass_with_sheets(ball, disk, RHO)
