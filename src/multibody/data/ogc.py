"""OGC-DR and OGC-DRSV (OGC's dynamic rooms, complete and single-view), in the published layout.

::

    <root>/data/{train,val,test}.lst          one scene name a line (e.g. ``08_000123``)
    <root>/data/<scene>/pc_%02d.npy           (N, 3) float32, frames 00-03, N = 2048
    <root>/data/<scene>/segm_%02d.npy         (N,) int16 object labels 1..n (0 = static
                                              background, only in rooms built with it)
    <root>/data/<scene>/pose_%02d.npy         (n, 4, 4) float64 object-to-world poses,
                                              row k is the pose of label k + 1
    <root>/flow_preds/<method>.json + <method>/<scene>.npy   precomputed flow (flow_preds.py)

GT flow of a point p of object k from frame a to frame b: ``pose_b[k] pose_a[k]^-1 p - p``.
OGC-DRSV has the same layout (points seen by one depth camera), so the same classes load it.

Pairs follow OGC: training and validation use (0, 1), (1, 2), (2, 3); testing adds (3, 2). The
configs train on both directions of each (``train_view_pairs``), so that every frame 2 gets
OGC's loss term on the reverse flow.
A point count other than ``num_points`` is an error rather than a silent resample, because
the flow memory and the precomputed flow files are indexed by point.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from multibody.data.common import (
    Augmentation,
    DataFormatError,
    PairDataset,
    SplitPairsDataModule,
    decentre,
    load_labels,
    load_npy,
    load_points,
    pair_keys,
    read_split,
    require_dir,
)
from multibody.data.flow_preds import SceneFlowPreds

#: OGC's ``train_seg.py`` pairs (also its validation pairs).
TRAIN_PAIRS: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (2, 3))
#: OGC's ``test_seg.py`` pairs.
TEST_PAIRS: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (2, 3), (3, 2))
SPLITS: tuple[str, ...] = ("train", "val", "test")
LAYOUT_HINT = (
    "<root>/data/{train,val,test}.lst (one scene a line) and "
    "<root>/data/<scene>/{pc,segm,pose}_%02d.npy for frames 00-03 (OGC-DR / OGC-DRSV)"
)


def transform_by_label(
    points: np.ndarray, labels: np.ndarray, transforms: np.ndarray
) -> np.ndarray:
    """Move each point by the rigid transform of its label.

    points: (N, 3), labels: (N,) in 0..K-1, transforms: (K, 4, 4) -> (N, 3) float64.
    """
    per_point = transforms[labels]
    return np.einsum("nij,nj->ni", per_point[:, :3, :3], points) + per_point[:, :3, 3]


def pose_flow(
    points: np.ndarray, labels: np.ndarray, pose_a: np.ndarray, pose_b: np.ndarray
) -> np.ndarray:
    """Scene flow of frame-a points under per-object poses; label 0 (background) stays put.

    points: (N, 3), labels: (N,) in 0..n, pose_a, pose_b: (n, 4, 4) object-to-world -> (N, 3).
    """
    rel = pose_b @ np.linalg.inv(pose_a)  # (n, 4, 4) frame a -> frame b, per object
    rel = np.concatenate([np.eye(4)[None], rel], axis=0)  # row 0: static background
    return (transform_by_label(points, labels, rel) - points).astype(np.float32)


def check_poses(poses: np.ndarray, source: str) -> np.ndarray:
    """Check an (n, 4, 4) stack of finite rigid poses; returns it as float64."""
    poses = np.asarray(poses)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise DataFormatError(f"{source}: poses must have shape (n, 4, 4), got {poses.shape}")
    if not np.issubdtype(poses.dtype, np.floating) or not np.isfinite(poses).all():
        raise DataFormatError(f"{source}: poses must be finite floats (dtype {poses.dtype})")
    if not np.allclose(poses[:, 3], [0, 0, 0, 1], atol=1e-6):
        raise DataFormatError(f"{source}: the last row of every pose must be [0, 0, 0, 1]")
    if np.any(np.abs(np.linalg.det(poses[:, :3, :3])) < 1e-8):
        raise DataFormatError(f"{source}: a pose has a singular rotation part")
    return poses.astype(np.float64, copy=False)


class OGCDRDataset(SceneFlowPreds, PairDataset):
    """Frame pairs of one split of OGC-DR or OGC-DRSV (see the module docstring for the layout).

    ``pairs`` (list of (k, l)) defaults to OGC's choice for ``split``. ``decentralize``
    subtracts the mean of both frames (OGC's configs leave it off for these rooms).
    Labels are returned as stored (not compressed), so both frames share object ids.
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        augmentation: Augmentation | None = None,
        seed: int = 0,
        flow_method: str = "flowstep3d",
        num_points: int = 2048,
        pairs: Sequence[Sequence[int]] | None = None,
        decentralize: bool = False,
    ) -> None:
        super().__init__(augmentation, seed)
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        self.root = self.flow_root = require_dir(Path(root), LAYOUT_HINT)
        self.split = split
        self.flow_method = flow_method
        self.num_points = num_points
        self.decentralize = decentralize
        data_dir = self.root / "data"
        self.scenes = read_split(data_dir / f"{split}.lst", data_dir)
        if pairs is None:
            pairs = TEST_PAIRS if split == "test" else TRAIN_PAIRS
        self.pairs = pair_keys(self.scenes, pairs)

    def scene_dir(self, scene: str) -> Path:
        return self.root / "data" / scene

    def scene_source(self, scene: str) -> str:
        return str(self.scene_dir(scene))

    def load_frame(self, scene: str, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Checked ``pc (N, 3) float32, segm (N,) int64, pose (n, 4, 4) float64`` of one frame."""
        folder = self.scene_dir(scene)
        pc_path = folder / f"pc_{frame:02d}.npy"
        segm_path = folder / f"segm_{frame:02d}.npy"
        pose_path = folder / f"pose_{frame:02d}.npy"
        pc = load_points(pc_path, "point cloud", self.num_points)
        segm = load_labels(segm_path, "segmentation", len(pc))
        pose = check_poses(load_npy(pose_path, "object poses"), str(pose_path))
        if segm.size and segm.max() > len(pose):
            raise DataFormatError(
                f"{segm_path}: label {int(segm.max())} has no pose row; {pose_path} holds "
                f"{len(pose)} pose(s) (label k + 1 <-> row k)"
            )
        return pc, segm, pose

    def load_pair(self, index: int) -> dict[str, np.ndarray]:
        key = self.pairs[index]
        pc1, segm1, pose1 = self.load_frame(key.scene, key.k)
        pc2, segm2, pose2 = self.load_frame(key.scene, key.l)
        if len(pose1) != len(pose2):
            raise DataFormatError(
                f"{self.scene_dir(key.scene)}: frames {key.k} and {key.l} hold "
                f"{len(pose1)} and {len(pose2)} object poses; every frame needs one per object"
            )
        flow = pose_flow(pc1, segm1, pose1, pose2)
        if self.decentralize:
            pc1, pc2 = decentre(pc1, pc2)
        return {"pc1": pc1, "pc2": pc2, "segm1": segm1, "segm2": segm2, "flow": flow}


class OGCDRDataModule(SplitPairsDataModule):
    """DataModule of OGC-DR / OGC-DRSV, or of rooms generated in their layout (``generate``).

    Options beyond :class:`SplitPairsDataModule`'s (``flow_method``, ``num_points``,
    ``decentralize``) are those of :class:`OGCDRDataset`.
    """

    layout_hint = LAYOUT_HINT
    dataset_class = OGCDRDataset

    def is_present(self) -> bool:
        return all((self.root / "data" / f"{split}.lst").is_file() for split in SPLITS)
