"""Reading mesh files into one triangle soup with named pieces, in metres.

Depends on: numpy, trimesh (pycollada for COLLADA .dae).

`read_mesh_file` reads any format trimesh reads (STL, OBJ, PLY, OFF, GLB/glTF,
COLLADA, ...) as a scene: every geometry instance of the scene graph is taken
with its node transform applied (a node that mirrors its geometry, det < 0, has
its faces re-wound so that they keep the orientation the author gave them),
quads and polygons come triangulated by trimesh, and the unit the file declares
(COLLADA ``<unit meter="...">``; glTF is metres by its specification) is applied.
Nothing is merged or repaired here: that is `hulls.mesh.validate_hull`'s job.

COLLADA's ``<asset><up_axis>`` (COLLADA 1.4.1 specification, section 5 "asset"): X_UP, Y_UP
or Z_UP, Y_UP when absent; its table of axes (right, up, in) is X_UP: (-y, +x, +z), Y_UP:
(+x, +y, +z), Z_UP: (+x, +z, -y). It is **not** applied by default: Gazebo's COLLADA loader
ignores it, trimesh ignores it and writes Y_UP on export whatever the data, and pycollada writes
Y_UP unless told, so a z-up vehicle file often declares Y_UP or nothing, and the tensor must be
in the axes the simulator draws the mesh in. A declaration other than Z_UP is reported with the
option that applies it: ``up_axis="y"`` (kbem ``--up-axis y``) turns the file's right, up and in
axes onto Z_UP's (det +1, so the winding stays): Y_UP (x, y, z) -> (x, -z, y), a quarter turn
about x; X_UP (x, y, z) -> (-y, -z, x); for any format (an STL exported y up). Only the
document's own ``<asset>`` counts (as in pycollada; an ``<asset>`` inside a node is not read).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["MeshSoup", "READ_NOTES", "UP_AXIS_ROTATIONS", "collada_up_axis", "read_mesh_file", "up_axis_name"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MeshSoup:
    """Triangles read from a file, before validation.

    Attributes:
        vertices: ``(n, 3) float64`` positions in m (file unit and node transforms applied).
        faces: ``(m, 3) int64`` vertex indices, as wound in the file.
        face_piece: ``(m,) int64`` index into ``piece_names`` of the geometry each face came from.
        piece_names: names of the scene's geometry instances (node names), in file order.
        unit_factor: metres per file unit that was applied (1.0 when the file declares none).
        unit_source: where that factor came from, e.g. "COLLADA <unit meter=0.001>" or "none declared".
        notes: what was done while reading (mirrored nodes re-wound, pieces without faces skipped, a
            COLLADA up_axis other than Z_UP declared, or the --up-axis rotation applied).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_piece: np.ndarray
    piece_names: tuple[str, ...]
    unit_factor: float
    unit_source: str
    notes: tuple[str, ...] = ()


#: How the notes of `MeshSoup.notes` that say how the file was read (not what it lacks) begin.
READ_NOTES = ("COLLADA up_axis", "--up-axis", "node ")

#: Rotation from a COLLADA file's axes to z-up body axes, for each ``<up_axis>`` (see the module docstring):
#: ``body = R @ file``; with the rotated axes, as the report states them.
UP_AXIS_ROTATIONS = {
    "Z_UP": (np.eye(3), "(x, y, z)"),
    "Y_UP": (np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]), "(x, -z, y)"),
    "X_UP": (np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), "(-y, -z, x)"),
}


def collada_up_axis(source) -> str | None:
    """The text of the ``<up_axis>`` of a COLLADA document's own ``<asset>`` (``source``: a path or a binary
    file object), or None when that ``<asset>`` has none. Reads only up to the end of that ``<asset>``."""
    import xml.etree.ElementTree as ET

    if isinstance(source, (str, Path)):
        with open(source, "rb") as f:
            return collada_up_axis(f)
    depth, in_asset, found = 0, False, None
    for event, element in ET.iterparse(source, events=("start", "end")):
        tag = element.tag.rsplit("}", 1)[-1]
        if event == "start":
            depth += 1
            in_asset = in_asset or (depth == 2 and tag == "asset")
            continue
        depth -= 1
        if in_asset and tag == "up_axis" and depth == 2:
            found = (element.text or "").strip()
        if depth == 1:  # a child of <COLLADA> ended: the document's <asset> comes first if there is one
            break
    return found


def up_axis_name(up_axis: str | None) -> str | None:
    """``"x"``, ``"y"``, ``"z"`` (or ``"X_UP"`` ...) -> ``"X_UP"`` ...; None -> None."""
    if up_axis is None:
        return None
    key = str(up_axis).strip().upper()
    key = key if key.endswith("_UP") else key + "_UP"
    if key not in UP_AXIS_ROTATIONS:
        from kirchhoff.errors import InputError

        raise InputError(f"up axis must be x, y or z (the axis that points up in the mesh file's coordinates), "
                         f"got {up_axis!r}.")
    return key


def _up_axis_rotation(path, file_type: str, up_axis: str | None) -> tuple[np.ndarray, str | None]:
    """Rotation to z up of a file's coordinates, and the note saying what was done (None: nothing to say).

    Without ``up_axis`` the coordinates are kept as stored, whatever a COLLADA file declares (as Gazebo,
    trimesh and the simulators kbem exports to read it); a declaration other than Z_UP is reported with
    the option that applies it.
    """
    chosen = up_axis_name(up_axis)
    declared = collada_up_axis(path) if file_type == "dae" else None
    if file_type == "dae" and chosen is None and declared is not None and declared not in UP_AXIS_ROTATIONS:
        raise ValueError(f"<asset><up_axis> is {declared!r}; COLLADA allows X_UP, Y_UP or Z_UP (write the axis "
                         "that points up in the file's coordinates, e.g. <up_axis>Z_UP</up_axis>, or read it "
                         "with --up-axis x|y|z)")
    identity = UP_AXIS_ROTATIONS["Z_UP"][0]
    if chosen is not None and chosen != "Z_UP":
        R, axes = UP_AXIS_ROTATIONS[chosen]
        over = f" (the file says {declared})" if declared is not None and declared != chosen else ""
        return R, f"--up-axis {chosen[0].lower()}{over}: rotated to z up, (x, y, z) -> {axes}"
    if declared is None or declared == "Z_UP":
        return identity, None
    if chosen == "Z_UP":
        return identity, f"COLLADA up_axis {declared}, overridden by --up-axis z: not rotated"
    flag = f"--up-axis {declared[0].lower()}"
    return identity, (f"COLLADA up_axis {declared} declared: coordinates kept as stored (z up), as Gazebo and "
                      f"trimesh read COLLADA; if {declared[0].lower()} points up in them, pass {flag} (turned to "
                      "z up)")


def _declared_unit(scene, file_type: str) -> tuple[float, str]:
    """Metres per file unit, and where that came from."""
    import trimesh

    if file_type in ("glb", "gltf"):
        return 1.0, "glTF (metres by specification)"
    units = getattr(scene, "units", None)
    if not units:
        return 1.0, "none declared"
    try:
        factor = float(trimesh.units.unit_conversion(str(units), "meters"))
    except Exception:  # an unknown unit name: say so, read as metres
        log.warning("unknown unit %r declared by the file; reading metres", units)
        return 1.0, f"unknown unit {units!r} declared (read as metres)"
    if file_type == "dae":
        return factor, f"COLLADA <unit meter={factor:g}>"
    return factor, f"declared unit {units!r}"


def read_mesh_file(path: Path, file_type: str, up_axis: str | None = None) -> MeshSoup:
    """All triangles of the scene in ``path`` (see the module docstring), in metres, z up.

    ``up_axis``: ``"x"``, ``"y"`` or ``"z"``, the axis that points up in the file's coordinates (rotated
    to z up), or None: the coordinates as stored (a COLLADA ``<up_axis>`` other than Z_UP is reported).

    The file goes through `hulls.preflight.loadable_source` (text trimesh reads right).
    Raises whatever trimesh raises for a broken file; `hulls.mesh.load_hull`
    turns that into a `MeshError`. Returns an empty soup (no faces) for a file
    without triangles, with ``notes`` saying what it holds instead.
    """
    import trimesh

    from .preflight import loadable_source

    scene = trimesh.load_scene(loadable_source(path, file_type), file_type=file_type, process=False,
                               resolver=trimesh.resolvers.FilePathResolver(str(path)))
    factor, source = _declared_unit(scene, file_type)
    up, up_note = _up_axis_rotation(path, file_type, up_axis)
    vertex_blocks, face_blocks, piece_blocks, names, notes, skipped = [], [], [], [], [], []
    offset = 0
    for node in scene.graph.nodes_geometry:
        transform, geometry_name = scene.graph[node]
        geometry = scene.geometry.get(geometry_name)
        if not isinstance(geometry, trimesh.Trimesh) or len(geometry.faces) == 0:
            skipped.append(type(geometry).__name__ if geometry is not None else "nothing")
            if isinstance(geometry, trimesh.PointCloud):
                notes.append(f"a point cloud of {len(geometry.vertices)} points and no faces")
            continue
        T = np.asarray(transform, dtype=np.float64)
        vertices = np.asarray(geometry.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
        faces = np.asarray(geometry.faces, dtype=np.int64)
        if np.linalg.det(T[:3, :3]) < 0:
            faces = faces[:, ::-1]
            notes.append(f"node {node!r} mirrors its geometry (det < 0): its faces were re-wound to keep "
                         "their orientation")
        vertex_blocks.append(vertices)
        face_blocks.append(faces + offset)
        piece_blocks.append(np.full(len(faces), len(names), dtype=np.int64))
        names.append(str(node))
        offset += len(vertices)
    if skipped and not notes:
        notes.append(f"no triangle faces (only {', '.join(sorted(set(skipped)))})")
    if not face_blocks:
        return MeshSoup(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64),
                        (), factor, source, tuple(notes))
    if up_note is not None:
        notes.append(up_note)
    if len(names) > 1:
        log.info("mesh file %s holds %d geometry instances; read them all", path, len(names))
    return MeshSoup(
        vertices=(np.concatenate(vertex_blocks) @ up.T) * factor,
        faces=np.concatenate(face_blocks),
        face_piece=np.concatenate(piece_blocks),
        piece_names=tuple(names),
        unit_factor=factor,
        unit_source=source,
        notes=tuple(notes),
    )
