"""Flat quads split along one diagonal, cut at the diagonals' crossing (hulls.quads): symmetry restored, geometry kept."""

import numpy as np
import trimesh

import bem
import hulls
from hulls import validate_hull
from hulls.quads import split_flipped_quads
from hulls.symmetry import detect_symmetry_auto


def _box(extents=(1.2, 0.8, 0.6)):
    m = trimesh.creation.box(extents)
    return validate_hull(m.vertices, m.faces, name="box")


def test_a_box_exported_with_one_diagonal_per_face_gets_its_mirrors_back():
    box = _box()
    done = split_flipped_quads(box)
    assert done.panel_order_before == 4 and done.panel_order_after == 8  # D2 -> D2h (the vertices' group)
    assert done.quads_split == 6 and done.hull.n_panels == 24 and done.panels_before == 12
    # the polyhedron is the user's: volume and area exact, every new vertex the centre of a face
    assert abs(done.hull.volume - box.volume) <= 1e-14 * box.volume
    assert abs(done.hull.area - box.area) <= 1e-14 * box.area
    new = np.asarray(done.hull.vertices)[len(box.vertices):]
    half = np.array([0.6, 0.4, 0.3])
    assert np.all(np.sum(np.isclose(np.abs(new), half, atol=1e-15), axis=1) == 1)  # on exactly one face plane
    assert np.all(np.sum(np.abs(new) < 1e-15, axis=1) == 2)  # at that face's centre


def test_the_split_box_folds_on_d2h_and_gives_the_same_tensor_as_a_dense_solve():
    split = split_flipped_quads(_box()).hull
    folded = bem.added_mass(split, symmetry="auto")
    dense = bem.added_mass(split, symmetry=None, method="direct")
    assert folded.diagnostics.method.startswith("symmetric:") and "D2h" in folded.diagnostics.method
    assert np.abs(folded.matrix - dense.matrix).max() <= 1e-9 * np.abs(dense.matrix).max()


def test_a_body_of_revolution_of_planar_trapezoids_gets_its_meridian_mirrors():
    cyl = trimesh.creation.cylinder(0.5, 2.0, sections=16)
    hull = validate_hull(cyl.vertices, cyl.faces, name="cylinder")
    done = split_flipped_quads(hull)
    assert done.panel_order_after == 2 * done.panel_order_before
    assert abs(done.hull.volume - hull.volume) <= 1e-14 * hull.volume


def test_meshes_it_cannot_help_are_returned_as_they_are():
    sphere = hulls.sphere(1.0, 500)  # ring mesh: its panels already follow every symmetry of its vertices
    assert split_flipped_quads(sphere).hull is sphere
    # a box with its faces' quads bent out of plane (one corner pushed in): no coplanar pair to cut
    box = _box()
    V = np.array(box.vertices)
    V[np.argmax(V.sum(axis=1))] *= 0.9
    bent = validate_hull(V, box.faces, name="bent")
    group = detect_symmetry_auto(bent.vertices, bent.faces)[0]
    done = split_flipped_quads(bent, group)
    assert done.hull is bent and done.quads_split == 0
