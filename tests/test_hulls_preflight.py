"""Mesh files refused from their size and header before a loader reads them, and valid files trimesh read
wrongly: a Latin-1 byte in a comment, a non-convex polygon face.

The big files are sparse (their size costs no disk); that they are refused without being read is shown by
a loader that fails the test if it is called.
"""

import struct
import subprocess
import sys

import numpy as np
import pytest
import trimesh

import hulls
from hulls.mesh import MeshError
from hulls.preflight import MAX_FILE_PANELS, ear_clip
from pipelines.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::hulls.mesh.MeshRepairWarning")


@pytest.fixture
def no_loader(monkeypatch):
    """trimesh must not be asked to read the file."""
    def refuse(*args, **kwargs):
        raise AssertionError("the loader was called")

    monkeypatch.setattr(trimesh, "load_scene", refuse)


def _sparse(path, size, head=b""):
    with open(path, "wb") as f:
        f.write(head)
        f.truncate(size)
    return path


def test_a_2gb_sparse_ply_is_refused_by_its_size_without_reading(tmp_path, no_loader, capsys):
    path = _sparse(tmp_path / "big.ply", 2 * 1024**3)
    with pytest.raises(MeshError, match=r"is 2,147 MB, more than the 400 MB a mesh of 1,000,000 panels needs\. "
                                        r"Decimate it"):
        hulls.load_hull(path)
    assert main(["added-mass", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kbem: error: hull file") and "Traceback" not in err


@pytest.mark.parametrize("suffix, head", [
    ("obj", b"# an OBJ whose body is a hole\nv 0 0 0\n"),
    ("stl", b"solid hole\n"),
    ("off", b"OFF\n3 1 0\n"),
    ("ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n"),
])
def test_a_sparse_text_mesh_under_the_size_limit_is_refused_by_its_nul_bytes(suffix, head, tmp_path, no_loader):
    path = _sparse(tmp_path / f"hole.{suffix}", 100_000_000, head)
    with pytest.raises(MeshError, match=r"text: it holds binary data \(a NUL byte at offset [\d,]+ of "
                                        r"100,000,000\); it is sparse, truncated or corrupt"):
        hulls.load_hull(path)


def test_headers_that_announce_too_much_or_lie(tmp_path, no_loader):
    ply = tmp_path / "many.ply"
    ply.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                    b"property float z\nelement face 5000000\nproperty list uchar int vertex_indices\nend_header\n")
    with pytest.raises(MeshError, match="announces 3 vertices and 5,000,000 faces, more than the 1,000,000"):
        hulls.load_hull(ply)
    short = tmp_path / "short.ply"
    short.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                      b"property float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n"
                      + b"\0" * 20)
    with pytest.raises(MeshError, match=r"is truncated: its header announces at least \d+ bytes, the file has"):
        hulls.load_hull(short)
    notply = tmp_path / "x.ply"
    notply.write_bytes(b"PK\x03\x04 not a ply at all")
    with pytest.raises(MeshError, match="is not a PLY file: it does not start with the line 'ply'"):
        hulls.load_hull(notply)
    stl = tmp_path / "many.stl"
    count = MAX_FILE_PANELS + 1
    _sparse(stl, 84 + 50 * count, b"\0" * 80 + struct.pack("<I", count))
    with pytest.raises(MeshError, match="is a binary STL of 1,000,001 triangles, more than the 1,000,000"):
        hulls.load_hull(stl)
    glb = tmp_path / "x.glb"
    glb.write_bytes(b"glTF" + struct.pack("<II", 2, 10_000) + b"\0" * 100)
    with pytest.raises(MeshError, match="its header announces 10,000 bytes, the file has 112"):
        hulls.load_hull(glb)
    off = tmp_path / "x.off"
    off.write_bytes(b"OFF\n3 2000000 0\n0 0 0\n")
    with pytest.raises(MeshError, match="announces 2,000,000 faces"):
        hulls.load_hull(off)


def _l_prism_obj(path, comment: bytes, start: int = 0):
    """An L-shaped prism, 3 m^3, with its two L ends as single 6-gon faces (wound outward)."""
    L = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]
    L = L[start:] + L[:start]  # the first corner decides trimesh's fan
    v = [(x, y, 0.0) for x, y in L] + [(x, y, 1.0) for x, y in L]
    lines = [b"# " + comment + b"\n"] + [f"v {x} {y} {z}\n".encode() for x, y, z in v]
    lines.append(("f " + " ".join(str(i + 1) for i in reversed(range(6))) + "\n").encode())  # bottom, -z
    lines.append(("f " + " ".join(str(7 + i) for i in range(6)) + "\n").encode())  # top, +z
    for i in range(6):
        j = (i + 1) % 6
        lines.append(f"f {i + 1} {j + 1} {j + 7} {i + 7}\n".encode())
    path.write_bytes(b"".join(lines))
    return path


@pytest.mark.parametrize("start", range(6))
def test_a_non_convex_polygon_obj_is_triangulated_without_folds(start, tmp_path):
    hull = hulls.load_hull(_l_prism_obj(tmp_path / "l.obj", b"L prism", start))
    assert hull.n_panels == 2 * 4 + 6 * 2
    np.testing.assert_allclose(hull.volume, 3.0, rtol=1e-12)
    np.testing.assert_allclose(hull.area, 2 * 3.0 + 8.0, rtol=1e-12)  # a fold would count some area twice
    c, n = hull.centroids, hull.normals
    np.testing.assert_allclose(n[np.abs(c[:, 2]) < 1e-9], [[0, 0, -1]] * 4, atol=1e-12)
    np.testing.assert_allclose(n[np.abs(c[:, 2] - 1) < 1e-9], [[0, 0, 1]] * 4, atol=1e-12)


def test_latin1_bytes_in_obj_and_stl_comments_are_read(tmp_path):
    hull = hulls.load_hull(_l_prism_obj(tmp_path / "l.obj", "pi\xe8ce d'\xe9t\xe9 (Latin-1)".encode("latin-1")))
    np.testing.assert_allclose(hull.volume, 3.0, rtol=1e-12)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    text = trimesh.exchange.stl.export_stl_ascii(sphere).replace("solid", "solid caf\xe9", 1)
    stl = tmp_path / "s.stl"
    stl.write_bytes(text.encode("latin-1"))
    hull = hulls.load_hull(stl)
    assert hull.n_panels == 320
    np.testing.assert_allclose(hull.volume, sphere.volume, rtol=1e-6)  # ASCII STL keeps ~7 digits


def test_ear_clip_keeps_the_winding_and_covers_the_polygon():
    rng = np.random.default_rng(7)
    angles = np.sort(rng.uniform(0, 2 * np.pi, 24))
    radii = rng.uniform(0.3, 1.0, 24)  # a star-shaped, very non-convex polygon
    xy = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
    area = 0.5 * np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    points = np.column_stack([xy, np.zeros(24)]) @ R.T + [1.0, -2.0, 0.5]
    tris = ear_clip(points)
    assert tris.shape == (22, 3)
    p = points[tris]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normal = R[:, 2]
    assert np.all(cross @ normal > 0)  # every triangle wound as the polygon
    np.testing.assert_allclose(0.5 * (cross @ normal).sum(), area, rtol=1e-12)  # no overlap, no gap


def test_the_cli_refuses_the_big_file_in_one_line(tmp_path):
    """In a fresh interpreter, as a user runs it (benchmarks/bench_preflight.py times it)."""
    path = _sparse(tmp_path / "big.ply", 2 * 1024**3)
    done = subprocess.run([sys.executable, "-m", "pipelines.cli", "added-mass", str(path)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "400 MB" in done.stderr
