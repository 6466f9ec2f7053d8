"""The front door: :func:`added_mass`, the fluid added-mass tensor of a hull, with its diagnostics.

The six radiation problems (:mod:`bem.problem`) are solved by the method
:mod:`bem.method` chooses (or the one asked for) and integrated into the fluid
tensor

    JJ_f[i, j] = -rho integral_hull phi_i n_j dS                (6 x 6, seed order, about O),

by the panel rule (``phi_i`` constant per panel times ``n_j`` at the centroid
times the area). Everything depends on O only through the Neumann columns
``(c - O) x n``, which are linear in O, so
:meth:`kirchhoff.inertia.SpatialInertia.about` (eq. 2.17) holds for the
discrete tensor to round-off; a rotated mesh gives the rotated tensor to
round-off as well. By default the symmetry group of the mesh is detected, used
to fold the problems (:mod:`bem.symmetric`) and to project the tensor onto the
structure it allows (eqs. 2.27-2.38), with the projection residual reported.

Depends on: bem.method (and through it every solver), bem.problem, hulls.symmetry, kirchhoff.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from bem.dense import GMRES_RTOL, matrix_bytes, matrix_dtype, solve_dense, solve_potentials
from bem.errors import BemInputError, GmresNotConvergedError, SymmetryMismatchError
from bem.matrix_free import MATRIX_FREE_BACKENDS, solve_matrix_free
from bem.method import solve_auto
from bem.panels import neumann_data, volume_centroid
from bem.problem import (
    PotentialSolution,
    RadiationProblem,
    check_point,
    tensor_from_potentials,
)
from bem.symmetric import MeshNotInvariantError, folded_dtype, panel_subgroup, solve_symmetric, symmetry_reduction
from bem.thresholds import DIRECT_MAX_PANELS
from hulls.symmetry import declared_symmetry, detect_symmetry_auto, subgroups
from kirchhoff.inertia import SEED_LABELS, SpatialInertia
from kirchhoff.symmetry import SymmetryGroup

__all__ = [
    "ADDED_MASS_METHODS",
    "AddedMassResult",
    "Diagnostics",
    "PotentialSolution",
    "GmresNotConvergedError",
    "added_mass",
    "added_mass_from_solution",
    "check_rho",
    "solve_memory_bytes",
    "solve_plan",
    "SolvePlan",
    "solve_potentials",
    "tensor_from_potentials",
    "neumann_data",
    "DIRECT_MAX_PANELS",
    "GMRES_RTOL",
    "SYMMETRY_RESIDUAL_MAX",
    "SymmetryMismatchError",
    "symmetrised",
    "symmetrised_auto",
    "reference_point",
]

#: Methods that ``added_mass`` accepts: the dense ones, and the symmetry-reduced, matrix-free and
#: fast-multipole solvers.
ADDED_MASS_METHODS = ("auto", "direct", "gmres", "symmetric", "hmatrix", "matrix-free", "fmm")
#: Largest projection residual accepted as discretisation error; above it the group is not the hull's.
SYMMETRY_RESIDUAL_MAX = 1e-2


@dataclass(frozen=True)
class Diagnostics:
    """How a tensor was computed and how much to trust it.

    Attributes
    ----------
    panels : number of panels N.
    method : the solver used: "direct", "gmres", "direct after gmres", "symmetric:<group>",
        "hmatrix", "matrix-free" or "fmm".
    method_reason : why (the chooser's reason, or "chosen by the user").
    iterations : operator products of the Krylov solver, 0 for a direct solve.
    residual : largest relative residual ``|b - A x| / |b|`` of the solve (NaN: direct or symmetric).
    time_assembly_s, time_solve_s : wall-clock seconds.
    asymmetry : ``max |raw - raw^T| / max |raw|`` of the raw tensor (discretisation error; 0 exactly).
    min_eigenvalue : smallest eigenvalue of the returned tensor (mixed units; >= 0 expected).
    symmetry : description of the group the tensor was projected with ("none" if not).
    projection_residual : ``|JJ - P(JJ)|_F / |JJ|_F`` of that projection (0 without one).
    """

    panels: int
    method: str
    method_reason: str
    iterations: int
    residual: float
    time_assembly_s: float
    time_solve_s: float
    asymmetry: float
    min_eigenvalue: float
    symmetry: str = "none"
    projection_residual: float = 0.0

    def lines(self) -> list[str]:
        """The labelled rows of the diagnostics table."""
        method = self.method + (f", {self.iterations} GMRES products" if self.iterations else "")
        if math.isfinite(self.residual):
            method += f", residual {self.residual:.1e}"
        out = [f"  method              {method}"]
        if self.method_reason:
            out.append(f"  why                 {self.method_reason}")
        out += [
            f"  symmetry            {self.symmetry}" + (f" (projection residual {self.projection_residual:.2e})"
                                                        if self.symmetry != "none" else ""),
            f"  raw asymmetry       {self.asymmetry:.2e} (relative, max |JJ - JJ^T| / max |JJ|)",
            f"  smallest eigenvalue {self.min_eigenvalue:.6g} (>= 0 expected)",
            f"  time                assembly {self.time_assembly_s:.3f} s, solve {self.time_solve_s:.3f} s",
        ]
        return out


def _cell(x: float, scale: float) -> str:
    return "0" if abs(x) < 1e-12 * scale else f"{x:.6g}"


@dataclass(frozen=True)
class AddedMassResult:
    """The fluid added-mass tensor of a hull from the BEM, with its diagnostics.

    Attributes
    ----------
    tensor : SpatialInertia, seed order (omega, v), about the reference point, with ``rho``:
        the symmetric part ``0.5 (JJ + JJ^T)`` of the integrated tensor, projected on the
        symmetry group when there is one (label "fluid (BEM)" or "fluid (BEM, symmetrised)").
        J in kg m^2, D in kg m, M in kg.
    raw_matrix : (6, 6) ``-rho integral phi_i n_j dS`` as integrated, before symmetrising.
    solution : the :class:`bem.problem.PotentialSolution` (potentials (N, 6), panels, Neumann data).
    diagnostics : :class:`Diagnostics` (method and why, iterations, residual, times, asymmetry,
        smallest eigenvalue, symmetry and projection residual).

    ``print(result)`` shows the labelled tensor and diagnostics. The former flat fields
    (``point``, ``rho``, ``potentials``, ``panels``, ``method``, ``asymmetry``, ...) are
    properties.
    """

    tensor: SpatialInertia
    raw_matrix: np.ndarray
    solution: PotentialSolution = field(repr=False)
    diagnostics: Diagnostics

    # -- the former flat fields
    @property
    def matrix(self) -> np.ndarray:
        """The symmetric 6x6 tensor, seed order."""
        return self.tensor.matrix

    @property
    def J(self) -> np.ndarray:
        return self.tensor.J

    @property
    def D(self) -> np.ndarray:
        return self.tensor.D

    @property
    def M(self) -> np.ndarray:
        return self.tensor.M

    @property
    def point(self) -> np.ndarray:
        """Reference point O, m, body axes."""
        return self.tensor.point

    @property
    def rho(self) -> float:
        """Fluid density, kg/m^3."""
        return float(self.tensor.rho)

    @property
    def potentials(self) -> np.ndarray:
        """(N, 6) surface potentials per unit Omega_i (m^2 per rad/s, m per m/s)."""
        return self.solution.potentials

    panels = property(lambda self: self.diagnostics.panels, doc="Number of panels N.")
    method = property(lambda self: self.diagnostics.method, doc="The solver used.")
    method_reason = property(lambda self: self.diagnostics.method_reason, doc="Why that solver.")
    iterations = property(lambda self: self.diagnostics.iterations, doc="Krylov products (0: direct).")
    asymmetry = property(lambda self: self.diagnostics.asymmetry, doc="Relative asymmetry of the raw tensor.")
    min_eigenvalue = property(lambda self: self.diagnostics.min_eigenvalue, doc="Smallest eigenvalue of tensor.")
    time_assembly_s = property(lambda self: self.diagnostics.time_assembly_s, doc="Assembly wall time, s.")
    time_solve_s = property(lambda self: self.diagnostics.time_solve_s, doc="Solve wall time, s.")
    symmetry = property(lambda self: self.diagnostics.symmetry, doc="The projection group ('none': none).")
    projection_residual = property(lambda self: self.diagnostics.projection_residual,
                                   doc="Relative residual of the symmetry projection.")

    # -- reading it
    def __str__(self) -> str:
        m = self.tensor.matrix
        scale = float(np.abs(m).max()) or 1.0
        cells = [[_cell(x, scale) for x in row] for row in m]
        width = max(len(c) for row in cells for c in row)
        point = "(" + ", ".join(f"{x:.6g}" for x in self.point + 0.0) + ") m"
        lines = [
            f"added-mass tensor, {self.tensor.label}: {self.panels} panels, rho = {self.rho:g} kg/m^3, "
            f"about {point}, body axes",
            "seed order (p, q, r, u, v, w) = (rotations in rad/s, translations in m/s): [[J, D], [D^T, M]]; "
            "J kg m^2, D kg m, M kg",
            "     " + " ".join(f"{lab:>{width}}" for lab in SEED_LABELS),
            *[f"  {lab}  " + " ".join(f"{c:>{width}}" for c in row) for lab, row in zip(SEED_LABELS, cells)],
            "diagnostics",
            *self.diagnostics.lines(),
        ]
        return "\n".join(lines)

    def __repr__(self) -> str:
        diag = np.diag(self.tensor.matrix)
        return (f"AddedMassResult({self.panels} panels, {self.method}, rho={self.rho:g}, "
                f"diag(J)={np.array2string(diag[:3], precision=4)}, diag(M)={np.array2string(diag[3:], precision=4)})")

    def _repr_pretty_(self, printer, cycle) -> None:
        printer.text(repr(self) if cycle else str(self))

    def solution_arrays(self, hull=None) -> dict[str, np.ndarray]:
        """Plain arrays of the solution, e.g. for an NPZ file (SI units, seed order).

        Keys: vertices (n, 3) m, faces (m, 3), centroids, normals (N, 3), areas (N,) m^2,
        potentials and neumann (N, 6), point (3,) m, rho () kg/m^3, matrix and
        raw_matrix (6, 6). With ``hull`` (a hulls.Hull) its vertices and faces are
        written instead of the solver's copies; it must be the mesh that was solved.
        """
        sol = self.solution
        vertices, faces = sol.vertices, sol.faces
        if hull is not None:
            vertices, faces = np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)
            if faces.shape != sol.faces.shape or not np.array_equal(faces, sol.faces) \
                    or not np.allclose(vertices, sol.vertices, rtol=0, atol=1e-12 * sol.geometry.size):
                raise BemInputError("solution_arrays(hull): this hull is not the mesh that was solved; "
                                    "pass the same hull or none.")
        return {
            "vertices": vertices, "faces": faces,
            "centroids": sol.geometry.centroids, "normals": sol.geometry.normals, "areas": sol.geometry.areas,
            "potentials": self.potentials, "neumann": sol.neumann,
            "point": self.point, "rho": np.array(self.rho),
            "matrix": self.matrix, "raw_matrix": self.raw_matrix,
        }


def check_rho(rho) -> float:
    """``rho`` as a float, or :class:`BemInputError` if it is not a positive finite density in kg/m^3."""
    if isinstance(rho, bool) or not isinstance(rho, (int, float, np.floating, np.integer)) \
            or not (math.isfinite(rho) and rho > 0):
        raise BemInputError(f"rho must be a positive finite density in kg/m^3 (sea water 1025, fresh water 1000), "
                            f"got {rho!r}.")
    return float(rho)


def reference_point(point, vertices, faces, centroid=None) -> np.ndarray:
    """The reference point O (3,) in m: ``point`` as three coordinates, or "centroid" for the volume
    centroid of the closed mesh (``centroid`` if already known, e.g. a Hull's)."""
    if isinstance(point, str):
        if point != "centroid":
            raise BemInputError(f"point must be three coordinates in m or the string \"centroid\", got {point!r}.")
        return np.asarray(centroid if centroid is not None else volume_centroid(vertices, faces), dtype=float)
    return check_point(point)


def _mesh_of(hull_or_mesh):
    """(vertices, faces, volume_centroid or None) from a hulls.Hull or a (vertices, faces) pair."""
    if hasattr(hull_or_mesh, "vertices") and hasattr(hull_or_mesh, "faces"):
        return hull_or_mesh.vertices, hull_or_mesh.faces, getattr(hull_or_mesh, "volume_centroid", None)
    if isinstance(hull_or_mesh, (tuple, list)) and len(hull_or_mesh) == 2:
        return hull_or_mesh[0], hull_or_mesh[1], None
    raise TypeError(
        f"Expected a hulls.Hull or a (vertices, faces) pair, got {type(hull_or_mesh).__name__}; "
        "load a mesh file with hulls.load_hull(path)."
    )


def _symmetry_group(symmetry, vertices, faces) -> SymmetryGroup | None:
    """None, a SymmetryGroup given by the user, or the group detected on the mesh for "auto"."""
    if symmetry is None or (isinstance(symmetry, str) and symmetry == "none"):
        return None
    if isinstance(symmetry, str):
        return detect_symmetry_auto(vertices, faces)[0] if symmetry == "auto" else declared_symmetry(symmetry)
    if not isinstance(symmetry, SymmetryGroup):
        raise BemInputError(f"symmetry must be 'auto', 'none', None, a declaration like 'xy,xz' or a "
                            f"kirchhoff.symmetry.SymmetryGroup; got {type(symmetry).__name__}.")
    return symmetry


def _solve_group(problem: RadiationProblem, symmetry, group: SymmetryGroup | None):
    """(group, detect) for :func:`bem.method.solve_auto` under ``method="auto"``.

    With ``symmetry="auto"`` the solve folds on the part of the detected group that maps the
    panels onto each other (:func:`bem.symmetric.panel_subgroup`): a triangulation less symmetric
    than its vertices still folds on what it keeps, instead of being solved whole. A declared
    group is used as given (the solver says so if the panels do not follow it); "none" lets the
    solver detect the panel symmetry itself, None forbids it.
    """
    if isinstance(symmetry, str) and symmetry == "auto" and group is not None:
        kept = panel_subgroup(problem.panels, group)
        return (kept, False) if kept.order >= 2 else (None, False)
    return group, symmetry is not None


@dataclass(frozen=True)
class SolvePlan:
    """What the solve of :func:`added_mass` will hold and compute, planned before it runs.

    memory_bytes : the matrices it holds (the peak, besides O(N) arrays): the folded blocks
        (:meth:`bem.symmetric.SymmetryReduction.memory_bytes`), or the dense matrix (:func:`bem.dense.matrix_bytes`:
        ``8 N^2``, ``4 N^2`` in float32).
    kernel_evaluations : panel-pair influences it assembles, ``N^2 / |G|`` folded on a group of
        order |G| (the rows of one representative per orbit, against all N panels), ``N^2`` whole;
        the assembly is most of the time of a large solve (about 8 s for 24000^2 here).
    group_order : order of the group it folds on (1: solved whole).
    linear_bytes : the part of ``memory_bytes`` that grows like N, not N^2 (the assembly's rows of a
        folded solve; 0 solved whole): on a refinement with r times the panels on the same group the
        solve holds about ``r^2 (memory_bytes - linear_bytes) + r linear_bytes`` (:meth:`scaled`).
    entry_bytes : bytes of a stored real entry, 8 or 4 (float32 where GMRES solves 4000 rows or more:
        :data:`bem.dense.GMRES_MATRIX_DTYPE`), and largest_rows the rows of the largest matrix (0: not
        known; then :meth:`scaled` keeps the entry size); method the dense method ("auto", "direct", "gmres").
    """

    memory_bytes: int
    kernel_evaluations: int
    group_order: int
    linear_bytes: int = 0
    entry_bytes: int = 8
    largest_rows: int = 0
    method: str = "auto"

    def scaled(self, ratio: int) -> "SolvePlan":
        """The plan of a mesh with ``ratio`` times the panels, folding on the same group: the matrices ``ratio^2``
        times as many entries, stored in float32 once their largest has 4000 rows (a 2984-panel level folded on
        C2v holds float64 blocks of 746 rows; its second 4x refinement, blocks of 11936, float32)."""
        rows = ratio * self.largest_rows
        entry = self.entry_bytes
        if rows:
            entry = (matrix_dtype(rows, self.method) if self.group_order == 1 else folded_dtype([rows])).itemsize
        quadratic = (self.memory_bytes - self.linear_bytes) * entry // self.entry_bytes
        return SolvePlan(ratio * ratio * quadratic + ratio * self.linear_bytes, ratio * ratio * self.kernel_evaluations,
                         self.group_order, ratio * self.linear_bytes, entry, rows, self.method)


def solve_plan(hull_or_vertices_faces, symmetry="auto", method: str = "auto") -> SolvePlan:
    """The :class:`SolvePlan` of ``added_mass(hull, symmetry=symmetry, method=method)``.

    Folded when ``method`` is "auto" or "symmetric" and the panels fold on the symmetry
    ``added_mass`` would use; else dense (also for "matrix-free"/"fmm", which hold less: an upper
    bound). For planning a ladder of refinements (:mod:`bem.convergence`) before solving them.
    """
    vertices, faces, _ = _mesh_of(hull_or_vertices_faces)
    n = len(faces)
    dense = method if method in ("direct", "gmres") else "auto"
    whole = SolvePlan(matrix_bytes(n, dense), n * n, 1, 0, matrix_dtype(n, dense).itemsize, n, dense)
    if method not in ("auto", "symmetric"):
        return whole
    group = _symmetry_group(symmetry, vertices, faces)
    problem = RadiationProblem.build(vertices, faces)
    solve_group, detect = _solve_group(problem, symmetry, group)
    if solve_group is None and not detect:
        return whole
    try:
        reduction = symmetry_reduction(problem.panels, solve_group, vertices, faces)
    except MeshNotInvariantError:
        return whole
    order = reduction.group.order
    if order < 2:
        return whole
    if reduction.memory_bytes() >= whole.memory_bytes:
        return SolvePlan(whole.memory_bytes, -(-n * n // order), order, 0, whole.entry_bytes, n, dense)
    sizes = reduction.problem_sizes
    return SolvePlan(reduction.memory_bytes(), -(-n * n // order), order, reduction.row_bytes(),
                     folded_dtype(sizes).itemsize, int(max(sizes)))


def solve_memory_bytes(hull_or_vertices_faces, symmetry="auto", method: str = "auto") -> int:
    """Bytes of the matrices the solve of :func:`added_mass` holds (:attr:`SolvePlan.memory_bytes`)."""
    return solve_plan(hull_or_vertices_faces, symmetry, method).memory_bytes


def added_mass(hull_or_vertices_faces, rho: float = 1025.0, point=(0.0, 0.0, 0.0), method: str = "auto",
               progress: bool = False, symmetry="auto", max_memory: int | None = None) -> AddedMassResult:
    """The 6x6 fluid added-mass tensor of a rigid hull in an unbounded ideal fluid.

    Parameters
    ----------
    hull_or_vertices_faces : a ``hulls.Hull`` or a ``(vertices (n, 3) m, faces (m, 3) int)`` pair;
        closed, outward (counter-clockwise seen from outside) triangles, body axes.
    rho : fluid density in kg/m^3 (> 0; sea water 1025, fresh water 1000).
    point : reference point O in m, body axes, as three numbers, or "centroid" for the
        centroid of the enclosed volume.
    method : "auto" (chosen by :func:`bem.method.choose_method` from the panel count, the
        symmetry of the mesh and the free memory; the reason is in ``diagnostics.method_reason``),
        "direct" (dense LU), "gmres" (dense GMRES), "symmetric" (solved on the fundamental part
        of a mirror/rotation-symmetric mesh), "hmatrix" (the far field compressed, bem.hmatrix: O(N log N)
        memory), "matrix-free" or "fmm" (O(N) memory; all three GMRES on bem.matrix_free's operator).
    progress : tqdm bar for the assembly.
    symmetry : "auto" (default: the group detected on the mesh,
        :func:`hulls.symmetry.detect_symmetry`, folds the problems and projects the tensor),
        "none" (no projection; ``method="auto"`` may still fold on the panel symmetry it
        detects), None (neither: the full solve, no detection), a declaration such as "xy,xz"
        or "c3:x" (:func:`hulls.symmetry.declared_symmetry`), or a
        :class:`kirchhoff.symmetry.SymmetryGroup`. With a group of order >= 2 the returned
        tensor is projected onto the structure it allows (eqs. 2.27-2.38) and the residual of
        that projection is reported; ``raw_matrix`` keeps the tensor as integrated.
    max_memory : a memory budget in bytes that ``method="auto"`` keeps to (e.g. a batch
        worker's share); None: a fraction of the free memory only.

    Returns
    -------
    AddedMassResult; ``result.tensor`` is the fluid tensor JJ_f = [[J, D], [D^T, M]] in the
    seed order (omega, v) about ``point``; ``print(result)`` shows it with its diagnostics.
    """
    rho = check_rho(rho)
    if method not in ADDED_MASS_METHODS:
        raise BemInputError(f"Unknown method {method!r}; expected one of {', '.join(map(repr, ADDED_MASS_METHODS))} "
                            "(auto picks from the panel count, the symmetry and the free memory).")
    if symmetry is None and method == "symmetric":
        raise BemInputError("method='symmetric' folds the problems on a symmetry of the mesh, and symmetry=None asks "
                            "for the full solve without one: pass symmetry='auto' (detected), 'none' (folded on the "
                            "panels' own symmetry, no projection) or a group, or another method.")
    vertices, faces, centroid = _mesh_of(hull_or_vertices_faces)
    p = reference_point(point, vertices, faces, centroid)
    group = _symmetry_group(symmetry, vertices, faces)
    if group is not None and group.order < 2:
        group = None
    problem = RadiationProblem.build(vertices, faces, p)
    if method == "auto":
        solve_group, detect = _solve_group(problem, symmetry, group)
        sol, choice = solve_auto(problem, progress=progress, group=solve_group, detect=detect, max_memory=max_memory)
        reason = choice.reason
    else:
        reason = "chosen by the user"
        if method == "symmetric":
            sol = solve_symmetric(problem, group=group, progress=progress)
        elif method in MATRIX_FREE_BACKENDS:
            sol = solve_matrix_free(problem, backend=MATRIX_FREE_BACKENDS[method], progress=progress)
        else:
            sol = solve_dense(problem, method=method, progress=progress)
    result = added_mass_from_solution(sol, rho, method_reason=reason)
    if isinstance(symmetry, str) and symmetry == "auto":
        return symmetrised_auto(result, group)
    return symmetrised(result, group) if group is not None else result


def symmetrised(result: AddedMassResult, group: SymmetryGroup) -> AddedMassResult:
    """The result with its tensor projected onto the structure the symmetry group allows.

    The projection is the group average of eq. 2.19 (kirchhoff.symmetry), taken
    about the group's centre and moved back to the result's point (eq. 2.17), so
    any reference point works. ``projection_residual`` is
    ``|JJ - P(JJ)|_F / |JJ|_F`` of the symmetric BEM tensor: the part that the
    symmetry forbids, i.e. discretisation error of a symmetric hull.
    Raises :class:`bem.errors.SymmetryMismatchError` above ``SYMMETRY_RESIDUAL_MAX``.
    """
    raw_tensor = result.tensor
    projected = group.project(raw_tensor, via_center=True)
    residual = float(np.linalg.norm(raw_tensor.matrix - projected.matrix) / (np.linalg.norm(raw_tensor.matrix) or 1.0))
    if residual > SYMMETRY_RESIDUAL_MAX:
        raise SymmetryMismatchError(
            f"The BEM tensor is far from the structure that {group.description} allows: projection residual "
            f"{residual:.3g} (at most {SYMMETRY_RESIDUAL_MAX:g} for discretisation error). The hull does not have "
            "this symmetry; use symmetry 'auto' (detected on the mesh) or 'none', or declare the right group."
        )
    tensor = SpatialInertia(projected.matrix, raw_tensor.point, raw_tensor.rho, "fluid (BEM, symmetrised)")
    diagnostics = replace(result.diagnostics, symmetry=group.description, projection_residual=residual,
                          min_eigenvalue=float(tensor.eigenvalues()[0]))
    return replace(result, tensor=tensor, diagnostics=diagnostics)


def symmetrised_auto(result: AddedMassResult, group: SymmetryGroup | None) -> AddedMassResult:
    """:func:`symmetrised` for ``symmetry="auto"``: the largest group the tensor follows; never raises.

    The detected ``group`` (of the mesh's vertices) is tried first, then its subgroups,
    largest first (:func:`hulls.symmetry.subgroups`), and finally none: a triangulation less
    symmetric than its vertices (quads split along one diagonal) leaves the BEM tensor
    further than ``SYMMETRY_RESIDUAL_MAX`` from the structure of the full group. The
    ``symmetry`` text of the diagnostics says which group was used and why.
    """
    if group is None or group.order == 1:
        return symmetrised(result, group) if group is not None else result
    try:
        return symmetrised(result, group)
    except SymmetryMismatchError:
        raw = result.tensor
        first_residual = float(np.linalg.norm(raw.matrix - group.project(raw, via_center=True).matrix)
                               / (np.linalg.norm(raw.matrix) or 1.0))
    for candidate in subgroups(group):
        try:
            out = symmetrised(result, candidate)
        except SymmetryMismatchError:
            continue
        why = (f"{candidate.description} [the mesh's vertices have {group.name}, but the tensor is "
               f"{first_residual:.3g} from its structure (more than {SYMMETRY_RESIDUAL_MAX:g}: the triangulation "
               f"is less symmetric); {candidate.name} is the largest subgroup it follows]")
        return replace(out, diagnostics=replace(out.diagnostics, symmetry=why))
    why = (f"none [the mesh's vertices have {group.name}, but the tensor is {first_residual:.3g} from its structure "
           f"and no subgroup's is within {SYMMETRY_RESIDUAL_MAX:g}]")
    return replace(result, diagnostics=replace(result.diagnostics, symmetry=why))


def added_mass_from_solution(solution: PotentialSolution, rho: float, method_reason: str = "") -> AddedMassResult:
    """The :class:`AddedMassResult` of solved radiation problems (any solver that fills a
    :class:`bem.problem.PotentialSolution`), for a fluid of density ``rho`` (kg/m^3).

    ``JJ = -rho sum_k phi_i(k) n_j(k) A_k`` about ``solution.point``; the tensor is its
    symmetric part, the raw matrix and its asymmetry are kept as diagnostics.
    """
    rho = check_rho(rho)
    sol = solution
    p = np.asarray(sol.point, dtype=float)
    raw = tensor_from_potentials(sol.potentials, sol.neumann, sol.geometry.areas, rho)
    tensor = SpatialInertia(0.5 * (raw + raw.T), p, rho, "fluid (BEM)")
    scale = np.abs(raw).max() or 1.0
    diagnostics = Diagnostics(
        panels=sol.geometry.n_panels, method=sol.method, method_reason=method_reason, iterations=int(sol.iterations),
        residual=float(sol.residual), time_assembly_s=sol.time_assembly_s, time_solve_s=sol.time_solve_s,
        asymmetry=float(np.abs(raw - raw.T).max() / scale), min_eigenvalue=float(tensor.eigenvalues()[0]),
    )
    return AddedMassResult(tensor=tensor, raw_matrix=raw, solution=sol, diagnostics=diagnostics)
