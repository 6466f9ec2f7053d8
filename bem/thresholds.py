"""The one table of size thresholds by which a solver is chosen (read by bem.method and bem.matrix_free).

=============================  ========  ================================================
name                           value     meaning
=============================  ========  ================================================
``DIRECT_MAX_PANELS``          1,500     dense LU up to this many panels, dense GMRES above
``SINGLE_MATRIX_MIN_PANELS``   4,000     from here dense GMRES stores its matrix in float32
                                         (bem.dense.GMRES_MATRIX_DTYPE: half the memory and
                                         product time, tensors within 1e-9)
``FMM_MIN_PANELS``             40,000    where the hierarchical matrix does not fit either:
                                         from here the far field goes to fmm3dpy (if
                                         installed); below, the numba direct sum is faster
``MEMORY_MARGIN``              0.6       fraction of the free memory a solve may plan on
``HMATRIX_BYTES_PER_PANEL``    48,000    memory of the hierarchical-matrix solver per panel
``MATRIX_FREE_BYTES_PER_PANEL`` 5,000    memory of the matrix-free solver per panel
=============================  ========  ================================================

``FMM_MIN_PANELS``: benchmarks/bench_scale.py measured, on 2 shared cores, numba 19 s
against FMM 25 s at 20k panels and FMM 66 s at 50k, where the O(N^2) numba sum
extrapolates to about 120 s; the crossing is near 40k. ``MATRIX_FREE_BYTES_PER_PANEL``:
the near-field CSR (about 90 pairs x 2 x 12 bytes) and the GMRES basis (41 x 6 x 8 bytes),
with room for the far-field arrays. ``HMATRIX_BYTES_PER_PANEL``: the compressed double layer
(bem.hmatrix, float32: 10.7 kB a panel at 20480 panels of an ellipsoid, 14.8 kB at 81920, 20.4 kB
on a 47744-panel box-and-plate ROV graded towards its edges), its near-field CSR (6-11 kB), the GMRES
basis (2 kB) and the single layer's batches: whole solves peaked at 27 kB a panel (81920 panels of an
ellipsoid) and 47 kB (190976 panels of that ROV, its near field 452 pairs a row).

Depends on: nothing.
"""

from __future__ import annotations

__all__ = ["DIRECT_MAX_PANELS", "FMM_MIN_PANELS", "HMATRIX_BYTES_PER_PANEL", "MEMORY_MARGIN",
           "MATRIX_FREE_BYTES_PER_PANEL", "SINGLE_MATRIX_MIN_PANELS"]

#: ``method="auto"`` uses dense LU up to this many panels, dense GMRES above (if the matrix fits).
DIRECT_MAX_PANELS = 1500
#: From this many panels a dense matrix that GMRES solves is stored in single precision (bem.dense); below, the
#: matrix is at most 128 MB and its products take milliseconds, and the potentials stay those of the
#: float64 matrix (panel by panel the rounding moves them by up to about 1e-7 of the largest).
SINGLE_MATRIX_MIN_PANELS = 4000
#: From this many panels the matrix-free far field is summed by fmm3dpy (if installed).
FMM_MIN_PANELS = 40000
#: Fraction of the free memory a solve may plan to use.
MEMORY_MARGIN = 0.6
#: Memory of the hierarchical-matrix solver (bem.hmatrix far field) per panel, bytes (it grows as log N; the
#: figure holds to a few 100k panels).
HMATRIX_BYTES_PER_PANEL = 48000
#: Memory of the matrix-free solver per panel, bytes.
MATRIX_FREE_BYTES_PER_PANEL = 5000
