"""Variants TOML files: grids, zips, mesh globs, errors that name field and line, keys."""

import textwrap

import numpy as np
import pytest

import pipelines.variants as variants_module
from pipelines.variants import SolverSettings, Variant, VariantsError, load_variants, parse_variants, variant_key


def _write(tmp_path, text, name="v.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_grid_is_the_cartesian_product_in_file_order(tmp_path):
    path = _write(tmp_path, """
        rho = 1000.0
        point = [0.1, 0.0, -0.2]

        [solver]
        method = "auto"
        panels = 300

        [generator]
        name = "spheroid"

        [generator.params]
        a = [1.0, 1.5, 2.0]
        b = [0.25, 0.5]
    """)
    vs = load_variants(path)
    assert [v.id for v in vs] == [f"spheroid-{i:03d}" for i in range(6)]
    assert [v.params for v in vs] == [
        {"a": a, "b": b, "panels": 300} for a in (1.0, 1.5, 2.0) for b in (0.25, 0.5)
    ]
    assert all(v.generator == "spheroid" and v.mesh_path is None for v in vs)
    assert vs[0].solver == SolverSettings(method="auto", rho=1000.0, point=(0.1, 0.0, -0.2))
    assert vs[0].source == "generator:spheroid"


def test_zip_pairs_equal_length_lists_and_vector_params_are_values(tmp_path):
    path = _write(tmp_path, """
        [solver]
        rho = 1025.0
        point = "centroid"

        [generator]
        name = "ellipsoid"
        mode = "zip"

        [generator.params]
        axes = [[2.0, 1.0, 0.5], [3.0, 1.0, 0.5]]
        panels = [200, 300]
    """)
    vs = load_variants(path)
    assert [v.params for v in vs] == [{"axes": [2.0, 1.0, 0.5], "panels": 200}, {"axes": [3.0, 1.0, 0.5], "panels": 300}]
    assert vs[1].solver.point == "centroid"
    # A flat list for a vector parameter is one value, not a sweep.
    one = parse_variants('[generator]\nname = "ellipsoid"\n[generator.params]\naxes = [2.0, 1.0, 0.5]\n', tmp_path / "x.toml")
    assert [v.params for v in one] == [{"axes": [2.0, 1.0, 0.5]}]


def test_zip_of_unequal_lists_names_the_lengths_and_the_line(tmp_path):
    path = _write(tmp_path, """\
        [generator]
        name = "spheroid"
        mode = "zip"
        [generator.params]
        a = [1.0, 2.0, 3.0]
        b = [0.5, 0.6]
    """)
    with pytest.raises(VariantsError) as info:
        load_variants(path)
    assert str(info.value) == (
        f"{path}:5: field 'generator.params.a': mode = \"zip\" needs equal-length lists; got lengths a=3, b=2. "
        "Make them equal or use mode = \"grid\"."
    )
    assert (info.value.field, info.value.line) == ("generator.params.a", 5)


@pytest.mark.parametrize(
    "text, line, message",
    [
        ('[generator]\nname = "spheroid"\n[generator.params]\na = [1.0,\n', 4, "not valid TOML"),
        ('colour = "red"\n[generator]\nname = "sphere"\n', 1, "field 'colour': unknown key in the top level; allowed: rho, point, solver, generator, meshes."),
        ('[generator]\nname = "blimp"\n', 2, "unknown generator 'blimp'; available: "),
        ('[generator]\nname = "sphere"\n\n[generator.params]\nradius = 1.0\nlength = 2.0\n', 6,
         "field 'generator.params.length': generator 'sphere' takes no parameter 'length'; its parameters: radius, panels."),
        ('rho = -5\n[generator]\nname = "sphere"\n', 1, "rho must be a positive finite density in kg/m^3"),
        ('[solver]\npoint = [1, 2]\n[generator]\nname = "sphere"\n', 2, "field 'solver.point': point must be \"centroid\" or three finite numbers"),
        ('[solver]\n\nmethod = "fmm"\n[generator]\nname = "sphere"\n', 3, "field 'solver.method': solver method must be one of 'auto', 'direct', 'gmres'"),
        ('[generator]\nname = "sphere"\nmode = "random"\n', 3, "must be \"grid\" (cartesian product) or \"zip\""),
        ('[generator]\nname = "sphere"\n[generator.params]\nradius = []\n', 4, "is an empty list"),
        ('rho = 1.0\n[solver]\nrho = 2.0\n[generator]\nname = "sphere"\n', 3, "given both at the top level and in [solver]"),
        ('[solver]\npanels = 100\n[generator]\nname = "sphere"\n[generator.params]\npanels = 200\n', 2, "also given in [generator.params]"),
        ('[generator]\nname = "sphere"\nname = "ellipsoid"\n', 3, "not valid TOML"),
    ],
)
def test_errors_name_the_field_and_line(tmp_path, text, line, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(VariantsError) as info:
        load_variants(path)
    assert str(info.value).startswith(f"{path}:{line}: ")
    assert message in str(info.value)
    assert info.value.line == line


def test_no_source_is_an_error_without_a_line(tmp_path):
    path = _write(tmp_path, '[solver]\nmethod = "auto"\n')
    with pytest.raises(VariantsError) as info:
        load_variants(path)
    assert str(info.value) == (
        f"{path}: field '(top level)': give exactly one source of hulls: a [generator] table (name, params) "
        "or a [meshes] table (glob, files); found neither."
    )
    with pytest.raises(VariantsError, match="found both"):
        parse_variants('[generator]\nname = "sphere"\n[meshes]\nglob = "*.stl"\n', path)
    with pytest.raises(VariantsError, match="variants file not found"):
        load_variants(tmp_path / "missing.toml")


@pytest.mark.filterwarnings("ignore::hulls.mesh.MeshRepairWarning")
def test_meshes_glob_and_files_relative_to_the_toml_folder(tmp_path):
    from hulls.generators import generate

    (tmp_path / "hulls").mkdir()
    for name in ("b.stl", "a.stl"):
        generate("sphere", radius=1.0, panels=200).export(tmp_path / "hulls" / name)
    (tmp_path / "extra.stl").write_bytes((tmp_path / "hulls" / "a.stl").read_bytes())
    sub = tmp_path / "cfg"
    sub.mkdir()
    path = _write(sub, """
        point = "centroid"
        [meshes]
        glob = "../hulls/*.stl"
        files = ["../extra.stl", "../hulls/a.stl"]
    """)
    vs = load_variants(path)
    assert [v.id for v in vs] == ["../hulls/a.stl", "../hulls/b.stl", "../extra.stl"]  # a.stl once
    assert [v.mesh_path for v in vs] == [str((tmp_path / p).resolve()) for p in ("hulls/a.stl", "hulls/b.stl", "extra.stl")]
    assert all(v.params == {} and v.generator is None for v in vs)
    with pytest.raises(VariantsError, match=r":4: field 'meshes.files': file 'nope.stl' not found"):
        parse_variants('[meshes]\nglob = "../hulls/*.stl"\n\nfiles = ["nope.stl"]\n', path)
    with pytest.raises(VariantsError, match=r":2: field 'meshes.glob': pattern '\*.obj' matches no file"):
        parse_variants('[meshes]\nglob = "*.obj"\n', path)
    with pytest.raises(VariantsError, match="only applies to a \\[generator\\]"):
        parse_variants('[solver]\npanels = 10\n[meshes]\nglob = "../hulls/*.stl"\n', path)


@pytest.mark.filterwarnings("ignore::hulls.mesh.MeshRepairWarning")
def test_key_depends_on_mesh_content_and_settings_not_on_source(tmp_path, monkeypatch):
    hull = Variant(id="g", generator="sphere", params={"radius": 0.5, "panels": 200}).build()
    hull.export(tmp_path / "s.stl")
    (tmp_path / "copy.stl").write_bytes((tmp_path / "s.stl").read_bytes())
    a = Variant(id="a", mesh_path=str(tmp_path / "s.stl")).build()
    b = Variant(id="b", mesh_path=str(tmp_path / "copy.stl")).build()
    s = SolverSettings()
    k = variant_key(hull.vertices, hull.faces, s)
    assert len(k) == 64 and int(k, 16) >= 0
    # Two files, one mesh: one key. The key is of the arrays, not of the source.
    assert variant_key(a.vertices, a.faces, s) == variant_key(b.vertices, b.faces, s)
    assert variant_key(hull.vertices.copy(order="F"), hull.faces.astype(np.int32), s) == k
    # Any change of mesh bytes, rho, point, method or schema changes the key.
    moved = hull.vertices.copy()
    moved[0, 0] = np.nextafter(moved[0, 0], 2.0)
    others = {
        variant_key(moved, hull.faces, s),
        variant_key(hull.vertices, hull.faces[:, [0, 2, 1]], s),
        variant_key(hull.vertices, hull.faces, SolverSettings(rho=1000.0)),
        variant_key(hull.vertices, hull.faces, SolverSettings(point="centroid")),
        variant_key(hull.vertices, hull.faces, SolverSettings(point=(0.0, 0.0, 1e-9))),
        variant_key(hull.vertices, hull.faces, SolverSettings(method="direct")),
    }
    monkeypatch.setattr(variants_module, "SCHEMA_VERSION", 2)
    others.add(variant_key(hull.vertices, hull.faces, s))
    assert len(others) == 7 and k not in others
    # Identical settings written differently (int rho, tuple point) give the same key.
    monkeypatch.setattr(variants_module, "SCHEMA_VERSION", 1)
    assert variant_key(hull.vertices, hull.faces, SolverSettings(rho=1025, point=[0, 0, 0])) == k


def test_variant_needs_exactly_one_source():
    with pytest.raises(VariantsError, match="exactly one source"):
        Variant(id="x")
    with pytest.raises(VariantsError, match="exactly one source"):
        Variant(id="x", generator="sphere", mesh_path="a.stl")
    with pytest.raises(VariantsError, match="params only apply to generators"):
        Variant(id="x", mesh_path="a.stl", params={"radius": 1.0})


def test_the_example_sweep_parses():
    from pathlib import Path

    vs = load_variants(Path(__file__).parent.parent / "examples" / "remus_sweep.toml")
    assert [(v.params["diameter"], v.params["theta_deg"]) for v in vs] == [
        (d, t) for d in (0.17, 0.191, 0.21) for t in (20.0, 25.0)
    ]
    assert all(v.generator == "myring" and v.params["panels"] == 1200 and v.params["nose_length"] == 0.191 for v in vs)
    assert vs[0].solver == SolverSettings(method="auto", rho=1025.0, point="centroid")
