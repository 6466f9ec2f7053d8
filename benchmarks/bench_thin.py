"""Thin parts: the zero-thickness sheet (bem.thin_sheet) against the closed-body BEM on thin plates.

Tables (errors in %, wall time in s with a warm numba cache, 2 shared cores):

1. the disk of radius 0.5 m as a thin sheet (hulls.sheets.disk_sheet, uniform and cosine
   rings) against the exact disk (M33 = 8/3 rho a^3, J11 = 16/45 rho a^5: Lamb, Hydrodynamics
   section 108; Korotkin 2009), with the observed order in the panel size between successive
   rows and the Richardson value 2 A(h/2) - A(h) of the uniform rings;
2. the square plate 1 x 1 as a thin sheet against DNV-RP-H103's C_A = 0.579 (three digits);
3. the closed disk of radius 0.5 m and thickness t (trimesh's cylinder, 64 sections, flat
   refinements) by the closed-body BEM against the exact disk: off by tens of percent while
   the panels are much larger than t;
4. the closed square plate 1 x 1 x 0.05 (hulls.sheets.thicken, nested flat refinements) by the
   closed-body BEM: the panel size against t, the heave term, its change, and its distance to
   the Richardson limit with the measured order (the reference of tests/test_thin_plate.py).

    python benchmarks/bench_thin.py           # everything (~2 minutes)
    python benchmarks/bench_thin.py --quick   # small sizes only (CI smoke run)
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import trimesh

from bem import added_mass
from bem.thin_sheet import thin_sheet_added_mass
from hulls import validate_hull
from hulls.refine import refine_flat
from hulls.sheets import disk_sheet, rectangle_sheet, thicken

RHO = 1000.0
A = 0.5
M33, J11 = 8.0 / 3.0 * RHO * A**3, 16.0 / 45.0 * RHO * A**5


def _timed(f, *args, **kwargs):
    t = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - t


def disk_table(rings_list) -> None:
    print("1. disk r = 0.5 m as a zero-thickness sheet, against the exact disk (Lamb section 108)")
    print(f"  {'grading':8} {'rings':>5} {'panels':>6} {'M33 err':>8} {'J11 err':>8} {'order':>6} "
          f"{'Rich M33':>8} {'Rich J11':>8} {'time':>6}")
    for grading in ("uniform", "cosine"):
        previous = None
        for rings in rings_list:
            sheet = disk_sheet(A, rings, grading)
            result, t = _timed(thin_sheet_added_mass, sheet, RHO)
            m, j = result.matrix[5, 5], result.matrix[0, 0]
            err = np.array([m / M33 - 1, j / J11 - 1])
            order = rich = "-"
            if previous is not None:
                r0 = previous[0]
                order = f"{np.log(previous[1][0] / err[0]) / np.log(rings / r0):.2f}"
                r = (rings * np.array([m, j]) - r0 * previous[2]) / (rings - r0)
                rich = f"{100 * (r[0] / M33 - 1):+7.2f}% {100 * (r[1] / J11 - 1):+7.2f}%"
            print(f"  {grading:8} {rings:5d} {sheet.n_panels:6d} {100 * err[0]:+7.2f}% {100 * err[1]:+7.2f}% "
                  f"{order:>6} {rich:>17} {t:6.2f}")
            previous = (rings, err, np.array([m, j]))
    print("  order: of the M33 error in the ring spacing h, from the row above (1 = first order); "
          "Rich: Richardson at first order in h with the row above, (n A_n - m A_m) / (n - m)")


def square_table(cells_list) -> None:
    reference = 0.579 * np.pi / 4 * RHO
    print()
    print(f"2. square plate 1 x 1 m as a zero-thickness sheet, against DNV-RP-H103 C_A = 0.579: {reference:.2f} kg")
    print(f"  {'cells':>5} {'panels':>6} {'M33 kg':>9} {'err':>8} {'Rich err':>8} {'time':>6}")
    previous = None
    for n in cells_list:
        result, t = _timed(thin_sheet_added_mass, rectangle_sheet(1.0, 1.0, n), RHO)
        m = result.matrix[5, 5]
        rich = f"{100 * ((2 * m - previous) / reference - 1):+7.3f}%" if previous is not None else "-"
        print(f"  {n:5d} {result.panels:6d} {m:9.2f} {100 * (m / reference - 1):+7.2f}% {rich:>8} {t:6.2f}")
        previous = m


def closed_disk_table(thicknesses, levels) -> None:
    print()
    print("3. closed disk r = 0.5 m, thickness t (64 sections), closed-body BEM against the exact (zero-thickness) disk")
    print(f"  {'t m':>7} {'panels':>6} {'panel/t':>8} {'M33 err':>8} {'J11 err':>8} {'time':>6}")
    for t in thicknesses:
        mesh = trimesh.creation.cylinder(radius=A, height=t, sections=64)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            hull = validate_hull(mesh.vertices, mesh.faces, name="disk")
        for k in levels:
            h = refine_flat(hull, k)
            tri = h.vertices[h.faces]
            longest = np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2).max()
            result, dt = _timed(added_mass, h, RHO)
            print(f"  {t:7.1e} {h.n_panels:6d} {longest / t:8.3g} {100 * (result.matrix[5, 5] / M33 - 1):+7.2f}% "
                  f"{100 * (result.matrix[0, 0] / J11 - 1):+7.2f}% {dt:6.2f}")


def closed_plate_table(levels) -> None:
    t = 0.05
    plate = thicken(rectangle_sheet(1.0, 1.0, 4), t)
    print()
    print(f"4. closed square plate 1 x 1 x {t} m (square-cut rim), closed-body BEM, nested flat refinements")
    rows = []
    for k in range(levels):
        h = refine_flat(plate, k)
        result, dt = _timed(added_mass, h, RHO)
        rows.append((h.n_panels, 0.25 / 2**k, result.matrix[5, 5], dt))
    heave = np.array([r[2] for r in rows])
    limit = order = None
    if len(rows) >= 3:
        d = np.diff(heave)
        ratio = d[-2] / d[-1]
        order = np.log(ratio) / np.log(4.0)
        limit = heave[-1] + d[-1] / (ratio - 1.0)
    print(f"  {'panels':>6} {'h m':>8} {'h/t':>5} {'M33 kg':>9} {'change':>8} {'vs limit':>8} {'time':>6}")
    for i, (n, h, m, dt) in enumerate(rows):
        change = f"{100 * (m / heave[i - 1] - 1):+7.2f}%" if i else "-"
        off = f"{100 * (m / limit - 1):+7.2f}%" if limit is not None else "-"
        print(f"  {n:6d} {h:8.4f} {h / t:5.2f} {m:9.2f} {change:>8} {off:>8} {dt:6.2f}")
    if limit is not None:
        sheet = 2 * thin_sheet_added_mass(rectangle_sheet(1.0, 1.0, 16), RHO).matrix[5, 5] \
            - thin_sheet_added_mass(rectangle_sheet(1.0, 1.0, 8), RHO).matrix[5, 5]
        print(f"  Richardson limit {limit:.2f} kg (order {order:.2f} in 1/N, last three levels); zero-thickness "
              f"plate {sheet:.2f} kg: thickness correction {100 * (limit / sheet - 1):+.1f} %")


def estimate_table(min_panels: int) -> None:
    from scipy.special import ellipe

    from bem.thin_sheet import thin_sheet_estimate
    from hulls.sheets import mid_surface, validate_sheet

    print()
    print(f"5. thin_sheet_estimate (coarse level >= {min_panels} panels, fine 4x) against known values")
    disk = disk_sheet(A, 6)
    ellipse = validate_sheet(disk_sheet(1.0, 6).vertices * np.array([1.0, 0.5, 1.0]), disk.faces)
    fan = trimesh.creation.cylinder(radius=A, height=1e-4, sections=64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fan_sheet = mid_surface(validate_hull(fan.vertices, fan.faces, name="closed disk")).sheet
    from kirchhoff.lamb import lamb_ellipsoid

    cases = [
        ("disk, 6 uniform rings", disk, {0: J11, 1: J11, 5: M33}),
        ("disk, 64-fan mid-surface", fan_sheet, {0: J11, 1: J11, 5: M33}),
        ("ellipse 2 x 1", ellipse, {k: v for k, v in zip((0, 1, 5), np.diag(
            lamb_ellipsoid((1.0, 0.5, 1e-6), RHO).matrix)[[0, 1, 5]])}),
        ("square 1 x 1 (DNV, 3 digits)", rectangle_sheet(1.0, 1.0, 4), {5: 0.579 * np.pi / 4 * RHO}),
    ]
    assert abs(cases[2][2][5] / (4 / 3 * np.pi * RHO * 0.25 / ellipe(0.75)) - 1) < 1e-5
    print(f"  {'sheet':30} {'panels':>11} {'term':>4} {'est %':>7} {'true %':>7} {'est/true':>8} {'time':>6}")
    for name, sheet, exact in cases:
        est, t = _timed(thin_sheet_estimate, sheet, RHO, min_panels=min_panels)
        d, e = np.diag(est.fine.matrix), np.diag(est.error_estimate)
        for k, value in exact.items():
            true = abs(d[k] - value) / value
            print(f"  {name:30} {est.coarse.panels:5d}/{est.fine.panels:5d} {('J1', 'J2', 'J3', 'M1', 'M2', 'M3')[k]:>4} "
                  f"{100 * e[k] / value:7.2f} {100 * true:7.2f} {e[k] / value / true:8.2f} {t:6.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="small sizes only (CI smoke run)")
    args = parser.parse_args()
    if args.quick:
        disk_table((4, 8))
        square_table((8, 16))
        closed_disk_table((1e-2,), (0, 1))
        closed_plate_table(3)
        estimate_table(60)
        return
    disk_table((4, 8, 12, 16, 24))
    square_table((8, 16, 32))
    closed_disk_table((1e-4, 1e-2), (0, 1, 2, 3))
    closed_plate_table(4)
    estimate_table(400)


if __name__ == "__main__":
    main()
