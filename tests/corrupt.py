"""Bad model folders for the load-time checks (issue 17, point 2): each case copies a shipped
model folder and breaks one thing in it, the way a careful user's accident or a hostile file
would. Shared by test_artifacts_checked.py (the Python API) and test_cli_fuzz.py (the CLI)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file, save_file

from semnav.perception.classifier import default_model_path

POLICY = Path(default_model_path()).parent / "policy" / "bridge"


def _edit_tensors(path: Path, edit) -> None:
    tensors = load_file(str(path))
    edit(tensors)
    save_file(tensors, str(path))


def _set(name: str, value: float):
    def edit(t):
        t[name] = t[name].copy()
        t[name].flat[0] = value
    return edit


def _reshape(name: str):
    def edit(t):
        t[name] = np.ascontiguousarray(t[name].reshape(-1)[:-1])
    return edit


def _drop(name: str):
    return lambda t: t.pop(name)


def _extra(t):
    t["surplus.weight"] = np.zeros(3, np.float32)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _binary(path: Path) -> None:
    path.write_bytes(bytes(range(256)) * 4)


def _symlink_out(path: Path) -> None:
    outside = path.parent.parent / f"outside_{path.name}"
    shutil.copy(path, outside)
    path.unlink()
    path.symlink_to(outside)


def _json(path: Path, edit) -> None:
    doc = json.loads(path.read_text())
    doc = edit(doc)
    path.write_text(json.dumps(doc))


def _manifest_set(*keys, value):
    def edit(doc):
        d = doc
        for k in keys[:-1]:
            d = d[k]
        if value is KeyError:
            del d[keys[-1]]
        else:
            d[keys[-1]] = value
        return doc
    return lambda p: _json(p, edit)


def _edit_npz(path: Path, edit) -> None:
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    edit(arrays)
    np.savez_compressed(path, **arrays)


def _npz_set(name: str, fn):
    def edit(a):
        a[name] = fn(a[name].copy())
    return lambda p: _edit_npz(p, edit)


def _nan_first(a):
    a.flat[0] = np.nan
    return a


def _tree_cycle(a):
    row = int(np.flatnonzero(a["tree_size"] > 1)[0])  # a cluster row made its own parent's parent
    a["tree_child"] = a["tree_child"].copy()
    a["tree_child"][row] = a["tree_parent"][row]


# (case id, file in the folder, how to break it, a word the one-line error must contain)
PERCEPTION_CASES = [
    ("vae-nan-weight", "vae.safetensors", lambda p: _edit_tensors(p, _set("enc_fc.weight", np.nan)), "NaN"),
    ("vae-inf-weight", "vae.safetensors", lambda p: _edit_tensors(p, _set("enc_out.bias", np.inf)), "infinite"),
    ("vae-nan-decoder", "vae.safetensors", lambda p: _edit_tensors(p, _set("dec_fc.weight", np.nan)), "NaN"),
    ("vae-truncated", "vae.safetensors", _truncate, "truncated"),
    ("vae-zero-bytes", "vae.safetensors", _empty, "empty"),
    ("vae-binary", "vae.safetensors", _binary, "not a safetensors"),
    ("vae-wrong-shape", "vae.safetensors", lambda p: _edit_tensors(p, _reshape("enc_fc.weight")), "shape"),
    ("vae-missing-tensor", "vae.safetensors", lambda p: _edit_tensors(p, _drop("enc_out.bias")), "lacks"),
    ("vae-extra-tensor", "vae.safetensors", lambda p: _edit_tensors(p, _extra), "unexpected"),
    ("vae-symlink-out", "vae.safetensors", _symlink_out, "symlink"),
    ("vae-is-a-folder", "vae.safetensors", lambda p: (p.unlink(), p.mkdir()), "not a file"),
    ("vae-missing", "vae.safetensors", lambda p: p.unlink(), "missing"),
    ("manifest-list", "manifest.json", lambda p: p.write_text("[1, 2]"), "JSON object"),
    ("manifest-binary", "manifest.json", _binary, "corrupt"),
    ("manifest-not-json", "manifest.json", lambda p: p.write_text("{kind: perception"), "corrupt"),
    ("manifest-kind", "manifest.json", _manifest_set("kind", value="transition_policy"), "expected 'perception'"),
    ("manifest-version", "manifest.json", _manifest_set("format_version", value=99), "format version"),
    ("manifest-no-scan-spec", "manifest.json", _manifest_set("scan_spec", value=KeyError), "scan_spec"),
    ("manifest-bad-scan-spec", "manifest.json", _manifest_set("scan_spec", value=[36]), "corrupt"),
    ("manifest-latent", "manifest.json", _manifest_set("config", "vae", "latent_dim", value=8), "expected (16, 64) by"),
    ("manifest-beams", "manifest.json", _manifest_set("scan_spec", "n_beams", value=10 ** 9), "shape"),
    ("manifest-min-samples-0", "manifest.json", _manifest_set("clusters", "min_samples", value=0), "min_samples"),
    ("manifest-min-samples-str", "manifest.json", _manifest_set("clusters", "min_samples", value="3"),
     "min_samples"),
    ("manifest-radius-nan", "manifest.json", _manifest_set("clusters", "fallback_radius", value="nan"),
     "fallback_radius"),
    ("manifest-symlink-out", "manifest.json", _symlink_out, "symlink"),
    ("clusters-truncated", "clusters.npz", _truncate, "not an npz"),
    ("clusters-zero-bytes", "clusters.npz", _empty, "not an npz"),
    ("clusters-binary", "clusters.npz", _binary, "not an npz"),
    ("clusters-nan-data", "clusters.npz", _npz_set("data", _nan_first), "NaN"),
    ("clusters-nan-core", "clusters.npz", _npz_set("core", _nan_first), "core"),
    ("clusters-negative-core", "clusters.npz", _npz_set("core", lambda a: -a), "core"),
    ("clusters-wrong-dim", "clusters.npz", _npz_set("data", lambda a: np.ascontiguousarray(a[:, :8])), "8-D"),
    ("clusters-labels-skip", "clusters.npz", _npz_set("labels", lambda a: np.where(a == 3, 4, a)), "skips"),
    ("clusters-labels-below", "clusters.npz", _npz_set("labels", lambda a: np.where(a == -1, -5, a)), "below -1"),
    ("clusters-tree-cycle", "clusters.npz", lambda p: _edit_npz(p, _tree_cycle), "acyclic"),
    ("clusters-tree-out-of-range", "clusters.npz", _npz_set("tree_parent", lambda a: a - 5), "root"),
    ("clusters-tree-short", "clusters.npz", _npz_set("tree_lambda", lambda a: a[:-1]), "length"),
    ("clusters-lambda-nan", "clusters.npz", _npz_set("tree_lambda", _nan_first), "NaN"),
    ("clusters-text-labels", "clusters.npz", _npz_set("labels", lambda a: a.astype(str)), "dtype"),
    ("clusters-missing-array", "clusters.npz", lambda p: _edit_npz(p, lambda a: a.pop("core")), "lack"),
    ("clusters-symlink-out", "clusters.npz", _symlink_out, "symlink"),
    ("label-map-binary", "label_map.json", _binary, "corrupt"),
    ("label-map-list", "label_map.json", lambda p: p.write_text("[]"), "corrupt"),
    ("label-map-missing-cluster", "label_map.json",
     lambda p: _json(p, lambda d: {**d, "clusters": d["clusters"][1:]}), "missing [0]"),
    ("label-map-bad-label", "label_map.json",
     lambda p: _json(p, lambda d: {**d, "clusters": [{**d["clusters"][0], "label": "lava"}] + d["clusters"][1:]}),
     "lava"),
    ("label-map-symlink-out", "label_map.json", _symlink_out, "symlink"),
]

POLICY_CASES = [
    ("actor-nan-weight", "actor.safetensors", lambda p: _edit_tensors(p, _set("mean.weight", np.nan)), "NaN"),
    ("actor-inf-weight", "actor.safetensors", lambda p: _edit_tensors(p, _set("encoder.q.bias", -np.inf)),
     "infinite"),
    ("actor-nan-log-std", "actor.safetensors", lambda p: _edit_tensors(p, _set("log_std", np.nan)), "NaN"),
    ("actor-truncated", "actor.safetensors", _truncate, "truncated"),
    ("actor-zero-bytes", "actor.safetensors", _empty, "empty"),
    ("actor-binary", "actor.safetensors", _binary, "not a safetensors"),
    ("actor-wrong-shape", "actor.safetensors", lambda p: _edit_tensors(p, _reshape("mean.weight")), "shape"),
    ("actor-missing-tensor", "actor.safetensors", lambda p: _edit_tensors(p, _drop("mean.bias")), "lacks"),
    ("actor-extra-tensor", "actor.safetensors", lambda p: _edit_tensors(p, _extra), "unexpected"),
    ("actor-symlink-out", "actor.safetensors", _symlink_out, "symlink"),
    ("actor-missing", "actor.safetensors", lambda p: p.unlink(), "missing"),
    ("policy-manifest-list", "manifest.json", lambda p: p.write_text("[]"), "JSON object"),
    ("policy-manifest-kind", "manifest.json", _manifest_set("kind", value="perception"), "expected 'transition"),
    ("policy-manifest-version", "manifest.json", _manifest_set("format_version", value=2), "format version"),
    ("policy-manifest-no-config", "manifest.json", _manifest_set("config", value=KeyError), "config"),
    ("policy-manifest-bad-env", "manifest.json", _manifest_set("config", "env", value=7), "config"),
    ("policy-manifest-width", "manifest.json", _manifest_set("config", "width", value=10 ** 9), "width"),
    ("policy-manifest-beams", "manifest.json", _manifest_set("config", "env", "spec", "n_beams", value=10 ** 9),
     "observation"),
]


def broken_copy(source: Path, dest: Path, name: str, breaker) -> Path:
    """A copy of the model folder `source` at `dest` with `name` broken by `breaker`."""
    shutil.copytree(source, dest, ignore=shutil.ignore_patterns("*.png"))
    breaker(dest / name)
    return dest
