"""``python -m multibody.viz RUN_DIR_OR_CKPT --scene ID [--out DIR] [--split test]``.

Loads the checkpoint (a run directory's best checkpoint, or ``--which last | tested``), rebuilds the
run's network and dataset from the config stored in it (``multibody_config``), runs the
network on every frame pair of scene ``ID`` and writes, per pair, ``<scene>_<k>-<l>.png``
(both frames by predicted part with motion arrows, and by ground truth) and four coloured
PLY files, by default into ``<run_dir>/viz``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hydra.utils import instantiate
from torch.utils.data import default_collate

from multibody.export import (
    CHECKPOINT_CHOICES,
    CONFIG_KEY,
    build_net,
    net_state_dict,
    read_checkpoint,
    resolve_checkpoint,
)
from multibody.viz.render import RenderStyle, predict_views, save_view


def scene_pairs(pairs: list, scene: str, split: str) -> list[int]:
    """Indices of the pairs (``PairKey`` list) of ``scene``; names the known scenes if none."""
    indices = [i for i, key in enumerate(pairs) if key.scene == scene]
    if not indices:
        scenes = sorted({key.scene for key in pairs})
        shown = ", ".join(scenes[:10]) + (" ..." if len(scenes) > 10 else "")
        raise ValueError(f"--scene {scene!r} is not in the {split} split; its scenes: {shown}")
    return indices


def default_out_dir(checkpoint: Path) -> Path:
    """``<run_dir>/viz`` for ``<run_dir>/checkpoints/x.ckpt``, else next to the checkpoint."""
    folder = checkpoint.parent
    return (folder.parent if folder.name == "checkpoints" else folder) / "viz"


def visualise_scene(
    checkpoint: str | Path,
    scene: str,
    out: str | Path | None = None,
    split: str = "test",
    which: str = "best",
    root: str | None = None,
    point_size: float = RenderStyle.point_size,
    dpi: int = RenderStyle.dpi,
    ply: bool = True,
) -> list[Path]:
    """Render every pair of ``scene`` of ``split`` with the checkpoint's network; returns the
    written files. ``root`` replaces the stored dataset root (data moved since training); the
    view is upright along the run's ``dataset.scale.up_axis``."""
    path = resolve_checkpoint(checkpoint, which)
    ckpt = read_checkpoint(path)
    config = ckpt[CONFIG_KEY]
    net = build_net(config["model"]["net"], net_state_dict(ckpt["state_dict"]))
    overrides = {"root": root} if root is not None else {}
    datamodule = instantiate(config["dataset"]["datamodule"], **overrides)
    dataset = datamodule.dataset(split)
    batch = default_collate([dataset[i] for i in scene_pairs(dataset.pairs, scene, split)])
    up_axis = int(config["dataset"]["scale"].get("up_axis", RenderStyle.up_axis))
    style = RenderStyle(point_size=point_size, dpi=dpi, up_axis=up_axis)
    out_dir = Path(out) if out is not None else default_out_dir(path)
    views = predict_views(net, batch)
    return [p for view in views for p in save_view(view, out_dir, style, ply)[1]]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m multibody.viz", description="Render a scene's predicted parts and motions."
    )
    parser.add_argument("checkpoint", help="a train.py run directory or checkpoint (.ckpt)")
    parser.add_argument("--scene", required=True, help="scene id in the split, e.g. 000006")
    parser.add_argument("--out", default=None, help="output folder (default <run_dir>/viz)")
    parser.add_argument("--split", default="test", choices=("train", "val", "test"))
    parser.add_argument("--which", default="best", choices=CHECKPOINT_CHOICES)
    parser.add_argument("--root", default=None, help="dataset root, if moved since training")
    parser.add_argument("--no-ply", action="store_true", help="write PNGs only")
    parser.add_argument("--point-size", type=float, default=RenderStyle.point_size)
    parser.add_argument("--dpi", type=int, default=RenderStyle.dpi)
    args = parser.parse_args(argv)
    try:
        paths = visualise_scene(
            args.checkpoint, args.scene, args.out, args.split, args.which, args.root,
            args.point_size, args.dpi, not args.no_ply,
        )
    except (ValueError, FileNotFoundError) as err:  # DataFormatError is a ValueError
        parser.error(str(err))  # a one-line message and exit status 2, not a traceback
    for path in paths:
        print(path)
