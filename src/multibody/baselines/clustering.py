"""The paper's classical baselines (Tables 2-4): DBSCAN, Ward linkage, SSC, trajectory affinity.

Each clusters frame-1 points on coordinates and cold-start scene flow; see
:mod:`multibody.baselines.common` for ``unit`` (lengths are in multiples of it), subsampling
(``max_points``) and label propagation. The paper gives no parameters for them; ours are in
``conf/model/{dbscan,ward,ssc,trajaffn}.yaml``.
"""

from __future__ import annotations

import numpy as np
from sklearn.cluster import DBSCAN, AgglomerativeClustering

from multibody.baselines.common import (
    ClusteringBaseline,
    knn_graph,
    motion_features,
    propagate_labels,
    spectral_clustering,
    symmetric_sparse,
)


class DBSCANBaseline(ClusteringBaseline):
    """sklearn DBSCAN on [xyz, flow_weight * flow] with radius ``eps * unit``.

    Noise points (DBSCAN label -1) join the cluster of their nearest clustered point in the same
    feature space; if every point is noise the cloud is one cluster.
    """

    def __init__(self, eps: float = 20.0, min_samples: int = 5, flow_weight: float = 3.0,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        if eps <= 0 or min_samples < 1:
            raise ValueError(f"DBSCANBaseline: need eps > 0 and min_samples >= 1, got {eps}, "
                             f"{min_samples}")
        self.eps, self.min_samples, self.flow_weight = eps, min_samples, flow_weight

    def cluster(self, points: np.ndarray, flow: np.ndarray) -> np.ndarray:
        feats = motion_features(points, flow, self.flow_weight)
        labels = DBSCAN(eps=self.eps * self.unit, min_samples=self.min_samples).fit_predict(feats)
        noise = labels < 0
        if noise.all():
            return np.zeros(len(points), dtype=np.int64)
        if noise.any():
            labels[noise] = propagate_labels(feats[~noise], labels[~noise], feats[noise])
        return labels


class WardBaseline(ClusteringBaseline):
    """sklearn AgglomerativeClustering (Ward linkage) on [xyz, flow_weight * flow].

    Either a fixed ``n_clusters`` or, with ``n_clusters=None``, a cut of the dendrogram at
    ``distance_threshold * unit`` (Ward's merge cost, in feature units).
    """

    def __init__(self, n_clusters: int | None = None, distance_threshold: float = 300.0,
                 flow_weight: float = 3.0, **kwargs) -> None:
        super().__init__(**kwargs)
        if n_clusters is None and distance_threshold <= 0:
            raise ValueError("WardBaseline: give n_clusters or a distance_threshold > 0")
        if n_clusters is not None and n_clusters < 1:
            raise ValueError(f"WardBaseline: n_clusters must be >= 1, got {n_clusters}")
        self.n_clusters, self.distance_threshold = n_clusters, distance_threshold
        self.flow_weight = flow_weight

    def cluster(self, points: np.ndarray, flow: np.ndarray) -> np.ndarray:
        feats = motion_features(points, flow, self.flow_weight)
        if len(feats) < 2:
            return np.zeros(len(feats), dtype=np.int64)
        fixed = self.n_clusters is not None
        model = AgglomerativeClustering(
            n_clusters=min(self.n_clusters, len(feats)) if fixed else None,
            distance_threshold=None if fixed else self.distance_threshold * self.unit,
            linkage="ward",
        )
        return model.fit_predict(feats)


def local_omp(atoms: np.ndarray, neighbours: np.ndarray, n_nonzero: int, ridge: float
              ) -> np.ndarray:
    """Sparse self-expression of every point by its neighbours (SSC-OMP, vectorised).

    atoms: (N, D) unit-norm features; neighbours: (N, K) candidate atom indices (self
    excluded). Greedy orthogonal matching pursuit run for all points at once: each step adds the
    candidate most correlated with the residual, then refits the coefficients by ridge least
    squares. Returns coefficients (N, K), non-zero on at most ``n_nonzero`` entries per row.
    """
    n, k = neighbours.shape
    dict_ = atoms[neighbours]  # (N, K, D)
    residual = atoms.copy()
    chosen = np.zeros((n, k), dtype=bool)
    coef = np.zeros((n, k))
    rows = np.arange(n)
    for step in range(min(n_nonzero, k)):  # loop over sparsity steps, vectorised over points
        corr = np.abs(np.einsum("nkd,nd->nk", dict_, residual))
        corr[chosen] = -1.0
        chosen[rows, corr.argmax(axis=1)] = True
        sel = np.nonzero(chosen)[1].reshape(n, step + 1)
        basis = dict_[rows[:, None], sel]  # (N, s, D)
        gram = basis @ basis.transpose(0, 2, 1) + ridge * np.eye(step + 1)
        c = np.linalg.solve(gram, basis @ atoms[:, :, None])[..., 0]  # (N, s)
        residual = atoms - np.einsum("ns,nsd->nd", c, basis)
        coef[:] = 0.0
        coef[rows[:, None], sel] = c
    return coef


class SSCBaseline(ClusteringBaseline):
    """Sparse subspace clustering: each point's motion feature written as a sparse combination
    of other points' features, then spectral clustering of the symmetric affinity |C| + |C|^T.

    Feature: the homogeneous trajectory-like vector [xyz, flow_weight * flow, affine_offset]
    normalised to unit length (a linear map of the two-frame trajectory [p, p + d, 1], whose
    points of one rigid body span at most a 4-D subspace). The self-expression is solved by
    orthogonal matching pursuit (SSC-OMP, You et al. CVPR 2016) with ``n_nonzero`` atoms among
    the ``n_neighbors`` nearest points in [xyz, flow_weight * flow] -- the locality keeps it
    linear in N. ``n_clusters=None``: count from the relative eigengap (``gap_floor``, see
    :func:`~multibody.baselines.common.spectral_clustering`), at most ``max_clusters``.
    """

    def __init__(self, n_clusters: int | None = None, max_clusters: int = 8,
                 n_neighbors: int = 20, n_nonzero: int = 4, flow_weight: float = 3.0,
                 affine_offset: float = 1.0, ridge: float = 1e-6, gap_floor: float = 1e-2,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        if n_neighbors < 1 or n_nonzero < 1 or max_clusters < 1:
            raise ValueError("SSCBaseline: n_neighbors, n_nonzero and max_clusters must be >= 1")
        self.n_clusters, self.max_clusters = n_clusters, max_clusters
        self.n_neighbors, self.n_nonzero = n_neighbors, n_nonzero
        self.flow_weight, self.affine_offset, self.ridge = flow_weight, affine_offset, ridge
        self.gap_floor = gap_floor

    def cluster(self, points: np.ndarray, flow: np.ndarray) -> np.ndarray:
        n = len(points)
        if n < 3:
            return np.zeros(n, dtype=np.int64)
        feats = motion_features(points, flow, self.flow_weight)
        _, nbr = knn_graph(feats, self.n_neighbors)
        atoms = np.concatenate([feats, np.full((n, 1), self.affine_offset * self.unit)], axis=1)
        atoms /= np.maximum(np.linalg.norm(atoms, axis=1, keepdims=True), 1e-12)
        coef = local_omp(atoms, nbr, self.n_nonzero, self.ridge)
        rows = np.repeat(np.arange(n), nbr.shape[1])
        affinity = symmetric_sparse(rows, nbr.reshape(-1), np.abs(coef).reshape(-1), n)
        return spectral_clustering(affinity, self.n_clusters, self.max_clusters, self.seed,
                                   self.gap_floor)


class TrajAffnBaseline(ClusteringBaseline):
    """Trajectory affinity + spectral clustering.

    On the graph of each point's ``n_neighbors`` nearest neighbours in 3D, the affinity is
    ``exp(-|d_i - d_j|^2 / (2 (flow_sigma unit)^2) - |p_i - p_j|^2 / (2 (space_sigma unit)^2))``
    (similar motion, nearby), symmetrised; then normalised spectral clustering with the
    relative-eigengap count (``n_clusters=None``, ``gap_floor``, at most ``max_clusters``) or a
    fixed count.
    """

    def __init__(self, n_clusters: int | None = None, max_clusters: int = 8,
                 n_neighbors: int = 16, flow_sigma: float = 2.0, space_sigma: float = 10.0,
                 gap_floor: float = 1e-2, **kwargs) -> None:
        super().__init__(**kwargs)
        if flow_sigma <= 0 or space_sigma <= 0 or n_neighbors < 1 or max_clusters < 1:
            raise ValueError("TrajAffnBaseline: sigmas must be > 0, n_neighbors and "
                             "max_clusters >= 1")
        self.n_clusters, self.max_clusters, self.n_neighbors = n_clusters, max_clusters, n_neighbors
        self.flow_sigma, self.space_sigma, self.gap_floor = flow_sigma, space_sigma, gap_floor

    def cluster(self, points: np.ndarray, flow: np.ndarray) -> np.ndarray:
        n = len(points)
        if n < 3:
            return np.zeros(n, dtype=np.int64)
        dist, nbr = knn_graph(points, self.n_neighbors)
        flow_d2 = ((flow[:, None, :] - flow[nbr]) ** 2).sum(-1)
        logits = (-flow_d2 / (2 * (self.flow_sigma * self.unit) ** 2)
                  - dist**2 / (2 * (self.space_sigma * self.unit) ** 2))
        rows = np.repeat(np.arange(n), nbr.shape[1])
        affinity = symmetric_sparse(rows, nbr.reshape(-1), np.exp(logits).reshape(-1), n)
        return spectral_clustering(affinity, self.n_clusters, self.max_clusters, self.seed,
                                   self.gap_floor)
