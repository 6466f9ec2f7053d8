"""Does fitting keep the symmetry of a mesh, and what does the default run cost then? One table.

For each mesh of a folder (the published vehicles of ../shared/real-meshes; nothing is copied or
written next to them), with the code of this checkout ("after") and of another checkout given by
``--before`` (e.g. an export of main before the change):

* groups: ``vert`` the group of the vertex set (hulls.symmetry.detect_symmetry_auto), ``panel`` the
  subgroup of it that maps the panels onto panels (what the folded solver can use), on the raw mesh,
  after the flat quads split along one diagonal are cut at their crossing (hulls.quads, as the default
  run does first, where the checkout has it) and on that mesh fitted with a 6000-panel budget
  (hulls.adapt.fit_panels);
* the default run, ``bem.convergence.converged_added_mass(hull, rho=1025)`` (tol 2 %, max_panels
  24000): wall time (s), peak memory (MB, VmHWM of its own child process), the panels and the
  method of every level ("sym:<group>" when folded), the worst estimated error and the stop reason;
* ``dV``: relative volume change of the fitted mesh (the flat polygons re-triangulated for their
  symmetry are planar only to the file's rounding); ``sha``: a hash of the fitted mesh (equal hashes:
  the same mesh as the other code gives).

Variants of this checkout: ``--no-symmetrize`` (fit_panels(symmetrize=False): the equivariant
bisection alone, on the triangulation as given), ``--fan-all`` (every flat polygon that breaks a
symmetry fanned from its centre, long quads too: symmetric_triangulation(max_thinning=inf)).

Every case is its own child process. The machine is shared: the times are under load.

    python benchmarks/bench_fit_symmetry.py /work/shared/real-meshes --before /tmp/kbem_before --fan-all
    python benchmarks/bench_fit_symmetry.py --quick        # generated meshes, fit only, seconds
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The meshes of the issue (#13) and how they load (repair or not).
FILES = {"lauv_body.stl": False, "mk48_collision.dae": True, "slocum_collision.dae": True,
         "whoi_glider_collision.dae": True, "caldus_collision.dae": True}

_CHILD = r"""
import json, sys, time, warnings
import numpy as np
warnings.simplefilter("ignore")
mode, path, repair = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
from hulls.panel_matching import panel_permutations
from hulls.symmetry import detect_symmetry_auto
from kirchhoff.symmetry import SymmetryGroup

def load(path):
    if path.startswith("trimesh:"):  # e.g. a coarse cylinder in float32, as an STL would store it
        import trimesh
        from hulls import validate_hull
        m = eval("trimesh.creation." + path[8:])
        return validate_hull(np.asarray(m.vertices, dtype=np.float32).astype(float), m.faces, name="trimesh")
    if path.startswith("gen:"):
        import hulls
        return getattr(hulls, path[4:].split("(")[0])(*eval("(" + path.split("(", 1)[1]))
    from hulls import load_hull
    return load_hull(path, repair=repair)

def groups(h):
    V, F = np.asarray(h.vertices), np.asarray(h.faces)
    g, _ = detect_symmetry_auto(V, F)
    tri = V[F]
    p = panel_permutations(tri.mean(axis=1), tri.reshape(-1, 9), g, strict=False)
    keep = np.flatnonzero(p[:, 0] >= 0)
    return g.name, SymmetryGroup(g.elements[keep], g.center).name

h = load(path)
out = {}
options = json.loads(sys.argv[4]) if len(sys.argv) > 4 else {}
if options:  # a variant of the fitting, in this child only (e.g. {"symmetrize": false})
    import functools
    import bem.convergence
    import hulls.adapt
    if "max_thinning" in options:  # fan even polygons whose fan is thinner (symmetric_triangulation)
        hulls.adapt.symmetric_triangulation = functools.partial(hulls.adapt.symmetric_triangulation,
                                                                max_thinning=float(options.pop("max_thinning")))
    bem.convergence.fit_panels = functools.partial(hulls.adapt.fit_panels, **options)
if mode == "fit":
    from hulls.adapt import fit_panels
    out["raw"] = [h.n_panels, *groups(h)]
    try:  # the default run cuts flat quads split along one diagonal before fitting (hulls.quads)
        from hulls.quads import split_flipped_quads
        h = split_flipped_quads(h).hull
    except ImportError:
        pass
    out["quads"] = [h.n_panels, *groups(h)]
    t0 = time.perf_counter()
    f = fit_panels(h, 6000, warn=False, **options)
    out["fit_s"] = time.perf_counter() - t0
    out["fit"] = [f.panels_after, *groups(f.hull)]
    out["dV"] = f.hull.volume / h.volume - 1.0
    import hashlib
    out["sha"] = hashlib.sha1(np.asarray(f.hull.vertices).tobytes() + np.asarray(f.hull.faces).tobytes()).hexdigest()[:8]
else:
    from bem.convergence import converged_added_mass
    t0 = time.perf_counter()
    r = converged_added_mass(h, rho=1025.0)
    out["time"] = time.perf_counter() - t0
    out["levels"] = [[lv.panels, lv.result.diagnostics.method] for lv in r.levels]
    out["error_pct"] = 100.0 * r.max_relative_error
    out["summary"] = r.summary()
for line in open("/proc/self/status"):
    if line.startswith("VmHWM"):
        out["peak_mb"] = int(line.split()[1]) / 1024
print("RESULT " + json.dumps(out))
"""


def child(code_root: Path, mode: str, mesh: str, repair: bool, options: str = "{}") -> dict:
    """One case in a child process with ``code_root`` first on the path: the parsed RESULT line.

    ``options``: JSON keywords for hulls.adapt.fit_panels (in the fit and in the default run)."""
    env = dict(os.environ, PYTHONPATH=str(code_root))
    if code_root.resolve() != ROOT.resolve():  # another checkout: its kernels in a cache of its own
        env["NUMBA_CACHE_DIR"] = str(Path("/tmp") / f"numba_{code_root.name}")
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _CHILD, mode, mesh, "1" if repair else "0", options], capture_output=True,
                          text=True, cwd=code_root, env=env)
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            out = json.loads(line[7:])
            out["wall"] = time.perf_counter() - t0
            return out
    return {"error": (done.stderr.strip().splitlines() or ["no output"])[-1]}


def _levels(r: dict) -> str:
    if "levels" not in r:
        return r.get("error", "?")
    short = {"symmetric": "sym", "direct": "dense"}
    return " -> ".join(f"{n} {short.get(m.split(':')[0], m)}{':' + m.split(':')[1] if ':' in m else ''}"
                       for n, m in r["levels"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", nargs="?", type=Path, help="folder of the published meshes")
    parser.add_argument("--before", type=Path, help="checkout of the code before the change (optional)")
    parser.add_argument("--fit-only", action="store_true", help="groups and fitting only, no solves")
    parser.add_argument("--quick", action="store_true", help="generated meshes, fit only")
    parser.add_argument("--no-symmetrize", action="store_true",
                        help="also run this checkout with fit_panels(symmetrize=False) (bisection only)")
    parser.add_argument("--fan-all", action="store_true",
                        help="also run this checkout fanning every flat polygon that breaks a symmetry "
                             "(symmetric_triangulation max_thinning=inf: long quads too)")
    parser.add_argument("--only", nargs="*", help="only these file names")
    args = parser.parse_args(argv)
    if args.quick:
        cases = {"trimesh:cylinder(radius=0.1, height=1.5, sections=16)": False,
                 "trimesh:cone(radius=0.2, height=1.0, sections=12)": False}
        args.fit_only = True
    elif args.folder is None:
        parser.error("give the folder of the meshes, or --quick")
    else:
        cases = {str(args.folder / name): repair for name, repair in FILES.items()}
        if args.only:
            cases = {k: v for k, v in cases.items() if Path(k).name in args.only}
    codes = [("after", ROOT, "{}")]
    if args.fan_all:
        codes.append(("fanall", ROOT, json.dumps({"max_thinning": "inf"})))
    if args.no_symmetrize:
        codes.append(("nosym", ROOT, json.dumps({"symmetrize": False})))
    if args.before:
        codes.append(("before", args.before.resolve(), "{}"))
    for _, code, _ in codes:  # compile (numba, cached per checkout) outside the timed runs
        child(code, "fit" if args.fit_only else "run", "gen:sphere(1.0, 200)", False)
    print("groups: vert = of the vertex set, panel = the part that maps panels onto panels (the solver folds "
          "over it); times under load (2 shared cores)")
    print(f"{'mesh':28s} {'code':6s} {'raw N':>6s} {'raw vert/panel':>16s} {'quads N':>7s} {'panel':>6s} {'fit6000 N':>9s} "
          f"{'fit vert/panel':>16s} {'dV':>9s} {'sha':8s} | {'time s':>7s} {'peak MB':>8s} {'err %':>6s} levels")
    for mesh, repair in cases.items():
        for label, code, options in codes:
            fit = child(code, "fit", mesh, repair, options)
            run = {} if args.fit_only else child(code, "run", mesh, repair, options)
            if "error" in fit:
                print(f"{Path(mesh).name[:28]:28s} {label:6s} {fit['error']}")
                continue
            solve = "" if args.fit_only else (
                f"{run.get('time', float('nan')):7.1f} {run.get('peak_mb', float('nan')):8.0f} "
                f"{run.get('error_pct', float('nan')):6.2f} {_levels(run)}")
            print(f"{Path(mesh).name[:28]:28s} {label:6s} {fit['raw'][0]:6d} {fit['raw'][1] + '/' + fit['raw'][2]:>16s} "
                  f"{fit['quads'][0]:7d} {fit['quads'][2]:>6s} "
                  f"{fit['fit'][0]:9d} {fit['fit'][1] + '/' + fit['fit'][2]:>16s} {fit['dV']:9.1e} {fit['sha']} | {solve}",
                  flush=True)
            if run.get("summary"):
                print(f"{'':36s}{run['summary']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
