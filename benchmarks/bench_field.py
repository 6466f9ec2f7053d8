"""Time and accuracy of the off-surface flow (bem.field) around a sphere.

Evaluates the fluid velocity at P field points around an icosphere of N panels (5120 by default,
icosphere subdivision 4) with the exact surface potential of a translating sphere, and prints:

* cold time (first call in this process: numba compile or cache load, plus the run) and warm time
  (best of 3) for one combined motion (k = 1 column) and for all six modes at once (k = 6);
* the velocity error against the exact dipole flow at r/a = 1.05, 1.2, 1.5, 3, 10, relative to the
  largest |u| at that distance.

Usage: python benchmarks/bench_field.py [--points 100000] [--subdivisions 4] [--quick]
(--quick: 2000 points around a 1280-panel sphere, for a CI smoke run).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--points", type=int, default=100_000, help="number of field points P")
    parser.add_argument("--subdivisions", type=int, default=4, help="icosphere subdivisions (4: 5120 panels)")
    parser.add_argument("--quick", action="store_true", help="2000 points, 3 subdivisions: a smoke run")
    args = parser.parse_args(argv)
    if args.quick:
        args.points, args.subdivisions = 2000, 3

    import trimesh

    t0 = time.perf_counter()
    from bem.field import field_velocity, neumann_data  # noqa: F401  (import time counts to cold)

    t_import = time.perf_counter() - t0
    mesh = trimesh.creation.icosphere(subdivisions=args.subdivisions, radius=1.0)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    n = len(f)
    c = v[f].mean(axis=1)
    U = np.array([0.3, -0.5, 0.8])
    unit = -0.5 * c / np.linalg.norm(c, axis=1)[:, None] ** 3  # exact unit translation potentials
    potentials = np.hstack([np.zeros((n, 3)), unit])
    nd = neumann_data(v, f)
    Omega = np.concatenate([np.zeros(3), U])
    phi, sigma = potentials @ Omega, nd @ Omega

    rng = np.random.default_rng(0)
    d = rng.normal(size=(args.points, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    radii = 1.05 + rng.exponential(1.0, size=args.points)  # dense near the hull, out to ~10 a
    x = d * radii[:, None]

    threads = os.environ.get("NUMBA_NUM_THREADS") or str(os.cpu_count())
    print(f"sphere: {n} panels, {args.points} field points (r/a from 1.05, mean {radii.mean():.2f}), "
          f"{threads} threads, import {t_import:.2f} s")
    t = time.perf_counter()
    field_velocity(v, f, phi, sigma, x)
    cold = time.perf_counter() - t
    warm = []
    for _ in range(3):
        t = time.perf_counter()
        field_velocity(v, f, phi, sigma, x)
        warm.append(time.perf_counter() - t)
    t = time.perf_counter()
    field_velocity(v, f, potentials, nd, x)
    six = time.perf_counter() - t
    pairs = n * args.points
    print(f"{'case':<28}{'time s':>10}{'ns / pair':>12}")
    print(f"{'k=1 cold (compile/cache)':<28}{cold:>10.3f}{1e9 * cold / pairs:>12.2f}")
    print(f"{'k=1 warm (best of 3)':<28}{min(warm):>10.3f}{1e9 * min(warm) / pairs:>12.2f}")
    print(f"{'k=6 warm':<28}{six:>10.3f}{1e9 * six / pairs:>12.2f}")

    h = float(mesh.edges_unique_length.mean())
    print(f"\nvelocity error vs the exact dipole flow (mean edge h = {h:.4f} a, (h/a)^2 = {h * h:.2e})")
    print(f"{'r/a':>6}{'max err / max|u|':>18}{'/ (h/a)^2':>12}")
    for r in (1.05, 1.2, 1.5, 3.0, 10.0):
        p = d[:500] * r
        u = field_velocity(v, f, phi, sigma, p)
        rr = np.linalg.norm(p, axis=1)[:, None]
        exact = -0.5 * (U / rr ** 3 - 3.0 * (p @ U)[:, None] * p / rr ** 5)
        err = np.abs(u - exact).max() / (np.linalg.norm(U) / r ** 3)
        print(f"{r:>6.2f}{err:>18.2e}{err / h ** 2:>12.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
