"""Matrix-free and fast-multipole solution of the six radiation problems: O(N) memory.

The system is the exterior direct formulation of :mod:`bem.operators`,
``(1/2 I - D) phi = -S q``, solved by GMRES without ever storing an N x N
matrix. Each product is split by distance, with r the distance between the
target centroid c_i and the source centroid c_j and rho_j the source panel's
radius:

* near field, ``r < near * rho_j`` (and the own panel): the exact panel
  integrals of :mod:`bem.kernels` (solid angle of Van Oosterom & Strackee
  1983; single layer exact, as the dense assembly does for those pairs),
  stored as a sparse CSR matrix with O(N) entries (about 90 per row at
  ``near = 6``);
* far field, everything: each panel replaced by point sources and point
  dipoles at ``far = "gauss3"`` (the three Strang-Fix points, weights A/3;
  degree 2, relative error O((rho/r)^3)) or ``"centroid"`` (one point,
  O((rho/r)^2)). The sums

      (S_far q)_i = sum_p w_p q_p / (4 pi |c_i - y_p|),
      (D_far x)_i = sum_p w_p x_p n_p.(c_i - y_p) / (4 pi |c_i - y_p|^3)

  are evaluated either by a parallel numba direct sum (``backend="numba"``:
  O(N^2) time, O(N) memory) or by the fast multipole method of fmm3dpy
  (``backend="fmm"``, ``lfmm3d``, one call per right-hand side: measured
  faster than one call with nd = 6; O(N log N)). The FMM solve defaults to
  the centroid model (sources = targets), eps 1e-4 and GMRES rtol 1e-5:
  100k panels in about 66 s and 1.3 GB on 2 shared cores
  (benchmarks/bench_scale.py);
* the near-field correction: the CSR matrix holds ``exact - far model`` on
  the near pairs, so ``A x = -D_far x + C x`` with C sparse (its diagonal
  carries the 1/2).

The right-hand side ``-S q`` is computed the same way (S applied to the six
Neumann columns at once). GMRES (restarted, one Krylov space per column, all
unconverged columns sharing each product) and can be right-preconditioned
by a block-Jacobi preconditioner: the exact near-field matrix restricted to
spatial clusters of about ``block_size`` panels (recursive coordinate
bisection), each block LU-factorised. Measured, it does not pay: the
second-kind operator already has its spectrum in (0, 1] with the slow modes
global (low harmonics), so GMRES needs about 7 products for 1e-6 and 10 for
1e-8 with or without it; it is off by default.

Accuracy: the operator differs from the dense one of :func:`bem.solver.solve_potentials`
only in the far field (point-source model beyond ``near`` panel radii, and the
FMM tolerance), which on a 5k-panel (3, 1, 0.5) ellipsoid changes the
added-mass tensor by 5.6e-6 relative with ``gauss3`` and 1.2e-4 with
``centroid`` (see tests/test_bem_matrix_free.py and
benchmarks/bench_scale.py), far below the discretisation error of a mesh that
needs this solver.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import scipy.linalg
import scipy.sparse
from numba import njit, prange

from bem._numba_config import NJIT, NJIT_PARALLEL
from bem.errors import BemInputError, BemNumericalError, GmresNotConvergedError
from bem.hmatrix import HMatrix
from bem.kernels import FOUR_PI, single_layer, single_layer_exact, solid_angle
from bem.krylov import block_gmres
from bem.preconditioners import BlockJacobi
from bem.operators import DEFAULT_RULE, Operator, QuadratureRule
from bem.panels import Panels
from bem.problem import PotentialSolution, RadiationProblem, check_potentials
from bem.thresholds import FMM_MIN_PANELS

__all__ = [
    "MatrixFreeOperator",
    "BlockJacobi",
    "FarField",
    "fmm_available",
    "solve_matrix_free",
    "solve_potentials_matrix_free",
    "MATRIX_FREE_BACKENDS",
    "MATRIX_FREE_RTOL",
    "FMM_SOLVE_EPS",
    "FMM_SOLVE_RTOL",
    "FMM_EPS",
]

log = logging.getLogger(__name__)

#: Relative residual ``|b - A x| / |b|`` at which the matrix-free GMRES stops, per column.
MATRIX_FREE_RTOL = 1e-7
#: Requested relative precision of the FMM sums (fmm3dpy ``eps``) when given explicitly to FarField / build.
FMM_EPS = 1e-8
#: Defaults of :func:`solve_potentials_matrix_free` with the FMM backend: FMM precision, GMRES residual and
#: far model. fmm3dpy's time grows fast with the digits (100k surface points, six dipole densities, 2 cores:
#: 17.7 s at eps 1e-3, 33.6 s at 1e-5); 1e-4 perturbs the far field far below the discretisation error
#: of a mesh that needs this solver (benchmarks/bench_scale.py reports the error against Lamb).
FMM_SOLVE_EPS = 1e-4
FMM_SOLVE_RTOL = 1e-5
FMM_SOLVE_FAR = "centroid"
#: Krylov vectors kept before a restart.
RESTART = 40
#: Products a column may take before GMRES gives up.
MAX_PRODUCTS = 400

_BACKENDS = ("auto", "numba", "fmm", "hmatrix")
#: The far-field backend of each matrix-free method name of bem.solver.added_mass and bem.method.
MATRIX_FREE_BACKENDS = {"hmatrix": "hmatrix", "matrix-free": "numba", "fmm": "fmm"}
_FAR_RULES = ("gauss3", "centroid")


def fmm_available() -> bool:
    """True if fmm3dpy can be imported (the optional extra for the fast multipole backend)."""
    try:
        import fmm3dpy  # noqa: F401
    except ImportError:
        return False
    return True


# ----------------------------------------------------------------------------
# numba kernels
# ----------------------------------------------------------------------------
@njit(**NJIT_PARALLEL)
def _near_field(indptr, indices, panels, points, weights, n_points, near2, q, out_a, out_corr, out_rhs):
    """Exact near-field entries of ``1/2 I - D``, and their correction to the point-source far model.

    Row i (target c_i), entries p of the CSR pattern (source panel j = indices[p]):
    ``out_a[p]`` the exact ``1/2 delta_ij + Omega_j(c_i) / (4 pi)``;
    ``out_corr[p] = out_a[p] + D_far[i, j]`` (the far model of A is ``-D_far``);
    ``out_rhs[i, c] = -sum_p (S[i, j] - S_far[i, j]) q[j, c]``, the near-field
    correction of ``-S q`` (six columns). Far model of panel j: the points
    ``points[j*n_points + k]`` with weights ``weights[...]`` (m^2); a point at
    the target itself is skipped (it is left out of the far sum too).
    """
    n = indptr.shape[0] - 1
    normals = panels.normals
    for i in prange(n):
        x = panels.centroids[i, 0]
        y = panels.centroids[i, 1]
        z = panels.centroids[i, 2]
        r0 = 0.0
        r1 = 0.0
        r2 = 0.0
        r3 = 0.0
        r4 = 0.0
        r5 = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            if j == i:
                a = 0.5
                s = single_layer_exact(x, y, z, panels, j)
            else:
                a = solid_angle(x, y, z, panels, j) / FOUR_PI
                s = single_layer(x, y, z, panels, j, False, near2)
            d_far = 0.0
            s_far = 0.0
            for k in range(n_points):
                m = j * n_points + k
                dx = x - points[m, 0]
                dy = y - points[m, 1]
                dz = z - points[m, 2]
                rr = dx * dx + dy * dy + dz * dz
                if rr > 0.0:
                    inv = 1.0 / math.sqrt(rr)
                    s_far += weights[m] * inv
                    d_far += weights[m] * (normals[j, 0] * dx + normals[j, 1] * dy + normals[j, 2] * dz) * inv * inv * inv
            out_a[p] = a
            out_corr[p] = a + d_far / FOUR_PI
            ds = s - s_far / FOUR_PI
            r0 += ds * q[j, 0]
            r1 += ds * q[j, 1]
            r2 += ds * q[j, 2]
            r3 += ds * q[j, 3]
            r4 += ds * q[j, 4]
            r5 += ds * q[j, 5]
        out_rhs[i, 0] = -r0
        out_rhs[i, 1] = -r1
        out_rhs[i, 2] = -r2
        out_rhs[i, 3] = -r3
        out_rhs[i, 4] = -r4
        out_rhs[i, 5] = -r5


@njit(**NJIT_PARALLEL)
def _far_double_layer(targets, points, point_normals, density, out):
    """``out[i, c] = sum_p density[p, c] n_p.(t_i - y_p) / (4 pi |t_i - y_p|^3)``, six columns.

    targets (M, 3), points (P, 3) and their unit normals (P, 3) in m, density
    (P, 6) in m^2 times the unknown; a point at the target is skipped.
    """
    m = targets.shape[0]
    n = points.shape[0]
    for i in prange(m):
        x = targets[i, 0]
        y = targets[i, 1]
        z = targets[i, 2]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        a4 = 0.0
        a5 = 0.0
        for p in range(n):
            dx = x - points[p, 0]
            dy = y - points[p, 1]
            dz = z - points[p, 2]
            rr = dx * dx + dy * dy + dz * dz
            if rr > 0.0:
                inv = 1.0 / math.sqrt(rr)
                k = (point_normals[p, 0] * dx + point_normals[p, 1] * dy + point_normals[p, 2] * dz) * inv * inv * inv
                a0 += k * density[p, 0]
                a1 += k * density[p, 1]
                a2 += k * density[p, 2]
                a3 += k * density[p, 3]
                a4 += k * density[p, 4]
                a5 += k * density[p, 5]
        out[i, 0] = a0 / FOUR_PI
        out[i, 1] = a1 / FOUR_PI
        out[i, 2] = a2 / FOUR_PI
        out[i, 3] = a3 / FOUR_PI
        out[i, 4] = a4 / FOUR_PI
        out[i, 5] = a5 / FOUR_PI


@njit(**NJIT_PARALLEL)
def _far_single_layer(targets, points, density, out):
    """``out[i, c] = sum_p density[p, c] / (4 pi |t_i - y_p|)``, six columns (a point at the target skipped)."""
    m = targets.shape[0]
    n = points.shape[0]
    for i in prange(m):
        x = targets[i, 0]
        y = targets[i, 1]
        z = targets[i, 2]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        a4 = 0.0
        a5 = 0.0
        for p in range(n):
            dx = x - points[p, 0]
            dy = y - points[p, 1]
            dz = z - points[p, 2]
            rr = dx * dx + dy * dy + dz * dz
            if rr > 0.0:
                inv = 1.0 / math.sqrt(rr)
                a0 += inv * density[p, 0]
                a1 += inv * density[p, 1]
                a2 += inv * density[p, 2]
                a3 += inv * density[p, 3]
                a4 += inv * density[p, 4]
                a5 += inv * density[p, 5]
        out[i, 0] = a0 / FOUR_PI
        out[i, 1] = a1 / FOUR_PI
        out[i, 2] = a2 / FOUR_PI
        out[i, 3] = a3 / FOUR_PI
        out[i, 4] = a4 / FOUR_PI
        out[i, 5] = a5 / FOUR_PI


# ----------------------------------------------------------------------------
# far field
# ----------------------------------------------------------------------------
class FarField:
    """Point-source / point-dipole model of every panel, summed directly (numba) or by FMM (fmm3dpy).

    ``single(q)`` returns ``S_far q`` and ``double(x)`` returns ``D_far x`` at
    the panel centroids for (N, k) panel values, k <= 6 (units of the input times m,
    and of the input, respectively).
    """

    def __init__(self, geometry: Panels, far: str = "gauss3", backend: str = "numba",
                 fmm_eps: float = FMM_EPS, fmm_split: bool = True):
        if far not in _FAR_RULES:
            raise BemInputError(f"Unknown far-field rule {far!r}; expected one of {', '.join(map(repr, _FAR_RULES))}.")
        if backend not in ("numba", "fmm", "hmatrix"):
            raise BemInputError(f"Unknown far-field backend {backend!r}; expected 'numba', 'fmm' or 'hmatrix'.")
        if backend == "fmm" and not fmm_available():
            raise BemInputError("backend='fmm' needs fmm3dpy (pip install fmm3dpy, or the 'fast' extra); "
                              "use backend='numba' for the direct sum.")
        if not (math.isfinite(fmm_eps) and 1e-15 <= fmm_eps < 1e-2):
            raise BemInputError(f"fmm_eps must be a relative precision in [1e-15, 1e-2), got {fmm_eps!r}.")
        g = geometry
        n = g.n_panels
        self.n_panels = n
        self.far = far
        self.backend = backend
        self.fmm_eps = float(fmm_eps)
        self.fmm_split = bool(fmm_split)
        self.n_points = 3 if far == "gauss3" else 1
        if far == "gauss3":
            self.points = np.ascontiguousarray(g.qpoints.reshape(n * 3, 3))
            self.weights = np.repeat(g.areas / 3.0, 3)
        else:
            self.points = np.ascontiguousarray(g.centroids)
            self.weights = np.ascontiguousarray(g.areas)
        self.owner = np.repeat(np.arange(n), self.n_points)
        self.point_normals = np.ascontiguousarray(g.normals[self.owner])
        self.panel_normals = g.normals
        self.targets = np.ascontiguousarray(g.centroids)
        self.evaluations = 0
        self.time_s = 0.0
        self.hmatrix = None
        if backend == "hmatrix":  # the double layer is applied at every product: compressed once, kept
            self.hmatrix = HMatrix(self.targets, self.points, self.weights, self.panel_normals, "double")

    def _density(self, values: np.ndarray) -> np.ndarray:
        return self.weights[:, None] * values[self.owner]

    def _pad6(self, values: np.ndarray) -> np.ndarray:
        out = np.zeros((values.shape[0], 6))
        out[:, : values.shape[1]] = values
        return out

    def _fmm_call(self, density: np.ndarray, dipole: bool) -> np.ndarray:
        """One ``lfmm3d`` call for (P, k) densities (nd = k); returns the potentials (N, k)."""
        import fmm3dpy

        k = density.shape[1]
        src = self._fmm_sources
        same = self.n_points == 1  # sources are the targets: evaluate at the sources (self term dropped)
        kwargs = {"eps": self.fmm_eps, "sources": src, "nd": k}
        if dipole:
            vec = density.T[:, None, :] * self._fmm_normals[None, :, :]  # (k, 3, P)
            kwargs["dipvec"] = np.asfortranarray(vec[0] if k == 1 else vec)
        else:
            kwargs["charges"] = np.asfortranarray(density[:, 0] if k == 1 else density.T)
        if same:
            out = fmm3dpy.lfmm3d(pg=1, **kwargs)
            pot = out.pot
        else:
            out = fmm3dpy.lfmm3d(targets=self._fmm_targets, pgt=1, **kwargs)
            pot = out.pottarg
        if getattr(out, "ier", 0):
            raise BemNumericalError(f"fmm3dpy.lfmm3d failed with error code {out.ier} (out of memory?); "
                                    "use backend='numba' or fewer panels.")
        return np.asarray(pot, dtype=np.float64).reshape(k, -1).T

    def _fmm(self, density: np.ndarray, dipole: bool) -> np.ndarray:
        """The FMM sums of every column: one nd=1 call per column (``fmm_split``) or one call with nd = k.

        Measured with fmm3dpy 2.1.0 on 100k surface points (2 cores, eps 1e-3):
        six nd=1 dipole calls take 10.9 s, one nd=6 call 17.7 s; so columns are
        split by default.
        """
        if not hasattr(self, "_fmm_sources"):
            self._fmm_sources = np.asfortranarray(self.points.T)
            self._fmm_normals = np.asfortranarray(self.point_normals.T)
            self._fmm_targets = np.asfortranarray(self.targets.T)
        if self.fmm_split and density.shape[1] > 1:
            return np.column_stack([self._fmm_call(density[:, c:c + 1], dipole)[:, 0]
                                    for c in range(density.shape[1])])
        return self._fmm_call(density, dipole)

    def _evaluate(self, values: np.ndarray, dipole: bool) -> np.ndarray:
        t0 = time.perf_counter()
        v = np.asarray(values, dtype=np.float64)
        if v.ndim != 2 or v.shape[0] != self.n_panels or not 1 <= v.shape[1] <= 6:
            raise BemInputError(f"Expected panel values of shape ({self.n_panels}, k), 1 <= k <= 6, got {v.shape}.")
        k = v.shape[1]
        if self.backend == "hmatrix":  # the panels' weights are inside its entries
            # the single layer is applied once (the right-hand side): compressed for that product, not kept
            out = self.hmatrix.matmat(v) if dipole else HMatrix(
                self.targets, self.points, self.weights, self.panel_normals, "single", apply_to=v).product
        elif self.backend == "fmm":
            out = self._fmm(self._density(v), dipole)
        else:
            d6 = self._pad6(self._density(v))
            out6 = np.empty((self.n_panels, 6))
            if dipole:
                _far_double_layer(self.targets, self.points, self.point_normals, d6, out6)
            else:
                _far_single_layer(self.targets, self.points, d6, out6)
            out = out6[:, :k]
        self.evaluations += 1
        self.time_s += time.perf_counter() - t0
        return out

    def single(self, q: np.ndarray) -> np.ndarray:
        return self._evaluate(q, dipole=False)

    def double(self, x: np.ndarray) -> np.ndarray:
        return self._evaluate(x, dipole=True)


# ----------------------------------------------------------------------------
# the operator and its preconditioner
# ----------------------------------------------------------------------------
def _near_pattern(geometry: Panels, near: float) -> tuple[np.ndarray, np.ndarray]:
    """CSR pattern (indptr, indices) of the pairs with ``|c_i - c_j| < near * rho_j``, self included, sorted.

    The radius is each source panel's own: the sources are binned by radius (a factor 2 per
    bin) and each bin's pairs are found on a grid of the targets whose cells are that bin's
    largest radius wide (27 cells a source), so a mesh whose panels differ in size by orders
    of magnitude keeps O(N) candidate pairs, not the O(N^2) of one radius from the largest
    panel for all.
    """
    g = geometry
    n = g.n_panels
    c = np.ascontiguousarray(g.centroids)
    rho = np.sqrt(g.radius2)
    reach2 = np.ascontiguousarray(near * near * g.radius2)
    level = np.floor(np.log2(rho / rho.max())).astype(np.int64)
    counts = np.zeros(n, np.int64)
    bins = []
    for lv in np.unique(level):
        src = np.ascontiguousarray(np.flatnonzero(level == lv))
        cell = max(float(near * rho[src].max()), 1e-300)
        key = _cell_keys(np.floor((c - c.min(axis=0)) / cell).astype(np.int64))
        order = np.argsort(key, kind="stable")
        keys, first = np.unique(key[order], return_index=True)
        last = np.append(first[1:], n)
        bins.append((src, cell, order.astype(np.int64), keys, first.astype(np.int64), last.astype(np.int64)))
        _near_sweep(c, reach2, src, c.min(axis=0), cell, order, keys, first, last, counts, counts, False)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    indices = np.empty(int(indptr[-1]), np.int64)
    fill = indptr[:-1].copy()
    for src, cell, order, keys, first, last in bins:
        _near_sweep(c, reach2, src, c.min(axis=0), cell, order, keys, first, last, fill, indices, True)
    _sort_rows(indptr, indices)
    return indptr, indices


#: Cells of a grid coordinate are packed into one int64 key (21 bits an axis: 2 million cells).
_CELL_BITS = 21


def _cell_keys(ijk: np.ndarray) -> np.ndarray:
    if ijk.max(initial=0) >= 1 << _CELL_BITS:
        raise BemInputError("The mesh spans more than 2 million of its smallest panels' near-field radii along an "
                            "axis; split it into parts or coarsen its smallest panels.")
    return (ijk[:, 0] << (2 * _CELL_BITS)) | (ijk[:, 1] << _CELL_BITS) | ijk[:, 2]


@njit(**NJIT)
def _near_sweep(c, reach2, src, origin, cell, order, keys, first, last, slots, indices, write):
    """For every source j of ``src`` and target i of the 27 grid cells about it within its reach
    (``|c_i - c_j|^2 < reach2[j]``, or i = j): ``slots[i] += 1`` (counting), or with ``write``
    ``indices[slots[i]] = j`` first (filling the rows, ``slots`` the next free place of each)."""
    for j in src:
        cx = int(math.floor((c[j, 0] - origin[0]) / cell))
        cy = int(math.floor((c[j, 1] - origin[1]) / cell))
        cz = int(math.floor((c[j, 2] - origin[2]) / cell))
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    x, y, z = cx + dx, cy + dy, cz + dz
                    if x < 0 or y < 0 or z < 0:
                        continue
                    key = (x << (2 * _CELL_BITS)) | (y << _CELL_BITS) | z
                    k = np.searchsorted(keys, key)
                    if k >= keys.size or keys[k] != key:
                        continue
                    for q in range(first[k], last[k]):
                        i = order[q]
                        ex = c[i, 0] - c[j, 0]
                        ey = c[i, 1] - c[j, 1]
                        ez = c[i, 2] - c[j, 2]
                        if i == j or ex * ex + ey * ey + ez * ez < reach2[j]:
                            if write:
                                indices[slots[i]] = j
                            slots[i] += 1


@njit(**NJIT_PARALLEL)
def _sort_rows(indptr, indices):
    for i in prange(indptr.size - 1):
        indices[indptr[i]:indptr[i + 1]] = np.sort(indices[indptr[i]:indptr[i + 1]])


class MatrixFreeOperator(Operator):
    """``x -> (1/2 I - D) x`` without the dense matrix: sparse near-field correction + far-field sums.

    Build with :meth:`build`. ``matmat(X)`` takes (N, k) panel values (k <= 6 per far-field
    call). ``rhs`` is ``-S q`` for the Neumann data ``q`` it was built with (N, 6).
    ``near_matrix`` (CSR) is the exact near-field part of ``1/2 I - D``. No factorisation:
    solve it by :func:`bem.krylov.block_gmres`.
    """

    def __init__(self, geometry: Panels, far_field: FarField, correction: scipy.sparse.csr_matrix,
                 near_matrix: scipy.sparse.csr_matrix, rhs: np.ndarray, near: float):
        self.geometry = geometry
        self.far_field = far_field
        self.correction = correction
        self.near_matrix = near_matrix
        self.rhs = rhs
        self.near = near
        self.products = 0
        self.shape = (geometry.n_panels, geometry.n_panels)

    @classmethod
    def build(cls, geometry: Panels, neumann: np.ndarray, backend: str = "numba", far: str = "gauss3",
              rule: QuadratureRule = DEFAULT_RULE, near: float | None = None, fmm_eps: float = FMM_EPS
              ) -> "MatrixFreeOperator":
        """Assemble the near field (exact, CSR) and the right-hand side ``-S q`` (far sum + near correction).

        ``near`` (in panel radii, default ``rule.near``) is where the exact near
        field stops; it must be at least ``rule.near`` so that the single layer
        is exact wherever the dense assembly makes it exact.
        """
        g = geometry
        n = g.n_panels
        q = np.ascontiguousarray(neumann, dtype=np.float64)
        if q.shape != (n, 6):
            raise BemInputError(f"Expected `neumann` of shape ({n}, 6), got {q.shape}.")
        near = float(rule.near if near is None else near)
        if not (math.isfinite(near) and near >= rule.near):
            raise BemInputError(f"near must be a finite distance ratio >= rule.near = {rule.near:g} (panel radii), "
                                f"got {near!r}.")
        far_field = FarField(g, far=far, backend=backend, fmm_eps=fmm_eps)
        indptr, indices = _near_pattern(g, near)
        nnz = indices.size
        a = np.empty(nnz)
        corr = np.empty(nnz)
        rhs_near = np.empty((n, 6))
        _near_field(indptr, indices, g, far_field.points, far_field.weights, far_field.n_points, rule.near2, q, a,
                    corr, rhs_near)
        for name, arr in (("near-field matrix", a), ("near-field correction", corr), ("near right-hand side", rhs_near)):
            if not np.all(np.isfinite(arr)):
                raise BemNumericalError(
                    f"The {name} holds NaN/inf. This could be due to overlapping or degenerate panels, or a "
                    "collocation point lying on another panel: check the mesh for duplicate faces and "
                    "self-intersections (trimesh: mesh.is_watertight, mesh.is_winding_consistent)."
                )
        # one int32 pattern shared by both matrices (scipy would otherwise make an int32 copy for each)
        indices32, indptr32 = indices.astype(np.int32), indptr.astype(np.int32 if nnz < 2**31 else np.int64)
        del indices
        near_matrix = scipy.sparse.csr_matrix((a, indices32, indptr32), shape=(n, n), copy=False)
        correction = scipy.sparse.csr_matrix((corr, indices32, indptr32), shape=(n, n), copy=False)
        rhs = rhs_near - far_field.single(q)
        return cls(g, far_field, correction, near_matrix, rhs, near)

    def matmat(self, X: np.ndarray) -> np.ndarray:
        self.products += 1
        X = np.asarray(X, dtype=np.float64)
        if X.shape[1] <= 6:
            return self.correction @ X - self.far_field.double(X)
        return np.hstack([self.matmat(X[:, c:c + 6]) for c in range(0, X.shape[1], 6)])

    def memory_bytes(self) -> int:
        """Bytes held by the sparse matrices (the O(N) part that grows fastest)."""
        return int(self.correction.data.nbytes * 2 + self.correction.indices.nbytes + self.correction.indptr.nbytes)


# ----------------------------------------------------------------------------
# the solve
# ----------------------------------------------------------------------------
def _resolve_backend(backend: str, n: int) -> str:
    if backend not in _BACKENDS:
        raise BemInputError(f"Unknown backend {backend!r}; expected one of {', '.join(map(repr, _BACKENDS))}.")
    if backend == "auto":
        return "fmm" if (n >= FMM_MIN_PANELS and fmm_available()) else "numba"
    return backend


def solve_matrix_free(problem: RadiationProblem, backend: str = "auto", progress: bool = False,
                      rule: QuadratureRule = DEFAULT_RULE, rtol: float | None = None, far: str | None = None,
                      near: float | None = None, fmm_eps: float | None = None, block_size: int = 256,
                      precondition: bool = False) -> PotentialSolution:
    """The six radiation problems of ``problem`` by GMRES with a matrix-free or FMM product, in O(N) memory.

    backend : "numba" (parallel direct far-field sum, O(N^2) time), "fmm"
        (fmm3dpy, O(N log N)), or "auto" (fmm if fmm3dpy is installed and
        N >= ``bem.thresholds.FMM_MIN_PANELS``, else numba).
    progress : a tqdm bar over the GMRES products.
    rule : the single-layer rule of the near field.
    rtol : GMRES relative residual per column (default ``MATRIX_FREE_RTOL`` = 1e-7 with
        numba, ``FMM_SOLVE_RTOL`` = 1e-5 with fmm).
    far : far-field point model, "gauss3" (3 points per panel) or "centroid" (default
        gauss3 with numba; centroid with fmm: the sources are then the targets, N points
        instead of 3N + N, several times faster, 1.2e-4 relative on the tensor at 5k).
    near : exact near-field radius in panel radii (default ``rule.near``).
    fmm_eps : FMM precision (default ``FMM_SOLVE_EPS`` = 1e-4).
    block_size : panels per block of the block-Jacobi preconditioner.
    precondition : use the block-Jacobi preconditioner (off by default: on the second-kind
        system it does not lower the iteration count, measured 10 -> 12 products on a
        5k-panel ellipsoid; the slow modes are global, not local).

    Returns a :class:`bem.problem.PotentialSolution` with ``method`` "matrix-free"
    or "fmm", ``iterations`` the operator products and ``residual`` the largest
    relative residual (of the matrix-free operator) over the six columns.
    Raises :class:`bem.errors.GmresNotConvergedError` if GMRES stalls.
    """
    geometry = problem.panels
    n = geometry.n_panels
    backend = _resolve_backend(backend, n)
    fmm = backend == "fmm"
    rtol = (FMM_SOLVE_RTOL if fmm else MATRIX_FREE_RTOL) if rtol is None else rtol
    far = (FMM_SOLVE_FAR if fmm else "gauss3") if far is None else far
    fmm_eps = (FMM_SOLVE_EPS if fmm else FMM_EPS) if fmm_eps is None else fmm_eps
    if not (math.isfinite(rtol) and 0.0 < rtol < 1.0):
        raise BemInputError(f"rtol must be a relative residual in (0, 1), got {rtol!r}.")
    t0 = time.perf_counter()
    op = MatrixFreeOperator.build(geometry, problem.neumann, backend=backend, far=far, rule=rule, near=near,
                                  fmm_eps=fmm_eps)
    pre = BlockJacobi.of_sparse(op.near_matrix, geometry.centroids, block_size).apply if precondition else (lambda v: v)
    t1 = time.perf_counter()
    log.info("matrix-free operator: %d panels, %d near pairs (%.1f per row), far field %s/%s, %.1f s",
             n, op.near_matrix.nnz, op.near_matrix.nnz / n, backend, far, t1 - t0)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(desc="GMRES", unit="product", total=None)

    def report(calls, estimates):
        bar.update(calls - bar.n)
        bar.set_postfix(residual=f"{float(np.max(estimates)):.1e}")

    try:
        krylov = block_gmres(lambda v, columns: op.matmat(pre(v)), op.rhs, rtol=rtol, restart=RESTART,
                             maxiter=MAX_PRODUCTS, callback=report if bar is not None else None,
                             inner_rtol=0.5 * rtol, verify=not fmm)
    finally:
        if bar is not None:
            bar.close()
    phi = pre(krylov.x)
    products, residual = krylov.calls, float(krylov.residual.max())
    t2 = time.perf_counter()
    if not residual <= 10.0 * rtol:
        raise GmresNotConvergedError(
            f"Matrix-free GMRES reached only a relative residual {residual:.2e} (target {rtol:g}) after "
            f"{products} products on {n} panels. The second-kind system converges fast on a closed, consistently "
            "oriented surface: check the mesh is watertight with outward normals, or use method='direct'."
        )
    check_potentials(phi, "matrix-free BEM system")
    method = {"fmm": "fmm", "hmatrix": "hmatrix", "numba": "matrix-free"}[backend]
    return PotentialSolution.of(problem, phi, method=method, iterations=int(products),
                                residual=residual, time_assembly_s=t1 - t0, time_solve_s=t2 - t1)


def solve_potentials_matrix_free(vertices, faces, point=(0.0, 0.0, 0.0), backend: str = "auto",
                                 progress: bool = False, rule: QuadratureRule = DEFAULT_RULE,
                                 rtol: float | None = None, far: str | None = None, near: float | None = None,
                                 fmm_eps: float | None = None, block_size: int = 256,
                                 precondition: bool = False) -> PotentialSolution:
    """:func:`solve_matrix_free` of the mesh (vertices (n, 3) m, faces (m, 3) outward) about ``point`` (m)."""
    if backend not in _BACKENDS:  # before the mesh is laid out
        _resolve_backend(backend, 0)
    return solve_matrix_free(RadiationProblem.build(vertices, faces, point), backend=backend, progress=progress,
                             rule=rule, rtol=rtol, far=far, near=near, fmm_eps=fmm_eps, block_size=block_size,
                             precondition=precondition)
