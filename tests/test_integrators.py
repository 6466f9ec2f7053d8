"""RKMK4, the Lie-Poisson integrator and the scipy reference on Kirchhoff's equations.

Measured drifts (free tumbling body of ``tumbling``, Omega0 of ``OMEGA0``):
RKMK4 max relative energy drift over 20 s 2.3e-9 at h = 0.02 s, 24x smaller
at h/2, velocity error 16x smaller (order 4), Casimirs drift like the energy;
Lie-Poisson Casimirs |p|^2, p.pi to ~2e-14 (round-off) for any h, energy
error O(h^2) (3.5e-5 at h = 0.02 s, 8.8e-6 at 0.01 s) bounded over 2e4
steps (same in the first and last quarter of 400 s); both agree with DOP853
at rtol 1e-12 to their order.
"""

import numpy as np
import pytest

from kirchhoff import _kernels as K
from kirchhoff.dynamics import KirchhoffBody
from kirchhoff.forces import (
    BodyWrench,
    GravityBuoyancy,
    LinearDamping,
    QuadraticDamping,
    TimeBodyWrench,
)
from kirchhoff.inertia import SpatialInertia
from kirchhoff.integrators import IntegrationError, rkmk4_step, simulate
from kirchhoff.se3 import ad, pose, se3_exp, so3_exp

OMEGA0 = np.array([0.6, 1.1, -0.4, 0.3, -0.2, 0.5])


@pytest.fixture
def tumbling():
    rng = np.random.default_rng(7)
    A = 0.3 * rng.normal(size=(6, 6))
    return KirchhoffBody(SpatialInertia(np.diag([2.0, 3.0, 5.0, 11.0, 13.0, 17.0]) + A @ A.T))


def test_rk4_agrees_with_scipy(tumbling):
    g0 = pose(so3_exp([0.1, 0.2, 0.3]), [1.0, -2.0, 0.5])
    ref = simulate(tumbling, OMEGA0, g0, t_span=(0.0, 10.0), dt=0.01, method="scipy")
    rk = simulate(tumbling, OMEGA0, g0, t_span=(0.0, 10.0), dt=0.01, method="rk4")
    assert rk.compiled and not ref.compiled
    np.testing.assert_allclose(rk.times, ref.times)
    assert np.abs(rk.velocities - ref.velocities).max() < 1e-8
    assert np.abs(rk.poses - ref.poses).max() < 1e-8
    # scipy conserves the invariants to its tolerance
    assert max(ref.relative_drift().values()) < 1e-9


def test_rk4_is_fourth_order(tumbling):
    """Halving h: the error vs scipy falls by 16.1 and the energy drift by 24 (measured).

    Measured max relative energy drift over 20 s: 6.3e-8 (h = 0.04), 2.3e-9
    (0.02), 9.6e-11 (0.01): ratios 27 and 24, i.e. at least order 4 (the
    energy error's h^4 coefficient is small here); the velocity error is
    cleanly O(h^4): 7.1e-7, 4.4e-8, 2.7e-9.
    """
    ref = simulate(tumbling, OMEGA0, t_span=(0.0, 20.0), dt=0.16, method="scipy")
    drift, err = [], []
    for h in (0.02, 0.01):
        tr = simulate(tumbling, OMEGA0, t_span=(0.0, 20.0), dt=h, save_every=round(0.16 / h))
        drift.append(tr.relative_drift()["energy"])
        err.append(np.abs(tr.velocities - ref.velocities).max())
    assert 15 < err[0] / err[1] < 17.5
    assert 14 < drift[0] / drift[1] < 32
    assert drift[0] > 1e-9     # the step is large enough for the drift to be visible


def test_rk4_pose_stays_on_se3(tumbling):
    tr = simulate(tumbling, OMEGA0, t_span=(0.0, 50.0), dt=0.01, save_every=500)
    R = tr.poses[:, :3, :3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
    assert err < 1e-13
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-13)


def test_lie_poisson_keeps_casimirs_and_bounds_energy(tumbling):
    """2e4 steps of h = 0.02 s: Casimirs and the inertial impulse to round-off; energy bounded."""
    tr = simulate(tumbling, OMEGA0, t_span=(0.0, 400.0), dt=0.02, method="lie-poisson", save_every=10)
    d = tr.relative_drift()
    assert d["p2"] < 1e-12 and d["p.pi"] < 1e-12
    mu = tr.inertial_impulse
    assert np.abs(mu - mu[0]).max() < 1e-11 * np.abs(mu[0]).max()
    dE = np.abs(tr.energy - tr.energy[0]) / tr.energy[0]
    n = len(dE)
    assert d["energy"] < 1e-3
    # bounded: the error of the last quarter is no larger than that of the first quarter (no drift)
    assert dE[3 * n // 4:].max() < 1.5 * dE[: n // 4].max()
    # an RK4 run at the same step, for contrast, drifts in energy and in the Casimirs
    rk = simulate(tumbling, OMEGA0, t_span=(0.0, 400.0), dt=0.02, save_every=10)
    assert rk.relative_drift()["p2"] > 1e3 * d["p2"]


def test_lie_poisson_is_second_order(tumbling):
    ref = simulate(tumbling, OMEGA0, t_span=(0.0, 5.0), dt=0.04, method="scipy")
    err = []
    for h in (0.02, 0.01):
        tr = simulate(tumbling, OMEGA0, t_span=(0.0, 5.0), dt=h, method="lie-poisson", save_every=round(0.04 / h))
        err.append(np.abs(tr.velocities - ref.velocities).max())
    assert 3.5 < err[0] / err[1] < 4.5


def test_lie_poisson_legendre_map_is_consistent(rng):
    """P_n = (dexp_X^-1)^T JJ xi and P_{n+1} = (dexp_{-X}^-1)^T JJ xi = Ad_f^T P_n.

    dexp_X^-1 is built here independently as the matrix function ad/(e^ad - 1)
    via the eigen-decomposition-free series of scipy's expm on a block matrix.
    """
    import scipy.linalg

    A = rng.normal(size=(6, 6))
    JJ = np.diag([2.0, 3.0, 4.0, 10.0, 11.0, 12.0]) + 0.2 * A @ A.T
    xi = rng.normal(size=6)
    h = 0.3
    X = h * xi
    adX = ad(X)
    # (e^ad - 1)/ad = int_0^1 e^(s ad) ds = top-right block of expm([[ad, 1], [0, 0]])
    big = np.zeros((12, 12))
    big[:6, :6] = adX
    big[:6, 6:] = np.eye(6)
    phi = scipy.linalg.expm(big)[:6, 6:]
    big[:6, :6] = -adX
    phi_neg = scipy.linalg.expm(big)[:6, 6:]
    Pn = np.linalg.solve(phi, np.eye(6)).T @ JJ @ xi
    Pn1 = np.linalg.solve(phi_neg, np.eye(6)).T @ JJ @ xi
    out = np.empty(6)
    K.dexpinv_T_apply(X, JJ @ xi, out, np.empty(12))
    np.testing.assert_allclose(out, Pn, rtol=1e-13)
    f = se3_exp(X)
    Pc = np.empty(6)
    K.coadjoint_apply(f, Pn, Pc)
    np.testing.assert_allclose(Pc, Pn1, rtol=1e-12)
    # the implicit solve recovers xi from P_n
    xi_s = np.empty(6)
    its = K.solve_legendre(h, Pn, JJ, np.linalg.inv(JJ), 1e-14, 100, xi_s, np.empty(K.LP_WORK))
    assert its > 0
    np.testing.assert_allclose(xi_s, xi, rtol=1e-12)


def test_python_path_matches_compiled_path(tumbling):
    W = np.array([0.1, -0.2, 0.05, 1.0, 0.0, -0.5])
    fast = tumbling.with_forces(BodyWrench(W))
    slow = tumbling.with_forces(TimeBodyWrench(lambda t: W))
    for method in ("rk4", "lie-poisson"):
        a = simulate(fast, OMEGA0, t_span=(0.0, 1.0), dt=0.01, method=method)
        b = simulate(slow, OMEGA0, t_span=(0.0, 1.0), dt=0.01, method=method)
        assert a.compiled and not b.compiled
        assert "Python loop" in b.message
        np.testing.assert_allclose(b.velocities, a.velocities, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(b.poses, a.poses, rtol=1e-11, atol=1e-12)


def test_rkmk4_step_with_zero_order_hold(tumbling):
    """rkmk4_step with an extra held wrench equals a BodyWrench force model."""
    W = np.array([0.0, 0.3, 0.0, 0.0, 0.0, 2.0])
    g1, O1 = rkmk4_step(tumbling, 0.0, np.eye(4), OMEGA0, 0.05, extra_wrench=W)
    tr = simulate(tumbling.with_forces(BodyWrench(W)), OMEGA0, t_span=(0.0, 0.05), dt=0.05)
    np.testing.assert_allclose(O1, tr.velocities[-1], rtol=1e-13)
    np.testing.assert_allclose(g1, tr.poses[-1], rtol=1e-13, atol=1e-15)


def test_damped_and_forced_runs_agree_with_scipy(tumbling):
    """Damping (velocity dependent, implicit in Lie-Poisson) and gravity: both methods vs DOP853."""
    forces = (
        LinearDamping(np.diag([0.5, 0.5, 0.5, 2.0, 2.0, 2.0])),
        QuadraticDamping(np.diag([0.1, 0.1, 0.1, 1.0, 1.0, 1.0])),
        GravityBuoyancy(10.0, 9.0 / 1025.0, (0.0, 0.0, -0.1), (0.0, 0.0, 0.05)),
    )
    body = tumbling.with_forces(*forces)
    ref = simulate(body, OMEGA0, t_span=(0.0, 4.0), dt=0.01, method="scipy")
    rk = simulate(body, OMEGA0, t_span=(0.0, 4.0), dt=0.01)
    lp = simulate(body, OMEGA0, t_span=(0.0, 4.0), dt=0.01, method="lie-poisson")
    assert rk.compiled and lp.compiled
    assert np.abs(rk.velocities - ref.velocities).max() < 1e-7
    assert np.abs(lp.velocities - ref.velocities).max() < 1e-3
    lp2 = simulate(body, OMEGA0, t_span=(0.0, 4.0), dt=0.005, method="lie-poisson", save_every=2)
    ratio = np.abs(lp.velocities - ref.velocities).max() / np.abs(lp2.velocities - ref.velocities).max()
    assert 3.5 < ratio < 4.5


def test_bottom_heavy_body_oscillates_with_the_linearised_period():
    """Neutral body, r_G = (0, 0, -h) below r_B = O, released with a roll of 0.05 rad.

    Linearised about rest: JJ dOmega/dt = (-m g h phi, 0, 0, 0, 0, 0) with
    dphi/dt = omega_x, so phi'' = -m g h [JJ^-1]_00 phi. Only D_xy = m h
    couples roll to sway, so [JJ^-1]_00 = 1 / (J_xx - D_xy^2 / M_yy) (Schur
    complement): omega_n^2 = m g h / (J_xx - (m h)^2 / M_yy), with
    J_xx = I_cx + m h^2 + J_fluid,x and M_yy = m + M_fluid,y: the body may
    sway, so it rocks about a point between O and G.
    """
    m, h, rho, gacc = 50.0, 0.04, 1025.0, 9.80665
    body_t = SpatialInertia.rigid_body(m, (0.0, 0.0, -h), [0.8, 2.5, 2.5])
    fluid = SpatialInertia.from_blocks(np.diag([0.1, 1.5, 1.5]), np.zeros((3, 3)), np.diag([5.0, 40.0, 40.0]), rho=rho)
    total = body_t + fluid
    Jxx = 0.8 + m * h**2 + 0.1
    Myy = m + 40.0
    assert total.D[0, 1] == pytest.approx(m * h)
    omega_n = np.sqrt(m * gacc * h / (Jxx - (m * h) ** 2 / Myy))
    gb = GravityBuoyancy(m, m / rho, (0.0, 0.0, -h), (0.0, 0.0, 0.0), rho=rho, gravity=gacc)
    body = KirchhoffBody(total, (gb,))
    period = 2 * np.pi / omega_n
    phi0 = 0.05
    tr = simulate(body, np.zeros(6), pose(so3_exp([phi0, 0.0, 0.0])), t_span=(0.0, 6 * period), dt=period / 400)
    phi = np.arctan2(tr.poses[:, 2, 1], tr.poses[:, 2, 2])
    s = np.sign(phi)
    idx = np.nonzero(s[:-1] != s[1:])[0]
    # linear interpolation of the zero crossings
    tz = tr.times[idx] - phi[idx] * (tr.times[idx + 1] - tr.times[idx]) / (phi[idx + 1] - phi[idx])
    measured = 2 * np.mean(np.diff(tz))
    # finite amplitude lengthens the period by ~ phi0^2 / 16 = 1.6e-4
    assert measured == pytest.approx(period, rel=5e-4)
    assert np.abs(phi).max() == pytest.approx(phi0, rel=1e-3)    # conservative: no decay


def test_errors(tumbling):
    with pytest.raises(IntegrationError, match="`dt` must be a positive number of s, got 0"):
        simulate(tumbling, OMEGA0, t_span=(0.0, 1.0), dt=0.0)
    with pytest.raises(IntegrationError, match="`dt` must be a positive"):
        simulate(tumbling, OMEGA0, t_span=(0.0, 1.0), dt=-0.1)
    with pytest.raises(ValueError, match="Unknown integration method 'euler'; expected one of rk4, lie-poisson, scipy"):
        simulate(tumbling, OMEGA0, t_span=(0.0, 1.0), dt=0.1, method="euler")
    with pytest.raises(ValueError, match=r"`Omega0` to have shape \(6,\) ordered \(omega, v\), got \(3,\)"):
        simulate(tumbling, np.zeros(3), t_span=(0.0, 1.0), dt=0.1)
    with pytest.raises(ValueError, match=r"initial pose `g0` to be a 4x4 matrix"):
        simulate(tumbling, OMEGA0, np.eye(3), t_span=(0.0, 1.0), dt=0.1)
    with pytest.raises(ValueError, match="not orthogonal"):
        simulate(tumbling, OMEGA0, np.diag([2.0, 1.0, 1.0, 1.0]), t_span=(0.0, 1.0), dt=0.1)
    with pytest.raises(ValueError, match="t1 > t0"):
        simulate(tumbling, OMEGA0, t_span=(1.0, 0.0), dt=0.1)
    with pytest.raises(ValueError, match="Expected a KirchhoffBody"):
        simulate(np.eye(6), OMEGA0, t_span=(0.0, 1.0), dt=0.1)
    with pytest.raises(ValueError, match="`save_every` must be a positive integer"):
        simulate(tumbling, OMEGA0, t_span=(0.0, 1.0), dt=0.1, save_every=0)
    with pytest.raises(IntegrationError, match="did not converge"):
        simulate(tumbling, 100 * OMEGA0, t_span=(0.0, 1.0), dt=0.5, method="lie-poisson")
    blowup = tumbling.with_forces(LinearDamping(-1e3 * np.eye(6)))
    with pytest.raises(IntegrationError, match="became NaN or inf"):
        simulate(blowup, OMEGA0, t_span=(0.0, 100.0), dt=0.1)


def test_step_is_adjusted_to_the_span(tumbling):
    tr = simulate(tumbling, OMEGA0, t_span=(0.0, 1.0), dt=0.3)
    assert tr.steps == 4 and tr.dt == pytest.approx(0.25)
    np.testing.assert_allclose(tr.times, [0.0, 0.25, 0.5, 0.75, 1.0])
    tr = simulate(tumbling, OMEGA0, t_span=(0.0, 1.0), dt=0.1, save_every=3)
    np.testing.assert_allclose(tr.times, [0.0, 0.3, 0.6, 0.9, 1.0])


def test_lie_poisson_bounds_the_total_energy_with_gravity(tumbling):
    """Conservative forcing (off-centre gravity and buoyancy): T + V stays bounded.

    Neutrally buoyant with r_G off r_B (a heavy top in a fluid); over 2e4 steps the
    Lie-Poisson (Lagrange-d'Alembert) error of T + V is the same in the first
    and the last quarter (measured 2.8e-5 and 3.3e-5 at h = 0.01 s), while
    RKMK4 drifts secularly (h = 0.05 s: 1.7e-5 and 9.8e-5); potential(g) is
    checked as the wrench's potential by a finite difference along the motion.
    """
    gb = GravityBuoyancy(10.0, 10.0 / 1025.0, (0.05, -0.02, -0.1), (0.0, 0.0, 0.05))
    body = tumbling.with_forces(gb)
    lp = simulate(body, OMEGA0, t_span=(0.0, 200.0), dt=0.01, method="lie-poisson", save_every=20)
    V = np.array([gb.potential(g) for g in lp.poses])
    E = lp.energy + V
    dE = np.abs(E - E[0]) / abs(E[0])
    n = len(dE)
    assert dE.max() < 1e-3
    assert dE[3 * n // 4:].max() < 1.5 * dE[: n // 4].max()
    rk = simulate(body, OMEGA0, t_span=(0.0, 200.0), dt=0.05, save_every=4)
    dE_rk = np.abs(rk.energy + np.array([gb.potential(g) for g in rk.poses]) - E[0]) / abs(E[0])
    m = len(dE_rk)
    assert dE_rk[3 * m // 4:].max() > 3 * dE_rk[: m // 4].max()
    # dV/dt = -Omega . W along the motion (W the gravity/buoyancy wrench)
    g, Om = lp.poses[5], lp.velocities[5]
    eps = 1e-6
    dV = (gb.potential(g @ se3_exp(eps * Om)) - gb.potential(g @ se3_exp(-eps * Om))) / (2 * eps)
    assert dV == pytest.approx(-Om @ gb.wrench(0.0, g, Om), rel=1e-7)
