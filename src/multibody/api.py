"""Python inference API: ``multibody.load(PATH).segment(pc1, pc2)`` on numpy arrays.

>>> import multibody
>>> seg = multibody.load("model.pt")          # export file, train.py checkpoint or run dir
>>> out = seg.segment(pc1, pc2)               # (N, 3) or (B, N, 3) numpy arrays
>>> out["labels1"], out["rot"], out["trans"]  # hard part labels of frame 1, part motions
>>> out["flow"]                               # the refined scene flow of pc1
>>> out["part_labels1"]                       # the same after the run's post-process, if any
>>> seg.segment(pc1, pc2, flow=my_flow)       # refine a cold-start flow of your own
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from multibody.export import build, load_inference
from multibody.flow import NeuralPriorFlow
from multibody.geometry.rotations import rigid_flow
from multibody.geometry.sampling import gather_points
from multibody.models.ensemble import ensemble_rotations, rotation_ensemble_masks
from multibody.models.postprocess import source_slots
from multibody.motion import PartMotionEstimator
from multibody.resampling import Normalisation, carry_back, nearest_sample, sample_indices

#: the network normalises features over each cloud, which needs two points at least
MIN_POINTS = 2
#: the model shipped with the package, ``load("pretrained")``: trained on generated articulated
#: depth scans only, by the command in docs/pretrained.md
PRETRAINED = Path(__file__).parent / "pretrained" / "articulated_scans.pt"


def model_path(path: str | Path) -> Path:
    """``path``, or the shipped model's file for ``"pretrained"``."""
    if str(path) != "pretrained":
        return Path(path)
    if not PRETRAINED.is_file():
        raise FileNotFoundError(f"the pretrained model is not installed at {PRETRAINED}")
    return PRETRAINED


def check_cloud_pair(pc1: Any, pc2: Any) -> tuple[np.ndarray, np.ndarray, bool]:
    """Validate two point clouds (N, 3) and (M, 3), or (B, N, 3) and (B, M, 3), with at least
    ``MIN_POINTS`` points each; the frames may hold different numbers of points (scans do).

    Returns them as float32 (B, N, 3), (B, M, 3) arrays and whether a batch axis was added.
    """
    arrays = []
    for name, value in (("pc1", pc1), ("pc2", pc2)):
        array = np.asarray(value)
        if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
            raise ValueError(f"{name} must be a numeric array, got dtype {array.dtype}")
        if array.ndim not in (2, 3) or array.shape[-1] != 3 or array.shape[-2] < MIN_POINTS:
            raise ValueError(
                f"{name} must have shape (N, 3) or (B, N, 3) with N >= {MIN_POINTS} points, "
                f"got {array.shape}"
            )
        finite = np.isfinite(array).all(axis=-1)
        if not finite.all():
            first = tuple(int(i) for i in np.argwhere(~finite)[0])
            raise ValueError(
                f"{name} has {int((~finite).sum())} point(s) with NaN or inf coordinates "
                f"(first at index {first})"
            )
        arrays.append(array.astype(np.float32, copy=False))
    if arrays[0].ndim != arrays[1].ndim or arrays[0].shape[:-2] != arrays[1].shape[:-2]:
        raise ValueError(
            f"pc1 and pc2 must both be unbatched (N, 3) or batches (B, N, 3) of one size B, "
            f"got {arrays[0].shape} and {arrays[1].shape}"
        )
    unbatched = arrays[0].ndim == 2
    if unbatched:
        arrays = [a[None] for a in arrays]
    return arrays[0], arrays[1], unbatched


def slot_motions(
    rot: torch.Tensor, trans: torch.Tensor, slots: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each column's motion, that of its slot; the identity where the slot is -1.

    rot: (B, S, 3, 3), trans: (B, S, 3), slots: (B, S') long -> (B, S', 3, 3), (B, S', 3).
    """
    index = slots.clamp_min(0)
    part_rot = rot.gather(1, index[..., None, None].expand(-1, -1, 3, 3))
    part_trans = trans.gather(1, index[..., None].expand(-1, -1, 3))
    none = (slots < 0)[..., None]
    eye = torch.eye(3, dtype=rot.dtype, device=rot.device)
    return (torch.where(none[..., None], eye, part_rot),
            torch.where(none, torch.zeros_like(part_trans), part_trans))


def check_flow(flow: Any, pc1: np.ndarray) -> np.ndarray:
    """Validate a user's cold-start flow of pc1 (B, N, 3): (N, 3) or (B, N, 3), finite ->
    float32 (B, N, 3)."""
    array = np.asarray(flow, dtype=np.float32)
    if array.ndim == 2:
        array = array[None]
    if array.shape != pc1.shape:
        raise ValueError(f"flow must have the shape of pc1, (N, 3) or (B, N, 3) = "
                         f"{pc1.shape}, got {np.shape(flow)}")
    bad = int((~np.isfinite(array)).any(-1).sum())
    if bad:
        raise ValueError(f"flow has {bad} NaN or inf vector(s)")
    return array


class Segmenter:
    """A trained network wrapped for numpy inference (eval mode, no gradients).

    ``scale`` is the ``dataset.scale`` of the training run. The network sees at most
    ``num_points`` points per frame (default ``scale["num_points"]``, the count it was trained
    with; None: every point): a larger cloud is reduced by farthest point sampling and every
    per-point output goes back to all input points by nearest neighbour
    (:mod:`multibody.resampling`), so the cost of a large pair is that of the sample plus
    linear terms. ``normalise`` scales each pair so that frame 1's RMS radius is the training
    data's ``scale["rms_radius"]`` (default: on when the scale records one) and maps the
    motions back to the input's units. ``rotations`` > 1 averages the
    masks over the unrotated pass and ``rotations - 1`` rotated copies of each pair (drawn once
    with ``rotation_seed``), as ``model.module.eval_rotations`` does in validation and test
    (``multibody.models.ensemble``); the part motions stay those of the unrotated pass.
    ``postprocess`` is a ``(points, masks) -> masks`` clean-up (conf/postprocess, e.g. the
    ``split_disconnected_slots`` of ``experiment=demo``): the segmentation that a run's
    metrics score is the network's masks after it, so :meth:`segment` returns both.
    ``motion`` (conf/motion; None: the motion head's motions) refines the part motions from a
    cold-start flow, the user's or, without one, ``flow_source``'s (default: the built-in
    Neural Scene Flow Prior fit, conf/flow_source/neural_prior.yaml).
    """

    def __init__(
        self,
        net: nn.Module,
        scale: dict[str, Any] | None = None,
        device: str | torch.device = "cpu",
        rotations: int = 1,
        rotation_seed: int = 0,
        postprocess: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
        motion: PartMotionEstimator | None = None,
        flow_source: Callable[[dict[str, Any], Any], torch.Tensor] | None = None,
        num_points: int | None | str = "scale",
        normalise: bool | None = None,
    ) -> None:
        self.device = torch.device(device)
        self.motion = motion
        self.flow_source = flow_source if flow_source is not None else NeuralPriorFlow()
        self.net = net.to(self.device).eval()
        self.scale = dict(scale or {})
        self.num_points = self.scale.get("num_points") if num_points == "scale" else num_points
        if self.num_points is not None and self.num_points < MIN_POINTS:
            raise ValueError(f"num_points must be >= {MIN_POINTS} or None, got {self.num_points}")
        self.normalise = "rms_radius" in self.scale if normalise is None else normalise
        if self.normalise and "rms_radius" not in self.scale:
            raise ValueError("normalise=True needs the training scale's rms_radius, which this "
                             f"model's scale lacks (it has {sorted(self.scale)})")
        self.rotations = ensemble_rotations(rotations, rotation_seed).to(self.device)
        self.postprocess = postprocess

    @torch.no_grad()
    def segment(self, pc1: Any, pc2: Any, flow: Any = None) -> dict[str, np.ndarray]:
        """Segment both frames and estimate each part's motion from frame 1 to frame 2.

        pc1 (N, 3), pc2 (M, 3), or batches (B, N, 3), (B, M, 3) (not in correspondence);
        ``flow``: an optional cold-start scene flow of pc1 of its shape (without one,
        ``flow_source``'s). Returns numpy arrays, without the batch axis for unbatched input,
        in the input's units and for every input point:
        ``masks1, masks2`` (B, N, S), (B, M, S) soft masks; ``labels1, labels2`` int64 argmax
        parts (the network gives a part the same slot in both frames); ``rot`` (B, S, 3, 3)
        and ``trans`` (B, S, 3), the motion ``p' = R p + t`` of each slot of frame 1 (from
        the ``motion`` estimator over the masks and the cold-start flow); ``flow`` (B, N, 3)
        the refined scene flow of pc1 they imply; ``cold_flow`` the flow they started from;
        ``head_rot``, ``head_trans``, ``head_flow`` the motion head's own. Without a
        ``motion`` estimator the motions are the head's, and only a flow you pass is used
        (to match the two frames' slots for the head). The cold-start flow also matches them
        with an estimator, as at test time. ``sample1``, ``sample2`` (B, K) are the input
        indices of the points the network saw (K = min(N, M, ``num_points``); all points,
        in order, when there are no more), ``scale_factor`` (B,) the input units per model
        unit (1 without ``normalise``). A point that was not sampled takes the masks, labels
        and fitted motion of its nearest sampled point (and the cold-start flow is carried
        likewise unless it was given): the outputs on the sampled points are those of a call
        on ``pc1[sample1]``, ``pc2[sample2]`` alone.

        With a ``postprocess``, also ``part_masks1, part_masks2`` (B, N, S') the masks after
        it (S' >= S: the slots, then appended pieces, zero where a cloud has fewer),
        ``part_labels1, part_labels2`` their argmax, ``part_slots1, part_slots2``
        (B, S') the slot each column comes from (an appended column without points: -1), and
        ``part_rot1, part_trans1`` (B, S', 3, 3), (B, S', 3) (and ``*2``) that slot's motion
        (identity for -1). The pieces of the two frames are cut separately, so an appended
        column of frame 1 is not that of frame 2 (its slot is).
        """
        a, b, unbatched = check_cloud_pair(pc1, pc2)
        full1 = torch.from_numpy(a).to(self.device)
        full2 = torch.from_numpy(b).to(self.device)
        user_flow = None
        if flow is not None:
            user_flow = torch.from_numpy(check_flow(flow, a)).to(self.device)
        count = min(full1.shape[1], full2.shape[1], self.num_points or full1.shape[1])
        sample1, sample2 = sample_indices(full1, count), sample_indices(full2, count)
        s1, s2 = gather_points(full1, sample1), gather_points(full2, sample2)
        norm = (Normalisation.fit(s1, s2, float(self.scale["rms_radius"])) if self.normalise
                else Normalisation.identity(s1))
        p1, p2 = norm.points_to_model(s1), norm.points_to_model(s2)
        cold = None
        if user_flow is not None:
            cold = norm.vectors_to_model(gather_points(user_flow, sample1))
        elif self.motion is not None:
            cold = self.cold_start_flow(p1, p2)
        # the cold-start flow matches the two frames' slots for the motion head, as at test time
        out = self.net(p1, p2, cold)
        masks1, masks2 = out["masks1"], out["masks2"]
        if len(self.rotations):
            masks1, masks2 = rotation_ensemble_masks(self.net, p1, p2, masks1, masks2,
                                                     self.rotations)
        near1, near2 = nearest_sample(full1, s1), nearest_sample(full2, s2)
        full_masks1, full_masks2 = carry_back(masks1, near1), carry_back(masks2, near2)
        head_rot, head_trans = norm.motion_to_input(out["rot"], out["trans"])
        head_flow = rigid_flow(full1, full_masks1, head_rot, head_trans)
        result = {
            "masks1": full_masks1,
            "masks2": full_masks2,
            "labels1": full_masks1.argmax(-1),
            "labels2": full_masks2.argmax(-1),
            "head_rot": head_rot,
            "head_trans": head_trans,
            "head_flow": head_flow,
            "sample1": sample1,
            "sample2": sample2,
            "scale_factor": norm.factor.view(-1),
        }
        full_cold = None
        if cold is not None:
            full_cold = (user_flow if user_flow is not None
                         else carry_back(norm.vectors_to_input(cold), near1))
            result["cold_flow"] = full_cold
        rot, trans, refined = head_rot, head_trans, head_flow
        if self.motion is not None:
            estimate = self.motion(p1, p2, cold, masks1, masks2)
            rot, trans = norm.motion_to_input(estimate["rot"], estimate["trans"])
            moved = rigid_flow(full1, carry_back(estimate["fit_masks"], near1), rot, trans)
            keep = carry_back(estimate["keep"], near1)[..., None]
            refined = torch.where(keep, moved, full_cold)
        result.update(rot=rot, trans=trans, flow=refined)
        if self.postprocess is not None:
            frames = (("1", p1, masks1, near1), ("2", p2, masks2, near2))
            for frame, points, masks, near in frames:
                parts = self.postprocess(points, masks)
                full_parts = carry_back(parts, near)
                result[f"part_masks{frame}"] = full_parts
                result[f"part_labels{frame}"] = full_parts.argmax(-1)
                slots = source_slots(masks, parts)
                result[f"part_slots{frame}"] = slots
                result[f"part_rot{frame}"], result[f"part_trans{frame}"] = slot_motions(
                    rot, trans, slots)
        return {k: (v[0] if unbatched else v).cpu().numpy() for k, v in result.items()}

    def cold_start_flow(self, pc1: torch.Tensor, pc2: torch.Tensor) -> torch.Tensor:
        """``flow_source``'s flow of pc1 towards pc2 (B, N, 3); every pair is seeded alike, so
        a pair's flow does not depend on the batch it is in."""
        batch = {"pc1": pc1, "pc2": pc2,
                 "pair_index": torch.zeros(len(pc1), dtype=torch.long),
                 "aug_rot": torch.eye(3, device=pc1.device).expand(len(pc1), 3, 3)}
        return self.flow_source(batch, None)


def load(
    path: str | Path,
    device: str | torch.device = "cpu",
    which: str = "best",
    rotations: int = 1,
    rotation_seed: int = 0,
    apply_postprocess: bool = True,
    normalise: bool | None = None,
) -> Segmenter:
    """A :class:`Segmenter` from an export file (``.pt``), a train.py checkpoint, a run dir
    or ``"pretrained"`` (the model shipped with the package, :data:`PRETRAINED`).

    ``which`` picks the ``best``, ``last`` or ``tested`` checkpoint of a run directory
    (:func:`multibody.export.resolve_checkpoint`); ``rotations`` and ``rotation_seed`` set the
    Segmenter's rotation ensemble; ``apply_postprocess`` gives it the run's post-process (its
    ``postprocess`` config, if it has one), so that ``part_labels1`` are the parts its metrics
    scored. The motion estimator is the run's (conf/motion). ``normalise``: the Segmenter's
    scale normalisation (None: on when the training scale records ``rms_radius``).
    """
    loaded = load_inference(model_path(path), which)
    postprocess = (build(loaded.postprocess)
                   if apply_postprocess and loaded.postprocess else None)
    motion = build(loaded.motion) if loaded.motion else None
    return Segmenter(loaded.net, loaded.scale, device, rotations, rotation_seed, postprocess,
                     motion, normalise=normalise)
