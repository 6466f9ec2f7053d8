"""Every numba flag used by the BEM kernels, in one place.

* ``cache=True``: compiled machine code is stored next to the sources
  (``__pycache__``), so only the first run after an install pays the compilation
  (benchmarks/bench_cold_start.py measures it). Where the package folder is not
  writable (a system or read-only install) numba writes the cache to the user's
  cache folder instead (``~/.cache/numba``, numba's UserWideCacheLocator), and
  ``NUMBA_CACHE_DIR`` overrides both. Nothing is compiled at import: every kernel
  is compiled on its first call, so a command compiles only the kernels it runs.
* ``error_model="numpy"``: a division by zero gives inf/NaN instead of raising
  inside the kernel; the typed wrappers check every output for NaN/inf and
  raise an error that names the likely cause (degenerate or overlapping panels).
* ``fastmath``: an explicit set WITHOUT ``nnan``/``ninf`` (so NaN checks keep
  working) and without ``afn`` (approximate log/atan would spoil the exact
  panel integrals). ``contract`` allows fused multiply-add; ``nsz`` and
  ``arcp`` only allow sign-of-zero and reciprocal rewrites. Summation order is
  NOT reassociated, so results are reproducible run to run and thread count to
  thread count (each row is summed by one thread, in panel order).
* ``reassoc`` is added for ONE kernel only, the dense matrix product of the
  GMRES iterations (``NJIT_PARALLEL_SUM``): reassociating its row sums lets
  them vectorise, which makes the product memory-bound (about 3x faster than
  sequential sums, and than BLAS dgemm with six columns). The order is fixed
  at compile time, so results are still the same run to run.
* ``reassoc`` also for the serial sums of the hierarchical matrix's cross approximation
  (``NJIT_SUM``, :mod:`bem.hmatrix`): its dot products then vectorise; again fixed at compile time.
* ``parallel=True`` only for the row loops (``prange`` over target points, each
  iteration writing only its own row of a caller-allocated output).
"""

from __future__ import annotations

__all__ = ["FASTMATH", "NJIT", "NJIT_PARALLEL", "NJIT_PARALLEL_SUM", "NJIT_SUM"]

#: Allowed floating-point rewrites; never "fast", "nnan", "ninf" or "afn".
FASTMATH = frozenset({"contract", "nsz", "arcp"})

#: Flags of serial kernels (point functions called from the row loops).
NJIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": set(FASTMATH)}

#: Flags of the row-parallel kernels.
NJIT_PARALLEL = {**NJIT, "parallel": True}

#: Flags of serial kernels whose sums may be reassociated (the cross approximation of bem.hmatrix).
NJIT_SUM = {**NJIT, "fastmath": set(FASTMATH) | {"reassoc"}}

#: Flags of the dense matrix product (vectorised, reassociated row sums).
NJIT_PARALLEL_SUM = {**NJIT_PARALLEL, "fastmath": set(FASTMATH) | {"reassoc"}}
