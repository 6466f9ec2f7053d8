"""Which solver to use for a mesh, from its size, its symmetry and the free memory.

The candidates and what they need (N panels, float64):

=============  ==========================================  ========================
name           what                                        memory
=============  ==========================================  ========================
"symmetric"    dense LU per character (bem.symmetric)      about 8 N^2 / |G| bytes
"direct"       dense LU (bem.solver)                       8 N^2 bytes
"gmres"        dense matrix, GMRES (bem.solver)            8 N^2 bytes
"matrix-free"  near field CSR + numba far-field sum        about 1.5 kB N
"fmm"          near field CSR + fmm3dpy far field          about 1.5 kB N + FMM tree
=============  ==========================================  ========================

Rules of :func:`choose_method`, in order: a symmetry group of order >= 2 whose
folded matrices fit -> "symmetric"; the dense matrix fits (with the margin) ->
"direct" up to ``bem.solver.DIRECT_MAX_PANELS`` panels, "gmres" above; else
"fmm" if fmm3dpy is installed and N >= ``FMM_MIN_PANELS`` (below it the
direct numba sum is faster on this class of machine, see
benchmarks/bench_scale.py), else "matrix-free". Free memory is
``MemAvailable`` of /proc/meminfo unless given.

``python -m bem.method N [--order G] [--memory-gb X]`` prints the choice and why.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from dataclasses import dataclass

from bem.matrix_free import fmm_available as _fmm_available
from bem.matrix_free import solve_potentials_matrix_free
from bem.operators import DEFAULT_RULE, PanelGeometry, QuadratureRule
from bem.solver import DIRECT_MAX_PANELS, PotentialSolution, solve_potentials
from bem.symmetric import (
    INVARIANCE_RTOL,
    MeshNotInvariantError,
    SymmetryReduction,
    solve_potentials_symmetric,
    symmetry_reduction,
)

__all__ = ["MethodChoice", "available_memory_bytes", "choose_method", "solve_potentials_auto",
           "MEMORY_MARGIN", "FMM_MIN_PANELS", "MATRIX_FREE_BYTES_PER_PANEL"]

log = logging.getLogger(__name__)

#: Fraction of the free memory a solve may plan to use.
MEMORY_MARGIN = 0.6
#: Below this many panels the numba direct sum beats fmm3dpy (benchmarks/bench_scale.py, 2 shared cores:
#: at 20k panels numba 19 s, FMM 25 s; FMM 66 s at 50k, where the O(N^2) numba sum extrapolates to ~120 s).
FMM_MIN_PANELS = 40000
#: Memory of the matrix-free solver per panel: near-field CSR (~90 pairs x 2 x 12 bytes), GMRES basis (41 x 6 x 8), ...
MATRIX_FREE_BYTES_PER_PANEL = 5000


@dataclass(frozen=True)
class MethodChoice:
    """A solver choice: ``name`` (a method of the table above), the ``reason`` in words, and its memory estimate."""

    name: str
    reason: str
    memory_bytes: int

    def __str__(self) -> str:
        return f"{self.name}: {self.reason}"


def available_memory_bytes() -> int | None:
    """``MemAvailable`` of /proc/meminfo in bytes, or None where it cannot be read (not Linux)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _gb(b: float) -> str:
    return f"{b / 1e9:.3g} GB"


def _dense_bytes(n: int) -> int:
    return 8 * n * n + 64 * n * 8


def choose_method(n_panels: int, symmetry=None, available_memory: int | None = None,
                  fmm_available: bool | None = None, margin: float = MEMORY_MARGIN) -> MethodChoice:
    """Pick the solver for ``n_panels`` panels.

    symmetry : None, a group order (int), a :class:`kirchhoff.symmetry.SymmetryGroup`
        or a planned :class:`bem.symmetric.SymmetryReduction` (exact memory estimate).
        Only pass a group the mesh is invariant under panel by panel.
    available_memory : free bytes (default: MemAvailable of /proc/meminfo).
    fmm_available : whether fmm3dpy may be used (default: whether it imports).
    margin : fraction of the free memory a plan may use.
    """
    if isinstance(n_panels, bool) or not isinstance(n_panels, int) or n_panels < 4:
        raise ValueError(f"n_panels must be an integer >= 4, got {n_panels!r}.")
    if not 0.0 < margin <= 1.0:
        raise ValueError(f"margin must be a fraction in (0, 1], got {margin!r}.")
    free = available_memory if available_memory is not None else available_memory_bytes()
    if free is None:
        free = 4 * 1024**3
        free_text = "free memory unknown, assuming 4 GB"
    else:
        free_text = f"{_gb(free)} free"
    budget = margin * free
    fmm = _fmm_available() if fmm_available is None else bool(fmm_available)
    n = n_panels
    order = 1
    sym_bytes = None
    if isinstance(symmetry, SymmetryReduction):
        order = symmetry.group.order
        sym_bytes = symmetry.memory_bytes()
    elif symmetry is not None and hasattr(symmetry, "order"):
        order = int(symmetry.order)
    elif symmetry is not None:
        order = int(symmetry)
    if order >= 2:
        sym_bytes = sym_bytes if sym_bytes is not None else int(2 * 8 * n * n / order) + 2 * 8 * 256 * n
        if sym_bytes <= budget:
            return MethodChoice("symmetric", f"symmetry group of order {order}: folded matrices need "
                                f"{_gb(sym_bytes)} of {_gb(budget)} allowed ({free_text}); {order}x fewer rows "
                                "to assemble and much smaller factorisations", sym_bytes)
    dense = _dense_bytes(n)
    if dense <= budget:
        if n <= DIRECT_MAX_PANELS:
            return MethodChoice("direct", f"{n} panels <= {DIRECT_MAX_PANELS}: dense LU, the {_gb(dense)} matrix fits "
                                f"in {_gb(budget)} allowed ({free_text})", dense)
        return MethodChoice("gmres", f"{n} panels: the dense {_gb(dense)} matrix fits in {_gb(budget)} allowed "
                            f"({free_text}); GMRES on it beats an O(N^3) LU", dense)
    mf = MATRIX_FREE_BYTES_PER_PANEL * n
    why = f"the dense matrix needs {_gb(dense)} > {_gb(budget)} allowed ({free_text}): O(N) memory ({_gb(mf)})"
    if mf > free:
        raise MemoryError(f"{n} panels need about {_gb(mf)} even matrix-free, more than the {free_text}; "
                          "coarsen the mesh or free memory.")
    if fmm and n >= FMM_MIN_PANELS:
        return MethodChoice("fmm", why + f", far field by fmm3dpy ({n} >= {FMM_MIN_PANELS} panels)", mf)
    tail = "fmm3dpy not available: pip install fmm3dpy" if not fmm else f"{n} < {FMM_MIN_PANELS} panels"
    return MethodChoice("matrix-free", why + f", far field by the numba direct sum ({tail})", mf)


def solve_potentials_auto(vertices, faces, point=(0.0, 0.0, 0.0), progress: bool = False,
                          rule: QuadratureRule = DEFAULT_RULE, group=None, detect: bool = True,
                          available_memory: int | None = None, rtol: float = INVARIANCE_RTOL
                          ) -> tuple[PotentialSolution, MethodChoice]:
    """Solve the six radiation problems with the method :func:`choose_method` picks.

    Same inputs as :func:`bem.solver.solve_potentials`, plus ``group`` (a
    declared :class:`kirchhoff.symmetry.SymmetryGroup`; the mesh must be
    invariant under it), ``detect`` (detect the symmetry when no group is
    given) and ``available_memory`` (bytes). Returns the solution and the
    choice (also logged at INFO).
    """
    geometry = PanelGeometry.from_mesh(vertices, faces)
    n = geometry.n_panels
    reduction = None
    if group is not None or detect:
        try:
            reduction = symmetry_reduction(geometry, group, vertices, faces, rtol)
        except MeshNotInvariantError:
            if group is not None:
                raise
        if reduction is not None and reduction.group.order < 2:
            reduction = None
    choice = choose_method(n, symmetry=reduction, available_memory=available_memory)
    log.info("solver for %d panels: %s", n, choice)
    if choice.name == "symmetric":
        sol = solve_potentials_symmetric(vertices, faces, point, progress=progress, rule=rule, reduction=reduction)
    elif choice.name in ("direct", "gmres"):
        sol = solve_potentials(vertices, faces, point, method=choice.name, progress=progress, rule=rule)
    else:
        sol = solve_potentials_matrix_free(vertices, faces, point, backend="fmm" if choice.name == "fmm" else "numba",
                                           progress=progress, rule=rule)
    return sol, choice


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bem.method",
                                     description="Print the BEM solver chosen for a mesh size, and why.")
    parser.add_argument("panels", type=int, help="number of triangle panels N")
    parser.add_argument("--order", type=int, default=1, help="order of the panel symmetry group (1: none)")
    parser.add_argument("--memory-gb", type=float, default=None,
                        help="free memory in GB (default: MemAvailable of /proc/meminfo)")
    parser.add_argument("--no-fmm", action="store_true", help="choose as if fmm3dpy were not installed")
    args = parser.parse_args(argv)
    mem = None if args.memory_gb is None else int(args.memory_gb * 1e9)
    if mem is not None and not (math.isfinite(args.memory_gb) and args.memory_gb > 0):
        parser.error("--memory-gb must be a positive number of GB")
    try:
        choice = choose_method(args.panels, symmetry=args.order, available_memory=mem,
                               fmm_available=False if args.no_fmm else None)
    except (ValueError, MemoryError) as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    sys.stdout.write(f"{choice}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
