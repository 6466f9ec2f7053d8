"""PNG plots for reports (matplotlib, Agg backend; files written atomically).

* `plot_convergence`: each added-mass term against the panel count, and its error on log-log
  axes (against exact values if given, else against the finest mesh), with the fitted order.
* `plot_trajectory`: the path of the body origin in the x-y and x-z planes (inertial, m).
* `plot_time_series`: omega (rad/s), v (m/s), energy (J), inertial impulse and, for internal
  actuators, the joint torques (N m or N) against time (s).
* `plot_simulation`: the two above in one figure.
* `plot_hull_values`: a hull coloured by a per-panel value (potential, pressure), one 3-D view.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import io

import numpy as np

from pipelines.io import write_atomic

__all__ = [
    "PlotError",
    "plot_convergence",
    "plot_trajectory",
    "plot_time_series",
    "plot_simulation",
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
    panels = [("omega (rad/s)", [(sim.velocities[:, k], f"omega_{a}") for k, a in enumerate("xyz")]),
              ("v (m/s)", [(sim.velocities[:, 3 + k], f"v_{a}") for k, a in enumerate("xyz")]),
              ("energy (J)", [(sim.energy, "T")])]
    if sim.impulse is not None:
        panels.append(("inertial impulse (kg m^2/s, kg m/s)",
                       [(sim.impulse[:, k], n) for k, n in enumerate(("Lx", "Ly", "Lz", "Px", "Py", "Pz"))]))
    if sim.torques is not None:
        panels.append(("motor torque (N m or N)", [(sim.torques[:, j], sim.joint_label(j)) for j in range(sim.torques.shape[1])]))
    return panels


def _draw_series(axes, sim, panels):
    for ax, (ylabel, curves) in zip(axes, panels):
        for y, label in curves:
            ax.plot(sim.times, y, lw=1.2, label=label)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=min(len(curves), 3))
    axes[-1].set_xlabel("time (s)")


def plot_time_series(sim, path) -> "Path":
    """Write a PNG of omega, v, energy, impulse and (if any) actuator torques against time."""
    sim = _sim(sim)
    panels = _series_panels(sim)
    fig = _figure(figsize=(9, 2.2 * len(panels)))
    axes = fig.subplots(len(panels), 1, sharex=True)
    _draw_series(np.atleast_1d(axes), sim, panels)
    return _save(fig, path)


def plot_simulation(sim, path) -> "Path":
    """Write one PNG with the path (x-y, x-z) on top and the time series below."""
    sim = _sim(sim)
    panels = _series_panels(sim)
    fig = _figure(figsize=(10, 4.0 + 2.0 * len(panels)))
    grid = fig.add_gridspec(1 + len(panels), 2, height_ratios=[2.0] + [1.0] * len(panels))
    _draw_trajectory([fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])], sim)
    first = fig.add_subplot(grid[1, :])
    axes = [first] + [fig.add_subplot(grid[1 + k, :], sharex=first) for k in range(1, len(panels))]
    _draw_series(axes, sim, panels)
    return _save(fig, path)


def plot_hull_values(vertices, faces, values, path, *, label="value", cmap="coolwarm", title=None) -> "Path":
    """Write a PNG of the hull with each panel coloured by ``values`` (N,), colour bar labelled ``label``."""
    from matplotlib import colormaps
    from matplotlib.colors import Normalize
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    vals = np.asarray(values, dtype=float).reshape(-1)
    if vals.shape[0] != f.shape[0] or not np.all(np.isfinite(vals)):
        raise PlotError(f"Expected {f.shape[0]} finite values, one per panel, got shape {vals.shape}.")
    hi = float(np.abs(vals).max()) or 1.0
    norm = Normalize(-hi, hi)
    fig = _figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    coll = Poly3DCollection(v[f], facecolors=colormaps[cmap](norm(vals)), edgecolor="none")
    ax.add_collection3d(coll)
    lo_b, hi_b = v.min(axis=0), v.max(axis=0)
    mid, half = (lo_b + hi_b) / 2, (hi_b - lo_b).max() / 2
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    from matplotlib.cm import ScalarMappable

    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.7, label=label)
    ax.set_title(title or f"{label}: {vals.min():.4g} .. {vals.max():.4g}")
    return _save(fig, path)
