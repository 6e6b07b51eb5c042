"""Point sampling and neighbourhoods: farthest point sampling, kNN, ball query, gathering.

Everything depends on distances and indices only, so it commutes with rotations and
translations of the input (up to float rounding at exact ties), which the equivariant
backbone relies on. Distances are computed from coordinate differences (not the
``|x|^2 + |y|^2 - 2 x.y`` expansion), which keeps them accurate to rounding and so makes
rotated copies of a cloud pick the same neighbours.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import torch

CHUNK_BYTES = 1 << 24
"""Working-set size of the chunked fused kernels (16 MiB). Gathering a chunk, multiplying it
and dropping it moves far less memory than materialising and keeping a 12-24x blown-up
gather of a whole layer. Measured on the 2-core VM (``docs/benchmarks.md``): at 2 threads
16 MiB beat 4 MiB and 64 MiB, and every chunk op is an OpenMP parallel region that stalls
when another process holds a core, so fewer, larger chunks also degrade far less on a
loaded machine; 4 MiB was ~10% faster with a single thread."""


def _check_points(name: str, points: torch.Tensor) -> None:
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (B, N, 3), got {tuple(points.shape)}")


def pairwise_sq_dist(query: torch.Tensor, support: torch.Tensor) -> torch.Tensor:
    """Squared Euclidean distances. query: (B, P, 3), support: (B, N, 3) -> (B, P, N)."""
    return torch.cdist(query, support, compute_mode="donot_use_mm_for_euclid_dist").square()


def _self_sq_dist_chunks(
    points: torch.Tensor, wanted: Callable[[slice], bool] | None = None
) -> Iterator[tuple[slice, torch.Tensor]]:
    """(rows, squared distances (B, R, N) of those rows of ``points`` (B, N, 3) to all of
    its points) per row chunk of :data:`CHUNK_BYTES`; chunks that ``wanted`` rejects are skipped."""
    b, n = points.shape[:2]
    for sl in row_chunks(n, b * n * points.element_size()):
        if wanted is None or wanted(sl):
            yield sl, pairwise_sq_dist(points[:, sl], points)


def nearest_allowed(
    points: torch.Tensor, allowed: torch.Tensor, query: torch.Tensor | None = None
) -> torch.Tensor:
    """Index of each point's nearest point among the allowed ones of its cloud.

    points: (B, N, 3), allowed: (B, N) bool with at least one True per cloud; query: optional
    (B, N) bool, the rows wanted (the others keep their own index, and row chunks without a
    wanted row are skipped) -> (B, N) long. Distances are computed in row chunks of
    :data:`CHUNK_BYTES`, so memory stays O(N) per chunk row rather than the O(N^2) of a full
    distance matrix (8192-point KITTI-SF clouds).
    """
    _check_points("nearest_allowed: points", points)
    for name, mask in (("allowed", allowed), ("query", query)):
        if mask is not None and (mask.shape != points.shape[:2] or mask.dtype != torch.bool):
            raise ValueError(f"nearest_allowed: {name} must be a (B, N) bool mask, got "
                             f"{tuple(mask.shape)} {mask.dtype}")  # fmt: skip
    if not bool(allowed.any(dim=1).all()):
        raise ValueError("nearest_allowed: every cloud needs at least one allowed point")
    b, n = allowed.shape
    barred = ~allowed.unsqueeze(1)  # (B, 1, N)
    own = torch.arange(n, device=points.device).expand(b, n)
    out = own.clone()
    wanted = None if query is None else lambda sl: bool(query[:, sl].any())
    for sl, dist in _self_sq_dist_chunks(points, wanted):
        out[:, sl] = dist.masked_fill_(barred, float("inf")).argmin(dim=-1)
    return out if query is None else torch.where(query, out, own)


def radius_edges(
    points: torch.Tensor, radius: float, same: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """The directed edges (i, j), i != j, between points of one cloud closer than ``radius``.

    points: (B, N, 3); same: optional (B, N) labels, then only points of one label are joined
    -> (src, dst) long (E,), flat indices b * N + i into the batch. Distances are computed in
    row chunks of :data:`CHUNK_BYTES`, so memory is O(E) plus one chunk, never (B, N, N).
    """
    _check_points("radius_edges: points", points)
    if radius <= 0:
        raise ValueError(f"radius_edges: radius must be > 0, got {radius}")
    if same is not None and same.shape != points.shape[:2]:
        raise ValueError(f"radius_edges: same must be (B, N) labels of the points "
                         f"{tuple(points.shape)}, got {tuple(same.shape)}")  # fmt: skip
    b, n = points.shape[:2]
    index = torch.arange(n, device=points.device)
    src, dst = [index.new_zeros(0)], [index.new_zeros(0)]
    for sl, dist in _self_sq_dist_chunks(points):
        close = dist < radius * radius  # (B, R, N)
        close &= index[sl, None] != index[None, :]
        if same is not None:
            close &= same[:, sl, None] == same[:, None, :]
        bb, ii, jj = close.nonzero(as_tuple=True)
        src.append(bb * n + ii + sl.start)
        dst.append(bb * n + jj)
    return torch.cat(src), torch.cat(dst)


def farthest_point_sampling(points: torch.Tensor, m: int) -> torch.Tensor:
    """Deterministic farthest point sampling: start at index 0, argmax ties go to the lowest index.

    points: (B, N, 3) -> (B, m) long, in selection order (so prefixes are FPS samples too).
    Unlike EPN's CUDA kernel, no point is excluded for lying near the origin.
    """
    _check_points("farthest_point_sampling: points", points)
    b, n, _ = points.shape
    if not 1 <= m <= n:
        raise ValueError(f"farthest_point_sampling: m must be in [1, N={n}], got {m}")
    idx = torch.zeros(b, m, dtype=torch.long, device=points.device)
    min_d = torch.full((b, n), float("inf"), dtype=points.dtype, device=points.device)
    batch = torch.arange(b, device=points.device)
    last = torch.zeros(b, dtype=torch.long, device=points.device)
    # The sequential dependency between picks is inherent to FPS; each step is vectorised.
    for i in range(1, m):
        d = (points - points[batch, last][:, None]).square().sum(-1)
        min_d = torch.minimum(min_d, d)
        last = min_d.argmax(dim=1)  # first maximum: ties go to the lowest index
        idx[:, i] = last
    return idx


def knn(query: torch.Tensor, support: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """k nearest support points of each query point, sorted by ascending distance.

    query: (B, P, 3), support: (B, N, 3) -> dist (B, P, k) Euclidean, idx (B, P, k) long.
    """
    _check_points("knn: query", query)
    _check_points("knn: support", support)
    if not 1 <= k <= support.shape[1]:
        raise ValueError(f"knn: k must be in [1, N={support.shape[1]}], got {k}")
    b, n = support.shape[:2]
    # in row chunks of CHUNK_BYTES: one chunk for training-sized clouds, bounded memory for
    # 8192-point KITTI-SF pairs
    parts = [pairwise_sq_dist(query[:, rows], support).topk(k, dim=-1, largest=False,
                                                             sorted=True)
             for rows in row_chunks(query.shape[1], b * n * query.element_size())]
    sq = torch.cat([p.values for p in parts], dim=1)
    return sq.sqrt(), torch.cat([p.indices for p in parts], dim=1)


def nearest_index(query: torch.Tensor, support: torch.Tensor) -> torch.Tensor:
    """Index of each query point's nearest support point, in row chunks of :data:`CHUNK_BYTES`
    (memory O(N) per chunk row, not the O(P N) of :func:`knn`'s full distance matrix).

    query: (B, P, 3), support: (B, N, 3) -> (B, P) long.
    """
    _check_points("nearest_index: query", query)
    _check_points("nearest_index: support", support)
    b, n = support.shape[:2]
    return torch.cat([pairwise_sq_dist(query[:, rows], support).argmin(dim=-1)
                      for rows in row_chunks(query.shape[1], b * n * query.element_size())],
                     dim=1)


def ball_query(
    query: torch.Tensor, support: torch.Tensor, radius: float, nsample: int, spread: int = 1
) -> tuple[torch.Tensor, torch.Tensor]:
    """``nsample`` support points within ``radius`` of each query point, nearest first.

    query: (B, P, 3), support: (B, N, 3) -> idx (B, P, nsample) long, valid (B, P, nsample) bool.

    ``spread`` > 1 widens the reach with the same number of neighbours (only the search
    keeps more candidates): of the ``spread * nsample`` nearest
    points, those inside the ball are ranked by distance and ``nsample`` of them are taken
    at evenly spaced ranks (always the nearest, then outwards), so the selection spans the
    whole ball instead of its innermost ``nsample`` points. With ``spread`` 1 it is the
    nearest ``nsample`` points.

    Padding policy: slots beyond the points inside the ball (distance < radius, strict), and
    slots beyond N, repeat the nearest support point and are marked ``valid = False``, so
    consumers can give them zero weight. Unlike EPN's index-order scan, the result does not
    depend on the order of the support points (up to exact ties), so a rotation of the cloud
    selects the same neighbours.
    """
    if radius <= 0 or nsample < 1 or not isinstance(spread, int) or spread < 1:
        raise ValueError(f"ball_query: need radius > 0, nsample >= 1 and an integer spread >= 1, "
                         f"got {radius}, {nsample}, {spread!r}")  # fmt: skip
    k = min(nsample * spread, support.shape[1])
    dist, idx = knn(query, support, k)
    valid = dist < radius
    if spread > 1:
        # the points inside the ball are a prefix of the sorted candidates; rank j * count //
        # nsample is the j-th of nsample evenly spaced ranks (rank j itself when the ball holds
        # nsample points or fewer, whose slots beyond the count are invalid anyway)
        count = valid.sum(dim=-1, keepdim=True).clamp(min=nsample)
        ranks = torch.arange(nsample, device=idx.device) * count // nsample
        beyond = ranks >= k  # only when the cloud has fewer than nsample points
        ranks = ranks.clamp(max=k - 1)
        idx, valid = idx.gather(-1, ranks), valid.gather(-1, ranks) & ~beyond
        k = nsample
    if k < nsample:
        pad = nsample - k
        idx = torch.cat([idx, idx[..., :1].expand(*idx.shape[:-1], pad)], dim=-1)
        valid = torch.cat([valid, valid.new_zeros(*valid.shape[:-1], pad)], dim=-1)
    idx = torch.where(valid, idx, idx[..., :1])
    return idx, valid


def gather_points(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Per-batch gather along the point axis: out[b, i...] = x[b, idx[b, i...]].

    x: (B, N, *F), idx: (B, *I) long -> (B, *I, *F)
    """
    if x.shape[0] != idx.shape[0]:
        raise ValueError(
            f"gather_points: batch sizes differ, x {tuple(x.shape)} idx {tuple(idx.shape)}"
        )
    b, n = x.shape[:2]
    offset = torch.arange(b, device=idx.device).view(b, *([1] * (idx.ndim - 1))) * n
    flat = x.reshape(b * n, *x.shape[2:]).index_select(0, (idx + offset).reshape(-1))
    return flat.reshape(*idx.shape, *x.shape[2:])


def row_chunks(rows: int, row_bytes: int) -> Iterator[slice]:
    """Consecutive slices of ``range(rows)`` whose per-row temporaries fit :data:`CHUNK_BYTES`.

    At least one row per slice; the module constant is read per call, so tests can shrink it
    to exercise chunk boundaries.
    """
    step = max(1, CHUNK_BYTES // max(1, row_bytes))
    for start in range(0, rows, step):
        yield slice(start, min(start + step, rows))
