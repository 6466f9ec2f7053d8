"""Lamb's ellipsoid (thesis 2.4.1) against closed forms and published values."""

import numpy as np
import pytest

from kirchhoff.lamb import EllipsoidAxesError, ellipsoid_integrals, lamb_ellipsoid, spheroid_k_factors

RHO = 1025.0


def prolate_integrals(a, b):
    """alpha0 (axial) and beta0 (transverse) of a prolate spheroid in elementary functions (Lamb art. 114)."""
    e = np.sqrt(1.0 - (b / a) ** 2)
    alpha0 = 2.0 * (1.0 - e**2) / e**3 * (np.arctanh(e) - e)
    beta0 = 1.0 / e**2 - (1.0 - e**2) / (2.0 * e**3) * np.log((1.0 + e) / (1.0 - e))
    return alpha0, beta0, e


def test_sphere():
    a = 0.4
    t = lamb_ellipsoid([a, a, a])
    V = 4.0 / 3.0 * np.pi * a**3
    np.testing.assert_allclose(t.M, 0.5 * RHO * V * np.eye(3), rtol=1e-13)
    np.testing.assert_allclose(t.J, 0.0, atol=1e-12 * RHO * V * a**2)
    np.testing.assert_array_equal(t.D, 0.0)
    np.testing.assert_array_equal(t.point, 0.0)
    assert t.rho == RHO and t.label == "Lamb ellipsoid"


def test_integrals_match_the_prolate_closed_form_and_sum_to_two(rng):
    for a_over_b in (1.5, 2.0, 7.0, 40.0):
        alpha0, beta0, _ = prolate_integrals(a_over_b, 1.0)
        got = ellipsoid_integrals([a_over_b, 1.0, 1.0])
        np.testing.assert_allclose(got, [alpha0, beta0, beta0], rtol=1e-12)
    for _ in range(5):
        got = ellipsoid_integrals(rng.uniform(0.1, 3.0, size=3))
        assert sum(got) == pytest.approx(2.0, rel=1e-13)
        assert all(0 < g < 2 for g in got)


def test_k_factors_match_lambs_closed_form():
    """k1 = alpha0/(2-alpha0), k2 = beta0/(2-beta0), k' = e^4 (beta0-alpha0) / ((2-e^2)(2e^2 - (2-e^2)(beta0-alpha0)))."""
    for r in (1.2, 2.0, 5.0, 10.0):
        alpha0, beta0, e = prolate_integrals(r, 1.0)
        kp = e**4 * (beta0 - alpha0) / ((2 - e**2) * (2 * e**2 - (2 - e**2) * (beta0 - alpha0)))
        np.testing.assert_allclose(spheroid_k_factors(r), [alpha0 / (2 - alpha0), beta0 / (2 - beta0), kp],
                                   rtol=1e-10)


# Lamb's table (Hydrodynamics, art. 115), as quoted: a/b -> (k1, k2, k').
LAMB_TABLE = {2.0: (0.210, 0.704, 0.240), 10.0: (0.021, 0.960, 0.883)}


@pytest.mark.parametrize("a_over_b", sorted(LAMB_TABLE))
def test_published_k_factors(a_over_b):
    k1, k2, kp = spheroid_k_factors(a_over_b)
    t1, t2, tp = LAMB_TABLE[a_over_b]
    # k1 and k2 round to the printed digits.
    assert abs(k1 - t1) <= 5e-4 and abs(k2 - t2) <= 5e-4
    # The table's k' is hand-computed: the formula (checked against Lamb's own closed form above) gives
    # 0.23942 and 0.88354, printed as 0.240 and 0.883, so k' agrees to one unit of the last digit.
    assert abs(kp - tp) <= 1e-3


def test_k_factor_limits():
    assert spheroid_k_factors(1.0) == pytest.approx((0.5, 0.5, 0.0), abs=1e-14)
    # The long-body limits: k1 -> 0, k2 -> 1 (2-D cylinder), k' -> 1.
    k1, k2, kp = spheroid_k_factors(1000.0)
    assert k1 < 1e-4 and k2 > 0.9999 and kp > 0.999


def test_thesis_formula_for_J_on_well_separated_axes():
    """The form of section 2.4.1 (with the numerator (l2^2-l3^2)^2 (gamma0-beta0)), evaluated directly."""
    l = np.array([3.0, 1.7, 0.6])
    a0, b0, g0 = ellipsoid_integrals(l)
    V = 4 / 3 * np.pi * np.prod(l)

    def J(li, lj, x, y):  # 1/5 (li^2-lj^2)^2 (y-x) / (2(li^2-lj^2) + (li^2+lj^2)(x-y)) rho V
        d, s = li**2 - lj**2, li**2 + lj**2
        return 0.2 * d**2 * (y - x) / (2 * d + s * (x - y)) * RHO * V

    expected_J = [J(l[1], l[2], b0, g0), J(l[2], l[0], g0, a0), J(l[0], l[1], a0, b0)]
    expected_M = [x / (2 - x) * RHO * V for x in (a0, b0, g0)]
    t = lamb_ellipsoid(l)
    np.testing.assert_allclose(np.diag(t.matrix), expected_J + expected_M, rtol=1e-10)
    assert np.count_nonzero(t.matrix - np.diag(np.diag(t.matrix))) == 0


def test_permuting_the_axes_permutes_the_diagonal():
    l = np.array([2.0, 0.9, 0.5])
    base = np.diag(lamb_ellipsoid(l).matrix)
    for perm in ([1, 2, 0], [2, 0, 1], [0, 2, 1], [1, 0, 2]):
        got = np.diag(lamb_ellipsoid(l[perm]).matrix)
        np.testing.assert_allclose(got[:3], base[:3][perm], rtol=1e-12)
        np.testing.assert_allclose(got[3:], base[3:][perm], rtol=1e-12)


def test_translation_added_mass_is_largest_across_the_smallest_section():
    t = lamb_ellipsoid([3.0, 2.0, 1.0])
    m = np.diag(t.M)
    assert m[0] < m[1] < m[2]  # pushing broadside along the short axis moves the most water
    # Rotation about the axis of a nearly round section moves little fluid; about x (sections 2 x 1) more than
    # nothing, and all are positive.
    assert np.all(np.diag(t.J) > 0)


def test_oblate_and_the_thin_disk_limit():
    a = 0.8
    t = lamb_ellipsoid([a, a, 0.3 * a])
    t.check_positive()  # semi-definite: spinning about the axis of revolution moves no fluid
    assert np.all(np.diag(t.M) > 0) and t.J[0, 0] > 0
    assert t.M[2, 2] > t.M[0, 0] and t.J[0, 0] == pytest.approx(t.J[1, 1], rel=1e-12) and t.J[2, 2] == 0.0
    # Disk of radius a (Lamb art. 108): broadside added mass 8/3 rho a^3, rotation about a diameter 16/45 rho a^5.
    disk = lamb_ellipsoid([a, a, 1e-7 * a])
    assert disk.M[2, 2] == pytest.approx(8.0 / 3.0 * RHO * a**3, rel=1e-6)
    assert disk.J[0, 0] == pytest.approx(16.0 / 45.0 * RHO * a**5, rel=1e-6)
    assert disk.M[0, 0] == pytest.approx(0.0, abs=1e-6 * RHO * a**3)


def test_continuous_through_equal_axes():
    """J1 ~ (l2^2 - l3^2)^2 near l2 = l3: no 0/0, and the other entries move smoothly."""
    ref = lamb_ellipsoid([2.0, 1.0, 1.0])
    assert ref.J[0, 0] == 0.0
    eps = np.array([1e-8, 1e-6, 1e-4])
    J1 = np.array([lamb_ellipsoid([2.0, 1.0 + e, 1.0]).J[0, 0] for e in eps])
    np.testing.assert_allclose(J1[1:] / J1[:-1], (eps[1:] / eps[:-1]) ** 2, rtol=1e-3)
    for e in eps:
        t = lamb_ellipsoid([2.0, 1.0 - e, 1.0])
        assert np.max(np.abs(np.diag(t.matrix) - np.diag(ref.matrix))) < 10 * e * np.abs(ref.matrix).max()


def test_linear_in_density():
    t1 = lamb_ellipsoid([1.0, 0.5, 0.25], rho=1000.0)
    t2 = lamb_ellipsoid([1.0, 0.5, 0.25], rho=1025.0)
    np.testing.assert_allclose(t2.matrix, t1.matrix * 1.025, rtol=1e-14)


def test_errors():
    with pytest.raises(EllipsoidAxesError, match=r"shape \(3,\) array, got shape \(2,\)"):
        lamb_ellipsoid([1.0, 2.0])
    with pytest.raises(EllipsoidAxesError, match=r"positive finite lengths in m, got \[1.0, -2.0, 1.0\]"):
        lamb_ellipsoid([1.0, -2.0, 1.0])
    with pytest.raises(EllipsoidAxesError, match="positive finite lengths"):
        lamb_ellipsoid([1.0, np.nan, 1.0])
    with pytest.raises(ValueError, match=r"rho must be a positive finite density in kg/m\^3"):
        lamb_ellipsoid([1.0, 1.0, 1.0], rho=-1.0)
    with pytest.raises(EllipsoidAxesError, match="a_over_b must be a positive finite ratio"):
        spheroid_k_factors(0.0)
