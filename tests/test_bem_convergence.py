"""The error estimate from nested flat or smooth refinements (bem.convergence)."""

import warnings

import numpy as np
import pytest
import trimesh

import bem
import hulls
from bem.convergence import ConvergenceError, converged_added_mass, estimate_from_levels, reconstruction_error
from hulls import validate_hull
from hulls.refine import reconstruction_perturbations, refine_flat, refine_smooth
from kirchhoff.lamb import lamb_ellipsoid


def _cube():
    m = trimesh.creation.box((1.0, 1.0, 1.0))
    return validate_hull(m.vertices, m.faces, name="cube")


def test_observed_order_is_one_on_a_smooth_body_and_lower_on_a_cube():
    sphere = converged_added_mass(hulls.sphere(1.0, 320), tol=None, geometry="smooth", max_panels=6000)
    m_order = np.diag(sphere.order)[3:]
    assert np.all(np.abs(m_order - 1.0) < 0.1), m_order  # measured 0.99
    cube = converged_added_mass(_cube(), tol=None, max_panels=3072)
    orders = np.diag(cube.order)
    # a cube's edges and corners: measured 0.37 (J) and 0.57 (M) over 192, 768, 3072 panels
    assert np.all(orders[3:] < 0.75) and np.all(orders[:3] < 0.6), orders
    assert cube.fitted is not None and cube.levels[0].panels == cube.fitted.panels_after


def test_estimate_brackets_the_error_of_a_spheroid_against_lamb():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", hulls.CoarseMeshWarning)
        result = converged_added_mass(hulls.spheroid(2.0, 1.0, 320), tol=None, geometry="smooth", max_panels=6000)
    exact = np.diag(lamb_ellipsoid((2.0, 1.0, 1.0), rho=result.tensor.rho).matrix)
    true = np.abs(np.diag(result.matrix) - exact)
    estimate = np.diag(result.error_estimate)
    terms = result.significant
    assert terms.sum() == 5  # J1 of a body of revolution about x is zero
    # measured: true errors 0.14-0.39 %, the estimate 1.5-2.6 times larger
    assert np.all(true[terms] <= estimate[terms]), (true, estimate)
    assert np.all(estimate[terms] <= 5.0 * true[terms]), (true, estimate)
    assert "smooth geometry, levels 320 -> 1280 -> 5120 panels" in result.summary()


def test_estimate_brackets_the_error_of_a_cube_against_a_finer_ladder():
    result = converged_added_mass(_cube(), tol=None, max_panels=768)
    finer = bem.added_mass(refine_flat(result.finest.hull), symmetry="auto")
    # reference: Richardson with the order measured one level up (48 -> 192 -> 768 -> 3072 panels)
    _, _, _, reference = estimate_from_levels([lv.result.matrix for lv in result.levels[1:]] + [finer.matrix])
    true = np.abs(np.diag(result.matrix) - np.diag(reference))
    estimate = np.diag(result.error_estimate)
    assert np.all(true <= estimate) and np.all(estimate <= 5.0 * true), (true, estimate)


def _l_bracket():
    base, upright = trimesh.creation.box((1.0, 0.8, 0.15)), trimesh.creation.box((0.15, 0.8, 0.8))
    base.apply_translation((0.0, 0.0, 0.075))
    upright.apply_translation((-0.425, 0.0, 0.4))
    m = trimesh.boolean.union([base, upright], engine="manifold")
    return validate_hull(m.vertices, m.faces, name="l_bracket")


def test_two_level_estimate_brackets_a_sharp_edged_body_whose_terms_converge_below_order_one_half():
    # only two levels 80 -> 320 panels fit; the L bracket's J1 and J3 converge at order 0.39-0.41 (reference:
    # Richardson over 320, 1280, 5120), so the order 1/2 once assumed gave 0.77x and 0.63x their error
    result = converged_added_mass(_l_bracket(), tol=None, min_levels=2, max_panels=320)
    assert [lv.panels for lv in result.levels] == [80, 320]
    h, mats = result.finest.hull, [result.finest.result.matrix]
    for _ in range(2):
        h = refine_flat(h)
        mats.append(bem.added_mass(h, symmetry="auto").matrix)
    _, _, asymptotic, reference = estimate_from_levels(mats)
    terms = result.significant
    assert np.all(np.diag(asymptotic)[terms])
    true = np.abs(np.diag(result.matrix) - np.diag(reference))[terms]
    estimate = np.diag(result.error_estimate)[terms]
    assert np.all(true <= estimate) and np.all(estimate <= 5.0 * true), (true, estimate)  # 1.5-4.4x
    assert "order not measured (two levels), 0.25 assumed (sharp edges)" in result.summary()
    # a surface without sharp edges keeps the order 1/2 (3.75x pessimistic at order 1)
    sphere = converged_added_mass(hulls.sphere(1.0, 320), tol=None, min_levels=2, max_panels=1500)
    assert len(sphere.levels) == 2 and sphere.assumed_order == 0.5
    assert "order not measured (two levels), 0.5 assumed" in sphere.summary() and "sharp" not in sphere.summary()


def test_tolerance_stops_the_ladder_and_says_so():
    result = converged_added_mass(hulls.sphere(1.0, 320), tol=0.5, geometry="smooth", max_panels=6000)
    assert result.reached and "tolerance 50 % reached" in result.summary()
    capped = converged_added_mass(_cube(), tol=1e-6, max_panels=768)
    assert not capped.reached and "above max_panels 768" in capped.stop_reason
    assert "tolerance 0.0001 % NOT reached" in capped.summary()


def test_differences_that_barely_shrink_are_estimated_at_the_slowest_order_not_without_bound():
    """Richardson with the measured order, |d2| / (|d1| / |d2| - 1), grows without bound as the ratio nears
    1; below the order 1/4 (slower than any polyhedral edge) the levels are taken as pre-asymptotic, and
    the bound goes from the stalled case's (q = 1) to the formula's at order 1/4, continuous and growing
    with q; a regular sequence is left as it was."""
    from bem.convergence import MIN_ORDER, SAFETY_FACTOR

    def levels(d1, d2):
        return [np.eye(6), np.eye(6) * (1 + d1), np.eye(6) * (1 + d1 + d2)]

    slow = 4.0 ** MIN_ORDER
    barely, _, asymptotic, extrapolated = estimate_from_levels(levels(0.0046, 0.0045))  # order 0.016
    q = 0.0046 / 0.0045
    expected = SAFETY_FACTOR * 0.0045 * (1 + (q - 1) / (slow - 1) * (1 / (slow - 1) - 1))
    assert not asymptotic[0, 0] and barely[0, 0] == pytest.approx(expected)
    assert extrapolated[0, 0] == pytest.approx(1 + 0.0091)  # not extrapolated
    stalled = estimate_from_levels(levels(0.0045, 0.0046))[0]
    assert stalled[0, 0] == pytest.approx(SAFETY_FACTOR * 0.0046)
    # continuous at q = slow: just below it the bound, just above it the formula
    below = estimate_from_levels(levels(0.001 * slow * (1 - 1e-9), 0.001))[0][0, 0]
    above = estimate_from_levels(levels(0.001 * slow * (1 + 1e-9), 0.001))[0][0, 0]
    assert below == pytest.approx(above, rel=1e-6) == pytest.approx(SAFETY_FACTOR * 0.001 / (slow - 1))
    grid = [estimate_from_levels(levels(0.001 * q, 0.001))[0][0, 0] for q in np.linspace(1.001, 1.4, 9)]
    assert np.all(np.diff(grid) > 0)
    regular, order, asymptotic, _ = estimate_from_levels(levels(0.004, 0.002))  # order 1/2
    assert asymptotic[0, 0] and order[0, 0] == pytest.approx(0.5)
    assert regular[0, 0] == pytest.approx(SAFETY_FACTOR * 0.002 / (2.0 - 1.0))


def test_a_settling_oscillation_on_a_sharp_edged_surface_is_reduced_at_the_plate_rim_order():
    """A fast coarse-level term (order 1) of one sign crossing a slow edge term (order 1/4) of the other
    changes the differences' sign and leaves the last one small (the NACA fin's J2, module docstring): the
    first difference reduced at the smooth-body order, |d1| / 4, misses the error left; on a surface with
    sharp edges it is reduced at the plate rim's order 1/2 and brackets it; without sharp edges, as before."""
    from bem.convergence import ASSUMED_ORDER, ASSUMED_ORDER_SHARP, SAFETY_FACTOR

    n = np.array([1.0, 4.0, 16.0])  # panels of the three levels, in units of the first
    values = 1.0 - 1.0 / n + n ** -0.25  # the limit is 1
    mats = [np.eye(6) * v for v in values]
    true = abs(values[-1] - 1.0)
    d1, d2 = np.diff(values)
    assert d1 * d2 < 0.0 and abs(d2) < abs(d1)  # an oscillation that settles
    sharp, _, asymptotic, _ = estimate_from_levels(mats, assumed_order=ASSUMED_ORDER_SHARP)
    assert not asymptotic[0, 0]
    assert sharp[0, 0] == pytest.approx(SAFETY_FACTOR * max(abs(d2), abs(d1) / 2.0))
    assert sharp[0, 0] >= true
    smooth = estimate_from_levels(mats, assumed_order=ASSUMED_ORDER)[0]
    assert smooth[0, 0] == pytest.approx(SAFETY_FACTOR * max(abs(d2), abs(d1) / 4.0))
    assert smooth[0, 0] < true
    # a regular sequence is not touched by the surface's edges
    regular = [np.eye(6), np.eye(6) * 1.004, np.eye(6) * 1.006]
    assert estimate_from_levels(regular, assumed_order=ASSUMED_ORDER_SHARP)[0][0, 0] == pytest.approx(
        estimate_from_levels(regular)[0][0, 0])


def test_bad_arguments_name_the_fix():
    sphere = hulls.sphere(1.0, 200)
    with pytest.raises(ConvergenceError, match="geometry must be one of 'flat', 'smooth'"):
        converged_added_mass(sphere, geometry="round")
    with pytest.raises(ConvergenceError, match="tol must be a relative tolerance between 0 and 1"):
        converged_added_mass(sphere, tol=1.0)
    with pytest.raises(ConvergenceError, match="max_panels must be None or an integer of at least the mesh's"):
        converged_added_mass(sphere, max_panels=10)
    with pytest.raises(ConvergenceError, match="needs two or three tensors"):
        estimate_from_levels([np.eye(6)])


# ------------------------------------------------------------------ kbem added-mass --tol


def _run_cli(argv, capsys):
    from pipelines.cli import main

    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_default_run_reports_the_estimate_table_and_json(tmp_path, capsys):
    import json

    mesh = tmp_path / "cube.stl"
    trimesh.creation.box((1.0, 1.0, 1.0)).export(mesh)
    out_json = tmp_path / "c.json"
    code, out, err = _run_cli(["added-mass", mesh, "--tol", "50%", "--max-panels", 768, "--json", out_json], capsys)
    assert code == 0, err
    assert "error estimate  estimated error <= " in out and "flat geometry, levels 48 -> 192 -> 768 panels" in out
    # the STL's one diagonal per face keeps only D2 of the cube's mirrors: the quads are cut first
    assert "6 flat quads cut at their diagonals' crossing (12 -> 24 panels, the polyhedron unchanged)" in out
    assert "panels fitted to the geometry: 24 -> 48" in out and "panels not fitted" not in out
    data = json.loads(out_json.read_text())
    assert data["convergence"]["panels_input"] == 12 and data["convergence"]["quads_split"] == 6
    estimate = np.array(data["error_estimate"])
    assert estimate.shape == (6, 6) and np.all(estimate >= 0.0)
    assert data["panels"] == 768 and data["convergence"]["levels_panels"] == [48, 192, 768]
    assert data["error_summary"].startswith("estimated error <= ") and data["convergence"]["reached"]
    # the estimate is of the matrix it is written beside: the finest level's tensor
    np.testing.assert_allclose(np.diag(data["matrix"]), data["convergence"]["levels_diagonal"][-1])


def test_cli_tol_none_is_the_plain_solve_and_a_bad_tol_is_refused(tmp_path, capsys):
    import json

    out_json = tmp_path / "s.json"
    code, out, err = _run_cli(["added-mass", "--hull", "sphere", "--panels", 200, "--tol", "none",
                               "--json", out_json], capsys)
    assert code == 0, err
    data = json.loads(out_json.read_text())
    assert "error_estimate" not in data and "error estimate" not in out
    code, _, err = _run_cli(["added-mass", "--hull", "sphere", "--tol", "150%", "--json", tmp_path / "x.json"], capsys)
    assert code == 2 and "--tol must be a relative tolerance like 1% or 0.01" in err
    assert not (tmp_path / "x.json").exists()


def test_cli_flat_default_on_a_round_mesh_names_the_volume_of_its_smooth_surface(tmp_path, capsys):
    """A coarse sphere file: the polyhedron is solved (the default), and the run says how much volume
    the smooth surface through its vertices adds (the inscribed 80-facet icosphere: about 10 %); a
    box file, all creases, gets no such note."""
    import json

    ico = trimesh.creation.icosphere(2)  # 320 facets on the unit sphere
    mesh = tmp_path / "ball.stl"
    ico.export(mesh)
    out_json = tmp_path / "b.json"
    code, out, err = _run_cli(["added-mass", mesh, "--tol", "50%", "--max-panels", 1280, "--json", out_json], capsys)
    assert code == 0, err
    change = json.loads(out_json.read_text())["convergence"]["smooth_surface_volume_change"]
    sphere_gap = 4.0 / 3.0 * np.pi / ico.volume - 1.0  # what a perfect reconstruction would add
    assert 0.5 * sphere_gap < change < 1.2 * sphere_gap, (change, sphere_gap)
    assert f"holds {100 * change:.2g} % more volume" in out and "--geometry smooth" in out
    box = tmp_path / "box.stl"
    trimesh.creation.box((1.0, 1.0, 1.0)).export(box)
    code, out, err = _run_cli(["added-mass", box, "--tol", "50%", "--max-panels", 768], capsys)
    assert code == 0, err
    assert "more volume" not in out


def test_smooth_ladder_of_a_mesh_is_not_fitted_flat_first():
    """Flat splits would pin the smooth surface to the facets: the smooth ladder starts at the mesh."""
    cyl = trimesh.creation.cylinder(radius=0.5, height=3.0, sections=16)
    hull = validate_hull(cyl.vertices, cyl.faces, name="cylinder16")
    conv = converged_added_mass(hull, tol=None, geometry="smooth", max_panels=4 * 16 * hull.n_panels)
    assert conv.fitted is None and conv.levels[0].panels == hull.n_panels
    circle_gap = np.pi / (8.0 * np.sin(np.pi / 8.0)) - 1.0  # circle over its inscribed 16-gon: 2.6 %
    gained = conv.finest.hull.volume / hull.volume - 1.0
    assert 0.4 * circle_gap < gained < 1.05 * circle_gap, (gained, circle_gap)


# ------------------------------------------------------------------ the memory budget of the levels


def test_a_mesh_that_folds_gets_finer_levels_in_the_same_memory():
    """Levels are limited by the memory of their solve: a cube folded on its symmetry holds about
    8 N^2 / k bytes, so it is fitted to a larger first level than the same cube solved whole."""
    budget = 8 * 600**2  # a dense 600-panel matrix
    folded = converged_added_mass(_cube(), tol=None, min_levels=2, level_memory=budget)
    whole = converged_added_mass(_cube(), tol=None, min_levels=2, level_memory=budget, symmetry=None)
    assert folded.quads is not None and folded.quads.panel_order_after == 48  # the 12-triangle cube: Oh again
    assert whole.quads is None
    assert all(lv.result.diagnostics.method.startswith("symmetric") for lv in folded.levels[1:])
    assert whole.levels[-1].panels <= 600 < folded.levels[-1].panels
    for conv in (folded, whole):
        assert bem.solver.solve_memory_bytes(conv.levels[-1].hull, symmetry=None if conv is whole else "auto") \
            <= budget


def test_the_ladder_says_when_the_memory_stops_it():
    conv = converged_added_mass(_cube(), tol=1e-6, level_memory=8 * 400**2, symmetry=None)
    assert not conv.reached and conv.stop_reason.startswith("memory budget: the next level")
    assert "above 0.00128 GB" in conv.stop_reason
    with pytest.raises(ConvergenceError, match="level_memory must be a positive number of bytes"):
        converged_added_mass(_cube(), level_memory=0)


def test_levels_are_limited_by_their_assembly_work_too():
    """A folded level holds about N^2 / k^2 but assembles N^2 / k influences: with memory to spare the
    work budget stops the ladder (and plans the first level), in kernel evaluations."""
    work = 300**2  # a dense 300-panel assembly
    conv = converged_added_mass(_cube(), tol=1e-6, level_work=work)
    assert not conv.reached and conv.stop_reason.startswith("work budget: the next level")
    for lv in conv.levels:
        assert bem.solver.solve_plan(lv.hull).kernel_evaluations <= work
    finest = bem.solver.solve_plan(conv.levels[-1].hull)
    # Oh is folded on an abelian subgroup of order 8 (C4h or D2h: characters are 1D)
    assert finest.group_order == 8 and finest.kernel_evaluations == -(-conv.levels[-1].panels ** 2 // 8)
    assert 16 * finest.kernel_evaluations > work  # the next level would have been over it
    with pytest.raises(ConvergenceError, match="level_work must be a positive number of kernel evaluations"):
        converged_added_mass(_cube(), level_work=-1)


def test_a_level_that_runs_out_of_memory_keeps_the_levels_solved():
    """The memory plan can be wrong (another process took the memory): the levels already solved are the
    user's result, with the estimate they give and a stop reason that says what happened."""
    from bem.errors import InsufficientMemoryError

    def solver(h):
        if h.n_panels > 200:
            raise InsufficientMemoryError("2.1 GB needed, 1.0 GB free")
        return bem.added_mass(h, symmetry=None)

    conv = converged_added_mass(_cube(), tol=1e-6, solver=solver, fit=False)  # 12, 48, 192, then 768 panels
    assert [lv.panels for lv in conv.levels] == [12, 48, 192] and np.all(np.isfinite(conv.error_estimate))
    assert conv.stop_reason.startswith("out of memory solving the next level") and "1.0 GB free" in conv.stop_reason
    with pytest.raises(MemoryError):
        converged_added_mass(_cube(), tol=1e-6, solver=lambda h: solver(refine_flat(h, 3)), fit=False)


def test_ctrl_c_during_a_level_keeps_the_levels_solved(tmp_path, capsys, monkeypatch):
    """Ctrl-C in the middle of a long ladder: the levels already solved are the user's (the estimate they
    give, written to --json), the stop reason says so, and the command exits 130 as for any Ctrl-C."""
    import json

    import bem.convergence

    def solver(h):
        if h.n_panels > 200:
            raise KeyboardInterrupt
        return bem.added_mass(h, symmetry=None)

    conv = converged_added_mass(_cube(), tol=1e-6, solver=solver, fit=False)  # 12, 48, 192, then Ctrl-C
    assert conv.interrupted and [lv.panels for lv in conv.levels] == [12, 48, 192]
    assert np.all(np.isfinite(conv.error_estimate))
    assert conv.stop_reason.startswith("interrupted (Ctrl-C) while solving the next level (768 panels)")
    with pytest.raises(KeyboardInterrupt):  # nothing solved yet: the interrupt is the user's, as usual
        converged_added_mass(_cube(), tol=1e-6, solver=lambda h: solver(refine_flat(h, 3)), fit=False)

    original, solved = bem.convergence.added_mass, []

    def interrupted_at_the_third_level(h, **kwargs):
        if len(solved) == 2:
            raise KeyboardInterrupt
        solved.append(h.n_panels)
        return original(h, **kwargs)

    monkeypatch.setattr(bem.convergence, "added_mass", interrupted_at_the_third_level)
    mesh, out_json = tmp_path / "cube.stl", tmp_path / "cube.json"
    trimesh.creation.box((1.0, 1.0, 1.0)).export(mesh)
    code, out, err = _run_cli(["added-mass", mesh, "--max-panels", 768, "--json", out_json], capsys)
    assert code == 130 and "interrupted; the levels solved before it are reported and written" in err
    assert "interrupted (Ctrl-C) while solving the next level (768 panels)" in out
    data = json.loads(out_json.read_text())
    assert data["convergence"]["levels_panels"] == solved == [48, 192]
    assert data["convergence"]["stop_reason"].startswith("interrupted (Ctrl-C)")


def _as_file(vertices, faces, name):
    """A mesh as a user's file gives it: vertices and faces, no generator behind the ladder."""
    return validate_hull(np.array(vertices), np.array(faces), name=name)


def test_reconstruction_error_is_zero_on_a_cube_and_absent_on_the_flat_geometry():
    """A cube's smooth surface is the cube (90-degree creases, flat faces): nothing is uncertain."""
    assert reconstruction_perturbations(_cube()) == []
    smooth = converged_added_mass(_cube(), tol=None, geometry="smooth", max_panels=768)
    assert np.array_equal(smooth.reconstruction_error, np.zeros((6, 6)))
    assert "reconstructed surface's own error 0 %" in smooth.summary()
    two = converged_added_mass(_cube(), tol=None, geometry="smooth", min_levels=2, max_panels=768)
    assert two.reconstruction_error is None and "not including the reconstructed" in two.summary()
    flat = converged_added_mass(_cube(), tol=None, min_levels=2, max_panels=768)
    assert flat.reconstruction_error is None and "reconstructed" not in flat.summary()


def test_reconstruction_error_of_a_sphere_file_shrinks_at_the_arc_order():
    """On a sphere the normals are near exact and the quadratic arc's error, h^4, is left: 16x per 4x
    panels asymptotically (measured on icosphere files, M terms: 9.4x from 320 to 1280 facets, 21x from
    1280 to 5120)."""
    def recon(subdivisions):
        ico = trimesh.creation.icosphere(subdivisions)
        hull = _as_file(ico.vertices, ico.faces, "ball")
        a1 = bem.added_mass(refine_smooth(hull)).matrix
        return np.diag(reconstruction_error(hull, a1, bem.added_mass))[3:]

    coarse, fine = recon(2), recon(3)
    assert np.all(coarse > 0.0) and np.all(coarse / fine > 6.0), (coarse, fine)
    mass = 1025.0 * 2.0 / 3.0 * np.pi  # rho V / 2 of the unit sphere
    assert np.all(coarse < 2e-3 * mass), coarse / mass  # measured 0.065 % on the 320-facet file


def test_total_estimate_brackets_a_coarse_ellipsoid_file_where_the_ladder_alone_does_not():
    """The 320-panel (3, 1, 0.5) ring mesh as a file: its smooth surface is 9.5 % off Lamb in J2 while the
    ladder converges to it (ladder estimate / true error 0.06-0.59); the total brackets every term
    (measured 1.14-21, benchmarks/bench_reconstruction.py)."""
    mesh = hulls.ellipsoid((3.0, 1.0, 0.5), 320)
    hull = _as_file(mesh.vertices, mesh.faces, "ellipsoid_file")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", hulls.CoarseMeshWarning)
        result = converged_added_mass(hull, tol=None, geometry="smooth", max_panels=6000)
    exact = np.diag(lamb_ellipsoid((3.0, 1.0, 0.5), rho=result.tensor.rho).matrix)
    true = np.abs(np.diag(result.matrix) - exact)
    total = np.diag(result.error_estimate)
    ladder = total - np.diag(result.reconstruction_error)
    terms = result.significant
    assert np.any(ladder[terms] < 0.7 * true[terms]), (ladder, true)
    assert np.all(total[terms] >= true[terms]), (total, true)
    assert "of which the reconstructed surface's own error" in result.summary()


def test_the_cli_table_marks_the_terms_not_in_their_asymptotic_range():
    from dataclasses import replace

    from pipelines.cmd_added_mass import _estimate_lines

    conv = converged_added_mass(_cube(), tol=None, fit=False, symmetry=None)  # 12, 48, 192 panels
    asymptotic = np.ones((6, 6), dtype=bool)
    asymptotic[4, 4] = False
    lines = _estimate_lines(replace(conv, asymptotic=asymptotic))
    rows = {line.split()[0]: line for line in lines if line.startswith("  J") or line.startswith("  M")}
    assert [name for name, line in rows.items() if "*" in line] == ["M2"]
    assert any(line.startswith("  * not in the asymptotic range") for line in lines)
    plain = _estimate_lines(replace(conv, asymptotic=np.ones((6, 6), dtype=bool)))
    assert not any("*" in line for line in plain)
