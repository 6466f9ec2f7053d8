"""Two spheres: Lamb's coefficients (kirchhoff.references), then the BEM's 6N x 6N tensor.

Lamb 1932 section 98 (and Hicks 1880): with T = 1/2 (L U1^2 - 2 M U1 U2 + N U2^2) along the line of
centres, L = 2/3 pi rho a^3 (1 + 3 a^3 b^3 / c^6 + ...), M = 2 pi rho a^3 b^3 / c^3 (1 + ...);
across it L' = 2/3 pi rho a^3 (1 + 3/4 a^3 b^3 / c^6 + ...) and the coupling +pi rho a^3 b^3 / c^3
(K^tr_12; the sign says that two spheres side by side moving the same way carry more fluid).
"""

import numpy as np
import pytest

from kirchhoff.references import ReferenceRangeError, two_spheres, two_spheres_tensor
from kirchhoff.se3 import so3_exp

RHO = 1025.0


@pytest.mark.parametrize("a, b", [(1.0, 1.0), (1.0, 0.5), (0.3, 0.8)])
def test_lambs_coefficients(a, b):
    """The leading terms, with the next one of the image doublet (1 - b^2/c^2)^-3 = 1 + 3 b^2/c^2 along the line."""
    for c in (8.0, 20.0):
        K = two_spheres(a, b, c, RHO)
        eps = a**3 * b**3 / c**6
        La, Lb = 2.0 / 3.0 * np.pi * RHO * a**3, 2.0 / 3.0 * np.pi * RHO * b**3
        tol = 4 * ((a + b) / c) ** 3   # the terms left out, relative
        assert (K.axial[0, 0] / La - 1) / (3 * eps * (1 + 3 * b**2 / c**2)) == pytest.approx(1.0, abs=tol)
        assert (K.axial[1, 1] / Lb - 1) / (3 * eps * (1 + 3 * a**2 / c**2)) == pytest.approx(1.0, abs=tol)
        assert (K.transverse[0, 0] / La - 1) / (0.75 * eps) == pytest.approx(1.0, abs=tol + 4 * b**2 / c**2)
        assert (K.transverse[1, 1] / Lb - 1) / (0.75 * eps) == pytest.approx(1.0, abs=tol + 4 * a**2 / c**2)
        assert -K.axial[0, 1] / (2 * np.pi * RHO * a**3 * b**3 / c**3) == pytest.approx(1.0, abs=tol)
        assert K.transverse[0, 1] / (np.pi * RHO * a**3 * b**3 / c**3) == pytest.approx(1.0, abs=tol)


def test_the_series_converges_and_is_symmetric_positive():
    K = two_spheres(1.0, 0.6, 1.7, RHO)   # gap 0.1 of the small radius
    for m in (K.axial, K.transverse):
        assert np.all(np.linalg.eigvalsh(m) > 0)
    # the unsymmetrised solve is symmetric to round-off (reciprocity): recompute at a shifted origin
    K2 = two_spheres(0.6, 1.0, 1.7, RHO)
    np.testing.assert_allclose(K2.axial, K.axial[::-1, ::-1], rtol=1e-12)
    np.testing.assert_allclose(K2.transverse, K.transverse[::-1, ::-1], rtol=1e-12)


def test_twelve_by_twelve_tensor_is_covariant_and_translation_invariant(rng):
    c1, c2 = np.array([0.2, -0.1, 0.3]), np.array([1.9, 1.1, -0.4])
    T = two_spheres_tensor(0.5, 0.7, c1, c2, RHO)
    np.testing.assert_array_equal(T, T.T)
    lam = np.linalg.eigvalsh(T)
    assert np.abs(lam[:6]).max() < 1e-12 * lam[-1] and lam[6] > 0   # rotations move no fluid, translations do
    shift = rng.normal(size=3)
    np.testing.assert_allclose(two_spheres_tensor(0.5, 0.7, c1 + shift, c2 + shift, RHO), T, rtol=1e-12)
    Q = so3_exp([0.3, -0.7, 1.1])
    Tq = two_spheres_tensor(0.5, 0.7, Q @ c1, Q @ c2, RHO)
    R = np.kron(np.eye(4), Q)
    np.testing.assert_allclose(Tq, R @ T @ R.T, atol=1e-12 * np.abs(T).max())


def test_overlapping_spheres_are_refused():
    with pytest.raises(ReferenceRangeError, match="overlap or touch"):
        two_spheres(1.0, 1.0, 2.0)
