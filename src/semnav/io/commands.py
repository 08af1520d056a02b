"""`semnav ingest`, `semnav replay` and `semnav export`: real LiDAR data in, recorded runs
through the live classifier, networks out as ONNX (issue 7)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from semnav.artifacts import atomic_path, check_writable
from semnav.cliutil import finite_float, int_in
from semnav.errors import SemnavError
from semnav.io.laserscan import FRAGMENT_WINDOW

DATA_FORMAT = "semnav-scans/1"  # the format `semnav collect` writes; ingest writes the same arrays
RANGE_MIN = 0.1  # m, closest return kept by ingest (LaserScan and point clouds alike)
RANGE_MIN_WHY = "inside the MID-360's and the HDL-64's blind zones, and drops the (0, 0, 0) no-return points"
MAX_ROBOT = 1_000_000  # robot ids in a recording
MAX_STEPS = 10_000_000  # steps replayed or exported
MAX_WINDOW = 1000  # smoother window, steps
robot_arg = int_in(0, MAX_ROBOT, "robot")
steps_arg = int_in(1, MAX_STEPS, "steps")


def register(sub) -> None:
    ingest = sub.add_parser("ingest", help="convert rosbags or KITTI sequences into semnav scan files",
                            description="Turn real LiDAR recordings into the .npz scan files that `semnav collect` "
                                        "writes (scans, pose, velocity, step, time, manifest), without behaviour "
                                        "labels.")
    isub = ingest.add_subparsers(dest="source", metavar="SOURCE")
    isub.required = True

    bag = isub.add_parser("rosbag", help="a ROS 1 .bag or a ROS 2 bag folder (sqlite3 or MCAP)",
                          description="Read LaserScan, PointCloud2 or Livox CustomMsg scans and nav_msgs/Odometry "
                                      "from a rosbag (ROS 1 or 2; needs the 'rosbags' package).")
    bag.add_argument("bag", metavar="BAG", nargs="+",
                     help="ROS 2 bag folder, or ROS 1 .bag file(s) (several: one split recording)")
    bag.add_argument("--lidar-topic", required=True, help="LaserScan, PointCloud2 or livox CustomMsg topic")
    bag.add_argument("--odom-topic", help="nav_msgs/Odometry topic for pose and velocity (else NaN)")
    bag.add_argument("--out", required=True, metavar="FILE.npz", help="output file")
    bag.add_argument("--min-height", type=finite_float, metavar="M",
                     help="lowest point kept, m above the sensor along the robot's z axis (the sensor frame's for "
                          "an upright one; required for point clouds)")
    bag.add_argument("--max-height", type=finite_float, metavar="M",
                     help="highest point kept, m above the sensor along the robot's z axis (required for point "
                          "clouds)")
    bag.add_argument("--range-min", type=finite_float, default=RANGE_MIN, metavar="M",
                     help=f"closest return kept, m, LaserScan and point clouds alike (closer: invalid; default "
                          f"{RANGE_MIN}: {RANGE_MIN_WHY})")
    bag.add_argument("--fragment-window", type=finite_float, default=FRAGMENT_WINDOW, metavar="S",
                     help=f"LaserScan messages whose sectors do not overlap, stamped within S s of the first, are "
                          f"fragments of one turn, joined into one scan (default {FRAGMENT_WINDOW}; 0: every "
                          f"message is a scan)")
    bag.add_argument("--sensor-yaw", type=finite_float, metavar="RAD",
                     help="the LiDAR's yaw on the robot, rad counter-clockwise from forward (default: from "
                          "/tf_static, else 0); with --sensor-flip, overrides /tf_static")
    bag.add_argument("--sensor-flip", action="store_const", const=True, default=None,
                     help="the LiDAR is mounted upside down (default: from /tf_static, else upright)")
    bag.add_argument("--base-frame", default="", metavar="FRAME",
                     help="the robot's body frame in /tf_static (default: base_link, else base_footprint)")
    bag.add_argument("--odom-max-gap", type=finite_float, default=0.2, metavar="S",
                     help="farthest odometry may be from a scan, s, for it to get a pose (default 0.2)")
    bag.add_argument("--bag-time", action="store_true",
                     help="time messages by when the bag received them, not by their header stamps (for a "
                          "LiDAR whose clock is not synchronised with the odometry's)")
    bag.add_argument("--rate", type=finite_float, default=10.0, metavar="HZ",
                     help="keep scans at most this often, as the ROS 2 node steps the navigator (default 10, the "
                          "control rate; 0 keeps every scan)")
    bag.set_defaults(func=run_ingest_rosbag)

    kitti = isub.add_parser("kitti", help="a KITTI / SemanticKITTI sequence folder",
                            description="Read velodyne/*.bin scans (and labels/*.label, poses.txt, calib.txt, "
                                        "times.txt where present) of one sequence. The KITTI Velodyne sits 1.73 m "
                                        "above the road: --min-height -1.2 --max-height 0.5 keeps 0.5-2.2 m "
                                        "above it.")
    kitti.add_argument("sequence", metavar="SEQUENCE_DIR", help="e.g. dataset/sequences/00")
    kitti.add_argument("--out", required=True, metavar="FILE.npz", help="output file")
    kitti.add_argument("--min-height", type=finite_float, required=True, metavar="M",
                       help="lowest point kept, m in the Velodyne frame")
    kitti.add_argument("--max-height", type=finite_float, required=True, metavar="M",
                       help="highest point kept, m in the Velodyne frame")
    kitti.add_argument("--range-min", type=finite_float, default=RANGE_MIN, metavar="M",
                       help=f"closest point kept, m (default {RANGE_MIN}: {RANGE_MIN_WHY})")
    kitti.set_defaults(func=run_ingest_kitti)

    replay = sub.add_parser("replay", help="classify a recorded run as the live system would; Fig. 8-style PNG",
                            description="Feed a recording (from `semnav collect` or `semnav ingest`) scan by scan "
                                        "through the live classifier and smoother, and draw the trajectory "
                                        "coloured by behaviour beside the behaviour timeline.")
    replay.add_argument("file", metavar="FILE.npz", help="recorded run")
    replay.add_argument("--out", metavar="FILE.png", help="figure (default FILE.replay.png beside the input)")
    replay.add_argument("--model", metavar="DIR", help="perception model folder (default: the shipped model)")
    replay.add_argument("--robot", type=robot_arg, default=0,
                        help=f"robot of a multi-robot file, 0 to {MAX_ROBOT:,} (default 0)")
    replay.add_argument("--steps", type=steps_arg, help=f"only the first N steps, 1 to {MAX_STEPS:,}")
    replay.add_argument("--smooth-window", type=int_in(1, MAX_WINDOW, "window"),
                        help=f"smoother window, 1 to {MAX_WINDOW} steps (default: the live one)")
    replay.add_argument("--smooth-method", choices=("mode", "hysteresis"), help="smoother (default: the live one)")
    replay.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    replay.set_defaults(func=run_replay)

    export = sub.add_parser("export", help="export networks (ONNX) or a recorded run (rosbag)",
                            description="Export the whole behaviour classifier, the perception encoder and the "
                                        "policy actors for onnxruntime, or a "
                                        "recorded run as a rosbag.")
    esub = export.add_subparsers(dest="format", metavar="FORMAT")
    esub.required = True
    onnx = esub.add_parser("onnx", help="ONNX files plus a manifest, each checked against torch",
                           description="Write classifier.onnx (the whole classifier: ranges -> behaviour, "
                                       "confidence, noise, cluster, embedding; checked against the live "
                                       "classifier), encoder.onnx (perception VAE encoder mean) and "
                                       "actor_<landmark>.onnx "
                                       "(each policy's deterministic action) with a manifest, each checked against "
                                       "torch with onnxruntime.")
    onnx.add_argument("--out", required=True, metavar="DIR", help="output folder")
    onnx.add_argument("--model", metavar="DIR", help="perception model folder (default: the shipped model)")
    onnx.add_argument("--policy", metavar="DIR", action="append",
                      help="policy folder or training run (repeatable; default: every shipped landmark policy)")
    onnx.set_defaults(func=run_export_onnx)
    bag = esub.add_parser("rosbag", help="a recorded run as a rosbag (LaserScan or PointCloud2, Odometry)",
                          description="Write one robot's run from a `semnav collect` file as a ROS 1 or ROS 2 bag "
                                      "(/scan or /points, and /odom), to exercise ROS tooling and `semnav ingest` "
                                      "on runs with known ground truth.")
    bag.add_argument("file", metavar="RUN.npz", help="recorded run (semnav collect or ingest)")
    bag.add_argument("--out", required=True, metavar="BAG", help="ros1: a .bag file; ros2: a bag folder (new)")
    bag.add_argument("--format", choices=("ros1", "sqlite3", "mcap"), default="mcap", help="bag format (default mcap)")
    bag.add_argument("--lidar", choices=("laserscan", "pointcloud2"), default="pointcloud2",
                     help="scan message (default pointcloud2: a column of points per return, plus ground)")
    bag.add_argument("--robot", type=robot_arg, default=0,
                     help=f"robot of a multi-robot file, 0 to {MAX_ROBOT:,} (default 0)")
    bag.add_argument("--steps", type=steps_arg, help=f"only the first N steps, 1 to {MAX_STEPS:,}")
    bag.set_defaults(func=run_export_rosbag)


def _write_npz(out: str, arrays: dict, manifest: dict) -> None:
    with atomic_path(out) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, manifest=np.array(json.dumps(manifest)), **arrays)


def _command_line() -> str:
    return "semnav " + " ".join(sys.argv[1:])


def run_ingest_rosbag(args) -> int:
    from semnav.io.rosbag import BagIngestConfig, read_bag
    from semnav.sensors.scan import ScanSpec

    check_writable(args.out)
    if args.odom_max_gap < 0:
        raise SemnavError(f"--odom-max-gap must be >= 0 s, got {args.odom_max_gap}")
    if args.rate < 0:
        raise SemnavError(f"--rate must be >= 0 Hz, got {args.rate}")
    if args.range_min < 0:
        raise SemnavError(f"--range-min must be >= 0 m, got {args.range_min}")
    if args.fragment_window < 0:
        raise SemnavError(f"--fragment-window must be >= 0 s, got {args.fragment_window}")
    spec = ScanSpec()
    cfg = BagIngestConfig(args.lidar_topic, args.odom_topic, args.odom_max_gap, args.min_height, args.max_height,
                          min_period=1.0 / args.rate if args.rate > 0 else 0.0, bag_time=args.bag_time,
                          range_min=args.range_min, fragment_window=args.fragment_window,
                          sensor_yaw=args.sensor_yaw, sensor_flip=args.sensor_flip, base_frame=args.base_frame)
    arrays, info = read_bag(args.bag, cfg, spec, progress=sys.stderr.isatty())
    manifest = {"format": DATA_FORMAT, "source": "rosbag", "bag": [str(b) for b in args.bag],
                "ingest": cfg.to_dict(), "scan_spec": spec.to_dict(), "behaviour_labels": False, **info,
                "command": _command_line()}
    _write_npz(args.out, arrays, manifest)
    print(f"wrote {args.out}: {len(arrays['scans'])} scans from {args.lidar_topic} ({info['lidar_type']}), "
          f"{info['scans_with_pose']} with a pose")
    return 0


def run_ingest_kitti(args) -> int:
    from semnav.io.kitti import read_kitti_sequence
    from semnav.sensors.pc2scan import PointCloudToScanConfig
    from semnav.sensors.scan import ScanSpec

    check_writable(args.out)
    spec = ScanSpec()
    cfg = PointCloudToScanConfig.for_spec(spec, min_height=args.min_height, max_height=args.max_height,
                                          range_min=args.range_min)
    arrays, info = read_kitti_sequence(args.sequence, spec, cfg, progress=sys.stderr.isatty())
    manifest = {"format": DATA_FORMAT, "source": "kitti", "scan_spec": spec.to_dict(), "behaviour_labels": False,
                **info, "command": _command_line()}
    _write_npz(args.out, arrays, manifest)
    labels = " with SemanticKITTI labels per beam" if info["labels"] else ""
    print(f"wrote {args.out}: {info['scans']} scans{labels}")
    return 0


def _perception():
    try:
        from semnav.perception import classifier
    except ImportError as e:
        raise SemnavError(f"the perception package is not available: {e}") from e
    return classifier


def _classifier(model: str | None):
    cls = _perception().BehaviorClassifier
    return cls.load(model) if model else cls.load_default()


def live_smoothing() -> tuple[int, str]:
    """(window, method) of the live system's smoother: the navigator's configuration, or the
    smoother's own defaults where the navigator is not importable."""
    try:
        from semnav.nav.navigator import NavigatorConfig
    except ImportError:
        smoother = _perception().BehaviourSmoother()
        return smoother.window, smoother.method
    cfg = NavigatorConfig()
    return cfg.smoothing.window, cfg.smoothing.method


def run_replay(args) -> int:
    from semnav.io.replay import NOISE_WARN_SHARE, classify_run, draw_replay, load_run, run_breaks, summarise

    out = args.out or str(Path(args.file).with_suffix("")) + ".replay.png"
    check_writable(out)
    run = load_run(args.file, args.robot)
    if args.steps:
        run.scans, run.pose, run.time = run.scans[: args.steps], run.pose[: args.steps], run.time[: args.steps]
        run.truth = None if run.truth is None else run.truth[: args.steps]
    clf = _classifier(args.model)
    recorded = run.manifest.get("scan_spec")
    if run.scans.shape[1] != clf.spec.n_beams or (recorded is not None and recorded != clf.spec.to_dict()):
        raise SemnavError(f"{args.file} holds scans of {recorded or f'{run.scans.shape[1]} beams'}; the model "
                          f"expects {clf.spec.to_dict()}")
    window, method = live_smoothing()
    smoother = _perception().BehaviourSmoother(args.smooth_window or window, args.smooth_method or method)
    result = classify_run(run.scans, clf, smoother, run_breaks(run.pose))
    summary = summarise(run, result)
    source = run.manifest.get("source") or run.manifest.get("world") or "recording"
    title = (f"semnav replay of {Path(args.file).name} ({source}, robot {args.robot}): {summary['scans']} scans, "
             f"{summary['segments']} behaviour segments")
    if run.truth is not None:
        title += f", accuracy {100 * summary['accuracy_smoothed']:.0f}% vs ground truth"
    with atomic_path(out) as tmp:
        draw_replay(run, result, tmp, clf.spec.range_max, clf.spec.angles, title)
    summary["figure"] = out
    summary["smoother"] = {"window": smoother.window, "method": smoother.method}
    if summary["noise_share"] > NOISE_WARN_SHARE:  # issue 16: say so when the model does not know the data
        print(f"semnav: warning: {summary['noise_share']:.0%} of the scans lie outside every cluster the model "
              f"learned (HDBSCAN noise: their labels are nearest-cluster fallbacks; "
              f"{summary['unknown_share']:.0%} unknown)", file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"wrote {out}: {summary['scans']} scans, {summary['segments']} segments")
        for k in ("noise_share", "unknown_share", "accuracy_smoothed", "accuracy_raw"):
            if k in summary:
                print(f"  {k:18s} {100 * summary[k]:5.1f}%")
    return 0


def run_export_onnx(args) -> int:
    from semnav.io.export import export_onnx, load_policy, shipped_policies

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SemnavError(f"{out} exists and is not a folder")
    if not out.parent.exists():
        raise SemnavError(f"output folder {out.parent} does not exist")
    why_no_encoder = ""  # only read when there is no classifier
    try:
        clf = _classifier(args.model)
    except SemnavError as e:
        if args.model:
            raise
        clf, why_no_encoder = None, f"no shipped perception model ({e})"  # export what there is
    if args.policy:
        policies = {}
        for folder in args.policy:
            policy = load_policy(folder)
            policies[policy.landmark if policy.landmark not in policies else Path(folder).name] = policy
    else:
        policies = shipped_policies()
    manifest = export_onnx(out, clf, policies, why_no_encoder=why_no_encoder)
    for name, net in manifest["networks"].items():
        if "max_abs_error_vs_torch" in net:
            print(f"wrote {out / net['file']}: max |onnxruntime - torch| = {net['max_abs_error_vs_torch']:.2e}")
        else:  # the whole classifier: checked against the live one
            print(f"wrote {out / net['file']}: behaviour agrees with the live classifier on "
                  f"{net['behaviour_agreement_vs_live']:.2%} of {net['checked_on']}")
    for name, why in manifest["missing"].items():
        print(f"not exported: {name}: {why}")
    return 0


def run_export_rosbag(args) -> int:
    import os
    import shutil
    import tempfile

    from semnav.io.replay import load_run
    from semnav.io.simbag import write_run_bag
    from semnav.sensors.scan import ScanSpec

    out = Path(args.out)
    if out.exists():
        raise SemnavError(f"{out} exists; bags are not overwritten")
    if not out.parent.exists():
        raise SemnavError(f"output folder {out.parent} does not exist")
    if args.format == "ros1" and out.suffix != ".bag":
        raise SemnavError(f"a ROS 1 bag is a .bag file; got {out}")
    run = load_run(args.file, args.robot)
    spec = ScanSpec.from_dict(run.manifest["scan_spec"]) if "scan_spec" in run.manifest else ScanSpec()
    n = min(args.steps or len(run.scans), len(run.scans))
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        topics = write_run_bag(run.scans[:n], run.pose[:n], run.velocity[:n], run.time[:n], tmp / out.name,
                               args.format, args.lidar, spec, progress=sys.stderr.isatty())
        os.replace(tmp / out.name, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {out}: {n} scans on {topics['lidar_topic']} ({topics['lidar_type']}), odometry on "
          f"{topics['odom_topic']}")
    return 0
