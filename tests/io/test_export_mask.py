"""ONNX export of a mask-channel perception model (issue 16): the graph builds the validity
mask from the readings, so its embeddings and labels agree with the live classifier and
with torch on scans with unseen sectors and dropouts, and the mask changes the answer."""

import numpy as np
import pytest

pytest.importorskip("onnx", reason="the 'onnx' package (test extra) is not installed")
pytest.importorskip("onnxruntime", reason="the 'onnxruntime' package (test extra) is not installed")

import torch  # noqa: E402

from semnav.io.export import OnnxClassifier, encoder_module, export_onnx  # noqa: E402
from semnav.perception.config import ClusterConfig, DataConfig, PerceptionConfig, VAEConfig  # noqa: E402
from semnav.perception.dataset import collect_scans  # noqa: E402
from semnav.perception.evaluate import dropout_scans, fov_scans  # noqa: E402
from semnav.perception.train import train_perception  # noqa: E402

CFG = PerceptionConfig(DataConfig(towns=("suburban",), seeds=(1,), robots=16, steps=150),
                       VAEConfig(epochs=2, channels=(8, 8), hidden=32, latent_dim=4, mask_channel=True),
                       ClusterConfig(fit_points=1500, min_cluster_size=15, min_samples=5, masked_share=0.5))


@pytest.fixture(scope="module")
def masked(tmp_path_factory):
    clf = train_perception(CFG, tmp_path_factory.mktemp("model") / "masked", progress=False)
    out = tmp_path_factory.mktemp("onnx") / "export"
    manifest = export_onnx(out, clf, policies={})
    return clf, out, manifest


@pytest.fixture(scope="module")
def scans(masked):
    """Unseen scans: whole, through a 270- and a 180-degree forward sensor, with 10 %
    dropouts, and with every REP-117 special in some beams."""
    clf = masked[0]
    whole = collect_scans("suburban", (97,), 6, 100, collect_seed=4, progress=False)["scans"]
    rng = np.random.default_rng(3)
    parts = [whole, fov_scans(whole, clf.spec, 270.0), fov_scans(whole, clf.spec, 180.0),
             dropout_scans(whole, 0.1, rng)]
    special = whole.copy()
    rows = rng.choice(len(special), 90, replace=False)
    for value, part in zip((np.inf, -np.inf, -1.0, 40.0), np.array_split(rows, 4)):
        special[part, rng.integers(0, special.shape[1], len(part))] = value
    return np.concatenate(parts + [special]).astype(np.float32)


def test_torch_graph_reads_the_mask_as_the_live_encoder(masked, scans):
    clf = masked[0]
    with torch.inference_mode():
        z = encoder_module(clf)(torch.from_numpy(scans)).numpy()
    assert np.abs(z - clf.embed(scans)).max() < 1e-4


def test_onnx_classifier_agrees_with_the_live_one_on_masked_scans(masked, scans):
    clf, out, manifest = masked
    assert manifest["networks"]["classifier"]["mask_channel"] and manifest["networks"]["encoder"]["mask_channel"]
    onnx_clf = OnnxClassifier(out / "classifier.onnx")
    got, live = onnx_clf.run(scans), clf.predict(scans)
    assert np.abs(got["embedding"] - clf.embed(scans)).max() < 1e-4
    assert np.mean(got["behaviour"] == live.behaviour) >= 0.99
    assert np.mean(got["cluster"] == live.cluster) >= 0.99


def test_an_unseen_sector_is_not_free_space_in_the_graph(masked, scans):
    """The same 180-degree scans with the unseen half as NaN (masked) and as 15 m readings
    (free space) embed differently: the graph does read the mask."""
    clf, out, _ = masked
    n = len(scans) // 5
    half = scans[2 * n:3 * n]
    filled = np.where(np.isnan(half), clf.spec.range_max, half).astype(np.float32)
    onnx_clf = OnnxClassifier(out / "classifier.onnx")
    a, b = onnx_clf.run(half)["embedding"], onnx_clf.run(filled)["embedding"]
    assert np.abs(a - b).max() > 1e-2
    assert np.abs(b - clf.embed(filled)).max() < 1e-4
