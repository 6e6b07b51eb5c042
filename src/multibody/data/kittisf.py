"""KITTI-SF as processed and downsampled by OGC (``downsample_kittisf.py``).

::

    <root>/data/%06d/pc1.npy, pc2.npy       (N, 3) float32, N = 8192, separate FPS per frame;
                                            x left, y up, z forward (camera frame)
    <root>/data/%06d/segm1.npy, segm2.npy   (N,) int64, 0 = background (an instance too)
    <root>/data/%06d/flow1.npy              (N, 3) GT flow of pc1 towards frame 2
    <root>/data/%06d/flow2.npy              (N, 3) GT flow of pc2 towards frame 1
    <root>/processed/%06d/{pc1,pc2,segm}.npy   full clouds in correspondence (pc2 = pc1 + flow),
                                            one label array for both (not read here)
    <root>/splits/{train,val}.txt           one scene id a line; OGC ships these in its code
                                            (``data_prepare/kittisf/splits``): train 000000-000099,
                                            val 000100-000199; testing uses val.txt
    <root>/flow_preds/<method>/%06d/flow{1,2}.npy   precomputed flow (flow_preds.py)

Pairs follow OGC: training and validation use (0, 1); testing uses (0, 1) and (1, 0).
Clouds are de-centred (mean of both frames subtracted) like OGC's ``decentralize: True``.
A point count other than ``num_points`` is an error (flow memory is indexed by point).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from multibody.data.common import (
    Augmentation,
    DataFormatError,
    PairDataModule,
    PairDataset,
    PairKey,
    check_labels,
    check_points,
    load_npy,
    require_dir,
)
from multibody.data.flow_preds import read_kitti_flow
from multibody.data.ogc import read_split

TRAIN_PAIRS: tuple[tuple[int, int], ...] = ((0, 1),)
TEST_PAIRS: tuple[tuple[int, int], ...] = ((0, 1), (1, 0))
#: Split name -> file under ``<root>/splits`` (OGC evaluates KITTI-SF on its val list).
SPLIT_FILES: dict[str, str] = {"train": "train.txt", "val": "val.txt", "test": "val.txt"}
LAYOUT_HINT = (
    "<root>/data/%06d/{pc1,pc2,segm1,segm2,flow1,flow2}.npy (OGC's downsampled KITTI-SF) and "
    "<root>/splits/{train,val}.txt (one id a line; OGC's data_prepare/kittisf/splits)"
)


class KITTISFDataset(PairDataset):
    """Frame pairs of one split of OGC's downsampled KITTI-SF (layout in the module docstring).

    Pair (0, 1) reads ``pc1 -> pc2`` with ``flow1``; pair (1, 0) reads ``pc2 -> pc1`` with
    ``flow2``. Labels are returned as stored (0 = background).
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        augmentation: Augmentation | None = None,
        seed: int = 0,
        flow_method: str = "flowstep3d",
        num_points: int = 8192,
        pairs: Sequence[Sequence[int]] | None = None,
        decentralize: bool = True,
        split_files: Mapping[str, str] = SPLIT_FILES,
    ) -> None:
        super().__init__(augmentation, seed)
        if split not in split_files:
            raise ValueError(f"split must be one of {sorted(split_files)}, got {split!r}")
        self.root = require_dir(Path(root), LAYOUT_HINT)
        self.split = split
        self.flow_method = flow_method
        self.num_points = num_points
        self.decentralize = decentralize
        split_path = self.root / "splits" / split_files[split]
        self.scenes = read_split(split_path)
        missing = [s for s in self.scenes if not (self.root / "data" / s).is_dir()]
        if missing:
            raise DataFormatError(
                f"{split_path} lists {len(missing)} scene(s) without a folder under "
                f"{self.root / 'data'}, e.g. {missing[0]!r}"
            )
        if pairs is None:
            pairs = TEST_PAIRS if split == "test" else TRAIN_PAIRS
        pair_list = [(int(k), int(l)) for k, l in pairs]
        bad = [p for p in pair_list if sorted(p) != [0, 1]]
        if bad:
            raise ValueError(f"KITTI-SF pairs must be (0, 1) or (1, 0), got {bad}")
        self.pairs = [PairKey(scene, k, l) for scene in self.scenes for k, l in pair_list]

    def _frame(self, scene: str, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Checked ``pc (N, 3), segm (N,), flow (N, 3)`` of frame 0 or 1 (files ``*1`` / ``*2``)."""
        folder = self.root / "data" / scene
        n = frame + 1
        pc_path, segm_path, flow_path = (folder / f"{k}{n}.npy" for k in ("pc", "segm", "flow"))
        pc = check_points(load_npy(pc_path, "point cloud"), str(pc_path), self.num_points)
        segm = check_labels(load_npy(segm_path, "segmentation"), str(segm_path), len(pc))
        flow = check_points(load_npy(flow_path, "scene flow"), str(flow_path), len(pc))
        return pc, segm, flow

    def load_pair(self, index: int) -> dict[str, np.ndarray]:
        key = self.pairs[index]
        pc1, segm1, flow = self._frame(key.scene, key.k)
        pc2, segm2, _ = self._frame(key.scene, key.l)
        if self.decentralize:
            center = (pc1.mean(0) + pc2.mean(0)) / 2
            pc1, pc2 = pc1 - center, pc2 - center
        return {"pc1": pc1, "pc2": pc2, "segm1": segm1, "segm2": segm2, "flow": flow}

    def precomputed_flow_path(self, index: int) -> Path:
        key = self.pairs[index]
        return self.root / "flow_preds" / self.flow_method / key.scene / f"flow{key.k + 1}.npy"

    def load_precomputed_flow(self, index: int, method: str | None = None) -> np.ndarray:
        """Precomputed flow (N, 3) of pair ``index``: ``flow1`` for (0, 1), ``flow2`` for (1, 0)."""
        key = self.pairs[index]
        return read_kitti_flow(
            self.root, method or self.flow_method, key.scene, key.k + 1, self.num_points
        )


class KITTISFDataModule(PairDataModule):
    """DataModule of OGC's KITTI-SF, or of traffic scenes generated in its layout."""

    layout_hint = LAYOUT_HINT

    def __init__(
        self,
        root: str,
        batch_size: int = 4,
        eval_batch_size: int | None = None,
        num_workers: int = 0,
        augmentation: Augmentation | None = None,
        seed: int = 0,
        generate: dict[str, Any] | None = None,
        flow_method: str = "flowstep3d",
        num_points: int = 8192,
        train_pairs: Sequence[Sequence[int]] = TRAIN_PAIRS,
        test_pairs: Sequence[Sequence[int]] = TEST_PAIRS,
        decentralize: bool = True,
        split_files: Mapping[str, str] = SPLIT_FILES,
    ) -> None:
        super().__init__(
            root, batch_size, eval_batch_size, num_workers, augmentation, seed, generate
        )
        self.flow_method = flow_method
        self.num_points = num_points
        self.train_pairs = [tuple(p) for p in train_pairs]
        self.test_pairs = [tuple(p) for p in test_pairs]
        self.decentralize = decentralize
        self.split_files = dict(split_files)

    def is_present(self) -> bool:
        return all((self.root / "splits" / name).is_file() for name in self.split_files.values())

    def make_dataset(self, split: str, augmentation: Augmentation | None) -> KITTISFDataset:
        return KITTISFDataset(
            self.root,
            split,
            augmentation,
            self.seed,
            self.flow_method,
            self.num_points,
            self.test_pairs if split == "test" else self.train_pairs,
            self.decentralize,
            self.split_files,
        )
