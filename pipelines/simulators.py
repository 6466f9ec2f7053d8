"""The fluid tensor in the files of the simulators people run: Gazebo, UUV Simulator/DAVE, MSS,
PythonVehicleSimulator, Modelica, WAMIT and Capytaine.

Depends on: kirchhoff (SpatialInertia, se3), pipelines.io, pipelines.export (NetCDF writer),
pipelines.store and pipelines.scenario (reading the inputs); xarray for the NetCDF target,
scipy.io for MSS ``.mat``.

Not the results-store exporter (that is :mod:`pipelines.export`, ``kbem results``): this module
takes ONE tensor (a ``kbem added-mass --json`` result, a store row or a scenario's hull) and writes
it the way one simulator reads it, with that simulator's order, signs, axes and reference point.

Every target, its axes and its point (checked in the simulators' own sources):

=================  ======  ====================  =================================================
target             axes    point (default)       what is written
=================  ======  ====================  =================================================
gazebo             FLU     link origin (origin)  ``<fluid_added_mass>`` of a link's ``<inertial>``
                                                 (SDFormat 1.10+, gz-sim 7.3+ with DART): the 21
                                                 upper-triangle entries ``xx .. rr``, the tensor
                                                 itself (positive), marine order x y z p q r
gazebo-plugin      FLU     link origin (origin)  the ``gz::sim::systems::Hydrodynamics`` block:
                                                 all 36 ``<xDotU> .. <nDotR>`` = SNAME
                                                 derivatives = minus the tensor
uuv-simulator      FRD     CoG (centroid)        ``<hydrodynamic_model>`` ``<added_mass>`` (UUV
                                                 Simulator, DAVE on ROS 1): 36 numbers,
                                                 row-major, the tensor itself, marine order
mss                FRD     CO (centroid)         ``MA`` for Fossen's MSS: ``.m`` text or ``.mat``
pvs                FRD     CO (centroid)         ``MA`` as a numpy literal (PythonVehicleSimulator)
modelica           FRD     CO (centroid)         a record of the 36 SNAME parameters ``X_udot``..
wamit              FLU     body origin (origin)  WAMIT ``.1``: ``PER = -1`` (zero frequency) and
                                                 ``PER = 0`` (infinite frequency) lines,
                                                 ``Abar_ij = A_ij / (rho L^k)``
capytaine-netcdf   FLU     as computed           Capytaine's dataset layout:
                                                 ``added_mass(omega, influenced_dof,
                                                 radiating_dof)`` at ``omega = inf``
fmu                FRD     O (as computed)       an FMI 2.0 co-simulation FMU (pythonfmu) of the
                                                 whole vehicle (a scenario's [hull.rigid] + fluid)
                                                 running Kirchhoff's equations
=================  ======  ====================  =================================================

Axes. kbem's body axes are the mesh's coordinates; the generated hulls have x forward (nose at
+x). ``frame`` says what the mesh's x, y, z point to, as three letters from F/B (forward/back),
L/R (left/right = port/starboard), U/D (up/down): ``FLU`` (default: x forward, y left, z up, the
ROS/Gazebo/CAD convention) or e.g. ``FRD``, ``RFU``. The tensor is rotated with Ad (eq. 2.18) to
the target's axes: FLU (x forward, y left, z up) for Gazebo links, WAMIT and Capytaine; FRD
(x forward, y right, z down) for MSS, UUV Simulator and DAVE, ``A_FRD = T A_FLU T`` with
``T = diag(1, -1, -1, 1, -1, -1)`` in the marine order.

Point. ``point`` is ``"origin"`` (the mesh's origin), ``"centroid"`` (the volume centroid, the
centre of buoyancy), ``"as-computed"`` (the point the tensor was computed about) or three
coordinates in m in the mesh's coordinates. The tensor is moved there by eq. 2.17 before it is
rotated. UUV Simulator applies the added-mass force at the link's centre of gravity
(``AddRelativeForce``) with the velocities Gazebo reports for the link frame: keep the link origin at
the CoG (as its vehicle descriptions do) and give ``point`` = that CoG when it is not the centroid.
DAVE on ROS 2 (gz-sim) uses gz-sim's Hydrodynamics system: the ``gazebo-plugin`` target (or, better,
``gazebo``), FLU, about the link origin.

Orders and signs. Internal order is the thesis's (omega, v) = (p, q, r, u, v, w) with
``JJ = [[J, D], [D^T, M]]``; every target here uses the marine order (u, v, w, p, q, r) =
``[[M, D^T], [D, J]]``. SNAME derivatives are minus the tensor (``X_udot = -M11``).

MuJoCo is not a target: its fluid model (``fluidshape="ellipsoid"``) computes the virtual mass
and inertia of the ellipsoid fitted to a geom itself (Lamb's diagonal, about the geom centre in
the geom's axes) and cannot take a full 6x6 tensor; the tests use it as an independent check of
kbem's ellipsoid and of the ``ad*`` term.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kirchhoff.errors import KbemError
from kirchhoff.inertia import SNAME_NAMES, SpatialInertia
from kirchhoff.se3 import Ad, Ad_orthogonal

__all__ = [
    "CAPYTAINE_DOFS",
    "FMU_MAX_DT",
    "FRD_FROM_FLU",
    "GAZEBO_TAGS",
    "KINDS",
    "PLUGIN_TAGS",
    "TARGETS",
    "Prepared",
    "SimulatorExportError",
    "Source",
    "Target",
    "boundary_lines",
    "build_fmu",
    "capytaine_dataset",
    "export",
    "fluid_added_mass_from_sdf",
    "fmu_slave_source",
    "format_point",
    "frequency_limits",
    "gazebo_plugin_snippet",
    "gazebo_snippet",
    "hydrodynamics_from_sdf",
    "load_source",
    "marine_to_seed",
    "modelica_record",
    "mss_m",
    "mss_mat",
    "negative_note",
    "parse_frame",
    "prepare",
    "provenance_lines",
    "pvs_literal",
    "read_wamit_1",
    "render",
    "source_from_result_json",
    "uuv_added_mass_from_xml",
    "uuv_snippet",
    "wamit_1",
]


class SimulatorExportError(KbemError, ValueError):
    """A tensor cannot be exported as asked; the message says why and what to do."""


#: The rotation taking FLU coordinates (x forward, y left, z up) to FRD (x forward, y right, z down).
FRD_FROM_FLU = np.diag([1.0, -1.0, -1.0])
#: The 21 ``<fluid_added_mass>`` tags of SDFormat (sdf/1.10/inertial.sdf), in the spec's order.
GAZEBO_TAGS = ("xx", "xy", "xz", "xp", "xq", "xr", "yy", "yz", "yp", "yq", "yr",
               "zz", "zp", "zq", "zr", "pp", "pq", "pr", "qq", "qr", "rr")
_GZ_INDEX = {c: i for i, c in enumerate("xyzpqr")}
#: The 36 added-mass tags of gz-sim's Hydrodynamics system: row (force/moment) ``xyzkmn``, "Dot",
#: column (velocity) ``UVWPQR`` (Hydrodynamics.cc, SNAME 1950), ``[i][j]`` in the marine order.
PLUGIN_TAGS = tuple(tuple(f"{r}Dot{c}" for c in "UVWPQR") for r in "xyzkmn")
#: Capytaine's names of the rigid-body degrees of freedom, in the marine order.
CAPYTAINE_DOFS = ("Surge", "Sway", "Heave", "Roll", "Pitch", "Yaw")
_TO_MARINE = np.array([3, 4, 5, 0, 1, 2])
_TO_SEED = np.array([3, 4, 5, 0, 1, 2])  # the permutation is its own inverse
_DIRECTIONS = {"F": (0, 1.0), "B": (0, -1.0), "L": (1, 1.0), "R": (1, -1.0), "U": (2, 1.0), "D": (2, -1.0)}
#: Units of the marine-order entries: translation x translation kg, mixed kg m, rotation x rotation kg m^2.
_MARINE_UNITS = [["kg"] * 3 + ["kg m"] * 3] * 3 + [["kg m"] * 3 + ["kg m^2"] * 3] * 3


def marine_to_seed(A) -> np.ndarray:
    """A 6x6 in the marine order (u, v, w, p, q, r) -> the thesis order (p, q, r, u, v, w)."""
    A = np.asarray(A, dtype=float)
    return A[np.ix_(_TO_SEED, _TO_SEED)].copy()


# ------------------------------------------------------------------ inputs
@dataclass(frozen=True)
class Source:
    """One fluid tensor and where it came from.

    ``tensor`` is in the input's own axes (the mesh's coordinates), about its own point, seed order.
    ``error_estimate`` (6, 6) or None: per-entry error estimate of ``tensor`` (same order, axes,
    point and units). ``volume_centroid`` (3,) m or None. ``rigid``: the vehicle's own rigid-body
    tensor (same axes) when the input is a scenario, else None. ``boundary``: the ``"boundary"`` of a
    ``kbem added-mass --boundary`` result (its planes in the mesh's coordinates, images, clearance),
    the tensor being valid only at that position; None for an unbounded fluid. The other fields
    describe the solve.
    """

    tensor: SpatialInertia
    origin: str
    hull: str | None = None
    panels: int | None = None
    method: str | None = None
    symmetry: str | None = None
    volume_centroid: np.ndarray | None = None
    error_estimate: np.ndarray | None = None
    error_kind: str = ""
    raw_asymmetry: float | None = None
    rigid: SpatialInertia | None = None
    boundary: dict | None = None
    #: For a results-store row: () -> (volume centroid (3,) m or None, why none), called only when the centroid
    #: is wanted (rebuilding the row's hull can take a moment); None: ``volume_centroid`` is all there is.
    find_centroid: Callable[[], tuple[np.ndarray | None, str]] | None = field(default=None, compare=False, repr=False)


def _matrix(value, what: str, origin: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (6, 6) or not np.all(np.isfinite(a)):
        raise SimulatorExportError(f"{origin}: {what} is not a finite 6x6 matrix (seed order p q r u v w).")
    return a


def _error_estimate(data: dict, origin: str) -> tuple[np.ndarray | None, str]:
    """The per-entry error estimate of a result, if it has one (``error_estimate`` or Richardson's)."""
    est = data.get("error_estimate")
    if isinstance(est, dict):
        kind = str(est.get("model") or est.get("kind") or "error estimate")
        est = est.get("matrix", est.get("tensor"))
    else:
        summary = data.get("error_summary")
        kind = f"error estimate ({summary})" if isinstance(summary, str) and summary else "error estimate"
    if est is None and isinstance(data.get("extrapolated"), dict):
        est = data["extrapolated"].get("error_estimate")
        kind = "Richardson error estimate |fine - extrapolated|"
    if est is None:
        return None, ""
    return np.abs(_matrix(est, "error_estimate", origin)), kind


def source_from_result_json(data: dict, origin: str) -> Source:
    """A :class:`Source` from the dict of ``kbem added-mass --json`` (``pipelines.report.added_mass_json``)."""
    if isinstance(data, dict) and data.get("kind") == "kbem added-mass --sweep":
        raise SimulatorExportError(f"{origin} is a tensor table over the distance from a plane (kbem added-mass "
                                   "--sweep), not one tensor: export one position with kbem added-mass ... --boundary "
                                   "NAME:AXIS=VALUE --export TARGET.")
    if not isinstance(data, dict) or "matrix" not in data:
        raise SimulatorExportError(f"{origin} is not a `kbem added-mass --json` result (no 'matrix').")
    if isinstance(data.get("bodies"), list) and len(data["bodies"]) > 1:
        n = len(data["bodies"])
        raise SimulatorExportError(f"{origin} holds the {6 * n}x{6 * n} tensor of {n} bodies moving on their own "
                                   "(kbem added-mass --bodies separate); a simulator file takes one rigid body's 6x6: "
                                   "run kbem added-mass without --bodies separate (the parts moving together), or "
                                   "give each body its own mesh file and run.")
    if data.get("order", "seed") != "seed":
        raise SimulatorExportError(f"{origin}: order {data.get('order')!r}; expected the seed order (p q r u v w).")
    rho = data.get("rho")
    if not isinstance(rho, (int, float)) or not rho > 0:
        raise SimulatorExportError(f"{origin}: no positive 'rho' (kg/m^3); a fluid tensor needs its density.")
    point = np.array(data.get("point", (0.0, 0.0, 0.0)), dtype=float)
    hull = data.get("hull") if isinstance(data.get("hull"), dict) else {}
    centroid = hull.get("volume_centroid_m")
    est, kind = _error_estimate(data, origin)
    diag = data.get("diagnostics") if isinstance(data.get("diagnostics"), dict) else {}
    boundary = data.get("boundary")
    if boundary is not None:
        boundary = _checked_boundary(boundary, origin)
    return Source(
        SpatialInertia(_matrix(data["matrix"], "'matrix'", origin), point, float(rho), "fluid"),
        origin, hull.get("name"), data.get("panels"), diag.get("method"), data.get("symmetry"),
        None if centroid is None else np.array(centroid, dtype=float), est, kind, diag.get("asymmetry"),
        boundary=boundary)


def _checked_boundary(boundary, origin: str) -> dict:
    """The ``"boundary"`` of a bounded result, with each plane's normal (3,) and offset (m) checked."""
    planes = boundary.get("planes") if isinstance(boundary, dict) else None
    try:
        for plane in planes:
            n, d = np.array(plane["normal"], dtype=float), float(plane["offset"])
            if n.shape != (3,) or not np.all(np.isfinite(n)) or not np.isfinite(d) or plane["kind"] not in KINDS:
                raise ValueError(plane)
    except (KeyError, TypeError, ValueError):
        raise SimulatorExportError(f"{origin}: its 'boundary' is not the planes of `kbem added-mass --boundary` "
                                   "(each a normal, an offset in m and a kind rigid or zero); write it again.") from None
    if not planes:
        raise SimulatorExportError(f"{origin}: its 'boundary' has no plane; write it again with kbem added-mass.")
    return boundary


#: The kinds of plane a boundary has: dphi/dn = 0 (seabed, wall, rigid lid) or phi = 0 (high-frequency surface).
KINDS = ("rigid", "zero")


def boundary_lines(prep) -> list[str]:
    """What a bounded tensor is valid for (no comment markers): each plane, in the mesh's coordinates, and its
    distance from the exported point and from the hull; empty for a tensor of an unbounded fluid."""
    b = prep.source.boundary
    if b is None:
        return []
    lines = []
    for plane in b["planes"]:
        n, d = np.array(plane["normal"], dtype=float), float(plane["offset"])
        where = plane.get("description") or f"{plane.get('name', 'plane')} n . x = {d:g} m, n = {n.tolist()}"
        clear = plane.get("clearance_m")
        lines.append(f"valid only at this position: {where}, in the mesh's coordinates; the exported point is "
                     f"{float(n @ prep.point_mesh - d):.6g} m from it"
                     + (f", the hull's nearest point {float(clear):.6g} m" if clear is not None else ""))
    images = b.get("images")
    trunc = float(b.get("truncation_estimate") or 0.0)
    lines.append("the tensor depends on the distance from the plane(s): it holds for the hull at this distance only "
                 "(moving it across a plane changes it; kbem added-mass --sweep tabulates it, kbem simulate uses "
                 "the table)" + (f"; {images} image(s) of the hull" if images is not None else "")
                 + (f", image series truncated at an estimated {trunc:.2g} of the unbounded tensor" if trunc > 0 else ""))
    return lines


def stored_centroid(key, source, params, solver, mesh, point) -> tuple[np.ndarray | None, str]:
    """The volume centroid (3,) m of the hull a results-store row was computed for, or (None, why not).

    The store keeps the tensor about the point it was solved about, not the hull. A row solved about
    ``"centroid"`` has that centroid as its point. Otherwise the hull is rebuilt from what the row records (its
    generator and parameters, or its mesh file with the options it was read with) and its centroid is taken only
    if the rebuilt mesh is the one solved: its variant key (a hash of the mesh and the solver settings) is the
    row's ``key``. ``source``, ``params``, ``solver`` and ``mesh`` are the row's (`pipelines.store.StoredResult`).
    """
    import warnings

    from pipelines.variants import SolverSettings, Variant, variant_key

    if not isinstance(solver, dict) or not isinstance(source, str):
        return None, "the row records no solver settings and no hull source"
    if solver.get("point") == "centroid" and point is not None:
        return np.array(point, dtype=float), ""
    mesh = mesh if isinstance(mesh, dict) else {}
    units = mesh.get("units")
    units = units[len("--units "):] if isinstance(units, str) and units.startswith("--units ") else None
    try:
        settings = SolverSettings(**solver)
        if source.startswith("generator:"):
            v = Variant(id="stored", params=dict(params or {}), generator=source[len("generator:"):], solver=settings)
            what = f"its generator {v.generator!r} with the stored parameters"
        else:
            if not Path(source).is_file():
                return None, f"its mesh file {source} is not there to rebuild the hull from"
            v = Variant(id="stored", mesh_path=source, solver=settings, units=units,
                        repair=bool(mesh.get("repair", False)), up_axis=mesh.get("up_axis"),
                        coarsen=mesh.get("coarsen"))
            what = f"its mesh file {source}"
        with warnings.catch_warnings():  # the batch said them when it read the mesh
            warnings.simplefilter("ignore")
            hull = v.build()
    except (KbemError, OSError, TypeError, ValueError) as exc:
        return None, f"its hull could not be rebuilt ({type(exc).__name__}: {exc})"
    if variant_key(hull.vertices, hull.faces, settings) != key:
        return None, (f"the hull rebuilt from {what} is not the mesh that was solved (another variant key: the "
                      "generator or the file changed since the batch)")
    return np.asarray(hull.volume_centroid, dtype=float), ""


def _from_store(path: Path, variant: str | None) -> Source:
    from pipelines.store import ResultsStore

    with ResultsStore(path, mode="r") as store:
        rows = store.results("done")
    if not rows:
        raise SimulatorExportError(f"{path}: the results store has no finished (done) variant to export.")
    if variant is None:
        if len(rows) > 1:
            names = ", ".join(r.variant_id for r in rows[:8]) + (" ..." if len(rows) > 8 else "")
            raise SimulatorExportError(f"{path} holds {len(rows)} done variants; choose one with --variant NAME "
                                       f"(one of: {names}).")
        row = rows[0]
    else:
        match = [r for r in rows if variant in (r.variant_id, r.key)]
        if not match:
            raise SimulatorExportError(f"{path}: no done variant named {variant!r}; `kbem results {path}` lists them.")
        row = match[0]
    return Source(SpatialInertia(row.tensor, row.point, row.rho, "fluid"), f"{path} variant {row.variant_id}",
                  f"{row.variant_id} ({row.source})", row.panels, row.method, None, None, None, "", row.asymmetry,
                  find_centroid=lambda: stored_centroid(row.key, row.source, row.params, row.solver, row.mesh,
                                                        row.point))


def _from_scenario(path: Path) -> Source:
    from pipelines.scenario import load_scenario

    s = load_scenario(path)
    t = s.vehicle.hull_fluid
    if t is None:
        bodies = " (the tensors of its [[bodies]] are those bodies', not the hull's)" if s.vehicle.bodies else ""
        raise SimulatorExportError(
            f"{path}: the scenario has no [hull.fluid] tensor to export{bodies}; add a [hull.fluid] table with "
            "one of: json = \"hull.json\" (a `kbem added-mass --json` result), mesh = \"hull.stl\", generator = "
            "\"ellipsoid\" (with [hull.fluid.params]), matrix = the 6x6 in seed order, or J, D, M (rho in kg/m^3, "
            "point in m); or export the --json of `kbem added-mass` directly.")
    centroid = None
    if s.hull_mesh is not None:
        import trimesh

        centroid = np.asarray(trimesh.Trimesh(*s.hull_mesh, process=False).center_mass, dtype=float)
    if s.hull_fluid_table is not None:  # a tensor over the distance from a plane: no one tensor to export
        raise SimulatorExportError(
            f"{path}: [hull.fluid] is a sweep table, a tensor that changes with the distance from its plane; an "
            "export holds one tensor, and these files would take it for the unbounded fluid's. Export one "
            "position instead: kbem added-mass ... --boundary NAME:AXIS=VALUE --export TARGET (its file says at "
            "which distance it holds), or the unbounded --json of kbem added-mass.")
    if t.rho is None:
        raise SimulatorExportError(f"{path}: [hull.fluid] has no rho; add rho = 1025.0 (kg/m^3) to it.")
    rigid = None if s.vehicle.bodies else s.vehicle.hull_rigid
    return Source(t, f"{path} [hull.fluid]", s.name, None, None, None, centroid, rigid=rigid)


def load_source(path, variant: str | None = None) -> Source:
    """The tensor of a ``kbem added-mass --json`` file, a results store (``.sqlite``/``.db``; pick a row with
    ``variant``) or a scenario (``.toml``: its ``[hull.fluid]``)."""
    try:
        return _load_source(Path(path), variant)
    except KbemError as exc:
        if str(path) in str(exc):
            raise
        raise SimulatorExportError(f"{path}: cannot take a tensor from it: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:  # a field missing or of the wrong kind in a hand-made file
        what = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)
        raise SimulatorExportError(f"{path}: cannot take a tensor from it ({what}); give the --json of `kbem "
                                   "added-mass`, a results store or a scenario .toml.") from None


def _load_source(path: Path, variant: str | None) -> Source:
    if not path.is_file():
        raise SimulatorExportError(f"{path}: no such file; give the --json of `kbem added-mass`, a results "
                                   "store or a scenario .toml.")
    suffix = path.suffix.lower()
    if variant is not None and suffix not in (".sqlite", ".db", ".sqlite3", ".json"):
        raise SimulatorExportError("--variant picks a row of a results store (.sqlite) or of its JSON export; "
                                   f"{path} is neither.")
    if suffix in (".sqlite", ".db", ".sqlite3"):
        return _from_store(path, variant)
    if suffix == ".toml":
        return _from_scenario(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SimulatorExportError(f"cannot read {path} as JSON ({exc}); give the --json of `kbem added-mass`, a "
                                   "results store or a scenario .toml.") from None
    if isinstance(data, dict) and isinstance(data.get("results"), list):  # `kbem results --format json`
        done = [r for r in data["results"] if r.get("status") == "done"]
        if variant is not None:
            done = [r for r in done if variant in (r.get("variant_id"), r.get("key"))]
        if len(done) != 1:
            raise SimulatorExportError(f"{path} holds {len(done)} matching done variants; choose one with "
                                       "--variant NAME.")
        r = done[0]
        return Source(SpatialInertia(_matrix(r.get("tensor"), "'tensor'", str(path)), r["point"], r["rho"], "fluid"),
                      f"{path} variant {r['variant_id']}", f"{r['variant_id']} ({r.get('source')})", r.get("panels"),
                      r.get("method"), None, None, None, "", r.get("asymmetry"),
                      find_centroid=lambda: stored_centroid(r.get("key"), r.get("source"), r.get("params"),
                                                            r.get("solver"), r.get("mesh"), r["point"]))
    if variant is not None:
        raise SimulatorExportError(f"--variant picks a row of a results store or of its `kbem results --format json` "
                                   f"export; {path} holds one tensor: drop --variant.")
    return source_from_result_json(data, str(path))


# ------------------------------------------------------------------ frames and points
def parse_frame(text: str) -> np.ndarray:
    """The rotation Q with ``x_FLU = Q x_mesh`` from three letters naming where the mesh's x, y, z point.

    Letters: F/B forward/back, L/R left (port)/right (starboard), U/D up/down; e.g. ``FLU`` (identity),
    ``FRD``, ``RFU`` (x right, y forward, z up). A left-handed assignment (a mirror image) is refused.
    """
    letters = str(text).strip().upper()
    if len(letters) != 3 or any(c not in _DIRECTIONS for c in letters):
        raise SimulatorExportError(f"--frame must be three letters from F/B, L/R, U/D saying where the mesh's "
                                   f"x, y, z point, e.g. FLU (x forward, y left, z up) or FRD; got {text!r}.")
    Q = np.zeros((3, 3))
    for i, c in enumerate(letters):
        axis, sign = _DIRECTIONS[c]
        Q[axis, i] = sign
    if sorted(_DIRECTIONS[c][0] for c in letters) != [0, 1, 2]:
        raise SimulatorExportError(f"--frame {text!r} names one direction twice; give each of forward/back, "
                                   "left/right, up/down once, e.g. FLU.")
    if np.linalg.det(Q) < 0:
        raise SimulatorExportError(f"--frame {text!r} is left-handed (a mirror image of the vehicle); mesh axes "
                                   "are right-handed: e.g. FLU, FRD, RFU, BRU.")
    return Q


@dataclass(frozen=True)
class Target:
    """A simulator's conventions: axes (``"FLU"``/``"FRD"``), point name and default, file suffix."""

    name: str
    axes: str
    point_name: str
    default_point: str
    suffix: str
    binary: bool = False
    other_suffixes: tuple = ()  # further file name endings an --out of this target may have

    @property
    def suffixes(self) -> tuple:
        """Every suffix an --out file of this target may have, the default first."""
        return (self.suffix, *self.other_suffixes)


TARGETS = {
    "gazebo": Target("gazebo", "FLU", "link origin", "origin", ".sdf", other_suffixes=(".xml",)),
    "gazebo-plugin": Target("gazebo-plugin", "FLU", "link origin", "origin", ".sdf", other_suffixes=(".xml",)),
    "uuv-simulator": Target("uuv-simulator", "FRD", "centre of gravity (CoG) of the link", "centroid", ".xacro",
                            other_suffixes=(".xml",)),
    "mss": Target("mss", "FRD", "CO (body-fixed origin of Fossen's equations)", "centroid", ".m", other_suffixes=(".mat",)),
    "pvs": Target("pvs", "FRD", "CO (body-fixed origin of Fossen's equations)", "centroid", ".py"),
    "modelica": Target("modelica", "FRD", "CO (body-fixed origin of Fossen's equations)", "centroid", ".mo"),
    "wamit": Target("wamit", "FLU", "origin of the body coordinate system", "origin", ".1"),
    "capytaine-netcdf": Target("capytaine-netcdf", "FLU", "rotation_center", "as-computed", ".nc", binary=True),
    "fmu": Target("fmu", "FRD", "body point O of Kirchhoff's equations", "as-computed", ".fmu", binary=True),
}

_AXES_TEXT = {"FLU": "x forward, y left (port), z up", "FRD": "x forward, y right (starboard), z down"}


@dataclass(frozen=True)
class Prepared:
    """A tensor made ready for one target.

    ``tensor``: seed order, in the target's axes, about the target's point (its coordinates in the target's
    axes). ``point_mesh``: the same point in the mesh's coordinates (m). ``error_estimate``: a bound on the
    per-entry error of ``tensor`` (|transformations| applied to the source's estimate), or None.
    """

    target: Target
    tensor: SpatialInertia
    point_mesh: np.ndarray
    point_how: str
    frame: str
    source: Source
    error_estimate: np.ndarray | None
    rotation: np.ndarray

    @property
    def marine(self) -> np.ndarray:
        """The exported tensor in the marine order (u, v, w, p, q, r), symmetrised."""
        A = self.tensor.marine()
        return 0.5 * (A + A.T)

    @property
    def rho(self) -> float:
        return float(self.tensor.rho)


def _resolve_point(source: Source, point) -> tuple[np.ndarray, str]:
    if isinstance(point, str):
        key = point.strip().lower()
        if key == "origin":
            return np.zeros(3), "the mesh origin"
        if key in ("as-computed", "computed"):
            return np.array(source.tensor.point), "the point the tensor was computed about"
        if key == "centroid":
            centroid, why = source.volume_centroid, ""
            if centroid is None and source.find_centroid is not None:
                centroid, why = source.find_centroid()
            if centroid is None:
                raise SimulatorExportError(f"{source.origin} does not give the hull's volume centroid"
                                           + (f" ({why})" if why else "") + "; pass the point as --point X,Y,Z "
                                           "(m, mesh coordinates), or --point as-computed for the point the "
                                           f"tensor was computed about ({format_point(source.tensor.point)} m).")
            return np.array(centroid), "the volume centroid (centre of buoyancy)"
        from pipelines.options import parse_point

        try:
            return np.asarray(parse_point(point), dtype=float), "the given point"
        except ValueError:
            raise SimulatorExportError(f"--point must be origin, centroid, as-computed or X,Y,Z in m (mesh "
                                       f"coordinates); got {point!r}.") from None
    p = np.asarray(point, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise SimulatorExportError(f"point must be three finite coordinates in m, got {point!r}.")
    return p, "the given point"


def prepare(source: Source, target: str, point=None, frame: str = "FLU") -> Prepared:
    """Move the tensor to the target's point (eq. 2.17) and rotate it to the target's axes (eq. 2.18).

    ``point``: None (the target's default, see the module docstring), ``"origin"``, ``"centroid"``,
    ``"as-computed"``, ``"X,Y,Z"`` or a (3,) array, in the mesh's coordinates (m). ``frame``: where the mesh's
    x, y, z point (:func:`parse_frame`).
    """
    if target not in TARGETS:
        raise SimulatorExportError(f"unknown target {target!r}; choose one of {', '.join(TARGETS)}.")
    tgt = TARGETS[target]
    Q = parse_frame(frame)
    if tgt.axes == "FRD":
        Q = FRD_FROM_FLU @ Q
    p, how = _resolve_point(source, tgt.default_point if point is None else point)
    with np.errstate(over="ignore", invalid="ignore"):
        A = Ad(np.eye(3), p - source.tensor.point)
        finite = np.all(np.isfinite(A.T @ source.tensor.matrix @ A))
    if not finite:  # (not "The spatial inertia matrix holds NaN or inf." from deep inside)
        raise SimulatorExportError(f"--point {format_point(p)} m is so far from the point the tensor was computed "
                                   f"about ({format_point(source.tensor.point)} m) that the tensor about it overflows "
                                   "float64: give the reference point in m, on or near the body.")
    t = source.tensor.about(p).rotated(Q)
    est = None
    if source.error_estimate is not None:
        A_shift = np.abs(Ad(np.eye(3), p - source.tensor.point))
        A_rot = np.abs(Ad_orthogonal(Q))
        est = A_rot @ (A_shift.T @ source.error_estimate @ A_shift) @ A_rot.T
    return Prepared(tgt, t, p, how, str(frame).strip().upper(), source, est, Q)


# ------------------------------------------------------------------ text helpers
def _num(x: float) -> str:
    """Shortest text that reads back as the same double."""
    x = float(x)
    return "0" if x == 0 else repr(x)


def format_point(v, scale: float = 1.0) -> str:
    """Coordinates in m; round-off below 1e-12 of ``scale`` shows as 0."""
    return "(" + ", ".join(f"{0.0 if abs(x) < 1e-12 * scale else float(x):.6g}" for x in v) + ")"


def provenance_lines(prep: Prepared) -> list[str]:
    """Where the numbers came from and their conventions, one statement a line (no comment markers)."""
    s, t, tgt = prep.source, prep.tensor, prep.target
    scale = max(1.0, float(np.abs(prep.point_mesh).max()), float(np.abs(s.tensor.point).max()))
    fluid = "an unbounded ideal fluid" if s.boundary is None else "an ideal fluid bounded by plane(s), by images"
    lines = [f"kbem export, target {tgt.name}: fluid added mass of a body in {fluid}"]
    lines.append(f"source: {s.origin}" + (f"; hull {s.hull}" if s.hull else ""))
    lines += boundary_lines(prep)
    solve = []
    if s.panels:
        solve.append(f"{s.panels} panels")
    if s.method:
        solve.append(f"method {s.method}")
    if s.symmetry:
        solve.append(f"symmetry {s.symmetry}")
    if s.raw_asymmetry is not None:
        solve.append(f"raw asymmetry {float(s.raw_asymmetry):.2g}")
    if solve:
        lines.append("solve: " + ", ".join(solve))
    lines.append(f"rho = {prep.rho:g} kg/m^3 (the tensor is linear in rho)")
    moved = (f"moved there from {format_point(s.tensor.point, scale)} m by eq. 2.17 (D_A = D_O - (r_A x) M)"
             if np.any(prep.point_mesh != s.tensor.point) else "the point the tensor was computed about")
    lines.append(f"point: {tgt.point_name} = {prep.point_how}, {format_point(prep.point_mesh, scale)} m in the mesh's "
                 f"coordinates, {format_point(t.point, scale)} m in the exported axes; {moved}")
    lines.append(f"axes: {tgt.axes} ({_AXES_TEXT[tgt.axes]}); the mesh's axes were taken as {prep.frame}"
                 + (" (A_FRD = T A_FLU T, T = diag(1,-1,-1,1,-1,-1))" if tgt.axes == "FRD" else ""))
    note = negative_note(prep)
    if note:
        lines.append(note)
    if prep.error_estimate is not None:
        diag = np.diag(prep.marine)
        est = np.diag(prep.error_estimate[np.ix_(_TO_MARINE, _TO_MARINE)])
        rel = [f"{100 * e / d:.3g}%" if d > 0 else "n/a" for e, d in zip(est, diag)]
        lines.append(f"{s.error_kind or 'error estimate'} of the diagonal (u v w p q r): "
                     + ", ".join(f"{e:.3g}" for e in est) + " (" + ", ".join(rel) + ")")
    else:
        lines.append("error estimate: none in the input (the default run of kbem added-mass gives one; a run with "
                     "the option tol none does not)")
    return lines


def negative_note(prep: Prepared) -> str:
    """A warning line if the exported tensor is not positive semi-definite (a kinetic energy must be >= 0), else "".

    Discretisation or extrapolation error can push a term that is exactly zero (the roll inertia of a body of
    revolution) slightly negative; it is exported as computed, and said so.
    """
    lam = np.linalg.eigvalsh(prep.marine)
    scale = np.abs(prep.marine).max() or 1.0
    if lam[0] >= -1e-12 * scale:
        return ""
    return (f"warning: the tensor is not positive semi-definite: smallest eigenvalue {lam[0]:.3g} (largest entry "
            f"{scale:.3g}), written as computed; a kinetic energy is >= 0, so this is discretisation or "
            "extrapolation error on a term that is ~0 (e.g. the roll inertia of a body of revolution)")


def _xml_comment(lines: list[str]) -> str:
    body = "\n".join("  " + line.replace("--", "- -") for line in lines)
    return f"<!--\n{body}\n-->"


def _hash_comment(lines: list[str], mark: str) -> str:
    return "\n".join(f"{mark} {line}".rstrip() for line in lines)


def _matrix_rows(A, indent: str, sep: str = " ", end: str = "") -> list[str]:
    return [indent + sep.join(_num(x) for x in row) + end for row in A]


# ------------------------------------------------------------------ writers
def gazebo_snippet(prep: Prepared) -> str:
    """The SDF ``<fluid_added_mass>`` element (SDFormat 1.10+, sdf/1.10/inertial.sdf), for a link's ``<inertial>``.

    21 upper-triangle entries of the symmetric tensor in the marine order x, y, z, p, q, r (kg, kg m,
    kg m^2), positive (the tensor itself, not SNAME derivatives), link frame (FLU), about the link origin.
    gz-physics (dartsim ``AddedMassFeatures.cc``) reorders it rotations-first and adds it to the link's
    body node as a spatial inertia, so it is integrated implicitly with the rigid body.
    """
    A = prep.marine
    notes = provenance_lines(prep) + [
        "paste inside the link's <inertial> element (SDFormat >= 1.10, gz-sim >= 7.3 with the DART engine);",
        "entries: the tensor itself (positive), marine order x y z p q r, link frame, about the link origin;",
        "units: xx..zz kg, x/y/z with p/q/r kg m, pp..rr kg m^2.",
        "Do NOT also give added mass to the Hydrodynamics system for this link (the gazebo-plugin target):",
        "the fluid's inertia would be counted twice.",
    ]
    body = "\n".join(f"  <{tag}>{_num(A[_GZ_INDEX[tag[0]], _GZ_INDEX[tag[1]]])}</{tag}>" for tag in GAZEBO_TAGS)
    return f"{_xml_comment(notes)}\n<fluid_added_mass>\n{body}\n</fluid_added_mass>\n"


def gazebo_plugin_snippet(prep: Prepared, link_name: str = "base_link") -> str:
    """The ``gz::sim::systems::Hydrodynamics`` block with all 36 added-mass tags ``<xDotU> .. <nDotR>``.

    Values are SNAME derivatives, ``xDotU = X_udot = -M11``, row = force/moment (x y z k m n), column =
    acceleration (U V W P Q R), link frame (FLU), about the link origin (the plugin reads the link origin's
    velocity and applies the wrench there). All 36 are written because older gz-sim versions default missing
    ones to non-zero values (xDotU = 5, ...). Damping tags are not written (give them yourself).
    """
    if not re.fullmatch(r"[A-Za-z0-9_:/.\-]+", link_name):
        raise SimulatorExportError(f"--link-name {link_name!r} is not a plain SDF link name (letters, digits, _ : / . -).")
    A = prep.marine
    notes = provenance_lines(prep) + [
        "paste inside the <model>; <link_name> must be the link the tensor belongs to;",
        "values: SNAME derivatives (X_udot = -M11), tag <{x|y|z|k|m|n}Dot{U|V|W|P|Q|R}>, link frame, link origin;",
        "the plugin applies the added-mass force from the previous step's acceleration (explicitly): light bodies",
        "can go unstable (gz-sim #1923); its Coriolis term uses only the six diagonal entries (Hydrodynamics.cc).",
        "Prefer <fluid_added_mass> (the gazebo target), and never use both for one link (double counting).",
    ]
    tags = "\n".join(f"  <{PLUGIN_TAGS[i][j]}>{_num(-A[i, j])}</{PLUGIN_TAGS[i][j]}>" for i in range(6) for j in range(6))
    return (f"{_xml_comment(notes)}\n<plugin filename=\"gz-sim-hydrodynamics-system\" "
            f"name=\"gz::sim::systems::Hydrodynamics\">\n  <link_name>{link_name}</link_name>\n"
            f"  <water_density>{_num(prep.rho)}</water_density>\n{tags}\n</plugin>\n")


def uuv_snippet(prep: Prepared) -> str:
    """UUV Simulator / DAVE ``<hydrodynamic_model>`` with the 36 ``<added_mass>`` numbers.

    Row-major 6x6 (``Ma(row, col) = added_mass[6*row + col]``, HydrodynamicModel.cc), the tensor itself
    (positive), marine order u v w p q r, FRD (the plugin converts Gazebo's link velocities with
    ``ToNEDConvention``), about the centre of gravity (``AddRelativeForce``).
    """
    notes = provenance_lines(prep) + [
        "paste inside the <link name=\"...base_link\"> of the vehicle's uuv_underwater_object plugin",
        "(libuuv_underwater_object_ros_plugin.so), next to <volume>, <center_of_buoyancy> and the damping;",
        "values: the tensor itself (positive), row-major, marine order u v w p q r, FRD axes, about the CoG.",
    ]
    rows = "\n".join(_matrix_rows(prep.marine, "      "))
    return (f"{_xml_comment(notes)}\n<hydrodynamic_model>\n  <type>fossen</type>\n  <added_mass>\n{rows}\n"
            "  </added_mass>\n</hydrodynamic_model>\n")


def _fossen_notes(prep: Prepared, mark: str, use: list[str]) -> str:
    lines = provenance_lines(prep) + [
        "MA: Fossen's added-mass matrix, 6x6, order (u v w p q r), FRD axes, about the CO; the tensor",
        "itself (positive): MA = -[X_udot ... N_rdot]; units kg, kg m, kg m^2."] + use
    return _hash_comment(lines, mark)


def mss_m(prep: Prepared) -> str:
    """Matlab text for Fossen's MSS toolbox: ``MA`` (6x6), ``rho``, ``r_CO`` (the CO in the mesh's coordinates)."""
    notes = _fossen_notes(prep, "%", ["use: M = MRB + MA; C = m2c(MRB, nu) + m2c(MA, nu) (MSS m2c.m)."])
    rows = _matrix_rows(prep.marine, "    ", " ", ";")
    return (f"{notes}\nMA = [\n" + "\n".join(rows) + "\n];\n"
            f"rho = {_num(prep.rho)};  % kg/m^3\n"
            f"r_CO = [{' '.join(_num(x) for x in prep.point_mesh)}];  % m, the CO in the mesh's coordinates\n")


def mss_mat(prep: Prepared) -> dict:
    """The variables of the MSS ``.mat`` file (``scipy.io.savemat``): MA, rho, r_CO and text fields."""
    return {"MA": prep.marine, "rho": prep.rho, "r_CO": np.asarray(prep.point_mesh, dtype=float),
            "order": "u v w p q r", "axes": "FRD: " + _AXES_TEXT["FRD"], "reference_point": "CO",
            "provenance": "\n".join(provenance_lines(prep))}


def pvs_literal(prep: Prepared) -> str:
    """A Python snippet for PythonVehicleSimulator: ``MA = np.array(...)`` (6x6) and ``rho``."""
    notes = _fossen_notes(prep, "#", [
        "use in a vehicle's __init__: self.MA = MA; self.M = self.MRB + self.MA;",
        "in dynamics(): CA = m2c(self.MA, nu_r) (python_vehicle_simulator.lib.gnc)."])
    rows = _matrix_rows(prep.marine, "    [", ", ", "],")
    return (f"{notes}\nimport numpy as np\n\nMA = np.array([\n" + "\n".join(rows) + "\n])\n"
            f"rho = {_num(prep.rho)}  # kg/m^3\n")


_MODELICA_UNITS = {"kg": "kg", "kg m": "kg.m", "kg m^2": "kg.m2"}


def modelica_record(prep: Prepared, name: str = "AddedMass") -> str:
    """A Modelica record of the 36 SNAME derivatives ``X_udot .. N_rdot`` (= minus the tensor), FRD, about the CO."""
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise SimulatorExportError(f"Modelica record name {name!r} is not an identifier (letters, digits, _).")
    A = prep.marine
    notes = _hash_comment(provenance_lines(prep) + [
        "SNAME derivatives X_udot = -M11 (Fossen): force X = X_udot du/dt + ..., FRD axes, about the CO."], "//")
    params = "\n".join(
        f"  parameter Real {SNAME_NAMES[i][j]}(unit=\"{_MODELICA_UNITS[_MARINE_UNITS[i][j]]}\") = {_num(-A[i, j])};"
        for i in range(6) for j in range(6))
    return (f"{notes}\nrecord {name} \"Fluid added mass: SNAME derivatives, FRD axes, about the CO\"\n"
            f"{params}\n  parameter Real rho(unit=\"kg/m3\") = {_num(prep.rho)} \"fluid density\";\n"
            f"end {name};\n")


def _wamit_k(i: int, j: int) -> int:
    return 3 + (i >= 3) + (j >= 3)


def wamit_1(prep: Prepared, length: float = 1.0) -> str:
    """WAMIT ``.1`` lines ``PER I J Abar_ij`` for PER = -1 (zero frequency) and PER = 0 (infinite frequency).

    ``Abar_ij = A_ij / (rho L^k)``, k = 3 (both translations), 4 (mixed), 5 (both rotations), ``L`` = WAMIT's
    ULEN in m (the file cannot hold it, nor rho: give both to the reader). Modes 1..6 = surge, sway, heave,
    roll, pitch, yaw, body axes FLU, about the origin of the body coordinates. An unbounded fluid has no
    free surface, so both lines hold the same tensor; so does a fluid bounded by a seabed or walls only.
    Beside a free surface (``kbem added-mass --boundary surface:...``) the tensor is one of the two limits:
    phi = 0 the infinite frequency (PER = 0 only), the rigid lid the zero frequency (PER = -1 only), see
    :func:`frequency_limits`. No comments: the format is purely numeric.
    """
    if not (np.isfinite(length) and length > 0):
        raise SimulatorExportError(f"--length (WAMIT's ULEN) must be a positive length in m, got {length!r}.")
    A = prep.marine
    out = []
    for per in frequency_limits(prep.source)[0]:
        for i in range(6):
            for j in range(6):
                out.append(f"{per: .6E} {i + 1:5d} {j + 1:5d} {A[i, j] / (prep.rho * length ** _wamit_k(i, j)): .16E}")
    return "\n".join(out) + "\n"


def frequency_limits(source: Source) -> tuple[tuple[float, ...], str]:
    """(WAMIT periods, words): the wave-frequency limits the tensor of ``source`` stands for.

    Unbounded, or bounded by a seabed or walls only: no free surface, both limits (PER = -1 and 0)
    are the same tensor. A free surface with phi = 0 on it is the infinite-frequency limit (PER = 0);
    the rigid lid (dphi/dn = 0 on the surface) the zero-frequency limit (PER = -1).
    """
    planes = [] if source.boundary is None else source.boundary["planes"]
    surfaces = [p for p in planes if str(p.get("name", "")).startswith("surface")]
    if any(p["kind"] == "zero" for p in surfaces):
        return (0.0,), "the infinite-frequency limit (phi = 0 on the free surface)"
    if surfaces:
        return (-1.0,), "the zero-frequency limit (rigid lid: dphi/dn = 0 on the free surface)"
    return (-1.0, 0.0), "both limits (no free surface: zero and infinite frequency give the same tensor)"


def _capytaine_surface(source: Source, rotation=None) -> tuple[float, float, float, float]:
    """(omega, free_surface z, water_depth, sea_bottom z) of Capytaine's dataset for ``source`` (rad/s, m).

    Capytaine's free surface is a horizontal plane z = free_surface with the fluid below (inf: none), its sea
    bottom the plane z = sea_bottom (-inf: none), and ``water_depth = free_surface - sea_bottom``
    (``capytaine.tools.deprecation_handling._get_water_depth``): inf without a free surface, even above a
    seabed (Capytaine's problems refuse a finite water_depth with free_surface = inf: "Problems with a sea
    bottom but no free surface have not been implemented"), so a seabed without a surface is kept in
    sea_bottom. The tensor's planes are used where they are such planes (normal along the target's z);
    ``rotation`` (3, 3) maps the mesh's coordinates to the target's (FLU) axes, as the tensor was rotated.
    """
    planes = [] if source.boundary is None else source.boundary["planes"]
    omega = np.inf if frequency_limits(source)[0] != (-1.0,) else 0.0
    Q = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)

    def height(p):   # z in the target's axes of a plane horizontal there, else None
        n = Q @ np.array(p["normal"], dtype=float)   # the plane n . x = d, in the rotated coordinates Q x
        return float(p["offset"]) * float(n[2]) if abs(abs(n[2]) - 1.0) < 1e-12 else None

    surface = [height(p) for p in planes if str(p.get("name", "")).startswith("surface") and height(p) is not None]
    bottom = [height(p) for p in planes if str(p.get("name", "")).split(" ")[0] in ("seabed", "bottom")
              and height(p) is not None]
    z_s = surface[0] if surface else np.inf
    z_b = bottom[0] if bottom else -np.inf
    return omega, z_s, z_s - z_b, z_b


def capytaine_dataset(prep: Prepared):
    """An ``xarray.Dataset`` in Capytaine's layout: ``added_mass(omega, influenced_dof, radiating_dof)`` at
    ``omega = inf`` (kg, kg m, kg m^2), ``radiation_damping`` (zero), dof names Surge..Yaw, ``rho``, ``g``,
    ``water_depth = inf``, ``forward_speed = 0``, ``rotation_center`` (m, FLU axes). Capytaine itself cannot
    store the unbounded case (its assemble_dataset drops free_surface = inf, Capytaine issue #88).
    A bounded tensor (``kbem added-mass --boundary``): ``omega`` 0 for the rigid lid, inf otherwise
    (:func:`frequency_limits`); ``free_surface`` the height z of a horizontal surface plane (inf: none),
    ``sea_bottom`` the height z of a horizontal seabed (-inf: none) and ``water_depth`` = free_surface -
    sea_bottom, as Capytaine defines it (m, FLU axes; inf without a surface, the seabed then only in
    sea_bottom: see :func:`_capytaine_surface`); every plane, and that the tensor holds at this position
    only, in the ``provenance`` attribute."""
    import xarray as xr

    A = prep.marine[None, :, :]
    dofs = np.array(CAPYTAINE_DOFS, dtype=object)
    omega, z_surface, depth, z_bottom = _capytaine_surface(prep.source, prep.rotation)
    if np.isfinite(z_bottom) and not np.isfinite(z_surface):
        depth_name = (f"water depth, Capytaine's free_surface - sea_bottom: inf, no free surface (the seabed is at "
                      f"z = sea_bottom = {z_bottom:g} m; Capytaine has no finite depth without a free surface)")
    else:
        depth_name = "water depth below the free surface, Capytaine's free_surface - sea_bottom (inf: no seabed)"
    bounded = prep.source.boundary is not None
    coords = {
        "omega": ("omega", np.array([omega]), {"units": "rad/s", "long_name": "angular frequency (inf: no waves)"
                                               if not bounded else f"angular frequency: {frequency_limits(prep.source)[1]}"}),
        "period": ("omega", np.array([np.inf if omega == 0 else 0.0]), {"units": "s"}),
        "influenced_dof": ("influenced_dof", dofs),
        "radiating_dof": ("radiating_dof", dofs),
        "space_coordinate": ("space_coordinate", np.array(["x", "y", "z"], dtype=object)),
        "rotation_center": ("space_coordinate", np.asarray(prep.tensor.point, dtype=float),
                            {"units": "m", "long_name": "point the rotation dofs turn about (FLU axes)"}),
        "rho": ((), prep.rho, {"units": "kg/m^3"}),
        "g": ((), 9.81, {"units": "m/s^2"}),
        "water_depth": ((), depth, {"units": "m", "long_name": depth_name}),
        "sea_bottom": ((), z_bottom, {"units": "m", "long_name": "z of the seabed, FLU axes (-inf: no seabed)"}),
        "forward_speed": ((), 0.0, {"units": "m/s"}),
        "free_surface": ((), z_surface, {"units": "m", "long_name": "inf: no free surface" + (
            " (unbounded fluid)" if not bounded else "; every plane of the solve is in the 'provenance' attribute")}),
        "body_name": ((), str(prep.source.hull or "body")),
    }
    data = {
        "added_mass": (("omega", "influenced_dof", "radiating_dof"), A,
                       {"long_name": "added mass: force in influenced_dof per acceleration of radiating_dof",
                        "units": "kg (trans x trans), kg m (mixed), kg m^2 (rot x rot)"}),
        "radiation_damping": (("omega", "influenced_dof", "radiating_dof"), np.zeros_like(A),
                              {"long_name": "radiation damping (zero: no free surface)"}),
    }
    attrs = {"title": "kbem fluid added mass, Capytaine dataset layout",
             "provenance": "\n".join(provenance_lines(prep)),
             "axes": "FLU: " + _AXES_TEXT["FLU"]}
    return xr.Dataset(data_vars=data, coords=coords, attrs=attrs)


# ------------------------------------------------------------------ readers (for round trips and checks)
def _xml_root(text: str, tag: str) -> ET.Element:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise SimulatorExportError(f"not well-formed XML: {exc}") from None
    node = root if root.tag == tag else root.find(f".//{tag}")
    if node is None:
        raise SimulatorExportError(f"no <{tag}> element in the XML.")
    return node


def fluid_added_mass_from_sdf(text: str) -> np.ndarray:
    """The 6x6 (marine order x y z p q r) of an SDF ``<fluid_added_mass>``; missing tags are 0 as in SDFormat."""
    node = _xml_root(text, "fluid_added_mass")
    A = np.zeros((6, 6))
    for tag in GAZEBO_TAGS:
        e = node.find(tag)
        if e is not None:
            i, j = _GZ_INDEX[tag[0]], _GZ_INDEX[tag[1]]
            A[i, j] = A[j, i] = float(e.text)
    return A


def hydrodynamics_from_sdf(text: str) -> np.ndarray:
    """The plugin's ``Ma`` (6x6 SNAME derivatives, marine order) as gz-sim's Hydrodynamics.cc reads it."""
    node = _xml_root(text, "plugin")
    Ma = np.zeros((6, 6))
    for i in range(6):
        for j in range(6):
            e = node.find(PLUGIN_TAGS[i][j])
            if e is not None:
                Ma[i, j] = float(e.text)
    return Ma


def uuv_added_mass_from_xml(text: str) -> np.ndarray:
    """UUV Simulator's ``Ma(row, col) = added_mass[6*row + col]`` from a ``<hydrodynamic_model>``."""
    node = _xml_root(text, "hydrodynamic_model").find("added_mass")
    values = [float(x) for x in (node.text or "").split()] if node is not None else []
    if len(values) != 36:
        raise SimulatorExportError(f"<added_mass> must hold 36 numbers (UUV Simulator asserts it), got {len(values)}.")
    return np.array(values).reshape(6, 6)


def read_wamit_1(text: str, rho: float, length: float = 1.0) -> dict[float, np.ndarray]:
    """Dimensional 6x6 added-mass matrices (marine order) of a WAMIT ``.1`` text, by PER; the inverse of
    :func:`wamit_1` (``A_ij = rho L^k Abar_ij``). Lines with damping (finite periods) keep only A."""
    out: dict[float, np.ndarray] = {}
    for n, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) < 4:
            raise SimulatorExportError(f"WAMIT .1 line {n}: expected PER I J Abar [Bbar], got {line!r}.")
        per, i, j, a = float(parts[0]), int(parts[1]) - 1, int(parts[2]) - 1, float(parts[3])
        if not (0 <= i < 6 and 0 <= j < 6):
            continue  # generalised modes of other bodies are not a rigid body's tensor
        out.setdefault(per, np.zeros((6, 6)))[i, j] = a * rho * length ** _wamit_k(i, j)
    return out


# ------------------------------------------------------------------ FMU (pythonfmu)
#: The largest internal RK4 step of the FMU, s; a co-simulation step is cut into equal steps no longer.
FMU_MAX_DT = 0.005
#: The slave's class (and module) name is this plus a hash of its tensor: pythonfmu imports the module by name,
#: so two FMUs loaded into one Python process must not share it.
_FMU_CLASS = "KbemVehicle"
_FMU_INPUTS = (("X", "N", "surge force"), ("Y", "N", "sway force"), ("Z", "N", "heave force"),
               ("K", "N.m", "roll moment about O"), ("M", "N.m", "pitch moment about O"),
               ("N", "N.m", "yaw moment about O"))
_FMU_OUTPUTS = (("u", "m/s", "surge velocity of O"), ("v", "m/s", "sway velocity of O"),
                ("w", "m/s", "heave velocity of O"), ("p", "rad/s", "roll rate"), ("q", "rad/s", "pitch rate"),
                ("r", "rad/s", "yaw rate"), ("x", "m", "position of O, inertial x"),
                ("y", "m", "position of O, inertial y"), ("z", "m", "position of O, inertial z"),
                ("phi", "rad", "roll (zyx Euler angles)"), ("theta", "rad", "pitch (zyx Euler angles)"),
                ("psi", "rad", "yaw (zyx Euler angles)"))

_FMU_TEMPLATE = '''"""FMI 2.0 co-simulation slave written by `kbem export --to fmu` (pythonfmu).

A rigid vehicle in an unbounded ideal fluid: Kirchhoff's equations d/dt(JJ Omega) + ad*_Omega (JJ Omega) = W
(eq. 2.23), JJ = rigid body + fluid added mass, integrated by kirchhoff's RK4 (Munthe-Kaas) in steps of at most
{max_dt} s. Inputs: body-axes force X Y Z (N) and moment K M N about O (N m). Outputs: body velocities u v w (m/s)
of O and p q r (rad/s), the position x y z (m) of O and the zyx Euler angles phi theta psi (rad) in the
inertial frame that coincides with the body axes at t = 0 (the vehicle starts at rest there).
No gravity, buoyancy, damping or thrust inside: the importing simulation gives them as X .. N.
Runs in a Python with kirchhoff-bem and pythonfmu installed.

{provenance}
"""

import math

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

#: Total tensor (rigid body + fluid), thesis order (p q r u v w), FRD body axes, about O; kg, kg m, kg m^2.
JJ = np.array({matrix})
MAX_DT = {max_dt!r}
INPUTS = {inputs!r}
OUTPUTS = {outputs!r}


class {cls}(Fmi2Slave):
    author = "kbem export"
    description = "Rigid vehicle in an unbounded ideal fluid (Kirchhoff's equations), FRD body axes"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        from kirchhoff.inertia import SpatialInertia

        self._inertia = SpatialInertia(JJ, label="rigid body + fluid")
        self._g = np.eye(4)
        self._Omega = np.zeros(6)
        for name, unit, text in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, description=f"{{text}} [{{unit}}]"))
        for name, unit, text in OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output, description=f"{{text}} [{{unit}}]"))

    def do_step(self, current_time, step_size):
        from kirchhoff.dynamics import KirchhoffBody
        from kirchhoff.forces import BodyWrench
        from kirchhoff.integrators import simulate

        wrench = np.array([self.K, self.M, self.N, self.X, self.Y, self.Z], dtype=float)
        body = KirchhoffBody(self._inertia, (BodyWrench(wrench),))
        n = max(1, math.ceil(step_size / MAX_DT - 1e-9))
        run = simulate(body, self._Omega, self._g, t_span=(0.0, step_size), dt=step_size / n)
        self._g, self._Omega = run.poses[-1], run.velocities[-1]
        R, b = self._g[:3, :3], self._g[:3, 3]
        self.p, self.q, self.r, self.u, self.v, self.w = (float(x) for x in self._Omega)
        self.x, self.y, self.z = (float(x) for x in b)
        self.phi = math.atan2(R[2, 1], R[2, 2])
        self.theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
        self.psi = math.atan2(R[1, 0], R[0, 0])
        return True
'''


def fmu_slave_source(prep: Prepared) -> str:
    """The pythonfmu slave script of the vehicle: rigid body + fluid, FRD axes, about the target point."""
    if prep.source.rigid is None:
        raise SimulatorExportError(
            f"{prep.source.origin}: the FMU is a whole vehicle and needs its rigid body: give a scenario .toml "
            "with [hull.rigid] (mass, center_of_mass, inertia) and [hull.fluid] (e.g. json = \"hull.json\"), "
            "without internal [[bodies]].")
    rigid = prep.source.rigid.about(prep.point_mesh).rotated(prep.rotation)
    total = SpatialInertia(rigid.matrix + prep.tensor.matrix, prep.tensor.point, prep.rho, "rigid body + fluid")
    total.check_positive(definite=True)
    matrix = "[\n" + "\n".join(_matrix_rows(total.matrix, "    [", ", ", "],")) + "\n]"
    provenance = "\n".join(provenance_lines(prep) + [
        f"rigid body: {prep.source.rigid.label or 'hull.rigid'}, mass {float(rigid.M[0, 0]):g} kg"])
    return _FMU_TEMPLATE.format(max_dt=FMU_MAX_DT, provenance=provenance, matrix=matrix, cls=_fmu_class(matrix),
                                inputs=_FMU_INPUTS, outputs=_FMU_OUTPUTS)


def _fmu_class(matrix_text: str) -> str:
    import hashlib

    return f"{_FMU_CLASS}_{hashlib.sha256(matrix_text.encode()).hexdigest()[:12]}"


def build_fmu(prep: Prepared, out) -> Path:
    """Build the FMI 2.0 co-simulation FMU of :func:`fmu_slave_source` with pythonfmu, atomically to ``out``."""
    import shutil
    import tempfile

    from pipelines.io import write_via_temp

    try:
        from pythonfmu.builder import FmuBuilder
    except ImportError:
        raise SimulatorExportError("--to fmu needs pythonfmu: pip install pythonfmu (or the 'fmu' extra: "
                                   "pip install -e \".[fmu]\").") from None
    source = fmu_slave_source(prep)
    name = re.search(rf"^class ({_FMU_CLASS}_[0-9a-f]+)\(", source, re.MULTILINE).group(1)
    with tempfile.TemporaryDirectory(prefix="kbem-fmu-") as tmp:
        script = Path(tmp) / f"{name}.py"
        script.write_text(source)
        built = Path(FmuBuilder.build_FMU(script, dest=tmp))
        return write_via_temp(out, lambda t: shutil.copyfile(built, t), ".fmu")


# ------------------------------------------------------------------ one call
def render(prep: Prepared, suffix: str | None = None, length: float = 1.0, link_name: str = "base_link"):
    """The file content for ``prep.target``: text (str), a dict of ``.mat`` variables, or an xarray Dataset."""
    name = prep.target.name
    if name == "gazebo":
        return gazebo_snippet(prep)
    if name == "gazebo-plugin":
        return gazebo_plugin_snippet(prep, link_name)
    if name == "uuv-simulator":
        return uuv_snippet(prep)
    if name == "mss":
        return mss_mat(prep) if (suffix or "").lower() == ".mat" else mss_m(prep)
    if name == "pvs":
        return pvs_literal(prep)
    if name == "modelica":
        return modelica_record(prep)
    if name == "wamit":
        return wamit_1(prep, length)
    if name == "fmu":
        return fmu_slave_source(prep)
    return capytaine_dataset(prep)


def export(prep: Prepared, out=None, length: float = 1.0, link_name: str = "base_link") -> str | None:
    """Write ``prep`` to ``out`` atomically (suffix ``.mat`` for MSS writes a Matlab file), or return the
    text when ``out`` is None (binary targets need ``out``)."""
    from pipelines.io import check_output_path, write_atomic, write_via_temp

    suffix = None if out is None else Path(out).suffix
    if out is None and prep.target.binary:
        raise SimulatorExportError(f"--to {prep.target.name} writes a binary file: give --out FILE{prep.target.suffix}.")
    if prep.target.name == "fmu":
        build_fmu(prep, check_output_path(out))
        return None
    content = render(prep, suffix, length, link_name)
    if out is None:
        return content
    out = check_output_path(out)
    if isinstance(content, str):
        write_atomic(out, content)
    elif isinstance(content, dict):
        import scipy.io

        write_via_temp(out, lambda tmp: scipy.io.savemat(tmp, content, oned_as="row"), ".mat")
    else:
        from pipelines.export import write_netcdf_atomic

        write_netcdf_atomic(content, out)
    return None
