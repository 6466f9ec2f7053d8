"""Symmetry groups of a body and the structure they impose on its 6x6 tensor.

A symmetry of the body+fluid system is an orthogonal map ``x -> c + Q (x - c)``
(rotation or reflection, ``Q`` a 3x3 orthogonal matrix in body axes, ``c`` the
group's centre in m, body coordinates) that maps the hull and the interior mass
distribution onto themselves. About a reference point O fixed by every map of
the group, the tensor ``JJ = [[J, D], [D^T, M]]`` (thesis order (omega, v))
satisfies eq. 2.19::

    JJ = Ad_Q^T JJ Ad_Q,    Ad_Q = diag(det(Q) Q, Q)    (eq. 2.18)

for every Q of the group. The set of tensors with this property is a linear
subspace; since every ``Ad_Q`` is orthogonal, the group average

    P(JJ) = 1/|G| sum_Q Ad_Q^T JJ Ad_Q

is the orthogonal projection (Frobenius inner product) onto it. The familiar
zero patterns follow: eqs. 2.27-2.29 for a mirror plane, 2.31-2.38 for k-fold
rotations.

Continuous axial symmetry (a body of revolution). The blocks J, D and M are
3x3 tensors; under a rotation by an angle theta about the axis their entries
are trigonometric polynomials in theta with frequencies 0, 1 and 2 only. The
average over a k-fold group keeps exactly the frequencies that are multiples
of k, so for k >= 3 only frequency 0 survives: the k-fold average *is* the
SO(2) average, with no approximation (thesis 2.4.2 finds the same structure
for every k >= 3). Only k = 2 differs. :meth:`SymmetryGroup.axial` therefore
represents SO(2) about the axis by the 4-fold group (4 rather than 3 so that
the representing group contains the half turn, and with a perpendicular
mirror the inversion, as SO(2) does), and records the axis as axial so that
names say "C∞". The invariant subspace of any group is the intersection of
the invariant subspaces of its generators, so this stays exact when the axial
group is combined with mirrors or other rotations.
"""

from __future__ import annotations

from kirchhoff.errors import KbemError
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from kirchhoff.inertia import SpatialInertia
from kirchhoff.se3 import Ad_orthogonal, so3_exp

__all__ = [
    "SymmetryGroup",
    "SymmetryError",
    "GroupTooLargeError",
    "PointNotFixedError",
    "group_action",
    "describe_map",
    "multiplication_table",
    "abelian_subgroup",
    "characters",
    "AXIAL_REPRESENTATION_ORDER",
    "DEFAULT_MAX_ORDER",
]

#: Order of the cyclic group that stands for continuous axial symmetry (any k >= 3 is exact).
AXIAL_REPRESENTATION_ORDER = 4
#: Default cap on the number of elements when closing a set of generators.
DEFAULT_MAX_ORDER = 1024

#: Two group elements are the same if their entries differ by less than this.
_SAME_ELEMENT_ATOL = 1e-8
_AXIS_NAMES = ("x", "y", "z")


class SymmetryError(KbemError, ValueError):
    """A symmetry specification or a symmetry operation is invalid."""


class GroupTooLargeError(SymmetryError):
    """The generators do not close in a finite group below the cap."""


class PointNotFixedError(SymmetryError):
    """The group does not fix the reference point of the tensor it should act on."""


# ----------------------------------------------------------------------------
# small helpers
# ----------------------------------------------------------------------------
def _unit(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SymmetryError(f"Expected `{name}` to be a finite vector of shape (3,), got {v!r}.")
    n = np.linalg.norm(a)
    if n == 0.0:
        raise SymmetryError(f"`{name}` is the zero vector; give a direction such as (1, 0, 0).")
    return a / n


def _center(c) -> np.ndarray:
    a = np.asarray(c, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SymmetryError(f"Expected the group centre to be a finite point of shape (3,) in m, got {c!r}.")
    return a


def _polar(Q: np.ndarray) -> np.ndarray:
    """The orthogonal matrix nearest to Q (removes rounding drift)."""
    u, _, vt = np.linalg.svd(Q)
    return u @ vt


def _reflection(normal: np.ndarray) -> np.ndarray:
    """Householder reflection ``1 - 2 n n^T`` in the plane with unit normal n."""
    return np.eye(3) - 2.0 * np.outer(normal, normal)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return so3_exp(axis * angle)


def _fmt(x: float) -> str:
    if abs(x) < 1e-12:
        return "0"
    s = f"{x:.4g}"
    return "0" if s in ("-0", "0") else s


def _axis_text(a: np.ndarray) -> str:
    """'x', 'y', 'z' for a coordinate axis (either sign), else the rounded vector."""
    for i, name in enumerate(_AXIS_NAMES):
        if abs(abs(a[i]) - 1.0) < 1e-9:
            return name
    s = a if a[np.argmax(np.abs(a))] > 0 else -a
    return "(" + ", ".join(_fmt(x) for x in s) + ")"


def _plane_text(n: np.ndarray, center: np.ndarray) -> str:
    for i, name in enumerate(_AXIS_NAMES):
        if abs(abs(n[i]) - 1.0) < 1e-9:
            return f"{name}={_fmt(center[i])}"
    return f"normal {_axis_text(n)}"


def _canonical_axis(a: np.ndarray) -> np.ndarray:
    """Unit axis with the sign fixed (largest component positive)."""
    a = a / np.linalg.norm(a)
    return a if a[np.argmax(np.abs(a))] > 0 else -a


def _rotation_axis_angle(R: np.ndarray) -> tuple[np.ndarray, float]:
    """Axis (unit, sign canonical) and angle in [0, pi] of a proper rotation."""
    sin_t = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    angle = float(np.arctan2(sin_t, 0.5 * (np.trace(R) - 1.0)))  # accurate near 0 and pi, unlike arccos
    w, v = np.linalg.eigh(0.5 * (R + R.T))
    axis = v[:, np.argmin(np.abs(w - 1.0))]
    return _canonical_axis(axis), angle


def group_action(Q) -> np.ndarray:
    """The 6x6 action of an orthogonal Q on twists, ``Ad_Q = diag(det(Q) Q, Q)`` (eq. 2.18)."""
    return Ad_orthogonal(Q)


def describe_map(Q) -> str:
    """'rotation by 120 deg about (1, 0, 0)', 'reflection in the plane with normal (0, 1, 0)', ...

    The angle comes from the arctan2 axis-angle of the proper part (accurate near 0 and 180 deg).
    """
    Q = np.asarray(Q, dtype=float)
    det = float(np.linalg.det(Q))
    axis, angle_rad = _rotation_axis_angle(Q if det > 0 else -Q)
    angle = float(np.degrees(angle_rad))
    text = "(" + ", ".join(f"{a:.3g}" for a in axis + 0.0) + ")"
    if det > 0:
        return f"rotation by {angle:.4g} deg about {text}"
    if abs(angle - 180.0) < 1e-6:
        return f"reflection in the plane with normal {text}"
    if angle < 1e-6:
        return "inversion"
    return f"rotoreflection by {180.0 - angle:.4g} deg about {text}"


def multiplication_table(E: np.ndarray, atol: float = 1e-7) -> np.ndarray:
    """``table[a, b]`` = index of ``E[a] @ E[b]`` in E, for the (m, 3, 3) elements of a finite group."""
    E = np.asarray(E, dtype=float)
    m = len(E)
    tree = cKDTree(E.reshape(m, 9))
    table = np.empty((m, m), dtype=np.int64)
    for a in range(m):
        d, idx = tree.query(np.einsum("ij,bjk->bik", E[a], E).reshape(m, 9))
        if np.max(d) > atol:
            raise SymmetryError("The symmetry group's elements are not closed under products; build it with "
                                "kirchhoff.symmetry.SymmetryGroup.from_generators.")
        table[a] = idx
    return table


def _table_closure(subset: set[int], table: np.ndarray) -> set[int]:
    out = set(subset) | {0}
    while True:
        new = {int(table[a, b]) for a in out for b in out} - out
        if not new:
            return out
        out |= new


def _element_orders(table: np.ndarray) -> np.ndarray:
    m = len(table)
    orders = np.ones(m, dtype=np.int64)
    for a in range(m):
        p = a
        while p != 0:
            p = int(table[p, a])
            orders[a] += 1
    return orders


def abelian_subgroup(table: np.ndarray, starts_per_order: int = 4) -> list[int]:
    """Indices of a large abelian subgroup (identity, index 0, first).

    Greedily from a first element, then elements of high order first, each added with the closure
    when it commutes with all chosen; the largest result over first elements of every order
    (``starts_per_order`` of each) is returned. One greedy pass from the highest order is not enough:
    in Oh it starts from a rotoreflection of order 6 and ends at S6 (6 elements), where starting from a
    quarter turn gives C4h (8).
    """
    m = len(table)
    commutes = table == table.T
    if commutes.all():
        return list(range(m))
    orders = _element_orders(table)
    by_order = sorted(range(1, m), key=lambda a: (-orders[a], a))
    starts: list[int] = []
    for o in sorted(set(orders[1:].tolist()), reverse=True):
        starts += [a for a in by_order if orders[a] == o][:starts_per_order]
    best: set[int] = {0}
    for first in starts:
        chosen = _table_closure({first}, table)
        for a in by_order:
            if a in chosen or not all(commutes[a, b] for b in chosen):
                continue
            chosen = _table_closure(chosen | {a}, table)
        if len(chosen) > len(best):
            best = chosen
    return sorted(best)


def characters(table: np.ndarray) -> np.ndarray:
    """All characters of an abelian group, (m, m) complex: ``chi[c, g]``, exact roots of unity.

    The characters are the joint eigenvectors of the left-regular
    representation ``(L_h f)(g) = f(h g)``: a generic combination
    ``sum_h w_h L_h`` has the m distinct eigenvalues ``sum_h w_h chi(h)``.
    Each eigenvector is normalised to 1 at the identity and rounded to the
    nearest m-th root of unity, then checked to be a homomorphism.
    """
    m = len(table)
    weights = np.exp(1j * 2.399963229728653 * np.arange(m)) * (1.0 + np.arange(m) / m)  # golden-angle phases
    L = np.zeros((m, m), dtype=complex)
    rows = np.arange(m)
    for h in range(m):
        L[rows, table[h]] += weights[h]
    _, vectors = np.linalg.eig(L)
    chars = (vectors / vectors[0]).T
    turns = np.round(np.angle(chars) * m / (2.0 * np.pi))
    chars = np.exp(2j * np.pi * turns / m)
    chars[np.abs(chars.imag) < 1e-14] = chars.real[np.abs(chars.imag) < 1e-14]
    chars.imag[np.abs(chars.imag) < 1e-14] = 0.0
    chars.real[np.abs(chars.real) < 1e-14] = 0.0
    ok = np.abs(chars[:, table] - chars[:, :, None] * chars[:, None, :]).max() < 1e-9
    distinct = len({tuple(np.round(c, 6)) for c in chars}) == m
    if not (ok and distinct):
        raise RuntimeError("Could not separate the characters of the symmetry group (this is a bug, please report "
                           "it with the group).")
    return chars


def _close(generators: list[np.ndarray], max_order: int, atol: float = _SAME_ELEMENT_ATOL) -> np.ndarray:
    """All products of the generators (breadth-first closure), identity first.

    Products closer than ``atol`` (max entry difference) to a known element count as that element.
    """
    elements = [np.eye(3)]
    stack = np.eye(3)[None]
    frontier = [np.eye(3)]
    while frontier:
        new_frontier = []
        for A in frontier:
            for G in generators:
                P = _polar(A @ G)
                if np.any(np.max(np.abs(stack - P), axis=(1, 2)) < atol):
                    continue
                elements.append(P)
                stack = np.concatenate([stack, P[None]])
                new_frontier.append(P)
                if len(elements) > max_order:
                    raise GroupTooLargeError(
                        f"The generators produce more than max_order={max_order} distinct maps, so "
                        "they do not close in a finite group of that size (rotations about axes at an "
                        "angle that no polyhedral group has, or an order that is too large). Check the "
                        "axes, angles and orders; use SymmetryGroup.axial for a body of revolution, "
                        "or raise max_order."
                    )
        frontier = new_frontier
    return np.array(elements)


def _polish(E: np.ndarray, atol: float, iterations: int = 50) -> np.ndarray:
    """The exact group nearest to an approximate one (elements known to about ``atol``).

    With the multiplication table a*b = c read off the approximate elements,
    the averaging ``g_a <- polar(1/|G| sum_h g_(a h) g_h^T)`` maps an almost
    representation to a nearby exact one, with the error squared at every
    step (Kazhdan 1982); an exact group is a fixed point.
    """
    n = len(E)
    tree = cKDTree(E.reshape(n, 9))
    table = np.empty((n, n), dtype=int)
    for a in range(n):
        d, idx = tree.query(np.einsum("ij,hjk->hik", E[a], E).reshape(n, 9))
        if np.max(d) > 10.0 * atol:  # 9-D distance of a product of two maps each off by atol
            raise GroupTooLargeError(
                f"The maps are not a group even to the tolerance {atol:.3g}: a product is {np.max(d):.3g} "
                "away from every map. Check the generators or lower the tolerance."
            )
        table[a] = idx
    for _ in range(iterations):
        new = np.array([_polar(np.einsum("hij,hkj->ik", E[table[a]], E) / n) for a in range(n)])
        new[0] = np.eye(3)
        change = np.abs(new - E).max()
        E = new
        if change < 1e-15:
            break
    return E


# ----------------------------------------------------------------------------
# classification (Schoenflies symbols) and description
# ----------------------------------------------------------------------------
def _analyse(elements: np.ndarray):
    """Rotation axes {axis: order}, mirror normals and flags of a finite group."""
    axes: list[list] = []  # [axis, count of non-identity rotations]
    mirrors: list[np.ndarray] = []
    has_inversion = False
    n_improper = 0
    for Q in elements:
        if np.linalg.det(Q) > 0:
            axis, angle = _rotation_axis_angle(Q)
            if angle < 1e-7:
                continue
            for entry in axes:
                if abs(abs(entry[0] @ axis) - 1.0) < 1e-7:
                    entry[1] += 1
                    break
            else:
                axes.append([axis, 1])
        else:
            n_improper += 1
            axis, angle = _rotation_axis_angle(-Q)
            if angle < 1e-7:
                has_inversion = True
            elif abs(angle - np.pi) < 1e-7:
                mirrors.append(axis)
    rot_axes = [(a, c + 1) for a, c in axes]
    return rot_axes, mirrors, has_inversion, n_improper


def _rotation_group_type(rot_axes, n_rot: int) -> tuple[str, int, np.ndarray | None]:
    """('C', n, axis) | ('D', n, axis) | ('T'|'O'|'I', 0, None) for a finite rotation group."""
    if n_rot == 1:
        return "C", 1, None
    if len(rot_axes) == 1:
        return "C", n_rot, rot_axes[0][0]
    max_order = max(o for _, o in rot_axes)
    high = [a for a, o in rot_axes if o == max_order]
    if max_order >= 3 and len(high) > 1:
        return {12: "T", 24: "O", 60: "I"}[n_rot], 0, None
    if max_order == 2:  # D2: three perpendicular 2-fold axes; pick z, then x, then y as main axis
        for i in (2, 0, 1):
            for a, _ in rot_axes:
                if abs(abs(a[i]) - 1.0) < 1e-9:
                    return "D", 2, a
        return "D", 2, rot_axes[0][0]
    return "D", n_rot // 2, high[0]


def _schoenflies(elements: np.ndarray, axial_axes: np.ndarray) -> tuple[str, np.ndarray | None]:
    """Schoenflies symbol of a finite subgroup of O(3) and its main axis (None if none)."""
    proper = np.array([Q for Q in elements if np.linalg.det(Q) > 0])
    rot_axes, mirrors, has_inversion, n_improper = _analyse(elements)
    kind, n, axis = _rotation_group_type(rot_axes, len(proper))
    if n_improper == 0:
        base = {"C": f"C{n}", "D": f"D{n}"}.get(kind, kind)
        name = base
    elif has_inversion:
        if kind == "C":
            name = "Ci" if n == 1 else (f"C{n}h" if n % 2 == 0 else f"S{2 * n}")
        elif kind == "D":
            name = f"D{n}h" if n % 2 == 0 else f"D{n}d"
        else:
            name = kind + "h"
    else:
        # G = H u (-1)(H' \ H) with H' a rotation group of twice the order.
        doubled = np.concatenate([proper, -np.array([Q for Q in elements if np.linalg.det(Q) < 0])])
        d_axes, *_ = _analyse(doubled)
        d_kind, d_n, _ = _rotation_group_type(d_axes, len(doubled))
        if kind == "C" and d_kind == "C":
            name = "Cs" if n == 1 else (f"C{n}h" if n % 2 == 1 else f"S{2 * n}")
            if n == 1:
                axis = mirrors[0] if mirrors else None
        elif kind == "C" and d_kind == "D":
            name = f"C{n}v"
            if n == 1:
                name = "Cs"
                axis = mirrors[0] if mirrors else None
        elif kind == "D" and d_kind == "D":
            name = f"D{n}h" if n % 2 == 1 else f"D{n}d"
        elif kind == "T" and d_kind == "O":
            name = "Td"
        else:  # pragma: no cover - the list of finite subgroups of O(3) is complete
            name = f"group of order {len(elements)}"
    # An axial axis is represented by a finite cyclic group; name it C∞ / D∞.
    if axis is not None and len(axial_axes) and any(abs(abs(axis @ a) - 1.0) < 1e-7 for a in axial_axes):
        if name.startswith(("C", "D")) and not name.startswith(("Ci", "Cs")):
            letter = name[0]
            suffix = name[1:].lstrip("0123456789")
            if suffix == "d":  # D(even)d only appears from the finite representative
                suffix = "h"
            name = f"{letter}∞{suffix}"
        elif name.startswith("S"):
            name = "C∞h"
    return name, axis


def _describe(elements, center, axial_axes, name) -> str:
    rot_axes, mirrors, has_inversion, n_improper = _analyse(elements)
    axial = list(axial_axes)

    def on_axial(a):
        return any(abs(abs(a @ b) - 1.0) < 1e-7 for b in axial)

    def across_axial(a):
        return any(abs(a @ b) < 1e-7 for b in axial)

    parts = []
    perpendicular_half_turns = False
    by_order: dict[int, list[str]] = {}
    for a, order in sorted(rot_axes, key=lambda t: -t[1]):
        if on_axial(a):
            parts.append(f"axial about {_axis_text(a)}")
        elif order == 2 and across_axial(a):
            perpendicular_half_turns = True  # the representative's C2 axes stand for all of them
        else:
            by_order.setdefault(order, []).append(_axis_text(a))
    for order, names in by_order.items():
        if len(names) <= 3:
            parts += [f"C{order} about {n}" for n in names]
        else:
            aligned = [n for n in names if n in _AXIS_NAMES]
            incl = f" (incl. {', '.join(aligned)})" if aligned else ""
            parts.append(f"{len(names)} C{order} axes{incl}")
    if perpendicular_half_turns:
        parts.append("C2 about every axis perpendicular to the axial axis")
    if mirrors:
        # Mirrors of the finite representative that contain an axial axis stand for all such planes.
        shown = [m for m in mirrors if not across_axial(m)]
        texts = [_plane_text(m, center) for m in shown]
        if len(texts) > 3:
            aligned = [t for t in texts if not t.startswith("normal")]
            incl = f" (incl. {', '.join(aligned)})" if aligned else ""
            texts = [f"{len(texts)}{incl}"]
            parts.append(f"mirror planes: {texts[0]}")
        else:
            if len(shown) < len(mirrors):
                texts.append("every plane through the axial axis")
            label = "mirror plane" if len(texts) == 1 and len(shown) == 1 else "mirror planes"
            parts.append(label + " " + ", ".join(texts))
    if has_inversion:
        parts.append("inversion")
    n_rotoreflections = n_improper - len(mirrors) - int(has_inversion)
    if n_rotoreflections and not axial:
        parts.append(f"{n_rotoreflections} rotoreflections")
    where = "" if np.abs(center).max() <= 1e-12 else f" (centre ({', '.join(_fmt(x) for x in center)}) m)"
    if not parts:
        return f"{name}: no symmetry{where}"
    return f"{name}: " + "; ".join(parts) + where


# ----------------------------------------------------------------------------
# the group
# ----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SymmetryGroup:
    """A finite group of orthogonal maps ``x -> c + Q (x - c)``, acting on 6x6 tensors by eq. 2.19.

    Build it with the constructors (:meth:`identity`, :meth:`mirror`,
    :meth:`rotation`, :meth:`axial`, :meth:`from_generators`, :meth:`combine`);
    the constructor itself checks that ``elements`` is a group.

    Attributes
    ----------
    elements : (g, 3, 3) float64
        The orthogonal matrices Q (body axes), identity first, closed under products.
    center : (3,) float64
        The point c (m, body coordinates) fixed by every map.
    axial_axes : (a, 3) float64
        Unit axes of continuous axial symmetry. Each is represented in
        ``elements`` by the 4-fold rotations about it, which gives the exact
        SO(2) structure for the 6x6 tensor (see the module docstring).
    name : str
        Schoenflies symbol, e.g. ``"C2v"``, ``"D4h"``, ``"C∞v"``.
    description : str
        Readable text, e.g. ``"C2v: C2 about z; mirror planes x=0, y=0"``.
    """

    elements: np.ndarray
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axial_axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    name: str = field(init=False)
    description: str = field(init=False)

    def __post_init__(self):
        E = np.array(self.elements, dtype=float)
        if E.ndim == 2:
            E = E[None]
        if E.ndim != 3 or E.shape[1:] != (3, 3) or len(E) == 0:
            raise SymmetryError(f"Expected `elements` of shape (g, 3, 3), got {np.shape(self.elements)}.")
        if not np.all(np.isfinite(E)):
            raise SymmetryError("`elements` holds NaN or inf.")
        err = np.abs(np.einsum("gij,gkj->gik", E, E) - np.eye(3)).max()
        if err > 1e-9:
            raise SymmetryError(f"`elements` are not orthogonal: max |Q Q^T - 1| = {err:.3g} (expected < 1e-9).")
        c = _center(self.center)
        A = np.array(self.axial_axes, dtype=float).reshape(-1, 3)
        if len(A):
            A = np.array([_canonical_axis(_unit(a, "axial axis")) for a in A])
        self._check_group(E)
        for arr in (E, c, A):
            arr.setflags(write=False)
        object.__setattr__(self, "elements", E)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "axial_axes", A)
        name, _ = _schoenflies(E, A)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "description", _describe(E, c, A, name))

    @staticmethod
    def _check_group(E: np.ndarray) -> None:
        flat = E.reshape(len(E), 9)
        if np.abs(flat[0] - np.eye(3).ravel()).max() > _SAME_ELEMENT_ATOL:
            raise SymmetryError("The first element must be the identity; build groups with SymmetryGroup.from_generators.")
        tree = cKDTree(flat)
        d_self, _ = tree.query(flat, k=2) if len(E) > 1 else (np.full((1, 2), np.inf), None)
        if len(E) > 1 and np.min(d_self[:, 1]) < _SAME_ELEMENT_ATOL:
            raise SymmetryError("`elements` holds the same map twice; build groups with SymmetryGroup.from_generators.")
        for Q in E:
            prods = np.einsum("ij,gjk->gik", Q, E).reshape(len(E), 9)
            d, _ = tree.query(prods)
            if np.max(d) > 1e-7:
                raise SymmetryError(
                    f"`elements` is not closed under composition (a product is {np.max(d):.3g} away from "
                    "every element); build groups with SymmetryGroup.from_generators, which closes them."
                )

    # -- constructors -----------------------------------------------------
    @classmethod
    def from_generators(cls, generators, center=(0.0, 0.0, 0.0), axial_axes=(), max_order: int = DEFAULT_MAX_ORDER,
                        atol: float = _SAME_ELEMENT_ATOL) -> "SymmetryGroup":
        """The group generated by orthogonal 3x3 matrices (closure under products).

        ``atol`` is the accuracy of the generators (max entry error). With the
        default (1e-8) they are taken as exact. Generators measured from a
        noisy mesh can be given with a looser ``atol`` (< 0.05): products that
        agree to it are merged and the result is the exact group nearest to
        the approximate one (see ``_polish``). Raises
        :class:`GroupTooLargeError` if more than ``max_order`` distinct maps appear.
        """
        if not (np.isfinite(atol) and 0 < atol < 0.05):
            raise SymmetryError(f"atol must lie in (0, 0.05) (entries of orthogonal matrices), got {atol!r}.")
        gens = []
        for i, G in enumerate(generators):
            G = np.asarray(G, dtype=float)
            if G.shape != (3, 3) or not np.all(np.isfinite(G)):
                raise SymmetryError(f"Generator {i} must be a finite (3, 3) matrix, got shape {G.shape}.")
            err = np.abs(G @ G.T - np.eye(3)).max()
            if err > max(1e-9, atol):
                raise SymmetryError(
                    f"Generator {i} is not orthogonal: max |Q Q^T - 1| = {err:.3g} (expected < 1e-9). "
                    "A symmetry is a rotation or a reflection."
                )
            gens.append(_polar(G))
        E = _close(gens, max_order, max(atol, _SAME_ELEMENT_ATOL))
        if atol > _SAME_ELEMENT_ATOL:
            E = _polish(E, atol)
        return cls(E, center, np.array(axial_axes, dtype=float).reshape(-1, 3))

    @classmethod
    def identity(cls, center=(0.0, 0.0, 0.0)) -> "SymmetryGroup":
        """The trivial group C1 (no symmetry)."""
        return cls(np.eye(3)[None], center)

    @classmethod
    def mirror(cls, normal, center=(0.0, 0.0, 0.0)) -> "SymmetryGroup":
        """Reflection in the plane through ``center`` with the given normal (group Cs, eqs. 2.27-2.29)."""
        return cls.from_generators([_reflection(_unit(normal, "normal"))], center)

    @classmethod
    def rotation(cls, axis, k: int, center=(0.0, 0.0, 0.0)) -> "SymmetryGroup":
        """The k-fold rotation group C_k about ``axis`` through ``center`` (k >= 2; eqs. 2.31-2.38 for k >= 3)."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 2:
            raise SymmetryError(f"A k-fold rotation needs an integer k >= 2, got k={k!r}; for no symmetry use identity().")
        return cls.from_generators([_rotation(_unit(axis, "axis"), 2.0 * np.pi / int(k))], center,
                                   max_order=max(DEFAULT_MAX_ORDER, int(k)))

    @classmethod
    def axial(cls, axis, center=(0.0, 0.0, 0.0)) -> "SymmetryGroup":
        """Continuous axial symmetry (body of revolution) about ``axis`` through ``center``.

        Represented by the 4-fold rotations about the axis: for the 6x6 tensor
        this is exactly the SO(2) average, because its 3x3 blocks only carry
        angular frequencies 0, 1, 2 and any k >= 3 removes 1 and 2 (module docstring).
        """
        a = _unit(axis, "axis")
        R = _rotation(a, 2.0 * np.pi / AXIAL_REPRESENTATION_ORDER)
        return cls.from_generators([R], center, axial_axes=[a])

    @classmethod
    def combine(cls, *groups: "SymmetryGroup", max_order: int = DEFAULT_MAX_ORDER) -> "SymmetryGroup":
        """The smallest group containing all the given groups (they must share their centre)."""
        if not groups:
            raise SymmetryError("combine() needs at least one SymmetryGroup.")
        for g in groups:
            if not isinstance(g, SymmetryGroup):
                raise SymmetryError(f"combine() takes SymmetryGroup objects, got {type(g).__name__}.")
        c = groups[0].center
        for g in groups[1:]:
            if np.linalg.norm(g.center - c) > 1e-9 * (1.0 + np.linalg.norm(c)):
                raise SymmetryError(
                    f"Cannot combine groups with different centres {c.tolist()} and {g.center.tolist()} m: "
                    "symmetries about different points generate translations. Build them about one centre."
                )
        gens = [Q for g in groups for Q in g.elements[1:]]
        axial = [a for g in groups for a in g.axial_axes]
        unique_axial: list[np.ndarray] = []
        for a in axial:
            if not any(abs(abs(a @ b) - 1.0) < 1e-9 for b in unique_axial):
                unique_axial.append(a)
        return cls.from_generators(gens, c, axial_axes=unique_axial, max_order=max_order)

    # -- queries ------------------------------------------------------------
    @property
    def order(self) -> int:
        """Number of maps in the (representing) finite group."""
        return len(self.elements)

    def __len__(self) -> int:
        return len(self.elements)

    def __str__(self) -> str:
        return self.description

    def mirror_normals(self) -> np.ndarray:
        """Unit normals (k, 3) of the mirror planes among the elements."""
        _, mirrors, _, _ = _analyse(self.elements)
        return np.array(mirrors).reshape(-1, 3)

    def rotation_axes(self) -> list[tuple[np.ndarray, int]]:
        """(axis, order) of every proper rotation axis among the elements (axial axes show order 4)."""
        rot_axes, _, _, _ = _analyse(self.elements)
        return rot_axes

    def contains(self, Q, atol: float = 1e-8) -> bool:
        """True if the orthogonal matrix Q is (up to ``atol``) one of the elements."""
        Q = np.asarray(Q, dtype=float)
        if Q.shape != (3, 3):
            raise SymmetryError(f"Expected a (3, 3) matrix, got {Q.shape}.")
        return bool(np.any(np.max(np.abs(self.elements - Q), axis=(1, 2)) < atol))

    # -- action on tensors -------------------------------------------------
    def _matrix_of(self, tensor) -> np.ndarray:
        if isinstance(tensor, SpatialInertia):
            p = tensor.point - self.center
            scale = 1e-9 * max(1.0, float(np.linalg.norm(tensor.point)), float(np.linalg.norm(self.center)))
            images = np.einsum("gij,j->gi", self.elements, p)
            moved = np.linalg.norm(images - p, axis=1)
            if moved.max() > scale:
                worst = int(np.argmax(moved))
                image = self.center + images[worst]
                raise PointNotFixedError(
                    f"The symmetry group {self.description} does not fix the tensor's reference point "
                    f"({', '.join(_fmt(x) for x in tensor.point)}) m: one of its maps sends it to "
                    f"({', '.join(_fmt(x) for x in image)}) m, so eq. 2.19 does not apply there. "
                    "Project about a fixed point: group.project(t, via_center=True), which is "
                    "group.project(t.about(group.center)).about(t.point)."
                )
            return tensor.matrix
        m = np.asarray(tensor, dtype=float)
        if m.shape != (6, 6):
            raise SymmetryError(
                f"Expected a SpatialInertia or a (6, 6) array in the order (omega, v), got shape {m.shape}."
            )
        if not np.all(np.isfinite(m)):
            raise SymmetryError("The tensor holds NaN or inf.")
        return m

    def _average(self, m: np.ndarray) -> np.ndarray:
        A = np.array([Ad_orthogonal(Q) for Q in self.elements])
        # eq. 2.19: JJ -> Ad_Q^T JJ Ad_Q, averaged over the group.
        return np.einsum("gji,jk,gkl->il", A, m, A) / len(A)

    def project(self, tensor, via_center: bool = False):
        """Orthogonal projection onto the tensors invariant under the group (the group average of eq. 2.19).

        ``tensor`` is a :class:`SpatialInertia` about a point fixed by the
        group (else :class:`PointNotFixedError`), or a (6, 6) array in the
        order (omega, v), taken to be about ``center``. Returns the same kind:
        a SpatialInertia keeps its point, rho and label. The result is the
        invariant tensor nearest to the input in the Frobenius norm; it is
        positive (semi-)definite if the input is (an average of congruences).

        With ``via_center=True`` a SpatialInertia about any point is moved to
        the centre (eq. 2.17), projected there, and moved back; eq. 2.17 is
        exact, so this is the symmetric tensor about the original point.
        """
        if via_center and isinstance(tensor, SpatialInertia):
            return self.project(tensor.about(self.center)).about(tensor.point)
        m = self._matrix_of(tensor)
        p = self._average(m)
        if isinstance(tensor, SpatialInertia):
            return SpatialInertia(p, tensor.point, tensor.rho, tensor.label)
        return p

    def projection_residual(self, tensor) -> float:
        """``|JJ - P(JJ)|_F / |JJ|_F`` (0 for the zero tensor).

        Dimensionless, but the Frobenius norm mixes kg, kg m and kg m^2: it
        depends on the length unit (SI here) and is dominated by the largest block.
        """
        m = self._matrix_of(tensor)
        norm = np.linalg.norm(m)
        if norm == 0.0:
            return 0.0
        return float(np.linalg.norm(m - self._average(m)) / norm)

    def is_invariant(self, tensor, rtol: float = 1e-9) -> bool:
        """True if the projection residual is at most ``rtol``."""
        return self.projection_residual(tensor) <= rtol
