"""An error estimate on the added-mass tensor, from solves on nested refinements of the mesh.

The constant-panel BEM on a fixed surface converges, term by term, like

    A(N) = A* + C N^(-p) + ...,

with p = 1 (error ~ h^2) on a smooth body and p < 1 where the flow is singular:
a sharp edge of exterior angle 3 pi / 2 (a box) or 2 pi (a plate's rim) makes
the potential gradient blow up like r^(-1/3) or r^(-1/2) and the error fall like
N^(-1/2) or slower (measured on a box-and-plate ROV: 10173, 8474, 7557, 7249 kg
in heave over four 4x subdivisions). So the order is measured, not assumed.
Three solves on nested flat refinements of one mesh (N, 4 N, 16 N panels,
:func:`hulls.refine.refine_flat`: the polyhedron is exactly the user's) give,
per entry, the differences d1 = A1 - A0 and d2 = A2 - A1. Where they have one
sign and shrink, the observed order is p = log(|d1| / |d2|) / log 4 and the
error of the finest solve is

    e2 = Fs |d2| / (|d1| / |d2| - 1)

(Richardson with the measured order, never above the smooth-body order 1; Fs = 2,
between the safety factors of Roache's grid-convergence index, 1.25 for
three-grid studies whose observed order matches the formal one and 3 for
two-grid studies: with 1.25 the surge term of a 320-panel (2, 1, 1) spheroid on
its smooth surface slipped out of the bracket, measured 0.144 % against 0.114 %). Where they change sign or do
not shrink, the levels are not in their asymptotic range and the estimate says
so: an oscillation that settles (|d2| < |d1|) is given Fs max(|d2|, |d1| / 4^p_s), |d1| reduced at the
smooth-body order p_s = 1, or on a surface with sharp edges at the plate rim's p_s = 1/2 (OSCILLATION_ORDER_SHARP):
there a sign change is typically a fast coarse-level term of one sign crossing a slow edge term of the other, and
the slow one is what remains (an extruded NACA 0012 fin's in-plane rotation J2, levels 696, 2784, 11136 panels,
moved by +2.47 and -0.059 kg m^2; a symmetric triangulation of the same polyhedron refined to 71680 panels kept
falling at order 0.25, which puts the finest level 1.26 kg m^2 off: Fs |d1| / 4 = 1.24 left it out, 0.98x).
A difference that does not shrink (or an oscillation that grows) is given Fs |d2|.
Differences of one sign that shrink more slowly than the order MIN_ORDER = 1/4 (the
slowest singular rates of a polyhedron, 1/2 at a plate's rim and 2/3 at a box's edge,
are well above it) are pre-asymptotic too: with q = |d1| / |d2| between 1 and
4^(1/4), the bound goes linearly in q from Fs |d2| to the formula's value at order 1/4,
Fs |d2| / (4^(1/4) - 1). The formula itself grows without bound as q nears 1: the LAUV's
pitch term, levels 1920, 7680, 30720 panels, moved by 0.0046 and 0.0045 kg m^2 (order
0.02) and was estimated at 28 % where the error was 0.7 % (it moved by 0.0024 at 122880
panels); now 1.8x its error, and the box-and-plate ROV's yaw term, order 0.22 at 592,
2368, 9472 panels, 3.6x (from 4.7x). With only two affordable levels the order is
not measurable; the estimate assumes p = 1/2 with Fs = 1.25, pessimistic by 3.75x on a
smooth body, and says so, but only where the surface has no sharp edge (facets turning by
more than the crease angle): that bound holds down to order 0.42 only, and the edges of
a polyhedron give terms slower than that (an L bracket of 20 facets, two levels 80, 320
panels: its J1 and J3 converge at order 0.39-0.41 and were estimated at 0.77x and 0.63x
their error; the three-level ladders measured 0.25-0.34 on it, 0.19 on a NACA fin's
spanwise term). A surface with a sharp edge assumes MIN_ORDER = 1/4 instead, the slowest
order the three-level estimate takes (the L bracket: 1.5-4.4x, every term bracketed); with
Fs = 1.25 that brackets terms down to order 0.21, and is 9x pessimistic on a term of order 1.

The reported tensor is the finest solve's (not an extrapolation), because that
is what the estimate bounds: on bodies with exact values the estimate is then
pessimistic by about Fs where the levels are asymptotic. The Richardson value
with the measured order is kept as ``extrapolated``.

Geometry (``geometry=``): "flat" solves the polyhedron exactly as given (the
facets of a CAD box are real); "smooth" refines onto the smooth surface the
vertices sample (:func:`hulls.refine.refine_smooth`, creases kept), so each
level is a better approximation of a round hull and the ladder's estimate covers
the convergence towards the reconstructed surface (the levels differ in geometry
too). It does not cover that surface's own distance from the body the mesh
stands for, which the mesh alone sets: :func:`reconstruction_error` adds it,

    e_r = Fr sum_g |A1(g) - A1|,

the change of the level-1 tensor when the level-1 midpoints of each direction
group g (ends, sides, top/bottom) move outward by their uncertainty
(:func:`hulls.refine.reconstruction_perturbations`: the end normals' disagreement
with the chord, the quadratic arc's own error, and the would-be sagitta of a crease
under 90 degrees), Fr = 2; three extra solves of the level-1 size, made only where
the ladder has three levels or more (with two, level 1 is the finest and they would
triple the cost: the estimate then says the term is missing; the two-level estimate
assumes the pessimistic order 1/2 and bracketed all such files below). On 24 ellipsoid
mesh files (ring and icosphere meshes of 320-5120 panels of a sphere and the
(3, 1, 0.5), (6, 1, 1), (1, 1, 0.3) ellipsoids; benchmarks/bench_reconstruction.py)
the smooth ladder alone bracketed the true error in 17 (est/true down to 0.03 on a
term), the total in all 24, down to 1.14 (with Fr = 1 two slipped: 0.69, 0.98). It is
pessimistic: its worst term over the worst true error is 1.5-5.4 on ring meshes, up to
15 on icospheres stretched to (6, 1, 1), whose chord terms count curvature variation
along their long edges as uncertainty.
On a polyhedron whose creases are all 90 degrees or more (a cube) it is zero.

Depends on: numpy, hulls (split_flipped_quads, fit_panels, sharp_edges, refine_flat, refine_smooth), kirchhoff,
bem.solver.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from bem.dense import matrix_bytes, matrix_dtype
from bem.method import available_memory_bytes
from bem.thresholds import HMATRIX_BYTES_PER_PANEL, MEMORY_MARGIN
from bem.solver import AddedMassResult, SolvePlan, added_mass, solve_plan
from hulls.adapt import FittedMesh, fit_panels, refan_creased_polygons, sharp_edges, warn_thin_parts
from hulls.errors import MeshRepairWarning
from hulls.mesh import Hull, MeshError
from hulls.quads import QuadSplit, split_flipped_quads
from hulls.refine import DEFAULT_CREASE_ANGLE_DEG, reconstruction_perturbations, refine_flat, refine_smooth
from kirchhoff.errors import KbemError
from kirchhoff.inertia import SpatialInertia

__all__ = [
    "ASSUMED_ORDER",
    "ASSUMED_ORDER_SHARP",
    "DEFAULT_LEVEL_MEMORY",
    "DEFAULT_LEVEL_WORK",
    "DEFAULT_MAX_PANELS",
    "DEFAULT_TOL",
    "SAFETY_FACTOR",
    "ConvergedAddedMass",
    "ConvergenceError",
    "Level",
    "converged_added_mass",
    "estimate_from_levels",
    "reconstruction_error",
    "relative_to_blocks",
]

#: Relative tolerance of the default run: 2 % on the *estimate*, which is a bound 2-3x above the
#: true error on the validation cases (benchmarks/bench_estimate.py), so the true error is
#: typically below 1 %; finer than the rigid-body inertia and damping of a vehicle model are
#: known. At 2 % a generated 5000-panel ellipsoid stops at the requested mesh (its J terms are
#: 1 % off there, estimated 2 %); at 1 % it needs a 20k-panel level (16x the solve).
DEFAULT_TOL = 0.02
#: The largest level without symmetry: a dense 24k-panel matrix, 2.3 GB in float32 (bem.dense.GMRES_MATRIX_DTYPE;
#: 4.6 GB in float64, under the 6 GB the issue allows a default run), solved by dense GMRES in about 8 s here;
#: with 20000 a 5008-panel mesh got no estimate, its first refinement (20032 panels) being just over the budget.
DEFAULT_MAX_PANELS = 24000
#: Memory of the largest level's solve by default, bytes: that dense matrix in float64, 8 DEFAULT_MAX_PANELS^2
#: (in float32 it holds half of it, so the work budget below is the one a level without symmetry meets first). A mesh
#: that folds on a symmetry of order k holds k blocks of (N/k)^2 (bem.symmetric), so it gets levels of about
#: 24000 sqrt(k) panels in the same memory and about the same time (N^2/k kernel evaluations either way).
DEFAULT_LEVEL_MEMORY = 8 * DEFAULT_MAX_PANELS ** 2
#: Kernel evaluations (panel-pair influences) of the largest level's assembly by default: that dense
#: solve's, DEFAULT_MAX_PANELS^2 (about 8 s here). Folding on a group of order k holds k blocks of
#: (N/k)^2 at most, but assembles N^2/k influences: a hull of revolution folded on its 32 segments
#: (bem.symmetric.panel_turn_order) would fit 440k panels in the memory and take 10x the time, so the
#: work is limited too (to about 24000 sqrt(k) panels: 136k on C32, 48k on C2v).
DEFAULT_LEVEL_WORK = DEFAULT_MAX_PANELS ** 2
#: Safety factor on the Richardson error of the finest level (see the module docstring).
SAFETY_FACTOR = 2.0
#: The order (in 1/N) assumed when only two levels are affordable, on a surface without sharp edges.
ASSUMED_ORDER = 0.5
#: Safety factor of the two-level estimate: the assumed order is already the pessimistic one
#: (3.75x pessimistic on a smooth body, whose order is 1; bracketing down to order 0.5).
SAFETY_FACTOR_TWO_LEVELS = 1.25
#: Orders above this are not trusted (the smooth-body rate; faster is a cancellation): clipped.
MAX_ORDER = 1.0
#: Orders below this are pre-asymptotic (module docstring): the error is estimated at this order.
MIN_ORDER = 0.25
#: The order assumed with two levels on a surface with a sharp edge (module docstring): the slowest taken.
ASSUMED_ORDER_SHARP = MIN_ORDER
#: The order at which a settling oscillation's first difference is reduced (module docstring): the smooth-body
#: order on a surface without sharp edges, the plate rim's singular order 1/2 on one with them.
OSCILLATION_ORDER = MAX_ORDER
OSCILLATION_ORDER_SHARP = 0.5
#: Safety factor on the reconstruction's error (see the module docstring: 1 left two of 24
#: ellipsoid files unbracketed, the smallest ratio 2 gives is 1.14).
RECONSTRUCTION_SAFETY_FACTOR = 2.0
#: The panels are fitted again to a larger first level when the fitted mesh folds so much more than the
#: input that the memory allows more than this factor more panels.
REPLAN_GAIN = 1.25
#: Panel ratio between levels (each level splits every panel in four).
LEVEL_RATIO = 4
GEOMETRIES = ("flat", "smooth")


class ConvergenceError(KbemError, ValueError):
    """Bad arguments to :func:`converged_added_mass` (the message says the fix)."""


@dataclass(frozen=True)
class Level:
    """One solve of the ladder: its mesh, result and wall time (s)."""

    hull: Hull = field(repr=False)
    result: AddedMassResult = field(repr=False)
    panels: int
    time_s: float


def relative_to_blocks(matrix: np.ndarray, error: np.ndarray, rho: float) -> np.ndarray:
    """(6,) error of each diagonal term over that term (dimensionless), small terms judged by their block.

    A term below 0.1 % of its block's reference (zero by symmetry up to the discretisation,
    the sphere's J) is scaled by that reference instead: the largest diagonal term of its block,
    and for the J block at least ``M_max L^2`` with ``L^3 = M_max / rho``.
    """
    diag = np.abs(np.diag(matrix))
    m_max = diag[3:].max()
    rho = rho if rho else 1000.0
    j_ref = max(diag[:3].max(), m_max * (m_max / rho) ** (2.0 / 3.0))
    block = np.array([j_ref] * 3 + [m_max] * 3)
    scale = np.where(diag > 1e-3 * block, diag, block)
    scale = np.where(scale > 0.0, scale, 1.0)
    return np.diag(error) / scale


def estimate_from_levels(matrices, ratio: float = LEVEL_RATIO, assumed_order: float = ASSUMED_ORDER):
    """Error estimate of the last of two or three tensors on nested levels (panel ratio ``ratio``).

    With two tensors the order is not measured: ``assumed_order`` is taken (ASSUMED_ORDER, or
    ASSUMED_ORDER_SHARP for a surface with sharp edges, as :func:`converged_added_mass` chooses).
    With three, an ``assumed_order`` below ASSUMED_ORDER (a surface with sharp edges) reduces the first
    difference of a settling oscillation at OSCILLATION_ORDER_SHARP instead of OSCILLATION_ORDER.

    Returns ``(error, order, asymptotic, extrapolated)``: the (6, 6) estimate of ``|A_last -
    A*|`` (units of the matrices), the (6, 6) observed order in 1/N (NaN where not measurable),
    a (6, 6) bool that the entry's levels are in their asymptotic range (shrinking differences
    of one sign), and the (6, 6) Richardson value with the measured order (the last tensor where
    the order is not measured).
    """
    a = [np.asarray(m, dtype=float) for m in matrices]
    if len(a) not in (2, 3):
        raise ConvergenceError(f"estimate_from_levels needs two or three tensors, got {len(a)}.")
    scale = max(float(np.abs(m).max()) for m in a)
    tiny = 1e-13 * scale
    if len(a) == 2:
        d = a[1] - a[0]
        factor = ratio ** float(assumed_order) - 1.0
        error = SAFETY_FACTOR_TWO_LEVELS * np.abs(d) / factor
        return error, np.full(d.shape, np.nan), np.zeros(d.shape, dtype=bool), a[1] + d / factor
    d1, d2 = a[1] - a[0], a[2] - a[1]
    contracting = (d1 * d2 > 0.0) & (np.abs(d2) < np.abs(d1))
    q = np.where(contracting, np.abs(d1) / np.where(np.abs(d2) > 0, np.abs(d2), 1.0), np.nan)
    order = np.log(q) / math.log(ratio)
    slow = ratio ** MIN_ORDER
    q_used = np.minimum(q, ratio ** MAX_ORDER)
    steady = contracting & (q >= slow)  # one sign, shrinking at least at the slowest plausible order
    with np.errstate(invalid="ignore", divide="ignore"):
        asymptotic_error = SAFETY_FACTOR * np.abs(d2) / (q_used - 1.0)
    # not asymptotic: a sign change with shrinking differences (an oscillation settling) is
    # bounded by the last difference, or the first one reduced at the smooth-body rate (at the plate
    # rim's 1/2 on a surface with sharp edges); a difference
    # that does not shrink by the last one, Fs |d2|; between q = 1 and q = slow (one sign, shrinking
    # too slowly) the bound goes linearly in q from that to the formula's value at the slowest order,
    # Fs |d2| / (slow - 1), so that it is continuous (the formula itself has no bound as
    # q nears 1)
    sign_change = d1 * d2 < 0.0
    shrinking = np.abs(d2) < np.abs(d1)
    with np.errstate(invalid="ignore", divide="ignore"):
        q_raw = np.where(np.abs(d2) > 0, np.abs(d1) / np.where(np.abs(d2) > 0, np.abs(d2), 1.0), 0.0)
    toward_slow = np.where(sign_change, 0.0, np.clip((q_raw - 1.0) / (slow - 1.0), 0.0, 1.0))
    settle = ratio ** (OSCILLATION_ORDER_SHARP if assumed_order < ASSUMED_ORDER else OSCILLATION_ORDER)
    fallback = SAFETY_FACTOR * np.where(sign_change & shrinking, np.maximum(np.abs(d2), np.abs(d1) / settle),
                                        np.abs(d2) * (1.0 + toward_slow * (1.0 / (slow - 1.0) - 1.0)))
    error = np.where(steady, asymptotic_error, fallback)
    settled = (np.abs(d1) <= tiny) & (np.abs(d2) <= tiny)  # zero by symmetry, or converged to round-off
    error = np.where(settled, np.maximum(np.abs(d1), np.abs(d2)), error)
    asymptotic = steady | settled
    extrapolated = np.where(steady, a[2] + d2 / np.where(steady, q_used - 1.0, 1.0), a[2])
    return error, np.where(contracting, order, np.nan), asymptotic, extrapolated


@dataclass(frozen=True)
class ConvergedAddedMass:
    """The added-mass tensor of the finest level solved, with an error estimate from the ladder.

    Attributes
    ----------
    tensor : SpatialInertia of the finest level (seed order (omega, v), about ``point``; J kg m^2,
        D kg m, M kg).
    error_estimate : (6, 6) estimated ``|tensor - exact|`` per entry, units of the tensor
        (NaN where only one level was solved); with the smooth geometry of a mesh, the ladder's
        estimate plus ``reconstruction_error``.
    relative_error : (6,) estimate of each diagonal term relative to it (small terms judged by
        their block, :func:`relative_to_blocks`).
    order : (6, 6) observed convergence order in 1/N (NaN where not measured).
    asymptotic : (6, 6) bool, the entry's levels were in their asymptotic range.
    extrapolated : (6, 6) Richardson value with the measured order (information; not bounded
        by the estimate).
    levels : the solves, coarse to fine.
    geometry : "flat" (the polyhedron as given) or "smooth" (the reconstructed surface).
    fitted : what :func:`hulls.adapt.fit_panels` did (None without fitting).
    quads : what :func:`hulls.quads.split_flipped_quads` did before the fitting (None: not tried).
    tol : the relative tolerance asked for (None: no target), reached : whether the largest
        relative estimate is below it, stop_reason : why the ladder stopped, in words.
    reconstruction_error : (6, 6) the part of ``error_estimate`` for the reconstructed surface's own
        distance from the body (:func:`reconstruction_error`, units of the tensor), or None where
        there is none (the flat geometry, a ``refine`` onto the exact body, one level solved).
    reconstruction_time_s : wall time of its solves (s), 0 without it.
    reconstruction_note : why a smooth ladder of a mesh has no ``reconstruction_error`` ("" otherwise).
    refanned : what :func:`hulls.adapt.refan_creased_polygons` did before a smooth ladder ("" nothing).
    interrupted : the ladder was stopped by Ctrl-C (KeyboardInterrupt) after its first level: the result
        is that of the levels solved (a Ctrl-C during the first level is raised as usual).
    assumed_order : the order a two-level estimate assumes (ASSUMED_ORDER, or ASSUMED_ORDER_SHARP where the
        surface has sharp edges); not used with three levels.
    """

    tensor: SpatialInertia
    error_estimate: np.ndarray
    relative_error: np.ndarray
    order: np.ndarray
    asymptotic: np.ndarray
    extrapolated: np.ndarray
    levels: tuple
    geometry: str
    fitted: FittedMesh | None
    tol: float | None
    reached: bool
    stop_reason: str
    quads: QuadSplit | None = None
    reconstruction_error: np.ndarray | None = None
    reconstruction_time_s: float = 0.0
    reconstruction_note: str = ""
    refanned: str = ""
    assumed_order: float = ASSUMED_ORDER
    interrupted: bool = False

    @property
    def matrix(self) -> np.ndarray:
        return self.tensor.matrix

    @property
    def finest(self) -> Level:
        return self.levels[-1]

    @property
    def significant(self) -> np.ndarray:
        """(6,) bool: the diagonal term is above 0.1 % of its block (not zero by symmetry)."""
        diag = np.abs(np.diag(self.matrix))
        rho = self.tensor.rho if self.tensor.rho else 1000.0
        m_max = diag[3:].max()
        j_ref = max(diag[:3].max(), m_max * (m_max / rho) ** (2.0 / 3.0))
        return diag > 1e-3 * np.array([j_ref] * 3 + [m_max] * 3)

    @property
    def max_relative_error(self) -> float:
        return float(np.max(np.abs(self.relative_error)))

    def summary(self) -> str:
        """One line: the estimate, the orders, the levels and whether the tolerance was met."""
        panels = " -> ".join(str(lv.panels) for lv in self.levels)
        if len(self.levels) < 2:
            return f"no error estimate: one level solved ({panels} panels); {self.stop_reason}"
        diag_order = np.diag(self.order)
        orders = "orders " + ", ".join("-" if not np.isfinite(p) else f"{p:.2f}" for p in diag_order)
        if len(self.levels) == 2:
            orders = f"order not measured (two levels), {self.assumed_order:g} assumed" + (
                " (sharp edges)" if self.assumed_order < ASSUMED_ORDER else "")
        state = "" if np.all(np.diag(self.asymptotic)[self.significant]) or len(self.levels) == 2 else \
            "; NOT all terms in their asymptotic range"
        target = "" if self.tol is None else \
            f"; tolerance {100 * self.tol:g} % {'reached' if self.reached else 'NOT reached'}"
        why = "" if self.reached else f" ({self.stop_reason})"
        recon = ""
        if self.reconstruction_error is not None:
            part = relative_to_blocks(self.matrix, self.reconstruction_error, self.tensor.rho)
            recon = f" (of which the reconstructed surface's own error {100 * float(np.max(np.abs(part))):.3g} %)"
        elif self.reconstruction_note:
            recon = f" ({self.reconstruction_note})"
        return (f"estimated error <= {100 * self.max_relative_error:.3g} % (worst diagonal term){recon}, {self.geometry} "
                f"geometry, levels {panels} panels, {orders}{state}{target}{why}")


def converged_added_mass(hull: Hull, tol: float | None = DEFAULT_TOL, geometry: str = "flat",
                         max_panels: int | None = None, level_memory: int = DEFAULT_LEVEL_MEMORY,
                         level_work: int = DEFAULT_LEVEL_WORK,
                         fit: bool | None = None, min_levels: int = 3,
                         crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG, refine=None, solver=None,
                         **added_mass_kwargs) -> ConvergedAddedMass:
    """Added-mass tensor with an error estimate from nested refinements, refined until ``tol``.

    Parameters
    ----------
    hull : closed outward :class:`hulls.Hull`, m.
    tol : relative tolerance on every diagonal term (0.01 = 1 %), or None to solve
        ``min_levels`` levels and stop.
    geometry : "flat" (refine_flat: the polyhedron exactly as given) or "smooth" (refine_smooth:
        the smooth surface the vertices sample, creases sharper than ``crease_angle_deg`` kept).
    max_panels : no level larger than this many panels (None: only ``level_memory`` and ``level_work`` limit
        them). Given, a level beyond those two budgets of the dense or folded solve is solved by the
        hierarchical matrix instead (``method="hmatrix"``, :mod:`bem.hmatrix`: O(N log N) memory,
        ``bem.thresholds.HMATRIX_BYTES_PER_PANEL``), if it fits in ``max_memory`` (default 0.6 of the
        free memory); it takes minutes (a 190976-panel ROV level: 224 s, 8.6 GB peak).
    level_memory : no level whose solve holds more than this many bytes
        (:attr:`bem.solver.SolvePlan.memory_bytes`: 8 N^2 dense, at most 8 N^2 / k folded on a symmetry
        of order k, half of it where GMRES stores float32; with ``solver=`` the float64 dense figure), nor more than a ``max_memory`` given for the
        solves. Default 4.6 GB, a 24000-panel dense matrix in float64 (in float32, as dense GMRES stores
        it, that level holds 2.3 GB and ``level_work`` is the limit it meets).
    level_work : no level whose assembly takes more than this many kernel evaluations
        (:attr:`bem.solver.SolvePlan.kernel_evaluations`: N^2, or N^2 / k folded on a group of order k).
        Default 24000^2, the dense 24000-panel solve's (about 8 s here): about 48000 panels on C2v,
        136000 folded on the 32 segments of a hull of revolution.
    fit : split panels first (:func:`hulls.adapt.fit_panels`, flat, the geometry unchanged), with
        a budget that leaves room for ``min_levels`` levels under those limits. Default (None):
        with the flat geometry only. Flat splits of a round hull put vertices on its facets, and
        the smooth levels then pass through them: a 16-facet cylinder fitted first gained 0.21 %
        of volume towards the round body instead of 1.67 % (benchmarks/bench_geometry.py).
    min_levels : levels to solve before the tolerance is checked (3 measures the order, 2
        assumes it).
    refine : optional ``refine(hull) -> hull`` with 4x the panels, for a body whose exact surface
        is known (a generator: e.g. ``hulls.generators.refine_ellipsoid`` puts the new vertices on
        the ellipsoid); then ``geometry`` only names it and fitting is off (a split of a flat facet
        is not on the curved body).
    solver : optional ``solver(hull) -> bem.solver.AddedMassResult`` that solves every level instead
        of :func:`bem.added_mass` (e.g. beside the planes of a boundary, bem.boundaries); then
        ``added_mass_kwargs`` must be empty.
    **added_mass_kwargs : passed to :func:`bem.added_mass` for every level (rho kg/m^3, point m,
        method, symmetry (default "auto": detected on each level), progress).
    """
    if not isinstance(hull, Hull):
        raise ConvergenceError(f"converged_added_mass expects a hulls.Hull, got {type(hull).__name__}.")
    if geometry not in GEOMETRIES:
        raise ConvergenceError(f"geometry must be one of {', '.join(map(repr, GEOMETRIES))}, got {geometry!r}: "
                               "'flat' is the mesh exactly as given, 'smooth' the surface its vertices sample.")
    if tol is not None and not (isinstance(tol, (int, float)) and math.isfinite(tol) and 0.0 < tol < 1.0):
        raise ConvergenceError(f"tol must be a relative tolerance between 0 and 1 (0.01 = 1 %) or None, got {tol!r}.")
    if min_levels not in (1, 2, 3):
        raise ConvergenceError(f"min_levels must be 1, 2 or 3, got {min_levels!r}.")
    if max_panels is not None and (isinstance(max_panels, bool) or not isinstance(max_panels, (int, np.integer))
                                   or max_panels < hull.n_panels):
        raise ConvergenceError(f"max_panels must be None or an integer of at least the mesh's {hull.n_panels} "
                               f"panels, got {max_panels!r}.")
    if isinstance(level_memory, bool) or not isinstance(level_memory, (int, np.integer)) or level_memory <= 0:
        raise ConvergenceError(f"level_memory must be a positive number of bytes, got {level_memory!r}.")
    if isinstance(level_work, bool) or not isinstance(level_work, (int, np.integer)) or level_work <= 0:
        raise ConvergenceError(f"level_work must be a positive number of kernel evaluations (panel pairs), got "
                               f"{level_work!r}.")
    if solver is not None and (not callable(solver) or added_mass_kwargs):
        raise ConvergenceError("solver must be a callable Hull -> AddedMassResult, given without added_mass "
                               f"keywords (got {sorted(added_mass_kwargs)}): it sets rho, point and method itself.")
    if refine is not None and not callable(refine):
        raise ConvergenceError(f"refine must be None or a callable Hull -> Hull (4x the panels), got {refine!r}.")
    if fit is None:
        fit = geometry == "flat"
    kwargs = {"symmetry": "auto", **added_mass_kwargs}
    memory = int(level_memory) if kwargs.get("max_memory") is None else min(int(level_memory),
                                                                            int(kwargs["max_memory"]))

    plans: dict[int, tuple[Hull, SolvePlan]] = {}  # by id, the hull kept alive beside its plan
    steps = max(min_levels, 1) - 1

    def plan(h: Hull) -> SolvePlan:
        """The memory and work of h's solve, planned once per mesh (it detects the symmetry)."""
        if id(h) not in plans:
            n = h.n_panels
            plans[id(h)] = (h, SolvePlan(8 * n * n, n * n, 1) if solver is not None else solve_plan(
                h, symmetry=kwargs["symmetry"], method=kwargs.get("method", "auto")))
        return plans[id(h)][1]

    def base_budget(h: Hull) -> int:
        return _base_budget(h.n_panels, plan(h), memory, int(level_work), max_panels, steps)

    fitted = None
    quads = None
    base = hull
    if fit and refine is None:
        # flat quads split along one diagonal keep the triangles less symmetric than the vertices (a
        # CAD box): cut them at the diagonals' crossing first (the polyhedron unchanged) when that makes
        # the triangles as symmetric as the vertices; a partial gain is left to the fitting, whose
        # re-triangulation of flat polygons (end caps) the extra vertices would block
        if kwargs["symmetry"] is not None:
            quads = split_flipped_quads(hull)
            if quads.quads_split and quads.panel_order_after == quads.group_order:
                hull = quads.hull
            else:
                quads = None
        budget = base_budget(hull)
        # a mesh already at least as large as the first level may be: the fitting could split nothing (it
        # would only measure the mesh: 40 s on 20480 panels), so the mesh as given is the first level
        if budget > hull.n_panels:
            fitted, fit_warnings = _fit_quietly(hull, budget, crease_angle_deg)
            # the fitted mesh may fold more than the input (fitting re-fans a cap, a symmetric split) or less
            # (a triangulation the splits cannot keep): plan again on it, and fit again, to a larger first
            # level or to one that fits the memory
            for _ in range(2):
                planned = max(hull.n_panels, base_budget(fitted.hull))
                if fitted.hull.n_panels <= planned and (planned <= REPLAN_GAIN * budget or fitted.resolved):
                    break  # within the memory, and a larger budget would change little (or nothing: all rules met)
                budget = planned
                fitted, fit_warnings = _fit_quietly(hull, budget, crease_angle_deg)
            # the warnings of the fitting used (a plan's first fitting, replaced, warned with another budget),
            # but not its mesh's validation notes: they repeat the input's (its parts, a part dropped)
            for caught in fit_warnings:
                if not issubclass(caught.category, MeshRepairWarning):
                    warnings.warn(caught.message, caught.category, stacklevel=2)
            base = fitted.hull
        else:
            # not fitted, but a part thinner than these panels is still said, as the fitting says it
            warn_thin_parts(hull, f"the mesh's {hull.n_panels} panels are as many as the first level may have, "
                                  "so they were not split")
            base = hull
    refanned = ""
    if geometry == "smooth" and not fit and refine is None and kwargs["symmetry"] not in (None, "none"):
        # the smooth levels keep the input's triangulation: end caps fanned from a rim vertex would keep
        # every level from folding on the turns of a body of revolution
        base, refanned = refan_creased_polygons(hull, crease_angle_deg)

    def next_level(h: Hull) -> Hull:
        if refine is not None:
            return refine(h)
        return refine_flat(h) if geometry == "flat" else refine_smooth(h, crease_angle_deg=crease_angle_deg)

    compressed: set[int] = set()  # ids of the levels beyond the dense reach, solved by bem.hmatrix

    def solve(h: Hull) -> AddedMassResult:
        # symmetry "auto" is detected on every level (bem.added_mass falls back to the subgroup
        # the tensor follows where a triangulation breaks a symmetry of the vertices)
        if solver is not None:
            return solver(h)
        if id(h) not in compressed:
            return added_mass(h, **kwargs)
        result = added_mass(h, **{**kwargs, "method": "hmatrix"})
        why = (f"the ladder's level of {h.n_panels} panels is beyond the dense solve's budgets; max_panels "
               f"{max_panels} lets the hierarchical matrix solve it (bem.hmatrix)")
        return replace(result, diagnostics=replace(result.diagnostics, method_reason=why))

    # a --max-panels beyond the dense reach lets a level that the dense or folded solve cannot hold be
    # solved by the hierarchical matrix (bem.hmatrix) instead, within the memory of the machine or max_memory
    can_compress = max_panels is not None and solver is None and kwargs.get("method", "auto") == "auto"
    if kwargs.get("max_memory") is not None:
        compressed_memory = int(kwargs["max_memory"])
    else:
        free = available_memory_bytes()
        compressed_memory = int(MEMORY_MARGIN * (free if free is not None else 4 * 1024**3))

    # two levels cannot measure the order: a surface with sharp edges may converge at 1/4 (module docstring)
    try:
        sharp = len(sharp_edges(base.vertices, base.faces, crease_angle_deg)) > 0
    except MeshError:  # not two faces on every edge: no edge test, so the slower order
        sharp = True
    assumed = ASSUMED_ORDER_SHARP if sharp else ASSUMED_ORDER
    levels: list[Level] = []
    current = base
    current_plan = plan(base)
    stop = ""
    interrupted = False
    while True:
        t0 = time.perf_counter()
        try:
            result = solve(current)
        except MemoryError as exc:  # also bem.errors.InsufficientMemoryError (the solver's own plan)
            if not levels:
                raise
            # the levels solved are kept: the estimate is made from them, and the stop says why
            stop = (f"out of memory solving the next level ({current.n_panels} panels: "
                    f"{str(exc) or type(exc).__name__}); lower --max-memory or --max-panels to plan within it")
            break
        except KeyboardInterrupt:  # Ctrl-C: the levels solved are the user's, kept as above
            if not levels:
                raise
            stop = (f"interrupted (Ctrl-C) while solving the next level ({current.n_panels} panels): the estimate is "
                    f"from the {len(levels)} level{'s' if len(levels) > 1 else ''} solved before")
            interrupted = True
            break
        levels.append(Level(current, result, current.n_panels, time.perf_counter() - t0))
        estimate = _estimate(levels, assumed)
        if len(levels) >= max(min_levels, 2) and tol is not None and estimate is not None \
                and float(np.max(np.abs(relative_to_blocks(levels[-1].result.matrix, estimate[0],
                                                           levels[-1].result.rho)))) <= tol:
            stop = f"tolerance {100 * tol:g} % reached"
            break
        if tol is None and len(levels) >= min_levels:
            stop = f"{len(levels)} levels solved (no tolerance)"
            break
        nxt = current.n_panels * LEVEL_RATIO
        if max_panels is not None and nxt > max_panels:
            stop = f"panel budget: the next level would have {nxt} panels, above max_panels {int(max_panels)}"
            if len(levels) == 1:
                stop += f"; {_one_level_advice(current.n_panels, max_panels / current.n_panels)}"
            break
        # a level solved whole (not folded as planned) holds its dense matrix; the next level keeps the
        # symmetry (a 4x split is canonical), so it holds 16x what this one does (planning on the level
        # itself would detect its symmetry twice: 12 s on 82k panels)
        if not result.diagnostics.method.startswith("symmetric"):
            n = current.n_panels
            current_plan = SolvePlan(max(current_plan.memory_bytes, matrix_bytes(n)),
                                     max(current_plan.kernel_evaluations, n * n), 1, 0, matrix_dtype(n).itemsize, n)
        # the folded matrices grow like N^2, the assembly's rows like N (a 128-panel level folded on 32 turns
        # holds mostly rows: scaled as a whole by 16 per level it stopped a smooth ladder at 32768 panels,
        # "6.85 GB" for a next level that holds 0.4 GB)
        next_plan = current_plan.scaled(LEVEL_RATIO)
        need, work = next_plan.memory_bytes, next_plan.kernel_evaluations
        compressed_need = HMATRIX_BYTES_PER_PANEL * nxt
        beyond_dense = need > memory or work > level_work
        if beyond_dense and not (can_compress and compressed_need <= compressed_memory):
            if need > memory:
                stop = (f"memory budget: the next level ({nxt} panels) would hold {need / 1e9:.3g} GB, above "
                        f"{memory / 1e9:.3g} GB")
                growth = math.sqrt(memory / max(current_plan.memory_bytes, 1))
            else:
                stop = (f"work budget: the next level ({nxt} panels) would assemble {work:.3g} panel-pair "
                        f"influences, above {float(level_work):.3g} (level_work)")
                growth = math.sqrt(level_work / max(current_plan.kernel_evaluations, 1))
            if len(levels) == 1:
                stop += f"; {_one_level_advice(current.n_panels, growth)}"
            if max_panels is None and solver is None and kwargs.get("method", "auto") == "auto" \
                    and compressed_need <= compressed_memory:
                stop += (f"; --max-panels {nxt} lets the hierarchical matrix (bem.hmatrix) solve it, in about "
                         f"{compressed_need / 1e9:.2g} GB and minutes")
            break
        refined = next_level(current)
        if refined.n_panels != nxt:
            # a level that is not the 4x split of the last (its validation joined and simplified parts
            # again) would make the differences between levels meaningless: the ladder ends here
            stop = (f"the refinement of the {current.n_panels}-panel level gave {refined.n_panels} panels instead "
                    f"of {nxt}: it is not nested in it, so it cannot extend the estimate (please report the mesh)")
            break
        if beyond_dense:
            compressed.add(id(refined))
        current, current_plan = refined, next_plan
    finest = levels[-1].result
    rho = finest.rho
    if len(levels) >= 2:
        error, order, asymptotic, extrapolated = _estimate(levels, assumed)
    else:
        error = np.full((6, 6), np.nan)
        order = np.full((6, 6), np.nan)
        asymptotic = np.zeros((6, 6), dtype=bool)
        extrapolated = finest.matrix.copy()
    recon, recon_time, recon_note = None, 0.0, ""
    if geometry == "smooth" and refine is None and len(levels) == 2:
        recon_note = ("not including the reconstructed surface's own error: with two levels its three level-1 "
                      "solves would be as large as the finest")
    if geometry == "smooth" and refine is None and len(levels) >= 3 and not interrupted:
        t0 = time.perf_counter()
        recon = reconstruction_error(levels[0].hull, levels[1].result.matrix, solve, crease_angle_deg)
        recon_time = time.perf_counter() - t0
        error = error + recon
    relative = relative_to_blocks(finest.matrix, error, rho) if len(levels) >= 2 else np.full(6, np.nan)
    reached = tol is not None and len(levels) >= 2 and bool(np.all(np.abs(relative) <= tol))
    if recon is not None and tol is not None and not reached and stop.startswith("tolerance"):
        stop = (f"the ladder reached {100 * tol:g} %, but not with the reconstructed surface's own error added, "
                "which finer levels do not reduce (a finer mesh file does)")
    return ConvergedAddedMass(tensor=finest.tensor, error_estimate=error, relative_error=relative, order=order,
                              asymptotic=asymptotic, extrapolated=0.5 * (extrapolated + extrapolated.T),
                              levels=tuple(levels), geometry=geometry, fitted=fitted, tol=tol, reached=reached,
                              stop_reason=stop, quads=quads, reconstruction_error=recon, reconstruction_time_s=recon_time,
                              reconstruction_note=recon_note, refanned=refanned, assumed_order=assumed,
                              interrupted=interrupted)


def _fit_quietly(hull: Hull, budget: int, crease_angle_deg: float) -> tuple[FittedMesh, list]:
    """:func:`hulls.adapt.fit_panels` to ``budget`` panels, and the warnings it gave (recorded, not shown)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fitted = fit_panels(hull, budget, crease_angle_deg=crease_angle_deg)
    return fitted, list(caught)


def _one_level_advice(n_panels: int, growth: float) -> str:
    """What to do when only the first level (the mesh itself, ``n_panels``) fits: the limits allow levels
    up to ``growth`` times its panels, and an estimate needs two levels 4x apart (three to measure the order)."""
    largest = n_panels * growth
    three, two = int(largest) // LEVEL_RATIO ** 2, int(largest) // LEVEL_RATIO
    coarser = (f"a coarser mesh of the same body gets one (at most about {three} panels for three levels, "
               f"{two} for two; kbem added-mass --coarsen {max(three, 100)} decimates this one, hulls.decimate)"
               if two >= 1 else "a coarser mesh of the same body gets one")
    return (f"an estimate needs a second level of {LEVEL_RATIO}x the mesh's {n_panels} panels, and {coarser}; "
            "the tensor given is the plain solve of the mesh (--tol none gives it without the ladder)")


def _base_budget(n_panels: int, plan: SolvePlan, memory: int, work: int, max_panels: int | None, steps: int) -> int:
    """Panels of a first level that leave room for ``steps`` 4x refinements under the three limits.

    A mesh of ``n_panels`` whose solve is ``plan``: under nested refinement its memory and work grow
    like N^2 on the same symmetry, so the largest affordable level has ``N sqrt(memory / bytes)``
    and ``N sqrt(work / kernel_evaluations)`` panels.
    """
    largest = n_panels * min(math.sqrt(memory / max(plan.memory_bytes, 1)),
                             math.sqrt(work / max(plan.kernel_evaluations, 1)))
    if max_panels is not None:
        largest = min(largest, float(max_panels))
    return int(largest) // LEVEL_RATIO ** steps


def reconstruction_error(level0: Hull, level1_matrix, solve, crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG
                         ) -> np.ndarray:
    """(6, 6) estimate of how far the smooth surface reconstructed from ``level0`` is, in the tensor,
    from the body the mesh stands for (units of the tensor).

    ``Fr sum_g |solve(P_g) - A1|`` over the perturbed level-1 meshes P_g of
    :func:`hulls.refine.reconstruction_perturbations` (at most three solves of 4x ``level0``'s
    panels), ``level1_matrix`` A1 the (6, 6) tensor of ``refine_smooth(level0)`` and ``solve`` the
    ladder's ``Hull -> AddedMassResult``; Fr = ``RECONSTRUCTION_SAFETY_FACTOR``. Zero where no
    midpoint is uncertain (a polyhedron with flat faces and creases of 90 degrees or more).
    """
    a1 = np.asarray(level1_matrix, dtype=float)
    total = np.zeros((6, 6))
    for perturbed in reconstruction_perturbations(level0, crease_angle_deg=crease_angle_deg):
        total += np.abs(solve(perturbed).matrix - a1)
    return RECONSTRUCTION_SAFETY_FACTOR * total


def _estimate(levels, assumed_order: float = ASSUMED_ORDER):
    if len(levels) < 2:
        return None
    return estimate_from_levels([lv.result.matrix for lv in levels[-3:]], assumed_order=assumed_order)
