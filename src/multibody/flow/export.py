"""Fit a cold-start flow source once and store its flow in OGC's ``flow_preds`` layout.

``flow_source=neural_prior`` fits the built-in estimator at the start of every training run;
writing its flow as ``<root>/flow_preds/<method>/`` instead (``scripts/export_flow.py``) lets
runs, sweeps and baselines read the same flow through ``flow_source.method=<method>`` (of the
default ``flow_source=precomputed``). Scenes are independent, so shards of them can run side
by side; a scene's file is written whole once all its pairs are fitted, so a killed export
resumes.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from multibody.data.common import PairDataModule
from multibody.data.flow_preds import (
    DEFAULT_VIEW_SEL,
    SceneFlowPreds,
    scene_flow_path,
    write_scene_flows,
    write_view_sel,
)
from multibody.fileio import atomic_write
from multibody.flow.sources import FlowSource

log = logging.getLogger(__name__)


@dataclass
class ExportSummary:
    """What one split's export did: scenes written and already there, and the EPE3D of the
    written flow against ground truth (None when nothing was written)."""

    split: str
    written: int
    skipped: int
    epe: float | None


def all_pairs_dataset(datamodule: PairDataModule, split: str) -> SceneFlowPreds:
    """The split's dataset over every ``view_sel`` pair of OGC's default order, unaugmented."""
    if datamodule.pairs_option is None or not issubclass(datamodule.dataset_class, SceneFlowPreds):
        raise ValueError(
            f"{type(datamodule).__name__}: flow export writes the one-file-per-scene layout of "
            "multi-frame datasets (SAPIEN, OGC-DR, OGC-DRSV and their generated versions)"
        )
    kwargs = {**datamodule.dataset_kwargs(split), datamodule.pairs_option: DEFAULT_VIEW_SEL}
    dataset = datamodule.dataset_class(
        datamodule.root, split=split, augmentation=None, seed=datamodule.seed, **kwargs
    )
    # the frames that training accepts (SAPIEN and single views allow one visible part)
    dataset.min_parts = datamodule.min_parts
    return dataset


def source_record(source: FlowSource) -> dict:
    """What made a flow: the source's class and plain settings, and the pair order."""
    settings = {k: v for k, v in sorted(vars(source).items())
                if isinstance(v, (bool, int, float, str))}
    return {"source": f"{type(source).__module__}.{type(source).__qualname__}",
            "settings": settings, "view_sel": DEFAULT_VIEW_SEL}


def check_record(folder: Path, method: str, record: dict, overwrite: bool) -> None:
    """Write ``flow_preds/<method>.source.json``, or refuse to add to files that another source
    or setting wrote (unless ``overwrite``, which refits every scene)."""
    path = folder / "flow_preds" / f"{method}.source.json"
    if path.is_file() and not overwrite:
        found = json.loads(path.read_text())
        if found != json.loads(json.dumps(record)):
            raise ValueError(f"{path}: the flow there was fitted by {found}, this export asks "
                             f"for {record}; export into another method or pass overwrite")
    text = json.dumps(record, indent=1)
    atomic_write(path, lambda handle: handle.write(text.encode()))


def check_shard(shard: int, num_shards: int, batch_size: int) -> None:
    if num_shards < 1 or not 0 <= shard < num_shards:
        raise ValueError(f"need num_shards >= 1 and 0 <= shard < num_shards, got shard {shard} "
                         f"of {num_shards}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")


def export_split(
    dataset: SceneFlowPreds,
    split: str,
    source: FlowSource,
    method: str,
    shard: int = 0,
    num_shards: int = 1,
    batch_size: int = 16,
    overwrite: bool = False,
) -> ExportSummary:
    """Fit ``source`` on the pairs of this shard's scenes (every ``num_shards``-th scene from
    ``shard``) and write each scene's (V, N, 3) flows, rows in ``DEFAULT_VIEW_SEL`` order.

    A pair's ``pair_index`` is its index in the all-pairs dataset, so seeded sources give the
    same flow whatever the shard or batch; on a training split whose pairs are in that order
    (``train_view_pairs`` of conf/dataset/articulated.yaml), it is bitwise the flow that
    ``flow_source=neural_prior`` fits at a run's cold start. Scenes whose file exists are skipped
    unless ``overwrite``; files that another source or setting wrote are refused."""
    check_shard(shard, num_shards, batch_size)
    if method == dataset.flow_method:
        raise ValueError(f"method {method!r} is the data's own flow_method (its flow files under "
                         f"{dataset.flow_root / 'flow_preds'}): name another method")
    rows = {tuple(p): i for i, p in enumerate(DEFAULT_VIEW_SEL)}
    scenes = list(dict.fromkeys(key.scene for key in dataset.pairs))[shard::num_shards]
    root = dataset.flow_root
    todo = [s for s in scenes if overwrite or not scene_flow_path(root, method, s).is_file()]
    wanted = set(todo)
    indices = [i for i, key in enumerate(dataset.pairs) if key.scene in wanted]
    check_record(root, method, source_record(source), overwrite)
    write_view_sel(root, method, DEFAULT_VIEW_SEL)
    pending: dict[str, np.ndarray] = {}
    filled: dict[str, int] = {}
    err_sum, count, start = 0.0, 0, time.monotonic()
    loader = DataLoader(Subset(dataset, indices), batch_size=batch_size, shuffle=False)
    for batch in loader:
        flow = source(batch, dataset)
        err = (flow - batch["flow"]).norm(dim=-1).mean(dim=-1)
        err_sum, count = err_sum + float(err.sum()), count + err.numel()
        for b, index in enumerate(batch["pair_index"].tolist()):
            key = dataset.pairs[index]
            flows = pending.setdefault(
                key.scene, np.zeros((len(rows), *flow.shape[1:]), np.float32)
            )
            flows[rows[(key.k, key.l)]] = flow[b].cpu().numpy()
            filled[key.scene] = filled.get(key.scene, 0) + 1
            if filled[key.scene] == len(rows):
                write_scene_flows(root, method, key.scene, pending.pop(key.scene))
        elapsed = time.monotonic() - start
        log.info(
            "%s shard %d/%d: %d of %d pairs, EPE3D so far %.4f, %.0f s left",
            split, shard, num_shards, count, len(indices), err_sum / count,
            elapsed / count * (len(indices) - count),
        )
    if pending:
        raise RuntimeError(f"{split}: scenes {sorted(pending)} lack some of the pairs "
                           f"{DEFAULT_VIEW_SEL}; nothing of them was written")
    return ExportSummary(split, len(todo), len(scenes) - len(todo),
                         err_sum / count if count else None)


def export_flows(
    datamodule: PairDataModule,
    source: FlowSource,
    method: str,
    splits: Sequence[str] = ("train", "val", "test"),
    shard: int = 0,
    num_shards: int = 1,
    batch_size: int = 16,
    overwrite: bool = False,
) -> list[ExportSummary]:
    """:func:`export_split` for each of ``splits`` of ``datamodule``'s data (generated first
    if the datamodule generates and it is missing)."""
    check_shard(shard, num_shards, batch_size)
    if num_shards > 1 and not datamodule.is_present():
        # two shards would generate the same data into one folder at once
        raise FileNotFoundError(f"{datamodule.root} holds no data to export the flow of; "
                                "generate it first (run train.py or one shard alone)")
    datamodule.prepare_data()
    summaries = []
    with torch.no_grad():
        for split in splits:
            dataset = all_pairs_dataset(datamodule, split)
            summaries.append(export_split(dataset, split, source, method, shard, num_shards,
                                          batch_size, overwrite))
            log.info("%s: %s", split, summaries[-1])
    return summaries


__all__ = ["ExportSummary", "all_pairs_dataset", "export_flows", "export_split", "source_record"]

