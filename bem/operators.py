"""Boundary operators on a closed triangle mesh: geometry, assembly, checks.

The matrix layer between the panel integrals of :mod:`bem.kernels` and the
six radiation problems of :mod:`bem.solver`. Collocation points are the panel
centroids; the unknown potential is constant on each panel.

Operators (i the collocation panel, j the source panel, G = 1/(4 pi |x - y|)):

* single layer ``S[i, j] = integral_j G(c_i, y) dS_y`` (m);
* double layer ``D[i, j] = integral_j dG/dn_y (c_i, y) dS_y = -Omega_j(c_i) / (4 pi)``
  (dimensionless), with n_y the outward (into the fluid) normal; its principal
  value on the own panel is 0, so on a closed surface every row of D sums to
  exactly -1/2 (the solid angles of the other panels seen from a point on a
  flat face add up to 2 pi).

The exterior direct (Green's identity) formulation. For x in the fluid,
``phi(x) = integral_S [phi dG/dn_y - G dphi/dn] dS_y`` (the fluid domain's
normal is -n; the sphere at infinity adds nothing since phi = O(1/r)). Letting
x tend to the surface from the fluid side, the double layer jumps by
``+phi(x)/2`` (Kellogg 1929, ch. VI; the same jump that makes the rows of D
sum to -1/2 instead of the exterior value 0), so on the surface

    (1/2 I - D) phi = -S dphi/dn,                                  (*)

a second-kind equation whose operator has its spectrum in (0, 1] on a smooth
closed surface (on a sphere, (n + 1)/(2 n + 1) on the harmonics of degree n),
so it is well conditioned and GMRES converges in a few iterations.

Assembly fuses the two operators: each parallel row computes its row of the
matrix ``1/2 I - D`` and, on the fly, the row of ``-S @ Q`` for the Neumann
columns Q, so S is never stored and the memory is one N x N matrix: float64, or
float32 where GMRES solves it (``dtype``; :data:`bem.dense.GMRES_MATRIX_DTYPE` says why).

The operator interface
----------------------
Every operator of the package is an :class:`Operator`: ``shape``,
``matmat(X)`` (X (n, k) -> A X) and ``matvec(x)``; where a factorisation
exists, ``factor()`` then ``solve(B)``. :class:`DenseOperator` (this module,
the N x N matrix of (*)), :class:`bem.symmetric.FoldedOperator` (the folded
matrices of a symmetric mesh: symmetry as a matrix type, block diagonal after
the group transform) and :class:`bem.matrix_free.MatrixFreeOperator` (sparse
near field + far-field sums, O(N) memory). The solvers (dense LU,
:func:`bem.krylov.block_gmres`) see only this interface.

Another source panel set (image operators for walls and a seabed)
-----------------------------------------------------------------
The row kernel takes targets and sources separately, so the same kernels give
the operator from any panel set to this mesh's collocation points: for the
mirror image of the mesh in a plane, build the image panels with
``Panels.from_mesh(mirrored_vertices, faces[:, ::-1])`` (reversed faces keep
the image normals out of the image body) and call
``assemble_direct(panels, image_neumann, sources=image_panels)``: it returns
``(Omega_image_j(c_i) / (4 pi))`` (M x N_image, no 1/2 on any diagonal: no
target lies on an image panel) and ``-S_image @ image_neumann``. An image of
the same sign (rigid wall) then adds the first to the matrix with the
permutation that maps a panel to its image, and the second to the right-hand
side; see DESIGN.md for the signs. :func:`double_layer_operator` and
:func:`single_layer_operator` give the separate D and S for any targets.
"""

from __future__ import annotations

import abc
import math
import mmap
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numba import njit, prange

from bem._numba_config import NJIT, NJIT_PARALLEL, NJIT_PARALLEL_SUM
from bem.errors import BemInputError, BemNumericalError, InsufficientMemoryError, OpenSurfaceError
from bem.kernels import FOUR_PI, far_field_row, panel_integrals, single_layer_matrix, solid_angle_matrix
from bem.panels import PanelGeometry, Panels

__all__ = [
    "Operator",
    "DenseOperator",
    "Panels",
    "PanelGeometry",
    "QuadratureRule",
    "DEFAULT_RULE",
    "assemble_direct",
    "check_closed_surface",
    "CLOSED_SURFACE_TOL",
    "matmat6",
    "double_layer_operator",
    "single_layer_operator",
    "BemNumericalError",
    "allocate_matrix",
    "check_finite",
    "direct_row",
]


@dataclass(frozen=True)
class QuadratureRule:
    """Which single-layer rule applies to which source panel, by distance.

    With r the distance from the target to the source panel's centroid and
    rho the panel radius (largest centroid-to-vertex distance): the exact
    formula of Wilton et al. (1984) for ``r < near * rho`` (and always on the
    own panel), else the panel's second-order multipole expansion (relative
    error O((rho / r)^3)). ``near`` is dimensionless; ``near = inf`` means
    exact everywhere. The double layer is always exact (solid angle).
    """

    near: float = 6.0

    def __post_init__(self):
        if not (self.near >= 0.0):
            raise BemInputError(f"QuadratureRule.near must be a distance ratio >= 0, got {self.near!r}.")

    @property
    def near2(self) -> float:
        return float(self.near) ** 2


DEFAULT_RULE = QuadratureRule()


def check_finite(name: str, a: np.ndarray) -> None:
    """Raise :class:`BemNumericalError` naming the likely cause if ``a`` holds NaN or inf."""
    # The sum is NaN/inf iff an entry is (the entries are bounded, no overflow):
    # no N x N boolean temporary for the common, clean case.
    if np.isfinite(a.sum()):
        return
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))
        raise BemNumericalError(
            f"The {name} holds NaN/inf (first at index {bad[0].tolist()}). This could be due to "
            "overlapping or degenerate panels, or a collocation point lying on another panel: "
            "check the mesh for duplicate faces and self-intersections (trimesh: "
            "mesh.is_watertight, mesh.is_winding_consistent)."
        )


@njit(**NJIT)
def potential_row(x, y, z, self_index, sources, near2, dlp, single, exact):
    """The double and single layers of every source panel at the target (x, y, z), one row.

    ``dlp[j] = Omega_j(x) / (4 pi) = -D[x, j]`` (Van Oosterom & Strackee 1983,
    exact), 0 on the own panel ``self_index`` (-1: the target lies on no source
    panel). ``single[j] = S[x, j]`` exact (Newman 1986, from the same solid
    angle) on the own panel and within ``sqrt(near2)`` panel radii, else by the
    second-order multipole expansion. A vectorised far-field pass
    (:func:`bem.kernels.far_field_row`), then the exact integrals where it flags
    them. ``sources`` a :class:`bem.panels.Panels` bundle; dlp, single (N,)
    float64 and exact (N,) bool the caller's scratch (written, not read).
    """
    n = sources.tri.shape[0]
    far_field_row(x, y, z, sources, near2, dlp, single, exact)
    if self_index >= 0:
        exact[self_index] = True
    for j in range(n):
        if exact[j]:
            omega, s = panel_integrals(x, y, z, sources, j, j == self_index)
            dlp[j] = omega
            single[j] = s
    for j in range(n):
        dlp[j] *= 1.0 / FOUR_PI


@njit(**NJIT)
def direct_row(i, targets, self_index, sources, neumann_t, near2, row, single, exact, rhs):
    """Row i of ``1/2 I - D`` into ``row`` (N,) and row i of ``-S @ neumann`` into ``rhs`` (6,), eq. (*).

    Target i is ``targets[i]`` (M, 3); ``self_index[i]`` its own source panel (which gets the
    1/2 of (*)), or -1 (then the row is ``-D`` alone, e.g. against an image panel set).
    :func:`potential_row`, then the six right-hand-side sums; neumann_t (6, N) the
    transposed Neumann data of the sources, ``single`` and ``exact`` the caller's scratch.
    The one row kernel of the dense (:func:`assemble_direct`) and the symmetry-reduced
    (:mod:`bem.symmetric`) assembly, so both see the same rows bit for bit.
    """
    n = sources.tri.shape[0]
    own = self_index[i]
    potential_row(targets[i, 0], targets[i, 1], targets[i, 2], own, sources, near2, row, single, exact)
    if own >= 0:
        row[own] = 0.5
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    a3 = 0.0
    a4 = 0.0
    a5 = 0.0
    for j in range(n):  # six independent sums (no reassociation needed to pipeline them)
        s = single[j]
        a0 += s * neumann_t[0, j]
        a1 += s * neumann_t[1, j]
        a2 += s * neumann_t[2, j]
        a3 += s * neumann_t[3, j]
        a4 += s * neumann_t[4, j]
        a5 += s * neumann_t[5, j]
    rhs[0] = -a0
    rhs[1] = -a1
    rhs[2] = -a2
    rhs[3] = -a3
    rhs[4] = -a4
    rhs[5] = -a5


@njit(**NJIT_PARALLEL)
def _direct_rows(row0, targets, self_index, sources, neumann_t, near2, out_matrix, out_rhs):
    """Rows row0 .. row0 + len(out_matrix) of ``1/2 I - D`` and of ``-S @ neumann`` (:func:`direct_row`).

    out_matrix (m, N), out_rhs (m, 6), neumann_t (6, N) the transposed Neumann data.
    """
    m = out_matrix.shape[0]
    n = sources.tri.shape[0]
    for ii in prange(m):
        single = np.empty(n)
        exact = np.empty(n, dtype=np.bool_)
        direct_row(row0 + ii, targets, self_index, sources, neumann_t, near2, out_matrix[ii], single, exact,
                   out_rhs[ii])


def allocate_matrix(n: int, m: int | None = None, dtype=np.float64) -> np.ndarray:
    """An uninitialised C-contiguous (n, m) array of ``dtype`` (float64 or float32; m = n by default) in
    private anonymous memory.

    Same as ``np.empty((n, m))`` except that the pages are ordinary 4 KiB ones:
    numpy asks for transparent huge pages on large arrays, and on the virtual
    machines we measured, the first touch of gigabytes of fresh huge pages
    stalls for seconds (4.4 s for the 1.6 GB of 14,000 panels, against 0.5 s
    here). The memory is returned when the array is garbage-collected.
    """
    m = n if m is None else m
    dtype = np.dtype(dtype)
    nbytes = n * m * dtype.itemsize
    try:
        if nbytes < (64 << 20):
            return np.empty((n, m), dtype=dtype)
        buffer = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    except (MemoryError, OSError) as exc:
        raise InsufficientMemoryError(
            f"The dense BEM matrix of {n} panels needs {nbytes / 1e9:.1f} GB, which could not be allocated "
            f"({exc}). Use a coarser mesh, a symmetric mesh with the symmetric solver, or the matrix-free "
            "solver (bem.matrix_free), whose memory grows linearly with the panel count."
        ) from None
    return np.frombuffer(buffer, dtype=dtype).reshape(n, m)


def assemble_direct(geometry: Panels, neumann: np.ndarray, rule: QuadratureRule = DEFAULT_RULE,
                    progress: bool = False, block_rows: int = 512, return_row_sums: bool = False,
                    sources: Panels | None = None, dtype=np.float64):
    """The system of the exterior direct formulation (*): ``(1/2 I - D) phi = -S q``.

    Parameters
    ----------
    geometry : the panels; their centroids are the collocation points (rows).
    neumann : (N_s, 6) Neumann data dphi/dn at the source centroids, one column per problem
        (the six radiation problems; pad with zero columns for fewer).
    rule : single-layer quadrature selection (the double layer is exact).
    progress : show a tqdm bar over row blocks.
    block_rows : rows assembled per kernel call (only matters for the progress bar).
    return_row_sums : also return the row sums of the matrix (see :func:`check_closed_surface`).
    sources : another panel set for the columns (default: ``geometry`` itself). Then no
        target lies on a source panel, the matrix is ``-D_sources = Omega / (4 pi)`` without
        the 1/2, and ``neumann`` is given on the sources (e.g. an image operator, see the
        module docstring).
    dtype : storage of the matrix, float64 or float32 (each entry computed in float64 and stored
        rounded, within two float32 units in the last place: the solid angle is stored, then scaled
        by 1/(4 pi)); the right-hand side and the row sums are float64 either way.

    Returns
    -------
    matrix : (N, N_s) ``1/2 I - D`` (dimensionless, of ``dtype``), rows sum to 1 on a closed mesh.
    rhs : (N, 6) float64 ``-S @ neumann`` (units of the Neumann data times m).
    row_sums : (N,) only with ``return_row_sums``.
    """
    g = geometry
    src = g if sources is None else sources
    q = np.ascontiguousarray(neumann, dtype=np.float64)
    n = g.n_panels
    ns = src.n_panels
    if q.shape != (ns, 6):
        raise BemInputError(f"Expected `neumann` of shape ({ns}, 6) (one column per radiation problem), "
                            f"got {q.shape}.")
    qt = np.ascontiguousarray(q.T)
    own = np.arange(n, dtype=np.int64) if sources is None else np.full(n, -1, dtype=np.int64)
    if np.dtype(dtype) not in (np.dtype(np.float64), np.dtype(np.float32)):
        raise BemInputError(f"assemble_direct stores the matrix as float64 or float32, got dtype {dtype!r}.")
    matrix = allocate_matrix(n, ns, dtype)
    rhs = np.empty((n, 6))
    near2 = rule.near2
    starts = range(0, n, block_rows)
    if progress:
        from tqdm.auto import tqdm

        starts = tqdm(starts, desc="BEM assembly", unit="block", total=math.ceil(n / block_rows))
    for r0 in starts:
        r1 = min(r0 + block_rows, n)
        _direct_rows(r0, g.centroids, own, src, qt, near2, matrix[r0:r1], rhs[r0:r1])
    row_sums = matrix.sum(axis=1, dtype=np.float64)  # one pass; NaN/inf in a row shows in its sum
    if not np.all(np.isfinite(row_sums)):
        check_finite("BEM matrix", matrix)
    check_finite("BEM right-hand side", rhs)
    if return_row_sums:
        return matrix, rhs, row_sums
    return matrix, rhs


#: Largest ``|row sum - 1|`` of ``1/2 I - D`` accepted as a closed, outward surface.
CLOSED_SURFACE_TOL = 1e-6


def check_closed_surface(row_sums: np.ndarray, tol: float = CLOSED_SURFACE_TOL) -> float:
    """Raise :class:`OpenSurfaceError` unless the mesh is a closed surface with outward normals; return the defect.

    On a closed, consistently outward polyhedron the solid angles of the other
    panels seen from a panel's centroid add up to exactly 2 pi, so every row
    of ``1/2 I - D`` sums to 1 (to round-off, ~1e-13). Inward normals give 0,
    a hole or a flipped patch gives values in between on the rows near it.
    """
    defect = np.abs(np.asarray(row_sums) - 1.0)
    worst = float(defect.max())
    if worst > tol:
        bad = np.flatnonzero(defect > tol)
        inward = bool(np.all(np.abs(np.asarray(row_sums)) < 1e-6))
        what = ("its normals point into the body (faces wound clockwise seen from outside)" if inward else
                f"it is not closed or not consistently oriented near {bad.size} panels, e.g. faces "
                f"{bad[:5].tolist()}")
        raise OpenSurfaceError(
            f"The mesh is not a closed surface with outward normals: {what}. The solid angles seen from a "
            f"panel must add up to 2 pi; here they are off by up to {4 * np.pi * worst:.3g} sr. "
            "Validate it with hulls.validate_hull (it orients and checks watertightness) or fix it in "
            "trimesh (mesh.fill_holes(); mesh.fix_normals())."
        )
    return worst


@njit(**NJIT_PARALLEL_SUM)
def _matmat6_rows(matrix, xt, out):
    """``out = matrix @ xt.T`` for six columns: matrix (m, n), xt (6, n), out (m, 6).

    Two rows per iteration share the loads of xt; twelve independent sums.
    Memory-bound: one pass over the matrix.
    """
    m = matrix.shape[0]
    n = matrix.shape[1]
    for ib in prange((m + 1) // 2):
        i = 2 * ib
        k = min(i + 1, m - 1)
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        a4 = 0.0
        a5 = 0.0
        b0 = 0.0
        b1 = 0.0
        b2 = 0.0
        b3 = 0.0
        b4 = 0.0
        b5 = 0.0
        for j in range(n):
            a = matrix[i, j]
            b = matrix[k, j]
            x0 = xt[0, j]
            x1 = xt[1, j]
            x2 = xt[2, j]
            x3 = xt[3, j]
            x4 = xt[4, j]
            x5 = xt[5, j]
            a0 += a * x0
            a1 += a * x1
            a2 += a * x2
            a3 += a * x3
            a4 += a * x4
            a5 += a * x5
            b0 += b * x0
            b1 += b * x1
            b2 += b * x2
            b3 += b * x3
            b4 += b * x4
            b5 += b * x5
        out[i, 0] = a0
        out[i, 1] = a1
        out[i, 2] = a2
        out[i, 3] = a3
        out[i, 4] = a4
        out[i, 5] = a5
        out[k, 0] = b0
        out[k, 1] = b1
        out[k, 2] = b2
        out[k, 3] = b3
        out[k, 4] = b4
        out[k, 5] = b5


def matmat6(matrix: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``matrix @ x`` for a C-contiguous float64 or float32 (m, n) matrix and x (n, k), k <= 6.

    The product of the GMRES iterations: one memory-bound pass over the
    matrix for all six radiation problems (x is padded to six columns). The sums are
    float64 either way (a float32 entry is widened exactly), so a float32 matrix is the
    same product of the rounded matrix, read in half the time.
    """
    if matrix.dtype not in (np.float64, np.float32) or not matrix.flags.c_contiguous or matrix.ndim != 2:
        raise BemInputError("matmat6 needs a C-contiguous float64 or float32 matrix (the assembled BEM matrix).")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] != matrix.shape[1] or x.shape[1] > 6:
        raise BemInputError(f"Expected x of shape ({matrix.shape[1]}, k <= 6), got {x.shape}.")
    xt = np.zeros((6, x.shape[0]))
    xt[: x.shape[1]] = x.T
    out = np.empty((matrix.shape[0], 6))
    _matmat6_rows(matrix, xt, out)
    return out[:, : x.shape[1]]


def _targets(geometry: PanelGeometry, points, self_index):
    if points is None:
        return geometry.centroids, np.arange(geometry.n_panels, dtype=np.int64)
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
        raise BemInputError(f"Expected `points` of shape (M, 3) with finite coordinates in m, got {p.shape}.")
    if self_index is None:
        s = np.full(p.shape[0], -1, dtype=np.int64)
    else:
        s = np.ascontiguousarray(self_index, dtype=np.int64)
        if s.shape != (p.shape[0],) or s.max(initial=-1) >= geometry.n_panels or s.min(initial=-1) < -1:
            raise BemInputError(f"`self_index` must be (M,) panel indices or -1, got shape {s.shape}.")
    return p, s


def double_layer_operator(geometry: PanelGeometry, points=None, self_index=None) -> np.ndarray:
    """``D[i, j] = integral_j dG/dn_y (x_i, y) dS_y = -Omega_j(x_i) / (4 pi)``, exact.

    Targets x_i are the centroids (default; then self_index is the diagonal and
    D_ii = 0, the principal value) or ``points`` (M, 3) in m, with
    ``self_index[i]`` the panel point i lies on, or -1 off the surface.
    Dimensionless (M, N). Off the surface ``-sum_j D[i, j]`` is 1 inside the
    body and 0 in the fluid.
    """
    p, s = _targets(geometry, points, self_index)
    g = geometry
    out = np.empty((p.shape[0], g.n_panels))
    solid_angle_matrix(p, s, g, out)
    out /= -FOUR_PI
    check_finite("double-layer matrix", out)
    return out


def single_layer_operator(geometry: PanelGeometry, points=None, self_index=None,
                          rule: QuadratureRule = DEFAULT_RULE) -> np.ndarray:
    """``S[i, j] = integral_j G(x_i, y) dS_y`` in m (M, N); targets as in :func:`double_layer_operator`."""
    p, s = _targets(geometry, points, self_index)
    g = geometry
    out = np.empty((p.shape[0], g.n_panels))
    single_layer_matrix(p, s, g, rule.near2, out)
    check_finite("single-layer matrix", out)
    return out


class Operator(abc.ABC):
    """A linear operator on panel values: ``shape`` (n, n), ``matmat(X)`` for X (n, k), ``matvec(x)``.

    Subclasses implement :meth:`matmat`; those with a factorisation also ``factor()`` and
    ``solve(B)``. ``matmat`` is what :func:`bem.krylov.block_gmres` calls (through
    ``lambda V, columns: op.matmat(V)``).
    """

    shape: tuple[int, int]
    #: True where :meth:`factor` / :meth:`solve` exist.
    can_factor = False

    @abc.abstractmethod
    def matmat(self, X: np.ndarray) -> np.ndarray:
        """The product with X (n, k) -> (n, k); every operator implements it."""

    def matvec(self, x: np.ndarray) -> np.ndarray:
        return self.matmat(np.asarray(x, dtype=np.float64)[:, None])[:, 0]

    def factor(self) -> None:
        raise BemInputError(f"{type(self).__name__} has no factorisation (can_factor is False); solve it by "
                            "bem.krylov.block_gmres with its matmat.")

    def solve(self, B: np.ndarray) -> np.ndarray:
        raise BemInputError(f"{type(self).__name__} has no factorisation (can_factor is False); solve it by "
                            "bem.krylov.block_gmres with its matmat.")


class DenseOperator(Operator):
    """The assembled N x N matrix ``1/2 I - D`` of (*), and the right-hand side ``-S q`` built with it.

    :meth:`assemble` builds both from the panels and the Neumann data (one fused pass, S never
    stored), the matrix stored as float64 or float32 (``dtype``). ``matmat`` is the memory-bound
    one-pass product :func:`matmat6` (six columns per pass, float64 sums); :meth:`factor`
    LU-factorises the matrix IN PLACE (no second N x N copy; in single precision for a float32
    matrix), after which :meth:`solve` works and :meth:`matmat` does not.
    """

    can_factor = True

    def __init__(self, matrix: np.ndarray, rhs: np.ndarray | None = None, row_sums: np.ndarray | None = None):
        if matrix.dtype not in (np.float64, np.float32) or matrix.ndim != 2 or not matrix.flags.c_contiguous:
            raise BemInputError("DenseOperator needs a C-contiguous float64 or float32 (n, n) matrix.")
        self.matrix = matrix
        self.rhs = rhs
        self.row_sums = row_sums
        self.shape = matrix.shape
        self._lu = None

    @classmethod
    def assemble(cls, panels: Panels, neumann: np.ndarray, rule: QuadratureRule = DEFAULT_RULE,
                 progress: bool = False, dtype=np.float64) -> "DenseOperator":
        """Assemble ``1/2 I - D`` (stored as ``dtype``) and ``-S neumann`` (:func:`assemble_direct`), with the row sums."""
        matrix, rhs, row_sums = assemble_direct(panels, neumann, rule=rule, progress=progress, return_row_sums=True,
                                                dtype=dtype)
        return cls(matrix, rhs, row_sums)

    def matmat(self, X: np.ndarray) -> np.ndarray:
        if self._lu is not None:
            raise BemNumericalError("DenseOperator.matmat after factor(): the LU factors overwrote the matrix.")
        X = np.asarray(X, dtype=np.float64)
        if X.shape[1] <= 6:
            return matmat6(self.matrix, X)
        return np.hstack([matmat6(self.matrix, X[:, c:c + 6]) for c in range(0, X.shape[1], 6)])

    def factor(self) -> None:
        """LU-factorise in place. ``matrix.T`` is F-contiguous, a view of the C-ordered matrix, so
        LAPACK factors it without a copy; :meth:`solve` then solves ``(A^T)^T x = b`` (trans=1)."""
        if self._lu is None:
            self._lu = scipy.linalg.lu_factor(self.matrix.T, overwrite_a=True, check_finite=False)

    def solve(self, B: np.ndarray) -> np.ndarray:
        if self._lu is None:
            raise BemInputError("DenseOperator.solve needs factor() first.")
        return np.asarray(scipy.linalg.lu_solve(self._lu, B, trans=1, check_finite=False), dtype=np.float64)
