"""Hull geometry: loading (hulls.formats, hulls.units), validating and repairing meshes (hulls.repair),
vehicles of several parts (hulls.assembly), generators, symmetry detection.

Depends on: numpy, scipy, trimesh (pycollada for COLLADA), manifold3d (boolean union), kirchhoff.
Public geometry is ``vertices (n, 3) float64`` in m and ``faces (m, 3) int64``,
counter-clockwise seen from the fluid, so normals point out of the body.
"""

from .generators import GENERATORS, capsule, ellipsoid, generate, myring, screw_shell, sphere, spheroid
from .mesh import Hull, HullPart, MeshError, MeshQuality, MeshRepairWarning, load_hull, validate_hull
from .refine import CoarseMeshWarning, refine_smooth

__all__ = [
    "GENERATORS",
    "capsule",
    "CoarseMeshWarning",
    "ellipsoid",
    "generate",
    "Hull",
    "HullPart",
    "load_hull",
    "MeshError",
    "MeshQuality",
    "MeshRepairWarning",
    "myring",
    "refine_smooth",
    "screw_shell",
    "sphere",
    "spheroid",
    "validate_hull",
]
