"""semnav's ROS 2 package: the `navigator` executable (semnav.io.ros2_node)."""
