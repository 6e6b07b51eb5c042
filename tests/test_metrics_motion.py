"""MotionMetrics: exact motions score zero, a known rotation error, slot matching."""

from __future__ import annotations

import math

import pytest
import torch

from multibody.geometry.rotations import axis_angle_to_matrix, rigid_flow
from multibody.metrics.motion import MotionMetrics


def two_part_scene():
    torch.manual_seed(1)
    pc1 = torch.rand(1, 40, 3)
    labels = torch.tensor([[3] * 20 + [7] * 20])
    rots = axis_angle_to_matrix(torch.tensor([[0.0, 0.3, 0.0], [0.1, 0.0, -0.2]]))
    trans = torch.tensor([[0.1, 0.0, 0.0], [0.0, -0.05, 0.02]])
    part = (labels[0] == 7).long()
    moved = torch.einsum("nij,nj->ni", rots[part], pc1[0]) + trans[part]
    return pc1, labels, (moved - pc1[0]).unsqueeze(0), rots, trans


def test_exact_motions_in_permuted_slots_score_zero():
    pc1, labels, flow, rots, trans = two_part_scene()
    # Slot 2 = part "3", slot 0 = part "7", slot 1 empty.
    hard = torch.where(labels[0] == 3, 2, 0)
    masks = torch.nn.functional.one_hot(hard, 3).double().unsqueeze(0)
    rot = torch.stack([rots[1], torch.eye(3), rots[0]]).unsqueeze(0)
    tr = torch.stack([trans[1], torch.zeros(3), trans[0]]).unsqueeze(0)
    m = MotionMetrics()
    m.update(masks, rot, tr, pc1, flow, labels)
    out = m.compute()
    assert out["RotErr"] == pytest.approx(0.0, abs=1e-4)
    assert out["TransErr"] == pytest.approx(0.0, abs=1e-6)
    assert out["RotErrMedian"] == pytest.approx(0.0, abs=1e-4)
    implied = rigid_flow(pc1.double(), masks, rot.double(), tr.double())
    assert torch.allclose(implied, flow.double(), atol=1e-6)


def test_known_rotation_error_and_identity_prediction():
    pc1, labels, flow, rots, trans = two_part_scene()
    hard = (labels[0] == 7).long()
    masks = torch.nn.functional.one_hot(hard, 2).double().unsqueeze(0)
    # Part 0 predicted exactly; part 1 predicted as identity, zero translation.
    rot = torch.stack([rots[0], torch.eye(3)]).unsqueeze(0)
    tr = torch.stack([trans[0], torch.zeros(3)]).unsqueeze(0)
    m = MotionMetrics()
    m.update(masks, rot, tr, pc1, flow, labels)
    out = m.compute()
    angle1 = math.degrees(math.sqrt(0.1**2 + 0.2**2))
    assert out["RotErr"] == pytest.approx(angle1 / 2, rel=1e-4)
    assert out["TransErr"] == pytest.approx(trans[1].norm().item() / 2, rel=1e-4)
    # two scored parts, errors 0 and angle1: torch's median takes the lower middle value
    assert out["RotErrMedian"] == pytest.approx(0.0, abs=1e-4)


def test_median_over_parts_of_several_updates():
    pc1, labels, flow, rots, trans = two_part_scene()
    masks = torch.nn.functional.one_hot((labels[0] == 7).long(), 2).double().unsqueeze(0)
    m = MotionMetrics()
    for a, b in ((0.1, 0.3), (0.2, 0.5), (0.4, 0.6)):  # rotation errors (rad) of both parts
        off = axis_angle_to_matrix(torch.tensor([[a, 0.0, 0.0], [0.0, 0.0, b]]))
        m.update(masks, (off @ rots).unsqueeze(0), trans.unsqueeze(0), pc1, flow, labels)
    out = m.compute()
    # errors 0.1 ... 0.6: mean 0.35, median the lower middle value 0.3, as torch.median
    assert out["RotErr"] == pytest.approx(math.degrees(0.35), rel=1e-4)
    assert out["RotErrMedian"] == pytest.approx(math.degrees(0.3), rel=1e-4)


def test_bad_motion_input():
    with pytest.raises(ValueError, match="rot / trans"):
        MotionMetrics().update(torch.rand(1, 5, 2), torch.rand(1, 3, 3, 3), torch.rand(1, 2, 3),
                               torch.rand(1, 5, 3), torch.rand(1, 5, 3),
                               torch.zeros(1, 5, dtype=torch.long))
