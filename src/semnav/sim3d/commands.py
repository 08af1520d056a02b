"""Commands of the 3D simulator: `semnav sim3d figure` (`semnav reproduce transfer`, an
experiment on it, is in `semnav.experiments.commands`)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from semnav.cliutil import int_in, seed_int
from semnav.errors import ConfigError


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

