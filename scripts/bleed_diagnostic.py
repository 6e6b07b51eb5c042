"""Diagnostic: does a trained network keep the points whose cold-start flow bled across a part
boundary (``FlowNoise.bleed_radius``) in their own part's slot? (docs/findings.md, session 23)

    .venv/bin/python scripts/bleed_diagnostic.py RUN_DIR --reference BLEED_ONLY_ROOT
        [--split train] [--which best] [--max-pairs 192] [--root-dir .]

``--reference`` is the run's data generated again with every flow error but the bleed set to
zero (same seed and scenes, ``noise.smooth_sigma=0 noise.smooth_relative=0
noise.jitter_sigma=0 noise.outlier_fraction=0``: those draws do not depend on the values, so
the scenes and the bled regions are the same). Its flow differs from the ground truth exactly
on the bled points. Per pair, each part's slot is the most common argmax slot of its points
that did not bleed; the script prints how often a bled point has its part's slot (the
consensus should keep it there) against how often the other points do.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from multibody.data.sapien import SapienDataset
from multibody.export import load_network, run_dataset


def kept_with_part(slots: np.ndarray, parts: np.ndarray, bled: np.ndarray) -> np.ndarray:
    """slots, parts: (N,) argmax slot and ground-truth part; bled: (N,) bool. (N,) bool: the
    point has its part's slot (the mode over the part's points that did not bleed); a part all
    of whose points bled has no slot, and its points count as not kept."""
    kept = np.zeros(len(slots), dtype=bool)
    for part in np.unique(parts):
        clean = slots[(parts == part) & ~bled]
        if len(clean):
            members = parts == part
            kept[members] = slots[members] == np.bincount(clean).argmax()
    return kept


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--reference", type=Path, required=True)
    parser.add_argument("--split", default="train", choices=["train", "val", "test"])
    parser.add_argument("--which", default="best", choices=["last", "best"])
    parser.add_argument("--max-pairs", type=int, default=192)
    parser.add_argument("--root-dir", type=Path, default=Path("."))
    args = parser.parse_args(argv)

    net, _ = load_network(args.run_dir, args.which)
    dataset = run_dataset(args.run_dir, args.split, args.root_dir)
    reference = SapienDataset(args.reference, subset=dataset.folder.name, split=args.split,
                              flow_method=dataset.flow_method, num_points=dataset.num_points,
                              view_pairs=dataset.view_pairs)  # fmt: skip
    subset = Subset(dataset, range(min(args.max_pairs, len(dataset))))
    kept_bled, kept_rest = [], []
    with torch.no_grad():
        for batch in DataLoader(subset, batch_size=8):
            slots = net(batch["pc1"], batch["pc2"])["masks1"].argmax(-1).numpy()
            for row, index in enumerate(batch["pair_index"].tolist()):
                item = reference.load_pair(index)
                if not np.array_equal(item["pc1"], batch["pc1"][row].numpy()):
                    raise ValueError(f"{args.reference}: pair {index} ({reference.pairs[index]}) "
                                     "holds other points than the run's data; generate the "
                                     "reference with the run's seed and scenes")
                flow = reference.load_precomputed_flow(index)
                error = np.linalg.norm(flow - item["flow"], axis=1)
                bled = error > 1e-5
                kept = kept_with_part(slots[row], item["segm1"], bled)
                kept_bled.append(kept[bled])
                kept_rest.append(kept[~bled])
    bled_kept, rest_kept = np.concatenate(kept_bled), np.concatenate(kept_rest)
    total = len(bled_kept) + len(rest_kept)
    print(f"{args.run_dir} {args.split} ({len(subset)} pairs, {args.which} checkpoint): "
          f"{len(bled_kept) / total:.3f} of the points bled; with their part's slot: "
          f"bled {bled_kept.mean():.3f}, the rest {rest_kept.mean():.3f}")


if __name__ == "__main__":
    main()
