"""Scenario files: an internally actuated vehicle, its motors and a run, in TOML.

A scenario file (read with :mod:`tomllib`) has these tables; SI units
throughout, hull axes for every vector of the vehicle, seed order (omega, v)
for every 6x6::

    [vehicle]            name (str), point = [x, y, z]  hull reference point O, m
    [hull.rigid]         the hull's own mass (required), see "tensors" below
    [hull.fluid]         the hull's fluid tensor (optional)
    [[bodies]]           name, joint = "revolute" | "prismatic" | "locked",
                         axis = [ax, ay, az], point = [x, y, z] (m, on the axis),
                         fluid_fixed_in_hull = false,
                         [bodies.rigid] and/or [bodies.fluid] (body at q = 0)
    [[actuators]]        type = constant | step | pulse | pulse_train | sine | table |
                         roll_regulator | pd, joint = "<body name>", and the
                         parameters of kirchhoff.actuators (e.g. level, start, duration);
                         or type = "rate_control" with joints = [...], omega, poles,
                         gyro_bias (the chapter-5 controller through rotors)
    [initial]            position (m), rotation (rotation vector, rad), omega (rad/s),
                         velocity (m/s, of O, hull axes); [initial.q], [initial.qdot]
                         by joint name (rad, m, rad/s, m/s)
    [simulation]         integrator = "rk4" | "dop853", duration (s), dt (s),
                         output_every (steps), rtol, atol
    [output]             npz, plot (paths relative to the scenario file)

Tensors (a ``rigid`` or ``fluid`` table), exactly one of:

* ``mass`` (kg), ``center_of_mass`` (m), ``inertia`` (kg m^2 at the centre of
  mass: [Ixx, Iyy, Izz] or a 3x3) -- rigid tables only;
* ``matrix``: the 6x6, seed order;
* ``J``, ``D``, ``M``: the 3x3 blocks (kg m^2, kg m, kg);
* ``generator`` (+ ``params`` table, ``panels``): a generated hull through the
  BEM (``bem.added_mass``), fluid tables only;
* ``mesh``: a mesh file (path relative to the scenario) through the BEM, with ``units``
  (``"mm"``, ... as ``kbem added-mass --units``; default the file's declared unit, else m) and
  ``repair = true`` (the safe repairs of ``--repair``);
* ``json``: a stored result of ``kbem added-mass --json``;
* ``sweep``: a tensor table over position (``kbem added-mass --sweep ... --json``), [hull.fluid]
  only, with ``plane`` (m, optional): where the swept plane is along its axis (seabed at
  z = plane; default its first swept position). The run then integrates Kirchhoff's
  equations with the position-dependent tensor and the force of its gradient
  (kirchhoff.varying), for a hull without internal bodies or actuators (rk4).

plus ``point`` (m, the point the numbers are about; default [0, 0, 0]) and,
for the BEM, ``rho`` (kg/m^3, default 1025).
The mesh of a ``generator`` or ``mesh`` fluid table is kept
(``Scenario.body_meshes``, ``Scenario.hull_mesh``), so that a run draws the
body with its own surface. It is in the coordinates ``point`` is given in:
hull coordinates, body at q = 0.

Every error names the field and the line: ``scenario.toml line 14: field
bodies[1].joint: unknown joint type 'hinge' ...``.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import dataclasses
import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kirchhoff.actuators import ACTUATOR_TYPES, ActuatorError
from kirchhoff.inertia import NotPositiveError, SpatialInertia
from kirchhoff.se3 import pose, so3_exp
from kirchhoff.vehicle import JOINT_KINDS, InternalBody, Joint, Vehicle, VehicleError
from kirchhoff.vehicle_sim import METHODS, VehicleRun, simulate

__all__ = ["ScenarioError", "Scenario", "load_scenario", "parse_scenario", "run_scenario",
           "EXAMPLES", "UNDERWATER_SCREW_TOML", "example_scenario"]


class ScenarioError(KbemError, ValueError):
    """A scenario file that cannot be read; the message names the file, line and field."""


_REQUIRED = object()

# ---------------------------------------------------------------------------
# Lines of keys


def _strip_comment(line: str) -> str:
    out, quote = [], None
    for ch in line:
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            break
        out.append(ch)
    return "".join(out)


def _depth_change(text: str) -> int:
    depth, quote = 0, None
    for ch in text:
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
    return depth


def _key_parts(key: str) -> list[str]:
    return [p.strip().strip("\"'") for p in key.split(".")]


def key_lines(text: str) -> dict[str, int]:
    """Map of dotted field paths (``bodies[1].joint``) to their 1-based line in ``text``.

    Tables and array-of-table entries map to their header line. A plain
    scanner: enough for locating errors, not a TOML parser.
    """
    lines: dict[str, int] = {}
    counts: dict[str, int] = {}
    current = ""
    depth = 0
    for number, raw in enumerate(text.splitlines(), start=1):
        line = _strip_comment(raw).strip()
        if depth > 0:
            depth += _depth_change(line)
            continue
        if not line:
            continue
        m = re.match(r"^\[\[\s*([^\]]+?)\s*\]\]$", line)
        if m:
            parts = _key_parts(m.group(1))
            prefix = _resolve(parts[:-1], counts)
            name = f"{prefix}.{parts[-1]}" if prefix else parts[-1]
            counts[name] = counts.get(name, 0) + 1
            current = f"{name}[{counts[name] - 1}]"
            lines.setdefault(name, number)
            lines[current] = number
            continue
        m = re.match(r"^\[\s*([^\]]+?)\s*\]$", line)
        if m:
            current = _resolve(_key_parts(m.group(1)), counts)
            lines[current] = number
            continue
        m = re.match(r"^([A-Za-z0-9_\-\"'. ]+?)\s*=(.*)$", line)
        if m:
            path = ".".join(p for p in [current, *_key_parts(m.group(1))] if p)
            lines[path] = number
            value = m.group(2)
            for sub in re.finditer(r"([A-Za-z0-9_\-]+)\s*=", value if value.strip().startswith("{") else ""):
                lines.setdefault(f"{path}.{sub.group(1)}", number)
            depth = _depth_change(value)
    return lines


def _resolve(parts: list[str], counts: dict[str, int]) -> str:
    """Header parts -> path, with the index of the latest entry of any array table on the way."""
    path = ""
    for p in parts:
        path = f"{path}.{p}" if path else p
        if path in counts:
            path = f"{path}[{counts[path] - 1}]"
    return path


# ---------------------------------------------------------------------------
# Typed reading with located errors


class _Reader:
    def __init__(self, source: str, text: str, base_dir: Path):
        self.source = source
        self.lines = key_lines(text)
        self.base_dir = base_dir
        self.inputs: list[Path] = []  # files the scenario reads (meshes, stored tensors)
        self.meshes: dict[str, tuple] = {}  # table path -> (vertices, faces) of a tensor computed by the BEM
        self.sweeps: dict[str, object] = {}  # table path -> kirchhoff.varying.PlaneDistanceTable (a `sweep`)
        self.vehicle_point = np.zeros(3)  # [vehicle].point, m: where a sweep table is moved to

    def line(self, path: str) -> str:
        p = path
        while p:
            if p in self.lines:
                return f"line {self.lines[p]}"
            p = re.sub(r"(\[\d+\]|\.[^.\[]+)$", "", p) if ("." in p or "[" in p) else ""
        return "(field not in the file)"

    def error(self, path: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source} {self.line(path)}: field {path}: {message}")

    @staticmethod
    def _join(path, key):
        return f"{path}.{key}" if path else key

    def table(self, d: dict, path: str, key: str, required: bool = True) -> dict | None:
        full = self._join(path, key)
        if key not in d:
            if required:
                raise self.error(full, f"missing table; add [{full}] to the file.")
            return None
        v = d[key]
        if not isinstance(v, dict):
            raise self.error(full, f"expected a table, got {type(v).__name__} {v!r}.")
        return v

    def tables(self, d: dict, path: str, key: str) -> list[dict]:
        full = self._join(path, key)
        v = d.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            raise self.error(full, f"expected an array of tables ([[{full}]] entries), got {type(v).__name__}.")
        return v

    def number(self, d, path, key, default=_REQUIRED, positive=False, nonnegative=False, integer=False):
        full = self._join(path, key)
        if key not in d:
            if default is _REQUIRED:
                raise self.error(full, f"missing; add `{key} = <number>`.")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            kind = "an integer" if integer else "a number"
            raise self.error(full, f"expected {kind}, got {type(v).__name__} {v!r}.")
        if not np.isfinite(v):
            raise self.error(full, f"expected a finite number, got {v!r}.")
        if positive and v <= 0:
            raise self.error(full, f"must be > 0, got {v!r}.")
        if nonnegative and v < 0:
            raise self.error(full, f"must be >= 0, got {v!r}.")
        return v

    def string(self, d, path, key, default=_REQUIRED, choices=None) -> str:
        full = self._join(path, key)
        if key not in d:
            if default is _REQUIRED:
                raise self.error(full, "missing; add `" + key + " = \"...\"`.")
            return default
        v = d[key]
        if not isinstance(v, str):
            raise self.error(full, f"expected a string, got {type(v).__name__} {v!r}.")
        if choices is not None and v not in choices:
            raise self.error(full, f"unknown value {v!r}; expected one of {', '.join(choices)}.")
        return v

    def boolean(self, d, path, key, default=False) -> bool:
        v = d.get(key, default)
        if not isinstance(v, bool):
            raise self.error(self._join(path, key), f"expected true or false, got {type(v).__name__} {v!r}.")
        return v

    def array(self, d, path, key, shapes, default=_REQUIRED) -> np.ndarray:
        """Numbers of one of the ``shapes`` (tuples)."""
        full = self._join(path, key)
        if key not in d:
            if default is _REQUIRED:
                raise self.error(full, f"missing; add `{key} = [...]` with shape {' or '.join(map(str, shapes))}.")
            return np.array(default, dtype=float)
        v = d[key]
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            a = None
        if a is None or isinstance(v, (str, bool)) or a.shape not in shapes or not np.all(np.isfinite(a)):
            raise self.error(full, f"expected numbers of shape {' or '.join(map(str, shapes))}, got {v!r}.")
        return a

    def no_unknown(self, d: dict, path: str, allowed) -> None:
        for k in d:
            if k not in allowed:
                raise self.error(self._join(path, k), f"unknown field {k!r}; allowed here: {', '.join(sorted(allowed))}.")

    def path(self, d, path, key) -> Path:
        p = Path(self.string(d, path, key))
        p = p if p.is_absolute() else self.base_dir / p
        if not p.is_file():
            raise self.error(self._join(path, key), f"file {p} does not exist.")
        self.inputs.append(p)
        return p


# ---------------------------------------------------------------------------
# Tensors

_RIGID_KEYS = {"mass", "center_of_mass", "inertia", "matrix", "J", "D", "M", "point", "label"}
_FLUID_KEYS = {"matrix", "J", "D", "M", "generator", "params", "panels", "mesh", "json", "sweep", "plane", "point",
               "rho", "label", "units", "repair"}


def _tensor(r: _Reader, d: dict, path: str, fluid: bool) -> SpatialInertia:
    r.no_unknown(d, path, _FLUID_KEYS if fluid else _RIGID_KEYS)
    forms = [f for f in (("mass",), ("matrix",), ("J", "D", "M"), ("generator",), ("mesh",), ("json",), ("sweep",))
             if any(k in d for k in f)]
    if not fluid:
        forms = [f for f in forms if f[0] in ("mass", "matrix", "J")]
    names = " | ".join(("matrix", "J/D/M", "generator", "mesh", "json", "sweep") if fluid else ("mass", "matrix", "J/D/M"))
    if len(forms) != 1:
        got = "none" if not forms else ", ".join("/".join(f) for f in forms)
        raise r.error(path, f"give exactly one way to set the tensor ({names}); got {got}.")
    form = forms[0][0]
    for key in ("units", "repair"):
        if key in d and form != "mesh":
            raise r.error(f"{path}.{key}", f"applies to a mesh file (mesh = \"hull.stl\"), not to {form}; remove it.")
    point = r.array(d, path, "point", [(3,)], default=(0.0, 0.0, 0.0))
    label = r.string(d, path, "label", default=path)
    rho = None
    if form == "mass":
        mass = r.number(d, path, "mass", nonnegative=True)
        com = r.array(d, path, "center_of_mass", [(3,)], default=(0.0, 0.0, 0.0))
        inertia = r.array(d, path, "inertia", [(3,), (3, 3)], default=(0.0, 0.0, 0.0))
        _check_real_body(r, f"{path}.inertia", inertia)
        t = SpatialInertia.rigid_body(mass, com, inertia, point=point, label=label)
    elif form == "matrix":
        t = SpatialInertia(r.array(d, path, "matrix", [(6, 6)]), point, None, label)
    elif form == "J":
        J, D, M = (r.array(d, path, k, [(3, 3)]) for k in ("J", "D", "M"))
        t = SpatialInertia.from_blocks(J, D, M, point=point, label=label)
    elif form == "json":
        t = _tensor_from_json(r, d, path, label)
    elif form == "sweep":
        t = _tensor_from_sweep(r, d, path, label)
    else:
        t = _tensor_from_bem(r, d, path, form, point, label)
    if fluid and form in ("matrix", "J"):
        rho = r.number(d, path, "rho", default=None, positive=True)
        if rho is not None:
            t = SpatialInertia(t.matrix, t.point, rho, t.label)
    try:
        t.check_positive(rtol=1e-9)
    except NotPositiveError as exc:
        raise r.error(path, f"{exc}") from None
    return t


def _check_real_body(r: _Reader, path: str, inertia: np.ndarray) -> None:
    """The inertia of a real body at its centre of mass: symmetric, and its principal moments obey the
    triangle inequality, I_1 <= I_2 + I_3 (I_1 = integral of (y^2 + z^2) dm <= I_2 + I_3 = integral of
    (x^2 + y^2 + 2 z^2) dm, and likewise for the others); equality is a flat body."""
    I = np.diag(inertia) if inertia.shape == (3,) else inertia
    scale = max(float(np.abs(I).max()), np.finfo(float).tiny)
    if np.abs(I - I.T).max() > 1e-12 * scale:
        raise r.error(path, f"the inertia tensor must be symmetric, got {I.tolist()}.")
    moments = np.linalg.eigvalsh(I)
    if moments[0] < -1e-12 * scale:
        raise r.error(path, f"principal moments {moments.tolist()} kg m^2: one is negative, impossible for a body.")
    if moments[2] > moments[0] + moments[1] + 1e-9 * scale:
        raise r.error(path, f"principal moments {[float(f'{m:.6g}') for m in moments]} kg m^2 are impossible for a "
                            f"real body: the largest, {moments[2]:.6g}, exceeds the sum of the other two, "
                            f"{moments[0] + moments[1]:.6g} (I_1 <= I_2 + I_3 for every body). Check the values "
                            "and that they are about the centre of mass.")


def _tensor_from_json(r: _Reader, d, path, label) -> SpatialInertia:
    p = r.path(d, path, "json")
    try:
        data = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise r.error(f"{path}.json", f"cannot read {p} as JSON: {exc}.") from None
    missing = [k for k in ("matrix", "point", "rho") if k not in data] if isinstance(data, dict) else ["matrix"]
    if missing or data.get("order", "seed") != "seed":
        raise r.error(f"{path}.json", f"{p} is not a `kbem added-mass --json` result (missing {', '.join(missing) or 'seed order'}).")
    rho = data["rho"]
    if isinstance(rho, bool) or not isinstance(rho, (int, float)) or not (np.isfinite(rho) and rho > 0):
        raise r.error(f"{path}.json", f"{p}: rho must be a positive density in kg/m^3, got {rho!r}; recompute "
                                      "the tensor with `kbem added-mass --rho 1025 --json ...`.")
    try:
        return SpatialInertia(np.array(data["matrix"], dtype=float), np.array(data["point"], dtype=float),
                              rho, label)
    except (TypeError, ValueError) as exc:
        raise r.error(f"{path}.json", f"{p}: {exc}") from None


def _tensor_from_sweep(r: _Reader, d, path, label) -> SpatialInertia:
    """A tensor table over position: kept in ``r.tables``; the tensor returned is the farthest one (nominal)."""
    from pipelines.bounded import sweep_table_from_json

    if path != "hull.fluid":
        raise r.error(f"{path}.sweep", "a tensor table over position is for [hull.fluid] only.")
    if "point" in d:
        raise r.error(f"{path}.point", "a sweep table carries its own point; the run moves it to [vehicle].point "
                                       "(eq. 2.17). Drop `point` here.")
    try:
        table = sweep_table_from_json(r.path(d, path, "sweep"), r.number(d, path, "plane", default=None),
                                      r.vehicle_point)
    except ValueError as exc:
        raise r.error(f"{path}.sweep", str(exc)) from None
    r.sweeps[path] = table
    return SpatialInertia(table.matrices[-1], table.point, table.rho,
                          f"{label} (at {table.distances[-1]:g} m; the run uses the table)")


def _load_mesh(r: _Reader, d, path):
    """The Hull of a ``mesh`` fluid table, read with its ``units`` and ``repair``; the loader's advice, which names
    kbem added-mass's --units and --repair, is given as the table's keys instead."""
    import warnings

    import hulls
    from hulls.units import UNITS

    units = r.string(d, path, "units", default=None, choices=tuple(UNITS)) if "units" in d else None
    repair = r.boolean(d, path, "repair")

    def keys(text: str) -> str:
        text = text.replace("Run again with --repair (library: repair=True)", f"Add repair = true to [{path}]")
        text = text.replace("[--repair fixes this]", "[repair = true fixes this]")
        text = re.sub(r"pass --units (\w+)", lambda m: f"add units = \"{m.group(1)}\" to [{path}]", text)
        return text.replace("pass --units or --scale", f"add units = \"...\" to [{path}]")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            hull = hulls.load_hull(r.path(d, path, "mesh"), units=units, repair=repair)
        except ValueError as exc:
            raise type(exc)(keys(str(exc))) from None
    for w in caught:
        warnings.warn_explicit(keys(str(w.message)), w.category, w.filename, w.lineno)
    return hull


def _tensor_from_bem(r: _Reader, d, path, form, point, label) -> SpatialInertia:
    import bem
    import hulls

    rho = r.number(d, path, "rho", default=1025.0, positive=True)
    try:
        if form == "generator":
            name = r.string(d, path, "generator")
            params = dict(r.table(d, path, "params", required=False) or {})
            if "panels" in d:
                params["panels"] = r.number(d, path, "panels", positive=True, integer=True)
            hull = hulls.generate(name, **params)
        else:
            hull = _load_mesh(r, d, path)
        result = bem.added_mass(hull, rho=rho, point=point, symmetry="auto")  # symmetrised on the detected group
    except ScenarioError:
        raise
    except ValueError as exc:
        raise r.error(f"{path}.{form}", f"{exc}") from None
    # the mesh's coordinates are the ones `point` is given in: hull coordinates, body at q = 0
    r.meshes[path] = (np.asarray(hull.vertices, dtype=float), np.asarray(hull.faces, dtype=np.int64))
    return SpatialInertia(result.tensor.matrix, result.tensor.point, rho, label)


# ---------------------------------------------------------------------------
# The scenario


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario: what :func:`run_scenario` needs.

    ``g0`` (4x4), ``Omega0`` (6,), ``q0`` and ``qdot0`` (n,) in the order of
    ``vehicle.joint_names``; ``npz`` and ``plot`` are output paths or None.
    ``body_meshes`` {body name: (vertices (n, 3) m, faces (m, 3) int)}: the mesh of every internal
    body whose fluid tensor came from a ``mesh`` or ``generator`` through the BEM, in hull
    coordinates with the body at q = 0 (the coordinates its tensor's ``point`` and its joint are
    given in, so it turns about the joint axis exactly as the tensor does); ``hull_mesh`` the same
    for ``[hull.fluid]``, or None.
    """

    name: str
    vehicle: Vehicle
    actuators: tuple
    g0: np.ndarray
    Omega0: np.ndarray
    q0: np.ndarray
    qdot0: np.ndarray
    integrator: str
    duration: float
    dt: float
    output_every: int
    rtol: float
    atol: float
    npz: Path | None
    plot: Path | None
    source: str
    #: Files the scenario was read from: the scenario file, meshes and stored tensors (outputs must not overwrite them).
    inputs: tuple = ()
    body_meshes: dict = dataclasses.field(default_factory=dict)
    hull_mesh: tuple | None = None
    #: The hull's fluid tensor over position (a `sweep` table, kirchhoff.varying.PlaneDistanceTable), or None.
    hull_fluid_table: object = None


_TOP = {"vehicle", "hull", "bodies", "actuators", "initial", "simulation", "output"}


def parse_scenario(text: str, source: str = "<scenario>", base_dir=".") -> Scenario:
    """Parse scenario TOML ``text``; ``source`` names it in errors, ``base_dir`` resolves relative paths."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)
        if line is None:
            m = re.search(r"line (\d+)", str(exc))
            line = int(m.group(1)) if m else None
        where = f"line {line}" if line is not None else "(line unknown)"
        raise ScenarioError(f"{source} {where}: not valid TOML: {exc}") from None
    r = _Reader(source, text, Path(base_dir))
    if {"generator", "meshes"} & set(data) and "hull" not in data:
        raise ScenarioError(f"{source} is a variants file of kbem batch ([generator] or [meshes]), not a scenario: "
                            "run kbem batch on it (and kbem export STORE --variant NAME for one of its tensors); a "
                            "scenario has [hull.rigid] and [hull.fluid], such as examples/underwater_screw.toml.")
    r.no_unknown(data, "", _TOP)

    veh = r.table(data, "", "vehicle", required=False) or {}
    r.no_unknown(veh, "vehicle", {"name", "point"})
    name = r.string(veh, "vehicle", "name", default=Path(source).stem)
    point = r.array(veh, "vehicle", "point", [(3,)], default=(0.0, 0.0, 0.0))
    r.vehicle_point = point

    hull = r.table(data, "", "hull")
    r.no_unknown(hull, "hull", {"rigid", "fluid"})
    hull_rigid = _tensor(r, r.table(hull, "hull", "rigid"), "hull.rigid", fluid=False)
    hf = r.table(hull, "hull", "fluid", required=False)
    hull_fluid = None if hf is None else _tensor(r, hf, "hull.fluid", fluid=True)

    bodies = []
    for i, b in enumerate(r.tables(data, "", "bodies")):
        p = f"bodies[{i}]"
        r.no_unknown(b, p, {"name", "joint", "axis", "point", "rigid", "fluid", "fluid_fixed_in_hull"})
        bname = r.string(b, p, "name")
        kind = r.string(b, p, "joint", choices=None)
        if kind not in JOINT_KINDS:
            raise r.error(f"{p}.joint", f"unknown joint type {kind!r}; expected one of {', '.join(JOINT_KINDS)}.")
        axis = r.array(b, p, "axis", [(3,)], default=(1.0, 0.0, 0.0))
        if np.linalg.norm(axis) < 1e-12:
            raise r.error(f"{p}.axis", "the joint axis is the zero vector; give a direction such as [1, 0, 0].")
        jpoint = r.array(b, p, "point", [(3,)], default=(0.0, 0.0, 0.0))
        rt = r.table(b, p, "rigid", required=False)
        ft = r.table(b, p, "fluid", required=False)
        if rt is None and ft is None:
            raise r.error(p, f"body {bname!r} has neither [{p}.rigid] nor [{p}.fluid]; give at least one.")
        bodies.append(InternalBody(
            bname, Joint(kind, axis, jpoint),
            None if rt is None else _tensor(r, rt, f"{p}.rigid", fluid=False),
            None if ft is None else _tensor(r, ft, f"{p}.fluid", fluid=True),
            r.boolean(b, p, "fluid_fixed_in_hull"),
        ))
    try:
        vehicle = Vehicle(hull_rigid, hull_fluid, tuple(bodies), point=point, name=name)
    except VehicleError as exc:
        m = re.search(r"'([^']+)'", str(exc))
        where = "bodies"
        if m:
            for i, b in enumerate(bodies):
                if b.name == m.group(1):
                    where = f"bodies[{i}]"
        raise r.error(where if bodies else "hull", str(exc)) from None

    actuators = []
    for i, a in enumerate(r.tables(data, "", "actuators")):
        if a.get("type") == "rate_control":
            actuators += _rate_control(r, a, f"actuators[{i}]", vehicle)
        else:
            actuators.append(_actuator(r, a, f"actuators[{i}]", vehicle))
    actuators = tuple(actuators)

    ini = r.table(data, "", "initial", required=False) or {}
    r.no_unknown(ini, "initial", {"position", "rotation", "omega", "velocity", "q", "qdot"})
    g0 = pose(so3_exp(r.array(ini, "initial", "rotation", [(3,)], default=(0, 0, 0))),
              r.array(ini, "initial", "position", [(3,)], default=(0, 0, 0)))
    Omega0 = np.concatenate([r.array(ini, "initial", "omega", [(3,)], default=(0, 0, 0)),
                             r.array(ini, "initial", "velocity", [(3,)], default=(0, 0, 0))])
    q0, qdot0 = (_joint_values(r, ini, key, vehicle) for key in ("q", "qdot"))

    sim = r.table(data, "", "simulation")
    r.no_unknown(sim, "simulation", {"integrator", "duration", "dt", "output_every", "rtol", "atol"})
    integrator = r.string(sim, "simulation", "integrator", default="rk4", choices=METHODS)
    duration = r.number(sim, "simulation", "duration", positive=True)
    dt = r.number(sim, "simulation", "dt", positive=True)
    if dt > duration:
        raise r.error("simulation.dt", f"the step {dt} s is longer than the duration {duration} s.")
    n = round(duration / dt)
    if integrator == "rk4" and abs(n * dt - duration) > 1e-9 * duration:
        raise r.error("simulation.dt", f"duration {duration} s is not a whole number of steps of {dt} s; "
                                       f"choose dt = duration / N, e.g. {duration / max(n, 1):.6g}.")
    output_every = r.number(sim, "simulation", "output_every", default=1, positive=True, integer=True)
    rtol = r.number(sim, "simulation", "rtol", default=1e-10, positive=True)
    atol = r.number(sim, "simulation", "atol", default=1e-12, positive=True)

    out = r.table(data, "", "output", required=False) or {}
    r.no_unknown(out, "output", {"npz", "plot"})
    npz = Path(base_dir) / r.string(out, "output", "npz") if "npz" in out else None
    plot = Path(base_dir) / r.string(out, "output", "plot") if "plot" in out else None
    body_meshes = {b.name: r.meshes[f"bodies[{i}].fluid"] for i, b in enumerate(bodies)
                   if f"bodies[{i}].fluid" in r.meshes}
    table = r.sweeps.get("hull.fluid")
    if table is not None and (bodies or actuators or integrator != "rk4"):
        what = "internal bodies" if bodies else "actuators" if actuators else f"integrator {integrator!r}"
        raise r.error("hull.fluid.sweep", f"a tensor table over position runs a hull without internal bodies or "
                                          f"actuators, with integrator 'rk4'; this scenario has {what}.")
    return Scenario(name, vehicle, actuators, g0, Omega0, q0, qdot0, integrator, float(duration), float(dt),
                    int(output_every), float(rtol), float(atol), npz, plot, source, tuple(r.inputs),
                    body_meshes, r.meshes.get("hull.fluid"), table)


def _joint_values(r: _Reader, ini, key, vehicle) -> np.ndarray:
    t = r.table(ini, "initial", key, required=False) or {}
    out = np.zeros(vehicle.n_joints)
    for name in t:
        if name not in vehicle.joint_names:
            raise r.error(f"initial.{key}.{name}", f"no movable joint named {name!r}; "
                                                   f"the joints are {', '.join(vehicle.joint_names) or 'none'}.")
        out[vehicle.joint_names.index(name)] = r.number(t, f"initial.{key}", name)
    return out


def _rate_control(r: _Reader, a: dict, path: str, vehicle: Vehicle) -> list:
    """``type = "rate_control"``: the chapter-5 velocity controller through rotors (kirchhoff.actuators.rotor_rate_control).

    Fields: ``joints`` (names of >= 3 rotors with independent axes), ``omega``
    (rad/s, hull axes, the commanded hull angular velocity), ``poles`` (six
    closed-loop poles, 1/s), ``gyro_bias`` (rad/s, hull axes; default 0).
    """
    from kirchhoff.actuators import rotor_rate_control
    from kirchhoff.navigation import ImuModel

    r.no_unknown(a, path, {"type", "joints", "omega", "poles", "gyro_bias"})
    joints = a.get("joints")
    if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints):
        raise r.error(f"{path}.joints", f"expected a list of rotor joint names, got {joints!r}.")
    for j in joints:
        if j not in vehicle.joint_names:
            raise r.error(f"{path}.joints", f"no movable joint named {j!r}; the joints are {', '.join(vehicle.joint_names)}.")
    omega = r.array(a, path, "omega", [(3,)])
    poles = r.array(a, path, "poles", [(6,)])
    if np.any(poles >= 0):
        raise r.error(f"{path}.poles", f"closed-loop poles must be negative (1/s) for a stable loop, got {poles.tolist()}.")
    bias = r.array(a, path, "gyro_bias", [(3,)], default=(0.0, 0.0, 0.0))
    try:
        return list(rotor_rate_control(vehicle, tuple(joints), np.concatenate([omega, np.zeros(3)]), poles,
                                       imu=ImuModel(gyro_bias=bias)))
    except ValueError as exc:
        raise r.error(path, str(exc)) from None


def _actuator(r: _Reader, a: dict, path: str, vehicle: Vehicle):
    kind = r.string(a, path, "type")
    if kind not in ACTUATOR_TYPES:
        raise r.error(f"{path}.type", f"unknown actuator type {kind!r}; expected one of "
                                      f"{', '.join([*ACTUATOR_TYPES, 'rate_control'])}.")
    joint = r.string(a, path, "joint")
    if joint not in vehicle.joint_names:
        raise r.error(f"{path}.joint", f"no movable joint named {joint!r}; the joints are "
                                       f"{', '.join(vehicle.joint_names) or 'none'}.")
    cls = ACTUATOR_TYPES[kind]
    fields = [f for f in dataclasses.fields(cls) if f.name != "joint"]
    allowed = {f.name for f in fields}
    r.no_unknown(a, path, allowed | {"type", "joint"})
    kwargs = {}
    for f in fields:
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if f.name not in a:
            if required:
                raise r.error(f"{path}.{f.name}", f"missing; a {kind!r} actuator needs {', '.join(sorted(allowed))}.")
            continue
        v = a[f.name]
        if isinstance(v, str):
            raise r.error(f"{path}.{f.name}", f"expected a number, true/false or a list of numbers, got the string {v!r}.")
        flags = v if isinstance(v, list) else [v]
        if "bool" not in str(f.type) and any(isinstance(x, bool) for x in flags):
            raise r.error(f"{path}.{f.name}", f"expected a number, got {str(v).lower()} (true/false is not a number; "
                                              "write 1.0 or 0.0).")
        kwargs[f.name] = v
    try:
        return cls(joint=joint, **kwargs)
    except (ActuatorError, TypeError) as exc:
        raise r.error(path, f"{exc}") from None


def load_scenario(path) -> Scenario:
    """Read and check a scenario file (paths in it are relative to its folder)."""
    p = Path(path)
    if p.is_dir():
        raise ScenarioError(f"Scenario file {p} is a folder; give a scenario TOML file such as "
                            "examples/underwater_screw.toml.")
    if not p.is_file():
        raise ScenarioError(f"Scenario file {p} does not exist.")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"Scenario file {p} is not a TOML text file (it holds binary data); give a scenario "
                            "such as examples/underwater_screw.toml.") from None
    scenario = parse_scenario(text, source=str(p), base_dir=p.parent)
    return dataclasses.replace(scenario, inputs=(p, *scenario.inputs))


def run_scenario(s: Scenario, progress=None) -> VehicleRun:
    """Integrate a scenario; ``progress(t)`` is called with the simulated time reached, s (see
    `kirchhoff.vehicle_sim.simulate`; Ctrl-C returns the run so far, status "interrupted")."""
    if s.hull_fluid_table is not None:
        from pipelines.bounded import run_varying

        return run_varying(s, progress=progress)
    return simulate(s.vehicle, s.actuators, duration=s.duration, dt=s.dt, method=s.integrator, g0=s.g0,
                    Omega0=s.Omega0, q0=s.q0, qdot0=s.qdot0, output_every=s.output_every, rtol=s.rtol, atol=s.atol,
                    progress=progress)


# ---------------------------------------------------------------------------
# Built-in examples

#: The vehicle of chapter 6 with the numbers of section 6.3 (read with the
#: third axis of the printed matrices as the symmetry axis, here x; see
#: docs/chapter6.md). Identical to examples/underwater_screw.toml.
UNDERWATER_SCREW_TOML = '''\
# The "underwater screw" of chapter 6 (FOI-R-0537-SE), numbers of section 6.3.
# Sealed hull, no external force: a massless propeller shell carries the whole
# fluid tensor and is spun by an internal motor; a roll rotor under a
# proportional roll-rate regulator keeps the hull from rolling; pitch and yaw
# rotors steer. The printed matrices have their third axis as the symmetry
# axis (eq. 2.38 is the pattern about z); here that axis is the vehicle axis x,
# so J, M are diag(axial, transverse, transverse) and
# D = [[D3, 0, 0], [0, D1, -delta], [0, delta, D1]] with D1 = 1, D3 = 0.9,
# delta = 0.8. Units SI, hull axes, seed order (omega, v), about O = [0, 0, 0].

[vehicle]
name = "underwater screw (chapter 6)"
point = [0.0, 0.0, 0.0]

[hull.rigid]
mass = 5.0                       # kg
center_of_mass = [0.0, 0.0, 0.0]  # m: centre of mass = centre of buoyancy (fig. 6.4)
inertia = [5.0, 10.0, 10.0]      # kg m^2 at the centre of mass

[[bodies]]
name = "propeller"               # the virtual hull of fig. 6.3: fluid tensor, no mass
joint = "revolute"
axis = [1.0, 0.0, 0.0]
point = [0.0, 0.0, 0.0]
[bodies.fluid]
J = [[1.3, 0.0, 0.0], [0.0, 2.4, 0.0], [0.0, 0.0, 2.4]]    # kg m^2
D = [[0.9, 0.0, 0.0], [0.0, 1.0, -0.8], [0.0, 0.8, 1.0]]   # kg m
M = [[10.0, 0.0, 0.0], [0.0, 15.0, 0.0], [0.0, 0.0, 15.0]] # kg

[[bodies]]
name = "roll_rotor"
joint = "revolute"
axis = [1.0, 0.0, 0.0]
[bodies.rigid]
mass = 10.0
inertia = [2.0, 2.0, 2.0]

[[bodies]]
name = "pitch_rotor"
joint = "revolute"
axis = [0.0, 1.0, 0.0]
[bodies.rigid]
mass = 10.0
inertia = [2.0, 2.0, 2.0]

[[bodies]]
name = "yaw_rotor"
joint = "revolute"
axis = [0.0, 0.0, 1.0]
[bodies.rigid]
mass = 10.0
inertia = [2.0, 2.0, 2.0]

[[actuators]]                    # spin the propeller up, then let it run free (section 6.4)
type = "pulse"
joint = "propeller"
level = -2.0                     # N m; negative spins it so that the screw pulls along +x
start = 0.0
duration = 2.0

[[actuators]]                    # the proportional roll regulator of section 6.2
type = "roll_regulator"
joint = "roll_rotor"
gain = 20.0                      # N m per rad/s of hull roll rate

[[actuators]]                    # steering (fig. 6.5): a pitch doublet ...
type = "pulse_train"
joint = "pitch_rotor"
level = 1.0                      # N m
period = 10.0
width = 2.0
start = 10.0
count = 2
alternate = true

[[actuators]]                    # ... and a yaw pulse
type = "pulse"
joint = "yaw_rotor"
level = 1.0
start = 30.0
duration = 2.0

[initial]
position = [0.0, 0.0, 0.0]
rotation = [0.0, 0.0, 0.0]

[simulation]
integrator = "rk4"
duration = 60.0                  # s
dt = 0.01                        # s
output_every = 10
'''

#: Built-in scenarios for ``kbem simulate --example NAME``.
EXAMPLES = {"underwater-screw": UNDERWATER_SCREW_TOML}


def example_scenario(name: str) -> Scenario:
    """The built-in scenario ``name`` (a key of `EXAMPLES`).

    The underwater screw's propeller tensor is the thesis' numbers (section 6.3), not a BEM result, so
    it has no mesh of its own; for drawing it gets a generated three-lobed screw shell (3 m long, 0.75 m
    mean radius, 180 degree twist: large enough to enclose the three rotors, whose uniform-disc radius
    is 0.63 m) as its ``body_meshes`` entry. The mesh is only drawn; the dynamics use the numbers.
    """
    if name not in EXAMPLES:
        raise ScenarioError(f"Unknown example {name!r}; the built-in examples are {', '.join(EXAMPLES)}.")
    scenario = parse_scenario(EXAMPLES[name], source=f"<example {name}>")
    if name == "underwater-screw":
        from hulls import generate

        shell = generate("screw_shell", k=3, twist_deg=180.0, length=3.0, radius=0.75, lobe_amplitude=0.2,
                         panels=1200)
        mesh = (np.asarray(shell.vertices, dtype=float), np.asarray(shell.faces, dtype=np.int64))
        scenario = dataclasses.replace(scenario, body_meshes={**scenario.body_meshes, "propeller": mesh})
    return scenario
