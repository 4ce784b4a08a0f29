"""The ament_python layout: what `colcon build` + `ros2 run` rely on."""
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import distribution
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "dmp_obstacle_avoidance"
COLCON = Path(sys.executable).parent / "colcon"


def console_scripts():
    eps = distribution(PACKAGE).entry_points
    return sorted(ep.name for ep in eps if ep.group == "console_scripts")


def test_package_xml_declares_runtime_dependencies():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == PACKAGE
    deps = {e.text for e in root.findall("exec_depend")}
    for dep in ("rclpy", "geometry_msgs", "nav_msgs", "sensor_msgs", "trajectory_msgs",
                "visualization_msgs", "std_msgs", "std_srvs", "diagnostic_msgs",
                "python3-numpy", "python3-scipy"):
        assert dep in deps, dep
    assert root.find("export/build_type").text == "ament_python"


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    text = (ROOT / "setup.cfg").read_text()
    assert "script_dir=$base/lib/dmp_obstacle_avoidance" in text
    assert "install_scripts=$base/lib/dmp_obstacle_avoidance" in text
    assert (ROOT / "resource" / PACKAGE).is_file()


@pytest.mark.skipif(not COLCON.exists(), reason="colcon is a test extra of the venv")
def test_colcon_build_installs_executables_and_share(tmp_path):
    src = tmp_path / "src" / PACKAGE
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout.split()
    for rel in files:
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH")}
    result = subprocess.run([str(COLCON), "build", "--event-handlers", "console_direct-"],
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    prefix = tmp_path / "install" / PACKAGE
    scripts = console_scripts()
    assert {"dmp-oa"} <= set(scripts)
    for name in scripts:
        exe = prefix / "lib" / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), name
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    for data in ("launch/demo.launch.py", "config/models/default_model.npz", "config/scenarios/box.yaml",
                 "config/arm_bridge.yaml", "config/overrides.yaml", "rviz/demo.rviz"):
        assert (prefix / "share" / PACKAGE / data).is_file(), data
    # exactly the look-up ros2 run / launch use, in a fresh interpreter
    probe = ("from ament_index_python.packages import get_package_share_directory as g;"
             "import pathlib; p = pathlib.Path(g('dmp_obstacle_avoidance'));"
             "print(p); assert (p / 'config').is_dir(), p; assert (p / 'package.xml').is_file()")
    env["AMENT_PREFIX_PATH"] = f"{prefix}{os.pathsep}{sys.prefix}"
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()) == prefix / "share" / PACKAGE
    # the installed share copy is what the package itself then resolves
    out = subprocess.run([sys.executable, "-c",
                          "from dmp_obstacle_avoidance.common.paths import share_dir; print(share_dir())"],
                         env={**env, "PYTHONPATH": str(next((prefix / "lib").glob("python3*/site-packages")))},
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()) == prefix / "share" / PACKAGE, out.stdout


def test_launch_file_names_existing_executables_and_config_files():
    """``launch`` / ``launch_ros`` have no wheels here: check the file statically, and run the part
    of it that is plain Python (the robot description for RViz)."""
    import ast
    source = (ROOT / "launch" / "demo.launch.py").read_text()
    tree = ast.parse(source)
    functions = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    arguments = sorted(c.args[0].value for c in calls if getattr(c.func, "id", None) == "DeclareLaunchArgument")
    assert arguments == ["bridge", "camera", "params_file", "record", "rviz", "scenario", "use_learnt_model"]
    nodes = [c for c in calls if getattr(c.func, "id", None) == "Node"]

    def keyword(call, name):
        return next((kw.value for kw in call.keywords if kw.arg == name), None)

    ours = [c for c in nodes if getattr(keyword(c, "package"), "id", None) == "PACKAGE"]
    executables = sorted(keyword(c, "executable").value for c in ours)
    assert executables == ["arm_bridge", "dmp_controller", "iiwa_sim", "obstacle_scenario"]
    assert set(executables) <= set(console_scripts())
    # the other packages' nodes are the package's declared run dependencies
    deps = {e.text for e in ET.parse(ROOT / "package.xml").getroot().findall("exec_depend")}
    others = {keyword(c, "package").value for c in nodes if c not in ours}
    assert others == {"robot_state_publisher", "tf2_ros", "rviz2"} and others <= deps
    assert {"launch", "launch_ros", "ros2bag"} <= deps
    # arm_bridge only with bridge:=true, RViz's nodes only with rviz:=true
    conditions = {keyword(c, "executable").value: ast.unparse(keyword(c, "condition"))
                  for c in nodes if keyword(c, "condition") is not None}
    assert conditions == {"arm_bridge": "IfCondition(bridge)", "robot_state_publisher": "IfCondition(rviz)",
                          "static_transform_publisher": "IfCondition(rviz)", "rviz2": "IfCondition(rviz)"}
    constants = {t.id: n.value.value for n in tree.body if isinstance(n, ast.Assign)
                 for t in n.targets if isinstance(t, ast.Name) and isinstance(n.value, ast.Constant)}
    assert constants["PACKAGE"] == PACKAGE
    joined = [c for c in calls if getattr(c.func, "attr", None) == "join"]
    files = [a.value for c in joined for a in c.args if isinstance(a, ast.Constant)
             and a.value.endswith((".yaml", ".rviz", ".xml"))]
    assert sorted(files) == ["arm_bridge.yaml", "controller.yaml", "demo.rviz", "fastdds_profile.xml", "iiwa_sim.yaml",
                             "iiwa_sim.yaml", "obstacle_scenario.yaml", "overrides.yaml"]
    for name in files:
        assert (ROOT / ("rviz" if name.endswith(".rviz") else "config") / name).is_file(), name
    # the parameters the launch arguments set exist on the nodes
    from dmp_obstacle_avoidance.ros import dmp_controller_node, iiwa_sim_node, obstacle_scenario_node
    assert {"use_learnt_model", "use_points", "use_markers"} <= set(dmp_controller_node.SPEC)
    assert {"scenario", "sensor_only"} <= set(obstacle_scenario_node.SPEC)
    assert {"command_interface", "camera"} <= set(iiwa_sim_node.SPEC)
    # the robot description RViz shows: the simulated iiwa, every mesh an existing file
    namespace = {}
    exec(compile(ast.Module(body=[functions["iiwa_description"]], type_ignores=[]), "demo.launch.py", "exec"),
         {"importlib": __import__("importlib.util"), "os": os}, namespace)
    description = namespace["iiwa_description"]()
    exec(compile(ast.Module(body=[functions["camera_transform_arguments"]], type_ignores=[]), "demo.launch.py",
                 "exec"), {}, namespace)
    transform = namespace["camera_transform_arguments"](str(ROOT / "config" / "iiwa_sim.yaml"))
    assert transform[-4:] == ["--frame-id", "world", "--child-frame-id", "camera_depth_optical_frame"]
    import re
    meshes = re.findall(r'filename="file://([^"]+)"', description)
    assert len(meshes) >= 16 and all(Path(m).is_file() for m in meshes)
    assert 'filename="meshes/' not in description


def test_the_rviz_config_shows_the_robot_obstacles_markers_and_setpoint():
    import yaml
    config = yaml.safe_load((ROOT / "rviz" / "demo.rviz").read_text())
    displays = config["Visualization Manager"]["Displays"]
    topics = {d["Class"]: d.get("Topic", d.get("Description Topic", {})).get("Value") for d in displays}
    assert topics["rviz_default_plugins/RobotModel"] == "/robot_description"
    shown = {d.get("Topic", {}).get("Value") for d in displays}
    assert {"/obstacles", "/dmp_controller/markers", "/setpoint_pose", "/ee_state", "/points"} <= shown
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"] == "world"
