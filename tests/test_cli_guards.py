"""The command line's guards: no output may overwrite an input, file modes, the error classes main() catches,
negative numbers as option values.

Every refusal is one ``kbem: error:`` line, exit 2, and the user's files are left byte for byte as they were.
"""

import errno
import os
import stat

import numpy as np
import pytest
import trimesh

from pipelines.cli import main
from pipelines.io import write_atomic


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if not line.startswith("kbem: warning:")]
    assert len(lines) == 1 and lines[0].startswith("kbem: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def sphere_obj(tmp_path):
    path = tmp_path / "hull.obj"
    trimesh.creation.icosphere(subdivisions=1, radius=0.5).export(path)
    return path


@pytest.mark.parametrize("option", ["--json", "--npz", "--rrd"])
def test_added_mass_refuses_to_overwrite_its_mesh(option, sphere_obj, capsys):
    before = sphere_obj.read_bytes()
    code, out, err = run(["added-mass", sphere_obj, option, sphere_obj], capsys)
    line = one_error_line(err)
    assert code == 2 and f"it is an input of this run ({sphere_obj})" in line and "another file name" in line
    assert sphere_obj.read_bytes() == before
    assert "fluid added-mass tensor" not in out  # refused before the solve


def test_added_mass_export_refuses_to_overwrite_its_mesh(sphere_obj, capsys):
    before = sphere_obj.read_bytes()
    code, _, err = run(["added-mass", sphere_obj, "--export", "gazebo", "--export-out", sphere_obj], capsys)
    assert code == 2 and f"it is an input of this run ({sphere_obj})" in one_error_line(err)
    assert sphere_obj.read_bytes() == before


def test_added_mass_refuses_the_mesh_through_a_link(sphere_obj, tmp_path, capsys):
    link = tmp_path / "alias.json"
    os.symlink(sphere_obj, link)
    before = sphere_obj.read_bytes()
    code, _, err = run(["added-mass", sphere_obj, "--json", link], capsys)
    assert code == 2 and "input of this run" in one_error_line(err)
    assert sphere_obj.read_bytes() == before


@pytest.fixture
def solved_npz(tmp_path, sphere_obj, capsys):
    path = tmp_path / "sol.npz"
    code, _, err = run(["added-mass", sphere_obj, "--npz", path, "--tol", "none"], capsys)  # any result will do
    assert code == 0, err
    return path


@pytest.mark.parametrize("option", ["--rrd", "--png"])
def test_view_refuses_to_overwrite_its_result(option, solved_npz, capsys):
    before = solved_npz.read_bytes()
    code, _, err = run(["view", solved_npz, option, solved_npz], capsys)
    assert code == 2 and f"it is an input of this run ({solved_npz})" in one_error_line(err)
    assert solved_npz.read_bytes() == before


def test_batch_store_must_not_be_the_variants_file_or_a_mesh(tmp_path, sphere_obj, capsys):
    variants = tmp_path / "v.toml"
    variants.write_text(f'[meshes]\nfiles = ["{sphere_obj.name}"]\n')
    before = {p: p.read_bytes() for p in (variants, sphere_obj)}
    for store in (variants, sphere_obj):
        code, _, err = run(["batch", variants, "--store", store, "--no-progress"], capsys)
        line = one_error_line(err)
        assert code == 2 and "an input of this batch" in line and "another file name" in line
    assert {p: p.read_bytes() for p in before} == before
    assert not list(tmp_path.glob("*-wal")) and not list(tmp_path.glob("*-shm"))


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_new_output_files_get_0666_minus_the_umask(umask, tmp_path):
    old = os.umask(umask)
    try:
        path = write_atomic(tmp_path / "out.json", "{}\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_a_replaced_output_keeps_its_mode(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old")
    os.chmod(path, 0o640)
    write_atomic(path, "new")
    assert path.read_text() == "new" and stat.S_IMODE(path.stat().st_mode) == 0o640


def test_negative_point_without_equals_sign(capsys):
    code, out, err = run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200",
                          "--point", "-0.5,0,0"], capsys)
    assert code == 0, err
    assert "point       (-0.5, 0, 0) m" in out


def _command_raising(exc):
    def func(args):
        raise exc
    return func


def _run_with(monkeypatch, capsys, exc):
    """main() with the added-mass command replaced by one that raises ``exc``."""
    import pipelines.cmd_added_mass as cmd

    monkeypatch.setattr(cmd, "run", _command_raising(exc))
    return run(["added-mass", "--hull", "sphere"], capsys)


def test_an_internal_error_is_a_bug_report_with_its_traceback(monkeypatch, capsys):
    code, _, err = _run_with(monkeypatch, capsys, ValueError("operands could not be broadcast together"))
    assert code == 1
    assert "Traceback" in err and "operands could not be broadcast" in err
    assert "this is a bug in kirchhoff-bem" in err and "please report it" in err
    assert "kbem: error:" not in err


@pytest.mark.parametrize("code_, words", [
    (errno.EACCES, ["permission denied: /data/out.json", "Choose another path"]),
    (errno.ENOSPC, ["no space left", "/data/out.json", "Free some space or write to another disk"]),
    (errno.EROFS, ["read-only file system: /data/out.json", "another folder"]),
])
def test_os_errors_name_the_path_and_the_fix(code_, words, monkeypatch, capsys):
    code, _, err = _run_with(monkeypatch, capsys, OSError(code_, os.strerror(code_), "/data/out.json"))
    line = one_error_line(err)
    assert code == 2
    for w in words:
        assert w in line


def test_project_errors_are_one_line(monkeypatch, capsys):
    from kirchhoff.errors import InputError

    code, _, err = _run_with(monkeypatch, capsys, InputError("--rho must be positive; got -5."))
    assert code == 2 and one_error_line(err) == "kbem: error: --rho must be positive; got -5."


def test_every_project_error_class_is_a_kbem_error():
    """The CLI reports exactly the KbemErrors as user errors: every error class the project defines is one."""
    import importlib
    import pkgutil

    from kirchhoff.errors import KbemError

    classes = []
    for package in ("kirchhoff", "hulls", "bem", "pipelines"):
        pkg = importlib.import_module(package)
        for info in pkgutil.iter_modules(pkg.__path__):
            module = importlib.import_module(f"{package}.{info.name}")
            classes += [c for c in vars(module).values()
                        if isinstance(c, type) and issubclass(c, Exception) and not issubclass(c, Warning)
                        and c.__module__ == module.__name__
                        and not c.__name__.startswith("_")]
    assert classes
    bad = [c.__qualname__ for c in classes if not issubclass(c, KbemError)]
    assert not bad, f"error classes that are not KbemError: {bad}"
    assert all(issubclass(c, (ValueError, RuntimeError, TypeError)) for c in classes if c is not KbemError)
    assert np.unique([c.__qualname__ for c in classes]).size > 20


def _crafted_npz(path, shapes):
    """An NPZ whose .npy members announce ``shapes`` (name -> shape) but hold only a few bytes each."""
    import io
    import zipfile

    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, shape in shapes.items():
            buf = io.BytesIO()
            dtype = "<i8" if name == "faces" else "<f8"
            np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
            z.writestr(f"{name}.npy", buf.getvalue() + b"\0" * 64)
    return path


@pytest.mark.parametrize("shapes, words", [
    ({"vertices": (42, 3), "faces": (80, 3), "potentials": (300_000_000, 6)},
     "array 'potentials' has shape (300000000, 6) (14.4 GB), more than the 544 values a solved hull of 80 panels"),
    ({"vertices": (42, 3), "faces": (2_000_000_000, 3), "potentials": (80, 6)},
     "array 'faces' has shape (2000000000, 3) (48 GB), more than the 3,000,000 values of at most 1,000,000"),
    ({"times": (21,), "poses": (21, 4, 4), "Omega": (21, 6), "energy": (21,), "q": (10**9, 4)},
     "array 'q' has shape (1000000000, 4) (32 GB), more than the 4,096 values a simulation of 21 samples"),
])
def test_view_checks_the_shapes_of_an_npz_before_reading_it(shapes, words, tmp_path, monkeypatch, capsys):
    path = _crafted_npz(tmp_path / "crafted.npz", shapes)

    def no_load(*args, **kwargs):
        raise AssertionError("np.load was called")

    monkeypatch.setattr(np, "load", no_load)
    code, _, err = run(["view", path, "--png", tmp_path / "out.png"], capsys)
    assert code == 2 and words in one_error_line(err)
    assert not (tmp_path / "out.png").exists()


def test_a_200_mm_sphere_written_in_mm_gets_a_unit_hint(tmp_path, capsys):
    import re
    import warnings

    from hulls.units import UnitsWarning

    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=100.0).export(path)  # 200 mm across, in mm
    with pytest.warns(UnitsWarning, match=re.escape(
            "the mesh is 200 m across (unit: none declared), larger than most vehicles (0.2-20 m): if its "
            "coordinates are in mm, pass --units mm (0.2 m across)")):
        assert run(["added-mass", path, "--symmetry", "none"], capsys)[0] == 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, out, _ = run(["added-mass", path, "--symmetry", "none", "--units", "mm", "--tol", "none"], capsys)
    assert code == 0 and not [w for w in caught if issubclass(w.category, UnitsWarning)]
    # read in mm: the 0.1 m sphere's M = rho V / 2 (320 flat panels, one plain solve: within 3 %), not 1e9 times it
    m11 = float(out.split("\n  u ")[1].split()[3])
    np.testing.assert_allclose(m11, 1025.0 * 4.0 / 3.0 * np.pi * 0.1**3 / 2.0, rtol=0.03)


def test_a_full_disk_while_writing_an_output_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch, capsys):
    """The disk fills up in the middle of writing the NPZ: one error line naming the file, the old file as it
    was, no temporary file left."""
    out = tmp_path / "sol.npz"
    out.write_bytes(b"the previous result")
    real = np.savez_compressed

    def full_disk(file, **arrays):
        with open(file, "wb") as f:
            f.write(b"PK\x03\x04 half an archive")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(np, "savez_compressed", full_disk)
    code, _, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--npz", out], capsys)
    monkeypatch.setattr(np, "savez_compressed", real)
    line = one_error_line(err)
    assert code == 2 and f"Cannot write {out}: the disk is full (or over quota). Free some space" in line
    assert out.read_bytes() == b"the previous result"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sol.npz"]
