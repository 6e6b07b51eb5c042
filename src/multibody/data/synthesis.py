"""Pieces shared by the synthetic-data generators: point-cloud downsampling, ray casting onto
trimesh meshes and a simulated imperfect scene-flow estimator."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh


def downsample_indices(points: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (m,) of a farthest point sample of points (N, 3) starting at index 0.

    With fewer than ``m`` points, all are kept and the rest drawn again at random
    (duplicates), so every frame has exactly ``m`` points.
    """
    n = len(points)
    if n < m:
        return np.concatenate([np.arange(n), rng.choice(n, m - n)])
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    # open3d's FPS returns points only; the index rides along in the colour channel (exact in
    # float64) to recover which points were picked.
    ids = np.zeros((n, 3))
    ids[:, 0] = np.arange(n)
    cloud.colors = o3d.utility.Vector3dVector(ids)
    picked = cloud.farthest_point_down_sample(m)
    return np.asarray(picked.colors)[:, 0].round().astype(np.int64)


def imperfect_flow(
    points: np.ndarray,
    flow: np.ndarray,
    rng: np.random.Generator,
    smooth_error: float = 0.01,
    smooth_length: float = 0.3,
    jitter: float = 0.003,
    outlier_fraction: float = 0.03,
    outlier_scale: float = 0.05,
    num_waves: int = 8,
) -> np.ndarray:
    """GT flow corrupted the way an unsupervised estimator errs. points, flow: (N, 3) -> (N, 3).

    Adds a spatially smooth error field (random Fourier features with wavelength about
    ``smooth_length``, RMS norm ``smooth_error``), isotropic Gaussian jitter (std ``jitter``
    per axis) and, for ``outlier_fraction`` of the points, a random vector of norm
    ``outlier_scale`` times U(0.5, 1.5). Defaults suit rooms (flow ~0.02-0.1).
    """
    # Per-axis std 2 pi / (L sqrt 3) gives wave vectors of typical norm 2 pi / L.
    freqs = rng.normal(0.0, 2 * np.pi / (smooth_length * np.sqrt(3)), size=(num_waves, 3))
    phases = rng.uniform(0, 2 * np.pi, size=num_waves)
    amps = rng.normal(size=(num_waves, 3))
    waves = np.sin(points @ freqs.T + phases)  # (N, W), each of variance 1/2
    smooth = waves @ amps * (smooth_error / np.sqrt(3 * num_waves / 2))
    noisy = flow + smooth + rng.normal(0.0, jitter, size=flow.shape)
    outliers = rng.random(len(flow)) < outlier_fraction
    directions = rng.normal(size=(int(outliers.sum()), 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    lengths = outlier_scale * rng.uniform(0.5, 1.5, size=(len(directions), 1))
    noisy[outliers] += directions * lengths
    return noisy.astype(np.float32)


def raycasting_scene(meshes: list[trimesh.Trimesh]) -> o3d.t.geometry.RaycastingScene:
    """An open3d ray-casting scene of ``meshes``; geometry ids follow the list order."""
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
        )
    return scene
