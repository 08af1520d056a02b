"""A ROS 2 node around the semnav Navigator (issue 7, part 6; see docs/ROS2.md).

It subscribes to a LiDAR topic (sensor_msgs/PointCloud2, sensor_msgs/LaserScan or a Livox
CustomMsg) and nav_msgs/Odometry; each scan, it calls `navigator.step(scan, yaw,
velocity) -> (accel, state)` (the Navigator of DESIGN.md section 1: world-frame
acceleration in m/s^2 and its state) and publishes the behaviour (std_msgs/String) and
the command (geometry_msgs/Twist or geometry_msgs/Accel, in the body frame).

rclpy is not on PyPI, so only `main` and `make_node` import it; the message conversion
and parameter handling below are plain Python and tested without ROS. They read messages
by field name, so rclpy's messages and rosbags' deserialised ones both work.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from semnav.errors import ConfigError, SemnavError
from semnav.io.laserscan import LaserScanGeometry, laserscan_to_scan
from semnav.io.pc2scan import PointCloudToScanConfig, pointcloud_to_scan
from semnav.io.rosbag import MIN_STEP_SHARE, livox_points, odometry_state, pointcloud2_points
from semnav.sensors.scan import ScanSpec

INPUT_TYPES = ("pointcloud2", "laserscan", "livox")
COMMAND_TYPES = ("twist", "accel")


@dataclass(frozen=True)
class NodeParams:
    """ROS parameters of the node (declared with these defaults; `ros2 run ... --ros-args -p name:=value`)."""

    lidar_topic: str = "/livox/lidar"  # LiDAR input topic
    input_type: str = "livox"  # pointcloud2, laserscan or livox (CustomMsg)
    odom_topic: str = "/odom"  # nav_msgs/Odometry: yaw and velocity
    behaviour_topic: str = "/semnav/behaviour"  # std_msgs/String output: the current behaviour
    command_topic: str = "/cmd_vel"  # command output
    command_type: str = "twist"  # twist (velocity, body frame) or accel (acceleration, body frame)
    min_height: float = -0.3  # m, lowest point kept (sensor frame), point clouds only
    max_height: float = 1.0  # m, highest point kept (sensor frame), point clouds only
    range_min: float = 0.1  # m, closest point kept (point clouds): blind zone, (0, 0, 0) no-return points
    dt: float = 0.1  # s, control period: scans closer than 0.9 dt are skipped; a Twist is v + a dt
    speed_max: float = 2.0  # m/s, Twist speed limit (the simulator's RobotConfig.speed_max)
    turn_gain: float = 1.5  # 1/s, Twist angular.z per rad of heading error (heading follows travel)
    odom_timeout: float = 0.5  # s, oldest odometry a scan may use; older: command zero
    plan: str = ""  # plan file (JSON or YAML) the navigator executes

    def __post_init__(self) -> None:
        if self.input_type not in INPUT_TYPES:
            raise ConfigError(f"input_type must be one of {', '.join(INPUT_TYPES)}, got {self.input_type!r}")
        if self.command_type not in COMMAND_TYPES:
            raise ConfigError(f"command_type must be one of {', '.join(COMMAND_TYPES)}, got {self.command_type!r}")
        for name in ("dt", "speed_max", "odom_timeout"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0 <= self.range_min < 1.0:
            raise ConfigError(f"range_min must be in [0, 1) m, got {self.range_min}")
        if self.turn_gain < 0:
            raise ConfigError(f"turn_gain must be >= 0 1/s, got {self.turn_gain}")
        if self.max_height < self.min_height:
            raise ConfigError(f"max_height {self.max_height} m is below min_height {self.min_height} m")

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> "NodeParams":
        """From ROS parameter values by name; unknown names are an error, types are coerced
        to the declared ones (ROS integer parameters for float fields, say)."""
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ConfigError(f"unknown semnav node parameters {unknown}; known: {sorted(known)}")
        out = {}
        for name, value in values.items():
            default = getattr(cls, name)
            try:
                out[name] = type(default)(value)
            except (TypeError, ValueError) as e:
                raise ConfigError(f"parameter {name} = {value!r} is not a {type(default).__name__}") from e
        return cls(**out)

    def to_dict(self) -> dict:
        return asdict(self)


class ScanConverter:
    """LiDAR message -> ScanSpec scan, for the configured input type."""

    def __init__(self, params: NodeParams, spec: ScanSpec) -> None:
        self.params, self.spec = params, spec
        self.cloud_cfg = (PointCloudToScanConfig.for_spec(spec, min_height=params.min_height,
                                                          max_height=params.max_height, range_min=params.range_min)
                          if params.input_type != "laserscan" else None)

    def __call__(self, msg) -> np.ndarray:
        if self.params.input_type == "laserscan":
            return laserscan_to_scan(np.asarray(msg.ranges, dtype=np.float64), LaserScanGeometry.of_message(msg),
                                     self.spec)[0]
        points = pointcloud2_points(msg) if self.params.input_type == "pointcloud2" else livox_points(msg)
        return pointcloud_to_scan(points, self.spec, self.cloud_cfg)


def odometry_yaw_velocity(msg) -> tuple[float, np.ndarray]:
    """(yaw rad, world-frame velocity (2,) m/s) of a nav_msgs/Odometry."""
    _, _, yaw, vx, vy = odometry_state(msg)
    return yaw, np.array([vx, vy])


def behaviour_of(state: Any) -> str:
    """The behaviour name in a navigator state (attribute or key `behaviour`, else `label`)."""
    for key in ("behaviour", "label"):
        if isinstance(state, dict) and key in state:
            return str(state[key])
        if hasattr(state, key):
            return str(getattr(state, key))
    raise SemnavError(f"navigator state {type(state).__name__} has no 'behaviour' field")


def command(accel: np.ndarray, velocity: np.ndarray, yaw: float,
            params: NodeParams) -> dict[str, tuple[float, float, float]]:
    """The command message's fields, body frame (x forward, y left; REP-103):

    accel: linear = the navigator's world-frame acceleration rotated into the body frame.
    twist: linear = the velocity one control period ahead, v + a * dt, capped at
    speed_max, in the body frame; angular.z = turn_gain * (heading of that velocity - yaw),
    wrapped to (-pi, pi], so a robot whose heading follows its travel turns toward it
    (zero below 5 cm/s, where the heading is undefined)."""
    a = np.asarray(accel, dtype=np.float64)
    c, s = math.cos(yaw), math.sin(yaw)

    def to_body(v: np.ndarray) -> tuple[float, float]:
        return float(c * v[0] + s * v[1]), float(-s * v[0] + c * v[1])

    if params.command_type == "accel":
        ax, ay = to_body(a)
        return {"linear": (ax, ay, 0.0), "angular": (0.0, 0.0, 0.0)}
    v = np.asarray(velocity, dtype=np.float64) + a * params.dt
    speed = float(np.hypot(*v))
    if speed > params.speed_max:
        v = v * (params.speed_max / speed)
        speed = params.speed_max
    vx, vy = to_body(v)
    turn = 0.0
    if speed > 0.05:
        err = (math.atan2(v[1], v[0]) - yaw + math.pi) % (2 * math.pi) - math.pi
        turn = params.turn_gain * err
    return {"linear": (vx, vy, 0.0), "angular": (0.0, 0.0, turn)}


class NavigatorLoop:
    """The node's logic without ROS: keep the latest odometry, and for each scan ask the
    navigator for a command. While odometry is missing or older than odom_timeout the
    navigator is not stepped (it would act on a stale yaw): the behaviour reads "unknown"
    and the command is all zeros (a stop for a Twist; for an Accel, no change of speed,
    so a controller downstream must time out on its own).
    """

    def __init__(self, navigator, params: NodeParams, spec: ScanSpec = ScanSpec()) -> None:
        self.navigator, self.params = navigator, params
        self.convert = ScanConverter(params, spec)
        self.odom: tuple[float, float, np.ndarray] | None = None  # (time s, yaw, velocity)
        self.last_step: float | None = None  # s, time of the last scan handled

    def on_odometry(self, msg, now: float) -> None:
        yaw, vel = odometry_yaw_velocity(msg)
        self.odom = (now, yaw, vel)

    def on_scan(self, msg, now: float) -> tuple[str, dict] | None:
        """(behaviour, command fields) to publish for this scan, or None for a scan that
        came sooner than 0.9 dt after the last one stepped: the navigator's smoothing and
        watchdogs count steps of dt, so a 40 Hz scanner must not step it at 40 Hz."""
        if self.last_step is not None and now - self.last_step < MIN_STEP_SHARE * self.params.dt:
            return None
        self.last_step = now
        scan = self.convert(msg)
        if self.odom is None or now - self.odom[0] > self.params.odom_timeout:
            return "unknown", {"linear": (0.0, 0.0, 0.0), "angular": (0.0, 0.0, 0.0)}
        _, yaw, vel = self.odom
        accel, state = self.navigator.step(scan, yaw, vel)
        return behaviour_of(state), command(accel, vel, yaw, self.params)


def make_navigator(params: NodeParams):
    """The semantic Navigator on the shipped perception model and landmark policies, reset
    to the plan in `params.plan` (a `semnav plan` file, JSON or YAML)."""
    if not params.plan:
        raise ConfigError("set the 'plan' parameter to a plan file (JSON or YAML, as `semnav plan` writes)")
    try:
        from semnav.maps.plan import load_plan
        from semnav.nav.navigator import SemanticNavigator
    except ImportError as e:
        raise SemnavError(f"the semantic navigator is not available in this semnav: {e}") from e
    plan = load_plan(params.plan)
    navigator = SemanticNavigator.from_defaults()
    # The node starts facing wherever the robot faces; the navigator needs no start yaw.
    navigator.reset(None, plan)
    return navigator


def make_node(navigator=None, node_name: str = "semnav"):
    """The rclpy Node; `navigator` defaults to `make_navigator(params)`."""
    import rclpy.node
    from geometry_msgs.msg import Accel, Twist
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    class SemnavNode(rclpy.node.Node):
        def __init__(self) -> None:
            super().__init__(node_name)
            defaults = NodeParams()
            for f in fields(NodeParams):
                self.declare_parameter(f.name, getattr(defaults, f.name))
            values = {f.name: self.get_parameter(f.name).value for f in fields(NodeParams)}
            self.params = NodeParams.from_parameters(values)
            self.loop = NavigatorLoop(navigator if navigator is not None else make_navigator(self.params),
                                      self.params)
            msg_type = {"pointcloud2": "sensor_msgs.msg:PointCloud2", "laserscan": "sensor_msgs.msg:LaserScan",
                        "livox": "livox_ros_driver2.msg:CustomMsg"}[self.params.input_type]
            module, name = msg_type.split(":")
            lidar_cls = getattr(__import__(module, fromlist=[name]), name)
            self.cmd_cls = Twist if self.params.command_type == "twist" else Accel
            self.pub_behaviour = self.create_publisher(String, self.params.behaviour_topic, 10)
            self.pub_cmd = self.create_publisher(self.cmd_cls, self.params.command_topic, 10)
            self.create_subscription(Odometry, self.params.odom_topic, self._odom, 20)
            self.create_subscription(lidar_cls, self.params.lidar_topic, self._scan, 5)

        def _now(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def _odom(self, msg) -> None:
            self.loop.on_odometry(msg, self._now())

        def _scan(self, msg) -> None:
            try:
                out = self.loop.on_scan(msg, self._now())
            except SemnavError as e:
                self.get_logger().error(str(e))
                return
            if out is None:
                return
            behaviour, cmd = out
            self.pub_behaviour.publish(String(data=behaviour))
            out = self.cmd_cls()
            out.linear.x, out.linear.y, out.linear.z = cmd["linear"]
            out.angular.x, out.angular.y, out.angular.z = cmd["angular"]
            self.pub_cmd.publish(out)

    return SemnavNode()


def main(args: list[str] | None = None) -> None:  # pragma: no cover - needs rclpy
    """Entry point: `python -m semnav.io.ros2_node --ros-args -p plan:=FILE ...`."""
    try:
        import rclpy
    except ImportError as e:
        raise SystemExit("semnav ROS 2 node: rclpy is not importable; source your ROS 2 setup.bash "
                         "(see docs/ROS2.md)") from e
    rclpy.init(args=args)
    node = make_node()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":  # pragma: no cover
    main()
