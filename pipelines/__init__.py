"""What a user runs: the ``kbem`` command line, batch runs, stores, visualisation.

Depends on: bem, hulls, kirchhoff; dask, xarray, rerun and matplotlib as extras.
"""
