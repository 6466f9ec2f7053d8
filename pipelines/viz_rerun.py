"""Rerun recordings (.rrd) of a solved hull's flow and of a simulated motion.

Two recordings, each written atomically to an ``.rrd`` file (open it with ``rerun FILE``), each
with its layout (a rerun blueprint: the views below, the side panels collapsed), and every mesh
with unit vertex normals (smooth shading):

* `record_added_mass` (the flow of a solved hull, all static, body frame, m):

  - ``hull/phi/<mode>`` for mode in omega_x, omega_y, omega_z, v_x, v_y, v_z: the hull mesh
    coloured by the unit potential phi_i (m^2 per rad/s, m per m/s), each face one colour
    (vertices duplicated per face: 3 N vertices), diverging colormap symmetric about 0;
    ``hull/phi/<mode>/range`` is a text with the value range and the units. Layout: a row of six
    small 3-D views, each titled with its mode, range and unit.
  - ``motion/pressure``: the hull coloured by ``p - p_inf`` (Pa) of the steady motion Omega
    (`bem.field.surface_pressure`) on a diverging scale with 0 at its centre and each side
    stretched on its own (min .. 0 .. max); ``motion/pressure/range`` the range in Pa, and
    ``motion/pressure/legend`` (``/ticks``) a colour bar in the scene with labelled ticks in Pa;
  - ``motion/velocity``: Arrows3D of the fluid velocity grad phi (m/s, absolute: the disturbance
    of the fluid at rest at infinity) at the points of a grid in the plane through the hull
    centre spanned by the direction of v and the hull's longest perpendicular axis that lie near
    the hull (outside it, within a quarter hull size or 4 panel radii of a panel centroid);
    scaled so the fastest is 2.5 grid steps long (factor in ``motion/velocity/scale``).
  - ``motion/streamlines``: the flow relative to the body, ``grad phi - (v + omega x r)``,
    integrated by RK4 from the seeds ``motion/seeds`` on a disc (an ellipse for a non-round
    section) upstream of the hull, perpendicular to v, 1.25 times the hull's half-extents, so that
    the lines pass around and close to the body; a line stops within one panel radius of the hull
    or half a hull size behind it. Logged as 2-point LineStrips3D segments, each coloured by the
    relative speed (viridis), with its colour bar ``motion/streamlines/legend``. Only for a motion
    with a translation (v != 0).
  - ``motion/boundary/<k>_<name>`` (a solve beside planes, `bem.boundaries`): each plane as a
    see-through square of 3 hull sizes (sand: seabed, grey: wall, blue: surface) with a grid
    (``/grid``) and its description (``/label``); the flow field and streamlines then include the
    hull's images, and arrows and streamlines stay on the fluid side.
  - ``info``: a markdown text with the tensor, rho, point, motion and the colour ranges.
    Layout: one large 3-D view of ``motion`` titled with the motion in words (``surge 1 m/s``)
    and the pressure range, beside ``info``, above the row of potentials.

* `record_simulation` (a motion, timeline ``time`` in s, inertial frame, m):

  - ``world/vehicle``: Transform3D (hull coordinates -> inertial) per output time: rotation R and
    translation ``b - R O`` of the pose (R, b) of the reference point O, so that everything below,
    in hull coordinates, sits where the vehicle puts it; ``world/vehicle/hull`` the hull mesh (if
    given; see-through, so the bodies inside show), ``world/vehicle/axes`` the body axes at O;
  - ``world/vehicle/bodies/<name>`` for every internal body (children of the hull, so they move
    with it; hull coordinates): a static Transform3D to the joint point (revolute) or to the body's
    centre at q = 0 (prismatic, locked); ``.../<name>/joint`` the joint motion per output time, a
    rotation by the joint angle q about the joint axis (revolute; the angle wrapped to (-pi, pi],
    float32 as rerun stores it) or a translation q * axis (prismatic), with the exact joint
    coordinate alongside as the float64 value ``joint_q`` (rad or m); ``.../<name>/joint/shape``
    what turns or slides: a rotor as a disc of alternating sectors with its rim and a marked spoke
    (radius sqrt(2) x its radius of gyration: the uniform disc of the same inertia), a massless
    propeller shell as a ring with three spokes, a sliding mass as a box, a locked body as a sphere
    (or ``.../<name>/joint/mesh``, the body's own mesh, see-through, when given); ``.../<name>/axis``
    the joint axis (revolute) and ``.../<name>/rail`` the range of travel (prismatic), both fixed
    in the hull; ``.../<name>/label`` the body's name, placed above the hull in a place of its own
    (bodies at one point do not share a label) with a leader line (``<name>`` is the body's name
    escaped as an entity path part);
  - ``world/trajectory``: the path of the body origin O, ``world/com`` the centre of mass (if known);
  - the series of `series_groups`: ``series/v/{x,y,z}`` (m/s), ``series/omega/{x,y,z}`` (rad/s),
    ``series/attitude/{roll,pitch,yaw}`` (rad), for a vehicle with internal actuators
    ``series/joints/<name>/{q,qdot,torque}`` (rad/m, rad/s/m/s, N m/N by joint kind),
    ``series/energy`` and ``series/motor_work`` (J, and ``series/external_work`` if nonzero),
    ``series/impulse_drift/{L,P}`` (log10 of |I(t) - I(0)| in kg m^2/s, kg m/s, where positive);
    and ``series/impulse/{Lx,Ly,Lz,Px,Py,Pz}`` (kg m^2/s, kg m/s, inertial).
    Layout: a 3-D view of ``world`` tracking the vehicle, beside one plot per group (one unit
    each) holding only its informative series (`informative`); the others are recorded, not shown.

The viewer is started only on request (``spawn=True``) and only if a display is available.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import dataclasses
import logging
import os
import subprocess
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipelines.io import write_atomic

__all__ = [
    "VizError",
    "SolvedHull",
    "SimulationData",
    "BodyDrawing",
    "body_mesh_arrays",
    "record_added_mass",
    "record_simulation",
    "flow_field",
    "flow_recording_bytes",
    "simulation_recording_bytes",
    "streamlines",
    "spawn_viewer",
    "display_available",
    "MODE_NAMES",
    "NOISE_FRACTION",
    "SeriesGroup",
    "attitude_angles",
    "informative",
    "motion_title",
    "series_groups",
]

log = logging.getLogger(__name__)

#: The six modes in the thesis order Omega = (omega, v).
MODE_NAMES = ("omega_x", "omega_y", "omega_z", "v_x", "v_y", "v_z")
_MODE_UNITS = ("m^2 per rad/s",) * 3 + ("m per m/s",) * 3
_MODE_SHORT = ("ω_x", "ω_y", "ω_z", "v_x", "v_y", "v_z")
_MODE_SHORT_UNITS = ("m²/(rad/s)",) * 3 + ("m/(m/s)",) * 3
APPLICATION_ID = "kirchhoff-bem"


class VizError(KbemError, ValueError):
    """Input that cannot be visualised; the message says why and what to do."""


# ----------------------------------------------------------------------------- input types


@dataclass(frozen=True)
class SolvedHull:
    """A hull with its six unit surface potentials, as needed for the flow recording.

    vertices (n, 3) m and faces (N, 3) int (counter-clockwise seen from the fluid), body axes;
    potentials (N, 6) phi_i at the panel centroids (seed order omega_x..z, v_x..z);
    point (3,) the reference point O of the rotation modes, m; rho kg/m^3;
    matrix (6, 6) the fluid tensor (seed order) or None;
    boundary: the `bem.boundaries.Boundary` (planes and images) the potentials were solved beside,
    or None (unbounded fluid).
    """

    vertices: np.ndarray
    faces: np.ndarray
    potentials: np.ndarray
    point: np.ndarray
    rho: float
    matrix: np.ndarray | None = None
    boundary: object | None = None

    def __post_init__(self):
        v = np.ascontiguousarray(self.vertices, dtype=float)
        f = np.ascontiguousarray(self.faces)
        p = np.ascontiguousarray(self.potentials, dtype=float)
        if v.ndim != 2 or v.shape[1] != 3:
            raise VizError(f"Expected vertices of shape (n, 3), got {v.shape}.")
        if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
            raise VizError(f"Expected integer faces of shape (N, 3), got {f.dtype} {f.shape}.")
        if p.shape != (f.shape[0], 6):
            raise VizError(f"Expected potentials of shape ({f.shape[0]}, 6), one column per mode, got {p.shape}; "
                           "the solution does not belong to this mesh.")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f.astype(np.int64))
        object.__setattr__(self, "potentials", p)
        object.__setattr__(self, "point", np.asarray(self.point, dtype=float).reshape(3))
        object.__setattr__(self, "rho", float(self.rho))
        if self.matrix is not None:
            object.__setattr__(self, "matrix", np.asarray(self.matrix, dtype=float).reshape(6, 6))

    @classmethod
    def from_result(cls, result, hull, boundary=None) -> SolvedHull:
        """From a `bem.AddedMassResult` and the Hull (or (vertices, faces)) it was solved on (beside
        ``boundary``, a `bem.boundaries.Boundary`, if the solve had one)."""
        vertices, faces = _mesh_of(hull)
        return cls(vertices, faces, result.potentials, result.point, result.rho, getattr(result, "matrix", None),
                   boundary)

    @classmethod
    def from_arrays(cls, arrays) -> SolvedHull:
        """From the arrays of a ``kbem added-mass --npz`` file (keys vertices, faces, potentials, point, rho, matrix,
        and the ``boundary_*`` arrays of `bem.boundaries.Boundary.as_arrays` for a bounded solve)."""
        from bem.boundaries import Boundary

        missing = [k for k in ("vertices", "faces", "potentials") if k not in arrays]
        if missing:
            raise VizError(f"Not a solved-hull file: it lacks {', '.join(missing)}. Write one with "
                           "`kbem added-mass ... --npz OUT.npz`.")
        point = arrays["point"] if "point" in arrays else np.zeros(3)
        rho = float(arrays["rho"]) if "rho" in arrays else 1025.0
        matrix = arrays["matrix"] if "matrix" in arrays else None
        return cls(arrays["vertices"], arrays["faces"], arrays["potentials"], point, rho, matrix,
                   Boundary.from_arrays(arrays))


@dataclass(frozen=True)
class BodyDrawing:
    """How one internal body of a vehicle is drawn: its joint and its size (hull coordinates, q = 0, m).

    name: the body and its joint (the column of q named so holds its joint coordinate);
    kind: "revolute" (q in rad), "prismatic" (q in m) or "locked" (no coordinate);
    axis (3,) unit joint axis, hull axes; point (3,) a point on the axis, m (revolute joints);
    center (3,) the body's centre at q = 0, m; mass kg (0 for a massless propeller shell);
    radius m, the radius of gyration about the axis (0 for a point mass);
    vertices (n, 3) m / faces (m, 3) the body's own mesh at q = 0 in hull coordinates, or None.
    """

    name: str
    kind: str
    axis: np.ndarray
    point: np.ndarray
    center: np.ndarray
    mass: float = 0.0
    radius: float = 0.0
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None

    def __post_init__(self):
        if self.kind not in ("revolute", "prismatic", "locked"):
            raise VizError(f"Body {self.name!r}: unknown joint type {self.kind!r}; expected revolute, prismatic "
                           "or locked.")
        for name in ("axis", "point", "center"):
            a = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise VizError(f"Body {self.name!r}: expected `{name}` to be 3 finite numbers (hull axes), got "
                               f"{getattr(self, name)!r}.")
            object.__setattr__(self, name, a)
        n = np.linalg.norm(self.axis)
        if n < 1e-12:
            raise VizError(f"Body {self.name!r}: the joint axis is the zero vector.")
        object.__setattr__(self, "axis", self.axis / n)
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "radius", float(self.radius))
        if (self.vertices is None) != (self.faces is None):
            raise VizError(f"Body {self.name!r}: give both mesh vertices and faces, or neither.")
        if self.vertices is not None:
            v, f = _mesh_of((self.vertices, self.faces))
            object.__setattr__(self, "vertices", v)
            object.__setattr__(self, "faces", f)

    @property
    def origin(self) -> np.ndarray:
        """Origin of the body's joint frame in hull coordinates: the joint point (revolute) or the centre."""
        return self.point if self.kind == "revolute" else self.center


def _bodies_of(get) -> tuple:
    """BodyDrawings from the ``body_*`` arrays of a run (``get(key)`` -> array or None); () if absent."""
    names = get("body_names")
    if names is None:
        return ()
    names = [str(x) for x in np.asarray(names).reshape(-1).tolist()]
    k = len(names)
    kinds = get("body_kinds")
    kinds = ["revolute"] * k if kinds is None else [str(x) for x in np.asarray(kinds).reshape(-1).tolist()]

    def vecs(key, default):
        a = get(key)
        return np.tile(default, (k, 1)) if a is None else np.asarray(a, dtype=float).reshape(-1, 3)

    def scalars(key):
        a = get(key)
        return np.zeros(k) if a is None else np.asarray(a, dtype=float).reshape(-1)

    axes, points = vecs("body_axes", [1.0, 0.0, 0.0]), vecs("body_points", [0.0, 0.0, 0.0])
    centers = get("body_centers")
    centers = points if centers is None else np.asarray(centers, dtype=float).reshape(-1, 3)
    masses, radii = scalars("body_masses"), scalars("body_radii")
    if not (len(kinds) == len(axes) == len(points) == len(centers) == len(masses) == len(radii) == k):
        raise VizError(f"The body_* arrays of this run disagree in length ({k} body names); the file is damaged. "
                       "Write it again with `kbem simulate ... --out run.npz`.")
    meshes = _unpack_body_meshes(get, k)
    return tuple(BodyDrawing(n, kind, a, p, c, m, r, *mesh)
                 for n, kind, a, p, c, m, r, mesh in zip(names, kinds, axes, points, centers, masses, radii, meshes))


def body_mesh_arrays(body_names, body_meshes) -> dict:
    """The bodies' own meshes as NPZ arrays (read back by `SimulationData.from_arrays`).

    body_names: every body of the run, in its order (``body_names``); body_meshes: {name: Hull or
    (vertices, faces)} at q = 0 in hull coordinates, m. Returns ``body_mesh_vertices`` (V, 3) m and
    ``body_mesh_faces`` (F, 3), the meshes one after the other (faces index their own body's
    vertices), and ``body_mesh_counts`` (k, 2): the vertex and face count of each body (0, 0 for a
    body drawn as a generic shape). {} when no body has a mesh.
    """
    names = [str(n) for n in body_names]
    unknown = sorted(set(body_meshes or ()) - set(names))
    if unknown:
        raise VizError(f"Meshes given for {', '.join(unknown)}, which the run has no body of; its bodies are "
                       f"{', '.join(names) or 'none'}.")
    if not body_meshes:
        return {}
    verts, faces, counts = [np.zeros((0, 3))], [np.zeros((0, 3), dtype=np.int64)], []
    for name in names:
        if name in body_meshes:
            v, f = _mesh_of(body_meshes[name])
            verts.append(v)
            faces.append(np.asarray(f, dtype=np.int64))
            counts.append((len(v), len(f)))
        else:
            counts.append((0, 0))
    return {"body_mesh_vertices": np.concatenate(verts), "body_mesh_faces": np.concatenate(faces),
            "body_mesh_counts": np.array(counts, dtype=np.int64).reshape(-1, 2)}


def _unpack_body_meshes(get, k) -> list:
    """[(vertices, faces) or (None, None)] per body from the ``body_mesh_*`` arrays; all None if absent."""
    counts = get("body_mesh_counts")
    if counts is None:
        return [(None, None)] * k
    counts = np.asarray(counts, dtype=np.int64).reshape(-1, 2)
    verts, faces = get("body_mesh_vertices"), get("body_mesh_faces")
    if verts is None or faces is None or len(counts) != k or counts.sum(axis=0).tolist() != [len(verts), len(faces)]:
        raise VizError(f"The body_mesh_* arrays of this run do not match its {k} bodies; the file is damaged. "
                       "Write it again with `kbem simulate ... --out run.npz`.")
    starts = np.cumsum(counts, axis=0) - counts
    return [(None, None) if nv == 0 else (verts[v0:v0 + nv], faces[f0:f0 + nf])
            for (nv, nf), (v0, f0) in zip(counts, starts)]


@dataclass(frozen=True)
class SimulationData:
    """A simulated motion, as needed for the motion recording and the plots.

    times (n,) s; poses (n, 4, 4) body -> inertial; velocities (n, 6) Omega = (omega rad/s, v m/s)
    in body axes; energy (n,) J; impulse (n, 6) inertial impulse or None; joint_names, q, qdot,
    torques ((n, k) each) for internal actuators or None; com (n, 3) m or None;
    vertices/faces of the hull or None; bodies: the internal bodies to draw (`BodyDrawing`, each
    movable one with its column of q named after it), () to draw none; point (3,) the point O whose
    position the poses give, m, hull coordinates (the vehicle's reference point; default the origin):
    the hull mesh and the bodies, in hull coordinates, are drawn at ``R (x - O) + b``;
    motor_work, external_work (n,) J, the work of the motors and of external forces since t = 0, or None.
    """

    times: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray
    energy: np.ndarray
    impulse: np.ndarray | None = None
    joint_names: tuple = ()
    q: np.ndarray | None = None
    qdot: np.ndarray | None = None
    torques: np.ndarray | None = None
    com: np.ndarray | None = None
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    bodies: tuple = ()
    point: np.ndarray | None = None
    motor_work: np.ndarray | None = None
    external_work: np.ndarray | None = None

    def __post_init__(self):
        o = np.zeros(3) if self.point is None else np.asarray(self.point, dtype=float).reshape(-1)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise VizError(f"Expected the reference point O to be 3 finite numbers (m, hull coordinates), got "
                           f"{self.point!r}.")
        object.__setattr__(self, "point", o)
        t = np.asarray(self.times, dtype=float).reshape(-1)
        n = t.size
        if n < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
            raise VizError("The simulation times must be a non-empty, finite, non-decreasing array (s).")
        for name, shape in (("poses", (n, 4, 4)), ("velocities", (n, 6)), ("energy", (n,)),
                            ("impulse", (n, 6)), ("com", (n, 3)), ("motor_work", (n,)), ("external_work", (n,))):
            a = getattr(self, name)
            if a is None:
                continue
            a = np.asarray(a, dtype=float)
            if a.shape != shape:
                raise VizError(f"Expected simulation `{name}` of shape {shape} (one row per time), got {a.shape}.")
            object.__setattr__(self, name, a)
        object.__setattr__(self, "times", t)
        names = tuple(str(x) for x in (self.joint_names if self.joint_names is not None else ()))
        object.__setattr__(self, "joint_names", names)
        for name in ("q", "qdot", "torques"):
            a = getattr(self, name)
            if a is None:
                continue
            a = np.asarray(a, dtype=float)
            if a.ndim == 1:
                a = a[:, None]
            if a.shape[0] != n or (names and a.shape[1] != len(names)):
                raise VizError(f"Expected `{name}` of shape ({n}, {len(names)}), one column per joint, got {a.shape}.")
            object.__setattr__(self, name, a if a.shape[1] else None)
        if (self.vertices is None) != (self.faces is None):
            raise VizError("Give both hull vertices and faces, or neither.")
        bodies = tuple(self.bodies or ())
        for b in bodies:
            if not isinstance(b, BodyDrawing):
                raise VizError(f"Expected the bodies to be BodyDrawing objects, got {type(b).__name__}.")
            if b.kind != "locked" and (self.q is None or b.name not in names[:self.q.shape[1]]):
                raise VizError(f"Body {b.name!r} is on a {b.kind} joint but the run has no joint coordinate named so "
                               f"(joints: {', '.join(names) or 'none'}); the bodies do not belong to this run.")
        object.__setattr__(self, "bodies", bodies)

    @property
    def n_joints(self) -> int:
        for a in (self.q, self.torques, self.qdot):
            if a is not None:
                return a.shape[1]
        return 0

    def joint_label(self, k: int) -> str:
        return self.joint_names[k] if k < len(self.joint_names) else f"joint{k}"

    @classmethod
    def from_result(cls, result, hull=None, body_meshes=None) -> SimulationData:
        """From a `kirchhoff.integrators.Trajectory`, a `kirchhoff.vehicle_sim.VehicleRun`, or a mapping of arrays.

        hull: the hull's Hull or (vertices, faces); body_meshes: {body name: Hull or (vertices, faces)},
        each body's own mesh at q = 0 in hull coordinates (m), drawn instead of its disc or box.
        """
        if isinstance(result, SimulationData):
            data = result
        elif hasattr(result, "keys"):
            data = cls.from_arrays(result)
        else:
            data = cls.from_arrays({k: getattr(result, k) for k in _SIM_ATTRS if hasattr(result, k)})
        if hull is not None:
            v, f = _mesh_of(hull)
            data = dataclasses.replace(data, vertices=v, faces=f)
        if body_meshes:
            known = {b.name for b in data.bodies}
            unknown = sorted(set(body_meshes) - known)
            if unknown:
                raise VizError(f"Meshes given for {', '.join(unknown)}, which the run has no body of; its bodies are "
                               f"{', '.join(sorted(known)) or 'none'}.")
            bodies = tuple(dataclasses.replace(b, vertices=_mesh_of(body_meshes[b.name])[0],
                                               faces=_mesh_of(body_meshes[b.name])[1])
                           if b.name in body_meshes else b for b in data.bodies)
            data = dataclasses.replace(data, bodies=bodies)
        return data

    @classmethod
    def from_arrays(cls, a) -> SimulationData:
        """From NPZ-style arrays (``kbem simulate --out``): times, poses, velocities or Omega, energy, ..."""
        missing = [k for k in ("times", "poses") if k not in a]
        vel = "velocities" if "velocities" in a else ("Omega" if "Omega" in a else None)
        if missing or vel is None or "energy" not in a:
            lacks = missing + ([] if vel else ["velocities (or Omega)"]) + ([] if "energy" in a else ["energy"])
            raise VizError(f"Not a simulation file: it lacks {', '.join(lacks)}. Write one with "
                           "`kbem simulate ... --out run.npz`.")
        impulse = a["inertial_impulse"] if "inertial_impulse" in a else (a["impulse"] if "impulse" in a else None)
        names = tuple(np.asarray(a["joint_names"]).reshape(-1).tolist()) if "joint_names" in a else ()
        verts = next((a[k] for k in ("hull_vertices", "vertices") if k in a), None)
        faces = next((a[k] for k in ("hull_faces", "faces") if k in a), None)
        get = (lambda k: a[k] if k in a else None)
        return cls(a["times"], a["poses"], a[vel], a["energy"], impulse, names, get("q"), get("qdot"),
                   get("torques"), get("com"), verts, faces, _bodies_of(get), get("point"), get("motor_work"),
                   get("external_work"))


_SIM_ATTRS = ("times", "poses", "velocities", "Omega", "energy", "inertial_impulse", "impulse", "joint_names",
              "q", "qdot", "torques", "com", "body_names", "body_kinds", "body_axes", "body_points", "body_centers",
              "body_masses", "body_radii", "point", "motor_work", "external_work")


def _mesh_of(hull):
    if hasattr(hull, "vertices") and hasattr(hull, "faces"):
        return np.asarray(hull.vertices, dtype=float), np.asarray(hull.faces)
    try:
        v, f = hull
    except (TypeError, ValueError):
        raise VizError(f"Expected a Hull or a (vertices, faces) pair, got {type(hull).__name__}.") from None
    return np.asarray(v, dtype=float), np.asarray(f)


# ----------------------------------------------------------------------------- helpers

#: Names of the six components of Omega = (omega, v), body axes, and their units.
_MOTION_WORDS = (("roll", "rad/s"), ("pitch", "rad/s"), ("yaw", "rad/s"),
                 ("surge", "m/s"), ("sway", "m/s"), ("heave", "m/s"))


def motion_title(motion) -> str:
    """A motion Omega = (wx, wy, wz rad/s, vx, vy, vz m/s) in words: ``surge 1 m/s + yaw 0.2 rad/s``."""
    w = _motion(motion)
    return " + ".join(f"{word} {x:.4g} {unit}" for x, (word, unit) in zip(w, _MOTION_WORDS) if x != 0.0)


def _color_scale(values, cmap="coolwarm", scale="symmetric"):
    """The colour scale of ``values``: (lo, hi, to_rgba, norm); to_rgba maps values to (m, 4) floats.

    scale "symmetric": -max|v| .. max|v| (a sign-symmetric quantity such as a unit potential);
    "diverging": min .. max with 0 at the colormap's centre, each side stretched on its own, so a
    suction of -90 Pa is as blue as a stagnation of +500 Pa is red (falls back to "linear" when
    the values do not change sign); "linear": min .. max. norm maps values to 0 .. 1 along the colormap.
    """
    import matplotlib
    from matplotlib.colors import Normalize, TwoSlopeNorm

    vals = np.asarray(values, dtype=float)
    lo, hi = (float(vals.min()), float(vals.max())) if vals.size else (0.0, 1.0)
    if scale == "symmetric":
        hi = max(abs(lo), abs(hi)) or 1.0
        lo = -hi
        norm = Normalize(lo, hi)
    elif scale == "diverging" and lo < 0.0 < hi:
        norm = TwoSlopeNorm(0.0, lo, hi)
    else:
        if hi <= lo:
            hi = lo + 1.0
        norm = Normalize(lo, hi)
    colormap = matplotlib.colormaps[cmap]
    return lo, hi, (lambda x: colormap(norm(np.asarray(x, dtype=float)))), norm


def _colors(values, cmap="coolwarm", scale="symmetric"):
    """(m,) values -> (m, 3) uint8 colours and the (lo, hi) range of the colour scale (`_color_scale`)."""
    lo, hi, to_rgba, _ = _color_scale(values, cmap, scale)
    return _rgb8(to_rgba(values)), (lo, hi)


def _rgb8(rgba):
    return np.round(np.asarray(rgba)[..., :3] * 255).astype(np.uint8)


def _vertex_normals(vertices, faces, crease_deg=None):
    """Unit normals for smooth shading (pointing into the fluid for a counter-clockwise mesh).

    crease_deg None: (n, 3), one per vertex, the area-weighted mean of its faces' normals.
    Otherwise (N, 3, 3), one per face corner: the vertex normal, or the face's own normal where
    they differ by more than ``crease_deg`` (an edge drawn sharp, e.g. the rim of a box).
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # |cross| = 2 area
    normals = np.zeros_like(v)
    for k in range(3):
        np.add.at(normals, f[:, k], cross)
    normals /= np.maximum(np.linalg.norm(normals, axis=1), 1e-300)[:, None]
    if crease_deg is None:
        return normals
    face_n = cross / np.maximum(np.linalg.norm(cross, axis=1), 1e-300)[:, None]
    corner = normals[f]
    sharp = np.einsum("nkj,nj->nk", corner, face_n) < np.cos(np.radians(crease_deg))
    corner[sharp] = np.broadcast_to(face_n[:, None, :], corner.shape)[sharp]
    return corner


def _shaded_mesh(rr, vertices, faces, rgba):
    """Mesh3D of a hull or body in one colour ``rgba`` (alpha < 255: see-through), with vertex normals."""
    v = np.asarray(vertices, dtype=float)
    return rr.Mesh3D(vertex_positions=v, triangle_indices=np.asarray(faces, dtype=np.uint32),
                     vertex_normals=_vertex_normals(v, faces), albedo_factor=list(rgba))


def _face_colored_mesh(rr, vertices, faces, face_values, **color_args):
    """Mesh3D with one colour per face (each face gets its own three vertices, 3 N in all), smooth
    vertex normals (sharp across edges over 40 degrees), and the (lo, hi) of its colour scale."""
    tri = vertices[faces].reshape(-1, 3)
    colors, rng = _colors(face_values, **color_args)
    mesh = rr.Mesh3D(
        vertex_positions=tri,
        triangle_indices=np.arange(tri.shape[0], dtype=np.uint32).reshape(-1, 3),
        vertex_normals=_vertex_normals(vertices, faces, crease_deg=40.0).reshape(-1, 3),
        vertex_colors=np.repeat(colors, 3, axis=0),
    )
    return mesh, rng


def _log_color_bar(rr, rec, entity, base, up, side, length, scale, unit, title):
    """A colour bar in the 3-D scene: a strip from ``base`` along ``up`` (unit vector) of ``length`` m
    and width 0.12 length along ``side``, for the colour ``scale`` (lo, hi, to_rgba, norm) of
    `_color_scale`, each height at its colour (so a diverging scale has 0 at its middle), with
    labelled ticks (lo, 0 if inside, hi) and a title above. ``entity`` gets the strip,
    ``entity/ticks`` the labels."""
    lo, hi, to_rgba, norm = scale
    n = 48
    s = np.linspace(0.0, 1.0, n + 1)
    values = np.asarray(norm.inverse(s), dtype=float)
    width = 0.12 * length
    left = base + np.outer(s * length, up)
    right = left + width * side
    verts = np.concatenate([left, right])
    i = np.arange(n)
    faces = np.concatenate([np.stack([i, i + n + 1, i + 1], axis=1), np.stack([i + 1, i + n + 1, i + n + 2], axis=1)])
    colors = _rgb8(to_rgba(np.concatenate([values, values])))
    normal = np.cross(up, side)
    rec.log(entity, rr.Mesh3D(vertex_positions=verts, triangle_indices=faces.astype(np.uint32),
                              vertex_normals=np.tile(normal, (len(verts), 1)), vertex_colors=colors), static=True)
    ticks = [(lo, f"{lo:.4g} {unit}"), (hi, f"{hi:.4g} {unit}")]
    if lo < 0.0 < hi:
        ticks.append((0.0, f"0 {unit}"))
    pos = [base + float(norm(v)) * length * up + 1.6 * width * side for v, _ in ticks]
    pos.append(base + 1.12 * length * up)
    rec.log(f"{entity}/ticks", rr.Points3D(pos, radii=0.15 * width, colors=[[230, 230, 230]],
                                           labels=[t for _, t in ticks] + [title], show_labels=True), static=True)


def _new_recording(rr):
    return rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))


def _motion(motion) -> np.ndarray:
    if motion is None:
        return np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    w = np.asarray(motion, dtype=float).reshape(-1)
    if w.shape != (6,) or not np.all(np.isfinite(w)) or not np.any(w):
        raise VizError(f"The motion must be six finite numbers, not all zero: wx, wy, wz (rad/s), vx, vy, vz (m/s); "
                       f"got {motion!r}.")
    return w


def _plane_axes(vertices, v):
    """Two orthonormal in-plane directions: the direction of v (or the longest hull axis) and
    the longest hull extent perpendicular to it."""
    extent = np.ptp(vertices, axis=0)
    e1 = v / np.linalg.norm(v) if np.linalg.norm(v) > 0 else np.eye(3)[int(np.argmax(extent))]
    best = None
    for axis in np.argsort(-extent):
        c = np.eye(3)[axis] - np.eye(3)[axis] @ e1 * e1
        if np.linalg.norm(c) > 1e-6:
            best = c / np.linalg.norm(c)
            break
    return e1, best


def _inside(flow_unit, points):
    """True where points are inside the closed hull: the double layer of phi = 1 is -1 inside, 0 outside."""
    return flow_unit.potential(points) < -0.5


def flow_field(vertices, faces, phi, dphidn, boundary=None):
    """The `bem.field.FlowField` of a solved surface, or with ``boundary`` (a `bem.boundaries.Boundary`)
    the `bem.boundaries.BoundedFlowField` that adds the images' flow."""
    if boundary is None:
        from bem.field import FlowField

        return FlowField(vertices, faces, phi, dphidn)
    from bem.boundaries import BoundedFlowField

    return BoundedFlowField(vertices, faces, phi, dphidn, boundary)


def streamlines(vertices, faces, potentials, motion, seeds, *, steps=200, length=None, point=(0.0, 0.0, 0.0),
                boundary=None):
    """Streamlines of the flow relative to the body, ``u_rel = grad phi - (v + omega x r)`` (body frame).

    RK4 with ``steps`` fixed steps of ``dt = length / (steps |v|)`` (s) from each seed (S, 3), m; a
    line stops when it comes within one panel radius of a panel centroid (at the hull) or leaves the
    box of 4 hull sizes around the hull. ``length`` (m) defaults to 3 hull sizes. With ``boundary``
    (the `bem.boundaries.Boundary` the potentials were solved beside) the flow includes the images
    and a line also stops within one panel radius of a plane (a seed beyond a plane gives a line of
    one point). Returns a list of (k_i, 3) arrays (k_i >= 1 points each).
    """
    from scipy.spatial import cKDTree

    from bem.field import motion_potential, neumann_data

    w = _motion(motion)
    v = np.asarray(vertices, dtype=float)
    size = float(np.ptp(v, axis=0).max())
    speed = float(np.linalg.norm(w[3:])) or float(np.linalg.norm(w[:3]) * size) or 1.0
    length = 3.0 * size if length is None else float(length)
    dt = length / (steps * speed)
    o = np.asarray(point, dtype=float)
    nd = neumann_data(v, faces, o)
    flow = flow_field(v, faces, motion_potential(potentials, w), nd @ w, boundary)
    tree = cKDTree(flow.centroids)
    stop_distance = float(flow.panel_radius.max())
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))

    def clear(points):   # away from the hull, and from every plane
        ok = tree.query(points)[0] > stop_distance
        return ok if boundary is None else ok & boundary.in_fluid(points, stop_distance)

    def rel(x):
        return flow.velocity(x) - (w[3:] + np.cross(w[:3], x - o))

    x = np.array(seeds, dtype=float).reshape(-1, 3)
    lines = [[p.copy()] for p in x]
    active = np.ones(len(x), dtype=bool)
    active &= clear(x)
    for _ in range(steps):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        p = x[idx]
        k1 = rel(p)
        # an RK stage that would land at the hull ends the line there (no evaluation on the surface)
        stage = p + 0.5 * dt * k1
        ok = clear(stage)
        k2 = np.zeros_like(p)
        k3 = np.zeros_like(p)
        k4 = np.zeros_like(p)
        if ok.any():
            k2[ok] = rel(stage[ok])
            s3 = p + 0.5 * dt * k2
            ok &= clear(s3)
        if ok.any():
            k3[ok] = rel((p + 0.5 * dt * k2)[ok])
            s4 = p + dt * k3
            ok &= clear(s4)
        if ok.any():
            k4[ok] = rel((p + dt * k3)[ok])
        new = p + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        ok &= clear(new)
        ok &= np.all(np.abs(new - centre) < 4.0 * size, axis=1)
        for i, good, q in zip(idx, ok, new):
            if good:
                lines[i].append(q)
        x[idx[ok]] = new[ok]
        active[idx[~ok]] = False
    return [np.array(line) for line in lines]


def _upstream_seeds(vertices, v, e2, n_lines, margin=1.25, ahead=0.5):
    """Seeds on a disc upstream of the hull, perpendicular to v, that the fluid (relative to the body)
    carries onto it: ``ahead`` hull sizes in front of the hull's foremost point along v, on rings
    (about 1, 2, 3 ... parts of ``n_lines``) out to ``margin`` times the hull's half-extent along
    e2 and along e3 = e1 x e2 (an ellipse for a non-round section), so that the outer lines pass
    just outside the hull and the inner ones wrap around it."""
    size = float(np.ptp(vertices, axis=0).max())
    centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    e1 = v / np.linalg.norm(v)
    e3 = np.cross(e1, e2)
    rel = vertices - centre
    a2, a3 = margin * np.abs(rel @ e2).max(), margin * np.abs(rel @ e3).max()
    front = float((rel @ e1).max())
    n = max(int(n_lines), 1)
    rings = max(1, round(np.sqrt(n / 3.0)))  # ring k of k parts: 9 seeds on 2 rings (3 + 6), 36 on 3 (6 + 12 + 18)
    weights = np.arange(1, rings + 1, dtype=float)
    counts = np.maximum(1, np.round(n * weights / weights.sum()).astype(int))
    counts[-1] += n - counts.sum()
    pts = []
    for k, c in enumerate(counts):
        if c <= 0:
            continue
        r = (k + 1) / rings
        t = 2.0 * np.pi * (np.arange(c) + 0.5 * (k % 2)) / c
        pts.append(np.stack([r * a2 * np.cos(t), r * a3 * np.sin(t)], axis=1))
    ab = np.concatenate(pts)[:n]
    return centre + (front + ahead * size) * e1 + ab[:, :1] * e2 + ab[:, 1:] * e3


def _segments(lines, values):
    """Split polylines into 2-point strips so each segment can have its own colour: (strips, segment
    values), the value of a segment the mean of its end values."""
    strips, vals = [], []
    for line, val in zip(lines, values):
        if len(line) < 2:
            continue
        strips.extend(np.stack([line[:-1], line[1:]], axis=1))
        vals.append(0.5 * (val[:-1] + val[1:]))
    return strips, (np.concatenate(vals) if vals else np.zeros(0))


# ----------------------------------------------------------------------------- recordings


#: Colours (RGBA, see-through) of the planes: the seabed/bottom, a wall, the free surface (phi = 0 / rigid lid).
_PLANE_RGBA = {"seabed": (196, 160, 110, 70), "bottom": (196, 160, 110, 70), "wall": (150, 150, 165, 70),
               "surface": (70, 140, 230, 35)}   # fainter: a surface above is between the eye and the hull


def _log_boundary(rr, rec, boundary, centre, size) -> list[str]:
    """Draw each plane of ``boundary`` as a see-through square of 3 hull sizes centred below the hull's centre,
    with a grid of hull-size/2 lines and its name as a label: ``motion/boundary/<k>`` (``/grid``, ``/label``).
    Returns the lines of the info text that describe the planes and the images."""
    lines = [f"**bounded fluid** ({len(boundary.images)} image(s) of the hull"
             + (f", series truncated: estimated error {boundary.truncation_estimate:.2g} of the unbounded tensor)"
                if boundary.truncation_estimate > 0 else ", exact)")
             + ": the potentials, the flow and the pressure include the images; the pressure is the steady-motion "
               "value, exact for a motion parallel to the plane(s)"]
    half = 1.5 * size
    for k, plane in enumerate(boundary.planes):
        n = plane.normal
        foot = centre - plane.distance(centre) * n           # the hull centre projected on the plane
        a = np.eye(3)[int(np.argmin(np.abs(n)))]
        e1 = np.cross(n, a)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        corners = np.array([foot + half * (s1 * e1 + s2 * e2) for s1, s2 in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        kind = plane.name.split(" ")[0]
        rgba = _PLANE_RGBA.get(kind, (160, 160, 160, 70))
        entity = f"motion/boundary/{k}_{kind}"
        rec.log(entity, rr.Mesh3D(vertex_positions=corners, triangle_indices=np.array([[0, 1, 2], [0, 2, 3],
                                                                                        [0, 2, 1], [0, 3, 2]],
                                                                                       dtype=np.uint32),
                                  albedo_factor=list(rgba)), static=True)
        ticks = np.linspace(-half, half, 7)
        grid = [np.array([foot + t * e1 - half * e2, foot + t * e1 + half * e2]) for t in ticks] + \
               [np.array([foot - half * e1 + t * e2, foot + half * e1 + t * e2]) for t in ticks]
        rec.log(f"{entity}/grid", rr.LineStrips3D(grid, radii=0.002 * size, colors=[list(rgba[:3]) + [160]]),
                static=True)
        text = plane.describe()
        rec.log(f"{entity}/label", rr.Points3D([corners[2]], radii=0.01 * size, colors=[list(rgba[:3])],
                                               labels=[text], show_labels=True), static=True)
        lines.append(f"plane {k + 1}: {text}, {plane.distance(centre):.4g} m from the hull's centre")
    return lines


def flow_recording_bytes(solved: SolvedHull, motion=None, *, grid=32, n_streamlines=36, steps=160) -> bytes:
    """The flow recording of a solved hull (entities in the module docstring) as .rrd bytes, with its layout.

    motion: Omega = (wx, wy, wz rad/s, vx, vy, vz m/s) for the pressure, velocity field and
    streamlines; default a unit surge (0, 0, 0, 1, 0, 0). grid: points per side of the plane grid
    that the velocity arrows are picked from (those near the hull); n_streamlines: number of seeds;
    steps: RK4 steps per streamline.
    """
    import matplotlib
    import rerun as rr
    import rerun.blueprint as rrb
    from scipy.spatial import cKDTree

    from bem.field import FlowField, motion_potential, neumann_data, surface_pressure

    w = _motion(motion)
    title = motion_title(w)
    v, f = solved.vertices, solved.faces
    rec = _new_recording(rr)
    stream = rec.binary_stream()
    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    size = float(np.ptp(v, axis=0).max())
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    ranges, phi_views = [], []
    for i, (name, unit) in enumerate(zip(MODE_NAMES, _MODE_UNITS)):
        mesh, (lo, hi) = _face_colored_mesh(rr, v, f, solved.potentials[:, i])
        entity = f"hull/phi/{name}"
        rec.log(entity, mesh, static=True)
        pmin, pmax = float(solved.potentials[:, i].min()), float(solved.potentials[:, i].max())
        text = f"phi_{name}: {pmin:.4g} .. {pmax:.4g} {unit}; colour scale {lo:.4g} .. {hi:.4g} (coolwarm)"
        rec.log(f"{entity}/range", rr.TextDocument(text), static=True)
        ranges.append(text)
        phi_views.append(rrb.Spatial3DView(
            origin=f"/{entity}", contents=[f"/{entity}"], name=f"φ {_MODE_SHORT[i]} ±{hi:.2g} {_MODE_SHORT_UNITS[i]}",
            line_grid=rrb.LineGrid3D(visible=False),
            eye_controls=rrb.EyeControls3D(position=centre + size * np.array([0.4, -0.75, 0.4]), look_target=centre)))

    nd = neumann_data(v, f, solved.point)
    pressure = surface_pressure(v, f, solved.potentials, w, point=solved.point, rho=solved.rho)
    p_scale = _color_scale(pressure, "coolwarm", "diverging")
    p_lo, p_hi = p_scale[:2]
    mesh, _ = _face_colored_mesh(rr, v, f, pressure, scale="diverging")
    rec.log("motion/pressure", mesh, static=True)
    p_text = (f"p - p_inf for the steady motion {title} (Omega = {w.tolist()}, rad/s, m/s), rho = {solved.rho:g} "
              f"kg/m^3: {pressure.min():.4g} .. {pressure.max():.4g} Pa; colour scale {p_lo:.4g} (blue) .. 0 (white) "
              f".. {p_hi:.4g} Pa (red), each side stretched on its own (coolwarm)")
    rec.log("motion/pressure/range", rr.TextDocument(p_text), static=True)

    flow = flow_field(v, f, motion_potential(solved.potentials, w), nd @ w, solved.boundary)
    unit = FlowField(v, f, np.ones(len(f)), np.zeros(len(f)))
    e1, e2 = _plane_axes(v, w[3:])
    if np.cross(e1, e2)[2] < 0.0:  # e3 = e1 x e2 is the view's up: keep it on the side of +z
        e2 = -e2
    e3 = np.cross(e1, e2)
    half_up = float(np.abs((v - centre) @ e3).max())
    # the legend: a colour bar of the pressure beside the hull, upright (e3), facing the default eye
    bar = 0.3 * size
    bar_base = centre + (1.25 * half_up + 0.1 * size) * e3
    _log_color_bar(rr, rec, "motion/pressure/legend", bar_base - 0.3 * size * e1, e3, e1, bar, p_scale,
                   "Pa", "p - p_inf on the hull")

    # disturbance velocity grad phi (the fluid's own velocity) near the hull, on the plane (e1, e2)
    s = np.linspace(-0.75, 0.75, grid) * size
    S1, S2 = np.meshgrid(s, s)
    pts = centre + S1.ravel()[:, None] * e1 + S2.ravel()[:, None] * e2
    radius = float(flow.panel_radius.max())
    dist = cKDTree(flow.centroids).query(pts)[0]
    keep = (dist > 2.0 * radius) & (dist < max(0.25 * size, 4.0 * radius))
    if solved.boundary is not None:
        keep &= solved.boundary.in_fluid(pts, 2.0 * radius)
    keep[keep] = ~_inside(unit, pts[keep])
    pts = pts[keep]
    vel = flow.velocity(pts) if len(pts) else np.zeros((0, 3))
    speed = np.linalg.norm(vel, axis=1)
    vmax = float(speed.max()) if len(vel) else 0.0
    spacing = s[1] - s[0]
    scale = 2.5 * spacing / vmax if vmax > 0 else 1.0
    # magma from its 35 % point up: the slowest arrows stay visible on the viewer's dark background
    colors = _rgb8(matplotlib.colormaps["magma"](0.35 + 0.65 * speed / vmax)) if vmax > 0 else \
        np.full((len(pts), 3), 200, np.uint8)
    rec.log("motion/velocity", rr.Arrows3D(origins=pts, vectors=vel * scale, colors=colors,
                                           radii=0.12 * spacing), static=True)
    rec.log("motion/velocity/scale", rr.TextDocument(
        f"fluid velocity grad phi (absolute: the disturbance of the fluid at rest, body axes) at {len(pts)} points "
        f"near the hull on the plane through {centre.tolist()} spanned by {e1.round(6).tolist()} and "
        f"{e2.round(6).tolist()}; arrows are velocity x {scale:.4g} s (max |u| = {vmax:.4g} m/s), coloured by "
        f"|u| 0 .. {vmax:.4g} m/s (magma, dark to light)"), static=True)

    stream_text = ""
    if np.linalg.norm(w[3:]) > 0:
        seeds = _upstream_seeds(v, w[3:], e2, n_streamlines)
        # long enough to pass the hull and end half a hull size behind it
        reach = float(np.ptp((v - centre) @ e1)) + 1.0 * size
        lines = streamlines(v, f, solved.potentials, w, seeds, steps=steps, point=solved.point, length=reach,
                            boundary=solved.boundary)
        o = solved.point
        speeds = [np.linalg.norm(flow.velocity(line) - (w[3:] + np.cross(w[:3], line - o)), axis=1) for line in lines]
        strips, seg_speed = _segments(lines, speeds)
        s_scale = _color_scale(seg_speed if len(seg_speed) else np.zeros(1), "viridis", "linear")
        s_lo, s_hi, s_rgba = s_scale[:3]
        rec.log("motion/streamlines", rr.LineStrips3D(strips, radii=0.0025 * size, colors=_rgb8(s_rgba(seg_speed))),
                static=True)
        rec.log("motion/seeds", rr.Points3D(seeds, radii=0.006 * size, colors=[[200, 200, 200]]), static=True)
        _log_color_bar(rr, rec, "motion/streamlines/legend", bar_base + 0.1 * size * e1, e3, e1, bar, s_scale,
                       "m/s", "flow speed relative to the body")
        stream_text = (f"streamlines of the flow relative to the body from {len(seeds)} seeds on a disc upstream, "
                       f"coloured by speed {s_lo:.4g} .. {s_hi:.4g} m/s (viridis)")
    info = ["# kirchhoff-bem flow", f"**{title}**", f"rho = {solved.rho:g} kg/m^3, point O = {solved.point.tolist()} m, "
            f"{len(f)} panels", f"motion Omega = {w.tolist()} (omega rad/s, v m/s)", "", p_text, stream_text, *ranges]
    if solved.boundary is not None:
        info[4:4] = ["", *_log_boundary(rr, rec, solved.boundary, centre, size)]
    if solved.matrix is not None:
        info += ["", "fluid tensor JJ_f (seed order omega, v; kg m^2, kg m, kg):", "```",
                 np.array2string(solved.matrix, precision=6, max_line_width=200), "```"]
    rec.log("info", rr.TextDocument("\n\n".join(info), media_type=rr.MediaType.MARKDOWN), static=True)

    eye = centre + size * (-0.3 * e1 - 1.1 * e2 + 0.55 * e3)
    main = rrb.Spatial3DView(
        origin="/motion", name=f"{title}: p - p_inf {pressure.min():.3g} .. {pressure.max():.3g} Pa, "
                               f"streamlines by speed", line_grid=rrb.LineGrid3D(visible=False),
        eye_controls=rrb.EyeControls3D(position=eye, look_target=centre + 0.08 * size * e3, eye_up=e3))
    blueprint = rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(main, rrb.TextDocumentView(origin="/info", name="flow: numbers"),
                                    column_shares=[4, 1]),
                     rrb.Horizontal(*phi_views, name="unit potentials phi_i"), row_shares=[3, 1]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"), auto_views=False)
    rec.send_blueprint(blueprint)
    return stream.read()


_BODY_COLORS = ((240, 140, 30), (60, 170, 230), (120, 200, 80), (220, 80, 160), (160, 120, 230), (230, 210, 60))
_HULL_RGBA = (170, 180, 200, 60)  # see-through, so the internal bodies show
_BODY_MESH_ALPHA = 50


def _wrap_angle(q):
    """Angles (rad) wrapped to (-pi, pi]: the same rotation, and float32 keeps it to ~2e-7 rad."""
    return np.pi - np.remainder(np.pi - np.asarray(q, dtype=float), 2.0 * np.pi)


def _perpendicular_frame(axis):
    """Two unit vectors e1, e2 with (e1, e2, axis) right-handed and orthonormal."""
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def _disc(rr, centre, axis, radius, color, sectors=16):
    """A flat disc perpendicular to ``axis`` whose sectors alternate between two shades (so that its
    turning shows), one vertex triple per sector."""
    e1, e2 = _perpendicular_frame(axis)
    angles = np.linspace(0.0, 2.0 * np.pi, sectors + 1)
    rim = centre + radius * (np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2)
    tri = np.stack([np.repeat(centre[None], sectors, axis=0), rim[:-1], rim[1:]], axis=1).reshape(-1, 3)
    light = tuple(int(c + (255 - c) * 0.6) for c in color)
    colors = np.array([color if i % 2 == 0 else light for i in range(sectors)], dtype=np.uint8)
    return rr.Mesh3D(vertex_positions=tri, triangle_indices=np.arange(len(tri), dtype=np.uint32).reshape(-1, 3),
                     vertex_normals=np.tile(axis, (len(tri), 1)), vertex_colors=np.repeat(colors, 3, axis=0)), rim


def _log_body(rr, rec, t, sim: SimulationData, body: BodyDrawing, color, size, label_at):
    """``world/vehicle/bodies/<name>``: the joint frame, the joint motion per time, the drawing, and
    ``.../label``: the body's name at ``label_at`` (hull coordinates) with a leader line to it."""
    entity = f"world/vehicle/bodies/{rr.escape_entity_path_part(body.name)}"
    origin = body.origin
    rec.log(entity, rr.Transform3D(translation=origin), static=True)
    offset = body.center - origin  # the body's centre in its joint frame
    width = 0.004 * size
    if body.kind != "locked":
        q = sim.q[:, sim.joint_names.index(body.name)]
        if body.kind == "revolute":
            motion = rr.Transform3D.columns(rotation_axis_angle=[rr.RotationAxisAngle(axis=body.axis, radians=x)
                                                                 for x in _wrap_angle(q)])
        else:
            motion = rr.Transform3D.columns(translation=q[:, None] * body.axis)
        rec.send_columns(f"{entity}/joint", indexes=[t], columns=[*motion, *rr.AnyValues.columns(joint_q=q)])
    shape = f"{entity}/joint/shape"
    label = f"{body.name} ({body.kind})"
    rec.log(f"{entity}/label", rr.Points3D([label_at - origin], radii=width, colors=[color], labels=[label],
                                           show_labels=True), static=True)
    rec.log(f"{entity}/label/leader", rr.LineStrips3D([[offset, label_at - origin]], radii=0.5 * width,
                                                      colors=[color]), static=True)
    if body.vertices is not None:
        pale = tuple(int(c + (255 - c) * 0.45) for c in color)  # see-through and light, so what it holds shows
        rec.log(f"{entity}/joint/mesh", _shaded_mesh(rr, body.vertices - origin, body.faces,
                                                     (*pale, _BODY_MESH_ALPHA)), static=True)
    elif body.kind == "revolute":
        radius = np.sqrt(2.0) * body.radius if body.radius > 0 else 0.15 * size
        if body.mass > 0:  # a rotor: the uniform disc of the same axial inertia
            disc, rim = _disc(rr, offset, body.axis, radius, color)
            rec.log(shape, disc, static=True)
            rec.log(f"{shape}/rim", rr.LineStrips3D([rim, [offset, rim[0]]], radii=width, colors=[[30, 30, 30]]),
                    static=True)
        else:  # a massless propeller shell: a ring with three spokes
            e1, e2 = _perpendicular_frame(body.axis)
            angles = np.linspace(0.0, 2.0 * np.pi, 65)
            ring = offset + radius * (np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2)
            spokes = [[offset, offset + radius * (np.cos(a) * e1 + np.sin(a) * e2)]
                      for a in (0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)]
            rec.log(shape, rr.LineStrips3D([ring, *spokes], radii=2.0 * width, colors=[color]), static=True)
    elif body.kind == "prismatic":
        half = max(body.radius, 0.04 * size)
        rec.log(shape, rr.Boxes3D(centers=[offset], half_sizes=[[half] * 3], colors=[color], fill_mode="solid"),
                static=True)
    else:
        half = max(body.radius, 0.04 * size)
        rec.log(shape, rr.Ellipsoids3D(centers=[offset], half_sizes=[[half] * 3], colors=[color],
                                       fill_mode="solid"), static=True)
    if body.kind == "revolute":
        reach = 1.3 * (np.sqrt(2.0) * body.radius if body.radius > 0 else 0.15 * size)
        rec.log(f"{entity}/axis", rr.Arrows3D(origins=[offset], vectors=[reach * body.axis], colors=[color],
                                             radii=width), static=True)
    elif body.kind == "prismatic":
        half = max(body.radius, 0.04 * size)
        lo, hi = float(q.min()) - half, float(q.max()) + half
        rec.log(f"{entity}/rail", rr.LineStrips3D([[offset + lo * body.axis, offset + hi * body.axis]],
                                                  radii=width, colors=[[90, 90, 90]]), static=True)


def attitude_angles(poses) -> np.ndarray:
    """(n, 3) roll phi, pitch theta, yaw psi (rad) of the rotations R of ``poses`` (n, 4, 4), the ZYX Euler
    angles R = Rz(psi) Ry(theta) Rx(phi); roll and yaw unwrapped over time (continuous, not wrapped to pi)."""
    R = np.asarray(poses, dtype=float)[:, :3, :3]
    roll = np.unwrap(np.arctan2(R[:, 2, 1], R[:, 2, 2]))
    pitch = -np.arcsin(np.clip(R[:, 2, 0], -1.0, 1.0))
    yaw = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    return np.stack([roll, pitch, yaw], axis=1)


#: A series is left out of the plots when its largest magnitude is below this fraction of its group's scale
#: (rounding noise such as v_y ~ 1e-17 m/s beside v_x ~ 1e-2 m/s); it is still in the recording.
NOISE_FRACTION = 1e-9


@dataclass(frozen=True)
class SeriesGroup:
    """Time series that share one quantity and one unit: one plot.

    title: the plot's title (with the unit); unit; series: ((entity path, values (n,), label), ...),
    every series of the group; shown: the entity paths worth plotting (see `informative`).
    """

    title: str
    unit: str
    series: tuple
    shown: tuple


def informative(series, scale=0.0, fraction=NOISE_FRACTION) -> tuple:
    """The entries of ``series`` ((entity, values, label), ...) whose largest |value| exceeds ``fraction``
    times the group's scale (the largest |value| in the group, or ``scale`` if larger): rounding noise,
    or a component that is identically zero, carries no information."""
    peaks = [float(np.max(np.abs(y))) if len(y) else 0.0 for _, y, _ in series]
    ref = max([scale, *peaks])
    if ref <= 0.0:
        return ()
    return tuple(e for (e, _, _), peak in zip(series, peaks) if peak > fraction * ref)


def series_groups(sim: SimulationData) -> list:
    """The time series of a run grouped by quantity, one unit each (the plots of the recording and PNGs):
    velocity of O (m/s), angular rate (rad/s), attitude (rad), joint angles (rad) / positions (m),
    joint rates (rad/s, m/s), motor torques (N m) / forces (N), energy and work (J), impulse drift (log10)."""
    size = float(np.ptp(sim.vertices, axis=0).max()) if sim.vertices is not None else 1.0
    omega, vel = sim.velocities[:, :3], sim.velocities[:, 3:]
    groups = []

    def group(title, unit, series, scale=0.0):
        series = tuple(series)
        if series:
            groups.append(SeriesGroup(title, unit, series, informative(series, scale)))

    group("velocity of O, hull axes (m/s)", "m/s",
          [(f"series/v/{a}", vel[:, k], f"v_{a}") for k, a in enumerate("xyz")],
          scale=float(np.abs(omega).max()) * size)
    group("angular rate of the hull, hull axes (rad/s)", "rad/s",
          [(f"series/omega/{a}", omega[:, k], f"omega_{a}") for k, a in enumerate("xyz")],
          scale=float(np.abs(vel).max()) / size)
    att = attitude_angles(sim.poses)
    group("attitude, ZYX Euler angles (rad)", "rad",
          [(f"series/attitude/{n}", att[:, k], n) for k, n in enumerate(("roll", "pitch", "yaw"))], scale=np.pi)
    kinds = {b.name: b.kind for b in sim.bodies}
    by_unit = {"revolute": ("rad", "rad/s", "N m", "angle", "rotor rate", "motor torque"),
               "prismatic": ("m", "m/s", "N", "position", "slider speed", "motor force"),
               None: ("rad or m", "rad/s or m/s", "N m or N", "coordinate", "rate", "torque or force")}
    for kind, (u_q, u_qd, u_tau, w_q, w_qd, w_tau) in by_unit.items():
        if kind is None:  # a joint no body describes (files written before the bodies were stored)
            joints = [j for j in range(sim.n_joints) if sim.joint_label(j) not in kinds]
        else:
            joints = [j for j in range(sim.n_joints) if kinds.get(sim.joint_label(j)) == kind]
        if not joints:
            continue
        for what, arr, unit, word in (("q", sim.q, u_q, w_q), ("qdot", sim.qdot, u_qd, w_qd),
                                      ("torque", sim.torques, u_tau, w_tau)):
            if arr is not None:
                group(f"joint {word} ({unit})", unit,
                      [(f"series/joints/{_path_part(sim.joint_label(j))}/{what}", arr[:, j],
                        f"{sim.joint_label(j)} {what}") for j in joints])
    energy = [("series/energy", sim.energy, "kinetic energy T")]
    if sim.motor_work is not None:
        energy.append(("series/motor_work", sim.motor_work, "motor work W"))
    if sim.external_work is not None and np.any(sim.external_work):
        energy.append(("series/external_work", sim.external_work, "external work"))
    groups.append(SeriesGroup("energy T and work W (J)", "J", tuple(energy),
                              tuple(e for e, _, _ in energy)))
    if sim.impulse is not None:
        drift = []
        for name, cols, unit in (("L", slice(0, 3), "kg m^2/s"), ("P", slice(3, 6), "kg m/s")):
            d = np.linalg.norm(sim.impulse[:, cols] - sim.impulse[0, cols], axis=1)
            drift.append((f"series/impulse_drift/{name}", d, f"|{name}(t) - {name}(0)| ({unit})"))
        groups.append(SeriesGroup("log10 impulse drift (kg m^2/s, kg m/s)", "log10", tuple(drift),
                                  tuple(e for e, d, _ in drift if np.any(d > 0))))
    return groups


def _path_part(name):
    import rerun as rr

    return rr.escape_entity_path_part(name)


def simulation_recording_bytes(sim: SimulationData) -> bytes:
    """The motion recording of a simulation (entities in the module docstring) as .rrd bytes, with its layout:
    a 3-D view following the vehicle beside one plot per quantity (`series_groups`, informative series only)."""
    import rerun as rr
    import rerun.blueprint as rrb

    rec = _new_recording(rr)
    stream = rec.binary_stream()
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    t = rr.TimeColumn("time", duration=sim.times)
    R = sim.poses[:, :3, :3]
    b = sim.poses[:, :3, 3]
    # the poses place O; the hull frame's origin (hull coordinates 0) is at b - R O
    rec.send_columns("world/vehicle", indexes=[t],
                     columns=rr.Transform3D.columns(translation=b - R @ sim.point, mat3x3=R))
    meshes = [m for m in [sim.vertices, *(body.vertices for body in sim.bodies)] if m is not None]
    if meshes:
        allv = np.concatenate(meshes)
        lo, hi = allv.min(axis=0), allv.max(axis=0)
        size = float((hi - lo).max())
    else:
        size = max(float(np.ptp(b, axis=0).max()) * 0.1, 1.0)
        lo, hi = sim.point - 0.5 * size, sim.point + 0.5 * size
    if sim.vertices is not None:
        rec.log("world/vehicle/hull", _shaded_mesh(rr, sim.vertices, sim.faces, _HULL_RGBA), static=True)
    rec.log("world/vehicle/axes", rr.Arrows3D(origins=np.tile(sim.point, (3, 1)), vectors=0.6 * size * np.eye(3),
                                              colors=[[230, 40, 40], [40, 200, 40], [40, 80, 230]],
                                              labels=["x", "y", "z"]), static=True)
    rec.log("world/trajectory", rr.LineStrips3D([b], radii=0.004 * size, colors=[[120, 170, 255]]), static=True)
    # labels above the hull, one row each, spread along x, so that bodies at one point do not share a label
    k_all = max(len(sim.bodies), 1)
    for k, body in enumerate(sim.bodies):
        x = lo[0] + (hi[0] - lo[0]) * (k + 0.5) / k_all
        label_at = np.array([x, 0.5 * (lo[1] + hi[1]), hi[2] + (0.25 + 0.12 * k) * size])
        _log_body(rr, rec, t, sim, body, _BODY_COLORS[k % len(_BODY_COLORS)], size, label_at)
    if sim.com is not None:
        rec.log("world/com", rr.LineStrips3D([sim.com], radii=0.003 * size, colors=[[240, 160, 20]]), static=True)

    groups = series_groups(sim)
    views = []
    for g in groups:
        for k, (entity, values, label) in enumerate(g.series):
            y = np.asarray(values, dtype=float)
            index = t
            if g.unit == "log10":  # drift: zero at t = 0 and wherever it is exact; log10 where positive
                keep = y > 0
                y = np.log10(y[keep])
                index = rr.TimeColumn("time", duration=sim.times[keep])
            rec.log(entity, rr.SeriesLines(names=label, colors=[_SERIES_COLORS[k % len(_SERIES_COLORS)]]), static=True)
            if len(y):
                rec.send_columns(entity, indexes=[index], columns=rr.Scalars.columns(scalars=y))
        if g.shown:
            views.append(rrb.TimeSeriesView(origin="/series", contents=[f"/{e}" for e in g.shown], name=g.title,
                                            plot_legend=rrb.PlotLegend("LeftTop")))
    if sim.impulse is not None:
        for k, name in enumerate(("Lx", "Ly", "Lz", "Px", "Py", "Pz")):
            unit = "kg m^2/s" if k < 3 else "kg m/s"
            rec.log(f"series/impulse/{name}", rr.SeriesLines(names=f"inertial impulse {name} ({unit})"), static=True)
            rec.send_columns(f"series/impulse/{name}", indexes=[t],
                             columns=rr.Scalars.columns(scalars=sim.impulse[:, k]))
    eye = b[0] + size * np.array([0.9, -1.7, 0.9])
    world = rrb.Spatial3DView(origin="/world", name="vehicle (inertial frame; hull see-through)",
                              eye_controls=rrb.EyeControls3D(position=eye, look_target=b[0],
                                                             tracking_entity="/world/vehicle"))
    plots = rrb.Grid(*views, grid_columns=2) if len(views) > 3 else rrb.Vertical(*views)
    rec.send_blueprint(rrb.Blueprint(
        rrb.Horizontal(world, plots, column_shares=[1, 1]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        # the whole run plays in about 15 s, and again
        rrb.TimePanel(state="collapsed", timeline="time", loop_mode="all",
                      playback_speed=max(1.0, float(sim.times[-1] - sim.times[0]) / 15.0)),
        auto_views=False))
    return stream.read()


_SERIES_COLORS = ((230, 90, 60), (60, 170, 230), (120, 200, 80), (220, 80, 200), (240, 190, 40), (160, 160, 160))


def record_added_mass(result, hull, path, motion=None, *, spawn=False, boundary=None, **options) -> Path:
    """Write the flow recording of a solved hull to ``path`` (.rrd), atomically; returns the path.

    result: a `bem.AddedMassResult` (or a `SolvedHull`, then ``hull`` may be None); hull: the Hull
    or (vertices, faces) it was solved on; motion: Omega (6,) for pressure/flow/streamlines
    (default unit surge); boundary: the `bem.boundaries.Boundary` of a bounded solve (drawn, and its
    images in the flow); options: ``grid``, ``n_streamlines``, ``steps`` of `flow_recording_bytes`.
    """
    solved = result if isinstance(result, SolvedHull) else SolvedHull.from_result(result, hull, boundary)
    if spawn:
        require_display()
    out = write_atomic(path, flow_recording_bytes(solved, motion, **options))
    if spawn:
        spawn_viewer(out)
    return out


def record_simulation(result, path, hull=None, *, body_meshes=None, spawn=False) -> Path:
    """Write the motion recording of a simulation result to ``path`` (.rrd), atomically; returns the path.

    result: a `Trajectory`, a `VehicleRun`, a `SimulationData` or NPZ-style arrays; hull: the Hull
    or (vertices, faces) to draw moving (optional); body_meshes: {body name: Hull or (vertices,
    faces)} at q = 0 in hull coordinates (m), drawn turning/sliding instead of a disc or box (optional).
    """
    sim = SimulationData.from_result(result, hull, body_meshes)
    if spawn:
        require_display()
    out = write_atomic(path, simulation_recording_bytes(sim))
    if spawn:
        spawn_viewer(out)
    return out


def display_available() -> bool:
    """True if a graphical viewer can open here (a desktop OS, or DISPLAY / WAYLAND_DISPLAY set)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def require_display():
    if not display_available():
        raise VizError("Cannot start the rerun viewer: no display (DISPLAY/WAYLAND_DISPLAY unset). Leave out "
                       "--spawn and open the .rrd file later with `rerun FILE` on a machine with a screen.")


def spawn_viewer(path) -> subprocess.Popen:
    """Open ``path`` in the rerun viewer (a separate process; this call does not wait)."""
    require_display()
    return subprocess.Popen([sys.executable, "-m", "rerun", str(path)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
