"""A body near a plane: the exact image solutions (kirchhoff.references), then the BEM with images.

Exact results for a sphere of radius a, centre at distance h from a plane:
the multipole solution of the sphere and its mirror image (kirchhoff.references.sphere_plane)
against Lamb's image-doublet series for motion along the normal (agree to 1e-15), and
against the leading terms +-3/8 (a/h)^3 (normal) and +-3/16 (a/h)^3 (along the plane).
"""

import numpy as np
import pytest

from kirchhoff.references import (
    ReferenceRangeError,
    sphere_plane,
    sphere_plane_normal_series,
)

RHO = 1025.0


@pytest.mark.parametrize("kind", ["rigid", "zero"])
@pytest.mark.parametrize("h", [1.05, 1.5, 2.0, 4.0])
def test_multipole_solution_equals_lambs_image_doublet_series(kind, h):
    a = 0.7
    exact = sphere_plane(a, h * a, kind, RHO)
    assert exact.perpendicular == pytest.approx(sphere_plane_normal_series(a, h * a, kind, RHO), rel=1e-13)
    assert exact.unbounded == pytest.approx(2.0 / 3.0 * np.pi * RHO * a**3, rel=1e-15)


@pytest.mark.parametrize("kind, sign", [("rigid", 1.0), ("zero", -1.0)])
def test_leading_image_terms(kind, sign):
    """M_perp/M_inf - 1 = +-3/8 (a/h)^3 (1 + O((a/h)^3)), M_par/M_inf - 1 = +-3/16 (a/h)^3 (1 + O((a/h)^3))."""
    a = 1.0
    for h in (4.0, 10.0, 20.0):
        r = sphere_plane(a, h, kind, RHO)
        eps = (a / h) ** 3
        assert (r.perpendicular / r.unbounded - 1.0) / (sign * 3.0 / 8.0 * eps) == pytest.approx(1.0, abs=2 * eps)
        assert (r.parallel / r.unbounded - 1.0) / (sign * 3.0 / 16.0 * eps) == pytest.approx(1.0, abs=2 * eps)


def test_image_effect_grows_monotonically_towards_the_plane():
    hs = np.array([1.1, 1.3, 1.5, 2.0, 3.0, 5.0])
    for kind, sign in (("rigid", 1.0), ("zero", -1.0)):
        perp = np.array([sphere_plane(1.0, h, kind, RHO).perpendicular for h in hs])
        par = np.array([sphere_plane(1.0, h, kind, RHO).parallel for h in hs])
        assert np.all(sign * np.diff(perp) < 0) and np.all(sign * np.diff(par) < 0)
        assert np.all(sign * (perp - par) > 0)   # the normal motion feels the plane more


def test_reference_range_errors():
    with pytest.raises(ReferenceRangeError, match="cuts the plane"):
        sphere_plane(1.0, 1.0)
    with pytest.raises(ReferenceRangeError, match="'rigid'.*'zero'"):
        sphere_plane(1.0, 2.0, kind="wall")
    with pytest.raises(ReferenceRangeError, match="positive finite length"):
        sphere_plane(-1.0, 2.0)
