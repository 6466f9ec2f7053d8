"""The single-precision storage of the matrices that GMRES solves (bem.dense.GMRES_MATRIX_DTYPE): dense, folded
on a symmetry (bem.symmetric), beside a boundary (bem.boundaries) and of several bodies (bem.multibody).

What is tested: which solves store float32 (GMRES from SINGLE_MATRIX_MIN_PANELS panels, never LU),
that a stored entry is the float64 entry within two float32 units in the last place, that the
tensor of a GMRES solve on the float32 matrix is that of the float64 matrix to 1e-8 (measured
1e-11 to 1e-9: the rounding errors of a row average out), that the memory plan counts 4 bytes an
entry, and that the LU of a float32 matrix (the fallback when GMRES misses its tolerance) gives
float64 potentials close to the float64 LU's.
"""

import numpy as np
import pytest

import bem
from bem.dense import GMRES_RTOL, gmres_solve, matrix_bytes, matrix_dtype, solve_dense
from bem.operators import DenseOperator, assemble_direct, matmat6
from bem.problem import RadiationProblem, tensor_from_potentials
from bem.solver import solve_plan
from bem.thresholds import DIRECT_MAX_PANELS, SINGLE_MATRIX_MIN_PANELS
from hulls import ellipsoid, validate_hull


def _mesh(panels: int):
    h = ellipsoid((3.0, 1.0, 0.5), panels)
    return validate_hull(h.vertices, h.faces, name="ellipsoid_file")  # no generator: a plain mesh


def test_which_solves_store_single_precision():
    assert matrix_dtype(DIRECT_MAX_PANELS, "auto") == np.float64  # LU
    assert matrix_dtype(SINGLE_MATRIX_MIN_PANELS - 1, "auto") == np.float64  # GMRES, but small
    assert matrix_dtype(SINGLE_MATRIX_MIN_PANELS, "auto") == np.float32
    assert matrix_dtype(SINGLE_MATRIX_MIN_PANELS, "gmres") == np.float32
    assert matrix_dtype(30000, "direct") == np.float64  # an LU asked for keeps double precision
    assert matrix_bytes(20000) == 4 * 20000 ** 2 and matrix_bytes(1000) == 8 * 1000 ** 2


def test_stored_entries_are_the_double_entries_rounded():
    h = _mesh(300)
    problem = RadiationProblem.build(h.vertices, h.faces)
    a64, rhs64 = assemble_direct(problem.panels, problem.neumann)
    a32, rhs32, sums32 = assemble_direct(problem.panels, problem.neumann, dtype=np.float32, return_row_sums=True)
    assert a32.dtype == np.float32 and rhs32.dtype == np.float64 and sums32.dtype == np.float64
    np.testing.assert_array_equal(rhs32, rhs64)  # the right-hand side is not rounded
    # the solid angle is stored, then scaled by 1 / (4 pi): two roundings of 2^-24 each
    assert np.all(np.abs(a32 - a64) <= 2.0 ** -23 * np.abs(a64))
    assert np.max(np.abs(sums32 - 1.0)) < 1e-6  # still a closed surface by the row-sum check
    with pytest.raises(bem.BemInputError, match="float64 or float32"):
        assemble_direct(problem.panels, problem.neumann, dtype=np.float16)
    x = np.random.default_rng(3).standard_normal((h.n_panels, 6))
    # the product sums in float64: exactly the product of the rounded matrix
    np.testing.assert_allclose(matmat6(a32, x), a32.astype(np.float64) @ x, rtol=0, atol=1e-12)


def test_gmres_on_the_single_matrix_gives_the_double_tensor():
    h = _mesh(SINGLE_MATRIX_MIN_PANELS + 200)
    problem = RadiationProblem.build(h.vertices, h.faces)
    single = solve_dense(problem)  # method auto: GMRES on the float32 matrix
    assert single.method == "gmres" and single.residual <= 10 * GMRES_RTOL
    op = DenseOperator.assemble(problem.panels, problem.neumann, dtype=np.float64)
    phi64, _, _ = gmres_solve(op, op.rhs, problem.panels.centroids)
    areas = problem.panels.areas
    t32 = tensor_from_potentials(single.potentials, problem.neumann, areas, 1025.0)
    t64 = tensor_from_potentials(phi64, problem.neumann, areas, 1025.0)
    assert np.abs(t32 - t64).max() < 1e-8 * np.abs(t64).max()
    # panel by panel the potentials move by the rounding only (measured 2e-8 of the largest)
    assert np.abs(single.potentials - phi64).max() < 1e-6 * np.abs(phi64).max()


def test_memory_plan_counts_four_bytes_an_entry_for_gmres():
    h = _mesh(SINGLE_MATRIX_MIN_PANELS + 200)
    n = h.n_panels
    assert solve_plan(h, symmetry=None).memory_bytes == 4 * n * n
    assert solve_plan(h, symmetry=None, method="direct").memory_bytes == 8 * n * n


def test_lu_of_a_single_matrix_returns_double_potentials():
    h = _mesh(300)
    problem = RadiationProblem.build(h.vertices, h.faces)
    ref = bem.solve_potentials(h.vertices, h.faces, method="direct").potentials
    op = DenseOperator.assemble(problem.panels, problem.neumann, dtype=np.float32)
    op.factor()
    phi = op.solve(op.rhs)
    assert phi.dtype == np.float64
    assert np.abs(phi - ref).max() < 1e-5 * np.abs(ref).max()


def test_folded_blocks_of_a_symmetric_mesh_in_single_precision_give_the_double_tensor(monkeypatch):
    import bem.symmetric as symmetric
    from hulls.symmetry import declared_symmetry

    h = _mesh(2 * SINGLE_MATRIX_MIN_PANELS + 400)  # one mirror: two folded blocks of about 4200 rows
    mirror = declared_symmetry("xz")
    single = bem.added_mass(h, symmetry=mirror, method="symmetric", rho=1025.0)
    assert single.diagnostics.method.startswith("symmetric")
    reduction = symmetric.symmetry_reduction(RadiationProblem.build(h.vertices, h.faces).panels, mirror,
                                             h.vertices, h.faces)
    assert symmetric.folded_dtype(reduction.problem_sizes) == np.float32
    sizes, complex_ = reduction.problem_sizes, reduction.is_complex
    assert reduction.folded_bytes() == sum((8 if c else 4) * s * s for s, c in zip(sizes, complex_))
    monkeypatch.setattr(symmetric, "SINGLE_MATRIX_MIN_PANELS", 10 ** 9)  # the same solve, stored in float64
    assert symmetric.folded_dtype(reduction.problem_sizes) == np.float64
    double = bem.added_mass(h, symmetry=mirror, method="symmetric", rho=1025.0)
    assert np.abs(single.raw_matrix - double.raw_matrix).max() < 1e-8 * np.abs(double.raw_matrix).max()


def test_image_system_beside_a_seabed_in_single_precision_gives_the_double_tensor(monkeypatch):
    import bem.dense as dense
    from bem.boundaries import added_mass_bounded

    h = _mesh(SINGLE_MATRIX_MIN_PANELS + 200)
    single = added_mass_bounded(h, "seabed:z=-1.0", rho=1025.0, method="gmres")  # dense: hull and image rows
    assert "gmres+images" in single.result.diagnostics.method
    assert matrix_dtype(h.n_panels, "gmres") == np.float32
    monkeypatch.setattr(dense, "SINGLE_MATRIX_MIN_PANELS", 10 ** 9)  # the same solve, stored in float64
    assert matrix_dtype(h.n_panels, "gmres") == np.float64
    double = added_mass_bounded(h, "seabed:z=-1.0", rho=1025.0, method="gmres")
    a, b = single.result.raw_matrix, double.result.raw_matrix
    assert np.abs(a - b).max() < 1e-8 * np.abs(b).max()


def test_two_bodies_in_single_precision_give_the_double_tensor(monkeypatch):
    import bem.dense as dense
    from bem.multibody import added_mass_bodies
    from hulls import sphere

    a = sphere(0.5, SINGLE_MATRIX_MIN_PANELS // 2 + 200)
    b = validate_hull(a.vertices + np.array([2.0, 0.0, 0.0]), a.faces, name="b")
    assert matrix_dtype(a.n_panels + b.n_panels, "gmres") == np.float32
    single = added_mass_bodies([a, b], rho=1025.0, method="gmres")
    monkeypatch.setattr(dense, "SINGLE_MATRIX_MIN_PANELS", 10 ** 9)  # the same solve, stored in float64
    double = added_mass_bodies([a, b], rho=1025.0, method="gmres")
    assert single.matrix.shape == (12, 12)
    assert np.abs(single.matrix - double.matrix).max() < 1e-8 * np.abs(double.matrix).max()


def test_a_plan_scaled_past_the_threshold_counts_four_bytes_an_entry():
    h = _mesh(2000)  # LU-sized: float64
    n = h.n_panels
    plan = solve_plan(h, symmetry=None)
    assert plan.memory_bytes == 8 * n * n and plan.entry_bytes == 8
    finer = plan.scaled(4)  # 4n panels: GMRES on a float32 matrix
    assert finer.memory_bytes == matrix_bytes(4 * n) == 4 * (4 * n) ** 2 and finer.entry_bytes == 4
    assert finer.scaled(4).memory_bytes == 4 * (16 * n) ** 2
    assert solve_plan(h, symmetry=None, method="direct").scaled(4).memory_bytes == 8 * (4 * n) ** 2
