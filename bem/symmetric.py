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
once; no block of full rows is stored). The folded matrices are one
:class:`FoldedOperator`, block diagonal (symmetry as a matrix type, as
Capytaine's block-circulant matrices): its ``solve`` runs
:func:`bem.krylov.block_gmres` on all blocks in lockstep (every column has its
own Krylov space, but one parallel product, :func:`_folded_products`, serves
the live columns of all blocks, reading each matrix once), on only rank(P_chi)
right-hand sides: ``b P_chi^T = (b U) V`` (2 per character for a k-fold
rotation instead of 4 live columns), so all problems together solve 6
columns, each product costing N^2/|G|^2 (real) or 4 N^2/|G|^2
(complex) multiply-adds.

Characters are found for any abelian group from its multiplication table
(:func:`kirchhoff.symmetry.characters`); the panel permutations by
:func:`hulls.panel_matching.panel_permutations`; for a non-abelian group (C_kv, D_k, ...) the solver uses a largest
abelian subgroup found greedily (e.g. C_4h inside D_4h), which is exact, only
less reduced.

Beside plane boundaries (:mod:`bem.boundaries`) the Green function carries the images
``T_k`` of the hull with signs ``s_k``; an element g that maps the image set onto itself
with the signs (:func:`images_invariant`) leaves the bounded operators invariant, so the
folding is unchanged and each representative row only gets the image rows added before
it is folded (``solve_symmetric(..., images=...)``; :class:`FoldedHull` keeps the hull's
own folded rows for many image sets, a sweep over a plane's position).

The result equals the full dense solve to round-off (1e-12 relative in the
tests) when the mesh is exactly invariant; the check that it is uses a
tolerance relative to the mesh size and raises :class:`MeshNotInvariantError`
otherwise.

Depends on: bem.operators, bem.krylov, bem.problem, hulls.panel_matching, hulls.symmetry,
kirchhoff.symmetry.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

import numba
import numpy as np
import scipy.linalg
from numba import njit, prange
from threadpoolctl import threadpool_limits

from bem._numba_config import NJIT, NJIT_PARALLEL, NJIT_PARALLEL_SUM
from bem.errors import BemInputError, InsufficientMemoryError
from bem.krylov import KrylovResult, block_gmres
from bem.operators import DEFAULT_RULE, Operator, QuadratureRule, check_closed_surface, check_finite, direct_row
from bem.panels import Panels, mapped_panels, neumann_data
from bem.problem import PotentialSolution, RadiationProblem, check_potentials
from bem.thresholds import SINGLE_MATRIX_MIN_PANELS
from hulls.panel_matching import INVARIANCE_RTOL, MeshNotInvariantError
from hulls.panel_matching import panel_permutations as match_panels
from hulls.symmetry import detect_symmetry
from kirchhoff.se3 import so3_exp
from kirchhoff.symmetry import GroupTooLargeError, SymmetryGroup, abelian_subgroup, characters, group_action, multiplication_table

__all__ = [
    "FoldedHull",
    "FoldedOperator",
    "MeshNotInvariantError",
    "SymmetryReduction",
    "INVARIANCE_RTOL",
    "SUB_RTOL",
    "images_invariant",
    "panel_permutations",
    "panel_subgroup",
    "panel_symmetry",
    "panel_turn_order",
    "symmetry_reduction",
    "solve_symmetric",
    "solve_potentials_symmetric",
]

log = logging.getLogger(__name__)

#: Rows of the representative panels assembled (and folded) per kernel call (the progress bar's unit).
_BLOCK_ROWS = 256
#: Relative residual to which each folded problem is solved by GMRES (the full GMRES solve: 1e-10).
SUB_RTOL = 1e-11
#: Largest order of the discrete turn about an axial axis that :func:`panel_turn_order` looks for (a
#: hull of revolution meshed with k segments keeps C_k; 256 segments are 1.4 degrees each).
MAX_PANEL_TURN_ORDER = 256
#: Krylov vectors per cycle and products per column of the folded GMRES.
SUB_RESTART = 60
SUB_MAX_PRODUCTS = 300
#: Output columns folded per tile by :func:`_fold_row` (4 KiB of float64: a tile and the row
#: entries it reads stay in the L1 cache across the |G| passes).
_FOLD_TILE = 512


def folded_dtype(sizes) -> np.dtype:
    """Storage of the folded matrices of blocks of these sizes: float32 where the largest block has
    ``SINGLE_MATRIX_MIN_PANELS`` rows or more (as the dense GMRES matrix, bem.dense.GMRES_MATRIX_DTYPE: half
    the memory and the bytes read per product; each entry folded in float64 and stored rounded), else float64."""
    sizes = np.asarray(sizes)
    return np.dtype(np.float32 if sizes.size and int(sizes.max()) >= SINGLE_MATRIX_MIN_PANELS else np.float64)
#: Folded matrices solved together (one GMRES product per step for all) up to this many bytes: from
#: the second step on they are read from the cache (57 GB/s for products over 6-50 MB, 35 GB/s over
#: 100-200 MB, benchmarks/bench_scale.py); larger problems are solved one after the other.
_CACHE_BYTES = 32 << 20
#: Two character values are equal below this.
_EXACT = 1e-7


def panel_permutations(geometry: Panels, group: SymmetryGroup, rtol: float = INVARIANCE_RTOL,
                       strict: bool = True) -> np.ndarray:
    """``perm[g, i]``, the panel onto which element g maps panel i (:func:`hulls.panel_matching.panel_permutations`
    on the centroids and vertices of ``geometry``)."""
    return match_panels(geometry.centroids, geometry.tri, group, rtol, strict)


def panel_symmetry(geometry: Panels, vertices, faces, rtol: float = INVARIANCE_RTOL) -> SymmetryGroup:
    """The symmetry group of a mesh that maps its panels onto each other (identity alone: none).

    :func:`hulls.symmetry.detect_symmetry` compares vertex sets only; the elements that do not
    map the panels (a triangulation less symmetric than its vertices) are dropped (logged), and
    so are continuous axial symmetries (the folding uses the finite elements that represent them).
    """
    return panel_subgroup(geometry, detect_symmetry(vertices, faces), rtol)


def panel_subgroup(geometry: Panels, group: SymmetryGroup, rtol: float = INVARIANCE_RTOL) -> SymmetryGroup:
    """The elements of ``group`` that map the panels onto each other: a subgroup (identity alone: none).

    The maps that carry every panel onto a panel are closed under composition, so they form a
    group: the one the folded solve can use when the triangulation is less symmetric than the
    vertices (a quad split along one diagonal keeps the half-turn that swaps its triangles but not
    the mirrors). Continuous axial symmetries are represented by their finite elements.
    """
    perms = panel_permutations(geometry, group, rtol, strict=False)
    keep = np.flatnonzero(perms[:, 0] >= 0)
    if keep.size < group.order:
        log.info("symmetry %s: %d of its %d maps do not map the panels onto each other, dropped",
                 group.name, group.order - keep.size, group.order)
    kept = SymmetryGroup(group.elements[keep], group.center)
    turns = [so3_exp(2.0 * np.pi / k * np.asarray(a, dtype=np.float64)) for a in group.axial_axes
             if (k := panel_turn_order(geometry, a, group.center, rtol)) > 2]
    if not turns:
        return kept
    max_order = 2 * MAX_PANEL_TURN_ORDER * max(kept.order, 1)
    try:
        extended = SymmetryGroup.from_generators([*kept.elements[1:], *turns], group.center, max_order=max_order)
    except GroupTooLargeError:
        # vertices a rounding apart from the symmetric positions (a float32 file, a seam welded at its
        # midpoints): the detected elements map the panels within the tolerance, but with the exact turns they
        # generate maps that never close. Fold on the larger of the two groups that do close.
        turned = SymmetryGroup.from_generators(turns, group.center, max_order=max_order)
        log.info("symmetry %s: its maps and the turns about the axial axis do not close into one group (the "
                 "vertices are off their symmetric positions by rounding); folding on %s", group.name,
                 turned.name if turned.order > kept.order else kept.name)
        return turned if turned.order > kept.order else kept
    if extended.order > kept.order:
        log.info("symmetry %s: the panels keep a %d-element group with the turns about the axial axis (%s)",
                 group.name, extended.order, extended.name)
    return extended


def panel_turn_order(geometry: Panels, axis, center, rtol: float = INVARIANCE_RTOL) -> int:
    """The largest k <= ``MAX_PANEL_TURN_ORDER`` such that the turn by 2 pi / k about ``axis`` (through
    ``center``, m) maps the panels onto each other (1: none).

    A body of revolution is symmetric about its axis at every angle, but its mesh only under the turns of
    its k segments; the folded solve uses those (C_k: one real and one complex problem of N/k panels, the
    m = 0 and m = +-1 modes, instead of N/4 with the quarter turns that stand for the axial symmetry in
    the 6x6 tensor). Every orbit of panels off the axis has k members, so k divides their number; the
    divisors are tried largest first, each on 64 sample panels and then on all of them
    (:func:`hulls.panel_matching.panel_permutations` of the one turn).
    """
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    c0 = np.asarray(center, dtype=np.float64)
    c = geometry.centroids
    rel = c - c0
    radial = rel - np.outer(rel @ a, a)
    tol = rtol * geometry.size
    off_axis = int(np.count_nonzero(np.einsum("ij,ij->i", radial, radial) > tol * tol))
    if off_axis < 3:
        return 1
    from scipy.spatial import cKDTree  # noqa: PLC0415 (only bodies of revolution need it)

    tree = cKDTree(c)
    sample = np.linspace(0, len(c) - 1, min(64, len(c))).astype(np.int64)
    for k in range(min(MAX_PANEL_TURN_ORDER, off_axis), 2, -1):
        if off_axis % k:
            continue
        R = so3_exp(2.0 * np.pi / k * a)
        if tree.query(c0 + (c[sample] - c0) @ R.T)[0].max() > tol:
            continue
        turn = SymmetryGroup.rotation(a, k, c0)
        perms = panel_permutations(geometry, turn, rtol, strict=False)
        if np.all(perms[:, 0] >= 0):
            return k
    return 1


def images_invariant(group: SymmetryGroup, images, length: float) -> np.ndarray:
    """(|G|,) bool: which elements g of ``group`` map the set of images onto itself with the same signs.

    Image k is the isometry ``T_k x = Q_k x + t_k`` with sign ``s_k`` (``images``: objects with
    ``Q``, ``t``, ``sign``, e.g. :class:`bem.boundaries.Image`), the Green function
    ``G(x, y) + sum_k s_k G(x, T_k y)``. Since ``G(g x, T_k g y) = G(x, g^-1 T_k g y)``, the bounded
    operators are invariant under g (and the folding of :func:`solve_symmetric` exact) iff every
    conjugate ``g^-1 T_k g`` is again an image, of the same sign. With ``g x = R x + a``,
    ``a = C - R C``: ``g^-1 T_k g x = R^T Q_k R x + R^T (Q_k a + t_k - a)``. ``length`` (m) scales the
    tolerance on the translations (1e-9 of it plus the largest image translation; 1e-9 on the matrices).
    """
    Qs = np.array([np.asarray(im.Q, dtype=float) for im in images]).reshape(-1, 3, 3)
    ts = np.array([np.asarray(im.t, dtype=float) for im in images]).reshape(-1, 3)
    signs = np.array([float(im.sign) for im in images])
    out = np.ones(group.order, dtype=bool)
    if len(signs) == 0:
        return out
    # relative to the farthest image too: a detected R off by 1e-12 moves an image 2 km away (a seabed at
    # z = -1000 m) by 2e-9 m, which an absolute 1e-9 of the hull's size took for a broken symmetry
    tol_t = 1e-9 * ((float(length) or 1.0) + float(np.abs(ts).max()))
    C = group.center
    for e, R in enumerate(group.elements):
        a = C - R @ C
        Qc = np.einsum("ji,kjl,lm->kim", R, Qs, R)
        tc = np.einsum("ji,kj->ki", R, np.einsum("kij,j->ki", Qs, a) + ts - a)
        same = ((np.abs(Qc[:, None] - Qs[None]).reshape(len(signs), len(signs), 9).max(axis=2) < 1e-9)
                & (np.abs(tc[:, None] - ts[None]).max(axis=2) < tol_t) & (signs[:, None] == signs[None, :]))
        out[e] = bool(np.all(same.any(axis=1)))
    return out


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
        return self.folded_bytes() + self.row_bytes()

    def folded_bytes(self) -> int:
        """Bytes of the folded matrices alone (they grow like N^2 under refinement; :func:`folded_dtype`)."""
        item = folded_dtype(self.problem_sizes).itemsize
        return int(sum((2 * item if c else item) * s * s for s, c in zip(self.problem_sizes, self.is_complex)))

    def row_bytes(self) -> int:
        """Bytes of each thread's full-length rows of the assembly (they grow like N)."""
        return int(3 * 8 * self.perms.shape[1] * numba.get_num_threads())


def symmetry_reduction(geometry: Panels, group: SymmetryGroup | None = None, vertices=None, faces=None,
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
            raise BemInputError("symmetry_reduction(group=None) detects the group and needs `vertices` and `faces`.")
        detected = panel_symmetry(geometry, vertices, faces, rtol)
        perms = panel_permutations(geometry, detected, rtol, strict=True)
        elements = detected.elements
        center = detected.center
    else:
        perms = panel_permutations(geometry, group, rtol, strict=True)
        elements = group.elements
        center = group.center
    table = multiplication_table(elements)
    sub = abelian_subgroup(table)
    if len(sub) < len(elements):
        log.info("symmetry group of order %d is not abelian; using an abelian subgroup of order %d",
                 len(elements), len(sub))
    if group is not None and len(sub) == len(elements) and len(group.axial_axes) == 0:
        used = group  # abelian as given: the same elements, table and name
    else:
        elements = elements[sub]
        perms = perms[sub]
        used = SymmetryGroup(elements, center)  # re-validated: a group, identity first
        table = multiplication_table(used.elements)
    m = used.order
    n = geometry.n_panels
    # orbits and stabilisers
    rep_of = perms.min(axis=0)
    representatives = np.flatnonzero(rep_of == np.arange(n))
    orbits = perms[:, representatives].T.copy()  # (R, m)
    stab = orbits == representatives[:, None]
    chars_all = characters(table)
    actions = np.array([group_action(Q) for Q in used.elements])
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
# the folded operator and the solve
# ----------------------------------------------------------------------------
@njit(**NJIT)
def _fold_tile(dst, row, chi, seg_start, s0, t, acc):
    """``dst[s] = sum_e chi[e] row[seg_start[e] + s0 + s]`` for s < t: one character, one tile of free orbits.

    Summed in the float64 scratch ``acc`` (``_FOLD_TILE``,) and stored once into dst (float64, or float32:
    :func:`folded_dtype`). Slices, so that the loops index from 0 (no negative-index handling: they vectorise).
    """
    src = row[s0:s0 + t]
    c = chi[0]
    for s in range(t):
        acc[s] = c * src[s]
    for e in range(1, chi.shape[0]):
        c = chi[e]
        src = row[seg_start[e] + s0:seg_start[e] + s0 + t]
        for s in range(t):
            acc[s] += c * src[s]
    for s in range(t):
        dst[s] = acc[s]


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
    acc = np.empty(_FOLD_TILE)
    for s0 in range(0, n_free, _FOLD_TILE):
        s1 = min(s0 + _FOLD_TILE, n_free)
        t = s1 - s0
        for c in range(nchar):
            if base[c] < 0:
                continue
            _fold_tile(out_r[base[c] + s0:base[c] + s1], row, chi_r[c], seg_start, s0, t, acc)
            if is_cplx[c]:
                _fold_tile(out_i[base[c] + s0:base[c] + s1], row, chi_i[c], seg_start, s0, t, acc)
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


@njit(**NJIT)
def _add_image_rows(r, panels, images, image_neumann_t, image_sign, near2, no_self, row, rhs):
    """Add the images' part of row r to ``row`` (N,) and ``rhs`` (6,): ``sum_k s_k`` (row of image k).

    ``images`` the K image panel sets one after the other (image k's panel j at k N + j, carrying panel
    j's potential), ``image_neumann_t`` (6, K N) their Neumann data times their signs ``image_sign`` (K,);
    the same row kernel :func:`bem.operators.direct_row` as the hull's own row (no own panel: ``no_self``
    holds -1), so the entries are those of :func:`bem.boundaries.image_terms` bit for bit.
    """
    n = row.shape[0]
    m = images.tri.shape[0]
    img = np.empty(m)
    single = np.empty(m)
    exact = np.empty(m, dtype=np.bool_)
    extra = np.empty(6)
    direct_row(r, panels.centroids, no_self, images, image_neumann_t, near2, img, single, exact, extra)
    for k in range(image_sign.shape[0]):
        s = image_sign[k]
        seg = img[k * n:(k + 1) * n]
        for j in range(n):
            row[j] += s * seg[j]
    for c in range(6):
        rhs[c] += extra[c]


@njit(**NJIT_PARALLEL)
def _assemble_folded(row0, row1, panels, neumann_t, near2, gather, inv_stab, chi_r, chi_i, col_dest, offset, size,
                     is_cplx, n_free, seg_start, own_rows, images, image_neumann_t, image_sign, out_r, out_i, out_rhs,
                     out_row_sums):
    """Rows row0 .. row1 - 1 (representatives) assembled and folded for every character at once.

    Each row of ``1/2 I - D`` and of ``-S @ neumann`` is computed by the dense
    solve's row kernel :func:`bem.operators.direct_row` into scratch of its
    own (N floats, in the L2 cache) (``own_rows`` False: the row starts at 0, for
    images added to a hull folded before, :class:`FoldedHull`), the rows of the images of a plane boundary
    added (:func:`_add_image_rows`; none when ``image_sign`` is empty), and folded
    right away by :func:`_fold_row` into the flat folded matrices out_r / out_i (character
    c's ``size[c] x size[c]`` matrix from ``offset[c]``, row-major); the
    right-hand side of row r goes to ``out_rhs[r]`` and the sum of the hull's own row to
    ``out_row_sums[r]`` (the closed-surface check of :func:`bem.operators.check_closed_surface`). No block of full rows is
    stored, so the rows are read from cache, not from memory. Each iteration
    writes only its own output rows.
    """
    n = panels.tri.shape[0]
    nchar = chi_r.shape[0]
    own = np.arange(n)
    no_self = np.full(n, -1, dtype=np.int64)
    for r in prange(row0, row1):
        row = np.zeros(n)
        if own_rows:
            single = np.empty(n)
            exact = np.empty(n, dtype=np.bool_)
            direct_row(r, panels.centroids, own, panels, neumann_t, near2, row, single, exact, out_rhs[r])
        else:
            out_rhs[r, :] = 0.0
        total = 0.0
        for j in range(n):
            total += row[j]
        out_row_sums[r] = total
        if image_sign.shape[0] > 0:
            _add_image_rows(r, panels, images, image_neumann_t, image_sign, near2, no_self, row, out_rhs[r])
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



def _range_basis(projector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``P.T = U @ V`` with U (6, r), V (r, 6), r the rank of the 6 x 6 projector ``P``.

    The right-hand side ``b @ P.T`` of a character is then ``(b @ U) @ V``:
    only r independent columns need a solve (r = 2 for each character of a
    k-fold rotation that carries modes, instead of 4 live columns).
    """
    u, s, vh = np.linalg.svd(projector.T)
    r = int(np.sum(s > 1e-9 * max(1.0, float(s[0]))))
    return u[:, :r] * s[:r], vh[:r]


def _zeros(count: int, dtype=np.float64) -> np.ndarray:
    """``count`` zeros of ``dtype`` (float64 or float32) in private anonymous memory of ordinary 4 KiB pages.

    Same as ``np.zeros(count)`` except for large arrays: numpy asks for
    transparent huge pages, whose first touch was measured to stall on these
    virtual machines (see :func:`bem.operators.allocate_matrix`); anonymous mmap
    pages are zero-filled by the kernel. From 4 MiB on (where numpy asks for huge
    pages), not only above 64 MiB: the 50 MB of the C2v folded matrices at 5k
    panels took 0.09-0.18 s per solve with huge pages, 0.11-0.12 s without.
    """
    import mmap

    dtype = np.dtype(dtype)
    nbytes = count * dtype.itemsize
    if nbytes < (4 << 20):
        return np.zeros(max(count, 1), dtype=dtype)
    try:
        buffer = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    except (MemoryError, OSError) as exc:
        raise InsufficientMemoryError(
            f"The folded BEM matrices need {nbytes / 1e9:.2f} GB, which could not be allocated ({exc}); "
            "use a coarser mesh or the matrix-free solver (method='matrix-free').") from None
    return np.frombuffer(buffer, dtype=dtype)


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


class FoldedOperator(Operator):
    """The folded matrices of a symmetric mesh as one block-diagonal operator (symmetry as a matrix type).

    Block c is the ``s_c x s_c`` folded matrix ``A_chi`` of one character (see the module
    docstring), real, or complex for a complex character. A vector of this operator stacks
    the blocks' unknowns: block c occupies ``segments[c]`` rows, ``s_c`` of them for a real
    block and ``2 s_c`` ([Re; Im]) for a complex one, so everything stays real float64.

    The blocks live flat, row-major, in ``folded_r`` (real parts) and ``folded_i``
    (imaginary parts at the same offsets), written by :func:`_assemble_folded`.
    ``matmat`` multiplies block by block; ``solve`` solves every block for the columns in
    which it is nonzero, by lockstep GMRES to ``SUB_RTOL`` (one parallel product per step
    for all blocks that fit in the cache together), or by LU after :meth:`factor`, and by
    LU for a block whose GMRES stalls.
    """

    can_factor = True

    def __init__(self, folded_r: np.ndarray, folded_i: np.ndarray, sizes: np.ndarray, is_complex: np.ndarray):
        self.folded_r = folded_r
        self.folded_i = folded_i
        self.sizes = np.asarray(sizes, dtype=np.int64)
        self.is_complex = np.asarray(is_complex, dtype=bool)
        self.offset = np.zeros(len(self.sizes), dtype=np.int64)
        self.offset[1:] = np.cumsum(self.sizes * self.sizes)[:-1]
        lengths = np.where(self.is_complex, 2, 1) * self.sizes
        starts = np.concatenate([[0], np.cumsum(lengths)])
        self.segments = [slice(int(starts[c]), int(starts[c + 1])) for c in range(len(self.sizes))]
        n = int(starts[-1])
        self.shape = (n, n)
        self.iterations = 0  # GMRES products of the last solve, summed over the blocks
        self._lu: list | None = None
        #: (s_c, 3) collocation points of each block's unknowns, m (set by FoldedHull): given, a block
        #: whose GMRES is slow goes on block-Jacobi preconditioned (:meth:`_solve_gmres`)
        self.points: list[np.ndarray] | None = None

    @classmethod
    def allocate(cls, sizes, is_complex) -> "FoldedOperator":
        """Zeroed blocks of these sizes (imaginary parts only if a block is complex), stored as :func:`folded_dtype`."""
        sizes = np.asarray(sizes, dtype=np.int64)
        count = int(np.sum(sizes * sizes))
        dtype = folded_dtype(sizes)
        return cls(_zeros(count, dtype), _zeros(count if np.any(is_complex) else 1, dtype), sizes, is_complex)

    def _double_block(self, c: int) -> np.ndarray:
        """Block c in double precision (a copy of a float32 one; float64 or complex128), for an LU."""
        b = self.block(c)
        return b.astype(np.complex128 if np.iscomplexobj(b) else np.float64, copy=False)

    def block(self, c: int) -> np.ndarray:
        """Block c as an (s_c, s_c) real or complex array (a view for a real block; of the storage's precision)."""
        s = int(self.sizes[c])
        span = slice(int(self.offset[c]), int(self.offset[c]) + s * s)
        ar = self.folded_r[span].reshape(s, s)
        return ar + 1j * self.folded_i[span].reshape(s, s) if self.is_complex[c] else ar

    def _complex(self, c: int, X: np.ndarray) -> np.ndarray:
        seg = X[self.segments[c]]
        s = int(self.sizes[c])
        return seg[:s] + 1j * seg[s:] if self.is_complex[c] else seg

    def _put(self, c: int, out: np.ndarray, value: np.ndarray, cols=slice(None)) -> None:
        seg = self.segments[c]
        if self.is_complex[c]:
            s = int(self.sizes[c])
            out[seg.start:seg.start + s, cols] = value.real
            out[seg.start + s:seg.stop, cols] = value.imag
        else:
            out[seg, cols] = value.real

    def matmat(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        out = np.zeros_like(X)
        for c in range(len(self.sizes)):
            self._put(c, out, self.block(c) @ self._complex(c, X))
        return out

    def factor(self) -> None:
        """LU of every block (dense LAPACK; complex blocks as complex)."""
        if self._lu is None:
            self._lu = [None] * len(self.sizes)
        for c in range(len(self.sizes)):
            if self._lu[c] is None:
                self._lu[c] = scipy.linalg.lu_factor(self._double_block(c), check_finite=False)

    def solve(self, B: np.ndarray) -> np.ndarray:
        """``X`` with ``A X = B`` (stacked layout), block by block, for the columns where a block of B is nonzero."""
        B = np.asarray(B, dtype=np.float64)
        X = np.zeros_like(B)
        wanted = [np.flatnonzero(np.any(B[seg] != 0.0, axis=0)) for seg in self.segments]
        self.iterations = 0
        if self._lu is None:
            self._solve_gmres(B, X, wanted)
        for c, cols in enumerate(wanted):
            if cols.size and self._lu is not None and self._lu[c] is not None:
                self._put(c, X, scipy.linalg.lu_solve(self._lu[c], self._complex(c, B)[:, cols], check_finite=False),
                          cols)
            if cols.size and not np.all(np.isfinite(X[self.segments[c]][:, cols])):
                check_finite("BEM matrix", self.folded_r)
                check_finite("BEM matrix", self.folded_i)
        return X

    def _solve_gmres(self, B: np.ndarray, X: np.ndarray, wanted: list[np.ndarray]) -> None:
        """Lockstep GMRES over the (block, column) pairs, in groups of blocks that fit in the cache together;
        a block whose GMRES stalls gets an LU factorisation (then :meth:`solve` uses it)."""
        item = self.folded_r.dtype.itemsize
        matrix_bytes = [(2 * item if self.is_complex[c] else item) * int(self.sizes[c]) ** 2
                        for c in range(len(self.sizes))]
        for group in _cache_groups(matrix_bytes, _CACHE_BYTES):
            owner = [(c, int(q)) for c in group for q in wanted[c]]  # (block, column of B) of each GMRES column
            if not owner:
                continue
            length = max(self.segments[c].stop - self.segments[c].start for c, _ in owner)
            stacked = np.zeros((length, len(owner)))
            pairs = []
            for c in group:
                js = [j for j, (cc, _) in enumerate(owner) if cc == c]
                pairs += [(c, js[q], js[q + 1] if q + 1 < len(js) else -1) for q in range(0, len(js), 2)]
            for j, (c, q) in enumerate(owner):
                seg = self.segments[c]
                stacked[: seg.stop - seg.start, j] = B[seg, q]
            pair_char = np.array([p[0] for p in pairs], dtype=np.int64)
            pair_cols = np.array([p[1:] for p in pairs], dtype=np.int64).reshape(-1, 2)
            n_cols = len(owner)

            def product(v, columns, pair_char=pair_char, pair_cols=pair_cols, n_cols=n_cols):
                xt = np.zeros((n_cols, v.shape[0]))
                xt[columns] = v.T
                live = np.zeros(n_cols, dtype=bool)
                live[columns] = True
                out = np.zeros_like(xt)  # the padding of a shorter block's columns stays 0
                _folded_products(self.folded_r, self.folded_i, self.offset, self.sizes, self.is_complex,
                                 pair_char, pair_cols, live, xt, out)
                return out[columns].T

            result = self._lockstep_gmres(product, stacked, owner)
            for c in group:
                js = [j for j, (cc, _) in enumerate(owner) if cc == c]
                if not js:
                    continue
                self.iterations += int(result.products[js].max())
                worst = float(result.residual[js].max())
                if not worst <= 10.0 * SUB_RTOL:
                    log.info("folded GMRES stalled at residual %.2e; solving by LU", worst)
                    if self._lu is None:
                        self._lu = [None] * len(self.sizes)
                    self._lu[c] = scipy.linalg.lu_factor(self._double_block(c), check_finite=False)
                    continue
                seg = self.segments[c]
                X[seg, [q for cc, q in owner if cc == c]] = result.x[: seg.stop - seg.start, js]


    def _preconditioner(self, owner: list[tuple[int, int]]):
        """(apply, multiply) of the block-Jacobi preconditioner of each block owning a GMRES column,
        on the stacked columns: ``apply(v)`` is ``M_c^-1`` on column j of block c (complex blocks
        on their [Re; Im] halves), ``multiply(v)`` is ``M_c``, the padding rows left 0."""
        from bem.dense import block_size
        from bem.preconditioners import BlockJacobi, spatial_clusters

        def block_of(c):  # sub-blocks cut from the flat parts (self.block(c) of a complex block is a full copy)
            s = int(self.sizes[c])
            span = slice(int(self.offset[c]), int(self.offset[c]) + s * s)
            ar = self.folded_r[span].reshape(s, s)
            if not self.is_complex[c]:  # in double precision whatever the storage (folded_dtype)
                return lambda idx: ar[np.ix_(idx, idx)].astype(np.float64)
            ai = self.folded_i[span].reshape(s, s)
            return lambda idx: ar[np.ix_(idx, idx)].astype(np.float64) + 1j * ai[np.ix_(idx, idx)].astype(np.float64)

        jacobi = {c: BlockJacobi(block_of(c), spatial_clusters(self.points[c], block_size(int(self.sizes[c]))))
                  for c in sorted({c for c, _ in owner})}

        def per_column(v, columns, how):
            out = np.zeros_like(v)
            for k, j in enumerate(columns):
                c = owner[j][0]
                s = int(self.sizes[c])
                if self.is_complex[c]:
                    z = how(jacobi[c], (v[:s, k] + 1j * v[s:2 * s, k])[:, None])[:, 0]
                    out[:s, k], out[s:2 * s, k] = z.real, z.imag
                else:
                    out[:s, k] = how(jacobi[c], v[:s, k][:, None])[:, 0]
            return out

        return (lambda v, columns: per_column(v, columns, BlockJacobi.apply),
                lambda v, columns: per_column(v, columns, BlockJacobi.multiply))

    def _lockstep_gmres(self, product, stacked: np.ndarray, owner: list[tuple[int, int]]):
        """block_gmres of the stacked (block, column) problems; with :attr:`points`, the dense solver's rule
        (:func:`bem.dense.gmres_solve`): where a block has ``PRECONDITION_MIN_PANELS`` unknowns or more, plain
        for ``SLOW_AFTER[0]`` products, then, if a residual is still above ``SLOW_AFTER[1]``, on from there
        right-preconditioned by each block's own diagonal blocks."""
        from bem.dense import PRECONDITION_MIN_PANELS, SLOW_AFTER

        if self.points is None or int(self.sizes.max()) < PRECONDITION_MIN_PANELS:
            return block_gmres(product, stacked, rtol=SUB_RTOL, restart=SUB_RESTART, maxiter=SUB_MAX_PRODUCTS,
                               inner_rtol=0.5 * SUB_RTOL, verify=False)
        first = block_gmres(product, stacked, rtol=SUB_RTOL, restart=SUB_RESTART, maxiter=SUB_MAX_PRODUCTS,
                            inner_rtol=0.5 * SUB_RTOL, verify=False, slow_after=SLOW_AFTER)
        late = np.flatnonzero(first.residual > SUB_RTOL)
        remaining = SUB_MAX_PRODUCTS - int(first.products.max())
        if late.size == 0 or remaining < 1:
            return first
        late_owner = [owner[j] for j in late]
        all_cols = np.arange(late.size)
        with threadpool_limits(limits=1, user_api="blas"):  # LAPACK on small blocks: see bem.dense.gmres_solve
            apply, multiply = self._preconditioner(late_owner)

            second = block_gmres(lambda v, columns: product(apply(v, columns), late[columns]),
                                 stacked[:, late], rtol=SUB_RTOL, restart=SUB_RESTART,
                                 maxiter=remaining, inner_rtol=0.5 * SUB_RTOL,
                                 verify=False, x0=multiply(first.x[:, late], all_cols))
            x = first.x.copy()
            x[:, late] = apply(second.x, all_cols)
        residual = first.residual.copy()
        residual[late] = second.residual
        products = first.products.copy()
        products[late] += second.products
        return KrylovResult(x=x, residual=residual, products=products, calls=first.calls + second.calls)


def _dirichlet_points(centroids: np.ndarray, orbits: np.ndarray, center: np.ndarray, size: float) -> np.ndarray:
    """(R, 3) one centroid of each orbit's panels: the one nearest a generic point P (m).

    The points nearer P than any of its images form a fundamental domain of the group (its Dirichlet
    domain about P), so these centroids lie together in one connected piece of the body, as the
    unknowns of a folded block interact: spatial clusters of them (the block-Jacobi preconditioner)
    gather the strongly coupled ones, where the representatives themselves (the smallest panel index
    of each orbit) may lie in any copy. P is off every mirror plane and axis of rotation through the
    centre (a direction no symmetry element of a mesh fixes, at half the body's size).
    """
    probe = np.asarray(center, dtype=np.float64) + 0.5 * size * np.array([0.6133, 0.2871, 0.1709])
    points = centroids[orbits]  # (R, |G|, 3)
    nearest = np.argmin(np.sum((points - probe) ** 2, axis=2), axis=1)
    return points[np.arange(orbits.shape[0]), nearest]


def _check_images(group: SymmetryGroup, images, length: float) -> None:
    kept = images_invariant(group, images, length)
    if not np.all(kept):
        raise BemInputError(
            f"{int(np.sum(~kept))} of the {group.order} maps of {group.name} do not map the images of "
            "the boundary onto themselves with their signs, so the folded system would not be the bounded one; "
            "solve on the subgroup that does (bem.boundaries.kept_symmetry).")


class FoldedHull:
    """The folded system of a symmetric hull on one abelian group: its own rows assembled once, images added per solve.

    ``FoldedHull(problem, reduction, images=...)`` assembles the representative rows of the
    hull's direct system (N^2 / |G| kernel evaluations), with the rows of the ``images`` of
    a plane boundary added before the fold (see :func:`solve_symmetric`), into one
    :class:`FoldedOperator`; :meth:`solve` solves it, or, given further images (the
    positions of a sweep), folds only their rows (K N^2 / |G|), adds them to a copy of the
    hull's and solves that: the hull's own rows, the dearest (their near field is exact),
    are assembled once for all positions. Every image set must be invariant under the
    group (:func:`images_invariant`). ``time_assembly_s`` the construction's assembly time, s.
    """

    def __init__(self, problem: RadiationProblem, reduction: SymmetryReduction, rule: QuadratureRule = DEFAULT_RULE,
                 images=(), progress: bool = False):
        t0 = time.perf_counter()
        red = reduction
        geometry = problem.panels
        if red.perms.shape[1] != geometry.n_panels:
            raise BemInputError(f"The `reduction` was planned for {red.perms.shape[1]} panels, the mesh has "
                                f"{geometry.n_panels}; plan it with symmetry_reduction on this mesh.")
        self.problem, self.reduction, self.rule = problem, red, rule
        self.images = tuple(images)
        if self.images:
            _check_images(red.group, self.images, geometry.size)
        # representatives with a free orbit first (the fast path of _fold_row); local copies in that order
        rep_perm = np.argsort(red.stabiliser_size > 1, kind="stable")
        orbits = red.orbits[rep_perm]
        allowed = red.allowed[:, rep_perm]
        stab_size = red.stabiliser_size[rep_perm]
        self.n_free = int(np.sum(stab_size == 1))
        n_rep = orbits.shape[0]
        # Panels reordered with the representatives first, so that their rows are rows 0 .. R-1 of a
        # geometry that the (row-range) assembly kernels accept; `where[i]` is panel i's new position.
        # Further panels follow element by element (the images of every representative under g_1, then
        # g_2, ...), so that the columns of each orbit element are contiguous for the fold. The images
        # of the free representatives come first in each element's part (they are never seen before),
        # so those of element e are the contiguous columns seg_start[e] + s, s < n_free.
        seen = np.zeros(geometry.n_panels, dtype=bool)
        parts = []
        self.seg_start = np.zeros(red.group.order, dtype=np.int64)
        at = 0
        for e in range(red.group.order):
            col = orbits[:, e]
            fresh = col[~seen[col]]
            self.seg_start[e] = at
            parts.append(fresh)
            at += fresh.size
            seen[col] = True
        self.order = np.concatenate(parts)
        where = np.empty_like(self.order)
        where[self.order] = np.arange(self.order.size)
        self.reordered = geometry.take(self.order)
        self.q_center = neumann_data(self.reordered.centroids, self.reordered.normals, red.group.center)
        # column layout of each character's problem: allowed representatives, in order
        self.col_index = [np.flatnonzero(a) for a in allowed]
        row_pos = []
        for a in allowed:
            pos = np.full(n_rep, -1, dtype=np.int64)
            pos[a] = np.arange(int(a.sum()))
            row_pos.append(pos)
        self.orbits = orbits
        self.gather = np.ascontiguousarray(where[orbits])  # (R, |G|) columns of each orbit in the reordered rows
        self.inv_stab = 1.0 / stab_size.astype(np.float64)
        self.chi_r = np.ascontiguousarray(red.characters.real)
        self.chi_i = np.ascontiguousarray(red.characters.imag)
        self.col_dest = (np.ascontiguousarray(np.stack(row_pos)) if self.col_index
                         else np.zeros((0, n_rep), dtype=np.int64))
        self.op, self.rhs_rep = self._fold(self.images, own=True, progress=progress)
        self.canonical = _dirichlet_points(geometry.centroids, orbits, red.group.center, geometry.size)
        self.time_assembly_s = time.perf_counter() - t0

    def _fold(self, images, own: bool, progress: bool = False) -> tuple[FoldedOperator, np.ndarray]:
        """(folded operator, (R, 6) right-hand sides) of the hull's rows (``own``) plus those of ``images``."""
        red = self.reduction
        n_rep = self.orbits.shape[0]
        # the images of a plane boundary: image k's panel j (carrying panel j's potential) at k N + j, in the
        # reordered panel order; their Neumann data are the hull's times the image's sign
        vertices, faces = self.problem.vertices, self.problem.faces
        image_set = (Panels.concatenate([mapped_panels(vertices, faces, im.Q, im.t).take(self.order) for im in images])
                     if images else self.reordered.take(np.zeros(0, dtype=np.int64)))
        image_sign = np.array([float(im.sign) for im in images], dtype=np.float64)
        image_qt = np.ascontiguousarray(np.hstack([s * self.q_center.T for s in image_sign]) if images
                                        else np.zeros((6, 0)))
        op = FoldedOperator.allocate(red.problem_sizes, red.is_complex)
        rhs_rep = np.empty((n_rep, 6))
        row_sums = np.empty(n_rep)
        qt = np.ascontiguousarray(self.q_center.T)
        starts = range(0, n_rep, _BLOCK_ROWS)
        if progress:
            from tqdm.auto import tqdm

            starts = tqdm(starts, desc=f"BEM assembly ({red.group.name})", unit="block",
                          total=math.ceil(n_rep / _BLOCK_ROWS))
        for r0 in starts:
            _assemble_folded(r0, min(r0 + _BLOCK_ROWS, n_rep), self.reordered, qt, self.rule.near2, self.gather,
                             self.inv_stab, self.chi_r, self.chi_i, self.col_dest, op.offset, op.sizes, op.is_complex,
                             self.n_free, self.seg_start, own, image_set, image_qt, image_sign, op.folded_r,
                             op.folded_i, rhs_rep, row_sums)
        check_finite("BEM right-hand side", rhs_rep)  # the folded matrices: only if a solution is not finite
        if own:
            if not np.all(np.isfinite(row_sums)):
                check_finite("BEM matrix", op.folded_r)
            every_row = np.empty(self.problem.n_panels)  # the row of panel g(r) is the row of r permuted: same sum
            for e in range(red.group.order):
                every_row[self.orbits[:, e]] = row_sums
            check_closed_surface(every_row)
        return op, rhs_rep

    def solve(self, images=(), sub_solver: str = "gmres") -> PotentialSolution:
        """The six problems with the hull's rows (and the images given at construction) plus those of ``images``.

        ``sub_solver`` as :func:`solve_symmetric`. The solution's ``time_assembly_s`` is the
        construction's assembly plus the folding of ``images``; ``method`` names all the images.
        """
        if sub_solver not in ("gmres", "lu"):
            raise BemInputError(f"sub_solver must be 'gmres' or 'lu', got {sub_solver!r}.")
        t0 = time.perf_counter()
        red = self.reduction
        images = tuple(images)
        if images:
            _check_images(red.group, images, self.problem.panels.size)
            op, rhs_rep = self._fold(images, own=False)
            op.folded_r += self.op.folded_r
            if np.any(op.is_complex):
                op.folded_i += self.op.folded_i
            rhs_rep += self.rhs_rep
        else:   # the hull's own operator, not modified by the solve (an LU factors copies of its blocks)
            op = FoldedOperator(self.op.folded_r, self.op.folded_i, self.op.sizes, self.op.is_complex)
            rhs_rep = self.rhs_rep
        op.points = [self.canonical[self.col_index[c]] for c in range(len(self.col_index))]
        t1 = time.perf_counter()
        n_chi = len(self.col_index)
        # P.T = u @ v: only rank(P) columns are solved (a real character has a real projector); column block
        # cols[c] of B is character c's right-hand side, nonzero only in block c
        bases = [_range_basis(red.projectors[c] if op.is_complex[c] else red.projectors[c].real)
                 for c in range(n_chi)]
        rhs_c = [rhs_rep[self.col_index[c]] @ bases[c][0] for c in range(n_chi)]
        ends = np.cumsum([0] + [r.shape[1] for r in rhs_c])
        cols = [slice(int(ends[c]), int(ends[c + 1])) for c in range(n_chi)]
        B = np.zeros((op.shape[0], int(ends[-1])))
        for c in range(n_chi):
            op._put(c, B, rhs_c[c], cols[c])
        if sub_solver == "lu":
            op.factor()
        X = op.solve(B)
        phi_rep = np.zeros((self.orbits.shape[0], 6))
        for c in range(n_chi):
            f = op._complex(c, X)[:, cols[c]] @ bases[c][1]
            phi_rep[self.col_index[c]] += 2.0 * f.real if red.conjugate_pair[c] else f.real
        # expand to every panel: phi[perm_g(r)] = Ad_g phi[r]
        phi_c = np.empty((self.problem.n_panels, 6))
        for e in range(red.group.order):
            phi_c[self.orbits[:, e]] = phi_rep @ red.actions[e].T
        # move the rotation columns from C to O: (c - O) x n = (c - C) x n + (C - O) x n
        shift = np.cross(np.eye(3), red.group.center - self.problem.point).T  # shift[b, a] = (e_a x (C - O))_b
        phi = phi_c.copy()
        phi[:, :3] += phi_c[:, 3:] @ shift
        t2 = time.perf_counter()
        check_potentials(phi, "reduced BEM system")
        k = len(self.images) + len(images)
        method = f"symmetric+images ({k}):{red.group.name}" if k else f"symmetric:{red.group.name}"
        return PotentialSolution.of(self.problem, phi, method=method, iterations=int(op.iterations),
                                    residual=float("nan"), time_assembly_s=self.time_assembly_s + (t1 - t0),
                                    time_solve_s=t2 - t1)


def solve_symmetric(problem: RadiationProblem, reduction: SymmetryReduction | None = None,
                    group: SymmetryGroup | None = None, progress: bool = False, rule: QuadratureRule = DEFAULT_RULE,
                    rtol: float = INVARIANCE_RTOL, sub_solver: str = "gmres", images=()) -> PotentialSolution:
    """The six radiation problems of ``problem`` solved on the fundamental part of its symmetric mesh.

    ``reduction`` (from :func:`symmetry_reduction`) or ``group`` (a
    :class:`kirchhoff.symmetry.SymmetryGroup`; neither: detected from the mesh), ``rtol``
    the invariance tolerance relative to the mesh size, ``sub_solver`` "gmres" (default:
    :meth:`FoldedOperator.solve` by lockstep GMRES to ``SUB_RTOL``, LU where it stalls) or
    "lu" (dense LU per block). O need not be fixed by the group: the problems are solved
    about the group centre C and the rotation columns moved to O exactly (they are linear in O).

    ``images``: the images of a plane boundary (:class:`bem.boundaries.Image`, or anything with
    ``Q`` (3, 3), ``t`` (3,) m and ``sign`` +-1): the Green function becomes
    ``G(x, y) + sum_k s_k G(x, T_k y)`` and each representative row gets the rows of the
    image panels (:func:`_add_image_rows`) before it is folded. Every element of the group
    must map the image set onto itself with the signs (:func:`images_invariant`; else
    :class:`bem.errors.BemInputError`): then the bounded operators are invariant too and
    the folding is the same. (:class:`FoldedHull` keeps the hull's folded rows for several
    image sets.)

    Returns a :class:`bem.problem.PotentialSolution` (potentials (N, 6) in the original panel
    order, seed order) with ``method = "symmetric:<group name>"`` (with images
    ``"symmetric+images (K):<group name>"``), ``iterations`` the GMRES
    products summed over the blocks (0 with LU) and ``residual = NaN``.
    """
    if sub_solver not in ("gmres", "lu"):
        raise BemInputError(f"sub_solver must be 'gmres' or 'lu', got {sub_solver!r}.")
    t0 = time.perf_counter()
    images = tuple(images)
    if images and reduction is None and group is None:
        raise BemInputError("solve_symmetric with `images` needs the `group` (or `reduction`) that maps the images "
                            "onto themselves (bem.boundaries.kept_symmetry); a detected group may not.")
    red = reduction if reduction is not None else symmetry_reduction(problem.panels, group, problem.vertices,
                                                                     problem.faces, rtol)
    planning = time.perf_counter() - t0
    sol = FoldedHull(problem, red, rule, images=images, progress=progress).solve(sub_solver=sub_solver)
    return replace(sol, time_assembly_s=planning + sol.time_assembly_s)   # the plan counts as assembly


def solve_potentials_symmetric(vertices, faces, point=(0.0, 0.0, 0.0), group: SymmetryGroup | None = None,
                               progress: bool = False, rule: QuadratureRule = DEFAULT_RULE,
                               rtol: float = INVARIANCE_RTOL, reduction: SymmetryReduction | None = None,
                               sub_solver: str = "gmres", images=()) -> PotentialSolution:
    """:func:`solve_symmetric` of the mesh (vertices (n, 3) m, faces (m, 3) outward) about ``point`` (m)."""
    return solve_symmetric(RadiationProblem.build(vertices, faces, point), reduction=reduction, group=group,
                           progress=progress, rule=rule, rtol=rtol, sub_solver=sub_solver, images=images)
