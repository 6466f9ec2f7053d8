"""The hierarchical-matrix far field (bem.hmatrix) against the direct sums it replaces, and its solve."""

import numpy as np
import pytest
import trimesh

import bem
from bem.errors import BemInputError
from bem.hmatrix import HMatrix, cluster_tree, node_radii
from bem.matrix_free import FarField
from bem.panels import Panels


def _panels(subdivisions=3, axes=(3.0, 1.0, 0.5)):
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    mesh.vertices *= np.asarray(axes)
    return Panels.from_mesh(mesh.vertices, mesh.faces)


def _hmatrix(g, kind, **kwargs):
    far = FarField(g, far="gauss3", backend="numba")
    return HMatrix(g.centroids, far.points, far.weights, g.normals, kind, **kwargs), far


def test_cluster_tree_nodes_hold_their_points_within_their_radius():
    points = np.random.default_rng(1).standard_normal((1000, 3)) * [5.0, 1.0, 0.2]
    tree = cluster_tree(points, leaf_size=20)
    assert np.array_equal(np.sort(tree.perm), np.arange(1000))
    sorted_points = points[tree.perm]
    for k in range(tree.n_nodes):
        p = sorted_points[tree.start[k]:tree.end[k]]
        assert np.all(np.linalg.norm(p - tree.center[k], axis=1) <= tree.radius[k] * (1 + 1e-12))
        if tree.is_leaf[k]:
            assert p.shape[0] <= 20
        else:  # the children split the node's points between them
            c0, c1 = tree.child[k]
            assert tree.start[c0] == tree.start[k] and tree.end[c0] == tree.start[c1] and tree.end[c1] == tree.end[k]
    # a ball of radius e about each point widens every node's radius by at most e
    widened = node_radii(tree, sorted_points, np.full(1000, 0.1))
    assert np.all(widened <= tree.radius + 0.1 + 1e-12) and np.all(widened >= tree.radius)


@pytest.mark.parametrize("kind", ["double", "single"])
def test_products_match_the_direct_sum_to_the_requested_accuracy(kind):
    # eps 1e-5 per block: the whole product within a few 1e-5 of the direct sum of bem.matrix_free
    g = _panels(4)  # 5120 panels: blocks on several levels
    h, far = _hmatrix(g, kind)
    x = np.random.default_rng(2).standard_normal((g.n_panels, 6))
    direct = far.double(x) if kind == "double" else far.single(x)
    error = np.linalg.norm(h.matmat(x) - direct) / np.linalg.norm(direct)
    assert error < 3e-5
    assert h.stats["far_blocks"] > 100 and h.stats["mean_rank"] < 30
    # compressed: at 5120 panels already about a third of the N^2 float32 values a dense matrix holds
    assert h.memory_bytes < 0.5 * 4 * g.n_panels ** 2
    # one column, or more than six, give the same sums column by column
    assert np.allclose(h.matmat(x[:, :1])[:, 0], h.matmat(x)[:, 0], rtol=0, atol=1e-12 * np.abs(direct).max())
    wide = np.hstack([x, x[:, :2]])
    assert np.array_equal(h.matmat(wide)[:, 6:], h.matmat(x[:, :2]))


def test_a_thin_plate_graded_towards_its_edges_keeps_the_requested_accuracy():
    # a 3 cm plate fitted to its edges and split twice (12416 panels): its blocks join faces 3 cm apart
    # and coplanar strips; with two test rows and columns a cross approximation missed parts of some
    # (3.9e-4 product error), with six 6e-8
    import warnings

    from hulls.adapt import fit_panels
    from hulls.mesh import validate_hull
    from hulls.refine import refine_flat

    box = trimesh.creation.box((1.0, 1.0, 0.03))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the fitting's thin-part warning: the point here is the far field
        hull = refine_flat(refine_flat(fit_panels(validate_hull(box.vertices, box.faces, name="plate"), 800).hull))
    g = Panels.from_mesh(hull.vertices, hull.faces)
    h, far = _hmatrix(g, "double")
    x = np.random.default_rng(5).standard_normal((g.n_panels, 6))
    direct = far.double(x)
    assert np.linalg.norm(h.matmat(x) - direct) / np.linalg.norm(direct) < 3e-5


def test_every_panel_pair_is_in_exactly_one_block():
    # the whole matrix, column by column, equals the direct one: a pair left out or counted twice would not
    g = _panels(2)  # 320 panels, leaves of 8: far and near blocks on every level
    h, far = _hmatrix(g, "double", leaf_size=8, eps=1e-7)
    eye = np.eye(g.n_panels)
    full = np.hstack([h.matmat(eye[:, c:c + 6]) for c in range(0, g.n_panels, 6)])
    direct = np.hstack([far.double(eye[:, c:c + 6]) for c in range(0, g.n_panels, 6)])
    assert h.stats["far_blocks"] > 50
    assert np.abs(full - direct).max() < 1e-5 * np.abs(direct).max()


def test_blocks_that_need_a_higher_rank_are_stored_whole_and_stay_exact():
    g = _panels(3)
    h, far = _hmatrix(g, "double", max_rank=2)
    x = np.random.default_rng(3).standard_normal((g.n_panels, 3))
    direct = far.double(x)
    assert h.stats["whole_far_blocks"] > 0
    assert np.linalg.norm(h.matmat(x) - direct) / np.linalg.norm(direct) < 3e-5


def test_products_are_the_same_run_to_run():
    g = _panels(3)
    h, _ = _hmatrix(g, "double")
    x = np.random.default_rng(4).standard_normal((g.n_panels, 6))
    assert np.array_equal(h.matmat(x), h.matmat(x))


def test_the_hmatrix_solve_agrees_with_the_dense_solve():
    mesh = trimesh.creation.icosphere(subdivisions=4)
    mesh.vertices *= np.asarray([3.0, 1.0, 0.5])
    hm = bem.added_mass((mesh.vertices, mesh.faces), method="hmatrix", symmetry=None)
    dense = bem.added_mass((mesh.vertices, mesh.faces), method="gmres", symmetry=None)
    assert hm.diagnostics.method == "hmatrix"
    diag = np.abs(np.diag(dense.matrix))
    # the far field's point model and eps 1e-5: the six terms within 2e-5 of the dense solve's
    assert np.all(np.abs(np.diag(hm.matrix) - np.diag(dense.matrix)) <= 2e-5 * diag)


@pytest.mark.parametrize("kwargs, message", [
    ({"kind": "both"}, "kind must be 'single' or 'double'"),
    ({"kind": "double", "eps": 1e-12}, "eps must be a relative accuracy"),
    ({"kind": "double", "eta": 0.0}, "eta must be a positive"),
])
def test_bad_parameters_are_refused_by_name(kwargs, message):
    g = _panels(1)
    far = FarField(g, far="gauss3", backend="numba")
    with pytest.raises(BemInputError, match=message):
        HMatrix(g.centroids, far.points, far.weights, g.normals, **kwargs)


def test_mismatched_arrays_and_values_are_refused():
    g = _panels(1)
    far = FarField(g, far="gauss3", backend="numba")
    with pytest.raises(BemInputError, match="HMatrix needs centroids"):
        HMatrix(g.centroids, far.points[:-1], far.weights[:-1], g.normals, "double")
    h = HMatrix(g.centroids, far.points, far.weights, g.normals, "double")
    with pytest.raises(BemInputError, match=r"expects \(80, c\) panel values"):
        h.matmat(np.ones((79, 6)))


def test_a_ladder_given_max_panels_solves_levels_beyond_the_dense_budget_by_the_hmatrix():
    from bem.convergence import converged_added_mass
    from hulls import sphere

    hull = sphere(1.0, 80)
    n = hull.n_panels
    small = 8 * (2 * n) ** 2  # the dense budget holds the first level only
    capped = converged_added_mass(hull, tol=1e-6, fit=False, level_memory=small, symmetry=None)
    assert len(capped.levels) == 1
    assert f"--max-panels {4 * n} lets the hierarchical matrix (bem.hmatrix) solve it" in capped.stop_reason
    ladder = converged_added_mass(hull, tol=1e-6, fit=False, level_memory=small, max_panels=16 * n, symmetry=None)
    assert [lv.panels for lv in ladder.levels] == [n, 4 * n, 16 * n]
    assert [lv.result.diagnostics.method for lv in ladder.levels] == ["direct", "hmatrix", "hmatrix"]
    assert "beyond the dense solve's budgets" in ladder.levels[-1].result.diagnostics.method_reason
    assert "panel budget" in ladder.stop_reason
    # the same three levels solved dense: the estimate within the far field's 1e-5
    dense = converged_added_mass(hull, tol=1e-6, fit=False, max_panels=16 * n, symmetry=None)
    assert np.allclose(ladder.matrix, dense.matrix, rtol=0, atol=1e-4 * np.abs(dense.matrix).max())
