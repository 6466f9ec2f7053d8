"""Two spheres: Lamb's coefficients (kirchhoff.references), then the BEM's 6N x 6N tensor.

Lamb 1932 section 98 (and Hicks 1880): with T = 1/2 (L U1^2 - 2 M U1 U2 + N U2^2) along the line of
centres, L = 2/3 pi rho a^3 (1 + 3 a^3 b^3 / c^6 + ...), M = 2 pi rho a^3 b^3 / c^3 (1 + ...);
across it L' = 2/3 pi rho a^3 (1 + 3/4 a^3 b^3 / c^6 + ...) and the coupling +pi rho a^3 b^3 / c^3
(K^tr_12; the sign says that two spheres side by side moving the same way carry more fluid).

The BEM's 12 x 12 (bem.multibody), Richardson over nested meshes of 296 and 1184 panels per
sphere (a = 1, b = 0.6, c = 3): measured within 0.004 % of the exact diagonal terms and
0.05 % of the couplings (the 1184-panel solve alone: 0.55 % and 1.5 % low).
"""

import numpy as np
import pytest

import bem
import hulls
from bem.multibody import MultiBodyError, added_mass_bodies
from hulls.generators import refine_ellipsoid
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
    K = two_spheres(1.0, 0.6, 1.75, RHO)   # gap 0.25 of the small radius
    for m in (K.axial, K.transverse):
        assert np.all(np.linalg.eigvalsh(m) > 0)
    # the unsymmetrised solve is symmetric to round-off (reciprocity): recompute at a shifted origin
    K2 = two_spheres(0.6, 1.0, 1.75, RHO)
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


# -- the BEM's 6N x 6N tensor ---------------------------------------------------------------------

A, B, C = 1.0, 0.6, 3.0


def pair(n_coarse=300, refine=False):
    s1 = hulls.generate("sphere", radius=A, panels=n_coarse)
    s2 = hulls.generate("sphere", radius=B, panels=n_coarse)
    if refine:
        s1, s2 = refine_ellipsoid(s1, (A, A, A)), refine_ellipsoid(s2, (B, B, B))
    return [s1, (s2.vertices + [0.0, 0.0, C], s2.faces)]


@pytest.fixture(scope="module")
def solved():
    points = [(0.0, 0.0, 0.0), (0.0, 0.0, C)]
    coarse = added_mass_bodies(pair(), rho=RHO, points=points, names=["big", "small"])
    fine = added_mass_bodies(pair(refine=True), rho=RHO, points=points, names=["big", "small"])
    return coarse, fine


def test_bem_twelve_by_twelve_matches_lamb_hicks(solved):
    coarse, fine = solved
    nc, nf = coarse.panels.sum(), fine.panels.sum()
    T = (nf * fine.matrix - nc * coarse.matrix) / (nf - nc)
    exact = two_spheres_tensor(A, B, [0.0, 0.0, 0.0], [0.0, 0.0, C], RHO)
    K = two_spheres(A, B, C, RHO)
    for i in range(2):
        for j in range(2):
            M = T[6 * i + 3:6 * i + 6, 6 * j + 3:6 * j + 6]
            tol = 3e-4 if i == j else 2e-3
            assert M[2, 2] == pytest.approx(K.axial[i, j], rel=tol)
            assert M[0, 0] == pytest.approx(K.transverse[i, j], rel=tol)
            assert M[1, 1] == pytest.approx(K.transverse[i, j], rel=tol)
    scale = np.abs(exact).max()
    np.testing.assert_allclose(T, exact, atol=2e-3 * scale)   # rotations and off-axis terms ~0 too


def test_the_tensor_is_symmetric_positive_and_its_rotations_move_little_fluid(solved):
    _, fine = solved
    assert fine.asymmetry < 1e-2
    lam = np.linalg.eigvalsh(fine.matrix)
    scale = lam[-1]
    assert lam[0] > -1e-9 * scale
    assert np.all(lam[6:] > 0.05 * scale) and np.all(lam[:6] < 1e-3 * scale)   # 6 rotations of round bodies


def test_every_block_obeys_the_shift_law_and_the_rigid_assembly_is_the_union_solve(solved):
    coarse, _ = solved
    new = np.array([[0.3, -0.2, 0.1], [-0.5, 0.4, C + 0.2]])
    direct = added_mass_bodies(pair(), rho=RHO, points=new, names=["big", "small"])
    shifted = coarse.about(new)
    np.testing.assert_allclose(shifted.matrix, direct.matrix, atol=1e-10 * np.abs(direct.matrix).max())
    # block (b, c) about the new points = Ad_b^T JJ_bc Ad_c of the old one, also against the exact tensor's law
    from kirchhoff.se3 import Ad

    for b in range(2):
        for c in range(2):
            X_b, X_c = Ad(np.eye(3), new[b] - coarse.points[b]), Ad(np.eye(3), new[c] - coarse.points[c])
            np.testing.assert_allclose(direct.block(b, c), X_b.T @ coarse.block(b, c) @ X_c,
                                       atol=1e-10 * np.abs(direct.matrix).max())
    s1, (v2, f2) = pair()
    union = (np.vstack([s1.vertices, v2]), np.vstack([s1.faces, f2 + len(s1.vertices)]))
    rigid = bem.added_mass(union, rho=RHO, point=(0.2, 0.1, 1.0), symmetry=None)
    np.testing.assert_allclose(coarse.rigid_assembly((0.2, 0.1, 1.0)).matrix, rigid.tensor.matrix,
                               atol=1e-10 * np.abs(rigid.tensor.matrix).max())


def test_names_blocks_and_errors(solved):
    coarse, _ = solved
    d = coarse.as_dict()
    assert [b["name"] for b in d["bodies"]] == ["big", "small"] and set(d["blocks"]) == {
        "big|big", "big|small", "small|big", "small|small"}
    np.testing.assert_array_equal(coarse.block("small", "big"), coarse.block(1, 0))
    assert coarse.body_tensor("small").point.tolist() == [0.0, 0.0, C]
    with pytest.raises(MultiBodyError, match="No body named 'tiny'"):
        coarse.block("tiny", "big")
    s = hulls.generate("sphere", radius=1.0, panels=300)
    with pytest.raises(MultiBodyError, match="at least two"):
        added_mass_bodies([s])
    with pytest.raises(MultiBodyError, match="touch or overlap"):
        added_mass_bodies([s, (s.vertices + [1.0, 0.0, 0.0], s.faces)])
