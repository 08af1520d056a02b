"""Towns: several landmarks joined by roads on a jittered grid.

- `suburban`: the training town: a 3x3 grid, about 120 m blocks, two bridges, three
  building fields and an open field.
- `urban`: denser and structurally similar: a 4x3 grid of about 95 m blocks, more buildings.
- `rural`: irregular: uneven spacing, curved roads, angled bridges, ragged field edges.
- `varied`: a training town for domain randomisation: each seed draws its own style, with
  every knob in a range that spans the three named towns (grid size, block size, jitter,
  road width, curved roads, bridge angle, field edges). A perception model trained on
  one town style learns its incidental features (suburban's straight 8-10 m roads made
  rural's curved 7 m roads read as bridge decks); one trained on `varied` seeds has seen
  the range, without ever driving a named town's world.

The same (town, seed) always gives the same world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semnav.errors import ConfigError
from semnav.world.builder import (ARM_LENGTH, BRIDGE_END_LENGTH, BridgeSpec, BuildingSpec, FieldSpec, RoadGraph,
                                  RoadSpec, build_world)
from semnav.world.model import World
from semnav.world.validate import check_seed, repair_world

MAX_DRAWS = 5  # draws of a town before giving up (none has needed a second one)


@dataclass(frozen=True)
class TownStyle:
    """The knobs that make a town suburban, urban or rural."""

    cols: int
    rows: int
    spacing: tuple[float, float]  # m, range of block sizes
    jitter: float  # m, node displacement
    road_width: tuple[float, float]  # m
    dropped_edges: int
    bridges: int
    building_fields: int
    open_fields: int
    curved_share: float  # share of roads that bend
    bulge: tuple[float, float]  # m, how far a curved road bends
    river_angle: tuple[float, float]  # deg between river and road
    ragged: float  # m of jitter on field outlines
    field_margin: tuple[float, float]  # m of open space around a building's ring


TOWN_STYLES: dict[str, TownStyle] = {
    "suburban": TownStyle(3, 3, (110, 130), 6, (8, 10), 2, 2, 3, 1, 0.0, (0, 0), (90, 90), 0.0, (14, 24)),
    "urban": TownStyle(4, 3, (92, 102), 4, (8, 9.5), 1, 2, 5, 0, 0.0, (0, 0), (80, 100), 0.0, (10, 16)),
    "rural": TownStyle(3, 3, (100, 150), 18, (7, 10), 3, 2, 3, 1, 0.5, (8, 18), (60, 80), 3.0, (14, 28)),
}
RANDOMISED_TOWN = "varied"
TOWNS = (*TOWN_STYLES, RANDOMISED_TOWN)


def varied_style(rng: np.random.Generator) -> TownStyle:
    """A town style drawn from ranges that span suburban, urban and rural."""
    width = float(rng.uniform(7.0, 8.5))
    spacing = float(rng.uniform(92, 130))
    angle = float(rng.uniform(60, 80))
    margin = float(rng.uniform(10, 14))
    return TownStyle(cols=int(rng.integers(3, 5)), rows=3, spacing=(spacing, spacing + 20),
                     jitter=float(rng.uniform(4, 18)), road_width=(width, width + 2.5),
                     dropped_edges=int(rng.integers(1, 4)), bridges=2, building_fields=int(rng.integers(3, 6)),
                     open_fields=int(rng.integers(0, 2)), curved_share=float(rng.uniform(0.0, 0.5)),
                     bulge=(8.0, 18.0), river_angle=(angle, angle + 20), ragged=float(rng.uniform(0.0, 3.0)),
                     field_margin=(margin, margin + 12))


def make_town(name: str, seed: int = 0) -> World:
    """The town `name` (suburban, urban, rural, or the randomised `varied`) generated from `seed`."""
    if name not in TOWNS:
        raise ConfigError(f"unknown town {name!r}; expected one of {', '.join(TOWNS)}")
    check_seed(seed)
    # Issue 17: a drawn town whose geometry the overlay cannot handle is repaired (snapped to
    # a millimetre grid), or, should that fail, redrawn from the next stream of the seed;
    # a town without problems is returned exactly as drawn.
    for attempt in range(MAX_DRAWS):
        rng = np.random.default_rng([seed, TOWNS.index(name)] + ([attempt] if attempt else []))
        style = varied_style(rng) if name == RANDOMISED_TOWN else TOWN_STYLES[name]
        graph = _grid_graph(style, rng)
        try:
            return repair_world(build_world(graph, name=name, seed=seed, rng=rng))[0]
        except ValueError:
            continue
    raise RuntimeError(f"town {name} seed {seed}: {MAX_DRAWS} draws gave no valid geometry")  # a bug, not input


def _grid_graph(style: TownStyle, rng: np.random.Generator) -> RoadGraph:
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(*style.spacing, size=style.cols - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(*style.spacing, size=style.rows - 1))])
    index = {}
    graph = RoadGraph()
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            index[i, j] = len(graph.nodes)
            graph.nodes.append(tuple(float(v) for v in (x, y) + rng.uniform(-style.jitter, style.jitter, 2)))
    edges = [(index[i, j], index[i + 1, j]) for i in range(style.cols - 1) for j in range(style.rows)]
    edges += [(index[i, j], index[i, j + 1]) for i in range(style.cols) for j in range(style.rows - 1)]
    edges = _drop_edges(edges, len(graph.nodes), style.dropped_edges, rng)

    perimeter = [(i, j) for (i, j) in index if i in (0, style.cols - 1) or j in (0, style.rows - 1)]
    rng.shuffle(perimeter)
    spur_edges, fields = [], []
    for k, (i, j) in enumerate(perimeter[: style.building_fields + style.open_fields]):
        node = index[i, j]
        outward = np.array([-1.0 if i == 0 else 1.0 if i == style.cols - 1 else 0.0,
                            -1.0 if j == 0 else 1.0 if j == style.rows - 1 else 0.0])
        if outward.all():  # a corner: leave along one axis only
            outward[rng.integers(2)] = 0.0
        end = np.asarray(graph.nodes[node]) + outward * rng.uniform(35, 45)
        graph.nodes.append(tuple(float(v) for v in end))
        spur_edges.append((node, len(graph.nodes) - 1))
        if k < style.building_fields:
            bw, bd = rng.uniform(12, 30, size=2)
            size = float(np.hypot(bw, bd) + 2 * 10 + 2 * rng.uniform(*style.field_margin))
            building = BuildingSpec(float(bw), float(bd), float(rng.uniform(0, np.pi)))
        else:
            size, building = float(rng.uniform(45, 65)), None
        fields.append(FieldSpec(len(graph.nodes) - 1, size, building, style.ragged))

    # Bridges go on the longest straight grid roads, so the deck and its ends fit between
    # the intersections' arms.
    bridge_edges = set()
    lengths = [np.linalg.norm(np.subtract(graph.nodes[a], graph.nodes[b])) for a, b in edges]
    for k in np.argsort(lengths)[::-1][: style.bridges]:
        bridge_edges.add(int(k))
    for k, (a, b) in enumerate(edges):
        width = float(rng.uniform(*style.road_width))
        bridge, bulge = None, 0.0
        if k in bridge_edges:
            room = lengths[k] - 2 * (width + ARM_LENGTH + BRIDGE_END_LENGTH + 6)
            deck = float(np.clip(rng.uniform(20, 60), 20, max(20.0, room)))
            angle = np.deg2rad(rng.uniform(*style.river_angle)) * rng.choice([-1, 1]) % np.pi
            bridge = BridgeSpec(deck, float(rng.uniform(4, 6.5)), river_angle=float(angle),
                                river_length=float(min(70.0, 0.6 * min(style.spacing))))
        elif rng.random() < style.curved_share:
            bulge = float(rng.uniform(*style.bulge) * rng.choice([-1, 1]))
        graph.roads.append(RoadSpec(a, b, width, bulge, bridge))
    for a, b in spur_edges:
        graph.roads.append(RoadSpec(a, b, float(rng.uniform(*style.road_width))))
    graph.fields = fields
    return graph


def _drop_edges(edges: list[tuple[int, int]], n_nodes: int, count: int, rng: np.random.Generator) -> list:
    """Remove `count` random edges while the grid stays connected and no node is left
    with fewer than two roads (dead ends are reserved for fields)."""
    edges = list(edges)
    for _ in range(count):
        order = rng.permutation(len(edges))
        for k in order:
            trial = edges[: k] + edges[k + 1:]
            deg = np.bincount(np.array(trial).ravel(), minlength=n_nodes)
            if deg.min() >= 2 and _connected(trial, n_nodes):
                edges = trial
                break
    return edges


def _connected(edges: list[tuple[int, int]], n_nodes: int) -> bool:
    adj = {i: set() for i in range(n_nodes)}
    for a, b in edges:
        adj[a].add(b)
        adj[b].add(a)
    seen, stack = {0}, [0]
    while stack:
        for m in adj[stack.pop()] - seen:
            seen.add(m)
            stack.append(m)
    return len(seen) == n_nodes
