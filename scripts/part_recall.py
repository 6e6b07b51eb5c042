"""Diagnostic: which ground-truth parts a run's checkpoint finds, per category, for parts that
have a twin in their object (another part of about the same size and shape: two temples, two
knobs, two doors) and for those that do not: the numbers behind docs/findings.md, session 9.

    .venv/bin/python scripts/part_recall.py RUN_DIR SPLIT [--which best|last]
        [--max-pairs 400] [--root-dir .] [--split-components RADIUS]

A part is found when a predicted segment (argmax slot) overlaps it with IoU >= 0.5, as a true
positive of the metrics. Twins: point counts within a factor 1.43 and the three standard
deviations along the principal axes within 25 % (+0.005) of each other. With
``--split-components`` the masks go through ``split_disconnected_slots`` at that radius first.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf
from torch.utils.data import DataLoader, Subset

from multibody.export import resolve_checkpoint
from multibody.geometry import split_disconnected_slots


def principal_spread(points: np.ndarray) -> np.ndarray:
    """Sorted standard deviations (3,) of points (M, 3) along their principal axes."""
    centred = points - points.mean(axis=0)
    return np.sqrt(np.clip(np.linalg.eigvalsh(centred.T @ centred / len(points)), 0, None))


def has_twin(points: np.ndarray, segm: np.ndarray, label: int) -> bool:
    """Whether another part of the frame is about as large and shaped as part ``label``."""
    mine, count = principal_spread(points[segm == label]), (segm == label).sum()
    for other in np.unique(segm):
        if other == label:
            continue
        ratio = (segm == other).sum() / count
        spread = principal_spread(points[segm == other])
        if 0.7 < ratio < 1.43 and np.all(np.abs(spread - mine) < 0.25 * mine + 0.005):
            return True
    return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("split", choices=["train", "val", "test"])
    parser.add_argument("--which", default="best", choices=["last", "best"])
    parser.add_argument("--max-pairs", type=int, default=400)
    parser.add_argument("--root-dir", type=Path, default=Path("."))
    parser.add_argument("--split-components", type=float, default=None, metavar="RADIUS")
    args = parser.parse_args()

    cfg = OmegaConf.load(args.run_dir / ".hydra" / "config.yaml")
    root = args.root_dir.resolve()
    cfg.paths = {"root_dir": str(root), "data_dir": str(root / "data"),
                 "log_dir": str(root / "logs"), "output_dir": str(args.run_dir)}
    datamodule = instantiate(cfg.dataset.datamodule)
    datamodule.prepare_data()
    datamodule.setup("fit")
    datamodule.setup("test")
    net = instantiate(cfg.model.net)
    ckpt = torch.load(resolve_checkpoint(args.run_dir, args.which), map_location="cpu",
                      weights_only=False)
    net.load_state_dict({k[len("net."):]: v for k, v in ckpt["state_dict"].items()
                         if k.startswith("net.")})
    net.eval()
    categories_file = Path(cfg.dataset.datamodule.root) / "mbs-sapien" / "categories.json"
    categories = json.loads(categories_file.read_text()) if categories_file.is_file() else {}
    dataset = datamodule.dataset(args.split)
    found: dict[tuple[str, str], list[bool]] = defaultdict(list)
    with torch.no_grad():
        for batch in DataLoader(Subset(dataset, range(min(args.max_pairs, len(dataset)))),
                                batch_size=8):
            masks = net(batch["pc1"], batch["pc2"])["masks1"]
            if args.split_components is not None:
                masks = split_disconnected_slots(batch["pc1"], masks, args.split_components)
            pred = masks.argmax(-1).numpy()
            for points, segm, hard, scene in zip(batch["pc1"].numpy(), batch["segm1"].numpy(),
                                                 pred, batch["scene"], strict=True):
                for label in np.unique(segm):
                    part = segm == label
                    best = max((part & (hard == s)).sum() / (part | (hard == s)).sum()
                               for s in np.unique(hard[part]))
                    kind = "twin" if has_twin(points, segm, label) else "single"
                    found[(categories.get(scene, "all"), kind)].append(best >= 0.5)
    for (category, kind), hits in sorted(found.items()):
        print(f"{category:16s} {kind:6s} parts {len(hits):4d} found {np.mean(hits):.2f}")


if __name__ == "__main__":
    main()
