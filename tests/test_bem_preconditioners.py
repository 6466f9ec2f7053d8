"""The block-Jacobi preconditioner of the dense GMRES (bem.preconditioners, bem.dense.gmres_solve)
and the two block_gmres options it needs (x0, slow_after)."""

import numpy as np
import pytest
import trimesh

import bem.dense as dense
from bem.krylov import block_gmres
from bem.operators import DenseOperator
from bem.panels import Panels, neumann_data
from bem.preconditioners import BlockJacobi, spatial_clusters
from hulls import generators
from hulls.refine import refine_flat
from hulls.mesh import validate_hull


def _operator(hull):
    p = Panels.from_mesh(hull.vertices, hull.faces)
    return p, DenseOperator.assemble(p, neumann_data(p.centroids, p.normals, np.zeros(3)))


@pytest.fixture(scope="module")
def thin_plate():
    """A 1 x 1 x 0.02 m plate, its 12 facets split flat to 3072 panels: faces 0.02 m apart see each other
    at nearly 2 pi, the slow GMRES modes of a thin part."""
    m = trimesh.creation.box((1.0, 1.0, 0.02))
    hull = validate_hull(m.vertices, m.faces, name="plate")
    for _ in range(4):
        hull = refine_flat(hull)
    return _operator(hull)


def test_spatial_clusters_partition_into_compact_sets(rng):
    points = rng.normal(size=(1000, 3))
    sets = spatial_clusters(points, 64)
    assert np.array_equal(np.sort(np.concatenate(sets)), np.arange(1000))
    assert all(32 <= s.size <= 64 for s in sets)
    with pytest.raises(Exception, match="block_size must be a positive number"):
        spatial_clusters(points, 0)


def test_block_jacobi_is_the_inverse_of_the_block_diagonal(thin_plate, rng):
    p, op = thin_plate
    pre = BlockJacobi.of_dense(op.matrix, p.centroids, 200)
    v = rng.normal(size=(p.n_panels, 3))
    np.testing.assert_allclose(pre.multiply(pre.apply(v)), v, atol=1e-12)
    idx = pre.blocks[3]
    np.testing.assert_allclose(pre.multiply(v)[idx], op.matrix[np.ix_(idx, idx)] @ v[idx], atol=1e-13)


def test_x0_starts_from_the_guess(rng):
    a = np.eye(60) + 0.3 * rng.normal(size=(60, 60)) / np.sqrt(60)
    b = rng.normal(size=(60, 2))
    exact = np.linalg.solve(a, b)
    res = block_gmres(lambda v, cols: a @ v, b, rtol=1e-10, x0=exact)
    assert res.calls == 1 and np.array_equal(res.x, exact)  # one product: its residual, already converged
    near = exact + 1e-6 * rng.normal(size=exact.shape)
    res = block_gmres(lambda v, cols: a @ v, b, rtol=1e-10, x0=near)
    plain = block_gmres(lambda v, cols: a @ v, b, rtol=1e-10)
    assert res.converged(1e-10) and res.calls < plain.calls
    np.testing.assert_allclose(res.x, exact, atol=1e-8)


def test_slow_after_stops_every_column_when_one_is_slow(rng):
    n = 200
    fast = np.eye(n) + 0.05 * rng.normal(size=(n, n)) / np.sqrt(n)
    slow = np.diag(np.linspace(0.01, 1.0, n))  # spread spectrum: many products
    b = rng.normal(size=(n, 2))

    def matmat_of(ops):
        return lambda v, cols: np.column_stack([ops[c] @ v[:, k] for k, c in enumerate(cols)])

    res = block_gmres(matmat_of([fast, slow]), b, rtol=1e-10, slow_after=(4, 1e-3))
    assert res.calls == 4 and np.all(res.products == 4) and res.residual[1] > 1e-3
    for c, a in enumerate([fast, slow]):  # the estimates they stopped on are the residuals of x
        true = np.linalg.norm(b[:, c] - a @ res.x[:, c]) / np.linalg.norm(b[:, c])
        assert true == pytest.approx(res.residual[c], rel=1e-6)
    res = block_gmres(matmat_of([fast, fast]), b, rtol=1e-10, slow_after=(4, 1e-3))
    assert res.converged(1e-10) and res.calls > 4  # none slow: no stop


def test_thin_plate_goes_on_preconditioned_and_agrees_with_lu(thin_plate, monkeypatch):
    p, op = thin_plate
    _, small_products, _ = dense.gmres_solve(op, op.rhs, p.centroids)
    monkeypatch.setattr(dense, "PRECONDITION_MIN_PANELS", 0)  # 3072 panels: below it the blocks would not pay
    x, products, residual = dense.gmres_solve(op, op.rhs, p.centroids)
    plain, plain_products, _ = dense.gmres_solve(op, op.rhs)  # without centroids: plain GMRES
    assert residual <= 1e-10 and products < plain_products == small_products
    lu = DenseOperator(op.matrix.copy())
    lu.factor()
    ref = lu.solve(op.rhs)
    scale = np.abs(ref).max(axis=0)
    np.testing.assert_allclose(x / scale, ref / scale, atol=1e-8)  # residual 1e-10, condition number < 100
    np.testing.assert_allclose(plain / scale, ref / scale, atol=1e-8)


def test_smooth_hull_never_builds_the_blocks(monkeypatch):
    p, op = _operator(generators.ellipsoid((3.0, 1.0, 0.5), panels=2000))

    def refuse(*args, **kwargs):
        raise AssertionError("the blocks were built for a smooth hull")

    monkeypatch.setattr(dense.BlockJacobi, "of_dense", refuse)
    x, products, residual = dense.gmres_solve(op, op.rhs, p.centroids)
    _, plain_products, _ = dense.gmres_solve(op, op.rhs)
    assert residual <= 1e-10 and products == plain_products


def _folded_solutions(hull, monkeypatch):
    """(plain, preconditioned, LU) solutions of the folded solver, and the preconditioned one's blocks built."""
    from bem.problem import RadiationProblem
    from bem.symmetric import solve_symmetric

    problem = RadiationProblem.build(hull.vertices, hull.faces)
    built = []
    original = BlockJacobi.__init__

    def counting(self, block_of, blocks):
        built.append(block_of(blocks[0]).dtype)  # the kind of the folded block being preconditioned
        original(self, block_of, blocks)

    monkeypatch.setattr(BlockJacobi, "__init__", counting)
    monkeypatch.setattr(dense, "PRECONDITION_MIN_PANELS", 0)  # these blocks are small: allow the switch
    shipped = solve_symmetric(problem)
    kinds = list(built)
    monkeypatch.setattr(dense, "SLOW_AFTER", (10**6, 1.0))  # never switch: the folded solver before it
    plain = solve_symmetric(problem)
    lu = solve_symmetric(problem, sub_solver="lu")
    return plain, shipped, lu, kinds


def test_folded_thin_plate_goes_on_preconditioned_and_agrees_with_lu(monkeypatch):
    m = trimesh.creation.box((1.0, 1.0, 0.02))
    hull = validate_hull(m.vertices, m.faces, name="plate")
    for _ in range(3):
        hull = refine_flat(hull)
    plain, shipped, lu, kinds = _folded_solutions(hull, monkeypatch)
    assert shipped.method.startswith("symmetric:") and kinds  # folded, and its blocks were built
    assert shipped.iterations < plain.iterations
    scale = np.abs(lu.potentials).max(axis=0)
    np.testing.assert_allclose(shipped.potentials / scale, lu.potentials / scale, atol=1e-9)


def test_folded_complex_blocks_are_preconditioned_as_complex(monkeypatch):
    # a thin hexagonal plate folds on C6: characters exp(2 pi i m / 6), complex folded blocks
    m = trimesh.creation.cylinder(radius=0.5, height=0.02, sections=6)
    hull = validate_hull(m.vertices, m.faces, name="hexagon")
    for _ in range(3):
        hull = refine_flat(hull)
    plain, shipped, lu, kinds = _folded_solutions(hull, monkeypatch)
    assert "C6" in shipped.method and np.dtype(complex) in kinds
    scale = np.abs(lu.potentials).max(axis=0)
    np.testing.assert_allclose(shipped.potentials / scale, lu.potentials / scale, atol=1e-9)
    np.testing.assert_allclose(plain.potentials / scale, lu.potentials / scale, atol=1e-9)
