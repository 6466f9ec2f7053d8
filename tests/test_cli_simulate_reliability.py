"""`kbem simulate`: scenario values that are not what they look like are refused, Ctrl-C keeps the run so far,
a diverged run keeps (and reports) the time it reached.
"""

import dataclasses
import json

import numpy as np
import pytest

from kirchhoff.vehicle_sim import simulate
from pipelines.cli import main
from pipelines.scenario import UNDERWATER_SCREW_TOML, ScenarioError, example_scenario, parse_scenario


def _one_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("kbem: error: ") and "Traceback" not in err, err
    return lines[0]


def _scenario_file(tmp_path, old, new):
    assert old in UNDERWATER_SCREW_TOML
    path = tmp_path / "s.toml"
    path.write_text(UNDERWATER_SCREW_TOML.replace(old, new, 1))
    return path


def test_true_is_not_a_torque_level(tmp_path, capsys):
    path = _scenario_file(tmp_path, "level = 1.0                      # N m", "level = true")
    assert main(["simulate", str(path), "--duration", "1"]) == 2
    line = _one_error(capsys)
    assert "actuators[2].level" in line and "expected a number, got true" in line


def test_a_rigid_inertia_no_body_can_have_is_refused(tmp_path, capsys):
    path = _scenario_file(tmp_path, "inertia = [5.0, 10.0, 10.0]", "inertia = [100.0, 1.0, 1.0]")
    assert main(["simulate", str(path), "--duration", "1"]) == 2
    line = _one_error(capsys)
    assert "hull.rigid.inertia" in line
    assert "the largest, 100, exceeds the sum of the other two, 2 (I_1 <= I_2 + I_3 for every body)" in line
    # a flat body (a disc: I_axis = I_1 + I_2) is at the limit and allowed
    parse_scenario(UNDERWATER_SCREW_TOML.replace("inertia = [5.0, 10.0, 10.0]", "inertia = [20.0, 10.0, 10.0]"))
    with pytest.raises(ScenarioError, match="one is negative"):
        parse_scenario(UNDERWATER_SCREW_TOML.replace("inertia = [5.0, 10.0, 10.0]", "inertia = [-1.0, 10.0, 10.0]"))


@pytest.mark.parametrize("rho", [-5.0, 0.0, True])
def test_a_json_tensor_with_a_density_that_is_not_positive_is_refused(rho, tmp_path, capsys):
    tensor = tmp_path / "fluid.json"
    tensor.write_text(json.dumps({"order": "seed", "rho": rho, "point": [0.0, 0.0, 0.0],
                                  "matrix": np.diag([1.3, 2.4, 2.4, 10.0, 15.0, 15.0]).tolist()}))
    fluid = ('J = [[1.3, 0.0, 0.0], [0.0, 2.4, 0.0], [0.0, 0.0, 2.4]]    # kg m^2\n'
             'D = [[0.9, 0.0, 0.0], [0.0, 1.0, -0.8], [0.0, 0.8, 1.0]]   # kg m\n'
             'M = [[10.0, 0.0, 0.0], [0.0, 15.0, 0.0], [0.0, 0.0, 15.0]] # kg\n')
    path = _scenario_file(tmp_path, fluid, 'json = "fluid.json"\n')
    assert main(["simulate", str(path), "--duration", "1"]) == 2
    line = _one_error(capsys)
    assert "rho must be a positive density in kg/m^3" in line and str(tensor) in line


class _CtrlC:
    """A progress callback that presses Ctrl-C once the simulated time passes ``at`` s."""

    def __init__(self, at):
        self.at = at

    def __call__(self, t):
        if t > self.at:
            raise KeyboardInterrupt


@pytest.mark.parametrize("method", ["rk4", "dop853"])
def test_ctrl_c_keeps_the_run_so_far_exactly(method):
    s = example_scenario("underwater-screw")
    kwargs = dict(duration=20.0, dt=0.01, method=method, output_every=10)
    full = simulate(s.vehicle, s.actuators, **kwargs)
    cut = simulate(s.vehicle, s.actuators, progress=_CtrlC(6.0), **kwargs)
    assert full.status == "completed" and cut.status == "interrupted"
    assert 5.0 < cut.times[-1] < 20.0 and "Interrupted (Ctrl-C) at t = " in cut.message
    n = len(cut.times)
    # what was kept is the uninterrupted run's first n samples, bit for bit
    np.testing.assert_array_equal(cut.times, full.times[:n])
    np.testing.assert_array_equal(cut.Omega, full.Omega[:n])
    np.testing.assert_array_equal(cut.poses, full.poses[:n])


def test_ctrl_c_in_kbem_simulate_writes_the_run_so_far(tmp_path, monkeypatch, capsys):
    import pipelines.scenario as scenario_module

    def interrupted(*args, **kwargs):
        kwargs["progress"] = _CtrlC(3.0)
        return simulate(*args, **kwargs)

    monkeypatch.setattr(scenario_module, "simulate", interrupted)
    out = tmp_path / "run.npz"
    code = main(["simulate", "--example", "underwater-screw", "--duration", "20", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 130
    assert "simulated time" in captured.out and "of 20 s (interrupted)" in captured.out
    assert "kbem: interrupted at t = " in captured.err and "the run up to then is written" in captured.err
    with np.load(out) as npz:
        assert 2.0 < npz["times"][-1] < 20.0 and str(npz["status"]) == "interrupted"


def test_a_diverged_run_keeps_its_last_finite_state_and_says_when(tmp_path):
    """A stiff joint PD (omega dt = 40, far past RK4's stability limit 2.8) blows up; with output_every far
    larger than the steps it survives, the run used to keep only t = 0."""
    s = example_scenario("underwater-screw")
    from kirchhoff.actuators import JointPD

    pd = JointPD(joint="pitch_rotor", kp=1.6e5, kd=0.0, q_ref=1.0)  # omega = sqrt(kp / 2 kg m^2) = 283 rad/s
    run = simulate(s.vehicle, [pd], duration=100.0, dt=0.1, output_every=1000)
    assert run.status == "diverged"
    t_nan = float(run.message.split("at t = ")[1].split(" s")[0])
    assert 0.0 < run.times[-1] == pytest.approx(t_nan - 0.1)  # the step before the state became NaN/inf
    assert np.all(np.isfinite(run.Omega)) and np.all(np.isfinite(run.q))
    from pipelines.cmd_simulate import summary_table

    table = summary_table(dataclasses.replace(s, duration=100.0), run)
    assert f"simulated time         {run.times[-1]:.6g} s of 100 s (diverged)" in table
