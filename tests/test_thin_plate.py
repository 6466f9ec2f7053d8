"""Issue 13, "done when": a thin plate's heave converges once panels are smaller than its thickness.

A closed square plate 1 x 1 x t, t = 0.05 m (hulls.sheets.thicken of a 4 x 4 sheet: square-cut
rim, every mirror of the plate kept panel by panel), solved by the closed-body BEM on nested
flat refinements (hulls.refine.refine_flat: the polyhedron unchanged), panel size h = 0.25 m
(5 t) down to 0.03125 m (0.6 t). Measured M33: 562.0, 519.6, 508.1, 504.1 kg (128 to 8192
panels); the differences shrink by 3.7 and 2.9 (order 0.76 in 1/N: a sharp edge, slower than
a smooth body's 1), and the Richardson limit with that measured order is 502.0 kg.

The reference is that Richardson value; it is checked against physics it does not share:
* the zero-thickness plate (bem.thin_sheet, a different method; its value 454.9 kg agrees with
  DNV-RP-H103's 0.579 rho pi/4 a^3 = 454.7 kg) is below it: by Schiffer & Szego (1949) the
  virtual mass M + rho V grows with the body, and the box contains its mid-surface;
* the thickness correction (limit / sheet - 1, measured +10 %) is of the order of the 2D one
  of a square-cut strip (DNV-RP-H103 table A-1, rectangle a/b = 10, i.e. t/w = 0.1: C_A = 1.14;
  about +7 % at t/w = 0.05): asserted between 1/2 and 3 times that.
Tolerances: the panels-larger-than-5t level is 12 % above the limit (asserted > 8 %); the
level below t is 0.43 % above it (asserted < 1 %, the size of the last difference, 0.8 %).
"""

import numpy as np
import pytest

import bem.dense
from bem import added_mass
from bem.thin_sheet import thin_sheet_added_mass
from bem.thresholds import DIRECT_MAX_PANELS
from hulls.refine import refine_flat
from hulls.sheets import disk_sheet, rectangle_sheet, thicken

RHO = 1000.0
T = 0.05


@pytest.fixture(scope="module")
def ladder():
    plate = thicken(rectangle_sheet(1.0, 1.0, 4), T)
    levels = [refine_flat(plate, k) for k in range(4)]
    sizes = [0.25 / 2**k for k in range(4)]  # longest in-plane panel leg, m
    heave = np.array([added_mass(h, RHO).matrix[5, 5] for h in levels])
    return plate, sizes, heave


def test_a_thin_plates_heave_converges_once_panels_are_smaller_than_its_thickness(ladder):
    plate, sizes, heave = ladder
    assert sizes[0] == 5 * T and sizes[-1] < T
    d = np.diff(heave)
    assert np.all(d < 0)  # from above, monotone
    ratios = d[:-1] / d[1:]
    assert np.all(ratios > 2.5)  # every level at least 2.5x closer than the previous one
    order = np.log(ratios[-1]) / np.log(4.0)
    assert 0.5 < order < 1.0  # a sharp edge: below the smooth-body order 1, above the plate-rim 1/2
    limit = heave[-1] + d[-1] / (ratios[-1] - 1.0)
    error = heave / limit - 1.0
    assert error[0] > 0.08  # panels 5 t: far off
    assert 0 < error[-1] < 0.01  # panels 0.6 t: converged to 1 %
    # the reference against independent physics: the zero-thickness plate (Richardson of 8/16
    # cells per side, first order as measured on the disk) is below it (Schiffer & Szego) ...
    sheet = 2 * thin_sheet_added_mass(rectangle_sheet(1.0, 1.0, 16), RHO).matrix[5, 5] \
        - thin_sheet_added_mass(rectangle_sheet(1.0, 1.0, 8), RHO).matrix[5, 5]
    assert limit + RHO * plate.volume > sheet
    # ... by a thickness correction of the order of a square-cut strip's (+7 % at t/w = 0.05)
    assert 0.035 < limit / sheet - 1.0 < 0.21


def test_method_auto_solves_a_thin_plate_where_gmres_stalls(monkeypatch):
    # on a fitted mesh of a 1e-4 m disk (4800 panels, without symmetry) GMRES stalled at a residual
    # 1.2e-9 after 600 products and kbem stopped with an error blaming the mesh; method "auto" now
    # solves the same matrix by LU (forced here with a 5-product GMRES on a 1526-panel disk 1e-4 m thick)
    plate = thicken(disk_sheet(0.5, 10), 1e-4)
    assert plate.n_panels > DIRECT_MAX_PANELS
    monkeypatch.setattr(bem.dense, "GMRES_MAX_PRODUCTS", 5)
    result = added_mass(plate, RHO, symmetry=None)
    assert result.method == "direct after gmres"
    direct = added_mass(plate, RHO, method="direct", symmetry=None)
    np.testing.assert_allclose(result.matrix, direct.matrix, rtol=1e-12, atol=1e-12 * np.abs(direct.matrix).max())
