"""Unit tests of the training strategy: losses, flow update rule, consensus, schedule."""

import math
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from multibody.data.common import PairKey
from multibody.geometry.rotations import axis_angle_to_matrix, rigid_flow
from multibody.training.callbacks import ConsensusReweighting, OnlineFlowUpdate
from multibody.training.losses import (
    SmoothnessConfig,
    SupervisedLoss,
    UnsupervisedLoss,
    dynamic_loss,
    match_slots_to_labels,
    motion_agreement_excess,
    neighbour_smoothness,
    rigid_merge_loss,
)
from multibody.training.module import reverse_pair_index
from multibody.training.schedules import sample_step_decay


def two_part_scene():
    """8 points, two parts: part 0 translates by +x, part 1 rotates 90 deg about z."""
    pts = torch.tensor(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [5, 0, 0], [6, 0, 0], [5, 1, 1], [6, 1, 1]],
        dtype=torch.float32,
    ).unsqueeze(0)
    rot = torch.stack([torch.eye(3), axis_angle_to_matrix(torch.tensor([0, 0, math.pi / 2]))])
    trans = torch.tensor([[1.0, 0, 0], [0, 0, 0]])
    masks = torch.zeros(1, 8, 2)
    masks[0, :4, 0] = 1
    masks[0, 4:, 1] = 1
    return pts, masks, rot.unsqueeze(0), trans.unsqueeze(0)


def test_rigid_flow_moves_each_point_with_its_part():
    pts, masks, rot, trans = two_part_scene()
    flow = rigid_flow(pts, masks, rot, trans)
    assert torch.allclose(flow[0, :4], torch.tensor([1.0, 0, 0]).expand(4, 3))
    expected = pts[0, 4:] @ rot[0, 1].T - pts[0, 4:]
    assert torch.allclose(flow[0, 4:], expected, atol=1e-6)


def test_online_update_formula_on_hand_built_case():
    pts, masks, rot, trans = two_part_scene()
    old = torch.full_like(pts, 0.5)
    rigid = rigid_flow(pts, masks, rot, trans)
    for alpha in (0.0, 0.3, 0.9, 1.0):
        new = OnlineFlowUpdate.updated_flow(old, pts, masks, rot, trans, alpha)
        assert torch.allclose(new, alpha * old + (1 - alpha) * rigid, atol=1e-6)
    # alpha = 0.5 by hand for the first point: 0.5 * 0.5 + 0.5 * 1.0 in x, 0.25 elsewhere
    new = OnlineFlowUpdate.updated_flow(old, pts, masks, rot, trans, 0.5)
    assert torch.allclose(new[0, 0], torch.tensor([0.75, 0.25, 0.25]))


def test_hard_assignment_uses_argmax_part():
    pts, masks, rot, trans = two_part_scene()
    soft = 0.8 * masks + 0.2 * masks.flip(-1)
    hard = rigid_flow(pts, soft, rot, trans, hard=True)
    assert torch.allclose(hard, rigid_flow(pts, masks, rot, trans), atol=1e-6)
    assert not torch.allclose(rigid_flow(pts, soft, rot, trans), hard, atol=1e-3)
    # the online update moves each point with its argmax part, not the soft mix
    updated = OnlineFlowUpdate.updated_flow(torch.zeros_like(pts), pts, soft, rot, trans, 0.0)
    assert torch.allclose(updated, hard, atol=1e-6)


@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_alpha_out_of_range_is_rejected(bad):
    with pytest.raises(ValueError, match="model.alpha"):
        OnlineFlowUpdate(alpha=bad)


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_tau_out_of_range_is_rejected(bad):
    with pytest.raises(ValueError, match="model.tau"):
        ConsensusReweighting(tau=bad)


def test_dynamic_loss_zero_for_exact_motion_and_positive_for_wrong_masks():
    pts, masks, rot, trans = two_part_scene()
    target = pts + rigid_flow(pts, masks, rot, trans)
    assert dynamic_loss(pts, target, masks, rot, trans).item() == pytest.approx(0.0, abs=1e-6)
    assert dynamic_loss(pts, target, masks.flip(-1), rot, trans).item() > 0.1


def test_consensus_weights_change_the_loss():
    """A test that fails if beta is ignored: down-weighting the disagreeing points lowers l_seg."""
    pts, masks, rot, trans = two_part_scene()
    target = pts + rigid_flow(pts, masks, rot, trans)
    target[0, 0] += torch.tensor([2.0, 0, 0])  # a flow outlier
    consensus = ConsensusReweighting(tau=2.0, warmup_epochs=0)
    consensus.active = True
    beta = consensus(pts, target, rot, trans)
    assert beta.shape == (1, 8, 2)
    assert beta[0, 0, 0] < 0.05 and beta[0, 1, 0] == pytest.approx(1.0, abs=1e-5)
    plain = dynamic_loss(pts, target, masks, rot, trans)
    weighted = dynamic_loss(pts, target, masks, rot, trans, beta)
    assert weighted < 0.2 * plain
    # the full loss module passes beta through as well
    loss = UnsupervisedLoss(smooth=SmoothnessConfig(knn=2, ball=2))
    out = {
        "masks1": masks,
        "masks2": masks,
        "rot": rot,
        "trans": trans,
        "rot_logits": torch.zeros(1, 2, 60),
        "rot_candidates": rot[:, :, None],
    }
    batch = {"pc1": pts, "pc2": target}
    flow = target - pts
    with_beta = loss(batch, out, flow, (rot, trans), beta)["seg"]
    without = loss(batch, out, flow, (rot, trans), None)["seg"]
    assert with_beta < without


def test_consensus_weights_each_slots_term_by_that_slots_own_motion():
    """The paper's beta: a point's term in its own slot keeps its weight, its term in a slot
    whose motion it does not share loses it, and a flow outlier loses it in every slot."""
    pts, masks, rot, trans = two_part_scene()
    target = pts + rigid_flow(pts, masks, rot, trans)
    target[0, 0] += torch.tensor([5.0, 0, 0])  # a flow outlier
    consensus = ConsensusReweighting(tau=2.0, warmup_epochs=0)
    consensus.active = True
    beta = consensus(pts, target, rot, trans)
    assert beta.shape == (1, 8, 2)
    own = masks[0, 1:].argmax(-1, keepdim=True)
    assert torch.allclose(beta[0, 1:].gather(-1, own), torch.ones(7, 1), atol=1e-5)
    assert (beta[0, 1:].gather(-1, 1 - own) < 0.05).all()
    assert (beta[0, 0] < 0.05).all()


def test_consensus_inactive_during_warmup():
    consensus = ConsensusReweighting(tau=1.0, warmup_epochs=2)

    class FakeTrainer:
        current_epoch = 1

    consensus.on_train_epoch_start(FakeTrainer(), None)
    pts, masks, rot, trans = two_part_scene()
    assert consensus(pts, pts, rot, trans) is None
    FakeTrainer.current_epoch = 2
    consensus.on_train_epoch_start(FakeTrainer(), None)
    assert consensus(pts, pts, rot, trans) is not None
    # a run resumed mid-epoch after the warm-up starts with consensus on (no epoch start)
    resumed = ConsensusReweighting(tau=1.0, warmup_epochs=2)
    resumed.on_train_start(FakeTrainer(), None)
    assert resumed(pts, pts, rot, trans) is not None


def test_smoothness_zero_for_constant_masks_and_penalises_salt_noise():
    torch.manual_seed(0)
    pts = torch.rand(1, 64, 3)
    masks = torch.zeros(1, 64, 3)
    masks[..., 0] = 1
    assert neighbour_smoothness(pts, masks, 8, 1.0).item() == 0.0
    noisy = masks.clone()
    noisy[0, ::2] = torch.tensor([0.0, 1.0, 0.0])
    assert neighbour_smoothness(pts, noisy, 8, 1.0).item() > 0.5
    # neighbours beyond the radius are ignored
    assert neighbour_smoothness(pts, noisy, 8, 1e-6).item() == 0.0


def test_hungarian_slot_matching():
    labels = torch.tensor([[3, 3, 7, 7, 7, 9]])
    masks = torch.zeros(1, 6, 4)
    masks[0, :2, 2] = 1
    masks[0, 2:5, 0] = 1
    masks[0, 5, 3] = 1
    assert match_slots_to_labels(masks, labels).tolist() == [[2, 2, 0, 0, 0, 3]]


def test_pair_slot_matching_gives_an_instance_one_slot_in_both_frames():
    # frame 1 alone would put instance 3 in slot 0 and 7 in slot 1; frame 2 puts them the
    # other way round, more clearly; instance 9 is seen in frame 2 only
    labels1 = torch.tensor([[3, 3, 7, 7]])
    labels2 = torch.tensor([[3, 3, 7, 7, 9, 9]])
    masks1 = torch.tensor([[[0.6, 0.4, 0.0], [0.6, 0.4, 0.0], [0.4, 0.6, 0.0], [0.4, 0.6, 0.0]]])
    masks2 = torch.zeros(1, 6, 3)
    masks2[0, :2, 1] = masks2[0, 2:4, 0] = masks2[0, 4:, 2] = 1.0
    alone1 = match_slots_to_labels(masks1, labels1)
    assert alone1.tolist() == [[0, 0, 1, 1]]
    target1, target2 = match_slots_to_labels(masks1, labels1, masks2, labels2)
    assert target1.tolist() == [[1, 1, 0, 0]] and target2.tolist() == [[1, 1, 0, 0, 2, 2]]
    with pytest.raises(ValueError, match="both masks2 and labels2"):
        match_slots_to_labels(masks1, labels1, masks2)
    with pytest.raises(ValueError, match="both masks2 and labels2"):
        match_slots_to_labels(masks1, labels1, labels2=labels2)


def test_supervised_masks_are_scored_against_one_slot_order_for_both_frames():
    labels = torch.tensor([[1, 1, 1, 1, 2, 2, 2, 2]])
    slots = torch.tensor([[0, 0, 0, 0, 1, 1, 1, 1]])
    pts = torch.randn(1, 8, 3, generator=torch.Generator().manual_seed(0))
    batch = {"pc1": pts, "flow": torch.zeros_like(pts), "segm1": labels, "segm2": labels}
    out = {"masks1": torch.nn.functional.one_hot(slots, 3).float(),
           "rot": torch.eye(3).expand(1, 3, 3, 3), "trans": torch.zeros(1, 3, 3),
           "rot_logits": torch.zeros(1, 3, 60),
           "rot_candidates": torch.eye(3).expand(1, 3, 1, 3, 3)}  # fmt: skip
    loss = SupervisedLoss()
    same = loss(batch, {**out, "masks2": out["masks1"]})
    assert same["ce"].item() < 1e-6 and same["dice"].item() < 0.2
    # frame 2 with the parts in swapped slots: each frame alone would match perfectly
    swapped = loss(batch, {**out, "masks2": torch.nn.functional.one_hot(1 - slots, 3).float()})
    assert swapped["ce"].item() > 5.0


def test_sample_step_decay_schedule():
    opt = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=1e-3)
    sched = sample_step_decay(opt, batch_size=10, every_samples=100, gamma=0.5, min_lr=2e-4)
    lrs = []
    for _ in range(40):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert lrs[0] == pytest.approx(1e-3)
    assert lrs[10] == pytest.approx(5e-4)
    assert lrs[39] == pytest.approx(2e-4)  # floored


def test_sample_step_decay_counts_the_samples_of_every_process(monkeypatch):
    monkeypatch.setattr(torch.distributed, "is_initialized", lambda: True)
    monkeypatch.setattr(torch.distributed, "get_world_size", lambda: 2)
    opt = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=1e-3)
    sched = sample_step_decay(opt, batch_size=10, every_samples=100, gamma=0.5)
    for _ in range(5):  # 5 steps x 10 samples x 2 processes
        opt.step()
        sched.step()
    assert opt.param_groups[0]["lr"] == pytest.approx(5e-4)


def test_dynamic_loss_is_the_norm_of_the_mask_weighted_offsets():
    """|| sum_s m_s (T_s p - p') || per point, averaged: soft masks mix the offsets before the
    norm, so two equal halves of opposite offsets cancel."""
    pts, masks, rot, trans = two_part_scene()
    target = pts + rigid_flow(pts, masks, rot, trans) + 0.3
    soft = torch.full_like(masks, 0.5)
    offsets = [pts[0] @ rot[0, s].T + trans[0, s] - target[0] for s in range(2)]
    mixture = (0.5 * offsets[0] + 0.5 * offsets[1]).norm(dim=-1).mean()
    assert dynamic_loss(pts, target, soft, rot, trans) == pytest.approx(float(mixture), rel=1e-6)
    norms_mixed_after = (0.5 * offsets[0].norm(dim=-1) + 0.5 * offsets[1].norm(dim=-1)).mean()
    assert norms_mixed_after > mixture


def test_reverse_pair_index_finds_each_pairs_reverse_within_its_scene():
    pairs = [PairKey("a", 0, 1), PairKey("a", 1, 0), PairKey("a", 1, 2), PairKey("b", 1, 0),
             PairKey("b", 0, 1)]  # fmt: skip
    assert reverse_pair_index(pairs).tolist() == [1, 0, -1, 4, 3]
    assert reverse_pair_index([]).tolist() == []


def test_frame_two_term_enters_l_seg():
    """Frame 2 with a wrong segmentation raises l_seg; a correct one leaves it unchanged."""
    pts, masks, rot, trans = two_part_scene()
    target = pts + rigid_flow(pts, masks, rot, trans)
    loss = UnsupervisedLoss(smooth=SmoothnessConfig(knn=2, ball=2))
    out = {"masks1": masks, "masks2": masks, "rot": rot, "trans": trans,
           "rot_logits": torch.zeros(1, 2, 60), "rot_candidates": rot[:, :, None]}  # fmt: skip
    batch = {"pc1": pts, "pc2": pts}
    flow = target - pts
    alone = loss(batch, out, flow, (rot, trans), None)["seg"]
    exact = {"rows": torch.tensor([0]), "flow": flow, "kabsch": (rot, trans), "beta": None}
    assert loss(batch, out, flow, (rot, trans), None, frame2=exact)["seg"] == pytest.approx(
        float(alone), abs=1e-7
    )
    wrong = {**exact, "kabsch": (rot.flip(1), trans.flip(1))}
    assert loss(batch, out, flow, (rot, trans), None, frame2=wrong)["seg"] > alone + 0.1


def test_smoothness_term_starts_after_the_configured_samples():
    """No smoothness before ``smooth_start_samples``, the full weight from then on; the total
    loss follows (a test that fails if the sample count is ignored)."""
    loss = UnsupervisedLoss(smooth_weight=0.1, smooth_start_samples=1000,
                            smooth=SmoothnessConfig(knn=2, knn_radius=2.0, ball=2,
                                                    ball_radius=2.0))  # fmt: skip
    assert loss.smoothness_weight(0) == loss.smoothness_weight(999) == 0.0
    assert loss.smoothness_weight(1000) == loss.smoothness_weight(None) == 0.1
    assert UnsupervisedLoss(smooth_start_samples=0).smoothness_weight(0) == 0.1
    pts, masks, rot, trans = two_part_scene()
    masks = torch.rand(masks.shape, generator=torch.Generator().manual_seed(0)).softmax(-1)
    target = pts + rigid_flow(pts, masks, rot, trans)
    out = {"masks1": masks, "masks2": masks, "rot": rot, "trans": trans,
           "rot_logits": torch.zeros(1, 2, 60), "rot_candidates": rot[:, :, None]}  # fmt: skip
    batch = {"pc1": pts, "pc2": target}
    early = loss(batch, out, target - pts, (rot, trans), None, samples=992)
    late = loss(batch, out, target - pts, (rot, trans), None, samples=1000)
    assert float(early["smooth"]) > 0 and float(early["smooth_weight"]) == 0.0
    gap = float(late["loss"] - early["loss"])
    assert gap == pytest.approx(0.1 * float(early["smooth"]), rel=1e-4)
    with pytest.raises(ValueError, match="smooth_start_samples"):
        UnsupervisedLoss(smooth_start_samples=-1)


def test_loss_defaults_are_the_configs():
    """Code building the loss by hand gets the configured objective, not another pairing."""
    conf = Path(__file__).parents[1] / "conf" / "model" / "loss" / "unsupervised.yaml"
    cfg = OmegaConf.load(conf)
    loss = UnsupervisedLoss()
    for key in ("seg_weight", "smooth_weight", "smooth_start_samples", "rot_weight",
                "trans_weight", "rot_ce_weight", "merge_weight", "merge_scale"):
        assert getattr(loss, key) == cfg[key], key


def three_slot_scene():
    """The two-part scene with part 0 cut into two slots (points 0-1 and 2-3), each given
    part 0's motion: slots 0 and 1 move alike, slot 2 apart. -> pts, target, masks, rot, trans"""
    pts, masks, rot, trans = two_part_scene()
    target = pts + rigid_flow(pts, masks, rot, trans)
    split = torch.zeros(1, 8, 3)
    split[0, :2, 0] = split[0, 2:4, 1] = split[0, 4:, 2] = 1
    return pts, target, split, rot[:, [0, 0, 1]], trans[:, [0, 0, 1]]


def test_motion_agreement_excess_matches_a_loop_over_slot_pairs():
    pts, target, masks, rot, trans = three_slot_scene()
    masks = 0.7 * masks + 0.3 * torch.rand(masks.shape, generator=torch.Generator().manual_seed(1))
    excess = motion_agreement_excess(pts, target, masks, rot, trans)
    for a in range(3):
        for b in range(3):
            def on_points_of(slot, motion):
                moved = pts[0] @ rot[0, motion].T + trans[0, motion]
                residual = (moved - target[0]).norm(dim=-1)
                return float((residual * masks[0, :, slot]).sum() / masks[0, :, slot].sum())
            expected = max(on_points_of(b, a) - on_points_of(b, b),
                           on_points_of(a, b) - on_points_of(a, a))
            assert float(excess[0, a, b]) == pytest.approx(expected, abs=1e-5), (a, b)


def test_motion_agreement_excess_tells_a_cut_part_from_two_parts():
    pts, target, masks, rot, trans = three_slot_scene()
    excess = motion_agreement_excess(pts, target, masks, rot, trans)
    assert float(excess[0, 0, 1]) < 1e-6  # one rigid part in two slots
    assert float(excess[0, 0, 2]) > 1.0 and float(excess[0, 1, 2]) > 1.0
    assert torch.allclose(excess, excess.transpose(1, 2))


def test_rigid_merge_loss_pulls_the_smaller_agreeing_slot_into_the_larger():
    pts, target, masks, rot, trans = three_slot_scene()
    # slot 0 holds 3 of part 0's points, slot 1 one; slot 2 (another motion) is not pulled
    masks[0, 2] = torch.tensor([1.0, 0, 0])
    logits = (8 * masks).requires_grad_(True)
    loss = rigid_merge_loss(pts, target, logits.softmax(-1), rot, trans, scale=0.03)
    mass = logits.detach().softmax(-1).mean(1)[0]
    assert float(loss.detach()) == pytest.approx(float(mass[0] * mass[1]), rel=1e-5)
    (grad,) = torch.autograd.grad(loss, logits)
    # descending the loss moves point 3 (in slot 1) towards slot 0
    assert float(grad[0, 3, 1]) > 0 > float(grad[0, 3, 0])
    rot_apart, trans_apart = rot.clone(), trans.clone()
    rot_apart[0, 1], trans_apart[0, 1] = torch.eye(3), torch.zeros(3)
    far = rigid_merge_loss(pts, target, logits.detach().softmax(-1), rot_apart, trans_apart, 0.03)
    # slot 1 held still: three different motions, nothing to merge
    assert float(far) < 1e-3 * float(loss.detach())
    with pytest.raises(ValueError, match="merge_scale"):
        UnsupervisedLoss(merge_scale=0.0)
    with pytest.raises(ValueError, match="merge_weight"):
        UnsupervisedLoss(merge_weight=-1.0)


def test_rigid_merge_term_enters_from_the_smoothness_start_on_both_frames():
    pts, target, masks, rot, trans = three_slot_scene()
    out = {"masks1": masks, "masks2": masks, "rot": rot, "trans": trans,
           "rot_logits": torch.zeros(1, 3, 60), "rot_candidates": rot[:, :, None]}  # fmt: skip
    batch = {"pc1": pts, "pc2": target}
    # frame 2's term: the reverse flow with the inverse motions, on the same slots
    frame2 = {"rows": torch.tensor([0]), "flow": pts - target, "beta": None,
              "kabsch": (rot.transpose(-1, -2), -(trans.unsqueeze(-2) @ rot).squeeze(-2))}
    def total(weight, samples, second):
        loss = UnsupervisedLoss(smooth_weight=0.0, smooth_start_samples=100, merge_weight=weight,
                                smooth=SmoothnessConfig(knn=2, ball=2))
        return loss(batch, out, target - pts, (rot, trans), None,
                    frame2=frame2 if second else None, samples=samples)
    merged = float(rigid_merge_loss(pts, target, masks, rot, trans, 0.03))
    assert merged == pytest.approx(0.25 * 0.25)
    for second in (False, True):
        terms = total(2.0, 100, second)
        assert float(terms["merge"]) == pytest.approx(merged, rel=1e-4)
        assert float(terms["loss"]) == pytest.approx(
            float(total(0.0, 100, second)["loss"]) + 2.0 * merged, rel=1e-4)
        assert float(total(2.0, 0, second)["loss"]) == pytest.approx(
            float(total(0.0, 0, second)["loss"]))
