"""Restarted GMRES on several right-hand sides at once, each column stopping on its own.

:func:`block_gmres` is the one Krylov solver of the package: the dense, the
symmetry-folded and the matrix-free operators all solve through it. It is
GMRES (Saad & Schultz 1986, SIAM J. Sci. Stat. Comput. 7(3), algorithm 4 with
Givens rotations) run independently on every column of B -- every column has
its own Krylov space, Hessenberg matrix and residual estimate -- except that
one call of ``matmat`` serves all the columns that are still iterating. That is
what makes it fast here: a product costs one pass over an N x N matrix (or one
far-field sum) whether it multiplies one column or six.

Per step and column: the new vector is orthogonalised by classical
Gram-Schmidt twice (CGS2, as accurate as modified Gram-Schmidt and one compiled
pass), the Hessenberg column rotated by the previous Givens rotations and a new
one; the column stops when its residual estimate ``|g_(m+1)|`` drops to
``inner_rtol |b|``. At the end of a cycle each column's solution is updated;
with ``verify`` its true residual ``|b - A x| / |b|`` is computed (one product)
and it restarts if that is still above ``rtol``; without, GMRES's estimate is
trusted (saves the product; use it where a product is expensive, e.g. FMM).

Depends on: numpy, scipy, numba, bem.errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numba import njit

from bem._numba_config import NJIT
from bem.errors import BemInputError

__all__ = ["KrylovResult", "block_gmres"]


@dataclass(frozen=True)
class KrylovResult:
    """What :func:`block_gmres` returns.

    Attributes
    ----------
    x : (n, k) the solutions, one column per right-hand side.
    residual : (k,) relative residual ``|b - A x| / |b|`` of each column: the true one where it
        was verified, GMRES's own estimate otherwise.
    products : (k,) ``matmat`` calls in which each column took part.
    calls : number of ``matmat`` calls in all (each serves every live column).
    """

    x: np.ndarray
    residual: np.ndarray
    products: np.ndarray
    calls: int

    def converged(self, rtol: float) -> bool:
        """True if every column reached ``rtol``."""
        return bool(np.all(self.residual <= rtol))


@njit(**NJIT)
def _dot(a, b):
    """``a . b`` by four interleaved partial sums (a fixed order: the sums pipeline without reassociation)."""
    n = a.shape[0]
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    k = 0
    while k + 4 <= n:
        s0 += a[k] * b[k]
        s1 += a[k + 1] * b[k + 1]
        s2 += a[k + 2] * b[k + 2]
        s3 += a[k + 3] * b[k + 3]
        k += 4
    while k < n:
        s0 += a[k] * b[k]
        k += 1
    return (s0 + s1) + (s2 + s3)


@njit(**NJIT)
def _arnoldi_step(basis, m, live, w, hess, cs, sn, g, tol):
    """Step m of GMRES for every live column j: orthogonalise ``w[j]``, rotate, test, extend the basis.

    basis (restart + 1, J, L) the Krylov vectors (``basis[i, j]`` contiguous), w (J, L) the
    products of ``basis[m]``; for each live column the new vector is orthogonalised against
    ``basis[0 .. m, j]`` by classical Gram-Schmidt twice (CGS2), its Hessenberg column rotated
    by the previous Givens rotations ``(cs, sn)[:m, j]`` and a new one that zeroes its last
    entry, applied to the residual vector g (restart + 1, J) too. A column stops
    (``live[j] = False``) once ``|g[m + 1, j]| <= tol[j]`` (the GMRES residual estimate) or at
    a breakdown; else ``basis[m + 1, j]`` is the normalised vector.
    """
    nj = w.shape[0]
    length = w.shape[1]
    col = np.empty(2 * (m + 2))  # the Hessenberg column, then the projections of a sweep
    for j in range(nj):
        if not live[j]:
            continue
        wj = w[j]
        for i in range(m + 2):
            col[i] = 0.0
        for sweep in range(2):
            for i in range(m + 1):
                col[i + m + 2] = _dot(basis[i, j], wj)  # classical: every projection from the same w
            for i in range(m + 1):
                h = col[i + m + 2]
                col[i] += h
                v = basis[i, j]
                for k in range(length):
                    wj[k] -= h * v[k]
        wnorm = math.sqrt(_dot(wj, wj))
        col[m + 1] = wnorm
        for i in range(m):
            t = cs[i, j] * col[i] + sn[i, j] * col[i + 1]
            col[i + 1] = -sn[i, j] * col[i] + cs[i, j] * col[i + 1]
            col[i] = t
        rr = math.hypot(col[m], col[m + 1])
        cs[m, j] = col[m] / rr
        sn[m, j] = col[m + 1] / rr
        col[m] = rr
        col[m + 1] = 0.0
        for i in range(m + 2):
            hess[i, m, j] = col[i]
        g[m + 1, j] = -sn[m, j] * g[m, j]
        g[m, j] = cs[m, j] * g[m, j]
        if abs(g[m + 1, j]) <= tol[j] or wnorm == 0.0:
            live[j] = False
        else:
            nxt = basis[m + 1, j]
            for k in range(length):
                nxt[k] = wj[k] / wnorm


def _check(name: str, value, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(value) and low < value < high):
        raise BemInputError(f"{name} must be a number in ({low:g}, {high:g}), got {value!r}.")
    return float(value)


def block_gmres(matmat, B: np.ndarray, rtol: float = 1e-10, restart: int = 60, maxiter: int = 600,
                callback=None, *, inner_rtol: float | None = None, verify: bool = True,
                x0: np.ndarray | None = None, slow_after: tuple[int, float] | None = None) -> KrylovResult:
    """Solve ``A X = B`` column by column by restarted GMRES, one ``matmat`` call per step for all columns.

    Parameters
    ----------
    matmat : ``matmat(V, columns) -> A V``: V (n, j) float64 holds the live columns, ``columns``
        (j,) int64 their indices in B. Most operators ignore ``columns``; an operator that is a
        different matrix per column (the folded problems of a symmetric mesh, one per column)
        reads it. Must return an (n, j) array.
    B : (n, k) float64 right-hand sides (a zero column gives x = 0).
    rtol : relative residual ``|b - A x| / |b|`` at which a column has converged.
    restart : Krylov vectors per cycle (memory: (restart + 1) k n float64).
    maxiter : ``matmat`` calls a column may take part in before it gives up.
    callback : called as ``callback(calls, estimates)`` after every step, with the number of
        ``matmat`` calls so far and the (k,) current relative residual estimates (e.g. for a
        progress bar); its return value is ignored.
    inner_rtol : residual estimate at which a column stops inside a cycle (default ``rtol``);
        smaller leaves a margin between the estimate and the true residual, so that a verified
        column rarely needs one more cycle.
    verify : recompute the true residual of the columns that stopped (one product per cycle);
        False trusts GMRES's estimate where it meets ``rtol``.
    x0 : (n, k) initial guess (default 0); its residual costs one product.
    slow_after : ``(m, r)``: if a column's residual estimate is still above ``r`` after the m-th
        product of the first cycle, every column still iterating stops there, with its solution so
        far and its estimate as its residual (no product spent verifying it): the operator
        converges too slowly, and the caller goes on from there with a preconditioner
        (:func:`bem.dense.gmres_solve`). All stop because a product costs the same for one column
        as for six: the fast ones would otherwise keep a pass over the matrix per step going.

    Returns a :class:`KrylovResult`. Never raises for non-convergence: compare
    ``result.residual`` with ``rtol`` and decide (see ``KrylovResult.converged``).
    """
    b = np.asarray(B, dtype=np.float64)
    if b.ndim != 2:
        raise BemInputError(f"Expected B of shape (n, k), got {b.shape}.")
    rtol = _check("rtol", rtol, 0.0, 1.0)
    inner = rtol if inner_rtol is None else _check("inner_rtol", inner_rtol, 0.0, 1.0)
    if isinstance(restart, bool) or not isinstance(restart, (int, np.integer)) or restart < 1:
        raise BemInputError(f"restart must be a positive number of Krylov vectors, got {restart!r}.")
    if isinstance(maxiter, bool) or not isinstance(maxiter, (int, np.integer)) or maxiter < 1:
        raise BemInputError(f"maxiter must be a positive number of products, got {maxiter!r}.")
    n, nj = b.shape
    rhs = np.ascontiguousarray(b.T)  # (k, n): each column's vectors contiguous
    if x0 is None:
        x = np.zeros((nj, n))
    else:
        x0 = np.asarray(x0, dtype=np.float64)
        if x0.shape != b.shape:
            raise BemInputError(f"Expected x0 of shape {b.shape} (like B), got {x0.shape}.")
        x = np.array(x0.T, order="C")
    bnorm = np.linalg.norm(rhs, axis=1)
    bnorm[bnorm == 0.0] = 1.0
    tol = inner * bnorm
    products = np.zeros(nj, dtype=np.int64)
    residual = np.full(nj, np.inf)
    calls = 0
    r = rhs.copy()
    todo = np.ones(nj, dtype=bool)
    basis = np.empty((restart + 1, nj, n))
    hess = np.zeros((restart + 1, restart, nj))
    cs = np.zeros((restart, nj))
    sn = np.zeros((restart, nj))
    g = np.zeros((restart + 1, nj))

    def product(v, mask):
        nonlocal calls
        cols = np.flatnonzero(mask)
        out = np.asarray(matmat(np.ascontiguousarray(v[cols].T), cols), dtype=np.float64)
        if out.shape != (n, cols.size):
            raise BemInputError(f"matmat returned shape {out.shape}, expected ({n}, {cols.size}).")
        calls += 1
        products[cols] += 1
        full = np.zeros((nj, n))
        full[cols] = out.T
        return full

    first = x0 is None  # r = B is the residual of x = 0
    first_cycle = True
    slow = np.zeros(nj, dtype=bool)
    while todo.any():
        if not first:
            r[todo] = rhs[todo] - product(x, todo)[todo]
        first = False
        beta = np.linalg.norm(r, axis=1)
        residual[todo] = (beta / bnorm)[todo]
        todo &= (residual > rtol) & (products < maxiter)
        if not todo.any():
            break
        live = todo.copy()
        basis[0] = r / np.where(live, beta, 1.0)[:, None]
        g[:] = 0.0
        g[0] = np.where(live, beta, 0.0)
        steps = np.zeros(nj, dtype=np.int64)
        for m in range(restart):
            w = product(basis[m], live)
            steps[live] = m + 1
            _arnoldi_step(basis, m, live, w, hess, cs, sn, g, np.where(products >= maxiter, np.inf, tol))
            if callback is not None:
                callback(calls, np.where(todo, np.abs(g[steps, np.arange(nj)]) / bnorm, residual))
            if first_cycle and slow_after is not None and m + 1 == slow_after[0]:
                if np.any(live & (np.abs(g[m + 1]) > slow_after[1] * bnorm)):
                    slow = live.copy()  # all stop: one more product serves every live column anyway
                    live[:] = False
            if not live.any():
                break
        first_cycle = False
        for j in np.flatnonzero(todo):
            k = steps[j]
            y = scipy.linalg.solve_triangular(hess[:k, :k, j], g[:k, j], check_finite=False)
            x[j] += y @ basis[:k, j]
        if slow.any():
            residual[slow] = np.abs(g[steps[slow], np.flatnonzero(slow)]) / bnorm[slow]
            todo &= ~slow
        if not verify:
            estimate = np.abs(g[steps, np.arange(nj)]) / bnorm
            converged = todo & (estimate <= rtol)
            residual[converged] = estimate[converged]
            todo &= ~converged
    return KrylovResult(x=np.ascontiguousarray(x.T), residual=residual, products=products, calls=calls)
