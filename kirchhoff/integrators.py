"""Time integration of Kirchhoff's equations: RKMK4, a Lie-Poisson integrator, and scipy.

``simulate(body, Omega0, g0, t_span=..., dt=..., method=...)`` integrates the
pose ``g`` (4x4, body -> inertial, dg/dt = g Omega^, eq. 2.4) and the body
velocity ``Omega = (omega, v)`` (rad/s, m/s, body axes, about O) of a
:class:`~kirchhoff.dynamics.KirchhoffBody` under eq. 2.23 and returns a
:class:`Trajectory`.

Methods
-------
``"rk4"``
    Runge-Kutta-Munthe-Kaas of order 4 (RKMK4): classical RK4 on
    (theta, Omega) with g(t + tau) = g_n exp(theta(tau)) and
    dtheta/dtau = dexp^-1_{-theta}(Omega) (series to the B_2 term), so the
    pose stays exactly on SE(3) (R orthogonal to round-off) and the global
    error in g and Omega is O(h^4). Not structure preserving: energy and
    Casimirs drift like O(h^4) t.
``"lie-poisson"``
    The discrete Euler-Poincare (Lie group variational) integrator in the
    momentum P = JJ Omega. With X = h xi and f = exp(X) the step is

        (dexp_X^-1)^T JJ xi = P_n,   g_{n+1} = g_n f,   P_{n+1} = Ad_f^T P_n,

    derived from the discrete action sum_n h T(xi_n), g_{n+1} = g_n exp(h xi_n)
    (discrete Hamilton principle with variations g -> g exp(eps eta)). It is
    symplectic, symmetric and of order 2. Why the Casimirs are kept exactly:
    for f = (Q, c), ``Ad_f^T (pi, p) = (Q^T (pi - c x p), Q^T p)``, so
    ``|Q^T p|^2 = |p|^2`` and ``Q^T p . Q^T (pi - c x p) = p . pi - p . (c x p)
    = p . pi``: every step is a coadjoint action, which maps each coadjoint
    orbit {|p|^2 = C1, p . pi = C2} into itself. In floating point they are
    kept to round-off (Q orthogonal to ~1e-16). The energy error is O(h^2)
    and bounded (no drift). The implicit Legendre equation is solved by
    fixed-point iteration to 1e-14 relative. External wrenches enter as two
    half impulses, P+ = P_n + h/2 W_n before and P_{n+1} = P- + h/2 W_{n+1}
    after the free step (discrete Lagrange-d'Alembert), so conservative forces
    (gravity/buoyancy) keep a bounded energy error.
``"scipy"``
    ``scipy.integrate.solve_ivp`` with DOP853 at rtol = atol = 1e-12 on
    (R, b, Omega) in ambient coordinates: the reference solution.

Fast and slow paths: with force models that have numba terms (constant body
wrench, inertial constant wrench, gravity/buoyancy, linear and quadratic
damping, the linear velocity controller) ``"rk4"`` and ``"lie-poisson"`` run
entirely in numba (> 1e6 RK4 steps/s for a free body). A force model on a
Python function of time (``TimeInertialWrench``, ``TimeBodyWrench``, the
Kirchhoff regulator, ...) selects a Python loop with the same scheme, some
300x slower (~5e3 steps/s); ``Trajectory.compiled`` tells which path ran.
"""

from __future__ import annotations

from kirchhoff.errors import InputError, KbemError
import math
from dataclasses import dataclass

import numpy as np
import scipy.integrate

from kirchhoff import _kernels as K
from kirchhoff.dynamics import KirchhoffBody, casimirs, energy, inertial_impulse
from kirchhoff.se3 import ad, pose

__all__ = ["Trajectory", "IntegrationError", "simulate", "rkmk4_step", "METHODS"]

#: The integration methods of :func:`simulate`.
METHODS = ("rk4", "lie-poisson", "scipy")

#: Relative tolerance of the implicit solves of the Lie-Poisson step.
LIE_POISSON_TOL = 1e-14
_LIE_POISSON_MAX_ITER = 100


class IntegrationError(KbemError, ValueError):
    """An integration that cannot be run or did not finish (bad step, blow-up, no convergence)."""


@dataclass(frozen=True)
class Trajectory:
    """A sampled motion of a Kirchhoff body.

    Attributes
    ----------
    times : (n,) s
    poses : (n, 4, 4) body -> inertial ``[[R, b], [0, 1]]`` (b in m)
    velocities : (n, 6) Omega = (omega rad/s, v m/s), body axes, about O
    momenta : (n, 6) P = JJ Omega = (pi kg m^2/s about O, p kg m/s), body axes
    energy : (n,) T = 1/2 Omega . JJ Omega, J
    casimirs : (n, 2) (|p|^2, p . pi)
    inertial_impulse : (n, 6) (R pi + b x R p, R p), inertial axes, about the inertial origin
    method : "rk4", "lie-poisson" or "scipy"
    dt : the step used, s (for "scipy": the output spacing; steps are adaptive)
    steps : number of steps taken (for "scipy": right-hand-side evaluations)
    compiled : True if the numba loop ran, False for the Python loop / scipy
    status : "success" (failures raise IntegrationError)
    message : what ran, in words
    """

    times: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray
    momenta: np.ndarray
    energy: np.ndarray
    casimirs: np.ndarray
    inertial_impulse: np.ndarray
    method: str
    dt: float
    steps: int
    compiled: bool
    status: str
    message: str

    def __post_init__(self):
        for name in ("times", "poses", "velocities", "momenta", "energy", "casimirs", "inertial_impulse"):
            a = np.ascontiguousarray(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __repr__(self) -> str:
        """One line (the generated repr printed every array, pages of numbers in a notebook)."""
        if self.times.shape[0] == 0:
            return f"{type(self).__name__}(no samples, {self.method}, {self.status})"
        b = self.poses[-1, :3, 3]
        return (f"{type(self).__name__}({self.times.shape[0]} samples, t = {self.times[0]:g} .. {self.times[-1]:g} s, "
                f"{self.method} dt = {self.dt:g} s, {self.status}; final position ({b[0]:.6g}, {b[1]:.6g}, "
                f"{b[2]:.6g}) m, energy {self.energy[0]:.6g} -> {self.energy[-1]:.6g} J)")

    def relative_drift(self) -> dict:
        """max_t |I(t) - I(0)| / |I(0)| of the energy and both Casimirs (a Casimir's scale is
        |p|^2 for C1 and |p| |pi| for C2, so that C2 = 0 initially is still measured)."""
        P0 = self.momenta[0]
        s1 = float(P0[3:] @ P0[3:]) or 1.0
        s2 = float(np.linalg.norm(P0[3:]) * np.linalg.norm(P0[:3])) or 1.0
        e0 = abs(float(self.energy[0])) or 1.0
        return {
            "energy": float(np.max(np.abs(self.energy - self.energy[0])) / e0),
            "p2": float(np.max(np.abs(self.casimirs[:, 0] - self.casimirs[0, 0])) / s1),
            "p.pi": float(np.max(np.abs(self.casimirs[:, 1] - self.casimirs[0, 1])) / s2),
        }


# -- validation ------------------------------------------------------------------------

def _check_body(body):
    if not isinstance(body, KirchhoffBody):
        raise InputError(
            f"Expected a KirchhoffBody (total tensor + forces), got {type(body).__name__}; "
            "build one with KirchhoffBody(SpatialInertia(...), forces)."
        )


def check_Omega(Omega0, name: str = "Omega0") -> np.ndarray:
    """A finite 6-vector (omega, v), copied."""
    a = np.array(Omega0, dtype=float)
    if a.shape != (6,):
        raise InputError(f"Expected `{name}` to have shape (6,) ordered (omega, v), got {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise InputError(f"`{name}` holds NaN or inf: {a!r}.")
    return a


def check_pose(g0) -> np.ndarray:
    if g0 is None:
        return np.eye(4)
    g = np.array(g0, dtype=float)
    if g.shape != (4, 4):
        raise InputError(f"Expected the initial pose `g0` to be a 4x4 matrix [[R, b], [0, 1]], got shape {g.shape}.")
    if not np.allclose(g[3], [0.0, 0.0, 0.0, 1.0]):
        raise InputError(f"The last row of the pose `g0` must be [0, 0, 0, 1], got {g[3]}.")
    return pose(g[:3, :3], g[:3, 3])  # validates R (orthogonal, det +1)


def time_grid(t_span, dt, save_every):
    try:
        t0, t1 = (float(x) for x in t_span)
    except (TypeError, ValueError):
        raise InputError(f"Expected `t_span` = (t0, t1) in s, got {t_span!r}.") from None
    if not (np.isfinite(t0) and np.isfinite(t1)) or t1 <= t0:
        raise InputError(f"Expected `t_span` = (t0, t1) with t1 > t0 (s), got {t_span!r}.")
    if not np.isfinite(dt) or dt <= 0:
        raise IntegrationError(f"The step `dt` must be a positive number of s, got {dt!r}.")
    if int(save_every) != save_every or save_every < 1:
        raise InputError(f"`save_every` must be a positive integer (steps between saved samples), got {save_every!r}.")
    save_every = int(save_every)
    n_steps = max(1, math.ceil((t1 - t0) / dt - 1e-9))
    h = (t1 - t0) / n_steps
    saved = list(range(0, n_steps + 1, save_every))
    if saved[-1] != n_steps:
        saved.append(n_steps)
    times = t0 + h * np.array(saved, dtype=float)
    return t0, t1, n_steps, h, save_every, times


def finish_trajectory(body, times, poses, velocities, method, h, steps, compiled, message):
    JJ = body.matrix
    momenta = velocities @ JJ.T
    return Trajectory(
        times=times,
        poses=poses,
        velocities=velocities,
        momenta=momenta,
        energy=energy(JJ, velocities),
        casimirs=casimirs(momenta),
        inertial_impulse=inertial_impulse(poses, momenta),
        method=method,
        dt=h,
        steps=steps,
        compiled=compiled,
        status="success",
        message=message,
    )


# -- one step in Python (any force models) --------------------------------------------

def rkmk4_step(body: KirchhoffBody, t: float, g, Omega, h: float, extra_wrench=None):
    """One RKMK4 step (order 4) of (g, Omega) from t to t + h with any force models.

    ``extra_wrench`` (6,) (moment about O, force, body axes) is held constant
    over the step (zero-order hold, e.g. a digital controller's command).
    Returns (g_new (4, 4), Omega_new (6,)). See the module docstring.
    """
    g = np.asarray(g, dtype=float)
    Om = np.asarray(Omega, dtype=float)

    def dexpinv_neg(theta, v):
        A = ad(theta)
        return v + 0.5 * A @ v + A @ (A @ v) / 12.0

    f = np.empty((4, 4))

    def stage(tau, theta, Om_s):
        K.se3_exp(theta, f)
        return body.acceleration(t + tau, g @ f, Om_s, extra_wrench)

    k1 = stage(0.0, np.zeros(6), Om)
    t1 = Om
    th = 0.5 * h * t1
    O2 = Om + 0.5 * h * k1
    t2 = dexpinv_neg(th, O2)
    k2 = stage(0.5 * h, th, O2)
    th = 0.5 * h * t2
    O3 = Om + 0.5 * h * k2
    t3 = dexpinv_neg(th, O3)
    k3 = stage(0.5 * h, th, O3)
    th = h * t3
    O4 = Om + h * k3
    t4 = dexpinv_neg(th, O4)
    k4 = stage(h, th, O4)
    theta = h / 6.0 * (t1 + 2 * t2 + 2 * t3 + t4)
    K.se3_exp(theta, f)
    return g @ f, Om + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _lie_poisson_step_python(body, t, g, P, h):
    """The Lie-Poisson step of the kernels with Python force models (see module docstring)."""
    JJ, JJinv = np.ascontiguousarray(body.matrix), np.ascontiguousarray(body.inverse)
    W = body.wrench(t, g, JJinv @ P)
    Pp = P + 0.5 * h * W
    xi = np.empty(6)
    its = K.solve_legendre(h, Pp, JJ, JJinv, LIE_POISSON_TOL, _LIE_POISSON_MAX_ITER, xi, np.empty(K.LP_WORK))
    if its < 0:
        return None, None
    f = np.empty((4, 4))
    K.se3_exp(h * xi, f)
    g_new = g @ f
    Pm = np.empty(6)
    K.coadjoint_apply(f, Pp, Pm)
    P_new = Pm.copy()
    scale = max(np.abs(Pm).max(), 1e-300)
    for _ in range(_LIE_POISSON_MAX_ITER):
        new = Pm + 0.5 * h * body.wrench(t + h, g_new, JJinv @ P_new)
        change = np.abs(new - P_new).max()
        P_new = new
        if change <= LIE_POISSON_TOL * scale:
            return g_new, P_new
    return None, None


# -- simulate ----------------------------------------------------------------------------

def simulate(body: KirchhoffBody, Omega0, g0=None, *, t_span, dt: float, method: str = "rk4",
             save_every: int = 1) -> Trajectory:
    """Integrate Kirchhoff's equations 2.23 with the pose kinematics 2.4.

    Parameters
    ----------
    body : KirchhoffBody
        Total tensor JJ (body + fluid) about O and the force models.
    Omega0 : (6,)
        Initial body velocity (omega rad/s, v m/s), body axes, about O.
    g0 : (4, 4), optional
        Initial pose body -> inertial; default the identity.
    t_span : (t0, t1)
        Time interval, s.
    dt : float
        Step in s (> 0). The step used is ``(t1 - t0) / ceil((t1 - t0) / dt)``
        <= dt. For ``"scipy"`` it is only the output spacing.
    method : "rk4" | "lie-poisson" | "scipy"
        See the module docstring (orders, invariants, fast path).
    save_every : int
        Save one sample every this many steps (and always the last one).

    Returns
    -------
    Trajectory
        Raises :class:`IntegrationError` if the run fails (non-finite state,
        Lie-Poisson solve not converged, solve_ivp failure).
    """
    _check_body(body)
    if method not in METHODS:
        raise InputError(f"Unknown integration method {method!r}; expected one of {', '.join(METHODS)}.")
    Omega0 = check_Omega(Omega0)
    g0 = check_pose(g0)
    t0, t1, n_steps, h, save_every, times = time_grid(t_span, dt, save_every)
    if method == "scipy":
        return _simulate_scipy(body, Omega0, g0, t0, t1, times, h)
    terms = body.numba_terms()
    n_save = times.shape[0]
    poses = np.empty((n_save, 4, 4))
    states = np.empty((n_save, 6))
    JJ = np.ascontiguousarray(body.matrix)
    JJinv = np.ascontiguousarray(body.inverse)
    if terms is not None:
        bw, rows, lin, quad = terms.kernel_arrays()
        if method == "rk4":
            status, where = K.rkmk4_loop(n_steps, save_every, h, g0, Omega0, JJ, JJinv, bw, rows, lin, quad,
                                         poses, states)
            velocities = states
        else:
            status, where = K.lie_poisson_loop(n_steps, save_every, h, g0, JJ @ Omega0, JJ, JJinv,
                                               bw, rows, lin, quad, terms.velocity_dependent, LIE_POISSON_TOL,
                                               _LIE_POISSON_MAX_ITER, poses, states)
            velocities = states @ JJinv.T
        _raise_status(status, where, h, t0, method)
        return finish_trajectory(body, times, poses, velocities, method, h, n_steps, True,
                       f"{method}: {n_steps} steps of {h:.6g} s in the compiled (numba) loop.")
    # Python loop: some force model is a Python function.
    g = g0.copy()
    Om = Omega0.copy()
    P = JJ @ Omega0
    poses[0], states[0] = g, Om
    j = 1
    for k in range(1, n_steps + 1):
        t = t0 + (k - 1) * h
        if method == "rk4":
            g, Om = rkmk4_step(body, t, g, Om, h)
        else:
            g, P = _lie_poisson_step_python(body, t, g, P, h)
            if g is None:
                _raise_status(K.STATUS_NO_CONVERGENCE, k, h, t0, method)
            Om = JJinv @ P
        if k % save_every == 0 or k == n_steps:
            if not (np.all(np.isfinite(g)) and np.all(np.isfinite(Om))):
                _raise_status(K.STATUS_NOT_FINITE, k, h, t0, method)
            poses[j], states[j] = g, Om
            j += 1
    return finish_trajectory(body, times, poses, states, method, h, n_steps, False,
                   f"{method}: {n_steps} steps of {h:.6g} s in the Python loop "
                   "(a force model is a Python function and has no numba form).")


def _raise_status(status, where, h, t0, method):
    if status == K.STATUS_OK:
        return
    t = t0 + where * h
    if status == K.STATUS_NOT_FINITE:
        raise IntegrationError(
            f"{method}: the state became NaN or inf by step {where} (t = {t:.6g} s, dt = {h:.3g} s); "
            "the motion blew up: reduce dt or check the forces and the tensor."
        )
    raise IntegrationError(
        f"lie-poisson: the implicit step did not converge to {LIE_POISSON_TOL:g} at step {where} "
        f"(t = {t:.6g} s, dt = {h:.3g} s), or |h omega| exceeded 1 rad; reduce dt."
    )


def _simulate_scipy(body, Omega0, g0, t0, t1, times, h):

    def rhs(t, y):
        R = y[:9].reshape(3, 3)
        Om = y[12:]
        g = np.eye(4)
        g[:3, :3] = R
        g[:3, 3] = y[9:12]
        w = Om[:3]
        Rdot = R @ np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
        return np.concatenate([Rdot.ravel(), R @ Om[3:], body.acceleration(t, g, Om)])

    y0 = np.concatenate([g0[:3, :3].ravel(), g0[:3, 3], Omega0])
    scale = max(1.0, float(np.abs(y0).max()))
    sol = scipy.integrate.solve_ivp(rhs, (t0, t1), y0, method="DOP853", t_eval=times,
                                    rtol=1e-12, atol=1e-12 * scale)
    if sol.status != 0:
        raise IntegrationError(f"scipy: solve_ivp (DOP853) failed: {sol.message}")
    Y = sol.y.T
    poses = np.zeros((Y.shape[0], 4, 4))
    poses[:, :3, :3] = Y[:, :9].reshape(-1, 3, 3)
    poses[:, :3, 3] = Y[:, 9:12]
    poses[:, 3, 3] = 1.0
    return finish_trajectory(body, times, poses, Y[:, 12:].copy(), "scipy", h, int(sol.nfev), False,
                   f"scipy: solve_ivp DOP853, rtol = atol = 1e-12, {sol.nfev} right-hand-side evaluations.")
