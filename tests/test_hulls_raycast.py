"""Ray casting on a bounding-volume hierarchy and the nearest-segment distance (hulls.raycast) against brute force."""

import numpy as np
import pytest
import trimesh

import hulls.adapt as adapt
from hulls import MeshError, validate_hull
from hulls.raycast import (brute_force_distance_to_segments, brute_force_hits, build_triangle_bvh, default_eps,
                           distance_to_segments, nearest_hits)

BARY = np.array([[1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])


def _naive_hits(tri, origins, directions, skip, eps):
    """Moller-Trumbore over every triangle in plain numpy, one ray at a time: the nearest hit, lowest index on ties."""
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    out, index = np.full(len(origins), np.inf), np.full(len(origins), -1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for p, (o, d) in enumerate(zip(origins, directions)):
            px, py, pz = d[1] * e2[:, 2] - d[2] * e2[:, 1], d[2] * e2[:, 0] - d[0] * e2[:, 2], \
                d[0] * e2[:, 1] - d[1] * e2[:, 0]
            det = e1[:, 0] * px + e1[:, 1] * py + e1[:, 2] * pz
            inv = 1.0 / det
            tx, ty, tz = o[0] - v0[:, 0], o[1] - v0[:, 1], o[2] - v0[:, 2]
            u = (tx * px + ty * py + tz * pz) * inv
            qx, qy, qz = ty * e1[:, 2] - tz * e1[:, 1], tz * e1[:, 0] - tx * e1[:, 2], tx * e1[:, 1] - ty * e1[:, 0]
            v = (d[0] * qx + d[1] * qy + d[2] * qz) * inv
            dist = (e2[:, 0] * qx + e2[:, 1] * qy + e2[:, 2] * qz) * inv
            ok = (np.abs(det) >= 1e-300) & (u >= 0) & (u <= 1) & (v >= 0) & (u + v <= 1) & (dist > eps)
            if skip[p] >= 0:
                ok[skip[p]] = False
            if ok.any():
                index[p] = np.flatnonzero(ok)[np.argmin(dist[ok])]  # argmin: the first of equal minima
                out[p] = dist[index[p]]
    return out, index


def _assert_same_hits(bvh_result, reference):
    (d_bvh, i_bvh), (d_ref, i_ref) = bvh_result, reference
    np.testing.assert_array_equal(i_bvh, i_ref)
    assert np.array_equal(np.isinf(d_bvh), np.isinf(d_ref))
    finite = np.isfinite(d_ref)
    np.testing.assert_allclose(d_bvh[finite], d_ref[finite], rtol=1e-12, atol=0.0)


def _normals(tri):
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.linalg.norm(n, axis=1)[:, None]


def _face_rays(tri):
    """4 points per face (as fit_panels measures), their outward normals and faces."""
    points = np.einsum("sk,fki->fsi", BARY, tri).reshape(-1, 3)
    return points, np.repeat(_normals(tri), 4, axis=0), np.repeat(np.arange(len(tri)), 4)


def _perturbed_ellipsoid(seed=0, subdivisions=3):
    m = trimesh.creation.icosphere(subdivisions)
    rng = np.random.default_rng(seed)
    v = m.vertices * (1.0 + 0.05 * rng.standard_normal((len(m.vertices), 1))) * [2.0, 1.0, 0.6]
    return v[m.faces]


def _box(extents, center=(0.0, 0.0, 0.0)):
    m = trimesh.creation.box(extents)
    return (m.vertices + center)[m.faces]


@pytest.mark.parametrize("leaf_size", [1, 4, 8])
def test_rays_from_the_surface_inward_and_outward_hit_what_brute_force_hits(leaf_size):
    tri = _perturbed_ellipsoid()
    bvh = build_triangle_bvh(tri, leaf_size=leaf_size)
    points, normals, skip = _face_rays(tri)
    for direction in (-normals, normals):
        hits = nearest_hits(bvh, points, direction, skip)
        _assert_same_hits(hits, brute_force_hits(tri, points, direction, skip))
    inward = nearest_hits(bvh, points, -normals, skip)
    assert np.all(inward[1] >= 0) and np.all(inward[1] != skip)  # a closed surface: every inward ray hits
    # random rays from random points inside and around the body, no skip
    rng = np.random.default_rng(1)
    origins = rng.uniform(-2.5, 2.5, (3000, 3)) * [1.0, 0.5, 0.3]
    directions = rng.standard_normal((3000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    _assert_same_hits(nearest_hits(bvh, origins, directions), brute_force_hits(tri, origins, directions))


def test_the_brute_force_reference_is_the_plain_moller_trumbore_test():
    tri = _perturbed_ellipsoid(seed=2, subdivisions=2)
    points, normals, skip = _face_rays(tri)
    eps = default_eps(tri)
    for direction in (-normals, normals):
        _assert_same_hits(brute_force_hits(tri, points, direction, skip), _naive_hits(tri, points, direction, skip, eps))
        _assert_same_hits(nearest_hits(build_triangle_bvh(tri), points, direction, skip),
                          _naive_hits(tri, points, direction, skip, eps))


@pytest.mark.parametrize("mesh", ["ellipsoid", "plate", "far box"])
def test_grazing_rays_along_the_surface_hit_what_brute_force_hits(mesh):
    # rays from points on the faces, tangent to them or nearly (the boxes are padded for these)
    tri = {"ellipsoid": lambda: _perturbed_ellipsoid(seed=6), "plate": lambda: _box((1.0, 1.0, 0.01)),
           "far box": lambda: _box((1e3, 1e3, 1e3), (5e3, 5e3, 5e3))}[mesh]()
    normals = _normals(tri)
    bvh = build_triangle_bvh(tri)
    rng = np.random.default_rng(7)
    for tilt in (0.0, 1e-16, 1e-12, 1e-8, 1e-4):
        face = rng.integers(0, len(tri), 2000)
        origins = np.einsum("pk,pki->pi", rng.dirichlet([1.0, 1.0, 1.0], len(face)), tri[face])
        tangent = rng.standard_normal((len(face), 3))
        tangent -= np.einsum("pi,pi->p", tangent, normals[face])[:, None] * normals[face]
        directions = tangent / np.linalg.norm(tangent, axis=1)[:, None] \
            + tilt * rng.standard_normal((len(face), 1)) * normals[face]
        for skip in (face, None):
            _assert_same_hits(nearest_hits(bvh, origins, directions, skip),
                              brute_force_hits(tri, origins, directions, skip))


def test_rays_that_miss_give_inf_and_minus_one():
    tri = _perturbed_ellipsoid()
    bvh = build_triangle_bvh(tri)
    origins = np.array([[10.0, 0.0, 0.0], [0.0, -10.0, 0.0], [0.0, 0.0, 5.0], [3.0, 3.0, 3.0]])
    directions = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]]) / [[1], [1], [1], [3**0.5]]
    distance, index = nearest_hits(bvh, origins, directions)
    assert np.all(np.isinf(distance)) and np.all(index == -1)
    _assert_same_hits((distance, index), brute_force_hits(tri, origins, directions))
    # the outward rays of a convex body escape
    m = trimesh.creation.icosphere(3)
    sphere = (m.vertices * [2.0, 1.0, 0.5])[m.faces]
    points, normals, skip = _face_rays(sphere)
    distance, index = nearest_hits(build_triangle_bvh(sphere), points, normals, skip)
    assert np.all(np.isinf(distance)) and np.all(index == -1)


def test_two_separate_parts_the_gap_between_them():
    m = trimesh.creation.icosphere(3)
    left, right = (m.vertices - [1.25, 0.0, 0.0])[m.faces], (m.vertices + [1.25, 0.0, 0.0])[m.faces]
    tri = np.concatenate([left, right])  # unit spheres 0.5 apart
    bvh = build_triangle_bvh(tri)
    points, normals, skip = _face_rays(tri)
    for direction in (-normals, normals):
        _assert_same_hits(nearest_hits(bvh, points, direction, skip), brute_force_hits(tri, points, direction, skip))
    # from the point of the left sphere nearest the right one, along +x: the gap, onto the right sphere
    facing = np.argmax(points[: len(points) // 2, 0])
    distance, index = nearest_hits(bvh, points[[facing]], [[1.0, 0.0, 0.0]], skip[[facing]])
    assert index[0] >= len(left) and distance[0] == pytest.approx(0.5, abs=0.03)


def test_thin_plate_rays_across_its_thickness_and_ties_on_shared_edges():
    tri = _box((1.0, 1.0, 0.01))
    bvh = build_triangle_bvh(tri)
    points, normals, skip = _face_rays(tri)
    for direction in (-normals, normals):
        _assert_same_hits(nearest_hits(bvh, points, direction, skip), brute_force_hits(tri, points, direction, skip))
    distance, index = nearest_hits(bvh, points, -normals, skip)
    faces_z = np.abs(normals[:, 2]) > 0.5
    np.testing.assert_allclose(distance[faces_z], 0.01, rtol=1e-12)
    # axis-aligned rays through the diagonals, edges and corners of the plate's faces: equal distances on
    # several triangles, the smallest index kept as the brute force keeps it
    g = np.linspace(-0.5, 0.5, 11)
    x, y = np.meshgrid(g, g)
    down = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 1.0)])
    across = np.column_stack([np.full(x.size, -2.0), x.ravel(), 0.01 * y.ravel()])
    origins = np.vstack([down, across])
    directions = np.vstack([np.tile([0.0, 0.0, -1.0], (len(down), 1)), np.tile([1.0, 0.0, 0.0], (len(across), 1))])
    hits = nearest_hits(bvh, origins, directions)
    _assert_same_hits(hits, brute_force_hits(tri, origins, directions))
    _assert_same_hits(hits, _naive_hits(tri, origins, directions, np.full(len(origins), -1), default_eps(tri)))
    assert np.all(hits[1][: len(down)] >= 0)


def test_equal_distances_keep_the_smallest_triangle_index_whatever_the_order_of_the_traversal():
    # every triangle twice, in shuffled order: each hit is tied between two indices far apart
    m = trimesh.creation.icosphere(2)
    sphere = (m.vertices * [2.0, 1.0, 0.6])[m.faces]
    rng = np.random.default_rng(4)
    tri = np.concatenate([sphere, sphere])[rng.permutation(2 * len(sphere))]
    g = np.linspace(-0.9, 0.9, 13)
    x, y = np.meshgrid(g, g)
    origins = np.column_stack([x.ravel(), 0.5 * y.ravel(), np.full(x.size, 3.0)])
    directions = np.tile([0.0, 0.0, -1.0], (len(origins), 1))
    for leaf_size in (1, 4):
        hits = nearest_hits(build_triangle_bvh(tri, leaf_size=leaf_size), origins, directions)
        _assert_same_hits(hits, brute_force_hits(tri, origins, directions))
        _assert_same_hits(hits, _naive_hits(tri, origins, directions, np.full(len(origins), -1), default_eps(tri)))
        assert np.all(hits[1] >= 0)
    # the shuffled thin plate: ties on the diagonals and edges of its faces
    plate = _box((1.0, 1.0, 0.01))[rng.permutation(12)]
    g = np.linspace(-0.5, 0.5, 11)
    x, y = np.meshgrid(g, g)
    origins = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 1.0)])
    directions = np.tile([0.0, 0.0, -1.0], (len(origins), 1))
    _assert_same_hits(nearest_hits(build_triangle_bvh(plate, leaf_size=1), origins, directions),
                      brute_force_hits(plate, origins, directions))


def test_local_thickness_and_fit_panels_unchanged_from_the_brute_force(monkeypatch):
    plate = trimesh.boolean.union([trimesh.creation.box((1.2, 0.8, 0.6)),
                                   trimesh.creation.box((1.6, 1.2, 0.03), trimesh.transformations.translation_matrix(
                                       [0.0, 0.0, -0.3]))], engine="manifold")
    hull = validate_hull(plate.vertices, plate.faces, name="box_and_plate")
    tri = hull.vertices[hull.faces]
    points, normals, skip = _face_rays(tri)
    fast = adapt.local_thickness(hull, points, normals, skip)
    fitted = adapt.fit_panels(hull, 3 * hull.n_panels, warn=False)
    monkeypatch.setattr(adapt, "_ray_hits", lambda o, d, s, t, bvh=None: brute_force_hits(t, o, d, s))
    monkeypatch.setattr(adapt, "distance_to_segments", brute_force_distance_to_segments)
    slow = adapt.local_thickness(hull, points, normals, skip)
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a, b)
    reference = adapt.fit_panels(hull, 3 * hull.n_panels, warn=False)
    np.testing.assert_array_equal(fitted.hull.faces, reference.hull.faces)
    np.testing.assert_array_equal(fitted.hull.vertices, reference.hull.vertices)
    assert fitted.reasons == reference.reasons and fitted.min_thickness == reference.min_thickness


def test_distance_to_segments_equals_brute_force():
    rng = np.random.default_rng(3)
    a = rng.uniform(-1.0, 1.0, (400, 3))
    # short and long segments, a few of zero length, one across the whole cloud
    b = a + rng.standard_normal((400, 3)) * rng.choice([0.01, 0.1, 0.5], size=(400, 1))
    b[:5] = a[:5]
    b[5] = -a[5] * 3.0
    segments = np.stack([a, b], axis=1)
    points = np.vstack([rng.uniform(-1.5, 1.5, (3000, 3)), a[:20], 0.5 * (a[20:40] + b[20:40])])
    fast, slow = distance_to_segments(points, segments), brute_force_distance_to_segments(points, segments)
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-15)
    assert np.all(fast[3000:3040] < 1e-12)  # points on segments
    # a single segment, and segments all of one length (sharp edges of a box)
    np.testing.assert_allclose(distance_to_segments(points, segments[5:6]),
                               brute_force_distance_to_segments(points, segments[5:6]), rtol=1e-12, atol=1e-15)
    box = trimesh.creation.box((1.0, 0.5, 0.2))
    edges = box.vertices[box.edges_unique]
    np.testing.assert_allclose(distance_to_segments(points, edges), brute_force_distance_to_segments(points, edges),
                               rtol=1e-12, atol=1e-15)
    # and through hulls.adapt
    np.testing.assert_allclose(adapt.distance_to_segments(points, segments), slow, rtol=1e-12, atol=1e-15)


def test_distance_to_no_segments_is_inf():
    points = np.zeros((4, 3))
    assert np.all(np.isinf(distance_to_segments(points, np.zeros((0, 2, 3)))))
    assert np.all(np.isinf(brute_force_distance_to_segments(points, np.zeros((0, 2, 3)))))
    assert distance_to_segments(np.zeros((0, 3)), np.ones((2, 2, 3))).shape == (0,)


def test_no_rays_give_empty_results():
    tri = _box((1.0, 1.0, 1.0))
    distance, index = nearest_hits(build_triangle_bvh(tri), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int))
    assert distance.shape == (0,) and index.shape == (0,)


def test_invalid_input_raises_a_clear_error():
    tri = _box((1.0, 1.0, 1.0))
    bvh = build_triangle_bvh(tri)
    o, d = np.zeros((2, 3)), np.tile([1.0, 0.0, 0.0], (2, 1))
    with pytest.raises(MeshError, match=r"triangles must be a \(T, 3, 3\) array"):
        build_triangle_bvh(tri[:, :2])
    with pytest.raises(MeshError, match="triangles is empty"):
        build_triangle_bvh(np.zeros((0, 3, 3)))
    bad = tri.copy()
    bad[3, 1, 2] = np.nan
    with pytest.raises(MeshError, match="triangles has 1 rows with NaN or infinite"):
        build_triangle_bvh(bad)
    with pytest.raises(MeshError, match="leaf_size must be a positive integer"):
        build_triangle_bvh(tri, leaf_size=0)
    with pytest.raises(MeshError, match="origins has 1 rows with NaN"):
        nearest_hits(bvh, [[0.0, 0.0, np.inf], [0.0, 0.0, 0.0]], d)
    with pytest.raises(MeshError, match=r"directions must be a \(P, 3\) array"):
        nearest_hits(bvh, o, d[:, :2])
    with pytest.raises(MeshError, match="directions has 1 rows but origins 2"):
        nearest_hits(bvh, o, d[:1])
    with pytest.raises(MeshError, match="skip holds triangle indices from 0 to 12"):
        nearest_hits(bvh, o, d, [0, 12])
    with pytest.raises(MeshError, match=r"skip must be a \(2,\) array of triangle indices"):
        nearest_hits(bvh, o, d, [0.5, 1.0])
    with pytest.raises(MeshError, match="eps must be a non-negative length"):
        nearest_hits(bvh, o, d, eps=-1.0)
    with pytest.raises(MeshError, match="expects a TriangleBVH"):
        nearest_hits(tri, o, d)
    with pytest.raises(MeshError, match="origins must be a"):
        brute_force_hits(tri, "not numbers", d)
    with pytest.raises(MeshError, match=r"segments must be a \(k, 2, 3\)"):
        distance_to_segments(o, np.zeros((3, 3)))
    with pytest.raises(MeshError, match="points has 1 rows with NaN"):
        distance_to_segments([[np.nan, 0.0, 0.0]], np.zeros((1, 2, 3)))
