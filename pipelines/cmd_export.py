"""``kbem export RESULT --to TARGET``: one fluid tensor in the file of the simulator you run."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

__all__ = ["add_export_arguments", "add_subparser", "check_export_options", "check_export_suffix", "run",
           "write_export"]

HELP = """Write a fluid added-mass tensor the way a simulator reads it: its order, signs, axes and point.

RESULT is the --json of `kbem added-mass`, a results store of `kbem batch` (with --variant), its
`kbem results --format json` export, or a scenario .toml (its [hull.fluid]).

targets (axes; reference point, default):
  gazebo            <fluid_added_mass> of a link's <inertial> (SDFormat 1.10+, gz-sim 7.3+, DART);
                    FLU; link origin (default: the mesh origin)
  gazebo-plugin     gz-sim Hydrodynamics system block, all 36 <xDotU>..<nDotR> (SNAME, = -tensor);
                    FLU; link origin (default: the mesh origin). Never together with `gazebo`.
  uuv-simulator     <hydrodynamic_model><added_mass> of UUV Simulator and DAVE on ROS 1 (36 numbers,
                    row-major); FRD; centre of gravity (default: the volume centroid; give --point
                    CoG, and keep the link origin there). DAVE on ROS 2 uses gz-sim: gazebo(-plugin)
  mss               Fossen's MSS: MA as Matlab text (.m) or a .mat file (by the --out suffix); FRD; CO
                    (default: the volume centroid, CO = CB as in MSS's remus100)
  pvs               PythonVehicleSimulator: MA as a numpy literal; FRD; CO (default: centroid)
  modelica          a Modelica record of the 36 SNAME parameters X_udot..N_rdot; FRD; CO (centroid)
  wamit             WAMIT .1 (PER = -1 and 0 lines, Abar = A / (rho L^k)); FLU; body origin (origin)
  capytaine-netcdf  Capytaine's dataset layout, added_mass(omega=inf, influenced_dof, radiating_dof);
                    FLU; rotation_center (default: the point the tensor was computed about)
  fmu               an FMI 2.0 co-simulation FMU (pythonfmu) of the whole vehicle, RESULT = a scenario
                    with [hull.rigid] and [hull.fluid]: inputs X Y Z (N) K M N (N m), outputs
                    u v w p q r, x y z, phi theta psi; FRD; O (default: the scenario's point)

FLU = x forward, y left, z up; FRD = x forward, y right, z down (A_FRD = T A_FLU T, T =
diag(1,-1,-1,1,-1,-1)). The tensor is moved to the point by eq. 2.17 and rotated by Ad (eq. 2.18);
every file says so, with the source, panels, rho and the error estimate when the input has one.
"""


def add_export_arguments(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """The options shared by `kbem export` and `kbem added-mass --export` (``prefix`` e.g. "export-")."""
    p.add_argument(f"--{prefix}frame", default=None, metavar="XYZ",
                   help="where the mesh's x, y, z axes point: three letters from F/B (forward/back), L/R "
                        "(left/right), U/D (up/down); default FLU (x forward, y left, z up; kbem's generated "
                        "hulls have x forward), e.g. FRD or RFU")
    p.add_argument(f"--{prefix}length", type=float, default=None, metavar="L",
                   help="wamit: the length scale ULEN in m of Abar = A / (rho L^k) (default 1 m); the .1 file "
                        "cannot hold it, so the command prints it")
    p.add_argument(f"--{prefix}link-name", default=None, metavar="NAME",
                   help="gazebo-plugin: the <link_name> the Hydrodynamics system acts on (default base_link)")


def add_subparser(subparsers) -> argparse.ArgumentParser:
    from pipelines.simulators import TARGETS

    p = subparsers.add_parser("export", help="write a tensor for Gazebo, UUV Simulator/DAVE, MSS, PythonVehicleSimulator, "
                                             "Modelica, WAMIT or Capytaine", description=HELP,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("result", type=Path, help="kbem added-mass --json file, results store (.sqlite), its JSON export, "
                                             "or scenario (.toml)")
    p.add_argument("--to", required=True, choices=tuple(TARGETS), metavar="TARGET",
                   help="simulator format: " + ", ".join(TARGETS))
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="write to FILE (atomically), with the target's suffix: gazebo, gazebo-plugin .sdf or .xml, "
                        "uuv-simulator .xacro or .xml, mss .m (text) or .mat (by the suffix), pvs .py, modelica .mo, "
                        "wamit .1, capytaine-netcdf .nc, fmu .fmu; default: print the text (the binary "
                        "capytaine-netcdf and fmu need --out)")
    p.add_argument("--point", default=None, metavar="origin|centroid|as-computed|X,Y,Z",
                   help="reference point of the exported tensor in the mesh's coordinates (m); default: the "
                        "target's (see above)")
    p.add_argument("--variant", default=None, metavar="NAME", help="the row of a results store to export (its variant id or key)")
    add_export_arguments(p)
    p.set_defaults(func=run)
    return p


#: The value of an export option left out (None on the command line).
EXPORT_DEFAULTS = {"frame": "FLU", "length": 1.0, "link_name": "base_link"}

#: The targets an option of only some targets applies to.
_OPTION_TARGETS = {"length": ("wamit",), "link_name": ("gazebo-plugin",)}


def check_export_options(target: str, point, frame, length, link_name, prefix: str = "", out=None) -> None:
    """Refuse, before anything is solved or written, the export options that are wrong whatever the tensor.

    ``prefix`` is the options' prefix on the command line ("export-" for ``kbem added-mass --export``), so that
    the message names the option the user typed. The target itself is checked by the caller. ``frame``,
    ``length`` and ``link_name`` None: not given (``EXPORT_DEFAULTS``); a length or link name given for a target
    that has none is refused, not ignored. ``out``: the output file (None: printed); a binary target needs one.
    """
    from pipelines.options import parse_point
    from pipelines.simulators import TARGETS, SimulatorExportError, parse_frame

    if out is None and TARGETS[target].binary and not prefix:
        raise SimulatorExportError(f"--to {target} writes a binary file: give --out FILE{TARGETS[target].suffix}.")

    for name, value in (("length", length), ("link_name", link_name)):
        if value is not None and target not in _OPTION_TARGETS[name]:
            option = f"--{prefix}{name.replace('_', '-')}"
            choose = "--export" if prefix else "--to"
            raise SimulatorExportError(f"{option} applies to {choose} {' or '.join(_OPTION_TARGETS[name])} only; the "
                                       f"{target} target has no such setting: drop {option}.")
    frame = EXPORT_DEFAULTS["frame"] if frame is None else frame
    length = EXPORT_DEFAULTS["length"] if length is None else length
    link_name = EXPORT_DEFAULTS["link_name"] if link_name is None else link_name
    try:
        parse_frame(frame)
    except SimulatorExportError as exc:
        raise SimulatorExportError(str(exc).replace("--frame", f"--{prefix}frame", 1)) from None
    if isinstance(point, str) and point.strip().lower() not in ("origin", "as-computed", "computed", "centroid"):
        try:
            parse_point(point)
        except ValueError:
            raise SimulatorExportError(f"--{prefix}point must be origin, centroid, as-computed or X,Y,Z in m (mesh "
                                       f"coordinates); got {point!r}.") from None
    if target == "wamit" and not (np.isfinite(length) and length > 0):
        raise SimulatorExportError(f"--{prefix}length (WAMIT's ULEN) must be a positive length in m, got {length!r}.")
    if target == "gazebo-plugin" and not re.fullmatch(r"[A-Za-z0-9_:/.\-]+", str(link_name)):
        raise SimulatorExportError(f"--{prefix}link-name {link_name!r} is not a plain SDF link name (letters, "
                                   "digits, _ : / . -).")


def check_export_suffix(target: str, out, option: str = "--out") -> None:
    """Refuse an export file whose suffix is not the target's (`pipelines.simulators.Target.suffixes`), before
    anything is solved or written; None (printed) passes."""
    from pipelines.io import check_output_suffix
    from pipelines.simulators import TARGETS

    check_output_suffix(out, TARGETS[target].suffixes, option, f"the {target} export")


def write_export(source, target: str, out, point, frame, length, link_name, stream) -> None:
    """Prepare, write (or print) and report one export; the report goes to ``stream`` (``frame``, ``length``,
    ``link_name`` None: ``EXPORT_DEFAULTS``)."""
    from pipelines import simulators
    from pipelines.simulators import format_point

    frame = EXPORT_DEFAULTS["frame"] if frame is None else frame
    length = EXPORT_DEFAULTS["length"] if length is None else length
    link_name = EXPORT_DEFAULTS["link_name"] if link_name is None else link_name

    prep = simulators.prepare(source, target, point, frame)
    scale = max(1.0, float(np.abs(prep.point_mesh).max()))
    text = simulators.export(prep, out, length=length, link_name=link_name)
    notes = [f"target      {target}: axes {prep.target.axes}, point = {prep.target.point_name}",
             (f"point       {prep.point_how}: {format_point(prep.point_mesh, scale)} m in the mesh's "
              f"coordinates; mesh axes taken as {prep.frame}"),
             f"rho         {prep.rho:g} kg/m^3"]
    if target == "wamit":
        notes.append(f"ULEN        L = {length:g} m (Abar = A / (rho L^k), k = 3, 4, 5); give L and rho to the reader")
    if target == "gazebo":
        notes.append("note        do not also set added mass in the Hydrodynamics plugin for this link")
    negative = simulators.negative_note(prep)
    if negative:
        notes.append(negative.replace("warning: ", "warning     ", 1))
    if text is not None:
        sys.stdout.write(text)
    else:
        notes.append(f"wrote       {out}")
    print("\n".join(notes), file=stream)


def run(args) -> int:
    from pipelines.io import check_output_paths
    from pipelines.simulators import load_source

    check_export_options(args.to, args.point, args.frame, args.length, args.link_name, out=args.out)
    check_output_paths(args.out, inputs=[args.result])
    check_export_suffix(args.to, args.out)
    source = load_source(args.result, args.variant)
    # with the text on stdout, the report goes to stderr so that `kbem export ... > file` holds only the snippet
    stream = sys.stdout if args.out is not None else sys.stderr
    write_export(source, args.to, args.out, args.point, args.frame, args.length, args.link_name, stream)
    return 0
