"""Panels fitted to the geometry (hulls.adapt) and flat refinement (hulls.refine.refine_flat)."""

import numpy as np
import pytest
import trimesh

import hulls
from hulls import MeshError, validate_hull
from hulls.adapt import ThinPartWarning, bisect_faces, fit_panels, local_thickness
from hulls.refine import refine_flat
from hulls.symmetry import detect_symmetry


def _box(extents, name="box"):
    m = trimesh.creation.box(extents)
    return validate_hull(m.vertices, m.faces, name=name)


def _surface_moments(hull):
    """Exact polyhedron integrals: int n dS (3,), int x n^T dS (3, 3) = V I, int x x n dS."""
    tri = hull.vertices[hull.faces]
    an = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area * n
    c = tri.mean(axis=1)
    return an.sum(axis=0), np.einsum("fi,fj->ij", c, an)


@pytest.mark.parametrize("make", [lambda: _box((1.0, 0.6, 0.3)), lambda: hulls.ellipsoid((2.0, 1.0, 0.5), 300)])
def test_flat_refinement_and_fitting_leave_the_polyhedron_unchanged(make):
    hull = make()
    for refined in (refine_flat(hull, 2), fit_panels(hull, 2000, warn=False).hull):
        assert refined.n_panels >= hull.n_panels
        scale = hull.length_scale
        assert refined.volume == pytest.approx(hull.volume, rel=1e-12)
        assert refined.area == pytest.approx(hull.area, rel=1e-12)
        np.testing.assert_allclose(refined.volume_centroid, hull.volume_centroid, atol=1e-12 * scale)
        flux, moment = _surface_moments(refined)
        np.testing.assert_allclose(flux, 0.0, atol=1e-12 * scale**2)
        np.testing.assert_allclose(moment, hull.volume * np.eye(3), atol=1e-12 * scale**3)
        # every vertex lies on a facet of the input: its distance to the input surface is zero
        tri = hull.vertices[hull.faces]
        pts = np.vstack([refined.vertices[hull.n_vertices:], hull.vertices[:1]])
        pairs = trimesh.triangles.closest_point(np.repeat(tri[None], len(pts), 0).reshape(-1, 3, 3),
                                                np.repeat(pts, len(tri), 0))
        distance = np.linalg.norm(pairs - np.repeat(pts, len(tri), 0), axis=1).reshape(len(pts), -1).min(axis=1)
        assert distance.max() < 1e-12 * scale
    assert refine_flat(hull, 1).n_panels == 4 * hull.n_panels


def test_bisection_is_conforming_and_keeps_a_symmetric_mesh_symmetric():
    cube = _box((1.0, 1.0, 1.0), "cube")
    marked = np.zeros(cube.n_panels, dtype=bool)
    marked[0] = True  # one face marked: the closure spreads the cut to keep the mesh conforming
    v, f, parent = bisect_faces(cube.vertices, cube.faces, marked)
    split = validate_hull(v, f)  # raises if an edge were hanging (open or non-manifold)
    assert split.n_panels > cube.n_panels and len(parent) == split.n_panels
    fitted = fit_panels(cube, 800, warn=False)
    assert detect_symmetry(fitted.hull.vertices, fitted.hull.faces).order == detect_symmetry(cube.vertices, cube.faces).order > 1
    assert fitted.panels_before == 12 and fitted.panels_after == fitted.hull.n_panels <= 800


def test_long_thin_panels_are_split_to_the_aspect_limit():
    box = _box((4.0, 0.2, 0.2))  # the 12 triangles along its length are 20 times longer than high
    fitted = fit_panels(box, 20000, max_aspect=3.0, thickness_fraction=100.0, edge_size=10.0, warn=False)
    tri = fitted.hull.vertices[fitted.hull.faces]
    length = np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2).max(axis=1)
    # the input facets are right triangles with legs 4 and 0.2 (or 0.2 and 0.2 on the ends)
    assert fitted.resolved and fitted.reasons["aspect"] > 0
    assert length.max() <= 3.0 * 0.2


def test_plate_thickness_is_measured_and_a_plate_thinner_than_its_panels_warns():
    plate = _box((1.0, 1.0, 0.01), "plate")
    thickness, gap, walls = local_thickness(plate)
    tri = plate.vertices[plate.faces]
    normal_z = np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]) > 0
    np.testing.assert_allclose(thickness[normal_z & walls], 0.01, rtol=1e-9)
    assert np.all(np.isinf(gap))  # one convex body: outward rays escape
    with pytest.warns(ThinPartWarning, match=r"0\.01 m thick but its panels are up to"):
        fitted = fit_panels(plate, 400)
    assert not fitted.resolved and fitted.min_thickness == pytest.approx(0.01)


def test_fit_panels_errors_name_the_fix():
    cube = _box((1.0, 1.0, 1.0))
    with pytest.raises(MeshError, match="max_panels 5 is below the mesh's 12 panels"):
        fit_panels(cube, 5)
    with pytest.raises(MeshError, match="max_aspect must be a finite number > 1"):
        fit_panels(cube, max_aspect=0.5)
    with pytest.raises(MeshError, match="refine_flat expects a hulls.Hull"):
        refine_flat("cube.stl")
