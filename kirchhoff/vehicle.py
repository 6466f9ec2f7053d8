"""Internally actuated vehicles: a hull with rotors, propeller shells and sliding masses.

This is chapter 6 of the thesis (the "underwater screw") written once, for any
number of internal bodies on one-degree-of-freedom joints fixed in the hull.

Frames and ordering
-------------------
* The hull frame is the body frame of the base body. Its reference point O
  (``Vehicle.point``, m, hull coordinates) is where the hull velocity
  ``Omega = (omega, v)`` (rad/s, m/s, hull axes, velocity of O) is taken and
  where every tensor is expressed. All tensors are seed order (omega, v).
* Internal body k sits on joint k. Its tensors (rigid, and optionally fluid)
  are given in HULL axes with the body in its joint position ``q_k = 0``,
  about any point (``SpatialInertia.point``); they are moved to O by eq. 2.17.
* Joint k has a unit ``axis`` a (hull axes). A revolute joint turns the body
  by ``q_k`` (rad) about the line through ``point`` p along a; a prismatic
  joint slides it by ``q_k`` (m) along a. Its screw in the hull frame, about
  O, is ``s_k = (a, (p - O) x a)`` (revolute) or ``s_k = (0, a)`` (prismatic).
  A ``locked`` joint holds its body at ``q = 0`` (it has no coordinate).

Kinetic energy and G(q)
-----------------------
The body moves with the hull and its joint: its pose relative to the hull is
``h_k(q_k) = exp(q_k s_k)``. Its twist in its own frame is
``V_k = Ad_{h_k^-1} Omega + s_k qdot_k`` and its energy ``1/2 V_k^T I_k V_k``
with ``I_k`` its tensor at q = 0. Seen in the hull frame the same twist is
``Omega + s_k qdot_k`` (``Ad_h s = s``) and the tensor is

    I_k(q_k) = Ad_{h_k^-1}^T I_k Ad_{h_k^-1},   Ad_{h_k^-1} = exp(-q_k ad_{s_k}),

so with ``xi = (Omega, qdot)``, ``T = 1/2 xi^T G(q) xi`` and

    G_OO = sum_k I_k(q_k),  G_Oq[:, k] = I_k(q_k) s_k,  G_qq[k, k] = s_k^T I_k s_k.

The derivative is exact and analytic (no finite differences):

    dI_k/dq_k = -(ad_{s_k}^T I_k(q_k) + I_k(q_k) ad_{s_k}).

When is a spinning body's tensor constant in the hull frame?
------------------------------------------------------------
``dI_k/dq_k = 0`` exactly when ``I_k`` is invariant under every rotation
about its joint axis. For a fluid tensor this holds when the body has k-fold
rotational symmetry with k >= 3 about the joint axis (section 2.4.2: then
``J = J_a n n^T + J_t (1 - n n^T)``, the same for M, and
``D = D_a n n^T + D_t (1 - n n^T) + delta (n x)``, see
:func:`axisymmetric_tensor`), and the axis passes through the body's
symmetry centre. Then G does not depend on that joint angle and the
``-dT/dq`` term vanishes. Otherwise (a 2-bladed propeller, a tensor with
another pattern, a rotor whose centre of mass is off its axis, a sliding
mass) G(q) varies and the ``-dT/dq`` term is kept. :meth:`Vehicle.varying_joints`
says which joints G depends on.

``fluid_fixed_in_hull=True`` on a body freezes its fluid tensor in the hull
frame (the tensor used is ``I_fluid`` whatever q is): the assumption of
section 6.3. It is exact when the tensor is invariant (see above); for a
tensor that is not, it is a different mechanical system (still Lagrangian,
energy and impulse are still conserved), kept to reproduce the thesis.

Equations of motion
-------------------
With ``P = G xi = (P_O, P_q)``: the reduced Euler-Poincare equation of the
hull on SE(3) (eqs. 2.21-2.23) and Lagrange's equations (2.20) of the joints,

    d/dt P_O + ad*_Omega P_O = W          (W = (M_O, F) external, hull axes, about O)
    d/dt P_q - dT/dq         = tau        (motor torque N m / force N on each joint)

with ``dT/dq_k = 1/2 xi^T dG/dq_k xi``. The motor acts on the body with +tau
and on the hull with -tau (ideal motor, section 6.1); the reaction is in the
equations, not in W. Energy balance: ``dT/dt = Omega . W + qdot . tau``. With
W = 0 the inertial impulse ``Ad_{g^-1}^T P_O`` is conserved.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
from dataclasses import dataclass, field

import numpy as np

from kirchhoff.inertia import NotPositiveError, SpatialInertia
from kirchhoff.se3 import ad, hat

__all__ = [
    "VehicleError",
    "Joint",
    "InternalBody",
    "Vehicle",
    "axisymmetric_tensor",
    "underwater_screw",
    "JOINT_KINDS",
]

#: The joint types an internal body can sit on.
JOINT_KINDS = ("revolute", "prismatic", "locked")


class VehicleError(KbemError, ValueError):
    """A vehicle description that cannot make a valid mechanical system."""


def _vec3(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise VehicleError(f"Expected `{name}` to be 3 finite numbers (hull axes), got {x!r}.")
    return a


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (faster than np.cross for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    K = hat(axis)
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def _Ad(R: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Ad_(R, b) of eq. 2.6, ``[[R, 0], [(b x) R, R]]``."""
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[3:, :3] = hat(b) @ R
    out[3:, 3:] = R
    return out


def _add_body(G: np.ndarray, k: int, I: np.ndarray, s: np.ndarray) -> None:
    """Add joint k's body, tensor I (hull frame, about O) on screw s, to G: I on the hull block,
    I s in row/column 6 + k and s^T I s on the diagonal."""
    Is = I @ s
    G[:6, :6] += I
    G[:6, 6 + k] = Is
    G[6 + k, :6] = Is
    G[6 + k, 6 + k] = s @ Is


@dataclass(frozen=True)
class Joint:
    """A one-degree-of-freedom joint fixed in the hull.

    Attributes
    ----------
    kind : str
        ``"revolute"`` (q in rad), ``"prismatic"`` (q in m) or ``"locked"``.
    axis : (3,) float
        Unit direction of the joint axis, hull axes (normalised on creation).
    point : (3,) float
        A point on the axis, m, hull coordinates (used by revolute joints).
    """

    kind: str
    axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        if self.kind not in JOINT_KINDS:
            raise VehicleError(f"Unknown joint type {self.kind!r}; expected one of {', '.join(JOINT_KINDS)}.")
        a = _vec3(self.axis, "axis")
        n = np.linalg.norm(a)
        if n < 1e-12:
            raise VehicleError("The joint axis is the zero vector; give a direction such as [1, 0, 0].")
        object.__setattr__(self, "axis", a / n)
        object.__setattr__(self, "point", _vec3(self.point, "point"))

    def screw(self, origin) -> np.ndarray:
        """Joint screw s (6,) in the hull frame about ``origin`` (m), order (omega, v).

        Revolute: ``(a, (p - O) x a)``; prismatic: ``(0, a)``; locked: zeros.
        """
        o = _vec3(origin, "origin")
        if self.kind == "revolute":
            return np.concatenate([self.axis, np.cross(self.point - o, self.axis)])
        if self.kind == "prismatic":
            return np.concatenate([np.zeros(3), self.axis])
        return np.zeros(6)


@dataclass(frozen=True)
class InternalBody:
    """A body inside (or around, for a propeller shell) the hull, on one joint.

    Attributes
    ----------
    name : str
        Name of the body and its joint (used by actuators and outputs).
    joint : Joint
    rigid : SpatialInertia or None
        Rigid-body tensor (hull axes, body at q = 0, about its own point). None
        for a body with no mass, such as the propeller shell of section 6.2.
    fluid : SpatialInertia or None
        Fluid tensor of a body that touches the water (hull axes, q = 0).
    fluid_fixed_in_hull : bool
        Freeze the fluid tensor in the hull frame whatever q is (the
        assumption of section 6.3; exact only for a tensor invariant about the
        joint axis, see the module docstring).
    """

    name: str
    joint: Joint
    rigid: SpatialInertia | None = None
    fluid: SpatialInertia | None = None
    fluid_fixed_in_hull: bool = False

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise VehicleError(f"An internal body needs a non-empty name, got {self.name!r}.")
        if self.rigid is None and self.fluid is None:
            raise VehicleError(f"Internal body {self.name!r} has neither a rigid nor a fluid tensor; give at least one.")
        for kind, t in (("rigid", self.rigid), ("fluid", self.fluid)):
            if t is not None and not isinstance(t, SpatialInertia):
                raise VehicleError(f"Internal body {self.name!r}: `{kind}` must be a SpatialInertia, got {type(t).__name__}.")


def axisymmetric_tensor(axis, J_axial, J_transverse, M_axial, M_transverse, D_axial=0.0, D_transverse=0.0,
                        delta=0.0, point=(0.0, 0.0, 0.0), rho=None, label="") -> SpatialInertia:
    """The tensor of a body with k-fold (k >= 3) rotational symmetry about ``axis`` (section 2.4.2).

    With n the unit axis: ``J = J_a n n^T + J_t (1 - n n^T)`` (kg m^2), the
    same for M (kg), and ``D = D_a n n^T + D_t (1 - n n^T) + delta (n x)``
    (kg m). For n = x this is::

        D = [[D_a, 0,      0     ],
             [0,   D_t,   -delta ],
             [0,   delta,  D_t   ]]

    (eq. 2.38 prints the pattern of n = z, ``[[D1, -delta, 0], [delta, D1,
    0], [0, 0, D3]]``, although its text says "around the x-axis"). About a
    point on the axis. Invariant under every rotation about the axis.
    """
    n = _vec3(axis, "axis")
    n = n / np.linalg.norm(n)
    N = np.outer(n, n)
    P = np.eye(3) - N
    J = J_axial * N + J_transverse * P
    M = M_axial * N + M_transverse * P
    D = D_axial * N + D_transverse * P + delta * hat(n)
    return SpatialInertia.from_blocks(J, D, M, point=point, rho=rho, label=label)


@dataclass(frozen=True, eq=False)
class _Part:
    """Precomputed data of one movable body (internal)."""

    index: int
    screw: np.ndarray          # s_k, hull frame about O
    ad_screw: np.ndarray       # ad_{s_k}
    moving: np.ndarray         # tensor that moves with the joint, about O at q = 0
    frozen: np.ndarray         # tensor frozen in the hull frame
    varying: bool              # does I_k(q) depend on q?
    kind: str
    axis: np.ndarray
    point: np.ndarray          # axis point relative to O


def mass_and_com(rigid: SpatialInertia | None, origin: np.ndarray) -> tuple[float, np.ndarray]:
    """Mass (kg) and centre of mass relative to O (m) of a rigid tensor: D = m (c x) about O (section 4.4)."""
    if rigid is None:
        return 0.0, np.zeros(3)
    t = rigid.about(origin)
    m = float(np.trace(t.M)) / 3.0
    if m <= 0.0:
        return 0.0, np.zeros(3)
    D = t.D
    return m, np.array([D[2, 1] - D[1, 2], D[0, 2] - D[2, 0], D[1, 0] - D[0, 1]]) / (2.0 * m)


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A hull with internal bodies on joints: the kinetic energy G(q) and the equations of motion.

    Attributes
    ----------
    hull_rigid : SpatialInertia
        Rigid tensor of the hull alone (kg, kg m, kg m^2; hull axes).
    hull_fluid : SpatialInertia or None
        Fluid tensor of the hull (None when a propeller shell carries all the
        fluid, as in section 6.2).
    bodies : tuple of InternalBody
    point : (3,) float
        Hull reference point O, m, hull coordinates.
    name : str

    Derived (read-only): ``joint_names`` of the movable joints in the order of
    q, ``n_joints``, ``total_mass`` (kg, the rigid masses; the fluid has none).
    """

    hull_rigid: SpatialInertia
    hull_fluid: SpatialInertia | None = None
    bodies: tuple = ()
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = "vehicle"
    joint_names: tuple = field(init=False)
    n_joints: int = field(init=False)
    total_mass: float = field(init=False)
    _base: np.ndarray = field(init=False, repr=False)
    _parts: tuple = field(init=False, repr=False)
    _masses: np.ndarray = field(init=False, repr=False)
    _coms: np.ndarray = field(init=False, repr=False)
    _base_moment: np.ndarray = field(init=False, repr=False)
    _G_constant: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        O = _vec3(self.point, "point")
        object.__setattr__(self, "point", O)
        object.__setattr__(self, "bodies", tuple(self.bodies))
        if not isinstance(self.hull_rigid, SpatialInertia):
            raise VehicleError(f"hull_rigid must be a SpatialInertia, got {type(self.hull_rigid).__name__}.")
        names = [b.name for b in self.bodies]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise VehicleError(f"Internal body names must be unique; {', '.join(dup)} appear more than once.")

        def checked(t: SpatialInertia, what: str) -> np.ndarray:
            try:
                t.check_positive(rtol=1e-9)
            except NotPositiveError as exc:
                raise VehicleError(f"{what}: {exc}") from None
            return t.about(O).matrix

        base = checked(self.hull_rigid, "hull rigid tensor")
        if self.hull_fluid is not None:
            base = base + checked(self.hull_fluid, "hull fluid tensor")
        m0, c0 = mass_and_com(self.hull_rigid, O)
        masses, coms, parts, joint_names = [], [], [], []
        mass_sum, moment = m0, m0 * c0
        for body in self.bodies:
            moving = np.zeros((6, 6))
            frozen = np.zeros((6, 6))
            if body.rigid is not None:
                moving = moving + checked(body.rigid, f"body {body.name!r} rigid tensor")
            if body.fluid is not None:
                f = checked(body.fluid, f"body {body.name!r} fluid tensor")
                if body.fluid_fixed_in_hull:
                    frozen = frozen + f
                else:
                    moving = moving + f
            m, c = mass_and_com(body.rigid, O)
            if body.joint.kind == "locked":
                base = base + moving + frozen
                mass_sum += m
                moment = moment + m * c
                continue
            s = body.joint.screw(O)
            ads = ad(s)
            deriv = ads.T @ moving + moving @ ads
            scale = max(np.abs(moving).max(), 1e-300)
            parts.append(_Part(len(parts), s, ads, moving, frozen, bool(np.abs(deriv).max() > 1e-12 * scale),
                               body.joint.kind, body.joint.axis, body.joint.point - O))
            joint_names.append(body.name)
            masses.append(m)
            coms.append(c)
        object.__setattr__(self, "_base", base)
        object.__setattr__(self, "_parts", tuple(parts))
        object.__setattr__(self, "_masses", np.array(masses, dtype=float))
        object.__setattr__(self, "_coms", np.array(coms, dtype=float).reshape(-1, 3))
        object.__setattr__(self, "_base_moment", moment)
        object.__setattr__(self, "joint_names", tuple(joint_names))
        object.__setattr__(self, "n_joints", len(parts))
        object.__setattr__(self, "total_mass", float(mass_sum + sum(masses)))
        G = self.mass_matrix(np.zeros(self.n_joints))
        Gc = G.copy()
        for k, part in enumerate(self._parts):  # keep only what does not depend on q
            if part.varying:
                Gc[:6, :6] -= self.body_tensor(k, 0.0)
                Gc[:6, 6 + k] = Gc[6 + k, :6] = 0.0
                Gc[6 + k, 6 + k] = 0.0
        object.__setattr__(self, "_G_constant", Gc)
        for k, name in enumerate(self.joint_names):
            if G[6 + k, 6 + k] <= 1e-12 * max(np.abs(G).max(), 1.0):
                raise VehicleError(
                    f"Joint {name!r}: its body has no inertia along the joint (s^T I s = {G[6 + k, 6 + k]:.3g}); "
                    "give the body a rigid tensor or a fluid tensor that resists that motion."
                )
        lam = np.linalg.eigvalsh(G)
        if lam[0] <= 1e-12 * lam[-1]:
            raise VehicleError(
                f"The vehicle's kinetic-energy matrix G(q=0) is not positive definite (smallest eigenvalue "
                f"{lam[0]:.3g}, largest {lam[-1]:.3g}): some motion of hull+joints costs no energy. "
                "Give the hull a mass and inertia."
            )

    # -- kinematics -------------------------------------------------------
    def index(self, joint: str) -> int:
        """Position of the named joint in q."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise VehicleError(
                f"No movable joint named {joint!r}; the vehicle has {', '.join(self.joint_names) or 'none'}."
            ) from None

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_joints,):
            raise VehicleError(f"Expected q to have shape ({self.n_joints},) for joints {self.joint_names}, got {q.shape}.")
        return q

    def joint_transform(self, k: int, qk: float) -> tuple[np.ndarray, np.ndarray]:
        """``h_k(q_k) = exp(q_k s_k)`` as (R, b) acting on hull coordinates relative to O."""
        part = self._parts[k]
        if part.kind == "revolute":
            R = _rotation(part.axis, qk)
            return R, part.point - R @ part.point
        return np.eye(3), qk * part.axis

    def body_tensor(self, k: int, qk: float) -> np.ndarray:
        """``I_k(q_k)`` (6, 6): body k's total tensor in the hull frame about O at joint coordinate q_k."""
        part = self._parts[k]
        if not part.varying:
            return part.moving + part.frozen
        R, b = self.joint_transform(k, qk)
        A = _Ad(R.T, -R.T @ b)  # Ad_{h^-1}
        return A.T @ part.moving @ A + part.frozen

    def varying_joints(self) -> tuple[str, ...]:
        """Names of the joints G depends on (tensor not invariant under the joint motion)."""
        return tuple(n for n, p in zip(self.joint_names, self._parts) if p.varying)

    def mass_matrix(self, q) -> np.ndarray:
        """G(q), (6 + n, 6 + n): ``T = 1/2 xi^T G xi`` with ``xi = (omega, v, qdot)``, SI units."""
        q = self._q(q)
        n = self.n_joints
        G = np.zeros((6 + n, 6 + n))
        G[:6, :6] = self._base
        for k, part in enumerate(self._parts):
            _add_body(G, k, self.body_tensor(k, q[k]), part.screw)
        return G

    def mass_matrix_derivative(self, q) -> np.ndarray:
        """dG/dq_k for every k, shape (n, 6 + n, 6 + n); analytic (module docstring)."""
        q = self._q(q)
        n = self.n_joints
        out = np.zeros((n, 6 + n, 6 + n))
        for k, part in enumerate(self._parts):
            if not part.varying:
                continue
            I = self.body_tensor(k, q[k]) - part.frozen
            dI = -(part.ad_screw.T @ I + I @ part.ad_screw)
            dIs = dI @ part.screw
            out[k, :6, :6] = dI
            out[k, :6, 6 + k] = dIs
            out[k, 6 + k, :6] = dIs
            out[k, 6 + k, 6 + k] = part.screw @ dIs  # zero: ad_s s = 0
        return out

    # -- dynamics ---------------------------------------------------------
    def momentum(self, q, Omega, qdot) -> np.ndarray:
        """``P = G(q) xi`` (6 + n): hull impulse (pi about O, p; hull axes) then the joint momenta."""
        xi = np.concatenate([np.asarray(Omega, dtype=float), np.asarray(qdot, dtype=float)])
        return self.mass_matrix(q) @ xi

    def energy(self, q, Omega, qdot) -> float:
        """Total kinetic energy T of hull, internal bodies and fluid, J."""
        xi = np.concatenate([np.asarray(Omega, dtype=float), np.asarray(qdot, dtype=float)])
        return 0.5 * float(xi @ self.mass_matrix(q) @ xi)

    def accelerations(self, q, Omega, qdot, tau, wrench=None) -> tuple[np.ndarray, np.ndarray]:
        """``(dOmega/dt, d2q/dt2)`` from the equations of motion (module docstring).

        ``tau`` (n,): motor torque (N m, revolute) or force (N, prismatic) on each
        joint; ``wrench`` (6,): external (moment about O in N m, force in N),
        hull axes, or None for a sealed vehicle.
        """
        q = np.asarray(q, dtype=float)
        Omega = np.asarray(Omega, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        n = self.n_joints
        G = self._G_constant.copy()  # the parts of G(q) that do not vary, then the varying bodies
        rhs = np.zeros(6 + n)
        if n:
            rhs[6:] = tau
        for k, part in enumerate(self._parts):
            if part.varying:
                I = self.body_tensor(k, q[k])
                _add_body(G, k, I, part.screw)
                V = Omega + part.screw * qdot[k]          # body twist, hull frame
                Im = I - part.frozen
                dIV = -(part.ad_screw.T @ (Im @ V) + Im @ (part.ad_screw @ V))
                rhs[:6] -= qdot[k] * dIV                  # -(dG/dt xi), hull rows
                rhs[6 + k] += 0.5 * V @ dIV - qdot[k] * (part.screw @ dIV)  # dT/dq - (dG/dt xi)_k
        PO = G[:6, :6] @ Omega + G[:6, 6:] @ qdot
        w, u = Omega[:3], Omega[3:]
        pi, p = PO[:3], PO[3:]
        # ad*_Omega P = (w x pi + u x p, w x p), eq. 2.23
        rhs[:3] -= cross3(w, pi) + cross3(u, p)
        rhs[3:6] -= cross3(w, p)
        if wrench is not None:
            rhs[:6] += wrench
        xidot = np.linalg.solve(G, rhs)
        return xidot[:6], xidot[6:]

    # -- observables ------------------------------------------------------
    def inertial_impulse(self, g, q, Omega, qdot) -> np.ndarray:
        """Impulse of hull+bodies+fluid in the INERTIAL frame, (6,): (angular about the inertial origin, linear).

        ``(R pi + b x R p, R p)`` with (pi, p) = P_O the hull-frame impulse about
        O; kg m^2/s and kg m/s. Conserved when no external wrench acts.
        """
        PO = self.momentum(q, Omega, qdot)[:6]
        R, b = g[:3, :3], g[:3, 3]
        p = R @ PO[3:]
        return np.concatenate([R @ PO[:3] + np.cross(b, p), p])

    def center_of_mass(self, q) -> np.ndarray:
        """Centre of mass of all rigid masses relative to O, m, hull coordinates (the fluid has no mass)."""
        q = self._q(q)
        if self.total_mass <= 0:
            return np.zeros(3)
        moment = self._base_moment.copy()
        for k in range(self.n_joints):
            if self._masses[k] > 0:
                R, b = self.joint_transform(k, q[k])
                moment += self._masses[k] * (R @ self._coms[k] + b)
        return moment / self.total_mass

    def summed_tensor(self, q) -> SpatialInertia:
        """The tensor of the whole vehicle frozen at q (``G_OO``), about O: the rigid body it is when all joints lock."""
        return SpatialInertia(self.mass_matrix(q)[:6, :6], self.point, label=f"{self.name} locked at q")


def underwater_screw(delta: float = 0.8, D1: float = 1.0, D3: float = 0.9, reading: str = "consistent") -> Vehicle:
    """The vehicle of chapter 6 with the numbers of section 6.3.

    Hull (rigid only), a massless propeller shell carrying the whole fluid
    tensor on a revolute joint about x through O (section 6.2), and three
    rotors (J = 2 kg m^2 each axis, m = 10 kg, centred at O) on the x (roll),
    y (pitch) and z (yaw) axes. O is the common centre of mass (fig. 6.4).

    ``reading`` says how the printed matrices are read (docs/chapter6.md):

    * ``"consistent"``: the printed matrices have their distinguished (third)
      axis as the symmetry axis, as eq. 2.38 prints it; here that axis is put
      on the vehicle axis x. Shell: J = diag(1.3, 2.4, 2.4), M = diag(10, 15,
      15), D = [[D3, 0, 0], [0, D1, -delta], [0, delta, D1]]; hull J =
      diag(5, 10, 10), M = 5 kg. The shell tensor is invariant about x, so G
      does not depend on the propeller angle.
    * ``"as_printed"``: the matrices exactly as printed, the propeller on x,
      the shell tensor frozen in the hull frame (what section 6.4's
      simulation must have done to find that D1 is the gearing and D3 does
      nothing). Not invariant about x.
    * ``"as_printed_rotating"``: as printed, but the shell tensor turns with
      the shell, so G depends on the propeller angle.
    """
    rotor_J = 2.0 * np.eye(3)
    rotors = [
        InternalBody(name, Joint("revolute", axis), SpatialInertia.rigid_body(10.0, (0, 0, 0), rotor_J, label=name))
        for name, axis in (("roll_rotor", (1, 0, 0)), ("pitch_rotor", (0, 1, 0)), ("yaw_rotor", (0, 0, 1)))
    ]
    if reading == "consistent":
        shell = axisymmetric_tensor((1, 0, 0), 1.3, 2.4, 10.0, 15.0, D_axial=D3, D_transverse=D1, delta=delta,
                                    label="propeller shell fluid")
        hull = SpatialInertia.rigid_body(5.0, (0, 0, 0), np.diag([5.0, 10.0, 10.0]), label="hull")
        fixed = False
    elif reading in ("as_printed", "as_printed_rotating"):
        shell = SpatialInertia.from_blocks(np.diag([2.4, 2.4, 1.3]),
                                           np.array([[D1, -delta, 0.0], [delta, D1, 0.0], [0.0, 0.0, D3]]),
                                           np.diag([15.0, 15.0, 10.0]), label="propeller shell fluid (as printed)")
        hull = SpatialInertia.rigid_body(5.0, (0, 0, 0), np.diag([10.0, 10.0, 5.0]), label="hull")
        fixed = reading == "as_printed"
    else:
        raise VehicleError(f"Unknown reading {reading!r}; expected 'consistent', 'as_printed' or 'as_printed_rotating'.")
    propeller = InternalBody("propeller", Joint("revolute", (1, 0, 0)), rigid=None, fluid=shell,
                             fluid_fixed_in_hull=fixed)
    return Vehicle(hull, None, (propeller, *rotors), name=f"underwater screw ({reading})")
