"""KITTI / SemanticKITTI input: small synthetic sequences with known scans, labels and poses."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from semnav.cli import main
from semnav.artifacts import load_npz
from semnav.errors import SemnavError
from semnav.io.kitti import NOMINAL_TR, read_kitti_sequence, read_labels, read_poses, read_velodyne
from semnav.sensors.pc2scan import PointCloudToScanConfig
from semnav.sensors.scan import ScanSpec

SPEC = ScanSpec()
CFG = PointCloudToScanConfig.for_spec(SPEC, min_height=-1.2, max_height=0.5)
N = 3
BUILDING, POLE, ROAD = 50, 80, 40  # SemanticKITTI classes


def pose(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, 0.0], [0, 0, 0, 1]])


def velo_truth(k: int) -> tuple[float, float, float]:
    return float(k), 0.5 * k, 0.1 * k


def make_sequence(root: Path, calib: np.ndarray | None, labels: bool = True, times: bool = True) -> Path:
    seq = root / "sequences" / "07"
    (seq / "velodyne").mkdir(parents=True)
    if labels:
        (seq / "labels").mkdir()
    poses = []
    tr = NOMINAL_TR if calib is None else calib
    for k in range(N):
        d = 4.0 + k
        pts = np.array([[d, 0.0, 0.0, 0.3],            # wall ahead, building
                        [d, 0.3, 0.1, 0.3],            # wall, farther
                        [0.0, 3.0, -0.5, 0.9],         # pole at +90 deg
                        [1.0, 0.0, -1.7, 0.1]],        # road: below the band
                       dtype="<f4")
        pts.tofile(seq / "velodyne" / f"{k:06d}.bin")
        if labels:
            sem = np.array([BUILDING, BUILDING, POLE, ROAD], dtype=np.uint32)
            inst = np.array([0, 0, 7, 0], dtype=np.uint32)
            ((inst << 16) | sem).astype("<u4").tofile(seq / "labels" / f"{k:06d}.label")
        # Camera-0 pose whose Velodyne pose is velo_truth(k): P = Tr V Tr^-1.
        poses.append((tr @ pose(*velo_truth(k)) @ np.linalg.inv(tr))[:3].ravel())
    np.savetxt(seq / "poses.txt", np.asarray(poses))
    if calib is not None:
        (seq / "calib.txt").write_text("P0: " + " ".join(["0"] * 12) + "\nTr: " + " ".join(map(str, calib[:3].ravel()))
                                       + "\n")
    if times:
        np.savetxt(seq / "times.txt", 0.1 * np.arange(N))
    return seq


CALIB = NOMINAL_TR.copy()
CALIB[:3, 3] = [0.1, -0.08, -0.27]


@pytest.mark.parametrize("calib", [None, CALIB], ids=["nominal", "calib"])
def test_sequence_scans_labels_poses(tmp_path, calib):
    seq = make_sequence(tmp_path, calib)
    arrays, info = read_kitti_sequence(seq, SPEC, CFG)
    assert arrays["scans"].shape == (N, 36)
    for k in range(N):
        exp = np.full(36, SPEC.range_max)
        exp[0], exp[9] = 4.0 + k, 3.0
        np.testing.assert_allclose(arrays["scans"][k], exp, rtol=1e-6)
        np.testing.assert_allclose(arrays["pose"][k], velo_truth(k), atol=1e-5)
    sem, inst = arrays["beam_semantic"], arrays["beam_instance"]
    assert (sem[:, 0] == BUILDING).all() and (sem[:, 9] == POLE).all() and (inst[:, 9] == 7).all()
    assert (sem[:, 1:9] == 0).all()  # no point: unlabeled
    np.testing.assert_allclose(arrays["velocity"], np.tile([10.0, 5.0], (N, 1)), rtol=1e-5)
    assert info["velodyne_to_camera"] == ("nominal" if calib is None else "calib.txt Tr")


def test_kitti_odometry_layout_and_missing_extras(tmp_path):
    seq = make_sequence(tmp_path, None, labels=False, times=False)
    (tmp_path / "poses").mkdir()
    (seq / "poses.txt").rename(tmp_path / "poses" / "07.txt")  # dataset/poses/07.txt, as KITTI odometry ships it
    # the odometry layout is dataset/sequences/07 + dataset/poses/07.txt
    arrays, info = read_kitti_sequence(seq, SPEC, CFG)
    assert "beam_semantic" not in arrays and not info["labels"]
    np.testing.assert_allclose(arrays["pose"][2], velo_truth(2), atol=1e-5)
    assert np.isnan(arrays["velocity"]).all() and np.isnan(arrays["time"]).all()


def test_readers(tmp_path):
    pts = np.arange(8, dtype="<f4").reshape(2, 4)
    pts.tofile(tmp_path / "a.bin")
    np.testing.assert_array_equal(read_velodyne(tmp_path / "a.bin"), pts)
    np.array([(3 << 16) | 252, 40], dtype="<u4").tofile(tmp_path / "a.label")
    sem, inst = read_labels(tmp_path / "a.label", 2)
    assert sem.tolist() == [252, 40] and inst.tolist() == [3, 0]
    (tmp_path / "p.txt").write_text("1 0 0 1 0 1 0 2 0 0 1 3\n")
    np.testing.assert_array_equal(read_poses(tmp_path / "p.txt")[0, :3, 3], [1, 2, 3])


def test_truncated_and_mismatched_files(tmp_path):
    (tmp_path / "a.bin").write_bytes(b"\0" * 20)
    with pytest.raises(SemnavError, match="truncated"):
        read_velodyne(tmp_path / "a.bin")
    (tmp_path / "a.label").write_bytes(b"\0" * 12)
    with pytest.raises(SemnavError, match="4 points"):
        read_labels(tmp_path / "a.label", 4)
    (tmp_path / "p.txt").write_text("1 0 0 1 0 1 0 2 0 0 1\n")
    with pytest.raises(SemnavError, match="needs 12"):
        read_poses(tmp_path / "p.txt")


def test_poses_must_match_scans(tmp_path):
    seq = make_sequence(tmp_path, None)
    lines = (seq / "poses.txt").read_text().splitlines()
    (seq / "poses.txt").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(SemnavError, match="2 poses for 3 scans"):
        read_kitti_sequence(seq, SPEC, CFG)


def test_ingest_kitti_command(tmp_path, capsys):
    seq = make_sequence(tmp_path, CALIB)
    out = tmp_path / "kitti.npz"
    assert main(["ingest", "kitti", str(seq), "--min-height", "-1.2", "--max-height", "0.5", "--out", str(out)]) == 0
    data = load_npz(out)
    manifest = json.loads(str(data["manifest"]))
    assert manifest["source"] == "kitti" and manifest["labels"] and manifest["format"] == "semnav-scans/1"
    assert data["scans"].shape == (N, 36) and data["beam_semantic"].dtype == np.uint16
    assert "behaviour" not in data
    assert "with SemanticKITTI labels" in capsys.readouterr().out


def test_ingest_kitti_truncated_scan_exits_2_and_writes_nothing(tmp_path, capsys):
    seq = make_sequence(tmp_path, None)
    path = seq / "velodyne" / "000001.bin"
    path.write_bytes(path.read_bytes()[:-3])
    out = tmp_path / "out"
    out.mkdir()
    code = main(["ingest", "kitti", str(seq), "--min-height", "-1.2", "--max-height", "0.5",
                 "--out", str(out / "k.npz")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "000001.bin is truncated" in err
    assert list(out.iterdir()) == []


def test_not_a_sequence(tmp_path):
    with pytest.raises(SemnavError, match="no velodyne"):
        read_kitti_sequence(tmp_path, SPEC, CFG)


def test_camera_forward_is_velodyne_forward():
    # KITTI camera 0: x right, y down, z forward. Driving 5 m forward and turning left
    # (about the camera's -y axis) is +x and +yaw for the Velodyne (x forward, z up).
    from semnav.io.kitti import planar_pose, velodyne_poses

    a = 0.3
    cam = np.eye(4)
    cam[:3, :3] = [[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]]  # rotation about -y
    cam[:3, 3] = [0.0, 0.0, 5.0]
    np.testing.assert_allclose(planar_pose(velodyne_poses(cam[None], NOMINAL_TR))[0], [5.0, 0.0, a], atol=1e-12)
