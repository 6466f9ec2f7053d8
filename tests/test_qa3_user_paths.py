"""What a new user walking through README.md ran into (QA round 3): each test reproduces one problem.

- `added_mass(hull, max_memory=2e9)` (the README: "`max_memory=` (bytes)") was refused with
  "max_memory must be a positive number of bytes, got 2000000000.0": a float of bytes is bytes.
"""

import numpy as np
import pytest

from pipelines.cli import main


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_max_memory_given_as_a_float_of_bytes_is_a_budget():
    from bem import added_mass
    from bem.errors import BemInputError
    from hulls import generators

    hull = generators.sphere(1.0, 200)
    result = added_mass(hull, symmetry=None, max_memory=2e9)
    assert "budget max_memory 2 GB" in result.diagnostics.method_reason
    same = added_mass(hull, symmetry=None, max_memory=2_000_000_000)
    assert np.array_equal(result.tensor.matrix, same.tensor.matrix)
    for bad in (0, -1.0, float("nan"), float("inf"), "2G", True):
        with pytest.raises(BemInputError, match="max_memory must be a positive number of bytes"):
            added_mass(hull, symmetry=None, max_memory=bad)


def test_batch_takes_max_memory_as_a_float_of_bytes(tmp_path):
    from pipelines.batch import BatchError, run_batch

    assert run_batch([], tmp_path / "s.sqlite", max_memory=2e9, progress=False).total == 0
    with pytest.raises(BatchError, match="max_memory must be a positive number of bytes"):
        run_batch([], tmp_path / "s.sqlite", max_memory=float("nan"))
