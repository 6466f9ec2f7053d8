"""SymmetryGroup: closure, names, and the structure of eqs. 2.27-2.38 from the projection of eq. 2.19."""

import numpy as np
import pytest

from kirchhoff.inertia import SpatialInertia
from kirchhoff.se3 import so3_exp
from kirchhoff.symmetry import GroupTooLargeError, PointNotFixedError, SymmetryError, SymmetryGroup

EX, EY, EZ = np.eye(3)


def random_spd(rng, n=6):
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.1 * np.eye(n)


def blocks(T):
    return T[:3, :3], T[:3, 3:], T[3:, 3:]


# -- mirror planes: eqs. 2.27-2.29 and the D patterns after eq. 2.30 ------------------------
# Entries that a mirror with the given normal forces to zero (J and M: one index on the normal;
# D: both indices on the normal or both off it, e.g. D11 = D12 = D21 = D22 = D33 = 0 for the xy plane).
MIRROR_ZEROS = {
    0: {"JM": [(0, 1), (0, 2), (1, 0), (2, 0)], "D": [(0, 0), (1, 1), (1, 2), (2, 1), (2, 2)]},
    1: {"JM": [(0, 1), (1, 0), (1, 2), (2, 1)], "D": [(1, 1), (0, 0), (0, 2), (2, 0), (2, 2)]},
    2: {"JM": [(0, 2), (1, 2), (2, 0), (2, 1)], "D": [(2, 2), (0, 0), (0, 1), (1, 0), (1, 1)]},
}


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_mirror_zero_pattern_and_kept_entries(rng, axis):
    T = random_spd(rng)
    g = SymmetryGroup.mirror(np.eye(3)[axis])
    P = g.project(T)
    zeros = MIRROR_ZEROS[axis]
    for X, X0, key in zip(blocks(P), blocks(T), ("JM", "D", "JM")):
        mask = np.zeros((3, 3), dtype=bool)
        for ij in zeros[key]:
            mask[ij] = True
        assert np.all(np.abs(X[mask]) < 1e-14)
        # A mirror averages a tensor with its image: the allowed entries are kept exactly.
        np.testing.assert_allclose(X[~mask], X0[~mask], rtol=1e-13)
    # The xy-plane case written out in the thesis: D = [[0, 0, D13], [0, 0, D23], [D31, D32, 0]].
    if axis == 2:
        D = P[:3, 3:]
        assert D[0, 0] == D[0, 1] == D[1, 0] == D[1, 1] == D[2, 2] == 0.0


def test_three_mirror_planes_give_diagonal_J_M_and_zero_D(rng):
    g = SymmetryGroup.combine(*(SymmetryGroup.mirror(n) for n in (EX, EY, EZ)))
    assert g.name == "D2h" and g.order == 8
    T = random_spd(rng)
    P = g.project(T)
    np.testing.assert_allclose(P, np.diag(np.diag(T)), atol=1e-14)


# -- k-fold rotation about x: eqs. 2.31-2.38 -----------------------------------------------
def so2_average_about_x(X):
    """Average of R^T X R over all rotations about x, written out by hand."""
    s = 0.5 * (X[1, 1] + X[2, 2])
    d = 0.5 * (X[1, 2] - X[2, 1])
    return np.array([[X[0, 0], 0, 0], [0, s, d], [0, -d, s]])


@pytest.mark.parametrize("k", [3, 4, 6])
def test_k_fold_about_x_structure(rng, k):
    T = random_spd(rng)
    P = SymmetryGroup.rotation(EX, k).project(T)
    J, D, M = blocks(P)
    J0, D0, M0 = blocks(T)
    # J = diag(J1, J2, J2) and the same for M (2.31, 2.33).
    J2 = 0.5 * (J0[1, 1] + J0[2, 2])
    np.testing.assert_allclose(J, np.diag([J0[0, 0], J2, J2]), atol=1e-13)
    np.testing.assert_allclose(M, so2_average_about_x(M0), atol=1e-13)
    # D = [[D1, 0, 0], [0, D2, -delta], [0, delta, D2]] with delta the antisymmetric part along x (2.35-2.37).
    np.testing.assert_allclose(D, so2_average_about_x(D0), atol=1e-13)
    delta = 0.5 * (D0[2, 1] - D0[1, 2])
    assert D[2, 1] == pytest.approx(delta, rel=1e-12) and D[1, 2] == pytest.approx(-delta, rel=1e-12)
    # The coupling of J to M through D stays, only the structure changes.
    assert abs(D[0, 0]) > 1e-3


def test_eq_2_38_matrix_is_the_pattern_for_the_z_axis(rng):
    """Eq. 2.38 is printed for "the x-axis" but its matrix [[D1, -d, 0], [d, D1, 0], [0, 0, D3]] is the
    z-axis pattern (delta along z): the equations win, and the x-axis case is the test above."""
    T = random_spd(rng)
    D = SymmetryGroup.rotation(EZ, 4).project(T)[:3, 3:]
    D0 = T[:3, 3:]
    D1, d = 0.5 * (D0[0, 0] + D0[1, 1]), 0.5 * (D0[1, 0] - D0[0, 1])
    np.testing.assert_allclose(D, [[D1, -d, 0], [d, D1, 0], [0, 0, D0[2, 2]]], atol=1e-13)


def test_two_fold_rotation_has_a_different_structure(rng):
    T = random_spd(rng)
    P = SymmetryGroup.rotation(EX, 2).project(T)
    for X, X0 in zip(blocks(P), blocks(T)):
        for ij in [(0, 1), (0, 2), (1, 0), (2, 0)]:
            assert abs(X[ij]) < 1e-15
        # The yz sub-block is untouched: no J2 = J3, no antisymmetric-only D (unlike k >= 3).
        np.testing.assert_allclose(X[1:, 1:], X0[1:, 1:], rtol=1e-13)
    assert abs(P[1, 1] - P[2, 2]) > 1e-3


@pytest.mark.parametrize("k", [3, 5, 7, 12])
def test_axial_equals_every_k_fold_with_k_at_least_3(rng, k):
    T = random_spd(rng)
    axis = rng.normal(size=3)
    np.testing.assert_allclose(SymmetryGroup.rotation(axis, k).project(T), SymmetryGroup.axial(axis).project(T),
                               atol=1e-12)
    assert not np.allclose(SymmetryGroup.rotation(axis, 2).project(T), SymmetryGroup.axial(axis).project(T))


# -- the projection ------------------------------------------------------------------------------
GROUPS = {
    "Cs": lambda: SymmetryGroup.mirror([1.0, 2.0, -0.5]),
    "C3": lambda: SymmetryGroup.rotation([0.3, -1.0, 0.2], 3),
    "C2v": lambda: SymmetryGroup.combine(SymmetryGroup.mirror(EY), SymmetryGroup.mirror(EZ)),
    "D4h": lambda: SymmetryGroup.combine(SymmetryGroup.rotation(EX, 4), SymmetryGroup.mirror(EX),
                                          SymmetryGroup.mirror(EY)),
    "C∞v": lambda: SymmetryGroup.combine(SymmetryGroup.axial(EX), SymmetryGroup.mirror(EY)),
}


@pytest.mark.parametrize("name", GROUPS)
def test_projection_is_an_orthogonal_projection_that_keeps_positivity(rng, name):
    g = GROUPS[name]()
    assert g.name == name
    T, U = random_spd(rng), random_spd(rng)
    P = g.project(T)
    np.testing.assert_allclose(g.project(P), P, atol=1e-13)  # idempotent
    assert g.projection_residual(P) < 1e-14
    assert g.is_invariant(P) and not g.is_invariant(T)
    assert g.projection_residual(T) > 1e-3
    # Orthogonal: the removed part is Frobenius-orthogonal to every invariant tensor.
    assert abs(np.sum((T - P) * g.project(U))) < 1e-12 * np.linalg.norm(T) * np.linalg.norm(U)
    # Nearest invariant tensor: any other invariant tensor is farther away.
    assert np.linalg.norm(T - P) < np.linalg.norm(T - g.project(U))
    # Positive definite in, positive definite out, with the smallest eigenvalue not decreased.
    assert np.linalg.eigvalsh(P).min() >= np.linalg.eigvalsh(T).min() - 1e-12
    # Invariance itself (eq. 2.19) for every element.
    for Q in g.elements:
        A = np.diag(np.r_[np.linalg.det(Q) * np.ones(3), np.ones(3)]) @ np.kron(np.eye(2), Q)
        np.testing.assert_allclose(A.T @ P @ A, P, atol=1e-12)


def test_project_spatial_inertia_keeps_point_rho_label(rng):
    t = SpatialInertia(random_spd(rng), point=(0.7, 0.0, 0.0), rho=1000.0, label="fluid")
    g = SymmetryGroup.axial(EX)  # fixes every point of the x axis
    p = g.project(t)
    assert isinstance(p, SpatialInertia)
    np.testing.assert_array_equal(p.point, t.point)
    assert p.rho == 1000.0 and p.label == "fluid"
    np.testing.assert_allclose(p.matrix, g.project(t.matrix), atol=0)


def test_point_not_fixed_by_the_group_is_an_error(rng):
    t = SpatialInertia(random_spd(rng), point=(0.5, 0.0, 0.0))
    g = SymmetryGroup.mirror(EX)  # the plane x = 0 sends (0.5, 0, 0) to (-0.5, 0, 0)
    with pytest.raises(PointNotFixedError, match=r"does not fix the tensor's reference point \(0.5, 0, 0\) m.*"
                                                  r"\(-0.5, 0, 0\) m.*group.project\(t, via_center=True\)"):
        g.project(t)
    with pytest.raises(PointNotFixedError):
        g.projection_residual(t)
    # Moving to the centre and back is exact (eq. 2.17); the result is mirror-symmetric about x = 0.
    p = g.project(t, via_center=True)
    np.testing.assert_array_equal(p.point, t.point)
    assert g.is_invariant(p.about((0.0, 0.0, 0.0)), rtol=1e-13)
    assert np.abs(p.D - g.project(t.about((0, 0, 0))).D).max() > 1e-3  # D changes with the point (eq. 2.17)
    np.testing.assert_allclose(p.M, g.project(t.about((0, 0, 0))).M, atol=1e-13)
    # The same plane placed through the point is fine.
    assert SymmetryGroup.mirror(EX, center=(0.5, 3.0, 0.0)).project(t).point[0] == 0.5


def test_rigid_body_tensors_are_invariant_exactly_when_the_body_is_symmetric():
    # A body of revolution about x with its centre of mass on the axis: D = m (r_cm x) keeps the axial structure.
    on_axis = SpatialInertia.rigid_body(50.0, center_of_mass=(0.3, 0, 0), inertia_at_com=(2.0, 5.0, 5.0))
    assert SymmetryGroup.axial(EX).is_invariant(on_axis, rtol=1e-14)
    assert SymmetryGroup.combine(SymmetryGroup.axial(EX), SymmetryGroup.mirror(EY)).is_invariant(on_axis, 1e-14)
    # The fore/aft mirror x = 0 is broken by the offset centre of mass (D != 0).
    assert not SymmetryGroup.mirror(EX).is_invariant(on_axis)
    # Moving the centre of mass off the axis breaks the axial symmetry (D gets a y component).
    off_axis = SpatialInertia.rigid_body(50.0, center_of_mass=(0.3, 0.01, 0), inertia_at_com=(2.0, 5.0, 5.0))
    assert SymmetryGroup.axial(EX).projection_residual(off_axis) > 1e-4


# -- groups, names, errors -------------------------------------------------------------------------
def test_closure_orders_and_names():
    assert SymmetryGroup.identity().name == "C1" and SymmetryGroup.identity().order == 1
    assert SymmetryGroup.rotation(EX, 4).description == "C4: C4 about x"
    c2v = SymmetryGroup.combine(SymmetryGroup.mirror(EX), SymmetryGroup.mirror(EY))
    assert c2v.description == "C2v: C2 about z; mirror planes x=0, y=0"
    d3 = SymmetryGroup.combine(SymmetryGroup.rotation(EZ, 3), SymmetryGroup.rotation(EX, 2))
    assert (d3.name, d3.order) == ("D3", 6)
    assert SymmetryGroup.combine(SymmetryGroup.rotation(EZ, 3), SymmetryGroup.mirror(EZ)).name == "C3h"
    assert SymmetryGroup.from_generators([-np.eye(3)]).name == "Ci"
    s4 = SymmetryGroup.from_generators([so3_exp(EZ * np.pi / 2) @ (np.eye(3) - 2 * np.outer(EZ, EZ))])
    assert (s4.name, s4.order) == ("S4", 4)
    d_inf_h = SymmetryGroup.combine(SymmetryGroup.axial(EX), SymmetryGroup.mirror(EX), SymmetryGroup.mirror(EY))
    assert d_inf_h.name == "D∞h" and d_inf_h.contains(-np.eye(3))
    # Every element is orthogonal and products stay in the group.
    for A in d3.elements:
        for B in d3.elements:
            assert d3.contains(A @ B)


def test_rotation_group_contains_its_rotations():
    axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    g = SymmetryGroup.rotation(axis, 5)
    for j in range(5):
        assert g.contains(so3_exp(axis * 2 * np.pi * j / 5))
    assert not g.contains(so3_exp(axis * np.pi / 5))


def test_errors():
    with pytest.raises(SymmetryError, match="`normal` is the zero vector"):
        SymmetryGroup.mirror([0, 0, 0])
    with pytest.raises(SymmetryError, match=r"integer k >= 2, got k=1"):
        SymmetryGroup.rotation(EX, 1)
    with pytest.raises(SymmetryError, match=r"integer k >= 2, got k=2.5"):
        SymmetryGroup.rotation(EX, 2.5)
    with pytest.raises(SymmetryError, match=r"Generator 0 is not orthogonal"):
        SymmetryGroup.from_generators([np.diag([1.0, 1.0, 2.0])])
    with pytest.raises(SymmetryError, match=r"a \(6, 6\) array in the order \(omega, v\), got shape \(3, 3\)"):
        SymmetryGroup.mirror(EX).project(np.eye(3))
    with pytest.raises(SymmetryError, match="different centres"):
        SymmetryGroup.combine(SymmetryGroup.mirror(EX), SymmetryGroup.mirror(EY, center=(0, 0, 1)))
    # A 3-fold axis along x and a 4-fold axis along y generate no finite group.
    with pytest.raises(GroupTooLargeError, match="more than max_order=1024 distinct maps"):
        SymmetryGroup.combine(SymmetryGroup.rotation(EX, 3), SymmetryGroup.rotation(EY, 4))
    with pytest.raises(GroupTooLargeError, match="max_order=8"):
        SymmetryGroup.combine(SymmetryGroup.rotation(EX, 6), SymmetryGroup.mirror(EY), max_order=8)
    with pytest.raises(SymmetryError, match="not closed under composition"):
        SymmetryGroup(np.array([np.eye(3), so3_exp(EX * 2 * np.pi / 3)]))


def test_noisy_generators_close_to_the_nearest_exact_group(rng):
    """Maps measured on a CAD mesh are only approximately a group; with atol they close and are polished."""
    exact = [so3_exp(EZ * 2 * np.pi / 6), np.eye(3) - 2 * np.outer(EX, EX)]
    noisy = [so3_exp(rng.normal(scale=1e-5, size=3)) @ G for G in exact]
    with pytest.raises(GroupTooLargeError):
        SymmetryGroup.from_generators(noisy)  # taken as exact they generate no finite group
    g = SymmetryGroup.from_generators(noisy, atol=1e-4)
    assert (g.name, g.order) == ("C6v", 12)
    ideal = SymmetryGroup.from_generators(exact)
    for Q in g.elements:  # the polished group is exact (checked by the constructor) and near the ideal one
        assert np.min(np.max(np.abs(ideal.elements - Q), axis=(1, 2))) < 1e-4
    with pytest.raises(SymmetryError, match=r"atol must lie in \(0, 0.05\)"):
        SymmetryGroup.from_generators(noisy, atol=0.1)
