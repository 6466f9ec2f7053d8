"""A coarser mesh of a hull by quadric-error decimation, for meshes too fine for an error estimate.

The error estimate of ``kbem added-mass`` (bem.convergence) solves nested 4x refinements of
the mesh; a mesh file of 80k panels has no affordable refinement, so its tensor comes
without one. :func:`coarsen` makes the mesh a user would make by hand for it: the same
surface with fewer, larger triangles, by Garland and Heckbert's quadric error metric
(edge collapses that keep each collapsed vertex near the planes of the faces around it,
so flat faces stay flat and sharp edges stay sharp), through the fast-simplification
package that trimesh uses for ``simplify_quadric_decimation`` (a compiled implementation;
an edge-collapse decimator of our own would be slower and less tried).

The coarse mesh is a different polyhedron: its volume and area changes are reported
(measured on an 81920-panel (1.5, 0.5, 0.25) ellipsoid file: 5120 panels -0.085 % of
volume, 20480 panels -0.021 %), and a tensor computed from it, with its error estimate,
is that polyhedron's. The decimation's own geometric error is not in that estimate: it
is the change of volume and area reported, and a solve of the mesh as given
(``--tol none``) is the check.

Depends on: numpy, trimesh, fast_simplification, hulls.mesh.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from hulls.errors import MeshRepairWarning
from hulls.mesh import Hull, MeshError, validate_hull

__all__ = ["COARSEN_NOTE", "MIN_COARSE_PANELS", "Coarsened", "coarsen"]

#: The start of the note a coarsened hull carries in ``Hull.warnings`` (pipelines.report prints it as "coarsened").
COARSEN_NOTE = "coarsened from "
#: Fewest panels :func:`coarsen` makes: below, a closed hull of several parts or with fins loses them.
MIN_COARSE_PANELS = 100


@dataclass(frozen=True)
class Coarsened:
    """What :func:`coarsen` did.

    Attributes
    ----------
    hull : the coarse :class:`hulls.Hull` (validated; its ``warnings`` end with :attr:`message`).
    panels_before, panels_after : the panel counts.
    volume_change, area_change : relative changes of the enclosed volume and of the area (coarse / fine - 1).
    """

    hull: Hull
    panels_before: int
    panels_after: int
    volume_change: float
    area_change: float

    @property
    def message(self) -> str:
        return (f"{COARSEN_NOTE}{self.panels_before} to {self.panels_after} panels by quadric-error decimation "
                f"(--coarsen): volume {100 * self.volume_change:+.3g} %, area {100 * self.area_change:+.3g} %; the "
                "tensor and its error estimate are this coarser polyhedron's, the decimation's own error is not in "
                "the estimate (--tol none on the mesh as given checks it)")


def coarsen(hull: Hull, panels: int) -> Coarsened:
    """``hull`` decimated to about ``panels`` triangles (quadric error metric, module docstring).

    ``panels``: an integer of at least ``MIN_COARSE_PANELS``, below the hull's own count. Raises
    :class:`hulls.MeshError` naming the fix for a bad count, or where the decimated mesh is not a
    valid closed hull (a part collapsed, faces crossing): a larger count keeps more of the surface.
    The result is validated by :func:`hulls.validate_hull` (named ``<name>_coarse<panels>``); its
    volume centroid, symmetry and parts are measured again on it.
    """
    if not isinstance(hull, Hull):
        raise MeshError(f"coarsen expects a hulls.Hull (load_hull or a generator), got {type(hull).__name__}.")
    if isinstance(panels, bool) or not isinstance(panels, (int, np.integer)):
        raise MeshError(f"--coarsen takes a panel count (an integer), got {panels!r}.")
    panels = int(panels)
    if panels < MIN_COARSE_PANELS:
        raise MeshError(f"--coarsen {panels}: a coarse mesh needs at least {MIN_COARSE_PANELS} panels to keep a "
                        "hull's parts and fins; give more.")
    if panels >= hull.n_panels:
        raise MeshError(f"--coarsen {panels}: the mesh has {hull.n_panels} panels already; give fewer (the error "
                        f"estimate's first level is fitted from a coarse mesh, e.g. --coarsen {max(MIN_COARSE_PANELS, hull.n_panels // 16)}), "
                        "or drop --coarsen.")
    import trimesh

    mesh = trimesh.Trimesh(np.array(hull.vertices, dtype=np.float64), np.array(hull.faces, dtype=np.int64),
                           process=False)
    try:
        coarse = mesh.simplify_quadric_decimation(face_count=panels)
    except ImportError as exc:
        raise MeshError("--coarsen needs the fast-simplification package (pip install fast-simplification), which "
                        f"trimesh's quadric decimation calls: {exc}") from None
    name = f"{hull.name}_coarse{panels}"
    faces = np.asarray(coarse.faces, dtype=np.int64)
    # an edge collapse can leave a face with a repeated vertex: a zero-area sliver with no surface, dropped
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MeshRepairWarning)  # the input's notes, said when it was read
            result = validate_hull(coarse.vertices, faces, name=name)
    except MeshError as exc:
        raise MeshError(f"--coarsen {panels}: the decimated mesh is not a valid closed hull ({exc}); a larger panel "
                        f"count keeps more of the surface (the mesh has {hull.n_panels}).") from None
    info = Coarsened(hull=result, panels_before=hull.n_panels, panels_after=result.n_panels,
                     volume_change=result.volume / hull.volume - 1.0, area_change=result.area / hull.area - 1.0)
    kept = tuple(hull.warnings)  # how the file was read and repaired stays true of the coarse mesh
    return replace(info, hull=replace(result, warnings=kept + (info.message,)))
