"""The public kirchhoff API: one ``simulate`` for bodies and vehicles, no silent defaults."""

import numpy as np
import pytest

import kirchhoff
from kirchhoff import (KbemError, KirchhoffBody, ModelTypeError, Pulse, RollRegulator, SpatialInertia, Trajectory,
                       VehicleRun, simulate, underwater_screw)


def _body():
    return KirchhoffBody(SpatialInertia.rigid_body(100.0, (0.0, 0.0, 0.0), np.diag([10.0, 20.0, 30.0])))


def test_one_simulate_for_a_body_and_a_vehicle():
    trajectory = simulate(_body(), duration=1.0, dt=0.01, Omega0=[0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    assert isinstance(trajectory, Trajectory)
    # a free rigid body translating at 1 m/s along x moves 1 m in 1 s
    np.testing.assert_allclose(trajectory.poses[-1][:3, 3], [1.0, 0.0, 0.0], atol=1e-12)
    run = simulate(underwater_screw(), duration=0.5, dt=0.01, actuators=[Pulse("roll_rotor", 1.0, 0.0, 0.2)])
    assert isinstance(run, VehicleRun)
    assert run.times[-1] == pytest.approx(0.5)


def test_body_refuses_vehicle_keywords_instead_of_ignoring_them():
    with pytest.raises(ModelTypeError, match="q0, forces|forces.*q0|q0"):
        simulate(_body(), duration=1.0, dt=0.01, q0=[0.0])
    with pytest.raises(KbemError, match="KirchhoffBody or a kirchhoff.Vehicle"):
        simulate("not a model", duration=1.0, dt=0.01)


def test_roll_regulator_takes_the_axis_of_its_rotor():
    """No axis given: the regulator of the pitch rotor regulates the hull's rate about y, the rotor's joint axis."""
    vehicle = underwater_screw()
    Omega0 = np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])
    free = simulate(vehicle, duration=2.0, dt=0.01, Omega0=Omega0)
    regulated = simulate(vehicle, duration=2.0, dt=0.01, Omega0=Omega0,
                         actuators=[RollRegulator("pitch_rotor", 50.0)])
    explicit = simulate(vehicle, duration=2.0, dt=0.01, Omega0=Omega0,
                        actuators=[RollRegulator("pitch_rotor", 50.0, axis=(0.0, 1.0, 0.0))])
    np.testing.assert_array_equal(regulated.Omega, explicit.Omega)
    assert abs(regulated.Omega[-1, 1]) < 0.05 * abs(free.Omega[-1, 1])


def test_roll_regulator_on_an_unknown_body_names_the_bodies():
    with pytest.raises(KbemError, match="No movable joint named .keel.*roll_rotor"):
        simulate(underwater_screw(), duration=0.1, dt=0.01, actuators=[RollRegulator("keel", 1.0)])


def test_the_vehicle_api_is_exported():
    for name in ("Vehicle", "InternalBody", "Joint", "simulate", "RollRegulator", "Pulse", "VehicleRun"):
        assert name in kirchhoff.__all__
