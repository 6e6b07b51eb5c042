"""Diagnostic: optimise FREE per-point mask logits (no network) on the dynamic + smoothness
loss of 30 training pairs, and score the masks it converges to, on the cold-start and the
ground-truth flow at two smoothness weights. This separates what the objective prefers from
what the network can learn.

    .venv/bin/python scripts/probe_dynamic_loss.py [DATA_ROOT] [STEPS]
    # default data/articulated_small (written by `make data` or the demo run), 150 steps
"""

import sys
import time

import torch

from multibody.data.sapien import SapienDataModule
from multibody.geometry.kabsch import weighted_kabsch
from multibody.metrics import SegmentationMetrics
from multibody.training.losses import SmoothnessConfig, dynamic_loss

root = sys.argv[1] if len(sys.argv) > 1 else "data/articulated_small"
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 150
dm = SapienDataModule(root=root, batch_size=8)
dm.setup("fit")
ds = dm.dataset("train")
index = list(range(0, min(len(ds), 240), 8))
items = [ds[i] for i in index]
pc1 = torch.stack([torch.as_tensor(it["pc1"]) for it in items])
segm = torch.stack([torch.as_tensor(it["segm1"]) for it in items])
gt_flow = torch.stack([torch.as_tensor(it["flow"]) for it in items])
noisy_flow = torch.stack(
    [torch.as_tensor(ds.load_precomputed_flow(i, "flowstep3d"), dtype=torch.float32) for i in index]
)
smooth = SmoothnessConfig()  # the articulated/SAPIEN radii, as conf/dataset/articulated.yaml
neighbours = smooth.neighbours(pc1)  # the points are fixed: search once


def optimise(smooth_weight: float, flow: torch.Tensor, slots: int = 8) -> dict:
    torch.manual_seed(0)
    target = pc1 + flow
    logits = torch.randn(*pc1.shape[:2], slots).requires_grad_()
    opt = torch.optim.Adam([logits], lr=0.05)
    for _ in range(steps):
        masks = logits.softmax(-1)
        with torch.no_grad():
            rot, trans = weighted_kabsch(pc1, target, masks.detach().transpose(1, 2))
        seg = dynamic_loss(pc1, target, masks, rot, trans)
        loss = 10.0 * seg + smooth_weight * smooth(pc1, masks, neighbours)
        opt.zero_grad()
        loss.backward()
        opt.step()
    metric = SegmentationMetrics()
    metric.update(masks.detach(), segm, [it["scene"] for it in items], torch.tensor(index))
    return metric.compute()


t0 = time.time()
print(f"{len(index)} training pairs of {root}, {steps} Adam steps (lr 0.05) on free logits")
print("| flow | smooth weight | AP | PQ | mIoU | RI |")
print("|---|---|---|---|---|---|")
for flow_name, flow in (("cold-start (noisy)", noisy_flow), ("ground truth", gt_flow)):
    for weight in (0.01, 0.1):
        r = optimise(weight, flow)
        print(f"| {flow_name} | {weight} | "
              + " | ".join(f"{100 * r[k]:.1f}" for k in ("AP", "PQ", "mIoU", "RI")) + " |",
              flush=True)  # fmt: skip
print(f"wall {time.time() - t0:.0f} s")
