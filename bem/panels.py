"""The panels of a closed triangle mesh, laid out once as flat float64 arrays for the kernels.

:class:`Panels` is the one bundle every kernel of :mod:`bem.kernels` takes (a
``typing.NamedTuple``, which numba passes as one argument), so a kernel says
``kernel(x, y, z, panels, j)`` instead of listing a dozen arrays. The
Neumann data of the six radiation problems (:func:`neumann_data`) and the
volume centroid are computed from the same layout.

Depends on: numpy, bem.errors.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from bem.errors import BemInputError

__all__ = ["Panels", "PanelGeometry", "STRANG_FIX_3", "mapped_mesh", "mapped_panels", "neumann_data", "panel_table", "volume_centroid"]

#: Barycentric coordinates of the symmetric 3-point degree-2 rule (Strang & Fix
#: 1973, table 4.1): each point has weight 1/3 of the area.
STRANG_FIX_3 = np.array([[2.0 / 3.0, 1.0 / 6.0, 1.0 / 6.0],
                         [1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0],
                         [1.0 / 6.0, 1.0 / 6.0, 2.0 / 3.0]])


def panel_table(tri, normals, centroids, areas, moments, radius2) -> np.ndarray:
    """The (23, N) transposed panel table of :func:`bem.kernels.far_field_row`.

    Rows: vertices v0, v1, v2 (0-8), 2 A n (9-11), centroid (12-14), area (15),
    second moments Ixx Iyy Izz Ixy Ixz Iyz (16-21), squared radius (22).
    """
    return np.ascontiguousarray(np.vstack([
        np.asarray(tri).T, (2.0 * np.asarray(areas)[:, None] * np.asarray(normals)).T,
        np.asarray(centroids).T, np.asarray(areas)[None, :], np.asarray(moments).T, np.asarray(radius2)[None, :],
    ]), dtype=np.float64)


class Panels(NamedTuple):
    """Flat-triangle panels of a mesh, as C-contiguous float64 arrays (N panels, m, body axes).

    Fields
    ------
    tri : (N, 9) vertices v0, v1, v2 of each panel, counter-clockwise seen from the fluid
    normals : (N, 3) unit normals, out of the body into the fluid
    centroids : (N, 3) collocation points
    areas : (N,) m^2
    radius2 : (N,) squared largest centroid-to-vertex distance, m^2
    edges : (N, 12) outward in-plane unit normals of edges k -> k+1 (9) and their lengths (3), m
    moments : (N, 6) second moments about the centroid (Ixx, Iyy, Izz, Ixy, Ixz, Iyz), m^4
    qpoints : (N, 9) the three Strang-Fix quadrature points of each panel
    table : (23, N) the same data transposed for the vectorised far-field pass (:func:`panel_table`)

    Build with :meth:`from_mesh` (validates); :meth:`take` reorders or selects panels, e.g.
    a mirror image for an image operator is ``Panels.from_mesh(reflected_vertices, faces[:, ::-1])``.
    """

    tri: np.ndarray
    normals: np.ndarray
    centroids: np.ndarray
    areas: np.ndarray
    radius2: np.ndarray
    edges: np.ndarray
    moments: np.ndarray
    qpoints: np.ndarray
    table: np.ndarray

    @property
    def n_panels(self) -> int:
        return int(self.areas.shape[0])

    @property
    def size(self) -> float:
        """Length scale of the mesh (bounding-box diagonal), m."""
        t = self.tri  # coordinate k of the vertices: columns k, k + 3, k + 6 (faster than a (3N, 3) reduction)
        return float(np.linalg.norm(np.array([t[:, k::3].max() - t[:, k::3].min() for k in range(3)])))

    def take(self, order: np.ndarray) -> "Panels":
        """The panels ``order`` (indices), every per-panel array reindexed: equal, bit for bit, to
        :meth:`from_mesh` of those faces (each field is computed panel by panel)."""
        return Panels(*(np.ascontiguousarray(np.take(a, order, axis=1 if name == "table" else 0))
                        for name, a in zip(self._fields, self)))

    @classmethod
    def concatenate(cls, parts) -> "Panels":
        """The panels of ``parts`` (a sequence of :class:`Panels`) one after the other, in that order."""
        parts = list(parts)
        return cls(*(np.ascontiguousarray(np.concatenate([p[k] for p in parts], axis=1 if name == "table" else 0))
                     for k, name in enumerate(cls._fields)))

    @classmethod
    def from_mesh(cls, vertices, faces) -> "Panels":
        """Validate a triangle mesh and lay it out for the kernels.

        vertices (n, 3) float in m, faces (m, 3) integer indices into vertices,
        counter-clockwise seen from outside (outward normals). The mesh is not
        modified; problems raise :class:`bem.errors.BemInputError` naming the fix.
        """
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        if v.ndim != 2 or v.shape[1] != 3:
            raise BemInputError(f"Expected `vertices` of shape (n, 3) in m, got {v.shape}.")
        if f.ndim != 2 or f.shape[1] != 3:
            raise BemInputError(f"Expected `faces` of shape (m, 3) (triangles only; split quads first), got {f.shape}.")
        if f.shape[0] < 4:
            raise BemInputError(f"A closed surface needs at least 4 triangles, got {f.shape[0]}.")
        if not np.issubdtype(f.dtype, np.integer):
            if not np.all(np.equal(np.mod(f, 1), 0)):
                raise BemInputError("`faces` must hold integer vertex indices.")
        f = f.astype(np.int64)
        if not np.all(np.isfinite(v)):
            raise BemInputError("`vertices` hold NaN or inf coordinates; fix the mesh file or the generator.")
        if f.min() < 0 or f.max() >= v.shape[0]:
            raise BemInputError(
                f"`faces` index vertices outside 0..{v.shape[0] - 1} (got {f.min()}..{f.max()}); "
                "faces must be 0-based indices into `vertices`."
            )
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cross = np.cross(p1 - p0, p2 - p0)
        twice_area = np.linalg.norm(cross, axis=1)
        scale = float(np.linalg.norm(np.array([v[:, k].max() - v[:, k].min() for k in range(3)])))
        bad = np.flatnonzero(twice_area <= 1e-12 * scale**2)
        if bad.size:
            raise BemInputError(
                f"{bad.size} degenerate (zero-area) panels, e.g. faces {bad[:5].tolist()}; remove them "
                "(e.g. trimesh: mesh.update_faces(mesh.nondegenerate_faces()); mesh.merge_vertices())."
            )
        normals = cross / twice_area[:, None]
        centroids = (p0 + p1 + p2) / 3.0
        # per-vertex and per-edge columns by plain (N, 3) arithmetic: the same values, bit for bit, as
        # (N, 3, 3) stacks with roll and einsum, at a third of the time (the fixed cost of every solve)
        d0 = p0 - centroids
        d1 = p1 - centroids
        d2 = p2 - centroids
        radius2 = np.maximum(np.maximum((d0 ** 2).sum(axis=1), (d1 ** 2).sum(axis=1)), (d2 ** 2).sum(axis=1))
        n = p0.shape[0]
        edges = np.empty((n, 12))
        for k, (a, b) in enumerate(((p0, p1), (p1, p2), (p2, p0))):  # edge k: vertex k -> k+1
            vec = b - a
            length = np.sqrt((vec * vec).sum(axis=1))
            edges[:, 3 * k:3 * k + 3] = np.cross(vec / length[:, None], normals)  # u = l x n
            edges[:, 9 + k] = length
        # integral (y - c)(y - c)^T dS = A/12 sum_k d_k d_k^T, d_k = v_k - c (the
        # edge-midpoint rule, exact for quadratics; midpoints - c = -d_k / 2).
        weight = 0.5 * twice_area / 12.0
        moments = np.empty((n, 6))
        for k, (a, b) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
            moments[:, k] = weight * (d0[:, a] * d0[:, b] + d1[:, a] * d1[:, b] + d2[:, a] * d2[:, b])
        qpoints = np.empty((n, 9))
        for q in range(3):
            qpoints[:, 3 * q:3 * q + 3] = STRANG_FIX_3[q, 0] * p0 + STRANG_FIX_3[q, 1] * p1 + STRANG_FIX_3[q, 2] * p2
        tri = np.hstack([p0, p1, p2])
        areas = 0.5 * twice_area
        return cls(
            tri=tri,
            normals=np.ascontiguousarray(normals),
            centroids=np.ascontiguousarray(centroids),
            areas=np.ascontiguousarray(areas),
            radius2=np.ascontiguousarray(radius2),
            edges=np.ascontiguousarray(edges),
            moments=np.ascontiguousarray(moments),
            qpoints=np.ascontiguousarray(qpoints),
            table=panel_table(tri, normals, centroids, areas, moments, radius2),
        )


def mapped_mesh(vertices, faces, Q, t) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) m, faces (m, 3)) of the mesh's image under the isometry ``x -> Q x + t``.

    Q (3, 3) orthogonal, t (3,) m. Same face order; a reflection (det Q < 0) reverses every
    face's winding, so the image's normals (Q n) point out of the image body, into the fluid
    (an image operator, :mod:`bem.boundaries`).
    """
    Q = np.asarray(Q, dtype=np.float64)
    v = np.asarray(vertices, dtype=np.float64) @ Q.T + np.asarray(t, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    return v, np.ascontiguousarray(f[:, ::-1] if np.linalg.det(Q) < 0 else f)


def mapped_panels(vertices, faces, Q, t) -> Panels:
    """The panels of :func:`mapped_mesh`, in the mesh's panel order."""
    return Panels.from_mesh(*mapped_mesh(vertices, faces, Q, t))


#: The former name of :class:`Panels`.
PanelGeometry = Panels


def neumann_data(centroids: np.ndarray, normals: np.ndarray, point) -> np.ndarray:
    """The six Neumann columns ``dphi_i/dn`` at the panel centroids, (N, 6).

    Columns 0-2 ``(c - O) x n`` (m, per rad/s), columns 3-5 ``n`` (per m/s),
    with c the centroids (N, 3) and n the unit normals (N, 3) in m and body
    axes, O = ``point`` (3,) in m.
    """
    r = np.asarray(centroids, dtype=np.float64) - np.asarray(point, dtype=np.float64)[None, :]
    n = np.asarray(normals, dtype=np.float64)
    return np.ascontiguousarray(np.hstack([np.cross(r, n), n]))


def volume_centroid(vertices, faces) -> np.ndarray:
    """Centroid of the enclosed volume (divergence theorem over signed tetrahedra), m."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol6 = np.einsum("ij,ij->i", a, np.cross(b, c))
    total = vol6.sum()
    if not total > 0:
        raise BemInputError(
            f"The mesh encloses a volume of {total / 6:.3g} m^3 (<= 0): its normals point inwards or it is not "
            "closed; fix the orientation (trimesh: mesh.fix_normals()) before asking for point='centroid'."
        )
    return (vol6[:, None] * (a + b + c)).sum(axis=0) / (4.0 * total)
