"""The added-mass result as a person reads it (a table) and as a program reads it (JSON)."""

from __future__ import annotations

import numpy as np

from hulls.decimate import COARSEN_NOTE
from hulls.formats import READ_NOTES
from kirchhoff.inertia import SpatialInertia
from pipelines.tables import UNITS_NOTE, tensor_table

__all__ = ["added_mass_report", "added_mass_json", "extrapolated_body_lines"]


def _fmt_point(p, scale: float = 1.0) -> str:
    """Coordinates in m; round-off below 1e-12 of the hull's size shows as 0."""
    return "(" + ", ".join(f"{0.0 if abs(x) < 1e-12 * scale else x:.6g}" for x in p) + ") m"


DIAGONAL = ("J1 (p)", "J2 (q)", "J3 (r)", "M1 (u)", "M2 (v)", "M3 (w)")
DIAGONAL_UNITS = ("kg m^2",) * 3 + ("kg",) * 3


def _note_label(note: str) -> str:
    """The label of a hull note in the report: how the file was read, how it was coarsened, or a repair."""
    return "read" if note.startswith(READ_NOTES) else "coarsened" if note.startswith(COARSEN_NOTE) else "repaired"


def _extrapolation_lines(extrapolated) -> list[str]:
    diag = np.diag(extrapolated.tensor.matrix)
    estimate = np.diag(extrapolated.error_estimate)
    relative = extrapolated.relative_error_estimate
    lines = [
        "",
        f"Richardson extrapolation in 1/N: fine {extrapolated.panels_fine} panels, coarse "
        f"{extrapolated.panels_coarse} panels, "
        f"{extrapolated.refinement} "
        "(A = (N_f A_f - N_c A_c) / (N_f - N_c))",
        f"  {'term':8} {'extrapolated':>14} {'fine':>14} {'error estimate':>15} {'relative':>9}",
    ]
    fine = np.diag(extrapolated.fine.tensor.matrix)
    for k in range(6):
        lines.append(f"  {DIAGONAL[k]:8} {diag[k]:14.6g} {fine[k]:14.6g} {estimate[k]:15.3g} {100 * relative[k]:8.3f}% "
                     f"{DIAGONAL_UNITS[k]}")
    if extrapolated.reconstruction_error is None:
        lines.append("  error estimate = |fine - extrapolated|: the error of the fine result where the error is "
                     "1/N-clean; the tensor above is the extrapolated one")
    else:
        recon = np.diag(extrapolated.reconstruction_error)
        lines.append("  error estimate = |fine - extrapolated| + the reconstructed surface's own error (the fine mesh's "
                     f"new vertices moved by their uncertainty, {extrapolated.reconstruction_time_s:.2g} s; "
                     "JSON 'extrapolated.reconstruction_error'): "
                     + ", ".join(f"{DIAGONAL[k]} {recon[k]:.3g}" for k in range(6)))
    return lines


def added_mass_report(result, hull, order: str = "seed", extrapolated=None) -> str:
    """Labelled text: the hull, the conditions, the tensor and the diagnostics.

    With ``extrapolated`` (a :class:`bem.extrapolation.ExtrapolatedResult` whose fine result is
    ``result``) the table is the extrapolated tensor, followed by the two panel counts and the
    error estimate of each diagonal term.
    """
    t: SpatialInertia = result.tensor if extrapolated is None else extrapolated.tensor
    what = ("symmetrised" if result.symmetry != "none" else "symmetric part")
    if extrapolated is not None:
        what = f"Richardson-extrapolated from {extrapolated.panels_fine} and {extrapolated.panels_coarse} panels"
    order_text = ("seed (p, q, r, u, v, w): [[J, D], [D^T, M]]" if order == "seed"
                  else "marine (u, v, w, p, q, r): [[M, D^T], [D, J]]")
    lines = [
        f"hull        {hull.name}: {hull.n_panels} panels, volume {hull.volume:.6g} m^3, "
        f"centroid {_fmt_point(hull.volume_centroid, hull.length_scale)}"
        + (f", {hull.n_parts} separate closed parts solved as one rigid body" if hull.n_parts > 1 else ""),
        *[f"{_note_label(w):<12}{w}" for w in hull.warnings],
        f"fluid       rho = {result.rho:g} kg/m^3, unbounded, ideal",
        f"point       {_fmt_point(result.point)} (body axes)",
        f"order       {order_text}",
        f"symmetry    {result.symmetry}" + (f" (projection residual {result.projection_residual:.2e})"
                                             if result.symmetry != "none" else ""),
        "",
        f"fluid added-mass tensor ({what}), {UNITS_NOTE}",
        tensor_table(t, order),
        *(_extrapolation_lines(extrapolated) if extrapolated is not None else []),
        "",
        "diagnostics" + (" (of the fine solve)" if extrapolated is not None else ""),
        f"  method              {result.method}" + (f", {result.iterations} GMRES iterations" if result.iterations else "")
        + (f" ({result.method_reason})" if result.method_reason else ""),
        f"  raw asymmetry       {result.asymmetry:.2e} (relative, max |JJ - JJ^T| / max |JJ|)",
        f"  smallest eigenvalue {result.min_eigenvalue:.6g} (of the symmetric part; >= 0 expected)",
        f"  time                assembly {result.time_assembly_s:.3f} s, solve {result.time_solve_s:.3f} s",
    ]
    return "\n".join(lines)


def added_mass_json(result, hull, extrapolated=None) -> dict:
    """JSON-ready dict. ``matrix`` is the fluid tensor in seed order (omega, v), SI units.

    With ``extrapolated`` (whose fine result is ``result``), ``matrix``, J, D, M are the
    extrapolated tensor and ``"extrapolated"`` holds the fine and coarse matrices, their panel
    counts and the per-entry error estimate; the other fields describe the fine solve.
    """
    t: SpatialInertia = result.tensor if extrapolated is None else extrapolated.tensor
    out = {
        "rho": result.rho,
        "rho_units": "kg/m^3",
        "point": t.point.tolist(),
        "point_units": "m, body axes",
        "order": "seed",
        "order_labels": ["p", "q", "r", "u", "v", "w"],
        "units": {"J": "kg m^2", "D": "kg m", "M": "kg"},
        "matrix": t.matrix.tolist(),
        "J": t.J.tolist(),
        "D": t.D.tolist(),
        "M": t.M.tolist(),
        "raw_matrix": np.asarray(result.raw_matrix).tolist(),
        "symmetry": result.symmetry,
        "projection_residual": result.projection_residual,
        "panels": int(result.panels),
        "hull": {"name": hull.name, "volume_m3": hull.volume, "volume_centroid_m": hull.volume_centroid.tolist(),
                 "parts": list(hull.part_names), "warnings": list(hull.warnings)},
        "diagnostics": {
            "method": result.method,
            "method_reason": result.method_reason,
            "iterations": int(result.iterations),
            "asymmetry": result.asymmetry,
            "min_eigenvalue": result.min_eigenvalue,
            "time_assembly_s": result.time_assembly_s,
            "time_solve_s": result.time_solve_s,
        },
    }
    if extrapolated is not None:
        out["extrapolated"] = {
            "model": "Richardson in 1/N: (N_f A_f - N_c A_c) / (N_f - N_c)",
            "panels_fine": int(extrapolated.panels_fine),
            "panels_coarse": int(extrapolated.panels_coarse),
            "nested": bool(extrapolated.nested),
            "refinement": extrapolated.refinement,
            "fine_matrix": extrapolated.fine.tensor.matrix.tolist(),
            "coarse_matrix": extrapolated.coarse.tensor.matrix.tolist(),
            "error_estimate": np.asarray(extrapolated.error_estimate).tolist(),
            "reconstruction_error": None if extrapolated.reconstruction_error is None
            else np.asarray(extrapolated.reconstruction_error).tolist(),
            "reconstruction_time_s": extrapolated.reconstruction_time_s,
            "relative_error_estimate_diagonal": np.asarray(extrapolated.relative_error_estimate).tolist(),
            "coarse_time_s": extrapolated.coarse.time_assembly_s + extrapolated.coarse.time_solve_s,
            **extrapolated.geometry_change,
            "positive_definite": extrapolated.positive_definite,
            "min_eigenvalue": extrapolated.min_eigenvalue,
        }
    return out


def extrapolated_body_lines(extrapolated) -> list[str]:
    """The body that --extrapolate solved against the mesh, and whether its tensor is physical."""
    g = extrapolated.geometry_change
    lines = [""]
    if g:
        lines.append(f"geometry    fine mesh ({extrapolated.refinement}): volume {g['volume_fine_m3']:.6g} m^3 "
                     f"({100 * g['volume_change']:+.3g} % against the coarse mesh's {g['volume_mesh_m3']:.6g}), area "
                     f"{g['area_fine_m2']:.6g} m^2 ({100 * g['area_change']:+.3g} %); for the mesh exactly as given "
                     "use --tol with --geometry flat")
    if not extrapolated.positive_definite:
        lines.append(f"warning     the extrapolated tensor is NOT positive definite (smallest eigenvalue "
                     f"{extrapolated.min_eigenvalue:.4g}): the two levels are not in the 1/N regime (sharp edges "
                     "converge slower); use --tol, which measures the order over three levels")
    return lines
