"""How far the smooth reconstruction of a mesh file is from the body, and whether the estimate covers it.

``converged_added_mass(hull, geometry="smooth")`` converges to the surface that
:func:`hulls.refine.refine_smooth` reconstructs from the mesh vertices; its ladder estimate
alone does not include that surface's own distance from the body (issue #13, item 3):
:func:`bem.convergence.reconstruction_error` adds it. This study checks the total on mesh
files of bodies with exact tensors (Lamb's ellipsoids, built as a user's file: vertices on
the body, no generator behind the ladder; ring meshes of hulls.ellipsoid and affinely scaled
icospheres, two triangulations), against two candidates that did not work, kept for the record:

* ``geom``: ``|A1 - A0| / |V1 - V0| * U`` per entry: the ladder's first step gives the tensor's
  response to the sagitta moves (dA) per volume moved (dV), and ``U`` is the area-weighted
  distance between the level-1 vertices of two reconstructions of the same vertices (the
  cubic-fit normals against Max's normals alone);
* ``max``: the same two reconstructions compared through the tensor, ``|A1 - A1(Max's normals)|``
  (one extra solve at level-1 size).

Columns: case, the ladder's panels, the true error of the smooth result against Lamb (worst
significant diagonal term, %, judged as in :func:`bem.convergence.relative_to_blocks`), the
reconstruction's part of it (the smooth finest level against the same triangulation refined
onto the exact ellipsoid, :func:`hulls.generators.refine_ellipsoid`), the ladder's estimate and
the reconstruction estimate (worst term, %; 0 where the ladder has two levels and does not
make it), then min..max over the significant diagonal terms
of estimate / true error for the ladder alone, ladder + geom, ladder + max and the total
(``error_estimate``), and the total's worst term over the worst true error. An estimate that
works has every min >= 1.

    python benchmarks/bench_reconstruction.py            # 24 cases, ~4 minutes on 2 cores under load
    python benchmarks/bench_reconstruction.py --quick    # the ring meshes of 320 panels
"""

from __future__ import annotations

import os
import sys
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

RHO = 1025.0
AXES = ((1.0, 1.0, 1.0), (3.0, 1.0, 0.5), (6.0, 1.0, 1.0), (1.0, 1.0, 0.3))


def cases(quick: bool):
    """(name, vertices, faces, axes): ring meshes (hulls.ellipsoid) and affinely scaled icospheres."""
    import trimesh

    import hulls

    for n, subdivisions in ((320, 2), (1280, 3), (5000, 4)):
        for axes in AXES:
            tag = "x".join(f"{a:g}" for a in axes)
            h = hulls.ellipsoid(axes, n)
            yield f"ring {tag} {h.n_panels}", np.array(h.vertices), np.array(h.faces), axes
            if quick:
                continue
            ico = trimesh.creation.icosphere(subdivisions=subdivisions)
            yield f"ico {tag} {len(ico.faces)}", np.array(ico.vertices) * np.array(axes), np.array(ico.faces), axes
        if quick:  # the 320-panel ring meshes: a smoke run
            return


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n,) a third of the area of the triangles around each vertex, m^2."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    out = np.zeros(len(vertices))
    np.add.at(out, faces.reshape(-1), np.repeat(area / 3.0, 3))
    return out


def _ratio_range(ratio: np.ndarray, terms: np.ndarray) -> str:
    r = ratio[terms]
    return f"{r.min():5.2f}..{r.max():5.2f}"


def main(argv=None) -> int:
    import argparse

    from bem import added_mass
    from bem.convergence import converged_added_mass, relative_to_blocks
    from hulls.generators import refine_ellipsoid
    from hulls.mesh import validate_hull
    from hulls.refine import _split_smooth
    from kirchhoff.lamb import lamb_ellipsoid

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the ring meshes of 320 panels only")
    ap.add_argument("--max-panels", type=int, default=20480, help="largest level (default 20480)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    head = (f"{'case':<18} {'levels':<18} {'true %':>7} {'recon %':>8} {'ladder %':>9} {'r.est %':>8} | "
            f"{'ladder':>12} {'+geom':>12} {'+max':>12} {'total':>12} {'worst':>6}")
    print(head)
    print("-" * len(head))
    for name, V, F, axes in cases(args.quick):
        hull = validate_hull(V, F, name=name.replace(" ", "_"))
        conv = converged_added_mass(hull, tol=None, geometry="smooth", max_panels=max(args.max_panels, hull.n_panels),
                                    min_levels=3, rho=RHO)
        a = [lv.result.matrix for lv in conv.levels]
        finest = np.diag(a[-1])
        exact = np.diag(lamb_ellipsoid(axes, rho=RHO).matrix)
        exact_geometry = np.diag(added_mass(refine_ellipsoid(hull, axes, levels=len(a) - 1), rho=RHO).matrix)
        true = np.abs(finest - exact)
        recon = np.abs(finest - exact_geometry)
        # None with two levels (level 1 is the finest; the estimate says the term is missing)
        recon_estimate = np.zeros(6) if conv.reconstruction_error is None else np.diag(conv.reconstruction_error)
        total = np.diag(conv.error_estimate)
        ladder = total - recon_estimate
        # the candidates that did not work: geometric spread of two reconstructions at level 1 times the
        # ladder's sensitivity to moving the surface, and the same two reconstructions through the tensor
        v1, f1, _, _ = _split_smooth(np.array(hull.vertices), np.array(hull.faces), 60.0)
        v1_max, f1_max, _, _ = _split_smooth(np.array(hull.vertices), np.array(hull.faces), 60.0, cubic_fit=False)
        spread_volume = float(np.sum(np.linalg.norm(v1 - v1_max, axis=1) * vertex_areas(v1, f1)))
        d_volume = abs(conv.levels[1].hull.volume - conv.levels[0].hull.volume)
        geom = np.abs(np.diag(a[1] - a[0])) / d_volume * spread_volume
        a1_max = np.diag(added_mass(validate_hull(v1_max, f1_max, name="max_normals"), rho=RHO).matrix)
        spread_max = np.abs(np.diag(a[1]) - a1_max)
        terms = conv.significant
        pct = [100.0 * float(np.max(relative_to_blocks(a[-1], np.diag(e), RHO)[terms]))
               for e in (true, recon, ladder, recon_estimate, total)]
        ratios = [_ratio_range(est / true, terms) for est in (ladder, ladder + geom, ladder + spread_max, total)]
        levels = "->".join(str(lv.panels) for lv in conv.levels)
        print(f"{name:<18} {levels:<18} {pct[0]:>7.3f} {pct[1]:>8.3f} {pct[2]:>9.3f} {pct[3]:>8.3f} | "
              + " ".join(f"{r:>12}" for r in ratios) + f" {pct[4] / pct[0]:>6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
