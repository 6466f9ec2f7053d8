"""Kirchhoff's equations with a position-dependent tensor (kirchhoff.varying) against exact laws.

The sphere near a plane uses the exact tensor of kirchhoff.references,
sampled into a table: the run is checked against the derivative of the
exact tensor (not of the table), and against energy and Noether's impulses.
Measured: the initial wall attraction of a sphere coasting at h = 2a matches
1/2 U^2 dM_par/dh / (m + M_perp) to 5e-5 (spline of 40 samples); energy drift
3e-13 over 5 s with rotation and a tilting normal.
"""

import numpy as np
import pytest

from kirchhoff.inertia import NotPositiveError, SpatialInertia
from kirchhoff.references import sphere_plane, sphere_plane_inertia
from kirchhoff.se3 import pose, se3_exp, so3_exp
from kirchhoff.varying import (
    PlaneDistanceTable,
    TableRangeError,
    VaryingBody,
    simulate_varying,
)

A, RHO = 1.0, 1000.0
MASS = RHO * 4.0 / 3.0 * np.pi * A**3   # neutrally buoyant
DISTANCES = np.linspace(1.2, 6.0, 40)


def sphere_table(kind, normal=(0.0, 0.0, 1.0), offset=0.0):
    mats = [sphere_plane_inertia(A, d, normal, kind, RHO).matrix for d in DISTANCES]
    return PlaneDistanceTable(DISTANCES, mats, normal=normal, offset=offset, rho=RHO, label=f"sphere, {kind} plane")


def sphere_body(kind, **kw):
    rigid = SpatialInertia.rigid_body(MASS, inertia_at_com=[0.4 * MASS * A**2] * 3)
    return VaryingBody(rigid, sphere_table(kind, **kw))


def exact_slope(h, kind, which, step=1e-4):
    lo, hi = sphere_plane(A, h - step, kind, RHO), sphere_plane(A, h + step, kind, RHO)
    return (getattr(hi, which) - getattr(lo, which)) / (2 * step)


@pytest.mark.parametrize("kind, sign", [("rigid", -1.0), ("zero", 1.0)])
def test_sphere_coasting_parallel_is_drawn_to_a_rigid_wall_and_pushed_from_a_free_surface(kind, sign):
    """Lagrange: (m + M_perp) d^2h/dt^2 = 1/2 U^2 dM_par/dh at the start (w = 0)."""
    h0, U = 2.0, 1.5
    run = simulate_varying(sphere_body(kind), [0, 0, 0, U, 0, 0], pose(b=[0.0, 0.0, h0]), t_span=(0.0, 0.05), dt=0.005)
    expected = 0.5 * U**2 * exact_slope(h0, kind, "parallel") / (MASS + sphere_plane(A, h0, kind, RHO).perpendicular)
    t, z = run.times[1:], run.poses[1:, 2, 3]
    measured = (z - h0) / (0.5 * t**2)   # constant acceleration to O(t) over 0.05 s
    assert np.sign(expected) == sign
    np.testing.assert_allclose(measured, expected, rtol=2e-4)
    np.testing.assert_allclose(run.distance[1:], z)


def test_sphere_approaching_a_wall_slows_as_its_added_mass_grows():
    """Pure normal motion: 1/2 (m + M_perp(h)) w^2 is constant, so w(h) = w0 sqrt((m + M(h0)) / (m + M(h)))."""
    h0, w0 = 5.0, -1.0
    run = simulate_varying(sphere_body("rigid"), [0, 0, 0, 0, 0, w0], pose(b=[0.0, 0.0, h0]), t_span=(0.0, 3.0),
                           dt=0.002, save_every=50)
    h = run.poses[:, 2, 3]
    assert h[-1] < 2.2  # got close to the wall
    M = np.array([sphere_plane(A, x, "rigid", RHO).perpendicular for x in h])
    w_expected = w0 * np.sqrt((MASS + M[0]) / (MASS + M))
    np.testing.assert_allclose(run.velocities[:, 5], w_expected, rtol=1e-5)  # the spline's error, not the integrator's
    np.testing.assert_allclose(run.velocities[:, :5], 0.0, atol=1e-12)


def tumbling_body():
    """A body with full coupling and a smooth, strongly varying table (not a sphere: every block varies)."""
    rng = np.random.default_rng(5)
    B0, B1 = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
    d = np.linspace(0.3, 8.0, 60)
    mats = [np.diag([3.0, 4.0, 5.0, 20.0, 25.0, 30.0]) + 0.5 * B0 @ B0.T + 4.0 / x**3 * (B1 @ B1.T) for x in d]
    normal = np.array([0.2, -0.3, 1.0])
    table = PlaneDistanceTable(d, mats, normal=normal, offset=-1.0, point=[0.1, 0.0, -0.05])
    rigid = SpatialInertia.rigid_body(10.0, [0.05, 0.02, 0.0], [1.0, 2.0, 2.5])
    return VaryingBody(rigid, table), table.normal


def test_energy_and_noether_impulses_are_conserved_while_the_normal_impulse_is_not():
    body, n = tumbling_body()
    g0 = pose(so3_exp([0.3, -0.2, 0.5]), [0.0, 0.0, 1.5])
    run = simulate_varying(body, [0.8, -0.5, 0.6, 0.7, -0.4, -0.6], g0, t_span=(0.0, 5.0), dt=0.002, save_every=25)
    assert run.distance.min() < 0.5 and run.tilt.max() > 1.0   # close to the plane (the 1/d^3 part dominates), tilted by > 57 degrees
    assert run.relative_drift()["energy"] < 1e-9   # RK4 truncation (2e-10 measured)
    I = run.inertial_impulse
    scale = np.abs(I).max()
    # linear impulse along two directions in the plane, angular impulse about the normal (about the origin)
    t1 = np.cross(n, [1.0, 0.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    for comp in (I[:, 3:] @ t1, I[:, 3:] @ t2, I[:, :3] @ n):
        assert np.abs(comp - comp[0]).max() < 1e-10 * scale
    normal_impulse = I[:, 3:] @ n
    assert np.abs(normal_impulse - normal_impulse[0]).max() > 1e-2 * scale


def test_rk4_order_four_with_a_varying_tensor():
    body, _ = tumbling_body()
    g0 = pose(so3_exp([0.3, -0.2, 0.5]), [0.0, 0.0, 1.5])
    Om0 = [0.8, -0.5, 0.6, 0.7, -0.4, -0.6]
    ref = simulate_varying(body, Om0, g0, t_span=(0.0, 1.0), dt=0.0025)
    errs = [np.abs(simulate_varying(body, Om0, g0, t_span=(0.0, 1.0), dt=h).velocities[-1] - ref.velocities[-1]).max()
            for h in (0.04, 0.02)]
    assert 11.0 < errs[0] / errs[1] < 22.0   # 16 for order 4


def test_the_gradient_is_the_derivative_along_each_body_generator():
    """d_k JJ of evaluate equals (JJ(g exp(e E_k)) - JJ(g exp(-e E_k))) / 2e, also for a tilted body."""
    body, _ = tumbling_body()
    g = pose(so3_exp([0.4, 0.9, -0.3]), [2.0, -1.0, 1.2])
    JJ, dJJ = body.fluid.evaluate(g)
    eps = 1e-5
    for k in range(6):
        E = np.zeros(6)
        E[k] = eps
        fd = (body.fluid.evaluate(g @ se3_exp(E))[0] - body.fluid.evaluate(g @ se3_exp(-E))[0]) / (2 * eps)
        np.testing.assert_allclose(dJJ[k], fd, atol=1e-7 * np.abs(JJ).max())


def test_leaving_the_table_is_an_error_that_says_so():
    with pytest.raises(TableRangeError, match=r"outside the tensor table \[1.2, 6\] m.*extend the sweep"):
        simulate_varying(sphere_body("rigid"), [0, 0, 0, 0, 0, -2.0], pose(b=[0.0, 0.0, 2.0]), t_span=(0.0, 2.0),
                         dt=0.01)
    with pytest.raises(TableRangeError, match="distance 0.5 m"):
        simulate_varying(sphere_body("rigid"), np.zeros(6), pose(b=[0.0, 0.0, 0.5]), t_span=(0.0, 1.0), dt=0.1)


def test_bad_tables_are_refused():
    m = np.tile(np.eye(6), (5, 1, 1))
    with pytest.raises(ValueError, match="strictly increasing"):
        PlaneDistanceTable([1.0, 2.0, 2.0, 3.0, 4.0], m)
    with pytest.raises(ValueError, match="at least 4 distances"):
        PlaneDistanceTable([1.0, 2.0, 3.0], m[:3])
    with pytest.raises(ValueError, match=r"shape \(5, 6, 6\)"):
        PlaneDistanceTable([1.0, 2.0, 3.0, 4.0, 5.0], m[:4])
    bad = m.copy()
    bad[2, 5, 5] = -1.0
    with pytest.raises(NotPositiveError, match="distance 3 m is not a kinetic energy"):
        PlaneDistanceTable([1.0, 2.0, 3.0, 4.0, 5.0], bad)
    with pytest.raises(ValueError, match="nonzero vector"):
        PlaneDistanceTable([1.0, 2.0, 3.0, 4.0, 5.0], m, normal=(0, 0, 0))
