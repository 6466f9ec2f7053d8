"""What a demanding new user walking through README.md ran into (QA round 4): each test reproduces one problem.

- Output files were written under any name: `--json result.txt`, `kbem simulate --plot run.rrd` (a PNG in a
  file rerun cannot open), `--rrd run.png`, `kbem export --to mss --out x.txt`, `kbem results --format csv --out
  r.json`, `kbem batch --store results.json`. Each is now refused before any solve or simulation, naming the
  suffix to use, with exit 2 and nothing written.
- `kbem added-mass --sweep seabed:z=-0.6..-2:3 --json t.json` solved and wrote a 3-position table that `kbem
  simulate` then refused ("needs at least 4"): the sweep's --json (the table of `kbem simulate`) now asks for 4
  positions up front; a printed sweep of 2 or 3 positions stays allowed.
- `kbem added-mass --hull ellipsoid --axes 3,1,0.5 --export gazebo` (no --export-out, no --json) wrote
  `ellipsoid_3x1x0.sdf`: the hull's name was cut at its ".5", so the 3x1x0.7 ellipsoid's export overwrote it.
- A mesh in mm read with `--units mm --scale 0.001` (scaled twice, 1 mm across) was told "the file is probably
  in mm; pass --units mm", which it had; with `--units mm` on a file in metres "pass --units m" did not say to
  drop the wrong one. The hint now undoes what was given: "pass --units mm alone (drop --scale)", "pass --units
  m instead of --units mm", "pass --units mm instead of --scale".
- `--rho 1.025` (sea water in g/cm^3) solved without a word and gave every tensor 1000x too small: a density
  outside 500-2000 kg/m^3 is now warned about, with the value in kg/m^3 when it looks like g/cm^3.
- `kbem added-mass --hull sphere --point 1e10,0,0` solved and printed M as all zeros (rounding against M r^2)
  with a negative eigenvalue; `--point 1e300,0,0` and `kbem export --point 1e300,0,0` ended with "The spatial
  inertia matrix holds NaN or inf." A point more than 1e4 hull sizes away is refused before the solve, and an
  export whose point overflows says so, naming --point.
- Python: `tensor == other` raised "The truth value of an array with more than one element is ambiguous", and a
  tensor written by `as_dict()` (or `kbem added-mass --json`) had no reader: `SpatialInertia.from_dict` reads
  both, and `==` is exact equality.
- Python: `run = simulate(...)`; `run` (or `print(run)`) in a notebook printed every array of the Trajectory or
  VehicleRun, pages of numbers; the repr is now one line (samples, time span, integrator, status, final position,
  energy).
- `kbem simulate examples/remus_sweep.toml` (a batch variants file) said "unknown field 'rho'; allowed here:
  actuators, bodies, ...", `kbem batch examples/underwater_screw.toml` "unknown key 'vehicle'": each now says
  which command the file is for.
- `--boundary seabed:z=-1000` (a deep seabed) under a sphere kept only the mirror x = 0 (Cs) instead of C2v, and
  at z = -1e7 nothing: the image translations were compared to an absolute 1e-9 of the hull's size, which the
  rounding of the detected rotations (1e-12 x 2 km) exceeds. The tolerance now grows with the image's distance.
- `kbem added-mass hull.glb --units mm` scaled a glTF file (metres by specification) by 1/1000 with only the
  size hint; as for a COLLADA <unit>, the override of a declared unit is now said.
- `kbem added-mass ... --motion 0,0,0.5,1,0,0` without --rrd solved and ignored the motion (it only steers the
  recording): refused before the solve, naming --rrd and `kbem view --motion`.
- `kbem added-mass hull.obj --max-memory 1k` said "need about 0.0016 GB even matrix-free, more than the 15.8 GB
  free, budget max_memory 1e-06 GB": it is more than the budget, which the message now names.
- `kbem simulate coast.toml --out run.npz --plot run.png` whose body left its sweep table after 1 s of 10 ended
  with the error alone: the second of run was lost, nothing written. The run now stops there with status "left
  the table" (or "diverged" for a NaN state), its samples so far written, the reason printed, exit code 1.
- `bem.thin_sheet.added_mass_with_sheets(hull, (vertices, faces))` said "thin_sheet_added_mass expects a
  hulls.sheets.Sheet": the message now names the function called.
- A two-level --tol ladder (a sphere beside a seabed: 2008 -> 8032 panels) said in its table's footnote
  "estimate = Fs |d2| / (|d1/d2| - 1) ... from the last three levels (order measured; Fs = 2)" under a summary
  saying the order was assumed: the footnote now gives the two-level formula, Fs |d| / (4^p - 1), p = 0.5, Fs = 1.25.
- `--sweep ... --tol 1%` (or `--geometry smooth`, `--max-panels`, `--crease-angle`; or with `--bodies separate`)
  solved every position once and ignored the tolerance asked for, with a note: refused before the solve.
- Python: `print(result.tensor)` printed the dataclass repr of a numpy array, and `tensor.about("centroid")` failed
  with "could not convert string to float": str() is now the labelled 6x6 with point, rho and units, and a string
  point says that a tensor has no hull to take a centroid of.
- `kbem added-mass --sweep seabed:z=... --boundary surface:z=2 --json t.json` (the surface held at its distance
  from the hull while the seabed moves) was taken by `kbem simulate` as the tensor along the body's path, and the
  run said "the table is exact for translations ... about the plane's normal", though moving the body changes its
  distance to the surface too: such a table is refused by `kbem simulate`, and the sweep's report says so.
"""

import numpy as np
import pytest

from pipelines.cli import main
from user_paths import run, two_spheres_file


@pytest.fixture
def no_solve(monkeypatch):
    """Any solve or simulation fails the test: the refusals must come before them."""
    import bem
    import pipelines.scenario

    def fail(*args, **kwargs):
        raise AssertionError("solved or simulated before the output's name was checked")

    monkeypatch.setattr(bem, "added_mass", fail)
    monkeypatch.setattr(pipelines.scenario, "run_scenario", fail)


@pytest.mark.parametrize("argv, message", [
    (["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--json", "{tmp}/result.txt"],
     "--json {tmp}/result.txt: the result is written as a .json file, and this name ends in '.txt'; give it the "
     "suffix .json (e.g. result.json)"),
    (["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--npz", "{tmp}/sol.json"],
     "give it the suffix .npz (e.g. sol.npz)"),
    (["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--rrd", "{tmp}/flow.png"],
     "give it the suffix .rrd (e.g. flow.rrd)"),
    (["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--export", "gazebo", "--export-out",
      "{tmp}/hull.mat"], "--export-out {tmp}/hull.mat: the gazebo export is written as a .sdf or .xml file"),
    (["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--export", "wamit", "--export-out",
      "{tmp}/hull"], "this name has no suffix; give it the suffix .1 (e.g. hull.1)"),
    (["simulate", "--example", "underwater-screw", "--plot", "{tmp}/run.rrd"],
     "--plot {tmp}/run.rrd: the plot (PNG) is written as a .png file"),
    (["simulate", "--example", "underwater-screw", "--rrd", "{tmp}/run.png"], "give it the suffix .rrd (e.g. run.rrd)"),
    (["simulate", "--example", "underwater-screw", "--out", "{tmp}/run"], "give it the suffix .npz (e.g. run.npz)"),
])
def test_an_output_with_the_wrong_suffix_is_refused_before_any_work(argv, message, tmp_path, capsys, no_solve):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, _, err = run(argv, capsys)
    assert code == 2, err
    assert message.replace("{tmp}", str(tmp_path)) in err and "Nothing was written." in err
    assert list(tmp_path.iterdir()) == []


def test_suffixes_of_export_results_view_and_batch(tmp_path, capsys):
    result = tmp_path / "s.json"
    npz = tmp_path / "s.npz"
    assert run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--json", result, "--npz", npz],
               capsys)[0] == 0
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv, message in (
            (["export", result, "--to", "mss", "--out", tmp_path / "ma.txt"], "written as a .m or .mat file"),
            (["export", result, "--to", "capytaine-netcdf", "--out", tmp_path / "a.nc4"], "give it the suffix .nc"),
            (["export", result, "--to", "pvs", "--out", tmp_path / "ma.m"], "give it the suffix .py (e.g. ma.py)"),
            (["view", npz, "--png", tmp_path / "p.jpg"], "--png"),
            (["view", npz, "--rrd", tmp_path / "p.png"], "give it the suffix .rrd"),
            (["batch", tmp_path / "v.toml", "--store", tmp_path / "results.json"],
             "--store {tmp}/results.json: the results store (SQLite) is written as a .sqlite or .sqlite3 or .db file")):
        code, _, err = run(argv, capsys)
        assert code == 2 and message.replace("{tmp}", str(tmp_path)) in err, (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    # the right suffixes, any case, still work
    assert run(["export", result, "--to", "mss", "--out", tmp_path / "ma.MAT"], capsys)[0] == 0
    import scipy.io

    assert scipy.io.loadmat(tmp_path / "ma.MAT")["MA"].shape == (6, 6)


def test_results_out_suffix_follows_the_format(tmp_path, capsys):
    from pipelines.store import ResultsStore

    store = tmp_path / "s.sqlite"
    with ResultsStore(store):
        pass
    before = sorted(p.name for p in tmp_path.iterdir())
    for fmt, bad, good in (("csv", "r.json", ".csv"), ("json", "r.csv", ".json"), ("netcdf", "r.json", ".nc"),
                           ("table", "r.csv", ".txt")):
        code, _, err = run(["results", store, "--format", fmt, "--out", tmp_path / bad], capsys)
        assert code == 2 and f"give it the suffix {good}" in err, err
    code, _, err = run(["results", store, "--plot", tmp_path / "p.rrd", "--term", "M11", "--param", "a"], capsys)
    assert code == 2 and "--plot" in err and "give it the suffix .png" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_sweep_json_has_the_positions_kbem_simulate_needs(tmp_path, capsys, no_solve):
    from kirchhoff.varying import MIN_TABLE_DISTANCES

    table = tmp_path / "t.json"
    code, _, err = run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--sweep",
                        "seabed:z=-0.6..-2:3", "--json", table], capsys)
    assert code == 2 and not table.exists()
    assert (f"--sweep seabed:z=-0.6..-2:3 has 3 positions, and its --json is the tensor table of kbem simulate, "
            f"which needs at least {MIN_TABLE_DISTANCES}") in err and "end the sweep in :4 or more" in err


def _sweep_scenario(tmp_path, *lines):
    """coast.toml: a 0.5 m sphere of 536.8 kg on the sweep table t.json (the seabed at z = -1 m), then ``lines``."""
    scenario = tmp_path / "coast.toml"
    scenario.write_text("\n".join(["[hull.rigid]", "mass = 536.8", "inertia = [53.7, 53.7, 53.7]",
                                    "[hull.fluid]", 'sweep = "t.json"', "plane = -1.0", *lines, ""]))
    return scenario


def test_a_printed_sweep_of_two_positions_and_a_four_position_table_that_simulate_runs(tmp_path, capsys):
    code, out, _ = run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--sweep",
                        "seabed:z=-0.6..-2:2"], capsys)
    assert code == 0 and "2 positions" in out
    table = tmp_path / "t.json"
    assert run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--sweep",
                "seabed:z=-0.6..-2:4", "--json", table], capsys)[0] == 0
    scenario = _sweep_scenario(tmp_path, "[initial]", "velocity = [0.5, 0.0, 0.0]",
                               "[simulation]", "duration = 0.5", "dt = 0.01")
    code, _, err = run(["simulate", scenario, "--out", tmp_path / "run.npz"], capsys)
    assert code == 0, err
    assert np.load(tmp_path / "run.npz")["times"][-1] == pytest.approx(0.5)


def test_the_default_export_file_keeps_the_whole_hull_name(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for c in ("0.5", "0.7"):
        code, out, err = run(["added-mass", "--hull", "ellipsoid", "--axes", f"3,1,{c}", "--panels", "200", "--tol",
                              "none", "--export", "gazebo"], capsys)
        assert code == 0, err
        assert f"wrote       ellipsoid_3x1x{c}.sdf" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ellipsoid_3x1x0.5.sdf", "ellipsoid_3x1x0.7.sdf"]
    assert run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--json", "a.b.json", "--export",
                "mss"], capsys)[0] == 0
    assert (tmp_path / "a.b.m").exists()


def test_the_unit_hint_undoes_the_options_given():
    from hulls.units import implausible_size_message

    twice = implausible_size_message(0.001, 1e-6, "--units mm, --scale 0.001")
    assert twice.endswith("the file is probably in mm (1 m across); pass --units mm alone (drop --scale).")
    assert implausible_size_message(0.001, 0.001, "--units mm").endswith("pass --units m instead of --units mm.")
    assert implausible_size_message(0.001, 1e-6, "unit: none declared, --scale 1e-06").endswith(
        "pass --units mm instead of --scale.")
    assert implausible_size_message(1000.0, 1.0, "unit: none declared").endswith("; pass --units mm.")


def test_a_density_in_g_per_cm3_is_warned_about(capsys):
    from hulls.units import UnitsWarning

    with pytest.warns(UnitsWarning, match=r"--rho 1.025 kg/m\^3 is not the density of a liquid.*pass --rho 1025\."):
        assert main(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--rho", "1.025"]) == 0
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)
        assert main(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--rho", "998"]) == 0
    capsys.readouterr()


def test_a_reference_point_far_from_the_hull_is_refused(tmp_path, capsys, no_solve):
    code, _, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--point", "1e10,0,0"],
                       capsys)
    assert code == 2 and "--point 1e+10,0,0 is 1e+10 m from the hull, which is 2 m across" in err
    assert "Give a point on or near the body, in m" in err
    code, _, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--export", "gazebo",
                        "--export-out", tmp_path / "x.sdf", "--export-point", "0,0,1e300"], capsys)
    assert code == 2 and "--export-point 0,0,1e+300 is 1e+300 m from the hull" in err
    assert list(tmp_path.iterdir()) == []


def test_an_export_point_that_overflows_names_the_point(tmp_path, capsys):
    result = tmp_path / "s.json"
    assert run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--json", result], capsys)[0] == 0
    code, _, err = run(["export", result, "--to", "gazebo", "--point", "1e300,0,0"], capsys)
    assert code == 2 and "--point (1e+300, 0, 0) m is so far from the point the tensor was computed about" in err
    assert "NaN" not in err and "overflow encountered" not in err


def test_a_tensor_round_trips_through_json_and_compares(tmp_path, capsys):
    import json

    from bem import added_mass
    from hulls import generators
    from kirchhoff import SpatialInertia
    from kirchhoff.errors import InputError

    tensor = added_mass(generators.sphere(1.0, 200)).tensor
    back = SpatialInertia.from_dict(json.loads(json.dumps(tensor.as_dict())))
    assert back == tensor and not (back != tensor)
    assert back != tensor.about((1.0, 0.0, 0.0)) and tensor != 3
    result = tmp_path / "s.json"
    assert run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--json", result], capsys)[0] == 0
    read = SpatialInertia.from_dict(json.loads(result.read_text()))
    assert read.rho == 1025.0 and np.allclose(read.matrix, json.loads(result.read_text())["matrix"])
    with pytest.raises(InputError, match="reads the seed order"):
        SpatialInertia.from_dict({"matrix": np.eye(6).tolist(), "order": "marine"})


def test_a_run_shows_as_one_line():
    from kirchhoff import KirchhoffBody, Pulse, SpatialInertia, simulate, underwater_screw

    run = simulate(KirchhoffBody(SpatialInertia(np.diag([1.0, 2, 3, 4, 5, 6]))), duration=0.1, dt=0.01,
                   Omega0=[0, 0, 0, 1.0, 0, 0])
    assert repr(run).startswith("Trajectory(11 samples, t = 0 .. 0.1 s, rk4 dt = 0.01 s, success; final position (0.1,")
    run = simulate(underwater_screw(), duration=0.1, dt=0.01, actuators=[Pulse("propeller", 1.0, 0.0, 5.0)])
    assert "\n" not in repr(run) and repr(run).startswith("VehicleRun(11 samples") and "joints propeller" in repr(run)


def test_a_variants_file_and_a_scenario_name_their_command(tmp_path, capsys, no_solve):
    from pathlib import Path

    examples = Path(__file__).resolve().parent.parent / "examples"
    for argv in (["simulate", examples / "remus_sweep.toml"], ["export", examples / "remus_sweep.toml", "--to", "mss"]):
        code, _, err = run(argv, capsys)
        assert code == 2 and "is a variants file of kbem batch ([generator] or [meshes]), not a scenario: run kbem " \
                             "batch on it" in err, err
    code, _, err = run(["batch", examples / "underwater_screw.toml", "--store", tmp_path / "s.sqlite"], capsys)
    assert code == 2 and "this is a scenario of kbem simulate ([hull], [simulation]), not a variants file" in err
    assert list(tmp_path.iterdir()) == []


def test_a_deep_seabed_keeps_the_vertical_mirrors():
    from bem.boundaries import added_mass_bounded
    from hulls import generators

    hull = generators.sphere(0.5, 200)
    for z in (-0.8, -1e3, -1e7):
        folded = added_mass_bounded(hull, f"seabed:z={z}", rho=1025.0)
        assert folded.symmetry is not None and folded.symmetry.name == "C2v", (z, folded.symmetry)
    dense = added_mass_bounded(hull, "seabed:z=-1000", rho=1025.0, method="direct")
    folded = added_mass_bounded(hull, "seabed:z=-1000", rho=1025.0)
    assert np.allclose(folded.tensor.matrix, dense.tensor.matrix, rtol=0, atol=1e-9 * 263)


def test_units_overriding_gltf_metres_is_said(tmp_path):
    import trimesh

    import hulls
    from hulls.units import UnitsWarning

    path = tmp_path / "ball.glb"
    trimesh.creation.icosphere(subdivisions=1, radius=0.5).export(path)
    with pytest.warns(UnitsWarning, match=r"declares glTF \(metres by specification\); --units mm overrides it"):
        hulls.load_hull(path, units="mm")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)
        assert hulls.load_hull(path, units="m").n_panels == 80


def test_motion_without_a_recording_is_refused(tmp_path, capsys, no_solve):
    code, _, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--motion",
                        "0,0,0.5,1,0,0", "--json", tmp_path / "r.json"], capsys)
    assert code == 2 and "--motion is the body motion drawn in the --rrd recording; there is none" in err
    assert list(tmp_path.iterdir()) == []


def test_a_recording_without_motion_draws_surge(tmp_path, capsys, monkeypatch):
    import pipelines.viz_rerun

    drawn = []
    monkeypatch.setattr(pipelines.viz_rerun, "record_added_mass",
                        lambda result, hull, path, motion=None, **kw: drawn.append(motion))
    assert run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--rrd", tmp_path / "f.rrd"],
               capsys)[0] == 0
    assert np.array_equal(drawn[0], [0, 0, 0, 1.0, 0, 0])


def test_a_budget_too_small_is_named_as_the_budget(capsys):
    code, _, err = run(["added-mass", "--hull", "sphere", "--panels", "200", "--tol", "none", "--max-memory", "1k"],
                       capsys)
    assert code == 2 and "even matrix-free, more than the budget max_memory 1e-06 GB; coarsen" in err
    assert "GB free" not in err


def test_a_run_that_leaves_its_sweep_table_is_kept(tmp_path, capsys):
    table = tmp_path / "t.json"
    assert run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--sweep",
                "seabed:z=-0.6..-1.2:4", "--json", table], capsys)[0] == 0
    scenario = _sweep_scenario(tmp_path, "[initial]", "velocity = [0.0, 0.0, 0.2]",
                               "[simulation]", "duration = 10.0", "dt = 0.01", "output_every = 7")
    npz, png = tmp_path / "run.npz", tmp_path / "run.png"
    code, out, err = run(["simulate", scenario, "--out", npz, "--plot", png], capsys)
    assert code == 1 and npz.exists() and png.exists()
    assert "kbem: the run stopped at t = 0.99 s of 10 s (left the table); the run up to then is written" in err
    assert "outside the tensor table [0.6, 1.2] m" in out and "99 steps of 0.01 s" in out
    data = np.load(npz)
    assert str(data["status"]) == "left the table" and data["times"][-1] == pytest.approx(0.99)
    assert 1.19 < 1.0 + data["poses"][-1, 2, 3] <= 1.2   # the last state inside the table is the last sample


def test_a_sheet_given_as_arrays_names_the_function_called():
    from bem.errors import BemInputError
    from bem.thin_sheet import added_mass_with_sheets
    from hulls import generators

    v = np.array([[1.5, -0.3, -0.3], [1.5, 0.3, -0.3], [1.5, 0.3, 0.3], [1.5, -0.3, 0.3]])
    with pytest.raises(BemInputError, match=r"^added_mass_with_sheets expects a hulls.sheets.Sheet, got tuple"):
        added_mass_with_sheets(generators.sphere(0.5, 200), (v, np.array([[0, 1, 2], [0, 2, 3]])))


def test_a_two_level_ladder_states_its_own_formula(capsys):
    code, out, _ = run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "300", "--boundary",
                        "seabed:z=-0.8", "--max-panels", "1300"], capsys)
    assert code == 0 and "order not measured (two levels)" in out, out
    assert "estimate = Fs |d| / (4^p - 1) per entry from the two levels" in out and "p = 0.5 (1/4 where the surface has sharp edges; Fs = 1.25)" in out
    assert "from the last three levels" not in out
    import re

    m1 = re.search(r"M1 \(u\) +([0-9.]+) +([0-9.e-]+) .* ([0-9.]+) +([0-9.]+) +kg", out)
    value, estimate, coarse, fine = (float(m1.group(k)) for k in (1, 2, 3, 4))
    assert estimate == pytest.approx(1.25 * abs(fine - coarse) / (4 ** 0.5 - 1), rel=2e-3)


@pytest.mark.parametrize("extra", [["--tol", "1%"], ["--geometry", "smooth"], ["--max-panels", "5000"],
                                   ["--crease-angle", "30"]])
def test_a_sweep_refuses_the_settings_of_a_ladder_it_does_not_run(extra, tmp_path, capsys, no_solve):
    code, _, err = run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--sweep",
                        "seabed:z=-0.6..-1.2:4", "--json", tmp_path / "t.json", *extra], capsys)
    assert code == 2 and "sets the error-estimate ladder, which --sweep does not run" in err, err
    assert "one position with --boundary PLANE" in err and list(tmp_path.iterdir()) == []


def test_separate_bodies_refuse_a_tolerance(tmp_path, capsys, no_solve):
    path = two_spheres_file(tmp_path / "two.obj", centres=((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)))
    code, _, err = run(["added-mass", path, "--bodies", "separate", "--tol", "1%"], capsys)
    assert code == 2 and "--tol 1% sets the error-estimate ladder, which --bodies separate does not run" in err
    assert "(--bodies rigid)" in err


def test_a_tensor_prints_as_a_labelled_table():
    from kirchhoff import SpatialInertia
    from kirchhoff.errors import InputError

    t = SpatialInertia(np.diag([1.0, 2, 3, 4, 5, 6]) + 1e-15, rho=1025.0, label="fluid")
    text = str(t)
    assert text.splitlines()[0] == ("fluid about (0, 0, 0) m, rho = 1025 kg/m^3, seed order (p, q, r, u, v, w): "
                                    "[[J, D], [D^T, M]]; J kg m^2, D kg m, M kg")
    assert text.splitlines()[1].split() == ["p", "q", "r", "u", "v", "w"]
    assert text.splitlines()[7].split() == ["w", "0", "0", "0", "0", "0", "6"]
    assert repr(t).startswith("SpatialInertia(matrix=array(")
    with pytest.raises(InputError, match="a SpatialInertia has no hull to take a centroid of"):
        t.about("centroid")


def test_a_sweep_with_fixed_planes_is_not_a_simulate_table(tmp_path, capsys):
    table = tmp_path / "t.json"
    code, out, _ = run(["added-mass", "--hull", "sphere", "--radius", "0.5", "--panels", "200", "--sweep",
                        "seabed:z=-0.6..-1.2:4", "--boundary", "surface:z=2", "--json", table], capsys)
    assert code == 0 and "not a table `kbem simulate` takes" in out
    scenario = _sweep_scenario(tmp_path, "[simulation]", "duration = 0.5", "dt = 0.01")
    code, _, err = run(["simulate", scenario, "--out", tmp_path / "run.npz"], capsys)
    assert code == 2 and "sweeps the seabed with fixed planes beside the hull (surface" in err
    assert "without --boundary" in err and not (tmp_path / "run.npz").exists()
