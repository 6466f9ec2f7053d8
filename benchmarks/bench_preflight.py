"""Time and peak memory of refusing files that are too large or crafted, as a user runs kbem.

Each case is a fresh ``python -m pipelines.cli ...`` process on a file this script builds (sparse files:
their size costs no disk); the table gives its wall time, its peak resident memory (the interpreter with
numpy, scipy and trimesh imported is most of it) and the first words of its error. Before the preflight
checks the same files took (issue 14): the 2 GB .ply 127 s and 16.9 GB, the 2 GB .obj 53 s and 4.3 GB,
the crafted NPZ 2.4 GB in `kbem view`.

    python benchmarks/bench_preflight.py [--quick]
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _sparse(path: Path, size: int, head: bytes = b"") -> Path:
    with open(path, "wb") as f:
        f.write(head)
        f.truncate(size)
    return path


def _crafted_npz(path: Path) -> Path:
    """2.4 GB of potentials announced by a file of a few hundred bytes (a solved hull of 80 panels)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, shape, dtype in (("vertices", (42, 3), "<f8"), ("faces", (80, 3), "<i8"),
                                   ("potentials", (50_000_000, 6), "<f8")):
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
            z.writestr(f"{name}.npy", buf.getvalue() + b"\0" * 64)
    return path


def _run(argv: list[str]) -> tuple[float, float, int, str]:
    """Wall time (s), peak RSS (MB), exit code and first error line of one kbem process."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "pipelines.cli", *argv], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read()
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    return wall, usage.ru_maxrss / 1024.0, proc.returncode, (err.strip().splitlines() or [""])[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two cases only (the 2 GB .ply and the NPZ)")
    quick = parser.parse_args().quick
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cases = [
            ("2 GB sparse .ply", ["added-mass", str(_sparse(tmp / "big.ply", 2 * 1024**3))]),
            ("2 GB sparse .obj", ["added-mass", str(_sparse(tmp / "big.obj", 2 * 1024**3, b"# hull\n"))]),
            ("100 MB sparse .obj", ["added-mass", str(_sparse(tmp / "hole.obj", 100_000_000, b"v 0 0 0\n"))]),
            ("PLY header, 5M faces", ["added-mass", str(_write(tmp / "many.ply", (
                b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                b"property float z\nelement face 5000000\nproperty list uchar int vertex_indices\nend_header\n")))]),
            ("crafted NPZ (2.4 GB announced)", ["view", str(_crafted_npz(tmp / "crafted.npz")), "--png",
                                                str(tmp / "out.png")]),
        ]
        if quick:
            cases = [cases[0], cases[-1]]
        _, idle_rss, _, _ = _run(["--help"])
        print(f"interpreter start with the imports of `kbem --help`: peak {idle_rss:.0f} MB")
        print(f"{'case':<32} {'exit':>4} {'process s':>9} {'peak MB':>8} {'check ms':>8}  error")
        for label, argv in cases:
            wall, rss, code, err = _run(argv)
            print(f"{label:<32} {code:>4} {wall:>9.2f} {rss:>8.0f} {1e3 * _check_time(argv):>8.2f}  {err[:80]}")


def _check_time(argv: list[str]) -> float:
    """Seconds the refusing check itself takes, in this process (best of 5)."""
    from kirchhoff.errors import KbemError

    if argv[0] == "view":
        from pipelines.cmd_view import load_result as check
    else:
        from hulls.preflight import check_mesh_file as check
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        try:
            check(Path(argv[1]))
        except KbemError:
            pass
        best = min(best, time.perf_counter() - t0)
    return best


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


if __name__ == "__main__":
    main()
