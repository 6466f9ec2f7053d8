"""The six radiation problems solved on the dense N x N matrix: LU, or GMRES on its one-pass product.

Discretisation (:mod:`bem.operators`): constant potential on flat triangles,
collocation at the centroids, the exterior direct formulation
``(1/2 I - D) phi = -S q``. The matrix ``1/2 I - D`` has the exact diagonal 1/2
(the own panel's principal value is 0), so a diagonal (Jacobi) preconditioner
would be a no-op; unpreconditioned GMRES converges in 7-10 iterations on
spheres and ellipsoids up to aspect 10, 16 on a cube and 30 on a (1, 1, 0.02)
disk. Each iteration is one pass over the matrix for all six right-hand sides
(:func:`bem.operators.matmat6` through :func:`bem.krylov.block_gmres`).

Depends on: bem.operators, bem.krylov, bem.problem, bem.thresholds.
"""

from __future__ import annotations

import logging
import time

from bem.errors import BemInputError, GmresNotConvergedError
from bem.krylov import block_gmres
from bem.operators import DEFAULT_RULE, DenseOperator, QuadratureRule, check_closed_surface
from bem.problem import PotentialSolution, RadiationProblem, check_potentials
from bem.thresholds import DIRECT_MAX_PANELS

__all__ = ["solve_dense", "solve_operator", "solve_potentials", "DENSE_METHODS", "GMRES_RTOL", "GMRES_RESTART", "GMRES_MAX_PRODUCTS"]

log = logging.getLogger(__name__)

#: Relative residual ``|b - A x| / |b|`` at which GMRES stops, per column.
GMRES_RTOL = 1e-10
#: Krylov dimension before a restart; each basis vector is (N, 6) float64.
GMRES_RESTART = 60
#: Products before GMRES gives up (ten full cycles).
GMRES_MAX_PRODUCTS = 600
#: The methods of :func:`solve_dense`.
DENSE_METHODS = ("auto", "direct", "gmres")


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
    op = DenseOperator.assemble(problem.panels, problem.neumann, rule=rule, progress=progress)
    check_closed_surface(op.row_sums)
    t1 = time.perf_counter()
    phi, chosen, iterations, residual = solve_operator(op, op.rhs, method)
    t2 = time.perf_counter()
    check_potentials(phi, "BEM system")
    return PotentialSolution.of(problem, phi, method=chosen, iterations=int(iterations), residual=residual,
                                time_assembly_s=t1 - t0, time_solve_s=t2 - t1)


def solve_operator(op: DenseOperator, rhs, method: str = "auto"):
    """Solve ``op X = rhs`` (rhs (N, k)): dense LU, or GMRES on the one-pass product (:func:`solve_dense`'s rules).

    method "auto": LU up to ``DIRECT_MAX_PANELS`` rows, GMRES to ``GMRES_RTOL`` above (LU on the same
    matrix if GMRES misses it, logged); "direct"; "gmres" (raises :class:`GmresNotConvergedError` if
    it stalls). The LU is in place: ``op``'s matrix is overwritten. Returns (X, the method used:
    "direct", "gmres" or "direct after gmres", GMRES products, largest relative residual or NaN after LU).
    """
    _check_method(method)
    n = op.shape[0]
    chosen = method if method != "auto" else ("direct" if n <= DIRECT_MAX_PANELS else "gmres")
    iterations = 0
    residual = float("nan")
    if chosen == "gmres":
        krylov = block_gmres(lambda v, columns: op.matmat(v), rhs, rtol=GMRES_RTOL, restart=GMRES_RESTART,
                             maxiter=GMRES_MAX_PRODUCTS)
        phi, iterations, residual = krylov.x, krylov.calls, float(krylov.residual.max())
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
