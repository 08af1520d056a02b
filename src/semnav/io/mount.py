"""Where a LiDAR sits on the robot (issue 16, point 5): the rotation and offset of the
sensor frame in the body frame (base_link, x forward, y left; REP-103), from TF (the ROS 2
node's tf2 lookup, a bag's /tf_static) or from parameters (a yaw and an upside-down flag,
or ZYX Euler angles).

A scanner mounted upside down sees the world mirrored: its y axis points right. Without the
mount, left and right swap; with it, a LaserScan's beam at sensor angle `a` lies at body
angle `yaw + flip * a` (`Mount.planar`), and a point cloud's points are rotated into the
body frame (`Mount.points_to_base`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semnav.errors import SemnavError

TF_STATIC = "/tf_static"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
# Body frames tried, in order, when none is named (REP-105: base_link, else base_footprint).
BASE_FRAMES = ("base_link", "base_footprint")


def rotation_matrix(q) -> np.ndarray:
    """3x3 rotation of a unit quaternion with fields x, y, z, w (normalised here)."""
    x, y, z, w = (float(q.x), float(q.y), float(q.z), float(q.w))
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n > 0):
        raise SemnavError(f"quaternion ({x}, {y}, {z}, {w}) is not a rotation")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def euler_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (ZYX Euler angles, rad, as tf2 and REP-103 use)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class Mount:
    """Where the LiDAR sits on the robot: base_frame <- sensor frame, p_base = R p + t."""

    rotation: np.ndarray  # (3, 3)
    translation: np.ndarray  # (3,) m
    source: str = "parameters"  # "tf", "tf_static", "arguments", "parameters" or "identity"

    @classmethod
    def from_euler(cls, x: float, y: float, z: float, roll: float, pitch: float, yaw: float,
                   source: str = "parameters") -> "Mount":
        return cls(euler_matrix(roll, pitch, yaw), np.array([x, y, z], dtype=np.float64), source)

    @classmethod
    def from_params(cls, p) -> "Mount":
        """From anything with mount_x, mount_y, mount_z, mount_roll, mount_pitch, mount_yaw
        (the ROS 2 node's NodeParams)."""
        return cls.from_euler(p.mount_x, p.mount_y, p.mount_z, p.mount_roll, p.mount_pitch, p.mount_yaw)

    @classmethod
    def from_yaw_flip(cls, yaw: float, flip: bool, source: str = "arguments") -> "Mount":
        """A level sensor turned `yaw` rad about the body's z axis, and upside down when
        `flip` (rolled by pi about its own x axis: x still forward, y right, z down)."""
        if not math.isfinite(yaw):
            raise SemnavError(f"sensor yaw must be a finite number of radians, got {yaw}")
        return cls(euler_matrix(math.pi if flip else 0.0, 0.0, yaw), np.zeros(3), source)

    @classmethod
    def from_transform(cls, transform, source: str = "tf") -> "Mount":
        """From a geometry_msgs/TransformStamped (what tf2's lookup_transform returns)."""
        tf = transform.transform
        t = np.array([float(tf.translation.x), float(tf.translation.y), float(tf.translation.z)])
        if not np.isfinite(t).all():
            raise SemnavError(f"TF mount translation {t} is not finite")
        return cls(rotation_matrix(tf.rotation), t, source)

    def then(self, child: "Mount") -> "Mount":
        """self (A <- B) composed with child (B <- C): A <- C."""
        return Mount(self.rotation @ child.rotation, self.rotation @ child.translation + self.translation,
                     self.source)

    @property
    def planar(self) -> tuple[float, float]:
        """(yaw rad of the sensor's x axis in the base plane, +1 upright / -1 upside down)."""
        r = self.rotation
        return math.atan2(r[1, 0], r[0, 0]), (1.0 if r[2, 2] >= 0 else -1.0)

    def points_to_base(self, points: np.ndarray) -> np.ndarray:
        """Sensor-frame points (N, 3) rotated into base_frame and shifted by the mount's x, y;
        heights stay relative to the sensor's origin, so the height band keeps its meaning."""
        shift = np.array([self.translation[0], self.translation[1], 0.0])
        return points @ self.rotation.T + shift

    def to_dict(self) -> dict:
        yaw, flip = self.planar
        return {"source": self.source, "yaw": yaw, "upside_down": flip < 0,
                "translation": [float(v) for v in self.translation]}


IDENTITY_MOUNT = Mount(np.eye(3), np.zeros(3), "identity")


def static_transforms(messages) -> dict[str, tuple[str, "Mount"]]:
    """child frame -> (parent frame, parent <- child Mount) of tf2_msgs/TFMessage messages
    (a bag's /tf_static); a later transform of the same child replaces an earlier one, as
    tf2 does. Frame names lose a leading '/' (ROS 1 style)."""
    tree: dict[str, tuple[str, Mount]] = {}
    for msg in messages:
        for tf in msg.transforms:
            child = str(tf.child_frame_id).lstrip("/")
            tree[child] = (str(tf.header.frame_id).lstrip("/"), Mount.from_transform(tf, "tf_static"))
    return tree


def mount_from_tree(tree: dict[str, tuple[str, "Mount"]], sensor_frame: str,
                    base_frames: tuple[str, ...] = BASE_FRAMES) -> tuple[str, "Mount"] | None:
    """(base frame, base <- sensor Mount) for the first of `base_frames` on the chain of
    parents above `sensor_frame`, or None when none is (or the sensor frame is a base frame:
    then the scan is already in the body frame)."""
    sensor_frame = sensor_frame.lstrip("/")
    chain, frame, seen = [], sensor_frame, {sensor_frame}
    while frame in tree:
        parent, m = tree[frame]
        chain.append((parent, m))
        if parent in seen:  # a loop in the tree: stop
            break
        seen.add(parent)
        frame = parent
    for base in base_frames:
        if base == sensor_frame:
            return None
        acc = None
        for parent, m in chain:
            acc = m if acc is None else m.then(acc)
            if parent == base:
                return base, Mount(acc.rotation, acc.translation, "tf_static")
    return None
