"""Batch throughput on a local Dask cluster, and the cost of the results store.

    python benchmarks/bench_batch.py            # 16 spheroids of ~2000 panels, 1 and 2 workers
    python benchmarks/bench_batch.py --quick    # CI smoke run: 4 variants of ~200 panels

Prints two tables:

* throughput: wall-clock time of ``run_batch`` (including starting and stopping
  the cluster), variants per minute, and the mean task time on a worker;
* store overhead: time to claim a key, and to write and commit one result
  (one transaction each, WAL), averaged over many calls.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings
from datetime import datetime
from pathlib import Path

import numpy as np

from pipelines.batch import run_batch
from pipelines.store import ResultsStore, RunIdentity
from pipelines.variants import SolverSettings, Variant


def spheroids(n: int, panels: int) -> list[Variant]:
    """n spheroids of semi-axes a = 1.0 .. 2.0 m, b = 0.25 m, about their centroids."""
    solver = SolverSettings(point="centroid")
    return [Variant(id=f"spheroid-{i:02d}", generator="spheroid",
                    params={"a": 1.0 + i / max(n - 1, 1), "b": 0.25, "panels": panels}, solver=solver)
            for i in range(n)]


def throughput(n: int, panels: int, workers: int, folder: Path) -> dict:
    store = folder / f"bench-{workers}.sqlite"
    summary = run_batch(spheroids(n, panels), store, workers=workers, progress=False)
    if summary.done != n:
        raise RuntimeError(f"benchmark batch did not complete: {summary.text()}")
    with ResultsStore(store, mode="r") as s:
        rows = s.results("done")
    # Steady rate: from the first claim to the last result, i.e. without cluster start and stop.
    first = min(datetime.fromisoformat(r.created_at) for r in rows)
    last = max(datetime.fromisoformat(r.finished_at) for r in rows)
    steady_s = (last - first).total_seconds()
    return {
        "workers": workers,
        "variants": n,
        "panels": int(statistics.mean(r.panels for r in rows)),
        "elapsed_s": summary.elapsed_s,
        "per_min": n / summary.elapsed_s * 60.0,
        "steady_per_min": n / steady_s * 60.0 if steady_s > 0 else float("nan"),
        "task_s": statistics.mean(r.time_total_s for r in rows),
    }


def store_overhead(n: int, folder: Path) -> dict:
    rng = np.random.default_rng(1)
    run = RunIdentity.new()
    v = Variant(id="x", mesh_path="/x.stl")
    a = rng.normal(size=(6, 6))
    result = {"status": "done", "tensor": (a + a.T).tolist(), "raw_matrix": a.tolist(), "point": [0.0, 0.0, 0.0],
              "rho": 1025.0, "panels": 1000, "asymmetry": 1e-4, "min_eigenvalue": 1.0, "method": "direct",
              "iterations": 0, "time_assembly_s": 0.1, "time_solve_s": 0.1, "time_total_s": 0.2,
              "worker": "w", "code_version": "bench"}
    claims, writes = [], []
    with ResultsStore(folder / "overhead.sqlite") as store:
        for i in range(n):
            t = time.perf_counter()
            store.claim(f"k{i}", v, run)
            claims.append(time.perf_counter() - t)
            t = time.perf_counter()
            store.record(f"k{i}", v, result, run)
            writes.append(time.perf_counter() - t)
    return {"n": n, "claim_ms": 1e3 * statistics.mean(claims), "write_ms": 1e3 * statistics.mean(writes),
            "write_p95_ms": 1e3 * float(np.percentile(writes, 95))}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="smoke run: 4 variants of ~200 panels, 200 store writes")
    args = parser.parse_args(argv)
    n, panels, writes = (4, 200, 200) if args.quick else (16, 2000, 2000)
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rows = [throughput(n, panels, w, folder) for w in (1, 2)]
        over = store_overhead(writes, folder)
    print(f"Batch throughput: {n} spheroids (a = 1..2 m, b = 0.25 m), local cluster, 1 thread per worker")
    print(f"{'workers':>7} {'variants':>8} {'panels':>6} {'elapsed s':>9} {'variants/min':>12} "
          f"{'steady /min':>11} {'mean task s':>11}")
    for r in rows:
        print(f"{r['workers']:>7} {r['variants']:>8} {r['panels']:>6} {r['elapsed_s']:>9.2f} {r['per_min']:>12.1f} "
              f"{r['steady_per_min']:>11.1f} {r['task_s']:>11.3f}")
    print("variants/min over the whole call (cluster start/stop included); steady: first claim to last result")
    print(f"speed-up 2 vs 1 worker: {rows[0]['elapsed_s'] / rows[1]['elapsed_s']:.2f}x (elapsed includes cluster start/stop)")
    print()
    print(f"Store overhead ({over['n']} results, one transaction each, WAL, synchronous=NORMAL)")
    print(f"{'claim ms':>9} {'write+commit ms':>16} {'write p95 ms':>13}")
    print(f"{over['claim_ms']:>9.3f} {over['write_ms']:>16.3f} {over['write_p95_ms']:>13.3f}")


if __name__ == "__main__":
    main()
