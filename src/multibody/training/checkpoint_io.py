"""Checkpoint helpers: atomic Lightning checkpoint writes (``conf/trainer/default.yaml`` plugs
:class:`AtomicCheckpointIO` in), the generator states a resume needs, and config diffs.

Lightning's ``TorchCheckpointIO`` writes local files through an fsspec transaction whose temp
file lives in the system temp folder: when that is another file system, the final move is a
copy, and a kill during it leaves a truncated ``last.ckpt`` that the next ``ckpt_path=last``
cannot load. This plugin writes next to the target and renames instead.
"""

from __future__ import annotations

import inspect
from typing import Any

import torch
from hydra.utils import get_object
from lightning.fabric.plugins.io.torch_io import TorchCheckpointIO
from lightning.fabric.utilities.types import _PATH

from multibody.export import is_retired
from multibody.fileio import atomic_save


class AtomicCheckpointIO(TorchCheckpointIO):
    """``TorchCheckpointIO`` whose saves go through :func:`multibody.fileio.atomic_save`."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: _PATH, storage_options: Any | None = None
    ) -> None:
        if storage_options is not None:
            raise TypeError(
                f"{type(self).__name__} takes no storage_options, got {storage_options!r}"
            )
        atomic_save(checkpoint, path)


def rng_state() -> dict[str, Any]:
    """torch's global generator states (CPU, and every CUDA device once CUDA is initialised).

    Lightning restores weights, optimiser, scheduler, loops and the loader position but not
    these, so anything random in a training step (dropout, say) would diverge after a resume.
    Tensors only, so the checkpoint still loads with ``torch.load(weights_only=True)``.
    """
    state: dict[str, Any] = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict[str, Any]) -> None:
    """Set the generators saved by :func:`rng_state` (CUDA ones only where CUDA is in use)."""
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available() and torch.cuda.is_initialized():
        torch.cuda.set_rng_state_all(state["cuda"])


def target_defaults(node: dict) -> dict[str, Any]:
    """The keyword defaults of the callable a config node's ``_target_`` names ({} if none)."""
    target = node.get("_target_")
    if not isinstance(target, str):
        return {}
    try:
        signature = inspect.signature(get_object(target))
    except (ImportError, AttributeError, ValueError, TypeError):
        return {}
    return {name: p.default for name, p in signature.parameters.items()
            if p.default is not inspect.Parameter.empty}  # fmt: skip


def config_differences(saved: Any, current: Any, prefix: str) -> list[str]:
    """Readable differences between two resolved config nodes: ``"key: saved X, current Y"``.

    Nested dicts are compared key by key (a key present on one side only shows as missing);
    anything else by equality. A key that the saved node lacks but whose current value is
    the default of the node's ``_target_`` is no difference: an option added after the
    checkpoint was written, left as the code it was written by behaved. Nor is a saved
    option since removed, at the value that left it off (``multibody.export.RETIRED_OPTIONS``).
    """
    if isinstance(saved, dict) and isinstance(current, dict):
        saved = {key: value for key, value in saved.items() if not is_retired(saved, key)}
        defaults = target_defaults(current)
        return [
            line
            for key in sorted(set(saved) | set(current), key=str)
            if key in saved or key not in defaults or defaults[key] != current[key]
            for line in config_differences(
                saved.get(key, MISSING), current.get(key, MISSING), f"{prefix}.{key}"
            )
        ]
    if saved == current:
        return []
    return [f"{prefix}: checkpoint {saved!r}, current {current!r}"]


class _Missing:
    def __repr__(self) -> str:
        return "<missing>"


#: stands for a key that one of the two configs in :func:`config_differences` lacks
MISSING = _Missing()
