"""sensor_msgs/LaserScan -> ScanSpec scan (issue 7, part 2).

A LaserScan has its own beams (`angle_min + k * angle_increment`, k < len(ranges); the
increment may be negative for scanners that turn clockwise), range limits and field of
view, often less than 360 degrees. The field of view is taken from the readings
themselves, not from `angle_max`, which drivers disagree on by one increment. Resampling onto the ScanSpec:

1. Each source reading is read as REP-117 says: +inf is "no return within range_max",
   -inf is "too close to measure", NaN is "invalid". Finite readings above range_max are
   read as no return (+inf) -- pointcloud_to_laserscan with use_inf off and many drivers
   mark "no return" so -- and finite readings below range_min as invalid (drivers put
   error codes there). -inf becomes 0 m: something is closer than the sensor can tell.
2. Source beam k covers the sector `a_k +- |angle_increment| / 2`; ScanSpec beam j covers
   `theta_j +- pi / n_beams`. Beam j reads the smallest reading of the source beams whose
   sectors overlap its own (by more than 0.1 % of the narrower sector: touching is not
   overlapping, so a 36-beam scanner maps one to one) (the minimum, as pointcloud_to_laserscan keeps per bin), so a
   fine scanner's many beams per bin and a coarse scanner's one beam per several bins are
   the same rule. Invalid readings take no part; a beam whose overlapping readings are
   all invalid is NaN.
3. **Unseen sectors.** A ScanSpec beam that no source beam overlaps (behind a 270-degree
   scanner, say) is NaN, marked unseen in the returned mask: `ScanSpec.sanitize` then
   fills it with `ScanSpec.invalid_fill` (range_max when unset, i.e. "nothing seen
   there"). A consumer that must tell unseen from open space uses the mask.

4. **Mount.** The readings are in the scanner's frame; `LaserScanGeometry.mounted(yaw,
   flip)` turns them into the body frame (x forward, y left): body angle = yaw + flip *
   sensor angle, flip -1 for a scanner mounted upside down (`semnav.io.mount.Mount.planar`).
5. **Fragments of one turn** (safety scanners and some drivers publish a turn as several
   messages, each a sector): `TurnAssembler` joins consecutive messages whose sectors do
   not overlap into one scan, stamped with its first fragment's stamp (a LaserScan's stamp
   is that of its first reading). A message whose sector overlaps the turn so far, or
   stamped more than `window` s after its first fragment, starts the next turn. The joined
   scan equals the one a single message of the whole turn gives (the minimum per beam is
   taken over all of them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semnav.errors import SemnavError
from semnav.sensors.scan import ScanSpec


@dataclass(frozen=True)
class LaserScanGeometry:
    """The beam layout and range limits of a sensor_msgs/LaserScan."""

    angle_min: float  # rad, angle of the first reading, CCW from the scan frame's x axis
    angle_increment: float  # rad between readings (negative: clockwise scanner)
    n_readings: int  # len(ranges)
    range_min: float  # m, closest valid reading
    range_max: float  # m, farthest valid reading

    def __post_init__(self) -> None:
        if self.n_readings < 1:
            raise SemnavError("LaserScan has no readings")
        if not (math.isfinite(self.angle_min) and math.isfinite(self.angle_increment)) or self.angle_increment == 0:
            raise SemnavError(f"LaserScan has angle_min {self.angle_min}, angle_increment {self.angle_increment}: "
                              f"need finite values and a non-zero increment")
        if not (0 <= self.range_min < self.range_max) or not math.isfinite(self.range_max):
            raise SemnavError(f"LaserScan has range_min {self.range_min}, range_max {self.range_max}: "
                              f"need 0 <= range_min < range_max < inf")

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + np.arange(self.n_readings) * self.angle_increment

    @classmethod
    def of_message(cls, msg) -> "LaserScanGeometry":
        """From a deserialised sensor_msgs/LaserScan (anything with its field names)."""
        return cls(float(msg.angle_min), float(msg.angle_increment), len(msg.ranges),
                   float(msg.range_min), float(msg.range_max))

    def mounted(self, yaw: float = 0.0, flip: float = 1.0) -> "LaserScanGeometry":
        """The same readings in the body frame of a scanner turned `yaw` rad, upside down
        when `flip` is -1: reading k lies at yaw + flip * (angle_min + k * angle_increment)."""
        if yaw == 0.0 and flip == 1.0:
            return self
        return LaserScanGeometry(yaw + flip * self.angle_min, flip * self.angle_increment, self.n_readings,
                                 self.range_min, self.range_max)

    def closest(self, range_min: float) -> "LaserScanGeometry":
        """The geometry with range_min raised to at least `range_min` m (the ingest's and the
        node's `range_min`, honoured as the point cloud path honours it)."""
        if range_min <= self.range_min:
            return self
        if range_min >= self.range_max:
            raise SemnavError(f"range_min {range_min} m is not below the LaserScan's range_max {self.range_max} m")
        return LaserScanGeometry(self.angle_min, self.angle_increment, self.n_readings, range_min, self.range_max)

    @property
    def sector(self) -> tuple[float, float]:
        """(start rad in [0, 2 pi), width rad) of the circle the readings cover, each reading
        `|angle_increment|` wide (at most the whole circle)."""
        inc = abs(self.angle_increment)
        last = self.angle_min + (self.n_readings - 1) * self.angle_increment
        start = min(self.angle_min, last) - inc / 2
        return start % (2 * math.pi), min(self.n_readings * inc, 2 * math.pi)


def overlap_margin(geom: LaserScanGeometry, spec: ScanSpec) -> float:
    """rad of overlap two sectors need to count as overlapping: 0.1 % of the narrower one,
    so sectors that merely touch do not, even though LaserScan angles are float32 and a
    36-beam scanner's edges land a few 1e-7 rad off the ScanSpec's."""
    return 1e-3 * min(abs(geom.angle_increment), 2 * math.pi / spec.n_beams)


def overlap_matrix(geom: LaserScanGeometry, spec: ScanSpec) -> np.ndarray:
    """(n_beams, n_readings) bool: does source reading k's sector overlap ScanSpec beam j's?"""
    diff = geom.angles[None, :] - spec.angles[:, None]
    diff = (diff + math.pi) % (2 * math.pi) - math.pi
    reach = (abs(geom.angle_increment) + 2 * math.pi / spec.n_beams) / 2
    return np.abs(diff) < reach - overlap_margin(geom, spec)


def rep117_values(ranges: np.ndarray, geom: LaserScanGeometry) -> np.ndarray:
    """Readings as distances for the minimum: +inf no return, 0 too close, NaN invalid."""
    r = np.asarray(ranges, dtype=np.float64)
    out = np.where(np.isneginf(r), 0.0, r)
    finite = np.isfinite(out) & ~np.isneginf(r)
    out = np.where(finite & (out > geom.range_max), np.inf, out)
    return np.where(finite & (out < geom.range_min), np.nan, out)


def laserscan_to_ranges(ranges: np.ndarray, geom: LaserScanGeometry, spec: ScanSpec,
                        overlap: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Raw ScanSpec-beam ranges (..., n_beams) (REP-117 values, NaN where invalid or
    unseen) and the seen mask (n_beams,) of readings `ranges` (..., n_readings)."""
    r = np.asarray(ranges, dtype=np.float64)
    if r.shape[-1] != geom.n_readings:
        raise SemnavError(f"LaserScan has {r.shape[-1]} ranges; its geometry says {geom.n_readings}")
    ov = overlap_matrix(geom, spec) if overlap is None else overlap
    v = rep117_values(r, geom)
    valid = ~np.isnan(v)
    v = np.where(valid, v, np.inf)[..., None, :]
    best = np.min(np.where(ov, v, np.inf), axis=-1)
    any_valid = np.any(ov & valid[..., None, :], axis=-1)
    return np.where(any_valid, best, np.nan), ov.any(axis=1)


def laserscan_to_scan(ranges: np.ndarray, geom: LaserScanGeometry, spec: ScanSpec,
                      overlap: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """ScanSpec scan (..., n_beams) float32 in [0, range_max] and the seen mask (n_beams,)."""
    raw, seen = laserscan_to_ranges(ranges, geom, spec, overlap)
    return spec.sanitize(raw).astype(np.float32), seen


def reference_laserscan_to_ranges(ranges: list[float], geom: LaserScanGeometry, spec: ScanSpec) -> list[float]:
    """Plain loop over target beams and readings, for the tests."""
    out = []
    half_target = math.pi / spec.n_beams
    margin = overlap_margin(geom, spec)
    for theta in spec.angles.tolist():
        best, any_valid = math.inf, False
        for k, raw in enumerate(ranges):
            a = geom.angle_min + k * geom.angle_increment
            d = abs((a - theta + math.pi) % (2 * math.pi) - math.pi)
            if d >= abs(geom.angle_increment) / 2 + half_target - margin:
                continue
            if math.isnan(raw):
                continue
            if raw == -math.inf:
                value = 0.0
            elif raw == math.inf or raw > geom.range_max:
                value = math.inf
            elif raw < geom.range_min:
                continue
            else:
                value = raw
            any_valid = True
            best = min(best, value)
        out.append(best if any_valid else math.nan)
    return out


def sectors_overlap(a: tuple[float, float], b: tuple[float, float], margin: float) -> bool:
    """Do circle sectors a and b, each (start rad, width rad), overlap by more than `margin` rad?"""
    d = (b[0] - a[0]) % (2 * math.pi)
    return d < a[1] - margin or (2 * math.pi - d) < b[1] - margin


# s: a turn's fragments are stamped within this of its first one (a turn takes at most
# 0.25 s on scanners at 4 Hz and faster; safety scanners turn at 25-40 Hz).
FRAGMENT_WINDOW = 0.25
# A fragment may share this many readings with the last one (drivers that repeat the boundary
# reading) and still count as the turn's next fragment, not the next turn's first.
SHARED_READINGS = 1.5


@dataclass
class Turn:
    """One assembled scan: REP-117 ranges (n_beams,) (NaN invalid or unseen), the seen mask,
    the first fragment's stamp (s) and the number of messages joined."""

    stamp: float
    ranges: np.ndarray
    seen: np.ndarray
    fragments: int
    sectors: list


class TurnAssembler:
    """Consecutive LaserScan messages -> scans, joining the fragments of one turn (point 5
    of the module docstring). `add(stamp, ranges, geom)` returns the turns it completed
    (a list, usually empty or one); `finish()` the last one. `window` 0 makes every message
    its own scan. Geometries must already be in the body frame (`LaserScanGeometry.mounted`)."""

    def __init__(self, spec: ScanSpec, window: float) -> None:
        if not (math.isfinite(window) and window >= 0):
            raise SemnavError(f"fragment window must be >= 0 s, got {window}")
        self.spec, self.window = spec, window
        self.turn: Turn | None = None
        self._overlaps: dict[LaserScanGeometry, np.ndarray] = {}

    def overlap(self, geom: LaserScanGeometry) -> np.ndarray:
        if geom not in self._overlaps:
            self._overlaps[geom] = overlap_matrix(geom, self.spec)
        return self._overlaps[geom]

    def _joins(self, stamp: float, geom: LaserScanGeometry) -> bool:
        turn = self.turn
        if turn is None or self.window == 0 or not 0 <= stamp - turn.stamp <= self.window:
            return False
        covered = sum(w for _, w, _ in turn.sectors)
        if covered >= 2 * math.pi - 1e-9:
            return False
        sector = geom.sector
        return not any(sectors_overlap(s, sector, SHARED_READINGS * min(inc, abs(geom.angle_increment)))
                       for *s, inc in turn.sectors)

    def add(self, stamp: float, ranges: np.ndarray, geom: LaserScanGeometry) -> list[Turn]:
        raw, seen = laserscan_to_ranges(ranges, geom, self.spec, self.overlap(geom))
        done = []
        if self._joins(stamp, geom):
            t = self.turn
            t.ranges = np.fmin(t.ranges, raw)  # NaN (invalid here) yields to the other's reading
            t.seen = t.seen | seen
            t.fragments += 1
            t.sectors.append((*geom.sector, abs(geom.angle_increment)))
        else:
            if self.turn is not None:
                done.append(self.turn)
            self.turn = Turn(stamp, raw, seen, 1, [(*geom.sector, abs(geom.angle_increment))])
        return done

    def finish(self) -> list[Turn]:
        done = [self.turn] if self.turn is not None else []
        self.turn = None
        return done
