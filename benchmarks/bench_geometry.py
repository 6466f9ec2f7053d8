"""Which body a mesh file stands for: the flat polyhedron or the smooth surface its vertices sample.

The default ``--geometry`` of ``kbem added-mass`` on a mesh file is chosen from this table.
Each case is a mesh *file* (no generator behind it), solved by the default ladder of
:func:`bem.convergence.converged_added_mass` (tol 2 %, three levels) twice: ``geometry="flat"``
(nested flat splits: the polyhedron exactly) and ``geometry="smooth"`` (nested splits onto
the smooth surface the vertices sample, facets turning by more than 60 degrees kept sharp).

* round hulls whose body is known (Lamb's ellipsoids, meshed coarsely, vertices on the body):
  the true error of each choice against the exact tensor;
* faceted bodies (a cube, a box-and-plate ROV): every edge is a crease, so both choices
  should solve the same polyhedron; the column "smooth - flat" shows they do;
* a cylinder of 16 facets and the real LAUV collision mesh (if ``KBEM_REAL_MESHES`` or
  ../shared/real-meshes has it): round bodies meshed at 22.5 degrees between facets, where the
  mesh alone cannot say whether the facets are real.

Columns: case, geometry, the ladder's panels, volume of the finest level against the mesh's (%),
the worst relative error estimate (%), the worst true error against the exact tensor (%, round
hulls only), the largest relative difference between the two choices' tensors (%), time (s).

    python benchmarks/bench_geometry.py           # every case (~2 minutes on 2 cores)
    python benchmarks/bench_geometry.py --quick   # the 320-facet sphere and the cube, up to 1500 panels
"""

from __future__ import annotations

import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_estimate import REAL_MESHES, RHO, _box, _hull_of, box_and_plate_rov  # noqa: E402


QUICK = ("sphere 320", "cube")


def cases():
    import trimesh

    import hulls
    from hulls.mesh import Hull
    from kirchhoff.lamb import lamb_ellipsoid

    def as_file(h, name):  # the vertices and faces only, as a mesh file gives them
        return Hull(np.array(h.vertices), np.array(h.faces), name=name)

    for axes, n in (((1.0, 1.0, 1.0), 320), ((3.0, 1.0, 0.5), 320), ((3.0, 1.0, 0.5), 1280), ((6.0, 1.0, 1.0), 1280)):
        name = "sphere" if axes == (1.0, 1.0, 1.0) else "ellipsoid_" + "x".join(f"{a:g}" for a in axes)
        yield (f"{name} {n}", as_file(hulls.ellipsoid(axes, n), name), np.diag(lamb_ellipsoid(axes, rho=RHO).matrix))
    yield "cube", _hull_of(_box((1.0, 1.0, 1.0)), "cube"), None
    yield "box_and_plate_rov", box_and_plate_rov(), None
    cyl = trimesh.creation.cylinder(radius=0.5, height=3.0, sections=16)
    yield "cylinder 16 facets", _hull_of(cyl, "cylinder16"), None
    lauv = os.path.join(REAL_MESHES, "lauv_body.stl")
    if os.path.exists(lauv):
        yield "lauv_body.stl", hulls.load_hull(lauv), None


def main(argv=None) -> int:
    import argparse

    import bem
    import hulls
    from bem.convergence import converged_added_mass, relative_to_blocks

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="two cases, levels up to 1500 panels (a smoke run)")
    ap.add_argument("--max-panels", type=int, default=20480, help="largest level (default 20480)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    bem.added_mass(hulls.sphere(1.0, 200), symmetry=None)  # numba kernels loaded from the cache
    max_panels = 1500 if args.quick else args.max_panels
    head = (f"{'case':<22} {'geometry':<8} {'levels':<20} {'volume %':>9} {'estimate %':>11} {'true %':>8} "
            f"{'smooth-flat %':>14} {'time s':>7}")
    print(head)
    print("-" * len(head))
    for name, hull, exact in cases():
        if args.quick and name not in QUICK:
            continue
        out = {}
        for geometry in ("flat", "smooth"):
            t0 = time.perf_counter()
            conv = converged_added_mass(hull, geometry=geometry, max_panels=max(max_panels, hull.n_panels), rho=RHO)
            out[geometry] = (conv, time.perf_counter() - t0)
        diff = relative_to_blocks(out["flat"][0].matrix, np.diag(np.abs(out["smooth"][0].matrix - out["flat"][0].matrix)),
                                  RHO)
        for geometry, (conv, dt) in out.items():
            terms = conv.significant
            vol = 100.0 * (conv.finest.hull.volume / hull.volume - 1.0)
            true = "-" if exact is None else \
                f"{100 * np.max(relative_to_blocks(conv.matrix, np.diag(np.abs(np.diag(conv.matrix) - exact)), RHO)[terms]):.3f}"
            levels = "->".join(str(lv.panels) for lv in conv.levels)
            print(f"{name:<22} {geometry:<8} {levels:<20} {vol:>9.3f} {100 * conv.max_relative_error:>11.3f} {true:>8} "
                  f"{100 * np.max(diff[terms]):>14.3f} {dt:>7.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
