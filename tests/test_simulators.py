"""kbem export: each simulator's file read back and run by that simulator's own library or equations.

What is checked, per target:
* every target: seed order -> file -> seed order returns the tensor, and the kinetic energy
  1/2 Omega^T JJ Omega of random twists is the same after the change of point (eq. 2.17) and axes;
* gazebo: the SDF parsed with ElementTree and given to DART (dartpy) as gz-physics does (a welded child body
  whose spatial tensor is the added mass, rotations first): a force on a 100 kg body gives kbem's Kirchhoff
  acceleration (eq. 2.23) to 1e-9;
* gazebo-plugin, uuv-simulator: the wrench those plugins compute from the parsed numbers (Hydrodynamics.cc,
  HydrodynamicModel.cc, FRD conversion included) is kbem's fluid wrench in Gazebo's link frame;
* mss/pvs: the .mat read by scipy.io, the .py executed; Fossen's C_A(nu) (MSS m2c.m, eq. 6.43 of Fossen 2011)
  gives kbem's ad* term in the same axes;
* wamit, capytaine-netcdf: Capytaine's own .1 writer fed with kbem's dataset writes the same numbers; Capytaine's
  solve on the same mesh agrees with the exported file to the panel methods' difference;
* MuJoCo's ellipsoid fluid model: virtual mass and inertia equal Lamb's and kbem's BEM ellipsoid, and its
  added-mass forces equal -ad*_Omega (JJ Omega).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from kirchhoff.dynamics import KirchhoffBody
from kirchhoff.inertia import SpatialInertia
from kirchhoff.se3 import ad_star, hat
from pipelines import simulators as sim
from pipelines.cli import main

RTOL = 1e-9  # double-precision round trips through text (repr) and small 6x6 solves


def _random_fluid(rng, point=(0.0, 0.0, 0.0)) -> SpatialInertia:
    """A symmetric positive definite 6x6 with every entry non-zero (D too), seed order, kg / kg m / kg m^2."""
    X = rng.normal(size=(6, 6))
    A = 30.0 * X @ X.T + np.diag([40.0, 300.0, 250.0, 120.0, 900.0, 800.0])
    return SpatialInertia(A, point, 1025.0, "fluid")


def _source(t: SpatialInertia, centroid=(0.31, -0.07, 0.12), error=None) -> sim.Source:
    rigid = SpatialInertia.rigid_body(100.0, (0.02, 0.0, 0.01), (6.0, 20.0, 21.0))
    return sim.Source(t, "test tensor", "test hull", 1234, "direct", "none", np.array(centroid), error,
                      "test estimate", rigid=rigid)


def _seed_from_file(target: str, content, prep) -> np.ndarray:
    """Read a written export back to the seed-order tensor (target axes, target point)."""
    if target == "gazebo":
        return sim.marine_to_seed(sim.fluid_added_mass_from_sdf(content))
    if target == "gazebo-plugin":
        return sim.marine_to_seed(-sim.hydrodynamics_from_sdf(content))
    if target == "uuv-simulator":
        return sim.marine_to_seed(sim.uuv_added_mass_from_xml(content))
    if target == "mss":
        numbers = re.search(r"MA = \[(.*?)\];", content, re.DOTALL).group(1).replace(";", " ").split()
        return sim.marine_to_seed(np.array([float(x) for x in numbers]).reshape(6, 6))
    if target == "pvs":
        namespace: dict = {}
        exec(content, namespace)  # noqa: S102 - the snippet is Python: run it as a PVS vehicle module would
        return sim.marine_to_seed(namespace["MA"])
    if target == "modelica":
        values = dict(re.findall(r"parameter Real (\w+)\(unit=\"[^\"]+\"\) = ([^;]+);", content))
        from kirchhoff.inertia import SNAME_NAMES

        return sim.marine_to_seed(-np.array([[float(values[n]) for n in row] for row in SNAME_NAMES]))
    if target == "wamit":
        blocks = sim.read_wamit_1(content, prep.rho, 2.5)
        assert set(blocks) == {-1.0, 0.0}
        np.testing.assert_array_equal(blocks[-1.0], blocks[0.0])  # no free surface: zero = infinite frequency
        return sim.marine_to_seed(blocks[0.0])
    if target == "fmu":
        pytest.importorskip("pythonfmu")
        namespace = {}
        exec(content, namespace)  # noqa: S102 - the FMU's slave script, as pythonfmu loads it
        rigid = prep.source.rigid.about(prep.point_mesh).rotated(prep.rotation)
        return namespace["JJ"] - rigid.matrix
    if target == "capytaine-netcdf":
        A = content["added_mass"].sel(omega=np.inf).transpose("influenced_dof", "radiating_dof")
        assert list(A["influenced_dof"].values) == list(sim.CAPYTAINE_DOFS)
        return sim.marine_to_seed(A.values)
    raise AssertionError(target)


@pytest.mark.parametrize("target", list(sim.TARGETS))
@pytest.mark.parametrize("frame", ["FLU", "RFU", "BRU"])
def test_round_trip_and_energy(rng, target, frame):
    """Seed -> target file -> seed, and the kinetic energy of the same motion in both descriptions."""
    t = _random_fluid(rng, point=(0.2, -0.1, 0.05))
    source = _source(t)
    prep = sim.prepare(source, target, point="0.4,0.3,-0.2", frame=frame)
    content = sim.render(prep, length=2.5)
    back = _seed_from_file(target, content, prep)
    np.testing.assert_allclose(back, 0.5 * (prep.tensor.matrix + prep.tensor.matrix.T), rtol=0,
                               atol=RTOL * np.abs(back).max())
    # the same rigid motion: Omega = (w, v_O) about the source point in mesh axes -> about P in target axes
    Q = sim.parse_frame(frame)
    if prep.target.axes == "FRD":
        Q = sim.FRD_FROM_FLU @ Q
    P = np.array([0.4, 0.3, -0.2])
    for _ in range(5):
        Om = rng.normal(size=6)
        w, v_O = Om[:3], Om[3:]
        v_P = v_O + np.cross(w, P - t.point)
        Om_target = np.concatenate([Q @ w, Q @ v_P])
        np.testing.assert_allclose(0.5 * Om_target @ back @ Om_target, t.energy(Om), rtol=RTOL)


def test_frame_letters_map_axes():
    np.testing.assert_array_equal(sim.parse_frame("FLU"), np.eye(3))
    # mesh x right, y forward, z up: x_FLU = (y_mesh, -x_mesh, z_mesh)
    np.testing.assert_array_equal(sim.parse_frame("rfu") @ [1.0, 2.0, 3.0], [2.0, -1.0, 3.0])
    with pytest.raises(sim.SimulatorExportError, match="left-handed"):
        sim.parse_frame("FRU")
    with pytest.raises(sim.SimulatorExportError, match="names one direction twice"):
        sim.parse_frame("FFU")
    with pytest.raises(sim.SimulatorExportError, match="three letters"):
        sim.parse_frame("xyz")


def test_frd_is_T_A_T(rng):
    """A_FRD = T A_FLU T with T = diag(1,-1,-1,1,-1,-1) in the marine order (DESIGN.md)."""
    source = _source(_random_fluid(rng))
    flu = sim.prepare(source, "gazebo", point="origin").marine
    frd = sim.prepare(source, "mss", point="origin").marine
    T = np.diag([1.0, -1, -1, 1, -1, -1])
    np.testing.assert_allclose(frd, T @ flu @ T, rtol=0, atol=1e-12 * np.abs(flu).max())


def test_error_estimate_follows_the_entries(rng):
    """An axis flip only permutes and signs entries: the bound is the same per-entry estimate; a shift adds the
    moved M's contribution to D, the bound covers |D_A - D_O| = |(r x) M| when the whole error sits in M."""
    t = _random_fluid(rng)
    E = np.zeros((6, 6))
    E[3:, 3:] = 0.01 * np.abs(t.M)
    flu = sim.prepare(_source(t, error=E), "gazebo", point="origin")
    np.testing.assert_allclose(flu.error_estimate, E)
    r = np.array([0.5, -0.3, 0.2])
    moved = sim.prepare(_source(t, error=E), "gazebo", point=r)
    perturbed = SpatialInertia(t.matrix + np.pad(0.01 * t.M, ((3, 0), (3, 0))), t.point, t.rho)
    actual = np.abs(perturbed.about(r).matrix - t.about(r).matrix)
    assert np.all(actual <= moved.error_estimate * (1 + 1e-12) + 1e-12)
    assert "test estimate of the diagonal" in sim.gazebo_snippet(moved)


# ------------------------------------------------------------------ Gazebo + DART
def test_gazebo_sdf_in_dart_matches_kirchhoff(rng):
    """The parsed <fluid_added_mass> on a DART body, as gz-physics sets it, accelerates like kbem's Kirchhoff body."""
    import xml.etree.ElementTree as ET

    dart = pytest.importorskip("dartpy")
    t = _random_fluid(rng, point=(0.3, 0.0, -0.1))
    link_origin = np.array([0.1, -0.2, 0.05])
    prep = sim.prepare(_source(t), "gazebo", point=link_origin)
    sdf = sim.gazebo_snippet(prep)
    root = ET.fromstring(sdf)
    assert root.tag == "fluid_added_mass" and [e.tag for e in root] == list(sim.GAZEBO_TAGS)
    marine = sim.fluid_added_mass_from_sdf(sdf)
    # gz-physics dartsim AddedMassFeatures.cc: swap the blocks (rotations first) and weld a body with that
    # spatial tensor to the link's body node
    featherstone = np.block([[marine[3:, 3:], marine[3:, :3]], [marine[:3, 3:], marine[:3, :3]]])
    mass, com, inertia = 100.0, np.array([0.04, -0.02, 0.03]), np.array([[6.0, 0.3, -0.2], [0.3, 20.0, 0.1], [-0.2, 0.1, 21.0]])
    skel = dart.dynamics.Skeleton("vehicle")
    _, body = skel.createFreeJointAndBodyNodePair()
    rigid = dart.dynamics.Inertia()
    rigid.setMass(mass)
    rigid.setLocalCOM(com)
    rigid.setMoment(inertia)
    body.setInertia(rigid)
    _, fluid_body = body.createWeldJointAndBodyNodePair()
    fluid = dart.dynamics.Inertia()
    fluid.setSpatialTensor(featherstone)  # DART warns that it is not a rigid body's tensor; it keeps it whole
    fluid_body.setInertia(fluid)
    skel.setGravity(np.zeros(3))
    total = SpatialInertia.rigid_body(mass, com, inertia, point=(0, 0, 0)) + SpatialInertia(prep.tensor.matrix, (0, 0, 0))
    kirchhoff = KirchhoffBody(total)
    for Om in (np.zeros(6), rng.normal(size=6)):
        W = np.concatenate([rng.normal(size=3) * 20.0, rng.normal(size=3) * 100.0])  # (moment about link origin, force)
        skel.setVelocities(Om)
        body.clearExternalForces()
        body.addExtForce(W[3:], np.zeros(3), True, True)
        body.addExtTorque(W[:3], True)
        skel.computeForwardDynamics()
        a_dart = np.asarray(body.getSpatialAcceleration())  # dV/dt of the body twist in body axes, (alpha, a)
        a_kbem = kirchhoff.acceleration(0.0, np.eye(4), Om, extra_wrench=W)
        np.testing.assert_allclose(a_dart, a_kbem, rtol=0, atol=RTOL * np.abs(a_kbem).max())


def test_gazebo_plugin_wrench_is_kbem_fluid_wrench(rng):
    """Hydrodynamics.cc: force = Ma * stateDot (SNAME Ma = -A) is kbem's -JJ_f dOmega/dt; all 36 tags present."""
    import xml.etree.ElementTree as ET

    t = _random_fluid(rng)
    prep = sim.prepare(_source(t), "gazebo-plugin", point="origin")
    text = sim.gazebo_plugin_snippet(prep, link_name="hull")
    root = ET.fromstring(text)
    assert root.get("name") == "gz::sim::systems::Hydrodynamics" and root.findtext("link_name") == "hull"
    assert len([e for e in root if "Dot" in e.tag]) == 36
    assert float(root.findtext("water_density")) == 1025.0
    Ma = sim.hydrodynamics_from_sdf(text)
    dOm = rng.normal(size=6)  # seed order, link axes
    state_dot = dOm[[3, 4, 5, 0, 1, 2]]
    force_plugin = Ma @ state_dot  # (force, torque): -kAmassVec with kAmassVec = -Ma stateDot, negated again
    fluid_kbem = -prep.tensor.matrix @ dOm  # (moment, force)
    np.testing.assert_allclose(force_plugin, fluid_kbem[[3, 4, 5, 0, 1, 2]], rtol=0, atol=RTOL * np.abs(fluid_kbem).max())
    with pytest.raises(sim.SimulatorExportError, match="link-name"):
        sim.gazebo_plugin_snippet(prep, link_name="a<b")


def _fossen_CA(MA: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Fossen (2011) eq. 6.43, as MSS m2c.m, PythonVehicleSimulator gnc.m2c and UUV Simulator compute it."""
    M = 0.5 * (MA + MA.T)
    a = M[:3, :] @ nu
    b = M[3:, :] @ nu
    C = np.zeros((6, 6))
    C[:3, 3:] = -hat(a)
    C[3:, :3] = -hat(a)
    C[3:, 3:] = -hat(b)
    return C


def test_uuv_plugin_wrench_in_gazebo_frame(rng):
    """HydrodynamicModel.cc (HMFossen): velocities to NED with ToNEDConvention, tau = -Ma nudot - Ca nu, back with
    FromNEDConvention: the wrench in Gazebo's link frame is kbem's fluid wrench -(JJ dOmega + ad*_Omega JJ Omega)."""
    t = _random_fluid(rng)
    cog = np.array([0.05, 0.0, -0.03])
    prep = sim.prepare(_source(t), "uuv-simulator", point=cog)
    text = sim.uuv_snippet(prep)
    Ma = sim.uuv_added_mass_from_xml(text)
    fluid_flu = t.about(cog)  # Gazebo link frame (FLU) about the CoG
    ned = np.array([1.0, -1.0, -1.0])
    for _ in range(3):
        Om, dOm = rng.normal(size=6), rng.normal(size=6)  # seed order, FLU
        vel = np.concatenate([ned * Om[3:], ned * Om[:3]])
        acc = np.concatenate([ned * dOm[3:], ned * dOm[:3]])
        tau = -Ma @ acc - _fossen_CA(Ma, vel) @ vel
        plugin = np.concatenate([ned * tau[3:], ned * tau[:3]])  # (torque, force) in FLU, seed order
        kbem = -(fluid_flu.matrix @ dOm + ad_star(Om) @ fluid_flu.matrix @ Om)
        np.testing.assert_allclose(plugin, kbem, rtol=0, atol=RTOL * np.abs(kbem).max())


# ------------------------------------------------------------------ Fossen: MSS and PythonVehicleSimulator
def test_mss_mat_and_coriolis(rng, tmp_path):
    """The .mat read back by scipy.io; C_A(nu) nu from it is kbem's ad*_Omega (JJ Omega) in FRD, marine order."""
    scipy_io = pytest.importorskip("scipy.io")
    t = _random_fluid(rng)
    prep = sim.prepare(_source(t), "mss")
    out = tmp_path / "vehicle.mat"
    assert sim.export(prep, out) is None
    mat = scipy_io.loadmat(out)
    MA = mat["MA"]
    assert mat["rho"].item() == 1025.0 and str(mat["order"][0]) == "u v w p q r"
    np.testing.assert_allclose(mat["r_CO"].ravel(), [0.31, -0.07, 0.12])
    np.testing.assert_array_equal(MA, prep.marine)
    for _ in range(5):
        Om = rng.normal(size=6)  # seed order, FRD, about the CO
        nu = Om[[3, 4, 5, 0, 1, 2]]
        fossen = _fossen_CA(MA, nu) @ nu
        kbem = (ad_star(Om) @ prep.tensor.matrix @ Om)[[3, 4, 5, 0, 1, 2]]
        np.testing.assert_allclose(fossen, kbem, rtol=0, atol=RTOL * np.abs(kbem).max())
        assert abs(nu @ _fossen_CA(MA, nu) @ nu) < 1e-9 * np.abs(kbem).max()  # C_A is skew: no work
    m_text = sim.export(prep)
    assert m_text.startswith("% kbem export, target mss") and "MA = [" in m_text


def test_pvs_literal_runs(rng):
    t = _random_fluid(rng)
    prep = sim.prepare(_source(t), "pvs", point="origin")
    namespace: dict = {}
    exec(sim.pvs_literal(prep), namespace)  # noqa: S102 - running the exported snippet is the check
    np.testing.assert_array_equal(namespace["MA"], prep.marine)
    assert namespace["rho"] == 1025.0


def test_modelica_record_units_and_names(rng):
    prep = sim.prepare(_source(_random_fluid(rng)), "modelica")
    text = sim.modelica_record(prep, name="Remus")
    assert re.search(r"^record Remus ", text, re.MULTILINE) and text.rstrip().endswith("end Remus;")
    assert 'parameter Real X_udot(unit="kg") = ' in text and 'parameter Real N_rdot(unit="kg.m2")' in text
    assert 'parameter Real X_pdot(unit="kg.m")' in text and 'parameter Real K_udot(unit="kg.m")' in text
    assert float(re.search(r"X_udot\(unit=\"kg\"\) = ([^;]+);", text).group(1)) == -prep.marine[0, 0]
    with pytest.raises(sim.SimulatorExportError, match="identifier"):
        sim.modelica_record(prep, name="1bad")


# ------------------------------------------------------------------ WAMIT and Capytaine
def test_wamit_nondimensional_by_k(rng):
    """Abar_ij = A_ij / (rho L^k): k = 3 (translations), 4 (mixed), 5 (rotations); modes 1..6 = surge..yaw."""
    prep = sim.prepare(_source(_random_fluid(rng)), "wamit")
    L = 2.0
    lines = [line.split() for line in sim.wamit_1(prep, L).splitlines()]
    assert len(lines) == 72 and {float(x[0]) for x in lines} == {-1.0, 0.0}
    A = prep.marine
    for per, i, j, abar in lines:
        i, j = int(i) - 1, int(j) - 1
        k = 3 + (i >= 3) + (j >= 3)
        assert float(abar) == pytest.approx(A[i, j] / (1025.0 * L**k), rel=1e-15)
    with pytest.raises(sim.SimulatorExportError, match="ULEN"):
        sim.wamit_1(prep, -1.0)


@pytest.fixture(scope="module")
def small_ellipsoid():
    """A 300-panel ellipsoid and kbem's BEM tensor about its centre (seed order)."""
    import bem
    import hulls
    from pipelines.report import added_mass_json

    hull = hulls.generate("ellipsoid", axes=(1.0, 0.5, 0.4), panels=300)
    result = bem.added_mass(hull, rho=1025.0, point=(0.0, 0.0, 0.0), symmetry="none")
    return hull, sim.source_from_result_json(added_mass_json(result, hull), "small ellipsoid")


def _capytaine_added_mass(hull, rotation_center, rho=1025.0):
    """Capytaine's 6x6 (marine order, [influenced, radiating]) on the hull's own mesh, direct method as kbem's."""
    cpt = pytest.importorskip("capytaine")
    mesh = cpt.Mesh(vertices=np.asarray(hull.vertices), faces=np.asarray(hull.faces))
    body = cpt.FloatingBody(mesh=mesh, dofs=cpt.rigid_body_dofs(rotation_center=rotation_center))
    # unbounded fluid: no free surface, so the free-surface tabulation is never used (kept tiny to stay cheap)
    gf = cpt.Delhommeau(tabulation_nr=2, tabulation_nz=2, tabulation_nb_integration_points=11, tabulation_cache_dir=None)
    problems = [cpt.RadiationProblem(body=body, radiating_dof=d, free_surface=np.inf, water_depth=np.inf, rho=rho)
                for d in sim.CAPYTAINE_DOFS]
    results = cpt.BEMSolver(green_function=gf, method="direct").solve_all(problems, progress_bar=False)
    # added_masses[influenced] of the problem radiating j: column j
    return np.array([[r.added_masses[i] for r in results] for i in sim.CAPYTAINE_DOFS])


def test_capytaine_netcdf_and_wamit_against_capytaine(small_ellipsoid, tmp_path):
    """kbem's NetCDF read back with xarray, kbem's dataset fed to Capytaine's own .1 writer, and Capytaine's solve
    on the same mesh about the same rotation centre: the same 36 numbers (signs and axes of the couplings too)."""
    xr = pytest.importorskip("xarray")
    pytest.importorskip("capytaine")
    from capytaine.io.wamit import export_wamit_1

    hull, source = small_ellipsoid
    center = (0.3, 0.1, -0.05)  # off the centre: D != 0, moved there by eq. 2.17 on kbem's side
    prep = sim.prepare(source, "capytaine-netcdf", point=center)
    nc = tmp_path / "am.nc"
    sim.export(prep, nc)
    ds = xr.open_dataset(nc)
    assert ds["added_mass"].dims == ("omega", "influenced_dof", "radiating_dof")
    assert np.isinf(ds["omega"].values).all() and float(ds["rho"]) == 1025.0
    np.testing.assert_allclose(ds["rotation_center"].values, center)
    ours = ds["added_mass"].sel(omega=np.inf).values
    np.testing.assert_array_equal(ours, prep.marine)

    capy = _capytaine_added_mass(hull, center)
    # both are the direct constant-panel method on one mesh; they differ only in their panel integrals.
    # Measured on these 304 panels: 0.024 % of sqrt(A_ii A_jj) at most; 0.2 % leaves room (the discretisation
    # error itself is ~3 % here, so a wrong sign, axis, factor or point would show)
    scale = np.sqrt(np.outer(np.diag(capy), np.diag(capy)))
    assert np.all(np.abs(ours - capy) <= 2e-3 * scale)

    # Capytaine's own WAMIT writer, given kbem's dataset, writes kbem's numbers (to its 7 digits)
    capy_file = tmp_path / "capytaine.1"
    export_wamit_1(xr.open_dataset(nc), str(capy_file), length_scale=2.0)
    theirs = sim.read_wamit_1(capy_file.read_text(), 1025.0, 2.0)
    ours_1 = sim.read_wamit_1(sim.wamit_1(sim.prepare(source, "wamit", point=center), 2.0), 1025.0, 2.0)
    assert set(theirs) == {0.0}  # omega = inf -> PER = 0 (Capytaine's convention, as WAMIT's)
    np.testing.assert_allclose(theirs[0.0], ours_1[0.0], rtol=1e-6, atol=1e-6 * np.abs(ours).max())


def test_mujoco_ellipsoid_virtual_mass_is_lamb_and_kbem():
    """MuJoCo computes Lamb's virtual mass and inertia of an ellipsoid geom itself (it takes no tensor): an
    independent check of kbem's Lamb formulas, of the BEM, and of the ad* term (MuJoCo's added-mass forces)."""
    mujoco = pytest.importorskip("mujoco")
    from kirchhoff.lamb import lamb_ellipsoid

    axes = (1.0, 0.5, 0.4)
    xml = f"""<mujoco><option density="1025" viscosity="0" gravity="0 0 0"/><worldbody><body><freejoint/>
      <geom type="ellipsoid" size="{axes[0]} {axes[1]} {axes[2]}" fluidshape="ellipsoid" fluidcoef="0 0 0 0 0"
      mass="100"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    coef = model.geom_fluid[0]
    mass_mj, inertia_mj = 1025.0 * coef[6:9], 1025.0 * coef[9:12]  # geom_fluid holds them per unit density
    lamb = lamb_ellipsoid(axes, rho=1025.0)
    # MuJoCo integrates Lamb's kappa integrals with its own fixed quadrature: measured <= 7e-7 relative
    np.testing.assert_allclose(mass_mj, np.diag(lamb.M), rtol=1e-5)
    np.testing.assert_allclose(inertia_mj, np.diag(lamb.J), rtol=1e-5)
    # kbem's BEM, Richardson-extrapolated over nested 304/1216-panel meshes: measured within 0.21 % of MuJoCo
    import hulls
    from bem.extrapolation import extrapolated_added_mass
    from hulls.generators import refine_ellipsoid

    bem_tensor = extrapolated_added_mass(lambda n: hulls.generate("ellipsoid", axes=axes, panels=n), 1200,
                                         refine=lambda h: refine_ellipsoid(h, axes), rho=1025.0,
                                         point=(0.0, 0.0, 0.0), symmetry="auto").tensor
    np.testing.assert_allclose(np.diag(bem_tensor.M), mass_mj, rtol=5e-3)
    np.testing.assert_allclose(np.diag(bem_tensor.J), inertia_mj, rtol=5e-3)

    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    w, v = rng.normal(size=3), rng.normal(size=3)
    data.qvel[:3], data.qvel[3:] = v, w  # free joint: linear (world = body here), angular (body)
    mujoco.mj_forward(model, data)
    W = -ad_star(np.concatenate([w, v])) @ lamb.matrix @ np.concatenate([w, v])
    np.testing.assert_allclose(data.qfrc_passive, np.concatenate([W[3:], W[:3]]), rtol=1e-5,
                               atol=1e-5 * np.abs(W).max())


# ------------------------------------------------------------------ inputs and the command line
def _json_file(tmp_path, rng, **extra):
    t = _random_fluid(rng, point=(0.1, 0.0, 0.0))
    data = {"rho": 1025.0, "point": t.point.tolist(), "order": "seed", "matrix": t.matrix.tolist(), "panels": 999,
            "symmetry": "none", "hull": {"name": "h", "volume_centroid_m": [0.2, 0.0, 0.0]},
            "diagnostics": {"method": "direct", "asymmetry": 1e-15}, **extra}
    p = tmp_path / "am.json"
    p.write_text(json.dumps(data))
    return p, t


def test_cli_export_writes_each_target(tmp_path, rng, capsys):
    p, _ = _json_file(tmp_path, rng, error_estimate=(0.001 * np.abs(_random_fluid(rng).matrix)).tolist(),
                      error_summary="3 levels, 0.1 % reached")
    for target, name in (("gazebo", "a.sdf"), ("uuv-simulator", "a.xacro"), ("mss", "a.mat"), ("mss", "a.m"),
                         ("wamit", "a.1"), ("capytaine-netcdf", "a.nc"), ("modelica", "a.mo"), ("pvs", "a.py"),
                         ("gazebo-plugin", "p.sdf")):
        length = ["--length", "3"] if target == "wamit" else []  # (refused for the others: they have no ULEN)
        assert main(["export", str(p), "--to", target, "--out", str(tmp_path / name), *length]) == 0
        out = capsys.readouterr().out
        assert f"wrote       {tmp_path / name}" in out and "rho         1025 kg/m^3" in out
        if target == "wamit":
            assert "L = 3 m" in out
    assert "error estimate (3 levels, 0.1 % reached) of the diagonal" in (tmp_path / "a.sdf").read_text()
    assert "point: centre of gravity (CoG) of the link = the volume centroid" in (tmp_path / "a.xacro").read_text()
    # text on stdout, the report on stderr
    assert main(["export", str(p), "--to", "gazebo", "--point", "0,0,1"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("<!--") and "<fluid_added_mass>" in captured.out
    assert "target      gazebo" in captured.err


@pytest.mark.parametrize("argv, message", [
    (["--to", "gazebo", "--frame", "FRU"], "left-handed"),
    (["--to", "capytaine-netcdf"], "binary file: give --out"),
    (["--to", "wamit", "--length", "0"], "ULEN"),
    (["--to", "gazebo", "--point", "1,2"], "--point must be origin, centroid"),
    (["--to", "gazebo", "--variant", "x"], "--variant picks a row"),
])
def test_cli_export_errors(tmp_path, rng, capsys, argv, message):
    p, _ = _json_file(tmp_path, rng)
    assert main(["export", str(p), *argv]) == 2
    assert message in capsys.readouterr().err


def test_cli_export_bad_inputs_write_nothing(tmp_path, rng, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    out = tmp_path / "x.sdf"
    assert main(["export", str(bad), "--to", "gazebo", "--out", str(out)]) == 2
    assert "cannot read" in capsys.readouterr().err and not out.exists()
    assert main(["export", str(tmp_path / "missing.json"), "--to", "gazebo"]) == 2
    assert "no such file" in capsys.readouterr().err
    p, _ = _json_file(tmp_path, rng)
    data = json.loads(p.read_text())
    del data["hull"]
    p.write_text(json.dumps(data))
    assert main(["export", str(p), "--to", "mss", "--out", str(tmp_path / "m.m")]) == 2
    assert "volume centroid; pass the point as --point" in capsys.readouterr().err
    assert not (tmp_path / "m.m").exists()
    assert main(["export", str(p), "--to", "gazebo", "--out", str(p)]) == 2
    assert "it is an input of this run" in capsys.readouterr().err


def test_added_mass_export_option(tmp_path, capsys):
    """`kbem added-mass --export TARGET` writes the same file as `kbem export` of its --json."""
    js, sdf = tmp_path / "s.json", tmp_path / "s.sdf"
    assert main(["added-mass", "--hull", "sphere", "--panels", "200", "--json", str(js), "--export", "gazebo"]) == 0
    assert f"wrote       {sdf}" in capsys.readouterr().out
    assert main(["export", str(js), "--to", "gazebo", "--out", str(tmp_path / "t.sdf")]) == 0
    np.testing.assert_array_equal(sim.fluid_added_mass_from_sdf(sdf.read_text()),
                                  sim.fluid_added_mass_from_sdf((tmp_path / "t.sdf").read_text()))
    assert main(["added-mass", "--hull", "sphere", "--panels", "200", "--export", "nope"]) == 2
    assert "unknown target" in capsys.readouterr().err


def test_inputs_store_json_and_scenario(tmp_path, rng):
    """A `kbem results --format json` export (pick a row with variant) and a scenario's [hull.fluid]."""
    t = _random_fluid(rng, point=(0.0, 0.1, 0.0))
    rows = [{"key": k, "variant_id": v, "status": s, "tensor": t.matrix.tolist(), "point": t.point.tolist(),
             "rho": 1000.0, "panels": 500, "method": "direct", "source": "generator:ellipsoid", "asymmetry": 0.0}
            for k, v, s in (("k1", "a", "done"), ("k2", "b", "done"), ("k3", "c", "failed"))]
    store_json = tmp_path / "store.json"
    store_json.write_text(json.dumps({"results": rows}))
    with pytest.raises(sim.SimulatorExportError, match="choose one with --variant"):
        sim.load_source(store_json)
    s = sim.load_source(store_json, variant="b")
    np.testing.assert_array_equal(s.tensor.matrix, t.matrix)
    assert s.tensor.rho == 1000.0 and "variant b" in s.origin
    with pytest.raises(sim.SimulatorExportError, match="volume centroid"):
        sim.prepare(s, "mss")
    scenario = tmp_path / "v.toml"
    matrix = ",\n".join("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in t.matrix)
    scenario.write_text(f"[hull.rigid]\nmass = 100.0\n[hull.fluid]\nmatrix = [{matrix}]\npoint = [0.0, 0.1, 0.0]\n"
                        "rho = 1025.0\n[simulation]\nduration = 1.0\ndt = 0.1\n")
    s = sim.load_source(scenario)
    np.testing.assert_array_equal(s.tensor.matrix, t.matrix)
    prep = sim.prepare(s, "gazebo", point="as-computed")
    np.testing.assert_array_equal(sim.fluid_added_mass_from_sdf(sim.gazebo_snippet(prep)), prep.marine)


# ------------------------------------------------------------------ FMU
_VEHICLE_TOML = """[vehicle]
name = "fmu test vehicle"
point = [0.0, 0.0, 0.0]
[hull.rigid]
mass = 100.0
center_of_mass = {com}
inertia = [5.0, 20.0, 21.0]
[hull.fluid]
J = [[10.0, 0.0, 0.0], [0.0, 80.0, 0.0], [0.0, 0.0, 70.0]]
D = {D}
M = [[20.0, 0.0, 0.0], [0.0, 150.0, 0.0], [0.0, 0.0, 160.0]]
rho = 1025.0
[simulation]
duration = 1.0
dt = 0.1
"""


def _run_fmu(path, stop, inputs):
    fmpy = pytest.importorskip("fmpy")
    names = ("X", "Y", "Z", "K", "M", "N")
    rows = np.array([(0.0, *inputs), (stop, *inputs)], dtype=[("time", float)] + [(n, float) for n in names])
    out = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")
    result = fmpy.simulate_fmu(str(path), stop_time=stop, step_size=0.01, input=rows, output=list(out))
    return {name: np.asarray(result[name]) for name in out}, np.asarray(result["time"])


def test_fmu_in_fmpy_is_kirchhoff(tmp_path):
    """The FMU (pythonfmu) run by FMPy: a constant body force and moment give kbem's own Kirchhoff motion, FRD."""
    pytest.importorskip("pythonfmu")
    from kirchhoff.forces import BodyWrench
    from kirchhoff.integrators import simulate

    scenario = tmp_path / "v.toml"
    scenario.write_text(_VEHICLE_TOML.format(com="[0.05, 0.0, 0.02]", D="[[0.0, 0.0, 0.0], [0.0, 0.0, 5.0], [0.0, -4.0, 0.0]]"))
    fmu = tmp_path / "v.fmu"
    assert main(["export", str(scenario), "--to", "fmu", "--out", str(fmu)]) == 0
    forces = (10.0, 2.0, -3.0, 0.5, -0.2, 1.0)  # X Y Z (N), K M N (N m), FRD body axes
    out, times = _run_fmu(fmu, 2.0, forces)
    source = sim.load_source(scenario)
    prep = sim.prepare(source, "fmu")
    total = source.rigid.rotated(prep.rotation) + prep.tensor
    W = np.array([forces[3], forces[4], forces[5], forces[0], forces[1], forces[2]])
    run = simulate(KirchhoffBody(total, (BodyWrench(W),)), np.zeros(6), np.eye(4), t_span=(0.0, 2.0),
                   dt=sim.FMU_MAX_DT)
    assert times[-1] == pytest.approx(2.0)
    Om = run.velocities[-1]
    got = np.array([out[n][-1] for n in ("p", "q", "r", "u", "v", "w")])
    np.testing.assert_allclose(got, Om, rtol=0, atol=1e-9 * np.abs(Om).max())
    np.testing.assert_allclose([out[n][-1] for n in ("x", "y", "z")], run.poses[-1][:3, 3], rtol=0, atol=1e-9)
    R = run.poses[-1][:3, :3]
    assert out["psi"][-1] == pytest.approx(np.arctan2(R[1, 0], R[0, 0]), abs=1e-9)


def test_fmu_surge_under_a_constant_force(tmp_path):
    """No coupling (D = 0, centre of mass at O): u(t) = X t / (m + M11) exactly, nothing else moves."""
    pytest.importorskip("pythonfmu")
    scenario = tmp_path / "v.toml"
    scenario.write_text(_VEHICLE_TOML.format(com="[0.0, 0.0, 0.0]", D="[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]"))
    fmu = tmp_path / "v.fmu"
    assert main(["export", str(scenario), "--to", "fmu", "--out", str(fmu)]) == 0
    out, times = _run_fmu(fmu, 1.0, (12.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(out["u"], 12.0 * times / 120.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["x"], 6.0 * times**2 / 120.0, rtol=0, atol=1e-12)
    assert np.abs(out["v"]).max() == 0.0 and np.abs(out["psi"]).max() == 0.0


def test_fmu_needs_a_rigid_body(tmp_path, rng, capsys):
    p, _ = _json_file(tmp_path, rng)
    assert main(["export", str(p), "--to", "fmu", "--out", str(tmp_path / "x.fmu")]) == 2
    assert "needs its rigid body" in capsys.readouterr().err and not (tmp_path / "x.fmu").exists()


def test_a_slightly_negative_term_is_written_and_said(rng):
    """Extrapolation can leave the roll inertia of a body of revolution at -4e-6 kg m^2: exported as computed,
    with a warning in the file; a positive tensor gets none."""
    A = np.diag([-4e-6, 2.9, 2.9, 1.5, 29.9, 29.9])
    prep = sim.prepare(_source(SpatialInertia(A, (0, 0, 0), 1025.0)), "gazebo", point="origin")
    text = sim.gazebo_snippet(prep)
    assert "not positive semi-definite: smallest eigenvalue -4e-06" in text
    assert float(re.search(r"<pp>([^<]+)</pp>", text).group(1)) == -4e-6
    assert sim.negative_note(sim.prepare(_source(_random_fluid(rng)), "gazebo")) == ""


def test_cli_export_hand_made_json_errors(tmp_path, capsys):
    """Fields of the wrong kind or missing in a hand-made file: a clear error and exit 2, not a traceback."""
    for data, message in (({"matrix": np.eye(6).tolist(), "rho": 1025.0, "point": [0, 0]}, "cannot take a tensor"),
                          ({"matrix": np.eye(5).tolist(), "rho": 1025.0}, "not a finite 6x6"),
                          ({"matrix": np.eye(6).tolist()}, "no positive 'rho'"),
                          ({"results": [{"status": "done", "variant_id": "a"}]}, "'tensor' is not a finite 6x6")):
        p = tmp_path / "h.json"
        p.write_text(json.dumps(data))
        assert main(["export", str(p), "--to", "gazebo"]) == 2
        assert message in capsys.readouterr().err


def test_store_row_export(tmp_path, rng, capsys):
    """A results store: one done row exports without --variant; with several, --variant picks one by id."""
    from pipelines.store import ResultsStore, RunIdentity
    from pipelines.variants import SolverSettings, Variant

    store = tmp_path / "s.sqlite"
    tensors = [_random_fluid(rng, point=(0.1 * i, 0.0, 0.0)) for i in range(2)]
    run = RunIdentity.new()
    with ResultsStore(store) as s:
        for i, t in enumerate(tensors):
            v = Variant(id=f"v{i}", mesh_path=f"/hulls/v{i}.stl", solver=SolverSettings(rho=1025.0, point="centroid"))
            s.record(f"k{i}", v, {"status": "done", "tensor": t.matrix.tolist(), "raw_matrix": t.matrix.tolist(),
                                  "point": t.point.tolist(), "rho": 1025.0, "panels": 320, "asymmetry": 0.0,
                                  "min_eigenvalue": 1.0, "method": "dense"}, run)
    assert main(["export", str(store), "--to", "gazebo"]) == 2
    assert "choose one with --variant NAME (one of: v0, v1)" in capsys.readouterr().err
    out = tmp_path / "v1.sdf"
    assert main(["export", str(store), "--variant", "v1", "--to", "gazebo", "--point", "as-computed", "--out", str(out)]) == 0
    np.testing.assert_allclose(sim.fluid_added_mass_from_sdf(out.read_text()), tensors[1].marine(), rtol=1e-14)
    assert main(["export", str(store), "--variant", "nope", "--to", "gazebo"]) == 2
    assert "no done variant named 'nope'" in capsys.readouterr().err
