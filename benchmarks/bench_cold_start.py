"""Cold and warm start of `kbem added-mass --hull sphere --panels 2000`: numba compilation against the cache.

The first run after an install compiles the numba kernels the command uses and
writes them to the cache; every later run loads them. Each row is one fresh
process `python -m pipelines.cli added-mass ...`, timed from outside (wall
clock), with NUMBA_CACHE_DIR pointing at a private temporary directory: "cold"
starts with it empty, "warm" reuses what the cold run wrote. A second table
breaks the cold run down: the numba kernels compiled and the seconds each took
(first-call time, from numba's compile events; a kernel's time includes the
kernels it calls that were not compiled yet).

    python benchmarks/bench_cold_start.py            # 2000 panels, 2 cold + 2 warm runs
    python benchmarks/bench_cold_start.py --quick    # 300 panels, one warm run on the default cache
                                                     # (the CI smoke run: no compilation)

Wall times depend on the load of the machine (7 processes on 2 cores in our
runs); compare cold against warm of the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: Run in the child: the CLI command, with numba's compile events recorded per dispatcher.
_CHILD = r"""
import json, sys, time
from numba.core import event

compiled = {}

class Timer(event.Listener):
    def __init__(self):
        self.starts = {}

    def on_start(self, ev):
        self.starts[id(ev.data["dispatcher"])] = time.perf_counter()

    def on_end(self, ev):
        d = ev.data["dispatcher"]
        name = f"{d.py_func.__module__}.{d.py_func.__qualname__}"
        compiled[name] = compiled.get(name, 0.0) + time.perf_counter() - self.starts.pop(id(d), time.perf_counter())

event.register("numba:compile", Timer())
from pipelines.cli import main
code = main(sys.argv[1:])
sys.stderr.write("COMPILED " + json.dumps(compiled) + "\n")
sys.exit(code)
"""


def _run(panels: int, cache: str | None, root: Path) -> tuple[float, dict]:
    env = {**os.environ, "PYTHONPATH": str(root)}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _CHILD, "added-mass", "--hull", "sphere", "--panels", str(panels)],
                          env=env, cwd=str(root), capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"kbem added-mass failed:\n{done.stderr[-2000:]}")
    line = [x for x in done.stderr.splitlines() if x.startswith("COMPILED ")][-1]
    return wall, json.loads(line[len("COMPILED "):])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="300 panels, one warm run on the default numba cache (no cold run: a smoke test)")
    parser.add_argument("--panels", type=int, default=None, help="panels of the sphere (default 2000)")
    parser.add_argument("--repeat", type=int, default=None, help="cold/warm pairs (default 2, 1 with --quick)")
    parser.add_argument("--root", type=Path, default=ROOT,
                        help="checkout to run (default: this one), e.g. an older commit unpacked by git archive")
    args = parser.parse_args(argv)
    panels = args.panels or (300 if args.quick else 2000)
    repeat = args.repeat or 2
    rows = []
    breakdown = {}
    if args.quick:
        warm, recompiled = _run(panels, os.environ.get("NUMBA_CACHE_DIR"), args.root)
        print(f"kbem added-mass --hull sphere --panels {panels} ({args.root}), quick: one run on the default cache")
        print(f"{'run':>4} {'warm s':>8} {'kernels compiled':>17}")
        print(f"{1:>4} {warm:8.2f} {len(recompiled):>17}")
        return 0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="kbem-numba-") as cache:
            cold, compiled = _run(panels, cache, args.root)
            warm, recompiled = _run(panels, cache, args.root)
        rows.append((cold, warm, len(compiled), len(recompiled)))
        breakdown = compiled
    print(f"kbem added-mass --hull sphere --panels {panels} ({args.root}): wall seconds per fresh process")
    print(f"{'run':>4} {'cold s':>8} {'warm s':>8} {'kernels compiled cold':>22} {'warm':>5}")
    for k, (cold, warm, nc, nw) in enumerate(rows, 1):
        print(f"{k:>4} {cold:8.2f} {warm:8.2f} {nc:>22} {nw:>5}")
    print()
    print("numba kernels compiled in the (last) cold run, first-call seconds (includes callees compiled then)")
    for name, seconds in sorted(breakdown.items(), key=lambda kv: -kv[1]):
        print(f"  {seconds:7.2f}  {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
