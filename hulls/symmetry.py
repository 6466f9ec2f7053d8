"""Symmetry of a triangulated hull: detection from the mesh, or a user declaration.

`detect_symmetry` finds the mirror planes, k-fold rotation axes, inversion and
rotoreflections that map a closed triangle mesh onto itself about its volume
centroid (or a given centre) and returns them as a
:class:`kirchhoff.symmetry.SymmetryGroup`, ready to symmetrise a raw BEM tensor
with ``group.project`` (eq. 2.19).

How a candidate map Q is accepted (all tolerances scale with the hull):

1. it must preserve the surface second-moment tensor
   ``S = int (x - c)(x - c)^T dA`` (exact for any triangulation of the same
   flat faces), which also prunes the candidates cheaply;
2. it must map the vertex set onto itself: every mapped vertex within ``tol``
   of a vertex, and the same for the inverse map, with ``tol = rtol *``
   (bounding-box diagonal) or an absolute ``atol`` in m for CAD meshes whose
   nodes are symmetric only to a looser tolerance.

Only the vertex set is compared, not the connectivity: a box or a prism whose
flat quads are split along "the wrong" diagonal is still detected with its
geometric symmetry, which is what the potential flow sees.

Where candidates come from (so that nothing is missed):

- a rotation axis of a closed surface around c meets the surface in a point
  the rotation fixes, which is a vertex, an edge midpoint or a face centroid;
  so the axis candidates are the directions from c to those points (and the
  principal axes of S), kept only where S allows a rotation;
- a mirror plane maps a vertex v off the plane to a vertex w at the same
  distance from c, with normal along v - w; three reference vertices that are
  not coplanar with c give every mirror.

The order k of an axis is the largest that passes among 2..``max_order`` and,
for the axis singled out by S (two equal transverse moments), among the
divisors of the gcd of the vertex ring sizes around it (so a 64-sided
cylinder gets k = 64). An axis with k > ``max_order``, or one for which
rotations by generic angles also pass (a finely meshed body of revolution at
a CAD tolerance), is reported as axial; for the 6x6 tensor any k >= 3 already
gives the axial structure (see kirchhoff.symmetry).
"""

from __future__ import annotations

import hashlib
import math
import re

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from scipy.spatial import cKDTree

from kirchhoff.se3 import so3_exp
from kirchhoff.symmetry import GroupTooLargeError, SymmetryError, SymmetryGroup

__all__ = ["detect_symmetry", "detect_symmetry_auto", "subgroups", "declared_symmetry", "mesh_symmetry_residual",
           "SymmetrySpecError", "DEFAULT_MAX_ORDER"]

#: Largest k reported as a k-fold axis; above it an axis is called axial.
DEFAULT_MAX_ORDER = 12
#: Rotation angles (rad) that no finite-order axis of a mesh passes: the test for a body of revolution.
_GENERIC_ANGLES = (1.0, 2.399963229728653)  # 1 rad and the golden angle
_SUBSET = 32


class SymmetrySpecError(SymmetryError):
    """A symmetry declaration string that does not follow the grammar of `declared_symmetry`."""


# ----------------------------------------------------------------------------
# input and geometry
# ----------------------------------------------------------------------------
def _mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    V = np.asarray(vertices, dtype=float)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) < 4:
        raise SymmetryError(f"Expected vertices of shape (n, 3) with n >= 4, in m, got shape {np.shape(vertices)}.")
    if not np.all(np.isfinite(V)):
        raise SymmetryError("The vertices hold NaN or inf; clean the mesh (hulls.mesh.validate_hull) first.")
    F = np.asarray(faces)
    if F.ndim != 2 or F.shape[1] != 3 or len(F) < 4:
        raise SymmetryError(f"Expected faces of shape (m, 3) with m >= 4, got shape {np.shape(faces)}.")
    if not np.issubdtype(F.dtype, np.integer):
        raise SymmetryError(f"Expected integer face indices, got dtype {F.dtype}.")
    if F.min() < 0 or F.max() >= len(V):
        raise SymmetryError(
            f"Face indices must lie in [0, {len(V) - 1}] (the vertex count is {len(V)}), "
            f"got the range [{F.min()}, {F.max()}]."
        )
    return V, F.astype(np.int64)


def _volume_centroid(V: np.ndarray, F: np.ndarray, length: float) -> np.ndarray:
    """Centroid of the enclosed volume (divergence theorem over tetrahedra), m."""
    o = V.mean(axis=0)
    a, b, c = (V[F[:, i]] - o for i in range(3))
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    total = vol.sum()
    if abs(total) < 1e-9 * length**3:
        raise SymmetryError(
            f"The mesh encloses no volume (|V| = {abs(total):.3g} m^3 for a size of {length:.3g} m): it is "
            "not closed or its faces are not consistently oriented, so it has no volume centroid. "
            "Repair it (hulls.mesh.validate_hull) or pass center= explicitly."
        )
    return o + (vol[:, None] * (a + b + c)).sum(axis=0) / (4.0 * total)


def _surface_second_moment(V: np.ndarray, F: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``int (x - c)(x - c)^T dA`` over the triangles, m^4 (exact for flat triangles)."""
    a, b, d = (V[F[:, i]] - c for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, d - a), axis=1)
    s = a + b + d
    outer = (np.einsum("fi,fj->fij", a, a) + np.einsum("fi,fj->fij", b, b) + np.einsum("fi,fj->fij", d, d)
             + np.einsum("fi,fj->fij", s, s))
    return np.einsum("f,fij->ij", area / 12.0, outer)


def _canonical(D: np.ndarray) -> np.ndarray:
    """Unit directions with the sign fixed (first clearly non-zero component positive)."""
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    idx = np.argmax(np.abs(D) > 1e-6, axis=1)
    sign = np.sign(D[np.arange(len(D)), idx])
    sign[sign == 0] = 1.0
    return D * sign[:, None]


def _unique_directions(D: np.ndarray, angle: float = 1e-6) -> np.ndarray:
    """Remove directions that repeat another one (either sign) to within about ``angle`` rad.

    Directions are snapped to a grid of spacing ``angle`` after the sign is fixed; two that
    fall into neighbouring cells both survive, which only costs a redundant candidate.
    """
    if len(D) == 0:
        return D.reshape(0, 3)
    D = _canonical(D)
    _, first = np.unique(np.round(D / angle).astype(np.int64), axis=0, return_index=True)
    return D[np.sort(first)]


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return so3_exp(axis * angle)


def _rotations_about_many(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotations (a, q, 3, 3) by each of q angles (rad) about each of a unit axes (Rodrigues)."""
    W = np.zeros((len(axes), 3, 3))
    W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
    W[:, 1, 0], W[:, 2, 0], W[:, 2, 1] = axes[:, 2], -axes[:, 1], axes[:, 0]
    WW = W @ W
    s, c = np.sin(angles)[None, :, None, None], np.cos(angles)[None, :, None, None]
    return np.eye(3) + s * W[:, None] + (1.0 - c) * WW[:, None]


def _reflection(normal: np.ndarray) -> np.ndarray:
    return np.eye(3) - 2.0 * np.outer(normal, normal)


class _Matcher:
    """Tests whether ``x -> c + Q (x - c)`` maps the vertex set onto itself within ``tol``."""

    def __init__(self, V: np.ndarray, c: np.ndarray, tol: float, S: np.ndarray, length: float):
        self.P = V - c
        self.tree = cKDTree(self.P)
        self.tol = tol
        self.S = S
        # A displacement tol of the nodes changes S by about |S| * 4 tol / size; be generous, it is a prefilter.
        self.s_tol = max(1e-10, 20.0 * tol / length) * np.abs(S).max()
        order = np.argsort(-np.linalg.norm(self.P, axis=1), kind="stable")
        pick = np.unique(np.linspace(0, len(order) - 1, min(_SUBSET, len(order))).astype(int))
        self.subset = self.P[order[pick]]

    def keeps_moments(self, Q: np.ndarray) -> bool:
        return bool(np.abs(Q @ self.S @ Q.T - self.S).max() <= self.s_tol)

    def quick(self, Q: np.ndarray) -> bool:
        d, _ = self.tree.query(self.subset @ Q.T, distance_upper_bound=self.tol * (1 + 1e-9))
        return bool(np.all(np.isfinite(d)))

    def quick_many(self, Qs: np.ndarray) -> np.ndarray:
        """`quick` for a stack (q, 3, 3) of maps at once (1 point, then 4, then the subset); boolean (q,)."""
        ok = np.ones(len(Qs), dtype=bool)
        for pts in (self.subset[:1], self.subset[:4], self.subset):
            idx = np.flatnonzero(ok)
            if len(idx) == 0:
                break
            mapped = np.einsum("qij,pj->qpi", Qs[idx], pts).reshape(-1, 3)
            d, _ = self.tree.query(mapped, distance_upper_bound=self.tol * (1 + 1e-9))
            ok[idx] = np.all(np.isfinite(d).reshape(len(idx), -1), axis=1)
        return ok

    def full(self, Q: np.ndarray) -> bool:
        """Q maps every vertex within tol of a vertex, and so does its inverse Q^T.

        When the vertices Q maps them to are all distinct, Q is a bijection of the vertex set and
        Q^T maps each vertex back within tol: the second query is needed only where two vertices map
        onto one (a mesh with near-coincident vertices).
        """
        d, idx = self.tree.query(self.P @ Q.T, distance_upper_bound=self.tol * (1 + 1e-9))
        if not np.all(np.isfinite(d)):
            return False
        if np.bincount(idx, minlength=len(self.P)).max() == 1:
            return True
        d, _ = self.tree.query(self.P @ Q, distance_upper_bound=self.tol * (1 + 1e-9))
        return bool(np.all(np.isfinite(d)))

    def maps(self, Q: np.ndarray) -> bool:
        return self.keeps_moments(Q) and self.quick(Q) and self.full(Q)

    def residual(self, Q: np.ndarray) -> float:
        """Largest distance (m) from a mapped vertex to the nearest vertex, both directions."""
        worst = 0.0
        for M in (Q, Q.T):
            d, _ = self.tree.query(self.P @ M.T)
            worst = max(worst, float(d.max()))
        return worst


def _ring_gcd(P: np.ndarray, axis: np.ndarray, tol: float) -> int:
    """gcd of the sizes of the vertex rings (same height and radius) around ``axis``.

    Every orbit of a k-fold rotation off the axis has k points, so k divides every ring size.
    """
    h = P @ axis
    r = np.linalg.norm(P - np.outer(h, axis), axis=1)
    off = r > tol
    if not np.any(off):
        return 1
    pts = np.column_stack([h[off], r[off]])
    pairs = cKDTree(pts).query_pairs(tol, output_type="ndarray")
    n = len(pts)
    graph = scipy.sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) \
        if len(pairs) else scipy.sparse.coo_matrix((n, n))
    _, labels = scipy.sparse.csgraph.connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    return int(np.gcd.reduce(sizes))


def _divisors_descending(n: int) -> list[int]:
    small = [d for d in range(1, int(math.isqrt(n)) + 1) if n % d == 0]
    return sorted(set(small + [n // d for d in small]), reverse=True)


def _reference_vertices(P: np.ndarray, tol: float) -> list[int]:
    """Up to three vertices with rare distances from c that span 3-D (not coplanar with c)."""
    r = np.linalg.norm(P, axis=1)
    rs = np.sort(r)
    counts = np.searchsorted(rs, r + tol, side="right") - np.searchsorted(rs, r - tol, side="left")
    chosen: list[int] = []
    for i in np.lexsort((-r, counts)):
        if r[i] <= tol:
            continue
        trial = np.array([P[j] for j in chosen + [int(i)]])
        if np.linalg.matrix_rank(trial / np.linalg.norm(trial, axis=1, keepdims=True), tol=1e-6) == len(trial):
            chosen.append(int(i))
        if len(chosen) == 3:
            break
    return chosen


# ----------------------------------------------------------------------------
# detection
# ----------------------------------------------------------------------------
def detect_symmetry(vertices, faces, center=None, rtol: float = 1e-6, atol: float | None = None,
                    max_order: int = DEFAULT_MAX_ORDER) -> SymmetryGroup:
    """The symmetry group of a closed triangulated hull.

    Parameters
    ----------
    vertices : (n, 3) float64
        Vertex positions in m (body axes).
    faces : (m, 3) int
        Vertex indices of the triangles.
    center : (3,) float, optional
        The point the symmetries fix, m. Default: the volume centroid of the
        closed mesh (the only point a symmetry of the body can fix).
    rtol : float
        Matching tolerance relative to the bounding-box diagonal (default 1e-6:
        a mesh built symmetric, up to rounding).
    atol : float, optional
        Absolute matching tolerance in m; overrides ``rtol``. Use it for CAD
        meshes whose nodes are symmetric only to the modelling accuracy.
    max_order : int
        Largest k reported as a k-fold axis (default 12); a higher order is axial.

    Returns
    -------
    SymmetryGroup
        About ``center``, named (e.g. ``"D2h"``, ``"C∞v"``) and described.
    """
    V, F = _mesh(vertices, faces)
    length = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    if atol is not None:
        tol = float(atol)
        if not np.isfinite(tol) or tol <= 0:
            raise SymmetryError(f"atol must be a positive length in m, got {atol!r}.")
    else:
        if not np.isfinite(rtol) or not 0 < rtol < 0.1:
            raise SymmetryError(f"rtol must lie in (0, 0.1) (a fraction of the hull size), got {rtol!r}.")
        tol = rtol * length
    if isinstance(max_order, bool) or not isinstance(max_order, (int, np.integer)) or max_order < 2:
        raise SymmetryError(f"max_order must be an integer >= 2, got {max_order!r}.")
    if center is None:
        c = _volume_centroid(V, F, length)
    else:
        c = np.asarray(center, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise SymmetryError(f"Expected center to be a finite point of shape (3,) in m, got {center!r}.")

    S = _surface_second_moment(V, F, c)
    m = _Matcher(V, c, tol, S, length)
    P = m.P
    lam, vec = np.linalg.eigh(S)
    s_tol = m.s_tol
    degenerate = [abs(lam[1] - lam[0]) <= s_tol, abs(lam[2] - lam[1]) <= s_tol]
    # Directions closer than this angle (rad) are the same axis: a node error tol tilts an axis by ~tol/size.
    ang = max(1e-7, 10.0 * tol / length)
    unique_axis = None
    if degenerate[0] != degenerate[1]:
        unique_axis = vec[:, 2] if degenerate[0] else vec[:, 0]

    # -- candidate axes ------------------------------------------------------
    edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    points = np.concatenate([P, 0.5 * (P[edges[:, 0]] + P[edges[:, 1]]),
                             (P[F[:, 0]] + P[F[:, 1]] + P[F[:, 2]]) / 3.0])
    points = points[np.linalg.norm(points, axis=1) > tol]
    dirs = np.concatenate([vec.T, points / np.linalg.norm(points, axis=1, keepdims=True)])
    # A rotation axis is an eigenvector of S (C2) or S is axial about it (k >= 3).
    Sd = dirs @ S
    along = np.einsum("ij,ij->i", Sd, dirs)
    off_axis = np.linalg.norm(Sd - along[:, None] * dirs, axis=1)
    axes = _unique_directions(dirs[off_axis <= s_tol], ang)

    rotations: list[tuple[np.ndarray, int]] = []  # (axis, largest order k)
    rotoreflections: list[np.ndarray] = []
    axial_axes: list[np.ndarray] = []
    ks = np.arange(2, max_order + 1)
    # The quick test of every (axis, order) pair at once, in chunks: an isotropic S (a sphere) makes every
    # vertex, edge and face direction a candidate, thousands of axes, and a Python loop over them was slow.
    passes = np.zeros((len(axes), len(ks)), dtype=bool)
    for lo in range(0, len(axes), 2048):
        turns = _rotations_about_many(axes[lo:lo + 2048], 2 * np.pi / ks)
        passes[lo:lo + 2048] = m.quick_many(turns.reshape(-1, 3, 3)).reshape(-1, len(ks))
    if unique_axis is not None:
        is_unique_all = np.linalg.norm(np.cross(axes, unique_axis), axis=1) < ang
    else:
        is_unique_all = np.zeros(len(axes), dtype=bool)
    candidates = np.flatnonzero(passes.any(axis=1) | is_unique_all)
    for a, quick_orders, is_unique in zip(axes[candidates], passes[candidates], is_unique_all[candidates]):
        orders = [int(k) for k in ks[quick_orders]]
        if is_unique:
            # Orders above max_order: the largest divisor of the ring-size gcd that passes.
            for k in _divisors_descending(_ring_gcd(P, a, tol)):
                if k > max_order and m.quick(_rotation(a, 2 * np.pi / k)):
                    orders.append(k)
                    break
        passing = [k for k in sorted(set(orders), reverse=True) if m.maps(_rotation(a, 2 * np.pi / k))]
        generic = is_unique and all(m.maps(_rotation(a, t)) for t in _GENERIC_ANGLES)
        if is_unique and (generic or (passing and passing[0] > max_order)):
            axial_axes.append(a)
            continue
        if not passing:
            continue
        K = passing[0]
        rotations.append((a, K))
        rotations += [(a, k) for k in passing[1:] if K % k]  # e.g. 4 and 6 pass: closure makes 12, verified below
        Sk = _rotation(a, np.pi / K) @ _reflection(a)  # rotoreflection S_2K about the same axis
        if m.maps(Sk):
            rotoreflections.append(Sk)

    # -- candidate mirror normals -------------------------------------------
    normals = [vec.T]
    r = np.linalg.norm(P, axis=1)
    for i in _reference_vertices(P, tol):
        same = np.abs(r - r[i]) <= tol
        diff = P[i] - P[same]
        diff = diff[np.linalg.norm(diff, axis=1) > tol]
        if len(diff):
            normals.append(diff / np.linalg.norm(diff, axis=1, keepdims=True))
    normals = np.concatenate(normals)
    Sn = normals @ S
    along = np.einsum("ij,ij->i", Sn, normals)
    normals = _unique_directions(normals[np.linalg.norm(Sn - along[:, None] * normals, axis=1) <= s_tol], ang)
    reflections = np.eye(3) - 2.0 * np.einsum("ni,nj->nij", normals, normals)
    maybe = m.quick_many(reflections) if len(normals) else np.zeros(0, dtype=bool)
    mirrors = [n for n, Q in zip(normals[maybe], reflections[maybe]) if m.maps(Q)]

    inversion = m.maps(-np.eye(3))

    # -- assemble -------------------------------------------------------------
    if axial_axes:
        a = axial_axes[0]
        # Under SO(2) about a, all mirrors through a are one class, and so are the half turns across a;
        # one of each, with the mirror across a and the inversion, generates the whole group.
        through = [n for n in mirrors if abs(n @ a) < ang]
        across = [n for n in mirrors if np.linalg.norm(np.cross(n, a)) < ang]
        half_turns = [b for b, _ in rotations if abs(b @ a) < ang]
        generators = [_rotation(a, 2 * np.pi / 4)] + [_rotation(b, np.pi) for b in half_turns[:1]]
        generators += [_reflection(n) for n in through[:1] + across[:1]]
    else:
        generators = [_rotation(b, 2 * np.pi / k) for b, k in rotations] + rotoreflections
        generators += [_reflection(n) for n in mirrors]
    if inversion:
        generators.append(-np.eye(3))
    try:
        # Maps found at a loose tolerance are approximate: close and polish them to the nearest exact group.
        group_atol = float(np.clip(20.0 * tol / length, 1e-8, 0.02))
        group = SymmetryGroup.from_generators(generators, c, axial_axes=axial_axes[:1], atol=group_atol)
    except GroupTooLargeError as exc:
        raise SymmetryError(
            "The symmetries found at this tolerance are inconsistent (together they generate no finite "
            f"group): tol = {tol:.3g} m is probably too loose for this mesh. Lower rtol/atol. ({exc})"
        ) from exc
    if not axial_axes:
        m.tol = 2.0 * tol  # the polished maps may differ from the measured ones by about the tolerance
        for Q in group.elements:
            if not m.full(Q):
                raise SymmetryError(
                    f"The symmetries found at tol = {tol:.3g} m compose to a map that does not map the mesh "
                    "onto itself: the tolerance is too loose for this mesh. Lower rtol/atol."
                )
    return group


def detect_symmetry_auto(vertices, faces, center=None, rtol: float = 1e-6,
                         max_order: int = DEFAULT_MAX_ORDER) -> tuple[SymmetryGroup, str]:
    """`detect_symmetry` for ``symmetry="auto"``: never raises for the mesh's sake.

    If the maps found at ``rtol`` are inconsistent (they generate no finite group, or compose
    to a map the mesh lacks), detection is repeated at ``rtol / 100`` and ``rtol / 10000``,
    and finally the identity (no symmetry) is used. Returns ``(group, note)``; the note says
    what fell back and why ("" when the first detection stood). Invalid arguments (a bad
    ``rtol``) and meshes that are not arrays still raise.
    """
    key = _detection_key(vertices, faces, center, rtol, max_order)
    if key is not None and key in _AUTO_DETECTIONS:
        return _AUTO_DETECTIONS[key]
    found = _detect_symmetry_auto(vertices, faces, center, rtol, max_order)
    if key is not None:
        while len(_AUTO_DETECTIONS) >= _AUTO_DETECTIONS_KEPT:
            _AUTO_DETECTIONS.pop(next(iter(_AUTO_DETECTIONS)))
        _AUTO_DETECTIONS[key] = found
    return found


#: The last few results of :func:`detect_symmetry_auto`, by a digest of the mesh's bytes: a ladder of
#: refinements (bem.convergence) plans each level's solve and then solves it, and both detect the
#: symmetry (2-3 s on a 120k-panel level); SymmetryGroup is immutable, so the result is shared.
_AUTO_DETECTIONS: dict = {}
_AUTO_DETECTIONS_KEPT = 4


def _detection_key(vertices, faces, center, rtol, max_order):
    """A digest of the detection's inputs, or None where they are not plain arrays (no caching)."""
    try:
        V = np.ascontiguousarray(vertices, dtype=np.float64)
        F = np.ascontiguousarray(faces, dtype=np.int64)
        c = None if center is None else tuple(np.asarray(center, dtype=np.float64).reshape(3).tolist())
        settings = (float(rtol), int(max_order))
    except (TypeError, ValueError):
        return None
    digest = hashlib.blake2b(V.tobytes(), digest_size=16)
    digest.update(F.tobytes())
    return V.shape, F.shape, digest.hexdigest(), c, settings


def _detect_symmetry_auto(vertices, faces, center, rtol, max_order) -> tuple[SymmetryGroup, str]:
    reasons = []
    for factor in (1.0, 1e-2, 1e-4):
        try:
            group = detect_symmetry(vertices, faces, center=center, rtol=rtol * factor, max_order=max_order)
        except GroupTooLargeError as exc:
            reasons.append(f"rtol {rtol * factor:.0e}: {exc}")
            continue
        except SymmetryError as exc:
            if "tolerance" not in str(exc):
                raise
            reasons.append(f"rtol {rtol * factor:.0e}: {exc}")
            continue
        note = "" if factor == 1.0 else (f"detected at the tighter tolerance rtol = {rtol * factor:.0e} "
                                         f"(at rtol = {rtol:.0e} the maps found were inconsistent)")
        return group, note
    V, F = _mesh(vertices, faces)
    length = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    c = _volume_centroid(V, F, length) if center is None else np.asarray(center, dtype=float)
    return SymmetryGroup.identity(c), "no consistent symmetry found (" + "; ".join(reasons) + ")"


def _representative_elements(E: np.ndarray, keep: int = 16) -> np.ndarray:
    """The elements that generate the subgroups worth trying, for a large group (e.g. D32h, 128 maps).

    Vehicles are drawn in body axes, so their symmetry elements lie along x, y, z: the
    elements whose axis (rotation axis, mirror normal, rotoreflection axis) is a
    coordinate axis are kept, with one turn per axis and kind, a quarter turn where there is
    one (for the 6x6 tensor any k >= 3 about one axis imposes the same structure, so C4
    stands for C32); the inversion is kept.
    Without such elements the first ``keep`` elements are used.
    """
    chosen, best = [], {}
    for Q in E:
        det = np.linalg.det(Q)
        R = Q * np.sign(det)  # the proper rotation: a mirror becomes the half turn about its normal
        angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
        if angle < 1e-9:  # the inversion (R = I)
            chosen.append(Q)
            continue
        w, vec = np.linalg.eigh(R + R.T)  # the axis is the eigenvector of eigenvalue 2 (of R + R^T)
        axis = vec[:, np.argmax(w)]
        k = int(np.argmax(np.abs(axis)))
        if abs(abs(axis[k]) - 1.0) > 1e-9:
            continue
        kind = (k, det > 0, abs(angle - np.pi) < 1e-9)
        # a quarter turn if there is one (the axial structure at the smallest order), else the nearest
        if kind not in best or abs(angle - np.pi / 2) < abs(best[kind][0] - np.pi / 2):
            best[kind] = (angle, Q)
    chosen += [Q for _, Q in best.values()]
    if len(E) and not chosen:
        return E[:keep]
    return np.array(chosen).reshape(-1, 3, 3)


def subgroups(group: SymmetryGroup, limit: int = 150) -> list[SymmetryGroup]:
    """Proper subgroups of ``group`` other than the identity, largest order first.

    Those generated by one or two of its representative elements (`_representative_elements`:
    the maps about the body axes x, y, z), and those extended by one more element (D2h = three mirrors needs three generators): for
    the 6x6 tensor this covers the structures a vehicle's subgroup imposes (a mirror, a
    k-fold axis, a rotation with a mirror, two or three mirrors, ...). At most ``limit``
    generator sets are tried (single elements first), which bounds the cost for large groups
    such as Ih. Used by the ``symmetry="auto"`` fallback: when the BEM tensor is too far from
    the structure of the detected group (a triangulation less symmetric than its vertices),
    the largest subgroup it does follow is used instead.
    """
    E = _representative_elements(group.elements[1:])
    seen: set[bytes] = set()
    out: list[SymmetryGroup] = []

    def add(generators) -> None:
        try:
            # a proper subgroup has at most half the elements (Lagrange): closing stops there
            g = SymmetryGroup.from_generators(generators, group.center, max_order=max(group.order // 2, 1))
        except SymmetryError:
            return
        flat = np.round(g.elements.reshape(len(g.elements), 9), 6) + 0.0  # + 0.0: no -0.0
        key = flat[np.lexsort(flat.T[::-1])].tobytes()
        if key not in seen:
            seen.add(key)
            out.append(g)

    combos = [(i,) for i in range(len(E))] + [(i, j) for i in range(len(E)) for j in range(i + 1, len(E))]
    for combo in combos[:limit]:
        add([E[k] for k in combo])
    # extensions by one element, of the groups that can still grow, those with most mirrors first
    growable = sorted((h for h in out if 2 * h.order < group.order), key=lambda h: (-h.order, -int(np.sum(np.linalg.det(h.elements) < 0))))
    budget = limit
    for h in growable:
        for e in E:
            if budget <= 0:
                break
            if not h.contains(e):
                budget -= 1
                add([*h.elements[1:], e])
    out.sort(key=lambda g: -g.order)
    return out


def mesh_symmetry_residual(vertices, faces, group: SymmetryGroup) -> float:
    """Largest distance (m) between a vertex mapped by an element of ``group`` and the nearest vertex.

    Zero (up to rounding) for a mesh that has the symmetry exactly. For an
    axial group, the finite representative rotations are checked, which a
    mesh of revolution with n sections only passes if 4 divides n.
    """
    V, F = _mesh(vertices, faces)
    if not isinstance(group, SymmetryGroup):
        raise SymmetryError(f"Expected a SymmetryGroup, got {type(group).__name__}.")
    m = _Matcher(V, group.center, 0.0, np.eye(3), 1.0)
    return max(m.residual(Q) for Q in group.elements)


# ----------------------------------------------------------------------------
# declaration
# ----------------------------------------------------------------------------
_PLANES = {"xy": 2, "yx": 2, "xz": 1, "zx": 1, "yz": 0, "zy": 0}
_AXES = {"x": 0, "y": 1, "z": 2}
_ROTATION = re.compile(r"^c(\d+):([xyz])$")
_AXIAL = re.compile(r"^(?:axial|cinf|c∞):([xyz])$")
_GRAMMAR = (
    "expected 'none', or tokens joined by ',' or '+': a mirror plane 'xy', 'xz' or 'yz' (the plane "
    "containing those two axes), a k-fold rotation 'cK:x' / 'cK:y' / 'cK:z' (integer K >= 2), an axial "
    "symmetry 'axial:x' (also 'cinf:x'), or the inversion 'i'"
)


def declared_symmetry(spec: str, center=(0.0, 0.0, 0.0)) -> SymmetryGroup:
    """A symmetry group from a user declaration, about ``center`` (m).

    Grammar (case-insensitive, spaces ignored)::

        spec  := "none" | item (("," | "+") item)*
        item  := plane | "c" K ":" axis | ("axial" | "cinf") ":" axis | "i"
        plane := "xy" | "xz" | "yz"      (the mirror plane spanned by two axes; "yx" etc. also accepted)
        axis  := "x" | "y" | "z"

    Examples: ``"none"`` (C1), ``"xz"`` (a port/starboard mirror, normal y),
    ``"xy,xz"`` (C2v about x), ``"c3:x"``, ``"c4:x+xy"`` (C4v about x),
    ``"axial:x+xy+yz"`` (a body of revolution about x with a fore/aft mirror, D∞h).
    Raises :class:`SymmetrySpecError` naming the bad token.
    """
    if not isinstance(spec, str):
        raise SymmetrySpecError(f"A symmetry declaration is a string, got {type(spec).__name__}; {_GRAMMAR}.")
    text = re.sub(r"\s+", "", spec.lower())
    if text in ("none", "c1"):
        return SymmetryGroup.identity(center)
    if not text:
        raise SymmetrySpecError(f"Empty symmetry declaration {spec!r}: {_GRAMMAR}.")
    groups = []
    for token in re.split(r"[,+]", text):
        if token in _PLANES:
            normal = np.zeros(3)
            normal[_PLANES[token]] = 1.0
            groups.append(SymmetryGroup.mirror(normal, center))
            continue
        if token == "i":
            groups.append(SymmetryGroup.from_generators([-np.eye(3)], center))
            continue
        axis_match = _ROTATION.match(token) or _AXIAL.match(token)
        if axis_match is None:
            what = "'none' must stand alone" if token == "none" else f"unknown token {token!r}"
            raise SymmetrySpecError(f"In the symmetry declaration {spec!r}: {what}; {_GRAMMAR}.")
        axis = np.zeros(3)
        axis[_AXES[axis_match.groups()[-1]]] = 1.0
        if axis_match.re is _AXIAL:
            groups.append(SymmetryGroup.axial(axis, center))
            continue
        k = int(axis_match.group(1))
        if k < 2:
            raise SymmetrySpecError(
                f"In the symmetry declaration {spec!r}: token {token!r} has K = {k}; a rotation needs K >= 2 "
                "(use 'none' for no symmetry)."
            )
        groups.append(SymmetryGroup.rotation(axis, k, center))
    return SymmetryGroup.combine(*groups)
