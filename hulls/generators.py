"""Generated hulls: closed, outward, near-uniform triangle meshes of analytic bodies.

Every generator returns a validated `hulls.mesh.Hull` whose vertices lie on
the exact analytic surface (up to round-off). All bodies have x as their long
axis / axis of symmetry; see each docstring for where the origin is.

How the meshes are made
-----------------------
All bodies are meshed with *rings*: cross-sections x = const spaced at equal
arc length along a mean meridian (spacing ``h sqrt(3)/2``, the height of an
equilateral triangle of side ``h``), each ring carrying a number of points
proportional to its perimeter (spacing ``h``). Neighbouring rings are joined
by a "zipper" band of triangles, the two ends are fans around a pole on the
axis. Alternate rings are shifted by half a point spacing, so the panels are
close to equilateral. ``h`` is chosen so that the panel count is as close as
the ring rounding allows to the requested ``panels`` (within
`PANEL_TOLERANCE`, documented per generator).

Ellipsoids (including spheres and spheroids) are then relaxed: the vertices
move tangentially under edge springs that pull every edge towards a common
length, and are pulled back onto x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 after every
step (a fixed number of vectorised iterations). This removes the distortion of
x = const rings near the tips of a triaxial ellipsoid.

Measured quality (aspect ratio normalised to 1 for an equilateral triangle,
see `hulls.mesh.MeshQuality`), asserted in tests/test_hulls_generators.py:

==============================  ===========  ==========  ==========
body, panels                    max aspect   edge ratio  area ratio
==============================  ===========  ==========  ==========
sphere, 2000                    < 1.5        < 2.0       < 2.5
ellipsoid (3, 1, 0.5), 4000     < 1.6        < 2.5       < 3.0
ellipsoid (10, 1, 1), 4000      < 1.6        < 2.5       < 3.0
==============================  ===========  ==========  ==========
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable

import numpy as np

from .mesh import Hull, MeshError, validate_hull

__all__ = [
    "GENERATORS",
    "PANEL_TOLERANCE",
    "ellipsoid",
    "generate",
    "sphere",
    "spheroid",
]

#: Generated panel counts are within this relative distance of the request
#: (for ``panels >= 200``; coarser meshes are limited by ring rounding).
PANEL_TOLERANCE = 0.05
#: Smallest panel count any generator accepts.
MIN_PANELS = 40

_SQRT3_2 = math.sqrt(3.0) / 2.0


# ------------------------------------------------------------------ parameters
def _positive(name: str, value, generator: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise MeshError(
            f"{generator}: parameter '{name}' must be a positive number (m), got {value!r}."
        ) from None
    if not math.isfinite(number) or number <= 0.0:
        raise MeshError(
            f"{generator}: parameter '{name}' must be a positive finite number, got {value!r}."
        )
    return number


def _panel_count(panels, generator: str) -> int:
    if isinstance(panels, bool) or not isinstance(panels, (int, np.integer)):
        if not (isinstance(panels, float) and panels.is_integer()):
            raise MeshError(f"{generator}: parameter 'panels' must be an integer, got {panels!r}.")
    panels = int(panels)
    if panels < MIN_PANELS:
        raise MeshError(
            f"{generator}: parameter 'panels' must be at least {MIN_PANELS}, got {panels}. "
            "Ask for more panels (a BEM needs hundreds to thousands)."
        )
    return panels


# ---------------------------------------------------------------- ring meshing
class _Profile:
    """A mean meridian r(x) on [x0, x1] (r = 0 at both ends) tabulated by arc length.

    ``perimeter_radius(x)`` is the ring perimeter / (2 pi): it sets the point
    count of a ring and the arc length along which the rings are spaced.
    """

    def __init__(self, x0: float, x1: float, perimeter_radius: Callable, samples: int = 8193):
        # cosine clustering resolves blunt ends, where r ~ sqrt(x - x0)
        u = np.linspace(0.0, 1.0, samples)
        x = x0 + (x1 - x0) * 0.5 * (1.0 - np.cos(np.pi * u))
        r = np.maximum(perimeter_radius(x), 0.0)
        r[0] = r[-1] = 0.0
        ds = np.hypot(np.diff(x), np.diff(r))
        self.x, self.r = x, r
        self.s = np.concatenate([[0.0], np.cumsum(ds)])
        self.area = float(np.sum(2.0 * np.pi * 0.5 * (r[1:] + r[:-1]) * ds))

    def layout(self, h: float, multiple: int, symmetric: bool, shift: float = 0.0):
        """Station positions x_j (J+1,) and ring point counts n_j (1 at the poles).

        ``h`` is the target edge length (m); ``shift`` (in units of
        ``multiple`` points, |shift| <= 0.5) moves the rounding of every ring
        count, which fine-tunes the panel count. With ``symmetric`` the layout
        is mirror-symmetric about the middle of the profile (for bodies
        symmetric under x -> -x).
        """
        length = self.s[-1]
        if symmetric:
            n_gaps = max(2, 2 * round(length / (2.0 * h * _SQRT3_2)))
        else:
            n_gaps = max(2, round(length / (h * _SQRT3_2)))
        s_j = np.linspace(0.0, length, n_gaps + 1)
        x_j = np.interp(s_j, self.s, self.x)
        r_j = np.interp(s_j, self.s, self.r)
        if symmetric:
            r_j = 0.5 * (r_j + r_j[::-1])
        n_min = multiple * math.ceil(3 / multiple)
        ideal = 2.0 * np.pi * r_j / (h * multiple) + shift
        counts = np.maximum(n_min, multiple * np.round(ideal)).astype(np.int64)
        counts[0] = counts[-1] = 1
        return x_j, counts

    def choose(self, panels: int, multiple: int, symmetric: bool) -> tuple[np.ndarray, np.ndarray]:
        """The layout whose panel count (2 x sum of ring counts) is closest to ``panels``.

        First the edge length h is scanned (+-20 % around the value that
        equilateral panels would need), then the rounding shift at that h.
        """
        h0 = math.sqrt(4.0 * self.area / (math.sqrt(3.0) * panels))

        def miss(layout):
            return abs(2 * int(layout[1][1:-1].sum()) - panels)

        best_h = min(h0 * np.linspace(0.8, 1.2, 201), key=lambda h: miss(self.layout(h, multiple, symmetric)))
        shifts = np.linspace(-0.5, 0.5, 101)
        shifts = shifts[np.argsort(np.abs(shifts), kind="stable")]  # prefer the smallest shift
        best_shift = min(shifts, key=lambda d: miss(self.layout(best_h, multiple, symmetric, d)))
        return self.layout(best_h, multiple, symmetric, best_shift)


def _zipper(a: np.ndarray, b: np.ndarray, offset_a: float, offset_b: float, tie_sign: Callable) -> np.ndarray:
    """Triangles joining ring ``a`` (smaller x) to ring ``b`` (larger x), outward.

    ``a`` and ``b`` hold vertex indices in order of increasing phase; point i of
    ring a sits at phase (i + offset_a) / len(a). Every edge of either ring
    becomes one triangle whose apex is the point of the other ring that lies
    between that ring's edge midpoints bracketing this edge's midpoint: walking
    the edges of both rings in order of midpoint phase, each edge advances its
    own ring. The rule refers to midpoints only, so it commutes with mirror
    images of the rings (phase -> -phase, a <-> b) and with rotations.
    A tie (an a-edge and a b-edge with the same midpoint, i.e. a quad) is
    decided by ``tie_sign(phase)``: -1 takes the a-edge first, +1 the b-edge.
    """
    n_a, n_b = a.size, b.size
    mid_a = (np.arange(n_a) + offset_a + 0.5) / n_a
    mid_b = (np.arange(n_b) + offset_b + 0.5) / n_b
    eps = 1e-9  # far below the smallest gap between distinct midpoints, 1 / (2 n_a n_b)
    keys = np.concatenate([mid_a + eps * tie_sign(mid_a), mid_b - eps * tie_sign(mid_b)])
    is_a = np.concatenate([np.ones(n_a, bool), np.zeros(n_b, bool)])[np.argsort(keys, kind="stable")]
    i = np.cumsum(is_a) - is_a
    j = np.cumsum(~is_a) - ~is_a
    tri_a = np.stack([a[i % n_a], a[(i + 1) % n_a], b[j % n_b]], axis=1)
    tri_b = np.stack([a[i % n_a], b[(j + 1) % n_b], b[j % n_b]], axis=1)
    return np.where(is_a[:, None], tri_a, tri_b)


def _mirror_ties(phase: np.ndarray) -> np.ndarray:
    """Tie rule odd about the phases 0, 1/4, 1/2, 3/4 (the planes y = 0 and z = 0)."""
    return np.sign(np.sin(4.0 * np.pi * phase))


def _ring_mesh(
    x_j: np.ndarray, counts: np.ndarray, ring_points: Callable, tie_sign: Callable = _mirror_ties, symmetric: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and outward faces of a ring mesh.

    ``ring_points(x, t)`` maps stations x and phases t in [0, 1) (arrays of one
    length) to points (k, 3); the phase increases counter-clockwise seen from +x.
    The first and last stations are poles on the x axis. Alternate rings are
    shifted by half a point spacing. With ``symmetric`` (a layout symmetric
    about its middle station) the tie rule is reversed in the second half, so
    that the faces, not only the vertices, are mirror images under x -> -x.
    With ring counts multiple of 4 and `_mirror_ties`, the faces are also
    mirror-symmetric under y -> -y and z -> -z if ``ring_points`` is.
    """
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    offsets = 0.5 * (np.arange(counts.size) % 2)
    ring = np.repeat(np.arange(counts.size), counts)
    local = np.arange(counts.sum()) - starts[ring]
    t = (local + offsets[ring]) / counts[ring]
    vertices = ring_points(x_j[ring], t)
    vertices[0] = (x_j[0], 0.0, 0.0)
    vertices[-1] = (x_j[-1], 0.0, 0.0)
    n_bands = counts.size - 1
    bands = []
    for j in range(n_bands):  # one band per pair of rings, vectorised inside
        a = starts[j] + np.arange(counts[j])
        b = starts[j + 1] + np.arange(counts[j + 1])
        if counts[j] == 1:
            bands.append(np.stack([np.full(b.size, a[0]), np.roll(b, -1), b], axis=1))
        elif counts[j + 1] == 1:
            bands.append(np.stack([a, np.roll(a, -1), np.full(a.size, b[0])], axis=1))
        else:
            side = -1.0 if symmetric and 2 * j >= n_bands else 1.0
            bands.append(_zipper(a, b, offsets[j], offsets[j + 1], lambda p, s=side: s * tie_sign(p)))
    return vertices, np.concatenate(bands).astype(np.int64)


def _unique_edges(faces: np.ndarray) -> np.ndarray:
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(edges, axis=1), axis=0)


def _relax(
    vertices: np.ndarray,
    faces: np.ndarray,
    project: Callable,
    normal: Callable,
    fixed: np.ndarray,
    iterations: int = 120,
    step: float = 0.2,
) -> np.ndarray:
    """Spring relaxation towards a common edge length, on a surface.

    Each step moves every free vertex along the tangential part of the sum of
    its edge springs ``(1 - L0 / L) (x_j - x_i)`` (L0 the RMS edge length),
    then ``project`` puts it back on the surface exactly.
    """
    edges = _unique_edges(faces)
    v = vertices.copy()
    n_v = len(v)
    for _ in range(iterations):
        d = v[edges[:, 1]] - v[edges[:, 0]]
        length = np.linalg.norm(d, axis=1)
        target = math.sqrt(float(np.mean(length**2)))
        f = (1.0 - target / length)[:, None] * d
        force = np.stack(
            [np.bincount(edges[:, 0], f[:, k], n_v) - np.bincount(edges[:, 1], f[:, k], n_v) for k in range(3)],
            axis=1,
        )
        n = normal(v)
        force -= np.einsum("ij,ij->i", force, n)[:, None] * n
        force[fixed] = 0.0
        v = project(v + step * force)
    return v


def _check_outward(vertices: np.ndarray, faces: np.ndarray, normal: Callable, what: str) -> None:
    tri = vertices[faces]
    face_normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    if np.any(np.einsum("ij,ij->i", face_normal, normal(tri.mean(axis=1))) <= 0.0):
        raise RuntimeError(f"{what}: mesh generation produced folded panels; this is a bug, please report it")


# ------------------------------------------------------------------ ellipsoids
def _ellipse_arc_phase(b: float, c: float, samples: int = 4097) -> Callable:
    """phi(t): the angle of the point at fraction t of the perimeter of (b cos phi, c sin phi)."""
    phi = np.linspace(0.0, 2.0 * np.pi, samples)
    speed = np.hypot(b * np.sin(phi), c * np.cos(phi))
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(phi))])
    arc /= arc[-1]
    return lambda t: np.interp(t, arc, phi)


def _ellipse_perimeter(b: float, c: float) -> float:
    phi = np.linspace(0.0, 2.0 * np.pi, 4097)
    speed = np.hypot(b * np.sin(phi), c * np.cos(phi))
    return float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(phi)))


def _ellipsoid_mesh(a: float, b: float, c: float, panels: int, name: str) -> Hull:
    axes = np.array([a, b, c])
    radius = _ellipse_perimeter(b, c) / (2.0 * np.pi)
    profile = _Profile(-a, a, lambda x: radius * np.sqrt(np.clip(1.0 - (x / a) ** 2, 0.0, None)))
    x_j, counts = profile.choose(panels, multiple=4, symmetric=True)
    phase = _ellipse_arc_phase(b, c)

    def ring_points(x, t):
        s = np.sqrt(np.clip(1.0 - (x / a) ** 2, 0.0, None))
        phi = phase(t)
        return np.stack([x, b * s * np.cos(phi), c * s * np.sin(phi)], axis=1)

    def project(p):
        return p / np.sqrt(np.sum((p / axes) ** 2, axis=1))[:, None]

    def normal(p):
        g = p / axes**2
        return g / np.linalg.norm(g, axis=1)[:, None]

    vertices, faces = _ring_mesh(x_j, counts, ring_points, symmetric=True)
    fixed = np.zeros(len(vertices), dtype=bool)
    fixed[[0, -1]] = True
    vertices = _relax(vertices, faces, project, normal, fixed)
    _check_outward(vertices, faces, normal, name)
    return validate_hull(vertices, faces, name=name)


def ellipsoid(axes=(3.0, 1.0, 0.5), panels: int = 4000) -> Hull:
    """Ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 centred at the origin.

    Args:
        axes: semi-axes (a, b, c) along x, y, z, m.
        panels: requested number of triangles; the result is within
            `PANEL_TOLERANCE` (5 %) for ``panels >= 200``.

    Ring mesh relaxed on the surface (see the module docstring); vertices lie
    on the ellipsoid to round-off. On (3, 1, 0.5) and (10, 1, 1) with 4000
    panels: max aspect ratio < 1.6, longest/shortest edge < 2.5, largest/
    smallest area < 3 (a scaled icosphere of (10, 1, 1) has aspect ratio ~10).
    """
    try:
        a, b, c = axes
    except (TypeError, ValueError):
        raise MeshError(f"ellipsoid: parameter 'axes' must be three semi-axes (a, b, c) in m, got {axes!r}.") from None
    a, b, c = (_positive(f"axes[{i}]", v, "ellipsoid") for i, v in enumerate((a, b, c)))
    panels = _panel_count(panels, "ellipsoid")
    return _ellipsoid_mesh(a, b, c, panels, f"ellipsoid_{a:g}x{b:g}x{c:g}")


def sphere(radius: float = 1.0, panels: int = 2000) -> Hull:
    """Sphere of ``radius`` (m) centred at the origin, ``panels`` triangles (within 5 %)."""
    radius = _positive("radius", radius, "sphere")
    panels = _panel_count(panels, "sphere")
    return _ellipsoid_mesh(radius, radius, radius, panels, f"sphere_{radius:g}")


def spheroid(a: float = 2.0, b: float = 1.0, panels: int = 3000) -> Hull:
    """Spheroid with semi-axis ``a`` along x (the axis of symmetry) and ``b`` along y and z, m.

    Prolate if a > b, oblate if a < b; centred at the origin.
    ``panels`` triangles within 5 %.
    """
    a = _positive("a", a, "spheroid")
    b = _positive("b", b, "spheroid")
    panels = _panel_count(panels, "spheroid")
    return _ellipsoid_mesh(a, b, b, panels, f"spheroid_{a:g}x{b:g}")


# ------------------------------------------------------------------- registry
GENERATORS: dict[str, Callable[..., Hull]] = {
    "sphere": sphere,
    "ellipsoid": ellipsoid,
    "spheroid": spheroid,
}


def generate(name: str, **params) -> Hull:
    """Build the hull of generator ``name`` (a key of `GENERATORS`) with keyword ``params``.

    Raises `MeshError` for an unknown generator (listing the known ones) and
    for an unknown parameter (listing the allowed ones); invalid values raise
    the generator's own `MeshError`.
    """
    if name not in GENERATORS:
        raise MeshError(
            f"unknown hull generator '{name}'. Known generators: {', '.join(sorted(GENERATORS))}."
        )
    function = GENERATORS[name]
    allowed = list(inspect.signature(function).parameters)
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise MeshError(
            f"hull generator '{name}' has no parameter {', '.join(repr(p) for p in unknown)}. "
            f"Allowed parameters: {', '.join(allowed)}."
        )
    return function(**params)
