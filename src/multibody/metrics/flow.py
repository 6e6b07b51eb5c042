"""Scene flow metrics EPE3D, AccS, AccR, Outlier, mirroring OGC's ``eval_flow``.

Per point: ``err = ||pred - gt||``, ``rel = err / (||gt|| + 1e-10)``;
AccS = mean[err < t or rel < 0.05], AccR = mean[err < 2t or rel < 0.1],
Outlier = mean[err > 6t or rel > 0.1] with t = ``threshold`` (OGC's ``epe_norm_thresh``:
0.01 on SAPIEN / OGC-DR, 0.05 on KITTI-SF, i.e. the classic 5 cm / 10 cm / 30 cm of
FlowNet3D's KITTI protocol rescaled to the dataset).

Deviation: OGC averages per-*batch* means (``AverageMeter``), which depends on the batching; we
average per-*frame* means over frames, equal to OGC's number whenever batches have equal size
and, with equal point counts, to the mean over all points.
"""

from __future__ import annotations

import torch
from torchmetrics import Metric

REL_STRICT, REL_RELAX, REL_OUTLIER = 0.05, 0.1, 0.1  # fixed relative-error cut-offs of the protocol


def check_flow_inputs(pred: torch.Tensor, gt: torch.Tensor) -> None:
    """Raise a ``ValueError`` naming the argument unless pred / gt are matching (B, N, 3)."""
    if gt.ndim != 3 or gt.shape[-1] != 3:
        raise ValueError(f"gt flow must have shape (B, N, 3), got {tuple(gt.shape)}")
    if pred.shape != gt.shape:
        raise ValueError(
            f"pred flow must have the shape of gt {tuple(gt.shape)}, got {tuple(pred.shape)}"
        )


def flow_errors(pred: torch.Tensor, gt: torch.Tensor, threshold: float, eps: float = 1e-10
                ) -> dict[str, torch.Tensor]:
    """Per-frame EPE3D, AccS, AccR and Outlier (B,) of flow pred / gt (B, N, 3)."""
    check_flow_inputs(pred, gt)
    err = torch.linalg.vector_norm(pred - gt, dim=-1)
    rel = err / (torch.linalg.vector_norm(gt, dim=-1) + eps)
    return {
        "EPE3D": err.mean(dim=1),
        "AccS": ((err < threshold) | (rel < REL_STRICT)).double().mean(dim=1),
        "AccR": ((err < 2 * threshold) | (rel < REL_RELAX)).double().mean(dim=1),
        "Outlier": ((err > 6 * threshold) | (rel > REL_OUTLIER)).double().mean(dim=1),
    }


class SceneFlowMetrics(Metric):
    """Mean over frames of EPE3D (scene units) and AccS / AccR / Outlier (fractions).

    ``update(pred (B, N, 3), gt (B, N, 3))``; ``compute() -> {EPE3D, AccS, AccR, Outlier}``.
    """

    full_state_update = False
    is_differentiable = False

    def __init__(self, threshold: float = 0.01, **kwargs) -> None:
        super().__init__(**kwargs)
        if threshold <= 0:
            raise ValueError(f"flow threshold must be > 0, got {threshold}")
        self.threshold = float(threshold)
        for name in ("EPE3D", "AccS", "AccR", "Outlier"):
            self.add_state(name, default=torch.tensor(0.0, dtype=torch.float64),
                           dist_reduce_fx="sum")
        self.add_state("frames", default=torch.tensor(0), dist_reduce_fx="sum")

    def update(self, pred: torch.Tensor, gt: torch.Tensor) -> None:
        errors = flow_errors(pred.detach().double(), gt.detach().double(), self.threshold)
        for name, value in errors.items():
            setattr(self, name, getattr(self, name) + value.sum())
        self.frames += gt.shape[0]

    def compute(self) -> dict[str, float]:
        if int(self.frames) == 0:
            raise ValueError("SceneFlowMetrics.compute() called before any update()")
        return {n: float(getattr(self, n) / self.frames)
                for n in ("EPE3D", "AccS", "AccR", "Outlier")}
