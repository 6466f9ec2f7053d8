"""Kirchhoff's equations 2.23, the invariants and the force models."""

import numpy as np
import pytest

from kirchhoff.dynamics import KirchhoffBody, casimirs, inertial_impulse
from kirchhoff.forces import (
    BodyWrench,
    ForceSum,
    GravityBuoyancy,
    InertialWrench,
    LinearDamping,
    QuadraticDamping,
    TimeBodyWrench,
    TimeInertialWrench,
)
from kirchhoff.inertia import NotPositiveError, SpatialInertia
from kirchhoff.se3 import pose, se3_exp, so3_exp


def tumbling_tensor(rng, coupling=0.3):
    """Distinct diagonal plus a random SPD coupling (kg m^2, kg m, kg)."""
    A = coupling * rng.normal(size=(6, 6))
    return SpatialInertia(np.diag([2.0, 3.0, 5.0, 11.0, 13.0, 17.0]) + A @ A.T, label="body+fluid")


def random_pose(rng):
    return pose(so3_exp(rng.normal(size=3)), rng.normal(size=3))


def test_acceleration_is_the_component_form_of_2_23(rng):
    """dpi/dt = pi x w + p x v + M_O and dp/dt = p x w + F (2.23 written out)."""
    JJ = tumbling_tensor(rng)
    W = rng.normal(size=6)
    body = KirchhoffBody(JJ, (BodyWrench(W),))
    for _ in range(5):
        Om = rng.normal(size=6)
        P = JJ.matrix @ Om
        pi, p, w, v = P[:3], P[3:], Om[:3], Om[3:]
        Pdot = np.concatenate([np.cross(pi, w) + np.cross(p, v) + W[:3], np.cross(p, w) + W[3:]])
        g = random_pose(rng)
        np.testing.assert_allclose(JJ.matrix @ body.acceleration(0.0, g, Om), Pdot, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(body.momentum_rate(0.0, g, P), Pdot, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(body.velocity(body.momentum(Om)), Om, rtol=1e-13)


def test_invariant_rates_free_and_forced(rng):
    """Along 2.23: dT/dt = Omega.W, d|p|^2/dt = 2 p.F, d(p.pi)/dt = p.M + F.pi (zero when free)."""
    JJ = tumbling_tensor(rng)
    W = rng.normal(size=6)
    for wrench in (np.zeros(6), W):
        body = KirchhoffBody(JJ, (BodyWrench(wrench),))
        Om = rng.normal(size=6)
        P = JJ.matrix @ Om
        Pdot = body.momentum_rate(0.0, np.eye(4), P)
        Odot = body.acceleration(0.0, np.eye(4), Om)
        pi, p, M, F = P[:3], P[3:], wrench[:3], wrench[3:]
        assert Om @ JJ.matrix @ Odot == pytest.approx(Om @ wrench, abs=1e-12)
        assert 2 * p @ Pdot[3:] == pytest.approx(2 * p @ F, abs=1e-12)
        assert Pdot[3:] @ pi + p @ Pdot[:3] == pytest.approx(p @ M + F @ pi, abs=1e-12)


def test_inertial_impulse_is_constant_for_free_motion(rng):
    """d/dt (R pi + b x R p, R p) = 0 by a central difference along the exact kinematics 2.4."""
    body = KirchhoffBody(tumbling_tensor(rng))
    g = random_pose(rng)
    Om = rng.normal(size=6)
    P = body.momentum(Om)
    Pdot = body.momentum_rate(0.0, g, P)
    eps = 1e-5

    def at(s):
        # second order in s: g exp(s Omega + s^2/2 dOmega/dt), P + s dP/dt + s^2/2 d2P/dt2 not needed
        # for the first derivative, whose central difference has an O(eps^2) error.
        return inertial_impulse(g @ se3_exp(s * Om), P + s * Pdot)

    rate = (at(eps) - at(-eps)) / (2 * eps)
    scale = np.abs(at(0.0)).max() * np.abs(Om).max()
    assert np.abs(rate).max() < 1e-8 * scale
    # and it is the transport Ad_{g^-1}^T P
    R, b = g[:3, :3], g[:3, 3]
    expected = np.concatenate([R @ P[:3] + np.cross(b, R @ P[3:]), R @ P[3:]])
    np.testing.assert_allclose(body.inertial_impulse(g, Om), expected, rtol=1e-13)


def test_casimirs_vectorised():
    P = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [0.0, 0.0, 1.0, 0.0, 2.0, 0.0]])
    np.testing.assert_allclose(casimirs(P), [[77.0, 32.0], [4.0, 0.0]])
    with pytest.raises(ValueError, match=r"shape \(6,\) or \(n, 6\)"):
        casimirs(np.zeros(5))


def test_energy():
    body = KirchhoffBody(SpatialInertia(np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])))
    assert body.energy([1, 1, 1, 1, 1, 1]) == pytest.approx(10.5)


def test_non_spd_tensor_is_rejected():
    m = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, -6.0])
    with pytest.raises(NotPositiveError, match="KirchhoffBody needs a symmetric positive definite total tensor"):
        KirchhoffBody(SpatialInertia(m))
    semi = np.diag([0.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    with pytest.raises(NotPositiveError, match="not positive definite"):
        KirchhoffBody(SpatialInertia(semi))
    asym = np.eye(6)
    asym[0, 1] = 0.5
    with pytest.raises(NotPositiveError, match="not symmetric"):
        KirchhoffBody(SpatialInertia(asym))
    with pytest.raises(ValueError, match="must be a SpatialInertia"):
        KirchhoffBody(np.eye(6))


def test_bad_shapes(rng):
    body = KirchhoffBody(tumbling_tensor(rng))
    with pytest.raises(ValueError, match=r"`Omega` to have shape \(6,\) ordered \(omega, v\), got \(3,\)"):
        body.acceleration(0.0, np.eye(4), np.zeros(3))
    with pytest.raises(ValueError, match=r"pose `g` to be a 4x4 matrix"):
        body.acceleration(0.0, np.eye(3), np.zeros(6))
    with pytest.raises(ValueError, match="needs a method wrench"):
        KirchhoffBody(tumbling_tensor(rng), (object(),))


# -- force models --------------------------------------------------------------------

def test_inertial_wrench_moment_accounts_for_the_application_point(rng):
    """Moment about O of F at body point r: in inertial axes (R r) x F + C, rotated into body axes."""
    g = random_pose(rng)
    R = g[:3, :3]
    F, C, r = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    w = InertialWrench(F, C, r).wrench(0.0, g, np.zeros(6))
    moment_inertial = np.cross(R @ r, F) + C
    np.testing.assert_allclose(w[:3], R.T @ moment_inertial, rtol=1e-12)
    np.testing.assert_allclose(w[3:], R.T @ F, rtol=1e-12)
    timed = TimeInertialWrench(lambda t: (t * F, t * C), r).wrench(2.0, g, np.zeros(6))
    np.testing.assert_allclose(timed, 2.0 * w, rtol=1e-12)
    assert TimeInertialWrench(lambda t: (F, C), r).numba_terms() is None


def test_gravity_buoyancy_restoring_moment():
    """Neutral body, r_G a distance h below r_B = O, rolled by phi: moment -m g h sin(phi) about x."""
    m, h, rho = 100.0, 0.05, 1025.0
    gb = GravityBuoyancy(m, m / rho, center_of_gravity=(0, 0, -h), center_of_buoyancy=(0, 0, 0), rho=rho)
    assert gb.weight == pytest.approx(gb.buoyancy)
    for phi in (0.0, 0.3, -1.0):
        g = pose(so3_exp([phi, 0, 0]))
        w = gb.wrench(0.0, g, np.zeros(6))
        np.testing.assert_allclose(w, [-m * 9.80665 * h * np.sin(phi), 0, 0, 0, 0, 0], atol=1e-10)
    # z up: a heavy body (no buoyancy) is pulled along -z inertial.
    heavy = GravityBuoyancy(2.0, 0.0)
    np.testing.assert_allclose(heavy.wrench(0.0, np.eye(4), np.zeros(6)), [0, 0, 0, 0, 0, -2 * 9.80665])
    ned = GravityBuoyancy(2.0, 0.0, up=(0, 0, -1))
    np.testing.assert_allclose(ned.wrench(0.0, np.eye(4), np.zeros(6)), [0, 0, 0, 0, 0, 2 * 9.80665])
    with pytest.raises(ValueError, match="`up` must be a unit vector"):
        GravityBuoyancy(1.0, 1.0, up=(0, 0, 2))
    with pytest.raises(ValueError, match="mass must be a finite non-negative number of kg"):
        GravityBuoyancy(-1.0, 1.0)


def test_damping_signs_and_sum(rng):
    Om = rng.normal(size=6)
    D = np.diag(rng.uniform(1, 2, 6))
    Q = np.diag(rng.uniform(1, 2, 6))
    lin = LinearDamping(D).wrench(0.0, np.eye(4), Om)
    quad = QuadraticDamping(Q).wrench(0.0, np.eye(4), Om)
    np.testing.assert_allclose(lin, -np.diag(D) * Om)
    np.testing.assert_allclose(quad, -np.diag(Q) * np.abs(Om) * Om)
    assert Om @ lin < 0 and Om @ quad < 0        # damping dissipates
    W = rng.normal(size=6)
    gb = GravityBuoyancy(3.0, 0.002, (0.1, 0, -0.2), (0, 0.05, 0.1))
    total = BodyWrench(W) + LinearDamping(D) + QuadraticDamping(Q) + gb + InertialWrench([1, 2, 3], [0, 1, 0], [1, 0, 0])
    g = random_pose(rng)
    parts = sum(m.wrench(0.0, g, Om) for m in (BodyWrench(W), LinearDamping(D), QuadraticDamping(Q), gb,
                                                InertialWrench([1, 2, 3], [0, 1, 0], [1, 0, 0])))
    np.testing.assert_allclose(total.wrench(0.0, g, Om), parts, rtol=1e-12)
    np.testing.assert_allclose(total.numba_terms().wrench(g, Om), parts, rtol=1e-12)
    assert (total + TimeBodyWrench(lambda t: np.zeros(6))).numba_terms() is None


def test_kernel_wrench_matches_numpy(rng):
    from kirchhoff import _kernels as K

    gb = GravityBuoyancy(3.0, 0.002, (0.1, 0, -0.2), (0, 0.05, 0.1))
    total = ForceSum((gb, LinearDamping(rng.normal(size=(6, 6))), QuadraticDamping(rng.normal(size=(6, 6))),
                      BodyWrench(rng.normal(size=6))))
    terms = total.numba_terms()
    g, Om = random_pose(rng), rng.normal(size=6)
    out = np.empty(6)
    K.wrench(np.ascontiguousarray(g[:3, :3]), Om, *terms.kernel_arrays(), out)
    np.testing.assert_allclose(out, total.wrench(0.0, g, Om), rtol=1e-12, atol=1e-12)


def test_force_shape_errors():
    with pytest.raises(ValueError, match=r"`value` \(\(N m, N\), body axes\) to have shape \(6,\), got \(3,\)"):
        BodyWrench(np.zeros(3))
    with pytest.raises(ValueError, match=r"`matrix` .* to have shape \(6, 6\), got \(3, 3\)"):
        LinearDamping(np.eye(3))
    with pytest.raises(ValueError, match="callable"):
        TimeBodyWrench(3.0)
    with pytest.raises(ValueError, match=r"function\(t\)"):
        TimeBodyWrench(lambda t: np.zeros(2)).wrench(0.0, np.eye(4), np.zeros(6))


# -- the Kirchhoff regulator (section 4.6) ---------------------------------------------

def regulator_setup(rng):
    from kirchhoff.lamb import lamb_ellipsoid

    rho = 1025.0
    axes = (0.9, 0.3, 0.2)
    m = rho * 4.0 / 3.0 * np.pi * np.prod(axes) * 0.98
    rigid = SpatialInertia.rigid_body(m, (0.05, 0.0, -0.03), [3.0, 9.0, 10.0])
    fluid = lamb_ellipsoid(axes, rho)
    applied = (BodyWrench([0.5, -1.0, 0.2, 10.0, 0.0, -5.0]),
               GravityBuoyancy(m, m / (0.98 * rho), (0.05, 0.0, -0.03), (0.0, 0.0, 0.0), rho=rho))
    return rigid, fluid, applied


def test_regulator_wrench_is_the_fluid_wrench_of_the_rigid_body_acceleration(rng):
    """M_f of 4.10 solves the implicit relation M_f = -(JJ_f a + ad* JJ_f Omega), a from 4.7."""
    from kirchhoff.regulator import KirchhoffRegulator, fluid_wrench

    rigid, fluid, applied = regulator_setup(rng)
    reg = KirchhoffRegulator(rigid, fluid, applied)
    rigid_body = KirchhoffBody(rigid, (reg,))
    total_body = KirchhoffBody(rigid + fluid, applied)
    for _ in range(3):
        g, Om = random_pose(rng), rng.normal(size=6)
        Ma = ForceSum(applied).wrench(0.0, g, Om)
        Mf = reg.fluid_part(Om, Ma)
        a_rigid = rigid_body.acceleration(0.0, g, Om)
        np.testing.assert_allclose(fluid_wrench(fluid, Om, a_rigid), Mf, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(a_rigid, total_body.acceleration(0.0, g, Om), rtol=1e-10, atol=1e-12)
        # 4.18: the same M_f from the sensed total M_a + M_f
        np.testing.assert_allclose(reg.fluid_part_from_sensed(Om, Ma + Mf), Mf, rtol=1e-10, atol=1e-10)
        # and the implicit relation solved directly as a linear system in M_f:
        # M_f = -JJ_f JJ_b^-1 (M_a + M_f - ad* JJ_b Om) - ad* JJ_f Om
        from kirchhoff.se3 import ad_star

        B = fluid.matrix @ np.linalg.inv(rigid.matrix)
        rhs = -B @ (Ma - ad_star(Om) @ rigid.matrix @ Om) - ad_star(Om) @ fluid.matrix @ Om
        np.testing.assert_allclose(np.linalg.solve(np.eye(6) + B, rhs), Mf, rtol=1e-10, atol=1e-10)


def test_regulated_rigid_body_reproduces_the_kirchhoff_trajectory(rng):
    from kirchhoff.integrators import simulate
    from kirchhoff.regulator import KirchhoffRegulator

    rigid, fluid, applied = regulator_setup(rng)
    lowered = KirchhoffBody(rigid, (KirchhoffRegulator(rigid, fluid, applied),))
    total = KirchhoffBody(rigid + fluid, applied)
    Om0 = np.array([0.3, -0.2, 0.5, 1.0, 0.1, -0.2])
    g0 = pose(so3_exp([0.2, -0.1, 0.4]))
    a = simulate(lowered, Om0, g0, t_span=(0.0, 3.0), dt=0.01)
    b = simulate(total, Om0, g0, t_span=(0.0, 3.0), dt=0.01)
    assert not a.compiled and b.compiled
    np.testing.assert_allclose(a.velocities, b.velocities, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(a.poses, b.poses, rtol=1e-9, atol=1e-10)
    # the rigid body alone (no regulator) moves differently
    alone = simulate(KirchhoffBody(rigid, applied), Om0, g0, t_span=(0.0, 3.0), dt=0.01)
    assert np.abs(alone.velocities[-1] - b.velocities[-1]).max() > 0.1


def test_regulator_errors(rng):
    from kirchhoff.regulator import KirchhoffRegulator, fluid_wrench

    rigid, fluid, _ = regulator_setup(rng)
    with pytest.raises(NotPositiveError, match="KirchhoffRegulator: .*not positive semi-definite"):
        KirchhoffRegulator(rigid, SpatialInertia(-np.eye(6)))
    with pytest.raises(ValueError, match="must be a SpatialInertia"):
        KirchhoffRegulator(np.eye(6), fluid)
    with pytest.raises(ValueError, match=r"`Omega_dot` to have shape \(6,\)"):
        fluid_wrench(fluid, np.zeros(6), np.zeros(3))
