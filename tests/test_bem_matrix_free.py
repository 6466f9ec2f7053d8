"""Matrix-free and FMM solves against the dense solve; far-field sums against a plain reference; the chooser."""

import numpy as np
import pytest

import hulls.generators as gen
from bem.matrix_free import (
    BlockJacobi,
    FarField,
    MatrixFreeOperator,
    fmm_available,
    solve_potentials_matrix_free,
)
from bem.krylov import block_gmres
from bem.method import MethodChoice, choose_method, main, solve_potentials_auto
from bem.thresholds import HMATRIX_BYTES_PER_PANEL
from bem.operators import PanelGeometry, assemble_direct
from bem.solver import neumann_data, solve_potentials, tensor_from_potentials

POINT = (0.2, 0.1, -0.1)


@pytest.fixture(scope="module")
def dense_5k():
    h = gen.ellipsoid(axes=(3.0, 1.0, 0.5), panels=5000)
    sol = solve_potentials(h.vertices, h.faces, POINT, method="direct")
    return h, sol, tensor_from_potentials(sol.potentials, sol.neumann, sol.areas, 1025.0)


@pytest.fixture(scope="module")
def small():
    h = gen.ellipsoid(axes=(2.0, 1.0, 0.7), panels=600)
    g = PanelGeometry.from_mesh(h.vertices, h.faces)
    return h, g, neumann_data(g.centroids, g.normals, np.array(POINT))


def relative(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_far_field_sums_match_plain_reference(small, rng):
    """The numba sums against numpy broadcasting of the point-source/point-dipole formulas."""
    _, g, _ = small
    x = rng.normal(size=(g.n_panels, 4))
    ff = FarField(g, far="gauss3", backend="numba")
    y = g.qpoints.reshape(-1, 3)
    w = np.repeat(g.areas / 3.0, 3)
    nrm = np.repeat(g.normals, 3, axis=0)
    d = g.centroids[:, None, :] - y[None, :, :]
    r = np.linalg.norm(d, axis=2)
    single = (w / (4 * np.pi * r)) @ np.repeat(x, 3, axis=0)
    double = (w * np.einsum("ipc,pc->ip", d, nrm) / (4 * np.pi * r**3)) @ np.repeat(x, 3, axis=0)
    np.testing.assert_allclose(ff.single(x), single, rtol=1e-12, atol=1e-14 * np.abs(single).max())
    np.testing.assert_allclose(ff.double(x), double, rtol=1e-12, atol=1e-14 * np.abs(double).max())


def test_operator_close_to_dense_matrix(small, rng):
    """Exact near field + point far field: the product differs from the dense one by the far-field model only."""
    _, g, q = small
    matrix, rhs = assemble_direct(g, q)
    op = MatrixFreeOperator.build(g, q, backend="numba", far="gauss3")
    x = rng.normal(size=(g.n_panels, 6))
    assert relative(op.matmat(x), matrix @ x) < 1e-3
    assert relative(op.rhs, rhs) < 1e-4
    # the near-field part is the dense matrix on its pattern, exactly
    near = op.near_matrix.tocoo()
    np.testing.assert_allclose(near.data, matrix[near.row, near.col], rtol=1e-11, atol=1e-15)


def test_block_gmres_solves_a_dense_system(rng):
    a = np.eye(300) * 0.5 + rng.normal(scale=0.2 / np.sqrt(300), size=(300, 300))
    b = rng.normal(size=(300, 3))
    b[:, 2] = 0.0
    res = block_gmres(lambda v, cols: a @ v, b, rtol=1e-11, restart=15)
    x, products, residual = res.x, res.calls, res.residual.max()
    np.testing.assert_allclose(a @ x, b, atol=1e-9 * np.abs(b).max())
    assert residual < 1e-10 and products > 15  # restarted at least once


def test_block_jacobi_inverts_its_blocks(small, rng):
    _, g, q = small
    op = MatrixFreeOperator.build(g, q)
    pre = BlockJacobi.of_sparse(op.near_matrix, g.centroids, block_size=64)
    assert sum(b.size for b in pre.blocks) == g.n_panels
    assert max(b.size for b in pre.blocks) <= 64
    v = rng.normal(size=(g.n_panels, 2))
    y = pre.apply(v)
    for idx in pre.blocks[:5]:
        sub = op.near_matrix[idx][:, idx].toarray()
        np.testing.assert_allclose(sub @ y[idx], v[idx], atol=1e-10)


def test_matrix_free_matches_dense_5k(dense_5k):
    h, dense, jj = dense_5k
    sol = solve_potentials_matrix_free(h.vertices, h.faces, POINT, backend="numba", rtol=1e-8)
    assert sol.method == "matrix-free" and sol.residual <= 1e-7 and 0 < sol.iterations < 30
    jj_mf = tensor_from_potentials(sol.potentials, sol.neumann, sol.areas, 1025.0)
    assert relative(jj_mf, jj) < 2e-5
    assert relative(sol.potentials, dense.potentials) < 5e-5


def test_preconditioned_matrix_free_converges_to_the_same(dense_5k):
    h, dense, jj = dense_5k
    sol = solve_potentials_matrix_free(h.vertices, h.faces, POINT, backend="numba", rtol=1e-8, precondition=True)
    jj_mf = tensor_from_potentials(sol.potentials, sol.neumann, sol.areas, 1025.0)
    assert relative(jj_mf, jj) < 2e-5


@pytest.mark.skipif(not fmm_available(), reason="fmm3dpy is not installed (optional extra 'fast')")
def test_fmm_matches_dense_5k(dense_5k):
    h, dense, jj = dense_5k
    sol = solve_potentials_matrix_free(h.vertices, h.faces, POINT, backend="fmm", far="centroid", rtol=1e-7)
    assert sol.method == "fmm"
    jj_fmm = tensor_from_potentials(sol.potentials, sol.neumann, sol.areas, 1025.0)
    assert relative(jj_fmm, jj) < 3e-4  # centroid far model: 1.2e-4 measured


@pytest.mark.skipif(not fmm_available(), reason="fmm3dpy is not installed (optional extra 'fast')")
def test_fmm_far_field_equals_direct_sum(small, rng):
    _, g, _ = small
    x = rng.normal(size=(g.n_panels, 6))
    for far in ("gauss3", "centroid"):
        direct = FarField(g, far=far, backend="numba")
        fmm = FarField(g, far=far, backend="fmm", fmm_eps=1e-10)
        assert relative(fmm.double(x), direct.double(x)) < 1e-8
        assert relative(fmm.single(x[:, :1]), direct.single(x[:, :1])) < 1e-8


def test_chooser_picks_o_n_memory_when_dense_does_not_fit():
    n = 20000  # dense matrix 1.6 GB: GMRES stores it in float32 (bem.dense.GMRES_MATRIX_DTYPE)
    roomy = choose_method(n, available_memory=64 * 10**9, fmm_available=True)
    assert roomy.name == "gmres"
    tight = choose_method(n, available_memory=2 * 10**9, fmm_available=False)
    # 1.6 GB matrix, 0.09 GB GMRES vectors and block inverses: the compressed far field (0.96 GB) fits
    assert tight.name == "hmatrix" and "dense matrix needs 1.69 GB" in tight.reason
    assert tight.memory_bytes == HMATRIX_BYTES_PER_PANEL * n
    big = choose_method(100000, available_memory=10 * 10**9, fmm_available=True)
    assert big.name == "hmatrix" and big.memory_bytes < 0.6 * 10 * 10**9
    # where even the compressed far field does not fit: the O(N) sums, by fmm3dpy if installed
    small = choose_method(100000, available_memory=4 * 10**9, fmm_available=True)
    assert small.name == "fmm" and "compressed far field about 4.8 GB" in small.reason
    assert choose_method(100000, available_memory=4 * 10**9, fmm_available=False).name == "matrix-free"
    assert choose_method(800, available_memory=8 * 10**9).name == "direct"
    sym = choose_method(20000, symmetry=8, available_memory=2 * 10**9)
    assert isinstance(sym, MethodChoice) and sym.name == "symmetric"
    with pytest.raises(MemoryError, match="even matrix-free"):
        choose_method(10**6, available_memory=10**8)
    with pytest.raises(ValueError, match="n_panels must be an integer"):
        choose_method(2.5)


def test_auto_dispatch_runs_matrix_free_when_memory_is_short(capsys):
    h = gen.screw_shell(k=3, panels=800)
    ref = solve_potentials(h.vertices, h.faces, POINT, method="direct")
    sol, choice = solve_potentials_auto(h.vertices, h.faces, POINT, detect=False, available_memory=5 * 10**6)
    assert choice.name == "matrix-free" and sol.method == "matrix-free"
    assert relative(sol.potentials, ref.potentials) < 1e-4
    sym, choice = solve_potentials_auto(h.vertices, h.faces, POINT)
    assert choice.name == "symmetric" and sym.method == "symmetric:C3"
    assert relative(sym.potentials, ref.potentials) < 1e-10
    assert main(["20000", "--memory-gb", "1", "--no-fmm"]) == 0
    assert capsys.readouterr().out.startswith("matrix-free: the dense matrix needs")


@pytest.mark.skipif(not fmm_available(), reason="fmm3dpy is not installed (optional extra 'fast')")
def test_fmm_one_call_per_column_equals_one_call(small, rng):
    _, g, _ = small
    x = rng.normal(size=(g.n_panels, 6))
    split = FarField(g, far="centroid", backend="fmm", fmm_eps=1e-10, fmm_split=True)
    joint = FarField(g, far="centroid", backend="fmm", fmm_eps=1e-10, fmm_split=False)
    assert relative(split.double(x), joint.double(x)) < 1e-9
    assert relative(split.single(x), joint.single(x)) < 1e-9


def test_near_pattern_uses_each_source_panels_own_radius():
    """A mesh whose panels differ in size by 8x: the CSR pattern is exactly the pairs |c_i - c_j| < near rho_j
    (brute force), and its candidate search does not grow with the largest panel."""
    from bem.matrix_free import _near_pattern

    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3)
    v = np.array(m.vertices)
    v[:, 0] = np.sinh(4.0 * v[:, 0]) / 4.0  # panels stretched along x by up to cosh(4) = 27 at the tips
    g = PanelGeometry.from_mesh(v, np.array(m.faces))
    rho = np.sqrt(g.radius2)
    assert rho.max() > 5 * rho.min()  # three radius bins of the search
    indptr, indices = _near_pattern(g, 6.0)
    d2 = ((g.centroids[:, None, :] - g.centroids[None, :, :]) ** 2).sum(axis=2)
    want = (d2 < 36.0 * g.radius2[None, :]) | np.eye(g.n_panels, dtype=bool)
    got = np.zeros_like(want)
    for i in range(g.n_panels):
        got[i, indices[indptr[i]:indptr[i + 1]]] = True
        assert np.all(np.diff(indices[indptr[i]:indptr[i + 1]]) > 0)  # sorted, no duplicates
    np.testing.assert_array_equal(got, want)


def test_max_memory_budget_is_honoured():
    from bem.errors import InsufficientMemoryError

    roomy = choose_method(20000, available_memory=64 * 10**9, fmm_available=False)
    assert roomy.name == "gmres"
    capped = choose_method(20000, available_memory=64 * 10**9, fmm_available=False, max_memory=10**9)
    assert capped.name == "hmatrix" and "budget max_memory 1 GB" in capped.reason
    assert capped.memory_bytes <= 10**9
    tighter = choose_method(20000, available_memory=64 * 10**9, fmm_available=False, max_memory=4 * 10**8)
    assert tighter.name == "matrix-free" and tighter.memory_bytes <= 4 * 10**8
    with pytest.raises(InsufficientMemoryError, match="even matrix-free"):
        choose_method(20000, available_memory=64 * 10**9, max_memory=10**7)
    with pytest.raises(ValueError, match="max_memory must be a positive number of bytes"):
        choose_method(20000, max_memory=-1)
