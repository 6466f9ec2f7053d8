"""Spatial inertia: the 6x6 tensor JJ = [[J, D], [D^T, M]] of eq. 2.16.

``T = 1/2 Omega^T JJ Omega`` with ``Omega = (omega, v_O)`` in body axes, about
a reference point O fixed in the body.  Units: J in kg m^2, D in kg m,
M in kg.  A tensor never travels without its point (m, body axes) and, where
it came from a fluid, the density rho (kg/m^3) it was computed with.
"""

from __future__ import annotations

from kirchhoff.errors import InputError, KbemError
from dataclasses import dataclass, field

import numpy as np

from kirchhoff.se3 import Ad, Ad_orthogonal

__all__ = ["SpatialInertia", "NotPositiveError", "MARINE_LABELS", "SEED_LABELS", "SNAME_NAMES"]

#: Component labels of the thesis ("seed") order: rotations first.
SEED_LABELS = ("p", "q", "r", "u", "v", "w")
#: Component labels of the marine order (surge, sway, heave, roll, pitch, yaw).
MARINE_LABELS = ("u", "v", "w", "p", "q", "r")
#: Force/moment names of the marine order rows (SNAME 1950).
_SNAME_ROWS = ("X", "Y", "Z", "K", "M", "N")
#: SNAME names of the 36 added-mass derivatives, row i (force/moment), column j (acceleration).
SNAME_NAMES = tuple(tuple(f"{r}_{c}dot" for c in MARINE_LABELS) for r in _SNAME_ROWS)

#: Permutation taking seed order (omega, v) to marine order (v, omega).
_TO_MARINE = np.array([3, 4, 5, 0, 1, 2])


class NotPositiveError(KbemError, ValueError):
    """A tensor that should be a kinetic energy is not symmetric positive (semi-)definite."""


def _point(p) -> np.ndarray:
    if isinstance(p, str):  # "centroid" is a point of a hull, which a tensor does not have
        raise InputError(f"A reference point is three coordinates in m, got {p!r}: a SpatialInertia has no hull "
                         "to take a centroid of; pass the hull's (hull.volume_centroid), or point='centroid' to "
                         "bem.added_mass.")
    a = np.asarray(p, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"Expected a reference point of shape (3,) with finite coordinates in m, got {p!r}.")
    return a


@dataclass(frozen=True)
class SpatialInertia:
    """A 6x6 kinetic-energy tensor about a body-fixed point, in the thesis order.

    Attributes
    ----------
    matrix : (6, 6) float64
        ``[[J, D], [D^T, M]]`` in the order (omega, v) (rotations first).
    point : (3,) float64
        Reference point O in body coordinates, m.
    rho : float or None
        Fluid density in kg/m^3 if this is (or contains) a fluid tensor, else None.
    label : str
        Free text that says what it is ("fluid", "rigid body", "body+fluid", ...).
    """

    matrix: np.ndarray
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rho: float | None = None
    label: str = ""

    def __post_init__(self):
        m = np.array(self.matrix, dtype=float)
        if m.shape != (6, 6):
            raise InputError(f"Expected a (6, 6) spatial inertia matrix, got shape {m.shape}.")
        if not np.all(np.isfinite(m)):
            raise InputError("The spatial inertia matrix holds NaN or inf.")
        m.setflags(write=False)
        p = _point(self.point)
        p.setflags(write=False)
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "point", p)
        if self.rho is not None:
            object.__setattr__(self, "rho", float(self.rho))

    # -- blocks ---------------------------------------------------------
    @property
    def J(self) -> np.ndarray:
        """Rotational block, kg m^2."""
        return self.matrix[:3, :3]

    @property
    def D(self) -> np.ndarray:
        """Coupling block (rows omega, columns v), kg m."""
        return self.matrix[:3, 3:]

    @property
    def M(self) -> np.ndarray:
        """Translational block, kg."""
        return self.matrix[3:, 3:]

    @classmethod
    def from_blocks(cls, J, D, M, point=(0.0, 0.0, 0.0), rho=None, label="") -> "SpatialInertia":
        J, D, M = (np.asarray(x, dtype=float) for x in (J, D, M))
        for name, x in (("J", J), ("D", D), ("M", M)):
            if x.shape != (3, 3):
                raise InputError(f"Expected block {name} to have shape (3, 3), got {x.shape}.")
        return cls(np.block([[J, D], [D.T, M]]), point, rho, label)

    @classmethod
    def rigid_body(cls, mass: float, center_of_mass=(0.0, 0.0, 0.0), inertia_at_com=None,
                   point=(0.0, 0.0, 0.0), label="rigid body") -> "SpatialInertia":
        """Rigid-body tensor of a body of ``mass`` (kg) with its centre of mass at
        ``center_of_mass`` and inertia tensor ``inertia_at_com`` (kg m^2, about the
        centre of mass, body axes), expressed about ``point``.

        About the centre of mass it is ``diag(I_c, m 1)``; about any other point
        eq. 2.17 applies, which gives ``D = m (r_cm x)`` with r_cm from the point
        (section 4.4).
        """
        if not np.isfinite(mass) or mass < 0:
            raise InputError(f"mass must be a finite non-negative number of kg, got {mass!r}.")
        c = _point(center_of_mass)
        I = np.zeros((3, 3)) if inertia_at_com is None else np.asarray(inertia_at_com, dtype=float)
        if I.shape == (3,):
            I = np.diag(I)
        if I.shape != (3, 3):
            raise InputError(f"inertia_at_com must be (3, 3) or its diagonal (3,), got {I.shape}.")
        at_com = cls.from_blocks(I, np.zeros((3, 3)), mass * np.eye(3), point=c, label=label)
        return at_com.about(point)

    # -- transformations ------------------------------------------------
    def about(self, point) -> "SpatialInertia":
        """The same tensor about another body-fixed point (m), eq. 2.17.

        ``JJ_A = Ad(1, r_A)^T JJ_O Ad(1, r_A)`` with ``r_A = A - O`` the new
        point seen from the current one: ``Ad(1, r_A)`` maps (omega, v_A) to
        (omega, v_O), since ``v_O = v_A + omega x (O - A) = v_A + r_A x omega``.
        Explicitly ``D_A = D_O - (r_A x) M_O`` and ``M_A = M_O``.
        """
        new = _point(point)
        r = new - self.point
        A = Ad(np.eye(3), r)
        return SpatialInertia(A.T @ self.matrix @ A, new, self.rho, self.label)

    def rotated(self, Q) -> "SpatialInertia":
        """The tensor of the body mapped by the orthogonal map Q (rotation or reflection).

        If the body is moved by ``x -> Q x`` (about the origin of the body frame),
        the new tensor about the image point ``Q O`` is
        ``Ad_Q^-T JJ Ad_Q^-1`` with Ad_Q of eq. 2.18. Equivalently,
        ``rotated(Q).matrix == Ad_Q JJ Ad_Q^T``.
        """
        Q = np.asarray(Q, dtype=float)
        A = Ad_orthogonal(Q)
        return SpatialInertia(A @ self.matrix @ A.T, Q @ self.point, self.rho, self.label)

    def __add__(self, other: "SpatialInertia") -> "SpatialInertia":
        """Sum of two tensors (body + fluid), taken about this tensor's point."""
        if not isinstance(other, SpatialInertia):
            return NotImplemented
        o = other.about(self.point)
        rho = self.rho if self.rho is not None else o.rho
        if self.rho is not None and o.rho is not None and not np.isclose(self.rho, o.rho):
            raise InputError(f"Cannot add fluid tensors computed with different rho ({self.rho} and {o.rho} kg/m^3).")
        label = "+".join(x for x in (self.label, o.label) if x)
        return SpatialInertia(self.matrix + o.matrix, self.point, rho, label)

    def scaled_density(self, rho: float) -> "SpatialInertia":
        """A fluid tensor for another density (it is linear in rho)."""
        if self.rho is None:
            raise InputError("This tensor carries no rho; only a fluid tensor can be rescaled in density.")
        return SpatialInertia(self.matrix * (rho / self.rho), self.point, rho, self.label)

    # -- views ----------------------------------------------------------
    def marine(self) -> np.ndarray:
        """The 6x6 in the marine order (u, v, w, p, q, r): ``[[M, D^T], [D, J]]``."""
        return self.matrix[np.ix_(_TO_MARINE, _TO_MARINE)].copy()

    def sname(self) -> dict[str, float]:
        """SNAME added-mass derivatives, e.g. ``X_udot``, ``N_rdot``.

        Sign convention: hydrodynamic derivatives are the negatives of the
        added-mass tensor, ``X_udot = -M_11`` and in general
        ``name[i][j] = -marine()[i, j]``, so that the fluid force is
        ``X = X_udot * du/dt + ...`` (Fossen's convention). Only meaningful for a
        fluid tensor.
        """
        m = self.marine()
        return {SNAME_NAMES[i][j]: -float(m[i, j]) for i in range(6) for j in range(6)}

    def asymmetry(self) -> float:
        """``|JJ - JJ^T|_max / |JJ|_max``: zero for an exact tensor."""
        scale = np.abs(self.matrix).max() or 1.0
        return float(np.abs(self.matrix - self.matrix.T).max() / scale)

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the symmetric part, ascending. Mixed units (kg, kg m, kg m^2)."""
        return np.linalg.eigvalsh(0.5 * (self.matrix + self.matrix.T))

    def check_positive(self, definite: bool = False, rtol: float = 1e-9) -> "SpatialInertia":
        """Raise :class:`NotPositiveError` unless symmetric and positive (semi-)definite.

        Tolerances are relative to the largest entry. Returns self so it can be chained.
        """
        if self.asymmetry() > rtol:
            raise NotPositiveError(
                f"The tensor{' (' + self.label + ')' if self.label else ''} is not symmetric: "
                f"relative asymmetry {self.asymmetry():.3g} > {rtol:g}. Symmetrise it "
                "(0.5 (JJ + JJ^T)) only if the asymmetry is discretisation error."
            )
        lam = self.eigenvalues()
        scale = np.abs(self.matrix).max() or 1.0
        if lam[0] < -rtol * scale or (definite and lam[0] <= rtol * scale):
            kind = "definite" if definite else "semi-definite"
            raise NotPositiveError(
                f"The tensor{' (' + self.label + ')' if self.label else ''} is not positive {kind}: "
                f"smallest eigenvalue {lam[0]:.6g} (largest entry {scale:.6g}). A kinetic energy "
                "must be positive: check the signs of D and the reference point."
            )
        return self

    def energy(self, Omega) -> float:
        """Kinetic energy ``1/2 Omega^T JJ Omega`` in J for Omega = (omega rad/s, v m/s)."""
        Omega = np.asarray(Omega, dtype=float)
        return 0.5 * float(Omega @ self.matrix @ Omega)

    def __str__(self) -> str:
        """The labelled 6x6 in seed order with its point, rho and units (``repr`` gives the fields)."""
        scale = float(np.abs(self.matrix).max()) or 1.0  # rounding noise (1e-12 of the largest) shown as 0
        cells = [["0" if abs(x) < 1e-12 * scale else f"{x:.6g}" for x in row] for row in self.matrix]
        width = max(len(c) for row in cells for c in row)
        rho = "" if self.rho is None else f", rho = {self.rho:g} kg/m^3"
        head = (f"{self.label or 'spatial inertia'} about ({', '.join(f'{x:g}' for x in self.point)}) m{rho}, seed "
                "order (p, q, r, u, v, w): [[J, D], [D^T, M]]; J kg m^2, D kg m, M kg")
        rows = ["     " + " ".join(f"{lab:>{width}}" for lab in SEED_LABELS)]
        rows += [f"  {lab}  " + " ".join(f"{c:>{width}}" for c in row) for lab, row in zip(SEED_LABELS, cells)]
        return "\n".join([head, *rows])

    def __eq__(self, other):
        """Exactly the same tensor, point, rho and label (the generated dataclass ``==`` compared the numpy
        arrays element-wise and raised "The truth value of an array ... is ambiguous"); use np.allclose on
        ``.matrix`` to compare numbers computed differently."""
        if not isinstance(other, SpatialInertia):
            return NotImplemented
        return (np.array_equal(self.matrix, other.matrix) and np.array_equal(self.point, other.point)
                and self.rho == other.rho and self.label == other.label)

    __hash__ = None  # mutable-looking arrays inside: not hashable (as before), but comparable

    @classmethod
    def from_dict(cls, data: dict) -> "SpatialInertia":
        """The tensor of :meth:`as_dict` (or of a ``kbem added-mass --json`` file, json.load-ed): its seed-order
        ``matrix``, ``point`` (m, default the origin), ``rho`` and ``label``. Raises InputError naming what is
        missing or in another order."""
        if not isinstance(data, dict) or "matrix" not in data:
            raise InputError("SpatialInertia.from_dict needs a dict with a 6x6 'matrix' (seed order), as "
                             "SpatialInertia.as_dict() or kbem added-mass --json write.")
        order = str(data.get("order", "seed"))
        if not order.startswith("seed"):
            raise InputError(f"SpatialInertia.from_dict reads the seed order (p q r u v w); this dict has order "
                             f"{order!r}.")
        rho = data.get("rho")
        return cls(np.array(data["matrix"], dtype=float), data.get("point", (0.0, 0.0, 0.0)),
                   None if rho is None else float(rho), str(data.get("label") or ""))

    def as_dict(self) -> dict:
        """Plain JSON-ready dict, seed order, with the point and rho (read back by :meth:`from_dict`)."""
        return {
            "order": "seed (omega, v): rows/cols p q r u v w",
            "matrix": self.matrix.tolist(),
            "J": self.J.tolist(),
            "D": self.D.tolist(),
            "M": self.M.tolist(),
            "point": self.point.tolist(),
            "rho": self.rho,
            "label": self.label,
        }
