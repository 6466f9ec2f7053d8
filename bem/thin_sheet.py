"""Added mass of a zero-thickness sheet (a disk, a plate, a fin) by a constant-doublet panel method.

A closed-body BEM resolves a plate only once its panels are smaller than its
thickness (hulls.adapt's ``ThinPartWarning``); a plate or fin thinner than about
1/20 of its width is better modelled as a lifting surface of zero thickness, as
higher-order marine codes do. The sheet S (an open, oriented triangle mesh,
:class:`hulls.sheets.Sheet`, unit normal n naming its "+" side) carries a
doublet distribution mu, and the potential in the fluid is

    phi(x) = 1/(4 pi) integral_S mu(y) n(y).(x - y) / |x - y|^3 dS_y,

whose jump across the sheet is ``[phi] = phi+ - phi- = mu`` (Katz & Plotkin,
Low-Speed Aerodynamics, 2nd ed., sec. 3.5). With mu constant on a flat panel,
phi is ``mu Omega+(x) / (4 pi)`` (Omega+ the panel's solid angle, positive on the
"+" side) and its velocity is that of a vortex ring along the panel's edges of
circulation ``-mu`` in the direction v0 -> v1 -> v2 (Katz & Plotkin sec. 10.4.2;
each straight segment by the Biot-Savart law, their eq. 10.115). Collocation at
the centroids of the Neumann condition ``dphi/dn = n_i`` (the normal velocity of
the rigid mode i, seed order (omega, v) about O: ``n_i = ((c - O) x n, n)``,
as bem.panels.neumann_data) gives one dense N x N system for the six modes.

The kinetic energy of the fluid (DESIGN.md) is ``-rho/2 integral phi dphi/dn``
over both faces; the "+" face has outward normal n, the "-" face -n, so

    JJ[i, j] = -rho integral_S [phi_i] n_j dS = -rho sum_k mu_i(k) n_j(k) A_k,

the panel rule of bem.problem.tensor_from_potentials with the jump in place of
the surface potential. Modes with no normal velocity (the in-plane motion of a
flat sheet) have mu = 0: no added mass, exactly. The tensor depends on O only
through the Neumann columns, so the shift law (eq. 2.17) holds to round-off.

The potential jump of a broadside disk is ``(4/pi) U sqrt(a^2 - r^2)``, the
velocity singular like ``d^(-1/2)`` at the rim. Measured on the disk of radius a
(benchmarks/bench_thin.py, tests/test_thin_sheet.py): the error is first order in
the panel size h, from above, M33 +0.53 h/a and J11 +0.92 h/a with uniform rings
(h = a / rings, 4 to 24 rings, 104 to 3641 panels: +12 % to +2.2 % in M33), so
the ratio of two levels that halve h is 2.0 and Richardson ``2 A(h/2) - A(h)`` is
within 0.1-0.3 %. The error is spread over the sheet, not only at the rim: rings
clustered at the rim by a cosine law are worse for the same panel count.
:func:`thin_sheet_estimate` gives the error estimate of a solve from a coarser one.

:func:`added_mass_with_sheets` couples a closed hull (the exterior direct equation of
bem.operators) with a sheet apart from it, one rigid body: validated against the closed-body
BEM of the sphere and the disk as a 4 mm plate (a second closed part), whose interaction terms
agree to 0.5-1 %, and against the far-apart limit (the sum of the two, plus an interaction
falling like c^-3). A fin attached to the hull is not supported.

Depends on: numpy, scipy (LU), numba (bem._numba_config), bem.kernels, bem.panels, bem.operators, bem.problem,
bem.solver, hulls.sheets, kirchhoff.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from numba import njit, prange

from bem._numba_config import NJIT, NJIT_PARALLEL
from bem.errors import BemInputError, BemNumericalError
from bem.kernels import solid_angle
from bem.panels import Panels, neumann_data
from bem.problem import PotentialSolution, check_point
from bem.solver import AddedMassResult, added_mass_from_solution, check_rho
from hulls.sheets import Sheet, refine_sheet, subdivide_sheet
from kirchhoff.inertia import SpatialInertia

__all__ = ["ESTIMATE_MIN_PANELS", "ESTIMATE_SAFETY", "SHEET_CLEARANCE", "added_mass_with_sheets", "source_velocity",
           "source_normal_velocity_matrix", "THIN_SHEET_METHOD", "ThinSheetEstimate", "ThinSheetResult",
           "doublet_normal_velocity_matrix", "ring_velocity", "thin_sheet_added_mass", "thin_sheet_estimate"]

#: The method name in the diagnostics.
THIN_SHEET_METHOD = "thin sheet (constant doublets, vortex rings)"
#: A target this close to the line of a segment (sine of the angle it sees the segment's ends
#: under) gets no velocity from it: on the line, off the segment, the Biot-Savart velocity is 0.
_ON_LINE = 1e-10


@njit(**NJIT)
def _segment_velocity(x, y, z, ax, ay, az, bx, by, bz):  # pragma: no cover - compiled
    """Velocity at (x, y, z) of a straight vortex segment a -> b of unit circulation (1/m).

    Biot-Savart, Katz & Plotkin eq. (10.115): ``q = (r1 x r2) / (4 pi |r1 x r2|^2) r0.(r1/|r1| - r2/|r2|)``,
    r1 = x - a, r2 = x - b, r0 = b - a; 0 on the segment's line.
    """
    r1x, r1y, r1z = x - ax, y - ay, z - az
    r2x, r2y, r2z = x - bx, y - by, z - bz
    cx = r1y * r2z - r1z * r2y
    cy = r1z * r2x - r1x * r2z
    cz = r1x * r2y - r1y * r2x
    c2 = cx * cx + cy * cy + cz * cz
    l1 = math.sqrt(r1x * r1x + r1y * r1y + r1z * r1z)
    l2 = math.sqrt(r2x * r2x + r2y * r2y + r2z * r2z)
    if c2 <= (_ON_LINE * l1 * l2) ** 2:
        return 0.0, 0.0, 0.0
    r0x, r0y, r0z = bx - ax, by - ay, bz - az
    k = ((r0x * r1x + r0y * r1y + r0z * r1z) / l1 - (r0x * r2x + r0y * r2y + r0z * r2z) / l2) / (4.0 * math.pi * c2)
    return k * cx, k * cy, k * cz


@njit(**NJIT)
def ring_velocity(x, y, z, tri, j):  # pragma: no cover - compiled
    """Velocity (1/m) at (x, y, z) of the unit-strength doublet panel j of ``tri`` (N, 9).

    A constant doublet mu = 1 on a flat triangle is a vortex ring of circulation -1 along
    v0 -> v1 -> v2 (see the module docstring), so this is minus the ring's velocity.
    """
    u = 0.0
    v = 0.0
    w = 0.0
    for e in range(3):
        a = 3 * e
        b = 3 * ((e + 1) % 3)
        du, dv, dw = _segment_velocity(x, y, z, tri[j, a], tri[j, a + 1], tri[j, a + 2],
                                       tri[j, b], tri[j, b + 1], tri[j, b + 2])
        u -= du
        v -= dv
        w -= dw
    return u, v, w


@njit(**NJIT_PARALLEL)
def doublet_normal_velocity_matrix(points, normals, tri, out):  # pragma: no cover - compiled
    """``out[i, j] = normals[i] . (velocity of the unit doublet panel j at points[i])`` (1/m).

    points, normals (M, 3), tri (N, 9) the panels' vertices, out (M, N) allocated by the caller;
    rows in parallel, each written by its own iteration.
    """
    for i in prange(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        nx = normals[i, 0]
        ny = normals[i, 1]
        nz = normals[i, 2]
        for j in range(tri.shape[0]):
            u, v, w = ring_velocity(x, y, z, tri, j)
            out[i, j] = nx * u + ny * v + nz * w


@dataclass(frozen=True)
class ThinSheetResult(AddedMassResult):
    """The added-mass tensor of a zero-thickness sheet (:func:`thin_sheet_added_mass`).

    The fields are those of :class:`bem.solver.AddedMassResult` (tensor: SpatialInertia, seed
    order (omega, v) about the reference point, J kg m^2, D kg m, M kg, with rho; raw_matrix;
    solution; diagnostics). For a sheet, ``solution.potentials`` (N, 6) holds the potential
    jump ``[phi_i] = phi+ - phi-`` across each panel (the doublet strength mu, m^2 per rad/s
    and m per m/s), ``solution.neumann`` the normal velocity of each mode at the centroids with
    the sheet's own normal (its "+" side), so ``raw_matrix = -rho sum mu_i n_j A`` as for a body.
    """

    @property
    def doublets(self) -> np.ndarray:
        """(N, 6) doublet strengths mu = [phi] per unit Omega_i, seed order."""
        return self.solution.potentials


def thin_sheet_added_mass(sheet: Sheet, rho: float = 1025.0, point=(0.0, 0.0, 0.0)) -> ThinSheetResult:
    """The 6x6 fluid added-mass tensor of a rigid zero-thickness sheet in an unbounded ideal fluid.

    Parameters
    ----------
    sheet : a :class:`hulls.sheets.Sheet` (open, manifold, oriented; hulls.sheets.validate_sheet,
        load_sheet, disk_sheet, rectangle_sheet, or mid_surface of a closed thin plate), m, body axes.
    rho : fluid density in kg/m^3 (> 0).
    point : reference point O, three coordinates in m, body axes.

    Returns
    -------
    ThinSheetResult: the symmetric part of ``-rho sum_k mu_i(k) n_j(k) A_k`` as a
    :class:`kirchhoff.inertia.SpatialInertia` (seed order (omega, v), about ``point``, label
    "fluid (thin sheet)"), the raw matrix, the doublets and the diagnostics (dense LU).
    """
    import scipy.linalg

    _require_sheet(sheet, "thin_sheet_added_mass")
    rho = check_rho(rho)
    p = check_point(point)
    if sheet.n_panels < 4:
        raise BemInputError(f"{sheet.name!r} has {sheet.n_panels} panels; a sheet needs at least 4 (refine it, "
                            "e.g. hulls.sheets.subdivide_sheet(sheet, 2)).")
    t0 = time.perf_counter()
    panels = Panels.from_mesh(sheet.vertices, sheet.faces)
    matrix = np.empty((panels.n_panels, panels.n_panels))
    doublet_normal_velocity_matrix(panels.centroids, panels.normals, panels.tri, matrix)
    if not np.all(np.isfinite(matrix)):
        raise BemNumericalError(f"The doublet matrix of {sheet.name!r} holds NaN/inf: a centroid lies on the edge "
                                "of another panel (overlapping or folded panels); check the sheet for self-"
                                "intersections.")
    neumann = neumann_data(panels.centroids, panels.normals, p)
    t1 = time.perf_counter()
    try:
        lu = scipy.linalg.lu_factor(matrix, overwrite_a=True, check_finite=False)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise BemNumericalError(f"The doublet system of {sheet.name!r} is singular ({exc}): overlapping panels, "
                                "or two sheets on top of each other.") from exc
    mu = scipy.linalg.lu_solve(lu, neumann, check_finite=False)
    if not np.all(np.isfinite(mu)):
        raise BemNumericalError(f"The doublet strengths of {sheet.name!r} hold NaN/inf: the system is singular "
                                "(overlapping panels, or two sheets on top of each other).")
    t2 = time.perf_counter()
    solution = PotentialSolution(potentials=mu, neumann=neumann, vertices=np.asarray(sheet.vertices),
                                 faces=np.asarray(sheet.faces), geometry=panels, point=p, method=THIN_SHEET_METHOD,
                                 iterations=0, residual=float("nan"), time_assembly_s=t1 - t0, time_solve_s=t2 - t1)
    # -rho sum mu_i n_j A (bem.problem.tensor_from_potentials), its symmetric part and the diagnostics
    base = added_mass_from_solution(solution, rho, method_reason="zero-thickness sheet (open mesh), dense LU")
    return ThinSheetResult(tensor=replace(base.tensor, label="fluid (thin sheet)"), raw_matrix=base.raw_matrix,
                           solution=solution, diagnostics=base.diagnostics)


#: Smallest coarse level of :func:`thin_sheet_estimate`: the sheet is subdivided until it has at
#: least this many panels (on the disk the error is first order from about 100 panels on).
ESTIMATE_MIN_PANELS = 400
#: Safety factor on ``|fine - coarse|`` (as bem.convergence's for a measured order): at first order
#: the difference equals the fine level's error, so without it the estimate would only just bracket it.
ESTIMATE_SAFETY = 2.0


@dataclass(frozen=True)
class ThinSheetEstimate:
    """The tensor of a sheet with an error estimate, from two nested solves (:func:`thin_sheet_estimate`).

    Attributes
    ----------
    fine, coarse : the two :class:`ThinSheetResult` (the fine one: every panel of the coarse
        one split in four, so the panel size halves).
    error_estimate : (6, 6) ``ESTIMATE_SAFETY |fine - coarse|``, units of the tensor: twice the
        error of the fine solve if that is first order in the panel size (measured on the disk:
        error 0.53 h / a in M33 and 0.92 h / a in J11 with h the ring spacing, the ratio of two
        levels 2.0 from 4 to 24 rings); an estimate, not a bound, on a mesh whose panels are far
        from uniform.
    extrapolated : SpatialInertia ``2 fine - coarse`` (Richardson for a first-order error,
        label "fluid (thin sheet, extrapolated)"): on the disk M33 and J11 within 0.1-0.3 % at
        400/1600 panels, where the fine solve is 3-6 % off.

    ``tensor`` is the fine solve's (the value the estimate is for), as bem.convergence does.
    """

    fine: ThinSheetResult
    coarse: ThinSheetResult
    error_estimate: np.ndarray
    extrapolated: SpatialInertia

    @property
    def tensor(self) -> SpatialInertia:
        return self.fine.tensor

    @property
    def relative_error(self) -> np.ndarray:
        """(6,) estimate over |term| of each diagonal term (0 where the term is 0, the in-plane modes)."""
        d = np.abs(np.diag(self.fine.matrix))
        e = np.diag(self.error_estimate)
        return np.where(d > 1e-9 * (d.max() or 1.0), e / np.where(d > 0, d, 1.0), 0.0)

    def summary(self) -> str:
        """One line: the levels and the largest relative estimate of a diagonal term."""
        return (f"thin sheet at {self.fine.panels} panels, error estimate {ESTIMATE_SAFETY:g} |fine - coarse| against "
                f"{self.coarse.panels} panels (first order in the panel size): up to {100 * self.relative_error.max():.2g} % on the "
                f"diagonal; Richardson value 2 fine - coarse in 'extrapolated'")


def thin_sheet_estimate(sheet: Sheet, rho: float = 1025.0, point=(0.0, 0.0, 0.0),
                        min_panels: int = ESTIMATE_MIN_PANELS) -> ThinSheetEstimate:
    """The sheet's tensor (:func:`thin_sheet_added_mass`) with an error estimate from a second, coarser solve.

    The coarse level is ``sheet`` with no edge longer than those of an equilateral mesh of
    ``min_panels`` panels of its area (hulls.sheets.refine_sheet, longest-edge bisection, the
    sheet unchanged) and at least ``min_panels`` panels (hulls.sheets.subdivide_sheet); the
    fine level is it subdivided once (four panels per panel: 4x the panels, 16x the time).
    Measured on the 64-triangle fan of a closed disk's mid-surface: 1860 and 7440 panels,
    M33 +1.7 % and +0.64 %, J11 +8.0 % and +3.8 %, the extrapolated value -0.4 % and -0.5 %
    (of which -0.24 % and -0.40 % is the 64-gon's smaller area). Other arguments as
    :func:`thin_sheet_added_mass`.
    """
    _require_sheet(sheet, "thin_sheet_estimate")
    if isinstance(min_panels, bool) or not isinstance(min_panels, (int, np.integer)) or min_panels < 4:
        raise BemInputError(f"min_panels must be an integer >= 4, got {min_panels!r}.")
    # the coarse level: no edge longer than that of an equilateral mesh of min_panels panels
    # (longest-edge bisection, which also shortens the long thin faces of a fan), then
    # subdivided until it has min_panels panels
    coarse = refine_sheet(sheet, math.sqrt(4.0 * sheet.area / (math.sqrt(3.0) * min_panels)))
    while coarse.n_panels < min_panels:
        coarse = subdivide_sheet(coarse, 1)
    c = thin_sheet_added_mass(coarse, rho, point)
    f = thin_sheet_added_mass(subdivide_sheet(coarse, 1), rho, point)
    extrapolated = SpatialInertia(2.0 * f.matrix - c.matrix, f.point, f.rho, "fluid (thin sheet, extrapolated)")
    return ThinSheetEstimate(fine=f, coarse=c, error_estimate=ESTIMATE_SAFETY * np.abs(f.matrix - c.matrix),
                             extrapolated=extrapolated)


@njit(**NJIT)
def source_velocity(x, y, z, p, j):  # pragma: no cover - compiled
    """``grad_x integral over panel j of G(x, y) dS_y`` (dimensionless), G = 1/(4 pi |x - y|), exact.

    For a flat triangle (Hess & Smith 1967; Newman 1986): the normal part is ``Omega_j(x) n / (4 pi)``
    (bem.kernels' solid angle, positive on the body side) and the in-plane part
    ``-sum_e m_e ln((r_a + r_b + l_e) / (r_a + r_b - l_e)) / (4 pi)`` over the edges e (ends a, b,
    length l_e, outward in-plane unit normal m_e: ``p.edges``), the divergence theorem in the plane.
    Not on the panel's own edges (the logarithm is singular there).
    """
    omega = solid_angle(x, y, z, p, j)
    u = omega * p.normals[j, 0]
    v = omega * p.normals[j, 1]
    w = omega * p.normals[j, 2]
    for e in range(3):
        a = 3 * e
        b = 3 * ((e + 1) % 3)
        ra = math.sqrt((x - p.tri[j, a]) ** 2 + (y - p.tri[j, a + 1]) ** 2 + (z - p.tri[j, a + 2]) ** 2)
        rb = math.sqrt((x - p.tri[j, b]) ** 2 + (y - p.tri[j, b + 1]) ** 2 + (z - p.tri[j, b + 2]) ** 2)
        length = p.edges[j, 9 + e]
        log = math.log((ra + rb + length) / (ra + rb - length))
        u -= p.edges[j, a] * log
        v -= p.edges[j, a + 1] * log
        w -= p.edges[j, a + 2] * log
    return u / (4.0 * math.pi), v / (4.0 * math.pi), w / (4.0 * math.pi)


@njit(**NJIT_PARALLEL)
def source_normal_velocity_matrix(points, normals, p, out):  # pragma: no cover - compiled
    """``out[i, j] = normals[i] . grad integral_j G(points[i], y) dS_y`` (dimensionless), rows in parallel."""
    for i in prange(points.shape[0]):
        for j in range(p.tri.shape[0]):
            u, v, w = source_velocity(points[i, 0], points[i, 1], points[i, 2], p, j)
            out[i, j] = normals[i, 0] * u + normals[i, 1] * v + normals[i, 2] * w


def _require_sheet(sheet, caller: str) -> None:
    """The error, naming the function the user called, for a sheet given as anything but a hulls.sheets.Sheet."""
    if not isinstance(sheet, Sheet):
        raise BemInputError(
            f"{caller} expects a hulls.sheets.Sheet, got {type(sheet).__name__}; build one with "
            "hulls.sheets.validate_sheet(vertices, faces) or load_sheet(path), or mid_surface(hull) for a closed "
            "thin plate.")


#: A sheet point nearer a hull panel's centroid than this many of its radii counts as touching the hull.
SHEET_CLEARANCE = 1.5


def added_mass_with_sheets(hull, sheet: Sheet, rho: float = 1025.0, point=(0.0, 0.0, 0.0)) -> AddedMassResult:
    """The tensor of a closed hull and a zero-thickness sheet apart from it, moving as one rigid body.

    Green's identity over the fluid bounded by the hull S_B and the two faces of the sheet S_W:
    ``phi(x) = integral_B [phi dG/dn - G dphi/dn] + integral_W mu dG/dn``. On the hull (the
    exterior direct equation of bem.operators) ``(1/2 I - D_BB) phi - D_BW mu = -S_BB dphi/dn``;
    on the sheet, the normal velocity of that phi (hull doublet panels and sheet panels as
    vortex rings, hull source panels by :func:`source_velocity`) equals the sheet's Neumann
    data. One dense LU on N_B + N_W unknowns; ``JJ = -rho (sum_B phi n A + sum_W mu n A)``,
    seed order (omega, v) about ``point`` (m), J kg m^2, D kg m, M kg.

    ``hull``: a hulls.Hull (closed, outward); ``sheet``: a hulls.sheets.Sheet outside the hull,
    every vertex and centroid at least ``SHEET_CLEARANCE`` radii from every hull panel's centroid
    (a fin attached to the hull is not supported: the hull's potential jumps along its root). The
    result's ``solution`` holds the hull's panels and potentials only; its ``diagnostics.panels``
    is N_B + N_W.
    """
    import scipy.linalg

    from bem.operators import assemble_direct, double_layer_operator

    _require_sheet(sheet, "added_mass_with_sheets")
    rho = check_rho(rho)
    p = check_point(point)
    vertices, faces = np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64)
    t0 = time.perf_counter()
    hp = Panels.from_mesh(vertices, faces)
    sp = Panels.from_mesh(sheet.vertices, sheet.faces)
    # apart: every sheet vertex and centroid at least SHEET_CLEARANCE hull-panel radii from every
    # hull panel's centroid (so at least 0.5 radii from the panel itself), and outside the hull
    probes = np.vstack([np.asarray(sheet.vertices), sp.centroids])
    closeness = np.min(np.linalg.norm(probes[:, None, :] - hp.centroids[None], axis=2) / np.sqrt(hp.radius2)[None])
    inside = -double_layer_operator(hp, points=probes).sum(axis=1)  # 1 inside the hull, 0 outside
    if closeness < SHEET_CLEARANCE or np.any(inside > 0.5):
        raise BemInputError(
            f"The sheet {sheet.name!r} touches or enters the hull (a point of it {'inside the hull' if np.any(inside > 0.5) else f'{closeness:.2g} panel radii from a hull panel'}): "
            f"a sheet must lie apart from the hull, at least {SHEET_CLEARANCE:g} of the nearby hull panels' radii; a "
            "fin attached to a hull is not supported yet: model it as a thin closed part of the hull (kbem "
            "added-mass --tol), or solve the fin alone (kbem added-mass --thin-sheet) and the hull alone.")
    nb, nw = hp.n_panels, sp.n_panels
    sigma = neumann_data(hp.centroids, hp.normals, p)
    b_w = neumann_data(sp.centroids, sp.normals, p)
    matrix = np.empty((nb + nw, nb + nw))
    rhs = np.empty((nb + nw, 6))
    matrix[:nb, :nb], rhs[:nb] = assemble_direct(hp, sigma)
    matrix[:nb, nb:] = -double_layer_operator(sp, points=hp.centroids)
    block = np.empty((nw, nb))
    doublet_normal_velocity_matrix(sp.centroids, sp.normals, hp.tri, block)
    matrix[nb:, :nb] = block
    doublet_normal_velocity_matrix(sp.centroids, sp.normals, sp.tri, matrix[nb:, nb:])
    source_normal_velocity_matrix(sp.centroids, sp.normals, hp, block)
    rhs[nb:] = b_w + block @ sigma
    if not (np.all(np.isfinite(matrix)) and np.all(np.isfinite(rhs))):
        raise BemNumericalError(f"The coupled system of the hull and the sheet {sheet.name!r} holds NaN/inf: "
                                "overlapping or degenerate panels.")
    t1 = time.perf_counter()
    x = scipy.linalg.lu_solve(scipy.linalg.lu_factor(matrix, overwrite_a=True, check_finite=False), rhs,
                              check_finite=False)
    t2 = time.perf_counter()
    phi, mu = x[:nb], x[nb:]
    solution = PotentialSolution(potentials=phi, neumann=sigma, vertices=vertices, faces=faces, geometry=hp, point=p,
                                 method="hull and thin sheet (dense LU)", iterations=0, residual=float("nan"),
                                 time_assembly_s=t1 - t0, time_solve_s=t2 - t1)
    raw = -rho * (np.einsum("ki,kj,k->ij", phi, sigma, hp.areas) + np.einsum("ki,kj,k->ij", mu, b_w, sp.areas))
    base = added_mass_from_solution(solution, rho, method_reason=f"closed hull ({nb} panels) and a sheet ({nw})")
    tensor = SpatialInertia(0.5 * (raw + raw.T), p, rho, "fluid (hull and thin sheet)")
    scale = np.abs(raw).max() or 1.0
    diagnostics = replace(base.diagnostics, panels=nb + nw, asymmetry=float(np.abs(raw - raw.T).max() / scale),
                          min_eigenvalue=float(tensor.eigenvalues()[0]))
    return AddedMassResult(tensor=tensor, raw_matrix=raw, solution=solution, diagnostics=diagnostics)
