"""Panel integrals of the Laplace Green function over flat triangles (numba).

The Green function of the unbounded fluid (no free surface) is
``G(x, y) = 1 / (4 pi |x - y|)`` (1/m), the fundamental solution of ``-Laplace``.
A panel is a flat triangle with vertices ``(v0, v1, v2)`` counter-clockwise
seen from the fluid, so its unit normal ``n = (v1 - v0) x (v2 - v0) / (2 A)``
points out of the body into the fluid. All lengths in m.

Two families of integrals, each exact or by quadrature:

* double layer ``integral_T d/dn_y (1/|x - y|) dS_y``, which for a flat
  triangle is the signed solid angle ``Omega_T(x) = integral_T (y - x).n / |y - x|^3 dS``
  (sr); positive when x sees the back (body) side of the panel. Exact closed
  form of Van Oosterom & Strackee (1983), IEEE Trans. Biomed. Eng. 30(2),
  eq. (8): ``tan(Omega/2) = R0.(R1 x R2) / (r0 r1 r2 + (R0.R1) r2 + (R0.R2) r1 + (R1.R2) r0)``.
  The principal value at a point inside the panel's own plane and triangle is 0.
* single layer ``integral_T 1/(4 pi |x - y|) dS_y`` (m): two independent
  exact closed forms, both valid at the singular self point: Wilton, Rao,
  Glisson, Schaubert, Al-Bundak & Butler (1984), IEEE Trans. Antennas Propag.
  32(3), eq. (4) (:func:`single_layer_exact`), and Newman (1986), J. Eng.
  Math. 20, eq. (2.8), which reuses the solid angle (:func:`panel_integrals`,
  the one the assembly uses; the tests check the two against each other and
  against quadrature); symmetric Gauss
  rules on the triangle (Strang & Fix 1973 3-point degree-2, the 1-point
  centroid rule) and, for far targets, the panel's multipole expansion to
  second order (as accurate as the 3-point rule, at one square root).

Layout: every kernel takes the panels as one :class:`bem.panels.Panels`
bundle ``p`` of C-contiguous float64 arrays (``p.tri`` (N, 9) the three
vertices of panel j in ``p.tri[j, 0:3], [3:6], [6:9]``, ``p.normals``,
``p.centroids``, ``p.areas``, ``p.radius2``, ``p.edges``, ``p.moments``,
``p.qpoints`` and the transposed ``p.table`` of the vectorised far-field pass;
see that class for units), and a panel index j.

The point functions take the target coordinates as three scalars, the bundle
and a panel index; the row kernels (``*_matrix``) loop in parallel over
targets (rows), each row written only by its own iteration, into an output the
caller allocated. A row kernel takes ``self_index`` (M,) int64: the panel on
which target i lies (its principal value is used), or -1 for a target off the
surface. The sources are any bundle: the mesh's own panels, or another panel
set such as the mirror image of the mesh in a wall (an image operator).

Sign convention: ``Omega_j(x)`` here is positive when x sees the body side of
the panel (x inside the body); :mod:`bem.field` uses the fluid-side sign
``-Omega_j``, as its formulas read more naturally in the fluid.
"""

from __future__ import annotations

import math

from numba import njit, prange

from bem._numba_config import NJIT, NJIT_PARALLEL

__all__ = [
    "FOUR_PI",
    "solid_angle",
    "single_layer_exact",
    "panel_integrals",
    "single_layer_centroid",
    "single_layer_gauss3",
    "single_layer_quadrupole",
    "far_field_row",
    "SERIES_LIMIT",
    "single_layer",
    "solid_angle_matrix",
    "single_layer_matrix",
    "vertex_offsets",
]

FOUR_PI = 4.0 * math.pi

#: |tan(Omega/2)| below which the arctangent is its series (see :func:`_atan2`).
SERIES_LIMIT = 0.05


@njit(**NJIT)
def _atan2(num, den):
    """``atan2(num, den)``; for ``|num| < 0.05 den`` by its Taylor series to t^11.

    The truncation error is below t^13/13, i.e. < 2e-17 relative for
    |t| < 0.05: the same value as math.atan2 to round-off, at a fraction of
    the cost (most panel pairs of a large mesh see each other under a tiny angle).
    """
    if den > 0.0 and abs(num) < SERIES_LIMIT * den:
        t = num / den
        t2 = t * t
        return t * (1.0 - t2 * (1.0 / 3.0 - t2 * (0.2 - t2 * (1.0 / 7.0 - t2 * (1.0 / 9.0 - t2 / 11.0)))))
    return math.atan2(num, den)


@njit(**NJIT)
def vertex_offsets(x, y, z, tri, j):
    """The vectors from (x, y, z) to the vertices of panel j and their lengths, m.

    Returns ``(ax, ay, az, bx, by, bz, cx, cy, cz, ra, rb, rc)``: ``a = v0 - x``,
    ``b = v1 - x``, ``c = v2 - x`` and ``ra = |a|``, ``rb = |b|``, ``rc = |c|``.
    """
    ax = tri[j, 0] - x
    ay = tri[j, 1] - y
    az = tri[j, 2] - z
    bx = tri[j, 3] - x
    by = tri[j, 4] - y
    bz = tri[j, 5] - z
    cx = tri[j, 6] - x
    cy = tri[j, 7] - y
    cz = tri[j, 8] - z
    ra = math.sqrt(ax * ax + ay * ay + az * az)
    rb = math.sqrt(bx * bx + by * by + bz * bz)
    rc = math.sqrt(cx * cx + cy * cy + cz * cz)
    return ax, ay, az, bx, by, bz, cx, cy, cz, ra, rb, rc


@njit(**NJIT)
def solid_angle(x, y, z, p, j):
    """Signed solid angle (sr) of panel j seen from (x, y, z).

    Van Oosterom & Strackee (1983) eq. (8). The numerator
    ``R0.(R1 x R2)`` is computed as ``2 A n.(v0 - x)`` (identical in exact
    arithmetic, ``R0.(R1 x R2) = R0.((R1 - R0) x (R2 - R0))``), which keeps its
    relative accuracy for distant targets. Positive when x is on the body side
    of the panel (``(v0 - x).n > 0``). Not for a target inside the triangle
    itself (the principal value there is 0; callers handle the self panel).
    """
    ax, ay, az, bx, by, bz, cx, cy, cz, ra, rb, rc = vertex_offsets(x, y, z, p.tri, j)
    num = 2.0 * p.areas[j] * (ax * p.normals[j, 0] + ay * p.normals[j, 1] + az * p.normals[j, 2])
    den = (ra * rb * rc
           + (ax * bx + ay * by + az * bz) * rc
           + (ax * cx + ay * cy + az * cz) * rb
           + (bx * cx + by * cy + bz * cz) * ra)
    return 2.0 * _atan2(num, den)


@njit(**NJIT)
def panel_integrals(x, y, z, p, j, is_self):
    """Solid angle (sr) and single layer (m) of panel j at (x, y, z), both exact, together.

    The solid angle by Van Oosterom & Strackee (1983) eq. (8) (0 on the own
    panel, ``is_self``, its principal value). The single layer by Newman
    (1986), J. Eng. Math. 20, eq. (2.8) for a constant source on a flat
    polygon, which reuses that solid angle and the vertex distances:

        integral 1/|x - y| dS = sum_edges t_e ln((R_a + R_b + s_e)/(R_a + R_b - s_e)) + h Omega,

    edge e from vertex a to b, length s_e, outward in-plane unit normal u_e,
    ``t_e = (a - x).u_e``, R_a, R_b the distances from x to its end points,
    ``h = (x - v0).n`` the height above the panel plane and Omega the solid
    angle of :func:`solid_angle` (so ``h Omega <= 0``: for h > 0, Omega < 0).
    The logarithm is evaluated as ``log1p(2 s/(R_a + R_b - s))`` (accurate for
    distant targets too); an edge whose segment passes through x adds nothing
    (t_e = 0). ``edges[j] = (u_0, u_1, u_2, s_0, s_1, s_2)``, edge k from
    vertex k to vertex k+1.
    Returns ``(Omega, integral G dS)`` with G = 1/(4 pi |x - y|).
    """
    ax, ay, az, bx, by, bz, cx, cy, cz, ra, rb, rc = vertex_offsets(x, y, z, p.tri, j)
    edges = p.edges
    an = ax * p.normals[j, 0] + ay * p.normals[j, 1] + az * p.normals[j, 2]  # = -h
    if is_self:
        omega = 0.0
    else:
        den = (ra * rb * rc
               + (ax * bx + ay * by + az * bz) * rc
               + (ax * cx + ay * cy + az * cz) * rb
               + (bx * cx + by * cy + bz * cz) * ra)
        omega = 2.0 * _atan2(2.0 * p.areas[j] * an, den)
    total = -an * omega
    t = ax * edges[j, 0] + ay * edges[j, 1] + az * edges[j, 2]
    g = ra + rb - edges[j, 9]
    if t != 0.0 and g > 0.0:
        total += t * math.log1p(2.0 * edges[j, 9] / g)
    t = bx * edges[j, 3] + by * edges[j, 4] + bz * edges[j, 5]
    g = rb + rc - edges[j, 10]
    if t != 0.0 and g > 0.0:
        total += t * math.log1p(2.0 * edges[j, 10] / g)
    t = cx * edges[j, 6] + cy * edges[j, 7] + cz * edges[j, 8]
    g = rc + ra - edges[j, 11]
    if t != 0.0 and g > 0.0:
        total += t * math.log1p(2.0 * edges[j, 11] / g)
    return omega, total / FOUR_PI


@njit(**NJIT)
def single_layer_exact(x, y, z, p, j):
    """``integral over panel j of 1/(4 pi |x - y|) dS_y`` in m, exact.

    Wilton et al. (1984) eq. (4): with d the signed height of x above the
    panel plane and, for each edge (from p to q, unit direction l, outward
    in-plane normal u = l x n), t = (p - x).u the signed in-plane distance of
    x to the edge line, l- = (p - x).l, l+ = l- + |q - p|, R-/R+ the distances
    to p/q and R0^2 = t^2 + d^2:

        integral 1/R dS = sum_edges t ln((R+ + l+)/(R- + l-))
                          - |d| sum_edges [atan(t l+/(R0^2 + |d| R+)) - atan(t l-/(R0^2 + |d| R-))].

    ``R + l`` is evaluated as ``R0^2 / (R - l)`` when l < 0 (same value, no
    cancellation), and an edge whose line passes through x (R0 = 0) adds
    nothing (t ln(.) -> 0). Valid at the self point (x = centroid, d = 0).
    """
    tri = p.tri
    nx = p.normals[j, 0]
    ny = p.normals[j, 1]
    nz = p.normals[j, 2]
    d = (x - tri[j, 0]) * nx + (y - tri[j, 1]) * ny + (z - tri[j, 2]) * nz
    ad = abs(d)
    d2 = d * d
    sum_log = 0.0
    sum_atan = 0.0
    for e in range(3):
        a = 3 * e
        q = 3 * ((e + 1) % 3)
        px = tri[j, a] - x
        py = tri[j, a + 1] - y
        pz = tri[j, a + 2] - z
        qx = tri[j, q] - x
        qy = tri[j, q + 1] - y
        qz = tri[j, q + 2] - z
        ex = qx - px
        ey = qy - py
        ez = qz - pz
        length = math.sqrt(ex * ex + ey * ey + ez * ez)
        lx = ex / length
        ly = ey / length
        lz = ez / length
        # outward in-plane edge normal u = l x n (counter-clockwise panel)
        ux = ly * nz - lz * ny
        uy = lz * nx - lx * nz
        uz = lx * ny - ly * nx
        t = px * ux + py * uy + pz * uz
        lm = px * lx + py * ly + pz * lz
        lp = lm + length
        rm = math.sqrt(px * px + py * py + pz * pz)
        rp = math.sqrt(qx * qx + qy * qy + qz * qz)
        r02 = t * t + d2
        if r02 > 0.0:
            fp = rp + lp if lp >= 0.0 else r02 / (rp - lp)
            fm = rm + lm if lm >= 0.0 else r02 / (rm - lm)
            sum_log += t * math.log(fp / fm)
            if ad > 0.0:
                sum_atan += math.atan(t * lp / (r02 + ad * rp)) - math.atan(t * lm / (r02 + ad * rm))
    return (sum_log - ad * sum_atan) / FOUR_PI


@njit(**NJIT)
def single_layer_centroid(x, y, z, p, j):
    """Centroid (1-point, degree-1) rule for the single layer of panel j, m."""
    dx = p.centroids[j, 0] - x
    dy = p.centroids[j, 1] - y
    dz = p.centroids[j, 2] - z
    return p.areas[j] / (FOUR_PI * math.sqrt(dx * dx + dy * dy + dz * dz))


@njit(**NJIT)
def single_layer_gauss3(x, y, z, p, j):
    """Strang-Fix 3-point (degree-2) rule for the single layer of panel j, m."""
    qpoints = p.qpoints
    s = 0.0
    for k in range(3):
        dx = qpoints[j, 3 * k] - x
        dy = qpoints[j, 3 * k + 1] - y
        dz = qpoints[j, 3 * k + 2] - z
        s += 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
    return p.areas[j] * s / (3.0 * FOUR_PI)


@njit(**NJIT)
def single_layer_quadrupole(x, y, z, p, j):
    """Single layer of panel j by its multipole expansion to second order, m.

    Taylor expansion of 1/|x - y| about the centroid c (r = c - x, R = |r|,
    the first moment vanishes about the centroid):
    ``integral 1/|x - y| dS = A/R + (3 r.I.r - R^2 tr I) / (2 R^5) + O(A rho^3 / R^4)``
    with ``I = integral (y - c)(y - c)^T dS`` the panel's second-moment tensor,
    ``moments[j] = (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` in m^4. Same degree as the
    3-point rule (exact for quadratic variation) at the cost of one square root.
    """
    moments = p.moments
    dx = p.centroids[j, 0] - x
    dy = p.centroids[j, 1] - y
    dz = p.centroids[j, 2] - z
    r2 = dx * dx + dy * dy + dz * dz
    inv_r = 1.0 / math.sqrt(r2)
    ixx = moments[j, 0]
    iyy = moments[j, 1]
    izz = moments[j, 2]
    rir = (ixx * dx * dx + iyy * dy * dy + izz * dz * dz
           + 2.0 * (moments[j, 3] * dx * dy + moments[j, 4] * dx * dz + moments[j, 5] * dy * dz))
    inv_r2 = inv_r * inv_r
    return inv_r * (p.areas[j] + 0.5 * (3.0 * rir * inv_r2 - (ixx + iyy + izz)) * inv_r2) / FOUR_PI


@njit(**NJIT)
def single_layer(x, y, z, p, j, is_self, near2):
    """Single layer of panel j at (x, y, z) by the rule its distance calls for, m.

    With ``r2 = |x - c_j|^2`` and ``radius2[j]`` the panel's squared radius:
    exact (Wilton et al. 1984) for the self panel and for ``r2 < near2 * radius2[j]``,
    else the second-order multipole :func:`single_layer_quadrupole`.
    ``near2`` is a squared distance ratio (dimensionless).
    """
    dx = p.centroids[j, 0] - x
    dy = p.centroids[j, 1] - y
    dz = p.centroids[j, 2] - z
    r2 = dx * dx + dy * dy + dz * dz
    if is_self or r2 < near2 * p.radius2[j]:
        return single_layer_exact(x, y, z, p, j)
    return single_layer_quadrupole(x, y, z, p, j)


@njit(**NJIT)
def far_field_row(x, y, z, p, near2, omega, single, exact):
    """Solid angles and single layers of all panels at one target, far-field formulas.

    For every panel j, without branches (so the loop vectorises):
    ``omega[j]`` the solid angle (Van Oosterom & Strackee 1983, its
    arctangent by the series of :func:`_atan2`), ``single[j]`` the single layer
    by the second-order multipole (:func:`single_layer_quadrupole`), and
    ``exact[j] = True`` where these do not apply and the caller must use
    :func:`panel_integrals`: the series is outside its range
    (``|tan(Omega/2)| >= SERIES_LIMIT`` or den <= 0), or the target is within
    ``sqrt(near2)`` panel radii of the centroid. table (23, N) from
    :func:`panel_table`; omega, single (N,) float64 and exact (N,) bool are
    written, not read.
    """
    table = p.table
    n = table.shape[1]
    for j in range(n):
        ax = table[0, j] - x
        ay = table[1, j] - y
        az = table[2, j] - z
        bx = table[3, j] - x
        by = table[4, j] - y
        bz = table[5, j] - z
        cx = table[6, j] - x
        cy = table[7, j] - y
        cz = table[8, j] - z
        ra = math.sqrt(ax * ax + ay * ay + az * az)
        rb = math.sqrt(bx * bx + by * by + bz * bz)
        rc = math.sqrt(cx * cx + cy * cy + cz * cz)
        num = table[9, j] * ax + table[10, j] * ay + table[11, j] * az
        den = (ra * rb * rc + (ax * bx + ay * by + az * bz) * rc
               + (ax * cx + ay * cy + az * cz) * rb + (bx * cx + by * cy + bz * cz) * ra)
        t = num / den
        t2 = t * t
        omega[j] = 2.0 * t * (1.0 - t2 * (1.0 / 3.0 - t2 * (0.2 - t2 * (1.0 / 7.0 - t2 * (1.0 / 9.0 - t2 / 11.0)))))
        dx = table[12, j] - x
        dy = table[13, j] - y
        dz = table[14, j] - z
        r2 = dx * dx + dy * dy + dz * dz
        inv_r = 1.0 / math.sqrt(r2)
        inv_r2 = inv_r * inv_r
        ixx = table[16, j]
        iyy = table[17, j]
        izz = table[18, j]
        rir = (ixx * dx * dx + iyy * dy * dy + izz * dz * dz
               + 2.0 * (table[19, j] * dx * dy + table[20, j] * dx * dz + table[21, j] * dy * dz))
        single[j] = inv_r * (table[15, j] + 0.5 * (3.0 * rir * inv_r2 - (ixx + iyy + izz)) * inv_r2) / FOUR_PI
        exact[j] = (r2 < near2 * table[22, j]) | (abs(num) >= SERIES_LIMIT * den) | (den <= 0.0)


@njit(**NJIT_PARALLEL)
def solid_angle_matrix(points, self_index, p, out):
    """``out[i, j] = Omega_j(points[i])`` (sr), with 0 on a target's own panel.

    points (M, 3), self_index (M,) int64 (-1 off the surface), out (M, N).
    """
    m = points.shape[0]
    n = p.tri.shape[0]
    for i in prange(m):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        s = self_index[i]
        for j in range(n):
            if j == s:
                out[i, j] = 0.0
            else:
                out[i, j] = solid_angle(x, y, z, p, j)


@njit(**NJIT_PARALLEL)
def single_layer_matrix(points, self_index, p, near2, out):
    """``out[i, j] = integral over panel j of G(points[i], y) dS_y`` (m).

    Rule per pair as in :func:`single_layer`; ``near2 = 0`` gives the multipole
    rule everywhere except the self panel, ``near2 = inf`` the exact formula
    everywhere. points (M, 3), self_index (M,) int64, out (M, N).
    """
    m = points.shape[0]
    n = p.tri.shape[0]
    for i in prange(m):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        s = self_index[i]
        for j in range(n):
            out[i, j] = single_layer(x, y, z, p, j, j == s, near2)
