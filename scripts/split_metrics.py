"""Diagnostic: segmentation metrics of a training run's checkpoint on any split (train
included, which train.py never tests), and how many slots its hard masks use per frame
against the ground-truth part count: the numbers behind docs/findings.md's "train AP" and
"slots used".

    .venv/bin/python scripts/split_metrics.py RUN_DIR SPLIT [--which last|best]
        [--max-pairs 96] [--root-dir .]

RUN_DIR is a train.py output directory (its ``.hydra/config.yaml`` and ``checkpoints/``);
``--root-dir`` stands in for ``paths.root_dir``, which the saved config leaves to Hydra.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf
from torch.utils.data import DataLoader, Subset

from multibody.export import resolve_checkpoint
from multibody.metrics import SegmentationMetrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("split", choices=["train", "val", "test"])
    parser.add_argument("--which", default="last", choices=["last", "best"])
    parser.add_argument("--max-pairs", type=int, default=96)
    parser.add_argument("--root-dir", type=Path, default=Path("."))
    args = parser.parse_args()

    cfg = OmegaConf.load(args.run_dir / ".hydra" / "config.yaml")
    root = args.root_dir.resolve()
    cfg.paths = {"root_dir": str(root), "data_dir": str(root / "data"),
                 "log_dir": str(root / "logs"), "output_dir": str(args.run_dir)}
    datamodule = instantiate(cfg.dataset.datamodule)
    datamodule.prepare_data()
    datamodule.setup("fit")
    net = instantiate(cfg.model.net)
    ckpt = torch.load(resolve_checkpoint(args.run_dir, args.which), map_location="cpu",
                      weights_only=False)
    net.load_state_dict({k[len("net."):]: v for k, v in ckpt["state_dict"].items()
                         if k.startswith("net.")})
    net.eval()
    dataset = datamodule.dataset(args.split)
    subset = Subset(dataset, range(min(args.max_pairs, len(dataset))))
    metric, used, parts = SegmentationMetrics(), [], []
    with torch.no_grad():
        for batch in DataLoader(subset, batch_size=8):
            masks = net(batch["pc1"], batch["pc2"])["masks1"]
            metric.update(masks, batch["segm1"], list(batch["scene"]),
                          frame_index=batch["pair_index"])
            used += [len(torch.unique(m)) for m in masks.argmax(-1)]
            parts += [len(torch.unique(s)) for s in batch["segm1"]]
    results = {k: round(100 * float(v), 1) for k, v in metric.compute().items()
               if k in ("AP", "PQ", "mIoU", "RI")}
    print(f"{args.split} ({len(subset)} pairs, {args.which} checkpoint): {results}")
    print(f"slots used per frame {sum(used) / len(used):.2f}, "
          f"ground-truth parts {sum(parts) / len(parts):.2f}")


if __name__ == "__main__":
    main()
