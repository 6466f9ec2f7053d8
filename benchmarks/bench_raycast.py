"""Local thickness by ray casting: every triangle (brute force) against the bounding-volume hierarchy. One table.

For ellipsoids 3 x 1 x 0.5 m meshed as stretched icospheres (1280, 5120, 20480, 81920 panels) and
the box-and-plate ROV (a 1.2 x 0.8 x 0.6 m box fused with a 1.6 x 1.2 x 0.03 m plate, flat-refined
to 28672 panels), each case in this process:

* ``local_thickness`` at 4 points per face, as :func:`hulls.adapt.fit_panels` measures it (two rays
  per point): the brute force (:func:`hulls.raycast.brute_force_hits`, the code before the
  hierarchy) against the hierarchy (build included), warm; the first calls, which compile the
  kernels or load them from numba's cache, are timed separately on the smallest mesh (and, but
  with --quick, in a child process with an empty numba cache: the compile times);
* the distance from the face centroids to the sharp edges (``edges`` of them; the ellipsoids have
  none): brute force against the k-d tree;
* ``fit_panels(hull, hull.n_panels)`` (the measurements of the fitting, no budget to split):
  before (both brute forces patched into hulls.adapt) and after.

A brute force whose time would exceed 60 s (1 s with --quick) is not run ("skipped"): that of the
thickness extrapolated from the largest mesh measured (quadratic in panels), that of fit_panels the
time after plus the thickness's brute force less its hierarchy. The machine is shared: the times are under load.

    python benchmarks/bench_raycast.py           # every case (~3 minutes on 2 cores)
    python benchmarks/bench_raycast.py --quick   # 1280 and 5120 panels (brute force on 1280), seconds
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager

import numpy as np

import hulls.adapt as adapt
from hulls import validate_hull
from hulls.raycast import brute_force_distance_to_segments, brute_force_hits

#: A brute force predicted to take longer than this (s) is skipped (with --quick: QUICK_LIMIT).
BRUTE_FORCE_LIMIT = 60.0
QUICK_LIMIT = 1.0
BARY = np.array([[1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])


def ellipsoid_icosphere(subdivisions: int):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions)
    return validate_hull(m.vertices * [3.0, 1.0, 0.5], m.faces, name=f"ellipsoid {20 * 4 ** subdivisions}")


def box_and_plate(levels: int):
    import trimesh

    from hulls.refine import refine_flat

    box = trimesh.creation.box((1.2, 0.8, 0.6))
    plate = trimesh.creation.box((1.6, 1.2, 0.03), trimesh.transformations.translation_matrix([0.0, 0.0, -0.3]))
    union = trimesh.boolean.union([box, plate], engine="manifold")
    return refine_flat(validate_hull(union.vertices, union.faces, name="box_and_plate"), levels)


@contextmanager
def brute_force():
    """hulls.adapt with the ray casting and the edge distance as they were before hulls.raycast."""
    ray_hits, distance = adapt._ray_hits, adapt.distance_to_segments
    adapt._ray_hits = lambda origins, directions, skip, tri, bvh=None: brute_force_hits(tri, origins, directions, skip)
    adapt.distance_to_segments = brute_force_distance_to_segments
    try:
        yield
    finally:
        adapt._ray_hits, adapt.distance_to_segments = ray_hits, distance


def face_points(hull):
    """The 4 points per face fit_panels measures from, their outward normals and faces."""
    tri = hull.vertices[hull.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1)[:, None]
    points = np.einsum("sk,fki->fsi", BARY, tri).reshape(-1, 3)
    return points, np.repeat(n, 4, axis=0), np.repeat(np.arange(len(tri)), 4)


def timed(f, *args, **kwargs):
    t = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - t


def compile_times(hull) -> tuple[float, float]:
    """First call minus second call of local_thickness, brute force and hierarchy (compile or cache load), s."""
    args = face_points(hull)
    with brute_force():
        _, first = timed(adapt.local_thickness, hull, *args)
        _, second = timed(adapt.local_thickness, hull, *args)
    brute = first - second
    _, first = timed(adapt.local_thickness, hull, *args)
    _, second = timed(adapt.local_thickness, hull, *args)
    return brute, first - second


_COMPILE_CHILD = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
import bench_raycast as b
hull = b.ellipsoid_icosphere(3)
brute, bvh = b.compile_times(hull)
print(brute, bvh)
"""


def compile_times_cold() -> tuple[float, float]:
    """compile_times in a child process with an empty numba cache: the compile times, s."""
    env = dict(os.environ, NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix="bench_raycast_numba_"))
    try:
        done = subprocess.run([sys.executable, "-c", _COMPILE_CHILD, os.path.dirname(os.path.abspath(__file__))],
                              capture_output=True, text=True, env=env, check=True)
    finally:
        shutil.rmtree(env["NUMBA_CACHE_DIR"], ignore_errors=True)
    brute, bvh = (float(x) for x in done.stdout.split())
    return brute, bvh


def predicted(previous: tuple[int, float] | None, panels: int) -> float:
    """The time of a brute force on ``panels`` extrapolated quadratically from the last one measured, s."""
    if previous is None:
        return 0.0
    n, t = previous
    return t * (panels / n) ** 2


def fmt(t: float | None) -> str:
    return "skipped" if t is None else f"{t:.3f}"


def speedup(before: float | None, after: float) -> str:
    return "-" if before is None else f"{before / after:.0f}x"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="1280 and 5120 panels only (CI smoke run)")
    args = parser.parse_args()
    cases = [lambda: ellipsoid_icosphere(3), lambda: ellipsoid_icosphere(4)]
    if not args.quick:
        cases += [lambda: ellipsoid_icosphere(5), lambda: ellipsoid_icosphere(6), lambda: box_and_plate(5)]
    hulls_ = [make() for make in cases]
    brute_load, bvh_load = compile_times(hulls_[0])
    print("local_thickness at 4 points per face (2 rays each), fit_panels(hull, hull.n_panels); times in s, "
          "warm, under load")
    print(f"first call minus second on {hulls_[0].n_panels} panels (numba cache load, or compile if the cache "
          f"was empty): brute force {brute_load:.2f} s, hierarchy {bvh_load:.2f} s")
    if not args.quick:
        brute_compile, bvh_compile = compile_times_cold()
        print(f"the same with an empty numba cache (compile): brute force {brute_compile:.2f} s, hierarchy "
              f"{bvh_compile:.2f} s")
    limit = QUICK_LIMIT if args.quick else BRUTE_FORCE_LIMIT
    print(f"a brute force predicted to take over {limit:g} s is skipped (the thickness: quadratic in panels)")
    print(f"{'mesh':>22} {'panels':>7} {'rays':>7} | {'thick brute':>11} {'thick BVH':>9} {'speed-up':>8} | "
          f"{'edges':>5} {'edge brute':>10} {'edge tree':>9} | {'fit before':>10} {'fit after':>9} {'speed-up':>8}")
    last_thick = None
    for hull in hulls_:
        points, normals, skip = face_points(hull)
        if predicted(last_thick, hull.n_panels) <= limit:
            with brute_force():
                slow, t_thick_brute = timed(adapt.local_thickness, hull, points, normals, skip)
            last_thick = (hull.n_panels, t_thick_brute)
        else:
            slow, t_thick_brute = None, None
        fast, t_thick = timed(adapt.local_thickness, hull, points, normals, skip)
        if slow is not None:
            assert all(np.array_equal(a, b) for a, b in zip(slow, fast)), "the hierarchy disagrees with brute force"
        segments = adapt.sharp_edges(hull.vertices, hull.faces)
        centroids = hull.vertices[hull.faces].mean(axis=1)
        d_slow, t_edge_brute = timed(brute_force_distance_to_segments, centroids, segments)
        d_fast, t_edge = timed(adapt.distance_to_segments, centroids, segments)
        np.testing.assert_allclose(d_fast, d_slow, rtol=1e-12, atol=1e-15)
        after, t_fit = timed(adapt.fit_panels, hull, hull.n_panels, warn=False)
        # fit_panels measures the thickness once: before = after + the brute force's extra time
        thick_brute = t_thick_brute if t_thick_brute is not None else predicted(last_thick, hull.n_panels)
        if t_fit + thick_brute - t_thick <= limit:
            with brute_force():
                before, t_fit_before = timed(adapt.fit_panels, hull, hull.n_panels, warn=False)
        else:
            before, t_fit_before = None, None
        if before is not None:
            assert np.array_equal(before.hull.faces, after.hull.faces) and before.reasons == after.reasons
        print(f"{hull.name:>22} {hull.n_panels:7d} {2 * len(points):7d} | {fmt(t_thick_brute):>11} {t_thick:9.3f} "
              f"{speedup(t_thick_brute, t_thick):>8} | {len(segments):5d} {t_edge_brute:10.3f} {t_edge:9.3f} | "
              f"{fmt(t_fit_before):>10} {t_fit:9.3f} {speedup(t_fit_before, t_fit):>8}", flush=True)


if __name__ == "__main__":
    main()
