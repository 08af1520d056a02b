"""ONNX export (issue 7, part 7; issue 18, part 6) of the whole behaviour classifier, the
perception encoder and the policy's actor, for robots that run onnxruntime instead of
Python + torch. Needs the `onnx` extra.

classifier.onnx: the whole of `BehaviorClassifier.predict` in one graph, so that a robot
needs only onnxruntime and numpy: input "ranges" (batch, n_beams) float32 m (REP-117
values allowed), outputs "embedding" (batch, latent), "cluster", "confidence", "noise"
and "behaviour" (batch,) (see CLASSIFIER_OUTPUTS); the vocabulary that "behaviour"
indexes, the ScanSpec and the outputs' meanings are in the file's metadata
(`semnav.vocabulary`, `semnav.scan_spec`, `semnav.outputs`). The fitted HDBSCAN arrays,
the condensed tree (as dense ancestor tables) and the label map are constants in the graph;
`OnnxClassifier` runs it. An edited label_map.json needs a new export.

encoder.onnx: input "ranges" (B, n_beams) float32 in metres (REP-117 values allowed:
NaN -> the ScanSpec's invalid fill, +inf -> range_max, -inf -> 0, then clipped; for a
mask-channel model, NaN, -inf, negative and beyond-range readings are invalid beams, read
through the validity mask the graph builds, as the live classifier does), output
"embedding" (B, latent_dim): the VAE encoder mean, the vector the HDBSCAN clusters were
fitted on. actor_<landmark>.onnx: input "observation" (B, obs_dim) float32 (the layout of
`semnav.policy.observation.build_observation`), output "action" (B, 2): the policy's
deterministic action, body-frame acceleration / accel_max in [-1, 1]
(`TransitionPolicy.act_body`; multiply by accel_max and rotate by the yaw for the
world-frame command). Each export is checked against torch with onnxruntime, and the
largest difference is recorded in DIR/manifest.json.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from semnav.errors import SemnavError

KIND = "onnx-export"
FORMAT_VERSION = 1
OPSET = 17


def _torch():
    import torch

    return torch


def _require_onnx():
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError as e:
        raise SemnavError("ONNX export needs onnx and onnxruntime: pip install 'semnav[onnx]'") from e


def encoder_module(classifier):
    """torch module: raw ranges (B, n_beams) m -> encoder mean (B, D), from a
    BehaviorClassifier's weights (sanitising and r / range_max inside the graph).

    A one-channel model reads `ScanSpec.sanitize` (NaN -> the invalid fill, +inf ->
    range_max, -inf -> 0, clipped). A mask-channel model (issue 16) reads what
    `BehaviorClassifier.inputs` gives it: the scan contract's validity mask, built in the
    graph from the readings (+inf and finite ranges in [0, range_max] valid; NaN, -inf,
    negative and beyond-range invalid), and r / range_max on the valid beams, 0 elsewhere.
    A sensor's unseen beams therefore come as NaN, as `semnav ingest` writes them."""
    torch = _torch()
    from semnav.perception.vae import ConvVAE, load_state_arrays

    spec = classifier.spec
    vae = load_state_arrays(ConvVAE(spec.n_beams, classifier.config.vae), classifier.weights).eval()
    fill = spec.range_max if spec.invalid_fill is None else spec.invalid_fill
    masked = bool(classifier.config.vae.mask_channel)

    class Encoder(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.vae = vae

        def forward(self, ranges):
            if masked:
                inf = torch.isinf(ranges)
                finite = ~(inf | torch.isnan(ranges))
                valid = (inf & (ranges > 0)) | (finite & (ranges >= 0.0) & (ranges <= spec.range_max))
                r = torch.where(finite, ranges, torch.full_like(ranges, spec.range_max))  # +inf: range_max
                x = torch.where(valid, torch.clamp(r, 0.0, spec.range_max) / spec.range_max,
                                torch.zeros_like(ranges))
                return self.vae.encode(x, valid.to(ranges.dtype))[0]
            r = torch.where(torch.isnan(ranges), torch.full_like(ranges, fill), ranges)
            r = torch.clamp(r, 0.0, spec.range_max) / spec.range_max  # clamp maps +-inf to the bounds
            return self.vae.encode(r)[0]

    return Encoder().eval()


# Outputs of classifier.onnx, in order: (name, shape, meaning).
CLASSIFIER_OUTPUTS = (
    ("embedding", ["batch", "latent"], "VAE encoder mean, float64 (the float32 encoder's output, cast)"),
    ("cluster", ["batch"], "HDBSCAN cluster id, int64; -1 none (noise beyond the fallback radius)"),
    ("confidence", ["batch"], "HDBSCAN membership probability in [0, 1], float64; 0 for a noise scan"),
    ("noise", ["batch"], "bool: approximate_predict said noise (cluster is then the nearest-cluster fallback)"),
    ("behaviour", ["batch"], "vocabulary id, int64 (index into the manifest's vocabulary); -1 unknown"),
)


def ancestor_tables(clusters) -> tuple[np.ndarray, np.ndarray]:
    """The condensed tree's upward walks as two dense tables, so that the walk is a
    gather and a count instead of a loop (ONNX graphs have no data-dependent loops here):

    chain[node, j]: the j-th node on the way up from `node` (j = 0 is the node itself),
    the root repeated past it; born[node, j]: the lambda at which chain[node, j] split from
    its parent (`up_lambda`), -inf at the root and past it, so the walk never leaves the root.

    `ClusterModel.approximate_predict` steps from node pc to its parent while pc is not the
    root and up_lambda[pc] >= lambda; the number of steps taken is the length of the run
    of born[pc, :] >= lambda from j = 0, and the node reached is chain[pc, steps]."""
    n_nodes = len(clusters.up_parent)
    root = clusters.root
    chains = []
    for node in range(n_nodes):
        chain, pc = [node], node
        while pc > 0 and clusters.up_parent[pc] >= 0:  # node index 0 is the root (id root)
            pc = int(clusters.up_parent[pc]) - root
            chain.append(pc)
        chains.append(chain)
    depth = max(len(c) for c in chains)
    chain = np.zeros((n_nodes, depth), dtype=np.int64)  # padded with the root (index 0)
    born = np.full((n_nodes, depth), -np.inf)
    for node, c in enumerate(chains):
        chain[node, :len(c)] = c
        born[node, :len(c)] = clusters.up_lambda[c]
        born[node, len(c) - 1:] = -np.inf  # the root: never step past it
    return chain, born


def classifier_module(classifier):
    """torch module: raw ranges (B, n_beams) m -> the five CLASSIFIER_OUTPUTS, the whole of
    `BehaviorClassifier.predict`: the encoder (float32, as `encoder_module`), then in
    float64 the cluster assignment of `ClusterModel.approximate_predict` (hdbscan 0.8's
    algorithm, see semnav.perception.clusters) with the nearest-cluster fallback for noise,
    and the label map. The nearest-neighbour search is brute force over the fitted points
    (a (B, n_fit) distance matrix: about 130 kB per scan for the shipped model)."""
    torch = _torch()
    cm = classifier.clusters
    encoder = encoder_module(classifier)
    chain, born = ancestor_tables(cm)
    clustered = cm.labels >= 0
    table = np.asarray(classifier.label_map.table, dtype=np.int64)  # cluster id -> behaviour id; last: cluster -1
    k, ms = 2 * cm.min_samples, cm.min_samples
    big = float(np.finfo(np.float64).max)

    def t(a, dtype):
        return torch.as_tensor(np.ascontiguousarray(a), dtype=dtype)

    class Classifier(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.encoder = encoder
            f64, i64 = torch.float64, torch.int64
            self.register_buffer("data", t(cm.data, f64))  # (M, D)
            self.register_buffer("sq", t(np.sum(cm.data ** 2, axis=1), f64))  # (M,)
            self.register_buffer("core", t(cm.core, f64))
            self.register_buffer("leaf", t(cm.point_parent - cm.root, i64))  # node index of each point
            self.register_buffer("fell", t(cm.point_lambda, f64))  # lambda at which each point left it
            self.register_buffer("chain", t(chain, i64))
            self.register_buffer("born", t(born, f64))
            self.register_buffer("node_label", t(cm.node_label, i64))
            self.register_buffer("node_max", t(cm.node_max_lambda, f64))
            self.register_buffer("not_clustered", t(np.where(clustered, 0.0, np.inf), f64))
            self.register_buffer("labels", t(cm.labels, i64))
            self.register_buffer("table", t(table, i64))  # cluster id -> behaviour id; last entry: cluster -1

        def forward(self, ranges):
            z = self.encoder(ranges).to(torch.float64)  # (B, D)
            # Squared distances to every fitted point, >= 0 against rounding.
            d2 = torch.clamp((z * z).sum(1, keepdim=True) - 2.0 * z @ self.data.T + self.sq, min=0.0)
            nd2, ni = torch.topk(d2, k, dim=1, largest=False, sorted=True)  # (B, k) nearest first
            nd = torch.sqrt(nd2)
            point_core = nd[:, ms:ms + 1]
            mreach = torch.maximum(torch.maximum(self.core[ni], point_core), nd)
            j = torch.argmin(mreach, dim=1, keepdim=True)  # the first minimum, as the library's loop
            best = torch.gather(mreach, 1, j)[:, 0]
            nn = torch.gather(ni, 1, j)[:, 0]
            lam = torch.where(best > 0, 1.0 / torch.clamp(best, min=1e-300), torch.full_like(best, big))
            pc = self.leaf[nn]
            climbs = self.born[pc] >= lam[:, None]  # (B, depth)
            run = (torch.cumsum((~climbs).to(torch.int64), dim=1) == 0).to(torch.int64).sum(1)
            steps = torch.where(self.fell[nn] > lam, run, torch.zeros_like(run))
            node = torch.gather(self.chain[pc], 1, steps[:, None])[:, 0]
            cluster = self.node_label[node]
            ml = self.node_max[node]
            prob = torch.where(ml > 0, torch.minimum(ml, lam) / torch.where(ml > 0, ml, torch.ones_like(ml)),
                               torch.ones_like(ml))
            noise = cluster < 0
            prob = torch.where(noise, torch.zeros_like(prob), prob)
            # Nearest clustered fit point for noise scans, kept within the fallback radius.
            near = torch.argmin(d2 + self.not_clustered, dim=1)
            near_d = torch.sqrt(torch.gather(d2, 1, near[:, None])[:, 0])
            fallback = torch.where(near_d <= cm.fallback_radius, self.labels[near], torch.full_like(near, -1))
            cluster = torch.where(noise, fallback, cluster)
            index = torch.where(cluster < 0, torch.full_like(cluster, len(table) - 1), cluster)
            return z, cluster, prob, noise, self.table[index]

    return Classifier().eval()


def actor_module(policy):
    """torch module: packed observation (B, obs_dim) -> the policy's deterministic action
    (B, 2), body-frame acceleration / accel_max clipped to [-1, 1], exactly
    `TransitionPolicy.act_body`."""
    torch = _torch()

    class Mean(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.actor = policy.actor

        def forward(self, observation):
            return torch.clamp(self.actor(observation)[0], -1.0, 1.0)

    return Mean().eval()


def load_policy(folder: str | Path):
    """A `TransitionPolicy` from a policy folder or a training run folder."""
    from semnav.policy.inference import TransitionPolicy

    folder = Path(folder)
    if not folder.is_dir():
        raise SemnavError(f"policy folder {folder} does not exist")
    try:
        return TransitionPolicy.load_any(folder)
    except (OSError, KeyError, TypeError, ValueError, RuntimeError) as e:
        raise SemnavError(f"{folder} is not a readable policy or training run: {e}") from e


def shipped_policies() -> dict:
    """landmark -> TransitionPolicy for each landmark policy shipped in semnav/models/policy/."""
    try:
        from semnav.policy.inference import TransitionPolicy
        from semnav.policy.tasks import LANDMARKS
    except ImportError:
        return {}
    out = {}
    for landmark in LANDMARKS:
        try:
            out[landmark] = TransitionPolicy.load_default(landmark)
        except SemnavError:
            continue  # not shipped (yet)
    return out


def export_module(module, example: np.ndarray, path: Path, input_name: str, output_name: str,
                  dims: dict[str, list] | None = None) -> float:
    """Write `module` as ONNX (dynamic batch; `dims` names each input's and output's sizes,
    see `name_dimensions`) and return the largest |onnxruntime - torch| over `example` (float32)."""
    torch = _torch()
    import onnx
    import onnxruntime as ort

    x = torch.as_tensor(np.asarray(example, dtype=np.float32))
    with torch.inference_mode():
        expected = module(x).numpy()
    # The TorchScript exporter (dynamo=False): the torch.export-based one needs onnxscript,
    # which the onnx extra does not pull in; these small static graphs export the same.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(module, (x,), str(path), input_names=[input_name], output_names=[output_name],
                          dynamic_axes={input_name: {0: "batch"}, output_name: {0: "batch"}}, opset_version=OPSET,
                          dynamo=False)
    if dims:
        name_dimensions(path, dims)
    onnx.checker.check_model(onnx.load(str(path)))
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = session.run([output_name], {input_name: x.numpy()})[0]
    return float(np.max(np.abs(got - expected)))


def name_dimensions(path: Path, dims: dict[str, list]) -> None:
    """Give each named graph input and output its dimensions: a str is a named symbolic
    size (dim_param, "batch"), an int a fixed one; the TorchScript exporter otherwise leaves
    sizes it cannot prove static as anonymous symbols."""
    import onnx

    model = onnx.load(str(path))
    for value in list(model.graph.input) + list(model.graph.output):
        if value.name not in dims:
            continue
        shape = value.type.tensor_type.shape
        want = dims[value.name]
        if len(shape.dim) != len(want):
            raise SemnavError(f"{path.name}: {value.name} has {len(shape.dim)} dimensions, expected {len(want)}")
        for d, w in zip(shape.dim, want):
            d.Clear()
            if isinstance(w, str):
                d.dim_param = w
            else:
                d.dim_value = int(w)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


def export_classifier(classifier, path: Path, example: np.ndarray) -> dict:
    """Write classifier.onnx (`classifier_module`) with its dimensions named and the
    vocabulary, ScanSpec and output meanings in its metadata, and check it against the live
    classifier on `example`. Returns the manifest entry."""
    import json

    import onnx
    import onnxruntime as ort

    torch = _torch()
    from semnav.vocabulary import BEHAVIOURS

    spec, latent = classifier.spec, classifier.config.vae.latent_dim
    module = classifier_module(classifier)
    x = torch.as_tensor(np.asarray(example, dtype=np.float32))
    names = [o[0] for o in CLASSIFIER_OUTPUTS]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(module, (x,), str(path), input_names=["ranges"], output_names=names,
                          dynamic_axes={"ranges": {0: "batch"}, **{n: {0: "batch"} for n in names}},
                          opset_version=OPSET, dynamo=False)
    dims = {"ranges": ["batch", spec.n_beams]}
    dims.update({n: [latent if d == "latent" else d for d in shape] for n, shape, _ in CLASSIFIER_OUTPUTS})
    name_dimensions(path, dims)
    model = onnx.load(str(path))
    meta = {"semnav.vocabulary": json.dumps(list(BEHAVIOURS)), "semnav.scan_spec": json.dumps(spec.to_dict()),
            "semnav.outputs": json.dumps({n: m for n, _, m in CLASSIFIER_OUTPUTS}),
            "semnav.input": "ranges (batch, n_beams) float32 m, REP-117 values allowed (+inf no return, "
                            "-inf too close, NaN invalid); beam i at angle_min + i * 2 pi / n_beams, CCW"
                            + ("; mask channel: NaN, -inf, negative and beyond-range beams are unseen (give a "
                               "sensor's uncovered beams as NaN)" if classifier.config.vae.mask_channel else "")}
    for key, value in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(model, str(path))
    live = classifier.predict(np.asarray(example, dtype=np.float32))
    got = OnnxClassifier(path, spec).predict(np.asarray(example, dtype=np.float32))
    return {"file": path.name, "input": ["ranges", ["batch", spec.n_beams], "m"],
            "outputs": {n: [shape if n != "embedding" else ["batch", latent], m] for n, shape, m in
                        CLASSIFIER_OUTPUTS},
            "behaviour_agreement_vs_live": float(np.mean(got.behaviour == live.behaviour)),
            "cluster_agreement_vs_live": float(np.mean(got.cluster == live.cluster)),
            "checked_on": f"{len(example)} scans of encoder_example", "scan_spec": spec.to_dict(),
            "mask_channel": bool(classifier.config.vae.mask_channel),
            "vocabulary": list(BEHAVIOURS), "model": classifier.manifest.get("command"),
            "onnxruntime": ort.__version__}


class OnnxClassifier:
    """The whole behaviour classifier on onnxruntime and numpy alone (no torch, numba,
    hdbscan or semnav.perception): `OnnxClassifier(path).predict(scans)` returns the same
    `Prediction` fields as `BehaviorClassifier.predict`, for one scan (n_beams,) or a batch
    (N, n_beams) of raw ranges in metres. Batches run in chunks of `chunk` scans (the graph
    holds a (chunk, n_fit) distance matrix)."""

    def __init__(self, path: str | Path, spec=None, chunk: int = 256) -> None:
        import json

        _require_onnx()
        import onnxruntime as ort

        from semnav.sensors.scan import ScanSpec

        options = ort.SessionOptions()
        options.intra_op_num_threads = 1  # one scan per control step: threads cost more than they give
        self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        try:
            self.vocabulary = json.loads(meta["semnav.vocabulary"])
            self.spec = spec if spec is not None else ScanSpec.from_dict(json.loads(meta["semnav.scan_spec"]))
        except KeyError as e:
            raise SemnavError(f"{path} is not a semnav classifier.onnx (no metadata {e}); rerun "
                              f"`semnav export onnx`") from e
        self._names = np.array(list(self.vocabulary) + ["unknown"], dtype=object)  # -1 -> unknown
        self.chunk = int(chunk)

    def run(self, scans: np.ndarray, valid: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The graph's five outputs by name for a (N, n_beams) batch; `valid` (bool, like
        `scans`) marks the beams the sensor saw: the others are given to the graph as NaN
        (as `BehaviorClassifier.predict(scans, valid)` reads them)."""
        x = np.ascontiguousarray(np.atleast_2d(scans), dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.spec.n_beams:
            raise SemnavError(f"scan has shape {np.shape(scans)}; classifier.onnx expects "
                              f"(N, {self.spec.n_beams}) ranges")
        if valid is not None:
            x = np.where(np.atleast_2d(np.asarray(valid, dtype=bool)), x, np.float32(np.nan))
        names = [o[0] for o in CLASSIFIER_OUTPUTS]
        parts = [self.session.run(names, {"ranges": x[i:i + self.chunk]}) for i in range(0, len(x), self.chunk)]
        return {n: np.concatenate([p[k] for p in parts]) for k, n in enumerate(names)}

    def predict(self, scans: np.ndarray, valid: np.ndarray | None = None):
        from semnav.perception.classifier import Prediction

        single = np.asarray(scans).ndim == 1
        out = self.run(scans, valid)
        label = self._names[out["behaviour"]]
        if single:
            return Prediction(str(label[0]), int(out["behaviour"][0]), float(out["confidence"][0]),
                              int(out["cluster"][0]), bool(out["noise"][0]))
        return Prediction(label, out["behaviour"], out["confidence"], out["cluster"], out["noise"])


def encoder_example(spec, n: int = 64, seed: int = 0) -> np.ndarray:
    """Scans to trace and check with: random ranges plus the REP-117 specials."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, spec.range_max * 1.2, (n, spec.n_beams))
    x[0, :3] = [np.inf, -np.inf, np.nan]
    return x.astype(np.float32)


def export_onnx(out: str | Path, classifier=None, policies: dict | None = None,
                why_no_encoder: str = "no perception model (none given and none shipped)") -> dict:
    """Export what is available into the folder `out` (built aside, moved into place):
    the classifier's encoder and each policy (name -> TransitionPolicy) as actor_<name>.onnx.
    Returns the manifest: per network, its file, input/output names and shapes, and the
    largest deviation from torch; `missing` names what could not be exported and why."""
    _require_onnx()
    from semnav.artifacts import staged_folder, write_manifest
    from semnav.policy.observation import obs_dim

    networks, missing = {}, {}
    policies = policies or {}
    with staged_folder(out) as tmp:
        if classifier is not None:
            spec = classifier.spec
            latent = classifier.config.vae.latent_dim
            err = export_module(encoder_module(classifier), encoder_example(spec), tmp / "encoder.onnx",
                                "ranges", "embedding",
                                {"ranges": ["batch", spec.n_beams], "embedding": ["batch", latent]})
            networks["encoder"] = {"file": "encoder.onnx", "input": ["ranges", ["batch", spec.n_beams], "m"],
                                   "output": ["embedding", ["batch", classifier.config.vae.latent_dim]],
                                   "max_abs_error_vs_torch": err, "scan_spec": spec.to_dict(),
                                   "mask_channel": bool(classifier.config.vae.mask_channel),
                                   "model": classifier.manifest.get("command")}
            networks["classifier"] = export_classifier(classifier, tmp / "classifier.onnx",
                                                       encoder_example(spec, n=256, seed=3))
        else:
            missing["encoder"] = missing["classifier"] = why_no_encoder
        for name, policy in policies.items():
            dim = obs_dim(policy.spec)
            example = np.random.default_rng(1).uniform(-1, 1, (64, dim)).astype(np.float32)
            err = export_module(actor_module(policy), example, tmp / f"actor_{name}.onnx", "observation", "action",
                                {"observation": ["batch", dim], "action": ["batch", 2]})
            networks[f"actor_{name}"] = {
                "file": f"actor_{name}.onnx", "input": ["observation", ["batch", dim], "semnav.policy.observation"],
                "output": ["action", ["batch", 2], "body-frame acceleration / accel_max, in [-1, 1]"],
                "max_abs_error_vs_torch": err, "landmark": policy.landmark,
                "accel_max": policy.env_cfg.robot.accel_max, "model": policy.manifest.get("command")}
        if not policies:
            missing["actor"] = "no policy (none given with --policy and none shipped in semnav/models/policy)"
        if not networks:
            raise SemnavError("nothing to export: " + "; ".join(f"{k}: {v}" for k, v in missing.items()))
        manifest = write_manifest(tmp, KIND, FORMAT_VERSION, opset=OPSET, networks=networks, missing=missing)
    return manifest
