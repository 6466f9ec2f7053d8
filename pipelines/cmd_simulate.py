"""``kbem simulate``: integrate an internally actuated vehicle described by a scenario file."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

from kirchhoff.errors import InputError

__all__ = ["add_subparser", "run", "summary_table", "plot_run"]

log = logging.getLogger(__name__)

HELP = """Simulate a vehicle with internal rotors, a propeller shell and sliding masses (chapter 6 of
FOI-R-0537-SE): Kirchhoff's equations for the hull (reduced Euler-Poincare on SE(3)) with Lagrange's
equations for the joints, the fluid entering through the 6x6 tensors of the scenario file.

SCENARIO is a TOML file (see examples/underwater_screw.toml and pipelines/scenario.py for every
field); --example underwater-screw runs the built-in vehicle of section 6.3 instead. A table of the
run (distance, speed, invariants: the inertial impulse and the energy-work balance) is printed; the
time series go to --out (NPZ) and a figure to --plot (PNG). Outputs are written atomically. A run
longer than a few seconds shows a progress bar with its estimated time left; Ctrl-C stops it and keeps
what was computed (written like a finished run). The exit code is 0 when the run completed, 1 when it
diverged (the run up to the last finite state is written), 130 when interrupted, 2 on a bad scenario.
"""


def add_subparser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("simulate", help="simulate an internally actuated vehicle from a scenario file",
                              description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", type=Path, metavar="SCENARIO.toml",
                   help="scenario file (TOML); omit with --example")
    p.add_argument("--example", metavar="NAME", help="run a built-in scenario instead of a file: underwater-screw")
    p.add_argument("--out", type=Path, metavar="RUN.npz",
                   help="write the time series (s, m, rad, rad/s, m/s, N m, J; hull axes / inertial axes as named "
                        "in the file's arrays) as NPZ; overrides [output].npz")
    p.add_argument("--plot", type=Path, metavar="RUN.png",
                   help="write a PNG: centre-of-mass path (m), joint rates (rad/s), motor torques (N m), energy "
                        "and motor work (J); overrides [output].plot")
    p.add_argument("--duration", type=float, metavar="S", help="override [simulation].duration, seconds")
    p.add_argument("--dt", type=float, metavar="S", help="override [simulation].dt (RK4 step, output spacing), seconds")
    p.add_argument("--integrator", choices=("rk4", "dop853"),
                   help="override [simulation].integrator: rk4 = fixed-step Lie-group RK4, dop853 = adaptive reference")
    p.add_argument("--rrd", type=Path, metavar="RUN.rrd",
                   help="write a rerun recording of the run: the hull moving in inertial axes, its path and axes, "
                        "every internal body turning or sliding with its joint (drawn with its own mesh when its "
                        "fluid tensor came from a mesh or generator), and the time series (open it with "
                        "`rerun RUN.rrd`)")
    p.set_defaults(func=run)
    return p


def summary_table(scenario, result) -> str:
    """A table a person can read: the run and its invariants."""
    d = result.com[-1] - result.com[0]
    sim_time = float(result.times[-1])
    rows = [
        ("scenario", scenario.name),
        ("integrator", f"{result.method}, dt = {result.dt:g} s"),
        ("status", f"{result.status}: {result.message}"),
        ("simulated time", f"{sim_time:.6g} s" + ("" if result.status == "completed"
                                                   else f" of {scenario.duration:.6g} s ({result.status})")),
        ("wall time", f"{result.wall_time:.3g} s ({sim_time / max(result.wall_time, 1e-12):.3g} simulated s per wall s)"),
        ("centre of mass moved", f"[{d[0]:.6g}, {d[1]:.6g}, {d[2]:.6g}] m, |d| = {np.linalg.norm(d):.6g} m"),
        ("final speed of O", f"{np.linalg.norm(result.Omega[-1, 3:]):.6g} m/s"),
        ("energy T(0) -> T(end)", f"{result.energy[0]:.6g} J -> {result.energy[-1]:.6g} J"),
        ("motor work", f"{result.motor_work[-1]:.6g} J"),
        ("max |T - T0 - W|", f"{result.energy_balance_error():.3g} J"),
        ("max |impulse drift|", f"{result.impulse_drift():.3g} (kg m^2/s, kg m/s; inertial frame)"),
    ]
    table = getattr(scenario, "hull_fluid_table", None)
    if table is not None:  # a plane: only the impulse along it and the angular impulse about its normal are kept
        n = table.normal
        along = result.impulse[:, 3:] - np.outer(result.impulse[:, 3:] @ n, n)
        kept = max(float(np.abs(along - along[0]).max()), float(np.abs(result.impulse[:, :3] @ n - result.impulse[0, :3] @ n).max()))
        rows[-1] = ("max |impulse drift|", f"{kept:.3g} along the plane and about its normal (the conserved parts; "
                    f"the impulse across it changes by {np.abs(result.impulse[:, 3:] @ n - result.impulse[0, 3:] @ n).max():.3g} "
                    "kg m/s: the fluid's force towards/away from the plane)")
    for k, name in enumerate(result.joint_names):
        unit = "rad" if scenario.vehicle.bodies and _kind(scenario, name) == "revolute" else "m"
        rows.append((f"joint {name}", f"q = {result.q[-1, k]:.6g} {unit}, qdot = {result.qdot[-1, k]:.6g} {unit}/s"))
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"{a:<{width}}  {b}" for a, b in rows)


def _kind(scenario, name) -> str:
    for b in scenario.vehicle.bodies:
        if b.name == name:
            return b.joint.kind
    return "revolute"


def plot_run(result, title: str = "") -> bytes:
    """PNG bytes of the run: the path, then one plot per quantity and unit (`pipelines.plots.simulation_png`)."""
    from pipelines.plots import simulation_png

    return simulation_png(result, title)


#: Bytes one stored sample of a run costs while it runs and in its result: the pose (4x4) and the state
#: (twist, joint positions and rates) as Python-held arrays, then the same as result arrays with the
#: quantities derived from them (energy, work, impulse, centre of mass, torques). A generous estimate.
_BYTES_PER_SAMPLE, _BYTES_PER_SAMPLE_PER_JOINT = 1200, 160


def _check_memory(scenario) -> None:
    """Refuse a run whose stored time series would not fit in memory (dt tiny against the duration)."""
    import psutil

    samples = scenario.duration / (scenario.dt * scenario.output_every) + 2
    need = samples * (_BYTES_PER_SAMPLE + _BYTES_PER_SAMPLE_PER_JOINT * scenario.vehicle.n_joints)
    free = psutil.virtual_memory().available
    if need > 0.5 * free:
        raise InputError(
            f"The run would store {samples:.3g} samples (duration {scenario.duration:g} s / (dt {scenario.dt:g} s "
            f"x output_every {scenario.output_every})), about {need / 1e9:.3g} GB, more than half of the "
            f"{free / 1e9:.3g} GB of free memory. Raise [simulation].output_every or --dt, or shorten --duration.")


def _mesh_arrays(scenario, result) -> dict:
    """The meshes the scenario's BEM tensors came from, for the NPZ (`kbem view` draws them):
    ``hull_vertices``/``hull_faces`` (m, hull coordinates) and the ``body_mesh_*`` arrays
    (`pipelines.viz_rerun.body_mesh_arrays`). A few thousand triangles each, so they are always kept."""
    from pipelines.viz_rerun import body_mesh_arrays

    out = body_mesh_arrays(result.body_names, scenario.body_meshes)
    if scenario.hull_mesh is not None:
        out["hull_vertices"], out["hull_faces"] = scenario.hull_mesh
    return out


def run(args) -> int:
    import dataclasses

    from pipelines.io import check_output_paths, check_output_suffix, save_npz_atomic, write_atomic
    from pipelines.scenario import example_scenario, load_scenario

    if args.scenario is not None and args.example is not None:
        raise InputError("Give either a scenario file or --example NAME, not both.")
    if args.scenario is None and args.example is None:
        raise InputError("No scenario given: pass SCENARIO.toml or --example underwater-screw.")
    scenario = example_scenario(args.example) if args.example else load_scenario(args.scenario)
    changes = {}
    for opt, key in (("duration", "duration"), ("dt", "dt"), ("integrator", "integrator")):
        value = getattr(args, opt)
        if value is not None:
            if opt in ("duration", "dt") and not (np.isfinite(value) and value > 0):
                raise InputError(f"--{opt} must be a positive number of seconds, got {value}.")
            changes[key] = value
    if changes:
        scenario = dataclasses.replace(scenario, **changes)
    if scenario.hull_fluid_table is not None and scenario.integrator != "rk4":
        raise InputError(f"--integrator {scenario.integrator}: a scenario whose [hull.fluid] is a sweep table (a "
                         "tensor over the distance from a plane) is integrated by rk4 only (kirchhoff.varying); "
                         "drop --integrator.")
    npz = args.out if args.out is not None else scenario.npz
    png = args.plot if args.plot is not None else scenario.plot
    check_output_paths(npz, png, args.rrd, inputs=scenario.inputs)  # fail before a long run, not after it
    check_output_suffix(npz, ".npz", "--out" if args.out is not None else "[output].npz", "the run (numpy)")
    check_output_suffix(png, ".png", "--plot" if args.plot is not None else "[output].plot", "the plot (PNG)")
    check_output_suffix(args.rrd, ".rrd", "--rrd", "the rerun recording")
    _check_memory(scenario)
    log.info("simulating %s for %g s", scenario.name, scenario.duration)
    result = _run_with_progress(scenario)
    print(summary_table(scenario, result))
    if npz is not None:
        save_npz_atomic(npz, **result.as_arrays(), **_mesh_arrays(scenario, result))
        print(f"wrote {npz}")
    if png is not None:
        write_atomic(png, plot_run(result, scenario.name))
        print(f"wrote {png}")
    if args.rrd is not None:
        from pipelines.viz_rerun import record_simulation

        record_simulation(result, args.rrd, scenario.hull_mesh, body_meshes=scenario.body_meshes)
        print(f"wrote {args.rrd}")
    if result.status in ("left the table", "diverged"):
        print(f"kbem: the run stopped at t = {result.times[-1]:.6g} s of {scenario.duration:.6g} s ({result.status}); "
              "the run up to then is written", file=sys.stderr)
    if result.status == "interrupted":
        print(f"kbem: interrupted at t = {result.times[-1]:.6g} s of {scenario.duration:.6g} s; the run up to "
              "then is written", file=sys.stderr)
        return 130
    return 0 if result.status == "completed" else 1


def _run_with_progress(scenario):
    """`run_scenario` with a progress bar on stderr in simulated seconds, shown once the run has taken 2 s:
    its rate and time left are the estimate of a long run's length."""
    from tqdm import tqdm

    from pipelines.scenario import run_scenario

    with tqdm(total=float(scenario.duration), desc="simulating", unit="s", delay=2.0, file=sys.stderr,
              bar_format="{desc}: {percentage:3.0f}% |{bar}| t = {n:.4g} of {total:.4g} s "
                         "[{elapsed} elapsed, {remaining} left]", dynamic_ncols=True) as bar:
        result = run_scenario(scenario, progress=lambda t: bar.update(t - bar.n))
        bar.update(float(result.times[-1]) - bar.n)
    return result
