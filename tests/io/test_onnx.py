"""classifier.onnx (issue 18, part 6): the whole classifier (encoder, HDBSCAN assignment with
its noise fallback, label map) in one ONNX graph, against the live classifier."""

import json

import numpy as np
import pytest

onnx = pytest.importorskip("onnx", reason="the 'onnx' package (test extra) is not installed")
ort = pytest.importorskip("onnxruntime", reason="the 'onnxruntime' package (test extra) is not installed")

from semnav.io.export import CLASSIFIER_OUTPUTS, OnnxClassifier, ancestor_tables, export_onnx  # noqa: E402
from semnav.perception.classifier import BehaviorClassifier  # noqa: E402
from semnav.vocabulary import BEHAVIOURS  # noqa: E402

AGREEMENT = 0.999  # issue 18: ONNX and live agree on >= 99.9 % of a held-out scan set


@pytest.fixture(scope="module")
def shipped():
    return BehaviorClassifier.load_default()


@pytest.fixture(scope="module")
def exported(shipped, tmp_path_factory):
    out = tmp_path_factory.mktemp("onnx") / "export"
    manifest = export_onnx(out, shipped, policies={})
    return out, manifest


@pytest.fixture(scope="module")
def held_out():
    """Scans the shipped model never saw: it was fitted on towns suburban and varied, seeds
    0-5; these are a suburban town at seed 97 and an urban one at seed 98, with REP-117
    specials (NaN, +inf, -inf) written into some beams."""
    from semnav.perception.dataset import collect_scans

    parts = [collect_scans(town, [seed], robots=6, steps=150, progress=False)["scans"]
             for town, seed in (("suburban", 97), ("urban", 98))]
    scans = np.concatenate(parts).astype(np.float32)
    rng = np.random.default_rng(5)
    rows = rng.choice(len(scans), 60, replace=False)
    for value, part in zip((np.nan, np.inf, -np.inf), np.array_split(rows, 3)):
        scans[part, rng.integers(0, scans.shape[1], len(part))] = value
    return scans


def test_manifest_lists_the_classifier_and_nothing_missing_but_the_actor(exported):
    _, manifest = exported
    assert {"encoder", "classifier"} <= set(manifest["networks"])
    assert set(manifest["missing"]) <= {"actor"}  # the shipped policies may or may not be given
    entry = manifest["networks"]["classifier"]
    assert entry["behaviour_agreement_vs_live"] >= AGREEMENT
    assert entry["vocabulary"] == list(BEHAVIOURS)


def test_every_dimension_is_named_or_fixed(exported, shipped):
    folder, _ = exported
    latent, beams = shipped.config.vae.latent_dim, shipped.spec.n_beams
    for name, want in (("classifier.onnx", {"ranges": ["batch", beams], "embedding": ["batch", latent],
                                            **{n: ["batch"] for n, _, _ in CLASSIFIER_OUTPUTS[1:]}}),
                       ("encoder.onnx", {"ranges": ["batch", beams], "embedding": ["batch", latent]})):
        model = onnx.load(str(folder / name))
        got = {v.name: [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim]
               for v in list(model.graph.input) + list(model.graph.output)}
        assert got == want, name
    meta = {p.key: p.value for p in onnx.load(str(folder / "classifier.onnx")).metadata_props}
    assert json.loads(meta["semnav.vocabulary"]) == list(BEHAVIOURS)
    assert json.loads(meta["semnav.scan_spec"]) == shipped.spec.to_dict()


def test_onnx_classifier_agrees_with_the_live_one_on_held_out_scans(exported, shipped, held_out):
    folder, _ = exported
    live = shipped.predict(held_out)
    got = OnnxClassifier(folder / "classifier.onnx").predict(held_out)
    agree = np.mean(got.behaviour == live.behaviour)
    assert agree >= AGREEMENT, f"behaviour agreement {agree:.4%} on {len(held_out)} held-out scans"
    assert np.mean(got.cluster == live.cluster) >= AGREEMENT
    assert np.mean(got.noise == live.noise) >= AGREEMENT
    same = got.cluster == live.cluster
    np.testing.assert_allclose(got.confidence[same], live.confidence[same], atol=1e-3)
    assert list(got.label[same][:20]) == list(live.label[same][:20])
    # Both the noise fallback and plain cluster members occur, so both paths were compared.
    assert live.noise.any() and (~live.noise).any()


def test_single_scan_and_errors(exported, shipped, held_out):
    folder, _ = exported
    clf = OnnxClassifier(folder / "classifier.onnx", chunk=7)
    one = clf.predict(held_out[3])
    ref = shipped.predict(held_out[3])
    assert (one.label, one.behaviour, one.cluster, one.noise) == (ref.label, ref.behaviour, ref.cluster, ref.noise)
    assert isinstance(one.label, str) and isinstance(one.confidence, float)
    np.testing.assert_array_equal(clf.predict(held_out[:30]).cluster, shipped.predict(held_out[:30]).cluster)
    from semnav.errors import SemnavError

    with pytest.raises(SemnavError, match="expects"):
        clf.predict(np.zeros(10, dtype=np.float32))


def test_ancestor_tables_reproduce_the_tree_walk(shipped):
    """The dense tables give, for every node and lambda, the node the library's loop reaches."""
    cm = shipped.clusters
    chain, born = ancestor_tables(cm)
    rng = np.random.default_rng(0)
    nodes = rng.integers(0, len(cm.up_parent), 300)
    lams = rng.choice(cm.tree_lambda, 300)
    for node, lam in zip(nodes, lams):
        pc = int(node) + cm.root  # the loop of ClusterModel's _approximate_predict, in plain Python
        while pc > cm.root:
            parent = cm.up_parent[pc - cm.root]
            if parent < 0 or not cm.up_lambda[pc - cm.root] >= lam:
                break
            pc = int(parent)
        climbs = born[node] >= lam
        steps = int(np.argmin(climbs)) if not climbs.all() else len(climbs)
        assert chain[node, steps] + cm.root == pc


def test_the_node_takes_classifier_onnx_as_its_model(exported, shipped, held_out, tmp_path):
    from semnav.errors import ConfigError
    from semnav.io.ros2_node import load_classifier

    folder, _ = exported
    clf = load_classifier(str(folder / "classifier.onnx"))
    assert isinstance(clf, OnnxClassifier) and clf.spec == shipped.spec
    np.testing.assert_array_equal(clf.predict(held_out[:50]).behaviour, shipped.predict(held_out[:50]).behaviour)
    with pytest.raises(ConfigError, match="does not exist"):
        load_classifier(str(tmp_path / "none.onnx"))
    assert load_classifier("") is None  # the shipped model
