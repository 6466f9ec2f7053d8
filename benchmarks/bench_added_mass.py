"""Accuracy, time and memory of bem.added_mass on the sphere and Lamb's (3, 1, 0.5) ellipsoid.

Every case runs in its own child process, so its peak memory (VmHWM of
/proc/self/status, which sees numpy and numba allocations alike) is its own.
The child first solves a tiny mesh (numba kernels loaded from the on-disk
cache), then solves the case twice: "first" is the wall time of the first
solve (it also pays the first touch of the N x N matrix memory, which on a
virtual machine can cost seconds), the assembly/solve columns are the second,
warm, solve. One extra child runs with an empty numba cache directory and
reports the cold first call (compilation included) separately.

A second table gives what `bem.extrapolation` ships: Richardson
extrapolation in 1/N over a coarse ring mesh of ~N/4 panels and its nested
refinement (hulls.generators.refine_ellipsoid, N panels), beside the raw
errors of that fine mesh, on the sphere, (3, 1, 0.5) and the checks (2, 1, 1),
(10, 1, 1) and the oblate (1, 1, 0.3); "est" is the largest relative error
estimate |fine - extrapolated| / extrapolated, "cost" the wall time of both
solves (coarse + fine) against the fine solve alone. The "msh" rows take the
coarse ring mesh as if it were a file and refine it from the mesh alone
(`bem.extrapolation.extrapolated_added_mass_of_mesh`, hulls.refine.refine_smooth):
what `kbem added-mass MESH --extrapolate` gets without the body's equation.

    python benchmarks/bench_added_mass.py            # ~1k, 5k, 14k panels (a few minutes)
    python benchmarks/bench_added_mass.py --quick    # one ~1k-panel case of each kind, no cold start (CI smoke run)

The dominant error is the mesh, not the solve: the tensor integral runs over
the facets, whose total area an inscribed mesh underestimates (see
tests/test_bem_added_mass.py::test_sphere_error_is_the_facet_geometry), so the
"ico-a" rows show what a mesh that straddles the surface gains.

Errors are relative to the exact values (sphere: M = rho V/2, J = 0; the
ellipsoid: Lamb's formulas, kirchhoff.lamb), in percent; for an exact zero
(the sphere's J) the error is given relative to a^2 M instead. "vol" is the
relative volume deficit of the mesh (the inscribed polyhedron), the error the
geometry alone brings.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

RHO = 1025.0
ELLIPSOID = (3.0, 1.0, 0.5)


def _status_kb(key: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{key} not in /proc/self/status (Linux only)")


def _mesh(shape: str, mesher: str, panels: int):
    if mesher == "hulls":
        from hulls import generators

        hull = generators.sphere(1.0, panels) if shape == "sphere" else generators.ellipsoid(ELLIPSOID, panels)
        return np.asarray(hull.vertices), np.asarray(hull.faces)
    import trimesh  # affine image of an icosphere; `panels` is the subdivision level

    m = trimesh.creation.icosphere(subdivisions=panels)
    axes = np.ones(3) if shape == "sphere" else np.asarray(ELLIPSOID)
    v = np.asarray(m.vertices)
    if mesher == "ico-a":  # vertices pushed out so the unit polyhedron has the sphere's area 4 pi
        v = v * np.sqrt(4.0 * np.pi / m.area)
    return v * axes, np.asarray(m.faces)


def _exact(shape: str):
    from kirchhoff.lamb import lamb_ellipsoid

    axes = (1.0, 1.0, 1.0) if shape == "sphere" else ELLIPSOID
    return np.diag(lamb_ellipsoid(axes, RHO).matrix), float(np.prod(axes)) * 4.0 / 3.0 * np.pi


#: Bodies of the extrapolation table: name -> semi-axes (m).
EXTRAPOLATION_SHAPES = {
    "sphere": (1.0, 1.0, 1.0),
    "(3,1,.5)": ELLIPSOID,
    "(2,1,1)": (2.0, 1.0, 1.0),
    "(10,1,1)": (10.0, 1.0, 1.0),
    "(1,1,.3)": (1.0, 1.0, 0.3),
}


def _relative(diag, exact):
    scale = np.where(np.abs(exact) > 1e-9 * np.abs(exact).max(), exact, exact[3:].max())
    return (diag - exact) / scale


def child_extrapolated(spec: dict) -> dict:
    """Raw fine, and Richardson over the nested pair, on one ellipsoid (timed)."""
    import bem
    from bem.extrapolation import extrapolated_added_mass
    from hulls import generators
    from kirchhoff.lamb import lamb_ellipsoid

    v, f = _mesh("sphere", "ico", 1)
    bem.added_mass((v, f), rho=RHO, method="gmres", symmetry=None)  # load the kernels before timing
    axes = tuple(spec["axes"])
    exact = np.diag(lamb_ellipsoid(axes, RHO).matrix)
    make = lambda n: generators.ellipsoid(axes, n)  # noqa: E731
    refine = lambda h: generators.refine_ellipsoid(h, axes)  # noqa: E731
    if spec.get("from_mesh"):
        # the coarse ring mesh taken as a file: its fine mesh is the smooth refinement of the mesh alone
        from bem.extrapolation import extrapolated_added_mass_of_mesh

        def solve(n):
            return extrapolated_added_mass_of_mesh(make(round(n / 4)), rho=RHO)
    else:
        def solve(n):
            return extrapolated_added_mass(make, n, refine=refine, rho=RHO)
    solve(800)  # warm-up (method choice, symmetry detection)
    t = time.perf_counter()
    res = solve(spec["panels"])
    wall = time.perf_counter() - t
    fine_wall = res.fine.time_assembly_s + res.fine.time_solve_s
    coarse_wall = res.coarse.time_assembly_s + res.coarse.time_solve_s
    return dict(
        panels=res.panels_fine, coarse=res.panels_coarse, method=res.fine.method,
        raw=_relative(np.diag(res.fine.tensor.matrix), exact).tolist(),
        ext=_relative(np.diag(res.matrix), exact).tolist(),
        est=float(np.abs(res.relative_error_estimate).max()),
        bounded=bool(np.all(np.abs(np.diag(res.matrix) - exact) <= np.diag(res.error_estimate) + 1e-12 * exact.max())),
        wall=wall, fine_wall=fine_wall, coarse_wall=coarse_wall,
    )


def child(spec: dict) -> dict:
    import bem

    if spec.get("extrapolate"):
        return child_extrapolated(spec)
    out = {}
    if spec.get("cold"):
        v, f = _mesh("sphere", "ico", 1)
        t = time.perf_counter()
        bem.added_mass((v, f), rho=RHO, method="gmres", symmetry=None)  # compiles assembly and product kernels
        out["cold_first_call_s"] = time.perf_counter() - t
        t = time.perf_counter()
        bem.added_mass((v, f), rho=RHO, method="gmres", symmetry=None)
        out["warm_same_call_s"] = time.perf_counter() - t
        return out
    v, f = _mesh("sphere", "ico", 1)
    bem.added_mass((v, f), rho=RHO, method="gmres", symmetry=None)  # load the kernels (numba cache) before timing
    v, f = _mesh(spec["shape"], spec["mesher"], spec["panels"])
    base = _status_kb("VmRSS")
    t = time.perf_counter()
    # the full solve (symmetry=None): these rows measure the plain panel method, not the symmetry reduction
    bem.added_mass((v, f), rho=RHO, method=spec.get("method", "auto"), symmetry=None)
    first = time.perf_counter() - t
    t = time.perf_counter()
    res = bem.added_mass((v, f), rho=RHO, method=spec.get("method", "auto"), symmetry=None)
    wall = time.perf_counter() - t
    exact, vol_exact = _exact(spec["shape"])
    diag = np.diag(res.matrix)
    scale = np.where(exact > 1e-9 * exact.max(), exact, exact[3:].max())  # sphere J: relative to a^2 M
    tri = v[f]
    vol = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)
    out.update(
        panels=res.panels, method=res.method, iterations=res.iterations,
        err=((diag - exact) / scale).tolist(), vol=vol / vol_exact - 1.0,
        assembly=res.time_assembly_s, solve=res.time_solve_s, wall=wall, first=first,
        peak_mb=_status_kb("VmHWM") / 1024.0, base_mb=base / 1024.0,
        asym=res.asymmetry,
    )
    return out


def _run_child(spec: dict, env=None) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], capture_output=True,
                          text=True, env=env, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark case {spec} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one ~1k-panel case of each kind (CI smoke run)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0

    counts = [1000, 5000, 14000]
    cases = [("sphere", "hulls", n) for n in counts] + [("ellipsoid", "hulls", n) for n in counts]
    cases += [("ellipsoid", "ico", s) for s in [3, 4]]
    cases += [(shape, "ico-a", s) for shape in ("sphere", "ellipsoid") for s in [3, 4]]
    shapes = EXTRAPOLATION_SHAPES
    if args.quick:  # each kind of mesh once, one body extrapolated: the smoke run checks the script runs
        cases = [("ellipsoid", "hulls", 1000), ("ellipsoid", "ico", 3), ("ellipsoid", "ico-a", 3)]
        shapes = {"(3,1,.5)": ELLIPSOID}

    if args.quick:  # the smoke run does not recompile every kernel (bench_cold_start.py measures that)
        print(f"rho = {RHO:g} kg/m^3; cold first call: not measured with --quick (benchmarks/bench_cold_start.py)")
    else:
        with tempfile.TemporaryDirectory() as cache:
            cold = _run_child({"cold": True}, env={**os.environ, "NUMBA_CACHE_DIR": cache})
        print(f"rho = {RHO:g} kg/m^3; cold first call (numba compilation, empty cache, 80 panels, GMRES): "
              f"{cold['cold_first_call_s']:.1f} s; the same call warm: {cold['warm_same_call_s'] * 1e3:.1f} ms")
    print("mesh: hulls = hulls.generators (relaxed, uniform panels); ico = affine image of an icosphere "
          "(vertices on the surface); ico-a = the same with the vertices pushed out by the factor that gives "
          "the unit icosphere the sphere's area (facets straddle the surface)")
    print("errors in % of exact (sphere J: of a^2 M); vol = relative volume error of the mesh in %;")
    print("first = wall s of the first solve in the process; asm/solve/total = the second (warm) solve;")
    print(f"peak = VmHWM of the child, +MB = above its resident size before the solves; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at start")
    head = (f"{'shape':9} {'mesh':5} {'panels':>6} {'method':6} {'it':>3} "
            + " ".join(f"{n:>7}" for n in ("J1", "J2", "J3", "M1", "M2", "M3"))
            + f" {'vol':>7} {'first':>6} {'asm s':>6} {'solve s':>7} {'total':>6} {'peak MB':>8} {'+MB':>6}")
    print(head)
    print("-" * len(head))
    for shape, mesher, n in cases:
        r = _run_child({"shape": shape, "mesher": mesher, "panels": n})
        errs = " ".join(f"{100 * e:7.3f}" for e in r["err"])
        print(f"{shape:9} {mesher:5} {r['panels']:6d} {r['method']:6} {r['iterations']:3d} {errs} "
              f"{100 * r['vol']:7.3f} {r['first']:6.2f} {r['assembly']:6.2f} {r['solve']:7.2f} {r['wall']:6.2f} "
              f"{r['peak_mb']:8.0f} {r['peak_mb'] - r['base_mb']:6.0f}", flush=True)

    print()
    print("shipped: bem.extrapolation, Richardson in 1/N over a ring mesh of ~N/4 panels and its nested "
          "refinement (N panels); raw = that fine mesh alone; errors in % as above; est = largest relative "
          "error estimate in %; bound = estimate >= true error on every term; asm+solve s of coarse, fine; "
          "msh = the coarse mesh refined from the mesh alone (hulls.refine.refine_smooth)")
    head = (f"{'body':9} {'N_f':>5} {'N_c':>5} {'method':6} {'':3} "
            + " ".join(f"{n:>7}" for n in ("J1", "J2", "J3", "M1", "M2", "M3"))
            + f" {'est':>6} {'bound':>5} {'coarse':>6} {'fine':>6} {'total':>6}")
    print(head)
    print("-" * len(head))
    n_fine = 1000 if args.quick else 5000
    for name, axes in shapes.items():
        r = _run_child({"extrapolate": True, "axes": list(axes), "panels": n_fine})
        raw = " ".join(f"{100 * e:7.3f}" for e in r["raw"])
        ext = " ".join(f"{100 * e:7.3f}" for e in r["ext"])
        print(f"{name:9} {r['panels']:5d} {'':5} {r['method']:6} raw {raw} {'':6} {'':5} {'':6} "
              f"{r['fine_wall']:6.2f}")
        print(f"{'':9} {r['panels']:5d} {r['coarse']:5d} {'':6} ext {ext} {100 * r['est']:6.3f} "
              f"{'yes' if r['bounded'] else 'no':>5} {r['coarse_wall']:6.2f} {r['fine_wall']:6.2f} {r['wall']:6.2f}",
              flush=True)
        r = _run_child({"extrapolate": True, "from_mesh": True, "axes": list(axes), "panels": n_fine})
        ext = " ".join(f"{100 * e:7.3f}" for e in r["ext"])
        print(f"{'':9} {r['panels']:5d} {r['coarse']:5d} {'':6} msh {ext} {100 * r['est']:6.3f} "
              f"{'yes' if r['bounded'] else 'no':>5} {r['coarse_wall']:6.2f} {r['fine_wall']:6.2f} {r['wall']:6.2f}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
