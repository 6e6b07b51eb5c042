"""Diagnostic: train the motion head (with the backbone) on GROUND-TRUTH masks and GT-flow
Kabsch targets, and print its rotation error, the error floor of snapping to the nearest of
the 60 anchors, and top-1 accuracy over the anchors.

    .venv/bin/python scripts/probe_motion_head.py [DATA_ROOT]   # default data/articulated_small
"""

import sys
import time

import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from multibody.data.sapien import SapienDataModule
from multibody.geometry.kabsch import weighted_kabsch
from multibody.geometry.rotations import geodesic_angle
from multibody.geometry.so3 import icosahedral_group, nearest_anchor
from multibody.training.losses import motion_loss, rotation_classification_loss

torch.manual_seed(0)
cfg = OmegaConf.create(
    {
        "dataset": {"scale": {"radius": 0.2, "num_slots": 8}},
        "net": OmegaConf.load("conf/model/net/epn.yaml"),
    }
)
net = instantiate(cfg.net)
dm = SapienDataModule(
    root=sys.argv[1] if len(sys.argv) > 1 else "data/articulated_small", batch_size=8
)
dm.setup("fit")
opt = torch.optim.Adam(net.parameters(), lr=1e-3)
G = icosahedral_group()
it = iter(dm.train_dataloader())
t0 = time.time()
for step in range(120):
    try:
        b = next(it)
    except StopIteration:
        it = iter(dm.train_dataloader())
        b = next(it)
    both = torch.cat([b["pc1"], b["pc2"]])
    bo = net.backbone(both)
    f1, f2 = bo.feats.chunk(2)
    lab1 = torch.nn.functional.one_hot(b["segm1"] - 1, 8).float()
    lab2 = torch.nn.functional.one_hot(b["segm2"] - 1, 8).float()
    out = net.motion_head(b["pc1"], b["pc2"], f1, f2, lab1, lab2)
    R, t = weighted_kabsch(b["pc1"], b["pc1"] + b["flow"], lab1.transpose(1, 2))
    rot, trans = motion_loss(out["rot"], out["trans"], R, b["pc1"], b["pc1"] + b["flow"], lab1)
    ce = rotation_classification_loss(out["rot_logits"], R, lab1)
    loss = rot + trans + ce
    opt.zero_grad()
    loss.backward()
    opt.step()
    if step % 20 == 0 or step == 119:
        mass = lab1.sum(1) > 0
        err = geodesic_angle(out["rot"], R)[mass].mean() * 57.3
        snap = geodesic_angle(G[nearest_anchor(R)], R)[mass].mean() * 57.3
        acc = (out["rot_logits"].argmax(-1) == nearest_anchor(R))[mass].float().mean()
        print(
            step,
            f"rot_err {err:.1f} deg, nearest-anchor floor {snap:.1f} deg, top1 {acc:.2f}, "
            f"ce {ce:.2f}, {time.time() - t0:.0f}s",
            flush=True,
        )
