"""The dense GMRES on a float64 and on a float32 matrix (bem.dense.GMRES_MATRIX_DTYPE). One table.

For each body, the dense system of its panels assembled twice (``assemble_direct`` with dtype
float64, then float32: the same entries stored rounded) and solved by the shipped GMRES
(``bem.dense.gmres_solve``, relative residual 1e-10, block-Jacobi where it is slow). Bodies: a
(3, 1, 0.5) ellipsoid mesh file of 20008 panels, the box-and-plate ROV of bench_estimate.py
fitted and flat-refined to 24000 panels (a CAD union: slow GMRES), and, where
``../shared/real-meshes`` (or ``KBEM_REAL_MESHES``) holds it, the saga AUV's union the same way.

Columns: panels, matrix GB (f64 / f32), assembly s (f64 / f32), GMRES products (f64 / f32), one
product's time s (median of 5 warm passes, f64 / f32), the solve s (f64 / f32), and the largest
difference of the two tensors over the largest entry (and over each diagonal term, the worst).

    python benchmarks/bench_matrix_precision.py          # the three bodies (~3 minutes on 2 cores)
    python benchmarks/bench_matrix_precision.py --quick  # a 5008-panel ellipsoid, seconds
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

from bem.dense import gmres_solve
from bem.operators import DenseOperator, assemble_direct, matmat6
from bem.problem import RadiationProblem, tensor_from_potentials

REAL_MESHES = os.environ.get("KBEM_REAL_MESHES", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                                               "shared", "real-meshes"))


def _ellipsoid(panels):
    import hulls

    h = hulls.ellipsoid((3.0, 1.0, 0.5), panels)
    return hulls.validate_hull(h.vertices, h.faces, name="ellipsoid_file")


def _fitted_and_refined(hull, panels):
    from hulls.adapt import fit_panels
    from hulls.refine import refine_flat

    return refine_flat(fit_panels(hull, panels // 16).hull, 2)


def cases(quick: bool):
    if quick:
        yield "ellipsoid (3, 1, 0.5) file", lambda: _ellipsoid(5000)
        return
    yield "ellipsoid (3, 1, 0.5) file", lambda: _ellipsoid(20000)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_estimate import box_and_plate_rov

    yield "box-and-plate ROV, fitted", lambda: _fitted_and_refined(box_and_plate_rov(), 24000)
    saga = os.path.join(REAL_MESHES, "saga.stl")
    if os.path.exists(saga):
        import hulls

        yield "saga AUV union, fitted", lambda: _fitted_and_refined(hulls.load_hull(saga), 24000)


def _product_time(matrix, x) -> float:
    matmat6(matrix, x)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        matmat6(matrix, x)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run(label, make) -> dict:
    hull = make()
    problem = RadiationProblem.build(hull.vertices, hull.faces)
    n = problem.n_panels
    out = {"body": label, "panels": n}
    tensors = {}
    x = np.random.default_rng(0).standard_normal((n, 6))
    for dtype in (np.float64, np.float32):
        key = np.dtype(dtype).name
        t0 = time.perf_counter()
        matrix, rhs = assemble_direct(problem.panels, problem.neumann, dtype=dtype)
        out[f"assembly_{key}"] = time.perf_counter() - t0
        out[f"gb_{key}"] = matrix.nbytes / 1e9
        out[f"product_{key}"] = _product_time(matrix, x)
        op = DenseOperator(matrix, rhs)
        t0 = time.perf_counter()
        phi, products, _ = gmres_solve(op, rhs, problem.panels.centroids)
        out[f"solve_{key}"] = time.perf_counter() - t0
        out[f"products_{key}"] = products
        tensors[key] = tensor_from_potentials(phi, problem.neumann, problem.panels.areas, 1025.0)
        del op, matrix
    t64, t32 = tensors["float64"], tensors["float32"]
    out["tensor_diff"] = float(np.abs(t32 - t64).max() / np.abs(t64).max())
    out["diag_diff"] = float(np.max(np.abs(np.diag(t32) / np.diag(t64) - 1.0)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a 5008-panel ellipsoid only")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    run("warm-up", lambda: _ellipsoid(2000 if not args.quick else 1600))  # compiles both kernels (cached)
    print(f"{'body':28} {'panels':>7} {'GB f64/f32':>12} {'assembly s':>13} {'products':>9} {'product s':>13} "
          f"{'solve s':>13} {'tensor diff':>11} {'diag diff':>9}")
    print("-" * 123)
    for label, make in cases(args.quick):
        r = run(label, make)
        print(f"{r['body']:28} {r['panels']:>7} {r['gb_float64']:5.2f}/{r['gb_float32']:<5.2f}  "
              f"{r['assembly_float64']:6.2f}/{r['assembly_float32']:<6.2f} {r['products_float64']:>4}/{r['products_float32']:<4} "
              f"{r['product_float64']:6.3f}/{r['product_float32']:<6.3f} {r['solve_float64']:6.2f}/{r['solve_float32']:<6.2f} "
              f"{r['tensor_diff']:11.1e} {r['diag_diff']:9.1e}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
