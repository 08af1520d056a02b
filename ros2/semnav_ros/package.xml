<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>semnav_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 node of semnav, semantic-centric navigation on maps that cannot be trusted: LiDAR and odometry in, behaviour state, stamped commands (diff-drive, Ackermann, holonomic or acceleration), diagnostics and a navigate_plan action out.</description>
  <maintainer email="semnav@example.com">semnav maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ackermann_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>semnav_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- The semnav library itself (torch, numba, hdbscan, ...) is not a rosdep key: install it
       with pip into the Python that ROS uses (docs/ROS2.md). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
