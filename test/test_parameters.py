"""One parameter table per node: the YAML files, the core configs and the docs agree with it."""
import math
from pathlib import Path

import pytest
import yaml

from dmp_obstacle_avoidance.tools.cli import main as cli_main
from dmp_obstacle_avoidance.control.controller import ControllerConfig
from dmp_obstacle_avoidance.ros.parameter_tables import CONTROLLER, IIWA_SIM, TABLES, defaults
from dmp_obstacle_avoidance.sim.ik import IKGains

ROOT = Path(__file__).resolve().parent.parent
YAML = {"dmp_controller": "controller.yaml", "iiwa_sim": "iiwa_sim.yaml", "obstacle_scenario": "obstacle_scenario.yaml"}


@pytest.mark.parametrize("node", sorted(TABLES))
def test_shipped_yaml_equals_the_table_defaults(node):
    shipped = yaml.safe_load((ROOT / "config" / YAML[node]).read_text())[node]["ros__parameters"]
    table = defaults(TABLES[node])
    assert sorted(shipped) == sorted(table), "a parameter is missing from the YAML or the table"
    for name, value in table.items():
        if isinstance(value, float):
            assert shipped[name] == pytest.approx(value, rel=1e-15), name
        else:
            assert shipped[name] == value, name


def test_core_configs_have_the_table_defaults():
    config = ControllerConfig()
    shared = [name for name in CONTROLLER if name in ControllerConfig.__dataclass_fields__]
    assert len(shared) >= 15
    for name in shared:
        assert getattr(config, name) == CONTROLLER[name].default, name
    from dmp_obstacle_avoidance.sim.simulator import SimConfig
    sim = SimConfig()
    for name in ("q_init", "orientation", "tool_offset", "kp", "kd", "command_timeout", "reach"):
        assert getattr(sim, name) == IIWA_SIM[name].default, name
    gains = IKGains()
    assert (gains.position_gain, gains.posture_gain, gains.damping) == \
        (IIWA_SIM["ik_position_gain"].default, IIWA_SIM["ik_posture_gain"].default, IIWA_SIM["ik_damping"].default)
    assert 1.0 / SimConfig().time_step == IIWA_SIM["physics_rate_hz"].default


def test_every_entry_is_complete_and_its_default_passes_its_own_check():
    for node, table in TABLES.items():
        for name, p in table.items():
            assert p.description, (node, name)
            assert p.check(p.default) is None, (node, name)
            if isinstance(p.default, float):
                assert p.range is not None and p.range[0] <= p.default <= p.range[1], (node, name)


def test_checks_refuse_with_a_reason():
    assert "must be in" in CONTROLLER["max_velocity"].check(55.0)
    assert "finite" in CONTROLLER["max_velocity"].check(math.nan)
    assert "3 elements" in CONTROLLER["default_goal"].check([0.1, 0.2])
    assert "one of" in CONTROLLER["executor"].check("multi")
    assert "true or false" in CONTROLLER["use_learnt_model"].check(1)


def test_parameter_docs_are_generated_from_the_tables(tmp_path, capsys):
    out = tmp_path / "parameters.md"
    assert cli_main(["params", "--markdown", "--out", str(out)]) == 0
    assert out.read_text() == (ROOT / "docs" / "parameters.md").read_text(), \
        "docs/parameters.md is stale: dmp-oa params --markdown --out docs/parameters.md"
    capsys.readouterr()
    assert cli_main(["params", "iiwa_sim"]) == 0
    text = capsys.readouterr().out
    assert "| `joint_states_rate_hz` | double | `100` | [0, 5000] | Hz | yes |" in text
