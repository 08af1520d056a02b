"""`semnav replay` passes the recording's validity mask to the classifier (issue 16): beams
the manifest lists as unseen, or a per-scan `valid` array marks, reach a mask-channel model
as unseen, not as the 15 m the stored scans hold there."""

import json

import numpy as np
import pytest

from semnav.errors import SemnavError
from semnav.io.replay import classify_run, load_run, run_breaks
from semnav.perception.classifier import BehaviourSmoother
from semnav.perception.config import ClusterConfig, DataConfig, PerceptionConfig, VAEConfig
from semnav.perception.dataset import collect_scans
from semnav.perception.train import train_perception
from semnav.sensors.scan import ScanSpec

SPEC = ScanSpec()
CFG = PerceptionConfig(DataConfig(towns=("suburban",), seeds=(1,), robots=16, steps=150),
                       VAEConfig(epochs=2, channels=(8, 8), hidden=32, latent_dim=4, mask_channel=True),
                       ClusterConfig(fit_points=1500, min_cluster_size=15, min_samples=5, masked_share=0.5))
SEEN_180 = SPEC.fov_mask(np.pi)  # a forward 180-degree scanner: beams 10..26 unseen


@pytest.fixture(scope="module")
def masked_model(tmp_path_factory):
    return train_perception(CFG, tmp_path_factory.mktemp("model") / "masked", progress=False)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """An ingested-like 180-degree recording: the unseen half stored as range_max (what
    `ScanSpec.sanitize` makes of NaN), the unseen beams named in the manifest."""
    d = collect_scans("suburban", (97,), 2, 120, collect_seed=4, progress=False)
    truth = d["scans"].astype(np.float32)
    stored = np.where(SEEN_180, truth, SPEC.range_max).astype(np.float32)
    n = len(stored)
    manifest = {"scan_spec": SPEC.to_dict(), "unseen_beams": np.flatnonzero(~SEEN_180).tolist()}
    path = tmp_path_factory.mktemp("rec") / "rec.npz"
    np.savez(path, scans=stored, pose=np.zeros((n, 3)), robot=d["robot"], step=d["step"],
             manifest=np.array(json.dumps(manifest)))
    return path, truth, d


def test_unseen_beams_come_back_as_no_reading(recording):
    path, truth, d = recording
    run = load_run(path)
    assert run.valid is not None and (run.valid == SEEN_180).all()
    assert np.isnan(run.scans[:, ~SEEN_180]).all()
    rows = np.argsort(d["step"][d["robot"] == 0], kind="stable")
    assert np.array_equal(run.scans[:, SEEN_180], truth[d["robot"] == 0][rows][:, SEEN_180])


def test_replay_feeds_the_mask_model_the_sensor_field_of_view(recording, masked_model):
    path, _, _ = recording
    run = load_run(path)
    got = classify_run(run.scans, masked_model, BehaviourSmoother(), run_breaks(run.pose))
    stored = np.where(run.valid, run.scans, SPEC.range_max)
    want = masked_model.predict(stored, run.valid)
    assert np.array_equal(got["raw"], want.label)
    # Read as free space (what the replay did before), the unseen half moves the embedding.
    assert np.abs(masked_model.embed(stored) - masked_model.embed(stored, run.valid)).max() > 1e-2
    # The mask given explicitly is the same input as the NaN readings.
    again = classify_run(stored, masked_model, BehaviourSmoother(), run_breaks(run.pose), run.valid)
    assert np.array_equal(again["raw"], got["raw"])


def test_a_per_scan_valid_array_is_honoured_and_checked(recording, tmp_path):
    path, _, _ = recording
    data = dict(np.load(path))
    valid = np.ones(data["scans"].shape, dtype=bool)
    valid[data["step"] % 2 == 0, 0] = False  # a dropped beam in every other step, beside the unseen half
    np.savez(tmp_path / "v.npz", **{**data, "valid": valid})
    run = load_run(tmp_path / "v.npz")
    even = np.sort(data["step"][data["robot"] == 0]) % 2 == 0
    assert np.isnan(run.scans[even, 0]).all() and np.isfinite(run.scans[~even, 0]).all()
    assert (run.valid[:, ~SEEN_180] == 0).all()
    np.savez(tmp_path / "bad.npz", **{**data, "valid": valid[:, :5]})
    with pytest.raises(SemnavError, match="'valid' must be"):
        load_run(tmp_path / "bad.npz")
    manifest = json.loads(str(data["manifest"]))
    np.savez(tmp_path / "bad2.npz", **{**data, "manifest": np.array(json.dumps({**manifest, "unseen_beams": [99]}))})
    with pytest.raises(SemnavError, match="unseen_beams"):
        load_run(tmp_path / "bad2.npz")
