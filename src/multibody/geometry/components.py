"""Spatially connected components of labelled points, and slots split along them.

A rotation-invariant per-point segmentation head gives symmetric twin parts (the two temples
of a pair of glasses, two knobs, two levers) the same features and so the same slot: no
invariant function of a point can tell it from its mirror image across a symmetry of the
object. Two such parts are usually apart in space, so the connected components of a slot's
points (a radius graph) separate them again. Everything depends on distances only, so it
commutes with rotations and translations of the input.
"""

from __future__ import annotations

import torch

from multibody.geometry.sampling import radius_edges


def radius_connected_components(
    points: torch.Tensor, labels: torch.Tensor, radius: float
) -> torch.Tensor:
    """Connected components of the graph joining points of one label closer than ``radius``.

    points: (B, N, 3), labels: (B, N) long -> (B, N) long component id = the smallest point
    index of the component (so ids are comparable within a cloud only).
    """
    if points.ndim != 3 or points.shape[-1] != 3 or labels.shape != points.shape[:2]:
        raise ValueError(
            f"radius_connected_components: need points (B, N, 3) and labels (B, N), got "
            f"{tuple(points.shape)} and {tuple(labels.shape)}"
        )
    if radius <= 0:
        raise ValueError(f"radius_connected_components: radius must be > 0, got {radius}")
    b, n = labels.shape
    src, dst = radius_edges(points, radius, same=labels)
    flat = torch.arange(b * n, device=points.device)
    comp = flat.clone()  # flat ids: a component never leaves its cloud, as no edge does
    # Min-label propagation along the edges, then pointer jumping (comp <- comp[comp]) to
    # shortcut long chains; converges in O(log N)-ish rounds on surface samples, at most N.
    for _ in range(n):
        new = comp.scatter_reduce(0, src, comp[dst], reduce="amin")
        new = new[new]
        if torch.equal(new, comp):
            break
        comp = new
    return comp.view(b, n) - flat.view(b, n)[:, :1]


def split_disconnected_slots(
    points: torch.Tensor,
    masks: torch.Tensor,
    radius: float,
    min_points: int = 10,
    min_ratio: float = 0.5,
    piece_confidence_scale: float = 1.0,
) -> torch.Tensor:
    """Soft masks in which each slot's spatially disconnected pieces are separate slots.

    The hard segment of slot s (its argmax points) is cut into radius-connected components;
    its largest component keeps slot s, and every other component with at least
    ``max(min_points, min_ratio * largest)`` points moves to a new slot column that holds
    slot s's probabilities on that component's points (0 elsewhere; slot s becomes 0 there).
    Smaller pieces (stray points) stay with slot s. On a moved piece's points every other column
    is 0, so the argmax is the piece's column (the other slots' confidences, read over their own
    points, are unchanged), and the piece's confidence (the mean probability over its points)
    is what it was within slot s, times ``piece_confidence_scale``. A small scale ranks the
    pieces after all of the network's own segments in the AP ranking: a piece is this
    function's guess, not the network's, and pieces that match no part then cost no AP while
    the ones that do still add recall.

    points: (B, N, 3), masks: (B, N, S) -> (B, N, S + K), K = the most new slots of a cloud.
    """
    if masks.ndim != 3 or masks.shape[:2] != points.shape[:2]:
        raise ValueError(f"split_disconnected_slots: masks must be (B, N, S) over the points "
                         f"{tuple(points.shape)}, got {tuple(masks.shape)}")  # fmt: skip
    if min_points < 1 or not 0.0 <= min_ratio <= 1.0:
        raise ValueError(f"split_disconnected_slots: need min_points >= 1 and min_ratio in "
                         f"[0, 1], got {min_points}, {min_ratio}")  # fmt: skip
    if not 0.0 < piece_confidence_scale <= 1.0:
        raise ValueError(f"split_disconnected_slots: piece_confidence_scale must be in (0, 1], "
                         f"got {piece_confidence_scale}")  # fmt: skip
    b, n, s = masks.shape
    labels = masks.argmax(dim=-1)  # (B, N)
    comp = radius_connected_components(points, labels, radius)
    size = torch.zeros(b, n, dtype=torch.long, device=masks.device).scatter_add_(
        1, comp, torch.ones_like(comp)
    ).gather(1, comp)  # (B, N) size of each point's component
    # the largest component of each slot (ties: the smallest id), via a unique integer key
    key = size * n + (n - 1 - comp)
    largest_key = torch.zeros(b, s, dtype=torch.long, device=masks.device).scatter_reduce_(
        1, labels, key, reduce="amax"
    ).gather(1, labels)
    largest = largest_key // n
    moved = (key != largest_key) & (size >= torch.clamp(
        (min_ratio * largest).ceil().long(), min=min_points))  # fmt: skip
    # a new column per moved component, numbered by its id (its smallest point index)
    roots = moved & (comp == torch.arange(n, device=masks.device))
    column = roots.long().cumsum(dim=1) - 1  # (B, N) rank of each root among the roots
    extra = int(roots.sum(dim=1).max()) if b else 0
    if extra == 0:
        return masks
    out = torch.cat([masks, masks.new_zeros(b, n, extra)], dim=-1)
    prob = masks.gather(2, labels[..., None]).squeeze(-1)  # (B, N) argmax probability
    rows, cols = moved.nonzero(as_tuple=True)
    target = s + column[rows, comp[rows, cols]]
    out[rows, cols] = 0.0
    out[rows, cols, target] = piece_confidence_scale * prob[rows, cols]
    return out
