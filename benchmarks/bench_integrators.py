"""Speed and invariant drift of the Kirchhoff integrators (kirchhoff.integrators).

Body: a uniform, neutrally buoyant triaxial ellipsoid (semi-axes 1.0, 0.4, 0.25 m,
rho = 1025 kg/m^3) plus Lamb's fluid tensor, tumbling near its intermediate axis
with a translation (Omega0 below). Prints

* cold time: the first simulate() call in a fresh process with an empty numba
  cache (NUMBA_CACHE_DIR pointed at a temporary directory): compile + run;
* warm steps per second (best of 3): rk4 and lie-poisson, free and with
  gravity/buoyancy (r_G below r_B) + linear and quadratic damping in the
  compiled loop; rk4 through the Python loop (a TimeBodyWrench); scipy DOP853
  (right-hand-side evaluations per second);
* relative drift max_t |I(t) - I(0)| / |I(0)| of the energy, |p|^2 and p.pi
  after 1e5 steps of h = 0.02 s (free body), where RK4 drifts visibly and the
  Lie-Poisson Casimirs stay at round-off.

Usage: python benchmarks/bench_integrators.py [--steps 100000] [--dt 0.02] [--quick]
(--quick: 1e4 steps, no cold-compile subprocess: a CI smoke run).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

OMEGA0 = [0.05, 1.2, 0.3, 0.5, -0.2, 0.1]

COLD = """
import time, numpy as np
t0 = time.perf_counter()
import sys
sys.path.insert(0, {bench_dir!r})
from bench_integrators import ellipsoid_body
from kirchhoff.integrators import simulate
body = ellipsoid_body(free=True)
t1 = time.perf_counter()
simulate(body, {omega!r}, t_span=(0.0, 1.0), dt=0.01, method={method!r})
t2 = time.perf_counter()
print(f"{{t1 - t0:.3f}} {{t2 - t1:.3f}}")
"""


def ellipsoid_body(free: bool = True):
    """The benchmark body: uniform ellipsoid + Lamb's added mass, optionally gravity and damping."""
    from kirchhoff.dynamics import KirchhoffBody
    from kirchhoff.forces import GravityBuoyancy, LinearDamping, QuadraticDamping
    from kirchhoff.inertia import SpatialInertia
    from kirchhoff.lamb import lamb_ellipsoid

    rho = 1025.0
    a, b, c = 1.0, 0.4, 0.25
    V = 4.0 / 3.0 * np.pi * a * b * c
    m = rho * V
    I = m / 5.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    total = SpatialInertia.rigid_body(m, inertia_at_com=I) + lamb_ellipsoid((a, b, c), rho)
    if free:
        return KirchhoffBody(total)
    forces = (
        GravityBuoyancy(m, V, (0.0, 0.0, -0.02), (0.0, 0.0, 0.0), rho=rho),
        LinearDamping(np.diag([5.0, 5.0, 5.0, 20.0, 40.0, 40.0])),
        QuadraticDamping(np.diag([1.0, 1.0, 1.0, 10.0, 50.0, 50.0])),
    )
    return KirchhoffBody(total, forces)


def _best_rate(fn, steps, repeats=3):
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return steps / best, best


def cold_compile(method: str) -> tuple[float, float]:
    """(import + setup s, first simulate s) in a fresh process with an empty numba cache."""
    bench_dir = os.path.dirname(os.path.abspath(__file__))
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        code = COLD.format(bench_dir=bench_dir, omega=OMEGA0, method=method)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    t_import, t_first = (float(x) for x in out.stdout.split())
    return t_import, t_first


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=100_000, help="steps of the drift runs and the timings")
    parser.add_argument("--dt", type=float, default=0.02, help="step of the drift runs, s")
    parser.add_argument("--quick", action="store_true", help="1e4 steps, no cold compile: a smoke run")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps = 10_000

    from kirchhoff.forces import TimeBodyWrench
    from kirchhoff.integrators import simulate

    free = ellipsoid_body(free=True)
    forced = ellipsoid_body(free=False)
    n = args.steps
    print(f"ellipsoid 1.0 x 0.4 x 0.25 m + Lamb added mass, rho 1025 kg/m^3, Omega0 = {OMEGA0}")
    print(f"JJ diagonal (seed order): {np.round(np.diag(free.matrix), 3).tolist()}")

    if not args.quick:
        print("\ncold start (fresh process, empty numba cache)")
        print(f"{'method':<14}{'import+setup s':>16}{'first simulate s':>18}")
        for method in ("rk4", "lie-poisson"):
            ti, tf = cold_compile(method)
            print(f"{method:<14}{ti:>16.2f}{tf:>18.2f}")

    # warm up every path once
    for method in ("rk4", "lie-poisson"):
        simulate(free, OMEGA0, t_span=(0.0, 0.1), dt=0.01, method=method)
        simulate(forced, OMEGA0, t_span=(0.0, 0.1), dt=0.01, method=method)

    print(f"\nwarm speed (best of 3, {n} steps of {args.dt} s, one saved sample per 1000 steps)")
    print(f"{'case':<36}{'steps/s':>14}{'wall s':>10}")
    T = n * args.dt
    for label, body, method in (
        ("rk4, free", free, "rk4"),
        ("rk4, gravity + damping", forced, "rk4"),
        ("lie-poisson, free", free, "lie-poisson"),
        ("lie-poisson, gravity + damping", forced, "lie-poisson"),
    ):
        rate, wall = _best_rate(
            lambda body=body, method=method: simulate(body, OMEGA0, t_span=(0.0, T), dt=args.dt, method=method,
                                                    save_every=1000), n)
        print(f"{label:<36}{rate:>14,.0f}{wall:>10.3f}")
    slow = free.with_forces(TimeBodyWrench(lambda t: np.zeros(6)))
    m = max(1000, n // 100)
    rate, wall = _best_rate(lambda: simulate(slow, OMEGA0, t_span=(0.0, m * args.dt), dt=args.dt), m, repeats=1)
    print(f"{'rk4, Python loop (TimeBodyWrench)':<36}{rate:>14,.0f}{wall:>10.3f}")
    t = time.perf_counter()
    ref = simulate(free, OMEGA0, t_span=(0.0, 20.0), dt=0.1, method="scipy")
    wall = time.perf_counter() - t
    print(f"{'scipy DOP853 rtol 1e-12 (rhs evals)':<36}{ref.steps / wall:>14,.0f}{wall:>10.3f}")

    print(f"\nrelative drift after {n} steps of {args.dt} s (t = {T:g} s), free body")
    print(f"{'method':<14}{'energy':>12}{'|p|^2':>12}{'p.pi':>12}")
    for method in ("rk4", "lie-poisson"):
        tr = simulate(free, OMEGA0, t_span=(0.0, T), dt=args.dt, method=method, save_every=100)
        d = tr.relative_drift()
        print(f"{method:<14}{d['energy']:>12.2e}{d['p2']:>12.2e}{d['p.pi']:>12.2e}")
    tr = simulate(free, OMEGA0, t_span=(0.0, min(T, 200.0)), dt=args.dt, method="scipy")
    d = tr.relative_drift()
    print(f"{'scipy':<14}{d['energy']:>12.2e}{d['p2']:>12.2e}{d['p.pi']:>12.2e}   (over {min(T, 200.0):g} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
