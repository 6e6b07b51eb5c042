"""Per-pair scene-flow memory: the flow estimate that training refines online (paper Sec. 3.3).

One row per frame PAIR (an index into the dataset's ``pairs`` list of ``PairKey(scene, k,
l)``), never per scene: the authors' code kept one flow per scene, so the pairs of a scene
overwrote each other. Rows are stored in the *dataset* frame, so they stay valid under the
random rotation augmentation; :meth:`FlowMemory.read` and :meth:`FlowMemory.write` map them in
and out of a batch's augmented frame with its ``aug_rot``.

The rows are persistent buffers: a LightningModule holding a ``FlowMemory`` saves and restores
them with its checkpoints, and they move with the module's device.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from multibody.fileio import atomic_save


def _gather_from_ranks(tensor: torch.Tensor) -> torch.Tensor:
    """Concatenate ``tensor`` from every rank along dim 0 (itself when not distributed).

    All ranks must call this with the same shape (Lightning's ``DistributedSampler`` pads the
    dataset so that every rank sees batches of the same size).
    """
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return tensor
    parts = [torch.empty_like(tensor) for _ in range(dist.get_world_size())]
    dist.all_gather(parts, tensor.contiguous())
    return torch.cat(parts)


def _last_occurrence(index: torch.Tensor) -> torch.Tensor:
    """Positions (K,) of the last occurrence of each distinct value of ``index`` (M,).

    Padded distributed batches repeat pairs; keeping exactly one write per pair makes the
    result deterministic.
    """
    uniq, inverse = torch.unique(index, return_inverse=True)
    positions = torch.arange(index.numel(), device=index.device)
    last = torch.full((uniq.numel(),), -1, dtype=torch.long, device=index.device)
    return last.scatter_reduce(0, inverse, positions, reduce="amax")


class FlowMemory(torch.nn.Module):
    """Flow of every frame pair, ``flow (num_pairs, num_points, 3)`` float32, in the dataset frame.

    ``filled (num_pairs,)`` bool marks the rows written so far. With ``storage_path`` the flow
    rows live in a numpy memmap at that path (created afresh, zero-filled) instead of RAM; the
    buffer is still part of ``state_dict`` (a checkpoint holds a full copy) and moving the
    module to another device copies it there, so the memmap only saves RAM on CPU.

    Distributed training: :meth:`write` all-gathers the updates of every rank, so every rank
    holds the same memory. It is a collective call: every rank must call it at the same step
    with the same batch shape.
    """

    flow: torch.Tensor
    filled: torch.Tensor

    def __init__(self, num_pairs: int, num_points: int, storage_path: str | None = None) -> None:
        super().__init__()
        if num_pairs < 1 or num_points < 1:
            raise ValueError(
                f"FlowMemory: num_pairs and num_points must be >= 1, got {num_pairs}, {num_points}"
            )
        shape = (num_pairs, num_points, 3)
        if storage_path is None:
            flow = torch.zeros(shape)
        else:
            Path(storage_path).parent.mkdir(parents=True, exist_ok=True)
            flow = torch.from_numpy(np.memmap(storage_path, np.float32, mode="w+", shape=shape))
        self.storage_path = storage_path
        self.register_buffer("flow", flow)
        self.register_buffer("filled", torch.zeros(num_pairs, dtype=torch.bool))

    @property
    def num_pairs(self) -> int:
        return self.flow.shape[0]

    @property
    def num_points(self) -> int:
        return self.flow.shape[1]

    def _check_index(self, pair_index: torch.Tensor, what: str) -> torch.Tensor:
        if pair_index.dim() != 1 or pair_index.dtype not in (torch.int32, torch.int64):
            raise ValueError(
                f"FlowMemory.{what}: pair_index must be a (B,) integer tensor, got "
                f"{pair_index.dtype} {tuple(pair_index.shape)}"
            )
        bad = (pair_index < 0) | (pair_index >= self.num_pairs)
        if bad.any():
            raise IndexError(
                f"FlowMemory.{what}: pair_index {pair_index[bad].tolist()} out of range "
                f"[0, {self.num_pairs})"
            )
        return pair_index.to(device=self.flow.device, dtype=torch.long)

    def _check_rot(self, aug_rot: torch.Tensor, batch: int, what: str) -> torch.Tensor:
        if aug_rot.shape != (batch, 3, 3):
            raise ValueError(
                f"FlowMemory.{what}: aug_rot must be ({batch}, 3, 3) to match pair_index, "
                f"got {tuple(aug_rot.shape)}"
            )
        return aug_rot.to(self.flow)

    def is_filled(self, pair_index: torch.Tensor) -> torch.Tensor:
        """Whether each pair has been written: pair_index (B,) -> (B,) bool."""
        return self.filled[self._check_index(pair_index, "is_filled")]

    def read(self, pair_index: torch.Tensor, aug_rot: torch.Tensor) -> torch.Tensor:
        """Stored flow in the batch frame: pair_index (B,), aug_rot (B, 3, 3) -> (B, N, 3).

        Raises ``KeyError`` if any pair has never been written.
        """
        index = self._check_index(pair_index, "read")
        rot = self._check_rot(aug_rot, index.numel(), "read")
        missing = ~self.filled[index]
        if missing.any():
            raise KeyError(
                f"FlowMemory.read: pair(s) {index[missing].tolist()} were never "
                "written; fill them from a cold-start flow source first"
            )
        # Augmentation maps dataset-frame points p to R p, i.e. rows p^T to p^T R^T.
        return self.flow[index] @ rot.transpose(-1, -2)

    @torch.no_grad()
    def write(self, pair_index: torch.Tensor, flow: torch.Tensor, aug_rot: torch.Tensor) -> None:
        """Store batch-frame flow (B, N, 3) of pairs (B,) taken under aug_rot (B, 3, 3).

        Collective under distributed training (see the class docstring). Repeated pairs: the
        last one (in rank order, then batch order) wins.
        """
        index = self._check_index(pair_index, "write")
        b = index.numel()
        if flow.shape != (b, self.num_points, 3):
            raise ValueError(
                f"FlowMemory.write: flow must be ({b}, {self.num_points}, 3), "
                f"got {tuple(flow.shape)}"
            )
        if not torch.isfinite(flow).all():
            bad = (~torch.isfinite(flow)).flatten(1).any(1)
            raise ValueError(
                f"FlowMemory.write: NaN/inf flow for pair(s) {index[bad.to(index.device)].tolist()}"
            )
        rot = self._check_rot(aug_rot, b, "write")
        dataset_flow = flow.detach().to(self.flow) @ rot
        index = _gather_from_ranks(index)
        dataset_flow = _gather_from_ranks(dataset_flow)
        keep = _last_occurrence(index)
        self.flow[index[keep]] = dataset_flow[keep]
        self.filled[index[keep]] = True

    def save(self, path: str | Path) -> None:
        """Write ``state_dict`` to ``path`` atomically (temp file in its folder, then rename)."""
        atomic_save({k: v.cpu() for k, v in self.state_dict().items()}, path)

    def load(self, path: str | Path) -> None:
        """Restore from a file written by :meth:`save`; shapes must match this memory."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"FlowMemory.load: no file {path}")
        state = torch.load(path, map_location="cpu", weights_only=True)
        if set(state) != {"flow", "filled"} or state["flow"].shape != self.flow.shape:
            shapes = {k: tuple(v.shape) for k, v in state.items()}
            raise ValueError(
                f"FlowMemory.load: {path} holds {shapes}, expected flow {tuple(self.flow.shape)} "
                f"and filled ({self.num_pairs},)"
            )
        self.load_state_dict(state)
