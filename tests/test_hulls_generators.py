"""Tests of hulls.generators: closed outward meshes on the exact surfaces, panel counts, quality."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.special import ellipeinc, ellipkinc

from scipy.integrate import quad

from hulls.generators import (
    GENERATORS,
    PANEL_TOLERANCE,
    capsule,
    ellipsoid,
    generate,
    myring,
    myring_radius,
    screw_radius,
    screw_shell,
    sphere,
    spheroid,
)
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
    assert quality.max_aspect_ratio < 1.5
    assert quality.mean_aspect_ratio < 1.05
    assert quality.edge_ratio < 1.6
    assert quality.area_ratio < 1.7


def test_sphere_quality_and_size():
    hull = sphere(2.0, 2000)
    assert abs(hull.n_panels - 2000) <= 8  # ring counts are multiples of 4, panels = 2 x their sum
    quality = hull.quality()
    assert quality.max_aspect_ratio < 1.55
    assert quality.edge_ratio < 1.6
    assert quality.area_ratio < 1.7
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


# Oblate and y- or z-long ellipsoids: the ring axis is chosen per shape (a
# ring mesh along x folded (1, 1, 0.3) and (1, 3, 0.5) before).
AXIS_SHAPES = [(1.0, 1.0, 0.3), (1.0, 1.0, 0.1), (0.5, 1.0, 2.0), (1.0, 3.0, 0.5), (0.3, 1.0, 1.0)]


@pytest.mark.parametrize("axes", AXIS_SHAPES)
def test_ellipsoid_of_any_orientation_is_closed_outward_and_converges(axes):
    a = np.asarray(axes)
    volume = 4.0 / 3.0 * math.pi * a.prod()
    deficits = []
    for panels in (500, 5000):
        hull = ellipsoid(axes, panels)
        assert_closed_outward(hull, panels)
        np.testing.assert_allclose(np.sum((hull.vertices / a) ** 2, axis=1), 1.0, atol=1e-12)
        assert np.all(np.einsum("ij,ij->i", hull.normals, hull.centroids / a**2) > 0)
        assert hull.quality().max_aspect_ratio < 2.0
        # inscribed polyhedron: strictly inside, deficit O(h^2) with an order-one
        # constant in units of the smallest radius of curvature min(a)^2 / max(a)
        deficit = (volume - hull.volume) / volume
        assert 0.0 < deficit < 2.0 * (hull.panel_size * a.max() / a.min() ** 2) ** 2
        deficits.append(deficit)
    # ten times the panels: h^2 drops by ten
    assert 7.0 < deficits[0] / deficits[1] < 13.0


@pytest.mark.parametrize("axes", [(1.0, 1.0, 0.3), (0.5, 1.0, 2.0), (1.0, 3.0, 0.5)])
def test_reoriented_ellipsoid_mesh_keeps_the_three_mirror_planes(axes):
    hull = ellipsoid(axes, 1500)
    for mirror in np.diag([-1.0, 1.0, 1.0]), np.diag([1.0, -1.0, 1.0]), np.diag([1.0, 1.0, -1.0]):
        perm, mismatch = mirror_map(hull, mirror)
        assert mismatch < 1e-10
        assert faces_map_to_faces(hull, perm)


# -------------------------------------------------------- bodies of revolution
def radial(hull):
    return np.hypot(hull.vertices[:, 1], hull.vertices[:, 2])


def test_capsule_volume_area_and_surface():
    R, L = 0.5, 3.0
    hull = capsule(R, L, 3000)
    assert_closed_outward(hull, 3000)
    # every vertex on the cylinder or on a cap sphere
    x, r = hull.vertices[:, 0], radial(hull)
    on_cylinder = np.abs(x) <= L / 2 - R
    np.testing.assert_allclose(r[on_cylinder], R, rtol=1e-12)
    centre = np.sign(x[~on_cylinder]) * (L / 2 - R)
    np.testing.assert_allclose(np.hypot(x[~on_cylinder] - centre, r[~on_cylinder]), R, rtol=1e-12)
    volume = math.pi * R**2 * (L - 2 * R) + 4.0 / 3.0 * math.pi * R**3
    area = 2.0 * math.pi * R * (L - 2 * R) + 4.0 * math.pi * R**2
    tolerance = 2.0 * (hull.panel_size / R) ** 2
    assert 0 < (volume - hull.volume) / volume < tolerance
    assert 0 < (area - hull.area) / area < tolerance
    np.testing.assert_allclose(hull.volume_centroid, 0.0, atol=1e-12)
    for mirror in np.diag([-1.0, 1.0, 1.0]), np.diag([1.0, -1.0, 1.0]), np.diag([1.0, 1.0, -1.0]):
        perm, mismatch = mirror_map(hull, mirror)
        assert mismatch < 1e-10 and faces_map_to_faces(hull, perm)


def test_capsule_quality():
    quality = capsule(0.1, 3.0, 4000).quality()
    assert quality.max_aspect_ratio < 1.5 and quality.edge_ratio < 1.6 and quality.area_ratio < 2.0


def test_myring_remus_defaults():
    hull = myring()
    quality = hull.quality()
    assert quality.max_aspect_ratio < 1.6 and quality.edge_ratio < 2.8 and quality.area_ratio < 3.3
    assert_closed_outward(hull, 3000)
    a, b, c, d = 0.191, 0.654, 0.541, 0.191
    length = a + b + c
    np.testing.assert_allclose(hull.bounds[:, 0], [-length / 2, length / 2], rtol=1e-14)
    assert radial(hull).max() == pytest.approx(d / 2, rel=1e-12)
    # vertices on Myring's profile (nose at +x)
    np.testing.assert_allclose(radial(hull), myring_radius(length / 2 - hull.vertices[:, 0], a, b, c, d), atol=1e-12)
    volume = quad(lambda xi: math.pi * myring_radius(xi, a, b, c, d) ** 2, 0.0, length, points=[a, a + b], limit=200)[0]
    assert abs(hull.volume - volume) / volume < 2.0 * (hull.panel_size / d) ** 2
    # REMUS 100: ~0.19 m diameter, about 31 kg of displaced sea water
    assert 29.0 < 1025.0 * hull.volume < 34.0
    # the buoyancy centre lies forward (+x) of the middle: the tail tapers over a longer length than the nose
    assert hull.volume_centroid[0] > 0.0


def test_myring_volume_converges():
    a, b, c, d = 0.191, 0.654, 0.541, 0.191
    exact = quad(lambda xi: math.pi * myring_radius(xi, a, b, c, d) ** 2, 0.0, a + b + c, points=[a, a + b], limit=200)[0]
    coarse, fine = (abs(myring(panels=p).volume - exact) / exact for p in (1000, 4000))
    assert 2.5 < coarse / fine < 6.0


def test_myring_tail_tip_half_angle():
    # the cubic tail closes with slope -tan(theta): check it on the profile function
    a, b, c, d = 0.191, 0.654, 0.541, 0.191
    eta = 1e-6
    slope = (myring_radius(a + b + c - eta, a, b, c, d, theta_deg=25.0)) / eta
    assert slope == pytest.approx(math.tan(math.radians(25.0)), rel=1e-4)


def test_myring_parameter_errors():
    with pytest.raises(MeshError, match=r"myring: the tail cubic with theta_deg = 60 does not decrease monotonically"):
        myring(theta_deg=60.0)
    with pytest.raises(MeshError, match=r"myring: parameter 'theta_deg' must be between 0 and 90 degrees, got -5"):
        myring(theta_deg=-5)
    with pytest.raises(MeshError, match=r"myring: parameter 'diameter' must be a positive finite number, got -0.2"):
        myring(diameter=-0.2)
    with pytest.raises(MeshError, match=r"myring: parameter 'mid_length' must be zero or a positive finite number, got -1"):
        myring(mid_length=-1)
    # no cylinder at all is a valid hull
    assert myring(mid_length=0.0, panels=500).volume > 0


SCREW = dict(k=3, twist_deg=180.0, length=2.0, radius=0.3, lobe_amplitude=0.15)


def screw_residual(hull, vertices):
    """Largest distance (m) of points from the screw surface, measured radially."""
    x = vertices[:, 0]
    phi = np.arctan2(vertices[:, 2], vertices[:, 1])
    r = np.hypot(vertices[:, 1], vertices[:, 2])
    p = SCREW
    return np.abs(r - screw_radius(x, phi, p["length"], p["radius"], p["k"], p["twist_deg"], p["lobe_amplitude"])).max()


def rotation_x(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_screw_shell_surface_volume_and_k_fold_symmetry():
    hull = screw_shell(**SCREW, panels=3000)
    assert_closed_outward(hull, 3000)
    quality = hull.quality()
    assert quality.max_aspect_ratio < 1.6 and quality.edge_ratio < 2.1 and quality.area_ratio < 2.2
    assert screw_residual(hull, hull.vertices) < 1e-12
    # volume of r0 (1 + eps cos(...)): (2/3) pi R^2 L (1 + eps^2 / 2), independent of the twist
    R, L, eps = SCREW["radius"], SCREW["length"], SCREW["lobe_amplitude"]
    volume = 2.0 / 3.0 * math.pi * R**2 * L * (1.0 + eps**2 / 2.0)
    assert abs(hull.volume - volume) / volume < 2.0 * (hull.panel_size / R) ** 2
    perm, mismatch = mirror_map(hull, rotation_x(2.0 * math.pi / SCREW["k"]))
    assert mismatch < 1e-10
    assert np.unique(perm).size == hull.n_vertices and faces_map_to_faces(hull, perm)
    # a rotation by half the lobe period is not a symmetry
    assert screw_residual(hull, hull.vertices @ rotation_x(math.pi / SCREW["k"]).T) > 0.5 * eps * R


def test_screw_shell_has_no_mirror_plane():
    hull = screw_shell(**SCREW, panels=2000)
    eps, R = SCREW["lobe_amplitude"], SCREW["radius"]
    # planes containing the x axis, at angle alpha, and the plane x = 0
    for alpha in np.linspace(0.0, math.pi, 37):
        n = np.array([0.0, -math.sin(alpha), math.cos(alpha)])
        mirror = np.eye(3) - 2.0 * np.outer(n, n)
        assert screw_residual(hull, hull.vertices @ mirror.T) > 0.3 * eps * R
    assert screw_residual(hull, hull.vertices * [-1.0, 1.0, 1.0]) > 0.3 * eps * R
    # without twist the planes through the lobe crests are mirrors again
    untwisted = screw_shell(**{**SCREW, "twist_deg": 0.0}, panels=2000)
    _, mismatch = mirror_map(untwisted, np.diag([1.0, 1.0, -1.0]))
    assert mismatch < 1e-9


def test_screw_shell_parameter_errors():
    with pytest.raises(MeshError, match=r"screw_shell: parameter 'k' must be a positive integer \(number of lobes\), got 2.5"):
        screw_shell(k=2.5)
    with pytest.raises(MeshError, match=r"screw_shell: parameter 'lobe_amplitude' must be in \[0, 0.5\), got 0.7"):
        screw_shell(lobe_amplitude=0.7)


@pytest.mark.parametrize("name", sorted(GENERATORS))
@pytest.mark.parametrize("panels", [200, 1234, 5000])
def test_every_generator_hits_the_panel_count(name, panels):
    hull = generate(name, panels=panels)
    assert abs(hull.n_panels - panels) <= PANEL_TOLERANCE * panels
    assert hull.volume > 0 and hull.n_panels == 2 * hull.n_vertices - 4


# ------------------------------------------------------------------- registry
def test_generate_by_name():
    hull = generate("ellipsoid", axes=(3, 1, 0.5), panels=4000)
    assert hull.name == "ellipsoid_3x1x0.5"
    assert abs(hull.n_panels - 4000) <= 0.05 * 4000
    assert set(GENERATORS) == {"sphere", "ellipsoid", "spheroid", "capsule", "myring", "screw_shell"}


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
    with pytest.raises(MeshError, match=r"capsule: parameter 'length' \(0.5 m\) must be at least 2 x radius \(1 m\)"):
        generate("capsule", radius=0.5, length=0.5)
    with pytest.raises(MeshError, match=r"hull generator 'myring' has no parameter 'diam'\. Allowed parameters: nose_length, mid_length"):
        generate("myring", diam=0.2)
    with pytest.raises(MeshError, match=r"parameter 'panels' must be at least 40, got 10"):
        sphere(1.0, 10)
    with pytest.raises(MeshError, match=r"parameter 'panels' must be an integer, got 'many'"):
        sphere(1.0, "many")
