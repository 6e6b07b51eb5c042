"""``python -m multibody.segment A B --out parts.ply [--model pretrained]``.

Segments a pair of point clouds (``.npy``, ``.ply``, ``.pcd``, ... : :mod:`multibody.pointclouds`)
into rigidly moving parts with a trained model (``pretrained``, the model shipped with the
package, or an export file, checkpoint or run directory) and writes

- ``OUT`` (``parts.ply``): frame 1 coloured by part;
- ``<stem>.frame2.ply``: frame 2 coloured alike (a part keeps its colour across frames);
- ``<stem>.json``: per part of frame 1 its point count and motion ``p' = R p + t`` to frame
  2, in the input's units, and the scale factor the pair was normalised by;
- ``<stem>.npz``: ``labels1``, ``labels2`` and the refined scene flow ``flow`` of frame 1.

Clouds of any size run at the model's point count (farthest point sampling, labels carried
back to every point by nearest neighbour); ``--flow F.npy`` refines a cold-start flow of your
own instead of the built-in estimator's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from multibody.api import load
from multibody.export import CHECKPOINT_CHOICES
from multibody.pointclouds import SUFFIXES, read_points


def part_colours(labels1: np.ndarray, labels2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RGB colours (N, 3), (M, 3) in [0, 1]: one colour a label, the same in both frames."""
    from multibody.viz.render import palette  # matplotlib: only when writing files

    colours = palette(int(max(labels1.max(), labels2.max())) + 1)
    return colours[labels1], colours[labels2]


def part_summary(out: dict[str, np.ndarray], labels_key: str) -> list[dict[str, Any]]:
    """Point count and motion of every part of frame 1 that holds points."""
    labels = out[labels_key]
    rot_key, trans_key = ("part_rot1", "part_trans1") if labels_key == "part_labels1" else (
        "rot", "trans")
    parts = []
    for part in np.unique(labels):
        parts.append({"label": int(part), "points": int((labels == part).sum()),
                      "rot": out[rot_key][part].tolist(), "trans": out[trans_key][part].tolist()})
    return parts


def write_outputs(
    out_path: Path, pc1: np.ndarray, pc2: np.ndarray, out: dict[str, np.ndarray], model: str
) -> list[Path]:
    """Write the files of the module docstring; returns their paths."""
    from multibody.viz.render import write_ply

    key = "part_labels" if "part_labels1" in out else "labels"
    labels1, labels2 = out[f"{key}1"], out[f"{key}2"]
    colours1, colours2 = part_colours(labels1, labels2)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    frame2 = out_path.with_name(f"{out_path.stem}.frame2.ply")
    summary = out_path.with_suffix(".json")
    arrays = out_path.with_suffix(".npz")
    write_ply(out_path, pc1, colours1)
    write_ply(frame2, pc2, colours2)
    summary.write_text(json.dumps({
        "model": model,
        "scale_factor": float(out["scale_factor"]),
        "points": [len(pc1), len(pc2)],
        "sampled_points": int(len(out["sample1"])),
        "parts": part_summary(out, f"{key}1"),
    }, indent=2))
    np.savez(arrays, labels1=labels1, labels2=labels2, flow=out["flow"])
    return [out_path, frame2, summary, arrays]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m multibody.segment",
                                     description="Segment a point-cloud pair into moving parts.")
    parser.add_argument("frame1", help=f"first frame ({', '.join(SUFFIXES)})")
    parser.add_argument("frame2", help="second frame, same formats")
    parser.add_argument("--out", default="parts.ply", help="coloured PLY of frame 1 to write")
    parser.add_argument("--model", default="pretrained",
                        help="'pretrained', an export file, a checkpoint or a run directory")
    parser.add_argument("--which", choices=CHECKPOINT_CHOICES, default="best",
                        help="checkpoint of a run directory")
    parser.add_argument("--flow", help="a cold-start flow of frame 1 (.npy, (N, 3))")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)
    out_path = Path(args.out)
    if out_path.suffix != ".ply":
        parser.error(f"--out must be a .ply path, got {out_path}")
    try:
        pc1, pc2 = read_points(args.frame1), read_points(args.frame2)
        flow = None
        if args.flow:
            flow = read_points(args.flow)  # an (N, 3) array, checked as a cloud's points are
            if flow.shape != pc1.shape:
                raise ValueError(f"{args.flow}: the flow must be (N, 3) = {pc1.shape} like "
                                 f"{args.frame1}, got {flow.shape}")
        segmenter = load(args.model, device=args.device, which=args.which)
        out = segmenter.segment(pc1, pc2, flow=flow)
    except (ValueError, FileNotFoundError) as err:
        parser.error(str(err))  # a one-line message and exit status 2, not a traceback
    paths = write_outputs(out_path, pc1, pc2, out, args.model)
    parts = json.loads(paths[2].read_text())["parts"]
    sizes = ", ".join(str(p["points"]) for p in parts)
    print(f"frame 1: {len(parts)} parts ({sizes} points); wrote {', '.join(map(str, paths))}")


if __name__ == "__main__":
    main()
