"""Rerun recordings, PNG plots and `kbem view`, from real solver and simulator output.

Recordings are read back with rerun's own reader (rerun.chunk.RrdReader, rerun-sdk 0.41) and
checked for entity paths, counts and values; the flow arrows against the exact dipole flow.
"""

import re

import numpy as np
import pytest
import trimesh

import bem
from kirchhoff.inertia import SpatialInertia
from pipelines import plots
from pipelines.cli import main
from pipelines.io import save_npz_atomic
from pipelines.viz_rerun import MODE_NAMES, SolvedHull, VizError, record_added_mass, record_simulation

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RHO = 1000.0


def read_rrd(path):
    """{entity path: {column: [row values...]}} of a .rrd file (None where a row lacks a column),
    the rows of timed entities sorted by time (static rows first)."""
    from rerun.chunk import RrdReader

    per_entity = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n != "rerun.controls.RowId"]
        columns = {n: batch.column(n).to_pylist() for n in names}
        per_entity.setdefault(chunk.entity_path, []).extend(
            {n: columns[n][k] for n in names} for k in range(batch.num_rows))
    rows = {}
    for entity, records in per_entity.items():
        def key(r):
            t = r.get("time")
            return -np.inf if t is None else (t.total_seconds() if hasattr(t, "total_seconds") else t)
        records.sort(key=key)
        names = sorted({n for r in records for n in r})
        rows[entity] = {n: [r.get(n) for r in records] for n in names}
    return rows


def read_blueprint(path):
    """The layout stored in a .rrd: {"views": [{class, name, origin, contents, ...}], "panels": {name: state}}."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    stores = reader.blueprints()
    assert len(stores) == 1, "the recording carries no blueprint (layout)"
    parts = {}
    for chunk in reader.stream(store=stores[0]):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                value = [v for v in batch.column(name).to_pylist() if v is not None][-1]
                parts.setdefault(chunk.entity_path, {})[name.split(":", 1)[1]] = value
    views = {}
    for entity, fields in parts.items():
        bits = entity.strip("/").split("/")
        if bits[0] == "view":
            views.setdefault(bits[1], {}).update(fields)
    panels = {e.strip("/"): f["state"][0] for e, f in parts.items() if e.strip("/").endswith("_panel")}
    return {"views": [{"class": v["class_identifier"][0], "name": v["display_name"][0],
                       "origin": v["space_origin"][0], "contents": list(v.get("query", [])), **v}
                      for v in views.values()], "panels": panels}


def text_of(rows, entity):
    (value,) = [v for v in rows[entity]["TextDocument:text"] if v is not None]
    return value[0]


def seconds(values):
    return np.array([t.total_seconds() if hasattr(t, "total_seconds") else t * 1e-9 for t in values])


def rgb(packed):
    """rerun packs colours as 0xRRGGBBAA."""
    p = np.asarray(packed, dtype=np.uint64)
    return np.stack([(p >> 24) & 255, (p >> 16) & 255, (p >> 8) & 255], axis=1).astype(int)


@pytest.fixture(scope="module")
def sphere_solution():
    from hulls import validate_hull

    m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    hull = validate_hull(np.asarray(m.vertices), np.asarray(m.faces), name="icosphere")
    return np.asarray(hull.vertices), np.asarray(hull.faces), bem.added_mass(hull, rho=RHO), hull


@pytest.fixture(scope="module")
def rotor_run():
    from kirchhoff.actuators import Constant
    from kirchhoff.vehicle import InternalBody, Joint, Vehicle
    from kirchhoff.vehicle_sim import simulate

    hull = SpatialInertia.rigid_body(10.0, (0, 0, 0), np.diag([4.0, 4.0, 7.0]))
    fluid = SpatialInertia.from_blocks(np.diag([0.5, 0.5, 0.0]), np.zeros((3, 3)), np.diag([3.0, 3.0, 1.0]))
    rotor = InternalBody("rotor", Joint("revolute", (0, 0, 1)), SpatialInertia.rigid_body(1.0, (0, 0, 0), np.diag([0.3, 0.3, 1.5])))
    vehicle = Vehicle(hull, fluid, (rotor,))
    return simulate(vehicle, [Constant("rotor", 0.8)], duration=1.0, dt=0.01, Omega0=[0.0, 0.0, 0.0, 0.5, 0.1, 0.0])


def test_flow_recording_entities_counts_and_values(sphere_solution, tmp_path):
    v, f, result, _ = sphere_solution
    motion = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    path = record_added_mass(result, (v, f), tmp_path / "flow.rrd", motion, grid=10, n_streamlines=9, steps=60)
    rows = read_rrd(path)
    for name in MODE_NAMES:
        mesh = rows[f"/hull/phi/{name}"]
        (positions,) = [p for p in mesh["Mesh3D:vertex_positions"] if p is not None]
        (indices,) = [p for p in mesh["Mesh3D:triangle_indices"] if p is not None]
        assert len(positions) == 3 * len(f) and len(indices) == len(f)  # one colour per face: duplicated vertices
        text = text_of(rows, f"/hull/phi/{name}/range")
        assert ("m^2 per rad/s" if name.startswith("omega") else "m per m/s") in text
    # surge mode v_x: phi = -(1/2) n_x on the unit sphere: the front (x > 0) is blue, the back red
    (colors,) = [c for c in rows["/hull/phi/v_x"]["Mesh3D:vertex_colors"] if c is not None]
    face_rgb = rgb(colors)[::3]
    cx = v[f].mean(axis=1)[:, 0]
    front, back = face_rgb[np.argmax(cx)], face_rgb[np.argmin(cx)]
    assert front[2] > front[0] + 60 and back[0] > back[2] + 60
    text = text_of(rows, "/hull/phi/v_x/range")
    lo, hi = (float(x) for x in re.search(r"phi_v_x: (\S+) \.\. (\S+) m per", text).groups())
    assert lo == pytest.approx(-0.5, rel=0.03) and hi == pytest.approx(0.5, rel=0.03)
    # pressure: stagnation p - p_inf = rho U^2 / 2 = 500 Pa at the nose, -5/8 rho U^2 at the equator
    p_text = text_of(rows, "/motion/pressure/range")
    p_lo, p_hi = (float(x) for x in re.search(r"kg/m\^3: (\S+) \.\. (\S+) Pa", p_text).groups())
    # (320 panels, h = 0.3 a: no centroid sits exactly at the nose, and the surface gradient is O(h))
    assert p_hi == pytest.approx(500.0, rel=0.12) and p_lo == pytest.approx(-625.0, rel=0.12)
    # the legend: a colour bar in the 3-D view whose ticks give the range in Pa; 0 Pa sits where the
    # diverging scale turns from blue to red, each side stretched on its own (-625 is not +-500)
    ticks = rows["/motion/pressure/legend/ticks"]["Points3D:labels"][0]
    assert f"{p_lo:.4g} Pa" in ticks and f"{p_hi:.4g} Pa" in ticks and "0 Pa" in ticks
    (colors,) = [c for c in rows["/motion/pressure"]["Mesh3D:vertex_colors"] if c is not None]
    pressure_rgb = rgb(colors)[::3]
    assert pressure_rgb[:, 2].max() > 200 and pressure_rgb[:, 0].max() > 200  # full blue and full red both used
    # every mesh is shaded: unit vertex normals, one per vertex, pointing out of the sphere
    meshes = [e for e, r in rows.items() if "Mesh3D:vertex_positions" in r and "legend" not in e
              and e.startswith(("/hull", "/motion/pressure"))]
    assert len(meshes) == 7
    for entity in meshes:
        (pos,) = [p for p in rows[entity]["Mesh3D:vertex_positions"] if p is not None]
        (nrm,) = [n for n in rows[entity]["Mesh3D:vertex_normals"] if n is not None]
        pos, nrm = np.array(pos), np.array(nrm)
        assert nrm.shape == pos.shape and np.allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-5)
        # smooth normals: the sphere's own radial direction to within the facet angle (h = 0.3 a)
        assert np.min(np.sum(nrm * pos / np.linalg.norm(pos, axis=1)[:, None], axis=1)) > 0.95, entity
    # velocity arrows of the disturbance grad phi: near the sphere, outside it, and parallel to the
    # exact dipole flow with one scale
    arrows = rows["/motion/velocity"]
    origins = np.array(arrows["Arrows3D:origins"][0])
    vectors = np.array(arrows["Arrows3D:vectors"][0])
    r = np.linalg.norm(origins, axis=1)
    assert len(origins) > 15 and r.min() > 1.0 and r.max() < 2.0  # near the hull: within half its size
    r = r[:, None]
    exact = -0.5 * (motion[3:] / r ** 3 - 3.0 * (origins @ motion[3:])[:, None] * origins / r ** 5)
    scale = np.sum(vectors * exact) / np.sum(exact * exact)
    assert scale > 0
    assert np.abs(vectors / scale - exact).max() < 0.05 * np.abs(exact).max()
    # the longest arrow is as long as 2.5 grid steps: visible, not a dot
    assert np.linalg.norm(vectors, axis=1).max() > 0.5
    # streamlines of the relative flow from seeds on a disc upstream (perpendicular to v, radius a
    # little over the hull's): they pass the body outside it, within one hull radius of its surface,
    # and are coloured by speed (faster at the equator, U (1 + 1/2) = 1.5 m/s, than far away)
    seeds = np.array(rows["/motion/seeds"]["Points3D:positions"][0])
    assert len(seeds) == 9
    assert np.ptp(seeds[:, 0]) < 1e-6 and seeds[0, 0] > 1.0  # a plane ahead of the sphere (it moves along +x)
    rho_seed = np.linalg.norm(seeds[:, 1:], axis=1)
    assert rho_seed.max() == pytest.approx(1.25, rel=0.05) and rho_seed.min() < 0.7
    strips = [np.array(s) for s in rows["/motion/streamlines"]["LineStrips3D:strips"][0]]
    pts = np.concatenate(strips)
    dist = np.linalg.norm(pts, axis=1) - 1.0
    assert dist.min() > 0.0 and dist.min() < 0.5  # the inner ring's lines wrap close around the sphere
    starts = np.array([s[0] for s in strips])
    for seed in seeds:  # every line starts at its seed ...
        assert np.min(np.linalg.norm(starts - seed, axis=1)) < 1e-6
    near = [s for s in strips if np.linalg.norm(s, axis=1).min() < 1.3]
    assert len(near) > 10  # ... and many of their segments pass close to the sphere
    assert pts[:, 0].min() < -1.0  # carried past the body: relative to it the fluid streams towards -x
    (seg_colors,) = [c for c in rows["/motion/streamlines"]["LineStrips3D:colors"] if c is not None]
    assert len(seg_colors) == len(strips) and len({int(c) for c in seg_colors}) > 5
    # the layout: one large view of the motion, the six potentials, panels out of the way
    layout = read_blueprint(path)
    by_origin = {v["origin"]: v for v in layout["views"]}
    assert by_origin["/motion"]["class"] == "3D" and by_origin["/motion"]["name"].startswith("surge 1 m/s")
    for name in MODE_NAMES:
        assert by_origin[f"/hull/phi/{name}"]["class"] == "3D"
    assert layout["panels"]["blueprint_panel"] == layout["panels"]["selection_panel"] == 2  # collapsed
    assert "fluid tensor" in text_of(rows, "/info")


def test_simulation_recording_of_an_internally_actuated_vehicle(rotor_run, tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.3)
    path = record_simulation(rotor_run, tmp_path / "run.rrd", hull=(mesh.vertices, mesh.faces))
    rows = read_rrd(path)
    n = len(rotor_run.times)
    tf = rows["/world/vehicle"]
    assert len(tf["Transform3D:translation"]) == n
    np.testing.assert_allclose(seconds(tf["time"]), rotor_run.times, atol=1e-9)
    translations = np.array([row[0] for row in tf["Transform3D:translation"]])
    np.testing.assert_allclose(translations, rotor_run.poses[:, :3, 3], rtol=1e-6, atol=1e-6)
    assert len(rows["/world/vehicle/hull"]["Mesh3D:vertex_positions"][0]) == len(mesh.vertices)
    assert len(rows["/world/vehicle/axes"]["Arrows3D:vectors"][0]) == 3
    assert len(rows["/world/trajectory"]["LineStrips3D:strips"][0][0]) == n
    energy = np.array([row[0] for row in rows["/series/energy"]["Scalars:scalars"] if row is not None])
    np.testing.assert_allclose(energy, rotor_run.energy, rtol=1e-12)
    torque = np.array([row[0] for row in rows["/series/joints/rotor/torque"]["Scalars:scalars"] if row is not None])
    assert torque.shape == (n,) and np.allclose(torque, 0.8)
    for entity in ("/series/omega/z", "/series/v/x", "/series/impulse/Lz", "/series/joints/rotor/q",
                   "/series/joints/rotor/qdot"):
        assert len([r for r in rows[entity]["Scalars:scalars"] if r is not None]) == n, entity
    wz = np.array([row[0] for row in rows["/series/omega/z"]["Scalars:scalars"] if row is not None])
    np.testing.assert_allclose(wz, rotor_run.Omega[:, 2], rtol=1e-12, atol=1e-15)
    assert np.abs(wz[-1]) > 0.01  # the motor spins the hull the other way


def test_simulation_recording_of_a_free_kirchhoff_trajectory(tmp_path):
    from kirchhoff.dynamics import KirchhoffBody
    from kirchhoff.integrators import simulate

    JJ = SpatialInertia(np.diag([2.0, 3.0, 5.0, 11.0, 13.0, 17.0]))
    traj = simulate(KirchhoffBody(JJ), [0.3, 0.1, -0.2, 1.0, 0.0, 0.2], t_span=(0.0, 2.0), dt=0.05)
    rows = read_rrd(record_simulation(traj, tmp_path / "free.rrd"))
    assert "/world/vehicle/hull" not in rows and "/series/joints" not in " ".join(rows)
    px = np.array([row[0] for row in rows["/series/impulse/Px"]["Scalars:scalars"] if row is not None])
    np.testing.assert_allclose(px, traj.inertial_impulse[:, 3], rtol=1e-12)
    assert np.ptp(px) < 1e-6 * np.abs(px).max()  # conserved, as recorded


def test_convergence_plot_from_solver_runs_with_the_exact_sphere(tmp_path):
    studies = []
    for s in (1, 2, 3):
        m = trimesh.creation.icosphere(subdivisions=s, radius=1.0)
        studies.append((len(m.faces), bem.added_mass((np.asarray(m.vertices), np.asarray(m.faces)), rho=RHO).matrix))
    exact = np.zeros((6, 6))
    exact[3:, 3:] = np.eye(3) * RHO * 2.0 / 3.0 * np.pi  # rho V / 2
    orders = plots.convergence_orders(studies, exact, terms=[(3, 3), (4, 4), (5, 5)])
    assert all(1.5 < p < 2.7 for p in orders.values()), orders
    path = plots.plot_convergence(studies, tmp_path / "conv.png", exact, terms=[(3, 3), (4, 4), (5, 5)])
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    path = plots.plot_convergence(studies, tmp_path / "conv_self.png")  # against the finest mesh
    assert path.read_bytes().startswith(PNG_MAGIC)
    with pytest.raises(plots.PlotError, match="at least two"):
        plots.plot_convergence(studies[:1], tmp_path / "x.png")


def test_simulation_pngs(rotor_run, tmp_path):
    for fn in (plots.plot_trajectory, plots.plot_time_series, plots.plot_simulation):
        data = fn(rotor_run, tmp_path / f"{fn.__name__}.png").read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000, fn.__name__


def test_hull_png(sphere_solution, tmp_path):
    v, f, result, _ = sphere_solution
    data = plots.plot_hull_values(v, f, result.potentials[:, 3], tmp_path / "phi.png", label="phi_u (m per m/s)").read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    with pytest.raises(plots.PlotError, match="scale must be symmetric, diverging or linear"):
        plots.plot_hull_values(v, f, result.potentials[:, 3], tmp_path / "x.png", scale="log")
    assert not (tmp_path / "x.png").exists()


def test_run_plots_have_one_unit_each_with_joints_and_attitude(bodies_run):
    """The PNG panels: one unit per plot (no 'rad/s or m/s'), joint positions and attitude included."""
    _, run = bodies_run
    panels = plots._series_panels(plots._sim(run))
    units = [unit for _, unit, _ in panels]
    titles = [title for title, _, _ in panels]
    assert all(" or " not in t for t in titles), titles
    assert {"m/s", "rad/s", "rad", "m", "N m", "N", "J"} <= set(units)
    by_title = {t: [label for _, label in curves] for t, _, curves in panels}
    assert by_title["joint angle (rad)"] == ["spin q", "wheel q"]
    assert by_title["joint position (m)"] == ["slider q"]
    assert by_title["joint motor force (N)"] == ["slider torque"]
    assert "attitude, ZYX Euler angles (rad)" in by_title


def _solved_npz(sphere_solution, path):
    v, f, result, hull = sphere_solution
    if hasattr(result, "solution_arrays"):  # what `kbem added-mass --npz` writes
        arrays = result.solution_arrays(hull)
    else:
        arrays = dict(vertices=v, faces=f, potentials=result.potentials, point=result.point, rho=result.rho,
                      matrix=result.matrix)
    return save_npz_atomic(path, **arrays)


def test_kbem_view_solved_hull_and_simulation(sphere_solution, rotor_run, tmp_path, capsys):
    npz = _solved_npz(sphere_solution, tmp_path / "sphere.npz")
    assert main(["view", str(npz), "--motion", "0,0,0.2,1,0,0", "--png", str(tmp_path / "p.png"),
                 "--rrd", str(tmp_path / "s.rrd")]) == 0
    assert (tmp_path / "p.png").read_bytes().startswith(PNG_MAGIC)
    assert "/motion/streamlines" in read_rrd(tmp_path / "s.rrd")
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.3)
    run_npz = save_npz_atomic(tmp_path / "run.npz", **rotor_run.as_arrays(), hull_vertices=mesh.vertices,
                              hull_faces=mesh.faces)
    assert main(["view", str(run_npz)]) == 0  # default: run.rrd next to it
    rows = read_rrd(tmp_path / "run.rrd")
    assert len(rows["/world/vehicle"]["Transform3D:translation"]) == len(rotor_run.times)
    assert "/world/vehicle/hull" in rows
    assert main(["view", str(run_npz), "--png", str(tmp_path / "run.png")]) == 0
    assert (tmp_path / "run.png").read_bytes().startswith(PNG_MAGIC)


def test_kbem_view_errors(sphere_solution, tmp_path, capsys, monkeypatch):
    assert main(["view", str(tmp_path / "missing.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
    other = save_npz_atomic(tmp_path / "other.npz", a=np.zeros(3))
    assert main(["view", str(other)]) == 2
    assert "neither a solved hull" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    assert main(["view", str(tmp_path / "junk.npz")]) == 2
    assert "is not an NPZ file" in capsys.readouterr().err
    npz = _solved_npz(sphere_solution, tmp_path / "sphere.npz")
    for bad in ("1,2,3", "0,0,0,0,0,0", "a,b,c,d,e,f"):
        assert main(["view", str(npz), "--motion", bad]) == 2
        assert "--motion must be six numbers" in capsys.readouterr().err
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(npz), "--spawn", "--rrd", str(tmp_path / "never.rrd")]) == 2
    assert "no display" in capsys.readouterr().err and not (tmp_path / "never.rrd").exists()
    with pytest.raises(VizError, match="shape"):
        SolvedHull(np.zeros((4, 3)), np.zeros((4, 3), dtype=int), np.zeros((3, 6)), np.zeros(3), RHO)


def test_view_help_names_every_option_with_units(capsys):
    with pytest.raises(SystemExit):
        main(["view", "--help"])
    out = capsys.readouterr().out
    for option in ("--rrd", "--motion", "--png", "--spawn"):
        assert option in out
    assert "rad/s" in out and "m/s" in out and "Pa" in out


# ----------------------------------------------------------------------------- internal bodies drawn moving


@pytest.fixture(scope="module")
def bodies_run():
    """Two rotors (one eccentric, off O), a sliding mass and a locked mass, each driven hard enough to move."""
    from kirchhoff.actuators import Constant, Sine
    from kirchhoff.vehicle import InternalBody, Joint, Vehicle
    from kirchhoff.vehicle_sim import simulate

    hull = SpatialInertia.rigid_body(20.0, (0, 0, 0), np.diag([4.0, 6.0, 7.0]))
    fluid = SpatialInertia.from_blocks(np.diag([0.5, 1.0, 1.0]), np.zeros((3, 3)), np.diag([3.0, 8.0, 8.0]))
    bodies = (
        InternalBody("spin", Joint("revolute", (1, 0, 0)),
                     SpatialInertia.rigid_body(1.0, (0, 0, 0), np.diag([0.2, 0.1, 0.1]))),
        InternalBody("wheel", Joint("revolute", (0, 0, 1), point=(0.3, 0.0, 0.1)),
                     SpatialInertia.rigid_body(0.5, (0.35, 0.05, 0.1), np.diag([0.01, 0.01, 0.02]))),
        InternalBody("slider", Joint("prismatic", (0, 1, 0)),
                     SpatialInertia.rigid_body(2.0, (0.0, 0.1, -0.05), 1e-3 * np.eye(3))),
        InternalBody("ballast", Joint("locked"), SpatialInertia.rigid_body(3.0, (-0.2, 0.0, -0.1), 1e-2 * np.eye(3))),
    )
    vehicle = Vehicle(hull, fluid, bodies, point=(0.05, 0.0, 0.0))
    run = simulate(vehicle, [Constant("spin", 0.5), Constant("wheel", 0.05), Sine("slider", 4.0, 1.0)],
                   duration=1.0, dt=0.01, Omega0=[0.0, 0.0, 0.1, 0.3, 0.0, 0.0])
    return vehicle, run


def _rotation(axis, angle):
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_run_describes_its_bodies(bodies_run):
    vehicle, run = bodies_run
    assert run.body_names == ("spin", "wheel", "slider", "ballast")
    assert run.body_kinds == ("revolute", "revolute", "prismatic", "locked")
    np.testing.assert_allclose(run.body_points[1], [0.3, 0.0, 0.1])
    np.testing.assert_allclose(run.body_centers, [[0, 0, 0], [0.35, 0.05, 0.1], [0.0, 0.1, -0.05], [-0.2, 0, -0.1]],
                               atol=1e-12)
    np.testing.assert_allclose(run.body_masses, [1.0, 0.5, 2.0, 3.0])
    # radius of gyration about the joint axis through the centre of mass: sqrt(J_axial / m)
    np.testing.assert_allclose(run.body_radii, np.sqrt([0.2, 0.04, 1e-3 / 2.0, 1e-2 / 3.0]), rtol=1e-12)
    arrays = run.as_arrays()
    assert {"body_names", "body_kinds", "body_axes", "body_points", "body_centers", "body_masses",
            "body_radii"} <= set(arrays)


def test_recording_draws_every_internal_body_moving_with_its_joint(bodies_run, tmp_path):
    vehicle, run = bodies_run
    rows = read_rrd(record_simulation(run, tmp_path / "bodies.rrd"))
    n = len(run.times)
    bodies = sorted({e.split("/")[4] for e in rows if e.startswith("/world/vehicle/bodies/")})
    assert bodies == sorted(run.body_names)  # one entity per internal body, children of the moving hull
    for name in run.body_names:
        assert f"/world/vehicle/bodies/{name}/joint/shape" in rows, name
    assert "/world/vehicle/bodies/ballast/joint" not in rows  # locked: drawn, but has no motion
    for k, name in enumerate(run.body_names[:3]):
        j = run.joint(name)
        joint = rows[f"/world/vehicle/bodies/{name}/joint"]
        np.testing.assert_allclose(seconds(joint["time"]), run.times, atol=1e-9)
        # the exact joint coordinate at every logged step
        np.testing.assert_allclose([v[0] for v in joint["joint_q"]], run.q[:, j], rtol=1e-12, atol=1e-12)
        assert np.ptp(run.q[:, j]) > 0.05, name  # it does move
        frame = np.array(rows[f"/world/vehicle/bodies/{name}"]["Transform3D:translation"][0][0])
        if run.body_kinds[k] == "revolute":
            np.testing.assert_allclose(frame, run.body_points[k], atol=1e-7)
            rot = [v[0] for v in joint["Transform3D:rotation_axis_angle"]]
            assert len(rot) == n and len({r["angle"] for r in rot}) > n // 2  # the transform changes over time
            np.testing.assert_allclose([r["axis"] for r in rot], np.tile(run.body_axes[k], (n, 1)), atol=1e-7)
            angle = np.array([r["angle"] for r in rot])
            # rerun stores the angle as float32: it is the joint angle wrapped to (-pi, pi], rounded once
            wrapped = np.pi - np.remainder(np.pi - run.q[:, j], 2 * np.pi)
            np.testing.assert_array_equal(angle, wrapped.astype(np.float32).astype(float))
            assert np.all((angle > -np.pi - 1e-6) & (angle <= np.pi + 1e-6))
            np.testing.assert_allclose(np.cos(angle - run.q[:, j]), 1.0, atol=1e-12)
        else:
            np.testing.assert_allclose(frame, run.body_centers[k], atol=1e-7)
            shift = np.array([v[0] for v in joint["Transform3D:translation"]])
            exact = run.q[:, j, None] * run.body_axes[k]
            np.testing.assert_array_equal(shift, exact.astype(np.float32).astype(float))
    # composing the logged transforms puts the eccentric wheel's centre where the vehicle's kinematics does
    k = run.body_names.index("wheel")
    j = run.joint("wheel")
    rot = rows["/world/vehicle/bodies/wheel/joint"]["Transform3D:rotation_axis_angle"]
    angle = np.array([v[0]["angle"] for v in rot])
    p, c, O = run.body_points[k], run.body_centers[k], vehicle.point
    for i in (0, n // 2, n - 1):
        drawn = p + _rotation(run.body_axes[k], angle[i]) @ (c - p)
        R, b = vehicle.joint_transform(j, run.q[i, j])
        np.testing.assert_allclose(drawn, O + R @ (c - O) + b, atol=1e-6)
    # the disc is centred on the body, perpendicular to the axis, of the uniform disc's radius sqrt(2) k
    disc = np.array(rows["/world/vehicle/bodies/wheel/joint/shape"]["Mesh3D:vertex_positions"][0])
    rim = disc.reshape(-1, 3, 3)[:, 1]
    np.testing.assert_allclose(disc.reshape(-1, 3, 3)[:, 0], np.tile(c - p, (len(rim), 1)), atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(rim - (c - p), axis=1), np.sqrt(2.0) * run.body_radii[k], rtol=1e-6)
    np.testing.assert_allclose((rim - (c - p)) @ run.body_axes[k], 0.0, atol=1e-6)
    assert "/world/vehicle/bodies/slider/rail" in rows and "/world/vehicle/bodies/spin/axis" in rows
    # and the time series of the joints as before
    q = np.array([r[0] for r in rows["/series/joints/slider/q"]["Scalars:scalars"] if r is not None])
    np.testing.assert_allclose(q, run.q[:, run.joint("slider")], rtol=1e-12, atol=1e-15)


def test_body_meshes_and_npz_files_old_and_new(bodies_run, tmp_path, capsys):
    vehicle, run = bodies_run
    box = trimesh.creation.box(extents=(0.05, 0.3, 0.3))
    rows = read_rrd(record_simulation(run, tmp_path / "mesh.rrd", body_meshes={"spin": (box.vertices, box.faces)}))
    mesh = np.array(rows["/world/vehicle/bodies/spin/joint/mesh"]["Mesh3D:vertex_positions"][0])
    normals = np.array(rows["/world/vehicle/bodies/spin/joint/mesh"]["Mesh3D:vertex_normals"][0])
    centre = mesh.mean(axis=0)
    assert normals.shape == mesh.shape and np.all(np.sum(normals * (mesh - centre), axis=1) > 0)  # out of the box
    np.testing.assert_allclose(mesh, box.vertices - run.body_points[0], atol=1e-6)
    assert "/world/vehicle/bodies/spin/joint/shape" not in rows
    with pytest.raises(VizError, match="no body of"):
        record_simulation(run, tmp_path / "x.rrd", body_meshes={"rudder": (box.vertices, box.faces)})
    # `kbem simulate --out` files hold the bodies; `kbem view` draws them
    arrays = run.as_arrays()
    new = save_npz_atomic(tmp_path / "new.npz", **arrays)
    assert main(["view", str(new), "--rrd", str(tmp_path / "new.rrd")]) == 0
    rows = read_rrd(tmp_path / "new.rrd")
    angle = [v[0]["angle"] for v in rows["/world/vehicle/bodies/spin/joint"]["Transform3D:rotation_axis_angle"]]
    assert len(angle) == len(run.times)
    # a file written before the bodies were stored still loads: the hull moves, the joints are series only
    old = save_npz_atomic(tmp_path / "old.npz", **{k: v for k, v in arrays.items() if not k.startswith("body_")})
    assert main(["view", str(old), "--rrd", str(tmp_path / "old.rrd")]) == 0
    rows = read_rrd(tmp_path / "old.rrd")
    assert not any(e.startswith("/world/vehicle/bodies") for e in rows) and "/series/joints/spin/q" in rows
    # bodies that do not belong to the run are refused
    from pipelines.viz_rerun import BodyDrawing, SimulationData

    with pytest.raises(VizError, match="no joint coordinate named"):
        SimulationData(run.times, run.poses, run.Omega, run.energy, bodies=(
            BodyDrawing("spin", "revolute", (1, 0, 0), (0, 0, 0), (0, 0, 0), 1.0, 0.4),))


def test_underwater_screw_recording_turns_its_propeller_and_rotors(tmp_path, capsys):
    from pathlib import Path

    toml = Path(__file__).resolve().parents[1] / "examples" / "underwater_screw.toml"
    out = tmp_path / "screw.npz"
    assert main(["simulate", str(toml), "--duration", "2", "--out", str(out), "--rrd", str(tmp_path / "s.rrd")]) == 0
    with np.load(out) as npz:
        q, names = npz["q"], list(npz["joint_names"])
    rows = read_rrd(tmp_path / "s.rrd")
    assert names == ["propeller", "roll_rotor", "pitch_rotor", "yaw_rotor"]
    assert "/world/vehicle/bodies/propeller/joint/shape" in rows  # a ring: the massless shell
    for j, name in enumerate(names):
        joint = rows[f"/world/vehicle/bodies/{name}/joint"]
        np.testing.assert_allclose([v[0] for v in joint["joint_q"]], q[:, j], rtol=1e-12, atol=1e-12)
    spin = [v[0]["angle"] for v in rows["/world/vehicle/bodies/propeller/joint"]["Transform3D:rotation_axis_angle"]]
    assert len(set(spin)) > len(spin) // 2 and np.abs(q[-1, 0]) > 1.0  # spun up by the motor


def test_body_names_are_escaped_into_entity_paths(tmp_path):
    from pipelines.viz_rerun import BodyDrawing, SimulationData

    times = np.linspace(0.0, 1.0, 5)
    poses = np.tile(np.eye(4), (5, 1, 1))
    q = np.linspace(0.0, 4.0, 5)
    sim = SimulationData(times, poses, np.zeros((5, 6)), np.ones(5), joint_names=("roll rotor",), q=q,
                         bodies=(BodyDrawing("roll rotor", "revolute", (2, 0, 0), (0, 0, 0), (0, 0, 0), 1.0, 0.3),))
    rows = read_rrd(record_simulation(sim, tmp_path / "esc.rrd"))
    joint = rows[r"/world/vehicle/bodies/roll\ rotor/joint"]
    np.testing.assert_array_equal([v[0] for v in joint["joint_q"]], q)
    np.testing.assert_allclose([v[0]["axis"] for v in joint["Transform3D:rotation_axis_angle"]], [[1, 0, 0]] * 5)
    assert r"/series/joints/roll\ rotor/q" in rows


# ----------------------------------------------------------------------------- scenario bodies drawn with their meshes

MESH_SCENARIO = """\
[vehicle]
name = "two screw shells"
point = [0.1, 0.0, 0.05]              # O off the origin: the poses place O, the meshes are in hull coordinates

[hull.rigid]
mass = 30.0
inertia = [2.0, 5.0, 5.0]
[hull.fluid]
generator = "sphere"
panels = 300
[hull.fluid.params]
radius = 0.4

[[bodies]]
name = "shell"                        # generated: as generated, on the x axis through the origin
joint = "revolute"
axis = [1.0, 0.0, 0.0]
[bodies.fluid]
generator = "screw_shell"
panels = 300
[bodies.fluid.params]
length = 1.0
radius = 0.2
lobe_amplitude = 0.08

[[bodies]]
name = "side_shell"                   # a mesh file off O and off the origin, turning about its own axis
joint = "revolute"
axis = [0.0, 0.0, 1.0]
point = CENTRE
[bodies.fluid]
mesh = "side.ply"

[[bodies]]
name = "rotor"                        # numbers only: the generic disc
joint = "revolute"
axis = [0.0, 1.0, 0.0]
[bodies.rigid]
mass = 2.0
inertia = [0.1, 0.2, 0.1]

[[actuators]]
type = "constant"
joint = "shell"
level = 0.05

[[actuators]]
type = "constant"
joint = "side_shell"
level = -0.05

[[actuators]]
type = "constant"
joint = "rotor"
level = 0.2

[initial]
rotation = [0.1, -0.2, 0.3]
position = [1.0, 2.0, -0.5]
omega = [0.2, 0.1, -0.1]
velocity = [0.3, 0.0, 0.1]

[simulation]
duration = 0.5
dt = 0.01
"""


def test_scenario_bodies_from_the_bem_are_drawn_with_their_meshes_where_the_vehicle_puts_them(tmp_path):
    import hulls
    from pipelines.scenario import load_scenario

    shell = hulls.generate("screw_shell", panels=300, length=0.6, radius=0.15, lobe_amplitude=0.05)
    x_to_z = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # the shell's axis x onto z
    moved = shell.vertices @ x_to_z.T + [0.2, 0.45, -0.1]
    trimesh.Trimesh(moved, shell.faces, process=False).export(tmp_path / "side.ply")
    side = hulls.load_hull(tmp_path / "side.ply")
    centre = side.vertices.mean(axis=0)
    path = tmp_path / "s.toml"
    path.write_text(MESH_SCENARIO.replace("CENTRE", repr(centre.tolist())))
    s = load_scenario(path)
    # the scenario keeps the meshes of the BEM tensors, in the file's (= hull) coordinates
    assert sorted(s.body_meshes) == ["shell", "side_shell"] and s.hull_mesh is not None
    np.testing.assert_array_equal(s.body_meshes["side_shell"][0], side.vertices)
    np.testing.assert_array_equal(s.body_meshes["side_shell"][1], side.faces)

    npz, rrd = tmp_path / "run.npz", tmp_path / "run.rrd"
    assert main(["simulate", str(path), "--out", str(npz), "--rrd", str(rrd)]) == 0
    with np.load(npz) as f:
        arrays = {k: f[k] for k in f.files}
    run_q, names, centres = arrays["q"], list(arrays["joint_names"]), arrays["body_centers"]
    np.testing.assert_array_equal(arrays["point"], [0.1, 0.0, 0.05])
    O = s.vehicle.point
    assert main(["view", str(npz), "--rrd", str(tmp_path / "view.rrd")]) == 0
    for rows in (read_rrd(rrd), read_rrd(tmp_path / "view.rrd")):  # `kbem view` of the NPZ draws the same
        tf = rows["/world/vehicle"]
        T = np.array([v[0] for v in tf["Transform3D:translation"]])
        R = np.array([v[0] for v in tf["Transform3D:mat3x3"]]).reshape(-1, 3, 3).transpose(0, 2, 1)
        assert len(T) == len(arrays["times"])
        hull = np.array(rows["/world/vehicle/hull"]["Mesh3D:vertex_positions"][0])
        assert hull.shape == s.hull_mesh[0].shape
        for name in ("shell", "side_shell"):
            k, j = names.index(name), s.vehicle.joint_names.index(name)
            vertices = s.body_meshes[name][0]
            entity = f"/world/vehicle/bodies/{name}"
            mesh = np.array(rows[f"{entity}/joint/mesh"]["Mesh3D:vertex_positions"][0])
            assert mesh.shape == vertices.shape and f"{entity}/joint/shape" not in rows
            origin = np.array(rows[entity]["Transform3D:translation"][0][0])
            rot = rows[f"{entity}/joint"]["Transform3D:rotation_axis_angle"]
            axis, angle = np.array(rot[0][0]["axis"]), np.array([v[0]["angle"] for v in rot])
            # the body's centre as the vehicle defines it (the joint point of a massless shell) is the
            # mesh centroid, in float64 hull coordinates
            np.testing.assert_allclose(vertices.mean(axis=0), centres[k], atol=1e-9)
            for i in (0, len(T) // 2, len(T) - 1):
                in_hull = origin + mesh @ _rotation(axis, angle[i]).T  # the composed logged transforms
                drawn = in_hull @ R[i].T + T[i]
                Rj, bj = s.vehicle.joint_transform(j, run_q[i, j])  # the vehicle's kinematics, float64
                g = arrays["poses"][i]
                exact = (O + (vertices - O) @ Rj.T + bj - O) @ g[:3, :3].T + g[:3, 3]
                np.testing.assert_allclose(drawn, exact, atol=2e-6)  # rerun stores float32
                if i == 0:
                    np.testing.assert_allclose(in_hull.mean(axis=0), centres[k], atol=1e-6)
            assert np.ptp(run_q[:, j]) > 0.05  # it turns
        assert "/world/vehicle/bodies/rotor/joint/shape" in rows  # numbers only: the generic disc
        assert "/world/vehicle/bodies/rotor/joint/mesh" not in rows
    # an NPZ without the meshes (written before they were stored) draws the generic shapes
    old = save_npz_atomic(tmp_path / "old.npz", **{k: v for k, v in arrays.items()
                                                   if not k.startswith(("body_mesh_", "hull_", "point"))})
    assert main(["view", str(old), "--rrd", str(tmp_path / "old.rrd")]) == 0
    rows = read_rrd(tmp_path / "old.rrd")
    assert "/world/vehicle/bodies/shell/joint/shape" in rows and "/world/vehicle/bodies/shell/joint/mesh" not in rows


# ----------------------------------------------------------------------------- layout of a simulation recording


def test_simulation_layout_plots_one_unit_each_and_only_informative_series(tmp_path):
    """A run whose v_y is rounding noise (1e-17 m/s beside v_x = 0.1 m/s), whose attitude never changes
    and whose slider motor is idle: those are recorded but not plotted; each plot has one unit."""
    from pipelines.viz_rerun import BodyDrawing, SimulationData

    n = 60
    t = np.linspace(0.0, 6.0, n)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = 0.1 * t
    vel = np.zeros((n, 6))
    vel[:, 3], vel[:, 4], vel[:, 0] = 0.1, 1e-17 * np.sin(t), 0.3 * np.sin(t)
    q = np.stack([2.0 * t, 0.01 * t], axis=1)
    qdot = np.stack([np.full(n, 2.0), np.full(n, 0.01)], axis=1)
    torques = np.stack([np.ones(n), np.zeros(n)], axis=1)
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    bodies = (BodyDrawing("rotor", "revolute", (1, 0, 0), (0, 0, 0), (0, 0, 0), 1.0, 0.2),
              BodyDrawing("slider", "prismatic", (0, 1, 0), (0, 0, 0), (0, 0, 0), 1.0, 0.0))
    sim = SimulationData(t, poses, vel, 0.5 * t, np.zeros((n, 6)), ("rotor", "slider"), q, qdot, torques,
                         vertices=mesh.vertices, faces=mesh.faces, bodies=bodies, motor_work=0.5 * t)
    path = record_simulation(sim, tmp_path / "layout.rrd")
    layout = read_blueprint(path)
    plotted = {v["name"]: sorted(v["contents"]) for v in layout["views"] if v["class"] == "TimeSeries"}
    assert plotted == {
        "velocity of O, hull axes (m/s)": ["/series/v/x"],
        "angular rate of the hull, hull axes (rad/s)": ["/series/omega/x"],
        "joint angle (rad)": ["/series/joints/rotor/q"],
        "joint rotor rate (rad/s)": ["/series/joints/rotor/qdot"],
        "joint motor torque (N m)": ["/series/joints/rotor/torque"],
        "joint position (m)": ["/series/joints/slider/q"],
        "joint slider speed (m/s)": ["/series/joints/slider/qdot"],
        "energy T and work W (J)": ["/series/energy", "/series/motor_work"],
    }
    rows = read_rrd(path)
    for entity in ("/series/v/y", "/series/attitude/roll", "/series/joints/slider/torque", "/series/impulse/Px"):
        assert entity in rows  # recorded all the same
    # the 3-D view follows the vehicle; the hull is shaded (vertex normals) and see-through
    (world,) = [v for v in layout["views"] if v["class"] == "3D"]
    assert world["origin"] == "/world" and world["tracking_entity"] == ["/world/vehicle"]
    hull = rows["/world/vehicle/hull"]
    pos, nrm = np.array(hull["Mesh3D:vertex_positions"][0]), np.array(hull["Mesh3D:vertex_normals"][0])
    assert nrm.shape == pos.shape and np.min(np.sum(nrm * pos, axis=1) / 0.5) > 0.97  # outward, smooth
    assert 0 < int(hull["Mesh3D:albedo_factor"][0][0]) & 255 < 255
    # each body labelled once, at its own place (two bodies at one point do not share a label)
    labels = {e: np.array(rows[e]["Points3D:positions"][0][0]) for e in rows if e.endswith("/label")}
    assert sorted(labels) == ["/world/vehicle/bodies/rotor/label", "/world/vehicle/bodies/slider/label"]
    assert np.linalg.norm(np.subtract(*labels.values())) > 0.1


def test_attitude_angles_are_the_zyx_euler_angles_unwrapped():
    from pipelines.viz_rerun import attitude_angles

    def rot(axis, a):
        return _rotation(np.eye(3)[axis], a)

    roll = np.linspace(0.0, 9.0, 40)  # past 2 pi: unwrapped, not folded back
    poses = np.tile(np.eye(4), (40, 1, 1))
    poses[:, :3, :3] = [rot(2, 0.3) @ rot(1, -0.2) @ rot(0, r) for r in roll]
    att = attitude_angles(poses)
    np.testing.assert_allclose(att[:, 0], roll, atol=1e-12)
    np.testing.assert_allclose(att[:, 1:], np.tile([-0.2, 0.3], (40, 1)), atol=1e-12)


def test_the_built_in_underwater_screw_is_drawn_with_a_shell_around_its_rotors():
    """`kbem simulate --example underwater-screw` has numbers, not meshes, for its tensors; its propeller
    is drawn as a screw shell large enough to hold the three rotors (uniform discs of their inertia)."""
    from pipelines.scenario import example_scenario

    s = example_scenario("underwater-screw")
    vertices, faces = s.body_meshes["propeller"]
    assert faces.shape[1] == 3 and len(faces) > 500
    radial = np.linalg.norm(vertices[:, 1:], axis=1)
    for body in s.vehicle.bodies:
        if body.name.endswith("_rotor"):
            J = body.rigid.matrix[:3, :3]
            disc = np.sqrt(2.0 * (body.joint.axis @ J @ body.joint.axis) / body.rigid.matrix[3, 3])
            assert disc < radial.max(), body.name
    np.testing.assert_allclose(s.vehicle.bodies[0].fluid.matrix[3, 3], 10.0)  # the dynamics keep the thesis' numbers


def test_motion_title_names_the_motion_in_words():
    from pipelines.viz_rerun import motion_title

    assert motion_title(None) == "surge 1 m/s"
    assert motion_title([0, 0, 0.2, 1, 0, -0.5]) == "yaw 0.2 rad/s + surge 1 m/s + heave -0.5 m/s"
    with pytest.raises(VizError, match="not all zero"):
        motion_title(np.zeros(6))


def test_bem_screw_vehicle_recording_plots_forward_speed_and_roll_rate(tmp_path):
    """examples/bem_screw_vehicle.toml (coarser and shorter): the screw moves along its axis with no
    external force, so the plots show v_x and the hull's roll rate omega_x, not the ~1e-17 noise of the
    other components; the shell is drawn with its own mesh, shaded."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "examples" / "bem_screw_vehicle.toml").read_text()
    assert "panels = 3000" in text and "duration = 30.0" in text
    scenario = tmp_path / "screw.toml"
    scenario.write_text(text.replace("panels = 3000", "panels = 400").replace("duration = 30.0", "duration = 3.0"))
    rrd = tmp_path / "screw.rrd"
    assert main(["simulate", str(scenario), "--rrd", str(rrd)]) == 0
    plotted = {v["name"]: v["contents"] for v in read_blueprint(rrd)["views"] if v["class"] == "TimeSeries"}
    assert plotted["velocity of O, hull axes (m/s)"] == ["/series/v/x"]
    assert plotted["angular rate of the hull, hull axes (rad/s)"] == ["/series/omega/x"]
    rows = read_rrd(rrd)
    vx = np.array([r[0] for r in rows["/series/v/x"]["Scalars:scalars"] if r is not None])
    vy = np.array([r[0] for r in rows["/series/v/y"]["Scalars:scalars"] if r is not None])
    assert vx[-1] > 1e-3 and np.abs(vy).max() < 1e-9 * vx[-1]  # forward, and the rest is rounding
    shell = rows["/world/vehicle/bodies/shell/joint/mesh"]
    assert len(shell["Mesh3D:vertex_normals"][0]) == len(shell["Mesh3D:vertex_positions"][0])
