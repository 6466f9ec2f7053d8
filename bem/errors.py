"""Every error the solver raises for a user, under :class:`kirchhoff.errors.KbemError`.

Each class also keeps the builtin kind a caller may already catch (ValueError for
bad input, RuntimeError for a numerical failure, MemoryError for a plan that
does not fit), so ``except ValueError`` keeps working.

Depends on: kirchhoff.errors.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError

__all__ = [
    "BemInputError",
    "BemNumericalError",
    "GmresNotConvergedError",
    "InsufficientMemoryError",
    "OpenSurfaceError",
    "SymmetryMismatchError",
]


class BemInputError(KbemError, ValueError):
    """An argument of the solver (mesh arrays, rho, point, method, an option) that cannot be used."""


class OpenSurfaceError(BemInputError):
    """The mesh is not a closed surface with outward normals (its solid angles do not add up to 2 pi)."""


class BemNumericalError(KbemError, RuntimeError):
    """A kernel or a solve produced NaN or inf: the mesh has a problem the checks missed."""


class GmresNotConvergedError(KbemError, RuntimeError):
    """GMRES did not reach its tolerance: the mesh is probably not a closed, consistently oriented surface."""


class InsufficientMemoryError(KbemError, RuntimeError, MemoryError):
    """The solve needs more memory than is free or allowed (``max_memory``)."""


class SymmetryMismatchError(KbemError, ValueError):
    """A symmetry group was imposed on a hull that does not have it."""
