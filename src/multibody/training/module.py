"""The LightningModule: ``MultibodyNet`` plus its training objective and evaluation metrics."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import lightning as L
import torch
from torch import nn

from multibody.data.common import loader_role
from multibody.flow import FlowMemory
from multibody.geometry.kabsch import weighted_kabsch
from multibody.geometry.rotations import invert_rigid, rigid_flow
from multibody.metrics import MotionMetrics, SceneFlowMetrics, SegmentationMetrics
from multibody.models.ensemble import ensemble_rotations, rotation_ensemble_masks
from multibody.motion import PartMotionEstimator
from multibody.training.checkpoint_io import config_differences, restore_rng_state, rng_state
from multibody.training.losses import SupervisedLoss, UnsupervisedLoss


def reverse_pair_index(pairs: Sequence[Any]) -> torch.Tensor:
    """For pair keys with ``scene, k, l`` (``multibody.data.common.PairKey``): the position of
    each pair's reverse (scene, l, k) in the list, or -1. -> (len(pairs),) long"""
    position = {(p.scene, p.k, p.l): i for i, p in enumerate(pairs)}
    return torch.tensor([position.get((p.scene, p.l, p.k), -1) for p in pairs], dtype=torch.long)


#: metric groups of each evaluated split, and the prefix of their keys: validation scores the
#: segmentation and the motion head only (no cold-start flow to read or fit per epoch); test
#: also the motion estimator's refined motions (no prefix) and the cold-start flow they start
#: from
METRIC_GROUPS = {
    "val": {"seg": "", "head_flow": "head_", "head_motion": "head_"},
    "test": {"seg": "", "flow": "", "motion": "", "cold_flow": "cold_",
             "head_flow": "head_", "head_motion": "head_"},
}


class MultibodyModule(L.LightningModule):
    """Trains ``net`` with the unsupervised strategy of the paper (or supervised, ``ours_sup``).

    The flow memory is created in :meth:`setup` from the training split; the cold-start,
    online-update and consensus callbacks (``multibody.training.callbacks``) act on it.

    At test, ``motion_estimator`` (conf/motion) turns the predicted masks and the cold-start
    flow of each motion pair (``cold_flow``, the run's flow source) into per-part motions and
    a refined flow: those are the test's ``EPE3D``, ``RotErr`` ...; the cold-start flow's own
    scores are ``cold_*`` and the motion head's ``head_*``. Without an estimator the head's
    motions are the test's motions too.
    """

    def __init__(
        self,
        net: nn.Module,
        loss: UnsupervisedLoss | SupervisedLoss,
        optimizer: Callable[..., torch.optim.Optimizer],
        scheduler: Callable[..., torch.optim.lr_scheduler.LRScheduler] | None = None,
        flow_threshold: float = 0.01,
        ignore_npoint_thresh: int = 0,
        seg_metric_options: Mapping[str, Any] | None = None,
        mask_postprocess: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
        eval_rotations: int = 1,
        eval_rotation_seed: int = 0,
        motion_estimator: PartMotionEstimator | None = None,
        cold_flow: Callable[[dict, Any], torch.Tensor] | None = None,
    ) -> None:
        super().__init__()
        if motion_estimator is not None and cold_flow is None:
            raise ValueError("MultibodyModule: a motion_estimator refines a cold-start flow, so "
                             "it needs cold_flow (a flow source, conf/flow_source)")
        self.motion_estimator = motion_estimator
        self.cold_flow = cold_flow
        self.net = net
        self.loss = loss
        self.optimizer_factory = optimizer
        self.scheduler_factory = scheduler
        # (points (B, N, 3), masks (B, N, S)) -> masks (B, N, S') that the segmentation
        # metrics score, e.g. multibody.geometry.split_disconnected_slots; motion and flow
        # keep the network's S slots, which the motion head's (R, t) belong to
        self.mask_postprocess = mask_postprocess
        # the segmentation that validation and test score: the masks averaged over the unrotated
        # pass and eval_rotations - 1 rotated copies of each pair (multibody.models.ensemble)
        self.register_buffer(
            "rotation_ensemble", ensemble_rotations(eval_rotations, eval_rotation_seed),
            persistent=False,
        )
        self.flow_memory: FlowMemory | None = None
        # set by ConsensusReweighting.setup: maps (points, target, rot, trans) -> beta or None
        self.consensus: Any = None
        # the resolved run config, stored in checkpoints so that a mismatching config is caught
        self.run_config: dict | None = None
        def metric(kind: str) -> nn.Module:
            if kind == "seg":
                return SegmentationMetrics(ignore_npoint_thresh=ignore_npoint_thresh,
                                           **(seg_metric_options or {}))
            if kind.endswith("flow"):
                return SceneFlowMetrics(threshold=flow_threshold)
            return MotionMetrics()

        self.metrics = nn.ModuleDict({f"{split}_{kind}": metric(kind)
                                      for split, kinds in METRIC_GROUPS.items() for kind in kinds})
        self.test_results: dict[str, float] = {}
        # index of the reverse pair (l, k) of every training pair (k, l), -1 if absent
        self.reverse_pairs: torch.Tensor | None = None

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
                    "the dataset, num_points and training pairs (dataset.datamodule."
                    "train_view_pairs) the checkpoint was trained on"
                )
        if trainer is not None and trainer.state.fn == "fit" and "multibody_rng" in checkpoint:
            restore_rng_state(checkpoint["multibody_rng"])

    # ----------------------------------------------------------------------------- steps
    def forward(self, pc1: torch.Tensor, pc2: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.net(pc1, pc2)

    def training_step(self, batch: dict, batch_idx: int) -> dict[str, Any]:
        extras: dict[str, Any] = {}
        if self.unsupervised:
            if self.flow_memory is None:
                raise RuntimeError("unsupervised training needs the flow memory (setup('fit'))")
            flow = self.flow_memory.read(batch["pair_index"], batch["aug_rot"])
            out = self.net(batch["pc1"], batch["pc2"], flow)
            frame1 = self._frame_signal(batch["pc1"], flow, out["masks1"], out["rot"], out["trans"])
            terms = self.loss(batch, out, *frame1, frame2=self._reverse_frame(batch, out),
                              samples=self._samples_seen(batch))  # fmt: skip
            extras = {"flow": flow, "kabsch": frame1[1], "masks1": out["masks1"].detach()}
        else:
            out = self.net(batch["pc1"], batch["pc2"], batch["flow"])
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

    def _samples_seen(self, batch: dict) -> int:
        """Training samples seen by all processes before this step, for the loss schedules
        (steps x the configured batch size, so a short last batch does not lower it)."""
        per_step = getattr(self.trainer.datamodule, "batch_size", batch["pc1"].shape[0])
        return self.global_step * per_step * self.trainer.world_size

    def _frame_signal(
        self,
        points: torch.Tensor,
        flow: torch.Tensor,
        masks: torch.Tensor,
        rot: torch.Tensor,
        trans: torch.Tensor,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor], torch.Tensor | None]:
        """(flow, Kabsch motions of the masks, consensus beta or None) of one frame: points,
        flow (B, N, 3), masks (B, N, S), the motion head's rot, trans of this frame."""
        target = points + flow
        with torch.no_grad():
            kabsch = weighted_kabsch(points, target, masks.detach().transpose(1, 2))
        beta = None if self.consensus is None else self.consensus(points, target, rot, trans)
        return flow, kabsch, beta

    def _reverse_frame(self, batch: dict, out: dict[str, torch.Tensor]) -> dict[str, Any] | None:
        """The dynamic-loss inputs of frame 2 (OGC's second term), from the memory's flow of the
        reverse pair (l, k), for the rows of the batch whose reverse pair is in the training
        split; None if none is. The motion head's inverse motion gives frame 2's consensus."""
        if self.reverse_pairs is None:
            dataset = self.trainer.datamodule.dataset("train")
            self.reverse_pairs = reverse_pair_index(getattr(dataset, "pairs", []))
        reverse = self.reverse_pairs.to(batch["pair_index"].device)[batch["pair_index"]]
        rows = torch.nonzero(reverse >= 0).flatten()
        if rows.numel() == 0:
            return None
        pc2 = batch["pc2"][rows]
        flow = self.flow_memory.read(reverse[rows], batch["aug_rot"][rows])
        # the head moves frame 1's slot s onto frame 2's slot slots2[s]: frame 2's slot k moves
        # back with the inverse motion of the frame-1 slot matched to it
        frame1_slot = out["slots2"][rows].argsort(dim=-1)
        rot, trans = invert_rigid(out["rot"][rows], out["trans"][rows])
        rot = rot.gather(1, frame1_slot[..., None, None].expand(-1, -1, 3, 3))
        trans = trans.gather(1, frame1_slot[..., None].expand(-1, -1, 3))
        flow, kabsch, beta = self._frame_signal(pc2, flow, out["masks2"][rows], rot, trans)
        return {"rows": rows, "flow": flow, "kabsch": kabsch, "beta": beta}

    def _evaluate(self, batch: dict, split: str, seg: bool = True, motion: bool = True,
                  dataset: str | None = None) -> None:
        """Update ``split``'s metrics on a batch of ``dataset`` (default: ``split``)."""
        cold = None
        if motion and f"{split}_flow" in self.metrics and self.cold_flow is not None:
            cold = self.cold_flow(batch, self.trainer.datamodule.dataset(dataset or split))
        out = self.net(batch["pc1"], batch["pc2"], cold)
        if seg:
            masks = out["masks1"]
            if len(self.rotation_ensemble):
                masks, _ = rotation_ensemble_masks(self.net, batch["pc1"], batch["pc2"], masks,
                                                   out["masks2"], self.rotation_ensemble)
            if self.mask_postprocess is not None:
                masks = self.mask_postprocess(batch["pc1"], masks)
            self.metrics[f"{split}_seg"].update_from_batch(masks, batch)
        if not motion:
            return
        pc1, gt_flow, masks1 = batch["pc1"], batch["flow"], out["masks1"]
        head = {"rot": out["rot"], "trans": out["trans"],
                "flow": rigid_flow(pc1, masks1, out["rot"], out["trans"])}
        motions = {"head_": head}
        if f"{split}_flow" in self.metrics:
            motions[""] = head
            if cold is not None:
                self.metrics[f"{split}_cold_flow"].update(cold, gt_flow)
                if self.motion_estimator is not None:
                    motions[""] = self.motion_estimator(pc1, batch["pc2"], cold, masks1,
                                                        out["masks2"])
        for prefix, result in motions.items():
            self.metrics[f"{split}_{prefix}flow"].update(result["flow"], gt_flow)
            self.metrics[f"{split}_{prefix}motion"].update(
                masks1, result["rot"], result["trans"], pc1, gt_flow, batch["segm1"])

    def _log_epoch(self, split: str) -> dict[str, float]:
        results: dict[str, float] = {}
        for kind, prefix in METRIC_GROUPS[split].items():
            metric = self.metrics[f"{split}_{kind}"]
            if kind == "cold_flow" and int(metric.frames) == 0:
                continue  # no cold-start flow source
            results.update({prefix + k: float(v) for k, v in metric.compute().items()})
            metric.reset()
        self.log_dict(
            {f"{split}/{k}": v for k, v in results.items()},
            prog_bar=split == "val",
            sync_dist=False,
            # one set of test metrics over both loaders when test_motion_pairs is set
            add_dataloader_idx=False,
        )
        return results

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        self._evaluate(batch, "val")

    def on_validation_epoch_end(self) -> None:
        self._log_epoch("val")

    def test_step(self, batch: dict, batch_idx: int, dataloader_idx: int = 0) -> None:
        role = loader_role(self._trainer, dataloader_idx)
        self._evaluate(batch, "test", seg=role.segmentation, motion=role.motion,
                       dataset=role.dataset)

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
