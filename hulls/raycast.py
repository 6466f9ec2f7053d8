"""Nearest ray-triangle hits on a bounding-volume hierarchy, and distances to the nearest segment.

:func:`hulls.adapt.local_thickness` casts two rays from every point it measures (4 per face in
:func:`hulls.adapt.fit_panels`) to the first facet they meet. Testing every ray against every
triangle costs O(P m): 20 s on a 20480-panel mesh. Here the triangles are sorted once into a
bounding-volume hierarchy (:func:`build_triangle_bvh`: median splits of the triangle centroids
along the longest axis of their bounds, leaves of at most ``LEAF_SIZE`` triangles, an axis-aligned
box per node), and each ray walks it nearest box first with an explicit stack, skipping the boxes
it enters beyond the nearest hit found so far: O(P log m).

The result is that of the brute force (:func:`brute_force_hits`), bit for bit: the same ray-triangle
test of Moller & Trumbore (1997), "Fast, minimum storage ray/triangle intersection", J. Graphics
Tools 2(1), 21-28, with the same floating-point operations in the same order; the same triangle
skipped per ray (the one it starts on), the same ``eps`` (hits at a ray parameter <= eps ignored);
the nearest hit, and of hits at equal distance the one of the smallest triangle index (what the
brute force's strict ``<`` over ascending indices keeps). The boxes are padded by ``BOX_PAD`` times
the mesh extent, so that no hit the test accepts lies outside the boxes by rounding.

:func:`distance_to_segments` (the distance from face centroids to the nearest sharp edge, for the
edge grading of :func:`hulls.adapt.fit_panels`) searches a k-d tree of points sampled along the
segments for the few segments that can be the nearest, then measures those exactly
(:func:`brute_force_distance_to_segments` is the reference, O(P k)).

Units and frames: every coordinate is in m, in the frame of the mesh (the hull's vertices); ray
parameters are distances along the direction vectors in units of their length (m along unit rays).

Depends on: numpy, scipy (k-d tree), numba (``cache=True``, no fastmath), hulls.errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import chain

import numba
import numpy as np
from scipy.spatial import cKDTree

from .errors import MeshError

__all__ = ["LEAF_SIZE", "TriangleBVH", "brute_force_distance_to_segments", "brute_force_hits", "build_triangle_bvh",
           "default_eps", "distance_to_segments", "nearest_hits"]

#: Most triangles in a leaf of the hierarchy.
LEAF_SIZE = 4
#: Node boxes are grown on every side by this fraction of the mesh extent (largest side of its bounding box):
#: a hit accepted by the triangle test lies in the boxes of its triangle's ancestors despite rounding.
BOX_PAD = 1e-6
#: Default eps of the rays, as a fraction of the mesh extent: a hit closer than that to the ray's origin is the
#: surface the ray starts on (or a neighbour of it at the shared edge), not the opposite wall.
EPS_FRACTION = 1e-9
#: Rays traced per block of the parallel loop (one traversal stack per block).
RAYS_PER_BLOCK = 256
#: Points per block of :func:`distance_to_segments` (bounds the memory of the candidate pairs).
POINTS_PER_BLOCK = 16384


@dataclass(frozen=True, eq=False)
class TriangleBVH:
    """A bounding-volume hierarchy over triangles, in flat arrays (m, in the frame of the triangles).

    Attributes
    ----------
    v0, e1, e2 : (T, 3) float64, per slot (leaf order): the first vertex of the triangle and its
        edges v1 - v0, v2 - v0 (the arrays of the Moller-Trumbore test).
    triangle : (T,) int64, the index of the triangle in the input of each slot.
    box_lo, box_hi : (N, 3) float64, corners of the (padded) axis-aligned box of each node; node 0
        is the root.
    left, right : (N,) int64, the children of each node (-1 for a leaf).
    first, count : (N,) int64, the slots ``first .. first + count - 1`` of a leaf (0, 0 for an
        inner node).
    depth : the depth of the deepest leaf (the root has depth 0).
    extent : the largest side of the triangles' bounding box, m.
    """

    v0: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    triangle: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    left: np.ndarray
    right: np.ndarray
    first: np.ndarray
    count: np.ndarray
    depth: int
    extent: float

    @property
    def n_triangles(self) -> int:
        return len(self.triangle)

    @property
    def n_nodes(self) -> int:
        return len(self.left)


def _as_finite(name: str, value, shape_text: str, trailing: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float64 array of shape (n, *trailing) with finite entries, or a MeshError that says why not."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"{name} must be a {shape_text} array of numbers (m); it could not be read as one: {exc}") from exc
    if array.ndim != 1 + len(trailing) or array.shape[1:] != trailing:
        raise MeshError(f"{name} must be a {shape_text} array (m), got shape {array.shape}.")
    if not np.all(np.isfinite(array)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(array.reshape(len(array), -1)), axis=1)))
        raise MeshError(f"{name} has {bad} rows with NaN or infinite coordinates; every coordinate must be finite.")
    return np.ascontiguousarray(array)


def default_eps(triangles: np.ndarray) -> float:
    """The default eps of the rays, m: ``EPS_FRACTION`` times the largest side of the triangles' bounding box."""
    tri = np.asarray(triangles, dtype=np.float64)
    return EPS_FRACTION * float(np.ptp(tri.reshape(-1, 3), axis=0).max())


@numba.njit(cache=True)
def _sort_slots_by_key(order, start, end, key):  # pragma: no cover - compiled
    """Sort ``order[start:end]`` in place by ``key`` of its entries (stable)."""
    segment = order[start:end].copy()
    perm = np.argsort(key[segment], kind="mergesort")
    for i in range(end - start):
        order[start + i] = segment[perm[i]]


@numba.njit(cache=True)
def _build_kernel(centroid, tri_lo, tri_hi, leaf_size, pad, order,
                  box_lo, box_hi, left, right, first, count):  # pragma: no cover - compiled
    """Median-split hierarchy over the triangles; fills the node arrays, returns (node count, depth).

    ``order`` (T,) starts as 0..T-1 and ends as the triangles in leaf order; the node arrays hold at
    least 2 T - 1 rows. Each node covers a range of ``order``: a leaf if it has at most ``leaf_size``
    triangles, else split at its middle after sorting by the centroid coordinate along the longest
    side of its centroids' bounds.
    """
    n = order.shape[0]
    stack_node = np.empty(128, np.int64)
    stack_start = np.empty(128, np.int64)
    stack_end = np.empty(128, np.int64)
    stack_depth = np.empty(128, np.int64)
    stack_node[0], stack_start[0], stack_end[0], stack_depth[0] = 0, 0, n, 0
    top = 1
    n_nodes = 1
    deepest = 0
    while top > 0:
        top -= 1
        node, start, end, depth = stack_node[top], stack_start[top], stack_end[top], stack_depth[top]
        deepest = max(deepest, depth)
        for k in range(3):
            lo, hi = np.inf, -np.inf
            for i in range(start, end):
                lo = min(lo, tri_lo[order[i], k])
                hi = max(hi, tri_hi[order[i], k])
            box_lo[node, k] = lo - pad
            box_hi[node, k] = hi + pad
        if end - start <= leaf_size:
            left[node], right[node], first[node], count[node] = -1, -1, start, end - start
            continue
        axis, widest = 0, -1.0
        for k in range(3):
            lo, hi = np.inf, -np.inf
            for i in range(start, end):
                lo = min(lo, centroid[order[i], k])
                hi = max(hi, centroid[order[i], k])
            if hi - lo > widest:
                axis, widest = k, hi - lo
        _sort_slots_by_key(order, start, end, centroid[:, axis])
        middle = start + (end - start) // 2
        left[node], right[node], first[node], count[node] = n_nodes, n_nodes + 1, 0, 0
        stack_node[top], stack_start[top], stack_end[top], stack_depth[top] = n_nodes, start, middle, depth + 1
        stack_node[top + 1], stack_start[top + 1], stack_end[top + 1], stack_depth[top + 1] = \
            n_nodes + 1, middle, end, depth + 1
        top += 2
        n_nodes += 2
    return n_nodes, deepest


def build_triangle_bvh(triangles, leaf_size: int = LEAF_SIZE) -> TriangleBVH:
    """The hierarchy of :func:`nearest_hits` over ``triangles`` (T, 3, 3): T triangles, 3 vertices, xyz in m.

    Median splits (each node halves its triangles, so the depth is about log2(T / leaf_size)), leaves
    of at most ``leaf_size`` triangles, node boxes padded by ``BOX_PAD`` times the mesh extent.
    """
    tri = _as_finite("triangles", triangles, "(T, 3, 3)", (3, 3))
    if len(tri) == 0:
        raise MeshError("triangles is empty: a hierarchy needs at least one triangle.")
    if int(leaf_size) != leaf_size or leaf_size < 1:
        raise MeshError(f"leaf_size must be a positive integer, got {leaf_size!r}.")
    n = len(tri)
    extent = float(np.ptp(tri.reshape(-1, 3), axis=0).max())
    order = np.arange(n, dtype=np.int64)
    rows = max(2 * n - 1, 1)
    box_lo, box_hi = np.empty((rows, 3)), np.empty((rows, 3))
    left, right = np.empty(rows, dtype=np.int64), np.empty(rows, dtype=np.int64)
    first, count = np.empty(rows, dtype=np.int64), np.empty(rows, dtype=np.int64)
    n_nodes, depth = _build_kernel(np.ascontiguousarray(tri.mean(axis=1)), np.ascontiguousarray(tri.min(axis=1)),
                                   np.ascontiguousarray(tri.max(axis=1)), int(leaf_size), BOX_PAD * extent, order,
                                   box_lo, box_hi, left, right, first, count)
    # the arrays of the triangle test, computed as the brute force computes them, in leaf order
    v0 = np.ascontiguousarray(tri[:, 0])
    e1 = np.ascontiguousarray(tri[:, 1] - tri[:, 0])
    e2 = np.ascontiguousarray(tri[:, 2] - tri[:, 0])
    return TriangleBVH(v0=v0[order], e1=e1[order], e2=e2[order], triangle=order,
                       box_lo=box_lo[:n_nodes].copy(), box_hi=box_hi[:n_nodes].copy(), left=left[:n_nodes].copy(),
                       right=right[:n_nodes].copy(), first=first[:n_nodes].copy(), count=count[:n_nodes].copy(),
                       depth=int(depth), extent=extent)


@numba.njit(cache=True, error_model="numpy")
def _triangle_hit(ox, oy, oz, dx, dy, dz, v0, e1, e2, s):  # pragma: no cover - compiled
    """Ray parameter of the hit of the ray o + r d on the triangle of slot ``s`` (Moller-Trumbore), -1.0 if none.

    The operations of the brute force in its order, so that both give the same bits.
    """
    ax, ay, az = e1[s, 0], e1[s, 1], e1[s, 2]
    bx, by, bz = e2[s, 0], e2[s, 1], e2[s, 2]
    px, py, pz = dy * bz - dz * by, dz * bx - dx * bz, dx * by - dy * bx
    det = ax * px + ay * py + az * pz
    if abs(det) < 1e-300:
        return -1.0
    inv = 1.0 / det
    tx, ty, tz = ox - v0[s, 0], oy - v0[s, 1], oz - v0[s, 2]
    u = (tx * px + ty * py + tz * pz) * inv
    if u < 0.0 or u > 1.0:
        return -1.0
    qx, qy, qz = ty * az - tz * ay, tz * ax - tx * az, tx * ay - ty * ax
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < 0.0 or u + v > 1.0:
        return -1.0
    return (bx * qx + by * qy + bz * qz) * inv


@numba.njit(cache=True, error_model="numpy")
def _inverse(d):  # pragma: no cover - compiled
    """1 / d for the slab tests, 0.0 for a direction component too small to divide by (parallel to the slabs)."""
    if abs(d) < 1e-300:
        return 0.0
    return 1.0 / d


@numba.njit(cache=True, error_model="numpy")
def _slab(o, inv, lo, hi, near, far):  # pragma: no cover - compiled
    """The interval (near, far) of ray parameters narrowed to the slab lo <= o + r d <= hi of one axis, inv = 1 / d."""
    if inv == 0.0:  # parallel to the slab: inside it for every r, or never
        if o < lo or o > hi:
            return np.inf, -np.inf
        return near, far
    r_lo, r_hi = (lo - o) * inv, (hi - o) * inv
    if r_lo > r_hi:
        r_lo, r_hi = r_hi, r_lo
    return max(near, r_lo), min(far, r_hi)


@numba.njit(cache=True, error_model="numpy")
def _box_entry(ox, oy, oz, ix, iy, iz, box_lo, box_hi, node):  # pragma: no cover - compiled
    """Ray parameter at which the ray (inverse direction components ix, iy, iz: :func:`_inverse`) enters the
    box of ``node`` (negative if it starts inside), inf if it misses the box or the box lies behind its origin."""
    near, far = -np.inf, np.inf
    near, far = _slab(ox, ix, box_lo[node, 0], box_hi[node, 0], near, far)
    near, far = _slab(oy, iy, box_lo[node, 1], box_hi[node, 1], near, far)
    near, far = _slab(oz, iz, box_lo[node, 2], box_hi[node, 2], near, far)
    if near > far or far < 0.0:
        return np.inf
    return near


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _nearest_hits_kernel(origins, directions, skip, eps, v0, e1, e2, triangle, box_lo, box_hi, left, right,
                         first, count, stack_size, out_distance, out_triangle):  # pragma: no cover - compiled
    """One ray per iteration: the nearest accepted hit (smallest triangle index among equal distances)."""
    n_rays = origins.shape[0]
    n_blocks = (n_rays + RAYS_PER_BLOCK - 1) // RAYS_PER_BLOCK
    for block in numba.prange(n_blocks):
        stack_node = np.empty(stack_size, np.int64)
        stack_entry = np.empty(stack_size, np.float64)
        for p in range(block * RAYS_PER_BLOCK, min(n_rays, (block + 1) * RAYS_PER_BLOCK)):
            ox, oy, oz = origins[p, 0], origins[p, 1], origins[p, 2]
            dx, dy, dz = directions[p, 0], directions[p, 1], directions[p, 2]
            ix, iy, iz = _inverse(dx), _inverse(dy), _inverse(dz)
            best = np.inf
            best_t = -1
            top = 0
            entry = _box_entry(ox, oy, oz, ix, iy, iz, box_lo, box_hi, 0)
            if entry < np.inf:
                stack_node[0], stack_entry[0] = 0, entry
                top = 1
            while top > 0:
                top -= 1
                node = stack_node[top]
                if stack_entry[top] > best:  # a hit found since it was pushed is nearer than its box
                    continue
                if left[node] < 0:
                    for s in range(first[node], first[node] + count[node]):
                        t = triangle[s]
                        if t == skip[p]:
                            continue
                        dist = _triangle_hit(ox, oy, oz, dx, dy, dz, v0, e1, e2, s)
                        if dist > eps and (dist < best or (dist == best and t < best_t)):
                            best = dist
                            best_t = t
                    continue
                a, b = left[node], right[node]
                entry_a = _box_entry(ox, oy, oz, ix, iy, iz, box_lo, box_hi, a)
                entry_b = _box_entry(ox, oy, oz, ix, iy, iz, box_lo, box_hi, b)
                if entry_a > entry_b:  # visit the nearer box first: push it last
                    a, b = b, a
                    entry_a, entry_b = entry_b, entry_a
                if entry_b < np.inf and entry_b <= best:  # inf: the ray misses the box
                    stack_node[top], stack_entry[top] = b, entry_b
                    top += 1
                if entry_a < np.inf and entry_a <= best:
                    stack_node[top], stack_entry[top] = a, entry_a
                    top += 1
            out_distance[p] = best
            out_triangle[p] = best_t


def _rays(origins, directions, skip, n_triangles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The validated ray arrays: origins, directions (P, 3) float64, skip (P,) int64 in [-1, n_triangles)."""
    o = _as_finite("origins", origins, "(P, 3)", (3,))
    d = _as_finite("directions", directions, "(P, 3)", (3,))
    if len(d) != len(o):
        raise MeshError(f"directions has {len(d)} rows but origins {len(o)}: one direction per ray origin.")
    if skip is None:
        s = np.full(len(o), -1, dtype=np.int64)
    else:
        raw = np.asarray(skip)
        if raw.shape != (len(o),) or not (np.issubdtype(raw.dtype, np.integer) or raw.size == 0):
            raise MeshError(f"skip must be a ({len(o)},) array of triangle indices (-1 for none), got "
                            f"{raw.dtype} of shape {raw.shape}.")
        s = np.ascontiguousarray(raw, dtype=np.int64)
        if s.size and (s.min() < -1 or s.max() >= n_triangles):
            raise MeshError(f"skip holds triangle indices from {s.min()} to {s.max()}; they must be -1 (none) or "
                            f"in 0 .. {n_triangles - 1}.")
    return o, d, s


def _checked_eps(eps, default: float) -> float:
    value = default if eps is None else eps
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"eps must be a non-negative length in m, got {eps!r}.") from exc
    if not (np.isfinite(value) and value >= 0.0):
        raise MeshError(f"eps must be a non-negative length in m, got {eps!r}.")
    return value


def nearest_hits(bvh: TriangleBVH, origins, directions, skip=None, eps: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The nearest triangle of ``bvh`` hit by each ray o + r d, r > eps: (distance r (P,), triangle index (P,)).

    origins (P, 3) m and directions (P, 3) (r is in units of their length: m along unit directions),
    in the frame of the triangles; skip (P,) the triangle each ray ignores (the one it starts on; -1
    or None: none); eps (m along unit rays) defaults to ``EPS_FRACTION`` times the mesh extent, as
    the brute force's. A ray that hits nothing gets (inf, -1). Of hits at equal distance, the one of
    the smallest triangle index. Equal, bit for bit, to :func:`brute_force_hits` on the same triangles.
    """
    if not isinstance(bvh, TriangleBVH):
        raise MeshError(f"nearest_hits expects a TriangleBVH (build_triangle_bvh), got {type(bvh).__name__}.")
    o, d, s = _rays(origins, directions, skip, bvh.n_triangles)
    eps_value = _checked_eps(eps, EPS_FRACTION * bvh.extent)
    distance = np.empty(len(o))
    index = np.empty(len(o), dtype=np.int64)
    if len(o):
        _nearest_hits_kernel(o, d, s, eps_value, bvh.v0, bvh.e1, bvh.e2, bvh.triangle, bvh.box_lo, bvh.box_hi,
                             bvh.left, bvh.right, bvh.first, bvh.count, bvh.depth + 2, distance, index)
    return distance, index


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _brute_force_kernel(origins, directions, skip, v0, e1, e2, eps, out, out_index):  # pragma: no cover - compiled
    # Moller & Trumbore (1997), "Fast, minimum storage ray/triangle intersection", one ray per thread
    for p in numba.prange(origins.shape[0]):
        best = np.inf
        best_t = -1
        ox, oy, oz = origins[p, 0], origins[p, 1], origins[p, 2]
        dx, dy, dz = directions[p, 0], directions[p, 1], directions[p, 2]
        for t in range(v0.shape[0]):
            if t == skip[p]:
                continue
            ax, ay, az = e1[t, 0], e1[t, 1], e1[t, 2]
            bx, by, bz = e2[t, 0], e2[t, 1], e2[t, 2]
            px, py, pz = dy * bz - dz * by, dz * bx - dx * bz, dx * by - dy * bx
            det = ax * px + ay * py + az * pz
            if abs(det) < 1e-300:
                continue
            inv = 1.0 / det
            tx, ty, tz = ox - v0[t, 0], oy - v0[t, 1], oz - v0[t, 2]
            u = (tx * px + ty * py + tz * pz) * inv
            if u < 0.0 or u > 1.0:
                continue
            qx, qy, qz = ty * az - tz * ay, tz * ax - tx * az, tx * ay - ty * ax
            v = (dx * qx + dy * qy + dz * qz) * inv
            if v < 0.0 or u + v > 1.0:
                continue
            dist = (bx * qx + by * qy + bz * qz) * inv
            if dist > eps and dist < best:
                best = dist
                best_t = t
        out[p] = best
        out_index[p] = best_t


def brute_force_hits(triangles, origins, directions, skip=None, eps: float | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`nearest_hits` by testing every ray against every triangle, O(P T): the reference.

    triangles (T, 3, 3) m; the other arguments and the result as :func:`nearest_hits`. This is the
    ray casting :func:`hulls.adapt.local_thickness` did before the hierarchy.
    """
    tri = _as_finite("triangles", triangles, "(T, 3, 3)", (3, 3))
    if len(tri) == 0:
        raise MeshError("triangles is empty: rays need at least one triangle to hit.")
    o, d, s = _rays(origins, directions, skip, len(tri))
    eps_value = _checked_eps(eps, default_eps(tri))
    distance = np.empty(len(o))
    index = np.empty(len(o), dtype=np.int64)
    if len(o):
        _brute_force_kernel(o, d, s, np.ascontiguousarray(tri[:, 0]), np.ascontiguousarray(tri[:, 1] - tri[:, 0]),
                            np.ascontiguousarray(tri[:, 2] - tri[:, 0]), eps_value, distance, index)
    return distance, index


def _segment_distances(p, a, d, dd) -> np.ndarray:
    """Distance from points p (n, 3) to segments a + s d, s in [0, 1] (n, 3 each; dd = max(d.d, 1e-300)), pairwise."""
    rel = p - a
    s = np.clip(np.einsum("ni,ni->n", rel, d) / dd, 0.0, 1.0)
    r = rel - s[:, None] * d
    return np.sqrt(np.einsum("ni,ni->n", r, r))


def _checked_points_and_segments(points, segments) -> tuple[np.ndarray, np.ndarray]:
    return (_as_finite("points", points, "(P, 3)", (3,)),
            _as_finite("segments", segments, "(k, 2, 3) (end points of k segments)", (2, 3)))


def brute_force_distance_to_segments(points, segments, chunk: int = 2048) -> np.ndarray:
    """:func:`distance_to_segments` by measuring every point against every segment, O(P k): the reference."""
    pts, seg = _checked_points_and_segments(points, segments)
    out = np.full(len(pts), np.inf)
    if len(seg) == 0:
        return out
    a, d = seg[:, 0], seg[:, 1] - seg[:, 0]
    dd = np.maximum(np.einsum("ki,ki->k", d, d), 1e-300)
    for s in range(0, len(pts), chunk):
        p = pts[s:s + chunk, None, :] - a[None]
        t = np.clip(np.einsum("pki,ki->pk", p, d) / dd, 0.0, 1.0)
        r = p - t[..., None] * d[None]
        out[s:s + chunk] = np.sqrt(np.einsum("pki,pki->pk", r, r).min(axis=1))
    return out


def distance_to_segments(points, segments) -> np.ndarray:
    """Distance (m) from each point (P, 3) to the nearest of the segments (k, 2, 3) (end points, m); inf if k = 0.

    Each segment is cut into pieces no longer than a spacing h (the median segment length, or
    longer so that there are at most 4 k pieces) and the pieces' midpoints go into a k-d tree.
    The nearest midpoint, at distance r, bounds the distance to the nearest segment; the nearest
    point of any segment at most r away lies within h / 2 of a midpoint of that segment, so every
    segment with a midpoint within r + h / 2 (plus a rounding margin) is a candidate, and the
    candidates are measured exactly. Equal to :func:`brute_force_distance_to_segments` to rounding.
    """
    pts, seg = _checked_points_and_segments(points, segments)
    out = np.full(len(pts), np.inf)
    if len(seg) == 0 or len(pts) == 0:
        return out
    a, d = seg[:, 0], seg[:, 1] - seg[:, 0]
    dd = np.maximum(np.einsum("ki,ki->k", d, d), 1e-300)
    length = np.sqrt(np.einsum("ki,ki->k", d, d))
    spacing = max(float(np.median(length)), float(length.sum()) / (3.0 * len(seg)))
    pieces = np.ones(len(seg), dtype=np.int64) if spacing == 0.0 else np.maximum(1, np.ceil(length / spacing)).astype(np.int64)
    owner = np.repeat(np.arange(len(seg)), pieces)  # the segment of each midpoint
    first_piece = np.cumsum(pieces) - pieces
    fraction = (np.arange(len(owner)) - first_piece[owner] + 0.5) / pieces[owner]
    midpoints = a[owner] + fraction[:, None] * d[owner]
    half_piece = float((0.5 * length / pieces).max())
    scale = float(np.abs(seg).max()) + float(np.abs(pts).max())
    tree = cKDTree(midpoints)
    for start in range(0, len(pts), POINTS_PER_BLOCK):
        block = pts[start:start + POINTS_PER_BLOCK]
        nearest, _ = tree.query(block)
        radius = (nearest + half_piece) * (1.0 + 1e-9) + 1e-12 * scale
        found = tree.query_ball_point(block, radius)
        counts = np.fromiter(map(len, found), dtype=np.int64, count=len(block))
        candidates = owner[np.fromiter(chain.from_iterable(found), dtype=np.int64, count=int(counts.sum()))]
        point_of = np.repeat(np.arange(len(block)), counts)
        dist = _segment_distances(block[point_of], a[candidates], d[candidates], dd[candidates])
        starts = np.cumsum(counts) - counts  # every point has its nearest midpoint among its candidates
        out[start:start + len(block)] = np.minimum.reduceat(dist, starts)
    return out
