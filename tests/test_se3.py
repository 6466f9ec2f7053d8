"""se(3) algebra of kirchhoff.se3 against matrix exponentials and the group laws (thesis 2.1)."""

import numpy as np
import pytest
from scipy.linalg import expm

from kirchhoff.se3 import (Ad, Ad_orthogonal, ad, ad_star, hat, pose, pose_inverse, se3_exp, se3_log, so3_exp,
                           so3_log, twist_matrix, vee)


def random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def random_pose(rng):
    return pose(random_rotation(rng), rng.normal(size=3))


def bracket(X, Y):
    """The Lie bracket of two twists through their 4x4 matrices: [X, Y] = XY - YX."""
    C = twist_matrix(X) @ twist_matrix(Y) - twist_matrix(Y) @ twist_matrix(X)
    return np.concatenate([vee(C[:3, :3]), C[:3, 3]])


def test_hat_and_vee(rng):
    for _ in range(10):
        w, a = rng.normal(size=3), rng.normal(size=3)
        W = hat(w)
        np.testing.assert_allclose(W @ a, np.cross(w, a), atol=1e-15)
        np.testing.assert_array_equal(W, -W.T)
        np.testing.assert_allclose(vee(W), w, atol=0)
    # vee takes the skew part of any matrix.
    A = rng.normal(size=(3, 3))
    np.testing.assert_allclose(hat(vee(A)), 0.5 * (A - A.T), atol=1e-15)


def test_so3_exp_matches_expm_and_log_inverts_it(rng):
    for scale in (1e-10, 1e-3, 1.0, 3.0):
        w = rng.normal(size=3)
        w *= scale / np.linalg.norm(w)
        R = so3_exp(w)
        np.testing.assert_allclose(R, expm(hat(w)), atol=1e-14)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(so3_log(R), w, atol=1e-12 * max(1.0, scale))
    for _ in range(20):
        R = random_rotation(rng)
        np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-12)


def test_so3_log_near_pi(rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    for angle in (np.pi, np.pi - 1e-7, np.pi - 1e-4):
        w = so3_log(so3_exp(angle * axis))
        np.testing.assert_allclose(so3_exp(w), so3_exp(angle * axis), atol=1e-9)
        assert np.linalg.norm(w) == pytest.approx(angle, abs=1e-9)


def test_se3_exp_matches_expm_of_the_twist_matrix_and_log_inverts_it(rng):
    for scale in (1e-9, 0.1, 1.0, 2.5):
        Omega = rng.normal(size=6)
        Omega[:3] *= scale / np.linalg.norm(Omega[:3])
        g = se3_exp(Omega)
        np.testing.assert_allclose(g, expm(twist_matrix(Omega)), atol=1e-13)
        np.testing.assert_allclose(se3_log(g), Omega, atol=1e-11)
    # A pure translation.
    np.testing.assert_allclose(se3_exp([0, 0, 0, 1.0, -2.0, 0.5])[:3, 3], [1.0, -2.0, 0.5], atol=0)


def test_pose_and_inverse(rng):
    g = random_pose(rng)
    np.testing.assert_allclose(g @ pose_inverse(g), np.eye(4), atol=1e-14)
    x = rng.normal(size=3)
    np.testing.assert_allclose((g @ np.r_[x, 1.0])[:3], g[:3, :3] @ x + g[:3, 3], atol=1e-15)  # eq. 2.1


def test_Ad_of_a_composition_is_the_product_of_the_Ads(rng):
    for _ in range(5):
        g1, g2 = random_pose(rng), random_pose(rng)
        g = g1 @ g2
        np.testing.assert_allclose(Ad(g[:3, :3], g[:3, 3]),
                                   Ad(g1[:3, :3], g1[:3, 3]) @ Ad(g2[:3, :3], g2[:3, 3]), atol=1e-13)
        gi = pose_inverse(g1)
        np.testing.assert_allclose(Ad(gi[:3, :3], gi[:3, 3]), np.linalg.inv(Ad(g1[:3, :3], g1[:3, 3])), atol=1e-13)


def test_Ad_conjugates_twist_matrices(rng):
    """Eq. 2.6: the spatial twist is g (body twist) g^-1."""
    g = random_pose(rng)
    Omega = rng.normal(size=6)
    lhs = twist_matrix(Ad(g[:3, :3], g[:3, 3]) @ Omega)
    np.testing.assert_allclose(lhs, g @ twist_matrix(Omega) @ pose_inverse(g), atol=1e-13)


def test_Ad_of_a_pure_translation_changes_the_reference_point(rng):
    """Ad(1, r) with r = A - O maps (omega, v_A) to (omega, v_O), since v_O = v_A + omega x (O - A).

    (Eq. 2.7 of the thesis writes the map the other way round; this is the direction that eq. 2.17 and
    kirchhoff.inertia.SpatialInertia.about use.)
    """
    omega, v_A, r = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    out = Ad(np.eye(3), r) @ np.r_[omega, v_A]
    np.testing.assert_allclose(out, np.r_[omega, v_A + np.cross(omega, -r)], atol=1e-15)


def test_ad_is_the_bracket_and_antisymmetric(rng):
    for _ in range(5):
        X, Y, Z = rng.normal(size=(3, 6))
        np.testing.assert_allclose(ad(X) @ Y, bracket(X, Y), atol=1e-13)  # eq. 2.2
        np.testing.assert_allclose(ad(X) @ Y, -ad(Y) @ X, atol=1e-14)
        # ad is a representation: ad([X, Y]) = [ad X, ad Y].
        np.testing.assert_allclose(ad(bracket(X, Y)), ad(X) @ ad(Y) - ad(Y) @ ad(X), atol=1e-12)
        # Jacobi identity.
        jac = bracket(X, bracket(Y, Z)) + bracket(Y, bracket(Z, X)) + bracket(Z, bracket(X, Y))
        np.testing.assert_allclose(jac, 0.0, atol=1e-12)


def test_ad_star_is_minus_ad_transpose(rng):
    X = rng.normal(size=6)
    np.testing.assert_array_equal(ad_star(X), -ad(X).T)
    w, u = X[:3], X[3:]
    np.testing.assert_array_equal(ad_star(X)[:3, 3:], hat(u))
    np.testing.assert_array_equal(ad_star(X)[3:, :3], np.zeros((3, 3)))
    # The pairing: <ad*_X mu, Y> = -<mu, ad_X Y>.
    mu, Y = rng.normal(size=6), rng.normal(size=6)
    assert (ad_star(X) @ mu) @ Y == pytest.approx(-(mu @ (ad(X) @ Y)), rel=1e-12)
    assert np.allclose(ad_star(X)[:3, :3], hat(w))


def test_ad_is_the_derivative_of_Ad(rng):
    X, Y = rng.normal(size=6), rng.normal(size=6)
    h = 1e-6
    gp, gm = se3_exp(h * X), se3_exp(-h * X)
    dAd = (Ad(gp[:3, :3], gp[:3, 3]) - Ad(gm[:3, :3], gm[:3, 3])) / (2 * h)
    np.testing.assert_allclose(dAd @ Y, ad(X) @ Y, atol=1e-8)


def test_Ad_orthogonal_treats_omega_as_a_pseudo_vector(rng):
    R = random_rotation(rng)
    np.testing.assert_array_equal(Ad_orthogonal(R), Ad(R, np.zeros(3)))
    S = np.diag([1.0, 1.0, -1.0])
    np.testing.assert_array_equal(Ad_orthogonal(S), np.diag([-1.0, -1.0, 1.0, 1.0, 1.0, -1.0]))
    # Reflecting a spinning body: omega = (0, 0, 1) about z is unchanged by the xy mirror.
    np.testing.assert_array_equal(Ad_orthogonal(S) @ [0, 0, 1.0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0])


def test_shape_errors():
    with pytest.raises(ValueError, match=r"Expected `w` to have shape \(3,\), got \(2,\)"):
        hat([1.0, 2.0])
    with pytest.raises(ValueError, match=r"Expected a \(3, 3\) matrix, got \(2, 2\)"):
        vee(np.eye(2))
    with pytest.raises(ValueError, match=r"Expected `Omega` to have shape \(6,\) ordered \(omega, v\), got \(3,\)"):
        ad([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"`Omega` to have shape \(6,\)"):
        se3_exp(np.zeros(5))
    with pytest.raises(ValueError, match=r"Expected a 4x4 pose, got \(3, 3\)"):
        se3_log(np.eye(3))
    with pytest.raises(ValueError, match="is a reflection"):
        Ad(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(ValueError, match="`Q` is not orthogonal"):
        Ad_orthogonal(2 * np.eye(3))
    with pytest.raises(ValueError, match=r"`b` to have shape \(3,\)"):
        pose(np.eye(3), [1.0, 2.0])
