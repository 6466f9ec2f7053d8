"""Exact added mass of two spheres, and of a sphere near a plane (the classical image problems).

Depends on: numpy, scipy (no meshes). Used as the truth for the BEM with
plane boundaries (``bem.boundaries``) and several bodies (``bem.multibody``),
and for the position-dependent dynamics (``kirchhoff.varying``).

Two spheres (Lamb 1932 section 98, Hicks 1880)
-----------------------------------------------
Sphere 1 of radius a at the origin, sphere 2 of radius b at ``c e`` (c > a + b,
``e`` the unit vector from centre 1 to centre 2), both translating (a sphere
turning about its own centre moves no fluid). The fluid kinetic energy is

    T = 1/2 sum_ij U_i . K_ij U_j,   K_ij = K^ax_ij e e^T + K^tr_ij (1 - e e^T),

with the 2 x 2 matrices ``K^ax`` (motion along the line of centres, Lamb's
L, -M, N: ``K^ax = [[L, -M], [-M, N]]``) and ``K^tr`` (across it). Leading
terms (Lamb section 98; Milne-Thomson section 16.53):

    L  = 2/3 pi rho a^3 (1 + 3 a^3 b^3 / c^6 + 9 a^3 b^5 / c^8 + ...),   M = 2 pi rho a^3 b^3 / c^3 (1 + ...),
    L' = 2/3 pi rho a^3 (1 + 3/4 a^3 b^3 / c^6 + ...),                 K^tr_12 = +pi rho a^3 b^3 / c^3 (1 + ...)

(the 9 a^3 b^5 / c^8: the image of sphere 1's doublet in sphere 2 sits at b^2 / c from centre 2).

The exact values come from a multipole solution (:func:`two_spheres`): the
potential is a sum of exterior solid harmonics about each centre,
``phi = sum_n alpha_n a^(n+2) r1^-(n+1) P_n^m(cos t1) + beta_n b^(n+2) r2^-(n+1) P_n^m(cos t2)``
times ``cos(m phi)`` (m = 0 along, m = 1 across the line), with the
coaxial translation theorem (P_n^m without the Condon-Shortley phase, r1 < c)

    r2^-(n+1) P_n^m(cos t2) = sum_k (-1)^(n+m) (n+k)! / ((n-m)! (k+m)!) r1^k / c^(n+k+1) P_k^m(cos t1)

(and ``(-1)^(k+m)`` for the expansion of sphere 1's harmonics about centre 2).
The Neumann condition on each sphere, degree by degree, is a linear system in
(alpha, beta); the truncation degree N is doubled until K changes by less
than 1e-13 relative. The energy is ``-rho/2 sum_i int phi dphi/dn`` over the
spheres, of which only the degree-1 part of phi on each sphere survives.

A sphere near a plane (the method of images)
--------------------------------------------
A sphere of radius a, centre at distance h from a plane, is half of the
two-sphere problem with its mirror image at 2h: the image moves as the
mirror image of the motion for a rigid plane (``dphi/dn = 0``: seabed, wall,
rigid lid), and opposite to it for ``phi = 0`` (the high-frequency free
surface). Hence, with ``K = two_spheres(a, a, 2h)``,

    rigid:  M_perp = K^ax_11 - K^ax_12,   M_par = K^tr_11 + K^tr_12,
    phi=0:  M_perp = K^ax_11 + K^ax_12,   M_par = K^tr_11 - K^tr_12,

whose leading terms are ``M_perp / M_inf - 1 = +-3/8 (a/h)^3`` and
``M_par / M_inf - 1 = +-3/16 (a/h)^3`` (upper sign rigid). Motion along the
normal also has Lamb's closed image series (section 98): the images of the
centre's doublet, alternately in the plane and in the sphere, are doublets at
the successive inverse points, the n-th of strength ``s^(n-1) (sinh(alpha) /
sinh(n alpha))^3`` times the first, ``cosh(alpha) = h / a``, s = +1 for the
rigid plane and -1 for phi = 0. Taylor's theorem (added mass = 4 pi rho x
the total doublet inside the body - rho V) then gives

    M_perp / M_inf = 1 + 3 sum_{n >= 2} s^(n-1) (sinh(alpha) / sinh(n alpha))^3

(:func:`sphere_plane_normal_series`), an independent check of the multipole
solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import gammaln

from kirchhoff.errors import KbemError
from kirchhoff.inertia import SpatialInertia

__all__ = [
    "PLANE_KINDS",
    "ReferenceRangeError",
    "SpherePlane",
    "TwoSpheres",
    "sphere_plane",
    "sphere_plane_inertia",
    "sphere_plane_normal_series",
    "two_spheres",
    "two_spheres_tensor",
]

#: The two kinds of plane: ``"rigid"`` (dphi/dn = 0, image of the same sign) and ``"zero"``
#: (phi = 0, image of the opposite sign).
PLANE_KINDS = ("rigid", "zero")

_RTOL = 1e-13
_N_START = 16
_N_MAX = 1024


class ReferenceRangeError(KbemError, ValueError):
    """Arguments outside the range where a reference solution is defined (overlapping spheres, ...)."""


def _length(x, name) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ReferenceRangeError(f"`{name}` must be a length in m, got {x!r}.") from None
    if not np.isfinite(v) or v <= 0:
        raise ReferenceRangeError(f"`{name}` must be a positive finite length in m, got {x!r}.")
    return v


@dataclass(frozen=True)
class TwoSpheres:
    """Exact fluid kinetic energy of two translating spheres (see the module docstring).

    Attributes
    ----------
    a, b : radii of sphere 1 and sphere 2, m
    c : centre distance, m (> a + b)
    rho : fluid density, kg/m^3
    axial : (2, 2) K^ax, kg: velocities along e (from centre 1 to centre 2), order (sphere 1, sphere 2)
    transverse : (2, 2) K^tr, kg: velocities across e, both along the same transverse axis
    degree : the truncation degree N that converged
    """

    a: float
    b: float
    c: float
    rho: float
    axial: np.ndarray
    transverse: np.ndarray
    degree: int

    def __post_init__(self):
        for name in ("axial", "transverse"):
            m = np.array(getattr(self, name), dtype=float)
            m.setflags(write=False)
            object.__setattr__(self, name, m)


@dataclass(frozen=True)
class SpherePlane:
    """Exact added mass of a sphere near a plane, kg (see the module docstring).

    ``perpendicular`` for motion along the plane's normal, ``parallel`` along
    the plane; ``unbounded`` = 2/3 pi rho a^3; ``kind`` "rigid" or "zero".
    """

    a: float
    h: float
    rho: float
    kind: str
    perpendicular: float
    parallel: float
    unbounded: float


def _translation_logs(n_max: int, m: int):
    """(k, n, log((n+k)! / ((n-m)! (k+m)!))) on the grid k, n = 1..n_max (degree 0 carries no flux)."""
    degrees = np.arange(1, n_max + 1, dtype=float)
    k, n = np.meshgrid(degrees, degrees, indexing="ij")  # row k (the regular harmonic), column n (the source)
    return k, n, gammaln(n + k + 1) - gammaln(n - m + 1) - gammaln(k + m + 1)


def _solve(a: float, b: float, c: float, m: int, n_max: int) -> np.ndarray:
    """K (2, 2) per unit rho for azimuthal order m at truncation degree n_max."""
    k_idx, n_idx, logc = _translation_logs(n_max, m)  # arrays indexed [k, n]
    k, n = k_idx, n_idx
    base = logc - (n + k + 1) * np.log(c)
    sign12 = np.where((n + m) % 2 == 0, 1.0, -1.0)   # expansion of sphere 2 about centre 1
    sign21 = np.where((k + m) % 2 == 0, 1.0, -1.0)   # expansion of sphere 1 about centre 2
    G12 = sign12 * np.exp(base + (k - 1) * np.log(a) + (n + 2) * np.log(b))
    G21 = sign21 * np.exp(base + (k - 1) * np.log(b) + (n + 2) * np.log(a))
    kk = np.arange(1, n_max + 1, dtype=float)
    A = np.zeros((2 * n_max, 2 * n_max))
    A[:n_max, :n_max] = -np.diag(kk + 1)
    A[n_max:, n_max:] = -np.diag(kk + 1)
    A[:n_max, n_max:] = kk[:, None] * G12
    A[n_max:, :n_max] = kk[:, None] * G21
    rhs = np.zeros((2 * n_max, 2))
    rhs[0, 0] = 1.0        # sphere 1 moves, degree-1 normal velocity
    rhs[n_max, 1] = 1.0    # sphere 2 moves
    X = np.linalg.solve(A, rhs)
    alpha, beta = X[:n_max], X[n_max:]
    C1 = alpha[0] + G12[0] @ beta      # degree-1 coefficient of phi / a on sphere 1
    C2 = beta[0] + G21[0] @ alpha      # ... / b on sphere 2
    return -4.0 * np.pi / 3.0 * np.array([a**3 * C1, b**3 * C2])


def two_spheres(a: float, b: float, c: float, rho: float = 1025.0) -> TwoSpheres:
    """The exact K^ax and K^tr (kg) of two spheres of radii a, b (m) at centre distance c (m).

    Converged to 1e-13 relative by doubling the truncation degree; raises
    :class:`ReferenceRangeError` for touching or overlapping spheres, or if the
    gap is so small that degree 1024 is not enough (gap below ~1e-3 radii).
    """
    a, b, c = _length(a, "a"), _length(b, "b"), _length(c, "c")
    rho = _length(rho, "rho")
    if c <= a + b:
        raise ReferenceRangeError(
            f"The spheres overlap or touch: centre distance c = {c:g} m <= a + b = {a + b:g} m; "
            "give c > a + b."
        )
    out = []
    for m in (0, 1):
        n = _N_START
        prev = _solve(a, b, c, m, n)
        while True:
            n *= 2
            if n > _N_MAX:
                raise ReferenceRangeError(
                    f"The two-sphere series did not converge to {_RTOL:g} by degree {_N_MAX} "
                    f"(gap (c - a - b) / min(a, b) = {(c - a - b) / min(a, b):.3g}); the spheres are too close."
                )
            cur = _solve(a, b, c, m, n)
            if np.abs(cur - prev).max() <= _RTOL * np.abs(cur).max():
                break
            prev = cur
        K = rho * cur
        out.append((0.5 * (K + K.T), n))
    return TwoSpheres(a, b, c, rho, out[0][0], out[1][0], max(out[0][1], out[1][1]))


def _kind(kind: str) -> str:
    if kind not in PLANE_KINDS:
        raise ReferenceRangeError(f"Unknown plane kind {kind!r}; expected 'rigid' (dphi/dn = 0) or 'zero' (phi = 0).")
    return kind


def sphere_plane(a: float, h: float, kind: str = "rigid", rho: float = 1025.0) -> SpherePlane:
    """Exact added mass (kg) of a sphere of radius a (m), centre at distance h (m) from a plane.

    ``kind`` "rigid" (dphi/dn = 0 on the plane) or "zero" (phi = 0). Motion
    perpendicular and parallel to the plane; from :func:`two_spheres` with the
    mirror image (module docstring).
    """
    a, h = _length(a, "a"), _length(h, "h")
    kind = _kind(kind)
    if h <= a:
        raise ReferenceRangeError(f"The sphere cuts the plane: centre distance h = {h:g} m <= radius a = {a:g} m.")
    K = two_spheres(a, a, 2 * h, rho)
    s = 1.0 if kind == "rigid" else -1.0
    perp = K.axial[0, 0] - s * K.axial[0, 1]
    par = K.transverse[0, 0] + s * K.transverse[0, 1]
    return SpherePlane(a, h, float(rho), kind, float(perp), float(par), 2.0 / 3.0 * np.pi * rho * a**3)


def sphere_plane_normal_series(a: float, h: float, kind: str = "rigid", rho: float = 1025.0,
                               rtol: float = 1e-15) -> float:
    """M_perp (kg) of a sphere moving along the normal of a plane, by Lamb's image-doublet series.

    ``M_perp = M_inf (1 + 3 sum_{n >= 2} s^(n-1) (sinh(alpha) / sinh(n alpha))^3)``,
    ``cosh(alpha) = h / a``, s = +1 rigid, -1 for phi = 0 (module docstring).
    Independent of :func:`two_spheres`; summed until a term is below rtol.
    """
    a, h = _length(a, "a"), _length(h, "h")
    kind = _kind(kind)
    if h <= a:
        raise ReferenceRangeError(f"The sphere cuts the plane: centre distance h = {h:g} m <= radius a = {a:g} m.")
    alpha = np.arccosh(h / a)
    s = 1.0 if kind == "rigid" else -1.0
    total, n = 0.0, 2
    sa = np.sinh(alpha)
    while True:
        term = (sa / np.sinh(n * alpha)) ** 3
        total += s ** (n - 1) * term
        if term < rtol or n > 10**6:
            break
        n += 1
    return 2.0 / 3.0 * np.pi * rho * a**3 * (1.0 + 3.0 * total)


def two_spheres_tensor(a: float, b: float, centre1, centre2, rho: float = 1025.0) -> np.ndarray:
    """The exact 12 x 12 fluid tensor of two spheres, each about its own centre, inertial axes.

    Order: sphere 1 (omega1, v1), then sphere 2 (omega2, v2), each in the seed
    order (omega, v) (rad/s, m/s); units kg m^2 / kg m / kg by block. The
    rotational rows and columns are zero (a sphere turning about its centre
    moves no fluid, and the pressure on a sphere has no moment about it).
    """
    p1, p2 = (np.asarray(p, dtype=float) for p in (centre1, centre2))
    if p1.shape != (3,) or p2.shape != (3,):
        raise ReferenceRangeError(f"Expected two centres of shape (3,) in m, got {p1.shape} and {p2.shape}.")
    d = p2 - p1
    c = float(np.linalg.norm(d))
    K = two_spheres(a, b, c, rho)
    e = d / c
    P = np.outer(e, e)
    out = np.zeros((12, 12))
    for i in range(2):
        for j in range(2):
            block = K.axial[i, j] * P + K.transverse[i, j] * (np.eye(3) - P)
            out[6 * i + 3:6 * i + 6, 6 * j + 3:6 * j + 6] = block
    return out


def sphere_plane_inertia(a: float, h: float, normal, kind: str = "rigid", rho: float = 1025.0) -> SpatialInertia:
    """The exact 6x6 fluid tensor of a sphere near a plane, about its centre, in the plane's axes.

    ``normal`` (3,) is the plane's unit normal in the body axes (the sphere is
    round: any axes). ``M = M_par 1 + (M_perp - M_par) n n^T``, J = D = 0.
    """
    n = np.asarray(normal, dtype=float)
    if n.shape != (3,) or not np.isfinite(n).all() or np.linalg.norm(n) == 0:
        raise ReferenceRangeError(f"Expected a nonzero normal of shape (3,), got {normal!r}.")
    n = n / np.linalg.norm(n)
    r = sphere_plane(a, h, kind, rho)
    M = r.parallel * np.eye(3) + (r.perpendicular - r.parallel) * np.outer(n, n)
    return SpatialInertia.from_blocks(np.zeros((3, 3)), np.zeros((3, 3)), M, rho=rho,
                                      label=f"sphere a={a:g} m at h={h:g} m from a {kind} plane (exact)")
