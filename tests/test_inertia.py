"""SpatialInertia: change of point (eq. 2.17), rigid bodies, composition (4.4), views and checks."""

import numpy as np
import pytest

from kirchhoff.inertia import NotPositiveError, SpatialInertia
from kirchhoff.se3 import hat, so3_exp


def random_spd(rng, n=6):
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.1 * np.eye(n)


def random_rotation(rng):
    return so3_exp(rng.normal(size=3))


def test_about_matches_the_explicit_formulas_of_eq_2_17(rng):
    t = SpatialInertia(random_spd(rng), point=rng.normal(size=3))
    A = rng.normal(size=3)
    r = hat(A - t.point)
    J, D, M = t.J, t.D, t.M
    moved = t.about(A)
    np.testing.assert_allclose(moved.J, J + D @ r - r @ D.T - r @ M @ r, atol=1e-12)
    np.testing.assert_allclose(moved.D, D - r @ M, atol=1e-12)
    np.testing.assert_allclose(moved.M, M, atol=0)
    np.testing.assert_array_equal(moved.point, A)
    np.testing.assert_allclose(moved.matrix, moved.matrix.T, atol=1e-12)


def test_about_round_trip_and_composition(rng):
    t = SpatialInertia(random_spd(rng), point=(0.1, -0.2, 0.3), rho=1025.0, label="fluid")
    A, B = rng.normal(size=3), rng.normal(size=3)
    back = t.about(A).about(t.point)
    np.testing.assert_allclose(back.matrix, t.matrix, atol=1e-12)
    np.testing.assert_allclose(t.about(A).about(B).matrix, t.about(B).matrix, atol=1e-12)
    assert back.rho == 1025.0 and back.label == "fluid"


def test_energy_is_independent_of_the_reference_point(rng):
    """T with (omega, v_O) about O equals T with (omega, v_A) about A, v_A = v_O + omega x (A - O)."""
    t = SpatialInertia(random_spd(rng), point=rng.normal(size=3))
    A = rng.normal(size=3)
    for _ in range(5):
        omega, v_O = rng.normal(size=3), rng.normal(size=3)
        v_A = v_O + np.cross(omega, A - t.point)
        assert t.about(A).energy(np.r_[omega, v_A]) == pytest.approx(t.energy(np.r_[omega, v_O]), rel=1e-12)


def test_rigid_body_energy(rng):
    m = 37.0
    c = rng.normal(size=3)
    I = random_spd(rng, 3)
    P = rng.normal(size=3)
    body = SpatialInertia.rigid_body(m, center_of_mass=c, inertia_at_com=I, point=P)
    body.check_positive(definite=True)
    for _ in range(5):
        omega, v_P = rng.normal(size=3), rng.normal(size=3)
        v_c = v_P + np.cross(omega, c - P)
        expected = 0.5 * m * v_c @ v_c + 0.5 * omega @ I @ omega
        assert body.energy(np.r_[omega, v_P]) == pytest.approx(expected, rel=1e-12)
    # About the centre of mass the tensor is diag(I, m 1).
    at_c = SpatialInertia.rigid_body(m, center_of_mass=c, inertia_at_com=I, point=c)
    np.testing.assert_allclose(at_c.matrix, np.block([[I, np.zeros((3, 3))], [np.zeros((3, 3)), m * np.eye(3)]]),
                               atol=1e-13)
    # The parallel-axis theorem falls out of eq. 2.17: J_P = I + m (|d|^2 1 - d d^T), d = c - P.
    d = c - P
    np.testing.assert_allclose(body.J, I + m * (d @ d * np.eye(3) - np.outer(d, d)), atol=1e-12)


def test_body_plus_fluid_coupling_is_D_fluid_plus_m_rcm_cross(rng):
    """Section 4.4: about O, the total D = D_fluid + m (r_cm x), M_total = M_fluid + m 1."""
    fluid = SpatialInertia(random_spd(rng), rho=1025.0, label="fluid")
    m, c = 12.0, np.array([0.2, -0.05, 0.1])
    body = SpatialInertia.rigid_body(m, center_of_mass=c, inertia_at_com=(1.0, 2.0, 3.0))
    np.testing.assert_allclose(body.D, m * hat(c), atol=1e-15)
    total = fluid + body
    np.testing.assert_allclose(total.D, fluid.D + m * hat(c), atol=1e-13)
    np.testing.assert_allclose(total.M, fluid.M + m * np.eye(3), atol=1e-13)
    assert total.rho == 1025.0 and total.label == "fluid+rigid body"
    # Adding a tensor given about another point moves it first.
    moved = body.about((1.0, 2.0, 3.0))
    np.testing.assert_allclose((fluid + moved).matrix, total.matrix, atol=1e-11)


def test_marine_order_and_sname_names(rng):
    t = SpatialInertia(random_spd(rng), rho=1025.0)
    mar = t.marine()
    np.testing.assert_array_equal(mar[:3, :3], t.M)
    np.testing.assert_array_equal(mar[3:, 3:], t.J)
    np.testing.assert_array_equal(mar[:3, 3:], t.D.T)
    names = t.sname()
    assert len(names) == 36
    assert names["X_udot"] == -t.M[0, 0]
    assert names["Z_wdot"] == -t.M[2, 2]
    assert names["K_pdot"] == -t.J[0, 0]
    assert names["N_rdot"] == -t.J[2, 2]
    # Sway force from yaw acceleration and yaw moment from sway acceleration: both -D[r, v].
    assert names["Y_rdot"] == -t.D[2, 1] and names["N_vdot"] == -t.D[2, 1]
    assert names["M_wdot"] == -t.D[1, 2]


def test_rotated_is_consistent_with_energy_and_with_moving_the_body(rng):
    m, c, I = 5.0, rng.normal(size=3), random_spd(rng, 3)
    P = rng.normal(size=3)
    body = SpatialInertia.rigid_body(m, center_of_mass=c, inertia_at_com=I, point=P)
    for Q in (random_rotation(rng), np.eye(3) - 2 * np.outer(*(2 * [np.array([0.6, 0.0, 0.8])]))):
        turned = body.rotated(Q)
        np.testing.assert_allclose(turned.point, Q @ P, atol=1e-15)
        # The same body built from its moved centre of mass and turned inertia (a true tensor).
        expected = SpatialInertia.rigid_body(m, center_of_mass=Q @ c, inertia_at_com=Q @ I @ Q.T, point=Q @ P)
        np.testing.assert_allclose(turned.matrix, expected.matrix, atol=1e-12)
        # The mapped motion has the same energy (eq. 2.18: omega is a pseudo-vector).
        omega, v = rng.normal(size=3), rng.normal(size=3)
        mapped = np.r_[np.linalg.det(Q) * Q @ omega, Q @ v]
        assert turned.energy(mapped) == pytest.approx(body.energy(np.r_[omega, v]), rel=1e-12)


def test_scaled_density(rng):
    t = SpatialInertia(random_spd(rng), rho=1000.0)
    np.testing.assert_allclose(t.scaled_density(1025.0).matrix, 1.025 * t.matrix, rtol=1e-15)
    with pytest.raises(ValueError, match="carries no rho"):
        SpatialInertia(np.eye(6)).scaled_density(1025.0)


def test_check_positive_messages(rng):
    A = random_spd(rng)
    A[0, 3] += 1.0
    with pytest.raises(NotPositiveError, match=r"The tensor \(fluid\) is not symmetric: relative asymmetry"):
        SpatialInertia(A, label="fluid").check_positive()
    with pytest.raises(NotPositiveError, match=r"not positive semi-definite: smallest eigenvalue -1 .*"
                                               r"check the signs of D and the reference point"):
        SpatialInertia(np.diag([1.0, 2.0, 3.0, 4.0, 5.0, -1.0])).check_positive()
    with pytest.raises(NotPositiveError, match="not positive definite: smallest eigenvalue 0"):
        SpatialInertia(np.diag([0.0, 2.0, 3.0, 4.0, 5.0, 6.0])).check_positive(definite=True)
    # Semi-definite passes without `definite`, and the call chains.
    t = SpatialInertia(np.diag([0.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
    assert t.check_positive() is t


def test_construction_errors():
    with pytest.raises(ValueError, match=r"Expected a \(6, 6\) spatial inertia matrix, got shape \(3, 3\)"):
        SpatialInertia(np.eye(3))
    with pytest.raises(ValueError, match="holds NaN or inf"):
        SpatialInertia(np.full((6, 6), np.nan))
    with pytest.raises(ValueError, match=r"reference point of shape \(3,\)"):
        SpatialInertia(np.eye(6), point=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"Expected block D to have shape \(3, 3\), got \(2, 2\)"):
        SpatialInertia.from_blocks(np.eye(3), np.eye(2), np.eye(3))
    with pytest.raises(ValueError, match="mass must be a finite non-negative number of kg, got -1.0"):
        SpatialInertia.rigid_body(-1.0)
    with pytest.raises(ValueError, match=r"different rho \(1000.0 and 1025.0 kg/m\^3\)"):
        SpatialInertia(np.eye(6), rho=1000.0) + SpatialInertia(np.eye(6), rho=1025.0)
    t = SpatialInertia(np.eye(6))
    with pytest.raises(ValueError):
        t.matrix[0, 0] = 2.0  # read-only
