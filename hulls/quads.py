"""Flat quads split along one diagonal: restoring the mirror symmetry of a triangulation, geometry unchanged.

A CAD export or a body of revolution is made of flat quadrilaterals (a box's
faces, the trapezoids between two rings of a hull), and the exporter cuts
each into two triangles along one of its diagonals. The vertices keep the
body's symmetry; the triangles do not: a mirror that maps the quad onto
itself maps that diagonal onto the other one. The symmetric solver
(bem.symmetric) folds only on the maps that carry panels onto panels, so a
box exported with 12 triangles folds on D2 (order 4) instead of D2h (8), and
the box-and-plate ROV of benchmarks/bench_estimate.py on C2 instead of C2v.

:func:`split_flipped_quads` finds the pairs of coplanar triangles whose union
is a convex quad and whose shared diagonal a symmetry of the vertices maps
onto the quad's other diagonal, and cuts each such quad into four triangles
at the point where its two diagonals cross. That point lies on the flat
quad, so the polyhedron is exactly the user's (volume, area, every surface
integral unchanged) and the four triangles are mapped onto each other by
every symmetry of the quad. A triangle that belongs to two such quads is
left as it is (either choice would break the symmetry again); the set of
quads cut is invariant under the group, so the result is as symmetric as the
vertices wherever only such quads broke it.

Depends on: numpy, scipy.spatial, hulls.mesh, hulls.symmetry, hulls.panel_matching.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .mesh import Hull, validate_hull
from .panel_matching import INVARIANCE_RTOL, panel_permutations
from .symmetry import detect_symmetry_auto

__all__ = ["QuadSplit", "split_flipped_quads", "COPLANAR_SINE"]

#: Two triangles are coplanar when the sine of the angle between their normals is below this
#: (an STL's float32 coordinates tilt a flat face's triangles by ~1e-7).
COPLANAR_SINE = 1e-6
#: The diagonals must cross this far (in fractions of their length) inside the quad: a quad
#: with a corner of nearly 180 degrees is left as it is.
CROSSING_MARGIN = 1e-3


@dataclass(frozen=True)
class QuadSplit:
    """What :func:`split_flipped_quads` did.

    Attributes
    ----------
    hull : the mesh with the quads cut (the input itself when none was: the same polyhedron).
    panels_before : the input's panel count (``hull`` has ``panels_before + 2 quads_split``).
    quads_split : number of quads cut into four triangles.
    panel_order_before, panel_order_after : order of the group of maps (of the vertices'
        symmetry group) that carry every triangle onto a triangle, before and after.
    group_order : order of the vertices' symmetry group (``panel_order_after == group_order``:
        the triangles are as symmetric as the vertices).
    message : one sentence for reports ("" when nothing was done).
    """

    hull: Hull
    panels_before: int
    quads_split: int
    panel_order_before: int
    panel_order_after: int
    group_order: int
    message: str


def _panel_order(V: np.ndarray, F: np.ndarray, group) -> int:
    tri = V[F]
    perms = panel_permutations(tri.mean(axis=1), tri.reshape(-1, 9), group, INVARIANCE_RTOL, strict=False)
    return int(np.count_nonzero(perms[:, 0] >= 0))


def _interior_edges(F: np.ndarray):
    """Per interior edge: its end vertices (a, b) as in the first face, both faces, and their apexes."""
    m = len(F)
    a = F.reshape(-1)
    b = np.roll(F, -1, axis=1).reshape(-1)
    apex = np.roll(F, -2, axis=1).reshape(-1)
    face = np.repeat(np.arange(m), 3)
    key = np.minimum(a, b).astype(np.int64) * (int(F.max()) + 1) + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    key_sorted = key[order]
    first = np.flatnonzero((key_sorted[:-1] == key_sorted[1:])
                           & np.concatenate([[True], key_sorted[1:-1] != key_sorted[:-2]])
                           & np.concatenate([key_sorted[2:] != key_sorted[1:-1], [True]]))
    i, j = order[first], order[first + 1]  # the two half-edges of each edge shared by exactly two faces
    return a[i], b[i], face[i], face[j], apex[i], apex[j]


def split_flipped_quads(hull: Hull, group=None) -> QuadSplit:
    """Cut the flat quads whose diagonal a symmetry flips at their diagonals' crossing (geometry unchanged).

    Parameters
    ----------
    hull : a closed, outward :class:`hulls.Hull`, m.
    group : the symmetry of the vertices (:class:`kirchhoff.symmetry.SymmetryGroup`); default
        detected (:func:`hulls.symmetry.detect_symmetry_auto`).

    Returns a :class:`QuadSplit`; its ``hull`` is the input itself unless cutting made more of the
    group map triangles onto triangles.
    """
    V = np.asarray(hull.vertices, dtype=np.float64)
    F = np.asarray(hull.faces, dtype=np.int64)
    if group is None:
        group = detect_symmetry_auto(V, F)[0]
    before = _panel_order(V, F, group)
    unchanged = QuadSplit(hull, len(F), 0, before, before, group.order, "")
    if before == group.order:
        return unchanged
    a, b, f1, f2, c, d = _interior_edges(F)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    coplanar = np.linalg.norm(np.cross(n[f1], n[f2]), axis=1) < COPLANAR_SINE
    # where the diagonals a-b and c-d cross: A + s (B - A) = C + t (D - C), in the plane
    A, B, C, D = V[a], V[b], V[c], V[d]
    u, w, r = B - A, D - C, C - A
    uu, uw, ww = (u * u).sum(1), (u * w).sum(1), (w * w).sum(1)
    ur, wr = (u * r).sum(1), (w * r).sum(1)
    det = uu * ww - uw * uw
    ok = det > 1e-12 * uu * ww
    s = np.where(ok, (ur * ww - uw * wr) / np.where(ok, det, 1.0), -1.0)
    t = np.where(ok, (uw * ur - uu * wr) / np.where(ok, det, 1.0), -1.0)
    convex = (s > CROSSING_MARGIN) & (s < 1 - CROSSING_MARGIN) & (t > CROSSING_MARGIN) & (t < 1 - CROSSING_MARGIN)
    candidate = coplanar & convex
    if not candidate.any():
        return unchanged
    # flipped: some map of the vertices carries the diagonal {a, b} onto {c, d}
    length = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    tree = cKDTree(V)
    flipped = np.zeros(len(a), dtype=bool)
    for Q in group.elements[1:]:
        dist, vmap = tree.query((V - group.center) @ Q.T + group.center)
        if dist.max() > INVARIANCE_RTOL * length:
            continue
        ga, gb = vmap[a], vmap[b]
        flipped |= candidate & (((ga == c) & (gb == d)) | ((ga == d) & (gb == c)))
    # a face in two flipped quads is left alone (the set stays invariant under the group)
    count = np.bincount(np.concatenate([f1[flipped], f2[flipped]]), minlength=len(F))
    use = flipped & (count[f1] == 1) & (count[f2] == 1)
    k = int(use.sum())
    if k == 0:
        return unchanged
    crossing = A[use] + s[use, None] * u[use]
    p = len(V) + np.arange(k)
    # each triangle (a, b, apex) in its own orientation is cut at p on its edge a-b; in f1 the
    # edge runs a -> b, in f2 b -> a
    new_faces = np.concatenate([
        np.stack([a[use], p, c[use]], axis=1), np.stack([p, b[use], c[use]], axis=1),
        np.stack([b[use], p, d[use]], axis=1), np.stack([p, a[use], d[use]], axis=1)])
    keep = np.ones(len(F), dtype=bool)
    keep[f1[use]] = False
    keep[f2[use]] = False
    V2 = np.vstack([V, crossing])
    F2 = np.vstack([F[keep], new_faces])
    after = _panel_order(V2, F2, group)
    if after <= before:
        return unchanged
    split = validate_hull(V2, F2, name=hull.name)
    message = (f"{k} flat quads cut at their diagonals' crossing ({len(F)} -> {len(F2)} panels, the polyhedron "
               f"unchanged): the panels now follow {after} of the {group.order} symmetries of the vertices "
               f"(were {before})")
    return QuadSplit(split, len(F), k, before, after, group.order, message)
