"""Scale and speed: symmetry-reduced vs full solves, hierarchical-matrix / matrix-free / FMM solves at 20k-100k panels.

Every case runs in its own child process (this script with ``--child``), so
its peak memory (VmHWM of /proc/self/status: numpy, numba and Fortran
allocations alike) and its time are its own; the full and symmetric
solves are timed best of ``--repeat`` (default 5: the machine is shared, and one
busy moment in a 0.07 s symmetric solve shows as 30 %). The child first solves a tiny
mesh so that numba compilation (cached on disk) is not timed.

    python benchmarks/bench_scale.py                 # symmetric 5k/14k, hmatrix 20k/50k/100k, matrix-free 20k,
                                                     # FMM 20k/50k/100k
    python benchmarks/bench_scale.py --quick         # ~600 panels only (CI smoke run)
    python benchmarks/bench_scale.py --huge          # also a 250k-panel FMM run
    python benchmarks/bench_scale.py --only sym      # one group: sym | hm | mf | fmm
    python benchmarks/bench_scale.py --repeat 3      # best of 3 for the full and symmetric solves

Errors: "err M" / "err J" are the largest relative errors of the diagonal
added-mass terms against Lamb's exact ellipsoid (kirchhoff.lamb), in percent;
"vs full" is the largest relative difference of the potentials from the full
solve of the same mesh (symmetric rows). Targets (DESIGN.md, the brief): two
mirror planes >= 3.5x faster than the full solve, k-fold rotation >= k x,
100k panels < 2 min and < 6 GB, 250k completes.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

RHO = 1025.0
ELLIPSOID = (3.0, 1.0, 0.5)


def _vmhwm_bytes() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return -1


def _hull(kind: str, panels: int):
    import hulls.generators as gen

    if kind == "ellipsoid":
        return gen.ellipsoid(axes=ELLIPSOID, panels=panels)
    if kind.startswith("screw"):
        return gen.screw_shell(k=int(kind[5:]), panels=panels)
    raise ValueError(kind)


def _lamb_errors(sol) -> tuple[float, float]:
    from bem.solver import tensor_from_potentials
    from kirchhoff.lamb import lamb_ellipsoid

    jj = tensor_from_potentials(sol.potentials, sol.neumann, sol.areas, RHO)
    jj = 0.5 * (jj + jj.T)
    exact = np.diag(lamb_ellipsoid(ELLIPSOID, RHO).matrix)
    err = np.abs(np.diag(jj) - exact) / exact
    return float(err[3:].max() * 100), float(err[:3].max() * 100)


def child(spec: dict) -> dict:
    """Run one case; returns the JSON-able measurements."""
    from bem.matrix_free import solve_potentials_matrix_free
    from bem.solver import solve_potentials
    from bem.symmetric import solve_potentials_symmetric
    from hulls.symmetry import declared_symmetry

    warm = _hull("ellipsoid", 1600)  # large enough to start the BLAS threads too
    solve_potentials(warm.vertices, warm.faces, method="direct")
    solve_potentials_symmetric(warm.vertices, warm.faces)
    solve_potentials_matrix_free(warm.vertices, warm.faces, backend="numba")
    solve_potentials_matrix_free(warm.vertices, warm.faces, backend="hmatrix")
    h = _hull(spec["hull"], spec["panels"])
    method = spec["method"]
    wall = float("inf")
    for _ in range(int(spec.get("repeat", 1))):  # best of `repeat`: the machine is shared
        t0 = time.perf_counter()
        if method == "full":
            sol = solve_potentials(h.vertices, h.faces)
        elif method == "symmetric":
            group = declared_symmetry(spec["group"]) if spec.get("group") else None
            sol = solve_potentials_symmetric(h.vertices, h.faces, group=group)
        else:
            sol = solve_potentials_matrix_free(h.vertices, h.faces, backend=method, rtol=spec.get("rtol"),
                                               far=spec.get("far"), fmm_eps=spec.get("fmm_eps"))
        wall = min(wall, time.perf_counter() - t0)
    out = {"panels": h.n_panels, "method": sol.method, "time_s": wall, "assembly_s": sol.time_assembly_s,
           "solve_s": sol.time_solve_s, "iterations": sol.iterations, "peak_bytes": _vmhwm_bytes()}
    if spec["hull"] == "ellipsoid":
        out["err_M_pct"], out["err_J_pct"] = _lamb_errors(sol)
    if spec.get("save"):
        np.save(spec["save"], sol.potentials)
    if spec.get("compare"):
        ref = np.load(spec["compare"])
        out["vs_full"] = float(np.abs(sol.potentials - ref).max() / np.abs(ref).max())
    return out


def run_child(spec: dict) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _row(label: str, r: dict, ref_time: float | None = None) -> str:
    if "error" in r:
        return f"{label:<34} FAILED: {r['error']}"
    speed = f"{ref_time / r['time_s']:6.2f}x" if ref_time else "      "
    errs = (f"{r['err_M_pct']:8.4f} {r['err_J_pct']:8.4f}" if "err_M_pct" in r else f"{'':8} {'':8}")
    vs = f"{r['vs_full']:9.1e}" if "vs_full" in r else f"{'':9}"
    return (f"{label:<34} {r['panels']:>7} {r['time_s']:8.3f} {r['assembly_s']:7.3f} {r['solve_s']:7.3f} "
            f"{r['iterations']:>5} {r['peak_bytes'] / 1e9:7.2f} {speed} {errs} {vs}")


HEADER = (f"{'case':<34} {'panels':>7} {'time s':>8} {'asm s':>7} {'solve s':>7} {'iter':>5} {'peak GB':>7} "
          f"{'speedup':>7} {'err M %':>8} {'err J %':>8} {'vs full':>9}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="~600 panels only (CI smoke run)")
    parser.add_argument("--huge", action="store_true", help="also a 250k-panel FMM run")
    parser.add_argument("--only", choices=("sym", "hm", "mf", "fmm"), help="run one group of cases")
    parser.add_argument("--repeat", type=int, default=None,
                        help="full and symmetric solves timed best of this many (default 5; 1 with --quick)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.repeat is None:
        args.repeat = 1 if args.quick else 5
    if args.repeat < 1:
        parser.error(f"--repeat must be a count >= 1, got {args.repeat}")
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    import os
    import tempfile

    from bem.matrix_free import fmm_available

    tmp = tempfile.mkdtemp(prefix="bench_scale_")
    sizes = [600] if args.quick else [5000, 14000]
    print(HEADER)
    if args.only in (None, "sym"):
        cases = [("ellipsoid", "xz,xy", "two mirrors C2v"), ("ellipsoid", None, "detected D2h"),
                 ("screw3", "c3:x", "3-fold C3"), ("screw4", "c4:x", "4-fold C4")]
        for n in sizes:
            for kind in ("ellipsoid", "screw3", "screw4"):
                if kind == "screw3" and (n > 5000 or args.quick):  # (the smoke run: one rotation group)
                    continue
                ref_file = os.path.join(tmp, f"{kind}_{n}.npy")
                full = run_child({"hull": kind, "panels": n, "method": "full", "save": ref_file,
                                  "repeat": args.repeat})
                print(_row(f"{kind} full (dense auto)", full), flush=True)
                for k2, group, label in cases:
                    if k2 != kind:
                        continue
                    r = run_child({"hull": kind, "panels": n, "method": "symmetric", "group": group,
                                   "compare": ref_file, "repeat": args.repeat})
                    print(_row(f"{kind} {label}", r, full.get("time_s")), flush=True)
    if args.only in (None, "hm"):
        for n in ([600] if args.quick else [20000, 50000, 100000]):
            print(_row("ellipsoid hmatrix (bem.hmatrix)", run_child({"hull": "ellipsoid", "panels": n,
                                                                        "method": "hmatrix"})), flush=True)
    if args.only in (None, "mf"):
        for n in ([600] if args.quick else [20000]):
            print(_row("ellipsoid matrix-free (numba)", run_child({"hull": "ellipsoid", "panels": n,
                                                                      "method": "numba"})), flush=True)
    if args.only in (None, "fmm"):
        if not fmm_available():
            print("fmm3dpy not installed: FMM cases skipped (pip install fmm3dpy)")
        else:
            fsizes = [600] if args.quick else [20000, 50000, 100000] + ([250000] if args.huge else [])
            for n in fsizes:
                spec = {"hull": "ellipsoid", "panels": n, "method": "fmm"}  # solver defaults (centroid, eps 1e-4)
                print(_row("ellipsoid fmm (defaults)", run_child(spec)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
