"""The flow off the hull: potential and velocity at field points in the fluid.

Green's representation for the exterior (fluid) domain
--------------------------------------------------------
Let ``G0(x, y) = 1 / (4 pi |x - y|)`` (1/m), so that ``-Laplace G0 = delta``.
Green's second identity on the fluid region V (bounded by the hull S and a
sphere at infinity, whose contribution vanishes because phi = O(1/r) and
grad phi = O(1/r^2)) gives, for x in V and phi harmonic in V,

    phi(x) = - integral_dV [phi dG0/dnu_y - G0 dphi/dnu] dS_y

with nu the normal pointing OUT OF V. On the hull nu = -n, where n is the
project's normal (out of the body, into the fluid), hence

    phi(x) = integral_S [ phi(y) dG0/dn_y(x, y) - G0(x, y) dphi/dn(y) ] dS_y,     (F1)
    dG0/dn_y = n_y . (x - y) / (4 pi |x - y|^3).

For x inside the body the same integral is 0 (the "extinction" property),
which the tests use as an independent check of the signs. The sign was also
checked on the translating sphere, far field: with phi = -(a/2) U.n and
dphi/dn = U.n the two terms give -a^3/(6 r^2) and -a^3/(3 r^2) times U.x/r,
which add up to the dipole -a^3 U.x / (2 r^3).

Constant panels
---------------
With phi_j and sigma_j = (dphi/dn)_j constant on the flat triangle T_j,

    phi(x) = sum_j phi_j D_j(x) - sigma_j S_j(x),     u(x) = grad phi = sum_j phi_j grad D_j - sigma_j grad S_j,

    D_j(x) = integral_Tj n.(x - y) / (4 pi |x - y|^3) dS = Omega_j(x) / (4 pi)
        (Omega_j the solid angle of T_j seen from x, positive on the fluid side
        of the panel; Van Oosterom & Strackee 1983, IEEE Trans. Biomed. Eng.
        30(2), eq. 8),
    S_j(x) = integral_Tj 1 / (4 pi |x - y|) dS = (sum_k t_k L_k - h Omega_j) / (4 pi)
        (Newman 1986, J. Eng. Math. 20, eq. 2.8, written with the solid angle),
    grad S_j(x) = -(sum_k m_k L_k + n Omega_j) / (4 pi)
        (in-plane part by the divergence theorem on the panel, normal part
        d/dh S = -integral h / (4 pi r^3) dS = -Omega / (4 pi)),
    grad D_j(x) = the Biot-Savart velocity of a unit vortex ring on the panel
        edges, run CLOCKWISE seen from the fluid (v0 -> v2 -> v1 -> v0):
        a constant dipole sheet is equivalent to a vortex ring on its edge
        (Katz & Plotkin, Low-Speed Aerodynamics, 2nd ed., sec. 10.4.2), and the
        orientation follows from d/dh Omega < 0 on the axis of the panel.
        Segment A -> B (Katz & Plotkin eq. 10.115, in the cancellation-free form
        with r1 = x - A, r2 = x - B):
        K = (r1 x r2) (|r1| + |r2|) / (|r1| |r2| (|r1| |r2| + r1.r2)) / (4 pi).

Here h = n.(x - v0) is the height of x above the panel plane, and for edge k
from v_k to v_k+1 (length s_k, outward in-plane normal m_k = t_k x n),
``t_k = (v_k - x).m_k`` and ``L_k = ln((R_k + R_k+1 + s_k) / (R_k + R_k+1 - s_k))``
with R_k = |x - v_k|.

These exact expressions are used for panels nearer than ``near`` panel radii
(centroid-to-vertex distance); the 7-point degree-5 rule (Stroud 1971 T2:5-1,
Dunavant 1985) between ``near`` and ``mid`` radii; the centroid (1-point)
rule further away, where its relative error per panel is below
``(radius / r)^2 / 2``.

Every array is C-contiguous float64; lengths in m, potentials in m^2/s per unit
body velocity (or m^2/s for a combined motion), velocities in m/s.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
import math

import numpy as np
from numba import njit, prange

from bem._numba_config import NJIT, NJIT_PARALLEL
from bem.kernels import FOUR_PI, vertex_offsets

__all__ = [
    "FieldError",
    "FlowField",
    "neumann_data",
    "motion_potential",
    "field_potential",
    "field_velocity",
    "surface_velocity",
    "surface_pressure",
    "NEAR_RADII",
    "MID_RADII",
]

#: Panels nearer than this many panel radii are integrated exactly.
NEAR_RADII = 6.0
#: Panels between NEAR_RADII and this many radii use the 7-point rule; further ones the centroid.
MID_RADII = 16.0

#: A field point within this fraction of a panel's longest edge from the panel counts as on it.
ON_PANEL = 1e-9

_S15 = math.sqrt(15.0)
#: Barycentric coordinates and weights (sum 1) of the 7-point degree-5 rule on a triangle
#: (Stroud 1971, T2:5-1; Dunavant 1985 table, n = 7).
RADON_7 = np.array([
    [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
    [(9.0 - 2.0 * _S15) / 21.0, (6.0 + _S15) / 21.0, (6.0 + _S15) / 21.0],
    [(6.0 + _S15) / 21.0, (9.0 - 2.0 * _S15) / 21.0, (6.0 + _S15) / 21.0],
    [(6.0 + _S15) / 21.0, (6.0 + _S15) / 21.0, (9.0 - 2.0 * _S15) / 21.0],
    [(9.0 + 2.0 * _S15) / 21.0, (6.0 - _S15) / 21.0, (6.0 - _S15) / 21.0],
    [(6.0 - _S15) / 21.0, (9.0 + 2.0 * _S15) / 21.0, (6.0 - _S15) / 21.0],
    [(6.0 - _S15) / 21.0, (6.0 - _S15) / 21.0, (9.0 + 2.0 * _S15) / 21.0],
])
RADON_7_WEIGHTS = np.array([9.0 / 40.0] + [(155.0 + _S15) / 1200.0] * 3 + [(155.0 - _S15) / 1200.0] * 3)


class FieldError(KbemError, ValueError):
    """Bad input to a field evaluation, or a field point where the flow is not defined."""


# ----------------------------------------------------------------------------- point kernels


@njit(**NJIT)
def _exact_panel(x, y, z, tri, normals, j, out):
    """Exact integrals of panel j at (x, y, z) into out (8,).

    out = [D, S, dD/dx, dD/dy, dD/dz, dS/dx, dS/dy, dS/dz] with
    D = Omega / (4 pi) (dimensionless), S in m, grad D in 1/m, grad S dimensionless;
    all NaN when x lies on the panel (within ON_PANEL times its longest edge).
    Formulas in the module docstring.
    """
    nx = normals[j, 0]
    ny = normals[j, 1]
    nz = normals[j, 2]
    # vectors from x to the vertices, and distances
    ax, ay, az, bx, by, bz, cx, cy, cz, ra, rb, rc = vertex_offsets(x, y, z, tri, j)
    h = -(ax * nx + ay * ny + az * nz)
    # twice the area times h is the triple product (v1 - v0) x (v2 - v0) . (x - v0)
    ex1 = bx - ax
    ey1 = by - ay
    ez1 = bz - az
    ex2 = cx - ax
    ey2 = cy - ay
    ez2 = cz - az
    two_area = math.sqrt((ey1 * ez2 - ez1 * ey2) ** 2 + (ez1 * ex2 - ex1 * ez2) ** 2 + (ex1 * ey2 - ey1 * ex2) ** 2)
    den = (ra * rb * rc + (ax * bx + ay * by + az * bz) * rc
           + (ax * cx + ay * cy + az * cz) * rb + (bx * cx + by * cy + bz * cz) * ra)
    omega = 2.0 * math.atan2(two_area * h, den)
    sum_t_l = 0.0
    min_t = np.inf
    max_s = 0.0
    gsx = 0.0
    gsy = 0.0
    gsz = 0.0
    gdx = 0.0
    gdy = 0.0
    gdz = 0.0
    for e in range(3):
        p = 3 * e
        q = 3 * ((e + 1) % 3)
        px = tri[j, p] - x
        py = tri[j, p + 1] - y
        pz = tri[j, p + 2] - z
        qx = tri[j, q] - x
        qy = tri[j, q + 1] - y
        qz = tri[j, q + 2] - z
        rp = math.sqrt(px * px + py * py + pz * pz)
        rq = math.sqrt(qx * qx + qy * qy + qz * qz)
        sx = qx - px
        sy = qy - py
        sz = qz - pz
        s = math.sqrt(sx * sx + sy * sy + sz * sz)
        # outward in-plane edge normal m = t x n
        mx = (sy * nz - sz * ny) / s
        my = (sz * nx - sx * nz) / s
        mz = (sx * ny - sy * nx) / s
        big = rp + rq
        lk = math.log((big + s) / (big - s))
        tk = px * mx + py * my + pz * mz
        sum_t_l += tk * lk
        min_t = min(min_t, tk)
        max_s = max(max_s, s)
        gsx += mx * lk
        gsy += my * lk
        gsz += mz * lk
        # Biot-Savart of the segment from B = v_{k+1} to A = v_k (clockwise ring):
        # r1 = x - B = -q, r2 = x - A = -p; r1 x r2 = q x p
        cxp = qy * pz - qz * py
        cyp = qz * px - qx * pz
        czp = qx * py - qy * px
        f = (rq + rp) / (rq * rp * (rq * rp + (qx * px + qy * py + qz * pz)))
        gdx += cxp * f
        gdy += cyp * f
        gdz += czp * f
    if abs(h) <= ON_PANEL * max_s and min_t >= -ON_PANEL * max_s:
        # x lies on the panel (or its edge): the representation is singular there
        for k in range(8):
            out[k] = np.nan
        return
    out[0] = omega / FOUR_PI
    out[1] = (sum_t_l - h * omega) / FOUR_PI
    out[2] = gdx / FOUR_PI
    out[3] = gdy / FOUR_PI
    out[4] = gdz / FOUR_PI
    out[5] = -(gsx + nx * omega) / FOUR_PI
    out[6] = -(gsy + ny * omega) / FOUR_PI
    out[7] = -(gsz + nz * omega) / FOUR_PI


@njit(**NJIT_PARALLEL)
def _velocity_kernel(points, tri, normals, centroids, areas, radius2, qnodes, qweights,
                     phi, sig, near2, mid2, out):
    """out[i, m, :] = sum_j phi[j, m] grad D_j(x_i) - sig[j, m] grad S_j(x_i)  (m/s).

    points (P, 3); tri (N, 9); normals, centroids (N, 3); areas (N,) m^2; radius2 (N,) m^2;
    qnodes (N, 3 Q) quadrature nodes; qweights (N, Q) weights times area (m^2);
    phi, sig (N, K); near2, mid2 squared radius ratios; out (P, K, 3).
    """
    npts = points.shape[0]
    npan = tri.shape[0]
    nk = phi.shape[1]
    nq = qweights.shape[1]
    for i in prange(npts):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        acc = np.zeros((nk, 3))
        ex = np.empty(8)
        for j in range(npan):
            dx = x - centroids[j, 0]
            dy = y - centroids[j, 1]
            dz = z - centroids[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            nx = normals[j, 0]
            ny = normals[j, 1]
            nz = normals[j, 2]
            if r2 < near2 * radius2[j]:
                _exact_panel(x, y, z, tri, normals, j, ex)
                for m in range(nk):
                    a = phi[j, m]
                    b = sig[j, m]
                    acc[m, 0] += FOUR_PI * (a * ex[2] - b * ex[5])
                    acc[m, 1] += FOUR_PI * (a * ex[3] - b * ex[6])
                    acc[m, 2] += FOUR_PI * (a * ex[4] - b * ex[7])
            elif r2 < mid2 * radius2[j]:
                for g in range(nq):
                    gx = x - qnodes[j, 3 * g]
                    gy = y - qnodes[j, 3 * g + 1]
                    gz = z - qnodes[j, 3 * g + 2]
                    q2 = gx * gx + gy * gy + gz * gz
                    inv3 = qweights[j, g] / (q2 * math.sqrt(q2))
                    nd3 = 3.0 * (nx * gx + ny * gy + nz * gz) / q2
                    for m in range(nk):
                        a = phi[j, m] * inv3
                        c = sig[j, m] * inv3 - a * nd3
                        acc[m, 0] += a * nx + c * gx
                        acc[m, 1] += a * ny + c * gy
                        acc[m, 2] += a * nz + c * gz
            else:
                inv3 = areas[j] / (r2 * math.sqrt(r2))
                nd3 = 3.0 * (nx * dx + ny * dy + nz * dz) / r2
                for m in range(nk):
                    a = phi[j, m] * inv3
                    c = sig[j, m] * inv3 - a * nd3
                    acc[m, 0] += a * nx + c * dx
                    acc[m, 1] += a * ny + c * dy
                    acc[m, 2] += a * nz + c * dz
        for m in range(nk):
            out[i, m, 0] = acc[m, 0] / FOUR_PI
            out[i, m, 1] = acc[m, 1] / FOUR_PI
            out[i, m, 2] = acc[m, 2] / FOUR_PI


@njit(**NJIT_PARALLEL)
def _potential_kernel(points, tri, normals, centroids, areas, radius2, qnodes, qweights,
                      phi, sig, near2, mid2, out):
    """out[i, m] = sum_j phi[j, m] D_j(x_i) - sig[j, m] S_j(x_i)  (eq. F1). Shapes as the velocity kernel; out (P, K)."""
    npts = points.shape[0]
    npan = tri.shape[0]
    nk = phi.shape[1]
    nq = qweights.shape[1]
    for i in prange(npts):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        acc = np.zeros(nk)
        ex = np.empty(8)
        for j in range(npan):
            dx = x - centroids[j, 0]
            dy = y - centroids[j, 1]
            dz = z - centroids[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            nx = normals[j, 0]
            ny = normals[j, 1]
            nz = normals[j, 2]
            if r2 < near2 * radius2[j]:
                _exact_panel(x, y, z, tri, normals, j, ex)
                for m in range(nk):
                    acc[m] += FOUR_PI * (phi[j, m] * ex[0] - sig[j, m] * ex[1])
            elif r2 < mid2 * radius2[j]:
                for g in range(nq):
                    gx = x - qnodes[j, 3 * g]
                    gy = y - qnodes[j, 3 * g + 1]
                    gz = z - qnodes[j, 3 * g + 2]
                    q2 = gx * gx + gy * gy + gz * gz
                    inv1 = qweights[j, g] / math.sqrt(q2)
                    nd = (nx * gx + ny * gy + nz * gz) * inv1 / q2
                    for m in range(nk):
                        acc[m] += phi[j, m] * nd - sig[j, m] * inv1
            else:
                inv1 = areas[j] / math.sqrt(r2)
                nd = (nx * dx + ny * dy + nz * dz) * inv1 / r2
                for m in range(nk):
                    acc[m] += phi[j, m] * nd - sig[j, m] * inv1
        for m in range(nk):
            out[i, m] = acc[m] / FOUR_PI


# ----------------------------------------------------------------------------- validation


def _as_mesh(vertices, faces):
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 4:
        raise FieldError(f"Expected `vertices` to have shape (n >= 4, 3) in m, got {np.shape(vertices)}.")
    if not np.all(np.isfinite(v)):
        raise FieldError("`vertices` contain NaN or inf; validate the mesh with hulls.validate_hull first.")
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] < 4 or not np.issubdtype(f.dtype, np.integer):
        raise FieldError(f"Expected `faces` to be an integer array of shape (m >= 4, 3), got {f.dtype} {f.shape}.")
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise FieldError(f"`faces` index vertices 0..{v.shape[0] - 1} but contain {f.min()}..{f.max()}; "
                         "faces and vertices do not belong together.")
    return v, np.ascontiguousarray(f, dtype=np.int64)


class _Panels:
    """Flat per-panel arrays of a mesh (internal)."""

    def __init__(self, vertices, faces):
        v, f = _as_mesh(vertices, faces)
        t = v[f]  # (N, 3, 3)
        cross = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        two_area = np.linalg.norm(cross, axis=1)
        scale = np.ptp(v, axis=0).max()
        bad = np.flatnonzero(two_area <= 1e-14 * scale * scale)
        if bad.size:
            raise FieldError(f"{bad.size} degenerate (zero-area) panels, e.g. face {bad[0]}; "
                             "repair the mesh with hulls.validate_hull.")
        self.n = f.shape[0]
        self.faces = f
        self.n_vertices = v.shape[0]
        self.tri = np.ascontiguousarray(t.reshape(-1, 9))
        self.areas = 0.5 * two_area
        self.normals = np.ascontiguousarray(cross / two_area[:, None])
        self.centroids = np.ascontiguousarray(t.mean(axis=1))
        self.radius2 = np.ascontiguousarray(((t - self.centroids[:, None, :]) ** 2).sum(axis=2).max(axis=1))
        nodes = np.einsum("qk,nkd->nqd", RADON_7, t)
        self.qnodes = np.ascontiguousarray(nodes.reshape(self.n, -1))
        w = self.areas[:, None] * RADON_7_WEIGHTS[None, :]
        self.qweights = np.ascontiguousarray(w)


def _as_panel_data(values, n_panels, name):
    a = np.asarray(values, dtype=np.float64)
    single = a.ndim == 1
    if single:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] != n_panels:
        raise FieldError(f"Expected `{name}` to have shape ({n_panels},) or ({n_panels}, k): one value per panel "
                         f"(at the panel centroids), got {np.shape(values)}.")
    if not np.all(np.isfinite(a)):
        raise FieldError(f"`{name}` contains NaN or inf; check the BEM solution.")
    return np.ascontiguousarray(a), single


def _as_points(points):
    p = np.ascontiguousarray(points, dtype=np.float64)
    single = p.ndim == 1
    if single:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise FieldError(f"Expected `points` to have shape (P, 3) or (3,) in m, got {np.shape(points)}.")
    if not np.all(np.isfinite(p)):
        raise FieldError("`points` contain NaN or inf.")
    return p, single


def _check(out, pts, what):
    bad = ~np.isfinite(out.reshape(out.shape[0], -1)).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FieldError(f"The {what} is not finite at {int(bad.sum())} field point(s), e.g. point {i} = {pts[i].tolist()}: "
                         "it lies on the hull surface (on a panel or an edge), where the off-surface representation "
                         "is singular. Move field points into the fluid (off the surface), or use surface_velocity().")


# ----------------------------------------------------------------------------- public API


def neumann_data(vertices, faces, point=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The six unit-velocity Neumann data ``dphi_i/dn = n_i`` at the panel centroids, (N, 6).

    Columns in the thesis order Omega = (omega, v): ``(r x n)_x, (r x n)_y, (r x n)_z, n_x, n_y, n_z``
    with r = centroid - point (m) and n the unit outward normal (out of the body). The
    first three are in m (per rad/s), the last three dimensionless (per m/s).
    """
    return _neumann_data(_Panels(vertices, faces), point)


def _neumann_data(panels, point):
    """`neumann_data` of already laid-out panels."""
    o = np.asarray(point, dtype=np.float64)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise FieldError(f"Expected `point` to be three finite coordinates in m, got {point!r}.")
    r = panels.centroids - o
    return np.hstack([np.cross(r, panels.normals), panels.normals])


def motion_potential(potentials, Omega) -> np.ndarray:
    """``phi = sum_i Omega_i phi_i``: the potential of the motion Omega = (omega, v), (N,) in m^2/s.

    ``potentials`` (N, 6) are the unit potentials (columns in the order omega_x..z, v_x..z; any
    (N, 6) per-mode panel data works, e.g. `neumann_data`); Omega (6,) in rad/s and m/s, body frame.
    """
    p = np.asarray(potentials, dtype=np.float64)
    w = np.asarray(Omega, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 6:
        raise FieldError(f"Expected `potentials` to have shape (N, 6), one column per mode, got {p.shape}.")
    if w.shape != (6,) or not np.all(np.isfinite(w)):
        raise FieldError(f"Expected `Omega` to be six finite numbers (wx, wy, wz in rad/s, vx, vy, vz in m/s), got {Omega!r}.")
    return p @ w


class FlowField:
    """A solved surface (panels, phi, dphi/dn) ready for repeated field evaluations.

    The panel geometry and the per-panel data are validated and laid out once, so that many
    small evaluations (streamline integration) do not repeat the set-up. Arguments and results
    as `field_potential` / `field_velocity`.
    """

    def __init__(self, vertices, faces, phi, dphidn, *, near=NEAR_RADII, mid=MID_RADII):
        if not (near >= 0.0 and mid >= near):
            raise FieldError(f"Need 0 <= near <= mid (panel radii), got near={near}, mid={mid}.")
        self._panels = _Panels(vertices, faces)
        self._phi, single_phi = _as_panel_data(phi, self._panels.n, "phi")
        self._sig, single_sig = _as_panel_data(dphidn, self._panels.n, "dphidn")
        if self._phi.shape[1] != self._sig.shape[1]:
            raise FieldError(f"`phi` has {self._phi.shape[1]} columns but `dphidn` has {self._sig.shape[1]}; "
                             "give one Neumann column per potential column (e.g. neumann_data(...) with the six modes).")
        self._single = single_phi and single_sig
        self.near = float(near)
        self.mid = float(mid)

    @property
    def n_panels(self) -> int:
        return self._panels.n

    @property
    def panel_radius(self) -> np.ndarray:
        """(N,) largest centroid-to-vertex distance of each panel, m."""
        return np.sqrt(self._panels.radius2)

    @property
    def centroids(self) -> np.ndarray:
        return self._panels.centroids

    def _run(self, kernel, points, shape_tail):
        pts, single_pt = _as_points(points)
        out = np.empty((pts.shape[0], self._phi.shape[1]) + shape_tail)
        p = self._panels
        kernel(pts, p.tri, p.normals, p.centroids, p.areas, p.radius2, p.qnodes, p.qweights,
               self._phi, self._sig, self.near ** 2, self.mid ** 2, out)
        _check(out, pts, "velocity" if shape_tail else "potential")
        if self._single:
            out = out[:, 0]
        return out[0] if single_pt else out

    def potential(self, points) -> np.ndarray:
        """phi at points (P, 3) m: (P,) or (P, k)."""
        return self._run(_potential_kernel, points, ())

    def velocity(self, points) -> np.ndarray:
        """grad phi at points (P, 3) m: (P, 3) or (P, k, 3), m/s."""
        return self._run(_velocity_kernel, points, (3,))


def field_potential(vertices, faces, phi, dphidn, points, *, near=NEAR_RADII, mid=MID_RADII) -> np.ndarray:
    """The potential at field points by Green's representation (eq. F1 of the module docstring).

    Args:
        vertices: (n, 3) float, m. faces: (N, 3) int, counter-clockwise seen from the fluid.
        phi: (N,) or (N, k) surface potential at the panel centroids (m^2/s or per unit velocity).
        dphidn: (N,) or (N, k) its normal derivative along the outward normal (m/s or per unit velocity),
            e.g. `neumann_data` columns.
        points: (P, 3) or (3,) field points in m, body frame, in the fluid (inside the body the
            result is ~0; on the surface it is undefined and raises FieldError).
        near, mid: panel radii below which a panel is integrated exactly / by the 7-point rule.

    Returns:
        (P,) if phi and dphidn are 1-D, else (P, k); a single point drops the P axis.
    """
    return FlowField(vertices, faces, phi, dphidn, near=near, mid=mid).potential(points)


def field_velocity(vertices, faces, phi, dphidn, points, *, near=NEAR_RADII, mid=MID_RADII) -> np.ndarray:
    """The fluid velocity ``grad phi`` (m/s, body-frame axes) at field points in the fluid.

    The gradient of eq. F1 with constant panels: exact single-layer and vortex-ring (double-layer)
    gradients for panels nearer than ``near`` panel radii, the 7-point rule up to ``mid`` radii, the
    centroid rule beyond. Arguments as `field_potential`.

    This is the absolute fluid velocity (of the fluid relative to the fluid at infinity) seen in
    body axes; the flow relative to the body is ``grad phi - (v + omega x r)``.

    Returns:
        (P, 3) if phi and dphidn are 1-D, else (P, k, 3); a single point drops the P axis.
    """
    return FlowField(vertices, faces, phi, dphidn, near=near, mid=mid).velocity(points)


def _edge_neighbours(faces, n_vertices):
    """(N, 3) index of the face across each edge (v0v1, v1v2, v2v0) of a closed manifold mesh."""
    e = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
    key = np.sort(e, axis=1) @ np.array([n_vertices, 1], dtype=np.int64)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    _, counts = np.unique(sorted_key, return_counts=True)
    if counts.size == 0 or np.any(counts != 2):
        raise FieldError("The hull is not a closed manifold (an edge is shared by other than two faces); "
                         "surface velocities need a closed, validated hull (hulls.validate_hull).")
    pair = order.reshape(-1, 2)
    other = np.empty(e.shape[0], dtype=np.int64)
    other[pair[:, 0]] = pair[:, 1] // 3
    other[pair[:, 1]] = pair[:, 0] // 3
    return other.reshape(-1, 3)


def surface_velocity(vertices, faces, phi, dphidn) -> np.ndarray:
    """The fluid velocity ``grad phi`` on the hull, per panel (m/s, body axes).

    The tangential gradient g of panel j is the least-squares fit, in the panel's plane, of
    ``phi_k - phi_j - sigma_j (c_k - c_j).n_j = g . (c_k - c_j)`` over the three edge
    neighbours k (c the centroids; the sigma term removes the normal offset of a neighbour on a
    curved hull); the normal part is dphidn = sigma. Exact for a linear phi on a flat region,
    first-order in the panel size on a curved hull. phi, dphidn (N,) or (N, k);
    returns (N, 3) or (N, k, 3).
    """
    return _surface_velocity(_Panels(vertices, faces), phi, dphidn)


def _surface_velocity(panels, phi, dphidn):
    """`surface_velocity` of already laid-out panels."""
    phi_a, single_phi = _as_panel_data(phi, panels.n, "phi")
    sig_a, single_sig = _as_panel_data(dphidn, panels.n, "dphidn")
    if phi_a.shape[1] != sig_a.shape[1]:
        raise FieldError(f"`phi` has {phi_a.shape[1]} columns but `dphidn` has {sig_a.shape[1]}.")
    nb = _edge_neighbours(panels.faces, panels.n_vertices)
    n = panels.normals
    t = panels.tri.reshape(-1, 3, 3)
    e1 = t[:, 1] - t[:, 0]
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(n, e1)
    d = panels.centroids[nb] - panels.centroids[:, None, :]          # (N, 3 neighbours, 3)
    a = np.stack([np.einsum("nkd,nd->nk", d, e1), np.einsum("nkd,nd->nk", d, e2)], axis=2)  # (N, 3, 2)
    dn = np.einsum("nkd,nd->nk", d, n)                                 # (N, 3)
    b = phi_a[nb] - phi_a[:, None, :] - sig_a[:, None, :] * dn[:, :, None]   # (N, 3, K)
    ata = np.einsum("nki,nkj->nij", a, a)
    atb = np.einsum("nki,nkm->nim", a, b)
    coef = np.linalg.solve(ata, atb)                                   # (N, 2, K)
    grad = coef[:, 0, :, None] * e1[:, None, :] + coef[:, 1, :, None] * e2[:, None, :] + sig_a[:, :, None] * n[:, None, :]
    return grad[:, 0, :] if (single_phi and single_sig) else grad


def surface_pressure(vertices, faces, potentials, Omega, *, point=(0.0, 0.0, 0.0), rho=1025.0) -> np.ndarray:
    """Pressure on the hull relative to the far field, ``p - p_inf`` (Pa) per panel, for a steady motion.

    The body moves with the constant body-frame velocity Omega = (omega, v) (rad/s, m/s) about
    ``point``; the potential is steady in body axes, so ``d phi/dt = -(v + omega x r) . grad phi``
    and Bernoulli's equation (2.13) without gravity gives

        p - p_inf = rho [ (v + omega x r) . grad phi - |grad phi|^2 / 2 ],

    r = centroid - point. For a pure translation this is ``rho/2 (|v|^2 - |grad phi - v|^2)``,
    i.e. the pressure coefficient ``1 - |u_rel|^2 / |v|^2`` times ``rho |v|^2 / 2``. It omits the
    ``-rho d(phi)/dt`` of an accelerating body. potentials (N, 6) unit potentials; rho in kg/m^3.
    """
    phi = motion_potential(potentials, Omega)
    w = np.asarray(Omega, dtype=np.float64)
    if not (np.isfinite(rho) and rho > 0):
        raise FieldError(f"`rho` must be a positive density in kg/m^3, got {rho}.")
    panels = _Panels(vertices, faces)
    nd = _neumann_data(panels, point)
    grad = _surface_velocity(panels, phi, nd @ w)
    r = panels.centroids - np.asarray(point, dtype=np.float64)
    body = w[3:] + np.cross(w[:3], r)
    return rho * (np.einsum("ij,ij->i", body, grad) - 0.5 * np.einsum("ij,ij->i", grad, grad))
