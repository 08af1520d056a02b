"""A ROS 2 node around the semnav Navigator (issue 7, part 6; issue 18; see docs/ROS2.md).

It subscribes to a LiDAR topic (sensor_msgs/LaserScan, sensor_msgs/PointCloud2 or a Livox
CustomMsg) and nav_msgs/Odometry, both with sensor-data QoS by default (best effort, depth
5: a reliable subscriber would receive nothing from the best-effort drivers most LiDARs
ship with, while a best-effort one also hears reliable publishers). Each scan it calls
`navigator.step(scan, yaw, velocity) -> (accel, state)` (DESIGN.md section 1: a
world-frame acceleration in m/s^2 and the navigator's state) and publishes

- `semnav_interfaces/msg/SemanticState` (stamped with the scan's header stamp): the
  smoothed and raw behaviour, confidence, noise flag, cluster, plan step, plan status;
- the command as `geometry_msgs/TwistStamped` (or `AccelStamped`) in `base_frame`, from one
  of four command modes (`command_mode`): `diff_drive` (v, omega), `ackermann`
  (v, steering; also `ackermann_msgs/AckermannDriveStamped` when `ackermann_topic` is
  set), `holonomic` (vx, vy, omega) or `accel`;
- `diagnostic_msgs/DiagnosticArray` on /diagnostics: step latency (last, median) and the
  share of noise scans.

A `navigate_plan` action (`semnav_interfaces/action/NavigatePlan`) takes a plan (the YAML
or JSON of `semnav plan`) and reports feedback (behaviour, step, confidence) and a result
(done or failed, and why).

Timing uses the messages' header stamps, never the node's clock: the step period, the
odometry matched to a scan (interpolated between the messages either side) and the age
limit on it. The sensor mount (base_frame <- scan frame) comes from TF, with the
`mount_*` parameters as the fallback. Frames follow REP-105 (`base_link`, `odom`).

Safety: scans are sanitised (ScanSpec.sanitize: NaN, +-inf and out-of-range beams,
REP-117) before any use, and every command is checked finite and clamped to its limits
before it is published; a step that fails or yields a non-finite value publishes a stop.

rclpy is not on PyPI, so only `make_node` and `main` import ROS; everything else is plain
Python, tested without ROS, and reads messages by field name (rclpy's and rosbags'
deserialised messages both work).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from semnav.errors import ConfigError, SemnavError
from semnav.io.laserscan import LaserScanGeometry, laserscan_to_scan
from semnav.io.mount import IDENTITY_MOUNT, Mount, rotation_matrix  # noqa: F401 (rotation_matrix: re-exported)
from semnav.sensors.pc2scan import PointCloudToScanConfig, pointcloud_to_raw_scan
from semnav.io.replay import NOISE_WARN_SHARE
from semnav.io.rosbag import (MIN_STEP_SHARE, interpolate_odometry, livox_points, odometry_state,
                              pointcloud2_points, stamp_seconds)
from semnav.sensors.scan import ScanSpec

INPUT_TYPES = ("pointcloud2", "laserscan", "livox")
COMMAND_MODES = ("diff_drive", "ackermann", "holonomic", "accel")
QOS_PROFILES = ("sensor_data", "reliable")
# SemanticState.status values (the constants of msg/SemanticState.msg).
STATUS = {"idle": 0, "waiting": 1, "running": 2, "done": 3, "failed": 4}
NO_HEADING_SPEED = 0.05  # m/s: below this the desired velocity has no direction to turn to


@dataclass(frozen=True)
class NodeParams:
    """ROS parameters of the node (declared with these defaults; config/params.yaml of the
    semnav_ros package sets them, `--ros-args -p name:=value` overrides)."""

    # --- topics and QoS
    lidar_topic: str = "/scan"  # LiDAR input topic
    input_type: str = "laserscan"  # laserscan, pointcloud2 or livox (livox_ros_driver2 CustomMsg)
    odom_topic: str = "/odom"  # nav_msgs/Odometry: yaw and velocity
    state_topic: str = "/semnav/state"  # semnav_interfaces/msg/SemanticState output
    command_topic: str = "/cmd_vel"  # TwistStamped (AccelStamped in accel mode) output
    ackermann_topic: str = ""  # also AckermannDriveStamped here in ackermann mode ("" off)
    diagnostics_topic: str = "/diagnostics"  # diagnostic_msgs/DiagnosticArray output
    action_name: str = "navigate_plan"  # semnav_interfaces/action/NavigatePlan server
    scan_qos: str = "sensor_data"  # sensor_data (best effort) or reliable, for the LiDAR subscription
    odom_qos: str = "sensor_data"  # the same, for odometry (best effort also hears reliable publishers)
    qos_depth: int = 5  # messages queued per subscription
    # --- frames (REP-105) and the sensor mount
    base_frame: str = "base_link"  # body frame: x forward, y left (REP-103); commands are stamped in it
    sensor_frame: str = ""  # LiDAR frame for the TF lookup ("" : the scan header's frame_id)
    use_tf: bool = True  # look the mount up in TF (base_frame <- sensor frame); else the mount_* values
    mount_x: float = 0.0  # m, sensor origin in base_frame (fallback when TF has no transform)
    mount_y: float = 0.0  # m
    mount_z: float = 0.0  # m (not used: heights are taken relative to the sensor)
    mount_roll: float = 0.0  # rad, sensor orientation in base_frame (ZYX Euler angles)
    mount_pitch: float = 0.0  # rad
    mount_yaw: float = 0.0  # rad
    # --- scan conversion
    min_height: float = -0.3  # m, lowest point kept (relative to the sensor, levelled), point clouds only
    max_height: float = 1.0  # m, highest point kept, point clouds only
    range_min: float = 0.1  # m, closest return kept (LaserScan and point clouds alike): blind zone, (0, 0, 0) points
    # --- models and plan
    plan: str = ""  # plan file (JSON or YAML) to start at launch ("": wait for a navigate_plan goal)
    model: str = ""  # perception: "" the shipped model, a model folder, or a classifier.onnx file
    warmup_steps: int = 3  # navigator steps per landmark policy run at start-up (0: no warm-up)
    # --- control
    command_mode: str = "diff_drive"  # diff_drive, ackermann, holonomic or accel
    dt: float = 0.1  # s, control period: scans stamped closer than 0.9 dt are skipped; v = v_odom + a dt
    speed_max: float = 1.0  # m/s, forward speed limit (holonomic: speed limit)
    reverse_speed_max: float = 0.0  # m/s, reverse speed limit (0: never reverses; turns instead)
    omega_max: float = 1.5  # rad/s, yaw-rate limit
    accel_max: float = 2.0  # m/s^2, accel mode: limit per axis
    turn_gain: float = 1.5  # 1/s, yaw rate per rad of heading error (the robot turns to face its travel)
    wheelbase: float = 0.5  # m, ackermann: front-to-rear axle distance
    steering_max: float = 0.5  # rad, ackermann: steering-angle limit
    creep_speed: float = 0.3  # m/s, ackermann: speed for a turn asked of a car that stands still
    odom_timeout: float = 0.5  # s, farthest odometry stamp from a scan's; farther: stop
    diagnostics_period: float = 1.0  # s (scan stamps) between diagnostics messages
    latency_window: int = 100  # steps in the latency median and the noise share

    def __post_init__(self) -> None:
        choices = {"input_type": INPUT_TYPES, "command_mode": COMMAND_MODES, "scan_qos": QOS_PROFILES,
                   "odom_qos": QOS_PROFILES}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ConfigError(f"{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        for name in ("dt", "speed_max", "omega_max", "accel_max", "odom_timeout", "wheelbase", "steering_max",
                     "diagnostics_period"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be positive and finite, got {value}")
        for name in ("reverse_speed_max", "turn_gain", "creep_speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be >= 0 and finite, got {value}")
        if self.steering_max >= math.pi / 2:
            raise ConfigError(f"steering_max must be below pi/2 rad, got {self.steering_max}")
        for name in ("qos_depth", "latency_window"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.warmup_steps < 0:
            raise ConfigError(f"warmup_steps must be >= 0, got {self.warmup_steps}")
        if not 0 <= self.range_min < 1.0:
            raise ConfigError(f"range_min must be in [0, 1) m, got {self.range_min}")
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
            if isinstance(default, bool):
                if isinstance(value, str) and value.lower() in ("true", "false"):
                    value = value.lower() == "true"
                if not isinstance(value, (bool, np.bool_)):
                    raise ConfigError(f"parameter {name} = {value!r} is not a bool")
                out[name] = bool(value)
                continue
            try:
                out[name] = type(default)(value)
            except (TypeError, ValueError) as e:
                raise ConfigError(f"parameter {name} = {value!r} is not a {type(default).__name__}") from e
        return cls(**out)

    def to_dict(self) -> dict:
        return asdict(self)


def qos_settings(profile: str, depth: int) -> dict:
    """The QoS policies of a named profile: `sensor_data` is rclpy's qos_profile_sensor_data
    (best effort, volatile, keep last) at `depth`; `reliable` is the default profile's."""
    if profile not in QOS_PROFILES:
        raise ConfigError(f"QoS profile must be one of {', '.join(QOS_PROFILES)}, got {profile!r}")
    return {"reliability": "best_effort" if profile == "sensor_data" else "reliable", "durability": "volatile",
            "history": "keep_last", "depth": int(depth)}


# --- the sensor mount ---------------------------------------------------------------------

# Mount, rotation_matrix and IDENTITY_MOUNT live in semnav.io.mount (shared with `semnav ingest rosbag`).


class ScanConverter:
    """LiDAR message -> ScanSpec scan in the base frame, for the configured input type.

    LaserScan: the mount's yaw is added to each beam's angle (and the angles mirrored for a
    scanner mounted upside down); its x, y offset is not applied (a LaserScan's ranges are
    from the sensor's origin; offsets of a few cm are far below the beams' 10 degrees).
    Point clouds: every point is moved into the base frame (`Mount.points_to_base`).
    `range_min` is honoured alike by both (issue 16): a LaserScan reading below it, or a
    beam only blind-zone points reached, is invalid (`ScanSpec.sanitize` fills it)."""

    def __init__(self, params: NodeParams, spec: ScanSpec) -> None:
        self.params, self.spec = params, spec
        self.cloud_cfg = (PointCloudToScanConfig.for_spec(spec, min_height=params.min_height,
                                                          max_height=params.max_height, range_min=params.range_min)
                          if params.input_type != "laserscan" else None)

    def __call__(self, msg, mount: Mount = IDENTITY_MOUNT) -> np.ndarray:
        if self.params.input_type == "laserscan":
            g = LaserScanGeometry.of_message(msg).closest(self.params.range_min).mounted(*mount.planar)
            scan = laserscan_to_scan(np.asarray(msg.ranges, dtype=np.float64), g, self.spec)[0]
        else:
            points = pointcloud2_points(msg) if self.params.input_type == "pointcloud2" else livox_points(msg)
            if mount is not IDENTITY_MOUNT:
                points = mount.points_to_base(points)
            scan = pointcloud_to_raw_scan(points, self.spec, self.cloud_cfg)
        return self.spec.sanitize(scan)  # REP-117 values never pass: finite, in [0, range_max]


# --- odometry ---------------------------------------------------------------------------

class OdometryBuffer:
    """The last few seconds of odometry by header stamp; `at(t)` interpolates (yaw unwrapped)
    between the messages either side of a scan's stamp (`semnav.io.rosbag.interpolate_odometry`,
    the rule `semnav ingest rosbag` uses), or None when the nearest is more than `timeout`
    away or its values are not finite."""

    def __init__(self, timeout: float, keep: float = 2.0) -> None:
        self.timeout, self.keep = timeout, max(keep, 2 * timeout)
        self.items: deque[tuple[float, np.ndarray]] = deque()

    def add(self, msg) -> None:
        t = stamp_seconds(msg.header)
        x, y, yaw, vx, vy = odometry_state(msg)
        if self.items and t < self.items[-1][0] - self.keep:
            self.items.clear()  # time went backwards (a bag looped, a simulator reset)
        self.items.append((t, np.array([x, y, yaw, vx, vy])))
        while self.items and self.items[0][0] < t - self.keep:
            self.items.popleft()

    def at(self, t: float) -> tuple[float, np.ndarray] | None:
        if not self.items:
            return None
        stamps = np.array([s for s, _ in self.items])
        states = np.stack([v for _, v in self.items])
        row = interpolate_odometry(np.array([t]), stamps, states, self.timeout)[0]
        if not np.isfinite(row[2:]).all():
            return None
        return float(row[2]), row[3:5].copy()


def odometry_yaw_velocity(msg) -> tuple[float, np.ndarray]:
    """(yaw rad, world-frame velocity (2,) m/s) of a nav_msgs/Odometry."""
    _, _, yaw, vx, vy = odometry_state(msg)
    return yaw, np.array([vx, vy])


# --- commands ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Command:
    """One command, body frame (x forward, y left; REP-103). linear m/s (accel mode m/s^2),
    angular rad/s; steering rad (ackermann mode, else 0)."""

    linear: tuple[float, float, float]
    angular: tuple[float, float, float]
    steering: float = 0.0

    @classmethod
    def stop(cls) -> "Command":
        return cls((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)

    def values(self) -> np.ndarray:
        return np.array([*self.linear, *self.angular, self.steering], dtype=np.float64)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _clip(x: float, bound: float) -> float:
    return float(min(max(x, -bound), bound))


def desired_velocity(accel: np.ndarray, velocity: np.ndarray, yaw: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(world (2,), body (2,)) velocity one control period ahead: v + a dt."""
    v = np.asarray(velocity, dtype=np.float64) + np.asarray(accel, dtype=np.float64) * dt
    c, s = math.cos(yaw), math.sin(yaw)
    return v, np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])


def heading_error(v_body: np.ndarray, reverse: bool) -> float:
    """rad the robot must turn so that its x axis (its -x axis when reversing) points along
    the desired body-frame velocity; 0 when that velocity is too slow to have a direction."""
    if math.hypot(*v_body) < NO_HEADING_SPEED:
        return 0.0
    err = math.atan2(v_body[1], v_body[0])
    return _wrap(err - math.pi) if reverse else err


def planar_speed(v_body: np.ndarray, p: NodeParams) -> tuple[float, bool]:
    """(forward speed m/s, reversing) for a base that moves only along its x axis: the desired
    velocity's component along x, within [-reverse_speed_max, speed_max]; without reverse,
    a velocity behind the robot gives 0 (it turns first)."""
    along = float(v_body[0])
    if along < 0 and p.reverse_speed_max > 0:
        return max(along, -p.reverse_speed_max), True
    return min(max(along, 0.0), p.speed_max), False


def diff_drive_command(accel: np.ndarray, velocity: np.ndarray, yaw: float, p: NodeParams) -> Command:
    """(v, omega) for a differential-drive base. v: the desired velocity v + a dt projected on
    the robot's axis (`planar_speed`); omega = turn_gain * heading error, within omega_max.
    A desired velocity across or behind the robot gives v = 0 and a turn on the spot."""
    _, vb = desired_velocity(accel, velocity, yaw, p.dt)
    v, reverse = planar_speed(vb, p)
    omega = _clip(p.turn_gain * heading_error(vb, reverse), p.omega_max)
    return Command((v, 0.0, 0.0), (0.0, 0.0, omega))


def ackermann_command(accel: np.ndarray, velocity: np.ndarray, yaw: float, p: NodeParams) -> Command:
    """(v, steering) for a car-like (Ackermann) base. v as `diff_drive_command`; the yaw rate
    wanted, turn_gain * heading error, becomes the steering angle delta = atan(L omega / v)
    (bicycle model, L the wheelbase), within steering_max. A car cannot turn on the spot:
    when a turn is wanted and it would stand still, it creeps at creep_speed with the
    steering of that turn. Twist angular.z is the yaw rate the car will then have, v tan(delta) / L."""
    _, vb = desired_velocity(accel, velocity, yaw, p.dt)
    v, reverse = planar_speed(vb, p)
    err = heading_error(vb, reverse)
    omega_wanted = _clip(p.turn_gain * err, p.omega_max)
    if abs(v) < p.creep_speed and abs(err) > 1e-6 and math.hypot(*vb) >= NO_HEADING_SPEED:
        v = -min(p.creep_speed, p.reverse_speed_max) if reverse else min(p.creep_speed, p.speed_max)
    if abs(v) < 1e-9:
        return Command.stop()
    steering = _clip(math.atan(p.wheelbase * omega_wanted / v), p.steering_max)
    return Command((v, 0.0, 0.0), (0.0, 0.0, v * math.tan(steering) / p.wheelbase), steering)


def holonomic_command(accel: np.ndarray, velocity: np.ndarray, yaw: float, p: NodeParams) -> Command:
    """(vx, vy, omega) for an omnidirectional base: v + a dt in the body frame, capped at
    speed_max; omega = turn_gain * heading error (the robot turns to face its travel)."""
    _, vb = desired_velocity(accel, velocity, yaw, p.dt)
    speed = math.hypot(*vb)
    if speed > p.speed_max:
        vb = vb * (p.speed_max / speed)
    omega = _clip(p.turn_gain * heading_error(vb, False), p.omega_max)
    return Command((float(vb[0]), float(vb[1]), 0.0), (0.0, 0.0, omega))


def accel_command(accel: np.ndarray, velocity: np.ndarray, yaw: float, p: NodeParams) -> Command:
    """The navigator's world-frame acceleration in the body frame, each axis within accel_max."""
    a = np.asarray(accel, dtype=np.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    return Command((c * a[0] + s * a[1], -s * a[0] + c * a[1], 0.0), (0.0, 0.0, 0.0))


COMMANDS = {"diff_drive": diff_drive_command, "ackermann": ackermann_command, "holonomic": holonomic_command,
            "accel": accel_command}


def bounded(cmd: Command, p: NodeParams) -> Command:
    """The command with every value finite and within the mode's limits: the last guard
    before publishing. A non-finite value anywhere gives a stop."""
    if not np.isfinite(cmd.values()).all():
        return Command.stop()
    if p.command_mode == "accel":
        lin = tuple(_clip(x, p.accel_max) for x in cmd.linear[:2]) + (0.0,)
        return Command(lin, (0.0, 0.0, 0.0))
    vx, vy = cmd.linear[0], cmd.linear[1]
    if p.command_mode == "holonomic":
        speed = math.hypot(vx, vy)
        if speed > p.speed_max:
            vx, vy = vx * p.speed_max / speed, vy * p.speed_max / speed
    else:  # a base that moves only along its x axis
        vx, vy = min(max(vx, -p.reverse_speed_max), p.speed_max), 0.0
    omega = _clip(cmd.angular[2], p.omega_max)
    steering = _clip(cmd.steering, p.steering_max) if p.command_mode == "ackermann" else 0.0
    return Command((float(vx), float(vy), 0.0), (0.0, 0.0, omega), steering)


def command(accel: np.ndarray, velocity: np.ndarray, yaw: float, params: NodeParams) -> Command:
    """The bounded command of the configured mode for the navigator's world-frame `accel`
    (m/s^2), the odometry's world-frame `velocity` (m/s) and `yaw` (rad)."""
    values = np.concatenate([np.ravel(accel), np.ravel(velocity), [yaw]]).astype(np.float64)
    if values.shape != (5,) or not np.isfinite(values).all():
        return Command.stop()
    return bounded(COMMANDS[params.command_mode](accel, velocity, yaw, params), params)


# --- the navigator behind the loop --------------------------------------------------------

class RecordingClassifier:
    """The navigator's classifier, passed through, keeping the last prediction: the node
    reports the noise flag and cluster, which the navigator's state does not carry."""

    def __init__(self, classifier) -> None:
        self.inner = classifier
        self.spec = getattr(classifier, "spec", None)
        self.last = None

    def predict(self, scans):
        self.last = self.inner.predict(scans)
        return self.last


def plan_from_text(text: str):
    """A Plan from the YAML or JSON text of a `semnav plan` file."""
    import yaml

    from semnav.maps.plan import PlanError, plan_from_dict

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise PlanError(f"plan cannot be parsed: {str(e).splitlines()[0]}") from None
    return plan_from_dict(data)


def warmup_plans() -> list:
    """One single-step plan per landmark policy (bridge, building, intersection, and the
    road <-> open space connector), so that warm-up runs every policy once."""
    from semnav.maps.plan import Plan, PlanStep

    return [Plan([PlanStep("road", goal, 0.0)]) for goal in ("approach_bridge", "along_building",
                                                              "enter_intersection", "open_space")]


def warm_scans(spec: ScanSpec, n: int, seed: int = 0) -> np.ndarray:
    """Plausible scans for the warm-up: a corridor-like shape plus noise, with REP-117 values."""
    rng = np.random.default_rng(seed)
    a = spec.angles
    base = np.minimum(spec.range_max, 4.0 / np.maximum(np.abs(np.sin(a)), 0.2))
    scans = base[None] * rng.uniform(0.8, 1.2, (n, spec.n_beams))
    scans[:, 0] = np.inf
    scans[0, 1] = np.nan
    return scans


class NavigatorLoop:
    """The node's logic without ROS.

    `on_odometry(msg)` buffers odometry by stamp; `on_scan(msg)` returns a `StepOutput` (or
    None for a scan stamped sooner than 0.9 dt after the last one stepped: the navigator's
    smoothing and watchdogs count steps of dt, so a 40 Hz scanner must not step it at 40 Hz).
    Without a plan the status is "idle", without odometry within odom_timeout of the scan's
    stamp "waiting"; both publish a stop and do not step the navigator (it would act on a
    stale yaw). In accel mode a stop is zero acceleration: a controller downstream must time
    out on its own.
    """

    def __init__(self, navigator, params: NodeParams, spec: ScanSpec | None = None) -> None:
        self.params = params
        self.navigator = navigator
        self.recorder = RecordingClassifier(navigator.classifier) if hasattr(navigator, "classifier") else None
        if self.recorder is not None:
            navigator.classifier = self.recorder
        self.spec = spec or getattr(navigator, "spec", None) or ScanSpec()
        self.convert = ScanConverter(params, self.spec)
        self.odom = OdometryBuffer(params.odom_timeout)
        self.last_step: float | None = None  # s, stamp of the last scan stepped
        self.plan = None
        self.latency: deque[float] = deque(maxlen=params.latency_window)  # s per step (wall clock)
        self.noise: deque[bool] = deque(maxlen=params.latency_window)  # the classifier called the scan noise
        self.unknown: deque[bool] = deque(maxlen=params.latency_window)  # and found no cluster near: "unknown"
        self.first_latency: float | None = None
        self.last: StepOutput | None = None
        self.errors = 0

    # --- plan -----------------------------------------------------------------------------
    def start_plan(self, plan) -> None:
        """Reset the navigator to `plan` (a semnav Plan) and drive it from the next scan."""
        self.navigator.reset(None, plan)
        self.plan = plan
        self.last = None

    def stop_plan(self) -> None:
        self.plan = None

    def warm_up(self) -> dict:
        """Run every model once before the first real scan (numba kernels, the classifier,
        each landmark policy and the safety filter), then restore the navigator: it is reset
        to the plan, or left for the first navigate_plan goal. Returns the wall time per
        warm-up step (s)."""
        times = []
        if self.params.warmup_steps == 0:
            return {"steps": 0}
        scans = warm_scans(self.spec, self.params.warmup_steps)
        for plan in warmup_plans():
            self.navigator.reset(None, plan)
            for scan in scans:
                t0 = time.perf_counter()
                self.navigator.step(self.spec.sanitize(scan), 0.0, np.array([0.5, 0.0]))
                command(np.zeros(2), np.array([0.5, 0.0]), 0.0, self.params)
                times.append(time.perf_counter() - t0)
        if self.plan is not None:
            self.navigator.reset(None, self.plan)
        return {"steps": len(times), "first_s": times[0], "last_s": times[-1]}

    # --- callbacks --------------------------------------------------------------------------
    def on_odometry(self, msg) -> None:
        self.odom.add(msg)

    def on_scan(self, msg, mount: Mount = IDENTITY_MOUNT) -> "StepOutput | None":
        t0 = time.perf_counter()
        stamp = stamp_seconds(msg.header)
        if stamp == 0.0:
            raise SemnavError("scan header stamp is 0: the LiDAR driver does not stamp its messages, and the node "
                              "times everything by header stamps; fix the driver's stamping (or its use_sim_time)")
        if self.last_step is not None and stamp >= self.last_step - 1.0 \
                and stamp - self.last_step < MIN_STEP_SHARE * self.params.dt:
            return None  # too soon (a stamp more than 1 s in the past: time restarted, step)
        self.last_step = stamp
        scan = self.convert(msg, mount)
        odom = self.odom.at(stamp)
        state: dict[str, Any] = {"behaviour": "unknown", "raw_behaviour": "unknown", "confidence": 0.0,
                                 "noise": False, "cluster": -1, "plan_step": 0,
                                 "plan_length": len(self.plan) if self.plan is not None else 0, "start": "",
                                 "goal": "", "bearing": 0.0, "policy": "", "reason": ""}
        cmd = Command.stop()
        if self.plan is None:
            state["status"] = "idle"
        elif odom is None:
            state["status"] = "waiting"
            state["reason"] = f"no odometry within {self.params.odom_timeout} s of the scan"
        else:
            yaw, vel = odom
            try:
                accel, nav_state = self.navigator.step(scan, yaw, vel)
            except (SemnavError, ValueError, FloatingPointError) as e:
                self.errors += 1
                state.update(status="failed", reason=f"navigator step failed: {e}")
            else:
                state.update(state_fields(nav_state))
                pred = self.recorder.last if self.recorder is not None else None
                if pred is not None:
                    state["noise"], state["cluster"] = bool(pred.noise), int(pred.cluster)
                    self.noise.append(bool(pred.noise))
                    self.unknown.append(int(pred.behaviour) < 0)
                cmd = command(accel, vel, yaw, self.params)
        dt = time.perf_counter() - t0
        if state["status"] not in ("idle", "waiting"):
            if self.first_latency is None:
                self.first_latency = dt
            self.latency.append(dt)
        self.last = StepOutput(stamp, state, cmd, dt)
        return self.last

    # --- reports ----------------------------------------------------------------------------
    def feedback(self) -> dict:
        """navigate_plan feedback: behaviour, plan step and confidence of the last step."""
        s = self.last.state if self.last is not None else {"behaviour": "unknown", "plan_step": 0,
                                                           "confidence": 0.0}
        return {"behaviour": s["behaviour"], "plan_step": int(s["plan_step"]), "confidence": float(s["confidence"])}

    def outcome(self) -> dict | None:
        """navigate_plan result once the plan has ended (done or failed), else None."""
        if self.last is None or self.last.state["status"] not in ("done", "failed"):
            return None
        s = self.last.state
        return {"done": s["status"] == "done", "status": s["status"], "reason": s["reason"],
                "steps_completed": int(s["plan_step"]) + (1 if s["status"] == "done" else 0)}

    def diagnostics(self) -> dict:
        """level (0 OK, 1 WARN, 2 ERROR as diagnostic_msgs/DiagnosticStatus), message and
        key-value pairs: latency of the last step and the median over latency_window, the
        first step's, the shares of noise and unknown scans over latency_window (issue 16:
        noise is outside every learned cluster, its label a fallback; unknown has no label),
        the behaviour and status. WARN above NOISE_WARN_SHARE noise, as `semnav replay`."""
        lat = np.array(self.latency) if self.latency else np.zeros(1)
        noise = float(np.mean(self.noise)) if self.noise else 0.0
        unknown = float(np.mean(self.unknown)) if self.unknown else 0.0
        s = self.last.state if self.last is not None else {"status": "idle", "behaviour": "unknown", "reason": ""}
        level, message = 0, f"{s['status']}: {s['behaviour']}"
        if s["status"] == "failed":
            level, message = 2, f"failed: {s['reason']}"
        elif s["status"] == "waiting" or noise > NOISE_WARN_SHARE or float(lat[-1]) > self.params.dt:
            level = 1
            message += "; " + ("waiting for odometry" if s["status"] == "waiting" else
                               f"noise share {noise:.0%}: scans unlike the model's training data"
                               if noise > NOISE_WARN_SHARE else
                               f"step took {float(lat[-1]) * 1e3:.0f} ms > dt")
        values = {"step_latency_ms": float(lat[-1]) * 1e3, "step_latency_median_ms": float(np.median(lat)) * 1e3,
                  "first_step_latency_ms": (self.first_latency or 0.0) * 1e3, "noise_share": noise,
                  "unknown_share": unknown,
                  "behaviour": s["behaviour"], "status": s["status"], "errors": self.errors}
        return {"level": level, "message": message, "values": values}


@dataclass(frozen=True)
class StepOutput:
    """What one scan makes the node publish: the scan's stamp (s), the SemanticState fields
    (status by name), the bounded command and the step's wall time (s)."""

    stamp: float
    state: dict
    command: Command
    latency: float


def state_fields(state: Any) -> dict:
    """SemanticState fields of a NavigatorState (or a dict / object with `behaviour`)."""
    def get(key, default):
        if isinstance(state, dict):
            return state.get(key, default)
        return getattr(state, key, default)

    behaviour = get("behaviour", None)
    if behaviour is None:
        behaviour = get("label", None)
    if behaviour is None:
        raise SemnavError(f"navigator state {type(state).__name__} has no 'behaviour' field")
    status = get("status", "running")
    status = str(getattr(status, "value", status))
    if status not in STATUS:
        raise SemnavError(f"navigator status {status!r} is not one of {', '.join(STATUS)}")
    confidence = float(get("confidence", 0.0))
    bearing = float(get("bearing", 0.0))
    return {"behaviour": str(behaviour), "raw_behaviour": str(get("raw_behaviour", behaviour)),
            "confidence": confidence if math.isfinite(confidence) else 0.0, "plan_step": int(get("subgoal", 0)),
            "start": str(get("start", "")), "goal": str(get("goal", "")),
            "bearing": bearing if math.isfinite(bearing) else 0.0, "policy": str(get("policy", "")),
            "status": status, "reason": str(get("reason", ""))}


def behaviour_of(state: Any) -> str:
    """The behaviour name in a navigator state (attribute or key `behaviour`, else `label`)."""
    return state_fields(state)["behaviour"]


# --- construction -------------------------------------------------------------------------

def load_classifier(model: str):
    """The perception model of the `model` parameter: "" the shipped one, a folder, or a
    classifier.onnx file (`semnav export onnx`; then only onnxruntime runs perception)."""
    from semnav.perception.classifier import BehaviorClassifier

    if not model:
        return None
    path = Path(model)
    if path.suffix == ".onnx":
        from semnav.io.export import OnnxClassifier

        if not path.is_file():
            raise ConfigError(f"model {path} does not exist (write one with `semnav export onnx`)")
        return OnnxClassifier(path)
    return BehaviorClassifier.load(path)


def make_navigator(params: NodeParams):
    """The semantic Navigator on the shipped landmark policies and the perception model of
    `params.model`; reset to `params.plan` when one is set (else it waits for a goal)."""
    try:
        from semnav.maps.plan import load_plan
        from semnav.nav.navigator import SemanticNavigator
    except ImportError as e:
        raise SemnavError(f"the semantic navigator is not available in this semnav: {e}") from e
    plan = load_plan(params.plan) if params.plan else None
    navigator = SemanticNavigator.from_defaults()
    classifier = load_classifier(params.model)
    if classifier is not None:
        navigator.classifier = classifier
    return navigator, plan


def make_loop(params: NodeParams, navigator=None, plan=None) -> NavigatorLoop:
    """The loop the node runs, warmed up, with its plan started (when there is one)."""
    if navigator is None:
        navigator, plan = make_navigator(params)
    loop = NavigatorLoop(navigator, params)
    loop.warm_up()
    if plan is not None:
        loop.start_plan(plan)
    return loop


def make_node(navigator=None, node_name: str = "semnav", plan=None):
    """The rclpy Node; `navigator` (and `plan`) default to `make_navigator(params)`."""
    import rclpy.node
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import AccelStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.action import ActionServer, CancelResponse, GoalResponse
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from semnav_interfaces.action import NavigatePlan
    from semnav_interfaces.msg import SemanticState

    def qos(profile: str, depth: int) -> QoSProfile:
        s = qos_settings(profile, depth)
        return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT if s["reliability"] == "best_effort"
                          else ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                          history=HistoryPolicy.KEEP_LAST, depth=s["depth"])

    class SemnavNode(rclpy.node.Node):
        def __init__(self) -> None:
            super().__init__(node_name)
            defaults = NodeParams()
            for f in fields(NodeParams):
                self.declare_parameter(f.name, getattr(defaults, f.name))
            values = {f.name: self.get_parameter(f.name).value for f in fields(NodeParams)}
            self.params = p = NodeParams.from_parameters(values)
            t0 = time.perf_counter()
            self.loop = make_loop(p, navigator, plan)
            self.get_logger().info(f"semnav: models loaded and warmed up in {time.perf_counter() - t0:.1f} s; "
                                   f"{'plan ' + p.plan if self.loop.plan is not None else 'waiting for a goal'}")
            msg_type = {"pointcloud2": "sensor_msgs.msg:PointCloud2", "laserscan": "sensor_msgs.msg:LaserScan",
                        "livox": "livox_ros_driver2.msg:CustomMsg"}[p.input_type]
            module, name = msg_type.split(":")
            lidar_cls = getattr(__import__(module, fromlist=[name]), name)
            self.cmd_cls = AccelStamped if p.command_mode == "accel" else TwistStamped
            self.pub_state = self.create_publisher(SemanticState, p.state_topic, 10)
            self.pub_cmd = self.create_publisher(self.cmd_cls, p.command_topic, 10)
            self.pub_diag = self.create_publisher(DiagnosticArray, p.diagnostics_topic, 10)
            self.pub_ackermann = None
            if p.command_mode == "ackermann" and p.ackermann_topic:
                from ackermann_msgs.msg import AckermannDriveStamped

                self.ackermann_cls = AckermannDriveStamped
                self.pub_ackermann = self.create_publisher(AckermannDriveStamped, p.ackermann_topic, 10)
            self.diag_cls = (DiagnosticArray, DiagnosticStatus, KeyValue)
            self.state_cls = SemanticState
            self.mount = Mount.from_params(p)
            self.tf_buffer = None
            if p.use_tf:
                from tf2_ros import Buffer, TransformListener

                self.tf_buffer = Buffer()
                self.tf_listener = TransformListener(self.tf_buffer, self)
            self.mount_from_tf = False
            self.last_diag = -math.inf
            self.create_subscription(Odometry, p.odom_topic, self._odom, qos(p.odom_qos, p.qos_depth))
            self.create_subscription(lidar_cls, p.lidar_topic, self._scan, qos(p.scan_qos, p.qos_depth))
            self.goal_active = False
            self.action = ActionServer(self, NavigatePlan, p.action_name, execute_callback=self._execute,
                                       goal_callback=self._goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
                                       callback_group=ReentrantCallbackGroup())
            self._goal_response = GoalResponse

        # --- inputs
        def _odom(self, msg) -> None:
            self.loop.on_odometry(msg)

        def _sensor_mount(self, msg) -> Mount:
            """base_frame <- scan frame from TF once it is there (looked up until found; a
            mount does not move), else the mount_* parameters."""
            if self.tf_buffer is None or self.mount_from_tf:
                return self.mount
            frame = self.params.sensor_frame or msg.header.frame_id
            if not frame or frame == self.params.base_frame:
                return self.mount
            try:
                from rclpy.time import Time

                tf = self.tf_buffer.lookup_transform(self.params.base_frame, frame, Time())
                self.mount, self.mount_from_tf = Mount.from_transform(tf), True
                self.get_logger().info(f"semnav: sensor mount {self.params.base_frame} <- {frame} from TF")
            except Exception as e:  # tf2 raises several unrelated types; the fallback covers them all
                self.get_logger().warning(f"semnav: no TF {self.params.base_frame} <- {frame} yet ({e}); "
                                          f"using the mount_* parameters", throttle_duration_sec=5.0)
            return self.mount

        def _scan(self, msg) -> None:
            try:
                out = self.loop.on_scan(msg, self._sensor_mount(msg))
            except (SemnavError, ValueError) as e:  # a malformed message: say why, command a stop
                self.get_logger().error(str(e))
                self._publish_command(msg.header, Command.stop())
                return
            if out is None:
                return
            self._publish_state(msg.header, out.state)
            self._publish_command(msg.header, out.command)
            if out.stamp - self.last_diag >= self.params.diagnostics_period or out.stamp < self.last_diag:
                self.last_diag = out.stamp
                self._publish_diagnostics(msg.header)

        # --- outputs
        def _publish_state(self, header, state: dict) -> None:
            m = self.state_cls()
            m.header.stamp, m.header.frame_id = header.stamp, self.params.base_frame
            for key, value in state.items():
                setattr(m, key, STATUS[value] if key == "status" else value)
            self.pub_state.publish(m)

        def _publish_command(self, header, cmd: Command) -> None:
            m = self.cmd_cls()
            m.header.stamp, m.header.frame_id = header.stamp, self.params.base_frame
            body = m.accel if self.params.command_mode == "accel" else m.twist
            body.linear.x, body.linear.y, body.linear.z = cmd.linear
            body.angular.x, body.angular.y, body.angular.z = cmd.angular
            self.pub_cmd.publish(m)
            if self.pub_ackermann is not None:
                a = self.ackermann_cls()
                a.header.stamp, a.header.frame_id = header.stamp, self.params.base_frame
                a.drive.speed, a.drive.steering_angle = float(cmd.linear[0]), float(cmd.steering)
                self.pub_ackermann.publish(a)

        def _publish_diagnostics(self, header) -> None:
            DiagnosticArray, DiagnosticStatus, KeyValue = self.diag_cls
            d = self.loop.diagnostics()
            status = DiagnosticStatus()
            status.level = bytes([d["level"]]) if isinstance(DiagnosticStatus().level, bytes) else d["level"]
            status.name, status.message, status.hardware_id = "semnav: navigator", d["message"], self.get_name()
            status.values = [KeyValue(key=k, value=f"{v:.3f}" if isinstance(v, float) else str(v))
                             for k, v in d["values"].items()]
            array = DiagnosticArray()
            array.header.stamp = header.stamp
            array.status = [status]
            self.pub_diag.publish(array)

        # --- the navigate_plan action
        def _goal(self, goal_request):
            return self._goal_response.REJECT if self.goal_active else self._goal_response.ACCEPT

        def _execute(self, goal_handle):
            return execute_plan_goal(self.loop, goal_handle, NavigatePlan, self.params.dt, self)

    return SemnavNode()


def execute_plan_goal(loop: NavigatorLoop, goal_handle, action_type, period: float, node, sleep=time.sleep):
    """The navigate_plan action's body: start the goal's plan (its text, else its file), then
    every `period` s send feedback until the plan is done or failed, or the goal is
    cancelled; returns the Result. `node.goal_active` guards against a second goal."""
    from semnav.maps.plan import PlanError, load_plan

    result = action_type.Result()
    node.goal_active = True
    try:
        goal = goal_handle.request
        try:
            plan = plan_from_text(goal.plan_yaml) if goal.plan_yaml else load_plan(goal.plan_file)
        except (PlanError, SemnavError) as e:
            goal_handle.abort()
            result.done, result.status, result.reason = False, "failed", f"bad plan: {e}"
            return result
        loop.start_plan(plan)
        while True:
            if goal_handle.is_cancel_requested:
                loop.stop_plan()
                goal_handle.canceled()
                result.done, result.status, result.reason = False, "canceled", "goal canceled"
                return result
            outcome = loop.outcome()
            if outcome is not None:
                result.done, result.status, result.reason = outcome["done"], outcome["status"], outcome["reason"]
                result.steps_completed = outcome["steps_completed"]
                (goal_handle.succeed if outcome["done"] else goal_handle.abort)()
                loop.stop_plan()
                return result
            fb = action_type.Feedback()
            f = loop.feedback()
            fb.behaviour, fb.plan_step, fb.confidence = f["behaviour"], f["plan_step"], f["confidence"]
            goal_handle.publish_feedback(fb)
            sleep(period)
    finally:
        node.goal_active = False


def replay_bag(path, loop: NavigatorLoop, lidar_topic: str | None = None, odom_topic: str | None = None) -> list:
    """Drive `loop` with a recorded bag's LiDAR and odometry messages in their recorded order,
    exactly as the node's callbacks would (no ROS needed: rosbags deserialises them). Returns
    the StepOutputs of the scans that were stepped. A robot's bag can so be checked offline
    before the node drives the robot."""
    from semnav.io.rosbag import _bag_path, make_typestore

    try:
        from rosbags.highlevel import AnyReader
    except ImportError as e:
        raise SemnavError("replaying a bag needs rosbags: pip install 'semnav[rosbag]'") from e
    lidar_topic = lidar_topic or loop.params.lidar_topic
    odom_topic = odom_topic or loop.params.odom_topic
    outputs = []
    with AnyReader([_bag_path(Path(path))], default_typestore=make_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in (lidar_topic, odom_topic)]
        if not any(c.topic == lidar_topic for c in conns):
            raise SemnavError(f"bag {path} has no topic {lidar_topic}; it has "
                              f"{', '.join(sorted({c.topic for c in reader.connections}))}")
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == odom_topic:
                loop.on_odometry(msg)
            else:
                out = loop.on_scan(msg)
                if out is not None:
                    outputs.append(out)
    return outputs


def replay_main(argv: list[str] | None = None) -> int:
    """`python -m semnav.io.ros2_node --replay BAG --plan FILE [--warmup-steps N]
    [--command-mode MODE]`: the node's logic on a bag, in this process (so the first step
    pays whatever warm-up did not); prints one JSON object with the first and median step
    latency and the statuses seen."""
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="python -m semnav.io.ros2_node --replay",
                                 description="Replay a bag through the node's logic (no ROS) and time each step.")
    ap.add_argument("--replay", required=True, metavar="BAG", help="ROS 1 or ROS 2 bag with /scan and /odom")
    ap.add_argument("--plan", required=True, metavar="FILE", help="plan file (semnav plan)")
    ap.add_argument("--warmup-steps", type=int, default=NodeParams.warmup_steps, help="0: no warm-up")
    ap.add_argument("--command-mode", default=NodeParams.command_mode, choices=COMMAND_MODES)
    ap.add_argument("--lidar-topic", default="/scan")
    ap.add_argument("--model", default="", help="perception model folder or classifier.onnx (default: shipped)")
    a = ap.parse_args(argv)
    params = NodeParams(plan=a.plan, warmup_steps=a.warmup_steps, command_mode=a.command_mode,
                        lidar_topic=a.lidar_topic, model=a.model)
    t0 = time.perf_counter()
    loop = make_loop(params)
    startup = time.perf_counter() - t0
    outputs = replay_bag(a.replay, loop)
    stepped = [o.latency for o in outputs if o.state["status"] not in ("idle", "waiting")]
    statuses = {k: sum(o.state["status"] == k for o in outputs) for k in STATUS}
    print(json.dumps({"startup_s": round(startup, 3), "warmup_steps": a.warmup_steps, "steps": len(stepped),
                      "first_step_ms": round(stepped[0] * 1e3, 3) if stepped else None,
                      "median_step_ms": round(float(np.median(stepped)) * 1e3, 3) if stepped else None,
                      "statuses": statuses}))
    return 0


def main(args: list[str] | None = None) -> None:  # pragma: no cover - needs rclpy
    """Entry point: `ros2 run semnav_ros navigator --ros-args --params-file params.yaml`
    (or `python -m semnav.io.ros2_node --ros-args ...`)."""
    try:
        import rclpy
        from rclpy.executors import MultiThreadedExecutor
    except ImportError as e:
        raise SystemExit("semnav ROS 2 node: rclpy is not importable; source your ROS 2 setup.bash "
                         "(see docs/ROS2.md)") from e
    rclpy.init(args=args)
    try:
        node = make_node()
    except SemnavError as e:
        rclpy.shutdown()
        raise SystemExit(f"semnav ROS 2 node: {e}") from e
    executor = MultiThreadedExecutor(num_threads=2)  # the action's loop beside the scan callbacks
    executor.add_node(node)
    try:
        executor.spin()
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":  # pragma: no cover
    import sys

    if "--replay" in sys.argv[1:]:
        raise SystemExit(replay_main(sys.argv[1:]))
    main()
