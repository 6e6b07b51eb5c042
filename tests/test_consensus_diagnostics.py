"""scripts/consensus_diagnostics.py: the consensus fed the ground-truth or the Kabsch motion."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from multibody.geometry.rotations import random_rotation
from multibody.training.callbacks import ConsensusReweighting
from multibody.training.losses import SmoothnessConfig, part_residuals
from multibody.training.module import MultibodyModule
from tests.helpers import load_script


@pytest.fixture(scope="module")
def script():
    return load_script("consensus_diagnostics")


def two_rigid_parts() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """pc1 (1, 40, 3), its ground-truth flow, one-hot masks (1, 40, 3: slot 2 empty) and the
    parts' true rotations (2, 3, 3)."""
    gen = torch.Generator().manual_seed(0)
    pc1 = torch.rand(1, 40, 3, generator=gen)
    rots = random_rotation((2,), generator=gen)
    part = (torch.arange(40) >= 20).long()
    moved = torch.einsum("nij,nj->ni", rots[part], pc1[0]) + torch.tensor([0.3, 0.0, -0.2])
    masks = torch.nn.functional.one_hot(part, 3).float()[None]
    return pc1, (moved - pc1[0])[None], masks, rots


def test_oracle_motion_is_the_ground_truth_motion_of_each_slot(script):
    pc1, flow, masks, rots = two_rigid_parts()
    out = {"masks1": masks, "rot": torch.zeros(1, 3, 3, 3), "trans": torch.zeros(1, 3, 3)}
    oracle = script.oracle_motion(out, pc1, flow)
    torch.testing.assert_close(oracle["rot"][0, :2], rots, atol=1e-4, rtol=0)
    torch.testing.assert_close(part_residuals(pc1, pc1 + flow, oracle["rot"], oracle["trans"])
                               [0, :2] * masks[0].T[:2], torch.zeros(2, 40), atol=1e-4, rtol=0)
    assert oracle["masks1"] is masks and out["rot"].abs().sum() == 0  # input left as it was


def test_oracle_step_feeds_the_step_and_restores_the_network(script):
    pc1, flow, masks, rots = two_rigid_parts()

    class Net:
        def forward(self, a, b):
            return {"masks1": masks, "rot": torch.zeros(1, 3, 3, 3), "trans": torch.zeros(1, 3, 3)}

    def original(self, batch, batch_idx):
        return self.net.forward(batch["pc1"], batch["pc2"])

    module = SimpleNamespace(net=Net())
    out = script.oracle_training_step(original)(module, {"pc1": pc1, "pc2": pc1, "flow": flow}, 0)
    torch.testing.assert_close(out["rot"][0, :2], rots, atol=1e-4, rtol=0)
    assert module.net.forward(pc1, pc1)["rot"].abs().sum() == 0, "the network is restored"


def test_kabsch_signal_takes_beta_from_the_frames_own_fits(script):
    pc1, flow, masks, _ = two_rigid_parts()
    noisy = flow + 0.05 * torch.randn(flow.shape, generator=torch.Generator().manual_seed(1))
    consensus = ConsensusReweighting(tau=2.0, warmup_epochs=0)
    consensus.active = True
    head_rot, head_trans = torch.eye(3).expand(1, 3, 3, 3), torch.zeros(1, 3, 3)
    signal = script.kabsch_frame_signal(MultibodyModule._frame_signal)
    _, kabsch, beta = signal(
        SimpleNamespace(consensus=consensus), pc1, noisy, masks, head_rot, head_trans
    )
    want = torch.exp(-2.0 * part_residuals(pc1, pc1 + noisy, *kabsch)).transpose(1, 2)
    torch.testing.assert_close(beta, want)
    head = consensus(pc1, pc1 + noisy, head_rot, head_trans)
    assert (beta - head).abs().max() > 0.1, "the head's motion is not what beta uses"


def test_refit_signal_reweights_the_fit_and_not_the_loss(script):
    pc1, flow, masks, rots = two_rigid_parts()
    corrupt = flow.clone()
    corrupt[0, :3] += 1.0  # three gross flow errors in part 0
    consensus = ConsensusReweighting(tau=10.0, warmup_epochs=0)
    consensus.active = True
    head = torch.eye(3).expand(1, 3, 3, 3), torch.zeros(1, 3, 3)
    plain = MultibodyModule._frame_signal(SimpleNamespace(consensus=None), pc1, corrupt, masks,
                                          *head)  # fmt: skip
    _, refit, beta = script.refit_frame_signal(MultibodyModule._frame_signal)(
        SimpleNamespace(consensus=consensus), pc1, corrupt, masks, *head
    )
    assert beta is None, "l_seg gets no consensus weight"

    def error(kabsch):
        return (kabsch[0][0, 0] - rots[0]).norm()

    assert error(refit) < 0.5 * error(plain), "the refit discounts the flow errors"
    consensus.active = False  # during warm-up the fits are the plain ones
    _, warm, _ = script.refit_frame_signal(MultibodyModule._frame_signal)(
        SimpleNamespace(consensus=consensus), pc1, corrupt, masks, *head
    )
    torch.testing.assert_close(warm[0], plain[1][0])


def test_local_signal_weights_isolated_flow_errors_in_every_slot(script):
    # two translating parts side by side on a line, one gross flow error in part 0
    pc1 = torch.stack([torch.arange(40.0) * 0.1, torch.zeros(40), torch.zeros(40)], -1)[None]
    part = (torch.arange(40) >= 20).long()
    corrupt = torch.tensor([[0.2, 0.0, 0.0], [0.0, 0.3, 0.0]])[part][None]
    corrupt[0, 5] += 1.0
    masks = torch.nn.functional.one_hot(part, 3).float()[None]
    consensus = ConsensusReweighting(tau=10.0, warmup_epochs=0)
    consensus.active = True
    module = SimpleNamespace(consensus=consensus,
                             loss=SimpleNamespace(smooth=SmoothnessConfig(knn=6)))
    head = torch.eye(3).expand(1, 3, 3, 3), torch.zeros(1, 3, 3)
    _, kabsch, beta = script.local_frame_signal(MultibodyModule._frame_signal)(
        module, pc1, corrupt, masks, *head
    )
    assert beta.shape == (1, 40, 3)
    assert (beta[0, 5] < 0.01).all() and torch.equal(beta[0, 5], beta[0, 5].flip(0))
    assert float(beta[0, torch.arange(40) != 5].median()) == pytest.approx(1.0)
    want = script.local_flow_deviation(pc1, corrupt, 7)
    torch.testing.assert_close(beta[..., 0], torch.exp(-10.0 * want))
    # the deviation of one point from a hand-made neighbourhood median
    points = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [10, 0, 0]]])
    flows = torch.tensor([[[0.0, 0, 0], [0, 0, 1], [0, 0, 3], [0, 0, 0]]])
    torch.testing.assert_close(script.local_flow_deviation(points, flows, 3)[0, :3],
                               torch.tensor([1.0, 0.0, 2.0]))


def test_unknown_mode_is_refused(script):
    with pytest.raises(SystemExit, match="mode must be one of"):
        script.install("head")


@pytest.fixture(scope="module")
def auc_script():
    return load_script("consensus_auc")


def test_auc_against_pairwise_counting(auc_script):
    gen = torch.Generator().manual_seed(2)
    score = torch.rand(50, generator=gen)
    positive = torch.rand(50, generator=gen) < 0.3
    pairs = (score[positive][:, None] > score[~positive][None, :]).float().mean()
    assert auc_script.auc(score, positive) == pytest.approx(float(pairs), abs=1e-6)
    assert auc_script.auc(positive.float() + 0.01 * score, positive) == 1.0
    with pytest.raises(ValueError, match="both groups"):
        auc_script.auc(score, torch.zeros(50, dtype=torch.bool))


def test_kabsch_residuals_single_out_a_gross_flow_error(auc_script):
    pc1, flow, masks, _ = two_rigid_parts()
    corrupt = flow.clone()
    corrupt[0, 5] += 1.0
    head = torch.eye(3).expand(1, 3, 3, 3), torch.zeros(1, 3, 3)
    scores = auc_script.residual_scores(pc1, pc1 + corrupt, masks, *head)
    assert set(scores) == {"kabsch_min", "kabsch_own", "head_min", "head_own"}
    assert all(v.shape == (40,) for v in scores.values())
    assert int(scores["kabsch_min"].argmax()) == 5 and int(scores["kabsch_own"].argmax()) == 5
    assert (scores["kabsch_min"] <= scores["kabsch_own"] + 1e-6).all()
