"""Symmetry detection on meshes built here with trimesh, and the declaration grammar."""

import re

import numpy as np
import pytest
import trimesh

from hulls.symmetry import SymmetrySpecError, declared_symmetry, detect_symmetry, mesh_symmetry_residual
from kirchhoff.se3 import so3_exp
from kirchhoff.symmetry import SymmetryError, SymmetryGroup

EX, EY, EZ = np.eye(3)


def mirror_normals(group):
    return {tuple(np.round(np.abs(n), 9)) for n in group.mirror_normals()}


def rotation(axis, angle):
    return so3_exp(np.asarray(axis, dtype=float) * angle)


def twisted_prism(k=5, rings=6, twist=lambda j: 0.25 * j, radius=1.0, height=3.0):
    """A k-sided prism whose ring j (centred index) is turned by twist(j): chiral, k-fold about z."""
    zs = np.linspace(-height / 2, height / 2, rings)
    verts = []
    for j, z in enumerate(zs):
        t0 = twist(j - (rings - 1) / 2)
        for i in range(k):
            t = 2 * np.pi * i / k + t0
            verts.append([radius * np.cos(t), radius * np.sin(t), z])
    verts += [[0, 0, -height / 2], [0, 0, height / 2]]
    faces = []
    for j in range(rings - 1):
        for i in range(k):
            a, b = j * k + i, j * k + (i + 1) % k
            c, d = (j + 1) * k + (i + 1) % k, (j + 1) * k + i
            faces += [[a, b, c], [a, c, d]]
    bottom, top = len(verts) - 2, len(verts) - 1
    for i in range(k):
        faces += [[bottom, (i + 1) % k, i], [top, (rings - 1) * k + i, (rings - 1) * k + (i + 1) % k]]
    mesh = trimesh.Trimesh(np.array(verts, dtype=float), np.array(faces), process=False)
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


def test_triaxial_ellipsoid_has_three_mirror_planes():
    mesh = trimesh.creation.icosphere(subdivisions=2)
    mesh.apply_scale([3.0, 2.0, 1.0])
    g = detect_symmetry(mesh.vertices, mesh.faces)
    assert g.name == "D2h" and g.order == 8
    assert mirror_normals(g) == {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)}
    # Used as the BEM will use it: a raw tensor about the centre becomes diagonal (three planes, D = 0).
    raw = np.random.default_rng(5).normal(size=(6, 6))
    np.testing.assert_allclose(g.project(raw @ raw.T), np.diag(np.diag(raw @ raw.T)), atol=1e-12)


def test_box_keeps_its_mirrors_despite_the_diagonal_split_faces():
    mesh = trimesh.creation.box(extents=(3.0, 2.0, 1.0))
    g = detect_symmetry(mesh.vertices, mesh.faces)
    assert g.name == "D2h"
    cube = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    assert detect_symmetry(cube.vertices, cube.faces).order == 48  # Oh


@pytest.mark.parametrize("k", [3, 4, 5, 6, 8])
def test_cylinder_with_k_sections(k):
    mesh = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=k)
    g = detect_symmetry(mesh.vertices, mesh.faces)
    assert g.name == f"D{k}h" and g.order == 4 * k
    assert g.contains(rotation(EZ, 2 * np.pi / k)) and not g.contains(rotation(EZ, np.pi / k))
    assert len(g.mirror_normals()) == k + 1  # k planes through the axis and the mid-plane z = 0
    assert mesh_symmetry_residual(mesh.vertices, mesh.faces, g) < 1e-12


def test_many_sections_is_axial():
    mesh = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=64)
    g = detect_symmetry(mesh.vertices, mesh.faces)
    assert g.name == "D∞h"
    np.testing.assert_allclose(g.axial_axes, [EZ], atol=1e-12)
    assert "axial about z" in g.description
    # A prime number of sections above max_order is found from the vertex rings and is axial too.
    g13 = detect_symmetry(*_vf(trimesh.creation.cylinder(radius=0.5, height=2.0, sections=13)))
    assert g13.name == "D∞h"
    assert detect_symmetry(*_vf(trimesh.creation.cylinder(radius=0.5, height=2.0, sections=13)),
                           max_order=13).name == "D13h"


def _vf(mesh):
    return mesh.vertices, mesh.faces


def test_chiral_twisted_prism_has_rotations_and_no_mirror():
    mesh = twisted_prism(k=5)
    g = detect_symmetry(mesh.vertices, mesh.faces)
    assert all(np.linalg.det(Q) > 0 for Q in g.elements)
    assert len(g.mirror_normals()) == 0
    assert g.contains(rotation(EZ, 2 * np.pi / 5))
    # A uniform twist about the middle is also invariant under half turns about axes in z = 0: D5.
    assert g.name == "D5"
    # A non-uniform twist (angle growing like j^2) keeps only the 5-fold axis: C5.
    g2 = detect_symmetry(*_vf(twisted_prism(k=5, twist=lambda j: 0.05 * j**2 + 0.1 * j)))
    assert g2.name == "C5" and g2.order == 5


def test_random_blob_has_no_symmetry():
    rng = np.random.default_rng(11)
    mesh = trimesh.creation.icosphere(subdivisions=2)
    mesh.vertices = mesh.vertices * (1.0 + 0.2 * rng.random(len(mesh.vertices)))[:, None]
    g = detect_symmetry(mesh.vertices, mesh.faces)
    assert g.name == "C1" and g.order == 1


def test_moved_and_turned_mesh_gives_the_moved_and_turned_group():
    R = rotation([1.0, 2.0, 3.0] / np.linalg.norm([1.0, 2.0, 3.0]), 0.7)
    shift = np.array([4.0, -1.0, 2.5])
    mesh = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=6)
    V = mesh.vertices @ R.T + shift
    g = detect_symmetry(V, mesh.faces)
    assert g.name == "D6h"
    np.testing.assert_allclose(g.center, shift, atol=1e-12)
    base = detect_symmetry(mesh.vertices, mesh.faces)
    for Q in base.elements:
        assert g.contains(R @ Q @ R.T, atol=1e-7)


def test_cad_tolerance():
    rng = np.random.default_rng(2)
    mesh = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=6)
    V = mesh.vertices + rng.normal(scale=1e-5, size=mesh.vertices.shape)
    assert detect_symmetry(V, mesh.faces).name == "C1"  # default rtol = 1e-6 of the size
    g = detect_symmetry(V, mesh.faces, atol=2e-4)
    assert g.name == "D6h"
    # The group is exact (the constructor checks closure) and close to the ideal one.
    ideal = detect_symmetry(mesh.vertices, mesh.faces)
    for Q in g.elements:
        assert np.min(np.max(np.abs(ideal.elements - Q), axis=(1, 2))) < 1e-3
    # A noisy body of revolution is axial at the CAD tolerance.
    fine = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=64)
    W = fine.vertices + rng.normal(scale=1e-5, size=fine.vertices.shape)
    assert detect_symmetry(W, fine.faces).name == "C1"
    assert detect_symmetry(W, fine.faces, atol=2e-4).name == "D∞h"


def test_given_center():
    mesh = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    # About a corner nothing but the diagonal mirrors and the 3-fold axis through the corner survive.
    g = detect_symmetry(mesh.vertices, mesh.faces, center=(1.0, 1.0, 1.0))
    assert g.name == "C3v"
    np.testing.assert_array_equal(g.center, [1.0, 1.0, 1.0])


def test_bad_meshes():
    mesh = trimesh.creation.box()
    with pytest.raises(SymmetryError, match=r"vertices of shape \(n, 3\)"):
        detect_symmetry(mesh.vertices[:, :2], mesh.faces)
    with pytest.raises(SymmetryError, match=r"Face indices must lie in \[0, 7\]"):
        detect_symmetry(mesh.vertices, mesh.faces + 1)
    with pytest.raises(SymmetryError, match="integer face indices"):
        detect_symmetry(mesh.vertices, mesh.faces.astype(float))
    flat = mesh.vertices.copy()
    flat[:, 2] = 0.0
    with pytest.raises(SymmetryError, match="encloses no volume.*pass center= explicitly"):
        detect_symmetry(flat, mesh.faces)
    with pytest.raises(SymmetryError, match=r"rtol must lie in \(0, 0.1\)"):
        detect_symmetry(mesh.vertices, mesh.faces, rtol=0.5)
    with pytest.raises(SymmetryError, match="atol must be a positive length in m"):
        detect_symmetry(mesh.vertices, mesh.faces, atol=-1.0)


# -- declarations -----------------------------------------------------------------------------------
def test_declared_symmetry_grammar():
    assert declared_symmetry("none").name == "C1"
    g = declared_symmetry("xz")
    assert g.name == "Cs" and mirror_normals(g) == {(0.0, 1.0, 0.0)}
    assert declared_symmetry("xy,xz").description == "C2v: C2 about x; mirror planes z=0, y=0"
    assert declared_symmetry("C3:x").name == "C3"
    c4v = declared_symmetry("c4:x + xy")
    assert c4v.name == "C4v" and c4v.contains(rotation(EX, np.pi / 2))
    assert declared_symmetry("axial:x+xy+yz").name == "D∞h"
    assert declared_symmetry("cinf:z").name == "C∞"
    assert declared_symmetry("i").name == "Ci"
    g = declared_symmetry("yz", center=(0.5, 0, 0))
    assert g.description == "Cs: mirror plane x=0.5 (centre (0.5, 0, 0) m)"
    # A declaration agrees with detection on a mesh that has it.
    mesh = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=4)
    detected = detect_symmetry(mesh.vertices, mesh.faces)
    for Q in declared_symmetry("c4:z+xz+xy").elements:
        assert detected.contains(Q)


@pytest.mark.parametrize("spec, bad", [("c4:w", "c4:w"), ("xy,qq", "qq"), ("xy,,xz", ""), ("none+xy", "none")])
def test_declared_symmetry_errors_name_the_token(spec, bad):
    expected = "'none' must stand alone" if bad == "none" else f"unknown token '{bad}'"
    with pytest.raises(SymmetrySpecError, match=re.escape(f"In the symmetry declaration '{spec}': {expected}; expected")):
        declared_symmetry(spec)


def test_declared_symmetry_other_errors():
    with pytest.raises(SymmetrySpecError, match="token 'c1:x' has K = 1; a rotation needs K >= 2"):
        declared_symmetry("xy+c1:x")
    with pytest.raises(SymmetrySpecError, match="Empty symmetry declaration"):
        declared_symmetry("  ")
    with pytest.raises(SymmetrySpecError, match="is a string, got int"):
        declared_symmetry(3)
    assert isinstance(declared_symmetry("xy"), SymmetryGroup)


def test_detected_group_of_an_ellipsoid_mesh_leaves_lambs_tensor_unchanged():
    from kirchhoff.lamb import lamb_ellipsoid

    mesh = trimesh.creation.icosphere(subdivisions=1)
    mesh.apply_scale([1.5, 0.6, 0.4])
    g = detect_symmetry(mesh.vertices, mesh.faces)
    exact = lamb_ellipsoid([1.5, 0.6, 0.4])
    assert g.is_invariant(exact, rtol=1e-14)
    # and it removes a perturbation that breaks the symmetry (a coupling D that no mirror allows)
    bumped = exact.matrix.copy()
    bumped[0, 3] = bumped[3, 0] = 0.01 * exact.matrix.max()
    np.testing.assert_allclose(g.project(bumped), exact.matrix, atol=1e-12 * exact.matrix.max())


# ---------------------------------------------------------------------------
# symmetry "auto" never ends a run; a declared group the mesh lacks is refused
# ---------------------------------------------------------------------------
def test_auto_falls_back_to_the_subgroup_the_coarse_tensor_follows(capsys, tmp_path):
    # A 3 x 1 x 0.5 box of 12 triangles: its vertices have D2h, but each face's diagonal breaks
    # the mirrors (the triangulation is only D2: the three half turns map it onto itself), so the
    # BEM tensor is 4 % from the D2h structure and exactly D2-structured (round-off).
    import warnings

    import bem
    import hulls
    from pipelines.cli import main

    box = trimesh.creation.box(extents=(3.0, 1.0, 0.5))
    hull = hulls.validate_hull(np.asarray(box.vertices), np.asarray(box.faces), name="box")
    assert detect_symmetry(hull.vertices, hull.faces).name == "D2h"
    result = bem.added_mass(hull, symmetry="auto")
    assert result.symmetry.startswith("D2: ") and "the mesh's vertices have D2h" in result.symmetry
    assert result.projection_residual < 1e-12
    raw = bem.added_mass(hull)
    np.testing.assert_allclose(result.matrix, raw.matrix, atol=1e-12 * np.abs(raw.matrix).max())
    # declared D2h is the user's claim: refused, exit 2, nothing written
    path = tmp_path / "box.ply"
    path.write_bytes(box.export(file_type="ply"))
    out = tmp_path / "box.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # --tol none: this mesh exactly (the default ladder would solve its fitted panels)
        assert main(["added-mass", str(path), "--symmetry", "xy,xz,yz", "--tol", "none", "--json", str(out)]) == 2
        assert "far from the structure" in capsys.readouterr().err and not out.exists()
        assert main(["added-mass", str(path), "--tol", "none", "--json", str(out)]) == 0
    assert "the mesh's vertices have D2h" in capsys.readouterr().out


def test_subgroups_of_a_large_axial_group_are_few_and_largest_first():
    from hulls.symmetry import subgroups

    group = SymmetryGroup.combine(SymmetryGroup.axial([1, 0, 0]), SymmetryGroup.mirror([1, 0, 0]),
                                  SymmetryGroup.mirror([0, 1, 0]))
    subs = subgroups(group)
    orders = [g.order for g in subs]
    assert orders == sorted(orders, reverse=True) and max(orders) < group.order
    names = {g.name for g in subs}
    assert {"D2h", "C2v", "Cs", "C2", "Ci"} <= names


def test_auto_detection_is_reused_for_the_same_mesh_and_redone_for_a_changed_one():
    """A ladder plans a level's solve and then solves it, both detecting: the second detection of the same
    vertices and faces is the first's result; a vertex moved in place is detected again."""
    from hulls.symmetry import detect_symmetry_auto

    box = trimesh.creation.box((1.2, 0.8, 0.6))
    V, F = np.array(box.vertices), np.array(box.faces)
    first = detect_symmetry_auto(V, F)
    assert detect_symmetry_auto(V.copy(), F.copy()) is first and first[0].name == "D2h"
    V[0] *= 1.1  # in place: the same array object, another mesh
    assert detect_symmetry_auto(V, F)[0].order < first[0].order
