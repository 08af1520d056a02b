# Parameters of the semnav navigator node (semnav.io.ros2_node.NodeParams; docs/ROS2.md).
# The node is named semnav in launch/semnav.launch.py; `plan` is set there (launch argument plan:=).
semnav:
  ros__parameters:
    # --- topics and QoS
    lidar_topic: "/scan"  # LiDAR input topic
    input_type: "laserscan"  # laserscan, pointcloud2 or livox (livox_ros_driver2 CustomMsg)
    odom_topic: "/odom"  # nav_msgs/Odometry: yaw and velocity
    state_topic: "/semnav/state"  # semnav_interfaces/msg/SemanticState output
    command_topic: "/cmd_vel"  # TwistStamped (AccelStamped in accel mode) output
    ackermann_topic: ""  # also AckermannDriveStamped here in ackermann mode ("" off)
    diagnostics_topic: "/diagnostics"  # diagnostic_msgs/DiagnosticArray output
    action_name: "navigate_plan"  # semnav_interfaces/action/NavigatePlan server
    scan_qos: "sensor_data"  # sensor_data (best effort) or reliable, for the LiDAR subscription
    odom_qos: "sensor_data"  # the same, for odometry (best effort also hears reliable publishers)
    qos_depth: 5  # messages queued per subscription
    # --- frames (REP-105) and the sensor mount
    base_frame: "base_link"  # body frame: x forward, y left (REP-103); commands are stamped in it
    sensor_frame: ""  # LiDAR frame for the TF lookup ("" : the scan header's frame_id)
    use_tf: true  # look the mount up in TF (base_frame <- sensor frame); else the mount_* values
    mount_x: 0.0  # m, sensor origin in base_frame (fallback when TF has no transform)
    mount_y: 0.0  # m
    mount_z: 0.0  # m (not used: heights are taken relative to the sensor)
    mount_roll: 0.0  # rad, sensor orientation in base_frame (ZYX Euler angles)
    mount_pitch: 0.0  # rad
    mount_yaw: 0.0  # rad
    # --- scan conversion
    min_height: -0.3  # m, lowest point kept (relative to the sensor, levelled), point clouds only
    max_height: 1.0  # m, highest point kept, point clouds only
    range_min: 0.1  # m, closest return kept (LaserScan and point clouds alike): blind zone, (0, 0, 0) points
    # --- models and plan
    model: ""  # perception: "" the shipped model, a model folder, or a classifier.onnx file
    warmup_steps: 3  # navigator steps per landmark policy run at start-up (0: no warm-up)
    # --- control
    command_mode: "diff_drive"  # diff_drive, ackermann, holonomic or accel
    dt: 0.1  # s, control period: scans stamped closer than 0.9 dt are skipped; v = v_odom + a dt
    speed_max: 1.0  # m/s, forward speed limit (holonomic: speed limit)
    reverse_speed_max: 0.0  # m/s, reverse speed limit (0: never reverses; turns instead)
    omega_max: 1.5  # rad/s, yaw-rate limit
    accel_max: 2.0  # m/s^2, accel mode: limit per axis
    turn_gain: 1.5  # 1/s, yaw rate per rad of heading error (the robot turns to face its travel)
    wheelbase: 0.5  # m, ackermann: front-to-rear axle distance
    steering_max: 0.5  # rad, ackermann: steering-angle limit
    creep_speed: 0.3  # m/s, ackermann: speed for a turn asked of a car that stands still
    odom_timeout: 0.5  # s, farthest odometry stamp from a scan's; farther: stop
    diagnostics_period: 1.0  # s (scan stamps) between diagnostics messages
    latency_window: 100  # steps in the latency median and the noise share
