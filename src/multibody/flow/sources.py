"""Cold-start scene-flow sources: the flow a pair starts from before training refines it.

Every source is called as ``source(batch, dataset) -> (B, N, 3)``: the flow of ``batch["pc1"]``
towards frame 2, in the batch's (augmented) frame. ``dataset`` is the ``PairDataset`` the batch
came from (see ``docs/contracts.md``). Sources work in the dataset frame internally where that
makes their output independent of the augmentation, and rotate by ``aug_rot`` at the end.
"""

from __future__ import annotations

from typing import Any, Protocol

import torch


class FlowSource(Protocol):
    def __call__(self, batch: dict[str, Any], dataset: Any) -> torch.Tensor: ...


def _to_batch_frame(flow: torch.Tensor, aug_rot: torch.Tensor) -> torch.Tensor:
    """Dataset-frame rows (B, N, 3) -> batch frame, as the augmentation maps p to R p."""
    return flow @ aug_rot.transpose(-1, -2)


def _pair_generators(seed: int, pair_index: torch.Tensor) -> list[torch.Generator]:
    """One generator per pair, so a pair's draws do not depend on the batch it is in."""
    return [torch.Generator().manual_seed(seed * 1_000_003 + int(i)) for i in pair_index]


class PrecomputedFlow:
    """Flow read from files in OGC's ``flow_preds/<method>`` layout through the dataset.

    The paper's cold start: FlowStep3D predictions (``method="flowstep3d"``).
    """

    def __init__(self, method: str = "flowstep3d") -> None:
        if not method:
            raise ValueError("PrecomputedFlow: method must name a flow_preds folder")
        self.method = method

    def __call__(self, batch: dict[str, Any], dataset: Any) -> torch.Tensor:
        pc1 = batch["pc1"]
        flows = [
            torch.as_tensor(dataset.load_precomputed_flow(int(i), self.method), dtype=pc1.dtype)
            for i in batch["pair_index"]
        ]
        flow = torch.stack(flows).to(pc1.device)
        if flow.shape != pc1.shape:
            raise ValueError(
                f"PrecomputedFlow({self.method!r}): files give flow {tuple(flow.shape)} for a "
                f"batch with pc1 {tuple(pc1.shape)}"
            )
        return _to_batch_frame(flow, batch["aug_rot"].to(flow))


class NoisyGroundTruthFlow:
    """CONTROLLED EXPERIMENTS ONLY: ground-truth flow plus controlled noise; it reads labels.

    Gaussian noise of ``noise_std`` on every point, and a fraction ``outlier_ratio`` of the
    points whose flow is replaced by a Gaussian vector of ``outlier_std``. Noise is drawn in
    the dataset frame from a generator seeded by ``(seed, pair_index)``, so a pair gets the
    same noisy flow in every epoch and under every augmentation. Never use it for an
    unsupervised result: it leaks the ground truth.
    """

    def __init__(
        self,
        noise_std: float = 0.0,
        outlier_ratio: float = 0.0,
        outlier_std: float = 0.1,
        seed: int = 0,
    ) -> None:
        if noise_std < 0 or outlier_std < 0:
            raise ValueError(
                f"NoisyGroundTruthFlow: noise_std and outlier_std must be >= 0, "
                f"got {noise_std}, {outlier_std}"
            )
        if not 0 <= outlier_ratio <= 1:
            raise ValueError(
                f"NoisyGroundTruthFlow: outlier_ratio must be in [0, 1], got {outlier_ratio}"
            )
        self.noise_std = noise_std
        self.outlier_ratio = outlier_ratio
        self.outlier_std = outlier_std
        self.seed = seed

    def __call__(self, batch: dict[str, Any], dataset: Any) -> torch.Tensor:
        gt = batch["flow"]
        rot = batch["aug_rot"].to(gt)
        n = gt.shape[1]
        # Per point: 3 noise values, 3 outlier-vector values, 1 uniform for the outlier draw.
        draws = torch.stack(
            [
                torch.randn(n, 7, generator=g)
                for g in _pair_generators(self.seed, batch["pair_index"])
            ]
        ).to(gt)
        noise, outlier_vec, u = draws[..., :3], draws[..., 3:6], draws[..., 6:]
        is_outlier = torch.special.ndtr(u) < self.outlier_ratio  # ndtr(N(0,1)) ~ U(0, 1)
        noisy = gt @ rot + self.noise_std * noise  # in the dataset frame
        noisy = torch.where(is_outlier, self.outlier_std * outlier_vec, noisy)
        return _to_batch_frame(noisy, rot)


def chamfer_per_pair(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Symmetric Chamfer distance (mean squared nearest-neighbour distance, both ways).

    a: (B, N, 3), b: (B, M, 3) -> (B,). Memory O(B N M) for the distance matrix.
    """
    d2 = torch.cdist(a, b).square()
    return d2.min(dim=2).values.mean(-1) + d2.min(dim=1).values.mean(-1)


class _BatchedMLP(torch.nn.Module):
    """B independent MLPs 3 -> hidden x num_hidden_layers (ReLU) -> 3, evaluated with bmm."""

    def __init__(self, gens: list[torch.Generator], num_hidden_layers: int, hidden: int) -> None:
        super().__init__()
        widths = [3] + [hidden] * num_hidden_layers + [3]
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        for fan_in, fan_out in zip(widths[:-1], widths[1:], strict=True):
            # torch.nn.Linear's default init, drawn per pair: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
            bound = fan_in**-0.5
            w = torch.stack([torch.rand(fan_in, fan_out, generator=g) for g in gens])
            bias = torch.stack([torch.rand(1, fan_out, generator=g) for g in gens])
            self.weights.append(torch.nn.Parameter((2 * w - 1) * bound))
            self.biases.append(torch.nn.Parameter((2 * bias - 1) * bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, N, 3) -> (B, N, 3)."""
        last = len(self.weights) - 1
        for i, (w, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(bias, x, w)
            if i < last:
                x = torch.relu(x)
        return x


class NeuralPriorFlow:
    """Neural Scene Flow Prior (Li et al., NeurIPS 2021): per-pair test-time optimised flow.

    Per pair, an MLP ``f`` is fitted so that ``pc1 + f(pc1)`` matches ``pc2`` under the Chamfer
    distance, plus ``cycle_weight`` times the Chamfer distance between
    ``pc1 + f(pc1) + g(pc1 + f(pc1))`` and ``pc1`` for a backward MLP ``g``. All B pairs are
    fitted at once (one batched MLP) but independently: the loss is a sum over pairs, Adam is
    element-wise, and each pair stops on its own (no loss improvement above ``min_delta`` for
    ``patience`` iterations) and returns the flow of its best iteration. The paper-size setting
    is ``num_hidden_layers=8, hidden=128, max_iters=5000, patience=100``; the defaults are sized
    for CPU. Fitting runs in the dataset frame (points un-rotated by ``aug_rot``), with weights
    seeded by ``(seed, pair_index)``, so a pair's flow does not depend on augmentation or batch.
    """

    def __init__(
        self,
        num_hidden_layers: int = 4,
        hidden: int = 64,
        lr: float = 8e-3,
        weight_decay: float = 0.0,
        max_iters: int = 300,
        min_delta: float = 5e-5,
        patience: int = 50,
        cycle_weight: float = 1.0,
        seed: int = 0,
    ) -> None:
        if num_hidden_layers < 1 or hidden < 1 or max_iters < 1 or patience < 1:
            raise ValueError(
                "NeuralPriorFlow: num_hidden_layers, hidden, max_iters and patience must be >= 1, "
                f"got {num_hidden_layers}, {hidden}, {max_iters}, {patience}"
            )
        if lr <= 0 or min_delta < 0 or cycle_weight < 0 or weight_decay < 0:
            raise ValueError(
                "NeuralPriorFlow: lr must be > 0 and min_delta, cycle_weight, weight_decay >= 0, "
                f"got {lr}, {min_delta}, {cycle_weight}, {weight_decay}"
            )
        self.num_hidden_layers = num_hidden_layers
        self.hidden = hidden
        self.lr = lr
        self.weight_decay = weight_decay
        self.max_iters = max_iters
        self.min_delta = min_delta
        self.patience = patience
        self.cycle_weight = cycle_weight
        self.seed = seed
        self.last_iters: torch.Tensor | None = None  # (B,) iterations each pair ran, for logging

    def fit(self, pc1: torch.Tensor, pc2: torch.Tensor, pair_index: torch.Tensor) -> torch.Tensor:
        """Optimise the flow of pc1 (B, N, 3) towards pc2 (B, M, 3) -> (B, N, 3), detached."""
        gens = _pair_generators(self.seed, pair_index)
        forward = _BatchedMLP(gens, self.num_hidden_layers, self.hidden).to(pc1)
        params = list(forward.parameters())
        backward = None
        if self.cycle_weight > 0:
            backward = _BatchedMLP(gens, self.num_hidden_layers, self.hidden).to(pc1)
            params += list(backward.parameters())
        opt = torch.optim.Adam(params, lr=self.lr, weight_decay=self.weight_decay)

        b = pc1.shape[0]
        best_loss = torch.full((b,), float("inf"), device=pc1.device)
        best_flow = torch.zeros_like(pc1)
        stale = torch.zeros(b, dtype=torch.long, device=pc1.device)
        active = torch.ones(b, dtype=torch.bool, device=pc1.device)
        iters = torch.zeros(b, dtype=torch.long, device=pc1.device)
        for _ in range(self.max_iters):
            flow = forward(pc1)
            moved = pc1 + flow
            loss = chamfer_per_pair(moved, pc2)
            if backward is not None:
                loss = loss + self.cycle_weight * chamfer_per_pair(moved + backward(moved), pc1)
            with torch.no_grad():
                improved = active & (loss < best_loss - self.min_delta)
                best_loss = torch.where(improved, loss, best_loss)
                best_flow = torch.where(improved[:, None, None], flow, best_flow)
                stale = torch.where(improved, 0, stale + active.long())
                iters += active.long()
                active = active & (stale < self.patience)
            if not active.any():
                break
            opt.zero_grad(set_to_none=True)
            loss.sum().backward()
            opt.step()
        self.last_iters = iters
        return best_flow.detach()

    def __call__(self, batch: dict[str, Any], dataset: Any) -> torch.Tensor:
        rot = batch["aug_rot"]
        # Callers are often in no_grad / inference mode (validation); fitting needs autograd.
        with torch.inference_mode(False), torch.enable_grad():
            rot = rot.clone().to(batch["pc1"])
            pc1 = batch["pc1"].clone() @ rot  # back to the dataset frame
            pc2 = batch["pc2"].clone() @ rot
            flow = self.fit(pc1, pc2, batch["pair_index"])
        return _to_batch_frame(flow, rot)
