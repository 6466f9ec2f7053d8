"""Panels fitted to the geometry: flat splitting of a closed mesh, the polyhedron unchanged.

A CAD export or a collision mesh has panels sized for drawing, not for a panel
method: long thin triangles along a hull, faces a metre long next to a plate a
few centimetres thick, big facets against a sharp edge where the flow is
singular. :func:`fit_panels` splits those panels by conforming longest-edge
bisection (Rivara): a marked face is cut from the midpoint of its longest
edge to the opposite vertex, and every face that shares a cut edge is cut too
(its own longest edge first, so the cuts never degrade the angles below half
the smallest angle of the input). Every new vertex is the midpoint of an edge
of a flat facet: the volume, the area and the surface are exactly the user's.

A face is split while its longest edge L is larger than the smallest of

* ``max_aspect`` times the height ``2 A / L`` of the input facet it lies on (a
  long thin facet is cut into pieces no longer than a few of its widths; the
  pieces at a sharp corner of the facet keep its small angle, which splitting
  cannot remove, but become short),
* the local thickness of the body (the distance from the face's centroid,
  along the inward normal, to the opposite side: a plate or a fin) times
  ``thickness_fraction``,
* the gap to another part of the surface (the same along the outward normal),
* ``edge_grading`` times the distance to the nearest sharp edge (facets meeting
  at more than ``crease_angle_deg``), but not below ``edge_size``: panels graded
  towards edges, where the potential flow has its singularity,
* the size (square root of the area) of an edge-neighbour times
  ``neighbour_ratio``, in size rather than length (no big panel beside much
  smaller ones; a needle beside a small face is not "big"),

until ``max_panels`` is reached; what was left unresolved is reported, and a
part thinner than its panels gives a :class:`ThinPartWarning` with the measured
thickness and panel size (a plate's potential jump is not resolved until
panels are smaller than its thickness: a 1e-4 m disk meshed at 0.05 m panels
is off by +49 % in M33).

Symmetry. A mesh that maps onto itself panel by panel under mirrors and rotations (the group
detected as the solver detects it: :func:`hulls.symmetry.detect_symmetry_auto`, kept are the maps
of the panels, :func:`hulls.panel_matching.vertex_permutations`) is split into a mesh that still
does, so that every level of the default run is solved folded (:mod:`bem.symmetric`, |G| times
less memory). :func:`symmetric_bisect_faces` closes the cut edges under the group inside the
Rivara closure and makes each face's choices (its longest edge, which legs count as tied) on one
face of its orbit; a sliver that a mirror of its own halves (a pole-fan triangle) is cut across
its base, the one edge the mirror keeps. Tie margins on the lengths were not enough: float32 and
COLLADA coordinates make mirror-image lengths differ by 1e-7 to 1e-6, and the choice of one of two
tied legs by index is not equivariant (the LAUV's D2 panel symmetry was lost). Before
splitting, flat end caps fanned from a rim vertex (symmetric as a surface, not as panels) are
re-fanned from their centre (:func:`symmetric_triangulation`) when that makes the panels more
symmetric and no thinner; long quads split along one diagonal are kept (their centre fan has
slivers). Without a symmetry the splitting is exactly the plain one.

Depends on: numpy, scipy (sparse graphs, k-d tree), kirchhoff.symmetry, hulls.mesh, hulls.refine,
hulls.symmetry, hulls.panel_matching, hulls.raycast (the ray casting and the distance to sharp edges).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from scipy.spatial import cKDTree

from kirchhoff.symmetry import SymmetryGroup

from .mesh import Hull, MeshError, validate_hull
from .panel_matching import INVARIANCE_RTOL, vertex_permutations
from .raycast import TriangleBVH, build_triangle_bvh, distance_to_segments, nearest_hits
from .refine import DEFAULT_CREASE_ANGLE_DEG
from .symmetry import detect_symmetry_auto

__all__ = ["FittedMesh", "ThinPartWarning", "bisect_faces", "face_thickness", "fit_panels", "local_thickness",
           "refan_creased_polygons", "sharp_edges", "symmetric_bisect_faces", "symmetric_triangulation",
           "warn_thin_parts"]

#: A face longer than this many times its height is split (an equilateral triangle: 1.15).
DEFAULT_MAX_ASPECT = 4.0
#: Panels at most this many times the local plate thickness.
DEFAULT_THICKNESS_FRACTION = 1.0
#: Panels at most this many times the distance to the nearest sharp edge (above ``edge_size``).
DEFAULT_EDGE_GRADING = 1.0
#: A face longer than this many times an edge-neighbour is split.
DEFAULT_NEIGHBOUR_RATIO = 2.0
#: Default panel budget of the fitted mesh: at most this many panels, or 4x the input if more.
DEFAULT_MAX_PANELS = 1500
#: A part is "thin" where its thickness is below this fraction of the body's length scale.
THIN_FRACTION = 0.05
#: Most bisection passes (each at most doubles the panels of the marked region).
MAX_PASSES = 40
#: Lengths within this relative difference are taken as equal by every rule: an STL stores float32
#: coordinates (6e-8 relative), so the faces a symmetry maps to each other differ by ~1e-7 in size; with a
#: 1e-9 margin they fell on both sides of a threshold and the LAUV's fitted mesh lost its 4-fold symmetry.
TIE = 1e-6
#: Faces whose longest edge is at most FAT_ASPECT / 2 times their height are split keeping their symmetry
#: (tied longest edges all cut, four similar triangles); thinner ones by plain longest-edge bisection.
FAT_ASPECT = 4.0
#: With a symmetry, clusters of faces tried one by one after the largest prefix that fits the budget, at most
#: this many that do not fit.
GREEDY_TRIES = 16
#: Facets whose normals differ by less than this (rad) are one flat polygon for :func:`symmetric_triangulation`
#: (the two triangles of a CAD quad: 1e-8 to 1e-6; facets of a 32-sided body of revolution: 0.2).
FLAT_ANGLE = 1e-4


class ThinPartWarning(UserWarning):
    """A part of the body is thinner than its panels: the result is not resolved there."""


@dataclass(frozen=True)
class FittedMesh:
    """The mesh after :func:`fit_panels` and what was done to it.

    Attributes
    ----------
    hull : the split mesh (the same polyhedron: volume and area equal to the input's).
    panels_before, panels_after : panel counts.
    reasons : number of panels split (counted per pass) for each rule: "aspect", "thickness",
        "gap", "edge", "neighbour".
    min_thickness : smallest local thickness measured across the body, m (inf if not measured).
    thin_panel_size : longest edge of the panels on the thinnest part after fitting, m (0 if
        no thin part).
    resolved : False if ``max_panels`` stopped the splitting before every rule was met.
    message : one sentence for reports.
    symmetry : name of the symmetry group of the input's triangulation that the split mesh keeps
        (it maps onto itself panel by panel under it, as the input did); "C1" for none.
    """

    hull: Hull
    panels_before: int
    panels_after: int
    reasons: dict
    min_thickness: float
    thin_panel_size: float
    resolved: bool
    message: str
    symmetry: str = "C1"


def _edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique sorted edges (E, 2) and, per face, the edge index of its edge k -> k+1 (m, 3)."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(e, axis=0, return_inverse=True)
    return unique, np.ascontiguousarray(inverse.reshape(3, -1).T)


def _edge_lengths(vertices, faces):
    tri = vertices[faces]
    return np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2)  # (m, 3): edge k -> k+1


def bisect_faces(vertices: np.ndarray, faces: np.ndarray, marked: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split the ``marked`` faces across their longest edge, conformingly; geometry unchanged.

    Closure (Rivara's longest-edge propagation): a face with a cut edge gets its longest edge
    cut too, until nothing changes. Edges tied for the longest (within ``TIE`` relative, the two
    legs of an isosceles face) are all cut, and such a face with two cut edges gets its third
    cut too; a sliver (longest edge over ``FAT_ASPECT / 2`` times its height) is cut across one
    longest edge only (the first), so that its pieces get less thin. Then a face with one cut
    edge (its longest) is bisected from its midpoint to the opposite vertex, one with two is
    bisected and the half holding the second cut is bisected again (three triangles), one with
    three is split into four similar triangles. Orientation is kept. A mesh that maps onto
    itself under a group is split keeping that group only by :func:`symmetric_bisect_faces`
    (the choice of "the first" leg of a sliver is not equivariant).

    Returns the new vertices (the old ones first, then one midpoint per cut edge), the new
    faces and, per new face, the index of the face it came from.
    """
    V, F, parent, _ = symmetric_bisect_faces(vertices, faces, marked, None)
    return V, F, parent


def _edge_images(edges: np.ndarray, n_vertices: int, vertex_perm: np.ndarray) -> np.ndarray:
    """(k, E): the edge onto which each vertex permutation (k, n) maps each sorted edge of ``edges`` (E, 2)."""
    key = edges[:, 0] * n_vertices + edges[:, 1]  # np.unique sorted the edges: the keys are sorted
    a, b = vertex_perm[:, edges[:, 0]], vertex_perm[:, edges[:, 1]]
    image = np.minimum(a, b) * n_vertices + np.maximum(a, b)
    pos = np.minimum(np.searchsorted(key, image), len(key) - 1)
    if not np.array_equal(key[pos], image):
        raise MeshError("symmetric_bisect_faces: a vertex permutation does not map the edges onto edges; pass the "
                        "permutations of hulls.panel_matching.vertex_permutations for this mesh.")
    return pos


def _face_images(faces: np.ndarray, n_vertices: int, vertex_perm: np.ndarray) -> np.ndarray:
    """(k, m): the face onto which each vertex permutation (k, n) maps each face of ``faces`` (m, 3)."""
    def keys(f):
        s = np.sort(f, axis=-1)
        return (s[..., 0] * n_vertices + s[..., 1]) * n_vertices + s[..., 2]

    key = keys(faces)
    order = np.argsort(key)
    image = keys(vertex_perm[:, faces])
    pos = np.minimum(np.searchsorted(key[order], image), len(key) - 1)
    if not np.array_equal(key[order][pos], image):
        raise MeshError("symmetric_bisect_faces: a vertex permutation does not map the faces onto faces; pass the "
                        "permutations of hulls.panel_matching.vertex_permutations for this mesh.")
    return order[pos]


def _transport(face_edge: np.ndarray, edge_img: np.ndarray, face_img: np.ndarray, flags: np.ndarray, k_long: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Per-face choices made on one face of each orbit and carried to the others by the group.

    ``flags`` (m, 3) bool and ``k_long`` (m,) are per face, in its own edge order. The
    representative of a face's orbit is its smallest-index image; face f = g(r) gets the images
    under g of r's flagged edges and of its longest edge, so images of a face decide alike
    (float32 coordinates make the lengths of mirror-image edges differ by ~1e-7).
    """
    rows = np.arange(len(face_edge))
    rep = face_img.min(axis=0)
    g = np.argmax(face_img[:, rep] == rows[None, :], axis=0)  # an element mapping rep onto the face
    img = edge_img[g[:, None], face_edge[rep]]  # (m, 3) the images of the representative's edges
    match = img[:, :, None] == face_edge[:, None, :]  # (m, 3 rep's, 3 own)
    new_flags = np.any(flags[rep][:, :, None] & match, axis=1)
    new_k = np.argmax(match[rows, k_long[rep]], axis=1)
    return new_flags, new_k


def symmetric_bisect_faces(vertices: np.ndarray, faces: np.ndarray, marked: np.ndarray,
                           vertex_perm: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`bisect_faces` that keeps a symmetry group of the mesh: the split mesh maps onto itself under it.

    ``vertex_perm`` (k, n) int: the vertex permutations of the group's elements
    (:func:`hulls.panel_matching.vertex_permutations`), or None (plain :func:`bisect_faces`).
    With a group, the cut edges are closed under it inside the Rivara closure (a cut edge cuts
    its images), the per-face choices (which edges count as the longest, which is cut first) are
    made on one face of each orbit and carried to its images, and a face with two cut edges tied
    in length gets its third cut (one of two mirror-image splits would have to be picked). Every
    per-face split is then determined by the set of its cut edges, so the split commutes with
    the group. A sliver that a symmetry of its own maps onto itself with its two long legs
    swapped (a pole-fan triangle, an isosceles face halved by a mirror) cannot be bisected across
    one leg: marked, or reached by a cut of its base only, it is halved across its base (the one
    edge its symmetry keeps) from the base's midpoint to its apex; a cut of one leg cuts the
    other (its image) and the face is split into four similar triangles. Permutations that do
    not map this mesh's edges and faces onto its own give the plain split.

    Returns the new vertices, faces, parent face of each new face, and the vertex permutations
    of the group on the new mesh (None without a group or after that fallback).
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    marked = np.asarray(marked, dtype=bool)
    edges, face_edge = _edges(F)
    length = _edge_lengths(V, F)
    longest = length.max(axis=1)
    tied = length >= longest[:, None] * (1.0 - TIE)  # (m, 3): the face's longest edges
    k_long = np.argmax(np.where(tied, 1.0, 0.0) + length / (2.0 * longest[:, None]), axis=1)
    rows = np.arange(len(F))
    # a thin face with tied longest edges (an isosceles sliver) is bisected across one of them, the
    # first: splitting it into four similar slivers would never reduce its aspect ratio
    area2 = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    fat = longest * longest <= FAT_ASPECT * area2  # longest / height <= FAT_ASPECT / 2
    tied &= fat[:, None]
    tied[rows, k_long] = True
    cut = np.zeros(len(edges), dtype=bool)
    edge_img = None
    base_split = np.zeros(len(F), dtype=bool)  # a sliver on a mirror of its own: cut across its base
    k_base = k_long
    if vertex_perm is not None:
        vertex_perm = np.asarray(vertex_perm, dtype=np.int64)
        try:
            edge_img = _edge_images(edges, len(V), vertex_perm)
            face_img = _face_images(F, len(V), vertex_perm)
        except MeshError:  # permutations that are not of this mesh: split it plainly (no symmetry kept)
            edge_img = vertex_perm = None
    if vertex_perm is not None:
        tied, k_long = _transport(face_edge, edge_img, face_img, tied, k_long)
        # a face that a symmetry of its own maps onto itself moving its longest edge (the legs of an
        # isosceles face on a mirror plane) has no equivariant "first" cut: two cuts make it four
        long_edge = face_edge[rows, k_long]
        stab = face_img == rows[None, :]  # (k, m): the elements that map the face onto itself
        ambiguous = np.any(stab & (edge_img[:, long_edge] != long_edge[None, :]), axis=0)
        # such a sliver is split across the one edge its symmetries keep (its base, midpoint to apex: two
        # mirror-image halves that the next passes can bisect), not into four slivers of its own shape
        fixed = np.stack([~np.any(stab & (edge_img[:, face_edge[:, j]] != face_edge[None, :, j]), axis=0)
                          for j in range(3)], axis=1)
        base_split = ambiguous & ~fat[face_img.min(axis=0)] & (fixed.sum(axis=1) == 1)
        k_base = np.where(base_split, np.argmax(fixed, axis=1), k_long)
    first = np.where(base_split[:, None], np.arange(3)[None, :] == k_base[:, None], tied)
    cut[face_edge[marked][first[marked]]] = True
    while True:
        if edge_img is not None:  # the images of every cut edge are cut
            cut[edge_img[:, cut].reshape(-1)] = True
        cf = cut[face_edge]
        only_base = base_split & (cf.sum(axis=1) == 1) & cf[rows, k_base]
        touched = cf.any(axis=1) & ~only_base
        want = face_edge[touched & tied.any(axis=1)][tied[touched]]
        two = (cf.sum(axis=1) >= 2) & (tied.sum(axis=1) >= 2)
        if edge_img is not None:
            two |= (cf.sum(axis=1) >= 2) & ambiguous
        want = np.concatenate([want, face_edge[two].reshape(-1)])
        add = want[~cut[want]]
        if len(add) == 0:
            break
        cut[add] = True
    k_long = np.where(only_base, k_base, k_long)  # the edge cut first, rotated to 0 -> 1 below
    mid_index = np.full(len(edges), -1, dtype=np.int64)
    mid_index[cut] = len(V) + np.arange(int(cut.sum()))
    new_v = np.vstack([V, 0.5 * (V[edges[cut, 0]] + V[edges[cut, 1]])])
    new_perm = None
    if edge_img is not None:
        new_perm = np.concatenate([vertex_perm, mid_index[edge_img[:, cut]]], axis=1)
    # rotate every face so that its (cut) longest edge is 0 -> 1: (a, b, c)
    a, b, c = (F[rows, (k_long + s) % 3] for s in range(3))
    m01, m12, m20 = (mid_index[face_edge[rows, (k_long + s) % 3]] for s in range(3))
    c01, c12, c20 = m01 >= 0, m12 >= 0, m20 >= 0
    ncut = c01.astype(int) + c12 + c20
    if np.any((ncut > 0) & ~c01):
        raise MeshError("bisect_faces: the closure left a face cut but not across its longest edge (a degenerate "
                        "face?); validate the mesh first.")
    out, parent = [F[ncut == 0]], [rows[ncut == 0]]

    def add(sel, *tris):
        for t in tris:
            out.append(np.stack([x[sel] for x in t], axis=1))
            parent.append(rows[sel])

    add(ncut == 1, (a, m01, c), (m01, b, c))
    add((ncut == 2) & c12, (a, m01, c), (m01, b, m12), (m01, m12, c))
    add((ncut == 2) & c20, (a, m01, m20), (m20, m01, c), (m01, b, c))
    add(ncut == 3, (a, m01, m20), (m01, b, m12), (m20, m12, c), (m01, m12, m20))
    return new_v, np.concatenate(out).astype(np.int64), np.concatenate(parent), new_perm


def sharp_edges(vertices, faces, crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG) -> np.ndarray:
    """End points (k, 2, 3) in m of the edges whose two facets turn by more than ``crease_angle_deg``."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    edges, face_edge = _edges(F)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    flat = face_edge.reshape(-1)
    order = np.argsort(flat, kind="stable")
    pairs = np.repeat(np.arange(len(F)), 3)[order].reshape(-1, 2)  # a closed mesh: two faces per edge
    if len(pairs) != len(edges):
        raise MeshError("sharp_edges needs a closed mesh (every edge in two faces); validate it first.")
    cos_turn = np.einsum("ei,ei->e", n[pairs[:, 0]], n[pairs[:, 1]])
    sharp = cos_turn < np.cos(np.radians(float(crease_angle_deg)))
    return V[edges[sharp]]


def _ray_hits(origins, directions, skip, tri, bvh: TriangleBVH | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Distance along each unit ray to the first triangle hit (inf if none) and that triangle (-1).

    origins, directions (P, 3); skip (P,) the triangle each ray starts on (not counted);
    tri (T, 3, 3), m. Hits closer than 1e-9 of the triangles' extent are ignored. On a
    bounding-volume hierarchy of ``tri`` (:func:`hulls.raycast.nearest_hits`; ``bvh`` if it was
    built already): the nearest hit as testing every triangle gives it, bit for bit.
    """
    if bvh is None:
        bvh = build_triangle_bvh(tri)
    return nearest_hits(bvh, origins, directions, skip)


def local_thickness(hull: Hull, points=None, normals=None, faces_of_points=None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thickness across the body and gap to the rest of the surface, per face (or per point), m.

    From each face centroid (or ``points`` (P, 3) on face ``faces_of_points`` with outward unit
    ``normals``) a ray along the inward normal to the first other facet gives the local
    thickness (a plate: its thickness; a hull: its diameter), one along the outward normal the
    gap to another part (inf where the ray escapes). Also returned: whether the facet hit
    inside faces the start one (normals within 25 degrees of opposite: the two walls of a
    plate or fin, not the far side of a rounded rim). The rays walk a bounding-volume hierarchy of
    the facets (:mod:`hulls.raycast`): O(P log m).
    """
    V, F = np.asarray(hull.vertices), np.asarray(hull.faces)
    tri = V[F]
    n_face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n_face /= np.linalg.norm(n_face, axis=1)[:, None]
    if points is None:
        points, normals, faces_of_points = tri.mean(axis=1), n_face, np.arange(len(F))
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    skip = np.asarray(faces_of_points, dtype=np.int64)
    bvh = build_triangle_bvh(tri)
    thick, hit = _ray_hits(points, -normals, skip, tri, bvh)
    gap, _ = _ray_hits(points, normals, skip, tri, bvh)
    walls = (hit >= 0) & (np.einsum("pi,pi->p", normals, n_face[np.maximum(hit, 0)]) < -np.cos(np.radians(25.0)))
    return thick, gap, walls


def symmetric_triangulation(vertices: np.ndarray, faces: np.ndarray, group: SymmetryGroup,
                            rtol: float = INVARIANCE_RTOL, max_thinning: float = 1.0,
                            rim_crease_deg: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Re-triangulate the flat polygons whose triangles break a symmetry of the vertices; the surface unchanged.

    A vehicle mesh is often symmetric as a point set and as a surface but not panel by panel:
    a flat quad is split along one diagonal (a mirror maps it onto the other), a flat end cap
    is a fan from one of its rim vertices. The panel-folded solver then cannot use the symmetry.
    The polygons: triangles joined across the edges that are flat (normals within ``FLAT_ANGLE`` rad)
    and that some element of ``group`` (vertices (n, 3) in m, faces (m, 3)) does not map onto an
    edge. Each is replaced by the fan from the mean of its rim vertices to its rim edges: the same
    flat polygon (within ``rtol`` times the mesh size of one plane, so the volume and area change
    only by its own non-planarity; exactly nothing for a plane cap), triangulated in a way that
    every symmetry of the polygon keeps. Only a polygon that is a disk bounded by one loop, that the
    fan covers with positive triangles, and whose fan's thinnest triangle (longest edge squared over
    twice the area) is at most ``max_thinning`` times thinner than the polygon's own is
    re-triangulated: an end cap fanned from a rim vertex is; a long quad split along one diagonal is
    not (its fan has two thin triangles on the short sides: on the slocum glider the estimate of the
    default run was 20 % with them against 5 % without). Other polygons are left as they are, and
    the symmetries they break are lost. With ``rim_crease_deg`` (degrees), only a polygon whose every
    rim edge is a crease sharper than that is re-triangulated (a real flat face such as an end cap, not
    a facet of a round surface, whose smooth reconstruction would pass through the new centre).

    A vertex inside such a polygon (where an earlier split crossed its diagonals) is dropped.

    Returns the new vertices (the old ones first, less those dropped, then one centre per polygon),
    the faces, and per new face the input face it lies on (for a fan face: the face of its
    polygon with the largest height 2 A / L).
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    size = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    tol = rtol * size
    c0 = np.asarray(group.center, dtype=np.float64)
    tree = cKDTree(V)
    perms = []
    for Q in group.elements:
        dist, idx = tree.query(c0 + (V - c0) @ np.asarray(Q, dtype=np.float64).T)
        if dist.max() <= tol and np.bincount(idx, minlength=len(V)).max() == 1:
            perms.append(idx.astype(np.int64))
    source = np.arange(len(F))
    if len(perms) < 2:
        return V, F, source
    n_v = len(V)
    edges, face_edge = _edges(F)
    key = edges[:, 0] * n_v + edges[:, 1]  # sorted (np.unique)
    a, b = np.array(perms)[:, edges[:, 0]], np.array(perms)[:, edges[:, 1]]
    image = np.minimum(a, b) * n_v + np.maximum(a, b)
    pos = np.minimum(np.searchsorted(key, image), len(key) - 1)
    symmetric = np.all(key[pos] == image, axis=0)  # (E,): every image of the edge is an edge
    if symmetric.all():
        return V, F, source
    tri = V[F]
    area_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # 2 A n
    normal = area_n / np.linalg.norm(area_n, axis=1)[:, None]
    length = _edge_lengths(V, F).max(axis=1)
    height = np.linalg.norm(area_n, axis=1) / length
    order = np.argsort(face_edge.reshape(-1), kind="stable")
    pairs = np.repeat(np.arange(len(F)), 3)[order].reshape(-1, 2)  # (E, 2): the two faces of each edge
    if len(pairs) != len(edges):
        raise MeshError("symmetric_triangulation needs a closed mesh (every edge in two faces); validate it first.")
    flat = np.einsum("ei,ei->e", normal[pairs[:, 0]], normal[pairs[:, 1]]) > np.cos(FLAT_ANGLE)
    # the polygons: faces joined across the flat edges that a symmetry does not keep
    join = pairs[flat & ~symmetric]
    graph = scipy.sparse.coo_matrix((np.ones(len(join)), (join[:, 0], join[:, 1])), shape=(len(F), len(F)))
    _, label = scipy.sparse.csgraph.connected_components(graph, directed=False)
    keep = np.ones(len(F), dtype=bool)
    new_v, new_f, new_src = [V], [], []
    members = np.argsort(label, kind="stable")
    bounds = np.searchsorted(label[members], np.arange(label.max() + 2))
    for r in np.unique(label[pairs[flat & ~symmetric, 0]]):
        region = members[bounds[r]:bounds[r + 1]]
        if len(region) < 2:
            continue
        fr = F[region]
        verts = np.unique(fr)
        directed = np.concatenate([fr[:, [0, 1]], fr[:, [1, 2]], fr[:, [2, 0]]])
        dkey = directed[:, 0] * n_v + directed[:, 1]
        rim = directed[~np.isin(directed[:, 1] * n_v + directed[:, 0], dkey)]
        inner = len(verts) - len(rim)  # vertices inside the polygon (e.g. where a quad's diagonals cross)
        if np.unique(rim[:, 0]).size != len(rim) or inner < 0 or len(fr) != len(rim) - 2 + 2 * inner:
            continue  # not a disk bounded by one loop
        if rim_crease_deg is not None:
            rim_key = np.minimum(rim[:, 0], rim[:, 1]) * n_v + np.maximum(rim[:, 0], rim[:, 1])
            across = pairs[np.searchsorted(key, rim_key)]
            if np.any(np.einsum("ei,ei->e", normal[across[:, 0]], normal[across[:, 1]])
                      > np.cos(np.radians(rim_crease_deg))):
                continue  # a rim edge that is not a crease: a facet of a round surface
        verts = np.unique(rim)
        centre = V[verts].mean(axis=0)
        n_r = area_n[region].sum(axis=0)
        n_r /= np.linalg.norm(n_r)
        if np.abs((V[verts] - centre) @ n_r).max() > tol:
            continue  # not flat enough: a re-triangulation would move the surface
        fan = np.cross(V[rim[:, 0]] - centre, V[rim[:, 1]] - centre) @ n_r
        if fan.min() <= 1e-9 * float(np.abs(fan).sum()):
            continue  # the fan from the centre would fold over (a non-convex polygon)
        fan_long = np.maximum.reduce([np.linalg.norm(V[rim[:, 0]] - centre, axis=1),
                                      np.linalg.norm(V[rim[:, 1]] - centre, axis=1),
                                      np.linalg.norm(V[rim[:, 1]] - V[rim[:, 0]], axis=1)])
        if (fan_long ** 2 / fan).max() > max_thinning * (length[region] ** 2 / np.linalg.norm(area_n[region], axis=1)).max():
            continue  # thinner triangles than the polygon has (a long quad): the symmetry is not worth them
        c_index = sum(len(x) for x in new_v)
        new_v.append(centre[None])
        new_f.append(np.column_stack([np.full(len(rim), c_index), rim]))
        new_src.append(np.full(len(rim), region[np.argmax(height[region])]))
        keep[region] = False
    if not new_f:
        return V, F, source
    V_all, F_all = np.vstack(new_v), np.concatenate([F[keep], *new_f]).astype(np.int64)
    used = np.zeros(len(V_all), dtype=bool)
    used[F_all] = True  # the vertices inside a re-triangulated polygon are dropped
    index = np.cumsum(used) - 1
    return V_all[used], index[F_all], np.concatenate([source[keep], *new_src])


def _panel_group(V: np.ndarray, F: np.ndarray, group: SymmetryGroup) -> tuple[str, np.ndarray | None]:
    """The symmetry group of the triangulation (name) and its vertex permutations, None if only the identity.

    As the solver finds it: ``group`` detected on the vertices (:func:`hulls.symmetry.detect_symmetry_auto`),
    kept are the elements that map the panels onto panels (:func:`hulls.panel_matching.vertex_permutations`).
    """
    if group.order < 2:
        return "C1", None
    kept, perm = vertex_permutations(V, F, group)
    if len(kept) < 2:
        return "C1", None
    name = group.name if len(kept) == group.order else SymmetryGroup(group.elements[kept], group.center).name
    return name, perm


def face_thickness(hull: Hull) -> tuple[np.ndarray, np.ndarray]:
    """Per face of ``hull``: the thickness across the body and the smaller of it and the gap to another part, m.

    Measured by :func:`local_thickness` at 4 points of each face (its centroid and the centroids of
    its three corner sub-triangles), the smallest of the four. The thickness counts between facing
    walls only (a plate, a fin: inf elsewhere); across a rounded body the chord near its rim is short
    but the curvature, not a thickness, sets the panel size there.
    """
    V, F = np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)
    tri = V[F]
    n_raw = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n = n_raw / np.linalg.norm(n_raw, axis=1)[:, None]
    bary = np.array([[1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
    pts = np.einsum("sk,fki->fsi", bary, tri).reshape(-1, 3)
    m = len(F)
    thick, gap, walls = local_thickness(hull, pts, np.repeat(n, 4, axis=0), np.repeat(np.arange(m), 4))
    thick = np.where(walls, thick, np.inf)
    return thick.reshape(m, 4).min(axis=1), np.minimum(thick, gap).reshape(m, 4).min(axis=1)


def _thin_part(name: str, thickness: np.ndarray, origin: np.ndarray, longest: np.ndarray, length_scale: float,
               thickness_fraction: float, why: str) -> tuple[float, float, str]:
    """(thickness of the thinnest thin part m, longest panel on a thin part m, warning text or "").

    ``thickness`` per input face, ``origin`` per panel the input face it lies on, ``longest`` per panel its
    longest edge (m); a part is thin below ``THIN_FRACTION`` of ``length_scale``, and not resolved where a
    panel on it is longer than ``thickness_fraction`` times the thickness; ``why`` says what left it so.
    """
    thin = thickness < THIN_FRACTION * length_scale
    on_thin = thin[origin]
    thin_size = float(longest[on_thin].max()) if on_thin.any() else 0.0
    t_thin = float(thickness[thin].min()) if thin.any() else float("inf")
    if not (on_thin.any() and thin_size > thickness_fraction * t_thin):
        return t_thin, thin_size, ""
    text = (f"{name!r}: a part of the body is {t_thin:.3g} m thick but its panels are up to {thin_size:.3g} m long "
            f"({why}); panel methods resolve a plate or fin only once its panels are smaller than its thickness, so "
            "the tensor can be off by tens of percent there. Raise the panel budget, or, for a flat plate or fin, "
            "solve it as a zero-thickness sheet on its mid-surface: kbem added-mass --thin-sheet MESH "
            "(bem.thin_sheet; the thickness adds O(thickness / width)).")
    return t_thin, thin_size, text


def warn_thin_parts(hull: Hull, why: str, thickness_fraction: float = DEFAULT_THICKNESS_FRACTION) -> str:
    """Warn (:class:`ThinPartWarning`) if a part of ``hull`` is thinner than its panels, as :func:`fit_panels` does.

    For a mesh solved as it is (not fitted): ``why`` says why its panels were not split (it ends the
    warning's parenthesis). Returns the warning's text, "" when every thin part is resolved.
    """
    thickness, _ = face_thickness(hull)
    V, F = np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)
    _, _, text = _thin_part(hull.name, thickness, np.arange(len(F)), _edge_lengths(V, F).max(axis=1),
                            hull.length_scale, thickness_fraction, why)
    if text:
        warnings.warn(text, ThinPartWarning, stacklevel=2)
    return text


def _more_symmetric_triangulation(hull: Hull, V: np.ndarray, F: np.ndarray, group: SymmetryGroup, order: int,
                                  budget: int | None, rim_crease_deg: float | None = None):
    """:func:`symmetric_triangulation` of ``hull`` (vertices V, faces F, panels following ``order`` maps of
    ``group``) if it makes the panels follow more of them, within ``budget`` panels (None: any) and valid:
    ``(hull, V, F, source, group name, vertex permutations)``; None to keep the input as it is."""
    V2, F2, src = symmetric_triangulation(V, F, group, rim_crease_deg=rim_crease_deg)
    changed = len(V2) != len(V) or len(F2) != len(F) or not np.array_equal(F2, F)
    within = budget is None or len(F2) <= budget
    name2, perm2 = _panel_group(V2, F2, group) if changed and within else ("C1", None)
    if perm2 is None or len(perm2) <= order:
        return None
    try:
        checked = validate_hull(V2, F2, name=hull.name)
    except MeshError:  # e.g. a fan triangle below the area tolerance: keep the input as it is
        return None
    if checked.n_panels != len(F2) or not np.array_equal(np.asarray(checked.faces), F2) \
            or len(checked.vertices) != len(V2):
        return None
    return checked, V2, F2, src, name2, perm2


def refan_creased_polygons(hull: Hull, crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG) -> tuple[Hull, str]:
    """The flat faces bounded by creases (end caps) re-fanned from their centre where their triangles break a
    symmetry of the vertices and the new fan restores it; the surface unchanged.

    For the smooth geometry's ladder, which keeps the input's triangulation on every level: a cylinder's flat
    end caps fanned from a rim vertex keep its panels from folding on its turns (a 124-panel LAUV collision
    mesh folded on D4 instead of its 32 segments). Unlike :func:`fit_panels` nothing is split and only
    polygons whose every rim edge is sharper than ``crease_angle_deg`` (degrees) are re-fanned
    (:func:`symmetric_triangulation` with ``rim_crease_deg``): a flat facet of a round hull is left as it
    is, as a vertex at its centre would pull the reconstructed surface onto the chord.

    Returns the hull (``hull`` itself when nothing was done) and one sentence for reports ("" then).
    """
    V = np.asarray(hull.vertices, dtype=np.float64)
    F = np.asarray(hull.faces, dtype=np.int64)
    group, _ = detect_symmetry_auto(V, F)
    name, perm = _panel_group(V, F, group)
    order = 1 if perm is None else len(perm)
    if group.order <= order:
        return hull, ""
    better = _more_symmetric_triangulation(hull, V, F, group, order, None, rim_crease_deg=crease_angle_deg)
    if better is None:
        return hull, ""
    refanned, _, F2, _, name2, _ = better
    return refanned, (f"flat faces bounded by creases re-fanned from their centres ({hull.n_panels} -> "
                      f"{len(F2)} panels, the surface unchanged) so that the panels follow {name2}, not {name}")


def fit_panels(hull: Hull, max_panels: int | None = None, *, max_aspect: float = DEFAULT_MAX_ASPECT,
               thickness_fraction: float = DEFAULT_THICKNESS_FRACTION, edge_grading: float = DEFAULT_EDGE_GRADING,
               edge_size: float | None = None, neighbour_ratio: float = DEFAULT_NEIGHBOUR_RATIO,
               crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG, symmetrize: bool = True,
               warn: bool = True) -> FittedMesh:
    """Split the panels of ``hull`` that are too large for the geometry; the polyhedron stays exactly the same.

    Parameters
    ----------
    hull : a closed, outward :class:`hulls.Hull`, vertices in m.
    max_panels : panel budget (default: the larger of ``DEFAULT_MAX_PANELS`` and 4x the input;
        never below the input's count).
    max_aspect : split a face whose longest edge exceeds this many times its height.
    thickness_fraction : split a face longer than this times the local thickness (and gap).
    edge_grading, edge_size : split a face longer than ``max(edge_size, edge_grading * d)``,
        d the distance (m) from its centroid to the nearest sharp edge. ``edge_size`` defaults
        to 1/16 of the body's length scale (bounding-box diagonal); None with no sharp edges.
    neighbour_ratio : split a face larger (square root of the area) than this many times an
        edge-neighbour.
    crease_angle_deg : facets meeting at more than this (degrees) make a sharp edge.
    symmetrize : first re-triangulate the flat polygons whose triangles break a symmetry of the
        vertices (:func:`symmetric_triangulation`), when the budget allows and the panels then
        follow more of that symmetry (otherwise the input is kept as it is).
    warn : emit a :class:`ThinPartWarning` for parts left thinner than their panels.

    The splitting keeps the symmetry group of the (re-)triangulation: a mesh that maps onto itself
    panel by panel under mirrors and rotations still does after fitting (:func:`symmetric_bisect_faces`),
    so the solver can fold every level over it.

    Returns
    -------
    FittedMesh (the split hull, counts, the thinnest part and the panel size there).
    """
    if not isinstance(hull, Hull):
        raise MeshError(f"fit_panels expects a hulls.Hull (load_hull or a generator), got {type(hull).__name__}.")
    n0 = hull.n_panels
    budget = max(DEFAULT_MAX_PANELS, 4 * n0) if max_panels is None else int(max_panels)
    if budget < n0:
        raise MeshError(f"fit_panels: max_panels {budget} is below the mesh's {n0} panels; pass at least {n0}.")
    for name, value, low in (("max_aspect", max_aspect, 1.0), ("thickness_fraction", thickness_fraction, 0.0),
                             ("edge_grading", edge_grading, 0.0), ("neighbour_ratio", neighbour_ratio, 1.0)):
        if not (np.isfinite(value) and value > low):
            raise MeshError(f"fit_panels: {name} must be a finite number > {low:g}, got {value!r}.")
    V = np.array(hull.vertices, dtype=np.float64)
    F = np.array(hull.faces, dtype=np.int64)
    L = hull.length_scale
    group, _ = detect_symmetry_auto(V, F)
    height_input = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1) \
        / _edge_lengths(V, F).max(axis=1)
    source = np.arange(n0)  # the input face each working face lies on
    work = hull
    group_name, vertex_perm = _panel_group(V, F, group)
    order = 1 if vertex_perm is None else len(vertex_perm)
    if symmetrize and group.order > order:
        better = _more_symmetric_triangulation(hull, V, F, group, order, budget)
        if better is not None:
            work, V, F, source, group_name, vertex_perm = better
    m0 = len(F)
    segments = sharp_edges(V, F, crease_angle_deg)
    h_edge = L / 16.0 if edge_size is None else float(edge_size)
    if not (np.isfinite(h_edge) and h_edge > 0.0):
        raise MeshError(f"fit_panels: edge_size must be a positive length in m, got {edge_size!r}.")
    # thickness and gap are measured once on the input facets (the surface does not change);
    # children inherit the smallest value measured on their ancestor face at 4 points
    thickness, feature = face_thickness(work)
    tri = V[F]
    n_raw = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length0 = _edge_lengths(V, F).max(axis=1)
    # the height of the input facet: a fan of a re-triangulated polygon has that of the polygon's widest triangle
    height0 = np.maximum(2.0 * 0.5 * np.linalg.norm(n_raw, axis=1) / length0, height_input[source])
    origin = np.arange(m0)
    reasons = {"aspect": 0, "thickness": 0, "gap": 0, "edge": 0, "neighbour": 0}
    resolved = True
    for _ in range(MAX_PASSES):
        length = _edge_lengths(V, F)
        longest = length.max(axis=1)
        tri = V[F]
        height = height0[origin]
        d_edge = distance_to_segments(tri.mean(axis=1), segments)
        edges, face_edge = _edges(F)
        # the smallest size (sqrt of the area) among the edge neighbours
        size = np.sqrt(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1))
        flat = face_edge.reshape(-1)
        small = np.full(len(edges), np.inf)
        np.minimum.at(small, flat, np.repeat(size, 3))
        neighbour_min = small[face_edge].min(axis=1)
        over = longest * (1.0 - TIE)  # a face is too long only beyond the tie margin (see TIE)
        rules = {
            "aspect": over > max_aspect * height,
            "thickness": over > thickness_fraction * thickness[origin],
            "gap": over > thickness_fraction * feature[origin],
            "edge": over > np.maximum(h_edge, edge_grading * d_edge),
            "neighbour": size * (1.0 - TIE) > neighbour_ratio * neighbour_min,
        }
        marked = np.zeros(len(F), dtype=bool)
        for key, rule in rules.items():
            reasons[key] += int(rule.sum())
            marked |= rule
        if not marked.any():
            break
        new_v, new_f, parent, new_perm = symmetric_bisect_faces(V, F, marked, vertex_perm)
        if len(new_f) > budget:
            # split only the worst faces, as many as the budget allows
            resolved = False
            badness = longest / np.minimum.reduce([
                np.where(rules["aspect"], max_aspect * height, np.inf),
                np.where(rules["thickness"] | rules["gap"], thickness_fraction * feature[origin], np.inf),
                np.where(rules["edge"], np.maximum(h_edge, edge_grading * d_edge), np.inf),
                np.where(rules["neighbour"], neighbour_ratio * neighbour_min * longest / size, np.inf)])
            # by thresholds between clusters of equal badness (values closer than 10 TIE in ratio,
            # chained), so faces a symmetry maps to each other are split together and a symmetric
            # mesh stays symmetric
            level = np.where(marked, np.log(np.where(marked, badness, 1.0)), -np.inf)
            ranked = np.sort(level[marked])[::-1]
            starts = np.concatenate([[True], ranked[:-1] - ranked[1:] > 10.0 * TIE])
            ends = np.concatenate([starts[1:], [True]])
            thresholds = ranked[ends]  # the smallest value of each cluster, largest cluster first
            k = 0
            lo, hi = 0, len(thresholds)  # the largest prefix of thresholds that fits the budget
            while lo < hi:
                mid = (lo + hi + 1) // 2
                v_try, f_try, p_try, perm_try = symmetric_bisect_faces(V, F, level >= thresholds[mid - 1], vertex_perm)
                if len(f_try) <= budget:
                    lo, k = mid, mid
                    new_v, new_f, parent, new_perm = v_try, f_try, p_try, perm_try
                else:
                    hi = mid - 1
            if vertex_perm is not None:
                # with a symmetry every cluster holds whole orbits (up to |G| faces, 128 for a 32-sided
                # body of revolution): after the largest prefix, each next cluster that still fits is split
                # too, worst first (the LAUV stopped at 1024 of 1500 panels without this)
                chosen = level >= thresholds[k - 1] if k > 0 else np.zeros(len(F), dtype=bool)
                fails = 0
                for j in range(k, len(thresholds)):
                    upper = thresholds[j - 1] if j > 0 else np.inf
                    trial = chosen | ((level >= thresholds[j]) & (level < upper))
                    v_try, f_try, p_try, perm_try = symmetric_bisect_faces(V, F, trial, vertex_perm)
                    if len(f_try) <= budget:
                        chosen, k = trial, k + 1
                        new_v, new_f, parent, new_perm = v_try, f_try, p_try, perm_try
                    else:
                        fails += 1
                        if fails >= GREEDY_TRIES:
                            break
            if k > 0:
                V, F, origin, vertex_perm = new_v, new_f, origin[parent], new_perm
            break
        V, F, origin, vertex_perm = new_v, new_f, origin[parent], new_perm
    else:
        resolved = False
    fitted = validate_hull(V, F, name=hull.name if len(F) == n0 else f"{hull.name}_fitted")
    min_thickness = float(thickness.min()) if np.isfinite(thickness).any() else float("inf")
    t_thin, thin_size, text = _thin_part(hull.name, thickness, origin, _edge_lengths(V, F).max(axis=1), L,
                                         thickness_fraction, f"the panel budget {budget} stops the splitting")
    message = f"panels fitted to the geometry: {n0} -> {len(F)} (flat splits, the polyhedron unchanged"
    message += f", symmetry {group_name} kept)" if group_name != "C1" else ")"
    if not resolved:
        message += f"; panel budget {budget} reached before every rule was met"
    if text:
        message += f"; thin part {t_thin:.3g} m thick with panels up to {thin_size:.3g} m (not resolved)"
        if warn:
            warnings.warn(text, ThinPartWarning, stacklevel=2)
    return FittedMesh(hull=fitted, panels_before=n0, panels_after=len(F), reasons=reasons,
                      min_thickness=min_thickness, thin_panel_size=thin_size, resolved=resolved, message=message,
                      symmetry=group_name)
