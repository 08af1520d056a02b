"""Shortest paths on a graph given by its edges: the one Dijkstra search of `semnav.maps`,
for the planner's segment routes and the costmap's plain reference search."""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Hashable, Iterable


def dijkstra(start: Hashable, goal: Hashable,
             edges: Callable[[Hashable], Iterable[tuple[Hashable, float]]]) -> tuple[float, dict]:
    """Plain Dijkstra (heapq) from `start` until `goal` is settled. `edges(node)` yields
    (neighbour, non-negative step cost). Returns the goal's cost (inf when it cannot be
    reached) and each reached node's predecessor on its cheapest path."""
    dist = {start: 0.0}
    prev: dict = {}
    heap = [(0.0, start)]
    done: set = set()
    while heap:
        d, cur = heapq.heappop(heap)
        if cur in done:
            continue
        done.add(cur)
        if cur == goal:
            return d, prev
        for nb, step in edges(cur):
            if nb in done:
                continue
            nd = d + step
            if nd < dist.get(nb, math.inf):
                dist[nb], prev[nb] = nd, cur
                heapq.heappush(heap, (nd, nb))
    return math.inf, prev
