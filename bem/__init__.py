"""The boundary-element solver: panels, numba kernels, operators, the six
radiation problems and the added-mass tensor.

Depends on: numpy, scipy, numba, hulls, kirchhoff.
"""
