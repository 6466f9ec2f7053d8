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
columns Q, so S is never stored and the memory is one N x N float64 matrix.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import math
import mmap
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from bem._numba_config import NJIT, NJIT_PARALLEL, NJIT_PARALLEL_SUM
from bem.kernels import (
    FOUR_PI,
    STRANG_FIX_3,
    far_field_row,
    panel_integrals,
    panel_table,
    single_layer_matrix,
    solid_angle_matrix,
)

__all__ = [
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
]


class BemNumericalError(KbemError, RuntimeError):
    """A kernel produced NaN or inf: the mesh has a problem the checks missed."""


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
            raise ValueError(f"QuadratureRule.near must be a distance ratio >= 0, got {self.near!r}.")

    @property
    def near2(self) -> float:
        return float(self.near) ** 2


DEFAULT_RULE = QuadratureRule()


@dataclass(frozen=True)
class PanelGeometry:
    """Flat-triangle panels of a closed mesh, as flat float64 arrays for the kernels.

    Attributes (N panels, lengths in m, body axes)
    ----------
    tri : (N, 9) vertices v0, v1, v2 of each panel, counter-clockwise seen from the fluid
    normals : (N, 3) unit normals, out of the body into the fluid
    centroids : (N, 3) collocation points
    areas : (N,) m^2
    radius2 : (N,) squared largest centroid-to-vertex distance, m^2
    edges : (N, 12) outward in-plane unit normals of edges k -> k+1 (9) and their lengths (3), m
    moments : (N, 6) second moments about the centroid (Ixx, Iyy, Izz, Ixy, Ixz, Iyz), m^4
    qpoints : (N, 9) the three Strang-Fix quadrature points of each panel
    table : (23, N) the same data transposed for the vectorised far-field pass
    """

    tri: np.ndarray
    normals: np.ndarray
    centroids: np.ndarray
    areas: np.ndarray
    radius2: np.ndarray
    edges: np.ndarray
    moments: np.ndarray
    qpoints: np.ndarray
    table: np.ndarray

    @property
    def n_panels(self) -> int:
        return int(self.areas.shape[0])

    @property
    def size(self) -> float:
        """Length scale of the mesh (bounding-box diagonal), m."""
        t = self.tri  # coordinate k of the vertices: columns k, k + 3, k + 6 (faster than a (3N, 3) reduction)
        return float(np.linalg.norm(np.array([t[:, k::3].max() - t[:, k::3].min() for k in range(3)])))

    @classmethod
    def from_mesh(cls, vertices, faces) -> "PanelGeometry":
        """Validate a triangle mesh and lay it out for the kernels.

        vertices (n, 3) float in m, faces (m, 3) integer indices into vertices,
        counter-clockwise seen from outside (outward normals). The mesh is not
        modified; problems raise ValueError naming the fix.
        """
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"Expected `vertices` of shape (n, 3) in m, got {v.shape}.")
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"Expected `faces` of shape (m, 3) (triangles only; split quads first), got {f.shape}.")
        if f.shape[0] < 4:
            raise ValueError(f"A closed surface needs at least 4 triangles, got {f.shape[0]}.")
        if not np.issubdtype(f.dtype, np.integer):
            if not np.all(np.equal(np.mod(f, 1), 0)):
                raise ValueError("`faces` must hold integer vertex indices.")
        f = f.astype(np.int64)
        if not np.all(np.isfinite(v)):
            raise ValueError("`vertices` hold NaN or inf coordinates; fix the mesh file or the generator.")
        if f.min() < 0 or f.max() >= v.shape[0]:
            raise ValueError(
                f"`faces` index vertices outside 0..{v.shape[0] - 1} (got {f.min()}..{f.max()}); "
                "faces must be 0-based indices into `vertices`."
            )
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cross = np.cross(p1 - p0, p2 - p0)
        twice_area = np.linalg.norm(cross, axis=1)
        scale = float(np.linalg.norm(np.array([v[:, k].max() - v[:, k].min() for k in range(3)])))
        bad = np.flatnonzero(twice_area <= 1e-12 * scale**2)
        if bad.size:
            raise ValueError(
                f"{bad.size} degenerate (zero-area) panels, e.g. faces {bad[:5].tolist()}; remove them "
                "(e.g. trimesh: mesh.update_faces(mesh.nondegenerate_faces()); mesh.merge_vertices())."
            )
        normals = cross / twice_area[:, None]
        centroids = (p0 + p1 + p2) / 3.0
        # per-vertex and per-edge columns by plain (N, 3) arithmetic: the same values, bit for bit, as
        # (N, 3, 3) stacks with roll and einsum, at a third of the time (the fixed cost of every solve)
        d0 = p0 - centroids
        d1 = p1 - centroids
        d2 = p2 - centroids
        radius2 = np.maximum(np.maximum((d0 ** 2).sum(axis=1), (d1 ** 2).sum(axis=1)), (d2 ** 2).sum(axis=1))
        n = p0.shape[0]
        edges = np.empty((n, 12))
        for k, (a, b) in enumerate(((p0, p1), (p1, p2), (p2, p0))):  # edge k: vertex k -> k+1
            vec = b - a
            length = np.sqrt((vec * vec).sum(axis=1))
            edges[:, 3 * k:3 * k + 3] = np.cross(vec / length[:, None], normals)  # u = l x n
            edges[:, 9 + k] = length
        # integral (y - c)(y - c)^T dS = A/12 sum_k d_k d_k^T, d_k = v_k - c (the
        # edge-midpoint rule, exact for quadratics; midpoints - c = -d_k / 2).
        weight = 0.5 * twice_area / 12.0
        moments = np.empty((n, 6))
        for k, (a, b) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
            moments[:, k] = weight * (d0[:, a] * d0[:, b] + d1[:, a] * d1[:, b] + d2[:, a] * d2[:, b])
        qpoints = np.empty((n, 9))
        for q in range(3):
            qpoints[:, 3 * q:3 * q + 3] = STRANG_FIX_3[q, 0] * p0 + STRANG_FIX_3[q, 1] * p1 + STRANG_FIX_3[q, 2] * p2
        tri = np.hstack([p0, p1, p2])
        areas = 0.5 * twice_area
        return cls(
            tri=tri,
            normals=np.ascontiguousarray(normals),
            centroids=np.ascontiguousarray(centroids),
            areas=np.ascontiguousarray(areas),
            radius2=np.ascontiguousarray(radius2),
            edges=np.ascontiguousarray(edges),
            moments=np.ascontiguousarray(moments),
            qpoints=np.ascontiguousarray(qpoints),
            table=panel_table(tri, normals, centroids, areas, moments, radius2),
        )


def _check_finite(name: str, a: np.ndarray) -> None:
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
def _direct_row(i, table, tri, normals, centroids, areas, edges, neumann_t, near2, row, single, exact, rhs):
    """Row i of ``1/2 I - D`` into ``row`` (N,) and row i of ``-S @ neumann`` into ``rhs`` (6,), eq. (*).

    ``D[i, j] = -Omega_j(c_i) / (4 pi)`` (Van Oosterom & Strackee 1983, exact),
    0 on the own panel. ``S[i, j]`` exact (Newman 1986, from the same solid
    angle) on the own panel and within ``sqrt(near2)`` panel radii, else by the
    second-order multipole expansion. A vectorised far-field pass
    (:func:`bem.kernels.far_field_row`), exact integrals where it flags them,
    then the six right-hand-side sums. ``single`` (N,) float64 and ``exact``
    (N,) bool are the caller's scratch; neumann_t (6, N) the transposed Neumann
    data. The one row kernel of the dense (:func:`_direct_rows`) and the
    symmetry-reduced (:mod:`bem.symmetric`) assembly, so both see the same rows bit for bit.
    """
    n = tri.shape[0]
    x = centroids[i, 0]
    y = centroids[i, 1]
    z = centroids[i, 2]
    far_field_row(x, y, z, table, near2, row, single, exact)
    exact[i] = True
    for j in range(n):
        if exact[j]:
            omega, s = panel_integrals(x, y, z, tri, normals, areas, edges, j, j == i)
            row[j] = omega
            single[j] = s
    for j in range(n):
        row[j] *= 1.0 / FOUR_PI
    row[i] = 0.5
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
def _direct_rows(row0, table, tri, normals, centroids, areas, edges, neumann_t, near2, out_matrix, out_rhs):
    """Rows row0 .. row0 + len(out_matrix) of ``1/2 I - D`` and of ``-S @ neumann`` (:func:`_direct_row`).

    out_matrix (m, N), out_rhs (m, 6), neumann_t (6, N) the transposed Neumann data.
    """
    m = out_matrix.shape[0]
    n = tri.shape[0]
    for ii in prange(m):
        single = np.empty(n)
        exact = np.empty(n, dtype=np.bool_)
        _direct_row(row0 + ii, table, tri, normals, centroids, areas, edges, neumann_t, near2, out_matrix[ii],
                    single, exact, out_rhs[ii])


def _allocate_matrix(n: int) -> np.ndarray:
    """An uninitialised C-contiguous (n, n) float64 array in private anonymous memory.

    Same as ``np.empty((n, n))`` except that the pages are ordinary 4 KiB ones:
    numpy asks for transparent huge pages on large arrays, and on the virtual
    machines we measured, the first touch of gigabytes of fresh huge pages
    stalls for seconds (4.4 s for the 1.6 GB of 14,000 panels, against 0.5 s
    here). The memory is returned when the array is garbage-collected.
    """
    nbytes = n * n * 8
    try:
        if nbytes < (64 << 20):
            return np.empty((n, n))
        buffer = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    except (MemoryError, OSError) as exc:
        raise MemoryError(
            f"The dense BEM matrix of {n} panels needs {nbytes / 1e9:.1f} GB, which could not be allocated "
            f"({exc}). Use a coarser mesh, a symmetric mesh with the symmetric solver, or the matrix-free "
            "solver (bem.matrix_free), whose memory grows linearly with the panel count."
        ) from None
    return np.frombuffer(buffer, dtype=np.float64).reshape(n, n)


def assemble_direct(geometry: PanelGeometry, neumann: np.ndarray, rule: QuadratureRule = DEFAULT_RULE,
                    progress: bool = False, block_rows: int = 512, return_row_sums: bool = False):
    """The system of the exterior direct formulation (*): ``(1/2 I - D) phi = -S q``.

    Parameters
    ----------
    geometry : the panels.
    neumann : (N, 6) Neumann data dphi/dn at the centroids, one column per problem
        (the six radiation problems; pad with zero columns for fewer).
    rule : single-layer quadrature selection (the double layer is exact).
    progress : show a tqdm bar over row blocks.
    block_rows : rows assembled per kernel call (only matters for the progress bar).
    return_row_sums : also return the row sums of the matrix (see :func:`check_closed_surface`).

    Returns
    -------
    matrix : (N, N) float64 ``1/2 I - D`` (dimensionless), rows sum to 1 on a closed mesh.
    rhs : (N, 6) float64 ``-S @ neumann`` (units of the Neumann data times m).
    row_sums : (N,) only with ``return_row_sums``.
    """
    g = geometry
    q = np.ascontiguousarray(neumann, dtype=np.float64)
    n = g.n_panels
    if q.shape != (n, 6):
        raise ValueError(f"Expected `neumann` of shape ({n}, 6) (one column per radiation problem), got {q.shape}.")
    qt = np.ascontiguousarray(q.T)
    matrix = _allocate_matrix(n)
    rhs = np.empty((n, 6))
    near2 = rule.near2
    starts = range(0, n, block_rows)
    if progress:
        from tqdm.auto import tqdm

        starts = tqdm(starts, desc="BEM assembly", unit="block", total=math.ceil(n / block_rows))
    for r0 in starts:
        r1 = min(r0 + block_rows, n)
        _direct_rows(r0, g.table, g.tri, g.normals, g.centroids, g.areas, g.edges, qt, near2,
                     matrix[r0:r1], rhs[r0:r1])
    row_sums = matrix.sum(axis=1)  # one pass; NaN/inf in a row shows in its sum
    if not np.all(np.isfinite(row_sums)):
        _check_finite("BEM matrix", matrix)
    _check_finite("BEM right-hand side", rhs)
    if return_row_sums:
        return matrix, rhs, row_sums
    return matrix, rhs


#: Largest ``|row sum - 1|`` of ``1/2 I - D`` accepted as a closed, outward surface.
CLOSED_SURFACE_TOL = 1e-6


def check_closed_surface(row_sums: np.ndarray, tol: float = CLOSED_SURFACE_TOL) -> float:
    """Raise ValueError unless the mesh is a closed surface with outward normals; return the defect.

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
        raise ValueError(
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
    """``matrix @ x`` for a C-contiguous float64 (m, n) matrix and x (n, k), k <= 6.

    The product of the GMRES iterations: one memory-bound pass over the
    matrix for all six radiation problems (x is padded to six columns).
    """
    if matrix.dtype != np.float64 or not matrix.flags.c_contiguous or matrix.ndim != 2:
        raise ValueError("matmat6 needs a C-contiguous float64 matrix (the assembled BEM matrix).")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] != matrix.shape[1] or x.shape[1] > 6:
        raise ValueError(f"Expected x of shape ({matrix.shape[1]}, k <= 6), got {x.shape}.")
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
        raise ValueError(f"Expected `points` of shape (M, 3) with finite coordinates in m, got {p.shape}.")
    if self_index is None:
        s = np.full(p.shape[0], -1, dtype=np.int64)
    else:
        s = np.ascontiguousarray(self_index, dtype=np.int64)
        if s.shape != (p.shape[0],) or s.max(initial=-1) >= geometry.n_panels or s.min(initial=-1) < -1:
            raise ValueError(f"`self_index` must be (M,) panel indices or -1, got shape {s.shape}.")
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
    solid_angle_matrix(p, s, g.tri, g.normals, g.areas, out)
    out /= -FOUR_PI
    _check_finite("double-layer matrix", out)
    return out


def single_layer_operator(geometry: PanelGeometry, points=None, self_index=None,
                          rule: QuadratureRule = DEFAULT_RULE) -> np.ndarray:
    """``S[i, j] = integral_j G(x_i, y) dS_y`` in m (M, N); targets as in :func:`double_layer_operator`."""
    p, s = _targets(geometry, points, self_index)
    g = geometry
    out = np.empty((p.shape[0], g.n_panels))
    single_layer_matrix(p, s, g.tri, g.normals, g.centroids, g.areas, g.radius2, g.moments, rule.near2, out)
    _check_finite("single-layer matrix", out)
    return out
