"""What a new user walking through README.md ran into (QA round 3): each test reproduces one problem.

- `added_mass(hull, max_memory=2e9)` (the README: "`max_memory=` (bytes)") was refused with
  "max_memory must be a positive number of bytes, got 2000000000.0": a float of bytes is bytes.
- `--max-panels 600` on the 2008-panel default sphere (or 100 on a 320-panel file) was raised to the mesh's
  panels without a word, and the report said "above max_panels 2008"; with `--tol none` or `--extrapolate`
  the option was ignored.
- `kbem export SCENARIO --to fmu` on either shipped vehicle (their fluid is on [[bodies]]) ended with "the
  scenario has no [hull.fluid] tensor to export; add one." without saying what such a table holds.
- `kbem added-mass two.stl --bodies separate` warned that the file's parts were "solved as one rigid vehicle",
  then solved them as two bodies moving independently.
- README's worked example (`--extrapolate`) showed the hull line of the plain 5008-panel mesh, not of the
  4992-panel fine mesh it says it extrapolated from, and left out the geometry line kbem prints.
- `kbem export R --to gazebo --length 2` (or `--to wamit --link-name hull`) exported and ignored the option of
  another target; `kbem added-mass ... --export-length 3` (any --export-* without --export) solved and ignored it.
- `kbem added-mass ... --motion 0,0,0,0,0,0 --rrd R --json J` solved, wrote J, then stopped with exit 2 and a
  numpy repr in the message: a motion at rest is now refused with the other option checks.
- README's command table said `--up-axis` defaults to COLLADA's `<up_axis>`, rotated to z up; the coordinates
  are kept as stored and a Y_UP tag only reported (as the help and the section on real meshes say).
- A scenario's `mesh = "hull.stl"` in millimetres or with a small hole was told to "pass --units mm" or "Run
  again with --repair", options kbem simulate does not have; the table now takes `units` and `repair`.
- `--geometry smooth` (or flat) with `--tol none` or `--extrapolate` was ignored without a word.
- `kbem export` of a scenario whose [hull.fluid] is a sweep table wrote its last (seabed) tensor into a file that
  called it the tensor of "a body in an unbounded ideal fluid".
- `kbem export` of a --sweep JSON said only "no 'matrix'", of a --bodies separate JSON "order ...; expected the
  seed order": neither said what the file is or what to export instead.
- `--param a=1 --param a=2` (or `--panels 300 --param panels=200`) took one of the two values without a word.
- `--image-tol` without --boundary (even `--image-tol 0`) was taken and did nothing.
- `kbem simulate SWEEP.toml --integrator dop853` ran rk4 without a word (the file's integrator = "dop853" is
  refused for a sweep table; the command-line override went round that check).
- `kbem results S --format csv --full` (or json) was taken and --full ignored.
"""

import numpy as np
import pytest

from pipelines.cli import main
from user_paths import run, two_spheres_file


def test_max_memory_given_as_a_float_of_bytes_is_a_budget():
    from bem import added_mass
    from bem.errors import BemInputError
    from hulls import generators

    hull = generators.sphere(1.0, 200)
    result = added_mass(hull, symmetry=None, max_memory=2e9)
    assert "budget max_memory 2 GB" in result.diagnostics.method_reason
    same = added_mass(hull, symmetry=None, max_memory=2_000_000_000)
    assert np.array_equal(result.tensor.matrix, same.tensor.matrix)
    for bad in (0, -1.0, float("nan"), float("inf"), "2G", True):
        with pytest.raises(BemInputError, match="max_memory must be a positive number of bytes"):
            added_mass(hull, symmetry=None, max_memory=bad)


def test_batch_takes_max_memory_as_a_float_of_bytes(tmp_path):
    from pipelines.batch import BatchError, run_batch

    assert run_batch([], tmp_path / "s.sqlite", max_memory=2e9, progress=False).total == 0
    with pytest.raises(BatchError, match="max_memory must be a positive number of bytes"):
        run_batch([], tmp_path / "s.sqlite", max_memory=float("nan"))


@pytest.mark.parametrize("source", [["--hull", "sphere"], ["MESH"]])
def test_max_panels_below_the_mesh_is_refused_not_silently_raised(tmp_path, capsys, source):
    """`--max-panels 600` on the 2008-panel default sphere solved 2008 panels and said "the next level would
    have 8032 panels, above max_panels 2008": the cap the user gave was raised to the mesh without a word."""
    import trimesh

    mesh = tmp_path / "ico.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=0.5).export(mesh)  # 320 panels
    argv = ["added-mass"] + [mesh if a == "MESH" else a for a in source]
    cap = 600 if source[0] == "--hull" else 100
    code, out, err = run(argv + ["--max-panels", cap, "--json", tmp_path / "r.json"], capsys)
    assert code == 2 and out == ""
    assert f"kbem: error: --max-panels {cap} is below the" in err and "--tol none" in err
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("mode", [["--tol", "none"], ["--extrapolate"]])
def test_max_panels_without_the_ladder_is_refused(capsys, mode):
    """`--tol none --max-panels 5` (or with --extrapolate) ran and ignored the cap."""
    code, out, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--max-panels", 5] + mode, capsys)
    assert code == 2 and "--max-panels caps the levels of the --tol ladder" in err


def test_exporting_a_scenario_without_a_hull_tensor_says_how_to_add_one(tmp_path, capsys):
    """`kbem export examples/bem_screw_vehicle.toml --to fmu` (the README's FMU target takes a scenario; both
    shipped vehicles carry their fluid on [[bodies]]) ended with "...no [hull.fluid] tensor to export; add one."
    without saying what a [hull.fluid] table holds."""
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "bem_screw_vehicle.toml"
    code, out, err = run(["export", example, "--to", "fmu", "--out", tmp_path / "v.fmu"], capsys)
    assert code == 2 and not (tmp_path / "v.fmu").exists()
    assert "[[bodies]] are those bodies', not the hull's" in err
    assert 'json = "hull.json"' in err and "kbem added-mass --json" in err
    bare = tmp_path / "bare.toml"
    bare.write_text('[vehicle]\nname = "bare"\n[hull.rigid]\nmass = 10.0\ncenter_of_mass = [0.0, 0.0, 0.0]\n'
                    'inertia = [1.0, 1.0, 1.0]\n[simulation]\nduration = 1.0\ndt = 0.01\n')
    code, out, err = run(["export", bare, "--to", "gazebo"], capsys)
    assert code == 2 and out == "" and "[[bodies]]" not in err and "add a [hull.fluid] table with one of" in err


def test_bodies_separate_on_one_file_does_not_say_its_parts_are_one_rigid_vehicle(tmp_path, capsys):
    """`kbem added-mass two.stl --bodies separate` warned "solved as one rigid vehicle of 2 separate closed
    parts" and then solved the 2 parts as 2 bodies moving independently."""
    import json
    import warnings


    mesh = two_spheres_file(tmp_path / "two.stl")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, out, err = run(["added-mass", mesh, "--bodies", "separate", "--tol", "none",
                              "--json", tmp_path / "pair.json"], capsys)
    assert code == 0 and "2 bodies moving independently" in out
    said = err + out + " ".join(str(w.message) for w in caught) + (tmp_path / "pair.json").read_text()
    assert "one rigid vehicle" not in said
    assert len(json.loads((tmp_path / "pair.json").read_text())["bodies"]) == 2
    # as one rigid body the note is right, and still given
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, out, err = run(["added-mass", mesh, "--tol", "none"], capsys)
    assert code == 0 and "one rigid vehicle of 2 separate closed parts" in err + " ".join(
        str(w.message) for w in caught)


def test_readme_worked_example_names_the_mesh_extrapolate_solves():
    """The README's worked example (`--panels 5000 --extrapolate`) printed the hull line of the plain 5008-panel
    mesh ("ellipsoid_3x1x0.5: 5008 panels, volume 6.2542 m^3") beside "extrapolated from 4992 and 1248 panels";
    kbem prints the fine mesh it solved, a refinement of the 1248-panel one, and a geometry line for it."""
    import re
    from pathlib import Path

    import hulls
    from pipelines.cmd_added_mass import _nested_refinement

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    example = readme.split("## Worked example", 1)[1].split("wrote ellipsoid.json", 1)[0]
    assert "--panels 5000 --extrapolate" in example and "extrapolated from 4992 and 1248 panels" in example
    coarse = hulls.generate("ellipsoid", panels=1250, axes=(3.0, 1.0, 0.5))
    fine = _nested_refinement("ellipsoid", {"axes": (3.0, 1.0, 0.5)})(coarse)
    assert (coarse.n_panels, fine.n_panels) == (1248, 4992)
    assert f"hull        {fine.name}: {fine.n_panels} panels, volume {fine.volume:.6g} m^3," in example
    line = re.search(r"geometry    fine mesh .*", example).group(0)
    assert f"volume {fine.volume:.6g} m^3 ({100 * (fine.volume / coarse.volume - 1):+.3g} % against the coarse " \
           f"mesh's {coarse.volume:.6g}), area {fine.area:.6g} m^2" in line


@pytest.fixture(scope="module")
def result_json(tmp_path_factory):
    path = tmp_path_factory.mktemp("qa3") / "sphere.json"
    assert main(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--json", str(path)]) == 0
    return path


@pytest.mark.parametrize("target, option", [("gazebo", ["--length", "2"]), ("mss", ["--length", "2"]),
                                            ("wamit", ["--link-name", "hull"]), ("gazebo", ["--link-name", "hull"])])
def test_export_option_of_another_target_is_refused_not_ignored(tmp_path, capsys, result_json, target, option):
    """`kbem export R --to gazebo --length 2` (or `--to wamit --link-name hull`) exported and ignored the option."""
    out = tmp_path / "out.txt"
    code, stdout, err = run(["export", result_json, "--to", target, "--out", out] + option, capsys)
    assert code == 2 and not out.exists()
    assert f"kbem: error: {option[0]} applies to --to" in err and f"drop {option[0]}" in err


def test_export_options_still_apply_to_their_target(tmp_path, capsys, result_json):
    code, stdout, err = run(["export", result_json, "--to", "gazebo-plugin", "--link-name", "hull"], capsys)
    assert code == 0 and "<link_name>hull</link_name>" in stdout
    code, stdout, err = run(["export", result_json, "--to", "gazebo-plugin"], capsys)
    assert code == 0 and "<link_name>base_link</link_name>" in stdout
    code, stdout, err = run(["export", result_json, "--to", "wamit", "--length", "2"], capsys)
    assert code == 0 and "L = 2 m" in err


@pytest.mark.parametrize("option", [["--export-length", "2"], ["--export-frame", "FRD"], ["--export-out", "x.sdf"],
                                    ["--export-point", "centroid"], ["--export-link-name", "hull"]])
def test_added_mass_export_option_without_export_is_refused(tmp_path, capsys, option):
    """`kbem added-mass ... --export-length 3` (no --export) solved, wrote its JSON and ignored the option."""
    out = tmp_path / "r.json"
    code, stdout, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--json", out]
                            + option, capsys)
    assert code == 2 and not out.exists() and f"{option[0]} applies to --export TARGET" in err


def test_added_mass_export_length_for_gazebo_is_refused_before_the_solve(tmp_path, capsys):
    out = tmp_path / "r.json"
    code, stdout, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--json", out,
                             "--export", "gazebo", "--export-length", "2"], capsys)
    assert code == 2 and not out.exists() and "--export-length applies to --export wamit only" in err


def test_a_motion_at_rest_is_refused_before_the_solve_and_nothing_is_written(tmp_path, capsys):
    """`kbem added-mass --hull sphere --motion 0,0,0,0,0,0 --rrd R --json J --npz N` solved, wrote J and N, and only
    then stopped (exit 2) at the recording with "...not all zero ...; got array([0., 0., 0., 0., 0., 0.])"."""
    outs = [tmp_path / "r.json", tmp_path / "r.npz", tmp_path / "r.rrd"]
    code, stdout, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--motion",
                             "0,0,0,0,0,0", "--json", outs[0], "--npz", outs[1], "--rrd", outs[2]], capsys)
    assert code == 2 and stdout == "" and not any(p.exists() for p in outs)
    assert "--motion must be six finite numbers" in err and "not all zero" in err and "array(" not in err


def test_readme_command_table_says_a_collada_up_axis_is_not_applied_by_default(tmp_path):
    """The README's command table said `--up-axis` defaults to "COLLADA's `<up_axis>`, rotated to z up"; kbem keeps
    the coordinates as stored (as its help and the README's "Real vehicle meshes" say) and only reports Y_UP."""
    import warnings
    from pathlib import Path

    import trimesh

    import hulls

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    row = next(line for line in readme.splitlines() if line.startswith("| `kbem added-mass MESH`"))
    assert "rotated to z up)" not in row and "not applied" in row
    box = trimesh.creation.box(extents=(2.0, 1.0, 0.5))
    path = tmp_path / "box.dae"
    box.export(path)  # trimesh writes <up_axis>Y_UP</up_axis>
    assert "Y_UP" in path.read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hull = hulls.load_hull(path)
    assert np.allclose(np.ptp(hull.vertices, axis=0), (2.0, 1.0, 0.5))


def _scenario(tmp_path, fluid: str):
    path = tmp_path / "s.toml"
    path.write_text('[vehicle]\nname = "s"\n[hull.rigid]\nmass = 500.0\ncenter_of_mass = [0.0, 0.0, 0.0]\n'
                    f'inertia = [100.0, 100.0, 100.0]\n[hull.fluid]\n{fluid}\n[simulation]\nduration = 0.1\n'
                    'dt = 0.01\n')
    return path


def test_a_scenario_mesh_takes_units_and_repair_and_its_messages_name_them(tmp_path, capsys):
    """A scenario's [hull.fluid] mesh = "hull.stl" in millimetres (or with a small hole) was told to "pass --units
    mm" (or "Run again with --repair"): kbem simulate has neither option, and the scenario had no way to say it."""
    import warnings

    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    mm = sphere.copy()
    mm.apply_scale(1000.0)
    mm.export(tmp_path / "mm.stl")
    holed = sphere.copy()
    holed.update_faces(np.arange(len(holed.faces)) != 0)
    holed.remove_unreferenced_vertices()
    holed.export(tmp_path / "holed.stl")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, out, err = run(["simulate", _scenario(tmp_path, 'mesh = "mm.stl"')], capsys)
    said = err + " ".join(str(w.message) for w in caught)
    assert code == 0 and 'add units = "mm" to [hull.fluid]' in said and "--units" not in said
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, out, err = run(["simulate", _scenario(tmp_path, 'mesh = "mm.stl"\nunits = "mm"')], capsys)
    assert code == 0 and "implausibly" not in err + " ".join(str(w.message) for w in caught)

    code, out, err = run(["simulate", _scenario(tmp_path, 'mesh = "holed.stl"')], capsys)
    assert code == 2 and "Add repair = true to [hull.fluid]" in err and "--repair" not in err
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code, out, err = run(["simulate", _scenario(tmp_path, 'mesh = "holed.stl"\nrepair = true')], capsys)
    assert code == 0

    code, out, err = run(["simulate", _scenario(tmp_path, 'generator = "sphere"\nunits = "mm"')], capsys)
    assert code == 2 and "field hull.fluid.units: applies to a mesh file" in err


@pytest.mark.parametrize("mode", [["--tol", "none"], ["--extrapolate"]])
@pytest.mark.parametrize("geometry", ["flat", "smooth"])
def test_geometry_without_the_ladder_is_refused(tmp_path, capsys, mode, geometry):
    """`--tol none --geometry smooth` (or with --extrapolate) solved and ignored --geometry, which applies to --tol."""
    out = tmp_path / "r.json"
    code, stdout, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--geometry", geometry,
                             "--json", out] + mode, capsys)
    assert code == 2 and not out.exists() and f"--geometry {geometry} says which body the --tol ladder" in err


def test_a_sweep_scenario_is_not_exported_as_an_unbounded_tensor(tmp_path, capsys):
    """`kbem export coast.toml --to gazebo` ([hull.fluid] sweep = "table.json", the README's coast scenario) wrote
    the table's last tensor (near a seabed) into a file titled "a body in an unbounded ideal fluid"."""
    table = tmp_path / "table.json"
    code, out, err = run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--tol", "none",
                          "--sweep", "seabed:z=-0.6..-2:4", "--json", table], capsys)
    assert code == 0
    scenario = _scenario(tmp_path, 'sweep = "table.json"\nplane = -2.0')
    code, out, err = run(["simulate", scenario], capsys)
    assert code == 0  # the scenario itself runs
    sdf = tmp_path / "a.sdf"
    code, out, err = run(["export", scenario, "--to", "gazebo", "--out", sdf], capsys)
    assert code == 2 and not sdf.exists() and "is a sweep table" in err and "--boundary" in err


def test_exporting_a_sweep_or_a_several_body_json_says_what_it_is_and_what_to_do(tmp_path, capsys):
    """`kbem export table.json` (a --sweep JSON) said only "is not a `kbem added-mass --json` result (no 'matrix')",
    and `kbem export pair.json` (--bodies separate) "order 'per body seed ...'; expected the seed order"."""

    table, pair, mesh = tmp_path / "table.json", tmp_path / "pair.json", tmp_path / "two.stl"
    assert run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--tol", "none", "--sweep",
                "seabed:z=-0.6..-2:4", "--json", table], capsys)[0] == 0
    two_spheres_file(mesh, centres=((0.0, 0.0, 0.0), (2.0, 0.0, 0.0)))
    assert run(["added-mass", mesh, "--bodies", "separate", "--tol", "none", "--json", pair], capsys)[0] == 0
    code, out, err = run(["export", table, "--to", "gazebo"], capsys)
    assert code == 2 and "is a tensor table over the distance from a plane" in err and "--boundary" in err
    code, out, err = run(["export", pair, "--to", "gazebo"], capsys)
    assert code == 2 and "holds the 12x12 tensor of 2 bodies" in err and "without --bodies separate" in err


@pytest.mark.parametrize("argv, message", [
    (["--param", "a=1", "--param", "a=2"], "--param a is given twice"),
    (["--panels", "300", "--param", "panels=200"], "--panels and --param panels=... both set the panels"),
])
def test_a_generator_parameter_given_twice_is_refused(capsys, argv, message):
    """`--hull spheroid --param a=1 --param a=2` (or --panels 300 --param panels=200) took the last one silently."""
    code, out, err = run(["added-mass", "--hull", "spheroid", "--tol", "none"] + argv, capsys)
    assert code == 2 and message in err


def test_image_tol_without_planes_is_refused(tmp_path, capsys):
    """`--image-tol 1e-2` (or 0) without --boundary was taken and did nothing."""
    for value in ("1e-2", "0"):
        code, out, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--image-tol",
                              value, "--json", tmp_path / "r.json"], capsys)
        assert code == 2 and "--image-tol truncates the image series" in err and not (tmp_path / "r.json").exists()
    code, out, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--image-tol", "1e-2",
                          "--boundary", "seabed:z=-3"], capsys)
    assert code == 0


def test_simulate_integrator_override_on_a_sweep_scenario_is_refused(tmp_path, capsys):
    """`kbem simulate coast.toml --integrator dop853` (a sweep table, rk4 only: the scenario file refuses
    integrator = "dop853") printed "integrator rk4" and ran rk4 without a word."""
    table = tmp_path / "table.json"
    assert run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--tol", "none", "--sweep",
                "seabed:z=-0.6..-2:4", "--json", table], capsys)[0] == 0
    scenario = _scenario(tmp_path, 'sweep = "table.json"\nplane = -2.0')
    out = tmp_path / "run.npz"
    code, stdout, err = run(["simulate", scenario, "--integrator", "dop853", "--out", out], capsys)
    assert code == 2 and not out.exists() and "--integrator dop853" in err and "rk4 only" in err
    assert run(["simulate", scenario, "--integrator", "rk4"], capsys)[0] == 0


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_results_full_with_a_program_format_is_refused(tmp_path, capsys, fmt):
    """`kbem results S --format csv --full` (--full: "table: also print every 6x6 tensor") was taken and ignored."""
    from pipelines.batch import run_batch
    from pipelines.variants import load_variants

    toml = tmp_path / "v.toml"
    toml.write_text('[solver]\npanels = 100\n[generator]\nname = "sphere"\n[generator.params]\nradius = 0.5\n')
    store = tmp_path / "s.sqlite"
    assert run_batch(load_variants(toml), store, workers=1, progress=False).done == 1
    code, out, err = run(["results", store, "--format", fmt, "--full"], capsys)
    assert code == 2 and out == "" and "--full adds every 6x6 tensor to the table" in err
    code, out, err = run(["results", store, "--full"], capsys)
    assert code == 0


@pytest.mark.parametrize("tol", ["1%", "none"])
def test_an_explicit_tol_with_extrapolate_is_refused(tmp_path, capsys, tol):
    """`--extrapolate --tol 1%` ran the extrapolation and ignored the tolerance (its estimate is its own)."""
    out = tmp_path / "x.json"
    code, _, err = run(["added-mass", "--hull", "sphere", "--panels", "800", "--extrapolate", "--tol", tol,
                        "--json", out], capsys)
    assert code == 2 and f"--tol {tol} sets the tolerance of the nested-refinement ladder" in err
    assert not out.exists()
    code, _, err = run(["added-mass", "--hull", "sphere", "--panels", "800", "--extrapolate", "--json", out], capsys)
    assert code == 0, err
    assert out.exists()


def test_the_symmetric_method_with_no_symmetry_at_all_is_refused():
    """`added_mass(symmetry=None, method="symmetric")` folded on the detected group although None means the full
    solve without one (README); symmetry="none" (no projection) still folds on the panels' own symmetry."""
    import bem
    import hulls
    from bem.errors import BemInputError

    hull = hulls.ellipsoid((2.0, 1.0, 0.5), 300)
    with pytest.raises(BemInputError, match="symmetry=None asks for the full solve"):
        bem.added_mass(hull, method="symmetric", symmetry=None)
    folded = bem.added_mass(hull, method="symmetric", symmetry="none")
    assert folded.diagnostics.method.startswith("symmetric:")


def test_the_cli_refuses_the_symmetric_method_without_a_symmetry(tmp_path, capsys):
    out = tmp_path / "s.json"
    code, _, err = run(["added-mass", "--hull", "sphere", "--panels", "300", "--tol", "none", "--method", "symmetric",
                        "--symmetry", "none", "--json", out], capsys)
    assert code == 2 and "--method symmetric folds the problems on a symmetry" in err and not out.exists()
