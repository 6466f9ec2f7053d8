"""A finer reference for the --unseen NACA 0012 fin of bench_estimate.py (its J2, the in-plane rotation).

The fin's ladder (bench_estimate.py --unseen) ends at a 11136-panel level; its reference level (44544 panels,
folded on the fin's two mirrors) did not put J2 in its asymptotic range, so J2's reference was that level's
value. Here the same polyhedron (the fin's facets are planar: any triangulation of them is the same body) is
also triangulated symmetrically by hand: every side quad, ``nz`` spanwise strips, cut at its centre into four
triangles, the flat tips fanned from the same point as the input's, so that every 4x split keeps both mirrors
and the levels fold on a group of order 4. Two families are printed, level by level, with the Richardson value
(order measured) of each family's last three levels and the ladder's estimate / true error of J2 against each.

    python benchmarks/bench_fin_reference.py   # bases 480, 1120, 1440 panels, 4 levels each: up to 71680 panels, 10 GB
    python benchmarks/bench_fin_reference.py --quick                 # a small ladder and 480 -> 7680 (smoke run)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

RHO = 1025.0
TERMS = ("J1", "J2", "J3", "M1", "M2", "M3")


def symmetric_fin(nz: int = 3, chord=1.0, span=3.0, n=40, t=0.12):
    """The polyhedron of bench_estimate._naca_fin, its side quads cut at their centres (both mirrors kept)."""
    from hulls import validate_hull

    beta = np.linspace(0, np.pi, n + 1)
    x = 0.5 * (1 - np.cos(beta)) * chord
    xc = x / chord
    yt = 5 * t * chord * (0.2969 * np.sqrt(xc) - 0.1260 * xc - 0.3516 * xc**2 + 0.2843 * xc**3 - 0.1036 * xc**4)
    yt[-1] = 0.0
    poly = np.vstack([np.c_[x[::-1], yt[::-1]][:-1], np.c_[x, -yt][:-1]])
    m = len(poly)
    zs = np.linspace(-0.5 * span, 0.5 * span, nz + 1)
    V = [np.c_[poly, np.full(m, z)] for z in zs]
    base = m * (nz + 1)
    centres, F = [], []
    for k in range(nz):
        for i in range(m):
            j = (i + 1) % m
            a, b_, c, d = k * m + i, k * m + j, (k + 1) * m + j, (k + 1) * m + i
            ci = base + len(centres)
            centres.append(0.25 * (V[k][i] + V[k][j] + V[k + 1][j] + V[k + 1][i]))
            F += [[a, b_, ci], [b_, c, ci], [c, d, ci], [d, a, ci]]
    lo, hi = base + len(centres), base + len(centres) + 1
    for i in range(m):
        j = (i + 1) % m
        F += [[lo, j, i], [hi, nz * m + i, nz * m + j]]
    verts = np.vstack(V + [np.array(centres), [[0.35 * chord, 0.0, zs[0]], [0.35 * chord, 0.0, zs[-1]]]])
    F = np.array(F)
    # orient outward: a side triangle's normal points away from the chord line's side it lies on
    tri = verts[F]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = tri.mean(axis=1) - np.array([0.35 * chord, 0.0, 0.0])
    flip = np.einsum("ij,ij->i", nrm, out) < 0.0
    F[flip] = F[flip][:, ::-1]
    return validate_hull(verts, F, name="naca0012_fin_symmetric")


def main(argv=None) -> int:
    import bem
    import bench_estimate as be
    from bem.convergence import converged_added_mass, estimate_from_levels, relative_to_blocks
    from bem.solver import solve_plan
    from hulls.refine import refine_flat

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, default=4, help="levels of the symmetric family")
    ap.add_argument("--nz", type=int, nargs="+", default=[1, 3, 4],
                    help="spanwise strips of each symmetric family's base (one family each)")
    ap.add_argument("--max-gb", type=float, default=12.0, help="no solve holding more than this (GB; 24 GiB here: 17 GB failed)")
    ap.add_argument("--quick", action="store_true", help="a ladder to 3000 panels, the symmetric family 480 -> 7680")
    args = ap.parse_args(argv)
    if args.quick:
        args.levels, args.nz = 3, [1]
    warnings.simplefilter("ignore")
    hull = be.unseen_hull("naca0012_fin")
    bem.added_mass(be.case_hull("sphere")[0], symmetry=None)  # kernels loaded
    limits = {"max_panels": 3000} if args.quick else {"level_memory": 8 * 24000**2 // 16,
                                                        "level_work": 24000**2 // 16}  # as bench_estimate --unseen
    conv = converged_added_mass(hull, **limits, rho=RHO)
    ladder = np.diag(conv.matrix)
    est = np.diag(conv.error_estimate)
    print(f"ladder: {conv.summary()}")

    def run(family, h, levels):
        mats = []
        for _ in range(levels):
            plan = solve_plan(h)
            if plan.memory_bytes > args.max_gb * 1e9:
                print(f"  {family} {h.n_panels}: would hold {plan.memory_bytes / 1e9:.1f} GB, skipped")
                break
            t0 = time.perf_counter()
            r = bem.added_mass(h, symmetry="auto", rho=RHO)
            mats.append(r.matrix)
            print(f"  {family} {h.n_panels} panels (group order {plan.group_order}, {plan.memory_bytes / 1e9:.2f} GB,"
                  f" {time.perf_counter() - t0:.1f} s): " + ", ".join(f"{TERMS[k]} {r.matrix[k, k]:.6g}" for k in range(6)),
                  flush=True)
            h = refine_flat(h)
        return mats

    fams = {"ladder": [lv.result.matrix for lv in conv.levels]
            + (run("ladder", refine_flat(conv.finest.hull), 1) if not args.quick else []),
            **{f"symmetric nz={nz}": run(f"symmetric nz={nz}", symmetric_fin(nz), args.levels) for nz in args.nz}}
    for family, mats in fams.items():
        if len(mats) < 3:
            continue
        d = np.diff([np.diag(a) for a in mats], axis=0)
        print(f"{family}: differences of J2 between levels: " + ", ".join(f"{x:.4g}" for x in d[:, 1]))
        _, order, steady, extrapolated = estimate_from_levels(mats[-3:])
        ref = np.diag(extrapolated)
        true = np.abs(ladder - ref)
        rel_true = relative_to_blocks(conv.matrix, np.diag(true), RHO)
        print(f"{family}: reference = Richardson of its last three levels; asymptotic "
              + ", ".join(f"{TERMS[k]} {'yes' if np.diag(steady)[k] else 'no'}" for k in range(6)))
        print("  " + "; ".join(f"{TERMS[k]} ref {ref[k]:.6g}, est {100 * conv.relative_error[k]:.3g} %, true "
                               f"{100 * rel_true[k]:.3g} %, est/true {est[k] / max(true[k], 1e-300):.2f}"
                               for k in range(6)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
