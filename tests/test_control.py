"""Linearisation (5.1-5.8), pole placement (5.10), steady translations and their stability."""

import numpy as np
import pytest

from kirchhoff.control import VelocityController, linearize, pole_placement, steady_motions
from kirchhoff.dynamics import KirchhoffBody
from kirchhoff.inertia import SpatialInertia
from kirchhoff.integrators import simulate
from kirchhoff.lamb import lamb_ellipsoid


def random_total(rng):
    A = 0.4 * rng.normal(size=(6, 6))
    return SpatialInertia(np.diag([2.0, 3.0, 5.0, 11.0, 13.0, 17.0]) + A @ A.T)


def jacobian(body, Omega0, eps=1e-6):
    """Central differences of dOmega/dt (free body) at Omega0."""
    Jac = np.empty((6, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = eps
        Jac[:, j] = (body.acceleration(0.0, np.eye(4), Omega0 + d)
                     - body.acceleration(0.0, np.eye(4), Omega0 - d)) / (2 * eps)
    return Jac


def prolate_spheroid(rho=1025.0, a=1.5, b=0.25):
    """Uniform neutrally buoyant prolate spheroid (semi-axes a, b, b) plus Lamb's fluid tensor."""
    V = 4.0 / 3.0 * np.pi * a * b * b
    m = rho * V
    I = m / 5.0 * np.array([2 * b * b, a * a + b * b, a * a + b * b])
    return SpatialInertia.rigid_body(m, inertia_at_com=I) + lamb_ellipsoid((a, b, b), rho)


def test_K_is_eq_5_7_and_A_is_the_jacobian(rng):
    """K dOmega = ad*_{dOmega} JJ Omega0 + ad*_{Omega0} JJ dOmega (5.3); A = -JJ^-1 K = FD Jacobian."""
    from kirchhoff.se3 import ad_star

    JJ = random_total(rng)
    body = KirchhoffBody(JJ)
    Omega0 = rng.normal(size=6)
    lin = linearize(body, Omega0)
    for _ in range(3):
        d = rng.normal(size=6)
        np.testing.assert_allclose(lin.K @ d, ad_star(d) @ JJ.matrix @ Omega0 + ad_star(Omega0) @ JJ.matrix @ d,
                                   rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jacobian(body, Omega0), lin.A, rtol=1e-7, atol=1e-7 * np.abs(lin.A).max())
    np.testing.assert_allclose(lin.feedforward, ad_star(Omega0) @ JJ.matrix @ Omega0)


def test_pole_placement_gives_eig_P(rng):
    JJ = random_total(rng)
    lin = linearize(JJ, rng.normal(size=6))
    # a general real P with complex eigenvalues
    Q = rng.normal(size=(6, 6))
    target = np.array([-1.0, -2.0, -0.5 + 1.5j, -0.5 - 1.5j, -3.0 + 0.2j, -3.0 - 0.2j])
    blocks = np.zeros((6, 6))
    blocks[0, 0], blocks[1, 1] = -1.0, -2.0
    blocks[2:4, 2:4] = [[-0.5, 1.5], [-1.5, -0.5]]
    blocks[4:6, 4:6] = [[-3.0, 0.2], [-0.2, -3.0]]
    P = Q @ blocks @ np.linalg.inv(Q)
    L = pole_placement(lin, P)
    closed = lin.A + np.linalg.solve(lin.JJ, L)
    lam = np.linalg.eigvals(closed)
    key = lambda z: (round(z.real, 6), round(z.imag, 6))
    np.testing.assert_allclose(sorted(lam, key=key), sorted(target, key=key), atol=1e-9)
    np.testing.assert_allclose(closed, P, atol=1e-9 * np.abs(P).max())


def test_controller_stabilises_the_unstable_translation():
    """Closed loop about the (unstable) long-axis translation: FD Jacobian = P, and Omega -> Omega0."""
    JJ = prolate_spheroid()
    Omega0 = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0])
    poles = np.array([-1.0, -1.5, -2.0, -2.5, -3.0, -3.5])
    ctrl = VelocityController(JJ, Omega0, poles)
    body = KirchhoffBody(JJ, (ctrl,))
    np.testing.assert_allclose(jacobian(body, Omega0), np.diag(poles), atol=1e-7)
    assert np.abs(body.acceleration(0.0, np.eye(4), Omega0)).max() < 1e-12
    start = Omega0 + np.array([0.05, -0.1, 0.08, 0.2, -0.3, 0.1])
    tr = simulate(body, start, t_span=(0.0, 10.0), dt=0.01, save_every=100)
    assert tr.compiled
    # slowest pole -1/s: the error after 10 s is below e^-10 of the start (times a modest constant)
    assert np.abs(tr.velocities[-1] - Omega0).max() < 3 * np.exp(-10.0) * np.abs(start - Omega0).max()
    # without control the same start departs from the steady motion
    free = simulate(KirchhoffBody(JJ), start, t_span=(0.0, 10.0), dt=0.01, save_every=100)
    assert np.abs(free.velocities[-1] - Omega0).max() > 0.1


def test_steady_translations_of_a_prolate_spheroid():
    """Long axis (smallest mass): unstable with lambda^2 = (m2 - m1) m1 v^2 / (j3 m2); short axes neutral.

    The rate follows from the linearisation: translating at v along x,
    j3 dr' = -(m2 - m1) v dv2 and m2 dv2' = -m1 v dr.
    """
    JJ = prolate_spheroid()
    v = 2.0
    motions = steady_motions(JJ, speed=v)
    long_axis = motions[0]
    np.testing.assert_allclose(np.abs(long_axis.axis), [1.0, 0.0, 0.0], atol=1e-12)
    m1, m2, j3 = JJ.M[0, 0], JJ.M[1, 1], JJ.J[2, 2]
    rate = np.sqrt((m2 - m1) * m1 * v**2 / (j3 * m2))
    assert not long_axis.stable
    assert long_axis.growth_rate == pytest.approx(rate, rel=1e-9)
    for short in motions[1:]:
        assert short.stable
        assert abs(np.abs(short.axis[0])) < 1e-12
        # oscillatory about the short axis: a purely imaginary pair of (m1 - m2) m2 v^2 / (j m1)
        w = np.sqrt((m2 - m1) * m2 * v**2 / (JJ.J[1, 1] * m1))
        assert np.min(np.abs(short.eigenvalues - 1j * w)) < 1e-9 * w


def test_perturbed_unstable_translation_grows_at_the_predicted_rate():
    JJ = prolate_spheroid()
    motion = steady_motions(JJ, speed=2.0)[0]
    lam, vecs = np.linalg.eig(linearize(JJ, motion.Omega0).A)
    k = np.argmax(lam.real)
    e = np.real(vecs[:, k])
    e /= np.abs(e).max()
    body = KirchhoffBody(JJ)
    rate = motion.growth_rate
    T = 12.0 / rate                       # grows by e^12 from 1e-10: still linear
    tr = simulate(body, motion.Omega0 + 1e-10 * e, t_span=(0.0, T), dt=T / 4000, save_every=40)
    dev = np.linalg.norm(tr.velocities - motion.Omega0, axis=1)
    late = tr.times > 0.3 * T              # past the transient of the other modes
    slope = np.polyfit(tr.times[late], np.log(dev[late]), 1)[0]
    assert slope == pytest.approx(rate, rel=2e-3)


def test_steady_motion_with_coupling_is_still_a_solution(rng):
    JJ = random_total(rng)
    body = KirchhoffBody(JJ)
    for motion in steady_motions(JJ):
        assert np.abs(body.acceleration(0.0, np.eye(4), motion.Omega0)).max() < 1e-12
        np.testing.assert_allclose(jacobian(body, motion.Omega0), linearize(JJ, motion.Omega0).A, atol=1e-7)


def test_errors(rng):
    JJ = random_total(rng)
    lin = linearize(JJ, np.zeros(6))
    with pytest.raises(ValueError, match=r"closed-loop matrix P as \(6, 6\), or its diagonal \(6,\)"):
        pole_placement(lin, np.eye(3))
    with pytest.raises(ValueError, match="Expected a Linearization"):
        pole_placement(np.eye(6), np.eye(6))
    with pytest.raises(ValueError, match=r"`Omega0` to have shape \(6,\)"):
        linearize(JJ, np.zeros(4))
    with pytest.raises(ValueError, match="KirchhoffBody or a SpatialInertia"):
        linearize(np.eye(6), np.zeros(6))
    with pytest.raises(ValueError, match="`speed` must be a positive number of m/s"):
        steady_motions(JJ, speed=0.0)
    with pytest.raises(ValueError, match="positive definite"):
        linearize(SpatialInertia(-np.eye(6)), np.zeros(6))
