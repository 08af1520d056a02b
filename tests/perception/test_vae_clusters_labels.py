"""Perception: conv VAE, exact fast HDBSCAN prediction, label map, classifier artifacts,
bad input, smoothing and evaluation metrics (issue 3)."""

from __future__ import annotations

import json

import hdbscan
import numpy as np
import pytest
import torch
from sklearn.neighbors import KDTree

from semnav.errors import SemnavError
from semnav.perception.classifier import BehaviorClassifier, BehaviourSmoother, ScanError
from semnav.perception.clusters import ClusterModel, _knn, _SortedPoints
from semnav.perception.config import ClusterConfig, DataConfig, PerceptionConfig, VAEConfig
from semnav.perception.dataset import collect_scans, normalise
from semnav.perception.encoder import NumpyEncoder
from semnav.perception.evaluate import confusion, metrics
from semnav.perception.labelmap import LabelMap
from semnav.perception.train import train_perception
from semnav.perception.vae import ConvVAE, state_arrays, train_vae
from semnav.sensors.scan import ScanSpec
from semnav.vocabulary import BEHAVIOUR_ID, BEHAVIOURS

SPEC = ScanSpec()
TINY = PerceptionConfig(DataConfig(towns=("suburban",), seeds=(0,), robots=12, steps=250),
                        VAEConfig(epochs=3, batch_size=256, beta=1e-4),
                        ClusterConfig(fit_points=2500, min_cluster_size=10, min_samples=5))


@pytest.fixture(scope="module")
def tiny_data():
    return collect_scans("suburban", (0,), 12, 250, progress=False)


@pytest.fixture(scope="module")
def tiny_model(tiny_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("perception") / "tiny"
    clf = train_perception(TINY, out, SPEC, command="test", data=tiny_data, progress=False)
    return out, clf


@pytest.fixture(scope="module")
def held_out():
    return collect_scans("urban", (0,), 8, 125, collect_seed=5, progress=False)


def blobs(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=4.0, size=(6, 16))
    x = centres[rng.integers(6, size=n)] + rng.normal(scale=rng.uniform(0.3, 1.0), size=(n, 16))
    return np.vstack([x, x[:20]])  # exact duplicates, as identical scans give


# --- VAE -----------------------------------------------------------------------------
def test_vae_loss_falls_and_beats_the_mean_scan(tiny_data):
    x = normalise(tiny_data["scans"], SPEC)
    model, hist = train_vae(x, VAEConfig(epochs=5, batch_size=64, beta=1e-4), progress=False,
                            labels=tiny_data["behaviour"])
    assert hist["train/mse"][-1] < 0.75 * hist["train/mse"][0]
    assert hist["val/mse"][-1] < 0.75 * hist["val/mse"][0]
    # A constant prediction (the mean scan) is the trivial baseline the VAE must beat.
    assert hist["val/mse"][-1] < 0.7 * float(np.mean((x - x.mean(axis=0)) ** 2))
    assert all(np.isfinite(hist["train/kl"]))


def test_label_guidance_separates_behaviours_in_the_latent(tiny_data):
    """With label_weight > 0 the cross-entropy falls, and behaviours become separable in the
    16-D latent: a nearest-centroid rule on held-back scans beats the unguided latent's
    (macro recall)."""
    x = normalise(tiny_data["scans"], SPEC)
    y = tiny_data["behaviour"]
    gen = np.random.default_rng(0)
    test = gen.random(len(x)) < 0.2

    def centroid_accuracy(cfg):
        model, hist = train_vae(x[~test], cfg, progress=False, labels=y[~test])
        with torch.inference_mode():
            z = model.encode(torch.from_numpy(x))[0].numpy()
        present = np.unique(y[~test])
        centres = np.stack([z[~test][y[~test] == c].mean(axis=0) for c in present])
        pred = present[np.argmin(((z[test][:, None] - centres[None]) ** 2).sum(-1), axis=1)]
        recall = [np.mean(pred[y[test] == c] == c) for c in present if (y[test] == c).any()]
        return float(np.mean(recall)), hist

    guided, hist = centroid_accuracy(VAEConfig(epochs=6, batch_size=64, label_weight=0.1))
    plain, plain_hist = centroid_accuracy(VAEConfig(epochs=6, batch_size=64, label_weight=0.0))
    assert hist["train/ce"][-1] < 0.6 * hist["train/ce"][0]
    assert all(v == 0.0 for v in plain_hist["train/ce"])
    assert guided > plain + 0.05  # measured: 0.66 against 0.56


def test_label_guidance_needs_labels_and_a_non_negative_weight():
    with pytest.raises(SemnavError, match="label_weight"):
        VAEConfig(label_weight=-1.0)
    with pytest.raises(SemnavError, match="one behaviour label per training scan"):
        train_vae(np.random.default_rng(0).random((64, 36)).astype(np.float32), VAEConfig(label_weight=0.01),
                  progress=False)


def test_config_of_a_model_from_before_label_guidance_and_town_lists_still_loads():
    d = PerceptionConfig().to_dict()
    d["data"].pop("towns")
    d["data"]["town"] = "suburban"
    d["vae"].pop("label_weight")
    old = PerceptionConfig.from_dict(d)
    assert old.data.towns == ("suburban",) and old.vae.label_weight == 0.0
    with pytest.raises(SemnavError, match="towns"):
        DataConfig(towns=("atlantis",))


def test_beta_zero_is_a_deterministic_autoencoder():
    cfg = VAEConfig(beta=0.0)
    assert cfg.kind == "autoencoder" and VAEConfig(beta=0.1).kind == "vae"
    model = ConvVAE(36, cfg).train()
    x = torch.rand(8, 36)
    assert torch.equal(model(x)[0], model(x)[0])  # no sampling noise without the KL term


def test_numpy_encoder_matches_torch_and_wraps_around():
    cfg = VAEConfig(epochs=1)
    torch.manual_seed(1)
    model = ConvVAE(36, cfg).eval()
    enc = NumpyEncoder(state_arrays(model), 36, cfg)
    x = np.random.default_rng(0).random((64, 36)).astype(np.float32)
    with torch.inference_mode():
        mu, _ = model.encode(torch.from_numpy(x))
    np.testing.assert_allclose(enc(x), mu.numpy(), atol=2e-5)
    # Circular padding: the first conv of a scan rolled by one beam is the rolled output.
    conv = model.enc_convs[0]
    with torch.inference_mode():
        a = conv(torch.from_numpy(x)[:, None])
        b = conv(torch.from_numpy(np.roll(x, 1, axis=1))[:, None])
    np.testing.assert_allclose(np.roll(a.numpy(), 1, axis=2), b.numpy(), atol=1e-6)


# --- fast HDBSCAN prediction ----------------------------------------------------------
def test_knn_sweep_is_exactly_sklearn_kdtree():
    data = blobs(3000, 0)
    sp = _SortedPoints(data)
    q = blobs(300, 1)
    ref_d, ref_i = KDTree(data).query(q, k=12)
    d, i = np.empty(12), np.empty(12, dtype=np.int64)
    for row in range(len(q)):
        _knn(sp.data, sp.proj, sp.perm, sp.u, q[row], 12, d, i)
        assert np.array_equal(d, ref_d[row])
        # The same neighbours; an exact duplicate point may stand in for its twin.
        assert {tuple(p) for p in data[i]} == {tuple(p) for p in data[ref_i[row]]}


@pytest.mark.parametrize("method", ["eom", "leaf"])
def test_fast_approximate_predict_equals_hdbscan(method):
    data = blobs(3000, 2)
    cfg = ClusterConfig(fit_points=3000, min_cluster_size=15, min_samples=5, cluster_selection_method=method)
    model, clusterer = ClusterModel.fit(data, cfg)
    assert model.n_clusters >= 2
    q = np.vstack([blobs(1500, 3), data[:200], np.random.default_rng(4).normal(scale=8, size=(300, 16))])
    ref_labels, ref_prob = hdbscan.approximate_predict(clusterer, q)
    labels, prob = model.approximate_predict(q)
    assert np.array_equal(labels, ref_labels)
    assert np.array_equal(prob, ref_prob)
    # The library objects rebuilt from the stored arrays give the same answers too.
    rebuilt = ClusterModel.from_arrays(model.arrays(), 5, 15, model.fallback_radius)
    r_labels, r_prob = hdbscan.approximate_predict(rebuilt.reference_clusterer(), q)
    assert np.array_equal(r_labels, ref_labels) and np.array_equal(r_prob, ref_prob)
    assert (labels == -1).any() and (labels >= 0).any()


def test_nearest_cluster_is_brute_force():
    data = blobs(2000, 5)
    model, _ = ClusterModel.fit(data, ClusterConfig(fit_points=2000, min_cluster_size=15, min_samples=5))
    q = blobs(200, 6)
    cluster, dist = model.nearest_cluster(q)
    members = np.flatnonzero(model.labels >= 0)
    d = np.linalg.norm(q[:, None] - data[members][None], axis=2)
    np.testing.assert_allclose(dist, d.min(axis=1), rtol=1e-12)
    assert np.array_equal(cluster, model.labels[members[d.argmin(axis=1)]])


# --- label map -----------------------------------------------------------------------
def test_label_prior_weights_votes_back_to_natural_frequencies():
    """Fit points drawn 50/50 from a behaviour that is 90% of driving (road) and one that is
    10% (exit_bridge): at label_prior 0 a 3:2 exit_bridge cluster stays exit_bridge; at 1
    each road vote counts 0.9/0.5 and each exit_bridge vote 0.1/0.5, so road wins 2 x 1.8
    against 3 x 0.2; in between, the weights are the ratio to that power."""
    from semnav.perception.train import prior_weights

    road, exit_b = BEHAVIOUR_ID["road"], BEHAVIOUR_ID["exit_bridge"]
    behaviour = np.array([road] * 900 + [exit_b] * 100)
    idx = np.concatenate([np.arange(50), np.arange(900, 950)])
    w1 = prior_weights(behaviour, idx, 1.0)
    assert w1[road] == pytest.approx(1.8) and w1[exit_b] == pytest.approx(0.2)
    assert prior_weights(behaviour, idx, 0.5)[road] == pytest.approx(1.8 ** 0.5)
    assert np.all(prior_weights(behaviour, idx, 0.0) == 1.0)
    cluster = np.zeros(5, dtype=np.int64)
    members = np.array([exit_b, exit_b, exit_b, road, road])
    assert LabelMap.propose(cluster, members, 1, prior_weights(behaviour, idx, 0.0)).rows[0].label == "exit_bridge"
    lm = LabelMap.propose(cluster, members, 1, w1)
    assert lm.rows[0].label == "road" and lm.rows[0].purity == pytest.approx(3.6 / 4.2, abs=1e-4)
    with pytest.raises(SemnavError, match="label_prior"):
        ClusterConfig(label_prior=1.5)


def test_label_map_majority_json_and_edits(tmp_path):
    cluster = np.array([0, 0, 0, 1, 1, -1, 2])
    truth = np.array([BEHAVIOUR_ID[b] for b in ["road", "road", "on_bridge", "open_space", "open_space", "road",
                                                 "in_intersection"]])
    lm = LabelMap.propose(cluster, truth, 3)
    assert [r.label for r in lm.rows] == ["road", "open_space", "in_intersection"]
    assert lm.rows[0].support == 3 and lm.rows[0].purity == pytest.approx(2 / 3, abs=1e-4)
    assert list(lm(np.array([-1, 0, 2]))) == [-1, BEHAVIOUR_ID["road"], BEHAVIOUR_ID["in_intersection"]]
    path = tmp_path / "label_map.json"
    lm.save(path)
    doc = json.loads(path.read_text())
    doc["clusters"][0]["label"] = "past_building"
    doc["clusters"][1]["label"] = "unknown"
    path.write_text(json.dumps(doc))
    edited = LabelMap.load(path, 3)
    assert list(edited(np.array([0, 1]))) == [BEHAVIOUR_ID["past_building"], -1]
    doc["clusters"][2]["label"] = "on_brdige"
    path.write_text(json.dumps(doc))
    with pytest.raises(SemnavError, match="on_brdige"):
        LabelMap.load(path, 3)
    with pytest.raises(SemnavError, match="missing \\[3\\]"):
        LabelMap(lm.rows, 4)


# --- classifier artifact ---------------------------------------------------------------
def test_saved_and_reloaded_classifier_predicts_identically(tiny_model, held_out):
    folder, clf = tiny_model
    scans = held_out["scans"][:1000]
    assert len(scans) == 1000
    again = BehaviorClassifier.load(folder)
    a, b = clf.predict(scans), again.predict(scans)
    for field in ("behaviour", "cluster", "confidence", "noise"):
        assert np.array_equal(getattr(a, field), getattr(b, field))
    assert clf.clusters.n_clusters >= 5
    one = again.predict(scans[3])
    assert isinstance(one.label, str) and one.behaviour == b.behaviour[3] and one.cluster == b.cluster[3]
    # Before the fallback, the clusters are exactly the library's approximate_predict.
    z = again.embed(scans)
    lib, _ = hdbscan.approximate_predict(again.clusters.reference_clusterer(), z)
    assert np.array_equal(again.clusters.approximate_predict(z)[0], lib)


def test_model_folder_contents_and_no_pickle(tiny_model):
    folder, _ = tiny_model
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["clusters.npz", "label_map.json", "loss_curve.png", "manifest.json", "reconstructions.png",
                     "vae.safetensors"]
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["kind"] == "perception" and manifest["model"] == "vae" and manifest["beta"] == 1e-4
    assert manifest["scan_spec"]["n_beams"] == 36 and manifest["vocabulary"] == list(BEHAVIOURS)
    assert len(manifest["training_data"]["hash"]) == 64
    np.load(folder / "clusters.npz", allow_pickle=False)  # raises if anything is pickled


def test_edited_label_map_is_honoured(tiny_model, tmp_path, held_out):
    import shutil

    folder, clf = tiny_model
    copy = tmp_path / "edited"
    shutil.copytree(folder, copy)
    doc = json.loads((copy / "label_map.json").read_text())
    for row in doc["clusters"]:
        row["label"] = "open_space"
    (copy / "label_map.json").write_text(json.dumps(doc))
    pred = BehaviorClassifier.load(copy).predict(held_out["scans"][:200])
    assert set(pred.label) <= {"open_space", "unknown"} and "open_space" in set(pred.label)
    doc["clusters"][0]["label"] = "flying"
    (copy / "label_map.json").write_text(json.dumps(doc))
    with pytest.raises(SemnavError, match="'flying'"):
        BehaviorClassifier.load(copy)


def test_bad_scans(tiny_model, held_out):
    _, clf = tiny_model
    with pytest.raises(ScanError, match="n_beams=36"):
        clf.predict(np.ones(35))
    with pytest.raises(ScanError, match="ScanSpec"):
        clf.predict(np.ones((4, 40)))
    raw = held_out["scans"][:50].astype(np.float64).copy()
    raw[0, :5] = np.nan
    raw[1, 3] = np.inf
    raw[2, 7] = -np.inf
    z = clf.embed(raw)
    assert np.isfinite(z).all()
    np.testing.assert_array_equal(z, clf.embed(SPEC.sanitize(raw)))
    assert np.array_equal(clf.predict(raw).behaviour, clf.predict(SPEC.sanitize(raw)).behaviour)


def test_missing_or_corrupt_model_files_are_named(tiny_model, tmp_path):
    import shutil

    folder, _ = tiny_model
    with pytest.raises(SemnavError, match="does not exist"):
        BehaviorClassifier.load(tmp_path / "nope")
    for name, damage in [("clusters.npz", b"garbage"), ("vae.safetensors", b"\x00" * 20),
                         ("manifest.json", b"{not json"), ("label_map.json", b"[1, 2")]:
        copy = tmp_path / name
        shutil.copytree(folder, copy)
        (copy / name).write_bytes(damage)
        with pytest.raises(SemnavError, match=name.replace(".", "\\.")):
            BehaviorClassifier.load(copy)
        (copy / name).unlink()
        with pytest.raises(SemnavError, match=name.replace(".", "\\.")):
            BehaviorClassifier.load(copy)


# --- smoothing and metrics -------------------------------------------------------------
def test_smoother_mode_and_hysteresis():
    s = BehaviourSmoother(window=3, method="mode")
    assert [s.update(x) for x in ["unknown", "road", "road", "on_bridge", "on_bridge", "unknown"]] == \
        ["unknown", "road", "road", "road", "on_bridge", "on_bridge"]
    h = BehaviourSmoother(window=2, method="hysteresis")
    seq = ["road", "approach_bridge", "road", "approach_bridge", "unknown", "approach_bridge", "road"]
    assert [h.update(x) for x in seq] == ["road", "road", "road", "road", "road", "approach_bridge",
                                           "approach_bridge"]
    h.reset()
    assert h.current == "unknown"
    with pytest.raises(SemnavError):
        BehaviourSmoother(window=0)


def test_confusion_metrics_by_hand():
    b = BEHAVIOUR_ID
    truth = np.array([b["road"]] * 4 + [b["on_bridge"]] * 2)
    pred = np.array([b["road"], b["road"], b["open_space"], -1, b["on_bridge"], b["in_intersection"]])
    counts = confusion(truth, pred)
    assert counts.shape == (11, 12) and counts[b["road"], 11] == 1
    m = metrics(counts)
    assert m["recall"]["road"] == 0.5 and m["recall"]["on_bridge"] == 0.5
    assert m["macro_recall"] == 0.5 and m["recall"]["open_space"] is None
    # road -> open_space is adjacent; on_bridge -> in_intersection is not: 1 of 6 scans.
    assert m["non_adjacent_share"] == pytest.approx(1 / 6)
    assert m["unlabeled_share"] == pytest.approx(1 / 6)
