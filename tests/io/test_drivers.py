"""Ingest as real drivers publish (issue 16, point 5), against known answers: a turn split
into LaserScan fragments equals the one-message scan; a scanner yawed or mounted upside
down (mount from /tf_static or from --sensor-yaw / --sensor-flip) gives the scan of an
upright forward one seeing the rotated or mirrored scene; LaserScan and PointCloud2 of the
same returns agree beam by beam, blind-zone hits included; a lone .db3 is one line."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="rosbag input needs the 'rosbags' package (test extra)")

from semnav.cli import main  # noqa: E402
from semnav.errors import SemnavError  # noqa: E402
from semnav.io.laserscan import LaserScanGeometry, TurnAssembler, laserscan_to_ranges  # noqa: E402
from semnav.io.mount import Mount, mount_from_tree  # noqa: E402
from semnav.sensors.pc2scan import PointCloudToScanConfig, pointcloud_to_raw_scan  # noqa: E402
from semnav.io.rosbag import BagIngestConfig, make_typestore, read_bag  # noqa: E402
from semnav.sensors.scan import ScanSpec  # noqa: E402

SPEC = ScanSpec()
N_READINGS = 720
INC = 2 * math.pi / N_READINGS
# Readings offset by a quarter of a reading from the ScanSpec's beam edges, so that each
# reading lies inside exactly one beam (a point on an edge falls in one bin, a reading's
# sector touching it in both): the LaserScan and point cloud paths then see the same returns.
ANGLE0 = -math.pi + INC / 2


def scene(angle: np.ndarray) -> np.ndarray:
    """Ranges (m) of an asymmetric room seen from its centre, by body-frame angle: a wall 2 m
    ahead, a box 1.2 m to the left only, a far corner at the back right, no return behind."""
    a = np.angle(np.exp(1j * np.asarray(angle)))
    r = np.full(a.shape, 6.0)
    r = np.where(np.abs(a) < math.radians(30), 2.0 / np.maximum(np.cos(a), 0.5), r)
    r = np.where((a > math.radians(70)) & (a < math.radians(110)), 1.2, r)
    r = np.where((a < math.radians(-120)) & (a > math.radians(-150)), 9.0 + a, r)
    return np.where(np.abs(a) > math.radians(170), np.inf, r)


class Bag:
    """A ROS 2 bag (sqlite3) of LaserScan, PointCloud2 and /tf_static messages."""

    def __init__(self, folder: Path, name: str = "bag") -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.store = make_typestore(ros2=True)
        self.T = self.store.types
        self.path = folder / name
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.SQLITE3)
        self.writer.open()
        self.conns = {}

    def header(self, t: float, frame: str):
        stamp = self.T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round((t % 1) * 1e9)))
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def write(self, topic: str, msgtype: str, t: float, msg) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        self.writer.write(self.conns[topic], int(t * 1e9), self.store.serialize_cdr(msg, msgtype))

    def laserscan(self, t: float, ranges, angle_min: float, inc: float = INC, frame: str = "laser",
                  range_min: float = 0.0, topic: str = "/scan") -> None:
        msg = self.T["sensor_msgs/msg/LaserScan"](
            header=self.header(t, frame), angle_min=angle_min, angle_max=angle_min + inc * (len(ranges) - 1),
            angle_increment=inc, time_increment=0.0, scan_time=0.1, range_min=range_min, range_max=30.0,
            ranges=np.asarray(ranges, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
        self.write(topic, "sensor_msgs/msg/LaserScan", t, msg)

    def cloud(self, t: float, xyz: np.ndarray, frame: str = "laser", topic: str = "/points") -> None:
        PF = self.T["sensor_msgs/msg/PointField"]
        data = np.ascontiguousarray(xyz, dtype="<f4")
        msg = self.T["sensor_msgs/msg/PointCloud2"](
            header=self.header(t, frame), height=1, width=len(data),
            fields=[PF(name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")],
            is_bigendian=False, point_step=12, row_step=12 * len(data), data=data.view(np.uint8).ravel(),
            is_dense=True)
        self.write(topic, "sensor_msgs/msg/PointCloud2", t, msg)

    def tf_static(self, transforms: list[tuple[str, str, tuple, tuple]]) -> None:
        """(parent, child, (x, y, z), (roll, pitch, yaw)) each."""
        T = self.T
        out = []
        for parent, child, xyz, rpy in transforms:
            q = quaternion(*rpy)
            out.append(T["geometry_msgs/msg/TransformStamped"](
                header=self.header(0.5, parent), child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))))
        self.write("/tf_static", "tf2_msgs/msg/TFMessage", 0.5, T["tf2_msgs/msg/TFMessage"](transforms=out))

    def close(self) -> Path:
        self.writer.close()
        return self.path


def quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def body_angles(n: int = N_READINGS, angle_min: float = ANGLE0, inc: float = INC) -> np.ndarray:
    return angle_min + inc * np.arange(n)


def ingest(bag: Path, topic: str = "/scan", **kw) -> tuple[dict, dict]:
    fields = {"min_height": -0.5, "max_height": 1.0, "range_min": 0.1, **kw}
    return read_bag(bag, BagIngestConfig(topic, None, 0.2, **fields), SPEC)


# --- fragments of one turn ----------------------------------------------------------------

@pytest.mark.parametrize("clockwise", [False, True])
def test_a_turn_in_four_fragments_equals_the_one_message_scan(tmp_path, clockwise):
    whole, parts = Bag(tmp_path, "whole"), Bag(tmp_path, "parts")
    inc = -INC if clockwise else INC
    start = -ANGLE0 if clockwise else ANGLE0
    for turn in range(3):
        t = 10.0 + 0.1 * turn
        ranges = scene(body_angles(inc=inc, angle_min=start) + 0.05 * turn)
        whole.laserscan(t, ranges, start, inc)
        for k in range(4):  # 180 readings each, stamped 25 ms apart, as a 10 Hz driver in 4 parts does
            q = slice(180 * k, 180 * (k + 1))
            parts.laserscan(t + 0.025 * k, ranges[q], start + inc * 180 * k, inc)
    one, one_info = ingest(whole.close())
    four, four_info = ingest(parts.close())
    assert four["scans"].shape == (3, SPEC.n_beams)
    np.testing.assert_array_equal(four["scans"], one["scans"])
    np.testing.assert_allclose(four["stamp"], one["stamp"])  # a turn's stamp is its first fragment's
    assert four_info["fragments_per_scan"] == 4 and four_info["lidar_messages"] == 12
    assert four_info["unseen_beams"] == one_info["unseen_beams"] == [] and four_info["partial_scans"] == 0
    apart, _ = ingest(parts.path, fragment_window=0.0)
    assert len(apart["scans"]) == 12  # assembly off: every fragment is a scan


def test_fragments_of_a_270_degree_scanner_give_its_unseen_beams(tmp_path):
    bag = Bag(tmp_path)
    start = -math.radians(135)  # a 270-degree scanner: the beams between 135 and 225 degrees are unseen
    n = 540
    for turn in range(4):
        for k in range(3):
            q = np.arange(180 * k, 180 * (k + 1))
            bag.laserscan(5.0 + 0.05 * turn + 0.01 * k, scene(start + INC * q), start + INC * 180 * k)
    arrays, info = ingest(bag.close())
    assert len(arrays["scans"]) == 4 and info["fragments_per_scan"] == 3
    g = LaserScanGeometry(start, INC, n, 0.1, 30.0)
    _, seen = laserscan_to_ranges(np.ones(n), g, SPEC)
    assert info["unseen_beams"] == np.flatnonzero(~seen).tolist() == list(range(14, 22))  # 140..210 degrees
    assert info["partial_scans"] == 0
    # each scan records the beams it saw, for replay's mask (issue 16)
    assert arrays["valid"].shape == (4, 36) and not arrays["valid"][:, 14:22].any()
    assert arrays["valid"][:, seen].all()


def test_a_dropped_fragment_gives_a_partial_scan_not_a_merged_one():
    asm = TurnAssembler(SPEC, 0.25)
    quarter = [LaserScanGeometry(ANGLE0 + INC * 180 * k, INC, 180, 0.0, 30.0) for k in range(4)]
    done = []
    for t, k in [(0.0, 0), (0.025, 1), (0.05, 2), (0.075, 3), (0.1, 0), (0.125, 1), (0.175, 3), (0.2, 0)]:
        done += asm.add(t, np.full(180, 3.0), quarter[k])
    done += asm.finish()
    assert [d.fragments for d in done] == [4, 3, 1]
    assert done[1].seen.sum() < SPEC.n_beams and done[0].seen.all()
    # Full turns published whole are never joined, however close their stamps.
    asm = TurnAssembler(SPEC, 0.25)
    whole = LaserScanGeometry(ANGLE0, INC, N_READINGS, 0.0, 30.0)
    assert sum(len(asm.add(0.01 * i, np.full(N_READINGS, 3.0), whole)) for i in range(5)) == 4


# --- the sensor's mount -------------------------------------------------------------------

def upright_scan(tmp_path: Path) -> np.ndarray:
    bag = Bag(tmp_path, "upright")
    bag.laserscan(1.0, scene(body_angles()), ANGLE0)
    return ingest(bag.close())[0]["scans"][0]


MOUNTS = {  # name -> (tf_static chain base_link -> ... -> laser, CLI arguments, sensor angle -> body angle)
    "yaw90": ([("base_link", "laser", (0.2, 0.0, 0.3), (0.0, 0.0, math.pi / 2))],
              {"sensor_yaw": math.pi / 2}, lambda a: a + math.pi / 2),
    "upside_down": ([("base_link", "laser", (0.0, 0.0, 0.4), (math.pi, 0.0, 0.0))],
                    {"sensor_flip": True}, lambda a: -a),
    "mast_yaw90_upside_down": ([("base_link", "mast", (0.0, 0.0, 0.5), (0.0, 0.0, math.pi / 2)),
                                ("mast", "laser", (0.1, 0.0, 0.0), (math.pi, 0.0, 0.0))],
                               {"sensor_yaw": math.pi / 2, "sensor_flip": True}, lambda a: math.pi / 2 - a),
}


@pytest.mark.parametrize("name", sorted(MOUNTS))
@pytest.mark.parametrize("source", ["tf_static", "arguments"])
def test_a_mounted_laserscan_gives_the_upright_scan(tmp_path, name, source):
    chain, args, to_body = MOUNTS[name]
    bag = Bag(tmp_path)
    if source == "tf_static":
        bag.tf_static(chain)
    sensor = body_angles()  # the scanner's own beam angles; it sees the scene where they point on the robot
    bag.laserscan(1.0, scene(to_body(sensor)), ANGLE0)
    arrays, info = ingest(bag.close(), **(args if source == "arguments" else {}))
    np.testing.assert_allclose(arrays["scans"][0], upright_scan(tmp_path), rtol=1e-6)
    assert info["mount"]["laser"]["source"] == source
    unmounted, _ = ingest(bag.path, sensor_yaw=0.0)  # the arguments override /tf_static
    assert not np.allclose(unmounted["scans"][0], arrays["scans"][0])  # left and right (or front) swapped


@pytest.mark.parametrize("name", sorted(MOUNTS))
def test_a_mounted_point_cloud_gives_the_upright_scan(tmp_path, name):
    chain = MOUNTS[name][0]
    a = body_angles()
    r = scene(a)
    hit = np.isfinite(r)
    # Each return twice, 0.2 m above the sensor (kept) and 0.8 m below it (outside the band):
    # a flipped cloud not turned back would keep the low points and drop the high ones.
    body = np.concatenate([np.column_stack([r * np.cos(a), r * np.sin(a), np.full(a.shape, z)])[hit]
                           for z in (0.2, -0.8)])
    mount = mount_from_tree({child: (parent, Mount.from_euler(*xyz, *rpy)) for parent, child, xyz, rpy in chain},
                            "laser")[1]
    sensor = (body - [*mount.translation[:2], 0.0]) @ mount.rotation  # p_sensor = R^T (p_body - t)
    bag = Bag(tmp_path)
    bag.tf_static(chain)
    bag.cloud(1.0, body, frame="base_link", topic="/upright")
    bag.cloud(1.0, sensor, frame="laser")
    upright, _ = ingest(bag.close(), topic="/upright")
    mounted, info = ingest(bag.path, topic="/points")
    assert info["mount"]["laser"]["source"] == "tf_static" and info["mount"]["laser"]["base_frame"] == "base_link"
    np.testing.assert_allclose(mounted["scans"][0], upright["scans"][0], rtol=1e-5)


def test_mount_chain_composes_parents(tmp_path):
    chain = MOUNTS["mast_yaw90_upside_down"][0]
    tree = {child: (parent, Mount.from_euler(*xyz, *rpy)) for parent, child, xyz, rpy in chain}
    base, mount = mount_from_tree(tree, "laser")
    yaw, flip = mount.planar
    assert base == "base_link" and yaw == pytest.approx(math.pi / 2) and flip == -1
    np.testing.assert_allclose(mount.translation, [0.0, 0.1, 0.5], atol=1e-12)  # the mast's yaw turns its x offset
    assert mount_from_tree(tree, "camera") is None and mount_from_tree(tree, "laser", ("odom",)) is None


# --- LaserScan and PointCloud2 of one scanner ---------------------------------------------

@pytest.mark.parametrize("n", [36, N_READINGS])
def test_laserscan_and_pointcloud2_agree_beam_by_beam(tmp_path, n):
    inc = 2 * math.pi / n
    start = -math.pi + inc / 2 if n == N_READINGS else 0.0  # 36 readings: one per beam, on its centre
    a = body_angles(n, start, inc)
    r = scene(a)
    r[np.argmin(np.abs(a - math.radians(91)))] = 0.05  # a hit inside the 0.1 m blind zone, among the left box
    r[np.argmin(np.abs(a - math.pi))] = 0.05  # one behind: alone in its beam (36) / among no-returns (720)
    r[3] = np.nan  # invalid reading: no point either
    bag = Bag(tmp_path)
    bag.laserscan(1.0, r, start, inc, range_min=0.0)  # a driver that reports inside its blind zone
    hit = np.isfinite(r)
    bag.cloud(1.0, np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(n)])[hit])
    bag.cloud(1.0, np.vstack([np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(n)])[hit], np.zeros((5, 3))]),
              topic="/points_with_origin")  # drivers' (0, 0, 0) "no return" points change nothing
    scan, _ = ingest(bag.close(), topic="/scan")
    cloud, _ = ingest(bag.path, topic="/points")
    origin, _ = ingest(bag.path, topic="/points_with_origin")
    np.testing.assert_allclose(cloud["scans"], scan["scans"], rtol=1e-6)
    np.testing.assert_array_equal(origin["scans"], cloud["scans"])
    assert scan["scans"].min() > 0.1  # the 0.05 m hits are invalid on both paths, not 5 cm obstacles


def test_raw_ranges_agree_on_blind_zone_beams():
    """One reading per beam: the raw REP-117 values agree too (NaN where the only return is
    in the blind zone, +inf for no return)."""
    a = SPEC.angles
    r = scene(a)
    r[9] = 0.05
    g = LaserScanGeometry(0.0, 2 * math.pi / 36, 36, 0.0, 30.0).closest(0.1)
    raw_scan, _ = laserscan_to_ranges(r, g, SPEC)
    hit = np.isfinite(r)
    cfg = PointCloudToScanConfig.for_spec(SPEC, min_height=-1, max_height=1, range_min=0.1)
    raw_cloud = pointcloud_to_raw_scan(np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(36)])[hit], SPEC, cfg)
    assert np.isnan(raw_scan[9]) and np.isnan(raw_cloud[9])
    np.testing.assert_allclose(raw_cloud, raw_scan, rtol=1e-12)  # NaN and +inf where the other has them


# --- bad input ----------------------------------------------------------------------------

def test_a_lone_db3_without_metadata_is_one_line(tmp_path, capsys):
    bag = Bag(tmp_path)
    bag.laserscan(1.0, scene(body_angles()), ANGLE0)
    folder = bag.close()
    (tmp_path / "lone").mkdir()
    db3 = next(folder.glob("*.db3"))
    lone = tmp_path / "lone" / db3.name
    shutil.copy(db3, lone)
    beside = read_bag(db3, BagIngestConfig("/scan", None, 0.2, None, None), SPEC)[0]  # beside its metadata: read
    assert len(beside["scans"]) == 1
    with pytest.raises(SemnavError, match=r"without the bag's metadata\.yaml.*ros2 bag reindex"):
        read_bag(lone, BagIngestConfig("/scan", None, 0.2, None, None), SPEC)
    out = tmp_path / "out.npz"
    for target in (lone, lone.parent):
        assert main(["ingest", "rosbag", str(target), "--lidar-topic", "/scan", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "metadata.yaml" in err and db3.name in err
    assert not out.exists()


@pytest.mark.parametrize("args,needle", [(["--fragment-window", "-1"], "--fragment-window"),
                                         (["--range-min", "-0.1"], "--range-min"),
                                         (["--range-min", "40"], "range_max"),
                                         (["--sensor-yaw", "nan"], "finite")])
def test_bad_ingest_arguments_are_one_line(tmp_path, capsys, args, needle):
    bag = Bag(tmp_path)
    bag.laserscan(1.0, scene(body_angles()), ANGLE0)
    bag.close()
    out = tmp_path / "out.npz"
    try:
        code = main(["ingest", "rosbag", str(bag.path), "--lidar-topic", "/scan", "--out", str(out), *args])
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and needle in err, err
    assert not out.exists()


def test_ingest_command_records_the_mount_and_fragments(tmp_path, capsys):
    bag = Bag(tmp_path)
    for k in range(4):
        q = slice(180 * k, 180 * (k + 1))
        bag.laserscan(1.0 + 0.02 * k, scene(body_angles())[q], ANGLE0 + INC * 180 * k)
    bag.close()
    out = tmp_path / "out.npz"
    assert main(["ingest", "rosbag", str(bag.path), "--lidar-topic", "/scan", "--out", str(out),
                 "--sensor-flip"]) == 0
    with np.load(out, allow_pickle=False) as data:
        manifest = json.loads(str(data["manifest"]))
        assert len(data["scans"]) == 1
    assert manifest["ingest"]["sensor_flip"] is True and manifest["ingest"]["fragment_window"] == 0.25
    assert manifest["mount"]["laser"]["upside_down"] is True and manifest["fragments_per_scan"] == 4


def test_the_ros2_nodes_two_paths_agree_too():
    """The node's ScanConverter honours range_min alike on LaserScan and PointCloud2."""
    from semnav.io.ros2_node import NodeParams, ScanConverter

    T = make_typestore(ros2=True).types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="laser")
    a = body_angles()
    r = scene(a)
    r[np.argmin(np.abs(a - math.radians(91)))] = 0.05
    r[np.argmin(np.abs(a - math.radians(40)))] = 0.07
    scan_msg = T["sensor_msgs/msg/LaserScan"](
        header=header, angle_min=ANGLE0, angle_max=ANGLE0 + INC * (N_READINGS - 1), angle_increment=INC,
        time_increment=0.0, scan_time=0.1, range_min=0.0, range_max=30.0, ranges=r.astype(np.float32),
        intensities=np.zeros(0, dtype=np.float32))
    xyz = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(r)])[np.isfinite(r)].astype("<f4")
    PF = T["sensor_msgs/msg/PointField"]
    cloud_msg = T["sensor_msgs/msg/PointCloud2"](
        header=header, height=1, width=len(xyz), fields=[PF(name=n, offset=4 * k, datatype=7, count=1)
                                                         for k, n in enumerate("xyz")],
        is_bigendian=False, point_step=12, row_step=12 * len(xyz), data=xyz.view(np.uint8).ravel(), is_dense=True)
    from_scan = ScanConverter(NodeParams(input_type="laserscan"), SPEC)(scan_msg)
    from_cloud = ScanConverter(NodeParams(input_type="pointcloud2"), SPEC)(cloud_msg)
    np.testing.assert_allclose(from_cloud, from_scan, rtol=1e-6)
    assert from_scan.min() > 0.1
