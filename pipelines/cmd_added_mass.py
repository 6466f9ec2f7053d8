"""``kbem added-mass``: the fluid added-mass tensor of one hull (a mesh file or a generated hull)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

from hulls.units import UnitsWarning  # re-exported: the warning kbem gives for an implausible size
from kirchhoff.errors import InputError, KbemError
from pipelines.options import add_mesh_file_arguments, mesh_file_option_error, warn_implausible_rho
from pipelines.options import parse_point  # re-exported: kbem's --point syntax

__all__ = ["add_subparser", "parse_point", "parse_params", "parse_memory", "hull_from_args", "add_hull_arguments",
           "extrapolate", "UnitsWarning"]

log = logging.getLogger(__name__)


HELP = """Compute the 6x6 fluid added-mass tensor of a closed hull by the boundary-element method.

The hull is either a mesh file (STL, OBJ, PLY, OFF, GLB, ... in metres, closed, normals out of the
body) or a generated hull (--hull). The tensor is printed as a labelled table and, with --json, written
to a file. Unbounded ideal fluid of density --rho; the body moves with Omega = (omega, v) about --point.
"""


def add_hull_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments shared by every command that takes one hull."""
    p.add_argument("mesh", nargs="?", type=Path, help="mesh file in metres (STL, OBJ, PLY, OFF, GLB, ...); omit with --hull")
    # its own dest: argparse would reset a shared one to None from the empty optional positional
    p.add_argument("--mesh", dest="mesh_option", type=Path, default=None, metavar="FILE",
                   help="the mesh file, as an option (the same as giving FILE as the first argument)")
    p.add_argument("--hull", metavar="NAME", help="generate a hull instead of reading a file: sphere, ellipsoid, spheroid, capsule, myring, screw_shell")
    p.add_argument("--axes", metavar="A,B,C", help="ellipsoid semi-axes along x, y, z in m (with --hull ellipsoid), e.g. 3,1,0.5")
    p.add_argument("--radius", type=float, metavar="R", help="radius in m (sphere, capsule)")
    p.add_argument("--panels", type=int, metavar="N", help="target number of triangular panels of a generated hull (default: the generator's)")
    p.add_argument("--scale", type=float, metavar="FACTOR",
                   help="multiply the mesh file's coordinates by FACTOR (after --units) to get metres")
    add_mesh_file_arguments(p)
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="any other generator parameter, repeatable, lengths in m and angles in degrees, e.g. --param diameter=0.19")


def add_subparser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("added-mass", help="6x6 fluid added-mass tensor of a hull", description=HELP,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_hull_arguments(p)
    p.add_argument("more_meshes", nargs="*", type=Path, default=[], metavar="MESH2",
                   help="further mesh files, with --bodies separate: each file one body moving on its own, named by "
                        "its file stem (kbem added-mass a.stl b.stl --bodies separate); same --units/--scale/--repair")
    p.add_argument("--coarsen", type=int, default=None, metavar="N",
                   help="decimate the mesh file to about N panels first (quadric error metric: flat faces stay flat, "
                        "sharp edges sharp; hulls.decimate), reporting the volume and area change: for a mesh too "
                        "fine for the --tol ladder's refinements, which then gives it an error estimate (of the "
                        "coarser polyhedron)")
    p.add_argument("--rho", type=float, default=1025.0, metavar="KG_M3", help="fluid density in kg/m^3 (default 1025, sea water)")
    p.add_argument("--point", default="0,0,0", metavar="X,Y,Z|centroid",
                   help="reference point O in body coordinates, m, or 'centroid' for the volume centroid (default 0,0,0)")
    p.add_argument("--order", choices=("seed", "marine"), default="seed",
                   help="order of the printed table: seed = thesis (p, q, r, u, v, w) i.e. [[J, D], [D^T, M]]; "
                        "marine = (u, v, w, p, q, r) i.e. [[M, D^T], [D, J]]. The JSON is always in seed order.")
    p.add_argument("--method", choices=("auto", "direct", "gmres", "symmetric", "hmatrix", "matrix-free", "fmm"), default="auto",
                   help="solver: auto (chosen from the panel count, the symmetry and the free memory; the choice is "
                        "printed), direct (dense LU), gmres (dense, second-kind equation), symmetric (fundamental part "
                        "of a mirror/rotation-symmetric mesh), hmatrix (compressed far field, O(N log N) memory: auto's choice where the "
                        "dense matrix does not fit), matrix-free or fmm (O(N) memory; direct far-field sum, or fmm3dpy)")
    p.add_argument("--symmetry", default="auto", metavar="auto|none|SPEC",
                   help="symmetry group used to symmetrise the tensor: auto = detected from the mesh, none, or declared "
                        "(e.g. 'xy,xz', 'c3:x'); the raw tensor is reported beside it")
    p.add_argument("--json", type=Path, metavar="OUT.json", help="write the result as JSON (seed order, SI units) to this file")
    p.add_argument("--npz", type=Path, metavar="OUT.npz", help="write the solution (mesh, surface potentials, tensor) as NPZ, for `kbem view`")
    p.add_argument("--rrd", type=Path, metavar="OUT.rrd",
                   help="write a rerun recording: the hull coloured by each mode's surface potential, the surface "
                        "pressure, velocity arrows and streamlines for --motion")
    p.add_argument("--motion", default=None, metavar="P,Q,R,U,V,W",  # None: surge at 1 m/s
                   help="body motion Omega = (omega rad/s, v m/s) drawn in the --rrd recording (default surge at 1 m/s)")
    p.add_argument("--max-memory", metavar="SIZE",
                   help="memory budget of the solve, e.g. 4G, 512M, 2GiB (k, M, G, T: powers of 1000; KiB, MiB, "
                        "GiB, TiB: of 1024; a plain number: bytes): --method auto picks a solver whose plan fits "
                        "in it (default: 60 %% of the memory free when the solve starts); with --tol it can lower the "
                        "ladder's 4.6 GB per level, not raise it")
    p.add_argument("--progress", action="store_true", help="show progress bars for assembly and solve")
    p.add_argument("--extrapolate", action="store_true",
                   help="Richardson-extrapolate in 1/N (bem.extrapolation): a generated hull is solved also at "
                        "about --panels / 4 panels; a mesh file also refined to 4x its panels onto the smooth "
                        "surface its vertices sample (sharp edges kept, see --crease-angle; the fine solve costs "
                        "4-16x the mesh's). The table and the JSON 'matrix' are the extrapolated tensor, with "
                        "both panel counts and the per-term error estimate. With --boundary both meshes are solved "
                        "beside the same planes")
    p.add_argument("--tol", default=None, metavar="TOL|none",
                   help="relative tolerance of every diagonal term's error estimate, e.g. 1%% or 0.01 (default 2%%, "
                        "the estimate being 2-3x above the true error on the validation bodies): the panels are "
                        "fitted to the geometry (flat splits, the polyhedron unchanged), then solved on nested 4x "
                        "refinements until the error estimate (measured convergence order over three levels) is "
                        "below it or the memory (4.6 GB per level, or a lower --max-memory), the assembly work (a dense "
                        "24000-panel level's) or --max-panels stops it; the "
                        "table gives the estimate and the JSON 'error_estimate'. 'none': one plain solve of the mesh "
                        "as given, no estimate")
    p.add_argument("--geometry", choices=("auto", "flat", "smooth"), default="auto",
                   help="with --tol: the body the refinements converge to: flat = the polyhedron exactly as given "
                        "(the creases of a box, a fin or a plate are real), smooth = the smooth surface the vertices "
                        "sample (a round hull's facets are an approximation of it; edges sharper than --crease-angle "
                        "kept; the estimate includes the reconstructed surface's own error). auto (default): flat for a mesh file (its polyhedron is the one geometry known for "
                        "sure), smooth for a generated hull (its body is smooth by construction)")
    p.add_argument("--max-panels", type=int, default=None, metavar="N",
                   help="with --tol: no level larger than N panels, at least the mesh's own (default: no panel cap; every level's solve is "
                        "kept under 4.6 GB, or a lower --max-memory, and the assembly work of a dense 24000-panel level: "
                        "24000 panels without symmetry, more on a mesh that folds on a symmetry). Given, levels beyond "
                        "those budgets, up to N, are solved by the hierarchical matrix (bem.hmatrix) within --max-memory "
                        "or 60%% of the free memory: minutes each (a 190976-panel level took 224 s and 8.6 GB)")
    p.add_argument("--thin-sheet", action="store_true",
                   help="solve the mesh file as a zero-thickness sheet (bem.thin_sheet, doublet panels): an open sheet "
                        "(a fin, a plate's mid-surface) or a closed flat plate, whose mid-surface is taken; for a plate "
                        "thinner than 1/20 of its width, on which the closed-body BEM is far off with panels longer "
                        "than its thickness, and slow to converge. Solved twice (the sheet refined to --sheet-panels, "
                        "and 4x) for the error estimate; the thickness itself is left out")
    p.add_argument("--sheet-panels", type=int, default=None, metavar="N",
                   help="with --thin-sheet: the coarse level has at least N panels (default 400), the fine one about "
                        "4N; the time grows like N^3 (4N = 1600 panels: about 1 s, 8000: 30 s)")
    p.add_argument("--crease-angle", type=float, default=None, metavar="DEG",
                   help="with --extrapolate on a mesh file, or the --tol ladder (--geometry smooth refinements, "
                        "the flat run's note on round facets): facets meeting at more than DEG degrees (0-180) are "
                        "a sharp edge of the body, left sharp by the refinement (default 60)")
    p.add_argument("--export", metavar="TARGET", default=None,
                   help="also write the tensor for a simulator, as `kbem export --to TARGET` (gazebo, gazebo-plugin, "
                        "uuv-simulator, mss, pvs, modelica, wamit, capytaine-netcdf; see `kbem export --help`)")
    p.add_argument("--export-out", type=Path, default=None, metavar="FILE",
                   help="file for --export (default: the --json name, else the hull's name, with the target's suffix)")
    p.add_argument("--export-point", default=None, metavar="origin|centroid|as-computed|X,Y,Z",
                   help="reference point of the --export file (default: the target's)")
    from pipelines.cmd_export import add_export_arguments

    add_export_arguments(p, prefix="export-")
    p.add_argument("--boundary", action="append", default=[], metavar="NAME:AXIS=VALUE[:high|:low]",
                   help="a plane beside the hull, by images (bem.boundaries), repeatable: seabed:z=-12, wall:y=3 "
                        "(rigid, dphi/dn = 0), surface:z=0 (phi = 0, the high-frequency free surface; surface:z=0:low "
                        "is the rigid lid); body axes, m. Two parallel planes: an image series truncated at "
                        "--image-tol. The tensor then depends on the position. Solved folded on the symmetry the "
                        "planes leave the hull (a seabed keeps the mirrors perpendicular to it), dense where none is "
                        "left; --method symmetric, direct or gmres forces one")
    p.add_argument("--sweep", metavar="NAME:AXIS=START..STOP:COUNT",
                   help="the tensor against a plane's position, e.g. seabed:z=-0.6..-5:24 (24 positions, m); --json "
                        "(COUNT 4 or more) writes the table that `kbem simulate` takes ([hull.fluid] sweep = FILE)")
    p.add_argument("--bodies", choices=("rigid", "separate"), default="rigid",
                   help="a mesh of several closed parts: rigid = one body (default), separate = each part (or each mesh "
                        "file, MESH MESH2 ...) moves on its own: the 6N x 6N tensor with every coupling block (--point centroid: each part about its own "
                        "volume centroid; X,Y,Z: all about that point)")
    p.add_argument("--image-tol", type=float, default=None, metavar="TOL",
                   help="truncation of an image series (two parallel planes), relative to the unbounded tensor "
                        "(default 1e-3)")
    p.set_defaults(func=run)
    return p


_MEMORY_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "m": 10**6, "mb": 10**6, "g": 10**9, "gb": 10**9,
                 "t": 10**12, "tb": 10**12, "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40}


def parse_memory(text: str | None, option: str = "--max-memory") -> int | None:
    """A memory size like '4G', '512M', '2GiB' or '1e9' -> bytes (int); None -> None."""
    import re

    if text is None:
        return None
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:e[0-9]+)?)\s*([a-z]*)\s*", str(text).lower())
    factor = _MEMORY_UNITS.get(match.group(2)) if match else None
    value = float(match.group(1)) * factor if factor is not None else float("nan")
    if not (np.isfinite(value) and value >= 1):
        raise InputError(f"{option} must be a memory size like 4G, 512M or 2GiB (k, M, G, T: powers of 1000; "
                         f"KiB, MiB, GiB, TiB: of 1024); got {text!r}.")
    return int(value)


def parse_motion(text: str) -> np.ndarray:
    """Six numbers (omega in rad/s, v in m/s), seed order."""
    try:
        values = np.array([float(x) for x in text.split(",")])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (6,) or not np.all(np.isfinite(values)) or not np.any(values):
        raise InputError(f"--motion must be six finite numbers p,q,r,u,v,w (rad/s, m/s), not all zero (the recording "
                         f"draws the flow of this motion), like 0,0,0,1,0,0; got {text!r}.")
    return values


def _number_or_list(text: str):
    parts = [x.strip() for x in text.split(",")]
    try:
        nums = [float(x) for x in parts]
    except ValueError:
        return text
    nums = [int(x) if x.is_integer() and "." not in p and "e" not in p.lower() else x for x, p in zip(nums, parts)]
    return nums[0] if len(nums) == 1 else tuple(nums)


def parse_params(items: list[str]) -> dict:
    """Parse repeated ``--param KEY=VALUE`` into a dict of numbers, tuples or strings."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise InputError(f"--param must look like KEY=VALUE (e.g. diameter=0.19); got {item!r}.")
        if key.strip() in out:
            raise InputError(f"--param {key.strip()} is given twice; give each parameter once.")
        out[key.strip()] = _number_or_list(value.strip())
    return out


def resolve_mesh_option(args) -> None:
    """Move ``--mesh FILE`` into ``args.mesh`` (the positional MESH); a file also given as MESH comes after it,
    as a further body (MESH2: refused without --bodies separate)."""
    option = getattr(args, "mesh_option", None)
    if option is None:
        return
    if getattr(args, "mesh", None) is not None:
        args.more_meshes = [args.mesh, *(getattr(args, "more_meshes", None) or [])]
    args.mesh, args.mesh_option = option, None


def hull_from_args(args):
    """The Hull named by the command line: a mesh file or a generated hull."""
    import hulls

    resolve_mesh_option(args)
    if args.mesh is not None and args.hull is not None:
        raise InputError("Give either a mesh file or --hull NAME, not both.")
    if args.mesh is None and args.hull is None:
        raise InputError("No hull given: pass a mesh file (e.g. hull.stl) or --hull NAME (e.g. --hull ellipsoid --axes 3,1,0.5).")
    for option in ("scale", "units", "repair", "up_axis"):
        if getattr(args, option, None) not in (None, False) and args.mesh is None:
            raise mesh_file_option_error(option.replace("_", "-"))
    generator_only = [name for name in ("axes", "radius", "panels") if getattr(args, name) is not None] + (["param"] if args.param else [])
    if args.mesh is not None:
        if generator_only:
            raise InputError(f"--{generator_only[0]} only applies to a generated hull (--hull NAME), not to a mesh file.")
        if args.scale is not None and not (np.isfinite(args.scale) and args.scale > 0):
            raise InputError(f"--scale must be a positive factor (0.001 for millimetres), got {args.scale}.")
        load = dict(units=getattr(args, "units", None), scale=args.scale, repair=getattr(args, "repair", False),
                    up_axis=getattr(args, "up_axis", None))
        if getattr(args, "bodies", "rigid") != "separate" or getattr(args, "more_meshes", None):
            return hulls.load_hull(args.mesh, **load)
        # --bodies separate on one file: its parts are the bodies, not "one rigid vehicle" (the loader's note, a
        # warning of its own category that carries the note as the hull keeps it); every other warning is given
        import dataclasses
        import warnings

        from hulls.errors import OneRigidVehicleWarning

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            hull = hulls.load_hull(args.mesh, **load)
        notes = [w.message.note for w in caught if issubclass(w.category, OneRigidVehicleWarning)]
        for w in caught:
            if not issubclass(w.category, OneRigidVehicleWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        return dataclasses.replace(hull, warnings=tuple(w for w in hull.warnings if w not in notes))
    return hulls.generate(args.hull, **generator_params(args))


def _coarsened(args, hull, more_files):
    """The hull of ``--coarsen N``: the mesh file decimated (hulls.decimate.coarsen), its note in ``hull.warnings``."""
    from hulls import MeshError
    from hulls.decimate import coarsen

    if args.mesh is None:
        raise InputError("--coarsen decimates a mesh file; a generated hull takes its panel count from --panels.")
    if more_files or getattr(args, "bodies", "rigid") == "separate":
        raise InputError("--coarsen decimates one rigid vehicle's mesh file; with --bodies separate give the bodies' "
                         "files coarse already (the decimation would not keep the parts as they are named).")
    try:
        args.coarsened = coarsen(hull, args.coarsen)
    except MeshError as exc:
        raise InputError(str(exc)) from None
    return args.coarsened.hull


def _coarsened_json(args) -> dict:
    """The JSON field ``coarsened`` of ``--coarsen`` (panels before and after, relative volume and area change)."""
    c = getattr(args, "coarsened", None)
    if c is None:
        return {}
    return {"coarsened": {"panels_before": c.panels_before, "panels_after": c.panels_after,
                          "volume_change": c.volume_change, "area_change": c.area_change, "note": c.message}}


def generator_params(args) -> dict:
    """The keyword parameters of the generated hull named by --hull, --axes, --radius, --panels, --param."""
    params = parse_params(args.param)
    for name in ("axes", "radius", "panels"):
        if getattr(args, name) is not None and name in params:
            raise InputError(f"--{name} and --param {name}=... both set the {name}; give one of them.")
    if args.axes is not None:
        axes = _number_or_list(args.axes)
        if not isinstance(axes, tuple) or len(axes) != 3:
            raise InputError(f"--axes must be three semi-axes in m like 3,1,0.5; got {args.axes!r}.")
        params["axes"] = tuple(float(a) for a in axes)
    if args.radius is not None:
        params["radius"] = args.radius
    if args.panels is not None:
        params["panels"] = args.panels
    return params


def extrapolate(args, hull, point, symmetry, solve=None):
    """Richardson extrapolation (bem.extrapolation) of --extrapolate: over the generator of --hull (fine:
    --panels, coarse: a quarter, nested where the body is known), or a mesh file and its smooth refinement.

    ``solve(hull) -> AddedMassResult`` replaces `bem.added_mass` with the options of the command line for
    both meshes (the solve beside planes of --boundary, pipelines.bounded).
    """
    import inspect

    import hulls
    from bem.extrapolation import extrapolated_added_mass

    # "auto": each mesh is projected on the group detected on it; a declared group (built on the
    # fine hull's centroid) is used for both
    group = "auto" if args.symmetry.strip().lower() == "auto" else symmetry
    options = {} if solve is not None else dict(rho=args.rho, point=point, method=args.method, progress=args.progress,
                                                symmetry=group, max_memory=parse_memory(args.max_memory))
    if args.hull is None:
        from bem.extrapolation import extrapolated_added_mass_of_mesh
        from hulls.refine import DEFAULT_CREASE_ANGLE_DEG

        crease = DEFAULT_CREASE_ANGLE_DEG if args.crease_angle is None else args.crease_angle
        return extrapolated_added_mass_of_mesh(hull, crease_angle_deg=crease, solve=solve, **options)
    params = generator_params(args)
    panels = params.pop("panels", None)
    if panels is None:
        panels = inspect.signature(hulls.GENERATORS[args.hull]).parameters["panels"].default
    return extrapolated_added_mass(lambda n: hulls.generate(args.hull, panels=n, **params), int(panels),
                                   refine=_nested_refinement(args.hull, params), solve=solve, **options)


#: --image-tol when not given: the image series' truncation, relative to the unbounded tensor.
IMAGE_TOL_DEFAULT = 1e-3


#: Smallest first level of a generated hull's ladder (below it the tips of a slender body are
#: not resolved and the levels are not yet in their asymptotic range).
MIN_FIRST_LEVEL = 250


def _generated_ladder(args, hull):
    """First level and exact refinement of a generated hull's ladder.

    For the ellipsoid family the ladder ends at the requested panel count: the generator at
    1/16 of it, refined twice onto the exact body (``refine_ellipsoid``), so the estimate costs
    about 1/16 + 1/256 of the solve itself. Other generators start at the requested mesh and
    refine onto its smooth reconstruction.
    """
    import hulls

    params = generator_params(args)
    params.pop("panels", None)
    exact = _nested_refinement(args.hull, params)
    if exact is None or hull.n_panels // 16 < MIN_FIRST_LEVEL:
        return hull, exact
    return hulls.generate(args.hull, panels=hull.n_panels // 16, **params), exact


def _nested_refinement(name: str, params: dict):
    """``refine(hull)`` for the ellipsoid family (sphere, spheroid, ellipsoid), else None.

    A nested refinement makes the Richardson pair share one error expansion (see
    `bem.extrapolation`); the other generators are extrapolated over two independent meshes.
    """
    import inspect

    import hulls
    from hulls.generators import refine_ellipsoid

    if name not in ("sphere", "spheroid", "ellipsoid"):
        return None
    bound = inspect.signature(hulls.GENERATORS[name]).bind_partial(**params)
    bound.apply_defaults()
    values = bound.arguments
    if name == "sphere":
        axes = (values["radius"],) * 3
    elif name == "spheroid":
        axes = (values["a"], values["b"], values["b"])
    else:
        axes = tuple(values["axes"])
    return lambda hull: refine_ellipsoid(hull, tuple(float(a) for a in axes))


#: --tol when not given: 2 % on the estimate (bem.convergence.DEFAULT_TOL).
DEFAULT_TOL_TEXT = "2%"


def parse_tol(text: str) -> float | None:
    """'none', '1%' or '0.01' -> None or a relative tolerance in (0, 1)."""
    t = text.strip().lower()
    if t == "none":
        return None
    try:
        value = float(t[:-1]) / 100.0 if t.endswith("%") else float(t)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and 0.0 < value < 1.0):
        raise InputError(f"--tol must be a relative tolerance like 1% or 0.01 (between 0 and 100 %), or none for "
                         f"one plain solve; got {text!r}.")
    return value


#: The smooth surface through a mesh's vertices holding this much more volume than its facets says the
#: facets approximate a round body (a 320-panel sphere: 3.2 %; a box: 0).
ROUND_BODY_VOLUME_CHANGE = 0.005


def _round_body_note(hull, crease_angle_deg) -> tuple[str, float] | None:
    """A note for the flat default on a mesh whose facets look like a round hull's, and the volume change.

    The flat geometry is the default for a mesh file because its error estimate bounds the error of
    a well-defined body, the polyhedron; the smooth surface's estimate has to add the error of the
    reconstruction itself, which on a coarse mesh can dominate (benchmarks/bench_reconstruction.py: a
    320-panel (3, 1, 0.5) ring-mesh ellipsoid, true error 10.8 %, estimated 17.9 % of which 16.4 % is
    the reconstruction's). But on a round hull the polyhedron is a few % below the
    body it stands for (the 320-panel sphere: 3.3 % low flat, 0.15 % smooth), so the user is told,
    with the measured volume the smooth surface adds. None for a faceted body (nothing added).
    """
    import warnings

    from hulls.refine import DEFAULT_CREASE_ANGLE_DEG, StretchedEdgeWarning, refine_smooth

    crease = DEFAULT_CREASE_ANGLE_DEG if crease_angle_deg is None else crease_angle_deg
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            smooth = refine_smooth(hull, crease_angle_deg=crease)
    except KbemError:  # too coarse to reconstruct: nothing to say about a smooth body
        return None
    change = float(smooth.volume / hull.volume - 1.0)
    if change < ROUND_BODY_VOLUME_CHANGE:
        return None
    head = (f"geometry    flat (the default for a mesh file): the polyhedron exactly as given, and the estimate is "
            f"its error. The smooth surface through its vertices (edges over {crease:g} deg kept sharp) holds "
            f"{100 * change:.2g} % more volume")
    if any(issubclass(w.category, StretchedEdgeWarning) for w in caught):
        # much of that volume may be a straight cylinder's long facets bulged on their ends' normals
        return (head + ", but part of it is the bulge of facets much longer than those at their ends (a straight "
                "cylinder stored as long quads, arced on normals the small facets beside it set): if those facets "
                "are straight, the polyhedron is the body there; --geometry smooth counts that bulge as uncertainty "
                "in its estimate", change)
    return (head + ": if the facets approximate a round hull, that hull's tensor is higher by a few % (a 320-panel "
            "sphere: 3.3 % low flat, 0.15 % smooth); --geometry smooth solves it, with an estimate that includes the "
            "reconstruction's own error", change)


def converge(args, hull, point, symmetry, tol: float, max_memory=None, solver=None):
    """The --tol ladder of ``hull`` (bem.convergence.converged_added_mass) as the options ask: (the
    :class:`bem.convergence.ConvergedAddedMass`, the note of :func:`_round_body_note` or None).

    ``solver(hull) -> AddedMassResult`` replaces the unbounded solve of every level (the planes of
    --boundary: pipelines.bounded); ``point`` m, ``symmetry`` as `_symmetry_from_arg` gives it,
    ``max_memory`` bytes or None.
    """
    from bem.convergence import converged_added_mass

    max_panels = None if args.max_panels is None else max(hull.n_panels, args.max_panels)
    crease = {} if args.crease_angle is None else {"crease_angle_deg": args.crease_angle}
    geometry = args.geometry if args.geometry != "auto" else ("flat" if args.mesh is not None else "smooth")
    start, exact = _generated_ladder(args, hull) if args.hull is not None and geometry == "smooth" else (hull, None)
    solve_kwargs = {} if solver is not None else dict(
        rho=args.rho, point=point, method=args.method, progress=args.progress, max_memory=max_memory,
        symmetry="auto" if symmetry is not None and args.symmetry.strip().lower() == "auto" else symmetry)
    conv = converged_added_mass(start, tol=tol, geometry=geometry, max_panels=max_panels, refine=exact,
                                solver=solver, **crease, **solve_kwargs)
    round_note = _round_body_note(hull, args.crease_angle) if geometry == "flat" and args.mesh is not None \
        and args.geometry == "auto" else None
    return conv, round_note


def _converge_report(args, hull, point, symmetry, tol, solver):
    """:func:`converge` with ``solver``, and its report text and JSON fields (for pipelines.bounded)."""
    conv, note = converge(args, hull, point, symmetry, tol, solver=solver)
    return conv, "\n".join(_estimate_lines(conv, note)), _estimate_json(conv, note)


def _estimate_lines(conv, round_note=None) -> list[str]:
    """The error-estimate table of a :class:`bem.convergence.ConvergedAddedMass`, and the flat-geometry note
    of :func:`_round_body_note` (None: none)."""
    from bem.convergence import SAFETY_FACTOR, SAFETY_FACTOR_TWO_LEVELS

    from pipelines.report import DIAGONAL, DIAGONAL_UNITS

    lines = ["", f"error estimate  {conv.summary()}"]
    if conv.quads is not None and conv.quads.message:
        lines.append(f"  {conv.quads.message}")
    if conv.fitted is not None:
        lines.append(f"  {conv.fitted.message}")
    elif conv.geometry == "flat" and conv.levels:
        lines.append(f"  panels not fitted: the mesh's {conv.levels[0].panels} panels are already as many as the first "
                     "level may have (its refinements must fit the memory and work budgets)")
    if conv.refanned:
        lines.append(f"  {conv.refanned}")
    if len(conv.levels) >= 2:
        diag, est, order = np.diag(conv.matrix), np.diag(conv.error_estimate), np.diag(conv.order)
        lines.append(f"  {'term':8} {'value':>14} {'estimate':>12} {'relative':>9} {'order':>6}  "
                     + "  ".join(f"{lv.panels:>10}" for lv in conv.levels))
        flagged = conv.significant & ~np.diag(conv.asymptotic) if len(conv.levels) >= 3 else np.zeros(6, bool)
        for k in range(6):
            shown = "-" if not np.isfinite(order[k]) else format(order[k], ".2f")
            lines.append(f"  {DIAGONAL[k]:8} {diag[k]:14.6g} {est[k]:12.3g} {100 * conv.relative_error[k]:8.3f}% "
                         f"{shown + ('*' if flagged[k] else ''):>6}  "
                         + "  ".join(f"{lv.result.matrix[k, k]:10.6g}" for lv in conv.levels) + f"  {DIAGONAL_UNITS[k]}")
        if len(conv.levels) >= 3:
            lines.append("  value = the finest level's solve; estimate = Fs |d2| / (|d1/d2| - 1) per entry from the last "
                         f"three levels (order in 1/N measured; Fs = {SAFETY_FACTOR:g}), the JSON 'error_estimate'")
        else:  # (the three-level formula, printed here before, is not what two levels get)
            lines.append(f"  value = the finest level's solve; estimate = Fs |d| / (4^p - 1) per entry from the two "
                         f"levels, the order in 1/N not measured but assumed p = {conv.assumed_order:g} (1/4 where the "
                         f"surface has sharp edges; Fs = {SAFETY_FACTOR_TWO_LEVELS:g}), the JSON 'error_estimate'")
        if flagged.any():
            lines.append("  * not in the asymptotic range (differences changing sign, not shrinking, or at an order "
                         "below 1/4): a wider bound than the measured order gives (bem.convergence); finer levels would tell")
        if conv.reconstruction_error is not None:
            part = np.diag(conv.reconstruction_error)
            lines.append("  of which the reconstructed surface's own error (level-1 midpoints moved by their uncertainty, "
                         f"{conv.reconstruction_time_s:.1f} s; JSON 'convergence.reconstruction_error'): "
                         + ", ".join(f"{DIAGONAL[k]} {part[k]:.3g}" for k in range(6)))
    if round_note is not None:
        lines.append(round_note[0])
    return lines


def _estimate_json(conv, round_note=None) -> dict:
    """The JSON fields of the error estimate: error_estimate, error_summary, convergence (with the smooth
    surface's volume change of the flat-geometry note, if any)."""
    estimate = np.asarray(conv.error_estimate)
    data = {
        # null when the ladder solved one level only (no estimate was made; kbem export then writes none)
        "error_estimate": estimate.tolist() if np.all(np.isfinite(estimate)) else None,
        "error_summary": conv.summary(),
        "convergence": {
            "geometry": conv.geometry,
            "tol": conv.tol,
            "reached": conv.reached,
            "stop_reason": conv.stop_reason,
            "levels_panels": [lv.panels for lv in conv.levels],
            "levels_time_s": [lv.time_s for lv in conv.levels],
            "levels_diagonal": [np.diag(lv.result.matrix).tolist() for lv in conv.levels],
            "relative_error_diagonal": np.asarray(conv.relative_error).tolist(),
            "order_diagonal": [None if not np.isfinite(x) else float(x) for x in np.diag(conv.order)],
            "extrapolated_matrix": np.asarray(conv.extrapolated).tolist(),
            "fitted": None if conv.fitted is None else conv.fitted.message,
            "quads_split": None if conv.quads is None else conv.quads.quads_split,
            "refanned": conv.refanned or None,
            "panels_input": conv.quads.panels_before if conv.quads is not None else (
                conv.fitted.panels_before if conv.fitted is not None else
                conv.levels[0].panels if conv.geometry == "flat" else None),
            "reconstruction_error": None if conv.reconstruction_error is None
            else np.asarray(conv.reconstruction_error).tolist(),
        },
    }
    if round_note is not None:
        data["convergence"]["smooth_surface_volume_change"] = round_note[1]
    return data


def _symmetry_from_arg(spec: str, hull):
    """The symmetry group to project with: "auto" (detected by bem.added_mass), declared, or None ('none')."""
    spec = spec.strip().lower()
    if spec == "none":
        return None
    from hulls.symmetry import declared_symmetry

    if spec == "auto":
        return "auto"  # bem.added_mass detects it, and falls back to a subgroup the tensor follows
    group = declared_symmetry(spec, center=hull.volume_centroid)
    _check_declared_symmetry(spec, group, hull)
    return group


def _check_declared_symmetry(spec: str, group, hull) -> None:
    """Refuse, before anything is solved, a declared group that the hull's surface does not have.

    The vertex-map test of `hulls.symmetry.mesh_symmetry_residual`: the largest distance (m) from a vertex mapped by
    an element of the group to the nearest vertex. A body that has the symmetry, meshed less symmetrically than
    itself (rings whose section count the axis order does not divide), maps each vertex onto its surface, within
    one edge of a vertex; a mapped vertex farther than the mesh's longest edge from every vertex is off the surface.
    Below that the declaration goes on to the solve, whose tensor is checked against the group's structure
    (`bem.solver.symmetrised`, which still refuses a triangulation the group does not fit).
    """
    from hulls.symmetry import mesh_symmetry_residual

    if group.order < 2:
        return
    mismatch = mesh_symmetry_residual(hull.vertices, hull.faces, group)
    longest = float(hull.edge_lengths.max())
    if mismatch > longest:
        c = ", ".join(f"{x:.4g}" for x in np.where(np.abs(group.center) < 1e-12 * hull.length_scale, 0.0,
                                                   group.center))
        raise InputError(
            f"--symmetry {spec} declares the group {group.description}, through the volume centroid ({c}) m, "
            f"which the mesh does not have: a map of the group moves a vertex {mismatch:.4g} m from every vertex "
            f"of the mesh, farther than its longest edge ({longest:.4g} m), so the surface does not map onto itself. "
            "Nothing was solved. Use --symmetry auto (the group detected on the mesh) or --symmetry none (no "
            "projection), or declare a group the hull has.")


def run(args) -> int:
    # --tol given or not: --extrapolate makes its own estimate, so an explicit tolerance would be ignored there
    explicit_tol = getattr(args, "tol", None) is not None
    args.tol = DEFAULT_TOL_TEXT if not explicit_tol else args.tol
    args.tol_given = explicit_tol  # (pipelines.bounded refuses a tolerance a sweep or several bodies cannot meet)
    if explicit_tol and getattr(args, "extrapolate", False):
        raise InputError(f"--tol {args.tol} sets the tolerance of the nested-refinement ladder, which --extrapolate "
                         "does not run (its estimate comes from its two solves): drop --tol, or drop --extrapolate "
                         "for the ladder.")
    import bem
    from pipelines.io import check_output_paths, check_output_suffix, write_json_atomic
    from pipelines.report import added_mass_json, added_mass_report, extrapolated_body_lines

    resolve_mesh_option(args)
    check_output_paths(args.json, args.npz, args.rrd, inputs=_inputs(args))
    check_output_suffix(args.json, ".json", "--json", "the result")
    check_output_suffix(args.npz, ".npz", "--npz", "the solution (numpy)")
    check_output_suffix(args.rrd, ".rrd", "--rrd", "the rerun recording")
    more_files = list(getattr(args, "more_meshes", []) or [])
    if more_files and args.bodies != "separate":
        raise InputError(f"{len(more_files) + 1} mesh files are {len(more_files) + 1} bodies: add --bodies separate "
                         "(each file a body moving on its own), or join them into one file for one rigid body.")
    if not (np.isfinite(args.rho) and args.rho > 0):
        raise InputError(f"--rho must be a positive density in kg/m^3 (sea water 1025, fresh water 1000); got {args.rho}.")
    warn_implausible_rho(args.rho)
    point = parse_point(args.point)
    motion = parse_motion("0,0,0,1,0,0" if args.motion is None else args.motion)  # default: surge at 1 m/s
    if args.motion is not None and args.rrd is None:
        raise InputError("--motion is the body motion drawn in the --rrd recording; there is none: add --rrd FILE.rrd, "
                         "or drop --motion (the tensor does not depend on the motion; kbem view RESULT.npz --motion "
                         "draws another one later).")
    max_memory = parse_memory(args.max_memory)
    if args.crease_angle is not None and not ((args.extrapolate and args.mesh is not None)
                                              or args.tol.strip().lower() != "none"):
        raise InputError("--crease-angle applies to --extrapolate on a mesh file or to the refinements of --tol (it "
                         "says which edges are sharp); drop it, or add --extrapolate.")
    if args.crease_angle is not None and not 0.0 < args.crease_angle < 180.0:  # (NaN too)
        raise InputError(f"--crease-angle must be an angle in degrees strictly between 0 and 180 (facets turning by "
                         f"more are a sharp edge; default 60), got {args.crease_angle:g}.")
    tol = parse_tol(args.tol)
    if getattr(args, "method", "auto") == "symmetric" and args.symmetry.strip().lower() == "none":
        raise InputError("--method symmetric folds the problems on a symmetry of the mesh, and --symmetry none solves "
                         "without one: use --symmetry auto (detected) or a declaration such as xy,xz, or another "
                         "--method.")
    if args.image_tol is not None and not (args.boundary or args.sweep):
        raise InputError("--image-tol truncates the image series of planes beside the hull; there are none: add "
                         "--boundary (two parallel planes make a series) or drop --image-tol.")
    args.image_tol = IMAGE_TOL_DEFAULT if args.image_tol is None else args.image_tol
    if args.geometry != "auto" and (tol is None or args.extrapolate):
        raise InputError(f"--geometry {args.geometry} says which body the --tol ladder converges to; "
                         + ("--tol none solves the mesh as given" if tol is None else
                            "--extrapolate solves the mesh and its smooth refinement (a generated hull: its exact "
                            "body)") + ": drop --geometry, or use --tol (e.g. --tol 2%) instead.")
    if args.export is None:
        given = [name for name in ("out", "point", "frame", "length", "link_name")
                 if getattr(args, f"export_{name}", None) is not None]
        if given:
            option = f"--export-{given[0].replace('_', '-')}"
            raise InputError(f"{option} applies to --export TARGET (the tensor written for a simulator); add "
                             f"--export TARGET, or drop {option}.")
    if args.sheet_panels is not None and not args.thin_sheet:
        raise InputError("--sheet-panels applies to --thin-sheet (the panels of its coarse level); drop it, or add "
                         "--thin-sheet.")
    if args.thin_sheet:
        from pipelines.cmd_thin_sheet import run_thin_sheet

        return run_thin_sheet(args, tol)
    if args.max_panels is not None and (tol is None or args.extrapolate):
        raise InputError("--max-panels caps the levels of the --tol ladder; --tol none and --extrapolate solve "
                         "fixed meshes: drop it (--panels sets the panels of a generated hull).")
    if args.max_panels is not None and (args.max_panels < 1):
        raise InputError(f"--max-panels must be a positive panel count, got {args.max_panels}.")
    hull = hull_from_args(args)
    if args.coarsen is not None:
        hull = _coarsened(args, hull, more_files)
    _check_point_near(point, hull)
    if args.max_panels is not None and args.max_panels < hull.n_panels:
        raise InputError(f"--max-panels {args.max_panels} is below the {hull.n_panels} panels of the mesh, and every "
                         f"level of the --tol ladder is the mesh or a refinement of it: give --max-panels "
                         f"{hull.n_panels} or more, a coarser mesh (--panels N for a generated hull), or --tol none "
                         "for the plain solve of the mesh.")
    export_out = _export_path(args, hull)
    symmetry = _symmetry_from_arg(args.symmetry, hull)
    from pipelines.bounded import run_bounded, wants_bounded

    if wants_bounded(args):
        import hulls

        more = [hulls.load_hull(path, units=getattr(args, "units", None), scale=args.scale,
                                repair=getattr(args, "repair", False), up_axis=getattr(args, "up_axis", None)) for path in more_files]
        text, data, result, boundary, solved = run_bounded(args, hull, point, symmetry, extrapolate, more,
                                                   converge=None if tol is None or args.extrapolate else
                                                   lambda h, solver: _converge_report(args, h, point, symmetry, tol,
                                                                                      solver))
        print(text)
        data.update(_coarsened_json(args))
        if args.json is not None:
            write_json_atomic(args.json, data)
            print(f"\nwrote {args.json}")
        if result is not None:  # the mesh solved: the finest level of --tol, the fine mesh of --extrapolate
            import dataclasses

            solved = solved if solved is hull else dataclasses.replace(solved, warnings=hull.warnings)
            _write_solution(args, result, solved, data, motion, export_out, boundary)
        return 0
    if tol is None or args.extrapolate:  # (the panel fitting of --tol gives its own ThinPartWarning)
        from pipelines.cmd_thin_sheet import warn_thin_plate

        warn_thin_plate(hull, str(args.mesh) if args.mesh is not None else "MESH")
    extrapolated = conv = round_note = None
    if tol is not None and not args.extrapolate:
        import dataclasses

        conv, round_note = converge(args, hull, point, symmetry, tol, max_memory)
        # the report describes the mesh solved (its panels, its parts), by the input's name and with its repairs
        result = conv.finest.result
        hull = dataclasses.replace(conv.finest.hull, name=hull.name, warnings=hull.warnings)
    elif args.extrapolate:
        extrapolated = extrapolate(args, hull, point, symmetry)
        # the report, the NPZ and the recording describe the fine solve, on its own mesh
        result, hull = extrapolated.fine, extrapolated.fine_hull
    else:
        result = bem.added_mass(hull, rho=args.rho, point=point, method=args.method, progress=args.progress,
                                symmetry=symmetry, max_memory=max_memory)
    print(added_mass_report(result, hull, order=args.order, extrapolated=extrapolated))
    if conv is not None:
        print("\n".join(_estimate_lines(conv, round_note)))
    if extrapolated is not None:
        print("\n".join(extrapolated_body_lines(extrapolated)))
    payload = added_mass_json(result, hull, extrapolated=extrapolated)
    if conv is not None:
        payload.update(_estimate_json(conv, round_note))
    payload.update(_coarsened_json(args))
    if args.json is not None:
        write_json_atomic(args.json, payload)
        print(f"\nwrote {args.json}")
    # --export takes the same payload as the JSON: with the ladder's error estimate in its comments
    _write_solution(args, result, hull, payload, motion, export_out)
    if conv is not None and conv.interrupted:  # the levels solved are reported and written: say so, as Ctrl-C does
        print("kbem: interrupted; the levels solved before it are reported and written above", file=sys.stderr)
        return 130
    return 0


def _write_solution(args, result, hull, payload: dict, motion, export_out, boundary=None) -> None:
    """--npz, --rrd and --export of one solved hull (each file written atomically; paths checked before the solve).

    ``payload`` is the result's JSON dict (the tensor --export writes, with its provenance: a bounded one has
    its "boundary"); ``boundary`` the `bem.boundaries.Boundary` of a bounded solve: its planes and images go
    into the NPZ (``boundary_*`` arrays) and the recording (the planes drawn, the images in the flow).
    """
    from pipelines.io import save_npz_atomic

    if args.npz is not None:
        save_npz_atomic(args.npz, **result.solution_arrays(hull), **({} if boundary is None else boundary.as_arrays()))
        print(f"wrote {args.npz}")
    if args.rrd is not None:
        from pipelines.viz_rerun import record_added_mass

        record_added_mass(result, hull, args.rrd, motion=motion, boundary=boundary)
        print(f"wrote {args.rrd}")
    if args.export is not None:
        from pipelines.cmd_export import write_export
        from pipelines.simulators import source_from_result_json

        source = source_from_result_json(payload, f"kbem added-mass ({hull.name})")
        print()
        write_export(source, args.export, export_out, args.export_point, args.export_frame, args.export_length,
                     args.export_link_name, sys.stdout)


def _export_path(args, hull) -> Path | None:
    """The checked output file of --export (before any solve), or None without --export."""
    if args.export is None:
        return None
    from pipelines.io import check_output_paths
    from pipelines.simulators import TARGETS, SimulatorExportError

    if args.export not in TARGETS:
        raise SimulatorExportError(f"--export {args.export!r}: unknown target; choose one of "
                                   f"{', '.join(t for t in TARGETS if t != 'fmu')}.")
    if args.export == "fmu":  # refused before the solve, not after it: a hull alone has no rigid body
        raise SimulatorExportError("--export fmu: the FMU is a whole vehicle and needs its rigid body, which a hull "
                                   "does not have: write the tensor with --json hull.json, then give a scenario .toml "
                                   "with [hull.rigid] (mass, center_of_mass, inertia) and [hull.fluid] json = "
                                   "\"hull.json\" to kbem export SCENARIO.toml --to fmu --out vehicle.fmu.")
    from pipelines.cmd_export import check_export_options, check_export_suffix

    check_export_options(args.export, args.export_point, args.export_frame, args.export_length,
                         args.export_link_name, prefix="export-")
    if args.export_point is not None and args.export_point.strip().lower() not in ("origin", "as-computed", "computed",
                                                                                  "centroid"):
        _check_point_near(parse_point(args.export_point), hull, "--export-point")
    # the hull's name as a whole: with_suffix would cut "ellipsoid_3x1x0.5_refined1" at its ".5", and the
    # ellipsoids 3x1x0.5 and 3x1x0.7 would then overwrite each other's ellipsoid_3x1x0.sdf
    suffix = TARGETS[args.export].suffix
    out = args.export_out or (args.json.with_suffix(suffix) if args.json is not None else Path(hull.name + suffix))
    check_output_paths(args.json, args.npz, args.rrd, out, inputs=_inputs(args))
    check_export_suffix(args.export, args.export_out, "--export-out")
    return out


#: How many hull sizes from the hull --point may be: the tensor about a point r away holds M r^2 in its rotational
#: block, which swamps the body's own part in float64 and in the printed table (entries below 1e-12 of the largest
#: print as 0: M itself, for r ~ 1e6 m), beyond ~1e150 m it overflows; no reference point is that far.
MAX_POINT_DISTANCE_SIZES = 1e4


def _check_point_near(point, hull, option: str = "--point") -> None:
    """Refuse, before the solve, a --point (or ``option``) so far from the hull that the tensor about it has no
    precision left."""
    if isinstance(point, str):  # "centroid"
        return
    lo, hi = hull.bounds
    size = float(np.max(hi - lo))
    offset = np.asarray(point, dtype=float) - 0.5 * (lo + hi)
    largest = float(np.max(np.abs(offset)))
    distance = largest * float(np.linalg.norm(offset / largest)) if largest > 0 else 0.0  # (no overflow at 1e300)
    if distance > MAX_POINT_DISTANCE_SIZES * size:
        raise InputError(f"{option} {','.join(f'{x:g}' for x in point)} is {distance:.3g} m from the hull, which is "
                         f"{size:.3g} m across: more than {MAX_POINT_DISTANCE_SIZES:g} hull sizes away, the tensor "
                         "about it is all transport terms (M r^2), the body's own lost to rounding. Give a point on "
                         "or near the body, in m (body axes; not mm).")


def _inputs(args) -> list:
    """The mesh files the command reads (none of them may be an output)."""
    return [args.mesh, *(getattr(args, "more_meshes", None) or [])]
