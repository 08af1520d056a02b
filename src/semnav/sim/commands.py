"""`semnav collect`: drive robots through a town and record scans with ground truth."""

from __future__ import annotations

import json
import sys

import numpy as np

from semnav.artifacts import atomic_path, check_writable
from semnav.cliutil import int_in, seed_int
from semnav.errors import ConfigError

DATA_FORMAT = "semnav-scans/1"
# Issue 17: a recording is held in memory; 10^7 scans of 36 beams are ~2 GB with their poses.
MAX_ROBOTS = 4096
MAX_STEPS = 1_000_000
MAX_SCANS = 10_000_000  # robots x steps


def register(sub) -> None:
    from semnav.world.towns import TOWNS

    p = sub.add_parser("collect", help="record scans, ground-truth behaviours, poses and velocities",
                       description="Drive robots along random routes through a town with a scripted route "
                                   "follower (it uses ground truth: a data generator, not the method) and save "
                                   "the scans, ground-truth labels, poses and velocities as one .npz file with "
                                   "a manifest.")
    p.add_argument("--town", choices=TOWNS, default="suburban", help="town to drive in (default suburban)")
    p.add_argument("--world", metavar="FILE.geojson", help="drive in this world file instead of a town")
    p.add_argument("--seed", type=seed_int, default=0, help="town and route seed, 0 to 2^63-1 (default 0)")
    p.add_argument("--robots", type=int_in(1, MAX_ROBOTS), default=64,
                   help=f"robots driven at once, 1 to {MAX_ROBOTS} (default 64)")
    p.add_argument("--steps", type=int_in(1, MAX_STEPS), default=3000,
                   help=f"steps of 0.1 s per robot, 1 to {MAX_STEPS:,}; robots x steps at most {MAX_SCANS:,} "
                        "(default 3000)")
    p.add_argument("--out", required=True, metavar="FILE.npz", help="output file")
    p.add_argument("--sensor-model", action="store_true",
                   help="record each robot's scans through its own drawn sensor model: range noise, no-return "
                        "dropouts (NaN or +inf), mixed pixels, beam width, small clutter, fence gaps, facade "
                        "recesses and glass (ranges: semnav.sensors.sensor_model.SensorModelConfig); off: the "
                        "simulator's ideal scans")
    p.set_defaults(func=run)


def run(args) -> int:
    from semnav.sensors.scan import ScanSpec
    from semnav.sim.collect import behaviour_histogram, collect
    from semnav.sim.dynamics import RobotConfig
    from semnav.world.geojson import load_world
    from semnav.world.towns import make_town

    if args.robots * args.steps > MAX_SCANS:
        raise ConfigError(f"--robots {args.robots} x --steps {args.steps} is {args.robots * args.steps:,} scans; "
                          f"a recording holds at most {MAX_SCANS:,} (it is kept in memory)")
    check_writable(args.out)
    world = load_world(args.world) if args.world else make_town(args.town, args.seed)
    from semnav.sensors.sensor_model import SensorModelConfig

    spec, robot = ScanSpec(), RobotConfig()
    sensor = SensorModelConfig() if args.sensor_model else None
    data = collect(world, args.robots, args.steps, args.seed, spec, robot, progress=sys.stderr.isatty(),
                   sensor=sensor)
    hist = behaviour_histogram(data["behaviour"])
    manifest = {
        "format": DATA_FORMAT,
        "world": world.name,
        "world_file": args.world,
        "seed": args.seed,
        "robots": args.robots,
        "steps": args.steps,
        "scan_spec": spec.to_dict(),
        "robot": robot.to_dict(),
        "behaviour_share": hist,
        "sensor_model": None if sensor is None else sensor.to_dict(),
        "command": "semnav " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("semnav") else None,
    }
    with atomic_path(args.out) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, manifest=np.array(json.dumps(manifest)), **data)
    print(f"wrote {args.out}: {len(data['scans'])} scans")
    for name, share in hist.items():
        print(f"  {name:20s} {100 * share:5.1f}%")
    return 0
