"""Scenario files (pipelines.scenario) and `kbem simulate` (pipelines.cmd_simulate)."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from kirchhoff.vehicle import underwater_screw
from pipelines.cli import main
from pipelines.scenario import UNDERWATER_SCREW_TOML, ScenarioError, example_scenario, load_scenario, parse_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "underwater_screw.toml"

SMALL = """\
[vehicle]
name = "small"

[hull.rigid]
mass = 4.0
inertia = [1.0, 2.0, 2.0]

[hull.fluid]
matrix = [[0.2, 0, 0, 0, 0, 0], [0, 0.5, 0, 0, 0, 0.1], [0, 0, 0.5, 0, 0, 0],
          [0, 0, 0, 1.0, 0, 0], [0, 0, 0, 0, 3.0, 0], [0, 0.1, 0, 0, 0, 3.0]]

[[bodies]]
name = "rotor"
joint = "revolute"
axis = [1.0, 0.0, 0.0]
[bodies.rigid]
mass = 1.0
inertia = [0.5, 0.3, 0.3]

[[bodies]]
name = "slider"
joint = "prismatic"
axis = [1.0, 0.0, 0.0]
[bodies.rigid]
J = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]
D = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]
M = [[2.0, 0, 0], [0, 2.0, 0], [0, 0, 2.0]]

[[actuators]]
type = "sine"
joint = "slider"
amplitude = 1.0
frequency = 0.5

[[actuators]]
type = "step"
joint = "rotor"
level = 0.2
time = 0.5

[initial]
velocity = [0.1, 0.0, 0.0]
[initial.qdot]
rotor = 1.0

[simulation]
integrator = "rk4"
duration = 2.0
dt = 0.01
output_every = 5
"""


def _line_of(text: str, line: str, after: int = 0) -> int:
    lines = text.splitlines()
    for i in range(after, len(lines)):
        if lines[i].strip().startswith(line):
            return i + 1
    raise AssertionError(f"{line!r} not in the text")


def test_example_file_is_the_builtin_example_and_the_chapter6_vehicle():
    assert EXAMPLE.read_text() == UNDERWATER_SCREW_TOML
    s = load_scenario(EXAMPLE)
    builtin = example_scenario("underwater-screw")
    q = np.array([0.3, 1.0, -2.0, 0.5])
    assert np.allclose(s.vehicle.mass_matrix(q), underwater_screw(reading="consistent").mass_matrix(q), atol=1e-14)
    assert np.allclose(builtin.vehicle.mass_matrix(q), s.vehicle.mass_matrix(q))
    assert [type(a).__name__ for a in s.actuators] == ["Pulse", "RollRegulator", "PulseTrain", "Pulse"]
    assert s.duration == 60.0 and s.dt == 0.01 and s.integrator == "rk4"


def test_small_scenario_parses_every_tensor_form_and_initial_state():
    s = parse_scenario(SMALL, "small.toml")
    v = s.vehicle
    assert v.joint_names == ("rotor", "slider")
    assert np.isclose(v.total_mass, 7.0)
    assert np.allclose(s.qdot0, [1.0, 0.0]) and np.allclose(s.Omega0, [0, 0, 0, 0.1, 0, 0])
    G = v.mass_matrix(np.zeros(2))
    assert np.isclose(G[6, 6], 0.5) and np.isclose(G[7, 7], 2.0)
    assert np.isclose(G[3, 3], 4.0 + 1.0 + 2.0 + 1.0)  # masses + fluid M_xx
    assert s.body_meshes == {} and s.hull_mesh is None  # numbers only: nothing to draw but the generic shapes


@pytest.mark.parametrize("old, new, field, message", [
    ("duration = 2.0", "", "simulation.duration", "missing; add `duration = <number>`"),
    ("duration = 2.0", "duration = -1.0", "simulation.duration", "must be > 0, got -1.0"),
    ('joint = "prismatic"', 'joint = "hinge"', "bodies[1].joint",
     "unknown joint type 'hinge'; expected one of revolute, prismatic, locked"),
    ("axis = [1.0, 0.0, 0.0]\n[bodies.rigid]\nJ", 'axis = "x"\n[bodies.rigid]\nJ', "bodies[1].axis",
     r"expected numbers of shape \(3,\), got 'x'"),
    ('type = "sine"', 'type = "sawtooth"', "actuators[0].type",
     "unknown actuator type 'sawtooth'; expected one of constant, step, pulse"),
    ("joint = \"rotor\"\nlevel", "joint = \"propeller\"\nlevel", "actuators[1].joint",
     "no movable joint named 'propeller'; the joints are rotor, slider"),
    ("M = [[2.0, 0, 0], [0, 2.0, 0], [0, 0, 2.0]]", "M = [[2.0, 0, 0], [0, -2.0, 0], [0, 0, 2.0]]",
     "bodies[1].rigid", "not positive semi-definite"),
    ("mass = 4.0", 'mass = "heavy"', "hull.rigid.mass", "expected a number, got str 'heavy'"),
    ("frequency = 0.5", "frequency = 0.5\nfrequncy = 1.0", "actuators[0].frequncy", "unknown field 'frequncy'"),
    ("level = 0.2", "", "actuators[1].level", "missing; a 'step' actuator needs"),
    ("rotor = 1.0", "wheel = 1.0", "initial.qdot.wheel", "no movable joint named 'wheel'"),
    ("dt = 0.01", "dt = 0.3", "simulation.dt", "not a whole number of steps"),
])
def test_bad_scenarios_name_field_and_line(old, new, field, message):
    assert old in SMALL
    text = SMALL.replace(old, new, 1)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, "bad.toml")
    msg = str(info.value)
    m = re.match(r"bad\.toml line (\d+): field (\S+): (.*)", msg, re.S)
    assert m, msg
    assert m.group(2) == field
    assert re.search(message, m.group(3)), msg
    # the line is that of the offending key, or of its table when the key is missing
    key = field.split(".")[-1]
    lines = text.splitlines()
    line = int(m.group(1))
    if new and key in new:
        assert lines[line - 1].strip().startswith(key.split("[")[0]), (line, lines[line - 1])
    else:
        assert lines[line - 1].startswith("["), (line, lines[line - 1])


def test_toml_syntax_error_has_the_line():
    text = SMALL.replace("mass = 4.0", "mass = = 4.0")
    with pytest.raises(ScenarioError, match=rf"bad.toml line {_line_of(text, 'mass = =')}: not valid TOML"):
        parse_scenario(text, "bad.toml")


def test_missing_table_and_non_spd_fluid_tensor():
    text = SMALL.replace("[simulation]", "[simulatio]")
    with pytest.raises(ScenarioError, match=rf"line {_line_of(text, '[simulatio]')}: field simulatio: unknown field"):
        parse_scenario(text, "bad.toml")
    text = SMALL.replace("[0, 0, 0, 1.0, 0, 0]", "[0, 0, 0, -1.0, 0, 0]")
    with pytest.raises(ScenarioError, match=rf"line {_line_of(text, '[hull.fluid]')}: field hull.fluid: .*not positive semi-definite"):
        parse_scenario(text, "bad.toml")


def test_tensor_from_stored_added_mass_json(tmp_path):
    J = np.diag([0.2, 0.5, 0.5])
    M = np.diag([1.0, 3.0, 3.0])
    matrix = np.block([[J, np.zeros((3, 3))], [np.zeros((3, 3)), M]])
    (tmp_path / "hull.json").write_text(json.dumps({"rho": 1025.0, "point": [0, 0, 0], "order": "seed",
                                                     "matrix": matrix.tolist()}))
    start = SMALL.index("[hull.fluid]")
    end = SMALL.index("[[bodies]]")
    text = SMALL[:start] + '[hull.fluid]\njson = "hull.json"\n\n' + SMALL[end:]
    (tmp_path / "s.toml").write_text(text)
    s = load_scenario(tmp_path / "s.toml")
    assert np.isclose(s.vehicle.mass_matrix(np.zeros(2))[4, 4], 4.0 + 1.0 + 2.0 + 3.0)
    (tmp_path / "hull.json").write_text(json.dumps({"J": J.tolist()}))
    with pytest.raises(ScenarioError, match=rf"line {_line_of(text, 'json =')}: field hull.fluid.json: .*not a `kbem added-mass --json` result"):
        load_scenario(tmp_path / "s.toml")


def test_cli_simulate_writes_npz_and_png_and_conserves(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SMALL)
    rc = main(["simulate", str(tmp_path / "s.toml"), "--out", str(tmp_path / "run.npz"),
               "--plot", str(tmp_path / "run.png")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "max |impulse drift|" in out and "simulated s per wall s" in out
    data = np.load(tmp_path / "run.npz")
    assert data["poses"].shape == (41, 4, 4)
    assert list(data["joint_names"]) == ["rotor", "slider"]
    assert np.abs(data["impulse"] - data["impulse"][0]).max() < 1e-10
    assert np.abs(data["energy"] - data["energy"][0] - data["motor_work"]).max() < 1e-8
    assert (tmp_path / "run.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_bad_scenario_exit_code_2_and_nothing_written(tmp_path, capsys):
    text = SMALL.replace('joint = "prismatic"', 'joint = "hinge"')
    (tmp_path / "s.toml").write_text(text)
    rc = main(["simulate", str(tmp_path / "s.toml"), "--out", str(tmp_path / "run.npz")])
    assert rc == 2
    err = capsys.readouterr().err
    line = _line_of(text, 'joint = "hinge"')
    assert f"line {line}: field bodies[1].joint: unknown joint type 'hinge'" in err
    assert not (tmp_path / "run.npz").exists()
    assert main(["simulate", "--example", "no-such"]) == 2
    assert "Unknown example 'no-such'; the built-in examples are underwater-screw" in capsys.readouterr().err


def test_cli_builtin_example_propels_forward(tmp_path, capsys):
    rc = main(["simulate", "--example", "underwater-screw", "--duration", "8", "--out", str(tmp_path / "r.npz")])
    assert rc == 0
    d = np.load(tmp_path / "r.npz")
    assert d["com"][-1, 0] > 0.2
    assert np.abs(d["com"][:, 1:]).max() < 1e-12  # no steering before t = 10 s: straight


def test_fluid_tensor_from_a_generated_hull_through_the_bem(tmp_path):
    """[hull.fluid] generator = "sphere": the BEM tensor, M = rho V / 2 (to discretisation error), J = D = 0."""
    start = SMALL.index("[hull.fluid]")
    end = SMALL.index("[[bodies]]")
    text = SMALL[:start] + ('[hull.fluid]\ngenerator = "sphere"\npanels = 600\nrho = 1000.0\n'
                            '[hull.fluid.params]\nradius = 0.2\n\n') + SMALL[end:]
    s = parse_scenario(text, "bem.toml")
    G = s.vehicle.mass_matrix(np.zeros(2))
    added = G[3, 3] - (4.0 + 1.0 + 2.0)
    exact = 1000.0 * 4 / 3 * np.pi * 0.2**3 / 2
    assert added == pytest.approx(exact, rel=0.03)
    v, f = s.hull_mesh  # the generated mesh is kept for drawing, centred where the generator put it
    assert v.shape[1] == 3 and f.shape[1] == 3 and f.max() == len(v) - 1
    assert np.linalg.norm(v, axis=1) == pytest.approx(0.2, rel=0.05) and s.body_meshes == {}
    bad = text.replace('generator = "sphere"', 'generator = "cube"')
    with pytest.raises(ScenarioError, match=rf"bem.toml line {_line_of(bad, 'generator =')}: field hull.fluid.generator: .*cube"):
        parse_scenario(bad, "bem.toml")


def test_rate_control_actuator_in_a_scenario():
    text = UNDERWATER_SCREW_TOML.split("[[actuators]]")[0] + """
[[actuators]]
type = "rate_control"
joints = ["roll_rotor", "pitch_rotor", "yaw_rotor"]
omega = [0.0, 0.1, 0.0]
poles = [-2.0, -2.0, -2.0, -2.0, -2.0, -2.0]

[simulation]
duration = 5.0
dt = 0.01
"""
    from pipelines.scenario import run_scenario

    s = parse_scenario(text, "rate.toml")
    assert len(s.actuators) == 3
    run = run_scenario(s)
    assert np.allclose(run.Omega[-1, :3], [0.0, 0.1, 0.0], atol=1e-4)
    bad = text.replace("poles = [-2.0, -2.0,", "poles = [2.0, -2.0,")
    with pytest.raises(ScenarioError, match=rf"line {_line_of(bad, 'poles =')}: field actuators\[0\].poles: closed-loop poles must be negative"):
        parse_scenario(bad, "rate.toml")


def test_cli_simulate_never_overwrites_its_inputs(tmp_path, capsys):
    """--out/--plot/--rrd naming the scenario (or a file it reads) used to replace it with the output."""
    matrix = np.diag([0.2, 0.5, 0.5, 1.0, 3.0, 3.0])
    stored = tmp_path / "hull.json"
    stored.write_text(json.dumps({"rho": 1025.0, "point": [0, 0, 0], "order": "seed", "matrix": matrix.tolist()}))
    start, end = SMALL.index("[hull.fluid]"), SMALL.index("[[bodies]]")
    scenario = tmp_path / "s.toml"
    scenario.write_text(SMALL[:start] + '[hull.fluid]\njson = "hull.json"\n\n' + SMALL[end:])
    before, stored_before = scenario.read_text(), stored.read_text()
    for opt in ("--out", "--plot", "--rrd"):
        assert main(["simulate", str(scenario), opt, str(scenario)]) == 2
        err = capsys.readouterr().err
        assert f"kbem: error: Cannot write {scenario}: it is an input of this run ({scenario}), which would be lost" in err
    assert main(["simulate", str(scenario), "--out", str(stored)]) == 2
    assert f"Cannot write {stored}: it is an input of this run" in capsys.readouterr().err
    assert scenario.read_text() == before and stored.read_text() == stored_before
    assert load_scenario(scenario).inputs == (scenario, stored)
    assert main(["simulate", str(tmp_path)]) == 2
    assert "is a folder; give a scenario TOML file" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hull.json", "s.toml"]


def test_cli_simulate_refuses_a_run_that_cannot_fit_in_memory(tmp_path, capsys):
    out = tmp_path / "r.npz"
    assert main(["simulate", "--example", "underwater-screw", "--duration", "100", "--dt", "1e-9",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "The run would store 1e+10 samples" in err and "of free memory" in err
    assert "Raise [simulation].output_every or --dt, or shorten --duration" in err
    assert not out.exists()
