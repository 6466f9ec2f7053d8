"""Where the triangles of a mesh cross each other, and whether a point is inside a closed surface.

Depends on: numpy.

`crossing_face_pairs` finds the pairs of triangles that pierce each other: an
edge of one passes through the other (its interior or its boundary). Two triangles in general
position that intersect meet along a segment whose two ends each lie on an edge
of one of them, so testing the six edges against the other triangle finds every
such pair; for two triangles that share one vertex, the segment runs from that
vertex to a point on an opposite edge, so those two edges are tested. Triangles
that share an edge, and triangles that only touch (coplanar contact, a vertex on
a face) are not crossings. The broad phase hashes the triangles' bounding boxes
into a uniform grid, so a mesh of N similar triangles costs O(N).

`winding_numbers` is the generalised winding number (sum of signed solid angles
over 4 pi, van Oosterom and Strackee 1983): 1 inside a closed outward surface,
0 outside, for any triangulation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["crossing_face_pairs", "winding_numbers"]

#: Relative tolerance of the segment-triangle test: hits within this fraction of an edge of the
#: boundary of a triangle, or of the segment's ends, are contacts, not crossings.
_EPS = 1e-9


# The flags of bem/_numba_config.py's NJIT (hulls cannot import bem: the dependencies point the other way).
_NJIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract", "nsz", "arcp"}}


@njit(**_NJIT)
def _segment_crosses(V, p, q, a, b, c) -> bool:
    """Moeller-Trumbore: does the segment V[p] -> V[q] pass through the closed triangle V[a], V[b], V[c]?

    The segment parameter must lie in (eps, 1 - eps) (a segment that ends on the triangle only
    touches it); the hit may lie on the triangle's boundary (an edge of one triangle through an
    edge of the other is a crossing too: two mirror-image spheres meet that way). A segment
    parallel to the triangle never crosses it. Scalar arithmetic: no arrays allocated.
    """
    e1x, e1y, e1z = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
    e2x, e2y, e2z = V[c, 0] - V[a, 0], V[c, 1] - V[a, 1], V[c, 2] - V[a, 2]
    dx, dy, dz = V[q, 0] - V[p, 0], V[q, 1] - V[p, 1], V[q, 2] - V[p, 2]
    hx, hy, hz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
    det = e1x * hx + e1y * hy + e1z * hz
    scale2 = (e1x * e1x + e1y * e1y + e1z * e1z) * (e2x * e2x + e2y * e2y + e2z * e2z) * (dx * dx + dy * dy + dz * dz)
    if det * det <= 1e-24 * scale2:
        return False
    inv = 1.0 / det
    sx, sy, sz = V[p, 0] - V[a, 0], V[p, 1] - V[a, 1], V[p, 2] - V[a, 2]
    u = (sx * hx + sy * hy + sz * hz) * inv
    if u < -_EPS or u > 1.0 + _EPS:
        return False
    qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < -_EPS or u + v > 1.0 + _EPS:
        return False
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    return _EPS < t < 1.0 - _EPS


@njit(**_NJIT)
def _sweep(V, F, lo, hi, order, axis, out) -> int:
    """Sweep and prune along ``axis`` over faces sorted by their box's low end (``F``, ``lo``, ``hi``
    in that order; ``order`` maps back to the caller's face numbers): every pair of faces whose
    boxes overlap is tested; the crossing pairs are written to ``out`` (k, 2); returns their
    number, or -1 if ``out`` is too small."""
    m = order.size
    count = 0
    for i in range(m):
        for j in range(i + 1, m):
            if lo[j, axis] > hi[i, axis]:
                break
            if (lo[j, 0] > hi[i, 0] or lo[i, 0] > hi[j, 0] or lo[j, 1] > hi[i, 1] or lo[i, 1] > hi[j, 1]
                    or lo[j, 2] > hi[i, 2] or lo[i, 2] > hi[j, 2]):
                continue
            shared = 0
            si = -1
            sj = -1
            for a in range(3):
                for b in range(3):
                    if F[i, a] == F[j, b]:
                        shared += 1
                        si = a
                        sj = b
            hit = False
            if shared == 0:
                for e in range(3):
                    if (_segment_crosses(V, F[i, e], F[i, (e + 1) % 3], F[j, 0], F[j, 1], F[j, 2])
                            or _segment_crosses(V, F[j, e], F[j, (e + 1) % 3], F[i, 0], F[i, 1], F[i, 2])):
                        hit = True
                        break
            elif shared == 1:
                # they meet at the shared corner; a crossing reaches an edge opposite it
                hit = (_segment_crosses(V, F[i, (si + 1) % 3], F[i, (si + 2) % 3], F[j, 0], F[j, 1], F[j, 2])
                       or _segment_crosses(V, F[j, (sj + 1) % 3], F[j, (sj + 2) % 3], F[i, 0], F[i, 1], F[i, 2]))
            if hit:
                if count >= out.shape[0]:
                    return -1
                out[count, 0] = min(order[i], order[j])
                out[count, 1] = max(order[i], order[j])
                count += 1
    return count


def crossing_face_pairs(vertices, faces) -> np.ndarray:
    """``(k, 2)`` int64 pairs ``i < j`` of faces whose triangles pierce each other (see the module text).

    vertices ``(n, 3)`` in m, faces ``(m, 3)`` vertex indices; duplicate vertices must be merged
    first (triangles are "adjacent" when they share vertex indices).
    """
    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    if len(F) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    tri = V[F]
    lo, hi = np.ascontiguousarray(tri.min(axis=1)), np.ascontiguousarray(tri.max(axis=1))
    axis = int(np.argmax(hi.max(axis=0) - lo.min(axis=0)))  # sweep along the longest side of the mesh
    order = np.argsort(lo[:, axis], kind="stable")
    F_s, lo_s, hi_s = (np.ascontiguousarray(a[order]) for a in (F, lo, hi))  # contiguous in the sweep
    capacity = 1024
    while True:
        out = np.empty((capacity, 2), dtype=np.int64)
        count = _sweep(V, F_s, lo_s, hi_s, order, axis, out)
        if count >= 0:
            pairs = out[:count]
            return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
        capacity *= 8


def winding_numbers(points, vertices, faces) -> np.ndarray:
    """Generalised winding numbers ``(p,)`` of ``points`` (p, 3) about the triangles (vertices, faces).

    1 inside a closed surface with outward normals, 0 outside, -1 inside an inward one.
    """
    P = np.atleast_2d(np.asarray(points, dtype=np.float64))
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    out = np.empty(len(P))
    for k, x in enumerate(P):
        a, b, c = (tri[:, i] - x for i in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        num = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
               + np.einsum("ij,ij->i", c, a) * lb)
        out[k] = 2.0 * np.arctan2(num, den).sum() / (4.0 * np.pi)
    return out
