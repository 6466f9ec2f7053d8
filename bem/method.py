"""Which solver to use for a mesh, from its size, its symmetry and the free memory.

The candidates and what they need (N panels; matrices that GMRES solves are float32 from 4000 rows,
:data:`bem.dense.GMRES_MATRIX_DTYPE`, else float64):

=============  ==========================================  ========================
name           what                                        memory
=============  ==========================================  ========================
"symmetric"    folded matrices, GMRES (bem.symmetric)      about 8 (or 4) N^2 / |G| bytes
"direct"       dense LU (bem.dense)                        8 N^2 bytes
"gmres"        dense matrix, GMRES (bem.dense)             8 (or 4) N^2 bytes
"hmatrix"      near field CSR + hierarchical far field      about 48 kB N (N log N)
               (bem.hmatrix)
"matrix-free"  near field CSR + numba far-field sum        about 5 kB N
"fmm"          near field CSR + fmm3dpy far field          about 5 kB N + FMM tree
=============  ==========================================  ========================

Rules of :func:`choose_method`, in order: a symmetry group of order >= 2 whose
folded matrices fit -> "symmetric"; the dense matrix fits (with the margin) ->
"direct" up to ``DIRECT_MAX_PANELS`` panels, "gmres" above; else "hmatrix" if its
compressed far field fits; else "fmm" if fmm3dpy is installed and N >= ``FMM_MIN_PANELS``,
else "matrix-free". "hmatrix" comes before the O(N)-memory sums because it is faster
(81920 panels of an ellipsoid: 31.5 s and 2.24 GB, against 98 s and 2.28 GB by fmm3dpy at its
default precision, 3x less accurate, and about 5 minutes by the direct sum; benchmarks/bench_scale.py).
The thresholds are the one table of :mod:`bem.thresholds`. The memory a plan
may use is ``MEMORY_MARGIN`` times the free memory (``MemAvailable`` of
/proc/meminfo unless given), and at most ``max_memory`` bytes when the caller
sets a budget for the process.

``python -m bem.method N [--order G] [--memory-gb X]`` prints the choice and why.

Depends on: bem.dense, bem.symmetric, bem.matrix_free, bem.hmatrix (through it), bem.problem, bem.thresholds.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from dataclasses import dataclass

import numpy as np

from bem.dense import block_size, matrix_bytes, solve_dense
from bem.errors import BemInputError, InsufficientMemoryError
from bem.matrix_free import fmm_available as fmm_installed
from bem.matrix_free import MATRIX_FREE_BACKENDS, solve_matrix_free
from bem.operators import DEFAULT_RULE, QuadratureRule
from bem.problem import PotentialSolution, RadiationProblem
from bem.symmetric import (
    INVARIANCE_RTOL,
    MeshNotInvariantError,
    SymmetryReduction,
    solve_symmetric,
    symmetry_reduction,
)
from bem.thresholds import (DIRECT_MAX_PANELS, FMM_MIN_PANELS, HMATRIX_BYTES_PER_PANEL, MATRIX_FREE_BYTES_PER_PANEL,
                            MEMORY_MARGIN)

__all__ = ["MethodChoice", "available_memory_bytes", "choose_method", "solve_auto", "solve_potentials_auto",
           "MEMORY_MARGIN", "FMM_MIN_PANELS", "DIRECT_MAX_PANELS", "MATRIX_FREE_BYTES_PER_PANEL"]

log = logging.getLogger(__name__)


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
    """The dense solve's matrix (float64 for LU, float32 for GMRES: bem.dense.matrix_bytes), its GMRES
    vectors and (GMRES above DIRECT_MAX_PANELS) its block-Jacobi factors (bem.dense), bytes."""
    blocks = 8 * block_size(n) * n if n > DIRECT_MAX_PANELS else 0
    return matrix_bytes(n) + 64 * n * 8 + blocks


def memory_bytes(value, error=BemInputError) -> int:
    """A memory budget given in bytes as an int, or as a float such as ``2e9``, as whole bytes (at least 1).

    Raises ``error`` naming the value for anything else (a bool, a string, NaN, infinity, below 1 byte).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not (1 <= value < math.inf):
        raise error(f"max_memory must be a positive number of bytes (e.g. 4_000_000_000 or 4e9), got {value!r}.")
    return int(value)


def choose_method(n_panels: int, symmetry=None, available_memory: int | None = None,
                  fmm_available: bool | None = None, margin: float = MEMORY_MARGIN,
                  max_memory: int | None = None) -> MethodChoice:
    """Pick the solver for ``n_panels`` panels.

    symmetry : None, a group order (int), a :class:`kirchhoff.symmetry.SymmetryGroup`
        or a planned :class:`bem.symmetric.SymmetryReduction` (exact memory estimate).
        Only pass a group the mesh is invariant under panel by panel.
    available_memory : free bytes (default: MemAvailable of /proc/meminfo).
    fmm_available : whether fmm3dpy may be used (default: whether it imports).
    margin : fraction of the free memory a plan may use.
    max_memory : a budget in bytes the plan must stay within (e.g. the process's share of a
        batch worker), on top of ``margin`` of the free memory; None: no budget.

    Raises :class:`bem.errors.InsufficientMemoryError` if even the O(N) solver does not fit.
    """
    if isinstance(n_panels, bool) or not isinstance(n_panels, (int, np.integer)) or n_panels < 4:
        raise BemInputError(f"n_panels must be an integer >= 4, got {n_panels!r}.")
    if not 0.0 < margin <= 1.0:
        raise BemInputError(f"margin must be a fraction in (0, 1], got {margin!r}.")
    if max_memory is not None:
        max_memory = memory_bytes(max_memory, BemInputError)
    free = available_memory if available_memory is not None else available_memory_bytes()
    if free is None:
        free = 4 * 1024**3
        free_text = "free memory unknown, assuming 4 GB"
    else:
        free_text = f"{_gb(free)} free"
    budget = margin * free
    limit = free
    if max_memory is not None:
        free_text += f", budget max_memory {_gb(max_memory)}"
        budget = min(budget, float(max_memory))
        limit = min(limit, int(max_memory))
    fmm = fmm_installed() if fmm_available is None else bool(fmm_available)
    n = int(n_panels)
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
    hm = HMATRIX_BYTES_PER_PANEL * n
    if hm <= budget:
        return MethodChoice("hmatrix", f"the dense matrix needs {_gb(dense)} > {_gb(budget)} allowed ({free_text}): "
                            f"its far field compressed (bem.hmatrix) needs about {_gb(hm)}", hm)
    mf = MATRIX_FREE_BYTES_PER_PANEL * n
    why = (f"the dense matrix needs {_gb(dense)} and its compressed far field about {_gb(hm)}, more than "
           f"{_gb(budget)} allowed ({free_text}): O(N) memory ({_gb(mf)})")
    if mf > limit:
        what = (f"the budget max_memory {_gb(max_memory)}" if max_memory is not None and max_memory < free else
                 f"the {free_text}")
        raise InsufficientMemoryError(f"{n} panels need about {_gb(mf)} even matrix-free, more than {what}; "
                                      "coarsen the mesh, free memory or raise the budget (--max-memory).")
    if fmm and n >= FMM_MIN_PANELS:
        return MethodChoice("fmm", why + f", far field by fmm3dpy ({n} >= {FMM_MIN_PANELS} panels)", mf)
    tail = "fmm3dpy not available: pip install fmm3dpy" if not fmm else f"{n} < {FMM_MIN_PANELS} panels"
    return MethodChoice("matrix-free", why + f", far field by the numba direct sum ({tail})", mf)


def solve_auto(problem: RadiationProblem, progress: bool = False, rule: QuadratureRule = DEFAULT_RULE,
               group=None, detect: bool = True, available_memory: int | None = None,
               rtol: float = INVARIANCE_RTOL, max_memory: int | None = None
               ) -> tuple[PotentialSolution, MethodChoice]:
    """Solve the six radiation problems of ``problem`` with the method :func:`choose_method` picks.

    ``group`` (a declared :class:`kirchhoff.symmetry.SymmetryGroup`): the symmetric solver is
    planned on it, and if the panels do not follow it (:class:`MeshNotInvariantError`) the
    mesh is solved without the reduction (the reason says so). ``detect``: detect the symmetry
    when no group is given. ``available_memory``, ``max_memory``: bytes, see
    :func:`choose_method`. Returns the solution and the choice (also logged at INFO).
    """
    n = problem.n_panels
    reduction = None
    note = ""
    if group is not None or detect:
        try:
            reduction = symmetry_reduction(problem.panels, group, problem.vertices, problem.faces, rtol)
        except MeshNotInvariantError as exc:
            if group is None:
                raise
            note = f" (the panels do not follow the declared {group.name}, solved without it: {exc})"
        if reduction is not None and reduction.group.order < 2:
            reduction = None
    choice = choose_method(n, symmetry=reduction, available_memory=available_memory, max_memory=max_memory)
    if note:
        choice = MethodChoice(choice.name, choice.reason + note, choice.memory_bytes)
    log.info("solver for %d panels: %s", n, choice)
    if choice.name == "symmetric":
        sol = solve_symmetric(problem, reduction=reduction, progress=progress, rule=rule)
    elif choice.name in ("direct", "gmres"):
        # bem.dense's "auto" is this choice (LU up to DIRECT_MAX_PANELS, GMRES above) plus LU on the same
        # matrix where GMRES stalls (a plate much thinner than its panels), instead of an error blaming the mesh
        sol = solve_dense(problem, method="auto", progress=progress, rule=rule)
    else:
        sol = solve_matrix_free(problem, backend=MATRIX_FREE_BACKENDS[choice.name], progress=progress, rule=rule)
    return sol, choice


def solve_potentials_auto(vertices, faces, point=(0.0, 0.0, 0.0), progress: bool = False,
                          rule: QuadratureRule = DEFAULT_RULE, group=None, detect: bool = True,
                          available_memory: int | None = None, rtol: float = INVARIANCE_RTOL,
                          max_memory: int | None = None) -> tuple[PotentialSolution, MethodChoice]:
    """:func:`solve_auto` of the mesh (vertices (n, 3) m, faces (m, 3) outward) about ``point`` (m)."""
    return solve_auto(RadiationProblem.build(vertices, faces, point), progress=progress, rule=rule, group=group,
                      detect=detect, available_memory=available_memory, rtol=rtol, max_memory=max_memory)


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
    except (BemInputError, InsufficientMemoryError) as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    sys.stdout.write(f"{choice}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
