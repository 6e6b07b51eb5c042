"""Numerical robustness: weighted Kabsch on degenerate input, and 1,000 training steps of the
full unsupervised strategy on degenerate scenes without a NaN or inf anywhere.

Empty, single-point, collinear and coplanar parts and far-away coordinates one at a time are
in tests/test_geometry_kabsch.py; here: all masks zero, identical frames, and degenerate parts
far from the origin, with gradients.
"""

from __future__ import annotations

import time
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from multibody.data.common import PairDataModule, PairDataset, PairKey
from multibody.geometry.kabsch import weighted_kabsch
from tests.helpers import TINY_NET, compose_config

N = 64


def degenerate_parts(n: int = 12) -> tuple[torch.Tensor, torch.Tensor]:
    """src (1, n, 3) float64 and weights (1, 5, n): an empty part, a single point, a collinear,
    a coplanar and a generic part (points may belong to several parts)."""
    g = torch.Generator().manual_seed(0)
    src = torch.randn(1, n, 3, generator=g, dtype=torch.float64)
    src[0, 2:6, 1:] = 0  # points 2..5 on the x axis
    src[0, 6:10, 2] = 0.5  # points 6..9 in the plane z = 0.5
    weights = torch.zeros(1, 5, n, dtype=torch.float64)
    weights[0, 1, 0] = 1.0
    weights[0, 2, 2:6] = 1.0
    weights[0, 3, 6:10] = 1.0
    weights[0, 4] = torch.rand(n, generator=g, dtype=torch.float64)
    return src, weights


def kabsch_with_grads(src, dst, weights):
    src, dst, weights = (x.clone().requires_grad_(True) for x in (src, dst, weights))
    rot, trans = weighted_kabsch(src, dst, weights)
    (rot.sum() + trans.sum()).backward()
    return rot.detach(), trans.detach(), (src.grad, dst.grad, weights.grad)


def test_all_zero_masks_give_identity_and_no_gradient():
    src, weights = degenerate_parts()
    rot, trans, grads = kabsch_with_grads(src, src + 0.3, torch.zeros_like(weights))
    assert torch.equal(rot, torch.eye(3, dtype=rot.dtype).expand_as(rot))
    assert torch.equal(trans, torch.zeros_like(trans))
    for grad in grads:
        assert torch.equal(grad, torch.zeros_like(grad))


@pytest.mark.parametrize("offset", [0.0, 1e4])
def test_identical_frames_give_the_identity_motion_for_every_part(offset):
    """Zero flow: every part, degenerate or not, gets R = I, t = 0 (also far from the origin)."""
    src, weights = degenerate_parts()
    src = src + offset
    rot, trans, grads = kabsch_with_grads(src, src.clone(), weights)
    eye = torch.eye(3, dtype=rot.dtype).expand_as(rot)
    assert torch.allclose(rot, eye, atol=1e-9) and trans.abs().max() < 1e-9 * max(offset, 1)
    for grad in grads:
        assert torch.isfinite(grad).all()


def test_degenerate_parts_far_from_the_origin_recover_a_translation():
    src, weights = degenerate_parts()
    far = (src + torch.tensor([3e4, -2e4, 1e4], dtype=src.dtype)).float()
    shift = torch.tensor([0.1, -0.2, 0.3])
    rot, trans, grads = kabsch_with_grads(far, far + shift, weights.float())
    # float32 coordinates near 3e4 are only good to ~2e-3
    assert torch.allclose(rot[:, 1:], torch.eye(3).expand(1, 4, 3, 3), atol=1e-3)
    assert torch.allclose(trans[:, 1:], shift.expand(1, 4, 3), atol=1e-2)
    for grad in grads:
        assert torch.isfinite(grad).all()


def degenerate_scenes(n: int = N) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """(name, pc1 (n, 3), pc2 (n, 3), labels (n,)) of scenes that break naive geometry; the
    frames are in correspondence, so the ground-truth flow is pc2 - pc1."""
    rng = np.random.default_rng(0)
    base = rng.normal(0, 0.3, (n, 3)).astype(np.float32)
    halves = 1 + (np.arange(n) >= n // 2)
    moved = base.copy()
    moved[n // 2 :] += [0.05, 0.0, 0.0]
    single = np.ones(n, np.int64)
    single[0] = 2
    line = base.copy()
    line[n // 2 :] = np.linspace(-0.3, 0.3, n - n // 2)[:, None] * [1, 0, 0]
    plane = base * [1, 1, 0]
    spot = np.full((n, 3), 0.1, np.float32)
    return [
        ("identical_frames", base, base.copy(), halves),
        ("single_point_part", base, base + (np.arange(n) == 0)[:, None] * 0.1, single),
        ("collinear_part", line, line + (halves == 2)[:, None] * [0, 0.05, 0], halves),
        ("coplanar_cloud", plane, plane + (halves == 2)[:, None] * [0.05, 0, 0], halves),
        ("one_spot", spot, spot.copy(), halves),
        ("far_from_origin", base + 1e4, moved + 1e4, halves),
        ("huge_spread", base * 1e3, moved * 1e3, halves),
        ("single_part", base, base + 0.02, np.ones(n, np.int64)),
    ]


class DegenerateScenes(PairDataset):
    """Both directions of each scene, so the loss's frame-2 term (reverse pair) runs too."""

    def __init__(self, augmentation=None, seed: int = 0) -> None:
        super().__init__(augmentation, seed)
        self.scenes = {name: (pc1, pc2, labels) for name, pc1, pc2, labels in degenerate_scenes()}
        self.pairs = [PairKey(name, k, 1 - k) for name in self.scenes for k in (0, 1)]

    def load_pair(self, index: int) -> dict[str, np.ndarray]:
        key = self.pairs[index]
        *frames, labels = self.scenes[key.scene]
        src, dst = frames[key.k], frames[key.l]
        flow = (dst - src).astype(np.float32)
        return {"pc1": src, "pc2": dst, "segm1": labels, "segm2": labels, "flow": flow}


class DegenerateDataModule(PairDataModule):
    def is_present(self) -> bool:
        return True

    def make_dataset(self, split, augmentation):
        return DegenerateScenes(augmentation)


class AssertFinite(L.Callback):
    """Fails the run at the first non-finite loss, gradient or flow-memory entry."""

    def __init__(self) -> None:
        self.steps = 0

    def on_before_optimizer_step(self, trainer, pl_module, optimizer) -> None:
        bad = [n for n, p in pl_module.named_parameters()
               if p.grad is not None and not torch.isfinite(p.grad).all()]
        where = f"step {trainer.global_step}"
        assert not bad, f"{where}: non-finite gradient of {bad[:3]} and {len(bad[3:])} more"

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        where = f"step {trainer.global_step}, scenes {batch['scene']}"
        assert torch.isfinite(outputs["loss"]), f"{where}: loss {outputs['loss']}"
        assert torch.isfinite(pl_module.flow_memory.flow).all(), f"{where}: flow memory"
        self.steps += 1


@pytest.fixture
def one_thread():
    """Tiny tensors run faster on one thread than on two fighting over them."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.slow
def test_thousand_steps_on_degenerate_scenes_stay_finite(tmp_path: Path, one_thread):
    cfg = compose_config(
        [
            *TINY_NET,
            f"dataset.scale.num_points={N}",
            "dataset.scale.num_slots=4",
            "flow_source=noisy_gt",
            # the online flow update and consensus act from the first step
            "callbacks.online_flow_update.start_epoch=0",
            "callbacks.consensus_reweighting.warmup_epochs=0",
        ],
        tmp_path,
    )
    L.seed_everything(0)
    model = instantiate(cfg.model.module)
    strategy = [
        instantiate(cfg.callbacks[name])
        for name in ("cold_start_flow_ingest", "online_flow_update", "consensus_reweighting")
    ]
    check = AssertFinite()
    trainer = L.Trainer(
        max_steps=1000, accelerator="cpu", logger=False, enable_checkpointing=False,
        enable_progress_bar=False, enable_model_summary=False, limit_val_batches=0,
        gradient_clip_val=cfg.trainer.gradient_clip_val, callbacks=[*strategy, check],
    )
    datamodule = DegenerateDataModule(str(tmp_path), batch_size=2, min_parts=1)
    start = time.perf_counter()
    trainer.fit(model, datamodule=datamodule)
    print(f"1000 degenerate training steps: {time.perf_counter() - start:.1f} s")
    assert check.steps == trainer.global_step == 1000
    assert bool(model.flow_memory.filled.all())
    for name, param in model.named_parameters():
        assert torch.isfinite(param).all(), name
