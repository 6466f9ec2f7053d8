"""Inertial navigation (5.11-5.12) and the control loop of figure 5.1 with it."""

import numpy as np
import pytest

from kirchhoff.control import VelocityController
from kirchhoff.dynamics import KirchhoffBody
from kirchhoff.forces import BodyWrench, GravityBuoyancy, LinearDamping
from kirchhoff.inertia import SpatialInertia
from kirchhoff.integrators import simulate
from kirchhoff.navigation import ImuModel, ImuSamples, imu_from_trajectory, navigate, simulate_with_navigation
from kirchhoff.se3 import pose, so3_exp

GRAV = 9.80665


def tumbling_body():
    rng = np.random.default_rng(11)
    A = 0.3 * rng.normal(size=(6, 6))
    JJ = SpatialInertia(np.diag([2.0, 3.0, 5.0, 30.0, 35.0, 40.0]) + A @ A.T)
    forces = (GravityBuoyancy(25.0, 24.0 / 1025.0, (0.01, 0.0, -0.05), (0.0, 0.0, 0.02)),
              BodyWrench([0.1, 0.0, -0.05, 2.0, 0.5, 0.0]),
              LinearDamping(np.diag([0.2, 0.2, 0.2, 1.0, 1.0, 1.0])))
    return KirchhoffBody(JJ, forces)


def diagonal_body(forces=()):
    return KirchhoffBody(SpatialInertia(np.diag([2.0, 3.0, 4.0, 30.0, 40.0, 50.0])), forces)


def test_noise_free_navigation_reproduces_the_trajectory():
    """IN from exact IMU samples of a tumbling, forced body: error O(h^4) in v, R and b.

    Measured max errors over 4 s (navigation step 0.1 / 0.05 / 0.025 s):
    v 1.6e-4 / 1.0e-5 / 6.5e-7 m/s, R 2.5e-6 / 1.6e-7 / 9.7e-9, b 3.3e-4 /
    2.1e-5 / 1.3e-6 m: ratio 16 per halving, the RK4 order.
    """
    body = tumbling_body()
    Om0 = np.array([0.4, -0.3, 0.6, 1.0, 0.2, -0.1])
    g0 = pose(so3_exp([0.3, 0.1, -0.2]), [1.0, 2.0, -3.0])
    truth = simulate(body, Om0, g0, t_span=(0.0, 4.0), dt=0.0025, method="rk4")
    errors = []
    for step in (0.1, 0.05):
        every = round(step / 2 / 0.0025)
        idx = np.arange(0, len(truth.times), every)
        sub = simulate(body, Om0, g0, t_span=(0.0, 4.0), dt=0.0025, save_every=every)
        samples = imu_from_trajectory(body, sub)
        nav = navigate(samples, g0[:3, :3], Om0[3:], g0[:3, 3])
        ref = idx[::2]
        ev = np.abs(nav.velocities - truth.velocities[ref, 3:]).max()
        eR = np.abs(nav.rotations - truth.poses[ref, :3, :3]).max()
        eb = np.abs(nav.positions - truth.poses[ref, :3, 3]).max()
        errors.append((ev, eR, eb))
        np.testing.assert_allclose(nav.Omega[:, :3], truth.velocities[ref, :3], atol=1e-12)
    (ev1, eR1, eb1), (ev2, eR2, eb2) = errors
    assert ev2 < 2e-5 and eR2 < 3e-7 and eb2 < 4e-5
    assert 14 < ev1 / ev2 < 18 and 14 < eR1 / eR2 < 18 and 14 < eb1 / eb2 < 18


def test_accelerometer_bias_gives_linear_velocity_drift():
    """Non-rotating body in steady translation: v error = bias t, position error = bias t^2 / 2."""
    body = diagonal_body()
    Om0 = np.array([0.0, 0.0, 0.0, 1.5, 0.0, 0.0])
    tr = simulate(body, Om0, t_span=(0.0, 10.0), dt=0.05)
    bias = np.array([0.01, -0.02, 0.005])
    samples = imu_from_trajectory(body, tr, ImuModel(accel_bias=bias))
    nav = navigate(samples, v0=Om0[3:])
    t = nav.times[:, None]
    np.testing.assert_allclose(nav.velocities - Om0[3:], bias * t, atol=1e-12)
    true_b = tr.poses[::2, :3, 3]
    np.testing.assert_allclose(nav.positions - true_b, 0.5 * bias * t**2, atol=1e-11)


def test_gyro_bias_rotates_the_estimate():
    """Body at rest: the attitude estimate turns at the bias rate, R_hat = exp(bias t x)."""
    body = diagonal_body()
    tr = simulate(body, np.zeros(6), t_span=(0.0, 5.0), dt=0.05)
    bias = np.array([1e-3, -2e-3, 5e-4])
    nav = navigate(imu_from_trajectory(body, tr, ImuModel(gyro_bias=bias)))
    for t, R in zip(nav.times, nav.rotations):
        np.testing.assert_allclose(R, so3_exp(bias * t), atol=1e-13)


def test_accelerometer_noise_random_walk_matches_the_rk4_weights():
    """Var of the velocity error = h^2 sigma^2 (2/36 + N 16/36 + (N - 1) 4/36) per axis (RK4 weights)."""
    body = diagonal_body()
    tr = simulate(body, np.zeros(6), t_span=(0.0, 2.0), dt=0.05)
    imu = ImuModel(accel_noise=0.1)
    rng = np.random.default_rng(2024)
    finals = np.array([navigate(imu_from_trajectory(body, tr, imu, rng)).velocities[-1] for _ in range(300)])
    N = (len(tr.times) - 1) // 2
    h = 0.1
    expected = h**2 * 0.1**2 * (2 / 36 + N * 16 / 36 + (N - 1) * 4 / 36)
    assert np.var(finals) == pytest.approx(expected, rel=0.15)
    assert abs(np.mean(finals)) < 4 * np.sqrt(expected / finals.size)
    # seeded: reproducible
    a = navigate(imu_from_trajectory(body, tr, imu, np.random.default_rng(5))).velocities
    b = navigate(imu_from_trajectory(body, tr, imu, np.random.default_rng(5))).velocities
    np.testing.assert_array_equal(a, b)


def test_closed_loop_with_navigation_converges_like_truth_feedback():
    body = tumbling_body()
    JJ = body.inertia
    Omega_cmd = np.array([0.0, 0.0, 0.1, 1.0, 0.0, 0.0])
    ctrl = VelocityController(JJ, Omega_cmd, [-2.0, -2.0, -2.0, -1.0, -1.0, -1.0])
    start = np.array([0.2, -0.1, 0.0, 0.3, 0.2, 0.0])
    res = simulate_with_navigation(body, ctrl, start, t_span=(0.0, 8.0), dt=0.02)
    # noise-free: the estimate equals the truth up to integration error
    assert np.abs(res.estimated - res.trajectory.velocities).max() < 1e-6
    # the other forces (gravity, the body wrench, damping) are not compensated: the loop settles
    # where the proportional feedback balances them, the same as with truth feedback
    # continuous truth feedback differs only by the zero-order hold of the 0.02 s digital loop,
    # O(dt |pole|) (measured 2.9e-3)
    truth = simulate(KirchhoffBody(JJ, body.forces + (ctrl,)), start, t_span=(0.0, 8.0), dt=0.02)
    assert np.abs(res.trajectory.velocities - truth.velocities).max() < 5e-3
    assert np.abs(np.diff(res.trajectory.velocities[-50:], axis=0)).max() < 1e-3


def test_accelerometer_bias_in_the_loop_drags_the_true_velocity():
    """Hover (Omega0 = 0) on a biased estimate: true v -> -bias t - bias / p for P = p 1, p < 0.

    With v_hat = v + bias t (non-rotating) and dv/dt = p v_hat, the particular
    solution is v = -bias t - bias / p.
    """
    m = 30.0
    body = diagonal_body((GravityBuoyancy(m, m / 1025.0),))
    p = -2.0
    ctrl = VelocityController(body.inertia, np.zeros(6), np.full(6, p))
    bias = np.array([0.02, 0.0, 0.0])     # along a principal axis of M: no Munk moment, no rotation
    res = simulate_with_navigation(body, ctrl, np.zeros(6), t_span=(0.0, 10.0), dt=0.02,
                                   imu=ImuModel(accel_bias=bias))
    t = res.trajectory.times
    late = t > 6.0
    expected = -bias * t[late, None] - bias / p
    np.testing.assert_allclose(res.trajectory.velocities[late, 3:], expected, atol=1e-4)
    assert np.abs(res.trajectory.velocities[:, :3]).max() < 1e-12    # no rotation


def test_errors():
    t = np.linspace(0.0, 1.0, 4)
    with pytest.raises(ValueError, match="odd number >= 3 of equally spaced IMU samples"):
        ImuSamples(t, np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"gyro must have shape \(n, 3\)"):
        ImuSamples(np.linspace(0, 1, 5), np.zeros((5, 2)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="equally spaced"):
        ImuSamples(np.array([0.0, 0.1, 0.3]), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="needs a random generator"):
        ImuModel(accel_noise=0.1).measure(np.eye(3), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="ImuModel.accel_noise must be a finite non-negative"):
        ImuModel(accel_noise=-1.0)
    with pytest.raises(ValueError, match=r"`R0` as a \(3, 3\) matrix"):
        navigate(ImuSamples(np.linspace(0, 1, 3), np.zeros((3, 3)), np.zeros((3, 3))), R0=np.eye(4))
