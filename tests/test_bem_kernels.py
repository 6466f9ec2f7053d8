"""Panel integrals and operators of bem/ against the slow references of tests/naive.py."""

import numpy as np
import pytest
import trimesh

import naive
from bem import kernels as K
from bem.operators import (
    BemNumericalError,
    PanelGeometry,
    QuadratureRule,
    assemble_direct,
    double_layer_operator,
    single_layer_operator,
)

# One scalene, tilted triangle (m); its centroid, unit normal and radius.
TRI = np.array([[0.1, -0.2, 0.05], [1.3, 0.1, 0.25], [0.4, 0.95, -0.15]])


def _geometry_of(tri):
    """A PanelGeometry whose panel 0 is ``tri`` (the other three only make from_mesh accept it)."""
    v = np.vstack([tri, tri.mean(axis=0) - unit(tri)])
    return PanelGeometry.from_mesh(v, np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]]))


def unit(tri):
    return naive.unit_normal(*tri)


@pytest.fixture(scope="module")
def geom():
    return _geometry_of(TRI)


def _random_points(rng, geom, ratios, count):
    """Targets at distance ratio * radius from the centroid, in random directions."""
    c = geom.centroids[0]
    rho = np.sqrt(geom.radius2[0])
    out = []
    for r in ratios:
        d = rng.normal(size=(count, 3))
        d /= np.linalg.norm(d, axis=1)[:, None]
        out.append(c + r * rho * d)
    return np.vstack(out)


def test_single_layer_far_matches_gauss(rng, geom):
    # Far targets (3-20 radii): a 30x30 product Gauss rule is exact to round-off
    # for the smooth integrand, so the closed form must agree to ~1e-13.
    for x in _random_points(rng, geom, [3.0, 7.0, 20.0], 5):
        ref = naive.single_layer(x, *TRI, order=30)
        assert K.single_layer_exact(*x, geom, 0) == pytest.approx(ref, rel=1e-12)


def test_single_layer_near_matches_refined_gauss(rng, geom):
    # Near targets (0.3-1.5 radii, some above the panel, some beside it): the
    # reference splits the panel into 4^4 pieces; its own error is ~1e-11 here.
    for x in _random_points(rng, geom, [0.3, 0.7, 1.5], 4):
        ref = naive.single_layer_refined(x, *TRI, order=16, levels=4)
        assert K.single_layer_exact(*x, geom, 0) == pytest.approx(ref, rel=1e-9)


def test_single_layer_in_plane_outside_panel(geom):
    # Coplanar target off the triangle (as for neighbouring panels on a flat
    # region of a hull): d = 0, only the log terms remain.
    c = geom.centroids[0]
    e = TRI[1] - TRI[0]
    for x in (TRI[0] - 0.5 * e, TRI[1] + 0.3 * e, c + 2.0 * (TRI[2] - c)):
        ref = naive.single_layer_refined(x, *TRI, order=16, levels=4)
        assert K.single_layer_exact(*x, geom, 0) == pytest.approx(ref, rel=1e-9)


def test_single_layer_self_value_matches_polar_quadrature(geom):
    # Weakly singular self integral: polar coordinates about the point remove
    # the singularity, 64 Gauss points per sub-triangle give ~1e-15.
    for bary in ([1 / 3, 1 / 3, 1 / 3], [0.2, 0.5, 0.3], [0.05, 0.05, 0.9]):
        x = np.asarray(bary) @ TRI
        ref = naive.single_layer_self(x, *TRI)
        assert K.single_layer_exact(*x, geom, 0) == pytest.approx(ref, rel=1e-12)


def test_single_layer_equilateral_self_value():
    # Closed form for the centroid of an equilateral triangle of side s:
    # integral 1/r dS = 3 t ln((R + l)/(R - l)) with t = s/(2 sqrt 3), l = s/2,
    # R = s/sqrt 3, and (R + l)/(R - l) = (2 + sqrt 3)^2, i.e. s sqrt(3) ln(2 + sqrt 3).
    s = 0.7
    tri = np.array([[0, 0, 0], [s, 0, 0], [s / 2, s * np.sqrt(3) / 2, 0]])
    g = _geometry_of(tri)
    exact = s * np.sqrt(3) * np.log(2 + np.sqrt(3)) / (4 * np.pi)
    assert K.single_layer_exact(*g.centroids[0], g, 0) == pytest.approx(exact, rel=1e-14)


def test_quadrature_rules_converge_at_their_order(geom):
    # Along a fixed direction, the centroid rule errs as (rho/r)^2 relative,
    # the 3-point rule and the multipole expansion (both exact for quadratics) as (rho/r)^3.
    # A direction 63 degrees off the normal: near the normal or in the plane the
    # odd (third-order) term vanishes by symmetry and the fourth order would show.
    c = geom.centroids[0]
    rho = np.sqrt(geom.radius2[0])
    tangent = TRI[1] - TRI[0]
    direction = geom.normals[0] + 2.0 * tangent / np.linalg.norm(tangent)
    direction /= np.linalg.norm(direction)
    ratios = np.array([8.0, 16.0, 32.0])
    errs = {"centroid": [], "gauss3": [], "quadrupole": []}
    for r in ratios:
        x = c + r * rho * direction
        exact = naive.single_layer(x, *TRI, order=30)
        errs["centroid"].append(abs(K.single_layer_centroid(*x, geom, 0) / exact - 1))
        errs["gauss3"].append(abs(K.single_layer_gauss3(*x, geom, 0) / exact - 1))
        errs["quadrupole"].append(abs(K.single_layer_quadrupole(*x, geom, 0) / exact - 1))
    for name, order in (("centroid", 2), ("gauss3", 3), ("quadrupole", 3)):
        slopes = -np.diff(np.log(errs[name])) / np.log(2.0)
        # observed: centroid 2.0, 2.0; 3-point 3.2, 3.1; multipole 2.8, 2.9 (pre-asymptotic, tending to 3)
        assert np.all(slopes > order - 0.3) and np.all(slopes < order + 0.5), (name, slopes)
    assert errs["quadrupole"][0] < 1e-4


def test_moments_are_second_moments(geom):
    # The stored tensor equals a product-Gauss integral of (y - c)(y - c)^T.
    pts, w = naive.triangle_rule(*TRI, order=8)
    d = pts - geom.centroids[0]
    I = np.einsum("q,qa,qb->ab", w, d, d)
    m = geom.moments[0]
    assert np.allclose([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]], m, rtol=1e-13, atol=1e-16)


def test_solid_angle_matches_quadrature_off_panel(rng, geom):
    for x in _random_points(rng, geom, [0.4, 1.0, 3.0, 15.0], 4):
        ref = naive.solid_angle_refined(x, *TRI, order=16, levels=4)
        assert K.solid_angle(*x, geom, 0) == pytest.approx(ref, rel=1e-9, abs=1e-13)


def test_solid_angle_sign_and_limits(geom):
    # Seen from just outside the panel (fluid side, along +n) it tends to -2 pi,
    # from just behind it to +2 pi; far along the axis it is A cos / r^2.
    c, n, A = geom.centroids[0], geom.normals[0], geom.areas[0]
    h = 1e-9
    assert K.solid_angle(*(c + h * n), geom, 0) == pytest.approx(-2 * np.pi, rel=1e-7)
    assert K.solid_angle(*(c - h * n), geom, 0) == pytest.approx(2 * np.pi, rel=1e-7)
    far = 1e4
    assert K.solid_angle(*(c - far * n), geom, 0) == pytest.approx(A / far**2, rel=1e-7)


def _rough_sphere(rng, subdivisions=2, noise=0.08):
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    v = m.vertices * (1.0 + noise * rng.uniform(-1, 1, size=(len(m.vertices), 1)))
    return v, m.faces


def test_double_layer_rows_sum_to_minus_half_on_closed_mesh(rng):
    # Sum over the panels of a closed polyhedron of the solid angles seen from a
    # point on a face is exactly 2 pi (the own face contributes its principal value 0).
    v, f = _rough_sphere(rng)
    g = PanelGeometry.from_mesh(v, f)
    D = double_layer_operator(g)
    assert np.abs(D.sum(axis=1) + 0.5).max() < 1e-12
    assert np.all(np.diag(D) == 0.0)
    # The matrix of the direct formulation: rows sum to exactly 1.
    A, _ = assemble_direct(g, np.ones((g.n_panels, 6)))
    assert np.abs(A.sum(axis=1) - 1.0).max() < 1e-12


def test_double_layer_off_surface_is_indicator(rng):
    # -sum_j D(x) = 1 inside the body, 0 outside (Gauss), for any closed surface.
    v, f = _rough_sphere(rng)
    g = PanelGeometry.from_mesh(v, f)
    inside = 0.5 * rng.uniform(-1, 1, size=(5, 3)) / np.sqrt(3)
    outside = rng.normal(size=(5, 3))
    outside *= (1.5 + rng.uniform(size=(5, 1))) / np.linalg.norm(outside, axis=1)[:, None]
    D = double_layer_operator(g, points=np.vstack([inside, outside]))
    assert np.allclose(-D.sum(axis=1), [1] * 5 + [0] * 5, atol=1e-12)


def test_assembly_matches_dense_quadrature_reference(rng):
    # The whole fused assembly against quadrature only (no closed forms).
    v, f = _rough_sphere(rng, subdivisions=1)
    g = PanelGeometry.from_mesh(v, f)
    q = rng.normal(size=(g.n_panels, 6))
    A_ref, b_ref, D_ref, S_ref = naive.dense_direct_system(v, f, q, order=12, levels_near=2)
    A, b = assemble_direct(g, q, rule=QuadratureRule(near=np.inf))
    assert np.abs(A - A_ref).max() < 1e-9
    assert np.abs(b - b_ref).max() < 1e-9 * np.abs(b_ref).max()
    assert np.abs(single_layer_operator(g, rule=QuadratureRule(near=np.inf)) - S_ref).max() < 1e-9 * S_ref.max()
    # The default rule (multipole beyond 6 radii) stays within its O((1/6)^3) truncation.
    S = single_layer_operator(g)
    assert np.abs(S - S_ref).max() < 1e-4 * S_ref.max()
    _, b_default = assemble_direct(g, q)
    assert np.abs(b_default - b_ref).max() < 1e-4 * np.abs(b_ref).max()
    # The public single-layer operator (Wilton form near) and the fused assembly
    # (Newman form near) apply the same rule: equal to round-off.
    assert np.abs(b_default + S @ q).max() < 1e-12 * np.abs(b_default).max()


def test_degenerate_panel_is_rejected():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 4], [0, 4, 3]])
    with pytest.raises(ValueError, match="degenerate .*faces \\[0\\]"):
        PanelGeometry.from_mesh(v, f)


@pytest.mark.parametrize("vertices, faces, message", [
    (np.zeros((4, 2)), np.zeros((4, 3), int), "vertices` of shape"),
    (np.zeros((4, 3)), np.zeros((4, 4), int), "triangles only"),
    (np.zeros((4, 3)), np.array([[0, 1, 5]] * 4), "outside 0..3"),
    (np.full((4, 3), np.nan), np.array([[0, 1, 2]] * 4), "NaN or inf"),
])
def test_bad_mesh_messages(vertices, faces, message):
    with pytest.raises(ValueError, match=message):
        PanelGeometry.from_mesh(vertices, faces)


def test_kernel_nan_is_reported_with_cause(geom):
    broken = geom._replace(tri=np.full_like(geom.tri, np.nan))
    with pytest.raises(BemNumericalError, match="overlapping or degenerate panels"):
        double_layer_operator(broken)
    with pytest.raises(BemNumericalError, match="overlapping or degenerate panels"):
        assemble_direct(broken, np.ones((broken.n_panels, 6)))


def test_fused_panel_integrals_match_wilton_and_quadrature(rng, geom):
    # The assembly's Newman form (edge logarithms + h Omega) against the
    # independent Wilton et al. form and the quadrature references.
    points = _random_points(rng, geom, [0.3, 1.0, 4.0, 30.0], 3)
    for x in points:
        omega, s = K.panel_integrals(*x, geom, 0, False)
        assert omega == pytest.approx(K.solid_angle(*x, geom, 0), rel=1e-13, abs=1e-16)
        assert s == pytest.approx(K.single_layer_exact(*x, geom, 0), rel=1e-12)
        assert s == pytest.approx(naive.single_layer_refined(x, *TRI, order=16, levels=4), rel=1e-9)
    for bary in ([1 / 3, 1 / 3, 1 / 3], [0.05, 0.05, 0.9]):
        x = np.asarray(bary) @ TRI
        omega, s = K.panel_integrals(*x, geom, 0, True)
        assert omega == 0.0
        assert s == pytest.approx(naive.single_layer_self(x, *TRI), rel=1e-12)


def test_series_arctangent_equals_atan2():
    # The short series is used below |t| = 0.05; it must agree with atan2 to round-off there.
    t = np.concatenate([np.linspace(-0.0499, 0.0499, 101), [1e-12, -3e-7]])
    for den in (1.0, 7.5):
        for tt in t:
            assert K._atan2(tt * den, den) == pytest.approx(np.arctan2(tt * den, den), rel=5e-16, abs=1e-300)  # 1-2 ulp


def test_matmat6_matches_numpy(rng):
    from bem.operators import matmat6

    for m, n, k in ((7, 7, 6), (8, 5, 3), (1, 4, 1)):
        A = rng.normal(size=(m, n))
        x = rng.normal(size=(n, k))
        assert np.allclose(matmat6(A, x), A @ x, rtol=1e-13, atol=1e-13)
    with pytest.raises(ValueError, match="k <= 6"):
        matmat6(np.ones((3, 3)), np.ones((3, 7)))


def test_assembly_is_identical_for_any_thread_count(rng):
    # Each row is computed by one thread, in panel order: no races, no
    # thread-dependent summation order, so the results agree bit for bit.
    import numba

    v, f = _rough_sphere(rng, subdivisions=2)
    g = PanelGeometry.from_mesh(v, f)
    q = rng.normal(size=(g.n_panels, 6))
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        A1, b1 = assemble_direct(g, q)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        A2, b2 = assemble_direct(g, q)
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(A1, A2) and np.array_equal(b1, b2)


def test_matrix_too_large_names_the_fix():
    from bem.operators import allocate_matrix as _allocate_matrix

    # 10^6 panels: an 8 TB dense matrix, refused by the kernel's overcommit heuristic.
    with pytest.raises(MemoryError, match="needs 8000.0 GB.*matrix-free"):
        _allocate_matrix(10**6)
    a = _allocate_matrix(3000)  # 72 MB: the mmap path, an ordinary writable C array
    a[:] = 1.0
    assert a.flags.c_contiguous and a.flags.writeable and a.sum() == 9e6


def test_assembly_against_another_panel_set_is_the_image_operator(rng):
    """assemble_direct(panels, q, sources=image): the rows at this mesh's centroids against the mirror image of
    the mesh in the plane z = -1.5 are -D_image and -S_image q, no 1/2, and (a closed image seen from outside)
    the matrix rows sum to 0."""
    v, f = _rough_sphere(rng, subdivisions=2)
    g = PanelGeometry.from_mesh(v, f)
    mirrored = v * np.array([1.0, 1.0, -1.0]) - np.array([0.0, 0.0, 3.0])
    image = PanelGeometry.from_mesh(mirrored, np.asarray(f)[:, ::-1])  # reversed faces: normals out of the image
    q = rng.normal(size=(image.n_panels, 6))
    matrix, rhs = assemble_direct(g, q, sources=image)
    d = double_layer_operator(image, points=g.centroids)
    s = single_layer_operator(image, points=g.centroids, rule=QuadratureRule())
    np.testing.assert_allclose(matrix, -d, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(rhs, -s @ q, rtol=1e-10, atol=1e-12 * np.abs(rhs).max())
    assert np.abs(matrix.sum(axis=1)).max() < 1e-12  # every centroid is outside the image body
