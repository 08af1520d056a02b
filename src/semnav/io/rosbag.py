"""rosbag input (issue 7, part 3): ROS 1 bags and ROS 2 bags (sqlite3 or MCAP), read with
the `rosbags` library (the `rosbag` extra), into ScanSpec scans with poses and velocities.

LiDAR topics may carry sensor_msgs/LaserScan (resampled by `semnav.io.laserscan`),
sensor_msgs/PointCloud2 (fields, offsets, point_step, row_step and endianness honoured)
or the Livox driver's livox_ros_driver2/msg/CustomMsg (and the older livox_ros_driver's,
same layout), whose definition is registered from its message text below and whose points
are read straight from the serialised bytes (`livox_raw_points`). Point clouds go through
`semnav.sensors.pc2scan`. nav_msgs/Odometry gives x, y, yaw and the world-frame
velocity (its twist is in the child, body, frame and is rotated by the yaw).

Time of a message: its header stamp, or the bag's receive time where the stamp is zero or
where `bag_time` asks for it (a LiDAR whose clock is not synchronised with the odometry's
stamps from its own power-on time).
Odometry is interpolated linearly to each scan's time (yaw unwrapped); a scan further
than `odom_max_gap` from the nearest odometry message gets NaN pose and velocity.

As real drivers publish (issue 16, point 5):
- LaserScan fragments of one turn (consecutive messages whose sectors do not overlap,
  within `fragment_window` s) are joined into one scan (`semnav.io.laserscan.TurnAssembler`);
  the manifest's `unseen_beams` are the beams no scan covered, `partial_scans` counts the
  scans that missed part of that field of view (a dropped fragment).
- The sensor's mount (yaw, upside down) comes from `sensor_yaw` / `sensor_flip` when either
  is given, else from the bag's /tf_static chain up to the body frame, else none; a
  LaserScan's beams are turned (and mirrored) by it, a cloud's points rotated into the body
  frame, so that left stays left (`semnav.io.mount`).
- `range_min` is honoured alike on both paths: a LaserScan reading below it (or below the
  message's own range_min) and a beam that only blind-zone points reached are invalid.
"""

from __future__ import annotations

import math
import struct
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from semnav.errors import SemnavError
from semnav.io.laserscan import FRAGMENT_WINDOW, LaserScanGeometry, TurnAssembler
from semnav.io.mount import (BASE_FRAMES, IDENTITY_MOUNT, TF_MESSAGE, TF_STATIC, Mount, mount_from_tree,
                             static_transforms)
from semnav.sensors.pc2scan import PointCloudToScanConfig, pointcloud_to_raw_scan
from semnav.sensors.scan import ScanSpec

LASERSCAN = "sensor_msgs/msg/LaserScan"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
LIVOX_TYPES = ("livox_ros_driver2/msg/CustomMsg", "livox_ros_driver/msg/CustomMsg")
LIDAR_TYPES = (LASERSCAN, POINTCLOUD2, *LIVOX_TYPES)

# Message text of the Livox ROS driver 2 (livox_ros_driver2/msg/CustomPoint.msg, CustomMsg.msg).
LIVOX_CUSTOM_POINT_MSG = """\
uint32 offset_time      # offset time relative to the base time
float32 x               # X axis, unit:m
float32 y               # Y axis, unit:m
float32 z               # Z axis, unit:m
uint8 reflectivity      # reflectivity, 0~255
uint8 tag               # livox tag
uint8 line              # laser number in lidar
"""
LIVOX_CUSTOM_MSG = """\
std_msgs/Header header    # ROS standard message header
uint64 timebase          # The time of first point
uint32 point_num         # Total number of pointclouds
uint8  lidar_id          # Lidar device id number
uint8[3]  rsvd           # Reserved use
CustomPoint[] points     # Pointcloud data
"""

# sensor_msgs/PointField datatypes -> numpy type codes.
POINTFIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def _rosbags():
    try:
        import rosbags.highlevel  # noqa: F401
        import rosbags.typesys
    except ImportError as e:
        raise SemnavError("reading rosbags needs the 'rosbags' package: pip install 'semnav[rosbag]'") from e
    return rosbags


def livox_types() -> dict:
    """rosbags type definitions of the Livox CustomMsg and CustomPoint (driver 1 and 2)."""
    from rosbags.typesys import get_types_from_msg

    types: dict = {}
    for package in ("livox_ros_driver2", "livox_ros_driver"):
        types.update(get_types_from_msg(LIVOX_CUSTOM_POINT_MSG, f"{package}/msg/CustomPoint"))
        types.update(get_types_from_msg(LIVOX_CUSTOM_MSG, f"{package}/msg/CustomMsg"))
    return types


def make_typestore(ros2: bool = True):
    """The standard ROS message types (Humble or Noetic) plus the Livox messages: used for
    bags that embed no message definitions, and by the tests to write bags."""
    _rosbags()
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    store.register(livox_types())
    return store


def stamp_seconds(header) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def pointcloud2_points(msg) -> np.ndarray:
    """(N, 3) float64 x, y, z of a sensor_msgs/PointCloud2, honouring each field's offset
    and datatype, point_step, row_step and is_bigendian. Raises SemnavError on a cloud
    without x, y, z, with a field that does not fit its point, or with too little data."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        raise SemnavError(f"PointCloud2 has fields {sorted(fields)}; it needs x, y and z (missing {missing})")
    height, width = int(msg.height), int(msg.width)
    step, row_step = int(msg.point_step), int(msg.row_step)
    order = ">" if msg.is_bigendian else "<"
    formats, offsets = [], []
    for name in "xyz":
        f = fields[name]
        code = POINTFIELD_TYPES.get(int(f.datatype))
        if code is None:
            raise SemnavError(f"PointCloud2 field {name!r} has unknown datatype {f.datatype} "
                              f"(sensor_msgs/PointField knows 1..8)")
        if int(f.count) != 1:
            raise SemnavError(f"PointCloud2 field {name!r} has count {f.count}; expected 1")
        size = np.dtype(code).itemsize
        if f.offset < 0 or f.offset + size > step:
            raise SemnavError(f"PointCloud2 field {name!r} at offset {f.offset} ({size} bytes) does not fit "
                              f"in point_step {step}")
        formats.append(order + code)
        offsets.append(int(f.offset))
    if width * step > row_step and height > 1:
        raise SemnavError(f"PointCloud2 row_step {row_step} is shorter than width x point_step = {width * step}")
    raw = msg.data  # numpy (rosbags), bytes or array.array (rclpy)
    data = (np.frombuffer(raw, dtype=np.uint8) if isinstance(raw, (bytes, bytearray, memoryview))
            else np.ascontiguousarray(np.asarray(raw, dtype=np.uint8)))
    needed = (height - 1) * row_step + width * step if height * width else 0
    if data.size < needed:
        raise SemnavError(f"PointCloud2 is truncated: {data.size} bytes of data, {height} x {width} points of "
                          f"{step} bytes need {needed}")
    if needed == 0:
        return np.zeros((0, 3))
    dtype = np.dtype({"names": list("xyz"), "formats": formats, "offsets": offsets, "itemsize": step})
    cloud = np.ndarray((height, width), dtype=dtype, buffer=data, strides=(row_step, step))
    return np.column_stack([cloud[n].ravel().astype(np.float64) for n in "xyz"])


def livox_points(msg) -> np.ndarray:
    """(N, 3) float64 x, y, z of a deserialised Livox CustomMsg."""
    pts = msg.points
    if len(pts) == 0:
        return np.zeros((0, 3))
    return np.array([(p.x, p.y, p.z) for p in pts], dtype=np.float64)


def _livox_point_dtype(order: str) -> np.dtype:
    return np.dtype({"names": ["offset_time", "x", "y", "z", "reflectivity", "tag", "line"],
                     "formats": [order + "u4", order + "f4", order + "f4", order + "f4", "u1", "u1", "u1"],
                     "offsets": [0, 4, 8, 12, 16, 17, 18], "itemsize": 19})


def livox_raw_points(raw: bytes | memoryview, ros2: bool) -> tuple[float, np.ndarray] | None:
    """(header stamp s, (N, 3) x, y, z) read straight from a serialised Livox CustomMsg, or
    None when the bytes do not have exactly its layout (then deserialise it instead).

    rosbags builds a Python object per point, ~0.1 s for a MID-360's 20,000 points; this
    reads them as one strided numpy view. ROS 1 packs the 19-byte points; CDR aligns each
    to 4 bytes (stride 20, the last one unpadded), alignment counted from the end of the
    4-byte encapsulation header, whose second byte says the endianness."""
    buf = memoryview(raw).cast("B")
    size = len(buf)
    if ros2:
        if size < 4 or buf[0] != 0 or buf[1] not in (0, 1):
            return None
        order, base = ("<" if buf[1] == 1 else ">"), 4
    else:
        order, base = "<", 0
    u32 = np.dtype(order + "u4")

    def at(p: int, dtype) -> int | None:
        return int(np.frombuffer(buf, dtype, 1, p)[0]) if p + np.dtype(dtype).itemsize <= size else None

    def align(p: int, n: int) -> int:
        return p if not ros2 else base + -(-(p - base) // n) * n

    p = base + (4 if not ros2 else 0)  # ROS 1 headers start with a uint32 seq
    sec, nsec = at(p, np.dtype(order + "i4")), at(p + 4, u32)
    length = at(p + 8, u32)
    if sec is None or nsec is None or length is None:
        return None
    p = align(p + 12 + length, 8) + 8 + 4 + 1 + 3  # frame_id, timebase, point_num, lidar_id, rsvd
    p = align(p, 4)
    n = at(p, u32)
    if n is None:
        return None
    p += 4
    stride = 20 if ros2 else 19
    if size != p + (stride * (n - 1) + 19 if n else 0):
        return None
    if n == 0:
        return sec + 1e-9 * nsec, np.zeros((0, 3))
    pts = np.ndarray((n,), dtype=_livox_point_dtype(order), buffer=buf, offset=p, strides=(stride,))
    return sec + 1e-9 * nsec, np.column_stack([pts["x"], pts["y"], pts["z"]]).astype(np.float64)


def quaternion_yaw(q) -> float:
    """Yaw (rad) of a geometry_msgs/Quaternion (rotation about z of the ZYX Euler angles)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def odometry_state(msg) -> tuple[float, float, float, float, float]:
    """(x, y, yaw, vx, vy) of a nav_msgs/Odometry, velocity in the world (parent) frame."""
    p = msg.pose.pose
    yaw = quaternion_yaw(p.orientation)
    v = msg.twist.twist.linear
    c, s = math.cos(yaw), math.sin(yaw)
    return float(p.position.x), float(p.position.y), yaw, c * v.x - s * v.y, s * v.x + c * v.y


def interpolate_odometry(t: np.ndarray, t_odom: np.ndarray, states: np.ndarray, max_gap: float) -> np.ndarray:
    """States (x, y, yaw, vx, vy) at times `t`, linear between the odometry messages either
    side (yaw unwrapped, then wrapped to (-pi, pi]), held at the first or last message
    outside their span; NaN rows where the nearest message is more than `max_gap` seconds
    away, or where there is no odometry."""
    out = np.full((len(t), 5), np.nan)
    if len(t_odom) == 0:
        return out
    order = np.argsort(t_odom, kind="stable")
    t_odom, states = t_odom[order], states[order].copy()
    states[:, 2] = np.unwrap(states[:, 2])
    hi = np.clip(np.searchsorted(t_odom, t), 1, max(len(t_odom) - 1, 1))
    lo = hi - 1
    if len(t_odom) == 1:
        lo = hi = np.zeros(len(t), dtype=np.int64)
    t0, t1 = t_odom[lo], t_odom[hi]
    span = t1 - t0
    w = np.where(span > 0, (t - t0) / np.where(span > 0, span, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)
    out[:] = states[lo] + w[:, None] * (states[hi] - states[lo])
    out[:, 2] = np.angle(np.exp(1j * out[:, 2]))
    ok = np.minimum(np.abs(t - t0), np.abs(t - t1)) <= max_gap
    out[~ok] = np.nan
    return out


@dataclass(frozen=True)
class BagIngestConfig:
    """How a bag becomes scans."""

    lidar_topic: str  # topic of LaserScan, PointCloud2 or Livox CustomMsg
    odom_topic: str | None  # nav_msgs/Odometry topic; None: no poses (NaN)
    odom_max_gap: float  # s, farthest odometry may be from a scan for a pose
    min_height: float | None  # m, point band for point clouds (required for them)
    max_height: float | None  # m
    min_period: float = 0.0  # s; a scan sooner than MIN_STEP_SHARE of this after the last one kept is dropped
    bag_time: bool = False  # time messages by the bag's receive time, not their header stamps
    range_min: float = 0.0  # m, closest return kept, LaserScan and point clouds alike (below: invalid)
    fragment_window: float = FRAGMENT_WINDOW  # s; LaserScan fragments of one turn lie within this of its first (0: off)
    sensor_yaw: float | None = None  # rad, the sensor's yaw on the robot; None: from /tf_static, else 0
    sensor_flip: bool | None = None  # the sensor is mounted upside down; None: from /tf_static, else upright
    base_frame: str = ""  # body frame the mount is looked up to in /tf_static ("": base_link, else base_footprint)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fragment_window) and self.fragment_window >= 0):
            raise SemnavError(f"fragment window must be >= 0 s, got {self.fragment_window}")
        if self.sensor_yaw is not None and not math.isfinite(self.sensor_yaw):
            raise SemnavError(f"sensor yaw must be a finite number of radians, got {self.sensor_yaw}")
        if not (math.isfinite(self.range_min) and self.range_min >= 0):
            raise SemnavError(f"range_min must be >= 0 m, got {self.range_min}")

    def to_dict(self) -> dict:
        return asdict(self)


# A scan sooner than this share of the control period after the last one stepped is skipped
# (the ROS 2 node's rule; the slack absorbs jitter in a scanner running at the control rate).
MIN_STEP_SHARE = 0.9


def decimate(stamps: np.ndarray, min_period: float) -> np.ndarray:
    """Indices of the scans kept when each must come at least MIN_STEP_SHARE x min_period
    after the last one kept: the ROS 2 node's rule, so a replay sees what the node acts on."""
    if min_period <= 0:
        return np.arange(len(stamps))
    keep, last = [], -np.inf
    for i, t in enumerate(stamps.tolist()):
        if t - last >= MIN_STEP_SHARE * min_period:
            keep.append(i)
            last = t
    return np.asarray(keep, dtype=np.int64)


def _bag_path(path: Path) -> Path:
    """The path AnyReader wants: a ROS 1 .bag file or a ROS 2 bag folder."""
    if not path.exists():
        raise SemnavError(f"bag {path} does not exist")
    return path.parent if path.is_file() and path.suffix in (".db3", ".mcap") else path


def _check_ros2_folder(path: Path, folder: Path) -> Path:
    """A one-line error for a folder (or a lone .db3 / .mcap) without the bag's metadata.yaml."""
    if folder.is_dir() and not (folder / "metadata.yaml").is_file():
        try:
            files = sorted(p.name for p in folder.iterdir() if p.suffix in (".db3", ".mcap"))
        except OSError:
            files = []
        if files:
            raise SemnavError(f"{path}: ROS 2 bag file(s) {', '.join(files)} without the bag's metadata.yaml beside "
                              f"them in {folder}: copy the whole bag folder, or rebuild it with "
                              f"`ros2 bag reindex {folder}`")
        raise SemnavError(f"{path} is not a ROS 2 bag folder (no metadata.yaml) nor a ROS 1 .bag file")
    return folder


def _open_reader(paths: list[Path]):
    """An open AnyReader over one ROS 2 bag or one or more ROS 1 bags (a split recording)."""
    _rosbags()
    from rosbags.highlevel import AnyReader, AnyReaderError

    bags = [_bag_path(p) for p in paths]
    ros1 = [b.suffix == ".bag" for b in bags]
    if len(bags) > 1 and not all(ros1):
        raise SemnavError("several bags can be read together only when all are ROS 1 .bag files")
    if not ros1[0]:
        _check_ros2_folder(paths[0], bags[0])
    store = make_typestore(ros2=not ros1[0])
    try:
        reader = AnyReader(bags, default_typestore=store)
        reader.open()
    except (AnyReaderError, FileNotFoundError, struct.error, ValueError, KeyError, OSError) as e:
        raise SemnavError(f"cannot read bag {_names(paths)}: {e}") from e
    return reader


def _names(paths: list[Path]) -> str:
    return ", ".join(str(p) for p in paths)


def _as_paths(path: str | Path | list) -> list[Path]:
    return [Path(p) for p in path] if isinstance(path, (list, tuple)) else [Path(path)]


def _topic_list(reader) -> str:
    return ", ".join(f"{name} ({info.msgtype})" for name, info in sorted(reader.topics.items())) or "none"


def _wants_tf(cfg: BagIngestConfig) -> bool:
    return cfg.sensor_yaw is None and cfg.sensor_flip is None


def read_static_transforms(reader, path: str) -> dict:
    """child frame -> (parent, Mount) of every tf2_msgs/TFMessage on the bag's /tf_static
    (empty when it has none)."""
    conns = [c for c in reader.connections if c.topic.lstrip("/") == TF_STATIC.lstrip("/") and c.msgtype == TF_MESSAGE]
    if not conns:
        return {}
    msgs = []
    for conn, _, raw in reader.messages(connections=conns):
        try:
            msgs.append(reader.deserialize(raw, conn.msgtype))
        except Exception as e:  # rosbags raises assorted errors on a cut-off message
            raise SemnavError(f"bag {path}: a {TF_STATIC} message cannot be decoded (truncated or corrupt): {e}") from e
    return static_transforms(msgs)


class SensorMounts:
    """Mount of each sensor frame (issue 16, point 5): from --sensor-yaw / --sensor-flip when
    either is given (they override /tf_static), else from the bag's /tf_static chain up to the
    body frame, else none (the scan frame is taken as the body frame)."""

    def __init__(self, cfg: BagIngestConfig, tree: dict) -> None:
        self.cfg, self.tree = cfg, tree
        self.by_frame: dict[str, tuple[str, Mount]] = {}

    def __getitem__(self, frame: str) -> Mount:
        if frame not in self.by_frame:
            cfg = self.cfg
            if not _wants_tf(cfg):
                base, mount = "", Mount.from_yaw_flip(cfg.sensor_yaw or 0.0, bool(cfg.sensor_flip))
            else:
                found = mount_from_tree(self.tree, frame, (cfg.base_frame,) if cfg.base_frame else BASE_FRAMES)
                base, mount = found if found is not None else ("", IDENTITY_MOUNT)
            self.by_frame[frame] = (base, mount)
        return self.by_frame[frame][1]

    def to_base(self, frame: str, points: np.ndarray) -> np.ndarray:
        mount = self[frame]
        return points if mount is IDENTITY_MOUNT else mount.points_to_base(points)

    def report(self) -> dict:
        """frame -> where its mount came from, its yaw (rad), upside down, and the body frame."""
        return {frame: {**mount.to_dict(), "base_frame": base} for frame, (base, mount) in self.by_frame.items()}


def bag_topics(path: str | Path | list) -> dict[str, str]:
    """Topic -> message type of a bag (or of split ROS 1 bags together)."""
    reader = _open_reader(_as_paths(path))
    try:
        return {name: info.msgtype for name, info in reader.topics.items()}
    finally:
        reader.close()


def read_bag(path: str | Path | list, cfg: BagIngestConfig, spec: ScanSpec,
             progress: bool = False) -> tuple[dict, dict]:
    """Scans and odometry of a bag (or of split ROS 1 bags, in time order) -> (arrays,
    manifest fields). Arrays as `semnav collect` writes them (scans, pose, velocity, step,
    robot) plus `time` (s since the first scan) and `stamp` (s, absolute), without
    behaviour labels."""
    paths = _as_paths(path)
    path = _names(paths)
    reader = _open_reader(paths)
    try:
        topics = reader.topics
        if cfg.lidar_topic not in topics:
            raise SemnavError(f"bag {path} has no topic {cfg.lidar_topic!r}; its topics: {_topic_list(reader)}")
        lidar_type = topics[cfg.lidar_topic].msgtype
        if lidar_type not in LIDAR_TYPES:
            raise SemnavError(f"topic {cfg.lidar_topic} carries {lidar_type}; semnav reads {', '.join(LIDAR_TYPES)}")
        if cfg.odom_topic is not None:
            if cfg.odom_topic not in topics:
                raise SemnavError(f"bag {path} has no topic {cfg.odom_topic!r}; its topics: {_topic_list(reader)}")
            if topics[cfg.odom_topic].msgtype != ODOMETRY:
                raise SemnavError(f"topic {cfg.odom_topic} carries {topics[cfg.odom_topic].msgtype}, not {ODOMETRY}")
        pc_cfg = None
        if lidar_type != LASERSCAN:
            if cfg.min_height is None or cfg.max_height is None:
                raise SemnavError(f"topic {cfg.lidar_topic} carries point clouds ({lidar_type}): give the height "
                                  f"band with --min-height and --max-height (m above the sensor)")
            pc_cfg = PointCloudToScanConfig.for_spec(spec, min_height=cfg.min_height, max_height=cfg.max_height,
                                                     range_min=cfg.range_min)
        mounts = SensorMounts(cfg, read_static_transforms(reader, path) if _wants_tf(cfg) else {})
        wanted = [c for c in reader.connections if c.topic in (cfg.lidar_topic, cfg.odom_topic)]
        scans, scan_t, seen, fragments, odom_t, odom = [], [], [], [], [], []
        assembler = TurnAssembler(spec, cfg.fragment_window)
        livox_frames: dict[int, str] = {}  # connection id -> frame of its messages (the fast path skips headers)
        all_seen = np.ones(spec.n_beams, dtype=bool)

        def take(turns) -> None:
            for turn in turns:
                scans.append(turn.ranges)
                scan_t.append(turn.stamp)
                seen.append(turn.seen)
                fragments.append(turn.fragments)

        total = sum(topics[t].msgcount for t in {cfg.lidar_topic, cfg.odom_topic} if t is not None)
        messages = reader.messages(connections=wanted)
        lidar_messages = 0
        for i, (conn, bag_ns, raw) in enumerate(tqdm(messages, total=total, desc="read bag", disable=not progress,
                                                      unit="msg")):
            lidar_messages += conn.topic == cfg.lidar_topic
            if conn.msgtype in LIVOX_TYPES and conn.id in livox_frames \
                    and (fast := livox_raw_points(raw, reader.is2)) is not None:
                stamp, points = fast
                scans.append(pointcloud_to_raw_scan(mounts.to_base(livox_frames[conn.id], points), spec, pc_cfg))
                scan_t.append(stamp if stamp and not cfg.bag_time else bag_ns * 1e-9)
                seen.append(all_seen)
                fragments.append(1)
                continue
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as e:  # rosbags raises assorted errors on a cut-off message
                raise SemnavError(f"bag {path}: message {i} on {conn.topic} cannot be decoded "
                                  f"(truncated or corrupt): {e}") from e
            t = (not cfg.bag_time and stamp_seconds(msg.header)) or bag_ns * 1e-9
            if conn.topic == cfg.odom_topic:
                odom_t.append(t)
                odom.append(odometry_state(msg))
                continue
            frame = str(msg.header.frame_id)
            if conn.msgtype == LASERSCAN:
                geom = LaserScanGeometry.of_message(msg).closest(cfg.range_min).mounted(*mounts[frame].planar)
                take(assembler.add(t, np.asarray(msg.ranges), geom))
                continue
            if conn.msgtype == POINTCLOUD2:
                points = pointcloud2_points(msg)
            else:
                livox_frames[conn.id] = frame
                points = livox_points(msg)
            scans.append(pointcloud_to_raw_scan(mounts.to_base(frame, points), spec, pc_cfg))
            scan_t.append(t)
            seen.append(all_seen)
            fragments.append(1)
        take(assembler.finish())
    except SemnavError:
        raise
    except (struct.error, ValueError, KeyError, OSError, EOFError) as e:
        raise SemnavError(f"bag {path} cannot be read (truncated or corrupt?): {e}") from e
    finally:
        reader.close()
    if not scans:
        raise SemnavError(f"topic {cfg.lidar_topic} in {path} has no messages")
    stamp = np.asarray(scan_t)
    order = np.argsort(stamp, kind="stable")
    order = order[decimate(stamp[order], cfg.min_period)]
    stamp = stamp[order]
    state = interpolate_odometry(stamp, np.asarray(odom_t), np.asarray(odom).reshape(-1, 5), cfg.odom_max_gap)
    n = len(stamp)
    seen = np.stack(seen)
    covered = seen.any(axis=0)  # the sensor's field of view: beams some scan saw
    raw = np.stack(scans)[order]
    # The beams each scan saw and read (REP-117: NaN or -inf is no reading), kept beside the
    # sanitised ranges so that replay hands a mask model what the sensor did not see.
    readable = spec.contract(raw)[1]
    arrays = {
        "scans": spec.sanitize(raw).astype(np.float32),
        "valid": seen[order] & readable,
        "pose": state[:, :3].astype(np.float32),
        "velocity": state[:, 3:].astype(np.float32),
        "robot": np.zeros(n, dtype=np.int16),
        "step": np.arange(n, dtype=np.int32),
        "time": stamp - stamp[0],
        "stamp": stamp,
    }
    info = {
        "lidar_type": lidar_type,
        "odometry_messages": len(odom_t),
        "scans_with_pose": int(np.isfinite(state[:, 0]).sum()),
        "pointcloud_to_scan": pc_cfg.to_dict() if pc_cfg else None,
        "unseen_beams": np.flatnonzero(~covered).tolist(),
        "partial_scans": int((covered & ~seen[order]).any(axis=1).sum()),
        "fragments_per_scan": int(np.median(np.asarray(fragments)[order])),
        "mount": mounts.report(),
        "lidar_messages": lidar_messages,
        "duration_s": float(stamp[-1] - stamp[0]),
    }
    return arrays, info
