"""Inertial navigation from gyros and accelerometers (thesis 5.1.3, eqs. 5.11-5.12).

Sensors (strapdown, at the body reference point O, body axes):

* gyro: the body angular rate omega (rad/s) plus bias and white noise;
* accelerometer: the specific force ``f = a - R^T g_vec`` (m/s^2), with
  ``a = dv/dt + omega x v`` the absolute acceleration of O in body axes
  (thesis 4.5.1) and ``g_vec = -gravity * up`` the gravitational acceleration
  in inertial axes; plus bias and white noise. A body at rest reads
  ``f = +gravity * R^T up``.

Navigation equations (5.11), (5.12), with gravity restored from the estimated
attitude:

    dQ/dt = Q (omega x),   dv/dt = f - gravity Q^T up - omega x v,   db/dt = Q v,

Q the estimated rotation body -> inertial, v the estimated velocity of O in
body axes, b the estimated position (m, inertial). The estimated body velocity
``Omega_hat = (omega_measured, v)`` is what feeds the controller (figure 5.1).

Integration: a Runge-Kutta-Munthe-Kaas step of order 4 on SO(3) x R^3 x R^3
over two sample intervals, whose three samples (t, t + h/2, t + h) are exactly
RK4's stage times, so no interpolation of the measurements is needed: the IMU
runs at twice the navigation rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kirchhoff.errors import InputError

from kirchhoff.control import VelocityController
from kirchhoff.dynamics import KirchhoffBody
from kirchhoff.forces import STANDARD_GRAVITY
from kirchhoff.integrators import Trajectory, finish_trajectory, time_grid, check_Omega, check_pose, rkmk4_step
from kirchhoff.se3 import pose, so3_exp

__all__ = [
    "ImuModel",
    "ImuSamples",
    "NavigationResult",
    "ClosedLoopResult",
    "imu_from_trajectory",
    "navigate",
    "simulate_with_navigation",
]


def _vec3(x, name, unit) -> np.ndarray:
    a = np.array(x, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"Expected `{name}` ({unit}) as 3 finite numbers, got {x!r}.")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class ImuModel:
    """Errors of a strapdown IMU and the gravity model of the navigation.

    gyro_bias (3,) rad/s and accel_bias (3,) m/s^2, body axes, constant;
    gyro_noise (rad/s) and accel_noise (m/s^2): standard deviation of the
    white noise added to every sample, per axis; gravity (m/s^2) and up
    (unit vector, inertial axes, default z up) as in
    :class:`kirchhoff.forces.GravityBuoyancy`.
    """

    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_noise: float = 0.0
    accel_noise: float = 0.0
    gravity: float = STANDARD_GRAVITY
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def __post_init__(self):
        object.__setattr__(self, "gyro_bias", _vec3(self.gyro_bias, "gyro_bias", "rad/s, body axes"))
        object.__setattr__(self, "accel_bias", _vec3(self.accel_bias, "accel_bias", "m/s^2, body axes"))
        up = _vec3(self.up, "up", "unit vector, inertial axes")
        if abs(np.linalg.norm(up) - 1.0) > 1e-9:
            raise InputError(f"`up` must be a unit vector in inertial axes, got norm {np.linalg.norm(up):.6g}.")
        object.__setattr__(self, "up", up)
        for name, unit in (("gyro_noise", "rad/s"), ("accel_noise", "m/s^2"), ("gravity", "m/s^2")):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise InputError(f"ImuModel.{name} must be a finite non-negative number of {unit}, got {v!r}.")
            object.__setattr__(self, name, float(v))

    @property
    def noisy(self) -> bool:
        return self.gyro_noise > 0 or self.accel_noise > 0

    def measure(self, R, Omega, Omega_dot, rng=None) -> tuple:
        """(gyro (3,), accel (3,)) for the rotation R, velocity Omega and its rate (body axes)."""
        w, v = Omega[:3], Omega[3:]
        a = Omega_dot[3:] + np.cross(w, v)               # absolute acceleration of O, body axes (4.5.1)
        f = a + self.gravity * (R.T @ self.up)           # specific force a - R^T g_vec
        gyro = w + self.gyro_bias
        accel = f + self.accel_bias
        if self.noisy:
            if rng is None:
                raise InputError("A noisy ImuModel needs a random generator: pass rng=numpy.random.default_rng(seed).")
            gyro = gyro + self.gyro_noise * rng.standard_normal(3)
            accel = accel + self.accel_noise * rng.standard_normal(3)
        return gyro, accel


@dataclass(frozen=True)
class ImuSamples:
    """IMU samples: times (n,) s, gyro (n, 3) rad/s, accel (n, 3) specific force m/s^2, body axes."""

    times: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.times, dtype=float)
        n = t.shape[0] if t.ndim == 1 else -1
        for name in ("gyro", "accel"):
            a = np.asarray(getattr(self, name), dtype=float)
            if t.ndim != 1 or a.shape != (n, 3):
                raise InputError(f"ImuSamples.{name} must have shape (n, 3) matching times (n,), "
                                 f"got {a.shape} for times {t.shape}.")
        if n < 3 or n % 2 == 0:
            raise InputError(
                f"Inertial navigation needs an odd number >= 3 of equally spaced IMU samples (two per "
                f"navigation step), got {n}; drop the last sample or sample at half the navigation step."
            )
        dt = np.diff(t)
        if np.any(dt <= 0) or np.abs(dt - dt[0]).max() > 1e-9 * max(1.0, abs(t[-1])):
            raise InputError("IMU sample times must be increasing and equally spaced.")
        for name, a in (("times", t), ("gyro", self.gyro), ("accel", self.accel)):
            a = np.ascontiguousarray(a, dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)


@dataclass(frozen=True)
class NavigationResult:
    """Inertial-navigation estimates at every other IMU sample (the navigation steps).

    times (m,) s; rotations (m, 3, 3) body -> inertial; velocities (m, 3) m/s,
    body axes; positions (m, 3) m, inertial; Omega (m, 6) the estimated body
    velocity (measured gyro rate, estimated v); status, message.
    """

    times: np.ndarray
    rotations: np.ndarray
    velocities: np.ndarray
    positions: np.ndarray
    Omega: np.ndarray
    status: str
    message: str


def imu_from_trajectory(body: KirchhoffBody, trajectory: Trajectory, imu: ImuModel = ImuModel(),
                        rng=None) -> ImuSamples:
    """Simulated IMU readings along a trajectory of ``body`` (its forces give dOmega/dt).

    For navigation at step h, simulate with output every h/2 (``save_every``).
    """
    if not isinstance(trajectory, Trajectory):
        raise InputError(f"Expected a Trajectory from simulate(), got {type(trajectory).__name__}.")
    gyro = np.empty((len(trajectory.times), 3))
    accel = np.empty_like(gyro)
    for k, (t, g, Om) in enumerate(zip(trajectory.times, trajectory.poses, trajectory.velocities)):
        gyro[k], accel[k] = imu.measure(g[:3, :3], Om, body.acceleration(t, g, Om), rng)
    return ImuSamples(trajectory.times, gyro, accel)


def _rotation0(R0) -> np.ndarray:
    """Validated initial rotation (3, 3), body -> inertial; identity if None."""
    if R0 is None:
        return np.eye(3)
    R = np.asarray(R0, dtype=float)
    if R.shape != (3, 3):
        raise InputError(f"Expected the initial rotation `R0` as a (3, 3) matrix, got shape {R.shape}.")
    return pose(R)[:3, :3]  # validates R (orthogonal, det +1)


def _nav_rhs(Q, v, w, f, gravity, up):
    """(dv/dt, db/dt) of eqs. 5.12 with gravity restored, and the stage's omega."""
    return f - gravity * (Q.T @ up) - np.cross(w, v), Q @ v


def _nav_step(Q, v, b, h, samples, imu: ImuModel):
    """RKMK4 step of (Q, v, b) over h with samples (gyro, accel) at t, t + h/2, t + h."""
    (w0, f0), (w1, f1), (w2, f2) = samples
    g, up = imu.gravity, imu.up

    def dexpinv_neg(theta, w):                  # SO(3): w + theta x w / 2 + theta x (theta x w) / 12
        c = np.cross(theta, w)
        return w + 0.5 * c + np.cross(theta, c) / 12.0

    kv1, kb1 = _nav_rhs(Q, v, w0, f0, g, up)
    kt1 = w0
    th = 0.5 * h * kt1
    Q2 = Q @ so3_exp(th)
    v2 = v + 0.5 * h * kv1
    kt2 = dexpinv_neg(th, w1)
    kv2, kb2 = _nav_rhs(Q2, v2, w1, f1, g, up)
    th = 0.5 * h * kt2
    Q3 = Q @ so3_exp(th)
    v3 = v + 0.5 * h * kv2
    kt3 = dexpinv_neg(th, w1)
    kv3, kb3 = _nav_rhs(Q3, v3, w1, f1, g, up)
    th = h * kt3
    Q4 = Q @ so3_exp(th)
    v4 = v + h * kv3
    kt4 = dexpinv_neg(th, w2)
    kv4, kb4 = _nav_rhs(Q4, v4, w2, f2, g, up)
    theta = h / 6.0 * (kt1 + 2 * kt2 + 2 * kt3 + kt4)
    return (Q @ so3_exp(theta), v + h / 6.0 * (kv1 + 2 * kv2 + 2 * kv3 + kv4),
            b + h / 6.0 * (kb1 + 2 * kb2 + 2 * kb3 + kb4))


def navigate(samples: ImuSamples, R0=None, v0=(0.0, 0.0, 0.0), b0=(0.0, 0.0, 0.0),
             imu: ImuModel = ImuModel()) -> NavigationResult:
    """Integrate eqs. 5.11-5.12 over IMU samples from the initial estimate (R0, v0, b0).

    R0 (3, 3) body -> inertial (default identity), v0 (3,) m/s body axes, b0
    (3,) m inertial. Only ``imu.gravity`` and ``imu.up`` are used here (the
    navigator does not know the sensor errors). One navigation step per two
    sample intervals (see the module docstring).
    """
    if not isinstance(samples, ImuSamples):
        raise InputError(f"Expected ImuSamples, got {type(samples).__name__}.")
    Q = _rotation0(R0)
    v = _vec3(v0, "v0", "m/s, body axes").copy()
    b = _vec3(b0, "b0", "m, inertial axes").copy()
    idx = np.arange(0, samples.times.shape[0], 2)
    m = idx.shape[0]
    Rs, vs, bs, Om = np.empty((m, 3, 3)), np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 6))
    Rs[0], vs[0], bs[0] = Q, v, b
    Om[0] = np.concatenate([samples.gyro[0], v])
    for j in range(1, m):
        k = idx[j - 1]
        h = samples.times[k + 2] - samples.times[k]
        sm = [(samples.gyro[i], samples.accel[i]) for i in (k, k + 1, k + 2)]
        Q, v, b = _nav_step(Q, v, b, h, sm, imu)
        Rs[j], vs[j], bs[j] = Q, v, b
        Om[j] = np.concatenate([samples.gyro[k + 2], v])
    return NavigationResult(samples.times[idx], Rs, vs, bs, Om, "success",
                            f"RKMK4 inertial navigation, {m - 1} steps of {2 * (samples.times[1] - samples.times[0]):.6g} s.")


@dataclass(frozen=True)
class ClosedLoopResult:
    """The control loop of figure 5.1 with inertial navigation in the feedback.

    trajectory: the true motion (Trajectory); estimated: (n, 6) Omega_hat at
    the same times; commands: (n, 6) the control wrench held over each step
    (moment about O N m, force N, body axes; the last row repeats the one
    before); navigation: the NavigationResult.
    """

    trajectory: Trajectory
    estimated: np.ndarray
    commands: np.ndarray
    navigation: NavigationResult


def simulate_with_navigation(body: KirchhoffBody, controller: VelocityController, Omega0, g0=None, *,
                             t_span, dt: float, imu: ImuModel = ImuModel(), rng=None,
                             nav_initial=None) -> ClosedLoopResult:
    """Digital velocity control on the inertial-navigation estimate (section 5.1.3, figure 5.1).

    Every control step of length dt: the wrench ``controller.command(Omega_hat)``
    is held constant (zero-order hold) while the true body (``body``, its own
    forces plus the held wrench) is integrated by two RKMK4 half steps; the IMU
    is sampled at t, t + dt/2, t + dt and the navigator advances by one step to
    give the next Omega_hat. ``nav_initial`` = (R0, v0, b0) is the
    navigator's initial estimate (default: the true initial state).
    """
    if not isinstance(body, KirchhoffBody):
        raise InputError(f"Expected a KirchhoffBody, got {type(body).__name__}.")
    if not isinstance(controller, VelocityController):
        raise InputError(f"Expected a VelocityController, got {type(controller).__name__}.")
    Om = check_Omega(Omega0)
    g = check_pose(g0)
    t0, _, n_steps, h, _, times = time_grid(t_span, dt, 1)
    if imu.noisy and rng is None:
        raise InputError("A noisy ImuModel needs a random generator: pass rng=numpy.random.default_rng(seed).")
    if nav_initial is None:
        Q, v_hat, b_hat = g[:3, :3].copy(), Om[3:].copy(), g[:3, 3].copy()
    else:
        R0, v0, b0 = nav_initial
        Q = _rotation0(R0)
        v_hat, b_hat = _vec3(v0, "v0", "m/s").copy(), _vec3(b0, "b0", "m").copy()
    poses, vels = np.empty((n_steps + 1, 4, 4)), np.empty((n_steps + 1, 6))
    est, cmds = np.empty((n_steps + 1, 6)), np.empty((n_steps + 1, 6))
    Rs, bs = np.empty((n_steps + 1, 3, 3)), np.empty((n_steps + 1, 3))
    # the gyro reading at t0 (independent of the wrench, which is not known yet)
    gyro0, _ = imu.measure(g[:3, :3], Om, np.zeros(6), rng)
    Om_hat = np.concatenate([gyro0, v_hat])
    for k in range(n_steps + 1):
        t = t0 + k * h
        W = controller.command(Om_hat)
        poses[k], vels[k], est[k], cmds[k], Rs[k], bs[k] = g, Om, Om_hat, W, Q, b_hat
        if k == n_steps:
            break
        # IMU at the start of the step sees the held wrench W
        s0 = imu.measure(g[:3, :3], Om, body.acceleration(t, g, Om, W), rng)
        g1, O1 = rkmk4_step(body, t, g, Om, 0.5 * h, W)
        s1 = imu.measure(g1[:3, :3], O1, body.acceleration(t + 0.5 * h, g1, O1, W), rng)
        g, Om = rkmk4_step(body, t + 0.5 * h, g1, O1, 0.5 * h, W)
        s2 = imu.measure(g[:3, :3], Om, body.acceleration(t + h, g, Om, W), rng)
        Q, v_hat, b_hat = _nav_step(Q, v_hat, b_hat, h, (s0, s1, s2), imu)
        Om_hat = np.concatenate([s2[0], v_hat])
        if not (np.all(np.isfinite(Om)) and np.all(np.isfinite(Om_hat))):
            raise InputError(f"The closed loop blew up at t = {t:.6g} s; reduce dt or soften the poles.")
    traj = finish_trajectory(body, times, poses, vels, "rk4", h, 2 * n_steps, False,
                   f"closed loop with inertial navigation: {n_steps} control steps of {h:.6g} s, "
                   "two RKMK4 half steps each.")
    nav = NavigationResult(times, Rs, est[:, 3:].copy(), bs, est.copy(), "success",
                           "inertial navigation inside the control loop")
    return ClosedLoopResult(traj, est, cmds, nav)
