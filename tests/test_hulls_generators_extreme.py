"""Generated hulls far from a sphere: a flat oblate ellipsoid and a slender spheroid.

The ring-mesh relaxation is unstable on them (it folded panels along every ring axis and the generator
said "this is a bug"); the unrelaxed ring mesh is used then. A body too slender for the panels asked for is
refused with the panel count that resolves it.
"""

import math

import numpy as np
import pytest

import bem
import hulls
from hulls.generators import MIN_RING_PANELS
from hulls.mesh import MeshError
from kirchhoff.lamb import lamb_ellipsoid
from pipelines.cli import main


def test_flat_oblate_ellipsoid_is_generated_outward_and_symmetric():
    axes = (1.0, 1.0, 0.05)
    hull = hulls.generate("ellipsoid", axes=axes, panels=2000)
    assert abs(hull.n_panels - 2000) <= 0.05 * 2000
    exact = 4.0 / 3.0 * math.pi * np.prod(axes)
    # every vertex on the (convex) ellipsoid: the polyhedron lies inside it, so its volume is below; flat
    # panels of edge h miss O(h^2 / R^2) of it, measured 1.6 % at 2000 panels
    assert 0.97 * exact < hull.volume < exact
    r = np.sum((hull.vertices / np.array(axes)) ** 2, axis=1)
    np.testing.assert_allclose(r, 1.0, atol=1e-12)
    # the three mirror planes of the ellipsoid hold for the mesh (vertex set mapped onto itself)
    for k in range(3):
        mirrored = hull.vertices.copy()
        mirrored[:, k] *= -1
        a = np.unique(np.round(hull.vertices, 10), axis=0)
        b = np.unique(np.round(mirrored, 10), axis=0)
        np.testing.assert_array_equal(a, b)


def test_flat_oblate_ellipsoid_added_mass_against_lamb():
    axes = (1.0, 1.0, 0.05)
    hull = hulls.generate("ellipsoid", axes=axes, panels=1000)
    result = bem.added_mass(hull, rho=1025.0, symmetry="auto")
    m33 = result.tensor.matrix[5, 5]
    exact = lamb_ellipsoid(axes, 1025.0).matrix[5, 5]
    # the broadside mass of a near-disc converges as 1/N from above: measured +4.4 % at 592 panels,
    # +2.9 % at 1000, +1.7 % at 2000
    assert 0.0 < m33 / exact - 1.0 < 0.04


def test_slender_spheroid_with_too_few_panels_is_refused_with_the_count_that_works():
    with pytest.raises(MeshError, match=r"only 4 panels around the fullest section.*--panels 12000"):
        hulls.generate("spheroid", a=20.0, b=0.1, panels=3000)


def test_slender_spheroid_with_enough_panels_is_generated():
    hull = hulls.generate("spheroid", a=20.0, b=0.1, panels=12000)
    exact = 4.0 / 3.0 * math.pi * 20.0 * 0.1 * 0.1
    # 8 panels around the middle section enclose sin(pi/4) 8 / (2 pi) = 90 % of its area
    ring = math.sin(2 * math.pi / MIN_RING_PANELS) * MIN_RING_PANELS / (2 * math.pi)
    assert ring * exact < hull.volume < exact


def test_cli_flat_and_slender_hulls_give_no_traceback(capsys):
    code = main(["added-mass", "--hull", "spheroid", "--param", "a=20", "--param", "b=0.1"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and "this is a bug" not in err
    assert err.startswith("kbem: error: spheroid_20x0.1: 3000 panels") and "--panels 12000" in err
