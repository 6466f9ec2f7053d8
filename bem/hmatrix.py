"""Hierarchical-matrix far field: the point sums of bem.matrix_free in O(N log N) time and memory.

The far-field model of :mod:`bem.matrix_free` replaces every panel by point sources and
dipoles and sums them over all targets,

    (S_far sigma)_i = sum_p sigma_p / (4 pi |t_i - y_p|),
    (D_far mu)_i    = sum_p mu_p n_p.(t_i - y_p) / (4 pi |t_i - y_p|^3),

targets t_i the panel centroids (m), points y_p with unit normals n_p, densities in
m^2 times the unknown (a point at the target itself is left out). Summed directly this
costs N x P kernel evaluations a product. Here the panels are sorted into one cluster
tree (recursive bisection of the longest box side of their centroids, at most
``leaf_size`` panels a leaf; a source cluster's radius covers its panels' points) and
the target x source matrix, panel by panel (an entry sums the panel's points), is cut
into blocks:

* far blocks, clusters of bounding-sphere radii r_t, r_s with centres d apart and
  ``max(r_t, r_s) <= eta * (d - r_t - r_s)``: the kernel is smooth there, and the
  block is stored as a rank-k product U V^T found by adaptive cross approximation
  with partial pivoting (Bebendorf 2000; Rjasanow & Steinbach 2007, ch. 3) to a
  relative Frobenius accuracy ``eps`` (per block, estimated from the cross
  increments, and checked on test rows and columns before it stops: :func:`_probe`);
  a block that needs more than ``max_rank`` crosses is stored whole;
* near blocks, pairs of leaves that are not far: stored whole.

Storage is k (m + n) float32 values a far block and m n a near one; a product is each
block's U (V^T x), in two row-parallel passes (block by block, then target leaf by
target leaf) that sum in a fixed order: the same result run to run
(:mod:`bem._numba_config`). The blocks are compressed and stored in batches, so that an
operator applied once (the single layer of a right-hand side, ``apply_to``) is never
held whole.

Accuracy: the product differs from the direct sum by about ``eps`` relative or less
(tests/test_bem_hmatrix.py measures it against the direct sum of bem.matrix_free: 2-3e-6
on smooth hulls, below 1e-6 on a thin plate graded towards its edges), so the tensor of
a solve moves by the same order, far below the discretisation error of any mesh large
enough to need this.

Depends on: numpy, numba, bem._numba_config, bem.errors.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from bem._numba_config import NJIT, NJIT_PARALLEL, NJIT_PARALLEL_SUM, NJIT_SUM
from bem.errors import BemInputError, BemNumericalError

__all__ = ["ClusterTree", "HMatrix", "HMATRIX_EPS", "HMATRIX_ETA", "HMATRIX_LEAF_SIZE", "cluster_tree", "node_radii"]

#: Relative accuracy of each far block's cross approximation.
HMATRIX_EPS = 1e-5
#: Admissibility: a pair of clusters is far when the larger radius is at most eta times their gap.
HMATRIX_ETA = 1.0
#: Largest number of points in a leaf of a cluster tree.
HMATRIX_LEAF_SIZE = 48
#: Rank above which a far block is stored whole.
HMATRIX_MAX_RANK = 48
#: Test rows and test columns that check a cross approximation before it stops (:func:`_probe`).
_PROBES = 6
#: Scratch and stored values of one batch of blocks (128 MB of float64 scratch at most).
_BATCH_VALUES = 16_000_000

_SINGLE = 0
_DOUBLE = 1
_FOUR_PI = 4.0 * math.pi


@dataclass(frozen=True)
class ClusterTree:
    """A binary cluster tree over points (m), nodes in depth-first order, node 0 the root.

    ``perm`` sorts the points so that node k holds ``perm[start[k]:end[k]]``; ``center``
    is each node's bounding-box centre and ``radius`` the largest distance from it to a
    point of the node (m); ``child`` the two children (-1, -1 for a leaf).
    """

    perm: np.ndarray
    start: np.ndarray
    end: np.ndarray
    center: np.ndarray
    radius: np.ndarray
    child: np.ndarray

    @property
    def n_nodes(self) -> int:
        return int(self.start.size)

    @property
    def is_leaf(self) -> np.ndarray:
        return self.child[:, 0] < 0


def cluster_tree(points: np.ndarray, leaf_size: int = HMATRIX_LEAF_SIZE) -> ClusterTree:
    """Recursive bisection of ``points`` (P, 3) at the median of the longest bounding-box side."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0 or not np.all(np.isfinite(pts)):
        raise BemInputError(f"cluster_tree needs a non-empty (P, 3) array of finite points, got shape {pts.shape}.")
    if int(leaf_size) < 1:
        raise BemInputError(f"leaf_size must be a positive number of points, got {leaf_size!r}.")
    perm = np.arange(pts.shape[0])
    start, end, center, radius, child = [], [], [], [], []
    stack = [(0, pts.shape[0], -1, 0)]  # (start, end, parent, which child)
    while stack:
        s, e, parent, which = stack.pop()
        node = len(start)
        if parent >= 0:
            child[parent][which] = node
        idx = perm[s:e]
        p = pts[idx]
        lo, hi = p.min(axis=0), p.max(axis=0)
        c = 0.5 * (lo + hi)
        start.append(s)
        end.append(e)
        center.append(c)
        radius.append(float(np.sqrt(((p - c) ** 2).sum(axis=1).max())))
        child.append([-1, -1])
        if e - s > leaf_size and float((hi - lo).max()) > 0.0:
            axis = int(np.argmax(hi - lo))
            half = (e - s) // 2
            order = np.argpartition(p[:, axis], half)
            perm[s:e] = idx[order]
            mid = s + half
            stack.append((mid, e, node, 1))  # popped second: the left child gets the next index
            stack.append((s, mid, node, 0))
    return ClusterTree(perm=perm, start=np.asarray(start, np.int64), end=np.asarray(end, np.int64),
                       center=np.asarray(center, np.float64), radius=np.asarray(radius, np.float64),
                       child=np.asarray(child, np.int64))


def node_radii(tree: ClusterTree, points: np.ndarray, extent: np.ndarray) -> np.ndarray:
    """Radius of each node's bounding sphere about its ``center`` when point k (sorted order) is a ball of
    radius ``extent[k]`` (a panel about its centroid), m."""
    return _node_radii(tree.start, tree.end, tree.center, np.ascontiguousarray(points, dtype=np.float64),
                       np.ascontiguousarray(extent, dtype=np.float64))


@njit(**NJIT)
def _node_radii(start, end, center, points, extent):
    out = np.zeros(start.size)
    for k in range(start.size):
        r = 0.0
        for i in range(start[k], end[k]):
            dx = points[i, 0] - center[k, 0]
            dy = points[i, 1] - center[k, 1]
            dz = points[i, 2] - center[k, 2]
            r = max(r, math.sqrt(dx * dx + dy * dy + dz * dz) + extent[i])
        out[k] = r
    return out


def _partition(tree: ClusterTree, target_radius: np.ndarray, source_radius: np.ndarray, eta: float):
    """Far pairs (admissible) and near pairs (two leaves, not admissible) of (target node, source node)."""
    far_t, far_s, near_t, near_s = [], [], [], []
    t = np.zeros(1, np.int64)
    s = np.zeros(1, np.int64)
    while t.size:
        rt, rs = target_radius[t], source_radius[s]
        d = np.linalg.norm(tree.center[t] - tree.center[s], axis=1)
        far = np.maximum(rt, rs) <= eta * (d - rt - rs)
        leaf_t = tree.child[t, 0] < 0
        leaf_s = tree.child[s, 0] < 0
        near = ~far & leaf_t & leaf_s
        far_t.append(t[far])
        far_s.append(s[far])
        near_t.append(t[near])
        near_s.append(s[near])
        split = ~far & ~near
        t, s, leaf_t, leaf_s, rt, rs = t[split], s[split], leaf_t[split], leaf_s[split], rt[split], rs[split]
        split_source = ~leaf_s & (leaf_t | (rs >= rt))
        ts, ss = t[split_source], s[split_source]
        tt, st = t[~split_source], s[~split_source]
        t = np.concatenate([ts, ts, tree.child[tt, 0], tree.child[tt, 1]])
        s = np.concatenate([tree.child[ss, 0], tree.child[ss, 1], st, st])
    cat = np.concatenate
    return cat(far_t), cat(far_s), cat(near_t), cat(near_s)


# ----------------------------------------------------------------------------
# numba kernels (indices are in the tree's sorted order)
# ----------------------------------------------------------------------------
@njit(**NJIT)
def _entry(kind, targets, points, weights, normals, n_points, i, j):
    """Entry (target i, source panel j) of the single (kind 0) or double (kind 1) layer point model:
    the sum over the panel's ``n_points`` points of weight x kernel (a point at the target left out)."""
    s = 0.0
    for k in range(n_points):
        p = j * n_points + k
        dx = targets[i, 0] - points[p, 0]
        dy = targets[i, 1] - points[p, 1]
        dz = targets[i, 2] - points[p, 2]
        rr = dx * dx + dy * dy + dz * dz
        if rr > 0.0:
            inv = 1.0 / math.sqrt(rr)
            if kind == _SINGLE:
                s += weights[p] * inv
            else:
                s += weights[p] * (normals[j, 0] * dx + normals[j, 1] * dy + normals[j, 2] * dz) * inv * inv * inv
    return s / _FOUR_PI


@njit(**NJIT_SUM)
def _residual_row(kind, targets, points, weights, normals, n_points, t0, m, s0, n, i, rank, u, v, out):
    """``out[j]`` = entry (i, j) of the block minus its rank-``rank`` cross approximation, j < n.

    U and V are stored cross by cross (``u[k * m + i]``, ``v[k * n + j]``), so that each cross is
    subtracted by one contiguous pass with no chain of dependent sums."""
    for j in range(n):
        out[j] = _entry(kind, targets, points, weights, normals, n_points, t0 + i, s0 + j)
    for k in range(rank):
        a = u[k * m + i]
        base = k * n
        for j in range(n):
            out[j] -= a * v[base + j]


@njit(**NJIT_SUM)
def _residual_col(kind, targets, points, weights, normals, n_points, t0, m, s0, n, j, rank, u, v, out):
    """``out[i]`` = entry (i, j) of the block minus its rank-``rank`` cross approximation, i < m."""
    for i in range(m):
        out[i] = _entry(kind, targets, points, weights, normals, n_points, t0 + i, s0 + j)
    for k in range(rank):
        b = v[k * n + j]
        base = k * m
        for i in range(m):
            out[i] -= b * u[base + i]


@njit(**NJIT_SUM)
def _probe(kind, targets, points, weights, normals, n_points, t0, m, s0, n, eps, rank, u, v, norm2,
           used_row, used_col, row_buf, col_buf):
    """Check a cross approximation on test rows and columns the crosses did not use; return the row to
    take as the next pivot, or -1 where the residual they estimate is below ``eps``.

    Partial pivoting alone is blind to a part of the block that its pivots' rows and columns do not
    cross: on a flat face the double layer between coplanar panels is exactly zero, so a block
    whose targets lie partly on the sources' plane and partly on a face next to it can show zero
    rows where the rest is not (measured: 0.6 % error on the products of a subdivided box). Each
    test column sums the residual over all m rows (and each test row over all n columns), so the
    estimate ``n mean(|column residual|^2)`` (and the same by rows) counts a missed part however
    few rows it has. The tests are spread over the block's tree order, so over its sub-clusters:
    with 2 a side, a 12416-panel thin plate graded towards its edges kept 3.9e-4 product error
    and the 47744-panel box-and-plate ROV 3e-4; with ``_PROBES`` = 6, 6e-8 and 2.3e-7 (the build
    12 s instead of 9.4 on the ROV).
    """
    col_sum = 0.0
    col_count = 0
    row_sum = 0.0
    row_count = 0
    best = -1
    best_abs = 0.0
    for t in range(_PROBES):
        j = ((2 * t + 1) * n) // (2 * _PROBES)
        while j < n and used_col[j]:
            j += 1
        if j < n:
            col_count += 1
            _residual_col(kind, targets, points, weights, normals, n_points, t0, m, s0, n, j, rank, u, v, col_buf)
            for i in range(m):
                col_sum += col_buf[i] * col_buf[i]
                if not used_row[i] and abs(col_buf[i]) > best_abs:
                    best_abs = abs(col_buf[i])
                    best = i
        i = ((2 * t + 1) * m) // (2 * _PROBES)
        while i < m and used_row[i]:
            i += 1
        if i < m:
            row_count += 1
            _residual_row(kind, targets, points, weights, normals, n_points, t0, m, s0, n, i, rank, u, v, row_buf)
            for j in range(n):
                row_sum += row_buf[j] * row_buf[j]
                if abs(row_buf[j]) > best_abs:
                    best_abs = abs(row_buf[j])
                    best = i
    estimate = 0.0
    if col_count > 0:
        estimate = max(estimate, n * col_sum / col_count)
    if row_count > 0:
        estimate = max(estimate, m * row_sum / row_count)
    if best < 0 or best_abs == 0.0 or estimate <= eps * eps * norm2:
        return -1
    return best


@njit(**NJIT_SUM)
def _cross(kind, targets, points, weights, normals, n_points, t0, m, s0, n, eps, cap, u, v):
    """Adaptive cross approximation with partial pivoting of the block rows t0..t0+m, columns s0..s0+n.

    Writes U (m, cap) and V (n, cap), cross by cross (``u[k * m + i]``, ``v[k * n + j]``), into
    the flat ``u`` and ``v``; returns the rank, or -1 if ``cap`` crosses did not reach ``eps``
    (relative to the Frobenius norm of the approximation, estimated as it grows; checked on
    test rows and columns before it stops, :func:`_probe`).
    """
    used_row = np.zeros(m, np.bool_)
    used_col = np.zeros(n, np.bool_)
    row_buf = np.empty(n)
    col_buf = np.empty(m)
    norm2 = 0.0
    rank = 0
    row_pivot = 0
    while rank < cap:
        used_row[row_pivot] = True
        vk = v[rank * n:(rank + 1) * n]
        _residual_row(kind, targets, points, weights, normals, n_points, t0, m, s0, n, row_pivot, rank, u, v, vk)
        best = -1
        best_abs = 0.0
        for j in range(n):
            if not used_col[j] and abs(vk[j]) > best_abs:
                best_abs = abs(vk[j])
                best = j
        if best < 0:  # the row is matched already: look for one that is not
            row_pivot = _probe(kind, targets, points, weights, normals, n_points, t0, m, s0, n, eps, rank, u, v,
                               norm2, used_row, used_col, row_buf, col_buf)
            if row_pivot < 0:
                return rank
            continue
        used_col[best] = True
        inv_pivot = 1.0 / vk[best]
        vv = 0.0
        for j in range(n):
            vk[j] *= inv_pivot
            vv += vk[j] * vk[j]
        uk = u[rank * m:(rank + 1) * m]
        _residual_col(kind, targets, points, weights, normals, n_points, t0, m, s0, n, best, rank, u, v, uk)
        nxt = -1
        nxt_abs = -1.0
        uu = 0.0
        for i in range(m):
            uu += uk[i] * uk[i]
            if not used_row[i] and abs(uk[i]) > nxt_abs:
                nxt_abs = abs(uk[i])
                nxt = i
        cross_terms = 0.0  # the new cross's products with the earlier ones
        for k in range(rank):
            a = 0.0
            for i in range(m):
                a += u[k * m + i] * uk[i]
            b = 0.0
            for j in range(n):
                b += v[k * n + j] * vk[j]
            cross_terms += a * b
        norm2 += uu * vv + 2.0 * cross_terms
        rank += 1
        if uu * vv <= eps * eps * norm2 or nxt < 0:
            row_pivot = _probe(kind, targets, points, weights, normals, n_points, t0, m, s0, n, eps, rank, u, v,
                               norm2, used_row, used_col, row_buf, col_buf)
            if row_pivot < 0:
                return rank
            continue
        row_pivot = nxt
    return -1


@njit(**NJIT_PARALLEL)
def _compress_batch(kind, targets, points, weights, normals, n_points, t0, tm, s0, sn, caps, scratch_offsets,
                    eps, scratch, ranks):
    """:func:`_cross` of every block of a batch; block b uses ``scratch[scratch_offsets[b]:]`` for U then V."""
    for b in prange(t0.size):
        m = tm[b]
        n = sn[b]
        cap = caps[b]
        base = scratch_offsets[b]
        if cap == 0:  # a near block: stored whole
            ranks[b] = -1
            continue
        ranks[b] = _cross(kind, targets, points, weights, normals, n_points, t0[b], m, s0[b], n, eps, cap,
                          scratch[base:base + m * cap], scratch[base + m * cap:base + (m + n) * cap])


@njit(**NJIT_PARALLEL)
def _store_batch(kind, targets, points, weights, normals, n_points, t0, tm, s0, sn, caps, scratch_offsets,
                 scratch, ranks, offsets, store):
    """Copy each block into ``store`` (float32): U^T (k, m) then V^T (k, n), row-major; where the cross
    approximation did not converge (rank -1), or a near block, the whole block transposed (n, m)."""
    for b in prange(t0.size):
        m = tm[b]
        n = sn[b]
        cap = caps[b]
        base = scratch_offsets[b]
        out = offsets[b]
        k = ranks[b]
        if k < 0:
            for j in range(n):
                for i in range(m):
                    store[out + j * m + i] = _entry(kind, targets, points, weights, normals, n_points, t0[b] + i,
                                                    s0[b] + j)
            continue
        for r in range(k):
            for i in range(m):
                store[out + r * m + i] = scratch[base + r * m + i]
        for r in range(k):
            for j in range(n):
                store[out + m * k + r * n + j] = scratch[base + m * cap + r * n + j]


@njit(**NJIT_PARALLEL_SUM)
def _block_weights(s0, sn, tm, ranks, offsets, store, x, w_offsets, w):
    """Phase 1 of a product, block by block: ``w_b = V_b^T x[sources]`` (k, 6), or the block's ``x`` rows
    (n, 6) where it is stored whole. ``x`` (N, 6) panel values, sorted; ``w`` row-major, six per row."""
    for b in prange(s0.size):
        n = sn[b]
        k = ranks[b]
        out = w_offsets[b]
        if k < 0:
            for j in range(n):
                for col in range(6):
                    w[out + j * 6 + col] = x[s0[b] + j, col]
            continue
        for r in range(k):
            row = offsets[b] + tm[b] * k + r * n
            a0 = a1 = a2 = a3 = a4 = a5 = 0.0
            for j in range(n):
                v = store[row + j]
                xj = s0[b] + j
                a0 += v * x[xj, 0]
                a1 += v * x[xj, 1]
                a2 += v * x[xj, 2]
                a3 += v * x[xj, 3]
                a4 += v * x[xj, 4]
                a5 += v * x[xj, 5]
            o = out + r * 6
            w[o] = a0
            w[o + 1] = a1
            w[o + 2] = a2
            w[o + 3] = a3
            w[o + 4] = a4
            w[o + 5] = a5


@njit(**NJIT_PARALLEL_SUM)
def _block_apply(leaf_start, leaf_end, leaf_ptr, leaf_blocks, t0, tm, widths, offsets, store, w_offsets, w, y):
    """Phase 2, target leaf by target leaf: ``y[rows] += U_b[rows] w_b`` over the blocks whose target
    cluster holds the leaf (U_b the whole block where it is stored whole). U_b is stored transposed,
    so a leaf's part of each of its columns is contiguous: one streamed pass per (leaf, block) pair,
    summed into a buffer of the leaf's rows and added to ``y`` once (each leaf's rows written by
    one iteration only, in a fixed block order)."""
    for leaf in prange(leaf_start.size):
        rows = leaf_end[leaf] - leaf_start[leaf]
        acc = np.zeros((rows, 6))
        for q in range(leaf_ptr[leaf], leaf_ptr[leaf + 1]):
            b = leaf_blocks[q]
            m = tm[b]
            first = offsets[b] + leaf_start[leaf] - t0[b]
            for r in range(widths[b]):
                o = w_offsets[b] + r * 6
                w0 = w[o]
                w1 = w[o + 1]
                w2 = w[o + 2]
                w3 = w[o + 3]
                w4 = w[o + 4]
                w5 = w[o + 5]
                col = first + r * m
                for i in range(rows):
                    u = store[col + i]
                    acc[i, 0] += u * w0
                    acc[i, 1] += u * w1
                    acc[i, 2] += u * w2
                    acc[i, 3] += u * w3
                    acc[i, 4] += u * w4
                    acc[i, 5] += u * w5
        for i in range(rows):
            for c in range(6):
                y[leaf_start[leaf] + i, c] += acc[i, c]


# ----------------------------------------------------------------------------
# the operator
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class _Segment:
    """A batch of blocks, compressed together and stored in one float32 array: block b's targets
    ``t0[b]:t0[b]+tm[b]`` and sources ``s0[b]:s0[b]+sn[b]`` (sorted order), its rank (-1: stored whole),
    width (rank, or sn where whole) and offset in ``store``; per target leaf, the blocks that hold it."""

    t0: np.ndarray
    tm: np.ndarray
    s0: np.ndarray
    sn: np.ndarray
    ranks: np.ndarray
    widths: np.ndarray
    offsets: np.ndarray
    w_offsets: np.ndarray
    store: np.ndarray
    leaf_ptr: np.ndarray
    leaf_blocks: np.ndarray

    @property
    def w_size(self) -> int:
        return int(6 * self.widths.sum())


class HMatrix:
    """The far-field sums S_far or D_far of a panel set as a hierarchical matrix (module docstring).

    ``centroids`` (N, 3) are the targets and the panels' centres; each panel j is
    ``n_points`` points ``points[j * n_points + k]`` (m) with weights (m^2) and the panel's
    unit normal ``normals[j]``. ``kind`` is "single" or "double". ``matmat(x)`` takes (N, c)
    panel values and returns (N, c) sums at the centroids, both in the caller's order.
    ``stats`` reports the blocks, ranks, memory and build time.

    ``apply_to`` (N, c): apply each batch of blocks to these values as it is compressed and keep
    nothing (the sums are in ``product``): for an operator used once, such as the single layer of
    a right-hand side, whose storage would otherwise double the peak memory.
    """

    def __init__(self, centroids: np.ndarray, points: np.ndarray, weights: np.ndarray, normals: np.ndarray,
                 kind: str, eps: float = HMATRIX_EPS, eta: float = HMATRIX_ETA,
                 leaf_size: int = HMATRIX_LEAF_SIZE, max_rank: int = HMATRIX_MAX_RANK,
                 apply_to: np.ndarray | None = None):
        if kind not in ("single", "double"):
            raise BemInputError(f"HMatrix kind must be 'single' or 'double', got {kind!r}.")
        if not (math.isfinite(eps) and 1e-7 <= eps < 1e-1):
            raise BemInputError(f"HMatrix eps must be a relative accuracy in [1e-7, 0.1) (the blocks are "
                                f"stored in float32), got {eps!r}.")
        if not (math.isfinite(eta) and eta > 0.0):
            raise BemInputError(f"HMatrix eta must be a positive admissibility ratio, got {eta!r}.")
        t_start = time.perf_counter()
        c = np.asarray(centroids, dtype=np.float64)
        n = c.shape[0] if c.ndim == 2 else 0
        pts = np.asarray(points, dtype=np.float64)
        wts = np.asarray(weights, dtype=np.float64)
        nrm = np.asarray(normals, dtype=np.float64)
        n_points = pts.shape[0] // max(n, 1)
        if c.ndim != 2 or c.shape[1] != 3 or n == 0 or pts.shape != (n * n_points, 3) or n_points < 1 \
                or wts.shape != (n * n_points,) or nrm.shape != (n, 3):
            raise BemInputError(f"HMatrix needs centroids (N, 3), points (N k, 3), weights (N k,) and normals "
                                f"(N, 3); got {c.shape}, {pts.shape}, {wts.shape}, {nrm.shape}.")
        self.kind = kind
        self._kind = _SINGLE if kind == "single" else _DOUBLE
        self.eps, self.eta, self.n_panels, self.n_points = float(eps), float(eta), n, n_points
        tree = cluster_tree(c, leaf_size)
        self.tree = tree
        perm = tree.perm
        self._targets = np.ascontiguousarray(c[perm])
        point_index = (perm[:, None] * n_points + np.arange(n_points)[None, :]).ravel()
        self._points = np.ascontiguousarray(pts[point_index])
        self._weights = np.ascontiguousarray(wts[point_index])
        self._normals = np.ascontiguousarray(nrm[perm])
        extent = np.sqrt(((self._points.reshape(n, n_points, 3) - self._targets[:, None, :]) ** 2).sum(axis=2)
                         ).max(axis=1)
        source_radius = node_radii(tree, self._targets, extent)
        far_t, far_s, near_t, near_s = _partition(tree, tree.radius, source_radius, self.eta)
        leaves = np.flatnonzero(tree.is_leaf)
        order = np.argsort(tree.start[leaves])
        self.leaf_start = np.ascontiguousarray(tree.start[leaves][order])
        self.leaf_end = np.ascontiguousarray(tree.end[leaves][order])
        self.far_blocks = int(far_t.size)
        self.near_pairs = int(((tree.end[near_t] - tree.start[near_t])
                               * (tree.end[near_s] - tree.start[near_s])).sum())
        self._ranks = []
        self._stored = 0
        self.segments: list[_Segment] = []
        self.product = None
        y = None
        xs = None
        if apply_to is not None:
            xs, c_out = self._sorted_values(apply_to)
            y = np.zeros((n, 6))
        for segment in self._compress(np.concatenate([far_t, near_t]), np.concatenate([far_s, near_s]),
                                      far_t.size, max_rank):
            self._stored += segment.store.nbytes
            if y is None:
                self.segments.append(segment)
            else:
                _apply_segment(segment, self.leaf_start, self.leaf_end, xs, y)
        self.ranks = np.concatenate(self._ranks) if self._ranks else np.empty(0, np.int64)
        if y is not None:
            self.product = self._unsorted(y, c_out)
        self.build_time_s = time.perf_counter() - t_start

    def _args(self):
        return self._kind, self._targets, self._points, self._weights, self._normals, self.n_points

    def _compress(self, block_t, block_s, n_far, max_rank):
        """Compress the blocks batch by batch (at most ``_BATCH_VALUES`` scratch and stored values each),
        yielding each batch as a :class:`_Segment`."""
        tree = self.tree
        t0_all = tree.start[block_t]
        tm_all = tree.end[block_t] - t0_all
        s0_all = tree.start[block_s]
        sn_all = tree.end[block_s] - s0_all
        nb = block_t.size
        caps_all = np.minimum(np.minimum(tm_all, sn_all), max_rank).astype(np.int64)
        caps_all[n_far:] = 0  # the near blocks, stored whole
        need = (tm_all + sn_all) * caps_all
        weight = np.where(caps_all > 0, need, tm_all * sn_all)
        scratch = np.empty(int(min(need.sum(), max(_BATCH_VALUES, need.max(initial=0)))))
        b = 0
        while b < nb:
            e = b + max(1, int(np.searchsorted(np.cumsum(weight[b:]), _BATCH_VALUES, side="right")))
            # blocks of the same level lie side by side: dealt alternately, the threads' shares of a
            # batch (contiguous halves under numba's static schedule) get blocks of every size
            sub = np.concatenate([np.arange(b, e, 2), np.arange(b + 1, e, 2)])
            t0, tm, s0, sn = t0_all[sub], tm_all[sub], s0_all[sub], sn_all[sub]
            caps = caps_all[sub]
            ranks = np.empty(e - b, np.int64)
            scratch_offsets = _starts(need[sub])
            _compress_batch(*self._args(), t0, tm, s0, sn, caps, scratch_offsets, self.eps, scratch, ranks)
            size = np.where(ranks < 0, tm * sn, (tm + sn) * np.maximum(ranks, 0))
            offsets = _starts(size)
            store = np.empty(int(size.sum()), np.float32)
            _store_batch(*self._args(), t0, tm, s0, sn, caps, scratch_offsets, scratch, ranks, offsets, store)
            if not np.all(np.isfinite(store)):
                raise BemNumericalError("The hierarchical far field holds NaN/inf: two panels' points coincide "
                                        "(duplicate faces?); check the mesh with trimesh's is_watertight.")
            self._ranks.append(ranks[sub < n_far])
            widths = np.ascontiguousarray(np.where(ranks < 0, sn, ranks))
            # per target leaf, the blocks whose target cluster holds it
            first = np.searchsorted(self.leaf_start, t0)
            count = np.searchsorted(self.leaf_start, t0 + tm) - first
            blocks = np.repeat(np.arange(e - b), count)
            leaf_of = np.repeat(first, count) + (np.arange(int(count.sum())) - np.repeat(_starts(count), count))
            order = np.lexsort((blocks, leaf_of))
            yield _Segment(t0=t0, tm=tm, s0=s0, sn=sn, ranks=ranks, widths=widths, offsets=offsets,
                           w_offsets=_starts(6 * widths), store=store, leaf_ptr=_pointers(leaf_of, self.leaf_start.size),
                           leaf_blocks=np.ascontiguousarray(blocks[order]))
            b = e

    # -- use ---------------------------------------------------------------
    def _sorted_values(self, x):
        v = np.asarray(x, dtype=np.float64)
        if v.ndim != 2 or v.shape[0] != self.n_panels or not 1 <= v.shape[1] <= 6:
            raise BemInputError(f"HMatrix expects ({self.n_panels}, c) panel values, 1 <= c <= 6, got {v.shape}.")
        xs = np.zeros((self.n_panels, 6))
        xs[:, :v.shape[1]] = v[self.tree.perm]
        return xs, v.shape[1]

    def _unsorted(self, y, c):
        out = np.empty((self.n_panels, c))
        out[self.tree.perm] = y[:, :c]
        return out

    def matmat(self, x: np.ndarray) -> np.ndarray:
        """The sums at the centroids (N, c) of panel values x (N, c), both in the caller's order."""
        v = np.asarray(x, dtype=np.float64)
        if v.ndim == 2 and v.shape[0] == self.n_panels and v.shape[1] > 6:
            return np.hstack([self.matmat(v[:, c:c + 6]) for c in range(0, v.shape[1], 6)])
        if self.product is not None:
            raise BemInputError("This HMatrix was applied once (apply_to) and kept no blocks; build it without "
                                "apply_to to apply it again.")
        xs, c = self._sorted_values(v)
        y = np.zeros((self.n_panels, 6))
        for segment in self.segments:
            _apply_segment(segment, self.leaf_start, self.leaf_end, xs, y)
        return self._unsorted(y, c)

    @property
    def memory_bytes(self) -> int:
        """Bytes of the stored blocks (float32; the part that grows as N log N); those of a build that
        was applied once (``apply_to``) and not kept."""
        return int(self._stored)

    @property
    def stats(self) -> dict:
        """Far blocks, how many are stored whole, mean and largest rank, near pairs, MB stored, build seconds."""
        r = self.ranks
        return {"far_blocks": self.far_blocks, "whole_far_blocks": int((r < 0).sum()),
                "mean_rank": round(float(r[r >= 0].mean()), 2) if np.any(r >= 0) else 0.0,
                "max_rank": int(r.max(initial=0)), "near_pairs": self.near_pairs,
                "memory_mb": round(self.memory_bytes / 1e6, 1), "build_s": round(self.build_time_s, 3)}


def _apply_segment(segment: _Segment, leaf_start, leaf_end, xs, y):
    """``y += (the segment's blocks) xs``, both (N, 6) in sorted order."""
    w = np.empty(segment.w_size)
    _block_weights(segment.s0, segment.sn, segment.tm, segment.ranks, segment.offsets, segment.store, xs,
                   segment.w_offsets, w)
    _block_apply(leaf_start, leaf_end, segment.leaf_ptr, segment.leaf_blocks, segment.t0, segment.tm, segment.widths,
                 segment.offsets, segment.store, segment.w_offsets, w, y)


def _starts(sizes: np.ndarray) -> np.ndarray:
    """Offsets of consecutive segments of the given sizes."""
    out = np.zeros(sizes.size, np.int64)
    if sizes.size > 1:
        np.cumsum(sizes[:-1], out=out[1:])
    return out


def _pointers(owner: np.ndarray, n: int) -> np.ndarray:
    """CSR pointers (n + 1) of items sorted by ``owner`` in [0, n)."""
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(owner, minlength=n), out=ptr[1:])
    return ptr
