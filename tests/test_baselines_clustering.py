"""Classical baselines: separation of synthetic multi-body scenes, building blocks (their speed:
``benchmarks/baselines.py``)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
from sklearn.metrics import rand_score

from multibody.baselines import (
    DBSCANBaseline,
    SSCBaseline,
    TrajAffnBaseline,
    WardBaseline,
    labels_to_masks,
)
from multibody.baselines.clustering import local_omp
from multibody.baselines.common import spectral_clustering

BASELINES = [DBSCANBaseline, WardBaseline, SSCBaseline, TrajAffnBaseline]


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def three_body_scene(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three 0.4-wide boxes 1 apart, each with its own rigid motion, plus flow noise."""
    rng = np.random.default_rng(seed)
    centers = np.array([[-0.5, 0, 0], [0.5, 0, 0], [0, 0.6, 0.2]])
    labels = rng.integers(0, 3, n)
    local = rng.uniform(-0.2, 0.2, (n, 3))
    shifts = np.array([[0.05, 0, 0], [0, 0.06, 0], [-0.04, 0, 0.05]])
    rots = np.stack([rotation_z(a) for a in (0.0, 0.1, -0.15)])
    flow = np.einsum("nij,nj->ni", rots[labels], local) - local + shifts[labels]
    return centers[labels] + local, flow + rng.normal(0, 0.002, flow.shape), labels


def touching_scene(n: int = 512) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One box whose right half moves 8 cm: only the flow separates the two parts."""
    rng = np.random.default_rng(1)
    points = rng.uniform(-0.3, 0.3, (n, 3))
    labels = (points[:, 0] > 0).astype(int)
    flow = np.where(labels[:, None] == 1, [0.0, 0.08, 0.0], 0.0) + rng.normal(0, 0.002, (n, 3))
    return points, flow, labels


@pytest.mark.parametrize("cls", BASELINES)
def test_separates_well_separated_bodies(cls):
    points, flow, labels = three_body_scene(512)
    pred = cls(unit=0.01).segment(points, flow)
    assert pred.shape == (512,) and pred.min() == 0
    assert rand_score(labels, pred) > 0.99


@pytest.mark.parametrize("cls", BASELINES)
@pytest.mark.parametrize("n", [2048, 8192])
def test_large_clouds_are_subsampled_and_propagated(cls, n):
    points, flow, labels = three_body_scene(n, seed=2)
    pred = cls(unit=0.01, max_points=512).segment(points, flow)
    assert pred.shape == (n,)
    assert rand_score(labels, pred) > 0.99


@pytest.mark.parametrize("cls", [DBSCANBaseline, SSCBaseline, TrajAffnBaseline])
def test_motion_separates_touching_parts(cls):
    points, flow, labels = touching_scene()
    assert rand_score(labels, cls(unit=0.01).segment(points, flow)) > 0.95


@pytest.mark.parametrize("cls", [DBSCANBaseline, SSCBaseline, TrajAffnBaseline])
def test_one_static_body_is_one_cluster(cls):
    points, _, _ = touching_scene()
    assert len(np.unique(cls(unit=0.01).segment(points, np.zeros_like(points)))) == 1


def test_fixed_cluster_counts():
    points, flow, labels = three_body_scene(512)
    for baseline in (WardBaseline(n_clusters=3, unit=0.01), SSCBaseline(n_clusters=3, unit=0.01),
                     TrajAffnBaseline(n_clusters=3, unit=0.01)):
        pred = baseline.segment(points, flow)
        assert len(np.unique(pred)) == 3
        assert rand_score(labels, pred) > 0.99


def test_labels_to_masks_orders_by_size_and_merges_overflow():
    labels = np.array([7, 7, 7, 2, 2, 5, 9, 9, 9, 9])
    masks = labels_to_masks(labels, 3)
    assert masks.shape == (10, 3) and masks.sum(1).tolist() == [1.0] * 10
    slots = masks.argmax(1)
    # sizes: 9 -> 4, 7 -> 3, 2 -> 2, 5 -> 1: slots 0, 1, then 2 for both 2 and 5 (merged)
    assert slots.tolist() == [1, 1, 1, 2, 2, 2, 0, 0, 0, 0]
    with pytest.raises(ValueError, match="num_slots"):
        labels_to_masks(labels, 0)


def test_local_omp_finds_exact_sparse_representation():
    rng = np.random.default_rng(0)
    basis = rng.normal(size=(2, 5))
    atoms = rng.normal(size=(6, 2)) @ basis  # 6 points in a 2-D subspace of R^5
    atoms /= np.linalg.norm(atoms, axis=1, keepdims=True)
    neighbours = np.array([[j for j in range(6) if j != i] for i in range(6)])
    coef = local_omp(atoms, neighbours, n_nonzero=2, ridge=1e-12)
    assert ((np.abs(coef) > 1e-9).sum(1) <= 2).all()
    recon = np.einsum("nk,nkd->nd", coef, atoms[neighbours])
    assert recon == pytest.approx(atoms, abs=1e-6)


def test_spectral_eigengap_counts_components():
    blocks = scipy.sparse.block_diag([np.ones((30, 30))] * 3 + [np.ones((20, 20))]).tocsr()
    labels = spectral_clustering(blocks, None, 8, seed=0)
    assert len(np.unique(labels)) == 4
    assert rand_score(np.repeat([0, 1, 2, 3], [30, 30, 30, 20]), labels) == 1.0


def test_bad_input_is_reported():
    with pytest.raises(ValueError, match="flow must have the shape"):
        DBSCANBaseline().segment(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="NaN"):
        WardBaseline().segment(np.full((4, 3), np.nan), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="unit"):
        SSCBaseline(unit=0)
