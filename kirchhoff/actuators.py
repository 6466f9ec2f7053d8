"""Motors on the joints of an internally actuated vehicle: signals and controllers.

Every actuator drives one joint (``joint``, the internal body's name) with a
torque in N m (revolute) or a force in N (prismatic): ``value(t, state)``.
The motor is ideal (section 6.1): +value on the internal body, -value on the
hull. Several actuators on one joint add up.

``state`` is a :class:`VehicleState` (time s, hull pose, hull velocity
Omega = (omega, v) in hull axes about O, joint coordinates and rates).

``breakpoints()`` lists the times (s) where the value jumps, so that the
adaptive reference integrator can stop there instead of stepping over a
discontinuity.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import abc

from dataclasses import dataclass, replace

import numpy as np

__all__ = [
    "ActuatorError",
    "VehicleState",
    "Actuator",
    "Constant",
    "Step",
    "Pulse",
    "PulseTrain",
    "Sine",
    "Table",
    "RollRegulator",
    "JointPD",
    "RotorRateControl",
    "rotor_rate_control",
    "ACTUATOR_TYPES",
]


class ActuatorError(KbemError, ValueError):
    """An actuator that cannot be built or does not fit the vehicle."""


@dataclass(frozen=True)
class VehicleState:
    """A snapshot handed to controllers.

    Attributes: ``t`` (s); ``g`` 4x4 hull pose (hull -> inertial); ``Omega``
    (6,) hull velocity (rad/s, m/s) in hull axes about O; ``q`` (n,) joint
    coordinates (rad or m); ``qdot`` (n,) joint rates; ``joint_names``.
    """

    t: float
    g: np.ndarray
    Omega: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    joint_names: tuple

    def _i(self, joint: str) -> int:
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise ActuatorError(f"No joint named {joint!r}; the vehicle has {', '.join(self.joint_names)}.") from None

    def q_of(self, joint: str) -> float:
        return float(self.q[self._i(joint)])

    def qdot_of(self, joint: str) -> float:
        return float(self.qdot[self._i(joint)])


def _finite(x, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ActuatorError(f"`{name}` must be a number, got {x!r}.") from None
    if not np.isfinite(v):
        raise ActuatorError(f"`{name}` must be finite, got {x!r}.")
    return v


def _nonnegative(x, name: str) -> float:
    v = _finite(x, name)
    if v < 0:
        raise ActuatorError(f"`{name}` must be >= 0, got {v}.")
    return v


def _check_fields(obj, *names, check=_finite) -> None:
    """Replace each named field of the frozen dataclass ``obj`` by its checked float."""
    for k in names:
        object.__setattr__(obj, k, check(getattr(obj, k), k))


class Actuator(abc.ABC):
    """Base: ``joint`` (str) and ``value(t, state)`` in N m or N."""

    joint: str

    @abc.abstractmethod
    def value(self, t: float, state: VehicleState) -> float:
        """Implemented by every subclass."""

    def bound_to(self, vehicle) -> "Actuator":
        """This actuator with whatever it takes from the vehicle it drives filled in (default: itself)."""
        return self

    def breakpoints(self, t_end: float) -> tuple[float, ...]:
        return ()


@dataclass(frozen=True)
class Constant(Actuator):
    """A constant torque/force ``level`` (N m or N) for all t."""

    joint: str
    level: float

    def __post_init__(self):
        _check_fields(self, "level")

    def value(self, t, state):
        return self.level


@dataclass(frozen=True)
class Step(Actuator):
    """``before`` until ``time`` (s), then ``level`` (N m or N)."""

    joint: str
    level: float
    time: float = 0.0
    before: float = 0.0

    def __post_init__(self):
        _check_fields(self, "level", "time", "before")

    def value(self, t, state):
        return self.level if t >= self.time else self.before

    def breakpoints(self, t_end):
        return (self.time,)


@dataclass(frozen=True)
class Pulse(Actuator):
    """``level`` (N m or N) for ``start <= t < start + duration`` (s), else 0."""

    joint: str
    level: float
    start: float = 0.0
    duration: float = 1.0

    def __post_init__(self):
        _check_fields(self, "level", "start")
        _check_fields(self, "duration", check=_nonnegative)

    def value(self, t, state):
        return self.level if self.start <= t < self.start + self.duration else 0.0

    def breakpoints(self, t_end):
        return (self.start, self.start + self.duration)


@dataclass(frozen=True)
class PulseTrain(Actuator):
    """Pulses of ``level`` (N m or N) and ``width`` (s) every ``period`` (s) from ``start``.

    ``count`` pulses (None: for ever). ``alternate=True`` flips the sign of
    every second pulse (a +/- doublet train).
    """

    joint: str
    level: float
    period: float
    width: float
    start: float = 0.0
    count: int | None = None
    alternate: bool = False

    def __post_init__(self):
        object.__setattr__(self, "level", _finite(self.level, "level"))
        p = _finite(self.period, "period")
        w = _nonnegative(self.width, "width")
        if p <= 0:
            raise ActuatorError(f"`period` must be > 0 s, got {p}.")
        if w > p:
            raise ActuatorError(f"`width` ({w} s) must not exceed `period` ({p} s).")
        object.__setattr__(self, "period", p)
        object.__setattr__(self, "width", w)
        object.__setattr__(self, "start", _finite(self.start, "start"))
        if self.count is not None and (int(self.count) != self.count or self.count < 0):
            raise ActuatorError(f"`count` must be a non-negative integer, got {self.count!r}.")

    def value(self, t, state):
        if t < self.start:
            return 0.0
        i = int(np.floor((t - self.start) / self.period))
        if self.count is not None and i >= self.count:
            return 0.0
        if t - self.start - i * self.period < self.width:
            return -self.level if (self.alternate and i % 2) else self.level
        return 0.0

    def breakpoints(self, t_end):
        n = int(np.ceil((t_end - self.start) / self.period)) + 1 if t_end > self.start else 0
        if self.count is not None:
            n = min(n, int(self.count))
        out = []
        for i in range(n):
            out += [self.start + i * self.period, self.start + i * self.period + self.width]
        return tuple(out)


@dataclass(frozen=True)
class Sine(Actuator):
    """``offset + amplitude sin(2 pi frequency t + phase)``; frequency in Hz, phase in rad."""

    joint: str
    amplitude: float
    frequency: float
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self):
        _check_fields(self, "amplitude", "frequency", "phase", "offset")

    def value(self, t, state):
        return self.offset + self.amplitude * np.sin(2.0 * np.pi * self.frequency * t + self.phase)


@dataclass(frozen=True)
class Table(Actuator):
    """Linear interpolation of ``values`` (N m or N) at increasing ``times`` (s); held constant outside."""

    joint: str
    times: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.times, dtype=float)
        v = np.asarray(self.values, dtype=float)
        if t.ndim != 1 or v.shape != t.shape or t.size < 1:
            raise ActuatorError(f"`times` and `values` must be 1-D of the same length >= 1, got {t.shape} and {v.shape}.")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ActuatorError("`times` and `values` must be finite numbers.")
        if np.any(np.diff(t) <= 0):
            raise ActuatorError("`times` must be strictly increasing (s).")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)

    def value(self, t, state):
        return float(np.interp(t, self.times, self.values))

    def breakpoints(self, t_end):
        return tuple(self.times)  # kinks: the rate of the torque jumps there


@dataclass(frozen=True)
class RollRegulator(Actuator):
    """The proportional roll regulator of section 6.2.

    A rotor on the roll axis is driven with ``value = gain * (omega . axis -
    rate_setpoint)``: proportional to the hull's roll rate (rad/s) about
    ``axis`` (hull axes). Without an ``axis`` the regulator takes the axis of
    the rotor's own joint when the simulation starts (a roll rotor on the
    vehicle axis regulates the roll about that axis). The motor's reaction ``-value`` acts on
    the hull, so a positive ``gain`` (N m s/rad) drives the roll rate to the
    set point with time constant ``J_hull_roll / gain``: it "prevents the hull
    from rolling" by spinning the rotor up as counter-inertia. It regulates
    the roll RATE: a proportional law on the roll angle would, in an ideal
    fluid with no damping, only make the hull oscillate in roll.
    """

    joint: str
    gain: float
    axis: np.ndarray | None = None
    rate_setpoint: float = 0.0

    def __post_init__(self):
        g = _finite(self.gain, "gain")
        if g <= 0:
            raise ActuatorError(f"`gain` of the roll regulator must be > 0 N m s/rad, got {g}.")
        object.__setattr__(self, "gain", g)
        object.__setattr__(self, "rate_setpoint", _finite(self.rate_setpoint, "rate_setpoint"))
        if self.axis is None:
            return
        a = np.asarray(self.axis, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
            raise ActuatorError(f"`axis` must be a non-zero 3-vector in hull axes, got {self.axis!r}.")
        object.__setattr__(self, "axis", a / np.linalg.norm(a))

    def bound_to(self, vehicle) -> "RollRegulator":
        if self.axis is not None:
            return self
        body = next((b for b in vehicle.bodies if b.name == self.joint), None)
        if body is None:
            raise ActuatorError(f"The roll regulator drives {self.joint!r}, which is not a body of the vehicle "
                                f"(it has {', '.join(b.name for b in vehicle.bodies) or 'none'}).")
        return replace(self, axis=body.joint.axis)

    def value(self, t, state):
        if self.axis is None:
            raise ActuatorError("The roll regulator has no axis yet: give `axis`, or run it through "
                                "kirchhoff.simulate, which takes the axis of the rotor's joint.")
        return self.gain * (float(state.Omega[:3] @ self.axis) - self.rate_setpoint)


@dataclass(frozen=True)
class JointPD(Actuator):
    """PD on the joint's own coordinate: ``kp (q_ref - q) + kd (qdot_ref - qdot)``.

    ``kp`` in N m/rad (or N/m), ``kd`` in N m s/rad (or N s/m); ``q_ref`` (rad
    or m) and ``qdot_ref`` constants. A stiff PD with zero references locks
    the joint.
    """

    joint: str
    kp: float
    kd: float
    q_ref: float = 0.0
    qdot_ref: float = 0.0

    def __post_init__(self):
        _check_fields(self, "kp", "kd", check=_nonnegative)
        _check_fields(self, "q_ref", "qdot_ref")

    def value(self, t, state):
        return self.kp * (self.q_ref - state.q_of(self.joint)) + self.kd * (self.qdot_ref - state.qdot_of(self.joint))


class RotorRateControl:
    """The velocity controller of chapter 5 (figure 5.1) acting through internal rotors.

    ``controller`` is a :class:`kirchhoff.control.VelocityController` designed
    for the vehicle with its joints locked (``Vehicle.summed_tensor``): the
    wrench ``W = ad*_{Omega0} JJ Omega0 + L (Omega_hat - Omega0)``, L = K + JJ P
    (eq. 5.10). A sealed vehicle can only make moments (the reaction -tau a_k
    of each rotor on the hull), so only the moment rows of W are realised, and
    only the angular-velocity error is fed back: the linear velocity of a
    sealed vehicle cannot be acted on, and its strapdown estimate (eqs.
    5.11-5.12, kirchhoff.navigation.navigate) therefore does not enter this
    loop. The measured angular velocity is that of the gyro of ``imu``
    (:class:`kirchhoff.navigation.ImuModel`, its bias included; omega_hat =
    omega + bias is the angular part of the navigation estimate). Rotor torques
    solve ``sum_k tau_k a_k = -M_c`` in the least-squares sense (hull axes).

    Use :func:`rotor_rate_control` to get one actuator per rotor joint.
    """

    def __init__(self, controller, axes, imu=None):
        from kirchhoff.navigation import ImuModel

        self.controller = controller
        imu = ImuModel() if imu is None else imu
        if not isinstance(imu, ImuModel):
            raise ActuatorError(f"`imu` must be a kirchhoff.navigation.ImuModel, got {type(imu).__name__}.")
        if imu.noisy:
            raise ActuatorError("RotorRateControl evaluates the gyro continuously (no sampling), so it cannot draw "
                                "IMU noise; use an ImuModel with gyro_noise = 0 (a bias is fine).")
        self.imu = imu
        A = np.asarray(axes, dtype=float).T
        if A.ndim != 2 or A.shape[0] != 3:
            raise ActuatorError(f"`axes` must be a list of 3-vectors (hull axes), got shape {A.T.shape}.")
        if np.linalg.matrix_rank(A) < 3:
            raise ActuatorError(f"The rotor axes span only {np.linalg.matrix_rank(A)} dimension(s); three "
                                "independent axes are needed to make any moment.")
        self._allocation = -np.linalg.pinv(A)

    def torques(self, state: VehicleState) -> np.ndarray:
        gyro = state.Omega[:3] + self.imu.gyro_bias
        err = np.concatenate([gyro - self.controller.Omega0[:3], np.zeros(3)])
        moment = (self.controller._bias + self.controller.L @ err)[:3]
        return self._allocation @ moment


@dataclass(frozen=True)
class _RateChannel(Actuator):
    joint: str
    shared: RotorRateControl
    index: int

    def value(self, t, state):
        return float(self.shared.torques(state)[self.index])


def rotor_rate_control(vehicle, joints, Omega0, poles, imu=None) -> tuple:
    """Actuators for the rotor ``joints`` (revolute, names) that hold the hull angular velocity ``Omega0[:3]``.

    ``Omega0`` (6,) rad/s, m/s (hull axes; its linear part enters the design
    through K and the feed-forward), ``poles`` (6,) 1/s for P = diag(poles) or
    a (6, 6) P; the controller is designed on the locked vehicle's tensor at
    q = 0 (kirchhoff.control.VelocityController). See :class:`RotorRateControl`.
    """
    from kirchhoff.control import VelocityController

    axes = []
    for name in joints:
        body = next((b for b in vehicle.bodies if b.name == name), None)
        if body is None or body.joint.kind != "revolute":
            raise ActuatorError(f"{name!r} is not a revolute joint of the vehicle; rotor rate control needs rotors.")
        axes.append(body.joint.axis)
    controller = VelocityController(vehicle.summed_tensor(np.zeros(vehicle.n_joints)), Omega0, poles)
    shared = RotorRateControl(controller, axes, imu)
    return tuple(_RateChannel(name, shared, i) for i, name in enumerate(joints))


#: Scenario-file names of the actuator types.
ACTUATOR_TYPES = {
    "constant": Constant,
    "step": Step,
    "pulse": Pulse,
    "pulse_train": PulseTrain,
    "sine": Sine,
    "table": Table,
    "roll_regulator": RollRegulator,
    "pd": JointPD,
}
