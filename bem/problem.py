"""The six radiation problems of a rigid hull, built and validated once, and their solution.

Unbounded ideal fluid at rest at infinity, no free surface. For a body moving
with the twist ``Omega = (omega, v_O)`` (thesis order, body axes, about the
reference point O) the potential is ``phi = sum_i Omega_i phi_i`` with

    Laplace phi_i = 0 in the fluid,  dphi_i/dn = n_i on the hull,  phi_i -> 0 at infinity,

``n_i = (r x n)_i`` for i = 0, 1, 2 (rotations, r = x - O) and ``n_(i-3)`` for
i = 3, 4, 5 (translations), n the unit normal out of the body into the fluid
(section 2.2 of the thesis; DESIGN.md "Conventions").

:class:`RadiationProblem` is the mesh (as given), its :class:`bem.panels.Panels`
and the six Neumann columns about O; every solver (dense, symmetric,
matrix-free) takes one and returns a :class:`PotentialSolution`.

Depends on: numpy, bem.panels, bem.errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bem.errors import BemInputError, BemNumericalError
from bem.panels import Panels, neumann_data

__all__ = ["PotentialSolution", "RadiationProblem", "check_point", "check_potentials", "tensor_from_potentials"]


def check_point(point) -> np.ndarray:
    """``point`` as a (3,) float64 array of finite body coordinates in m, or :class:`BemInputError`."""
    p = np.asarray(point, dtype=np.float64) if not isinstance(point, str) else None
    if p is None or p.shape != (3,) or not np.all(np.isfinite(p)):
        raise BemInputError(f"Expected `point` as three finite body coordinates in m (or \"centroid\"), got {point!r}.")
    return p


@dataclass(frozen=True)
class RadiationProblem:
    """The six Neumann problems on one mesh about one point, validated once.

    Attributes (N panels, m, body axes)
    ----------
    vertices, faces : the mesh as given (float64 and int64 copies), m and 0-based indices.
    panels : the validated :class:`bem.panels.Panels` layout.
    point : (3,) reference point O of the rotation columns, m.
    neumann : (N, 6) ``dphi_i/dn`` at the centroids: ``(c - O) x n`` (m) and ``n``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    panels: Panels
    point: np.ndarray
    neumann: np.ndarray

    @classmethod
    def build(cls, vertices, faces, point=(0.0, 0.0, 0.0), panels: Panels | None = None) -> "RadiationProblem":
        """Validate the mesh (:meth:`bem.panels.Panels.from_mesh`) and the point, and lay out the problem.

        ``panels``, if given, must be the layout of these vertices and faces (it is not redone).
        """
        p = check_point(point)
        layout = Panels.from_mesh(vertices, faces) if panels is None else panels
        return cls(vertices=np.array(vertices, dtype=np.float64), faces=np.array(faces, dtype=np.int64),
                   panels=layout, point=p, neumann=neumann_data(layout.centroids, layout.normals, p))

    @property
    def n_panels(self) -> int:
        return self.panels.n_panels

    def about(self, point) -> "RadiationProblem":
        """The same mesh and panels about another reference point (only the Neumann columns change)."""
        p = check_point(point)
        return RadiationProblem(self.vertices, self.faces, self.panels, p,
                                neumann_data(self.panels.centroids, self.panels.normals, p))


@dataclass(frozen=True)
class PotentialSolution:
    """Surface potentials of the six radiation problems on a panel mesh.

    Attributes (N panels, body axes, lengths in m)
    ----------
    potentials : (N, 6) ``phi_i`` at the centroids, seed order (p, q, r, u, v, w);
        units of phi are m^2/s, so per unit velocity: m^2 per rad/s (columns 0-2)
        and m per m/s (columns 3-5).
    neumann : (N, 6) the boundary data ``dphi_i/dn`` they solve (m, dimensionless).
    vertices, faces : the mesh as given (validated copies), m and 0-based indices.
    geometry : the panels (centroids, unit normals out of the body, areas, ...).
    point : (3,) reference point O of the rotation columns, m.
    method : the solver actually used: "direct" (dense LU), "gmres", "direct after gmres"
        (``method="auto"`` only, when GMRES missed its tolerance), "symmetric:<group>",
        "hmatrix", "matrix-free" or "fmm".
    iterations : operator products of the Krylov solver (0 for a direct solve).
    residual : largest relative residual ``|b - A x| / |b|`` over the six columns
        (GMRES); NaN after a direct or a symmetric solve.
    time_assembly_s, time_solve_s : wall-clock seconds.
    """

    potentials: np.ndarray
    neumann: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    geometry: Panels
    point: np.ndarray
    method: str
    iterations: int
    residual: float
    time_assembly_s: float
    time_solve_s: float

    @classmethod
    def of(cls, problem: RadiationProblem, potentials: np.ndarray, **values) -> "PotentialSolution":
        """The solution of ``problem`` with these potentials; ``values`` are the remaining fields."""
        return cls(potentials=potentials, neumann=problem.neumann, vertices=problem.vertices, faces=problem.faces,
                   geometry=problem.panels, point=problem.point, **values)

    @property
    def centroids(self) -> np.ndarray:
        return self.geometry.centroids

    @property
    def normals(self) -> np.ndarray:
        return self.geometry.normals

    @property
    def areas(self) -> np.ndarray:
        return self.geometry.areas


def check_potentials(phi: np.ndarray, what: str) -> np.ndarray:
    """Raise :class:`BemNumericalError` if the potentials hold NaN/inf (``what`` names the system)."""
    if not np.all(np.isfinite(phi)):
        raise BemNumericalError(
            f"The potentials hold NaN/inf: the {what} is singular. This could be due to overlapping or "
            "degenerate panels, or a mesh that is not closed; check mesh.is_watertight, or compare with "
            "method='direct'."
        )
    return phi


def tensor_from_potentials(potentials: np.ndarray, neumann: np.ndarray, areas: np.ndarray, rho: float) -> np.ndarray:
    """``JJ[i, j] = -rho sum_k phi_i(k) n_j(k) A_k``, the panel rule for ``-rho integral phi_i n_j dS``."""
    return -rho * np.einsum("ki,kj,k->ij", potentials, neumann, areas)
