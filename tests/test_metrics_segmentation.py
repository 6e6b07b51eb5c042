"""SegmentationMetrics: hand-computed cases, a slow loop reference of OGC's protocol, batching."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.optimize import linear_sum_assignment

from multibody.metrics import SegmentationMetrics
from multibody.metrics.segmentation import (
    RECALL_THRESHOLDS,
    average_precision,
    frame_miou_ri,
    frame_predictions,
    interpolated_precision,
    ogc_absent_rows,
)


def onehot_masks(hard: list[int] | np.ndarray, s: int, conf: float = 1.0) -> torch.Tensor:
    """(1, N, S) soft masks whose argmax is ``hard`` with probability ``conf``."""
    hard = torch.as_tensor(hard)
    rest = (1 - conf) / (s - 1)
    m = torch.full((len(hard), s), rest, dtype=torch.float64)
    m[torch.arange(len(hard)), hard] = conf
    return m.unsqueeze(0)


def run(masks, labels, thresh=0, scenes=None):
    metric = SegmentationMetrics(ignore_npoint_thresh=thresh)
    metric.update(masks, torch.as_tensor(labels).reshape(masks.shape[:2]), scenes)
    return metric.compute()


# ---------------------------------------------------------------- slow reference (loops)
def ref_eval_frame(labels, mask, thresh, quirk=False):
    """Loop transcription of OGC's per-frame protocol (eval_segm)."""
    hard = mask.argmax(1)
    gts = sorted(set(labels.tolist()))
    preds = sorted(set(hard.tolist()))
    inter = np.array([[np.sum((labels == g) & (hard == p)) for p in preds] for g in gts], float)
    gsz = np.array([np.sum(labels == g) for g in gts], float)
    psz = np.array([np.sum(hard == p) for p in preds], float)
    ign = [i for i in range(len(gts)) if gsz[i] < thresh]
    keep_g = [i for i in range(len(gts)) if i not in ign]
    out = []
    kept_preds = []
    for j in range(len(preds)):
        on_ign = sum(inter[i, j] for i in ign)
        if on_ign / psz[j] > 0.5 or psz[j] - on_ign <= 0:
            continue
        kept_preds.append((j, psz[j] - on_ign))
    for k, (j, eff) in enumerate(kept_preds):
        src = k if quirk else j  # OGC indexes points by the position among the non-empty slots
        pts = hard == preds[src]
        conf = mask[pts, preds[j]].mean()
        ious = [inter[i, j] / (gsz[i] + eff - inter[i, j]) for i in keep_g]
        best = max(ious) if ious else 0.0
        out.append((conf, best, best >= 0.5))
    return out, len(keep_g)


def ref_ap(conf, tp, n_gt):
    order = np.argsort(-np.asarray(conf), kind="mergesort")
    tp = np.asarray(tp, float)[order]
    prec, rec = [], []
    for i in range(len(tp)):
        prec.append(tp[: i + 1].sum() / (i + 1))
        rec.append(tp[: i + 1].sum() / n_gt)
    for i in range(len(prec) - 1, 0, -1):
        prec[i - 1] = max(prec[i - 1], prec[i])
    vals = []
    for r in np.linspace(0, 1, 101):
        idx = [i for i in range(len(rec)) if rec[i] >= r]
        vals.append(prec[idx[0]] if idx else 0.0)
    return float(np.mean(vals))


def ref_miou_ri(labels, mask, thresh, partner=None):
    """OGC's ClusteringMetrics on one frame; with ``partner`` (the other frame's labels) the
    labels are compressed jointly over the pair first, as OGC's loaders do."""
    hard = mask.argmax(1)
    if partner is None:
        _, gt = np.unique(labels, return_inverse=True)
    else:
        _, joint = np.unique(np.concatenate([labels, partner]), return_inverse=True)
        gt = joint[: len(labels)]
    k = max(mask.shape[1], gt.max() + 1)
    g1, p1 = np.eye(k)[gt], np.eye(k)[hard]
    sizes = g1.sum(0)
    nonsmall = sizes >= thresh
    valid = (g1 * nonsmall).sum(1) > 0
    g1[~valid] = 0
    p1[~valid] = 0
    inter = g1.T @ p1
    iou = inter / (g1.sum(0)[:, None] + p1.sum(0)[None] - inter + 1e-8)
    rows = iou[: gt.max() + 1][nonsmall[: gt.max() + 1]]
    r, c = linear_sum_assignment(rows, maximize=True)
    miou = rows[r, c].mean()
    same_g, same_p = g1 @ g1.T, p1 @ p1.T
    pair_valid = np.outer(valid, valid)
    ri = ((same_g == same_p) * pair_valid).sum() / pair_valid.sum()
    return miou, ri


def random_frames(rng, b, n, s, n_obj):
    labels = rng.integers(1, n_obj + 1, size=(b, n))
    logits = rng.normal(size=(b, n, s)) + 3.0 * np.eye(s)[np.minimum(labels - 1, s - 1)]
    masks = torch.softmax(torch.as_tensor(logits), -1)
    return masks, torch.as_tensor(labels)


# ---------------------------------------------------------------- hand-computed cases
def test_perfect_prediction_is_one():
    labels = [1, 1, 1, 2, 2, 3, 3, 3]
    out = run(onehot_masks([0, 0, 0, 2, 2, 1, 1, 1], 4, conf=0.9), labels)
    assert out == pytest.approx(dict.fromkeys(["AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI"], 1.0))


def test_merged_parts():
    # GT: A = 4 pts, B = 4 pts; prediction puts all 8 in one slot: IoU 0.5 with each.
    labels = [1] * 4 + [2] * 4
    out = run(onehot_masks([0] * 8, 3), labels)
    # One prediction, best IoU 0.5 >= 0.5 -> 1 TP, 0 FP, 1 FN.
    assert out["Pre"] == pytest.approx(1.0)
    assert out["Rec"] == pytest.approx(0.5)
    assert out["F1"] == pytest.approx(2 / 3)
    assert out["PQ"] == pytest.approx(0.5 / (1 + 0.5))
    # Hungarian: one GT gets IoU 0.5, the other an empty slot -> 0.
    assert out["mIoU"] == pytest.approx(0.25)
    # Pairs: 64 ordered; disagree on the 2 * 4 * 4 cross pairs.
    assert out["RI"] == pytest.approx((64 - 32) / 64)
    # AP: recall reaches 0.5 at precision 1 -> thresholds 0..0.5 (51 of 101) read 1.
    assert out["AP"] == pytest.approx(51 / 101)


def test_split_part_and_empty_slot():
    # GT one object of 6 points split 4 / 2 over slots 0 / 1; slots 2, 3 empty.
    labels = [1] * 6
    masks = onehot_masks([0, 0, 0, 0, 1, 1], 4, conf=0.7)
    out = run(masks, labels)
    # Predictions: slot 0 IoU 4/6 (TP), slot 1 IoU 2/6 (FP); empty slots are no predictions.
    assert out["Pre"] == pytest.approx(0.5)
    assert out["Rec"] == pytest.approx(1.0)
    assert out["PQ"] == pytest.approx((4 / 6) / (1 + 0.5))
    assert out["mIoU"] == pytest.approx(4 / 6)
    assert out["RI"] == pytest.approx((16 + 4) / 36)  # GT: all pairs same; agree where pred same
    keep, *_ = frame_predictions(masks, torch.tensor([labels]))
    assert keep.tolist() == [[True, True, False, False]]


def test_tiny_gt_object_is_ignored():
    # GT: big object (6 pts), tiny object (2 pts) below the threshold 3.
    labels = [1] * 6 + [2] * 2
    # slot 0 = 5 big-object points; slot 1 = one big-object point + both tiny points
    # (2/3 of it on the ignored object -> dropped, neither TP nor FP); slot 0 IoU 5/6.
    hard = [0, 0, 0, 0, 0, 1, 1, 1]
    out = run(onehot_masks(hard, 3), labels, thresh=3)
    assert out["Pre"] == pytest.approx(1.0)
    assert out["Rec"] == pytest.approx(1.0)
    assert out["PQ"] == pytest.approx(5 / 6)
    assert out["mIoU"] == pytest.approx(5 / 6)
    # RI over the 6 valid points: slot 0 (5) vs slot 1 (1) -> 2 * 5 disagreeing pairs.
    assert out["RI"] == pytest.approx((36 - 10) / 36)
    # Without the threshold the tiny object counts: a TP (IoU 2/3) and recall 1.
    out0 = run(onehot_masks(hard, 3), labels, thresh=0)
    assert out0["Rec"] == pytest.approx(1.0)
    assert out0["PQ"] == pytest.approx((5 / 6 + 2 / 3) / 2)


def test_prediction_partly_on_ignored_object_keeps_reduced_size():
    # Slot 0: 3 big-object points + 1 tiny point (1/4 ignored -> kept, size 3).
    labels = [1, 1, 1, 1, 1, 1, 2]
    hard = [0, 0, 0, 1, 1, 1, 0]
    keep, iou, tp, _, n_gt = frame_predictions(onehot_masks(hard, 2), torch.tensor([labels]), 2)
    assert keep.tolist() == [[True, True]]
    assert iou[0].tolist() == pytest.approx([3 / 6, 3 / 6])
    assert tp.tolist() == [[True, True]]  # OGC's max-IoU rule: two exact halves both match
    assert n_gt.tolist() == [1]


def test_ap_on_constructed_ranking():
    # Ranked TP flags [1, 0, 1, 0], 4 GT objects.
    # precision 1, .5, .667, .5; recall .25, .25, .5, .5; envelope 1, .667, .667, .5
    # thresholds 0..0.25 (26) -> 1; 0.26..0.5 (25) -> .667; 0.51..1 (50) -> 0.
    flags = np.array([1, 0, 1, 0], bool)
    expected = (26 * 1.0 + 25 * (2 / 3)) / 101
    assert average_precision(flags, 4) == pytest.approx(expected)
    curve = interpolated_precision(flags, 4)
    assert curve[25] == pytest.approx(1.0) and curve[26] == pytest.approx(2 / 3)
    assert curve[50] == pytest.approx(2 / 3) and curve[51] == 0.0
    assert RECALL_THRESHOLDS.shape == (101,)


def test_ap_ranks_by_confidence_through_the_metric():
    # Frame 1: a TP with confidence 0.6; frame 2: an FP with confidence 0.9 (slot 1 spans three
    # GT objects, IoU 1/3) and a TP at 0.8. GT objects: 1 + 4 = 5.
    m = SegmentationMetrics()
    m.update(onehot_masks([0] * 4, 2, conf=0.6), torch.tensor([[1] * 4]))
    masks = torch.cat([onehot_masks([0] * 4, 3, conf=0.8), onehot_masks([1] * 3, 3, 0.9)], 1)
    m.update(masks, torch.tensor([[1] * 4 + [2, 3, 4]]))
    conf, tp = m.ranked_predictions()
    assert conf.tolist() == pytest.approx([0.9, 0.8, 0.6])
    assert tp.tolist() == [False, True, True]
    # precision 0, 1/2, 2/3 at recall 0, .2, .4: envelope 2/3 for the 41 thresholds 0..0.4.
    assert m.compute()["AP"] == pytest.approx(41 * (2 / 3) / 101)


def test_rand_index_of_known_partition():
    # GT {0,1,2},{3}; prediction {0,1},{2,3}: ordered pairs disagreeing: (0,2),(1,2),(2,3) x2.
    miou, ri = frame_miou_ri(onehot_masks([0, 0, 1, 1], 2), torch.tensor([[5, 5, 5, 9]]))
    assert ri.item() == pytest.approx((16 - 6) / 16)
    # Hungarian: GT 5 <-> slot 0 IoU 2/3, GT 9 <-> slot 1 IoU 1/2.
    assert miou.item() == pytest.approx((2 / 3 + 1 / 2) / 2)


def test_scene_averaging():
    # Scene a: frames with RI 1 and RI 0.5; scene b: one frame with RI 1 -> (0.75 + 1) / 2.
    m = SegmentationMetrics()
    perfect = onehot_masks([0, 0, 1, 1], 2)
    merged = onehot_masks([0, 0, 0, 0], 2)
    lab = torch.tensor([[1, 1, 2, 2]])
    m.update(torch.cat([perfect, merged]), lab.repeat(2, 1), ["a", "a"])
    m.update(perfect, lab, ["b"])
    out = m.compute()
    assert out["RI"] == pytest.approx((0.75 + 1) / 2)
    assert out["mIoU"] == pytest.approx(((1 + 0.25) / 2 + 1) / 2)  # merged frame: (0.5 + 0) / 2
    # Without scene ids every frame is its own scene.
    m2 = SegmentationMetrics()
    m2.update(torch.cat([perfect, merged, perfect]), lab.repeat(3, 1))
    assert m2.compute()["RI"] == pytest.approx(2.5 / 3)


def test_scenes_whose_crc32_collide_are_averaged_apart():
    # "plumless" and "buckeroo" share a CRC32: one frame with RI 1, two with RI 0.5 average to
    # (1 + 0.5) / 2 over two scenes, (1 + 0.5 + 0.5) / 3 if they were keyed as one
    m = SegmentationMetrics()
    lab = torch.tensor([[1, 1, 2, 2]])
    m.update(onehot_masks([0, 0, 1, 1], 2), lab, ["plumless"])
    m.update(onehot_masks([0, 0, 0, 0], 2).repeat(2, 1, 1), lab.repeat(2, 1),
             ["buckeroo", "buckeroo"])
    assert m.compute()["RI"] == pytest.approx(0.75)


# ---------------------------------------------------------------- against the slow reference
@pytest.mark.parametrize("thresh", [0, 12])
@pytest.mark.parametrize("quirk", [False, True])
def test_matches_slow_reference(thresh, quirk):
    rng = np.random.default_rng(thresh + 7 * quirk)
    masks, labels = random_frames(rng, b=6, n=64, s=5, n_obj=6)
    keep, iou, tp, conf, n_gt = frame_predictions(masks, labels, thresh, quirk)
    all_conf, all_tp, all_iou, total_gt = [], [], [], 0
    for f in range(6):
        ref, ref_gt = ref_eval_frame(labels[f].numpy(), masks[f].numpy(), thresh, quirk)
        assert int(n_gt[f]) == ref_gt
        k = keep[f]
        assert conf[f][k].numpy() == pytest.approx([r[0] for r in ref])
        assert iou[f][k].numpy() == pytest.approx([r[1] for r in ref])
        assert tp[f][k].tolist() == [bool(r[2]) for r in ref]
        all_conf += [r[0] for r in ref]
        all_tp += [r[2] for r in ref]
        all_iou += [r[1] for r in ref]
        total_gt += ref_gt
    miou, ri = frame_miou_ri(masks, labels, thresh)
    for f in range(6):
        ref_m, ref_r = ref_miou_ri(labels[f].numpy(), masks[f].numpy(), thresh)
        assert miou[f].item() == pytest.approx(ref_m)
        assert ri[f].item() == pytest.approx(ref_r)
    metric = SegmentationMetrics(thresh, ogc_confidence_indexing=quirk)
    metric.update(masks, labels)
    out = metric.compute()
    assert out["AP"] == pytest.approx(ref_ap(all_conf, all_tp, total_gt))
    tp_arr, iou_arr = np.array(all_tp, bool), np.array(all_iou)
    n_tp = tp_arr.sum()
    assert out["PQ"] == pytest.approx(
        iou_arr[tp_arr].sum() / (n_tp + 0.5 * (len(tp_arr) - n_tp) + 0.5 * (total_gt - n_tp))
    )


@pytest.mark.parametrize("thresh", [0, 5])
def test_pair_label_compression_matches_ogc_rows(thresh):
    """Objects missing from a frame but present in its partner: OGC's empty rows, exactly."""
    rng = np.random.default_rng(3 + thresh)
    masks, labels = random_frames(rng, b=6, n=64, s=5, n_obj=6)
    partner = torch.as_tensor(rng.permutation(np.repeat(np.arange(1, 7), 11))[:64][None]
                              ).expand(6, 64).clone()
    labels[labels == 2] = 3  # object 2 vanishes from every frame (below the largest label)
    labels[3][labels[3] == 6] = 5  # frame 3 also loses its largest label
    absent = ogc_absent_rows(labels, partner)
    assert absent.tolist() == [1, 1, 1, 1, 1, 1]  # frame 3: 6 is above its largest, 5
    metric = SegmentationMetrics(thresh, ogc_pair_label_compression=True)
    metric.update(masks, labels, partner_labels=partner)
    plain = SegmentationMetrics(thresh)
    plain.update(masks, labels)
    miou, _ = frame_miou_ri(masks, labels, thresh, absent)
    for f in range(6):
        ref_m, _ = ref_miou_ri(labels[f].numpy(), masks[f].numpy(), thresh, partner[f].numpy())
        assert miou[f].item() == pytest.approx(ref_m)
    ours, ogc = plain.compute(), metric.compute()
    if thresh == 0:
        assert ogc["mIoU"] < ours["mIoU"]
    else:  # an empty row is an ignored (too small) object
        assert ogc["mIoU"] == pytest.approx(ours["mIoU"])
    assert {k: ogc[k] for k in ogc if k != "mIoU"} == {k: ours[k] for k in ours if k != "mIoU"}
    with pytest.raises(ValueError, match="partner_labels"):
        metric.update(masks, labels)


def test_quirk_differs_only_when_a_slot_is_dropped():
    # Slot 0 lies on the ignored object and is dropped; slot 1 is kept.
    labels = torch.tensor([[1, 1, 2, 2, 2, 2]])
    masks = torch.tensor([[[0.9, 0.1], [0.8, 0.2], [0.3, 0.7], [0.4, 0.6], [0.4, 0.6],
                           [0.4, 0.6]]])
    _, _, _, own, _ = frame_predictions(masks, labels, 3, False)
    _, _, _, ogc, _ = frame_predictions(masks, labels, 3, True)
    assert own[0, 1].item() == pytest.approx((0.7 + 0.6 * 3) / 4)
    # OGC: slot 1's probability averaged over slot 0's points.
    assert ogc[0, 1].item() == pytest.approx((0.1 + 0.2) / 2)


# ---------------------------------------------------------------- batching / DDP invariance
def test_same_result_whatever_the_batching_and_merging():
    rng = np.random.default_rng(3)
    masks, labels = random_frames(rng, b=8, n=48, s=4, n_obj=5)
    scenes = [f"s{i // 2}" for i in range(8)]
    idx = torch.arange(8)
    one = SegmentationMetrics(ignore_npoint_thresh=5)
    one.update(masks, labels, scenes, idx)
    many = SegmentationMetrics(ignore_npoint_thresh=5)
    for i in range(0, 8, 3):
        many.update(masks[i:i + 3], labels[i:i + 3], scenes[i:i + 3], idx[i:i + 3])
    # Two "ranks", interleaved like a DistributedSampler, merged as DDP's cat would.
    rank0, rank1 = SegmentationMetrics(5), SegmentationMetrics(5)
    for rank, sel in ((rank0, [0, 2, 4, 6]), (rank1, [1, 3, 5, 7])):
        rank.update(masks[sel], labels[sel], [scenes[i] for i in sel], idx[sel])
    rank1.merge_state(rank0)
    ref = one.compute()
    assert many.compute() == pytest.approx(ref)
    assert rank1.compute() == pytest.approx(ref)


def test_tied_confidences_ranked_by_frame_index():
    # Hard masks: every confidence is 1. Frame 0 has an FP first, frame 1 a TP.
    fp_frame = onehot_masks([0, 0, 1, 1, 1, 1], 2)  # GT one object: slot 0 IoU 1/3 FP
    tp_frame = onehot_masks([0, 0, 0, 0, 0, 0], 2)
    lab = torch.tensor([[1] * 6])
    a = SegmentationMetrics()
    a.update(torch.cat([fp_frame, tp_frame]), lab.repeat(2, 1), None, torch.tensor([0, 1]))
    b = SegmentationMetrics()
    b.update(tp_frame, lab, None, torch.tensor([1]))
    b.update(fp_frame, lab, None, torch.tensor([0]))
    assert a.compute()["AP"] == pytest.approx(b.compute()["AP"])
    assert b.ranked_predictions()[1].tolist() == [False, True, True]


def test_bad_input_is_reported():
    m = SegmentationMetrics()
    with pytest.raises(ValueError, match="labels must have shape"):
        m.update(torch.rand(2, 5, 3), torch.zeros(2, 4, dtype=torch.long))
    with pytest.raises(ValueError, match="scene_ids"):
        m.update(torch.rand(2, 5, 3), torch.zeros(2, 5, dtype=torch.long), ["a"])
    with pytest.raises(ValueError, match="before any update"):
        SegmentationMetrics().compute()
    with pytest.raises(ValueError, match="ignore_npoint_thresh"):
        SegmentationMetrics(-1)
