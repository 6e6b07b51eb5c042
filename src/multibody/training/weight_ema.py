"""An exponential moving average of the network's weights, for validation, test and checkpoints."""

from __future__ import annotations

from typing import Any

import lightning as L
import torch

#: key of the callback's own entry in a checkpoint
CHECKPOINT_KEY = "weight_ema"


class WeightEMA(L.Callback):
    """Evaluates and checkpoints an exponential moving average of ``pl_module.net``'s parameters.

    The average starts as the weights after optimizer step ``start_step + 1``; after each later
    step, ``average <- d average + (1 - d) theta`` with ``d = min(decay, (1 + n) / (10 + n))``
    for the n-th update, so the first averages are not dominated by the early weights. Training
    (the optimizer, the online flow update and the consensus, which read the network during
    steps) runs on the current weights ``theta``; validation runs on the average once there is
    one, so checkpoint selection sees it, and the ``state_dict`` of every checkpoint that
    Lightning writes with callback state (not ``save_weights_only`` ones) holds the average
    (what ``trainer.test``, ``eval.py`` and ``multibody.load`` read), with ``theta`` and the
    update count under ``"weight_ema"`` so that a resumed run continues both. After fit the
    module holds the average.

    Only parameters are averaged: the network's buffers are fixed tables (anchors, kernels) and
    the module's flow memory is training state, not weights.
    """

    def __init__(self, decay: float = 0.98, start_step: int = 0) -> None:
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"WeightEMA decay must be in [0, 1), got {decay}")
        if start_step < 0:
            raise ValueError(f"WeightEMA start_step must be >= 0, got {start_step}")
        self.decay = decay
        self.start_step = start_step
        self.updates = 0
        self.average: dict[str, torch.Tensor] | None = None
        # the current weights while the module holds the average (validation, after fit)
        self._stashed: dict[str, torch.Tensor] | None = None
        self._last_step = 0

    @staticmethod
    def _parameters(pl_module: L.LightningModule) -> dict[str, torch.nn.Parameter]:
        return dict(pl_module.net.named_parameters())

    def _copy_into(self, pl_module: L.LightningModule, values: dict[str, torch.Tensor]) -> None:
        with torch.no_grad():
            for name, param in self._parameters(pl_module).items():
                param.copy_(values[name])

    def _current(self, pl_module: L.LightningModule) -> dict[str, torch.Tensor]:
        return {name: p.detach().clone() for name, p in self._parameters(pl_module).items()}

    def _hold_average(self, pl_module: L.LightningModule) -> None:
        if self.average is None or self._stashed is not None:
            return
        self._stashed = self._current(pl_module)
        self._copy_into(pl_module, self.average)

    def _release_average(self, pl_module: L.LightningModule) -> None:
        if self._stashed is None:
            return
        self._copy_into(pl_module, self._stashed)
        self._stashed = None

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if stage == "fit" and not isinstance(getattr(pl_module, "net", None), torch.nn.Module):
            raise TypeError(
                f"WeightEMA averages the weights of pl_module.net, and "
                f"{type(pl_module).__name__} has no network there"
            )

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # a second fit with this callback continues from the current weights, not the average
        self._release_average(pl_module)
        if self.average is not None:
            # restored before the strategy moved (or converted) the module: follow it
            params = self._parameters(pl_module)
            self.average = {name: value.to(params[name]) for name, value in self.average.items()}

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
        batch_idx: int,
    ) -> None:
        # once per optimizer step (a step can span several batches with gradient accumulation)
        step = trainer.global_step
        if step <= self.start_step or step == self._last_step:
            return
        self._last_step = step
        if self.average is None:
            self.average = self._current(pl_module)
        else:
            weight = min(self.decay, (1 + self.updates) / (10 + self.updates))
            with torch.no_grad():
                for name, param in self._parameters(pl_module).items():
                    self.average[name].lerp_(param.detach(), 1.0 - weight)
        self.updates += 1

    def on_validation_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.state.fn == "fit":
            self._hold_average(pl_module)

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.state.fn == "fit":
            self._release_average(pl_module)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # after fit the module keeps the average; the stash still holds the current weights for
        # a checkpoint written after this (a resumed run continues from them)
        self._hold_average(pl_module)

    def on_save_checkpoint(
        self, trainer: L.Trainer, pl_module: L.LightningModule, checkpoint: dict[str, Any]
    ) -> None:
        if self.average is None:
            return
        current = self._stashed if self._stashed is not None else self._current(pl_module)
        state = checkpoint["state_dict"]
        for name, value in self.average.items():
            state[f"net.{name}"] = value.clone()
        checkpoint[CHECKPOINT_KEY] = {
            "current": {name: value.clone() for name, value in current.items()},
            "updates": self.updates,
            "decay": self.decay,
        }

    def on_load_checkpoint(
        self, trainer: L.Trainer, pl_module: L.LightningModule, checkpoint: dict[str, Any]
    ) -> None:
        """Resume: the module was loaded with the average; put the current weights back.

        Lightning calls this in test, validate and predict too: there the average stays. A
        checkpoint written without an average (by another run, or before the first update)
        leaves the average to start at the next update."""
        if trainer.state.fn != "fit":
            return
        self._stashed = None
        saved = checkpoint.get(CHECKPOINT_KEY)
        if saved is None:
            self.average, self.updates = None, 0
            return
        self.average = self._current(pl_module)
        self.updates = int(saved["updates"])
        self._copy_into(pl_module, saved["current"])
