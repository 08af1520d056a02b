"""The live behaviour classifier (paper III-B/C): scan -> encoder mean -> HDBSCAN cluster
(approximate_predict, with a nearest-cluster fallback for noise) -> vocabulary label.

A model is a folder (DESIGN.md section 5):

    manifest.json     kind "perception", format version, config, ScanSpec, vocabulary,
                      autoencoder or VAE, training data hash, metrics, rebuild command
    vae.safetensors   encoder and decoder weights (torch state_dict names, float32)
    clusters.npz      the HDBSCAN arrays (fitted embeddings, core distances, condensed
                      tree, fitted labels); the library's objects are rebuilt from them
    label_map.json    cluster -> label, editable; an edited file is honoured

Nothing is pickled; predicting needs numpy and numba only (no torch).
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from semnav.artifacts import (ArtifactError, one_line, artifact_file, load_npz, load_safetensors, read_manifest,
                              write_manifest)
from semnav.errors import SemnavError
from semnav.perception.clusters import ClusterModel
from semnav.perception.config import PerceptionConfig
from semnav.perception.encoder import NumpyEncoder, vae_shapes
from semnav.perception.labelmap import UNKNOWN, UNKNOWN_ID, LabelMap
from semnav.sensors.scan import ScanSpec
from semnav.vocabulary import BEHAVIOURS

KIND = "perception"
FORMAT_VERSION = 1
FILES = ("manifest.json", "vae.safetensors", "clusters.npz", "label_map.json")
_NAMES = np.array(list(BEHAVIOURS) + [UNKNOWN], dtype=object)  # index -1 -> "unknown"


class ScanError(SemnavError, ValueError):
    """A scan that does not match the model's ScanSpec."""


@dataclass(frozen=True)
class Prediction:
    """What the classifier says about one scan (scalars) or a batch (arrays of shape (N,)).

    label: behaviour name or "unknown"; behaviour: its vocabulary id (-1 unknown);
    confidence: HDBSCAN membership probability in [0, 1] (0 for a noise scan, also when
    it fell back to its nearest cluster); cluster: HDBSCAN cluster id (-1 none);
    noise: True where approximate_predict said noise (the cluster, if any, is the fallback).
    """

    label: str | np.ndarray
    behaviour: int | np.ndarray
    confidence: float | np.ndarray
    cluster: int | np.ndarray
    noise: bool | np.ndarray


class BehaviorClassifier:
    """`BehaviorClassifier.load(folder).predict(scans)`: label, confidence and cluster for
    one scan (n_beams,) or a batch (N, n_beams) of raw ranges in metres (REP-117 values
    allowed)."""

    def __init__(self, spec: ScanSpec, config: PerceptionConfig, weights: dict[str, np.ndarray],
                 clusters: ClusterModel, label_map: LabelMap, manifest: dict | None = None) -> None:
        self.spec = spec
        self.config = config
        self.weights = weights
        self.encoder = NumpyEncoder(weights, spec.n_beams, config.vae)
        self.clusters = clusters
        self.label_map = label_map
        self.manifest = manifest or {}

    # --- prediction -----------------------------------------------------------------
    @property
    def uses_mask(self) -> bool:
        """True for a model that reads the scan's validity mask (issue 16): unseen and
        invalid beams are marked, not read as free space."""
        return self.config.vae.mask_channel

    def normalise(self, scans: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """REP-117 sanitising (ScanSpec.sanitize) and r / range_max; a clear error for a
        scan of the wrong shape. `valid` (same shape, bool) marks further beams as not seen:
        a one-channel model reads them as NaN readings (`invalid_fill`) as before; for a
        mask-channel model use `inputs`."""
        scans = self._checked(scans)
        if valid is not None:
            scans = np.where(np.asarray(valid, dtype=bool), scans, np.nan)
        return self.spec.sanitize(scans) / self.spec.range_max

    def inputs(self, scans: np.ndarray, valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """What the encoder reads: (x, mask). A mask-channel model gets the scan contract's
        ranges / range_max with invalid beams zeroed, and the contract's validity mask
        (AND `valid`); a one-channel model gets `normalise` and no mask."""
        if not self.uses_mask:
            return self.normalise(scans, valid), None
        from semnav.perception.dataset import normalise_masked

        x, m = normalise_masked(self._checked(scans), self.spec, valid)
        return x.astype(np.float64), m.astype(np.float64)

    def _checked(self, scans: np.ndarray) -> np.ndarray:
        scans = np.asarray(scans)
        if scans.ndim not in (1, 2) or scans.shape[-1] != self.spec.n_beams:
            raise ScanError(f"scan has shape {scans.shape}; this model expects ({self.spec.n_beams},) or "
                            f"(N, {self.spec.n_beams}) ranges for {self.spec}")
        return scans

    def embed(self, scans: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """(N, D) float64 embeddings (the encoder mean) of raw scans; `valid` (bool, like
        `scans`) marks the beams the sensor saw (None: as the readings say)."""
        x, m = self.inputs(scans, valid)
        return self.encoder(np.atleast_2d(x), None if m is None else np.atleast_2d(m))

    def predict(self, scans: np.ndarray, valid: np.ndarray | None = None) -> Prediction:
        """Labels of one scan (n_beams,) or a batch (N, n_beams); `valid` (bool, the same
        shape) marks the beams the sensor covers, e.g. `ScanSpec.fov_mask` of a 270-degree
        scanner. Unseen beams can equally come as NaN readings."""
        single = np.asarray(scans).ndim == 1
        z = self.embed(scans, valid)
        cluster, prob = self.clusters.approximate_predict(z)
        noise = cluster < 0
        if noise.any():
            nearest, dist = self.clusters.nearest_cluster(z[noise])
            cluster[noise] = np.where(dist <= self.clusters.fallback_radius, nearest, -1)
        behaviour = self.label_map(cluster)
        label = _NAMES[behaviour]
        if single:
            return Prediction(str(label[0]), int(behaviour[0]), float(prob[0]), int(cluster[0]), bool(noise[0]))
        return Prediction(label, behaviour, prob, cluster, noise)

    # --- storage --------------------------------------------------------------------
    def save(self, folder: str | Path, **manifest_fields) -> dict:
        """Write the model folder's files into an existing folder (use staged_folder)."""
        from safetensors.numpy import save_file

        folder = Path(folder)
        save_file({k: np.ascontiguousarray(v) for k, v in self.weights.items()}, str(folder / "vae.safetensors"))
        arrays = self.clusters.arrays()
        arrays["data"] = arrays["data"].astype(np.float32)  # fitted on float32-exact values: lossless
        np.savez_compressed(folder / "clusters.npz", **arrays)
        self.label_map.save(folder / "label_map.json")
        fields = {**self.manifest, **manifest_fields}
        fields.update(config=self.config.to_dict(), scan_spec=self.spec.to_dict(), vocabulary=list(BEHAVIOURS),
                      model=self.config.vae.kind, beta=self.config.vae.beta,
                      clusters={"n_clusters": self.clusters.n_clusters, "min_samples": self.clusters.min_samples,
                                "min_cluster_size": self.clusters.min_cluster_size,
                                "fallback_radius": self.clusters.fallback_radius})
        for k in ("kind", "format_version", "libraries"):
            fields.pop(k, None)
        self.manifest = write_manifest(folder, KIND, FORMAT_VERSION, **fields)
        return self.manifest

    @classmethod
    def load(cls, folder: str | Path) -> "BehaviorClassifier":
        """Load a model folder, checking every file before any of it is used (issue 17): the
        manifest's kind, version and fields, every VAE tensor's name, shape and finiteness,
        the cluster arrays' consistency and the label map. A bad folder raises an
        ArtifactError naming the file and the problem; no symlink out of the folder is read."""
        folder = Path(folder)
        manifest = read_manifest(folder, KIND, FORMAT_VERSION)
        where = folder / "manifest.json"
        try:
            spec = ScanSpec.from_dict(manifest["scan_spec"])
            config = PerceptionConfig.from_dict(manifest["config"])
            cl = manifest["clusters"]
            shapes = vae_shapes(spec.n_beams, config.vae)
            min_samples, min_cluster_size = _int_field(cl, "min_samples"), _int_field(cl, "min_cluster_size")
            radius = cl["fallback_radius"]
            if min_samples < 1 or min_cluster_size < 2:
                raise ValueError(f"clusters min_samples {min_samples} must be >= 1 and min_cluster_size "
                                 f"{min_cluster_size} >= 2")
            if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius >= 0:
                raise ValueError(f"clusters fallback_radius must be a number >= 0 (inf allowed), got {radius!r}")
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise ArtifactError(f"{where} is corrupt: missing or bad field {one_line(e)}") from e
        path = artifact_file(folder, "vae.safetensors")
        weights = load_safetensors(path, shapes, shapes_from="the config in manifest.json")
        path = artifact_file(folder, "clusters.npz")
        arrays = load_npz(path)
        try:
            clusters = ClusterModel.from_arrays(arrays, min_samples, min_cluster_size, radius)
        except SemnavError as e:
            raise ArtifactError(f"{path}: {e}") from e
        if clusters.data.shape[1] != config.vae.latent_dim:
            raise ArtifactError(f"{path}: embeddings are {clusters.data.shape[1]}-D, the VAE's latent is "
                                f"{config.vae.latent_dim}-D")
        label_map = LabelMap.load(artifact_file(folder, "label_map.json"), clusters.n_clusters)
        return cls(spec, config, weights, clusters, label_map, manifest)

    @classmethod
    def load_default(cls) -> "BehaviorClassifier":
        """The perception model shipped in semnav/models/perception/."""
        return cls.load(default_model_path())


def _int_field(d: dict, key: str) -> int:
    value = d[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{key!r} must be an integer, got {value!r}")
    return value


def default_model_path() -> Path:
    return Path(str(resources.files("semnav") / "models" / "perception"))


def default_classifier() -> BehaviorClassifier:
    """The shipped default perception model (for `semnav demo` and the navigator)."""
    return BehaviorClassifier.load_default()


class BehaviourSmoother:
    """Temporal smoothing of the classifier's labels for the navigator.

    method "mode": the most frequent label of the last `window` steps, ignoring "unknown"
    (ties go to the most recent). method "hysteresis": keep the current label until a new
    one has been seen `window` steps in a row ("unknown" never switches and does not break
    a run). Before any known label, both return "unknown".
    """

    def __init__(self, window: int = 5, method: str = "mode") -> None:
        if window < 1:
            raise SemnavError(f"BehaviourSmoother window must be >= 1 step, got {window}")
        if method not in ("mode", "hysteresis"):
            raise SemnavError(f"BehaviourSmoother method must be 'mode' or 'hysteresis', got {method!r}")
        self.window, self.method = window, method
        self.reset()

    def reset(self) -> None:
        self.history: deque[str] = deque(maxlen=self.window)
        self.current = UNKNOWN
        self._candidate, self._run = UNKNOWN, 0

    def update(self, label: str) -> str:
        """Feed this step's label; returns the smoothed label."""
        if self.method == "mode":
            self.history.append(label)
            known = [x for x in self.history if x != UNKNOWN]
            if known:
                counts = Counter(known)
                top = max(counts.values())
                self.current = next(x for x in reversed(known) if counts[x] == top)
            return self.current
        if label == UNKNOWN:
            return self.current
        if self.current == UNKNOWN:
            self.current = label
        if label == self.current:
            self._candidate, self._run = UNKNOWN, 0
        elif label == self._candidate:
            self._run += 1
        else:
            self._candidate, self._run = label, 1
        if self._run >= self.window:
            self.current, self._candidate, self._run = label, UNKNOWN, 0
        return self.current


__all__ = ["BehaviorClassifier", "BehaviourSmoother", "Prediction", "ScanError", "default_classifier",
           "UNKNOWN", "UNKNOWN_ID"]
