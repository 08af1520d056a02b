"""Small hand-built worlds with known geometry, shared by the foundation tests."""

from __future__ import annotations

import numpy as np

from semnav.world.builder import BridgeSpec, BuildingSpec, FieldSpec, RoadGraph, RoadSpec, build_world


def straight_bridge():
    """A road along x from -60 to 60, width 8, with a 30 m x 5 m deck centred at the origin
    over a river running north-south."""
    graph = RoadGraph(nodes=[(-60.0, 0.0), (60.0, 0.0)])
    graph.roads.append(RoadSpec(0, 1, 8.0, bridge=BridgeSpec(30.0, 5.0)))
    return build_world(graph, "bridge-test", 0, np.random.default_rng(0))


def cross_intersection():
    """A 4-way junction at the origin, arms 50 m long along the axes, roads 8 m wide."""
    graph = RoadGraph(nodes=[(0.0, 0.0), (50.0, 0.0), (0.0, 50.0), (-50.0, 0.0), (0.0, -50.0)])
    graph.roads = [RoadSpec(0, k, 8.0) for k in range(1, 5)]
    return build_world(graph, "cross-test", 0, np.random.default_rng(0))


def building_field():
    """A road from (0, 0) to (40, 0) into a 100 m field whose centre (90, 0) holds an
    axis-aligned 20 m x 10 m building."""
    graph = RoadGraph(nodes=[(0.0, 0.0), (40.0, 0.0)])
    graph.roads = [RoadSpec(0, 1, 8.0)]
    graph.fields = [FieldSpec(1, 100.0, BuildingSpec(20.0, 10.0, 0.0))]
    return build_world(graph, "building-test", 0, np.random.default_rng(0))


def raw_town(name: str, seed: int):
    """The town as drawn, before any repair (the generator's first draw; tests of the
    repair and of the command line on a world that needs one)."""
    from semnav.world.towns import TOWN_STYLES, TOWNS, _grid_graph

    rng = np.random.default_rng([seed, TOWNS.index(name)])
    return build_world(_grid_graph(TOWN_STYLES[name], rng), name=name, seed=seed, rng=rng)
