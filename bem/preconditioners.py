"""Block-Jacobi right preconditioner of the GMRES solves: exact diagonal blocks on spatial clusters.

The panels are split by recursive coordinate bisection (:func:`spatial_clusters`) into
clusters of at most ``block_size`` panels (and at least half of it); the preconditioner
``M`` is the block diagonal of the system matrix over those clusters, each block inverted,
and GMRES solves ``A M^-1 y = b``, ``x = M^-1 y``.

What it does (GMRES products to a relative residual of 1e-10, measured with blocks of 1024
panels from the first product): on a body whose double layer couples panels a few panel sizes
apart strongly -- thin plates and fins, whose two faces see each other at nearly 2 pi, boxes,
frames, unions of CAD parts with long thin facets -- the slow modes are local and the blocks
hold them: 33 -> 13 on a 1 x 1 x 0.02 plate of 3072 panels, 34 -> 20 on the RexROV union of
5376, 40 -> 20 on the saga AUV's. On a smooth hull the slow modes are global (low harmonics)
and the blocks only distort a spectrum already clustered at 1/2: a (3, 1, 0.5) ellipsoid of
20008 panels takes 13 products instead of 9. And it is not free: building the blocks costs
2 N s^2 flops, each product N s more. So :func:`bem.dense.gmres_solve` runs plain GMRES first
and builds the blocks only on a large system that converges slowly
(``benchmarks/bench_preconditioner.py``).

Depends on: numpy, scipy, bem.errors.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from bem.errors import BemInputError

__all__ = ["BlockJacobi", "spatial_clusters"]


def spatial_clusters(points: np.ndarray, size: int) -> list[np.ndarray]:
    """Recursive coordinate bisection of ``points`` (N, 3) into sorted index sets of at most ``size`` points.

    Each split halves a set across the longest side of its bounding box, so every set has at
    least ``size // 2`` points (unless N is smaller) and the sets are spatially compact.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise BemInputError(f"block_size must be a positive number of panels, got {size!r}.")
    points = np.asarray(points, dtype=np.float64)
    out = []
    stack = [np.arange(len(points))]
    while stack:
        idx = stack.pop()
        if idx.size <= size:
            out.append(np.sort(idx))
            continue
        p = points[idx]
        axis = int(np.argmax(p.max(axis=0) - p.min(axis=0)))
        order = idx[np.argsort(p[:, axis], kind="stable")]
        half = order.size // 2
        stack.extend([order[:half], order[half:]])
    return out


class BlockJacobi:
    """``M^-1`` for M the block diagonal of a matrix over clusters of panels.

    Build with :meth:`of_dense` (blocks cut from an assembled matrix) or :meth:`of_sparse` (from a
    sparse near-field matrix), or from any ``block_of(idx)`` that cuts a sub-block (the folded
    blocks of bem.symmetric). ``apply(v)`` takes (N, k) panel values and returns ``M^-1 v``;
    ``multiply(v)`` returns ``M v`` (blocks cut again by ``block_of``: the matrix is kept by
    reference, not copied). The blocks' inverses are stacked by block size (bisection makes one or two sizes), so
    that a product is one batched matrix product per size: LU solves per block cost 45 % of a
    7168-panel matrix pass in call overhead. Memory: the inverses, at most ``8 N block_size`` bytes.
    Build and apply it with one BLAS thread (:func:`bem.dense.gmres_solve` does): on blocks this
    small OpenBLAS's threads cost more in waiting for each other than they gain, 4-18x on a
    loaded machine.
    """

    def __init__(self, block_of, blocks: list[np.ndarray]):
        """``block_of(idx)`` the (s, s) sub-matrix of rows and columns ``idx``; ``blocks`` the index sets."""
        self.block_of = block_of
        self.blocks = blocks
        sizes = np.array([b.size for b in blocks])
        self.groups = []  # (index (n_g, s), inverses (n_g, s, s)) for each block size s
        for size in np.unique(sizes):
            index = np.stack([b for b in blocks if b.size == size])
            inverses = np.stack([scipy.linalg.inv(block_of(idx), overwrite_a=True, check_finite=False)
                                 for idx in index])
            self.groups.append((index, inverses))

    @classmethod
    def of_dense(cls, matrix: np.ndarray, centroids: np.ndarray, block_size: int) -> "BlockJacobi":
        """From the (N, N) assembled matrix (float64 or float32) and the panel centroids (N, 3), m."""
        # a float32 matrix (bem.dense.GMRES_MATRIX_DTYPE) gives float64 blocks: the inverses in double precision
        return cls(lambda idx: matrix[np.ix_(idx, idx)].astype(np.float64), spatial_clusters(centroids, block_size))

    @classmethod
    def of_sparse(cls, matrix, centroids: np.ndarray, block_size: int) -> "BlockJacobi":
        """From a scipy.sparse (N, N) matrix (CSR) and the panel centroids (N, 3), m."""
        return cls(lambda idx: matrix[idx][:, idx].toarray(), spatial_clusters(centroids, block_size))

    def multiply(self, v: np.ndarray) -> np.ndarray:
        """``M v`` for (N, k) v: the block-diagonal product (the inverse of :meth:`apply`)."""
        out = np.empty_like(v)
        for idx in self.blocks:
            out[idx] = self.block_of(idx) @ v[idx]
        return out

    def apply(self, v: np.ndarray) -> np.ndarray:
        """``M^-1 v`` for (N, k) v."""
        out = np.empty_like(v)
        for index, inverses in self.groups:
            out[index] = np.matmul(inverses, v[index])
        return out
