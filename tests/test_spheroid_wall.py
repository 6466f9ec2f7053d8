"""A spheroid near a wall or the phi = 0 surface: the BEM against the dipole-image law (Korotkin 4.2.7).

Korotkin's section 4.2.7 (after Bloch and Ginevsky) treats an ellipsoid near a flat wall "in first
approximation" by the interaction of the body with its image: kirchhoff.references.plane_dipole_correction,
``Delta M = +-W (I + n n^T) W / (32 pi rho h^3)``, ``W = M_a + rho V I``, derived in its docstring from the
body's far-field dipole, and kirchhoff.references.ellipsoid_plane, the next order h^-5 of an ellipsoid
(relative ``c2 (L / h)^2``, derived from the ellipsoid's second moments). Both take Lamb's exact unbounded
tensor (kirchhoff.lamb), nothing from the BEM.

The BEM: bem.boundaries.sweep_bounded with a rigid wall and a phi = 0 plane, for the prolate (2, 1, 1) m
and the oblate (1, 2, 2) m spheroid (L = 2 m), axis along and across the plane, h / L = 1.5 ... 6, on a
nested pair of meshes (~500 and ~2000 panels). Delta M_BEM is the bounded minus the unbounded BEM tensor of
the same mesh. Its discretisation error, measured from the two panel counts (1/N convergence of nested
meshes: error of the fine mesh ~ (Delta M_c - Delta M_f) / 3), is ~1 % of Delta M (e below); on the sphere,
where the exact solution is known, that estimate is within 3 % of the true error and the Richardson value
of the pair is within 2 % of e of the exact Delta M (test_richardson_pair_on_the_sphere...), which gives
the tolerances used for the spheroid.

Measured (Richardson values, relative to the dipole law): the difference is c2 (L / h)^2 to within
0.17 (L / h)^3 for h / L >= 2, with c2 = -0.34, -0.11, -0.23 (prolate, axis along the wall: along the
axis, across it, across the wall), +0.45 (prolate, axis across the wall, every direction), and the
opposite for the oblate; at h / L = 6 the dipole law is within 1.3 %.
"""

import numpy as np
import pytest

import bem
import hulls
from bem.boundaries import parse_plane, sweep_bounded
from hulls.generators import refine_ellipsoid
from kirchhoff.lamb import lamb_ellipsoid
from kirchhoff.references import (
    ReferenceRangeError,
    ellipsoid_plane,
    plane_dipole_correction,
    sphere_plane,
)

RHO = 1025.0
SPHEROIDS = {"prolate": (2.0, 1.0, 1.0), "oblate": (1.0, 2.0, 2.0)}
# the spheroid's axis is x; the plane's normal is z (axis along the plane) or x (axis across it)
ORIENTATIONS = {"axis along the plane": "z", "axis across the plane": "x"}
PLANE_NAMES = {"rigid": "wall", "zero": "surface"}
H_OVER_L = (1.5, 2.0, 3.0, 4.0, 6.0)
COARSE_PANELS = 500
#: Richardson residual of the nested pair, as a fraction of the measured 1/N error e: 0.02 measured on
#: the sphere (test_richardson_pair_on_the_sphere_...), 2.5x margin.
RICHARDSON_RESIDUAL = 0.05
#: The neglected relative O((L/h)^3) term: the sphere's is (1/8)(a/h)^3 across the plane (Lamb's series,
#: 3 (sinh a / sinh 3a)^3 against 3 (sinh a / sinh 2a)^3); twice that.
THIRD_ORDER = 0.25


def _normal(axis: str) -> np.ndarray:
    n = np.zeros(3)
    n["xyz".index(axis)] = 1.0
    return n


# -- the dipole law against exact results ---------------------------------------------------------------

@pytest.mark.parametrize("kind, sign", [("rigid", 1.0), ("zero", -1.0)])
def test_dipole_law_gives_the_spheres_classical_leading_terms(kind, sign):
    a, h = 0.8, 3.1
    V = 4.0 / 3.0 * np.pi * a**3
    n = np.array([1.0, -2.0, 0.5])
    n /= np.linalg.norm(n)
    lamb = lamb_ellipsoid([a, a, a], RHO)
    dM = plane_dipole_correction(lamb, RHO, V, 3.0 * n, h, kind)   # the normal's length does not matter
    m_inf = 2.0 / 3.0 * np.pi * RHO * a**3
    eps = (a / h) ** 3
    expected = sign * m_inf * eps * (3.0 / 16.0 * np.eye(3) + 3.0 / 16.0 * np.outer(n, n))
    np.testing.assert_allclose(dM, expected, atol=1e-13 * m_inf * eps)
    assert n @ dM @ n == pytest.approx(sign * 3.0 / 8.0 * eps * m_inf, rel=1e-13)
    np.testing.assert_allclose(plane_dipole_correction(lamb.M, RHO, V, n, h, kind), dM, rtol=1e-14)


@pytest.mark.parametrize("kind", ["rigid", "zero"])
def test_exact_sphere_plane_solution_tends_to_the_dipole_law_from_above(kind):
    """The remainder is relative (1/8)(a/h)^3 (Lamb's series) and positive for both planes: for the rigid
    plane the exact correction is larger than the dipole law, for phi = 0 smaller in magnitude."""
    a = 1.0
    lamb = lamb_ellipsoid([a, a, a], RHO)
    V = 4.0 / 3.0 * np.pi * a**3
    for h in (1.2, 1.5, 2.0, 4.0, 8.0):
        exact = sphere_plane(a, h, kind, RHO)
        dM = plane_dipole_correction(lamb, RHO, V, [0.0, 0.0, 1.0], h, kind)
        perp, par = exact.perpendicular - exact.unbounded, exact.parallel - exact.unbounded
        assert perp > dM[2, 2] and par > dM[0, 0]
        if h >= 2.0:
            assert abs(perp / dM[2, 2] - 1.0) <= THIRD_ORDER * (a / h) ** 3
            assert abs(par / dM[0, 0] - 1.0) <= THIRD_ORDER * (a / h) ** 3


def test_dipole_law_rotates_with_the_body():
    rng = np.random.default_rng(17)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    lamb = lamb_ellipsoid([3.0, 1.0, 0.5], RHO)
    V = 4.0 / 3.0 * np.pi * 1.5
    n = rng.normal(size=3)
    dM = plane_dipole_correction(lamb.M, RHO, V, n, 9.0)
    turned = plane_dipole_correction(Q @ lamb.M @ Q.T, RHO, V, Q @ n, 9.0)
    np.testing.assert_allclose(turned, Q @ dM @ Q.T, atol=1e-12 * np.abs(dM).max())
    assert np.all(np.linalg.eigvalsh(dM) > 0)   # a rigid plane adds kinetic energy to every translation


def test_dipole_law_errors():
    lamb = lamb_ellipsoid([2.0, 1.0, 1.0], RHO)
    with pytest.raises(ReferenceRangeError, match="rho = 1025 kg/m\\^3 but rho = 1000"):
        plane_dipole_correction(lamb, 1000.0, 8.0, [0, 0, 1], 5.0)
    with pytest.raises(ReferenceRangeError, match="shape \\(2, 2\\)"):
        plane_dipole_correction(np.eye(2), RHO, 8.0, [0, 0, 1], 5.0)
    with pytest.raises(ReferenceRangeError, match="nonzero vector of shape \\(3,\\)"):
        plane_dipole_correction(lamb, RHO, 8.0, [0, 0, 0], 5.0)
    with pytest.raises(ReferenceRangeError, match="'rigid'.*'zero'"):
        plane_dipole_correction(lamb, RHO, 8.0, [0, 0, 1], 5.0, kind="seabed")
    with pytest.raises(ReferenceRangeError, match="`h` must be a positive"):
        plane_dipole_correction(lamb, RHO, 8.0, [0, 0, 1], -5.0)
    with pytest.raises(ReferenceRangeError, match="`volume` must be a positive finite value in m\\^3"):
        plane_dipole_correction(lamb, RHO, 0.0, [0, 0, 1], 5.0)
    with pytest.raises(ReferenceRangeError, match="`rho` must be a value in kg/m\\^3, got 'sea'"):
        plane_dipole_correction(lamb.M, "sea", 8.0, [0, 0, 1], 5.0)
    with pytest.raises(ReferenceRangeError, match="NaN or inf"):
        plane_dipole_correction(np.diag([1.0, np.inf, 1.0]), RHO, 8.0, [0, 0, 1], 5.0)
    with pytest.raises(ReferenceRangeError, match="cuts the plane.*give h > 2 m"):
        ellipsoid_plane([2.0, 1.0, 1.0], [1.0, 0.0, 0.0], 1.9)


# -- the next order of an ellipsoid -------------------------------------------------------------------

@pytest.mark.parametrize("axes", list(SPHEROIDS.values()), ids=list(SPHEROIDS))
def test_ellipsoid_next_order_matches_the_spheroid_closed_forms(axes):
    """By hand: on the line of centres (r = 2h along n) d_e d_e d_kl (1/r) is c_kl / r^2 times d_kl (1/r),
    with c = 12 for every kl if e = n, and c = -9 (kl = ee), -3 (across e, along the plane), -6 (kl = nn)
    if e is along the plane; with A = b^2 I + (a^2 - b^2) e e^T, A* = A, the next term is
    2/10 (a^2 - b^2) c / (4 h^2) of the leading one: +3/5 (a^2 - b^2)/h^2 with the axis across the plane,
    -9/20, -3/20, -3/10 times (a^2 - b^2)/h^2 with the axis along it."""
    a, b = axes[0], axes[1]
    h = 7.0
    q = (a**2 - b**2) / h**2
    across = ellipsoid_plane(axes, [1.0, 0.0, 0.0], h, "rigid", RHO)
    np.testing.assert_allclose(np.diag(across.next) / np.diag(across.leading), 3.0 / 5.0 * q, rtol=1e-12)
    along = ellipsoid_plane(axes, [0.0, 0.0, -1.0], h, "zero", RHO)
    np.testing.assert_allclose(np.diag(along.next) / np.diag(along.leading),
                               np.array([-9.0 / 20.0, -3.0 / 20.0, -3.0 / 10.0]) * q, rtol=1e-12)
    for r in (across, along):
        np.testing.assert_allclose(r.total, np.diag(np.diag(r.total)), atol=1e-14 * np.abs(r.total).max())


def test_ellipsoid_next_order_vanishes_for_a_sphere_and_rotates_with_the_plane():
    sphere = ellipsoid_plane([1.3, 1.3, 1.3], [0.3, -0.4, 0.8], 4.0)
    assert np.abs(sphere.next).max() < 1e-14 * np.abs(sphere.leading).max()
    # a tilted plane: the mirror (y -> -y) of the body maps the result by the same mirror
    axes, n = (3.0, 1.0, 0.5), np.array([0.3, -0.4, 0.8])
    P = np.diag([1.0, -1.0, 1.0])
    r, m = ellipsoid_plane(axes, n, 6.0), ellipsoid_plane(axes, P @ n, 6.0)
    np.testing.assert_allclose(m.total, P @ r.total @ P, atol=1e-13 * np.abs(r.total).max())
    assert np.abs(r.total[0, 1]) > 1e-3 * np.abs(r.total).max()   # tilted: the plane couples the axes


# -- the BEM ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sweeps():
    """{(shape, orientation, kind): dict} of the BEM on the nested pair, computed when a test asks."""
    cache = {}

    def get(shape, orientation, kind):
        key = (shape, orientation, kind)
        if key not in cache:
            axes = SPHEROIDS[shape]
            L = max(axes)
            axis = ORIENTATIONS[orientation]
            coarse = hulls.generate("spheroid", a=axes[0], b=axes[1], panels=COARSE_PANELS)
            meshes = (coarse, refine_ellipsoid(coarse, axes))
            planes = [parse_plane(f"{PLANE_NAMES[kind]}:{axis}={-h * L}") for h in H_OVER_L]
            out = {}
            for name, mesh in zip(("coarse", "fine"), meshes):
                unbounded = bem.added_mass(mesh, rho=RHO).tensor.M
                sw = sweep_bounded(mesh, planes, rho=RHO)
                np.testing.assert_allclose(sw.distances, np.array(H_OVER_L) * L, rtol=1e-12)
                out[name] = sw
                out[f"dM_{name}"] = sw.matrices[:, 3:, 3:] - unbounded
            nc, nf = out["coarse"].panels, out["fine"].panels
            assert nf == 4 * nc
            out["dM_rich"] = (nf * out["dM_fine"] - nc * out["dM_coarse"]) / (nf - nc)
            refs = [ellipsoid_plane(axes, _normal(axis), h * L, kind, RHO) for h in H_OVER_L]
            out["dipole"] = np.array([np.diag(r.leading) for r in refs])
            out["c2"] = np.array([np.diag(r.next) / np.diag(r.leading) * h**2 for r, h in zip(refs, H_OVER_L)])
            diag = np.diagonal
            out["e"] = np.abs(diag(out["dM_fine"], axis1=1, axis2=2) - diag(out["dM_coarse"], axis1=1, axis2=2)) \
                / (3.0 * np.abs(out["dipole"]))
            out["r_fine"] = diag(out["dM_fine"], axis1=1, axis2=2) / out["dipole"] - 1.0
            out["r_rich"] = diag(out["dM_rich"], axis1=1, axis2=2) / out["dipole"] - 1.0
            cache[key] = out
        return cache[key]

    return get


def test_richardson_pair_on_the_sphere_is_within_a_few_percent_of_the_measured_discretisation_error():
    """Calibration of the spheroid tolerances where the exact answer is known: the sphere meshed the same
    way, Delta M (bounded minus unbounded BEM) against kirchhoff.references.sphere_plane. Measured: the
    1/N estimate e = |Delta M_c - Delta M_f| / 3 is 0.9 % of Delta M and within 3 % of the fine mesh's true
    error; the Richardson residual is 1.8e-4 of Delta M, 0.02 e."""
    coarse = hulls.generate("sphere", radius=1.0, panels=COARSE_PANELS)
    fine = refine_ellipsoid(coarse, (1.0, 1.0, 1.0))
    hs = (1.5, 6.0)
    dM = []
    for mesh in (coarse, fine):
        unbounded = bem.added_mass(mesh, rho=RHO).tensor.M
        sw = sweep_bounded(mesh, [parse_plane(f"wall:z={-h}") for h in hs], rho=RHO)
        dM.append(np.array([np.diag(m) for m in sw.matrices[:, 3:, 3:] - unbounded]))
    nc, nf = coarse.n_panels, fine.n_panels
    rich = (nf * dM[1] - nc * dM[0]) / (nf - nc)
    for k, h in enumerate(hs):
        ex = sphere_plane(1.0, h, "rigid", RHO)
        exact = np.array([ex.parallel, ex.parallel, ex.perpendicular]) - ex.unbounded
        e = np.abs(dM[1][k] - dM[0][k]) / 3.0
        np.testing.assert_array_less(np.abs(dM[1][k] - exact), 1.1 * e)
        np.testing.assert_array_less(np.abs(rich[k] - exact), 0.5 * RICHARDSON_RESIDUAL * e)


CASES = [(s, o) for s in SPHEROIDS for o in ORIENTATIONS]


@pytest.mark.parametrize("kind", ["rigid", "zero"])
@pytest.mark.parametrize("shape, orientation", CASES)
def test_bem_correction_departs_from_the_dipole_law_like_L_over_h_squared(sweeps, shape, orientation, kind):
    """(Delta M_BEM - Delta M_dipole) / Delta M_dipole = c2 (L/h)^2 + O((L/h)^3), c2 from ellipsoid_plane,
    in every direction (along the axis, across it along the plane, across the plane); falls by ~4 from
    h = 3L to 6L; and at h = 6L the fine mesh alone agrees with the dipole law within (L/h)^2 (the next
    order, |c2| <= 0.45 here) plus 1.5 times its own measured discretisation error."""
    out = sweeps(shape, orientation, kind)
    hl = np.array(H_OVER_L)[:, None]
    c2 = out["c2"]
    np.testing.assert_allclose(c2, np.broadcast_to(c2[-1], c2.shape), rtol=1e-12)   # a constant: the h^-5 term is exactly c2 (L/h)^2
    assert np.abs(c2).max() > 0.1 and np.abs(c2).max() <= 0.45 + 1e-12
    far = hl[:, 0] >= 2.0
    remainder = np.abs(out["r_rich"] - c2 / hl**2)[far]
    allowed = (THIRD_ORDER / hl**3 + RICHARDSON_RESIDUAL * out["e"])[far]
    np.testing.assert_array_less(remainder, allowed)
    k3, k6 = H_OVER_L.index(3.0), H_OVER_L.index(6.0)
    fall = out["r_rich"][k3] / out["r_rich"][k6]
    np.testing.assert_array_less(2.9, fall)
    np.testing.assert_array_less(fall, 5.6)
    np.testing.assert_array_less(np.abs(out["r_fine"][k6]), 1.0 / 6.0**2 + 1.5 * out["e"][k6])
    np.testing.assert_array_less(out["e"], 0.03)   # the pair resolves Delta M to ~1 %


@pytest.mark.parametrize("shape, orientation", CASES)
def test_near_a_rigid_wall_the_correction_exceeds_the_dipole_law_only_for_a_body_long_across_it(
        sweeps, shape, orientation):
    """The sphere's exact correction exceeds the dipole law (test above). A spheroid's does where it is
    longer across the wall than along it (prolate axis across, oblate axis along: c2 > 0, the near end is
    closer than h) and falls short where it is longer along the wall (c2 < 0), at every distance down to
    h = 1.5 L, by more than 3 times the discretisation error. Not "always larger": measured -12 % (prolate,
    axis along the wall, motion along the axis) and -15 % (oblate, flat to the wall) at h = 1.5 L."""
    out = sweeps(shape, orientation, "rigid")
    c2 = out["c2"][0]
    longer_across = (shape == "prolate") == (orientation == "axis across the plane")
    assert np.all(np.sign(c2) == (1.0 if longer_across else -1.0))
    k = H_OVER_L.index(1.5)
    np.testing.assert_array_equal(np.sign(out["r_rich"][k]), np.sign(c2))
    np.testing.assert_array_less(3.0 * out["e"][k], np.abs(out["r_rich"][k]))


@pytest.mark.parametrize("kind", ["rigid", "zero"])
@pytest.mark.parametrize("shape, orientation", CASES)
def test_bem_tensor_near_the_plane_stays_symmetric_positive_definite(sweeps, shape, orientation, kind):
    out = sweeps(shape, orientation, kind)
    lamb = lamb_ellipsoid(SPHEROIDS[shape], RHO)
    sw = out["fine"]
    # raw asymmetry (the discretisation's; measured up to 1.7e-5 at h = 1.5 L): far below the 1 % error e
    np.testing.assert_array_less(sw.asymmetry, 1e-4)
    for k, m in enumerate(sw.matrices):
        ev = np.linalg.eigvalsh(m)
        # rotation about the axis of revolution moves no fluid: one eigenvalue is ~0 (the facets' 1e-5)
        assert ev[0] > -1e-9 * ev[-1]
        assert np.sum(ev < 1e-4 * ev[-1]) == 1
        # the translational block: positive, and within the plane's effect of Lamb's unbounded one
        assert np.linalg.eigvalsh(m[3:, 3:]).min() > 0.5 * np.diag(lamb.M).min()
        dM = out["dM_fine"][k]
        np.testing.assert_allclose(dM, np.diag(np.diag(dM)), atol=1e-6 * np.abs(dM).max())
