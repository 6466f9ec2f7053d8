"""`kbem added-mass` on inputs a new user brings: the default error-estimate run end to end.

Each test reproduces a failure met by running the default command (`--tol 2%` ladder, `--json`) on
a mesh made here: the option spelling, a ladder that affords one level only, parts that touch.
"""

import json

import numpy as np
import pytest
import trimesh

from pipelines.cli import main


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def strict_json(path):
    """The file parsed as RFC 8259 JSON (no NaN or Infinity tokens, which jq and JavaScript refuse)."""
    def refuse(token):
        raise ValueError(f"{path} holds the non-JSON token {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


@pytest.fixture()
def small_sphere(tmp_path):
    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=0.5).export(path)
    return path


def test_mesh_given_as_option_is_the_same_run_as_positional(tmp_path, capsys):
    box = tmp_path / "box.stl"
    trimesh.creation.box(extents=(1.0, 0.5, 0.3)).export(box)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    code, out, err = run(["added-mass", "--mesh", box, "--tol", "none", "--json", a], capsys)
    assert code == 0, err
    code, _, err = run(["added-mass", box, "--tol", "none", "--json", b], capsys)
    assert code == 0, err
    assert json.loads(a.read_text())["matrix"] == json.loads(b.read_text())["matrix"]
    # a second file, as MESH beside --mesh, is a second body: refused without --bodies separate
    code, _, err = run(["added-mass", "--mesh", box, box], capsys)
    assert code == 2 and "--bodies separate" in err


def test_one_level_ladder_writes_valid_json_and_says_what_to_do(tmp_path, small_sphere, capsys):
    # 80 panels solved whole hold 51 kB; the next level (320 panels, 0.8 MB) is over the 100 kB budget,
    # so the ladder has one level and no estimate
    out_json = tmp_path / "one.json"
    code, out, err = run(["added-mass", small_sphere, "--symmetry", "none", "--max-memory", "100k",
                          "--json", out_json], capsys)
    assert code == 0, err
    assert "no error estimate: one level solved (80 panels)" in out
    assert "a coarser mesh of the same body" in out and "--tol none" in out
    data = strict_json(out_json)
    assert data["error_estimate"] is None
    assert data["convergence"]["relative_error_diagonal"] == [None] * 6
    assert np.all(np.linalg.eigvalsh(np.array(data["M"])) > 0)
    # the result exports (a missing estimate is no estimate, not a broken one)
    code, text, err = run(["export", out_json, "--to", "gazebo"], capsys)
    assert code == 0, err
    assert "<fluid_added_mass>" in text


def test_replanned_fitting_warns_about_a_thin_part_once(monkeypatch):
    # a 1 x 0.5 x 0.01 m plate: its first fitting folds more than the 12-triangle box, so the ladder
    # fits again to a larger budget; the thin-part warning is the used fitting's, not one per plan
    import warnings

    import bem.convergence as convergence
    from hulls.adapt import ThinPartWarning
    from hulls.mesh import validate_hull

    box = trimesh.creation.box(extents=(1.0, 0.5, 0.01))
    plate = validate_hull(box.vertices, box.faces, name="plate")
    budgets = []
    fit = convergence.fit_panels

    def spy(hull, budget, **kwargs):
        budgets.append(budget)
        return fit(hull, budget, **kwargs)

    monkeypatch.setattr(convergence, "fit_panels", spy)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        conv = convergence.converged_added_mass(plate, tol=None, min_levels=2, level_memory=2_000_000)
    thin = [w for w in caught if issubclass(w.category, ThinPartWarning)]
    assert len(budgets) >= 2, "the plan did not fit twice: the test no longer exercises the re-plan"
    assert len(thin) == 1
    assert f"panel budget {budgets[-1]} " in str(thin[0].message)
    assert conv.fitted.panels_after == conv.levels[0].panels


def test_ladder_levels_do_not_repeat_the_inputs_notes():
    # two separate spheres: the input's validation says once that they are one rigid vehicle of two
    # parts; the fitted and refined levels are made from it and said it again, once per level
    import warnings

    from bem.convergence import converged_added_mass
    from hulls.errors import MeshRepairWarning
    from hulls.mesh import validate_hull

    a = trimesh.creation.icosphere(subdivisions=1, radius=0.5)
    b = a.copy()
    b.apply_translation((2.0, 0.0, 0.0))
    both = trimesh.util.concatenate([a, b])
    with warnings.catch_warnings(record=True) as given:
        warnings.simplefilter("always")
        hull = validate_hull(both.vertices, both.faces, name="pair")
    assert [str(w.message) for w in given if issubclass(w.category, MeshRepairWarning)] == [
        "mesh 'pair': solved as one rigid vehicle of 2 separate closed parts: 'part 1', 'part 2'"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        conv = converged_added_mass(hull, tol=None, min_levels=2, level_memory=3_000_000)
    assert [lv.panels for lv in conv.levels] == [160, 640]
    assert conv.finest.hull.n_parts == 2 and "2 separate closed parts" in " ".join(conv.finest.hull.warnings)
    assert not [w for w in caught if issubclass(w.category, MeshRepairWarning)]


def _stacked_cubes(offset, inward=False):
    """Two unit cubes, the second moved by ``offset`` (m): trimesh's boxes, whose touching faces are split
    along crossing diagonals, so the welded file has edges of 4 faces."""
    a = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    b = a.copy()
    b.apply_translation(offset)
    both = trimesh.util.concatenate([a, b])
    faces = both.faces[:, ::-1] if inward else both.faces
    return np.asarray(both.vertices), np.asarray(faces)


@pytest.mark.parametrize("inward", [False, True])
def test_cubes_stacked_face_to_face_are_one_solid(inward):
    import warnings

    from hulls.mesh import validate_hull

    v, f = _stacked_cubes((1.0, 0.0, 0.0), inward)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        hull = validate_hull(v, f, name="stack")
    text = " ".join(str(w.message) for w in caught)
    assert "separated the solids that touch along 4 edges" in text and "boolean union" in text
    # the 2 x 1 x 1 box: the wall between the cubes is gone (area 10, not 12), outward
    assert hull.n_parts == 1
    assert hull.volume == pytest.approx(2.0, rel=1e-12)
    assert hull.area == pytest.approx(10.0, rel=1e-12)
    np.testing.assert_allclose(hull.volume_centroid, [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(hull.bounds, [[-0.5, -0.5, -0.5], [1.5, 0.5, 0.5]], atol=1e-12)


@pytest.mark.parametrize("offset, where", [((1.0, 1.0, 0.0), "an edge"), ((1.0, 1.0, 1.0), "a point")])
def test_cubes_touching_only_along_an_edge_or_a_point_are_refused(offset, where):
    from hulls.mesh import MeshError, validate_hull

    v, f = _stacked_cubes(offset)
    with pytest.raises(MeshError, match="touch only along an edge or at a point .* overlap"):
        validate_hull(v, f, name=f"touching at {where}")


def test_export_in_the_run_carries_the_ladders_error_estimate(tmp_path, capsys):
    # --export of the default run wrote "error estimate: none in the input" although the run made one
    box = tmp_path / "box.stl"
    trimesh.creation.box(extents=(1.0, 0.5, 0.3)).export(box)
    out_json, in_run, later = tmp_path / "b.json", tmp_path / "in_run.sdf", tmp_path / "later.sdf"
    code, _, err = run(["added-mass", box, "--max-memory", "2M", "--json", out_json,
                        "--export", "gazebo", "--export-out", in_run], capsys)
    assert code == 0, err
    assert strict_json(out_json)["error_estimate"] is not None
    code, _, err = run(["export", out_json, "--to", "gazebo", "--out", later], capsys)
    assert code == 0, err

    def estimate_line(path):
        return [line for line in path.read_text().splitlines() if "error estimate" in line]

    assert estimate_line(in_run) == estimate_line(later)
    assert "estimated error <=" in estimate_line(in_run)[0]


def test_a_mesh_as_large_as_the_first_level_is_not_fitted(monkeypatch):
    # the fitting of a mesh that already has the first level's panels could split nothing and only
    # measured the mesh (40 s on 20480 panels, minutes on 200k); it is skipped, the mesh is level 1
    import bem.convergence as convergence
    from hulls.mesh import validate_hull

    ball = trimesh.creation.icosphere(subdivisions=1, radius=0.5)  # 80 panels, solved whole below
    hull = validate_hull(ball.vertices, ball.faces, name="ball")
    calls = []
    monkeypatch.setattr(convergence, "fit_panels", lambda *a, **k: calls.append(a[1]))
    dense = 8 * hull.n_panels ** 2
    # three levels of 80, 320, 1280 panels fit in 16^2 times the 80-panel matrix: level 1 is the mesh
    conv = convergence.converged_added_mass(hull, tol=None, symmetry=None, level_memory=dense * 16 ** 2)
    assert calls == [] and conv.fitted is None
    assert [lv.panels for lv in conv.levels] == [80, 320, 1280]
    assert np.all(np.isfinite(conv.error_estimate))


def test_a_thin_plate_solved_as_given_is_still_warned_about_once():
    # the ladder that does not fit a mesh (already as large as its first level) still measures its thin
    # parts: a 1 m plate 1 cm thick on 1 m panels is tens of percent off, and the user is told so
    import warnings

    import bem.convergence as convergence
    from hulls.adapt import ThinPartWarning
    from hulls.mesh import validate_hull

    plate = trimesh.creation.box(extents=(1.0, 1.0, 0.01))
    hull = validate_hull(plate.vertices, plate.faces, name="plate")
    dense = 8 * hull.n_panels ** 2
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        conv = convergence.converged_added_mass(hull, tol=None, symmetry=None, level_memory=dense * 16 ** 2)
    assert conv.fitted is None and conv.levels[0].panels == hull.n_panels
    thin = [str(w.message) for w in caught if issubclass(w.category, ThinPartWarning)]
    assert len(thin) == 1
    assert "0.01 m thick" in thin[0] and "were not split" in thin[0] and "--thin-sheet" in thin[0]
