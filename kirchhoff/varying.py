"""Kirchhoff's equations with a configuration-dependent tensor: a body near a wall, the seabed or the surface.

Depends on: numpy, scipy (no meshes).

Near a plane boundary the fluid tensor of a body depends on where the body
is: ``T = 1/2 Omega^T JJ(g) Omega`` with ``g`` the pose (body -> inertial)
and ``Omega = (omega, v)`` the body velocity about O in body axes (thesis
order, see :mod:`kirchhoff.se3`). The motion is still Lagrangian (Lamb 1932
sections 136-139: the body and the fluid together have the kinetic energy T
and no other coordinates), and Hamilton's principle with the variations
``g -> g exp(eps eta)``, ``delta Omega = d eta/dt + ad_Omega eta``, gives the
Euler-Poincare equations with a configuration force:

    dP/dt + ad*_Omega P = f(g, Omega) + W,     P = JJ(g) Omega,
    f_k = 1/2 Omega^T (d_k JJ) Omega,          d_k JJ = d/de JJ(g exp(e E_k)) at e = 0,

``E_k`` the k-th body-axes generator (turns about body x, y, z through O,
then translations along body x, y, z), ``ad*`` the thesis's coadjoint and
``W`` the external wrench (moment about O, force; body axes). ``f`` is the
force of the fluid that the unbounded tensor misses: a body coasting
parallel to a rigid wall is drawn towards it (``M_par`` grows towards the
wall), a body under the phi = 0 surface pushed away from it.

The energy is conserved when W = 0, exactly for the continuous system:
``dT/dt = Omega . dP/dt - 1/2 Omega^T (dJJ/dt) Omega`` with
``dJJ/dt = sum_k Omega_k d_k JJ``, so ``dT/dt = -Omega . ad*_Omega P +
Omega . f - Omega . f = 0`` (``Omega . ad*_Omega P = 0``). A plane boundary
leaves the translations along the plane and the turns about its normal as
symmetries of T, so by Noether the inertial linear impulse along the plane
and the angular impulse about the normal (``kirchhoff.dynamics.inertial_impulse``)
are conserved too; the impulse along the normal is not.

The tensor of a body near one plane (:class:`PlaneDistanceTable`) is
tabulated against the distance d of O from the plane, with the body in one
orientation (the one it had in the sweep, ``kbem added-mass --sweep``). That
is exact for every pose with the same body-axes normal: translations, and
turns about the plane's normal (the plane is invariant under both), and the
run reports the largest tilt of the body's normal away from the tabulated
one, beyond which the table is an approximation.

Integration: :func:`simulate_varying` uses the RKMK4 step of
:mod:`kirchhoff.integrators` (order 4, the pose exactly on SE(3)) with the
acceleration ``dOmega/dt = JJ^-1 (W + f - ad*_Omega P - (dJJ/dt) Omega)``.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np
import scipy.interpolate

from kirchhoff.dynamics import casimirs, inertial_impulse
from kirchhoff.errors import InputError
from kirchhoff.forces import ForceSum
from kirchhoff.inertia import NotPositiveError, SpatialInertia
from kirchhoff.integrators import (
    IntegrationError,
    Trajectory,
    check_Omega,
    check_pose,
    time_grid,
    rkmk4_step,
)
from kirchhoff.se3 import vector6, ad_star

__all__ = [
    "MIN_TABLE_DISTANCES",
    "PlaneDistanceTable",
    "TableRangeError",
    "TensorField",
    "VaryingBody",
    "VaryingTrajectory",
    "simulate_varying",
]


#: The fewest distances a :class:`PlaneDistanceTable` takes: its entries are cubic splines in the distance, and
#: four samples are the fewest that determine a cubic (`kbem added-mass --sweep --json` asks for as many).
MIN_TABLE_DISTANCES = 4


class TableRangeError(IntegrationError):
    """The body left the range of distances its tensor table covers."""


class TensorField(abc.ABC):
    """A 6x6 fluid tensor JJ(g) that depends on the pose g (body axes, about the body point ``point``)."""

    point: np.ndarray

    @abc.abstractmethod
    def evaluate(self, g) -> tuple[np.ndarray, np.ndarray]:
        """(JJ (6, 6), dJJ (6, 6, 6)) at the pose g (4x4, body -> inertial).

        ``dJJ[k] = d/de JJ(g exp(e E_k))`` at e = 0 (module docstring), in the
        units of JJ per rad (k < 3) or per m (k >= 3).
        """


def _unit(v, name) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
        raise InputError(f"Expected `{name}` to be a nonzero vector of shape (3,), got {v!r}.")
    return a / np.linalg.norm(a)


@dataclass(frozen=True, eq=False)
class PlaneDistanceTable(TensorField):
    """A fluid tensor tabulated against the distance of the body point O from one plane.

    Attributes
    ----------
    distances : (n,) m
        Signed distances ``d = normal . b - offset`` of O from the plane (b the
        inertial position of O), strictly increasing, n >= 4.
    matrices : (n, 6, 6)
        The fluid tensor at each distance, seed order, body axes, about ``point``
        (kg m^2, kg m, kg), with the body in the orientation ``orientation``.
    normal : (3,)
        Unit normal of the plane in inertial axes, pointing into the fluid on the body's side.
    offset : float
        The plane is ``{x : normal . x = offset}``, m.
    orientation : (3, 3)
        The body -> inertial rotation the table was computed at (default 1).
    point : (3,)
        O in body coordinates, m.
    rho : float or None
        Fluid density of the table, kg/m^3.
    label : str
        What it is ("sphere near a rigid seabed", ...).

    Between the samples each entry is a cubic spline (not-a-knot) in d, so
    JJ(d) is twice continuously differentiable; ``evaluate`` outside the
    table raises :class:`TableRangeError`.
    """

    distances: np.ndarray
    matrices: np.ndarray
    normal: np.ndarray = (0.0, 0.0, 1.0)
    offset: float = 0.0
    orientation: np.ndarray = None
    point: np.ndarray = (0.0, 0.0, 0.0)
    rho: float | None = None
    label: str = ""

    def __post_init__(self):
        d = np.array(self.distances, dtype=float)
        m = np.array(self.matrices, dtype=float)
        if d.ndim != 1 or d.shape[0] < MIN_TABLE_DISTANCES:
            raise InputError(f"A tensor table needs at least {MIN_TABLE_DISTANCES} distances (a cubic spline), got "
                             f"shape {d.shape}.")
        if not np.all(np.isfinite(d)) or np.any(np.diff(d) <= 0):
            raise InputError(f"The table's distances must be finite and strictly increasing (m), got {d.tolist()}.")
        if m.shape != (d.shape[0], 6, 6) or not np.all(np.isfinite(m)):
            raise InputError(f"Expected finite matrices of shape ({d.shape[0]}, 6, 6) (one per distance), got {m.shape}.")
        for i in range(d.shape[0]):
            try:
                SpatialInertia(0.5 * (m[i] + m[i].T)).check_positive(rtol=1e-9)
            except NotPositiveError as exc:
                raise NotPositiveError(f"The tensor at distance {d[i]:g} m is not a kinetic energy: {exc}") from None
        R = np.eye(3) if self.orientation is None else np.array(self.orientation, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise InputError(f"`orientation` must be a rotation matrix (3, 3), got {self.orientation!r}.")
        n = _unit(self.normal, "normal")
        p = np.array(self.point, dtype=float)
        if p.shape != (3,):
            raise InputError(f"Expected `point` of shape (3,) in m, got {self.point!r}.")
        sym = 0.5 * (m + np.transpose(m, (0, 2, 1)))
        spline = scipy.interpolate.CubicSpline(d, sym, axis=0, bc_type="not-a-knot")
        for name, value in (("distances", d), ("matrices", sym), ("normal", n), ("orientation", R), ("point", p)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "offset", float(self.offset))
        object.__setattr__(self, "_breaks", spline.x)
        object.__setattr__(self, "_coeffs", np.ascontiguousarray(spline.c))  # (4, n - 1, 6, 6), highest power first
        object.__setattr__(self, "_normal_body", R.T @ n)

    def distance(self, g) -> float:
        """d = normal . b - offset of the pose g (m)."""
        return float(self.normal @ np.asarray(g, dtype=float)[:3, 3] - self.offset)

    def tilt(self, g) -> float:
        """Angle (rad) between the plane's normal in body axes at g and at the tabulated orientation."""
        nb = np.asarray(g, dtype=float)[:3, :3].T @ self.normal
        return float(np.arctan2(np.linalg.norm(np.cross(nb, self._normal_body)), nb @ self._normal_body))

    def at(self, d: float) -> np.ndarray:
        """JJ (6, 6) at distance d (m), within the table."""
        return self._spline(d)[0]

    def _spline(self, d: float):
        """(JJ, dJJ/dd) of the cubic pieces at d (Horner on the spline's coefficients)."""
        self._check(d)
        i = min(max(int(np.searchsorted(self._breaks, d)) - 1, 0), self._breaks.shape[0] - 2)
        s = d - self._breaks[i]
        c0, c1, c2, c3 = self._coeffs[:, i]
        return ((c0 * s + c1) * s + c2) * s + c3, (3.0 * c0 * s + 2.0 * c1) * s + c2

    def _check(self, d):
        lo, hi = self.distances[0], self.distances[-1]
        if not (lo <= d <= hi):
            raise TableRangeError(
                f"The body point is at distance {d:.6g} m from the plane, outside the tensor table "
                f"[{lo:g}, {hi:g}] m{' (' + self.label + ')' if self.label else ''}; extend the sweep "
                "(kbem added-mass --sweep) or shorten the run."
            )

    def evaluate(self, g):
        g = np.asarray(g, dtype=float)
        JJ, slope = self._spline(self.distance(g))
        dJJ = np.zeros((6, 6, 6))
        dJJ[3:] = slope[None] * (g[:3, :3].T @ self.normal)[:, None, None]
        return JJ, dJJ


@dataclass(frozen=True, eq=False)
class VaryingBody:
    """A rigid body with a constant own tensor and a configuration-dependent fluid tensor.

    ``rigid`` (SpatialInertia, about any point: it is moved to ``fluid.point``
    by eq. 2.17) + ``fluid`` (a :class:`TensorField`) is the total JJ(g);
    ``forces`` are force models of :mod:`kirchhoff.forces` (``wrench(t, g, Omega)``).
    """

    rigid: SpatialInertia
    fluid: TensorField
    forces: tuple = ()

    def __post_init__(self):
        if not isinstance(self.rigid, SpatialInertia):
            raise InputError(f"VaryingBody.rigid must be a SpatialInertia (the body's own mass), got "
                             f"{type(self.rigid).__name__}.")
        if not isinstance(self.fluid, TensorField):
            raise InputError(f"VaryingBody.fluid must be a TensorField (e.g. a PlaneDistanceTable), got "
                             f"{type(self.fluid).__name__}.")
        forces = tuple(self.forces) if not hasattr(self.forces, "wrench") else (self.forces,)
        object.__setattr__(self, "forces", forces)
        object.__setattr__(self, "_force_sum", ForceSum(forces))
        object.__setattr__(self, "_rigid", self.rigid.about(self.fluid.point).matrix)

    def total(self, g) -> tuple[np.ndarray, np.ndarray]:
        """(JJ, dJJ) of body + fluid at the pose g (see :meth:`TensorField.evaluate`)."""
        JJ, dJJ = self.fluid.evaluate(g)
        return self._rigid + JJ, dJJ

    def energy(self, g, Omega) -> float:
        """T = 1/2 Omega . JJ(g) Omega, J."""
        Omega = vector6(Omega, "Omega")
        return 0.5 * float(Omega @ self.total(g)[0] @ Omega)

    def configuration_force(self, g, Omega) -> np.ndarray:
        """f_k = 1/2 Omega^T d_k JJ Omega (moment about O N m, force N; body axes)."""
        Omega = vector6(Omega, "Omega")
        return 0.5 * np.einsum("i,kij,j->k", Omega, self.fluid.evaluate(g)[1], Omega)

    def acceleration(self, t: float, g, Omega, extra_wrench=None) -> np.ndarray:
        """dOmega/dt = JJ^-1 (W + f - ad*_Omega JJ Omega - (dJJ/dt) Omega) (module docstring)."""
        Omega = vector6(Omega, "Omega")
        JJ, dJJ = self.total(g)
        W = self._force_sum.wrench(t, np.asarray(g, dtype=float), Omega)
        if extra_wrench is not None:
            W = W + vector6(extra_wrench, "extra_wrench")
        dJJ_Omega = np.einsum("kij,j->ki", dJJ, Omega)       # row k: (d_k JJ) Omega
        f = 0.5 * dJJ_Omega @ Omega
        Jdot_Omega = Omega @ dJJ_Omega                        # sum_k Omega_k (d_k JJ) Omega
        return np.linalg.solve(JJ, W + f - ad_star(Omega) @ (JJ @ Omega) - Jdot_Omega)


@dataclass(frozen=True, repr=False)  # Trajectory's one-line repr
class VaryingTrajectory(Trajectory):
    """A :class:`~kirchhoff.integrators.Trajectory` with a configuration-dependent tensor.

    ``momenta`` and ``energy`` use JJ(g) at each sample; ``casimirs`` are not
    invariants here (the configuration force breaks them), the energy is.
    ``distance`` (n,) m and ``tilt`` (n,) rad: for a :class:`PlaneDistanceTable`,
    the distance of O from the plane and the tilt of the body's normal from
    the tabulated orientation (empty arrays for other fields).
    """

    distance: np.ndarray = None
    tilt: np.ndarray = None

    def __post_init__(self):
        super().__post_init__()
        for name in ("distance", "tilt"):
            a = np.ascontiguousarray(np.zeros(0) if getattr(self, name) is None else getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)


def simulate_varying(body: VaryingBody, Omega0, g0=None, *, t_span, dt: float, save_every: int = 1,
                     progress=None, keep_partial: bool = False) -> VaryingTrajectory:
    """Integrate the Euler-Poincare equations with a configuration-dependent tensor (module docstring).

    Parameters as :func:`kirchhoff.integrators.simulate`: ``Omega0`` (6,)
    (rad/s, m/s, body axes, about O), ``g0`` (4, 4) body -> inertial,
    ``t_span`` (t0, t1) s, ``dt`` s (the step used is (t1 - t0) / ceil((t1 - t0) / dt)).
    RKMK4 only (order 4); raises :class:`TableRangeError` when the body leaves
    its table and :class:`IntegrationError` when the state becomes non-finite.
    ``progress(t)``, if given, is called with the simulated time reached (s) a
    few hundred times; Ctrl-C (KeyboardInterrupt) stops the run and returns
    the samples so far with status "interrupted". ``keep_partial=True``: leaving the
    table or a non-finite state stops the run instead of raising, and returns the
    samples so far (the last one the last step inside the table / finite) with status
    "left the table" or "diverged" and the reason in ``message`` (`kbem simulate`
    writes that run, as it does an interrupted one).
    """
    if not isinstance(body, VaryingBody):
        raise InputError(f"Expected a VaryingBody (rigid tensor + tensor field), got {type(body).__name__}.")
    Omega = check_Omega(Omega0)
    g = check_pose(g0)
    t0, _, n_steps, h, save_every, times = time_grid(t_span, dt, save_every)
    n_save = times.shape[0]
    poses = np.empty((n_save, 4, 4))
    velocities = np.empty((n_save, 6))
    poses[0], velocities[0] = g, Omega
    body.total(g)  # the initial pose inside the table, or a TableRangeError now
    j = 1
    report = max(1, n_steps // 500)
    status, stopped, k = "success", "", 1
    try:
        for k in range(1, n_steps + 1):
            if progress is not None and k % report == 0:
                progress(t0 + k * h)
            try:
                g_new, Omega_new = rkmk4_step(body, t0 + (k - 1) * h, g, Omega, h)
            except TableRangeError as exc:
                error = TableRangeError(f"At step {k} (t = {t0 + k * h:.6g} s): {exc}")
                if not keep_partial:
                    raise error from None
                status, stopped = "left the table", str(error)
                break
            if not (np.all(np.isfinite(g_new)) and np.all(np.isfinite(Omega_new))):
                error = IntegrationError(f"rk4: the state became NaN or inf at step {k} (t = {t0 + k * h:.6g} s, "
                                         f"dt = {h:.3g} s); reduce dt.")
                if not keep_partial:
                    raise error
                status, stopped = "diverged", str(error)
                break
            g, Omega = g_new, Omega_new
            if k % save_every == 0 or k == n_steps:
                poses[j], velocities[j] = g, Omega
                j += 1
    except KeyboardInterrupt:
        status = "interrupted"
    if status != "success":
        if stopped and times[j - 1] < t0 + (k - 1) * h:  # the last state inside the table, if not saved
            times = np.array(times)
            times[j], poses[j], velocities[j] = t0 + (k - 1) * h, g, Omega
            j += 1
        times, poses, velocities = times[:j], poses[:j], velocities[:j]
    taken = n_steps if status == "success" else k - 1  # (interrupted: step k was not finished either)
    JJs = np.array([body.total(p)[0] for p in poses])
    momenta = np.einsum("nij,nj->ni", JJs, velocities)
    plane = body.fluid if isinstance(body.fluid, PlaneDistanceTable) else None
    return VaryingTrajectory(
        times=times, poses=poses, velocities=velocities, momenta=momenta,
        energy=0.5 * np.einsum("ni,ni->n", velocities, momenta),
        casimirs=casimirs(momenta), inertial_impulse=inertial_impulse(poses, momenta),
        method="rk4", dt=h, steps=taken, compiled=False, status=status,
        message=f"rk4 (RKMK4) with a configuration-dependent tensor: {taken} steps of {h:.6g} s "
                f"({len(times)} saved)" + (f"; interrupted (Ctrl-C) at t = {times[-1]:.6g} s, the run up to then "
                                           "is kept." if status == "interrupted" else
                                           f"; stopped at t = {times[-1]:.6g} s, the run up to then is kept: {stopped}"
                                           if stopped else "."),
        distance=None if plane is None else np.array([plane.distance(p) for p in poses]),
        tilt=None if plane is None else np.array([plane.tilt(p) for p in poses]),
    )
