"""Kirchhoff's equations of a rigid body in an ideal fluid (thesis eqs. 2.4, 2.22, 2.23).

State: the pose ``g = [[R, b], [0, 1]]`` (body -> inertial, ``dg/dt = g
twist_matrix(Omega)``, eq. 2.4) and the body velocity ``Omega = (omega, v)``
(rad/s, m/s) of the body reference point O, in body axes. ``JJ`` is the TOTAL
tensor (rigid body + fluid) about O, seed order (omega, v).

Momentum ``P = JJ Omega = (pi, p)``: pi the angular impulse about O (kg m^2/s),
p the linear impulse (kg m/s), body axes. Eq. 2.23:

    dP/dt + ad*_Omega P = W,     ad*_Omega = [[w x, u x], [0, w x]],

with W = (M_O, F) the external wrench in body axes. Explicitly
``dpi/dt = pi x w + p x v + M_O`` and ``dp/dt = p x w + F``.

Invariants of the free motion (W = 0):

* the energy ``T = 1/2 Omega . JJ Omega`` (dT/dt = Omega . W);
* the Casimirs ``C1 = |p|^2`` and ``C2 = p . pi``. Proof from the component
  form: ``dC1/dt = 2 p . (p x w + F) = 2 p . F`` and
  ``dC2/dt = (p x w) . pi + p . (pi x w + p x v + M_O)
  = w . (pi x p) + w . (p x pi) + 0 + p . M_O = p . M_O + F . pi``,
  both zero for W = 0, for any JJ;
* the inertial impulse ``(R pi + b x R p, R p)`` = ``Ad_{g^-1}^T P`` (angular
  impulse about the inertial origin, linear impulse, inertial axes): its rate
  is the external wrench transported to the inertial frame, zero when free.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kirchhoff.errors import InputError
import scipy.linalg

from kirchhoff.forces import ForceSum, NumbaTerms
from kirchhoff.inertia import NotPositiveError, SpatialInertia
from kirchhoff.se3 import vector6 as _vec6, ad_star

__all__ = [
    "KirchhoffBody",
    "energy",
    "casimirs",
    "inertial_impulse",
]


def _pose(g) -> np.ndarray:
    g = np.asarray(g, dtype=float)
    if g.shape != (4, 4):
        raise InputError(f"Expected the pose `g` to be a 4x4 matrix [[R, b], [0, 1]], got shape {g.shape}.")
    return g


@dataclass(frozen=True, eq=False)
class KirchhoffBody:
    """A rigid body in an ideal fluid with external force models.

    Attributes
    ----------
    inertia : SpatialInertia
        The TOTAL tensor JJ = body + fluid about the body reference point O,
        seed order (omega, v); must be symmetric positive definite.
    forces : tuple
        Force models (``wrench(t, g, Omega)``, body axes, about O), see
        :mod:`kirchhoff.forces`. Empty: the free Kirchhoff motion 2.22.
    """

    inertia: SpatialInertia
    forces: tuple = ()
    _cho: tuple = field(init=False, repr=False)
    _inverse: np.ndarray = field(init=False, repr=False)
    _force_sum: ForceSum = field(init=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.inertia, SpatialInertia):
            raise InputError(
                f"KirchhoffBody.inertia must be a SpatialInertia (body + fluid), got {type(self.inertia).__name__}; "
                "wrap a 6x6 matrix as SpatialInertia(matrix, point)."
            )
        try:
            self.inertia.check_positive(definite=True)
        except NotPositiveError as err:
            raise NotPositiveError(
                f"KirchhoffBody needs a symmetric positive definite total tensor (rigid body + fluid): {err}"
            ) from None
        forces = tuple(self.forces) if not hasattr(self.forces, "wrench") else (self.forces,)
        object.__setattr__(self, "forces", forces)
        object.__setattr__(self, "_force_sum", ForceSum(forces))  # validates that each has a wrench method
        JJ = np.ascontiguousarray(0.5 * (self.inertia.matrix + self.inertia.matrix.T))
        cho = scipy.linalg.cho_factor(JJ)
        inv = scipy.linalg.cho_solve(cho, np.eye(6))
        inv = 0.5 * (inv + inv.T)
        inv.setflags(write=False)
        object.__setattr__(self, "_cho", cho)
        object.__setattr__(self, "_inverse", inv)

    # -- the tensor ---------------------------------------------------------------
    @property
    def matrix(self) -> np.ndarray:
        """JJ (6x6, seed order), read-only."""
        return self.inertia.matrix

    @property
    def inverse(self) -> np.ndarray:
        """JJ^-1 (6x6), from the Cholesky factor, read-only."""
        return self._inverse

    def with_forces(self, *forces) -> "KirchhoffBody":
        """The same tensor with other force models."""
        return KirchhoffBody(self.inertia, tuple(forces))

    # -- forces ---------------------------------------------------------------------
    def wrench(self, t: float, g, Omega) -> np.ndarray:
        """Sum of the force models' wrenches (moment about O, force), body axes."""
        return self._force_sum.wrench(t, _pose(g), _vec6(Omega, "Omega"))

    def numba_terms(self) -> NumbaTerms | None:
        """The forces in compiled form, or None if one of them is a Python function."""
        return self._force_sum.numba_terms()

    # -- equations of motion --------------------------------------------------------------
    def momentum(self, Omega) -> np.ndarray:
        """P = JJ Omega = (pi about O, p), body axes."""
        return self.matrix @ _vec6(Omega, "Omega")

    def velocity(self, P) -> np.ndarray:
        """Omega = JJ^-1 P (Cholesky solve)."""
        return scipy.linalg.cho_solve(self._cho, _vec6(P, "P"))

    def acceleration(self, t: float, g, Omega, extra_wrench=None) -> np.ndarray:
        """dOmega/dt = JJ^-1 (W - ad*_Omega JJ Omega), eq. 2.23 (rad/s^2, m/s^2, body axes).

        ``extra_wrench`` (6,) is added to the force models' wrench if given.
        """
        Omega = _vec6(Omega, "Omega")
        W = self.wrench(t, g, Omega)
        if extra_wrench is not None:
            W = W + _vec6(extra_wrench, "extra_wrench")
        return self._inverse @ (W - ad_star(Omega) @ (self.matrix @ Omega))

    def momentum_rate(self, t: float, g, P, extra_wrench=None) -> np.ndarray:
        """dP/dt = W - ad*_Omega P with Omega = JJ^-1 P: the momentum form of eq. 2.23."""
        P = _vec6(P, "P")
        Omega = self.velocity(P)
        W = self.wrench(t, g, Omega)
        if extra_wrench is not None:
            W = W + _vec6(extra_wrench, "extra_wrench")
        return W - ad_star(Omega) @ P

    def energy(self, Omega) -> float:
        """Kinetic energy of body + fluid, T = 1/2 Omega . JJ Omega, J."""
        return self.inertia.energy(_vec6(Omega, "Omega"))

    def casimirs(self, Omega) -> np.ndarray:
        """(|p|^2, p . pi) of P = JJ Omega; conserved by the free motion (module docstring)."""
        return casimirs(self.momentum(Omega))

    def inertial_impulse(self, g, Omega) -> np.ndarray:
        """(R pi + b x R p, R p): impulse about the inertial origin, inertial axes."""
        return inertial_impulse(_pose(g), self.momentum(Omega))


def energy(JJ, velocities) -> np.ndarray:
    """T = 1/2 Omega . JJ Omega for an (n, 6) array of velocities, J."""
    V = np.asarray(velocities, dtype=float)
    return 0.5 * np.einsum("ni,ij,nj->n", V, np.asarray(JJ, dtype=float), V)


def casimirs(momenta) -> np.ndarray:
    """(|p|^2, p . pi) of momenta (6,) or (n, 6) ordered (pi, p); shape (2,) or (n, 2)."""
    P = np.asarray(momenta, dtype=float)
    if P.shape[-1] != 6:
        raise InputError(f"Expected momenta of shape (6,) or (n, 6) ordered (pi, p), got {P.shape}.")
    pi, p = P[..., :3], P[..., 3:]
    return np.stack([np.sum(p * p, axis=-1), np.sum(p * pi, axis=-1)], axis=-1)


def inertial_impulse(poses, momenta) -> np.ndarray:
    """Ad_{g^-1}^T P = (R pi + b x R p, R p) for a pose (4, 4) or poses (n, 4, 4).

    The angular impulse about the inertial origin and the linear impulse, both
    in inertial axes (kg m^2/s, kg m/s); constant for the free motion.
    """
    g = np.asarray(poses, dtype=float)
    P = np.asarray(momenta, dtype=float)
    R, b = g[..., :3, :3], g[..., :3, 3]
    Rpi = np.einsum("...ij,...j->...i", R, P[..., :3])
    Rp = np.einsum("...ij,...j->...i", R, P[..., 3:])
    return np.concatenate([Rpi + np.cross(b, Rp), Rp], axis=-1)
