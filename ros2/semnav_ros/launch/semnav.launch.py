"""Launch the semnav navigator: `ros2 launch semnav_ros semnav.launch.py plan:=/path/plan.yaml`.

Arguments: params_file (default: this package's config/params.yaml), plan (a `semnav plan`
file to start at once; empty: wait for a navigate_plan goal), use_sim_time.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    params_file = LaunchConfiguration("params_file")
    plan = LaunchConfiguration("plan")
    use_sim_time = LaunchConfiguration("use_sim_time")
    return LaunchDescription([
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare("semnav_ros"), "config", "params.yaml"]),
            description="YAML file with the node's parameters (topics, frames, QoS, model, limits)"),
        DeclareLaunchArgument("plan", default_value="",
                              description="plan file (YAML or JSON of `semnav plan`); empty: wait for a goal"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="use /clock (bags, simulators)"),
        Node(
            package="semnav_ros",
            executable="navigator",
            name="semnav",
            output="screen",
            # ParameterValue with a type: an empty plan stays the string "", not YAML's null.
            parameters=[params_file, {"plan": ParameterValue(plan, value_type=str),
                                      "use_sim_time": ParameterValue(use_sim_time, value_type=bool)}],
        ),
    ])
