"""Commands of the 3D simulator: `semnav reproduce transfer` (through `register_transfer`)
and `semnav sim3d figure`."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from semnav.cliutil import int_in, seed_int
from semnav.errors import ConfigError

MAX_TRIALS = 1000  # missions per cell
MAX_WORKERS = 64


def register_transfer(what) -> None:
    """Add `transfer` to the `semnav reproduce` subcommands."""
    from semnav.sim3d.transfer import METHODS

    text = ("Tables I, II and III again in 3D: a car-like robot with a 32-channel LiDAR, on models trained in 2D "
            "only (needs the sim3d extra)")
    q = what.add_parser("transfer", help=text, description=text)
    q.add_argument("--out", default="results/transfer", help="output folder (default results/transfer)")
    q.add_argument("--tables", default="table1,table2,table3",
                   help="comma-separated: table1, table2, table3 (default all three)")
    q.add_argument("--trials", type=int_in(1, MAX_TRIALS), default=50,
                   help=f"missions per cell, 1 to {MAX_TRIALS} (default 50; the paper ran 10)")
    q.add_argument("--seed", type=seed_int, default=0, help="mission seed, 0 to 2^63-1 (default 0)")
    q.add_argument("--workers", type=int_in(1, MAX_WORKERS), default=None,
                   help=f"local worker processes, 1 to {MAX_WORKERS} (default: all cores, {os.cpu_count()})")
    q.add_argument("--methods", default="semantic,baseline",
                   help=f"comma-separated, of {', '.join(METHODS)} (default semantic,baseline; semantic-disk is "
                        "the navigator on the disk robot's policies)")
    q.add_argument("--lidar", choices=("spinning32", "mid360"), default="spinning32", help="LiDAR pattern")
    q.set_defaults(func=run_transfer_command)


def run_transfer_command(args) -> int:
    from dataclasses import replace

    from semnav.sim3d.lidar import LidarConfig
    from semnav.sim3d.sim import Sim3DConfig
    from semnav.sim3d.transfer import method_factory, run_transfer

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        method_factory(m)  # unknown names fail here, before any work
    cfg = replace(Sim3DConfig(), lidar=LidarConfig.preset(args.lidar))
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    if not methods or not tables:
        raise ConfigError("--methods and --tables must each name at least one entry")
    run_transfer(methods, tables, args.trials, args.seed, args.workers, Path(args.out), cfg,
                 progress=sys.stderr.isatty())
    for t in tables:
        print(Path(args.out) / f"transfer_{t}.md")
    return 0


def register(sub) -> None:
    p = sub.add_parser("sim3d", help="3D LiDAR simulator (car-like robot): figures",
                       description="The 3D simulator built from semnav towns (needs the sim3d extra).")
    what = p.add_subparsers(dest="what", metavar="WHAT")
    what.required = True
    q = what.add_parser("figure", help="a 3D scene, its point cloud and the scan made from it (PNG)")
    q.add_argument("--town", choices=("suburban", "urban", "rural"), default="rural")
    q.add_argument("--seed", type=seed_int, default=0, help="town seed, 0 to 2^63-1 (default 0)")
    q.add_argument("--lidar", choices=("spinning32", "mid360"), default="spinning32")
    q.add_argument("--out", default="docs/figures/sim3d_rural_bridge.png", help="PNG path")
    q.set_defaults(func=run_figure)


def run_figure(args) -> int:
    from dataclasses import replace

    from semnav.artifacts import atomic_path
    from semnav.sim3d.figure import save_scene_figure
    from semnav.sim3d.lidar import LidarConfig
    from semnav.sim3d.sim import Sim3DConfig

    cfg = replace(Sim3DConfig(), lidar=LidarConfig.preset(args.lidar))
    with atomic_path(args.out) as tmp:
        save_scene_figure(tmp, args.town, args.seed, cfg=cfg)
    print(args.out)
    return 0

