"""The errors and warnings of hull meshes, in a module of their own so every hulls module can raise them.

Depends on: kirchhoff.errors.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError

__all__ = ["MeshError", "MeshRepairWarning"]


class MeshError(KbemError, ValueError):
    """A hull mesh or mesh file that cannot be used; the message says how to fix it."""


class MeshRepairWarning(UserWarning):
    """An unambiguous repair was applied to a mesh while validating it."""
