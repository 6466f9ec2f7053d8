"""kbem against Capytaine 3.0 on the same meshes: time, peak memory, error against Lamb's exact values.

The meshes come from our generators (sphere radius 1, ellipsoid (3, 1, 0.5));
both codes get exactly the same vertices and faces. Capytaine solves the six
rigid-body radiation problems of a body without free surface
(``free_surface=inf``, ``water_depth=inf``, so the frequency does not matter;
``omega=inf``; with ``free_surface=inf`` Capytaine's Delhommeau Green
function reduces to the Rankine source 1/r, so no wave term is computed),
constant panels, and the plain mesh (no symmetry declared). It uses
Capytaine's best method for this problem: ``BEMSolver(method="direct")``
(the potential formulation, as WAMIT and kbem; Capytaine's *default* is
``"indirect"``, the source formulation, whose added mass on these meshes is
far less accurate: measured at 5k panels 1.49 % (sphere) and 2.87 % / 3.38 %
(ellipsoid M / J) off, against 0.091 % and 0.41 % / 1.00 % with "direct")
with the default engine ``DefaultMatrixEngine(linear_solver="lu_decomposition")``
(dense matrices, LU). ``--capytaine-method indirect`` times the default instead. kbem runs twice: "kbem dense" (the full
dense solve, ``bem.solver.solve_potentials``, no symmetry) and "kbem auto"
(``bem.method.solve_potentials_auto``: detects the mesh's symmetry and
picks the solver). Each run is a child process of its own, one after the
other, so "peak GB" (VmHWM) and the time are its own; the time covers the solve only
(mesh import and numba/LAPACK warm-up on a small mesh are excluded).
"kbem extrapolated" is what ``kbem added-mass MESH --extrapolate`` does with
the same mesh and nothing else: it refines the mesh to 4x its panels onto the
smooth surface its vertices sample (hulls.refine.refine_smooth, vertex
normals only, no knowledge of the body), solves both ("auto") and
Richardson-extrapolates; its time covers the refinement and both solves.

Why the raw errors on the sphere differ (measured, 5000 panels): both codes
solve the inscribed polyhedron, whose own added mass is 0.193 % below the
sphere's (found by solving its flat 4x and 16x subdivisions, the same
polyhedron, 20k and 80k panels). kbem integrates every panel exactly (solid
angles, Wilton near field, second-order multipoles far off) and lands 0.064 %
above the polyhedron's value (-0.134 % vs the sphere); Capytaine's one-point
far-field rule for both operators adds an error of the opposite sign, +0.10 %
above it, which cancels part of the geometric error (-0.091 % vs the sphere).
Replacing kbem's far field by the one-point rule beyond 4 panel radii moves it
to -0.04 %, i.e. the smaller raw error is a cancellation, not accuracy; the
extrapolated row removes the geometric error itself.

    python benchmarks/vs_capytaine.py           # sphere and ellipsoid at ~5k and ~14k panels (~4 min, 11.3 GB peak)
    python benchmarks/vs_capytaine.py --sizes 5000 --bodies sphere --capytaine-method indirect
    python benchmarks/vs_capytaine.py --quick   # one body, ~500 panels (CI smoke run); skips Capytaine if not installed

Errors are the largest relative error of the diagonal added-mass terms
against Lamb (kirchhoff.lamb), percent: "err M" translations; "err J"
rotations (for the sphere, whose J is 0, |J| / (a^2 M) instead). The ratio
is Capytaine time / kbem time. Target: at 5k and 14k panels kbem at least 5x
faster than Capytaine with equal or smaller error.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import time

import numpy as np

RHO = 1025.0
BODIES = {"sphere": (1.0, 1.0, 1.0), "ellipsoid": (3.0, 1.0, 0.5)}


def _vmhwm_bytes() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return -1


def _mesh(body: str, panels: int):
    import hulls.generators as gen

    h = gen.sphere(1.0, panels=panels) if body == "sphere" else gen.ellipsoid(BODIES[body], panels=panels)
    return np.array(h.vertices), np.array(h.faces)


def _errors(body: str, diag_seed_order: np.ndarray) -> tuple[float, float]:
    from kirchhoff.lamb import lamb_ellipsoid

    exact = np.diag(lamb_ellipsoid(BODIES[body], RHO).matrix)
    err_m = np.abs(diag_seed_order[3:] - exact[3:]) / exact[3:]
    if body == "sphere":
        err_j = np.abs(diag_seed_order[:3]) / (1.0 * exact[3:])
    else:
        err_j = np.abs(diag_seed_order[:3] - exact[:3]) / exact[:3]
    return float(err_m.max() * 100), float(err_j.max() * 100)


def _kbem(vertices, faces, auto: bool) -> tuple[np.ndarray, str]:
    from bem.method import solve_potentials_auto
    from bem.solver import solve_potentials, tensor_from_potentials

    if auto:
        sol, _ = solve_potentials_auto(vertices, faces)
    else:
        sol = solve_potentials(vertices, faces)
    jj = tensor_from_potentials(sol.potentials, sol.neumann, sol.areas, RHO)
    return np.diag(0.5 * (jj + jj.T)), sol.method


def _kbem_extrapolated(vertices, faces) -> tuple[np.ndarray, str]:
    """What ``kbem added-mass MESH --extrapolate`` does: the mesh and its smooth refinement, Richardson."""
    from bem.extrapolation import extrapolated_added_mass_of_mesh
    from hulls.mesh import validate_hull

    result = extrapolated_added_mass_of_mesh(validate_hull(vertices, faces, name="mesh"), rho=RHO)
    return np.diag(result.matrix), f"x4, {result.fine.method}"


def _capytaine(vertices, faces, method: str = "direct") -> tuple[np.ndarray, str]:
    import capytaine as cpt

    mesh = cpt.Mesh(vertices=vertices, faces=faces)
    body = cpt.FloatingBody(mesh=mesh, dofs=cpt.rigid_body_dofs(rotation_center=(0.0, 0.0, 0.0)))
    problems = [cpt.RadiationProblem(body=body, radiating_dof=dof, free_surface=np.inf, water_depth=np.inf,
                                     omega=np.inf, rho=RHO) for dof in body.dofs]
    engine = cpt.DefaultMatrixEngine(linear_solver="lu_decomposition")
    results = cpt.BEMSolver(engine=engine, method=method).solve_all(problems, progress_bar=False)
    marine = ["Surge", "Sway", "Heave", "Roll", "Pitch", "Yaw"]
    am = {r.radiating_dof: r.added_mass for r in results}
    diag_marine = np.array([float(np.real(am[d][d])) for d in marine])
    return np.concatenate([diag_marine[3:], diag_marine[:3]]), f"capytaine {method}"


def child(spec: dict) -> dict:
    solver = spec["solver"]
    warm_v, warm_f = _mesh("sphere", 1600)
    if solver == "capytaine":
        def run(v, f):
            return _capytaine(v, f, spec.get("capytaine_method", "direct"))
    elif solver == "extrapolated":
        run = _kbem_extrapolated
    else:
        def run(v, f):
            return _kbem(v, f, solver == "auto")
    run(warm_v, warm_f)
    v, f = _mesh(spec["body"], spec["panels"])
    t0 = time.perf_counter()
    diag, method = run(v, f)
    wall = time.perf_counter() - t0
    err_m, err_j = _errors(spec["body"], diag)
    return {"panels": int(len(f)), "time_s": wall, "peak_bytes": _vmhwm_bytes(), "err_M_pct": err_m,
            "err_J_pct": err_j, "method": method}


def run_child(spec: dict) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], capture_output=True, text=True)
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines()
        return {"error": lines[-1] if lines else f"exit {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one body, ~500 panels; skip Capytaine if not installed")
    parser.add_argument("--capytaine-method", choices=("direct", "indirect"), default="direct",
                        help="Capytaine's boundary integral equation (default: direct, its most accurate here)")
    parser.add_argument("--sizes", type=int, nargs="+", help="panel counts (default 5000 14000)")
    parser.add_argument("--bodies", nargs="+", choices=tuple(BODIES), help="bodies (default: all)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    have_capytaine = importlib.util.find_spec("capytaine") is not None
    if not have_capytaine:
        if not args.quick:
            sys.stderr.write("error: Capytaine is not installed (pip install capytaine, the 'bench' extra); "
                             "run with --quick to time kbem alone.\n")
            return 2
        print("Capytaine not installed: kbem only.")
    sizes = args.sizes or ([500] if args.quick else [5000, 14000])
    solvers = ["dense", "auto", "extrapolated"] + (["capytaine"] if have_capytaine else [])
    print(f"{'body':<10} {'panels':>7} {'solver':<34} {'time s':>8} {'peak GB':>8} {'err M %':>8} {'err J %':>8} "
          f"{'capy/kbem':>9}")
    bodies = args.bodies or (list(BODIES)[:1] if args.quick else BODIES)  # the smoke run: one body
    for body in bodies:
        for n in sizes:
            rows = {s: run_child({"solver": s, "body": body, "panels": n, "capytaine_method": args.capytaine_method})
                    for s in solvers}
            capy = rows.get("capytaine", {}).get("time_s")
            for s, r in rows.items():
                if "error" in r:
                    print(f"{body:<10} {n:>7} {s:<34} FAILED: {r['error']}")
                    continue
                label = f"kbem {s} ({r['method']})" if s != "capytaine" else f"{r['method']} (3.0)"
                ratio = f"{capy / r['time_s']:9.1f}" if capy and s != "capytaine" else f"{'':9}"
                print(f"{body:<10} {r['panels']:>7} {label:<34} {r['time_s']:8.2f} {r['peak_bytes'] / 1e9:8.2f} "
                      f"{r['err_M_pct']:8.4f} {r['err_J_pct']:8.4f} {ratio}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
