"""``ClusteringModel``: a training-free baseline wrapped as a LightningModule for ``eval.py``.

``trainer.test(model, datamodule)`` runs :meth:`ClusteringModel.test_step` on each batch: the
cold-start flow from ``flow_source(batch, dataset)`` (docs/contracts.md), one
``baseline.segment`` call per frame, hard one-hot masks with the largest clusters first
(clusters beyond ``num_slots`` merged into the last slot, so masks are always (B, N, S)), and
the segmentation and flow metrics. The flow metrics score the cold-start flow itself, on the
DataModule's ``test_motion_pairs`` where it sets them (its second test loader, as a learned
model's ``cold_EPE3D``), else on the segmentation pairs. At epoch end ``test/AP`` etc. are
logged and kept in ``test_results`` (the flat dict that ``metrics.json`` gets).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import lightning as L
import numpy as np
import torch

from multibody.baselines.common import ClusteringBaseline, labels_to_masks
from multibody.data.common import loader_role
from multibody.metrics import SceneFlowMetrics, SegmentationMetrics


class ClusteringModel(L.LightningModule):
    """Evaluates ``baseline`` on the test split; no trainable parameters."""

    def __init__(
        self,
        baseline: ClusteringBaseline,
        flow_source: Callable[[dict[str, Any], Any], torch.Tensor],
        num_slots: int,
        flow_threshold: float = 0.01,
        ignore_npoint_thresh: int = 0,
        seg_metric_options: Mapping[str, Any] | None = None,
        mask_postprocess: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
    ) -> None:
        super().__init__()
        if num_slots < 1:
            raise ValueError(f"ClusteringModel: num_slots must be >= 1, got {num_slots}")
        self.baseline = baseline
        self.flow_source = flow_source
        self.num_slots = int(num_slots)
        # as MultibodyModule's: (points, masks) -> the masks the segmentation metrics score
        self.mask_postprocess = mask_postprocess
        self.seg_metrics = SegmentationMetrics(ignore_npoint_thresh=ignore_npoint_thresh,
                                               **(seg_metric_options or {}))
        self.flow_metrics = SceneFlowMetrics(threshold=flow_threshold)
        self.test_results: dict[str, float] = {}

    def segment_batch(self, pc1: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
        """Hard masks (B, N, S) of the baseline on pc1 / flow (B, N, 3)."""
        pts, fl = pc1.detach().cpu().double().numpy(), flow.detach().cpu().double().numpy()
        masks = np.stack([labels_to_masks(self.baseline.segment(p, f), self.num_slots)
                          for p, f in zip(pts, fl, strict=True)])
        return torch.from_numpy(masks).to(pc1.device)

    def test_step(self, batch: dict[str, Any], batch_idx: int, dataloader_idx: int = 0) -> None:
        # the input flow is scored where a learned model scores its cold_EPE3D, so the two
        # compare
        role = loader_role(self._trainer, dataloader_idx)
        flow = self.flow_source(batch, self.trainer.datamodule.dataset(role.dataset))
        if role.motion:
            self.flow_metrics.update(flow.to(batch["flow"]), batch["flow"])
        if not role.segmentation:
            return
        masks = self.segment_batch(batch["pc1"], flow)
        if self.mask_postprocess is not None:
            masks = self.mask_postprocess(batch["pc1"].to(masks), masks)
        self.seg_metrics.update_from_batch(masks, batch)

    def on_test_epoch_end(self) -> None:
        results = {**self.seg_metrics.compute(), **self.flow_metrics.compute()}
        self.seg_metrics.reset()
        self.flow_metrics.reset()
        self.log_dict({f"test/{k}": v for k, v in results.items()}, sync_dist=False,
                      add_dataloader_idx=False)
        self.test_results = results
