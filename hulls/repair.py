"""The defects of a triangle mesh, found all at once, and the repairs that are safe.

Depends on: numpy, scipy.

Each step of `hulls.mesh.validate_hull` that can find a defect lives here. A
step takes the current ``(vertices, faces, labels)`` (labels: one integer per
face, the file piece it came from), records what it found as `MeshProblem`
entries in a `MeshReport`, and returns the arrays as they would be after the
safe repair. Validation therefore sees every defect in one pass, each on the
mesh as it would be once the earlier ones are fixed, and `validate_hull`
refuses with the whole list unless ``repair=True`` (kbem ``--repair``).

Safe repairs (made only with ``repair=True``): an open seam welded (two sides a
gap of at most ``SEAM_WELD_TOLERANCE`` of the size apart), degenerate faces removed,
duplicated faces reduced to one, winding made consistent across every edge,
an open sliver left by a collinear (zero-area) face closed by splitting the
face across it, small planar holes capped (the area added is reported).
Never repaired: non-manifold edges, holes that are large or not planar,
non-orientable surfaces, self-intersections, parts that enclose no volume.
Not a repair but a reading of the file: closed solids that share edges (blocks
stacked face to face) are separated there (`split_touching_solids`), each face
kept with its own solid, and joined by the union of `hulls.assembly`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from .errors import MeshError
from .preflight import ear_clip

__all__ = ["MeshProblem", "MeshReport", "HOLE_MAX_AREA_FRACTION", "HOLE_PLANARITY"]

#: A hole is capped only if its cap is at most this fraction of the area of the surface around it.
HOLE_MAX_AREA_FRACTION = 0.05
#: ... and if its boundary lies within this fraction of its diameter of one plane.
HOLE_PLANARITY = 1e-3
#: A boundary loop whose vertices lie within this fraction of its length of one line is a sliver.
SLIVER_TOLERANCE = 1e-6

#: An open seam (boundary vertices in pairs a small gap apart, nothing between them) is welded by the
#: repair if its widest gap is at most this fraction of the bounding-box diagonal ...
SEAM_WELD_TOLERANCE = 1e-4
#: ... and every gap is at most this fraction of the shortest boundary edge at its vertices (a gap, not a
#: hole between vertices one panel apart).
SEAM_GAP_FRACTION = 0.1

#: What to use when kbem cannot repair a surface itself.
REMESH_TOOLS = ("MeshLab (Filters > Cleaning and Repairing), Blender's 3D-Print Toolbox, or PyMeshFix")


@dataclass(frozen=True)
class MeshProblem:
    """One defect of a mesh: what, how many, where, and the fix.

    Attributes:
        what: the defect with its count and location (lengths in m).
        fix: what ``repair=True`` does about it, or what the user must do.
        repairable: True if ``repair=True`` (kbem ``--repair``) fixes it safely.
    """

    what: str
    fix: str
    repairable: bool


@dataclass
class MeshReport:
    """The defects found and the changes made while validating one mesh (see `MeshProblem`)."""

    label: str
    problems: list[MeshProblem] = field(default_factory=list)
    changes: list[str] = field(default_factory=list)
    #: set when a defect makes the later checks meaningless (e.g. non-manifold edges)
    blocked: bool = False
    #: the widest gap (m) of an open seam found but not welded (too wide, or its sides do not pair up), which
    #: the message about the holes then names; None if there is none
    seam_gap: float | None = None

    def problem(self, what: str, fix: str, repairable: bool, change: str | None = None) -> None:
        """Record a defect; ``change`` is the sentence that says what the repair changed."""
        self.problems.append(MeshProblem(what, fix, repairable))
        if repairable and change is not None:
            self.changes.append(change)

    def message(self, repair: bool) -> str:
        """The whole report as one error message (every problem, numbered, with its fix)."""
        lines = [f"{self.label} cannot be used as it is: {len(self.problems)} problem"
                 f"{'s' if len(self.problems) != 1 else ''} found"]
        for k, p in enumerate(self.problems, 1):
            tag = (" [repaired]" if repair else " [--repair fixes this]") if p.repairable else ""
            lines.append(f"  {k}. {p.what}{tag}: {p.fix}")
        fixable = [p for p in self.problems if p.repairable]
        if not repair and fixable and len(fixable) == len(self.problems):
            lines.append("Run again with --repair (library: repair=True) to apply these fixes; it reports what "
                         "it changed.")
        elif len(fixable) < len(self.problems):
            lines.append(f"{len(self.problems) - len(fixable)} of them cannot be repaired safely by kbem"
                         + ("; --repair (repair=True) would fix the others." if fixable and not repair else "."))
        return "\n".join(lines)


def _where(points: np.ndarray) -> str:
    p = np.asarray(points, dtype=float).reshape(-1, 3)[0]
    return "(" + ", ".join(f"{x:.4g}" for x in p) + ") m"


def _plural(count: int, word: str, plural: str | None = None) -> str:
    return f"{count} {word}" if count == 1 else f"{count} {plural or word + 's'}"


def _components(n: int, a: np.ndarray, b: np.ndarray) -> tuple[int, np.ndarray]:
    graph = scipy.sparse.coo_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    return scipy.sparse.csgraph.connected_components(graph, directed=False)


def edge_table(faces: np.ndarray):
    """Directed edges ``(3m, 2)`` of all faces (edge e of face f at row e*m + f), their undirected
    key index ``(3m,)`` into the unique sorted pairs ``keys (E, 2)``, and the use count ``(E,)`` of each."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    lo, hi = directed.min(axis=1), directed.max(axis=1)
    n = int(faces.max()) + 1 if len(faces) else 1
    codes, inverse, counts = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
    keys = np.stack([codes // n, codes % n], axis=1)
    return directed, keys, inverse.ravel(), counts


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


# ----------------------------------------------------------------------------- steps
def remove_degenerate_faces(vertices, faces, labels, area_tol: float, report: MeshReport):
    """Faces with a repeated vertex or zero area (below ``area_tol`` m^2): removed by the repair."""
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])
    tiny = face_areas(vertices, faces) <= area_tol
    bad = repeated | tiny
    if not bad.any():
        return faces, labels
    rows = np.flatnonzero(bad)
    report.problem(
        f"{_plural(rows.size, 'degenerate face')} ({int(repeated.sum())} with a repeated vertex, "
        f"{int((tiny & ~repeated).sum())} of zero area, below {area_tol:.3g} m^2; first: face {rows[0]} at "
        f"{_where(vertices[faces[rows[0]]].mean(axis=0))})",
        "removed; a sliver this leaves open is closed by splitting the face across it", True,
        change=f"removed {_plural(rows.size, 'degenerate face')} (repeated vertex or zero area)")
    return faces[~bad], labels[~bad]


def remove_duplicate_faces(vertices, faces, labels, report: MeshReport):
    """Faces on the same three vertices as another face.

    Copies wound the same way are an exporter's duplicate: one is kept. A pair wound
    oppositely is either a two-sided sheet (keep one) or the internal wall between two
    solids that share a face (remove both: the wall is inside the vehicle). It is a wall
    when removing both copies of every such pair leaves their edges used exactly twice.
    """
    key = np.sort(faces, axis=1)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    if len(first) == len(faces):
        return faces, labels
    # winding of each face relative to the first face of its set: even permutation = same
    ref = faces[first[inverse]]
    same = np.all(np.roll(faces, 1, axis=1) == ref, axis=1) | np.all(np.roll(faces, 2, axis=1) == ref, axis=1) \
        | np.all(faces == ref, axis=1)
    # one face per (set, winding)
    tag = inverse * 2 + (~same)
    _, keep_idx = np.unique(tag, return_index=True)
    keep = np.zeros(len(faces), dtype=bool)
    keep[keep_idx] = True
    n_same = int(len(faces) - keep.sum())
    both = np.bincount(inverse[keep], minlength=len(first)) == 2  # sets with both windings
    n_walls = 0
    if both.any():
        wall = keep & both[inverse] & same  # one copy of each oppositely wound pair
        rest = faces[keep & ~both[inverse]]
        n = int(faces.max()) + 1
        _, wall_keys, _, wall_counts = edge_table(faces[wall])
        rest_count = {}
        if len(rest):
            _, rest_keys, _, rest_counts = edge_table(rest)
            rest_count = dict(zip((rest_keys[:, 0] * n + rest_keys[:, 1]).tolist(), rest_counts.tolist()))
        codes = (wall_keys[:, 0] * n + wall_keys[:, 1]).tolist()
        rim = [rest_count.get(c, 0) for c, k in zip(codes, wall_counts) if k == 1]
        inner = [rest_count.get(c, 0) for c, k in zip(codes, wall_counts) if k != 1]
        if rim and all(r == 2 for r in rim) and all(r == 0 for r in inner):
            # removing both copies closes the rest exactly along the wall's rim: an internal wall
            keep &= ~both[inverse]
            n_walls = int(wall.sum())
        else:
            # a two-sided sheet: keep the first winding only
            keep &= ~(both[inverse] & ~same)
            n_same += int(both.sum())
    if n_same:
        extra = np.flatnonzero(~keep & ~np.isin(inverse, np.flatnonzero(both)) if n_walls else ~keep)
        where = vertices[faces[extra[0] if extra.size else 0]].mean(axis=0)
        report.problem(
            f"{_plural(n_same, 'duplicated face')} (the same triangle stored more than once, e.g. a two-sided "
            f"export; first at {_where(where)})",
            "one copy of each kept", True, change=f"removed {_plural(n_same, 'duplicated face')}")
    if n_walls:
        report.problem(
            f"{_plural(n_walls, 'internal wall face')} (a face stored with both windings between two solids that "
            "share it: it lies inside the vehicle)",
            "both copies removed, which joins the two solids", True,
            change=f"removed {_plural(n_walls, 'internal wall face')} (both copies) between solids sharing a face")
    order = np.sort(np.flatnonzero(keep))
    return faces[order], labels[order]


def check_manifold(vertices, faces, report: MeshReport) -> bool:
    """Edges shared by more than two faces: not repairable. Returns True if the mesh is edge-manifold."""
    _, keys, _, counts = edge_table(faces)
    bad = counts > 2
    if not bad.any():
        return True
    first = keys[np.flatnonzero(bad)[0]]
    report.problem(
        f"not manifold: {_plural(int(bad.sum()), 'edge')} shared by more than 2 faces (up to {int(counts.max())}; "
        f"first at {_where(vertices[first].mean(axis=0))}): internal faces, or bodies that share an edge",
        f"cannot be repaired safely (which faces belong to the hull is ambiguous): remove the internal faces "
        f"or remesh the surface, e.g. with {REMESH_TOOLS}", False)
    report.blocked = True
    return False


def split_touching_solids(vertices, faces):
    """Separate closed solids that share edges (two blocks stacked face to face, or touching along an edge).

    Where solids touch, the welded surface has edges used by 4, 6, ... faces. Around such an edge
    the faces, sorted by their angle about it, bound solid and fluid sectors in turn; a face whose
    winding runs against the edge's direction (v -> u for the edge u -> v, normals out) has its solid
    on the side of increasing angle, so it is paired with the next face, which must run u -> v (faces
    at the same angle, two touching walls, take the u -> v one first: the zero-width gap between them
    is fluid). The faces joined through ordinary edges and these pairs form the solids, and every
    solid gets its own copies of the vertices it shares with another. An inside-out surface is tried
    with the opposite rule.

    Returns ``(vertices, faces, n_edges)`` with every edge then used by exactly two faces of one
    solid (``faces`` keep their order and winding; ``n_edges`` the edges split), or None when the
    mesh has no such edge or they cannot be paired this way (an odd count: a sheet or an internal
    wall on the edge, or windings that do not alternate).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    directed, keys, inverse, counts = edge_table(faces)
    bad = np.flatnonzero(counts > 2)
    if bad.size == 0 or np.any(counts[bad] % 2):
        return None
    m = len(faces)
    face_of = np.tile(np.arange(m), 3)
    third = np.concatenate([faces[:, 2], faces[:, 0], faces[:, 1]])  # the vertex off each directed edge
    order = np.argsort(inverse, kind="stable")
    starts = np.concatenate([[0], np.cumsum(np.bincount(inverse, minlength=len(keys)))])
    for sense in (1, -1):  # outward normals, then an inside-out surface
        pairs = []
        for k in bad:
            uses = order[starts[k]:starts[k + 1]]
            u, v = keys[k]
            e = vertices[v] - vertices[u]
            e /= np.linalg.norm(e)
            a1 = np.cross(e, [1.0, 0.0, 0.0] if abs(e[0]) < 0.9 else [0.0, 1.0, 0.0])
            a1 /= np.linalg.norm(a1)
            a2 = np.cross(e, a1)  # (a1, a2, e) right-handed
            d = vertices[third[uses]] - vertices[u]
            theta = np.arctan2(d @ a2, d @ a1)
            forward = (directed[uses, 0] == u) == (sense == 1)  # runs u -> v (for this rule)
            theta = np.round(theta, 9)  # faces in one plane share an angle up to round-off
            around = np.lexsort((~forward, theta))  # by angle; at one angle the forward face first
            ring, fwd = uses[around], forward[around]
            if fwd.all() or (~fwd).all():
                break
            # pair every backward face with the next one around the edge, which must be forward
            start = int(np.flatnonzero(~fwd)[0])
            ring, fwd = np.roll(ring, -start), np.roll(fwd, -start)
            if np.any(fwd[0::2]) or not np.all(fwd[1::2]):
                break
            pairs.append(np.stack([face_of[ring[0::2]], face_of[ring[1::2]]], axis=1))
        else:
            pairs = np.concatenate(pairs)
            ok = counts[inverse] == 2
            pos = order[ok[order]]
            a = np.concatenate([face_of[pos[0::2]], pairs[:, 0]])
            b = np.concatenate([face_of[pos[1::2]], pairs[:, 1]])
            n_solids, solid = _components(m, a, b)
            # one copy of each vertex per solid that uses it
            codes, new_index = np.unique(solid[:, None] * len(vertices) + faces, return_inverse=True)
            new_faces = new_index.reshape(faces.shape)
            new_vertices = vertices[codes % len(vertices)]
            if np.all(edge_table(new_faces)[3] == 2):
                return new_vertices, new_faces, int(bad.size)
    return None


def make_winding_consistent(faces, labels, report: MeshReport, *, quiet: bool = False):
    """Flip faces so that every interior edge is traversed once in each direction.

    Works on open surfaces too (the boundary edges impose nothing). Within each connected
    piece the first face keeps its winding; the outward orientation of a closed part is
    decided later by the sign of its volume. A non-orientable piece (a Moebius-like strip)
    cannot be made consistent: it is reported, not repaired. Returns (faces, n_flipped).
    """
    directed, _, inverse, counts = edge_table(faces)
    m = len(faces)
    face_of = np.tile(np.arange(m), 3)
    order = np.argsort(inverse, kind="stable")
    shared = counts[inverse[order]] == 2
    pos = order[shared]
    first, second = pos[0::2], pos[1::2]
    fa, fb = face_of[first], face_of[second]
    same = np.all(directed[first] == directed[second], axis=1)
    if not same.any():
        return faces, 0
    # parity graph: an edge between two faces costs 1 if they are wound the same way along it
    graph = scipy.sparse.coo_matrix((np.where(same, 2.0, 1.0), (fa, fb)), shape=(m, m)).tocsr()
    graph = graph + graph.T
    n_comp, comp = scipy.sparse.csgraph.connected_components(graph, directed=False)
    flip = np.zeros(m, dtype=bool)
    seen = np.zeros(m, dtype=bool)
    for c in range(n_comp):
        root = int(np.flatnonzero(comp == c)[0])
        nodes, pred = scipy.sparse.csgraph.breadth_first_order(graph, root, directed=False)
        seen[nodes] = True
        child = nodes[1:]
        parity = (np.asarray(graph[pred[child], child]).ravel() == 2.0).tolist()
        # a parent precedes its children in breadth-first order: one pass sets every face
        for node, parent, odd in zip(child.tolist(), pred[child].tolist(), parity):
            flip[node] = flip[parent] ^ odd
    bad = same == (flip[fa] == flip[fb])
    if bad.any():
        report.problem(
            f"non-orientable surface: {_plural(int(bad.sum()), 'edge')} whose faces cannot be wound consistently "
            "(a Moebius-like fold)",
            f"cannot be repaired: remesh the surface, e.g. with {REMESH_TOOLS}", False)
        report.blocked = True
        return faces, 0
    n_flip = int(flip.sum())
    out = faces.copy()
    out[flip] = out[flip][:, ::-1]
    if not quiet:
        n_edges = int(same.sum())
        report.problem(
            f"inconsistent winding: {_plural(n_edges, 'edge')} traversed twice in the same direction "
            "(neighbouring faces wound oppositely)",
            "faces re-wound to agree with their neighbours", True,
            change=f"re-wound {_plural(n_flip, 'face')} so that neighbouring faces agree")
    return out, n_flip


def _boundary_loops(faces):
    """Closed loops of boundary edges, each a vertex list in the direction the faces traverse them,
    with the face and position of each loop edge; None when a vertex is on several loops (pinched)."""
    directed, _, inverse, counts = edge_table(faces)
    boundary = np.flatnonzero(counts[inverse] == 1)
    if boundary.size == 0:
        return [], True
    starts = directed[boundary, 0]
    if np.unique(starts).size != starts.size:
        return None, False
    nxt = {int(u): (int(v), int(e)) for (u, v), e in zip(directed[boundary], boundary)}
    loops, done = [], set()
    m = len(faces)
    for u0 in nxt:
        if u0 in done:
            continue
        loop, edges, u = [], [], u0
        while u not in done:
            done.add(u)
            loop.append(u)
            v, e = nxt.get(u, (None, None))
            if v is None:
                return None, False
            edges.append((e % m, e // m))  # (face, edge slot)
            u = v
        if u != u0:
            return None, False
        loops.append((np.array(loop), edges))
    return loops, True


def weld_open_seams(vertices, faces, length_scale: float, report: MeshReport):
    """Open seams: the two sides of a seam stored as separate boundaries a small gap apart (an exporter that
    did not weld the patches of a surface, float32 rounding of coordinates computed twice).

    A boundary vertex is on a seam if its nearest other boundary vertex (not joined to it by an edge) has it
    as its own nearest too, and their gap is at most ``SEAM_GAP_FRACTION`` of the shortest boundary edge at
    either. When every boundary vertex pairs up so, and the pairs map every boundary edge onto one running
    the other way (the welded seam is closed), and the widest gap is at most ``SEAM_WELD_TOLERANCE`` of
    ``length_scale`` (m), the repair welds each pair at its midpoint. Returns ``(vertices, faces)`` as after
    that repair (unchanged when there is nothing to weld). A seam found but not weldable is recorded as
    ``report.seam_gap`` for the message about the holes.
    """
    from scipy.spatial import cKDTree

    directed, keys, _, counts = edge_table(faces)
    open_edges = keys[counts == 1]
    if len(open_edges) == 0:
        return vertices, faces
    rim = np.unique(open_edges)
    where = np.full(len(vertices), -1, dtype=np.int64)
    where[rim] = np.arange(rim.size)
    a, b = where[open_edges[:, 0]], where[open_edges[:, 1]]
    edge_len = np.linalg.norm(vertices[open_edges[:, 0]] - vertices[open_edges[:, 1]], axis=1)
    shortest = np.full(rim.size, np.inf)
    np.minimum.at(shortest, a, edge_len)
    np.minimum.at(shortest, b, edge_len)
    # every edge of the mesh (not only the open ones) joins a vertex to a neighbour that is not its partner
    all_keys = keys[(where[keys[:, 0]] >= 0) & (where[keys[:, 1]] >= 0)]
    joined = set(zip(where[all_keys[:, 0]].tolist(), where[all_keys[:, 1]].tolist()))
    k = min(rim.size, 8)
    if k < 2:
        return vertices, faces
    dist, idx = cKDTree(vertices[rim]).query(vertices[rim], k=k)
    partner = np.full(rim.size, -1, dtype=np.int64)
    gap = np.full(rim.size, np.inf)
    for i in range(rim.size):
        for d, j in zip(dist[i, 1:], idx[i, 1:]):
            if j >= rim.size:
                break
            if (i, j) not in joined and (j, i) not in joined:
                partner[i], gap[i] = j, d
                break
    ok = partner >= 0
    mutual = ok & (partner[np.where(ok, partner, 0)] == np.arange(rim.size))
    narrow = mutual & (gap <= SEAM_GAP_FRACTION * np.minimum(shortest, shortest[np.where(ok, partner, 0)]))
    if not narrow.any():
        return vertices, faces
    widest = float(gap[narrow].max())
    rep = np.where(narrow, np.minimum(np.arange(rim.size), partner), np.arange(rim.size))
    ea, eb = rep[a], rep[b]
    # the open edges as directed in their faces, mapped through the weld
    directed_open = directed[np.isin(_edge_code(directed, len(vertices)), _edge_code(open_edges, len(vertices)))]
    da, db = rep[where[directed_open[:, 0]]], rep[where[directed_open[:, 1]]]
    forward = set(zip(da.tolist(), db.tolist()))
    closes = (narrow.all() and all((v, u) in forward for u, v in forward) and len(forward) == len(directed_open)
              and not np.any(ea == eb))
    if not closes or widest > SEAM_WELD_TOLERANCE * length_scale:
        report.seam_gap = widest
        return vertices, faces
    pairs = int(narrow.sum() // 2)
    report.problem(
        f"not watertight: an open seam ({_plural(len(open_edges), 'boundary edge')} whose two sides lie at most "
        f"{widest:.3g} m apart, {widest / length_scale:.2g} of the mesh's size, never welded; at "
        f"{_where(vertices[rim[np.argmax(np.where(narrow, gap, -1.0))]])})",
        f"its {_plural(pairs, 'vertex pair')} welded at their midpoints", True,
        change=f"welded an open seam: {_plural(pairs, 'vertex pair')} at most {widest:.3g} m apart joined at "
               "their midpoints")
    target = rim[rep]
    moved = vertices.copy()
    moved[target[narrow]] = 0.5 * (vertices[rim[narrow]] + vertices[rim[partner[narrow]]])
    index = np.arange(len(vertices))
    index[rim] = target
    faces = index[faces]
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return moved[used], remap[faces]


def _edge_code(edges: np.ndarray, n: int) -> np.ndarray:
    """One integer per undirected edge (its sorted ends)."""
    return edges.min(axis=1) * n + edges.max(axis=1)


def close_open_edges(vertices, faces, labels, report: MeshReport, repair_allowed: bool = True):
    """Boundary loops: slivers closed by splitting the face across them, small planar holes capped.

    A sliver is a loop whose vertices lie on one line (left by a collinear face or a
    T-junction): the face owning the loop's long edge is split at the loop's other
    vertices. A hole is capped by ear clipping if its boundary is planar (within
    ``HOLE_PLANARITY`` of its diameter) and its cap is at most ``HOLE_MAX_AREA_FRACTION``
    of the area of the surface around it. Anything else is reported as not repairable.
    """
    loops, ok = _boundary_loops(faces)
    if not ok:
        _, _, _, counts = edge_table(faces)
        n_open = int((counts == 1).sum())
        report.problem(
            f"not watertight: {_plural(n_open, 'open edge')} whose boundary loops touch each other "
            "(pinched at a vertex) or run against the winding",
            f"cannot be capped unambiguously: close the holes in your CAD tool or with {REMESH_TOOLS}", False)
        report.blocked = True
        return faces, labels
    if not loops:
        return faces, labels
    areas = face_areas(vertices, faces)
    directed, _, inverse, counts = edge_table(faces)
    m = len(faces)
    n_comp, comp = _components(m, *_adjacent_faces(faces, directed, inverse, counts))
    comp_area = np.bincount(comp, weights=areas, minlength=n_comp)
    new_faces, new_labels, remove = [], [], set()
    slivers, holes, bad_holes = 0, [], []
    for loop, edges in loops:
        pts = vertices[loop]
        # sliver: all on the line through the two farthest points
        span = pts.max(axis=0) - pts.min(axis=0)
        ax = int(np.argmax(span))
        ia, ib = int(np.argmin(pts[:, ax])), int(np.argmax(pts[:, ax]))
        d = pts[ib] - pts[ia]
        length = float(np.linalg.norm(d))
        off = np.linalg.norm(np.cross(pts - pts[ia], d / max(length, 1e-300)), axis=1)
        if length > 0 and off.max() <= SLIVER_TOLERANCE * length:
            # the long edge is the loop edge from ia to ib or ib to ia, directly
            k = len(loop)
            long_edge = [j for j in range(k) if {j, (j + 1) % k} == {ia, ib}]
            if len(long_edge) == 1 and k >= 3:
                j = long_edge[0]
                face, slot = edges[j]
                f = faces[face]
                a, b = f[slot], f[(slot + 1) % 3]
                apex = f[(slot + 2) % 3]
                inner = [int(v) for v in loop if v not in (a, b)]
                t = (vertices[inner] - vertices[a]) @ (vertices[b] - vertices[a])
                chain = [a] + [inner[i] for i in np.argsort(t)] + [b]
                for p, q in zip(chain[:-1], chain[1:]):
                    new_faces.append((p, q, apex))
                    new_labels.append(labels[face])
                remove.add(face)
                slivers += 1
                continue
        # planar hole
        centre = pts.mean(axis=0)
        newell = np.cross(pts - centre, np.roll(pts, -1, axis=0) - centre).sum(axis=0) * 0.5
        cap_area = float(np.linalg.norm(newell))
        diameter = float(np.linalg.norm(span))
        if cap_area <= 0:
            bad_holes.append(("degenerate", diameter, pts[0]))
            continue
        normal = newell / cap_area
        planar = float(np.abs((pts - centre) @ normal).max()) <= HOLE_PLANARITY * diameter
        around = comp_area[comp[edges[0][0]]]
        if not planar or cap_area > HOLE_MAX_AREA_FRACTION * around:
            why = "not planar" if not planar else f"{100 * cap_area / around:.2g} % of the surface around it"
            bad_holes.append((why, diameter, pts[0]))
            continue
        rev = loop[::-1]  # the cap traverses the loop backwards, so its normals point out like the rest
        try:
            tris = ear_clip(vertices[rev])
        except MeshError:
            bad_holes.append(("not a simple polygon", diameter, pts[0]))
            continue
        for i0, i1, i2 in tris:
            new_faces.append((int(rev[i0]), int(rev[i1]), int(rev[i2])))
            new_labels.append(labels[edges[0][0]])
        holes.append((cap_area, len(loop)))
    if slivers:
        report.problem(
            f"{_plural(slivers, 'open sliver')} (a zero-area gap along a line: a collinear face or a T-junction)",
            "closed by splitting the face across each", True,
            change=f"closed {_plural(slivers, 'open sliver')} by splitting the face across it")
    if holes:
        added = sum(a for a, _ in holes)
        report.problem(
            f"not watertight: {_plural(len(holes), 'small planar hole')} ({', '.join(str(n) for _, n in holes[:6])}"
            f"{', ...' if len(holes) > 6 else ''} edges)",
            f"capped by flat triangles (area added {added:.4g} m^2)", True,
            change=f"capped {_plural(len(holes), 'small planar hole')}: {sum(n for _, n in holes) - 2 * len(holes)} "
                   f"triangles, area added {added:.4g} m^2")
    if bad_holes:
        n_edges = sum(1 for _ in bad_holes)
        why, diameter, where = max(bad_holes, key=lambda h: h[1])
        seam = "" if report.seam_gap is None else (
            f"; their edges include an open seam, two sides a gap of up to {report.seam_gap:.3g} m apart that were "
            "never welded: weld the vertices closer than about twice that (MeshLab: Filters > Cleaning and "
            "Repairing > Merge Close Vertices; Blender: Merge by Distance), or re-export with the surfaces joined")
        report.problem(
            f"not watertight: {_plural(n_edges, 'hole')} that cannot be capped safely (largest {diameter:.4g} m "
            f"across, {why}, at {_where(where)}){seam}",
            f"close them in your CAD tool (export the closed solid, e.g. the collision mesh) or with {REMESH_TOOLS}; "
            "a zero-thickness sheet (a fin or plate meshed as one surface) is solved by kbem added-mass --thin-sheet",
            False)
        report.blocked = True
    if not (slivers or holes):
        return faces, labels
    keep = np.ones(m, dtype=bool)
    keep[list(remove)] = False
    faces = np.concatenate([faces[keep], np.array(new_faces, dtype=np.int64).reshape(-1, 3)])
    labels = np.concatenate([labels[keep], np.array(new_labels, dtype=np.int64)])
    return faces, labels


def _adjacent_faces(faces, directed, inverse, counts):
    """Pairs of faces that share an edge (edges used exactly twice)."""
    m = len(faces)
    face_of = np.tile(np.arange(m), 3)
    order = np.argsort(inverse, kind="stable")
    pos = order[counts[inverse[order]] == 2]
    return face_of[pos[0::2]], face_of[pos[1::2]]


def face_components(faces) -> tuple[int, np.ndarray]:
    """Connected pieces of a surface (faces joined through shared edges): (count, piece of each face)."""
    _, _, inverse, _ = edge_table(faces)
    order = np.argsort(inverse, kind="stable")
    face_of = np.tile(np.arange(len(faces)), 3)
    # join every pair of consecutive uses of the same edge (works for non-manifold edges too)
    same = inverse[order[1:]] == inverse[order[:-1]]
    return _components(len(faces), face_of[order[:-1]][same], face_of[order[1:]][same])
