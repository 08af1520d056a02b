"""CARLA sensor data and poses -> semnav's frames (REP-103, ENU).

CARLA (Unreal Engine) is left-handed: x forward, y right, z up, yaw in degrees clockwise
seen from above. ROS and semnav are right-handed: x forward, y left, z up, angles
counter-clockwise. A point or vector goes across by negating y; a yaw by negating it
(and converting to radians). This is what the CARLA ROS bridge does for its LiDAR and
odometry topics (carla_ros_bridge/lidar.py, transforms.py).

A CARLA `LidarMeasurement.raw_data` (CARLA >= 0.9.10) is a flat buffer of float32
quadruples (x, y, z, intensity), one per point, in the sensor's own (left-handed) frame.
"""

from __future__ import annotations

import math

import numpy as np

from semnav.errors import SemnavError
from semnav.sensors.pc2scan import PointCloudToScanConfig, pointcloud_to_scan
from semnav.sensors.scan import ScanSpec
from semnav.sim3d.lidar import LidarConfig, cloud_to_scan

POINT_FIELDS = ("x", "y", "z", "intensity")


def lidar_buffer_to_array(raw_data) -> np.ndarray:
    """(N, 4) float32 (x, y, z, intensity) in CARLA's left-handed sensor frame, from a
    `LidarMeasurement.raw_data` buffer (bytes, memoryview or a uint8/float32 array)."""
    buf = np.frombuffer(raw_data, dtype=np.uint8) if not isinstance(raw_data, np.ndarray) else raw_data
    if buf.dtype == np.float32:
        flat = buf.reshape(-1)
    else:
        raw = np.ascontiguousarray(buf).view(np.uint8).reshape(-1)
        if raw.size % 16:
            raise SemnavError(f"CARLA LiDAR buffer of {raw.size} bytes is not a whole number of 16-byte points "
                              f"(float32 x, y, z, intensity): CARLA < 0.9.10 used 12-byte points; upgrade CARLA")
        flat = raw.view("<f4")
    if flat.size % 4:
        raise SemnavError(f"CARLA LiDAR buffer of {flat.size} floats is not a whole number of (x, y, z, intensity)")
    return flat.reshape(-1, 4)


def carla_to_ros_points(points: np.ndarray) -> np.ndarray:
    """CARLA sensor-frame points (N, >=3) -> right-handed (REP-103) points, same columns
    (y negated; intensity and any further columns kept)."""
    out = np.array(points, dtype=np.float32, copy=True)
    out[:, 1] = -out[:, 1]
    return out


def carla_lidar_to_scan(raw_data, spec: ScanSpec, cfg: PointCloudToScanConfig | LidarConfig) -> np.ndarray:
    """One CARLA LiDAR measurement -> one ScanSpec scan (n_beams,) float32, through
    pointcloud_to_laserscan semantics (`cfg`'s height band is in the sensor frame). With a
    `LidarConfig`, the 3D simulator's own conversion (`semnav.sim3d.lidar.cloud_to_scan`:
    the band above the ground under each point, each beam its 2 deg window; issue 15), so
    that CARLA's LiDAR reads as the simulator's does."""
    points = carla_to_ros_points(lidar_buffer_to_array(raw_data))
    if isinstance(cfg, LidarConfig):
        return cloud_to_scan(points[:, :3], spec, cfg)
    return pointcloud_to_scan(points, spec, cfg)


def carla_location_to_enu(x: float, y: float, z: float) -> np.ndarray:
    """A CARLA location or vector (m, m/s) -> ENU (x east, y north, z up)."""
    return np.array([x, -y, z], dtype=np.float64)


def carla_yaw_to_enu(yaw_deg: float) -> float:
    """CARLA yaw (degrees, clockwise from +x seen from above) -> ENU yaw (rad, CCW), wrapped to [-pi, pi)."""
    return (-math.radians(yaw_deg) + math.pi) % (2 * math.pi) - math.pi


def enu_to_carla_location(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Inverse of `carla_location_to_enu`."""
    return float(x), float(-y), float(z)


def enu_yaw_to_carla(yaw: float) -> float:
    """Inverse of `carla_yaw_to_enu`: ENU yaw (rad) -> CARLA yaw (degrees)."""
    return -math.degrees(yaw)
