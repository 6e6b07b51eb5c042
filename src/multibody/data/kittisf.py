"""KITTI-SF as processed and downsampled by OGC (``downsample_kittisf.py``).

::

    <root>/data/%06d/pc1.npy, pc2.npy       (N, 3) float32, N = 8192, separate FPS per frame;
                                            x left, y up, z forward (camera frame)
    <root>/data/%06d/segm1.npy, segm2.npy   (N,) int64, 0 = background (an instance too)
    <root>/data/%06d/flow1.npy              (N, 3) GT flow of pc1 towards frame 2
    <root>/data/%06d/flow2.npy              (N, 3) GT flow of pc2 towards frame 1
    <root>/processed/%06d/{pc1,pc2,segm}.npy   full clouds in correspondence (pc2 = pc1 + flow),
                                            one label array for both (not read here)
    <root>/splits/{train,val}.txt           optional: one scene id a line. OGC ships these in its
                                            code tree (``data_prepare/kittisf/splits``), not with
                                            the data: train 000000-000099, val 000100-000199;
                                            without them the loader uses those lists (built in).
                                            Testing uses val.txt
    <root>/flow_preds/<method>/%06d/flow{1,2}.npy   precomputed flow (flow_preds.py)

Pairs follow OGC: training and validation use (0, 1); testing uses (0, 1) and (1, 0). The
configs train on both (``train_view_pairs``), so that pc2 gets OGC's loss term on ``flow2``.
Clouds are de-centred (mean of both frames subtracted) like OGC's ``decentralize: True``.
A point count other than ``num_points`` is an error (flow memory is indexed by point).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from multibody.data.common import (
    Augmentation,
    PairDataset,
    SplitPairsDataModule,
    decentre,
    load_labels,
    load_points,
    pair_keys,
    read_split,
    require_dir,
    require_scene_dirs,
)
from multibody.data.flow_preds import kitti_flow_path, read_kitti_flow

log = logging.getLogger(__name__)

TRAIN_PAIRS: tuple[tuple[int, int], ...] = ((0, 1),)
TEST_PAIRS: tuple[tuple[int, int], ...] = ((0, 1), (1, 0))
#: Split name -> file under ``<root>/splits`` (OGC evaluates KITTI-SF on its val list).
SPLIT_FILES: dict[str, str] = {"train": "train.txt", "val": "val.txt", "test": "val.txt"}
#: OGC's split lists (``data_prepare/kittisf/splits/{train,val}.txt`` of its code tree, which
#: its loader reads by path): what a split file of these names means when ``<root>/splits``
#: does not hold it, as OGC's downloads of the data carry no split files.
OGC_SPLITS: dict[str, tuple[str, ...]] = {
    "train.txt": tuple(f"{i:06d}" for i in range(100)),
    "val.txt": tuple(f"{i:06d}" for i in range(100, 200)),
}
LAYOUT_HINT = (
    "<root>/data/%06d/{pc1,pc2,segm1,segm2,flow1,flow2}.npy (OGC's downsampled KITTI-SF), "
    "optionally <root>/splits/{train,val}.txt (one id a line; default OGC's "
    "data_prepare/kittisf/splits: train 000000-000099, val 000100-000199)"
)


def with_default_splits(split_files: Mapping[str, str] | None) -> dict[str, str]:
    """:data:`SPLIT_FILES` with the given entries replacing theirs (one list can change alone)."""
    return {**SPLIT_FILES, **(split_files or {})}


def split_file_path(root: Path, name: str | Path) -> Path:
    """Where split file ``name`` is read from: as given when absolute, else ``<root>/splits``."""
    path = Path(name)
    return path if path.is_absolute() else root / "splits" / path


def read_kittisf_split(root: Path, name: str | Path) -> list[str]:
    """Scene ids of split file ``name`` (:func:`split_file_path`); OGC's list of that name
    (:data:`OGC_SPLITS`) when the file is not there. Every scene needs ``<root>/data/<id>``."""
    path = split_file_path(root, name)
    if path.is_file() or str(name) not in OGC_SPLITS:
        return read_split(path, root / "data")
    names = list(OGC_SPLITS[str(name)])
    log.info("%s not found: using OGC's %s (%s-%s)", path, name, names[0], names[-1])
    require_scene_dirs(names, root / "data", f"OGC's split {name} (no {path})")
    return names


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
        split_files: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(augmentation, seed)
        split_files = with_default_splits(split_files)
        if split not in split_files:
            raise ValueError(f"split must be one of {sorted(split_files)}, got {split!r}")
        self.root = require_dir(Path(root), LAYOUT_HINT)
        self.split = split
        self.flow_method = flow_method
        self.num_points = num_points
        self.decentralize = decentralize
        self.scenes = read_kittisf_split(self.root, split_files[split])
        if pairs is None:
            pairs = TEST_PAIRS if split == "test" else TRAIN_PAIRS
        self.pairs = pair_keys(self.scenes, pairs)
        bad = sorted({(p.k, p.l) for p in self.pairs if sorted((p.k, p.l)) != [0, 1]})
        if bad:
            raise ValueError(f"KITTI-SF pairs must be (0, 1) or (1, 0), got {bad}")

    def scene_source(self, scene: str) -> str:
        return str(self.root / "data" / scene)

    def _frame(self, scene: str, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Checked ``pc (N, 3), segm (N,), flow (N, 3)`` of frame 0 or 1 (files ``*1`` / ``*2``)."""
        folder = self.root / "data" / scene
        n = frame + 1
        pc_path, segm_path, flow_path = (folder / f"{k}{n}.npy" for k in ("pc", "segm", "flow"))
        pc = load_points(pc_path, "point cloud", self.num_points)
        segm = load_labels(segm_path, "segmentation", len(pc))
        flow = load_points(flow_path, "scene flow", len(pc))
        return pc, segm, flow

    def load_pair(self, index: int) -> dict[str, np.ndarray]:
        key = self.pairs[index]
        pc1, segm1, flow = self._frame(key.scene, key.k)
        pc2, segm2, _ = self._frame(key.scene, key.l)
        if self.decentralize:
            pc1, pc2 = decentre(pc1, pc2)
        return {"pc1": pc1, "pc2": pc2, "segm1": segm1, "segm2": segm2, "flow": flow}

    def precomputed_flow_path(self, index: int, method: str | None = None) -> Path:
        """``flow_preds/<method>/<scene>/flow1.npy`` for (0, 1), ``flow2.npy`` for (1, 0)."""
        key = self.pairs[index]
        return kitti_flow_path(self.root, method or self.flow_method, key.scene, key.k + 1)

    def load_precomputed_flow(self, index: int, method: str | None = None) -> np.ndarray:
        """Precomputed flow (N, 3) of pair ``index``: ``flow1`` for (0, 1), ``flow2`` for (1, 0)."""
        key = self.pairs[index]
        return read_kitti_flow(
            self.root, method or self.flow_method, key.scene, key.k + 1, self.num_points
        )


class KITTISFDataModule(SplitPairsDataModule):
    """DataModule of OGC's KITTI-SF, or of traffic scenes generated in its layout.

    Options beyond :class:`SplitPairsDataModule`'s (``flow_method``, ``num_points``,
    ``decentralize``, ``split_files``) are those of :class:`KITTISFDataset`.
    """

    layout_hint = LAYOUT_HINT
    dataset_class = KITTISFDataset

    def __init__(self, root: str, batch_size: int = 4, **options: Any) -> None:
        super().__init__(root, batch_size=batch_size, **options)

    def is_present(self) -> bool:
        """Real data (no ``generate``): its ``data`` folder, as OGC's lists stand in for missing
        split files. Generated data: its split files too, which the generator writes last."""
        if self.generate is None:
            return (self.root / "data").is_dir()
        split_files = with_default_splits(self.dataset_options.get("split_files"))
        return all(split_file_path(self.root, name).is_file() for name in split_files.values())
