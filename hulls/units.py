"""Length units of mesh files, and the plausibility check of a vehicle's size.

Depends on: numpy.

A mesh file's coordinates are numbers; their unit is either declared by the
file (COLLADA's ``<unit meter="...">``; glTF/GLB is metres by specification)
or unknown (STL, OBJ, PLY, OFF), in which case kbem reads metres unless the
user names the unit (``--units``) or a factor (``--scale``). After scaling,
every length kbem prints is in metres.
"""

from __future__ import annotations

import math

import numpy as np

from kirchhoff.errors import InputError

__all__ = ["UNITS", "UnitsWarning", "unit_factor", "implausible_size_message", "SMALLEST_PLAUSIBLE_M",
           "LARGEST_PLAUSIBLE_M"]

#: Metres per unit, for the names ``--units`` accepts.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
#: Longest bounding-box side (m) below which a mesh is implausibly small for a vehicle.
SMALLEST_PLAUSIBLE_M = 0.05
#: Longest bounding-box side (m) above which a mesh is implausibly large (the largest submarines are ~175 m).
LARGEST_PLAUSIBLE_M = 300.0
#: The size a "typical" vehicle has (m), and the range of most AUVs, ROVs, gliders and torpedoes.
_TYPICAL_M = 2.0
_USUAL_M = (0.2, 20.0)
#: Among units that give a usual size, the likely one: CAD tools export mm by default, then cm, inches, feet.
_PREFERENCE = ("mm", "cm", "in", "ft", "m")


class UnitsWarning(UserWarning):
    """A mesh whose size is implausible for a vehicle: probably not in the unit it was read in."""


class UnitsError(InputError):
    """An unknown unit name or a bad scale factor."""


def unit_factor(units: str | None) -> float | None:
    """Metres per ``units`` (one of `UNITS`), or None for None."""
    if units is None:
        return None
    key = str(units).strip().lower()
    if key not in UNITS:
        raise UnitsError(f"unknown length unit {units!r}; expected one of {', '.join(UNITS)} "
                         "(the unit the mesh file's coordinates are in).")
    return UNITS[key]


def implausible_size_message(extent: float, factor: float, how: str) -> str | None:
    """A warning text if a vehicle ``extent`` m across (longest bounding-box side) is implausible.

    ``factor`` is the metres per file unit that was applied (1 when read as metres) and ``how``
    says where it came from (e.g. "read as metres", "--units mm"). Returns None for a plausible size.
    For a mesh too large, the likely unit is the first of mm, cm, in, ft that gives a size of
    0.2-20 m (most vehicles; CAD tools export mm by default); otherwise the unit that brings
    the size closest to a typical vehicle of 2 m.
    """
    if not (math.isfinite(extent) and extent > 0):
        return None
    if _USUAL_M[1] < extent <= LARGEST_PLAUSIBLE_M and factor == 1.0 and "--" not in how:
        # possible (a submarine) but larger than most vehicles, and no unit given: a file in mm or cm, read
        # as metres, lands here (a 200 mm sphere: 200 m). A hint, naming the first common CAD unit that
        # gives a plausible size.
        for name in _PREFERENCE[:-1]:
            size = extent * UNITS[name]
            if SMALLEST_PLAUSIBLE_M <= size:
                return (f"the mesh is {extent:.4g} m across ({how}), larger than most vehicles "
                        f"({_USUAL_M[0]:g}-{_USUAL_M[1]:g} m): if its coordinates are in {name}, pass --units "
                        f"{name} ({size:.4g} m across); pass --units m to say they are metres.")
        return None
    if SMALLEST_PLAUSIBLE_M <= extent <= LARGEST_PLAUSIBLE_M:
        return None
    raw = extent / factor  # in file units
    sizes = {name: raw * f for name, f in UNITS.items()}
    plausible = {name: s for name, s in sizes.items() if SMALLEST_PLAUSIBLE_M <= s <= LARGEST_PLAUSIBLE_M}
    what = "small" if extent < SMALLEST_PLAUSIBLE_M else "large"
    text = (f"the mesh is {extent:.4g} m across ({how}), implausibly {what} for a vehicle "
            f"({SMALLEST_PLAUSIBLE_M:g}-{LARGEST_PLAUSIBLE_M:g} m)")
    if not plausible:
        return text + "; check the file's unit and pass --units or --scale."
    # a size in the usual vehicle range, preferring the common CAD units (mm first); else the nearest
    usual = [name for name in _PREFERENCE if name in plausible and _USUAL_M[0] <= plausible[name] <= _USUAL_M[1]
             and what == "large"]
    likely = usual[0] if usual else min(plausible, key=lambda name: abs(np.log(plausible[name] / _TYPICAL_M)))
    # the advice undoes what the user gave: "pass --units mm" to someone who passed --units mm --scale 0.001
    # (scaled twice) would not help
    units_given, scale_given = "--units" in how, "--scale" in how
    if scale_given:
        advice = f"pass --units {likely} " + ("alone (drop --scale)" if units_given else "instead of --scale")
    elif units_given:
        advice = f"pass --units {likely} instead of {how.split(',')[0].strip()}"
    else:
        advice = f"pass --units {likely}"
    return f"{text}: the file is probably in {likely} ({plausible[likely]:.4g} m across); {advice}."
