"""Several closed parts as one rigid vehicle: orientation, containment and boolean union.

Depends on: numpy, manifold3d (boolean union), hulls.intersections.

A vehicle made of several closed parts that move together (an ROV frame of
plates and floats, a glider with wings) is one body for the flow: the integral
equation holds on the union of the surfaces the fluid touches. Every part is
oriented outward on its own (`hulls.mesh.validate_hull` flips an inside-out part).
`join_parts` then makes the union a set of disjoint closed surfaces:

- parts whose surfaces cross or touch are replaced by their boolean union,
  computed by manifold3d in double precision (``Mesh64``, not trimesh's float32
  wrapper), with the volumes before and after reported;
- a part wholly inside another never meets the fluid and is dropped (reported
  with its volume);
- separate parts are kept as they are, each with its own face range.

For separate closed surfaces the double-layer row sums still equal the exterior
solid angle (a panel sees zero solid angle from every other closed part), so the
BEM of `bem.solver` solves the union as one system unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hulls.intersections import winding_numbers

__all__ = ["JoinedParts", "join_parts", "volume_of", "SIMPLIFY_TOLERANCE"]

#: The union surface is simplified by edge collapses that move it by at most this fraction of the mesh size.
SIMPLIFY_TOLERANCE = 1e-7


def volume_of(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed enclosed volume, m^3 (divergence theorem over tetrahedra from the bounding-box centre)."""
    c = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    tri = vertices[faces] - c
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


@dataclass(frozen=True)
class JoinedParts:
    """Disjoint closed parts: faces of part k are ``faces[offsets[k]:offsets[k + 1]]``."""

    vertices: np.ndarray
    faces: np.ndarray
    offsets: np.ndarray
    names: tuple[str, ...]
    changes: tuple[str, ...]


class _UnionFind:
    def __init__(self, n: int):
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def join(self, i: int, j: int) -> None:
        self.parent[self.find(i)] = self.find(j)


def _manifold(vertices: np.ndarray, faces: np.ndarray, name: str):
    """The part as a manifold3d solid; a part manifold3d refuses is a `MeshError` naming it."""
    import manifold3d

    from hulls.errors import MeshError

    try:
        solid = manifold3d.Manifold(manifold3d.Mesh64(
            vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
            tri_verts=np.ascontiguousarray(faces, dtype=np.uint64)))
    except Exception as exc:  # manifold3d raises its own ManifoldError
        raise MeshError(f"part '{name}' touches or crosses another part, but manifold3d cannot build a solid "
                        f"of it for the union ({type(exc).__name__}: {exc}): it is not a clean closed "
                        "2-manifold (e.g. two shells sharing a vertex). Remesh it, e.g. with MeshLab "
                        "(Filters > Cleaning and Repairing).") from exc
    if solid.status() != manifold3d.Error.NoError:
        raise MeshError(f"part '{name}' cannot be joined to the parts it touches: manifold3d reports "
                        f"{solid.status()}. Remesh it, e.g. with MeshLab (Filters > Cleaning and Repairing).")
    return solid


def _refuse_pinch(vertices: np.ndarray, faces: np.ndarray, names: list[str], tol: float) -> None:
    """A `MeshError` if the union of the parts ``names`` pinches: solids that touch only along an edge or
    at a point, which manifold3d keeps apart by two coincident copies of the vertices there.

    Such a union is no closed surface once its vertices are welded (edges of 4 faces), and every level
    a ladder refines from it would be joined and simplified again, back to the input's panels.
    """
    from scipy.spatial import cKDTree

    from hulls.errors import MeshError

    pairs = cKDTree(vertices).query_pairs(tol, output_type="ndarray")
    if pairs.size == 0:
        return
    where = vertices[pairs[0, 0]]
    raise MeshError(
        f"parts {', '.join(repr(n) for n in names)} touch only along an edge or at a point (near "
        f"({', '.join(f'{x:.4g}' for x in where)}) m, {len(pairs)} coincident vertices of their union): the "
        "surface pinches there and bounds no single solid. Move the parts so that they overlap (e.g. sink a fin "
        "a little into the hull) or so that they are apart, or join them in your CAD tool.")


def join_parts(vertices, faces, part, names, crossing_pairs, length_scale: float) -> JoinedParts:
    """Make closed, outward parts disjoint (see the module docstring).

    Args:
        vertices: ``(n, 3)`` m. faces: ``(m, 3)`` outward triangles.
        part: ``(m,)`` part index of each face (0..k-1), each part closed and outward.
        names: the k part names.
        crossing_pairs: ``(p, 2)`` face pairs whose triangles cross (hulls.intersections),
            only between different parts.
        length_scale: bounding-box diagonal of the whole mesh, m (sets the contact tolerance).
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    k = len(names)
    members = [np.flatnonzero(part == i) for i in range(k)]
    lo = np.array([V[F[f]].reshape(-1, 3).min(axis=0) for f in members])
    hi = np.array([V[F[f]].reshape(-1, 3).max(axis=0) for f in members])
    volumes = np.array([volume_of(V, F[f]) for f in members])
    tol = 1e-9 * length_scale
    crossing = {}
    for a, b in np.sort(part[np.asarray(crossing_pairs, dtype=np.int64).reshape(-1, 2)], axis=1):
        crossing[(int(a), int(b))] = crossing.get((int(a), int(b)), 0) + 1
    uf = _UnionFind(k)
    solids: dict[int, object] = {}

    def solid(i: int):
        if i not in solids:
            solids[i] = _manifold(V, F[members[i]], names[i])
        return solids[i]

    inside: dict[int, int] = {}
    touching = set()
    for i in range(k):
        for j in range(i + 1, k):
            if np.any(lo[i] > hi[j] + tol) or np.any(lo[j] > hi[i] + tol):
                continue
            if (i, j) in crossing:
                uf.join(i, j)
                continue
            # no crossing: one inside the other, touching, or apart
            for small, big in ((i, j), (j, i)):
                if np.all(lo[small] >= lo[big] - tol) and np.all(hi[small] <= hi[big] + tol):
                    probe = V[F[members[small][0]]].mean(axis=0)
                    if winding_numbers(probe, V, F[members[big]])[0] > 0.5:
                        inside[small] = big
                        break
            if i in inside or j in inside:
                continue
            gap = solid(i).min_gap(solid(j), 10 * tol)
            if gap <= tol:
                touching.add((i, j))
                uf.join(i, j)
    changes = []
    for small, big in sorted(inside.items()):
        changes.append(f"dropped part '{names[small]}' (volume {volumes[small]:.6g} m^3): it lies wholly inside "
                       f"part '{names[big]}' and never meets the fluid")
    groups: dict[int, list[int]] = {}
    for i in range(k):
        if i not in inside:
            groups.setdefault(uf.find(i), []).append(i)
    out_v, out_f, offsets, out_names = [], [], [0], []
    n_v = 0
    import manifold3d

    for group in groups.values():
        if len(group) == 1:
            i = group[0]
            used, local = np.unique(F[members[i]], return_inverse=True)
            out_v.append(V[used])
            out_f.append(local.reshape(-1, 3) + n_v)
            n_v += len(used)
            out_names.append(names[i])
        else:
            union = manifold3d.Manifold.batch_boolean([solid(i) for i in group], manifold3d.OpType.Add)
            # the union's new edges can leave needle triangles of almost zero area (a crossing close to
            # a vertex); collapsing edges that move the surface by under SIMPLIFY_TOLERANCE removes them
            mesh = union.simplify(SIMPLIFY_TOLERANCE * length_scale).to_mesh64()
            uv = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
            uf_faces = np.asarray(mesh.tri_verts, dtype=np.int64)
            _refuse_pinch(uv, uf_faces, [names[i] for i in group], tol)
            out_v.append(uv)
            out_f.append(uf_faces + n_v)
            n_v += len(uv)
            name = "+".join(names[i] for i in group)
            out_names.append(name)
            pairs = [(a, b) for a in group for b in group if a < b and ((a, b) in crossing or (a, b) in touching)]
            how = ", ".join(f"'{names[a]}' and '{names[b]}' " + (f"cross ({crossing[(a, b)]} face pairs cross "
                                                                   "or touch)" if (a, b) in crossing else "touch")
                            for a, b in pairs)
            before = " + ".join(f"{volumes[i]:.6g}" for i in group)
            changes.append(f"joined parts {how} by a boolean union (manifold3d) into one part '{name}': volume "
                           f"{before} = {volumes[group].sum():.6g} m^3 before, {volume_of(uv, uf_faces):.6g} m^3 after")
        offsets.append(offsets[-1] + len(out_f[-1]))
    return JoinedParts(
        vertices=np.concatenate(out_v), faces=np.concatenate(out_f), offsets=np.array(offsets, dtype=np.int64),
        names=tuple(out_names), changes=tuple(changes))
