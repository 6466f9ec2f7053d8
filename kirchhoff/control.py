"""Linear velocity control of a fully actuated body (thesis chapter 5.1).

Linearising Kirchhoff's equations 2.23 about a constant velocity Omega0
(body axes, about O, order (omega, v)), eq. 5.1:

    JJ dOmega' + ad*_{dOmega} JJ Omega0 + ad*_{Omega0} JJ dOmega = dM,

written (5.2) as ``JJ dOmega' + K dOmega = dM`` with (5.5)-(5.7)

    K = K0 + ad*_{Omega0} JJ,   K0 = -[[pi0 x, p0 x], [p0 x, 0]],
    (pi0, p0) = JJ Omega0 = (J w0 + D v0, D^T w0 + M v0),

since ``ad*_{dOmega} P0 = (dw x pi0 + du x p0, dw x p0) = K0 dOmega``. The
state matrix of the free linear system (5.8) is therefore ``A = -JJ^-1 K``
(``dOmega' = A dOmega``), the Jacobian of the right-hand side
JJ^-1(W - ad*_Omega JJ Omega) at Omega0. NB: the thesis calls K the matrix of
5.7 (it sits on the left-hand side with a plus sign); here ``K`` is exactly
that matrix and the state matrix is named ``A``.

Pole placement (5.9)-(5.10): the control wrench ``dM = L dOmega + dM1`` with
``L = K + JJ P`` gives the closed loop ``dOmega' = P dOmega + JJ^-1 dM1``, so
the poles are eig(P); choose P with eigenvalues of negative real part, e.g.
``P = diag(-rates)``.

For Omega0 to be a steady motion the wrench ``ad*_{Omega0} JJ Omega0`` must
be supplied (zero for the steady motions of the free body, e.g. translations
along principal axes of M); :class:`VelocityController` adds it as a
feed-forward, so the complete control law of figure 5.1 is

    W = ad*_{Omega0} JJ Omega0 + L (Omega_measured - Omega0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kirchhoff.errors import InputError

from kirchhoff.dynamics import KirchhoffBody
from kirchhoff.forces import ForceModel, NumbaTerms
from kirchhoff.inertia import SpatialInertia
from kirchhoff.integrators import check_Omega
from kirchhoff.se3 import ad_star, hat

__all__ = [
    "Linearization",
    "linearize",
    "pole_placement",
    "VelocityController",
    "SteadyMotion",
    "steady_motions",
]


def _tensor(body) -> np.ndarray:
    if isinstance(body, KirchhoffBody):
        return body.matrix
    if isinstance(body, SpatialInertia):
        return KirchhoffBody(body).matrix       # checks positive definiteness
    raise InputError(f"Expected a KirchhoffBody or a SpatialInertia (total tensor), got {type(body).__name__}.")


@dataclass(frozen=True, eq=False)
class Linearization:
    """Kirchhoff's equations linearised about the constant velocity Omega0 (eqs. 5.1-5.8).

    Attributes
    ----------
    Omega0 : (6,) rad/s, m/s, body axes
    JJ : (6, 6) total tensor
    K0 : (6, 6) eq. 5.6
    K : (6, 6) eq. 5.7, ``JJ dOmega' + K dOmega = dM``
    A : (6, 6) ``-JJ^-1 K``, the state matrix (Jacobian of dOmega/dt)
    feedforward : (6,) ``ad*_{Omega0} JJ Omega0``, the wrench that holds Omega0
    eigenvalues : (6,) complex, eig(A), 1/s
    """

    Omega0: np.ndarray
    JJ: np.ndarray
    K0: np.ndarray
    K: np.ndarray
    A: np.ndarray
    feedforward: np.ndarray
    eigenvalues: np.ndarray

    @property
    def growth_rate(self) -> float:
        """Largest real part of eig(A), 1/s (> 0: unstable)."""
        return float(np.max(self.eigenvalues.real))


def linearize(body, Omega0) -> Linearization:
    """Linearise eq. 2.23 about Omega0 (the inertial terms only; forces are not included).

    ``body`` is a KirchhoffBody or the total SpatialInertia. See the module docstring.
    """
    JJ = _tensor(body)
    Omega0 = check_Omega(Omega0)
    P0 = JJ @ Omega0
    K0 = -np.block([[hat(P0[:3]), hat(P0[3:])], [hat(P0[3:]), np.zeros((3, 3))]])   # eq. 5.6
    K = K0 + ad_star(Omega0) @ JJ                                                      # eq. 5.7
    A = -np.linalg.solve(JJ, K)                                                        # eq. 5.8
    return Linearization(Omega0, JJ.copy(), K0, K, A, ad_star(Omega0) @ P0, np.linalg.eigvals(A))


def _poles_matrix(P) -> np.ndarray:
    P = np.asarray(P)
    if P.shape == (6,):
        P = np.diag(P)
    if P.shape != (6, 6):
        raise InputError(
            f"Expected the closed-loop matrix P as (6, 6), or its diagonal (6,) of poles in 1/s, got {P.shape}."
        )
    if np.iscomplexobj(P):
        raise InputError("P must be real; give complex pole pairs as a real 2x2 block [[a, b], [-b, a]].")
    return P.astype(float)


def pole_placement(lin: Linearization, P) -> np.ndarray:
    """The feedback gain ``L = K + JJ P`` of eq. 5.10 (closed loop dOmega' = P dOmega).

    ``P`` (6, 6), or a (6,) vector of real poles (1/s) for P = diag(poles).
    Returns L (6x6; N m s, N s, ...), the wrench being ``L dOmega``.
    """
    if not isinstance(lin, Linearization):
        raise InputError(f"Expected a Linearization from linearize(), got {type(lin).__name__}.")
    return lin.K + lin.JJ @ _poles_matrix(P)


@dataclass(frozen=True, eq=False)
class VelocityController(ForceModel):
    """The linear control loop of figure 5.1 as a force model.

    ``W = feedforward + L (Omega_measured - Omega0)`` with ``L = K + JJ P``
    (eq. 5.10) and the feed-forward ``ad*_{Omega0} JJ Omega0`` that makes
    Omega0 an equilibrium. Used as a force model it measures the true Omega
    (compiled in numba: a constant body wrench plus a linear "damping"
    ``-L``); with inertial navigation use :meth:`command` on the estimate.

    Attributes
    ----------
    inertia : SpatialInertia  total tensor JJ (body + fluid) about O
    Omega0 : (6,)  commanded velocity, body axes (rad/s, m/s)
    P : (6, 6) or (6,)  closed-loop matrix (poles, 1/s)
    feedforward : bool  include ad*_{Omega0} JJ Omega0 (default True)
    """

    inertia: SpatialInertia
    Omega0: np.ndarray
    P: np.ndarray
    feedforward: bool = True
    linearization: Linearization = field(init=False, repr=False)
    L: np.ndarray = field(init=False, repr=False)
    _bias: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        lin = linearize(self.inertia, self.Omega0)
        P = _poles_matrix(self.P)
        object.__setattr__(self, "Omega0", lin.Omega0)
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "linearization", lin)
        object.__setattr__(self, "L", pole_placement(lin, P))
        ff = lin.feedforward if self.feedforward else np.zeros(6)
        object.__setattr__(self, "_bias", ff)

    def command(self, Omega_measured) -> np.ndarray:
        """Control wrench (moment about O N m, force N), body axes, for a measured/estimated Omega."""
        return self._bias + self.L @ (check_Omega(Omega_measured, "Omega_measured") - self.Omega0)

    def wrench(self, t, g, Omega):
        return self.command(Omega)

    def numba_terms(self):
        # W = (ff - L Omega0) + L Omega = body wrench - (-L) Omega.
        return NumbaTerms(body_wrench=self._bias - self.L @ self.Omega0, linear=-self.L)


@dataclass(frozen=True, eq=False)
class SteadyMotion:
    """A steady translation of the free body along a principal axis of M, and its stability.

    Attributes
    ----------
    axis : (3,) unit principal axis of M, body axes
    mass : float  eigenvalue of M along it, kg
    Omega0 : (6,) (0, speed * axis)
    eigenvalues : (6,) complex, eig(-JJ^-1 K), 1/s
    growth_rate : float  largest real part, 1/s
    stable : bool  True if no eigenvalue has a real part above tol (neutral counts as stable)
    """

    axis: np.ndarray
    mass: float
    Omega0: np.ndarray
    eigenvalues: np.ndarray
    growth_rate: float
    stable: bool


def steady_motions(body, speed: float = 1.0, tol: float = 1e-6) -> tuple:
    """Steady translations along the principal axes of M and their linear stability.

    With omega = 0 and v along an eigenvector of M, ``ad*_Omega JJ Omega =
    (v x M v, 0) = 0``: a steady motion of the free body for any D (the
    coupling changes its stability, not its existence). ``speed`` in m/s,
    ``tol`` (relative to the largest |eigenvalue|) separates unstable from
    neutral; it is well above round-off because the double zero eigenvalues
    of an axisymmetric body (a Jordan block) are computed only to ~sqrt(eps). Sorted by the mass along the axis, ascending. For a prolate
    spheroid (smallest added mass along the long axis) the long-axis
    translation is unstable (the Munk moment); the short-axis ones are neutral.
    """
    JJ = _tensor(body)
    if not np.isfinite(speed) or speed <= 0:
        raise InputError(f"`speed` must be a positive number of m/s, got {speed!r}.")
    masses, axes = np.linalg.eigh(JJ[3:, 3:])
    out = []
    for m, e in zip(masses, axes.T):
        Omega0 = np.concatenate([np.zeros(3), speed * e])
        lin = linearize(SpatialInertia(JJ), Omega0)
        lam = lin.eigenvalues
        scale = max(np.abs(lam).max(), 1e-300)
        rate = lin.growth_rate
        out.append(SteadyMotion(e, float(m), Omega0, lam, rate, bool(rate <= tol * scale)))
    return tuple(out)
