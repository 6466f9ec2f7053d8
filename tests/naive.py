"""Slow, obviously correct references for the BEM kernels and assembly.

Plain numpy: Gauss-Legendre product rules on the triangle (Duffy collapse of
the unit square), polar coordinates about the singular point for the self
integral, and a dense reference assembly built only from these. Nothing here
uses a closed-form panel integral, so agreement with :mod:`bem.kernels` tests
both the formulas and their implementation.
"""

from __future__ import annotations

import numpy as np

FOUR_PI = 4.0 * np.pi


def triangle_rule(v0, v1, v2, order: int):
    """Points (q, 3) and weights (q,) integrating smooth functions over a triangle.

    Collapsed (Duffy) product of ``order``-point Gauss-Legendre rules:
    y = v0 + u (v1 - v0) + u w (v2 - v1), u, w in [0, 1], dS = 2 A u du dw.
    Exact for polynomials of degree ``2 order - 2`` on the triangle.
    """
    v0, v1, v2 = (np.asarray(v, dtype=float) for v in (v0, v1, v2))
    t, wt = np.polynomial.legendre.leggauss(order)
    t = 0.5 * (t + 1.0)
    wt = 0.5 * wt
    u, w = np.meshgrid(t, t, indexing="ij")
    wu, ww = np.meshgrid(wt, wt, indexing="ij")
    u, w, wu, ww = u.ravel(), w.ravel(), wu.ravel(), ww.ravel()
    pts = v0 + u[:, None] * (v1 - v0) + (u * w)[:, None] * (v2 - v1)
    area2 = np.linalg.norm(np.cross(v1 - v0, v2 - v0))
    return pts, wu * ww * u * area2


def split_triangle(v0, v1, v2, levels: int):
    """The triangle split ``4**levels`` times at its edge midpoints: a list of vertex triples."""
    tris = [(np.asarray(v0, float), np.asarray(v1, float), np.asarray(v2, float))]
    for _ in range(levels):
        new = []
        for a, b, c in tris:
            ab, bc, ca = 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)
            new += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        tris = new
    return tris


def unit_normal(v0, v1, v2):
    c = np.cross(np.asarray(v1) - v0, np.asarray(v2) - v0)
    return c / np.linalg.norm(c)


def single_layer(x, v0, v1, v2, order: int = 40) -> float:
    """``integral_T 1/(4 pi |x - y|) dS`` by a product Gauss rule (x off the triangle), m."""
    pts, w = triangle_rule(v0, v1, v2, order)
    return float(np.sum(w / np.linalg.norm(pts - x, axis=1)) / FOUR_PI)


def single_layer_refined(x, v0, v1, v2, order: int = 16, levels: int = 4) -> float:
    """As :func:`single_layer`, on the triangle split ``4**levels`` times (for close targets)."""
    return sum(single_layer(x, a, b, c, order) for a, b, c in split_triangle(v0, v1, v2, levels))


def single_layer_self(x, v0, v1, v2, order: int = 64) -> float:
    """``integral_T 1/(4 pi |x - y|) dS`` for x inside the triangle, in its plane, m.

    Polar coordinates about x on each sub-triangle (x, v_k, v_k+1): the
    integrand (1/r) r dr dtheta integrates in r to the distance R(theta) to the
    far edge, a smooth function of theta integrated by Gauss-Legendre.
    """
    x = np.asarray(x, dtype=float)
    verts = [np.asarray(v, dtype=float) for v in (v0, v1, v2)]
    nrm = unit_normal(*verts)
    total = 0.0
    t, wt = np.polynomial.legendre.leggauss(order)
    for k in range(3):
        a, b = verts[k] - x, verts[(k + 1) % 3] - x
        ea = a / np.linalg.norm(a)
        e_perp = b - (b @ ea) * ea
        e_perp /= np.linalg.norm(e_perp)
        angle = np.arctan2(b @ e_perp, b @ ea)
        theta = 0.5 * angle * (t + 1.0)
        dirs = np.cos(theta)[:, None] * ea + np.sin(theta)[:, None] * e_perp
        # ray x + s d hits the edge line a + tau e (e = b - a): s d - tau e = a; cross with e:
        # s (d x e) = a x e, both along the normal
        e = b - a
        s = (np.cross(a, e) @ nrm) / (np.cross(dirs, e) @ nrm)
        total += 0.5 * angle * np.sum(wt * s)
    return total / FOUR_PI


def solid_angle(x, v0, v1, v2, order: int = 40) -> float:
    """``integral_T (y - x).n / |y - x|^3 dS`` (sr) by a product Gauss rule, x off the triangle."""
    n = unit_normal(v0, v1, v2)
    pts, w = triangle_rule(v0, v1, v2, order)
    d = pts - x
    return float(np.sum(w * (d @ n) / np.linalg.norm(d, axis=1) ** 3))


def solid_angle_refined(x, v0, v1, v2, order: int = 16, levels: int = 4) -> float:
    """As :func:`solid_angle` on the triangle split ``4**levels`` times."""
    return sum(solid_angle(x, a, b, c, order) for a, b, c in split_triangle(v0, v1, v2, levels))


def refined_rule(v0, v1, v2, order: int, levels: int):
    """:func:`triangle_rule` on the triangle split ``4**levels`` times, as one point set."""
    rules = [triangle_rule(a, b, c, order) for a, b, c in split_triangle(v0, v1, v2, levels)]
    return np.vstack([r[0] for r in rules]), np.concatenate([r[1] for r in rules])


def dense_direct_system(vertices, faces, neumann, order: int = 12, levels_near: int = 3):
    """Reference assembly of ``(1/2 I - D) phi = -S q`` with quadrature only.

    ``D[i, j] = -Omega_j(c_i) / (4 pi)`` and ``S[i, j]`` by Gauss rules (the
    panels near a collocation point refined ``levels_near`` times), the self
    term of S by :func:`single_layer_self`, D_ii = 0. O(N^2) work with Python
    loops: meshes of a few hundred panels only.
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    tris = v[f]
    cent = tris.mean(axis=1)
    radius = np.max(np.linalg.norm(tris - cent[:, None, :], axis=2), axis=1)
    normals = np.array([unit_normal(*t) for t in tris])
    far_rules = [triangle_rule(*t, order) for t in tris]
    near_rules = [refined_rule(*t, order, levels_near) for t in tris]
    n = len(f)
    D = np.zeros((n, n))
    S = np.zeros((n, n))
    for i in range(n):
        x = cent[i]
        for j in range(n):
            if i == j:
                S[i, j] = single_layer_self(x, *tris[j])
                continue
            close = np.min(np.linalg.norm(tris[j] - x, axis=1)) < 2.0 * radius[j]
            pts, w = (near_rules if close else far_rules)[j]
            d = pts - x
            r = np.linalg.norm(d, axis=1)
            S[i, j] = np.sum(w / r) / FOUR_PI
            D[i, j] = -np.sum(w * (d @ normals[j]) / r**3) / FOUR_PI
    return 0.5 * np.eye(n) - D, -S @ np.asarray(neumann, dtype=float), D, S
