"""``PartMotionEstimator``: per-part rigid motions and the refined flow of a segmented pair.

What test time, the Python API and the motion benchmark run on a pair, its two frames'
masks and a cold-start flow (conf/motion). Three steps:

1. every slot's motion by a robust weighted Kabsch of the flow over frame 1's masks
   (:func:`multibody.motion.fitting.robust_kabsch`);
2. with ``reassign``, every point moved by the slot motion that best explains its flow (or
   its neighbourhood's), or left with its cold-start flow where none does
   (:func:`multibody.motion.assignment.assign_motions`), and the motions refitted to the
   points they now move: the predicted masks' errors then cost the flow little;
3. ICP (``method``): ``icp`` refines every slot's motion against frame 2's points, each moved
   point corresponding softly to the frame-2 points near it; ``oa_icp`` is OGC's
   object-aware ICP, which allows only frame-2 points of the same part, after matching frame
   2's slots to frame 1's through the flow-carried masks (:mod:`multibody.motion.matching`,
   :func:`multibody.motion.icp.object_aware_icp`); ``kabsch`` stops after step 2.

ICP starts from the cold-start flow, or with ``reassign`` from the flow of step 2. The
returned flow is ``sum_s m_is (R_s p_i + t_s) - p_i`` over the masks of the fit (those of
step 2 with ``reassign``), and the cold-start flow where step 2 kept it.
"""

from __future__ import annotations

import torch

from multibody.geometry.rotations import rigid_flow
from multibody.motion.assignment import assign_motions
from multibody.motion.fitting import robust_kabsch
from multibody.motion.icp import object_aware_icp
from multibody.motion.matching import align_slots

METHODS = ("kabsch", "icp", "oa_icp")


class PartMotionEstimator:
    """Rigid motion of every slot from frame 1 to frame 2 (module docstring).

    Args:
        method: ``kabsch``, ``icp`` or ``oa_icp`` (step 3).
        reassign: move each point with the slot motion that explains its neighbourhood.
        neighbours: the neighbourhood of ``reassign`` (points, itself included).
        fallback_residual: scene units; a point whose best slot motion misses its
            neighbourhood's flow by more keeps its cold-start flow.
        icp_iters: ICP rounds (OGC: 20 in its first round of training, then 10, 5, 3).
        temperature: of the soft correspondences (OGC: 0.01 scene units).
        robust_iters: reweighting rounds of the robust Kabsch (0: plain weighted Kabsch).
        robust_scale: residual (scene units) at which a point's Kabsch weight halves.
    Call: pc1 (B, N, 3), pc2 (B, M, 3), flow (B, N, 3) of pc1, masks1 (B, N, S),
    masks2 (B, M, S) -> dict(rot (B, S, 3, 3), trans (B, S, 3), flow (B, N, 3),
    fit_masks (B, N, S), keep (B, N) bool); the slots are frame 1's. ``flow`` is
    ``rigid_flow(pc1, fit_masks, rot, trans)`` where ``keep`` and the cold-start flow elsewhere,
    so that other points (a denser cloud of the same surface) can be moved alike.
    """

    def __init__(
        self,
        method: str = "icp",
        reassign: bool = True,
        neighbours: int = 8,
        fallback_residual: float = 0.1,
        icp_iters: int = 20,
        temperature: float = 0.01,
        robust_iters: int = 5,
        robust_scale: float = 0.02,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"motion estimator: method must be one of {METHODS}, got {method!r}")
        if icp_iters < 1 or robust_iters < 0 or neighbours < 1:
            raise ValueError(f"motion estimator: need icp_iters >= 1, robust_iters >= 0 and "
                             f"neighbours >= 1, got {icp_iters}, {robust_iters}, {neighbours}")
        if not (temperature > 0 and robust_scale > 0 and fallback_residual > 0):
            raise ValueError(f"motion estimator: temperature, robust_scale and fallback_residual "
                             f"must be > 0, got {temperature}, {robust_scale}, {fallback_residual}")
        self.method, self.reassign = method, reassign
        self.neighbours, self.fallback_residual = neighbours, fallback_residual
        self.icp_iters, self.temperature = icp_iters, temperature
        self.robust_iters, self.robust_scale = robust_iters, robust_scale

    @torch.no_grad()
    def __call__(
        self,
        pc1: torch.Tensor,
        pc2: torch.Tensor,
        flow: torch.Tensor,
        masks1: torch.Tensor,
        masks2: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        if flow.shape != pc1.shape or masks1.shape[:2] != pc1.shape[:2]:
            raise ValueError(f"motion estimator: flow and masks1 must match pc1 {tuple(pc1.shape)},"
                             f" got {tuple(flow.shape)} and {tuple(masks1.shape)}")
        if masks2.shape[:2] != pc2.shape[:2] or masks2.shape[-1] != masks1.shape[-1]:
            raise ValueError(f"motion estimator: masks2 must be ({pc2.shape[0]}, {pc2.shape[1]}, "
                             f"{masks1.shape[-1]}), got {tuple(masks2.shape)}")
        dtype = pc1.dtype
        pc1, pc2, flow = pc1.double(), pc2.double(), flow.double()
        masks1, masks2 = masks1.double(), masks2.double()
        rot, trans = robust_kabsch(pc1, pc1 + flow, masks1, self.robust_iters, self.robust_scale)
        start, fit_masks = flow, masks1
        keep = torch.ones(pc1.shape[:2], dtype=torch.bool, device=pc1.device)
        if self.reassign:
            fit_masks, keep = assign_motions(pc1, flow, rot, trans, self.neighbours,
                                             self.fallback_residual)
            fit_masks = fit_masks * keep[..., None]
            # refitted to the points each motion now moves: the first fit was its slot's
            rot, trans = robust_kabsch(pc1, pc1 + flow, fit_masks, self.robust_iters,
                                       self.robust_scale)
        refined = rigid_flow(pc1, fit_masks, rot, trans)
        if self.reassign:
            start = torch.where(keep[..., None], refined, flow)
        if self.method != "kabsch":
            if self.method == "oa_icp":
                masks2 = align_slots(pc1, pc2, fit_masks, masks2, start)
            else:  # every frame-2 point may correspond to every moved point
                masks2 = torch.ones_like(masks2)
            refined, rot, trans = object_aware_icp(pc1, pc2, start, fit_masks, masks2,
                                                   self.icp_iters, self.temperature)
        refined = torch.where(keep[..., None], refined, flow)
        return {"rot": rot.to(dtype), "trans": trans.to(dtype), "flow": refined.to(dtype),
                "fit_masks": fit_masks.to(dtype), "keep": keep}
