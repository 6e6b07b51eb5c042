"""The LightningModule: ``MultibodyNet`` plus its training objective and evaluation metrics."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import lightning as L
import torch
from torch import nn

from multibody.flow import FlowMemory
from multibody.geometry.kabsch import weighted_kabsch
from multibody.geometry.rotations import rigid_flow
from multibody.metrics import MotionMetrics, SceneFlowMetrics, SegmentationMetrics
from multibody.training.checkpoint_io import config_differences, restore_rng_state, rng_state
from multibody.training.losses import SupervisedLoss, UnsupervisedLoss


class MultibodyModule(L.LightningModule):
    """Trains ``net`` with the unsupervised strategy of the paper (or supervised, ``ours_sup``).

    The flow memory is created in :meth:`setup` from the training split; the cold-start,
    online-update and consensus callbacks (``multibody.training.callbacks``) act on it.
    """

    def __init__(
        self,
        net: nn.Module,
        loss: UnsupervisedLoss | SupervisedLoss,
        optimizer: Callable[..., torch.optim.Optimizer],
        scheduler: Callable[..., torch.optim.lr_scheduler.LRScheduler] | None = None,
        flow_threshold: float = 0.01,
        ignore_npoint_thresh: int = 0,
    ) -> None:
        super().__init__()
        self.net = net
        self.loss = loss
        self.optimizer_factory = optimizer
        self.scheduler_factory = scheduler
        self.flow_memory: FlowMemory | None = None
        # set by ConsensusReweighting.setup: maps (points, target, rot, trans) -> beta or None
        self.consensus: Any = None
        # the resolved run config, stored in checkpoints so that a mismatching config is caught
        self.run_config: dict | None = None
        self.metrics = nn.ModuleDict(
            {
                f"{split}_{kind}": metric
                for split in ("val", "test")
                for kind, metric in (
                    ("seg", SegmentationMetrics(ignore_npoint_thresh=ignore_npoint_thresh)),
                    ("flow", SceneFlowMetrics(threshold=flow_threshold)),
                    ("motion", MotionMetrics()),
                )
            }
        )
        self.test_results: dict[str, float] = {}

    @property
    def unsupervised(self) -> bool:
        return isinstance(self.loss, UnsupervisedLoss)

    # ----------------------------------------------------------------- flow memory lifecycle
    def setup(self, stage: str) -> None:
        if stage != "fit" or not self.unsupervised or self.flow_memory is not None:
            return
        dataset = self.trainer.datamodule.dataset("train")
        num_points = dataset[0]["pc1"].shape[0]
        self.flow_memory = FlowMemory(len(dataset), num_points)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["multibody_config"] = self.run_config
        checkpoint["multibody_rng"] = rng_state()

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Refuse a checkpoint of another network or training split; restore the generators."""
        trainer = self._trainer  # None when a checkpoint is loaded outside a Trainer
        path = trainer.ckpt_path if trainer is not None else None
        source = f"checkpoint {path}" if path else "checkpoint"
        saved = checkpoint.get("multibody_config")
        if saved is not None and self.run_config is not None:
            mine, theirs = self.run_config.get("model"), saved.get("model")
            if mine is not None and theirs is not None:
                diff = config_differences(theirs.get("net"), mine.get("net"), "model.net")
                if diff:
                    raise ValueError(
                        f"{source} was trained with a different network config: "
                        + "; ".join(diff)
                    )
        saved_flow = checkpoint.get("state_dict", {}).get("flow_memory.flow")
        if saved_flow is not None:
            if self.flow_memory is None:
                num_pairs, num_points, _ = saved_flow.shape
                self.flow_memory = FlowMemory(num_pairs, num_points)
            elif saved_flow.shape != self.flow_memory.flow.shape:
                raise ValueError(
                    f"{source} holds the flow memory of {saved_flow.shape[0]} pairs x "
                    f"{saved_flow.shape[1]} points, but this run's training split has "
                    f"{self.flow_memory.num_pairs} x {self.flow_memory.num_points}: resume on "
                    "the dataset (and num_points) the checkpoint was trained on"
                )
        if trainer is not None and trainer.state.fn == "fit" and "multibody_rng" in checkpoint:
            restore_rng_state(checkpoint["multibody_rng"])

    # ----------------------------------------------------------------------------- steps
    def forward(self, pc1: torch.Tensor, pc2: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.net(pc1, pc2)

    def training_step(self, batch: dict, batch_idx: int) -> dict[str, Any]:
        out = self.net(batch["pc1"], batch["pc2"])
        extras: dict[str, Any] = {}
        if self.unsupervised:
            if self.flow_memory is None:
                raise RuntimeError("unsupervised training needs the flow memory (setup('fit'))")
            flow = self.flow_memory.read(batch["pair_index"], batch["aug_rot"])
            with torch.no_grad():
                kabsch = weighted_kabsch(
                    batch["pc1"], batch["pc1"] + flow, out["masks1"].detach().transpose(1, 2)
                )
            beta = None
            if self.consensus is not None:
                beta = self.consensus(batch["pc1"], batch["pc1"] + flow, out["rot"], out["trans"])
            terms = self.loss(batch, out, flow, kabsch, beta)
            extras = {"flow": flow, "kabsch": kabsch, "masks1": out["masks1"].detach()}
        else:
            terms = self.loss(batch, out)
        batch_size = batch["pc1"].shape[0]
        self.log_dict(
            {f"train/{k}": v.detach() for k, v in terms.items()},
            prog_bar=False,
            on_step=True,
            on_epoch=True,
            batch_size=batch_size,
        )
        self.log("train/loss_step", terms["loss"].detach(), prog_bar=True, batch_size=batch_size)
        return {"loss": terms["loss"], **extras}

    def _evaluate(self, batch: dict, split: str) -> None:
        out = self.net(batch["pc1"], batch["pc2"])
        self.metrics[f"{split}_seg"].update(
            out["masks1"], batch["segm1"], list(batch["scene"]), frame_index=batch["pair_index"]
        )
        pred_flow = rigid_flow(batch["pc1"], out["masks1"], out["rot"], out["trans"])
        self.metrics[f"{split}_flow"].update(pred_flow, batch["flow"])
        self.metrics[f"{split}_motion"].update(
            out["masks1"], out["rot"], out["trans"], batch["pc1"], batch["flow"], batch["segm1"]
        )

    def _log_epoch(self, split: str) -> dict[str, float]:
        results: dict[str, float] = {}
        for kind in ("seg", "flow", "motion"):
            metric = self.metrics[f"{split}_{kind}"]
            results.update({k: float(v) for k, v in metric.compute().items()})
            metric.reset()
        self.log_dict(
            {f"{split}/{k}": v for k, v in results.items()},
            prog_bar=split == "val",
            sync_dist=False,
        )
        return results

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        self._evaluate(batch, "val")

    def on_validation_epoch_end(self) -> None:
        self._log_epoch("val")

    def test_step(self, batch: dict, batch_idx: int) -> None:
        self._evaluate(batch, "test")

    def on_test_epoch_end(self) -> None:
        self.test_results = self._log_epoch("test")

    # ------------------------------------------------------------------------ optimisers
    def configure_optimizers(self) -> Any:
        optimizer = self.optimizer_factory(params=self.parameters())
        if self.scheduler_factory is None:
            return optimizer
        scheduler = self.scheduler_factory(optimizer=optimizer)
        return {
            "optimizer": optimizer,
            "lr_scheduler": {"scheduler": scheduler, "interval": "step"},
        }
