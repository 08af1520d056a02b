"""The ScanSpec: the one scan format every part of semnav speaks (DESIGN.md section 3)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from semnav.errors import ConfigError


@dataclass(frozen=True)
class ScanSpec:
    """A planar range scan of `n_beams` beams over the full circle.

    Beam i points at `angle_min + i * 2*pi / n_beams` radians from the robot's forward axis,
    counter-clockwise (REP-103 body frame). Ranges past this boundary are finite metres in
    [0, range_max]: raw REP-117 values are mapped by `sanitize`.
    """

    n_beams: int = 36  # beams over 360 degrees (10 degrees apart by default)
    range_max: float = 15.0  # m; a beam with no return reads range_max
    angle_min: float = 0.0  # rad, angle of beam 0 from the forward axis
    invalid_fill: float | None = None  # m for NaN (invalid) readings; None means range_max

    def __post_init__(self) -> None:
        if int(self.n_beams) != self.n_beams or self.n_beams < 4:
            raise ConfigError(f"ScanSpec.n_beams must be an integer >= 4, got {self.n_beams}")
        if not np.isfinite(self.range_max) or self.range_max <= 0:
            raise ConfigError(f"ScanSpec.range_max must be a positive number of metres, got {self.range_max}")

    @property
    def angles(self) -> np.ndarray:
        """(n_beams,) beam angles in the body frame, radians."""
        return self.angle_min + np.arange(self.n_beams) * (2 * np.pi / self.n_beams)

    def sanitize(self, ranges: np.ndarray) -> np.ndarray:
        """Map raw REP-117 ranges onto this spec: +inf (no return) -> range_max, -inf (too
        close) -> 0, NaN (invalid) -> `invalid_fill`, then clip to [0, range_max]. Raises
        ValueError when the last axis is not `n_beams` long."""
        ranges = np.asarray(ranges, dtype=np.float64)
        if ranges.ndim == 0 or ranges.shape[-1] != self.n_beams:
            raise ValueError(f"scan has shape {ranges.shape}; expected (..., {self.n_beams}) for {self}")
        fill = self.range_max if self.invalid_fill is None else self.invalid_fill
        out = np.where(np.isnan(ranges), fill, ranges)
        out = np.where(np.isposinf(out), self.range_max, out)
        out = np.where(np.isneginf(out), 0.0, out)
        return np.clip(out, 0.0, self.range_max)

    def contract(self, ranges: np.ndarray, fill: str = "nearer") -> tuple[np.ndarray, np.ndarray]:
        """The scan contract every consumer of one step shares: (ranges, valid), both
        shaped like `ranges` (..., n_beams). REP-117: +inf is nothing within range (valid,
        range_max); NaN, -inf (no reading), negative and beyond-range values are invalid.
        An invalid beam reads the nearer of its nearest valid neighbours on either side
        (never free space it did not see: what a safety filter and a policy must assume); a
        scan with no valid beam reads 0 everywhere, so a safety filter stops the robot.
        `fill="farther"` reads the farther neighbour instead, for a reader of the scene's
        shape (the classifier): the nearer one closes the gaps between fences, and a road
        with lost beams reads as a bridge deck. Raises ValueError on a wrong beam count."""
        if fill not in ("nearer", "farther"):
            raise ValueError(f"fill must be 'nearer' or 'farther', got {fill!r}")
        raw = np.asarray(ranges, dtype=np.float64)
        if raw.ndim == 0 or raw.shape[-1] != self.n_beams:
            raise ValueError(f"scan has shape {raw.shape}; expected (..., {self.n_beams}) for {self}")
        with np.errstate(invalid="ignore"):
            valid = np.isposinf(raw) | (np.isfinite(raw) & (raw >= 0.0) & (raw <= self.range_max))
        ok = valid.reshape(-1, self.n_beams)
        seen = np.where(ok, np.minimum(raw, self.range_max), 0.0).reshape(ok.shape)
        # The nearest valid beam before and after each one, round the circle: indices over
        # three copies of the scan, so that a run of invalid beams may wrap past beam 0.
        n = self.n_beams
        index = np.arange(3 * n)
        tiled = np.tile(ok, 3)
        before = np.maximum.accumulate(np.where(tiled, index, -1), axis=1)[:, n:2 * n] % n
        after = np.minimum.accumulate(np.where(tiled, index, 3 * n)[:, ::-1], axis=1)[:, ::-1][:, n:2 * n] % n
        rows = np.arange(len(ok))[:, None]
        pick = np.minimum if fill == "nearer" else np.maximum
        filled = pick(seen[rows, before], seen[rows, after])
        out = np.where(ok, seen, np.where(ok.any(axis=1, keepdims=True), filled, 0.0))
        return out.reshape(raw.shape), valid

    def fov_mask(self, fov: float, heading: float = 0.0) -> np.ndarray:
        """(n_beams,) bool: the beams a sensor with a `fov`-radian field of view, centred
        on `heading` (rad from the forward axis), covers (issue 16). A beam is covered when
        its direction lies within fov / 2 of the heading (both edges included, with a
        1e-9 rad tolerance), so a 180-degree sensor facing forward covers 19 of 36 beams
        (0 and +-90 degrees included) and a 360-degree one covers all."""
        if not 0.0 < fov <= 2 * np.pi + 1e-9:
            raise ValueError(f"field of view must be in (0, 2 pi] rad, got {fov}")
        offset = np.angle(np.exp(1j * (self.angles - heading)))  # wrapped to (-pi, pi]
        return (np.abs(offset) <= fov / 2 + 1e-9) | (fov >= 2 * np.pi - 1e-9)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ScanSpec":
        return cls(**d)
