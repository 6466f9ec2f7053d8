"""Symmetry-reduced solution of the six radiation problems (mirror planes, k-fold rotations).

A finite group G of orthogonal maps ``x -> C + Q (x - C)`` that maps the mesh
onto itself *panel by panel* (panel i onto panel ``perm[g, i]``) leaves both
boundary operators invariant, ``A[perm_g(i), perm_g(j)] = A[i, j]`` for
``A = 1/2 I - D`` and for ``S`` (distances, areas and oriented normals are
preserved; a reflection maps an outward panel to an outward panel). For an
abelian G every irreducible representation is a character ``chi: G -> C``,
and the system ``A phi = -S q`` of :mod:`bem.operators` splits into one
independent problem per character:

* the functions with ``f(perm_g(i)) = chi(g) f(i)`` form an invariant
  subspace; such an f is fixed by its values on one representative panel r
  per orbit, and vanishes on r unless chi is 1 on the stabiliser H_r of r;
* on that subspace A acts by the folded matrix (rows and columns: the
  representatives allowed for chi)

      A_chi[r, s] = 1/|H_s| sum_g chi(g) A[r, perm_g(s)];

* the Neumann data transform as the twist they belong to: with r = c - C the
  rotation columns ``r x n`` are pseudo-vectors and the translation columns
  ``n`` vectors, ``q[perm_g(i), :] = Ad_g q[i, :]``, ``Ad_g = diag(det(Q) Q, Q)``
  (eq. 2.18, seed order (omega, v)); so do ``b = -S q`` and the potentials.
  The part of the right-hand side in the chi subspace is therefore
  ``b_chi[r, :] = P_chi b[r, :]`` with the 6 x 6 projector
  ``P_chi = 1/|G| sum_g conj(chi(g)) Ad_g``, and characters with ``P_chi = 0``
  carry none of the six problems and are skipped.

The problems are: for one mirror plane (Z2) 2 real problems of N/2 unknowns;
for two mirror planes (Z2 x Z2) 4 of N/4; for three (D2h, Z2^3) 6 of the 8
characters carry a mode, N/8 each; for the k-fold rotation group C_k the
characters are ``chi_m(g^j) = exp(2 pi i m j / k)`` (the block-circulant
matrix diagonalised by the discrete Fourier transform over the group) and only
m = 0 (axial rotation and translation) and m = +-1 (the transverse modes)
carry a mode: one real and one complex problem of N/k (m = -1 is the complex
conjugate of m = +1). Only the rows of the representatives are assembled
(against all N panels, by the kernels of :mod:`bem.kernels` through
:mod:`bem.operators`), so assembly costs N^2/|G| kernel evaluations; each
row is folded for every character right after it is computed, while it is
in the cache (:func:`_assemble_folded`: the |G| entries of an orbit are read
once; no block of full rows is stored). The folded problems are solved by
GMRES in lockstep (:func:`_lockstep_gmres`: every column has its own Krylov
space, but one parallel product, :func:`_folded_products`, serves the live
columns of all problems, reading each matrix once), on only rank(P_chi)
right-hand sides: ``b P_chi^T = (b U) V`` (2 per character for a k-fold
rotation instead of 4 live columns), so all problems together solve 6
columns, each product costing N^2/|G|^2 (real) or 4 N^2/|G|^2
(complex) multiply-adds.

Characters are found for any abelian group from its multiplication table (the
joint eigenvectors of the regular representation, rounded to exact roots of
unity); for a non-abelian group (C_kv, D_k, ...) the solver uses a largest
abelian subgroup found greedily (e.g. C_4h inside D_4h), which is exact, only
less reduced.

The result equals the full dense solve to round-off (1e-12 relative in the
tests) when the mesh is exactly invariant; the check that it is uses a
tolerance relative to the mesh size and raises :class:`MeshNotInvariantError`
otherwise.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import logging
import math
import time
from dataclasses import dataclass, fields

import numba
import numpy as np
import scipy.linalg
from numba import njit, prange
from scipy.spatial import cKDTree

from bem._numba_config import NJIT, NJIT_PARALLEL, NJIT_PARALLEL_SUM

from bem.operators import (
    DEFAULT_RULE,
    BemNumericalError,
    PanelGeometry,
    QuadratureRule,
    _direct_row,
)
from bem.solver import PotentialSolution, neumann_data
from kirchhoff.symmetry import SymmetryGroup

__all__ = [
    "MeshNotInvariantError",
    "SymmetryReduction",
    "INVARIANCE_RTOL",
    "panel_permutations",
    "symmetry_reduction",
    "solve_potentials_symmetric",
]

log = logging.getLogger(__name__)

#: Default tolerance of the panel-by-panel invariance check, relative to the bounding-box diagonal.
INVARIANCE_RTOL = 1e-8
#: Rows of the representative panels assembled (and folded) per kernel call (the progress bar's unit).
_BLOCK_ROWS = 256
#: Relative residual to which each folded problem is solved by GMRES (the full GMRES solve: 1e-10).
SUB_RTOL = 1e-11
#: Output columns folded per tile by :func:`_fold_row` (4 KiB of float64: a tile and the row
#: entries it reads stay in the L1 cache across the |G| passes).
_FOLD_TILE = 512
#: Folded matrices solved together (one GMRES product per step for all) up to this many bytes: from
#: the second step on they are read from the cache (measured on the 2-core test machine: 57 GB/s for
#: products over 6-50 MB, 35 GB/s over 100-200 MB); larger problems are solved one after the other.
_CACHE_BYTES = 32 << 20
#: Two group elements / character values are equal below this.
_EXACT = 1e-7


class MeshNotInvariantError(KbemError, ValueError):
    """The mesh does not map onto itself panel by panel under a map of the symmetry group."""


# ----------------------------------------------------------------------------
# group bookkeeping
# ----------------------------------------------------------------------------
def _describe_map(Q: np.ndarray) -> str:
    """'rotation by 120 deg about (1, 0, 0)', 'reflection in the plane with normal (0, 1, 0)', ..."""
    det = float(np.linalg.det(Q))
    P = Q if det > 0 else -Q
    angle = math.degrees(math.acos(float(np.clip((np.trace(P) - 1.0) / 2.0, -1.0, 1.0))))
    w, v = np.linalg.eig(P)
    axis = np.real(v[:, int(np.argmin(np.abs(w - 1.0)))])
    axis = axis / np.linalg.norm(axis)
    text = "(" + ", ".join(f"{a:.3g}" for a in axis + 0.0) + ")"
    if det > 0:
        return f"rotation by {angle:.4g} deg about {text}"
    if abs(angle - 180.0) < 1e-6:
        return f"reflection in the plane with normal {text}"
    if angle < 1e-6:
        return "inversion"
    return f"rotoreflection by {180.0 - angle:.4g} deg about {text}"


def _twist_action(Q: np.ndarray) -> np.ndarray:
    """``Ad_Q = diag(det(Q) Q, Q)`` (eq. 2.18): how (rotation, translation) columns transform."""
    out = np.zeros((6, 6))
    out[:3, :3] = np.linalg.det(Q) * Q
    out[3:, 3:] = Q
    return out


def _multiplication_table(E: np.ndarray) -> np.ndarray:
    """``table[a, b]`` = index of ``E[a] @ E[b]`` in E (a finite group, closed)."""
    m = len(E)
    tree = cKDTree(E.reshape(m, 9))
    table = np.empty((m, m), dtype=np.int64)
    for a in range(m):
        d, idx = tree.query(np.einsum("ij,bjk->bik", E[a], E).reshape(m, 9))
        if np.max(d) > _EXACT:
            raise ValueError("The symmetry group's elements are not closed under products; build it with "
                             "kirchhoff.symmetry.SymmetryGroup.from_generators.")
        table[a] = idx
    return table


def _closure(subset: set[int], table: np.ndarray) -> set[int]:
    out = set(subset) | {0}
    while True:
        new = {int(table[a, b]) for a in out for b in out} - out
        if not new:
            return out
        out |= new


def _element_orders(table: np.ndarray) -> np.ndarray:
    m = len(table)
    orders = np.ones(m, dtype=np.int64)
    for a in range(m):
        p = a
        while p != 0:
            p = int(table[p, a])
            orders[a] += 1
    return orders


def _abelian_subgroup(table: np.ndarray) -> list[int]:
    """Indices of a large abelian subgroup, greedily: elements of high order first (identity first)."""
    m = len(table)
    commutes = table == table.T
    if commutes.all():
        return list(range(m))
    orders = _element_orders(table)
    chosen = {0}
    for a in sorted(range(1, m), key=lambda a: (-orders[a], a)):
        if a in chosen or not all(commutes[a, b] for b in chosen):
            continue
        chosen = _closure(chosen | {a}, table)
    return sorted(chosen)


def _characters(table: np.ndarray) -> np.ndarray:
    """All characters of an abelian group, (m, m) complex: ``chi[c, g]``, exact roots of unity.

    The characters are the joint eigenvectors of the left-regular
    representation ``(L_h f)(g) = f(h g)``: a generic combination
    ``sum_h w_h L_h`` has the m distinct eigenvalues ``sum_h w_h chi(h)``.
    Each eigenvector is normalised to 1 at the identity and rounded to the
    nearest m-th root of unity, then checked to be a homomorphism.
    """
    m = len(table)
    weights = np.exp(1j * 2.399963229728653 * np.arange(m)) * (1.0 + np.arange(m) / m)  # golden-angle phases
    L = np.zeros((m, m), dtype=complex)
    rows = np.arange(m)
    for h in range(m):
        L[rows, table[h]] += weights[h]
    _, vectors = np.linalg.eig(L)
    chars = (vectors / vectors[0]).T
    turns = np.round(np.angle(chars) * m / (2.0 * np.pi))
    chars = np.exp(2j * np.pi * turns / m)
    chars[np.abs(chars.imag) < 1e-14] = chars.real[np.abs(chars.imag) < 1e-14]
    chars.imag[np.abs(chars.imag) < 1e-14] = 0.0
    chars.real[np.abs(chars.real) < 1e-14] = 0.0
    ok = np.abs(chars[:, table] - chars[:, :, None] * chars[:, None, :]).max() < 1e-9
    distinct = len({tuple(np.round(c, 6)) for c in chars}) == m
    if not (ok and distinct):
        raise RuntimeError("Could not separate the characters of the symmetry group (this is a bug, please report "
                           "it with the group); use method='direct'.")
    return chars


# ----------------------------------------------------------------------------
# the mesh under the group
# ----------------------------------------------------------------------------
#: A direction of no symmetry (irrational components): the key by which centroids are sorted for matching.
_KEY_DIRECTION = np.array([0.5773502691896258, 0.4472135954999579, 0.6832964758018249])
_KEY_DIRECTION = _KEY_DIRECTION / np.linalg.norm(_KEY_DIRECTION)


@njit(**NJIT)
def _keys(points, direction):
    """``points @ direction`` (M,), computed as :func:`_nearest_within` computes the key of a point."""
    m = points.shape[0]
    out = np.empty(m)
    for i in range(m):
        out[i] = points[i, 0] * direction[0] + points[i, 1] * direction[1] + points[i, 2] * direction[2]
    return out


@njit(**NJIT)
def _nearest_within(points, centroids, keys, by_key, direction, tol):
    """``(idx, dist)``: for each point the nearest centroid, if one is within ``tol`` (m); else (-1, inf).

    points (M, 3), centroids (N, 3) m; ``keys`` (N,) the sorted ``centroids @ direction`` and
    ``by_key`` (N,) int64 the centroids in that order. A centroid within tol of a point has its key
    within tol of the point's key (``|d.(p - c)| <= |p - c|``), so only that window of the sorted
    keys is searched (binary search, then a few candidates: no two centroids of a mesh share a key
    along a direction of no symmetry). Where it returns -1 the caller finds the nearest centroid
    farther away by a KD-tree, for the error message.
    """
    m = points.shape[0]
    n = keys.shape[0]
    idx = np.full(m, -1, dtype=np.int64)
    dist = np.full(m, np.inf)
    tol2 = tol * tol
    for i in range(m):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        key = x * direction[0] + y * direction[1] + z * direction[2]
        lo = 0
        hi = n
        while lo < hi:  # first key >= key - tol
            mid = (lo + hi) // 2
            if keys[mid] < key - tol:
                lo = mid + 1
            else:
                hi = mid
        best = np.inf
        for k in range(lo, n):
            if keys[k] > key + tol:
                break
            j = by_key[k]
            dx = centroids[j, 0] - x
            dy = centroids[j, 1] - y
            dz = centroids[j, 2] - z
            d2 = dx * dx + dy * dy + dz * dz
            if d2 <= tol2 and d2 < best:
                best = d2
                idx[i] = j
        if idx[i] >= 0:
            dist[i] = math.sqrt(best)
    return idx, dist


@njit(**NJIT)
def _vertex_miss(tri, Q, center, idx):
    """``out[i]``: the largest distance from a vertex of the image of panel i to the nearest vertex of panel ``idx[i]``.

    tri (N, 9) the three vertices of each panel (m); the image of a point x is
    ``center + Q (x - center)``, Q (3, 3); idx (N,) int64.
    """
    n = tri.shape[0]
    out = np.empty(n)
    image = np.empty(3)
    for i in range(n):
        j = idx[i]
        worst = 0.0
        for a in range(3):
            for c in range(3):
                image[c] = center[c] + (Q[c, 0] * (tri[i, 3 * a] - center[0]) + Q[c, 1] * (tri[i, 3 * a + 1] - center[1])
                                        + Q[c, 2] * (tri[i, 3 * a + 2] - center[2]))
            best = np.inf
            for b in range(3):
                d2 = 0.0
                for c in range(3):
                    d = image[c] - tri[j, 3 * b + c]
                    d2 += d * d
                best = min(best, d2)
            worst = max(worst, best)
        out[i] = math.sqrt(worst)
    return out


def panel_permutations(geometry: PanelGeometry, group: SymmetryGroup, rtol: float = INVARIANCE_RTOL,
                       strict: bool = True) -> np.ndarray:
    """``perm[g, i]``: the panel onto which element g of ``group`` maps panel i, (|G|, N) int64.

    A panel maps onto panel j if its centroid maps within ``tol = rtol * size``
    (size the bounding-box diagonal, m) of panel j's centroid and each of its
    three vertices within ``tol`` of a vertex of panel j; every element must
    be a bijection of the panels. With ``strict`` a failing element raises
    :class:`MeshNotInvariantError`; otherwise its row is filled with -1.
    """
    if not isinstance(group, SymmetryGroup):
        raise TypeError(f"Expected a kirchhoff.symmetry.SymmetryGroup, got {type(group).__name__}; detect one with "
                        "hulls.symmetry.detect_symmetry(vertices, faces) or declare one with "
                        "hulls.symmetry.declared_symmetry('xy,xz').")
    if not (math.isfinite(rtol) and 0.0 < rtol < 1e-2):
        raise ValueError(f"rtol must be a small positive fraction of the mesh size (default {INVARIANCE_RTOL:g}), "
                         f"got {rtol!r}.")
    g = geometry
    n = g.n_panels
    tol = rtol * g.size
    c0 = group.center
    tree = None
    keys = by_key = None
    perms = np.empty((group.order, n), dtype=np.int64)
    done: list[int] = []  # elements whose panel map is known (not the identity)
    for e, Q in enumerate(group.elements):
        if np.array_equal(Q, np.eye(3)):  # the identity maps every panel onto itself
            perms[e] = np.arange(n)
            continue
        mapped = c0 + (g.centroids - c0) @ Q.T
        # Q = Q_a Q_b for two elements already mapped: the candidate map is perm_a o perm_b (then checked
        # like a nearest-centroid one; the search of the centroids only where no product is known or it fails)
        idx = next((perms[a][perms[b]] for a in done for b in done
                    if np.abs(group.elements[a] @ group.elements[b] - Q).max() < _EXACT), None)
        if idx is not None:
            dist = np.sqrt(((mapped - g.centroids[idx]) ** 2).sum(axis=1))
            if dist.max() > tol:
                idx = None
        if idx is None:  # the nearest centroid within tol of each image; a KD-tree only if one has none
            if keys is None:
                key = _keys(g.centroids, _KEY_DIRECTION)
                by_key = np.argsort(key, kind="stable")
                keys = np.ascontiguousarray(key[by_key])
            idx, dist = _nearest_within(np.ascontiguousarray(mapped), g.centroids, keys, by_key, _KEY_DIRECTION, tol)
            if idx.min() < 0:
                if tree is None:
                    tree = cKDTree(g.centroids)
                dist, idx = tree.query(mapped)
        problem = None
        worst = int(np.argmax(dist))
        if dist[worst] > tol:
            problem = (f"panel {worst} (centroid {np.round(g.centroids[worst], 6).tolist()} m) maps to a point "
                       f"{dist[worst]:.3g} m from the nearest panel centroid")
        else:
            vdist = _vertex_miss(g.tri, np.ascontiguousarray(Q, dtype=np.float64), np.asarray(c0, dtype=np.float64),
                                 np.ascontiguousarray(idx, dtype=np.int64))
            worst = int(np.argmax(vdist))
            if vdist[worst] > tol:
                problem = (f"panel {worst} maps onto the centroid of panel {idx[worst]} but its vertices miss that "
                           f"panel's vertices by {vdist[worst]:.3g} m (the faces are split differently)")
            elif np.bincount(idx, minlength=n).max() != 1:
                problem = "two panels map onto the same panel"
        if problem is not None:
            if strict:
                raise MeshNotInvariantError(
                    f"The mesh is not invariant under the {_describe_map(Q)} of the symmetry group "
                    f"{group.name}: {problem}; tolerance {tol:.3g} m ({rtol:g} x the mesh size {g.size:.3g} m). "
                    "The symmetry-reduced solver needs a mesh that maps onto itself panel by panel: use "
                    "method='direct' (or 'gmres'), declare a smaller group, or build a symmetric mesh "
                    "(e.g. the hulls.generators meshes, or mirror one half of the hull)."
                )
            perms[e] = -1
        else:
            perms[e] = idx
            done.append(e)
    return perms


@dataclass(frozen=True)
class SymmetryReduction:
    """How a mesh splits into independent problems under an abelian symmetry group.

    Attributes
    ----------
    group : the abelian group actually used (a subgroup of the one given or detected), centre in m.
    perms : (|G|, N) int64, ``perms[g, i]`` the image of panel i under element g.
    representatives : (R,) int64, one panel per orbit (the smallest index).
    orbits : (R, |G|) int64, ``orbits[r, g] = perms[g, representatives[r]]``.
    stabiliser_size : (R,) int64, number of elements fixing each representative.
    characters : (n_chi, |G|) complex, the characters that carry at least one of the six modes,
        one of each complex-conjugate pair (``conjugate_pair[c]`` True when its conjugate is implied).
    allowed : (n_chi, R) bool, the representatives that are unknowns of each character's problem.
    projectors : (n_chi, 6, 6) complex, ``P_chi = 1/|G| sum_g conj(chi(g)) Ad_g``.
    actions : (|G|, 6, 6) float, ``Ad_g`` in seed order (omega, v).
    """

    group: SymmetryGroup
    perms: np.ndarray
    representatives: np.ndarray
    orbits: np.ndarray
    stabiliser_size: np.ndarray
    characters: np.ndarray
    conjugate_pair: np.ndarray
    allowed: np.ndarray
    projectors: np.ndarray
    actions: np.ndarray

    @property
    def problem_sizes(self) -> list[int]:
        """Unknowns of each independent problem that is solved."""
        return [int(a.sum()) for a in self.allowed]

    @property
    def is_complex(self) -> np.ndarray:
        return np.abs(self.characters.imag).max(axis=1) > _EXACT

    def memory_bytes(self) -> int:
        """Bytes of the folded matrices (the peak of the solve, besides O(N) arrays: each thread's rows)."""
        n = self.perms.shape[1]
        folded = sum((16 if c else 8) * s * s for s, c in zip(self.problem_sizes, self.is_complex))
        return int(folded + 3 * 8 * n * numba.get_num_threads())

    def describe(self) -> str:
        sizes = ", ".join(f"{s}{' (complex)' if c else ''}" for s, c in zip(self.problem_sizes, self.is_complex))
        return f"{self.group.name} (order {self.group.order}): {len(self.problem_sizes)} problems of {sizes} unknowns"


def symmetry_reduction(geometry: PanelGeometry, group: SymmetryGroup | None = None, vertices=None, faces=None,
                       rtol: float = INVARIANCE_RTOL) -> SymmetryReduction:
    """Plan the symmetry-reduced solve of a mesh.

    ``group`` given: every element must map the mesh onto itself panel by
    panel (else :class:`MeshNotInvariantError`). ``group=None``: the group is
    detected from ``vertices``/``faces`` by :func:`hulls.symmetry.detect_symmetry`
    (which compares vertex sets only) and the elements that do not map the
    panels are dropped (they form no part of the panel symmetry; logged).
    A non-abelian group is reduced to a large abelian subgroup (logged).
    """
    if group is None:
        if vertices is None or faces is None:
            raise ValueError("symmetry_reduction(group=None) detects the group and needs `vertices` and `faces`.")
        from hulls.symmetry import detect_symmetry

        detected = detect_symmetry(vertices, faces)
        perms = panel_permutations(geometry, detected, rtol, strict=False)
        keep = np.flatnonzero(perms[:, 0] >= 0)
        if keep.size < detected.order:
            log.info("detected symmetry %s: %d of its %d maps do not map the panels onto each other, dropped",
                     detected.name, detected.order - keep.size, detected.order)
        elements = detected.elements[keep]
        perms = perms[keep]
        center = detected.center
    else:
        perms = panel_permutations(geometry, group, rtol, strict=True)
        elements = group.elements
        center = group.center
    table = _multiplication_table(elements)
    sub = _abelian_subgroup(table)
    if len(sub) < len(elements):
        log.info("symmetry group of order %d is not abelian; using an abelian subgroup of order %d",
                 len(elements), len(sub))
    if group is not None and len(sub) == len(elements) and len(group.axial_axes) == 0:
        used = group  # abelian as given: the same elements, table and name
    else:
        elements = elements[sub]
        perms = perms[sub]
        used = SymmetryGroup(elements, center)  # re-validated: a group, identity first
        table = _multiplication_table(used.elements)
    m = used.order
    n = geometry.n_panels
    # orbits and stabilisers
    rep_of = perms.min(axis=0)
    representatives = np.flatnonzero(rep_of == np.arange(n))
    orbits = perms[:, representatives].T.copy()  # (R, m)
    stab = orbits == representatives[:, None]
    chars_all = _characters(table)
    actions = np.array([_twist_action(Q) for Q in used.elements])
    projectors = np.einsum("cg,gij->cij", np.conj(chars_all), actions) / m
    carries = np.abs(projectors).reshape(len(chars_all), -1).max(axis=1) > 1e-9
    # keep one of each complex-conjugate pair
    keep_idx: list[int] = []
    pair: list[bool] = []
    for c in np.flatnonzero(carries):
        if np.abs(chars_all[c].imag).max() <= _EXACT:
            keep_idx.append(int(c))
            pair.append(False)
            continue
        conj = int(np.argmin(np.abs(chars_all - np.conj(chars_all[c])).max(axis=1)))
        if conj in keep_idx:
            continue
        keep_idx.append(int(c))
        pair.append(True)
    chars = chars_all[keep_idx]
    # chi must be 1 on the stabiliser of a representative for it to be an unknown
    allowed = np.array([np.all(np.where(stab, np.abs(ch[None, :] - 1.0) < 1e-9, True), axis=1) for ch in chars])
    return SymmetryReduction(
        group=used, perms=perms, representatives=representatives, orbits=orbits,
        stabiliser_size=stab.sum(axis=1).astype(np.int64), characters=chars, conjugate_pair=np.array(pair),
        allowed=allowed, projectors=projectors[keep_idx], actions=actions,
    )


# ----------------------------------------------------------------------------
# the solve
# ----------------------------------------------------------------------------
def potential_solution(vertices, faces, **values) -> PotentialSolution:
    """A :class:`bem.solver.PotentialSolution` from its values, with (copies of) the mesh as given."""
    return PotentialSolution(vertices=np.array(vertices, dtype=np.float64), faces=np.array(faces, dtype=np.int64),
                             **values)


def _check_point(point) -> np.ndarray:
    p = None if isinstance(point, str) else np.asarray(point, dtype=np.float64)
    if p is None or p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"Expected `point` as three finite body coordinates in m, got {point!r}.")
    return p


@njit(**NJIT)
def _fold_tile(dst, row, chi, seg_start, s0, t):
    """``dst[s] = sum_e chi[e] row[seg_start[e] + s0 + s]`` for s < t: one character, one tile of free orbits.

    Slices, so that the loops index from 0 (no negative-index handling: they vectorise).
    """
    src = row[s0:s0 + t]
    c = chi[0]
    for s in range(t):
        dst[s] = c * src[s]
    for e in range(1, chi.shape[0]):
        c = chi[e]
        src = row[seg_start[e] + s0:seg_start[e] + s0 + t]
        for s in range(t):
            dst[s] += c * src[s]


@njit(**NJIT)
def _fold_row(row, gather, inv_stab, chi_r, chi_i, col_dest, base, is_cplx, out_r, out_i, n_free, seg_start):
    """Fold one assembled row (representative t against all N panels) for every character.

    ``out_c[t', col_dest[c, s]] = 1/|H_s| sum_g chi_c(g) row[gather[s, g]]``
    for each character c whose problem has t as an unknown, written from
    ``base[c]`` (the flat offset of that output row, -1 when t is not an
    unknown of c) in out_r and, for a complex character (``is_cplx[c]``), at
    the same offset in out_i. gather (R, |G|) the columns of the orbit of
    each representative, inv_stab (R,) the 1/|H_s|, ``chi_r + i chi_i``
    (n_chi, |G|) the characters; -1 in col_dest means "not an unknown of c".
    The |G| entries of an orbit are loaded once for all characters. Fast
    path: the first ``n_free`` representatives have free orbits and are
    unknowns of every character at columns 0 .. n_free - 1, and their images
    under element e are the contiguous columns ``seg_start[e] + s`` (see
    :func:`solve_potentials_symmetric`); their entries are folded by stride-1
    (vectorised) passes over the row, in tiles that stay in the L1 cache.
    """
    nr = gather.shape[0]
    m = gather.shape[1]
    nchar = chi_r.shape[0]
    v = np.empty(m)
    for s0 in range(0, n_free, _FOLD_TILE):
        s1 = min(s0 + _FOLD_TILE, n_free)
        t = s1 - s0
        for c in range(nchar):
            if base[c] < 0:
                continue
            _fold_tile(out_r[base[c] + s0:base[c] + s1], row, chi_r[c], seg_start, s0, t)
            if is_cplx[c]:
                _fold_tile(out_i[base[c] + s0:base[c] + s1], row, chi_i[c], seg_start, s0, t)
    for s in range(n_free, nr):
        h = inv_stab[s]
        for e in range(m):
            v[e] = row[gather[s, e]] * h
        for c in range(nchar):
            k = col_dest[c, s]
            if base[c] < 0 or k < 0:
                continue
            ar = 0.0
            for e in range(m):
                ar += chi_r[c, e] * v[e]
            out_r[base[c] + k] = ar
            if is_cplx[c]:
                ai = 0.0
                for e in range(m):
                    ai += chi_i[c, e] * v[e]
                out_i[base[c] + k] = ai


@njit(**NJIT_PARALLEL)
def _assemble_folded(row0, row1, table, tri, normals, centroids, areas, edges, neumann_t, near2, gather, inv_stab,
                     chi_r, chi_i, col_dest, offset, size, is_cplx, n_free, seg_start, out_r, out_i, out_rhs):
    """Rows row0 .. row1 - 1 (representatives) assembled and folded for every character at once.

    Each row of ``1/2 I - D`` and of ``-S @ neumann`` is computed by the dense
    solve's row kernel :func:`bem.operators._direct_row` into scratch of its
    own (N floats, in the L2 cache), and folded right away by
    :func:`_fold_row` into the flat folded matrices out_r / out_i (character
    c's ``size[c] x size[c]`` matrix from ``offset[c]``, row-major); the
    right-hand side of row r goes to ``out_rhs[r]``. No block of full rows is
    stored, so the rows are read from cache, not from memory. Each iteration
    writes only its own output rows.
    """
    n = tri.shape[0]
    nchar = chi_r.shape[0]
    for r in prange(row0, row1):
        row = np.empty(n)
        single = np.empty(n)
        exact = np.empty(n, dtype=np.bool_)
        _direct_row(r, table, tri, normals, centroids, areas, edges, neumann_t, near2, row, single, exact,
                    out_rhs[r])
        base = np.empty(nchar, dtype=np.int64)
        for c in range(nchar):
            d = col_dest[c, r]
            base[c] = offset[c] + d * size[c] if d >= 0 else -1
        _fold_row(row, gather, inv_stab, chi_r, chi_i, col_dest, base, is_cplx, out_r, out_i, n_free, seg_start)


@njit(**NJIT_PARALLEL_SUM)
def _folded_products(folded_r, folded_i, offset, size, is_cplx, pair_char, pair_cols, live, xt, out):
    """``out[j] = A_c xt[j]`` for every live column j of the folded problems listed, in one parallel pass.

    Column j belongs to problem c; A_c is the ``size[c] x size[c]`` folded matrix
    stored flat (row-major) from ``offset[c]`` in folded_r (and, for a complex
    problem, ``is_cplx[c]``, its imaginary part at the same offset in folded_i).
    A real column is ``xt[j, :n]``; a complex one is stacked ``[Re; Im]`` in
    ``xt[j, :2 n]`` and so is its product. The columns of a problem are taken in
    pairs (``pair_cols[p]`` of problem ``pair_char[p]``, -1 for none), so each
    matrix row is read once per pair (all columns of the usual rank-2
    projectors); each iteration does two rows of every problem listed (they
    share the loads of the columns). ``live`` (J,) bool: only those columns
    are computed (the other rows of out are left as they are). Memory-bound:
    one pass over the matrices of the problems with a live column.
    """
    n_max = 0
    for p in range(pair_char.shape[0]):
        n_max = max(n_max, size[pair_char[p]])
    for it in prange((n_max + 1) // 2):
        for p in range(pair_char.shape[0]):
            c = pair_char[p]
            n = size[c]
            i = 2 * it
            if i >= n:
                continue
            i2 = min(i + 1, n - 1)
            j0 = pair_cols[p, 0]
            j1 = pair_cols[p, 1]
            l0 = live[j0]
            l1 = j1 >= 0 and live[j1]
            if not (l0 or l1):
                continue
            xa = xt[j0 if l0 else j1]  # the columns read (a dead one is replaced by the live one)
            xb = xt[j1 if l1 else j0]
            ra = folded_r[offset[c] + i * n:offset[c] + (i + 1) * n]
            rb = folded_r[offset[c] + i2 * n:offset[c] + (i2 + 1) * n]
            if is_cplx[c]:
                ia = folded_i[offset[c] + i * n:offset[c] + (i + 1) * n]
                ib = folded_i[offset[c] + i2 * n:offset[c] + (i2 + 1) * n]
                xar = xa[:n]
                xai = xa[n:2 * n]
                xbr = xb[:n]
                xbi = xb[n:2 * n]
                # rows i and i2, real and imaginary parts, columns a (j0) and b (j1)
                ra_ar = 0.0
                ra_ai = 0.0
                ra_br = 0.0
                ra_bi = 0.0
                rb_ar = 0.0
                rb_ai = 0.0
                rb_br = 0.0
                rb_bi = 0.0
                for k in range(n):
                    p_r = ra[k]
                    p_i = ia[k]
                    q_r = rb[k]
                    q_i = ib[k]
                    u_r = xar[k]
                    u_i = xai[k]
                    v_r = xbr[k]
                    v_i = xbi[k]
                    ra_ar += p_r * u_r - p_i * u_i
                    ra_ai += p_i * u_r + p_r * u_i
                    ra_br += p_r * v_r - p_i * v_i
                    ra_bi += p_i * v_r + p_r * v_i
                    rb_ar += q_r * u_r - q_i * u_i
                    rb_ai += q_i * u_r + q_r * u_i
                    rb_br += q_r * v_r - q_i * v_i
                    rb_bi += q_i * v_r + q_r * v_i
                if l0:
                    out[j0, i] = ra_ar
                    out[j0, n + i] = ra_ai
                    out[j0, i2] = rb_ar
                    out[j0, n + i2] = rb_ai
                if l1:
                    out[j1, i] = ra_br
                    out[j1, n + i] = ra_bi
                    out[j1, i2] = rb_br
                    out[j1, n + i2] = rb_bi
            else:
                s_a = 0.0
                s_b = 0.0
                t_a = 0.0
                t_b = 0.0
                for k in range(n):
                    p_r = ra[k]
                    q_r = rb[k]
                    u = xa[k]
                    v = xb[k]
                    s_a += p_r * u
                    s_b += p_r * v
                    t_a += q_r * u
                    t_b += q_r * v
                if l0:
                    out[j0, i] = s_a
                    out[j0, i2] = t_a
                if l1:
                    out[j1, i] = s_b
                    out[j1, i2] = t_b


@njit(**NJIT)
def _dot(a, b):
    """``a . b`` by four interleaved partial sums (a fixed order: the sums pipeline without reassociation)."""
    n = a.shape[0]
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    k = 0
    while k + 4 <= n:
        s0 += a[k] * b[k]
        s1 += a[k + 1] * b[k + 1]
        s2 += a[k + 2] * b[k + 2]
        s3 += a[k + 3] * b[k + 3]
        k += 4
    while k < n:
        s0 += a[k] * b[k]
        k += 1
    return (s0 + s1) + (s2 + s3)


@njit(**NJIT)
def _arnoldi_step(basis, m, live, w, hess, cs, sn, g, tol):
    """Step m of GMRES for every live column j: orthogonalise ``w[j]``, rotate, test, extend the basis.

    basis (restart + 1, J, L) the Krylov vectors, w (J, L) the products of
    ``basis[m]``; for each live column the new vector is orthogonalised
    against ``basis[0 .. m, j]`` by classical Gram-Schmidt twice (CGS2), its
    Hessenberg column rotated by the previous Givens rotations ``(cs, sn)[:m, j]``
    and a new one that zeroes its last entry, applied to the residual vector g
    (restart + 1, J) too. A column stops (``live[j] = False``) once
    ``|g[m + 1, j]| <= tol[j]`` (the GMRES residual estimate) or at a
    breakdown; else ``basis[m + 1, j]`` is the normalised vector.
    """
    nj = w.shape[0]
    length = w.shape[1]
    col = np.empty(2 * (m + 2))  # the Hessenberg column, then the projections of a sweep
    for j in range(nj):
        if not live[j]:
            continue
        wj = w[j]
        for i in range(m + 2):
            col[i] = 0.0
        for sweep in range(2):
            for i in range(m + 1):
                col[i + m + 2] = _dot(basis[i, j], wj)  # classical: every projection from the same w
            for i in range(m + 1):
                h = col[i + m + 2]
                col[i] += h
                v = basis[i, j]
                for k in range(length):
                    wj[k] -= h * v[k]
        wnorm = math.sqrt(_dot(wj, wj))
        col[m + 1] = wnorm
        for i in range(m):
            t = cs[i, j] * col[i] + sn[i, j] * col[i + 1]
            col[i + 1] = -sn[i, j] * col[i] + cs[i, j] * col[i + 1]
            col[i] = t
        rr = math.hypot(col[m], col[m + 1])
        cs[m, j] = col[m] / rr
        sn[m, j] = col[m + 1] / rr
        col[m] = rr
        col[m + 1] = 0.0
        for i in range(m + 2):
            hess[i, m, j] = col[i]
        g[m + 1, j] = -sn[m, j] * g[m, j]
        g[m, j] = cs[m, j] * g[m, j]
        if abs(g[m + 1, j]) <= tol[j] or wnorm == 0.0:
            live[j] = False
        else:
            nxt = basis[m + 1, j]
            for k in range(length):
                nxt[k] = wj[k] / wnorm


def _lockstep_gmres(product, rhs: np.ndarray, rtol: float = SUB_RTOL, restart: int = 60,
                    max_products: int = 300) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Restarted GMRES (Saad & Schultz 1986) on each row of ``rhs``, all in lockstep: one product per step.

    rhs (J, L): J right-hand sides (rows; those of a shorter problem padded with
    zeros). Every column has its own Krylov space, Givens rotations and
    stopping test (``|b - A x| / |b| <= rtol`` by GMRES's own residual
    estimate, checked explicitly only at a restart), as in
    :func:`bem.matrix_free.block_gmres` with ``verify=False``, but one call
    ``product(x, live)`` (x (J, L), live (J,) bool; returns (J, L), rows not
    live ignored) serves the live columns of *all* problems: one parallel pass
    over every folded matrix per step instead of one per problem. The
    orthogonalisation and rotations of a step are one compiled call
    (:func:`_arnoldi_step`).
    Returns (x (J, L), products per column (J,), residual per column (J,)).
    """
    nj, length = rhs.shape
    x = np.zeros((nj, length))
    bnorm = np.linalg.norm(rhs, axis=1)
    bnorm[bnorm == 0.0] = 1.0
    tol = 0.5 * rtol * bnorm
    products = np.zeros(nj, dtype=np.int64)
    residual = np.full(nj, np.inf)
    r = rhs.copy()
    todo = np.ones(nj, dtype=bool)
    first = True
    basis = np.empty((restart + 1, nj, length))
    hess = np.zeros((restart + 1, restart, nj))
    cs = np.zeros((restart, nj))
    sn = np.zeros((restart, nj))
    g = np.zeros((restart + 1, nj))
    while True:
        if not todo.any():
            return x, products, residual
        if not first:
            r[todo] = rhs[todo] - product(x, todo)[todo]
            products[todo] += 1
        first = False
        beta = np.linalg.norm(r, axis=1)
        residual[todo] = (beta / bnorm)[todo]
        todo &= (residual > rtol) & (products < max_products)
        if not todo.any():
            return x, products, residual
        live = todo.copy()
        basis[0] = r / np.where(live, beta, 1.0)[:, None]
        g[:] = 0.0
        g[0] = np.where(live, beta, 0.0)
        steps = np.zeros(nj, dtype=np.int64)
        for m in range(restart):
            w = product(basis[m], live)
            products[live] += 1
            steps[live] = m + 1
            _arnoldi_step(basis, m, live, w, hess, cs, sn, g, np.where(products >= max_products, np.inf, tol))
            if not live.any():
                break
        for j in np.flatnonzero(todo):
            k = steps[j]
            y = scipy.linalg.solve_triangular(hess[:k, :k, j], g[:k, j], check_finite=False)
            x[j] += y @ basis[:k, j]
        estimate = np.abs(g[steps, np.arange(nj)]) / bnorm
        converged = todo & (estimate <= rtol)
        residual[converged] = estimate[converged]
        todo &= ~converged  # as verify=False: GMRES's estimate is trusted, no product to check it


def _range_basis(projector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``P.T = U @ V`` with U (6, r), V (r, 6), r the rank of the 6 x 6 projector ``P``.

    The right-hand side ``b @ P.T`` of a character is then ``(b @ U) @ V``:
    only r independent columns need a solve (r = 2 for each character of a
    k-fold rotation that carries modes, instead of 4 live columns).
    """
    u, s, vh = np.linalg.svd(projector.T)
    r = int(np.sum(s > 1e-9 * max(1.0, float(s[0]))))
    return u[:, :r] * s[:r], vh[:r]


def _zeros(count: int) -> np.ndarray:
    """``count`` zero float64 in private anonymous memory of ordinary 4 KiB pages.

    Same as ``np.zeros(count)`` except for large arrays: numpy asks for
    transparent huge pages, whose first touch was measured to stall for
    seconds on these virtual machines (see ``bem.operators._allocate_matrix``);
    anonymous mmap pages are zero-filled by the kernel. Measured for the 50 MB of
    the C2v folded matrices at 5k panels (fresh processes, best of 3): huge pages
    0.09-0.18 s per solve (the fold stalling 20-110 ms on the first touch), 4 KiB
    pages 0.11-0.12 s; hence from 4 MiB on, not only above 64 MiB.
    """
    import mmap

    if count * 8 < (4 << 20):  # numpy asks for huge pages from 4 MiB
        return np.zeros(max(count, 1))
    try:
        buffer = mmap.mmap(-1, count * 8, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    except (MemoryError, OSError) as exc:
        raise MemoryError(f"The folded BEM matrices need {count * 8 / 1e9:.2f} GB, which could not be allocated "
                          f"({exc}); use a coarser mesh or the matrix-free solver (method='matrix-free').") from None
    return np.frombuffer(buffer, dtype=np.float64)


def _lu_folded(ar: np.ndarray, ai: np.ndarray | None, rhs: np.ndarray) -> np.ndarray:
    """Solve one folded problem ``(ar + i ai) x = rhs`` (``ai`` None: real) by dense LU."""
    matrix = ar if ai is None else ar + 1j * ai
    lu = scipy.linalg.lu_factor(matrix, check_finite=False)
    return scipy.linalg.lu_solve(lu, rhs, check_finite=False)


def _cache_groups(matrix_bytes: list[int], budget: int) -> list[list[int]]:
    """Consecutive problems grouped so that each group's matrices take at most ``budget`` bytes (>= 1 each)."""
    groups: list[list[int]] = []
    used = budget + 1
    for c, nbytes in enumerate(matrix_bytes):
        if used + nbytes > budget:
            groups.append([])
            used = 0
        groups[-1].append(c)
        used += nbytes
    return groups


def _solve_all_folded(folded_r: np.ndarray, folded_i: np.ndarray, offset: np.ndarray, sizes: np.ndarray,
                      is_cplx: np.ndarray, rhs: list[np.ndarray]) -> tuple[list[np.ndarray | None], int]:
    """Every folded problem ``A_c x = rhs[c]`` (rhs[c] (n_c, r_c), complex for a complex c) by lockstep GMRES.

    The problems are taken in groups whose matrices fit in ``_CACHE_BYTES``
    (:func:`_cache_groups`); the columns of a group are iterated together by
    :func:`_lockstep_gmres` with the one-pass product :func:`_folded_products`
    (complex columns stacked as real and imaginary parts), each to
    ``SUB_RTOL``: one product per step for the group, and its matrices are
    read from the cache after the first step. Returns the solutions (None for
    a problem whose GMRES stalled: the caller solves it by LU) and the GMRES
    products summed over the problems (a problem counts the steps in which one
    of its columns was live).
    """
    solutions: list[np.ndarray | None] = [None] * len(rhs)
    total = 0
    matrix_bytes = [(16 if is_cplx[c] else 8) * int(sizes[c]) ** 2 for c in range(len(rhs))]
    for group in _cache_groups(matrix_bytes, _CACHE_BYTES):
        owner = []  # (problem, column) of each GMRES column
        pairs = []
        for c in group:
            js = list(range(len(owner), len(owner) + rhs[c].shape[1]))
            owner += [(c, q) for q in range(rhs[c].shape[1])]
            pairs += [(c, js[q], js[q + 1] if q + 1 < len(js) else -1) for q in range(0, len(js), 2)]
        for c in group:
            if rhs[c].shape[1] == 0:
                solutions[c] = np.zeros(rhs[c].shape, dtype=rhs[c].dtype)
        if not owner:
            continue
        length = max((2 if is_cplx[c] else 1) * int(sizes[c]) for c, _ in owner)
        stacked = np.zeros((len(owner), length))
        for j, (c, q) in enumerate(owner):
            n = int(sizes[c])
            stacked[j, :n] = rhs[c][:, q].real
            if is_cplx[c]:
                stacked[j, n:2 * n] = rhs[c][:, q].imag
        pair_char = np.array([p[0] for p in pairs], dtype=np.int64)
        pair_cols = np.array([p[1:] for p in pairs], dtype=np.int64).reshape(-1, 2)

        def product(x, live, pair_char=pair_char, pair_cols=pair_cols):
            out = np.zeros_like(x)  # the padding of a shorter problem's columns stays 0
            _folded_products(folded_r, folded_i, offset, sizes, is_cplx, pair_char, pair_cols, live, x, out)
            return out

        x, products, residual = _lockstep_gmres(product, stacked, rtol=SUB_RTOL)
        for c in group:
            js = [j for j, (cc, _) in enumerate(owner) if cc == c]
            if not js:
                continue
            total += int(products[js].max())
            worst = float(residual[js].max())
            if not worst <= 10.0 * SUB_RTOL:
                log.info("folded GMRES stalled at residual %.2e; solving by LU", worst)
                continue
            n = int(sizes[c])
            f = x[js, :n].T
            if is_cplx[c]:
                f = f + 1j * x[js, n:2 * n].T
            solutions[c] = f
    return solutions, total


def _permuted_geometry(geometry: PanelGeometry, order: np.ndarray) -> PanelGeometry:
    """The geometry of the panels ``order`` (a permutation): every per-panel array reindexed.

    Equal, bit for bit, to ``PanelGeometry.from_mesh(vertices, faces[order])`` (each
    field is computed panel by panel), without validating and recomputing the mesh again.
    """
    values = {}
    for f in fields(PanelGeometry):
        a = getattr(geometry, f.name)
        values[f.name] = np.ascontiguousarray(np.take(a, order, axis=1 if f.name == "table" else 0))
    return PanelGeometry(**values)


#: Wall-clock seconds of the stages of the last :func:`solve_potentials_symmetric` call (a profile, not API):
#: "geometry", "plan" (symmetry_reduction), "order", "reordered_geometry", "setup", "assembly" (rows
#: assembled and folded together), "solve" (the folded problems), "expand".
PROFILE: dict = {}
_stage_clock = [0.0]


def _stage(name: str | None) -> None:
    t = time.perf_counter()
    if name is not None:
        PROFILE[name] = t - _stage_clock[0]
    _stage_clock[0] = t


def solve_potentials_symmetric(vertices, faces, point=(0.0, 0.0, 0.0), group: SymmetryGroup | None = None,
                               progress: bool = False, rule: QuadratureRule = DEFAULT_RULE,
                               rtol: float = INVARIANCE_RTOL,
                               reduction: SymmetryReduction | None = None,
                               sub_solver: str = "gmres") -> PotentialSolution:
    """The six radiation problems solved on the fundamental part of a symmetric mesh.

    Same inputs and output as :func:`bem.solver.solve_potentials` (vertices
    (n, 3) m, faces (m, 3) outward, ``point`` the reference point O in m),
    plus ``group`` (a :class:`kirchhoff.symmetry.SymmetryGroup`, e.g. from
    :func:`hulls.symmetry.declared_symmetry`; None detects it from the mesh),
    ``rtol`` (invariance tolerance relative to the mesh size), an optional
    precomputed ``reduction`` from :func:`symmetry_reduction`, and
    ``sub_solver``: "gmres" (default: GMRES to ``SUB_RTOL`` on each folded
    system with the memory-bound product of :mod:`bem.operators`; falls back
    to LU if it stalls) or "lu" (dense LU per problem; on a busy 2-core
    machine multithreaded LAPACK right after the numba assembly was measured
    up to 20x slower than its single-thread time). O need not be
    fixed by the group: the problems are solved about the group centre C and
    the rotation columns moved to O exactly (they are linear in O).

    Returns a :class:`bem.solver.PotentialSolution` (potentials (N, 6) in the
    original panel order, seed order (p, q, r, u, v, w)) with
    ``method = "symmetric:<group name>"``, ``iterations`` the GMRES products
    summed over the problems (0 with LU) and ``residual = NaN`` (each problem
    is solved to ``SUB_RTOL``).
    """
    _stage(None)
    PROFILE.clear()
    p = _check_point(point)
    if sub_solver not in ("gmres", "lu"):
        raise ValueError(f"sub_solver must be 'gmres' or 'lu', got {sub_solver!r}.")
    geometry = PanelGeometry.from_mesh(vertices, faces)
    t0 = time.perf_counter()
    _stage('geometry')
    red = reduction if reduction is not None else symmetry_reduction(geometry, group, vertices, faces, rtol)
    if red.perms.shape[1] != geometry.n_panels:
        raise ValueError(f"The `reduction` was planned for {red.perms.shape[1]} panels, the mesh has "
                         f"{geometry.n_panels}; plan it with symmetry_reduction on this mesh.")
    center = red.group.center
    _stage('plan')
    # representatives with a free orbit first (the fast path of _fold_row); local copies in that order
    rep_perm = np.argsort(red.stabiliser_size > 1, kind="stable")
    reps = red.representatives[rep_perm]
    orbits = red.orbits[rep_perm]
    allowed = red.allowed[:, rep_perm]
    stab_size = red.stabiliser_size[rep_perm]
    n_free = int(np.sum(stab_size == 1))
    n_rep = reps.size
    # Panels reordered with the representatives first, so that their rows are rows 0 .. R-1 of a
    # geometry that the (row-range) assembly kernels accept; `where[i]` is panel i's new position.
    # Further panels follow element by element (the images of every representative under g_1, then
    # g_2, ...), so that the columns of each orbit element are contiguous for the fold.
    seen = np.zeros(geometry.n_panels, dtype=bool)
    parts = []
    # The images of the free representatives come first in each element's part (they are never seen
    # before), so those of element e are the contiguous columns seg_start[e] + s, s < n_free.
    seg_start = np.zeros(red.group.order, dtype=np.int64)
    at = 0
    for e in range(red.group.order):
        col = orbits[:, e]
        fresh = col[~seen[col]]
        seg_start[e] = at
        parts.append(fresh)
        at += fresh.size
        seen[col] = True
    order = np.concatenate(parts)
    where = np.empty_like(order)
    where[order] = np.arange(order.size)
    _stage('order')
    reordered = _permuted_geometry(geometry, order)
    q_center = neumann_data(reordered.centroids, reordered.normals, center)
    _stage('reordered_geometry')
    # column layout of each character's problem: allowed representatives, in order
    col_index = [np.flatnonzero(a) for a in allowed]
    row_pos = []
    for a in allowed:
        pos = np.full(n_rep, -1, dtype=np.int64)
        pos[a] = np.arange(int(a.sum()))
        row_pos.append(pos)
    complex_chi = red.is_complex
    n_chi = len(col_index)
    sizes = np.array(red.problem_sizes, dtype=np.int64)
    offset = np.zeros(n_chi, dtype=np.int64)
    offset[1:] = np.cumsum(sizes * sizes)[:-1]
    folded_r = _zeros(int(np.sum(sizes * sizes)))  # every folded matrix, flat, row-major
    # imaginary parts at the same offsets as the real parts (allocated only if a character is complex)
    out_i_view = _zeros(folded_r.size if complex_chi.any() else 1)
    gather = np.ascontiguousarray(where[orbits])  # (R, |G|) columns of each orbit in the reordered rows
    inv_stab = 1.0 / stab_size.astype(np.float64)
    chi_r = np.ascontiguousarray(red.characters.real)
    chi_i = np.ascontiguousarray(red.characters.imag)
    col_dest = np.ascontiguousarray(np.stack(row_pos)) if n_chi else np.zeros((0, n_rep), dtype=np.int64)
    rhs_rep = np.empty((n_rep, 6))
    g = reordered
    qt = np.ascontiguousarray(q_center.T)
    near2 = rule.near2
    starts = range(0, n_rep, _BLOCK_ROWS)
    if progress:
        from tqdm.auto import tqdm

        starts = tqdm(starts, desc=f"BEM assembly ({red.group.name})", unit="block",
                      total=math.ceil(n_rep / _BLOCK_ROWS))
    _stage('setup')
    for r0 in starts:
        _assemble_folded(r0, min(r0 + _BLOCK_ROWS, n_rep), g.table, g.tri, g.normals, g.centroids, g.areas,
                         g.edges, qt, near2, gather, inv_stab, chi_r, chi_i, col_dest, offset, sizes, complex_chi,
                         n_free, seg_start, folded_r, out_i_view, rhs_rep)
    _stage('assembly')

    def check_finite(name, arrays):
        if not all(math.isfinite(float(np.sum(a))) for a in arrays):  # a NaN or inf entry spoils the sum
            raise BemNumericalError(
                f"The {name} holds NaN/inf. This could be due to overlapping or degenerate panels, or a "
                "collocation point lying on another panel: check the mesh for duplicate faces and "
                "self-intersections (trimesh: mesh.is_watertight, mesh.is_winding_consistent)."
            )

    check_finite("BEM right-hand side", [rhs_rep])
    # the folded matrices are checked only if a solution is not finite (a NaN entry makes it NaN)
    t1 = time.perf_counter()
    phi_rep = np.zeros((n_rep, 6))
    # P.T = u @ v: only rank(P) columns are solved (a real character has a real projector)
    bases = [_range_basis(red.projectors[c] if complex_chi[c] else red.projectors[c].real) for c in range(n_chi)]
    rhs_c = [np.ascontiguousarray(rhs_rep[col_index[c]] @ bases[c][0]) for c in range(n_chi)]
    if sub_solver == "gmres":
        solutions, iterations = _solve_all_folded(folded_r, out_i_view, offset, sizes, complex_chi, rhs_c)
    else:
        solutions, iterations = [None] * n_chi, 0
    for c in range(n_chi):
        s = int(sizes[c])
        span = slice(int(offset[c]), int(offset[c]) + s * s)
        ar = folded_r[span].reshape(s, s)
        ai = out_i_view[span].reshape(s, s) if complex_chi[c] else None
        f = solutions[c] if solutions[c] is not None else _lu_folded(ar, ai, rhs_c[c])
        if not np.all(np.isfinite(f)):
            check_finite("BEM matrix", [ar] if ai is None else [ar, ai])
        f = f @ bases[c][1]
        phi_rep[col_index[c]] += 2.0 * f.real if red.conjugate_pair[c] else f.real
    del folded_r, out_i_view
    # expand to every panel: phi[perm_g(r)] = Ad_g phi[r]
    _stage('solve')
    phi_c = np.empty((geometry.n_panels, 6))
    for e in range(red.group.order):
        phi_c[orbits[:, e]] = phi_rep @ red.actions[e].T
    # move the rotation columns from C to O: (c - O) x n = (c - C) x n + (C - O) x n
    shift = np.cross(np.eye(3), center - p).T  # shift[b, a] = (e_a x (C - O))_b
    phi = phi_c.copy()
    phi[:, :3] += phi_c[:, 3:] @ shift
    _stage('expand')
    t2 = time.perf_counter()
    if not np.all(np.isfinite(phi)):
        raise ValueError("The potentials hold NaN/inf: a reduced BEM system is singular. This could be due to "
                         "overlapping or degenerate panels, or a mesh that is not closed; check mesh.is_watertight, "
                         "or compare with method='direct'.")
    return potential_solution(
        vertices, faces, potentials=phi, neumann=neumann_data(geometry.centroids, geometry.normals, p), geometry=geometry, point=p,
        method=f"symmetric:{red.group.name}", iterations=int(iterations), residual=float("nan"),
        time_assembly_s=t1 - t0, time_solve_s=t2 - t1,
    )
