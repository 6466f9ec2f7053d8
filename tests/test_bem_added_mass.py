"""The six radiation problems and the added-mass tensor: analytic values, rates, invariances."""

import numpy as np
import pytest
import trimesh

import bem
from kirchhoff.inertia import SpatialInertia
from kirchhoff.lamb import lamb_ellipsoid
from kirchhoff.se3 import so3_exp


def icosphere(subdivisions, radius=1.0):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.array(m.vertices), np.array(m.faces)


def ellipsoid_mesh(axes, subdivisions):
    """Affine image of the icosphere: vertices on the ellipsoid, panels smaller where it curves more.

    An affine map keeps volume ratios, so the relative volume deficit of the
    inscribed polyhedron is the sphere's (0.86 % at 1280 panels, 0.22 % at 5120).
    """
    v, f = icosphere(subdivisions)
    return v * np.asarray(axes, dtype=float), f


def volume(v, f):
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


def rough_mesh(rng, subdivisions=3):
    """A mesh with no symmetry at all: noisy icosphere stretched, rotated and moved off the origin."""
    v, f = icosphere(subdivisions)
    v = v * (1.0 + 0.05 * rng.uniform(-1, 1, size=(len(v), 1))) * np.array([1.6, 1.0, 0.7])
    Q = so3_exp(rng.normal(size=3))
    return v @ Q.T + np.array([0.7, -0.4, 0.3]), f


@pytest.fixture(scope="module")
def sphere_results():
    """Unit sphere at 320, 1280 and 5120 panels (h halves each time), rho = 1."""
    return [bem.added_mass(icosphere(s), rho=1.0) for s in (2, 3, 4)]


def test_translating_sphere_potential(sphere_results):
    # phi_u = -(a/2) cos(theta) on the surface (dipole of strength a^3/2); the
    # collocation error of constant panels is O(h^2): ~4x smaller per level.
    errs = []
    for res in sphere_results:
        c = res.solution.centroids
        exact = -0.5 * c / np.linalg.norm(c, axis=1)[:, None]
        errs.append(np.abs(res.potentials[:, 3:] - exact).max())
    assert errs[1] < 2e-3
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.0)), ratios


def test_sphere_added_mass_converges_at_second_order(sphere_results):
    # M = rho V/2 I, J = D = 0 about the centre. Error sources: the inscribed
    # polyhedron (volume deficit ~ h^2) and constant-panel collocation (~ h^2),
    # so the log-log slope in the mean panel size h must be 2: assert 1.8..2.2.
    exact = 2.0 * np.pi / 3.0
    h, err = [], []
    for res in sphere_results:
        M = np.diag(res.M)
        assert np.ptp(M) < 1e-12 * exact  # icosphere: the three directions are equivalent
        err.append(abs(M[0] / exact - 1.0))
        h.append(np.sqrt(res.solution.areas.mean()))
        # J and D vanish by the mesh's mirror symmetry (to round-off), J by the
        # sphere's rotation invariance up to discretisation (~h^2 relative to a^2 M).
        assert np.abs(res.D).max() < 1e-12 * exact
        assert np.abs(res.J).max() < 1e-3 * exact
    slope = np.polyfit(np.log(h), np.log(err), 1)[0]
    assert 1.8 < slope < 2.2, (slope, err)
    assert err[-1] < 1.5e-3  # 5120 panels: -0.127 % (volume deficit of the mesh alone: -0.216 %)


def test_sphere_error_is_the_facet_geometry(sphere_results):
    # Error budget: integrating the EXACT sphere potential -(a/2) cos(theta)
    # over the inscribed facets (their normals and areas, as the BEM does) is
    # already off by about the facet area deficit; the BEM potential adds less
    # than 10 % of the total error on top (1280 panels: -0.479 % of -0.510 %;
    # 5120: -0.120 % of -0.127 %). So the dominant term is the mesh, not the solve.
    exact = 2.0 * np.pi / 3.0
    for res in sphere_results[1:]:
        sol = res.solution
        c, n, A = sol.centroids, sol.normals, sol.areas
        phi_exact = -0.5 * c[:, 0] / np.linalg.norm(c, axis=1)
        m_exact_phi = -np.sum(phi_exact * n[:, 0] * A)
        total = res.M[0, 0] - exact
        from_potential = res.M[0, 0] - m_exact_phi
        assert total < 0 and abs(from_potential) < 0.1 * abs(total), (total, from_potential)
        area_deficit = 1.0 - A.sum() / (4.0 * np.pi)
        assert abs(m_exact_phi / exact - 1.0 + area_deficit) < 0.1 * area_deficit


@pytest.mark.parametrize("axes, subdivisions", [
    ((2.0, 1.0, 1.0), 3),   # prolate spheroid (J1 = 0)
    ((1.0, 1.0, 0.4), 3),   # oblate spheroid (J3 = 0)
    ((1.5, 1.0, 0.7), 3),   # triaxial
    ((3.0, 1.0, 0.5), 4),   # the benchmark triaxial shape, 5120 panels
    ((1.0, 1.0, 0.1), 4),   # thin oblate: opposite faces 0.2 apart, near-singular integrals
])
def test_lamb_ellipsoid(axes, subdivisions):
    v, f = ellipsoid_mesh(axes, subdivisions)
    rho = 1025.0
    res = bem.added_mass((v, f), rho=rho)
    exact = lamb_ellipsoid(axes, rho).matrix
    # Tolerance from the mesh itself: the dominant error is the inscribed
    # polyhedron, measured by its relative volume deficit delta (~ h^2). Over
    # spheres and ellipsoids of aspect up to 6, meshes of 320-5120 panels, the
    # diagonal errors are 0.6-2.2 delta; assert 2.5 delta.
    delta = 1.0 - volume(v, f) / (4.0 / 3.0 * np.pi * np.prod(axes))
    assert 0 < delta < 0.01
    diag, ex = np.diag(res.matrix), np.diag(exact)
    for block in (slice(0, 3), slice(3, 6)):
        scale = ex[block].max()
        for d, e in zip(diag[block], ex[block]):
            if e > 1e-9 * scale:
                assert abs(d / e - 1.0) < 2.5 * delta, (axes, d, e, delta)
            else:  # a spheroid's roll about its axis: zero up to discretisation
                assert abs(d) < 1e-4 * scale
    # Off-diagonal terms: zero by the mesh's three mirror planes, to round-off.
    off = res.matrix - np.diag(diag)
    assert np.abs(off).max() < 1e-12 * np.abs(diag).max()


def test_shifted_point_follows_eq_2_17(rng):
    # Moving O changes only the Neumann columns, linearly: the discrete tensor
    # obeys JJ_A = Ad(1, r_A)^T JJ_O Ad(1, r_A) to round-off, raw and symmetrised.
    mesh = rough_mesh(rng)
    O = np.zeros(3)
    A = np.array([1.3, -0.8, 2.1])
    res_O = bem.added_mass(mesh, rho=1000.0, point=O)
    res_A = bem.added_mass(mesh, rho=1000.0, point=A)
    expected = res_O.tensor.about(A)
    scale = np.abs(expected.matrix).max()
    assert np.abs(res_A.matrix - expected.matrix).max() < 1e-10 * scale
    raw = SpatialInertia(res_O.raw_matrix, O).about(A).matrix
    assert np.abs(res_A.raw_matrix - raw).max() < 1e-10 * scale
    assert np.allclose(res_A.tensor.point, A)


@pytest.mark.parametrize("proper", [True, False])
def test_rotated_mesh_gives_rotated_tensor(rng, proper):
    # A body mapped by x -> Q x: JJ_Q = Ad_Q JJ Ad_Q^T (eq. 2.18), also for a
    # reflection (det Q = -1; the faces are reversed to keep normals outward).
    v, f = rough_mesh(rng)
    Q = so3_exp(rng.normal(size=3))
    if not proper:
        Q = Q @ np.diag([1.0, 1.0, -1.0])
        f_q = f[:, ::-1].copy()
    else:
        f_q = f
    point = np.array([0.2, 0.1, -0.3])
    res = bem.added_mass((v, f), rho=1.0, point=point)
    res_q = bem.added_mass((v @ Q.T, f_q), rho=1.0, point=Q @ point)
    expected = res.tensor.rotated(Q)
    assert np.abs(res_q.matrix - expected.matrix).max() < 1e-10 * np.abs(expected.matrix).max()


def test_symmetric_positive_and_diagnostics(rng):
    mesh = rough_mesh(rng)
    res = bem.added_mass(mesh, rho=1025.0, point=(0.5, 0.5, 0.5))
    assert np.array_equal(res.matrix, res.matrix.T)
    # The raw tensor is symmetric up to discretisation error only.
    assert 0.0 < res.asymmetry < 1e-2
    assert res.asymmetry == pytest.approx(SpatialInertia(res.raw_matrix).asymmetry(), rel=1e-12)
    assert res.min_eigenvalue > 0.0
    res.tensor.check_positive(definite=True)
    assert res.tensor.label == "fluid (BEM)" and res.tensor.rho == 1025.0
    assert res.panels == len(mesh[1]) and res.potentials.shape == (res.panels, 6)
    assert res.method == "direct" and res.iterations == 0
    assert res.time_assembly_s > 0 and res.time_solve_s > 0
    # Kinetic energy is positive for any motion: T = -rho/2 sum phi dphi/dn dA.
    Omega = rng.normal(size=6)
    sol = res.solution
    phi, q = sol.potentials @ Omega, sol.neumann @ Omega
    assert -0.5 * 1025.0 * np.sum(phi * q * sol.areas) == pytest.approx(res.tensor.energy(Omega), rel=1e-2)


def test_gmres_matches_direct(rng):
    mesh = rough_mesh(rng)
    direct = bem.solve_potentials(*mesh, method="direct")
    gmres = bem.solve_potentials(*mesh, method="gmres")
    assert gmres.method == "gmres" and 0 < gmres.iterations < 30
    assert gmres.residual < 1e-9
    assert np.abs(gmres.potentials - direct.potentials).max() < 1e-8 * np.abs(direct.potentials).max()
    assert bem.solve_potentials(*icosphere(1), method="auto").method == "direct"


def test_centroid_point(rng):
    v, f = icosphere(3, radius=0.5)
    c = np.array([2.0, -1.0, 0.5])
    res = bem.added_mass((v + c, f), rho=1.0, point="centroid")
    assert np.allclose(res.point, c, atol=1e-12)
    # About its own centre a sphere has D = 0 (to round-off on this symmetric mesh).
    assert np.abs(res.D).max() < 1e-12 * res.M.max()
    res_origin = bem.added_mass((v + c, f), rho=1.0)
    assert np.abs(res_origin.tensor.about(c).matrix - res.matrix).max() < 1e-10 * res.M.max()


@pytest.mark.parametrize("rho", [0.0, -1.0, np.nan, np.inf, "1025", None, True])
def test_bad_rho(rho):
    with pytest.raises(ValueError, match="rho must be a positive finite density in kg/m\\^3"):
        bem.added_mass(icosphere(1), rho=rho)


@pytest.mark.parametrize("point, message", [
    ("center", "three coordinates in m or the string \"centroid\""),
    ((1.0, 2.0), "three finite body coordinates in m"),
    ((0.0, np.nan, 0.0), "three finite body coordinates in m"),
])
def test_bad_point(point, message):
    with pytest.raises(ValueError, match=message):
        bem.added_mass(icosphere(1), point=point)


def test_bad_method_and_input():
    with pytest.raises(ValueError, match="Unknown method 'lu'; expected one of 'auto', 'direct', 'gmres'"):
        bem.added_mass(icosphere(1), method="lu")
    with pytest.raises(TypeError, match="hulls.Hull or a \\(vertices, faces\\) pair"):
        bem.added_mass(np.zeros((4, 3)))
    v, f = icosphere(1)
    with pytest.raises(ValueError, match="normals point inwards"):
        bem.added_mass((v, f[:, ::-1]), point="centroid")


def test_solution_arrays():
    v, f = icosphere(1)
    res = bem.added_mass((v, f), rho=1000.0, point=(0.1, 0.0, 0.0))
    a = res.solution_arrays()
    assert np.array_equal(a["faces"], f) and np.array_equal(a["vertices"], v)
    assert a["potentials"].shape == (80, 6) and float(a["rho"]) == 1000.0
    assert np.array_equal(a["matrix"], res.matrix) and np.array_equal(a["point"], [0.1, 0.0, 0.0])
    # The exact fluid energy of any motion from the arrays alone: -rho/2 sum phi dphi/dn dA.
    Omega = np.array([0.1, 0.2, -0.3, 1.0, 0.5, -0.2])
    T = -0.5 * 1000.0 * np.sum((a["potentials"] @ Omega) * (a["neumann"] @ Omega) * a["areas"])
    assert T == pytest.approx(0.5 * Omega @ res.raw_matrix @ Omega, rel=1e-12)
    with pytest.raises(ValueError, match="not the mesh that was solved"):
        res.solution_arrays(type("H", (), {"vertices": v * 2.0, "faces": f})())


@pytest.mark.parametrize("make, axes", [
    (lambda g: g.sphere(1.0, 2000), (1.0, 1.0, 1.0)),
    (lambda g: g.spheroid(2.0, 1.0, 2000), (2.0, 1.0, 1.0)),
    (lambda g: g.ellipsoid((3.0, 1.0, 0.5), 2000), (3.0, 1.0, 0.5)),
])
def test_hull_generators_against_lamb(make, axes):
    # The project's relaxed (uniform-panel) meshes, passed as hulls.Hull. Same
    # criterion as above; on these meshes the errors are 0.6-2.2 delta.
    from hulls import generators

    hull = make(generators)
    res = bem.added_mass(hull, rho=1.0, point="centroid", symmetry=None)
    assert np.allclose(res.point, hull.volume_centroid) and np.abs(res.point).max() < 1e-12
    delta = 1.0 - hull.volume / (4.0 / 3.0 * np.pi * np.prod(axes))
    exact = np.diag(lamb_ellipsoid(axes, 1.0).matrix)
    diag = np.diag(res.matrix)
    for block in (slice(0, 3), slice(3, 6)):
        scale = exact[block].max()
        for d, e in zip(diag[block], exact[block]):
            if e > 1e-9 * scale:
                assert abs(d / e - 1.0) < 2.5 * delta, (axes, d, e, delta)
            else:  # zero roll inertia of a body of revolution: relative to a^2 M
                assert abs(d) < 1e-4 * max(scale, exact[3:].max() * max(axes) ** 2)
    assert res.method == "gmres" and res.iterations < 20
    assert res.solution.residual < 1e-9


def test_progress_bar_does_not_change_the_result(capsys):
    mesh = icosphere(2)
    quiet = bem.added_mass(mesh, rho=1.0)
    shown = bem.added_mass(mesh, rho=1.0, progress=True)
    assert np.array_equal(quiet.raw_matrix, shown.raw_matrix)
    assert "BEM assembly" in capsys.readouterr().err


def test_result_from_a_solution_scales_with_rho():
    # The tensor is linear in rho; building it from a stored solution gives the same numbers.
    mesh = icosphere(2)
    sol = bem.solve_potentials(*mesh, point=(0.1, 0.2, 0.3))
    a = bem.added_mass_from_solution(sol, 1000.0)
    b = bem.added_mass(mesh, rho=1025.0, point=(0.1, 0.2, 0.3), symmetry=None)
    assert np.allclose(a.matrix * 1.025, b.matrix, rtol=1e-12, atol=1e-12 * np.abs(b.matrix).max())
    assert np.allclose(a.tensor.scaled_density(1025.0).matrix, b.matrix, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="rho must be a positive finite density"):
        bem.added_mass_from_solution(sol, -1.0)


def test_open_or_inward_mesh_is_refused():
    v, f = icosphere(2)
    with pytest.raises(ValueError, match="normals point into the body"):
        bem.added_mass((v, f[:, ::-1]))
    with pytest.raises(ValueError, match="not closed or not consistently oriented near"):
        bem.added_mass((v, f[1:]))  # one face missing
    flipped = f.copy()
    flipped[:10] = flipped[:10, ::-1]
    with pytest.raises(ValueError, match="not closed or not consistently oriented near"):
        bem.added_mass((v, flipped))
