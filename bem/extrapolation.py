"""Richardson extrapolation of the added-mass tensor over two generated meshes.

With constant flat panels and centroid collocation on the generated hulls
(vertices on the smooth surface), the error of every tensor entry is, to
leading order, proportional to h^2, the squared panel size, i.e. to 1 / N for
a mesh of N near-uniform panels: both the facet geometry (the inscribed
polyhedron misses a volume ~ area x sagitta ~ h^2) and the panel quadrature
contribute at that order. Two solves at N_f and N_c ~ N_f / ratio panels of
the same generator then eliminate the leading term:

    A(N) = A* + C / N + o(1/N)  =>  A* ~ (N_f A_f - N_c A_c) / (N_f - N_c),

with the actual panel counts N_f, N_c of the two meshes (the generators only
hit the requested count to within a few percent). The model, and so the
extrapolation, needs the *same* family of meshes at two resolutions: a
generator called twice, or a mesh and its nested refinement (below, for a
fixed mesh, which has no coarser version to solve).

Two ways to get the pair: ``make_hull`` called at N and N / ratio (two
independent meshes), or, better, ``refine``: the fine mesh is a nested
refinement of the coarse one (`hulls.generators.refine_ellipsoid` for the
sphere, spheroids and ellipsoids: every panel split in four, new vertices on
the surface). Independent ring meshes have different layouts, whose 1/N error
constants differ by up to ~0.1 % of a term (M1 of (3, 1, 0.5): +0.077 % at
1248 panels, -0.073 % at 5008), which the extrapolation cannot remove; a
nested pair shares one expansion (on affine icospheres, nested by
construction, the same extrapolation is within 0.005 %).

Measured (relative errors of the six diagonal terms, method "gmres", worst
term; coarse ~1250 panels, fine ~5000):

===================  ===========  ====================  ======================
body                 raw 5000     extrapolated, indep.  extrapolated, nested
===================  ===========  ====================  ======================
sphere               M1 -0.134 %  M2 +0.007 %           < 0.001 %
spheroid (2, 1, 1)   J3 -0.320 %  J3 -0.017 %           J2 -0.009 %
ellipsoid (3,1,0.5)  J1 -0.961 %  M1 -0.123 %           J2 -0.087 %
ellipsoid (10,1,1)   J3 -0.612 %  M1 -0.996 %           M1 -0.694 %
ellipsoid (1,1,0.3)  J1 -0.710 %  J2 -0.122 %           J1 -0.145 %
spheroid (0.5, 2)    J2 -0.848 %  J2 -0.276 %           J2 -0.298 %
===================  ===========  ====================  ======================

Where it falls short, a uniform mesh of ~1250 panels does not resolve the
body: the tips of a slender body (radius of curvature b^2/a = 0.1 m on
(10, 1, 1), panel size 0.3 m; the surge term M1 lives there) and the rim of an
oblate one (c^2/a = 0.09 m on (1, 1, 0.3)); the error is not yet in its 1/N
regime and more panels are the cure. The error estimate ``|A_f - A*|`` is the
correction applied: where the 1/N model holds it is the error of the fine
result and bounds that of the extrapolated one (on every term of the first
four rows, nested); on the two oblate rows it does not, which is the sign of
the pre-asymptotic regime.

A mesh file (a CAD export) has no generator, but its vertices lie on the
body's surface: :func:`extrapolated_added_mass_of_mesh` takes the mesh as the
coarse one and :func:`hulls.refine.refine_smooth` (every panel split in four,
the new vertices on a smooth surface reconstructed from vertex normals,
creases kept sharp) as its nested fine one, so no body equation is needed.
The fine solve has 4 N panels, which costs 4-16 times the solve of the mesh
itself. Measured on the generator meshes used as if they were files (worst
diagonal term against Lamb):

=====================  =======  ==========  =============================
body                   panels   raw         extrapolated, smooth refinement
=====================  =======  ==========  =============================
sphere                 5000     -0.134 %    < 0.001 %
sphere                 14008    -0.046 %    < 0.001 %
spheroid (2, 1, 1)     1200     -1.322 %    -0.021 %
ellipsoid (3, 1, 0.5)  5008     -0.961 %    -0.031 %
ellipsoid (3, 1, 0.5)  14000    -0.348 %    -0.0033 %
ellipsoid (1, 1, 0.3)  5016     -0.700 %    -0.024 %
ellipsoid (10, 1, 1)   5000     -0.612 %    +0.140 %
=====================  =======  ==========  =============================

(the exact projection of `refine_ellipsoid` gives 0.005 % at 5008: the
reconstructed midpoints are least accurate at the (3, 1, 0.5) tips, whose
radius of curvature, 0.083 m, is about one panel). On meshes too coarse for
their curvature (`hulls.refine.CoarseMeshWarning`) it is not reliable: 0.4 %
off on a 240-panel spheroid, 1.1 % on a 1248-panel (3, 1, 0.5).

Depends on: numpy, hulls (Hull, refine), kirchhoff (SpatialInertia), bem.solver, bem.convergence (reconstruction_error).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from kirchhoff.errors import KbemError

import numpy as np

from hulls.mesh import Hull, MeshError
from hulls.refine import DEFAULT_CREASE_ANGLE_DEG, refine_smooth
from kirchhoff.inertia import SpatialInertia

from bem.convergence import reconstruction_error
from bem.solver import AddedMassResult, added_mass

__all__ = ["ExtrapolatedResult", "ExtrapolationError", "extrapolated_added_mass",
           "extrapolated_added_mass_of_mesh", "richardson"]

#: Smallest coarse panel count: below it the 1/N regime has not started (the
#: generators also round the ring counts more coarsely).
MIN_COARSE_PANELS = 200
#: The actual fine/coarse panel counts must differ at least by this factor,
#: else the extrapolation divides by a small N_f - N_c and amplifies noise.
MIN_ACTUAL_RATIO = 1.5


class ExtrapolationError(KbemError, ValueError):
    """Bad arguments to :func:`extrapolated_added_mass` (the message says the fix)."""


@dataclass(frozen=True)
class ExtrapolatedResult:
    """The Richardson-extrapolated added-mass tensor and the two solves it came from.

    Attributes
    ----------
    tensor : SpatialInertia, the extrapolated symmetric fluid tensor, seed order (omega, v),
        about the fine result's point, label "fluid (BEM, Richardson)"; J in kg m^2, D in kg m,
        M in kg.
    fine, coarse : the two :class:`bem.AddedMassResult` (each projected on its symmetry group
        when one was used).
    error_estimate : (6, 6) ``|fine - extrapolated|`` per entry, same units as the tensor: the
        size of the 1/N correction, an estimate of the error of the fine result.
    panels_fine, panels_coarse : the actual panel counts N_f, N_c.
    nested : True if the fine mesh is ``refine(coarse mesh)``, False for two independent meshes.
    fine_hull, coarse_hull : the two meshes that were solved (write the fine result's
        solution with ``fine.solution_arrays(fine_hull)``).
    refinement : how the fine mesh was made, in words (for reports).
    reconstruction_error : (6, 6) for a mesh file, the part of ``error_estimate`` for the smooth
        reconstruction's own distance from the body (:func:`bem.convergence.reconstruction_error`,
        units of the tensor); None for a generator's meshes, whose vertices are on the exact body.
    reconstruction_time_s : wall time of its solves (s).
    """

    tensor: SpatialInertia
    fine: AddedMassResult = field(repr=False)
    coarse: AddedMassResult = field(repr=False)
    error_estimate: np.ndarray
    panels_fine: int
    panels_coarse: int
    nested: bool = False
    fine_hull: Hull | None = field(default=None, repr=False)
    coarse_hull: Hull | None = field(default=None, repr=False)
    refinement: str = ""
    reconstruction_error: np.ndarray | None = None
    reconstruction_time_s: float = 0.0

    @property
    def matrix(self) -> np.ndarray:
        """The extrapolated (6, 6) tensor (seed order, SI units)."""
        return self.tensor.matrix

    @property
    def geometry_change(self) -> dict:
        """Volume (m^3) and area (m^2) of the coarse mesh and of the fine one, and their relative changes.

        With a mesh file the fine mesh is the smooth reconstruction (``refine_smooth``), so this
        says how much the extrapolated body differs from the mesh as given (a coarse CAD export
        of a round hull grows by several percent; a mesh of flat faces and creases not at all).
        """
        if self.fine_hull is None or self.coarse_hull is None:
            return {}
        vf, vc = self.fine_hull.volume, self.coarse_hull.volume
        af, ac = self.fine_hull.area, self.coarse_hull.area
        return {"volume_mesh_m3": vc, "volume_fine_m3": vf, "volume_change": vf / vc - 1.0,
                "area_mesh_m2": ac, "area_fine_m2": af, "area_change": af / ac - 1.0}

    @property
    def min_eigenvalue(self) -> float:
        """Smallest eigenvalue of the extrapolated tensor (mixed units; > 0 for a physical tensor)."""
        return float(np.linalg.eigvalsh(self.tensor.matrix).min())

    @property
    def positive_definite(self) -> bool:
        """The extrapolated tensor is positive definite up to what its discretisation resolves.

        The tensor is scaled to unit diagonal, a term below 0.1 % of its block's reference (zero by
        symmetry, the sphere's J: :func:`bem.convergence.relative_to_blocks`) scaled by that
        reference instead, and its smallest eigenvalue must be above -1e-3 (the 0.1 % below which
        a term counts as zero): an extrapolated zero
        term a little below zero (the sphere's J falls faster than 1/N, so Richardson overshoots
        it by ~1e-6 of M L^2) is not an unphysical tensor, a negative roll term of a hull is.
        """
        m = self.tensor.matrix
        diag = np.abs(np.diag(m))
        m_max = diag[3:].max()
        rho = self.tensor.rho if self.tensor.rho else 1000.0
        j_ref = max(diag[:3].max(), m_max * (m_max / rho) ** (2.0 / 3.0))
        block = np.array([j_ref] * 3 + [m_max] * 3)
        d = np.sqrt(np.where(diag > 1e-3 * block, diag, block))
        d = np.where(d > 0.0, d, 1.0)
        scaled = m / np.outer(d, d)
        return bool(np.linalg.eigvalsh(0.5 * (scaled + scaled.T)).min() > -1e-3)

    @property
    def relative_error_estimate(self) -> np.ndarray:
        """(6,) ``error_estimate`` of each diagonal term over that term (dimensionless).

        A term below 0.1 % of its block's reference, i.e. zero by symmetry up to the
        discretisation (the sphere's J, J1 of a body of revolution about x), is scaled instead
        by that reference: the largest term of its block, and for the J block at least
        ``M_max L^2`` with ``L^3 = M_max / rho`` (the displaced volume's length scale), so
        that round-off on an all-zero J block reads as zero.
        """
        diag = np.abs(np.diag(self.tensor.matrix))
        m_max = diag[3:].max()
        rho = self.tensor.rho if self.tensor.rho else 1000.0
        j_ref = max(diag[:3].max(), m_max * (m_max / rho) ** (2.0 / 3.0))
        block = np.array([j_ref] * 3 + [m_max] * 3)
        scale = np.where(diag > 1e-3 * block, diag, block)
        scale = np.where(scale > 0.0, scale, 1.0)
        return np.diag(self.error_estimate) / scale


def richardson(fine: np.ndarray, coarse: np.ndarray, panels_fine: int, panels_coarse: int) -> np.ndarray:
    """Eliminate the 1/N term: ``(N_f fine - N_c coarse) / (N_f - N_c)`` (same units as the input).

    ``fine`` and ``coarse`` are arrays of one shape computed on meshes of ``panels_fine`` >
    ``panels_coarse`` panels of the same family.
    """
    n_f, n_c = int(panels_fine), int(panels_coarse)
    if n_f <= n_c:
        raise ExtrapolationError(
            f"Richardson extrapolation needs panels_fine > panels_coarse, got {n_f} and {n_c}; "
            "pass the finer result first."
        )
    fine, coarse = np.asarray(fine, dtype=float), np.asarray(coarse, dtype=float)
    if fine.shape != coarse.shape:
        raise ExtrapolationError(f"Expected fine and coarse of one shape, got {fine.shape} and {coarse.shape}.")
    return (n_f * fine - n_c * coarse) / (n_f - n_c)


def extrapolated_added_mass(
    make_hull: Callable[[int], Hull],
    panels: int,
    ratio: float = 4.0,
    refine: Callable[[Hull], Hull] | None = None,
    solve: Callable[[Hull], AddedMassResult] | None = None,
    **added_mass_kwargs,
) -> ExtrapolatedResult:
    """Added-mass tensor extrapolated to infinitely many panels from two meshes of one generator.

    Parameters
    ----------
    make_hull : called as ``make_hull(n)`` with a panel count, returns a closed outward
        :class:`hulls.Hull` of about ``n`` panels, the same body at every n, e.g.
        ``lambda n: hulls.ellipsoid((3, 1, 0.5), n)``. For a fixed mesh (a file) use
        :func:`extrapolated_added_mass_of_mesh`.
    panels : requested panel count of the fine mesh (the coarse one gets ``panels / ratio``).
    ratio : fine / coarse panel-count ratio, > 1 (default 4: h halves). The coarse solve costs
        about ``1 / ratio^2`` of the fine one with a dense solver.
    refine : optional ``refine(coarse_hull) -> fine_hull``, a nested refinement of the coarse
        mesh (e.g. ``lambda h: hulls.generators.refine_ellipsoid(h, axes)``, 4x the panels): then only the
        coarse mesh, of ``panels / ratio`` panels, comes from ``make_hull``. Recommended where
        available: independently generated meshes have different layouts whose 1/N error
        constants differ (up to ~0.1 % of a term), a nested pair shares one expansion.
    solve : optional ``solve(hull) -> AddedMassResult`` used for both meshes instead of
        :func:`bem.added_mass` (e.g. the solve beside plane boundaries of
        :func:`bem.boundaries.added_mass_bounded`, the same planes and images for both, each
        result projected on the symmetry the planes leave); then ``added_mass_kwargs`` must be empty.
    **added_mass_kwargs : passed to :func:`bem.added_mass` for both solves (rho in kg/m^3,
        point in m, method, progress, symmetry). ``symmetry`` defaults to "auto": both
        tensors are projected on the detected group before extrapolating, so entries that
        the symmetry makes zero stay zero.

    Returns
    -------
    ExtrapolatedResult with the extrapolated tensor, both solves, ``error_estimate =
    |fine - extrapolated|`` per entry and the actual panel counts.
    """
    if not callable(make_hull):
        raise ExtrapolationError(
            f"make_hull must be a callable n -> Hull (e.g. lambda n: hulls.sphere(1.0, n)), got {make_hull!r}; "
            "for a fixed mesh use extrapolated_added_mass_of_mesh(hull)."
        )
    if isinstance(panels, bool) or not isinstance(panels, (int, np.integer)):
        raise ExtrapolationError(f"panels must be an integer panel count, got {panels!r}.")
    if isinstance(ratio, bool) or not isinstance(ratio, (int, float, np.integer, np.floating)) \
            or not np.isfinite(ratio) or ratio <= 1.0:
        raise ExtrapolationError(f"ratio must be a number > 1 (fine / coarse panels, e.g. 4), got {ratio!r}.")
    coarse_request = int(round(int(panels) / float(ratio)))
    if coarse_request < MIN_COARSE_PANELS:
        raise ExtrapolationError(
            f"the coarse mesh would have {coarse_request} panels (panels {int(panels)} / ratio {float(ratio):g}); "
            f"at least {MIN_COARSE_PANELS} are needed for the 1/N error model. "
            f"Ask for panels >= {int(np.ceil(MIN_COARSE_PANELS * float(ratio)))} or a smaller ratio."
        )
    kwargs = _solver_kwargs(solve, added_mass_kwargs)
    if refine is not None and not callable(refine):
        raise ExtrapolationError(f"refine must be None or a callable Hull -> Hull (a nested refinement), got {refine!r}.")

    def checked(hull, what):
        if not isinstance(hull, Hull):
            raise ExtrapolationError(
                f"{what} must return a hulls.Hull, got {type(hull).__name__}; "
                "wrap a generator, e.g. lambda n: hulls.ellipsoid((3, 1, 0.5), n)."
            )
        return hull

    coarse_hull = checked(make_hull(coarse_request), f"make_hull({coarse_request})")
    if refine is None:
        fine_hull = checked(make_hull(int(panels)), f"make_hull({int(panels)})")
    else:
        fine_hull = checked(refine(coarse_hull), "refine(coarse hull)")
    n_f, n_c = fine_hull.n_panels, coarse_hull.n_panels
    if n_f < MIN_ACTUAL_RATIO * n_c:
        raise ExtrapolationError(
            f"the fine and coarse meshes have {n_f} and {n_c} panels (requests {int(panels)} and {coarse_request}): "
            f"their ratio is below {MIN_ACTUAL_RATIO:g}, too close to extrapolate. make_hull must honour "
            "its panel count (for a fixed mesh use extrapolated_added_mass_of_mesh), refine must add panels, and ratio "
            "must be at least 2."
        )
    refinement = "the fine mesh a nested refinement of the coarse" if refine is not None else "two independent meshes"
    return _extrapolate_pair(fine_hull, coarse_hull, refine is not None, refinement, kwargs, solve)


def _solver_kwargs(solve, added_mass_kwargs: dict) -> dict:
    """The keyword arguments of :func:`bem.added_mass` (symmetry "auto" by default), or {} with ``solve``."""
    if solve is None:
        return {"symmetry": "auto", **added_mass_kwargs}
    if not callable(solve):
        raise ExtrapolationError(f"solve must be None or a callable Hull -> AddedMassResult, got {solve!r}.")
    if added_mass_kwargs:
        raise ExtrapolationError(f"with solve, the solver's options belong to it; got also {sorted(added_mass_kwargs)}.")
    return {}


def extrapolated_added_mass_of_mesh(hull: Hull, crease_angle_deg: float = DEFAULT_CREASE_ANGLE_DEG,
                                    solve: Callable[[Hull], AddedMassResult] | None = None,
                                    **added_mass_kwargs) -> ExtrapolatedResult:
    """Added-mass tensor of a fixed mesh, extrapolated to infinitely many panels.

    The mesh is the coarse one; the fine one is its nested refinement onto the smooth
    surface its vertices sample (:func:`hulls.refine.refine_smooth`, 4x the panels, facets
    turning by more than ``crease_angle_deg`` degrees kept as sharp edges). For a body with
    sharp edges the extrapolation removes the 1/N error of the smooth parts; the error at an
    edge converges more slowly and is only reduced.

    Parameters
    ----------
    hull : a closed outward :class:`hulls.Hull` (``hulls.load_hull(path)``) of at least
        ``MIN_COARSE_PANELS`` panels, vertices on the body's surface, m.
    crease_angle_deg : the sharp-edge threshold, degrees (default 60).
    solve, **added_mass_kwargs : as in :func:`extrapolated_added_mass`.

    Returns
    -------
    ExtrapolatedResult (``nested`` True, ``fine_hull`` the refined mesh). The fine solve has
    4 N panels: about 4-16 times the cost of :func:`bem.added_mass` on ``hull``.

    The extrapolated tensor is that of the reconstructed surface, not of the body the mesh stands
    for: ``error_estimate`` is the 1/N correction ``|fine - extrapolated|`` plus the reconstruction's
    own error (:func:`bem.convergence.reconstruction_error`: the fine mesh's new vertices moved by
    their uncertainty, at most three more solves of the fine size, about 4x the extrapolation's
    time). Measured against Lamb on ring meshes used as files (1000-5008 panels of the sphere and the
    (3, 1, 0.5), (2, 1, 1), (10, 1, 1) and (1, 1, 0.3) ellipsoids), the correction alone fell below
    the true error on five of the seven (down to 0.02x on a term), the sum on none (2.0x at least).
    """
    if not isinstance(hull, Hull):
        raise ExtrapolationError(
            f"expected a hulls.Hull (hulls.load_hull(path) or a generator), got {type(hull).__name__}."
        )
    if hull.n_panels < MIN_COARSE_PANELS:
        raise ExtrapolationError(
            f"the mesh has {hull.n_panels} panels; at least {MIN_COARSE_PANELS} are needed for the 1/N error "
            "model of the extrapolation. Use a finer mesh, or drop the extrapolation."
        )
    try:
        fine_hull = refine_smooth(hull, crease_angle_deg=crease_angle_deg)
    except MeshError as exc:
        raise ExtrapolationError(str(exc)) from exc
    kwargs = _solver_kwargs(solve, added_mass_kwargs)
    result = _extrapolate_pair(fine_hull, hull, True,
                               f"the fine mesh the coarse one refined onto its smooth surface "
                               f"(crease angle {float(crease_angle_deg):g} deg)", kwargs, solve)
    t0 = time.perf_counter()
    recon = reconstruction_error(hull, result.fine.tensor.matrix,
                                 solve if solve is not None else (lambda h: added_mass(h, **kwargs)), crease_angle_deg)
    return replace(result, error_estimate=result.error_estimate + recon, reconstruction_error=recon,
                   reconstruction_time_s=time.perf_counter() - t0)


def _extrapolate_pair(fine_hull: Hull, coarse_hull: Hull, nested: bool, refinement: str,
                      kwargs: dict, solve=None) -> ExtrapolatedResult:
    """Solve both meshes (by ``solve``, else :func:`bem.added_mass` with ``kwargs``), check they share the
    reference point, and extrapolate."""
    n_f, n_c = fine_hull.n_panels, coarse_hull.n_panels
    # symmetry "auto" is detected on each mesh (0.09 s on 20k panels): passing the coarse mesh's group on
    # as a declared one lost auto's fallback to the subgroup the tensor follows, and a CAD capsule whose quads
    # are split along one diagonal stopped with SymmetryMismatchError (its tensor 4.4 % from D8h's structure)
    if solve is None:
        def solve(hull):
            return added_mass(hull, **kwargs)
    fine = solve(fine_hull)
    coarse = solve(coarse_hull)
    if not np.allclose(fine.point, coarse.point, rtol=0.0, atol=1e-9 * max(1.0, float(np.abs(fine.point).max()))):
        raise ExtrapolationError(
            f"the fine and coarse reference points differ ({fine.point} and {coarse.point} m): with "
            "point='centroid' the volume centroids of the two meshes differ; pass the point in m instead."
        )
    matrix = richardson(fine.tensor.matrix, coarse.tensor.matrix, n_f, n_c)
    matrix = 0.5 * (matrix + matrix.T)
    tensor = SpatialInertia(matrix, fine.point, fine.rho, "fluid (BEM, Richardson)")
    return ExtrapolatedResult(
        tensor=tensor,
        fine=fine,
        coarse=coarse,
        error_estimate=np.abs(fine.tensor.matrix - matrix),
        panels_fine=n_f,
        panels_coarse=n_c,
        nested=nested,
        fine_hull=fine_hull,
        coarse_hull=coarse_hull,
        refinement=refinement,
    )
