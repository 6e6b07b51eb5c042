"""Instance segmentation metrics following OGC's evaluation protocol exactly.

OGC (Song & Yang, NeurIPS 2022) evaluates in ``metrics/seg_metric.py``; the paper we reproduce
uses the same code. Each piece below names the OGC function it mirrors:

- :func:`frame_predictions` mirrors ``eval_segm`` (called per frame by
  ``accumulate_eval_results``): hard labels = argmax over slots, every non-empty slot is one
  predicted instance whose confidence is the mean soft probability of that slot over its own
  points; a prediction is a true positive when its best IoU with a GT object is >= 0.5.
  GT objects with fewer than ``ignore_npoint_thresh`` points are ignored: they do not count as
  GT, a prediction with more than half of its points on ignored objects is dropped (neither TP
  nor FP), and the points on ignored objects are removed from every other prediction's size.
- :func:`average_precision` mirrors ``calculate_AP``: predictions of the whole dataset pooled,
  ranked by confidence (stable sort: earlier frame, then lower slot id first on ties),
  precision made monotone from the right, then read at the 101 recall thresholds
  ``np.linspace(0, 1, 101)`` with ``searchsorted(side="left")`` (COCO), 0 past the last recall.
- :func:`panoptic_quality_f1` mirrors ``calculate_PQ_F1``.
- :func:`frame_miou_ri` mirrors MultiBodySync's ``ClusteringMetrics`` as adapted by OGC:
  Hungarian matching of GT objects to slots on the IoU of the argmax masks (slots padded to at
  least the number of GT objects, so an unmatched GT object scores 0), mean over GT objects;
  Rand index over all N^2 ordered point pairs (i == j included). With an ignore threshold the
  points of ignored objects leave both the GT and the prediction.
- :class:`SegmentationMetrics` averages mIoU and RI over the frames of a scene, then over
  scenes, as OGC's test scripts do (``per_scan_mbs`` of the ``n_frame`` pairs of one scene,
  then ``AverageMeter`` over scenes).

Deviations, all of which leave OGC's numbers unchanged on well-formed input:

- OGC compresses labels to 0..G-1 jointly over both frames of a pair before
  ``ClusteringMetrics``, which keeps the rows 0..max of each frame, so a label present only in
  the *other* frame and ranked below this frame's largest becomes an empty GT row with IoU 0
  in this frame's mIoU (when the ignore threshold is 0; possible where an object can vanish
  from a frame, as in OGC-DRSV). We compress per frame: a GT object absent from the frame does
  not count. ``ogc_pair_label_compression=True`` (with the partner frame's labels passed to
  ``update``) reproduces OGC's rows (:func:`ogc_absent_rows`).
  Both ``ogc_*`` flags are set for a run by ``metrics.ogc_*`` in ``conf/{train,eval}.yaml``.
- OGC's ``eval_segm`` computes the confidence of the k-th *kept* prediction over the points of
  the k-th *non-empty* slot; the two differ only when an earlier slot was dropped by the
  ignore rule. ``ogc_confidence_indexing=True`` reproduces that indexing bit for bit; the
  default uses each prediction's own points, as the protocol states.
- Confidences are computed in float64 (OGC: float32 means), which can only reorder
  predictions whose confidences agree to ~1e-7.
- A frame whose GT objects are all ignored has no mIoU / RI (OGC would produce NaN); it is
  left out of the averages. Its predictions still count as FP for AP / PQ unless dropped.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

IOU_MATCH_THRESH = 0.5  # the protocol's fixed TP threshold (AP@50, PQ@50, F1@50)
RECALL_THRESHOLDS = np.linspace(0, 1, 101)  # COCO's 101 points, built exactly as OGC does


def check_segmentation_inputs(masks: torch.Tensor, labels: torch.Tensor) -> None:
    """Raise a ``ValueError`` naming the argument when masks (B, N, S) / labels (B, N) mismatch."""
    if masks.ndim != 3:
        raise ValueError(f"masks must have shape (B, N, S), got {tuple(masks.shape)}")
    if labels.shape != masks.shape[:2]:
        raise ValueError(
            f"labels must have shape (B, N) = {tuple(masks.shape[:2])} to match masks, "
            f"got {tuple(labels.shape)}"
        )
    if labels.dtype.is_floating_point or labels.dtype == torch.bool:
        raise ValueError(f"labels must be an integer tensor, got dtype {labels.dtype}")
    if not torch.isfinite(masks).all():
        raise ValueError("masks contain NaN or inf")


def contingency(masks: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-frame contingency table of GT objects vs argmax slots.

    masks: (B, N, S), labels: (B, N) any integers. Returns ``inter`` (B, G, S) int64, the number
    of points of GT object g (labels compressed per frame in ascending order, G = most objects
    in a frame, absent rows all zero) that fall in slot s, and ``hard`` (B, N) the argmax slot.
    """
    b, n, s = masks.shape
    hard = masks.argmax(dim=-1)
    frame = torch.arange(b, device=labels.device).unsqueeze(1).expand(b, n)
    # Unique (frame, label) pairs, sorted: their rank within a frame is the compressed label.
    _, inverse = torch.unique(torch.stack([frame, labels.long()]).reshape(2, -1), dim=1,
                              return_inverse=True)
    inverse = inverse.reshape(b, n)
    first_of_frame = inverse.min(dim=1, keepdim=True).values
    gt = inverse - first_of_frame
    g = int(gt.max()) + 1
    flat = (frame * g + gt) * s + hard
    inter = torch.bincount(flat.reshape(-1), minlength=b * g * s).reshape(b, g, s)
    return inter, hard


def frame_predictions(
    masks: torch.Tensor,
    labels: torch.Tensor,
    ignore_npoint_thresh: int = 0,
    ogc_confidence_indexing: bool = False,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Predicted instances of each frame with their IoU, TP flag and confidence (``eval_segm``).

    masks: (B, N, S) soft, labels: (B, N). Returns, for the B * S (frame, slot) candidates in
    frame-major, slot-ascending order: ``keep`` (B, S) bool (the slot is a counted prediction),
    ``pred_iou`` (B, S) float64 best IoU with a kept GT object, ``matched`` (B, S) bool
    (IoU >= 0.5), ``confidence`` (B, S) float64; and ``n_gt`` (B,) int64 kept GT objects.
    """
    check_segmentation_inputs(masks, labels)
    inter, hard = contingency(masks, labels)
    b, _, s = inter.shape
    inter = inter.double()
    gt_sizes = inter.sum(dim=2)  # (B, G)
    pred_sizes = inter.sum(dim=1)  # (B, S)
    ignored = (gt_sizes > 0) & (gt_sizes < ignore_npoint_thresh)
    kept_gt = (gt_sizes > 0) & ~ignored
    on_ignored = (inter * ignored.unsqueeze(2)).sum(dim=1)  # (B, S)
    nonempty = pred_sizes > 0
    mostly_ignored = on_ignored > 0.5 * pred_sizes
    eff_sizes = pred_sizes - on_ignored
    keep = nonempty & ~mostly_ignored & (eff_sizes > 0)

    union = gt_sizes.unsqueeze(2) + eff_sizes.unsqueeze(1) - inter
    iou = torch.where(kept_gt.unsqueeze(2), inter / union.clamp_min(1e-10), 0.0)
    pred_iou = iou.max(dim=1).values
    matched = pred_iou >= IOU_MATCH_THRESH

    onehot = torch.nn.functional.one_hot(hard, s).double()  # (B, N, S)
    if ogc_confidence_indexing:
        # k-th kept slot's probability, averaged over the points of the k-th non-empty slot.
        rank_nonempty = torch.cumsum(nonempty, dim=1) - 1
        rank_kept = torch.cumsum(keep, dim=1) - 1
        nonempty_slots = torch.nonzero(nonempty)
        lookup = torch.zeros((b, s), dtype=torch.long, device=masks.device)
        lookup[nonempty_slots[:, 0], rank_nonempty[nonempty]] = nonempty_slots[:, 1]
        src_slot = torch.where(keep, lookup.gather(1, rank_kept.clamp_min(0)), 0)
        point_sel = onehot.gather(2, src_slot.unsqueeze(1).expand(-1, hard.shape[1], -1))
    else:
        point_sel = onehot
    prob_sum = (masks.double() * point_sel).sum(dim=1)
    confidence = torch.where(keep, prob_sum / point_sel.sum(dim=1).clamp_min(1), 0.0)
    return keep, pred_iou, matched & keep, confidence, kept_gt.sum(dim=1)


def ogc_absent_rows(labels: torch.Tensor, partner_labels: torch.Tensor) -> torch.Tensor:
    """Empty GT rows OGC's mIoU gives each frame (see the module docstring's deviations).

    labels: (B, N), partner_labels: (B, N') the other frame of each pair. With the labels of
    both frames compressed jointly and the rows 0..max of the frame kept, the empty rows are
    the labels of the partner that the frame lacks and that rank below the frame's largest.
    -> (B,) int64.
    """
    counts = []
    for frame, partner in zip(labels, partner_labels, strict=True):  # two small label sets
        present = torch.unique(frame)
        absent = torch.unique(partner[~torch.isin(partner, present)])
        counts.append(int((absent < present.max()).sum()))
    return torch.tensor(counts, dtype=torch.int64, device=labels.device)


def frame_miou_ri(
    masks: torch.Tensor,
    labels: torch.Tensor,
    ignore_npoint_thresh: int = 0,
    absent_rows: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-frame Hungarian mIoU and ordered-pair Rand index (MultiBodySync ``ClusteringMetrics``).

    masks: (B, N, S), labels: (B, N); ``absent_rows`` (B,): empty GT rows (IoU 0) that count
    in each frame's mean when the ignore threshold is 0 (:func:`ogc_absent_rows`; None: none).
    Returns ``miou`` (B,) and ``ri`` (B,) float64, NaN for a frame whose GT objects are all
    ignored.
    """
    check_segmentation_inputs(masks, labels)
    inter, _ = contingency(masks, labels)
    inter = inter.double()
    gt_sizes = inter.sum(dim=2)
    kept_gt = gt_sizes >= max(ignore_npoint_thresh, 1)
    # Points of ignored objects leave both partitions.
    inter = inter * kept_gt.unsqueeze(2)
    gt_sizes = inter.sum(dim=2)
    pred_sizes = inter.sum(dim=1)
    iou = inter / (gt_sizes.unsqueeze(2) + pred_sizes.unsqueeze(1) - inter + 1e-8)

    n_valid = gt_sizes.sum(dim=1)
    # Agreeing ordered pairs = same in both + different in both, from the contingency table.
    same_both = (inter**2).sum(dim=(1, 2))
    same_gt = (gt_sizes**2).sum(dim=1)
    same_pred = (pred_sizes**2).sum(dim=1)
    agree = n_valid**2 - same_gt - same_pred + 2 * same_both
    ri = torch.where(n_valid > 0, agree / n_valid.clamp_min(1) ** 2, torch.nan)

    # an empty row matches a padding slot at IoU 0, so it only adds to the denominator; with a
    # threshold it is an ignored (too small) object, as in OGC
    empty = [0] * inter.shape[0]
    if absent_rows is not None and ignore_npoint_thresh == 0:
        empty = absent_rows.tolist()
    miou = torch.full((inter.shape[0],), torch.nan, dtype=torch.float64)
    for f in range(inter.shape[0]):  # Hungarian is per frame by nature
        rows = iou[f][kept_gt[f]].cpu().numpy()
        if rows.shape[0]:
            r, c = linear_sum_assignment(rows, maximize=True)
            # unmatched GT (more GT than slots) = 0
            miou[f] = rows[r, c].sum() / (rows.shape[0] + empty[f])
    return miou, ri


def ranking_order(confidence: np.ndarray, frame_key: np.ndarray, slot: np.ndarray) -> np.ndarray:
    """Indices ranking predictions by confidence, ties by (frame, slot) as OGC's stable sort."""
    return np.lexsort((slot, frame_key, -confidence))


def precision_recall(is_tp: np.ndarray, n_gt: int, eps: float = 1e-10) -> tuple[np.ndarray, ...]:
    """Raw precision and recall after each prediction of a ranked list (``calculate_AP``)."""
    tp = np.cumsum(is_tp.astype(np.float64))
    fp = np.cumsum(1.0 - is_tp.astype(np.float64))
    precision = tp / np.maximum(tp + fp, eps)
    recall = tp / max(n_gt, eps)
    return precision, recall


def interpolated_precision(is_tp: np.ndarray, n_gt: int) -> np.ndarray:
    """Precision at the 101 recall thresholds of a ranked list of TP flags (``calculate_AP``)."""
    precision, recall = precision_recall(is_tp, n_gt)
    envelope = np.maximum.accumulate(precision[::-1])[::-1] if len(precision) else precision
    idx = np.searchsorted(recall, RECALL_THRESHOLDS, side="left")
    padded = np.append(envelope, 0.0)  # a threshold beyond the last recall reads 0
    return padded[np.minimum(idx, len(envelope))]


def average_precision(is_tp: np.ndarray, n_gt: int) -> float:
    """COCO 101-point AP of a confidence-ranked list of TP flags (mirrors ``calculate_AP``)."""
    return float(np.mean(interpolated_precision(is_tp, n_gt)))


def panoptic_quality_f1(
    pred_iou: np.ndarray, is_tp: np.ndarray, n_gt: int, eps: float = 1e-10
) -> dict[str, float]:
    """PQ, F1, precision and recall at IoU 0.5 (mirrors ``calculate_PQ_F1``)."""
    tp = float(is_tp.sum())
    fp = len(is_tp) - tp
    fn = n_gt - tp
    pq = float(pred_iou[is_tp].sum()) / max(tp + 0.5 * fp + 0.5 * fn, eps)
    pre = tp / max(tp + fp, eps)
    rec = tp / max(tp + fn, eps)
    f1 = 2 * pre * rec / max(pre + rec, eps)
    return {"PQ": pq, "F1": f1, "Pre": pre, "Rec": rec}


def scene_key(scene_id: str) -> int:
    """A stable non-negative int64 for a scene id string, so it can live in a tensor: 63 bits of
    its BLAKE2b digest (with 32-bit CRC32, two of 1000 scenes would share a key, and so a
    per-scene mIoU average, with probability 1e-4; with 63 bits, 5e-14)."""
    digest = hashlib.blake2b(scene_id.encode("utf-8"), digest_size=8).digest()
    return int.from_bytes(digest, "little") & (2**63 - 1)


def scene_average(values: np.ndarray, scenes: np.ndarray) -> float:
    """Mean over scenes of the per-scene mean of ``values`` (N,); scene -1 = a scene of its own.

    NaN values (frames without a kept GT object) are left out.
    """
    ok = ~np.isnan(values)
    values, scenes = values[ok], scenes[ok]
    if not len(values):
        return float("nan")
    own = scenes < 0
    scenes = np.where(own, -1 - np.arange(len(scenes)), scenes)
    _, group = np.unique(scenes, return_inverse=True)
    sums = np.bincount(group, weights=values)
    counts = np.bincount(group)
    return float(np.mean(sums / counts))


class SegmentationMetrics(Metric):
    """AP, PQ, F1, Pre, Rec (pooled over the dataset), mIoU and RI (per scene) of soft masks.

    ``update(masks (B, N, S), labels (B, N), scene_ids=None, frame_index=None,
    partner_labels=None)``, one frame per batch element (``partner_labels``: the other frame's
    labels, needed by ``ogc_pair_label_compression`` only). ``scene_ids`` (list of B str) groups
    frames for the per-scene average of mIoU and RI; without it every frame is its own scene.
    ``frame_index`` (B,) int, e.g. the batch's ``pair_index``, orders frames when breaking
    confidence ties in the AP ranking (OGC ranks earlier frames first); without it the order of
    ``update`` calls is used, which is the dataset order in one process but not across DDP
    ranks, so pass it under DDP when confidences can tie (hard masks from clustering baselines
    all have confidence 1).

    All states are per-prediction / per-frame tensors concatenated across ranks, so the result
    does not depend on batching or on the number of ranks.
    """

    full_state_update = False
    higher_is_better = True
    is_differentiable = False

    def __init__(self, ignore_npoint_thresh: int = 0, ogc_confidence_indexing: bool = False,
                 ogc_pair_label_compression: bool = False, **kwargs) -> None:
        super().__init__(**kwargs)
        if ignore_npoint_thresh < 0:
            raise ValueError(f"ignore_npoint_thresh must be >= 0, got {ignore_npoint_thresh}")
        self.ignore_npoint_thresh = int(ignore_npoint_thresh)
        self.ogc_confidence_indexing = ogc_confidence_indexing
        self.ogc_pair_label_compression = ogc_pair_label_compression
        for name in ("pred_conf", "pred_iou", "pred_tp", "pred_frame", "pred_slot",
                     "frame_n_gt", "frame_miou", "frame_ri", "frame_scene"):
            self.add_state(name, default=[], dist_reduce_fx="cat")
        self.add_state("frames_seen", default=torch.tensor(0), dist_reduce_fx="sum")

    def update(
        self,
        masks: torch.Tensor,
        labels: torch.Tensor,
        scene_ids: Sequence[str] | None = None,
        frame_index: torch.Tensor | None = None,
        partner_labels: torch.Tensor | None = None,
    ) -> None:
        masks, labels = masks.detach(), labels.detach()
        check_segmentation_inputs(masks, labels)
        absent_rows = None
        if self.ogc_pair_label_compression:
            if partner_labels is None or partner_labels.shape[0] != labels.shape[0]:
                raise ValueError(
                    "ogc_pair_label_compression needs partner_labels (B, N'): the labels of "
                    "the other frame of each pair"
                )
            absent_rows = ogc_absent_rows(labels, partner_labels.detach())
        b, _, s = masks.shape
        if scene_ids is not None and len(scene_ids) != b:
            raise ValueError(
                f"scene_ids must name the {b} frames of the batch, got {len(scene_ids)}"
            )
        if frame_index is None:
            frame_index = self.frames_seen.cpu() + torch.arange(b)
        elif frame_index.shape != (b,):
            raise ValueError(f"frame_index must have shape ({b},), got {tuple(frame_index.shape)}")
        keep, pred_iou, matched, conf, n_gt = frame_predictions(
            masks, labels, self.ignore_npoint_thresh, self.ogc_confidence_indexing
        )
        miou, ri = frame_miou_ri(masks, labels, self.ignore_npoint_thresh, absent_rows)
        frame_of = frame_index.to(self.device).long().unsqueeze(1).expand(b, s)
        slot_of = torch.arange(s, device=self.device).unsqueeze(0).expand(b, s)
        for name, value in (("pred_conf", conf), ("pred_iou", pred_iou), ("pred_tp", matched),
                            ("pred_frame", frame_of), ("pred_slot", slot_of)):
            getattr(self, name).append(value.to(self.device)[keep.to(self.device)])
        scenes = [scene_key(sid) for sid in scene_ids] if scene_ids is not None else [-1] * b
        self.frame_n_gt.append(n_gt.to(self.device))
        self.frame_miou.append(miou.to(self.device))
        self.frame_ri.append(ri.to(self.device))
        self.frame_scene.append(torch.tensor(scenes, dtype=torch.int64, device=self.device))
        self.frames_seen += b

    def update_from_batch(self, masks: torch.Tensor, batch: dict) -> None:
        """:meth:`update` with frame-1 masks (B, N, S) of a DataModule batch: its ``segm1``
        labels, ``scene`` ids, ``pair_index`` and ``segm2`` (docs/contracts.md, "Batches")."""
        self.update(masks, batch["segm1"], list(batch["scene"]), frame_index=batch["pair_index"],
                    partner_labels=batch["segm2"])

    def _state_arrays(self) -> dict[str, np.ndarray]:
        if isinstance(self.frame_n_gt, list) and not self.frame_n_gt:
            raise ValueError("SegmentationMetrics.compute() called before any update()")
        names = ("pred_conf", "pred_iou", "pred_tp", "pred_frame", "pred_slot",
                 "frame_n_gt", "frame_miou", "frame_ri", "frame_scene")
        return {n: dim_zero_cat(getattr(self, n)).cpu().numpy() for n in names}

    def ranked_predictions(self) -> tuple[np.ndarray, np.ndarray]:
        """(confidence, is_tp) of every counted prediction, in AP ranking order (best first)."""
        st = self._state_arrays()
        order = ranking_order(st["pred_conf"], st["pred_frame"], st["pred_slot"])
        return st["pred_conf"][order], st["pred_tp"][order].astype(bool)

    def precision_recall_curve(self) -> tuple[np.ndarray, np.ndarray]:
        """(recall thresholds (101,), interpolated precision (101,)): the curve AP averages."""
        _, is_tp = self.ranked_predictions()
        n_gt = int(self._state_arrays()["frame_n_gt"].sum())
        return RECALL_THRESHOLDS.copy(), interpolated_precision(is_tp, n_gt)

    def compute(self) -> dict[str, float]:
        st = self._state_arrays()
        n_gt = int(st["frame_n_gt"].sum())
        order = ranking_order(st["pred_conf"], st["pred_frame"], st["pred_slot"])
        is_tp = st["pred_tp"][order].astype(bool)
        out = {"AP": average_precision(is_tp, n_gt)}
        out.update(panoptic_quality_f1(st["pred_iou"][order], is_tp, n_gt))
        out["mIoU"] = scene_average(st["frame_miou"], st["frame_scene"])
        out["RI"] = scene_average(st["frame_ri"], st["frame_scene"])
        return out
