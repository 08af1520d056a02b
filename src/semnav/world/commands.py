"""`semnav world`: generate, save and draw worlds; the argument types for world coordinates
(`xy_pair`, `pose_triple`), which every command taking a point or a pose uses."""

from __future__ import annotations

import argparse
import math

from semnav.artifacts import atomic_path, check_writable
from semnav.cliutil import int_in, seed_int
from semnav.world.clutter import MAX_CLUTTER
from semnav.world.model import MAX_EXTENT


def _coordinates(text: str, n: int, expected: str, bounded: str) -> tuple[float, ...]:
    """`n` comma-separated finite numbers whose first two (x, y, m) lie within +-MAX_EXTENT."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != n:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    if not all(math.isfinite(v) for v in values) or max(abs(values[0]), abs(values[1])) > MAX_EXTENT:
        raise argparse.ArgumentTypeError(f"expected {expected}, {bounded}, got {text!r}")
    return values


def xy_pair(text: str) -> tuple[float, float]:
    """argparse type for 'X,Y' in metres: finite, each within +-MAX_EXTENT."""
    return _coordinates(text, 2, "X,Y in metres", f"finite and within +-{MAX_EXTENT:g}")


def pose_triple(text: str) -> tuple[float, float, float]:
    """argparse type for 'X,Y,YAW_DEG': finite, the position within +-MAX_EXTENT metres."""
    return _coordinates(text, 3, "X,Y,YAW_DEG", f"finite and the position within +-{MAX_EXTENT:g} m")


def register(sub) -> None:
    from semnav.world.scenarios import SCENARIOS
    from semnav.world.towns import TOWNS

    p = sub.add_parser("world", help="generate, save and draw worlds",
                       description="Generate a town or a one-landmark scenario; save it as GeoJSON and/or draw it.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--town", choices=TOWNS, help="a town")
    src.add_argument("--scenario", choices=SCENARIOS, help="a one-landmark scenario")
    src.add_argument("--load", metavar="FILE", help="a world GeoJSON file to read")
    p.add_argument("--seed", type=seed_int, default=0, help="generator seed, 0 to 2^63-1 (default 0)")
    p.add_argument("--clutter", type=int_in(0, MAX_CLUTTER), default=0,
                   help=f"static clutter boxes to add, 0 to {MAX_CLUTTER} (default 0)")
    p.add_argument("--out", metavar="FILE.geojson", help="write the world as GeoJSON")
    p.add_argument("--figure", metavar="FILE.png", help="draw the world coloured by ground-truth behaviour")
    p.set_defaults(func=run)


def run(args) -> int:
    from semnav.world.clutter import with_static_clutter
    from semnav.world.geojson import load_world, save_world
    from semnav.world.plot import save_world_figure
    from semnav.world.scenarios import make_scenario
    from semnav.world.towns import make_town

    for path in (args.out, args.figure):
        if path:
            check_writable(path)
    if args.load:
        world = load_world(args.load)
    elif args.town:
        world = make_town(args.town, args.seed)
    else:
        world = make_scenario(args.scenario, args.seed)
    if args.clutter:
        world = with_static_clutter(world, args.clutter, args.seed)
    if args.out:
        save_world(world, args.out)
        print(f"wrote {args.out}")
    if args.figure:
        with atomic_path(args.figure) as tmp:
            save_world_figure(world, str(tmp))
        print(f"wrote {args.figure}")
    if not (args.out or args.figure):
        print(f"{world.name} (seed {world.seed}): {len(world.obstacles)} obstacles, {len(world.segments)} segments, "
              f"{len(world.regions)} regions, {len(world.landmarks)} landmarks")
    return 0
