"""Mesh files in: COLLADA with its <unit>, scenes with node transforms, --units and --scale (hulls.formats, hulls.units)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh

import hulls
from hulls import MeshRepairWarning
from hulls.units import UnitsWarning, implausible_size_message
from kirchhoff.errors import InputError
from pipelines.cli import main

RHO = 1025.0


def _dae(nodes, unit_meter: float) -> str:
    """A COLLADA 1.4.1 document: ``nodes`` is a list of (vertices, faces, 4x4 matrix), one geometry each."""
    geometries, scene = [], []
    for k, (v, f, T) in enumerate(nodes):
        floats = " ".join(f"{x:.17g}" for x in np.asarray(v, float).ravel())
        prims = " ".join(str(i) for i in np.asarray(f, int).ravel())
        geometries.append(f"""
    <geometry id="g{k}" name="piece{k}"><mesh>
      <source id="g{k}-pos"><float_array id="g{k}-arr" count="{v.size}">{floats}</float_array>
        <technique_common><accessor source="#g{k}-arr" count="{len(v)}" stride="3">
          <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
        </accessor></technique_common></source>
      <vertices id="g{k}-vtx"><input semantic="POSITION" source="#g{k}-pos"/></vertices>
      <triangles count="{len(f)}"><input semantic="VERTEX" source="#g{k}-vtx" offset="0"/><p>{prims}</p></triangles>
    </mesh></geometry>""")
        matrix = " ".join(f"{x:.17g}" for x in np.asarray(T, float).ravel())
        scene.append(f'<node id="n{k}" name="part{k}"><matrix>{matrix}</matrix>'
                     f'<instance_geometry url="#g{k}"/></node>')
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="unit" meter="{unit_meter}"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries>{''.join(geometries)}</library_geometries>
  <library_visual_scenes><visual_scene id="scene">{''.join(scene)}</visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""


def _ico(subdivisions=2, radius=1.0):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRepairWarning)
        return fn(*args, **kwargs)


def test_collada_in_millimetres_is_read_in_metres(tmp_path):
    v, f = _ico(2, radius=300.0)  # 300 mm
    T = np.eye(4)
    T[:3, 3] = [1000.0, 0.0, 0.0]  # node moved by 1 m (in file units)
    path = tmp_path / "ball_mm.dae"
    path.write_text(_dae([(v, f, T)], unit_meter=0.001))
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)  # 0.6 m across: plausible, no unit warning
        hull = _quiet(hulls.load_hull, path)
    reference = _quiet(hulls.validate_hull, v * 1e-3, f)
    # pycollada parses <float_array> as float32: coordinates good to ~1e-7 relative
    assert hull.volume == pytest.approx(reference.volume, rel=1e-6)
    np.testing.assert_allclose(hull.volume_centroid, [1.0, 0.0, 0.0], atol=1e-6)
    # --units overrides the declaration (with a warning), --scale multiplies after it
    with pytest.warns(UnitsWarning, match=r"declares COLLADA <unit meter=0.001>; --units cm overrides it"):
        in_cm = _quiet(hulls.load_hull, path, units="cm", scale=0.5)
    assert in_cm.volume == pytest.approx(reference.volume * 5.0**3, rel=1e-6)


def test_collada_nodes_with_transforms_and_a_mirrored_node_are_parts(tmp_path):
    v, f = _ico(1, radius=0.2)
    R = trimesh.transformations.rotation_matrix(0.7, [0.0, 1.0, 0.0])
    R[:3, 3] = [0.0, 0.0, 1.0]
    M = np.diag([-1.0, 1.0, 1.0, 1.0])  # a mirrored instance (det < 0), as CAD exports a port/starboard pair
    M[:3, 3] = [-1.0, 0.0, 0.0]
    path = tmp_path / "frame.dae"
    path.write_text(_dae([(v, f, np.eye(4)), (v, f, R), (v, f, M)], unit_meter=1.0))
    hull = _quiet(hulls.load_hull, path)
    single = _quiet(hulls.validate_hull, v, f)
    assert hull.n_parts == 3
    assert len(set(hull.part_names)) == 3  # named after the scene's instances
    assert hull.volume == pytest.approx(3 * single.volume, rel=1e-6)
    centres = sorted(hull.part(i).volume_centroid.round(9).tolist() for i in range(3))
    np.testing.assert_allclose(centres, [[-1, 0, 0], [0, 0, 0], [0, 0, 1]], atol=1e-6)
    assert not any("flipped" in w for w in hull.warnings)  # the mirrored node keeps its outward faces
    assert any("mirrors its geometry" in w for w in hull.warnings)


def test_glb_scene_with_node_transforms(tmp_path):
    box = trimesh.creation.box(extents=[1.0, 0.5, 0.25])
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.2)
    scene = trimesh.Scene()
    scene.add_geometry(box, node_name="hull")
    T = trimesh.transformations.rotation_matrix(np.pi / 3, [0, 0, 1])
    T[:3, 3] = [0.0, 2.0, 0.0]
    scene.add_geometry(ball, node_name="float", transform=T)
    path = tmp_path / "vehicle.glb"
    scene.export(path)
    hull = _quiet(hulls.load_hull, path)
    assert hull.n_parts == 2 and set(hull.part_names) == {"hull", "float"}
    assert hull.volume == pytest.approx(box.volume + ball.volume, rel=1e-6)  # GLB stores float32
    k = hull.part_names.index("float")
    np.testing.assert_allclose(hull.part(k).volume_centroid, [0.0, 2.0, 0.0], atol=1e-6)


def test_implausible_size_names_the_likely_unit(tmp_path, capsys):
    v, f = _ico(2, radius=1000.0)  # a 2 m sphere written in mm, read as metres
    path = tmp_path / "big.ply"
    path.write_bytes(trimesh.Trimesh(v, f, process=False).export(file_type="ply"))
    with pytest.warns(UnitsWarning, match=r"2000 m across \(unit: none declared\), implausibly large.*"
                                          r"probably in mm \(2 m across\); pass --units mm"):
        _quiet(hulls.load_hull, path)
    assert "probably in m " in implausible_size_message(0.002, 0.001, "--units mm") + " "
    assert implausible_size_message(2.0, 1.0, "read as metres") is None
    # via the CLI: the same hint, and --units mm then gives the 1 m-radius sphere, messages in m
    with pytest.warns(UnitsWarning, match="pass --units mm"):
        assert main(["added-mass", str(path), "--symmetry", "none"]) == 0
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)
        assert main(["added-mass", str(path), "--units", "mm", "--symmetry", "none"]) == 0
    out = capsys.readouterr().out
    volume = float(out.split("volume ")[1].split(" m^3")[0])
    assert volume == pytest.approx(_quiet(hulls.validate_hull, v / 1000, f).volume, rel=1e-5)  # 6 digits printed


def test_units_and_scale_refused_for_a_generated_hull(capsys):
    assert main(["added-mass", "--hull", "sphere", "--units", "mm"]) == 2
    assert "--units applies to a mesh file" in capsys.readouterr().err


# ------------------------------------------------------------------ COLLADA <up_axis>
#: The COLLADA 1.4.1 axes table (right, up, in): X_UP (-y, +x, +z), Y_UP (+x, +y, +z), Z_UP (+x, +z, -y).
#: Body = R @ file, R the rotation taking the file's right/up/in onto Z_UP's, written out here by hand.
_TO_Z_UP = {
    "Z_UP": np.eye(3),
    "Y_UP": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # (x, y, z) -> (x, -z, y)
    "X_UP": np.array([[0, -1.0, 0], [0, 0, -1], [1, 0, 0]]),  # (x, y, z) -> (-y, -z, x)
}


def _box_dae(tmp_path, up_axis, name):
    """A 4 x 2 x 1 box (file units mm) whose node moves it by (1000, 2000, 3000) mm, with ``up_axis`` (None: no tag)."""
    box = trimesh.creation.box(extents=[4000.0, 2000.0, 1000.0])
    T = np.eye(4)
    T[:3, 3] = [1000.0, 2000.0, 3000.0]
    text = _dae([(np.asarray(box.vertices), np.asarray(box.faces), T)], unit_meter=0.001)
    tag = "" if up_axis is None else f"<up_axis>{up_axis}</up_axis>"
    path = tmp_path / f"{name}.dae"
    path.write_text(text.replace("<up_axis>Z_UP</up_axis>", tag))
    return path, (np.asarray(box.vertices) + T[:3, 3]) * 1e-3


def _sorted_rows(a):
    a = np.asarray(a, float).round(9)
    return a[np.lexsort(a.T[::-1])]


@pytest.mark.parametrize("up_axis", ["Z_UP", "Y_UP", "X_UP", None])
def test_collada_up_axis_is_reported_and_the_coordinates_kept_as_gazebo_reads_them(tmp_path, up_axis):
    path, file_vertices = _box_dae(tmp_path, up_axis, f"box_{up_axis}")
    hull = _quiet(hulls.load_hull, path)
    # every vertex where the file puts it (the unit applied), whatever the declaration
    np.testing.assert_allclose(_sorted_rows(hull.vertices), _sorted_rows(file_vertices), atol=1e-9)
    np.testing.assert_allclose(hull.volume_centroid, [1.0, 2.0, 3.0], atol=1e-9)
    assert hull.volume == pytest.approx(8.0, rel=1e-12)
    notes = [w for w in hull.warnings if w.startswith("COLLADA up_axis")]
    if up_axis in ("Z_UP", None):
        assert notes == []
    else:
        flag = f"--up-axis {up_axis[0].lower()}"
        assert notes and notes[0].startswith(f"COLLADA up_axis {up_axis} declared: coordinates kept as stored (z up)")
        assert f"pass {flag}" in notes[0]
        # the option the note names applies the declaration: the COLLADA axes table, det +1
        turned = _quiet(hulls.load_hull, path, up_axis=up_axis[0].lower())
        R = _TO_Z_UP[up_axis]
        np.testing.assert_allclose(_sorted_rows(turned.vertices), _sorted_rows(file_vertices @ R.T), atol=1e-9)
        assert turned.volume == pytest.approx(8.0, rel=1e-12)
        assert not any("flipped" in w or "re-wound" in w for w in turned.warnings)
        axes = {"Y_UP": "(x, -z, y)", "X_UP": "(-y, -z, x)"}[up_axis]
        assert any(w.startswith(f"{flag}: rotated to z up, (x, y, z) -> {axes}") for w in turned.warnings)


def test_collada_up_axis_in_the_report_and_the_tensor_rotates_with_it(tmp_path, capsys):
    """The Y_UP file read with --up-axis y: its tensor about the origin is Q JJ Q^T of the Z_UP file's,
    Q = diag(R, R): the same panels turned, so equal to round-off; the report says which rotation was applied."""
    import json

    tensors = {}
    for up_axis in ("Z_UP", "Y_UP"):
        path, _ = _box_dae(tmp_path, up_axis, f"box_{up_axis}")
        out = tmp_path / f"{up_axis}.json"
        extra = ["--up-axis", "y"] if up_axis == "Y_UP" else []
        assert _quiet(main, ["added-mass", str(path), "--tol", "none", "--symmetry", "none", "--json", str(out),
                             *extra]) == 0
        text = capsys.readouterr().out
        tensors[up_axis] = np.array(json.loads(out.read_text())["matrix"])
        line = [t for t in text.splitlines() if "--up-axis y" in t]
        if up_axis == "Y_UP":
            assert line and line[0].startswith("read        --up-axis y: rotated to z up, (x, y, z) -> (x, -z, y)")
        else:
            assert line == []
    R = _TO_Z_UP["Y_UP"]
    Q = np.kron(np.eye(2), R)
    scale = np.abs(tensors["Z_UP"]).max()
    np.testing.assert_allclose(tensors["Y_UP"], Q @ tensors["Z_UP"] @ Q.T, atol=1e-9 * scale)
    assert not np.allclose(tensors["Y_UP"], tensors["Z_UP"], atol=1e-3 * scale)  # the rotation matters here


def test_collada_unknown_up_axis_is_refused(tmp_path):
    path, _ = _box_dae(tmp_path, "z_up", "bad_axis")
    with pytest.raises(hulls.MeshError, match=r"<asset><up_axis> is 'z_up'; COLLADA allows X_UP, Y_UP or Z_UP"):
        _quiet(hulls.load_hull, path)


def test_up_axis_option_overrides_the_file(tmp_path, capsys):
    # --up-axis z keeps a Y_UP file's coordinates as they are (as Gazebo draws them), and says so
    path, file_vertices = _box_dae(tmp_path, "Y_UP", "box_y")
    hull = _quiet(hulls.load_hull, path, up_axis="z")
    np.testing.assert_allclose(_sorted_rows(hull.vertices), _sorted_rows(file_vertices), atol=1e-9)
    assert "COLLADA up_axis Y_UP, overridden by --up-axis z: not rotated" in hull.warnings
    # any format: an STL written y up, read with --up-axis y, lands where the Y_UP COLLADA file does
    stl = tmp_path / "box_y.stl"
    trimesh.Trimesh(file_vertices, trimesh.creation.box().faces, process=False).export(stl)
    from_stl = _quiet(hulls.load_hull, stl, up_axis="y")
    np.testing.assert_allclose(_sorted_rows(from_stl.vertices), _sorted_rows(file_vertices @ _TO_Z_UP["Y_UP"].T),
                               atol=1e-6)  # STL: float32
    assert any(w.startswith("--up-axis y: rotated to z up, (x, y, z) -> (x, -z, y)") for w in from_stl.warnings)
    with pytest.raises(InputError, match=r"up axis must be x, y or z .*got 'up'"):
        hulls.load_hull(stl, up_axis="up")
    assert main(["added-mass", "--hull", "sphere", "--up-axis", "y"]) == 2
    assert "--up-axis applies to a mesh file; a generated hull is built in kbem's z-up body axes" in capsys.readouterr().err
