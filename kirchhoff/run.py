"""One front door to the simulators: ``kirchhoff.simulate(model, duration=..., dt=...)``.

Depends on: kirchhoff.integrators (a rigid body in the fluid, eq. 2.23) and
kirchhoff.vehicle_sim (a hull with internal bodies on joints, chapter 6).

The same keywords for both kinds of model:

* ``duration`` (s) from t = 0, ``dt`` (s) the step, ``method`` the integrator;
* ``Omega0`` (6,) the initial velocity (omega rad/s, v m/s), body (hull) axes,
  about the reference point O; default at rest. ``g0`` the initial 4x4 pose
  (body -> inertial), default the identity;
* ``output_every`` keep every this many steps.

A :class:`~kirchhoff.vehicle.Vehicle` also takes ``actuators`` (motors on its
joints), ``q0``/``qdot0`` (joint coordinates and rates), ``forces`` (external
wrench models) and ``rtol``/``atol`` (the DOP853 reference integrator). A
:class:`~kirchhoff.dynamics.KirchhoffBody` carries its force models itself
and has no joints, so those keywords are refused for it rather than ignored.
"""

from __future__ import annotations

import numpy as np

from kirchhoff.dynamics import KirchhoffBody
from kirchhoff.errors import KbemError
from kirchhoff.integrators import Trajectory
from kirchhoff.integrators import simulate as _simulate_body
from kirchhoff.vehicle import Vehicle
from kirchhoff.vehicle_sim import VehicleRun
from kirchhoff.vehicle_sim import simulate as _simulate_vehicle

__all__ = ["simulate", "ModelTypeError"]


class ModelTypeError(KbemError, TypeError):
    """``simulate`` was given something that is neither a KirchhoffBody nor a Vehicle, or a keyword its kind lacks."""


def simulate(model, *, duration: float, dt: float, Omega0=None, g0=None, method: str = "rk4",
             output_every: int = 1, actuators=(), q0=None, qdot0=None, forces=(), rtol: float | None = None,
             atol: float | None = None) -> Trajectory | VehicleRun:
    """Integrate ``model`` from t = 0 to ``duration`` (s); see the module docstring for the keywords.

    Returns a :class:`~kirchhoff.integrators.Trajectory` for a KirchhoffBody
    (methods "rk4", "lie-poisson", "scipy") and a
    :class:`~kirchhoff.vehicle_sim.VehicleRun` for a Vehicle (methods "rk4",
    "dop853").
    """
    Omega0 = np.zeros(6) if Omega0 is None else Omega0
    if isinstance(model, KirchhoffBody):
        given = [name for name, value in (("actuators", actuators), ("forces", forces)) if len(value)]
        given += [name for name, value in (("q0", q0), ("qdot0", qdot0), ("rtol", rtol), ("atol", atol))
                  if value is not None]
        if given:
            raise ModelTypeError(
                f"A KirchhoffBody has no joints and carries its force models itself; {', '.join(given)} "
                "cannot be given here. Put force models in KirchhoffBody(inertia, forces=...), or build a "
                "kirchhoff.vehicle.Vehicle for internal bodies and motors.")
        return _simulate_body(model, Omega0, g0, t_span=(0.0, duration), dt=dt, method=method,
                              save_every=output_every)
    if isinstance(model, Vehicle):
        tolerances = {k: v for k, v in (("rtol", rtol), ("atol", atol)) if v is not None}
        return _simulate_vehicle(model, actuators, duration=duration, dt=dt, method=method, g0=g0, Omega0=Omega0,
                                 q0=q0, qdot0=qdot0, forces=forces, output_every=output_every, **tolerances)
    raise ModelTypeError(f"simulate() takes a kirchhoff.KirchhoffBody or a kirchhoff.Vehicle, got "
                         f"{type(model).__name__}.")
