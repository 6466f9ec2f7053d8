"""Hull meshes: the validated `Hull` type, `validate_hull` and `load_hull`.

Conventions (shared by the whole project):

- ``vertices`` is an ``(n, 3) float64`` array of positions in metres,
- ``faces`` is an ``(m, 3) int64`` array of vertex indices, each triangle
  counter-clockwise seen from the fluid, so that its normal
  ``(v1 - v0) x (v2 - v0)`` points out of the body, into the fluid.

A hull is one rigid body made of one or several disjoint closed parts
(``Hull.parts``: a name and a face range each, faces sorted by part); the BEM
solves the union of their surfaces as one system.

`validate_hull` checks a raw triangle soup and either returns a `Hull` or raises
one `MeshError` that lists every problem found (what, how many, where, the fix).
It always makes the changes that are unambiguous (duplicate vertices merged,
unreferenced vertices dropped, each inside-out part flipped, crossing or
touching parts joined by a boolean union, a part inside another dropped) and,
with ``repair=True``, the safe repairs of `hulls.repair`; each is recorded in
``Hull.warnings`` and emitted as a `MeshRepairWarning`. `load_hull` reads a file
(`hulls.formats`), in metres (`hulls.units`), then validates it.
"""

from __future__ import annotations

import logging
import os
import tempfile
import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from scipy.spatial import cKDTree

from .errors import MeshError, MeshRepairWarning, OneRigidVehicleWarning

__all__ = [
    "Hull",
    "HullPart",
    "MeshError",
    "MeshQuality",
    "MeshRepairWarning",
    "HullFile",
    "load_hull",
    "read_hull_file",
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


@dataclass(frozen=True)
class HullPart:
    """One closed part of a hull: its name and its faces ``hull.faces[start:stop]``."""

    name: str
    start: int
    stop: int

    @property
    def faces(self) -> slice:
        """The slice of ``Hull.faces`` (and of every per-panel array) that is this part."""
        return slice(self.start, self.stop)


@dataclass(frozen=True, eq=False, repr=False)
class Hull:
    """A closed, oriented, watertight triangle mesh of one rigid body (one or several closed parts).

    Build it with `validate_hull`, `load_hull` or a generator of
    `hulls.generators`; the constructor itself only checks array shapes and
    makes read-only copies, it does not validate the surface.

    Attributes:
        vertices: ``(n, 3) float64`` vertex positions, m (read-only).
        faces: ``(m, 3) int64`` vertex indices, counter-clockwise seen from
            the fluid, normals out of the body (read-only).
        name: a label for tables and files.
        warnings: the repairs applied while validating, one sentence each.
        part_offsets: ``(k + 1,) int64``: the faces of part i are
            ``faces[part_offsets[i]:part_offsets[i + 1]]``; default one part of all faces.
            Parts are disjoint closed surfaces that move together (see `hulls.assembly`).
        part_names: the k part names (default: the hull's name).
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "hull"
    warnings: tuple[str, ...] = field(default=())
    part_offsets: np.ndarray | None = None
    part_names: tuple[str, ...] | None = None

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
        offsets = (np.array([0, len(faces)]) if self.part_offsets is None
                   else np.asarray(self.part_offsets).astype(np.int64).reshape(-1))
        if offsets.size < 2 or offsets[0] != 0 or offsets[-1] != len(faces) or np.any(np.diff(offsets) <= 0):
            raise MeshError(f"Hull part_offsets must rise from 0 to the face count {len(faces)}, got "
                            f"{offsets.tolist()}.")
        names = (self.name,) if self.part_names is None and offsets.size == 2 else self.part_names
        if names is None:
            names = tuple(f"part {i + 1}" for i in range(offsets.size - 1))
        if len(names) != offsets.size - 1:
            raise MeshError(f"Hull part_names must name each of the {offsets.size - 1} parts, got {len(names)}.")
        object.__setattr__(self, "part_offsets", _readonly(offsets))
        object.__setattr__(self, "part_names", tuple(str(n) for n in names))

    def __repr__(self) -> str:
        return (
            f"Hull(name={self.name!r}, n_vertices={self.n_vertices}, n_panels={self.n_panels}, "
            f"length_scale={self.length_scale:.6g} m, parts={self.n_parts}, repairs={len(self.warnings)})"
        )

    # ------------------------------------------------------------------ parts
    @property
    def n_parts(self) -> int:
        """Number of separate closed parts (1 for a single body)."""
        return int(self.part_offsets.size - 1)

    @property
    def parts(self) -> tuple[HullPart, ...]:
        """The closed parts, in face order (see `HullPart`)."""
        o = self.part_offsets
        return tuple(HullPart(n, int(o[i]), int(o[i + 1])) for i, n in enumerate(self.part_names))

    @property
    def face_part(self) -> np.ndarray:
        """``(m,) int64`` part index of every face."""
        return np.repeat(np.arange(self.n_parts), np.diff(self.part_offsets))

    def part(self, index: int) -> Hull:
        """Part ``index`` as a hull of its own (its vertices only), named after the part."""
        p = self.parts[index]
        used, local = np.unique(self.faces[p.faces], return_inverse=True)
        return Hull(self.vertices[used], local.reshape(-1, 3), p.name)

    def _like(self, vertices) -> Hull:
        return Hull(vertices, self.faces, self.name, self.warnings, self.part_offsets, self.part_names)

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
        return self._like(self.vertices + offset)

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
        return self._like((self.vertices - about) @ R.T + about)

    def scaled(self, s) -> Hull:
        """A new hull scaled about the origin by ``s``: a positive number or 3 positive per-axis factors."""
        s = np.asarray(s, dtype=np.float64)
        if s.shape not in ((), (3,)) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise MeshError(
                f"scale must be a positive number or 3 positive numbers, got {s.tolist()!r}. "
                "A zero or negative factor would flatten or turn the hull inside out."
            )
        return self._like(self.vertices * s)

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


def _check_arrays(vertices, faces, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Shapes, emptiness, NaN/inf and index range: without these nothing else can be checked."""
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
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
    if len(vertices) == 0 or len(faces) == 0:
        raise MeshError(
            f"{label} is empty: {_plural(len(vertices), 'vertex', 'vertices')} and {_plural(len(faces), 'face')}. "
            "Pass a closed triangle surface with at least 4 faces."
        )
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
    out = (faces < 0) | (faces >= len(vertices))
    if out.any():
        rows = np.flatnonzero(out.any(axis=1))
        raise MeshError(
            f"{label} has face indices out of range: {_plural(rows.size, 'face')} referring to vertices "
            f"outside 0..{len(vertices) - 1} (first: face {rows[0]} = {faces[rows[0]].tolist()}). "
            "Indices are 0-based; check the file or subtract 1 from 1-based indices."
        )
    return vertices, faces


def _part_names(part: np.ndarray, n_parts: int, labels: np.ndarray, label_names, name: str) -> tuple[str, ...]:
    """A name per part: the file piece(s) its faces came from, numbered when a piece has several parts."""
    if n_parts == 1 and not label_names:
        return (name,)
    if not label_names:
        return tuple(f"part {i + 1}" for i in range(n_parts))
    base = []
    for i in range(n_parts):
        pieces = np.unique(labels[part == i])
        base.append("+".join(label_names[j] for j in pieces[:3]) + ("+..." if len(pieces) > 3 else ""))
    out = []
    for i, b in enumerate(base):
        same = [j for j, c in enumerate(base) if c == b]
        out.append(b if len(same) == 1 else f"{b}#{same.index(i) + 1}")
    return tuple(out)


def validate_hull(vertices, faces, name: str = "hull", repair: bool = False, face_labels=None,
                  label_names=None) -> Hull:
    """Check a triangle mesh of one rigid vehicle and return it as a `Hull`, or raise `MeshError`.

    Args:
        vertices: ``(n, 3)`` vertex positions, m.
        faces: ``(m, 3)`` integer vertex indices, counter-clockwise seen from
            the fluid (a part wound consistently clockwise is flipped).
        name: label used in messages and on the returned hull.
        repair: apply the safe repairs of `hulls.repair` (kbem ``--repair``); without it a
            mesh that needs one is refused, with every problem listed.
        face_labels: optional ``(m,)`` integer piece of each face (e.g. the file's scene
            node), used to name the parts; ``label_names`` the names of those pieces.

    Every problem is collected and reported in one `MeshError` (what, how many, where in m,
    the fix, and whether ``repair=True`` fixes it). Shapes, emptiness, NaN/inf and indices
    out of range are checked first and stop at once. Then:

    - duplicate vertices (closer than ``MERGE_TOLERANCE * L``, L the bounding-box diagonal)
      are merged and unreferenced vertices dropped (always; STL stores corners per triangle);
    - repairable with ``repair=True``: degenerate faces (repeated vertex, or area below
      ``AREA_TOLERANCE * L**2``), duplicated faces, inconsistent winding, open slivers and
      small planar holes (see `hulls.repair`);
    - closed solids that share edges (blocks stacked face to face, so that edges have 4
      faces once welded) are separated there, each face kept with its own solid
      (`hulls.repair.split_touching_solids`), and then joined as touching parts below;
    - never repaired: non-manifold edges, holes that cannot be capped safely, parts that
      enclose no volume, and a self-intersecting part (triangles of one closed surface
      crossing each other), with the reason and the tool to use;
    - several closed parts form one rigid vehicle: each part is oriented outward on its
      own, parts that cross or touch are joined by a boolean union, a part wholly inside
      another is dropped (`hulls.assembly`); each of these is reported. Parts that touch
      only along an edge or at a point are refused (their union pinches there).

    Repairs and changes are recorded in ``Hull.warnings`` and emitted as `MeshRepairWarning`.
    The parts are ``Hull.parts`` (faces sorted by part).
    """
    from hulls import assembly
    from hulls import repair as rp
    from hulls.intersections import crossing_face_pairs

    label = f"mesh '{name}'"
    vertices, faces = _check_arrays(vertices, faces, label)
    if face_labels is None:
        labels = np.zeros(len(faces), dtype=np.int64)
    else:
        labels = np.asarray(face_labels, dtype=np.int64).reshape(-1)
        if labels.shape != (len(faces),):
            raise MeshError(f"{label}: face_labels must hold one integer per face ({len(faces)}), got {labels.shape}.")
    report = rp.MeshReport(label)
    length_scale = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    notes: list[str] = []

    merged, new_index = _merge_duplicates(vertices, MERGE_TOLERANCE * length_scale)
    if len(merged) < len(vertices):
        notes.append(
            f"merged {len(vertices) - len(merged)} duplicate vertices (closer than {MERGE_TOLERANCE:g} x the "
            "bounding-box diagonal; normal for STL and for exporters that store every triangle's corners separately)")
        faces, vertices = new_index[faces], merged
    vertices, faces = rp.weld_open_seams(vertices, faces, length_scale, report)
    area_tol = AREA_TOLERANCE * max(length_scale, np.finfo(float).tiny) ** 2
    faces, labels = rp.remove_degenerate_faces(vertices, faces, labels, area_tol, report)
    faces, labels = rp.remove_duplicate_faces(vertices, faces, labels, report)
    if len(faces) == 0:
        raise MeshError(report.message(repair) + "\nNo faces are left: the file holds no surface.")
    split = rp.split_touching_solids(vertices, faces)
    if split is not None:
        # solids stacked face to face or touching along an edge: separate them there, and the parts
        # that touch are joined below by a boolean union
        vertices, faces, n_split = split
        notes.append(f"separated the solids that touch along {_plural(n_split, 'edge')} shared by more than 2 faces "
                     "(each face kept with its own solid's)")
    if rp.check_manifold(vertices, faces, report):
        faces, _ = rp.make_winding_consistent(faces, labels, report)
        if not report.blocked:
            closed, labels = rp.close_open_edges(vertices, faces, labels, report)
            if closed is not faces:
                # a closed sliver can join pieces wound against each other: agree again, quietly
                closed, _ = rp.make_winding_consistent(closed, labels, report, quiet=True)
            faces = closed

    part = np.zeros(len(faces), dtype=np.int64)
    n_parts = 1
    crossings = np.zeros((0, 2), dtype=np.int64)
    if not report.blocked:
        n_parts, part = rp.face_components(faces)
        # volume of each part, flipping an inside-out part, and parts enclosing nothing
        tri = vertices[faces] - 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        tet = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        part_volume = np.bincount(part, weights=tet, minlength=n_parts)
        part_size = np.array([np.linalg.norm(np.ptp(vertices[faces[part == i]].reshape(-1, 3), axis=0))
                              for i in range(n_parts)])
        flat = np.abs(part_volume) <= VOLUME_TOLERANCE * np.maximum(part_size, 1e-300) ** 3
        names = _part_names(part, n_parts, labels, label_names, name)
        if flat.any():
            which = np.flatnonzero(flat)
            report.problem(
                f"{_plural(which.size, 'part')} enclosing zero volume ({', '.join(repr(names[i]) for i in which[:4])}"
                f"{', ...' if which.size > 4 else ''}; e.g. {part_volume[which[0]]:.3g} m^3 for a size of "
                f"{part_size[which[0]]:.4g} m): a flat or two-sided sheet, not the surface of a solid",
                "cannot be repaired: give it a thickness in your CAD tool (a fin as a thin solid) or delete it", False)
            report.blocked = True
        inward = np.flatnonzero(part_volume < 0)
        if inward.size and not report.blocked:
            flip = np.isin(part, inward)
            faces[flip] = faces[flip][:, ::-1]
            what = ("all faces" if inward.size == n_parts == 1 else
                    "the faces of part" + ("s " if inward.size > 1 else " ")
                    + ", ".join(repr(names[i]) for i in inward))
            notes.append(f"flipped {what}: the surface was consistently wound inwards "
                         f"(volume {part_volume[inward].sum():.6g} m^3); normals now point out of the body")
        if not report.blocked:
            crossings = crossing_face_pairs(vertices, faces)
            same = part[crossings[:, 0]] == part[crossings[:, 1]]
            if same.any():
                bad_parts = np.unique(part[crossings[same, 0]])
                where = vertices[faces[crossings[same][0, 0]]].mean(axis=0)
                report.problem(
                    f"self-intersecting: {_plural(int(same.sum()), 'pair')} of faces of one closed surface cross "
                    f"each other (in {_plural(bad_parts.size, 'part')}: "
                    f"{', '.join(repr(names[i]) for i in bad_parts[:4])}; first near "
                    f"({', '.join(f'{x:.4g}' for x in where)}) m), so the surface does not bound one solid and "
                    "its volume and added mass are meaningless",
                    f"cannot be repaired safely: remesh it as one closed solid (a boolean union of its pieces), "
                    f"e.g. with {rp.REMESH_TOOLS}", False)
                report.blocked = True
            crossings = crossings[~same]

    needs_repair = any(p.repairable for p in report.problems)
    if report.blocked or (needs_repair and not repair):
        raise MeshError(report.message(repair))

    changes = list(report.changes) if repair else []
    part_names = names
    offsets = np.array([0, len(faces)], dtype=np.int64)
    if n_parts > 1:
        joined = assembly.join_parts(vertices, faces, part, names, crossings, length_scale)
        vertices, faces, offsets, part_names = joined.vertices, joined.faces, joined.offsets, joined.names
        notes.extend(joined.changes)
    else:
        # drop unreferenced vertices
        used = np.zeros(len(vertices), dtype=bool)
        used[faces.ravel()] = True
        if not used.all():
            remap = np.cumsum(used) - 1
            faces, vertices = remap[faces], vertices[used]
            notes.append(f"dropped {_plural(int((~used).sum()), 'unreferenced vertex', 'unreferenced vertices')}")
    rigid = None
    if len(part_names) > 1:
        rigid = (f"solved as one rigid vehicle of {len(part_names)} separate closed parts: "
                 + ", ".join(f"'{n}'" for n in part_names))
        notes.append(rigid)
    messages = changes + notes
    for message in messages:
        if message is rigid:  # its own category: a caller solving the parts as separate bodies drops it
            warnings.warn(OneRigidVehicleWarning(f"{label}: {message}", note=message), stacklevel=2)
        else:
            warnings.warn(f"{label}: {message}", MeshRepairWarning, stacklevel=2)
    return Hull(vertices, faces, name, tuple(messages), part_offsets=offsets, part_names=part_names)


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


def _check_path(path: Path):
    """The file exists, is a non-empty file, and has a suffix trimesh reads; returns the file type."""
    import trimesh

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
    from .preflight import check_mesh_file

    check_mesh_file(path, file_type)  # size and header, before the loader reads the whole file
    return file_type


@dataclass(frozen=True)
class HullFile:
    """A hull read from a mesh file (`read_hull_file`), with how its coordinates became metres.

    Attributes:
        hull: the validated hull, m; ``hull.warnings`` lists the repairs (with ``repair=True``) and how the
            file was read (a COLLADA up_axis rotated to z up, mirrored nodes re-wound).
        unit_factor: metres per file unit applied, before any ``scale`` (1.0 when read as metres).
        units: where that factor came from: ``"--units mm"``, ``"unit: COLLADA <unit meter=0.001>"``,
            ``"unit: none declared"``, with ``", --scale F"`` when a scale was applied.
    """

    hull: Hull
    unit_factor: float
    units: str


def load_hull(path, name: str | None = None, *, units: str | None = None, scale=None,
              repair: bool = False, up_axis: str | None = None) -> Hull:
    """Read a hull from a mesh file, in metres, and validate it: `read_hull_file` (see it) without the
    record of the units."""
    return read_hull_file(path, name, units=units, scale=scale, repair=repair, up_axis=up_axis).hull


def read_hull_file(path, name: str | None = None, *, units: str | None = None, scale=None,
                   repair: bool = False, up_axis: str | None = None) -> HullFile:
    """Read a hull from a mesh file, in metres, and validate it (see `validate_hull`).

    Any format trimesh reads by suffix: STL (ascii/binary), OBJ (quads and polygons are
    triangulated), PLY, OFF, GLB/glTF, COLLADA .dae (through pycollada), ... Every
    geometry instance of the file's scene is read with its node transform applied
    (`hulls.formats`); the pieces are solved together as one rigid vehicle.

    Units: the file's declared unit is applied (COLLADA ``<unit meter=...>``; glTF is
    metres); a file without one (STL, OBJ, PLY, OFF) is read as metres. ``units``
    (one of ``m, cm, mm, in, ft``) names the file's unit instead and overrides a
    declaration; ``scale`` (a positive factor or 3 per-axis factors) multiplies after
    that. Validation then sees metres, so every length in its messages is in m. A size
    implausible for a vehicle (longest side under 5 cm or over 300 m) gives a
    `hulls.units.UnitsWarning` naming the likely unit.

    Axes: body axes are the file's, except that a COLLADA file declaring ``<up_axis>`` Y_UP
    (the COLLADA default when it declares none) or X_UP is rotated to z up (`hulls.formats`),
    which ``hull.warnings`` says; ``up_axis`` (``"x"``, ``"y"``, ``"z"``) names the up axis of
    the file's coordinates instead, for any format.

    Args:
        path: file name.
        name: hull name; default the file name without suffix.
        units: the length unit of the file's coordinates, or None (declared, else metres).
        scale: extra factor applied after the unit (e.g. a model-scale file), or None.
        repair: apply the safe repairs (see `validate_hull`).
        up_axis: the axis pointing up in the file's coordinates, rotated to z up, or None (COLLADA:
            its ``<up_axis>``; other formats: z).

    Returns:
        `HullFile`: the hull and the unit applied.
    """
    from hulls.formats import read_mesh_file, up_axis_name
    from hulls.units import UnitsWarning, implausible_size_message, unit_factor

    path = Path(path)
    up_axis_name(up_axis)  # an unknown axis: refused before the file is read
    name = path.stem if name is None else name
    file_type = _check_path(path)
    try:
        soup = read_mesh_file(path, file_type, up_axis)
    except Exception as exc:  # trimesh raises many types for broken files
        raise MeshError(
            f"cannot read hull file '{path}' as {file_type.upper()}: {type(exc).__name__}: {exc}. "
            "The file is corrupt or not a mesh; re-export it from your CAD tool."
        ) from exc
    if len(soup.faces) == 0:
        found = soup.notes[0] if soup.notes else "no geometry"
        raise MeshError(
            f"hull file '{path}' is not a surface mesh: it contains {found}. "
            "Pass a closed triangulated surface (export the solid as a mesh, not points or curves)."
        )
    vertices, factor, how = soup.vertices, soup.unit_factor, f"unit: {soup.unit_source}"
    chosen = unit_factor(units)
    if chosen is not None:
        declared = soup.unit_source != "none declared" and not soup.unit_source.startswith("unknown")
        if declared and not np.isclose(chosen, soup.unit_factor):  # COLLADA <unit>, glTF's metres, ...
            warnings.warn(f"hull file '{path}' declares {soup.unit_source}; --units {units} overrides it",
                          UnitsWarning, stacklevel=2)
        vertices = vertices * (chosen / soup.unit_factor)
        factor, how = chosen, f"--units {units}"
    if scale is not None:
        s = np.asarray(scale, dtype=np.float64)
        if s.shape not in ((), (3,)) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise MeshError(f"scale must be a positive factor or 3 positive factors (0.001 for millimetres), "
                            f"got {np.asarray(scale).tolist()!r}.")
        vertices = vertices * s
        factor, how = factor * float(np.max(s)), how + f", --scale {np.asarray(scale).tolist()}"
    extent = float(np.ptp(vertices, axis=0).max()) if np.all(np.isfinite(vertices)) else float("nan")
    hint = implausible_size_message(extent, factor, how)
    if hint is not None:
        warnings.warn(f"hull file '{path}': {hint}", UnitsWarning, stacklevel=2)
    for note in soup.notes:
        log.info("hull file %s: %s", path, note)
    hull = validate_hull(vertices, soup.faces, name=name, repair=repair, face_labels=soup.face_piece,
                         label_names=soup.piece_names if len(soup.piece_names) > 1 else None)
    if soup.notes:
        hull = replace(hull, warnings=tuple(soup.notes) + hull.warnings)
    return HullFile(hull, float(chosen if chosen is not None else soup.unit_factor), how)
