"""Shared pieces of every dataset: checked file readers, the frame-pair dataset, the DataModule.

Every dataset yields one *frame pair* per item, as a dict of tensors:

- ``pc1``, ``pc2``: (N, 3) float32, the two frames (not in correspondence)
- ``segm1``, ``segm2``: (N,) int64 ground-truth instance labels (evaluation / supervised only)
- ``flow``: (N, 3) float32 ground-truth scene flow of ``pc1`` towards frame 2
- ``pair_index``: () int64, index of the pair in ``dataset.pairs`` (the flow-memory key)
- ``frames``: (2,) int64, the frame indices (k, l)
- ``aug_rot``: (3, 3) float32, the augmentation rotation applied to both frames (identity if none)
- ``scene``: str, the scene id

Batches collate these to (B, N, 3), (B, N), (B,), (B, 2), (B, 3, 3) and a list of str.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset


class DataFormatError(ValueError):
    """A dataset file or folder does not match the published layout; the message names it."""


@dataclass(frozen=True)
class PairKey:
    """One frame pair (k -> l) of one scene: the unit of training, evaluation and flow memory."""

    scene: str
    k: int
    l: int


def require_dir(path: Path, layout_hint: str) -> Path:
    """Return ``path`` if it is a directory, else raise naming the expected layout."""
    path = Path(path)
    if not path.is_dir():
        raise DataFormatError(
            f"dataset folder {path} does not exist; expected layout: {layout_hint}"
        )
    return path


def require_file(path: Path, what: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"missing {what}: {path}")
    return path


def load_npy(path: Path, what: str = "array file") -> np.ndarray:
    """Read a ``.npy`` file, turning a missing or unreadable file into a ``DataFormatError``."""
    path = require_file(path, what)
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as err:
        raise DataFormatError(f"cannot read {what} {path}: {err}") from err


def load_npz(path: Path, keys: tuple[str, ...], what: str = "scene file") -> dict[str, Any]:
    """Read the named keys of a ``.npz`` file (pickles allowed: the published files need them)."""
    path = require_file(path, what)
    try:
        with np.load(path, allow_pickle=True) as archive:
            missing = [k for k in keys if k not in archive.files]
            if missing:
                raise DataFormatError(
                    f"{what} {path} lacks key(s) {missing}; it has {sorted(archive.files)}"
                )
            return {k: archive[k] for k in keys}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as err:
        raise DataFormatError(f"cannot read {what} {path}: {err}") from err


def check_points(points: np.ndarray, source: str, n_points: int | None = None) -> np.ndarray:
    """Check an (N, 3) array of finite coordinates; returns it as float32.

    ``source`` names the file (and frame) in the error message.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise DataFormatError(f"{source}: points must have shape (N, 3), got {points.shape}")
    if n_points is not None and points.shape[0] != n_points:
        raise DataFormatError(f"{source}: expected {n_points} points, got {points.shape[0]}")
    if not np.issubdtype(points.dtype, np.number):
        raise DataFormatError(f"{source}: points have non-numeric dtype {points.dtype}")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise DataFormatError(
            f"{source}: {int(bad.sum())} point(s) with NaN or inf coordinates "
            f"(first at index {int(np.flatnonzero(bad)[0])})"
        )
    return points.astype(np.float32, copy=False)


def check_labels(labels: np.ndarray, source: str, n_points: int, min_label: int = 0) -> np.ndarray:
    """Check an (N,) integer label array matching ``n_points``; returns it as int64."""
    labels = np.asarray(labels)
    if labels.ndim != 1 or labels.shape[0] != n_points:
        raise DataFormatError(
            f"{source}: labels must have shape ({n_points},) to match the points, "
            f"got {labels.shape}"
        )
    if not np.issubdtype(labels.dtype, np.integer):
        if np.issubdtype(labels.dtype, np.floating) and np.all(np.mod(labels, 1) == 0):
            labels = labels.astype(np.int64)
        else:
            raise DataFormatError(f"{source}: labels must be integers, got dtype {labels.dtype}")
    if labels.size and labels.min() < min_label:
        raise DataFormatError(
            f"{source}: labels must be >= {min_label}, found {int(labels.min())}"
        )
    return labels.astype(np.int64, copy=False)


def random_rotation(mode: str, up_axis: int, generator: torch.Generator) -> torch.Tensor:
    """A random rotation (3, 3): ``none`` (identity), ``up`` (about ``up_axis``), ``so3``."""
    if mode == "none":
        return torch.eye(3)
    if mode == "up":
        angle = float(torch.rand((), generator=generator)) * 2 * math.pi
        c, s = math.cos(angle), math.sin(angle)
        a, b = [i for i in range(3) if i != up_axis]
        rot = torch.eye(3)
        rot[a, a], rot[a, b], rot[b, a], rot[b, b] = c, -s, s, c
        return rot
    if mode == "so3":
        q = torch.randn(4, generator=generator)
        q = q / q.norm()
        w, x, y, z = q.tolist()
        return torch.tensor(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
    raise ValueError(f"augmentation rotation must be one of none/up/so3, got {mode!r}")


@dataclass
class Augmentation:
    """Random rigid augmentation of both frames of a pair (same rotation), plus point jitter.

    The rotation is reported in ``aug_rot`` so that flow memory, stored in the dataset frame,
    can be mapped in and out of the augmented frame.
    """

    rotation: str = "none"
    up_axis: int = 1
    jitter: float = 0.0

    def __post_init__(self) -> None:
        random_rotation(self.rotation, self.up_axis, torch.Generator())  # validates the mode
        if self.jitter < 0:
            raise ValueError(f"augmentation jitter must be >= 0, got {self.jitter}")

    def __call__(self, item: dict[str, Any], generator: torch.Generator) -> dict[str, Any]:
        rot = random_rotation(self.rotation, self.up_axis, generator)
        item["aug_rot"] = rot
        if self.rotation != "none":
            for key in ("pc1", "pc2", "flow"):
                item[key] = item[key] @ rot.T
        if self.jitter > 0:
            for key in ("pc1", "pc2"):
                item[key] = item[key] + self.jitter * torch.randn(
                    item[key].shape, generator=generator
                )
        return item


class PairDataset(Dataset):
    """Base class: a list of frame pairs of one split, read lazily.

    Subclasses set ``self.pairs`` (list of :class:`PairKey`) and implement :meth:`load_pair`.
    """

    pairs: list[PairKey]

    def __init__(self, augmentation: Augmentation | None = None, seed: int = 0) -> None:
        self.augmentation = augmentation
        self.seed = seed
        self.epoch = 0

    def load_pair(self, index: int) -> dict[str, np.ndarray]:
        """Return numpy ``pc1, pc2, segm1, segm2, flow`` for ``self.pairs[index]``."""
        raise NotImplementedError

    def set_epoch(self, epoch: int) -> None:
        """Augmentation draws depend on (seed, epoch, index) only, so resumed runs repeat them."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> dict[str, Any]:
        key = self.pairs[index]
        arrays = self.load_pair(index)
        item: dict[str, Any] = {
            "pc1": torch.from_numpy(np.ascontiguousarray(arrays["pc1"], dtype=np.float32)),
            "pc2": torch.from_numpy(np.ascontiguousarray(arrays["pc2"], dtype=np.float32)),
            "segm1": torch.from_numpy(np.ascontiguousarray(arrays["segm1"], dtype=np.int64)),
            "segm2": torch.from_numpy(np.ascontiguousarray(arrays["segm2"], dtype=np.int64)),
            "flow": torch.from_numpy(np.ascontiguousarray(arrays["flow"], dtype=np.float32)),
            "pair_index": torch.tensor(index, dtype=torch.int64),
            "frames": torch.tensor([key.k, key.l], dtype=torch.int64),
            "aug_rot": torch.eye(3),
            "scene": key.scene,
        }
        if self.augmentation is not None:
            gen = torch.Generator().manual_seed(
                (self.seed * 1_000_003 + self.epoch) * 10_000_019 + index
            )
            item = self.augmentation(item, gen)
        return item


class PairDataModule(L.LightningDataModule):
    """Base DataModule: builds one :class:`PairDataset` per split via :meth:`make_dataset`."""

    layout_hint: str = ""

    def __init__(
        self,
        root: str,
        batch_size: int = 8,
        eval_batch_size: int | None = None,
        num_workers: int = 0,
        augmentation: Augmentation | None = None,
        seed: int = 0,
        generate: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.root = Path(root)
        self.batch_size = batch_size
        self.eval_batch_size = eval_batch_size or batch_size
        self.num_workers = num_workers
        self.augmentation = augmentation
        self.seed = seed
        self.generate = dict(generate) if generate else None
        self.datasets: dict[str, PairDataset] = {}

    def is_present(self) -> bool:
        """Whether ``root`` already holds this dataset (subclasses check their marker file)."""
        return self.root.is_dir()

    def prepare_data(self) -> None:
        """Generate the synthetic dataset on first use when ``generate`` is configured.

        ``generate`` = ``{kind, scenes, seed}`` (see :mod:`multibody.data.generate`); real
        datasets leave it unset and must already be at ``root``.
        """
        if self.generate is None or self.is_present():
            return
        from multibody.data.generate import generate

        generate(out=self.root, **self.generate)

    def make_dataset(self, split: str, augmentation: Augmentation | None) -> PairDataset:
        raise NotImplementedError

    def dataset(self, split: str) -> PairDataset:
        """The dataset of ``split`` (train / val / test), built on first use and cached."""
        if split not in self.datasets:
            aug = self.augmentation if split == "train" else None
            self.datasets[split] = self.make_dataset(split, aug)
        return self.datasets[split]

    def setup(self, stage: str | None = None) -> None:
        require_dir(self.root, self.layout_hint)
        if not self.is_present():
            raise DataFormatError(
                f"{self.root} does not hold this dataset; expected layout: {self.layout_hint}"
            )
        splits = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",)}
        for split in splits.get(stage or "", ("train", "val", "test")):
            self.dataset(split)

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        ds = self.dataset(split)
        gen = torch.Generator().manual_seed(self.seed)
        return DataLoader(
            ds,
            batch_size=self.batch_size if split == "train" else self.eval_batch_size,
            shuffle=shuffle,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            generator=gen,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)
