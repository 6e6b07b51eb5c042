"""The three callbacks of the training strategy: cold start, online flow update, consensus."""

from __future__ import annotations

import logging
from typing import Any

import lightning as L
import torch
from torch.utils.data import DataLoader, Subset

from multibody.geometry.rotations import part_residuals, rigid_flow
from multibody.training.module import MultibodyModule

log = logging.getLogger(__name__)


def _memory_of(pl_module: L.LightningModule):
    """The module's flow memory, or None for modules without one (supervised, baselines)."""
    return getattr(pl_module, "flow_memory", None)


class ColdStartFlowIngest(L.Callback):
    """Fills the flow memory before training from a cold-start ``source``.

    ``source(batch, dataset) -> (B, N, 3)`` is one of ``multibody.flow``'s flow sources
    (precomputed files in OGC's ``flow_preds`` layout, the built-in neural-prior estimator, or
    noisy ground truth for controlled experiments). Pairs already filled (a resumed run) are
    skipped. The EPE3D of the ingested flow against ground truth is logged as
    ``cold_start/EPE3D``. Under DDP each rank estimates a share of the pairs and the memory's
    all-gathering write gives every rank all of them.
    """

    def __init__(self, source: Any, batch_size: int = 16) -> None:
        if batch_size < 1:
            raise ValueError(f"cold-start batch_size must be >= 1, got {batch_size}")
        self.source = source
        self.batch_size = batch_size
        self.epe: float | None = None

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        memory = _memory_of(pl_module)
        if memory is None:
            return
        todo = torch.nonzero(~memory.filled.cpu()).flatten().tolist()
        if not todo:
            log.info("flow memory already filled (resumed run): cold start skipped")
            return
        dataset = trainer.datamodule.dataset("train")
        # ingest in the dataset frame: the memory stores un-augmented flow
        augmentation, dataset.augmentation = dataset.augmentation, None
        try:
            self._ingest(trainer, pl_module, memory, dataset, todo)
        finally:
            dataset.augmentation = augmentation

    def _ingest(self, trainer, pl_module, memory, dataset, todo: list[int]) -> None:
        world, rank = trainer.world_size, trainer.global_rank
        per_rank = -(-len(todo) // world)
        share = todo[rank * per_rank : (rank + 1) * per_rank]
        # equal batch counts on every rank: pad with the last index (rewritten identically)
        share += [share[-1] if share else todo[-1]] * (per_rank - len(share))
        err_sum, count = 0.0, 0
        loader = DataLoader(Subset(dataset, share), batch_size=self.batch_size, shuffle=False)
        for batch in loader:
            batch = {
                k: v.to(pl_module.device) if isinstance(v, torch.Tensor) else v
                for k, v in batch.items()
            }
            flow = self.source(batch, dataset)
            memory.write(batch["pair_index"], flow, batch["aug_rot"])
            err = (flow - batch["flow"]).norm(dim=-1).mean(dim=-1)
            err_sum += float(err.sum())
            count += err.numel()
        self.epe = err_sum / max(count, 1)
        log.info("cold start: %d pairs ingested, EPE3D vs ground truth %.4f", count, self.epe)
        if trainer.logger is not None:
            trainer.logger.log_metrics({"cold_start/EPE3D": self.epe}, step=0)


class OnlineFlowUpdate(L.Callback):
    """After each training step: d_kl <- alpha d_kl + (1 - alpha) (U_s T^s o (M^s P_k) - P_k).

    ``alpha`` weights the OLD flow: 1 never updates (past flow only), 0 keeps only the current
    estimate. T^s are the step's Kabsch motions, M the predicted masks of frame k: each point
    moves with its argmax part, the union of the paper's eq. 6. Updates start at
    ``start_epoch`` so that the first pass sees the cold-start flow unchanged.
    """

    def __init__(self, alpha: float = 0.9, start_epoch: int = 1) -> None:
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"model.alpha must be in [0, 1] (weight of the old flow), got {alpha}")
        if start_epoch < 0:
            raise ValueError(f"start_epoch must be >= 0, got {start_epoch}")
        self.alpha = alpha
        self.start_epoch = start_epoch

    @staticmethod
    def updated_flow(
        flow: torch.Tensor,
        points: torch.Tensor,
        masks: torch.Tensor,
        rot: torch.Tensor,
        trans: torch.Tensor,
        alpha: float,
    ) -> torch.Tensor:
        """The update rule on tensors: flow, points (B, N, 3), masks (B, N, S), motions."""
        return alpha * flow + (1 - alpha) * rigid_flow(points, masks, rot, trans, hard=True)

    def on_train_batch_end(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        outputs: Any,
        batch: Any,
        batch_idx: int,
    ) -> None:
        memory = _memory_of(pl_module)
        if memory is None or self.alpha == 1.0 or trainer.current_epoch < self.start_epoch:
            return
        if not isinstance(outputs, dict) or "kabsch" not in outputs:
            return
        rot, trans = outputs["kabsch"]
        new = self.updated_flow(outputs["flow"], batch["pc1"], outputs["masks1"], rot, trans,
                                self.alpha)  # fmt: skip
        memory.write(batch["pair_index"], new.detach(), batch["aug_rot"])
        # monitoring only: how far the memory drifts from the true flow (never in the loss)
        epe = (new - batch["flow"]).norm(dim=-1).mean()
        pl_module.log("train/memory_EPE3D", epe, on_step=False, on_epoch=True,
                      batch_size=new.shape[0])


class ConsensusReweighting(L.Callback):
    """beta^s_i = exp(-tau || R^s p_i + t^s - p'_i ||), from the motion head, weights l_seg.

    The paper's eq. read literally: each slot's term of point i gets that slot's own
    agreement. It plugs itself into the module (``pl_module.consensus``); before
    ``warmup_epochs`` it returns None (no reweighting), so an untrained motion head cannot
    zero the loss.
    ``tau = None`` disables consensus (the ablation row without it).
    """

    def __init__(self, tau: float | None = 1.0, warmup_epochs: int = 2) -> None:
        if tau is not None and not tau > 0:
            raise ValueError(f"model.tau must be > 0 (or null to disable consensus), got {tau}")
        if warmup_epochs < 0:
            raise ValueError(f"warmup_epochs must be >= 0, got {warmup_epochs}")
        self.tau = tau
        self.warmup_epochs = warmup_epochs
        self.active = False

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if isinstance(pl_module, MultibodyModule) and self.tau is not None:
            pl_module.consensus = self

    def _update(self, trainer: L.Trainer) -> None:
        self.active = self.tau is not None and trainer.current_epoch >= self.warmup_epochs

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # a run resumed mid-epoch gets no on_train_epoch_start for the epoch it resumes in
        self._update(trainer)

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._update(trainer)

    def weights(
        self, points: torch.Tensor, target: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor
    ) -> torch.Tensor:
        """beta (B, N, S), detached, for points/target (B, N, 3) and motions (B, S, ...)."""
        with torch.no_grad():
            dist = part_residuals(points, target, rot, trans)  # (B, S, N)
            return torch.exp(-self.tau * dist).transpose(1, 2)

    def __call__(self, points, target, rot, trans) -> torch.Tensor | None:
        return self.weights(points, target, rot, trans) if self.active else None
