"""Inputs checked at the door through the Python API (issue 17, point 3): the classifier on
any scan a driver may hand it (REP-117 values and worse). The generators' side is
tests/world/test_generator_inputs.py."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.perception.classifier import BehaviorClassifier
from semnav.vocabulary import BEHAVIOURS


def _nasty_scans(rng: np.random.Generator, n: int, beams: int = 36) -> np.ndarray:
    """Scans mixing ordinary ranges with NaN, +-inf, negative, zero and huge values."""
    scans = rng.uniform(0.0, 20.0, (n, beams))
    specials = np.array([np.nan, np.inf, -np.inf, -1.0, -1e308, 0.0, 1e308, 1e-320, 15.0, 14.999])
    mask = rng.random((n, beams)) < rng.uniform(0.0, 1.0, (n, 1))  # some scans mostly special, some clean
    scans[mask] = rng.choice(specials, mask.sum())
    scans[0] = np.nan  # a scan with no reading at all
    scans[1] = np.inf  # nothing within range anywhere
    scans[2] = -np.inf
    return scans


def test_classifier_gives_a_vocabulary_label_for_any_scan():
    """Property test over 2,000 random scans (hypothesis is not a dependency; a seeded numpy
    generator draws the same cases every run): batched and one by one, every scan gets a
    known label or 'unknown', a confidence in [0, 1], and the same answer both ways."""
    clf = BehaviorClassifier.load_default()
    scans = _nasty_scans(np.random.default_rng(17), 2000)
    batch = clf.predict(scans)
    assert set(batch.label) <= set(BEHAVIOURS) | {"unknown"}
    assert np.all((batch.confidence >= 0) & (batch.confidence <= 1))
    assert np.isfinite(clf.embed(scans)).all()
    for i in range(0, 2000, 97):
        one = clf.predict(scans[i])
        assert (one.label, one.cluster) == (batch.label[i], batch.cluster[i])


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.int32, np.uint8])
def test_classifier_takes_any_numeric_dtype(dtype):
    clf = BehaviorClassifier.load_default()
    scans = np.full((3, 36), 5, dtype=dtype)
    assert list(clf.predict(scans).label) == [clf.predict(np.full(36, 5.0)).label] * 3
