"""The one place that builds an experiment's condition (issue 19, point 2): the true
world of a town with its clutter, the commander's overhead map of the clean town, the
moving agents, and the seeded missions drawn in it. The 2D tables, the held-out sets and
the 3D transfer all take their worlds and missions from here; `given_map_and_plan` in
`semnav.experiments.runner` then distorts the map for each mission."""

from __future__ import annotations

from functools import lru_cache

from semnav.errors import ConfigError
from semnav.maps.missions import Mission, MissionConfig, sample_missions
from semnav.maps.overhead import OverheadMap
from semnav.world.clutter import DynamicAgents
from semnav.world.model import World

PLANS = ("short", "long")
SKEW30 = "skew:30"  # the perspective skew of the paper's Tables II and III
CLUTTER = ("original", "static", "dynamic")
CLUTTER_BOXES = 120  # static clutter boxes added to the town for Table III
DYNAMIC_AGENTS = 30  # moving agents on the roads for Table III's dynamic column
EVAL_TOWN_SEED = 0  # the towns' seed for every table (suburban seed 0 is the training town)


@lru_cache(maxsize=8)
def condition_scene(town: str, clutter: str = "original") -> tuple[World, OverheadMap, DynamicAgents | None]:
    """(true world, overhead map of the clean town, moving agents or None). `town` is a
    town name (at EVAL_TOWN_SEED) or "name:seed"; `clutter` one of CLUTTER (static: 120
    boxes the map does not show; dynamic: those and 30 moving agents)."""
    from semnav.world.clutter import make_dynamic_agents, with_static_clutter
    from semnav.world.towns import make_town

    if clutter not in CLUTTER:
        raise ConfigError(f"unknown clutter {clutter!r}; expected one of {', '.join(CLUTTER)}")
    name, _, seed = town.partition(":")
    clean = make_town(name, int(seed) if seed else EVAL_TOWN_SEED)
    omap = OverheadMap.from_world(clean)
    world, dynamic = clean, None
    if clutter in ("static", "dynamic"):
        world = with_static_clutter(clean, CLUTTER_BOXES, seed=EVAL_TOWN_SEED)
    if clutter == "dynamic":
        dynamic = make_dynamic_agents(clean, DYNAMIC_AGENTS, seed=EVAL_TOWN_SEED)
    return world, omap, dynamic


@lru_cache(maxsize=64)
def condition_missions(town: str, clutter: str, plan: str, seed: int, n: int,
                       cfg: MissionConfig = MissionConfig()) -> tuple[Mission, ...]:
    """The first `n` seeded missions of kind `plan` in the condition's true world (the
    same for every method; `cfg.start_clearance` makes room for a larger robot)."""
    world, omap, _ = condition_scene(town, clutter)
    return tuple(sample_missions(world, plan, n, seed, cfg=cfg, omap=omap))
