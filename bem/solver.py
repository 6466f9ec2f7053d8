"""The six radiation problems of a rigid hull and its fluid added-mass tensor.

Unbounded ideal fluid at rest at infinity, no free surface. For a body moving
with the twist ``Omega = (omega, v_O)`` (thesis order, body axes, about the
reference point O) the potential is ``phi = sum_i Omega_i phi_i`` with

    Laplace phi_i = 0 in the fluid,  dphi_i/dn = n_i on the hull,  phi_i -> 0 at infinity,

``n_i = (r x n)_i`` for i = 0, 1, 2 (rotations, r = x - O) and ``n_(i-3)`` for
i = 3, 4, 5 (translations), n the unit normal out of the body into the fluid
(section 2.2 of the thesis; DESIGN.md "Conventions"). The fluid kinetic energy
is ``T_f = -rho/2 integral phi dphi/dn dS``, so the fluid tensor is

    JJ_f[i, j] = -rho integral_hull phi_i n_j dS                (6 x 6, seed order, about O).

Discretisation: constant potential on flat triangles, collocation at the
centroids, the exterior direct formulation ``(1/2 I - D) phi = -S q`` of
:mod:`bem.operators`, and the same panel rule for the tensor integral
(``phi_i`` constant per panel times ``n_j`` at the centroid times the area).
Everything depends on O only through the Neumann columns ``(c - O) x n``,
which are linear in O, so :meth:`kirchhoff.inertia.SpatialInertia.about`
(eq. 2.17) holds for the discrete tensor to round-off; a rotated mesh gives the
rotated tensor to round-off as well.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import logging
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg

from bem.operators import (
    DEFAULT_RULE,
    PanelGeometry,
    QuadratureRule,
    assemble_direct,
    check_closed_surface,
    matmat6,
)
from kirchhoff.inertia import SpatialInertia

__all__ = [
    "AddedMassResult",
    "PotentialSolution",
    "GmresNotConvergedError",
    "added_mass",
    "added_mass_from_solution",
    "solve_potentials",
    "tensor_from_potentials",
    "neumann_data",
    "DIRECT_MAX_PANELS",
    "GMRES_RTOL",
    "SymmetryMismatchError",
    "symmetrised",
]

# Linear solvers. The matrix ``1/2 I - D`` has the exact diagonal 1/2 (the own
# panel's principal value is 0), so a diagonal (Jacobi) preconditioner would be
# a no-op; unpreconditioned GMRES converges in 7-10 iterations on spheres and
# ellipsoids up to aspect 10, 16 on a cube and 30 on a (1, 1, 0.02) disk, so no
# preconditioner is used. Each iteration is one pass over the matrix for all six
# right-hand sides at once (``bem.operators.matmat6``).

#: ``method="auto"`` uses dense LU up to this many panels, GMRES above.
DIRECT_MAX_PANELS = 1500
#: Relative residual ``|b - A x| / |b|`` at which GMRES stops, per column.
GMRES_RTOL = 1e-10
#: Krylov dimension before a restart; each basis vector is (N, 6) float64.
GMRES_RESTART = 60
#: Restart cycles before GMRES gives up.
GMRES_MAX_CYCLES = 10

_METHODS = ("auto", "direct", "gmres")

log = logging.getLogger(__name__)


class GmresNotConvergedError(KbemError, RuntimeError):
    """GMRES did not reach its tolerance: the mesh is probably not a closed, consistently oriented surface."""


def neumann_data(centroids: np.ndarray, normals: np.ndarray, point) -> np.ndarray:
    """The six Neumann columns ``dphi_i/dn`` at the panel centroids, (N, 6).

    Columns 0-2 ``(c - O) x n`` (m, per rad/s), columns 3-5 ``n`` (per m/s),
    with c the centroids (N, 3) and n the unit normals (N, 3) in m and body
    axes, O = ``point`` (3,) in m.
    """
    r = np.asarray(centroids, dtype=np.float64) - np.asarray(point, dtype=np.float64)[None, :]
    n = np.asarray(normals, dtype=np.float64)
    return np.ascontiguousarray(np.hstack([np.cross(r, n), n]))


@dataclass(frozen=True)
class PotentialSolution:
    """Surface potentials of the six radiation problems on a panel mesh.

    Attributes (N panels, body axes, lengths in m)
    ----------
    potentials : (N, 6) ``phi_i`` at the centroids, seed order (p, q, r, u, v, w);
        units of phi are m^2/s, so per unit velocity: m^2 per rad/s (columns 0-2)
        and m per m/s (columns 3-5).
    neumann : (N, 6) the boundary data ``dphi_i/dn`` they solve (m, dimensionless).
    vertices, faces : the mesh as given (validated copies), m and 0-based indices.
    geometry : the panels (centroids, unit normals out of the body, areas, ...).
    point : (3,) reference point O of the rotation columns, m.
    method : the solver actually used: "direct" (dense LU), "gmres", or "direct after gmres"
        (``method="auto"`` only, when GMRES missed its tolerance).
    iterations : GMRES block matrix products (each one (N, N) @ (N, k)); 0 for direct.
    residual : largest relative residual ``|b - A x| / |b|`` over the six columns
        (GMRES); NaN after a direct solve, whose LU factors overwrite the matrix.
    time_assembly_s, time_solve_s : wall-clock seconds.
    """

    potentials: np.ndarray
    neumann: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    geometry: PanelGeometry
    point: np.ndarray
    method: str
    iterations: int
    residual: float
    time_assembly_s: float
    time_solve_s: float

    @property
    def centroids(self) -> np.ndarray:
        return self.geometry.centroids

    @property
    def normals(self) -> np.ndarray:
        return self.geometry.normals

    @property
    def areas(self) -> np.ndarray:
        return self.geometry.areas


def _arnoldi_columns(basis: np.ndarray, m: int, act: np.ndarray, w: np.ndarray, hess: np.ndarray,
                     cs: np.ndarray, sn: np.ndarray, g: np.ndarray, steps: np.ndarray, live: np.ndarray,
                     tol: np.ndarray) -> None:
    """Step m of GMRES for the live columns ``act``, in place: orthogonalise, rotate, test, extend the basis.

    basis (restart + 1, n, nc) the Krylov vectors, w (n, len(act)) the products
    of ``basis[m][:, act]``. The new vectors are orthogonalised against
    ``basis[: m + 1]`` by classical Gram-Schmidt twice (CGS2, vectorised over
    columns); each Hessenberg column is rotated by the previous Givens
    rotations ``(cs, sn)[:m]`` and a new one that zeroes its last entry,
    applied to the residual vector g (restart + 1, nc) too. Column c stops
    (``live[c] = False``) once ``|g[m + 1, c]| <= tol[c]`` (the GMRES residual
    estimate) or at a breakdown; else ``basis[m + 1][:, c]`` is the normalised vector.
    Shared by :func:`_gmres_columns` and :func:`bem.matrix_free.block_gmres`.
    """
    vb = basis[: m + 1][:, :, act]
    h = np.einsum("inc,nc->ic", vb, w)
    w -= np.einsum("inc,ic->nc", vb, h)
    h2 = np.einsum("inc,nc->ic", vb, w)  # second Gram-Schmidt pass (CGS2)
    w -= np.einsum("inc,ic->nc", vb, h2)
    h += h2
    wnorm = np.linalg.norm(w, axis=0)
    for a, c in enumerate(act):
        col = np.append(h[:, a], wnorm[a])
        for i in range(m):  # apply the previous rotations
            t = cs[i, c] * col[i] + sn[i, c] * col[i + 1]
            col[i + 1] = -sn[i, c] * col[i] + cs[i, c] * col[i + 1]
            col[i] = t
        rr = math.hypot(col[m], col[m + 1])
        cs[m, c] = col[m] / rr
        sn[m, c] = col[m + 1] / rr
        col[m] = rr
        col[m + 1] = 0.0
        hess[: m + 2, m, c] = col
        g[m + 1, c] = -sn[m, c] * g[m, c]
        g[m, c] = cs[m, c] * g[m, c]
        steps[c] = m + 1
        if abs(g[m + 1, c]) <= tol[c] or wnorm[a] == 0.0:
            live[c] = False
        else:
            basis[m + 1][:, c] = w[:, a] / wnorm[a]


def _krylov_update(basis: np.ndarray, hess: np.ndarray, g: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """``V_s y`` per column, with ``H_s y = g_s`` (upper triangular) over its ``s = steps[c]`` steps; (n, nc)."""
    update = np.zeros((basis.shape[1], steps.size))
    for c, s in enumerate(steps):
        y = scipy.linalg.solve_triangular(hess[:s, :s, c], g[:s, c])
        update[:, c] = basis[:s, :, c].T @ y
    return update


def _gmres_columns(matrix: np.ndarray, rhs: np.ndarray, rtol: float, restart: int,
                   max_cycles: int) -> tuple[np.ndarray, int, float]:
    """Restarted GMRES (Saad & Schultz 1986) on each column of ``rhs``, sharing the products.

    Every column has its own Krylov space and Givens rotations; the matrix is
    applied to all still-unconverged columns at once (one pass over the N x N
    matrix per iteration, instead of one per column). Stops a column when its
    relative residual ``|b - A x| / |b|`` drops below ``rtol``; the final
    residual is recomputed explicitly. Returns (x, block products, residual).
    """
    n, k = rhs.shape
    x = np.zeros((n, k))
    bnorm = np.linalg.norm(rhs, axis=0)
    bnorm[bnorm == 0.0] = 1.0
    products = 0
    for _cycle in range(max_cycles):
        r = rhs - matmat6(matrix, x) if products else rhs.copy()
        beta = np.linalg.norm(r, axis=0)
        cols = np.flatnonzero(beta > rtol * bnorm)
        if cols.size == 0:
            break
        nc = cols.size
        basis = np.zeros((restart + 1, n, nc))
        basis[0] = r[:, cols] / beta[cols]
        hess = np.zeros((restart + 1, restart, nc))
        cs = np.zeros((restart, nc))
        sn = np.zeros((restart, nc))
        g = np.zeros((restart + 1, nc))
        g[0] = beta[cols]
        steps = np.zeros(nc, dtype=np.int64)
        active = np.ones(nc, dtype=bool)
        tol = rtol * bnorm[cols]
        for m in range(restart):
            act = np.flatnonzero(active)
            w = matmat6(matrix, basis[m][:, act])
            products += 1
            _arnoldi_columns(basis, m, act, w, hess, cs, sn, g, steps, active, tol)
            if not active.any():
                break
        x[:, cols] += _krylov_update(basis, hess, g, steps)
    residual = float(np.max(np.linalg.norm(rhs - matmat6(matrix, x), axis=0) / bnorm))
    return x, products, residual


def _check_method(method) -> str:
    if method not in _METHODS:
        raise ValueError(f"Unknown method {method!r}; expected one of {', '.join(map(repr, _METHODS))} "
                         f"(auto = dense LU up to {DIRECT_MAX_PANELS} panels, GMRES above).")
    return method


def _check_point(point) -> np.ndarray:
    p = np.asarray(point, dtype=np.float64) if not isinstance(point, str) else None
    if p is None or p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"Expected `point` as three finite body coordinates in m (or \"centroid\"), got {point!r}.")
    return p


def solve_potentials(vertices, faces, point=(0.0, 0.0, 0.0), method: str = "auto", progress: bool = False,
                     rule: QuadratureRule = DEFAULT_RULE) -> PotentialSolution:
    """Solve the six radiation problems on a closed triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float, m, body axes.
    faces : (m, 3) int, counter-clockwise seen from the fluid (normals out of the body).
    point : (3,) reference point O of the rotation problems, m, body axes.
    method : "auto" (dense LU up to ``DIRECT_MAX_PANELS`` panels, GMRES above),
        "direct" or "gmres" (tolerance ``GMRES_RTOL``).
    progress : tqdm bars for the assembly.
    rule : single-layer quadrature selection (see :class:`bem.operators.QuadratureRule`).

    Returns a :class:`PotentialSolution` with phi (N, 6) at the centroids.
    """
    method = _check_method(method)
    p = _check_point(point)
    geometry = PanelGeometry.from_mesh(vertices, faces)
    n = geometry.n_panels
    q = neumann_data(geometry.centroids, geometry.normals, p)
    t0 = time.perf_counter()
    matrix, rhs, row_sums = assemble_direct(geometry, q, rule=rule, progress=progress, return_row_sums=True)
    check_closed_surface(row_sums)
    t1 = time.perf_counter()
    chosen = method if method != "auto" else ("direct" if n <= DIRECT_MAX_PANELS else "gmres")
    iterations = 0
    if chosen == "gmres":
        phi, iterations, residual = _gmres_columns(matrix, rhs, GMRES_RTOL, GMRES_RESTART, GMRES_MAX_CYCLES)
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
        # LU of the transpose, which is the Fortran-ordered view of the C-ordered
        # matrix, so LAPACK factors it in place (no second N x N copy); then
        # solve A x = (A^T)^T x = b with trans=1. The residual cannot be
        # recomputed afterwards.
        lu = scipy.linalg.lu_factor(matrix.T, overwrite_a=True, check_finite=False)
        phi = scipy.linalg.lu_solve(lu, rhs, trans=1, check_finite=False)
        del lu
        residual = float("nan")
    t2 = time.perf_counter()
    if not np.all(np.isfinite(phi)):
        raise ValueError(
            "The potentials hold NaN/inf: the BEM system is singular. This could be due to overlapping or "
            "degenerate panels, or a mesh that is not closed; check mesh.is_watertight."
        )
    return PotentialSolution(
        potentials=phi, neumann=q, vertices=np.array(vertices, dtype=np.float64),
        faces=np.array(faces, dtype=np.int64), geometry=geometry, point=p, method=chosen, iterations=int(iterations),
        residual=residual, time_assembly_s=t1 - t0, time_solve_s=t2 - t1,
    )


def _mesh_of(hull_or_mesh):
    """(vertices, faces, volume_centroid or None) from a hulls.Hull or a (vertices, faces) pair."""
    if hasattr(hull_or_mesh, "vertices") and hasattr(hull_or_mesh, "faces"):
        return hull_or_mesh.vertices, hull_or_mesh.faces, getattr(hull_or_mesh, "volume_centroid", None)
    if isinstance(hull_or_mesh, (tuple, list)) and len(hull_or_mesh) == 2:
        return hull_or_mesh[0], hull_or_mesh[1], None
    raise TypeError(
        f"Expected a hulls.Hull or a (vertices, faces) pair, got {type(hull_or_mesh).__name__}; "
        "load a mesh file with hulls.load_hull(path)."
    )


def _volume_centroid(vertices, faces) -> np.ndarray:
    """Centroid of the enclosed volume (divergence theorem over signed tetrahedra), m."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol6 = np.einsum("ij,ij->i", a, np.cross(b, c))
    total = vol6.sum()
    if not total > 0:
        raise ValueError(
            f"The mesh encloses a volume of {total / 6:.3g} m^3 (<= 0): its normals point inwards or it is not "
            "closed; fix the orientation (trimesh: mesh.fix_normals()) before asking for point='centroid'."
        )
    return (vol6[:, None] * (a + b + c)).sum(axis=0) / (4.0 * total)


@dataclass(frozen=True)
class AddedMassResult:
    """The fluid added-mass tensor of a hull from the BEM, with its diagnostics.

    Attributes
    ----------
    tensor : SpatialInertia, the symmetric part ``0.5 (JJ + JJ^T)`` of the
        integrated tensor, seed order (omega, v), about ``point``, with ``rho``;
        label "fluid (BEM)". J in kg m^2, D in kg m, M in kg.
    raw_matrix : (6, 6) ``-rho integral phi_i n_j dS`` as integrated, before symmetrising.
    potentials : (N, 6) surface potentials phi_i at the centroids per unit Omega_i
        (m^2 per rad/s for columns 0-2, m per m/s for columns 3-5).
    point : (3,) reference point O, m, body axes.
    rho : fluid density, kg/m^3.
    panels : number of panels N.
    method : "direct", "gmres" or "direct after gmres", as used (see :class:`PotentialSolution`).
    asymmetry : ``max |raw - raw^T| / max |raw|`` (discretisation error; 0 in the exact problem).
    min_eigenvalue : smallest eigenvalue of ``tensor`` (mixed units; >= 0 expected).
    time_assembly_s, time_solve_s : wall-clock seconds.
    iterations : GMRES iterations (block products), 0 for direct.
    solution : the full :class:`PotentialSolution` (geometry, Neumann data, residual).
    symmetry : description of the group the tensor was projected with ("none" if not).
    projection_residual : ``|JJ - P(JJ)|_F / |JJ|_F`` of that projection (0 without one).
    method_reason : why ``method`` was used (the chooser's reason, or "chosen by the user").
    """

    tensor: SpatialInertia
    raw_matrix: np.ndarray
    potentials: np.ndarray
    point: np.ndarray
    rho: float
    panels: int
    method: str
    asymmetry: float
    min_eigenvalue: float
    time_assembly_s: float
    time_solve_s: float
    iterations: int
    solution: PotentialSolution = field(repr=False)
    symmetry: str = "none"
    projection_residual: float = 0.0
    method_reason: str = ""

    @property
    def matrix(self) -> np.ndarray:
        """The symmetric 6x6 tensor, seed order."""
        return self.tensor.matrix

    @property
    def J(self) -> np.ndarray:
        return self.tensor.J

    @property
    def D(self) -> np.ndarray:
        return self.tensor.D

    @property
    def M(self) -> np.ndarray:
        return self.tensor.M

    def solution_arrays(self, hull=None) -> dict[str, np.ndarray]:
        """Plain arrays of the solution, e.g. for an NPZ file (SI units, seed order).

        Keys: vertices (n, 3) m, faces (m, 3), centroids, normals (N, 3), areas (N,) m^2,
        potentials and neumann (N, 6), point (3,) m, rho () kg/m^3, matrix and
        raw_matrix (6, 6). With ``hull`` (a hulls.Hull) its vertices and faces are
        written instead of the solver's copies; it must be the mesh that was solved.
        """
        sol = self.solution
        vertices, faces = sol.vertices, sol.faces
        if hull is not None:
            vertices, faces = np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)
            if faces.shape != sol.faces.shape or not np.array_equal(faces, sol.faces) \
                    or not np.allclose(vertices, sol.vertices, rtol=0, atol=1e-12 * sol.geometry.size):
                raise ValueError("solution_arrays(hull): this hull is not the mesh that was solved; "
                                 "pass the same hull or none.")
        return {
            "vertices": vertices, "faces": faces,
            "centroids": sol.geometry.centroids, "normals": sol.geometry.normals, "areas": sol.geometry.areas,
            "potentials": self.potentials, "neumann": sol.neumann,
            "point": self.point, "rho": np.array(self.rho),
            "matrix": self.matrix, "raw_matrix": self.raw_matrix,
        }


def tensor_from_potentials(potentials: np.ndarray, neumann: np.ndarray, areas: np.ndarray, rho: float) -> np.ndarray:
    """``JJ[i, j] = -rho sum_k phi_i(k) n_j(k) A_k``, the panel rule for ``-rho integral phi_i n_j dS``."""
    return -rho * np.einsum("ki,kj,k->ij", potentials, neumann, areas)


def added_mass(hull_or_vertices_faces, rho: float = 1025.0, point=(0.0, 0.0, 0.0), method: str = "auto",
               progress: bool = False, symmetry=None) -> AddedMassResult:
    """The 6x6 fluid added-mass tensor of a rigid hull in an unbounded ideal fluid.

    Parameters
    ----------
    hull_or_vertices_faces : a ``hulls.Hull`` or a ``(vertices (n, 3) m, faces (m, 3) int)`` pair;
        closed, outward (counter-clockwise seen from outside) triangles, body axes.
    rho : fluid density in kg/m^3 (> 0; sea water 1025, fresh water 1000).
    point : reference point O in m, body axes, as three numbers, or "centroid" for the
        centroid of the enclosed volume.
    method : "auto" (chosen by :func:`bem.method.choose_method` from the panel count, the
        symmetry of the mesh and the free memory; the reason is in ``result.method_reason``),
        "direct" (dense LU), "gmres" (dense GMRES), "symmetric" (solved on the fundamental part
        of a mirror/rotation-symmetric mesh), "matrix-free" or "fmm" (O(N) memory, GMRES).
    progress : tqdm bar for the assembly.
    symmetry : None (no projection), "auto" (the group detected on the mesh,
        :func:`hulls.symmetry.detect_symmetry`), "none", a declaration such as "xy,xz" or
        "c3:x" (:func:`hulls.symmetry.declared_symmetry`), or a
        :class:`kirchhoff.symmetry.SymmetryGroup`. With a group the returned tensor is
        projected onto the structure it allows (eqs. 2.27-2.38) and the residual of that
        projection is reported; ``raw_matrix`` keeps the tensor as integrated.

    Returns
    -------
    AddedMassResult; ``result.tensor`` is the symmetric fluid tensor JJ_f = [[J, D], [D^T, M]]
    in the seed order (omega, v) about ``point``.
    """
    if isinstance(rho, bool) or not isinstance(rho, (int, float, np.floating, np.integer)) \
            or not (math.isfinite(rho) and rho > 0):
        raise ValueError(f"rho must be a positive finite density in kg/m^3 (sea water 1025, fresh water 1000), got {rho!r}.")
    if method not in ADDED_MASS_METHODS:
        raise ValueError(f"Unknown method {method!r}; expected one of {', '.join(map(repr, ADDED_MASS_METHODS))} "
                         "(auto picks from the panel count, the symmetry and the free memory).")
    vertices, faces, volume_centroid = _mesh_of(hull_or_vertices_faces)
    if isinstance(point, str):
        if point != "centroid":
            raise ValueError(f"point must be three coordinates in m or the string \"centroid\", got {point!r}.")
        p = np.asarray(volume_centroid if volume_centroid is not None else _volume_centroid(vertices, faces), dtype=float)
    else:
        p = _check_point(point)
    group = _symmetry_group(symmetry, vertices, faces)
    sol, reason = _solve_by_method(vertices, faces, p, method, progress, group, detect=symmetry is not None)
    result = added_mass_from_solution(sol, float(rho))
    result = replace(result, method_reason=reason)
    if isinstance(symmetry, str) and symmetry == "auto":
        return symmetrised_auto(result, group)
    return symmetrised(result, group) if group is not None else result


#: Methods that ``added_mass`` accepts: the dense ones of this module, and the
#: symmetry-reduced, matrix-free and fast-multipole solvers of bem.symmetric / bem.matrix_free.
ADDED_MASS_METHODS = ("auto", "direct", "gmres", "symmetric", "matrix-free", "fmm")


def _symmetry_group(symmetry, vertices, faces):
    """None, a SymmetryGroup given by the user, or the group detected on the mesh for "auto"."""
    if symmetry is None or (isinstance(symmetry, str) and symmetry == "none"):
        return None
    if isinstance(symmetry, str):
        if symmetry != "auto":
            from hulls.symmetry import declared_symmetry

            return declared_symmetry(symmetry)
        from hulls.symmetry import detect_symmetry_auto

        return detect_symmetry_auto(vertices, faces)[0]
    if not hasattr(symmetry, "project"):
        raise ValueError(f"symmetry must be None, 'auto', 'none', a declaration like 'xy,xz' or a "
                         f"kirchhoff.symmetry.SymmetryGroup; got {type(symmetry).__name__}.")
    return symmetry


def _solve_by_method(vertices, faces, p, method, progress, group, detect):
    """Dispatch to the solver named by ``method``; returns (solution, why this method)."""
    if method == "auto":
        from bem.method import solve_potentials_auto

        try:
            sol, choice = solve_potentials_auto(vertices, faces, p, progress=progress, group=group, detect=detect)
        except Exception as exc:  # a declared group the panels do not follow: solve without the reduction
            from bem.symmetric import MeshNotInvariantError

            if not isinstance(exc, MeshNotInvariantError):
                raise
            sol, choice = solve_potentials_auto(vertices, faces, p, progress=progress, group=None, detect=False)
        return sol, choice.reason
    if method == "symmetric":
        from bem.symmetric import solve_potentials_symmetric

        return solve_potentials_symmetric(vertices, faces, p, group=group, progress=progress), "chosen by the user"
    if method in ("matrix-free", "fmm"):
        from bem.matrix_free import solve_potentials_matrix_free

        backend = "fmm" if method == "fmm" else "numba"
        return solve_potentials_matrix_free(vertices, faces, p, backend=backend, progress=progress), "chosen by the user"
    return solve_potentials(vertices, faces, p, method=method, progress=progress), "chosen by the user"


#: Largest projection residual accepted as discretisation error; above it the group is not the hull's.
SYMMETRY_RESIDUAL_MAX = 1e-2


class SymmetryMismatchError(KbemError, ValueError):
    """A symmetry group was imposed on a hull that does not have it."""


def symmetrised(result: AddedMassResult, group) -> AddedMassResult:
    """The result with its tensor projected onto the structure the symmetry group allows.

    The projection is the group average of eq. 2.19 (kirchhoff.symmetry), taken
    about the group's centre and moved back to the result's point (eq. 2.17), so
    any reference point works. ``projection_residual`` is
    ``|JJ - P(JJ)|_F / |JJ|_F`` of the symmetric BEM tensor: the part that the
    symmetry forbids, i.e. discretisation error of a symmetric hull.
    """
    raw_tensor = result.tensor
    projected = group.project(raw_tensor, via_center=True)
    residual = float(np.linalg.norm(raw_tensor.matrix - projected.matrix) / (np.linalg.norm(raw_tensor.matrix) or 1.0))
    if residual > SYMMETRY_RESIDUAL_MAX:
        raise SymmetryMismatchError(
            f"The BEM tensor is far from the structure that {group.description} allows: projection residual "
            f"{residual:.3g} (at most {SYMMETRY_RESIDUAL_MAX:g} for discretisation error). The hull does not have "
            "this symmetry; use symmetry 'auto' (detected on the mesh) or 'none', or declare the right group."
        )
    tensor = SpatialInertia(projected.matrix, raw_tensor.point, raw_tensor.rho, "fluid (BEM, symmetrised)")
    return replace(result, tensor=tensor, symmetry=group.description, projection_residual=residual,
                   min_eigenvalue=float(tensor.eigenvalues()[0]))


def symmetrised_auto(result: AddedMassResult, group) -> AddedMassResult:
    """`symmetrised` for ``symmetry="auto"``: the largest group the tensor follows; never raises.

    The detected ``group`` (of the mesh's vertices) is tried first, then its subgroups,
    largest first (:func:`hulls.symmetry.subgroups`), and finally none: a triangulation less
    symmetric than its vertices (quads split along one diagonal) leaves the BEM tensor
    further than ``SYMMETRY_RESIDUAL_MAX`` from the structure of the full group. The
    ``symmetry`` text of the result says which group was used and why.
    """
    from hulls.symmetry import subgroups

    if group is None or group.order == 1:
        return symmetrised(result, group) if group is not None else result
    try:
        return symmetrised(result, group)
    except SymmetryMismatchError:
        raw = result.tensor
        first_residual = float(np.linalg.norm(raw.matrix - group.project(raw, via_center=True).matrix)
                               / (np.linalg.norm(raw.matrix) or 1.0))
    for candidate in subgroups(group):
        try:
            out = symmetrised(result, candidate)
        except SymmetryMismatchError:
            continue
        return replace(out, symmetry=f"{candidate.description} [the mesh's vertices have {group.name}, but the "
                                     f"tensor is {first_residual:.3g} from its structure (more than "
                                     f"{SYMMETRY_RESIDUAL_MAX:g}: the triangulation is less symmetric); "
                                     f"{candidate.name} is the largest subgroup it follows]")
    return replace(result, symmetry=f"none [the mesh's vertices have {group.name}, but the tensor is "
                                    f"{first_residual:.3g} from its structure and no subgroup's is within "
                                    f"{SYMMETRY_RESIDUAL_MAX:g}]")


def added_mass_from_solution(solution: PotentialSolution, rho: float) -> AddedMassResult:
    """The :class:`AddedMassResult` of solved radiation problems (any solver that fills a
    :class:`PotentialSolution`), for a fluid of density ``rho`` (kg/m^3).

    ``JJ = -rho sum_k phi_i(k) n_j(k) A_k`` about ``solution.point``; the tensor is its
    symmetric part, the raw matrix and its asymmetry are kept as diagnostics.
    """
    if not (isinstance(rho, (int, float, np.floating, np.integer)) and not isinstance(rho, bool)
            and math.isfinite(rho) and rho > 0):
        raise ValueError(f"rho must be a positive finite density in kg/m^3 (sea water 1025, fresh water 1000), got {rho!r}.")
    sol = solution
    p = np.asarray(sol.point, dtype=float)
    raw = tensor_from_potentials(sol.potentials, sol.neumann, sol.geometry.areas, float(rho))
    tensor = SpatialInertia(0.5 * (raw + raw.T), p, float(rho), "fluid (BEM)")
    scale = np.abs(raw).max() or 1.0
    return AddedMassResult(
        tensor=tensor,
        raw_matrix=raw,
        potentials=sol.potentials,
        point=p,
        rho=float(rho),
        panels=sol.geometry.n_panels,
        method=sol.method,
        asymmetry=float(np.abs(raw - raw.T).max() / scale),
        min_eigenvalue=float(tensor.eigenvalues()[0]),
        time_assembly_s=sol.time_assembly_s,
        time_solve_s=sol.time_solve_s,
        iterations=sol.iterations,
        solution=sol,
    )
