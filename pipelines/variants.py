"""Hull variants of a batch run, read from a TOML file.

A variants file names either a hull generator and its parameters, or mesh
files, plus the solver settings every variant is computed with::

    rho = 1025.0             # kg/m^3
    point = "centroid"       # or [x, y, z] in m, body axes

    [solver]
    method = "auto"
    panels = 400             # only with a generator that takes `panels`

    [generator]
    name = "myring"
    mode = "grid"            # "grid" (cartesian product) or "zip"

    [generator.params]       # scalars are fixed, lists are swept
    diameter = [0.17, 0.19, 0.21]
    theta_deg = 25.0

or, instead of ``[generator]``::

    [meshes]
    glob = "hulls/*.stl"     # relative to this file's folder
    files = ["a.stl"]        # and/or explicit files

``rho`` and ``point`` may also be given inside ``[solver]`` (not in both
places). A list-valued parameter is a sweep; for a parameter that is itself a
vector (e.g. the ellipsoid's ``axes``), a flat list of numbers is one value and a
list of lists is a sweep.

Every variant has a key, :func:`variant_key`: a SHA-256 of the mesh it
produces (vertex and face bytes, after generation or loading and validation),
the solver settings (rho, point, method) and the store schema version. Two
sources that make the identical mesh therefore share one key and are computed
once.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
from pipelines.options import mesh_file_option_error
import glob as _glob
import hashlib
import inspect
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "SCHEMA_VERSION",
    "SolverSettings",
    "Variant",
    "VariantsError",
    "load_variants",
    "parse_variants",
    "variant_key",
    "unloadable_key",
]

#: Version of the results-store schema and of the key derivation. A change of
#: either makes old keys meaningless, so both share this one number.
SCHEMA_VERSION = 1

_TOP_KEYS = ("rho", "point", "solver", "generator", "meshes")
_SOLVER_KEYS = ("method", "panels", "rho", "point")
_GENERATOR_KEYS = ("name", "mode", "params")
_MESHES_KEYS = ("glob", "files")
_MODES = ("grid", "zip")


class VariantsError(KbemError, ValueError):
    """A variants file (or a variant built in code) is not valid.

    Attributes:
        path: the file, or None for variants built in code.
        field: dotted name of the offending field, e.g. ``generator.params.diameter``.
        line: 1-based line of that field in the file, or None if unknown.
    """

    def __init__(self, message: str, path=None, field: str | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line else f"{path}: "
        super().__init__(f"{where}{message}")
        self.path = path
        self.field = field
        self.line = line


@dataclass(frozen=True)
class SolverSettings:
    """How every variant of a batch is solved.

    Attributes:
        method: solver method of ``bem.added_mass``: ``"auto"``, ``"direct"`` or ``"gmres"``.
        rho: fluid density, kg/m^3.
        point: reference point, ``"centroid"`` (the hull's volume centroid) or
            ``(x, y, z)`` in m, body axes.
    """

    method: str = "auto"
    rho: float = 1025.0
    point: str | tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        from bem.dense import DENSE_METHODS as _METHODS

        if self.method not in _METHODS:
            raise VariantsError(
                f"solver method must be one of {', '.join(repr(m) for m in _METHODS)} "
                f"(auto = dense LU for small meshes, GMRES for large), got {self.method!r}."
            )
        if isinstance(self.rho, bool) or not isinstance(self.rho, (int, float)) or not math.isfinite(self.rho) or self.rho <= 0:
            raise VariantsError(f"rho must be a positive finite density in kg/m^3 (sea water 1025.0), got {self.rho!r}.")
        object.__setattr__(self, "rho", float(self.rho))
        point = self.point
        if isinstance(point, str):
            if point != "centroid":
                raise VariantsError(f"point must be \"centroid\" or [x, y, z] in m, got {point!r}.")
        else:
            try:
                p = tuple(float(x) for x in point)
            except (TypeError, ValueError):
                raise VariantsError(f"point must be \"centroid\" or [x, y, z] in m, got {point!r}.") from None
            if len(p) != 3 or not all(math.isfinite(x) for x in p):
                raise VariantsError(f"point must be \"centroid\" or three finite numbers [x, y, z] in m, got {point!r}.")
            object.__setattr__(self, "point", p)

    def as_dict(self) -> dict:
        """JSON-ready dict: method, rho (kg/m^3), point ("centroid" or [x, y, z] m)."""
        point = self.point if isinstance(self.point, str) else list(self.point)
        return {"method": self.method, "rho": self.rho, "point": point}


@dataclass(frozen=True)
class Variant:
    """One hull to compute: from a generator with parameters, or from a mesh file.

    Attributes:
        id: a readable name, unique within its batch (``myring-003``, ``hulls/a.stl``).
        params: generator keyword arguments (floats/ints/strings/lists, SI units);
            empty for a mesh file.
        generator: generator name in ``hulls.generators.GENERATORS``, or None.
        mesh_path: absolute path of the mesh file, or None.
        solver: the solver settings.
        units: the length unit of the mesh file's coordinates (``m, cm, mm, in, ft``, kbem batch
            ``--units``), or None: the unit the file declares, else m (`hulls.load_hull`).
        repair: apply the safe repairs of `hulls.validate_hull` to the mesh file (``--repair``).
        up_axis: ``"x"``, ``"y"`` or ``"z"``, the axis pointing up in the mesh file's coordinates
            (``--up-axis``), or None: a COLLADA file's ``<up_axis>``, z for other formats.
        coarsen: decimate the mesh file to about this many panels after reading it (``--coarsen``,
            `hulls.decimate.coarsen`), or None.

    ``params`` is a plain dict, so a Variant is not hashable; use its key.
    """

    id: str
    params: dict = field(default_factory=dict)
    generator: str | None = None
    mesh_path: str | None = None
    solver: SolverSettings = field(default_factory=SolverSettings)
    units: str | None = None
    repair: bool = False
    up_axis: str | None = None
    coarsen: int | None = None

    def __post_init__(self):
        if (self.generator is None) == (self.mesh_path is None):
            raise VariantsError(
                f"variant {self.id!r} must have exactly one source: a generator name or a mesh path "
                f"(got generator={self.generator!r}, mesh_path={self.mesh_path!r})."
            )
        if self.mesh_path is not None and self.params:
            raise VariantsError(f"variant {self.id!r} is a mesh file; params only apply to generators, got {self.params!r}.")
        object.__setattr__(self, "params", dict(self.params))
        if self.generator is not None and (self.units is not None or self.repair or self.up_axis is not None):
            option = "units" if self.units is not None else "repair" if self.repair else "up-axis"
            raise VariantsError(f"variant {self.id!r}: {mesh_file_option_error(option)}")
        if self.units is not None:
            from hulls.units import unit_factor

            unit_factor(self.units)  # an unknown unit name: UnitsError naming the ones known
        if self.up_axis is not None:
            from hulls.formats import up_axis_name

            up_axis_name(self.up_axis)
        if not isinstance(self.repair, bool):
            raise VariantsError(f"variant {self.id!r}: repair must be True or False, got {self.repair!r}.")
        if self.coarsen is not None:
            if self.generator is not None:
                raise VariantsError(f"variant {self.id!r}: --coarsen decimates a mesh file; a generated hull takes "
                                    "its panel count from its parameters.")
            if isinstance(self.coarsen, bool) or not isinstance(self.coarsen, int) or self.coarsen < 100:
                raise VariantsError(f"variant {self.id!r}: coarsen must be a panel count of at least 100, got "
                                    f"{self.coarsen!r}.")

    @property
    def source(self) -> str:
        """``generator:<name>`` or the mesh file path."""
        return f"generator:{self.generator}" if self.generator is not None else str(self.mesh_path)

    def build(self):
        """Generate or load the hull (a ``hulls.Hull``); raises ``hulls.MeshError`` for a bad mesh."""
        return self.read()[0]

    def read(self):
        """``(hull, mesh)``: the hull of `build` and, for a mesh file, how it was read (None for a generator).

        ``mesh`` is a JSON-ready dict: ``units`` (where the unit came from, e.g. ``"--units mm"`` or ``"unit:
        none declared"``), ``unit_factor`` (m per file unit), ``repair`` and ``up_axis`` (as asked for) and
        ``changes`` (each repair made and how the file was read, e.g. a COLLADA up_axis rotated to z up, one
        sentence each).
        """
        from hulls.generators import generate
        from hulls.mesh import read_hull_file

        if self.generator is not None:
            return generate(self.generator, **self.params), None
        read = read_hull_file(self.mesh_path, units=self.units, repair=self.repair, up_axis=self.up_axis)
        hull = read.hull
        if self.coarsen is not None:
            from hulls.decimate import coarsen

            hull = coarsen(hull, self.coarsen).hull  # its note ends the changes
        return hull, {"units": read.units, "unit_factor": read.unit_factor, "repair": self.repair,
                      "up_axis": self.up_axis, "coarsen": self.coarsen, "changes": list(hull.warnings)}

    def mesh_options(self) -> dict | None:
        """The mesh-file options asked for (``units``: the --units name or None, ``repair``, ``up_axis``,
        ``coarsen``), None for a generator."""
        return None if self.generator is not None else {"units": self.units, "repair": self.repair,
                                                         "up_axis": self.up_axis, "coarsen": self.coarsen}


# ----------------------------------------------------------------------- keys
def _solver_json(solver: SolverSettings) -> str:
    return json.dumps(solver.as_dict(), sort_keys=True, separators=(",", ":"))


def variant_key(vertices, faces, solver: SolverSettings) -> str:
    """SHA-256 hex key of a mesh (vertices m, faces) computed with ``solver`` settings.

    Hashes the schema version, the array shapes and their little-endian bytes
    (float64 vertices, int64 faces) and the solver settings as canonical JSON.
    """
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.ascontiguousarray(faces, dtype="<i8")
    h = hashlib.sha256()
    h.update(f"kbem-variant schema={SCHEMA_VERSION}\n".encode())
    h.update(f"vertices {v.shape}\n".encode())
    h.update(v.tobytes())
    h.update(f"faces {f.shape}\n".encode())
    h.update(f.tobytes())
    h.update(b"solver ")
    h.update(_solver_json(solver).encode())
    return h.hexdigest()


def unloadable_key(variant: Variant) -> str:
    """Key of a variant whose mesh could not be built: its source (file bytes if readable) + solver.

    Such a variant is stored as failed under this key; once the file is fixed the
    mesh gets its ordinary :func:`variant_key`.
    """
    h = hashlib.sha256()
    h.update(f"kbem-unloadable schema={SCHEMA_VERSION}\n".encode())
    h.update(f"source {variant.source}\n".encode())
    h.update(json.dumps(variant.params, sort_keys=True, default=str).encode())
    if variant.mesh_path is not None:
        try:
            h.update(hashlib.sha256(Path(variant.mesh_path).read_bytes()).digest())
        except OSError:
            h.update(b"unreadable")
    h.update(b"solver ")
    h.update(_solver_json(variant.solver).encode())
    return h.hexdigest()


# -------------------------------------------------------------------- parsing
_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\"' -]+?)\s*\]\s*(#.*)?$")


def _line_of(text: str, table: str, key: str | None) -> int | None:
    """1-based line of ``key`` inside ``[table]`` ("" = top level), or of the table header if key is None.

    A plain scan: enough for the files people write (it does not parse
    inline tables or dotted keys spread over several tables).
    """
    current = ""
    for number, line in enumerate(text.splitlines(), start=1):
        m = _HEADER.match(line)
        if m and not line.lstrip().startswith("[["):
            current = m.group(1).replace('"', "").replace("'", "").replace(" ", "")
            if key is None and current == table:
                return number
            continue
        if key is not None and current == table and re.match(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=", line):
            return number
    if key is not None and "." in table:
        # `[generator]` with `params.x = ...` or `params = {...}` inline.
        parent, child = table.rsplit(".", 1)
        return _line_of(text, parent, child)
    return None


class _Ctx:
    """Where errors point: the file, its text, and how to name a field."""

    def __init__(self, path, text: str):
        self.path = path
        self.text = text

    def error(self, table: str, key: str | None, message: str) -> VariantsError:
        name = ".".join(x for x in (table, key) if x) or "(top level)"
        return VariantsError(f"field '{name}': {message}", self.path, name, _line_of(self.text, table, key))


def _check_keys(ctx: _Ctx, table: str, data: dict, allowed) -> None:
    for key in data:
        if key not in allowed:
            where = f"[{table}]" if table else "the top level"
            raise ctx.error(table, key, f"unknown key in {where}; allowed: {', '.join(allowed)}.")


def load_variants(path) -> list[Variant]:
    """Read a variants TOML file (see the module docstring) into a list of :class:`Variant`.

    Raises:
        VariantsError: with the file, line and field for any problem.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise VariantsError(f"variants file not found: '{path}'. Check the path.") from None
    except UnicodeDecodeError:
        raise VariantsError(f"variants file '{path}' is not a TOML text file (it holds binary data); give a "
                            "variants file such as examples/remus_sweep.toml.") from None
    except OSError as exc:
        raise VariantsError(f"cannot read variants file '{path}': {exc}.") from None
    return parse_variants(text, path)


def parse_variants(text: str, path="<variants>") -> list[Variant]:
    """Parse variants TOML ``text``; relative mesh paths are taken from ``path``'s folder."""
    ctx = _Ctx(path, text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # Python >= 3.13 has exc.lineno; 3.11 only says "(at line N, column M)" or "(at end of document)".
        line = getattr(exc, "lineno", None)
        if line is None:
            m = re.search(r"at line (\d+)", str(exc))
            line = int(m.group(1)) if m else (len(text.splitlines()) or 1) if "end of document" in str(exc) else None
        raise VariantsError(f"not valid TOML: {exc}. Fix the syntax at that line.", path, None, line) from None

    if isinstance(data, dict) and {"hull", "simulation"} & set(data) and not {"generator", "meshes"} & set(data):
        raise VariantsError("this is a scenario of kbem simulate ([hull], [simulation]), not a variants file: "
                            "run kbem simulate on it; kbem batch takes a [generator] or [meshes] table such as "
                            "examples/remus_sweep.toml.", path, None, None)
    _check_keys(ctx, "", data, _TOP_KEYS)
    solver_table = data.get("solver", {})
    if not isinstance(solver_table, dict):
        raise ctx.error("", "solver", "must be a table [solver] with keys method, panels, rho, point.")
    _check_keys(ctx, "solver", solver_table, _SOLVER_KEYS)
    settings = {}
    for key, default in (("method", "auto"), ("rho", 1025.0), ("point", (0.0, 0.0, 0.0))):
        if key in data and key in solver_table:
            raise ctx.error("solver", key, "given both at the top level and in [solver]; keep one.")
        if key == "method" and key in data:
            raise ctx.error("", key, "belongs in [solver] (method = \"auto\").")
        settings[key] = solver_table.get(key, data.get(key, default))
    for key in settings:  # check one field at a time, so the error points at its line
        try:
            SolverSettings(**{key: settings[key]})
        except VariantsError as exc:
            raise ctx.error("solver" if key in solver_table else "", key, str(exc)) from None
    solver = SolverSettings(**settings)

    has_gen, has_mesh = "generator" in data, "meshes" in data
    if has_gen == has_mesh:
        raise ctx.error(
            "", None,
            "give exactly one source of hulls: a [generator] table (name, params) or a [meshes] table "
            f"(glob, files); found {'both' if has_gen else 'neither'}.",
        )
    if has_gen:
        return _generator_variants(ctx, data["generator"], solver_table, solver)
    if "panels" in solver_table:
        raise ctx.error("solver", "panels", "only applies to a [generator]; a mesh file has its own panels. Remove it.")
    return _mesh_variants(ctx, data["meshes"], solver)


def _vector_params(func) -> set[str]:
    """Parameters of a generator whose value is itself a sequence (default is a tuple/list, or annotated so)."""
    out = set()
    for name, p in inspect.signature(func).parameters.items():
        ann = p.annotation if isinstance(p.annotation, str) else getattr(p.annotation, "__name__", str(p.annotation))
        if isinstance(p.default, (tuple, list)) or any(w in str(ann).lower() for w in ("tuple", "sequence", "list")):
            out.add(name)
    return out


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _generator_variants(ctx: _Ctx, gen: dict, solver_table: dict, solver: SolverSettings) -> list[Variant]:
    from hulls.generators import GENERATORS

    if not isinstance(gen, dict):
        raise ctx.error("", "generator", "must be a table [generator] with keys name, mode, params.")
    _check_keys(ctx, "generator", gen, _GENERATOR_KEYS)
    name = gen.get("name")
    if name not in GENERATORS:
        raise ctx.error(
            "generator", "name",
            f"unknown generator {name!r}; available: {', '.join(sorted(GENERATORS))}.",
        )
    mode = gen.get("mode", "grid")
    if mode not in _MODES:
        raise ctx.error("generator", "mode", f"must be \"grid\" (cartesian product) or \"zip\", got {mode!r}.")
    params = gen.get("params", {})
    if not isinstance(params, dict):
        raise ctx.error("generator", "params", "must be a table [generator.params] of scalars or lists.")
    func = GENERATORS[name]
    sig = inspect.signature(func)
    takes_kwargs = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    accepted = [p for p, v in sig.parameters.items() if v.kind in (v.POSITIONAL_OR_KEYWORD, v.KEYWORD_ONLY)]
    params = dict(params)
    if "panels" in solver_table:
        if "panels" in params:
            raise ctx.error("solver", "panels", "also given in [generator.params]; keep one.")
        if "panels" not in accepted and not takes_kwargs:
            raise ctx.error("solver", "panels", f"generator {name!r} takes no 'panels'; its parameters: {', '.join(accepted)}.")
        params["panels"] = solver_table["panels"]
    table_of = {k: ("solver" if k == "panels" and "panels" in solver_table else "generator.params") for k in params}
    for key in params:
        if key not in accepted and not takes_kwargs:
            raise ctx.error(
                "generator.params", key,
                f"generator {name!r} takes no parameter {key!r}; its parameters: {', '.join(accepted)}.",
            )

    vector = _vector_params(func)
    fixed, swept = {}, {}
    for key, value in params.items():
        if isinstance(value, dict):
            raise ctx.error(table_of[key], key, "must be a scalar or a list of values, not a table.")
        if isinstance(value, list) and key in vector:
            if value and all(isinstance(x, list) for x in value):
                swept[key] = value
            elif all(_is_number(x) for x in value):
                fixed[key] = value
            else:
                raise ctx.error(
                    table_of[key], key,
                    f"is a vector parameter: give one vector [a, b, c] or a list of vectors [[...], [...]] to sweep, got {value!r}.",
                )
        elif isinstance(value, list):
            if not value:
                raise ctx.error(table_of[key], key, "is an empty list; give at least one value to sweep.")
            swept[key] = value
        else:
            fixed[key] = value

    if mode == "zip" and swept:
        lengths = {k: len(v) for k, v in swept.items()}
        if len(set(lengths.values())) != 1:
            first = next(iter(swept))
            raise ctx.error(
                table_of[first], first,
                "mode = \"zip\" needs equal-length lists; got lengths "
                + ", ".join(f"{k}={n}" for k, n in lengths.items())
                + ". Make them equal or use mode = \"grid\".",
            )
        combos = list(zip(*swept.values()))
    else:
        combos = list(itertools.product(*swept.values()))
    keys = list(swept)
    width = max(3, len(str(len(combos) - 1)))
    out = []
    for i, combo in enumerate(combos):
        p = dict(fixed)
        p.update(zip(keys, combo))
        p = {k: p[k] for k in params}  # keep the file's order
        out.append(Variant(id=f"{name}-{i:0{width}d}", params=p, generator=name, solver=solver))
    return out


def _mesh_variants(ctx: _Ctx, meshes: dict, solver: SolverSettings) -> list[Variant]:
    if not isinstance(meshes, dict):
        raise ctx.error("", "meshes", "must be a table [meshes] with keys glob and/or files.")
    _check_keys(ctx, "meshes", meshes, _MESHES_KEYS)
    if not meshes:
        raise ctx.error("meshes", None, "is empty; give glob = \"hulls/*.stl\" and/or files = [\"a.stl\"].")
    base = Path(ctx.path).parent if ctx.path != "<variants>" else Path(".")
    found: list[Path] = []
    if "glob" in meshes:
        pattern = meshes["glob"]
        if not isinstance(pattern, str):
            raise ctx.error("meshes", "glob", f"must be a string pattern such as \"hulls/*.stl\", got {pattern!r}.")
        matches = sorted(Path(p) for p in _glob.glob(str(base / pattern), recursive=True) if Path(p).is_file())
        if not matches:
            raise ctx.error("meshes", "glob", f"pattern {pattern!r} matches no file in {base.resolve()}. Patterns are relative to the variants file's folder.")
        found += matches
    if "files" in meshes:
        files = meshes["files"]
        if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
            raise ctx.error("meshes", "files", f"must be a list of file names, got {files!r}.")
        for f in files:
            p = base / f
            if not p.is_file():
                raise ctx.error("meshes", "files", f"file {f!r} not found (looked for {p.resolve()}). Paths are relative to the variants file's folder.")
            found.append(p)
    out, seen = [], set()
    for p in found:
        resolved = p.resolve()
        if resolved in seen:
            continue
        seen.add(resolved)
        try:
            vid = str(p.relative_to(base))
        except ValueError:
            vid = str(p)
        out.append(Variant(id=vid, mesh_path=str(resolved), solver=solver))
    return out
