"""Validation of the error estimate of bem.convergence: estimate, true error, their ratio, time.

Each case runs the default ladder (`bem.convergence.converged_added_mass`, tol 2 %: panels
fitted, three nested levels, the order measured) in its own child process (peak memory
VmHWM is then the case's own), and compares the estimate of every significant diagonal term
with its true error:

* Lamb's ellipsoids (kirchhoff.lamb) as generated hulls, each level the exact nested
  refinement onto the ellipsoid (hulls.generators.refine_ellipsoid): sphere, (3, 1, 0.5),
  slender (6, 1, 1), oblate (1, 1, 0.3);
* two unit spheres 4 radii apart as one two-part hull (a rigid assembly), each level put back
  on the spheres, against the exact tensor of Hicks's series (kirchhoff.references);
* mesh files of bodies of revolution (a capsule, a REMUS-like Myring hull whose tail ends in a
  25-degree cone) solved on their smooth reconstruction (``geometry="smooth"``, the estimate with
  the reconstructed surface's own error): the reference is the body itself, the Richardson value
  with the order measured from the same mesh refined onto the exact surface, its last three levels
  one level above the ladder's finest;
* faceted bodies whose exact tensor is unknown (and a capsule's polyhedron) (a cube, a 1 x 1 x 0.1 plate, a box with a fused
  plate, a box-and-plate ROV, the real LAUV collision mesh): the reference is the Richardson value
  with the order measured one level further up (levels 2-4 of the ladder), i.e. a
  converged value computed by refinement; their ladders stop where the next level's solve would
  hold more than 1/16 of a dense max_panels^2 matrix or assemble more than 1/16 of its
  max_panels^2 influences (4.6 GB and 24000^2 / 16 by default: 6000 panels solved whole, about
  6000 sqrt(k) folded on a symmetry of order k), so that the reference level's solve is at most
  that dense solve.

Columns: the ladder's panel counts, the worst relative estimate and the worst true error (%,
significant diagonal terms), the smallest and largest ratio estimate / true error over those
terms (>= 1: bracketed; the issue asks <= 5), wall time (warm numba cache) and peak memory.

    python benchmarks/bench_estimate.py          # every case (~10 minutes on 2 shared cores)
    python benchmarks/bench_estimate.py --quick  # the sphere and the cube only (CI smoke run)
    python benchmarks/bench_estimate.py --targets  # the time targets of issue 13 (5k-panel meshes)
    python benchmarks/bench_estimate.py --unseen   # bodies the estimate was not tuned on (~6 minutes)

``--unseen``: fifteen bodies none of the cases above resembles, each built here (trimesh), written to an
STL or OBJ file in a temporary directory and read back by hulls.load_hull, as a user's mesh file: the
(4, 1.5, 1) icosphere ellipsoid turned about an arbitrary axis and moved off the origin (the symmetry
detection still finds its D2h), the same with its vertices moved at random by 1 cm (no symmetry), a
torus (R 1, r 0.3), a 24-sided cylinder with flat ends (length 5 diameters), an extruded NACA 0012 fin
(span 3 chords, flat tips, sharp trailing edge), a (2, 0.4, 0.4) spheroid with a fused 5 cm fin
(manifold union), an L-shaped bracket, a box with a round hole through it (genus 1) and an oblate
(1, 1, 0.4) icosphere; and six chosen to stress the estimate where users' meshes go: a 3 m torpedo (a coarse body
of revolution, 12 stations on 16 sections) with four 4 %-thick cruciform fins fused at its tail, a thick duct (a ring of inner radius 0.4,
outer 0.5, length 0.6: flow through it, sharp rims), a very elongated (10, 1, 1) and a flat (1, 1, 0.1)
icosphere ellipsoid, a (2, 0.3, 0.3) spheroid with a 5 cm sphere pod 5 cm above it (two parts of very
different sizes), and a torpedo revolved from 7 profile stations on 64 sections (a CAD-like tessellation of
long thin triangles, aspect up to about 40). The ladder is the default flat one (panels fitted, three levels, tol 2 %) with
the faceted cases' budget above; the reference is the same "refined" one, except that a term whose
uniform reference levels are not in their asymptotic range (the reference would be the next level's
value, which understates a slowly converging term's error) takes the Richardson value of three meshes
fitted afresh to 1/4, 1 and 4 times the finest level (graded towards edges and thin parts at their own
size) where those are asymptotic. A line per case after the table gives every term's estimate and true
error and what its reference was. The NACA fin's J2 has neither (its reference here is the next level's
value, which understates its error): benchmarks/bench_fin_reference.py refines symmetric triangulations of
the same polyhedron to 71680 panels for it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings

import numpy as np

RHO = 1025.0
# ../shared/real-meshes beside the project's root (the layout of a checkout next to shared/)
REAL_MESHES = os.environ.get("KBEM_REAL_MESHES", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                                               "shared", "real-meshes"))


def _peak_gb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024**2
    return float("nan")


def _box(extents, offset=(0.0, 0.0, 0.0)):
    import trimesh

    m = trimesh.creation.box(extents)
    m.apply_translation(offset)
    return m


def _hull_of(mesh, name):
    from hulls import validate_hull

    return validate_hull(mesh.vertices, mesh.faces, name=name)


def box_and_plate_rov():
    """A 1.2 x 0.8 x 0.6 m box with a 1.6 x 1.2 x 0.03 m plate fused under it (manifold3d union)."""
    import trimesh

    union = trimesh.boolean.union([_box((1.2, 0.8, 0.6)), _box((1.6, 1.2, 0.03), (0.0, 0.0, -0.3))],
                                  engine="manifold")
    return _hull_of(union, "box_and_plate_rov")


def case_hull(name):
    """(hull, refine or None, reference kind, exact diagonal or None)."""
    import hulls
    from hulls.generators import refine_ellipsoid
    from kirchhoff.lamb import lamb_ellipsoid

    ellipsoids = {"sphere": ((1.0, 1.0, 1.0), 320), "ellipsoid_3x1x0.5": ((3.0, 1.0, 0.5), 1000),
                  "slender_6x1x1": ((6.0, 1.0, 1.0), 1000), "oblate_1x1x0.3": ((1.0, 1.0, 0.3), 1000)}
    if name in ellipsoids:
        axes, n = ellipsoids[name]
        return (hulls.ellipsoid(axes, n), lambda h: refine_ellipsoid(h, axes), "Lamb",
                np.diag(lamb_ellipsoid(axes, rho=RHO).matrix))
    if name == "two_spheres_c4":
        return (_two_spheres(320), _refine_on_spheres, "exact", _two_spheres_exact())
    if name == "capsule":
        h = hulls.capsule(0.5, 3.0, 1000)
        return h, None, "refined", None
    if name == "cube":
        return _hull_of(_box((1.0, 1.0, 1.0)), "cube"), None, "refined", None
    if name == "plate_1x1x0.1":
        return _hull_of(_box((1.0, 1.0, 0.1)), "plate"), None, "refined", None
    if name == "box_and_plate_rov":
        return box_and_plate_rov(), None, "refined", None
    if name == "lauv_collision":
        return hulls.load_hull(os.path.join(REAL_MESHES, "lauv_body.stl")), None, "refined", None
    if name in UNSEEN:
        return unseen_hull(name), None, "refined", None
    if name in REVOLUTION_FILES:
        make, radius = REVOLUTION_FILES[name]()
        return make, None, "exact surface", radius
    raise ValueError(name)


def _capsule_file():
    """A 1000-panel capsule mesh as a file (no generator behind the ladder), and its radius r(x)."""
    import hulls
    from hulls.mesh import validate_hull

    h = hulls.capsule(0.5, 3.0, 1000)

    def radius(x):
        cap = np.clip(np.abs(x) - 1.0, 0.0, 0.5)
        return np.sqrt(np.clip(0.25 - cap**2, 0.0, None))

    return validate_hull(np.array(h.vertices), np.array(h.faces), name="capsule_file"), radius


def _myring_file():
    """A 500-panel REMUS-like Myring hull mesh as a file (its tail a cone tip of half-angle 25 degrees)."""
    import hulls
    from hulls.generators import myring_radius
    from hulls.mesh import validate_hull

    h = hulls.myring(panels=500)
    length = 0.191 + 0.654 + 0.541

    def radius(x):
        return myring_radius(0.5 * length - np.asarray(x), 0.191, 0.654, 0.541, 0.191)

    return validate_hull(np.array(h.vertices), np.array(h.faces), name="myring_file"), radius


#: Mesh files of bodies of revolution solved on their smooth reconstruction (``geometry="smooth"``): the
#: reference is the body itself, by refinement onto its exact surface (:func:`_onto_revolution`).
REVOLUTION_FILES = {"capsule_file_smooth": _capsule_file, "myring_file_smooth": _myring_file}


def _onto_revolution(radius):
    """4x flat split with the new vertices moved radially onto the body of revolution r = radius(x) about x."""
    from hulls.mesh import Hull
    from hulls.refine import refine_flat

    def refine(h):
        r = refine_flat(h)
        v = np.array(r.vertices)
        rad = np.hypot(v[:, 1], v[:, 2])
        scale = np.where(rad > 0.0, radius(v[:, 0]) / np.where(rad > 0.0, rad, 1.0), 1.0)
        v[:, 1:] *= scale[:, None]
        return Hull(v, r.faces, name=h.name)

    return refine


def _exact_surface_reference(hull, radius, levels):
    """Diagonal of the Richardson value (order measured) of three nested levels on the exact body, from the
    ``levels[0]``-panel input: ``hull`` refined onto it ``len(levels) - 1`` times (the last three used)."""
    import bem
    from bem.convergence import estimate_from_levels

    refine = _onto_revolution(radius)
    h, mats = hull, []
    for _ in levels:
        mats.append(bem.added_mass(h, symmetry="auto", rho=RHO).matrix)
        h = refine(h)
    return np.diag(estimate_from_levels(mats[-3:])[3])


SPHERE_CENTRES = np.array([[-2.0, 0.0, 0.0], [2.0, 0.0, 0.0]])  # unit spheres, centre distance 4 radii


def _two_spheres(panels):
    """Two unit spheres 4 radii apart as one two-part hull (a rigid assembly)."""
    import hulls
    from hulls.mesh import Hull

    s = hulls.sphere(1.0, panels)
    n = len(s.vertices)
    v = np.vstack([s.vertices + c for c in SPHERE_CENTRES])
    f = np.vstack([s.faces, s.faces + n])
    return Hull(v, f, name="two_spheres")


def _refine_on_spheres(h):
    """4x flat split with every vertex put back on its sphere: the nested levels of the exact body."""
    from hulls.mesh import Hull
    from hulls.refine import refine_flat

    r = refine_flat(h)
    v = np.array(r.vertices)
    near = np.argmin(np.linalg.norm(v[:, None, :] - SPHERE_CENTRES[None], axis=2), axis=1)
    d = v - SPHERE_CENTRES[near]
    v = SPHERE_CENTRES[near] + d / np.linalg.norm(d, axis=1)[:, None]
    return Hull(v, r.faces, name=h.name)


def _two_spheres_exact():
    """Diagonal of the exact rigid-assembly tensor about the origin (Hicks's series, kirchhoff.references)."""
    from kirchhoff.references import two_spheres_tensor

    A = two_spheres_tensor(1.0, 1.0, SPHERE_CENTRES[0], SPHERE_CENTRES[1], rho=RHO)
    T = np.zeros((12, 6))  # the assembly's twist (omega, v) at the origin -> each sphere's at its centre
    for k, c in enumerate(SPHERE_CENTRES):
        T[6 * k:6 * k + 3, 0:3] = np.eye(3)
        T[6 * k + 3:6 * k + 6, 3:6] = np.eye(3)
        T[6 * k + 3:6 * k + 6, 0:3] = -np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    return np.diag(T.T @ A @ T)


#: Bodies the estimate was not tuned on (``--unseen``), each a mesh file written by the code below and
#: loaded by hulls.load_hull, solved by the default flat ladder; the reference is by refinement.
UNSEEN = ["ellipsoid_rotated", "ellipsoid_jittered", "torus", "cylinder_5", "naca0012_fin", "spheroid_fin", "l_bracket",
          "box_with_hole", "oblate_icosphere", "finned_torpedo", "duct", "needle_10x1x1", "disc_1x1x0.1",
          "hull_and_pod", "cad_slivers"]


#: The --unseen ellipsoid (4, 1.5, 1): turned by this rotation vector (rad), then moved by this shift (m).
ELLIPSOID_TURN, ELLIPSOID_SHIFT = (0.4, -0.7, 1.1), (0.7, -0.3, 0.5)


def smooth_ellipsoid_diagonal():
    """Diagonal of Lamb's tensor of the smooth --unseen ellipsoid, turned and moved, about the origin."""
    from kirchhoff.lamb import lamb_ellipsoid
    from kirchhoff.se3 import so3_exp

    turned = lamb_ellipsoid((4.0, 1.5, 1.0), rho=RHO).rotated(so3_exp(ELLIPSOID_TURN))
    # the body moved by s has, about the origin, the tensor the unmoved one has about -s
    return np.diag(turned.about(-np.asarray(ELLIPSOID_SHIFT)).matrix)


def _naca_fin(chord=1.0, span=3.0, n=40, t=0.12):
    """An extruded NACA 0012 fin (closed, sharp trailing edge), span 3 chords, flat tips fanned from a point."""
    import trimesh

    beta = np.linspace(0, np.pi, n + 1)
    x = 0.5 * (1 - np.cos(beta)) * chord
    xc = x / chord
    yt = 5 * t * chord * (0.2969 * np.sqrt(xc) - 0.1260 * xc - 0.3516 * xc**2 + 0.2843 * xc**3 - 0.1036 * xc**4)
    yt[-1] = 0.0
    # polygon counter-clockwise: upper surface from TE to LE, lower from LE to TE (TE once, LE once)
    upper = np.c_[x[::-1], yt[::-1]][:-1]      # TE ... (not LE)
    lower = np.c_[x, -yt][:-1]                 # LE ... (not TE)
    poly = np.vstack([upper, lower])           # TE, upper..., LE, lower...
    m = len(poly)
    z0, z1 = -0.5 * span, 0.5 * span
    V = np.vstack([np.c_[poly, np.full(m, z0)], np.c_[poly, np.full(m, z1)],
                   [[0.35 * chord, 0.0, z0], [0.35 * chord, 0.0, z1]]])
    F = []
    for i in range(m):
        j = (i + 1) % m
        F += [[i, j, m + j], [i, m + j, m + i]]
        F += [[2 * m, j, i], [2 * m + 1, m + i, m + j]]
    mesh = trimesh.Trimesh(V, np.array(F), process=True)
    mesh.fix_normals()
    return mesh


def unseen_mesh(name):
    """(trimesh mesh, file suffix) of an --unseen case, built here (no file of the repository)."""
    import trimesh

    from kirchhoff.se3 import so3_exp

    if name == "ellipsoid_rotated":
        m = trimesh.creation.icosphere(subdivisions=2)
        m.apply_scale((4.0, 1.5, 1.0))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = so3_exp(ELLIPSOID_TURN), ELLIPSOID_SHIFT
        m.apply_transform(T)
        return m, "stl"
    if name == "ellipsoid_jittered":  # the rotated ellipsoid's vertices moved at random: no symmetry at all
        m, ext = unseen_mesh("ellipsoid_rotated")
        rng = np.random.default_rng(7)
        m.vertices = m.vertices + 0.01 * rng.standard_normal(m.vertices.shape)
        return m, ext
    if name == "torus":
        return trimesh.creation.torus(1.0, 0.3, major_sections=32, minor_sections=12), "stl"
    if name == "cylinder_5":
        return trimesh.creation.cylinder(radius=0.2, height=2.0, sections=24), "obj"
    if name == "naca0012_fin":
        return _naca_fin(), "stl"
    if name == "spheroid_fin":
        s = trimesh.creation.icosphere(subdivisions=2)
        s.apply_scale((2.0, 0.4, 0.4))
        fin = _box((0.4, 0.05, 0.55), (-1.4, 0.0, 0.45))  # 5 cm thick, its root inside the spheroid
        return trimesh.boolean.union([s, fin], engine="manifold"), "stl"
    if name == "l_bracket":
        base, upright = _box((1.0, 0.8, 0.15), (0.0, 0.0, 0.075)), _box((0.15, 0.8, 0.8), (-0.425, 0.0, 0.4))
        return trimesh.boolean.union([base, upright], engine="manifold"), "stl"
    if name == "box_with_hole":
        hole = trimesh.creation.cylinder(radius=0.25, height=1.0, sections=16)
        return trimesh.boolean.difference([_box((1.0, 1.0, 0.4)), hole], engine="manifold"), "obj"
    if name == "oblate_icosphere":
        m = trimesh.creation.icosphere(subdivisions=2)
        m.apply_scale((1.0, 1.0, 0.4))
        return m, "obj"
    if name == "finned_torpedo":  # a (3, 0.3, 0.3) body of revolution, four 4 %-thick cruciform fins fused at its tail
        body = _revolved(_torpedo_radius, 3.0, 12, 16)  # coarse: 344 panels with the fins (the ladder's budget)
        fins = [_box((0.3, 0.012, 0.25), (-1.2, 0.0, 0.125 + 0.1)), _box((0.3, 0.012, 0.25), (-1.2, 0.0, -0.225)),
                _box((0.3, 0.25, 0.012), (-1.2, 0.225, 0.0)), _box((0.3, 0.25, 0.012), (-1.2, -0.225, 0.0))]
        return trimesh.boolean.union([body, *fins], engine="manifold"), "stl"
    if name == "duct":  # a thick ring (Kort-nozzle-like): through-flow, inner radius 0.4, outer 0.5, length 0.6
        return trimesh.creation.annulus(r_min=0.4, r_max=0.5, height=0.6, sections=32), "stl"
    if name == "needle_10x1x1":
        m = trimesh.creation.icosphere(subdivisions=3)
        m.apply_scale((10.0, 1.0, 1.0))
        return m, "obj"
    if name == "disc_1x1x0.1":
        m = trimesh.creation.icosphere(subdivisions=3)
        m.apply_scale((1.0, 1.0, 0.1))
        return m, "stl"
    if name == "hull_and_pod":  # a (2, 0.3, 0.3) spheroid and a 5 cm radius sphere pod 5 cm above its top (two parts)
        s = trimesh.creation.icosphere(subdivisions=2)
        s.apply_scale((2.0, 0.3, 0.3))
        pod = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
        pod.apply_translation((0.5, 0.0, 0.3 + 0.05 + 0.05))
        return trimesh.util.concatenate([s, pod]), "stl"
    if name == "cad_slivers":  # a torpedo revolved from 7 profile stations on 64 sections: triangles up to 60:1
        return _revolved(_torpedo_radius, 3.0, 7, 64), "stl"
    raise ValueError(name)


def _torpedo_radius(x):
    """Radius (m) of a 3 m, 0.3 m-radius torpedo at x in [-1.5, 1.5]: elliptic nose, cylinder, parabolic tail."""
    x = np.asarray(x, dtype=float)
    nose = 0.3 * np.sqrt(np.clip(1.0 - ((x - 1.0) / 0.5) ** 2, 0.0, None))
    tail = 0.3 * (1.0 - 0.85 * np.clip((-0.5 - x) / 1.0, 0.0, 1.0) ** 2)
    return np.where(x > 1.0, nose, np.where(x < -0.5, tail, 0.3))


def _revolved(radius, length, stations, sections):
    """A closed body of revolution about x: ``stations`` profile points (cosine-spaced) revolved on ``sections``."""
    import trimesh

    x = -0.5 * length * np.cos(np.linspace(0.0, np.pi, stations))
    r = radius(x)
    r[0] = r[-1] = 0.0
    r[1:-1] = np.maximum(r[1:-1], 1e-3)
    # trimesh revolves a (radius, height) linestring about z: then z becomes x
    m = trimesh.creation.revolve(np.c_[r, x], sections=sections)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
    m.merge_vertices()
    m.fix_normals()
    return m


def unseen_hull(name):
    """The --unseen case written to a mesh file in a temporary directory and loaded as a user would."""
    import tempfile

    import hulls

    mesh, ext = unseen_mesh(name)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, f"{name}.{ext}")
        mesh.export(path)
        return hulls.load_hull(path)


def _graded_reference(hull, panels):
    """Diagonal of the Richardson value (measured order) of the mesh fitted by hulls.adapt.fit_panels to
    ``panels / 4``, ``panels`` and ``4 panels`` (each fitted afresh: graded towards edges and thin parts at
    its own size, not a uniform split of a coarse fit), and whether each term's three values were
    asymptotic (one sign, shrinking at order 1/4 or faster); none where a fit fell 10 % short of its budget."""
    import bem
    from bem.convergence import estimate_from_levels
    from hulls.adapt import fit_panels

    mats = []
    for budget in (panels // 4, panels, 4 * panels):
        fitted = fit_panels(hull, budget).hull
        if fitted.n_panels < 0.9 * budget:
            return np.zeros(6), np.zeros(6, dtype=bool)
        mats.append(bem.added_mass(fitted, symmetry="auto", rho=RHO).matrix)
    _, _, steady, extrapolated = estimate_from_levels(mats)
    return np.diag(extrapolated), np.diag(steady)


def case_kind(name: str) -> str:
    if name == "two_spheres_c4":
        return "exact"
    if name in REVOLUTION_FILES:
        return "exact surface"
    if name in UNSEEN:
        return "refined"
    return "refined" if name in ("cube", "plate_1x1x0.1", "box_and_plate_rov", "lauv_collision", "capsule") else "Lamb"


CASES = ["sphere", "ellipsoid_3x1x0.5", "slender_6x1x1", "oblate_1x1x0.3", "two_spheres_c4", "capsule", "cube",
         "plate_1x1x0.1", "box_and_plate_rov", "lauv_collision", "capsule_file_smooth", "myring_file_smooth"]
QUICK = ["sphere", "cube"]


def run_case(name: str, max_panels: int | None, level_memory: int | None = None, level_work: int | None = None) -> dict:
    import bem
    import hulls
    from bem.convergence import (
        converged_added_mass,
        estimate_from_levels,
        relative_to_blocks,
    )
    from hulls.refine import refine_flat

    warnings.simplefilter("ignore")
    t_case = time.perf_counter()
    hull, refine, kind, exact = case_hull(name)
    bem.added_mass(hulls.sphere(1.0, 200), symmetry=None)  # numba kernels loaded from the cache
    t0 = time.perf_counter()
    limits = {"max_panels": max_panels} if level_memory is None else {"level_memory": level_memory}
    if level_work is not None:
        limits["level_work"] = level_work
    smooth = refine is not None or kind == "exact surface"
    conv = converged_added_mass(hull, **limits, refine=refine, geometry="smooth" if smooth else "flat", rho=RHO)
    elapsed = time.perf_counter() - t0
    peak = _peak_gb()
    value = np.diag(conv.matrix)
    graded_terms, unresolved_terms = [], []
    if kind == "exact surface":  # exact is the radius r(x): the reference one level above the ladder's finest
        exact = _exact_surface_reference(hull, exact, conv.levels + (None,))
    elif exact is None:
        # folded as the ladder's levels (symmetry "auto": on what the panels keep), or whole as they were
        group = "auto" if conv.finest.result.diagnostics.method.startswith("symmetric") else None
        finer = bem.added_mass(refine_flat(conv.finest.hull), symmetry=group, rho=RHO)
        mats = [lv.result.matrix for lv in conv.levels[-2:]] + [finer.matrix]
        _, _, steady, extrapolated = estimate_from_levels(mats)
        exact = np.diag(extrapolated)
        if name in UNSEEN:
            # a term whose uniform levels are not in their asymptotic range has the last level as its
            # reference, which understates the error of a slowly converging term: such terms take the
            # Richardson value of three meshes fitted (graded) afresh to 1/4, 1 and 4 times the finest level
            slow = conv.significant & ~np.diag(steady)
            if slow.any():
                graded, graded_steady = _graded_reference(hull, conv.finest.panels)
                use = slow & graded_steady
                exact = np.where(use, graded, exact)
                kind = "refined, graded" if use.any() else kind
                graded_terms = np.flatnonzero(use).tolist()
                unresolved_terms = np.flatnonzero(slow & ~graded_steady).tolist()
    terms = conv.significant
    true = np.abs(value - exact)
    est = np.diag(conv.error_estimate)
    rel_true = relative_to_blocks(conv.matrix, np.diag(true), RHO)
    ratio = est[terms] / np.maximum(true[terms], 1e-300)
    return {"case": name, "reference": kind, "levels": [lv.panels for lv in conv.levels],
            "input_panels": hull.n_panels, "est": float(np.max(np.abs(conv.relative_error[terms]))),
            "true": float(np.max(rel_true[terms])), "ratio_min": float(ratio.min()), "ratio_max": float(ratio.max()),
            "time_s": elapsed, "case_s": time.perf_counter() - t_case, "peak_gb": peak, "reached": conv.reached, "summary": conv.summary(),
            "terms": np.flatnonzero(terms).tolist(), "est_rel": conv.relative_error[terms].tolist(),
            "true_rel": rel_true[terms].tolist(), "graded_terms": graded_terms, "unresolved_terms": unresolved_terms,
            # the polyhedron's (reference) distance from the smooth body it samples, where that is Lamb's
            "polyhedron_vs_smooth": (np.abs(exact / smooth_ellipsoid_diagonal() - 1.0)[terms].tolist()
                                     if name == "ellipsoid_rotated" else None)}


def targets(include_rov_fourth_level: bool = True) -> None:
    """The time targets: the 5k-panel plain solve, default run and 0.1 % run (no symmetry), and the
    box-and-plate ROV to 2 % on the default budgets and (about 4 more minutes) with a fourth level."""
    import bem
    import hulls
    from bem.convergence import converged_added_mass
    from kirchhoff.lamb import lamb_ellipsoid

    warnings.simplefilter("ignore")
    mesh = hulls.ellipsoid((3.0, 1.0, 0.5), 5000)
    mesh = hulls.validate_hull(mesh.vertices, mesh.faces, name="ellipsoid_mesh")  # as a file: no generator
    exact = np.diag(lamb_ellipsoid((3.0, 1.0, 0.5), rho=RHO).matrix)
    bem.added_mass(hulls.sphere(1.0, 200), symmetry=None)
    t0 = time.perf_counter()
    bem.added_mass(mesh, symmetry=None, rho=RHO)  # the first solve of this size also pays for its page faults
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    plain = bem.added_mass(mesh, symmetry=None, rho=RHO)
    t_plain = time.perf_counter() - t0
    print(f"plain solve, {mesh.n_panels} panels, no symmetry: {t_plain:.2f} s warm ({t_first:.2f} s the first), "
          f"true error {100 * np.max(np.abs(np.diag(plain.matrix) / exact - 1)):.3f} %")
    t0 = time.perf_counter()
    rov = converged_added_mass(box_and_plate_rov(), tol=0.02, rho=RHO)
    print(f"box-and-plate ROV to 2 %: {time.perf_counter() - t0:.1f} s, peak {_peak_gb():.2f} GB; {rov.summary()}")
    if include_rov_fourth_level:
        t0 = time.perf_counter()
        rov = converged_added_mass(box_and_plate_rov(), tol=0.02, rho=RHO, max_panels=200000)
        print(f"box-and-plate ROV to 2 %, max_panels 200000 (a fourth level by bem.hmatrix): "
              f"{time.perf_counter() - t0:.1f} s, peak {_peak_gb():.2f} GB; {rov.summary()}")
    for label, kwargs in (("default run (tol 2 %, flat)", {}),
                          ("tol 0.1 %, smooth, max 80k panels", {"tol": 0.001, "geometry": "smooth",
                                                                  "max_panels": 80000})):
        t0 = time.perf_counter()
        conv = converged_added_mass(mesh, symmetry=None, rho=RHO, **kwargs)
        t = time.perf_counter() - t0
        true = 100 * np.max(np.abs(np.diag(conv.matrix) / exact - 1))
        print(f"{label}: {t:.2f} s = {t / t_plain:.1f}x the plain solve, true error (vs Lamb) {true:.3f} %; "
              f"{conv.summary()}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--targets", action="store_true")
    ap.add_argument("--unseen", action="store_true", help="bodies the estimate was not tuned on (mesh files)")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    ap.add_argument("--max-panels", type=int, default=24000)
    ap.add_argument("--level-memory", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--level-work", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.case:
        print(json.dumps(run_case(args.case, None if args.level_memory else args.max_panels, args.level_memory,
                                  args.level_work)))
        return 0
    if args.targets:
        targets()
        return 0
    cases = UNSEEN if args.unseen else QUICK if args.quick else CASES
    max_panels = 6000 if args.quick else args.max_panels
    # a faceted case's reference solves one level above its ladder: keep that level's memory and assembly
    # work at a dense max_panels solve's
    print("| body | reference | input | levels (panels) | est % | true % | est/true min | est/true max | s | GB |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    notes = []
    for name in cases:
        limit = ["--max-panels", str(max_panels)] if case_kind(name) in ("Lamb", "exact") else \
            ["--level-memory", str(8 * max_panels ** 2 // 16), "--level-work", str(max_panels ** 2 // 16)]
        done = subprocess.run([sys.executable, __file__, "--case", name, *limit],
                              check=False, capture_output=True, text=True)
        if done.returncode != 0:
            print(f"| {name} | failed: {done.stderr.strip().splitlines()[-1] if done.stderr.strip() else '?'} |")
            continue
        r = json.loads(done.stdout.strip().splitlines()[-1])
        print(f"| {r['case']} | {r['reference']} | {r['input_panels']} | {' -> '.join(map(str, r['levels']))} | "
              f"{100 * r['est']:.3g} | {100 * r['true']:.3g} | {r['ratio_min']:.2f} | {r['ratio_max']:.2f} | "
              f"{r['time_s']:.1f} | {r['peak_gb']:.2f} |")
        notes.append(_unseen_note(r) if args.unseen else "")
    if any(notes):
        print()
        print("\n".join(n for n in notes if n))
    return 0


TERM_NAMES = ("J1", "J2", "J3", "M1", "M2", "M3")


def _unseen_note(r) -> str:
    """One line on an --unseen case: every term's estimate / true error (%), and what its reference is."""
    terms = ", ".join(f"{TERM_NAMES[k]} {100 * e:.3g}/{100 * t:.3g}" for k, e, t in
                      zip(r["terms"], r["est_rel"], r["true_rel"]))
    line = f"- {r['case']} ({r['case_s']:.0f} s with its reference): est/true % {terms}"
    if r["graded_terms"]:
        line += f"; graded reference for {', '.join(TERM_NAMES[k] for k in r['graded_terms'])}"
    if r["unresolved_terms"]:
        line += (f"; reference not asymptotic (uniform nor graded), the next level's value, for "
                 f"{', '.join(TERM_NAMES[k] for k in r['unresolved_terms'])}")
    if r["polyhedron_vs_smooth"] is not None:
        line += f"; the polyhedron is {100 * max(r['polyhedron_vs_smooth']):.2g} % from Lamb's smooth ellipsoid"
    return line


if __name__ == "__main__":
    sys.exit(main())
