"""The truncation of an image series (two parallel planes) by the body's own far field (bem.boundaries.FarField).

An image at distance L acts on the body through the interaction of two dipoles, rho W G(L) W / (4 pi) with
W = M / rho + V I; the estimate is the sum of that bound over the omitted images. Checked: the truncated
tensor differs from a series with ~7x more images by less than the stated estimate, on the slowest series
(a slender body between two rigid walls along its side: all images of one sign), on a body standing
between two walls (the near-field factor L / (L - 2h) of a long body seen end-on), and on a slender body
under a phi = 0 surface above a seabed (signs alternate); a slender body needs 4-6x fewer images than
the bounding-sphere estimate asks for, a sphere the same number (its dipole is its bounding sphere's).
"""

import numpy as np
import pytest

import hulls
from bem.boundaries import FarField, added_mass_bounded, boundary_for

RHO = 1000.0


def test_a_spheres_far_field_is_its_bounding_spheres():
    """For a sphere of radius a, W = (1/2 + 1) V I = 2 pi a^3 I, so c = (2 pi a^3)^2 / (2 pi (2/3) pi a^3) = 3 a^3."""
    a = 0.7
    V = 4.0 / 3.0 * np.pi * a**3
    assert FarField(0.5 * V * np.eye(3), V).coefficient == pytest.approx(3.0 * a**3, rel=1e-14)
    sphere = hulls.generate("sphere", radius=1.0, panels=300)
    channel = ["wall:y=-1.6", "wall:y=1.6"]
    far = FarField.of_mesh(sphere.vertices, sphere.faces)
    assert far.coefficient == pytest.approx(3.0, rel=0.05)   # M and V of the 296-panel polyhedron 2-3 % low: c 4 %
    assert len(boundary_for(channel, sphere.vertices, far_field=far).images) == \
        len(boundary_for(channel, sphere.vertices).images)


@pytest.mark.parametrize("axes, planes, fewer", [
    ((3.0, 0.5, 0.5), ["wall:y=-0.8", "wall:y=0.8"], 5),            # broadside between walls, one sign
    ((0.5, 0.5, 3.0), ["wall:z=-3.5", "wall:z=3.5"], 4),            # end-on: the images in line with the body
    ((3.0, 1.0, 0.5), ["seabed:z=-0.75", "surface:z=1.5"], 4),      # the README case: alternating signs
])
def test_the_far_field_estimate_bounds_the_truncation_and_cuts_the_series_sooner(axes, planes, fewer):
    hull = hulls.generate("ellipsoid", axes=axes, panels=300)
    far = FarField.of_mesh(hull.vertices, hull.faces)
    cut = boundary_for(planes, hull.vertices, 1e-3, far_field=far)
    long = boundary_for(planes, hull.vertices, 2e-5, far_field=far)
    sphere_estimate = boundary_for(planes, hull.vertices, 1e-3)
    assert len(cut.images) * fewer <= len(sphere_estimate.images)
    assert len(long.images) >= 6 * len(cut.images)
    M_cut = added_mass_bounded(hull, cut, rho=RHO).tensor.M
    M_long = added_mass_bounded(hull, long, rho=RHO).tensor.M
    change = np.abs(M_cut - M_long).max() / (RHO * np.abs(far.added_volume).max())
    # the long series is itself within its estimate (2e-5) of the infinite one
    assert change <= cut.truncation_estimate - long.truncation_estimate
    assert 0 < cut.truncation_estimate <= 1e-3
