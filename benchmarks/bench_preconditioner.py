"""The dense GMRES with and without its block-Jacobi switch (bem.dense.gmres_solve). One table.

For each body, the dense system of its panels (one assembly), solved twice to the GMRES tolerance
(relative residual 1e-10, six columns): plain GMRES (``gmres_solve`` without the centroids, the
solver before the switch) and the shipped one (from ``PRECONDITION_MIN_PANELS`` panels: plain for
``SLOW_AFTER[0]`` products, then block-Jacobi on clusters of at most ``block_size(N)`` panels if a
residual is still above ``SLOW_AFTER[1]``; the same as plain below). Bodies: generated smooth hulls (sphere, (3, 1, 0.5) ellipsoid, Myring hull), flat
refinements of a cube, a 1 x 1 x 0.02 m plate and the box-and-plate ROV of bench_estimate.py, and,
where ``../shared/real-meshes`` (or ``KBEM_REAL_MESHES``) holds them, the RexROV, saga and WHOI
glider unions flat-refined (their files as published, repaired and united as kbem does).

Columns: panels, GMRES products (matrix passes) plain and shipped, their solve times (warm; the
blocks' construction included in the shipped one), whether the blocks were built, and the largest
difference of the two solutions relative to the largest potential (both have residual 1e-10).

    python benchmarks/bench_preconditioner.py          # every case (~2 minutes on 2 cores)
    python benchmarks/bench_preconditioner.py --quick  # the sphere and the plate, seconds
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

import bem.dense as dense
from bem.operators import DenseOperator
from bem.panels import Panels, neumann_data

REAL_MESHES = os.environ.get("KBEM_REAL_MESHES", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                                               "shared", "real-meshes"))


def _box(extents, offset=(0.0, 0.0, 0.0)):
    import trimesh

    m = trimesh.creation.box(extents)
    m.apply_translation(offset)
    return m


def _flat(hull, panels):
    from hulls.refine import refine_flat

    while hull.n_panels * 4 <= panels:
        hull = refine_flat(hull)
    return hull


def cases(quick: bool):
    import trimesh

    import hulls
    from hulls import validate_hull

    yield "sphere", lambda: hulls.sphere(1.0, 3000)
    yield "plate 1 x 1 x 0.02", lambda: _flat(validate_hull(*_mesh(_box((1.0, 1.0, 0.02))), name="plate"), 3072)
    if quick:
        return
    yield "ellipsoid (3, 1, 0.5)", lambda: hulls.ellipsoid((3.0, 1.0, 0.5), 5000)
    yield "ellipsoid (3, 1, 0.5)", lambda: hulls.ellipsoid((3.0, 1.0, 0.5), 20000)
    yield "Myring hull", lambda: hulls.myring(panels=4000)
    yield "cube", lambda: _flat(validate_hull(*_mesh(_box((1.0, 1.0, 1.0))), name="cube"), 3072)
    rov = trimesh.boolean.union([_box((1.2, 0.8, 0.6)), _box((1.6, 1.2, 0.03), (0.0, 0.0, -0.3))], engine="manifold")
    yield "box-and-plate ROV", lambda: _flat(validate_hull(*_mesh(rov), name="rov"), 8000)
    yield "box-and-plate ROV", lambda: _flat(validate_hull(*_mesh(rov), name="rov"), 30000)
    for name, panels in (("rexrov_RexROV_no_props.stl", 6000), ("rexrov_RexROV_no_props.stl", 22000),
                         ("saga.stl", 9000), ("whoi_glider_collision.dae", 6000),
                         ("whoi_glider_collision.dae", 14000)):
        path = os.path.join(REAL_MESHES, name)
        if os.path.exists(path):
            yield name.split("_")[0].split(".")[0], (lambda path=path, panels=panels:
                                                     _flat(hulls.load_hull(path, repair=True), panels))


def _mesh(m):
    return np.asarray(m.vertices), np.asarray(m.faces)


def run(hull):
    p = Panels.from_mesh(hull.vertices, hull.faces)
    op = DenseOperator.assemble(p, neumann_data(p.centroids, p.normals, np.zeros(3)))
    built = []
    original = dense.BlockJacobi.of_dense

    def counting(*args, **kwargs):
        built.append(True)
        return original(*args, **kwargs)

    t0 = time.perf_counter()
    x_plain, n_plain, _ = dense.gmres_solve(op, op.rhs)
    t1 = time.perf_counter()
    dense.BlockJacobi.of_dense = counting
    try:
        x, n, residual = dense.gmres_solve(op, op.rhs, p.centroids)
    finally:
        dense.BlockJacobi.of_dense = original
    t2 = time.perf_counter()
    diff = float(np.abs(x - x_plain).max() / np.abs(x_plain).max())
    return p.n_panels, n_plain, n, t1 - t0, t2 - t1, bool(built), diff, residual


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the sphere and the plate only")
    args = ap.parse_args()
    warnings.simplefilter("ignore")

    for _, make in cases(quick=True):  # compile or load the kernels (the blocks' too): not in the figures
        run(make())
    print(f"GMRES to {dense.GMRES_RTOL:g}, six columns; from {dense.PRECONDITION_MIN_PANELS} panels, switch after "
          f"{dense.SLOW_AFTER[0]} products if a residual > {dense.SLOW_AFTER[1]:g}; blocks of <= N/16 panels, 256 to "
          f"{dense.BLOCK_SIZE}; times in s (warm)")
    head = f"{'body':24s} {'panels':>7s} {'plain':>6s} {'now':>5s} {'plain s':>8s} {'now s':>7s} {'blocks':>6s} {'|dx|':>8s}"
    print(head)
    print("-" * len(head))
    for name, make in cases(args.quick):
        n, n_plain, n_now, t_plain, t_now, built, diff, _ = run(make())
        print(f"{name:24s} {n:7d} {n_plain:6d} {n_now:5d} {t_plain:8.2f} {t_now:7.2f} {'yes' if built else 'no':>6s} "
              f"{diff:8.1e}")


if __name__ == "__main__":
    main()
