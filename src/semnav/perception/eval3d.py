"""`semnav perception eval3d`: the 2D-trained perception classifier on scans made from 3D
LiDAR clouds, against ground-truth labels, beside the 2D figure on the same poses (issue
15, point 4; paper IV-B and IV-D).

For each held-out set (a town and its seeds, by default those of `semnav perception eval`:
suburban 100 and 101, urban 0 and 1, rural 0 and 1), the 2D data collector drives its
robots as `perception eval` does (same drive seeds) and every `every`-th step's poses are
kept, with their 2D scans and ground-truth behaviours. At each pose a car stands in the 3D
scene of the same world (chassis on the ground, LiDAR at its mount) and each LiDAR pattern
captures one frame; each cloud becomes a scan in each of four ways (VARIANTS), from the
same points: the height band above the ground under each point (`semnav.sensors.cloud`) or
fixed in the sensor frame (issue 8's), and each beam the nearest return within 2 deg of its
direction (`LidarConfig.beam_width`) or over its whole 10 deg bin (issue 8's). `ground_beam`
is the simulator's default now, `sensor_bin` what it was. Reported per set: macro recall of
2D and of each 3D variant, the 3D - 2D gap, and the share of beams whose range was set by a
ground, deck or water return (the surfaces the band must drop).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
from tqdm import tqdm

from semnav.errors import ConfigError
from semnav.perception.evaluate import DEFAULT_SETS, HeldOutSet, confusion, metrics
from semnav.sim.car import CarState
from semnav.sim.collect import collect
from semnav.sim3d.lidar import PATTERNS, LidarConfig, capture_many, cloud_to_scan
from semnav.sim3d.scene import FACE_KIND_ID, build_scene
from semnav.sim3d.sim import Sim3D, Sim3DConfig
from semnav.world.towns import make_town

SURFACE_KINDS = np.array([FACE_KIND_ID[k] for k in ("ground", "deck", "water")])
# name -> LidarConfig fields: band above the ground under each point or in the sensor frame;
# beam = nearest return within the beam's window, bin = over its whole bin.
VARIANTS: dict[str, dict] = {
    "ground_beam": {"ground_relative": True},  # the default now (issue 15)
    "sensor_beam": {"ground_relative": False},
    "ground_bin": {"ground_relative": True, "beam_width": None},
    "sensor_bin": {"ground_relative": False, "beam_width": None},  # issue 8's conversion
}


@dataclass(frozen=True)
class Perception3DConfig:
    """What `evaluate_3d` measures."""

    sets: tuple[HeldOutSet, ...] = DEFAULT_SETS  # held-out towns and seeds (perception eval's)
    robots: int = 32  # robots driven per seed
    steps: int = 500  # steps per robot (10 Hz)
    every: int = 5  # keep the poses of every `every`-th step (0.5 s apart)
    collect_seed: int = 7  # drive seed, as `perception eval` (seed + 1000 x town seed)
    patterns: tuple[str, ...] = PATTERNS  # LiDAR patterns, each with its preset mounting
    batch: int = 64  # poses cast per Embree call
    lidar_seed: int = 0  # range noise seed

    def __post_init__(self) -> None:
        if self.robots < 1 or self.steps < 1 or self.every < 1 or self.batch < 1:
            raise ConfigError("Perception3DConfig needs robots, steps, every and batch >= 1")
        for p in self.patterns:
            if p not in PATTERNS:
                raise ConfigError(f"unknown LiDAR pattern {p!r}; expected one of {', '.join(PATTERNS)}")

    def to_dict(self) -> dict:
        return {**asdict(self), "sets": [asdict(s) for s in self.sets]}


@dataclass
class PoseSet:
    """Poses (N, 3: x, y, yaw) of one world with their 2D scans (N, n_beams) and labels (N,)."""

    poses: np.ndarray
    scans2d: np.ndarray
    behaviour: np.ndarray
    step: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def drive_poses(world, robots: int, steps: int, seed: int, every: int, spec, progress: bool = False) -> PoseSet:
    """The 2D collector's drive (`semnav.sim.collect.collect`), every `every`-th step kept."""
    d = collect(world, robots, steps, seed=seed, spec=spec, progress=progress)
    keep = d["step"] % every == 0
    return PoseSet(d["pose"][keep].astype(np.float64), d["scans"][keep], d["behaviour"][keep].astype(np.int64),
                   d["step"][keep].astype(np.int64))


def scans_3d(sim: Sim3D, poses: PoseSet, batch: int = 64, progress: bool = False,
             desc: str = "3D scans") -> dict[str, np.ndarray]:
    """For every pose, one LiDAR frame from a car standing there, turned into a scan in each
    way of VARIANTS. Returns {variant: (N, n_beams) scans, "surface_beams": {variant: (N,) int}}:
    per scan the number of beams set by a ground, deck or water return. The frame counter
    of each capture is the drive step (mid360's pattern moves on)."""
    spec, lidar = sim.cfg.spec, sim.cfg.lidar
    conversions = {v: replace(lidar, **f) for v, f in VARIANTS.items()}
    n = len(poses.poses)
    out = {v: np.zeros((n, spec.n_beams), np.float32) for v in VARIANTS}
    surface = {v: np.zeros(n, np.int64) for v in VARIANTS}
    cars = [sim.fork(seed=k) for k in range(batch)]
    for start in tqdm(range(0, n, batch), desc=desc, disable=not progress, unit="batch"):
        chunk = range(start, min(n, start + batch))
        sims = cars[:len(chunk)]
        for s, i in zip(sims, chunk):
            x, y, yaw = poses.poses[i]
            s.state = CarState(float(x), float(y), float(yaw))
            s.lidar.frame = int(poses.step[i]) if len(poses.step) else 0
        frames = [s.sensor_pose() for s in sims]
        clouds = capture_many([s.lidar for s in sims], [p for p, _ in frames], [r for _, r in frames])
        for i, cloud in zip(chunk, clouds):
            for b, conv in conversions.items():
                out[b][i], winner = cloud_to_scan(cloud, spec, conv, return_index=True)
                hit = winner >= 0
                surface[b][i] = int(np.isin(cloud.kinds[winner[hit]], SURFACE_KINDS).sum())
    return {**out, "surface_beams": surface}


def evaluate_3d(clf, cfg: Perception3DConfig = Perception3DConfig(), progress: bool = True) -> dict:
    """Macro recall of `clf` on 2D scans and on 3D-derived scans at the same poses, per set
    and LiDAR pattern (see the module docstring). Returns one JSON-ready dict."""
    spec = clf.spec
    result = {"config": cfg.to_dict(), "model": clf.manifest.get("name", "?"), "sets": {}}
    for s in cfg.sets:
        parts: dict[str, list] = {"truth": [], "2d": []}
        for seed in s.seeds:
            world = make_town(s.town, int(seed))
            poses = drive_poses(world, cfg.robots, cfg.steps, cfg.collect_seed + 1000 * int(seed), cfg.every, spec,
                                progress=progress)
            parts["truth"].append(poses.behaviour)
            parts["2d"].append(poses.scans2d)
            scene = build_scene(world)
            for pattern in cfg.patterns:
                sim = Sim3D(world, Sim3DConfig(lidar=LidarConfig.preset(pattern), spec=spec), seed=cfg.lidar_seed,
                            scene=scene)
                got = scans_3d(sim, poses, cfg.batch, progress, desc=f"{s.town} {seed} {pattern}")
                for b in VARIANTS:
                    parts.setdefault(f"{pattern}/{b}", []).append(got[b])
                    parts.setdefault(f"{pattern}/{b}/surface", []).append(got["surface_beams"][b])
        truth = np.concatenate(parts["truth"])
        m2 = metrics(confusion(truth, clf.predict(np.concatenate(parts["2d"])).behaviour))
        row = {"town": s.town, "seeds": list(s.seeds), "poses": int(len(truth)), "macro_recall_2d": m2["macro_recall"],
               "recall_2d": m2["recall"], "lidar": {}}
        for pattern in cfg.patterns:
            row["lidar"][pattern] = {}
            for b in VARIANTS:
                m3 = metrics(confusion(truth, clf.predict(np.concatenate(parts[f"{pattern}/{b}"])).behaviour))
                surface = np.concatenate(parts[f"{pattern}/{b}/surface"])
                row["lidar"][pattern][b] = {
                    "macro_recall": m3["macro_recall"], "gap_to_2d": m3["macro_recall"] - m2["macro_recall"],
                    "non_adjacent_share": m3["non_adjacent_share"], "recall": m3["recall"],
                    "surface_beam_share": float(surface.sum() / (len(surface) * spec.n_beams)),
                    "scans_with_surface_beams": float(np.mean(surface > 0))}
        result["sets"][s.name] = row
    return result


def summary_table(result: dict) -> list[str]:
    """Markdown rows: set, poses, 2D, then per pattern each variant's macro recall (3D - 2D)
    and the share of beams set by ground, deck or water."""
    patterns = list(result["config"]["patterns"])
    head = ["set", "poses", "2D"] + [f"{p} {v}" for p in patterns for v in VARIANTS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, row in result["sets"].items():
        cells = [name, str(row["poses"]), f"{row['macro_recall_2d']:.3f}"]
        for p in patterns:
            for v in VARIANTS:
                g = row["lidar"][p][v]
                cells.append(f"{g['macro_recall']:.3f} ({g['gap_to_2d']:+.3f}; {100 * g['surface_beam_share']:.1f}%)")
        lines.append("| " + " | ".join(cells) + " |")
    return lines
