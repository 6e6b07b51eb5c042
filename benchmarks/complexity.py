"""Parameters and FLOPs of MultibodyNet for one 512-point frame pair (radius 0.2, 8 slots).

Usage: python benchmarks/complexity.py [--config epn] [--points 512]
FLOPs are counted by torch.utils.flop_counter.FlopCounterMode (matmul-type ops, 2 per MAC) on
one forward pass. Prints the authors' stack (epn_authors.yaml) for comparison; the last line
is JSON for the chosen config with ``params`` and ``gflops``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import hydra
import torch
from omegaconf import OmegaConf
from torch.utils.flop_counter import FlopCounterMode

CONF = Path(__file__).resolve().parents[1] / "conf" / "model" / "net"


def build(name: str, radius: float, num_slots: int) -> torch.nn.Module:
    """Instantiate ``conf/model/net/<name>.yaml`` with the given dataset scale."""
    node = OmegaConf.load(CONF / f"{name}.yaml")
    scale = {"radius": radius, "num_slots": num_slots, "neighbor_spread": 1}
    return hydra.utils.instantiate(OmegaConf.create({"dataset": {"scale": scale}, "net": node}).net)


def measure(name: str, points: int, radius: float, num_slots: int) -> dict:
    torch.manual_seed(0)
    net = build(name, radius, num_slots)
    gen = torch.Generator().manual_seed(0)
    pc1, pc2 = (torch.rand(1, points, 3, generator=gen) for _ in range(2))
    counter = FlopCounterMode(display=False)
    with counter:
        net(pc1, pc2)
    per_module = counter.get_flop_counts()
    return {
        "config": name,
        "params": sum(p.numel() for p in net.parameters()),
        "gflops": counter.get_total_flops() / 1e9,
        "backbone_gflops": sum(per_module["MultibodyNet.backbone"].values()) / 1e9,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="epn")
    parser.add_argument("--points", type=int, default=512)
    parser.add_argument("--radius", type=float, default=0.2)
    parser.add_argument("--slots", type=int, default=8)
    args = parser.parse_args()
    torch.set_num_threads(2)
    for ref in ("epn_authors", "pointconv", "epn_global"):
        if ref != args.config:
            print("reference:", json.dumps(measure(ref, args.points, args.radius, args.slots)))
    print(json.dumps(measure(args.config, args.points, args.radius, args.slots)))


if __name__ == "__main__":
    main()
