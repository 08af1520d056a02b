"""Models checked at load (issue 17, point 2): every broken perception or policy folder is
refused with one line naming the file and the problem, before any of it reaches numba or torch."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from corrupt import PERCEPTION_CASES, POLICY, POLICY_CASES, broken_copy

from semnav.artifacts import ArtifactError
from semnav.errors import SemnavError
from semnav.perception.classifier import BehaviorClassifier, default_model_path
from semnav.policy.inference import TransitionPolicy


def _refused(load, folder, name, word):
    with pytest.raises(SemnavError) as info:
        load(folder)
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert name in msg, f"the error does not name {name}: {msg}"
    assert word.lower() in msg.lower(), f"the error does not say {word!r}: {msg}"
    return msg


@pytest.mark.parametrize("case, name, breaker, word", PERCEPTION_CASES, ids=[c[0] for c in PERCEPTION_CASES])
def test_broken_perception_folder_is_refused_naming_the_file(case, name, breaker, word, tmp_path):
    folder = broken_copy(default_model_path(), tmp_path / "model", name, breaker)
    _refused(BehaviorClassifier.load, folder, name, word)


@pytest.mark.parametrize("case, name, breaker, word", POLICY_CASES, ids=[c[0] for c in POLICY_CASES])
def test_broken_policy_folder_is_refused_naming_the_file(case, name, breaker, word, tmp_path):
    folder = broken_copy(POLICY, tmp_path / "policy", name, breaker)
    _refused(TransitionPolicy.load, folder, name, word)


def test_intact_copies_load_and_a_symlink_inside_the_folder_is_followed(tmp_path):
    folder = broken_copy(default_model_path(), tmp_path / "model", "vae.safetensors",
                         lambda p: (p.rename(p.with_name("weights.bin")), p.symlink_to("weights.bin")))
    clf = BehaviorClassifier.load(folder)
    assert clf.predict(np.full(36, 5.0)).label == BehaviorClassifier.load_default().predict(np.full(36, 5.0)).label
    TransitionPolicy.load(broken_copy(POLICY, tmp_path / "policy", "manifest.json", lambda p: None))


def test_vae_shapes_are_the_torch_models_state_dict():
    from semnav.perception.config import VAEConfig
    from semnav.perception.encoder import vae_shapes
    from semnav.perception.vae import ConvVAE

    for cfg in (VAEConfig(), VAEConfig(channels=(8, 8), hidden=32, latent_dim=4, label_weight=0.0),
                VAEConfig(channels=(4, 6, 8, 10), kernel=3, hidden=7, latent_dim=3)):
        model = ConvVAE(48, cfg)
        assert vae_shapes(48, cfg) == {k: tuple(v.shape) for k, v in model.state_dict().items()}


def test_checkpoint_run_folder_is_checked(tmp_path):
    from semnav.policy.dgppo import DGPPOConfig, Trainer

    run = tmp_path / "run"
    Trainer(DGPPOConfig(seed=1), run, progress=False).save_checkpoint()
    assert TransitionPolicy.load_any(run).landmark == "bridge"
    state = run / "checkpoint" / "state.safetensors"
    intact = state.read_bytes()
    state.write_bytes(intact[:1000])
    _refused(TransitionPolicy.load_any, run, "state.safetensors", "truncated")
    state.write_bytes(intact)
    meta = run / "checkpoint" / "state.json"
    meta.write_text(json.dumps({"iteration": 0}))
    _refused(TransitionPolicy.load_any, run, "state.json", "config")
    meta.write_bytes(b"\xff\xfe\x00")
    _refused(TransitionPolicy.load_any, run, "state.json", "corrupt")


def test_non_finite_embeddings_never_reach_the_compiled_search():
    """A NaN weight used to make a NaN embedding, and numba's search then read out of bounds
    (SIGSEGV). Non-finite rows are noise now, the finite rows keep their answers."""
    clusters = BehaviorClassifier.load_default().clusters
    z = clusters.data[:4].copy()
    want = clusters.approximate_predict(z)
    z[1, 3], z[2, 0] = np.nan, np.inf
    labels, probs = clusters.approximate_predict(z)
    assert labels[1] == labels[2] == -1 and probs[1] == probs[2] == 0.0
    assert np.array_equal(labels[[0, 3]], want[0][[0, 3]])
    cluster, dist = clusters.nearest_cluster(z)
    assert cluster[1] == -1 and np.isinf(dist[2]) and cluster[0] >= 0
    with pytest.raises(SemnavError, match="16-D"):
        clusters.approximate_predict(np.zeros((2, 8)))


def test_artifact_error_is_a_one_line_semnav_error(tmp_path):
    folder = tmp_path / "m"
    shutil.copytree(default_model_path(), folder)
    (folder / "manifest.json").write_text('{"kind": "perception",\n "format_version": ')
    with pytest.raises(ArtifactError) as info:
        BehaviorClassifier.load(folder)
    assert "\n" not in str(info.value) and isinstance(info.value, SemnavError)
