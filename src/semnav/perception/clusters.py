"""HDBSCAN vocabulary clusters (paper III-B) and a fast, exact re-implementation of
`hdbscan.approximate_predict` for live use.

`hdbscan` keeps its prediction data in Python objects (a KD-tree, dicts), which cannot be
saved without pickle. A `ClusterModel` is instead a handful of arrays: the fitted points,
their core distances, the condensed tree and the fitted labels. From them it derives
(once, on construction) flat lookup tables, and `approximate_predict` runs one compiled
loop per point over them. `reference_clusterer()` rebuilds the library's own objects from
the same arrays, so the library stays the reference and the tests compare the two.

The algorithm is the library's (hdbscan 0.8 `prediction.approximate_predict`):

1. the 2*min_samples raw nearest neighbours of the point (Euclidean);
2. its core distance is the distance to neighbour index `min_samples` (0-based);
3. mutual reachability to each neighbour, max(core_nb, core_pt, d); the first minimum
   gives the connecting neighbour and lambda = 1 / that distance;
4. start at the neighbour's leaf cluster; if the neighbour fell out of it at a larger
   lambda, walk up while the cluster was born at a lambda >= the point's lambda;
5. that cluster's selected label (or noise), and probability min(lambda, max) / max with
   max the largest lambda in the selected cluster.

The nearest-neighbour search is exact: points are sorted by their projection on the
principal axis, the search sweeps outward from the query's projection and stops when the
projection gap alone exceeds the k-th best distance, and squared distances are summed in
beam order as sklearn's KDTree sums them, so the distances are the same float64 numbers.
Equal distances are ordered by point index.
"""

from __future__ import annotations

import types

import numba
import numpy as np

from semnav.errors import SemnavError
from semnav.perception.config import ClusterConfig

# Relative slack on the projection stopping rule: the gap |u.(x-q)| is a lower bound of
# |x-q| in exact arithmetic; the slack keeps rounding from ever stopping the sweep early.
_PRUNE_SLACK = 1e-9


@numba.njit(cache=True)
def _knn(sorted_data, sorted_proj, perm, u, q, k, out_d, out_i):
    """k nearest neighbours of q; fills out_d (distances) and out_i (original indices)
    in increasing (distance, index) order."""
    n, dim = sorted_data.shape
    pq = 0.0
    for j in range(dim):
        pq += q[j] * u[j]
    best_d2 = np.full(k, np.inf)
    best_i = np.full(k, np.int64(2 ** 62))
    hi = np.searchsorted(sorted_proj, pq)
    lo = hi - 1
    worst = np.inf
    while lo >= 0 or hi < n:
        gap_lo = pq - sorted_proj[lo] if lo >= 0 else np.inf
        gap_hi = sorted_proj[hi] - pq if hi < n else np.inf
        if gap_lo <= gap_hi:
            s, gap = lo, gap_lo
            lo -= 1
        else:
            s, gap = hi, gap_hi
            hi += 1
        if gap * gap > worst * (1.0 + _PRUNE_SLACK):
            break
        d2 = 0.0
        for j in range(dim):
            t = sorted_data[s, j] - q[j]
            d2 += t * t
            if d2 > worst:
                break
        idx = perm[s]
        if d2 < worst or (d2 == worst and idx < best_i[k - 1]):
            m = k - 1
            while m > 0 and (best_d2[m - 1] > d2 or (best_d2[m - 1] == d2 and best_i[m - 1] > idx)):
                best_d2[m] = best_d2[m - 1]
                best_i[m] = best_i[m - 1]
                m -= 1
            best_d2[m] = d2
            best_i[m] = idx
            worst = best_d2[k - 1]
    for m in range(k):
        out_d[m] = np.sqrt(best_d2[m])
        out_i[m] = best_i[m]


@numba.njit(cache=True)
def _approximate_predict(points, sorted_data, sorted_proj, perm, u, core, min_samples, point_parent,
                         point_lambda, up_parent, up_lambda, node_label, node_max_lambda, root):
    n_pts = points.shape[0]
    k = 2 * min_samples
    labels = np.empty(n_pts, dtype=np.int64)
    probs = np.empty(n_pts, dtype=np.float64)
    nd = np.empty(k, dtype=np.float64)
    ni = np.empty(k, dtype=np.int64)
    big = np.finfo(np.float64).max
    for p in range(n_pts):
        _knn(sorted_data, sorted_proj, perm, u, points[p], k, nd, ni)
        point_core = nd[min_samples]
        best = np.inf
        nn = -1
        for j in range(k):
            m = max(core[ni[j]], point_core, nd[j])
            if m < best:
                best = m
                nn = ni[j]
        lam = 1.0 / best if best > 0.0 else big
        pc = point_parent[nn]
        if point_lambda[nn] > lam:
            while pc > root:
                parent = up_parent[pc - root]
                if parent < 0 or not (up_lambda[pc - root] >= lam):
                    break
                pc = parent
        label = node_label[pc - root]
        labels[p] = label
        if label >= 0:
            ml = node_max_lambda[pc - root]
            probs[p] = min(ml, lam) / ml if ml > 0.0 else 1.0
        else:
            probs[p] = 0.0
    return labels, probs


@numba.njit(cache=True)
def _nearest(points, sorted_data, sorted_proj, perm, u):
    d = np.empty(points.shape[0], dtype=np.float64)
    i = np.empty(points.shape[0], dtype=np.int64)
    od = np.empty(1, dtype=np.float64)
    oi = np.empty(1, dtype=np.int64)
    for p in range(points.shape[0]):
        _knn(sorted_data, sorted_proj, perm, u, points[p], 1, od, oi)
        d[p] = od[0]
        i[p] = oi[0]
    return d, i


def _check_arrays(data, core, tree_parent, tree_child, tree_lambda, tree_size, labels, min_samples,
                  fallback_radius) -> None:
    """Refuse cluster arrays the compiled prediction loop could index out of bounds or loop
    forever on (issue 17): it runs without bounds checks, so a bad file would crash the
    process instead of raising."""
    arrays = {"data": data, "core": core, "tree_parent": tree_parent, "tree_child": tree_child,
              "tree_lambda": tree_lambda, "tree_size": tree_size, "labels": labels}
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    for k, a in arrays.items():
        want = "f" if k in ("data", "core", "tree_lambda") else "i"
        if a.dtype.kind not in (want + ("iu" if want == "f" else "u")):
            raise SemnavError(f"cluster array {k!r} has dtype {a.dtype}, expected "
                              f"{'floats' if want == 'f' else 'integers'}")
        if a.ndim != (2 if k == "data" else 1):
            raise SemnavError(f"cluster array {k!r} has shape {a.shape}, expected {'2-D' if k == 'data' else '1-D'}")
    data, core, parent, child = arrays["data"], arrays["core"], arrays["tree_parent"], arrays["tree_child"]
    lam, size, labels = arrays["tree_lambda"], arrays["tree_size"], arrays["labels"]
    n = len(data)
    try:
        min_samples = int(min_samples)
    except (TypeError, ValueError):
        raise SemnavError(f"min_samples must be an integer, got {min_samples!r}") from None
    if min_samples < 1 or n < 2 * min_samples or data.shape[1] < 1:
        raise SemnavError(f"cluster arrays hold {n} points of dimension {data.shape[1]}; min_samples "
                          f"{min_samples} needs at least 1 and 2 * min_samples points")
    if core.shape != (n,) or labels.shape != (n,):
        raise SemnavError(f"inconsistent cluster arrays: {n} points, core {core.shape}, labels {labels.shape}")
    if not np.isfinite(data).all():
        raise SemnavError("cluster array 'data' holds NaN or infinite embeddings")
    if not (np.isfinite(core).all() and (core >= 0).all()):
        raise SemnavError("cluster array 'core' holds NaN, infinite or negative core distances")
    m = len(parent)
    if not (len(child) == len(lam) == len(size) == m) or m == 0:
        raise SemnavError(f"condensed tree arrays differ in length or are empty: parent {m}, child {len(child)}, "
                          f"lambda {len(lam)}, size {len(size)}")
    if np.isnan(lam).any() or (lam < 0).any():
        raise SemnavError("condensed tree 'tree_lambda' holds NaN or negative values")
    if (size < 1).any():
        raise SemnavError("condensed tree 'tree_size' holds sizes below 1")
    n_nodes = int(max(parent.max(), child.max())) - n + 1
    if parent.min() != n or n_nodes < 1:
        raise SemnavError(f"condensed tree: the root must be node {n} (one past the last point), "
                          f"found parents {parent.min()}..{parent.max()}")
    is_point = size == 1
    if (child[is_point] < 0).any() or (child[is_point] >= n).any() or (child[~is_point] <= parent[~is_point]).any():
        raise SemnavError("condensed tree: a point row names no fitted point, or a cluster is not "
                          "numbered after its parent (the tree must be acyclic)")
    if (labels < -1).any():
        raise SemnavError("cluster array 'labels' holds values below -1")
    present = np.unique(labels[labels >= 0])
    if len(present) and not np.array_equal(present, np.arange(len(present))):
        raise SemnavError(f"cluster array 'labels' skips cluster ids (found {len(present)} ids up to "
                          f"{present[-1]}); labels must be 0..k-1")
    if fallback_radius is not None:
        try:
            radius = float(fallback_radius)
        except (TypeError, ValueError):
            raise SemnavError(f"fallback_radius must be a number, got {fallback_radius!r}") from None
        if np.isnan(radius) or radius < 0:
            raise SemnavError(f"fallback_radius must be >= 0 (inf allowed), got {radius}")


class _SortedPoints:
    """Points sorted along their principal axis, for the exact sweep search."""

    def __init__(self, data: np.ndarray) -> None:
        centred = data - data.mean(axis=0)
        # The principal axis spreads the points most, so the sweep prunes best along it.
        _, _, vt = np.linalg.svd(centred[:: max(len(data) // 5000, 1)], full_matrices=False)
        self.u = np.ascontiguousarray(vt[0], dtype=np.float64)
        proj = data @ self.u
        self.perm = np.argsort(proj, kind="stable").astype(np.int64)
        self.proj = np.ascontiguousarray(proj[self.perm])
        self.data = np.ascontiguousarray(data[self.perm], dtype=np.float64)


class ClusterModel:
    """A fitted HDBSCAN clustering as plain arrays, with exact fast prediction.

    Arrays: `data` (n, D) fitted embeddings, `core` (n,) their core distances, `tree_*` the
    condensed tree rows (parent, child, lambda_val, child_size), `labels` (n,) the fitted
    cluster of each point (-1 noise). `min_samples`, `min_cluster_size` as fitted.
    """

    ARRAYS = ("data", "core", "tree_parent", "tree_child", "tree_lambda", "tree_size", "labels")

    def __init__(self, data: np.ndarray, core: np.ndarray, tree_parent: np.ndarray, tree_child: np.ndarray,
                 tree_lambda: np.ndarray, tree_size: np.ndarray, labels: np.ndarray, min_samples: int,
                 min_cluster_size: int, fallback_radius: float | None = None) -> None:
        _check_arrays(data, core, tree_parent, tree_child, tree_lambda, tree_size, labels, min_samples,
                      fallback_radius)
        self.data = np.ascontiguousarray(data, dtype=np.float64)
        self.core = np.ascontiguousarray(core, dtype=np.float64)
        self.tree_parent = np.asarray(tree_parent, dtype=np.int64)
        self.tree_child = np.asarray(tree_child, dtype=np.int64)
        self.tree_lambda = np.asarray(tree_lambda, dtype=np.float64)
        self.tree_size = np.asarray(tree_size, dtype=np.int64)
        self.labels = np.asarray(labels, dtype=np.int64)
        self.min_samples = int(min_samples)
        self.min_cluster_size = int(min_cluster_size)
        self._derive()
        self.fallback_radius = float(fallback_radius) if fallback_radius is not None else self.default_radius(1.0)

    # --- derived tables -------------------------------------------------------------
    def _derive(self) -> None:
        n = len(self.data)
        self.root = n
        is_point = self.tree_size == 1
        self.point_parent = np.full(n, -1, dtype=np.int64)
        self.point_lambda = np.zeros(n, dtype=np.float64)
        self.point_parent[self.tree_child[is_point]] = self.tree_parent[is_point]
        self.point_lambda[self.tree_child[is_point]] = self.tree_lambda[is_point]
        if (self.point_parent < 0).any():
            raise SemnavError("condensed tree does not contain every fitted point")
        n_nodes = int(max(self.tree_parent.max(), self.tree_child.max()) - n + 1)
        self.up_parent = np.full(n_nodes, -1, dtype=np.int64)
        self.up_lambda = np.zeros(n_nodes, dtype=np.float64)
        cl = ~is_point
        self.up_parent[self.tree_child[cl] - n] = self.tree_parent[cl]
        self.up_lambda[self.tree_child[cl] - n] = self.tree_lambda[cl]
        # The selected cluster of each label: the lowest leaf id among its points (as
        # hdbscan's CondensedTree._select_clusters finds it from the labels).
        self.n_clusters = int(self.labels.max()) + 1 if len(self.labels) else 0
        selected = np.full(self.n_clusters, np.iinfo(np.int64).max, dtype=np.int64)
        clustered = self.labels >= 0
        np.minimum.at(selected, self.labels[clustered], self.point_parent[clustered])
        self.selected = selected
        self.node_label = np.full(n_nodes, -1, dtype=np.int64)
        self.node_max_lambda = np.zeros(n_nodes, dtype=np.float64)
        group_max = np.zeros(n_nodes, dtype=np.float64)
        np.maximum.at(group_max, self.tree_parent - n, self.tree_lambda)
        children: dict[int, list[int]] = {}
        for p, c in zip(self.tree_parent[cl], self.tree_child[cl]):
            children.setdefault(int(p), []).append(int(c))
        for label, c in enumerate(self.selected):
            stack = [int(c)]
            while stack:
                node = stack.pop()
                self.node_label[node - n] = label
                self.node_max_lambda[node - n] = group_max[c - n]
                stack.extend(children.get(node, ()))
        self._all = _SortedPoints(self.data)
        self._clustered_index = np.flatnonzero(clustered)
        self._clustered = _SortedPoints(self.data[clustered]) if clustered.any() else None

    def default_radius(self, quantile: float, factor: float = 1.0) -> float:
        """`factor` x the `quantile` of the clustered fit points' core distances (embedding units)."""
        core = self.core[self.labels >= 0]
        return float(factor * np.quantile(core, quantile)) if len(core) else 0.0

    # --- fitting and storage --------------------------------------------------------
    @classmethod
    def fit(cls, z: np.ndarray, cfg: ClusterConfig) -> tuple["ClusterModel", object]:
        """HDBSCAN (prediction_data=True) on embeddings z; returns the model and the fitted
        library clusterer (the reference)."""
        import hdbscan

        z = np.ascontiguousarray(z, dtype=np.float64)
        clusterer = hdbscan.HDBSCAN(min_cluster_size=cfg.min_cluster_size, min_samples=cfg.min_samples,
                                    cluster_selection_method=cfg.cluster_selection_method,
                                    prediction_data=True, core_dist_n_jobs=1).fit(z)
        raw = clusterer.condensed_tree_._raw_tree
        model = cls(z, clusterer.prediction_data_.core_distances, raw["parent"], raw["child"], raw["lambda_val"],
                    raw["child_size"], clusterer.labels_, cfg.min_samples, cfg.min_cluster_size)
        model.fallback_radius = model.default_radius(cfg.fallback_quantile, cfg.fallback_factor)
        return model, clusterer

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in self.ARRAYS}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], min_samples: int, min_cluster_size: int,
                    fallback_radius: float) -> "ClusterModel":
        missing = [a for a in cls.ARRAYS if a not in arrays]
        if missing:
            raise SemnavError(f"cluster arrays lack {', '.join(missing)}")
        return cls(*(arrays[a] for a in cls.ARRAYS), min_samples=min_samples, min_cluster_size=min_cluster_size,
                   fallback_radius=fallback_radius)

    def reference_clusterer(self) -> object:
        """An object that `hdbscan.approximate_predict` accepts, rebuilt from the arrays
        with the library's own PredictionData (KD-tree, core distances, cluster maps)."""
        from hdbscan.plots import CondensedTree
        from hdbscan.prediction import PredictionData

        raw = np.zeros(len(self.tree_parent), dtype=[("parent", np.intp), ("child", np.intp),
                                                      ("lambda_val", np.float64), ("child_size", np.intp)])
        raw["parent"], raw["child"] = self.tree_parent, self.tree_child
        raw["lambda_val"], raw["child_size"] = self.tree_lambda, self.tree_size
        tree = CondensedTree(raw, self.labels)
        return types.SimpleNamespace(
            prediction_data_=PredictionData(self.data, tree, self.min_samples),
            condensed_tree_=tree, min_samples=self.min_samples, min_cluster_size=self.min_cluster_size)

    # --- prediction -----------------------------------------------------------------
    def approximate_predict(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(labels (N,) int64 with -1 noise, probabilities (N,)): the same numbers as
        hdbscan.approximate_predict on the fitted clusterer."""
        z, ok = self._finite_rows(z)
        labels, probs = np.full(len(z), -1, dtype=np.int64), np.zeros(len(z))
        if self.n_clusters == 0 or not ok.any():
            return labels, probs
        a = self._all
        out = _approximate_predict(z if ok.all() else np.ascontiguousarray(z[ok]), a.data, a.proj, a.perm, a.u,
                                   self.core, self.min_samples, self.point_parent, self.point_lambda,
                                   self.up_parent, self.up_lambda, self.node_label, self.node_max_lambda, self.root)
        if ok.all():
            return out
        labels[ok], probs[ok] = out
        return labels, probs

    def _finite_rows(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z as (N, D) float64 and a mask of its finite rows: a NaN or infinite embedding never
        reaches the compiled loops (it has no nearest neighbour; issue 17), it is noise."""
        z = np.ascontiguousarray(np.atleast_2d(z), dtype=np.float64)
        if z.ndim != 2 or z.shape[1] != self.data.shape[1]:
            raise SemnavError(f"embeddings have shape {z.shape}; the clusters were fitted on "
                              f"{self.data.shape[1]}-D embeddings")
        return z, np.isfinite(z).all(axis=1)

    def nearest_cluster(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cluster (N,), distance (N,)) of the nearest clustered fit point."""
        z, ok = self._finite_rows(z)
        cluster, dist = np.full(len(z), -1, dtype=np.int64), np.full(len(z), np.inf)
        if self._clustered is None or not ok.any():
            return cluster, dist
        c = self._clustered
        d, i = _nearest(np.ascontiguousarray(z[ok]), c.data, c.proj, c.perm, c.u)
        cluster[ok], dist[ok] = self.labels[self._clustered_index[i]], d
        return cluster, dist
