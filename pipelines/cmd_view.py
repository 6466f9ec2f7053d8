"""``kbem view``: a rerun recording (.rrd) and/or PNG plots of a solved hull or of a simulation."""

from __future__ import annotations

import argparse
import zipfile
from pathlib import Path

import numpy as np

__all__ = ["add_subparser", "run", "parse_motion", "load_result", "record_added_mass", "record_simulation"]

from pipelines.viz_rerun import VizError, record_added_mass, record_simulation  # noqa: E402  (re-exported)

HELP = """Visualise a result file.

RESULT is either
  * a solved hull: the NPZ written by `kbem added-mass ... --npz OUT.npz` (mesh, surface potentials,
    tensor). The recording shows the hull coloured by the surface pressure p - p_inf (Pa, with a colour
    bar), streamlines of the flow relative to the body seeded on a disc upstream and coloured by speed,
    disturbance-velocity arrows near the hull, all for the motion --motion, and the six unit potentials
    in a row below; the PNG shows the pressure on the hull (0 Pa white, suction blue, stagnation red).
  * a simulation: the NPZ written by `kbem simulate ... --out run.npz`. The recording shows the hull
    moving (if the file holds the mesh), its path and axes, every internal body moving with its joint
    in the hull (world/vehicle/bodies/NAME: a rotor as a disc, a propeller shell as a ring, turning by
    the joint angle about the joint axis; a sliding mass as a box at its joint position; a body whose
    fluid tensor the scenario computed from a mesh or generator as that mesh, see-through), and one
    plot per quantity and unit: v (m/s), omega (rad/s), attitude (rad), joint angles (rad) or
    positions (m), rates, torques (N m) or forces (N), energy against motor work (J), impulse drift
    (log10); series that are rounding noise are recorded but not plotted. The PNG shows the path
    (x-y, x-z) and the same plots. Files written before runs stored their bodies'
    joints still load: their joints are then time series only.
The kind is detected from the arrays in the file. Without --rrd (and unless only --png is asked
for), the recording is written next to RESULT with the suffix .rrd.
"""


def add_subparser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("view", help="rerun recording / PNG plots of a solved hull or a simulation",
                              description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("result", type=Path, metavar="RESULT",
                   help="NPZ from `kbem added-mass --npz` (solved hull) or `kbem simulate --out` (simulation)")
    p.add_argument("--rrd", type=Path, metavar="FILE", help="write the rerun recording to FILE.rrd (open with `rerun FILE.rrd`)")
    p.add_argument("--motion", metavar="WX,WY,WZ,VX,VY,VZ", default=None,
                   help="body motion Omega for the pressure, flow field and streamlines of a solved hull: angular "
                        "velocity in rad/s then velocity of the reference point in m/s, body axes "
                        "(default 0,0,0,1,0,0: 1 m/s surge)")
    p.add_argument("--png", type=Path, metavar="FILE",
                   help="write a PNG: the surface pressure in Pa (solved hull) or the path and time series (simulation)")
    p.add_argument("--spawn", action="store_true",
                   help="open the recording in the rerun viewer afterwards (needs a display; else an error, nothing is written)")
    p.set_defaults(func=run)
    return p


def parse_motion(text: str | None) -> np.ndarray:
    """'wx,wy,wz,vx,vy,vz' (rad/s, m/s) -> (6,); None -> unit surge."""
    if text is None:
        return np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 6 or not np.all(np.isfinite(values)) or not np.any(values):
        raise VizError(f"--motion must be six numbers, not all zero, like 0,0,0.1,1,0,0 (wx,wy,wz in rad/s, "
                       f"vx,vy,vz in m/s); got {text!r}.")
    return np.array(values)


def load_result(path: Path):
    """('hull', SolvedHull) or ('simulation', SimulationData) from an NPZ file."""
    from pipelines.viz_rerun import SimulationData, SolvedHull

    path = Path(path)
    if not path.exists():
        raise VizError(f"{path}: no such file. Give the NPZ written by `kbem added-mass --npz` or `kbem simulate --out`.")
    if path.is_dir():
        raise VizError(f"{path} is a folder; give an NPZ file.")
    with open(path, "rb") as f:
        if f.read(4) != b"PK\x03\x04":  # an NPZ is a zip archive
            raise VizError(f"{path} is not an NPZ file (an NPZ is a zip archive of arrays); give the NPZ written by "
                           "`kbem added-mass --npz` or `kbem simulate --out`.")
    unreadable = (zipfile.BadZipFile, ValueError, OSError, EOFError)
    try:
        headers = _npz_headers(path)
    except unreadable as exc:
        raise _unreadable(path, exc) from None
    _check_npz_shapes(path, headers)  # before any array is read: a crafted file cannot blow up
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except unreadable as exc:
        raise _unreadable(path, exc) from None
    if "potentials" in arrays and "faces" in arrays:
        return "hull", SolvedHull.from_arrays(arrays)
    if "times" in arrays and "poses" in arrays:
        return "simulation", SimulationData.from_arrays(arrays)
    raise VizError(f"{path} is neither a solved hull (needs vertices, faces, potentials) nor a simulation "
                   f"(needs times, poses, velocities, energy); it holds {', '.join(sorted(arrays)) or 'nothing'}. "
                   "Write one with `kbem added-mass --npz` or `kbem simulate --out`.")


def _unreadable(path: Path, exc: Exception) -> VizError:
    return VizError(f"{path} is not a readable NPZ file ({exc}); give the NPZ written by `kbem added-mass --npz` "
                    "or `kbem simulate --out`.")


def _npz_headers(path: Path) -> dict:
    """name -> (shape, dtype) of every array of an NPZ, from the .npy headers only (no array is read)."""
    out = {}
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with z.open(info) as f:
                version = np.lib.format.read_magic(f)
                read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                shape, _, dtype = read(f)
            out[info.filename[:-4]] = (tuple(int(n) for n in shape), dtype)
    return out


def _check_npz_shapes(path: Path, headers: dict) -> None:
    """Refuse an NPZ whose arrays are larger than its kind of result holds, or than half the free memory.

    A solved hull of m panels (``faces`` (m, 3), m <= hulls.preflight.MAX_FILE_PANELS) holds arrays of at
    most 6 m values (``potentials`` (m, 6)), and at most 3 m + 3 vertices (the ``boundary_*`` arrays
    of a bounded solve: at most 9 values per image, bem.boundaries.MAX_IMAGES images); a simulation of T samples
    (``times`` (T,)) holds per-sample arrays of at most 64 values a sample, meshes of at most
    MAX_FILE_PANELS triangles and small per-body arrays.
    """
    from bem.boundaries import MAX_IMAGES
    from bem.method import available_memory_bytes
    from hulls.preflight import MAX_FILE_PANELS

    def size(name):
        shape = headers[name][0]
        return int(np.prod(shape, dtype=np.float64)) if shape else 1

    def refuse(name, limit, why):
        shape, dtype = headers[name]
        raise VizError(f"{path} is not a valid result file: array {name!r} has shape {shape} "
                       f"({size(name) * dtype.itemsize / 1e9:.3g} GB), more than the {limit:,} values {why}. "
                       "Give the NPZ written by `kbem added-mass --npz` or `kbem simulate --out`.")

    if "faces" in headers and "potentials" in headers:
        m = headers["faces"][0][0] if len(headers["faces"][0]) == 2 else 0
        if headers["faces"][0] != (m, 3) or not 0 < m <= MAX_FILE_PANELS:
            refuse("faces", 3 * MAX_FILE_PANELS, f"of at most {MAX_FILE_PANELS:,} triangles (m, 3)")
        for name in headers:
            limit = 3 * (3 * m + 3) if name == "vertices" else 6 * m + 64
            if name.startswith("boundary_"):  # the planes and images of a bounded solve (bem.boundaries)
                limit = max(limit, 9 * MAX_IMAGES + 64)
            if size(name) > limit:
                refuse(name, limit, f"a solved hull of {m:,} panels holds")
    elif "times" in headers:
        t = size("times")
        for name, (shape, _) in headers.items():
            mesh = "vertices" in name or "faces" in name or "mesh" in name
            limit = 9 * MAX_FILE_PANELS if mesh else (64 * (t + 1) if shape and shape[0] == t else 4096)
            if size(name) > limit:
                refuse(name, limit, f"a simulation of {t:,} samples holds")
    total = sum(size(name) * dtype.itemsize for name, (_, dtype) in headers.items())
    free = available_memory_bytes()
    if free is not None and total > 0.5 * free:
        raise VizError(f"{path} holds {total / 1e9:.3g} GB of arrays, more than half of the {free / 1e9:.3g} GB "
                       "of free memory; view it on a machine with more memory, or write a shorter run.")


def run(args) -> int:
    from bem.field import surface_pressure
    from pipelines import plots
    from pipelines.viz_rerun import require_display, motion_title, spawn_viewer

    motion = parse_motion(args.motion)
    kind, data = load_result(args.result)
    if args.motion is not None and kind != "hull":
        raise VizError("--motion applies to a solved hull only; a simulation already has its motion.")
    if args.spawn:
        require_display()
    rrd = args.rrd
    if rrd is None and (args.png is None or args.spawn):
        rrd = args.result.with_suffix(".rrd")
    from pipelines.io import check_output_paths, check_output_suffix

    check_output_paths(rrd, args.png, inputs=[args.result])
    check_output_suffix(args.rrd, ".rrd", "--rrd", "the rerun recording")
    check_output_suffix(args.png, ".png", "--png", "the picture (PNG)")
    if rrd is not None:
        if kind == "hull":
            record_added_mass(data, None, rrd, motion)
        else:
            record_simulation(data, rrd)
        print(f"wrote {rrd}")
    if args.png is not None:
        if kind == "hull":
            p = surface_pressure(data.vertices, data.faces, data.potentials, motion, point=data.point, rho=data.rho)
            plots.plot_hull_values(data.vertices, data.faces, p, args.png, label="p - p_inf (Pa)", scale="diverging",
                                   title=f"surface pressure p - p_inf, {motion_title(motion)}, rho = {data.rho:g} "
                                         f"kg/m^3: {p.min():.4g} .. {p.max():.4g} Pa")
        else:
            plots.plot_simulation(data, args.png)
        print(f"wrote {args.png}")
    if args.spawn and rrd is not None:
        spawn_viewer(rrd)
    return 0
