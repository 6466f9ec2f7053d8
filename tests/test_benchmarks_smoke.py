"""Every benchmark script runs in its quick mode, so none of them rots.

These check that the scripts run and print their table, not the figures
(benchmarks report figures; tests assert physics).
"""

import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parent.parent / "benchmarks").glob("*.py"))


def test_every_benchmark_is_listed():
    assert len(BENCHMARKS) >= 7


@pytest.mark.parametrize("script", BENCHMARKS, ids=lambda p: p.stem)
def test_benchmark_quick_mode_runs_and_prints_a_table(script):
    done = subprocess.run([sys.executable, str(script), "--quick"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    assert len(lines) >= 3, done.stdout


def test_unseen_estimate_cases_are_the_closed_bodies_they_name():
    """bench_estimate --unseen writes its bodies to mesh files and reads them back: each is one closed part
    (the hull and its pod two) of the volume its construction gives (the unions and the hole by manifold
    booleans kept exact)."""
    import importlib.util
    import math
    import warnings

    spec = importlib.util.spec_from_file_location("bench_estimate", BENCHMARKS[0].parent / "bench_estimate.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    volumes = {"l_bracket": 1.0 * 0.8 * 0.15 + 0.15 * 0.8 * 0.65,
               "box_with_hole": 0.4 - 0.4 * 8 * 0.25**2 * math.sin(2 * math.pi / 16),
               "cylinder_5": 2.0 * 12 * 0.2**2 * math.sin(2 * math.pi / 24),
               "duct": 0.6 * 16 * (0.5**2 - 0.4**2) * math.sin(2 * math.pi / 32)}
    parts = {"hull_and_pod": 2}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an STL's duplicate vertices merged
        for name in bench.UNSEEN:
            hull = bench.unseen_hull(name)
            assert len(hull.parts) == parts.get(name, 1), name
            assert hull.volume > 0.0, name
            if name in volumes:
                assert hull.volume == pytest.approx(volumes[name], rel=1e-6), name  # STL: float32
