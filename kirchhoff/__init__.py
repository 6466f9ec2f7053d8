"""Kirchhoff's equations of a rigid body in an ideal fluid, as numerics.

Depends on: numpy, scipy, numba. Never on meshes (no trimesh here).
Conventions: see kirchhoff.se3 (ordering (omega, v), poses, ad*) and
kirchhoff.inertia (the 6x6 tensor, its point and rho).
"""

from kirchhoff.inertia import SpatialInertia, NotPositiveError

__all__ = ["SpatialInertia", "NotPositiveError"]
from kirchhoff.symmetry import SymmetryGroup, SymmetryError, GroupTooLargeError, PointNotFixedError
from kirchhoff.lamb import lamb_ellipsoid, spheroid_k_factors, ellipsoid_integrals, EllipsoidAxesError

__all__ += [
    "SymmetryGroup", "SymmetryError", "GroupTooLargeError", "PointNotFixedError",
    "lamb_ellipsoid", "spheroid_k_factors", "ellipsoid_integrals", "EllipsoidAxesError",
]
from kirchhoff.forces import (
    BodyWrench, InertialWrench, TimeInertialWrench, TimeBodyWrench, GravityBuoyancy,
    LinearDamping, QuadraticDamping, ForceSum,
)
from kirchhoff.dynamics import KirchhoffBody
from kirchhoff.integrators import Trajectory, IntegrationError
from kirchhoff.vehicle import Vehicle, InternalBody, Joint, VehicleError, axisymmetric_tensor, underwater_screw
from kirchhoff.vehicle_sim import VehicleRun, SimulationError
from kirchhoff.actuators import (
    Actuator, ActuatorError, Constant, Step, Pulse, PulseTrain, Sine, Table, RollRegulator, JointPD,
    RotorRateControl, rotor_rate_control,
)
from kirchhoff.run import simulate, ModelTypeError
from kirchhoff.errors import KbemError

__all__ += [
    "BodyWrench", "InertialWrench", "TimeInertialWrench", "TimeBodyWrench", "GravityBuoyancy",
    "LinearDamping", "QuadraticDamping", "ForceSum",
    "KirchhoffBody", "Trajectory", "IntegrationError", "simulate", "ModelTypeError", "KbemError",
    "Vehicle", "InternalBody", "Joint", "VehicleError", "axisymmetric_tensor", "underwater_screw",
    "VehicleRun", "SimulationError",
    "Actuator", "ActuatorError", "Constant", "Step", "Pulse", "PulseTrain", "Sine", "Table", "RollRegulator",
    "JointPD", "RotorRateControl", "rotor_rate_control",
]
from kirchhoff.regulator import KirchhoffRegulator, fluid_wrench
from kirchhoff.control import (
    Linearization, linearize, pole_placement, VelocityController, SteadyMotion, steady_motions,
)

__all__ += [
    "KirchhoffRegulator", "fluid_wrench",
    "Linearization", "linearize", "pole_placement", "VelocityController", "SteadyMotion", "steady_motions",
]
from kirchhoff.navigation import (
    ImuModel, ImuSamples, NavigationResult, ClosedLoopResult, imu_from_trajectory, navigate,
    simulate_with_navigation,
)

__all__ += [
    "ImuModel", "ImuSamples", "NavigationResult", "ClosedLoopResult", "imu_from_trajectory", "navigate",
    "simulate_with_navigation",
]
from kirchhoff.varying import PlaneDistanceTable, TableRangeError, VaryingBody, simulate_varying
from kirchhoff.references import sphere_plane, two_spheres, two_spheres_tensor

__all__ += [
    "PlaneDistanceTable", "TableRangeError", "VaryingBody", "simulate_varying",
    "sphere_plane", "two_spheres", "two_spheres_tensor",
]
