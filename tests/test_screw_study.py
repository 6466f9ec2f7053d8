"""The chapter-6 study (pipelines.screw_study): which entries of D matter, the delta paths, the BEM screw."""

import numpy as np
import pytest

from kirchhoff.vehicle import underwater_screw
from pipelines.screw_study import (bem_screw, delta_paths, distance_per_turn, gearing_sweep,
                                   predicted_distance_per_turn, propulsion_run)

DT = 0.02


def test_consistent_screw_goes_2pi_D3_over_M_per_turn():
    v = underwater_screw()
    run = propulsion_run(v, 12.0, DT)
    total, forward = distance_per_turn(run)
    # hand value: 2 pi D_axial / (M_hull + M_rotors + M_fluid_axial) = 2 pi 0.9 / (5 + 30 + 10)
    assert np.isclose(forward, 2 * np.pi * 0.9 / 45.0, rtol=1e-6)
    assert np.isclose(total, forward, rtol=1e-9)
    assert np.allclose(predicted_distance_per_turn(v), [-2 * np.pi * 0.9 / 45.0, 0, 0], atol=1e-15)


def _rows(reading, name):
    rows = gearing_sweep(10.0, DT, values={name: (0.5, 1.0, 2.0)})
    return [r for r in rows if r["reading"] == reading and r["parameter"] == name]


def test_only_the_axial_entry_is_the_gearing():
    """Consistent reading: D3 (axial) scales the distance per turn linearly; D1 and delta do nothing."""
    rows = gearing_sweep(10.0, DT, values={"D1": (0.5, 2.0), "D3": (0.45, 1.8), "delta": (-0.8, 0.8)})
    by = {(r["reading"], r["parameter"], r["value"]): r for r in rows}
    for p, (a, b) in (("D1", (0.5, 2.0)), ("delta", (-0.8, 0.8))):
        assert by[("consistent", p, a)]["forward_per_turn"] == pytest.approx(by[("consistent", p, b)]["forward_per_turn"], rel=1e-9)
    assert by[("consistent", "D3", 1.8)]["forward_per_turn"] == pytest.approx(4 * by[("consistent", "D3", 0.45)]["forward_per_turn"], rel=1e-6)
    # As printed (tensor frozen, or turning with the shell): D1 = D[0, 0] is the gearing, D3 does nothing (the thesis' finding).
    # Tolerance 1e-3: the roll transient left by the regulator turns the oblique drift a little (frozen), and
    # G(q) wobbles at the spin frequency over a window of a non-whole number of turns (rotating).
    for reading, tol in (("as_printed", 1e-3), ("as_printed_rotating", 1e-3)):
        assert by[(reading, "D1", 2.0)]["forward_per_turn"] == pytest.approx(4 * by[(reading, "D1", 0.5)]["forward_per_turn"], rel=tol)
        assert by[(reading, "D3", 0.45)]["forward_per_turn"] == pytest.approx(by[(reading, "D3", 1.8)]["forward_per_turn"], rel=tol)
        # forward: 2 pi D1 / (M_xx fluid 15 + 35 kg)
        assert by[(reading, "D1", 2.0)]["forward_per_turn"] == pytest.approx(2 * np.pi * 2.0 / 50.0, rel=tol)
    # frozen as printed: delta drives it sideways, |d| per turn = 2 pi sqrt(D1^2 + delta^2) / 50
    assert by[("as_printed", "delta", 0.8)]["per_turn"] == pytest.approx(2 * np.pi * np.hypot(1.0, 0.8) / 50.0, rel=1e-3)


def test_delta_paths_figure_6_6():
    cases = delta_paths(12.0, DT)
    get = {(c.reading, c.delta, c.roll_regulated): c for c in cases}
    # consistent symmetric tensor, hull free to roll: straight for every delta, the same path
    for d in (0.8, -0.8):
        assert np.allclose(get[("consistent", d, False)].com, get[("consistent", 0.0, False)].com, atol=1e-12)
    assert get[("consistent", 0.0, False)].lateral_max < 1e-12
    # as printed, hull rolling: delta = 0 straight, delta != 0 a helix, -delta its image under (x, -y, -z)
    assert get[("as_printed", 0.0, False)].lateral_max < 1e-12
    plus, minus = get[("as_printed", 0.8, False)], get[("as_printed", -0.8, False)]
    assert plus.lateral_max > 0.05
    assert np.allclose(minus.com, plus.com * [1, -1, -1], atol=1e-10)
    for c in cases:
        assert c.impulse_drift < 1e-11


def test_bem_chiral_shell_self_propels_and_its_mirror_twin_goes_the_other_way():
    right = bem_screw(twist_deg=180.0, panels=1500, duration=8.0, dt=DT)
    left = bem_screw(twist_deg=-180.0, panels=1500, duration=8.0, dt=DT)
    assert abs(right.D_axial) > 1.0  # kg m: a chiral body couples spin and thrust
    assert right.D_axial == pytest.approx(-left.D_axial, rel=0.01)  # mirror image: D -> -S D S
    assert abs(right.delta) < 1e-8 * abs(right.D_axial) + 1e-12  # D_k symmetry about the centre: delta = 0
    assert right.projection_residual < 1e-6
    assert right.forward_per_turn == pytest.approx(right.predicted_forward_per_turn, rel=1e-3)
    assert np.sign(right.forward_per_turn) == -np.sign(left.forward_per_turn)
    assert abs(right.forward_per_turn) > 0.01
    assert right.run.impulse_drift() < 1e-9


def test_as_printed_sideways_drift_is_fixed_in_the_rolling_hull():
    """Why the as-printed delta path is a helix: the drift direction (1, -delta/D1, 0) is fixed in the hull
    (v = -M^-1 D^T e_x qdot), and the hull rolls (no regulator), so the path winds about x."""
    run = propulsion_run(underwater_screw(delta=0.8, reading="as_printed"), 12.0, DT, roll_gain=None)
    R = run.poses[:, :3, :3]
    roll = np.unwrap(np.arctan2(R[:, 2, 1], R[:, 1, 1]))
    assert abs(roll[-1] - roll[int(len(roll) / 4)]) > 0.5  # the hull spins
    assert np.allclose(run.Omega[:, 1:3], 0.0, atol=1e-10)  # ... only about x
    k = len(run.times) // 4
    v_in = np.einsum("nij,nj->ni", R, run.Omega[:, 3:])  # inertial velocity of O (= of the centre of mass)
    drift = np.unwrap(np.arctan2(v_in[k:, 2], v_in[k:, 1]))
    assert np.allclose(drift - drift[0], roll[k:] - roll[k], atol=1e-9)
    assert np.allclose(run.Omega[k:, 4] / run.Omega[k:, 3], -0.8 / 1.0, rtol=1e-9)


@pytest.mark.parametrize("argv, words", [
    (["--panels", "0"], "--panels 0: screw_shell: parameter 'panels' must be at least 40, got 0"),
    (["--panels", "-3"], "--panels -3: screw_shell: parameter 'panels' must be at least 40"),
    (["--no-bem", "--panels", "500"], "--panels 500 sets the BEM screw shell of part 4, which --no-bem skips"),
    (["--out", "{tmp}/missing"], "missing does not exist; give an existing folder for the PNGs"),
    (["--out", "{tmp}/a_file"], "a_file is a file, not a folder"),
])
def test_study_arguments_are_checked_before_any_run(tmp_path, capsys, monkeypatch, argv, words):
    import pipelines.screw_study as study

    def no_run(*_, **__):
        raise AssertionError("the study started before checking its arguments")

    monkeypatch.setattr(study, "propulsion_run", no_run)
    (tmp_path / "a_file").write_text("x")
    out = ["--out", str(tmp_path)] if "--out" not in argv else []
    assert study.main([a.format(tmp=tmp_path) for a in argv] + out + ["--quick"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("screw_study: error: ") and words in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # no PNG
