"""Batched 2D LiDAR ray casting against obstacle segments and moving disks.

`RayCaster` is the fast path: obstacle segments are binned into a uniform grid once, and
each beam walks the grid cells it crosses (Amanatides & Woo, "A Fast Voxel Traversal
Algorithm", 1987), testing only the segments stored there, in a numba kernel parallel over
beams. `reference_scan` is the plain brute-force version (every beam against every
segment) that the fast one is tested against.
"""

from __future__ import annotations

import types

import numpy as np
from numba import njit, prange

from semnav.sensors.scan import ScanSpec

_PARALLEL_EPS = 1e-12


def reference_scan(segments: np.ndarray, origins: np.ndarray, yaws: np.ndarray, spec: ScanSpec,
                   disks: np.ndarray | None = None) -> np.ndarray:
    """Brute force: the nearest hit of every beam over every segment and disk.

    segments (M, 4) as (x0, y0, x1, y1); origins (N, 2); yaws (N,); disks (K, 3) as
    (x, y, radius) or None. Returns (N, n_beams) ranges in [0, range_max]."""
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    yaws = np.asarray(yaws, dtype=np.float64).reshape(-1)
    out = np.full((len(origins), spec.n_beams), spec.range_max)
    a, e = segments[:, :2], segments[:, 2:] - segments[:, :2]
    for n, (p, yaw) in enumerate(zip(origins, yaws)):
        theta = yaw + spec.angles
        d = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # (B, 2)
        for b in range(spec.n_beams):
            denom = d[b, 0] * e[:, 1] - d[b, 1] * e[:, 0]
            ap = a - p
            ok = np.abs(denom) > _PARALLEL_EPS
            safe = np.where(ok, denom, 1.0)
            t = (ap[:, 0] * e[:, 1] - ap[:, 1] * e[:, 0]) / safe
            u = (ap[:, 0] * d[b, 1] - ap[:, 1] * d[b, 0]) / safe
            hit = ok & (t >= 0) & (u >= 0) & (u <= 1)
            if hit.any():
                out[n, b] = min(out[n, b], t[hit].min())
            if disks is not None and len(disks):
                for cx, cy, r in disks:
                    out[n, b] = min(out[n, b], _ray_disk(p[0], p[1], d[b, 0], d[b, 1], cx, cy, r, spec.range_max))
    return out


class RayCaster:
    """Fast batched ray casting against one world's static segments (plus optional disks).

    Build once per world; `scan(origins, yaws, disks)` is then cheap for many robots."""

    def __init__(self, segments: np.ndarray, spec: ScanSpec, cell_size: float = 6.0,
                 bounds: tuple[float, float, float, float] | None = None) -> None:
        self.spec = spec
        self.segments = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 4)
        if bounds is None:
            if len(self.segments):
                xs, ys = self.segments[:, [0, 2]], self.segments[:, [1, 3]]
                bounds = (xs.min(), ys.min(), xs.max(), ys.max())
            else:
                bounds = (0.0, 0.0, 1.0, 1.0)
        margin = spec.range_max + cell_size
        self.x0, self.y0 = bounds[0] - margin, bounds[1] - margin
        self.cell = float(cell_size)
        self.nx = int(np.ceil((bounds[2] + margin - self.x0) / self.cell))
        self.ny = int(np.ceil((bounds[3] + margin - self.y0) / self.cell))
        self.cell_start, self.cell_items = _bin_segments(self.segments, self.x0, self.y0, self.cell, self.nx, self.ny)
        self._angles = spec.angles.astype(np.float64)

    def scan(self, origins: np.ndarray, yaws: np.ndarray, disks: np.ndarray | None = None) -> np.ndarray:
        """(N, n_beams) float64 ranges for robots at `origins` (N, 2) facing `yaws` (N,)."""
        origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 2)
        yaws = np.ascontiguousarray(yaws, dtype=np.float64).reshape(-1)
        disks = np.zeros((0, 3)) if disks is None else np.ascontiguousarray(disks, dtype=np.float64).reshape(-1, 3)
        out = np.empty((len(origins), len(self._angles)))
        _cast_grid(origins, yaws, self._angles, self.segments, self.cell_start, self.cell_items,
                   self.x0, self.y0, self.cell, self.nx, self.ny, self.spec.range_max, disks, out)
        return out

    def min_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance from each point to the nearest segment within one grid cell
        (inf when none is that close): enough to judge a robot disk's collision."""
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.empty(len(points))
        _nearest_in_neighbourhood(points, self.segments, self.cell_start, self.cell_items,
                                  self.x0, self.y0, self.cell, self.nx, self.ny, out)
        return out


def _bin_segments(seg: np.ndarray, x0: float, y0: float, cell: float, nx: int, ny: int):
    """CSR lists of the segments that touch each grid cell (conservatively: every cell whose
    centre lies within half a cell diagonal of the segment)."""
    owners: list[np.ndarray] = []
    cells: list[np.ndarray] = []
    half_diag = cell * np.sqrt(0.5) + 1e-9
    for k, (ax, ay, bx, by) in enumerate(seg):
        i0 = max(int(np.floor((min(ax, bx) - x0) / cell)) - 1, 0)
        i1 = min(int(np.floor((max(ax, bx) - x0) / cell)) + 1, nx - 1)
        j0 = max(int(np.floor((min(ay, by) - y0) / cell)) - 1, 0)
        j1 = min(int(np.floor((max(ay, by) - y0) / cell)) + 1, ny - 1)
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        cx, cy = x0 + (ii.ravel() + 0.5) * cell, y0 + (jj.ravel() + 0.5) * cell
        dist = _point_segment_distance(cx, cy, ax, ay, bx, by)
        keep = dist <= half_diag
        cells.append((ii.ravel() * ny + jj.ravel())[keep])
        owners.append(np.full(int(keep.sum()), k, dtype=np.int64))
    if cells:
        flat_cells = np.concatenate(cells)
        flat_owner = np.concatenate(owners)
    else:
        flat_cells = np.zeros(0, np.int64)
        flat_owner = np.zeros(0, np.int64)
    order = np.argsort(flat_cells, kind="stable")
    counts = np.bincount(flat_cells, minlength=nx * ny)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return start, flat_owner[order].astype(np.int64)


def _point_segment_distance(px, py, ax, ay, bx, by):
    ex, ey = bx - ax, by - ay
    ll = ex * ex + ey * ey
    t = np.clip(((px - ax) * ex + (py - ay) * ey) / ll, 0.0, 1.0) if ll > 0 else 0.0
    return np.hypot(px - (ax + t * ex), py - (ay + t * ey))


@njit(cache=True, inline="always")
def _ray_disk(px, py, dx, dy, cx, cy, r, tmax):
    fx, fy = cx - px, cy - py
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    if c <= 0.0:
        return 0.0
    disc = b * b - c
    if disc < 0.0 or b < 0.0:
        return tmax
    t = b - np.sqrt(disc)
    return t if t < tmax else tmax


@njit(cache=True, inline="always")
def _ray_segment(px, py, dx, dy, ax, ay, bx, by):
    ex, ey = bx - ax, by - ay
    denom = dx * ey - dy * ex
    if abs(denom) <= _PARALLEL_EPS:
        return np.inf
    apx, apy = ax - px, ay - py
    t = (apx * ey - apy * ex) / denom
    u = (apx * dy - apy * dx) / denom
    if t >= 0.0 and u >= 0.0 and u <= 1.0:
        return t
    return np.inf


def _cast_grid_py(origins, yaws, angles, seg, cell_start, cell_items, x0, y0, cell, nx, ny, tmax, disks, out):
    n_rays = origins.shape[0] * angles.shape[0]
    n_beams = angles.shape[0]
    for k in prange(n_rays):
        n = k // n_beams
        b = k - n * n_beams
        px, py = origins[n, 0], origins[n, 1]
        theta = yaws[n] + angles[b]
        dx, dy = np.cos(theta), np.sin(theta)
        best = tmax
        for q in range(disks.shape[0]):
            t = _ray_disk(px, py, dx, dy, disks[q, 0], disks[q, 1], disks[q, 2], tmax)
            if t < best:
                best = t
        gx, gy = (px - x0) / cell, (py - y0) / cell
        ix, iy = int(np.floor(gx)), int(np.floor(gy))
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
            for s in range(seg.shape[0]):  # outside the grid: test everything
                t = _ray_segment(px, py, dx, dy, seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3])
                if t < best:
                    best = t
            out[n, b] = best
            continue
        step_x = 1 if dx > 0 else -1
        step_y = 1 if dy > 0 else -1
        t_max_x = ((ix + (1 if dx > 0 else 0)) - gx) * cell / dx if dx != 0.0 else np.inf
        t_max_y = ((iy + (1 if dy > 0 else 0)) - gy) * cell / dy if dy != 0.0 else np.inf
        t_delta_x = cell / abs(dx) if dx != 0.0 else np.inf
        t_delta_y = cell / abs(dy) if dy != 0.0 else np.inf
        while True:
            c = ix * ny + iy
            for q in range(cell_start[c], cell_start[c + 1]):
                s = cell_items[q]
                t = _ray_segment(px, py, dx, dy, seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3])
                if t < best:
                    best = t
            t_exit = min(t_max_x, t_max_y)
            if best <= t_exit or t_exit >= tmax:
                break
            if t_max_x < t_max_y:
                ix += step_x
                t_max_x += t_delta_x
            else:
                iy += step_y
                t_max_y += t_delta_y
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                break
        out[n, b] = best


def _nearest_in_neighbourhood_py(points, seg, cell_start, cell_items, x0, y0, cell, nx, ny, out):
    for n in prange(points.shape[0]):
        px, py = points[n, 0], points[n, 1]
        ix, iy = int(np.floor((px - x0) / cell)), int(np.floor((py - y0) / cell))
        best = np.inf
        for i in range(max(ix - 1, 0), min(ix + 2, nx)):
            for j in range(max(iy - 1, 0), min(iy + 2, ny)):
                c = i * ny + j
                for q in range(cell_start[c], cell_start[c + 1]):
                    s = cell_items[q]
                    ax, ay, bx, by = seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3]
                    ex, ey = bx - ax, by - ay
                    ll = ex * ex + ey * ey
                    t = 0.0
                    if ll > 0.0:
                        t = ((px - ax) * ex + (py - ay) * ey) / ll
                        t = min(max(t, 0.0), 1.0)
                    d = np.hypot(px - (ax + t * ex), py - (ay + t * ey))
                    if d < best:
                        best = d
        out[n] = best


# Each kernel in two builds: threads pay off for big batches, but for a few robots (a
# mission batch, one Gym env) the thread pool's start-up dominates, by 50x on a busy
# 2-core machine; prange runs as a plain loop in the serial build.
PARALLEL_MIN_RAYS = 8192
PARALLEL_MIN_POINTS = PARALLEL_MIN_RAYS // 36  # a nearest-segment query costs about a scan's worth of rays


def _build(py_func, parallel: bool):
    """A cached njit build of a copy of `py_func` under its own name. numba's on-disk cache
    keys an entry by the function's name, signature and bytecode, not by `parallel`, so two
    builds of one function would share an entry and one could load the other's machine
    code. With such shared entries (left from an earlier session) small batches ran with
    torch reset to 2 threads: 1.4 ms per 25-robot query instead of 4 us."""
    twin = types.FunctionType(py_func.__code__, py_func.__globals__, py_func.__name__, py_func.__defaults__,
                              py_func.__closure__)
    twin.__qualname__ = f"{py_func.__qualname__}_{'parallel' if parallel else 'serial'}"
    return njit(cache=True, parallel=parallel)(twin)


_cast_grid_parallel = _build(_cast_grid_py, parallel=True)
_cast_grid_serial = _build(_cast_grid_py, parallel=False)
_nearest_parallel = _build(_nearest_in_neighbourhood_py, parallel=True)
_nearest_serial = _build(_nearest_in_neighbourhood_py, parallel=False)


def _cast_grid(origins, yaws, angles, *rest):
    kernel = _cast_grid_parallel if len(origins) * len(angles) >= PARALLEL_MIN_RAYS else _cast_grid_serial
    kernel(origins, yaws, angles, *rest)


def _nearest_in_neighbourhood(points, *rest):
    kernel = _nearest_parallel if len(points) >= PARALLEL_MIN_POINTS else _nearest_serial
    kernel(points, *rest)
