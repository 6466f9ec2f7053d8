"""Hull geometry: loading and validating meshes, generators, symmetry detection.

Depends on: numpy, trimesh, kirchhoff (for symmetry groups).
Public geometry is ``vertices (n, 3) float64`` in m and ``faces (m, 3) int64``,
counter-clockwise seen from the fluid, so normals point out of the body.
"""

from .generators import GENERATORS, capsule, ellipsoid, generate, myring, screw_shell, sphere, spheroid
from .mesh import Hull, MeshError, MeshQuality, MeshRepairWarning, load_hull, validate_hull
from .refine import CoarseMeshWarning, refine_smooth

__all__ = [
    "GENERATORS",
    "capsule",
    "CoarseMeshWarning",
    "ellipsoid",
    "generate",
    "Hull",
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
