"""Generated hulls: closed, outward, near-uniform triangle meshes of analytic bodies.

Every generator returns a validated `hulls.mesh.Hull` whose vertices lie on
the exact analytic surface (up to round-off). Bodies of revolution have x as
their axis; ellipsoids take their semi-axes along x, y, z in any order (the
ring axis is chosen per shape, see `_ring_axes`); see each docstring for where
the origin is.

How the meshes are made
-----------------------
All bodies are meshed with *rings*: cross-sections x = const (for an
ellipsoid, along the axis of roundest cross-sections, built in a cyclically
permuted frame) spaced at equal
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

Bodies of revolution (capsule, Myring hull, screw) are not relaxed: their
rings follow the exact profile and are already near-square.

`refine_ellipsoid` splits every panel of an ellipsoid mesh in four (edge
midpoints moved onto the surface): a nested 4x finer mesh of the same
layout, for Richardson extrapolation (`bem.extrapolation`).

Ring counts are multiples of 4 (of k for the screw) and the band rule is
mirror-equivariant, so the faces themselves (not only the vertices) are
mirror images under y -> -y and z -> -z, and under x -> -x for bodies
symmetric about x = 0; the screw mesh maps onto itself under the 2 pi / k
rotation. Symmetry-reduced BEM solvers can rely on this.

Measured quality (aspect ratio normalised to 1 for an equilateral triangle,
see `hulls.mesh.MeshQuality`); the tests assert bounds slightly above these:

=================================  ======  ==========  ==========  ==========
body, requested panels             panels  max aspect  edge ratio  area ratio
=================================  ======  ==========  ==========  ==========
sphere, 2000                       2008    1.47        1.46        1.54
ellipsoid (3, 1, 0.5), 4000        4008    1.43        1.45        1.59
ellipsoid (10, 1, 1), 4000         4008    1.24        1.44        1.37
oblate spheroid (0.5, 2), 2000     2008    1.51        1.56        1.71
capsule r 0.1, length 3, 4000      3992    1.42        1.48        1.92
myring (REMUS 100), 3000           2984    1.53        2.63        3.08
screw_shell (defaults), 3000       3000    1.55        2.00        2.03
=================================  ======  ==========  ==========  ==========

Finer ellipsoid meshes keep the shape: at 16000 and 40000 panels the max
aspect ratio stays below 2 (1.8 and 2.0 on (3, 1, 0.5)), the mean below 1.04.
Generation takes about 0.1 s per 4000 panels.

For comparison, a scaled icosphere (5120 faces) of (10, 1, 1) has max aspect
8.4 and edge ratio 11.9; of (3, 1, 0.5): 4.3 and 7.0. The Myring edge ratio
comes from the sharp tail cone (half-angle 25 deg), where the last ring is
small.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable

import numpy as np

from .mesh import Hull, MeshError, validate_hull
from .refine import subdivide

__all__ = [
    "GENERATORS",
    "PANEL_TOLERANCE",
    "capsule",
    "ellipsoid",
    "refine_ellipsoid",
    "generate",
    "myring",
    "myring_radius",
    "screw_radius",
    "screw_shell",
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


def _non_negative(name: str, value, generator: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise MeshError(f"{generator}: parameter '{name}' must be a number (m), got {value!r}.") from None
    if not math.isfinite(number) or number < 0.0:
        raise MeshError(f"{generator}: parameter '{name}' must be zero or a positive finite number, got {value!r}.")
    return number


#: Largest panel count a generator makes (the matrix-free solver handles 250k in about 3 min).
MAX_PANELS = 1_000_000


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
    if panels > MAX_PANELS:
        raise MeshError(
            f"{generator}: parameter 'panels' must be at most {MAX_PANELS:,}, got {panels:,}. A smooth hull's "
            "added mass converges as 1/N: 5,000-20,000 panels give 0.1-0.5 %, 250,000 take minutes."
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


def _check_outward(
    vertices: np.ndarray, faces: np.ndarray, normal: Callable, what: str, error: type = RuntimeError
) -> None:
    tri = vertices[faces]
    face_normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    if np.any(np.einsum("ij,ij->i", face_normal, normal(tri.mean(axis=1))) <= 0.0):
        raise error(f"{what}: mesh generation produced folded panels; this is a bug, please report it")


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


def _ring_axes(axes) -> list[int]:
    """Axes (0, 1, 2) along which to try ring-meshing an ellipsoid, best first.

    A ring mesh along x of a body whose x = const sections are flat ellipses
    that are not much shorter than the body (an oblate (1, 1, 0.3), or
    (1, 3, 0.5) whose long axis is y) folds panels near the x tips during the
    relaxation. The sections perpendicular to axis k have the two other
    semi-axes, with aspect max/min. For a > b > c the middle axis is never
    best (its sections have the largest aspect a/c), so the candidates are the
    longest axis (aspect b/c) and the shortest (aspect a/b), tried in order of
    increasing aspect, ties to the longer axis, then to the lower index (so x
    is kept whenever it is as good: spheres, spheroids about x, (3, 1, 0.5)).
    Neither choice alone works everywhere (measured: the longest axis folds
    (1, 1, 0.3) and (1, 0.9, 0.1), the shortest folds (1, 0.5, c) for every
    c), hence the fallback to the second candidate.
    """
    longest = min(range(3), key=lambda k: (-axes[k], k))
    shortest = min(range(3), key=lambda k: (axes[k], k))

    def aspect(k):
        others = [axes[i] for i in range(3) if i != k]
        return round(max(others) / min(others), 12)

    candidates = {longest, shortest}
    return sorted(candidates, key=lambda k: (aspect(k), -axes[k], k))


class _FoldedPanels(RuntimeError):
    """Internal: the relaxed ring mesh has a panel facing inward."""


#: Fewest panels around the fullest ring of a generated ellipsoid: a ring of n flat panels encloses
#: sin(2 pi / n) n / (2 pi) of the section's area (8: 90 %, 4: 64 %). A slender body asked for few
#: panels (a spheroid 20 x 0.1 with 3000) would get 4, a square section.
MIN_RING_PANELS = 8


def _ellipsoid_mesh(a: float, b: float, c: float, panels: int, name: str) -> Hull:
    axes = np.array([a, b, c])
    # The relaxed ring mesh along each candidate axis first. On a very flat or slender body (an oblate
    # (1, 1, 0.05), a spheroid 20 x 0.1) the relaxation is unstable along every axis: near the sharp
    # rim or tip, asymmetric displacements grow ~2.5x per step from round-off until panels fold
    # (measured on (1, 1, 0.05): 1e-17 m at the start, 1e-6 m after 35 steps, folded after 105),
    # and it does not even out the edges (longest/shortest 1.78 before, 1.84 after). The
    # unrelaxed ring mesh is outward and exactly mirror-symmetric: it is used then.
    for relax in (True, False):
        for k in _ring_axes((a, b, c)):
            # mesh in a cyclically permuted frame whose x is the ring axis (a
            # cyclic permutation has det +1, so the faces stay outward), then map
            # the vertices back; the mirror planes map onto mirror planes
            perm = [k, (k + 1) % 3, (k + 2) % 3]
            try:
                local_vertices, faces, ring_max = _ellipsoid_mesh_along_x(*axes[perm], panels, name, relax)
            except _FoldedPanels:
                continue
            if ring_max < MIN_RING_PANELS:
                needed = math.ceil(panels * (MIN_RING_PANELS / ring_max) ** 2 / 100) * 100
                raise MeshError(
                    f"{name}: {panels} panels put only {ring_max} panels around the fullest section of this "
                    f"slender body (its mesh would miss {100 * (1 - math.sin(2 * math.pi / ring_max) * ring_max / (2 * math.pi)):.0f} % "
                    f"of the section's area); ask for at least {needed} panels (--panels {needed}), which give "
                    f"{MIN_RING_PANELS} or more around it.")
            vertices = np.empty_like(local_vertices)
            vertices[:, perm] = local_vertices
            return validate_hull(vertices, faces, name=name)
    raise RuntimeError(  # the unrelaxed ring mesh folded: a bug of the layout
        f"{name}: mesh generation produced folded panels along every candidate ring axis; "
        "this is a bug, please report it with the axes and panel count"
    )


def _ellipsoid_mesh_along_x(a: float, b: float, c: float, panels: int, name: str,
                            relax: bool = True) -> tuple[np.ndarray, np.ndarray, int]:
    """Vertices, faces and the largest ring count of the ring mesh of the ellipsoid (a, b, c), rings along
    x, relaxed (`_relax`) if ``relax``.

    Raises `_FoldedPanels` if a panel is folded.
    """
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
    if relax:
        vertices = _relax(vertices, faces, project, normal, fixed)
    _check_outward(vertices, faces, normal, name, _FoldedPanels)
    return vertices, faces, int(counts.max())


def ellipsoid(axes=(3.0, 1.0, 0.5), panels: int = 4000) -> Hull:
    """Ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 centred at the origin.

    Args:
        axes: semi-axes (a, b, c) along x, y, z, m.
        panels: requested number of triangles; the result is within
            `PANEL_TOLERANCE` (5 %) for ``panels >= 200``.

    Ring mesh relaxed on the surface (see the module docstring); vertices lie
    on the ellipsoid to round-off and the mesh has its three mirror planes.
    On (3, 1, 0.5) and (10, 1, 1) with 4000 panels: max aspect ratio < 1.5,
    longest/shortest edge < 1.6, largest/smallest area < 1.7 (a scaled
    icosphere of (10, 1, 1) has max aspect 8.4, edge ratio 12).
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


def refine_ellipsoid(hull: Hull, axes, levels: int = 1) -> Hull:
    """The mesh of ``hull`` (on the ellipsoid of semi-axes ``axes``, m) with every panel split in four, ``levels`` times.

    Each edge midpoint moves onto x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 along the
    mean of the surface normals at the edge's ends (the root of a quadratic),
    so the vertices stay exactly on the surface and the new panels keep the
    shape of the old ones. The result has 4^levels times the panels, keeps
    every symmetry of ``hull`` (the rule commutes with the mirror planes) and
    is a *nested* refinement: the error of a panel method on it follows the
    same expansion in h^2 as on ``hull``, which is what Richardson
    extrapolation (`bem.extrapolation`) needs. Meshes generated independently
    at N and N / 4 panels have different ring layouts, whose error constants
    differ by up to ~0.1 % of a term.
    """
    try:
        semi = np.array([float(v) for v in axes])
    except (TypeError, ValueError):
        raise MeshError(f"refine_ellipsoid: 'axes' must be three semi-axes (a, b, c) in m, got {axes!r}.") from None
    if semi.shape != (3,) or not np.all(np.isfinite(semi)) or np.any(semi <= 0.0):
        raise MeshError(f"refine_ellipsoid: 'axes' must be three positive semi-axes (a, b, c) in m, got {axes!r}.")
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 0:
        raise MeshError(f"refine_ellipsoid: 'levels' must be a non-negative integer, got {levels!r}.")
    vertices = np.array(hull.vertices, dtype=np.float64)
    off = np.abs(np.sum((vertices / semi) ** 2, axis=1) - 1.0).max()
    if off > 1e-9:
        raise MeshError(
            f"refine_ellipsoid: the vertices of {hull.name!r} are not on the ellipsoid {tuple(semi)} "
            f"(|x^2/a^2 + y^2/b^2 + z^2/c^2 - 1| up to {off:.2g}); pass the axes the hull was generated with."
        )
    faces = np.array(hull.faces, dtype=np.int64)
    for _ in range(int(levels)):
        n_old = len(vertices)
        vertices, faces, ends, _ = subdivide(vertices, faces)
        g = vertices[ends] / semi**2
        g /= np.linalg.norm(g, axis=2)[:, :, None]
        d = g.sum(axis=1)
        d /= np.linalg.norm(d, axis=1)[:, None]
        m = vertices[n_old:]
        # |(m + t d) / a|^2 = 1: A t^2 + 2 B t + C = 0, the root near t = 0 (m is inside)
        qa = np.sum((d / semi) ** 2, axis=1)
        qb = np.sum(m * d / semi**2, axis=1)
        qc = np.sum((m / semi) ** 2, axis=1) - 1.0
        vertices[n_old:] = m + ((-qb + np.sqrt(qb * qb - qa * qc)) / qa)[:, None] * d

    def normal(p):
        n = p / semi**2
        return n / np.linalg.norm(n, axis=1)[:, None]

    name = hull.name if levels == 0 else f"{hull.name}_refined{int(levels)}"
    _check_outward(vertices, faces, normal, name)
    return validate_hull(vertices, faces, name=name)


# ------------------------------------------------------------ bodies of revolution
def _revolution_mesh(radius: Callable, x0: float, x1: float, panels: int, name: str, symmetric: bool) -> Hull:
    """Ring mesh of the body of revolution r = radius(x) about the x axis, x0 <= x <= x1.

    ``radius`` must vanish at x0 and x1 (the poles). Vertices lie exactly on
    the surface: each ring point is (x_j, radius(x_j) cos phi, radius(x_j) sin phi).
    Ring counts are multiples of 4, so the mesh has the mirror planes y = 0 and
    z = 0 (and x = 0 with ``symmetric``, for a profile symmetric about the middle).
    """
    profile = _Profile(x0, x1, radius)
    x_j, counts = profile.choose(panels, multiple=4, symmetric=symmetric)

    def ring_points(x, t):
        r = radius(x)
        phi = 2.0 * np.pi * t
        return np.stack([x, r * np.cos(phi), r * np.sin(phi)], axis=1)

    vertices, faces = _ring_mesh(x_j, counts, ring_points, symmetric=symmetric)

    def normal(p):
        # outward in the meridian plane: perpendicular to the profile chord direction
        return _axial_outward(p, profile)

    _check_outward(vertices, faces, normal, name)
    return validate_hull(vertices, faces, name=name)


def _axial_outward(p: np.ndarray, profile: _Profile) -> np.ndarray:
    """Outward unit normal of a body of revolution at points p, from the tabulated profile."""
    x = np.clip(p[:, 0], profile.x[0], profile.x[-1])
    rho = np.hypot(p[:, 1], p[:, 2])
    safe = np.where(rho > 0, rho, 1.0)
    e_r = np.stack([np.zeros_like(rho), p[:, 1] / safe, p[:, 2] / safe], axis=1)
    # meridian tangent (dx, dr) ~ (1, r'); outward normal (-r', 1), with the
    # slope taken from the arc-length table so the blunt ends stay finite
    s = np.interp(x, profile.x, profile.s)
    ds = 1e-6 * profile.s[-1]
    xa, xb = np.interp(s - ds, profile.s, profile.x), np.interp(s + ds, profile.s, profile.x)
    ra, rb = np.interp(s - ds, profile.s, profile.r), np.interp(s + ds, profile.s, profile.r)
    n = np.stack([-(rb - ra), (xb - xa)], axis=1)
    n /= np.linalg.norm(n, axis=1)[:, None]
    return n[:, :1] * np.array([1.0, 0.0, 0.0]) + n[:, 1:] * e_r


def capsule(radius: float = 0.5, length: float = 3.0, panels: int = 3000) -> Hull:
    """Capsule: a cylinder of ``radius`` (m) with hemispherical caps, total ``length`` (m) along x.

    Centred at the origin, poles at x = +-length/2; ``length >= 2 radius``
    (equality gives a sphere). ``panels`` triangles within 5 %.
    """
    radius = _positive("radius", radius, "capsule")
    length = _positive("length", length, "capsule")
    if length < 2.0 * radius:
        raise MeshError(
            f"capsule: parameter 'length' ({length:g} m) must be at least 2 x radius ({2 * radius:g} m): "
            "it is the total length including both hemispherical caps."
        )
    panels = _panel_count(panels, "capsule")
    half_cylinder = 0.5 * length - radius

    def r(x):
        cap = np.clip(np.abs(x) - half_cylinder, 0.0, radius)
        return np.sqrt(np.clip(radius**2 - cap**2, 0.0, None))

    return _revolution_mesh(r, -0.5 * length, 0.5 * length, panels, f"capsule_{radius:g}x{length:g}", True)


def myring_radius(xi, nose_length, mid_length, tail_length, diameter, n=2.0, theta_deg=25.0):
    """Myring's hull radius (m) at distance ``xi`` (m) behind the nose tip.

    Myring (1976): nose ``r = d/2 (1 - ((xi - a)/a)^2)^(1/n)`` for 0 <= xi <= a,
    cylinder ``r = d/2`` for a <= xi <= a + b, tail, with eta = xi - a - b,
    ``r = d/2 - (3 d / (2 c^2) - tan(theta) / c) eta^2 + (d / c^3 - tan(theta) / c^2) eta^3``
    for 0 <= eta <= c; it closes at a point with half-angle theta. Zero outside.
    """
    a, b, c, d = nose_length, mid_length, tail_length, diameter
    xi = np.asarray(xi, dtype=np.float64)
    tan = math.tan(math.radians(theta_deg))
    nose = 0.5 * d * np.clip(1.0 - ((xi - a) / a) ** 2, 0.0, None) ** (1.0 / n)
    eta = xi - a - b
    tail = 0.5 * d - (1.5 * d / c**2 - tan / c) * eta**2 + (d / c**3 - tan / c**2) * eta**3
    r = np.where(xi < a, nose, np.where(eta <= 0.0, 0.5 * d, tail))
    return np.where((xi <= 0.0) | (xi >= a + b + c), 0.0, np.maximum(r, 0.0))


def myring(
    nose_length: float = 0.191,
    mid_length: float = 0.654,
    tail_length: float = 0.541,
    diameter: float = 0.191,
    n: float = 2.0,
    theta_deg: float = 25.0,
    panels: int = 3000,
) -> Hull:
    """Myring-type torpedo hull (see `myring_radius`); x forward, nose towards +x.

    Lengths in m, ``theta_deg`` the tail half-angle in degrees, ``n`` the nose
    exponent (2: elliptic nose). The defaults are the Myring parameters of the
    REMUS 100 AUV given by Prestero (2001, MIT thesis): a = 0.191, b = 0.654,
    c = 0.541, d = 0.191 m, n = 2, theta = 25 deg. This full profile is
    a + b + c = 1.386 m long; the vehicle itself (1.33 m in that
    configuration, about 1.6 m with more payload modules) cuts 1.65 cm off the
    nose and 3.68 cm off the tail. Here the tail closes at a point.

    The body is centred on the middle of its length: nose tip at
    x = +L/2, tail tip at x = -L/2, L = a + b + c. ``panels`` within 5 %.
    """
    a = _positive("nose_length", nose_length, "myring")
    b = _non_negative("mid_length", mid_length, "myring")
    c = _positive("tail_length", tail_length, "myring")
    d = _positive("diameter", diameter, "myring")
    n = _positive("n", n, "myring")
    theta = float(theta_deg)
    if not 0.0 < theta < 90.0:
        raise MeshError(f"myring: parameter 'theta_deg' must be between 0 and 90 degrees, got {theta_deg!r}.")
    panels = _panel_count(panels, "myring")
    eta = np.linspace(0.0, c, 2001)[1:-1]
    tail = myring_radius(a + b + eta, a, b, c, d, n, theta)
    if np.any(tail <= 0.0) or np.any(np.diff(tail) > 0.0):
        tan_max = 3.0 * d / (2.0 * c)
        raise MeshError(
            f"myring: the tail cubic with theta_deg = {theta:g} does not decrease monotonically from "
            f"d/2 to 0 over the tail length {c:g} m. For this d and c choose theta_deg below "
            f"{math.degrees(math.atan(tan_max)):.3g} deg (tan(theta) < 3 d / (2 c)) or a longer tail."
        )
    length = a + b + c

    def r(x):
        return myring_radius(0.5 * length - x, a, b, c, d, n, theta)

    return _revolution_mesh(r, -0.5 * length, 0.5 * length, panels, f"myring_{length:g}x{d:g}", False)


def screw_radius(x, phi, length, radius, k, twist_deg, lobe_amplitude):
    """Radius (m) of `screw_shell` at axial position x (m) and polar angle phi (rad).

    ``r = r0(x) (1 + eps cos(k (phi - tau x)))`` with the spheroidal mean profile
    ``r0 = radius sqrt(1 - (2 x / length)^2)``, eps = lobe_amplitude and the
    helical twist rate tau = radians(twist_deg) / length (rad/m).
    """
    tau = math.radians(twist_deg) / length
    r0 = radius * np.sqrt(np.clip(1.0 - (2.0 * np.asarray(x) / length) ** 2, 0.0, None))
    return r0 * (1.0 + lobe_amplitude * np.cos(k * (phi - tau * np.asarray(x))))


def screw_shell(
    k: int = 3,
    twist_deg: float = 180.0,
    length: float = 2.0,
    radius: float = 0.3,
    lobe_amplitude: float = 0.15,
    panels: int = 3000,
) -> Hull:
    """A chiral "underwater screw" hull: k lobes twisted helically along x.

    Surface ``r(x, phi)`` of `screw_radius`: a spheroid-like body of ``length``
    (m) and mean maximum ``radius`` (m), centred at the origin, closed at the
    axis at x = +-length/2, whose cross-sections have k lobes of relative
    height ``lobe_amplitude`` (0 <= eps < 0.5) that turn by ``twist_deg``
    degrees from one end to the other (right-handed about +x for positive
    twist).

    Symmetry: rotation by 2 pi / k about x (the mesh maps onto itself exactly:
    ring counts are multiples of k), and the half-turns about the axes
    perpendicular to x through the lobe crests at x = 0 (group D_k; the
    mesh itself only has the exact k-fold rotation). For ``twist_deg != 0``
    and ``lobe_amplitude > 0`` there is no mirror plane: the body is chiral,
    so rotation about x couples to translation along x (the D block of the
    added-mass tensor). ``panels`` within 5 %.
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise MeshError(f"screw_shell: parameter 'k' must be a positive integer (number of lobes), got {k!r}.")
    k = int(k)
    length = _positive("length", length, "screw_shell")
    radius = _positive("radius", radius, "screw_shell")
    try:
        twist = float(twist_deg)
        eps = float(lobe_amplitude)
    except (TypeError, ValueError):
        raise MeshError(
            f"screw_shell: 'twist_deg' and 'lobe_amplitude' must be numbers, got {twist_deg!r} and {lobe_amplitude!r}."
        ) from None
    if not math.isfinite(twist):
        raise MeshError(f"screw_shell: parameter 'twist_deg' must be finite, got {twist_deg!r}.")
    if not 0.0 <= eps < 0.5:
        raise MeshError(
            f"screw_shell: parameter 'lobe_amplitude' must be in [0, 0.5), got {lobe_amplitude!r}; "
            "deeper lobes fold the panels of the uniform-angle rings."
        )
    panels = _panel_count(panels, "screw_shell")
    phi = np.linspace(0.0, 2.0 * np.pi, 4097)
    lobe = 1.0 + eps * np.cos(k * phi)
    speed = np.hypot(lobe, -eps * k * np.sin(k * phi))
    perimeter_factor = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(phi))) / (2.0 * np.pi)
    profile = _Profile(
        -0.5 * length,
        0.5 * length,
        lambda x: perimeter_factor * radius * np.sqrt(np.clip(1.0 - (2.0 * x / length) ** 2, 0.0, None)),
    )
    x_j, counts = profile.choose(panels, multiple=k, symmetric=False)

    def ring_points(x, t):
        angle = 2.0 * np.pi * t
        r = screw_radius(x, angle, length, radius, k, twist, eps)
        return np.stack([x, r * np.cos(angle), r * np.sin(angle)], axis=1)

    def sector_ties(p):
        return np.where(np.mod(k * p, 1.0) < 0.5, -1.0, 1.0)

    vertices, faces = _ring_mesh(x_j, counts, ring_points, tie_sign=sector_ties)
    name = f"screw_k{k}_{twist:g}deg"
    _check_outward(vertices, faces, lambda p: _axial_outward(p, profile), name)
    return validate_hull(vertices, faces, name=name)


# ------------------------------------------------------------------- registry
GENERATORS: dict[str, Callable[..., Hull]] = {
    "sphere": sphere,
    "ellipsoid": ellipsoid,
    "spheroid": spheroid,
    "capsule": capsule,
    "myring": myring,
    "screw_shell": screw_shell,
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
