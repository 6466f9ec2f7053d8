"""Reading a results store out: tables for people, CSV/JSON/NetCDF for programs, sweep plots.

Every export carries, with each tensor, its reference point (m, body axes),
rho (kg/m^3) and order: the thesis ("seed") order (omega, v), rows and columns
``p q r u v w``, ``JJ = [[J, D], [D^T, M]]``. Units per entry: J (rotation x
rotation) kg m^2, D and D^T kg m, M (translation x translation) kg.

Formats (all written atomically, temp file + ``os.replace``):

* ``table``: aligned text, one line per variant (M and J diagonals, the largest
  |D| entry, diagnostics), then the failures with their messages; ``full``
  adds each 6x6.
* ``csv``: one row per variant. Columns: ``key, variant_id, status, source,
  error, rho`` (kg/m^3), ``point_x, point_y, point_z`` (m), ``panels, method,
  iterations, asymmetry, min_eigenvalue, time_assembly_s, time_solve_s,
  time_total_s`` (s), ``code_version, finished_at``, then ``param_<name>`` for
  every generator parameter (a list as JSON), then the 36 tensor entries
  ``JJ_<row><col>`` (e.g. ``JJ_uu`` = M11, ``JJ_pu`` = D11) and the 36 raw BEM
  entries ``raw_<row><col>``, then ``mesh_units`` (how a mesh file's coordinates became
  metres, e.g. ``--units mm``), ``mesh_unit_factor`` (m per file unit) and ``mesh_changes``
  (the repairs made and how the file was read, ``; ``-separated). Empty cell = no value.
  Floats are written with ``repr`` and read back bit-exact.
* ``json``: ``{"schema_version", "order", "units", "entry_units", "results": [...]}``.
* ``netcdf``: an xarray Dataset with dims ``(variant, i, j)`` (and ``xyz`` for
  the point); ``variant`` is the key, with coordinates ``variant_id``,
  ``status`` and ``param_<name>``; ``tensor`` and ``raw_matrix`` carry
  ``long_name`` and ``units``, and ``entry_units (i, j)`` holds each entry's unit.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import argparse
import csv
import io
import json
import sys
from pathlib import Path

import numpy as np

from kirchhoff.inertia import SEED_LABELS, SNAME_NAMES, SpatialInertia
from pipelines.store import ResultsStore, StoredResult

__all__ = [
    "ENTRY_UNITS",
    "ExportError",
    "FORMATS",
    "ORDER",
    "export_results",
    "results_csv",
    "results_dataset",
    "results_json",
    "results_subparser",
    "results_table",
    "check_outputs",
    "short_reason",
    "param_unit",
    "swept_params",
    "sweep_plot",
    "sweep_png",
    "term_index",
]

FORMATS = ("table", "csv", "json", "netcdf")
#: The file name endings of ``kbem results --out`` for each format.
OUT_SUFFIXES = {"table": (".txt",), "csv": (".csv",), "json": (".json",), "netcdf": (".nc",)}
ORDER = "seed (omega, v): rows/columns p q r u v w; JJ = [[J, D], [D^T, M]]"
#: Unit of each entry of a 6x6 in the seed order.
ENTRY_UNITS = np.array([["kg m^2"] * 3 + ["kg m"] * 3] * 3 + [["kg m"] * 3 + ["kg"] * 3] * 3)
_UNITS = {"J": "kg m^2", "D": "kg m", "M": "kg", "rho": "kg/m^3", "point": "m", "time": "s"}
_MARINE_TO_SEED = (3, 4, 5, 0, 1, 2)
_SCALAR_COLUMNS = ("panels", "method", "iterations", "asymmetry", "min_eigenvalue",
                   "time_assembly_s", "time_solve_s", "time_total_s", "code_version", "finished_at")


class ExportError(KbemError, ValueError):
    """A results export cannot be made as asked."""


# ------------------------------------------------------------------ terms
def term_index(term: str) -> tuple[int, int, float]:
    """(row, column, sign) in the seed-order 6x6 of a term name.

    Block names, 1-based: ``J11``..``J33`` (kg m^2), ``D11``..``D33`` (kg m;
    D_ij = JJ[i, 3 + j], rows omega, columns v), ``M11``..``M33`` (kg). Or an
    SNAME derivative (``X_udot``, ``N_rdot``, ...) = minus the marine-order entry.
    """
    if len(term) == 3 and term[0] in "JDM" and term[1] in "123" and term[2] in "123":
        i, j = int(term[1]) - 1, int(term[2]) - 1
        off_i, off_j = {"J": (0, 0), "D": (0, 3), "M": (3, 3)}[term[0]]
        return i + off_i, j + off_j, 1.0
    for a, row in enumerate(SNAME_NAMES):
        for b, name in enumerate(row):
            if name == term:
                return _MARINE_TO_SEED[a], _MARINE_TO_SEED[b], -1.0
    raise ExportError(
        f"unknown term {term!r}: give a block entry J11..J33 (kg m^2), D11..D33 (kg m), M11..M33 (kg), "
        "e.g. M11 for the surge added mass, or an SNAME name such as X_udot or N_rdot."
    )


def _term_unit(term: str) -> str:
    i, j, _ = term_index(term)
    return str(ENTRY_UNITS[i, j])


# ------------------------------------------------------------------ reading
def _rows(store_path, status: str | None = None) -> tuple[list[StoredResult], dict]:
    if status not in (None, "done", "failed", "running"):
        raise ExportError(f"status must be done, failed or running, got {status!r}.")
    with ResultsStore(store_path, mode="r") as store:
        return store.results(status), store.meta()


def _param_names(rows) -> list[str]:
    names: list[str] = []
    for r in rows:
        for k in r.params:
            if k not in names:
                names.append(k)
    return names


def param_unit(name: str) -> str:
    """The unit of a generator parameter, from the generators' conventions (hulls.generators): angles end
    in ``_deg`` (deg); ``panels``, the lobe count ``k``, Myring's exponent ``n`` and the relative
    ``lobe_amplitude`` have none (""); every other parameter is a length in m (``axes`` a list of them)."""
    if name.endswith("_deg"):
        return "deg"
    if name in ("panels", "k", "n", "lobe_amplitude"):
        return ""
    return "m"


def _param_label(name: str) -> str:
    unit = param_unit(name)
    return f"{name} ({unit})" if unit else name


def swept_params(rows) -> tuple[list[str], dict]:
    """(names of the generator parameters whose values differ between ``rows``, {name: value} of those that do not).

    Rows without parameters (mesh-file variants) take no part: a parameter is swept when the generated
    variants do not all have the same value of it (a variant without it counts as a different value)."""
    swept, fixed = [], {}
    rows = [r for r in rows if r.params]
    for name in _param_names(rows):
        values = {json.dumps(r.params.get(name)) for r in rows}
        if len(values) > 1:
            swept.append(name)
        else:
            fixed[name] = rows[0].params.get(name)
    return swept, fixed


def _short(x) -> str:
    """A parameter value for a table cell: numbers to 6 significant digits, lists as [a, b, c]."""
    if x is None:
        return ""
    if isinstance(x, bool) or not isinstance(x, (int, float, list, tuple)):
        return str(x)
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_short(v) for v in x) + "]"
    return f"{x:.6g}"


def _fmt(x) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return repr(x)
    if isinstance(x, (list, dict)):
        return json.dumps(x)
    return str(x)


# ------------------------------------------------------------------ formats
def results_csv(rows: list[StoredResult]) -> str:
    """The CSV text (see the module docstring for the columns and units)."""
    params = _param_names(rows)
    labels = [a + b for a in SEED_LABELS for b in SEED_LABELS]
    header = (["key", "variant_id", "status", "source", "error", "rho", "point_x", "point_y", "point_z"]
              + list(_SCALAR_COLUMNS) + [f"param_{p}" for p in params]
              + [f"JJ_{x}" for x in labels] + [f"raw_{x}" for x in labels]
              + ["mesh_units", "mesh_unit_factor", "mesh_changes"])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        point = [None] * 3 if r.point is None else [float(x) for x in r.point]
        tensor = [None] * 36 if r.tensor is None else [float(x) for x in r.tensor.ravel()]
        raw = [None] * 36 if r.raw_matrix is None else [float(x) for x in r.raw_matrix.ravel()]
        values = ([r.key, r.variant_id, r.status, r.source, r.error, r.rho] + point
                  + [getattr(r, c) for c in _SCALAR_COLUMNS] + [r.params.get(p) for p in params] + tensor + raw
                  + _mesh_cells(r.mesh))
        w.writerow([_fmt(v) for v in values])
    return buf.getvalue()


def _mesh_cells(mesh: dict | None) -> list:
    """The mesh_units, mesh_unit_factor and mesh_changes cells of a row."""
    if mesh is None:
        return [None, None, None]
    changes = mesh.get("changes")
    return [mesh.get("units"), mesh.get("unit_factor"), None if changes is None else "; ".join(changes)]


def _row_dict(r: StoredResult) -> dict:
    return {
        "key": r.key, "variant_id": r.variant_id, "status": r.status, "source": r.source, "params": r.params,
        "solver": r.solver, "error": r.error,
        "tensor": None if r.tensor is None else r.tensor.tolist(),
        "raw_matrix": None if r.raw_matrix is None else r.raw_matrix.tolist(),
        "point": None if r.point is None else r.point.tolist(), "rho": r.rho,
        "panels": r.panels, "method": r.method, "iterations": r.iterations, "asymmetry": r.asymmetry,
        "min_eigenvalue": r.min_eigenvalue, "time_assembly_s": r.time_assembly_s, "time_solve_s": r.time_solve_s,
        "time_total_s": r.time_total_s, "worker": r.worker, "code_version": r.code_version, "attempts": r.attempts,
        "created_at": r.created_at, "finished_at": r.finished_at, "mesh": r.mesh,
    }


def results_json(rows: list[StoredResult], meta: dict | None = None) -> dict:
    """A JSON-ready dict: order, units, per-entry units and one record per row."""
    return {
        "schema_version": int(meta["schema_version"]) if meta else None,
        "order": ORDER,
        "units": {"J": "kg m^2", "D": "kg m", "M": "kg", "rho": "kg/m^3", "point": "m (body axes)",
                  "time_*": "s", "min_eigenvalue": "mixed (kg, kg m, kg m^2)"},
        "entry_units": ENTRY_UNITS.tolist(),
        "results": [_row_dict(r) for r in rows],
    }


def results_dataset(rows: list[StoredResult], meta: dict | None = None):
    """An ``xarray.Dataset`` of the rows (see the module docstring); NaN where a row has no value."""
    import xarray as xr

    n = len(rows)
    nan66 = np.full((6, 6), np.nan)
    tensor = np.array([nan66 if r.tensor is None else r.tensor for r in rows]).reshape(n, 6, 6)
    raw = np.array([nan66 if r.raw_matrix is None else r.raw_matrix for r in rows]).reshape(n, 6, 6)
    point = np.array([np.full(3, np.nan) if r.point is None else r.point for r in rows]).reshape(n, 3)

    def floats(name):
        return np.array([np.nan if getattr(r, name) is None else float(getattr(r, name)) for r in rows], dtype=float)

    def strings(name):
        return np.array(["" if getattr(r, name) is None else str(getattr(r, name)) for r in rows], dtype=object)

    coords = {
        "variant": ("variant", np.array([r.key for r in rows], dtype=object), {"long_name": "variant key (SHA-256 of mesh and solver settings)"}),
        "variant_id": ("variant", strings("variant_id"), {"long_name": "variant name in its batch"}),
        "status": ("variant", strings("status"), {"long_name": "done, failed or running"}),
        "i": ("i", np.array(SEED_LABELS, dtype=object), {"long_name": "row: p q r (rotations, rad/s), u v w (translations, m/s)"}),
        "j": ("j", np.array(SEED_LABELS, dtype=object), {"long_name": "column, as i"}),
        "xyz": ("xyz", np.array(["x", "y", "z"], dtype=object)),
    }
    for p in _param_names(rows):
        values = [r.params.get(p) for r in rows]
        if all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values):
            arr = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
        else:
            arr = np.array(["" if v is None else _fmt(v) for v in values], dtype=object)
        coords[f"param_{p}"] = ("variant", arr, {"long_name": f"generator parameter {p} (SI units of the generator)"})
    tensor_attrs = {"units": "per entry, see entry_units: J kg m^2, D kg m, M kg", "order": ORDER}
    data = {
        "tensor": (("variant", "i", "j"), tensor, {**tensor_attrs, "long_name": "fluid added-mass tensor JJ_f = [[J, D], [D^T, M]] about point (symmetrised)"}),
        "raw_matrix": (("variant", "i", "j"), raw, {**tensor_attrs, "long_name": "BEM tensor -rho int phi_i n_j dS before symmetrising"}),
        "entry_units": (("i", "j"), ENTRY_UNITS.astype(object), {"long_name": "unit of each tensor entry"}),
        "point": (("variant", "xyz"), point, {"units": "m", "long_name": "reference point of the tensor, body axes"}),
        "rho": ("variant", floats("rho"), {"units": "kg/m^3", "long_name": "fluid density"}),
        "panels": ("variant", np.array([-1 if r.panels is None else int(r.panels) for r in rows], dtype=np.int64),
                   {"long_name": "number of panels (-1: unknown, mesh not built)"}),
        "asymmetry": ("variant", floats("asymmetry"), {"units": "1", "long_name": "max|raw - raw^T| / max|raw|"}),
        "min_eigenvalue": ("variant", floats("min_eigenvalue"), {"units": "mixed (kg, kg m, kg m^2)", "long_name": "smallest eigenvalue of the tensor"}),
        "iterations": ("variant", floats("iterations"), {"long_name": "GMRES iterations (0 for direct)"}),
        "time_assembly_s": ("variant", floats("time_assembly_s"), {"units": "s", "long_name": "BEM assembly time"}),
        "time_solve_s": ("variant", floats("time_solve_s"), {"units": "s", "long_name": "BEM solve time"}),
        "time_total_s": ("variant", floats("time_total_s"), {"units": "s", "long_name": "task time on the worker"}),
        "method": ("variant", strings("method"), {"long_name": "solver method used"}),
        "error": ("variant", strings("error"), {"long_name": "error message of a failed variant"}),
        "source": ("variant", strings("source"), {"long_name": "generator:<name> or mesh file"}),
        "code_version": ("variant", strings("code_version"), {"long_name": "kirchhoff-bem version that computed it"}),
    }
    attrs = {"title": "kbem batch results", "order": ORDER,
             "units_note": "J kg m^2, D kg m, M kg; point m; rho kg/m^3; times s"}
    if meta:
        attrs["schema_version"] = int(meta["schema_version"])
        attrs["store_created_by"] = meta.get("created_by", "")
    return xr.Dataset(data_vars=data, coords=coords, attrs=attrs)


#: Characters of a failure's message shown in the table's ``reason`` column (the whole message follows below it).
REASON_WIDTH = 60


def short_reason(error: str | None, width: int = REASON_WIDTH) -> str:
    """A failure's message on one line of at most ``width`` characters: whitespace collapsed, cut at a word
    boundary when one is near, ``...`` when cut. Keeps the ``<Type>:`` prefix, which names the kind of failure."""
    text = " ".join(str(error or "unknown error").split())
    if len(text) <= width:
        return text
    cut = text[:width - 3]
    space = cut.rfind(" ")
    if space >= (width - 3) * 2 // 3:
        cut = cut[:space]
    return cut.rstrip(" ,;:.") + "..."


def results_table(rows: list[StoredResult], meta: dict | None = None, store_name: str = "", full: bool = False) -> str:
    """Aligned text for people: one line per variant, with a column for every swept generator parameter
    (one whose value differs between variants, headed with its unit; the fixed ones are listed below
    the table), then failures with their messages."""
    from pipelines.tables import UNITS_NOTE, tensor_table

    counts = {s: sum(r.status == s for r in rows) for s in ("done", "failed", "running")}
    lines = [
        f"Results store {store_name} (schema {meta['schema_version'] if meta else '?'}): {len(rows)} variants, "
        f"{counts['done']} done, {counts['failed']} failed, {counts['running']} running",
        f"Fluid added mass about `point` (m, body axes), thesis order (omega, v) = p q r u v w; {UNITS_NOTE}",
    ]
    swept, fixed = swept_params(rows) if len(rows) > 1 else ([], {})
    header = ["variant", "status", *(_param_label(p) for p in swept), "panels", "rho kg/m^3", "point m", "M11 kg",
              "M22 kg", "M33 kg", "J11 kg m^2", "J22 kg m^2", "J33 kg m^2", "max|D| kg m", "asymmetry", "reason"]
    body = []
    for r in rows:
        params = [_short(r.params.get(p)) for p in swept]
        if r.tensor is None:
            reason = short_reason(r.error) if r.status == "failed" else ""
            body.append([r.variant_id, r.status, *params, "" if r.panels is None else str(r.panels)] + [""] * 10
                        + [reason])
            continue
        t = r.tensor
        scale = max(1.0, float(np.abs(r.point).max()))  # round-off of a centroid on a symmetry plane shows as 0
        point = "(" + ", ".join(f"{0.0 if abs(x) < 1e-12 * scale else x:.4g}" for x in r.point) + ")"
        body.append([r.variant_id, r.status, *params, str(r.panels), f"{r.rho:g}", point]
                    + [f"{t[k, k]:.6g}" for k in (3, 4, 5, 0, 1, 2)]
                    + [f"{np.abs(t[:3, 3:]).max():.3g}", "" if r.asymmetry is None else f"{r.asymmetry:.2g}", ""])
    widths = [max(len(x) for x in col) for col in zip(header, *body)]
    lines.append("  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip())
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in body]
    if fixed:
        lines.append("Same in every variant (generator parameters): " + ", ".join(
            f"{k} = {_short(v)}" + (f" {param_unit(k)}" if param_unit(k) else "") for k, v in fixed.items()))
    failures = [r for r in rows if r.status == "failed"]
    if failures:
        lines.append("")
        lines.append("Failed:")
        lines += [f"  {r.variant_id}: {r.error}" for r in failures]
    if full:
        for r in rows:
            if r.tensor is not None:
                lines += ["", f"{r.variant_id} ({r.source}) about point {r.point.tolist()} m, rho {r.rho:g} kg/m^3:",
                          tensor_table(SpatialInertia(r.tensor, r.point, r.rho))]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ plots
def sweep_plot(rows: list[StoredResult], terms, param: str, path) -> Path:
    """PNG of ``terms`` (e.g. ``["M11", "J22"]``) of the done rows against generator parameter ``param``.

    One panel per term; when other parameters vary too, one line per
    combination of them. Written atomically (see :func:`sweep_png`).
    """
    from pipelines.io import check_output_path, write_atomic

    path = check_output_path(path)
    return write_atomic(path, sweep_png(rows, terms, param))


def sweep_png(rows: list[StoredResult], terms, param: str) -> bytes:
    """The PNG bytes of :func:`sweep_plot`; raises :class:`ExportError` for an unknown term or parameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    terms = list(terms)
    if not terms:
        raise ExportError("give at least one --term to plot, e.g. --term M11.")
    idx = [term_index(t) for t in terms]
    done = [r for r in rows if r.status == "done"]
    with_param = [r for r in done if param in r.params]
    if not with_param:
        known = ", ".join(_param_names(done)) or "none (mesh-file variants have no parameters)"
        raise ExportError(f"no done variant has parameter {param!r}; parameters in this store: {known}.")
    if not all(isinstance(r.params[param], (int, float)) and not isinstance(r.params[param], bool) for r in with_param):
        raise ExportError(f"parameter {param!r} is not a number in every variant; choose a numeric swept parameter.")
    others = [p for p in _param_names(with_param) if p != param
              and len({json.dumps(r.params.get(p)) for r in with_param}) > 1]
    groups: dict[str, list[StoredResult]] = {}
    for r in with_param:
        label = ", ".join(_short(r.params.get(p)) for p in others)
        groups.setdefault(label, []).append(r)
    # legends go to the right of the axes, never over the data
    fig, axes = plt.subplots(len(terms), 1, figsize=(8.4 if others else 6.4, 2.6 * len(terms) + 0.8), sharex=True,
                             squeeze=False)
    for ax, term, (i, j, sign) in zip(axes[:, 0], terms, idx):
        for label, members in groups.items():
            members = sorted(members, key=lambda r: r.params[param])
            ax.plot([r.params[param] for r in members], [sign * r.tensor[i, j] for r in members], "o-",
                    label=label or None)
        ax.set_ylabel(f"{term} ({_term_unit(term)})")
        ax.grid(True, alpha=0.3)
    if others:
        axes[0, 0].legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                          title=", ".join(_param_label(p) for p in others), title_fontsize="small")
    axes[-1, 0].set_xlabel(_param_label(param))
    r0 = with_param[0]
    fig.suptitle(f"added mass vs {param}; rho {r0.rho:g} kg/m^3, point {r0.solver.get('point')}, seed order",
                 fontsize="medium")
    fig.tight_layout()
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=120)
    finally:
        plt.close(fig)
    return buf.getvalue()


# ------------------------------------------------------------------ writing
def write_netcdf_atomic(ds, path: Path) -> None:
    from pipelines.io import write_via_temp

    write_via_temp(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4"), ".nc")


def check_outputs(store_path, *paths) -> list[Path]:
    """Refuse output paths that cannot be written, that repeat, or that would overwrite the store (or its
    -wal/-shm/-journal files) -- before anything is read or written. ``None`` entries are skipped."""
    from pipelines.io import OutputError, check_output_paths, same_file

    try:
        checked = check_output_paths(*paths)
    except OutputError as exc:
        raise ExportError(str(exc)) from None
    store = Path(store_path)
    guarded = [store] + [store.with_name(store.name + suffix) for suffix in ("-wal", "-shm", "-journal")]
    for path in checked:
        for g in guarded:
            if same_file(path, g):
                raise ExportError(f"cannot write {path}: it is {'the results store' if g == store else 'part of the results store'} "
                                  f"{store}, which would be lost. Give another output file name.")
    return checked


def export_results(store_path, fmt: str = "table", out=None, status: str | None = None, full: bool = False,
                   stream=None) -> str | None:
    """Export a store as ``fmt`` to ``out`` (atomically), or return the text when ``out`` is None.

    ``netcdf`` needs ``out``. ``status`` keeps only rows with that status. ``out`` is checked (writable, not
    the store itself) before the store is read.
    """
    from pipelines.io import write_atomic

    if fmt not in FORMATS:
        raise ExportError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}.")
    if fmt == "netcdf" and out is None:
        raise ExportError("NetCDF is binary: give --out FILE.nc.")
    if out is not None:
        out = check_outputs(store_path, out)[0]
    rows, meta = _rows(store_path, status)
    if fmt == "netcdf":
        write_netcdf_atomic(results_dataset(rows, meta), out)
        return None
    if fmt == "table":
        text = results_table(rows, meta, str(store_path), full)
    elif fmt == "csv":
        text = results_csv(rows)
    else:
        text = json.dumps(results_json(rows, meta), indent=2, allow_nan=False) + "\n"
    if out is None:
        return text
    write_atomic(out, text)
    return None


# ------------------------------------------------------------------ command line
def results_subparser(subparsers) -> argparse.ArgumentParser:
    """Add ``kbem results STORE`` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "results",
        help="show or export a batch results store (table, CSV, JSON, NetCDF) and plot sweeps",
        description=(
            "Read a results store written by `kbem batch`. Every tensor is given with its reference "
            "point (m, body axes), rho (kg/m^3) and order: thesis order (omega, v), rows/columns "
            "p q r u v w, JJ = [[J, D], [D^T, M]]; J in kg m^2, D in kg m, M in kg."
        ),
    )
    p.add_argument("store", type=Path, help="SQLite results store written by `kbem batch`")
    p.add_argument("--format", choices=FORMATS, default="table",
                   help="table (for people), csv / json (for programs), netcdf (xarray, dims variant, i, j; needs --out)")
    p.add_argument("--out", type=Path, default=None,
                   help="write to this file (atomically) instead of stdout; its suffix is the format's: table .txt, "
                        "csv .csv, json .json, netcdf .nc")
    p.add_argument("--status", choices=("done", "failed", "running"), default=None,
                   help="only variants with this status (default all)")
    p.add_argument("--full", action="store_true", help="table: also print every 6x6 tensor")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="also write a PNG plot of --term against --param for the done variants")
    p.add_argument("--term", action="append", default=None,
                   help="tensor entry to plot, repeatable: J11..J33 (kg m^2), D11..D33 (kg m), M11..M33 (kg), "
                        "or an SNAME name such as X_udot (= -M11)")
    p.add_argument("--param", default=None, help="generator parameter for the plot's x axis, e.g. diameter (m)")
    p.set_defaults(func=cmd_results)
    return p


def cmd_results(args, stream=None) -> int:
    """Run ``kbem results``; the table/CSV/JSON goes to ``stream`` (stdout) unless --out is given."""
    from pipelines.io import write_atomic

    stream = stream or sys.stdout
    if args.plot is not None and (not args.term or not args.param):
        raise ExportError("--plot needs --term (e.g. --term M11) and --param (e.g. --param diameter).")
    if args.plot is None and (args.term or args.param):
        raise ExportError("--term and --param only apply with --plot PNG.")
    if args.format == "netcdf" and args.out is None:
        raise ExportError("NetCDF is binary: give --out FILE.nc.")
    if args.full and args.format != "table":
        raise ExportError(f"--full adds every 6x6 tensor to the table; --format {args.format} holds every tensor "
                          "already: drop --full.")
    for term in args.term or ():
        term_index(term)
    from pipelines.io import check_output_suffix

    check_outputs(args.store, args.out, args.plot)
    check_output_suffix(args.out, OUT_SUFFIXES[args.format], "--out", f"the --format {args.format} export")
    check_output_suffix(args.plot, ".png", "--plot", "the plot (PNG)")
    # Everything is made before anything is written: a bad --param leaves no --out file behind.
    png = None
    if args.plot is not None:
        rows, _ = _rows(args.store, "done")
        png = sweep_png(rows, args.term, args.param)
    if args.format == "netcdf":
        export_results(args.store, "netcdf", args.out, args.status, args.full)
    else:
        text = export_results(args.store, args.format, None, args.status, args.full)
        if args.out is None:
            stream.write(text)
        else:
            write_atomic(args.out, text)
    if png is not None:
        write_atomic(args.plot, png)
    return 0
