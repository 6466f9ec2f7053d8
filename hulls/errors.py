"""The errors and warnings of hull meshes, in a module of their own so every hulls module can raise them.

Depends on: kirchhoff.errors.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError

__all__ = ["MeshError", "MeshRepairWarning", "OneRigidVehicleWarning"]


class MeshError(KbemError, ValueError):
    """A hull mesh or mesh file that cannot be used; the message says how to fix it."""


class MeshRepairWarning(UserWarning):
    """An unambiguous repair was applied to a mesh while validating it."""


class OneRigidVehicleWarning(MeshRepairWarning):
    """The note that a mesh of several separate closed parts is solved as one rigid vehicle of them
    (`hulls.mesh.validate_hull`). ``note`` is the note as ``Hull.warnings`` keeps it (the warning's text is the
    mesh's label and it), so that a caller solving the parts as separate bodies drops it by category."""

    def __init__(self, message: str, note: str | None = None):
        super().__init__(message)
        self.note = message if note is None else note
