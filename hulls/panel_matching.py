"""Which panel a symmetry map sends each panel to: the panel permutations of a symmetric mesh.

A symmetry group detected on the vertex set (:mod:`hulls.symmetry`) says how the
*geometry* maps onto itself; a solver that folds its matrices over the group
(:mod:`bem.symmetric`) needs more: every map must send each panel onto a panel,
vertex onto vertex. :func:`panel_permutations` finds those permutations, or
says which panel breaks one (a face split along the other diagonal, a vertex
moved) so the user knows what to fix.

Depends on: numpy, scipy, kirchhoff.symmetry.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from kirchhoff.errors import KbemError
from kirchhoff.symmetry import SymmetryError, SymmetryGroup, describe_map

__all__ = ["MeshNotInvariantError", "INVARIANCE_RTOL", "panel_permutations", "vertex_permutations"]

#: Default tolerance of the panel-by-panel invariance check, relative to the bounding-box diagonal: the
#: tolerance of hulls.symmetry.detect_symmetry, so that a group it finds is not refused here. An STL stores
#: float32 coordinates (6e-8 relative): a symmetric hull written rotated has mirror vertices that differ by
#: ~1e-7 of its size, which 1e-8 refused (a 5000-panel D2h ellipsoid lost its 8x reduction). A map that is
#: a symmetry to 1e-6 changes the tensor by about that, far below the discretisation error.
INVARIANCE_RTOL = 1e-6
#: Two group elements are the same below this (max entry difference).
_SAME_ELEMENT = 1e-7


class MeshNotInvariantError(KbemError, ValueError):
    """The mesh does not map onto itself panel by panel under a map of the symmetry group."""


def _vertex_miss(tri: np.ndarray, Q: np.ndarray, center: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(N,) the largest distance from a vertex of the image of panel i to the nearest vertex of panel ``idx[i]``, m.

    tri (N, 9) the three vertices of each panel; the image of x is ``center + Q (x - center)``.
    Nine (N,) distance columns, one per (image vertex, target vertex) pair: no (N, 3, 3, 3) temporary.
    """
    target = tri[idx]
    worst = np.zeros(tri.shape[0])
    for a in range(3):
        image = center + (tri[:, 3 * a:3 * a + 3] - center) @ Q.T
        best = None
        for b in range(3):
            d = image - target[:, 3 * b:3 * b + 3]
            d2 = np.einsum("ij,ij->i", d, d)
            best = d2 if best is None else np.minimum(best, d2)
        np.maximum(worst, best, out=worst)
    return np.sqrt(worst)


def _composed(perms: np.ndarray, elements: np.ndarray, done: list[int], Q: np.ndarray) -> np.ndarray | None:
    """The panel map of Q as the composition ``perms[a][perms[b]]`` of two maps already found with
    ``elements[a] @ elements[b] = Q``, or None where no such pair is known."""
    if not done:
        return None
    known = elements[done]
    products = np.einsum("aij,bjk->abik", known, known)
    hit = np.flatnonzero(np.abs(products - Q).reshape(len(done) ** 2, 9).max(axis=1) < _SAME_ELEMENT)
    if hit.size == 0:
        return None
    a, b = divmod(int(hit[0]), len(done))
    return perms[done[a]][perms[done[b]]]


def panel_permutations(centroids: np.ndarray, tri: np.ndarray, group: SymmetryGroup,
                       rtol: float = INVARIANCE_RTOL, strict: bool = True) -> np.ndarray:
    """``perm[g, i]``: the panel onto which element g of ``group`` maps panel i, (|G|, N) int64.

    centroids (N, 3) and tri (N, 9) (the three vertices of each panel) in m, body axes.
    A panel maps onto panel j if its centroid maps within ``tol = rtol * size`` (size the
    bounding-box diagonal, m) of panel j's centroid and each of its three vertices within
    ``tol`` of a vertex of panel j; every element must be a bijection of the panels. With
    ``strict`` a failing element raises :class:`MeshNotInvariantError`; otherwise its row is -1.
    A map that is the product of two maps already found is tried as their composition first (then
    only its centroids are checked: composed vertex maps map vertices onto vertices).
    """
    if not isinstance(group, SymmetryGroup):
        raise TypeError(f"Expected a kirchhoff.symmetry.SymmetryGroup, got {type(group).__name__}; detect one with "
                        "hulls.symmetry.detect_symmetry(vertices, faces) or declare one with "
                        "hulls.symmetry.declared_symmetry('xy,xz').")
    if not (math.isfinite(rtol) and 0.0 < rtol < 1e-2):
        raise SymmetryError(f"rtol must be a small positive fraction of the mesh size (default {INVARIANCE_RTOL:g}), "
                            f"got {rtol!r}.")
    c = np.ascontiguousarray(centroids, dtype=np.float64)
    tri = np.ascontiguousarray(tri, dtype=np.float64)
    n = c.shape[0]
    size = float(np.linalg.norm(np.array([tri[:, k::3].max() - tri[:, k::3].min() for k in range(3)])))
    tol = rtol * size
    c0 = np.asarray(group.center, dtype=np.float64)
    tree = None
    perms = np.empty((group.order, n), dtype=np.int64)
    done: list[int] = []  # elements whose panel map is known (not the identity)
    for e, Q in enumerate(group.elements):
        if np.array_equal(Q, np.eye(3)):  # the identity maps every panel onto itself
            perms[e] = np.arange(n)
            continue
        mapped = c0 + (c - c0) @ Q.T
        idx = _composed(perms, group.elements, done, Q)
        composed = idx is not None
        if idx is not None:
            dist = np.sqrt(((mapped - c[idx]) ** 2).sum(axis=1))
            if dist.max() > tol:
                idx = None
                composed = False
        if idx is None:  # the nearest centroid of each image
            if tree is None:
                tree = cKDTree(c)
            dist, idx = tree.query(mapped)
            idx = idx.astype(np.int64)
        problem = None
        worst = int(np.argmax(dist))
        if dist[worst] > tol:
            problem = (f"panel {worst} (centroid {np.round(c[worst], 6).tolist()} m) maps to a point "
                       f"{dist[worst]:.3g} m from the nearest panel centroid")
        elif composed:  # two vertex-checked panel maps compose to one: only the centroids needed checking
            if np.bincount(idx, minlength=n).max() != 1:
                problem = "two panels map onto the same panel"
        else:
            vdist = _vertex_miss(tri, np.asarray(Q, dtype=np.float64), c0, idx)
            worst = int(np.argmax(vdist))
            if vdist[worst] > tol:
                problem = (f"panel {worst} maps onto the centroid of panel {idx[worst]} but its vertices miss that "
                           f"panel's vertices by {vdist[worst]:.3g} m (the faces are split differently)")
            elif np.bincount(idx, minlength=n).max() != 1:
                problem = "two panels map onto the same panel"
        if problem is not None:
            if strict:
                raise MeshNotInvariantError(
                    f"The mesh is not invariant under the {describe_map(Q)} of the symmetry group "
                    f"{group.name}: {problem}; tolerance {tol:.3g} m ({rtol:g} x the mesh size {size:.3g} m). "
                    "The symmetry-reduced solver needs a mesh that maps onto itself panel by panel: use "
                    "method='direct' (or 'gmres'), declare a smaller group, or build a symmetric mesh "
                    "(e.g. the hulls.generators meshes, or mirror one half of the hull)."
                )
            perms[e] = -1
        else:
            perms[e] = idx
            done.append(e)
    return perms


def vertex_permutations(vertices, faces, group: SymmetryGroup, rtol: float = INVARIANCE_RTOL
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The elements of ``group`` that map the mesh onto itself panel by panel, as vertex permutations.

    vertices (n, 3) in m, faces (m, 3) int. Returns ``(kept, perm)``: the indices (k,) into
    ``group.elements`` of the elements that map every panel onto a panel (by
    :func:`panel_permutations`, tolerance ``rtol`` times the mesh size) and ``perm[j, v]`` (k, n)
    int64, the vertex onto which element ``kept[j]`` maps vertex v. The identity is always kept
    (first). An element whose vertex map is not a bijection that sends every face onto a face is
    dropped: the rest form the group of the triangulation (a subgroup of ``group``).
    """
    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    tri = V[F]
    perms = panel_permutations(tri.mean(axis=1), tri.reshape(-1, 9), group, rtol=rtol, strict=False)
    size = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    tol = rtol * size
    c0 = np.asarray(group.center, dtype=np.float64)
    tree = cKDTree(V)
    face_sets = np.sort(F, axis=1)
    kept, rows = [], []
    for e, Q in enumerate(group.elements):
        if perms[e, 0] < 0:
            continue
        dist, idx = tree.query(c0 + (V - c0) @ np.asarray(Q, dtype=np.float64).T)
        idx = idx.astype(np.int64)
        if dist.max() > tol or np.bincount(idx, minlength=len(V)).max() != 1:
            continue
        if not np.array_equal(np.sort(idx[F], axis=1), face_sets[perms[e]]):
            continue
        kept.append(e)
        rows.append(idx)
    order = sorted(range(len(kept)), key=lambda j: not np.array_equal(rows[j], np.arange(len(V))))
    return np.array([kept[j] for j in order], dtype=np.int64), np.array([rows[j] for j in order]).reshape(-1, len(V))
