"""Diagnostic: where the motion head's rotation error comes from, with ground-truth masks.

The untrained network (conf/model/net/epn.yaml, seed 0) reads each part's rotation from
frame 1 to three versions of frame 2, all with the ground-truth parts as masks:

- ``rigid``: frame 1 itself, rotated as a whole by a random rotation (same points, one motion);
- ``articulated``: frame 1 moved by its ground-truth flow (same points, each part its own motion);
- ``pair``: the dataset's frame 2 (the object resampled, as in training).

The mean angular error per part against the Kabsch rotation of the ground-truth motion is
printed for each, beside that of predicting the identity.

    .venv/bin/python scripts/probe_motion_features.py [DATA_ROOT] [BATCHES]
"""

import sys

import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from multibody.data.sapien import SapienDataModule
from multibody.geometry.kabsch import weighted_kabsch
from multibody.geometry.rotations import geodesic_angle, project_to_so3
from multibody.reproduce.motion_probe import gt_masks

root = sys.argv[1] if len(sys.argv) > 1 else "data/articulated_small"
num_batches = int(sys.argv[2]) if len(sys.argv) > 2 else 4
num_slots = 8
cfg = OmegaConf.create(
    {
        "dataset": {"scale": {"radius": 0.2, "num_slots": num_slots}},
        "net": OmegaConf.load("conf/model/net/epn.yaml"),
    }
)
torch.manual_seed(0)
net = instantiate(cfg.net).eval()
dm = SapienDataModule(root=root, batch_size=8)
dm.setup("fit")
errors: dict[str, list[torch.Tensor]] = {"rigid": [], "articulated": [], "pair": [], "identity": []}


def part_rotation_errors(pc1, pc2, masks1, masks2, target, present):
    """Degrees between the head's per-part rotation and ``target`` (B, S, 3, 3), parts present."""
    feats1, feats2 = net.backbone(torch.cat([pc1, pc2])).feats.chunk(2)
    rot = net.motion_head(pc1, pc2, feats1, feats2, masks1, masks2)["rot"]
    return geodesic_angle(rot, target)[present].rad2deg()


with torch.no_grad():
    for i, batch in enumerate(dm.train_dataloader()):
        if i == num_batches:
            break
        pc1, flow = batch["pc1"], batch["flow"]
        masks1 = gt_masks(batch["segm1"], num_slots)
        masks2 = gt_masks(batch["segm2"], num_slots)
        present = masks1.sum(1) > 0
        kabsch, _ = weighted_kabsch(pc1, pc1 + flow, masks1.transpose(1, 2))
        whole = project_to_so3(torch.randn(pc1.shape[0], 3, 3))
        errors["rigid"].append(part_rotation_errors(
            pc1, pc1 @ whole.transpose(1, 2), masks1, masks1,
            whole[:, None].expand_as(kabsch), present))  # fmt: skip
        errors["articulated"].append(part_rotation_errors(
            pc1, pc1 + flow, masks1, masks1, kabsch, present))  # fmt: skip
        errors["pair"].append(part_rotation_errors(
            pc1, batch["pc2"], masks1, masks2, kabsch, present))  # fmt: skip
        errors["identity"].append(geodesic_angle(kabsch, torch.eye(3).expand_as(kabsch))[
            present].rad2deg())  # fmt: skip
for name, values in errors.items():
    degrees = torch.cat(values)
    print(f"{name:12s} mean rotation error {degrees.mean():.1f} deg over {len(degrees)} parts")
