"""ScanSpec.contract against known answers and a plain beam-by-beam reference."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.sensors.scan import ScanSpec


def _reference(raw: np.ndarray, spec: ScanSpec, pick=min) -> tuple[np.ndarray, np.ndarray]:
    """One beam at a time: an invalid beam reads the nearer (`pick=max`: the farther) of the
    nearest valid beams on either side, round the circle; no valid beam at all reads 0."""
    n = spec.n_beams
    valid = np.array([np.isposinf(r) or (np.isfinite(r) and 0.0 <= r <= spec.range_max) for r in raw])
    seen = [min(r, spec.range_max) if ok else None for r, ok in zip(raw, valid)]
    out = np.zeros(n)
    for i in range(n):
        if valid[i]:
            out[i] = seen[i]
        elif valid.any():
            left = next(seen[(i - k) % n] for k in range(1, n + 1) if valid[(i - k) % n])
            right = next(seen[(i + k) % n] for k in range(1, n + 1) if valid[(i + k) % n])
            out[i] = pick(left, right)
    return out, valid


def test_known_answers():
    spec = ScanSpec(n_beams=6)
    ranges, valid = spec.contract(np.array([1.0, np.nan, 3.0, np.inf, -np.inf, 20.0]))
    np.testing.assert_array_equal(ranges, [1.0, 1.0, 3.0, 15.0, 1.0, 1.0])
    np.testing.assert_array_equal(valid, [True, False, True, True, False, False])
    blind, none = spec.contract(np.full(6, np.nan))
    assert not none.any() and (blind == 0.0).all()
    with pytest.raises(ValueError, match="expected"):
        spec.contract(np.ones(5))
    # the classifier's reading: a lost beam between a wall and an open way stays open
    wide, same = spec.contract(np.array([3.0, np.nan, 15.0, 15.0, np.nan, 3.0]), fill="farther")
    np.testing.assert_array_equal(wide, [3.0, 15.0, 15.0, 15.0, 15.0, 3.0])
    np.testing.assert_array_equal(same, [True, False, True, True, False, True])
    with pytest.raises(ValueError, match="fill"):
        spec.contract(np.ones(6), fill="mean")


def test_agrees_with_the_beam_by_beam_reference():
    spec = ScanSpec()
    rng = np.random.default_rng(0)
    scans = rng.uniform(-2.0, 18.0, (400, 36))
    weird = rng.random(scans.shape)
    scans[weird < 0.10] = np.nan
    scans[(weird >= 0.10) & (weird < 0.13)] = np.inf
    scans[(weird >= 0.13) & (weird < 0.15)] = -np.inf
    scans[:20, :30] = np.nan  # long invalid runs, some across beam 0
    ranges, valid = spec.contract(scans)
    farther, _ = spec.contract(scans, fill="farther")
    for row, got, far, ok in zip(scans, ranges, farther, valid):
        want, want_ok = _reference(row, spec)
        np.testing.assert_array_equal(ok, want_ok)
        np.testing.assert_allclose(got, want)
        np.testing.assert_allclose(far, _reference(row, spec, max)[0])
    assert np.isfinite(ranges).all() and ranges.min() >= 0.0 and ranges.max() <= spec.range_max
