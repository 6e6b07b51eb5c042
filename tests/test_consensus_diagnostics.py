"""scripts/consensus_diagnostics.py: the consensus fed the ground-truth or the Kabsch motion."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from multibody.geometry.rotations import random_rotation
from multibody.training.callbacks import ConsensusReweighting
from multibody.training.losses import part_residuals
from multibody.training.module import MultibodyModule

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "consensus_diagnostics.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("consensus_diagnostics", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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


def test_unknown_mode_is_refused(script):
    with pytest.raises(SystemExit, match="mode must be one of"):
        script.install("head")
