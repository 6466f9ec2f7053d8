"""Plane boundaries and several bodies: what a boundary costs, the sweep's time per position, accuracy.

    python benchmarks/bench_boundaries.py            # sphere 1184 / 4736 panels, ellipsoid 5008
    python benchmarks/bench_boundaries.py --quick    # 1184 panels only (CI smoke run)

Rows (warm: numba compiled first on a small mesh; best of --repeat):

* "unbounded dense": bem.added_mass(method="direct") of the hull alone, the dense LU baseline;
* "unbounded auto": the method auto picks (symmetric on these hulls);
* "seabed": one rigid plane (1 image: the image doubles the kernel work of the dense assembly);
* "seabed + surface": the channel of a seabed and the phi = 0 surface (an image series, --image-tol 1e-3);
* "sweep / position": kbem added-mass --sweep: the hull's own rows once ("sweep, the hull once": folded on
  the symmetry the plane keeps, or dense where none is kept), then each position's images and solve;
* "two bodies": bem.multibody, the sphere and a copy beside it (12 x 12, twice the panels).

Since the symmetric solver takes images, "seabed" and the sweep are solved folded on the
symmetry the seabed keeps (C2v of a D2h hull; the method is printed). A second table
compares, for a D2h ellipsoid (3, 1, 0.5) of about 6000 panels (--quick: 1000) above a
seabed at 1.5 half-heights: the unbounded symmetric solve (D2h, order 8), the bounded
symmetric solve (C2v, order 4, one image: (1 + 1) N^2 / 4 kernel evaluations against N^2 / 8)
and the bounded dense solves (dense GMRES, dense LU: 2 N^2 kernel evaluations), with the
speed-up over the bounded dense LU and the largest difference of the bounded tensors.

A third table: the image series of that ellipsoid between a seabed and a phi = 0 surface 2.25 m
apart (--quick: 400 panels, else 5000), truncated by the bounding-sphere estimate and by the
body's own far field (bem.boundaries.FarField; its time includes the hull's unbounded solve):
images, the stated estimate, time, and the largest change of M between the two (below the
far-field estimate).

A fourth table (`spheroid_wall_table`): a prolate (2, 1, 1) m and an oblate (1, 2, 2) m spheroid
beside a rigid wall, axis along and across it, at h / L = 1.5 ... 6 (L = 2 m): Delta M (bounded minus
unbounded BEM, Richardson over a nested pair of --quick 200/800, else 800/3200 panels) against
Korotkin's first approximation, the dipole-image law (kirchhoff.references.plane_dipole_correction),
their ratio, and the ratio to the law with the ellipsoid's next order h^-5 (kirchhoff.references.
ellipsoid_plane).

"err %" is the largest error of M_perp, M_par against the exact image solution
(kirchhoff.references.sphere_plane) at h = 1.5 a for the sphere rows, in percent; it is
the 1/N error of the panels, the same as the unbounded solve's (Richardson over a nested
pair removes it: tests/test_boundaries.py, 0.009 %).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

RHO = 1025.0


def best(fn, repeat):
    """(the shortest time of ``repeat`` runs of fn, s; that run's result)."""
    fastest, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        elapsed = time.perf_counter() - t0
        if elapsed < fastest:
            fastest, out = elapsed, result
    return fastest, out


def main(argv=None) -> int:
    import bem
    import hulls
    from bem.boundaries import added_mass_bounded, sweep_bounded
    from bem.multibody import added_mass_bodies
    from hulls.generators import refine_ellipsoid
    from kirchhoff.references import sphere_plane

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1184 panels only, one repeat")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs (default 3)")
    args = parser.parse_args(argv)
    repeat = 1 if args.quick else args.repeat

    small = hulls.generate("sphere", radius=1.0, panels=80)
    added_mass_bounded(small, "seabed:z=-1.5", rho=RHO)   # compile the kernels (cached on disk)
    coarse = hulls.generate("sphere", radius=1.0, panels=300)
    cases = [("sphere", refine_ellipsoid(coarse, (1.0, 1.0, 1.0)), 1.0)]
    if not args.quick:
        cases.append(("sphere", refine_ellipsoid(coarse, (1.0, 1.0, 1.0), levels=2), 1.0))
        cases.append(("ellipsoid 3,1,0.5", hulls.generate("ellipsoid", axes=(3.0, 1.0, 0.5), panels=5000), 0.5))

    print(f"{'hull':18} {'panels':>6}  {'case':28} {'images':>6} {'time s':>8} {'x dense':>8} {'err %':>7}")
    for name, hull, half_height in cases:
        n = hull.n_panels
        h = 1.5 * half_height
        t_dense, _ = best(lambda hull=hull: bem.added_mass(hull, rho=RHO, method="direct"), repeat)
        t_auto, auto = best(lambda hull=hull: bem.added_mass(hull, rho=RHO, symmetry="auto"), repeat)
        rows = [("unbounded dense", 0, t_dense, None), (f"unbounded auto ({auto.method})", 0, t_auto, None)]
        t_sea, sea = best(lambda hull=hull, h=h: added_mass_bounded(hull, f"seabed:z={-h}", rho=RHO), repeat)
        err = None
        if name == "sphere":
            ex = sphere_plane(1.0, h, "rigid", RHO)
            M = sea.tensor.M
            err = 100 * max(abs(M[2, 2] / ex.perpendicular - 1), abs(M[0, 0] / ex.parallel - 1))
        rows.append((f"seabed ({sea.result.method.split(' ')[0]})", len(sea.boundary.images), t_sea, err))
        t_ch, ch = best(lambda hull=hull, h=h: added_mass_bounded(hull, [f"seabed:z={-h}", f"surface:z={2 * h}"], rho=RHO),
                        repeat)
        rows.append(("seabed + surface", len(ch.boundary.images), t_ch, None))
        k = 4 if args.quick else 12
        _, sw = best(lambda hull=hull, h=h, k=k: sweep_bounded(hull, f"seabed:z={-h}..{-4 * h}:{k}", rho=RHO), 1)
        rows.append((f"sweep / position ({k})", 1, float(np.mean(sw.time_per_position_s)), None))
        rows.append(("sweep, the hull once", 0, sw.time_base_s, None))
        copy = (hull.vertices + np.array([0.0, 3.0 * half_height * 2, 0.0]), hull.faces)
        t_two, _ = best(lambda hull=hull, copy=copy: added_mass_bodies([hull, copy], rho=RHO), repeat)
        rows.append(("two bodies (12 x 12)", 0, t_two, None))
        for case, images, t, e in rows:
            print(f"{name:18} {n:6d}  {case:28} {images:6d} {t:8.3f} {t / t_dense:8.2f} "
                  f"{'' if e is None else f'{e:7.3f}'}")
    symmetric_table(1000 if args.quick else 6000, repeat)
    truncation_table(400 if args.quick else 5000, repeat)
    spheroid_wall_table(200 if args.quick else 800, (2.0, 6.0) if args.quick else (1.5, 2.0, 3.0, 4.0, 6.0))
    return 0


def spheroid_wall_table(coarse_panels: int, h_over_L) -> None:
    """Delta M of a spheroid beside a rigid wall: the BEM against the dipole-image law and its next order.

    Delta M (kg) is the bounded minus the unbounded BEM tensor of the same mesh, Richardson-extrapolated in
    1/N over a nested pair (``coarse_panels`` and 4x); "e %" its 1/N error measured from the pair (the fine
    mesh's); "BEM/dipole" the ratio to plane_dipole_correction with Lamb's exact unbounded tensor,
    "BEM/h^-5" to the law with the next order (ellipsoid_plane.total).
    """
    import bem
    import hulls
    from bem.boundaries import parse_plane, sweep_bounded
    from hulls.generators import refine_ellipsoid
    from kirchhoff.references import ellipsoid_plane

    spheroids = {"prolate 2,1,1": (2.0, 1.0, 1.0), "oblate 1,2,2": (1.0, 2.0, 2.0)}
    orientations = {"axis along wall": ("z", ("along axis", "across axis", "normal")),
                    "axis across wall": ("x", ("normal (axis)", "along wall", None))}
    print()
    print(f"spheroid beside a rigid wall, Richardson over {coarse_panels}/{4 * coarse_panels} panels "
          "(bounded minus unbounded BEM), against the dipole-image law (Korotkin 4.2.7)")
    print(f"{'spheroid':14} {'orientation':17} {'mode':13} {'h/L':>4} {'dM BEM kg':>11} {'dM dipole kg':>12} "
          f"{'BEM/dipole':>10} {'BEM/h^-5':>9} {'e %':>5}")
    for sname, axes in spheroids.items():
        L = max(axes)
        coarse = hulls.generate("spheroid", a=axes[0], b=axes[1], panels=coarse_panels)
        meshes = (coarse, refine_ellipsoid(coarse, axes))
        for oname, (axis, modes) in orientations.items():
            planes = [parse_plane(f"wall:{axis}={-h * L}") for h in h_over_L]
            dM = []
            for mesh in meshes:
                unbounded = bem.added_mass(mesh, rho=RHO).tensor.M
                sw = sweep_bounded(mesh, planes, rho=RHO)
                dM.append(np.diagonal(sw.matrices[:, 3:, 3:] - unbounded, axis1=1, axis2=2))
            nc, nf = meshes[0].n_panels, meshes[1].n_panels
            rich = (nf * dM[1] - nc * dM[0]) / (nf - nc)
            normal = np.eye(3)["xyz".index(axis)]
            for k, h in enumerate(h_over_L):
                ref = ellipsoid_plane(axes, normal, h * L, "rigid", RHO)
                dip, two = np.diag(ref.leading), np.diag(ref.total)
                for j, mode in enumerate(modes):
                    if mode is None:
                        continue
                    i = "xyz".index(axis) if mode.startswith("normal") else j if axis == "z" else 1
                    e = abs(dM[1][k, i] - dM[0][k, i]) / 3.0 / abs(dip[i])
                    print(f"{sname:14} {oname:17} {mode:13} {h:4.1f} {rich[k, i]:11.4g} {dip[i]:12.4g} "
                          f"{rich[k, i] / dip[i]:10.4f} {rich[k, i] / two[i]:9.4f} {100 * e:5.2f}")


def truncation_table(panels: int, repeat: int) -> None:
    """The image series of a slender body between close planes: the bounding-sphere estimate against the
    body's own far field (bem.boundaries.FarField), images, time and the change of M between the two."""
    import hulls
    from bem.boundaries import FarField, added_mass_bounded, boundary_for

    hull = hulls.generate("ellipsoid", axes=(3.0, 1.0, 0.5), panels=panels)
    planes = ["seabed:z=-0.75", "surface:z=1.5"]   # a gap of 2.25 m, 1.5 half-heights from the seabed
    t_far, far = best(lambda: FarField.of_mesh(hull.vertices, hull.faces), repeat)
    rows = {}
    for case, boundary in (("bounding sphere", boundary_for(planes, hull.vertices)),
                           ("far field", boundary_for(planes, hull.vertices, far_field=far))):
        t, out = best(lambda boundary=boundary: added_mass_bounded(hull, boundary, rho=RHO), repeat)
        rows[case] = (boundary, t, out)
    m_ref = RHO * np.abs(far.added_volume).max()
    M_sphere = rows["bounding sphere"][2].tensor.M
    print()
    print(f"ellipsoid 3,1,0.5, {hull.n_panels} panels, {' + '.join(planes)} (gap 2.25 m), --image-tol 1e-3 "
          f"(warm, best of {repeat}); far field: c = {far.coefficient:.3g} m^3 against 3 R^3 = 81 m^3, "
          f"its unbounded solve {t_far:.2f} s")
    print(f"{'estimate':16} {'images':>6} {'estimate':>9} {'time s':>8} {'method':28} {'|dM|/M':>8}")
    for case, (boundary, t, out) in rows.items():
        extra = t_far if case == "far field" else 0.0
        change = np.abs(out.tensor.M - M_sphere).max() / m_ref
        print(f"{case:16} {len(boundary.images):6d} {boundary.truncation_estimate:9.2e} {t + extra:8.2f} "
              f"{out.result.method:28} {change:8.1e}")


def symmetric_table(panels: int, repeat: int) -> None:
    """The cost of a seabed for the symmetric solver: unbounded and bounded, folded and dense.

    "speed-up" is over the dense LU of the same fluid (unbounded or bounded), "diff" the
    largest difference of the raw tensor from that dense LU's, relative to its largest entry.
    """
    import bem
    import hulls
    from bem.boundaries import added_mass_bounded

    hull = hulls.generate("ellipsoid", axes=(3.0, 1.0, 0.5), panels=panels)
    seabed = "seabed:z=-0.75"
    runs = [
        ("unbounded dense LU", lambda: bem.added_mass(hull, rho=RHO, method="direct", symmetry=None)),
        ("unbounded symmetric", lambda: bem.added_mass(hull, rho=RHO, method="symmetric", symmetry="none")),
        ("seabed dense LU", lambda: added_mass_bounded(hull, seabed, rho=RHO, method="direct").result),
        ("seabed dense GMRES", lambda: added_mass_bounded(hull, seabed, rho=RHO, method="gmres").result),
        ("seabed symmetric", lambda: added_mass_bounded(hull, seabed, rho=RHO, method="symmetric").result),
    ]
    results = {case: best(fn, repeat) for case, fn in runs}
    print()
    print(f"D2h ellipsoid 3,1,0.5, {hull.n_panels} panels, {seabed} (warm, best of {repeat})")
    print(f"{'case':22} {'method':28} {'assembly s':>10} {'solve s':>8} {'total s':>8} {'speed-up':>8} {'diff':>8}")
    for case, (t, r) in results.items():
        t_ref, ref = results["seabed dense LU" if case.startswith("seabed") else "unbounded dense LU"]
        diff = np.abs(r.raw_matrix - ref.raw_matrix).max() / np.abs(ref.raw_matrix).max()
        d = r.diagnostics
        print(f"{case:22} {r.method:28} {d.time_assembly_s:10.3f} {d.time_solve_s:8.3f} {t:8.3f} {t_ref / t:8.2f} "
              f"{diff:8.1e}")


if __name__ == "__main__":
    raise SystemExit(main())
