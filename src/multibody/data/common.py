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

import inspect
import itertools
import math
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import lightning as L
import numpy as np
import torch
import torch.distributed as dist
from lightning.pytorch.overrides.distributed import UnrepeatedDistributedSampler
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, Dataset, DistributedSampler

#: how much of each split ``PairDataModule.setup`` reads up front (see its docstring)
VALIDATE_MODES = ("none", "first", "all")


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


def load_points(path: Path, what: str, n_points: int | None = None) -> np.ndarray:
    """Read a checked (N, 3) float32 ``.npy`` array (points or flow) of ``n_points`` rows."""
    return check_points(load_npy(path, what), str(path), n_points)


def load_labels(path: Path, what: str, n_points: int) -> np.ndarray:
    """Read a checked (N,) int64 ``.npy`` label array matching ``n_points`` points."""
    return check_labels(load_npy(path, what), str(path), n_points)


def read_split(path: Path, data_dir: Path | None = None) -> list[str]:
    """Scene names of a split file (one a line, blank lines ignored); raises if none.

    With ``data_dir``, every listed scene must also have a folder ``<data_dir>/<scene>``.
    """
    names = [line.strip() for line in require_file(path, "split file").read_text().splitlines()]
    names = [name for name in names if name]
    if not names:
        raise DataFormatError(f"split file {path} lists no scenes")
    if data_dir is not None:
        require_scene_dirs(names, data_dir, str(path))
    return names


def require_scene_dirs(names: Sequence[str], data_dir: Path, source: str) -> None:
    """Raise unless every scene of ``names`` (listed by ``source``) has a folder in ``data_dir``."""
    missing = [name for name in names if not (data_dir / name).is_dir()]
    if missing:
        raise DataFormatError(
            f"{source} lists {len(missing)} scene(s) without a folder under {data_dir}, "
            f"e.g. {missing[0]!r}"
        )


def decentre(pc1: np.ndarray, pc2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Subtract the mean of both frames' centres from both, as OGC's ``decentralize``.

    pc1: (N, 3), pc2: (M, 3) -> the two moved clouds.
    """
    center = (pc1.mean(0) + pc2.mean(0)) / 2
    return pc1 - center, pc2 - center


def int_pairs(pairs: Sequence[Sequence[int]] | None) -> list[tuple[int, int]] | None:
    """Config frame pairs as int tuples (None stays None); anything but two frames is an error."""
    if pairs is None:
        return None
    bad = [list(p) for p in pairs if len(p) != 2]
    if bad:
        raise ValueError(f"a frame pair is two frame indices (k, l), got {bad}")
    return [(int(k), int(l)) for k, l in pairs]


def pair_keys(scenes: Sequence[str], pairs: Sequence[Sequence[int]]) -> list[PairKey]:
    """Every frame pair ``(k, l)`` of ``pairs`` for every scene, scene-major."""
    return [PairKey(scene, k, l) for scene in scenes for k, l in int_pairs(pairs)]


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


def check_parts(labels: np.ndarray, source: str, min_parts: int) -> None:
    """Refuse a frame whose labels (N,) hold fewer than ``min_parts`` distinct parts.

    A single rigid body has no multi-body motion to learn or to segment, so by default it is
    a data error rather than a silent zero-information sample; ``min_parts=1`` accepts it.
    """
    parts = np.unique(labels)
    if parts.size < min_parts:
        raise DataFormatError(
            f"{source}: {parts.size} part(s) (labels {parts.tolist()}), at least {min_parts} "
            f"required; a frame must show several rigid bodies (set the DataModule's "
            f"min_parts=1 to accept single-part frames)"
        )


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
    #: fewer distinct labels in a frame is a DataFormatError (see :func:`check_parts`)
    min_parts: int = 2

    def __init__(self, augmentation: Augmentation | None = None, seed: int = 0) -> None:
        self.augmentation = augmentation
        self.seed = seed
        self.epoch = 0

    def load_pair(self, index: int) -> dict[str, np.ndarray]:
        """Return numpy ``pc1, pc2, segm1, segm2, flow`` for ``self.pairs[index]``."""
        raise NotImplementedError

    def scene_source(self, scene: str) -> str:
        """Where ``scene`` is stored, for error messages (loaders name its file or folder)."""
        return f"{type(self).__name__} scene {scene!r}"

    def set_epoch(self, epoch: int) -> None:
        """Augmentation draws depend on (seed, epoch, index) only, so resumed runs repeat them."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> dict[str, Any]:
        key = self.pairs[index]
        arrays = self.load_pair(index)
        for frame, labels in ((key.k, arrays["segm1"]), (key.l, arrays["segm2"])):
            check_parts(labels, f"{self.scene_source(key.scene)} frame {frame}", self.min_parts)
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


class EpochSampler(DistributedSampler):
    """Training order that depends on (seed, epoch) only and can start part-way into an epoch.

    Epoch ``e`` visits ``randperm(len(dataset))`` drawn from a generator seeded with
    ``seed + e`` (``DistributedSampler``'s rule), each rank taking its padded share. Being a
    ``DistributedSampler`` (of one rank when not distributed), Lightning neither replaces it
    under DDP nor skips its :meth:`set_epoch`. ``start`` skips that many of the rank's indices
    in the next iteration only: the pairs a resumed run already trained on in that epoch.
    """

    def __init__(self, dataset: Dataset, seed: int, shuffle: bool = True) -> None:
        distributed = dist.is_available() and dist.is_initialized()
        super().__init__(
            dataset,
            num_replicas=dist.get_world_size() if distributed else 1,
            rank=dist.get_rank() if distributed else 0,
            shuffle=shuffle,
            seed=seed,
        )
        self.start = 0

    def __iter__(self) -> Iterator[int]:
        start, self.start = self.start, 0
        return itertools.islice(super().__iter__(), start, None)


class ResumableDataLoader(DataLoader):
    """The training loader: a checkpoint stores how far into its epoch it was, and a run
    resumed from a mid-epoch checkpoint trains on the rest of that epoch's batches, in the
    order the uninterrupted run would have used.

    Lightning saves :meth:`state_dict` (it is a ``_Stateful`` loader) in every checkpoint and
    hands it back to :meth:`load_state_dict` before iterating. Iteration starts lazily, at the
    first ``next``, so it sees the epoch that Lightning sets on the sampler after creating the
    iterator; the worker-seed generator is then reseeded from (seed, epoch) too.
    """

    sampler: EpochSampler

    def __init__(self, dataset: Dataset, sampler: EpochSampler, **kwargs: Any) -> None:
        super().__init__(dataset, sampler=sampler, **kwargs)
        self.batches_done = 0
        self._resume: dict[str, int] | None = None

    def state_dict(self) -> dict[str, int]:
        return {"epoch": self.sampler.epoch, "batches_done": self.batches_done}

    def load_state_dict(self, state: Mapping[str, int]) -> None:
        self._resume = {"epoch": int(state["epoch"]), "batches_done": int(state["batches_done"])}

    def __iter__(self) -> Iterator[Any]:
        resume, self._resume = self._resume, None
        epoch = self.sampler.epoch
        # a checkpoint from the end of an epoch resumes into the next one: nothing to skip
        skip = resume["batches_done"] if resume and resume["epoch"] == epoch else 0
        self.sampler.start = skip * self.batch_size
        if self.generator is not None:
            self.generator.manual_seed(self.sampler.seed * 1_000_003 + epoch)
        self.batches_done = skip
        for batch in super().__iter__():
            self.batches_done += 1
            yield batch


class LoaderRole(NamedTuple):
    """What a test batch is scored for, and the dataset it comes from."""

    segmentation: bool
    motion: bool
    dataset: str


def loader_role(trainer: L.Trainer | None, dataloader_idx: int) -> LoaderRole:
    """The role of test loader ``dataloader_idx``: with a DataModule's ``test_motion_pairs``
    (:meth:`PairDataModule.test_splits`), loader 0 holds the segmentation pairs and loader 1
    the pairs on which flow and motion are scored; otherwise the one loader serves both."""
    loaders = trainer.test_dataloaders if trainer is not None else None
    separate = isinstance(loaders, list | tuple) and len(loaders) > 1
    motion_loader = separate and dataloader_idx == 1
    return LoaderRole(segmentation=dataloader_idx == 0, motion=not separate or motion_loader,
                      dataset=PairDataModule.TEST_MOTION if motion_loader else "test")


class PairDataModule(L.LightningDataModule):
    """Base DataModule: builds one :class:`PairDataset` per split via :meth:`make_dataset`.

    Subclasses name their ``dataset_class``; every constructor option beyond the loader ones
    (``flow_method``, ``num_points``, ...) is forwarded to it for every split, and one it does
    not take is refused here, at construction, naming it.

    ``eval_augmentation``: applied to the val and test splits (default none), e.g. a random
    SO(3) rotation per pair to test how a model trained on upright data generalises.
    ``min_parts``: frames with fewer distinct labels are refused (:func:`check_parts`).
    ``validate``: how many pairs of each split :meth:`setup` reads and checks up front:
    ``first`` (default; catches a systematic format error before any training step),
    ``all`` (one full pass: every file of the splits checked before training) or ``none``.
    ``test_motion_pairs``: frame pairs of the test scenes on which flow and motion are scored,
    when the protocol scores them on other pairs than the segmentation (SAPIEN: all ordered
    pairs, as MultiBodySync and the paper). :meth:`test_dataloader` then returns two loaders,
    the segmentation pairs first; None keeps one loader for both.
    ``train_view_pairs``: the training split's frame pairs only (validation keeps the split's
    own). OGC's loaders return both flows of every pair and its loss trains frame 2 on the
    reverse flow; listing both directions gives each frame 2 that term here (the module reads
    the reverse pair's flow from the memory), with twice the pairs per epoch.
    """

    layout_hint: str = ""
    dataset_class: type[PairDataset] | None = None
    #: the ``dataset_class`` parameter that sets a split's frame pairs (None: it has none)
    pairs_option: str | None = None
    #: the dataset name of the test scenes on the motion pairs (see ``test_motion_pairs``)
    TEST_MOTION = "test_motion"
    #: Parameters of ``dataset_class`` that the DataModule sets itself (per split).
    _own_dataset_params: frozenset[str] = frozenset({"root", "split", "augmentation", "seed"})

    def __init__(
        self,
        root: str,
        batch_size: int = 8,
        eval_batch_size: int | None = None,
        num_workers: int = 0,
        augmentation: Augmentation | None = None,
        eval_augmentation: Augmentation | None = None,
        seed: int = 0,
        generate: Mapping[str, Any] | None = None,
        min_parts: int = 2,
        validate: str = "first",
        test_motion_pairs: Sequence[Sequence[int]] | None = None,
        train_view_pairs: Sequence[Sequence[int]] | None = None,
        **dataset_options: Any,
    ) -> None:
        super().__init__()
        for name, pairs in (("test_motion_pairs", test_motion_pairs),
                            ("train_view_pairs", train_view_pairs)):  # fmt: skip
            if pairs is not None and self.pairs_option is None:
                raise ValueError(f"{type(self).__name__} takes no {name}")
        self.test_motion_pairs = int_pairs(test_motion_pairs)
        self.train_view_pairs = int_pairs(train_view_pairs)
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if min_parts < 1:
            raise ValueError(f"min_parts must be >= 1, got {min_parts}")
        if validate not in VALIDATE_MODES:
            raise ValueError(f"validate must be one of {VALIDATE_MODES}, got {validate!r}")
        self.min_parts = min_parts
        self.validate = validate
        self.root = Path(root)
        self.batch_size = batch_size
        self.eval_batch_size = eval_batch_size or batch_size
        self.num_workers = num_workers
        self.augmentation = augmentation
        self.eval_augmentation = eval_augmentation
        self.seed = seed
        self.generate = plain_dict(generate) if generate else None
        self.dataset_options = self._checked_options(dataset_options)
        self.datasets: dict[str, PairDataset] = {}

    def _checked_options(self, options: dict[str, Any]) -> dict[str, Any]:
        if not options:
            return {}
        name = type(self).__name__
        if self.dataset_class is None:
            raise TypeError(f"{name} takes no dataset options, got {sorted(options)}")
        accepted = set(inspect.signature(self.dataset_class).parameters)
        accepted -= self._own_dataset_params
        unknown = sorted(set(options) - accepted)
        if unknown:
            raise TypeError(
                f"{name}: unknown option(s) {unknown}; besides root, batch sizes, workers, "
                f"augmentation, seed, generate, min_parts, validate, test_motion_pairs and "
                f"train_view_pairs it takes the options of "
                f"{self.dataset_class.__name__}: {sorted(accepted)}"
            )
        return options

    def is_present(self) -> bool:
        """Whether ``root`` already holds this dataset (subclasses check their marker file)."""
        return self.root.is_dir()

    def generator_options(self) -> dict[str, Any]:
        """Generator keyword arguments that make it write what this DataModule reads."""
        return {}

    def check_generated(self) -> None:
        """Raise if the generated data already at ``root`` contradicts ``generate``: the
        generator kind's own check (:func:`multibody.data.generate.check_generated`), given
        ``generate``'s options with :meth:`generator_options` over them, as the data would be
        written."""
        from multibody.data.generate import check_generated

        options = {**self.generate, **self.generator_options()}
        check_generated(options.pop("kind", None), self.root, **options)

    def prepare_data(self) -> None:
        """Generate the synthetic dataset on first use when ``generate`` is configured.

        ``generate`` = ``{kind, scenes, seed, **options}`` (see :mod:`multibody.data.generate`);
        real datasets leave it unset and must already be at ``root``.
        """
        if self.generate is None:
            return
        if self.is_present():
            self.check_generated()
            return
        required = self.generator_options()
        clashes = [
            f"{key}={self.generate[key]!r} (reads {value!r})"
            for key, value in required.items()
            if key in self.generate and self.generate[key] != value
        ]
        if clashes:
            raise ValueError(
                f"{type(self).__name__}: generate sets {', '.join(clashes)}, so the generated "
                f"data would not be where this DataModule reads it"
            )
        from multibody.data.generate import generate

        generate(out=self.root, **{**required, **self.generate})

    def dataset_kwargs(self, split: str) -> dict[str, Any]:
        """Keyword arguments of ``split``'s dataset beyond root, split, augmentation and seed."""
        return dict(self.dataset_options)

    def make_dataset(self, split: str, augmentation: Augmentation | None) -> PairDataset:
        if self.dataset_class is None:
            raise NotImplementedError(f"{type(self).__name__} sets no dataset_class")
        if split == self.TEST_MOTION:
            split = "test"
            kwargs = {**self.dataset_kwargs(split), self.pairs_option: self.test_motion_pairs}
        elif split == "train" and self.train_view_pairs is not None:
            kwargs = {**self.dataset_kwargs(split), self.pairs_option: self.train_view_pairs}
        else:
            kwargs = self.dataset_kwargs(split)
        return self.dataset_class(
            self.root, split=split, augmentation=augmentation, seed=self.seed, **kwargs
        )

    def test_splits(self) -> tuple[str, ...]:
        """The datasets the test stage scores: test, then test_motion if that is set."""
        return ("test",) if self.test_motion_pairs is None else ("test", self.TEST_MOTION)

    def dataset(self, split: str) -> PairDataset:
        """The dataset of ``split`` (train / val / test, or test_motion: the test scenes on
        ``test_motion_pairs``), built on first use and cached."""
        if split not in self.datasets:
            aug = self.augmentation if split == "train" else self.eval_augmentation
            dataset = self.make_dataset(split, aug)
            dataset.min_parts = self.min_parts
            self.datasets[split] = dataset
        return self.datasets[split]

    def setup(self, stage: str | None = None) -> None:
        require_dir(self.root, self.layout_hint)
        if not self.is_present():
            raise DataFormatError(
                f"{self.root} does not hold this dataset; expected layout: {self.layout_hint}"
            )
        splits = {"fit": ("train", "val"), "validate": ("val",), "test": self.test_splits()}
        for split in splits.get(stage or "", ("train", "val", *self.test_splits())):
            self.check_pairs(self.dataset(split))

    def check_pairs(self, dataset: PairDataset) -> None:
        """Read the pairs ``validate`` asks for, so bad files fail here, naming themselves."""
        count = {"none": 0, "first": min(1, len(dataset)), "all": len(dataset)}[self.validate]
        for index in range(count):
            dataset[index]

    def _loader_options(self) -> dict[str, Any]:
        return {
            "num_workers": self.num_workers,
            "persistent_workers": self.num_workers > 0,
            "generator": torch.Generator().manual_seed(self.seed),
        }

    def train_dataloader(self) -> DataLoader:
        # FlowMemory.write needs equal batch counts on every rank: the sampler pads, as
        # Lightning's default DistributedSampler would
        ds = self.dataset("train")
        return ResumableDataLoader(
            ds, EpochSampler(ds, self.seed), batch_size=self.batch_size, **self._loader_options()
        )

    def eval_dataloader(self, split: str) -> DataLoader:
        """The unshuffled loader of one evaluated dataset (val, test or test_motion)."""
        ds = self.dataset(split)
        sampler = None
        if dist.is_available() and dist.is_initialized():
            # Lightning's default DistributedSampler pads the last rank with repeated pairs,
            # which would count those frames twice in the metrics
            sampler = UnrepeatedDistributedSampler(ds, shuffle=False)
        return DataLoader(
            ds, batch_size=self.eval_batch_size, sampler=sampler, **self._loader_options()
        )

    def val_dataloader(self) -> DataLoader:
        return self.eval_dataloader("val")

    def test_dataloader(self) -> DataLoader | list[DataLoader]:
        loaders = [self.eval_dataloader(split) for split in self.test_splits()]
        return loaders[0] if len(loaders) == 1 else loaders


class SplitPairsDataModule(PairDataModule):
    """A DataModule whose datasets take ``pairs``: ``test_pairs`` for the test split,
    ``train_pairs`` for train and val (OGC's convention); ``None`` keeps the dataset's
    default pairs of that split. ``train_view_pairs`` (:class:`PairDataModule`), where set,
    takes precedence on the training split, so ``train_pairs`` then sets validation's only."""

    pairs_option = "pairs"

    def __init__(
        self,
        root: str,
        train_pairs: Sequence[Sequence[int]] | None = None,
        test_pairs: Sequence[Sequence[int]] | None = None,
        **options: Any,
    ) -> None:
        super().__init__(root, **options)
        self.train_pairs = int_pairs(train_pairs)
        self.test_pairs = int_pairs(test_pairs)

    def dataset_kwargs(self, split: str) -> dict[str, Any]:
        pairs = self.test_pairs if split == "test" else self.train_pairs
        return {**self.dataset_options, "pairs": pairs}


def plain_dict(mapping: Mapping[str, Any]) -> dict[str, Any]:
    """A plain, resolved ``dict`` copy of a mapping (Hydra's ``DictConfig`` included), so nested
    generator options reach numpy code as lists and dicts."""
    if isinstance(mapping, DictConfig):
        return OmegaConf.to_container(mapping, resolve=True)
    return dict(mapping)
