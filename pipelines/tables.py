"""Plain-text tables a person can read: tensors with their labels and units."""

from __future__ import annotations

import numpy as np

from kirchhoff.errors import InputError
from kirchhoff.inertia import MARINE_LABELS, SEED_LABELS, SpatialInertia

__all__ = ["tensor_table", "UNITS_NOTE"]

UNITS_NOTE = "units: J kg m^2, D kg m, M kg (rows and columns: p q r = rotations in rad/s, u v w = translations in m/s)"


def tensor_table(tensor: SpatialInertia, order: str = "seed", digits: int = 6) -> str:
    """The 6x6 as an aligned table with row/column labels.

    ``order="seed"`` is the thesis order (p, q, r, u, v, w) = (omega, v);
    ``order="marine"`` is (u, v, w, p, q, r), i.e. [[M, D^T], [D, J]].
    """
    if order == "seed":
        m, labels = tensor.matrix, SEED_LABELS
    elif order == "marine":
        m, labels = tensor.marine(), MARINE_LABELS
    else:
        raise InputError(f"order must be 'seed' or 'marine', got {order!r}.")
    scale = np.abs(m).max() or 1.0
    cells = [[_cell(x, scale, digits) for x in row] for row in m]
    width = max(len(c) for row in cells for c in row)
    head = "     " + " ".join(f"{lab:>{width}}" for lab in labels)
    rows = [f"  {lab}  " + " ".join(f"{c:>{width}}" for c in row) for lab, row in zip(labels, cells)]
    return "\n".join([head, *rows])


def _cell(x: float, scale: float, digits: int) -> str:
    if abs(x) < 1e-12 * scale:
        return "0"
    return f"{x:.{digits}g}"
