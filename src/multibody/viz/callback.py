"""``RenderCallback``: render validation pairs during training and log them to the loggers."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.loggers import TensorBoardLogger, WandbLogger
from torch.utils.data import default_collate

from multibody.viz.render import (
    PairView,
    RenderStyle,
    figure_to_array,
    predict_views,
    save_view,
    view_colours,
)

log = logging.getLogger(__name__)


def first_pair_of_scenes(pairs: list[Any], num_scenes: int) -> list[int]:
    """Indices of the first pair of each of the first ``num_scenes`` scenes of ``pairs``
    (a dataset's list of ``PairKey``)."""
    seen: dict[str, int] = {}
    for index, key in enumerate(pairs):
        if len(seen) == num_scenes:
            break
        seen.setdefault(key.scene, index)
    return list(seen.values())


def object3d_array(points: np.ndarray, colours: np.ndarray) -> np.ndarray:
    """wandb.Object3D's point format: (N, 6) xyz + RGB in 0..255."""
    return np.concatenate([points, np.round(255 * colours)], axis=1)


class RenderCallback(L.Callback):
    """Every ``every_n_epochs`` validation epochs, render ``num_scenes`` validation pairs.

    The first pair of each of the first ``num_scenes`` scenes of the validation set is drawn
    (``multibody.viz.render``) to ``<out_dir>/epoch_<NNN>/<scene>_<k>-<l>.png`` (plus PLYs
    with ``ply``), and logged as images to TensorBoard / wandb loggers, and as
    ``wandb.Object3D`` point clouds coloured by predicted part to wandb. Rank zero only.
    """

    def __init__(
        self,
        every_n_epochs: int = 5,
        num_scenes: int = 2,
        out_dir: str | None = None,
        ply: bool = False,
        point_size: float = 4.0,
        dpi: int = 100,
        up_axis: int = 1,
    ) -> None:
        if every_n_epochs < 1:
            raise ValueError(f"RenderCallback: every_n_epochs must be >= 1, got {every_n_epochs}")
        if num_scenes < 1:
            raise ValueError(f"RenderCallback: num_scenes must be >= 1, got {num_scenes}")
        self.every_n_epochs = every_n_epochs
        self.num_scenes = num_scenes
        self.out_dir = out_dir
        self.ply = ply
        self.style = RenderStyle(point_size=point_size, dpi=dpi, up_axis=up_axis)

    def _due(self, trainer: L.Trainer) -> bool:
        return (
            not trainer.sanity_checking
            and trainer.is_global_zero
            and (trainer.current_epoch + 1) % self.every_n_epochs == 0
        )

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not self._due(trainer):
            return
        loader = trainer.val_dataloaders
        dataset = (loader[0] if isinstance(loader, list | tuple) else loader).dataset
        indices = first_pair_of_scenes(dataset.pairs, self.num_scenes)
        batch = default_collate([dataset[i] for i in indices])
        batch = {
            k: v.to(pl_module.device) if isinstance(v, torch.Tensor) else v
            for k, v in batch.items()
        }
        views = predict_views(pl_module, batch)  # forward(pc1, pc2) of docs/contracts.md
        out_dir = Path(self.out_dir or Path(trainer.default_root_dir) / "renders")
        out_dir = out_dir / f"epoch_{trainer.current_epoch:03d}"
        images = []
        for view in views:
            fig, _ = save_view(view, out_dir, self.style, self.ply)
            images.append(figure_to_array(fig))
        self._log(trainer, views, images)
        log.info("rendered %d validation pairs to %s", len(views), out_dir)

    def _log(self, trainer: L.Trainer, views: list[PairView], images: list[np.ndarray]) -> None:
        step = trainer.global_step
        for logger in trainer.loggers:
            if isinstance(logger, TensorBoardLogger):
                for view, image in zip(views, images, strict=True):
                    logger.experiment.add_image(
                        f"render/{view.name}", image, step, dataformats="HWC"
                    )
            elif isinstance(logger, WandbLogger):
                import wandb

                payload: dict[str, Any] = {"trainer/global_step": step}
                for view, image in zip(views, images, strict=True):
                    colours = view_colours(view, self.style.colormap)
                    payload[f"render/{view.name}"] = wandb.Image(image)
                    for frame, points in (("1", view.pc1), ("2", view.pc2)):
                        payload[f"points/{view.name}_frame{frame}"] = wandb.Object3D(
                            object3d_array(points, colours[f"pred{frame}"])
                        )
                logger.experiment.log(payload)
