"""Tests of hulls.mesh: the Hull type, validate_hull's checks and repairs, load_hull."""

import math
import warnings

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from hulls.mesh import EXPORT_FORMATS, MeshError, MeshRepairWarning, load_hull, validate_hull


def icosphere(subdivisions=2, radius=1.0):
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.array(mesh.vertices), np.array(mesh.faces)


def cube():
    """Unit cube [0, 1]^3 with outward counter-clockwise faces (12 triangles)."""
    v = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    f = np.array(
        [
            [0, 1, 3], [0, 3, 2],  # x = 0
            [4, 6, 7], [4, 7, 5],  # x = 1
            [0, 4, 5], [0, 5, 1],  # y = 0
            [2, 3, 7], [2, 7, 6],  # y = 1
            [0, 2, 6], [0, 6, 4],  # z = 0
            [1, 5, 7], [1, 7, 3],  # z = 1
        ]
    )
    return v, f


# ------------------------------------------------------------------- geometry
def test_cube_properties_are_exact():
    hull = validate_hull(*cube(), name="cube")
    assert hull.n_panels == 12
    assert hull.volume == pytest.approx(1.0, rel=1e-14)
    assert hull.area == pytest.approx(6.0, rel=1e-14)
    np.testing.assert_allclose(hull.volume_centroid, [0.5, 0.5, 0.5], atol=1e-14)
    assert hull.length_scale == pytest.approx(math.sqrt(3.0))
    np.testing.assert_allclose(hull.areas, 0.5)
    # every normal is a unit axis vector pointing away from the cube centre
    np.testing.assert_allclose(np.linalg.norm(hull.normals, axis=1), 1.0)
    outward = np.einsum("ij,ij->i", hull.normals, hull.centroids - 0.5)
    np.testing.assert_allclose(outward, 0.5, atol=1e-14)
    assert hull.panel_size == pytest.approx(math.sqrt(0.5))
    assert hull.warnings == ()
    assert repr(hull) == "Hull(name='cube', n_vertices=8, n_panels=12, length_scale=1.73205 m, parts=1, repairs=0)"


def test_hull_arrays_are_read_only_copies():
    v, f = cube()
    hull = validate_hull(v, f)
    v[0] = 99.0
    assert hull.vertices.max() == 1.0
    for array in (hull.vertices, hull.faces, hull.normals, hull.areas, hull.centroids):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0
    assert hull.vertices.dtype == np.float64 and hull.faces.dtype == np.int64
    with pytest.raises(AttributeError):
        hull.name = "other"


def test_translation_rotation_scaling_return_new_hulls(rng):
    hull = validate_hull(*icosphere(2))
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    rotation = q * np.sign(np.diag(r))
    if np.linalg.det(rotation) < 0:
        rotation[:, 0] *= -1
    offset = rng.normal(size=3)
    moved = hull.rotated(rotation).translated(offset)
    assert moved.volume == pytest.approx(hull.volume, rel=1e-12)
    assert moved.area == pytest.approx(hull.area, rel=1e-12)
    np.testing.assert_allclose(moved.volume_centroid, rotation @ hull.volume_centroid + offset, atol=1e-12)
    np.testing.assert_allclose(moved.normals, hull.normals @ rotation.T, atol=1e-12)
    big = hull.scaled(2.5)
    assert big.volume == pytest.approx(2.5**3 * hull.volume, rel=1e-12)
    stretched = hull.scaled([3.0, 1.0, 0.5])
    assert stretched.volume == pytest.approx(1.5 * hull.volume, rel=1e-12)
    assert hull.volume_centroid == pytest.approx(validate_hull(*icosphere(2)).volume_centroid)
    about = np.array([1.0, 2.0, 3.0])
    turned = hull.rotated(rotation, about=about)
    np.testing.assert_allclose(turned.vertices, (hull.vertices - about) @ rotation.T + about, atol=1e-12)


def test_transform_errors():
    hull = validate_hull(*cube())
    with pytest.raises(MeshError, match=r"determinant \+1, got det = -1"):
        hull.rotated(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(MeshError, match="scale must be a positive number"):
        hull.scaled(-1.0)
    with pytest.raises(MeshError, match="translation offset must be 3 finite numbers"):
        hull.translated([1.0, np.nan, 0.0])


def test_quality_of_an_equilateral_tetrahedron_is_one():
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    f = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    hull = validate_hull(v, f)
    assert hull.volume == pytest.approx(8.0 / 3.0)
    quality = hull.quality()
    assert quality.max_aspect_ratio == pytest.approx(1.0)
    assert quality.edge_ratio == pytest.approx(1.0)
    assert quality.area_ratio == pytest.approx(1.0)


# ------------------------------------------------------------ validation errors
def test_empty_mesh():
    with pytest.raises(MeshError, match="mesh 'hull' is empty: 0 vertices and 0 faces"):
        validate_hull(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))


def test_wrong_shapes():
    with pytest.raises(MeshError, match=r"vertices must be a numeric array of shape \(n, 3\), got float64 \(4, 2\)"):
        validate_hull(np.zeros((4, 2)), np.zeros((1, 3), dtype=int))
    with pytest.raises(MeshError, match=r"faces must be an integer array of shape \(m, 3\), got float64"):
        validate_hull(np.zeros((4, 3)), np.zeros((2, 3)))


@pytest.mark.parametrize("bad, word", [(np.nan, "1 vertices with NaN and 0 with inf"), (np.inf, "0 vertices with NaN and 1 with inf")])
def test_non_finite_coordinates(bad, word):
    v, f = icosphere(1)
    v[7, 2] = bad
    with pytest.raises(MeshError, match=f"non-finite vertex coordinates: {word} \\(first at vertex 7\\)"):
        validate_hull(v, f)


def test_face_index_out_of_range():
    v, f = icosphere(1)
    f[5, 1] = len(v)
    with pytest.raises(MeshError, match=r"face indices out of range: 1 face referring to vertices outside 0\.\.41 \(first: face 5"):
        validate_hull(v, f)


def test_degenerate_faces():
    v, f = icosphere(1)
    f[3] = [f[3, 0], f[3, 0], f[3, 2]]
    with pytest.raises(MeshError, match=r"1 degenerate face \(1 with a repeated vertex, 0 of zero area"):
        validate_hull(v, f)
    v, f = cube()
    v = np.vstack([v, [0.5, 0.5, 1.0]])
    f = np.vstack([f, [[3, 8, 5]]])  # (0, 1, 1), (0.5, 0.5, 1), (1, 0, 1) are collinear
    with pytest.raises(MeshError, match=r"1 degenerate face \(0 with a repeated vertex, 1 of zero area"):
        validate_hull(v, f)


def test_duplicate_vertices_are_merged_with_a_warning():
    v, f = icosphere(2)
    # give every face its own three corners, as an STL file does
    soup = v[f].reshape(-1, 3)
    faces = np.arange(len(soup)).reshape(-1, 3)
    with pytest.warns(MeshRepairWarning, match=f"merged {len(soup) - len(v)} duplicate vertices"):
        hull = validate_hull(soup, faces)
    assert hull.n_vertices == len(v)
    assert len(hull.warnings) == 1 and "duplicate vertices" in hull.warnings[0]
    assert hull.volume == pytest.approx(validate_hull(v, f).volume, rel=1e-14)


def test_unreferenced_vertices_are_dropped():
    v, f = cube()
    v = np.vstack([[5.0, 5.0, 5.0], v])
    with pytest.warns(MeshRepairWarning, match="dropped 1 unreferenced vertex"):
        hull = validate_hull(v, f + 1)
    assert hull.n_vertices == 8
    assert hull.volume == pytest.approx(1.0)


def test_not_watertight():
    v, f = icosphere(2)
    with pytest.raises(MeshError, match=r"not watertight: 1 small planar hole \(3 edges\) \[--repair fixes this\]"):
        validate_hull(v, f[1:])
    far_apart = np.flatnonzero(np.linalg.norm(validate_hull(v, f).centroids - validate_hull(v, f).centroids[0], axis=1) > 1.5)[0]
    keep = np.ones(len(f), bool)
    keep[[0, far_apart]] = False
    with pytest.raises(MeshError, match=r"2 small planar holes \(3, 3 edges\)"):
        validate_hull(v, f[keep])


def test_non_manifold_edge():
    v, f = cube()
    v = np.vstack([v, [[0.5, 0.5, 0.5]]])
    f = np.vstack([f, [[0, 1, 8]]])  # a fin inside, on the cube edge (0, 1)
    with pytest.raises(MeshError, match="not manifold: 1 edge shared by more than 2 faces"):
        validate_hull(v, f)


def test_two_disconnected_spheres_are_two_parts_of_one_hull():
    v, f = icosphere(1)
    v2 = np.vstack([v, v + [3.0, 0.0, 0.0]])
    f2 = np.vstack([f, f + len(v)])
    with pytest.warns(MeshRepairWarning, match="one rigid vehicle of 2 separate closed parts: 'part 1', 'part 2'"):
        hull = validate_hull(v2, f2, name="pair")
    assert hull.n_parts == 2 and hull.part_offsets.tolist() == [0, 80, 160]
    assert hull.volume == pytest.approx(2 * validate_hull(v, f).volume, rel=1e-14)


def test_inconsistent_orientation():
    v, f = icosphere(2)
    f[10] = f[10, ::-1]
    with pytest.raises(MeshError, match=r"(?s)inconsistent winding: 3 edges traversed twice in the same direction.*"
                                         r"Run again with --repair"):
        validate_hull(v, f)


def test_inward_mesh_is_flipped_with_a_warning():
    v, f = icosphere(2)
    with pytest.warns(MeshRepairWarning, match="flipped all faces: the surface was consistently wound inwards"):
        hull = validate_hull(v, f[:, ::-1])
    assert hull.volume > 0
    assert hull.volume == pytest.approx(validate_hull(v, f).volume, rel=1e-14)
    assert np.all(np.einsum("ij,ij->i", hull.normals, hull.centroids) > 0)
    assert "flipped all faces" in hull.warnings[0]


def test_zero_volume_pillow():
    # two coincident triangles wound oppositely: closed, manifold, oriented, flat
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2], [0, 2, 1]])
    with pytest.raises(MeshError, match=r"(?s)1 duplicated face.*1 hole that cannot be capped safely"):
        validate_hull(v, f)


def test_clean_mesh_emits_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hull = validate_hull(*icosphere(2))
    assert hull.warnings == ()


# ------------------------------------------------------------------- load_hull
@pytest.mark.parametrize("suffix", ["stl", "obj", "ply", "off", "glb"])
def test_export_load_round_trip(tmp_path, suffix):
    hull = validate_hull(*icosphere(2, radius=0.7), name="ball")
    path = hull.export(tmp_path / f"ball.{suffix}")
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"ball.{suffix}"]  # no temp file left
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRepairWarning)  # STL stores corners per face
        loaded = load_hull(path)
    assert loaded.name == "ball"
    assert loaded.n_panels == hull.n_panels
    assert loaded.n_vertices == hull.n_vertices
    rel = 1e-6  # binary STL stores float32, OBJ 8 decimals
    assert loaded.volume == pytest.approx(hull.volume, rel=rel)
    assert loaded.area == pytest.approx(hull.area, rel=rel)
    # the same panels, with the same outward orientation
    distance, match = cKDTree(hull.centroids).query(loaded.centroids)
    assert distance.max() < 1e-6
    assert np.unique(match).size == hull.n_panels
    np.testing.assert_allclose(loaded.normals, hull.normals[match], atol=1e-5)


def test_failed_export_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "hull.ply"
    path.write_bytes(b"old contents")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr("hulls.mesh.os.replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        validate_hull(*cube()).export(path)
    assert path.read_bytes() == b"old contents"
    assert [p.name for p in tmp_path.iterdir()] == ["hull.ply"]


def test_export_unknown_suffix(tmp_path):
    hull = validate_hull(*cube())
    with pytest.raises(MeshError, match=r"unknown format '\.xyz'\. Use one of the suffixes \.stl, \.obj"):
        hull.export(tmp_path / "cube.xyz")
    assert list(tmp_path.iterdir()) == []
    assert "stl" in EXPORT_FORMATS


def test_load_errors(tmp_path):
    with pytest.raises(MeshError, match="hull file not found: '.*missing.stl'"):
        load_hull(tmp_path / "missing.stl")
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    with pytest.raises(MeshError, match=r"hull file '.*empty.stl' is empty \(0 bytes\)"):
        load_hull(empty)
    with pytest.raises(MeshError, match="is not a file"):
        load_hull(tmp_path)


def test_load_unreadable_files(tmp_path, rng):
    noise = tmp_path / "noise.stl"
    noise.write_bytes(rng.integers(0, 256, size=997, dtype=np.uint8).tobytes())
    with pytest.raises(MeshError, match=r"hull file '.*noise.stl' is not a valid STL file: not binary STL \(that would be \d+ bytes for the \d+ triangles its header announces, the file has 997\)"):
        load_hull(noise)
    text = tmp_path / "notes.stl"
    text.write_text("these are my notes about the hull, not a mesh\n")
    with pytest.raises(MeshError, match=r"hull file '.*notes.stl' is not a valid STL file: not binary STL \(that would be at least 84 bytes"):
        load_hull(text)
    text_obj = tmp_path / "notes.obj"
    text_obj.write_text("these are my notes about the hull, not a mesh\n")
    with pytest.raises(MeshError, match=r"hull file '.*notes.obj' is not a surface mesh: it contains no geometry"):
        load_hull(text_obj)
    broken_ply = tmp_path / "broken.ply"
    broken_ply.write_bytes(rng.integers(0, 256, size=500, dtype=np.uint8).tobytes())
    with pytest.raises(MeshError, match=r"hull file '.*broken.ply' is not a PLY file: it does not start with the line 'ply'"):
        load_hull(broken_ply)
    unknown = tmp_path / "hull.step"
    unknown.write_text("ISO-10303-21;")
    with pytest.raises(MeshError, match=r"unknown format '\.step'"):
        load_hull(unknown)


def test_load_point_cloud(tmp_path, rng):
    cloud = trimesh.PointCloud(rng.normal(size=(50, 3)))
    path = tmp_path / "cloud.ply"
    path.write_bytes(cloud.export(file_type="ply"))
    with pytest.raises(MeshError, match="is not a surface mesh: it contains a point cloud of 50 points and no faces"):
        load_hull(path)


def test_load_reports_defects_of_the_file(tmp_path):
    v, f = icosphere(2)
    path = tmp_path / "holed.ply"
    path.write_bytes(trimesh.Trimesh(v, f[1:], process=False).export(file_type="ply"))
    with pytest.raises(MeshError, match=r"(?s)mesh 'holed' cannot be used as it is.*not watertight: 1 small planar hole"):
        load_hull(path)


def test_load_scene_of_two_bodies_is_one_hull_of_two_parts(tmp_path):
    a = trimesh.creation.icosphere(subdivisions=1)
    b = trimesh.creation.icosphere(subdivisions=1)
    b.apply_translation([3.0, 0.0, 0.0])
    path = tmp_path / "pair.glb"
    trimesh.Scene([a, b]).export(path)
    with pytest.warns(MeshRepairWarning, match="2 separate closed parts"):
        hull = load_hull(path)
    assert hull.n_parts == 2
    assert hull.volume == pytest.approx(2 * a.volume, rel=1e-6)
