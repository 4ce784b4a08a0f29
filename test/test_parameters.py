"""One parameter table per node: the YAML files, the core configs and the docs are made from it."""
import math
from pathlib import Path

import pytest
import yaml

from dmp_obstacle_avoidance.common.parameters import defaults
from dmp_obstacle_avoidance.control.config import CONTROLLER, ControllerConfig
from dmp_obstacle_avoidance.ros.parameter_tables import IIWA_SIM, TABLES
from dmp_obstacle_avoidance.tools.cli import main as cli_main
from dmp_obstacle_avoidance.arm.ik import IKGains

ROOT = Path(__file__).resolve().parent.parent
YAML = {"dmp_controller": "controller.yaml", "iiwa_sim": "iiwa_sim.yaml", "obstacle_scenario": "obstacle_scenario.yaml",
        "arm_bridge": "arm_bridge.yaml"}


@pytest.mark.parametrize("node", sorted(TABLES))
def test_shipped_yaml_is_generated_from_the_table(node, tmp_path):
    out = tmp_path / "node.yaml"
    assert cli_main(["params", node, "--yaml", "--out", str(out)]) == 0
    shipped = (ROOT / "config" / YAML[node]).read_text()
    assert shipped == out.read_text(), f"config/{YAML[node]} is stale: dmp-oa params {node} --yaml --out ..."
    values = yaml.safe_load(shipped)[node]["ros__parameters"]   # and it reads back as the defaults, typed
    assert values == defaults(TABLES[node])
    assert all(type(values[name]) is type(p.default) for name, p in TABLES[node].items())


def test_the_core_configs_are_made_from_the_controller_table():
    """ControllerConfig's fields are the table's ``controller`` entries, CouplingParameters' its
    ``coupling`` entries and PointsConfig's its ``points`` entries, with their defaults; the rest
    are the node's own."""
    from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters
    from dmp_obstacle_avoidance.perception.config import PointsConfig
    assert list(ControllerConfig.__dataclass_fields__) == [n for n, p in CONTROLLER.items() if p.group == "controller"]
    assert list(CouplingParameters.__dataclass_fields__) == [n for n, p in CONTROLLER.items() if p.group == "coupling"]
    assert list(PointsConfig.__dataclass_fields__) == [n for n, p in CONTROLLER.items() if p.group == "points"]
    config, coupling, points = ControllerConfig(), CouplingParameters(), PointsConfig()
    for name, p in CONTROLLER.items():
        owner = {"controller": config, "coupling": coupling, "points": points}.get(p.group)
        if owner is not None:
            assert getattr(owner, name) == p.default, name
    assert {p.group for p in CONTROLLER.values()} == {"node", "controller", "coupling", "points"}


def test_the_config_refuses_what_the_table_refuses_and_the_cross_field_rules():
    with pytest.raises(ValueError, match=r"max_velocity must be in \[0.01, 10.0\]"):
        ControllerConfig(max_velocity=55.0).validate()
    with pytest.raises(ValueError, match="obstacle_budget must be in"):
        ControllerConfig(obstacle_budget=0).validate()
    with pytest.raises(ValueError, match="default_goal must be a list of numbers"):
        ControllerConfig(default_goal="123").validate()   # a string is iterable, not three numbers
    with pytest.raises(ValueError, match="influence_band must not exceed influence_radius"):
        ControllerConfig(influence_radius=0.2, influence_band=0.3).validate()
    with pytest.raises(ValueError, match="tool_point_offsets and tool_point_radii must have one length"):
        ControllerConfig(tool_point_radii=[0.05]).validate()
    config = ControllerConfig(max_acceleration=5, default_goal=(0.4, 0.1, 0.5), barrier=False).validate()
    assert config.max_acceleration == 5.0 and isinstance(config.max_acceleration, float)
    assert config.default_goal == [0.4, 0.1, 0.5]


def test_one_entry_makes_a_config_field_with_its_default_and_its_range():
    """What docs/parameters.md's "Adding a parameter" shows, on a copy of the controller's table."""
    from dmp_obstacle_avoidance.common.parameters import Parameter, check_fields, config_dataclass, markdown, \
        yaml_text
    table = {**CONTROLLER, "approach_speed": Parameter("approach_speed", 0.2, "speed cap near the goal", "m/s",
                                                       (0.01, 1.0), live=True, group="controller")}

    @config_dataclass(table, group="controller")
    class Extended:
        def validate(self):
            return check_fields(self, self.PARAMETERS)

    assert Extended().approach_speed == 0.2 and Extended().movement_duration == ControllerConfig().movement_duration
    with pytest.raises(ValueError, match=r"approach_speed must be in \[0.01, 1.0\]"):
        Extended(approach_speed=3.0).validate()
    assert "| `approach_speed` | double | `0.2` | [0.01, 1] | m/s | yes |" in markdown("dmp_controller", table)
    assert yaml.safe_load(yaml_text("dmp_controller", table))["dmp_controller"]["ros__parameters"][
        "approach_speed"] == 0.2


def test_sim_config_has_the_table_defaults():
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


def test_ros_api_doc_is_generated_from_the_interface_tables(tmp_path):
    """docs/ros_api.md is `dmp-oa ros-api`'s output, and names every node's every parameter."""
    out = tmp_path / "ros_api.md"
    assert cli_main(["ros-api", "--out", str(out)]) == 0
    assert (ROOT / "docs" / "ros_api.md").read_text() == out.read_text(), \
        "docs/ros_api.md is stale: dmp-oa ros-api --out docs/ros_api.md"
    from dmp_obstacle_avoidance.ros.interfaces import INTERFACES
    text = out.read_text()
    assert set(INTERFACES) == set(TABLES)
    for node, table in TABLES.items():
        section = text.split(f"## `{node}`")[1].split("\n## ")[0]
        assert all(f"`{name}`" in section for name in table), node
        assert all(f"`{i.name}`" in section for i in INTERFACES[node]), node


@pytest.mark.parametrize("name", ["joint_trajectory_controller", "forward_position_controller",
                                  "cartesian_motion_controller", "moveit_servo"])
def test_the_real_arm_parameter_files_set_parameters_our_nodes_have(name):
    """config/real_arm/*.yaml (README, "Connecting a real arm"): their sections for this package's
    nodes name existing parameters with accepted values; the rest is the robot stack's."""
    from dmp_obstacle_avoidance.ros.parameter_tables import load_parameter_file
    path = ROOT / "config" / "real_arm" / f"{name}.yaml"
    data = yaml.safe_load(path.read_text())
    ours = [node for node in data if node in TABLES]
    assert ours, name
    for node in ours:
        values = load_parameter_file(path, node)
        for key, value in data[node]["ros__parameters"].items():
            assert values[key] == value
