"""Checks of a mesh file before a loader reads it, and the text a loader can read safely.

Depends on: numpy.

A loader (trimesh) reads a whole file into memory and parses it, so a file far too large for a hull, or
not what its suffix says, used to take minutes and gigabytes before it was refused (a 2 GB sparse .ply:
127 s and 16.9 GB before "Not a ply file"; a .obj: 53 s and 4.3 GB). `check_mesh_file` refuses such a
file from its size and its first bytes, reading a few kilobytes:

- every format: at most `MAX_FILE_BYTES`; a text format (OBJ, ASCII STL/PLY, OFF, glTF, COLLADA, ...)
  must hold no NUL byte in the blocks sampled at its start, middle and end (a sparse or binary file does);
- binary STL: its size must match the triangle count of its header, at most `MAX_FILE_PANELS`;
- PLY: a "ply" header ending in "end_header" within its first 64 KiB, at most `MAX_FILE_PANELS` faces,
  and (binary PLY) at least the bytes its element counts need;
- OFF: an "OFF" header and at most `MAX_FILE_PANELS` faces;
- GLB: the "glTF" magic and the length its header announces.

`loadable_source` gives the loader the file as it is, or, for two kinds of valid files trimesh reads
wrongly, an in-memory copy of the text it reads right:

- a text mesh whose comments or names hold bytes that are not UTF-8 (a Latin-1 "é" in an OBJ comment):
  trimesh then needs charset_normalizer to guess an encoding. Keywords and numbers of a mesh are ASCII, so
  the bytes that are not UTF-8 are read as Latin-1 (every byte is a Latin-1 character): nothing is lost.
- an OBJ polygon face that is not convex (an L-shaped end of a prism): trimesh triangulates every polygon
  as a fan from its first vertex, which folds a non-convex one. Such faces are split by ear clipping in
  the polygon's plane (`ear_clip`); convex polygons are left to trimesh.
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path

import numpy as np

from .errors import MeshError

__all__ = ["MAX_FILE_BYTES", "MAX_FILE_PANELS", "check_mesh_file", "ear_clip", "loadable_source"]

#: The most triangles a mesh file may hold: ten times what a fine hull needs (the BEM is O(N) in memory
#: at best; 1,000,000 panels is the generators' limit too).
MAX_FILE_PANELS = 1_000_000
#: The most bytes per triangle of a text mesh: a face line and its share of vertex, normal and texture
#: lines, every number with 17 digits (an OBJ with all three is about 250).
TEXT_BYTES_PER_PANEL = 400
#: The largest mesh file read, bytes (400 MB).
MAX_FILE_BYTES = MAX_FILE_PANELS * TEXT_BYTES_PER_PANEL
#: Bytes read at the start, the middle and the end of a text file to look for NUL bytes.
SAMPLE_BYTES = 65536

_TEXT_FORMATS = {"obj", "off", "stl_ascii", "dae", "gltf", "xaml", "xyz"}
_FIX = "Re-export the mesh from your CAD tool"


def _refuse(path: Path, what: str, fix: str = _FIX) -> MeshError:
    return MeshError(f"hull file '{path}' {what}. {fix}.")


def check_mesh_file(path, file_type: str | None = None) -> None:
    """Refuse, from its size and first bytes only, a mesh file a loader should not read (see the module
    docstring). ``file_type`` is the format name (default: the suffix, lower case). Raises `MeshError`
    with the problem and the fix; returns None for a file worth reading."""
    path = Path(path)
    file_type = (file_type or path.suffix.lstrip(".")).lower()
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise _refuse(path, f"is {size / 1e6:,.0f} MB, more than the {MAX_FILE_BYTES / 1e6:,.0f} MB a mesh of "
                            f"{MAX_FILE_PANELS:,} panels needs",
                      "Decimate it to the panels the BEM needs (a few thousand to a hundred thousand), e.g. "
                      "with Blender's Decimate modifier or MeshLab, or export it in binary STL")
    with open(path, "rb") as f:
        head = f.read(SAMPLE_BYTES)
    if file_type == "stl":
        if _binary_stl(path, head, size):
            return
        file_type = "stl_ascii"
    if file_type == "ply":
        _check_ply(path, head, size)
    elif file_type == "off":
        _check_off(path, head)
    elif file_type == "glb":
        _check_glb(path, head, size)
    if file_type in _TEXT_FORMATS or (file_type == "ply" and b"format ascii" in head[:512]):
        _check_text(path, head, size, file_type)


def _binary_stl(path: Path, head: bytes, size: int) -> bool:
    """True for a binary STL of a sane triangle count; False for a file to check as ASCII STL."""
    if size < 84:
        return False
    count = int(np.frombuffer(head[80:84], dtype="<u4")[0])
    if size != 84 + 50 * count:
        return False
    if count > MAX_FILE_PANELS:
        raise _refuse(path, f"is a binary STL of {count:,} triangles, more than the {MAX_FILE_PANELS:,} panels "
                            "kbem reads", "Decimate it to the panels the BEM needs (a few thousand to a hundred "
                                          "thousand), e.g. with Blender's Decimate modifier or MeshLab")
    return True


def _check_text(path: Path, head: bytes, size: int, file_type: str) -> None:
    blocks = [(0, head)]
    with open(path, "rb") as f:
        for offset in (size // 2, max(0, size - SAMPLE_BYTES)):
            if offset > len(head):
                f.seek(offset)
                blocks.append((offset, f.read(SAMPLE_BYTES)))
    for offset, block in blocks:
        nul = block.find(b"\0")
        if nul >= 0:
            kind = "ASCII STL" if file_type == "stl_ascii" else file_type.upper()
            raise _refuse(path, f"is not {kind} text: it holds binary data (a NUL byte at offset "
                                f"{offset + nul:,} of {size:,}); it is sparse, truncated or corrupt")


_PLY_TYPES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def _check_ply(path: Path, head: bytes, size: int) -> None:
    if not re.match(rb"ply\r?\n", head):
        raise _refuse(path, "is not a PLY file: it does not start with the line 'ply'")
    end = re.search(rb"end_header\r?\n", head)
    if end is None:
        raise _refuse(path, f"is not a valid PLY file: no 'end_header' line in its first {SAMPLE_BYTES // 1024} "
                            "KiB")
    lines = head[:end.start()].decode("latin-1").splitlines()
    fmt, elements = None, []  # [name, count, bytes per item (None: a list property of unknown length)]
    for line in lines:
        words = line.split()
        if not words:
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            try:
                elements.append([words[1], int(words[2]), 0])
            except ValueError:
                raise _refuse(path, f"is not a valid PLY file: bad element line {line!r}") from None
        elif words[0] == "property" and elements and len(words) >= 3:
            if words[1] == "list" and len(words) >= 5:  # a face: its count, then (at least) 3 indices
                elements[-1][2] += _PLY_TYPES.get(words[2], 1) + 3 * _PLY_TYPES.get(words[3], 4)
            else:
                elements[-1][2] += _PLY_TYPES.get(words[1], 4)
    counts = {name: count for name, count, _ in elements}
    if counts.get("face", 0) > MAX_FILE_PANELS or counts.get("vertex", 0) > 3 * MAX_FILE_PANELS:
        raise _refuse(path, f"announces {counts.get('vertex', 0):,} vertices and {counts.get('face', 0):,} faces, "
                            f"more than the {MAX_FILE_PANELS:,} panels kbem reads",
                      "Decimate it to the panels the BEM needs (a few thousand to a hundred thousand)")
    if fmt is not None and fmt.startswith("binary"):
        need = end.end() + sum(count * item for _, count, item in elements)
        if size < need:
            raise _refuse(path, f"is truncated: its header announces at least {need:,} bytes, the file has "
                                f"{size:,}")


def _check_off(path: Path, head: bytes) -> None:
    words = re.sub(rb"#[^\n]*", b"", head[:4096]).split()
    if not words or not re.fullmatch(rb"[A-Z]*OFF", words[0]):
        raise _refuse(path, "is not an OFF file: it does not start with 'OFF'")
    counts = words[1:3] if words[0] == b"OFF" else []
    try:
        faces = int(counts[1]) if len(counts) == 2 else 0
    except ValueError:
        raise _refuse(path, "is not a valid OFF file: its second line must give the vertex, face and edge "
                            "counts") from None
    if faces > MAX_FILE_PANELS:
        raise _refuse(path, f"announces {faces:,} faces, more than the {MAX_FILE_PANELS:,} panels kbem reads",
                      "Decimate it to the panels the BEM needs (a few thousand to a hundred thousand)")


def _check_glb(path: Path, head: bytes, size: int) -> None:
    if len(head) < 12 or head[:4] != b"glTF":
        raise _refuse(path, "is not a GLB file: it does not start with the 'glTF' magic")
    length = int(np.frombuffer(head[8:12], dtype="<u4")[0])
    if length != size:
        raise _refuse(path, f"is not a valid GLB file: its header announces {length:,} bytes, the file has "
                            f"{size:,} (truncated or padded)")


# ------------------------------------------------------------------ what the loader reads
def loadable_source(path, file_type: str | None = None):
    """The file to give the loader: ``path`` itself, or an in-memory UTF-8 copy of a text mesh that has
    bytes that are not UTF-8 (read as Latin-1) or, for OBJ, non-convex polygon faces (split by
    `ear_clip`); see the module docstring. Call `check_mesh_file` first."""
    path = Path(path)
    file_type = (file_type or path.suffix.lstrip(".")).lower()
    if file_type not in ("obj", "off", "stl", "ply", "xyz"):  # XML and JSON formats declare their encoding
        return path
    with open(path, "rb") as f:
        head = f.read(SAMPLE_BYTES)
    size = os.path.getsize(path)
    if file_type == "stl" and size >= 84 and size == 84 + 50 * int(np.frombuffer(head[80:84], dtype="<u4")[0]):
        return path  # binary STL
    if file_type == "ply" and b"format ascii" not in head[:512]:
        return path  # binary PLY
    data = path.read_bytes()
    try:
        text, changed = data.decode("utf-8"), False
    except UnicodeDecodeError:
        # a byte that is not part of a UTF-8 character decodes (surrogateescape) to the lone surrogate
        # U+DC00 + byte: it is mapped to the Latin-1 character of that byte
        text, changed = data.decode("utf-8", errors="surrogateescape").translate(_LATIN1), True
    if file_type == "obj":
        text, clipped = _ear_clip_obj(text)
        changed = changed or clipped
    return io.BytesIO(text.encode("utf-8")) if changed else path


_LATIN1 = {0xDC80 + b: chr(0x80 + b) for b in range(128)}


def ear_clip(points: np.ndarray) -> np.ndarray:
    """Triangles ``(n - 2, 3)`` of indices into ``points`` ``(n, 3)``, a simple planar polygon in order.

    Ear clipping in the plane of the polygon (its Newell normal): a vertex is an ear when its corner turns
    the way the polygon winds and no other vertex lies inside its triangle; the ear is cut off and the
    search goes on. Every triangle keeps the polygon's winding, so the normals keep its orientation.
    Raises `MeshError` for a polygon that folds on itself (no ear left).
    """
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    normal = np.zeros(3)
    for i in range(n):  # Newell's method: the polygon's area vector
        a, b = p[i], p[(i + 1) % n]
        normal += np.array([(a[1] - b[1]) * (a[2] + b[2]), (a[2] - b[2]) * (a[0] + b[0]),
                            (a[0] - b[0]) * (a[1] + b[1])])
    norm = np.linalg.norm(normal)
    if norm == 0.0:
        raise MeshError("a polygon face has zero area (all its vertices on one line); remove it.")
    normal /= norm
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    xy = np.stack([p @ u, p @ v], axis=1)  # counter-clockwise in (u, v): the polygon's winding

    def cross(o, a, b):
        return (xy[a, 0] - xy[o, 0]) * (xy[b, 1] - xy[o, 1]) - (xy[a, 1] - xy[o, 1]) * (xy[b, 0] - xy[o, 0])

    scale = float(np.ptp(xy, axis=0).max()) ** 2
    eps = 1e-12 * scale
    ring = list(range(n))
    triangles = []
    while len(ring) > 3:
        for k in range(len(ring)):
            i, j, m = ring[k - 1], ring[k], ring[(k + 1) % len(ring)]
            if cross(i, j, m) <= eps:  # a reflex or flat corner
                continue
            inside = False
            for q in ring:
                if q in (i, j, m):
                    continue
                if cross(i, j, q) >= -eps and cross(j, m, q) >= -eps and cross(m, i, q) >= -eps:
                    inside = True
                    break
            if not inside:
                triangles.append((i, j, m))
                del ring[k]
                break
        else:
            raise MeshError("a polygon face folds over itself (no corner can be cut off); split it into "
                            "simple polygons or triangles in your CAD tool.")
    triangles.append(tuple(ring))
    return np.array(triangles, dtype=np.int64)


def _convex(points: np.ndarray) -> np.ndarray:
    """For polygons ``(k, n, 3)``: True where the polygon turns the same way at every corner (a fan
    triangulation of it is then valid)."""
    e = np.roll(points, -1, axis=1) - points
    turns = np.cross(e, np.roll(e, -1, axis=1))
    normal = turns.sum(axis=1, keepdims=True)
    return np.all(np.sum(turns * normal, axis=2) > 0.0, axis=1)


def _ear_clip_obj(text: str) -> tuple[str, bool]:
    """The OBJ text with each non-convex polygon face line replaced by its ear-clipped triangles."""
    lines = text.splitlines(keepends=True)
    vertices: list[list[float]] = []
    polygons: dict[int, list] = {}  # corner count -> [(line number, corner words, 0-based vertex indices)]
    for number, line in enumerate(lines):
        words = line.split()
        if not words:
            continue
        if words[0] == "v" and len(words) >= 4:
            vertices.append([float(x) for x in words[1:4]])
        elif words[0] == "f" and len(words) > 4:
            index = [int(c.split("/")[0]) for c in words[1:]]
            index = [i - 1 if i > 0 else len(vertices) + i for i in index]  # negative: relative to the end
            polygons.setdefault(len(index), []).append((number, words[1:], index))
    if not polygons:
        return text, False
    xyz = np.array(vertices, dtype=np.float64)
    changed = False
    for group in polygons.values():
        convex = _convex(xyz[np.array([index for _, _, index in group])])
        for (number, corners, index), ok in zip(group, convex):
            if not ok:
                lines[number] = "".join("f " + " ".join(corners[t] for t in tri) + "\n"
                                        for tri in ear_clip(xyz[index]))
                changed = True
    return "".join(lines), changed
