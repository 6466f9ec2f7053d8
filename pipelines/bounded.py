"""``kbem added-mass --boundary / --sweep / --bodies separate``: a hull beside planes, a table over
position, several bodies moving independently (bem.boundaries, bem.multibody).

The options are declared in :mod:`pipelines.cmd_added_mass`; this module checks
their combinations, runs them and prints/writes the results.
"""

from __future__ import annotations

import numpy as np

from kirchhoff.errors import KbemError
from kirchhoff.inertia import SpatialInertia
from pipelines.tables import UNITS_NOTE, tensor_table

__all__ = ["OptionError", "run_bounded", "sweep_table", "wants_bounded"]


class OptionError(KbemError, ValueError):
    """Options of ``kbem added-mass`` that do not go together."""


def wants_bounded(args) -> bool:
    """True if the command line asks for a boundary, a sweep or separate bodies."""
    return bool(getattr(args, "boundary", None) or getattr(args, "sweep", None)
                or getattr(args, "bodies", "rigid") == "separate")


def _check(args) -> None:
    what = ("--sweep" if args.sweep else "--bodies separate" if args.bodies == "separate" else "--boundary")
    if what != "--boundary":
        if getattr(args, "extrapolate", False):
            raise OptionError(f"--extrapolate does not combine with {what} yet (it extrapolates one body's 6x6 at one "
                              "position); give one position with --boundary, or drop --extrapolate.")
        why = ("a sweep is one tensor per position: write the table with --json, or give one position with "
               "--boundary" if args.sweep else
               "the result is the 6N x 6N tensor of several bodies, not one body's 6x6: write it with --json")
        for attr, flag in (("rrd", "--rrd"), ("npz", "--npz"), ("export", "--export")):
            if getattr(args, attr, None):
                raise OptionError(f"{flag} does not combine with {what} ({why}).")
    if getattr(args, "max_memory", None):
        raise OptionError(f"{what} solves folded on the symmetry the boundary keeps or by dense LU/GMRES (8 N^2 "
                          "bytes for N panels, whatever the budget); --max-memory does not steer it yet: drop "
                          "--max-memory.")
    if args.method not in ("auto", "direct", "gmres", "symmetric"):
        raise OptionError(f"{what} solves folded on the symmetry the boundary keeps (symmetric) or by dense LU "
                          f"(direct) or GMRES (gmres): the images are added to those rows; the {args.method} solver "
                          f"does not take images yet. Drop --method {args.method} or give one of those.")
    if args.bodies == "separate" and args.method == "symmetric":
        raise OptionError("--bodies separate solves the bodies' coupled system by dense LU; it does not fold on a "
                          "symmetry yet: drop --method symmetric.")
    if not (args.image_tol > 0 and np.isfinite(args.image_tol)):
        raise OptionError(f"--image-tol must be a positive fraction (e.g. 1e-3), got {args.image_tol}.")
    if args.sweep and args.bodies == "separate":
        raise OptionError("--sweep tabulates one body's 6x6 tensor; it does not combine with --bodies separate.")
    if what != "--boundary":
        # the --tol ladder runs for one body beside fixed planes; a sweep or several bodies are solved once each, on
        # the mesh as given: an explicit tolerance (or a setting of the ladder) would be ignored, so it is refused
        given = [f"--tol {args.tol}" if getattr(args, "tol_given", False) and str(args.tol).strip().lower() != "none"
                 else None,
                 f"--geometry {args.geometry}" if getattr(args, "geometry", "auto") != "auto" else None,
                 "--max-panels" if getattr(args, "max_panels", None) is not None else None,
                 "--crease-angle" if getattr(args, "crease_angle", None) is not None else None]
        given = [g for g in given if g]
        if given:
            raise OptionError(f"{given[0]} sets the error-estimate ladder, which {what} does not run (each "
                              f"{'position' if args.sweep else 'configuration'} is solved once, on the mesh as "
                              f"given): drop {given[0].split()[0]}; for an estimate, run "
                              + ("one position with --boundary PLANE." if args.sweep else
                                 "the bodies as one rigid body (--bodies rigid)."))
    if args.sweep and getattr(args, "json", None) is not None and not args.boundary:  # (with fixed planes: not one)
        # the JSON of a sweep is the tensor table of `kbem simulate` ([hull.fluid] sweep = "FILE.json"), which
        # interpolates it by cubic splines: a table it would refuse is refused here, before the solves
        from bem.boundaries import parse_sweep
        from kirchhoff.varying import MIN_TABLE_DISTANCES

        count = len(parse_sweep(args.sweep))
        if count < MIN_TABLE_DISTANCES:
            raise OptionError(f"--sweep {args.sweep} has {count} positions, and its --json is the tensor table of "
                              f"kbem simulate, which needs at least {MIN_TABLE_DISTANCES} (a cubic spline in the "
                              f"distance): end the sweep in :{MIN_TABLE_DISTANCES} or more, or drop --json to "
                              f"print the {count} tensors.")


def _boundary_lines(boundary) -> list[str]:
    b = boundary
    lines = [f"boundary    {p.describe()}" for p in b.planes]
    lines.append(f"images      {len(b.images)}" + (f", image series truncated: estimated error {b.truncation_estimate:.2g} "
                                                     "of the unbounded tensor" if b.truncation_estimate > 0 else " (exact)"))
    lines.append(f"position    {b.invariance}")
    return lines


def _single(args, hull, point, symmetry, extrapolate=None, converge=None) -> tuple:
    """One hull beside the planes of --boundary; with --extrapolate, ``extrapolate(args, hull, point, symmetry,
    solve=...)`` (pipelines.cmd_added_mass.extrapolate) runs both meshes through the same bounded solve."""
    from bem.boundaries import FarField, added_mass_bounded, boundary_for, kept_symmetry
    from bem.solver import symmetrised
    from pipelines.report import added_mass_json, added_mass_report, extrapolated_body_lines

    boundary = boundary_for(args.boundary, hull.vertices, args.image_tol,
                            far_field=lambda: FarField.of_mesh(hull.vertices, hull.faces))
    if isinstance(symmetry, str):  # "auto": the group detected on the hull
        from hulls.symmetry import detect_symmetry_auto

        symmetry = detect_symmetry_auto(hull.vertices, hull.faces)[0]
    group = kept_symmetry(symmetry, boundary)

    def solve(mesh):   # the same planes and images for every mesh of the body
        result = added_mass_bounded(mesh, boundary, rho=args.rho, point=point, progress=args.progress,
                                    method=args.method).result
        return symmetrised(result, group) if group is not None else result

    extrapolated = conv = None
    if getattr(args, "extrapolate", False):
        extrapolated = extrapolate(args, hull, point, symmetry, solve=solve)
        result, hull = extrapolated.fine, extrapolated.fine_hull
    elif converge is not None:   # --tol: every level of the ladder beside the same planes and images
        conv, estimate_text, estimate_data = converge(hull, solve)
        result, hull = conv.finest.result, conv.finest.hull
    else:
        result = solve(hull)
    text = added_mass_report(result, hull, order=args.order, extrapolated=extrapolated)
    text = text.replace("unbounded, ideal", "ideal, bounded by the plane(s) below")
    head, _, tail = text.partition("\npoint ")
    text = "\n".join([head, *_boundary_lines(boundary)]) + "\npoint " + tail
    if extrapolated is not None:
        text += "\n".join(extrapolated_body_lines(extrapolated))
    data = added_mass_json(result, hull, extrapolated=extrapolated)
    if conv is not None:
        text += "\n" + estimate_text
        data.update(estimate_data)
    data["boundary"] = {**boundary.as_dict(hull.vertices), "position_dependent": True,
                        "invariance": boundary.invariance,
                        "valid": "for the hull at this position relative to the planes only (distances: each plane's "
                                 "description and clearance_m, the hull's nearest point)"}
    return text, data, result, boundary, hull


def sweep_table(sweep, order: str = "seed") -> str:
    """The diagonal of the tensor against the plane's position, one row per position."""
    labels = ("J1", "J2", "J3", "M1", "M2", "M3")
    idx = range(6) if order == "seed" else (3, 4, 5, 0, 1, 2)
    head = f"  {'plane m':>9} {'distance m':>10} " + " ".join(f"{labels[k]:>11}" for k in idx) + \
        f" {'images':>6} {'time s':>7}"
    rows = [head]
    for i in range(len(sweep.offsets)):
        d = np.diag(sweep.matrices[i])
        plane_at = sweep.offsets[i] * float(sweep.plane.normal[np.argmax(np.abs(sweep.plane.normal))])
        rows.append(f"  {plane_at:9.4g} {sweep.distances[i]:10.4g} " + " ".join(f"{d[k]:11.6g}" for k in idx)
                    + f" {sweep.images[i]:6d} {sweep.time_per_position_s[i]:7.3f}")
    return "\n".join(rows)


def _sweep(args, hull, point) -> tuple[str, dict]:
    from bem.boundaries import sweep_bounded

    sweep = sweep_bounded(hull, args.sweep, rho=args.rho, point=point, fixed=args.boundary or (), tol=args.image_tol,
                          progress=args.progress, method=args.method)
    axis = int(np.argmax(np.abs(sweep.plane.normal)))
    positions = sweep.offsets * sweep.plane.normal[axis]
    lines = [
        f"hull        {hull.name}: {hull.n_panels} panels, volume {hull.volume:.6g} m^3",
        f"fluid       rho = {sweep.rho:g} kg/m^3, ideal",
        f"swept       {sweep.plane.name} at {'xyz'[axis]} = {positions[0]:g} .. {positions[-1]:g} m, "
        f"{len(positions)} positions ({'dphi/dn = 0' if sweep.plane.kind == 'rigid' else 'phi = 0'})",
        *[f"fixed       {f}" for f in sweep.fixed],
        f"point       ({', '.join(f'{x:.6g}' for x in sweep.point)}) m (body axes); distance = of this point from "
        "the swept plane",
        "",
        f"diagonal of the fluid tensor against the plane's position, {UNITS_NOTE}",
        sweep_table(sweep, args.order),
        "",
        f"time        {np.mean(sweep.time_per_position_s):.3f} s per position ("
        + ", ".join(f"{m}: {sweep.methods.count(m)}" for m in dict.fromkeys(sweep.methods)) + ")"
        + f", the hull's own system once {sweep.time_base_s:.3f} s",
        ("use         the JSON (--json) is a tensor table for `kbem simulate`: [hull.fluid] sweep = \"FILE.json\""
         if not sweep.fixed else
         "use         the JSON (--json) tabulates the swept plane's position with the fixed planes kept where they "
         "are: not a table `kbem simulate` takes (a body that moves changes its distance to every plane); sweep "
         "one plane, without --boundary, for it"),
    ]
    data = sweep.as_dict()
    lines += _no_estimate(args, data, "a sweep solves each position once, on the mesh as given",
                          "kbem added-mass ... --boundary PLANE at the nearest position")
    return "\n".join(lines), data


def _no_estimate(args, data: dict, why: str, instead: str) -> list[str]:
    """The line (and the JSON ``error_summary``) saying that --tol gave no estimate here, and what gives one."""
    if str(getattr(args, "tol", "none")).strip().lower() == "none":
        return []
    text = (f"{why} (--tol {args.tol} applies to one body beside fixed planes); for the estimate of a "
            f"configuration run {instead}")
    data["error_summary"] = f"no error estimate: {text}"
    return ["", f"error estimate  none: {text}"]


def _separate(args, hull, point, more=()) -> tuple[str, dict]:
    """--bodies separate: the parts of one file, or (``more``: the hulls of the further mesh files) each file
    one body, named by its file stem (a file of several parts is one rigid body of them)."""
    from pathlib import Path

    from bem.multibody import added_mass_bodies

    if more:
        parts = [hull, *more]
        names = [Path(p).stem for p in (args.mesh, *args.more_meshes)]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise OptionError(f"--bodies separate names each body by its file's name; {', '.join(twice)} is given "
                              "twice. Give the files different names.")
        what = f"{len(parts)} files"
    else:
        n = int(getattr(hull, "n_parts", 1))
        if n < 2:
            raise OptionError(
                f"--bodies separate needs several bodies: a mesh of several closed parts (one body each) or several "
                f"mesh files; {hull.name!r} has one part. Give a file with several solids, more files, or drop --bodies."
            )
        parts = [hull.part(i) for i in range(n)]
        names = [p.name for p in parts]
        what = hull.name
    n = len(parts)
    points = None if isinstance(point, str) else np.tile(np.asarray(point, dtype=float), (n, 1))
    multi = added_mass_bodies(parts, rho=args.rho, points=points, names=names,
                              boundary=args.boundary or None, tol=args.image_tol, method=args.method)
    lines = [
        f"hull        {what}: {n} bodies moving independently ({', '.join(multi.names)}), "
        f"{int(multi.panels.sum())} panels",
        f"fluid       rho = {multi.rho:g} kg/m^3, ideal, " + ("unbounded" if multi.boundary is None else
                                                             multi.boundary.describe()),
        *[f"point       {name}: ({', '.join(f'{x:.6g}' for x in multi.points[b])}) m"
          for b, name in enumerate(multi.names)],
        f"order       per body {'seed (p, q, r, u, v, w)' if args.order == 'seed' else 'marine (u, v, w, p, q, r)'}; "
        f"the full tensor is {6 * n} x {6 * n}, body by body",
        "",
    ]
    for b in range(n):
        for c in range(n):
            what = "own tensor (the others at rest)" if b == c else "coupling"
            lines += [f"block {multi.names[b]} | {multi.names[c]}: {what}; rows {multi.names[b]}'s (moment, force), "
                      f"columns {multi.names[c]}'s motion, {UNITS_NOTE}",
                      tensor_table(SpatialInertia(multi.block(b, c)), args.order), ""]
    lines += [
        "diagnostics",
        f"  raw asymmetry       {multi.asymmetry:.2e} (relative)",
        f"  smallest eigenvalue {multi.min_eigenvalue:.6g} (of the {6 * n} x {6 * n}; >= 0 expected)",
        f"  time                assembly {multi.time_assembly_s:.3f} s, solve {multi.time_solve_s:.3f} s",
    ]
    data = multi.as_dict()
    if more:
        for body, path in zip(data["bodies"], (args.mesh, *args.more_meshes)):
            body["file"] = str(path)
    lines += _no_estimate(args, data, f"the {6 * n} x {6 * n} tensor is solved once, on the meshes as given",
                          "kbem added-mass ... on the bodies together (--bodies rigid), whose estimate covers the "
                          "same panels")
    return "\n".join(lines), data


def run_bounded(args, hull, point, symmetry, extrapolate=None, more=(), converge=None) -> tuple:
    """Run --boundary / --sweep / --bodies separate for the command to print/write: (the report, the JSON-ready
    dict, the `bem.solver.AddedMassResult` and the `bem.boundaries.Boundary` of one body beside planes, for
    --npz, --rrd and --export, None and None for a sweep or several bodies; and the hull solved: the finest
    level of --tol, the fine mesh of --extrapolate, else the hull given). ``extrapolate``: the function of
    --extrapolate (pipelines.cmd_added_mass.extrapolate), given by the command; ``more``: the hulls of the
    further mesh files (``kbem added-mass a.stl b.stl --bodies separate``), loaded by the command;
    ``converge(hull, solver) -> (ConvergedAddedMass, report lines, JSON fields)``: the --tol ladder, each level
    solved beside the same planes (given by the command: pipelines.cmd_added_mass.converge), or None for one
    plain solve."""
    _check(args)
    if args.sweep:
        return (*_sweep(args, hull, point), None, None, hull)
    if args.bodies == "separate":
        return (*_separate(args, hull, point, more), None, None, hull)
    return _single(args, hull, point, symmetry, extrapolate, converge)


# ---------------------------------------------------------------------------
# kbem simulate with a tensor table ([hull.fluid] sweep = "FILE.json")


def sweep_table_from_json(path, plane_at=None, point=(0.0, 0.0, 0.0)):
    """The :class:`kirchhoff.varying.PlaneDistanceTable` of a ``kbem added-mass --sweep --json`` file.

    ``plane_at`` (m): where the swept plane is in the inertial frame, along its
    axis (``seabed`` at z = plane_at); default its first swept position. The
    tensors are moved to ``point`` (the vehicle's O, hull coordinates) by eq.
    2.17, and the distances with it. Raises ValueError naming what is wrong.
    """
    import json
    from pathlib import Path

    from kirchhoff.varying import MIN_TABLE_DISTANCES, PlaneDistanceTable

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise OptionError(f"cannot read {path} as JSON: {exc}.") from None
    if not isinstance(data, dict) or data.get("kind") != "kbem added-mass --sweep":
        raise OptionError(f"{path} is not a `kbem added-mass --sweep ... --json` table (no kind 'kbem added-mass "
                          "--sweep'); write one with kbem added-mass --sweep NAME:AXIS=START..STOP:COUNT --json FILE.")
    try:
        normal = np.array(data["plane"]["normal"], dtype=float)
        matrices = np.array(data["matrices"], dtype=float)
        distances = np.array(data["distances"], dtype=float)
        offsets = np.array(data["offsets"], dtype=float)
        old = np.array(data["point"], dtype=float)
        rho = float(data["rho"])
        name = str(data["plane"]["name"])
    except (KeyError, TypeError, ValueError) as exc:
        raise OptionError(f"{path}: the sweep table is incomplete ({exc}); write it again with kbem added-mass --sweep.") \
            from None
    fixed = data.get("fixed_planes") or []
    if fixed:
        raise OptionError(f"{path} sweeps the {name} with fixed planes beside the hull ({'; '.join(map(str, fixed))}), "
                          "held where they are while the swept plane moves: a body that moves changes its distance to "
                          "them too, so the table is not its tensor along a path. kbem simulate takes a sweep of one "
                          "plane: kbem added-mass --sweep ... --json FILE without --boundary.")
    if len(distances) < MIN_TABLE_DISTANCES:
        raise OptionError(f"{path} has {len(distances)} positions; a table for kbem simulate needs at least "
                          f"{MIN_TABLE_DISTANCES} (a cubic spline): sweep with COUNT >= {MIN_TABLE_DISTANCES}.")
    new = np.asarray(point, dtype=float)
    mats = np.array([SpatialInertia(m, old).about(new).matrix for m in matrices])
    dist = distances + float(normal @ (new - old))
    axis = int(np.argmax(np.abs(normal)))
    offset = float(offsets[0]) if plane_at is None else float(plane_at) * float(np.sign(normal[axis]))
    order = np.argsort(dist)
    return PlaneDistanceTable(dist[order], mats[order], normal=normal, offset=offset, point=new, rho=rho,
                              label=f"{name} sweep from {path}")


def run_varying(scenario, progress=None):
    """Integrate a scenario whose hull fluid tensor is a table over position: a
    :class:`kirchhoff.vehicle_sim.VehicleRun` with no joints (energy, impulse, path)."""
    import time

    from kirchhoff.varying import VaryingBody, simulate_varying
    from kirchhoff.vehicle_sim import VehicleRun

    v = scenario.vehicle
    body = VaryingBody(v.hull_rigid, scenario.hull_fluid_table)
    t0 = time.perf_counter()
    run = simulate_varying(body, scenario.Omega0, scenario.g0, t_span=(0.0, scenario.duration), dt=scenario.dt,
                           save_every=scenario.output_every, progress=progress, keep_partial=True)
    wall = time.perf_counter() - t0
    n = len(run.times)
    com = np.einsum("nij,j->ni", run.poses[:, :3, :3], v.center_of_mass(np.zeros(0))) + run.poses[:, :3, 3]
    table = scenario.hull_fluid_table
    message = (f"{run.message} Distance of O from the {table.label.split(' sweep')[0]}: {run.distance.min():.4g} .. "
               f"{run.distance.max():.4g} m; largest tilt from the tabulated orientation {np.degrees(run.tilt.max()):.3g} "
               "deg (the table is exact for translations and turns about the plane's normal).")
    return VehicleRun(
        times=run.times, poses=run.poses, Omega=run.velocities, q=np.zeros((n, 0)), qdot=np.zeros((n, 0)),
        torques=np.zeros((n, 0)), energy=run.energy, impulse=run.inertial_impulse, motor_work=np.zeros(n),
        external_work=np.zeros(n), com=com, joint_names=(), method="rk4", dt=run.dt,
        status="completed" if run.status == "success" else run.status,
        message=message, wall_time=wall, point=v.point,
    )
