"""Field of view as data (issue 16, point 1): the validity mask in the encoder and
classifier, training masks, per-field-of-view evaluation, and the shipped one-channel model
unchanged."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from semnav.perception.classifier import BehaviorClassifier, default_classifier
from semnav.perception.config import ClusterConfig, DataConfig, PerceptionConfig, VAEConfig
from semnav.perception.dataset import collect_scans, draw_masks, normalise_masked
from semnav.perception.encoder import NumpyEncoder, vae_shapes
from semnav.perception.evaluate import fov_scans, set_name
from semnav.perception.train import train_perception
from semnav.perception.vae import ConvVAE, state_arrays
from semnav.sensors.scan import ScanSpec

SPEC = ScanSpec()
MASKED = PerceptionConfig(DataConfig(towns=("suburban",), seeds=(0,), robots=8, steps=200, sensor_model=True),
                          VAEConfig(epochs=2, batch_size=256, mask_channel=True),
                          ClusterConfig(fit_points=2000, min_cluster_size=10, min_samples=5, masked_share=0.5))


def test_fov_mask_covers_the_forward_sector():
    m180 = SPEC.fov_mask(np.pi)
    assert m180.sum() == 19 and m180[0] and m180[9] and m180[27] and not m180[18]
    assert SPEC.fov_mask(2 * np.pi).all()
    m270 = SPEC.fov_mask(np.radians(270))
    assert m270.sum() == 27 and m270[13] and not m270[14] and not m270[22] and m270[23]  # +-130 deg
    back = SPEC.fov_mask(np.pi, heading=np.pi)
    assert back[18] and not back[0]
    with pytest.raises(ValueError):
        SPEC.fov_mask(0.0)


def test_masked_input_never_reads_free_space():
    scans = np.full((2, 36), 5.0)
    scans[0, 3] = np.nan  # invalid reading
    scans[1, 4] = np.inf  # nothing in range: a valid range_max
    x, m = normalise_masked(scans, SPEC, valid=SPEC.fov_mask(np.pi))
    assert m[0, 3] == 0 and x[0, 3] == 0
    assert m[1, 4] == 1 and x[1, 4] == pytest.approx(1.0)
    assert (m[:, 18] == 0).all() and (x[:, 18] == 0).all()  # behind a 180-degree sensor
    assert x[0, 0] == pytest.approx(5.0 / 15.0)


def test_training_masks_draw_sectors_and_dropouts():
    rng = np.random.default_rng(0)
    assert draw_masks(rng, 50, 36, 1.0, 180.0, 0.0).all()
    m = draw_masks(rng, 2000, 36, 0.0, 180.0, 0.0)
    seen = m.sum(axis=1)
    assert seen.min() >= 18 and seen.max() <= 36 and seen.mean() < 33
    # every beam is hidden in some rows: headings are uniform
    assert (~m).any(axis=0).all()
    d = draw_masks(rng, 2000, 36, 1.0, 180.0, 0.2)
    assert 0.05 < 1 - d.mean() < 0.15  # mean dropout 0.1


def test_mask_channel_numpy_encoder_matches_torch():
    cfg = VAEConfig(mask_channel=True)
    torch.manual_seed(0)
    model = ConvVAE(36, cfg).eval()
    weights = state_arrays(model)
    assert {k: tuple(v.shape) for k, v in weights.items()} == vae_shapes(36, cfg)
    rng = np.random.default_rng(1)
    x = rng.random((300, 36)).astype(np.float32)
    m = draw_masks(rng, 300, 36, 0.3, 180.0, 0.1).astype(np.float32)
    with torch.inference_mode():
        mu, _ = model.encode(torch.from_numpy(x), torch.from_numpy(m))
    z = NumpyEncoder(weights, 36, cfg)(x, m)
    assert np.abs(z - mu.numpy()).max() < 1e-4
    # the hidden beams' ranges do not matter, only the mask does
    x2 = np.where(m > 0, x, rng.random(x.shape)).astype(np.float32)
    assert np.allclose(NumpyEncoder(weights, 36, cfg)(x2, m), z)


def test_shipped_model_has_no_mask_and_predicts_as_before():
    clf = default_classifier()
    assert not clf.uses_mask and not clf.config.vae.mask_channel
    data = collect_scans("suburban", (100,), 4, 60, collect_seed=3, progress=False)
    scans = data["scans"]
    before = clf.predict(scans)
    # The same numbers as the pre-issue-16 path: sanitise, / range_max, encode.
    z = clf.encoder(clf.spec.sanitize(scans) / clf.spec.range_max)
    assert np.array_equal(clf.embed(scans), z)
    # A field-of-view mask reaches a one-channel model as NaN readings (range_max), as before.
    seen = SPEC.fov_mask(np.pi)
    a = clf.predict(scans, np.broadcast_to(seen, scans.shape))
    b = clf.predict(fov_scans(scans, SPEC, 180.0))
    assert np.array_equal(a.behaviour, b.behaviour) and np.array_equal(before.behaviour, clf.predict(scans).behaviour)


@pytest.fixture(scope="module")
def masked_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("perception") / "masked"
    return train_perception(MASKED, out, progress=False), out


def test_mask_model_trains_saves_and_reloads(masked_model):
    clf, out = masked_model
    assert clf.uses_mask
    again = BehaviorClassifier.load(out)
    assert again.config.vae.mask_channel and again.config.data.sensor_model
    assert again.config.cluster.masked_share == 0.5
    data = collect_scans("suburban", (100,), 4, 60, collect_seed=3, progress=False)
    seen = np.broadcast_to(SPEC.fov_mask(np.radians(270)), data["scans"].shape)
    p1, p2 = clf.predict(data["scans"], seen), again.predict(data["scans"], seen)
    assert np.array_equal(p1.behaviour, p2.behaviour)
    # A mask given as NaN readings or as `valid` is the same input.
    p3 = again.predict(fov_scans(data["scans"], SPEC, 270.0))
    assert np.array_equal(p1.behaviour, p3.behaviour)
    # An unseen beam's reading does not matter.
    junk = np.where(seen, data["scans"], 0.3)
    assert np.array_equal(again.predict(junk, seen).behaviour, p1.behaviour)


def test_eval_names_rows_by_field_of_view():
    assert set_name("urban", 360.0) == "urban" and set_name("urban", 180.0) == "urban@180deg"
    scans = np.ones((3, 36), dtype=np.float32)
    assert np.isnan(fov_scans(scans, SPEC, 180.0)).sum() == 3 * 17
    assert fov_scans(scans, SPEC, 360.0) is scans


def test_cli_eval_reports_each_field_of_view(masked_model, tmp_path, capsys):
    import json

    from semnav.cli import main

    _, folder = masked_model
    assert main(["perception", "eval", "--model", str(folder), "--out", str(tmp_path), "--robots", "2",
                 "--steps", "40", "--fov", "360", "180", "--no-progress"]) == 0
    out = json.loads((tmp_path / "eval.json").read_text())
    assert {"suburban_unseen", "suburban_unseen@180deg", "urban@180deg", "rural"} <= set(out["sets"])
    assert set(out["by_fov"]) == {"360", "180"}
    assert all("noise_share" in m for m in out["sets"].values())
    assert "at 180 deg" in capsys.readouterr().out


def test_dropouts_are_seeded_nan_beams_at_the_asked_share():
    from semnav.perception.evaluate import dropout_scans

    scans = np.full((4000, 36), 5.0, dtype=np.float32)
    a = dropout_scans(scans, 0.1, np.random.default_rng(3))
    b = dropout_scans(scans, 0.1, np.random.default_rng(3))
    assert np.array_equal(np.isnan(a), np.isnan(b)) and a.dtype == scans.dtype
    assert abs(np.isnan(a).mean() - 0.1) < 0.005  # 144,000 beams: sd of the share 0.0008
    assert (a[~np.isnan(a)] == 5.0).all()
    assert dropout_scans(scans, 0.0, np.random.default_rng(3)) is scans


def test_the_ceiling_of_a_narrow_sensor_reads_only_its_beams(masked_model):
    """The supervised 5-NN reference at 180 degrees votes on the seen beams only: what lies
    behind the sensor cannot change its answer, and it differs from the 360-degree one."""
    from semnav.perception.evaluate import KnnCeiling

    clf, _ = masked_model
    ref = KnnCeiling(clf, points=3000, progress=False)
    data = collect_scans("suburban", (100,), 4, 60, collect_seed=3, progress=False)
    seen = SPEC.fov_mask(np.pi)
    half = fov_scans(data["scans"], SPEC, 180.0)
    junk = np.where(seen, data["scans"], np.random.default_rng(0).uniform(0, 15, data["scans"].shape))
    assert np.array_equal(ref.predict(half, 180.0), ref.predict(junk, 180.0))
    assert not np.array_equal(ref.predict(junk, 360.0), ref.predict(junk, 180.0))


def test_cli_eval_scores_dropouts_and_the_ceiling_per_field_of_view(masked_model, tmp_path):
    import json

    from semnav.cli import main

    _, folder = masked_model
    args = ["perception", "eval", "--model", str(folder), "--robots", "2", "--steps", "40", "--fov", "360", "180",
            "--suburban-seeds", "100", "--town-seeds", "0", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "clean")]) == 0
    assert main(args + ["--out", str(tmp_path / "drop"), "--dropout", "0.3", "--ceiling"]) == 0
    clean = json.loads((tmp_path / "clean" / "eval.json").read_text())
    drop = json.loads((tmp_path / "drop" / "eval.json").read_text())
    assert clean["dropout"] == 0.0 and drop["dropout"] == 0.3
    assert {"urban@180deg/knn_ceiling", "rural/knn_ceiling"} <= set(drop["sets"])
    assert 0.0 <= drop["by_fov"]["180"]["knn_ceiling_macro_recall"] <= 1.0
    # the same scans with 30 % of their beams lost are not classified as the clean ones
    assert any(drop["sets"][k]["recall"] != clean["sets"][k]["recall"] for k in clean["sets"])
