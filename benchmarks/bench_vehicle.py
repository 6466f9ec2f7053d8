"""Benchmark of the internally actuated vehicle: speed and invariant drift of the chapter-6 example.

    python benchmarks/bench_vehicle.py            # the built-in underwater-screw scenario, 60 s
    python benchmarks/bench_vehicle.py --quick    # 10 s, for a CI smoke run

Prints a table per integrator (RK4 on SE(3) at several steps, DOP853 as the
reference): simulated seconds per wall second, the drift of the inertial
impulse (should be round-off: the vehicle is sealed), the energy-work balance
|T - T0 - W_motor| (the integrator's error), and the end position against the
DOP853 reference.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from pipelines.scenario import example_scenario, run_scenario


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="10 s of simulated time, two RK4 steps (CI smoke run)")
    args = p.parse_args(argv)
    base = example_scenario("underwater-screw")
    duration = 10.0 if args.quick else base.duration
    steps = (0.02, 0.01) if args.quick else (0.04, 0.02, 0.01, 0.005)
    ref = run_scenario(dataclasses.replace(base, duration=duration, integrator="dop853", dt=0.1, output_every=1,
                                           rtol=1e-11, atol=1e-13))
    rows = []
    for dt in steps:
        run = run_scenario(dataclasses.replace(base, duration=duration, dt=dt, output_every=int(round(0.1 / dt))))
        rows.append(("rk4", dt, run))
    rows.append(("dop853", float("nan"), ref))
    scale = max(np.abs(ref.energy).max(), 1e-300)
    header = ("integrator", "dt (s)", "sim s / wall s", "impulse drift", "|T-T0-W| (J)", "rel. to T_max",
              "|com - ref| (m)", "x_end (m)")
    lines = []
    for name, dt, run in rows:
        lines.append((name, "adaptive" if name == "dop853" else f"{dt:g}", f"{run.times[-1] / run.wall_time:.1f}",
                      f"{run.impulse_drift():.2e}", f"{run.energy_balance_error():.2e}",
                      f"{run.energy_balance_error() / scale:.1e}", f"{np.abs(run.com[-1] - ref.com[-1]).max():.1e}",
                      f"{run.com[-1, 0]:.6f}"))
    widths = [max(len(x) for x in col) for col in zip(header, *lines)]
    print(f"underwater screw (chapter 6), {duration:g} s simulated, {base.vehicle.n_joints} joints")
    for line in (header, tuple("-" * w for w in widths), *lines):
        print("  ".join(x.rjust(w) for x, w in zip(line, widths)))
    bad = [r for _, _, r in rows if r.status != "completed" or r.impulse_drift() > 1e-9]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
