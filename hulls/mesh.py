"""Hull meshes: the validated `Hull` type, `validate_hull` and `load_hull`.

Conventions (shared by the whole project):

- ``vertices`` is an ``(n, 3) float64`` array of positions in metres,
- ``faces`` is an ``(m, 3) int64`` array of vertex indices, each triangle
  counter-clockwise seen from the fluid, so that its normal
  ``(v1 - v0) x (v2 - v0)`` points out of the body, into the fluid.

`validate_hull` checks a raw triangle soup in a fixed order and either raises
a `MeshError` that names the problem and the fix, or returns a `Hull`. It only
repairs what is unambiguous (duplicate vertices are merged, unreferenced
vertices dropped, a surface that is consistently wound inwards is flipped) and
records each repair in ``Hull.warnings`` and as a `MeshRepairWarning`.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import logging
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from scipy.spatial import cKDTree

__all__ = [
    "Hull",
    "MeshError",
    "MeshQuality",
    "MeshRepairWarning",
    "load_hull",
    "validate_hull",
    "EXPORT_FORMATS",
]

log = logging.getLogger(__name__)

#: Faces with an area below ``AREA_TOLERANCE * length_scale**2`` are degenerate.
AREA_TOLERANCE = 1e-12
#: Vertices closer than ``MERGE_TOLERANCE * length_scale`` are duplicates.
MERGE_TOLERANCE = 1e-10
#: A closed surface enclosing less than ``VOLUME_TOLERANCE * length_scale**3`` is flat.
VOLUME_TOLERANCE = 1e-10

#: File formats `Hull.export` writes (by file suffix).
EXPORT_FORMATS = ("stl", "obj", "ply", "off", "glb")


class MeshError(KbemError, ValueError):
    """A hull mesh or mesh file that cannot be used; the message says how to fix it."""


class MeshRepairWarning(UserWarning):
    """An unambiguous repair was applied to a mesh while validating it."""


@dataclass(frozen=True)
class MeshQuality:
    """Shape and size uniformity of a triangle mesh (all ratios are dimensionless).

    Attributes:
        edge_ratio: longest / shortest edge of the whole mesh.
        max_aspect_ratio: worst triangle aspect ratio, normalised so that an
            equilateral triangle has 1: ``l_max * (l_0 + l_1 + l_2) / (4 sqrt(3) A)``.
        mean_aspect_ratio: the same, averaged over the faces.
        area_ratio: largest / smallest face area.
    """

    edge_ratio: float
    max_aspect_ratio: float
    mean_aspect_ratio: float
    area_ratio: float


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, copy=True)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False, repr=False)
class Hull:
    """A closed, oriented, watertight triangle mesh of one body.

    Build it with `validate_hull`, `load_hull` or a generator of
    `hulls.generators`; the constructor itself only checks array shapes and
    makes read-only copies, it does not validate the surface.

    Attributes:
        vertices: ``(n, 3) float64`` vertex positions, m (read-only).
        faces: ``(m, 3) int64`` vertex indices, counter-clockwise seen from
            the fluid, normals out of the body (read-only).
        name: a label for tables and files.
        warnings: the repairs applied while validating, one sentence each.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "hull"
    warnings: tuple[str, ...] = field(default=())

    def __post_init__(self):
        vertices = np.asarray(self.vertices, dtype=np.float64)
        faces = np.asarray(self.faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise MeshError(
                f"Hull vertices must have shape (n, 3), got {vertices.shape}. "
                "Pass one row (x, y, z) in m per vertex."
            )
        if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
            raise MeshError(
                f"Hull faces must be an integer array of shape (m, 3), got "
                f"{faces.dtype} {faces.shape}. Pass one row of three vertex indices per triangle."
            )
        object.__setattr__(self, "vertices", _readonly(vertices))
        object.__setattr__(self, "faces", _readonly(faces.astype(np.int64)))
        object.__setattr__(self, "warnings", tuple(str(w) for w in self.warnings))

    def __repr__(self) -> str:
        return (
            f"Hull(name={self.name!r}, n_vertices={self.n_vertices}, n_panels={self.n_panels}, "
            f"length_scale={self.length_scale:.6g} m, repairs={len(self.warnings)})"
        )

    # ------------------------------------------------------------------ geometry
    @property
    def n_panels(self) -> int:
        """Number of triangular panels (faces)."""
        return int(self.faces.shape[0])

    @property
    def n_vertices(self) -> int:
        """Number of vertices."""
        return int(self.vertices.shape[0])

    @cached_property
    def triangles(self) -> np.ndarray:
        """``(m, 3, 3)`` corner positions of every face, m."""
        return _readonly(self.vertices[self.faces])

    @cached_property
    def _cross(self) -> np.ndarray:
        tri = self.triangles
        return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])

    @cached_property
    def areas(self) -> np.ndarray:
        """``(m,)`` face areas, m^2."""
        return _readonly(0.5 * np.linalg.norm(self._cross, axis=1))

    @cached_property
    def normals(self) -> np.ndarray:
        """``(m, 3)`` unit face normals, pointing out of the body into the fluid."""
        return _readonly(self._cross / (2.0 * self.areas[:, None]))

    @cached_property
    def centroids(self) -> np.ndarray:
        """``(m, 3)`` face centroids (mean of the three corners), m."""
        return _readonly(self.triangles.mean(axis=1))

    @cached_property
    def edge_lengths(self) -> np.ndarray:
        """``(m, 3)`` lengths of the edges (v0v1, v1v2, v2v0) of every face, m."""
        tri = self.triangles
        return _readonly(np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2))

    @property
    def area(self) -> float:
        """Total wetted surface area, m^2."""
        return float(self.areas.sum())

    @cached_property
    def _volume_moments(self) -> tuple[float, np.ndarray]:
        # Divergence theorem over tetrahedra (c, v0, v1, v2), with c the
        # bounding-box centre to keep round-off independent of the position.
        c = 0.5 * (self.vertices.min(axis=0) + self.vertices.max(axis=0))
        tri = self.triangles - c
        tet = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        volume = float(tet.sum())
        if volume == 0.0:
            return volume, c
        moment = (tet[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0)
        return volume, c + moment / volume

    @property
    def volume(self) -> float:
        """Enclosed volume, m^3 (positive for a validated, outward hull)."""
        return self._volume_moments[0]

    @property
    def volume_centroid(self) -> np.ndarray:
        """``(3,)`` centroid of the enclosed volume (centre of buoyancy), m."""
        return self._volume_moments[1].copy()

    @property
    def length_scale(self) -> float:
        """Diagonal of the axis-aligned bounding box, m."""
        return float(np.linalg.norm(self.vertices.max(axis=0) - self.vertices.min(axis=0)))

    @property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` bounding box: row 0 the minimum, row 1 the maximum corner, m."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def panel_size(self) -> float:
        """Characteristic panel size ``h = sqrt(mean face area)``, m."""
        return float(np.sqrt(self.areas.mean()))

    def quality(self) -> MeshQuality:
        """Uniformity of the panels (see `MeshQuality`)."""
        lengths = self.edge_lengths
        aspect = lengths.max(axis=1) * lengths.sum(axis=1) / (4.0 * np.sqrt(3.0) * self.areas)
        return MeshQuality(
            edge_ratio=float(lengths.max() / lengths.min()),
            max_aspect_ratio=float(aspect.max()),
            mean_aspect_ratio=float(aspect.mean()),
            area_ratio=float(self.areas.max() / self.areas.min()),
        )

    # ---------------------------------------------------------------- transforms
    def translated(self, offset) -> Hull:
        """A new hull moved by ``offset`` (3,), m."""
        offset = np.asarray(offset, dtype=np.float64)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise MeshError(
                f"translation offset must be 3 finite numbers (m), got {np.asarray(offset).tolist()!r}."
            )
        return Hull(self.vertices + offset, self.faces, self.name, self.warnings)

    def rotated(self, R, about=(0.0, 0.0, 0.0)) -> Hull:
        """A new hull rotated by the proper rotation matrix ``R`` (3, 3) about point ``about`` (m).

        New positions are ``about + R @ (x - about)``. A reflection (det R = -1)
        is refused because it would turn the normals inwards.
        """
        R = np.asarray(R, dtype=np.float64)
        about = np.asarray(about, dtype=np.float64)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise MeshError(f"rotation must be a finite (3, 3) matrix, got shape {R.shape}.")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise MeshError(
                f"rotation matrix must be orthogonal with determinant +1, got det = "
                f"{np.linalg.det(R):.6g} and |R^T R - I| = {np.abs(R.T @ R - np.eye(3)).max():.3g}. "
                "Pass a proper rotation (e.g. scipy.spatial.transform.Rotation.as_matrix())."
            )
        vertices = (self.vertices - about) @ R.T + about
        return Hull(vertices, self.faces, self.name, self.warnings)

    def scaled(self, s) -> Hull:
        """A new hull scaled about the origin by ``s``: a positive number or 3 positive per-axis factors."""
        s = np.asarray(s, dtype=np.float64)
        if s.shape not in ((), (3,)) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise MeshError(
                f"scale must be a positive number or 3 positive numbers, got {s.tolist()!r}. "
                "A zero or negative factor would flatten or turn the hull inside out."
            )
        return Hull(self.vertices * s, self.faces, self.name, self.warnings)

    # -------------------------------------------------------------------- output
    def to_trimesh(self):
        """A `trimesh.Trimesh` copy of this hull (not processed or merged by trimesh)."""
        import trimesh

        return trimesh.Trimesh(
            vertices=np.array(self.vertices), faces=np.array(self.faces), process=False, validate=False
        )

    def export(self, path) -> Path:
        """Write the hull to ``path``; the format follows the suffix (see `EXPORT_FORMATS`).

        The file is written to a temporary file in the same directory and then
        renamed over ``path``, so a reader never sees a half-written file.
        Returns the path written.
        """
        path = Path(path)
        file_type = path.suffix.lower().lstrip(".")
        if file_type not in EXPORT_FORMATS:
            raise MeshError(
                f"cannot export hull to '{path}': unknown format '{path.suffix}'. "
                f"Use one of the suffixes {', '.join('.' + f for f in EXPORT_FORMATS)}."
            )
        if not path.parent.is_dir():
            raise MeshError(
                f"cannot export hull to '{path}': directory '{path.parent}' does not exist. "
                "Create it first."
            )
        data = self.to_trimesh().export(file_type=file_type)
        if isinstance(data, str):
            data = data.encode("utf-8")
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp_name, path)
        except BaseException:
            if os.path.exists(tmp_name):
                os.unlink(tmp_name)
            raise
        log.debug("wrote hull %r (%d panels) to %s", self.name, self.n_panels, path)
        return path


# ---------------------------------------------------------------------- checks
def _edge_table(faces: np.ndarray):
    """Directed edges of all faces, their undirected keys, and unique keys with counts.

    Returns ``directed (3m, 2)``, ``keys (e, 2)`` (sorted vertex pairs),
    ``inverse (3m,)`` (row of ``keys`` of each directed edge) and ``counts (e,)``.
    """
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    lo, hi = directed.min(axis=1), directed.max(axis=1)
    n = int(faces.max()) + 1
    codes, inverse, counts = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
    keys = np.stack([codes // n, codes % n], axis=1)
    return directed, keys, inverse.ravel(), counts


def _components(n_nodes: int, a: np.ndarray, b: np.ndarray) -> tuple[int, np.ndarray]:
    graph = scipy.sparse.coo_matrix((np.ones(a.size), (a, b)), shape=(n_nodes, n_nodes))
    return scipy.sparse.csgraph.connected_components(graph, directed=False)


def _plural(count: int, word: str, plural: str | None = None) -> str:
    return f"{count} {word}" if count == 1 else f"{count} {plural or word + 's'}"


def _merge_duplicates(vertices: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Map every vertex to one representative of its cluster of near-coincident vertices."""
    pairs = cKDTree(vertices).query_pairs(tolerance, output_type="ndarray")
    if pairs.size == 0:
        return vertices, np.arange(len(vertices))
    _, labels = _components(len(vertices), pairs[:, 0], pairs[:, 1])
    # keep the first vertex of each cluster, in original order
    _, first = np.unique(labels, return_index=True)
    order = np.sort(first)
    new_index = np.empty(labels.max() + 1, dtype=np.int64)
    new_index[labels[order]] = np.arange(order.size)
    return vertices[order], new_index[labels]


def validate_hull(vertices, faces, name: str = "hull") -> Hull:
    """Check a triangle mesh and return it as a `Hull`, or raise `MeshError`.

    Args:
        vertices: ``(n, 3)`` vertex positions, m.
        faces: ``(m, 3)`` integer vertex indices, counter-clockwise seen from
            the fluid (or consistently clockwise: then it is flipped).
        name: label used in messages and on the returned hull.

    Checks, in this order (the first failure raises):

    1. shapes, then an empty mesh (no vertices or no faces);
    2. NaN or infinite coordinates;
    3. face indices out of range;
    4. degenerate faces: a repeated vertex index, or an area below
       ``AREA_TOLERANCE * L**2`` (L the bounding-box diagonal);
    5. duplicate vertices (closer than ``MERGE_TOLERANCE * L``): merged,
       with a warning; a face that collapses by the merge is degenerate;
    6. unreferenced vertices: dropped, with a warning;
    7. non-manifold edges (shared by more than two faces), then open edges
       (used by one face only): not watertight;
    8. several disconnected bodies (faces connected through shared edges);
    9. inconsistent orientation: an edge traversed twice in the same direction;
    10. zero enclosed volume (below ``VOLUME_TOLERANCE * L**3``);
    11. negative volume (consistently inward): all faces flipped, with a warning.

    Repairs are recorded in ``Hull.warnings`` and emitted as `MeshRepairWarning`.
    """
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    label = f"mesh '{name}'"
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not (
        np.issubdtype(vertices.dtype, np.floating) or np.issubdtype(vertices.dtype, np.integer)
    ):
        raise MeshError(
            f"{label}: vertices must be a numeric array of shape (n, 3), got {vertices.dtype} "
            f"{vertices.shape}. Pass one row (x, y, z) in m per vertex."
        )
    if faces.size == 0:
        faces = faces.reshape(0, 3).astype(np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise MeshError(
            f"{label}: faces must be an integer array of shape (m, 3), got {faces.dtype} "
            f"{faces.shape}. Pass triangles as three vertex indices each (triangulate polygons first)."
        )
    vertices = vertices.astype(np.float64)
    faces = faces.astype(np.int64)
    repairs: list[str] = []

    # 1. empty
    if len(vertices) == 0 or len(faces) == 0:
        raise MeshError(
            f"{label} is empty: {_plural(len(vertices), 'vertex', 'vertices')} and {_plural(len(faces), 'face')}. "
            "Pass a closed triangle surface with at least 4 faces."
        )
    # 2. NaN / inf
    bad = ~np.isfinite(vertices)
    if bad.any():
        rows = np.flatnonzero(bad.any(axis=1))
        n_nan = int(np.isnan(vertices).any(axis=1).sum())
        n_inf = int(np.isinf(vertices).any(axis=1).sum())
        raise MeshError(
            f"{label} has non-finite vertex coordinates: {n_nan} vertices with NaN and {n_inf} "
            f"with inf (first at vertex {rows[0]}). Re-export the mesh from your CAD tool; "
            "NaN/inf usually come from a failed transform or a broken file."
        )
    # 3. indices
    out = (faces < 0) | (faces >= len(vertices))
    if out.any():
        rows = np.flatnonzero(out.any(axis=1))
        raise MeshError(
            f"{label} has face indices out of range: {_plural(rows.size, 'face')} referring to vertices "
            f"outside 0..{len(vertices) - 1} (first: face {rows[0]} = {faces[rows[0]].tolist()}). "
            "Indices are 0-based; check the file or subtract 1 from 1-based indices."
        )
    # 4. degenerate faces
    length_scale = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])
    tri = vertices[faces]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    tiny = areas <= AREA_TOLERANCE * max(length_scale, np.finfo(float).tiny) ** 2
    if repeated.any() or tiny.any():
        rows = np.flatnonzero(repeated | tiny)
        raise MeshError(
            f"{label} has {_plural(rows.size, 'degenerate face')} ({int(repeated.sum())} with a repeated "
            f"vertex index, {int((tiny & ~repeated).sum())} with zero area, i.e. below "
            f"{AREA_TOLERANCE:g} x (bounding-box diagonal {length_scale:.6g} m)^2; first: face "
            f"{rows[0]}). Remove them (e.g. trimesh: mesh.update_faces(mesh.nondegenerate_faces())) "
            "or remesh the surface."
        )
    # 5. duplicate vertices
    merged, new_index = _merge_duplicates(vertices, MERGE_TOLERANCE * length_scale)
    if len(merged) < len(vertices):
        faces = new_index[faces]
        n_merged = len(vertices) - len(merged)
        vertices = merged
        repairs.append(
            f"merged {n_merged} duplicate vertices (closer than {MERGE_TOLERANCE:g} x the bounding-box "
            "diagonal; STL files store every triangle's corners separately, so this is normal for them)"
        )
        collapsed = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])
        if collapsed.any():
            rows = np.flatnonzero(collapsed)
            raise MeshError(
                f"{label} has {_plural(rows.size, 'degenerate face')} that collapse when duplicate "
                f"vertices are merged (an edge shorter than {MERGE_TOLERANCE:g} x the bounding-box "
                f"diagonal; first: face {rows[0]}). Remove these sliver faces or remesh the surface."
            )
    # 6. unreferenced vertices
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    if not used.all():
        n_unused = int((~used).sum())
        remap = np.cumsum(used) - 1
        faces = remap[faces]
        vertices = vertices[used]
        repairs.append(f"dropped {_plural(n_unused, 'unreferenced vertex', 'unreferenced vertices')}")
    # 7. manifold and watertight
    directed, keys, inverse, counts = _edge_table(faces)
    n_nonmanifold = int((counts > 2).sum())
    if n_nonmanifold:
        raise MeshError(
            f"{label} is not manifold: {_plural(n_nonmanifold, 'edge')} shared by more than 2 faces "
            f"(at most {int(counts.max())}). Each edge of a closed hull borders exactly 2 faces: remove "
            "internal or duplicated faces and split bodies that touch along an edge."
        )
    open_edges = keys[counts == 1]
    if open_edges.size:
        loop_vertices, loop_index = np.unique(open_edges, return_inverse=True)
        loop_index = loop_index.reshape(-1, 2)
        n_loops, _ = _components(loop_vertices.size, loop_index[:, 0], loop_index[:, 1])
        raise MeshError(
            f"{label} is not watertight: {_plural(len(open_edges), 'open edge')} (boundary loops: "
            f"{n_loops}). Close the holes in your CAD tool or re-export as a closed solid "
            "(trimesh.repair.fill_holes can fill small ones)."
        )
    # 8. one body
    face_of_edge = np.tile(np.arange(len(faces)), 3)
    order = np.argsort(inverse, kind="stable")
    first, second = face_of_edge[order[0::2]], face_of_edge[order[1::2]]
    n_bodies, body = _components(len(faces), first, second)
    if n_bodies > 1:
        sizes = np.bincount(body)
        raise MeshError(
            f"{label} has {n_bodies} disconnected bodies ({', '.join(str(s) for s in sizes[:6])}"
            f"{', ...' if n_bodies > 6 else ''} faces). The solver needs one closed body: "
            "split it or pass one body (trimesh: mesh.split()), or join the parts into one solid."
        )
    # 9. consistent orientation: each undirected edge appears once in each direction
    same_direction = directed[order[0::2]] == directed[order[1::2]]
    n_same = int(same_direction.all(axis=1).sum())
    if n_same:
        raise MeshError(
            f"{label} has inconsistent face orientation: {_plural(n_same, 'edge')} traversed twice in "
            "the same direction (neighbouring faces wound oppositely). Fix the normals in your CAD "
            "tool or with trimesh.repair.fix_normals(mesh) and re-export."
        )
    # 10./11. volume
    hull = Hull(vertices, faces, name)
    volume = hull.volume
    if abs(volume) <= VOLUME_TOLERANCE * length_scale**3:
        raise MeshError(
            f"{label} encloses zero volume ({volume:.3g} m^3 for a bounding-box diagonal of "
            f"{length_scale:.6g} m): the surface is flat or folds onto itself. Pass the closed "
            "surface of a solid body."
        )
    if volume < 0:
        faces = faces[:, ::-1]
        repairs.append(
            f"flipped all {len(faces)} faces: the surface was consistently wound inwards "
            f"(volume {volume:.6g} m^3); normals now point out of the body"
        )
    for message in repairs:
        warnings.warn(f"{label}: {message}", MeshRepairWarning, stacklevel=2)
    return Hull(vertices, faces, name, tuple(repairs))


# ------------------------------------------------------------------------ load
def _check_stl(path: Path) -> None:
    """Refuse a .stl file that is neither binary STL (by its size) nor ASCII STL."""
    size = path.stat().st_size
    with open(path, "rb") as handle:
        head = handle.read(84)
    if size >= 84:
        count = int(np.frombuffer(head[80:84], dtype="<u4")[0])
        if size == 84 + 50 * count:
            return
    if head.lstrip().lower().startswith(b"solid"):
        return
    expected = f"{84 + 50 * count} bytes for the {count} triangles its header announces" if size >= 84 else "at least 84 bytes"
    raise MeshError(
        f"hull file '{path}' is not a valid STL file: not binary STL (that would be {expected}, "
        f"the file has {size}) and not ASCII STL (it does not start with 'solid'). "
        "The file is corrupt or not a mesh; re-export it from your CAD tool."
    )


def load_hull(path, name: str | None = None) -> Hull:
    """Read a hull from a mesh file and validate it (see `validate_hull`).

    Any format trimesh reads by suffix (STL ascii/binary, OBJ, PLY, OFF,
    GLB/GLTF, ...). Units are taken as metres. The file is loaded with
    ``process=False`` so trimesh merges and repairs nothing before our checks.

    A file holding several mesh geometries (a scene, e.g. GLB or OBJ groups)
    is concatenated, with the scene transforms applied, into one surface: parts
    that together close one body (a hull exported in pieces) pass, separate
    bodies are reported as "disconnected bodies".

    Args:
        path: file name.
        name: hull name; default the file name without suffix.
    """
    import trimesh

    path = Path(path)
    name = path.stem if name is None else name
    if not path.exists():
        raise MeshError(f"hull file not found: '{path}'. Check the path and the working directory.")
    if not path.is_file():
        raise MeshError(f"hull path '{path}' is not a file. Pass a mesh file such as hull.stl.")
    if path.stat().st_size == 0:
        raise MeshError(f"hull file '{path}' is empty (0 bytes). Re-export the mesh from your CAD tool.")
    file_type = path.suffix.lower().lstrip(".")
    known = trimesh.available_formats()
    if file_type not in known:
        raise MeshError(
            f"cannot read hull file '{path}': unknown format '{path.suffix}'. "
            f"Save it as one of: {', '.join(sorted(known))}."
        )
    if file_type == "stl":
        _check_stl(path)
    from .preflight import check_mesh_file, loadable_source

    check_mesh_file(path, file_type)  # size and header, before the loader reads the whole file
    try:
        scene = trimesh.load_scene(loadable_source(path, file_type), file_type=file_type, process=False,
                                   resolver=trimesh.resolvers.FilePathResolver(str(path)))
    except Exception as exc:  # trimesh raises many types for broken files
        raise MeshError(
            f"cannot read hull file '{path}' as {file_type.upper()}: {type(exc).__name__}: {exc}. "
            "The file is corrupt or not a mesh; re-export it from your CAD tool."
        ) from exc
    geometries = scene.dump()
    meshes = [g for g in geometries if isinstance(g, trimesh.Trimesh) and len(g.faces) > 0]
    if not meshes:
        kinds = sorted({type(g).__name__ for g in geometries})
        n_points = sum(len(g.vertices) for g in geometries if isinstance(g, trimesh.PointCloud))
        if n_points:
            found = f"a point cloud of {n_points} points and no faces"
        elif kinds:
            found = f"no triangle faces (only {', '.join(kinds)})"
        else:
            found = "no geometry"
        raise MeshError(
            f"hull file '{path}' is not a surface mesh: it contains {found}. "
            "Pass a closed triangulated surface (export the solid as a mesh, not points or curves)."
        )
    vertex_blocks, face_blocks, offset = [], [], 0
    for mesh in meshes:
        vertex_blocks.append(np.asarray(mesh.vertices, dtype=np.float64))
        face_blocks.append(np.asarray(mesh.faces, dtype=np.int64) + offset)
        offset += len(mesh.vertices)
    if len(meshes) > 1:
        log.info("hull file %s holds %d mesh geometries; concatenated them", path, len(meshes))
    return validate_hull(np.concatenate(vertex_blocks), np.concatenate(face_blocks), name=name)
