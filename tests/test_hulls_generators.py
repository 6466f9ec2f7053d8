"""Tests of hulls.generators: closed outward meshes on the exact surfaces, panel counts, quality."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.special import ellipeinc, ellipkinc

from hulls.generators import GENERATORS, PANEL_TOLERANCE, ellipsoid, generate, sphere, spheroid
from hulls.mesh import MeshError


def ellipsoid_area(a, b, c):
    """Surface area of an ellipsoid, Legendre's formula with incomplete elliptic integrals."""
    a, b, c = sorted((a, b, c), reverse=True)
    if a == c:
        return 4.0 * math.pi * a * a
    phi = math.acos(c / a)
    m = (a * a * (b * b - c * c)) / (b * b * (a * a - c * c))
    return 2.0 * math.pi * c * c + 2.0 * math.pi * a * b / math.sin(phi) * (
        ellipeinc(phi, m) * math.sin(phi) ** 2 + ellipkinc(phi, m) * math.cos(phi) ** 2
    )


def assert_closed_outward(hull, panels):
    """Properties every generated hull must have."""
    assert abs(hull.n_panels - panels) <= PANEL_TOLERANCE * panels
    assert hull.volume > 0
    # Euler characteristic of a sphere-like closed surface: V - E + F = 2, F = 2V - 4
    assert hull.n_panels == 2 * hull.n_vertices - 4
    assert hull.warnings == ()
    outward = np.einsum("ij,ij->i", hull.normals, hull.centroids - hull.volume_centroid)
    assert np.mean(outward) > 0


@pytest.mark.parametrize(
    "axes, panels",
    [((1.0, 1.0, 1.0), 2000), ((3.0, 1.0, 0.5), 4000), ((10.0, 1.0, 1.0), 4000), ((1.0, 2.0, 2.0), 1500)],
)
def test_ellipsoid_is_closed_outward_on_the_surface(axes, panels):
    hull = ellipsoid(axes, panels)
    assert_closed_outward(hull, panels)
    a = np.asarray(axes)
    np.testing.assert_allclose(np.sum((hull.vertices / a) ** 2, axis=1), 1.0, atol=1e-12)
    # every panel faces along the outward gradient of the implicit surface
    gradient = hull.centroids / a**2
    assert np.all(np.einsum("ij,ij->i", hull.normals, gradient) > 0)
    # the poles are vertices; the other extents are reached to within a panel's sag
    np.testing.assert_allclose(hull.bounds[:, 0], [-a[0], a[0]], rtol=1e-14)
    assert np.all(hull.bounds[1] <= a * (1 + 1e-12)) and np.all(hull.bounds[1] >= a * 0.99)
    assert np.all(hull.bounds[0] >= -a * (1 + 1e-12)) and np.all(hull.bounds[0] <= -a * 0.99)


@pytest.mark.parametrize("axes", [(3.0, 1.0, 0.5), (10.0, 1.0, 1.0)])
def test_ellipsoid_panels_are_uniform_in_size_and_shape(axes):
    quality = ellipsoid(axes, 4000).quality()
    assert quality.max_aspect_ratio < 1.6
    assert quality.mean_aspect_ratio < 1.1
    assert quality.edge_ratio < 2.5
    assert quality.area_ratio < 3.0


def test_sphere_quality_and_size():
    hull = sphere(2.0, 2000)
    assert abs(hull.n_panels - 2000) <= 8  # ring counts are multiples of 4, panels = 2 x their sum
    quality = hull.quality()
    assert quality.max_aspect_ratio < 1.5
    assert quality.edge_ratio < 2.0
    assert quality.area_ratio < 2.5
    np.testing.assert_allclose(np.linalg.norm(hull.vertices, axis=1), 2.0, rtol=1e-14)


@pytest.mark.parametrize("axes", [(1.0, 1.0, 1.0), (3.0, 1.0, 0.5)])
def test_ellipsoid_volume_and_area_converge_at_second_order(axes):
    a, b, c = axes
    volume, area = 4.0 / 3.0 * math.pi * a * b * c, ellipsoid_area(a, b, c)
    errors = []
    for panels in (1000, 4000):
        hull = ellipsoid(axes, panels)
        # an inscribed polyhedron of a convex body is strictly inside it
        assert hull.volume < volume and hull.area < area
        errors.append(((volume - hull.volume) / volume, (area - hull.area) / area, hull.panel_size))
        # O(h^2) with a constant of order one in units of the smallest axis
        assert errors[-1][0] < 2.0 * (hull.panel_size / min(axes)) ** 2
    # four times the panels: h halves, the errors drop by about four
    for k in (0, 1):
        assert 3.0 < errors[0][k] / errors[1][k] < 5.5


def test_spheroid_prolate_and_oblate():
    prolate = spheroid(2.0, 0.5, 2000)
    oblate = spheroid(0.5, 2.0, 2000)
    for hull, (a, b) in ((prolate, (2.0, 0.5)), (oblate, (0.5, 2.0))):
        assert_closed_outward(hull, 2000)
        tolerance = 2.0 * (hull.panel_size / min(a, b)) ** 2
        assert hull.volume == pytest.approx(4.0 / 3.0 * math.pi * a * b * b, rel=tolerance)
        assert hull.area == pytest.approx(ellipsoid_area(a, b, b), rel=tolerance)
        np.testing.assert_allclose(hull.bounds[1], [a, b, b], rtol=0.01)
        r = np.hypot(hull.vertices[:, 1], hull.vertices[:, 2])
        np.testing.assert_allclose((hull.vertices[:, 0] / a) ** 2 + (r / b) ** 2, 1.0, atol=1e-12)


@pytest.mark.parametrize("panels", [200, 333, 1001, 2500, 7777])
def test_panel_count_within_tolerance(panels):
    for axes in ((1.0, 1.0, 1.0), (3.0, 1.0, 0.5), (10.0, 1.0, 1.0)):
        assert abs(ellipsoid(axes, panels).n_panels - panels) <= PANEL_TOLERANCE * panels


def mirror_map(hull, matrix):
    """Vertex permutation of a symmetry ``matrix`` and the largest position mismatch / panel size."""
    distance, perm = cKDTree(hull.vertices).query(hull.vertices @ matrix.T)
    return perm, distance.max() / hull.panel_size


def faces_map_to_faces(hull, perm):
    original = {tuple(f) for f in np.sort(hull.faces, axis=1)}
    return all(tuple(f) in original for f in np.sort(perm[hull.faces], axis=1))


@pytest.mark.parametrize("axes", [(3.0, 1.0, 0.5), (1.0, 1.0, 1.0)])
def test_ellipsoid_mesh_has_the_three_mirror_planes(axes):
    hull = ellipsoid(axes, 1500)
    for mirror in np.diag([-1.0, 1.0, 1.0]), np.diag([1.0, -1.0, 1.0]), np.diag([1.0, 1.0, -1.0]):
        perm, mismatch = mirror_map(hull, mirror)
        assert mismatch < 1e-10
        assert np.unique(perm).size == hull.n_vertices
        assert faces_map_to_faces(hull, perm)


# ------------------------------------------------------------------- registry
def test_generate_by_name():
    hull = generate("ellipsoid", axes=(3, 1, 0.5), panels=4000)
    assert hull.name == "ellipsoid_3x1x0.5"
    assert abs(hull.n_panels - 4000) <= 0.05 * 4000
    assert set(GENERATORS) >= {"sphere", "ellipsoid", "spheroid"}


def test_generate_errors():
    with pytest.raises(MeshError, match=r"unknown hull generator 'cube'\. Known generators: .*ellipsoid.*sphere"):
        generate("cube")
    with pytest.raises(MeshError, match=r"hull generator 'sphere' has no parameter 'diameter'\. Allowed parameters: radius, panels"):
        generate("sphere", diameter=2.0)
    with pytest.raises(MeshError, match=r"sphere: parameter 'radius' must be a positive finite number, got -1"):
        generate("sphere", radius=-1)
    with pytest.raises(MeshError, match=r"ellipsoid: parameter 'axes\[2\]' must be a positive finite number, got 0"):
        ellipsoid((1.0, 1.0, 0))
    with pytest.raises(MeshError, match=r"ellipsoid: parameter 'axes' must be three semi-axes"):
        ellipsoid((1.0, 2.0))
    with pytest.raises(MeshError, match=r"parameter 'panels' must be at least 40, got 10"):
        sphere(1.0, 10)
    with pytest.raises(MeshError, match=r"parameter 'panels' must be an integer, got 'many'"):
        sphere(1.0, "many")
