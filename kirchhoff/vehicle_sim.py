"""Time integration of an internally actuated vehicle (kirchhoff.vehicle).

State: the hull pose g in SE(3) (hull -> inertial, ``dg/dt = g Omega^``,
eq. 2.4), the hull velocity Omega = (omega, v) (hull axes, about O), the joint
coordinates q and rates qdot, and the motor work W (J, ``dW/dt = tau .
qdot``), integrated with the rest so that the energy-work balance is checked
at the integrator's own accuracy.

Two integrators:

* ``"rk4"``: fixed step Runge-Kutta-Munthe-Kaas of order 4 on SE(3) x R^m.
  Torques are sampled at the stage times, the last stage at the left limit of
  the step end, so actuator jumps that fall on the step grid (choose pulse
  edges as multiples of dt) keep the fourth order; a jump inside a step costs
  one step of first-order error.
  The pose is advanced by the exponential map, ``g_{n+1} = g_n exp(u)``,
  ``u = dt/6 (k1 + 2 k2 + 2 k3 + k4)``, with the stage twists corrected by
  ``dexp^-1_{-u}(Omega) = Omega + 1/2 [u, Omega] + 1/12 [u, [u, Omega]]``
  (the body-velocity form ``g = g_n exp(u)``; enough terms for order 4). The pose stays exactly on SE(3).
* ``"dop853"``: scipy's adaptive DOP853 on the pose matrix entries (the
  reference: tolerances ``rtol``, ``atol``), restarted at every actuator
  breakpoint so that no step straddles a jump of the torque.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import time as _time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import DOP853

from kirchhoff.actuators import Actuator, VehicleState
from kirchhoff.se3 import hat, se3_exp
from kirchhoff.vehicle import Vehicle, cross3, mass_and_com

__all__ = ["SimulationError", "VehicleRun", "simulate", "METHODS"]

#: Integrators by name.
METHODS = ("rk4", "dop853")


class SimulationError(KbemError, ValueError):
    """Bad simulation settings (duration, step, initial state, actuators)."""


@dataclass(frozen=True)
class VehicleRun:
    """The result of :func:`simulate`; arrays over the N output times.

    Attributes
    ----------
    times : (N,) s
    poses : (N, 4, 4) hull poses [[R, b], [0, 1]], hull -> inertial, b of point O in m
    Omega : (N, 6) hull velocity (omega rad/s, v m/s), hull axes, about O
    q, qdot : (N, n) joint coordinates (rad or m) and rates, order ``joint_names``
    torques : (N, n) motor torque (N m) / force (N) on each joint at the output times
    energy : (N,) total kinetic energy of hull + bodies + fluid, J
    impulse : (N, 6) inertial-frame impulse (angular about the inertial origin
        kg m^2/s, linear kg m/s), inertial axes
    motor_work : (N,) integral of tau . qdot from t = 0, J
    external_work : (N,) integral of Omega . W from t = 0, J (0 for a sealed vehicle)
    com : (N, 3) centre of mass of the rigid masses, inertial coordinates, m
    joint_names : names of the joints
    method, dt : integrator and its (fixed or first) step, s
    status : "completed", "diverged" (the state became NaN/inf; the last finite state is the last
        sample), "interrupted" (Ctrl-C; the state reached then is the last sample) or, for a tensor
        table over position, "left the table" (the last sample the last state inside it)
    message : what happened, in words, with the time reached
    wall_time : s of computer time spent integrating
    body_names, body_kinds : every internal body of the vehicle (movable and locked, in the
        vehicle's order) and its joint type ("revolute", "prismatic", "locked"); a movable body's
        joint coordinate is the column of q named after it
    body_axes : (k, 3) unit joint axis, hull axes
    body_points : (k, 3) a point on the joint axis, m, hull coordinates
    body_centers : (k, 3) the body's centre at q = 0, m, hull coordinates: its centre of mass, or for
        a massless (fluid-only) body the joint point
    body_masses : (k,) rigid mass, kg (0 for a massless propeller shell)
    body_radii : (k,) radius of gyration about the joint axis through the centre, m:
        ``sqrt(a^T J_c a / m)`` of the rigid tensor, or of the fluid tensor (m = tr(M) / 3) for a
        massless body (0 for a point mass). What the joints look like, for drawing the run; runs
        made before these existed have them empty.
    point : (3,) the hull reference point O (``Vehicle.point``), m, hull coordinates: the poses place
        O, so a point x in hull coordinates is at ``R (x - O) + b`` (zeros for runs made before it existed)
    """

    times: np.ndarray
    poses: np.ndarray
    Omega: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    torques: np.ndarray
    energy: np.ndarray
    impulse: np.ndarray
    motor_work: np.ndarray
    external_work: np.ndarray
    com: np.ndarray
    joint_names: tuple
    method: str
    dt: float
    status: str
    message: str
    wall_time: float
    body_names: tuple = ()
    body_kinds: tuple = ()
    body_axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    body_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    body_centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    body_masses: np.ndarray = field(default_factory=lambda: np.zeros(0))
    body_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __repr__(self) -> str:
        """One line (the generated repr printed every array, pages of numbers in a notebook)."""
        if self.times.shape[0] == 0:
            return f"VehicleRun(no samples, {self.method}, {self.status})"
        b = self.poses[-1, :3, 3]
        joints = ", ".join(self.joint_names) or "none"
        return (f"VehicleRun({self.times.shape[0]} samples, t = {self.times[0]:g} .. {self.times[-1]:g} s, "
                f"{self.method} dt = {self.dt:g} s, {self.status}; joints {joints}; final position ({b[0]:.6g}, "
                f"{b[1]:.6g}, {b[2]:.6g}) m, energy {self.energy[0]:.6g} -> {self.energy[-1]:.6g} J, motor work "
                f"{self.motor_work[-1]:.6g} J)")

    def energy_balance_error(self) -> float:
        """``max |T(t) - T(0) - W_motor(t) - W_ext(t)|`` in J."""
        return float(np.abs(self.energy - self.energy[0] - self.motor_work - self.external_work).max())

    def impulse_drift(self) -> float:
        """``max |Pi(t) - Pi(0)|`` over the six inertial impulse components (SI units)."""
        return float(np.abs(self.impulse - self.impulse[0]).max())

    def joint(self, name: str) -> int:
        if name not in self.joint_names:
            raise SimulationError(f"No joint named {name!r} in this run; it has {', '.join(self.joint_names)}.")
        return self.joint_names.index(name)

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Everything as plain arrays (for NPZ files)."""
        return {
            "times": self.times, "poses": self.poses, "Omega": self.Omega, "q": self.q, "qdot": self.qdot,
            "torques": self.torques, "energy": self.energy, "impulse": self.impulse,
            "motor_work": self.motor_work, "external_work": self.external_work, "com": self.com,
            "joint_names": np.array(self.joint_names, dtype=str), "method": np.array(self.method),
            "dt": np.array(self.dt), "status": np.array(self.status), "message": np.array(self.message),
            "body_names": np.array(self.body_names, dtype=str), "body_kinds": np.array(self.body_kinds, dtype=str),
            "body_axes": self.body_axes, "body_points": self.body_points, "body_centers": self.body_centers,
            "body_masses": self.body_masses, "body_radii": self.body_radii, "point": self.point,
        }


def _bracket(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[a, b] = ad_a b in se(3): (wa x wb, wa x ub - wb x ua), section 2.1."""
    return np.concatenate([cross3(a[:3], b[:3]), cross3(a[:3], b[3:]) - cross3(b[:3], a[3:])])


def _dexpinv(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """du/dt for g = g_n exp(u), dg/dt = g v^: ``dexp^-1_{-u} v``, truncated after the [u, [u, v]] term."""
    c = _bracket(u, v)
    return v + 0.5 * c + _bracket(u, c) / 12.0


class _System:
    """Right-hand side shared by both integrators."""

    def __init__(self, vehicle: Vehicle, actuators, forces):
        self.vehicle = vehicle
        self.n = vehicle.n_joints
        self.actuators = tuple(a.bound_to(vehicle) for a in actuators)
        self.forces = tuple(forces)
        self.index = [vehicle.index(a.joint) for a in self.actuators]

    def torques(self, t, g, Omega, q, qdot) -> np.ndarray:
        tau = np.zeros(self.n)
        if self.actuators:
            state = VehicleState(t, g, Omega, q, qdot, self.vehicle.joint_names)
            for i, a in zip(self.index, self.actuators):
                tau[i] += a.value(t, state)
        return tau

    def wrench(self, t, g, Omega):
        if not self.forces:
            return None
        w = np.zeros(6)
        for f in self.forces:
            w += np.asarray(f.wrench(t, g, Omega), dtype=float)
        return w

    def rates(self, t, g, x):
        """x = (Omega, q, qdot, W_motor, W_ext) -> dx/dt."""
        n = self.n
        Omega, q, qdot = x[:6], x[6:6 + n], x[6 + n:6 + 2 * n]
        tau = self.torques(t, g, Omega, q, qdot)
        W = self.wrench(t, g, Omega)
        dOmega, qdd = self.vehicle.accelerations(q, Omega, qdot, tau, W)
        out = np.empty_like(x)
        out[:6] = dOmega
        out[6:6 + n] = qdot
        out[6 + n:6 + 2 * n] = qdd
        out[-2] = float(tau @ qdot)
        out[-1] = 0.0 if W is None else float(Omega @ W)
        return out


def _check(vehicle, actuators, duration, dt, method, g0, Omega0, q0, qdot0, output_every):
    if not isinstance(vehicle, Vehicle):
        raise SimulationError(f"`vehicle` must be a kirchhoff.vehicle.Vehicle, got {type(vehicle).__name__}.")
    if method not in METHODS:
        raise SimulationError(f"Unknown integrator {method!r}; expected one of {', '.join(METHODS)}.")
    for name, v in (("duration", duration), ("dt", dt)):
        if not np.isfinite(v) or v <= 0:
            raise SimulationError(f"`{name}` must be a positive number of seconds, got {v!r}.")
    if dt > duration:
        raise SimulationError(f"The step dt = {dt} s is longer than the duration {duration} s; choose dt <= duration.")
    if int(output_every) != output_every or output_every < 1:
        raise SimulationError(f"`output_every` must be a positive integer number of steps, got {output_every!r}.")
    for a in actuators:
        if not isinstance(a, Actuator):
            raise SimulationError(f"Actuators must be kirchhoff.actuators.Actuator objects, got {type(a).__name__}.")
        vehicle.index(a.joint)
    n = vehicle.n_joints
    g0 = np.eye(4) if g0 is None else np.asarray(g0, dtype=float)
    if g0.shape != (4, 4) or not np.allclose(g0[:3, :3] @ g0[:3, :3].T, np.eye(3), atol=1e-9):
        raise SimulationError("The initial pose must be a 4x4 [[R, b], [0, 1]] with R orthogonal.")
    arrays = []
    for name, v, size in (("Omega0", Omega0, 6), ("q0", q0, n), ("qdot0", qdot0, n)):
        a = np.zeros(size) if v is None else np.asarray(v, dtype=float)
        if a.shape != (size,) or not np.all(np.isfinite(a)):
            raise SimulationError(f"`{name}` must be {size} finite numbers, got {v!r}.")
        arrays.append(a)
    return g0, *arrays


def simulate(vehicle: Vehicle, actuators=(), duration: float = 10.0, dt: float = 0.01, method: str = "rk4",
             g0=None, Omega0=None, q0=None, qdot0=None, forces=(), output_every: int = 1,
             rtol: float = 1e-10, atol: float = 1e-12, progress=None) -> VehicleRun:
    """Integrate the vehicle from t = 0 to ``duration`` (s).

    Parameters
    ----------
    vehicle : Vehicle
    actuators : iterable of kirchhoff.actuators.Actuator (motor torques on joints)
    duration, dt : s. ``dt`` is the RK4 step and, for DOP853, the output spacing
        is ``dt * output_every`` as well.
    method : "rk4" or "dop853"
    g0 : 4x4 initial hull pose (default identity); Omega0 (6,) initial hull
        velocity in hull axes about O; q0, qdot0 (n,) initial joints.
    forces : objects with ``wrench(t, g, Omega) -> (6,)`` (hull axes, about O,
        (moment N m, force N)), e.g. kirchhoff.forces models. Empty: sealed vehicle.
    output_every : keep every this many RK4 steps.
    rtol, atol : DOP853 tolerances.
    progress : None, or a callable ``progress(t)`` called with the simulated time reached (s), a few
        hundred times over the run (a progress bar).

    A KeyboardInterrupt (Ctrl-C) stops the integration and returns what was computed, with status
    "interrupted", as a NaN/inf state stops it with status "diverged".
    """
    g0, Omega0, q0, qdot0 = _check(vehicle, actuators, duration, dt, method, g0, Omega0, q0, qdot0, output_every)
    system = _System(vehicle, actuators, forces)
    x0 = np.concatenate([Omega0, q0, qdot0, [0.0, 0.0]])
    start = _time.perf_counter()
    with np.errstate(over="ignore", invalid="ignore"):  # a state running to inf/NaN is detected and reported
        return _integrate(system, g0, x0, duration, dt, method, output_every, rtol, atol, progress, start)


def _integrate(system, g0, x0, duration, dt, method, output_every, rtol, atol, progress, start):
    if method == "rk4":
        times, poses, xs, status, message = _rk4(system, g0, x0, duration, dt, int(output_every), progress)
    else:
        times, poses, xs, status, message = _dop853(system, g0, x0, duration, dt * int(output_every), rtol, atol,
                                                    progress)
    wall = _time.perf_counter() - start
    return _result(system, times, poses, xs, method, dt, status, message, wall)


#: How many times over a run `simulate` calls its ``progress`` callback.
_PROGRESS_CALLS = 500


def _interrupted(t: float) -> str:
    return f"Interrupted (Ctrl-C) at t = {t:.6g} s; the run up to then is kept."


def _rk4(system: _System, g0, x0, duration, dt, every, progress=None):
    n_steps = int(round(duration / dt))
    if abs(n_steps * dt - duration) > 1e-9 * duration:
        raise SimulationError(f"duration {duration} s is not a whole number of steps dt = {dt} s; "
                              f"choose dt = duration / N (e.g. {duration / max(n_steps, 1):.6g} s).")
    g, x = g0.copy(), x0.copy()
    times, poses, xs = [0.0], [g.copy()], [x.copy()]
    status, message = "completed", f"RK4 (Munthe-Kaas) on SE(3), {n_steps} steps of {dt:g} s"
    h = dt
    report = max(1, n_steps // _PROGRESS_CALLS)
    try:
        status, message = _rk4_steps(system, g, x, n_steps, h, every, report, progress, times, poses, xs,
                                     status, message)
    except KeyboardInterrupt:
        status, message = "interrupted", _interrupted(times[-1])
    return np.array(times), np.array(poses), np.array(xs), status, message


def _rk4_steps(system, g, x, n_steps, h, every, report, progress, times, poses, xs, status, message):
    """The RK4 steps of `_rk4`, appending the kept samples to ``times``, ``poses`` and ``xs``; on a
    NaN/inf state the last finite one is kept too."""
    dt = h
    for i in range(n_steps):
        t = i * h
        if progress is not None and i % report == 0:
            progress(t)
        f1 = system.rates(t, g, x)
        k1 = x[:6]
        u2 = 0.5 * h * k1
        x2 = x + 0.5 * h * f1
        f2 = system.rates(t + 0.5 * h, g @ se3_exp(u2), x2)
        k2 = _dexpinv(u2, x2[:6])
        u3 = 0.5 * h * k2
        x3 = x + 0.5 * h * f2
        f3 = system.rates(t + 0.5 * h, g @ se3_exp(u3), x3)
        k3 = _dexpinv(u3, x3[:6])
        u4 = h * k3
        x4 = x + h * f3
        # Last stage at the left limit of t + h: a torque that jumps exactly at a step
        # boundary (pulse edges on the step grid) is then integrated without error.
        f4 = system.rates(np.nextafter((i + 1) * h, -np.inf), g @ se3_exp(u4), x4)
        k4 = _dexpinv(u4, x4[:6])
        g_new = g @ se3_exp(h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))
        x_new = x + h / 6.0 * (f1 + 2 * f2 + 2 * f3 + f4)
        if not (np.all(np.isfinite(x_new)) and np.all(np.isfinite(g_new))):
            if times[-1] < t:  # keep the last finite state, whatever output_every
                times.append(t)
                poses.append(g.copy())
                xs.append(x.copy())
            status = "diverged"
            message = (f"The state became NaN/inf at t = {t + h:.6g} s; the step dt = {dt:g} s is probably too long "
                       "for the fastest motion (a stiff PD gain, a fast rotor): reduce dt.")
            break
        g, x = g_new, x_new
        if (i + 1) % every == 0 or i + 1 == n_steps:
            times.append((i + 1) * h)
            poses.append(g.copy())
            xs.append(x.copy())
    return status, message


def _dop853(system: _System, g0, x0, duration, out_dt, rtol, atol, progress=None):
    def f(t, y):
        g = np.eye(4)
        g[:3, :3] = y[:9].reshape(3, 3)
        g[:3, 3] = y[9:12]
        x = y[12:]
        dx = system.rates(t, g, x)
        R = g[:3, :3]
        dR = R @ hat(x[:3])  # dg/dt = g Omega^, eq. 2.4
        db = R @ x[3:6]
        return np.concatenate([dR.ravel(), db, dx])

    breaks = sorted({b for a in system.actuators for b in a.breakpoints(duration) if 0.0 < b < duration})
    edges = [0.0, *breaks, duration]
    n_out = int(round(duration / out_dt))
    t_out = np.linspace(0.0, duration, n_out + 1) if abs(n_out * out_dt - duration) < 1e-9 * duration \
        else np.append(np.arange(0.0, duration, out_dt), duration)
    y = np.concatenate([g0[:3, :3].ravel(), g0[:3, 3], x0])
    times, ys = [0.0], [y.copy()]
    status, message = "completed", f"DOP853 rtol={rtol:g} atol={atol:g}, {len(edges) - 1} segment(s) split at actuator breakpoints"
    nfev = 0
    calls = [0]

    def f_reporting(t, y):
        calls[0] += 1
        if progress is not None and calls[0] % 50 == 0:
            progress(t)
        return f(t, y)

    for a, b in zip(edges[:-1], edges[1:]):
        if b - a <= 0:
            continue
        t_eval = np.append(t_out[(t_out > a + 1e-12) & (t_out < b - 1e-12)], b)
        # scipy's DOP853 stepped as solve_ivp steps it (same steps, same dense output at t_eval), so
        # that the samples reached before a Ctrl-C are kept
        solver = DOP853(f_reporting, a, y, b, rtol=rtol, atol=atol)
        done = 0
        try:
            while solver.status == "running":
                solver.step()
                if solver.status == "failed":
                    break
                upto = np.searchsorted(t_eval, solver.t, side="right")
                if upto > done:
                    values = solver.dense_output()(t_eval[done:upto])
                    for t, value in zip(t_eval[done:upto], values.T):
                        y = value.copy()  # the state at b when this is the segment's last step
                        if np.any(np.isclose(t, t_out, rtol=0, atol=1e-9)):
                            times.append(float(t))
                            ys.append(y)
                    done = upto
        except KeyboardInterrupt:
            status, message = "interrupted", _interrupted(times[-1])
            break
        nfev += solver.nfev
        if solver.status == "failed":
            status = "diverged"
            message = f"DOP853 stopped at t = {solver.t:.6g} s: the step size became too small"
            break
    message += f", {nfev} function evaluations"
    ys = np.array(ys)
    poses = np.zeros((len(ys), 4, 4))
    for k, yk in enumerate(ys):
        U, _, Vt = np.linalg.svd(yk[:9].reshape(3, 3))  # nearest rotation (drift is ~rtol)
        poses[k, :3, :3] = U @ Vt
        poses[k, :3, 3] = yk[9:12]
        poses[k, 3, 3] = 1.0
    return np.array(times), poses, ys[:, 12:], status, message


def _result(system, times, poses, xs, method, dt, status, message, wall) -> VehicleRun:
    v = system.vehicle
    n = v.n_joints
    N = len(times)
    Omega, q, qdot = xs[:, :6], xs[:, 6:6 + n], xs[:, 6 + n:6 + 2 * n]
    torques = np.zeros((N, n))
    energy = np.zeros(N)
    impulse = np.zeros((N, 6))
    com = np.zeros((N, 3))
    for k in range(N):
        torques[k] = system.torques(times[k], poses[k], Omega[k], q[k], qdot[k])
        energy[k] = v.energy(q[k], Omega[k], qdot[k])
        impulse[k] = v.inertial_impulse(poses[k], q[k], Omega[k], qdot[k])
        com[k] = poses[k, :3, :3] @ v.center_of_mass(q[k]) + poses[k, :3, 3]
    return VehicleRun(
        times=times, poses=poses, Omega=Omega, q=q, qdot=qdot, torques=torques, energy=energy, impulse=impulse,
        motor_work=xs[:, -2].copy(), external_work=xs[:, -1].copy(), com=com, joint_names=v.joint_names,
        method=method, dt=float(dt), status=status, message=message, wall_time=float(wall),
        **_body_geometry(v),
    )


def _body_geometry(v: Vehicle) -> dict:
    """The joints and sizes of the vehicle's internal bodies (the ``body_*`` fields of VehicleRun)."""
    kinds, axes, points, centers, masses, radii = [], [], [], [], [], []
    for body in v.bodies:
        a, p = body.joint.axis, body.joint.point
        m, c = mass_and_com(body.rigid, v.point)
        if m > 0:
            centre = v.point + c
            t = body.rigid.about(centre)
            scale = m
        else:  # a massless body (the propeller shell of section 6.2): the shape of its fluid tensor
            centre = p.copy()
            t = body.fluid.about(centre) if body.fluid is not None else None
            scale = float(np.trace(t.M)) / 3.0 if t is not None else 0.0
        axial = float(a @ t.J @ a) if t is not None else 0.0
        kinds.append(body.joint.kind)
        axes.append(a)
        points.append(p)
        centers.append(centre)
        masses.append(m)
        radii.append(float(np.sqrt(max(axial, 0.0) / scale)) if scale > 0 else 0.0)
    def vectors(x):
        return np.array(x, dtype=float).reshape(-1, 3)

    return {
        "body_names": tuple(b.name for b in v.bodies), "body_kinds": tuple(kinds), "body_axes": vectors(axes),
        "body_points": vectors(points), "body_centers": vectors(centers), "body_masses": np.array(masses, dtype=float),
        "body_radii": np.array(radii, dtype=float), "point": np.array(v.point, dtype=float),
    }
