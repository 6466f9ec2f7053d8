"""The chapter-6 study: what makes the underwater screw go, and which entries of D matter.

Run ``python -m pipelines.screw_study --out FOLDER`` (``--quick`` for a short
smoke run). It prints tables and writes PNGs to FOLDER:

1. self-propulsion with zero external force (section 6.4): the sealed vehicle
   of section 6.3 spun up by its internal motor; impulse and energy-work
   balance; distance per propeller turn against the momentum balance;
2. the centre-of-mass path for delta = 0.8, 0, -0.8 (figure 6.6), for the
   matrices read consistently with the symmetry and as printed;
3. the effect of D1, D3 and delta on the distance per turn (section 6.5);
4. beyond the thesis: a chiral screw shell (hulls.generators.screw_shell),
   its tensor from the BEM, projected on its k-fold symmetry, driving the
   same vehicle.

The derivation behind the numbers is docs/chapter6.md. Units SI; the
vehicle axis is x; paths are in inertial axes that coincide with the hull
axes at t = 0.
"""

from __future__ import annotations

import argparse
import io
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kirchhoff.errors import InputError
from kirchhoff.actuators import Pulse, PulseTrain, RollRegulator
from kirchhoff.inertia import SpatialInertia
from kirchhoff.vehicle import InternalBody, Joint, Vehicle, underwater_screw
from kirchhoff.vehicle_sim import VehicleRun, simulate

__all__ = [
    "chapter6_actuators",
    "propulsion_run",
    "distance_per_turn",
    "predicted_distance_per_turn",
    "PathCase",
    "delta_paths",
    "gearing_sweep",
    "BemScrew",
    "bem_screw",
    "main",
]

#: Motor torque that spins the propeller up (N m) and for how long (s), section 6.4.
SPIN_TORQUE, SPIN_TIME = -2.0, 2.0


def chapter6_actuators(roll_gain: float | None = 20.0, steering: bool = False, torque: float = SPIN_TORQUE):
    """The motors of section 6.4: a propeller spin-up pulse, the roll regulator (None: off) and, with
    ``steering``, a pitch doublet at 10-12 s / 20-22 s and a yaw pulse at 30-32 s (1 N m, cf. fig. 6.5)."""
    acts = [Pulse("propeller", torque, 0.0, SPIN_TIME)]
    if roll_gain is not None:
        acts.append(RollRegulator("roll_rotor", roll_gain))
    if steering:
        acts += [PulseTrain("pitch_rotor", 1.0, 10.0, 2.0, start=10.0, count=2, alternate=True),
                 Pulse("yaw_rotor", 1.0, 30.0, 2.0)]
    return acts


def propulsion_run(vehicle: Vehicle, duration: float = 60.0, dt: float = 0.01, roll_gain: float | None = 20.0,
                   steering: bool = False, torque: float = SPIN_TORQUE) -> VehicleRun:
    """The vehicle started at rest, driven by :func:`chapter6_actuators`; no external force."""
    return simulate(vehicle, chapter6_actuators(roll_gain, steering, torque), duration=duration, dt=dt,
                    output_every=max(1, int(round(0.1 / dt))))


def distance_per_turn(run: VehicleRun, t_from: float | None = None) -> tuple[float, float]:
    """(|displacement|, displacement along the hull's initial x) of the centre of mass, m, per turn of the
    propeller relative to the hull, measured from ``t_from`` (default: half-way) to the end."""
    t0 = run.times[-1] / 2 if t_from is None else t_from
    i = int(np.searchsorted(run.times, t0))
    k = run.joint("propeller")
    turns = abs(run.q[-1, k] - run.q[i, k]) / (2 * np.pi)
    d = run.com[-1] - run.com[i]
    return float(np.linalg.norm(d) / turns), float(d[0] / turns)


def predicted_distance_per_turn(vehicle: Vehicle) -> np.ndarray:
    """Hull displacement per propeller turn (m, hull axes) from the momentum balance, for a hull that does not rotate.

    With zero total impulse and omega = 0 the linear rows of ``G xi = 0`` give
    ``M_tot v + c qdot = 0`` with ``c = G_Oq[3:, propeller]`` (= ``D_shell^T a``
    for a shell spinning about a through O): ``v = -M_tot^-1 c qdot``. Exact
    whenever the angular rows are balanced with omega = 0 (docs/chapter6.md).
    """
    G = vehicle.mass_matrix(np.zeros(vehicle.n_joints))
    k = 6 + vehicle.index("propeller")
    return -2 * np.pi * np.linalg.solve(G[3:6, 3:6], G[3:6, k])


@dataclass(frozen=True)
class PathCase:
    """One centre-of-mass path: the reading of the matrices, delta (kg m), roll regulator on/off, steering."""

    reading: str
    delta: float
    roll_regulated: bool
    steering: bool
    com: np.ndarray
    per_turn: float
    lateral_max: float
    impulse_drift: float
    energy_error: float


def delta_paths(duration: float = 60.0, dt: float = 0.01, deltas=(0.8, 0.0, -0.8)) -> list[PathCase]:
    """Figure 6.6 for both readings: (regulated roll + steering) and (hull free to roll, no steering)."""
    out = []
    for reading in ("consistent", "as_printed"):
        for regulated, steering in ((True, True), (False, False)):
            for delta in deltas:
                run = propulsion_run(underwater_screw(delta=delta, reading=reading), duration, dt,
                                     roll_gain=20.0 if regulated else None, steering=steering)
                out.append(PathCase(reading, delta, regulated, steering, run.com, distance_per_turn(run)[0],
                                    float(np.abs(run.com[:, 1:]).max()), run.impulse_drift(),
                                    run.energy_balance_error()))
    return out


def gearing_sweep(duration: float = 30.0, dt: float = 0.01, values=None) -> list[dict]:
    """Distance per turn (simulated and predicted) when D1, D3 or delta changes, for each reading (section 6.5)."""
    values = values or {"D1": (0.5, 1.0, 2.0), "D3": (0.45, 0.9, 1.8), "delta": (-0.8, 0.0, 0.8)}
    base = {"D1": 1.0, "D3": 0.9, "delta": 0.8}
    rows = []
    for reading in ("consistent", "as_printed", "as_printed_rotating"):
        for name, vals in values.items():
            for val in vals:
                params = dict(base, **{name: val})
                v = underwater_screw(reading=reading, **params)
                run = propulsion_run(v, duration, dt)
                total, forward = distance_per_turn(run)
                spin = np.sign(run.q[-1, run.joint("propeller")])  # prediction per turn in the sense it spins
                pred = spin * predicted_distance_per_turn(v)
                rows.append({"reading": reading, "parameter": name, "value": val, "per_turn": total,
                             "forward_per_turn": forward, "predicted": float(np.linalg.norm(pred)),
                             "predicted_forward": float(pred[0]), "varying_G": bool(v.varying_joints())})
    return rows


@dataclass(frozen=True)
class BemScrew:
    """The BEM-driven screw: the shell's tensor, its symmetry projection and the run it gives."""

    raw: SpatialInertia
    tensor: SpatialInertia
    projection_residual: float
    D_axial: float
    D_transverse: float
    delta: float
    vehicle: Vehicle
    run: VehicleRun
    per_turn: float
    forward_per_turn: float
    predicted_forward_per_turn: float
    panels: int
    volume: float


def bem_screw(k: int = 3, twist_deg: float = 180.0, panels: int = 1500, rho: float = 1025.0,
              duration: float = 40.0, dt: float = 0.01, torque: float | None = None) -> BemScrew:
    """A chiral screw shell (length 2 m, radius 0.3 m) through the BEM, driving a neutrally buoyant vehicle.

    The shell tensor (about its centre) is projected on C_k about x
    (kirchhoff.symmetry) and carried by a massless propeller shell as in
    section 6.2. The hull inside has the displaced mass rho V minus three
    rotors of 5 % each, with the inertia of a uniform spheroid of the same
    length and radius; each rotor is a 5 % disc of radius 0.3 m (J = m_r r^2 / 2
    about every axis, isotropic as in section 6.3). ``torque`` (N m) of the
    spin-up pulse defaults to -0.05 m r^2.
    """
    import bem
    import hulls
    from kirchhoff.symmetry import SymmetryGroup

    hull = hulls.generate("screw_shell", k=k, twist_deg=twist_deg, panels=panels)
    result = bem.added_mass(hull, rho=rho, point=(0.0, 0.0, 0.0))
    group = SymmetryGroup.rotation((1.0, 0.0, 0.0), k)
    raw = result.tensor
    tensor = group.project(raw)
    residual = float(group.projection_residual(raw))
    D = tensor.D
    mass = rho * hull.volume
    a, r = 1.0, 0.3
    rotor_m = 0.05 * mass
    rotor_J = 0.05 * mass * r**2 / 2 * np.eye(3)  # a disc of radius r, 5 % of the mass
    hull_m = mass - 3 * rotor_m
    hull_I = np.diag([0.4 * hull_m * r**2, 0.2 * hull_m * (a**2 + r**2), 0.2 * hull_m * (a**2 + r**2)])
    bodies = [InternalBody("propeller", Joint("revolute", (1, 0, 0)), fluid=tensor)]
    for name, axis in (("roll_rotor", (1, 0, 0)), ("pitch_rotor", (0, 1, 0)), ("yaw_rotor", (0, 0, 1))):
        bodies.append(InternalBody(name, Joint("revolute", axis), SpatialInertia.rigid_body(rotor_m, (0, 0, 0), rotor_J)))
    vehicle = Vehicle(SpatialInertia.rigid_body(hull_m, (0, 0, 0), hull_I, label="hull"), None, tuple(bodies),
                      name=f"BEM screw k={k} twist={twist_deg:g} deg")
    tau = -0.05 * mass * r**2 if torque is None else torque
    run = simulate(vehicle, [Pulse("propeller", tau, 0.0, SPIN_TIME), RollRegulator("roll_rotor", 0.5 * mass * r**2)],
                   duration=duration, dt=dt, output_every=max(1, int(round(0.1 / dt))))
    total, forward = distance_per_turn(run)
    pred = np.sign(run.q[-1, 0]) * predicted_distance_per_turn(vehicle)
    return BemScrew(raw, tensor, residual, float(D[0, 0]), float(0.5 * (D[1, 1] + D[2, 2])),
                    float(0.5 * (D[2, 1] - D[1, 2])), vehicle, run, total, forward, float(pred[0]),
                    int(result.panels), float(hull.volume))


# ---------------------------------------------------------------------------
# Output


def _delta(t: SpatialInertia) -> float:
    """delta about x: the axial component of the antisymmetric part of D, eq. 2.35."""
    return float(0.5 * (t.D[2, 1] - t.D[1, 2]))


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    line = lambda r: "  ".join(str(x).rjust(w) for x, w in zip(r, widths))  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])


def _paths_png(cases: list[PathCase]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    for i, reading in enumerate(("consistent", "as_printed")):
        for j, regulated in enumerate((True, False)):
            ax = axes[i, j]
            for c in cases:
                if c.reading == reading and c.roll_regulated == regulated:
                    line, = ax.plot(c.com[:, 0], c.com[:, 1], label=f"delta = {c.delta:g}: y")
                    ax.plot(c.com[:, 0], c.com[:, 2], "--", color=line.get_color(), label=f"delta = {c.delta:g}: z")
            ax.set_title(f"{reading.replace('_', ' ')}; " + ("roll regulated, steering" if regulated
                                                           else "hull free to roll, no steering"))
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (solid), z (dashed) (m)")
            ax.legend(fontsize=7)
    fig.suptitle("Centre-of-mass path of the underwater screw (cf. figure 6.6)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _gearing_png(rows: list[dict]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, reading in zip(axes, ("consistent", "as_printed", "as_printed_rotating")):
        for name, marker in (("D1", "o"), ("D3", "s"), ("delta", "^")):
            sel = [r for r in rows if r["reading"] == reading and r["parameter"] == name]
            ax.plot([r["value"] for r in sel], [r["forward_per_turn"] for r in sel], marker, ls="-", label=name)
        ax.set_title(reading.replace("_", " "))
        ax.set_xlabel("value of the varied entry (kg m)")
        ax.set_ylabel("forward distance per turn (m)")
        ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


#: The PNGs the study writes into its --out folder.
OUTPUTS = ("screw_paths_delta.png", "screw_gearing.png")


def _check_arguments(args) -> None:
    """Every argument checked before the first run (the study takes minutes): raises ValueError with the fix.

    Sets ``args.panels`` to its default (1500) when not given.
    """
    from hulls.mesh import MeshError
    from pipelines.io import check_output_path

    if not args.out.is_dir():
        what = "is a file, not a folder" if args.out.exists() else "does not exist"
        raise InputError(f"--out {args.out} {what}; give an existing folder for the PNGs (create it first).")
    for name in OUTPUTS:
        check_output_path(args.out / name)
    if args.no_bem:
        if args.panels is not None:
            raise InputError(f"--panels {args.panels} sets the BEM screw shell of part 4, which --no-bem skips; "
                             "give one of them, not both.")
        return
    if args.panels is None:
        args.panels = 1500
    import hulls

    try:  # the generator's own check (at least 40 panels), on the mesh part 4 will solve
        hulls.generate("screw_shell", k=3, twist_deg=180.0, panels=args.panels)
    except MeshError as exc:
        raise InputError(f"--panels {args.panels}: {exc}") from None


def main(argv=None) -> int:
    from pipelines.io import write_atomic

    p = argparse.ArgumentParser(prog="python -m pipelines.screw_study", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("."), metavar="FOLDER", help="folder for the PNGs (must exist)")
    p.add_argument("--quick", action="store_true", help="short runs (dt 0.02 s, 20-30 s simulated): a smoke test")
    p.add_argument("--panels", type=int, default=None, metavar="N",
                   help="panels of the BEM screw shell, at least 40 (default 1500); not with --no-bem")
    p.add_argument("--no-bem", action="store_true", help="skip part 4 (the BEM-computed screw shell)")
    args = p.parse_args(argv)
    try:
        _check_arguments(args)
    except ValueError as exc:
        print(f"screw_study: error: {exc}", file=sys.stderr)
        return 2
    dt = 0.02 if args.quick else 0.01
    long, short = (30.0, 16.0) if args.quick else (60.0, 30.0)

    print("1. Self-propulsion, zero external force (consistent reading, delta = 0.8, D1 = 1, D3 = 0.9)")
    v = underwater_screw()
    run = propulsion_run(v, long, dt)
    total, forward = distance_per_turn(run)
    pred = np.sign(run.q[-1, 0]) * predicted_distance_per_turn(v)
    print(_table([[f"{run.com[-1, 0]:.4f}", f"{forward:.5f}", f"{pred[0]:.5f}", f"{run.impulse_drift():.2e}",
                   f"{run.energy_balance_error():.2e}", f"{run.motor_work[-1]:.4f}",
                   f"{run.times[-1] / run.wall_time:.1f}"]],
                 ["x_end (m)", "per turn (m)", "2pi D3/M_tot (m)", "impulse drift", "|T-T0-W| (J)", "work (J)",
                  "sim s / wall s"]))

    print("\n2. Centre-of-mass path vs delta (figure 6.6)")
    cases = delta_paths(long, dt)
    print(_table([[c.reading, f"{c.delta:+.1f}", "on" if c.roll_regulated else "off", "yes" if c.steering else "no",
                   f"{c.com[-1, 0]:.3f}", f"{c.lateral_max:.3e}", f"{c.per_turn:.5f}", f"{c.impulse_drift:.1e}"]
                  for c in cases],
                 ["reading", "delta", "roll reg", "steer", "x_end (m)", "max |y|,|z| (m)", "|d|/turn (m)", "impulse drift"]))
    write_atomic(args.out / OUTPUTS[0], _paths_png(cases))

    print("\n3. Distance per propeller turn vs D1, D3, delta (section 6.5; roll regulated, no steering)")
    rows = gearing_sweep(short, dt)
    print(_table([[r["reading"], r["parameter"], f"{r['value']:+.2f}", f"{r['forward_per_turn']:.5f}",
                   f"{r['predicted_forward']:.5f}", f"{r['per_turn']:.5f}", "yes" if r["varying_G"] else "no"]
                  for r in rows],
                 ["reading", "entry", "value", "forward/turn (m)", "predicted (m)", "|d|/turn (m)", "G(q) varies"]))
    write_atomic(args.out / OUTPUTS[1], _gearing_png(rows))

    if not args.no_bem:
        print(f"\n4. A chiral screw shell through the BEM ({args.panels} panels), k = 3, twist 180 deg, rho = 1025")
        out = []
        for twist in (180.0, -180.0):
            b = bem_screw(twist_deg=twist, panels=args.panels, duration=short if args.quick else 40.0, dt=dt)
            out.append([f"{twist:+.0f}", str(b.panels), f"{b.D_axial:+.4f}", f"{b.D_transverse:+.4f}",
                        f"{b.delta:+.2e}", f"{b.projection_residual:.1e}", f"{b.forward_per_turn:+.5f}",
                        f"{b.predicted_forward_per_turn:+.5f}", f"{b.run.impulse_drift():.1e}",
                        f"{_delta(b.tensor.about((0.5, 0.0, 0.0))):+.2f}"])
        print(_table(out, ["twist (deg)", "panels", "D_axial (kg m)", "D_transverse", "delta", "proj. resid.",
                           "forward/turn (m)", "predicted (m)", "impulse drift", "delta about x=0.5 m"]))
        print("delta is zero about the centre (the shell's half-turn symmetries about y and z force it, D_k);\n"
              "about a point s on the axis it is -s M_t (eq. 2.17), without changing the motion.")
    print(f"\nwrote {args.out / OUTPUTS[0]} and {args.out / OUTPUTS[1]}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
