"""Generalized-force models: the right-hand side (M_O, F) of Kirchhoff's equations 2.23.

Every model has ``wrench(t, g, Omega) -> (6,)``: the moment about the body
reference point O (N m) and the force (N), both in BODY axes, ordered
(moment, force) like the momentum (pi, p). ``t`` is time in s, ``g`` the 4x4
pose ``[[R, b], [0, 1]]`` (body -> inertial), ``Omega = (omega, v)`` the body
velocity (rad/s, m/s) about O.

Models that are constant in time also return :class:`NumbaTerms` from
``numba_terms()``, which lets the compiled integrators evaluate them inside
the numba loop (fast path, > 1e6 RK4 steps/s). A model built on a Python
function of time returns None there and forces the slower Python loop.

Inertial axes: gravity is a parameter ``up`` (unit vector in inertial axes,
default ``(0, 0, 1)``: the inertial z axis points UP, away from the Earth, so
gravity pulls along -z). For the marine NED convention (z down) pass
``up=(0, 0, -1)``.
"""

from __future__ import annotations

import abc

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from kirchhoff.errors import InputError

__all__ = [
    "STANDARD_GRAVITY",
    "NumbaTerms",
    "ForceModel",
    "BodyWrench",
    "InertialWrench",
    "TimeInertialWrench",
    "TimeBodyWrench",
    "GravityBuoyancy",
    "LinearDamping",
    "QuadraticDamping",
    "ForceSum",
    "total_wrench",
]

#: Standard gravity, m/s^2.
STANDARD_GRAVITY = 9.80665


def _array(x, shape, name, unit) -> np.ndarray:
    a = np.array(x, dtype=float)
    if a.shape != shape:
        raise InputError(f"Expected `{name}` ({unit}) to have shape {shape}, got {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise InputError(f"`{name}` ({unit}) holds NaN or inf: {a!r}.")
    a.setflags(write=False)
    return a


def _check_state(g, Omega):
    g = np.asarray(g, dtype=float)
    Omega = np.asarray(Omega, dtype=float)
    if g.shape != (4, 4):
        raise InputError(f"Expected the pose `g` to be a 4x4 matrix [[R, b], [0, 1]], got shape {g.shape}.")
    if Omega.shape != (6,):
        raise InputError(f"Expected `Omega` to have shape (6,) ordered (omega, v), got {Omega.shape}.")
    return g, Omega


@dataclass(frozen=True, eq=False)
class NumbaTerms:
    """A sum of force models in the four-array form the numba kernels evaluate.

    ``body_wrench`` (6,) constant body-axes wrench; ``rows`` (k, 9) constant
    inertial forces F (N) and couples C (N m) at body points r (m) as rows
    ``[F, C, r]``; ``linear`` (6, 6) wrench ``-linear @ Omega``;
    ``quadratic`` (6, 6) wrench ``-quadratic @ (|Omega| * Omega)``.
    """

    body_wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    rows: np.ndarray = field(default_factory=lambda: np.zeros((0, 9)))
    linear: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))
    quadratic: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))

    def __post_init__(self):
        for name, shape in (("body_wrench", (6,)), ("linear", (6, 6)), ("quadratic", (6, 6))):
            a = np.ascontiguousarray(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise InputError(f"NumbaTerms.{name} must have shape {shape}, got {a.shape}.")
            object.__setattr__(self, name, a)
        rows = np.ascontiguousarray(self.rows, dtype=float).reshape(-1, 9)
        object.__setattr__(self, "rows", rows)

    def __add__(self, other: "NumbaTerms") -> "NumbaTerms":
        return NumbaTerms(
            self.body_wrench + other.body_wrench,
            np.concatenate([self.rows, other.rows]),
            self.linear + other.linear,
            self.quadratic + other.quadratic,
        )

    def kernel_arrays(self) -> tuple:
        """(body_wrench, rows, linear, quadratic) for the kernels, absent damping as (0, 0) arrays."""
        empty = np.zeros((0, 0))
        linear = self.linear if np.any(self.linear != 0.0) else empty
        quadratic = self.quadratic if np.any(self.quadratic != 0.0) else empty
        return self.body_wrench, self.rows, linear, quadratic

    @property
    def velocity_dependent(self) -> bool:
        """True if any damping term is present (the wrench depends on Omega)."""
        return bool(np.any(self.linear != 0.0) or np.any(self.quadratic != 0.0))

    def wrench(self, g, Omega) -> np.ndarray:
        """The same wrench as the kernels compute, in numpy (moment about O, force), body axes."""
        g, Omega = _check_state(g, Omega)
        R = g[:3, :3]
        out = self.body_wrench.copy()
        for F, C, r in zip(self.rows[:, :3], self.rows[:, 3:6], self.rows[:, 6:]):
            fb = R.T @ F
            out[:3] += R.T @ C + np.cross(r, fb)
            out[3:] += fb
        return out - self.linear @ Omega - self.quadratic @ (np.abs(Omega) * Omega)


class ForceModel(abc.ABC):
    """Base of the force models: ``wrench(t, g, Omega)`` in body axes, about O.

    Subclasses implement ``wrench``; those constant in time also implement
    ``numba_terms`` (the default returns None: Python path only).
    """

    @abc.abstractmethod
    def wrench(self, t: float, g, Omega) -> np.ndarray:
        """Implemented by every subclass."""

    def numba_terms(self) -> NumbaTerms | None:
        return None

    def __add__(self, other):
        if not hasattr(other, "wrench"):
            return NotImplemented
        return ForceSum((self, other))


@dataclass(frozen=True, eq=False)
class BodyWrench(ForceModel):
    """A constant wrench fixed in the body: ``(moment about O in N m, force in N)``, body axes."""

    value: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "value", _array(self.value, (6,), "value", "(N m, N), body axes"))

    def wrench(self, t, g, Omega):
        _check_state(g, Omega)
        return self.value.copy()

    def numba_terms(self):
        return NumbaTerms(body_wrench=self.value)


@dataclass(frozen=True, eq=False)
class InertialWrench(ForceModel):
    """A constant force (N) and couple (N m), both fixed in INERTIAL axes.

    The force acts at the body-fixed point ``point`` (m, body coordinates), so
    in body axes the wrench is ``(R^T C + point x R^T F, R^T F)`` about O.
    """

    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    couple: np.ndarray = field(default_factory=lambda: np.zeros(3))
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        object.__setattr__(self, "force", _array(self.force, (3,), "force", "N, inertial axes"))
        object.__setattr__(self, "couple", _array(self.couple, (3,), "couple", "N m, inertial axes"))
        object.__setattr__(self, "point", _array(self.point, (3,), "point", "m, body coordinates"))

    def wrench(self, t, g, Omega):
        return self.numba_terms().wrench(g, Omega)

    def numba_terms(self):
        return NumbaTerms(rows=np.concatenate([self.force, self.couple, self.point])[None, :])


@dataclass(frozen=True, eq=False)
class TimeInertialWrench(ForceModel):
    """A force and couple in INERTIAL axes given by a Python function of time.

    ``function(t) -> (force (3,) N, couple (3,) N m)``, inertial axes; the force
    acts at the body-fixed ``point`` (m). Python path only (not compiled).
    """

    function: Callable[[float], tuple]
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        if not callable(self.function):
            raise InputError(f"TimeInertialWrench needs a callable function(t) -> (force, couple), got {self.function!r}.")
        object.__setattr__(self, "point", _array(self.point, (3,), "point", "m, body coordinates"))

    def wrench(self, t, g, Omega):
        F, C = self.function(t)
        return InertialWrench(F, C, self.point).wrench(t, g, Omega)


@dataclass(frozen=True, eq=False)
class TimeBodyWrench(ForceModel):
    """A body-axes wrench given by a Python function of time, ``function(t) -> (6,)``.

    (moment about O in N m, force in N). Python path only (not compiled).
    """

    function: Callable[[float], np.ndarray]

    def __post_init__(self):
        if not callable(self.function):
            raise InputError(f"TimeBodyWrench needs a callable function(t) -> (6,), got {self.function!r}.")

    def wrench(self, t, g, Omega):
        _check_state(g, Omega)
        return _array(self.function(t), (6,), "function(t)", "(N m, N), body axes")


@dataclass(frozen=True, eq=False)
class GravityBuoyancy(ForceModel):
    """Weight ``m g`` at the centre of gravity and buoyancy ``rho V g`` at the centre of buoyancy.

    Parameters
    ----------
    mass : float
        Body mass m in kg (the dry mass, without added mass).
    volume : float
        Displaced volume V in m^3.
    center_of_gravity, center_of_buoyancy : (3,)
        r_G and r_B in m, body coordinates (relative to the body frame origin;
        the moments are taken about O = the frame origin).
    rho : float
        Fluid density in kg/m^3, default 1025 (sea water).
    gravity : float
        g in m/s^2, default 9.80665.
    up : (3,)
        Unit vector pointing UP in inertial axes, default (0, 0, 1) (z up).

    In inertial axes the weight is ``-m g up`` at r_G and the buoyancy
    ``+rho V g up`` at r_B. A bottom-heavy body has r_G below r_B and is
    righted towards upright.
    """

    mass: float
    volume: float
    center_of_gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    center_of_buoyancy: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rho: float = 1025.0
    gravity: float = STANDARD_GRAVITY
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def __post_init__(self):
        for name, unit in (("mass", "kg"), ("volume", "m^3"), ("rho", "kg/m^3"), ("gravity", "m/s^2")):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise InputError(f"GravityBuoyancy.{name} must be a finite non-negative number of {unit}, got {v!r}.")
            object.__setattr__(self, name, float(v))
        object.__setattr__(self, "center_of_gravity",
                           _array(self.center_of_gravity, (3,), "center_of_gravity", "m, body coordinates"))
        object.__setattr__(self, "center_of_buoyancy",
                           _array(self.center_of_buoyancy, (3,), "center_of_buoyancy", "m, body coordinates"))
        up = _array(self.up, (3,), "up", "unit vector, inertial axes")
        n = np.linalg.norm(up)
        if abs(n - 1.0) > 1e-9:
            raise InputError(f"`up` must be a unit vector in inertial axes, got norm {n:.6g}; pass up / |up|.")
        object.__setattr__(self, "up", up)

    @property
    def weight(self) -> float:
        """m g in N."""
        return self.mass * self.gravity

    @property
    def buoyancy(self) -> float:
        """rho V g in N."""
        return self.rho * self.volume * self.gravity

    def potential(self, g) -> float:
        """Potential energy (J) whose negative gradient is this wrench:
        ``m g up . (b + R r_G) - rho V g up . (b + R r_B)``, zero at the inertial origin."""
        g = np.asarray(g, dtype=float)
        if g.shape != (4, 4):
            raise InputError(f"Expected the pose `g` to be a 4x4 matrix [[R, b], [0, 1]], got shape {g.shape}.")
        R, b = g[:3, :3], g[:3, 3]
        return float(self.weight * self.up @ (b + R @ self.center_of_gravity)
                     - self.buoyancy * self.up @ (b + R @ self.center_of_buoyancy))

    def numba_terms(self):
        zero = np.zeros(3)
        rows = np.array([
            np.concatenate([-self.weight * self.up, zero, self.center_of_gravity]),
            np.concatenate([self.buoyancy * self.up, zero, self.center_of_buoyancy]),
        ])
        return NumbaTerms(rows=rows)

    def wrench(self, t, g, Omega):
        return self.numba_terms().wrench(g, Omega)


@dataclass(frozen=True, eq=False)
class LinearDamping(ForceModel):
    """Linear damping ``W = -matrix @ Omega`` (6x6, thesis order (omega, v); N m s, N s, ...)."""

    matrix: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "matrix", _array(self.matrix, (6, 6), "matrix", "6x6 damping, order (omega, v)"))

    def wrench(self, t, g, Omega):
        _, Omega = _check_state(g, Omega)
        return -self.matrix @ Omega

    def numba_terms(self):
        return NumbaTerms(linear=self.matrix)


@dataclass(frozen=True, eq=False)
class QuadraticDamping(ForceModel):
    """Quadratic (Fossen-style) damping ``W = -matrix @ (|Omega| * Omega)``, elementwise |.|.

    ``matrix`` is 6x6 in the thesis order (omega, v); for a diagonal matrix,
    component i is ``-matrix[i, i] |Omega_i| Omega_i``.
    """

    matrix: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "matrix", _array(self.matrix, (6, 6), "matrix", "6x6 damping, order (omega, v)"))

    def wrench(self, t, g, Omega):
        _, Omega = _check_state(g, Omega)
        return -self.matrix @ (np.abs(Omega) * Omega)

    def numba_terms(self):
        return NumbaTerms(quadratic=self.matrix)


@dataclass(frozen=True, eq=False)
class ForceSum(ForceModel):
    """The sum of several force models (a tuple); compiled if every term is."""

    models: tuple

    def __post_init__(self):
        models = tuple(self.models)
        for m in models:
            if not callable(getattr(m, "wrench", None)):
                raise InputError(f"Every force model needs a method wrench(t, g, Omega); {m!r} has none.")
        object.__setattr__(self, "models", models)

    def wrench(self, t, g, Omega):
        g, Omega = _check_state(g, Omega)
        out = np.zeros(6)
        for m in self.models:
            out += m.wrench(t, g, Omega)
        return out

    def numba_terms(self):
        total = NumbaTerms()
        for m in self.models:
            terms = m.numba_terms() if hasattr(m, "numba_terms") else None
            if terms is None:
                return None
            total = total + terms
        return total


def total_wrench(forces, t, g, Omega) -> np.ndarray:
    """Sum of ``wrench(t, g, Omega)`` over an iterable of models (moment about O, force), body axes."""
    return ForceSum(tuple(forces)).wrench(t, g, Omega)
