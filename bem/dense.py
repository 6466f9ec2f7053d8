"""The six radiation problems solved on the dense N x N matrix: LU, or GMRES on its one-pass product.

Discretisation (:mod:`bem.operators`): constant potential on flat triangles,
collocation at the centroids, the exterior direct formulation
``(1/2 I - D) phi = -S q``. The matrix ``1/2 I - D`` has the exact diagonal 1/2
(the own panel's principal value is 0), so a diagonal (Jacobi) preconditioner
would be a no-op; unpreconditioned GMRES converges in 7-10 iterations on
spheres and ellipsoids up to aspect 10, 16 on a cube and 30 on a (1, 1, 0.02)
disk. Each iteration is one pass over the matrix for all six right-hand sides
(:func:`bem.operators.matmat6` through :func:`bem.krylov.block_gmres`).
Where the panels' centroids are given, the system has ``PRECONDITION_MIN_PANELS`` rows or more
and GMRES converges slowly (``SLOW_AFTER``), it goes on right-preconditioned by the matrix's
own diagonal blocks on spatial clusters (:class:`bem.preconditioners.BlockJacobi`). Measured
alone (``benchmarks/bench_preconditioner.py``): the RexROV union of 21504 panels 47 -> 28
products, 11.7 -> 7.3 s; a box-and-plate ROV of 28672 panels gains nothing (37 -> 38 products,
21.5 -> 23.1 s); smooth hulls, cubes and the WHOI glider converge fast without it and never
build it.

Depends on: numpy, threadpoolctl, bem.operators, bem.krylov, bem.preconditioners, bem.problem, bem.thresholds.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from threadpoolctl import threadpool_limits

from bem.errors import BemInputError, GmresNotConvergedError
from bem.krylov import block_gmres
from bem.operators import DEFAULT_RULE, DenseOperator, QuadratureRule, check_closed_surface
from bem.preconditioners import BlockJacobi
from bem.problem import PotentialSolution, RadiationProblem, check_potentials
from bem.thresholds import DIRECT_MAX_PANELS, SINGLE_MATRIX_MIN_PANELS

__all__ = ["solve_dense", "solve_operator", "gmres_solve", "solve_potentials", "matrix_dtype", "matrix_bytes",
           "DENSE_METHODS", "GMRES_MATRIX_DTYPE", "GMRES_RTOL", "GMRES_RESTART", "GMRES_MAX_PRODUCTS", "SLOW_AFTER",
           "BLOCK_SIZE", "PRECONDITION_MIN_PANELS"]

log = logging.getLogger(__name__)

#: Relative residual ``|b - A x| / |b|`` at which GMRES stops, per column.
GMRES_RTOL = 1e-10
#: Krylov dimension before a restart; each basis vector is (N, 6) float64.
GMRES_RESTART = 60
#: Products before GMRES gives up (ten full cycles).
GMRES_MAX_PRODUCTS = 600
#: ``(m, r)``: if a column's plain GMRES residual is still above r after m products, all go on
#: block-Jacobi preconditioned. At 1e-2 after 6, GMRES is heading for 30 products or more (6 log(1e-10)
#: / log(r)): box frames and CAD unions (2-3e-2: the RexROV's 47, the saga AUV's 45, a box-and-plate
#: ROV's 37); smooth hulls are at 1e-6 to 1e-9 (8-14 products), a cube at 5e-5 (17), the WHOI glider
#: at 2e-3 (24), where the blocks cost more than they save.
SLOW_AFTER = (6, 1e-2)
#: Most panels per block of that preconditioner: blocks of N/16 panels, 256 to BLOCK_SIZE (bisection
#: then makes them half to all of that). Larger blocks take fewer products (the RexROV union of 5376
#: panels 22, 22, 20 from the start at 256, 512, 1024) but their inverses cost 2 N s^2 flops to build
#: (4.6 s at 28672 panels and 1024) and N s per product: 512 keeps both small. The inverses hold at
#: most 8 N BLOCK_SIZE bytes (0.1 GB at 24000 panels, 2 % of the matrix).
BLOCK_SIZE = 512
#: Fewest panels (rows of a dense matrix or of a folded block) for which a slow GMRES goes on
#: preconditioned: below, a matrix pass costs too little for the blocks to pay (bench_preconditioner:
#: 0.6 s of blocks to save 3 products of 0.03 s on a 7168-panel box-and-plate ROV, 24 % of a pass per
#: product; 16.2 -> 11.1 s on the 21504-panel RexROV).
PRECONDITION_MIN_PANELS = 10000
#: The methods of :func:`solve_dense`.
DENSE_METHODS = ("auto", "direct", "gmres")
#: Storage of a matrix that GMRES solves from SINGLE_MATRIX_MIN_PANELS panels (bem.thresholds): single precision.
#: Each entry is computed in float64 and stored rounded (relative 1.2e-7 at most); the products sum in float64, so
#: GMRES solves the rounded matrix to GMRES_RTOL as before, reading half the bytes per product, in half
#: the memory. Measured (benchmarks/bench_matrix_precision.py): the tensors of a 5008-panel ellipsoid
#: and of the saga and RexROV unions at 6000 panels move by 1e-11 to 1e-9 relative (the rounding
#: errors of N entries per row average out), the GMRES products are the same in number, and a
#: product of a 20000-panel matrix takes 0.23 s instead of 0.41 s on two loaded cores. LU keeps
#: float64 (its O(N^3) work is compute-bound, and it runs on small matrices).
GMRES_MATRIX_DTYPE = np.float32


def matrix_dtype(n: int, method: str = "auto") -> np.dtype:
    """The storage of :func:`solve_dense`'s n x n matrix: ``GMRES_MATRIX_DTYPE`` where GMRES solves it and n >=
    ``SINGLE_MATRIX_MIN_PANELS``, else float64 (LU, and the small matrices)."""
    gmres = method == "gmres" or (method == "auto" and n > DIRECT_MAX_PANELS)
    return np.dtype(GMRES_MATRIX_DTYPE if gmres and n >= SINGLE_MATRIX_MIN_PANELS else np.float64)


def matrix_bytes(n: int, method: str = "auto") -> int:
    """Bytes of :func:`solve_dense`'s n x n matrix (:func:`matrix_dtype`)."""
    return matrix_dtype(n, method).itemsize * n * n


def _check_method(method) -> str:
    if method not in DENSE_METHODS:
        raise BemInputError(f"Unknown method {method!r}; expected one of {', '.join(map(repr, DENSE_METHODS))} "
                            f"(auto = dense LU up to {DIRECT_MAX_PANELS} panels, GMRES above).")
    return method


def solve_dense(problem: RadiationProblem, method: str = "auto", progress: bool = False,
                rule: QuadratureRule = DEFAULT_RULE) -> PotentialSolution:
    """Solve the six radiation problems of ``problem`` on the dense matrix.

    method : "auto" (dense LU up to ``DIRECT_MAX_PANELS`` panels, GMRES above, LU if GMRES
        misses its tolerance), "direct" or "gmres" (to ``GMRES_RTOL``; raises
        :class:`GmresNotConvergedError` if it stalls). progress: a tqdm bar for the assembly.
    """
    _check_method(method)
    t0 = time.perf_counter()
    op = DenseOperator.assemble(problem.panels, problem.neumann, rule=rule, progress=progress,
                                dtype=matrix_dtype(problem.n_panels, method))
    check_closed_surface(op.row_sums)
    t1 = time.perf_counter()
    phi, chosen, iterations, residual = solve_operator(op, op.rhs, method, centroids=problem.panels.centroids)
    t2 = time.perf_counter()
    check_potentials(phi, "BEM system")
    return PotentialSolution.of(problem, phi, method=chosen, iterations=int(iterations), residual=residual,
                                time_assembly_s=t1 - t0, time_solve_s=t2 - t1)


def solve_operator(op: DenseOperator, rhs, method: str = "auto", centroids=None):
    """Solve ``op X = rhs`` (rhs (N, k)): dense LU, or GMRES on the one-pass product (:func:`solve_dense`'s rules).

    method "auto": LU up to ``DIRECT_MAX_PANELS`` rows, GMRES to ``GMRES_RTOL`` above (LU on the same
    matrix if GMRES misses it, logged); "direct"; "gmres" (raises :class:`GmresNotConvergedError` if
    it stalls). centroids (N, 3), m: the panels' collocation points; given, GMRES goes on
    block-Jacobi preconditioned where it converges slowly (:func:`gmres_solve`). The LU is in place:
    ``op``'s matrix is overwritten. Returns (X, the method used: "direct", "gmres" or "direct after
    gmres", GMRES products, largest relative residual or NaN after LU).
    """
    _check_method(method)
    n = op.shape[0]
    chosen = method if method != "auto" else ("direct" if n <= DIRECT_MAX_PANELS else "gmres")
    iterations = 0
    residual = float("nan")
    if chosen == "gmres":
        phi, iterations, residual = gmres_solve(op, rhs, centroids)
        if residual > 10 * GMRES_RTOL:
            if method == "gmres":
                raise GmresNotConvergedError(
                    f"GMRES reached only a relative residual {residual:.2e} (target {GMRES_RTOL:g}) after "
                    f"{iterations} iterations on {n} panels. The second-kind system converges fast on a closed, "
                    "consistently oriented surface: check the mesh is watertight with outward normals, "
                    "or use method='direct'."
                )
            log.warning("GMRES reached only a relative residual %.2e after %d iterations on %d panels; "
                        "solving by dense LU instead", residual, iterations, n)
            chosen = "direct after gmres"  # auto: fall back to LU on the same matrix
    if chosen.startswith("direct"):
        op.factor()  # in place: the residual cannot be recomputed afterwards
        phi = op.solve(rhs)
        residual = float("nan")
    return phi, chosen, iterations, residual


def block_size(n: int) -> int:
    """Most panels per block of the block-Jacobi preconditioner of an n-panel system (``BLOCK_SIZE``)."""
    return int(min(BLOCK_SIZE, max(256, n // 16)))


def gmres_solve(op: DenseOperator, rhs, centroids=None) -> tuple[np.ndarray, int, float]:
    """``X`` with ``op X = rhs`` (N, k) by GMRES to ``GMRES_RTOL``: (X, products, largest relative residual).

    Without centroids, or below ``PRECONDITION_MIN_PANELS``, plain restarted GMRES. With the panels'
    centroids (N, 3), m: plain GMRES,
    except that if a residual estimate is still above ``SLOW_AFTER[1]`` after ``SLOW_AFTER[0]``
    products, the columns not yet converged go on from where they are, right-preconditioned by
    :class:`bem.preconditioners.BlockJacobi` (blocks of :func:`block_size` panels cut from the
    matrix): the correction ``dX`` of ``op dX = rhs - op X`` (one product) solved as ``op M^-1 Y =
    rhs - op X``, ``dX = M^-1 Y``, to ``|rhs - op (X + dX)| <= GMRES_RTOL |rhs|``. The residuals are
    verified (computed) except those GMRES stopped on in its first cycle.
    """
    rhs = np.asarray(rhs, dtype=np.float64)
    plain = (lambda v, columns: op.matmat(v))
    if centroids is None or op.shape[0] < PRECONDITION_MIN_PANELS:
        krylov = block_gmres(plain, rhs, rtol=GMRES_RTOL, restart=GMRES_RESTART, maxiter=GMRES_MAX_PRODUCTS)
        return krylov.x, krylov.calls, float(krylov.residual.max())
    first = block_gmres(plain, rhs, rtol=GMRES_RTOL, restart=GMRES_RESTART, maxiter=GMRES_MAX_PRODUCTS,
                        slow_after=SLOW_AFTER)
    x = first.x
    late = np.flatnonzero(first.residual > GMRES_RTOL)
    remaining = GMRES_MAX_PRODUCTS - first.calls
    if late.size == 0 or remaining < 2:
        return x, first.calls, float(first.residual.max())
    # LAPACK on small blocks, between numba's parallel products: one BLAS thread. OpenBLAS's threads
    # wait for each other on every call, and lose to any other load on the cores (numba's OpenMP
    # threads spinning after a product, other processes): the inverse of a 336-panel block took
    # 5 ms on one thread, 23 ms on two beside other jobs, 89 ms between the products.
    with threadpool_limits(limits=1, user_api="blas"):
        blocks = BlockJacobi.of_dense(op.matrix, centroids, block_size(op.shape[0]))
        r = rhs[:, late] - op.matmat(x[:, late])  # the correction dX = M^-1 Y of op dX = r
        bnorm = np.linalg.norm(rhs[:, late], axis=0)
        rtol = min(0.5, GMRES_RTOL * float(np.min(bnorm / np.linalg.norm(r, axis=0))))  # |r - op dX| <= rtol |b|
        second = block_gmres(lambda v, columns: op.matmat(blocks.apply(v)), r, rtol=rtol, restart=GMRES_RESTART,
                             maxiter=remaining - 1)
        x[:, late] += blocks.apply(second.x)
    second_residual = second.residual * np.linalg.norm(r, axis=0) / bnorm
    residual = first.residual.copy()
    residual[late] = second_residual
    return x, first.calls + 1 + second.calls, float(residual.max())


def solve_potentials(vertices, faces, point=(0.0, 0.0, 0.0), method: str = "auto", progress: bool = False,
                     rule: QuadratureRule = DEFAULT_RULE) -> PotentialSolution:
    """Solve the six radiation problems on a closed triangle mesh by the dense solver.

    Parameters
    ----------
    vertices : (n, 3) float, m, body axes.
    faces : (m, 3) int, counter-clockwise seen from the fluid (normals out of the body).
    point : (3,) reference point O of the rotation problems, m, body axes.
    method : "auto", "direct" or "gmres" (see :func:`solve_dense`).
    progress : tqdm bars for the assembly.
    rule : single-layer quadrature selection (see :class:`bem.operators.QuadratureRule`).

    Returns a :class:`bem.problem.PotentialSolution` with phi (N, 6) at the centroids.
    """
    _check_method(method)  # before the mesh is laid out
    return solve_dense(RadiationProblem.build(vertices, faces, point), method, progress, rule)
