"""Internally actuated vehicles (kirchhoff.vehicle, actuators, vehicle_sim): conservation laws,
momentum balances, the locked-joint limit, symmetry of the chapter-6 screw, error messages."""

import numpy as np
import pytest

from kirchhoff.actuators import ActuatorError, Constant, JointPD, Pulse, PulseTrain, RollRegulator, Sine, Table
from kirchhoff.inertia import SpatialInertia
from kirchhoff.vehicle import InternalBody, Joint, Vehicle, VehicleError, axisymmetric_tensor, underwater_screw
from kirchhoff.vehicle_sim import SimulationError, simulate


def _hull(rng=None):
    """A hull with an asymmetric fluid tensor (coupling D != 0) about O."""
    rigid = SpatialInertia.rigid_body(20.0, (0.05, -0.02, 0.01), np.diag([2.0, 5.0, 6.0]))
    A = np.array([[0.3, 0.02, 0.0, 0.0, 0.05, 0.0],
                  [0.0, 1.2, 0.03, 0.0, 0.0, 0.1],
                  [0.0, 0.0, 1.3, -0.08, 0.0, 0.0],
                  [0.0, 0.0, 0.0, 2.0, 0.1, 0.0],
                  [0.0, 0.0, 0.0, 0.0, 9.0, 0.2],
                  [0.0, 0.0, 0.0, 0.0, 0.0, 10.0]])
    fluid = SpatialInertia(A.T @ A, label="hull fluid")
    return rigid, fluid


def _general_vehicle():
    """Hull + off-axis eccentric rotor + sliding mass + a 2-fold (non-invariant) fluid shell: G depends on every q."""
    rigid, fluid = _hull()
    rotor = InternalBody("eccentric_rotor", Joint("revolute", (0.0, 0.0, 1.0), (0.2, 0.1, 0.0)),
                         SpatialInertia.rigid_body(2.0, (0.25, 0.1, 0.05), np.diag([0.02, 0.03, 0.05])))
    slider = InternalBody("slider", Joint("prismatic", (1.0, 0.2, 0.0)),
                          SpatialInertia.rigid_body(3.0, (0.0, 0.1, 0.0), np.diag([0.01, 0.01, 0.01])))
    B = np.diag([0.4, 0.9, 0.5, 3.0, 4.0, 6.0])
    B[1, 5] = 0.6
    B[0, 3] = 0.3
    shell = InternalBody("shell", Joint("revolute", (1.0, 0.0, 0.0)), fluid=SpatialInertia(B.T @ B, label="shell"))
    return Vehicle(rigid, fluid, (rotor, slider, shell))


def test_dG_dq_analytic_matches_central_difference():
    v = _general_vehicle()
    assert set(v.varying_joints()) == {"eccentric_rotor", "slider", "shell"}
    q = np.array([0.7, 0.05, -1.1])
    dG = v.mass_matrix_derivative(q)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (v.mass_matrix(q + e) - v.mass_matrix(q - e)) / (2 * h)
        assert np.allclose(dG[k], fd, atol=1e-7 * np.abs(fd).max() + 1e-9)


def test_invariant_tensor_gives_constant_G():
    """k >= 3 symmetry about the joint axis: G independent of the joint angle (section 2.4.2)."""
    v = underwater_screw(reading="consistent")
    assert v.varying_joints() == ()
    q = np.array([1.3, -0.4, 2.2, 0.9])
    assert np.allclose(v.mass_matrix(q), v.mass_matrix(np.zeros(4)), atol=1e-13)
    printed = underwater_screw(reading="as_printed_rotating")
    assert printed.varying_joints() == ("propeller",)
    assert np.abs(printed.mass_matrix(q) - printed.mass_matrix(np.zeros(4))).max() > 0.1


def _drive(v):
    names = v.joint_names
    acts = [Sine(names[0], 0.4, 0.5), Pulse(names[1], 5.0, 0.0, 0.5), Sine(names[2], 0.05, 0.8, 0.3)]
    return acts


@pytest.mark.parametrize("method, dt, e_tol, p_tol", [("rk4", 0.002, 1e-10, 1e-11), ("dop853", 0.05, 1e-9, 1e-9)])
def test_internal_actuators_conserve_impulse_and_energy_equals_work(method, dt, e_tol, p_tol):
    """Sealed vehicle, G(q) varying: inertial impulse constant, T(t) - T(0) = motor work (to integrator tolerance)."""
    v = _general_vehicle()
    run = simulate(v, _drive(v), duration=3.0, dt=dt, method=method, Omega0=[0.1, -0.2, 0.05, 0.3, 0.0, -0.1],
                   q0=[0.3, 0.0, 0.2], qdot0=[1.0, 0.1, -2.0], output_every=5 if method == "rk4" else 1)
    assert run.status == "completed"
    scale = np.abs(run.impulse[0]).max()
    assert run.impulse_drift() < p_tol * max(scale, 1.0)
    assert np.abs(run.motor_work).max() > 0.1 * run.energy[0]  # the motors really work
    assert run.energy_balance_error() < e_tol * max(np.abs(run.energy).max(), 1.0)


def test_rk4_converges_to_dop853_reference_at_fourth_order():
    v = _general_vehicle()
    kw = dict(duration=1.0, Omega0=[0.1, -0.2, 0.05, 0.3, 0.0, -0.1], q0=[0.3, 0.0, 0.2], qdot0=[1.0, 0.1, -2.0])
    ref = simulate(v, _drive(v), dt=0.1, method="dop853", rtol=1e-12, atol=1e-13, **kw)
    errs = []
    for dt in (0.02, 0.01):
        run = simulate(v, _drive(v), dt=dt, method="rk4", output_every=int(round(0.1 / dt)), **kw)
        errs.append(max(np.abs(run.poses[-1] - ref.poses[-1]).max(), np.abs(run.qdot[-1] - ref.qdot[-1]).max()))
    assert errs[1] < 1e-6
    assert 10 < errs[0] / errs[1] < 24  # 2^4 = 16


def test_locked_joint_equals_one_rigid_body_with_summed_tensor():
    rigid, fluid = _hull()
    rotor_t = SpatialInertia.rigid_body(2.0, (0.25, 0.1, 0.05), np.diag([0.02, 0.03, 0.05]))
    locked = Vehicle(rigid, fluid, (InternalBody("r", Joint("locked", (0, 0, 1), (0.2, 0.1, 0)), rotor_t),))
    assert locked.n_joints == 0
    summed = Vehicle(rigid + rotor_t, fluid)
    Omega0 = [0.3, -0.5, 0.8, 0.2, 0.1, -0.3]
    a = simulate(locked, duration=2.0, dt=0.01, Omega0=Omega0)
    b = simulate(summed, duration=2.0, dt=0.01, Omega0=Omega0)
    assert np.allclose(a.poses, b.poses, atol=1e-12)
    # A stiff PD holding a revolute joint at q = 0 approaches the same rigid motion.
    held = Vehicle(rigid, fluid, (InternalBody("r", Joint("revolute", (0, 0, 1), (0.2, 0.1, 0)), rotor_t),))
    pd = simulate(held, [JointPD("r", kp=4e3, kd=40.0)], duration=2.0, dt=0.001, Omega0=Omega0, output_every=10)
    assert np.abs(pd.q).max() < 2e-3
    assert np.abs(pd.poses[-1] - b.poses[-1]).max() < 2e-3
    assert np.abs(pd.poses[-1] - b.poses[-1]).max() > 1e-9  # it is a spring, not a lock


def test_single_rotor_counter_rotation_ratio():
    """J_hull w + J_rotor (w + qdot) = 0 about the axis, for a body with no coupling."""
    J_hull, J_rotor = 7.0, 1.5
    hull = SpatialInertia.rigid_body(10.0, (0, 0, 0), np.diag([4.0, 4.0, J_hull]))
    fl = SpatialInertia.from_blocks(np.diag([0.5, 0.5, 0.0]), np.zeros((3, 3)), np.diag([3.0, 3.0, 1.0]))
    rotor = InternalBody("rotor", Joint("revolute", (0, 0, 1)), SpatialInertia.rigid_body(1.0, (0, 0, 0), np.diag([0.3, 0.3, J_rotor])))
    v = Vehicle(hull, fl, (rotor,))
    run = simulate(v, [Constant("rotor", 0.8)], duration=2.0, dt=0.01)
    w = run.Omega[:, 2]
    qdot = run.qdot[:, 0]
    assert np.allclose(w[1:] / qdot[1:], -J_rotor / (J_hull + J_rotor), rtol=1e-10)
    assert np.allclose(run.Omega[:, [0, 1, 3, 4, 5]], 0.0, atol=1e-14)
    # the rotor's rate grows as tau t / J_eff, J_eff = J_r J_h / (J_h + J_r)
    assert np.isclose(qdot[-1], 0.8 * 2.0 * (J_hull + J_rotor) / (J_hull * J_rotor), rtol=1e-10)


def _screw_run(reading, delta=0.8, D1=1.0, D3=0.9, turns=False, mirror=False, duration=12.0):
    v = underwater_screw(delta=delta, D1=D1, D3=D3, reading=reading)
    if mirror:  # the mirror image in the xy-plane: D -> -S D S (eq. 2.28), angular inputs -> det(S) S
        S = np.diag([1.0, 1.0, -1.0])
        shell = v.bodies[0]
        f = shell.fluid.rotated(S)
        v = Vehicle(v.hull_rigid.rotated(S), None, (InternalBody("propeller", shell.joint, fluid=f), *v.bodies[1:]))
    sgn_prop, sgn_pitch = (1.0, -1.0) if mirror else (-1.0, 1.0)
    acts = [Pulse("propeller", 2.0 * sgn_prop, 0.0, 2.0), RollRegulator("roll_rotor", 20.0)]
    if turns:
        acts += [PulseTrain("pitch_rotor", 1.0 * sgn_pitch, 4.0, 1.0, start=3.0, count=2, alternate=True),
                 Pulse("yaw_rotor", 0.6, 5.0, 1.0)]
    return v, simulate(v, acts, duration=duration, dt=0.01, output_every=10)


def test_underwater_screw_propels_forward_with_the_momentum_balance_gearing():
    v, run = _screw_run("consistent")
    assert run.status == "completed"
    assert run.com[-1, 0] > 0.5  # forward along +x
    assert np.abs(run.com[:, 1:]).max() < 1e-12  # straight
    assert run.impulse_drift() < 1e-12
    # steady state: p_x = M_tot v_x + D_a (omega_x + qdot) = 0, and omega_x -> 0 (roll regulator)
    M_axial = 5.0 + 30.0 + 10.0
    qd = run.qdot[-1, 0]
    assert np.isclose(run.Omega[-1, 3], -0.9 * (qd + run.Omega[-1, 0]) / M_axial, rtol=1e-9)
    assert abs(run.Omega[-1, 0]) < 1e-6 * abs(qd)


def test_delta_and_D1_do_not_change_straight_propulsion_of_a_consistent_screw():
    _, a = _screw_run("consistent", delta=0.8)
    _, b = _screw_run("consistent", delta=-0.8, D1=0.2)
    _, c = _screw_run("consistent", delta=0.8, D3=1.8)
    assert np.allclose(a.com, b.com, atol=1e-12)
    assert c.com[-1, 0] > 1.9 * a.com[-1, 0]  # D3 (the axial entry) is the gearing


def test_as_printed_delta_zero_straight_and_flipping_delta_mirrors_the_path():
    _, zero = _screw_run("as_printed", delta=0.0)
    assert zero.com[-1, 0] > 0.3 and np.abs(zero.com[:, 1:]).max() < 1e-12
    _, plus = _screw_run("as_printed", delta=0.8)
    _, minus = _screw_run("as_printed", delta=-0.8)
    assert np.abs(plus.com[:, 1]).max() > 0.1  # delta pushes it sideways
    # delta -> -delta is the same vehicle turned by pi about x: path (x, y, z) -> (x, -y, -z)
    assert np.allclose(minus.com, plus.com * [1.0, -1.0, -1.0], atol=1e-10)


def test_mirror_image_screw_with_mirrored_inputs_follows_the_mirrored_path():
    _, right = _screw_run("consistent", turns=True)
    _, left = _screw_run("consistent", turns=True, mirror=True)
    assert np.abs(right.com[:, 2]).max() > 0.05 and np.abs(right.com[:, 1]).max() > 0.05
    assert np.allclose(left.com, right.com * [1.0, 1.0, -1.0], atol=1e-10)
    assert right.energy_balance_error() < 1e-6 * right.energy.max()


def test_vehicle_errors_name_the_problem():
    rigid, fluid = _hull()
    with pytest.raises(VehicleError, match="Unknown joint type 'hinge'; expected one of revolute, prismatic, locked"):
        Joint("hinge")
    with pytest.raises(VehicleError, match="joint axis is the zero vector"):
        Joint("revolute", (0, 0, 0))
    with pytest.raises(VehicleError, match="'p' has neither a rigid nor a fluid tensor"):
        InternalBody("p", Joint("revolute"))
    spinning_sphere = SpatialInertia.from_blocks(np.zeros((3, 3)), np.zeros((3, 3)), np.eye(3))
    with pytest.raises(VehicleError, match=r"Joint 'p': its body has no inertia along the joint"):
        Vehicle(rigid, fluid, (InternalBody("p", Joint("revolute"), fluid=spinning_sphere),))
    bad = SpatialInertia.from_blocks(np.eye(3), 5 * np.eye(3), np.eye(3))
    with pytest.raises(VehicleError, match="hull fluid tensor: .*not positive semi-definite"):
        Vehicle(rigid, bad)
    r = InternalBody("a", Joint("revolute"), rigid)
    with pytest.raises(VehicleError, match="names must be unique; a appear"):
        Vehicle(rigid, fluid, (r, r))
    v = Vehicle(rigid, fluid, (r,))
    with pytest.raises(VehicleError, match="No movable joint named 'b'; the vehicle has a"):
        simulate(v, [Constant("b", 1.0)], duration=1.0, dt=0.1)
    with pytest.raises(SimulationError, match="`duration` must be a positive number of seconds, got -1"):
        simulate(v, duration=-1.0, dt=0.1)
    with pytest.raises(SimulationError, match="not a whole number of steps"):
        simulate(v, duration=1.0, dt=0.3)
    with pytest.raises(ActuatorError, match="`width` \\(2.0 s\\) must not exceed `period` \\(1.0 s\\)"):
        PulseTrain("a", 1.0, 1.0, 2.0)
    with pytest.raises(ActuatorError, match="`times` must be strictly increasing"):
        Table("a", [0.0, 1.0, 1.0], [0.0, 1.0, 2.0])
    with pytest.raises(ActuatorError, match="gain` of the roll regulator must be > 0"):
        RollRegulator("a", -1.0)


def test_axisymmetric_tensor_pattern_for_x_axis():
    t = axisymmetric_tensor((1, 0, 0), 1.3, 2.4, 10.0, 15.0, D_axial=0.9, D_transverse=1.0, delta=0.8)
    assert np.allclose(t.D, [[0.9, 0, 0], [0, 1.0, -0.8], [0, 0.8, 1.0]])
    assert np.allclose(t.J, np.diag([1.3, 2.4, 2.4]))


def test_rotor_rate_control_holds_the_commanded_yaw_rate_with_internal_rotors_only():
    """Chapter-5 velocity controller (kirchhoff.control) through rotors, fed by the gyro of kirchhoff.navigation."""
    from kirchhoff.actuators import rotor_rate_control
    from kirchhoff.navigation import ImuModel

    v = underwater_screw()
    rotors = ("roll_rotor", "pitch_rotor", "yaw_rotor")
    Omega0 = np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
    acts = rotor_rate_control(v, rotors, Omega0, poles=[-2.0] * 6)
    run = simulate(v, acts, duration=6.0, dt=0.01, output_every=10)
    assert np.allclose(run.Omega[-1, :3], [0.0, 0.0, 0.2], atol=1e-4)
    assert run.impulse_drift() < 1e-12  # the moments are internal
    assert run.energy_balance_error() < 1e-8 * run.energy.max()
    # the yaw rotor carries the counter angular momentum: G row of yaw_rotor . xi = its joint momentum, zero
    G = v.mass_matrix(run.q[-1])
    xi = np.concatenate([run.Omega[-1], run.qdot[-1]])
    assert abs(G[2] @ xi) < 1e-10  # total angular impulse about z stays zero
    # a gyro bias b is regulated away in the measurement: the true rate settles at 0.2 - b
    biased = rotor_rate_control(v, rotors, Omega0, [-2.0] * 6, imu=ImuModel(gyro_bias=[0.0, 0.0, 0.01]))
    run_b = simulate(v, biased, duration=6.0, dt=0.01, output_every=10)
    assert np.isclose(run_b.Omega[-1, 2], 0.19, atol=1e-4)
    with pytest.raises(ActuatorError, match="cannot draw IMU noise"):
        rotor_rate_control(v, rotors, Omega0, [-2.0] * 6, imu=ImuModel(gyro_noise=0.01))
    with pytest.raises(ActuatorError, match=r"span only 1 dimension\(s\); three independent axes are needed"):
        rotor_rate_control(v, ("roll_rotor", "propeller"), Omega0, [-2.0] * 6)
    with pytest.raises(ActuatorError, match="'wheel' is not a revolute joint of the vehicle"):
        rotor_rate_control(v, ("wheel",), Omega0, [-2.0] * 6)


def test_vehicle_without_joints_matches_the_single_body_kirchhoff_integrator():
    """Independent implementation check: kirchhoff.dynamics/integrators (a teammate's single-body code)."""
    from kirchhoff.dynamics import KirchhoffBody
    from kirchhoff.integrators import simulate as simulate_body

    rigid, fluid = _hull()
    Omega0 = np.array([0.3, -0.5, 0.8, 0.2, 0.1, -0.3])
    ours = simulate(Vehicle(rigid, fluid), duration=2.0, dt=0.01, Omega0=Omega0)
    theirs = simulate_body(KirchhoffBody(rigid + fluid), Omega0, t_span=(0.0, 2.0), dt=0.01)
    assert np.allclose(ours.poses[-1], theirs.poses[-1], atol=1e-9)
