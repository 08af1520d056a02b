"""Build semnav's real 2D LiDAR evaluation set (issue 16, point 4) from CARMEN logs.

    python scripts/label_real2d.py            # rewrites src/semnav/data/real2d/*.npz

Input: the SLAM-corrected CARMEN logs in src/semnav/data/real2d/raw/ (from
github.com/acschaefer/ple, commit cfcb5a7, data/carmen/; originally from the Radish
repository; see that folder's README.md for provenance and licence). Every FLASER/RLASER
line is a 180-degree SICK scan with its corrected pose.

Per recording this writes <name>.npz with
    scans      (N, 36) float32  REP-117 ranges on the ScanSpec (NaN: a beam the 180-degree
                                scanner does not cover, or no valid reading), the
                                conversion `semnav ingest` uses (semnav.io.laserscan)
    seen       (36,) bool       the beams the scanner covers
    behaviour  (N,) int8        vocabulary id, -1 where the rules below give no label
    pose       (N, 3) float32   corrected x, y, yaw of the scanner
    manifest   JSON string      source, licence, rules and thresholds, label counts

Labels come from the place, not from the scan being labelled: all scans of the recording
are merged into an occupancy grid at their corrected poses, and a 360-degree, 36-beam scan
is ray-cast in that grid at each pose (so the rear half, which the scanner never sees, is
known from the map). The vocabulary is outdoor; these are buildings, so each label is the
indoor place with the same geometry, by these rules (first match wins):

    open_space          >= 60 % of the map beams reach 5 m and both sides are clear past 3 m
                        (a hall or large room)
    in_intersection     >= 3 open arms: runs of >= 2 adjacent map beams reaching 6 m (a
                        corridor junction)
    road                walls within 2.5 m on both sides, at most 2 arms (a corridor)
    along_building      a wall within 2.5 m on one side, the other clear past 4 m
    enter_intersection  road or along_building within 3 m of travel before an
                        in_intersection scan (overrides the label above)
    exit_intersection   the same within 3 m of travel after one
    (no label)          anything else; there are no bridges, building corners or outdoor
                        building passes here, so approach/on/exit_bridge, around_building
                        and past_building never occur

This is a geometric labelling of indoor places with an outdoor vocabulary: corridors are
2-3 m wide where the simulator's roads are 6-10 m, so the set measures how the model
transfers, not how well the rules name the place.
"""

from __future__ import annotations

import gzip
import json
import sys
from pathlib import Path

import numpy as np

from semnav.io.laserscan import LaserScanGeometry, laserscan_to_ranges
from semnav.sensors.scan import ScanSpec
from semnav.vocabulary import BEHAVIOURS

ROOT = Path(__file__).resolve().parents[1] / "src" / "semnav" / "data" / "real2d"
RECORDINGS = {  # name: (file, description)
    "intel": ("intel-corrected.log.gz", "Intel Research Lab, Seattle: rooms around a corridor loop"),
    "aces": ("aces-corrected.log.gz", "University of Texas at Austin, ACES building: long corridors"),
    "csail": ("csail-corrected.log.gz", "MIT CSAIL building: corridors and open areas"),
    "fhw": ("fhw-corrected.log.gz", "FHW museum: halls and exhibits"),
}
NO_RETURN = 49.0  # m; SICK logs write 50 / 81.8 m for "no return"
GRID = 0.1  # m, occupancy cell
WALL = 2.5  # m, side clearance that counts as a wall beside the robot
CLEAR = 4.0  # m, side clearance that counts as open
ARM = 6.0  # m, reach of a map beam that counts as an open arm
OPEN_REACH, OPEN_SHARE, OPEN_SIDE = 5.0, 0.6, 3.0
APPROACH = 3.0  # m of travel before / after a junction labelled enter / exit


def read_carmen(path: Path) -> tuple[list[np.ndarray], np.ndarray]:
    """(ranges per scan, (N, 3) corrected laser poses) of a CARMEN log's FLASER/RLASER lines."""
    scans, poses = [], []
    with gzip.open(path, "rt", errors="replace") as f:
        for line in f:
            parts = line.split()
            if not parts or parts[0] not in ("FLASER", "RLASER"):
                continue
            n = int(parts[1])
            scans.append(np.array(parts[2:2 + n], dtype=float))
            poses.append(np.array(parts[2 + n:5 + n], dtype=float))
    return scans, np.array(poses)


def geometry(n: int) -> LaserScanGeometry:
    """CARMEN's 180-degree SICK convention: from -90 deg; n odd spans both ends, n even
    starts at -90 and steps 180 / n."""
    inc = np.pi / (n - 1) if n % 2 else np.pi / n
    return LaserScanGeometry(-np.pi / 2, inc, n, 0.0, 80.0)


def occupancy(scans: list[np.ndarray], poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Occupied cells (bool grid, dilated by one cell) and the grid origin."""
    pts = []
    for r, (x, y, th) in zip(scans, poses):
        a = geometry(len(r)).angles + th
        ok = r < NO_RETURN
        pts.append(np.column_stack([x + r[ok] * np.cos(a[ok]), y + r[ok] * np.sin(a[ok])]))
    pts = np.concatenate(pts)
    origin = pts.min(axis=0) - 20.0
    ij = np.floor((pts - origin) / GRID).astype(int)
    shape = ij.max(axis=0) + int(40 / GRID)
    grid = np.zeros(shape, dtype=bool)
    grid[ij[:, 0], ij[:, 1]] = True
    dil = grid.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            dil |= np.roll(np.roll(grid, di, 0), dj, 1)
    return dil, origin


def map_scans(grid: np.ndarray, origin: np.ndarray, poses: np.ndarray, spec: ScanSpec) -> np.ndarray:
    """(N, n_beams) ranges ray-marched in the grid (0.05 m steps, range_max when clear)."""
    steps = np.arange(0.3, spec.range_max, 0.05)
    out = np.empty((len(poses), spec.n_beams))
    for k, (x, y, th) in enumerate(poses):
        a = th + spec.angles
        px = x + np.cos(a)[:, None] * steps[None, :]
        py = y + np.sin(a)[:, None] * steps[None, :]
        i = np.clip(((px - origin[0]) / GRID).astype(int), 0, grid.shape[0] - 1)
        j = np.clip(((py - origin[1]) / GRID).astype(int), 0, grid.shape[1] - 1)
        hit = grid[i, j]
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
        out[k] = np.where(first >= 0, steps[np.maximum(first, 0)], spec.range_max)
    return out


def arms(r: np.ndarray) -> int:
    """Runs of >= 2 adjacent beams (round the circle) that reach ARM."""
    open_ = r >= ARM
    if open_.all():
        return 1
    if not open_.any():
        return 0
    k = int(np.argmin(open_))  # start at a closed beam so no run wraps
    o = np.roll(open_, -k)
    runs, n = 0, 0
    for v in list(o) + [False]:
        if v:
            n += 1
        else:
            runs += n >= 2
            n = 0
    return runs


def labels(m: np.ndarray, poses: np.ndarray, spec: ScanSpec) -> np.ndarray:
    ids = {b: i for i, b in enumerate(BEHAVIOURS)}
    a = spec.angles
    left_b = (a >= np.radians(45)) & (a <= np.radians(135))
    right_b = (a >= np.radians(225)) & (a <= np.radians(315))
    lat = m * np.abs(np.sin(a))[None, :]
    left, right = lat[:, left_b].min(axis=1), lat[:, right_b].min(axis=1)
    n_arms = np.array([arms(r) for r in m])
    out = np.full(len(m), -1, dtype=np.int64)
    open_space = (np.mean(m >= OPEN_REACH, axis=1) >= OPEN_SHARE) & (left > OPEN_SIDE) & (right > OPEN_SIDE)
    junction = ~open_space & (n_arms >= 3)
    corridor = ~open_space & ~junction & (left <= WALL) & (right <= WALL)
    wall = ~open_space & ~junction & ~corridor & (np.minimum(left, right) <= WALL) & (np.maximum(left, right) > CLEAR)
    out[open_space], out[junction] = ids["open_space"], ids["in_intersection"]
    out[corridor], out[wall] = ids["road"], ids["along_building"]
    travel = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    jt = travel[junction]
    if len(jt):
        for k in np.flatnonzero(corridor | wall):
            ahead = jt[jt >= travel[k]]
            behind = jt[jt <= travel[k]]
            if len(ahead) and ahead.min() - travel[k] <= APPROACH:
                out[k] = ids["enter_intersection"]
            elif len(behind) and travel[k] - behind.max() <= APPROACH:
                out[k] = ids["exit_intersection"]
    return out


def build(name: str, spec: ScanSpec = ScanSpec()) -> dict:
    file, description = RECORDINGS[name]
    raw, poses = read_carmen(ROOT / "raw" / file)
    geom = geometry(len(raw[0]))
    r = np.stack([x for x in raw if len(x) == geom.n_readings])
    poses = np.stack([p for x, p in zip(raw, poses) if len(x) == geom.n_readings])
    r = np.where(r >= NO_RETURN, np.inf, r)  # no return
    scans, seen = laserscan_to_ranges(r, geom, spec)
    scans = np.where(np.isfinite(scans) & (scans > spec.range_max), np.inf, scans)  # nothing within range_max
    grid, origin = occupancy(raw, np.array([p for p in poses]))
    behaviour = labels(map_scans(grid, origin, poses, spec), poses, spec)
    counts = {BEHAVIOURS[i]: int(np.sum(behaviour == i)) for i in range(len(BEHAVIOURS)) if np.any(behaviour == i)}
    manifest = {"format": "semnav-real2d/1", "name": name, "description": description,
                "source": f"github.com/acschaefer/ple@cfcb5a7f12a793b616357381a688cfcc26eed347 data/carmen/{file}",
                "origin": "Radish robotics data set repository (radish.sourceforge.net), SLAM-corrected poses",
                "licence": "GPL-3.0 as distributed in acschaefer/ple (raw/LICENSE-GPL-3.0); see README.md",
                "sensor": f"SICK, 180 deg, {geom.n_readings} readings", "scan_spec": spec.to_dict(),
                "labelling": {"script": "scripts/label_real2d.py", "grid_m": GRID, "wall_m": WALL, "clear_m": CLEAR,
                              "arm_m": ARM, "open_space": [OPEN_REACH, OPEN_SHARE, OPEN_SIDE],
                              "approach_m": APPROACH},
                "scans": int(len(scans)), "labelled": int(np.sum(behaviour >= 0)), "counts": counts}
    np.savez_compressed(ROOT / f"{name}.npz", scans=scans.astype(np.float32), seen=seen,
                        behaviour=behaviour.astype(np.int8), pose=poses.astype(np.float32),
                        manifest=np.array(json.dumps(manifest)))
    return manifest


if __name__ == "__main__":
    for name in sys.argv[1:] or RECORDINGS:
        m = build(name)
        print(f"{name}: {m['scans']} scans, {m['labelled']} labelled: {m['counts']}")
