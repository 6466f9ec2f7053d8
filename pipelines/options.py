"""Parsers of option values shared by several kbem commands (no command imports another for them).

Depends on: numpy, kirchhoff.errors.
"""

from __future__ import annotations

import numpy as np

from kirchhoff.errors import InputError

__all__ = ["parse_point"]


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
