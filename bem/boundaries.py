"""Plane boundaries by the method of images: the seabed, a wall, the free surface, a channel.

Depends on: numpy, bem.operators (assemble_direct with another source panel set), bem.panels,
bem.problem, bem.dense (LU or GMRES), bem.symmetric (the folded solve with images), bem.solver
(the tensor from the potentials), bem.field (the flow field, with the images), kirchhoff.symmetry.

A plane ``{x : n . x = d}`` with the fluid on the side n points to is either

* rigid, ``dphi/dn = 0`` (the seabed, a wall, the free surface at low
  frequency: a "rigid lid"): the Green function gets an image source of the
  same sign, ``G_B(x, y) = G(x, y) + G(x, y*)``;
* ``phi = 0`` (the free surface in the high-frequency limit that ship-motion
  codes use for added mass): an image of the opposite sign, ``G(x, y) - G(x, y*)``,

with ``y*`` the mirror image of y. Either way G_B satisfies the plane's
condition, so Green's identity over the fluid (body surface, plane, sphere at
infinity) keeps only the body surface, and the direct formulation of
:mod:`bem.operators` becomes

    (1/2 I - D - sum_k s_k D_k) phi = -(S + sum_k s_k S_k) dphi/dn,

where ``D_k, S_k`` are the double and single layers of the image panels (the
body's panels mapped by the image isometry T_k, outward normals, each carrying
its panel's potential and Neumann data) at the body's collocation points, s_k
the image's sign; equivalently the body's own panels seen from ``T_k^-1 c_i``,
since ``G(x, T y) = G(T^-1 x, y)``. The tensor is still ``-rho integral_body phi_i n_j dS``: the
plane adds nothing to ``T = -rho/2 integral phi dphi/dn`` since dphi/dn = 0 or
phi = 0 on it.

Several planes: every composition of the planes' reflections is an image
(the sign the product of the planes' signs). Two perpendicular planes (a wall
meeting the seabed) give 3 images, exactly; two parallel planes (a channel,
or the surface above a seabed) an infinite series of reflections and
translations by twice the gap, truncated here when the estimated effect of
the images left out falls below ``tol`` (relative to the largest entry of the
unbounded translational block M). An image far away acts on the body through
its far field, a dipole per translation of moment ``W U``, ``W = M / rho + V I``
(:class:`FarField`, from the hull's own unbounded solve): the interaction of two
such dipoles at distance L changes an entry of M by at most
``rho ||W||^2 / (2 pi L^3)``. The estimate sums ``c / (L - 2 h)^3`` over the
omitted images, ``c = ||W||^2 / (2 pi max|M / rho|)`` and ``h`` the body's
half-extent along the line to the image (the body and its image are at least
``L - 2 h`` apart: the near-field correction of a long body seen end-on), plus
the tail of the series in closed form (``c / (H (L_max - 2 h_max)^2)`` per
direction for gap H, doubled). For a sphere ``c = 3 a^3``, the perpendicular
image effect ``(3/8)(a/h)^3``; a slender body has a far smaller ``c`` than its
bounding sphere's ``3 R^3`` (a 3 x 1 x 0.5 m ellipsoid: 4.1 against 81 m^3), so
its series is cut much sooner (measured: the truncation error of M stays below
0.5 x the estimate on a slender ellipsoid between a seabed and a phi = 0
surface and on one standing between two walls, benchmarks/bench_boundaries.py
and tests/test_boundaries_truncation.py). Without a far field (``boundary_for``
alone) the estimate takes each image as a doublet of the bounding sphere
(radius R), ``3 (R / L)^3``: safe (the virtual-volume tensor grows with the
body, so no body inside the sphere has a larger dipole) but conservative. Other
angles between planes have no image solution and are refused.

A boundary breaks the invariance of the tensor under moving the body
(translations along the normal change it); what is left: translations along
the planes, and the hull's symmetries that map the set of planes onto itself,
each plane onto one of the same kind (:func:`kept_symmetry`; for one plane the
maps that fix its normal, ``R n = n``: a mirror of the hull parallel to the plane
is broken, the mirrors perpendicular to it and the rotations about its normal are
kept). Those maps carry every image onto an image of the same sign, so the
bounded operators keep that symmetry and :func:`added_mass_bounded` solves on it
by the symmetric solver (:func:`bem.symmetric.solve_symmetric` with the images:
each representative row gets the image rows before it is folded), the folded
assembly costing (1 + K) N^2 / |G| kernel evaluations for K images; where no
symmetry is left, the dense system (LU up to DIRECT_MAX_PANELS panels, GMRES above).
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass

import numpy as np

from bem.errors import BemNumericalError
from bem.operators import (
    DEFAULT_RULE,
    DenseOperator,
    QuadratureRule,
    assemble_direct,
    check_closed_surface,
)
from bem.dense import matrix_dtype, solve_operator
from bem.panels import Panels, mapped_mesh, mapped_panels, neumann_data
from bem.problem import PotentialSolution, RadiationProblem, check_point
from bem.solver import AddedMassResult, added_mass_from_solution, reference_point
from bem.symmetric import FoldedHull, images_invariant, panel_symmetry, solve_symmetric, symmetry_reduction
from kirchhoff.errors import KbemError
from kirchhoff.symmetry import SymmetryGroup

__all__ = [
    "BOUNDED_METHODS",
    "DEFAULT_IMAGE_TOL",
    "FarField",
    "MAX_IMAGES",
    "PLANE_NAMES",
    "Boundary",
    "BoundaryError",
    "BoundedAddedMass",
    "BoundedFlowField",
    "Image",
    "Plane",
    "SweepResult",
    "added_mass_bounded",
    "boundary_for",
    "image_mesh",
    "image_panels",
    "image_terms",
    "kept_symmetry",
    "mesh_of",
    "parse_plane",
    "parse_sweep",
    "solve_potentials_bounded",
    "sweep_bounded",
]

#: Names a plane can be given on the command line and the condition each one means.
PLANE_NAMES = {
    "seabed": "rigid",
    "bottom": "rigid",
    "wall": "rigid",
    "surface": "zero",   # high frequency by default; "surface:z=0:low" is the rigid lid
}
#: Relative truncation error of an image series (estimate, of the unbounded tensor) by default.
DEFAULT_IMAGE_TOL = 1e-3
#: Most images an image series may keep (two close parallel planes); more is refused with the fix.
MAX_IMAGES = 400
_AXES = {"x": 0, "y": 1, "z": 2}


class BoundaryError(KbemError, ValueError):
    """A plane boundary that cannot be used: bad syntax, a hull that crosses it, planes at a bad angle."""


@dataclass(frozen=True)
class Plane:
    """A plane ``{x : normal . x = offset}`` (m, body axes) with the fluid on the side ``normal`` points to.

    ``kind`` "rigid" (dphi/dn = 0) or "zero" (phi = 0); ``name`` what the user
    called it ("seabed", "wall", "surface").
    """

    normal: np.ndarray
    offset: float
    kind: str
    name: str = "plane"

    def __post_init__(self):
        n = np.array(self.normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
            raise BoundaryError(f"A plane needs a nonzero normal of shape (3,), got {self.normal!r}.")
        if self.kind not in ("rigid", "zero"):
            raise BoundaryError(f"A plane is 'rigid' (dphi/dn = 0) or 'zero' (phi = 0), got {self.kind!r}.")
        scale = np.linalg.norm(n)
        n = n / scale
        n.setflags(write=False)
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "offset", float(self.offset) / scale)

    @property
    def sign(self) -> float:
        """+1 for a rigid plane (image of the same sign), -1 for phi = 0."""
        return 1.0 if self.kind == "rigid" else -1.0

    def distance(self, points) -> np.ndarray:
        """Signed distance ``normal . x - offset`` (m), positive on the fluid side."""
        return np.asarray(points, dtype=float) @ self.normal - self.offset

    def reflection(self) -> tuple[np.ndarray, np.ndarray]:
        """(Q, t) of the mirror map x -> Q x + t."""
        Q = np.eye(3) - 2.0 * np.outer(self.normal, self.normal)
        return Q, 2.0 * self.offset * self.normal

    def describe(self) -> str:
        cond = "dphi/dn = 0" if self.kind == "rigid" else "phi = 0"
        axis = int(np.argmax(np.abs(self.normal)))
        if abs(abs(self.normal[axis]) - 1.0) < 1e-12:
            where = f"{'xyz'[axis]} = {self.offset * self.normal[axis]:g} m"
        else:
            where = f"n . x = {self.offset:g} m, n = ({', '.join(f'{c:.4g}' for c in self.normal)})"
        return f"{self.name} {where} ({cond}, fluid on the {'+' if self.normal[axis] > 0 else '-'}{'xyz'[axis]} side)"

    def oriented_towards(self, points) -> Plane:
        """The same plane with its normal pointing to the side where all ``points`` are.

        Raises :class:`BoundaryError` if the points (a hull's vertices) lie on both sides or on it.
        """
        p = np.asarray(points, dtype=float)
        d = self.distance(p)
        size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0))) or 1.0
        touch = 1e-9 * size
        if d.min() > touch:
            return self
        if d.max() < -touch:
            return Plane(-self.normal, -self.offset, self.kind, self.name)
        raise BoundaryError(
            f"The hull crosses or touches the {self.name} plane {self.describe().split(' (')[0].split(' ', 1)[1]}: "
            f"its vertices are at signed distances {d.min():.4g} .. {d.max():.4g} m from it. A body must lie "
            "entirely in the fluid; move the plane (or the hull) so that it clears the hull."
        )


_SPEC = re.compile(r"^\s*([a-z]+)\s*:\s*([xyz])\s*=\s*([-+0-9.eE]+)\s*(?::\s*(high|low)\s*)?$")


def parse_plane(spec: str) -> Plane:
    """A plane from ``NAME:AXIS=VALUE[:high|:low]``, e.g. ``seabed:z=-12``, ``wall:y=3``, ``surface:z=0:low``.

    NAME is seabed / bottom / wall (rigid) or surface (phi = 0 by default,
    ``:high``; ``:low`` the rigid lid). AXIS=VALUE is the plane, m, body axes.
    The fluid side is found from the hull later (:meth:`Plane.oriented_towards`).
    """
    if not isinstance(spec, str):
        raise BoundaryError(f"A plane is given as text like 'seabed:z=-12', got {type(spec).__name__}.")
    m = _SPEC.match(spec.lower())
    if m is None:
        raise BoundaryError(
            f"Cannot read the boundary {spec!r}; write NAME:AXIS=VALUE, e.g. 'seabed:z=-12', 'wall:y=3', "
            "'surface:z=0' (phi = 0, high frequency) or 'surface:z=0:low' (rigid lid); NAME one of "
            f"{', '.join(PLANE_NAMES)}, AXIS x, y or z, VALUE in m."
        )
    name, axis, value, freq = m.groups()
    if name not in PLANE_NAMES:
        raise BoundaryError(f"Unknown boundary {name!r} in {spec!r}; expected one of {', '.join(PLANE_NAMES)}.")
    try:
        offset = float(value)
    except ValueError:
        raise BoundaryError(f"The plane position {value!r} in {spec!r} is not a number of m.") from None
    if not math.isfinite(offset):
        raise BoundaryError(f"The plane position in {spec!r} must be finite.")
    if freq is not None and name != "surface":
        raise BoundaryError(f"':{freq}' applies to the free surface only, not to a {name} ({spec!r}).")
    kind = PLANE_NAMES[name] if freq != "low" else "rigid"
    normal = np.zeros(3)
    normal[_AXES[axis]] = 1.0
    label = name if name != "surface" else ("surface (rigid lid, low frequency)" if kind == "rigid"
                                            else "surface (phi = 0, high frequency)")
    return Plane(normal, offset, kind, label)


@dataclass(frozen=True)
class Image:
    """One image of the body: the isometry x -> Q x + t that places it, and its sign (+1 or -1)."""

    Q: np.ndarray
    t: np.ndarray
    sign: float
    word: str

    def inverse_map(self, points) -> np.ndarray:
        """T^-1 x = Q^T (x - t) for points (N, 3)."""
        return (np.asarray(points, dtype=float) - self.t) @ self.Q


@dataclass(frozen=True)
class Boundary:
    """Planes around a body and the images that satisfy them.

    ``planes`` oriented with the fluid (and the body) on their positive side;
    ``images`` the images kept; ``truncation_estimate`` the estimated relative
    effect of the images left out (0 when the image set is finite);
    ``center`` and ``radius`` the bounding sphere of the body the estimate used (m).
    """

    planes: tuple
    images: tuple
    truncation_estimate: float
    center: np.ndarray
    radius: float

    def describe(self) -> str:
        planes = "; ".join(p.describe() for p in self.planes)
        series = (f"{len(self.images)} images (image series truncated: estimated error {self.truncation_estimate:.2g} "
                  "of the unbounded tensor)" if self.truncation_estimate > 0 else
                  f"{len(self.images)} image{'s' if len(self.images) != 1 else ''} (exact)")
        return f"{planes}; {series}"

    @property
    def invariance(self) -> str:
        """What a tensor beside these planes is still invariant under, in words."""
        rank = np.linalg.matrix_rank(np.array([p.normal for p in self.planes]), tol=1e-9)
        along = {1: "translations along the plane", 2: "translations along the line the planes share",
                 3: "no translation"}[int(rank)]
        return (f"position-dependent: moving the body towards or away from a plane changes the tensor; it is "
                f"invariant only under {along} (a tensor table over position: --sweep)")

    def distances(self) -> np.ndarray:
        """Distance (m) of the body's centre from each plane."""
        return np.array([float(p.distance(self.center)) for p in self.planes])

    def as_dict(self, vertices=None) -> dict:
        """JSON-ready: each plane (name, kind, unit normal into the fluid, offset m, condition, description;
        with the hull's ``vertices`` (n, 3) m also ``clearance_m``, its nearest point's distance), the
        number of images, the truncation estimate, and the bounding sphere (centre, radius m)."""
        v = None if vertices is None else np.asarray(vertices, dtype=float)
        return {
            "planes": [{"name": p.name, "kind": p.kind, "normal": p.normal.tolist(), "offset": p.offset,
                        "condition": "dphi/dn = 0" if p.kind == "rigid" else "phi = 0", "description": p.describe(),
                        **({} if v is None else {"clearance_m": float(p.distance(v).min())})}
                       for p in self.planes],
            "images": len(self.images),
            "truncation_estimate": self.truncation_estimate,
            "center": self.center.tolist(),
            "bounding_radius": self.radius,
        }

    def in_fluid(self, points, margin: float = 0.0) -> np.ndarray:
        """(P,) bool: the points (P, 3) m lie on the fluid side of every plane, more than ``margin`` m from it."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        return np.all(np.stack([pl.distance(p) > margin for pl in self.planes]), axis=0)

    def as_arrays(self) -> dict:
        """Plain arrays of the planes and images (keys ``boundary_*``), e.g. for an NPZ file; :meth:`from_arrays`."""
        return {
            "boundary_normals": np.array([p.normal for p in self.planes]),
            "boundary_offsets": np.array([p.offset for p in self.planes]),
            "boundary_kinds": np.array([p.kind for p in self.planes]),
            "boundary_names": np.array([p.name for p in self.planes]),
            "boundary_image_Q": np.array([im.Q for im in self.images]).reshape(-1, 3, 3),
            "boundary_image_t": np.array([im.t for im in self.images]).reshape(-1, 3),
            "boundary_image_sign": np.array([im.sign for im in self.images]),
            "boundary_image_word": np.array([im.word for im in self.images]),
            "boundary_truncation": np.array(self.truncation_estimate),
            "boundary_center": self.center,
            "boundary_radius": np.array(self.radius),
        }

    @classmethod
    def from_arrays(cls, arrays) -> Boundary | None:
        """The boundary of :meth:`as_arrays` (a dict or an NPZ), or None if ``arrays`` holds none."""
        if "boundary_normals" not in arrays:
            return None
        try:
            planes = tuple(Plane(n, float(d), str(k), str(name)) for n, d, k, name in zip(
                np.asarray(arrays["boundary_normals"], dtype=float).reshape(-1, 3), arrays["boundary_offsets"],
                arrays["boundary_kinds"], arrays["boundary_names"], strict=True))
            images = tuple(Image(np.asarray(Q, dtype=float), np.asarray(t, dtype=float), float(s), str(w))
                           for Q, t, s, w in zip(arrays["boundary_image_Q"], arrays["boundary_image_t"],
                                                 arrays["boundary_image_sign"], arrays["boundary_image_word"],
                                                 strict=True))
            return cls(planes, images, float(arrays["boundary_truncation"]),
                       np.asarray(arrays["boundary_center"], dtype=float).reshape(3), float(arrays["boundary_radius"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise BoundaryError(f"The boundary arrays are incomplete or inconsistent ({exc}); write the file again "
                                "with kbem added-mass --boundary ... --npz.") from None


@dataclass(frozen=True)
class FarField:
    """What the body's far field needs for the truncation estimate of an image series (m^3).

    ``added_volume`` (3, 3): the translational block M of the body's tensor in the unbounded fluid over
    rho; ``volume`` V: the displaced volume. A translation U makes the far field of a dipole of moment
    ``W U`` with ``W = added_volume + V I`` (the virtual-volume tensor; phi ~ (W U) . r / (4 pi r^3),
    Landau-Lifshitz section 11), so an image at centre distance L acts on the body through the interaction
    of two such dipoles, ``rho W G(L) W / (4 pi)`` with ``G = (3 e e^T - I) / L^3``: at most
    ``rho ||W||^2 / (2 pi L^3)`` on any entry of M (two spheres: Lamb's 2 pi rho a^3 b^3 / c^3).
    """

    added_volume: np.ndarray
    volume: float

    @classmethod
    def of_mesh(cls, vertices, faces) -> FarField:
        """From the unbounded solve of the mesh (:func:`bem.solver.added_mass`, method auto, rho = 1)."""
        from bem.solver import added_mass

        result = added_mass((vertices, faces), rho=1.0, method="auto", symmetry=None)
        return cls(np.array(result.tensor.M), float(abs(_mesh_volume(vertices, faces))))

    @property
    def coefficient(self) -> float:
        """``||W||_2^2 / (2 pi max |A_ij|)`` (m^3): an image at distance L changes M by at most this / L^3
        of its largest entry, to leading order in 1/L (a sphere of radius a: 3 a^3, the old estimate)."""
        W = np.asarray(self.added_volume, dtype=float) + self.volume * np.eye(3)
        return float(np.linalg.norm(W, 2) ** 2 / (2.0 * np.pi * np.abs(self.added_volume).max()))


def _mesh_volume(vertices, faces) -> float:
    """The volume (m^3) enclosed by a closed outward triangle mesh (divergence theorem)."""
    tri = np.asarray(vertices, dtype=float)[np.asarray(faces)]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def boundary_for(planes, vertices, tol: float = DEFAULT_IMAGE_TOL, far_field=None) -> Boundary:
    """The images of a body (``vertices`` (n, 3), m) between ``planes`` (one to three).

    Each pair of planes must be parallel or perpendicular (else there is no
    image solution). Images are the compositions of the planes' reflections,
    generated by word length and kept in order of distance until the estimated
    effect of the rest (module docstring) is below ``tol``. ``far_field``: a
    :class:`FarField` of the body, or a callable that makes one (called only
    for an infinite series, two parallel planes), for the dipole estimate;
    None: the bounding-sphere estimate.
    """
    planes = [parse_plane(p) if isinstance(p, str) else p for p in planes]
    if not 1 <= len(planes) <= 3:
        raise BoundaryError(f"Give one to three plane boundaries, got {len(planes)}.")
    v = np.asarray(vertices, dtype=float)
    planes = [p.oriented_towards(v) for p in planes]
    for i in range(len(planes)):
        for j in range(i + 1, len(planes)):
            c = abs(float(planes[i].normal @ planes[j].normal))
            if not (c < 1e-9 or c > 1 - 1e-12):
                angle = math.degrees(math.acos(min(c, 1.0)))
                raise BoundaryError(
                    f"The {planes[i].name} and the {planes[j].name} meet at {angle:.4g} degrees: images solve "
                    "only parallel or perpendicular planes. Give planes along the body axes (x=, y=, z=)."
                )
            if c > 1 - 1e-12 and abs(planes[i].normal @ planes[j].normal + 1) < 1e-9 \
                    and abs(planes[i].offset + planes[j].offset) < 1e-12:
                raise BoundaryError(f"The {planes[i].name} and the {planes[j].name} are the same plane.")
            if c > 1 - 1e-12 and planes[i].normal @ planes[j].normal > 0:
                raise BoundaryError(
                    f"The {planes[i].name} and the {planes[j].name} are parallel with the body on the same side of "
                    "both: the nearer one hides the farther; give only the nearer plane."
                )
    tol = float(tol)
    if not (tol > 0):
        raise BoundaryError(f"The image truncation tolerance must be > 0, got {tol!r}.")
    center = 0.5 * (v.max(axis=0) + v.min(axis=0))
    radius = float(np.linalg.norm(v - center, axis=1).max())
    scale = radius or 1.0
    gaps = [abs(planes[i].offset + planes[j].offset) for i in range(len(planes)) for j in range(i + 1, len(planes))
            if abs(planes[i].normal @ planes[j].normal + 1.0) < 1e-9]
    # effect of an image at centre distance L, relative to the largest entry of M: c / (L - s)^3, with
    # c = 3 R^3 and s = 0 (a doublet of the bounding sphere) or, with the body's far field, its dipole
    # coefficient and s = twice the body's half-extent along the line to the image (module docstring)
    if callable(far_field):   # solved only for an infinite series; a finite image set is exact anyway
        far_field = far_field() if gaps else None
    c = 3.0 * radius**3 if far_field is None else far_field.coefficient
    half = 0.5 * np.ptp(v, axis=0)          # half-extents along x, y, z, m
    shift = 0.0 if far_field is None else 2.0 * float(half.max())
    # generate images out to where one image is far below tol and the tail beyond (parallel planes:
    # images on a line, two per gap in each direction) sums to < tol / 10
    reach = shift + (100.0 * c / tol) ** (1.0 / 3.0)
    if gaps:
        reach = max(reach, shift + math.sqrt(20.0 * c / (min(gaps) * tol)))
    reflections = [p.reflection() for p in planes]
    def key(Q, t):   # a map up to round-off, for the dictionary of images found
        return tuple(np.round(np.concatenate([Q.ravel(), t / scale]), 8) + 0.0)

    seen = {key(np.eye(3), np.zeros(3))}
    found = []  # (Q, t, sign, word); breadth first over words, no letter twice in a row (R R = 1)
    frontier = [(np.eye(3), np.zeros(3), 1.0, "", -1)]
    infinite = False
    while frontier:
        new = []
        for Q, t, s, word, last in frontier:
            for k, (Qk, tk) in enumerate(reflections):
                if k == last:
                    continue
                Qn, tn = Qk @ Q, Qk @ t + tk          # the image reflected once more, in plane k
                if key(Qn, tn) in seen:
                    continue
                seen.add(key(Qn, tn))
                item = (Qn, tn, s * planes[k].sign, planes[k].name.split(" ")[0] + (f" o {word}" if word else ""), k)
                found.append(item[:4])
                if np.linalg.norm(Qn @ center + tn - center) <= reach:
                    new.append(item)
                else:
                    infinite = True
        if len(found) > 20 * MAX_IMAGES:
            raise BoundaryError(f"The image series of these planes needs more than {20 * MAX_IMAGES} images to "
                                f"reach a truncation error of {tol:g}; raise the tolerance or widen the gap.")
        frontier = new
    offsets = np.array([Q @ center + t - center for Q, t, *_ in found])
    dist = np.linalg.norm(offsets, axis=1)
    order = np.argsort(dist, kind="stable")
    if far_field is None:
        effect = c / dist[order] ** 3
    else:   # the body and its image are at least L - 2 h apart (h: half-extent along the line joining them)
        along = 2.0 * np.abs(offsets[order] / dist[order, None]) @ half
        effect = c / np.maximum(dist[order] - along, 1e-12 * scale) ** 3
    # beyond the reach: per direction, images of density 1/gap: integral of c / (L - s)^3 dL / gap, doubled
    tail = 2.0 * c / (min(gaps) * (reach - shift) ** 2) if (infinite and gaps) else 0.0
    remaining = np.concatenate([np.cumsum(effect[::-1])[::-1][1:], [0.0]]) + tail
    keep = int(np.argmax(remaining < tol)) + 1 if np.any(remaining < tol) else len(found)
    # never cut between images at the same distance (mirror images of each other about the body's centre):
    # the truncated set keeps the symmetry of the full series (kept_symmetry)
    while keep < len(found) and dist[order[keep]] - dist[order[keep - 1]] <= 1e-9 * scale:
        keep += 1
    if keep > MAX_IMAGES:
        raise BoundaryError(
            f"The image series needs {keep} images for a truncation error of {tol:g} (the planes are close to a "
            f"body of radius {radius:.3g} m); raise the tolerance or widen the gap."
        )
    images = tuple(Image(found[i][0], found[i][1], found[i][2], found[i][3]) for i in order[:keep])
    estimate = float(remaining[keep - 1]) if (infinite or keep < len(found)) else 0.0
    return Boundary(tuple(planes), images, estimate, center, radius)


def image_mesh(vertices, faces, image: Image) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) m, faces (m, 3)) of the body's image T(body): outward, in the body's face order
    (each face's winding reversed by a reflection, so that its normal is Q n, out of the image body)."""
    return mapped_mesh(vertices, faces, image.Q, image.t)


def image_panels(vertices, faces, image: Image) -> Panels:
    """The panels of the body's image T(body), outward, in the body's panel order (:func:`image_mesh`)."""
    return mapped_panels(vertices, faces, image.Q, image.t)


def image_terms(vertices, faces, geometry: Panels, boundary: Boundary, neumann: np.ndarray,
                rule: QuadratureRule = DEFAULT_RULE, parts=None, dtype=np.float64):
    """(-sum_k s_k D_k (N, N), -sum_k s_k S_k q (N, k)): what the images add to the direct system.

    Image k is the body's panels mapped by T_k (:func:`image_panels`), carrying the body's potential and
    Neumann data panel for panel; ``assemble_direct(..., sources=image)`` gives its double layer
    ``Omega_k / (4 pi) = -D_k`` at this mesh's collocation points and ``-S_k q`` (the same kernels and
    rules as the hull's own rows). ``parts`` (several bodies): a list of (face slice, column slice),
    each body's panels carrying its own six Neumann columns; default one body, six columns. ``dtype``: the
    storage of the (N, N) matrix (float32 for a system GMRES solves, :func:`bem.dense.matrix_dtype`).
    """
    n = geometry.n_panels
    q = np.ascontiguousarray(neumann, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    parts = [(slice(0, n), slice(0, q.shape[1]))] if parts is None else parts
    matrix = np.zeros((n, n), dtype=dtype)
    rhs = np.zeros((n, q.shape[1]))
    for image in boundary.images:
        for rows, cols in parts:
            sources = image_panels(vertices, f[rows], image)
            m, r = assemble_direct(geometry, np.ascontiguousarray(q[rows, cols]), rule=rule, sources=sources,
                                   dtype=dtype)
            matrix[:, rows] += image.sign * m
            rhs[:, cols] += image.sign * r
    if not (np.isfinite(matrix.sum()) and np.isfinite(rhs.sum())):
        raise BemNumericalError("The image operators hold NaN/inf: an image panel lies on the hull; check that "
                                "the hull clears every plane.")
    return matrix, rhs


class BoundedFlowField:
    """The flow of a solved hull beside the planes of ``boundary``, at field points in the fluid.

    Green's representation with G_B = G + sum_k s_k G(., T_k y) (module docstring): substituting
    y' = T_k y, each image term is the body's own representation carried by the image mesh
    (:func:`image_mesh`, outward normals Q n) with the same panel data, times s_k. So
    ``potential`` and ``velocity`` are :class:`bem.field.FlowField`'s over the body and its images,
    summed with the images' signs; the result satisfies the planes' conditions up to the truncation
    of an image series. Arguments as :class:`bem.field.FlowField` (vertices m, faces outward, phi and
    dphi/dn per panel, (N,) or (N, k)); ``centroids``/``panel_radius`` are the body's own.
    """

    def __init__(self, vertices, faces, phi, dphidn, boundary: Boundary):
        from bem.field import FlowField

        self.body = FlowField(vertices, faces, phi, dphidn)
        self.boundary = boundary
        self.images = tuple((im.sign, FlowField(*image_mesh(vertices, faces, im), phi, dphidn))
                            for im in boundary.images)

    @property
    def n_panels(self) -> int:
        return self.body.n_panels

    @property
    def panel_radius(self) -> np.ndarray:
        return self.body.panel_radius

    @property
    def centroids(self) -> np.ndarray:
        return self.body.centroids

    def potential(self, points) -> np.ndarray:
        """phi at points (P, 3) m in the fluid: (P,) or (P, k)."""
        out = self.body.potential(points)
        for sign, field in self.images:
            out = out + sign * field.potential(points)
        return out

    def velocity(self, points) -> np.ndarray:
        """grad phi at points (P, 3) m in the fluid: (P, 3) or (P, k, 3), m/s."""
        out = self.body.velocity(points)
        for sign, field in self.images:
            out = out + sign * field.velocity(points)
        return out


def mesh_of(hull_or_mesh):
    """(vertices, faces, volume centroid or None) of a ``hulls.Hull`` or a (vertices, faces) pair."""
    if hasattr(hull_or_mesh, "vertices") and hasattr(hull_or_mesh, "faces"):
        return hull_or_mesh.vertices, hull_or_mesh.faces, getattr(hull_or_mesh, "volume_centroid", None)
    if isinstance(hull_or_mesh, (tuple, list)) and len(hull_or_mesh) == 2:
        return hull_or_mesh[0], hull_or_mesh[1], None
    raise BoundaryError(f"Expected a hulls.Hull or a (vertices, faces) pair, got {type(hull_or_mesh).__name__}.")


@dataclass(frozen=True, eq=False)
class _UnboundedSystem:
    """The direct system of the hull alone, assembled once and reused for every boundary (a sweep)."""

    vertices: np.ndarray
    faces: np.ndarray
    geometry: Panels
    point: np.ndarray
    neumann: np.ndarray
    matrix: np.ndarray
    rhs: np.ndarray
    time_s: float
    rule: QuadratureRule

    @classmethod
    def assemble(cls, vertices, faces, point, rule: QuadratureRule = DEFAULT_RULE, progress: bool = False,
                 method: str = "auto"):
        """The hull's system, stored as the dense solve ``method`` ("auto", "direct", "gmres") stores it
        (:func:`bem.dense.matrix_dtype`: float32 for GMRES from 4000 panels); the images added later in the same."""
        p = check_point(point)
        geometry = Panels.from_mesh(vertices, faces)
        q = neumann_data(geometry.centroids, geometry.normals, p)
        t0 = time.perf_counter()
        matrix, rhs, row_sums = assemble_direct(geometry, q, rule=rule, progress=progress, return_row_sums=True,
                                                dtype=matrix_dtype(geometry.n_panels, method))
        check_closed_surface(row_sums)
        return cls(np.array(vertices, dtype=np.float64), np.array(faces, dtype=np.int64), geometry, p, q,
                   matrix, rhs, time.perf_counter() - t0, rule)

    def solve(self, boundary: Boundary, method: str = "auto") -> PotentialSolution:
        """The system with the images of ``boundary`` added (module docstring), solved by
        :func:`bem.dense.solve_operator` (``method`` "auto": LU up to DIRECT_MAX_PANELS panels, GMRES above)."""
        t0 = time.perf_counter()
        dm, dr = image_terms(self.vertices, self.faces, self.geometry, boundary, self.neumann, self.rule,
                             dtype=self.matrix.dtype)
        dm += self.matrix
        dr += self.rhs
        t1 = time.perf_counter()
        phi, chosen, iterations, residual = solve_operator(DenseOperator(dm), dr, method,
                                                           centroids=self.geometry.centroids)
        t2 = time.perf_counter()
        if not np.all(np.isfinite(phi)):
            raise BoundaryError("The potentials near the boundary hold NaN/inf: the system is singular; check that "
                                "the hull clears every plane and the mesh is closed.")
        return PotentialSolution(
            potentials=phi, neumann=self.neumann, vertices=self.vertices, faces=self.faces, geometry=self.geometry,
            point=self.point, method=f"{chosen}+images ({len(boundary.images)})", iterations=int(iterations),
            residual=residual, time_assembly_s=self.time_s + (t1 - t0), time_solve_s=t2 - t1,
        )


def kept_symmetry(group: SymmetryGroup | None, boundary: Boundary) -> SymmetryGroup | None:
    """The subgroup of the hull's ``group`` that is a symmetry of the bounded problem, or None (order 1).

    An element g (``x -> C + R (x - C)``, mapping the hull onto itself) is kept iff it maps the set of
    images onto itself with their signs (:func:`bem.symmetric.images_invariant`), i.e. g maps the set of
    planes onto itself, each plane onto one of the same kind. For one plane ``n . x = d`` that means
    ``R n = n``: the rotations about axes parallel to n through C and the mirrors whose plane contains
    n (mirror normal perpendicular to n) are kept. ``R n = -n`` would need the plane through C, which a
    hull that clears the plane never allows: a mirror plane of the hull *parallel* to the boundary is
    always broken (a seabed under a D2h hull keeps C2v: the two vertical mirrors and the half-turn
    about the vertical; a wall y = const keeps the mirrors x = 0 and z = 0 and the half-turn about y).
    Between two parallel planes of the same kind midway from C, the mirror parallel to them swaps them
    and is kept as well (the image series is truncated symmetrically, :func:`boundary_for`).
    A continuous axial symmetry is kept iff its axis is parallel to every plane's normal.
    """
    if group is None:
        return None
    keep = np.flatnonzero(images_invariant(group, boundary.images, boundary.radius))
    normals = np.array([p.normal for p in boundary.planes])
    axes = [a for a in group.axial_axes if np.allclose(np.abs(normals @ a), 1.0, atol=1e-9)]
    if len(keep) < 2 and not axes:
        return None
    return SymmetryGroup(group.elements[keep], group.center, np.array(axes).reshape(-1, 3))


#: The solvers of a hull beside planes: "auto" (the symmetric solver on the symmetry the boundary
#: keeps, else dense), "symmetric", "direct" (dense LU), "gmres" (dense GMRES), "dense" (LU up to
#: DIRECT_MAX_PANELS panels, GMRES above).
BOUNDED_METHODS = ("auto", "symmetric", "dense", "direct", "gmres")


def _check_bounded_method(method) -> str:
    if method not in BOUNDED_METHODS:
        raise BoundaryError(f"Unknown method {method!r} for a hull beside planes; expected one of "
                            f"{', '.join(map(repr, BOUNDED_METHODS))} (auto: symmetric where the boundary keeps a "
                            "symmetry of the hull, else dense).")
    return method


def _plan(geometry: Panels, vertices, faces, boundary: Boundary, method: str, hull: SymmetryGroup | None = None):
    """(kept group or None, why): the symmetry the symmetric solver folds on, for ``method``.

    ``hull`` the hull's panel symmetry if known (a sweep detects it once), else detected here."""
    if method in ("dense", "direct", "gmres"):
        return None, "chosen by the user"
    hull = panel_symmetry(geometry, vertices, faces) if hull is None else hull
    kept = kept_symmetry(hull, boundary)
    if kept is not None and kept.order >= 2:
        return kept, (f"the boundary keeps {kept.name} of the hull's panel symmetry {hull.name} (the maps that carry "
                      "every image onto an image of the same sign): folded on it")
    why = (f"the hull's panels have no symmetry ({hull.name})" if hull.order < 2 else
           f"the boundary keeps none of the hull's panel symmetry {hull.name} but the identity")
    if method == "symmetric":
        raise BoundaryError(
            f"method 'symmetric' needs a symmetry of the hull that the boundary keeps, but {why} (boundary: "
            f"{boundary.describe()}). Use method 'auto', 'direct' or 'gmres' (dense).")
    return None, why + ": dense solve"


def _solve_symmetric_bounded(vertices, faces, point, boundary: Boundary, kept: SymmetryGroup,
                             rule: QuadratureRule, progress: bool) -> PotentialSolution:
    problem = RadiationProblem.build(vertices, faces, point)
    return solve_symmetric(problem, group=kept, progress=progress, rule=rule, images=boundary.images)


def solve_potentials_bounded(vertices, faces, boundary: Boundary, point=(0.0, 0.0, 0.0),
                             rule: QuadratureRule = DEFAULT_RULE, progress: bool = False,
                             method: str = "auto") -> PotentialSolution:
    """The six radiation problems of a hull beside the planes of ``boundary``.

    Same data as :func:`bem.solver.solve_potentials` (vertices m, faces outward,
    point O m, body axes); the potentials satisfy the planes' conditions through
    the images (module docstring). ``method`` (:data:`BOUNDED_METHODS`): "auto" folds
    the system on the symmetry the boundary keeps (:func:`kept_symmetry`) with
    :func:`bem.symmetric.solve_symmetric` and its images, and solves it dense where none
    is kept. The solution's ``method`` says which: "symmetric+images (k):<group>",
    "direct+images (k)" or "gmres+images (k)".
    """
    _check_bounded_method(method)
    geometry = Panels.from_mesh(vertices, faces)
    kept, _ = _plan(geometry, vertices, faces, boundary, method)
    if kept is not None:
        return _solve_symmetric_bounded(vertices, faces, point, boundary, kept, rule, progress)
    dense = "auto" if method in ("auto", "dense") else method
    return _UnboundedSystem.assemble(vertices, faces, point, rule, progress, method=dense).solve(boundary, dense)


@dataclass(frozen=True)
class BoundedAddedMass:
    """The fluid tensor of a hull beside plane boundaries.

    ``result`` the :class:`bem.solver.AddedMassResult` (tensor about its point,
    seed order, with rho and diagnostics); ``boundary`` the planes and images;
    ``invariance`` what the tensor is still invariant under, in words (a
    boundary breaks the invariance under moving the body); ``symmetry`` the
    subgroup of the hull's panel symmetry the boundary keeps and the solve was
    folded on (:func:`kept_symmetry`), None for a dense solve.
    """

    result: AddedMassResult
    boundary: Boundary
    invariance: str
    symmetry: SymmetryGroup | None = None

    @property
    def tensor(self):
        return self.result.tensor


def added_mass_bounded(hull_or_vertices_faces, boundary, rho: float = 1025.0, point=(0.0, 0.0, 0.0),
                       tol: float = DEFAULT_IMAGE_TOL, progress: bool = False, method: str = "auto") -> BoundedAddedMass:
    """The 6x6 fluid tensor of a hull in a fluid bounded by planes.

    ``boundary`` a :class:`Boundary`, a plane spec ("seabed:z=-12"), a
    :class:`Plane` or a list of them; ``tol`` the truncation of an image
    series (two parallel planes); ``method`` one of :data:`BOUNDED_METHODS` ("auto":
    the symmetric solver on the symmetry the boundary keeps, :func:`kept_symmetry`, else
    dense LU up to DIRECT_MAX_PANELS panels and dense GMRES above; the choice and why are in
    ``result.method`` and ``result.method_reason``); other parameters as :func:`bem.solver.added_mass`.
    """
    _check_bounded_method(method)
    vertices, faces, centroid = mesh_of(hull_or_vertices_faces)
    point = reference_point(point, vertices, faces, centroid)
    if not isinstance(boundary, Boundary):
        items = [boundary] if isinstance(boundary, (str, Plane)) else list(boundary)
        boundary = boundary_for(items, vertices, tol, far_field=lambda: FarField.of_mesh(vertices, faces))
    else:   # made for another mesh of the body (a refinement): this one must clear the planes too
        for plane in boundary.planes:
            if float(plane.distance(vertices).min()) <= 0.0:
                raise BoundaryError(
                    f"The hull reaches the {plane.name} plane ({plane.describe()}): its nearest vertex is "
                    f"{float(plane.distance(vertices).min()):.3g} m from it, on the wrong side. A body must lie in "
                    "the fluid; move the plane away from the hull."
                )
    geometry = Panels.from_mesh(vertices, faces)
    kept, why = _plan(geometry, vertices, faces, boundary, method)
    if kept is not None:
        sol = _solve_symmetric_bounded(vertices, faces, point, boundary, kept, DEFAULT_RULE, progress)
    else:
        dense = "auto" if method in ("auto", "dense") else method
        sol = _UnboundedSystem.assemble(vertices, faces, point, progress=progress, method=dense).solve(boundary, dense)
    result = added_mass_from_solution(sol, float(rho), method_reason=f"{why}, {len(boundary.images)} image(s)")
    return BoundedAddedMass(result, boundary, boundary.invariance, kept)


_SWEEP = re.compile(r"^\s*([a-z]+)\s*:\s*([xyz])\s*=\s*([-+0-9.eE]+?)\s*\.\.\s*([-+0-9.eE]+)\s*:\s*([0-9]+)\s*"
                    r"(?::\s*(high|low)\s*)?$")


def parse_sweep(spec: str) -> list:
    """Planes for ``NAME:AXIS=START..STOP:COUNT[:high|:low]``, e.g. ``seabed:z=-0.6..-5:24`` (m, body axes).

    COUNT >= 2 positions from START to STOP, evenly spaced; NAME and the
    ``:high``/``:low`` suffix as in :func:`parse_plane`.
    """
    m = _SWEEP.match(spec.lower()) if isinstance(spec, str) else None
    if m is None:
        raise BoundaryError(
            f"Cannot read the sweep {spec!r}; write NAME:AXIS=START..STOP:COUNT, e.g. 'seabed:z=-0.6..-5:24' "
            "(24 seabed positions from z = -0.6 m to -5 m), optionally ending in :high or :low for the surface."
        )
    name, axis, start, stop, count, freq = m.groups()
    try:
        a, b, k = float(start), float(stop), int(count)
    except ValueError:
        raise BoundaryError(f"The sweep {spec!r} needs numbers START..STOP (m) and a whole COUNT.") from None
    if not (math.isfinite(a) and math.isfinite(b)) or a == b:
        raise BoundaryError(f"The sweep {spec!r} needs two different finite positions START..STOP (m).")
    if k < 2:
        raise BoundaryError(f"The sweep {spec!r} needs COUNT >= 2 positions (4 or more for `kbem simulate`).")
    suffix = f":{freq}" if freq else ""
    return [parse_plane(f"{name}:{axis}={float(x)!r}{suffix}") for x in np.linspace(a, b, k)]


@dataclass(frozen=True)
class SweepResult:
    """The fluid tensor of a hull against the position of one plane (the others fixed).

    Attributes
    ----------
    plane : the swept plane at its first position (name, kind, normal into the fluid, body axes).
    offsets : (k,) the plane's positions, ``normal . x = offset`` (m).
    distances : (k,) signed distance of the reference point O from the plane, m (positive in the fluid).
    matrices : (k, 6, 6) the symmetric fluid tensor at each position, seed order, about ``point``, body axes.
    asymmetry : (k,) relative asymmetry of each raw tensor (discretisation error).
    images, truncation : (k,) images used and the estimated truncation error at each position.
    fixed : the planes that stay where they are (descriptions).
    point : (3,) O, m. rho : kg/m^3. panels : N.
    time_base_s : the hull's own system, assembled once (folded on each symmetry a position keeps, dense if
    one keeps none), s; time_per_position_s : (k,) s, each position's images and solve (folded: the
    images' rows added to the hull's folded rows; dense: images + LU or GMRES).
    methods : (k,) the solver of each position ("symmetric+images (1):C2v", "direct+images (1)", ...).
    """

    plane: Plane
    offsets: np.ndarray
    distances: np.ndarray
    matrices: np.ndarray
    asymmetry: np.ndarray
    images: np.ndarray
    truncation: np.ndarray
    fixed: tuple
    point: np.ndarray
    rho: float
    panels: int
    time_base_s: float
    time_per_position_s: np.ndarray
    methods: tuple = ()

    def table(self, plane_offset: float | None = None, label: str = ""):
        """A :class:`kirchhoff.varying.PlaneDistanceTable` of this sweep for ``kbem simulate``.

        ``plane_offset`` places the plane in the inertial frame (the hull's axes at
        the identity pose): ``normal . x = plane_offset``; default its first position.
        """
        from kirchhoff.varying import PlaneDistanceTable

        order = np.argsort(self.distances)
        off = float(self.offsets[0] if plane_offset is None else plane_offset)
        return PlaneDistanceTable(self.distances[order], self.matrices[order], normal=self.plane.normal, offset=off,
                                  point=self.point, rho=self.rho, label=label or f"{self.plane.name} sweep")

    def as_dict(self) -> dict:
        return {
            "kind": "kbem added-mass --sweep",
            "order": "seed (omega, v): rows/cols p q r u v w",
            "plane": {"name": self.plane.name, "kind": self.plane.kind, "normal": self.plane.normal.tolist(),
                      "condition": "dphi/dn = 0" if self.plane.kind == "rigid" else "phi = 0"},
            "offsets": self.offsets.tolist(),
            "distances": self.distances.tolist(),
            "matrices": self.matrices.tolist(),
            "asymmetry": self.asymmetry.tolist(),
            "images": self.images.tolist(),
            "truncation_estimate": self.truncation.tolist(),
            "fixed_planes": list(self.fixed),
            "point": self.point.tolist(),
            "rho": self.rho,
            "panels": self.panels,
            "time_base_s": self.time_base_s,
            "time_per_position_s": self.time_per_position_s.tolist(),
            "methods": list(self.methods),
        }


def sweep_bounded(hull_or_vertices_faces, planes, rho: float = 1025.0, point=(0.0, 0.0, 0.0), fixed=(),
                  tol: float = DEFAULT_IMAGE_TOL, progress: bool = False, method: str = "auto") -> SweepResult:
    """The tensor for each position of a plane (``planes``: a sweep spec or a list of parallel Planes).

    ``method`` as :func:`added_mass_bounded`: "auto" solves each position on the symmetry
    the boundary keeps: the hull's folded rows on that group are assembled once
    (:class:`bem.symmetric.FoldedHull`) and each position folds its images' rows onto them;
    where none is kept, and for the dense methods, the hull's own dense system is
    assembled once and each position adds its images and solves (LU, or GMRES above
    DIRECT_MAX_PANELS panels). ``fixed`` planes (specs or Planes) stay at their place.
    """
    _check_bounded_method(method)
    vertices, faces, centroid = mesh_of(hull_or_vertices_faces)
    point = reference_point(point, vertices, faces, centroid)
    planes = parse_sweep(planes) if isinstance(planes, str) else list(planes)
    if not planes:
        raise BoundaryError("A sweep needs at least one plane position.")
    fixed = [parse_plane(p) if isinstance(p, str) else p for p in fixed]
    p = check_point(point)
    problem = RadiationProblem.build(vertices, faces, p)
    geometry = problem.panels
    hull = None if method in ("dense", "direct", "gmres") else panel_symmetry(geometry, vertices, faces)
    dense = "auto" if method in ("auto", "dense") else method
    system = None  # the hull's dense system, assembled when a position needs it
    folded = {}    # the hull's folded rows on each kept group, assembled when a position needs them
    time_base = 0.0
    out = {k: [] for k in ("offsets", "distances", "matrices", "asymmetry", "images", "truncation", "time",
                           "method")}
    first = None
    far = []   # the hull's far field, solved once if a position has an image series

    def far_field():
        if not far:
            far.append(FarField.of_mesh(vertices, faces))
        return far[0]

    for plane in planes:
        t0 = time.perf_counter()
        boundary = boundary_for([*fixed, plane], vertices, tol, far_field=far_field)
        swept = boundary.planes[-1]
        if first is None:
            first = swept
        elif abs(abs(float(first.normal @ swept.normal)) - 1.0) > 1e-12:
            raise BoundaryError("The positions of a sweep must be parallel planes (one axis).")
        if float(first.normal @ swept.normal) < 0:
            raise BoundaryError(
                f"The swept {plane.name} passes through the hull's side: at {swept.describe()} the body is on the "
                "other side than at the first position; sweep on one side of the hull only."
            )
        kept, _ = _plan(geometry, vertices, faces, boundary, method, hull)
        if kept is not None:
            key = tuple(np.round(kept.elements, 9).ravel() + 0.0)
            if key not in folded:
                t_base = time.perf_counter()
                folded[key] = FoldedHull(problem, symmetry_reduction(geometry, kept), progress=progress)
                time_base += time.perf_counter() - t_base
                t0 += time.perf_counter() - t_base
            sol = folded[key].solve(boundary.images)
        else:
            if system is None:
                t_base = time.perf_counter()
                system = _UnboundedSystem.assemble(vertices, faces, p, progress=progress, method=dense)
                time_base += time.perf_counter() - t_base
                t0 += time.perf_counter() - t_base
            sol = system.solve(boundary, dense)
        result = added_mass_from_solution(sol, float(rho))
        out["method"].append(sol.method)
        out["offsets"].append(swept.offset)
        out["distances"].append(float(swept.distance(p)))
        out["matrices"].append(result.matrix)
        out["asymmetry"].append(result.asymmetry)
        out["images"].append(len(boundary.images))
        out["truncation"].append(boundary.truncation_estimate)
        out["time"].append(time.perf_counter() - t0)
    return SweepResult(first, np.array(out["offsets"]), np.array(out["distances"]), np.array(out["matrices"]),
                       np.array(out["asymmetry"]), np.array(out["images"]), np.array(out["truncation"]),
                       tuple(q.describe() for q in boundary.planes[:-1]), p, float(rho),
                       geometry.n_panels, time_base, np.array(out["time"]),
                       tuple(out["method"]))
