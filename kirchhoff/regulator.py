"""The "Kirchhoff regulator" of thesis section 4.6: lowering a rigid body into the fluid.

A rigid-body simulator that knows nothing of the fluid integrates

    JJ_b dOmega/dt + ad*_Omega JJ_b Omega = M_a + M_f                      (4.7)

with JJ_b the rigid-body tensor, M_a the applied (non-fluid) wrench and M_f
the fluid's wrench. The body behaves as if immersed when M_f makes (4.7)
equivalent to Kirchhoff's equations of the total tensor JJ_c = JJ_b + JJ_f

    JJ_c dOmega/dt + ad*_Omega JJ_c Omega = M_a.                           (4.6)

By definition the fluid wrench is ``M_f = -(JJ_f dOmega/dt + ad*_Omega JJ_f
Omega)`` (subtract 4.6 from 4.7): it depends on the acceleration, which in
turn depends on M_f, an implicit relation. Solving it as the thesis does
(4.8-4.10): isolate dOmega/dt in both equations and subtract, which gives the
explicit

    M_f = (ad*_Omega JJ_b - JJ_b JJ_c^-1 ad*_Omega JJ_c) Omega + (JJ_b JJ_c^-1 - 1) M_a.   (4.10)

If only the sensed total M_s = M_a + M_f is available (a force sensor on the
rigid body, the thesis' BodyWrench), (4.16)-(4.18) with S0 = JJ_b JJ_c^-1 - 1:

    (1 + S0) M_f = [ad*_Omega, S0] JJ_c Omega + S0 M_s.                    (4.18)

All tensors are about the same body point O, body axes, order (omega, v);
wrenches are (moment about O in N m, force in N), body axes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kirchhoff.errors import InputError

from kirchhoff.forces import ForceModel, ForceSum
from kirchhoff.inertia import NotPositiveError, SpatialInertia
from kirchhoff.se3 import vector6 as _vec6, ad_star

__all__ = ["fluid_wrench", "KirchhoffRegulator"]


def fluid_wrench(fluid: SpatialInertia, Omega, Omega_dot) -> np.ndarray:
    """The ideal fluid's wrench on the body, ``-(JJ_f dOmega/dt + ad*_Omega JJ_f Omega)``.

    ``fluid`` is the fluid (added-mass) tensor JJ_f about O; Omega (rad/s,
    m/s) and dOmega/dt (rad/s^2, m/s^2) in body axes. Returns (moment about O
    in N m, force in N), body axes.
    """
    if not isinstance(fluid, SpatialInertia):
        raise InputError(f"`fluid` must be a SpatialInertia (the added-mass tensor), got {type(fluid).__name__}.")
    Omega = _vec6(Omega, "Omega")
    Omega_dot = _vec6(Omega_dot, "Omega_dot")
    JJf = fluid.matrix
    return -(JJf @ Omega_dot + ad_star(Omega) @ (JJf @ Omega))


@dataclass(frozen=True, eq=False)
class KirchhoffRegulator(ForceModel):
    """Force model giving a fluid-free rigid body the wrench M_a + M_f (eq. 4.10).

    Use it as the only force of a ``KirchhoffBody(body_tensor, (regulator,))``:
    the rigid body then moves as ``KirchhoffBody(body_tensor + fluid_tensor,
    applied)`` does.

    Attributes
    ----------
    body : SpatialInertia
        Rigid-body tensor JJ_b about O (symmetric positive definite).
    fluid : SpatialInertia
        Fluid tensor JJ_f (positive semi-definite); moved to ``body.point`` by eq. 2.17.
    applied : tuple
        The applied (non-fluid) force models, M_a.
    """

    body: SpatialInertia
    fluid: SpatialInertia
    applied: tuple = ()
    _S: np.ndarray = field(init=False, repr=False)
    _total: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("body", "fluid"):
            if not isinstance(getattr(self, name), SpatialInertia):
                raise InputError(f"KirchhoffRegulator.{name} must be a SpatialInertia, got "
                                 f"{type(getattr(self, name)).__name__}.")
        try:
            self.body.check_positive(definite=True)
            self.fluid.check_positive(definite=False)
        except NotPositiveError as err:
            raise NotPositiveError(f"KirchhoffRegulator: {err}") from None
        fluid = self.fluid.about(self.body.point)
        object.__setattr__(self, "fluid", fluid)
        applied = tuple(self.applied) if not hasattr(self.applied, "wrench") else (self.applied,)
        ForceSum(applied)
        object.__setattr__(self, "applied", applied)
        total = self.body.matrix + fluid.matrix
        # S = JJ_b JJ_c^-1 (4.12), JJ_c = JJ_b + JJ_f is positive definite since JJ_b is.
        S = np.linalg.solve(total.T, self.body.matrix.T).T
        object.__setattr__(self, "_S", S)
        object.__setattr__(self, "_total", total)

    @property
    def S(self) -> np.ndarray:
        """S = JJ_b JJ_c^-1 of eq. 4.12."""
        return self._S.copy()

    def fluid_part(self, Omega, applied_wrench) -> np.ndarray:
        """M_f of eq. 4.10 for the velocity Omega and the applied wrench M_a (body axes)."""
        Omega = _vec6(Omega, "Omega")
        Ma = _vec6(applied_wrench, "applied_wrench")
        A = ad_star(Omega)
        return (A @ (self.body.matrix @ Omega) - self._S @ (A @ (self._total @ Omega))
                + (self._S - np.eye(6)) @ Ma)

    def fluid_part_from_sensed(self, Omega, sensed_wrench) -> np.ndarray:
        """M_f of eq. 4.18 from the sensed total wrench M_s = M_a + M_f on the rigid body."""
        Omega = _vec6(Omega, "Omega")
        Ms = _vec6(sensed_wrench, "sensed_wrench")
        A = ad_star(Omega)
        S0 = self._S - np.eye(6)
        rhs = (A @ S0 - S0 @ A) @ (self._total @ Omega) + S0 @ Ms
        return np.linalg.solve(self._S, rhs)       # 1 + S0 = S

    def wrench(self, t, g, Omega) -> np.ndarray:
        """M_a + M_f: the total wrench on the rigid body (moment about O, force), body axes."""
        Ma = ForceSum(self.applied).wrench(t, g, Omega)
        return Ma + self.fluid_part(Omega, Ma)
