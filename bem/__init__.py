"""The boundary-element solver: panels, numba kernels, operators, the six
radiation problems and the added-mass tensor.

Depends on: numpy, scipy, numba, hulls, kirchhoff.

Layers: :mod:`bem.kernels` (panel integrals of the Laplace Green function,
numba) -> :mod:`bem.operators` (geometry, assembly of the exterior direct
formulation) -> :mod:`bem.solver` (the six Neumann problems, the tensor).
"""

from bem.operators import BemNumericalError, PanelGeometry, QuadratureRule
from bem.solver import (
    AddedMassResult,
    GmresNotConvergedError,
    PotentialSolution,
    added_mass,
    added_mass_from_solution,
    neumann_data,
    symmetrised,
    solve_potentials,
)

__all__ = [
    "AddedMassResult",
    "BemNumericalError",
    "GmresNotConvergedError",
    "PanelGeometry",
    "PotentialSolution",
    "QuadratureRule",
    "added_mass",
    "added_mass_from_solution",
    "neumann_data",
    "solve_potentials",
    "symmetrised",
]
