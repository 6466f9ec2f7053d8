"""Fitting keeps the symmetry of a mesh (hulls.adapt): the failure modes of issue #13 on small meshes.

A mesh that maps onto itself panel by panel under mirrors and rotations must still do so after
fit_panels (and after refine_flat), so that the solver folds every level of the default run.
What broke it: pole fans of isosceles slivers cut across one leg chosen by index, slivers on a
mirror plane whose legs differ by float32 rounding, flat quads split along one diagonal.
"""

import numpy as np
import pytest
import trimesh

import bem
from bem.convergence import LEVEL_RATIO, converged_added_mass
from hulls import validate_hull
from hulls.adapt import (bisect_faces, fit_panels, refan_creased_polygons, symmetric_bisect_faces,
                         symmetric_triangulation)
from hulls.panel_matching import panel_permutations, vertex_permutations
from hulls.refine import refine_flat, refine_smooth
from hulls.symmetry import detect_symmetry_auto
from kirchhoff.symmetry import SymmetryGroup


def _panel_group(hull) -> SymmetryGroup:
    """The group the solver folds over: the detected elements that map the panels onto panels."""
    V, F = np.asarray(hull.vertices), np.asarray(hull.faces)
    group, _ = detect_symmetry_auto(V, F)
    tri = V[F]
    perms = panel_permutations(tri.mean(axis=1), tri.reshape(-1, 9), group, strict=False)
    return SymmetryGroup(group.elements[perms[:, 0] >= 0], group.center)


def _revolution(n_theta=24, n_rings=6, length=4.0, radius=0.5, diagonal="same", float32=True, caps="poles",
                name="rev"):
    """A spindle (radius ~ sin along x) of ring quads, with one vertex at each pole: fans of slivers there.

    ``diagonal``: "same" splits every quad along the same diagonal (the mesh keeps the rotations only),
    "alternate" along alternating ones (rotations by two steps and mirrors). ``caps="flat"``: no poles,
    each end a flat polygon fanned from one of its rim vertices (as CAD exports close a cylinder; that
    fan keeps no rotation). Coordinates rounded to float32 (as an STL stores them) with ``float32``.
    """
    x = np.linspace(-0.5 * length, 0.5 * length, n_rings + 2)[1:-1]
    r = radius * np.sin(np.pi * (x / length + 0.5)) ** 0.5
    t = 2 * np.pi * np.arange(n_theta) / n_theta
    ring = np.stack([np.repeat(x, n_theta), np.outer(r, np.cos(t)).ravel(), np.outer(r, np.sin(t)).ravel()], axis=1)
    V = np.vstack([ring, [[-0.5 * length, 0, 0], [0.5 * length, 0, 0]]])
    tail, nose = len(ring), len(ring) + 1
    idx = np.arange(len(ring)).reshape(n_rings, n_theta)
    faces = []
    for j in range(n_theta):
        k = (j + 1) % n_theta
        if caps == "poles":
            faces.append([tail, idx[0, k], idx[0, j]])
            faces.append([nose, idx[-1, j], idx[-1, k]])
        elif 0 < j < n_theta - 1:
            faces.append([idx[0, 0], idx[0, k], idx[0, j]])
            faces.append([idx[-1, 0], idx[-1, j], idx[-1, k]])
        for i in range(n_rings - 1):
            a, b, c, d = idx[i, j], idx[i, k], idx[i + 1, k], idx[i + 1, j]
            flip = (diagonal == "alternate" and (i + j) % 2 == 1)
            faces += [[a, b, d], [b, c, d]] if flip else [[a, b, c], [a, c, d]]
    if caps != "poles":
        V = V[:-2]
    if float32:
        V = V.astype(np.float32).astype(np.float64)
    return validate_hull(V, np.array(faces), name=name)


def _bicone(n=6, length=3.0, width=0.15, float32=True):
    """Two cones base to base: every face an isosceles sliver that a mirror plane cuts into halves."""
    t = 2 * np.pi * (np.arange(n) + 0.5) / n
    V = np.vstack([np.stack([np.zeros(n), width * np.cos(t), width * np.sin(t)], axis=1),
                   [[0.5 * length, 0, 0], [-0.5 * length, 0, 0]]])
    F = [[n, j, (j + 1) % n] for j in range(n)] + [[n + 1, (j + 1) % n, j] for j in range(n)]
    if float32:
        V = V.astype(np.float32).astype(np.float64)
    return validate_hull(V, np.array(F), name="bicone")


def _pole_edge(hull) -> float:
    """Longest edge (m) from a pole (the vertices at the ends along x) of a body of revolution."""
    V, F = np.asarray(hull.vertices), np.asarray(hull.faces)
    poles = np.flatnonzero(np.abs(np.abs(V[:, 0]) - np.abs(V[:, 0]).max()) < 1e-9)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    at = np.isin(e[:, 0], poles)
    return float(np.linalg.norm(V[e[at, 0]] - V[e[at, 1]], axis=1).max())


def _assert_same_polyhedron(fitted, hull, rtol=1e-12):
    assert fitted.volume == pytest.approx(hull.volume, rel=rtol)
    assert fitted.area == pytest.approx(hull.area, rel=rtol)


def _assert_keeps(hull, fitted_hull):
    """The fitted mesh maps onto itself panel by panel under every element of the input's panel group.

    (Detection on the fitted mesh may name the group differently: a finely split body of revolution is
    reported axial, D-infinity, with representative elements; those map its panels too.)
    """
    before = _panel_group(hull)
    V, F = np.asarray(fitted_hull.vertices), np.asarray(fitted_hull.faces)
    tri = V[F]
    perms = panel_permutations(tri.mean(axis=1), tri.reshape(-1, 9), before)  # strict: raises if one breaks
    assert perms.shape == (before.order, len(F))
    detected, _ = detect_symmetry_auto(V, F)
    after = _panel_group(fitted_hull)
    assert after.order == detected.order  # every detected element maps the panels (none dropped)
    if not len(detected.axial_axes):
        assert after.name == before.name


@pytest.mark.parametrize("diagonal", ["same", "alternate"])
def test_fitting_a_body_of_revolution_with_pole_slivers_keeps_its_panel_symmetry(diagonal):
    hull = _revolution(diagonal=diagonal)
    assert _panel_group(hull).order >= 12  # the test mesh is symmetric panel by panel (rotations at least)
    fitted = fit_panels(hull, 3000, symmetrize=False, warn=False)
    assert fitted.panels_after >= 2 * hull.n_panels
    assert _pole_edge(fitted.hull) <= 0.5 * _pole_edge(hull)  # the slivers of the pole fans were split
    _assert_keeps(hull, fitted.hull)
    assert fitted.symmetry == _panel_group(hull).name
    _assert_same_polyhedron(fitted.hull, hull)
    # the ladder's 4x flat refinement is canonical too
    _assert_keeps(hull, refine_flat(fitted.hull))


def test_isosceles_slivers_on_mirror_planes_are_split_symmetrically():
    hull = _bicone()
    group = _panel_group(hull)
    assert group.order == 24  # D6h: each face is halved by a mirror plane through its apex
    marked = np.zeros(hull.n_panels, dtype=bool)
    marked[0] = True
    _, perm = vertex_permutations(hull.vertices, hull.faces, detect_symmetry_auto(hull.vertices, hull.faces)[0])
    V, F, parent, new_perm = symmetric_bisect_faces(hull.vertices, hull.faces, marked, perm)
    split = validate_hull(V, F)
    _assert_keeps(hull, split)
    # a face whose own mirror swaps its legs cannot be bisected across one of them: it is halved across its
    # base (the ring edge, at x = 0), midpoint to apex, into two mirror-image triangles
    assert set(np.bincount(parent)) == {2}
    assert np.all(V[hull.n_vertices:, 0] == 0.0) and len(V) == hull.n_vertices + 6
    # the permutations returned are those of the split mesh: every face maps onto a face
    keys = {tuple(f) for f in np.sort(F, axis=1)}
    assert all(tuple(f) in keys for f in np.sort(new_perm[:, F], axis=2).reshape(-1, 3))
    fitted = fit_panels(hull, 2000, symmetrize=False, warn=False)
    _assert_keeps(hull, fitted.hull)
    _assert_same_polyhedron(fitted.hull, hull)
    # the plain bisection (index choice) breaks it: what this module fixes
    v0, f0, _ = bisect_faces(hull.vertices, hull.faces, marked)
    assert _panel_group(validate_hull(v0, f0)).order < group.order


def test_without_symmetry_the_split_is_the_plain_bisection():
    rng = np.random.default_rng(7)
    hull = _revolution(n_theta=10, float32=False)
    V = np.asarray(hull.vertices) * (1.0 + 0.02 * rng.standard_normal((hull.n_vertices, 1)))
    lumpy = validate_hull(V, hull.faces, name="lumpy")
    assert _panel_group(lumpy).order == 1
    marked = rng.random(lumpy.n_panels) < 0.3
    plain = bisect_faces(lumpy.vertices, lumpy.faces, marked)
    trivial = symmetric_bisect_faces(lumpy.vertices, lumpy.faces, marked, np.arange(lumpy.n_vertices)[None])
    for a, b in zip(plain, trivial[:3]):
        np.testing.assert_array_equal(a, b)
    fitted = fit_panels(lumpy, 1500, warn=False)
    unchanged = fit_panels(lumpy, 1500, symmetrize=False, warn=False)
    assert fitted.symmetry == "C1"
    np.testing.assert_array_equal(fitted.hull.faces, unchanged.hull.faces)
    np.testing.assert_array_equal(fitted.hull.vertices, unchanged.hull.vertices)


def test_flat_polygons_split_along_one_diagonal_are_retriangulated_for_the_symmetry():
    box = trimesh.creation.box((2.0, 0.6, 0.3))
    hull = validate_hull(box.vertices, box.faces, name="box")
    vertex_group, _ = detect_symmetry_auto(hull.vertices, hull.faces)
    assert vertex_group.name == "D2h" and _panel_group(hull).order < vertex_group.order
    V, F, source = symmetric_triangulation(hull.vertices, hull.faces, vertex_group, max_thinning=np.inf)
    assert len(F) == 24 and len(V) == 14  # each rectangle: four triangles about its centre
    assert len(np.unique(source)) == 6  # one input face named per rectangle, and every new face lies on it
    n_new = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    tri = np.asarray(hull.vertices)[np.asarray(hull.faces)[source]]
    n_src = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    np.testing.assert_allclose(n_new / np.linalg.norm(n_new, axis=1)[:, None],
                               n_src / np.linalg.norm(n_src, axis=1)[:, None], atol=1e-12)
    retri = validate_hull(V, F)
    assert _panel_group(retri).order == vertex_group.order
    _assert_same_polyhedron(retri, hull)  # axis-aligned rectangles: their centres are exact
    # by default a polygon is fanned only if the fan is no thinner than its own triangles: the 2 x 0.6
    # rectangle's fan has a 2 x 0.3 triangle (aspect 6.7 against 3.6), so the box is kept as it is ...
    V1, F1, _ = symmetric_triangulation(hull.vertices, hull.faces, vertex_group)
    assert len(F1) == 12
    assert fit_panels(hull, 1500, warn=False).symmetry == _panel_group(hull).name
    # ... while a cube's squares are (aspect 2 either way) and the fitted cube keeps all 48 maps
    cube = validate_hull(*(lambda m: (m.vertices, m.faces))(trimesh.creation.box((1.0, 1.0, 1.0))), name="cube")
    fitted = fit_panels(cube, 1500, warn=False)
    assert fitted.symmetry == "Oh" and _panel_group(fitted.hull).order == 48
    _assert_same_polyhedron(fitted.hull, cube)


def test_end_caps_fanned_from_a_rim_vertex_are_refanned_from_their_centre():
    hull = _revolution(n_theta=16, n_rings=5, caps="flat")
    vertex_group, _ = detect_symmetry_auto(hull.vertices, hull.faces)
    before = _panel_group(hull)
    assert before.order < vertex_group.order  # the rim-vertex fans keep no rotation
    fitted = fit_panels(hull, 2000, warn=False)
    V, F = np.asarray(fitted.hull.vertices), np.asarray(fitted.hull.faces)
    tri = V[F]
    maps = panel_permutations(tri.mean(axis=1), tri.reshape(-1, 9), vertex_group, strict=False)[:, 0] >= 0
    # the 16 rotations come back (and the half turns that the diagonals keep); the quads stay as they are
    # (their fan would be thinner than their diagonal split), so the mirrors stay broken
    assert vertex_group.order == 64 and maps.sum() == 32 and fitted.symmetry == "D16"
    # each cap lies in one plane x = const (float32 rounds every rim vertex alike): its centre is on it exactly
    _assert_same_polyhedron(fitted.hull, hull)


def test_a_fitted_mesh_solved_folded_equals_the_dense_solve():
    hull = _bicone(n=4, float32=True)
    fitted = fit_panels(hull, 400, symmetrize=False, warn=False).hull
    assert _panel_group(fitted).order == _panel_group(hull).order == 16
    folded = bem.added_mass(fitted, method="symmetric")
    dense = bem.added_mass(fitted, method="direct", symmetry="none")
    assert folded.diagnostics.method.startswith("symmetric")
    scale = np.abs(dense.raw_matrix).max()
    # the folded solve is the same linear system, solved by blocks (measured: 1e-13 of the largest term)
    np.testing.assert_allclose(folded.matrix, dense.matrix, atol=1e-10 * scale)


def test_every_level_of_the_default_run_is_solved_folded():
    hull = _revolution(n_theta=8, n_rings=3, diagonal="same")
    result = converged_added_mass(hull, tol=None, max_panels=1600, rho=1025.0)
    assert len(result.levels) == 3
    assert result.fitted.symmetry != "C1"
    for level in result.levels:
        assert level.result.diagnostics.method.startswith("symmetric"), level.result.diagnostics.method


def test_the_default_run_plans_its_levels_on_the_fitted_mesh_when_that_folds_more():
    """The rim-fanned caps keep the input's panels from folding on the rotations; the fitted mesh's panels
    follow D16 (the solver folds them on its 16 turns), so the memory affords a larger first level
    than the input's plan, and the ladder fits the panels again to it (its finest solve within the memory)."""
    from bem.convergence import DEFAULT_LEVEL_WORK, _base_budget
    from bem.solver import solve_memory_bytes, solve_plan

    hull = _revolution(n_theta=16, n_rings=5, caps="flat")
    memory = 8 * 1200**2
    on_input = _base_budget(hull.n_panels, solve_plan(hull), memory, DEFAULT_LEVEL_WORK, None, 1)
    result = converged_added_mass(hull, tol=None, min_levels=2, level_memory=memory, rho=1025.0)
    assert result.levels[0].panels > on_input and result.fitted.symmetry == "D16"
    assert all(level.result.diagnostics.method.startswith("symmetric") for level in result.levels[1:])
    assert solve_memory_bytes(result.levels[-1].hull) <= memory


def test_creased_end_caps_are_refanned_for_the_smooth_geometry_and_round_facets_are_not():
    hull = _revolution(n_theta=16, n_rings=5, caps="flat")
    refanned, message = refan_creased_polygons(hull)
    # each cap (a 16-gon fanned from a rim vertex: 14 triangles) becomes 16 triangles from its centre; the ring
    # quads are flat too, but their rims are not creases (facets of the round spindle), so they stay split
    assert refanned.n_panels == hull.n_panels + 4 and "D16" in message and str(hull.n_panels) in message
    assert _panel_group(refanned).order == 32 > _panel_group(hull).order
    _assert_same_polyhedron(refanned, hull)
    # without the crease rule (the flat fitting's re-fan) the ring quads are not refanned either here (their
    # fans would be thinner), so the rule changes nothing on them; a mesh whose panels already follow the
    # vertices' symmetry as far as caps allow is returned as it is
    poles = _revolution(n_theta=16, n_rings=5, caps="poles")
    same, nothing = refan_creased_polygons(poles)
    assert same is poles and nothing == ""


def test_the_smooth_ladder_of_a_capped_body_of_revolution_folds_on_its_turns():
    hull = _revolution(n_theta=16, n_rings=5, caps="flat")
    result = converged_added_mass(hull, geometry="smooth", tol=None, min_levels=3, rho=1025.0)
    assert result.refanned and result.levels[0].panels == hull.n_panels + 4
    for level in result.levels:
        assert level.result.diagnostics.method.startswith("symmetric:"), level.result.diagnostics.method
        assert int(level.result.diagnostics.method.split("C")[-1]) >= 16, level.result.diagnostics.method
    # the body is axisymmetric: pitch and yaw, sway and heave are equal on every level (the rim-vertex fans
    # of the input made them differ by 0.36 % and 0.11 % at 624 panels)
    j, m = np.diag(result.matrix)[1:3], np.diag(result.matrix)[4:6]
    assert j[0] == pytest.approx(j[1], rel=1e-9) and m[0] == pytest.approx(m[1], rel=1e-9)
    # the same smooth surface (volume equal to round-off) triangulated otherwise on its flat caps: both
    # ladders converge to one tensor, so at equal depth they differ by at most the two errors, each bracketed
    input_level = refine_smooth(refine_smooth(hull))
    assert input_level.volume == pytest.approx(result.finest.hull.volume, rel=1e-12)
    other = bem.added_mass(input_level, rho=1025.0, symmetry="none")
    diff = np.abs(np.diag(result.matrix) - np.diag(other.raw_matrix))
    assert np.all(diff <= 2.0 * np.diag(result.error_estimate)), (diff, np.diag(result.error_estimate))


def test_a_folded_plan_scales_its_rows_like_n_and_its_blocks_like_n_squared():
    from bem.solver import solve_plan

    hull, _ = refan_creased_polygons(_revolution(n_theta=16, n_rings=5, caps="flat"))
    coarse, fine = solve_plan(hull), solve_plan(refine_smooth(hull))
    assert coarse.group_order == fine.group_order >= 16 and coarse.linear_bytes > 0
    predicted = coarse.scaled(LEVEL_RATIO)
    # the folded block sizes are the panel orbits per representation, which a 4x split multiplies by 4 exactly
    assert predicted.memory_bytes == fine.memory_bytes
    assert predicted.kernel_evaluations == pytest.approx(fine.kernel_evaluations, rel=1e-3)
