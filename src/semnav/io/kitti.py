"""KITTI and SemanticKITTI sequences -> ScanSpec scans (issue 7, part 5), so the
classifier can be evaluated on external data (paper section IV-B).

A sequence folder holds `velodyne/NNNNNN.bin` (float32 x, y, z, reflectance per point, in
the Velodyne frame: x forward, y left, z up, origin 1.73 m above the road), and where
present `labels/NNNNNN.label` (SemanticKITTI: one uint32 per point, lower 16 bits the
semantic class, upper 16 the instance id), `poses.txt` (one 3x4 row-major matrix per
scan; SemanticKITTI puts it in the sequence folder, KITTI odometry in
`../../poses/<sequence>.txt`), `calib.txt` (its `Tr:` line maps Velodyne to camera 0
coordinates) and `times.txt` (seconds per scan).

Poses are camera-0 poses; they are moved into the Velodyne frame with `Tr` (`T_velo =
Tr^-1 P Tr`), or with KITTI's nominal axis permutation where there is no calib.txt, and
give x, y and yaw. Velocities are finite differences over times.txt (NaN without it).
Each beam also records the SemanticKITTI class and instance of the point that set it
(0, "unlabeled", where no point did).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from semnav.errors import SemnavError
from semnav.sensors.pc2scan import PointCloudToScanConfig, pointcloud_to_ranges
from semnav.sensors.scan import ScanSpec

# Velodyne -> camera 0 axes (cam x = -velo y, cam y = -velo z, cam z = velo x): KITTI's
# nominal mounting, used when calib.txt is absent.
NOMINAL_TR = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def read_velodyne(path: str | Path) -> np.ndarray:
    """(N, 4) float32 x, y, z, reflectance of one KITTI .bin file."""
    path = Path(path)
    raw = path.read_bytes()
    if len(raw) % 16:
        raise SemnavError(f"{path} is truncated: {len(raw)} bytes is not a whole number of 16-byte points")
    return np.frombuffer(raw, dtype="<f4").reshape(-1, 4)


def read_labels(path: str | Path, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(semantic, instance) uint16 arrays (N,) of one SemanticKITTI .label file."""
    path = Path(path)
    raw = path.read_bytes()
    if len(raw) != 4 * n_points:
        raise SemnavError(f"{path} has {len(raw)} bytes; its scan has {n_points} points, so it needs "
                          f"{4 * n_points} (truncated or mismatched)")
    label = np.frombuffer(raw, dtype="<u4")
    return (label & 0xFFFF).astype(np.uint16), (label >> 16).astype(np.uint16)


def read_poses(path: str | Path) -> np.ndarray:
    """(T, 4, 4) poses from a KITTI poses file (12 row-major numbers per line)."""
    path = Path(path)
    rows = []
    for i, line in enumerate(path.read_text().splitlines()):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError as e:
            raise SemnavError(f"{path} line {i + 1} is not numbers: {e}") from e
        if len(values) != 12:
            raise SemnavError(f"{path} line {i + 1} has {len(values)} numbers; a 3x4 pose needs 12")
        rows.append(values)
    out = np.tile(np.eye(4), (len(rows), 1, 1))
    if rows:
        out[:, :3, :] = np.asarray(rows).reshape(-1, 3, 4)
    return out


def read_calib_tr(path: str | Path) -> np.ndarray | None:
    """The 4x4 Velodyne -> camera 0 transform of a calib.txt, or None without a Tr line."""
    for line in Path(path).read_text().splitlines():
        if line.startswith("Tr:"):
            values = line.split()[1:]
            if len(values) != 12:
                raise SemnavError(f"{path}: Tr has {len(values)} numbers; expected 12")
            tr = np.eye(4)
            tr[:3, :] = np.asarray(values, dtype=float).reshape(3, 4)
            return tr
    return None


def velodyne_poses(cam_poses: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """Camera-0 poses -> Velodyne-frame poses, `Tr^-1 P Tr`: the pose of the Velodyne in the
    frame of the first scan's Velodyne."""
    return np.linalg.inv(tr) @ cam_poses @ tr


def planar_pose(poses: np.ndarray) -> np.ndarray:
    """(T, 3) x, y, yaw of (T, 4, 4) z-up poses."""
    return np.column_stack([poses[:, 0, 3], poses[:, 1, 3], np.arctan2(poses[:, 1, 0], poses[:, 0, 0])])


def _find_poses(seq: Path) -> Path | None:
    for candidate in (seq / "poses.txt", seq.parent.parent / "poses" / f"{seq.name}.txt"):
        if candidate.is_file():
            return candidate
    return None


def read_kitti_sequence(seq_dir: str | Path, spec: ScanSpec, cfg: PointCloudToScanConfig,
                        progress: bool = False) -> tuple[dict, dict]:
    """One sequence -> (arrays, manifest fields): scans, pose (NaN without poses),
    velocity (NaN without poses and times), step, robot, time, and with labels
    beam_semantic and beam_instance (T, n_beams) uint16."""
    seq = Path(seq_dir)
    if not seq.is_dir():
        raise SemnavError(f"KITTI sequence folder {seq} does not exist")
    bins = sorted((seq / "velodyne").glob("*.bin"))
    if not bins:
        raise SemnavError(f"{seq} has no velodyne/*.bin scans: give a KITTI sequence folder (e.g. sequences/00)")
    label_dir = seq / "labels"
    has_labels = label_dir.is_dir() and any(label_dir.glob("*.label"))
    n = len(bins)
    scans = np.empty((n, spec.n_beams), dtype=np.float32)
    semantic = np.zeros((n, spec.n_beams), dtype=np.uint16) if has_labels else None
    instance = np.zeros((n, spec.n_beams), dtype=np.uint16) if has_labels else None
    for i, path in enumerate(tqdm(bins, desc=f"kitti {seq.name}", disable=not progress, unit="scan")):
        points = read_velodyne(path)
        ranges, winner = pointcloud_to_ranges(points, cfg, return_index=True)
        scans[i] = spec.sanitize(ranges)
        if has_labels:
            label_path = label_dir / f"{path.stem}.label"
            if not label_path.is_file():
                raise SemnavError(f"{label_path} is missing (the sequence has labels for other scans)")
            sem, ins = read_labels(label_path, len(points))
            hit = winner >= 0
            semantic[i, hit] = sem[winner[hit]]
            instance[i, hit] = ins[winner[hit]]

    pose = np.full((n, 3), np.nan)
    velocity = np.full((n, 2), np.nan)
    pose_file = _find_poses(seq)
    calib = seq / "calib.txt"
    tr = read_calib_tr(calib) if calib.is_file() else None
    if pose_file is not None:
        cam = read_poses(pose_file)
        if len(cam) != n:
            raise SemnavError(f"{pose_file} has {len(cam)} poses for {n} scans")
        pose = planar_pose(velodyne_poses(cam, NOMINAL_TR if tr is None else tr))
    times_file = seq / "times.txt"
    time = np.full(n, np.nan)
    if times_file.is_file():
        try:
            time = np.loadtxt(times_file, dtype=np.float64, ndmin=1)
        except (ValueError, UnicodeDecodeError) as e:
            raise SemnavError(f"{times_file} is not one time in seconds per line: {' '.join(str(e).split())}") \
                from None
        if time.ndim != 1 or not np.isfinite(time).all():
            raise SemnavError(f"{times_file} must hold one finite time in seconds per line")
        if len(time) != n:
            raise SemnavError(f"{times_file} has {len(time)} times for {n} scans")
        if pose_file is not None and n > 1:
            velocity = np.column_stack([np.gradient(pose[:, 0], time), np.gradient(pose[:, 1], time)])
    arrays = {
        "scans": scans,
        "pose": pose.astype(np.float32),
        "velocity": velocity.astype(np.float32),
        "robot": np.zeros(n, dtype=np.int16),
        "step": np.arange(n, dtype=np.int32),
        "time": time,
    }
    if has_labels:
        arrays["beam_semantic"] = semantic
        arrays["beam_instance"] = instance
    info = {
        "sequence": str(seq),
        "scans": n,
        "labels": bool(has_labels),
        "poses_file": str(pose_file) if pose_file else None,
        "velodyne_to_camera": "calib.txt Tr" if tr is not None else ("nominal" if pose_file else None),
        "times_file": str(times_file) if times_file.is_file() else None,
        "pointcloud_to_scan": cfg.to_dict(),
    }
    return arrays, info
