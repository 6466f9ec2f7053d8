"""A memory budget for the solver: `kbem added-mass --max-memory`, and each local batch worker's share.

Each solve used to plan on 60 % of the memory free when it started, so that two batch workers starting
together could both plan on it. Now the process has a budget, `--method auto` plans within it, and each
local worker of `kbem batch` gets an equal share.
"""

import json

import numpy as np
import pytest
import trimesh

from kirchhoff.errors import InputError
from pipelines.batch import run_batch, worker_memory_share
from pipelines.cli import main
from pipelines.cmd_added_mass import parse_memory
from pipelines.store import ResultsStore

pytestmark = pytest.mark.filterwarnings("ignore::hulls.mesh.MeshRepairWarning")


@pytest.mark.parametrize("text, expected", [("4G", 4 * 10**9), ("512M", 512 * 10**6), ("2GiB", 2 * 2**30),
                                            ("1e9", 10**9), ("1.5 gb", 15 * 10**8), ("64KiB", 65536),
                                            ("1000", 1000)])
def test_memory_sizes(text, expected):
    assert parse_memory(text) == expected


@pytest.mark.parametrize("text", ["-1G", "lots", "0", "4X", "G", ""])
def test_bad_memory_sizes_name_the_form(text):
    with pytest.raises(InputError, match="--max-memory must be a memory size like 4G, 512M or 2GiB"):
        parse_memory(text)


def _json(path):
    return np.array(json.loads(path.read_text())["matrix"])


def test_added_mass_plans_within_the_budget(tmp_path, capsys):
    base = ["added-mass", "--hull", "sphere", "--panels", "1500", "--symmetry", "none", "--tol", "none"]
    assert main(base + ["--json", str(tmp_path / "a.json")]) == 0
    free = capsys.readouterr().out
    assert main(base + ["--max-memory", "12M", "--json", str(tmp_path / "b.json")]) == 0
    budget = capsys.readouterr().out
    # the dense matrix of 1500 panels, 8 * 1500^2 bytes = 18 MB, does not fit in 12 MB: matrix-free, O(N)
    assert "matrix-free" not in free and "matrix-free" in budget and "budget max_memory 0.012 GB" in budget
    # the same panels and equations; the matrix-free product integrates distant panel pairs by quadrature,
    # the dense matrix more of them exactly: they differ by 2e-5 of the largest term on this mesh, far below
    # the discretisation error (0.3 % of M at 1500 panels)
    a, b = _json(tmp_path / "a.json"), _json(tmp_path / "b.json")
    assert np.abs(b - a).max() <= 1e-4 * np.abs(a).max()


def test_a_budget_too_small_for_any_solver_is_one_error_line(capsys):
    assert main(["added-mass", "--hull", "sphere", "--panels", "800", "--max-memory", "100k"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("kbem: error: ") and "budget max_memory" in err


def test_worker_share():
    assert worker_memory_share(8 * 10**9, 4) == 2 * 10**9
    share = worker_memory_share(None, 2)
    assert share is None or share > 0


def test_each_local_worker_plans_within_its_share(tmp_path):
    """Two workers sharing 1.5 MB plan in 0.75 MB each: too little for the 320-panel dense solve (0.98 MB)
    and for its matrix-free one, so the solve is refused with the share in its message."""
    rng = np.random.default_rng(3)
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    v = m.vertices * rng.uniform(0.95, 1.05, size=(len(m.vertices), 1))  # no symmetry to fold on
    trimesh.Trimesh(v, m.faces, process=False).export(tmp_path / "lumpy.stl")
    (tmp_path / "v.toml").write_text('[meshes]\nfiles = ["lumpy.stl"]\n')
    store = tmp_path / "s.sqlite"
    summary = run_batch(tmp_path / "v.toml", store, workers=2, progress=False, max_memory=1_500_000)
    assert summary.failed == 1
    with ResultsStore(store, mode="r") as s:
        (row,) = s.results()
    assert row.error.startswith("InsufficientMemoryError") and "budget max_memory 0.00075 GB" in row.error
