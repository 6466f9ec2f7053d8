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
block of rows is folded for every character in one pass (:func:`_fold_rows`:
the |G| entries of an orbit are read once). Each folded problem is solved by
GMRES with a one-pass product (the complex ones by :func:`_complex_product`,
reading the real and imaginary parts once per product), on only
rank(P_chi) right-hand sides: ``b P_chi^T = (b U) V`` (2 per character for
a k-fold rotation instead of 4 live columns), so all problems together
solve 6 columns, each product costing N^2/|G|^2 (real) or 4 N^2/|G|^2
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

import logging
import math
import time
from dataclasses import dataclass, fields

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
    double_layer_operator,
    single_layer_operator,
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
#: Rows of the representative panels assembled per kernel call.
_BLOCK_ROWS = 256
#: Relative residual to which each folded problem is solved by GMRES (the full GMRES solve: 1e-10).
SUB_RTOL = 1e-11
#: Output columns folded per tile by :func:`_fold_rows` (4 KiB of float64: a tile and the block
#: entries it reads stay in the L1 cache across the |G| passes).
_FOLD_TILE = 512
#: Two group elements / character values are equal below this.
_EXACT = 1e-7


class MeshNotInvariantError(ValueError):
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
@njit(**NJIT)
def _vertex_miss(image, tri, idx):
    """``out[i]``: the largest distance from a vertex of ``image[i]`` to the nearest vertex of panel ``idx[i]``.

    image, tri (N, 9) the three vertices of each panel (m); idx (N,) int64.
    """
    n = image.shape[0]
    out = np.empty(n)
    for i in range(n):
        j = idx[i]
        worst = 0.0
        for a in range(3):
            best = np.inf
            for b in range(3):
                d2 = 0.0
                for c in range(3):
                    d = image[i, 3 * a + c] - tri[j, 3 * b + c]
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
    corners = g.tri.reshape(n, 3, 3)
    perms = np.empty((group.order, n), dtype=np.int64)
    done: list[int] = []  # elements whose panel map is known (not the identity)
    for e, Q in enumerate(group.elements):
        if np.array_equal(Q, np.eye(3)):  # the identity maps every panel onto itself
            perms[e] = np.arange(n)
            continue
        mapped = c0 + (g.centroids - c0) @ Q.T
        # Q = Q_a Q_b for two elements already mapped: the candidate map is perm_a o perm_b (then checked
        # like a nearest-centroid one; the KD-tree query only where no product is known or it fails)
        idx = next((perms[a][perms[b]] for a in done for b in done
                    if np.abs(group.elements[a] @ group.elements[b] - Q).max() < _EXACT), None)
        if idx is not None:
            dist = np.sqrt(((mapped - g.centroids[idx]) ** 2).sum(axis=1))
            if dist.max() > tol:
                idx = None
        if idx is None:
            if tree is None:
                tree = cKDTree(g.centroids)
            dist, idx = tree.query(mapped)
        problem = None
        worst = int(np.argmax(dist))
        if dist[worst] > tol:
            problem = (f"panel {worst} (centroid {np.round(g.centroids[worst], 6).tolist()} m) maps to a point "
                       f"{dist[worst]:.3g} m from the nearest panel centroid")
        else:
            image = c0 + (corners - c0) @ Q.T  # (n, 3, 3)
            vdist = _vertex_miss(np.ascontiguousarray(image.reshape(n, 9)), g.tri, idx)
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
        """Bytes of the folded matrices (the peak of the solve, besides O(N) arrays and one row block)."""
        n = self.perms.shape[1]
        folded = sum((16 if c else 8) * s * s for s, c in zip(self.problem_sizes, self.is_complex))
        return int(folded + 2 * 8 * _BLOCK_ROWS * n)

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
    """A :class:`bem.solver.PotentialSolution` from its values, with the mesh as given if the type carries it."""
    names = {f.name for f in fields(PotentialSolution)}
    if "vertices" in names:
        values["vertices"] = np.array(vertices, dtype=np.float64)
    if "faces" in names:
        values["faces"] = np.array(faces, dtype=np.int64)
    return PotentialSolution(**values)


def _check_point(point) -> np.ndarray:
    p = None if isinstance(point, str) else np.asarray(point, dtype=np.float64)
    if p is None or p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"Expected `point` as three finite body coordinates in m, got {point!r}.")
    return p


@njit(**NJIT_PARALLEL)
def _fold_rows(block, gather, inv_stab, chi_r, chi_i, row_dest, col_dest, offset, size, is_cplx, out_r, out_i,
               n_free, seg_start):
    """Fold assembled rows for every character in one pass over the block.

    ``out_c[row_dest[c, t], col_dest[c, s]] = 1/|H_s| sum_g chi_c(g) block[t, gather[s, g]]``
    for each character c, with block (b, N) the rows of representatives
    against all panels, gather (R, |G|) the columns of the orbit of each
    representative, inv_stab (R,) the 1/|H_s|, ``chi_r + i chi_i`` (n_chi, |G|)
    the characters. Each output matrix c is stored flat (row-major,
    ``size[c]`` columns) from ``offset[c]`` in out_r, its imaginary part
    (complex characters only, ``is_cplx[c]``) at the same offset in out_i;
    -1 in row_dest / col_dest means "not an unknown of c". The |G| entries
    of an orbit are loaded once for all characters; with the panels ordered
    orbit-element by orbit-element (see :func:`solve_potentials_symmetric`)
    ``gather[s, g]`` grows with s, so each of the |G| streams of loads is
    sequential. Fast path: the first ``n_free`` representatives have free
    orbits and are unknowns of every character at columns 0 .. n_free - 1,
    and their images under element e are the contiguous columns
    ``seg_start[e] + s``; their entries are folded by stride-1 (vectorised)
    passes over the row. Each iteration writes only its own output rows.
    """
    nb = block.shape[0]
    nr = gather.shape[0]
    m = gather.shape[1]
    nchar = row_dest.shape[0]
    for t in prange(nb):
        v = np.empty(m)
        base = np.empty(nchar, dtype=np.int64)
        for c in range(nchar):
            d = row_dest[c, t]
            base[c] = offset[c] + d * size[c] if d >= 0 else -1
        for s0 in range(0, n_free, _FOLD_TILE):  # tiles of the output row: its updates stay in L1
            s1 = min(s0 + _FOLD_TILE, n_free)
            for c in range(nchar):
                if base[c] < 0:
                    continue
                b0 = base[c]
                cr = chi_r[c, 0]
                for s in range(s0, s1):
                    out_r[b0 + s] = cr * block[t, s]
                for e in range(1, m):
                    cr = chi_r[c, e]
                    g0 = seg_start[e]
                    for s in range(s0, s1):
                        out_r[b0 + s] += cr * block[t, g0 + s]
                if is_cplx[c]:
                    ci = chi_i[c, 0]
                    for s in range(s0, s1):
                        out_i[b0 + s] = ci * block[t, s]
                    for e in range(1, m):
                        ci = chi_i[c, e]
                        g0 = seg_start[e]
                        for s in range(s0, s1):
                            out_i[b0 + s] += ci * block[t, g0 + s]
        for s in range(n_free, nr):
            h = inv_stab[s]
            for e in range(m):
                v[e] = block[t, gather[s, e]] * h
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


@njit(**NJIT_PARALLEL_SUM)
def _complex_product(ar, ai, xt, out):
    """``out = [Ar Xr - Ai Xi | Ai Xr + Ar Xi]`` for xt = [Xr | Xi].T (2k, n), one pass over Ar and Ai.

    ar, ai (n, n) the real and imaginary parts of a folded complex matrix;
    out (n, 2k). Memory-bound: each matrix row is read once for all columns.
    """
    n = ar.shape[0]
    kk = xt.shape[0] // 2
    for i in prange(n):
        for c in range(kk):
            s_rr = 0.0
            s_ii = 0.0
            s_ir = 0.0
            s_ri = 0.0
            for j in range(n):
                a = ar[i, j]
                b = ai[i, j]
                xr = xt[c, j]
                xi = xt[kk + c, j]
                s_rr += a * xr
                s_ii += b * xi
                s_ir += b * xr
                s_ri += a * xi
            out[i, c] = s_rr - s_ii
            out[i, kk + c] = s_ir + s_ri


@njit(**NJIT_PARALLEL_SUM)
def _complex_product2(ar, ai, xt, out):
    """:func:`_complex_product` for two complex columns, xt = [Xr | Xi].T (4, n), out (n, 4).

    Both columns in one loop over j (eight independent sums): each matrix row is
    loaded once from cache instead of once per column (measured 20 % faster at
    3504 unknowns, the C4 problem of 14k panels).
    """
    n = ar.shape[0]
    for i in prange(n):
        rr0 = 0.0
        ii0 = 0.0
        ir0 = 0.0
        ri0 = 0.0
        rr1 = 0.0
        ii1 = 0.0
        ir1 = 0.0
        ri1 = 0.0
        for j in range(n):
            a = ar[i, j]
            b = ai[i, j]
            x0 = xt[0, j]
            x1 = xt[1, j]
            y0 = xt[2, j]
            y1 = xt[3, j]
            rr0 += a * x0
            ii0 += b * y0
            ir0 += b * x0
            ri0 += a * y0
            rr1 += a * x1
            ii1 += b * y1
            ir1 += b * x1
            ri1 += a * y1
        out[i, 0] = rr0 - ii0
        out[i, 1] = rr1 - ii1
        out[i, 2] = ir0 + ri0
        out[i, 3] = ir1 + ri1


@njit(**NJIT_PARALLEL_SUM)
def _real_product2(a, xt, out):
    """``out = a @ xt.T`` for two columns: a (n, n), xt (2, n), out (n, 2); one pass over a.

    Two rows per iteration share the loads of xt (four independent sums). The real
    folded problems have rank(P_chi) <= 2 right-hand sides; padding them to the six
    columns of :func:`bem.operators.matmat6` triples the multiply-adds per matrix entry.
    """
    n = a.shape[0]
    m = a.shape[1]
    for ib in prange((n + 1) // 2):
        i = 2 * ib
        k = min(i + 1, n - 1)
        s0 = 0.0
        s1 = 0.0
        t0 = 0.0
        t1 = 0.0
        for j in range(m):
            p = a[i, j]
            q = a[k, j]
            x0 = xt[0, j]
            x1 = xt[1, j]
            s0 += p * x0
            s1 += p * x1
            t0 += q * x0
            t1 += q * x1
        out[i, 0] = s0
        out[i, 1] = s1
        out[k, 0] = t0
        out[k, 1] = t1


def _real_product(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``a @ v`` for a real folded matrix and v (n, k): :func:`_real_product2` for k <= 2, else matmat6."""
    k = v.shape[1]
    if k > 2:
        import bem.operators as ops

        product = getattr(ops, "matmat6", None)
        return product(a, v) if product is not None and k <= 6 else a @ v
    xt = np.zeros((2, v.shape[0]))
    xt[:k] = v.T
    out = np.empty((a.shape[0], 2))
    _real_product2(a, xt, out)
    return out[:, :k]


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


def _solve_folded(ar: np.ndarray, ai: np.ndarray | None, rhs: np.ndarray, sub_solver: str
                  ) -> tuple[np.ndarray, int]:
    """Solve one folded problem ``(ar + i ai) x = rhs`` (``ai`` None: real); returns (x, GMRES products).

    GMRES products: :func:`bem.operators.matmat6` (one pass over the matrix)
    for a real problem, :func:`_complex_product` (one pass over both parts)
    for a complex one, whose real and imaginary parts GMRES sees stacked.
    """
    if sub_solver not in ("gmres", "lu"):
        raise ValueError(f"sub_solver must be 'gmres' or 'lu', got {sub_solver!r}.")
    n = ar.shape[0]
    if sub_solver == "gmres":
        from bem.matrix_free import block_gmres

        if ai is not None:
            def matvec(v):  # (Ar + i Ai)(vr + i vi), real and imaginary parts stacked
                k = v.shape[1]
                if k <= 2:  # the usual case (rank(P_chi) = 2): both columns in one pass, padded
                    xt = np.zeros((4, n))
                    xt[:k] = v[:n].T
                    xt[2:2 + k] = v[n:].T
                    out = np.empty((n, 4))
                    _complex_product2(ar, ai, xt, out)
                    return np.vstack([out[:, :k], out[:, 2:2 + k]])
                xt = np.empty((2 * k, n))
                xt[:k] = v[:n].T
                xt[k:] = v[n:].T
                out = np.empty((n, 2 * k))
                _complex_product(ar, ai, xt, out)
                return np.vstack([out[:, :k], out[:, k:]])

            y, products, residual = block_gmres(matvec, np.vstack([rhs.real, rhs.imag]), rtol=SUB_RTOL,
                                                restart=60, max_products=300, verify=False)
            x = y[:n] + 1j * y[n:]
        else:
            x, products, residual = block_gmres(lambda v: _real_product(ar, v), np.ascontiguousarray(rhs),
                                                rtol=SUB_RTOL, restart=60, max_products=300, verify=False)
        if residual <= 10.0 * SUB_RTOL:
            return x, products
        log.info("folded GMRES stalled at residual %.2e; solving by LU", residual)
    matrix = ar if ai is None else ar + 1j * ai
    lu = scipy.linalg.lu_factor(matrix, check_finite=False)
    return scipy.linalg.lu_solve(lu, rhs, check_finite=False), 0


def _permuted_geometry(geometry: PanelGeometry, order: np.ndarray) -> PanelGeometry:
    """The geometry of the panels ``order`` (a permutation): every per-panel array reindexed.

    Equal, bit for bit, to ``PanelGeometry.from_mesh(vertices, faces[order])`` (each
    field is computed panel by panel), without validating and recomputing the mesh again.
    """
    values = {}
    for f in fields(PanelGeometry):
        a = getattr(geometry, f.name)
        values[f.name] = np.ascontiguousarray(a[:, order] if f.name == "table" else a[order])
    return PanelGeometry(**values)


def _row_assembler(geometry: PanelGeometry, neumann: np.ndarray, rule: QuadratureRule):
    """``f(row0, out_matrix, out_rhs)``: rows row0 .. row0 + m of ``1/2 I - D`` and of ``-S @ neumann``.

    Uses the fused row kernel of :mod:`bem.operators` (the one ``assemble_direct``
    runs, so the folded rows are exactly the full solve's rows), binding its
    arguments by name from the geometry; if its signature is not one this
    adapter knows, falls back to the public ``double_layer_operator`` and
    ``single_layer_operator`` (the same integrals, to round-off).
    """
    import inspect

    import bem.operators as ops

    kernel = getattr(ops, "_direct_rows", None)
    q = np.ascontiguousarray(neumann, dtype=np.float64)
    fixed = {"neumann": q, "neumann_t": np.ascontiguousarray(q.T), "near2": rule.near2}
    names = None
    if kernel is not None:
        try:
            names = list(inspect.signature(getattr(kernel, "py_func", kernel)).parameters)
        except (TypeError, ValueError):
            names = None
    if names and names[0] == "row0" and names[-2:] == ["out_matrix", "out_rhs"] and all(
            n in fixed or hasattr(geometry, n) for n in names[1:-2]):
        args = [fixed[n] if n in fixed else getattr(geometry, n) for n in names[1:-2]]

        def rows(row0, out_matrix, out_rhs):
            kernel(row0, *args, out_matrix, out_rhs)

        return rows

    def rows_public(row0, out_matrix, out_rhs):
        idx = np.arange(row0, row0 + out_matrix.shape[0])
        out_matrix[:] = double_layer_operator(geometry, geometry.centroids[idx], idx)
        out_matrix *= -1.0
        out_matrix[np.arange(idx.size), idx] += 0.5
        out_rhs[:] = -(single_layer_operator(geometry, geometry.centroids[idx], idx, rule=rule) @ q)

    return rows_public


#: Wall-clock seconds of the stages of the last :func:`solve_potentials_symmetric` call (a profile, not API):
#: "geometry", "plan" (symmetry_reduction), "order", "reordered_geometry", "setup", "assembly" (row
#: kernel and fold; "fold" the fold alone), "solve" (the folded problems), "expand".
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
    geometry = PanelGeometry.from_mesh(vertices, faces)
    t0 = time.perf_counter()
    _stage('geometry')
    red = reduction if reduction is not None else symmetry_reduction(geometry, group, vertices, faces, rtol)
    if red.perms.shape[1] != geometry.n_panels:
        raise ValueError(f"The `reduction` was planned for {red.perms.shape[1]} panels, the mesh has "
                         f"{geometry.n_panels}; plan it with symmetry_reduction on this mesh.")
    center = red.group.center
    _stage('plan')
    # representatives with a free orbit first (the fast path of _fold_rows); local copies in that order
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
    rows_kernel = _row_assembler(reordered, q_center, rule)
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
    gather = np.ascontiguousarray(where[orbits])  # (R, |G|) columns of each orbit in the reordered rows
    inv_stab = 1.0 / stab_size.astype(np.float64)
    chi_r = np.ascontiguousarray(red.characters.real)
    chi_i = np.ascontiguousarray(red.characters.imag)
    col_dest = np.ascontiguousarray(np.stack(row_pos)) if n_chi else np.zeros((0, n_rep), dtype=np.int64)
    rhs_rep = np.empty((n_rep, 6))
    block_rows = min(_BLOCK_ROWS, n_rep)
    block = _zeros(block_rows * geometry.n_panels)[: block_rows * geometry.n_panels].reshape(
        block_rows, geometry.n_panels)  # 4 KiB pages, as the folded matrices
    starts = range(0, n_rep, _BLOCK_ROWS)
    if progress:
        from tqdm.auto import tqdm

        starts = tqdm(starts, desc=f"BEM assembly ({red.group.name})", unit="block",
                      total=math.ceil(n_rep / _BLOCK_ROWS))
    # imaginary parts at the same offsets as the real parts (allocated only if a character is complex)
    out_i_view = _zeros(folded_r.size if complex_chi.any() else 1)
    _stage('setup')
    for r0 in starts:
        r1 = min(r0 + _BLOCK_ROWS, n_rep)
        rows_kernel(r0, block[: r1 - r0], rhs_rep[r0:r1])
        t_fold = time.perf_counter()
        _fold_rows(block[: r1 - r0], gather, inv_stab, chi_r, chi_i, np.ascontiguousarray(col_dest[:, r0:r1]),
                   col_dest, offset, sizes, complex_chi, folded_r, out_i_view, n_free, seg_start)
        PROFILE["fold"] = PROFILE.get("fold", 0.0) + time.perf_counter() - t_fold
    _stage('assembly')
    del block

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
    iterations = 0
    for c in range(n_chi):
        cols = col_index[c]
        s = int(sizes[c])
        span = slice(int(offset[c]), int(offset[c]) + s * s)
        ar = folded_r[span].reshape(s, s)
        ai = out_i_view[span].reshape(s, s) if complex_chi[c] else None
        # P.T = u @ v: only rank(P) columns are solved (a real character has a real projector)
        u, v = _range_basis(red.projectors[c].real if ai is None else red.projectors[c])
        b = np.ascontiguousarray(rhs_rep[cols] @ u)
        f, products = _solve_folded(ar, ai, b, sub_solver)
        if not np.all(np.isfinite(f)):
            check_finite("BEM matrix", [ar] if ai is None else [ar, ai])
        iterations += products
        f = f @ v
        phi_rep[cols] += 2.0 * f.real if red.conjugate_pair[c] else f.real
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
