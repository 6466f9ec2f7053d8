"""Parsers of option values shared by several kbem commands (no command imports another for them).

Depends on: numpy, kirchhoff.errors.
"""

from __future__ import annotations

import numpy as np

from kirchhoff.errors import InputError

__all__ = ["add_mesh_file_arguments", "mesh_file_option_error", "parse_point", "warn_implausible_rho"]

#: Densities (kg/m^3) of the liquids a vehicle moves in (fresh water 1000, sea water 1025, brines and oils within).
PLAUSIBLE_RHO = (500.0, 2000.0)


def warn_implausible_rho(rho: float, option: str = "--rho") -> None:
    """Warn (hulls.units.UnitsWarning) of a density outside ``PLAUSIBLE_RHO``: most likely sea water given in
    g/cm^3 or t/m^3 (``--rho 1.025``), which makes every tensor 1000x too small."""
    import warnings

    from hulls.units import UnitsWarning

    lo, hi = PLAUSIBLE_RHO
    if not lo <= rho <= hi:
        likely = (f"; if it is in g/cm^3 or t/m^3, pass {option} {rho * 1000:g}" if 0.5 <= rho <= 2.0 else "")
        warnings.warn(f"{option} {rho:g} kg/m^3 is not the density of a liquid a vehicle moves in (fresh water "
                      f"1000, sea water 1025 kg/m^3), and every tensor scales with it{likely}.", UnitsWarning,
                      stacklevel=2)


def parse_point(text: str) -> np.ndarray | str:
    """'centroid' or 'x,y,z' (m)."""
    if text.strip().lower() == "centroid":
        return "centroid"
    parts = text.split(",")
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not np.all(np.isfinite(values)):
        raise InputError(f"--point must be 'centroid' or three finite numbers in m like 0,0,0.1; got {text!r}.")
    return np.array(values)


def add_mesh_file_arguments(p, files: str = "the mesh file's") -> None:
    """``--units``, ``--repair`` and ``--up-axis``: how a mesh file is read (kbem added-mass, kbem batch; `hulls.load_hull`)."""
    p.add_argument("--units", choices=("m", "cm", "mm", "in", "ft"),
                   help=f"length unit of {files} coordinates (default: the unit the file declares, e.g. "
                        "COLLADA <unit>, else m); every length printed is in m")
    p.add_argument("--repair", action="store_true",
                   help="apply the safe mesh repairs (degenerate and duplicated faces removed, winding made "
                        "consistent, slivers and small planar holes closed) and report what changed")
    p.add_argument("--up-axis", choices=("x", "y", "z"), default=None,
                   help=f"the axis pointing up in {files} coordinates, rotated to kbem's z up (default: the "
                        "coordinates as stored, as Gazebo draws them; a COLLADA <up_axis> other than Z_UP is "
                        "reported, not applied: trimesh and pycollada write Y_UP whatever the data)")


def mesh_file_option_error(option: str) -> InputError:
    """The error of ``--scale``, ``--units``, ``--repair`` or ``--up-axis`` given for a generated hull (they say how
    a file is read)."""
    why = {"repair": "a generated hull is closed and valid by construction",
           "up-axis": "a generated hull is built in kbem's z-up body axes"}.get(option, "a generated hull takes its sizes in m")
    return InputError(f"--{option} applies to a mesh file; {why}.")
