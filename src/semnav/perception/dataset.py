"""Scans with ground-truth behaviours, collected in-process from the simulator."""

from __future__ import annotations

import numpy as np

from semnav.perception.config import DataConfig
from semnav.sensors.scan import ScanSpec
from semnav.sensors.sensor_model import SensorModelConfig
from semnav.sim.collect import collect
from semnav.vocabulary import N_BEHAVIOURS
from semnav.world import make_town


def collect_scans(town: str, seeds: tuple[int, ...] | list[int], robots: int, steps: int,
                  collect_seed: int = 0, spec: ScanSpec = ScanSpec(),
                  progress: bool = True, sensor: SensorModelConfig | None = None) -> dict[str, np.ndarray]:
    """Drive `robots` robots for `steps` steps in each seeded `town`; returns scans (N, L)
    float32 metres, behaviour (N,) int64 ids, seed (N,) and the robot index (N,).
    sensor: the sensor model the scans are recorded with (None: the simulator's own)."""
    parts: dict[str, list[np.ndarray]] = {"scans": [], "behaviour": [], "seed": [], "robot": [], "step": []}
    for s in seeds:
        d = collect(make_town(town, int(s)), robots, steps, seed=collect_seed + 1000 * int(s), spec=spec,
                    progress=progress, sensor=sensor)
        parts["scans"].append(d["scans"].astype(np.float32))
        parts["behaviour"].append(d["behaviour"].astype(np.int64))
        parts["seed"].append(np.full(len(d["scans"]), int(s), dtype=np.int64))
        parts["robot"].append(d["robot"].astype(np.int64))
        parts["step"].append(d["step"].astype(np.int64))
    return {k: np.concatenate(v) for k, v in parts.items()}


def training_scans(cfg: DataConfig, spec: ScanSpec = ScanSpec(), progress: bool = True) -> dict[str, np.ndarray]:
    """Every training town driven at every seed, concatenated in the order of cfg.towns."""
    sensor = SensorModelConfig() if cfg.sensor_model else None
    parts = [collect_scans(t, cfg.seeds, cfg.robots, cfg.steps, cfg.collect_seed, spec, progress, sensor)
             for t in cfg.towns]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def normalise(scans: np.ndarray, spec: ScanSpec) -> np.ndarray:
    """REP-117 sanitising, then r / range_max in [0, 1] (what a one-channel network sees:
    an unseen or invalid beam reads range_max)."""
    return (spec.sanitize(scans) / spec.range_max).astype(np.float32)


def normalise_masked(scans: np.ndarray, spec: ScanSpec,
                     valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """What a mask-channel network sees (issue 16): (x, valid), both (..., n_beams)
    float32, x = r / range_max on the beams the scan contract calls valid and 0 elsewhere
    (never free space), valid 1 / 0. `valid` (bool, same shape) masks further beams, e.g.
    those a sensor does not cover."""
    ranges, ok = spec.contract(scans)
    if valid is not None:
        ok = ok & np.asarray(valid, dtype=bool)
    return (np.where(ok, ranges / spec.range_max, 0.0).astype(np.float32), ok.astype(np.float32))


def draw_masks(rng: np.random.Generator, n: int, n_beams: int, full_share: float, fov_min: float,
               dropout_max: float) -> np.ndarray:
    """(n, n_beams) bool training masks (issue 16): a `full_share` of the rows see the whole
    circle, the others a sector of U(fov_min, 360) degrees around a uniform heading; then
    each row loses each beam with its own probability drawn from U(0, dropout_max)."""
    angles = np.arange(n_beams) * (2 * np.pi / n_beams)
    fov = np.radians(rng.uniform(fov_min, 360.0, n))
    fov = np.where(rng.random(n) < full_share, 2 * np.pi, fov)
    heading = rng.uniform(-np.pi, np.pi, n)
    offset = np.abs(np.angle(np.exp(1j * (angles[None, :] - heading[:, None]))))
    mask = offset <= fov[:, None] / 2 + 1e-9
    drop = rng.random((n, n_beams)) < rng.uniform(0.0, dropout_max, n)[:, None]
    return mask & ~drop


def fit_subsample(behaviour: np.ndarray, n: int, balance: bool, seed: int) -> np.ndarray:
    """Indices of the points HDBSCAN is fitted on. Balanced: an equal quota per ground-truth
    behaviour (all of a rarer one), the rest of n drawn at random, so that rare behaviours
    (a bridge exit is ~1% of driving) are dense enough to form clusters."""
    rng = np.random.default_rng(seed)
    if not balance or n >= len(behaviour):
        return np.sort(rng.choice(len(behaviour), min(n, len(behaviour)), replace=False))
    quota = n // N_BEHAVIOURS
    chosen = [rng.choice(idx, min(quota, len(idx)), replace=False)
              for idx in (np.flatnonzero(behaviour == c) for c in range(N_BEHAVIOURS)) if len(idx)]
    picked = np.concatenate(chosen)
    rest = np.setdiff1d(np.arange(len(behaviour)), picked)
    extra = rng.choice(rest, min(n - len(picked), len(rest)), replace=False)
    return np.sort(np.concatenate([picked, extra]))
