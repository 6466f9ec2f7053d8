"""Nested refinement of a closed triangle mesh onto the smooth surface it samples.

A tessellated hull (a CAD export, a generator's mesh) has its vertices on the
body's surface and flat facets between them. :func:`refine_smooth` splits
every triangle into four and puts each new edge-midpoint vertex on a smooth
surface reconstructed from the mesh alone, so the refined mesh is a *nested*
refinement of the same body: the vertices stay on the surface, the facets
halve in size. That pair is what Richardson extrapolation of a panel method
needs (:mod:`bem.extrapolation`), with no access to the body's equation.

The reconstruction, per edge (a, b) with unit surface normals n_a, n_b at its
ends: the curve through a and b perpendicular to n_a and n_b (a quadratic
Hermite arc) passes its middle at

    m = (a + b) / 2 + w d,   w = -(b - a) . (n_a - n_b) / 8,   d = (n_a + n_b) / |n_a + n_b|,

which for an arc of radius R and chord L is the sagitta L^2 / (8 R) up to
O(L^4 / R^3). The vertex normals start as Max's (1999) weighted sum of the
facet normals around a vertex, ``sum (e1 x e2) / (|e1|^2 |e2|^2)`` over the
corner's two edges e1, e2 (exact on a sphere, second-order accurate on a
smooth surface), and are then refined by a least-squares cubic height fit
over the vertex's 2-ring, third-order accurate, wherever that 2-ring is
smooth: the midpoints land on the surface to fourth order (16x closer per
halving of the panel size, measured on the sphere). On ring meshes of the
(3, 1, 0.5) ellipsoid the fit brings the mean normal error from 0.42 to 0.10
degrees, and the mesh-only extrapolation of bem.extrapolation from 0.091 % to
0.031 % (5008 panels).

Sharp edges stay sharp. An edge whose two facets meet at more than
``crease_angle_deg`` (default 60 degrees) is a crease: its midpoint is not
moved, and the normals at its end vertices are averaged separately on each
side (per face corner, over the facets reachable around the vertex without
crossing a crease), so a flat face next to a rim stays flat. A cube refines to
the same cube; a faceted body meshed too coarsely for its curvature is
treated as having edges wherever its facets turn by more than the angle.

:func:`refine_flat` is the other refinement: every triangle split in four at
its edge midpoints, nothing moved, so the polyhedron is exactly the user's
(volume, area, every surface integral of a linear field unchanged); only the
panels get smaller. It is what an error estimate of the flat geometry needs
(:mod:`bem.convergence`).

Depends on: numpy, scipy.sparse, hulls.mesh.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from .errors import MeshRepairWarning
from .mesh import Hull, MeshError, validate_hull

__all__ = ["DEFAULT_CREASE_ANGLE_DEG", "CoarseMeshWarning", "StretchedEdgeWarning", "corner_normals", "reconstruction_perturbations", "refine_flat",
           "refine_smooth", "subdivide"]

#: Facets meeting at a larger angle (degrees) are taken as a sharp edge of the body. A
#: coarse mesh of a smooth body turns by up to 50-60 degrees at tips and rims (the 1256-panel
#: (1, 1, 0.3) ellipsoid: 56), which 45 would wrongly keep sharp (mesh-only extrapolation off
#: by 2.7 % there, 0.73 % with 60); fins, chines and transoms turn by 90 or more.
DEFAULT_CREASE_ANGLE_DEG = 60.0
#: A midpoint never moves further than this fraction of its edge's length (a quarter
#: circle's sagitta is 0.21 of its chord): a guard against folding on a mesh far too
#: coarse for its curvature.
MAX_OFFSET_FRACTION = 0.25
#: Facets turning by more than this (degrees) across a smooth edge resolve the curvature
#: poorly; more than COARSE_EDGE_FRACTION of such edges triggers a CoarseMeshWarning.
#: Measured on ellipsoid ring meshes: 0 % of the edges on a 1200-panel (2, 1, 1) spheroid and
#: 1.1 % on a 5008-panel (3, 1, 0.5) ellipsoid (extrapolated from the mesh to 0.02 % and
#: 0.03 %); 18 % on a 240-panel spheroid and 12 % on a 1248-panel (3, 1, 0.5), where the
#: mesh-only extrapolation is off by 0.4 % and 1.1 %.
COARSE_TURN_DEG = 20.0
COARSE_EDGE_FRACTION = 0.02
#: An edge more than this many times longer than the shortest edge at either of its ends is *stretched*: its
#: end normals come from facets much smaller than it, so the arc through it extrapolates their curvature
#: over its whole length. CAD exports store a straight cylinder as long quads between two rings: 40-400x
#: on the LAUV, Slocum and Mk 48 collision meshes and trimesh's capsule, whose smooth surface then bulged
#: by up to its radius (58 % more volume); generated ring and icosphere meshes of smooth bodies stay below 2.
STRETCHED_EDGE_RATIO = 8.0


class StretchedEdgeWarning(UserWarning):
    """The smooth reconstruction moved the midpoints of edges much longer than the facets at their ends."""


class CoarseMeshWarning(UserWarning):
    """The mesh is too coarse for its curvature for the smooth reconstruction to be reliable."""


def subdivide(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Midpoint subdivision: every triangle into four, orientation kept.

    Returns the old vertices followed by one midpoint per edge, the (4 m, 3)
    faces, the (n_edges, 2) sorted end vertices of each new vertex's edge, and
    ``slot_edge`` (m, 3): the edge index of face f's edge k -> k + 1.
    """
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    inverse = inverse.reshape(3, -1)
    m01, m12, m20 = len(vertices) + inverse
    a, b, c = faces.T
    new_faces = np.concatenate([
        np.stack([a, m01, m20], axis=1),
        np.stack([m01, b, m12], axis=1),
        np.stack([m20, m12, c], axis=1),
        np.stack([m01, m12, m20], axis=1),
    ])
    midpoints = 0.5 * (vertices[unique[:, 0]] + vertices[unique[:, 1]])
    return np.vstack([vertices, midpoints]), new_faces.astype(np.int64), unique, np.ascontiguousarray(inverse.T)


def _validate_derived(vertices, faces, name: str) -> Hull:
    """`validate_hull` of a mesh made from a validated hull, without repeating its notes as warnings.

    The notes (the parts solved as one vehicle, a part dropped, ...) were the input's, and the input's
    warnings said them; every level of a ladder said them again. They stay in ``Hull.warnings``.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRepairWarning)
        return validate_hull(vertices, faces, name=name)


def refine_flat(hull: Hull, levels: int = 1) -> Hull:
    """``hull`` with every panel split in four at its edge midpoints, ``levels`` times; geometry unchanged.

    Every new vertex is the midpoint of an edge of a flat facet, so the refined surface is the
    same polyhedron point for point: the same volume, area, centroid and symmetry, 4^levels
    times the panels (each of a quarter of its parent's area). Returns a validated Hull named
    ``<name>_flat<levels>``.
    """
    if not isinstance(hull, Hull):
        raise MeshError(f"refine_flat expects a hulls.Hull (load_hull or a generator), got {type(hull).__name__}.")
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 0:
        raise MeshError(f"refine_flat: 'levels' must be a non-negative integer, got {levels!r}.")
    if levels == 0:
        return hull
    vertices, faces = np.array(hull.vertices, dtype=np.float64), np.array(hull.faces, dtype=np.int64)
    for _ in range(int(levels)):
        vertices, faces, _, _ = subdivide(vertices, faces)
    return _validate_derived(vertices, faces, f"{hull.name}_flat{int(levels)}")


def _check_crease_angle(crease_angle_deg) -> float:
    try:
        angle = float(crease_angle_deg)
    except (TypeError, ValueError):
        raise MeshError(f"crease_angle_deg must be an angle in degrees, got {crease_angle_deg!r}.") from None
    if not 0.0 < angle < 180.0:
        raise MeshError(
            f"crease_angle_deg must lie strictly between 0 and 180 degrees (facets turning by more are a "
            f"sharp edge; 60 is the default), got {crease_angle_deg!r}."
        )
    return angle


def _edge_pairs(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each directed face edge (f, k): k -> k+1, the (face, slot) of the same edge in the other face.

    Returns ``other_face`` and ``other_slot``, both (m, 3). Needs a closed, consistently
    oriented manifold (every edge in exactly two faces, once in each direction).
    """
    m = len(faces)
    start = faces.reshape(-1)
    end = np.roll(faces, -1, axis=1).reshape(-1)
    n = int(faces.max()) + 1
    key = start * n + end
    reverse = end * n + start
    order = np.argsort(key)
    pos = np.searchsorted(key[order], reverse)
    if np.any(pos >= len(key)) or np.any(key[order[np.minimum(pos, len(key) - 1)]] != reverse):
        raise MeshError("refine_smooth needs a closed, consistently oriented mesh; validate it first "
                        "(hulls.validate_hull).")
    twin = order[pos]
    return (twin // 3).reshape(m, 3), (twin % 3).reshape(m, 3)


def corner_normals(vertices, faces, crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG) -> np.ndarray:
    """Unit surface normals at every face corner, (m, 3 corners, 3), out of the body.

    Max's (1999) weights, summed per smoothing group: the corners around a
    vertex that are connected through edges which are not creases (facets
    turning by less than ``crease_angle_deg``); away from creases and sharp
    points refined by a cubic height fit over the vertex's 2-ring. On a smooth
    mesh every corner of a vertex gets the same normal.
    """
    return _corner_normals(vertices, faces, _check_crease_angle(crease_angle_deg))[0]


def _corner_normals(vertices, faces, angle: float, cubic_fit: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`corner_normals`, per corner whether it is a sharp point (m, 3) bool, and per face
    edge k -> k+1 the cosine of the angle its two facets turn by (m, 3).

    Max's normals per smoothing group, then, at vertices with one group and a smooth 2-ring,
    the cubic-fit normal of :func:`_cubic_fit_normals`. A corner is sharp where its facet's
    normal is more than ``angle`` (degrees) from Max's corner normal: the tip of a cone, where
    the facets around a vertex turn gradually (no crease between neighbours) but the vertex
    has no tangent plane.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    tri = V[F]  # (m, 3, 3)
    e1 = np.roll(tri, -1, axis=1) - tri  # corner k: to vertex k+1
    e2 = np.roll(tri, 1, axis=1) - tri  # corner k: to vertex k-1
    weight = np.cross(e1, e2) / (np.einsum("fki,fki->fk", e1, e1) * np.einsum("fki,fki->fk", e2, e2))[..., None]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face_n /= np.linalg.norm(face_n, axis=1)[:, None]

    other_face, other_slot = _edge_pairs(F)
    m = len(F)
    f_idx = np.repeat(np.arange(m), 3).reshape(m, 3)
    k_idx = np.tile(np.arange(3), (m, 1))
    cos_turn = np.einsum("fi,fki->fk", face_n, face_n[other_face])
    smooth = cos_turn > np.cos(np.radians(angle))
    # Edge (f, k): k -> k+1 is edge (g, l): l -> l+1 reversed, so vertex k of f is vertex l+1 of g,
    # and vertex k+1 of f is vertex l of g. Join those corners where the edge is smooth.
    g, l, f, k = other_face[smooth], other_slot[smooth], f_idx[smooth], k_idx[smooth]
    rows = np.concatenate([3 * f + k, 3 * f + (k + 1) % 3])
    cols = np.concatenate([3 * g + (l + 1) % 3, 3 * g + l])
    graph = scipy.sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * m, 3 * m))
    _, group = scipy.sparse.csgraph.connected_components(graph, directed=False)
    total = np.zeros((group.max() + 1, 3))
    np.add.at(total, group, weight.reshape(-1, 3))
    normals = total[group]
    length = np.linalg.norm(normals, axis=1)
    # A group whose weights cancel (a needle tip): fall back to the facet normal.
    fallback = face_n[np.repeat(np.arange(m), 3)]
    normals = np.where((length > 0.0)[:, None], normals / np.where(length > 0.0, length, 1.0)[:, None], fallback)
    normals = normals.reshape(m, 3, 3)
    sharp = np.einsum("fki,fi->fk", normals, face_n) < np.cos(np.radians(angle))
    if not cubic_fit:
        return normals, sharp, cos_turn
    # Where a vertex and its whole 2-ring are smooth, refine Max's normal by a cubic fit.
    n_vertices = len(V)
    corner_vertex = F.reshape(-1)
    vertex_of_group = np.unique(np.stack([corner_vertex, group]), axis=1)[0]
    several = np.bincount(vertex_of_group, minlength=n_vertices) > 1  # a crease passes the vertex
    several[corner_vertex[sharp.reshape(-1)]] = True
    vertex_normal = np.zeros((n_vertices, 3))
    vertex_normal[corner_vertex] = normals.reshape(-1, 3)
    fitted, ok = _cubic_fit_normals(V, F, vertex_normal, ~several)
    use = ok[corner_vertex]
    flat = normals.reshape(-1, 3)
    flat[use] = fitted[corner_vertex[use]]
    return flat.reshape(m, 3, 3), sharp, cos_turn


#: A cubic fit of the surface height needs its 9 coefficients well determined: at least this
#: many neighbours in the 2-ring.
MIN_FIT_NEIGHBOURS = 12
#: A fitted normal further than this (degrees) from Max's is not trusted.
MAX_FIT_CORRECTION_DEG = 10.0


def _cubic_fit_normals(V: np.ndarray, F: np.ndarray, n0: np.ndarray, smooth: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Vertex normals from a least-squares cubic height function over each vertex's 2-ring.

    In the tangent frame of the first estimate ``n0`` (n, 3), the neighbours' heights are fit
    by ``z = a x + b y + (quadratic) + (cubic)``; the normal is ``n0 - a t1 - b t2``, normalised.
    The cubic terms keep the gradient at the vertex free of the O(h^2) bias a quadratic fit
    has, so the normal is third-order accurate where Max's is second-order (measured on ring
    meshes of the (3, 1, 0.5) ellipsoid: mean error 0.10 degrees against 0.42). Used only at
    vertices whose 2-ring is ``smooth`` (n,) bool (no crease, no sharp point), with enough
    neighbours, and where the correction is small; ``ok`` (n,) says where.
    """
    n = len(V)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    ring = scipy.sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    ring = ((ring + ring.T) > 0).astype(np.float64)
    two_ring = ((ring @ ring + ring) > 0).tocoo()
    v, u = two_ring.row, two_ring.col
    keep = v != u
    order = np.argsort(v[keep], kind="stable")
    v, u = v[keep][order], u[keep][order]
    # a vertex is fit only if it and every vertex of its 2-ring are smooth
    bad_near = np.bincount(v, weights=(~smooth[u]).astype(np.float64), minlength=n) > 0.0
    count = np.bincount(v, minlength=n)
    candidate = smooth & ~bad_near & (count >= MIN_FIT_NEIGHBOURS)
    helper = np.where(np.abs(n0[:, [0]]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n0, helper)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    t2 = np.cross(n0, t1)
    d = V[u] - V[v]
    scale = np.sqrt(np.bincount(v, weights=np.einsum("pi,pi->p", d, d), minlength=n) / np.maximum(count, 1))
    d = d / np.where(scale > 0.0, scale, 1.0)[v, None]
    x = np.einsum("pi,pi->p", d, t1[v])
    y = np.einsum("pi,pi->p", d, t2[v])
    z = np.einsum("pi,pi->p", d, n0[v])
    design = np.stack([x, y, x * x, x * y, y * y, x**3, x * x * y, x * y * y, y**3], axis=1)
    # sums over each vertex's neighbours (the pairs are sorted by v)
    starts = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
    normal_matrix = np.zeros((n, 9, 9))
    moment = np.zeros((n, 9))
    normal_matrix[v[starts]] = np.add.reduceat(design[:, :, None] * design[:, None, :], starts, axis=0)
    moment[v[starts]] = np.add.reduceat(z[:, None] * design, starts, axis=0)
    normal_matrix[~candidate] = np.eye(9)
    moment[~candidate] = 0.0
    well_posed = np.linalg.cond(normal_matrix) < 1e8
    normal_matrix[~well_posed] = np.eye(9)
    coef = np.linalg.solve(normal_matrix, moment[..., None])[..., 0]
    fitted = n0 - coef[:, [0]] * t1 - coef[:, [1]] * t2
    fitted /= np.linalg.norm(fitted, axis=1)[:, None]
    ok = candidate & well_posed & (np.einsum("vi,vi->v", fitted, n0) > np.cos(np.radians(MAX_FIT_CORRECTION_DEG)))
    return fitted, ok


#: Facets turning by less than this (degrees) at a crease could as well be an under-resolved
#: round (the mesh alone cannot say): the crease's would-be sagitta counts as uncertainty.
#: A box's 90-degree edges are taken as real.
AMBIGUOUS_CREASE_DEG = 90.0


def _midpoint_uncertainty(chord, na, nb, offset, cos_turn, moved, crease, bulge=None) -> np.ndarray:
    """(e,) how far (m) each new midpoint may be from the body, from the edge's own data.

    Three terms, each an error the Hermite midpoint makes that the mesh shows:

    * the end normals' disagreement with the chord: on an arc through a and b perpendicular to
      exact normals ``(b - a) . (n_a + n_b)`` vanishes up to the curvature's variation along
      the edge, while an error dn in the normals makes it ~ L dn, the same size as the error it
      makes in the sagitta ``(b - a) . (n_a - n_b) / 8``; counted as ``|(b - a) . (n_a + n_b)| / 8``;
    * the quadratic arc's own error: against the circular arc with the same end normals the
      sagitta is short by ``|w| tan^2(theta / 4)`` (theta the angle between n_a and n_b);
    * at a crease whose facets turn by tau < ``AMBIGUOUS_CREASE_DEG``, the sagitta the edge
      would have if it were an under-resolved round, ``L tan(tau / 4) / 2``;
    * on a stretched edge (``STRETCHED_EDGE_RATIO``), the whole move ``bulge`` = ``|w|``: the mesh
      cannot tell a long arc from a straight generator whose end normals the small facets beside it tilt.

    Measured on ellipsoid mesh files (benchmarks/bench_reconstruction.py) the area-weighted sum
    is 0.8-10x the true area-weighted distance of the level-1 midpoints from the body.
    """
    length = np.linalg.norm(chord, axis=1)
    chord_residual = np.abs(np.einsum("ei,ei->e", chord, na + nb)) / 8.0
    theta = np.arccos(np.clip(np.einsum("ei,ei->e", na, nb), -1.0, 1.0))
    arc = np.abs(offset) * np.tan(theta / 4.0) ** 2
    turn = np.arccos(np.clip(cos_turn, -1.0, 1.0))
    ambiguous = crease & (turn < np.radians(AMBIGUOUS_CREASE_DEG))
    extra = 0.0 if bulge is None else bulge
    return (np.where(moved, chord_residual + arc, 0.0) + np.where(ambiguous, 0.5 * length * np.tan(turn / 4.0), 0.0)
            + extra)


def _split_smooth(vertices: np.ndarray, faces: np.ndarray, angle: float, cubic_fit: bool = True,
                  uncertainty: bool = False):
    """One smooth 4x split: the new vertices and faces, and per new vertex whether its edge is coarse.

    The new vertices are :func:`subdivide`'s (old vertices first, then one per edge), each edge
    midpoint moved by the Hermite-arc sagitta along the mean of its ends' corner normals (the
    module docstring); ``cubic_fit=False`` uses Max's normals without the cubic-fit refinement
    (a second, less accurate reconstruction of the same vertices). With ``uncertainty`` also
    returns, per new vertex, :func:`_midpoint_uncertainty` (m) and the unit direction it is
    measured along (the midpoint's move direction; the facets' mean normal on a crease).
    """
    normals, sharp, cos_turn_at = _corner_normals(vertices, faces, angle, cubic_fit=cubic_fit)
    n_old = len(vertices)
    new_vertices, new_faces, _, slot_edge = subdivide(vertices, faces)
    # Each edge is seen from two faces; across a smooth edge both give the same normals.
    # Take the ends' corner normals from the first face that holds the edge.
    flat = slot_edge.reshape(-1)
    _, first = np.unique(flat, return_index=True)
    f, k = first // 3, first % 3
    ia, ib = faces[f, k], faces[f, (k + 1) % 3]
    a, b = vertices[ia], vertices[ib]
    na, nb = normals[f, k], normals[f, (k + 1) % 3]
    cos_turn = cos_turn_at[f, k]
    crease = cos_turn <= np.cos(np.radians(angle))
    coarse = ~crease & (cos_turn < np.cos(np.radians(COARSE_TURN_DEG)))
    chord = b - a
    offset = -np.einsum("ei,ei->e", chord, na - nb) / 8.0
    direction = na + nb
    size = np.linalg.norm(direction, axis=1)
    # A sharp edge, or an edge from a sharp point (a cone's generator), stays straight.
    ok = ~crease & ~sharp[f, k] & ~sharp[f, (k + 1) % 3] & (size > 1e-3)
    direction = direction / np.where(size > 0.0, size, 1.0)[:, None]
    length = np.linalg.norm(chord, axis=1)
    limit = MAX_OFFSET_FRACTION * length
    offset = np.where(ok, np.clip(offset, -limit, limit), 0.0)
    new_vertices[n_old:] += offset[:, None] * direction
    shortest = np.full(n_old, np.inf)
    np.minimum.at(shortest, ia, length)
    np.minimum.at(shortest, ib, length)
    stretched = length > STRETCHED_EDGE_RATIO * np.minimum(shortest[ia], shortest[ib])
    bulge = np.where(ok & stretched, np.abs(offset), 0.0)
    if not uncertainty:
        return new_vertices, new_faces, coarse, bulge
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face_n /= np.linalg.norm(face_n, axis=1)[:, None]
    facet_mean = face_n[f] + face_n[_edge_pairs(faces)[0][f, k]]
    facet_mean /= np.maximum(np.linalg.norm(facet_mean, axis=1), 1e-12)[:, None]
    measured_along = np.where(ok[:, None], direction, facet_mean)
    u = _midpoint_uncertainty(chord, na, nb, offset, cos_turn, ok, crease, bulge)
    return new_vertices, new_faces, coarse, u, measured_along


def refine_smooth(hull: Hull, levels: int = 1, crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG) -> Hull:
    """``hull`` with every panel split in four, new vertices on the reconstructed smooth surface.

    Parameters
    ----------
    hull : a closed, outward :class:`hulls.Hull` (vertices in m) whose vertices lie on the
        body's surface.
    levels : how many times to split (4^levels times the panels).
    crease_angle_deg : facets meeting at more than this angle (degrees) are a sharp edge of the
        body, left sharp.

    Returns
    -------
    A validated Hull named ``<name>_smooth<levels>``. It keeps every vertex of ``hull`` and
    every symmetry of it that maps vertices to vertices (the construction commutes with rigid
    maps and reflections). The reconstruction needs panels small against the radii of
    curvature; where the facets turn by more than the crease angle the body is taken as
    edged there.
    """
    if not isinstance(hull, Hull):
        raise MeshError(f"refine_smooth expects a hulls.Hull (load_hull or a generator), got {type(hull).__name__}.")
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 0:
        raise MeshError(f"refine_smooth: 'levels' must be a non-negative integer, got {levels!r}.")
    _check_crease_angle(crease_angle_deg)
    vertices = np.array(hull.vertices, dtype=np.float64)
    faces = np.array(hull.faces, dtype=np.int64)
    for _ in range(int(levels)):
        size = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
        vertices, faces, coarse, bulge = _split_smooth(vertices, faces, float(crease_angle_deg))
        if bulge.max() > 1e-3 * size:
            warnings.warn(
                f"{hull.name!r}: {int(np.count_nonzero(bulge > 0.0))} edges more than {STRETCHED_EDGE_RATIO:g}x longer than "
                f"the shortest edge at their ends (long facets, as CAD stores a straight cylinder) had their midpoints "
                f"moved by up to {bulge.max():.3g} m on normals the small facets beside them set: the smooth surface "
                "is uncertain there by as much (an error estimate of the smooth geometry counts it). If those facets "
                "are straight, the flat geometry is the body; else mesh them with shorter edges.",
                StretchedEdgeWarning, stacklevel=2)
        if coarse.mean() > COARSE_EDGE_FRACTION:
            warnings.warn(
                f"{hull.name!r}: {int(coarse.sum())} of {len(coarse)} edges ({100 * coarse.mean():.0f} %) have facets "
                f"turning by {COARSE_TURN_DEG:g}-{float(crease_angle_deg):g} degrees: the mesh is coarse for its "
                "curvature there, so the reconstructed surface, and an extrapolation built on it, is unreliable. "
                "Use a mesh with smaller panels where the body curves.",
                CoarseMeshWarning, stacklevel=2)
    name = hull.name if levels == 0 else f"{hull.name}_smooth{int(levels)}"
    refined = _validate_derived(vertices, faces, name)
    if refined.n_panels != hull.n_panels * 4 ** int(levels) or refined.volume <= 0.0:
        raise MeshError(f"refine_smooth: refining {hull.name!r} folded panels (the mesh is too coarse for its "
                        "curvature); refine it with more panels first or lower crease_angle_deg.")
    return refined


def reconstruction_perturbations(hull: Hull, crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG) -> list[Hull]:
    """The first smooth refinement of ``hull`` with its midpoints moved by their uncertainty, one
    direction group at a time: a (possibly empty) list of up to three validated Hulls.

    Every new midpoint of ``refine_smooth(hull)`` moves outward by :func:`_midpoint_uncertainty`
    (m) along its move direction (the facets' mean normal on a crease); the midpoints are grouped
    by which principal axis of the vertex cloud their direction is closest to (the ends, sides and
    top/bottom of a hull: a group keeps every mirror symmetry of the vertices, and moves of one
    sign within it do not cancel in the terms that one part of the surface dominates, such as
    surge at the ends). A group whose midpoints have no uncertainty (the flat faces and real
    creases of a polyhedron) is left out, so a cube gives an empty list. The tensor of each,
    against that of ``refine_smooth(hull)``, measures how much the reconstruction's error can
    move it (:func:`bem.convergence.reconstruction_error`).
    """
    if not isinstance(hull, Hull):
        raise MeshError(f"reconstruction_perturbations expects a hulls.Hull, got {type(hull).__name__}.")
    angle = _check_crease_angle(crease_angle_deg)
    vertices = np.array(hull.vertices, dtype=np.float64)
    faces = np.array(hull.faces, dtype=np.int64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoarseMeshWarning)  # refine_smooth has said it already
        refined, new_faces, _, uncertainty, direction = _split_smooth(vertices, faces, angle, uncertainty=True)
    centred = vertices - vertices.mean(axis=0)
    _, axes = np.linalg.eigh(centred.T @ centred)
    group = np.argmax(np.abs(direction @ axes), axis=1)
    scale = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    out = []
    for g in range(3):
        moved = (group == g) & (uncertainty > 1e-12 * scale)
        if not np.any(moved):
            continue
        perturbed = refined.copy()
        perturbed[len(vertices):][moved] += uncertainty[moved, None] * direction[moved]
        out.append(_validate_derived(perturbed, new_faces, f"{hull.name}_smooth1_perturbed{g}"))
    return out
