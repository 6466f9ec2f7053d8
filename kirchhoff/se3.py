"""The Lie group SE(3) and its algebra se(3), in the conventions of the thesis.

Ordering: a twist (element of se(3)) is ``Omega = (omega, v)``, rotation first,
``omega`` the angular velocity and ``v`` the velocity of the body-fixed
reference point O, both in body axes (eq. 2.4).  A wrench or momentum (element
of se(3)*) is ordered the same way: ``(moment about O, force)``.

A pose ``g`` is the 4x4 homogeneous matrix ``[[R, b], [0, 1]]`` mapping body
coordinates to inertial ones, ``x_inertial = R x_body + b`` (eq. 2.1).

Sign of ad*: the thesis (2.2 and after) uses ``ad*_Omega = -ad_Omega^T``
``= [[w x, u x], [0, w x]]``, so that Kirchhoff's equations read
``d/dt(JJ Omega) + ad*_Omega (JJ Omega) = (M_O, F)`` (eq. 2.23).
"""

from __future__ import annotations

import numpy as np

from kirchhoff.errors import InputError

__all__ = [
    "hat",
    "vee",
    "ad",
    "ad_star",
    "Ad",
    "Ad_orthogonal",
    "twist_matrix",
    "so3_exp",
    "so3_log",
    "se3_exp",
    "se3_log",
    "pose",
    "pose_inverse",
]


def _vector3(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,):
        raise InputError(f"Expected `{name}` to have shape (3,), got {a.shape}.")
    return a


def vector6(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (6,):
        raise InputError(f"Expected `{name}` to have shape (6,) ordered (omega, v), got {a.shape}.")
    return a


def _rotation(R, name: str = "R", proper: bool = True) -> np.ndarray:
    a = np.asarray(R, dtype=float)
    if a.shape != (3, 3):
        raise InputError(f"Expected `{name}` to have shape (3, 3), got {a.shape}.")
    if not np.allclose(a @ a.T, np.eye(3), atol=1e-9):
        raise InputError(f"`{name}` is not orthogonal: |R R^T - I| = {np.abs(a @ a.T - np.eye(3)).max():.3g}.")
    if proper and np.linalg.det(a) < 0:
        raise InputError(f"`{name}` is a reflection (det = -1); a pose needs det R = +1.")
    return a


def hat(w) -> np.ndarray:
    """The skew matrix ``w x`` with ``hat(w) @ a == cross(w, a)``."""
    w = _vector3(w, "w")
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(W) -> np.ndarray:
    """Inverse of :func:`hat`: the vector of a 3x3 skew matrix (its skew part)."""
    W = np.asarray(W, dtype=float)
    if W.shape != (3, 3):
        raise InputError(f"Expected a (3, 3) matrix, got {W.shape}.")
    return 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])


def ad(Omega) -> np.ndarray:
    """Adjoint of se(3) on itself, eq. 2.2: ``[[w x, 0], [u x, w x]]``."""
    Omega = vector6(Omega, "Omega")
    W, U = hat(Omega[:3]), hat(Omega[3:])
    out = np.zeros((6, 6))
    out[:3, :3] = W
    out[3:, :3] = U
    out[3:, 3:] = W
    return out


def ad_star(Omega) -> np.ndarray:
    """Coadjoint of the thesis (after eq. 2.2): ``[[w x, u x], [0, w x]] = -ad^T``."""
    Omega = vector6(Omega, "Omega")
    W, U = hat(Omega[:3]), hat(Omega[3:])
    out = np.zeros((6, 6))
    out[:3, :3] = W
    out[:3, 3:] = U
    out[3:, 3:] = W
    return out


def Ad(R, b) -> np.ndarray:
    """Adjoint of the pose (R, b) on se(3), eq. 2.6: ``[[R, 0], [(b x) R, R]]``.

    Maps body-frame twists to inertial-frame twists. With ``R = 1`` it is the
    change of reference point of eq. 2.7: ``(omega, v_A) = Ad(1, r_A) (omega, v_O)``.
    """
    R = _rotation(R)
    b = _vector3(b, "b")
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[3:, :3] = hat(b) @ R
    out[3:, 3:] = R
    return out


def Ad_orthogonal(Q) -> np.ndarray:
    """Action of an orthogonal map Q (rotation or reflection) on twists, eq. 2.18.

    ``diag(det(Q) Q, Q)``: the angular velocity is a pseudo-vector.
    """
    Q = _rotation(Q, "Q", proper=False)
    out = np.zeros((6, 6))
    out[:3, :3] = np.linalg.det(Q) * Q
    out[3:, 3:] = Q
    return out


def twist_matrix(Omega) -> np.ndarray:
    """The 4x4 matrix ``[[w x, v], [0, 0]]`` of a twist (section 2.1)."""
    Omega = vector6(Omega, "Omega")
    out = np.zeros((4, 4))
    out[:3, :3] = hat(Omega[:3])
    out[:3, 3] = Omega[3:]
    return out


def so3_exp(w) -> np.ndarray:
    """Rotation matrix ``exp(w x)`` (Rodrigues), ``w`` in rad."""
    w = _vector3(w, "w")
    theta = np.linalg.norm(w)
    W = hat(w)
    if theta < 1e-8:
        return np.eye(3) + W + 0.5 * W @ W
    return np.eye(3) + np.sin(theta) / theta * W + (1 - np.cos(theta)) / theta**2 * W @ W


def so3_log(R) -> np.ndarray:
    """Rotation vector ``w`` (rad) with ``so3_exp(w) == R``, angle in [0, pi]."""
    R = _rotation(R)
    s = vee(R - R.T)  # R - R^T = 2 sin(theta) hat(axis), so s = 2 sin(theta) axis
    # atan2 keeps full accuracy near 0 and pi, where arccos of the trace loses half the digits.
    theta = float(np.arctan2(0.5 * np.linalg.norm(s), 0.5 * (np.trace(R) - 1.0)))
    if theta < 1e-8:
        return 0.5 * s * (1 + theta**2 / 6)
    if np.pi - theta < 1e-6:
        # Near pi: axis from the symmetric part, (R + R^T)/2 = cos(theta) 1 + (1 - cos(theta)) n n^T.
        B = 0.5 * (0.5 * (R + R.T) + np.eye(3))
        n = B[np.argmax(np.diag(B))]
        n = n / np.linalg.norm(n)
        if s @ n < 0:
            n = -n
        return theta * n
    return theta / (2 * np.sin(theta)) * vee(R - R.T)


def _left_jacobian(w) -> np.ndarray:
    theta = np.linalg.norm(w)
    W = hat(w)
    if theta < 1e-8:
        return np.eye(3) + 0.5 * W + W @ W / 6
    return (
        np.eye(3)
        + (1 - np.cos(theta)) / theta**2 * W
        + (theta - np.sin(theta)) / theta**3 * W @ W
    )


def se3_exp(Omega) -> np.ndarray:
    """Pose ``exp(twist_matrix(Omega))`` as a 4x4 matrix, Omega = (omega, v)."""
    Omega = vector6(Omega, "Omega")
    g = np.eye(4)
    g[:3, :3] = so3_exp(Omega[:3])
    g[:3, 3] = _left_jacobian(Omega[:3]) @ Omega[3:]
    return g


def se3_log(g) -> np.ndarray:
    """Twist (omega, v) with ``se3_exp(twist) == g``, rotation angle in [0, pi]."""
    g = np.asarray(g, dtype=float)
    if g.shape != (4, 4):
        raise InputError(f"Expected a 4x4 pose, got {g.shape}.")
    w = so3_log(g[:3, :3])
    v = np.linalg.solve(_left_jacobian(w), g[:3, 3])
    return np.concatenate([w, v])


def pose(R=None, b=None) -> np.ndarray:
    """Homogeneous 4x4 pose from a rotation R (default 1) and a translation b (m)."""
    g = np.eye(4)
    if R is not None:
        g[:3, :3] = _rotation(R)
    if b is not None:
        g[:3, 3] = _vector3(b, "b")
    return g


def pose_inverse(g) -> np.ndarray:
    """Inverse of a 4x4 pose: ``[[R^T, -R^T b], [0, 1]]``."""
    g = np.asarray(g, dtype=float)
    out = np.eye(4)
    out[:3, :3] = g[:3, :3].T
    out[:3, 3] = -g[:3, :3].T @ g[:3, 3]
    return out
