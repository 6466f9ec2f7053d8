"""Open sheets: zero-thickness lifting surfaces (a disk, a plate, a fin) for :mod:`bem.thin_sheet`.

A :class:`Sheet` is an open, manifold, consistently oriented triangle mesh: every
edge lies in one face (the rim) or two faces that run it in opposite directions.
Its unit normal ``n = (v1 - v0) x (v2 - v0) / (2 A)`` names the sheet's "+" side;
the added mass does not depend on that choice (the doublet strength changes sign
with it). Lengths in m.

* :func:`validate_sheet`, :func:`load_sheet` -- a sheet from arrays or a mesh file,
  with a clear error (and the fix) for a closed, non-manifold or inconsistently
  wound surface;
* :func:`disk_sheet`, :func:`rectangle_sheet` -- meshes of a disk and a rectangle,
  rings or lines spaced uniformly or by a cosine law (panels shrinking towards the
  rim, where the potential jump falls like the square root of the distance). Measured
  with bem.thin_sheet on the disk, uniform spacing is the better one: the error of
  the constant-doublet method is first order in the panel size everywhere, not only
  at the rim, and the cosine law's coarser centre costs more than its fine rim gains
  (M33 +4.4 % with 12 uniform rings, 916 panels; +6.9 % with 12 cosine rings, 1405);
* :func:`refine_sheet`, :func:`subdivide_sheet` -- longest-edge bisection to a panel size,
  and nested midpoint refinement (the sheet unchanged);
* :func:`thicken` -- the closed plate of a given thickness whose mid-surface is a flat sheet;
* :func:`mid_surface` -- the mid-surface of a closed, flat plate of uniform thickness
  (its faces on one side moved to the middle plane), for a closed thin plate that a
  closed-body BEM does not resolve until its panels are smaller than its thickness.

Depends on: numpy, scipy (Delaunay), trimesh (mesh files), hulls.mesh, hulls.adapt, hulls.refine.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .adapt import THIN_FRACTION, bisect_faces
from .mesh import Hull, MeshError, validate_hull
from .refine import subdivide

__all__ = ["MidSurface", "Sheet", "disk_sheet", "load_sheet", "mid_surface", "rectangle_sheet", "refine_sheet", "subdivide_sheet",
           "thicken", "validate_sheet"]

#: Spacings of :func:`disk_sheet` and :func:`rectangle_sheet`.
GRADINGS = ("cosine", "uniform")


@dataclass(frozen=True)
class Sheet:
    """An open, oriented, manifold triangle mesh of zero thickness (validated by :func:`validate_sheet`).

    Attributes
    ----------
    vertices : (n, 3) float64, m, body axes (read-only).
    faces : (m, 3) int64 0-based vertex indices (read-only); the right-handed normal names the "+" side.
    name : a label for tables and files.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "sheet"

    @property
    def n_panels(self) -> int:
        return int(self.faces.shape[0])

    @property
    def area(self) -> float:
        """One-sided area, m^2."""
        tri = self.vertices[self.faces]
        return float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())

    @property
    def length_scale(self) -> float:
        """Bounding-box diagonal, m."""
        return float(np.linalg.norm(np.ptp(self.vertices, axis=0)))

    def rim(self) -> np.ndarray:
        """End points (k, 2, 3) of the boundary edges (those in one face), m."""
        edges, count = _edge_counts(self.faces)
        return self.vertices[edges[count == 1]]


def _edge_counts(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0, return_counts=True)


def validate_sheet(vertices, faces, name: str = "sheet") -> Sheet:
    """A :class:`Sheet` from ``vertices`` (n, 3) in m and ``faces`` (m, 3) int, or :class:`MeshError` naming the fix.

    Checks: shapes, finite coordinates, indices in range, no zero-area face, every edge in one
    or two faces (manifold), every interior edge run in opposite directions by its two faces
    (consistently oriented), at least one boundary edge (an open sheet: a closed surface is a
    body, for :func:`bem.added_mass`). Unused vertices are dropped; nothing else is changed.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise MeshError(f"Sheet vertices must have shape (n, 3) with n >= 3, in m; got {v.shape}.")
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] < 1:
        raise MeshError(f"Sheet faces must have shape (m, 3) (triangles; split quads first); got {f.shape}.")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or not np.all(np.equal(np.mod(f, 1), 0)):
            raise MeshError("Sheet faces must hold integer vertex indices.")
    f = f.astype(np.int64)
    if not np.all(np.isfinite(v)):
        raise MeshError("Sheet vertices hold NaN or inf coordinates; fix the mesh file or the generator.")
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(f"Sheet faces index vertices outside 0..{len(v) - 1} (got {f.min()}..{f.max()}); faces must be "
                        "0-based indices into the vertices.")
    used, f = np.unique(f, return_inverse=True)
    f = f.reshape(-1, 3)
    v = v[used]
    scale = float(np.linalg.norm(np.ptp(v, axis=0)))
    twice = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    bad = np.flatnonzero(twice <= 1e-12 * scale ** 2)
    if bad.size:
        raise MeshError(f"{name!r}: {bad.size} degenerate (zero-area) faces, e.g. {bad[:5].tolist()}; remove them "
                        "(trimesh: mesh.update_faces(mesh.nondegenerate_faces()); mesh.merge_vertices()).")
    edges, count = _edge_counts(f)
    if count.max() > 2:
        raise MeshError(f"{name!r} is not manifold: {(count > 2).sum()} edges are shared by more than two faces "
                        f"(e.g. between vertices {edges[count > 2][0].tolist()}); a sheet is one surface: split "
                        "a T-junction of fins into separate sheets that do not share an edge.")
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    _, directed_count = np.unique(directed, axis=0, return_counts=True)
    if directed_count.max() > 1:
        raise MeshError(f"{name!r} is not consistently oriented: {(directed_count > 1).sum()} interior edges are run "
                        "in the same direction by both their faces (or the sheet is non-orientable, like a Moebius "
                        "strip); fix the winding (trimesh: trimesh.repair.fix_winding(mesh)).")
    if not (count == 1).any():
        raise MeshError(f"{name!r} is a closed surface (no boundary edge), not an open sheet: solve a closed body "
                        "with bem.added_mass (kbem added-mass MESH); a thin closed plate can be reduced to its "
                        "mid-surface with hulls.sheets.mid_surface (kbem added-mass --thin-sheet MESH).")
    v.setflags(write=False)
    f.setflags(write=False)
    return Sheet(vertices=v, faces=f, name=name)


def load_sheet(path, name: str | None = None, scale: float | None = None) -> Sheet:
    """An open sheet from a mesh file (STL, OBJ, PLY, OFF, ... read by trimesh, coincident vertices merged).

    ``scale`` multiplies the coordinates to get metres (e.g. 0.001 for millimetres).
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise MeshError(f"No mesh file {str(path)!r}; check the path.")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise MeshError(f"Cannot read {str(path)!r} as a triangle mesh ({exc}); export it as STL, OBJ or PLY.") from exc
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if scale is not None:
        if not (np.isfinite(scale) and scale > 0):
            raise MeshError(f"scale must be a positive factor (0.001 for millimetres), got {scale!r}.")
        vertices = vertices * float(scale)
    return validate_sheet(vertices, np.asarray(mesh.faces), name=name or path.stem)


def _check_count(value, what: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise MeshError(f"{what} must be an integer >= {low}, got {value!r}.")
    return int(value)


def _check_length(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not (np.isfinite(value) and value > 0):
        raise MeshError(f"{what} must be a positive length in m, got {value!r}.")
    return float(value)


def _spacing(n: int, grading: str) -> np.ndarray:
    """n + 1 stations on [0, 1]: uniform, or cosine-clustered at 1 (``sin(pi s / 2)``)."""
    if grading not in GRADINGS:
        raise MeshError(f"grading must be one of {', '.join(map(repr, GRADINGS))}, got {grading!r}.")
    s = np.arange(n + 1) / n
    return np.sin(0.5 * np.pi * s) if grading == "cosine" else s


def disk_sheet(radius: float = 0.5, rings: int = 12, grading: str = "uniform", max_aspect: float = 3.0) -> Sheet:
    """A flat disk of ``radius`` (m) in the plane z = 0, centred at the origin, normal +z.

    ``rings`` concentric rings of vertices at radii ``radius * k / rings`` ("uniform", the
    default) or ``radius * sin(pi k / (2 rings))`` ("cosine": spacing ~ 1/rings^2 at the rim,
    where the potential jump of a broadside disk is ``(4/pi) sqrt(a^2 - r^2)``; less accurate
    for the same panel count, see the module docstring). Each ring has at least 6
    vertices and a tangential spacing at most ``max_aspect`` times its radial spacing (and at
    most the largest radial spacing), rotated half a step from its neighbour; the points are
    joined by a Delaunay triangulation (convex: the outer ring is the boundary).
    """
    from scipy.spatial import Delaunay

    a = _check_length(radius, "disk_sheet: radius")
    k = _check_count(rings, "disk_sheet: rings", 2)
    if not (np.isfinite(max_aspect) and max_aspect >= 1.0):
        raise MeshError(f"disk_sheet: max_aspect must be a number >= 1, got {max_aspect!r}.")
    r = a * _spacing(k, grading)
    dr = np.diff(r)
    points = [np.zeros((1, 2))]
    for i in range(1, k + 1):
        step = min(max_aspect * min(dr[i - 1], dr[i] if i < k else dr[i - 1]), dr.max())
        n = max(6, int(np.ceil(2.0 * np.pi * r[i] / step)))
        theta = 2.0 * np.pi * (np.arange(n) + 0.5 * (i % 2)) / n
        points.append(r[i] * np.column_stack([np.cos(theta), np.sin(theta)]))
    xy = np.vstack(points)
    faces = Delaunay(xy).simplices.astype(np.int64)
    tri = xy[faces]
    cross = (tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1]) \
        - (tri[:, 1, 1] - tri[:, 0, 1]) * (tri[:, 2, 0] - tri[:, 0, 0])
    faces[cross < 0] = faces[cross < 0][:, ::-1]
    return validate_sheet(np.column_stack([xy, np.zeros(len(xy))]), faces, name=f"disk_r{a:g}_{k}rings_{grading}")


def rectangle_sheet(lx: float = 1.0, ly: float = 1.0, n: int = 16, grading: str = "uniform") -> Sheet:
    """A flat ``lx`` x ``ly`` (m) rectangle in the plane z = 0, centred at the origin, normal +z.

    ``n`` (even) cells along each side, uniform or ("cosine") lines at ``sin(pi i / n)`` of the
    half side, clustered at the edges; every cell split along alternating diagonals, so the
    mesh keeps both mirror symmetries of the rectangle.
    """
    wx = _check_length(lx, "rectangle_sheet: lx")
    wy = _check_length(ly, "rectangle_sheet: ly")
    m = _check_count(n, "rectangle_sheet: n", 2)
    if m % 2:
        raise MeshError(f"rectangle_sheet: n must be even (a mirror-symmetric mesh), got {n}.")
    s = 2.0 * _spacing(m // 2, grading)  # 0..2 clustered at 2
    line = np.concatenate([-s[::-1] / 2.0, s[1:] / 2.0])  # -1..1, clustered at both ends
    x, y = 0.5 * wx * line, 0.5 * wy * line
    X, Y = np.meshgrid(x, y, indexing="ij")
    vertices = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    i, j = i.ravel(), j.ravel()
    v00, v10, v01, v11 = i * (m + 1) + j, (i + 1) * (m + 1) + j, i * (m + 1) + j + 1, (i + 1) * (m + 1) + j + 1
    even = (i + j) % 2 == 0
    faces = np.concatenate([
        np.column_stack([v00, v10, v11])[even], np.column_stack([v00, v11, v01])[even],
        np.column_stack([v00, v10, v01])[~even], np.column_stack([v10, v11, v01])[~even],
    ])
    return validate_sheet(vertices, faces, name=f"rectangle_{wx:g}x{wy:g}_{m}_{grading}")


def subdivide_sheet(sheet: Sheet, levels: int = 1) -> Sheet:
    """``sheet`` with every panel split in four at its edge midpoints, ``levels`` times (the sheet unchanged).

    Nested refinements halve the panel size: the constant-doublet error of bem.thin_sheet,
    first order in the panel size, halves with each level.
    """
    if not isinstance(sheet, Sheet):
        raise MeshError(f"subdivide_sheet expects a hulls.sheets.Sheet, got {type(sheet).__name__}.")
    k = _check_count(levels, "subdivide_sheet: levels", 0)
    V, F = np.array(sheet.vertices), np.array(sheet.faces)
    for _ in range(k):
        V, F, _, _ = subdivide(V, F)
    return sheet if k == 0 else validate_sheet(V, F, name=f"{sheet.name}_flat{k}")


def refine_sheet(sheet: Sheet, max_edge: float) -> Sheet:
    """``sheet`` with its faces split by longest-edge bisection until no edge is longer than ``max_edge`` (m).

    Conforming (Rivara) bisection, hulls.adapt.bisect_faces: the sheet is unchanged (every new
    vertex is an edge midpoint) and long thin faces (a fan's spokes) become short ones, the
    cuts never making an angle smaller than half the smallest angle of the input.
    """
    if not isinstance(sheet, Sheet):
        raise MeshError(f"refine_sheet expects a hulls.sheets.Sheet, got {type(sheet).__name__}.")
    h = _check_length(max_edge, "refine_sheet: max_edge")
    V, F = np.array(sheet.vertices), np.array(sheet.faces)
    while True:
        tri = V[F]
        longest = np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2).max(axis=1)
        marked = longest > h
        if not marked.any():
            break
        V, F, _ = bisect_faces(V, F, marked)
    return sheet if len(F) == sheet.n_panels else validate_sheet(V, F, name=f"{sheet.name}_h{h:.3g}")


@dataclass(frozen=True)
class MidSurface:
    """The mid-surface of a closed flat plate (:func:`mid_surface`).

    Attributes
    ----------
    sheet : the faces of the plate's "+" side moved to its middle plane (a :class:`Sheet`).
    thickness : the plate's thickness, m (distance between its two faces).
    width : its smaller in-plane extent, m.
    normal : (3,) unit normal of the middle plane (the "+" side; its largest component positive), body axes.
    """

    sheet: Sheet
    thickness: float
    width: float
    normal: np.ndarray


def mid_surface(hull: Hull, thin_fraction: float = THIN_FRACTION) -> MidSurface:
    """The mid-surface of a closed, flat plate of uniform thickness (a thin box, a closed disk).

    The plate's normal is its direction of least extent (principal axes of the vertices); its
    two faces are the planes of the extreme vertices along it, a thickness t apart. Every face of
    the mesh must lie in one of them or be perpendicular to them (a square-cut rim: no bevel, no
    rounding), the "+" and "-" faces must cover the same area (to 1e-6), and t must be below ``thin_fraction`` of the plate's smaller
    in-plane extent. The "+" faces, moved by t/2 onto the middle plane, are the sheet. Anything
    else raises :class:`MeshError` saying to mesh the mid-surface and pass it as a sheet.
    """
    if not isinstance(hull, Hull):
        raise MeshError(f"mid_surface expects a hulls.Hull (load_hull), got {type(hull).__name__}.")
    if hull.n_parts > 1:
        raise MeshError(f"{hull.name!r} has {hull.n_parts} closed parts; mid_surface takes one flat plate: mesh the "
                        "mid-surfaces of the thin parts as open sheets instead.")
    V = np.asarray(hull.vertices, dtype=np.float64)
    F = np.asarray(hull.faces, dtype=np.int64)
    center = V.mean(axis=0)
    _, _, axes = np.linalg.svd(V - center, full_matrices=False)
    normal = axes[2] * np.sign(axes[2][np.argmax(np.abs(axes[2]))])  # its largest component > 0: +z for a plate in xy
    d = (V - center) @ normal
    lo, hi = float(d.min()), float(d.max())
    extent = np.ptp((V - center) @ axes[:2].T, axis=0)
    width = float(extent.min())
    t = hi - lo
    tol = 1e-6 * hull.length_scale
    not_flat = "; mesh the plate's mid-surface as an open sheet and pass that instead (kbem added-mass --thin-sheet SHEET)"
    if t > thin_fraction * width:
        raise MeshError(f"{hull.name!r} is {t:.3g} m thick for a width of {width:.3g} m: not a thin plate (thinner than "
                        f"{thin_fraction:g} of its width); solve it as a closed body with kbem added-mass --tol.")
    on_top, on_bottom = np.abs(d - hi) <= tol, np.abs(d - lo) <= tol
    tri = V[F]
    an = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    top = on_top[F].all(axis=1)
    bottom = on_bottom[F].all(axis=1)
    tilt = np.abs(an @ normal) / np.linalg.norm(an, axis=1)
    rim = ~(top | bottom)
    if np.any(tilt[rim] > 1e-6):
        raise MeshError(f"{hull.name!r} is not a flat plate with a square-cut rim: {(tilt[rim] > 1e-6).sum()} faces "
                        f"are neither on its two faces nor perpendicular to them (a bevel, a rounded rim, or not a "
                        f"plate){not_flat}.")
    area_top, area_bottom = (an[top] @ normal).sum(), -(an[bottom] @ normal).sum()
    if not (area_top > 0 and abs(area_top - area_bottom) <= 1e-6 * area_top):
        raise MeshError(f"{hull.name!r}: the plate's two faces have different areas ({area_top:.6g} and "
                        f"{area_bottom:.6g} m^2){not_flat}.")
    moved = V - np.outer(d - 0.5 * (hi + lo), normal)
    sheet = validate_sheet(moved, F[top], name=f"{hull.name}_mid")
    return MidSurface(sheet=sheet, thickness=t, width=width, normal=normal)


def _plane(sheet: Sheet) -> tuple[np.ndarray, np.ndarray]:
    """Centre and unit normal of a flat sheet's plane (the normal on the sheet's "+" side)."""
    V = np.asarray(sheet.vertices)
    center = V.mean(axis=0)
    normal = np.linalg.svd(V - center, full_matrices=False)[2][2]
    tri = V[sheet.faces]
    if np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0) @ normal < 0:
        normal = -normal
    if np.abs((V - center) @ normal).max() > 1e-9 * sheet.length_scale:
        raise MeshError(f"{sheet.name!r} is not flat (its vertices are up to {np.abs((V - center) @ normal).max():.3g} m "
                        "off their mean plane); thicken takes a flat sheet.")
    return center, normal


def thicken(sheet: Sheet, thickness: float) -> Hull:
    """The closed plate of ``thickness`` (m) whose mid-surface is the flat ``sheet``: a validated :class:`Hull`.

    The sheet moved by +t/2 along its normal is the top, by -t/2 (faces reversed) the bottom,
    and every rim edge is extruded into a side quad of four triangles around its centre (so
    the plate keeps every mirror symmetry of the sheet, panel by panel). Square-cut rim,
    outward normals.
    """
    if not isinstance(sheet, Sheet):
        raise MeshError(f"thicken expects a hulls.sheets.Sheet, got {type(sheet).__name__}.")
    t = _check_length(thickness, "thicken: thickness")
    _, normal = _plane(sheet)
    V = np.asarray(sheet.vertices)
    F = np.asarray(sheet.faces)
    n = len(V)
    directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(directed, axis=1)
    _, inverse, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    rim = directed[count[inverse.reshape(-1)] == 1]  # (k, 2): a -> b as the sheet's face runs it
    a, b = rim[:, 0], rim[:, 1]
    # each rim edge a -> b: a side quad of four triangles around its centre (the edge's midpoint
    # on the middle plane), so every mirror of the sheet is a mirror of the plate, panel by panel
    m = 2 * n + np.arange(len(rim))
    sides = np.concatenate([np.column_stack([b, a, m]), np.column_stack([a, a + n, m]),
                            np.column_stack([a + n, b + n, m]), np.column_stack([b + n, b, m])])
    vertices = np.vstack([V + 0.5 * t * normal, V - 0.5 * t * normal, 0.5 * (V[a] + V[b])])
    faces = np.concatenate([F, F[:, ::-1] + n, sides])
    return validate_hull(vertices, faces, name=f"{sheet.name}_t{t:g}")
