"""``kbem added-mass --thin-sheet``: a plate or fin as a zero-thickness sheet, and the warning that points to it.

A closed plate much thinner than its panels is far off by the closed-body BEM (a
0.5 m disk 1e-4 m thick: M33 +49 %, J +65 % at 256 panels), which converges only at
first order in the panel size (+3.6 % and +10 % at 16384 panels, 87 s). :func:`warn_thin_plate`
says so for the plain solve and ``--extrapolate`` (the panel fitting of ``--tol``
gives its own warning) with the measured thickness, the panel size and the command
that solves the plate as a sheet. :func:`run_thin_sheet` is that command:
the mesh file is an open sheet (a fin, a plate's mid-surface) or a closed flat
plate, whose mid-surface is taken (hulls.sheets.mid_surface); the sheet is solved
by bem.thin_sheet at two nested levels, for the error estimate.

Depends on: numpy, hulls (mesh, sheets, adapt), bem.thin_sheet, kirchhoff, pipelines (io, options, report, tables).
"""

from __future__ import annotations

import warnings

import numpy as np

from hulls.adapt import THIN_FRACTION, ThinPartWarning
from kirchhoff.errors import InputError

__all__ = ["run_thin_sheet", "thin_plate", "warn_thin_plate"]

#: Options of ``kbem added-mass`` that the thin-sheet solve does not take, with their default values.
_NOT_WITH_THIN_SHEET = {"extrapolate": False, "npz": None, "rrd": None, "export": None, "sweep": None, "boundary": [],
                        "bodies": "rigid", "repair": False, "units": None, "method": "auto", "symmetry": "auto",
                        "geometry": "auto", "max_panels": None, "max_memory": None, "crease_angle": None,
                        "progress": False, "coarsen": None}


def thin_plate(hull) -> tuple[float, float, float] | None:
    """(thickness, width, longest panel) in m of a one-part hull that is a plate thinner than
    ``THIN_FRACTION`` of its width, with panels longer than its thickness; else None.

    Cheap (principal extents of the vertices, no ray casting): a flat plate's thickness is its
    extent along its direction of least extent, its width the smaller of the other two.
    """
    if hull.n_parts != 1:
        return None
    V = np.asarray(hull.vertices, dtype=np.float64)
    centred = V - V.mean(axis=0)
    axes = np.linalg.svd(centred, full_matrices=False)[2]
    extent = np.ptp(centred @ axes.T, axis=0)
    thickness, width = float(extent[2]), float(min(extent[0], extent[1]))
    tri = V[np.asarray(hull.faces)]
    longest = float(np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2).max())
    if thickness < THIN_FRACTION * width and longest > thickness:
        return thickness, width, longest
    return None


def warn_thin_plate(hull, mesh_name: str = "MESH") -> None:
    """A :class:`hulls.adapt.ThinPartWarning` naming the fix if ``hull`` is a plate thinner than its panels."""
    found = thin_plate(hull)
    if found is None:
        return
    thickness, width, longest = found
    warnings.warn(
        f"{hull.name!r} is a plate {thickness:.3g} m thick and {width:.3g} m wide with panels up to {longest:.3g} m "
        "long: on a plate much thinner than its panels the closed-body BEM is tens of percent off and converges "
        "slowly (a 0.5 m disk 1e-4 m thick: M33 +49 % at 256 panels, +3.6 % at 16384; by --tol, J11 +8.5 % at "
        "23296 fitted panels, estimated 14 %). Solve it as a "
        f"zero-thickness sheet on its mid-surface: kbem added-mass --thin-sheet {mesh_name} (bem.thin_sheet, with "
        "an error estimate; the thickness itself is left out: a square-cut rim adds +3.7 % to M33 at t / width = "
        "0.0125), or refine with --tol and --max-panels.",
        ThinPartWarning, stacklevel=2)


def _sheet_from_file(args):
    """(sheet, mid-surface or None, closed hull or None) of the mesh file: an open sheet, or a closed flat
    plate's mid-surface (with the plate)."""
    import hulls
    from hulls import MeshError
    from hulls.sheets import load_sheet, mid_surface

    try:
        return load_sheet(args.mesh, scale=args.scale), None, None
    except MeshError as exc:
        if "closed surface" not in str(exc):
            raise
    hull = hulls.load_hull(args.mesh, scale=args.scale)
    mid = mid_surface(hull)
    return mid.sheet, mid, hull


def run_thin_sheet(args, tol: float | None) -> int:
    """``kbem added-mass MESH --thin-sheet``: the tensor of the mesh as a zero-thickness sheet, printed and --json.

    ``args`` are those of ``kbem added-mass``; ``tol`` its parsed --tol (None: none), against
    which the estimate is judged (the sheet is not refined further: see the printed advice).
    """
    from bem.thin_sheet import ESTIMATE_MIN_PANELS, thin_sheet_estimate
    from pipelines.io import check_output_paths, write_json_atomic
    from pipelines.options import parse_point
    from pipelines.report import DIAGONAL, DIAGONAL_UNITS
    from pipelines.tables import UNITS_NOTE, tensor_table

    if args.mesh is None:
        raise InputError("--thin-sheet needs a mesh file: an open sheet (a fin, a plate's mid-surface) or a closed "
                         "flat plate (its mid-surface is taken); a generated hull (--hull) is a closed body.")
    for option, default in _NOT_WITH_THIN_SHEET.items():
        if getattr(args, option, default) != default:
            raise InputError(f"--{option.replace('_', '-')} does not apply to --thin-sheet (a sheet in an unbounded "
                             "fluid, solved twice for its error estimate); drop it, or drop --thin-sheet.")
    check_output_paths(args.json, inputs=[args.mesh])
    if not (np.isfinite(args.rho) and args.rho > 0):
        raise InputError(f"--rho must be a positive density in kg/m^3 (sea water 1025, fresh water 1000); got {args.rho}.")
    if isinstance(args.point, str) and args.point.strip().lower() == "centroid":
        raise InputError("--point centroid is the volume centroid of a closed body; a sheet has no volume: give the "
                         "point as X,Y,Z in m.")
    point = parse_point(args.point)
    min_panels = ESTIMATE_MIN_PANELS if args.sheet_panels is None else args.sheet_panels
    if not 4 <= min_panels <= 20000:
        raise InputError(f"--sheet-panels must be a panel count between 4 and 20000 (the fine level is 4x it, a dense "
                         f"matrix), got {min_panels}.")
    sheet, mid, plate = _sheet_from_file(args)
    est = thin_sheet_estimate(sheet, rho=args.rho, point=point, min_panels=min_panels)
    result = est.fine
    source = (f"the mid-surface of a closed plate {mid.thickness:.4g} m thick and {mid.width:.4g} m wide, t / width = "
              f"{mid.thickness / mid.width:.3g}: the thickness itself is not modelled (measured on a square plate with a "
              "square-cut rim, M33 +3.7 % at t / width = 0.0125, +10 % at 0.05; an elliptic rim -1.5 % at 0.05)"
              if mid is not None else "an open sheet")
    lines = [
        f"sheet       {sheet.name}: {sheet.n_panels} panels, one-sided area {sheet.area:.6g} m^2, {source}",
        f"fluid       rho = {result.rho:g} kg/m^3, unbounded, ideal",
        f"point       ({', '.join(f'{x:.6g}' for x in result.point + 0.0)}) m (body axes)",
        "",
        f"fluid added-mass tensor (zero-thickness sheet, {result.panels} panels), {UNITS_NOTE}",
        tensor_table(result.tensor, args.order),
        "",
        f"error estimate  {est.summary()}",
        f"  {'term':8} {'value':>14} {'estimate':>12} {'relative':>9} {'extrapolated':>14}",
    ]
    diag, estimate, extra = np.diag(result.matrix), np.diag(est.error_estimate), np.diag(est.extrapolated.matrix)
    for k in range(6):
        lines.append(f"  {DIAGONAL[k]:8} {diag[k]:14.6g} {estimate[k]:12.3g} {100 * est.relative_error[k]:8.3f}% "
                     f"{extra[k]:14.6g}  {DIAGONAL_UNITS[k]}")
    lines.append("  in-plane motion of a flat sheet has no added mass (0 exactly); extrapolated = 2 fine - coarse, "
                 "within 0.1-0.3 % on the exact disk and the tabulated square plate")
    if tol is not None and est.relative_error.max() > tol:
        lines.append(f"  the estimate is above --tol {100 * tol:g} %: the sheet converges at first order in the panel "
                     "size; use the extrapolated value, or give a finer sheet mesh")
    lines += ["", "diagnostics (of the fine solve)", *result.diagnostics.lines()]
    print("\n".join(lines))
    if args.json is not None:
        payload = {
            "rho": result.rho, "rho_units": "kg/m^3", "point": result.point.tolist(), "point_units": "m, body axes",
            "order": "seed", "order_labels": ["p", "q", "r", "u", "v", "w"],
            "units": {"J": "kg m^2", "D": "kg m", "M": "kg"},
            "matrix": result.matrix.tolist(), "J": result.J.tolist(), "D": result.D.tolist(), "M": result.M.tolist(),
            "raw_matrix": np.asarray(result.raw_matrix).tolist(), "panels": int(result.panels),
            "model": "zero-thickness sheet (bem.thin_sheet: constant doublets, vortex rings)",
            "sheet": {"name": sheet.name, "panels_input": sheet.n_panels, "area_m2": sheet.area,
                      "mid_surface_of_thickness_m": None if mid is None else mid.thickness},
            # the closed plate the sheet stands for (its volume centroid is the default point of some exports)
            **({} if plate is None else {"hull": {"name": plate.name, "volume_m3": plate.volume,
                                                  "volume_centroid_m": plate.volume_centroid.tolist(),
                                                  "parts": list(plate.part_names), "warnings": list(plate.warnings)}}),
            "error_estimate": np.asarray(est.error_estimate).tolist(), "error_summary": est.summary(),
            "extrapolated_matrix": est.extrapolated.matrix.tolist(), "coarse_panels": int(est.coarse.panels),
            "diagnostics": {"method": result.method, "asymmetry": result.asymmetry,
                            "min_eigenvalue": result.min_eigenvalue, "time_assembly_s": result.time_assembly_s,
                            "time_solve_s": result.time_solve_s},
        }
        write_json_atomic(args.json, payload)
        print(f"\nwrote {args.json}")
    return 0
