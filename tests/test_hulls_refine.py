"""Nested refinement of a mesh onto the smooth surface it samples (hulls.refine)."""

import numpy as np
import pytest
import trimesh

import hulls
from hulls import MeshError
from hulls.refine import corner_normals, refine_smooth
from hulls.symmetry import detect_symmetry


def test_sphere_refines_onto_the_sphere_to_fourth_order():
    errors = []
    for n in (500, 2000, 8000):
        coarse = hulls.sphere(1.0, n)
        fine = refine_smooth(coarse)
        assert fine.n_panels == 4 * coarse.n_panels
        np.testing.assert_array_equal(fine.vertices[: coarse.n_vertices], coarse.vertices)
        errors.append(np.abs(np.linalg.norm(fine.vertices, axis=1) - 1.0).max())
        # flat midpoints would be inside by the sagitta L^2 / 8: the reconstruction misses it by ~1 %
        assert errors[-1] < 0.02 * coarse.edge_lengths.max() ** 2 / 8.0
    # the normals are third-order accurate, so the midpoints are fourth-order: 16x per halving of h
    # (measured 15.2 and 16.8)
    assert errors[0] / errors[1] > 12.0 and errors[1] / errors[2] > 12.0


def test_ellipsoid_midpoints_land_near_the_surface_and_symmetry_is_kept():
    axes = np.array([2.0, 1.0, 0.7])
    coarse = hulls.ellipsoid(tuple(axes), 1500)
    fine = refine_smooth(coarse)
    level = np.sum((fine.vertices / axes) ** 2, axis=1) - 1.0
    flat = hulls.refine.subdivide(coarse.vertices, coarse.faces)[0]
    level_flat = np.sum((flat / axes) ** 2, axis=1) - 1.0
    new = slice(coarse.n_vertices, None)
    # the flat midpoints are inside by the sagitta; the reconstruction removes 98 % of it on
    # average, and 83 % at the worst midpoint, near the tips (x = +-2), where Max's vertex
    # normals are off by up to 2.4 degrees on the pole fans of the ring mesh
    ratio = np.abs(level[new]) / np.abs(level_flat[new])
    assert ratio.mean() < 0.04 and ratio.max() < 0.25
    assert detect_symmetry(fine.vertices, fine.faces).order == detect_symmetry(coarse.vertices, coarse.faces).order == 8


def test_two_levels_converge_to_the_volume():
    coarse = hulls.spheroid(2.0, 1.0, 800)
    exact = 4.0 / 3.0 * np.pi * 2.0
    errors = [abs(h.volume - exact) for h in (coarse, refine_smooth(coarse), refine_smooth(coarse, levels=2))]
    # the inscribed volume error is O(h^2): a factor ~4 per level
    assert errors[1] < errors[0] / 3.5 and errors[2] < errors[1] / 3.5


def test_a_cube_stays_a_cube():
    box = trimesh.creation.box(extents=(2.0, 1.0, 0.5))
    hull = hulls.validate_hull(box.vertices, box.faces, name="box")
    fine = refine_smooth(hull, levels=2)
    assert fine.n_panels == 16 * hull.n_panels
    np.testing.assert_allclose(np.abs(fine.vertices).max(axis=0), (1.0, 0.5, 0.25), atol=1e-15)
    assert fine.volume == pytest.approx(1.0, abs=1e-14)
    # every vertex is on a face of the box
    on_face = np.isclose(np.abs(fine.vertices), (1.0, 0.5, 0.25), atol=1e-15, rtol=0).any(axis=1)
    assert on_face.all()


def test_a_cylinder_keeps_its_flat_caps_and_sharp_rims():
    cyl = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=48)
    hull = hulls.validate_hull(cyl.vertices, cyl.faces, name="cylinder")
    fine = refine_smooth(hull)
    z = fine.vertices[:, 2]
    r = np.hypot(fine.vertices[:, 0], fine.vertices[:, 1])
    cap = np.isclose(np.abs(z), 1.0, atol=1e-12)
    # nothing leaves the caps' planes and nothing bulges past the side
    assert np.all((np.abs(z) <= 1.0 + 1e-12))
    assert r.max() <= 0.5 + 1e-9
    # the side midpoints move out from the chords onto the circle (sagitta of a 7.5 degree chord: 2.1e-3)
    side = ~cap
    assert np.abs(r[side] - 0.5).max() < 2e-4
    # corner normals on the rim: the cap's corners point along z, the side's radially
    normals = corner_normals(hull.vertices, hull.faces)
    tri = hull.vertices[hull.faces]
    rim = np.isclose(np.abs(tri[:, :, 2]), 1.0) & np.isclose(np.hypot(tri[:, :, 0], tri[:, :, 1]), 0.5)
    cap_face = np.abs(hull.normals[:, 2]) > 0.99
    assert np.allclose(np.abs(normals[cap_face[:, None] & rim][:, 2]), 1.0)
    side_normals = normals[~cap_face[:, None] & rim]
    assert np.abs(side_normals[:, 2]).max() < 1e-12


def test_a_cone_tip_stays_a_point():
    cone = trimesh.creation.cone(radius=0.5, height=1.5, sections=32)
    hull = hulls.validate_hull(cone.vertices, cone.faces, name="cone")
    fine = refine_smooth(hull)
    tip = np.argmax(hull.vertices[:, 2])
    # the edges from the tip are the cone's generators: their midpoints stay on the straight line
    flat, _, ends, _ = hulls.refine.subdivide(hull.vertices, hull.faces)
    from_tip = np.flatnonzero((ends == tip).any(axis=1)) + hull.n_vertices
    np.testing.assert_allclose(fine.vertices[from_tip], flat[from_tip], atol=1e-15)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"crease_angle_deg": 0.0}, "strictly between 0 and 180"),
        ({"crease_angle_deg": "sharp"}, "an angle in degrees"),
        ({"levels": -1}, "non-negative integer"),
        ({"levels": 1.5}, "non-negative integer"),
    ],
)
def test_bad_arguments_are_named(kwargs, words):
    with pytest.raises(MeshError, match=words):
        refine_smooth(hulls.sphere(1.0, 200), **kwargs)


def test_only_a_hull_is_accepted():
    sphere = hulls.sphere(1.0, 200)
    with pytest.raises(MeshError, match="expects a hulls.Hull"):
        refine_smooth((sphere.vertices, sphere.faces))


def test_a_mesh_too_coarse_for_its_curvature_is_flagged():
    from hulls.refine import CoarseMeshWarning

    with pytest.warns(CoarseMeshWarning, match="coarse for its curvature"):
        refine_smooth(hulls.ellipsoid((3.0, 1.0, 0.5), 1248))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", CoarseMeshWarning)
        refine_smooth(hulls.ellipsoid((3.0, 1.0, 0.5), 5000))
        refine_smooth(hulls.spheroid(2.0, 1.0, 1200))


def _cad_capsule(height=4.0, radius=0.25, sections=16):
    """A capsule as CAD exports it: its straight cylinder one ring of long quads between the round ends."""
    mesh = trimesh.creation.capsule(height=height, radius=radius, count=[sections, sections // 2])
    return hulls.validate_hull(mesh.vertices, mesh.faces, name="cad_capsule")


def test_long_facets_between_round_ends_are_flagged_and_their_bulge_counted_as_uncertain():
    import warnings

    from hulls.refine import STRETCHED_EDGE_RATIO, StretchedEdgeWarning, _split_smooth

    hull = _cad_capsule()
    # the small facets of the round ends tilt the normals at the cylinder's ends, and the arc through a 4 m
    # generator bulges on them by about a third of the radius
    with pytest.warns(StretchedEdgeWarning, match=r"16 edges more than 8x longer .* moved by up to 0\.1"):
        fine = refine_smooth(hull)
    assert fine.volume > 1.3 * hull.volume
    V, F = np.asarray(hull.vertices, dtype=float), np.asarray(hull.faces)
    moved, _, _, bulge = _split_smooth(V, F, 60.0)
    _, _, _, uncertainty, _ = _split_smooth(V, F, 60.0, uncertainty=True)
    stretched = bulge > 0.0  # per edge, in the order of the new vertices
    assert stretched.sum() == 16 and STRETCHED_EDGE_RATIO < 4.0 / (2 * np.pi * 0.25 / 16)
    # each stretched midpoint may be anywhere between the chord and its bulge: uncertain by its whole move
    ends = _edge_ends(F)
    moves = np.linalg.norm(moved[len(V):] - 0.5 * (V[ends[:, 0]] + V[ends[:, 1]]), axis=1)
    assert np.all(uncertainty[stretched] >= moves[stretched] - 1e-12) and moves[stretched].min() > 0.05
    # a capsule meshed in rings along its length (no edge much longer than its neighbours) is not flagged
    with warnings.catch_warnings():
        warnings.simplefilter("error", StretchedEdgeWarning)
        refine_smooth(hulls.capsule(0.25, 4.5, 1000))
        refine_smooth(hulls.validate_hull(*(lambda m: (m.vertices, m.faces))(
            trimesh.creation.cylinder(radius=0.5, height=2.0, sections=48)), name="cylinder"))


def _edge_ends(faces):
    """The edges in the order of :func:`hulls.refine.subdivide`'s new vertices (sorted unique vertex pairs)."""
    from hulls.refine import subdivide

    V = np.zeros((int(faces.max()) + 1, 3))
    _, _, _, slot_edge = subdivide(V, faces)
    flat = slot_edge.reshape(-1)
    _, first = np.unique(flat, return_index=True)
    f, k = first // 3, first % 3
    return np.stack([faces[f, k], faces[f, (k + 1) % 3]], axis=1)
