"""The ROS 2 packages in ros2/ (issue 18), read as colcon and ros2 would read them: package.xml,
setup.py / setup.cfg (the `navigator` executable), the launch file, the parameters file and
the message and action definitions. colcon and ROS are not installed here; these check the
files' fields against the node's code."""

import ast
import configparser
import sys
import types
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace as NS

import pytest
import yaml

import ros2_fakes
from semnav.io.ros2_node import STATUS, NodeParams

ROS2 = Path(__file__).resolve().parents[2] / "ros2"
PKG = ROS2 / "semnav_ros"
IFACE = ROS2 / "semnav_interfaces"


def package_xml(folder: Path) -> ET.Element:
    root = ET.parse(folder / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    return root


def deps(root: ET.Element, *tags: str) -> set[str]:
    return {e.text for tag in tags for e in root.findall(tag)}


def test_package_xml_of_the_node_package():
    root = package_xml(PKG)
    assert root.findtext("name") == "semnav_ros" == PKG.name
    for field in ("version", "description", "license"):
        assert root.findtext(field).strip()
    assert root.find("maintainer").get("email")
    assert root.findtext("export/build_type") == "ament_python"
    assert deps(root, "buildtool_depend") == {"ament_python"}
    # Everything the node imports from ROS is an exec dependency.
    needed = {"rclpy", "launch", "launch_ros", "sensor_msgs", "nav_msgs", "geometry_msgs", "diagnostic_msgs",
              "ackermann_msgs", "tf2_ros", "semnav_interfaces", "python3-numpy", "python3-yaml"}
    assert needed <= deps(root, "exec_depend", "depend")


def test_package_xml_and_cmake_of_the_interfaces():
    root = package_xml(IFACE)
    assert root.findtext("name") == "semnav_interfaces" == IFACE.name
    assert root.findtext("export/build_type") == "ament_cmake"
    assert {"ament_cmake", "rosidl_default_generators"} <= deps(root, "buildtool_depend")
    assert "rosidl_default_runtime" in deps(root, "exec_depend")
    assert {"std_msgs", "action_msgs"} <= deps(root, "depend")
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    cmake = (IFACE / "CMakeLists.txt").read_text()
    assert "project(semnav_interfaces)" in cmake and "rosidl_generate_interfaces(${PROJECT_NAME}" in cmake
    files = sorted(str(p.relative_to(IFACE)) for p in (*IFACE.glob("msg/*.msg"), *IFACE.glob("action/*.action")))
    assert files == ["action/NavigatePlan.action", "msg/SemanticState.msg"]
    for f in files:
        assert f'"{f}"' in cmake


def test_setup_declares_the_navigator_executable():
    tree = ast.parse((PKG / "setup.py").read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    kw = {k.arg: k.value for k in call.keywords}
    assert ast.literal_eval(kw["entry_points"]) == {"console_scripts": ["navigator = semnav_ros.navigator:main"]}
    assert (PKG / "resource" / "semnav_ros").is_file()  # the ament index marker data_files installs
    data = ast.unparse(kw["data_files"])
    for needle in ("resource_index/packages", "package.xml", "launch/*.launch.py", "config/*.yaml"):
        assert needle in data
    cfg = configparser.ConfigParser()
    cfg.read(PKG / "setup.cfg")
    # ros2 run looks for executables in lib/<package>.
    assert cfg["develop"]["script_dir"] == cfg["install"]["install_scripts"] == "$base/lib/semnav_ros"


def test_navigator_entry_point_calls_the_node_main(monkeypatch):
    called = []
    monkeypatch.setattr("semnav.io.ros2_node.main", lambda args=None: called.append(args))
    monkeypatch.syspath_prepend(str(PKG))
    monkeypatch.delitem(sys.modules, "semnav_ros", raising=False)
    monkeypatch.delitem(sys.modules, "semnav_ros.navigator", raising=False)
    from semnav_ros.navigator import main

    main(["--ros-args"])
    assert called == [["--ros-args"]]


def test_params_yaml_sets_every_node_parameter_with_valid_values():
    data = yaml.safe_load((PKG / "config" / "params.yaml").read_text())
    values = data["semnav"]["ros__parameters"]
    declared = NodeParams().to_dict()
    assert set(values) == set(declared) - {"plan"}  # plan comes from the launch argument
    for name, value in values.items():
        assert type(value) is type(declared[name]), name  # ROS 2 parameter types are strict
    p = NodeParams.from_parameters(values)
    assert p.scan_qos == "sensor_data" and p.base_frame == "base_link" and p.command_mode == "diff_drive"


def fake_launch(monkeypatch):
    """launch and launch_ros stand-ins that record what the launch file builds."""
    class Sub:
        def __init__(self, *args, **kw) -> None:
            self.args, self.kw = args, kw

    made = {
        "launch": {"LaunchDescription": lambda actions: NS(actions=actions)},
        "launch.actions": {"DeclareLaunchArgument": type("DeclareLaunchArgument", (Sub,), {})},
        "launch.substitutions": {"LaunchConfiguration": type("LaunchConfiguration", (Sub,), {}),
                                 "PathJoinSubstitution": type("PathJoinSubstitution", (Sub,), {})},
        "launch_ros.actions": {"Node": type("Node", (Sub,), {})},
        "launch_ros.parameter_descriptions": {"ParameterValue": type("ParameterValue", (Sub,), {})},
        "launch_ros.substitutions": {"FindPackageShare": type("FindPackageShare", (Sub,), {})},
    }
    for name, attrs in made.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.setitem(sys.modules, "launch_ros", types.ModuleType("launch_ros"))


def test_launch_file_starts_the_navigator_with_the_params_file(monkeypatch):
    fake_launch(monkeypatch)
    namespace: dict = {}
    path = PKG / "launch" / "semnav.launch.py"
    exec(compile(path.read_text(), str(path), "exec"), namespace)
    desc = namespace["generate_launch_description"]()
    args = {a.args[0]: a.kw for a in desc.actions if type(a).__name__ == "DeclareLaunchArgument"}
    assert set(args) == {"params_file", "plan", "use_sim_time"}
    default = args["params_file"]["default_value"]
    assert default.args[0][0].args == ("semnav_ros",) and default.args[0][1:] == ["config", "params.yaml"]
    (node,) = [a for a in desc.actions if type(a).__name__ == "Node"]
    assert node.kw["package"] == "semnav_ros" and node.kw["executable"] == "navigator"
    params = yaml.safe_load((PKG / "config" / "params.yaml").read_text())
    assert node.kw["name"] in params  # the YAML's top key is the node's name, or its parameters are ignored
    file_arg, overrides = node.kw["parameters"]
    assert file_arg.args == ("params_file",)
    assert set(overrides) == {"plan", "use_sim_time"}
    assert overrides["plan"].kw["value_type"] is str and overrides["use_sim_time"].kw["value_type"] is bool


def test_message_definitions_parse_and_cover_what_the_node_sets():
    store = ros2_fakes.typestore()
    consts, fields = store.fielddefs["semnav_interfaces/msg/SemanticState"]
    names = {n for n, _ in fields}
    state_keys = {"behaviour", "raw_behaviour", "confidence", "noise", "cluster", "plan_step", "plan_length",
                  "start", "goal", "bearing", "policy", "status", "reason"}
    assert names == state_keys | {"header"}
    assert {c[0]: c[2] for c in consts} == {f"STATUS_{k.upper()}": v for k, v in STATUS.items()}
    action = ros2_fakes.action_parts(IFACE / "action" / "NavigatePlan.action")
    assert set(action) == {"Goal", "Result", "Feedback"}
    got = {part: {n for n, _ in store.fielddefs[f"semnav_interfaces/action/NavigatePlan_{part}"][1]}
           for part in action}
    assert got == {"Goal": {"plan_yaml", "plan_file"}, "Result": {"done", "status", "reason", "steps_completed"},
                   "Feedback": {"behaviour", "plan_step", "confidence"}}


@pytest.mark.parametrize("folder", [PKG, IFACE])
def test_no_stray_build_outputs(folder):
    for name in ("build", "install", "log"):
        assert not (folder / name).exists()
