"""The flow off the hull (bem.field) against the exact flow around a sphere and naive quadrature.

Exact solution (Lamb, Hydrodynamics, sec. 92): a sphere of radius a translating with velocity U
has phi = -a^3 (U . r) / (2 |r|^3); on its surface phi = -(a/2) U . r_hat and dphi/dn = U . n.
A sphere rotating about its centre sets no fluid in motion (phi = 0).

Error model used for the tolerances: with flat constant panels of mean edge h the surface is
represented to O((h/a)^2) (the chord deficit) and so is the dipole strength, so far from the hull
the velocity error is C (h/a)^2 with C of order 1 (measured 0.3). Closer than about one panel
size the vortex lattice of the panel edges (the jumps of phi between panels) adds an error that
decays like exp(-2 pi d / h); at r/a = 1.05 (d = 0.05 a ~ 0.7 h on the finest mesh) it is still
a few (h/a)^2.
"""

import numpy as np
import pytest
import trimesh

from bem.field import (
    FieldError,
    field_potential,
    field_velocity,
    motion_potential,
    neumann_data,
    surface_pressure,
    surface_velocity,
)

U = np.array([0.3, -0.5, 0.8])  # m/s
OMEGA = np.array([0.2, -0.7, 0.4])  # rad/s


def icosphere(subdivisions, radius=1.0):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces), float(m.edges_unique_length.mean())


def exact_sphere_surface(vertices, faces, radius, velocity):
    """Exact potential at the panel centroids and the flat panels' Neumann data for translation."""
    c = vertices[faces].mean(axis=1)
    phi = -0.5 * radius ** 3 * (c @ velocity) / np.linalg.norm(c, axis=1) ** 3
    sigma = neumann_data(vertices, faces)[:, 3:] @ velocity
    return phi, sigma


def exact_unit_columns(v, f):
    """Exact unit-translation potentials (N, 3) of the unit sphere at the panel centroids."""
    c = v[f].mean(axis=1)
    return -0.5 * c / np.linalg.norm(c, axis=1)[:, None] ** 3


def dipole_velocity(x, radius, velocity):
    r = np.linalg.norm(x, axis=1)[:, None]
    return -0.5 * radius ** 3 * (velocity / r ** 3 - 3.0 * (x @ velocity)[:, None] * x / r ** 5)


def directions(n, seed=7):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


def velocity_error(subdivisions, distance, radius=1.0, n_points=120, **rules):
    v, f, h = icosphere(subdivisions, radius)
    phi, sigma = exact_sphere_surface(v, f, radius, U)
    x = directions(n_points) * distance * radius
    u = field_velocity(v, f, phi, sigma, x, **rules)
    scale = np.linalg.norm(U) * (1.0 / distance) ** 3  # largest |u| at that distance (on the axis)
    return np.abs(u - dipole_velocity(x, radius, U)).max() / scale, h / radius


@pytest.mark.parametrize("distance", [1.05, 1.2, 1.5, 3.0, 10.0])
def test_translating_sphere_velocity_matches_dipole(distance):
    radius = 0.7  # m, not 1, so that a missing length scale shows
    err, h = velocity_error(4, distance, radius)
    constant = 3.0 if distance < 1.1 else 0.5
    assert err < constant * h ** 2, (distance, err, h)


def test_velocity_error_converges_with_panel_size():
    for distance, min_ratio in ((1.5, 3.3), (3.0, 3.3), (1.05, 2.5)):
        # exact panel integrals everywhere, so that only the discretisation error is measured
        errs = [velocity_error(s, distance, near=np.inf, mid=np.inf)[0] for s in (2, 3, 4)]
        ratios = [errs[0] / errs[1], errs[1] / errs[2]]
        # second order: halving h divides the error by ~4 (by more near the hull, where the
        # edge-vortex term decays exponentially); demand at least min_ratio at each halving
        assert min(ratios) > min_ratio, (distance, errs)


def test_translating_sphere_potential_matches_dipole_and_vanishes_inside():
    v, f, h = icosphere(4)
    phi, sigma = exact_sphere_surface(v, f, 1.0, U)
    x = directions(100) * 1.3
    exact = -0.5 * (x @ U) / 1.3 ** 3
    got = field_potential(v, f, phi, sigma, x)
    assert np.abs(got - exact).max() < 0.5 * h ** 2 * np.linalg.norm(U) / 1.3 ** 2
    # Green's representation gives 0 inside the body (the sign test of the two layers: with a
    # wrong sign of either layer the result inside would be of order |U| a)
    inside = field_potential(v, f, phi, sigma, directions(50, seed=3) * 0.6)
    assert np.abs(inside).max() < 0.15 * h ** 2 * np.linalg.norm(U)


def test_closed_surface_solid_angle_sums_exactly():
    v, f, _ = icosphere(2)
    ones = np.ones(len(f))
    zeros = np.zeros(len(f))
    outside = directions(20) * np.linspace(1.01, 5.0, 20)[:, None]
    inside = directions(20) * np.linspace(0.0, 0.9, 20)[:, None]
    # phi = 1, dphi/dn = 0: sum of D_j = Omega_total / 4 pi = 0 outside, -1 inside (exact formula)
    assert np.abs(field_potential(v, f, ones, zeros, outside, near=np.inf, mid=np.inf)).max() < 1e-12
    assert np.abs(field_potential(v, f, ones, zeros, inside, near=np.inf, mid=np.inf) + 1.0).max() < 1e-12
    # its gradient: a closed vortex lattice with equal rings cancels edge by edge
    assert np.abs(field_velocity(v, f, ones, zeros, outside, near=np.inf, mid=np.inf)).max() < 1e-12


def test_rotating_sphere_sets_no_fluid_in_motion():
    v, f, h = icosphere(4)
    n6 = neumann_data(v, f)
    x = np.vstack([directions(60) * 1.05, directions(60, seed=2) * 1.5])
    # omega columns: exact potential 0, Neumann data (r x n) of the flat panels (nonzero only
    # because a flat panel's normal is not exactly radial)
    u = field_velocity(v, f, np.zeros((len(f), 3)), n6[:, :3], x)
    assert u.shape == (120, 3, 3)
    assert np.abs(u).max() < 0.1 * h ** 2  # per rad/s, radius 1 m
    # a combined motion: rotation adds nothing to the translation's dipole flow
    potentials = np.column_stack([np.zeros((len(f), 3)), exact_unit_columns(v, f)])
    omega = np.concatenate([OMEGA, U])
    uc = field_velocity(v, f, motion_potential(potentials, omega), n6 @ omega, x[60:])
    assert np.abs(uc - dipole_velocity(x[60:], 1.0, U)).max() < 0.5 * h ** 2 * np.linalg.norm(U) / 1.5 ** 3 + 0.1 * h ** 2


def _naive_panel(tri, x, levels=6):
    """Slow reference: D, S, grad D, grad S of one panel by the 7-point rule on 4^levels sub-triangles."""
    from bem.field import RADON_7, RADON_7_WEIGHTS

    subs = [tri]
    for _ in range(levels):
        nxt = []
        for a, b, c in subs:
            ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
            nxt += [np.array([a, ab, ca]), np.array([ab, b, bc]), np.array([ca, bc, c]), np.array([ab, bc, ca])]
        subs = nxt
    subs = np.array(subs)
    cross = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    n = cross / np.linalg.norm(cross)
    area_sub = np.linalg.norm(np.cross(subs[:, 1] - subs[:, 0], subs[:, 2] - subs[:, 0]), axis=1) / 2
    y = np.einsum("qk,skd->sqd", RADON_7, subs).reshape(-1, 3)
    w = (area_sub[:, None] * RADON_7_WEIGHTS[None, :]).ravel()
    d = x - y
    r = np.linalg.norm(d, axis=1)
    nd = d @ n
    D = np.sum(w * nd / r ** 3) / (4 * np.pi)
    S = np.sum(w / r) / (4 * np.pi)
    gD = np.sum(w[:, None] * (n / r[:, None] ** 3 - 3 * nd[:, None] * d / r[:, None] ** 5), axis=0) / (4 * np.pi)
    gS = -np.sum(w[:, None] * d / r[:, None] ** 3, axis=0) / (4 * np.pi)
    return D, S, gD, gS


def test_exact_panel_integrals_match_naive_quadrature():
    # a tetrahedron with deliberately unequal faces; columns 0..3 put phi = 1 on panel j
    # (double layer), columns 4..7 put dphi/dn = -1 on panel j (single layer)
    v = np.array([[0.0, 0.0, 0.0], [1.3, 0.1, 0.0], [0.2, 0.9, 0.1], [0.3, 0.35, 1.1]])
    f = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    eye = np.eye(4)
    phi = np.hstack([eye, np.zeros((4, 4))])
    sig = np.hstack([np.zeros((4, 4)), -eye])
    tri0 = v[f[0]]  # in the plane z ~ 0, normal -z (out of the tetrahedron)
    c0 = tri0.mean(axis=0)
    points = np.array([
        c0 + [0.0, 0.0, -0.15],          # just outside below panel 0
        tri0[0] + [0.05, 0.02, -0.08],   # near a vertex
        c0 + [1.5, -0.4, -0.3],          # in the mid range
        [4.0, 3.0, -5.0],                # far
        [1.8, -0.2, 0.0],                # in the plane of panel 0, outside it
    ])
    phi_x = field_potential(v, f, phi, sig, points, near=np.inf, mid=np.inf)
    u_x = field_velocity(v, f, phi, sig, points, near=np.inf, mid=np.inf)
    for p, x in enumerate(points):
        for j in range(4):
            D, S, gD, gS = _naive_panel(v[f[j]], x)
            scale = 1.0 / (4 * np.pi * max(np.linalg.norm(x - v[f[j]].mean(axis=0)), 0.1))
            assert abs(phi_x[p, j] - D) < 1e-6 * scale * 10
            assert abs(phi_x[p, 4 + j] - S) < 1e-6 * scale * 10
            np.testing.assert_allclose(u_x[p, j], gD, atol=1e-5 * scale * 10)
            np.testing.assert_allclose(u_x[p, 4 + j], gS, atol=1e-5 * scale * 10)


def test_velocity_is_the_gradient_of_the_potential():
    v, f, _ = icosphere(2)
    rng = np.random.default_rng(11)
    phi = rng.normal(size=(len(f), 2))
    sig = rng.normal(size=(len(f), 2))
    # points near the hull (exact tier), at the tier boundaries and far away
    x = directions(12) * np.array([1.02, 1.05, 1.1, 1.2, 1.3, 1.5, 1.8, 2.5, 3.0, 4.0, 6.0, 20.0])[:, None]
    u = field_velocity(v, f, phi, sig, x, near=np.inf, mid=np.inf)
    step = 1e-6
    fd = np.zeros_like(u)
    for k in range(3):
        e = np.zeros(3)
        e[k] = step
        fd[:, :, k] = (field_potential(v, f, phi, sig, x + e, near=np.inf, mid=np.inf)
                       - field_potential(v, f, phi, sig, x - e, near=np.inf, mid=np.inf)) / (2 * step)
    np.testing.assert_allclose(u, fd, atol=1e-6 * np.abs(u).max())


def test_quadrature_tiers_agree_with_exact_integration():
    v, f, h = icosphere(3)
    phi, sigma = exact_sphere_surface(v, f, 1.0, U)
    x = np.vstack([directions(40) * r for r in (1.05, 1.3, 2.0, 5.0)])
    exact = field_velocity(v, f, phi, sigma, x, near=np.inf, mid=np.inf)
    tiered = field_velocity(v, f, phi, sigma, x)
    centroid_only = field_velocity(v, f, phi, sigma, x, near=0.0, mid=0.0)
    scale = np.linalg.norm(exact, axis=1).max()
    assert np.abs(tiered - exact).max() < 1e-3 * scale  # far below the discretisation error
    assert np.abs(centroid_only - exact).max() > 10 * np.abs(tiered - exact).max()


def test_surface_velocity_and_pressure_of_translating_sphere():
    # relative flow on the surface |grad phi - U| = 3/2 |U| sin(theta); Cp = 1 - 9/4 sin^2(theta)
    errs = []
    for s in (3, 4):
        v, f, h = icosphere(s)
        c = v[f].mean(axis=1)
        chat = c / np.linalg.norm(c, axis=1)[:, None]
        unit = np.column_stack([np.zeros((len(f), 3)), exact_unit_columns(v, f)])
        omega = np.concatenate([np.zeros(3), U])
        g = surface_velocity(v, f, motion_potential(unit, omega), neumann_data(v, f) @ omega)
        sin2 = 1.0 - (chat @ U / np.linalg.norm(U)) ** 2
        speed = np.linalg.norm(g - U, axis=1)
        err = np.abs(speed - 1.5 * np.linalg.norm(U) * np.sqrt(sin2)).max() / np.linalg.norm(U)
        p = surface_pressure(v, f, unit, omega, rho=1000.0)
        cp = p / (0.5 * 1000.0 * U @ U)
        cp_err = np.abs(cp - (1.0 - 2.25 * sin2)).max()
        errs.append((err, cp_err))
        assert err < 0.25 * h and cp_err < 0.4 * h, (s, err, cp_err, h)  # first order in h
    assert errs[0][0] / errs[1][0] > 1.7 and errs[0][1] / errs[1][1] > 1.7


def test_errors_name_the_problem():
    v, f, _ = icosphere(1)
    phi = np.zeros(len(f))
    with pytest.raises(FieldError, match="on the hull surface"):
        field_velocity(v, f, phi, phi + 1.0, v[f[3]].mean(axis=0))
    with pytest.raises(FieldError, match="on the hull surface"):  # on an edge, and on a vertex
        field_potential(v, f, phi + 1.0, phi, [v[f[5, 0]] * 0.5 + v[f[5, 1]] * 0.5, v[7] * 1.0, [3.0, 0, 0]])
    with pytest.raises(FieldError, match=r"shape \(80,\) or \(80, k\)"):
        field_velocity(v, f, phi[:-1], phi, [2.0, 0, 0])
    with pytest.raises(FieldError, match="columns"):
        field_potential(v, f, np.zeros((80, 2)), np.zeros((80, 3)), [2.0, 0, 0])
    with pytest.raises(FieldError, match=r"points.*\(P, 3\)"):
        field_velocity(v, f, phi, phi, np.zeros((4, 2)))
    with pytest.raises(FieldError, match="Omega"):
        motion_potential(np.zeros((80, 6)), [1.0, 2.0])
    with pytest.raises(FieldError, match="faces"):
        field_velocity(v, f + 1000, phi, phi, [2.0, 0, 0])
    assert field_velocity(v, f, phi, phi, [2.0, 0, 0]).shape == (3,)


def test_field_from_the_solver_potentials_of_a_sphere():
    import bem

    v, f, h = icosphere(3)
    result = bem.added_mass((v, f), rho=1000.0)
    n6 = neumann_data(v, f)
    x = np.vstack([directions(60) * r for r in (1.05, 1.5, 3.0)])
    u = field_velocity(v, f, result.potentials, n6, x)  # (P, 6, 3)
    u_translation = np.einsum("pkd,k->pd", u[:, 3:, :], U)
    for block, distance in zip(range(3), (1.05, 1.5, 3.0)):
        rows = slice(60 * block, 60 * (block + 1))
        err = np.abs(u_translation[rows] - dipole_velocity(x[rows], 1.0, U)).max() / (np.linalg.norm(U) / distance ** 3)
        assert err < (3.0 if distance < 1.1 else 0.5) * h ** 2, (distance, err)
    # the rotation columns of the solved potentials set (almost) no fluid in motion
    assert np.abs(u[:, :3, :]).max() < 0.2 * h ** 2  # per rad/s on a 1 m sphere: omega a = 1 m/s
