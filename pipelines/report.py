"""The added-mass result as a person reads it (a table) and as a program reads it (JSON)."""

from __future__ import annotations

import numpy as np

from kirchhoff.inertia import SpatialInertia
from pipelines.tables import UNITS_NOTE, tensor_table

__all__ = ["added_mass_report", "added_mass_json"]


def _fmt_point(p, scale: float = 1.0) -> str:
    """Coordinates in m; round-off below 1e-12 of the hull's size shows as 0."""
    return "(" + ", ".join(f"{0.0 if abs(x) < 1e-12 * scale else x:.6g}" for x in p) + ") m"


def added_mass_report(result, hull, order: str = "seed") -> str:
    """Labelled text: the hull, the conditions, the tensor and the diagnostics."""
    t: SpatialInertia = result.tensor
    order_text = ("seed (p, q, r, u, v, w): [[J, D], [D^T, M]]" if order == "seed"
                  else "marine (u, v, w, p, q, r): [[M, D^T], [D, J]]")
    lines = [
        f"hull        {hull.name}: {hull.n_panels} panels, volume {hull.volume:.6g} m^3, "
        f"centroid {_fmt_point(hull.volume_centroid, hull.length_scale)}",
        *[f"repaired    {w}" for w in hull.warnings],
        f"fluid       rho = {result.rho:g} kg/m^3, unbounded, ideal",
        f"point       {_fmt_point(result.point)} (body axes)",
        f"order       {order_text}",
        f"symmetry    {result.symmetry}" + (f" (projection residual {result.projection_residual:.2e})"
                                             if result.symmetry != "none" else ""),
        "",
        f"fluid added-mass tensor ({'symmetrised' if result.symmetry != 'none' else 'symmetric part'}), {UNITS_NOTE}",
        tensor_table(t, order),
        "",
        "diagnostics",
        f"  method              {result.method}" + (f", {result.iterations} GMRES iterations" if result.iterations else "")
        + (f" ({result.method_reason})" if result.method_reason else ""),
        f"  raw asymmetry       {result.asymmetry:.2e} (relative, max |JJ - JJ^T| / max |JJ|)",
        f"  smallest eigenvalue {result.min_eigenvalue:.6g} (of the symmetric part; >= 0 expected)",
        f"  time                assembly {result.time_assembly_s:.3f} s, solve {result.time_solve_s:.3f} s",
    ]
    return "\n".join(lines)


def added_mass_json(result, hull) -> dict:
    """JSON-ready dict. ``matrix`` is the fluid tensor in seed order (omega, v), SI units."""
    t: SpatialInertia = result.tensor
    return {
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
                 "warnings": list(hull.warnings)},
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
