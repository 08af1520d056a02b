"""`semnav world`: generate, save and draw worlds."""

from __future__ import annotations

from semnav.artifacts import atomic_path, check_writable
from semnav.cliutil import int_in, seed_int
from semnav.world.clutter import MAX_CLUTTER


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
