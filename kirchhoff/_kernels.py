"""Numba kernels of the Kirchhoff dynamics and its integrators (private).

Every kernel is a small pure ``@njit(cache=True)`` function over float64
arrays, in the thesis conventions of :mod:`kirchhoff.se3`: twists and
momenta/wrenches are 6-vectors ordered (omega, v) and (moment about O, force),
poses are 4x4 ``[[R, b], [0, 1]]`` (body -> inertial), and
``ad*_Omega = [[w x, u x], [0, w x]]`` (thesis, after eq. 2.2).

The force models a kernel understands (see :mod:`kirchhoff.forces`) arrive as
four arrays, the "numba terms":

``body_wrench`` (6,)
    constant wrench in body axes (N m about O, N);
``rows`` (k, 9)
    constant inertial-axes forces ``F`` (N) with couples ``C`` (N m) applied at
    body-fixed points ``r`` (m, body coordinates), one per row ``[F, C, r]``;
    in body axes the force is ``R^T F`` and its moment about O is
    ``R^T C + r x R^T F``;
``linear`` (6, 6)
    linear damping, wrench ``-linear @ Omega``;
``quadratic`` (6, 6)
    quadratic damping, wrench ``-quadratic @ (|Omega| * Omega)`` (elementwise).

An absent damping term may be passed as a (0, 0) array (skipped: faster).

No kernel uses fastmath (NaN/inf must propagate so that the wrappers see them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Status codes returned by the integration loops.
STATUS_OK = 0
STATUS_NOT_FINITE = 1
STATUS_NO_CONVERGENCE = 2

#: Bernoulli numbers B_2, B_4, ..., B_20 divided by (2k)!, for dexp^-1 (see _dexpinv_T_apply).
_BERNOULLI_OVER_FACTORIAL = np.array([
    1.0 / 6.0 / 2.0,
    -1.0 / 30.0 / 24.0,
    1.0 / 42.0 / 720.0,
    -1.0 / 30.0 / 40320.0,
    5.0 / 66.0 / 3628800.0,
    -691.0 / 2730.0 / 479001600.0,
    7.0 / 6.0 / 87178291200.0,
    -3617.0 / 510.0 / 20922789888000.0,
    43867.0 / 798.0 / 6402373705728000.0,
    -174611.0 / 330.0 / 2432902008176640000.0,
])


# -- small vector algebra -------------------------------------------------------------

@njit(cache=True, inline="always")
def cross(a, b, out):
    """out = a x b for 3-vectors (out may not alias a or b)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def matvec(A, x, out):
    """out = A @ x for a square matrix A."""
    n = A.shape[0]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += A[i, j] * x[j]
        out[i] = s


@njit(cache=True, inline="always")
def ad_star_apply(X, P, out):
    """out = ad*_X P = (w x pi + u x p, w x p), X = (w, u), P = (pi, p). Thesis, after eq. 2.2."""
    w0, w1, w2 = X[0], X[1], X[2]
    u0, u1, u2 = X[3], X[4], X[5]
    a0, a1, a2 = P[0], P[1], P[2]
    p0, p1, p2 = P[3], P[4], P[5]
    out[0] = (w1 * a2 - w2 * a1) + (u1 * p2 - u2 * p1)
    out[1] = (w2 * a0 - w0 * a2) + (u2 * p0 - u0 * p2)
    out[2] = (w0 * a1 - w1 * a0) + (u0 * p1 - u1 * p0)
    out[3] = w1 * p2 - w2 * p1
    out[4] = w2 * p0 - w0 * p2
    out[5] = w0 * p1 - w1 * p0


@njit(cache=True, inline="always")
def ad_apply(X, Y, out):
    """out = ad_X Y = [X, Y] = (wX x wY, uX x wY + wX x uY), eq. 2.2."""
    w0, w1, w2 = X[0], X[1], X[2]
    u0, u1, u2 = X[3], X[4], X[5]
    a0, a1, a2 = Y[0], Y[1], Y[2]
    b0, b1, b2 = Y[3], Y[4], Y[5]
    out[0] = w1 * a2 - w2 * a1
    out[1] = w2 * a0 - w0 * a2
    out[2] = w0 * a1 - w1 * a0
    out[3] = (u1 * a2 - u2 * a1) + (w1 * b2 - w2 * b1)
    out[4] = (u2 * a0 - u0 * a2) + (w2 * b0 - w0 * b2)
    out[5] = (u0 * a1 - u1 * a0) + (w0 * b1 - w1 * b0)


@njit(cache=True, inline="always")
def so3_exp(w, R):
    """R = exp(w x) by Rodrigues' formula, w in rad."""
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    if t2 < 1e-16:
        a = 1.0 - t2 / 6.0
        c = 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        c = (1.0 - math.cos(t)) / t2
    x, y, z = w[0], w[1], w[2]
    # R = 1 + a W + c W^2, with W^2 = w w^T - |w|^2 1.
    R[0, 0] = 1.0 + c * (x * x - t2)
    R[1, 1] = 1.0 + c * (y * y - t2)
    R[2, 2] = 1.0 + c * (z * z - t2)
    R[0, 1] = -a * z + c * x * y
    R[1, 0] = a * z + c * x * y
    R[0, 2] = a * y + c * x * z
    R[2, 0] = -a * y + c * x * z
    R[1, 2] = -a * x + c * y * z
    R[2, 1] = a * x + c * y * z


@njit(cache=True, inline="always")
def se3_exp(X, g):
    """g = exp(X^) as a 4x4 pose, X = (w, u): rotation exp(w x), translation J_l(w) u."""
    so3_exp(X[:3], g)   # writes the 3x3 block g[:3, :3]
    t2 = X[0] * X[0] + X[1] * X[1] + X[2] * X[2]
    if t2 < 1e-16:
        c = 0.5 - t2 / 24.0
        d = 1.0 / 6.0 - t2 / 120.0
    else:
        t = math.sqrt(t2)
        c = (1.0 - math.cos(t)) / t2
        d = (t - math.sin(t)) / (t2 * t)
    w0, w1, w2 = X[0], X[1], X[2]
    u0, u1, u2 = X[3], X[4], X[5]
    a0 = w1 * u2 - w2 * u1   # w x u
    a1 = w2 * u0 - w0 * u2
    a2 = w0 * u1 - w1 * u0
    # left Jacobian of SO(3) applied to u: u + c w x u + d w x (w x u)
    g[0, 3] = u0 + c * a0 + d * (w1 * a2 - w2 * a1)
    g[1, 3] = u1 + c * a1 + d * (w2 * a0 - w0 * a2)
    g[2, 3] = u2 + c * a2 + d * (w0 * a1 - w1 * a0)
    g[3, 0] = 0.0
    g[3, 1] = 0.0
    g[3, 2] = 0.0
    g[3, 3] = 1.0


@njit(cache=True, inline="always")
def compose(g, f, out):
    """out = g @ f for 4x4 poses (out may not alias g or f)."""
    for i in range(3):
        for j in range(4):
            s = 0.0
            for k in range(3):
                s += g[i, k] * f[k, j]
            if j == 3:
                s += g[i, 3]
            out[i, j] = s
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True, inline="always")
def compose_rotation(R, Q, out):
    """out = R @ Q for 3x3 matrices (out may not alias R or Q)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = R[i, 0] * Q[0, j] + R[i, 1] * Q[1, j] + R[i, 2] * Q[2, j]


# -- forces and right-hand side --------------------------------------------------------
#
# The kernels below take a scratch vector ``work`` (float64, length given in
# each docstring) instead of allocating, so that the step loops allocate
# nothing per step.

@njit(cache=True, inline="always")
def wrench(R, Omega, body_wrench, rows, linear, quadratic, out):
    """Total wrench (moment about O, force) in body axes of the numba force terms.

    R is the rotation body -> inertial (any array whose [:3, :3] block it is);
    Omega = (omega, v) body axes.
    """
    for i in range(6):
        out[i] = body_wrench[i]
    for k in range(rows.shape[0]):
        # R^T F and R^T C: inertial axes -> body axes.
        f0 = R[0, 0] * rows[k, 0] + R[1, 0] * rows[k, 1] + R[2, 0] * rows[k, 2]
        f1 = R[0, 1] * rows[k, 0] + R[1, 1] * rows[k, 1] + R[2, 1] * rows[k, 2]
        f2 = R[0, 2] * rows[k, 0] + R[1, 2] * rows[k, 1] + R[2, 2] * rows[k, 2]
        c0 = R[0, 0] * rows[k, 3] + R[1, 0] * rows[k, 4] + R[2, 0] * rows[k, 5]
        c1 = R[0, 1] * rows[k, 3] + R[1, 1] * rows[k, 4] + R[2, 1] * rows[k, 5]
        c2 = R[0, 2] * rows[k, 3] + R[1, 2] * rows[k, 4] + R[2, 2] * rows[k, 5]
        r0, r1, r2 = rows[k, 6], rows[k, 7], rows[k, 8]
        out[0] += c0 + r1 * f2 - r2 * f1     # moment about O: R^T C + r x R^T F
        out[1] += c1 + r2 * f0 - r0 * f2
        out[2] += c2 + r0 * f1 - r1 * f0
        out[3] += f0
        out[4] += f1
        out[5] += f2
    # Damping; an absent term is passed as a (0, 0) array and skipped.
    for i in range(linear.shape[0]):
        s = 0.0
        for j in range(6):
            s += linear[i, j] * Omega[j]
        out[i] -= s
    for i in range(quadratic.shape[0]):
        s = 0.0
        for j in range(6):
            s += quadratic[i, j] * abs(Omega[j]) * Omega[j]
        out[i] -= s


@njit(cache=True, inline="always")
def acceleration(JJ, JJinv, Omega, W, out, work):
    """out = dOmega/dt = JJ^-1 (W - ad*_Omega JJ Omega), eq. 2.23 solved for the acceleration.

    work: scratch of length >= 12.
    """
    P = work[0:6]
    a = work[6:12]
    matvec(JJ, Omega, P)
    ad_star_apply(Omega, P, a)
    for i in range(6):
        a[i] = W[i] - a[i]
    matvec(JJinv, a, out)


@njit(cache=True, inline="always")
def _stage(JJ, JJinv, R, Omega, body_wrench, rows, linear, quadratic, out, work):
    """out = dOmega/dt at (R, Omega); work: scratch of length >= 18."""
    W = work[0:6]
    wrench(R, Omega, body_wrench, rows, linear, quadratic, W)
    acceleration(JJ, JJinv, Omega, W, out, work[6:18])


@njit(cache=True, inline="always")
def dexpinv_neg_apply(theta, Omega, out, work):
    """out = dexp^-1_{-theta}(Omega) ~ Omega + [theta, Omega]/2 + [theta, [theta, Omega]]/12.

    The series truncated after the B_2 term, enough for a 4th-order
    Munthe-Kaas method (the next term is O(|theta|^4)). work: length >= 12.
    """
    c1 = work[0:6]
    c2 = work[6:12]
    ad_apply(theta, Omega, c1)
    ad_apply(theta, c1, c2)
    for i in range(6):
        out[i] = Omega[i] + 0.5 * c1[i] + c2[i] / 12.0


# -- RKMK4 -----------------------------------------------------------------------------

#: Length of the scratch vector of rkmk4_step.
RK_WORK = 96


@njit(cache=True, inline="always")
def rkmk4_step(h, g, Omega, JJ, JJinv, body_wrench, rows, linear, quadratic, g_out, Omega_out,
               work, Rs, Q, f):
    """One Runge-Kutta-Munthe-Kaas step of order 4 for dg/dt = g Omega^ (2.4) and 2.23.

    Writes g(t + h) = g exp(theta) and Omega(t + h), theta from classical RK4
    applied to dtheta/dt = dexp^-1_{-theta}(Omega), theta(0) = 0: stage s has
    theta_s = c_s h T_{s-1}, Omega_s = Omega + c_s h k_{s-1} (c = 0, 1/2, 1/2, 1),
    T_s = dexp^-1_{-theta_s}(Omega_s), k_s = dOmega/dt(g exp(theta_s), Omega_s),
    and theta = h sum b_s T_s, Omega_out = Omega + h sum b_s k_s
    (b = 1/6, 1/3, 1/3, 1/6). The stages need only the rotation
    exp(theta_w x) (forces do not depend on b). The stages are a loop so that
    the inlined kernels appear once (compile time).
    Scratch: work (RK_WORK,), Rs and Q (3, 3), f (4, 4).
    """
    need_rotation = rows.shape[0] > 0
    k = work[0:6]
    T = work[6:12]
    Om = work[12:18]
    th = work[18:24]
    tsum = work[24:30]
    ksum = work[30:36]
    tmp = work[36:54]
    for i in range(6):
        tsum[i] = 0.0
        ksum[i] = 0.0
    for s in range(4):
        if s == 0:
            c = 0.0
            b = 1.0 / 6.0
        elif s == 3:
            c = 1.0
            b = 1.0 / 6.0
        else:
            c = 0.5
            b = 1.0 / 3.0
        for i in range(6):
            th[i] = c * h * T[i]
            Om[i] = Omega[i] + c * h * k[i]
        if s == 0:
            for i in range(6):
                th[i] = 0.0
                Om[i] = Omega[i]
                T[i] = Omega[i]          # dexp^-1 at theta = 0 is the identity
        else:
            dexpinv_neg_apply(th, Om, T, tmp)
        if need_rotation and s > 0:
            so3_exp(th[:3], Q)
            compose_rotation(g, Q, Rs)
        else:
            for i in range(3):
                for j in range(3):
                    Rs[i, j] = g[i, j]
        _stage(JJ, JJinv, Rs, Om, body_wrench, rows, linear, quadratic, k, tmp)
        for i in range(6):
            tsum[i] += b * T[i]
            ksum[i] += b * k[i]
    for i in range(6):
        th[i] = h * tsum[i]
        Omega_out[i] = Omega[i] + h * ksum[i]
    se3_exp(th, f)
    compose(g, f, g_out)


@njit(cache=True, inline="always")
def _finite(g, Omega):
    for i in range(6):
        if not math.isfinite(Omega[i]):
            return False
    for i in range(3):
        for j in range(4):
            if not math.isfinite(g[i, j]):
                return False
    return True


@njit(cache=True)
def rkmk4_loop(n_steps, save_every, h, g0, Omega0, JJ, JJinv, body_wrench, rows, linear, quadratic,
               poses, velocities):
    """Integrate n_steps RKMK4 steps, saving every save_every steps and the last one.

    poses (n_save, 4, 4) and velocities (n_save, 6) are preallocated by the
    caller with n_save = n_steps // save_every + 1 (+1 if not divisible).
    Returns (status, index of the failing step or -1).
    """
    g = g0.copy()
    Om = Omega0.copy()
    gn = np.empty((4, 4))
    On = np.empty(6)
    work = np.empty(RK_WORK)
    Rs = np.empty((3, 3))
    Q = np.empty((3, 3))
    f = np.empty((4, 4))
    poses[0] = g
    velocities[0] = Om
    j = 1
    for k in range(1, n_steps + 1):
        rkmk4_step(h, g, Om, JJ, JJinv, body_wrench, rows, linear, quadratic, gn, On, work, Rs, Q, f)
        for a in range(4):
            for b in range(4):
                g[a, b] = gn[a, b]
        for a in range(6):
            Om[a] = On[a]
        if k % save_every == 0 or k == n_steps:
            if not _finite(g, Om):
                return STATUS_NOT_FINITE, k
            poses[j] = g
            velocities[j] = Om
            j += 1
    return STATUS_OK, -1


# -- Lie-Poisson (discrete Euler-Poincare) integrator -------------------------------------

@njit(cache=True, inline="always")
def ad_T_apply(X, P, out):
    """out = ad_X^T P = -ad*_X P (thesis sign)."""
    ad_star_apply(X, P, out)
    for i in range(6):
        out[i] = -out[i]


@njit(cache=True)
def dexpinv_T_apply(X, m, out, work):
    """out = (dexp_X^-1)^T m = sum_n B_n / n! (ad_X^T)^n m, Bernoulli numbers B_n.

    dexp_X^-1 = ad_X / (exp(ad_X) - 1) = 1 - ad_X / 2 + ad_X^2 / 12 - ...; the
    series converges for |omega part of X| < 2 pi and is summed up to ad^20
    or until the terms fall below 1e-17 of |m| (callers keep |X_w| <= 1 rad,
    where the remainder is below 1e-19 relative). work: length >= 12.
    """
    term = work[0:6]
    nxt = work[6:12]
    scale = 0.0
    for i in range(6):
        scale = max(scale, abs(m[i]))
    ad_T_apply(X, m, term)
    for i in range(6):
        out[i] = m[i] - 0.5 * term[i]   # B_0 = 1, B_1 = -1/2; odd B_n vanish beyond
        term[i] = m[i]
    for k in range(_BERNOULLI_OVER_FACTORIAL.shape[0]):
        ad_T_apply(X, term, nxt)
        ad_T_apply(X, nxt, term)        # term = (ad^T)^(2k+2) m
        c = _BERNOULLI_OVER_FACTORIAL[k]
        size = 0.0
        for i in range(6):
            out[i] += c * term[i]
            size = max(size, abs(c * term[i]))
        if size <= 1e-17 * scale:
            break


@njit(cache=True, inline="always")
def coadjoint_apply(f, P, out):
    """out = Ad_f^T P for the pose f = (Q, c): (Q^T (pi - c x p), Q^T p).

    A coadjoint action: it keeps |p|^2 and p . pi (the Casimirs) exactly.
    """
    c0, c1, c2 = f[0, 3], f[1, 3], f[2, 3]
    p0, p1, p2 = P[3], P[4], P[5]
    a0 = P[0] - (c1 * p2 - c2 * p1)
    a1 = P[1] - (c2 * p0 - c0 * p2)
    a2 = P[2] - (c0 * p1 - c1 * p0)
    for i in range(3):
        out[i] = f[0, i] * a0 + f[1, i] * a1 + f[2, i] * a2
        out[3 + i] = f[0, i] * p0 + f[1, i] * p1 + f[2, i] * p2


#: Length of the scratch vector of solve_legendre and lie_poisson_step.
LP_WORK = 96


@njit(cache=True)
def solve_legendre(h, P_plus, JJ, JJinv, tol, max_iter, xi, work):
    """Solve (dexp_{h xi}^-1)^T JJ xi = P_plus for xi by fixed-point iteration.

    Iterates m <- P_plus - ((dexp^-1_{h JJ^-1 m})^T - 1) m, starting from the
    second-order guess m = P_plus + h/2 ad^T_{JJ^-1 P} P, until the change of
    m is below tol * |P_plus|_inf. Writes xi = JJ^-1 m; returns the number of
    iterations, or -1 if not converged (or if |h omega| > 1 rad).
    work: length >= 36.
    """
    m = work[0:6]
    X = work[6:12]
    A = work[12:18]
    tmp = work[18:30]
    scale = 1e-300
    for i in range(6):
        scale = max(scale, abs(P_plus[i]))
    matvec(JJinv, P_plus, xi)
    for i in range(6):
        X[i] = h * xi[i]
    ad_T_apply(X, P_plus, A)
    for i in range(6):
        m[i] = P_plus[i] + 0.5 * A[i]
    for it in range(1, max_iter + 1):
        matvec(JJinv, m, xi)
        for i in range(6):
            X[i] = h * xi[i]
        if X[0] * X[0] + X[1] * X[1] + X[2] * X[2] > 1.0:
            return -1
        dexpinv_T_apply(X, m, A, tmp)
        change = 0.0
        for i in range(6):
            new = P_plus[i] - (A[i] - m[i])
            change = max(change, abs(new - m[i]))
            m[i] = new
        if change <= tol * scale:
            matvec(JJinv, m, xi)
            return it
    return -1


@njit(cache=True)
def lie_poisson_step(h, g, P, JJ, JJinv, body_wrench, rows, linear, quadratic, velocity_dependent,
                     tol, max_iter, g_out, P_out, work, f):
    """One step of the discrete Euler-Poincare (Lie group variational) integrator.

    With forces (discrete Lagrange-d'Alembert, half an impulse each side):
    P+ = P_k + h/2 W_k;  solve (dexp_{h xi}^-1)^T JJ xi = P+;  f = exp(h xi);
    g_{k+1} = g_k f;  P- = Ad_f^T P+;  P_{k+1} = P- + h/2 W_{k+1}. W_{k+1} is
    implicit if the wrench depends on the velocity (damping): solved by
    fixed-point iteration. Returns the iterations of the Legendre solve or -1.
    Scratch: work (LP_WORK,), f (4, 4).
    """
    W = work[0:6]
    Om = work[6:12]
    Pp = work[12:18]
    Pm = work[18:24]
    xi = work[24:30]
    X = work[30:36]
    sub = work[36:72]
    matvec(JJinv, P, Om)
    wrench(g, Om, body_wrench, rows, linear, quadratic, W)
    for i in range(6):
        Pp[i] = P[i] + 0.5 * h * W[i]
    its = solve_legendre(h, Pp, JJ, JJinv, tol, max_iter, xi, sub)
    if its < 0:
        return -1
    for i in range(6):
        X[i] = h * xi[i]
    se3_exp(X, f)
    compose(g, f, g_out)
    coadjoint_apply(f, Pp, Pm)
    # P_{k+1} = P- + h/2 W(g_{k+1}, JJ^-1 P_{k+1})
    for i in range(6):
        P_out[i] = Pm[i]
    scale = 1e-300
    for i in range(6):
        scale = max(scale, abs(Pm[i]))
    n_force = max_iter if velocity_dependent else 1
    converged = not velocity_dependent
    for it in range(n_force):
        matvec(JJinv, P_out, Om)
        wrench(g_out, Om, body_wrench, rows, linear, quadratic, W)
        change = 0.0
        for i in range(6):
            new = Pm[i] + 0.5 * h * W[i]
            change = max(change, abs(new - P_out[i]))
            P_out[i] = new
        if velocity_dependent and change <= tol * scale:
            converged = True
            break
    if not converged:
        return -1
    return its


@njit(cache=True)
def lie_poisson_loop(n_steps, save_every, h, g0, P0, JJ, JJinv, body_wrench, rows, linear, quadratic,
                     velocity_dependent, tol, max_iter, poses, momenta):
    """Integrate n_steps Lie-Poisson steps; saving as in rkmk4_loop (momenta, not velocities).

    Returns (status, index of the failing step or -1).
    """
    g = g0.copy()
    P = P0.copy()
    gn = np.empty((4, 4))
    Pn = np.empty(6)
    work = np.empty(LP_WORK)
    f = np.empty((4, 4))
    poses[0] = g
    momenta[0] = P
    j = 1
    for k in range(1, n_steps + 1):
        its = lie_poisson_step(h, g, P, JJ, JJinv, body_wrench, rows, linear, quadratic,
                               velocity_dependent, tol, max_iter, gn, Pn, work, f)
        if its < 0:
            return STATUS_NO_CONVERGENCE, k
        for a in range(4):
            for b in range(4):
                g[a, b] = gn[a, b]
        for a in range(6):
            P[a] = Pn[a]
        if k % save_every == 0 or k == n_steps:
            if not _finite(g, P):
                return STATUS_NOT_FINITE, k
            poses[j] = g
            momenta[j] = P
            j += 1
    return STATUS_OK, -1
