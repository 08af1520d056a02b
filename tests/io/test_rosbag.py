"""rosbag input: bags written with the rosbags writer (ROS 1, ROS 2 sqlite3 and MCAP) with
LaserScan, PointCloud2, Livox CustomMsg and Odometry, read back into scans and poses."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="rosbag input needs the 'rosbags' package (test extra)")

from semnav.cli import main  # noqa: E402
from semnav.artifacts import load_npz  # noqa: E402
from semnav.errors import SemnavError  # noqa: E402
from semnav.io.rosbag import (BagIngestConfig, bag_topics, interpolate_odometry, make_typestore,  # noqa: E402
                              odometry_state, pointcloud2_points, quaternion_yaw, read_bag)
from semnav.sensors.scan import ScanSpec  # noqa: E402

SPEC = ScanSpec()
KINDS = ["ros1", "sqlite3", "mcap"]
N = 5  # scans per bag, 10 Hz from t = 100 s


class BagWriter:
    """A bag of one kind; messages built from the typestore's classes."""

    def __init__(self, path: Path, kind: str) -> None:
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        self.kind = kind
        self.store = make_typestore(ros2=kind != "ros1")
        self.T = self.store.types
        if kind == "ros1":
            self.path = path / "run.bag"
            self.writer = Writer1(self.path)
            self.serialize = self.store.serialize_ros1
        else:
            self.path = path / f"run_{kind}"
            plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
            self.writer = Writer2(self.path, version=9, storage_plugin=plugin)
            self.serialize = self.store.serialize_cdr
        self.writer.open()
        self.conns = {}

    def header(self, t: float, frame: str = "base"):
        extra = {"seq": 0} if self.kind == "ros1" else {}
        stamp = self.T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round((t % 1) * 1e9)))
        return self.T["std_msgs/msg/Header"](**extra, stamp=stamp, frame_id=frame)

    def write(self, topic: str, msgtype: str, t: float, msg) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        self.writer.write(self.conns[topic], int(t * 1e9), self.serialize(msg, msgtype))

    def laserscan(self, t: float, ranges: np.ndarray, angle_min: float, inc: float):
        return self.T["sensor_msgs/msg/LaserScan"](
            header=self.header(t), angle_min=angle_min, angle_max=angle_min + inc * (len(ranges) - 1),
            angle_increment=inc, time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=30.0,
            ranges=np.asarray(ranges, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))

    def pointcloud2(self, t: float, xyz: np.ndarray, big_endian: bool = False, fields=("x", "y", "z")):
        """Cloud with an intensity field first, x, y, z as float64 at shuffled offsets,
        4 bytes of padding per point, 2 rows with 8 bytes of row padding."""
        PF = self.T["sensor_msgs/msg/PointField"]
        order = ">" if big_endian else "<"
        offsets = {"intensity": 0, "z": 4, "x": 12, "y": 20}
        point_step = 32
        dtype = np.dtype({"names": ["intensity", "z", "x", "y"], "formats": [order + "f4"] + [order + "f8"] * 3,
                          "offsets": [0, 4, 12, 20], "itemsize": point_step})
        n = len(xyz)
        assert n % 2 == 0
        width, row_step = n // 2, (n // 2) * point_step + 8
        buf = np.zeros(2 * row_step, dtype=np.uint8)
        for row in range(2):
            pts = np.zeros(width, dtype=dtype)
            chunk = xyz[row * width:(row + 1) * width]
            pts["x"], pts["y"], pts["z"], pts["intensity"] = chunk[:, 0], chunk[:, 1], chunk[:, 2], 7.0
            buf[row * row_step: row * row_step + width * point_step] = np.frombuffer(pts.tobytes(), np.uint8)
        pf = [PF(name="intensity", offset=0, datatype=7, count=1)]
        pf += [PF(name=name, offset=offsets[name], datatype=8, count=1) for name in fields]
        return self.T["sensor_msgs/msg/PointCloud2"](
            header=self.header(t), height=2, width=width, fields=pf, is_bigendian=big_endian,
            point_step=point_step, row_step=row_step, data=buf, is_dense=True)

    def livox(self, t: float, xyz: np.ndarray):
        P = self.T["livox_ros_driver2/msg/CustomPoint"]
        pts = [P(offset_time=i, x=float(p[0]), y=float(p[1]), z=float(p[2]), reflectivity=10, tag=0, line=i % 4)
               for i, p in enumerate(xyz)]
        return self.T["livox_ros_driver2/msg/CustomMsg"](
            header=self.header(t), timebase=int(t * 1e9), point_num=len(pts), lidar_id=0,
            rsvd=np.zeros(3, dtype=np.uint8), points=pts)

    def odometry(self, t: float, x: float, y: float, yaw: float, v_body: tuple[float, float]):
        T = self.T
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
            covariance=np.zeros(36))
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=v_body[0], y=v_body[1], z=0.0),
                                               angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36))
        return T["nav_msgs/msg/Odometry"](header=self.header(t, "odom"), child_frame_id="base", pose=pose, twist=twist)

    def close(self) -> Path:
        self.writer.close()
        return self.path


def wall_cloud(i: int) -> np.ndarray:
    """Points of a wall 2 + i/10 m ahead, a post 3 m to the left, and floor and ceiling
    points outside the height band (which must be ignored)."""
    d = 2.0 + i / 10
    wall = np.column_stack([np.full(6, d), np.linspace(-0.1, 0.1, 6), np.zeros(6)])
    post = np.array([[0.0, 3.0, 0.2], [0.05, 3.2, 0.4]])
    outside = np.array([[0.5, 0.0, -1.0], [0.5, 0.0, 2.0], [1.0, 0.0, np.nan], [0.0, -1.0, 5.0]])
    return np.vstack([wall, post, outside])


def write_bag(tmp_path: Path, kind: str) -> Path:
    """N scans on /scan, /points (little endian), /points_be (big endian) and /livox, with
    odometry at 20 Hz moving at 1 m/s along +y (yaw 90 deg, body velocity (1, 0))."""
    w = BagWriter(tmp_path, kind)
    for k in range(2 * N + 2):
        t = 99.95 + 0.05 * k
        w.write("/odom", "nav_msgs/msg/Odometry", t, w.odometry(t, 1.0, t - 100.0, math.pi / 2, (1.0, 0.0)))
    for i in range(N):
        t = 100.0 + 0.1 * i
        ranges = np.full(360, np.inf)
        ranges[180] = 2.0 + i / 10  # straight ahead
        ranges[270] = 3.0           # +90 deg
        w.write("/scan", "sensor_msgs/msg/LaserScan", t, w.laserscan(t, ranges, -math.pi, math.radians(1.0)))
        cloud = wall_cloud(i)
        w.write("/points", "sensor_msgs/msg/PointCloud2", t, w.pointcloud2(t, cloud))
        w.write("/points_be", "sensor_msgs/msg/PointCloud2", t, w.pointcloud2(t, cloud, big_endian=True))
        w.write("/livox", "livox_ros_driver2/msg/CustomMsg", t, w.livox(t, cloud))
    return w.close()


def expected_scan(i: int) -> np.ndarray:
    out = np.full(SPEC.n_beams, SPEC.range_max, dtype=np.float32)
    out[0] = 2.0 + i / 10
    out[9] = 3.0
    return out


@pytest.fixture(scope="module", params=KINDS)
def bag(request, tmp_path_factory):
    return write_bag(tmp_path_factory.mktemp(request.param), request.param)


def cfg(topic: str, odom: str | None = "/odom") -> BagIngestConfig:
    return BagIngestConfig(topic, odom, 0.2, -0.5, 1.0)


@pytest.mark.parametrize("topic", ["/scan", "/points", "/points_be", "/livox"])
def test_scans_from_every_lidar_type(bag, topic):
    arrays, info = read_bag(bag, cfg(topic), SPEC)
    assert arrays["scans"].shape == (N, SPEC.n_beams) and arrays["scans"].dtype == np.float32
    for i in range(N):
        # The wall's nearest point is its centre line; the post's nearest point is 3 m at 90 deg.
        wall = np.hypot(2.0 + i / 10, 0.02) if topic != "/scan" else 2.0 + i / 10
        exp = expected_scan(i)
        exp[0] = wall
        np.testing.assert_allclose(arrays["scans"][i], exp, rtol=1e-5, err_msg=f"scan {i}")
    np.testing.assert_allclose(arrays["time"], 0.1 * np.arange(N), atol=1e-6)
    assert info["unseen_beams"] == []


def test_odometry_gives_pose_and_world_velocity(bag):
    arrays, info = read_bag(bag, cfg("/scan"), SPEC)
    t = 0.1 * np.arange(N)
    np.testing.assert_allclose(arrays["pose"][:, 0], 1.0, atol=1e-6)
    np.testing.assert_allclose(arrays["pose"][:, 1], t, atol=1e-5)
    np.testing.assert_allclose(arrays["pose"][:, 2], math.pi / 2, atol=1e-6)
    # Body velocity (1, 0) at yaw 90 deg is (0, 1) in the world frame.
    np.testing.assert_allclose(arrays["velocity"], np.tile([0.0, 1.0], (N, 1)), atol=1e-6)
    assert info["odometry_messages"] == 2 * N + 2 and info["scans_with_pose"] == N


def test_decimation_to_the_control_rate(bag):
    from semnav.io.rosbag import decimate

    stamps = np.array([0.0, 0.025, 0.05, 0.095, 0.1, 0.19, 0.2, 0.35])
    assert decimate(stamps, 0.1).tolist() == [0, 3, 5, 7]  # each >= 0.09 s after the last kept
    assert decimate(stamps, 0.0).tolist() == list(range(8))
    arrays, info = read_bag(bag, BagIngestConfig("/scan", "/odom", 0.2, None, None, min_period=0.2), SPEC)
    assert len(arrays["scans"]) == 3 and info["lidar_messages"] == N  # scans at 0, 0.2, 0.4 s of 0..0.4
    np.testing.assert_allclose(arrays["time"], [0.0, 0.2, 0.4], atol=1e-6)
    np.testing.assert_array_equal(arrays["step"], [0, 1, 2])


def test_bag_time_instead_of_header_stamps(tmp_path):
    w = BagWriter(tmp_path, "mcap")
    for i in range(3):
        t_bag, t_sensor = 50.0 + 0.1 * i, 3.0 + 0.1 * i  # the LiDAR stamps from its own power-on clock
        msg = w.laserscan(t_sensor, np.full(360, 4.0), -math.pi, math.radians(1.0))
        w.write("/scan", "sensor_msgs/msg/LaserScan", t_bag, msg)
        w.write("/odom", "nav_msgs/msg/Odometry", t_bag, w.odometry(t_bag, float(i), 0.0, 0.0, (1.0, 0.0)))
    bag = w.close()
    by_header, _ = read_bag(bag, cfg("/scan"), SPEC)
    assert np.isnan(by_header["pose"]).all()  # 47 s from any odometry
    by_bag, _ = read_bag(bag, BagIngestConfig("/scan", "/odom", 0.2, None, None, bag_time=True), SPEC)
    np.testing.assert_allclose(by_bag["pose"][:, 0], [0.0, 1.0, 2.0], atol=1e-6)
    np.testing.assert_allclose(by_bag["stamp"], [50.0, 50.1, 50.2])


def test_without_odometry_poses_are_nan(bag):
    arrays, _ = read_bag(bag, cfg("/scan", odom=None), SPEC)
    assert np.isnan(arrays["pose"]).all() and np.isnan(arrays["velocity"]).all()


def test_bag_topics(bag):
    topics = bag_topics(bag)
    assert topics["/livox"] == "livox_ros_driver2/msg/CustomMsg"
    assert topics["/odom"] == "nav_msgs/msg/Odometry"


def test_missing_topic_lists_the_topics(bag):
    with pytest.raises(SemnavError, match=r"no topic '/velodyne'.*/livox \(livox_ros_driver2/msg/CustomMsg\)"):
        read_bag(bag, cfg("/velodyne"), SPEC)


def test_point_clouds_need_a_height_band(bag):
    with pytest.raises(SemnavError, match="--min-height"):
        read_bag(bag, BagIngestConfig("/points", None, 0.2, None, None), SPEC)


def test_wrong_message_type(bag):
    with pytest.raises(SemnavError, match="carries nav_msgs/msg/Odometry"):
        read_bag(bag, cfg("/odom", odom=None), SPEC)


# --- PointCloud2 decoding, message by message -------------------------------------------

@pytest.fixture(scope="module")
def writer(tmp_path_factory):
    w = BagWriter(tmp_path_factory.mktemp("pc2"), "sqlite3")
    yield w
    w.close()


@pytest.mark.parametrize("big_endian", [False, True])
def test_pointcloud2_honours_offsets_padding_and_endianness(writer, big_endian):
    xyz = np.random.default_rng(0).normal(size=(10, 3))
    got = pointcloud2_points(writer.pointcloud2(0.0, xyz, big_endian=big_endian))
    np.testing.assert_array_equal(got, xyz)


def test_pointcloud2_float32_fields(writer):
    PF = writer.T["sensor_msgs/msg/PointField"]
    xyz = np.arange(12, dtype=np.float32).reshape(4, 3)
    data = np.zeros((4, 16), dtype=np.uint8)
    data[:, :12] = np.frombuffer(xyz.astype("<f4").tobytes(), np.uint8).reshape(4, 12)
    msg = writer.T["sensor_msgs/msg/PointCloud2"](
        header=writer.header(0.0), height=1, width=4,
        fields=[PF(name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")],
        is_bigendian=False, point_step=16, row_step=64, data=data.ravel(), is_dense=True)
    np.testing.assert_array_equal(pointcloud2_points(msg), xyz)


def test_pointcloud2_without_z_is_refused(writer):
    msg = writer.pointcloud2(0.0, np.zeros((4, 3)), fields=("x", "y"))
    with pytest.raises(SemnavError, match=r"fields \['intensity', 'x', 'y'\].*missing \['z'\]"):
        pointcloud2_points(msg)


def test_pointcloud2_truncated_data_is_refused(writer):
    msg = writer.pointcloud2(0.0, np.zeros((4, 3)))
    msg.data = msg.data[:-20]
    with pytest.raises(SemnavError, match="truncated"):
        pointcloud2_points(msg)


def test_pointcloud2_field_outside_the_point_is_refused(writer):
    msg = writer.pointcloud2(0.0, np.zeros((4, 3)))
    msg.point_step = 24  # y (offset 20, 8 bytes) no longer fits
    with pytest.raises(SemnavError, match="does not fit"):
        pointcloud2_points(msg)


# --- odometry helpers -------------------------------------------------------------------

def test_quaternion_yaw_and_body_velocity(writer):
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.0, 3.1):
        msg = writer.odometry(0.0, 2.0, -1.0, yaw, (0.5, 0.2))
        assert quaternion_yaw(msg.pose.pose.orientation) == pytest.approx(yaw)
        x, y, got_yaw, vx, vy = odometry_state(msg)
        assert (x, y, got_yaw) == (2.0, -1.0, pytest.approx(yaw))
        c, s = math.cos(yaw), math.sin(yaw)
        assert (vx, vy) == (pytest.approx(0.5 * c - 0.2 * s), pytest.approx(0.5 * s + 0.2 * c))


def test_interpolate_odometry():
    t_odom = np.array([0.0, 0.2, 0.4, 2.0])
    states = np.array([[0, 0, 3.0, 1, 0], [1, 0, -3.0, 1, 0], [2, 0, -3.0, 1, 0], [9, 9, 0.0, 0, 0]], float)
    t = np.array([0.1, 0.3, 0.5, 1.0, 1.9, 2.5, -0.1])
    out = interpolate_odometry(t, t_odom, states, max_gap=0.15)
    np.testing.assert_allclose(out[0, :2], [0.5, 0.0])
    # yaw 3.0 -> -3.0 crosses pi: the mid-point is at pi, not 0.
    assert abs(out[0, 2]) == pytest.approx(math.pi)
    np.testing.assert_allclose(out[1, :2], [1.5, 0.0])
    assert np.isfinite(out[2]).all()          # 0.1 s after the message at 0.4 s
    assert np.isnan(out[3]).all()             # 0.6 s from the nearest message
    assert np.isfinite(out[4]).all()          # 0.1 s before the message at 2 s
    assert np.isnan(out[5]).all()             # 0.5 s after the last message
    np.testing.assert_allclose(out[6, :2], [0.0, 0.0])  # held at the first message
    assert np.isnan(interpolate_odometry(t, np.zeros(0), np.zeros((0, 5)), 0.2)).all()


# --- the command line -------------------------------------------------------------------

def test_ingest_command_writes_scans_and_manifest(bag, tmp_path, capsys):
    out = tmp_path / "run.npz"
    assert main(["ingest", "rosbag", str(bag), "--lidar-topic", "/livox", "--odom-topic", "/odom",
                 "--min-height", "-0.5", "--max-height", "1.0", "--out", str(out)]) == 0
    data = load_npz(out)
    assert {"scans", "pose", "velocity", "step", "time", "robot", "manifest"} <= set(data)
    assert "behaviour" not in data
    manifest = json.loads(str(data["manifest"]))
    assert manifest["format"] == "semnav-scans/1" and manifest["source"] == "rosbag"
    assert manifest["lidar_type"] == "livox_ros_driver2/msg/CustomMsg"
    assert manifest["pointcloud_to_scan"]["min_height"] == -0.5
    np.testing.assert_array_equal(data["step"], np.arange(N))
    assert "wrote" in capsys.readouterr().out


def test_ingest_missing_topic_exits_2_and_writes_nothing(bag, tmp_path, capsys):
    out = tmp_path / "bad.npz"
    assert main(["ingest", "rosbag", str(bag), "--lidar-topic", "/nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "/scan (sensor_msgs/msg/LaserScan)" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", KINDS)
def test_truncated_bag_exits_2_and_writes_nothing(tmp_path, kind, capsys):
    (tmp_path / "src").mkdir()
    bag = write_bag(tmp_path / "src", kind)
    files = [bag] if bag.is_file() else [f for f in bag.iterdir() if f.suffix in (".db3", ".mcap")]
    for f in files:
        raw = f.read_bytes()
        f.write_bytes(raw[: len(raw) // 2])
    out = tmp_path / "cut.npz"
    code = main(["ingest", "rosbag", str(bag), "--lidar-topic", "/scan", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("semnav: error:")
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["src"]


def test_bag_that_does_not_exist(tmp_path):
    with pytest.raises(SemnavError, match="does not exist"):
        read_bag(tmp_path / "none.bag", cfg("/scan"), SPEC)


def test_cloud_with_unexpected_fields_exits_2_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "src").mkdir()
    w = BagWriter(tmp_path / "src", "mcap")
    w.write("/flat", "sensor_msgs/msg/PointCloud2", 1.0, w.pointcloud2(1.0, np.zeros((4, 3)), fields=("x", "y")))
    bag = w.close()
    out = tmp_path / "flat.npz"
    code = main(["ingest", "rosbag", str(bag), "--lidar-topic", "/flat", "--min-height", "0", "--max-height", "1",
                 "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "it needs x, y and z" in err
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["src"]


# --- simulated runs out to a bag and back ------------------------------------------------

@pytest.mark.parametrize("fmt,lidar", [("ros1", "laserscan"), ("sqlite3", "pointcloud2"), ("mcap", "pointcloud2")])
def test_export_rosbag_then_ingest_round_trips(tmp_path, fmt, lidar):
    rng = np.random.default_rng(5)
    n = 12
    scans = rng.uniform(0.5, SPEC.range_max, (n, 36)).astype(np.float32)
    scans[:, ::4] = SPEC.range_max  # no return
    yaw = np.angle(np.exp(1j * np.linspace(0, 7, n)))
    pose = np.column_stack([np.linspace(0, 5, n), np.linspace(2, -1, n), yaw]).astype(np.float32)
    vel = rng.normal(size=(n, 2)).astype(np.float32)
    run = tmp_path / "run.npz"
    np.savez(run, scans=np.vstack([scans, scans]), pose=np.vstack([pose, pose + 100]),
             velocity=np.vstack([vel, vel]), robot=np.repeat([1, 0], n), step=np.tile(np.arange(n), 2),
             behaviour=np.zeros(2 * n, np.int8), manifest=np.array(json.dumps({"robot": {"dt": 0.1}})))
    bag = tmp_path / ("sim.bag" if fmt == "ros1" else "sim")
    assert main(["export", "rosbag", str(run), "--out", str(bag), "--format", fmt, "--lidar", lidar,
                 "--robot", "1"]) == 0
    topic = "/scan" if lidar == "laserscan" else "/points"
    arrays, _ = read_bag(bag, BagIngestConfig(topic, "/odom", 0.05, -0.3, 1.0), SPEC)
    np.testing.assert_allclose(arrays["scans"], scans, atol=2e-6)
    np.testing.assert_allclose(arrays["pose"], pose, atol=1e-5)
    np.testing.assert_allclose(arrays["velocity"], vel, atol=1e-5)
    np.testing.assert_allclose(arrays["time"], 0.1 * np.arange(n), atol=1e-6)
    assert main(["export", "rosbag", str(run), "--out", str(bag), "--format", fmt]) == 2  # never overwrites


@pytest.mark.parametrize("ros2", [True, False], ids=["cdr", "ros1"])
def test_livox_fast_path_matches_the_rosbags_deserialiser(ros2):
    from semnav.io.rosbag import livox_points, livox_raw_points

    store = make_typestore(ros2=ros2)
    T = store.types
    name = "livox_ros_driver2/msg/CustomMsg"
    rng = np.random.default_rng(0)
    for frame in ("", "a", "lidar", "livox_frame", "abcdefgh"):  # every alignment of what follows
        for n in (0, 1, 7):
            xyz = rng.normal(size=(n, 3)).astype(np.float32)
            pts = [T["livox_ros_driver2/msg/CustomPoint"](offset_time=i, x=float(p[0]), y=float(p[1]), z=float(p[2]),
                                                         reflectivity=3, tag=1, line=2) for i, p in enumerate(xyz)]
            header = T["std_msgs/msg/Header"](**({} if ros2 else {"seq": 9}),
                                              stamp=T["builtin_interfaces/msg/Time"](sec=12, nanosec=500_000_000),
                                              frame_id=frame)
            msg = T[name](header=header, timebase=7, point_num=n, lidar_id=1, rsvd=np.zeros(3, np.uint8), points=pts)
            raw = store.serialize_cdr(msg, name) if ros2 else store.serialize_ros1(msg, name)
            stamp, got = livox_raw_points(raw, ros2)
            back = store.deserialize_cdr(raw, name) if ros2 else store.deserialize_ros1(raw, name)
            np.testing.assert_array_equal(got, livox_points(back).reshape(-1, 3))
            assert stamp == 12.5
            assert livox_raw_points(raw[:-1], ros2) is None  # truncated: not this layout, deserialise instead


def test_split_ros1_recording_reads_as_one(tmp_path):
    parts = []
    for part in range(2):
        (tmp_path / str(part)).mkdir()
        w = BagWriter(tmp_path / str(part), "ros1")
        for i in range(3):
            t = 10.0 + part * 0.3 + 0.1 * i
            ranges = np.full(360, 2.0 + part + 0.1 * i)
            w.write("/scan", "sensor_msgs/msg/LaserScan", t, w.laserscan(t, ranges, -math.pi, math.radians(1.0)))
        parts.append(w.close())
    arrays, _ = read_bag(parts[::-1], cfg("/scan", odom=None), SPEC)  # order of the files does not matter
    np.testing.assert_allclose(arrays["scans"][:, 0], [2.0, 2.1, 2.2, 3.0, 3.1, 3.2], rtol=1e-6)
    with pytest.raises(SemnavError, match="only when all are ROS 1"):
        read_bag([parts[0], tmp_path], cfg("/scan", odom=None), SPEC)
