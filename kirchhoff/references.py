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

Any body far from a plane: the dipole-image law (Korotkin section 4.2.7)
------------------------------------------------------------------------
Korotkin (Added Masses of Ship Structures, section 4.2.7, after Bloch and
Ginevsky) treats a three-axial ellipsoid near a flat wall "in first
approximation" by the interaction of the body with its image.
:func:`plane_dipole_correction` is that first approximation for any body
whose unbounded translational block is known; its derivation is in the
function's docstring. For a sphere it gives the leading terms above.
For an ellipsoid the next order is known too (:func:`ellipsoid_plane`): by
reciprocity the first-order effect of the image is the volume average, over
the ellipsoid, of the image's flow, and the translation potential of an
ellipsoid is the field of a uniform dipole density over its volume (Lamb
section 114), so the h^-5 term follows from the second moments a_i^2 / 5 of
the ellipsoid. For a spheroid of semi-axes (a, b, b) it is, relative to the
dipole law, ``+3/5 (a^2 - b^2) / h^2`` in every direction with the axis
across the plane, and ``-(9/20, 3/20, 3/10) (a^2 - b^2) / h^2`` (along the axis,
across it along the plane, along the normal) with the axis along the plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import gammaln

from kirchhoff.errors import KbemError
from kirchhoff.inertia import SpatialInertia
from kirchhoff.lamb import lamb_ellipsoid

__all__ = [
    "PLANE_KINDS",
    "ReferenceRangeError",
    "SpherePlane",
    "EllipsoidPlane",
    "TwoSpheres",
    "ellipsoid_plane",
    "plane_dipole_correction",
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


def _length(x, name, unit: str = "m") -> float:
    """``x`` as a positive finite float; the error names the quantity and its unit."""
    what = "length" if unit == "m" else "value"
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ReferenceRangeError(f"`{name}` must be a {what} in {unit}, got {x!r}.") from None
    if not np.isfinite(v) or v <= 0:
        raise ReferenceRangeError(f"`{name}` must be a positive finite {what} in {unit}, got {x!r}.")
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
    rho = _length(rho, "rho", "kg/m^3")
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


def plane_dipole_correction(unbounded, rho: float, volume: float, normal, h: float,
                            kind: str = "rigid") -> np.ndarray:
    """The leading change (kg) of a body's translational added mass near a plane, by its dipole image.

    Parameters
    ----------
    unbounded : SpatialInertia or (3, 3) array
        The body's fluid tensor in unbounded fluid (its translational block M_a is used, kg; the block
        does not depend on the reference point), in body axes.
    rho : float
        Fluid density, kg/m^3 (must equal ``unbounded.rho`` if that is set).
    volume : float
        The body's displaced volume V, m^3.
    normal : (3,) float
        The plane's normal in the same body axes (either sense; it is normalised).
    h : float
        Distance from the body's centre to the plane, m.
    kind : "rigid" (dphi/dn = 0: seabed, wall, rigid lid) or "zero" (phi = 0: the high-frequency
        free surface).

    Returns
    -------
    (3, 3) float, kg: ``Delta M = +-W (I + n n^T) W / (32 pi rho h^3)``, ``W = M_a + rho V I``, upper sign
    for the rigid plane, so that ``M(h) = M_a + Delta M + O(h^-4)`` (``O(h^-5)`` for a body with a centre of symmetry at x0; M does
    not depend on the reference point) (the plane also couples
    rotation and translation, J and D; not given here).

    Derivation (the body's centre x0 at distance h from the plane, n its unit normal pointing from the
    plane into the fluid; normals of the body surface S out of the body, as in kbem):

    1. Far field. In unbounded fluid a translation U gives ``phi0 = U_j phi_j``, ``dphi_j/dn = n_j`` on S,
       with ``M_a[i, j] = -rho int_S phi_i n_j dS``. Far away the potential is a dipole,
       ``phi0 ~ -mu . r / r^3`` (r = x - x0), with ``4 pi rho mu = (M_a + rho V I) U = W U`` (Taylor's
       theorem on the dipole of a moving body; Landau-Lifshitz section 11). A sphere of radius a:
       ``M_a = 2/3 pi rho a^3``, ``V = 4/3 pi a^3``, ``mu = a^3 / 2 U``, the exact potential.
    2. Image. The plane's condition is met, far from the body, by the mirror dipole at
       ``x0* = x0 - 2 h n``: ``phi* = -mu* . r* / r*^3`` with ``mu* = s R mu``, ``R = I - 2 n n^T`` the
       reflection, s = +1 rigid (phi* is phi0 of the mirror point), s = -1 for phi = 0.
    3. The image's flow at the body. Over the body (size L << h) phi* is, to first order, a uniform
       stream ``w . r`` with ``w = grad phi*(x0) = (3 n n^T - I) mu* / (2 h)^3``; since
       ``(3 n n^T - I)(I - 2 n n^T) = -(I + n n^T)``, ``w = -s (I + n n^T) mu / (8 h^3)``.
    4. The body's answer. On S the potential becomes ``phi = phi0 + w . r - w_j phi_j``: the stream plus
       the body's own reflection of it (``dphi/dn`` on S stays ``U . n``).
    5. Energy. The plane adds nothing to ``T = -rho/2 int_S phi dphi/dn dS`` (dphi/dn = 0 or phi = 0 on
       it), so ``Delta T = -rho/2 int_S (w . r - w_j phi_j) U . n dS``. With ``int_S r_i n_j dS = V delta_ij``
       (divergence theorem) and ``int_S phi_j n_k dS = -M_a[j, k] / rho``:
       ``Delta T = -rho/2 w . (V U + M_a U / rho) = -rho/2 w . W U / rho = -2 pi rho w . mu``
       ``= 2 pi rho s mu^T (I + n n^T) mu / (8 h^3) = s U^T W (I + n n^T) W U / (64 pi rho h^3)``.
    6. ``Delta T = 1/2 U^T Delta M U`` gives ``Delta M = s W (I + n n^T) W / (32 pi rho h^3)``.

    Check: a sphere, ``W = 2 pi rho a^3 I``: ``Delta M / M_a = s 3/16 (a/h)^3 (I + n n^T)``, i.e.
    ``s 3/8 (a/h)^3`` across the plane and ``s 3/16 (a/h)^3`` along it, the classical leading terms
    (module docstring; :func:`sphere_plane`).

    Order of the error: the next terms are the image's stream varying across the body (its quadratic part,
    relative O(L/h)) and the body's quadrupole. For a body with a centre of symmetry placed at x0 (an
    ellipsoid) both vanish (the translation potentials are odd about x0, the quadratic stream is even), so
    the first neglected terms are the cubic part of the stream and the body's octupole, relative
    O((L/h)^2), and the image of the body's reflected field, relative O((L/h)^3); for a sphere only the
    last survives (the classical series goes on in (a/h)^6). For a body without a centre of symmetry the
    choice of x0 inside it changes Delta M at relative O(L/h).
    """
    kind = _kind(kind)
    rho = _length(rho, "rho", "kg/m^3")
    volume = _length(volume, "volume", "m^3")
    h = _length(h, "h")
    if isinstance(unbounded, SpatialInertia):
        if unbounded.rho is not None and abs(unbounded.rho - rho) > 1e-12 * rho:
            raise ReferenceRangeError(
                f"The unbounded tensor was computed with rho = {unbounded.rho:g} kg/m^3 but rho = {rho:g} "
                "kg/m^3 was given; pass the same density (or rescale the tensor with scaled_density).")
        Ma = np.array(unbounded.M, dtype=float)
    else:
        Ma = np.array(unbounded, dtype=float)
        if Ma.shape != (3, 3):
            raise ReferenceRangeError(
                f"Expected the unbounded tensor as a SpatialInertia or its (3, 3) translational block M (kg), "
                f"got shape {Ma.shape}.")
    if not np.all(np.isfinite(Ma)):
        raise ReferenceRangeError("The unbounded translational block M holds NaN or inf.")
    n = np.asarray(normal, dtype=float)
    if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
        raise ReferenceRangeError(f"Expected the plane's normal as a nonzero vector of shape (3,), got {normal!r}.")
    n = n / np.linalg.norm(n)
    W = 0.5 * (Ma + Ma.T) + rho * volume * np.eye(3)
    s = 1.0 if kind == "rigid" else -1.0
    return s * W @ (np.eye(3) + np.outer(n, n)) @ W / (32.0 * np.pi * rho * h**3)


@dataclass(frozen=True)
class EllipsoidPlane:
    """The change of an ellipsoid's translational added mass near a plane, to order h^-5 (kg).

    ``leading`` (3, 3) the dipole law (:func:`plane_dipole_correction`, order h^-3); ``next`` (3, 3) the
    order-h^-5 term (:func:`ellipsoid_plane`); ``total`` their sum. Body axes = the ellipsoid's principal
    axes; ``axes`` (3,) its semi-axes (m), ``normal`` (3,) the plane's unit normal, ``h`` the centre's
    distance from the plane (m), ``kind`` "rigid" or "zero", ``rho`` kg/m^3, ``unbounded`` Lamb's
    unbounded tensor about the centre.
    """

    axes: np.ndarray
    normal: np.ndarray
    h: float
    kind: str
    rho: float
    unbounded: SpatialInertia
    leading: np.ndarray
    next: np.ndarray

    def __post_init__(self):
        for name in ("axes", "normal", "leading", "next"):
            m = np.array(getattr(self, name), dtype=float)
            m.setflags(write=False)
            object.__setattr__(self, name, m)

    @property
    def total(self) -> np.ndarray:
        """``leading + next`` (kg): Delta M with an error of order h^-6 (relative (L / h)^3)."""
        return self.leading + self.next


def _inverse_distance_derivatives(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The second (3, 3) and fourth (3, 3, 3, 3) derivatives of 1 / |x| at x (1/m^3, 1/m^5)."""
    r = float(np.linalg.norm(x))
    eye = np.eye(3)
    xx = np.outer(x, x)
    d2 = 3.0 * xx / r**5 - eye / r**3
    pairs = ("ij,kl->ijkl", "ik,jl->ijkl", "il,jk->ijkl")
    d4 = 105.0 * np.einsum("ij,kl->ijkl", xx, xx) / r**9
    d4 -= 15.0 * sum(np.einsum(p, eye, xx) + np.einsum(p, xx, eye) for p in pairs) / r**7
    d4 += 3.0 * sum(np.einsum(p, eye, eye) for p in pairs) / r**5
    return d2, d4


def ellipsoid_plane(axes, normal, h: float, kind: str = "rigid", rho: float = 1025.0) -> EllipsoidPlane:
    """The change (kg) of the translational block of an ellipsoid near a plane, to order h^-5.

    ``axes`` (3,) the semi-axes (m) along the body x, y, z; ``normal`` (3,) the plane's normal in those
    axes (any direction: the ellipsoid may be tilted to the plane); ``h`` the distance (m) of the centre
    from the plane; ``kind`` "rigid" (dphi/dn = 0) or "zero" (phi = 0). Returns an
    :class:`EllipsoidPlane`; its ``total`` has an error of relative order (L / h)^3, L the largest
    semi-axis (the image of the body's answer to the image's flow).

    Derivation (notation of :func:`plane_dipole_correction`; x0 the centre, s = +1 rigid, -1 phi = 0):

    1. Reciprocity. To first order in the image, ``phi = phi0 + phi* + phi_r`` on S with phi* the mirror
       image of the whole phi0 (not only its dipole) and phi_r the body's answer to it. Green's second
       identity for the two decaying potentials phi_r, phi0 gives ``int_S phi_r dphi0/dn = -int_S phi0
       dphi*/dn``, so ``Delta T = -rho/2 int_S (phi* dphi0/dn - phi0 dphi*/dn) dS`` (error O(h^-6)).
    2. The body as a dipole density. The translation potential of an ellipsoid E is
       ``phi0 = mu . grad Psi`` with ``Psi(x) = 1 / V int_E dV' / |x - x'|`` the potential of E filled
       uniformly (Lamb section 114: ``phi_x ~ x int_lambda^inf ds / ((a^2 + s) Delta)``, which is
       ``d Psi / dx`` up to a constant: the derivative of the lower limit drops out because the integrand
       of Psi vanishes there); far away ``Psi -> 1 / r``, so mu is the dipole of step 1 of
       :func:`plane_dipole_correction`. Each volume element is a point dipole ``mu dV' / V`` and, for any
       g harmonic in E, ``int_S (g d/dn - (.) d g/dn) [m . grad 1/|x - x'|] dS = 4 pi m . grad g(x')``,
       so ``Delta T = -2 pi rho mu . <grad phi*>_E``, the volume average of the image's flow over E.
    3. The image. ``phi*(x) = s phi0(x*)`` is ``s (R mu) . grad Psi*`` with Psi* the potential of the
       mirror ellipsoid E*; both averages are moment expansions: ``<g>_E = g(x0) + 1/10 A_ij d_ij g(x0) +
       O(L^4)``, ``A = diag(a_i^2)`` (the second moments of a uniform ellipsoid are a_i^2 / 5), and
       ``Psi*(x) = f + 1/10 A*_ij d_ij f + O(L^4)``, ``f = 1 / |x - x0*|``, ``A* = R A R``.
    4. Hence, with the derivatives of f taken at ``x0 - x0* = 2 h n``,
       ``Delta T = -2 pi rho s mu^T H R mu``, ``H_kl = d_kl f + 1/10 (A + A*)_ij d_ijkl f``, and
       ``Delta M = -s W sym(H R) W / (4 pi rho)`` with ``W = M_a + rho V I``: the first term of H is the
       dipole law (``d_kl f R = -(I + n n^T) / (8 h^3)``), the second is ``next``. The third moments of E
       vanish (its centre of symmetry), so the neglected terms are O(h^-6) (step 1) and O(h^-7).

    A sphere has ``next = 0`` (``A = a^2 I`` and f is harmonic), as the exact series says (its next term
    is relative (a/h)^3). A spheroid (a, b, b) with its axis e: ``A = b^2 I + (a^2 - b^2) e e^T``, and
    on the line of centres ``d_e d_e d_kl f`` is a multiple of ``d_kl f``: relative to the dipole law
    ``next`` is ``+3/5 (a^2 - b^2) / h^2`` for e along n (all directions) and, for e along the plane,
    ``-9/20`` (along e), ``-3/20`` (across e, along the plane), ``-3/10`` (along n) times
    ``(a^2 - b^2) / h^2``. A body longer across the plane than along it feels the plane more than its
    dipole does (the near end is closer); one longer along the plane, less.
    """
    kind = _kind(kind)
    h = _length(h, "h")
    unbounded = lamb_ellipsoid(axes, rho)
    semi = np.array(axes, dtype=float)
    rho = float(unbounded.rho)
    n = np.asarray(normal, dtype=float)
    if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
        raise ReferenceRangeError(f"Expected the plane's normal as a nonzero vector of shape (3,), got {normal!r}.")
    n = n / np.linalg.norm(n)
    reach = float(np.sqrt(np.sum((semi * n) ** 2)))   # the support distance of the ellipsoid along n
    if h <= reach:
        raise ReferenceRangeError(
            f"The ellipsoid {tuple(semi)} m cuts the plane: its centre is h = {h:g} m from it but it reaches "
            f"{reach:g} m along the normal; give h > {reach:g} m.")
    volume = 4.0 / 3.0 * np.pi * float(np.prod(semi))
    leading = plane_dipole_correction(unbounded, rho, volume, n, h, kind)
    R = np.eye(3) - 2.0 * np.outer(n, n)
    A = np.diag(semi**2)
    _, d4 = _inverse_distance_derivatives(2.0 * h * n)
    H2 = 0.1 * np.einsum("ij,ijkl->kl", A + R @ A @ R, d4) @ R
    W = np.array(unbounded.M) + rho * volume * np.eye(3)
    s = 1.0 if kind == "rigid" else -1.0
    nxt = -s * W @ (0.5 * (H2 + H2.T)) @ W / (4.0 * np.pi * rho)
    return EllipsoidPlane(semi, n, h, kind, rho, unbounded, leading, nxt)
