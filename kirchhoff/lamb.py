"""Lamb's closed-form added mass of an ellipsoid (thesis section 2.4.1, Lamb 1932 sections 114-115).

An ellipsoid with semi-axes l1, l2, l3 (m) along the body x, y, z axes has
three mirror planes, so about its centre the fluid tensor is diagonal,
``JJ = diag(J1, J2, J3, M1, M2, M3)`` (thesis order (omega, v)), with D = 0.
With V = 4/3 pi l1 l2 l3 and

    alpha0 = l1 l2 l3 int_0^inf dl / ((l1^2 + l) Delta),   Delta = sqrt((l1^2+l)(l2^2+l)(l3^2+l)),

and beta0, gamma0 likewise (l2, l3 in the first factor):

    M1 = alpha0 / (2 - alpha0) rho V,
    J1 = 1/5 (l2^2 - l3^2)^2 (gamma0 - beta0) / (2 (l2^2 - l3^2) + (l2^2 + l3^2)(beta0 - gamma0)) rho V

and cyclically. (The extracted thesis text garbles the numerator of J1; it is
``(l2^2 - l3^2)^2 (gamma0 - beta0)``.)

Numerics. With Carlson's symmetric integral
``R_D(x, y, z) = 3/2 int_0^inf dt / ((t + z) sqrt((t+x)(t+y)(t+z)))``,
``alpha0 = 2/3 l1 l2 l3 R_D(l2^2, l3^2, l1^2)`` exactly (scipy.special.elliprd).
J1 has a removable 0/0 at l2 = l3. Writing

    gamma0 - beta0 = (l2^2 - l3^2) K23,   K23 = l1 l2 l3 int_0^inf dl / ((l2^2+l)(l3^2+l) Delta),

gives the form used here, free of cancellation and finite at l2 = l3:

    J1 = 1/5 (l2^2 - l3^2)^2 K23 / (2 - (l2^2 + l3^2) K23) rho V.

The denominator is positive: (l2^2 + l3^2) K23 < beta0 + gamma0 = 2 - alpha0 < 2.
K23 is a Carlson R-function without a scipy routine; it is evaluated by
adaptive quadrature after the substitution l = s^2 / (1 - s)^2 (smooth, finite
interval), to about 1e-13 relative accuracy.
"""

from __future__ import annotations

from kirchhoff.errors import InputError, KbemError
import numpy as np
from scipy import integrate, special

from kirchhoff.inertia import SpatialInertia

__all__ = ["lamb_ellipsoid", "ellipsoid_integrals", "spheroid_k_factors", "EllipsoidAxesError"]


class EllipsoidAxesError(KbemError, ValueError):
    """Semi-axes of an ellipsoid that are not three positive finite lengths."""


def _axes(axes) -> np.ndarray:
    a = np.asarray(axes, dtype=float)
    if a.shape != (3,):
        raise EllipsoidAxesError(
            f"Expected the semi-axes (l1, l2, l3) in m as a shape (3,) array, got shape {a.shape}."
        )
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise EllipsoidAxesError(
            f"Ellipsoid semi-axes must be positive finite lengths in m, got {a.tolist()}. "
            "Give semi-axes (half the overall lengths), all > 0."
        )
    return a


def _rho(rho) -> float:
    r = float(rho)
    if not np.isfinite(r) or r <= 0:
        raise InputError(f"rho must be a positive finite density in kg/m^3 (sea water 1025), got {rho!r}.")
    return r


def _alpha0(l: np.ndarray) -> float:
    """alpha0 for the first axis of ``l`` (Carlson form, exact)."""
    return float(2.0 / 3.0 * l[0] * l[1] * l[2] * special.elliprd(l[1] ** 2, l[2] ** 2, l[0] ** 2))


def _pair_integral(l: np.ndarray, i: int, j: int) -> float:
    """K_ij = l1 l2 l3 int_0^inf dl / ((li^2 + l)(lj^2 + l) Delta), for i != j.

    Evaluated in the scale-free variable l = L^2 u with L = max(l), u = s^2/(1-s)^2.
    """
    L = float(np.max(l))
    q = (l / L) ** 2
    k = 3 - i - j  # the remaining index

    def integrand(s: float) -> float:
        if s >= 1.0:
            return 0.0
        u = s * s / (1.0 - s) ** 2
        du = 2.0 * s / (1.0 - s) ** 3
        return du / ((q[i] + u) ** 1.5 * (q[j] + u) ** 1.5 * np.sqrt(q[k] + u))

    val, _ = integrate.quad(integrand, 0.0, 1.0, epsabs=0.0, epsrel=1e-13, limit=200)
    # Undo the scaling: l1 l2 l3 / L^5 times the integral in u.
    return float(np.prod(l / L) * val / L**2)


def ellipsoid_integrals(axes) -> tuple[float, float, float]:
    """Lamb's (alpha0, beta0, gamma0) for semi-axes (l1, l2, l3) in m; dimensionless, summing to 2."""
    l = _axes(axes)
    return (_alpha0(l), _alpha0(l[[1, 2, 0]]), _alpha0(l[[2, 0, 1]]))


def lamb_ellipsoid(axes, rho: float = 1025.0) -> SpatialInertia:
    """Fluid tensor of an ellipsoid about its centre, principal axes along x, y, z.

    Parameters
    ----------
    axes : (3,) float
        Semi-axes (l1, l2, l3) in m along the body x, y, z axes.
    rho : float
        Fluid density in kg/m^3 (default 1025, sea water).

    Returns
    -------
    SpatialInertia
        ``diag(J1, J2, J3, M1, M2, M3)`` (order (omega, v); J in kg m^2, M in kg),
        point = (0, 0, 0) the centre, the given rho, label "Lamb ellipsoid".
    """
    l = _axes(axes)
    rho = _rho(rho)
    V = 4.0 / 3.0 * np.pi * np.prod(l)
    a0 = ellipsoid_integrals(l)
    M = np.array([a / (2.0 - a) for a in a0]) * rho * V
    J = np.zeros(3)
    for axis, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        K = _pair_integral(l, i, j)
        d = l[i] ** 2 - l[j] ** 2
        s = l[i] ** 2 + l[j] ** 2
        J[axis] = 0.2 * d * d * K / (2.0 - s * K) * rho * V
    return SpatialInertia(np.diag(np.concatenate([J, M])), np.zeros(3), rho, "Lamb ellipsoid")


def spheroid_k_factors(a_over_b) -> tuple[float, float, float]:
    """Lamb's inertia coefficients (k1, k2, k') of a spheroid with semi-axes (a, b, b).

    ``a`` is the semi-axis of revolution. ``k1 = M1 / (rho V)`` (translation
    along the axis), ``k2 = M2 / (rho V)`` (transverse translation),
    ``k' = J2 / I_f`` (rotation about a transverse axis through the centre),
    with ``I_f = rho V (a^2 + b^2) / 5`` the moment of inertia of the displaced
    fluid about that axis. ``a_over_b > 1`` is prolate (Lamb's table: a/b = 2
    gives 0.210, 0.704, 0.240), ``< 1`` oblate, ``= 1`` the sphere (1/2, 1/2, 0).
    Dimensionless; independent of size and rho.
    """
    r = float(a_over_b)
    if not np.isfinite(r) or r <= 0:
        raise EllipsoidAxesError(f"a_over_b must be a positive finite ratio of semi-axes, got {a_over_b!r}.")
    t = lamb_ellipsoid([r, 1.0, 1.0], rho=1.0)
    V = 4.0 / 3.0 * np.pi * r
    I_fluid = V * (r**2 + 1.0) / 5.0
    return (float(t.M[0, 0] / V), float(t.M[1, 1] / V), float(t.J[1, 1] / I_fluid))
