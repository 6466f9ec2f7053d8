"""Several bodies moving independently: the 6N x 6N added-mass tensor with its coupling blocks.

Depends on: numpy, scipy, bem.operators, bem.solver, bem.boundaries, kirchhoff.

N closed bodies in one fluid (unbounded, or beside the planes of a
:class:`bem.boundaries.Boundary`), each with its own six modes about its own
reference point O_b. The unknown potential lives on the union of their
surfaces; the integral equation of :mod:`bem.operators` holds on that union
(the solid angle of a closed body seen from outside is zero, so every row of
``1/2 I - D`` still sums to 1). Mode i of body b has the Neumann data
``n_i`` (``(x - O_b) x n`` for the rotations, ``n`` for the translations) on
body b and 0 on every other body: 6N right-hand sides, one factorisation.
The kinetic energy ``T = 1/2 sum_bc Omega_b^T JJ_bc Omega_c`` gives

    JJ[(b, i), (c, j)] = -rho integral_(body c) phi_(b, i) n_j dS,

a symmetric positive semi-definite 6N x 6N tensor (Green's reciprocity), in
the order body 1 (omega_1, v_1), body 2 (omega_2, v_2), ... (seed order per
body, common axes: the axes the meshes are given in). The diagonal block
JJ_bb is body b's tensor in the presence of the others at rest; JJ_bc
(b != c) the coupling: the impulse on b per unit motion of c.

Moving body b's reference point (eq. 2.17 on its side only):
``JJ_bc(A_b, A_c) = X_b^T JJ_bc X_c`` with ``X_b = Ad(1, A_b - O_b)``. All the
bodies moving together as one rigid body with the twist Omega about a point P
give ``JJ_rigid = sum_bc X_b^T JJ_bc X_c`` with X_b = Ad(1, P - O_b): the
rigid assembly's 6x6 tensor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from bem.boundaries import Boundary, Plane, boundary_for, image_terms, mesh_of
from bem.dense import DENSE_METHODS, matrix_dtype, solve_operator
from bem.operators import (
    DEFAULT_RULE,
    DenseOperator,
    QuadratureRule,
    assemble_direct,
    check_closed_surface,
    single_layer_operator,
)
from bem.panels import Panels, volume_centroid
from kirchhoff.errors import KbemError
from kirchhoff.inertia import SpatialInertia
from kirchhoff.se3 import Ad

__all__ = ["MultiBodyError", "MultiBodyResult", "added_mass_bodies"]


class MultiBodyError(KbemError, ValueError):
    """Bodies that cannot be solved together (overlapping, fewer than two, bad names or points)."""


@dataclass(frozen=True)
class MultiBodyResult:
    """The 6N x 6N fluid tensor of N bodies moving independently.

    Attributes
    ----------
    matrix : (6N, 6N) symmetric part of the integrated tensor, order body 1 (omega, v), body 2 (omega, v), ...;
        block (b, c) rows: body b's (moment about O_b, force), columns: body c's (omega, v) about O_c.
        Units per block as a 6x6 (kg m^2, kg m, kg).
    raw_matrix : (6N, 6N) as integrated, before symmetrising.
    names : body names, in order.
    points : (N, 3) reference point O_b of each body, m, common axes.
    rho : kg/m^3.
    panels : (N,) panels per body.
    asymmetry : max |raw - raw^T| / max |raw| (discretisation error).
    min_eigenvalue : smallest eigenvalue of ``matrix`` (>= 0 expected; mixed units).
    boundary : the plane boundary, or None (unbounded fluid).
    time_assembly_s, time_solve_s : s.
    """

    matrix: np.ndarray
    raw_matrix: np.ndarray
    names: tuple
    points: np.ndarray
    rho: float
    panels: np.ndarray
    asymmetry: float
    min_eigenvalue: float
    boundary: Boundary | None
    time_assembly_s: float
    time_solve_s: float

    def __post_init__(self):
        for name in ("matrix", "raw_matrix", "points", "panels"):
            a = np.array(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n_bodies(self) -> int:
        return len(self.names)

    def _index(self, body) -> int:
        if isinstance(body, str):
            if body not in self.names:
                raise MultiBodyError(f"No body named {body!r}; the bodies are {', '.join(self.names)}.")
            return self.names.index(body)
        b = int(body)
        if not 0 <= b < self.n_bodies:
            raise MultiBodyError(f"Body index {body} out of range 0..{self.n_bodies - 1}.")
        return b

    def block(self, b, c) -> np.ndarray:
        """The 6x6 block JJ_bc (by index or name): rows body b about O_b, columns body c about O_c."""
        i, j = self._index(b), self._index(c)
        return self.matrix[6 * i:6 * i + 6, 6 * j:6 * j + 6].copy()

    def body_tensor(self, b) -> SpatialInertia:
        """Body b's own tensor JJ_bb (the others at rest) about O_b."""
        i = self._index(b)
        return SpatialInertia(self.block(i, i), self.points[i], self.rho, f"fluid (BEM, {self.names[i]}, others at rest)")

    def about(self, points) -> MultiBodyResult:
        """The same tensor about other reference points (N, 3), eq. 2.17 on each side of every block."""
        P = np.asarray(points, dtype=float)
        if P.shape != self.points.shape:
            raise MultiBodyError(f"Expected {self.n_bodies} points of shape {self.points.shape}, got {P.shape}.")
        X = scipy.linalg.block_diag(*[Ad(np.eye(3), P[b] - self.points[b]) for b in range(self.n_bodies)])
        m, raw = X.T @ self.matrix @ X, X.T @ self.raw_matrix @ X
        return MultiBodyResult(m, raw, self.names, P, self.rho, self.panels, self.asymmetry,
                               float(np.linalg.eigvalsh(m)[0]), self.boundary, self.time_assembly_s, self.time_solve_s)

    def rigid_assembly(self, point) -> SpatialInertia:
        """The 6x6 tensor of all bodies moving together as one rigid body, about ``point`` (m)."""
        p = np.asarray(point, dtype=float)
        X = np.vstack([Ad(np.eye(3), p - self.points[b]) for b in range(self.n_bodies)])
        return SpatialInertia(X.T @ self.matrix @ X, p, self.rho, "fluid (BEM, bodies moving together)")

    def as_dict(self) -> dict:
        """JSON-ready: every body's block and every coupling, with names (seed order per body, SI units)."""
        blocks = {}
        for b in range(self.n_bodies):
            for c in range(self.n_bodies):
                blocks[f"{self.names[b]}|{self.names[c]}"] = self.block(b, c).tolist()
        return {
            "order": "per body seed (omega, v): body 1 p q r u v w, body 2 p q r u v w, ...; block 'b|c' rows body b, "
                     "columns body c",
            "bodies": [{"name": n, "point": self.points[b].tolist(), "panels": int(self.panels[b])}
                       for b, n in enumerate(self.names)],
            "rho": self.rho,
            "matrix": self.matrix.tolist(),
            "raw_matrix": self.raw_matrix.tolist(),
            "blocks": blocks,
            "asymmetry": self.asymmetry,
            "min_eigenvalue": self.min_eigenvalue,
            "boundary": None if self.boundary is None else self.boundary.as_dict(),
        }


def _modes(centroids, normals, point) -> np.ndarray:
    r = centroids - point
    return np.hstack([np.cross(r, normals), normals])


def added_mass_bodies(bodies, rho: float = 1025.0, points=None, names=None, boundary=None,
                      tol: float | None = None, rule: QuadratureRule = DEFAULT_RULE,
                      method: str = "auto") -> MultiBodyResult:
    """The 6N x 6N fluid tensor of N >= 2 closed bodies moving independently (module docstring).

    Parameters
    ----------
    bodies : list of ``hulls.Hull`` or ``(vertices (n, 3) m, faces (m, 3))``, all in one frame (common axes).
    rho : fluid density, kg/m^3.
    points : (N, 3) reference points O_b (m), or None for each body's volume centroid.
    names : N names (default "body1", "body2", ... or the hulls' names).
    boundary : None (unbounded fluid), a plane spec such as "seabed:z=-12", a
        :class:`bem.boundaries.Plane`, a list of them, or a :class:`bem.boundaries.Boundary`
        (planes with images of all the bodies).
    tol : truncation of an image series (two parallel planes), default bem.boundaries.DEFAULT_IMAGE_TOL.
    method : the dense solve of the union's system (:func:`bem.dense.solve_operator`): "auto" (LU up to
        DIRECT_MAX_PANELS panels in all, GMRES above), "direct" or "gmres". The symmetric solver does not
        take several bodies (a symmetry may swap bodies, which the per-body modes do not fold on).
    """
    if method not in DENSE_METHODS:
        raise MultiBodyError(f"Unknown method {method!r} for several bodies; expected one of "
                             f"{', '.join(map(repr, DENSE_METHODS))}.")
    bodies = list(bodies)
    if len(bodies) < 2:
        raise MultiBodyError(f"Several bodies need at least two meshes, got {len(bodies)}; "
                             "one body is bem.added_mass.")
    if not (isinstance(rho, (int, float, np.floating)) and np.isfinite(rho) and rho > 0):
        raise MultiBodyError(f"rho must be a positive density in kg/m^3, got {rho!r}.")
    meshes = [mesh_of(b) for b in bodies]
    if names is None:
        names = [getattr(b, "name", None) or f"body{k + 1}" for k, b in enumerate(bodies)]
        if len(set(names)) != len(names):
            names = [f"{n}#{k + 1}" for k, n in enumerate(names)]
    names = tuple(str(n) for n in names)
    if len(names) != len(bodies) or len(set(names)) != len(names):
        raise MultiBodyError(f"Expected {len(bodies)} distinct body names, got {list(names)}.")
    geoms = [Panels.from_mesh(v, f) for v, f, _ in meshes]
    if points is None:
        P = np.array([c if c is not None else volume_centroid(v, f) for v, f, c in meshes], dtype=float)
    else:
        P = np.asarray(points, dtype=float)
        if P.shape != (len(bodies), 3) or not np.all(np.isfinite(P)):
            raise MultiBodyError(f"Expected points of shape ({len(bodies)}, 3) in m, got {P.shape}.")
    _check_apart(geoms, names)
    counts = np.array([g.n_panels for g in geoms])
    starts = np.concatenate([[0], np.cumsum(counts)])
    verts = np.vstack([np.asarray(v, dtype=float) for v, _, _ in meshes])
    offsets = np.cumsum([0] + [np.asarray(v).shape[0] for v, _, _ in meshes])
    faces = np.vstack([np.asarray(f, dtype=np.int64) + offsets[k] for k, (_, f, _) in enumerate(meshes)])
    union = Panels.from_mesh(verts, faces)
    n, nb = union.n_panels, len(bodies)
    Q = np.zeros((n, 6 * nb))
    for b in range(nb):
        s = slice(starts[b], starts[b + 1])
        Q[s, 6 * b:6 * b + 6] = _modes(union.centroids[s], union.normals[s], P[b])
    if boundary is not None and not isinstance(boundary, Boundary):
        from bem.boundaries import DEFAULT_IMAGE_TOL

        items = [boundary] if isinstance(boundary, (str, Plane)) else list(boundary)
        boundary = boundary_for(items, verts, DEFAULT_IMAGE_TOL if tol is None else tol)
    t0 = time.perf_counter()
    # stored as the dense solve stores it (float32 for GMRES from 4000 panels, bem.dense.matrix_dtype)
    matrix, rhs0, row_sums = assemble_direct(union, np.ascontiguousarray(Q[:, :6]), rule=rule, return_row_sums=True,
                                             dtype=matrix_dtype(n, method))
    check_closed_surface(row_sums)
    rhs = np.empty((n, 6 * nb))
    rhs[:, :6] = rhs0
    for b in range(1, nb):
        s = slice(starts[b], starts[b + 1])
        own = np.full(n, -1, dtype=np.int64)
        own[s] = np.arange(counts[b])
        S_b = single_layer_operator(geoms[b], points=union.centroids, self_index=own, rule=rule)
        rhs[:, 6 * b:6 * b + 6] = -S_b @ Q[s, 6 * b:6 * b + 6]
    if boundary is not None:
        parts = [(slice(starts[b], starts[b + 1]), slice(6 * b, 6 * b + 6)) for b in range(nb)]
        dm, dr = image_terms(verts, faces, union, boundary, Q, rule, parts, dtype=matrix.dtype)
        matrix += dm
        rhs += dr
    t1 = time.perf_counter()
    phi, _, _, _ = solve_operator(DenseOperator(matrix), rhs, method, centroids=union.centroids)
    t2 = time.perf_counter()
    if not np.all(np.isfinite(phi)):
        raise MultiBodyError("The potentials hold NaN/inf: the system of the bodies is singular; check that no two "
                             "bodies touch and every mesh is closed.")
    raw = -float(rho) * phi.T @ (union.areas[:, None] * Q)
    sym = 0.5 * (raw + raw.T)
    scale = np.abs(raw).max() or 1.0
    return MultiBodyResult(sym, raw, names, P, float(rho), counts, float(np.abs(raw - raw.T).max() / scale),
                           float(np.linalg.eigvalsh(sym)[0]), boundary, t1 - t0, t2 - t1)


def _check_apart(geoms, names) -> None:
    """Refuse bodies whose bounding boxes overlap and whose panels come closer than a panel size."""
    from scipy.spatial import cKDTree

    for b in range(len(geoms)):
        for c in range(b + 1, len(geoms)):
            gb, gc = geoms[b], geoms[c]
            lo = np.maximum(gb.tri.reshape(-1, 3).min(0), gc.tri.reshape(-1, 3).min(0))
            hi = np.minimum(gb.tri.reshape(-1, 3).max(0), gc.tri.reshape(-1, 3).max(0))
            if np.any(lo > hi):
                continue
            d, _ = cKDTree(gb.centroids).query(gc.centroids)
            h = np.sqrt(max(gb.radius2.max(), gc.radius2.max()))
            if d.min() < h:
                raise MultiBodyError(
                    f"The bodies {names[b]!r} and {names[c]!r} touch or overlap (panels {d.min():.3g} m apart, less "
                    f"than a panel size {h:.3g} m); separate them, or solve them as one rigid body."
                )
