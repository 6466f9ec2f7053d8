"""The boundary-element solver: panels, numba kernels, operators, the six radiation problems
and the added-mass tensor.

Depends on: numpy, scipy, numba, hulls, kirchhoff.

One chain, each module one idea (nothing imports upwards):

* :mod:`bem.kernels` -- panel integrals of the Laplace Green function (numba), over a
  :class:`bem.panels.Panels` bundle;
* :mod:`bem.operators` -- the operator interface and :class:`~bem.operators.DenseOperator`;
  :mod:`bem.symmetric` (:class:`~bem.symmetric.FoldedOperator`, symmetry as a matrix type)
  and :mod:`bem.matrix_free` (:class:`~bem.matrix_free.MatrixFreeOperator`, O(N) memory);
* :mod:`bem.problem` -- the six Neumann problems, built once, and their solution;
* :mod:`bem.krylov` -- :func:`~bem.krylov.block_gmres`, the one Krylov solver;
* :mod:`bem.method` -- which solver for which mesh (thresholds in :mod:`bem.thresholds`);
* :mod:`bem.solver` -- :func:`added_mass`, the front door, and its result;
* :mod:`bem.thin_sheet` -- :func:`~bem.thin_sheet.thin_sheet_added_mass`, a zero-thickness
  sheet (a fin, a plate's mid-surface) by doublet panels.

    >>> from bem import added_mass
    >>> from hulls import generators
    >>> print(added_mass(generators.sphere(1.0, 2000)))      # doctest: +SKIP
"""

from bem.errors import (
    BemInputError,
    BemNumericalError,
    GmresNotConvergedError,
    InsufficientMemoryError,
    OpenSurfaceError,
    SymmetryMismatchError,
)
from bem.krylov import block_gmres
from bem.operators import DenseOperator, Operator, QuadratureRule
from bem.panels import PanelGeometry, Panels, neumann_data
from bem.problem import PotentialSolution, RadiationProblem
from bem.solver import (
    AddedMassResult,
    Diagnostics,
    added_mass,
    added_mass_from_solution,
    solve_potentials,
    symmetrised,
)
from bem.thin_sheet import ThinSheetResult, thin_sheet_added_mass

__all__ = [
    "AddedMassResult",
    "BemInputError",
    "BemNumericalError",
    "DenseOperator",
    "Diagnostics",
    "GmresNotConvergedError",
    "InsufficientMemoryError",
    "OpenSurfaceError",
    "Operator",
    "PanelGeometry",
    "Panels",
    "PotentialSolution",
    "QuadratureRule",
    "RadiationProblem",
    "SymmetryMismatchError",
    "ThinSheetResult",
    "added_mass",
    "added_mass_from_solution",
    "block_gmres",
    "neumann_data",
    "solve_potentials",
    "symmetrised",
    "thin_sheet_added_mass",
]
