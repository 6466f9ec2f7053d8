"""PNG plots for reports (matplotlib, Agg backend; files written atomically).

* `plot_convergence`: each added-mass term against the panel count, and its error on log-log
  axes (against exact values if given, else against the finest mesh), with the fitted order.
* `plot_trajectory`: the path of the body origin in the x-y and x-z planes (inertial, m).
* `plot_time_series`: the run's time series against time (s), one plot per quantity and unit
  (`pipelines.viz_rerun.series_groups`): velocity of O (m/s), angular rate (rad/s), attitude
  (rad), joint angles (rad) / positions (m), rates, motor torques (N m) / forces (N), energy
  against motor work (J), impulse drift (log axis); series that are rounding noise left out.
* `plot_simulation` / `simulation_png`: the two above in one figure.
* `plot_hull_values`: a hull coloured by a per-panel value (potential, pressure), one 3-D view.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import io
from pathlib import Path

import numpy as np

from pipelines.io import write_atomic

__all__ = [
    "PlotError",
    "plot_convergence",
    "plot_trajectory",
    "plot_time_series",
    "plot_simulation",
    "simulation_png",
    "plot_hull_values",
    "convergence_orders",
    "TERM_NAMES",
]

#: Names of the 6 x 6 entries in the seed order (omega, v) = (p, q, r, u, v, w).
_AXES = ("p", "q", "r", "u", "v", "w")
TERM_NAMES = [[f"JJ[{_AXES[i]},{_AXES[j]}]" for j in range(6)] for i in range(6)]


class PlotError(KbemError, ValueError):
    """Data that cannot be plotted; the message says why."""


def _figure(*args, **kwargs):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(*args, **kwargs)


def _save(fig, path, dpi=110):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return write_atomic(path, buf.getvalue())


def _study(studies, exact):
    if len(studies) < 2:
        raise PlotError(f"A convergence plot needs at least two meshes, got {len(studies)}.")
    panels = np.array([int(p) for p, _ in studies])
    mats = np.array([np.asarray(m, dtype=float).reshape(6, 6) for _, m in studies])
    order = np.argsort(panels)
    panels, mats = panels[order], mats[order]
    if np.any(panels <= 0) or np.unique(panels).size != panels.size:
        raise PlotError(f"Panel counts must be positive and distinct, got {panels.tolist()}.")
    ref = None if exact is None else np.asarray(exact, dtype=float).reshape(6, 6)
    return panels, mats, ref


def _terms(mats, ref, terms):
    """The (i, j) entries worth plotting: given, or the upper triangle entries above 1e-6 of the largest."""
    if terms is not None:
        return [tuple(t) for t in terms]
    basis = ref if ref is not None else mats[-1]
    big = np.abs(basis).max() or 1.0
    return [(i, j) for i in range(6) for j in range(i, 6) if abs(basis[i, j]) > 1e-6 * big]


def convergence_orders(studies, exact=None, terms=None) -> dict:
    """Observed order of each term: slope p of ``log error = -p log(h) + c`` with h ~ N^(-1/2).

    Errors against ``exact`` (6 x 6) if given, else against the finest mesh (then that mesh is left
    out). Returns ``{(i, j): p}``; NaN where the errors are zero.
    """
    panels, mats, ref = _study(studies, exact)
    out = {}
    for i, j in _terms(mats, ref, terms):
        if ref is not None:
            n, err = panels, np.abs(mats[:, i, j] - ref[i, j])
        else:
            n, err = panels[:-1], np.abs(mats[:-1, i, j] - mats[-1, i, j])
        good = err > 0
        if good.sum() < 2:
            out[(i, j)] = float("nan")
            continue
        slope = np.polyfit(np.log(n[good]), np.log(err[good]), 1)[0]
        out[(i, j)] = float(-2.0 * slope)  # error ~ N^(-p/2) = h^p
    return out


def plot_convergence(studies, path, exact=None, terms=None, *, title="Added mass against panel count",
                     units=None) -> "Path":
    """Write a PNG of each added-mass term against the panel count N, and its relative error (log-log).

    studies: list of (panels, matrix (6, 6)) in the seed order; exact: (6, 6) reference or None
    (then the finest mesh is the reference and drops out of the error plot); terms: list of (i, j)
    entries (default: every upper-triangle entry above 1e-6 of the largest); units: label of the
    value axis (default "kg, kg m, kg m^2").
    """
    panels, mats, ref = _study(studies, exact)
    chosen = _terms(mats, ref, terms)
    orders = convergence_orders(studies, exact, chosen)
    fig = _figure(figsize=(11, 4.5))
    ax_v, ax_e = fig.subplots(1, 2)
    for i, j in chosen:
        label = TERM_NAMES[i][j]
        (line,) = ax_v.plot(panels, mats[:, i, j], "o-", label=label)
        if ref is not None:
            ax_v.axhline(ref[i, j], color=line.get_color(), ls=":", lw=1)
            n, err = panels, np.abs(mats[:, i, j] - ref[i, j])
        else:
            n, err = panels[:-1], np.abs(mats[:-1, i, j] - mats[-1, i, j])
        scale = abs(ref[i, j]) if ref is not None and ref[i, j] != 0 else (np.abs(mats[-1]).max() or 1.0)
        good = err > 0
        if good.any():
            p = orders[(i, j)]
            ax_e.loglog(n[good], err[good] / scale, "o-", color=line.get_color(),
                        label=f"{label} (order {p:.2f} in h)" if np.isfinite(p) else label)
    ax_v.set_xscale("log")
    ax_v.set_xlabel("panels N")
    ax_v.set_ylabel(f"tensor entry ({units or 'kg, kg m, kg m^2'})")
    ax_v.set_title("values" + (" (dotted: exact)" if ref is not None else ""))
    ax_v.legend(fontsize=7)
    ax_e.set_xlabel("panels N")
    ax_e.set_ylabel("relative error" + ("" if ref is not None else f" vs finest mesh (N = {panels[-1]})"))
    ax_e.set_title("error")
    ax_e.grid(True, which="both", alpha=0.3)
    if ax_e.lines:
        ax_e.legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def _sim(sim):
    from pipelines.viz_rerun import SimulationData

    return SimulationData.from_result(sim)


def _draw_trajectory(axes, sim):
    b = sim.poses[:, :3, 3]
    for ax, (k, name) in zip(axes, ((1, "y"), (2, "z"))):
        ax.plot(b[:, 0], b[:, k], "-", lw=1.5, label="origin O")
        ax.plot(b[0, 0], b[0, k], "go", label="start")
        ax.plot(b[-1, 0], b[-1, k], "rs", label="end")
        if sim.com is not None:
            ax.plot(sim.com[:, 0], sim.com[:, k], "--", lw=1, label="centre of mass")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(f"{name} (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"path, x-{name} plane (inertial)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)


def plot_trajectory(sim, path) -> "Path":
    """Write a PNG of the path of the body origin (and centre of mass) in the x-y and x-z planes.

    sim: a Trajectory, VehicleRun, SimulationData or NPZ-style arrays.
    """
    sim = _sim(sim)
    fig = _figure(figsize=(10, 4.5))
    _draw_trajectory(fig.subplots(1, 2), sim)
    return _save(fig, path)


def _series_panels(sim):
    """[(title, unit, [(values, label), ...])]: the quantity groups of `viz_rerun.series_groups` (one unit each),
    with only their informative series; the impulse drift as raw values for a log axis."""
    from pipelines.viz_rerun import series_groups

    panels = []
    for g in series_groups(sim):
        shown = [(y, label) for e, y, label in g.series if e in g.shown]
        if shown:
            panels.append((g.title, g.unit, shown))
    return panels


def _draw_series(axes, sim, panels):
    for ax, (title, unit, curves) in zip(axes, panels):
        for y, label in curves:
            if unit == "log10":  # drift: zero at t = 0 (and where exact); drawn where positive
                keep = y > 0
                ax.semilogy(sim.times[keep], y[keep], lw=1.0, label=label)
            else:
                ax.plot(sim.times, y, lw=1.2, label=label)
        ax.set_title(title.replace("log10 ", ""), fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=min(len(curves), 2), framealpha=0.6)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("time (s)", fontsize=8)


def _series_grid(fig, sim, panels, top_rows=0, columns=2):
    """Axes for ``panels`` on a grid of ``columns`` below ``top_rows`` rows left for other plots."""
    rows = -(-len(panels) // columns)
    grid = fig.add_gridspec(top_rows + rows, columns, height_ratios=[1.6] * top_rows + [1.0] * rows)
    axes = [fig.add_subplot(grid[top_rows + k // columns, k % columns]) for k in range(len(panels))]
    for ax in axes[1:]:
        ax.sharex(axes[0])
    _draw_series(axes, sim, panels)
    return grid


def plot_time_series(sim, path) -> "Path":
    """Write a PNG of the run's time series, one plot per quantity and unit (velocity of O, angular rate,
    attitude, joint angles/positions, rates, motor torques/forces, energy against motor work, impulse
    drift on a log axis), only the series that carry information."""
    sim = _sim(sim)
    panels = _series_panels(sim)
    fig = _figure(figsize=(11, 2.4 * (-(-len(panels) // 2)) + 0.5))
    _series_grid(fig, sim, panels)
    fig.tight_layout()
    return _save(fig, path)


def simulation_png(sim, title="") -> bytes:
    """The PNG bytes of `plot_simulation`: the path (x-y, x-z) on top, the time series below, ``title`` above."""
    sim = _sim(sim)
    panels = _series_panels(sim)
    rows = -(-len(panels) // 2)
    fig = _figure(figsize=(11, 4.0 + 2.4 * rows))
    grid = _series_grid(fig, sim, panels, top_rows=1)
    _draw_trajectory([fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])], sim)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def plot_simulation(sim, path, title="") -> "Path":
    """Write one PNG with the path (x-y, x-z) on top and the time series below (`plot_time_series`)."""
    return write_atomic(path, simulation_png(sim, title))


def plot_hull_values(vertices, faces, values, path, *, label="value", cmap="coolwarm", title=None,
                     scale="symmetric") -> "Path":
    """Write a PNG of the hull with each panel coloured by ``values`` (N,), colour bar labelled ``label``.

    scale "symmetric": -max|v| .. max|v| (a unit potential); "diverging": min .. max with 0 at the
    colormap's centre and each side stretched on its own (a pressure whose suction is much smaller
    than its stagnation value still shows); "linear": min .. max.
    """
    from matplotlib import colormaps
    from matplotlib.colors import Normalize, TwoSlopeNorm
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    vals = np.asarray(values, dtype=float).reshape(-1)
    if vals.shape[0] != f.shape[0] or not np.all(np.isfinite(vals)):
        raise PlotError(f"Expected {f.shape[0]} finite values, one per panel, got shape {vals.shape}.")
    if scale not in ("symmetric", "diverging", "linear"):
        raise PlotError(f"scale must be symmetric, diverging or linear, got {scale!r}.")
    lo, hi = float(vals.min()), float(vals.max())
    if scale == "diverging" and lo < 0.0 < hi:
        norm = TwoSlopeNorm(0.0, lo, hi)
    elif scale == "linear" or scale == "diverging":
        norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    else:
        top = max(abs(lo), abs(hi)) or 1.0
        norm = Normalize(-top, top)
    fig = _figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    coll = Poly3DCollection(v[f], facecolors=colormaps[cmap](norm(vals)), edgecolor="none")
    ax.add_collection3d(coll)
    # the hull's own box, drawn to scale (thin dimensions kept at a tenth of the longest for legibility)
    lo_b, hi_b = v.min(axis=0), v.max(axis=0)
    mid, half = (lo_b + hi_b) / 2, np.maximum((hi_b - lo_b) / 2, 0.1 * (hi_b - lo_b).max() / 2)
    ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax.set_zlim(mid[2] - half[2], mid[2] + half[2])
    ax.set_box_aspect(tuple(half))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    from matplotlib.cm import ScalarMappable

    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.7, pad=0.12, label=label)
    if isinstance(norm, TwoSlopeNorm):  # ticks on both sides of 0, each side at its own spacing
        bar.set_ticks([lo, lo / 2.0, 0.0, hi / 2.0, hi])
    ax.view_init(elev=22, azim=-58)
    ax.locator_params(nbins=4)
    ax.set_title(title or f"{label}: {vals.min():.4g} .. {vals.max():.4g}")
    return _save(fig, path)
